//! End to end over MAVLink: `scratchteam demo` starts the SITL shim and the daemon(s) as
//! real processes on 127.0.0.1, flies the paper's scenarios in lockstep as a ground station
//! (arm, u0 latch, reference, failure injection over MAVLink) and must reproduce what the
//! in-process runs show.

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

#[test]
fn l_shape_fluctuation_over_mavlink_is_survived_and_tracked() {
    let out = out_dir("l_shape");
    let d = demo("l_shape_fluctuation.toml", 1, &out);
    let s = &d.summary;
    assert_eq!(s["survived"], true, "{s}");
    assert!(s["final_position_error_m"].as_f64().unwrap() < 0.3, "{s}");
    assert!(injection_accepted(&d.gcs), "{}", d.gcs);
    // The failure took effect: robot 7's thrust is 0 after the injection.
    let csv = std::fs::read_to_string(out.join("sitl/timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "thrust_7").unwrap();
    let last: Vec<f64> = lines
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(last[col], 0.0);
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
    assert!(s["final_position_error_m"].as_f64().unwrap() < 0.3, "{s}");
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
