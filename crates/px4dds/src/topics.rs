//! DDS topic and type names, the way PX4's uxrce_dds_client forms them.
//!
//! Topic: `rt/[<ns>/]fmu/<in|out>/<uorb name>[_v<N>]`; the `rt/` prefix is ROS 2's for
//! topics, and `_v<N>` is appended from v1.16 on when the message's MESSAGE_VERSION N is
//! not 0. Type: `px4_msgs::msg::dds_::<Type>_` (ROS 2's DDS type-name mangling).

use crate::{Release, message_info};

/// `in` topics are read by PX4, `out` topics written by it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    In,
    Out,
}

impl Direction {
    fn as_str(self) -> &'static str {
        match self {
            Direction::In => "in",
            Direction::Out => "out",
        }
    }
}

/// The topics the daemon uses, with their direction as PX4's default dds_topics.yaml
/// exports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Px4Topic {
    ActuatorMotors,
    OffboardControlMode,
    VehicleCommand,
    MessageFormatRequest,
    VehicleStatus,
    VehicleControlMode,
    VehicleCommandAck,
    VehicleOdometry,
    VehicleAttitude,
    SensorCombined,
    FailsafeFlags,
    MessageFormatResponse,
}

impl Px4Topic {
    pub const ALL: [Px4Topic; 12] = [
        Px4Topic::ActuatorMotors,
        Px4Topic::OffboardControlMode,
        Px4Topic::VehicleCommand,
        Px4Topic::MessageFormatRequest,
        Px4Topic::VehicleStatus,
        Px4Topic::VehicleControlMode,
        Px4Topic::VehicleCommandAck,
        Px4Topic::VehicleOdometry,
        Px4Topic::VehicleAttitude,
        Px4Topic::SensorCombined,
        Px4Topic::FailsafeFlags,
        Px4Topic::MessageFormatResponse,
    ];

    /// The px4_msgs type carried on the topic.
    pub fn message(self) -> &'static str {
        match self {
            Px4Topic::ActuatorMotors => "ActuatorMotors",
            Px4Topic::OffboardControlMode => "OffboardControlMode",
            Px4Topic::VehicleCommand => "VehicleCommand",
            Px4Topic::MessageFormatRequest => "MessageFormatRequest",
            Px4Topic::VehicleStatus => "VehicleStatus",
            Px4Topic::VehicleControlMode => "VehicleControlMode",
            Px4Topic::VehicleCommandAck => "VehicleCommandAck",
            Px4Topic::VehicleOdometry => "VehicleOdometry",
            Px4Topic::VehicleAttitude => "VehicleAttitude",
            Px4Topic::SensorCombined => "SensorCombined",
            Px4Topic::FailsafeFlags => "FailsafeFlags",
            Px4Topic::MessageFormatResponse => "MessageFormatResponse",
        }
    }

    pub fn direction(self) -> Direction {
        match self {
            Px4Topic::ActuatorMotors
            | Px4Topic::OffboardControlMode
            | Px4Topic::VehicleCommand
            | Px4Topic::MessageFormatRequest => Direction::In,
            _ => Direction::Out,
        }
    }

    /// The uORB name (the topic name without namespace, direction or version).
    pub fn uorb_name(self) -> &'static str {
        self.info(Release::V1_15).uorb_name
    }

    /// The generator's facts about this topic's message in `release`.
    pub fn info(self, release: Release) -> &'static crate::MessageInfo {
        message_info(release, self.message()).expect("every Px4Topic message is generated")
    }

    /// The DDS topic name in `release` under namespace `ns` (None or "" for none).
    pub fn topic_name(self, release: Release, ns: Option<&str>) -> String {
        topic_name(
            ns,
            self.direction(),
            self.uorb_name(),
            self.info(release).message_version,
            release,
        )
    }

    /// The DDS type name, `px4_msgs::msg::dds_::<Type>_`.
    pub fn type_name(self) -> String {
        type_name(self.message())
    }
}

