//! MAVLink message -> paper-frame domain value, with every float checked.
//!
//! Rules:
//! - every float that is used must be finite and within a plausible range
//!   (see the `MAX_*` limits), otherwise a [`DecodeError`] names the message and field;
//! - an *optional* vector group (ODOMETRY velocity or rates) may be all NaN, which MAVLink
//!   senders use for "unknown": it decodes as absent. A partly NaN group is an error;
//! - quaternions must have a norm within [`QUATERNION_NORM_TOLERANCE`] of 1 and are
//!   renormalized;
//! - coordinates are converted (NED/FRD -> z-up/FLU) through [`crate::ned`] only.
//!
//! Nothing non-finite ever comes out of [`decode`].

use mavlink::MavHeader;
use mavlink::dialects::common::{self as mav, MavMessage};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::ned;
use crate::types::*;

/// Largest plausible |position| component [m].
pub const MAX_POSITION_M: f64 = 1e4;
/// Largest plausible |velocity| component [m/s].
pub const MAX_SPEED_M_S: f64 = 100.0;
/// Largest plausible |angular rate| component [rad/s].
pub const MAX_RATE_RAD_S: f64 = 100.0;
/// Largest plausible |specific force| component [m/s^2] (about 100 g).
pub const MAX_SPECIFIC_FORCE_M_S2: f64 = 1000.0;
/// Largest plausible |yaw| of a reference before wrapping [rad].
pub const MAX_YAW_RAD: f64 = 4.0 * std::f64::consts::PI;
/// How far from 1 a received quaternion's norm may be.
pub const QUATERNION_NORM_TOLERANCE: f64 = 0.05;

/// Why a message could not be turned into a domain value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DecodeError {
    #[error("{message}.{field}: not finite ({value})")]
    NonFinite {
        message: &'static str,
        field: &'static str,
        value: f64,
    },
    #[error("{message}.{field} = {value}: implausible (limit {limit})")]
    OutOfRange {
        message: &'static str,
        field: &'static str,
        value: f64,
        limit: f64,
    },
    #[error("{message}.{field}: {reason}")]
    Invalid {
        message: &'static str,
        field: &'static str,
        reason: String,
    },
}

impl DecodeError {
    /// The MAVLink message name.
    pub fn message(&self) -> &'static str {
        match self {
            Self::NonFinite { message, .. }
            | Self::OutOfRange { message, .. }
            | Self::Invalid { message, .. } => message,
        }
    }

    /// The offending field.
    pub fn field(&self) -> &'static str {
        match self {
            Self::NonFinite { field, .. }
            | Self::OutOfRange { field, .. }
            | Self::Invalid { field, .. } => field,
        }
    }
}

fn invalid(message: &'static str, field: &'static str, reason: impl Into<String>) -> DecodeError {
    DecodeError::Invalid {
        message,
        field,
        reason: reason.into(),
    }
}

/// One float: finite and |x| <= limit.
fn scalar(
    message: &'static str,
    field: &'static str,
    v: f32,
    limit: f64,
) -> Result<f64, DecodeError> {
    let v = f64::from(v);
    if !v.is_finite() {
        return Err(DecodeError::NonFinite {
            message,
            field,
            value: v,
        });
    }
    if v.abs() > limit {
        return Err(DecodeError::OutOfRange {
            message,
            field,
            value: v,
            limit,
        });
    }
    Ok(v)
}

