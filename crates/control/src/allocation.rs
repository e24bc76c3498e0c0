//! Nominal wrench allocation for the centralized PID baseline.
//!
//! `[zddot; phiddot; thetaddot; psiddot] = M (U - U_hover)` with the NOMINAL
//! `M = [1^T/m; B_Phi]` (nominal mass, representative points; sec. 4.2.1
//! shows it is non-singular for non-zero `r_i`). The quadrant totals are
//! `U = M^{-1} ([zddot_d + g; phiddot_d; thetaddot_d; psiddot_d])`, i.e. the
//! requested accelerations plus the hover thrust `m g` split by the same
//! inverse. Robot `j` of quadrant `i` takes `U_i / n_i`, clipped to its limits.

use crate::params::{ParamError, all_finite, positive};
use crate::robot::ThrustLimits;
use nalgebra::{Matrix3x4, Matrix4, Vector4};

/// Inverse of the nominal `[1^T/m; B_Phi]` and the robot counts per quadrant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalAllocation {
    m: Matrix4<f64>,
    m_inv: Matrix4<f64>,
    g: f64,
    n: [usize; 4],
}

impl NominalAllocation {
    /// `mass`: nominal mass (kg); `b_phi`: nominal `B_Phi` (3 x 4, includes
    /// `J^{-1}`); `n`: robots per quadrant; `g`: gravity (m/s^2).
    pub fn new(
        mass: f64,
        b_phi: &Matrix3x4<f64>,
        n: [usize; 4],
        g: f64,
    ) -> Result<Self, ParamError> {
        positive("mass", mass)?;
        positive("g", g)?;
        all_finite("B_Phi", b_phi.iter())?;
        if let Some(i) = n.iter().position(|&k| k == 0) {
            return Err(ParamError::EmptyQuadrant(i));
        }
        let mut m = Matrix4::zeros();
        for i in 0..4 {
            m[(0, i)] = 1.0 / mass;
            for r in 0..3 {
                m[(r + 1, i)] = b_phi[(r, i)];
            }
        }
        let m_inv = m.try_inverse().ok_or(ParamError::SingularAllocation)?;
        if !m_inv.iter().all(|v| v.is_finite()) {
            return Err(ParamError::SingularAllocation);
        }
        Ok(Self { m, m_inv, g, n })
    }

    /// Quadrant totals `U` for desired `[zddot; phiddot; thetaddot; psiddot]`.
    #[inline]
    pub fn quadrant_totals(&self, accel: &Vector4<f64>) -> Vector4<f64> {
        self.m_inv * (accel + Vector4::new(self.g, 0.0, 0.0, 0.0))
    }

    /// Hover totals `M^{-1} [g; 0; 0; 0]` (they sum to `m g`).
    #[inline]
    pub fn hover_totals(&self) -> Vector4<f64> {
        self.quadrant_totals(&Vector4::zeros())
    }

    /// Accelerations the nominal model predicts for totals `U` (inverse check).
    #[inline]
    pub fn accel_of(&self, totals: &Vector4<f64>) -> Vector4<f64> {
        self.m * totals - Vector4::new(self.g, 0.0, 0.0, 0.0)
    }

    /// Equal share `U_i / n_i` of quadrant `i` (`0..4`), clipped to the robot's limits.
    #[inline]
    pub fn robot_share(&self, totals: &Vector4<f64>, quadrant: usize, limits: ThrustLimits) -> f64 {
        debug_assert!(quadrant < 4, "quadrant {quadrant} outside 0..4");
        let i = quadrant.min(3);
        (totals[i] / self.n[i] as f64).clamp(limits.min, limits.max)
    }

    /// Robots per quadrant.
    #[inline]
    pub fn robots_per_quadrant(&self) -> [usize; 4] {
        self.n
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    /// Rectangle-like nominal `B_Phi`: representative points at (+-0.6, +-0.1),
    /// quadrant order 1:(+,+) 2:(-,+) 3:(-,-) 4:(+,-), d = [-1, 1, -1, 1].
    pub(crate) fn rectangle_b_phi() -> Matrix3x4<f64> {
        let j_inv = Matrix3::from_diagonal(&Vector3::new(1.0 / 0.419, 1.0 / 0.010, 1.0 / 0.429));
        let r = [(0.6, 0.1), (-0.6, 0.1), (-0.6, -0.1), (0.6, -0.1)];
        let d = [-1.0, 1.0, -1.0, 1.0];
        let cq = 0.162;
        let mut t = Matrix3x4::zeros();
        for i in 0..4 {
            // (r x e3)_12 = (r_y, -r_x)
            t[(0, i)] = r[i].1;
            t[(1, i)] = -r[i].0;
            t[(2, i)] = d[i] * cq;
        }
        j_inv * t
    }

    #[test]
    fn inverse_reproduces_requested_wrench_and_hover() {
        let a = NominalAllocation::new(3.5, &rectangle_b_phi(), [2, 2, 2, 2], 9.81).unwrap();
        let req = Vector4::new(0.7, -2.0, 1.5, 0.3);
        let u = a.quadrant_totals(&req);
        assert!((a.accel_of(&u) - req).norm() < 1e-10);
        let hover = a.hover_totals();
        assert!((hover.sum() - 3.5 * 9.81).abs() < 1e-10);
        assert!(a.accel_of(&hover).norm() < 1e-10);
        // symmetric rectangle: equal hover split
        for i in 0..4 {
            assert!((hover[i] - 3.5 * 9.81 / 4.0).abs() < 1e-9);
        }
        let lim = ThrustLimits { min: 0.0, max: 5.0 };
        assert!((a.robot_share(&hover, 1, lim) - 3.5 * 9.81 / 8.0).abs() < 1e-9);
        let lim = ThrustLimits { min: 0.0, max: 3.0 };
        assert_eq!(a.robot_share(&hover, 1, lim), 3.0);
    }

    #[test]
    fn singular_and_empty_rejected() {
        assert_eq!(
            NominalAllocation::new(3.5, &Matrix3x4::zeros(), [2, 2, 2, 2], 9.81),
            Err(ParamError::SingularAllocation)
        );
        assert_eq!(
            NominalAllocation::new(3.5, &rectangle_b_phi(), [2, 0, 2, 2], 9.81),
            Err(ParamError::EmptyQuadrant(1))
        );
    }
}
