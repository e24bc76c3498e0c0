//! Motor input: SET_ACTUATOR_CONTROL_TARGET / HIL_ACTUATOR_CONTROLS -> per-robot normalized
//! commands (merged across senders, NaN = "not mine") -> thrusts in newtons.
//!
//! Pure: no IO, no clock. The channel layout of each message is `link::decode_motor`'s.

use link::mav::MavMessage;
use link::{Endpoint, MotorOutput};
use team::Team;
use team::thrust::ThrustCurve;

/// What became of one motor message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorUpdate {
    /// Not a motor message the shim reads.
    NotMotor,
    /// Addressed to another system/component.
    NotForUs,
    /// A motor message, but no robot's command was taken from it: every team channel was
    /// NaN (not the sender's), or it was older than what the robots already had.
    Ignored { stale: usize },
    /// `robots` robots took a command from it (`stale` channels were older than the
    /// robot's current command and were left alone).
    Applied { robots: usize, stale: usize },
}

/// The latest command per robot with its stamp.
#[derive(Debug, Clone)]
pub struct MotorCommands {
    /// Robot index of each channel (`None`: not a team channel).
    by_channel: Vec<Option<usize>>,
    curves: Vec<ThrustCurve>,
    /// Normalized command in [0, 1] per robot.
    command: Vec<f64>,
    /// `time_usec` of the message each robot's command came from.
    stamp: Vec<Option<u64>>,
    /// Base group of SET_ACTUATOR_CONTROL_TARGET (the configured one, 0 for HIL).
    group: u8,
    /// Every message's commands are taken, whatever their stamp ([`Self::latest_wins`]).
    latest_wins: bool,
}

impl MotorCommands {
    /// Every robot at `initial` newtons (the plant's starting thrust), unstamped.
    pub fn new(team: &Team, output: MotorOutput, initial: f64) -> Self {
        let max_channel = team.robots.iter().map(|r| r.channel).max().unwrap_or(0);
        let mut by_channel = vec![None; max_channel as usize + 1];
        for (j, r) in team.robots.iter().enumerate() {
            by_channel[r.channel as usize] = Some(j);
        }
        let curves: Vec<ThrustCurve> = team
            .robots
            .iter()
            .map(|r| ThrustCurve::of(&r.kind))
            .collect();
        let command = curves.iter().map(|c| c.command(initial)).collect();
        Self {
            by_channel,
            command,
            stamp: vec![None; team.robots.len()],
            curves,
            group: match output {
                MotorOutput::ActuatorControlTarget { group } => group,
                MotorOutput::HilActuatorControls => 0,
            },
            latest_wins: false,
        }
    }

    /// The latest message wins, not the largest stamp: PX4's uXRCE-DDS client takes
    /// every ActuatorMotors sample as it comes, so one sample stamped far ahead is
    /// overwritten by the next one (the DDS face, docs/sitl.md).
    pub fn latest_wins(self) -> Self {
        Self {
            latest_wins: true,
            ..self
        }
    }

    pub fn len(&self) -> usize {
        self.command.len()
    }

    pub fn is_empty(&self) -> bool {
        self.command.is_empty()
    }

    /// Forget every stamp (the commands stay).
    pub fn clear_stamps(&mut self) {
        self.stamp.iter_mut().for_each(|s| *s = None);
    }

    /// Whether every robot holds a command stamped `time_us` or later.
    pub fn complete_since(&self, time_us: u64) -> bool {
        self.stamp.iter().all(|s| s.is_some_and(|s| s >= time_us))
    }

    /// How many robots hold a command stamped `time_us` or later.
    pub fn count_since(&self, time_us: u64) -> usize {
        self.stamp
            .iter()
            .filter(|s| s.is_some_and(|s| s >= time_us))
            .count()
    }

    /// Normalized command of robot `j`.
    pub fn command(&self, j: usize) -> f64 {
        self.command[j]
    }

    /// Thrust [N] of robot `j` through its type's thrust curve.
    pub fn thrust(&self, j: usize) -> f64 {
        self.curves[j].thrust(self.command[j])
    }

