//! Failsafes end to end (docs/safety.md): `scratchteam demo` starts the SITL shim with link
//! faults and the daemon as real processes on 127.0.0.1 and flies the L-shape hovering at
//! 2 m over a floor in lockstep; a mocap drop-out (sitl/faults/) must be flown through when
//! shorter than the daemon's hold and end in a controlled descent and landing, within the
//! stated time, when longer.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("scratchteam-fs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Fly the mocap-gap scenario with `faults`; the shim's summary, the daemon's report and
/// the last row of the time series (t, x, y, z).
fn fly(faults: &str, out: &Path) -> (serde_json::Value, serde_json::Value, Vec<f64>) {
    let output = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(root())
        .args([
            "demo",
            "--scenario",
            "sitl/scenarios/l_shape_mocap_gap.toml",
            "--faults",
            faults,
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "demo failed:\n{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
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
    (
        read(&out.join("summary.json")),
        read(&out.join("daemon0.json")),
        last,
    )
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
    let out = out_dir("gap1s");
    let (summary, report, last) = fly("sitl/faults/mocap_gap_1s.toml", &out);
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
    let out = out_dir("gap03s");
    let (summary, report, last) = fly("sitl/faults/mocap_gap_0.3s.toml", &out);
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
