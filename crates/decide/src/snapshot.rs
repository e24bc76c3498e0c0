//! What the core hands the robot tasks and the writer: one tick's [`Snapshot`], and the
//! requests to a robot task ([`RobotCmd`]).

use std::time::Instant;

use control::{BroadcastError, Reference};
use link::Endpoint;

use crate::tick::Tick;

/// One tick's snapshot: the same value for every hosted robot and the writer.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    pub tick: Tick,
    /// Controllers run and PX4 is told "armed" (offboard + arm acknowledged).
    pub flying: bool,
    /// The broadcast error (eq. (error)); set whenever `flying`.
    pub error: Option<BroadcastError>,
    /// The reference `error` is taken against (for the controller record).
    pub reference: Option<Reference>,
    /// Failed flag per hosted robot (bit = hosted index): forced to 0 N at the actuator.
    pub failed: u64,
    /// Where the motor message goes: PX4's link and address; `None` while the daemon is
    /// idle (no motor stream: PX4 gets no offboard signal from an idle daemon).
    pub px4: Option<(usize, Endpoint)>,
    /// When the snapshot was built (compute time is measured from here).
    pub built: Instant,
    /// The last snapshot of the run (shutdown): the writer sends zeros and stops.
    pub last: bool,
}

/// Requests to a robot task, applied between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotCmd {
    LatchU0,
    SetFailed(bool),
}
