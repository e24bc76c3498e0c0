//! Independent check of a gain file against a design problem.
//!
//! Uses only nalgebra (symmetric eigenvalues, real Schur form); it does not
//! depend on the solver and is compiled without the `solver` feature.
//!
//! # Tolerance rule for matrix inequalities
//! A symmetric `X` claimed `> 0` (or `< 0`: apply to `-X`) passes iff every
//! diagonal entry is positive and `lambda_min(D X D) > rtol` with
//! `D = diag(X_ii^-1/2)`.  By Sylvester's law of inertia `D X D` has the same
//! signature as `X`, and its unit diagonal makes the margin dimensionless and
//! insensitive to the ~4 decades of spread in `Q` (rounding in the eigen
//! solver is `~ n eps_mach ||D X D|| <= n^2 eps_mach`, far below the default
//! `rtol = 1e-10`).  The table also shows the raw extreme eigenvalue of the
//! sign-adjusted matrix (positive = satisfied).
//!
//! Closed-loop poles: margins `-tau1 - Re`, `Re + tau2`, `tau3 |Re| - |Im|`
//! (minimum over the 12 eigenvalues), normalised by `max(|lambda|)`.  The two
//! real-part conditions must hold strictly (`> 0`), the sector within
//! `-eig_rtol` (eigenvalues of a non-normal matrix carry rounding of order
//! `eps_mach ||A_cl||`; the LMI (lmi_c3) is the actual certificate).
//! Gain: `||F Q||_2 <= kappa (1 + kappa_rtol)` with `kappa > 0`.
//!
//! # The scale of G
//! The file holds the flown `G = c S^-1` and the LMI solution's `Q` (normalised by `Q > I`,
//! the paper's choice of scale, eq. (lmi_c4)). The LMI families are checked at the LMI
//! solution `(Q, F Q, S = c G^-1, kappa^2)`, the certificate of the flown pair at
//! `P = c Q^-1`: both sides of the KYP matrix scale by `c`, so `(c G, c P)` is exactly as
//! certified as `(G, P)`, with the same F, poles and kappa. The scale check confirms that
//! the file's G follows its recorded rule `||G||_2 = g_norm`.

use std::fmt;

use nalgebra::linalg::{SVD, Schur, SymmetricEigen};
use nalgebra::{DMatrix, SMatrix};

use crate::gains::GainFile;
use crate::lmi::{self, Family, Vars};
use crate::problem::{DesignProblem, NU, NX};

/// Tolerances of [`verify_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerifySettings {
    /// Minimum Jacobi-scaled eigenvalue margin for strict matrix inequalities.
    pub rtol: f64,
    /// Relative slack for `||R||_2 <= kappa`, and for `||G||_2 = g_norm`.
    pub kappa_rtol: f64,
    /// Relative slack for the sector test on closed-loop eigenvalues.
    pub eig_rtol: f64,
}

impl Default for VerifySettings {
    fn default() -> Self {
        VerifySettings {
            rtol: 1e-10,
            kappa_rtol: 1e-6,
            eig_rtol: 1e-9,
        }
    }
}

/// What a [`Check`] tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CheckKind {
    /// Gain-file fingerprint equals the problem's.
    Fingerprint,
    /// Vertex count and pole region in the gain file match the problem.
    Header,
    /// `||G||_2 = g_norm`, the file's scale rule.
    Scale,
    /// `Q - I > 0`, eq. (lmi_c4).
    QLower,
    /// `||F Q||_2 <= kappa`, eq. (lmi_c4).
    GainNorm,
    /// KYP matrix of the actual closed loop with `P = Q^-1`, eq. (lmi1): `< 0`.
    KypClosedLoop,
    /// `G D + (G D)^T > 0`, eq. (lmi1-1).
    GdSym,
    /// Closed-loop eigenvalues `Re < -tau1`.
    PoleDecay,
    /// Closed-loop eigenvalues `Re > -tau2`.
    PoleSpeed,
    /// Closed-loop eigenvalues `|Im| <= tau3 |Re|`.
    PoleSector,
    /// LMI (lmi2) as assembled at `(Q, R = F Q, S = G^-1)`.
    LmiKyp,
    /// LMI (lmi_c1) as assembled.
    LmiC1,
    /// LMI (lmi_c2) as assembled.
    LmiC2,
    /// LMI (lmi_c3) as assembled (closed loop).
    LmiC3,
}

