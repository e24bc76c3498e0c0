//! The linear model against hand-computed values.

mod common;

use nalgebra::{Matrix4, Vector2};
use team::{Team, model};

fn square() -> Team {
    Team::from_toml(common::SQUARE, "square.toml").unwrap().team
}

#[test]
fn b_phi_of_a_square_matches_hand_values() {
    let team = square();
    let m = model::accel_map(&team, 3.0, Vector2::zeros());
    // rows: 1/m; r_y / Jxx; -r_x / Jyy; d c_q / Jzz, quadrants at (+-0.3, +-0.3), d = (-1, 1, -1, 1).
    let a = 0.3 / 0.4;
    let y = 0.162 / 0.5;
    let expected = Matrix4::new(
        1.0 / 3.0,
        1.0 / 3.0,
        1.0 / 3.0,
        1.0 / 3.0, //
        a,
        a,
        -a,
        -a, //
        -a,
        a,
        a,
        -a, //
        -y,
        y,
        -y,
        y,
    );
    assert!((m - expected).abs().max() < 1e-12, "{m}");
}

#[test]
fn com_shift_moves_every_lever_arm() {
    let team = square();
    let m = model::accel_map(&team, 3.0, Vector2::new(0.1, -0.05));
    // r_1 = (0.3 - 0.1, 0.3 + 0.05) = (0.2, 0.35)
    assert!((m[(1, 0)] - 0.35 / 0.4).abs() < 1e-12);
    assert!((m[(2, 0)] + 0.2 / 0.4).abs() < 1e-12);
}

#[test]
fn every_vertex_has_d_equal_dhat_times_accel_rows() {
    let team = square();
    let es = model::error_system(&team);
    for v in model::vertices(&team) {
        let rows = model::accel_rows(&v.b);
        assert!((v.d - es.d_hat * rows).abs().max() < 1e-12, "{}", v.label);
        // and the accel rows are [1^T/m; B_Phi] of that vertex times diag(n) diag(b)
        let plain = model::accel_map(&team, v.mass, v.com);
        for i in 0..4 {
            let scale = v.failure[i] * team.counts()[i] as f64;
            assert!((rows.column(i) - plain.column(i) * scale).abs().max() < 1e-12);
        }
    }
}

#[test]
fn square_vertex_count_is_masses_times_coms() {
    // n_i = 1 everywhere: one failure factor per quadrant.
    assert_eq!(model::vertices(&square()).len(), 2 * 4);
}

#[test]
fn vertex_counts_of_the_shipped_teams() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/");
    for (file, count) in [
        ("rectangle.toml", 128),
        ("l_shape.toml", 64),
        ("prototype.toml", 32),
    ] {
        let team = Team::load(format!("{root}{file}")).unwrap().team;
        assert_eq!(model::vertices(&team).len(), count, "{file}");
    }
}

#[test]
fn duplicate_vertices_are_dropped() {
    let text = common::SQUARE.replace(
        "com_range = [[0.05, 0.05], [-0.05, 0.05], [-0.05, -0.05], [0.05, -0.05]]",
        "com_range = [[0.05, 0.05], [-0.05, 0.05]]\nrepresentative_points = [[0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3], [0.3, -0.3]]",
    );
    let team = Team::from_toml(&text, "x.toml").unwrap().team;
    let mut team2 = team.clone();
    // the same COM vertex twice is refused by validation; here mass m1 = m2 gives one mass.
    team2.config.design.mass_range = [3.0, 3.0];
    assert_eq!(model::vertices(&team).len(), 4);
    assert_eq!(model::vertices(&team2).len(), 2);
}

#[test]
fn a_and_c_follow_the_paper() {
    let team = square();
    let es = model::error_system(&team);
    let g = 9.81;
    // A: xddot = g theta, yddot = -g phi
    assert_eq!(es.a[(3, 7)], g);
    assert_eq!(es.a[(4, 6)], -g);
    assert_eq!(es.a.iter().filter(|&&x| x != 0.0).count(), 6 + 2);
    // C row x: c_x0 x + c_x1 xdot + g c_x2 theta + g c_x3 thetadot
    assert_eq!(es.c[(0, 0)], 1.0);
    assert_eq!(es.c[(0, 3)], 2.0);
    assert!((es.c[(0, 7)] - g * 1.5).abs() < 1e-12);
    assert!((es.c[(0, 10)] - g * 0.5).abs() < 1e-12);
    assert!((es.c[(1, 6)] + g * 1.5).abs() < 1e-12);
    assert!((es.c[(1, 9)] + g * 0.5).abs() < 1e-12);
    // Dhat: x row takes thetaddot, y row -phiddot
    assert!((es.d_hat[(0, 2)] - g * 0.06).abs() < 1e-12);
    assert!((es.d_hat[(1, 1)] + g * 0.06).abs() < 1e-12);
    assert_eq!(es.d_hat[(2, 0)], 0.25);
    assert_eq!(es.d_hat[(3, 3)], 0.25);
}

