//! The PX4 face's rules: which COMMAND_LONG is accepted when (docs/sitl.md, "What the shim
//! accepts, as PX4 would"). Pure: the caller says whether the motor stream is live.

use link::{Command, CommandResult, MessageInterval};
use team::Team;

/// PX4 main mode reported while not in offboard (`PX4_CUSTOM_MAIN_MODE_MANUAL`).
pub const MAIN_MODE_MANUAL: u8 = 1;

/// Message ids of the PX4 streams the shim produces (ATTITUDE_QUATERNION, HIGHRES_IMU,
/// LOCAL_POSITION_NED).
pub const ATTITUDE_QUATERNION: u32 = 31;
pub const HIGHRES_IMU: u32 = 105;
pub const LOCAL_POSITION_NED: u32 = 32;

/// Armed flag and mode of the simulated autopilot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Vehicle {
    pub armed: bool,
    pub offboard: bool,
}

/// What a command asks the shim to do besides answering it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Effect {
    None,
    /// The vehicle switched to offboard.
    Offboard,
    /// The vehicle armed.
    Armed,
    /// The vehicle disarmed (it was armed).
    Disarmed,
    /// Motor failure injection (robot indices), `off` = fail, else restore.
    Failure {
        robots: Vec<usize>,
        off: bool,
    },
    /// A stream's interval changes.
    Interval {
        message_id: u32,
        interval: MessageInterval,
    },
}

impl Vehicle {
    /// PX4 main mode for the heartbeat.
    pub fn main_mode(&self) -> u8 {
        if self.offboard {
            link::PX4_MAIN_MODE_OFFBOARD
        } else {
            MAIN_MODE_MANUAL
        }
    }

    /// Whether the plant is driven by the motor commands (armed in offboard).
    pub fn flying(&self) -> bool {
        self.armed && self.offboard
    }

    /// The answer to `cmd` and its effect; `stream_live`: a motor message arrived within
    /// the stream timeout.
    pub fn command(
        &mut self,
        cmd: Command,
        stream_live: bool,
        team: &Team,
    ) -> (CommandResult, Effect) {
        use CommandResult::{Accepted, Denied, Unsupported};
        match cmd {
            Command::SetOffboard => {
                if !stream_live {
                    (Denied, Effect::None)
                } else if self.offboard {
                    (Accepted, Effect::None)
                } else {
                    self.offboard = true;
                    (Accepted, Effect::Offboard)
                }
            }
            Command::Arm(true) => {
                if !(self.offboard && stream_live) {
                    (Denied, Effect::None)
                } else if self.armed {
                    (Accepted, Effect::None)
                } else {
                    self.armed = true;
                    (Accepted, Effect::Armed)
                }
            }
            Command::Arm(false) | Command::ForceDisarm => {
                if self.armed {
                    self.armed = false;
                    (Accepted, Effect::Disarmed)
                } else {
                    (Accepted, Effect::None)
                }
            }
            Command::SetMessageInterval {
                message_id,
                interval,
            } => {
                if [ATTITUDE_QUATERNION, HIGHRES_IMU, LOCAL_POSITION_NED].contains(&message_id) {
                    (
                        Accepted,
                        Effect::Interval {
                            message_id,
                            interval,
                        },
                    )
                } else {
                    (Denied, Effect::None)
                }
            }
            Command::InjectFailure { instance, off } => {
                let robots: Vec<usize> = if instance == 0 {
                    (0..team.robots.len()).collect()
                } else {
                    team.robots
                        .iter()
                        .position(|r| r.id == instance)
                        .into_iter()
                        .collect()
                };
                if robots.is_empty() {
                    (Denied, Effect::None)
                } else {
                    (Accepted, Effect::Failure { robots, off })
                }
            }
            Command::LatchU0 | Command::Land | Command::Takeoff { .. } | Command::Other(_) => {
                (Unsupported, Effect::None)
            }
        }
    }

    /// The motor stream was lost while flying: PX4 leaves offboard and disarms.
    /// Returns whether anything changed.
    pub fn stream_lost(&mut self) -> bool {
        let was = self.flying();
        if was {
            self.armed = false;
            self.offboard = false;
        }
        was
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn team() -> Team {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/rectangle.toml");
        Team::load(path).expect("rectangle team").team
    }

    #[test]
    fn offboard_and_arming_need_a_live_stream() {
        let team = team();
        let mut v = Vehicle::default();
        use CommandResult::*;
        assert_eq!(
            v.command(Command::Arm(true), true, &team).0,
            Denied,
            "not offboard"
        );
        assert_eq!(v.command(Command::SetOffboard, false, &team).0, Denied);
        assert_eq!(
            v.command(Command::SetOffboard, true, &team),
            (Accepted, Effect::Offboard)
        );
        assert_eq!(v.main_mode(), link::PX4_MAIN_MODE_OFFBOARD);
        assert_eq!(
            v.command(Command::Arm(true), false, &team).0,
            Denied,
            "no stream"
        );
        assert_eq!(
            v.command(Command::Arm(true), true, &team),
            (Accepted, Effect::Armed)
        );
        assert!(v.flying());
        assert!(v.stream_lost());
        assert!(!v.armed && !v.offboard);
        assert_eq!(v.main_mode(), MAIN_MODE_MANUAL);
        assert_eq!(
            v.command(Command::Arm(false), false, &team),
            (Accepted, Effect::None)
        );
    }

    #[test]
    fn failures_intervals_and_unknown_commands() {
        let team = team();
        let mut v = Vehicle::default();
        use CommandResult::*;
        let id = team.robots[2].id;
        assert_eq!(
            v.command(
                Command::InjectFailure {
                    instance: id,
                    off: true
                },
                false,
                &team
            ),
            (
                Accepted,
                Effect::Failure {
                    robots: vec![2],
                    off: true
                }
            )
        );
        assert_eq!(
            v.command(
                Command::InjectFailure {
                    instance: 0,
                    off: false
                },
                false,
                &team
            )
            .1,
            Effect::Failure {
                robots: (0..team.robots.len()).collect(),
                off: false
            }
        );
        assert_eq!(
            v.command(
                Command::InjectFailure {
                    instance: 99,
                    off: true
                },
                false,
                &team
            )
            .0,
            Denied
        );
        let interval = MessageInterval::Micros(5000);
        assert_eq!(
            v.command(
                Command::SetMessageInterval {
                    message_id: HIGHRES_IMU,
                    interval
                },
                false,
                &team
            ),
            (
                Accepted,
                Effect::Interval {
                    message_id: HIGHRES_IMU,
                    interval
                }
            )
        );
        assert_eq!(
            v.command(
                Command::SetMessageInterval {
                    message_id: 0,
                    interval
                },
                false,
                &team
            )
            .0,
            Denied
        );
        assert_eq!(v.command(Command::Other(22), true, &team).0, Unsupported);
        assert_eq!(v.command(Command::LatchU0, true, &team).0, Unsupported);
    }
}
