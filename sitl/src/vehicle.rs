//! The PX4 face's rules: which COMMAND_LONG is accepted when (docs/sitl.md, "What the shim
//! accepts, as PX4 would"). Pure: the caller says whether the motor stream of an offboard
//! link is live, whether the vehicle is landed and whether failure injection is enabled
//! (SYS_FAILURE_EN).
//!
//! A refusal answers as PX4's commander does: a mode switch or an arm/disarm that PX4's
//! rules refuse is MAV_RESULT_TEMPORARILY_REJECTED with PX4's STATUSTEXT ([`Effect::Refused`]);
//! DENIED is left for what the shim itself cannot do (HOLD in flight) and for bad input.

use link::{Command, CommandResult, MessageInterval};
use team::Team;

/// The mode outside offboard: HOLD (`PX4_CUSTOM_MAIN_MODE_AUTO`, sub mode
/// `PX4_CUSTOM_SUB_MODE_AUTO_LOITER`), where PX4 SITL without RC starts and may arm.
pub const MAIN_MODE_AUTO: u8 = link::PX4_MAIN_MODE_AUTO;
pub const SUB_MODE_LOITER: u8 = 3;
/// PX4 main modes that need manual control input (sticks): MANUAL, ALTCTL, POSCTL,
/// ACRO, STABILIZED, RATTITUDE.
const STICK_MODES: [u8; 6] = [1, 2, 3, 5, 7, 8];

/// The STATUSTEXTs of the refusals: PX4's commander's wording for the mode switch and the
/// disarm; the arming and stick-mode ones say what PX4's checks refuse.
pub const NO_OFFBOARD: &str = "Switching to Offboard is currently not available";
pub const NO_MANUAL: &str = "Switching to a manual mode is currently not available: no RC";
pub const NO_SIGNAL_ARM: &str = "Arming denied: no offboard signal";
pub const NOT_LANDED: &str = "Disarming denied: not landed";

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
    /// The vehicle left offboard for HOLD.
    Hold,
    /// The vehicle armed.
    Armed,
    /// The vehicle disarmed (it was armed).
    Disarmed,
    /// Motor failure injection (robot indices), `off` = fail, else restore.
    Failure {
        robots: Vec<usize>,
        off: bool,
    },
    /// PX4 refused the command: this CRITICAL STATUSTEXT (PX4's wording) goes out.
    Refused(&'static str),
    /// A stream's interval changes.
    Interval {
        message_id: u32,
        interval: MessageInterval,
    },
}

/// What a command may depend on besides the vehicle.
#[derive(Debug, Clone, Copy)]
pub struct Conditions<'a> {
    /// A motor message from an offboard link arrived within COM_OF_LOSS_T.
    pub stream_live: bool,
    /// SYS_FAILURE_EN = 1.
    pub failure_injection: bool,
    /// The vehicle is on the ground (EXTENDED_SYS_STATE's ON_GROUND): a plain disarm is
    /// refused otherwise.
    pub landed: bool,
    pub team: &'a Team,
}

impl Vehicle {
    /// PX4 (main mode, sub mode) for the heartbeat: OFFBOARD, or HOLD.
    pub fn mode(&self) -> (u8, u8) {
        if self.offboard {
            (link::PX4_MAIN_MODE_OFFBOARD, 0)
        } else {
            (MAIN_MODE_AUTO, SUB_MODE_LOITER)
        }
    }

    /// Whether the plant is driven by the motor commands (armed in offboard).
    pub fn flying(&self) -> bool {
        self.armed && self.offboard
    }

    /// MAV_CMD_DO_SET_MODE to PX4's (`main`, `sub`) mode (custom mode flag set): OFFBOARD
    /// needs a live stream (PX4: TEMPORARILY_REJECTED, "Switching to Offboard is currently
    /// not available"); HOLD is allowed while the plant is not driven (the shim has no
    /// position controller to hold with: DENIED); modes that need sticks are refused as
    /// PX4 without RC refuses them; other AUTO modes are not implemented.
    pub fn set_mode(&mut self, main: u8, sub: u8, stream_live: bool) -> (CommandResult, Effect) {
        use CommandResult::{Accepted, Denied, TemporarilyRejected, Unsupported};
        if main == link::PX4_MAIN_MODE_OFFBOARD {
            return if !stream_live {
                (TemporarilyRejected, Effect::Refused(NO_OFFBOARD))
            } else if self.offboard {
                (Accepted, Effect::None)
            } else {
                self.offboard = true;
                (Accepted, Effect::Offboard)
            };
        }
        if main == MAIN_MODE_AUTO && sub == SUB_MODE_LOITER {
            return if self.flying() {
                (Denied, Effect::None)
            } else if self.offboard {
                self.offboard = false;
                (Accepted, Effect::Hold)
            } else {
                (Accepted, Effect::None)
            };
        }
        if STICK_MODES.contains(&main) {
            (TemporarilyRejected, Effect::Refused(NO_MANUAL))
        } else {
            (Unsupported, Effect::None)
        }
    }

