//! Static hover: can the working robots hold the payload still at a given mass and COM
//! with every thrust inside its robot's limits? The paper assumes so for every case its
//! design covers ("U_r is assumed to exist such that the thrust constraints are
//! satisfied", sec. 4.1.2); this module checks the assumption on the real layout, robot by
//! robot, where `team::margins` checks it on the design model's four quadrants.
//!
//! Zero acceleration of the plant of `crates/sim` (eq. (dy), level attitude) is linear in
//! the thrusts u_j of the working robots:
//!
//! ```text
//! sum_j u_j = m g,   sum_j (y_j - c_y) u_j = 0,   sum_j (x_j - c_x) u_j = 0,
//! sum_j d_j c_q,j u_j = 0,                        U_n,j <= u_j <= U_p,j
//! ```
//!
//! Among the hovers it picks the one with the largest common *headroom* s: every robot at
//! most (1 - s) of its maximum thrust. s >= 0 means the hover exists; s < 0 is by how much
//! the strongest-loaded robot would have to exceed its maximum (no controller can hover
//! that case).

use microlp::{ComparisonOp, OptimizationDirection, Problem};
use nalgebra::Vector2;
use team::Team;

/// The hover with the largest headroom.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticHover {
    /// The largest s such that every working robot hovers at <= (1 - s) U_p.
    pub headroom: f64,
    /// Thrust per robot of the team [N], in the team's order (0 for the failed robot).
    pub thrust: Vec<f64>,
}

impl StaticHover {
    /// The thrust limits hold (headroom not negative).
    pub fn feasible(&self) -> bool {
        self.headroom >= 0.0
    }
}

/// The static hover of `team` at `mass` [kg] and COM `com` (x, y) [m] with robot `failed`
/// (an id) off. `None` when no hover exists even without upper thrust limits (a torque
/// that only a robot pulling below its minimum could hold, or an unknown failed id).
pub fn static_hover(
    team: &Team,
    mass: f64,
    com: [f64; 2],
    failed: Option<u32>,
) -> Option<StaticHover> {
    static_hover_without(team, mass, com, failed.as_slice())
}

/// [`static_hover`] with every robot of `failed` (ids) off.
pub fn static_hover_without(
    team: &Team,
    mass: f64,
    com: [f64; 2],
    failed: &[u32],
) -> Option<StaticHover> {
    if failed
        .iter()
        .any(|&id| team.robots.iter().all(|r| r.id != id))
    {
        return None;
    }
    let mut lp = Problem::new(OptimizationDirection::Maximize);
    let s = lp.add_var(1.0, (f64::NEG_INFINITY, f64::INFINITY));
    let working: Vec<_> = team
        .robots
        .iter()
        .enumerate()
        .filter(|(_, r)| !failed.contains(&r.id))
        .map(|(k, r)| (k, r, lp.add_var(0.0, (r.kind.min_thrust, f64::INFINITY))))
        .collect();
    let row = |f: &dyn Fn(&team::Robot) -> f64| -> Vec<_> {
        working.iter().map(|&(_, r, u)| (u, f(r))).collect()
    };
    let g = team.config.flight.g;
    lp.add_constraint(row(&|_| 1.0).as_slice(), ComparisonOp::Eq, mass * g);
    lp.add_constraint(
        row(&|r| r.position.y - com[1]).as_slice(),
        ComparisonOp::Eq,
        0.0,
    );
    lp.add_constraint(
        row(&|r| r.position.x - com[0]).as_slice(),
        ComparisonOp::Eq,
        0.0,
    );
    lp.add_constraint(
        row(&|r| r.direction * r.kind.c_q).as_slice(),
        ComparisonOp::Eq,
        0.0,
    );
    for &(_, r, u) in &working {
        // u_j + s U_p,j <= U_p,j
        let max = r.kind.max_thrust;
        lp.add_constraint([(u, 1.0), (s, max)], ComparisonOp::Le, max);
    }
    let solution = lp.solve().ok()?.into_solution().ok()?;
    let mut thrust = vec![0.0; team.robots.len()];
    for &(k, _, u) in &working {
        thrust[k] = solution.var_value(u);
    }
    Some(StaticHover {
        headroom: solution.var_value(s),
        thrust,
    })
}

