//! `scratchteam check` as a user runs it: a real process on the shipped configs.

use std::process::Command;

fn scratchteam() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scratchteam"))
}

#[test]
fn check_accepts_the_shipped_configs() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = scratchteam()
        .arg("check")
        .args(["rectangle", "l_shape", "prototype"].map(|n| format!("{root}/config/{n}.toml")))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("polytope: 128 vertices"), "{stdout}");
    assert!(stdout.contains("polytope: 64 vertices"), "{stdout}");
    assert!(stdout.contains("polytope: 32 vertices"), "{stdout}");
}

#[test]
fn check_reports_every_error_of_a_broken_file() {
    let dir = std::env::temp_dir().join(format!("scratchteam-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/rectangle.toml"
    ))
    .unwrap()
    .replace("mass_range = [2.0, 5.5]", "mass_range = [5.5, 2.0]")
    .replacen("quadrant = 4", "quadrant = 5", 1)
    .replacen(
        "k_low = 16.333333333333332",
        "k_low = 16.333333333333332\nk_medium = 9.0",
        1,
    );
    let path = dir.join("broken.toml");
    std::fs::write(&path, text).unwrap();
    let out = scratchteam().arg("check").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    // serde-level (unknown key) and semantic errors come in separate passes: the unknown key
    // stops the semantic pass of that section, so fix-and-rerun shows the rest.
    assert!(stderr.contains("design.k_medium"), "{stderr}");
    std::fs::write(
        &path,
        std::fs::read_to_string(&path)
            .unwrap()
            .replace("\nk_medium = 9.0", ""),
    )
    .unwrap();
    let out = scratchteam().arg("check").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("design.mass_range") && stderr.contains("quadrant"),
        "{stderr}"
    );
    assert!(stderr.contains("2 errors"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn check_shows_the_failsafe_rules_and_refuses_a_bad_one() {
    let dir = std::env::temp_dir().join(format!("scratchteam-check-fs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/l_shape.toml"))
        .unwrap();
    let path = dir.join("failsafe.toml");
    std::fs::write(
        &path,
        format!("{base}\n[failsafe]\nmocap_hold = 0.3\ngcs_action = \"cut\"\n"),
    )
    .unwrap();
    let out = scratchteam().arg("check").arg(&path).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains("failsafe: mocap stale 0.10 s + 0.30 s -> descend")
            && stdout.contains("ground station 5.0 s -> cut"),
        "{stdout}"
    );
    std::fs::write(&path, format!("{base}\n[failsafe]\ndescent_rate = -1.0\n")).unwrap();
    let out = scratchteam().arg("check").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("failsafe.descent_rate") && stderr.contains("failsafe.toml"),
        "{stderr}"
    );
    std::fs::remove_dir_all(dir).ok();
}
