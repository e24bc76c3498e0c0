//! The CDR bytes of the messages the daemon writes and reads, for any supported release.
//!
//! A DDS sample of a px4_msgs type is a 4-byte encapsulation header (`00 01 00 00`:
//! plain CDR, little-endian) followed by the fields in `.msg` order, each aligned to its
//! own size (PX4's `ucdr` serializer; arrays to their element's size). The daemon fills
//! `timestamp` with 0: PX4 replaces a zero timestamp with its own time of arrival
//! (`ucdr_deserialize_*` in PX4's generated code), so no clock sync is needed on the way in.
//!
//! The values here ([`Status`], [`ControlMode`], [`Ack`], [`Command`], ...) are the same
//! for every release; the functions pick the release's struct.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::px4_msgs::{v1_15, v1_16, v1_17, v1_18};
use crate::{MessageInfo, Release, message_info};

/// The encapsulation header of plain little-endian CDR (RTPS `CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Size of `topic_name` in MessageFormatRequest/Response (`char[50]`, NUL-terminated).
pub const FORMAT_TOPIC_NAME_LEN: usize = 50;

/// Runs `$body` with `$m` naming the generated module of `$release`.
macro_rules! with_release {
    ($release:expr, $m:ident => $body:expr) => {
        match $release {
            Release::V1_15 => {
                use v1_15 as $m;
                $body
            }
            Release::V1_16 => {
                use v1_16 as $m;
                $body
            }
            Release::V1_17 => {
                use v1_17 as $m;
                $body
            }
            Release::V1_18 => {
                use v1_18 as $m;
                $body
            }
        }
    };
}

/// A sample that is not a valid message of the expected type and release.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error(
        "{message} (PX4 {release}): sample of {got} bytes, need {need} (4-byte header + {payload})"
    )]
    TooShort {
        message: &'static str,
        release: Release,
        got: usize,
        need: usize,
        payload: usize,
    },
    #[error("{message} (PX4 {release}): encapsulation {got:02x?} is not little-endian CDR (00 01)")]
    Encapsulation {
        message: &'static str,
        release: Release,
        got: [u8; 2],
    },
    #[error("{message} (PX4 {release}): CDR: {detail}")]
    Cdr {
        message: &'static str,
        release: Release,
        detail: String,
    },
    #[error("MessageFormatRequest: topic name `{0}` is longer than 49 bytes")]
    TopicNameTooLong(String),
}

fn info(release: Release, name: &str) -> &'static MessageInfo {
    message_info(release, name).expect("wire only uses generated messages")
}

/// Header + CDR of any generated message.
pub fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(value)
        .expect("fixed-size px4_msgs structs always serialize");
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    out
}

/// Decodes a sample (header + CDR) as message `name` of `release`. Bytes beyond the
/// message's size are accepted (DDS may pad a sample to a multiple of 4).
pub fn decode<T: DeserializeOwned>(
    release: Release,
    name: &str,
    sample: &[u8],
) -> Result<T, WireError> {
    let info = info(release, name);
    let need = 4 + info.cdr_size;
    if sample.len() < need {
        return Err(WireError::TooShort {
            message: info.name,
            release,
            got: sample.len(),
            need,
            payload: info.cdr_size,
        });
    }
    if sample[0..2] != CDR_LE_HEADER[0..2] {
        return Err(WireError::Encapsulation {
            message: info.name,
            release,
            got: [sample[0], sample[1]],
        });
    }
    decode_payload(info, release, &sample[4..])
}

/// Decodes the CDR payload (no header) of message `info` in `release`.
fn decode_payload<T: DeserializeOwned>(
    info: &'static MessageInfo,
    release: Release,
    payload: &[u8],
) -> Result<T, WireError> {
    if payload.len() < info.cdr_size {
        return Err(WireError::TooShort {
            message: info.name,
            release,
            got: payload.len() + 4,
            need: info.cdr_size + 4,
            payload: info.cdr_size,
        });
    }
    cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(payload)
        .map(|(v, _)| v)
        .map_err(|e| WireError::Cdr {
            message: info.name,
            release,
            detail: e.to_string(),
        })
}