/// The same question on the design model (sec. 4.1.1, the quadrants the controllers are
/// designed for): the quadrant thrusts that hover with each quadrant's thrust at its
/// representative point ([`team::model::hover_shares`]) against each quadrant's remaining
/// capacity, `min_i (1 - U_i / sum of its working robots' U_p)`. `None` when a share is
/// negative (a quadrant would have to pull) or the model is singular.
pub fn quadrant_headroom(
    team: &Team,
    mass: f64,
    com: [f64; 2],
    failed: Option<u32>,
) -> Option<f64> {
    let shares = team::model::hover_shares(team, mass, Vector2::new(com[0], com[1]))?;
    if shares.iter().any(|&u| u < 0.0) {
        return None;
    }
    let headroom = team
        .quadrants
        .iter()
        .zip(shares.iter())
        .map(|(q, &u)| {
            let capacity: f64 = q
                .robots
                .iter()
                .map(|&k| &team.robots[k])
                .filter(|r| Some(r.id) != failed)
                .map(|r| r.kind.max_thrust)
                .sum();
            1.0 - u / capacity
        })
        .fold(f64::INFINITY, f64::min);
    Some(headroom)
}

/// The hover the decentralized controller itself can settle in. At rest (`xi = 0`, so
/// `u_f = 0`, eq. (uf_dec)) robot j of quadrant i commands `u_j = u0_j + rho_j(phi_j)`
/// (eq. (assc)); every robot of a quadrant integrates the same `eta_i` from the same start,
/// so `phi_j = Psi_i` for all of them, and with `slope_j = (U_p,j - U_n,j) / phi_range`
/// (`control::from_team::rho_slope`):
///
/// ```text
/// u_j = clamp(u0_j + (U_p,j - U_n,j) Psi_i, U_n,j, U_p,j)      (Psi_i in units of phi_range)
/// ```
///
/// One free number per quadrant, four balance equations (those of [`static_hover`]): the
/// controller shares a quadrant's load along this line only, where the static hover may
/// share it in any way. The u0 latch keeps `u_s` continuous (docs/control.md), so it does
/// not move the line. `u0` are the initial u0s ([`Team::initial_u0s`], robots' order).
/// Returns the equilibrium with the largest headroom, `None` when none exists (the four
/// equations have no solution on the lines, e.g. a quadrant with every robot at a limit).
/// The headroom is defined as in [`static_hover`]. A transient that saturates a robot
/// shifts its phi against its partners' (anti-windup), so a flight can end elsewhere.
pub fn controller_hover(
    team: &Team,
    mass: f64,
    com: [f64; 2],
    failed: Option<u32>,
    u0: &[f64],
) -> Option<StaticHover> {
    let g = team.config.flight.g;
    let target = nalgebra::Vector4::new(mass * g, 0.0, 0.0, 0.0);
    let row = |r: &team::Robot| {
        nalgebra::Vector4::new(
            1.0,
            r.position.y - com[1],
            r.position.x - com[0],
            r.direction * r.kind.c_q,
        )
    };
    let working = |k: usize| Some(team.robots[k].id) != failed;
    // per quadrant, the intervals of Psi_i between the robots' limit break points, each as
    // (lo, hi); only those with at least one robot off its limits (else Psi_i is free)
    let intervals: Vec<Vec<(f64, f64)>> = team
        .quadrants
        .iter()
        .map(|q| {
            let mut breaks: Vec<f64> = q
                .robots
                .iter()
                .filter(|&&k| working(k))
                .flat_map(|&k| {
                    let r = &team.robots[k];
                    let s = r.kind.max_thrust - r.kind.min_thrust;
                    [
                        (r.kind.min_thrust - u0[k]) / s,
                        (r.kind.max_thrust - u0[k]) / s,
                    ]
                })
                .collect();
            breaks.sort_by(f64::total_cmp);
            let edges: Vec<f64> = std::iter::once(f64::NEG_INFINITY)
                .chain(breaks)
                .chain(std::iter::once(f64::INFINITY))
                .collect();
            edges
                .windows(2)
                .map(|w| (w[0], w[1]))
                .filter(|&(lo, hi)| {
                    hi > lo
                        && q.robots.iter().filter(|&&k| working(k)).any(|&k| {
                            let r = &team.robots[k];
                            let s = r.kind.max_thrust - r.kind.min_thrust;
                            (r.kind.min_thrust - u0[k]) / s < hi
                                && (r.kind.max_thrust - u0[k]) / s > lo
                        })
                })
                .collect()
        })
        .collect();
    let thrusts = |psi: &[f64; 4]| -> Vec<f64> {
        team.robots
            .iter()
            .enumerate()
            .map(|(k, r)| {
                if working(k) {
                    let s = r.kind.max_thrust - r.kind.min_thrust;
                    (u0[k] + s * psi[r.quadrant]).clamp(r.kind.min_thrust, r.kind.max_thrust)
                } else {
                    0.0
                }
            })
            .collect()
    };
    let mut best: Option<StaticHover> = None;
    let mut pick = [0usize; 4];
    loop {
        if intervals.iter().all(|v| !v.is_empty()) {
            let chosen: [(f64, f64); 4] = std::array::from_fn(|i| intervals[i][pick[i]]);
            // inside the chosen intervals each robot is either on its line or at a limit
            let mut jac = nalgebra::Matrix4::zeros();
            let mut rest = nalgebra::Vector4::zeros();
            for (k, r) in team.robots.iter().enumerate().filter(|&(k, _)| working(k)) {
                let (lo, hi) = chosen[r.quadrant];
                let s = r.kind.max_thrust - r.kind.min_thrust;
                let (t_min, t_max) = (
                    (r.kind.min_thrust - u0[k]) / s,
                    (r.kind.max_thrust - u0[k]) / s,
                );
                let a = row(r);
                if t_max <= lo {
                    rest += a * r.kind.max_thrust;
                } else if t_min >= hi {
                    rest += a * r.kind.min_thrust;
                } else {
                    rest += a * u0[k];
                    let mut col = jac.column_mut(r.quadrant);
                    col += a * s;
                }
            }
            if let Some(psi) = jac.lu().solve(&(target - rest)) {
                let tol = 1e-9;
                let inside = (0..4).all(|i| {
                    let (lo, hi) = chosen[i];
                    psi[i] >= lo - tol && psi[i] <= hi + tol
                });
                if inside {
                    let psi = [psi[0], psi[1], psi[2], psi[3]];
                    let thrust = thrusts(&psi);
                    let headroom = team
                        .robots
                        .iter()
                        .zip(&thrust)
                        .enumerate()
                        .filter(|&(k, _)| working(k))
                        .map(|(_, (r, u))| 1.0 - u / r.kind.max_thrust)
                        .fold(f64::INFINITY, f64::min);
                    if best.as_ref().is_none_or(|b| headroom > b.headroom) {
                        best = Some(StaticHover { headroom, thrust });
                    }
                }
            }
        }
        // next combination of intervals
        let mut i = 0;
        loop {
            if i == 4 {
                return best;
            }
            pick[i] += 1;
            if pick[i] < intervals[i].len() {
                break;
            }
            pick[i] = 0;
            i += 1;
        }
    }
}

