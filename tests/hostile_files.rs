//! Hostile files (docs/safety.md, docs/security.md): the real binary on files a red team
//! handed it. Each tool must refuse at once with a message naming the file (and the
//! field), never hang, never replace what is not a regular file.
//!
//! * a FIFO with no writer as the team config, the gain file or the scenario;
//! * `--summary` naming a FIFO or a device node (not replaced by the report);
//! * a gain file with 1e308 in Q (once spun `verify`, `sim` and `fly` for ever), with
//!   `kappa = 1e308`, or with an unknown key in `[solver]`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("scratchteam-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The exit success and stderr of `args`; a run still going after `within` is killed
/// and fails the test (the hang this file is about).
fn run_within(args: &[&str], within: Duration) -> (bool, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(root())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < within {
        std::thread::sleep(Duration::from_millis(20));
    }
    let hung = child.try_wait().unwrap().is_none();
    if hung {
        child.kill().unwrap();
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!hung, "{args:?} still ran after {within:?}:\n{stderr}");
    (out.status.success(), stderr)
}

/// `args` must fail within 5 s with a message containing every one of `says`.
fn refused(args: &[&str], says: &[&str]) {
    let (ok, stderr) = run_within(args, Duration::from_secs(5));
    assert!(!ok, "{args:?} was accepted:\n{stderr}");
    for s in says {
        assert!(stderr.contains(s), "{args:?}: no `{s}` in:\n{stderr}");
    }
}

fn mkfifo(path: &Path) {
    assert!(Command::new("mkfifo").arg(path).status().unwrap().success());
}

fn scenario(dir: &Path, team: &Path, gains: &Path) -> PathBuf {
    let path = dir.join("scenario.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"hostile\"\nteam = {:?}\ngains = {:?}\nduration = 1.0\n\n\
             [initial]\nposition = [0.0, 0.0, 2.0]\nyaw = 0.0\nmass = 3.0\ncom = [0.0, 0.0]\n\n\
             [[reference]]\ntime = 0.0\nposition = [0.0, 0.0, 2.0]\nyaw = 0.0\n",
            team.display().to_string(),
            gains.display().to_string()
        ),
    )
    .unwrap();
    path
}

const FLY_TAIL: [&str; 2] = ["--mavlink", "udpout:127.0.0.1:9"];

#[test]
fn a_fifo_without_a_writer_is_refused_at_once_by_every_tool() {
    let d = dir("fifo");
    let fifo = d.join("team.toml");
    mkfifo(&fifo);
    let f = fifo.to_str().unwrap();
    let team = root().join("config/l_shape.toml");
    let gains = root().join("config/l_shape.gains.toml");
    let (t, g) = (team.to_str().unwrap(), gains.to_str().unwrap());
    let says = [f, "it is a FIFO, not a regular file"];
    refused(&["check", f], &says);
    refused(&["verify", f, g], &says);
    refused(&["verify", t, f], &says);
    let s = scenario(&d, &fifo, &gains);
    refused(&["sim", s.to_str().unwrap()], &says);
    refused(&["sim", f], &says);
    for (config, gains) in [(f, g), (t, f)] {
        let mut fly = vec!["fly", "--config", config, "--gains", gains];
        fly.extend(FLY_TAIL);
        refused(&fly, &says);
    }
    std::fs::remove_dir_all(d).ok();
}

/// `fly --summary PATH` with nothing to fly against: refused at start-up (new), or run
/// until stopped by SIGTERM (then it writes the summary).
fn fly_with_summary(path: &Path) -> String {
    let config = root().join("config/l_shape.toml");
    let gains = root().join("config/l_shape.gains.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .current_dir(root())
        .args(["fly", "--config"])
        .arg(&config)
        .arg("--gains")
        .arg(&gains)
        .args(FLY_TAIL)
        .arg("--summary")
        .arg(path)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    if child.try_wait().unwrap().is_none() {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success(),
        "accepted --summary {}:\n{stderr}",
        path.display()
    );
    stderr
}

#[test]
fn the_summary_never_replaces_a_fifo_or_a_device() {
    use std::os::unix::fs::FileTypeExt;
    let d = dir("summary");
    let fifo = d.join("summary.fifo");
    mkfifo(&fifo);
    let err = fly_with_summary(&fifo);
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo(),
        "the FIFO was replaced"
    );
    assert!(
        err.contains(&format!("--summary {}", fifo.display())) && err.contains("a FIFO"),
        "{err}"
    );
    // A device node of our own (as /dev/full: char 1 7), as root only.
    let node = d.join("full");
    let made = Command::new("mknod")
        .arg(&node)
        .args(["c", "1", "7"])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success();
    if made {
        let err = fly_with_summary(&node);
        assert!(
            std::fs::symlink_metadata(&node)
                .unwrap()
                .file_type()
                .is_char_device(),
            "the device node was replaced"
        );
        assert!(err.contains("a device"), "{err}");
    } else {
        eprintln!("SKIPPED the device node: mknod needs root");
    }
    std::fs::remove_dir_all(d).ok();
}

/// The L-shape's gain file with `from` replaced by `to` (once, which must apply).
fn gains_with(d: &Path, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/l_shape.gains.toml")).unwrap();
    assert!(
        text.contains(from),
        "test bug: no `{from}` in the gain file"
    );
    let path = d.join("hostile.gains.toml");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path
}

#[test]
fn a_huge_number_in_q_is_refused_at_once_by_verify_sim_and_fly() {
    let d = dir("q1e308");
    let gains = gains_with(&d, "Q = [[5722.143061303491,", "Q = [[1e308,");
    let team = root().join("config/l_shape.toml");
    let (t, g) = (team.to_str().unwrap(), gains.to_str().unwrap());
    let says = [g, "`Q[0][0]`", "out of range"];
    refused(&["verify", t, g], &says);
    let s = scenario(&d, &team, &gains);
    refused(&["sim", s.to_str().unwrap()], &says);
    let mut fly = vec!["fly", "--config", t, "--gains", g];
    fly.extend(FLY_TAIL);
    refused(&fly, &says);
    std::fs::remove_dir_all(d).ok();
}

#[test]
fn kappa_1e308_and_an_unknown_solver_key_are_refused_by_verify() {
    let d = dir("kappa");
    let team = root().join("config/l_shape.toml");
    let t = team.to_str().unwrap();
    let gains = gains_with(&d, "kappa = 81.5903506295545", "kappa = 1e308");
    refused(
        &["verify", t, gains.to_str().unwrap()],
        &["`kappa`", "out of range"],
    );
    let gains = gains_with(&d, "method = \"direct\"", "method = \"direct\"\nwarp = 9");
    refused(
        &["verify", t, gains.to_str().unwrap()],
        &["unknown field `warp`"],
    );
    std::fs::remove_dir_all(d).ok();
}
