//! The team configuration file as users write it (TOML, one file per team).
//!
//! These types mirror the file one to one and are deserialized with
//! `deny_unknown_fields`, so a misspelt key is an error rather than a silently
//! ignored setting. Semantic checks live in [`crate::validate`]; the derived
//! quantities the design tool, the controller and the simulator use live in
//! [`crate::Team`].

use serde::{Deserialize, Serialize};

/// A whole team file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamConfig {
    /// Human-readable team name, e.g. "rectangle".
    pub name: String,
    pub payload: PayloadConfig,
    /// The robot makes used by this team (`[[robot_type]]` tables).
    #[serde(rename = "robot_type")]
    pub robot_types: Vec<RobotTypeConfig>,
    /// The robots bolted to the payload (`[[robot]]` tables).
    #[serde(rename = "robot")]
    pub robots: Vec<RobotConfig>,
    pub design: DesignConfig,
    #[serde(default)]
    pub flight: FlightConfig,
    /// Tuning of the cascade PID baseline (appendix); default: the control crate's.
    #[serde(default)]
    pub pid: Option<PidTuning>,
    /// The flight daemon's failsafe rules (docs/safety.md); not design-relevant.
    #[serde(default)]
    pub failsafe: FailsafeConfig,
    /// The flight daemon's authentication rules (docs/security.md); not design-relevant.
    #[serde(default)]
    pub security: SecurityConfig,
}

/// `[security]`: what `scratchteam fly` requires of the frames it takes when it has a
/// signing key (the key itself is never in the config: `fly --signing-key FILE`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SecurityConfig {
    /// Sources whose frames must be signed with the key, as `fly --require-signed`
    /// (the two are joined): `["px4", "mocap"]`. Without a key, `fly` refuses to start.
    pub require_signed: Vec<SignedSource>,
}

/// A source of frames that can be required to sign (`[security] require_signed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SignedSource {
    /// PX4's frames (the vehicle's system, component 1).
    Px4,
    /// The mocap bridge's poses.
    Mocap,
}

/// What the daemon does when a failsafe rule's hold time is over (docs/safety.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    /// Controlled descent: the reference sinks at `descent_rate` from where it is, and
    /// the motors stop once the payload is within `land_height` of `ground_z`.
    Descend,
    /// Motors off at once (PX4 disarmed).
    Cut,
    /// Keep flying (the rule is only reported).
    Continue,
}

impl FailsafeAction {
    pub fn name(self) -> &'static str {
        match self {
            FailsafeAction::Descend => "descend",
            FailsafeAction::Cut => "cut",
            FailsafeAction::Continue => "continue",
        }
    }
}

/// The failsafe rules of `scratchteam fly`: ages, hold times and reactions. Times in
/// seconds of the daemon's clock (simulated time in lockstep) except the two heartbeat
/// timeouts, which are always wall time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Mocap, PX4-estimate and IMU samples older than this are not used [s].
    pub max_input_age: f64,
    /// Mocap stale while PX4's estimate (LOCAL_POSITION_NED + ATTITUDE_QUATERNION) is
    /// current: fly on PX4's estimate this long, then `mocap_action` [s].
    pub mocap_hold: f64,
    pub mocap_action: FailsafeAction,
    /// No current pose at all: fly on the last good error this long, then cut [s].
    pub pose_hold: f64,
    /// PX4 heartbeat silence after which the motors stop [s] (wall time).
    pub px4_timeout: f64,
    /// Ground-station heartbeat silence, once one was heard, before `gcs_action` [s]
    /// (wall time).
    pub gcs_timeout: f64,
    pub gcs_action: FailsafeAction,
    /// Every robot of one quadrant failed: the team has lost a moment axis.
    pub quadrant_action: FailsafeAction,
    /// Roll or pitch beyond this cuts the motors, as PX4's failure detector does
    /// (FD_FAIL_R / FD_FAIL_P, 60 deg by default) [deg].
    pub max_tilt_deg: f64,
    /// Sink rate of the controlled descent [m/s].
    pub descent_rate: f64,
    /// Height of the ground in the mocap frame (paper frame, z up) [m].
    pub ground_z: f64,
    /// Controlled descent: the motors stop once the payload is this close to the ground [m].
    pub land_height: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            max_input_age: 0.1,
            mocap_hold: 0.5,
            mocap_action: FailsafeAction::Descend,
            pose_hold: 0.5,
            px4_timeout: 1.5,
            gcs_timeout: 5.0,
            gcs_action: FailsafeAction::Descend,
            quadrant_action: FailsafeAction::Cut,
            max_tilt_deg: 60.0,
            descent_rate: 0.4,
            ground_z: 0.0,
            land_height: 0.05,
        }
    }
}

/// Bandwidth-style tuning of the cascade PID baseline the paper compares against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidTuning {
    /// Outer-loop bandwidths of x, y, z and yaw [rad/s], tuned to VG-ASSC's rise times on
    /// this team (`--pid-tuning vgassc`).
    pub bandwidth: [f64; 4],
    /// The same, tuned to the paper's PID rise times (appendix, Table table:f): the paper's
    /// comparison (`--controller pid`). None: the team has no paper tuning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_bandwidth: Option<[f64; 4]>,
    /// Bandwidth ratio between successive loops of the cascade.
    pub separation: f64,
    /// Inner-loop PI zero at (inner bandwidth / integral_ratio).
    pub integral_ratio: f64,
}

/// The payload as designed (nominal values; the design ranges are in [`DesignConfig`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// Nominal total mass including the robots [kg].
    pub mass: f64,
    /// Diagonal of the inertia about the COM, (Jxx, Jyy, Jzz) [kg m^2] (paper frame, x forward, y left, z up).
    pub inertia: [f64; 3],
    /// Nominal COM in the body frame, measured from the body reference point [m].
    #[serde(default)]
    pub com: [f64; 3],
}

