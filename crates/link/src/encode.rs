//! Builders for outbound messages, from paper-frame domain values (converted through
//! [`crate::ned`]).
//!
//! Telemetry choice: per-robot values go out as NAMED_VALUE_FLOAT (name <= 10 chars, e.g.
//! `u3`, `phi3`), which every ground station (QGroundControl's MAVLink inspector / analyze
//! view, MAVProxy, pymavlink logs) shows and plots without a schema. DEBUG_FLOAT_ARRAY
//! exists in `common` too, but its 58 floats are anonymous and few tools display it.

use std::sync::atomic::{AtomicU16, Ordering};

use mavlink::dialects::common::{self as mav, MavMessage};
use nalgebra::Vector3;
use num_traits::FromPrimitive;
use thiserror::Error;

use crate::ned;
use crate::types::*;

/// The rate at which the daemon asks PX4 for its state streams.
pub const DEFAULT_STREAM_RATE_HZ: f64 = 200.0;
/// The streams the daemon requests: ATTITUDE_QUATERNION, HIGHRES_IMU, LOCAL_POSITION_NED.
pub const REQUESTED_STREAMS: [u32; 3] = [31, 105, 32];
/// STATUSTEXT text length.
pub const STATUSTEXT_LEN: usize = 50;
/// NAMED_VALUE_FLOAT name length.
pub const NAMED_VALUE_LEN: usize = 10;

/// Why a message could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EncodeError {
    #[error("MAV_CMD {0} is not in the common dialect")]
    UnknownCommand(u16),
    #[error("motor channel {channel}: {reason}")]
    Channel { channel: u32, reason: &'static str },
    #[error("motor channel {channel}: command {value} is not finite")]
    NonFiniteCommand { channel: u32, value: f64 },
    #[error("telemetry name {0:?} is longer than 10 bytes")]
    NameTooLong(String),
}

fn from_u16_cmd(id: u16) -> Option<mav::MavCmd> {
    mav::MavCmd::from_u16(id)
}

fn f(v: f64) -> f32 {
    v as f32
}

fn time_boot_ms(time_us: u64) -> u32 {
    (time_us / 1000) as u32
}

fn severity(s: Severity) -> mav::MavSeverity {
    use mav::MavSeverity as S;
    match s {
        Severity::Emergency => S::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => S::MAV_SEVERITY_ALERT,
        Severity::Critical => S::MAV_SEVERITY_CRITICAL,
        Severity::Error => S::MAV_SEVERITY_ERROR,
        Severity::Warning => S::MAV_SEVERITY_WARNING,
        Severity::Notice => S::MAV_SEVERITY_NOTICE,
        Severity::Info => S::MAV_SEVERITY_INFO,
        Severity::Debug => S::MAV_SEVERITY_DEBUG,
    }
}

fn result(r: CommandResult) -> mav::MavResult {
    use mav::MavResult as R;
    match r {
        CommandResult::Accepted => R::MAV_RESULT_ACCEPTED,
        CommandResult::TemporarilyRejected => R::MAV_RESULT_TEMPORARILY_REJECTED,
        CommandResult::Denied => R::MAV_RESULT_DENIED,
        CommandResult::Unsupported => R::MAV_RESULT_UNSUPPORTED,
        CommandResult::Failed => R::MAV_RESULT_FAILED,
        CommandResult::InProgress => R::MAV_RESULT_IN_PROGRESS,
        CommandResult::Cancelled => R::MAV_RESULT_CANCELLED,
        CommandResult::Other(v) => R::from_u8(v).unwrap_or(R::MAV_RESULT_FAILED),
    }
}

/// The daemon's HEARTBEAT: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, active.
pub fn heartbeat_onboard() -> MavMessage {
    heartbeat_onboard_in(mav::MavState::MAV_STATE_ACTIVE)
}

/// The daemon's HEARTBEAT with a MAV_STATE: ACTIVE, or CRITICAL while a failsafe holds or
/// descends (docs/safety.md).
pub fn heartbeat_onboard_in(state: mav::MavState) -> MavMessage {
    heartbeat_onboard_armed(state, false)
}

/// [`heartbeat_onboard_in`] with MAV_MODE_FLAG_SAFETY_ARMED set while `armed` (the daemon
/// flies the team).
pub fn heartbeat_onboard_armed(state: mav::MavState, armed: bool) -> MavMessage {
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mav::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: if armed {
            mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
        } else {
            mav::MavModeFlag::empty()
        },
        system_status: state,
        mavlink_version: 3,
    })
}

