//! Offline RFC synthesis (feature `solver`): min-kappa solve, bisection
//! fallback, certificate check, infeasibility diagnosis.

use std::fmt;

use clarabel::solver::SolverStatus;

use crate::gains::{GainFile, Scale, SolverInfo};
use crate::lmi::Vars;
use crate::problem::{DesignProblem, ProblemError};
use crate::solve::{self, FamilySet, Objective, SolveResult, SolverSettings};
use crate::verify::{self, VerifyReport, VerifySettings};

/// Settings of [`design`].
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSettings {
    pub solver: SolverSettings,
    /// Apply the per-block diagonal congruence scaling (recommended).
    pub scale_blocks: bool,
    /// Fall back to bisection on kappa if the direct min-kappa solve fails.
    pub bisection: bool,
    /// Stop bisecting when `kappa_hi / kappa_lo - 1 < bisection_rel_tol`.
    pub bisection_rel_tol: f64,
    pub bisection_max_steps: usize,
    /// On failure, re-solve relaxations to find the blocking family.
    pub diagnose: bool,
    /// On failure, also solve every vertex alone (up to this many vertices; 0 = never).
    pub diagnose_vertices_max: usize,
    pub verify: VerifySettings,
    /// The scale rule: `||G||_2` of the written G (see [`Scale`]).
    pub g_norm: f64,
    /// The scale rule: `phi_p - phi_n` of every robot's rho (see [`Scale`]).
    pub phi_range: f64,
}

impl Default for DesignSettings {
    fn default() -> Self {
        DesignSettings {
            solver: SolverSettings::default(),
            scale_blocks: true,
            bisection: true,
            bisection_rel_tol: 0.02,
            bisection_max_steps: 16,
            diagnose: true,
            diagnose_vertices_max: 256,
            verify: VerifySettings::default(),
            g_norm: Scale::RULE.0,
            phi_range: Scale::RULE.1,
        }
    }
}

/// How the accepted solution was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Direct,
    Bisection,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Direct => "direct",
            Method::Bisection => "bisection",
        })
    }
}

/// Record of one clarabel call.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveAttempt {
    pub purpose: String,
    pub status: String,
    pub iterations: u32,
    pub solve_time_s: f64,
    pub rows: usize,
    /// `sqrt(t)` of the returned point, if any.
    pub kappa: Option<f64>,
    /// What was concluded (accepted, rejected by verify: ..., infeasible).
    pub outcome: String,
}

impl fmt::Display for SolveAttempt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<34} {:<22} {:>4} it {:>8.2} s  {:>6} rows  kappa {:<11} {}",
            self.purpose,
            self.status,
            self.iterations,
            self.solve_time_s,
            self.rows,
            self.kappa
                .map(|k| format!("{k:.5}"))
                .unwrap_or_else(|| "-".into()),
            self.outcome
        )
    }
}

/// Result of one relaxation in the infeasibility diagnosis.
#[derive(Debug, Clone, PartialEq)]
pub struct Relaxation {
    /// Which families were dropped.
    pub dropped: String,
    pub status: String,
    /// `Some(true)` solved, `Some(false)` proven infeasible, `None` inconclusive.
    pub feasible: Option<bool>,
}

/// Why the design failed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Diagnosis {
    pub relaxations: Vec<Relaxation>,
    /// Vertices that are infeasible even alone (all families).
    pub infeasible_vertices: Vec<String>,
    /// Number of vertices tested alone.
    pub vertices_tested: usize,
    pub conclusion: String,
}

