//! The robustness campaign's bookkeeping: deterministic cases, shards that partition them,
//! CSV that round-trips, and one real flight.

use std::path::PathBuf;

use control::TeamGains;
use rfc::GainFile;
use scenario::ControllerKind;
use scenario::sweep::{self, Case, CaseResult, SweepSpec};
use team::Team;

fn l_shape() -> (PathBuf, Team) {
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/l_shape.toml"
    ));
    let team = Team::load(&path).unwrap().team;
    (path, team)
}

#[test]
fn cases_cover_the_envelope_and_shards_partition_them() {
    let (_, team) = l_shape();
    let spec = SweepSpec::default();
    let cases = sweep::cases(&team, &spec);
    // 2 controllers x 3 masses x (nominal + 4 COM vertices) x (no failure + 9 robots in
    // quadrants with more than one robot x 3 times): the single robot of Q4 may not fail.
    assert_eq!(cases.len(), 2 * 3 * 5 * (1 + 9 * 3));
    assert!(cases.iter().all(|c| c.robot != Some(10)));
    assert!(cases.iter().enumerate().all(|(k, c)| c.index == k));
    let mut seen: Vec<usize> = (0..7)
        .flat_map(|k| sweep::shard(cases.clone(), k, 7))
        .map(|c| c.index)
        .collect();
    seen.sort();
    assert_eq!(seen, (0..cases.len()).collect::<Vec<_>>());
}

#[test]
fn results_round_trip_through_csv_and_a_flight_is_real() {
    let (path, team) = l_shape();
    let g = GainFile::load(path.with_extension("gains.toml")).unwrap();
    let gains = TeamGains {
        f: g.f,
        g: g.g,
        phi_range: g.scale.phi_range,
    };
    let spec = SweepSpec {
        masses: 1,
        controllers: vec![ControllerKind::Vgassc],
        ..SweepSpec::default()
    };
    let case = sweep::cases(&team, &spec)
        .into_iter()
        .find(|c| c.robot == Some(3) && c.com == [0.0, 0.0])
        .unwrap();
    let result = sweep::run_case(&path, &team, &gains, &spec, &case).unwrap();
    assert!(result.survived, "{result:?}");
    assert!(
        result.worst_error_m > 0.0 && result.final_error_m < 0.3,
        "{result:?}"
    );
    let dir = std::env::temp_dir().join(format!("sweep-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("sweep.csv");
    sweep::write_csv(
        std::fs::File::create(&file).unwrap(),
        std::slice::from_ref(&result),
    )
    .unwrap();
    let back = sweep::read_csv(&file).unwrap();
    assert_eq!(back.len(), 1);
    assert_eq!(back[0].case, result.case);
    assert_eq!(back[0].survived, result.survived);
    assert!((back[0].worst_error_m - result.worst_error_m).abs() < 1e-6);
    let headroom = result.hover_headroom.unwrap();
    assert!(result.hover_feasible() && headroom < 1.0, "{result:?}");
    assert!((back[0].hover_headroom.unwrap() - headroom).abs() < 1e-6);
    assert!(result.quadrant_feasible(), "{result:?}");
    assert!((back[0].quadrant_headroom.unwrap() - result.quadrant_headroom.unwrap()).abs() < 1e-6);
    assert!(result.controller_feasible(), "{result:?}");
    assert!(
        (back[0].controller_headroom.unwrap() - result.controller_headroom.unwrap()).abs() < 1e-6
    );
    std::fs::write(&file, "index,controller\n1,x\n").unwrap();
    let err = sweep::read_csv(&file).unwrap_err().to_string();
    assert!(
        err.contains("sweep.csv:1") && err.contains("header"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// The table counts survival over the whole envelope and over the cases a static hover
/// exists for, and says for each failed cell whether any controller could have hovered it.
#[test]
fn the_table_separates_the_cases_no_controller_can_hover() {
    let result =
        |index: usize, survived: bool, hover_headroom: Option<f64>, quadrant: f64| CaseResult {
            case: Case {
                index,
                controller: ControllerKind::Vgassc,
                mass: 5.5,
                com: [0.05, 0.1],
                robot: Some(1),
                failure_time: 22.0,
            },
            survived,
            crash_time_s: (!survived).then_some(23.5),
            worst_error_m: 0.3,
            final_error_m: 0.01,
            hover_headroom,
            quadrant_headroom: Some(quadrant),
            controller_headroom: hover_headroom.map(|h| h - 0.1),
        };
    let table = sweep::table(&[
        result(0, true, Some(0.2), 0.1),
        result(1, false, Some(0.05), -0.2),
        result(2, false, Some(-0.4), -0.5),
        result(3, false, None, -1.0),
    ]);
    assert!(table.contains("1 of 4 flights survived (25 %)"), "{table}");
    assert!(
        table.contains("(2 of 4 flights; the rest no controller can hover): 1 survived (50.0 %)"),
        "{table}"
    );
    assert!(
        table.contains("(1 of 4 flights): 1 survived (100.0 %)"),
        "{table}"
    );
    assert!(
        table.contains(
            "crash at 23.5 s (static hover headroom 0.050, not on the quadrants; VG-ASSC's sharing -0.050)"
        ),
        "{table}"
    );
    assert!(
        table.contains("after the failure (1 of 4 flights): 1 survived (100.0 %)"),
        "{table}"
    );
    assert!(
        table.contains("(no static hover: 40 % over a thrust limit; VG-ASSC's sharing -0.500)"),
        "{table}"
    );
    assert!(
        table.contains("-> crash at 23.5 s (no static hover; no hover on VG-ASSC's sharing)"),
        "{table}"
    );
}

/// The controller's own sharing decides the rectangle's feasible cases: at 3.75 kg with the
/// COM at the centre a static hover exists with robot 1 or robot 2 failed, but only with
/// robot 2 failed is there one on VG-ASSC's sharing lines. That flight survives; with robot
/// 1 failed its partner (robot 2, 7 N) is at its maximum within 0.1 s and the team tips over.
#[test]
fn the_controllers_sharing_decides_which_feasible_case_survives() {
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/rectangle.toml"
    ));
    let team = Team::load(&path).unwrap().team;
    let g = GainFile::load(path.with_extension("gains.toml")).unwrap();
    let gains = TeamGains {
        f: g.f,
        g: g.g,
        phi_range: g.scale.phi_range,
    };
    let spec = SweepSpec {
        masses: 1,
        failure_times: vec![22.0],
        controllers: vec![ControllerKind::Vgassc],
        ..SweepSpec::default()
    };
    let fly = |robot: u32| {
        let case = sweep::cases(&team, &spec)
            .into_iter()
            .find(|c| c.robot == Some(robot) && c.com == [0.0, 0.0])
            .unwrap();
        assert_eq!(case.mass, 3.75);
        sweep::run_case(&path, &team, &gains, &spec, &case).unwrap()
    };
    let kept = fly(2);
    let lost = fly(1);
    assert!(
        kept.hover_feasible() && lost.hover_feasible(),
        "{kept:?} {lost:?}"
    );
    assert!(kept.controller_feasible(), "{kept:?}");
    assert_eq!(lost.controller_headroom, None, "{lost:?}");
    assert!(kept.survived, "{kept:?}");
    assert!(!lost.survived, "{lost:?}");
    let crash = lost.crash_time_s.unwrap() - 22.0;
    assert!((1.0..1.5).contains(&crash), "{crash}");
}