/// The HEARTBEAT of a listener (`scratchteam status`): MAV_TYPE_GENERIC, not a ground
/// station, so that the daemon's ground-station-loss failsafe does not count on it.
pub fn heartbeat_listener() -> MavMessage {
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mav::MavType::MAV_TYPE_GENERIC,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mav::MavModeFlag::empty(),
        system_status: mav::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The HEARTBEAT of a ground station (MAV_TYPE_GCS), as QGC and MAVProxy send it.
pub fn heartbeat_gcs() -> MavMessage {
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mav::MavType::MAV_TYPE_GCS,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mav::MavModeFlag::empty(),
        system_status: mav::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Vehicle type announced by the PX4-like heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleType {
    Quadrotor,
    Generic,
    /// A multirotor of this many rotors (a team of single-rotor robots flies as one):
    /// MAV_TYPE_QUADROTOR, _HEXAROTOR, _OCTOROTOR, _DECAROTOR, _DODECAROTOR, otherwise
    /// MAV_TYPE_GENERIC_MULTIROTOR.
    Multirotor(usize),
}

impl VehicleType {
    fn mav_type(self) -> mav::MavType {
        use mav::MavType as T;
        match self {
            VehicleType::Quadrotor | VehicleType::Multirotor(4) => T::MAV_TYPE_QUADROTOR,
            VehicleType::Generic => T::MAV_TYPE_GENERIC,
            VehicleType::Multirotor(6) => T::MAV_TYPE_HEXAROTOR,
            VehicleType::Multirotor(8) => T::MAV_TYPE_OCTOROTOR,
            VehicleType::Multirotor(10) => T::MAV_TYPE_DECAROTOR,
            VehicleType::Multirotor(12) => T::MAV_TYPE_DODECAROTOR,
            VehicleType::Multirotor(_) => T::MAV_TYPE_GENERIC_MULTIROTOR,
        }
    }
}

/// A PX4-like HEARTBEAT for the SITL shim: MAV_AUTOPILOT_PX4, custom mode flag always set,
/// SAFETY_ARMED when armed, `custom_mode` with `main_mode` in bits 16..23 (and sub mode 0).
/// In OFFBOARD PX4 also sets the AUTO, GUIDED and STABILIZE flags, and so does this.
pub fn heartbeat_px4(vehicle: VehicleType, armed: bool, main_mode: u8) -> MavMessage {
    heartbeat_px4_mode(vehicle, armed, main_mode, 0)
}

/// [`heartbeat_px4`] with a PX4 sub mode (bits 24..31 of `custom_mode`, e.g. AUTO's
/// LOITER); the AUTO modes carry the AUTO, GUIDED and STABILIZE flags, as OFFBOARD does.
pub fn heartbeat_px4_mode(
    vehicle: VehicleType,
    armed: bool,
    main_mode: u8,
    sub_mode: u8,
) -> MavMessage {
    use mav::MavModeFlag as B;
    let mut base = B::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base |= B::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    if main_mode == PX4_MAIN_MODE_OFFBOARD || main_mode == PX4_MAIN_MODE_AUTO {
        base |= B::MAV_MODE_FLAG_AUTO_ENABLED
            | B::MAV_MODE_FLAG_GUIDED_ENABLED
            | B::MAV_MODE_FLAG_STABILIZE_ENABLED;
    }
    MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
        custom_mode: px4_custom_mode(main_mode, sub_mode),
        mavtype: vehicle.mav_type(),
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        system_status: if armed {
            mav::MavState::MAV_STATE_ACTIVE
        } else {
            mav::MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

/// The daemon's HEARTBEAT for ground stations: the team as one PX4 vehicle
/// ([`heartbeat_px4_mode`]) in the mode (`main_mode`, `sub_mode`) the team controller
/// flies, with the daemon's MAV_STATE (ACTIVE, CRITICAL in a failsafe, STANDBY).
pub fn heartbeat_vehicle(
    vehicle: VehicleType,
    armed: bool,
    main_mode: u8,
    sub_mode: u8,
    state: mav::MavState,
) -> MavMessage {
    let mut hb = heartbeat_px4_mode(vehicle, armed, main_mode, sub_mode);
    if let MavMessage::HEARTBEAT(h) = &mut hb {
        h.system_status = state;
    }
    hb
}

/// COMMAND_ACK for `command` sent by `to`.
pub fn command_ack(
    to: Endpoint,
    command: u16,
    r: CommandResult,
) -> Result<MavMessage, EncodeError> {
    let cmd = from_u16_cmd(command).ok_or(EncodeError::UnknownCommand(command))?;
    Ok(MavMessage::COMMAND_ACK(mav::COMMAND_ACK_DATA {
        command: cmd,
        result: result(r),
        progress: u8::MAX,
        result_param2: 0,
        target_system: to.system,
        target_component: to.component,
    }))
}

/// COMMAND_LONG carrying `command` to `target` (confirmation 0, unused params 0).
pub fn command_long(target: Endpoint, command: Command) -> Result<MavMessage, EncodeError> {
    let mut p = [0.0f32; 7];
    match command {
        Command::Arm(arm) => p[0] = if arm { 1.0 } else { 0.0 },
        Command::ForceDisarm => p[1] = FORCE_DISARM_MAGIC,
        Command::Land => {}
        Command::Takeoff { height_mm } => {
            p[6] = height_mm.map_or(f32::NAN, |mm| mm as f32 * 1e-3);
        }
        Command::SetOffboard => {
            p[0] = f32::from(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
            p[1] = f32::from(PX4_MAIN_MODE_OFFBOARD);
        }
        Command::SetMode { main, sub } => {
            p[0] = f32::from(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
            p[1] = f32::from(main);
            p[2] = f32::from(sub);
        }
        Command::InjectFailure { instance, off } => {
            p[0] = FAILURE_UNIT_SYSTEM_MOTOR as f32;
            p[1] = if off {
                FAILURE_TYPE_OFF
            } else {
                FAILURE_TYPE_OK
            } as f32;
            p[2] = instance as f32;
        }
        Command::LatchU0 => {}
        Command::SetMessageInterval {
            message_id,
            interval,
        } => {
            p[0] = message_id as f32;
            p[1] = match interval {
                MessageInterval::Default => 0.0,
                MessageInterval::Disabled => -1.0,
                MessageInterval::Micros(us) => us as f32,
            };
        }
        Command::Other(_) => {}
    }
    let id = command.id();
    let cmd = from_u16_cmd(id).ok_or(EncodeError::UnknownCommand(id))?;
    Ok(MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: target.system,
        target_component: target.component,
        confirmation: 0,
    }))
}

/// MAV_CMD_SET_MESSAGE_INTERVAL for each of [`REQUESTED_STREAMS`] at `rate_hz`
/// (use [`DEFAULT_STREAM_RATE_HZ`]).
pub fn request_streams(target: Endpoint, rate_hz: f64) -> Vec<MavMessage> {
    REQUESTED_STREAMS
        .iter()
        .filter_map(|&message_id| {
            command_long(
                target,
                Command::SetMessageInterval {
                    message_id,
                    interval: MessageInterval::from_hz(rate_hz),
                },
            )
            .ok()
        })
        .collect()
}

static STATUSTEXT_ID: AtomicU16 = AtomicU16::new(0);

/// STATUSTEXT: the text in chunks of at most 50 bytes, split on character boundaries. A
/// single chunk has `id` 0; a longer text gets one fresh non-zero `id` and `chunk_seq`
/// 0, 1, ...; if the last chunk is exactly 50 bytes an empty chunk follows, so a receiver
/// sees the terminating NUL the protocol uses to end a chunked text.
pub fn statustext(sev: Severity, text: &str) -> Vec<MavMessage> {
    let mut chunks: Vec<&str> = Vec::new();
    let mut rest = text;
    while rest.len() > STATUSTEXT_LEN {
        let mut cut = STATUSTEXT_LEN;
        while !rest.is_char_boundary(cut) {
            cut -= 1;
        }
        let (head, tail) = rest.split_at(cut);
        chunks.push(head);
        rest = tail;
    }
    chunks.push(rest);
    let id = if chunks.len() == 1 {
        0
    } else {
        if rest.len() == STATUSTEXT_LEN {
            chunks.push("");
        }
        loop {
            let id = STATUSTEXT_ID
                .fetch_add(1, Ordering::Relaxed)
                .wrapping_add(1);
            if id != 0 {
                break id;
            }
        }
    };
    chunks
        .iter()
        .enumerate()
        .map(|(i, c)| {
            MavMessage::STATUSTEXT(mav::STATUSTEXT_DATA {
                severity: severity(sev),
                text: (*c).into(),
                id,
                chunk_seq: i as u8,
            })
        })
        .collect()
}

/// ATTITUDE_QUATERNION from a paper-frame attitude sample (SITL side).
pub fn attitude_quaternion(s: &AttitudeSample) -> MavMessage {
    let q = ned::quat_world_to_ned(s.attitude);
    let q = q.quaternion();
    let r = ned::flu_to_frd(s.body_rates);
    MavMessage::ATTITUDE_QUATERNION(mav::ATTITUDE_QUATERNION_DATA {
        time_boot_ms: time_boot_ms(s.time_us),
        q1: f(q.w),
        q2: f(q.i),
        q3: f(q.j),
        q4: f(q.k),
        rollspeed: f(r.x),
        pitchspeed: f(r.y),
        yawspeed: f(r.z),
        repr_offset_q: [0.0; 4],
    })
}

/// HIGHRES_IMU from a paper-frame IMU sample (SITL side); fields_updated marks acc + gyro.
pub fn highres_imu(s: &ImuSample) -> MavMessage {
    let a = ned::flu_to_frd(s.specific_force_body);
    let g = ned::flu_to_frd(s.gyro_body);
    MavMessage::HIGHRES_IMU(mav::HIGHRES_IMU_DATA {
        time_usec: s.time_us,
        xacc: f(a.x),
        yacc: f(a.y),
        zacc: f(a.z),
        xgyro: f(g.x),
        ygyro: f(g.y),
        zgyro: f(g.z),
        fields_updated: mav::HighresImuUpdatedFlags::from_bits_retain(0x3f),
        ..Default::default()
    })
}

/// LOCAL_POSITION_NED from a paper-frame position sample (SITL side).
pub fn local_position_ned(s: &PositionSample) -> MavMessage {
    let p = ned::world_to_ned(s.position);
    let v = ned::world_to_ned(s.velocity);
    MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(s.time_us),
        x: f(p.x),
        y: f(p.y),
        z: f(p.z),
        vx: f(v.x),
        vy: f(v.y),
        vz: f(v.z),
    })
}

/// ODOMETRY as a mocap bridge sends it: frame_id MAV_FRAME_LOCAL_NED, child_frame_id
/// MAV_FRAME_BODY_FRD, velocity in the body frame and rates body FRD (NaN when absent),
/// covariances unknown (NaN), estimator MAV_ESTIMATOR_TYPE_MOCAP, quality 100.
pub fn odometry(s: &PoseSample) -> MavMessage {
    let p = ned::world_to_ned(s.position);
    let q_ned = ned::quat_world_to_ned(s.attitude);
    let q = q_ned.quaternion();
    let v_body = s
        .velocity
        .map(|v| ned::flu_to_frd(s.attitude.inverse() * v))
        .unwrap_or(Vector3::repeat(f64::NAN));
    let r = s
        .body_rates
        .map(ned::flu_to_frd)
        .unwrap_or(Vector3::repeat(f64::NAN));
    MavMessage::ODOMETRY(mav::ODOMETRY_DATA {
        time_usec: s.time_us,
        x: f(p.x),
        y: f(p.y),
        z: f(p.z),
        q: [f(q.w), f(q.i), f(q.j), f(q.k)],
        vx: f(v_body.x),
        vy: f(v_body.y),
        vz: f(v_body.z),
        rollspeed: f(r.x),
        pitchspeed: f(r.y),
        yawspeed: f(r.z),
        pose_covariance: [f32::NAN; 21],
        velocity_covariance: [f32::NAN; 21],
        frame_id: mav::MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: mav::MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: mav::MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 100,
    })
}

/// SET_POSITION_TARGET_LOCAL_NED for a ground station: position (and yaw if given), every
/// other field marked ignored.
pub fn set_position_target(target: Endpoint, time_us: u64, r: &ReferenceCmd) -> MavMessage {
    use mav::PositionTargetTypemask as T;
    let p = ned::world_to_ned(r.position);
    let mut mask = T::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
    if r.yaw.is_none() {
        mask |= T::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
    }
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: time_boot_ms(time_us),
        x: f(p.x),
        y: f(p.y),
        z: f(p.z),
        yaw: r.yaw.map(|y| f(ned::yaw_world_to_ned(y))).unwrap_or(0.0),
        type_mask: mask,
        target_system: target.system,
        target_component: target.component,
        coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

/// One NAMED_VALUE_FLOAT.
pub fn named_value(time_us: u64, name: &str, value: f64) -> Result<MavMessage, EncodeError> {
    if name.len() > NAMED_VALUE_LEN {
        return Err(EncodeError::NameTooLong(name.to_owned()));
    }
    Ok(MavMessage::NAMED_VALUE_FLOAT(mav::NAMED_VALUE_FLOAT_DATA {
        time_boot_ms: time_boot_ms(time_us),
        value: f(value),
        name: name.into(),
    }))
}

/// Per-robot telemetry: one NAMED_VALUE_FLOAT per `(key, value)`, named `{key}{robot}`
/// (e.g. `u3`, `phi3`). Fails if a name would exceed 10 bytes.
pub fn robot_telemetry(
    time_us: u64,
    robot: u32,
    values: &[(&str, f64)],
) -> Result<Vec<MavMessage>, EncodeError> {
    values
        .iter()
        .map(|(key, v)| named_value(time_us, &format!("{key}{robot}"), *v))
        .collect()
}
