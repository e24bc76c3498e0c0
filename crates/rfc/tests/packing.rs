//! The svec convention against clarabel, on problems with a known optimum.
#![cfg(feature = "solver")]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, SMatrix};
use rfc::packing::{svec, svec_len};

/// Solve min q^T x s.t. sum_k x_k F_k + F_0 >= 0 (one PSD block of size n).
fn solve_lmi(
    n: usize,
    f0: &DMatrix<f64>,
    fk: &[DMatrix<f64>],
    q: &[f64],
) -> (SolverStatus, Vec<f64>) {
    let m = svec_len(n);
    let b = svec(f0);
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for f in fk {
        for (r, v) in svec(f).into_iter().enumerate() {
            if v != 0.0 {
                rowval.push(r);
                nzval.push(-v);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, fk.len(), colptr, rowval, nzval);
    let p = CscMatrix::zeros((fk.len(), fk.len()));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .unwrap();
    let mut s = DefaultSolver::new(
        &p,
        q,
        &a,
        &b,
        &[SupportedConeT::PSDTriangleConeT(n)],
        settings,
    )
    .unwrap();
    s.solve();
    (s.solution.status, s.solution.x.clone())
}

#[test]
fn gain_lmi_optimum_is_sigma_max_squared() {
    // min t s.t. [[t I, R0^T], [R0, I]] >= 0  =>  t* = sigma_max(R0)^2
    let r0 = SMatrix::<f64, 2, 3>::new(1.0, -2.0, 0.5, 0.3, 1.5, -1.0);
    let n = 5;
    let mut f0 = DMatrix::zeros(n, n);
    for i in 0..2 {
        f0[(3 + i, 3 + i)] = 1.0;
        for j in 0..3 {
            f0[(3 + i, j)] = r0[(i, j)];
            f0[(j, 3 + i)] = r0[(i, j)];
        }
    }
    let mut ft = DMatrix::zeros(n, n);
    for i in 0..3 {
        ft[(i, i)] = 1.0;
    }
    let (st, x) = solve_lmi(n, &f0, &[ft], &[1.0]);
    assert_eq!(st, SolverStatus::Solved);
    let want = r0.singular_values().max().powi(2);
    assert!(
        (x[0] - want).abs() < 1e-6 * want,
        "t = {}, sigma_max^2 = {want}",
        x[0]
    );
}

#[test]
fn lyapunov_min_trace_is_the_lyapunov_solution() {
    // min trace P s.t. -(A^T P + P A) - I >= 0, P >= 0 (as one block diag(., P)).
    // Every feasible P satisfies P >= P* with A^T P* + P* A = -I, so the optimum is P*.
    let a = SMatrix::<f64, 2, 2>::new(-1.0, 2.0, -0.5, -3.0);
    // P* by Kronecker: (I (x) A^T + A^T (x) I) vec P = -vec I
    let at = a.transpose();
    let mut k = SMatrix::<f64, 4, 4>::zeros();
    let i2 = SMatrix::<f64, 2, 2>::identity();
    for r in 0..2 {
        for c in 0..2 {
            for p in 0..2 {
                for q in 0..2 {
                    k[(r * 2 + p, c * 2 + q)] += i2[(r, c)] * at[(p, q)] + at[(r, c)] * i2[(p, q)];
                }
            }
        }
    }
    let rhs = nalgebra::Vector4::new(-1.0, 0.0, 0.0, -1.0);
    let vp = k.lu().solve(&rhs).unwrap();
    let pstar = SMatrix::<f64, 2, 2>::new(vp[0], vp[1], vp[2], vp[3]);
    // variables p11, p12, p22; block of size 4: [[-(A^T P + P A) - I, 0], [0, P]]
    let basis = [
        SMatrix::<f64, 2, 2>::new(1.0, 0.0, 0.0, 0.0),
        SMatrix::<f64, 2, 2>::new(0.0, 1.0, 1.0, 0.0),
        SMatrix::<f64, 2, 2>::new(0.0, 0.0, 0.0, 1.0),
    ];
    let n = 4;
    let mut f0 = DMatrix::zeros(n, n);
    f0[(0, 0)] = -1.0;
    f0[(1, 1)] = -1.0;
    let fk: Vec<DMatrix<f64>> = basis
        .iter()
        .map(|e| {
            let l = -(at * e + e * a);
            let mut f = DMatrix::zeros(n, n);
            f.view_mut((0, 0), (2, 2)).copy_from(&l);
            f.view_mut((2, 2), (2, 2)).copy_from(e);
            f
        })
        .collect();
    let (st, x) = solve_lmi(n, &f0, &fk, &[1.0, 0.0, 1.0]);
    assert_eq!(st, SolverStatus::Solved);
    let p = SMatrix::<f64, 2, 2>::new(x[0], x[1], x[1], x[2]);
    assert!(
        (p - pstar).norm() < 1e-5 * pstar.norm(),
        "P = {p}, P* = {pstar}"
    );
}
