//! One validation for every tool: a broken team file is refused by `check`, `verify`,
//! `sim`, `sitl`, `fly` (and `design` when built with the solver) with the same
//! `file:line: error: field: message` line, before any flight, socket or solver starts.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn scratchteam() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scratchteam"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn l_shape() -> String {
    std::fs::read_to_string(root().join("config/l_shape.toml")).unwrap()
}

/// `l_shape.toml` with one replacement, which must apply.
fn l_shape_with(from: &str, to: &str) -> String {
    let text = l_shape();
    assert!(
        text.contains(from),
        "test bug: `{from}` not in l_shape.toml"
    );
    text.replacen(from, to, 1)
}

/// The stderr of a tool run that must fail at once; a tool that accepted the file (and
/// would fly or wait for a vehicle) is killed after a few seconds and the test fails.
fn refused(cmd: &mut Command) -> String {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let running = child.try_wait().unwrap().is_none();
    if running {
        child.kill().unwrap();
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !running && !out.status.success(),
        "{cmd:?} accepted the file:\n{}{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    stderr
}

/// Runs every tool on the team file `team` and checks that each prints the diagnostic
/// line `check` prints for `field`, which must contain `says`.
fn every_tool_refuses(dir: &Path, team: &Path, field: &str, says: &str) {
    let gains = root().join("config/l_shape.gains.toml");
    let scenario = dir.join("scenario.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"validation\"\nteam = {:?}\ngains = {:?}\nduration = 1.0\n\n\
             [initial]\nposition = [0.0, 0.0, 2.0]\nyaw = 0.0\nmass = 3.0\ncom = [0.0, 0.0]\n\n\
             [[reference]]\ntime = 0.0\nposition = [0.0, 0.0, 2.0]\nyaw = 0.0\n",
            team.display().to_string(),
            gains.display().to_string()
        ),
    )
    .unwrap();

    let check = refused(scratchteam().arg("check").arg(team));
    let line = check
        .lines()
        .map(str::trim)
        .find(|l| l.contains(&format!(" error: {field}: ")) && l.contains(says))
        .unwrap_or_else(|| panic!("check names no `{field}` with `{says}`:\n{check}"))
        .to_string();
    assert!(line.starts_with(&team.display().to_string()), "{line}");

    let mut tools = vec![
        ("verify", {
            let mut c = scratchteam();
            c.arg("verify").arg(team).arg(&gains);
            c
        }),
        ("sim", {
            let mut c = scratchteam();
            c.arg("sim")
                .arg(&scenario)
                .arg("--out")
                .arg(dir.join("sim"));
            c
        }),
        ("sitl", {
            let mut c = scratchteam();
            c.arg("sitl").arg("--scenario").arg(&scenario);
            c.args(["--mavlink", "udpout:127.0.0.1:9"]);
            c
        }),
        ("fly", {
            let mut c = scratchteam();
            c.arg("fly")
                .arg("--config")
                .arg(team)
                .arg("--gains")
                .arg(&gains);
            c.args(["--mavlink", "udpout:127.0.0.1:9"]);
            c
        }),
    ];
    if cfg!(feature = "design") {
        let mut c = scratchteam();
        c.arg("design")
            .arg(team)
            .arg("--output")
            .arg(dir.join("design.gains.toml"));
        tools.push(("design", c));
    }
    for (name, mut cmd) in tools {
        let stderr = refused(&mut cmd);
        assert!(
            stderr.contains(&line),
            "`{name}` does not print `{line}`:\n{stderr}"
        );
    }
}

