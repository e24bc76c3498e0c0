//! The start-up check that PX4 and the daemon agree on each message's layout.
//!
//! From v1.15, PX4's uxrce_dds_client answers a MessageFormatRequest on
//! `/fmu/in/message_format_request` with a MessageFormatResponse on
//! `/fmu/out/message_format_response`: the request's topic name echoed, `success` when the
//! part after its last `/` names a uORB topic, and that topic's `message_hash`. PX4's
//! generator computes the hash as a 32-bit FNV-1a over one line `"<type> <name>\n"` per
//! field, in `.msg` order (nested types would add their fields after the field's line;
//! none of the messages here has one). The generator here computes the same hash and
//! stores it per message and release ([`crate::MessageInfo::hash`]).

use std::time::Duration;

use crate::topics::Px4Topic;
use crate::wire::FormatResponse;
use crate::{Release, message_info};

/// The messages whose layouts the start-up check compares: every one the daemon and the
/// offboard gate write or read.
pub const CHECKED: [Px4Topic; 6] = [
    Px4Topic::ActuatorMotors,
    Px4Topic::OffboardControlMode,
    Px4Topic::VehicleCommand,
    Px4Topic::VehicleStatus,
    Px4Topic::VehicleControlMode,
    Px4Topic::VehicleCommandAck,
];

/// How often the requests still unanswered are sent again (while DDS discovery matches
/// the endpoints, the first ones reach no one). Six small samples per round; at 200 ms the
/// check took 1.8 s between two processes on loopback, at 20 ms 0.5 s, which is discovery
/// (docs/performance.md).
pub const RETRY: Duration = Duration::from_millis(20);

/// 32-bit FNV-1a (offset basis 0x811c9dc5, prime 0x01000193), over bytes.
pub fn fnv1a32(data: &[u8]) -> u32 {
    data.iter().fold(0x811c_9dc5u32, |h, &b| {
        (h ^ b as u32).wrapping_mul(0x0100_0193)
    })
}

/// The topic name to put in a MessageFormatRequest for message `uorb_name`, e.g.
/// `/fmu/out/vehicle_status` (PX4 looks up the part after the last `/`).
pub fn request_topic_name(uorb_name: &str, direction: crate::topics::Direction) -> String {
    match direction {
        crate::topics::Direction::In => format!("/fmu/in/{uorb_name}"),
        crate::topics::Direction::Out => format!("/fmu/out/{uorb_name}"),
    }
}

/// Why a message's format does not match, or could not be checked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FormatError {
    #[error(
        "PX4 message {message}: format hash {got:#010x} does not match the expected \
         {expected:#010x} of PX4 {release}; the vehicle runs another PX4 release or a \
         modified {message}.msg (set the release to the one it runs)"
    )]
    Mismatch {
        message: &'static str,
        release: Release,
        expected: u32,
        got: u32,
    },
    #[error("PX4 does not know topic `{topic}` (message_format_response success = false)")]
    UnknownTopic { topic: String },
    #[error("message_format_response names topic `{got}`, expected `{expected}`")]
    OtherTopic { expected: String, got: String },
    #[error("message_format_response protocol version {got}, this daemon speaks 1")]
    Protocol { got: u16 },
    #[error("{message} is not one of the generated px4_msgs")]
    NotGenerated { message: String },
}

