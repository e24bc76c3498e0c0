//! `scratchteam verify` and `scratchteam design` as real processes: the committed gain files
//! must match their configs, a stale or tampered file must be refused, and (with the
//! `design` feature) a small team is designed end to end with the real solver.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratchteam(args: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .args(args)
        .env("OPENBLAS_NUM_THREADS", "1")
        .output()
        .unwrap()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("scratchteam-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn the_committed_gain_files_verify_against_their_configs() {
    for team in ["rectangle", "l_shape", "prototype"] {
        let config = root().join(format!("config/{team}.toml"));
        let gains = root().join(format!("config/{team}.gains.toml"));
        let out = scratchteam(&[Path::new("verify"), &config, &gains]);
        assert!(out.status.success(), "{team}: {}", text(&out));
        assert!(
            text(&out).contains("certificate verified"),
            "{}",
            text(&out)
        );
    }
}

#[test]
fn a_changed_design_makes_the_gain_file_stale() {
    let dir = scratch_dir("stale");
    let config = dir.join("l_shape.toml");
    let original = std::fs::read_to_string(root().join("config/l_shape.toml")).unwrap();
    std::fs::write(
        &config,
        original.replace("tau = [0.4, 60.0, 0.6]", "tau = [0.4, 60.0, 0.5]"),
    )
    .unwrap();
    let gains = root().join("config/l_shape.gains.toml");
    let out = scratchteam(&[Path::new("verify"), &config, &gains]);
    assert!(!out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("fingerprint"), "{}", text(&out));
    // A change outside the design (a robot's thrust limit) keeps it valid.
    std::fs::write(
        &config,
        original.replace("max_thrust = 7.0", "max_thrust = 7.5"),
    )
    .unwrap();
    let out = scratchteam(&[Path::new("verify"), &config, &gains]);
    assert!(out.status.success(), "{}", text(&out));
    std::fs::remove_dir_all(dir).ok();
}

/// The gain file states the switching gains of the k_low rule: a config that flies another
/// k_low is refused naming the field; a gain file from before the rule (no `[switching]`)
/// still verifies, and the config's pair flies.
#[test]
fn the_switching_gains_must_be_the_configs() {
    let dir = scratch_dir("switching");
    let original = std::fs::read_to_string(root().join("config/l_shape.toml")).unwrap();
    let config = dir.join("l_shape.toml");
    std::fs::write(
        &config,
        original.replace("k_low = 16.333333333333332", "k_low = 7.0"),
    )
    .unwrap();
    let gains = root().join("config/l_shape.gains.toml");
    let out = scratchteam(&[Path::new("verify"), &config, &gains]);
    assert!(!out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("design.k_low = 16.333333333333332")
            && text(&out).contains("the config says 7"),
        "{}",
        text(&out)
    );
    let gains_text = std::fs::read_to_string(&gains).unwrap();
    let old = dir.join("old.gains.toml");
    std::fs::write(&old, &gains_text[..gains_text.find("[switching]").unwrap()]).unwrap();
    let out = scratchteam(&[Path::new("verify"), &config, &old]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("not in the gain file"),
        "{}",
        text(&out)
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_tampered_gain_matrix_is_rejected_naming_a_vertex() {
    let dir = scratch_dir("tampered");
    let gains_text = std::fs::read_to_string(root().join("config/rectangle.gains.toml")).unwrap();
    // Replace F[0][0] by 1000: the fingerprint still matches, the certificate does not.
    let f_start = gains_text.find("F = [[").unwrap() + "F = [[".len();
    let f_end = f_start + gains_text[f_start..].find(',').unwrap();
    let tampered = format!("{}1000.0{}", &gains_text[..f_start], &gains_text[f_end..]);
    let gains = dir.join("rectangle.gains.toml");
    std::fs::write(&gains, tampered).unwrap();
    let out = scratchteam(&[
        Path::new("verify"),
        &root().join("config/rectangle.toml"),
        &gains,
    ]);
    assert!(!out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("REJECTED") && text(&out).contains("m="),
        "{}",
        text(&out)
    );
    std::fs::remove_dir_all(dir).ok();
}

#[cfg(feature = "design")]
const SQUARE: &str = r#"
name = "square"
[payload]
mass = 3.0
inertia = [0.4, 0.4, 0.5]
[[robot_type]]
name = "A"
max_thrust = 15.0
c_q = 0.162
motor_time_constant = 0.01
[[robot]]
id = 1
type = "A"
quadrant = 1
position = [0.3, 0.3, 0.0]
direction = -1
channel = 0
[[robot]]
id = 2
type = "A"
quadrant = 2
position = [-0.3, 0.3, 0.0]
direction = 1
channel = 1
[[robot]]
id = 3
type = "A"
quadrant = 3
position = [-0.3, -0.3, 0.0]
direction = -1
channel = 2
[[robot]]
id = 4
type = "A"
quadrant = 4
position = [0.3, -0.3, 0.0]
direction = 1
channel = 3
[design]
mass_range = [2.0, 5.0]
com_range = [[0.0, 0.0]]
c_x = [1.0, 2.0, 1.5, 0.5, 0.06]
c_y = [1.0, 2.0, 1.5, 0.5, 0.06]
c_z = [1.0, 1.0, 0.25]
c_psi = [1.0, 1.0, 0.25]
tau = [0.4, 60.0, 0.6]
k_high = 49.0
k_low = 7.0
"#;

#[cfg(feature = "design")]
#[test]
fn design_then_verify_a_small_team_end_to_end() {
    let dir = scratch_dir("design");
    let config = dir.join("square.toml");
    std::fs::write(&config, SQUARE).unwrap();
    let gains = dir.join("square.gains.toml");
    let out = scratchteam(&[Path::new("design"), &config, Path::new("-o"), &gains]);
    assert!(out.status.success(), "{}", text(&out));
    let out = scratchteam(&[Path::new("verify"), &config, &gains]);
    assert!(out.status.success(), "{}", text(&out));
    std::fs::remove_dir_all(dir).ok();
}

#[cfg(feature = "design")]
#[test]
fn an_infeasible_design_names_the_blocking_family() {
    let dir = scratch_dir("infeasible");
    let config = dir.join("square.toml");
    // Every pole left of -40 with a sector: no gain of bounded size moves them there.
    std::fs::write(
        &config,
        SQUARE.replace("tau = [0.4, 60.0, 0.6]", "tau = [40.0, 45.0, 0.6]"),
    )
    .unwrap();
    let gains = dir.join("square.gains.toml");
    let out = scratchteam(&[Path::new("design"), &config, Path::new("-o"), &gains]);
    assert!(!out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("infeasible") && text(&out).contains("lmi_c1"),
        "{}",
        text(&out)
    );
    assert!(!gains.exists());
    std::fs::remove_dir_all(dir).ok();
}