impl CheckKind {
    pub const ALL: [CheckKind; 14] = [
        CheckKind::Fingerprint,
        CheckKind::Header,
        CheckKind::Scale,
        CheckKind::QLower,
        CheckKind::GainNorm,
        CheckKind::KypClosedLoop,
        CheckKind::GdSym,
        CheckKind::PoleDecay,
        CheckKind::PoleSpeed,
        CheckKind::PoleSector,
        CheckKind::LmiKyp,
        CheckKind::LmiC1,
        CheckKind::LmiC2,
        CheckKind::LmiC3,
    ];

    pub fn name(self) -> &'static str {
        match self {
            CheckKind::Fingerprint => "config fingerprint",
            CheckKind::Header => "vertex count / tau",
            CheckKind::Scale => "||G||_2 = g_norm",
            CheckKind::QLower => "Q - I > 0",
            CheckKind::GainNorm => "||F Q||_2 <= kappa",
            CheckKind::KypClosedLoop => "KYP closed loop, P=Q^-1",
            CheckKind::GdSym => "GD + (GD)^T > 0",
            CheckKind::PoleDecay => "poles Re < -tau1",
            CheckKind::PoleSpeed => "poles Re > -tau2",
            CheckKind::PoleSector => "poles |Im| <= tau3|Re|",
            CheckKind::LmiKyp => "LMI KYP (Q,R,S)",
            CheckKind::LmiC1 => "LMI c1",
            CheckKind::LmiC2 => "LMI c2",
            CheckKind::LmiC3 => "LMI c3 sector",
        }
    }

    pub fn equation(self) -> &'static str {
        match self {
            CheckKind::Fingerprint | CheckKind::Header | CheckKind::Scale => "-",
            CheckKind::QLower | CheckKind::GainNorm => "(lmi_c4)",
            CheckKind::KypClosedLoop => "(lmi1)",
            CheckKind::GdSym => "(lmi1-1)",
            CheckKind::PoleDecay | CheckKind::LmiC1 => "(lmi_c1)",
            CheckKind::PoleSpeed | CheckKind::LmiC2 => "(lmi_c2)",
            CheckKind::PoleSector | CheckKind::LmiC3 => "(lmi_c3)",
            CheckKind::LmiKyp => "(lmi2)",
        }
    }

    fn from_family(f: Family) -> CheckKind {
        match f {
            Family::Kyp => CheckKind::LmiKyp,
            Family::C1 => CheckKind::LmiC1,
            Family::C2 => CheckKind::LmiC2,
            Family::Sector => CheckKind::LmiC3,
            Family::QLower => CheckKind::QLower,
            Family::Gain => CheckKind::GainNorm,
        }
    }
}

impl fmt::Display for CheckKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.name(), self.equation())
    }
}

/// One elementary test.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub kind: CheckKind,
    /// Vertex label for per-vertex checks.
    pub vertex: Option<String>,
    /// Dimensionless margin (positive = satisfied; see the module docs).
    pub margin: f64,
    /// Raw value: extreme eigenvalue of the sign-adjusted matrix, raw pole
    /// margin, `kappa - ||R||`; positive = satisfied.
    pub value: f64,
    pub pass: bool,
    /// Extra explanation (mismatching values, failed decompositions).
    pub detail: String,
}

impl fmt::Display for Check {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.kind)?;
        if let Some(v) = &self.vertex {
            write!(f, " at vertex '{v}'")?;
        }
        write!(f, ": margin {:.3e} (value {:.3e})", self.margin, self.value)?;
        if !self.detail.is_empty() {
            write!(f, "; {}", self.detail)?;
        }
        Ok(())
    }
}

/// Result of [`verify`].
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyReport {
    /// All checks, in order: header checks, the scale, `Q > I`, the gain bound, per vertex.
    pub checks: Vec<Check>,
    pub vertices: usize,
    pub settings: VerifySettings,
}

impl VerifyReport {
    /// True iff every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.pass)
    }

    /// The first failed check (header first, the scale, `Q > I`, the gain bound, then vertices in order).
    pub fn first_violation(&self) -> Option<&Check> {
        self.checks.iter().find(|c| !c.pass)
    }

    /// All failed checks.
    pub fn violations(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.pass)
    }

    /// The check of the given kind with the smallest margin.
    pub fn worst(&self, kind: CheckKind) -> Option<&Check> {
        self.checks
            .iter()
            .filter(|c| c.kind == kind)
            .min_by(|a, b| {
                a.margin
                    .partial_cmp(&b.margin)
                    .unwrap_or(std::cmp::Ordering::Less)
            })
    }
}