/// Three floats as a vector (in the sender's frame).
fn vector(
    message: &'static str,
    fields: [(&'static str, f32); 3],
    limit: f64,
) -> Result<Vector3<f64>, DecodeError> {
    Ok(Vector3::new(
        scalar(message, fields[0].0, fields[0].1, limit)?,
        scalar(message, fields[1].0, fields[1].1, limit)?,
        scalar(message, fields[2].0, fields[2].1, limit)?,
    ))
}

/// An optional vector group: all NaN = absent, otherwise every component must be valid.
fn optional_vector(
    message: &'static str,
    fields: [(&'static str, f32); 3],
    limit: f64,
) -> Result<Option<Vector3<f64>>, DecodeError> {
    if fields.iter().all(|(_, v)| v.is_nan()) {
        Ok(None)
    } else {
        vector(message, fields, limit).map(Some)
    }
}

/// A quaternion [w, x, y, z] of the sender's frame, checked and renormalized.
fn quaternion(
    message: &'static str,
    fields: [(&'static str, f32); 4],
) -> Result<UnitQuaternion<f64>, DecodeError> {
    let mut c = [0.0; 4];
    for (out, (field, v)) in c.iter_mut().zip(fields) {
        *out = scalar(message, field, v, 1.0 + QUATERNION_NORM_TOLERANCE)?;
    }
    let q = Quaternion::new(c[0], c[1], c[2], c[3]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(invalid(
            message,
            fields[0].0,
            format!("quaternion norm {norm} is not 1"),
        ));
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

fn q_fields(q: &[f32; 4]) -> [(&'static str, f32); 4] {
    [
        ("q[0]", q[0]),
        ("q[1]", q[1]),
        ("q[2]", q[2]),
        ("q[3]", q[3]),
    ]
}

/// Wrap an angle into (-pi, pi].
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// Decode one message received with `header` into a paper-frame domain value.
pub fn decode(header: &MavHeader, msg: &MavMessage) -> Result<Inbound, DecodeError> {
    let from = Endpoint::new(header.system_id, header.component_id);
    match msg {
        MavMessage::HEARTBEAT(d) => Ok(Inbound::Heartbeat(heartbeat(header, d))),
        MavMessage::ATTITUDE_QUATERNION(d) => attitude_quaternion(d).map(Inbound::Attitude),
        MavMessage::HIGHRES_IMU(d) => highres_imu(d).map(Inbound::Imu),
        MavMessage::LOCAL_POSITION_NED(d) => local_position(d).map(Inbound::LocalPosition),
        MavMessage::ODOMETRY(d) => odometry(d),
        MavMessage::ATT_POS_MOCAP(d) => att_pos_mocap(d).map(Inbound::Pose),
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => Ok(Inbound::Reference(Addressed {
            from,
            target: Endpoint::new(d.target_system, d.target_component),
            body: position_target(d)?,
        })),
        MavMessage::COMMAND_LONG(d) => Ok(Inbound::Command(Addressed {
            from,
            target: Endpoint::new(d.target_system, d.target_component),
            body: command_long(d)?,
        })),
        MavMessage::COMMAND_ACK(d) => Ok(Inbound::CommandAck(Addressed {
            from,
            target: Endpoint::new(d.target_system, d.target_component),
            body: CommandAck {
                command: d.command as u16,
                result: CommandResult::from_raw(d.result as u8),
            },
        })),
        MavMessage::NAMED_VALUE_FLOAT(d) => {
            let value = f64::from(d.value);
            if !value.is_finite() {
                return Err(DecodeError::NonFinite {
                    message: "NAMED_VALUE_FLOAT",
                    field: "value",
                    value,
                });
            }
            Ok(Inbound::Telemetry(Telemetry {
                from,
                time_ms: d.time_boot_ms,
                name: ShortText::from_bytes(&d.name.into()),
                value,
            }))
        }
        MavMessage::STATUSTEXT(d) => Ok(Inbound::Status(StatusText {
            from,
            severity: severity(d.severity),
            text: ShortText::from_bytes(&d.text.into()),
        })),
        MavMessage::ESC_STATUS(d) => {
            if let Some(&bad) = d.rpm.iter().find(|r| **r < 0) {
                return Err(DecodeError::OutOfRange {
                    message: "ESC_STATUS",
                    field: "rpm",
                    value: f64::from(bad),
                    limit: 0.0,
                });
            }
            Ok(Inbound::EscRpm(EscRpm {
                first: d.index,
                rpm: d.rpm,
            }))
        }
        other => Ok(Inbound::Ignored(mavlink::Message::message_id(other))),
    }
}

fn severity(s: mav::MavSeverity) -> Severity {
    use mav::MavSeverity as S;
    match s {
        S::MAV_SEVERITY_EMERGENCY => Severity::Emergency,
        S::MAV_SEVERITY_ALERT => Severity::Alert,
        S::MAV_SEVERITY_CRITICAL => Severity::Critical,
        S::MAV_SEVERITY_ERROR => Severity::Error,
        S::MAV_SEVERITY_WARNING => Severity::Warning,
        S::MAV_SEVERITY_NOTICE => Severity::Notice,
        S::MAV_SEVERITY_INFO => Severity::Info,
        S::MAV_SEVERITY_DEBUG => Severity::Debug,
    }
}

fn heartbeat(header: &MavHeader, d: &mav::HEARTBEAT_DATA) -> Heartbeat {
    let base_mode = d.base_mode.bits();
    Heartbeat {
        system: header.system_id,
        component: header.component_id,
        autopilot: d.autopilot as u8,
        mav_type: d.mavtype as u8,
        base_mode,
        custom_mode: d.custom_mode,
        system_status: d.system_status as u8,
        armed: base_mode & MAV_MODE_FLAG_SAFETY_ARMED != 0,
    }
}

fn attitude_quaternion(d: &mav::ATTITUDE_QUATERNION_DATA) -> Result<AttitudeSample, DecodeError> {
    const M: &str = "ATTITUDE_QUATERNION";
    let q = quaternion(M, [("q1", d.q1), ("q2", d.q2), ("q3", d.q3), ("q4", d.q4)])?;
    let rates = vector(
        M,
        [
            ("rollspeed", d.rollspeed),
            ("pitchspeed", d.pitchspeed),
            ("yawspeed", d.yawspeed),
        ],
        MAX_RATE_RAD_S,
    )?;
    Ok(AttitudeSample {
        time_us: u64::from(d.time_boot_ms) * 1000,
        attitude: ned::quat_ned_to_world(q),
        body_rates: ned::frd_to_flu(rates),
    })
}

fn highres_imu(d: &mav::HIGHRES_IMU_DATA) -> Result<ImuSample, DecodeError> {
    const M: &str = "HIGHRES_IMU";
    let acc = vector(
        M,
        [("xacc", d.xacc), ("yacc", d.yacc), ("zacc", d.zacc)],
        MAX_SPECIFIC_FORCE_M_S2,
    )?;
    let gyro = vector(
        M,
        [("xgyro", d.xgyro), ("ygyro", d.ygyro), ("zgyro", d.zgyro)],
        MAX_RATE_RAD_S,
    )?;
    Ok(ImuSample {
        time_us: d.time_usec,
        specific_force_body: ned::frd_to_flu(acc),
        gyro_body: ned::frd_to_flu(gyro),
    })
}

fn local_position(d: &mav::LOCAL_POSITION_NED_DATA) -> Result<PositionSample, DecodeError> {
    const M: &str = "LOCAL_POSITION_NED";
    let p = vector(M, [("x", d.x), ("y", d.y), ("z", d.z)], MAX_POSITION_M)?;
    let v = vector(M, [("vx", d.vx), ("vy", d.vy), ("vz", d.vz)], MAX_SPEED_M_S)?;
    Ok(PositionSample {
        time_us: u64::from(d.time_boot_ms) * 1000,
        position: ned::ned_to_world(p),
        velocity: ned::ned_to_world(v),
    })
}

/// ODOMETRY from the mocap bridge.
///
/// Accepted: `frame_id` MAV_FRAME_LOCAL_NED or MAV_FRAME_LOCAL_FRD (both z-down,
/// right-handed world frames whose x axis is the paper's world x); `child_frame_id`
/// MAV_FRAME_BODY_FRD (velocity in the body frame, rotated into the world here) or the same
/// frame as `frame_id` (velocity in the world frame). Angular rates are body FRD. Anything
/// else (ENU, FLU, ...) is rejected. `quality == -1` ("odometry has failed") is rejected.
fn odometry(d: &mav::ODOMETRY_DATA) -> Result<Inbound, DecodeError> {
    use mav::MavFrame as F;
    const M: &str = "ODOMETRY";
    if !matches!(d.frame_id, F::MAV_FRAME_LOCAL_NED | F::MAV_FRAME_LOCAL_FRD) {
        return Err(invalid(
            M,
            "frame_id",
            format!(
                "{:?} not supported (expected MAV_FRAME_LOCAL_NED or MAV_FRAME_LOCAL_FRD)",
                d.frame_id
            ),
        ));
    }
    let velocity_in_body = match d.child_frame_id {
        F::MAV_FRAME_BODY_FRD => true,
        f if f == d.frame_id => false,
        f => {
            return Err(invalid(
                M,
                "child_frame_id",
                format!(
                    "{f:?} not supported (expected MAV_FRAME_BODY_FRD or {:?})",
                    d.frame_id
                ),
            ));
        }
    };
    if d.quality == -1 {
        return Err(invalid(
            M,
            "quality",
            "-1: the sender reports odometry failed",
        ));
    }
    let p = vector(M, [("x", d.x), ("y", d.y), ("z", d.z)], MAX_POSITION_M)?;
    let q_ned = quaternion(M, q_fields(&d.q))?;
    let v = optional_vector(M, [("vx", d.vx), ("vy", d.vy), ("vz", d.vz)], MAX_SPEED_M_S)?;
    let rates = optional_vector(
        M,
        [
            ("rollspeed", d.rollspeed),
            ("pitchspeed", d.pitchspeed),
            ("yawspeed", d.yawspeed),
        ],
        MAX_RATE_RAD_S,
    )?;
    let attitude = ned::quat_ned_to_world(q_ned);
    Ok(Inbound::Pose(PoseSample {
        time_us: d.time_usec,
        position: ned::ned_to_world(p),
        velocity: v.map(|v| {
            if velocity_in_body {
                attitude * ned::frd_to_flu(v)
            } else {
                ned::ned_to_world(v)
            }
        }),
        attitude,
        body_rates: rates.map(ned::frd_to_flu),
    }))
}

fn att_pos_mocap(d: &mav::ATT_POS_MOCAP_DATA) -> Result<PoseSample, DecodeError> {
    const M: &str = "ATT_POS_MOCAP";
    let q = quaternion(M, q_fields(&d.q))?;
    let p = vector(M, [("x", d.x), ("y", d.y), ("z", d.z)], MAX_POSITION_M)?;
    Ok(PoseSample {
        time_us: d.time_usec,
        position: ned::ned_to_world(p),
        velocity: None,
        attitude: ned::quat_ned_to_world(q),
        body_rates: None,
    })
}

fn position_target(
    d: &mav::SET_POSITION_TARGET_LOCAL_NED_DATA,
) -> Result<ReferenceCmd, DecodeError> {
    use mav::PositionTargetTypemask as T;
    const M: &str = "SET_POSITION_TARGET_LOCAL_NED";
    if d.coordinate_frame != mav::MavFrame::MAV_FRAME_LOCAL_NED {
        return Err(invalid(
            M,
            "coordinate_frame",
            format!(
                "{:?} not supported (expected MAV_FRAME_LOCAL_NED)",
                d.coordinate_frame
            ),
        ));
    }
    let position_ignored = T::POSITION_TARGET_TYPEMASK_X_IGNORE
        | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | T::POSITION_TARGET_TYPEMASK_Z_IGNORE;
    if d.type_mask.intersects(position_ignored) {
        return Err(invalid(
            M,
            "type_mask",
            format!(
                "0x{:04x} ignores position; the team tracks a position reference",
                d.type_mask.bits()
            ),
        ));
    }
    let p = vector(M, [("x", d.x), ("y", d.y), ("z", d.z)], MAX_POSITION_M)?;
    let yaw = if d.type_mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE) {
        None
    } else {
        let y = scalar(M, "yaw", d.yaw, MAX_YAW_RAD)?;
        Some(wrap_pi(ned::yaw_ned_to_world(y)))
    };
    Ok(ReferenceCmd {
        position: ned::ned_to_world(p),
        yaw,
    })
}

/// A COMMAND_LONG parameter that must be a whole number in `0..=max`.
fn integer_param(field: &'static str, v: f32, max: f64) -> Result<u32, DecodeError> {
    const M: &str = "COMMAND_LONG";
    let x = scalar(M, field, v, f64::MAX)?;
    if x.fract() != 0.0 || x < 0.0 || x > max {
        return Err(invalid(
            M,
            field,
            format!("{x} is not a whole number in 0..={max}"),
        ));
    }
    Ok(x as u32)
}

fn command_long(d: &mav::COMMAND_LONG_DATA) -> Result<Command, DecodeError> {
    let id = d.command as u16;
    Ok(match id {
        MAV_CMD_COMPONENT_ARM_DISARM => match integer_param("param1", d.param1, 1.0)? {
            1 => Command::Arm(true),
            _ if d.param2 == FORCE_DISARM_MAGIC => Command::ForceDisarm,
            _ => Command::Arm(false),
        },
        MAV_CMD_NAV_LAND => Command::Land,
        MAV_CMD_NAV_TAKEOFF => Command::Takeoff {
            height_mm: if d.param7.is_nan() {
                None
            } else {
                let h = scalar("COMMAND_LONG", "param7", d.param7, MAX_TAKEOFF_HEIGHT_M)?;
                if h <= 0.0 {
                    return Err(invalid(
                        "COMMAND_LONG",
                        "param7",
                        format!("take-off height {h} m: expected above 0 m"),
                    ));
                }
                Some((h * 1000.0).round() as u32)
            },
        },
        MAV_CMD_DO_SET_MODE => {
            let base = integer_param("param1", d.param1, 255.0)?;
            if base & u32::from(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) == 0 {
                Command::Other(id)
            } else {
                let main = integer_param("param2", d.param2, 255.0)? as u8;
                if main == PX4_MAIN_MODE_OFFBOARD {
                    Command::SetOffboard
                } else {
                    let sub = integer_param("param3", d.param3, 255.0)? as u8;
                    Command::SetMode { main, sub }
                }
            }
        }
        MAV_CMD_INJECT_FAILURE => {
            let unit = integer_param("param1", d.param1, f64::from(u16::MAX))?;
            let kind = integer_param("param2", d.param2, f64::from(u16::MAX))?;
            let instance = integer_param("param3", d.param3, f64::from(u16::MAX))?;
            match (unit, kind) {
                (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OK) => Command::InjectFailure {
                    instance,
                    off: false,
                },
                (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OFF) => Command::InjectFailure {
                    instance,
                    off: true,
                },
                _ => Command::Other(id),
            }
        }
        MAV_CMD_USER_1 => Command::LatchU0,
        MAV_CMD_SET_MESSAGE_INTERVAL => {
            let message_id = integer_param("param1", d.param1, f64::from(0x00ff_ffffu32))?;
            let raw = scalar("COMMAND_LONG", "param2", d.param2, f64::from(u32::MAX))?;
            let interval = if raw == -1.0 {
                MessageInterval::Disabled
            } else if raw == 0.0 {
                MessageInterval::Default
            } else if raw > 0.0 && raw.fract() == 0.0 {
                MessageInterval::Micros(raw as u32)
            } else {
                return Err(invalid(
                    "COMMAND_LONG",
                    "param2",
                    format!("interval {raw} us: expected -1, 0 or a positive whole number"),
                ));
            };
            Command::SetMessageInterval {
                message_id,
                interval,
            }
        }
        _ => Command::Other(id),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mav::MavFrame as F;

    fn hdr() -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        }
    }

    fn odom() -> mav::ODOMETRY_DATA {
        mav::ODOMETRY_DATA {
            time_usec: 123,
            frame_id: F::MAV_FRAME_LOCAL_NED,
            child_frame_id: F::MAV_FRAME_BODY_FRD,
            x: 1.0,
            y: 2.0,
            z: -3.0,
            q: [1.0, 0.0, 0.0, 0.0],
            vx: 0.5,
            vy: 0.0,
            vz: 0.0,
            rollspeed: 0.1,
            pitchspeed: 0.2,
            yawspeed: 0.3,
            pose_covariance: [f32::NAN; 21],
            velocity_covariance: [f32::NAN; 21],
            ..Default::default()
        }
    }

    #[test]
    fn odometry_converts_to_paper_frame() {
        let Inbound::Pose(p) = decode(&hdr(), &MavMessage::ODOMETRY(odom())).unwrap() else {
            panic!("not odometry")
        };
        assert_eq!(p.time_us, 123);
        assert_eq!(p.position, Vector3::new(1.0, -2.0, 3.0));
        assert!((p.velocity.unwrap() - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-7);
        let r = p.body_rates.unwrap();
        assert!((r - Vector3::new(0.1, -0.2, -0.3)).norm() < 1e-7);
    }

    #[test]
    fn odometry_body_velocity_is_rotated_into_world() {
        // Facing east (NED yaw +90 deg), moving forward at 1 m/s in the body frame:
        // that is east in NED, -y in the paper's world.
        let mut d = odom();
        let h = std::f32::consts::FRAC_PI_4;
        d.q = [h.cos(), 0.0, 0.0, h.sin()];
        d.vx = 1.0;
        let Inbound::Pose(p) = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap() else {
            panic!()
        };
        assert!(
            (p.velocity.unwrap() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6,
            "{:?}",
            p.velocity
        );
        // Same velocity given in the world frame.
        let mut d = odom();
        d.child_frame_id = F::MAV_FRAME_LOCAL_NED;
        d.q = [h.cos(), 0.0, 0.0, h.sin()];
        d.vx = 0.0;
        d.vy = 1.0;
        let Inbound::Pose(p) = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap() else {
            panic!()
        };
        assert!((p.velocity.unwrap() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6);
    }

    #[test]
    fn odometry_rejects_unsupported_frames_and_bad_values() {
        let mut d = odom();
        d.frame_id = F::MAV_FRAME_LOCAL_ENU;
        let e = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap_err();
        assert_eq!((e.message(), e.field()), ("ODOMETRY", "frame_id"));

        let mut d = odom();
        d.child_frame_id = F::MAV_FRAME_LOCAL_FLU;
        let e = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap_err();
        assert_eq!(e.field(), "child_frame_id");

        let mut d = odom();
        d.y = f32::INFINITY;
        let e = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap_err();
        assert_eq!(e.field(), "y");
        assert!(matches!(e, DecodeError::NonFinite { .. }));

        let mut d = odom();
        d.x = 2e4;
        let e = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap_err();
        assert!(
            matches!(e, DecodeError::OutOfRange { field: "x", .. }),
            "{e}"
        );

        let mut d = odom();
        d.q = [0.5, 0.0, 0.0, 0.0];
        let e = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap_err();
        assert_eq!(e.message(), "ODOMETRY");
        assert!(e.to_string().contains("norm"), "{e}");

        let mut d = odom();
        d.vy = f32::NAN; // partly NaN group
        let e = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap_err();
        assert_eq!(e.field(), "vy");

        let mut d = odom();
        d.quality = -1;
        assert_eq!(
            decode(&hdr(), &MavMessage::ODOMETRY(d))
                .unwrap_err()
                .field(),
            "quality"
        );
    }

    #[test]
    fn odometry_without_velocity_is_a_pose_without_velocity() {
        let mut d = odom();
        d.vx = f32::NAN;
        d.vy = f32::NAN;
        d.vz = f32::NAN;
        d.rollspeed = f32::NAN;
        d.pitchspeed = f32::NAN;
        d.yawspeed = f32::NAN;
        let Inbound::Pose(m) = decode(&hdr(), &MavMessage::ODOMETRY(d)).unwrap() else {
            panic!()
        };
        assert_eq!(m.velocity, None);
        assert_eq!(m.body_rates, None);
        assert_eq!(m.position, Vector3::new(1.0, -2.0, 3.0));
    }

    #[test]
    fn imu_and_attitude() {
        let d = mav::HIGHRES_IMU_DATA {
            time_usec: 5,
            xacc: 0.0,
            yacc: 0.0,
            zacc: -9.81,
            xgyro: 0.1,
            ygyro: 0.2,
            zgyro: 0.3,
            ..Default::default()
        };
        let Inbound::Imu(s) = decode(&hdr(), &MavMessage::HIGHRES_IMU(d)).unwrap() else {
            panic!()
        };
        assert!((s.specific_force_body.z - 9.81).abs() < 1e-5);
        assert!((s.gyro_body - Vector3::new(0.1, -0.2, -0.3)).norm() < 1e-6);

        let d = mav::HIGHRES_IMU_DATA {
            zgyro: 150.0,
            ..Default::default()
        };
        let e = decode(&hdr(), &MavMessage::HIGHRES_IMU(d)).unwrap_err();
        assert_eq!((e.message(), e.field()), ("HIGHRES_IMU", "zgyro"));

        let d = mav::ATTITUDE_QUATERNION_DATA {
            time_boot_ms: 7,
            q1: 1.0,
            rollspeed: f32::NAN,
            ..Default::default()
        };
        let e = decode(&hdr(), &MavMessage::ATTITUDE_QUATERNION(d)).unwrap_err();
        assert_eq!(e.field(), "rollspeed");
    }

    #[test]
    fn position_target_honours_type_mask() {
        use mav::PositionTargetTypemask as T;
        let base = mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
            target_system: 42,
            target_component: 191,
            coordinate_frame: F::MAV_FRAME_LOCAL_NED,
            type_mask: T::from_bits_retain(0b0000_1001_1111_1000),
            x: 1.0,
            y: 2.0,
            z: -1.5,
            yaw: 0.5,
            vx: f32::NAN, // ignored fields may hold anything
            ..Default::default()
        };
        let Inbound::Reference(r) = decode(
            &hdr(),
            &MavMessage::SET_POSITION_TARGET_LOCAL_NED(base.clone()),
        )
        .unwrap() else {
            panic!()
        };
        assert_eq!(r.target, Endpoint::new(42, 191));
        assert_eq!(r.from, Endpoint::new(1, 1));
        assert_eq!(r.body.position, Vector3::new(1.0, -2.0, 1.5));
        assert!((r.body.yaw.unwrap() + 0.5).abs() < 1e-7);

        let mut d = base.clone();
        d.type_mask |= T::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        d.yaw = f32::NAN;
        let Inbound::Reference(r) =
            decode(&hdr(), &MavMessage::SET_POSITION_TARGET_LOCAL_NED(d)).unwrap()
        else {
            panic!()
        };
        assert_eq!(r.body.yaw, None);

        let mut d = base.clone();
        d.type_mask |= T::POSITION_TARGET_TYPEMASK_Z_IGNORE;
        let e = decode(&hdr(), &MavMessage::SET_POSITION_TARGET_LOCAL_NED(d)).unwrap_err();
        assert_eq!(e.field(), "type_mask");

        let mut d = base.clone();
        d.coordinate_frame = F::MAV_FRAME_BODY_FRD;
        let e = decode(&hdr(), &MavMessage::SET_POSITION_TARGET_LOCAL_NED(d)).unwrap_err();
        assert_eq!(e.field(), "coordinate_frame");
    }

    fn cmd(command: mav::MavCmd, p: [f32; 3]) -> Result<Command, DecodeError> {
        let d = mav::COMMAND_LONG_DATA {
            command,
            target_system: 1,
            target_component: 191,
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: f32::NAN,
            ..Default::default()
        };
        match decode(&hdr(), &MavMessage::COMMAND_LONG(d))? {
            Inbound::Command(c) => Ok(c.body),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn commands() {
        use mav::MavCmd as C;
        assert_eq!(
            cmd(C::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]),
            Ok(Command::Arm(true))
        );
        assert_eq!(
            cmd(C::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0, 0.0]),
            Ok(Command::ForceDisarm)
        );
        assert_eq!(
            cmd(C::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 0.0, 0.0]),
            Ok(Command::Arm(false))
        );
        assert!(cmd(C::MAV_CMD_COMPONENT_ARM_DISARM, [0.5, 0.0, 0.0]).is_err());
        assert_eq!(
            cmd(C::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0]),
            Ok(Command::SetOffboard)
        );
        assert_eq!(
            cmd(C::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0.0]),
            Ok(Command::SetMode { main: 3, sub: 0 })
        );
        // MAVProxy's `mode LAND` to PX4: the custom flag with the AUTO flags, AUTO/LAND.
        assert_eq!(
            cmd(C::MAV_CMD_DO_SET_MODE, [157.0, 4.0, 6.0]),
            Ok(Command::SetMode { main: 4, sub: 6 })
        );
        assert_eq!(
            cmd(C::MAV_CMD_DO_SET_MODE, [0.0, 4.0, 6.0]),
            Ok(Command::Other(176)),
            "no custom mode flag"
        );
        let e = cmd(C::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 2.5]).unwrap_err();
        assert!(e.to_string().contains("param3"), "{e}");
        assert_eq!(
            cmd(C::MAV_CMD_INJECT_FAILURE, [101.0, 1.0, 3.0]),
            Ok(Command::InjectFailure {
                instance: 3,
                off: true
            })
        );
        assert_eq!(
            cmd(C::MAV_CMD_INJECT_FAILURE, [101.0, 0.0, 3.0]),
            Ok(Command::InjectFailure {
                instance: 3,
                off: false
            })
        );
        assert_eq!(
            cmd(C::MAV_CMD_INJECT_FAILURE, [101.0, 2.0, 3.0]),
            Ok(Command::Other(420))
        );
        let e = cmd(C::MAV_CMD_INJECT_FAILURE, [101.0, 1.0, f32::NAN]).unwrap_err();
        assert_eq!((e.message(), e.field()), ("COMMAND_LONG", "param3"));
        assert_eq!(cmd(C::MAV_CMD_USER_1, [f32::NAN; 3]), Ok(Command::LatchU0));
        assert_eq!(
            cmd(C::MAV_CMD_SET_MESSAGE_INTERVAL, [31.0, 5000.0, 0.0]),
            Ok(Command::SetMessageInterval {
                message_id: 31,
                interval: MessageInterval::Micros(5000)
            })
        );
        assert_eq!(
            cmd(C::MAV_CMD_SET_MESSAGE_INTERVAL, [31.0, -1.0, 0.0]),
            Ok(Command::SetMessageInterval {
                message_id: 31,
                interval: MessageInterval::Disabled
            })
        );
        // The test helper leaves param7 0: not a height.
        let e = cmd(C::MAV_CMD_NAV_TAKEOFF, [0.0; 3]).unwrap_err();
        assert_eq!(e.field(), "param7");
        assert_eq!(cmd(C::MAV_CMD_NAV_LAND, [0.0; 3]), Ok(Command::Land));
    }

    #[test]
    fn heartbeat_and_ignored() {
        let d = mav::HEARTBEAT_DATA {
            custom_mode: px4_custom_mode(PX4_MAIN_MODE_OFFBOARD, 0),
            mavtype: mav::MavType::MAV_TYPE_QUADROTOR,
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: mav::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        };
        let Inbound::Heartbeat(h) = decode(&hdr(), &MavMessage::HEARTBEAT(d)).unwrap() else {
            panic!()
        };
        assert!(h.armed && h.is_offboard());
        assert_eq!(h.px4_main_mode(), Some(6));
        assert_eq!(h.mav_type, 2);
        let t = MavMessage::SYSTEM_TIME(mav::SYSTEM_TIME_DATA::default());
        assert_eq!(decode(&hdr(), &t), Ok(Inbound::Ignored(2)));
    }

    #[test]
    fn wrap() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
    }
}
