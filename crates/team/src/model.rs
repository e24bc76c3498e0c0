//! The paper's linear error system and its uncertainty polytope.
//!
//! State xi = [x_e, y_e, z_e, xdot_e, ydot_e, zdot_e, phi_e, theta_e, psi_e,
//! phidot_e, thetadot_e, psidot_e] (eq. error), input U = per-quadrant thrust totals
//! (eq. st4), output zeta = [x_p, y_p, z_p, psi_p] (eq. out2).

use nalgebra::{Matrix3x4, SMatrix, Vector2, Vector4};

use crate::Team;

pub type Matrix4 = SMatrix<f64, 4, 4>;
pub type Matrix12 = SMatrix<f64, 12, 12>;
pub type Matrix12x4 = SMatrix<f64, 12, 4>;
pub type Matrix4x12 = SMatrix<f64, 4, 12>;

/// Rows of the 12-state that hold zddot and the three angular accelerations: the rows of B
/// that form [1^T/m; B_Phi] (sec. 4.3.2).
pub const ACCEL_ROWS: [usize; 4] = [5, 9, 10, 11];

/// The parts of the error system that do not depend on the uncertain B.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorSystem {
    /// A of eq. (st4).
    pub a: Matrix12,
    /// C of eq. (out2).
    pub c: Matrix4x12,
    /// Dhat of eq. (out4_0): D = Dhat [1^T/m; B_Phi].
    pub d_hat: Matrix4,
}

/// One vertex of the uncertainty polytope of sec. 4.2.1 with the decentralized extension
/// of sec. 4.2.3: B_v = B(1/m_h, c_l) diag(n) diag(b), D_v = Dhat [1^T/m; B_Phi]_v diag(n) diag(b).
#[derive(Debug, Clone, PartialEq)]
pub struct Vertex {
    /// E.g. `m=5.5 com=(0.05,-0.10) b=(1/2,1,1,1)`.
    pub label: String,
    pub mass: f64,
    /// COM vertex (x, y) in the body frame [m].
    pub com: Vector2<f64>,
    /// Failure factor per quadrant, b_i in {1/n_i, 1}.
    pub failure: [f64; 4],
    pub b: Matrix12x4,
    pub d: Matrix4,
}

/// A of eq. (st4): the double-integrator chain with the gravity coupling G_M.
pub fn a_matrix(g: f64) -> Matrix12 {
    let mut a = Matrix12::zeros();
    for k in 0..3 {
        a[(k, 3 + k)] = 1.0; // xdot
        a[(6 + k, 9 + k)] = 1.0; // phidot
    }
    // G_M: xddot = g theta, yddot = -g phi.
    a[(3, 7)] = g;
    a[(4, 6)] = -g;
    a
}

/// C of eq. (out2), from the output coefficients of eq. (out1).
pub fn c_matrix(
    g: f64,
    cx: &[f64; 5],
    cy: &[f64; 5],
    cz: &[f64; 3],
    cpsi: &[f64; 3],
) -> Matrix4x12 {
    let mut c = Matrix4x12::zeros();
    // C0, C1: position and velocity.
    c[(0, 0)] = cx[0];
    c[(1, 1)] = cy[0];
    c[(2, 2)] = cz[0];
    c[(0, 3)] = cx[1];
    c[(1, 4)] = cy[1];
    c[(2, 5)] = cz[1];
    // C2: xddot = g theta, yddot = -g phi; psi.
    c[(0, 7)] = g * cx[2];
    c[(1, 6)] = -g * cy[2];
    c[(3, 8)] = cpsi[0];
    // C3: third derivatives through the angular rates; psidot.
    c[(0, 10)] = g * cx[3];
    c[(1, 9)] = -g * cy[3];
    c[(3, 11)] = cpsi[1];
    c
}

/// Dhat of eq. (out4_0): maps [zddot_e; phiddot_e] to the feedthrough part of zeta.
pub fn d_hat(g: f64, cx: &[f64; 5], cy: &[f64; 5], cz: &[f64; 3], cpsi: &[f64; 3]) -> Matrix4 {
    Matrix4::new(
        0.0,
        0.0,
        g * cx[4],
        0.0,
        0.0,
        -g * cy[4],
        0.0,
        0.0,
        cz[2],
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        cpsi[2],
    )
}

/// The 4x4 map [1^T/m; B_Phi] from quadrant thrusts to [zddot; phiddot; thetaddot; psiddot]
/// (sec. 4.3.2), with r_i = p_i - c for the representative points p_i and the COM c.
pub fn accel_map(team: &Team, mass: f64, com: Vector2<f64>) -> Matrix4 {
    let inertia = team.config.payload.inertia;
    let mut m = Matrix4::zeros();
    for (i, q) in team.quadrants.iter().enumerate() {
        let r = q.representative - com;
        m[(0, i)] = 1.0 / mass;
        // (r x e3)_{12} = (r_y, -r_x)   (eq. dy)
        m[(1, i)] = r.y / inertia[0];
        m[(2, i)] = -r.x / inertia[1];
        m[(3, i)] = q.direction * q.c_q / inertia[2];
    }
    m
}

