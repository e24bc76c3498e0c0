//! The per-robot task and the writer's barrier. A robot task owns exactly one
//! `RobotController` (its parameters, its integrator, its u0 filter) and reads only the
//! snapshot every robot of the tick receives (`decide::snapshot`); it shares no mutable state
//! with anyone.

use std::cmp::Ordering as Cmp;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use control::{RobotController, RobotStep};
use tokio::sync::{Notify, broadcast, mpsc};

pub(crate) use decide::snapshot::{RobotCmd, Snapshot};

/// One robot's answer to one tick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RobotResult {
    pub tick: u64,
    /// Hosted index.
    pub robot: usize,
    pub step: RobotStep,
}

/// Bits of [`Answers`]' state that count the answers (up to 64 robots).
const COUNT_BITS: u32 = 7;

/// The barrier that wakes the writer once per tick: each robot task reports here after it
/// sent its result, and the last of the tick's answers wakes the writer (instead of every
/// result waking it, each wait armed with a timer). An answer to an older tick than the
/// newest answered (a robot that fell behind) wakes the writer too: the writer settles its
/// results again, a spurious wake costs one look. A wake with nobody waiting is kept for
/// the writer's next wait (a [`Notify`] permit), so none is lost.
#[derive(Debug)]
pub(crate) struct Answers {
    robots: u64,
    /// (newest tick answered << COUNT_BITS) | answers to it.
    state: AtomicU64,
    notify: Notify,
}

impl Answers {
    pub fn new(robots: usize) -> Self {
        Self {
            robots: robots as u64,
            state: AtomicU64::new(0),
            notify: Notify::new(),
        }
    }

    /// A robot answered tick `tick`.
    pub fn answered(&self, tick: u64) {
        let mut cur = self.state.load(Ordering::Acquire);
        loop {
            let count = match (cur >> COUNT_BITS).cmp(&tick) {
                Cmp::Equal => (cur & ((1 << COUNT_BITS) - 1)) + 1,
                Cmp::Less => 1,
                Cmp::Greater => return self.notify.notify_one(),
            };
            let next = (tick << COUNT_BITS) | count;
            match self
                .state
                .compare_exchange_weak(cur, next, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => {
                    if count >= self.robots {
                        self.notify.notify_one();
                    }
                    return;
                }
                Err(now) => cur = now,
            }
        }
    }

    /// Wait for the next wake (or the permit of one that came while nobody waited).
    pub async fn wait(&self) {
        self.notify.notified().await;
    }
}

fn apply(ctl: &mut RobotController, id: u32, cmd: RobotCmd) {
    match cmd {
        RobotCmd::LatchU0 => {
            ctl.latch_u0();
            tracing::info!("robot {id}: u0 latched at {:.3} N", ctl.u0());
        }
        RobotCmd::SetFailed(f) => {
            ctl.set_failed(f);
            tracing::info!(
                "robot {id}: {}",
                if f { "failed (0 N)" } else { "restored" }
            );
        }
    }
}

pub(crate) async fn robot_task(
    robot: usize,
    id: u32,
    mut ctl: RobotController,
    mut snapshots: broadcast::Receiver<Arc<Snapshot>>,
    mut cmds: mpsc::UnboundedReceiver<RobotCmd>,
    results: mpsc::Sender<RobotResult>,
    answers: Arc<Answers>,
) {
    loop {
        tokio::select! {
            biased;
            Some(cmd) = cmds.recv() => apply(&mut ctl, id, cmd),
            snap = snapshots.recv() => match snap {
                Ok(s) => {
                    // Requests that arrived with this tick are applied before it.
                    while let Ok(cmd) = cmds.try_recv() {
                        apply(&mut ctl, id, cmd);
                    }
                    if s.last {
                        return;
                    }
                    if let (true, Some(e)) = (s.flying, s.error.as_ref()) {
                        let step = ctl.step_detailed(e);
                        let r = RobotResult { tick: s.tick.index, robot, step };
                        if results.send(r).await.is_err() {
                            return;
                        }
                        answers.answered(r.tick);
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::warn!("robot {id}: fell {n} snapshots behind");
                }
                Err(broadcast::error::RecvError::Closed) => return,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    async fn woken(a: &Answers) -> bool {
        tokio::time::timeout(Duration::from_millis(20), a.wait())
            .await
            .is_ok()
    }

    #[tokio::test(flavor = "current_thread")]
    async fn the_last_answer_of_a_tick_wakes_the_writer_once() {
        let a = Answers::new(3);
        a.answered(5);
        a.answered(5);
        assert!(!woken(&a).await, "two of three answered");
        a.answered(5);
        assert!(woken(&a).await);
        assert!(!woken(&a).await, "one wake per tick");
        // A new tick counts from one again.
        a.answered(6);
        a.answered(6);
        assert!(!woken(&a).await);
        a.answered(6);
        assert!(woken(&a).await);
    }

    #[tokio::test(flavor = "current_thread")]
    async fn an_answer_to_an_older_tick_wakes_the_writer() {
        let a = Answers::new(2);
        a.answered(8);
        a.answered(7);
        assert!(woken(&a).await, "a robot behind: the writer looks again");
        a.answered(8);
        assert!(woken(&a).await, "tick 8 complete");
    }
}
