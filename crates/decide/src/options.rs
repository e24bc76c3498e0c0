//! How the daemon ticks and meets PX4: the clock choice and the handshake's timing, the
//! options the decisions read (the rest of `fly`'s options stay in the daemon).

use std::time::Duration;

/// Where ticks come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// A dedicated OS thread: absolute 5 ms deadlines, sleep until ~200 us before each,
    /// then spin (real flight, `sitl --realtime`).
    Monotonic,
    /// One tick per HIGHRES_IMU with a new time stamp from PX4 (lockstep with the SITL
    /// shim); the tick's time is that stamp.
    Link,
    /// One tick on the arrival of each mocap pose (ODOMETRY / ATT_POS_MOCAP), with a
    /// deadline a period (+ `clock::POSE_GRACE`) after the last tick as the fallback when
    /// a pose is late (real flight and `sitl --realtime`, with the mocap at the control
    /// rate; docs/daemon.md, "Tick sources").
    Pose,
}

impl Clock {
    pub fn name(self) -> &'static str {
        match self {
            Clock::Monotonic => "monotonic",
            Clock::Link => "link",
            Clock::Pose => "pose",
        }
    }

    /// Ticks in wall time (monotonic, pose), not in the sender's (link, lockstep).
    pub fn real_time(self) -> bool {
        matches!(self, Clock::Monotonic | Clock::Pose)
    }
}

/// Timing of the offboard/arm handshake with PX4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandshakeOptions {
    /// How long the motor stream must have been running before DO_SET_MODE is sent
    /// (PX4 wants about a second of setpoints before it switches to OFFBOARD).
    pub warmup: Duration,
    /// How long to wait for PX4's COMMAND_ACK of one attempt.
    pub step_timeout: Duration,
    /// Attempts per step (DO_SET_MODE, then ARM) before the arm request fails.
    pub attempts: u32,
}

impl Default for HandshakeOptions {
    fn default() -> Self {
        Self {
            warmup: Duration::from_secs(1),
            step_timeout: Duration::from_secs(1),
            attempts: 3,
        }
    }
}

/// The MAVLink system id the daemon speaks as by default: PX4's (it is PX4's companion).
pub const DEFAULT_SYSTEM_ID: u8 = 1;

/// The mocap bridge's MAVLink system id by default.
pub const DEFAULT_MOCAP_SYSTEM: u8 = 200;

/// Which sources must sign their frames when the daemon has a key (`--require-signed`;
/// what the daemon then applies is every source not in [`AllowUnsigned`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RequireSigned {
    /// PX4's frames (our system, component 1).
    pub px4: bool,
    /// The mocap bridge's poses.
    pub mocap: bool,
    /// The ground stations' commands, references and heartbeats (always, with a key,
    /// unless `--allow-unsigned gcs`).
    pub gcs: bool,
}

impl RequireSigned {
    pub fn any(self) -> bool {
        self.px4 || self.mocap || self.gcs
    }

    /// The sources it names ("px4", "mocap", "gcs").
    pub fn names(self) -> Vec<&'static str> {
        [(self.px4, "px4"), (self.mocap, "mocap"), (self.gcs, "gcs")]
            .into_iter()
            .filter_map(|(on, name)| on.then_some(name))
            .collect()
    }

    /// What either requires: `--require-signed` joined with the team config's
    /// `[security] require_signed`.
    pub fn join(self, config: &team::SecurityConfig) -> Self {
        let has = |s| config.require_signed.contains(&s);
        Self {
            px4: self.px4 || has(team::SignedSource::Px4),
            mocap: self.mocap || has(team::SignedSource::Mocap),
            gcs: self.gcs,
        }
    }
}

/// The sources that may send unsigned frames although the daemon has a key
/// (`fly --allow-unsigned px4,mocap,gcs`): the operator's named opt-outs of the secure
/// default, each logged as a warning at start and listed in the report.
pub type AllowUnsigned = RequireSigned;
