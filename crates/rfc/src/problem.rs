//! The design problem: plant data at the polytope vertices, pole region,
//! strictness margin.  Independent of any configuration format; the team
//! crate (or a test) builds it.

use nalgebra::SMatrix;

/// State dimension of the error system, eq. (st4)/(error).
pub const NX: usize = 12;
/// Number of inputs = number of outputs (quadrant thrust sums), eq. (out2).
pub const NU: usize = 4;

/// One vertex of the uncertainty polytope (sec. 4.1.4 "Uncertainty sharing").
#[derive(Debug, Clone, PartialEq)]
pub struct Vertex {
    /// Human-readable name, e.g. `m=5.0,com=(+,+),fail=(1,0,0,0)`; used in reports.
    pub label: String,
    /// `B_v` of eq. (error), already multiplied by `diag(n) diag(b)` (sec. 4.1.5, last paragraph).
    pub b: SMatrix<f64, NX, NU>,
    /// `D_v` of eq. (out2), with the same input scaling as `b`.
    pub d: SMatrix<f64, NU, NU>,
}

/// Everything the offline LMI design (and its independent check) needs.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignProblem {
    /// `A` of eq. (st4): nilpotent double-integrator chain with the `G_M` block.
    pub a: SMatrix<f64, NX, NX>,
    /// `C` of eq. (out2).
    pub c: SMatrix<f64, NU, NX>,
    /// Polytope vertices.
    pub vertices: Vec<Vertex>,
    /// Pole region `[tau1, tau2, tau3]`: `Re < -tau1`, `Re > -tau2`,
    /// `|Im| < tau3 |Re|` (tau3 = tangent of the sector half-angle),
    /// eqs. (lmi_c1), (lmi_c2), (lmi_c3).
    pub tau: [f64; 3],
    /// Strictness margin `eps`: every strict LMI `X < 0` is imposed as
    /// `X <= -eps I` (and `X > 0` as `X >= eps I`, `Q > I` as `Q >= (1+eps) I`).
    pub margin: f64,
    /// Fingerprint of the design-relevant configuration; copied into the gain file.
    pub fingerprint: String,
}

/// A design problem that cannot be posed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemError {
    #[error("design problem has no polytope vertices")]
    NoVertices,
    #[error("non-finite entry in {what}")]
    NonFinite { what: String },
    #[error(
        "pole region tau = [{0}, {1}, {2}] is invalid: need 0 <= tau1 < tau2 and tau3 > 0 (all finite)"
    )]
    BadTau(f64, f64, f64),
    #[error("strictness margin {0} is invalid: need a finite margin >= 0")]
    BadMargin(f64),
}

impl DesignProblem {
    /// Check that the problem is well posed (finite data, sensible region).
    pub fn validate(&self) -> Result<(), ProblemError> {
        if self.vertices.is_empty() {
            return Err(ProblemError::NoVertices);
        }
        if self.a.iter().any(|v| !v.is_finite()) {
            return Err(ProblemError::NonFinite { what: "A".into() });
        }
        if self.c.iter().any(|v| !v.is_finite()) {
            return Err(ProblemError::NonFinite { what: "C".into() });
        }
        for v in &self.vertices {
            if v.b.iter().chain(v.d.iter()).any(|x| !x.is_finite()) {
                return Err(ProblemError::NonFinite {
                    what: format!("B/D of vertex '{}'", v.label),
                });
            }
        }
        let [t1, t2, t3] = self.tau;
        if !(t1.is_finite() && t2.is_finite() && t3.is_finite() && t1 >= 0.0 && t1 < t2 && t3 > 0.0)
        {
            return Err(ProblemError::BadTau(t1, t2, t3));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(ProblemError::BadMargin(self.margin));
        }
        Ok(())
    }
}