impl fmt::Display for Diagnosis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "diagnosis: {}", self.conclusion)?;
        for r in &self.relaxations {
            let verdict = match r.feasible {
                Some(true) => "FEASIBLE",
                Some(false) => "infeasible",
                None => "inconclusive",
            };
            writeln!(
                f,
                "  without {:<42} -> {:<12} ({})",
                r.dropped, verdict, r.status
            )?;
        }
        if self.vertices_tested > 0 {
            if self.infeasible_vertices.is_empty() {
                writeln!(
                    f,
                    "  each of the {} vertices alone is feasible (the polytope as a whole blocks)",
                    self.vertices_tested
                )?;
            } else {
                writeln!(
                    f,
                    "  infeasible even alone ({} of {}): {}",
                    self.infeasible_vertices.len(),
                    self.vertices_tested,
                    self.infeasible_vertices.join("; ")
                )?;
            }
        }
        Ok(())
    }
}

/// A successful design.
#[derive(Debug, Clone)]
pub struct DesignOutcome {
    pub gains: GainFile,
    pub method: Method,
    pub attempts: Vec<SolveAttempt>,
    pub verify: VerifyReport,
    /// Rows of the full conic program (all families, all vertices).
    pub rows: usize,
    pub assembly_time_s: f64,
}

impl fmt::Display for DesignOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = &self.gains;
        writeln!(
            f,
            "RFC design: {} vertices, {} conic rows, method {}, kappa = {:.6}, status {}, {} iterations ({} total), {:.2} s solver time",
            g.vertices,
            self.rows,
            self.method,
            g.kappa,
            g.solver.status,
            g.solver.iterations,
            g.solver.total_iterations,
            g.solver.solve_time_s
        )?;
        writeln!(
            f,
            "scale rule: ||G||_2 = {} (G = {:.6} S^-1, P = {:.6} Q^-1), rho spans each robot's thrust range over phi_p - phi_n = {}",
            g.scale.g_norm, g.scale.g_scale, g.scale.g_scale, g.scale.phi_range
        )?;
        writeln!(f, "solves:")?;
        for a in &self.attempts {
            writeln!(f, "  {a}")?;
        }
        write!(f, "{}", self.verify)
    }
}

fn attempts_table(a: &[SolveAttempt]) -> String {
    a.iter().map(|x| format!("\n  {x}")).collect()
}

/// Errors of [`design`].
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    #[error("invalid design problem: {0}")]
    Problem(#[from] ProblemError),
    #[error("solver setup failed: {0}")]
    Setup(String),
    #[error("RFC design infeasible (last solver status {status}){}\n{diagnosis}", attempts_table(.attempts))]
    Infeasible {
        status: String,
        attempts: Vec<SolveAttempt>,
        diagnosis: Box<Diagnosis>,
    },
    #[error("RFC design produced no verified certificate (last solver status {status}): {reason}{}\n{}", attempts_table(.attempts), .diagnosis.as_ref().map(|d| d.to_string()).unwrap_or_default())]
    NoCertificate {
        status: String,
        reason: String,
        attempts: Vec<SolveAttempt>,
        diagnosis: Option<Box<Diagnosis>>,
    },
}

fn status_str(s: SolverStatus) -> String {
    format!("{s:?}")
}