/// A design polytope vertex (`team::model::vertices`) that some of its robot-level
/// realizations cannot hover.
#[derive(Debug, Clone, PartialEq)]
pub struct UnhoverableVertex {
    /// The vertex's label, e.g. `m=5.5 com=(0.050,0.100) b=(1/2,1,1,1)`.
    pub label: String,
    /// Each realization without a hover: the ids of its failed robots and its headroom
    /// (`None`: not even without upper limits).
    pub failing: Vec<(Vec<u32>, Option<f64>)>,
    /// How many robot-level realizations the vertex has.
    pub realizations: usize,
}

/// The design envelope checked robot by robot: every vertex of the design polytope at
/// every robot-level realization of its failure factors (b_i = 1/n_i: one robot of quadrant
/// i left, each in turn; b_i = 1: all working), with the static hover of [`static_hover`].
/// The design model assumes every vertex can hover (sec. 4.1.2); this lists those where it
/// cannot.
pub fn unhoverable_vertices(team: &Team) -> Vec<UnhoverableVertex> {
    team::model::vertices(team)
        .into_iter()
        .filter_map(|v| {
            // per quadrant, the possible sets of failed robot ids
            let choices: Vec<Vec<Vec<u32>>> = team
                .quadrants
                .iter()
                .zip(v.failure)
                .map(|(q, b)| {
                    let ids: Vec<u32> = q.robots.iter().map(|&k| team.robots[k].id).collect();
                    if b < 1.0 {
                        (0..ids.len())
                            .map(|keep| {
                                (ids.iter().enumerate())
                                    .filter(|&(k, _)| k != keep)
                                    .map(|(_, &id)| id)
                                    .collect()
                            })
                            .collect()
                    } else {
                        vec![Vec::new()]
                    }
                })
                .collect();
            let mut realizations = vec![Vec::new()];
            for quadrant in &choices {
                realizations = realizations
                    .iter()
                    .flat_map(|r: &Vec<u32>| {
                        quadrant.iter().map(move |c| [r.as_slice(), c].concat())
                    })
                    .collect();
            }
            let com = [v.com.x, v.com.y];
            let failing: Vec<(Vec<u32>, Option<f64>)> = realizations
                .iter()
                .filter_map(|failed| {
                    let h = static_hover_without(team, v.mass, com, failed).map(|h| h.headroom);
                    (!h.is_some_and(|h| h >= 0.0)).then(|| (failed.clone(), h))
                })
                .collect();
            let realizations = realizations.len();
            (!failing.is_empty()).then_some(UnhoverableVertex {
                label: v.label,
                failing,
                realizations,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn team(name: &str) -> Team {
        let path = format!("{}/../../config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        Team::load(path).unwrap().team
    }

    /// The hover found is one: forces and torques balance, every thrust in its limits,
    /// the failed robot at 0 N and the headroom attained by some robot.
    fn check(team: &Team, mass: f64, com: [f64; 2], failed: Option<u32>, h: &StaticHover) {
        let g = team.config.flight.g;
        let sum = |f: &dyn Fn(&team::Robot) -> f64| -> f64 {
            team.robots
                .iter()
                .zip(&h.thrust)
                .map(|(r, u)| f(r) * u)
                .sum()
        };
        assert!((sum(&|_| 1.0) - mass * g).abs() < 1e-6);
        assert!(sum(&|r| r.position.y - com[1]).abs() < 1e-6);
        assert!(sum(&|r| r.position.x - com[0]).abs() < 1e-6);
        assert!(sum(&|r| r.direction * r.kind.c_q).abs() < 1e-6);
        let mut tightest = f64::INFINITY;
        for (r, &u) in team.robots.iter().zip(&h.thrust) {
            if Some(r.id) == failed {
                assert_eq!(u, 0.0);
                continue;
            }
            assert!(u >= r.kind.min_thrust - 1e-7);
            assert!(u <= (1.0 - h.headroom) * r.kind.max_thrust + 1e-6);
            tightest = tightest.min(1.0 - u / r.kind.max_thrust);
        }
        assert!((tightest - h.headroom).abs() < 1e-6);
    }

    /// Headrooms as found by an independent solver (SciPy's HiGHS on the same program).
    #[test]
    fn headroom_matches_an_independent_solver() {
        // team, mass [kg], COM [m], failed robot, headroom
        type Case = (&'static str, f64, [f64; 2], Option<u32>, f64);
        let cases: [Case; 6] = [
            ("rectangle", 2.0, [0.0, 0.0], None, 0.747_536_764_705_882_4),
            ("rectangle", 5.5, [0.0, 0.0], None, 0.305_726_102_941_176_4),
            ("rectangle", 3.75, [-0.05, 0.1], Some(6), 0.080_312_5),
            (
                "rectangle",
                5.5,
                [0.05, 0.1],
                Some(1),
                -1.505_053_571_428_571,
            ),
            ("l_shape", 5.5, [0.05, 0.1], Some(1), 0.346),
            (
                "l_shape",
                3.75,
                [-0.05, 0.1],
                Some(6),
                0.002_169_117_647_058_6,
            ),
        ];
        for (name, mass, com, failed, expected) in cases {
            let t = team(name);
            let h = static_hover(&t, mass, com, failed).unwrap();
            check(&t, mass, com, failed, &h);
            assert!(
                (h.headroom - expected).abs() < 1e-6,
                "{name} {mass} kg {com:?} {failed:?}: {} vs {expected}",
                h.headroom
            );
            assert_eq!(h.feasible(), expected >= 0.0);
        }
    }

    #[test]
    fn headroom_shrinks_with_the_mass() {
        let t = team("l_shape");
        let mut last = f64::INFINITY;
        for k in 0..8 {
            let m = 2.0 + 0.5 * f64::from(k);
            let h = static_hover(&t, m, [0.05, -0.1], Some(7)).unwrap();
            check(&t, m, [0.05, -0.1], Some(7), &h);
            assert!(h.headroom < last, "{m} kg");
            last = h.headroom;
        }
    }

    /// The rectangle is symmetric about both axes: at the nominal COM every quadrant
    /// carries m g / 4, against B + A = 19 N in quadrant 1 (7 N once its B robot fails).
    #[test]
    fn quadrant_headroom_is_the_tightest_quadrant() {
        let t = team("rectangle");
        let share = 2.0 * t.config.flight.g / 4.0;
        let intact = quadrant_headroom(&t, 2.0, [0.0, 0.0], None).unwrap();
        assert!((intact - (1.0 - share / 19.0)).abs() < 1e-9, "{intact}");
        let failed = quadrant_headroom(&t, 2.0, [0.0, 0.0], Some(1)).unwrap();
        assert!((failed - (1.0 - share / 7.0)).abs() < 1e-9, "{failed}");
    }

    /// The rectangle at 2 kg with the nominal failure factors hovers; at 5.5 kg with quadrant
    /// 1 down to its A robot (7 N) it cannot: its quadrant share alone is more than 7 N.
    #[test]
    fn the_envelope_check_names_the_vertices_that_cannot_hover() {
        let t = team("rectangle");
        let bad = unhoverable_vertices(&t);
        assert!(
            !bad.iter()
                .any(|v| v.label.starts_with("m=2 ") && v.label.ends_with("b=(1,1,1,1)"))
        );
        let v = bad
            .iter()
            .find(|v| v.label == "m=5.5 com=(0.050,0.100) b=(1/2,1,1,1)")
            .expect("listed");
        assert_eq!(v.realizations, 2);
        // robot 1 (B) off leaves robot 2 (A, 7 N): the case of the independent solver above
        let (ids, h) = v.failing.iter().find(|(ids, _)| ids == &[1]).unwrap();
        assert_eq!(ids, &[1]);
        assert!((h.unwrap() + 1.505_053_571_428_571).abs() < 1e-6);
        for v in &bad {
            for (ids, h) in &v.failing {
                assert!(h.is_none_or(|h| h < 0.0), "{} {ids:?}", v.label);
            }
        }
    }

    /// The controller's hover balances like any hover and lies on the rho lines: inside a
    /// quadrant every robot off its limits has moved the same fraction of its range from
    /// its u0.
    #[test]
    fn the_controllers_hover_lies_on_its_sharing_lines() {
        for name in ["rectangle", "l_shape"] {
            let t = team(name);
            let u0 = t.initial_u0s();
            for (mass, com, failed) in [
                (2.0, [0.0, 0.0], None),
                (3.75, [0.05, 0.1], Some(6)),
                (5.5, [-0.05, -0.1], Some(2)),
            ] {
                let h = controller_hover(&t, mass, com, failed, &u0).unwrap();
                check(&t, mass, com, failed, &h);
                for q in &t.quadrants {
                    let psi: Vec<f64> = (q.robots.iter())
                        .filter(|&&k| Some(t.robots[k].id) != failed)
                        .map(|&k| (k, &t.robots[k]))
                        .filter(|&(k, r)| {
                            h.thrust[k] > r.kind.min_thrust && h.thrust[k] < r.kind.max_thrust
                        })
                        .map(|(k, r)| {
                            (h.thrust[k] - u0[k]) / (r.kind.max_thrust - r.kind.min_thrust)
                        })
                        .collect();
                    assert!(
                        psi.iter().all(|p| (p - psi[0]).abs() < 1e-9),
                        "{name} {mass} {com:?} {failed:?}: {psi:?}"
                    );
                }
                let any = static_hover(&t, mass, com, failed).unwrap();
                assert!(h.headroom <= any.headroom + 1e-9);
            }
        }
    }

    /// The rectangle at 3.75 kg, COM at the centre, robot 1 (B) failed: robot by robot a hover
    /// exists (headroom 0.148: the inner robots 5 and 7 carry their side, 6 and 8 idle), but
    /// not on the controller's lines, where both robots of a quadrant rise together.
    #[test]
    fn a_hover_that_needs_unequal_sharing_is_not_the_controllers() {
        let t = team("rectangle");
        let any = static_hover(&t, 3.75, [0.0, 0.0], Some(1)).unwrap();
        assert!((any.headroom - 0.148).abs() < 1e-3, "{}", any.headroom);
        assert_eq!(
            controller_hover(&t, 3.75, [0.0, 0.0], Some(1), &t.initial_u0s()),
            None
        );
    }

    #[test]
    fn an_unknown_robot_has_no_hover() {
        assert_eq!(
            static_hover(&team("rectangle"), 3.0, [0.0, 0.0], Some(99)),
            None
        );
    }
}
