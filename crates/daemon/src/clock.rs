//! Tick sources. Every one produces the same [`Tick`]; everything after that is one code
//! path.
//!
//! * [`spawn_monotonic`]: a dedicated OS thread (tokio's timer has ~1 ms granularity). It
//!   keeps absolute deadlines `start + k h` (no drift), waits until [`TickSetup::spin`]
//!   before each (`clock_nanosleep` on an absolute `CLOCK_MONOTONIC` time by default, see
//!   [`Wait`]), spins to the deadline, measures its lateness and publishes the tick in a
//!   `watch` (a consumer that falls behind sees the newest tick, never a queue).
//! * [`PoseClock`] (`Clock::Pose`): the receive task of the mocap link makes a tick on the
//!   arrival of each pose ([`PoseClock::on_pose`]); [`spawn_pose_fallback`], the same kind
//!   of thread, makes one when no pose came [`POSE_GRACE`] after the period.
//! * `Clock::Link`: the receive task of the PX4 link makes a tick for every HIGHRES_IMU
//!   with a new time stamp (see `rx.rs`).
//!
//! docs/performance.md has the numbers the defaults of [`TickSetup`] were chosen by
//! (`cargo bench -p daemon --bench tick`).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::watch;

pub use decide::tick::Tick;

/// How the tick thread waits for the moment its spin starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Wait {
    /// `std::thread::sleep` of the remaining time (a relative nanosleep: the time between
    /// reading the clock and the call is added to the wake-up).
    Sleep,
    /// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`: an absolute wake-up time.
    Nanosleep,
    /// A `timerfd` armed with an absolute `CLOCK_MONOTONIC` time, then a blocking read.
    Timerfd,
}

/// How the tick thread keeps its deadlines (docs/performance.md, "The tick").
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TickSetup {
    pub wait: Wait,
    /// Wake up this long before the deadline and spin the rest.
    #[serde(serialize_with = "as_us")]
    pub spin: Duration,
    /// Ask for `SCHED_FIFO` at [`FIFO_PRIORITY`] for the tick thread.
    pub fifo: bool,
    /// Lock the process's memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`): no page fault on
    /// the tick path.
    pub mlock: bool,
    /// Pin the tick thread to this CPU.
    pub cpu: Option<usize>,
}

fn as_us<S: serde::Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_u64(d.as_micros() as u64)
}

impl Default for TickSetup {
    /// The daemon's choice, by the numbers of docs/performance.md: an absolute
    /// `clock_nanosleep`, a 100 us spin, `SCHED_FIFO` when permitted, no memory lock,
    /// no pinning.
    fn default() -> Self {
        Self {
            wait: Wait::Nanosleep,
            spin: Duration::from_micros(100),
            fifo: true,
            mlock: false,
            cpu: None,
        }
    }
}

/// `SCHED_FIFO` priority of the tick thread: above the usual kernel threads' default (50)
/// is not needed; any real-time priority preempts every normal thread.
pub const FIFO_PRIORITY: i32 = 10;

/// Whether the tick thread got one privilege of its [`TickSetup`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Privilege {
    NotAsked,
    Granted,
    /// Refused, with the system's reason.
    Refused(String),
}

impl Privilege {
    fn of(asked: bool, call: impl FnOnce() -> Result<(), String>) -> Self {
        match asked.then(call) {
            None => Self::NotAsked,
            Some(Ok(())) => Self::Granted,
            Some(Err(e)) => Self::Refused(e),
        }
    }
}

/// What the tick thread got of its [`TickSetup`]: what was asked, and for each privilege
/// whether it was granted.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TickReport {
    pub setup: TickSetup,
    pub fifo: Privilege,
    pub mlock: Privilege,
    pub cpu: Privilege,
}

impl TickReport {
    /// Whether a privilege asked for was refused.
    pub fn refused(&self) -> bool {
        [&self.fifo, &self.mlock, &self.cpu]
            .iter()
            .any(|r| matches!(r, Privilege::Refused(_)))
    }

