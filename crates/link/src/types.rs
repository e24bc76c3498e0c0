//! Domain types in the paper's frame (x forward, y left, z up; body FLU). No MAVLink type
//! appears here; `decode` produces them and `encode` consumes them.

use nalgebra::{UnitQuaternion, Vector3};

/// MAVLink component id of an onboard (companion) computer, the id the daemon uses.
pub const MAV_COMP_ID_ONBOARD_COMPUTER: u8 = 191;
/// MAVLink component id of an autopilot (PX4 answers as component 1).
pub const MAV_COMP_ID_AUTOPILOT1: u8 = 1;
/// PX4 custom main mode OFFBOARD (`PX4_CUSTOM_MAIN_MODE_OFFBOARD`).
pub const PX4_MAIN_MODE_OFFBOARD: u8 = 6;
/// PX4 custom main mode AUTO (`PX4_CUSTOM_MAIN_MODE_AUTO`; HOLD is its sub mode LOITER).
pub const PX4_MAIN_MODE_AUTO: u8 = 4;
/// PX4's AUTO sub modes (`PX4_CUSTOM_SUB_MODE_AUTO_*`, bits 24..31 of the custom mode).
pub const PX4_SUB_MODE_AUTO_TAKEOFF: u8 = 2;
/// HOLD (PX4's name; MAVProxy's LOITER).
pub const PX4_SUB_MODE_AUTO_LOITER: u8 = 3;
pub const PX4_SUB_MODE_AUTO_RTL: u8 = 5;
pub const PX4_SUB_MODE_AUTO_LAND: u8 = 6;

/// PX4's name of the mode (main, sub) as QGC shows it: "Offboard", "Hold", "Land",
/// "Takeoff", "Return", ...; `None` for a mode PX4 does not have.
pub fn px4_mode_name(main: u8, sub: u8) -> Option<&'static str> {
    Some(match (main, sub) {
        (1, _) => "Manual",
        (2, _) => "Altitude",
        (3, _) => "Position",
        (5, _) => "Acro",
        (6, _) => "Offboard",
        (7, _) => "Stabilized",
        (PX4_MAIN_MODE_AUTO, 1) => "Ready",
        (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_TAKEOFF) => "Takeoff",
        (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LOITER) => "Hold",
        (PX4_MAIN_MODE_AUTO, 4) => "Mission",
        (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_RTL) => "Return",
        (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND) => "Land",
        _ => return None,
    })
}
/// `MAV_AUTOPILOT_PX4`.
pub const MAV_AUTOPILOT_PX4: u8 = 12;
/// `MAV_MODE_FLAG_SAFETY_ARMED`.
pub const MAV_MODE_FLAG_SAFETY_ARMED: u8 = 128;
/// `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`.
pub const MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: u8 = 1;
/// `MAV_TYPE_GCS`: the type a ground station's HEARTBEAT carries.
pub const MAV_TYPE_GCS: u8 = 6;
/// `MAV_STATE_CRITICAL`: the daemon's heartbeat state while a failsafe holds or descends
/// (docs/safety.md).
pub const MAV_STATE_CRITICAL: u8 = 5;

/// PX4's `custom_mode` layout (`px4_custom_mode`): bits 0..15 reserved, main mode in bits
/// 16..23, sub mode in bits 24..31.
pub fn px4_custom_mode(main_mode: u8, sub_mode: u8) -> u32 {
    (u32::from(main_mode) << 16) | (u32::from(sub_mode) << 24)
}

/// A MAVLink address: system id and component id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Endpoint {
    pub system: u8,
    pub component: u8,
}

impl Endpoint {
    pub const fn new(system: u8, component: u8) -> Self {
        Self { system, component }
    }

    /// Whether a message's target fields `(system, component)` name this endpoint: its
    /// exact id or broadcast 0, per field (MAVLink's addressing rule, written once here
    /// for the daemon and the SITL shim).
    pub fn is_target(self, system: u8, component: u8) -> bool {
        (system == 0 || system == self.system) && (component == 0 || component == self.component)
    }
}

