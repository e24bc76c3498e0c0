//! The team's controllers as one unit for the in-process loop: either one decentralized
//! VG-ASSC + RFC controller per robot (sec. 4), or the centralized cascade PID baseline
//! (appendix). Every robot controller gets the same broadcast error each tick.

use control::{
    AsscGains, BroadcastError, CascadePid, Measurement, PidBandwidths, PidConfig, PidGains,
    Reference, RobotController, RobotParams, ThrustLimits,
};
use team::Team;

use crate::file::ReferencePoint;
use crate::gains::Gains;

/// Which controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's decentralized VG-ASSC + RFC.
    #[default]
    Vgassc,
    /// The cascade PID baseline of the appendix.
    Pid,
}

impl ControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Vgassc => "vgassc",
            Self::Pid => "pid",
        }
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

/// One VG-ASSC controller per robot, each holding only its own row of F and G, its limits
/// and gains (sec. 4.2.3, 4.3).
pub fn robot_controllers(team: &Team, gains: &Gains) -> Result<Vec<RobotController>, String> {
    let es = team::model::error_system(team);
    let d = &team.config.design;
    let u0 = team.initial_u0();
    let h = team.config.flight.control_period;
    team.robots
        .iter()
        .map(|r| {
            let mut params = RobotParams::from_design(
                r.quadrant,
                &gains.f,
                &gains.g,
                &es.c,
                &es.d_hat,
                ThrustLimits {
                    min: r.kind.min_thrust,
                    max: r.kind.max_thrust,
                },
                AsscGains {
                    k_low: d.k_low,
                    k_high: d.k_high,
                    slope: d.rho_slope,
                },
                u0,
                h,
            )
            .map_err(|e| format!("robot {}: {e}", r.id))?;
            params.u0_cutoff_hz = team.config.flight.u0_cutoff_hz;
            RobotController::new(params).map_err(|e| format!("robot {}: {e}", r.id))
        })
        .collect()
}

/// The team's PID tuning (its `[pid]` section), or the control crate's defaults.
pub fn pid_bandwidths(team: &Team) -> PidBandwidths {
    let mut b = PidBandwidths::default();
    if let Some(p) = &team.config.pid {
        [b.x, b.y, b.z, b.yaw] = p.bandwidth;
        b.separation = p.separation;
        b.integral_ratio = p.integral_ratio;
    }
    b
}

/// The PID baseline with the team's nominal allocation and the given bandwidths.
pub fn pid_controller(team: &Team, bandwidths: &PidBandwidths) -> Result<CascadePid, String> {
    let mass = team
        .config
        .flight
        .u0_design_mass
        .unwrap_or(0.5 * (team.config.design.mass_range[0] + team.config.design.mass_range[1]));
    CascadePid::new(PidConfig {
        h: team.config.flight.control_period,
        mass,
        g: team.config.flight.g,
        b_phi: crate::run::nominal_b_phi(team, mass),
        robots_per_quadrant: team.counts(),
        gains: PidGains::from_bandwidths(bandwidths),
    })
    .map_err(|e| e.to_string())
}

impl TeamController {
    pub fn new(kind: ControllerKind, team: &Team, gains: &Gains) -> Result<Self, String> {
        Ok(match kind {
            ControllerKind::Vgassc => Self::Vgassc(robot_controllers(team, gains)?),
            ControllerKind::Pid => Self::Pid {
                pid: Box::new(pid_controller(team, &pid_bandwidths(team))?),
                quadrants: team.robots.iter().map(|r| r.quadrant).collect(),
                limits: team
                    .robots
                    .iter()
                    .map(|r| ThrustLimits {
                        min: r.kind.min_thrust,
                        max: r.kind.max_thrust,
                    })
                    .collect(),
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