    /// One line for the log: `clock_nanosleep, spin 100 us, SCHED_FIFO 10: granted, ...`.
    pub fn describe(&self) -> String {
        let got = |what: &str, r: &Privilege| match r {
            Privilege::NotAsked => None,
            Privilege::Granted => Some(format!("{what}: granted")),
            Privilege::Refused(e) => Some(format!("{what}: refused ({e})")),
        };
        let wait = match self.setup.wait {
            Wait::Sleep => "relative sleep",
            Wait::Nanosleep => "absolute clock_nanosleep",
            Wait::Timerfd => "absolute timerfd",
        };
        let cpu = self.setup.cpu.map(|c| format!("CPU {c}"));
        [
            Some(format!("{wait}, spin {} us", self.setup.spin.as_micros())),
            got(&format!("SCHED_FIFO {FIFO_PRIORITY}"), &self.fifo),
            got("mlockall", &self.mlock),
            cpu.and_then(|c| got(&c, &self.cpu)),
        ]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join(", ")
    }
}

fn os_error(call: &str) -> String {
    let e = std::io::Error::last_os_error();
    let hint = match e.raw_os_error() {
        Some(libc::EPERM) => {
            "; needs root, CAP_SYS_NICE or an rtprio limit (`ulimit -r`), see docs/daemon.md"
        }
        Some(libc::ENOMEM) | Some(libc::EAGAIN) => {
            "; needs root, CAP_IPC_LOCK or a larger memlock limit (`ulimit -l`)"
        }
        _ => "",
    };
    format!("{call}: {e}{hint}")
}

/// `SCHED_FIFO` priority of the daemon's runtime threads (`fly --rt-workers`): below the
/// tick thread's, above every normal thread.
pub const WORKER_FIFO_PRIORITY: i32 = 5;

/// Ask for `SCHED_FIFO` at `priority` for the calling thread (when `asked`).
pub fn fifo_for_this_thread(asked: bool, priority: i32) -> Privilege {
    Privilege::of(asked, || {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain system call on the calling thread (pid 0) with a valid pointer.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            Ok(())
        } else {
            Err(os_error("sched_setscheduler(SCHED_FIFO)"))
        }
    })
}

/// Apply the thread-level parts of `setup` to the calling thread, and the process-level
/// `mlock`; report what was granted.
fn apply(setup: TickSetup) -> TickReport {
    let fifo = fifo_for_this_thread(setup.fifo, FIFO_PRIORITY);
    let mlock = Privilege::of(setup.mlock, || {
        // SAFETY: plain system call without pointers.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            Ok(())
        } else {
            Err(os_error("mlockall"))
        }
    });
    let cpu = Privilege::of(setup.cpu.is_some(), || {
        let c = setup.cpu.unwrap_or_default();
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes inside it, and
        // sched_setaffinity reads `size_of::<cpu_set_t>()` bytes of it.
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(c, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r == 0 {
            Ok(())
        } else {
            Err(os_error(&format!("sched_setaffinity(CPU {c})")))
        }
    });
    TickReport {
        setup,
        fifo,
        mlock,
        cpu,
    }
}

/// Waits for absolute instants the way a [`TickSetup`] says.
struct Waiter {
    setup: TickSetup,
    /// The same moment as an `Instant` and as a `CLOCK_MONOTONIC` reading (Rust's
    /// `Instant` is `CLOCK_MONOTONIC` on Linux): converts deadlines to `timespec`.
    anchor: (Instant, libc::timespec),
    timerfd: Option<i32>,
}

