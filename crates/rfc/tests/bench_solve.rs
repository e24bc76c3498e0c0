//! Timing of single clarabel solves (ignored; run with `--ignored --nocapture`).
//! RFC_BENCH_VERTS = "toy" | "polyK" (2*4*2^K vertices), RFC_BENCH_METHOD = faer | qdldl.
#![cfg(feature = "solver")]
mod common;

use rfc::solve::{FamilySet, Objective, SolverSettings, assemble, solve};

#[test]
#[ignore]
fn bench_single_solve() {
    let which = std::env::var("RFC_BENCH_VERTS").unwrap_or_else(|_| "toy".into());
    let tau = [0.2, 100.0, 1.0];
    let p = if which == "toy" {
        common::toy_problem(tau)
    } else {
        common::polytope_problem(tau, which.trim_start_matches("poly").parse().unwrap())
    };
    let mut s = SolverSettings::default();
    if let Ok(m) = std::env::var("RFC_BENCH_METHOD") {
        s.direct_solve_method = m;
    }
    s.verbose = std::env::var("RFC_BENCH_VERBOSE").is_ok();
    let scale = std::env::var("RFC_BENCH_NOSCALE").is_err();
    let assembly = std::time::Instant::now();
    let cp = assemble(&p, FamilySet::ALL, Objective::MinT, scale);
    println!(
        "{} vertices, {} rows, nnz {}, assembly {:.3}s",
        p.vertices.len(),
        cp.rows(),
        cp.nnz(),
        assembly.elapsed().as_secs_f64()
    );
    let t0 = std::time::Instant::now();
    let r = solve(&cp, &s).unwrap();
    println!(
        "status {:?} it {} solve_time {:.3}s wall {:.3}s t {}",
        r.status,
        r.iterations,
        r.solve_time_s,
        t0.elapsed().as_secs_f64(),
        r.x[rfc::lmi::OFF_T]
    );
}
