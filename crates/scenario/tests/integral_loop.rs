//! The integral loop of VG-ASSC (eqs. (assc), (sw_gain)) at the design's k_low rule, in the
//! committed teams:
//!
//! * the gain switch is integrated exactly within a tick, so the first updates after the u0
//!   latch (phi a rounding residue around 0) no longer depend on the residue's sign, and
//!   moving the latch time does not move the rectangle's 50 s step excursion;
//! * the sampling margin: the factor on the whole integral action (both gains) at which the
//!   loop stops settling, per shape (docs/control.md states it).

use std::path::PathBuf;

use control::TeamGains;
use scenario::{ControllerKind, RunOptions, ScenarioFile, run};
use team::Team;

fn fluctuation(shape: &str) -> (ScenarioFile, Team, TeamGains) {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../sitl/scenarios"))
        .join(format!("{shape}_fluctuation.toml"));
    let file = ScenarioFile::load(path).unwrap();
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

/// Max position error 50-60 s of the rectangle fluctuation with the u0 latch at `latch` s
/// and the switching gains `(k_low, k_high)` (the flight ends at the 60 s failure).
fn step_excursion(latch: f64, (k_low, k_high): (f64, f64)) -> f64 {
    let (mut file, mut team, gains) = fluctuation("rectangle");
    file.scenario.u0_latch_time = Some(latch);
    file.scenario.duration = 60.0;
    team.config.design.k_low = k_low;
    team.config.design.k_high = k_high;
    let options = RunOptions {
        controller: ControllerKind::Vgassc,
        ..RunOptions::default()
    };
    let s = run(&file, &team, &gains, &options, &mut |_| {})
        .unwrap()
        .summary;
    assert!(s.survived, "latch at {latch} s: {s:?}");
    s.max_position_error_after_fluctuation_m.unwrap()
}

/// Issue: moving the u0 latch time by +-0.5 s changes the rectangle's step excursion by less
/// than 10 %; here by less than 1 %, at the rule's gains and at the paper's simulation pair
/// (7, 49). An Euler step with K taken at the start of the tick (the order before) gives the
/// paper's pair 0.520 m at 17.5-17.9 s, 0.529 m at 18 s and 0.477 m at 18.3 s: which gain
/// the first updates took was decided by the sign of phi's rounding residue.
#[test]
fn the_step_excursion_does_not_depend_on_the_latch_time() {
    let (_, team, _) = fluctuation("rectangle");
    let rule = (team.config.design.k_low, team.config.design.k_high);
    for gains in [rule, (7.0, 49.0)] {
        let nominal = step_excursion(18.0, gains);
        for latch in [17.5, 17.7, 17.9, 18.1, 18.3, 18.5] {
            let moved = step_excursion(latch, gains);
            let change = (moved - nominal).abs() / nominal;
            eprintln!(
                "k = {gains:?}, latch {latch} s: {moved:.4} m against {nominal:.4} m at 18 s ({:.1} %)",
                100.0 * change
            );
            assert!(
                change < 0.01,
                "k = {gains:?}, latch at {latch} s: {moved:.4} m against {nominal:.4} m at 18 s"
            );
        }
    }
}

/// The fluctuation flight (90 s: the 50 s step, the 60 s failure) with both switching gains
/// multiplied by `factor` settles: it survives and ends within 1 mm of the target (at the
/// rule it ends within 1e-10 m; a limit cycle ends 0.3-1.5 m off).
fn settles(shape: &str, factor: f64) -> bool {
    let (file, mut team, gains) = fluctuation(shape);
    team.config.design.k_low *= factor;
    team.config.design.k_high *= factor;
    let options = RunOptions::default();
    let s = run(&file, &team, &gains, &options, &mut |_| {})
        .unwrap()
        .summary;
    s.survived && s.final_position_error_m.unwrap() < 1e-3
}

/// The smallest whole factor on the integral action at which the loop stops settling
/// (settling is not monotonic in the factor past it: the rectangle fails at 6x and settles
/// again at 6.6x, so no bisection).
fn sampling_margin(shape: &str) -> u32 {
    (1..=16)
        .find(|&k| !settles(shape, f64::from(k)))
        .unwrap_or_else(|| panic!("{shape} settles up to 16x"))
}

/// Issue: the sampling margin of the integral loop at the rule, per shape (docs/control.md):
/// the rectangle settles up to 5x the rule's integral action and not at 6x, the L-shape up
/// to 7x and not at 8x.
#[test]
fn the_integral_loop_keeps_a_sampling_margin_at_the_rule() {
    for (shape, margin) in [("rectangle", 6), ("l_shape", 8)] {
        let found = sampling_margin(shape);
        eprintln!(
            "{shape}: settles up to {}x the rule's integral action, not at {found}x",
            found - 1
        );
        assert_eq!(found, margin, "{shape}");
    }
}
