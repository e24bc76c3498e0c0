//! Hand-built test problems following the paper's model (eqs. st4, out2).
#![allow(dead_code)]

use nalgebra::{Matrix3, SMatrix, Vector3};
use rfc::{DesignProblem, Vertex};

pub const G: f64 = 9.81;

/// Output coefficients of eq. (out1): c_x = [c0..c4], c_y, c_z = [c0..c2], c_psi.
pub struct Coeffs {
    pub cx: [f64; 5],
    pub cy: [f64; 5],
    pub cz: [f64; 3],
    pub cpsi: [f64; 3],
}

pub const COEFFS: Coeffs = Coeffs {
    cx: [1.0, 2.0, 1.5, 0.5, 0.06],
    cy: [1.0, 2.0, 1.5, 0.5, 0.06],
    cz: [1.0, 1.0, 0.25],
    cpsi: [1.0, 1.0, 0.25],
};

/// A of eq. (st4).
pub fn a_matrix() -> SMatrix<f64, 12, 12> {
    let mut a = SMatrix::<f64, 12, 12>::zeros();
    for i in 0..3 {
        a[(i, 3 + i)] = 1.0;
        a[(6 + i, 9 + i)] = 1.0;
    }
    // G_M: xdd = g theta, ydd = -g phi
    a[(3, 7)] = G;
    a[(4, 6)] = -G;
    a
}

/// C of eq. (out2).
pub fn c_matrix(c: &Coeffs) -> SMatrix<f64, 4, 12> {
    let mut m = SMatrix::<f64, 4, 12>::zeros();
    // C0 (positions)
    m[(0, 0)] = c.cx[0];
    m[(1, 1)] = c.cy[0];
    m[(2, 2)] = c.cz[0];
    // C1 (velocities)
    m[(0, 3)] = c.cx[1];
    m[(1, 4)] = c.cy[1];
    m[(2, 5)] = c.cz[1];
    // C2 (angles)
    m[(0, 7)] = G * c.cx[2];
    m[(1, 6)] = -G * c.cy[2];
    m[(3, 8)] = c.cpsi[0];
    // C3 (angular rates)
    m[(0, 10)] = G * c.cx[3];
    m[(1, 9)] = -G * c.cy[3];
    m[(3, 11)] = c.cpsi[1];
    m
}

/// Quadrant representative points of a square team (Q1 +x+y, Q2 -x+y, Q3 -x-y, Q4 +x-y).
pub fn square(r: f64) -> [[f64; 2]; 4] {
    [[r, r], [-r, r], [-r, -r], [r, -r]]
}

/// B and D for mass `m`, quadrant positions `pos`, quadrant input scaling `scale` (diag(n) diag(b)).
pub fn b_d(
    m: f64,
    pos: &[[f64; 2]; 4],
    scale: [f64; 4],
    c: &Coeffs,
) -> (SMatrix<f64, 12, 4>, SMatrix<f64, 4, 4>) {
    let d = [-1.0, 1.0, -1.0, 1.0];
    let cq = 0.162;
    let jinv = Matrix3::from_diagonal(&Vector3::new(1.0 / 0.4, 1.0 / 0.4, 1.0 / 0.5));
    let mut tq = SMatrix::<f64, 3, 4>::zeros();
    for i in 0..4 {
        // (r x e3)_{12} = (r_y, -r_x)
        tq[(0, i)] = pos[i][1];
        tq[(1, i)] = -pos[i][0];
        tq[(2, i)] = d[i] * cq;
    }
    let bphi = jinv * tq;
    let mut b = SMatrix::<f64, 12, 4>::zeros();
    for i in 0..4 {
        b[(5, i)] = 1.0 / m;
        for k in 0..3 {
            b[(9 + k, i)] = bphi[(k, i)];
        }
    }
    let mut sc = SMatrix::<f64, 4, 4>::zeros();
    for i in 0..4 {
        sc[(i, i)] = scale[i];
    }
    let b = b * sc;
    let dhat = SMatrix::<f64, 4, 4>::new(
        0.0,
        0.0,
        G * c.cx[4],
        0.0, //
        0.0,
        -G * c.cy[4],
        0.0,
        0.0, //
        c.cz[2],
        0.0,
        0.0,
        0.0, //
        0.0,
        0.0,
        0.0,
        c.cpsi[2],
    );
    let mut rows = SMatrix::<f64, 4, 4>::zeros();
    for i in 0..4 {
        rows[(0, i)] = b[(5, i)];
        for k in 0..3 {
            rows[(1 + k, i)] = b[(9 + k, i)];
        }
    }
    (b, dhat * rows)
}

/// The toy design: 4-robot square, r = 0.3, masses {2, 5}.
pub fn toy_problem(tau: [f64; 3]) -> DesignProblem {
    let pos = square(0.3);
    let vertices = [2.0, 5.0]
        .iter()
        .map(|&m| {
            let (b, d) = b_d(m, &pos, [1.0; 4], &COEFFS);
            Vertex {
                label: format!("m={m}"),
                b,
                d,
            }
        })
        .collect();
    DesignProblem {
        a: a_matrix(),
        c: c_matrix(&COEFFS),
        vertices,
        tau,
        margin: 1e-3,
        fingerprint: "toy-square-m2-5".into(),
    }
}

/// A larger polytope: masses x COM offsets x failure patterns (2 * 4 * 2^k vertices).
pub fn polytope_problem(tau: [f64; 3], fail_quadrants: usize) -> DesignProblem {
    let base = square(0.3);
    let mut vertices = Vec::new();
    let com = [[0.05, 0.05], [-0.05, 0.05], [-0.05, -0.05], [0.05, -0.05]];
    for &m in &[2.0, 5.0] {
        for (l, off) in com.iter().enumerate() {
            let pos: [[f64; 2]; 4] =
                std::array::from_fn(|i| [base[i][0] - off[0], base[i][1] - off[1]]);
            for mask in 0..(1usize << fail_quadrants) {
                // n_i = 2 robots per quadrant; b_i in {1/2, 1}; B uses diag(n) diag(b)
                let scale: [f64; 4] = std::array::from_fn(|i| {
                    if i < fail_quadrants && mask & (1 << i) != 0 {
                        1.0
                    } else {
                        2.0
                    }
                });
                let (b, d) = b_d(m, &pos, scale, &COEFFS);
                vertices.push(Vertex {
                    label: format!("m={m},com={l},fail={mask:04b}"),
                    b,
                    d,
                });
            }
        }
    }
    DesignProblem {
        a: a_matrix(),
        c: c_matrix(&COEFFS),
        vertices,
        tau,
        margin: 1e-3,
        fingerprint: "polytope".into(),
    }
}