    /// Takes the commands of one motor message. SET_ACTUATOR_CONTROL_TARGET must be
    /// addressed to `me` (the PX4 face) or broadcast; HIL_ACTUATOR_CONTROLS has no target.
    pub fn apply(&mut self, me: Endpoint, msg: &MavMessage) -> MotorUpdate {
        let (kind, time_us) = match msg {
            MavMessage::HIL_ACTUATOR_CONTROLS(d) => (MotorOutput::HilActuatorControls, d.time_usec),
            MavMessage::SET_ACTUATOR_CONTROL_TARGET(d) => {
                if !me.is_target(d.target_system, d.target_component) {
                    return MotorUpdate::NotForUs;
                }
                (
                    MotorOutput::ActuatorControlTarget { group: self.group },
                    d.time_usec,
                )
            }
            _ => return MotorUpdate::NotMotor,
        };
        let Some(values) = link::decode_motor(kind, msg) else {
            // SET_ACTUATOR_CONTROL_TARGET of a group below the configured base group.
            return MotorUpdate::Ignored { stale: 0 };
        };
        // decode_motor leaves NaN ("not mine") slots out.
        let (mut robots, mut stale) = (0, 0);
        for (channel, value) in values {
            let Some(Some(j)) = self.by_channel.get(channel as usize).copied() else {
                continue;
            };
            if !self.latest_wins && self.stamp[j].is_some_and(|s| s > time_us) {
                stale += 1;
                continue;
            }
            self.command[j] = value;
            self.stamp[j] = Some(time_us);
            robots += 1;
        }
        if robots == 0 {
            MotorUpdate::Ignored { stale }
        } else {
            MotorUpdate::Applied { robots, stale }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use link::mav;

    fn team() -> Team {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/rectangle.toml");
        Team::load(path).expect("rectangle team").team
    }

    const ME: Endpoint = Endpoint::new(1, 1);

    fn hil(time_usec: u64, controls: [f32; 16]) -> MavMessage {
        MavMessage::HIL_ACTUATOR_CONTROLS(mav::HIL_ACTUATOR_CONTROLS_DATA {
            time_usec,
            controls,
            ..Default::default()
        })
    }

    #[test]
    fn nan_channels_are_left_alone_and_senders_merge() {
        let team = team();
        let mut m = MotorCommands::new(&team, MotorOutput::HilActuatorControls, 0.0);
        let mut first = [f32::NAN; 16];
        first[..4].copy_from_slice(&[0.5; 4]);
        assert_eq!(
            m.apply(ME, &hil(5000, first)),
            MotorUpdate::Applied {
                robots: 4,
                stale: 0
            }
        );
        assert!(!m.complete_since(5000));
        assert_eq!(m.count_since(5000), 4);
        let mut second = [f32::NAN; 16];
        second[4..8].copy_from_slice(&[0.25; 4]);
        m.apply(ME, &hil(5000, second));
        assert!(m.complete_since(5000) && m.complete_since(4000) && !m.complete_since(5001));
        assert_eq!((m.count_since(5000), m.count_since(5001)), (8, 0));
        for j in 0..8 {
            let ch = team.robots[j].channel as usize;
            let want = if ch < 4 { 0.5 } else { 0.25 };
            assert_eq!(m.command(j), want, "robot {j}");
            let curve = ThrustCurve::of(&team.robots[j].kind);
            assert_eq!(m.thrust(j), curve.thrust(want));
        }
        // All-NaN: nothing taken.
        assert_eq!(
            m.apply(ME, &hil(10_000, [f32::NAN; 16])),
            MotorUpdate::Ignored { stale: 0 }
        );
        // Older than what the robots hold: stale.
        assert_eq!(
            m.apply(ME, &hil(0, [0.9; 16])),
            MotorUpdate::Ignored { stale: 8 }
        );
        assert_eq!(
            m.command(0),
            if team.robots[0].channel < 4 {
                0.5
            } else {
                0.25
            }
        );
    }

    #[test]
    fn actuator_control_target_groups_and_addressing() {
        let team = team();
        let mut m = MotorCommands::new(&team, MotorOutput::ActuatorControlTarget { group: 0 }, 0.0);
        let msg = |target_component: u8, group_mlx: u8| {
            MavMessage::SET_ACTUATOR_CONTROL_TARGET(mav::SET_ACTUATOR_CONTROL_TARGET_DATA {
                time_usec: 42,
                controls: [0.75; 8],
                group_mlx,
                target_system: 1,
                target_component,
            })
        };
        assert_eq!(m.apply(ME, &msg(191, 0)), MotorUpdate::NotForUs);
        assert_eq!(
            m.apply(ME, &msg(1, 0)),
            MotorUpdate::Applied {
                robots: 8,
                stale: 0
            }
        );
        assert!(m.complete_since(42));
        // Group 1 carries channels 8..15, none of which is in the team.
        assert_eq!(m.apply(ME, &msg(0, 1)), MotorUpdate::Ignored { stale: 0 });
        assert_eq!(
            m.apply(ME, &MavMessage::HEARTBEAT(Default::default())),
            MotorUpdate::NotMotor
        );
    }
}