/// The uORB name, e.g. `vehicle_status`.
impl std::fmt::Display for Px4Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.uorb_name())
    }
}

/// `rt/[<ns>/]fmu/<dir>/<name>[_v<version>]`, the suffix only when `release` versions
/// topics and `version` is not 0.
pub fn topic_name(
    ns: Option<&str>,
    dir: Direction,
    name: &str,
    version: u32,
    release: Release,
) -> String {
    let mut t = String::from("rt/");
    if let Some(ns) = ns.map(|n| n.trim_matches('/')).filter(|n| !n.is_empty()) {
        t.push_str(ns);
        t.push('/');
    }
    t.push_str("fmu/");
    t.push_str(dir.as_str());
    t.push('/');
    t.push_str(name);
    if release.versions_topics() && version != 0 {
        t.push_str(&format!("_v{version}"));
    }
    t
}

/// `px4_msgs::msg::dds_::<Type>_`.
pub fn type_name(message: &str) -> String {
    format!("px4_msgs::msg::dds_::{message}_")
}

#[cfg(test)]
mod tests {
    use super::*;
    use Px4Topic::*;

    #[test]
    fn names_without_namespace_per_release() {
        for r in Release::ALL {
            assert_eq!(
                ActuatorMotors.topic_name(r, None),
                "rt/fmu/in/actuator_motors"
            );
            assert_eq!(
                OffboardControlMode.topic_name(r, None),
                "rt/fmu/in/offboard_control_mode"
            );
            assert_eq!(
                VehicleCommand.topic_name(r, None),
                "rt/fmu/in/vehicle_command"
            );
            assert_eq!(
                VehicleControlMode.topic_name(r, None),
                "rt/fmu/out/vehicle_control_mode"
            );
        }
        assert_eq!(
            VehicleStatus.topic_name(Release::V1_15, None),
            "rt/fmu/out/vehicle_status"
        );
        assert_eq!(
            VehicleStatus.topic_name(Release::V1_16, None),
            "rt/fmu/out/vehicle_status_v1"
        );
        assert_eq!(
            VehicleStatus.topic_name(Release::V1_17, None),
            "rt/fmu/out/vehicle_status_v1"
        );
        assert_eq!(
            VehicleStatus.topic_name(Release::V1_18, None),
            "rt/fmu/out/vehicle_status_v4"
        );
        assert_eq!(
            VehicleCommandAck.topic_name(Release::V1_17, None),
            "rt/fmu/out/vehicle_command_ack"
        );
        assert_eq!(
            VehicleCommandAck.topic_name(Release::V1_18, None),
            "rt/fmu/out/vehicle_command_ack_v1"
        );
    }

    #[test]
    fn namespace_goes_between_rt_and_fmu() {
        assert_eq!(
            ActuatorMotors.topic_name(Release::V1_16, Some("px4_2")),
            "rt/px4_2/fmu/in/actuator_motors"
        );
        assert_eq!(
            VehicleStatus.topic_name(Release::V1_16, Some("/px4_2/")),
            "rt/px4_2/fmu/out/vehicle_status_v1"
        );
        assert_eq!(
            ActuatorMotors.topic_name(Release::V1_16, Some("")),
            "rt/fmu/in/actuator_motors"
        );
    }

    #[test]
    fn v1_15_never_suffixes_even_a_versioned_message() {
        assert_eq!(
            topic_name(None, Direction::Out, "vehicle_status", 1, Release::V1_15),
            "rt/fmu/out/vehicle_status"
        );
        assert_eq!(
            topic_name(None, Direction::Out, "vehicle_status", 1, Release::V1_16),
            "rt/fmu/out/vehicle_status_v1"
        );
    }

    #[test]
    fn type_names() {
        assert_eq!(
            ActuatorMotors.type_name(),
            "px4_msgs::msg::dds_::ActuatorMotors_"
        );
        assert_eq!(
            VehicleCommandAck.type_name(),
            "px4_msgs::msg::dds_::VehicleCommandAck_"
        );
    }
}
