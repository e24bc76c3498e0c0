//! Assembly of the LMIs into clarabel's conic form and the call to clarabel
//! (feature `solver`).
//!
//! Conic form: `min q^T x  s.t.  A x + s = b,  s in K`, `K` = (optional zero
//! cone for a fixed `t`) x PSD triangle cones.  Every LMI block `Z(x) =
//! F_0 + sum_k x_k F_k >= 0` (see [`crate::lmi::affine_decomposition`]) gives
//! `b = svec(D F_0 D)` and `A[:, k] = -svec(D F_k D)` with a positive diagonal
//! congruence scaling `D` ([`block_scaling`]), which leaves the feasible set
//! unchanged (Sylvester) but balances the block's rows.
//!
//! Nothing here reads a clock: the assembly is not timed (a caller that wants its time
//! measures the call, as `tests/bench_solve.rs` does), and a solve's time is clarabel's own
//! count ([`SolveResult::solve_time_s`]).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;

use crate::lmi::{self, Family, NVAR, OFF_T};
use crate::packing::{svec_index, svec_len};
use crate::problem::DesignProblem;

/// Which per-vertex LMI families are imposed (`Q > I` and the gain LMI always are).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FamilySet {
    pub kyp: bool,
    pub c1: bool,
    pub c2: bool,
    pub sector: bool,
}

impl FamilySet {
    pub const ALL: FamilySet = FamilySet {
        kyp: true,
        c1: true,
        c2: true,
        sector: true,
    };

    pub fn contains(&self, f: Family) -> bool {
        match f {
            Family::Kyp => self.kyp,
            Family::C1 => self.c1,
            Family::C2 => self.c2,
            Family::Sector => self.sector,
            Family::QLower | Family::Gain => true,
        }
    }

    /// Human-readable list of the omitted families.
    pub fn dropped(&self) -> String {
        let d: Vec<&str> = Family::PER_VERTEX
            .iter()
            .filter(|f| !self.contains(**f))
            .map(|f| f.name())
            .collect();
        if d.is_empty() {
            "none".into()
        } else {
            d.join(", ")
        }
    }
}

/// Objective of one conic solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Objective {
    /// `min t` (eq. lmi_c4).
    MinT,
    /// Feasibility with `t` fixed (bisection step).
    FixedT(f64),
    /// Feasibility with `t` free.
    Feasibility,
}

/// One PSD block of the assembled problem.
#[derive(Debug, Clone)]
pub struct Block {
    pub family: Family,
    pub vertex: Option<usize>,
    pub row0: usize,
    pub n: usize,
    /// Diagonal of the congruence scaling `D`.
    pub d: Vec<f64>,
}

/// The assembled conic program.
pub struct ConicProblem {
    pub p: CscMatrix<f64>,
    pub q: Vec<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
    pub cones: Vec<SupportedConeT<f64>>,
    pub blocks: Vec<Block>,
}

impl ConicProblem {
    pub fn rows(&self) -> usize {
        self.b.len()
    }
    pub fn nnz(&self) -> usize {
        self.a.nzval.len()
    }
}

/// Ruiz-style diagonal congruence scaling of one LMI block: `D` such that
/// every row of the stacked coefficient matrices `D F_k D` has max-abs
/// entry close to 1.  `D` is clamped to `[1e-4, 1e4]`.
pub fn block_scaling(n: usize, coeffs: &[(usize, DMatrix<f64>)], iters: usize) -> Vec<f64> {
    let mut d = vec![1.0; n];
    for _ in 0..iters {
        let mut rmax = vec![0.0f64; n];
        for (_, fk) in coeffs {
            for j in 0..n {
                for i in 0..n {
                    let v = (fk[(i, j)] * d[i] * d[j]).abs();
                    if v > rmax[i] {
                        rmax[i] = v;
                    }
                }
            }
        }
        for i in 0..n {
            if rmax[i] > 0.0 {
                d[i] = (d[i] / rmax[i].sqrt()).clamp(1e-4, 1e4);
            }
        }
    }
    d
}

/// Rows of the conic program over `vertices` vertices with `families` and the objective
/// `min t` (what [`assemble`] builds, without assembling it).
pub fn conic_rows(families: FamilySet, vertices: usize) -> usize {
    let per_vertex: usize = Family::PER_VERTEX
        .iter()
        .filter(|f| families.contains(**f))
        .map(|f| svec_len(f.dim()))
        .sum();
    vertices * per_vertex + svec_len(Family::QLower.dim()) + svec_len(Family::Gain.dim())
}

/// Assemble the conic program for `families` and `objective`.
pub fn assemble(
    problem: &DesignProblem,
    families: FamilySet,
    objective: Objective,
    scale: bool,
) -> ConicProblem {
    assemble_vertices(
        problem,
        families,
        objective,
        scale,
        &(0..problem.vertices.len()).collect::<Vec<_>>(),
    )
}

/// Like [`assemble`] but only for the vertices with the given indices.
pub fn assemble_vertices(
    problem: &DesignProblem,
    families: FamilySet,
    objective: Objective,
    scale: bool,
    vertex_ids: &[usize],
) -> ConicProblem {
    let blocks: Vec<(usize, Family)> = vertex_ids
        .iter()
        .flat_map(|&vid| {
            Family::PER_VERTEX
                .into_iter()
                .filter(|f| families.contains(*f))
                .map(move |f| (vid, f))
        })
        .collect();
    assemble_blocks(problem, objective, scale, &blocks)
}