    /// The answer to `cmd` and its effect under `when`.
    pub fn command(&mut self, cmd: Command, when: Conditions) -> (CommandResult, Effect) {
        use CommandResult::{Accepted, Denied, TemporarilyRejected, Unsupported};
        let stream_live = when.stream_live;
        let team = when.team;
        match cmd {
            Command::SetOffboard => self.set_mode(link::PX4_MAIN_MODE_OFFBOARD, 0, stream_live),
            Command::SetMode { main, sub } => self.set_mode(main, sub, stream_live),
            Command::Arm(true) => {
                // HOLD arms at once (PX4 SITL's pre-arm checks pass); OFFBOARD needs the
                // stream (PX4's arming check of the mode).
                if self.armed {
                    (Accepted, Effect::None)
                } else if self.offboard && !stream_live {
                    (TemporarilyRejected, Effect::Refused(NO_SIGNAL_ARM))
                } else {
                    self.armed = true;
                    (Accepted, Effect::Armed)
                }
            }
            // PX4 disarms in the air only with the force code (param2 21196).
            Command::Arm(false) if self.armed && !when.landed => {
                (TemporarilyRejected, Effect::Refused(NOT_LANDED))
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
            Command::InjectFailure { .. } if !when.failure_injection => (Denied, Effect::None),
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

    /// The motor stream was lost while flying: PX4 leaves offboard and disarms (the shim
    /// has no position controller to hold with).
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

    fn when(team: &Team, stream_live: bool) -> Conditions<'_> {
        Conditions {
            stream_live,
            failure_injection: true,
            landed: true,
            team,
        }
    }

    #[test]
    fn offboard_and_arming_need_a_live_stream() {
        let team = team();
        let (live, dead) = (when(&team, true), when(&team, false));
        let mut v = Vehicle::default();
        use CommandResult::*;
        assert_eq!(v.mode(), (MAIN_MODE_AUTO, SUB_MODE_LOITER), "HOLD");
        assert_eq!(
            v.command(Command::SetOffboard, dead),
            (TemporarilyRejected, Effect::Refused(NO_OFFBOARD))
        );
        assert_eq!(
            v.command(Command::SetOffboard, live),
            (Accepted, Effect::Offboard)
        );
        assert_eq!(v.mode().0, link::PX4_MAIN_MODE_OFFBOARD);
        assert_eq!(
            v.command(Command::Arm(true), dead),
            (TemporarilyRejected, Effect::Refused(NO_SIGNAL_ARM)),
            "no stream"
        );
        assert_eq!(
            v.command(Command::Arm(true), live),
            (Accepted, Effect::Armed)
        );
        assert!(v.flying());
        assert_eq!(v.set_mode(MAIN_MODE_AUTO, SUB_MODE_LOITER, true).0, Denied);
        assert!(v.stream_lost());
        assert!(!v.armed && !v.offboard);
        assert_eq!(v.mode(), (MAIN_MODE_AUTO, SUB_MODE_LOITER));
        assert_eq!(
            v.command(Command::Arm(false), dead),
            (Accepted, Effect::None)
        );
    }

    #[test]
    fn disarm_in_the_air_needs_the_force_code() {
        let team = team();
        let mut air = when(&team, true);
        air.landed = false;
        let mut v = Vehicle::default();
        use CommandResult::*;
        v.command(Command::SetOffboard, air);
        v.command(Command::Arm(true), air);
        assert!(v.flying());
        assert_eq!(
            v.command(Command::Arm(false), air),
            (TemporarilyRejected, Effect::Refused(NOT_LANDED))
        );
        assert!(v.flying(), "still armed");
        assert_eq!(
            v.command(Command::ForceDisarm, air),
            (Accepted, Effect::Disarmed)
        );
        v.command(Command::Arm(true), air);
        assert_eq!(
            v.command(Command::Arm(false), when(&team, true)),
            (Accepted, Effect::Disarmed),
            "on the ground"
        );
        assert_eq!(
            v.command(Command::Arm(false), air),
            (Accepted, Effect::None),
            "disarmed already"
        );
    }

    #[test]
    fn hold_arms_without_a_stream_and_stick_modes_are_refused() {
        let team = team();
        let mut v = Vehicle::default();
        use CommandResult::*;
        assert_eq!(
            v.command(Command::Arm(true), when(&team, false)),
            (Accepted, Effect::Armed)
        );
        assert!(
            v.armed && !v.flying(),
            "armed in HOLD: the plant is not driven"
        );
        for stick_mode in STICK_MODES {
            assert_eq!(
                v.set_mode(stick_mode, 0, true).0,
                TemporarilyRejected,
                "{stick_mode}"
            );
        }
        assert_eq!(v.set_mode(MAIN_MODE_AUTO, 6, true).0, Unsupported, "LAND");
        assert_eq!(v.set_mode(6, 0, true), (Accepted, Effect::Offboard));
        assert!(v.flying());
        v.command(Command::Arm(false), when(&team, true));
        assert_eq!(
            v.set_mode(MAIN_MODE_AUTO, SUB_MODE_LOITER, true),
            (Accepted, Effect::Hold)
        );
        let mut no_injection = when(&team, true);
        no_injection.failure_injection = false;
        let inject = Command::InjectFailure {
            instance: 0,
            off: true,
        };
        assert_eq!(
            v.command(inject, no_injection).0,
            Denied,
            "SYS_FAILURE_EN 0"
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
                when(&team, false)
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
                when(&team, false)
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
                when(&team, false)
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
                when(&team, false)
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
                when(&team, false)
            )
            .0,
            Denied
        );
        assert_eq!(
            v.command(Command::Other(22), when(&team, true)).0,
            Unsupported
        );
        assert_eq!(
            v.command(Command::LatchU0, when(&team, true)).0,
            Unsupported
        );
    }
}