/// ActuatorMotors: `control[i]` drives PX4's output function `Motor i+1`, in [-1, 1]
/// (0 = minimum, NaN = stopped). Same layout in every supported release.
pub fn actuator_motors(release: Release, control: &[f32; 12]) -> Vec<u8> {
    actuator_motors_sampled(release, control, 0)
}

/// ActuatorMotors with `timestamp_sample`: the time [µs] of the sensor sample the
/// controls answer (PX4 reads it for its control latency; the SITL shim's lockstep
/// matches it to the step it published).
pub fn actuator_motors_sampled(
    release: Release,
    control: &[f32; 12],
    timestamp_sample: u64,
) -> Vec<u8> {
    with_release!(release, m => encode(&m::ActuatorMotors { control: *control, timestamp_sample, ..Default::default() }))
}

/// ActuatorMotors decoded: `(timestamp_sample, control)`.
pub fn decode_actuator_motors(
    release: Release,
    sample: &[u8],
) -> Result<(u64, [f32; 12]), WireError> {
    with_release!(release, m => {
        let s: m::ActuatorMotors = decode(release, "ActuatorMotors", sample)?;
        Ok((s.timestamp_sample, s.control))
    })
}

/// OffboardControlMode decoded: whether `direct_actuator` is set.
pub fn decode_offboard_direct_actuator(release: Release, sample: &[u8]) -> Result<bool, WireError> {
    with_release!(release, m => {
        let s: m::OffboardControlMode = decode(release, "OffboardControlMode", sample)?;
        Ok(s.direct_actuator)
    })
}

/// OffboardControlMode with only `direct_actuator` set: the offboard heartbeat.
pub fn offboard_direct_actuator(release: Release) -> Vec<u8> {
    with_release!(release, m => encode(&m::OffboardControlMode { direct_actuator: true, ..Default::default() }))
}

/// A VehicleCommand, as the daemon sends it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub command: u32,
    pub param1: f32,
    pub param2: f32,
    pub target_system: u8,
    pub target_component: u8,
    pub source_system: u8,
    pub source_component: u16,
    pub from_external: bool,
}

pub fn vehicle_command(release: Release, c: &Command) -> Vec<u8> {
    with_release!(release, m => encode(&m::VehicleCommand {
        command: c.command,
        param1: c.param1,
        param2: c.param2,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        target_system: c.target_system,
        target_component: c.target_component,
        source_system: c.source_system,
        source_component: c.source_component,
        confirmation: 0,
        from_external: c.from_external,
        ..Default::default()
    }))
}

/// MessageFormatRequest for `topic_name` (PX4 matches the part after the last `/`
/// against its uORB topic names, e.g. `/fmu/out/vehicle_status`).
pub fn message_format_request(release: Release, topic_name: &str) -> Result<Vec<u8>, WireError> {
    if topic_name.len() >= FORMAT_TOPIC_NAME_LEN {
        return Err(WireError::TopicNameTooLong(topic_name.to_string()));
    }
    let mut name = [0u8; FORMAT_TOPIC_NAME_LEN];
    name[..topic_name.len()].copy_from_slice(topic_name.as_bytes());
    Ok(
        with_release!(release, m => encode(&m::MessageFormatRequest {
            protocol_version: m::MessageFormatRequest::LATEST_PROTOCOL_VERSION,
            topic_name: name,
            ..Default::default()
        })),
    )
}

/// What the daemon reads from vehicle_status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    pub timestamp_us: u64,
    pub nav_state: u8,
    pub arming_state: u8,
    pub failsafe: bool,
}

/// vehicle_status.nav_state of offboard (NAVIGATION_STATE_OFFBOARD, every release).
pub const NAV_STATE_OFFBOARD: u8 = 14;
/// vehicle_status.arming_state of armed (ARMING_STATE_ARMED, every release).
pub const ARMING_STATE_ARMED: u8 = 2;

