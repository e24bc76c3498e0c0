//! The LMIs of sec. 4.1.5 as affine functions of the decision variables
//! `x = (Q, R, S, t)`.
//!
//! Every family is written once, as the matrix that appears in the (corrected)
//! paper equation, in [`family_matrix`].  The solver obtains the affine
//! coefficients `F_0, F_k` by evaluating it at `0` and at unit vectors (the
//! map is exactly affine; with a unit vector every entry is a short sum of
//! problem-data products, so the coefficients carry only that rounding),
//! and the verifier evaluates the same function at the recovered `(Q, F Q,
//! G^-1, kappa^2)`.  Corrections to the printed equations (see docs/rfc.md):
//!
//! * eq. (lmi2): off-diagonal block is `B S^T - Q C^T + R^T D^T` (the printed
//!   `Q C^T - B S^T + R^T D^T` has an inconsistent sign on `R^T D^T`), and
//!   `R^T B` is `R^T B^T`.
//! * eq. (lmi_c3): the sector LMI is imposed on the closed loop,
//!   `A_cl Q = A Q - B R`, not on `A Q` (no `Q > 0` satisfies it for nilpotent `A`).

use nalgebra::{DMatrix, SMatrix};
use serde::{Deserialize, Serialize};

use crate::problem::{DesignProblem, NU, NX, Vertex};

/// Number of scalars in the symmetric `Q` (12x12).
pub const NQ: usize = NX * (NX + 1) / 2;
/// Offset of `R` (4x12, row major) in the variable vector.
pub const OFF_R: usize = NQ;
/// Offset of `S` (4x4 general, row major).
pub const OFF_S: usize = OFF_R + NU * NX;
/// Offset of `t = kappa^2`.
pub const OFF_T: usize = OFF_S + NU * NU;
/// Total number of scalar decision variables (143).
pub const NVAR: usize = OFF_T + 1;

/// Decision variables of the synthesis LMIs.
#[derive(Debug, Clone, PartialEq)]
pub struct Vars {
    /// `Q = P^-1`, symmetric.
    pub q: SMatrix<f64, NX, NX>,
    /// `R = F Q`.
    pub r: SMatrix<f64, NU, NX>,
    /// `S = G^-1` (general, not symmetric).
    pub s: SMatrix<f64, NU, NU>,
    /// `t = kappa^2`.
    pub t: f64,
}

impl Vars {
    pub fn zeros() -> Self {
        Vars {
            q: SMatrix::zeros(),
            r: SMatrix::zeros(),
            s: SMatrix::zeros(),
            t: 0.0,
        }
    }

    /// Unpack a variable vector. `Q` is stored as its upper triangle, column by
    /// column (entry value, no sqrt(2)), followed by `R` and `S` row major and `t`.
    pub fn from_slice(x: &[f64]) -> Self {
        assert_eq!(x.len(), NVAR);
        let mut v = Vars::zeros();
        let mut k = 0;
        for j in 0..NX {
            for i in 0..=j {
                v.q[(i, j)] = x[k];
                v.q[(j, i)] = x[k];
                k += 1;
            }
        }
        for i in 0..NU {
            for j in 0..NX {
                v.r[(i, j)] = x[OFF_R + i * NX + j];
            }
            for j in 0..NU {
                v.s[(i, j)] = x[OFF_S + i * NU + j];
            }
        }
        v.t = x[OFF_T];
        v
    }

    /// Inverse of [`Vars::from_slice`] (reads the upper triangle of `Q`).
    pub fn to_vec(&self) -> Vec<f64> {
        let mut x = vec![0.0; NVAR];
        let mut k = 0;
        for j in 0..NX {
            for i in 0..=j {
                x[k] = self.q[(i, j)];
                k += 1;
            }
        }
        for i in 0..NU {
            for j in 0..NX {
                x[OFF_R + i * NX + j] = self.r[(i, j)];
            }
            for j in 0..NU {
                x[OFF_S + i * NU + j] = self.s[(i, j)];
            }
        }
        x[OFF_T] = self.t;
        x
    }

    /// The `k`-th unit vector of the variable space.
    pub fn unit(k: usize) -> Self {
        let mut x = vec![0.0; NVAR];
        x[k] = 1.0;
        Vars::from_slice(&x)
    }
}