fn monotonic_now() -> libc::timespec {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

impl Waiter {
    fn new(setup: TickSetup) -> std::io::Result<Self> {
        let timerfd = match setup.wait {
            Wait::Timerfd => {
                // SAFETY: plain system call.
                let fd = unsafe { libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_CLOEXEC) };
                if fd < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Some(fd)
            }
            _ => None,
        };
        Ok(Self {
            setup,
            anchor: (Instant::now(), monotonic_now()),
            timerfd,
        })
    }

    fn timespec(&self, at: Instant) -> libc::timespec {
        let (i0, t0) = self.anchor;
        let ns = t0.tv_nsec as u128 + at.saturating_duration_since(i0).as_nanos();
        libc::timespec {
            tv_sec: t0.tv_sec + (ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (ns % 1_000_000_000) as libc::c_long,
        }
    }

    /// Block until `until` (or a little after); returns at once if it has passed.
    fn sleep_until(&self, until: Instant) {
        let now = Instant::now();
        if until <= now {
            return;
        }
        match self.setup.wait {
            Wait::Sleep => std::thread::sleep(until - now),
            Wait::Nanosleep => {
                let ts = self.timespec(until);
                // SAFETY: valid timespec pointer; a null remainder is allowed with
                // TIMER_ABSTIME. Interrupted by a signal: sleep again to the same time.
                while unsafe {
                    libc::clock_nanosleep(
                        libc::CLOCK_MONOTONIC,
                        libc::TIMER_ABSTIME,
                        &ts,
                        std::ptr::null_mut(),
                    )
                } == libc::EINTR
                {}
            }
            Wait::Timerfd => {
                let Some(fd) = self.timerfd else { return };
                let spec = libc::itimerspec {
                    it_interval: libc::timespec {
                        tv_sec: 0,
                        tv_nsec: 0,
                    },
                    it_value: self.timespec(until),
                };
                let mut expirations = 0u64;
                // SAFETY: fd is our timerfd; valid pointers; the read is 8 bytes into a u64.
                // Interrupted by a signal: read again (the timer stays armed).
                unsafe {
                    libc::timerfd_settime(fd, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut());
                    while libc::read(fd, (&mut expirations as *mut u64).cast(), 8) < 0
                        && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR)
                    {
                    }
                }
            }
        }
    }

    /// Wait to `deadline`: block until [`TickSetup::spin`] before it, then spin, giving up
    /// early when `cancel` turns true (checked after the block and while spinning).
    /// Returns false when cancelled.
    fn wait(&self, deadline: Instant, cancel: impl Fn() -> bool) -> bool {
        if let Some(until) = deadline.checked_sub(self.setup.spin) {
            self.sleep_until(until);
        }
        while Instant::now() < deadline {
            if cancel() {
                return false;
            }
            std::hint::spin_loop();
        }
        !cancel()
    }
}

impl Drop for Waiter {
    fn drop(&mut self) {
        if let Some(fd) = self.timerfd {
            // SAFETY: our own fd, closed once.
            unsafe { libc::close(fd) };
        }
    }
}

/// Handle of a tick thread.
pub struct TickThread {
    stop: Arc<AtomicBool>,
    skipped: Arc<AtomicU64>,
    report: TickReport,
    handle: Option<JoinHandle<()>>,
}

impl TickThread {
    /// What the thread got of its [`TickSetup`].
    pub fn report(&self) -> &TickReport {
        &self.report
    }

    /// Stop the thread; returns the deadlines it overran by more than a period and
    /// skipped (always 0 for the pose clock's fallback, whose deadline follows the last
    /// tick).
    pub fn stop(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        self.skipped.load(Ordering::Relaxed)
    }
}

impl Drop for TickThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Start a thread named `name` that applies `setup` to itself, reports what it got, then
/// runs `body` with its waiter until `stop`.
fn spawn_with(
    name: &str,
    setup: TickSetup,
    body: impl FnOnce(&Waiter, &AtomicBool, &AtomicU64) + Send + 'static,
) -> std::io::Result<TickThread> {
    let stop = Arc::new(AtomicBool::new(false));
    let skipped = Arc::new(AtomicU64::new(0));
    let (s, k) = (stop.clone(), skipped.clone());
    let (report_tx, report_rx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            let report = apply(setup);
            let waiter = Waiter::new(setup);
            let _ = report_tx.send(waiter.as_ref().map(|_| report).map_err(|e| e.kind()));
            if let Ok(w) = waiter {
                body(&w, &s, &k);
            }
        })?;
    let report = report_rx
        .recv()
        .map_err(|_| std::io::Error::other("the tick thread ended before it started"))?
        .map_err(|kind| std::io::Error::new(kind, "creating the tick thread's timer"))?;
    Ok(TickThread {
        stop,
        skipped,
        report,
        handle: Some(handle),
    })
}