/// A pose from the mocap bridge: ODOMETRY (velocity given or marked unknown with NaN) or
/// ATT_POS_MOCAP (no velocity). `time_us` is the sender's stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    pub time_us: u64,
    /// Body reference point in the world frame [m].
    pub position: Vector3<f64>,
    /// Velocity in the world frame [m/s], when the sender provides it.
    pub velocity: Option<Vector3<f64>>,
    /// Body (FLU) -> world rotation.
    pub attitude: UnitQuaternion<f64>,
    /// Body (FLU) angular rate [rad/s], when the sender provides it.
    pub body_rates: Option<Vector3<f64>>,
}

/// Position and velocity without attitude: PX4's LOCAL_POSITION_NED (fallback pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSample {
    pub time_us: u64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
}

/// HIGHRES_IMU: specific force (accelerometer, `+g` up at rest) and gyro, both body FLU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    pub time_us: u64,
    pub specific_force_body: Vector3<f64>,
    pub gyro_body: Vector3<f64>,
}

/// ATTITUDE_QUATERNION: PX4's attitude estimate and body rates (FLU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSample {
    pub time_us: u64,
    pub attitude: UnitQuaternion<f64>,
    pub body_rates: Vector3<f64>,
}

/// HEARTBEAT, with the raw MAVLink enum values (no MAVLink types leak).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heartbeat {
    pub system: u8,
    pub component: u8,
    /// `MAV_AUTOPILOT` value (12 = PX4, 8 = invalid / not an autopilot).
    pub autopilot: u8,
    /// `MAV_TYPE` value.
    pub mav_type: u8,
    /// `MAV_MODE_FLAG` bits.
    pub base_mode: u8,
    pub custom_mode: u32,
    /// `MAV_STATE` value.
    pub system_status: u8,
    pub armed: bool,
}

impl Heartbeat {
    /// PX4's main mode (bits 16..23 of `custom_mode`) when this is a PX4 autopilot with
    /// the custom mode flag set.
    pub fn px4_main_mode(&self) -> Option<u8> {
        (self.autopilot == MAV_AUTOPILOT_PX4
            && self.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED != 0)
            .then_some(((self.custom_mode >> 16) & 0xff) as u8)
    }

    /// Whether PX4 reports OFFBOARD as its main mode.
    pub fn is_offboard(&self) -> bool {
        self.px4_main_mode() == Some(PX4_MAIN_MODE_OFFBOARD)
    }
}

/// A reference for the team (SET_POSITION_TARGET_LOCAL_NED), in the paper's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceCmd {
    pub position: Vector3<f64>,
    /// Paper yaw [rad] in (-pi, pi]; `None` when the sender marked yaw as ignored.
    pub yaw: Option<f64>,
}

/// How often a message should be streamed (MAV_CMD_SET_MESSAGE_INTERVAL param2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageInterval {
    /// 0: the autopilot's default rate.
    Default,
    /// -1: stop streaming.
    Disabled,
    /// Interval in microseconds.
    Micros(u32),
}

impl MessageInterval {
    /// The interval for a rate in Hz (rounded to whole microseconds, at least 1).
    pub fn from_hz(hz: f64) -> Self {
        if hz.is_finite() && hz > 0.0 {
            Self::Micros(((1e6 / hz).round() as u32).max(1))
        } else {
            Self::Disabled
        }
    }
}