fn is_solved(s: SolverStatus) -> bool {
    matches!(s, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

fn is_infeasible(s: SolverStatus) -> bool {
    matches!(
        s,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    )
}

/// Recover `F = R Q^-1`, `G = c S^-1` from a solver point, with `c` from the scale rule
/// (`||G||_2 = g_norm`; docs/rfc.md): the pair (c G, c P) is the same exact certificate.
fn recover(
    problem: &DesignProblem,
    x: &[f64],
    info: SolverInfo,
    set: &DesignSettings,
) -> Result<GainFile, String> {
    if x.iter().any(|v| !v.is_finite()) {
        return Err("solver point has non-finite entries".into());
    }
    let v = Vars::from_slice(x);
    let chol = v.q.cholesky().ok_or("Q is not positive definite")?;
    // F = R Q^-1  <=>  Q F^T = R^T
    let f = chol.solve(&v.r.transpose()).transpose();
    let g =
        v.s.try_inverse()
            .ok_or("S is singular, G = S^-1 does not exist")?;
    // kappa is the bound on ||F Q||_2 the file claims: the solver's sqrt(t), or the
    // actual norm if the (tolerance-limited) solver point violates t >= ||R||^2 slightly.
    let rnorm = (f * v.q).singular_values().max();
    let scale = Scale::for_solution(set.g_norm, set.phi_range, &g);
    Ok(GainFile {
        f,
        g: g * scale.g_scale,
        q: v.q,
        kappa: v.t.max(0.0).sqrt().max(rnorm),
        scale,
        margin: problem.margin,
        tau: problem.tau,
        solver: info,
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        vertices: problem.vertices.len(),
        fingerprint: problem.fingerprint.clone(),
    })
}

struct Runner<'a> {
    problem: &'a DesignProblem,
    set: &'a DesignSettings,
    attempts: Vec<SolveAttempt>,
    total_iter: u32,
    total_time: f64,
    rows_full: usize,
    assembly_time: f64,
}

impl Runner<'_> {
    fn run(
        &mut self,
        purpose: &str,
        fam: FamilySet,
        obj: Objective,
        vids: Option<&[usize]>,
    ) -> Result<SolveResult, DesignError> {
        let cp = match vids {
            None => solve::assemble(self.problem, fam, obj, self.set.scale_blocks),
            Some(v) => solve::assemble_vertices(self.problem, fam, obj, self.set.scale_blocks, v),
        };
        self.assembly_time += cp.assembly_time_s;
        if vids.is_none() && fam == FamilySet::ALL && self.rows_full == 0 {
            self.rows_full = cp.rows() - usize::from(matches!(obj, Objective::FixedT(_)));
        }
        let res = solve::solve(&cp, &self.set.solver).map_err(DesignError::Setup)?;
        self.total_iter += res.iterations;
        self.total_time += res.solve_time_s;
        self.attempts.push(SolveAttempt {
            purpose: purpose.to_string(),
            status: status_str(res.status),
            iterations: res.iterations,
            solve_time_s: res.solve_time_s,
            rows: cp.rows(),
            kappa: if is_solved(res.status) {
                Some(res.x[crate::lmi::OFF_T].max(0.0).sqrt())
            } else {
                None
            },
            outcome: String::new(),
        });
        Ok(res)
    }

    fn note(&mut self, s: impl Into<String>) {
        if let Some(a) = self.attempts.last_mut() {
            a.outcome = s.into();
        }
    }

    /// Recover and verify; `Ok` only for a certificate that verify accepts.
    fn certify(
        &mut self,
        res: &SolveResult,
        method: Method,
    ) -> Result<(GainFile, VerifyReport), String> {
        let info = SolverInfo {
            status: status_str(res.status),
            iterations: res.iterations,
            total_iterations: self.total_iter,
            solve_time_s: self.total_time,
            method: method.to_string(),
        };
        let gains = recover(self.problem, &res.x, info, self.set)?;
        let rep = verify::verify_with(self.problem, &gains, &self.set.verify);
        match rep.first_violation() {
            None => Ok((gains, rep)),
            Some(c) => Err(format!("verify rejects the point: {c}")),
        }
    }

    fn diagnose(&mut self) -> Result<Diagnosis, DesignError> {
        let mut d = Diagnosis::default();
        let t = true;
        let cases = [
            FamilySet {
                kyp: t,
                c1: false,
                c2: false,
                sector: false,
            },
            FamilySet {
                kyp: t,
                c1: t,
                c2: t,
                sector: false,
            },
            FamilySet {
                kyp: t,
                c1: false,
                c2: t,
                sector: t,
            },
            FamilySet {
                kyp: t,
                c1: t,
                c2: false,
                sector: t,
            },
            FamilySet {
                kyp: false,
                c1: t,
                c2: t,
                sector: t,
            },
        ];
        for fs in cases {
            let res = self.run(
                &format!("diagnose: without {}", fs.dropped()),
                fs,
                Objective::MinT,
                None,
            )?;
            let feasible = if is_solved(res.status) {
                Some(true)
            } else if is_infeasible(res.status) {
                Some(false)
            } else {
                None
            };
            self.note(match feasible {
                Some(true) => "relaxation feasible",
                Some(false) => "relaxation infeasible",
                None => "inconclusive",
            });
            d.relaxations.push(Relaxation {
                dropped: fs.dropped(),
                status: status_str(res.status),
                feasible,
            });
        }
        let nv = self.problem.vertices.len();
        if nv > 1 && nv <= self.set.diagnose_vertices_max {
            for i in 0..nv {
                let label = &self.problem.vertices[i].label;
                let res = self.run(
                    &format!("diagnose: vertex '{label}' alone"),
                    FamilySet::ALL,
                    Objective::MinT,
                    Some(&[i]),
                )?;
                self.note(if is_solved(res.status) {
                    "feasible alone"
                } else {
                    "NOT feasible alone"
                });
                if !is_solved(res.status) {
                    d.infeasible_vertices
                        .push(format!("'{label}' ({:?})", res.status));
                }
            }
            d.vertices_tested = nv;
        }
        let r = &d.relaxations;
        let feas = |i: usize| r[i].feasible == Some(true);
        let mut msg = Vec::new();
        if !feas(0) {
            msg.push(format!(
                "the SPR/KYP LMI (lmi2) with Q > I is not satisfiable even without any pole constraint ({}): \
                 no F, G make the error system SPR over these vertices (check the sign/invertibility of D_v and the output coefficients of eq. (out1))",
                r[0].status
            ));
        } else {
            let singles: Vec<&str> = [
                (1, "the sector c3 (lmi_c3)"),
                (2, "the decay bound c1 (lmi_c1)"),
                (3, "the speed bound c2 (lmi_c2)"),
            ]
            .iter()
            .filter(|(i, _)| feas(*i))
            .map(|(_, n)| *n)
            .collect();
            if singles.is_empty() {
                msg.push("the SPR LMI alone is feasible, but no single pole constraint can be dropped to regain feasibility: the pole constraints (lmi_c1..c3) block jointly; widen the region tau".to_string());
            } else {
                msg.push(format!(
                    "the SPR LMI alone is feasible; dropping only {} restores feasibility: that constraint blocks (relax tau)",
                    singles.join(" or only ")
                ));
            }
        }
        if r[4].feasible == Some(false) {
            msg.push(
                "the pole region alone (without SPR) is already infeasible for these vertices"
                    .into(),
            );
        }
        d.conclusion = msg.join("; ");
        Ok(d)
    }
}

