//! What `scratchteam fly` is told: files, links, which robots, which clock, which output.

use std::path::PathBuf;
use std::time::Duration;

use link::MotorOutput;

pub use decide::options::{AllowUnsigned, Clock, HandshakeOptions, RequireSigned};
use decide::options::{DEFAULT_MOCAP_SYSTEM, DEFAULT_SYSTEM_ID};

/// Where the daemon meets PX4 on DDS (`fly --px4 dds`).
#[derive(Debug, Clone, PartialEq)]
pub struct DdsOptions {
    /// DDS domain (PX4's UXRCE_DDS_DOM_ID).
    pub domain: u16,
    /// PX4's namespace (UXRCE_DDS_NS_IDX / `uxrce_dds_client -n`), if any.
    pub namespace: Option<String>,
    /// The PX4 release the vehicle runs: its message layouts and topic names.
    pub release: px4dds::Release,
    /// Interfaces (by address) to use besides 127.0.0.1; empty: loopback only, PX4's
    /// agent on this machine (`px4dds::transport::only_networks`).
    pub interfaces: Vec<std::net::IpAddr>,
}

/// Which way the daemon talks to PX4's flight side (docs/px4.md).
#[derive(Debug, Clone, PartialEq)]
pub enum Px4Backend {
    /// MAVLink on the first `--mavlink` link: heartbeats, COMMAND_LONG/ACK, `output`.
    Mavlink,
    /// PX4 v1.15+ over uXRCE-DDS: vehicle_status / vehicle_control_mode /
    /// vehicle_command_ack in, VehicleCommand, OffboardControlMode and ActuatorMotors
    /// out (robot channel c drives `Motor c+1`). The sensor streams and the mocap bridge
    /// stay on MAVLink.
    Dds(DdsOptions),
}

/// Options of [`crate::fly`].
#[derive(Debug, Clone)]
pub struct FlyOptions {
    /// Team config (TOML).
    pub config: PathBuf,
    /// Gain file written by `scratchteam design` (verified against `config` at start-up).
    pub gains: PathBuf,
    /// MAVLink addresses in rust-mavlink syntax; every one is opened.
    pub mavlink: Vec<String>,
    /// Robot ids this daemon hosts; `None` = every robot of the team.
    pub robots: Option<Vec<u32>>,
    pub clock: Clock,
    /// The motor-output message (docs/px4.md).
    pub output: MotorOutput,
    /// MAVLink (default) or DDS to PX4.
    pub px4: Px4Backend,
    /// The daemon's MAVLink system id (the vehicle's, shared with PX4).
    pub system_id: u8,
    /// The daemon's MAVLink component id (191 = onboard computer).
    pub component_id: u8,
    /// System id of the motion-capture bridge; pose from anyone else is ignored.
    pub mocap_system: u8,
    /// Handshake timing.
    pub handshake: HandshakeOptions,
    /// Failsafe rules in place of the team config's `[failsafe]` (docs/safety.md).
    pub failsafe: Option<team::FailsafeConfig>,
    /// Cut-off of the first-order low-pass on the differentiated body rates [Hz].
    pub angular_accel_cutoff_hz: f64,
    /// Interval of the self-measurement log lines.
    pub stats_interval: Duration,
    /// MAVLink 2 signing key file (64 hex characters, docs/security.md). With it, ground
    /// station commands (COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED) are accepted only
    /// signed with this key and fresh, and the daemon signs what it sends.
    pub signing_key: Option<PathBuf>,
    /// Systems whose COMMAND_LONG and SET_POSITION_TARGET_LOCAL_NED are accepted (with or
    /// without a key); default: the ground station, 255. PX4's ACKs and heartbeats are
    /// not commands: they are accepted from PX4's own id (the daemon's system, component 1).
    pub allowed_systems: Vec<u8>,
    /// With `signing_key`: which of PX4's and the mocap bridge's frames must be signed,
    /// explicitly (docs/security.md; with a key every source must anyway, unless it is in
    /// `allow_unsigned`); without a key, a start-up error.
    pub require_signed: RequireSigned,
    /// With `signing_key`: the sources the operator lets send unsigned frames (the
    /// secure default is none; each is a warning at start and in the report).
    pub allow_unsigned: AllowUnsigned,
    /// Record every MAVLink frame of every link here (`.tlog`, docs/operations.md).
    pub tlog: Option<PathBuf>,
    /// Write the controller's internals per tick here (CSV, docs/operations.md).
    pub controller_csv: Option<PathBuf>,
    /// Write every n-th flying tick's row of the controller CSV (1 = every tick).
    pub controller_csv_every: u32,
    /// Cap of each flight record (tlog, controller CSV) [bytes]; records beyond it are
    /// counted, not written. `None`: no cap.
    pub record_max_bytes: Option<u64>,
    /// A stop request while flying lands the team; if it is not down this long after the
    /// request, the motors are cut (docs/safety.md).
    pub stop_descent_max: Duration,
}

/// Default [`FlyOptions::stop_descent_max`]: the failsafe's own descent bound (height /
/// rate + 10 s) is 15 s from 2 m at the default 0.4 m/s; this caps it for any height.
pub const DEFAULT_STOP_DESCENT_MAX: Duration = Duration::from_secs(30);

/// Default `--allow-system`: the ground station.
pub const DEFAULT_ALLOWED_SYSTEMS: [u8; 1] = [255];

/// Default `--mavlink`: PX4 and the mocap bridge on 14540 (where `sitl` and PX4 SITL's
/// offboard link send), ground stations and `scratchteam status` / `inject` on 14541.
pub const DEFAULT_MAVLINK: [&str; 2] = ["udpin:0.0.0.0:14540", "udpin:0.0.0.0:14541"];

impl FlyOptions {
    /// Defaults for everything but the two files.
    pub fn new(config: impl Into<PathBuf>, gains: impl Into<PathBuf>) -> Self {
        Self {
            config: config.into(),
            gains: gains.into(),
            mavlink: DEFAULT_MAVLINK.iter().map(|a| a.to_string()).collect(),
            robots: None,
            clock: Clock::Monotonic,
            output: MotorOutput::ActuatorControlTarget { group: 0 },
            px4: Px4Backend::Mavlink,
            system_id: DEFAULT_SYSTEM_ID,
            component_id: link::MAV_COMP_ID_ONBOARD_COMPUTER,
            mocap_system: DEFAULT_MOCAP_SYSTEM,
            handshake: HandshakeOptions::default(),
            failsafe: None,
            angular_accel_cutoff_hz: crate::estimator::DEFAULT_CUTOFF_HZ,
            stats_interval: Duration::from_secs(10),
            signing_key: None,
            allowed_systems: DEFAULT_ALLOWED_SYSTEMS.to_vec(),
            require_signed: RequireSigned::default(),
            allow_unsigned: AllowUnsigned::default(),
            tlog: None,
            controller_csv: None,
            controller_csv_every: 1,
            record_max_bytes: None,
            stop_descent_max: DEFAULT_STOP_DESCENT_MAX,
        }
    }
}
