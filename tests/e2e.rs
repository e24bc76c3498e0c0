//! End to end over MAVLink: `scratchteam demo` starts the SITL shim and the daemon(s) as
//! real processes on 127.0.0.1, flies the paper's scenarios in lockstep as a ground station
//! (arm, u0 latch, reference, failure injection over MAVLink) and must reproduce what the
//! in-process runs show; with link faults from the shim, the daemon's failsafes must act
//! at their stated times.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("scratchteam-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

struct Demo {
    summary: serde_json::Value,
    gcs: serde_json::Value,
    wall_s: f64,
}

fn demo(scenario: &str, daemons: u8, out: &Path) -> Demo {
    demo_with(scenario, daemons, out, &[])
}

fn demo_with(scenario: &str, daemons: u8, out: &Path, extra: &[&str]) -> Demo {
    let started = Instant::now();
    let output = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(root())
        .args([
            "demo",
            "--scenario",
            &format!("sitl/scenarios/{scenario}"),
            "--daemons",
        ])
        .arg(daemons.to_string())
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let wall_s = started.elapsed().as_secs_f64();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "demo failed:\n{text}");
    let read = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(f)).unwrap()).unwrap()
    };
    Demo {
        summary: read("summary.json"),
        gcs: read("gcs.json"),
        wall_s,
    }
}

fn injection_accepted(gcs: &serde_json::Value) -> bool {
    gcs["actions"].as_array().unwrap().iter().any(|a| {
        a[1].as_str().unwrap().contains(" off")
            && a[2].as_str() == Some("ACCEPTED")
            && a[0].as_f64().unwrap() >= 60.0
    })
}

