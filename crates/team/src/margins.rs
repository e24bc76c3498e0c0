//! Thrust margins: can the team hover at the largest design mass, and does every quadrant
//! keep its hover share after the worst single robot failure?
//!
//! The hover share of quadrant i solves [1^T/m; B_Phi] U = [g, 0, 0, 0] (zero net torque).
//! It is evaluated at m2 for the nominal COM and every COM-range vertex; the largest value
//! is the quadrant's requirement.

use nalgebra::Vector2;

use crate::{Team, model};

/// Margins of one quadrant.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadrantMargin {
    /// Sum of the robots' maximum thrusts [N].
    pub capacity: f64,
    /// Largest hover share over the COM cases at m2 [N].
    pub hover_share: f64,
    /// Capacity after losing the quadrant's strongest robot [N] (0 for a single robot).
    pub capacity_after_failure: f64,
}

impl QuadrantMargin {
    /// capacity / share - 1.
    pub fn margin(&self) -> f64 {
        self.capacity / self.hover_share - 1.0
    }
    /// capacity after the worst single failure / share - 1.
    pub fn margin_after_failure(&self) -> f64 {
        self.capacity_after_failure / self.hover_share - 1.0
    }
}

/// Margins of the whole team.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrustMargins {
    /// Sum of every robot's maximum thrust [N].
    pub capacity: f64,
    /// Weight at the largest design mass, m2 g [N].
    pub weight: f64,
    pub quadrants: [QuadrantMargin; 4],
    /// COM cases (x, y) where some hover share is negative: no hover without pulling.
    pub negative_share_coms: Vec<Vector2<f64>>,
}

impl ThrustMargins {
    /// capacity / weight - 1.
    pub fn margin(&self) -> f64 {
        self.capacity / self.weight - 1.0
    }
}

pub fn thrust_margins(team: &Team) -> ThrustMargins {
    let m2 = team.config.design.mass_range[1];
    let nominal = Vector2::new(team.config.payload.com[0], team.config.payload.com[1]);
    let coms = std::iter::once(nominal).chain(
        team.config
            .design
            .com_range
            .iter()
            .map(|c| Vector2::new(c[0], c[1])),
    );
    let mut worst = [0.0_f64; 4];
    let mut negative_share_coms = Vec::new();
    for com in coms {
        if let Some(u) = model::hover_shares(team, m2, com) {
            if u.iter().any(|&x| x < 0.0) {
                negative_share_coms.push(com);
            }
            for i in 0..4 {
                worst[i] = worst[i].max(u[i]);
            }
        }
    }
    let quadrants = std::array::from_fn(|i| {
        let thrusts: Vec<f64> = team.quadrants[i]
            .robots
            .iter()
            .map(|&k| team.robots[k].kind.max_thrust)
            .collect();
        let capacity: f64 = thrusts.iter().sum();
        let strongest = thrusts.iter().copied().fold(0.0, f64::max);
        QuadrantMargin {
            capacity,
            hover_share: worst[i],
            capacity_after_failure: capacity - strongest,
        }
    });
    ThrustMargins {
        capacity: team.robots.iter().map(|r| r.kind.max_thrust).sum(),
        weight: m2 * team.config.flight.g,
        quadrants,
        negative_share_coms,
    }
}