pub fn decode_vehicle_status(release: Release, sample: &[u8]) -> Result<Status, WireError> {
    with_release!(release, m => {
        let s: m::VehicleStatus = decode(release, "VehicleStatus", sample)?;
        Ok(Status { timestamp_us: s.timestamp, nav_state: s.nav_state, arming_state: s.arming_state, failsafe: s.failsafe })
    })
}

/// What the daemon reads from vehicle_control_mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlMode {
    pub timestamp_us: u64,
    pub armed: bool,
    pub offboard_enabled: bool,
    pub allocation_enabled: bool,
}

pub fn decode_vehicle_control_mode(
    release: Release,
    sample: &[u8],
) -> Result<ControlMode, WireError> {
    with_release!(release, m => {
        let s: m::VehicleControlMode = decode(release, "VehicleControlMode", sample)?;
        Ok(ControlMode {
            timestamp_us: s.timestamp,
            armed: s.flag_armed,
            offboard_enabled: s.flag_control_offboard_enabled,
            allocation_enabled: s.flag_control_allocation_enabled,
        })
    })
}

/// vehicle_command_ack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    pub timestamp_us: u64,
    pub command: u32,
    /// MAV_RESULT: 0 accepted, 1 temporarily rejected, 2 denied, 3 unsupported,
    /// 4 failed, 5 in progress, 6 cancelled.
    pub result: u8,
    pub target_system: u8,
    pub target_component: u16,
}

pub fn decode_vehicle_command_ack(release: Release, sample: &[u8]) -> Result<Ack, WireError> {
    with_release!(release, m => {
        let s: m::VehicleCommandAck = decode(release, "VehicleCommandAck", sample)?;
        Ok(Ack {
            timestamp_us: s.timestamp,
            command: s.command,
            result: s.result,
            target_system: s.target_system,
            target_component: s.target_component,
        })
    })
}

/// message_format_response.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormatResponse {
    pub protocol_version: u16,
    /// The request's topic name, echoed (up to the first NUL).
    pub topic_name: String,
    pub success: bool,
    pub message_hash: u32,
}

pub fn decode_message_format_response(
    release: Release,
    sample: &[u8],
) -> Result<FormatResponse, WireError> {
    with_release!(release, m => {
        let s: m::MessageFormatResponse = decode(release, "MessageFormatResponse", sample)?;
        let end = s.topic_name.iter().position(|&b| b == 0).unwrap_or(s.topic_name.len());
        Ok(FormatResponse {
            protocol_version: s.protocol_version,
            topic_name: String::from_utf8_lossy(&s.topic_name[..end]).into_owned(),
            success: s.success,
            message_hash: s.message_hash,
        })
    })
}

// ---- PX4's side: what a stand-in for PX4 (the SITL shim's DDS face) writes and reads ----

/// VehicleCommand decoded (the fields a stand-in for PX4 acts on).
pub fn decode_vehicle_command(release: Release, sample: &[u8]) -> Result<Command, WireError> {
    with_release!(release, m => {
        let s: m::VehicleCommand = decode(release, "VehicleCommand", sample)?;
        Ok(Command {
            command: s.command,
            param1: s.param1,
            param2: s.param2,
            target_system: s.target_system,
            target_component: s.target_component,
            source_system: s.source_system,
            source_component: s.source_component,
            from_external: s.from_external,
        })
    })
}

/// vehicle_status with these values, every other field 0.
pub fn vehicle_status(release: Release, s: &Status) -> Vec<u8> {
    with_release!(release, m => encode(&m::VehicleStatus {
        timestamp: s.timestamp_us,
        nav_state: s.nav_state,
        arming_state: s.arming_state,
        failsafe: s.failsafe,
        ..Default::default()
    }))
}

/// vehicle_control_mode with these values, every other flag false.
pub fn vehicle_control_mode(release: Release, c: &ControlMode) -> Vec<u8> {
    with_release!(release, m => encode(&m::VehicleControlMode {
        timestamp: c.timestamp_us,
        flag_armed: c.armed,
        flag_control_offboard_enabled: c.offboard_enabled,
        flag_control_allocation_enabled: c.allocation_enabled,
        ..Default::default()
    }))
}