/// Sense of a matrix inequality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    /// `X < 0`, imposed as `X <= -eps I`.
    NegDef,
    /// `X > 0`, imposed as `X >= eps I`.
    PosDef,
    /// `X >= 0` (no margin).
    PosSemiDef,
}

/// The LMI families of the synthesis problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Family {
    /// SPR/KYP LMI, eq. (lmi2) (corrected), per vertex, 16x16.
    Kyp,
    /// Decay rate `Re < -tau1`, eq. (lmi_c1), per vertex, 12x12.
    C1,
    /// Speed bound `Re > -tau2`, eq. (lmi_c2), per vertex, 12x12.
    C2,
    /// Conic sector `|Im| < tau3 |Re|`, eq. (lmi_c3) (closed loop), per vertex, 24x24.
    Sector,
    /// `Q > I`, eq. (lmi_c4).
    QLower,
    /// `[[t I, R^T], [R, I]] >= 0`, i.e. `||R||_2^2 <= t`, eq. (lmi_c4).
    Gain,
}

impl Family {
    pub const PER_VERTEX: [Family; 4] = [Family::Kyp, Family::C1, Family::C2, Family::Sector];
    pub const ALL: [Family; 6] = [
        Family::Kyp,
        Family::C1,
        Family::C2,
        Family::Sector,
        Family::QLower,
        Family::Gain,
    ];

    pub fn sense(self) -> Sense {
        match self {
            Family::Kyp | Family::C1 | Family::Sector => Sense::NegDef,
            Family::C2 | Family::QLower => Sense::PosDef,
            Family::Gain => Sense::PosSemiDef,
        }
    }

    pub fn dim(self) -> usize {
        match self {
            Family::Kyp => NX + NU,
            Family::C1 | Family::C2 | Family::QLower => NX,
            Family::Sector => 2 * NX,
            Family::Gain => NX + NU,
        }
    }

    /// Position in [`Family::PER_VERTEX`] (panics for a global family).
    pub fn vertex_index(self) -> usize {
        Family::PER_VERTEX
            .iter()
            .position(|f| *f == self)
            .expect("a per-vertex LMI family")
    }

    pub fn is_per_vertex(self) -> bool {
        Family::PER_VERTEX.contains(&self)
    }

    /// Paper equation label.
    pub fn equation(self) -> &'static str {
        match self {
            Family::Kyp => "eq. (lmi2)",
            Family::C1 => "eq. (lmi_c1)",
            Family::C2 => "eq. (lmi_c2)",
            Family::Sector => "eq. (lmi_c3)",
            Family::QLower | Family::Gain => "eq. (lmi_c4)",
        }
    }

    /// Short name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Family::Kyp => "SPR/KYP",
            Family::C1 => "pole c1 (Re<-tau1)",
            Family::C2 => "pole c2 (Re>-tau2)",
            Family::Sector => "pole c3 (sector)",
            Family::QLower => "Q > I",
            Family::Gain => "gain ||R||<=kappa",
        }
    }
}

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}", self.name(), self.equation())
    }
}

/// `M_v(Q, R) = A Q + Q A^T - B_v R - R^T B_v^T = A_cl Q + Q A_cl^T` (with `R = F Q`).
pub fn m_v(a: &SMatrix<f64, NX, NX>, b: &SMatrix<f64, NX, NU>, v: &Vars) -> SMatrix<f64, NX, NX> {
    let w = a * v.q - b * v.r;
    w + w.transpose()
}

fn blocks2(
    tl: &DMatrix<f64>,
    tr: &DMatrix<f64>,
    bl: &DMatrix<f64>,
    br: &DMatrix<f64>,
) -> DMatrix<f64> {
    let (n1, n2) = (tl.nrows(), br.nrows());
    let mut m = DMatrix::zeros(n1 + n2, n1 + n2);
    m.view_mut((0, 0), (n1, n1)).copy_from(tl);
    m.view_mut((0, n1), (n1, n2)).copy_from(tr);
    m.view_mut((n1, 0), (n2, n1)).copy_from(bl);
    m.view_mut((n1, n1), (n2, n2)).copy_from(br);
    m
}

fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// The matrix of family `fam` (at vertex `vx` for per-vertex families),
/// exactly as in the corrected paper equation, before any margin.  It must
/// satisfy `fam.sense()`.
pub fn family_matrix(
    fam: Family,
    p: &DesignProblem,
    vx: Option<&Vertex>,
    v: &Vars,
) -> DMatrix<f64> {
    let vertex = || vx.expect("per-vertex LMI family needs a vertex");
    match fam {
        // eq. (lmi2), corrected: congruence of the closed-loop KYP matrix with diag(Q, S^T).
        Family::Kyp => {
            let vt = vertex();
            let m = m_v(&p.a, &vt.b, v);
            let off =
                vt.b * v.s.transpose() - v.q * p.c.transpose() + v.r.transpose() * vt.d.transpose();
            let ds = vt.d * v.s.transpose();
            let br = -(ds + ds.transpose());
            blocks2(&dm(&m), &dm(&off), &dm(&off.transpose()), &dm(&br))
        }
        // eq. (lmi_c1): M_v + 2 tau1 Q < 0.
        Family::C1 => dm(&(m_v(&p.a, &vertex().b, v) + v.q * (2.0 * p.tau[0]))),
        // eq. (lmi_c2): M_v + 2 tau2 Q > 0.
        Family::C2 => dm(&(m_v(&p.a, &vertex().b, v) + v.q * (2.0 * p.tau[1]))),
        // eq. (lmi_c3), on the closed loop: W = A_cl Q = A Q - B R,
        // [[tau3 (W + W^T), W - W^T], [W^T - W, tau3 (W + W^T)]] < 0.
        Family::Sector => {
            let w = p.a * v.q - vertex().b * v.r;
            let sym = (w + w.transpose()) * p.tau[2];
            let skew = w - w.transpose();
            blocks2(&dm(&sym), &dm(&skew), &dm(&(-skew)), &dm(&sym))
        }
        // eq. (lmi_c4): Q > I, written as Q - I > 0.
        Family::QLower => dm(&(v.q - SMatrix::<f64, NX, NX>::identity())),
        // eq. (lmi_c4): [[t I, R^T], [R, I]] >= 0.
        Family::Gain => {
            let tl = DMatrix::<f64>::identity(NX, NX) * v.t;
            blocks2(
                &tl,
                &dm(&v.r.transpose()),
                &dm(&v.r),
                &DMatrix::identity(NU, NU),
            )
        }
    }
}

/// The matrix that must be positive semidefinite in the conic program:
/// `-X - eps I` for `X < 0`, `X - eps I` for `X > 0`, `X` for `X >= 0`.
pub fn cone_matrix(
    fam: Family,
    p: &DesignProblem,
    vx: Option<&Vertex>,
    v: &Vars,
    eps: f64,
) -> DMatrix<f64> {
    let x = family_matrix(fam, p, vx, v);
    let n = x.nrows();
    match fam.sense() {
        Sense::NegDef => -x - DMatrix::<f64>::identity(n, n) * eps,
        Sense::PosDef => x - DMatrix::<f64>::identity(n, n) * eps,
        Sense::PosSemiDef => x,
    }
}

/// Affine decomposition `Z(x) = F_0 + sum_k x_k F_k` of [`cone_matrix`].
/// Returns `(F_0, [(k, F_k)])` with all-zero `F_k` omitted.
pub fn affine_decomposition(
    fam: Family,
    p: &DesignProblem,
    vx: Option<&Vertex>,
    eps: f64,
) -> (DMatrix<f64>, Vec<(usize, DMatrix<f64>)>) {
    let f0 = cone_matrix(fam, p, vx, &Vars::zeros(), eps);
    let x0 = family_matrix(fam, p, vx, &Vars::zeros());
    let sign = if fam.sense() == Sense::NegDef {
        -1.0
    } else {
        1.0
    };
    let mut coeffs = Vec::new();
    for k in 0..NVAR {
        let fk = (family_matrix(fam, p, vx, &Vars::unit(k)) - &x0) * sign;
        if fk.iter().any(|&e| e != 0.0) {
            coeffs.push((k, fk));
        }
    }
    (f0, coeffs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vars_roundtrip() {
        let x: Vec<f64> = (0..NVAR).map(|k| k as f64 * 0.5 - 3.0).collect();
        let v = Vars::from_slice(&x);
        assert_eq!(v.to_vec(), x);
        assert_eq!(v.q, v.q.transpose());
        assert_eq!(NVAR, 143);
    }
}
