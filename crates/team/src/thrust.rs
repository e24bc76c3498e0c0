//! Thrust curve of a robot type: newtons <-> normalized motor command.

use crate::config::RobotTypeConfig;

/// PX4's THR_MDL_FAC model: thrust(c) = T_max (f c^2 + (1 - f) c), c in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustCurve {
    pub max_thrust: f64,
    pub factor: f64,
}

impl ThrustCurve {
    pub fn of(kind: &RobotTypeConfig) -> Self {
        Self {
            max_thrust: kind.max_thrust,
            factor: kind.thrust_curve.thr_mdl_fac,
        }
    }

    /// Thrust [N] produced by a normalized command (clamped to [0, 1]).
    pub fn thrust(&self, command: f64) -> f64 {
        let c = command.clamp(0.0, 1.0);
        self.max_thrust * (self.factor * c * c + (1.0 - self.factor) * c)
    }

    /// Normalized command in [0, 1] that produces `thrust` [N] (clamped to the curve's range).
    pub fn command(&self, thrust: f64) -> f64 {
        let rel = (thrust / self.max_thrust).clamp(0.0, 1.0);
        let f = self.factor;
        if f.abs() < 1e-12 || rel == 0.0 {
            return rel;
        }
        // f c^2 + (1 - f) c - rel = 0, positive root, written to avoid cancellation.
        let b = 1.0 - f;
        (2.0 * rel / (b + (b * b + 4.0 * f * rel).sqrt())).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_inverts_thrust_for_every_factor() {
        for factor in [0.0, 0.3, 0.7, 1.0] {
            let curve = ThrustCurve {
                max_thrust: 12.0,
                factor,
            };
            for k in 0..=20 {
                let c = k as f64 / 20.0;
                let back = curve.command(curve.thrust(c));
                assert!(
                    (back - c).abs() < 1e-12,
                    "factor {factor} c {c} back {back}"
                );
            }
        }
    }

    #[test]
    fn quadratic_curve_hand_value() {
        let curve = ThrustCurve {
            max_thrust: 10.0,
            factor: 1.0,
        };
        assert!((curve.thrust(0.5) - 2.5).abs() < 1e-12);
        assert!((curve.command(2.5) - 0.5).abs() < 1e-12);
        assert_eq!(curve.command(50.0), 1.0);
        assert_eq!(curve.command(-1.0), 0.0);
    }
}