/// A command (COMMAND_LONG) that the link understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// MAV_CMD_COMPONENT_ARM_DISARM: `true` arms.
    Arm(bool),
    /// MAV_CMD_COMPONENT_ARM_DISARM disarm with PX4's force flag (param2 =
    /// [`FORCE_DISARM_MAGIC`]): disarm even in the air.
    ForceDisarm,
    /// MAV_CMD_NAV_LAND: land where the team is (position params ignored).
    Land,
    /// MAV_CMD_NAV_TAKEOFF: climb to `height_mm` above the ground (param7 in m, as a
    /// local height), or to the receiver's default height for param7 = NaN.
    Takeoff { height_mm: Option<u32> },
    /// MAV_CMD_DO_SET_MODE with the custom mode flag and PX4 main mode OFFBOARD.
    SetOffboard,
    /// MAV_CMD_DO_SET_MODE with the custom mode flag and another PX4 mode: main mode
    /// (param2) and sub mode (param3, AUTO's: HOLD, LAND, TAKEOFF, ...), as MAVProxy's
    /// `mode LAND` and QGC's mode menu send them to PX4.
    SetMode { main: u8, sub: u8 },
    /// MAV_CMD_INJECT_FAILURE with FAILURE_UNIT_SYSTEM_MOTOR: `off` = FAILURE_TYPE_OFF,
    /// otherwise FAILURE_TYPE_OK (restore). `instance` as sent: 0 = all motors, else the
    /// 1-based motor index (PX4's convention).
    InjectFailure { instance: u32, off: bool },
    /// MAV_CMD_USER_1 (31010): latch the current u0 estimate.
    LatchU0,
    /// MAV_CMD_SET_MESSAGE_INTERVAL.
    SetMessageInterval {
        message_id: u32,
        interval: MessageInterval,
    },
    /// Any other command (or an unsupported variant of one above, e.g. DO_SET_MODE
    /// without the custom mode flag, or a failure injection other than motor off/ok):
    /// the `MAV_CMD` number, so the receiver can answer MAV_RESULT_UNSUPPORTED.
    Other(u16),
}

/// `MAV_CMD_COMPONENT_ARM_DISARM`.
pub const MAV_CMD_COMPONENT_ARM_DISARM: u16 = 400;
/// PX4's param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm in the air.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;
/// `MAV_CMD_NAV_LAND`.
pub const MAV_CMD_NAV_LAND: u16 = 21;
/// `MAV_CMD_NAV_TAKEOFF`.
pub const MAV_CMD_NAV_TAKEOFF: u16 = 22;
/// The highest take-off param7 accepted [m].
pub const MAX_TAKEOFF_HEIGHT_M: f64 = 50.0;
/// `MAV_CMD_DO_SET_MODE`.
pub const MAV_CMD_DO_SET_MODE: u16 = 176;
/// `MAV_CMD_INJECT_FAILURE`.
pub const MAV_CMD_INJECT_FAILURE: u16 = 420;
/// `MAV_CMD_USER_1`, used for "latch u0".
pub const MAV_CMD_USER_1: u16 = 31010;
/// `MAV_CMD_SET_MESSAGE_INTERVAL`.
pub const MAV_CMD_SET_MESSAGE_INTERVAL: u16 = 511;
/// `FAILURE_UNIT_SYSTEM_MOTOR`.
pub const FAILURE_UNIT_SYSTEM_MOTOR: u32 = 101;
/// `FAILURE_TYPE_OK`.
pub const FAILURE_TYPE_OK: u32 = 0;
/// `FAILURE_TYPE_OFF`.
pub const FAILURE_TYPE_OFF: u32 = 1;

impl Command {
    /// The `MAV_CMD` number of this command.
    pub fn id(&self) -> u16 {
        match self {
            Command::Arm(_) | Command::ForceDisarm => MAV_CMD_COMPONENT_ARM_DISARM,
            Command::Land => MAV_CMD_NAV_LAND,
            Command::Takeoff { .. } => MAV_CMD_NAV_TAKEOFF,
            Command::SetOffboard | Command::SetMode { .. } => MAV_CMD_DO_SET_MODE,
            Command::InjectFailure { .. } => MAV_CMD_INJECT_FAILURE,
            Command::LatchU0 => MAV_CMD_USER_1,
            Command::SetMessageInterval { .. } => MAV_CMD_SET_MESSAGE_INTERVAL,
            Command::Other(id) => *id,
        }
    }
}

/// `MAV_RESULT` of a COMMAND_ACK.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    Accepted,
    TemporarilyRejected,
    Denied,
    Unsupported,
    Failed,
    InProgress,
    Cancelled,
    /// Any other `MAV_RESULT` value.
    Other(u8),
}

