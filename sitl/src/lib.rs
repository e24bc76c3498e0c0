//! # `sitl`: the SITL shim
//!
//! The nonlinear team plant (`scenario::Flight` over `sim::Plant`) behind a PX4-like
//! MAVLink face (system 1, component 1) plus a mocap bridge (system 200, component 197),
//! so that `scratchteam fly` can be rehearsed over real MAVLink on real sockets.
//! The contract with the daemon is `docs/sitl.md`.
//!
//! - [`motors`]: motor messages -> per-robot commands (merged, NaN = "not mine") -> newtons;
//! - [`vehicle`]: which command PX4 would accept when;
//! - [`streams`]: realtime stream rates;
//! - [`faults`]: link faults per stream (loss, latency, jitter, duplicates, reordering,
//!   drop-outs) from a faults file; `link_faults`: the fault channel of every stream;
//! - [`dds_face`]: PX4's uXRCE-DDS face (`--px4 dds`);
//! - `outbound`: the state messages of a step, the PX4 heartbeat, the stamps;
//! - [`px4_face`]: the telemetry and autopilot commands standard clients (MAVSDK, QGC,
//!   MAVProxy) expect; [`params`]: the PX4 parameters the shim keeps;
//! - [`run`] / [`run_full`]: the shim itself, lockstep or realtime.
//!
//! All frame conversion happens in `link` (`link::encode` builds every outbound message
//! from paper-frame values).

pub mod dds_face;
mod error;
pub mod faults;
#[cfg(test)]
mod fixtures;
mod link_faults;
pub mod motors;
mod outbound;
pub mod params;
pub mod px4_face;
mod shim;
pub mod streams;
pub mod vehicle;

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use serde::Serialize;

pub use error::Error;

/// Default offboard link (the daemon's side, PX4's 14540).
pub const DEFAULT_MAVLINK: [&str; 1] = ["udpout:127.0.0.1:14540"];
/// Default ground-station link (PX4's 14550).
pub const DEFAULT_GCS: [&str; 1] = ["udpout:127.0.0.1:14550"];
/// The PX4 face.
pub const PX4_SYSTEM: u8 = 1;
pub const PX4_COMPONENT: u8 = link::MAV_COMP_ID_AUTOPILOT1;
/// The mocap bridge (`MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY`).
pub const MOCAP_SYSTEM: u8 = 200;
pub const MOCAP_COMPONENT: u8 = 197;
/// A motor stream is live while its last message is younger than this (wall clock): the
/// default of the COM_OF_LOSS_T parameter ([`params`]).
pub const STREAM_TIMEOUT: Duration = Duration::from_millis(500);
/// Lockstep: the frozen t = 0 state is republished this often before the team is armed.
/// A daemon's handshake advances on the ticks this makes, so it bounds how far apart the
/// handshakes of a team's daemons end (in lockstep the plant flies a later daemon's robots
/// on its warm-up zeros for that long: at 20 ms a two-daemon rectangle tipped over).
pub const FROZEN_REPUBLISH: Duration = Duration::from_millis(5);

/// How the plant's clock relates to the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Step, publish, wait for that step's commands from every robot channel, repeat.
    Lockstep,
    /// One control period per control period of wall time, with the latest commands.
    Realtime,
}

/// What the shim is asked to do.
#[derive(Debug, Clone)]
pub struct SitlOptions {
    /// Scenario file (`sitl/scenarios/*.toml`).
    pub scenario: PathBuf,
    /// Offboard MAVLink addresses in rust-mavlink syntax: their motor messages drive the
    /// plant. Each carries both the PX4 face and the mocap bridge on one socket. Default
    /// [`DEFAULT_MAVLINK`].
    pub mavlink: Vec<String>,
    /// Ground-station addresses: the PX4 face and the mocap bridge too, but motor
    /// messages on them are ignored (PX4's offboard rule). Default [`DEFAULT_GCS`].
    pub gcs: Vec<String>,
    pub mode: Mode,
    /// The motor message the daemon is configured for. HIL_ACTUATOR_CONTROLS is always
    /// read; SET_ACTUATOR_CONTROL_TARGET is read with this base group (0 for HIL).
    pub output: link::MotorOutput,
    /// ODOMETRY rate of the mocap bridge in realtime [Hz] (lockstep: every step).
    pub mocap_rate_hz: f64,
    /// Leave the scenario's robot failures (and restores) out: a ground station injects
    /// them over MAVLink instead.
    pub skip_scenario_failures: bool,
    /// Lockstep: how long to wait for a step's commands before flying the last ones.
    pub lockstep_timeout: Duration,
    /// Directory for summary.json, timeseries.csv and sitl_report.json.
    pub out: Option<PathBuf>,
    /// RK4 step of the plant [s].
    pub rk4_step: f64,
    /// MAVLink 2 signing key file (64 hex characters, docs/security.md): sign everything
    /// sent, and take only frames signed with this key (and fresh) from every link.
    pub signing_key: Option<PathBuf>,
    /// Record every MAVLink frame of every link (both faces) here (`.tlog`).
    pub tlog: Option<PathBuf>,
    /// Link faults per stream (`--faults FILE`, [`faults::FaultConfig::load`]), applied
    /// from the first step on; `None`: a clean link.
    pub faults: Option<faults::FaultConfig>,
    /// `--px4 dds`: PX4's flight side (status, commands, motors) on DDS as well as the
    /// MAVLink streams ([`dds_face`]).
    pub dds: Option<dds_face::DdsFaceOptions>,
}