/// Checks PX4's `response` to the request for message `message` (a px4_msgs type name)
/// sent as `requested_topic`, against what `release` expects.
pub fn check_response(
    release: Release,
    message: &str,
    requested_topic: &str,
    response: &FormatResponse,
) -> Result<(), FormatError> {
    let info = message_info(release, message).ok_or_else(|| FormatError::NotGenerated {
        message: message.to_string(),
    })?;
    if response.protocol_version != 1 {
        return Err(FormatError::Protocol {
            got: response.protocol_version,
        });
    }
    if response.topic_name != requested_topic {
        return Err(FormatError::OtherTopic {
            expected: requested_topic.to_string(),
            got: response.topic_name.clone(),
        });
    }
    if !response.success {
        return Err(FormatError::UnknownTopic {
            topic: requested_topic.to_string(),
        });
    }
    if response.message_hash != info.hash {
        return Err(FormatError::Mismatch {
            message: info.name,
            release,
            expected: info.hash,
            got: response.message_hash,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics::Direction;

    #[test]
    fn fnv1a32_matches_the_published_test_vectors() {
        // Test vectors of the FNV reference (draft-eastlake-fnv): "", "a", "foobar".
        assert_eq!(fnv1a32(b""), 0x811c9dc5);
        assert_eq!(fnv1a32(b"a"), 0xe40c292c);
        assert_eq!(fnv1a32(b"foobar"), 0xbf9cf968);
    }

    #[test]
    fn stored_hashes_are_the_hash_of_the_stored_field_lines() {
        for r in Release::ALL {
            for m in crate::messages(r) {
                assert_eq!(
                    fnv1a32(m.hashed_fields.as_bytes()),
                    m.hash,
                    "{} {r}",
                    m.name
                );
            }
        }
    }

    #[test]
    fn actuator_motors_hash_is_over_its_four_field_lines() {
        let info = message_info(Release::V1_16, "ActuatorMotors").unwrap();
        let text = "uint64 timestamp\nuint64 timestamp_sample\nuint16 reversible_flags\nfloat32[12] control\n";
        assert_eq!(info.hashed_fields, text);
        assert_eq!(info.hash, fnv1a32(text.as_bytes()));
    }

    #[test]
    fn a_layout_change_between_releases_changes_the_hash() {
        let a = message_info(Release::V1_17, "VehicleControlMode").unwrap();
        let b = message_info(Release::V1_18, "VehicleControlMode").unwrap();
        assert_ne!(a.hash, b.hash);
        let a = message_info(Release::V1_15, "VehicleStatus").unwrap();
        let b = message_info(Release::V1_16, "VehicleStatus").unwrap();
        assert_ne!(a.hash, b.hash);
    }

    fn response(topic: &str, success: bool, hash: u32) -> FormatResponse {
        FormatResponse {
            protocol_version: 1,
            topic_name: topic.into(),
            success,
            message_hash: hash,
        }
    }

    #[test]
    fn accepts_the_expected_hash_and_names_everything_on_a_mismatch() {
        let topic = request_topic_name("vehicle_control_mode", Direction::Out);
        assert_eq!(topic, "/fmu/out/vehicle_control_mode");
        let v18 = message_info(Release::V1_18, "VehicleControlMode")
            .unwrap()
            .hash;
        let v17 = message_info(Release::V1_17, "VehicleControlMode")
            .unwrap()
            .hash;
        assert_eq!(
            check_response(
                Release::V1_18,
                "VehicleControlMode",
                &topic,
                &response(&topic, true, v18)
            ),
            Ok(())
        );
        let err = check_response(
            Release::V1_18,
            "VehicleControlMode",
            &topic,
            &response(&topic, true, v17),
        )
        .unwrap_err();
        assert_eq!(
            err,
            FormatError::Mismatch {
                message: "VehicleControlMode",
                release: Release::V1_18,
                expected: v18,
                got: v17
            }
        );
        let text = err.to_string();
        assert!(
            text.contains("VehicleControlMode") && text.contains("1.18"),
            "{text}"
        );
        assert!(
            text.contains(&format!("{v18:#010x}")) && text.contains(&format!("{v17:#010x}")),
            "{text}"
        );
    }

    #[test]
    fn refuses_unknown_topic_other_topic_and_protocol() {
        let topic = "/fmu/out/vehicle_status";
        let h = message_info(Release::V1_15, "VehicleStatus").unwrap().hash;
        assert!(matches!(
            check_response(
                Release::V1_15,
                "VehicleStatus",
                topic,
                &response(topic, false, 0)
            ),
            Err(FormatError::UnknownTopic { .. })
        ));
        assert!(matches!(
            check_response(
                Release::V1_15,
                "VehicleStatus",
                topic,
                &response("/fmu/out/other", true, h)
            ),
            Err(FormatError::OtherTopic { .. })
        ));
        let mut r = response(topic, true, h);
        r.protocol_version = 2;
        assert_eq!(
            check_response(Release::V1_15, "VehicleStatus", topic, &r),
            Err(FormatError::Protocol { got: 2 })
        );
    }
}
