//! The one-screen summary `scratchteam check` prints.

use std::fmt::Write;

use crate::{Team, margins, model};

pub fn summary(team: &Team) -> String {
    let c = &team.config;
    let d = &c.design;
    let mut s = String::new();
    let m = margins::thrust_margins(team);
    let n = team.counts();
    let vertices = model::vertices(team).len();
    let _ = writeln!(
        s,
        "team `{}`: {} robots, n = ({}, {}, {}, {}), mass range [{}, {}] kg, {} COM vertices",
        c.name,
        team.robots.len(),
        n[0],
        n[1],
        n[2],
        n[3],
        d.mass_range[0],
        d.mass_range[1],
        d.com_range.len()
    );
    let _ = writeln!(
        s,
        "  quadrant  d   rep. point [m]     robots (id:type)              capacity  share@m2  margin  after worst failure"
    );
    for (i, q) in team.quadrants.iter().enumerate() {
        let robots: Vec<String> = q
            .robots
            .iter()
            .map(|&k| format!("{}:{}", team.robots[k].id, team.robots[k].kind.name))
            .collect();
        let qm = &m.quadrants[i];
        let _ = writeln!(
            s,
            "  Q{}       {:+}  ({:+.3}, {:+.3})   {:<28}  {:6.1} N  {:6.1} N  {:+5.0} %  {:6.1} N ({:+.0} %)",
            i + 1,
            q.direction,
            q.representative.x,
            q.representative.y,
            robots.join(" "),
            qm.capacity,
            qm.hover_share,
            100.0 * qm.margin(),
            qm.capacity_after_failure,
            100.0 * qm.margin_after_failure()
        );
    }
    let _ = writeln!(
        s,
        "  total thrust {:.1} N vs weight at m2 {:.1} N: margin {:+.0} %",
        m.capacity,
        m.weight,
        100.0 * m.margin()
    );
    let _ = writeln!(
        s,
        "  polytope: {vertices} vertices; pole region tau = {:?}; initial u0 = {:.3} N per robot",
        d.tau,
        team.initial_u0()
    );
    let f = &team.config.failsafe;
    let _ = writeln!(
        s,
        "  failsafe: mocap stale {:.2} s + {:.2} s -> {}; no pose {:.2} s + {:.2} s -> cut; ground station {:.1} s -> {}; lost quadrant -> {}; tilt > {:.0} deg -> cut; PX4 {:.1} s -> cut; descent {:.2} m/s to z {:.2} m",
        f.max_input_age,
        f.mocap_hold,
        f.mocap_action.name(),
        f.max_input_age,
        f.pose_hold,
        f.gcs_timeout,
        f.gcs_action.name(),
        f.quadrant_action.name(),
        f.max_tilt_deg,
        f.px4_timeout,
        f.descent_rate,
        f.ground_z
    );
    s
}
