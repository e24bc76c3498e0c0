//! The team's controllers as one unit for the in-process loop: either one decentralized
//! VG-ASSC + RFC controller per robot (sec. 4), or the centralized cascade PID baseline
//! (appendix). Every robot controller gets the same broadcast error each tick.

use control::from_team::{pid_bandwidths, pid_controller, robot_controllers, thrust_limits};
use control::{
    BroadcastError, CascadePid, Measurement, Reference, RobotController, TeamError, TeamGains,
    ThrustLimits,
};
use team::Team;

use crate::file::ReferencePoint;

/// Which controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's decentralized VG-ASSC + RFC.
    #[default]
    Vgassc,
    /// The cascade PID baseline of the appendix, tuned to the paper's PID rise times
    /// (`[pid] paper_bandwidth`): the paper's comparison.
    Pid,
    /// The same PID tuned to our VG-ASSC's rise times on this team (`[pid] bandwidth`).
    PidVgassc,
}

impl ControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Vgassc => "vgassc",
            Self::Pid => "pid",
            Self::PidVgassc => "pid_vgassc",
        }
    }

    /// The kind a name of [`Self::name`] stands for.
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Vgassc, Self::Pid, Self::PidVgassc]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

/// Per-robot internals of one tick, for the time series (zero for the PID).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotInternals {
    pub eta: f64,
    pub phi: f64,
}

pub enum TeamController {
    Vgassc(Vec<RobotController>),
    Pid {
        pid: Box<CascadePid>,
        quadrants: Vec<usize>,
        limits: Vec<ThrustLimits>,
        failed: Vec<bool>,
    },
}

impl TeamController {
    pub fn new(kind: ControllerKind, team: &Team, gains: &TeamGains) -> Result<Self, TeamError> {
        Ok(match kind {
            ControllerKind::Vgassc => Self::Vgassc(robot_controllers(team, gains)?),
            ControllerKind::Pid | ControllerKind::PidVgassc => Self::Pid {
                pid: Box::new(pid_controller(
                    team,
                    &pid_bandwidths(team, kind == ControllerKind::Pid)?,
                )?),
                quadrants: team.robots.iter().map(|r| r.quadrant).collect(),
                limits: team.robots.iter().map(|r| thrust_limits(&r.kind)).collect(),
                failed: vec![false; team.robots.len()],
            },
        })
    }

    /// u0 latch request (sec. 5.1: at 18 s); the PID has no u0.
    pub fn latch_u0(&mut self) {
        if let Self::Vgassc(robots) = self {
            robots.iter_mut().for_each(RobotController::latch_u0);
        }
    }

    pub fn set_failed(&mut self, robot: usize, failed: bool) {
        match self {
            Self::Vgassc(robots) => robots[robot].set_failed(failed),
            Self::Pid { failed: f, .. } => f[robot] = failed,
        }
    }

    /// One control tick: writes each robot's thrust command [N]; returns the internals of
    /// robot 0..n as an iterator source.
    pub fn step(
        &mut self,
        m: &sim::Measurement,
        r: &ReferencePoint,
        thrusts: &mut [f64],
    ) -> Internals<'_> {
        let measurement = Measurement::from_body(
            m.position,
            m.velocity,
            &m.attitude,
            m.body_rates,
            m.angular_acceleration,
            m.linear_acceleration.z,
        );
        let reference = Reference {
            position: r.position.into(),
            yaw: r.yaw,
        };
        let e = BroadcastError::new(&measurement, &reference);
        match self {
            Self::Vgassc(robots) => {
                for (u, robot) in thrusts.iter_mut().zip(robots.iter_mut()) {
                    *u = robot.step(&e);
                }
                Internals::Robots(robots)
            }
            Self::Pid {
                pid,
                quadrants,
                limits,
                failed,
            } => {
                let out = pid.step(&e);
                for (j, u) in thrusts.iter_mut().enumerate() {
                    *u = if failed[j] {
                        0.0
                    } else {
                        pid.robot_thrust(&out, quadrants[j], limits[j])
                    };
                }
                Internals::None
            }
        }
    }
}

/// What the time series records of the controllers.
pub enum Internals<'a> {
    Robots(&'a [RobotController]),
    None,
}

impl Internals<'_> {
    pub fn robot(&self, j: usize) -> RobotInternals {
        match self {
            Self::Robots(r) => {
                let last = r[j].last();
                RobotInternals {
                    eta: last.eta,
                    phi: last.phi,
                }
            }
            Self::None => RobotInternals::default(),
        }
    }
}
