//! Offline RFC synthesis (feature `solver`): min-kappa solve by vertex generation (or over
//! all vertices at once), bisection fallback, certificate check, infeasibility diagnosis.

use std::fmt;

use clarabel::solver::SolverStatus;

use crate::gains::{GainFile, Scale, SolverInfo};
use crate::lmi::{Family, Vars};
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
    /// Solve the min-kappa problem by vertex generation (`None`: over all vertices at once).
    pub vertex_generation: Option<VertexGeneration>,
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
            vertex_generation: Some(VertexGeneration::default()),
            g_norm: Scale::RULE.0,
            phi_range: Scale::RULE.1,
        }
    }
}

/// Vertex constraint generation for the min-kappa problem: solve on an active subset of
/// the vertices, evaluate every vertex's LMIs at the point ([`verify::vertex_cone_margins`]),
/// add the most violated vertices, repeat. The problem over a subset is a relaxation, so
/// its optimal kappa is a lower bound; a point that satisfies every vertex is feasible for
/// the full problem and hence optimal for it (docs/rfc.md, "Vertex generation").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VertexGeneration {
    /// Generate only for polytopes of at least this many vertices; smaller ones are solved
    /// over all vertices at once. The active set the committed teams end with is about the
    /// same (~84 blocks, ~15 000 rows) for 32, 64 and 128 vertices, so the rounds pay only
    /// when the full program is several times that (docs/performance.md).
    pub min_vertices: usize,
    /// The first round imposes every family at this many vertices, evenly spaced over the
    /// vertex list.
    pub initial: usize,
    /// At most this many violated blocks join per round (the most violated first).
    pub add_per_round: usize,
    /// A block is violated when its scaled cone margin is below `-violation_tol`.
    pub violation_tol: f64,
    /// clarabel's gap and feasibility tolerances in the rounds before the last: a round
    /// only has to show which blocks are violated. Once none is, the same set is solved
    /// again at the design's tolerances ([`SolverSettings`]) and checked again.
    pub round_tol: f64,
    /// A round whose worst violation is smaller than this is followed by a round at the
    /// design's tolerances directly (it is likely the last one).
    pub tight_below: f64,
    /// If `verify` rejects the converged point (an active block violated within the
    /// solver's tolerance), the same blocks are solved once more with the margin `eps`
    /// times this factor (`eps` floored at 1e-8) before falling back to all vertices.
    pub retry_margin_factor: f64,
    /// Give up (and solve over all vertices) after this many rounds.
    pub max_rounds: usize,
    /// Before the first solve at the design's tolerance, the active blocks whose scaled
    /// margin at the last point is above this are dropped: most of the blocks added while
    /// the point was far from the optimum are slack there, and the last solve, the most
    /// expensive, shrinks with them (rectangle: 59 of 84 blocks kept at 1e-3,
    /// docs/performance.md). A dropped block that a later point violates joins again, as
    /// any violated block does; the drop happens once, so the loop still ends.
    /// `f64::INFINITY` keeps every block.
    pub drop_above: f64,
}

impl Default for VertexGeneration {
    fn default() -> Self {
        VertexGeneration {
            min_vertices: 100,
            initial: 1,
            add_per_round: 16,
            violation_tol: 1e-9,
            round_tol: 1e-5,
            tight_below: 2e-2,
            retry_margin_factor: 100.0,
            max_rounds: 30,
            drop_above: 1e-3,
        }
    }
}

/// How a vertex generation ended.
enum Generation {
    /// Every block holds at the relaxation's optimum (the last solve over these blocks).
    Converged(SolveResult, Vec<(usize, Family)>),
    /// A relaxation is infeasible, so the full problem is.
    Infeasible(SolveResult),
    /// A solve failed or the round limit was hit: solve over all vertices instead.
    Stopped,
}

