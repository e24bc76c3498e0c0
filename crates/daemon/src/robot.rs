//! The broadcast snapshot and the per-robot task. A robot task owns exactly one
//! `RobotController` (its parameters, its integrator, its u0 filter) and reads only the
//! snapshot every robot of the tick receives; it shares no mutable state with anyone.

use std::sync::Arc;
use std::time::Instant;

use control::{BroadcastError, Reference, RobotController, RobotStep};
use link::Endpoint;
use tokio::sync::{broadcast, mpsc};

use crate::clock::Tick;

/// One tick's snapshot: the same value for every hosted robot and the writer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Snapshot {
    pub tick: Tick,
    /// Controllers run and PX4 is told "armed" (offboard + arm acknowledged).
    pub flying: bool,
    /// The broadcast error (eq. (error)); set whenever `flying`.
    pub error: Option<BroadcastError>,
    /// The reference `error` is taken against (for the controller record).
    pub reference: Option<Reference>,
    /// Failed flag per hosted robot (bit = hosted index): forced to 0 N at the actuator.
    pub failed: u64,
    /// Where the motor message goes: PX4's link and address.
    pub px4: Option<(usize, Endpoint)>,
    /// When the snapshot was built (compute time is measured from here).
    pub built: Instant,
    /// The last snapshot of the run (shutdown): the writer sends zeros and stops.
    pub last: bool,
}

/// Requests to a robot task, applied between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RobotCmd {
    LatchU0,
    SetFailed(bool),
}

/// One robot's answer to one tick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RobotResult {
    pub tick: u64,
    /// Hosted index.
    pub robot: usize,
    pub step: RobotStep,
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
