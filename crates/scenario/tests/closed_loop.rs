//! The paper's simulations in one process, with the committed gain files and the real
//! plant: these are the claims of sec. 5 that must hold for the shipped teams.

use std::path::PathBuf;

use control::TeamGains;
use scenario::{ControllerKind, RunOptions, ScenarioFile, run};
use team::Team;

fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../sitl/scenarios")).join(name)
}

fn load(name: &str) -> (ScenarioFile, Team, TeamGains) {
    let file = ScenarioFile::load(scenario_path(name)).unwrap();
    let team = Team::load(file.team_path()).unwrap().team;
    let g = rfc::load_certified(&team, &file.gains_path())
        .unwrap()
        .gains;
    let gains = TeamGains {
        f: g.f,
        g: g.g,
        phi_range: g.scale.phi_range,
    };
    (file, team, gains)
}

fn fly(
    file: &ScenarioFile,
    team: &Team,
    gains: &TeamGains,
    controller: ControllerKind,
) -> scenario::RunResult {
    let options = RunOptions {
        controller,
        ..RunOptions::default()
    };
    run(file, team, gains, &options, &mut |_| {}).unwrap()
}

/// Issue "fly well": through the 50 s mass/COM step the excursion stays under 1 m, after the
/// 60 s failure under 0.5 m, and the team ends on the target.
fn flies_the_fluctuation_well(name: &str) -> scenario::Summary {
    let (file, team, gains) = load(name);
    let s = fly(&file, &team, &gains, ControllerKind::Vgassc).summary;
    assert!(s.survived, "{s:?}");
    assert!(
        s.max_position_error_after_fluctuation_m.unwrap() < 1.0,
        "{s:?}"
    );
    assert!(s.max_position_error_after_failure_m.unwrap() < 0.5, "{s:?}");
    assert!(s.final_position_error_m.unwrap() < 0.05, "{s:?}");
    s
}

#[test]
fn vgassc_flies_the_rectangle_fluctuation_within_a_metre() {
    flies_the_fluctuation_well("rectangle_fluctuation.toml");
}

#[test]
fn vgassc_flies_the_l_shape_fluctuation_within_a_metre() {
    flies_the_fluctuation_well("l_shape_fluctuation.toml");
}

/// Table table:f: every VG-ASSC rise time within 30 % of the paper's, no overshoot past 5 %.
#[test]
fn vgassc_rise_times_are_within_thirty_percent_of_the_papers() {
    let paper = [
        ("rectangle", [2.85, 2.96, 2.27, 2.18]),
        ("l_shape", [2.56, 2.64, 2.18, 2.17]),
    ];
    for (shape, times) in paper {
        for (axis, t_paper) in ["x", "y", "z", "psi"].into_iter().zip(times) {
            let (file, team, gains) = load(&format!("{shape}_step_{axis}.toml"));
            let s = fly(&file, &team, &gains, ControllerKind::Vgassc).summary;
            let r = s.rise_time_s.clone().unwrap();
            let t = [r.x, r.y, r.z, r.psi].into_iter().flatten().next().unwrap();
            assert!(
                (t - t_paper).abs() <= 0.3 * t_paper,
                "{shape} {axis}: {t:.3} s vs the paper's {t_paper} s"
            );
            assert!(s.overshoot.unwrap() <= 0.05, "{shape} {axis}: {s:?}");
        }
    }
}

fn horizontal(s: &scenario::Sample) -> f64 {
    ((s.position[0] - s.reference[0]).powi(2) + (s.position[1] - s.reference[1]).powi(2)).sqrt()
}

/// Sec. 6: take-off from the floor, the goal 3 m away with the COM shift, a failure, and the
/// landing on the 0.5 m platform near the goal, with the paper's equal u0 split (the
/// committed config): within 0.1 m of the goal.
#[test]
fn the_prototype_takes_off_and_lands_on_the_platform_near_the_goal() {
    let (file, team, gains) = load("prototype_flight.toml");
    assert_eq!(team.config.flight.u0_split, team::U0Split::Equal);
    let r = fly(&file, &team, &gains, ControllerKind::Vgassc);
    assert!(r.summary.survived, "{:?}", r.summary);
    let last = r.samples.last().unwrap();
    assert!((last.position[2] - 0.5).abs() < 0.01, "{last:?}");
    assert!(horizontal(last) < 0.1, "{last:?}");
}