/// How the accepted solution was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Direct,
    VertexGeneration,
    Bisection,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Direct => "direct",
            Method::VertexGeneration => "vertex generation",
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
    /// Vertices in the last solve (all of them unless vertex generation converged).
    pub active_vertices: usize,
    /// Per-vertex LMI blocks in the last solve (4 per vertex when all are imposed).
    pub active_blocks: usize,
}

impl fmt::Display for DesignOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = &self.gains;
        writeln!(
            f,
            "RFC design: {} vertices ({} with {} LMI blocks in the last solve), {} conic rows, method {}, kappa = {:.6}, status {}, {} iterations ({} total), {:.2} s solver time",
            g.vertices,
            self.active_vertices,
            self.active_blocks,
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
    Setup(#[from] solve::SolveError),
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

/// Why a solver point gives no certificate.
#[derive(Debug, thiserror::Error)]
enum CertifyError {
    #[error("solver point has non-finite entries")]
    NonFinite,
    #[error("Q is not positive definite")]
    QNotPositiveDefinite,
    #[error("S is singular, G = S^-1 does not exist")]
    SSingular,
    #[error("verify rejects the point: {0}")]
    Rejected(crate::verify::Check),
}

/// Recover `F = R Q^-1`, `G = c S^-1` from a solver point, with `c` from the scale rule
/// (`||G||_2 = g_norm`; docs/rfc.md): the pair (c G, c P) is the same exact certificate.
fn recover(
    problem: &DesignProblem,
    x: &[f64],
    info: SolverInfo,
    set: &DesignSettings,
) -> Result<GainFile, CertifyError> {
    if x.iter().any(|v| !v.is_finite()) {
        return Err(CertifyError::NonFinite);
    }
    let v = Vars::from_slice(x);
    let chol = v.q.cholesky().ok_or(CertifyError::QNotPositiveDefinite)?;
    // F = R Q^-1  <=>  Q F^T = R^T
    let f = chol.solve(&v.r.transpose()).transpose();
    let g = v.s.try_inverse().ok_or(CertifyError::SSingular)?;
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
        switching: None,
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
    /// Vertices and per-vertex blocks in the last solve.
    last_vertices: usize,
    last_blocks: usize,
}

/// Which vertex blocks a solve imposes (`Q > I` and the gain LMI always).
#[derive(Clone, Copy)]
enum Scope<'a> {
    /// The given families at every vertex.
    All(FamilySet),
    /// Every family at these vertices.
    Vertices(&'a [usize]),
    /// These `(vertex, family)` blocks.
    Blocks(&'a [(usize, Family)]),
}

impl Runner<'_> {
    fn run(
        &mut self,
        purpose: &str,
        scope: Scope<'_>,
        obj: Objective,
    ) -> Result<SolveResult, DesignError> {
        let (problem, solver) = (self.problem, &self.set.solver);
        self.run_with(problem, purpose, scope, obj, solver)
    }

    fn run_with(
        &mut self,
        p: &DesignProblem,
        purpose: &str,
        scope: Scope<'_>,
        obj: Objective,
        solver: &SolverSettings,
    ) -> Result<SolveResult, DesignError> {
        let scale = self.set.scale_blocks;
        let cp = match scope {
            Scope::All(fam) => solve::assemble(p, fam, obj, scale),
            Scope::Vertices(v) => solve::assemble_vertices(p, FamilySet::ALL, obj, scale, v),
            Scope::Blocks(b) => solve::assemble_blocks(p, obj, scale, b),
        };
        self.last_vertices = match scope {
            Scope::All(_) => p.vertices.len(),
            Scope::Vertices(v) => v.len(),
            Scope::Blocks(b) => {
                let mut v: Vec<usize> = b.iter().map(|x| x.0).collect();
                v.dedup();
                v.len()
            }
        };
        self.last_blocks = cp.blocks.len() - 2;
        let res = solve::solve(&cp, solver).map_err(DesignError::Setup)?;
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

    fn note_more(&mut self, s: impl AsRef<str>) {
        if let Some(a) = self.attempts.last_mut() {
            if !a.outcome.is_empty() {
                a.outcome.push_str("; ");
            }
            a.outcome.push_str(s.as_ref());
        }
    }

    /// Recover and verify; `Ok` only for a certificate that verify accepts.
    fn certify(
        &mut self,
        res: &SolveResult,
        method: Method,
    ) -> Result<(GainFile, VerifyReport), CertifyError> {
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
            Some(c) => Err(CertifyError::Rejected(c.clone())),
        }
    }

    /// Vertex generation (see [`VertexGeneration`]): rounds of `min t` over a growing set
    /// of active `(vertex, family)` blocks until the point satisfies every block.
    fn generate(&mut self, vg: &VertexGeneration) -> Result<Generation, DesignError> {
        let nv = self.problem.vertices.len();
        let first = vg.initial.clamp(1, nv);
        // evenly spaced vertices (index floor(k nv / first)), all their families: deterministic
        let mut active: Vec<(usize, Family)> = (0..first)
            .flat_map(|k| Family::PER_VERTEX.map(|f| (k * nv / first, f)))
            .collect();
        let set = self.set;
        let loose = SolverSettings {
            tol_gap_abs: vg.round_tol,
            tol_gap_rel: vg.round_tol,
            tol_feas: vg.round_tol,
            ..set.solver.clone()
        };
        // rounds at the loose tolerance until no block is violated, then the same set at
        // the design's tolerance; a block violated there restarts the loose rounds
        let mut tight = vg.round_tol <= set.solver.tol_feas;
        // the slack-block drop, taken once (before the first solve at the design tolerance)
        let mut drop_above = vg.drop_above.is_finite().then_some(vg.drop_above);
        for round in 1..=vg.max_rounds {
            let (solver, tol_note) = if tight {
                (&set.solver, String::new())
            } else {
                (&loose, format!(", tol {:.0e}", vg.round_tol))
            };
            let res = self.run_with(
                self.problem,
                &format!(
                    "vertex generation {round}: {} blocks{tol_note}",
                    active.len()
                ),
                Scope::Blocks(&active),
                Objective::MinT,
                solver,
            )?;
            if is_infeasible(res.status) {
                self.note("infeasible (a relaxation: so is the full problem)");
                return Ok(Generation::Infeasible(res));
            }
            if !is_solved(res.status) || res.x.iter().any(|v| !v.is_finite()) {
                self.note("no solution: solving over all vertices");
                return Ok(Generation::Stopped);
            }
            let vars = Vars::from_slice(&res.x);
            let margins = verify::block_cone_margins(self.problem, &vars, self.problem.margin);
            let margin = |&(v, f): &(usize, Family)| margins[v][f.vertex_index()];
            let mut violated: Vec<(usize, Family)> = (0..nv)
                .flat_map(|v| Family::PER_VERTEX.map(|f| (v, f)))
                .filter(|b| margin(b) < -vg.violation_tol && !active.contains(b))
                .collect();
            if violated.is_empty() {
                let worst = margins
                    .iter()
                    .flatten()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                self.note(format!(
                    "every block holds (worst scaled margin {worst:.1e})"
                ));
                if tight {
                    return Ok(Generation::Converged(res, active));
                }
                self.note_more("again at the design tolerance");
                tight = true;
                if let Some(above) = drop_above.take() {
                    self.drop_slack(&mut active, &margin, above);
                }
                continue;
            }
            // close to the end (only small violations left): the next round is likely the
            // last, so it runs at the design tolerance and needs no repeat
            let worst = margin(
                &violated
                    .iter()
                    .copied()
                    .min_by(|a, b| margin(a).total_cmp(&margin(b)))
                    .expect("non-empty"),
            );
            tight = vg.round_tol <= set.solver.tol_feas || worst > -vg.tight_below;
            // most violated first, ties by (vertex, family): deterministic
            violated.sort_by(|a, b| margin(a).total_cmp(&margin(b)).then(a.cmp(b)));
            let n_viol = violated.len();
            violated.truncate(vg.add_per_round.max(1));
            self.note(format!(
                "{n_viol} blocks violated (worst {:.1e}): adding {}",
                margin(&violated[0]),
                violated.len()
            ));
            active.extend(violated);
            active.sort_unstable();
            if tight && let Some(above) = drop_above.take() {
                self.drop_slack(&mut active, &margin, above);
            }
        }
        self.note_more("round limit: solving over all vertices");
        Ok(Generation::Stopped)
    }

    /// Drop the active blocks whose scaled margin at the last point is above `above`
    /// ([`VertexGeneration::drop_above`]), and say so in the solve's notes.
    fn drop_slack(
        &mut self,
        active: &mut Vec<(usize, Family)>,
        margin: &impl Fn(&(usize, Family)) -> f64,
        above: f64,
    ) {
        let before = active.len();
        active.retain(|b| margin(b) <= above);
        self.note_more(format!(
            "{} of {before} blocks kept for the design tolerance (margin <= {above:.0e})",
            active.len()
        ));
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
                Scope::All(fs),
                Objective::MinT,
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
                    Scope::Vertices(&[i]),
                    Objective::MinT,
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
/// 1. `min t` by vertex generation ([`VertexGeneration`], for polytopes of at least
///    `min_vertices` vertices), else (or if it yields no verified certificate) over all LMIs;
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
        last_vertices: 0,
        last_blocks: 0,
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
            rows: solve::conic_rows(FamilySet::ALL, problem.vertices.len()),
            active_vertices: run.last_vertices,
            active_blocks: run.last_blocks,
        })
    };

    // 1. min-kappa: by vertex generation; over all vertices at once if that is off, stops
    //    or its point is rejected. An infeasible relaxation proves the full problem infeasible.
    let mut relaxation_infeasible = None;
    let generation = set
        .vertex_generation
        .as_ref()
        .filter(|vg| problem.vertices.len() >= vg.min_vertices);
    if let Some(vg) = generation {
        match run.generate(vg)? {
            Generation::Converged(res, active) => {
                match run.certify(&res, Method::VertexGeneration) {
                    Ok((g, rep)) => {
                        run.note_more("certificate verified, accepted");
                        return finish(run, g, rep, Method::VertexGeneration);
                    }
                    Err(e) => run.note_more(format!("rejected: {e}")),
                }
                // The point violates an active block by the solver's tolerance: once more
                // over the same blocks with a wider margin, which leaves room for it.
                let boosted = DesignProblem {
                    margin: problem.margin.max(1e-8) * vg.retry_margin_factor,
                    ..problem.clone()
                };
                let res = run.run_with(
                    &boosted,
                    &format!(
                        "vertex generation: same blocks, margin {:.0e}",
                        boosted.margin
                    ),
                    Scope::Blocks(&active),
                    Objective::MinT,
                    &set.solver,
                )?;
                if is_solved(res.status) {
                    match run.certify(&res, Method::VertexGeneration) {
                        Ok((g, rep)) => {
                            run.note("certificate verified, accepted");
                            return finish(run, g, rep, Method::VertexGeneration);
                        }
                        Err(e) => run.note(format!("rejected: {e}; solving over all vertices")),
                    }
                } else {
                    run.note("no solution: solving over all vertices");
                }
            }
            Generation::Infeasible(res) => relaxation_infeasible = Some(res),
            Generation::Stopped => {}
        }
    }
    let res = match relaxation_infeasible {
        Some(res) => res,
        None => run.run(
            "direct: min kappa",
            Scope::All(FamilySet::ALL),
            Objective::MinT,
        )?,
    };
    let mut last_status = res.status;
    let mut reason;
    if is_infeasible(res.status) {
        if run.last_vertices == problem.vertices.len() {
            run.note("infeasible");
        }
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
                reason = e.to_string();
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
            Scope::All(FamilySet::ALL),
            Objective::Feasibility,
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
                    reason = e.to_string();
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
                    Scope::All(FamilySet::ALL),
                    Objective::FixedT(mid),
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
