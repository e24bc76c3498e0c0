//! The RFC gains a flight uses: F (4x12) and G (4x4) from a verified gain file.

use nalgebra::{Matrix4, SMatrix};

#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// RFC state feedback, U_f = -F xi (eq. st_fin).
    pub f: SMatrix<f64, 4, 12>,
    /// Output mixing, eta = G zeta (eq. out3).
    pub g: Matrix4<f64>,
}
