//! Tick sources. Both produce the same [`Tick`]; everything after that is one code path.
//!
//! * [`spawn_monotonic`]: a dedicated OS thread (tokio's timer has ~1 ms granularity). It
//!   keeps absolute deadlines `start + k h` (no drift), sleeps until [`SPIN_MARGIN`] before
//!   each, spins to the deadline, measures its lateness and publishes the tick in a
//!   `watch` (a consumer that falls behind sees the newest tick, never a queue).
//! * `Clock::Link`: the receive task of the PX4 link makes a tick for every HIGHRES_IMU
//!   with a new time stamp (see `rx.rs`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::watch;

/// How long before a deadline the tick thread stops sleeping and starts spinning.
pub const SPIN_MARGIN: Duration = Duration::from_micros(200);

/// One control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Counts from 0.
    pub index: u64,
    /// The instant the tick is for: the deadline (monotonic) or the IMU arrival (link).
    pub deadline: Instant,
    /// Emission minus deadline (monotonic; zero for link ticks).
    pub lateness: Duration,
    /// The tick's time stamp [us]: time since start (monotonic) or the IMU stamp (link);
    /// motor messages carry it.
    pub time_us: u64,
    /// False for a link tick that repeats the last IMU stamp (the shim republishing the
    /// frozen t = 0 state before arming): used only to keep the pre-flight stream alive.
    pub fresh: bool,
}

/// Handle of the tick thread.
pub struct TickThread {
    stop: Arc<AtomicBool>,
    skipped: Arc<AtomicU64>,
    handle: Option<JoinHandle<()>>,
}

impl TickThread {
    /// Deadlines the thread overran by more than a period and skipped.
    pub fn skipped(&self) -> u64 {
        self.skipped.load(Ordering::Relaxed)
    }

    pub fn stop(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        self.skipped()
    }
}

impl Drop for TickThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Start the monotonic tick thread with period `period`, publishing into `tx`.
pub fn spawn_monotonic(
    period: Duration,
    tx: watch::Sender<Option<Tick>>,
) -> std::io::Result<TickThread> {
    let stop = Arc::new(AtomicBool::new(false));
    let skipped = Arc::new(AtomicU64::new(0));
    let (s, k) = (stop.clone(), skipped.clone());
    let handle = std::thread::Builder::new()
        .name("scratchteam-tick".into())
        .spawn(move || tick_loop(period, &tx, &s, &k))?;
    Ok(TickThread {
        stop,
        skipped,
        handle: Some(handle),
    })
}

fn tick_loop(
    period: Duration,
    tx: &watch::Sender<Option<Tick>>,
    stop: &AtomicBool,
    skipped: &AtomicU64,
) {
    let start = Instant::now() + period;
    let period_us = period.as_micros() as u64;
    let mut k: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        let deadline = start + Duration::from_micros(k * period_us);
        let now = Instant::now();
        if let Some(until) = deadline.checked_sub(SPIN_MARGIN)
            && until > now
        {
            std::thread::sleep(until - now);
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let emitted = Instant::now();
        let tick = Tick {
            index: k,
            deadline,
            lateness: emitted - deadline,
            time_us: k * period_us,
            fresh: true,
        };
        if tx.send(Some(tick)).is_err() {
            break; // nobody listens any more
        }
        k += 1;
        // Overran by more than a whole period: skip to the next deadline in the future
        // rather than firing a burst.
        let behind =
            (Instant::now().saturating_duration_since(start).as_micros() as u64) / period_us.max(1);
        if behind > k {
            skipped.fetch_add(behind - k, Ordering::Relaxed);
            k = behind;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_on_absolute_deadlines() {
        let (tx, mut rx) = watch::channel(None);
        let thread = spawn_monotonic(Duration::from_millis(5), tx).unwrap();
        let mut ticks = Vec::new();
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(async {
            while ticks.len() < 40 {
                rx.changed().await.unwrap();
                if let Some(t) = *rx.borrow_and_update() {
                    ticks.push(t);
                }
            }
        });
        thread.stop();
        for w in ticks.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(b.index > a.index);
            let n = (b.index - a.index) as u32;
            assert_eq!(
                b.deadline - a.deadline,
                Duration::from_millis(5) * n,
                "no drift"
            );
            assert_eq!(b.time_us - a.time_us, 5_000 * u64::from(n));
        }
        assert!(ticks.iter().all(|t| t.fresh));
    }
}
