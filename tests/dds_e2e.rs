//! End to end over DDS: `scratchteam demo --px4 dds` flies the L-shape with PX4's flight
//! side (state, commands, ActuatorMotors) on uXRCE-DDS between the daemon and the shim's
//! DDS face, and must fly the same numbers as the MAVLink demo.
//!
//! DDS stays on 127.0.0.1: both processes use the default, a loopback-only participant (rustdds'
//! only-networks filter: discovery and data on the loopback interface only). The domain
//! is this test's own (from its process id), so another DDS run on the machine cannot
//! join it. The CycloneDDS interop tests run in a loopback-only network namespace instead
//! (`.ci/run`).

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn out_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("scratchteam-dds-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn demo(out: &Path, extra: &[&str]) -> (serde_json::Value, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(root())
        .args([
            "demo",
            "--scenario",
            "sitl/scenarios/l_shape_fluctuation.toml",
        ])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "demo {extra:?} failed:\n{text}");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let log = std::fs::read_to_string(out.join("daemon0.log")).unwrap();
    (serde_json::from_str(&summary).unwrap(), log)
}

#[test]
fn l_shape_over_dds_flies_the_mavlink_numbers() {
    let (mav_out, dds_out) = (out_dir("mavlink"), out_dir("dds"));
    let (mav, _) = demo(&mav_out, &[]);
    let domain = (100 + std::process::id() % 100).to_string();
    let (dds, log) = demo(&dds_out, &["--px4", "dds", "--dds-domain", &domain]);
    assert_eq!(dds["survived"], true, "{dds}");
    // It really flew over DDS: the format check passed and the handshake went through it.
    assert!(log.contains("message formats match release 1.16"), "{log}");
    assert!(
        log.contains("motor stream to PX4 started (DDS heartbeat)"),
        "{log}"
    );
    for key in [
        "max_position_error_after_fluctuation_m",
        "max_position_error_after_failure_m",
        "peak_thrust_ratio",
    ] {
        let (m, d) = (mav[key].as_f64().unwrap(), dds[key].as_f64().unwrap());
        assert!(
            (d - m).abs() <= 0.01 * m.abs(),
            "{key}: {d} over DDS, {m} over MAVLink"
        );
    }
    // The final error is about 1e-6 m on both: two MAVLink runs already differ by a few
    // percent of that, so it is compared in metres.
    let (m, d) = (
        mav["final_position_error_m"].as_f64().unwrap(),
        dds["final_position_error_m"].as_f64().unwrap(),
    );
    assert!(
        (d - m).abs() < 1e-4,
        "final position error {d} m over DDS, {m} m over MAVLink"
    );
    std::fs::remove_dir_all(mav_out).ok();
    std::fs::remove_dir_all(dds_out).ok();
}

#[test]
fn a_channel_beyond_motor_12_is_refused_by_fly_over_dds() {
    let text = std::fs::read_to_string(root().join("config/l_shape.toml")).unwrap();
    assert!(text.contains("channel = 9"), "test bug: no `channel = 9`");
    let dir = out_dir("channel12");
    std::fs::create_dir_all(&dir).unwrap();
    let team = dir.join("l_shape.toml");
    std::fs::write(&team, text.replacen("channel = 9", "channel = 12", 1)).unwrap();
    // Fine for MAVLink (0..=2047), not for ActuatorMotors' 12 slots: refused before any
    // socket or DDS participant exists.
    let output = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(root())
        .arg("fly")
        .arg("--config")
        .arg(&team)
        .args(["--gains", "config/l_shape.gains.toml", "--px4", "dds"])
        .args(["--mavlink", "udpout:127.0.0.1:9"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{err}");
    assert!(
        err.contains("robot[9].channel = 12") && err.contains("Motor 1..12"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