/// The hover-trim option (`flight.u0_split = "hover_trim"`) removes the equal split's roll
/// torque at take-off: the drift before the 50 s move stays under 0.1 m.
#[test]
fn the_prototype_takes_off_without_drift_from_the_hover_trim() {
    let (mut file, mut team, gains) = load("prototype_flight.toml");
    team.config.flight.u0_split = team::U0Split::HoverTrim;
    file.scenario.duration = 50.0;
    let r = fly(&file, &team, &gains, ControllerKind::Vgassc);
    assert!(r.summary.survived, "{:?}", r.summary);
    let take_off = r
        .samples
        .iter()
        .filter(|s| s.t < 50.0)
        .map(horizontal)
        .fold(0.0, f64::max);
    assert!(take_off < 0.1, "take-off drift {take_off} m");
}

#[test]
fn hover_with_the_exact_u0_is_an_equilibrium() {
    // The rectangle's quadrants are symmetric about the COM: with the actual mass equal
    // to the u0 design mass every robot's initial u0 is its exact hover thrust.
    let (mut file, team, gains) = load("rectangle_step_x.toml");
    file.scenario.duration = 10.0;
    file.scenario.u0_latch_time = None;
    file.scenario.references.truncate(1);
    file.scenario.step = None;
    file.scenario.initial.mass = team.config.flight.u0_design_mass.unwrap();
    let r = fly(&file, &team, &gains, ControllerKind::Vgassc);
    let last = r.samples.last().unwrap();
    for k in 0..3 {
        assert!(
            (last.position[k] - last.reference[k]).abs() < 1e-6,
            "{last:?}"
        );
    }
    for (phi, u) in last.phi.iter().zip(&last.thrust) {
        assert!(
            phi.abs() < 1e-6 && (u - team.initial_u0()).abs() < 1e-6,
            "{last:?}"
        );
    }
}

#[test]
fn step_rise_times_follow_the_ten_to_ninety_rule() {
    let (file, team, gains) = load("rectangle_step_z.toml");
    let r = fly(&file, &team, &gains, ControllerKind::Vgassc);
    let rise = r
        .summary
        .rise_time_s
        .clone()
        .unwrap()
        .z
        .expect("reaches 90 %");
    // Recompute by hand from the samples: 10 % = 1.2 m, 90 % = 2.8 m after the step at 20 s.
    let after: Vec<_> = r.samples.iter().filter(|s| s.t >= 20.0).collect();
    let t10 = after.iter().find(|s| s.position[2] >= 1.2).unwrap().t;
    let t90 = after.iter().find(|s| s.position[2] >= 2.8).unwrap().t;
    assert!(
        (rise - (t90 - t10)).abs() <= 0.011,
        "{rise} vs {}",
        t90 - t10
    );
    assert!(rise > 0.5 && rise < 10.0, "{rise}");
}

/// The appendix's tuning rule: the PID baseline tuned to VG-ASSC (`--pid-tuning vgassc`) has
/// rise times within 10 % of VG-ASSC's for every axis of both shapes (3.5 kg, COM at the
/// centre), with the `[pid] bandwidth` of the shipped configs.
#[test]
fn pid_rise_times_are_within_ten_percent_of_vgassc() {
    for shape in ["rectangle", "l_shape"] {
        for axis in ["x", "y", "z", "psi"] {
            let (file, team, gains) = load(&format!("{shape}_step_{axis}.toml"));
            let rise = |c| {
                let r = fly(&file, &team, &gains, c).summary.rise_time_s.unwrap();
                [r.x, r.y, r.z, r.psi]
                    .into_iter()
                    .flatten()
                    .next()
                    .expect("reaches 90 %")
            };
            let (v, p) = (
                rise(ControllerKind::Vgassc),
                rise(ControllerKind::PidVgassc),
            );
            assert!(
                (p - v).abs() <= 0.1 * v,
                "{shape} {axis}: vgassc {v:.3} s, pid {p:.3} s"
            );
        }
    }
}

