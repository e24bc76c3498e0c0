//! The PX4 releases this crate speaks, and what is known about each message per release.

use std::fmt;
use std::str::FromStr;

/// A PX4 release whose px4_msgs this crate was generated from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Release {
    V1_15,
    V1_16,
    V1_17,
    V1_18,
}

impl Release {
    pub const ALL: [Release; 4] = [
        Release::V1_15,
        Release::V1_16,
        Release::V1_17,
        Release::V1_18,
    ];

    /// `"1.15"` .. `"1.18"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Release::V1_15 => "1.15",
            Release::V1_16 => "1.16",
            Release::V1_17 => "1.17",
            Release::V1_18 => "1.18",
        }
    }

    /// From v1.16 on, PX4 appends `_v<N>` to the topic of a message whose
    /// MESSAGE_VERSION N is not 0 (v1.15 has no message versions).
    pub fn versions_topics(self) -> bool {
        self >= Release::V1_16
    }
}

impl fmt::Display for Release {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A release string that is not one of [`Release::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("PX4 release `{0}` is not supported (supported: 1.15, 1.16, 1.17, 1.18)")]
pub struct UnknownRelease(pub String);

impl FromStr for Release {
    type Err = UnknownRelease;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim().trim_start_matches('v');
        Release::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| UnknownRelease(s.to_string()))
    }
}

/// What the generator recorded about one message of one release.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageInfo {
    /// The px4_msgs type, e.g. `ActuatorMotors`.
    pub name: &'static str,
    /// The uORB topic of the same name, e.g. `actuator_motors`.
    pub uorb_name: &'static str,
    /// `MESSAGE_VERSION` of the `.msg` file (0 when it has none).
    pub message_version: u32,
    /// CDR payload size in bytes, without the 4-byte encapsulation header.
    pub cdr_size: usize,
    /// PX4's 32-bit FNV-1a hash over [`hashed_fields`](Self::hashed_fields).
    pub hash: u32,
    /// The text PX4 hashes: one `"<type> <name>\n"` line per field, in file order.
    pub hashed_fields: &'static str,
}

/// The facts about message `name` (a px4_msgs type name) in `release`.
pub fn message_info(release: Release, name: &str) -> Option<&'static MessageInfo> {
    crate::messages(release).iter().find(|m| m.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_releases_and_names_a_bad_one() {
        assert_eq!("1.16".parse::<Release>(), Ok(Release::V1_16));
        assert_eq!("v1.18".parse::<Release>(), Ok(Release::V1_18));
        let err = "1.14".parse::<Release>().unwrap_err();
        assert!(err.to_string().contains("`1.14`"), "{err}");
    }

    #[test]
    fn every_release_has_every_message() {
        for r in Release::ALL {
            assert_eq!(crate::messages(r).len(), 15, "{r}");
            assert!(message_info(r, "ActuatorMotors").is_some());
        }
        assert!(message_info(Release::V1_15, "NoSuchMessage").is_none());
    }
}