/// Start the monotonic tick thread with period `period` and the default [`TickSetup`],
/// publishing into `tx`.
pub fn spawn_monotonic(
    period: Duration,
    tx: watch::Sender<Option<Tick>>,
) -> std::io::Result<TickThread> {
    spawn_monotonic_with(period, TickSetup::default(), move |t| {
        tx.send(Some(t)).is_ok()
    })
}

/// Start a monotonic tick thread with `setup`, handing every tick to `emit` (on the tick
/// thread; it returns false to stop the thread). The bench measures the options with it.
pub fn spawn_monotonic_with(
    period: Duration,
    setup: TickSetup,
    mut emit: impl FnMut(Tick) -> bool + Send + 'static,
) -> std::io::Result<TickThread> {
    spawn_with("scratchteam-tick", setup, move |waiter, stop, skipped| {
        let start = Instant::now() + period;
        let period_us = period.as_micros() as u64;
        let mut k: u64 = 0;
        while !stop.load(Ordering::Relaxed) {
            let deadline = start + Duration::from_micros(k * period_us);
            waiter.wait(deadline, || false);
            let emitted = Instant::now();
            let tick = Tick {
                index: k,
                deadline,
                lateness: emitted - deadline,
                time_us: k * period_us,
                fresh: true,
                by_pose: false,
            };
            if !emit(tick) {
                break; // nobody listens any more
            }
            k += 1;
            // Overran by more than a whole period: skip to the next deadline in the
            // future rather than firing a burst.
            let behind = (Instant::now().saturating_duration_since(start).as_micros() as u64)
                / period_us.max(1);
            if behind > k {
                skipped.fetch_add(behind - k, Ordering::Relaxed);
                k = behind;
            }
        }
    })
}

/// `Clock::Pose`: how long after the period without a pose the fallback ticks. A pose
/// stream from a clock a little slower than ours (the shim's 200 Hz measured 199.9 Hz)
/// arrives a few microseconds after each 5 ms: without this margin the deadline would
/// tick just before every pose, and the pose would wait a whole period for the next.
pub const POSE_GRACE: Duration = Duration::from_millis(1);

/// `Clock::Pose`: a pose arriving sooner than this fraction of the period after the last
/// tick does not tick (it is stored; the next tick uses it): two poses in one burst, or
/// a late pose just after the fallback ticked, do not make two steps of the controller
/// a few microseconds apart.
pub const POSE_MIN_SPACING: f64 = 0.5;

/// The pose-aligned tick source (`Clock::Pose`), shared by the mocap receive task and
/// the fallback thread. Whoever claims a tick first (a compare-and-swap on the last
/// tick's time) makes it, so a pose and the fallback never both tick for one period.
#[derive(Debug)]
pub struct PoseClock {
    start: Instant,
    period: Duration,
    /// Time of the last tick since `start` [ns] (`u64::MAX`: none yet).
    last_ns: AtomicU64,
    next_index: AtomicU64,
    /// Ticks the fallback made (no pose in time).
    fallbacks: AtomicU64,
    /// Poses that came sooner than [`POSE_MIN_SPACING`] after a tick.
    too_soon: AtomicU64,
    /// Intervals between consecutive ticks, for the report.
    intervals: Mutex<crate::hist::Histogram>,
}

impl PoseClock {
    pub fn new(period: Duration) -> Arc<Self> {
        Arc::new(Self {
            start: Instant::now(),
            period,
            last_ns: AtomicU64::new(u64::MAX),
            next_index: AtomicU64::new(0),
            fallbacks: AtomicU64::new(0),
            too_soon: AtomicU64::new(0),
            intervals: Mutex::new(crate::hist::Histogram::default()),
        })
    }

    fn ns(&self, at: Instant) -> u64 {
        at.saturating_duration_since(self.start).as_nanos() as u64
    }