impl fmt::Display for VerifyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "RFC certificate check over {} vertices (rtol {:.0e}, kappa_rtol {:.0e}, eig_rtol {:.0e})",
            self.vertices, self.settings.rtol, self.settings.kappa_rtol, self.settings.eig_rtol
        )?;
        writeln!(
            f,
            "{:<26} {:<10} {:>12} {:>12}  {:<4} worst at",
            "check", "eq.", "margin", "value", "ok"
        )?;
        for kind in CheckKind::ALL {
            if let Some(c) = self.worst(kind) {
                let fails = self
                    .checks
                    .iter()
                    .filter(|x| x.kind == kind && !x.pass)
                    .count();
                let ok = if fails == 0 {
                    "ok".to_string()
                } else {
                    format!("FAIL x{fails}")
                };
                writeln!(
                    f,
                    "{:<26} {:<10} {:>12.3e} {:>12.3e}  {:<4} {}",
                    kind.name(),
                    kind.equation(),
                    c.margin,
                    c.value,
                    ok,
                    c.vertex.as_deref().unwrap_or("-")
                )?;
            }
        }
        match self.first_violation() {
            None => write!(f, "certificate VALID"),
            Some(c) => write!(f, "certificate REJECTED; first violation: {c}"),
        }
    }
}

/// Iterations an eigenvalue or singular-value decomposition may take before the check
/// gives up and fails: verification is bounded whatever the gain file holds (nalgebra's
/// unbounded defaults spin for ever on some inputs).
const MAX_ITER: usize = 10_000;

/// The smallest eigenvalue of the symmetric `y`; -inf (a failed check) if it does not
/// converge within [`MAX_ITER`].
fn min_eigenvalue(y: DMatrix<f64>) -> f64 {
    SymmetricEigen::try_new(y, f64::EPSILON, MAX_ITER)
        .map_or(f64::NEG_INFINITY, |e| e.eigenvalues.min())
}

/// The spectral norm of `m`; +inf (a failed check) if it does not converge within
/// [`MAX_ITER`].
fn norm2<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    SVD::try_new(dm(m), false, false, f64::EPSILON, MAX_ITER)
        .map_or(f64::INFINITY, |s| s.singular_values.max())
}

/// Dimensionless margin of `x > 0` (Jacobi-scaled minimum eigenvalue) and the raw minimum eigenvalue.
pub fn posdef_margin(x: &DMatrix<f64>) -> (f64, f64) {
    let n = x.nrows();
    let y = (x + x.transpose()) * 0.5;
    if y.iter().any(|v| !v.is_finite()) {
        return (f64::NEG_INFINITY, f64::NEG_INFINITY);
    }
    let raw = min_eigenvalue(y.clone());
    let dmax = (0..n).map(|i| y[(i, i)].abs()).fold(0.0, f64::max);
    let dmin = (0..n).map(|i| y[(i, i)]).fold(f64::INFINITY, f64::min);
    if dmin <= 0.0 {
        // a non-positive diagonal entry already refutes definiteness
        let m = if dmax > 0.0 { dmin / dmax } else { -1.0 };
        return (m.min(0.0), raw);
    }
    let d: Vec<f64> = (0..n).map(|i| 1.0 / y[(i, i)].sqrt()).collect();
    let ys = DMatrix::from_fn(n, n, |i, j| y[(i, j)] * d[i] * d[j]);
    (min_eigenvalue(ys), raw)
}

fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// Jacobi-scaled margins ([`posdef_margin`]) of the per-vertex LMI blocks at the solver
/// point `vars`, as the conic program imposes them (with the margin `eps`, i.e. of
/// [`lmi::cone_matrix`]): for every vertex of `problem`, one per family of
/// [`Family::PER_VERTEX`], in that order. Non-negative means the block holds; the vertex
/// generation of `design` adds the most negative ones.
pub fn block_cone_margins(problem: &DesignProblem, vars: &Vars, eps: f64) -> Vec<[f64; 4]> {
    problem
        .vertices
        .iter()
        .map(|vx| {
            Family::PER_VERTEX
                .map(|fam| posdef_margin(&lmi::cone_matrix(fam, problem, Some(vx), vars, eps)).0)
        })
        .collect()
}