/// Design the RFC: solve the LMIs of sec. 4.1.5 for all vertices, recover
/// `F`, `G` and check the certificate with [`verify::verify_with`].
///
/// 1. direct: `min t` over all LMIs;
/// 2. if that does not yield a verified certificate and `bisection` is on:
///    a feasibility solve with `t` free, then bisection on `t = kappa^2`
///    with feasibility solves at fixed `t`;
/// 3. on failure, with `diagnose` on, relaxations are solved to name the blocking family.
pub fn design(problem: &DesignProblem, set: &DesignSettings) -> Result<DesignOutcome, DesignError> {
    problem.validate()?;
    let mut run = Runner {
        problem,
        set,
        attempts: Vec::new(),
        total_iter: 0,
        total_time: 0.0,
        rows_full: 0,
        assembly_time: 0.0,
    };

    let finish = |run: Runner, gains: GainFile, rep: VerifyReport, method: Method| {
        let mut gains = gains;
        gains.solver.total_iterations = run.total_iter;
        gains.solver.solve_time_s = run.total_time;
        gains.solver.method = method.to_string();
        Ok(DesignOutcome {
            gains,
            method,
            attempts: run.attempts,
            verify: rep,
            rows: run.rows_full,
            assembly_time_s: run.assembly_time,
        })
    };

    // 1. direct min-kappa
    let res = run.run("direct: min kappa", FamilySet::ALL, Objective::MinT, None)?;
    let mut last_status = res.status;
    let mut reason;
    if is_infeasible(res.status) {
        run.note("infeasible");
        let diagnosis = if set.diagnose {
            run.diagnose()?
        } else {
            Diagnosis {
                conclusion: "diagnosis disabled".into(),
                ..Default::default()
            }
        };
        return Err(DesignError::Infeasible {
            status: status_str(res.status),
            attempts: run.attempts,
            diagnosis: Box::new(diagnosis),
        });
    }
    if is_solved(res.status) {
        match run.certify(&res, Method::Direct) {
            Ok((g, rep)) => {
                run.note(if res.status == SolverStatus::Solved {
                    "accepted"
                } else {
                    "accepted: AlmostSolved, certificate verified"
                });
                return finish(run, g, rep, Method::Direct);
            }
            Err(e) => {
                run.note(format!("rejected: {e}"));
                reason = e;
            }
        }
    } else {
        run.note("no solution");
        reason = format!("direct min-kappa solve ended with {:?}", res.status);
    }

    if set.bisection {
        // 2a. feasibility with t free
        let res = run.run(
            "bisection: feasibility, kappa free",
            FamilySet::ALL,
            Objective::Feasibility,
            None,
        )?;
        last_status = res.status;
        let mut best = None;
        if is_solved(res.status) {
            match run.certify(&res, Method::Bisection) {
                Ok(b) => {
                    run.note("feasible, verified");
                    best = Some(b);
                }
                Err(e) => {
                    run.note(format!("rejected: {e}"));
                    reason = e;
                }
            }
        } else if is_infeasible(res.status) {
            run.note("infeasible");
            let diagnosis = if set.diagnose {
                run.diagnose()?
            } else {
                Diagnosis {
                    conclusion: "diagnosis disabled".into(),
                    ..Default::default()
                }
            };
            return Err(DesignError::Infeasible {
                status: status_str(res.status),
                attempts: run.attempts,
                diagnosis: Box::new(diagnosis),
            });
        } else {
            run.note("no solution");
        }
        if let Some((mut g_best, mut rep_best)) = best {
            // 2b. bisection on t; hi is feasible (verified), lo infeasible or unknown
            let mut hi = g_best
                .kappa
                .powi(2)
                .max((g_best.f * g_best.q).singular_values().max().powi(2));
            let mut lo = 0.0f64;
            for step in 0..set.bisection_max_steps {
                if lo > 0.0 && (hi / lo).sqrt() - 1.0 < set.bisection_rel_tol {
                    break;
                }
                let mid = if lo > 0.0 { (lo * hi).sqrt() } else { hi / 4.0 };
                let res = run.run(
                    &format!("bisection step {}: kappa = {:.5}", step + 1, mid.sqrt()),
                    FamilySet::ALL,
                    Objective::FixedT(mid),
                    None,
                )?;
                if is_solved(res.status) {
                    match run.certify(&res, Method::Bisection) {
                        Ok((g, rep)) => {
                            run.note("feasible, verified");
                            hi = mid;
                            g_best = g;
                            rep_best = rep;
                            continue;
                        }
                        Err(e) => run.note(format!("treated as infeasible: {e}")),
                    }
                } else {
                    run.note(if is_infeasible(res.status) {
                        "infeasible"
                    } else {
                        "no solution, treated as infeasible"
                    });
                }
                lo = mid;
            }
            return finish(run, g_best, rep_best, Method::Bisection);
        }
    }

    let diagnosis = if set.diagnose {
        Some(Box::new(run.diagnose()?))
    } else {
        None
    };
    Err(DesignError::NoCertificate {
        status: status_str(last_status),
        reason,
        attempts: run.attempts,
        diagnosis,
    })
}