/// vehicle_command_ack with these values (`from_external` false: PX4's own answer).
pub fn vehicle_command_ack(release: Release, a: &Ack) -> Vec<u8> {
    with_release!(release, m => encode(&m::VehicleCommandAck {
        timestamp: a.timestamp_us,
        command: a.command,
        result: a.result,
        target_system: a.target_system,
        target_component: a.target_component,
        ..Default::default()
    }))
}

/// The topic name of a MessageFormatRequest (up to the first NUL) and its protocol version.
pub fn decode_message_format_request(
    release: Release,
    sample: &[u8],
) -> Result<(u16, String), WireError> {
    with_release!(release, m => {
        let s: m::MessageFormatRequest = decode(release, "MessageFormatRequest", sample)?;
        let end = s.topic_name.iter().position(|&b| b == 0).unwrap_or(s.topic_name.len());
        Ok((s.protocol_version, String::from_utf8_lossy(&s.topic_name[..end]).into_owned()))
    })
}

/// MessageFormatResponse with these values (the topic name cut to 49 bytes).
pub fn message_format_response(release: Release, r: &FormatResponse) -> Vec<u8> {
    let mut name = [0u8; FORMAT_TOPIC_NAME_LEN];
    let n = r.topic_name.len().min(FORMAT_TOPIC_NAME_LEN - 1);
    name[..n].copy_from_slice(&r.topic_name.as_bytes()[..n]);
    with_release!(release, m => encode(&m::MessageFormatResponse {
        protocol_version: r.protocol_version,
        topic_name: name,
        success: r.success,
        message_hash: r.message_hash,
        ..Default::default()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_request_and_response_round_trip() {
        for r in Release::ALL {
            let q = message_format_request(r, "/fmu/out/vehicle_status").unwrap();
            assert_eq!(
                decode_message_format_request(r, &q),
                Ok((1, "/fmu/out/vehicle_status".into()))
            );
            let resp = FormatResponse {
                protocol_version: 1,
                topic_name: "/fmu/in/actuator_motors".into(),
                success: true,
                message_hash: 0xdead_beef,
            };
            assert_eq!(
                decode_message_format_response(r, &message_format_response(r, &resp)),
                Ok(resp)
            );
        }
    }

    #[test]
    fn px4_side_round_trips_in_every_release() {
        for r in Release::ALL {
            let st = Status {
                timestamp_us: 7,
                nav_state: NAV_STATE_OFFBOARD,
                arming_state: ARMING_STATE_ARMED,
                failsafe: true,
            };
            assert_eq!(
                decode_vehicle_status(r, &vehicle_status(r, &st)),
                Ok(st),
                "{r}"
            );
            let cm = ControlMode {
                timestamp_us: 8,
                armed: true,
                offboard_enabled: true,
                allocation_enabled: false,
            };
            assert_eq!(
                decode_vehicle_control_mode(r, &vehicle_control_mode(r, &cm)),
                Ok(cm),
                "{r}"
            );
            let ack = Ack {
                timestamp_us: 9,
                command: 400,
                result: 2,
                target_system: 1,
                target_component: 191,
            };
            assert_eq!(
                decode_vehicle_command_ack(r, &vehicle_command_ack(r, &ack)),
                Ok(ack),
                "{r}"
            );
            let c = Command {
                command: 176,
                param1: 1.0,
                param2: 6.0,
                target_system: 1,
                target_component: 1,
                source_system: 1,
                source_component: 191,
                from_external: true,
            };
            assert_eq!(
                decode_vehicle_command(r, &vehicle_command(r, &c)),
                Ok(c),
                "{r}"
            );
            let mut control = [f32::NAN; 12];
            control[2] = 0.25;
            let (t, back) =
                decode_actuator_motors(r, &actuator_motors_sampled(r, &control, 5_000)).unwrap();
            assert_eq!(t, 5_000);
            assert_eq!(back[2], 0.25);
            assert!(back[0].is_nan());
            assert_eq!(
                decode_offboard_direct_actuator(r, &offboard_direct_actuator(r)),
                Ok(true)
            );
        }
    }
}