/// One make of single-rotor robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotTypeConfig {
    pub name: String,
    /// Largest thrust the robot can produce, U_p [N].
    pub max_thrust: f64,
    /// Smallest thrust the controller may command, U_n [N] (>= 0 for a fixed-pitch rotor).
    #[serde(default)]
    pub min_thrust: f64,
    /// Thrust-to-yaw-torque coefficient c_q [m] (eq. dy).
    pub c_q: f64,
    /// First-order motor time constant [s].
    pub motor_time_constant: f64,
    /// Static thrust as a function of the normalized motor command.
    #[serde(default)]
    pub thrust_curve: ThrustCurveConfig,
}

/// PX4's thrust model: thrust(c) = max_thrust * (f c^2 + (1 - f) c) for a normalized
/// command c in [0, 1], with f = THR_MDL_FAC (0 = linear, 1 = quadratic).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrustCurveConfig {
    pub thr_mdl_fac: f64,
}

impl Default for ThrustCurveConfig {
    fn default() -> Self {
        Self { thr_mdl_fac: 0.0 }
    }
}

/// One robot of the team.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Unique robot id; also its MAVLink failure-injection instance.
    pub id: u32,
    /// Name of a `[[robot_type]]`.
    #[serde(rename = "type")]
    pub robot_type: String,
    /// Quadrant 1..4: Q1 +x+y, Q2 -x+y, Q3 -x-y, Q4 +x-y.
    pub quadrant: u8,
    /// Attachment point in the body frame [m].
    pub position: [f64; 3],
    /// Rotation direction d: +1 clockwise, -1 counter-clockwise seen from above (eq. dy).
    pub direction: i32,
    /// Actuator output channel on the flight controller (0-based).
    pub channel: u32,
}

/// Everything the RFC design (sec. 4.2) and VG-ASSC (sec. 4.3) need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignConfig {
    /// Mass range [m1, m2] [kg] (sec. 4.2.1).
    pub mass_range: [f64; 2],
    /// COM range as the vertices of a polygon in the body x-y plane [m].
    pub com_range: Vec<[f64; 2]>,
    /// Representative point per quadrant (x, y) [m]; default: the mean of that quadrant's robots.
    #[serde(default)]
    pub representative_points: Option<[[f64; 2]; 4]>,
    /// How far a robot may sit from its quadrant's representative point [m] (sec. 4.1.1).
    #[serde(default = "default_robot_offset_tolerance")]
    pub robot_offset_tolerance: f64,
    /// Output coefficients c_x0..c_x4 (eq. out1).
    pub c_x: [f64; 5],
    /// Output coefficients c_y0..c_y4 (eq. out1).
    pub c_y: [f64; 5],
    /// Output coefficients c_z0..c_z2 (eq. out1).
    pub c_z: [f64; 3],
    /// Output coefficients c_psi0..c_psi2 (eq. out1).
    pub c_psi: [f64; 3],
    /// Pole region [tau1, tau2, tau3] (eq. lmi_c1 - lmi_c3); tau3 is the tangent of the sector half-angle.
    pub tau: [f64; 3],
    /// Low switching gain (eq. sw_gain).
    pub k_low: f64,
    /// High switching gain (eq. sw_gain).
    pub k_high: f64,
    /// Margin eps turning each strict LMI X < 0 into X <= -eps I.
    #[serde(default = "default_lmi_margin")]
    pub lmi_margin: f64,
}

/// Run-time constants of the flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightConfig {
    /// Gravitational acceleration [m/s^2].
    #[serde(default = "default_g")]
    pub g: f64,
    /// Control period [s] (5 ms in the paper).
    #[serde(default = "default_control_period")]
    pub control_period: f64,
    /// Cut-off of the low-pass filter whose output is latched as u0 [Hz] (sec. 6.2).
    #[serde(default = "default_u0_cutoff")]
    pub u0_cutoff_hz: f64,
    /// Mass whose weight is split equally over the robots as the initial u0 [kg];
    /// default: the middle of the design mass range (sec. 5.1).
    #[serde(default)]
    pub u0_design_mass: Option<f64>,
    /// How that weight is split over the robots for the initial u0.
    #[serde(default)]
    pub u0_split: U0Split,
}

/// The initial hover thrust u0 per robot (before the latch of sec. 5.1).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum U0Split {
    /// The paper's rule: the design mass's weight split equally over all robots.
    #[default]
    Equal,
    /// Not the paper's rule: each robot starts at the design model's hover trim, the
    /// quadrant thrusts with zero net torque at the nominal COM ([1^T/m; B_Phi] U = [g, 0, 0, 0]),
    /// split equally inside each quadrant. For layouts whose equal split is not balanced.
    HoverTrim,
    /// Not the paper's rule: the weight split in proportion to each robot's thrust range,
    /// `u0_j = U_n,j + lambda (U_p,j - U_n,j)`, so every robot starts at the same fraction
    /// lambda of its range. With rho's slope proportional to the range as well
    /// (docs/control.md) the robots of a quadrant stay at one common fraction at rest, and
    /// the quadrant reaches its limits as a whole.
    Capacity,
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self {
            g: default_g(),
            control_period: default_control_period(),
            u0_cutoff_hz: default_u0_cutoff(),
            u0_design_mass: None,
            u0_split: U0Split::Equal,
        }
    }
}

fn default_g() -> f64 {
    9.81
}
fn default_control_period() -> f64 {
    0.005
}
fn default_u0_cutoff() -> f64 {
    5.0
}
fn default_lmi_margin() -> f64 {
    1e-6
}
fn default_robot_offset_tolerance() -> f64 {
    0.25
}
