//! The flight thread: the core's shell, the robot tasks and the actuator writer on one
//! current-thread runtime of a thread of their own, so that a tick's snapshot, the ten
//! robot steps, the gathering and the motor message never cross a thread. The receive
//! tasks stay on the caller's (multi-thread) runtime and reach the shell through its event
//! channel and the latest-state store; the links' sockets stay registered with that
//! runtime, which keeps polling them.
//!
//! On the real-time clocks the thread asks for `SCHED_FIFO` at [`FLIGHT_FIFO_PRIORITY`],
//! below the tick thread's and above `--rt-workers`' receive threads: its work is bounded
//! (tens of microseconds a tick) and must not wait behind normal processes for a core.
//! `cargo bench -p daemon --bench fanout` measures this layout against the older ones
//! (docs/performance.md, "Fan-out").

use std::future::Future;

use tokio::sync::oneshot;

use crate::clock::{Privilege, fifo_for_this_thread};
use crate::error::Error;

/// `SCHED_FIFO` priority of the flight thread: below the tick thread's
/// ([`crate::clock::FIFO_PRIORITY`]), above the runtime threads' of `--rt-workers`
/// ([`crate::clock::WORKER_FIFO_PRIORITY`]).
pub const FLIGHT_FIFO_PRIORITY: i32 = 8;

/// What the flight thread asked for and got (the flight report's `flight_thread`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FlightThreadReport {
    pub fifo_priority: i32,
    /// Asked on the monotonic and pose clocks; not in lockstep.
    pub fifo: Privilege,
}

impl FlightThreadReport {
    /// One line for the log.
    pub fn describe(&self) -> String {
        match &self.fifo {
            Privilege::NotAsked => "normal priority (lockstep)".to_owned(),
            Privilege::Granted => format!("SCHED_FIFO {}: granted", self.fifo_priority),
            Privilege::Refused(e) => format!(
                "SCHED_FIFO {}: refused ({e}); it runs at normal priority",
                self.fifo_priority
            ),
        }
    }
}

/// Run the future that `make` builds on a new thread's current-thread runtime (asking for
/// `SCHED_FIFO` when `fifo`), and wait for its output without blocking the caller's
/// runtime. `make` runs on the new thread, inside its runtime, so what it spawns runs there.
pub(crate) async fn run<F, Fut>(
    fifo: bool,
    make: F,
) -> Result<(Fut::Output, FlightThreadReport), Error>
where
    F: FnOnce(FlightThreadReport) -> Fut + Send + 'static,
    Fut: Future,
    Fut::Output: Send + 'static,
{
    let (done_tx, done_rx) = oneshot::channel();
    // Not joined: it ends right after sending its result (or with its panic, which drops
    // the sender).
    std::thread::Builder::new()
        .name("scratchteam-flight".into())
        .spawn(move || {
            let report = FlightThreadReport {
                fifo_priority: FLIGHT_FIFO_PRIORITY,
                fifo: fifo_for_this_thread(fifo, FLIGHT_FIFO_PRIORITY),
            };
            let runtime = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(r) => r,
                Err(e) => {
                    let _ = done_tx.send(Err(e));
                    return;
                }
            };
            let out = runtime.block_on(make(report.clone()));
            let _ = done_tx.send(Ok((out, report)));
        })
        .map_err(Error::io("starting the flight thread"))?;
    match done_rx.await {
        Ok(Ok(out)) => Ok(out),
        Ok(Err(e)) => Err(Error::Io {
            what: "building the flight thread's runtime".into(),
            error: e,
        }),
        Err(_) => Err(Error::FlightThreadPanicked),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn runs_on_a_thread_of_its_own_and_spawns_there() {
        let caller = std::thread::current().id();
        let ((inner, spawned), report) = run(false, |_| async {
            let inner = std::thread::current().id();
            let spawned = tokio::spawn(async { std::thread::current().id() })
                .await
                .expect("task");
            (inner, spawned)
        })
        .await
        .expect("flight thread");
        assert_ne!(inner, caller);
        assert_eq!(
            spawned, inner,
            "what the future spawns runs on the flight thread"
        );
        assert_eq!(report.fifo, Privilege::NotAsked);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn a_panic_on_the_flight_thread_is_an_error() {
        let r = run(false, |_| async { panic!("boom") }).await;
        assert!(matches!(r, Err(Error::FlightThreadPanicked)), "{r:?}");
    }
}