    /// Claim the tick at `at_ns` if the last tick is still `prev`.
    fn claim(&self, prev: u64, at_ns: u64) -> Option<u64> {
        self.last_ns
            .compare_exchange(prev, at_ns, Ordering::AcqRel, Ordering::Acquire)
            .ok()?;
        if prev != u64::MAX {
            self.intervals
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .record_duration(Duration::from_nanos(at_ns.saturating_sub(prev)));
        }
        Some(self.next_index.fetch_add(1, Ordering::Relaxed))
    }

    /// A mocap pose was received at `received` (and stored): its tick, unless the last
    /// tick was less than [`POSE_MIN_SPACING`] periods ago.
    pub fn on_pose(&self, received: Instant) -> Option<Tick> {
        let at = self.ns(received);
        let prev = self.last_ns.load(Ordering::Acquire);
        let spacing = self.period.mul_f64(POSE_MIN_SPACING).as_nanos() as u64;
        if prev != u64::MAX && at < prev.saturating_add(spacing) {
            self.too_soon.fetch_add(1, Ordering::Relaxed);
            return None;
        }
        let index = self.claim(prev, at)?;
        Some(Tick {
            index,
            deadline: received,
            lateness: Duration::ZERO,
            time_us: at / 1_000,
            fresh: true,
            by_pose: true,
        })
    }

    /// Ticks the fallback made because no pose came in time.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks.load(Ordering::Relaxed)
    }

    /// Poses that did not tick because they came too soon after the last tick.
    pub fn too_soon(&self) -> u64 {
        self.too_soon.load(Ordering::Relaxed)
    }

    /// Intervals between consecutive ticks of either kind [us].
    pub fn intervals(&self) -> crate::hist::Stats {
        self.intervals
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .stats()
    }
}

