//! Progress of a long command (`sim`, `sweep`): a bar on a terminal, and otherwise (a CI
//! log, a pipe, a file) a plain line on stderr at the start, every [`LINE_EVERY`] and at
//! the end, so that a run nobody watches live still says how far it got.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often the plain progress line is written when stderr is not a terminal.
pub const LINE_EVERY: Duration = Duration::from_secs(5);

enum Show {
    Bar(indicatif::ProgressBar),
    Lines { last: Mutex<Instant> },
}

/// Progress towards `len` units (seconds simulated, flights).
pub struct Progress {
    show: Show,
    label: String,
    unit: &'static str,
    len: u64,
    pos: std::sync::atomic::AtomicU64,
    started: Instant,
}

impl Progress {
    /// `label` names the run ("sweep", "l_shape_fluctuation (vgassc)"), `unit` what is
    /// counted ("s simulated", "flights").
    pub fn new(label: String, len: u64, unit: &'static str) -> Self {
        let show = if std::io::stderr().is_terminal() {
            let bar = indicatif::ProgressBar::new(len);
            bar.set_style(
                indicatif::ProgressStyle::with_template(&format!(
                    "{{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit} {{eta}}"
                ))
                .expect("static template"),
            );
            bar.set_message(label.clone());
            Show::Bar(bar)
        } else {
            eprintln!("{label}: 0/{len} {unit}");
            Show::Lines {
                last: Mutex::new(Instant::now()),
            }
        };
        Self {
            show,
            label,
            unit,
            len,
            pos: std::sync::atomic::AtomicU64::new(0),
            started: Instant::now(),
        }
    }

    pub fn set(&self, pos: u64) {
        self.pos.store(pos, std::sync::atomic::Ordering::Relaxed);
        self.show_now(pos);
    }

    pub fn inc(&self) {
        let pos = self.pos.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        self.show_now(pos);
    }

    fn show_now(&self, pos: u64) {
        match &self.show {
            Show::Bar(bar) => bar.set_position(pos),
            Show::Lines { last } => {
                let mut last = last.lock().unwrap_or_else(|p| p.into_inner());
                if last.elapsed() >= LINE_EVERY {
                    *last = Instant::now();
                    self.line(pos);
                }
            }
        }
    }

    fn line(&self, pos: u64) {
        eprintln!(
            "{}: {pos}/{} {} ({:.0} %, {:.0} s)",
            self.label,
            self.len,
            self.unit,
            100.0 * pos as f64 / self.len.max(1) as f64,
            self.started.elapsed().as_secs_f64()
        );
    }

    /// The bar cleared, or the last line written.
    pub fn finish(&self) {
        match &self.show {
            Show::Bar(bar) => bar.finish_and_clear(),
            Show::Lines { .. } => self.line(self.pos.load(std::sync::atomic::Ordering::Relaxed)),
        }
    }
}