impl CommandResult {
    pub fn from_raw(v: u8) -> Self {
        match v {
            0 => Self::Accepted,
            1 => Self::TemporarilyRejected,
            2 => Self::Denied,
            3 => Self::Unsupported,
            4 => Self::Failed,
            5 => Self::InProgress,
            6 => Self::Cancelled,
            other => Self::Other(other),
        }
    }

    pub fn raw(self) -> u8 {
        match self {
            Self::Accepted => 0,
            Self::TemporarilyRejected => 1,
            Self::Denied => 2,
            Self::Unsupported => 3,
            Self::Failed => 4,
            Self::InProgress => 5,
            Self::Cancelled => 6,
            Self::Other(v) => v,
        }
    }
}

/// COMMAND_ACK.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandAck {
    pub command: u16,
    pub result: CommandResult,
}

/// A message with its sender (from the frame header) and its addressee (from the payload;
/// 0 means broadcast).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Addressed<T> {
    pub from: Endpoint,
    pub target: Endpoint,
    pub body: T,
}

impl<T> Addressed<T> {
    /// Whether the message is meant for `me` (exact id or broadcast 0, per field).
    pub fn is_for(&self, me: Endpoint) -> bool {
        me.is_target(self.target.system, self.target.component)
    }
}

/// STATUSTEXT severity (`MAV_SEVERITY`, RFC 5424).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    Emergency,
    Alert,
    Critical,
    Error,
    Warning,
    Notice,
    Info,
    Debug,
}

/// A decoded inbound message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Inbound {
    Heartbeat(Heartbeat),
    /// ATTITUDE_QUATERNION.
    Attitude(AttitudeSample),
    /// HIGHRES_IMU.
    Imu(ImuSample),
    /// LOCAL_POSITION_NED.
    LocalPosition(PositionSample),
    /// ODOMETRY or ATT_POS_MOCAP.
    Pose(PoseSample),
    /// SET_POSITION_TARGET_LOCAL_NED.
    Reference(Addressed<ReferenceCmd>),
    /// COMMAND_LONG.
    Command(Addressed<Command>),
    /// COMMAND_ACK.
    CommandAck(Addressed<CommandAck>),
    /// NAMED_VALUE_FLOAT (the daemon's per-robot telemetry, e.g. `u3`, `phi3`).
    Telemetry(Telemetry),
    /// STATUSTEXT (one chunk).
    Status(StatusText),
    /// ESC_STATUS: the measured speed of four motor outputs.
    EscRpm(EscRpm),
    /// A message id this crate does not handle.
    Ignored(u32),
}

/// ESC_STATUS: the speed [rpm] of the motor outputs `first .. first + 4` (PX4 output
/// channels, 0-based), as the ESCs report them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EscRpm {
    pub first: u8,
    pub rpm: [i32; 4],
}

/// A short text in a fixed buffer (MAVLink char arrays), so that [`Inbound`] stays `Copy`.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct ShortText<const N: usize> {
    bytes: [u8; N],
    len: usize,
}

impl<const N: usize> ShortText<N> {
    /// The text up to the first NUL; invalid UTF-8 is cut at the first bad byte.
    pub fn from_bytes(raw: &[u8; N]) -> Self {
        let len = raw.iter().position(|&b| b == 0).unwrap_or(N);
        let len = match std::str::from_utf8(&raw[..len]) {
            Ok(_) => len,
            Err(e) => e.valid_up_to(),
        };
        Self { bytes: *raw, len }
    }

    pub fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..self.len]).unwrap_or_default()
    }
}

impl<const N: usize> std::fmt::Debug for ShortText<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// One NAMED_VALUE_FLOAT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    pub from: Endpoint,
    pub time_ms: u32,
    pub name: ShortText<10>,
    pub value: f64,
}

/// One STATUSTEXT chunk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusText {
    pub from: Endpoint,
    pub severity: Severity,
    pub text: ShortText<50>,
}
