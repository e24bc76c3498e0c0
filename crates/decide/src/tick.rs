//! The control tick as a value: every tick source of the daemon makes the same [`Tick`].

use std::time::{Duration, Instant};

/// One control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Counts from 0.
    pub index: u64,
    /// The instant the tick is for: the deadline (monotonic, a pose clock's fallback), the
    /// pose's arrival (pose clock) or the IMU's arrival (link).
    pub deadline: Instant,
    /// Emission minus deadline (zero for pose and link ticks).
    pub lateness: Duration,
    /// The tick's time stamp [us]: time since start (monotonic, pose) or the IMU stamp
    /// (link); motor messages carry it.
    pub time_us: u64,
    /// False for a link tick that repeats the last IMU stamp (the shim republishing the
    /// frozen t = 0 state before arming): used only to keep the pre-flight stream alive.
    pub fresh: bool,
    /// Made by a mocap pose's arrival (`Clock::Pose`): `deadline` is the pose's receive
    /// instant, so "deadline to motor message sent" is pose-in to command-out.
    pub by_pose: bool,
}
