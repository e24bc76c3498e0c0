//! The robots of the committed rectangle and L-shape teams admit one grouping into the
//! design model's four quadrants (sec. 4.1.1): every other partition of their robots into
//! four groups is refused by the config validation (mixed rotation directions, a robot
//! farther than `design.robot_offset_tolerance` from its group's representative point, or
//! a singular `[1^T/m; B_Phi]`). docs/robustness.md relies on this when it says that a
//! different grouping cannot keep the sweep's lost cases.

use team::Team;

/// The config text with robot k (in file order) put into quadrant `groups[k] + 1`.
fn regrouped(text: &str, groups: &[usize]) -> String {
    let mut k = 0;
    text.lines()
        .map(|line| {
            if line.starts_with("quadrant = ") {
                let out = format!("quadrant = {}", groups[k] + 1);
                k += 1;
                out
            } else {
                line.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every partition of `n` robots into exactly four groups, as restricted growth strings
/// (robot 0 in group 0, each robot in an existing group or the next new one).
fn partitions(n: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut current = vec![0; n];
    fn grow(k: usize, used: usize, current: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if k == current.len() {
            if used == 4 {
                out.push(current.clone());
            }
            return;
        }
        for g in 0..(used + 1).min(4) {
            current[k] = g;
            grow(k + 1, used.max(g + 1), current, out);
        }
    }
    grow(1, 1, &mut current, &mut out);
    out
}

fn permutations() -> Vec<[usize; 4]> {
    let mut out = Vec::new();
    for a in 0..4 {
        for b in 0..4 {
            for c in 0..4 {
                for d in 0..4 {
                    let p = [a, b, c, d];
                    if (0..4).all(|i| p.contains(&i)) {
                        out.push(p);
                    }
                }
            }
        }
    }
    out
}

fn valid_groupings(name: &str) -> Vec<Vec<usize>> {
    let path = format!("{}/../../config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let team = Team::load(&path).unwrap().team;
    let directions: Vec<f64> = team.robots.iter().map(|r| r.direction).collect();
    partitions(team.robots.len())
        .into_iter()
        // a group of mixed rotation directions is refused by the same validation; skipping
        // those here only saves time
        .filter(|p| {
            (0..team.robots.len())
                .all(|k| (0..k).all(|j| p[j] != p[k] || directions[j] == directions[k]))
        })
        .filter(|p| {
            permutations().iter().any(|perm| {
                let labels: Vec<usize> = p.iter().map(|&g| perm[g]).collect();
                Team::from_toml(&regrouped(&text, &labels), "regrouped.toml").is_ok()
            })
        })
        .collect()
}

#[test]
fn the_quadrants_are_the_only_grouping_the_design_model_accepts() {
    assert_eq!(partitions(5).len(), 10); // Stirling number S(5, 4)
    assert_eq!(partitions(8).len(), 1701); // S(8, 4)
    for name in ["rectangle", "l_shape"] {
        let path = format!("{}/../../config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        let team = Team::load(&path).unwrap().team;
        let first_of = |q: usize| team.robots.iter().position(|r| r.quadrant == q).unwrap();
        // the committed grouping as a restricted growth string
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by_key(|&q| first_of(q));
        let committed: Vec<usize> = (team.robots.iter())
            .map(|r| order.iter().position(|&q| q == r.quadrant).unwrap())
            .collect();
        assert_eq!(valid_groupings(name), vec![committed], "{name}");
    }
}