/// The committed PID baseline (4x cascade) flies both fluctuations; the same rule with a 3x
/// cascade (the bandwidths that rule gives, pitch-rate kp = 27 w_x = 10.9 1/s) loses the
/// rectangle at the COM step by tilt, and no robot is saturated while the pitch passes 45 deg:
/// the pitch-rate loop, not the thrust range, is what falls short of the 1.18 N m COM torque.
#[test]
fn the_pid_baseline_needs_its_fast_rate_loops_for_the_com_step() {
    for name in ["rectangle_fluctuation.toml", "l_shape_fluctuation.toml"] {
        let (file, team, gains) = load(name);
        let s = fly(&file, &team, &gains, ControllerKind::PidVgassc).summary;
        assert!(s.survived, "{name}: {s:?}");
    }
    let (file, mut team, gains) = load("rectangle_fluctuation.toml");
    let pid = team.config.pid.as_mut().unwrap();
    pid.separation = 3.0;
    pid.bandwidth = [0.4053, 0.4451, 0.7702, 0.7455];
    let r = fly(&file, &team, &gains, ControllerKind::PidVgassc);
    assert!(!r.summary.survived, "{:?}", r.summary);
    assert_eq!(r.summary.crash_reason.as_deref(), Some("Tilt"));
    assert!((50.0..50.5).contains(&r.summary.crash_time_s.unwrap()));
    let saturated = |s: &scenario::Sample| {
        s.thrust
            .iter()
            .zip(&team.robots)
            .any(|(u, rb)| *u <= rb.kind.min_thrust + 1e-9 || *u >= rb.kind.max_thrust - 1e-9)
    };
    for s in r.samples.iter().filter(|s| s.t >= 50.0) {
        if s.euler[1].abs() < 45f64.to_radians() {
            assert!(!saturated(s), "saturated at {} s: {:?}", s.t, s.thrust);
        }
    }
}

/// The paper's comparison (`--controller pid`, `[pid] paper_bandwidth`): the PID tuned by the
/// appendix's rule to the paper's own PID rise times (Table table:f) is within 10 % of them
/// on every axis of both shapes.
#[test]
fn the_paper_tuned_pid_has_the_papers_pid_rise_times() {
    let paper_pid = [
        ("rectangle", [2.76, 2.99, 2.13, 2.21]),
        ("l_shape", [2.55, 2.73, 2.06, 2.11]),
    ];
    for (shape, times) in paper_pid {
        for (axis, t_paper) in ["x", "y", "z", "psi"].into_iter().zip(times) {
            let (file, team, gains) = load(&format!("{shape}_step_{axis}.toml"));
            let s = fly(&file, &team, &gains, ControllerKind::Pid).summary;
            let r = s.rise_time_s.clone().unwrap();
            let t = [r.x, r.y, r.z, r.psi].into_iter().flatten().next().unwrap();
            assert!(
                (t - t_paper).abs() <= 0.1 * t_paper,
                "{shape} {axis}: {t:.3} s vs the paper's PID {t_paper} s"
            );
            assert!(s.overshoot.unwrap() <= 0.05, "{shape} {axis}: {s:?}");
        }
    }
}

/// Sec. 5's claim against the paper's comparison: through the 50 s mass/COM step VG-ASSC's
/// excursion is below the paper-tuned PID's on both shapes, and under 0.3 m.
#[test]
fn vgassc_fluctuates_less_than_the_paper_tuned_pid() {
    for name in ["rectangle_fluctuation.toml", "l_shape_fluctuation.toml"] {
        let (file, team, gains) = load(name);
        let v = fly(&file, &team, &gains, ControllerKind::Vgassc).summary;
        let p = fly(&file, &team, &gains, ControllerKind::Pid).summary;
        let (ev, ep) = (
            v.max_position_error_after_fluctuation_m.unwrap(),
            p.max_position_error_after_fluctuation_m.unwrap(),
        );
        assert!(
            v.survived && ev < 0.3 && ev < ep,
            "{name}: vgassc {ev} m, pid {ep} m"
        );
    }
}