#[test]
fn hover_shares_balance_force_and_torque() {
    let team = square();
    let u = model::hover_shares(&team, 3.0, Vector2::new(0.05, 0.0)).unwrap();
    assert!((u.sum() - 3.0 * 9.81).abs() < 1e-9);
    // COM moved forward: the front quadrants (1 and 4) carry more.
    assert!(u[0] > u[1] && u[3] > u[2]);
}

#[test]
fn fingerprint_ignores_formatting_and_non_design_fields() {
    let a = team::fingerprint::design_fingerprint(&square());
    let reformatted = common::SQUARE
        .replace("k_low = 7.0", "k_low = 3.0 # not a design input")
        .replace("mass_range = [2.0, 5.0]", "mass_range = [2, 5]")
        .replace("max_thrust = 15.0", "max_thrust = 14.0");
    let b =
        team::fingerprint::design_fingerprint(&Team::from_toml(&reformatted, "b").unwrap().team);
    assert_eq!(a, b);
    let changed = common::SQUARE.replace("tau = [0.4, 60.0, 0.6]", "tau = [0.4, 60.0, 0.61]");
    let c = team::fingerprint::design_fingerprint(&Team::from_toml(&changed, "c").unwrap().team);
    assert_ne!(a, c);
}

/// `flight.u0_split = "hover_trim"`: the initial u0s carry the u0 design mass with zero net
/// torque in the design model; the paper's equal split of the same weight does not on the
/// prototype's unbalanced layout (the -6.1 N m roll of docs/control.md).
#[test]
fn hover_trim_u0s_balance_the_design_model_and_the_equal_split_does_not() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/prototype.toml");
    let mut team = Team::load(path).unwrap().team;
    // the prototype flies the paper's equal split; hover trim is the option
    assert_eq!(team.config.flight.u0_split, team::U0Split::Equal);
    team.config.flight.u0_split = team::U0Split::HoverTrim;
    let com = Vector2::new(team.config.payload.com[0], team.config.payload.com[1]);
    let m = model::accel_map(&team, team.u0_design_mass(), com);
    let quadrant_sums = |u: &[f64], team: &Team| {
        let mut q = nalgebra::Vector4::zeros();
        for (r, u) in team.robots.iter().zip(u) {
            q[r.quadrant] += u;
        }
        q
    };
    let trim = team.initial_u0s();
    let a = m * quadrant_sums(&trim, &team);
    let g = team.config.flight.g;
    assert!(
        (a - nalgebra::Vector4::new(g, 0.0, 0.0, 0.0)).norm() < 1e-9,
        "{a}"
    );

    team.config.flight.u0_split = team::U0Split::Equal;
    let equal = team.initial_u0s();
    assert!(equal.iter().all(|&u| u == team.initial_u0()));
    let roll_torque = (m * quadrant_sums(&equal, &team))[1] * team.config.payload.inertia[0];
    assert!((roll_torque + 6.08).abs() < 0.05, "{roll_torque} N m");
}

/// `flight.u0_split = "capacity"`: the u0 design mass's weight, every robot at the same
/// fraction of its thrust range (the rectangle's 7, 12 and 15 N robots at 2.61, 4.48 and
/// 5.60 N for 3.5 kg).
#[test]
fn capacity_u0s_put_every_robot_at_one_fraction_of_its_range() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rectangle.toml");
    let mut team = Team::load(path).unwrap().team;
    team.config.flight.u0_split = team::U0Split::Capacity;
    let u0 = team.initial_u0s();
    let weight = team.u0_design_mass() * team.config.flight.g;
    assert!((u0.iter().sum::<f64>() - weight).abs() < 1e-9);
    let fraction = |k: usize| {
        let t = &team.robots[k].kind;
        (u0[k] - t.min_thrust) / (t.max_thrust - t.min_thrust)
    };
    let lambda = weight / (2.0 * 7.0 + 4.0 * 12.0 + 2.0 * 15.0);
    for k in 0..team.robots.len() {
        assert!((fraction(k) - lambda).abs() < 1e-12, "robot {k}");
    }
    assert!((u0[1] - 2.61).abs() < 0.005, "{u0:?}");
}
