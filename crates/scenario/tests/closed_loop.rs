//! The paper's simulations in one process, with the committed gain files and the real
//! plant: these are the claims of sec. 5 that must hold for the shipped teams.

use std::path::PathBuf;

use rfc::{DesignProblem, GainFile};
use scenario::{ControllerKind, Gains, RunOptions, ScenarioFile, run};
use team::Team;

fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../sitl/scenarios")).join(name)
}

fn load(name: &str) -> (ScenarioFile, Team, Gains) {
    let file = ScenarioFile::load(scenario_path(name)).unwrap();
    let team = Team::load(file.team_path()).unwrap().team;
    let gains = GainFile::load(file.gains_path()).unwrap();
    let report = rfc::verify(&DesignProblem::for_team(&team), &gains);
    assert!(report.first_violation().is_none(), "{report}");
    (
        file,
        team,
        Gains {
            f: gains.f,
            g: gains.g,
        },
    )
}

fn fly(
    file: &ScenarioFile,
    team: &Team,
    gains: &Gains,
    controller: ControllerKind,
) -> scenario::RunResult {
    let options = RunOptions {
        controller,
        ..RunOptions::default()
    };
    run(file, team, gains, &options, &mut |_| {}).unwrap()
}

#[test]
fn vgassc_survives_the_rectangle_fluctuation_and_reaches_the_target() {
    let (file, team, gains) = load("rectangle_fluctuation.toml");
    let s = fly(&file, &team, &gains, ControllerKind::Vgassc).summary;
    assert!(s.survived, "{s:?}");
    assert!(s.final_position_error_m.unwrap() < 0.3, "{s:?}");
}

#[test]
fn vgassc_survives_the_l_shape_fluctuation_and_reaches_the_target() {
    let (file, team, gains) = load("l_shape_fluctuation.toml");
    let s = fly(&file, &team, &gains, ControllerKind::Vgassc).summary;
    assert!(s.survived, "{s:?}");
    assert!(s.final_position_error_m.unwrap() < 0.3, "{s:?}");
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

/// The appendix's tuning rule: the PID baseline's rise times are within 10 % of VG-ASSC's
/// for every axis of both shapes (3.5 kg, COM at the centre), with the `[pid]` tuning of
/// the shipped configs.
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
            let (v, p) = (rise(ControllerKind::Vgassc), rise(ControllerKind::Pid));
            assert!(
                (p - v).abs() <= 0.1 * v,
                "{shape} {axis}: vgassc {v:.3} s, pid {p:.3} s"
            );
        }
    }
}

/// Sec. 5's central claim, as our runs reproduce it: through the 50 s mass/COM change
/// the PID baseline crashes while VG-ASSC keeps flying (docs/results.md has the numbers).
#[test]
fn the_pid_baseline_crashes_in_the_l_shape_fluctuation_where_vgassc_flies() {
    let (file, team, gains) = load("l_shape_fluctuation.toml");
    let pid = fly(&file, &team, &gains, ControllerKind::Pid).summary;
    assert!(!pid.survived, "{pid:?}");
    assert!(pid.crash_time_s.unwrap() > 50.0, "{pid:?}");
    let vgassc = fly(&file, &team, &gains, ControllerKind::Vgassc).summary;
    assert!(vgassc.survived, "{vgassc:?}");
}