/// Start the fallback thread of `clock` with the default [`TickSetup`]: a tick at
/// [`POSE_GRACE`] past the period after the last tick, when no pose made one by then (the
/// first one a period after start). A missing pose never stops the motor stream; the
/// pose-staleness failsafe judges the pose as on any clock.
pub fn spawn_pose_fallback(
    clock: Arc<PoseClock>,
    tx: watch::Sender<Option<Tick>>,
) -> std::io::Result<TickThread> {
    spawn_with(
        "scratchteam-pose-fallback",
        TickSetup::default(),
        move |waiter, stop, _| {
            let after = clock.period + POSE_GRACE;
            while !stop.load(Ordering::Relaxed) {
                let prev = clock.last_ns.load(Ordering::Acquire);
                let deadline = if prev == u64::MAX {
                    clock.start + clock.period
                } else {
                    clock.start + Duration::from_nanos(prev) + after
                };
                let moved = || clock.last_ns.load(Ordering::Acquire) != prev;
                if !waiter.wait(deadline, moved) {
                    continue; // a pose ticked: wait for the new deadline
                }
                let Some(index) = clock.claim(prev, clock.ns(deadline)) else {
                    continue;
                };
                clock.fallbacks.fetch_add(1, Ordering::Relaxed);
                let tick = Tick {
                    index,
                    deadline,
                    lateness: Instant::now().saturating_duration_since(deadline),
                    time_us: clock.ns(deadline) / 1_000,
                    fresh: true,
                    by_pose: false,
                };
                if tx.send(Some(tick)).is_err() {
                    break;
                }
            }
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(rx: &mut watch::Receiver<Option<Tick>>, n: usize) -> Vec<Tick> {
        let mut ticks = Vec::new();
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        rt.block_on(async {
            while ticks.len() < n {
                rx.changed().await.unwrap();
                if let Some(t) = *rx.borrow_and_update() {
                    ticks.push(t);
                }
            }
        });
        ticks
    }

    #[test]
    fn ticks_on_absolute_deadlines() {
        let (tx, mut rx) = watch::channel(None);
        let thread = spawn_monotonic(Duration::from_millis(5), tx).unwrap();
        let ticks = collect(&mut rx, 40);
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
        assert!(ticks.iter().all(|t| t.fresh && !t.by_pose));
    }

    fn setup(wait: Wait) -> TickSetup {
        TickSetup {
            wait,
            spin: Duration::from_micros(50),
            // When permitted, so that the machine's load does not decide the test.
            fifo: true,
            mlock: false,
            cpu: None,
        }
    }

    #[test]
    fn every_wait_wakes_at_the_absolute_time_not_before() {
        for wait in [Wait::Sleep, Wait::Nanosleep, Wait::Timerfd] {
            let w = Waiter::new(setup(wait)).unwrap();
            for ms in [1, 3, 7] {
                let until = Instant::now() + Duration::from_millis(ms);
                w.sleep_until(until);
                let woke = Instant::now();
                assert!(woke >= until, "{wait:?}: woke {:?} early", until - woke);
                assert!(
                    woke - until < Duration::from_millis(500),
                    "{wait:?}: woke {:?} late",
                    woke - until
                );
            }
        }
    }

    #[test]
    fn every_wait_keeps_the_deadlines() {
        for wait in [Wait::Sleep, Wait::Nanosleep, Wait::Timerfd] {
            let seen = Arc::new(Mutex::new(Vec::new()));
            let s = seen.clone();
            let period = Duration::from_millis(2);
            let thread = spawn_monotonic_with(period, setup(wait), move |t| {
                s.lock().unwrap().push(t);
                true
            })
            .unwrap();
            assert_ne!(thread.report().fifo, Privilege::NotAsked);
            std::thread::sleep(Duration::from_millis(100));
            thread.stop();
            let ticks = seen.lock().unwrap().clone();
            assert!(
                ticks.len() >= 20,
                "{wait:?}: {} ticks in 100 ms",
                ticks.len()
            );
            for w in ticks.windows(2) {
                let n = (w[1].index - w[0].index) as u32;
                assert_eq!(w[1].deadline - w[0].deadline, period * n, "{wait:?}");
            }
            let mut late: Vec<_> = ticks.iter().map(|t| t.lateness).collect();
            late.sort();
            let median = late[late.len() / 2];
            assert!(
                median < Duration::from_millis(1),
                "{wait:?}: median {median:?}"
            );
        }
    }

    #[test]
    fn a_refused_privilege_is_reported_with_the_reason() {
        let r = TickReport {
            setup: TickSetup::default(),
            fifo: Privilege::Refused(
                "sched_setscheduler(SCHED_FIFO): Operation not permitted".into(),
            ),
            mlock: Privilege::NotAsked,
            cpu: Privilege::NotAsked,
        };
        let line = r.describe();
        assert!(
            line.starts_with("absolute clock_nanosleep, spin 100 us"),
            "{line}"
        );
        assert!(
            line.contains("SCHED_FIFO 10: refused (sched_setscheduler"),
            "{line}"
        );
    }

    #[test]
    fn poses_tick_and_the_fallback_fills_a_gap() {
        let period = Duration::from_millis(5);
        let clock = PoseClock::new(period);
        let (tx, mut rx) = watch::channel(None);
        let thread = spawn_pose_fallback(clock.clone(), tx).unwrap();
        // The first fallback comes a period after start (no pose yet).
        let first = collect(&mut rx, 1)[0];
        assert!(!first.by_pose);
        // A pose a tenth of a period after it is too soon; one past the spacing (half a
        // period) ticks, at its arrival.
        assert_eq!(clock.on_pose(first.deadline + period / 10), None);
        assert_eq!(clock.too_soon(), 1);
        let received = first.deadline + period * 3 / 5;
        let t = clock
            .on_pose(received)
            .expect("a pose past the spacing ticks");
        assert!(t.by_pose && t.deadline == received && t.index == first.index + 1);
        // No pose afterwards: the fallback ticks a period plus the grace after it.
        let next = collect(&mut rx, 1)[0];
        assert!(!next.by_pose);
        assert_eq!(next.index, t.index + 1);
        let gap = next.deadline - received;
        assert!(
            gap.abs_diff(period + POSE_GRACE) < Duration::from_micros(1),
            "{gap:?}"
        );
        thread.stop();
        assert!(clock.fallbacks() >= 2);
        assert!(clock.intervals().count >= 2);
    }
}