/// The nominal B_Phi (rows 2..4 of [1^T/m; B_Phi], sec. 4.3.2) at the representative points
/// and the nominal COM: the allocation of the PID baseline (appendix).
pub fn nominal_b_phi(team: &Team, mass: f64) -> Matrix3x4<f64> {
    let com = Vector2::new(team.config.payload.com[0], team.config.payload.com[1]);
    accel_map(team, mass, com).fixed_rows::<3>(1).into_owned()
}

/// B of eq. (st4) for a given mass and COM.
pub fn input_matrix(team: &Team, mass: f64, com: Vector2<f64>) -> Matrix12x4 {
    let m = accel_map(team, mass, com);
    let mut b = Matrix12x4::zeros();
    for (k, &row) in ACCEL_ROWS.iter().enumerate() {
        b.set_row(row, &m.row(k));
    }
    b
}

/// [1^T/m; B_Phi] read back from B (its rows [`ACCEL_ROWS`]).
pub fn accel_rows(b: &Matrix12x4) -> Matrix4 {
    let mut m = Matrix4::zeros();
    for (k, &row) in ACCEL_ROWS.iter().enumerate() {
        m.set_row(k, &b.row(row));
    }
    m
}

/// The uncertainty-free parts of the error system for a team.
pub fn error_system(team: &Team) -> ErrorSystem {
    let d = &team.config.design;
    let g = team.config.flight.g;
    ErrorSystem {
        a: a_matrix(g),
        c: c_matrix(g, &d.c_x, &d.c_y, &d.c_z, &d.c_psi),
        d_hat: d_hat(g, &d.c_x, &d.c_y, &d.c_z, &d.c_psi),
    }
}

/// Thrust per quadrant that holds a hover: [1^T/m; B_Phi] U = [g, 0, 0, 0]. `None` when
/// the map is singular.
pub fn hover_shares(team: &Team, mass: f64, com: Vector2<f64>) -> Option<Vector4<f64>> {
    accel_map(team, mass, com)
        .lu()
        .solve(&Vector4::new(team.config.flight.g, 0.0, 0.0, 0.0))
}

/// All distinct polytope vertices: mass {m2, m1} x COM polygon vertices x per-quadrant
/// failure factors b_i in {1/n_i, 1} (one value where n_i = 1).
pub fn vertices(team: &Team) -> Vec<Vertex> {
    let design = &team.config.design;
    let es = error_system(team);
    let [m1, m2] = design.mass_range;
    let masses: Vec<f64> = if m1 == m2 { vec![m2] } else { vec![m2, m1] };
    let n: [f64; 4] = team.quadrants.each_ref().map(|q| q.robots.len() as f64);
    let factor_sets: [Vec<f64>; 4] = n.map(|ni| {
        if ni > 1.0 {
            vec![1.0 / ni, 1.0]
        } else {
            vec![1.0]
        }
    });

    let mut out: Vec<Vertex> = Vec::new();
    for &mass in &masses {
        for com in &design.com_range {
            let com = Vector2::new(com[0], com[1]);
            let b_nominal = input_matrix(team, mass, com);
            for &b1 in &factor_sets[0] {
                for &b2 in &factor_sets[1] {
                    for &b3 in &factor_sets[2] {
                        for &b4 in &factor_sets[3] {
                            let failure = [b1, b2, b3, b4];
                            let scale = Matrix4::from_diagonal(&Vector4::new(
                                n[0] * b1,
                                n[1] * b2,
                                n[2] * b3,
                                n[3] * b4,
                            ));
                            let b = b_nominal * scale;
                            let d = es.d_hat * accel_rows(&b);
                            if out.iter().any(|v| v.b == b) {
                                continue;
                            }
                            out.push(Vertex {
                                label: vertex_label(mass, com, &failure, &n),
                                mass,
                                com,
                                failure,
                                b,
                                d,
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

fn vertex_label(mass: f64, com: Vector2<f64>, failure: &[f64; 4], n: &[f64; 4]) -> String {
    let b: Vec<String> = failure
        .iter()
        .zip(n)
        .map(|(&b, &ni)| {
            if b == 1.0 {
                "1".to_string()
            } else {
                format!("1/{ni}")
            }
        })
        .collect();
    format!(
        "m={mass} com=({:.3},{:.3}) b=({})",
        com.x,
        com.y,
        b.join(",")
    )
}
