//! Output approximation, eqs. (out4_0) and (out4):
//! `zeta_hat = C xi + Dhat [zddot_e; phiddot_e]`, `eta_hat = G zeta_hat`.
//!
//! `C` (eq. (out2)) and `Dhat` are design constants built by the team crate;
//! [`OutputCoeffs`] builds them from the paper's coefficients for tests and
//! cross-checks.

use crate::error::{BroadcastError, STATE_DIM};
use nalgebra::{Matrix4, RowSVector, RowVector4, SMatrix, Vector4};

/// Output matrix `C` of eq. (out2), 4 x 12.
pub type OutputMatrix = SMatrix<f64, 4, STATE_DIM>;

/// `C` and `Dhat` of eq. (out4_0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputApprox {
    /// `C = [C0, C1, C2, C3]`, eq. (out2).
    pub c: OutputMatrix,
    /// `Dhat = D [1^T/m; B_Phi]^{-1}`, independent of `B`.
    pub d_hat: Matrix4<f64>,
}

impl OutputApprox {
    /// Wrap given design matrices.
    pub fn new(c: OutputMatrix, d_hat: Matrix4<f64>) -> Self {
        Self { c, d_hat }
    }

    /// `zeta_hat = C xi + Dhat [zddot_e; phiddot_e]`, eq. (out4_0).
    #[inline]
    pub fn zeta_hat(&self, e: &BroadcastError) -> Vector4<f64> {
        self.c * e.xi + self.d_hat * e.accel()
    }

    /// `eta_hat = G zeta_hat`, eq. (out4) (all four rows; for logging/tests).
    #[inline]
    pub fn eta_hat(&self, g: &Matrix4<f64>, e: &BroadcastError) -> Vector4<f64> {
        g * self.zeta_hat(e)
    }

    /// Row `i` of eq. (out4) folded into one row on `xi` and one on the
    /// accelerations: `eta_i = (G_i C) xi + (G_i Dhat) a`.
    #[inline]
    pub fn fold_row(&self, g_row: &RowVector4<f64>) -> EtaRow {
        EtaRow {
            on_xi: g_row * self.c,
            on_accel: g_row * self.d_hat,
        }
    }
}

/// One row of eq. (out4), pre-multiplied: `eta_i = on_xi . xi + on_accel . a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EtaRow {
    /// `G_i C`.
    pub on_xi: RowSVector<f64, STATE_DIM>,
    /// `G_i Dhat`.
    pub on_accel: RowVector4<f64>,
}

impl EtaRow {
    /// `eta_i` for the broadcast error, eq. (out4).
    #[inline]
    pub fn eval(&self, e: &BroadcastError) -> f64 {
        self.on_xi.dot(&e.xi.transpose()) + self.on_accel.dot(&e.accel().transpose())
    }
}

/// Output-design coefficients of eq. (out1) (Table sim_prm layout).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OutputCoeffs {
    /// `[c_x0, c_x1, c_x2, c_x3, c_x4]`.
    pub cx: [f64; 5],
    /// `[c_y0, c_y1, c_y2, c_y3, c_y4]`.
    pub cy: [f64; 5],
    /// `[c_z0, c_z1, c_z2]`.
    pub cz: [f64; 3],
    /// `[c_psi0, c_psi1, c_psi2]`.
    pub cpsi: [f64; 3],
}

impl OutputCoeffs {
    /// Rectangle-shape coefficients of Table sim_prm.
    pub fn paper_rectangle() -> Self {
        Self {
            cx: [1.00, 2.20, 1.82, 0.67, 0.09],
            cy: [1.00, 2.00, 1.5, 0.5, 0.06],
            cz: [1.00, 1.00, 0.25],
            cpsi: [1.00, 1.00, 0.25],
        }
    }

    /// `C = [C0, C1, C2, C3]` of eq. (out2) for gravity `g` (the team model's).
    pub fn c_matrix(&self, g: f64) -> OutputMatrix {
        team::model::c_matrix(g, &self.cx, &self.cy, &self.cz, &self.cpsi)
    }

    /// `Dhat` of eq. (out4_0) for gravity `g` (the team model's); columns act on
    /// `[zddot_e, phiddot_e, thetaddot_e, psiddot_e]`.
    pub fn d_hat(&self, g: f64) -> Matrix4<f64> {
        team::model::d_hat(g, &self.cx, &self.cy, &self.cz, &self.cpsi)
    }

    /// Both matrices.
    pub fn output_approx(&self, g: f64) -> OutputApprox {
        OutputApprox::new(self.c_matrix(g), self.d_hat(g))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::idx;
    use nalgebra::{SVector, Vector3};

    const G: f64 = 9.81;

    /// Error with one entry per variable so each coefficient is visible.
    fn probe() -> BroadcastError {
        let mut xi = SVector::<f64, 12>::zeros();
        for k in 0..12 {
            xi[k] = 0.1 * (k as f64 + 1.0);
        }
        BroadcastError {
            xi,
            zddot_e: 1.3,
            phiddot_e: Vector3::new(1.4, 1.5, 1.6),
        }
    }

    #[test]
    fn zeta_hat_matches_eq_out1_written_by_hand() {
        let k = OutputCoeffs::paper_rectangle();
        let oa = k.output_approx(G);
        let e = probe();
        let x = &e.xi;
        // eq. (out1) with xddot = g theta, x''' = g thetadot, x'''' = g thetaddot
        let xp = k.cx[0] * x[idx::X]
            + k.cx[1] * x[idx::VX]
            + k.cx[2] * G * x[idx::PITCH]
            + k.cx[3] * G * x[idx::PITCH_RATE]
            + k.cx[4] * G * e.phiddot_e.y;
        // yddot = -g phi
        let yp = k.cy[0] * x[idx::Y] + k.cy[1] * x[idx::VY]
            - k.cy[2] * G * x[idx::ROLL]
            - k.cy[3] * G * x[idx::ROLL_RATE]
            - k.cy[4] * G * e.phiddot_e.x;
        let zp = k.cz[0] * x[idx::Z] + k.cz[1] * x[idx::VZ] + k.cz[2] * e.zddot_e;
        let psip =
            k.cpsi[0] * x[idx::YAW] + k.cpsi[1] * x[idx::YAW_RATE] + k.cpsi[2] * e.phiddot_e.z;
        let z = oa.zeta_hat(&e);
        assert!((z - Vector4::new(xp, yp, zp, psip)).norm() < 1e-12, "{z}");
    }

    #[test]
    fn folded_row_equals_full_product_row() {
        let oa = OutputCoeffs::paper_rectangle().output_approx(G);
        let g = Matrix4::new(
            1.0, 0.2, -0.3, 0.4, //
            -0.5, 2.0, 0.1, 0.0, //
            0.3, 0.0, 3.0, -0.2, //
            0.0, 0.7, 0.1, 0.5,
        );
        let e = probe();
        let full = oa.eta_hat(&g, &e);
        for i in 0..4 {
            let row = oa.fold_row(&g.fixed_view::<1, 4>(i, 0).into_owned());
            assert!((row.eval(&e) - full[i]).abs() < 1e-12);
        }
    }
}