/// Verify with default tolerances.
pub fn verify(problem: &DesignProblem, gains: &GainFile) -> VerifyReport {
    verify_with(problem, gains, &VerifySettings::default())
}

/// Verify the certificate in `gains` for every vertex of `problem`.
pub fn verify_with(
    problem: &DesignProblem,
    gains: &GainFile,
    set: &VerifySettings,
) -> VerifyReport {
    let mut checks = Vec::new();
    let bool_check = |kind, ok: bool, detail: String| Check {
        kind,
        vertex: None,
        margin: if ok { 1.0 } else { -1.0 },
        value: if ok { 1.0 } else { -1.0 },
        pass: ok,
        detail,
    };
    let fp_ok = gains.fingerprint == problem.fingerprint;
    checks.push(bool_check(
        CheckKind::Fingerprint,
        fp_ok,
        if fp_ok {
            String::new()
        } else {
            format!(
                "gain file was designed for config '{}', current config is '{}' (stale gains: re-run design)",
                gains.fingerprint, problem.fingerprint
            )
        },
    ));
    let hdr_ok = gains.vertices == problem.vertices.len() && gains.tau == problem.tau;
    checks.push(bool_check(
        CheckKind::Header,
        hdr_ok,
        if hdr_ok {
            String::new()
        } else {
            format!(
                "gain file: {} vertices, tau {:?}; problem: {} vertices, tau {:?}",
                gains.vertices,
                gains.tau,
                problem.vertices.len(),
                problem.tau
            )
        },
    ));

    let c = gains.scale.g_scale;
    let g_norm = norm2(&gains.g);
    let scale_ok =
        c > 0.0 && (g_norm - gains.scale.g_norm).abs() <= set.kappa_rtol * gains.scale.g_norm.abs();
    checks.push(bool_check(
        CheckKind::Scale,
        scale_ok,
        if scale_ok {
            String::new()
        } else {
            format!(
                "||G||_2 = {g_norm:.9}, the file's rule says g_norm = {}, g_scale = {c}",
                gains.scale.g_norm
            )
        },
    ));

    let q = (gains.q + gains.q.transpose()) * 0.5;
    let f = gains.f;
    let r = f * q;
    // The LMI solution's S = (G / c)^-1 and the flown pair's P = c Q^-1 (module docs).
    let s = gains.design_g().try_inverse();
    let p_inv = q.cholesky().map(|ch| ch.inverse() * c);

    // Q - I > 0
    let (m, v) = posdef_margin(&dm(&(q - SMatrix::<f64, NX, NX>::identity())));
    checks.push(Check {
        kind: CheckKind::QLower,
        vertex: None,
        margin: m,
        value: v,
        pass: m > set.rtol,
        detail: String::new(),
    });
    // ||F Q||_2 <= kappa (1 + kappa_rtol), eq. (lmi_c4), with kappa > 0.
    let fq = norm2(&r);
    let bound = gains.kappa * (1.0 + set.kappa_rtol);
    let gain_ok = gains.kappa > 0.0 && fq <= bound;
    checks.push(Check {
        kind: CheckKind::GainNorm,
        vertex: None,
        margin: if gains.kappa > 0.0 {
            (bound - fq) / gains.kappa
        } else {
            -1.0
        },
        value: gains.kappa - fq,
        pass: gain_ok,
        detail: if gain_ok {
            String::new()
        } else {
            format!("||F Q||_2 = {fq:.9}, kappa = {}", gains.kappa)
        },
    });
    let vars = s.map(|s| Vars {
        q,
        r,
        s,
        t: gains.kappa * gains.kappa,
    });
    let [tau1, tau2, tau3] = problem.tau;

    for vx in &problem.vertices {
        let label = Some(vx.label.clone());
        let mk = |kind, (margin, value): (f64, f64), pass: bool, detail: String| Check {
            kind,
            vertex: label.clone(),
            margin,
            value,
            pass,
            detail,
        };
        let acl = problem.a - vx.b * f;
        let gd = gains.g * vx.d;
        let gd_sym = gd + gd.transpose();

        // KYP of the actual closed loop, eq. (lmi1) in Schur-complement-free form.
        match &p_inv {
            Some(p) => {
                let ccl = gains.g * (problem.c - vx.d * f);
                let tl = acl.transpose() * p + p * acl;
                let tr = p * vx.b - ccl.transpose();
                let mut k = DMatrix::zeros(NX + NU, NX + NU);
                k.view_mut((0, 0), (NX, NX)).copy_from(&tl);
                k.view_mut((0, NX), (NX, NU)).copy_from(&tr);
                k.view_mut((NX, 0), (NU, NX)).copy_from(&tr.transpose());
                k.view_mut((NX, NX), (NU, NU)).copy_from(&(-gd_sym));
                let mv = posdef_margin(&(-k));
                checks.push(mk(
                    CheckKind::KypClosedLoop,
                    mv,
                    mv.0 > set.rtol,
                    String::new(),
                ));
            }
            None => checks.push(mk(
                CheckKind::KypClosedLoop,
                (f64::NEG_INFINITY, f64::NEG_INFINITY),
                false,
                "Q is not positive definite, P = Q^-1 does not exist".into(),
            )),
        }
        let mv = posdef_margin(&dm(&gd_sym));
        checks.push(mk(CheckKind::GdSym, mv, mv.0 > set.rtol, String::new()));

        // Closed-loop poles.
        match Schur::try_new(acl, f64::EPSILON, 100_000) {
            Some(schur) => {
                let eig = schur.complex_eigenvalues();
                let scale = eig
                    .iter()
                    .map(|z| z.norm())
                    .fold(0.0, f64::max)
                    .max(f64::MIN_POSITIVE);
                let decay = eig
                    .iter()
                    .map(|z| -tau1 - z.re)
                    .fold(f64::INFINITY, f64::min);
                let speed = eig
                    .iter()
                    .map(|z| z.re + tau2)
                    .fold(f64::INFINITY, f64::min);
                let sector = eig
                    .iter()
                    .map(|z| tau3 * z.re.abs() - z.im.abs())
                    .fold(f64::INFINITY, f64::min);
                let fmt_worst = |key: &dyn Fn(&nalgebra::Complex<f64>) -> f64| {
                    eig.iter()
                        .min_by(|a, b| {
                            key(a)
                                .partial_cmp(&key(b))
                                .unwrap_or(std::cmp::Ordering::Less)
                        })
                        .map(|z| format!("worst pole {:.4} {:+.4}i", z.re, z.im))
                        .unwrap_or_default()
                };
                checks.push(mk(
                    CheckKind::PoleDecay,
                    (decay / scale, decay),
                    decay > 0.0,
                    fmt_worst(&|z| -tau1 - z.re),
                ));
                checks.push(mk(
                    CheckKind::PoleSpeed,
                    (speed / scale, speed),
                    speed > 0.0,
                    fmt_worst(&|z| z.re + tau2),
                ));
                checks.push(mk(
                    CheckKind::PoleSector,
                    (sector / scale, sector),
                    sector / scale > -set.eig_rtol,
                    fmt_worst(&|z| tau3 * z.re.abs() - z.im.abs()),
                ));
            }
            None => {
                for kind in [
                    CheckKind::PoleDecay,
                    CheckKind::PoleSpeed,
                    CheckKind::PoleSector,
                ] {
                    checks.push(mk(
                        kind,
                        (f64::NEG_INFINITY, f64::NEG_INFINITY),
                        false,
                        "Schur decomposition of A - B F did not converge".into(),
                    ));
                }
            }
        }

        // The LMI families as assembled.
        for fam in Family::PER_VERTEX {
            let kind = CheckKind::from_family(fam);
            match &vars {
                Some(vars) => {
                    let x = lmi::family_matrix(fam, problem, Some(vx), vars);
                    let x = if fam.sense() == lmi::Sense::NegDef {
                        -x
                    } else {
                        x
                    };
                    let mv = posdef_margin(&x);
                    checks.push(mk(kind, mv, mv.0 > set.rtol, String::new()));
                }
                None => checks.push(mk(
                    kind,
                    (f64::NEG_INFINITY, f64::NEG_INFINITY),
                    false,
                    "G is singular, S = G^-1 does not exist".into(),
                )),
            }
        }
    }
    VerifyReport {
        checks,
        vertices: problem.vertices.len(),
        settings: *set,
    }
}
