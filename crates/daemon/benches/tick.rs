//! The tick thread's options, measured: `cargo bench -p daemon --bench tick [-- SECONDS
//! [NAME]]` runs the 5 ms tick thread for SECONDS (default 10) with each option (or only
//! the one named NAME) and prints its lateness p50 / p99 / max and the deadlines it
//! skipped, as a table. The options take turns in slices of at most 2 s, so that the
//! machine's load (other builds, the SITL shim) falls on all of them alike. Nothing else
//! runs in this process.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use daemon::clock::{TickSetup, Wait, spawn_monotonic_with};
use daemon::hist::Histogram;

const PERIOD: Duration = Duration::from_millis(5);

fn options() -> Vec<(&'static str, TickSetup)> {
    let base = TickSetup {
        wait: Wait::Sleep,
        spin: Duration::from_micros(200),
        fifo: false,
        mlock: false,
        cpu: None,
    };
    let abs = |spin_us| TickSetup {
        wait: Wait::Nanosleep,
        spin: Duration::from_micros(spin_us),
        ..base
    };
    let fifo = |spin_us| TickSetup {
        fifo: true,
        ..abs(spin_us)
    };
    vec![
        ("sleep+spin200 (before)", base),
        ("nanosleep_abs", abs(0)),
        ("nanosleep_abs+spin50", abs(50)),
        ("nanosleep_abs+spin100", abs(100)),
        ("nanosleep_abs+spin200", abs(200)),
        (
            "timerfd_abs+spin100",
            TickSetup {
                wait: Wait::Timerfd,
                ..abs(100)
            },
        ),
        ("fifo+nanosleep_abs", fifo(0)),
        ("fifo+nanosleep_abs+spin50", fifo(50)),
        ("fifo+nanosleep_abs+spin100", fifo(100)),
        (
            "fifo+nanosleep_abs+spin100+cpu1",
            TickSetup {
                cpu: Some(1),
                ..fifo(100)
            },
        ),
        // munlockall after each slice of it.
        (
            "fifo+nanosleep_abs+spin100+mlock",
            TickSetup {
                mlock: true,
                ..fifo(100)
            },
        ),
    ]
}

fn main() {
    let mut args = std::env::args().skip(1).filter(|a| a != "--bench");
    let seconds: f64 = args
        .next()
        .map(|s| s.parse().expect("SECONDS: a number"))
        .unwrap_or(10.0);
    let only = args.next();
    let run = Duration::from_secs_f64(seconds);
    println!(
        "tick thread, period {} ms, {seconds} s per option, {} CPUs, load average {}",
        PERIOD.as_millis(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "| option | ticks | lateness p50 us | p99 us | p99.9 us | max us | > 100 us | skipped | got |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let chosen: Vec<_> = options()
        .into_iter()
        .filter(|(name, _)| only.as_deref().is_none_or(|o| o == *name))
        .collect();
    let slice = run.min(Duration::from_secs(2));
    let rounds = (run.as_secs_f64() / slice.as_secs_f64()).ceil() as u32;
    let mut results: Vec<Measured> = chosen.iter().map(|_| Measured::default()).collect();
    for _ in 0..rounds {
        for ((_, setup), m) in chosen.iter().zip(&mut results) {
            m.run(*setup, slice);
        }
    }
    for ((name, _), m) in chosen.iter().zip(&results) {
        let s = m.hist.stats();
        println!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.count,
            s.p50_us,
            s.p99_us,
            m.hist.quantile(0.999),
            s.max_us,
            m.over,
            m.skipped,
            m.got
        );
    }
    for ((name, setup), m) in chosen.iter().zip(&results) {
        if *setup == TickSetup::default() {
            println!("{}", goal_line(name, m, run));
        }
    }
}

/// Issue #15's tick goal for the daemon's own setup: lateness p99 < 100 us and no
/// skipped deadline (over ten minutes: `-- 600 NAME`), met or by how much.
fn goal_line(name: &str, m: &Measured, run: Duration) -> String {
    let p99 = m.hist.stats().p99_us;
    let lateness = if p99 < GOAL_P99_US {
        format!("{p99} us, met")
    } else {
        format!(
            "{p99} us, not met ({:.2}x)",
            p99 as f64 / GOAL_P99_US as f64
        )
    };
    let skipped = match m.skipped {
        0 => "none, met".to_owned(),
        k => format!("{k}, not met"),
    };
    format!(
        "goal (#15) for the daemon's setup ({name}), over {} s: lateness p99 < {GOAL_P99_US} us: {lateness}; no skipped deadline: {skipped}",
        run.as_secs()
    )
}

/// Issue #15: tick lateness p99 below this.
const GOAL_P99_US: u64 = 100;

/// One option's ticks over all its slices.
#[derive(Default)]
struct Measured {
    hist: Histogram,
    over: u64,
    skipped: u64,
    got: String,
}

impl Measured {
    fn run(&mut self, setup: TickSetup, slice: Duration) {
        let lateness = Arc::new(Mutex::new(Vec::with_capacity(
            (slice.as_micros() / PERIOD.as_micros()) as usize + 8,
        )));
        let l = lateness.clone();
        let end = Instant::now() + slice;
        let thread = spawn_monotonic_with(PERIOD, setup, move |t| {
            l.lock().unwrap().push(t.lateness);
            t.deadline < end
        })
        .expect("the tick thread starts");
        self.got = thread.report().describe();
        while Instant::now() < end + PERIOD * 2 {
            std::thread::sleep(Duration::from_millis(50));
        }
        self.skipped += thread.stop();
        if setup.mlock {
            // SAFETY: plain system call; undoes this option's mlockall for the next ones.
            unsafe { libc::munlockall() };
        }
        for &d in lateness.lock().unwrap().iter() {
            self.hist.record_duration(d);
            self.over += u64::from(d > Duration::from_micros(100));
        }
    }
}