/// The conic program with only the given per-vertex blocks `(vertex index, family)` (in
/// that order), plus `Q > I` and the gain LMI.
pub fn assemble_blocks(
    problem: &DesignProblem,
    objective: Objective,
    scale: bool,
    vertex_blocks: &[(usize, Family)],
) -> ConicProblem {
    let eps = problem.margin;
    let mut trip: Vec<(usize, usize, f64)> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    let mut cones = Vec::new();
    let mut blocks = Vec::new();

    if let Objective::FixedT(t) = objective {
        // s = t - x_t = 0
        trip.push((0, OFF_T, 1.0));
        b.push(t);
        cones.push(SupportedConeT::ZeroConeT(1));
    }

    let mut push_block = |fam: Family, vid: Option<usize>| {
        let vx = vid.map(|i| &problem.vertices[i]);
        let (f0, coeffs) = lmi::affine_decomposition(fam, problem, vx, eps);
        let n = f0.nrows();
        let d = if scale {
            block_scaling(n, &coeffs, 6)
        } else {
            vec![1.0; n]
        };
        let row0 = b.len();
        let s2 = std::f64::consts::SQRT_2;
        let w = |i: usize, j: usize| {
            if i == j {
                d[i] * d[i]
            } else {
                s2 * d[i] * d[j]
            }
        };
        for j in 0..n {
            for i in 0..=j {
                b.push(f0[(i, j)] * w(i, j));
            }
        }
        for (k, fk) in &coeffs {
            for j in 0..n {
                for i in 0..=j {
                    let v = fk[(i, j)];
                    if v != 0.0 {
                        trip.push((row0 + svec_index(i, j), *k, -v * w(i, j)));
                    }
                }
            }
        }
        debug_assert_eq!(b.len(), row0 + svec_len(n));
        cones.push(SupportedConeT::PSDTriangleConeT(n));
        blocks.push(Block {
            family: fam,
            vertex: vid,
            row0,
            n,
            d,
        });
    };

    for &(vid, fam) in vertex_blocks {
        push_block(fam, Some(vid));
    }
    push_block(Family::QLower, None);
    push_block(Family::Gain, None);

    let m = b.len();
    trip.sort_unstable_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; NVAR + 1];
    let mut rowval = Vec::with_capacity(trip.len());
    let mut nzval = Vec::with_capacity(trip.len());
    for &(r, c, v) in &trip {
        colptr[c + 1] += 1;
        rowval.push(r);
        nzval.push(v);
    }
    for c in 0..NVAR {
        colptr[c + 1] += colptr[c];
    }
    let a = CscMatrix::new(m, NVAR, colptr, rowval, nzval);
    let mut q = vec![0.0; NVAR];
    if objective == Objective::MinT {
        q[OFF_T] = 1.0;
    }
    ConicProblem {
        p: CscMatrix::zeros((NVAR, NVAR)),
        q,
        a,
        b,
        cones,
        blocks,
    }
}

/// clarabel settings used by [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct SolverSettings {
    pub max_iter: u32,
    /// Seconds per solve (`f64::INFINITY` = none).
    pub time_limit_s: f64,
    pub tol_gap_abs: f64,
    pub tol_gap_rel: f64,
    pub tol_feas: f64,
    pub equilibrate: bool,
    /// clarabel `direct_solve_method`: "faer" (supernodal, default), "qdldl" or "auto".
    pub direct_solve_method: String,
    /// Threads for the KKT solver (0 = clarabel decides).
    pub max_threads: u32,
    pub static_regularization_constant: f64,
    pub verbose: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            max_iter: 200,
            time_limit_s: f64::INFINITY,
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            equilibrate: true,
            direct_solve_method: "faer".into(),
            max_threads: 1,
            static_regularization_constant: 1e-8,
            verbose: false,
        }
    }
}

/// Result of one clarabel call.
#[derive(Debug, Clone)]
pub struct SolveResult {
    pub status: SolverStatus,
    pub x: Vec<f64>,
    pub iterations: u32,
    pub solve_time_s: f64,
    pub obj_val: f64,
    pub r_prim: f64,
    pub r_dual: f64,
}

/// Why a clarabel call did not run.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// clarabel refused the [`SolverSettings`] (a value out of range, an unknown
    /// `direct_solve_method`).
    #[error("solver settings refused: {0}")]
    Settings(#[from] clarabel::solver::DefaultSettingsBuilderError),
    /// clarabel refused the conic program (its dimensions) or the settings at set-up.
    #[error("clarabel rejected the problem: {0}")]
    Problem(#[from] clarabel::solver::SolverError),
}

/// Build clarabel settings.
pub fn clarabel_settings(s: &SolverSettings) -> Result<DefaultSettings<f64>, SolveError> {
    DefaultSettingsBuilder::default()
        .max_iter(s.max_iter)
        .time_limit(s.time_limit_s)
        .tol_gap_abs(s.tol_gap_abs)
        .tol_gap_rel(s.tol_gap_rel)
        .tol_feas(s.tol_feas)
        .equilibrate_enable(s.equilibrate)
        .direct_solve_method(s.direct_solve_method.clone())
        .max_threads(s.max_threads)
        .static_regularization_constant(s.static_regularization_constant)
        .chordal_decomposition_enable(false)
        .verbose(s.verbose)
        .build()
        .map_err(SolveError::Settings)
}

/// Solve the conic program with clarabel.
pub fn solve(cp: &ConicProblem, s: &SolverSettings) -> Result<SolveResult, SolveError> {
    let settings = clarabel_settings(s)?;
    let mut solver = DefaultSolver::new(&cp.p, &cp.q, &cp.a, &cp.b, &cp.cones, settings)
        .map_err(SolveError::Problem)?;
    solver.solve();
    let sol = &solver.solution;
    Ok(SolveResult {
        status: sol.status,
        x: sol.x.clone(),
        iterations: sol.iterations,
        solve_time_s: sol.solve_time,
        obj_val: sol.obj_val,
        r_prim: sol.r_prim,
        r_dual: sol.r_dual,
    })
}