impl Default for SitlOptions {
    fn default() -> Self {
        Self {
            scenario: PathBuf::new(),
            mavlink: DEFAULT_MAVLINK.iter().map(|s| s.to_string()).collect(),
            gcs: DEFAULT_GCS.iter().map(|s| s.to_string()).collect(),
            mode: Mode::Lockstep,
            output: link::MotorOutput::HilActuatorControls,
            mocap_rate_hz: 200.0,
            skip_scenario_failures: false,
            lockstep_timeout: Duration::from_secs(2),
            out: None,
            rk4_step: sim::DEFAULT_STEP,
            signing_key: None,
            tlog: None,
            faults: None,
            dds: None,
        }
    }
}

impl SitlOptions {
    /// The defaults for `scenario`.
    pub fn new(scenario: impl Into<PathBuf>) -> Self {
        Self {
            scenario: scenario.into(),
            ..Self::default()
        }
    }
}

/// Motor messages (SET_ACTUATOR_CONTROL_TARGET / HIL_ACTUATOR_CONTROLS) seen.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MotorCounts {
    pub received: u64,
    /// At least one robot took its command from it.
    pub applied: u64,
    /// Nothing taken: every team channel NaN, or all stale (older than the robots' commands).
    pub ignored: u64,
    /// SET_ACTUATOR_CONTROL_TARGET addressed to another system or component.
    pub not_for_us: u64,
    /// Channels left alone because the robot already had a newer command.
    pub stale_channels: u64,
    /// Motor messages that came in on a ground-station link (ignored).
    pub from_gcs_link: u64,
}

/// COMMAND_LONGs seen.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CommandCounts {
    /// Addressed to the PX4 face (or broadcast) and answered.
    pub received: u64,
    pub accepted: u64,
    pub denied: u64,
    pub unsupported: u64,
    /// Addressed to someone else (e.g. the daemon): not answered.
    pub not_for_us: u64,
}

/// A failure injected over MAVLink (MAV_CMD_INJECT_FAILURE).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InjectedFailure {
    /// Simulated time when it took effect [s].
    pub time_s: f64,
    pub robot: u32,
    /// `true`: motor off; `false`: restored.
    pub off: bool,
}

/// sitl_report.json: what the shim saw, beside the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SitlReport {
    pub mode: Mode,
    /// Control periods flown (after arming).
    pub steps: u64,
    /// Lockstep steps flown with the last commands because not every robot channel
    /// carried that step's stamp within `lockstep_timeout`.
    pub missed_steps: u64,
    /// Realtime steps that started more than a control period late (schedule reset).
    pub late_steps: u64,
    /// Wall time from arming to the end [s].
    pub flight_wall_time_s: f64,
    /// Simulated time flown [s].
    pub flight_sim_time_s: f64,
    pub steps_per_second: f64,
    pub motor_messages: MotorCounts,
    pub commands: CommandCounts,
    /// Messages that failed `link::decode` (implausible or non-finite fields).
    pub undecodable_messages: u64,
    /// Frames the links skipped (bad CRC / unknown id / garbage / MAVLink 1) as counted
    /// by `link`.
    pub skipped_frames: u64,
    /// MAVLink 1 frames received (among the skipped ones): never acted on.
    pub mavlink1_frames: u64,
    /// Times the motor stream was lost while flying (each disarmed the vehicle).
    pub stream_losses: u64,
    pub injected_failures: Vec<InjectedFailure>,
    /// Simulated time of the first arming and of the last disarm [s].
    pub armed_at_s: Option<f64>,
    pub disarmed_at_s: Option<f64>,
    /// The run was ended by the shutdown future before the scenario was over.
    pub interrupted: bool,
    /// What the link faults did, per stream (counted for every stream, faults or not).
    pub faults: faults::FaultReport,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct SitlRun {
    pub summary: scenario::Summary,
    pub report: SitlReport,
    pub samples: Vec<scenario::Sample>,
}

/// Runs the shim until the scenario is over (duration flown or crash) or `shutdown`
/// completes, writes `summary.json`, `timeseries.csv` and `sitl_report.json` into
/// `opts.out`, and returns the summary (the same fields as `scratchteam sim`).
pub async fn run(
    opts: SitlOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<scenario::Summary, Error> {
    Ok(run_full(opts, shutdown).await?.summary)
}

/// [`run`], returning the report and the recorded samples too.
pub async fn run_full(
    opts: SitlOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<SitlRun, Error> {
    shim::run(opts, shutdown).await
}
