//! The operator's tools against a real daemon: `scratchteam inject` gets the daemon's
//! COMMAND_ACK (ACCEPTED for a robot it hosts, DENIED for an id not in the team) and
//! `scratchteam status` sees the daemon's heartbeat.

mod common;

use common::{Killed, free_port};

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scratchteam"))
}

#[test]
fn inject_and_status_talk_to_a_running_daemon() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let (offboard, gcs) = (free_port(), free_port());
    let daemon = bin()
        .current_dir(&root)
        .args([
            "fly",
            "--config",
            "config/l_shape.toml",
            "--gains",
            "config/l_shape.gains.toml",
        ])
        .args(["--mavlink", &format!("udpin:127.0.0.1:{offboard}")])
        .args(["--mavlink", &format!("udpin:127.0.0.1:{gcs}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _procs = Killed(vec![daemon]);
    std::thread::sleep(Duration::from_millis(500));
    let link = format!("udpout:127.0.0.1:{gcs}");

    let out = bin()
        .args(["inject", "--mavlink", &link, "--robot", "7", "off"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("Accepted"), "{text}");

    let out = bin()
        .args(["inject", "--mavlink", &link, "--robot", "42", "ok"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("Denied"));

    let out = bin()
        .args(["status", "--mavlink", &link, "--duration", "2.5", "--plain"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(
        text.contains("daemon: heartbeat") && text.contains("not flying"),
        "{text}"
    );
}

#[test]
fn inject_signs_when_the_daemon_wants_signed_commands() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("scratchteam-inject-key-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("key.hex");
    std::fs::write(&key, "7f".repeat(32) + "\n").unwrap();
    let (offboard, gcs) = (free_port(), free_port());
    let daemon = bin()
        .current_dir(&root)
        .args([
            "fly",
            "--config",
            "config/l_shape.toml",
            "--gains",
            "config/l_shape.gains.toml",
        ])
        .args(["--mavlink", &format!("udpin:127.0.0.1:{offboard}")])
        .args(["--mavlink", &format!("udpin:127.0.0.1:{gcs}")])
        .arg("--signing-key")
        .arg(&key)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _procs = Killed(vec![daemon]);
    std::thread::sleep(Duration::from_millis(500));
    let link = format!("udpout:127.0.0.1:{gcs}");
    let unsigned = bin()
        .args([
            "inject",
            "--mavlink",
            &link,
            "--robot",
            "7",
            "off",
            "--timeout",
            "0.3",
        ])
        .output()
        .unwrap();
    assert!(
        !unsigned.status.success(),
        "an unsigned command was answered"
    );
    let signed = bin()
        .args([
            "inject",
            "--mavlink",
            &link,
            "--robot",
            "7",
            "off",
            "--signing-key",
        ])
        .arg(&key)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&signed.stdout);
    assert!(
        signed.status.success() && text.contains("Accepted"),
        "{text}{}",
        String::from_utf8_lossy(&signed.stderr)
    );
    std::fs::remove_dir_all(dir).ok();
}

/// The stderr of a run (the runs here fail: no daemon, no gain file, no scenario).
fn stderr_of(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_signing_key_open_to_others_is_warned_about_by_inject_fly_and_sitl() {
    use std::os::unix::fs::PermissionsExt;

    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("scratchteam-keymode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("signing.key");
    std::fs::write(
        &key,
        "7f3a9c0e5b2d4f6189a7c3e1d5b9f20468ace13579bdf02468ace13579bdf024\n",
    )
    .unwrap();
    let inject = || {
        let mut c = bin();
        c.args(["inject", "--mavlink", "udpout:127.0.0.1:9", "--robot", "7"])
            .args(["off", "--timeout", "0.2", "--signing-key"])
            .arg(&key);
        c
    };
    let fly = || {
        let mut c = bin();
        c.current_dir(&root)
            .args(["fly", "--config", "config/l_shape.toml"])
            .arg("--gains")
            .arg(dir.join("missing.gains.toml"))
            .arg("--signing-key")
            .arg(&key);
        c
    };
    let sitl = || {
        let mut c = bin();
        c.arg("sitl")
            .arg("--scenario")
            .arg(dir.join("missing.toml"))
            .arg("--signing-key")
            .arg(&key);
        c
    };
    let warning = format!(
        "signing key {}: permissions 0640 are too open",
        key.display()
    );
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o640)).unwrap();
    for stderr in [inject(), fly(), sitl()].map(|mut c| stderr_of(&mut c)) {
        assert!(
            stderr.contains(&warning) && stderr.contains("chmod 600"),
            "{stderr}"
        );
    }
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    for stderr in [inject(), fly(), sitl()].map(|mut c| stderr_of(&mut c)) {
        assert!(!stderr.contains("too open"), "{stderr}");
    }
    std::fs::remove_dir_all(dir).ok();
}