/// The scenario over a floor ends with the ground station's landing: the land command was
/// ACCEPTED, the daemon's report has the landing (not a failsafe), the team is on the floor
/// and survived. Returns the time series' header and its row just before the landing (the
/// scripted flight's end; `final_position_error_m` is measured on the floor).
fn landed_after_tracking(d: &Demo, out: &Path) -> (Vec<String>, Vec<f64>) {
    let land = d.gcs["actions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a[1] == "land daemon 0")
        .unwrap_or_else(|| panic!("no landing: {}", d.gcs));
    assert_eq!(land[2], "ACCEPTED", "{}", d.gcs);
    let t_land = land[0].as_f64().unwrap();
    assert_eq!(d.summary["survived"], true, "{}", d.summary);
    let report = read(&out.join("daemon0.json"));
    let ev: Vec<(String, String)> = events(&report)
        .into_iter()
        .map(|(r, a, _)| (r, a))
        .collect();
    assert!(
        ev.ends_with(&[
            ("land".into(), "descend".into()),
            ("land".into(), "landed".into())
        ]),
        "{ev:?}"
    );
    let csv = std::fs::read_to_string(out.join("sitl/timeseries.csv")).unwrap();
    let header: Vec<String> = csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let last = rows.last().unwrap();
    assert!(
        last[3].abs() < 0.05,
        "on the floor at the end: z {}",
        last[3]
    );
    let before = rows.iter().rev().find(|r| r[0] <= t_land).unwrap().clone();
    (header, before)
}

/// |p - p_ref| of a time-series row (t, x, y, z, roll, pitch, yaw, x_ref, y_ref, z_ref).
fn tracking_error(row: &[f64]) -> f64 {
    (0..3)
        .map(|k| (row[1 + k] - row[7 + k]).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn l_shape_fluctuation_over_mavlink_is_survived_tracked_and_landed() {
    let out = out_dir("l_shape");
    let d = demo("l_shape_fluctuation.toml", 1, &out);
    let s = &d.summary;
    assert_eq!(s["survived"], true, "{s}");
    let (header, before) = landed_after_tracking(&d, &out);
    let tracked = tracking_error(&before);
    assert!(tracked < 0.3, "error {tracked} m before the landing");
    assert!(injection_accepted(&d.gcs), "{}", d.gcs);
    // The failure took effect: robot 7's thrust is 0 after the injection (and before the
    // landing, which stops every motor).
    let col = header.iter().position(|h| h == "thrust_7").unwrap();
    assert_eq!(before[col], 0.0);
    // 90 s of flight in lockstep take less than real time.
    assert!(d.wall_s < 90.0, "took {:.1} s", d.wall_s);
    std::fs::remove_dir_all(out).ok();
}

#[test]
fn two_daemons_each_hosting_half_the_robots_fly_the_rectangle() {
    let out = out_dir("rectangle2");
    let d = demo("rectangle_fluctuation.toml", 2, &out);
    let s = &d.summary;
    assert_eq!(s["survived"], true, "{s}");
    assert!(s["final_position_error_m"].as_f64().unwrap() < 0.3, "{s}");
    assert!(injection_accepted(&d.gcs), "{}", d.gcs);
    std::fs::remove_dir_all(out).ok();
}

#[test]
fn signed_demo_flies_the_l_shape_to_survival() {
    let out = out_dir("l_shape_signed");
    let keys = out_dir("l_shape_key");
    std::fs::create_dir_all(&keys).unwrap();
    let key = keys.join("signing.key");
    std::fs::write(
        &key,
        "7f3a9c0e5b2d4f6189a7c3e1d5b9f20468ace13579bdf02468ace13579bdf024\n",
    )
    .unwrap();
    let d = demo_with(
        "l_shape_fluctuation.toml",
        1,
        &out,
        &["--signing-key", key.to_str().unwrap()],
    );
    let s = &d.summary;
    assert_eq!(s["survived"], true, "{s}");
    let tracked = tracking_error(&landed_after_tracking(&d, &out).1);
    assert!(tracked < 0.3, "error {tracked} m before the landing");
    assert!(injection_accepted(&d.gcs), "{}", d.gcs);
    // Every command went through signed: nothing was refused.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("daemon0.json")).unwrap()).unwrap();
    for field in [
        "rejected_unsigned",
        "rejected_bad_signature",
        "rejected_replay",
        "rejected_system",
    ] {
        assert_eq!(report[field], 0, "{field}: {report}");
    }
    let log = std::fs::read_to_string(out.join("daemon0.log")).unwrap();
    assert!(log.contains("MAVLink signing on"), "{log}");
    assert!(!log.contains("7f3a9c0e"), "the key never reaches the log");
    std::fs::remove_dir_all(out).ok();
    std::fs::remove_dir_all(keys).ok();
}

// Failsafes (docs/safety.md): the L-shape hovering at 2 m over a floor, with a mocap
// drop-out from the shim (sitl/faults/), must fly through a gap shorter than the daemon's
// hold and end a longer one in a controlled descent and landing, within the stated time.

fn read(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Fly the mocap-gap scenario with `faults`; the shim's summary, the daemon's report and
/// the last row of the time series (t, x, y, z).
fn fly_gap(faults: &str, out: &Path) -> (serde_json::Value, serde_json::Value, Vec<f64>) {
    // The failsafe's own descent is the subject: no landing by the ground station.
    let d = demo_with(
        "l_shape_mocap_gap.toml",
        1,
        out,
        &["--faults", faults, "--no-land"],
    );
    let csv = std::fs::read_to_string(out.join("sitl/timeseries.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .take(4)
        .map(|v| v.parse().unwrap())
        .collect();
    (d.summary, read(&out.join("daemon0.json")), last)
}

fn events(report: &serde_json::Value) -> Vec<(String, String, f64)> {
    report["failsafe_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["rule"].as_str().unwrap().to_owned(),
                e["action"].as_str().unwrap().to_owned(),
                e["time_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_one_second_mocap_gap_ends_in_a_controlled_descent_and_landing() {
    let out = out_dir("mocap_gap_1s");
    let (summary, report, last) = fly_gap("sitl/faults/mocap_gap_1s.toml", &out);
    let ev = events(&report);
    eprintln!("{ev:?}");
    // The gap starts at 20 s; the pose is stale once older than max_input_age (0.1 s) ...
    let hold = ev
        .iter()
        .find(|e| e.0 == "mocap_stale" && e.1 == "hold")
        .unwrap_or_else(|| panic!("no hold: {ev:?}"));
    assert!((hold.2 - 20.1).abs() <= 0.011, "hold at {}", hold.2);
    // ... and mocap_hold (0.5 s) later the descent starts: 20.6 s, to a control period.
    let descend = ev
        .iter()
        .find(|e| e.1 == "descend")
        .unwrap_or_else(|| panic!("no descent: {ev:?}"));
    assert_eq!(descend.0, "mocap_stale");
    assert!(
        (descend.2 - 20.6).abs() <= 0.011,
        "descent at {}",
        descend.2
    );
    // Down from 2 m at 0.4 m/s: the reference reaches the floor at 25.6 s; the team
    // follows with its lag (a rise time of about 3 s) and must stay still 0.3 s.
    let landed = ev
        .iter()
        .find(|e| e.1 == "landed")
        .unwrap_or_else(|| panic!("no landing: {ev:?}"));
    assert!((25.6..29.0).contains(&landed.2), "landed at {} s", landed.2);
    assert_eq!(summary["survived"], true, "{summary}");
    assert!(last[3].abs() < 0.02, "z at the end {}", last[3]);
    assert!(
        last[1].hypot(last[2]) < 0.5,
        "landed {:.2} m from the hover point",
        last[1].hypot(last[2])
    );
    let sitl = read(&out.join("sitl/sitl_report.json"));
    let disarmed = sitl["disarmed_at_s"].as_f64().unwrap();
    assert!((landed.2..landed.2 + 0.1).contains(&disarmed), "{sitl}");
    std::fs::remove_dir_all(out).ok();
}

#[test]
fn a_mocap_gap_shorter_than_the_hold_is_flown_through() {
    let out = out_dir("mocap_gap_0.3s");
    let (summary, report, last) = fly_gap("sitl/faults/mocap_gap_0.3s.toml", &out);
    let ev = events(&report);
    eprintln!("{ev:?}");
    let actions: Vec<(&str, &str)> = ev.iter().map(|e| (e.0.as_str(), e.1.as_str())).collect();
    assert_eq!(
        actions,
        [("mocap_stale", "hold"), ("mocap_stale", "recovered")]
    );
    assert_eq!(summary["survived"], true, "{summary}");
    assert!((last[3] - 2.0).abs() < 0.05, "z at the end {}", last[3]);
    assert!(report["fallback_ticks"].as_u64().unwrap() >= 40, "{report}");
    std::fs::remove_dir_all(out).ok();
}

#[test]
fn every_pose_gone_for_a_second_is_held_then_cut() {
    let out = out_dir("pose_gap_1s");
    let (summary, report, _) = fly_gap("sitl/faults/pose_gap_1s.toml", &out);
    let ev = events(&report);
    eprintln!("{ev:?}");
    // Mocap and PX4's estimate stale from 20.1 s; the last error is held for pose_hold
    // (0.5 s); then the motors stop: nothing to descend on.
    let cut = ev
        .iter()
        .find(|e| e.1 == "cut")
        .unwrap_or_else(|| panic!("no cut: {ev:?}"));
    assert_eq!(cut.0, "pose_lost");
    assert!((cut.2 - 20.6).abs() <= 0.011, "cut at {}", cut.2);
    assert!(!ev.iter().any(|e| e.1 == "descend"), "{ev:?}");
    let sitl = read(&out.join("sitl/sitl_report.json"));
    let disarmed = sitl["disarmed_at_s"].as_f64().unwrap();
    assert!((cut.2..cut.2 + 0.1).contains(&disarmed), "{sitl}");
    // From 2 m with the motors off the payload hits the floor hard (the plant says so).
    assert_eq!(summary["survived"], false, "{summary}");
    std::fs::remove_dir_all(out).ok();
}
