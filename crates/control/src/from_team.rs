//! The team's controllers from its config and its certified gains: one VG-ASSC + RFC
//! controller per robot, each holding only its own row of F and G, its limits and gains
//! (sec. 4.2.3, 4.3), or the centralized cascade PID baseline (appendix).

use nalgebra::{Matrix4, SMatrix};
use team::Team;

use crate::assc::AsscGains;
use crate::error::STATE_DIM;
use crate::params::ParamError;
use crate::pid::{CascadePid, PidBandwidths, PidConfig, PidGains};
use crate::robot::{RobotController, RobotParams, ThrustLimits};

/// The RFC gains and the rho rule a flight uses, taken from a certified gain file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeamGains {
    /// RFC state feedback, U_f = -F xi (eq. st_fin).
    pub f: SMatrix<f64, 4, STATE_DIM>,
    /// Output mixing as flown, eta = G zeta (eq. out3), already scaled by the design's rule.
    pub g: Matrix4<f64>,
    /// `phi_p - phi_n` of every robot's rho (eq. (assc)).
    pub phi_range: f64,
}

/// Why the team's controllers could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeamError {
    #[error("robot {id}: {source}")]
    Robot { id: u32, source: ParamError },
    #[error("PID baseline: {0}")]
    Pid(ParamError),
    #[error(
        "PID baseline: the team config's [pid] has no paper_bandwidth (the tuning to the paper's PID rise times); fly --pid-tuning vgassc or add it"
    )]
    NoPaperTuning,
}

/// Slope of rho, eq. (assc) read literally: `(U_p - U_n) / (phi_p - phi_n)`, with the
/// common phi range of the gain file, so that rho spans the robot's whole thrust range.
pub fn rho_slope(limits: ThrustLimits, phi_range: f64) -> f64 {
    (limits.max - limits.min) / phi_range
}

/// Thrust limits of one robot.
pub fn thrust_limits(kind: &team::config::RobotTypeConfig) -> ThrustLimits {
    ThrustLimits {
        min: kind.min_thrust,
        max: kind.max_thrust,
    }
}

/// One VG-ASSC controller per robot (in `team.robots` order), each starting at its initial
/// u0 ([`Team::initial_u0s`]).
pub fn robot_controllers(
    team: &Team,
    gains: &TeamGains,
) -> Result<Vec<RobotController>, TeamError> {
    let es = team::model::error_system(team);
    let d = &team.config.design;
    let h = team.config.flight.control_period;
    team.robots
        .iter()
        .zip(team.initial_u0s())
        .map(|(r, u0)| {
            let limits = thrust_limits(&r.kind);
            let err = |source| TeamError::Robot { id: r.id, source };
            let mut params = RobotParams::from_design(
                r.quadrant,
                &gains.f,
                &gains.g,
                &es.c,
                &es.d_hat,
                limits,
                AsscGains {
                    k_low: d.k_low,
                    k_high: d.k_high,
                    slope: rho_slope(limits, gains.phi_range),
                },
                u0,
                h,
            )
            .map_err(err)?;
            params.u0_cutoff_hz = team.config.flight.u0_cutoff_hz;
            RobotController::new(params).map_err(err)
        })
        .collect()
}

/// The team's PID tuning (its `[pid]` section), or the defaults of [`PidBandwidths`] when it
/// has none: with `paper`, the outer bandwidths tuned to the paper's PID rise times
/// (`pid.paper_bandwidth`), else those tuned to VG-ASSC's on this team (`pid.bandwidth`).
pub fn pid_bandwidths(team: &Team, paper: bool) -> Result<PidBandwidths, TeamError> {
    let mut b = PidBandwidths::default();
    if let Some(p) = &team.config.pid {
        [b.x, b.y, b.z, b.yaw] = if paper {
            p.paper_bandwidth.ok_or(TeamError::NoPaperTuning)?
        } else {
            p.bandwidth
        };
        b.separation = p.separation;
        b.integral_ratio = p.integral_ratio;
    }
    Ok(b)
}

/// The PID baseline with the team's nominal allocation (at the u0 design mass and the
/// nominal COM) and the given bandwidths.
pub fn pid_controller(team: &Team, bandwidths: &PidBandwidths) -> Result<CascadePid, TeamError> {
    let mass = team.u0_design_mass();
    CascadePid::new(PidConfig {
        h: team.config.flight.control_period,
        mass,
        g: team.config.flight.g,
        b_phi: team::model::nominal_b_phi(team, mass),
        robots_per_quadrant: team.counts(),
        gains: PidGains::from_bandwidths(bandwidths),
    })
    .map_err(TeamError::Pid)
}