/// A fresh directory for one test, holding `team.toml` with `text`.
fn team_file(tag: &str, text: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!(
        "scratchteam-validation-{tag}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let team = dir.join("team.toml");
    std::fs::write(&team, text).unwrap();
    (dir, team)
}

#[test]
fn robot_id_zero_is_refused_by_every_tool() {
    let (dir, team) = team_file("id0", &l_shape_with("id = 1\n", "id = 0\n"));
    every_tool_refuses(
        &dir,
        &team,
        "robot[0].id",
        "robot id 0 is outside 1..=65535: ids start at 1",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn failsafe_times_of_1e308_are_refused_by_every_tool() {
    let text = format!("{}\n[failsafe]\nmocap_hold = 1e308\n", l_shape());
    let (dir, team) = team_file("fs1e308", &text);
    every_tool_refuses(
        &dir,
        &team,
        "failsafe.mocap_hold",
        "1e308 s is outside 0.01..=10 s",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_control_period_of_1e_9_is_refused_by_every_tool() {
    let text = l_shape_with("control_period = 0.005", "control_period = 1e-9");
    let (dir, team) = team_file("period", &text);
    every_tool_refuses(
        &dir,
        &team,
        "flight.control_period",
        "1e-9 s is outside 0.0005..=0.1 s",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn physical_numbers_of_1e308_are_refused_by_every_tool() {
    let text = l_shape_with("k_high = 49.0", "k_high = 1e308");
    let (dir, team) = team_file("khigh", &text);
    every_tool_refuses(
        &dir,
        &team,
        "design.k_high",
        "1e308 is outside 0.001..=10000",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_channel_of_4294967295_is_refused_by_every_tool() {
    let text = l_shape_with("channel = 9", "channel = 4294967295");
    let (dir, team) = team_file("channel", &text);
    every_tool_refuses(
        &dir,
        &team,
        "robot[9].channel",
        "motor channel 4294967295 is outside 0..=2047",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sixty_five_robots_are_refused_by_every_tool() {
    let extra: String = (11..=65)
        .map(|id| {
            format!(
                "[[robot]]\nid = {id}\ntype = \"A\"\nquadrant = 1\nposition = [0.3, 0.5, 0.0]\ndirection = -1\nchannel = {}\n\n",
                id - 1
            )
        })
        .collect();
    let text = l_shape_with("[design]", &format!("{extra}[design]"));
    let (dir, team) = team_file("65", &text);
    every_tool_refuses(
        &dir,
        &team,
        "robot",
        "the team has 65 robots, at most 64 are supported",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn dev_zero_as_the_team_file_is_refused_by_every_tool_as_a_device() {
    let (dir, _) = team_file("devzero", "");
    every_tool_refuses(
        &dir,
        Path::new("/dev/zero"),
        "(top level)",
        "cannot read the file: it is a device, not a regular file",
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn an_error_cause_is_printed_once() {
    let missing = std::env::temp_dir().join("scratchteam-no-such-scenario.toml");
    let stderr = refused(scratchteam().arg("sim").arg(&missing));
    assert_eq!(
        stderr.matches("No such file or directory").count(),
        1,
        "{stderr}"
    );
    assert!(stderr.contains(&missing.display().to_string()), "{stderr}");
}

#[test]
fn dev_zero_as_the_faults_file_is_refused_as_a_device() {
    let stderr = refused(
        scratchteam()
            .arg("sitl")
            .arg("--scenario")
            .arg(root().join("sitl/scenarios/l_shape_step_x.toml"))
            .args(["--faults", "/dev/zero", "--mavlink", "udpout:127.0.0.1:9"]),
    );
    assert!(
        stderr.contains(
            "/dev/zero: error: (top level): cannot read the file: it is a device, not a regular file"
        ),
        "{stderr}"
    );
}

#[test]
fn dev_zero_as_the_scenario_or_the_gain_file_is_refused_as_a_device() {
    let cap = "it is a device, not a regular file";
    let stderr = refused(scratchteam().args(["sim", "/dev/zero"]));
    assert!(
        stderr.contains("/dev/zero") && stderr.contains(cap),
        "{stderr}"
    );
    let stderr = refused(
        scratchteam()
            .arg("verify")
            .arg(root().join("config/l_shape.toml"))
            .arg("/dev/zero"),
    );
    assert!(
        stderr.contains("/dev/zero") && stderr.contains(cap),
        "{stderr}"
    );
}
