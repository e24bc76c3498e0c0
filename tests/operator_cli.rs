//! The operator's tools against a real daemon: `scratchteam inject` gets the daemon's
//! COMMAND_ACK (ACCEPTED for a robot it hosts, DENIED for an id not in the team),
//! `scratchteam status` sees the daemon's heartbeat and its mode, and `hold` and `land`
//! hold and land a flying team (real `fly` and `sitl` processes).

mod common;

use common::{Killed, command_until, exited_within, free_port, l_shape_fly_args, out_dir, spawn};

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

    // Not flying: LAND is refused, HOLD changes nothing, a bad height names the flag.
    let out = bin().args(["land", "--mavlink", &link]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("land: Denied"));
    let out = bin().args(["hold", "--mavlink", &link]).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("hold: Accepted"));
    let out = bin()
        .args(["takeoff", "--mavlink", &link, "--alt", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--alt 0: expected a height above 0 m"),
        "{out:?}"
    );
}

fn run_ok(args: &[&str]) -> String {
    let out = bin().args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{args:?}: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

#[test]
fn hold_and_land_fly_the_team_from_the_shell() {
    let out = out_dir("operator-land");
    let (px4, gcs) = (free_port(), free_port());
    let daemon = spawn(&l_shape_fly_args(px4, gcs, "monotonic"), &out, "daemon");
    std::thread::sleep(Duration::from_millis(300));
    let sitl_out = out.join("sitl").display().to_string();
    let shim = spawn(
        &[
            "sitl",
            "--scenario",
            "sitl/scenarios/l_shape_mocap_gap.toml",
            "--skip-scenario-failures",
            "--mavlink",
            &format!("udpout:127.0.0.1:{px4}"),
            "--gcs",
            &format!("udpout:127.0.0.1:{}", free_port()),
            "--out",
            &sitl_out,
        ],
        &out,
        "sitl",
    );
    let mut procs = Killed(vec![daemon, shim]);
    let link = format!("udpout:127.0.0.1:{gcs}");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    // The operator arms with a ground station and keeps its heartbeat going (the daemon's
    // ground-station-loss failsafe counts only MAV_TYPE_GCS heartbeats).
    let operator = rt.block_on(async {
        let g = link::Link::connect_with(&link, 255, 190, None)
            .await
            .unwrap();
        let armed = command_until(
            &g,
            link::Command::Arm(true),
            Duration::from_secs(20),
            Duration::from_millis(1500),
            |r| r != link::CommandResult::Failed,
        )
        .await;
        assert_eq!(
            armed,
            Some(link::CommandResult::Accepted),
            "see {}",
            out.display()
        );
        g
    });
    let beat = |secs: u64| {
        rt.block_on(async {
            for _ in 0..secs * 2 {
                operator.send(&link::encode::heartbeat_gcs()).await.unwrap();
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        })
    };
    beat(1);
    assert!(run_ok(&["hold", "--mavlink", &link]).contains("hold: Accepted"));
    beat(1);
    let text = run_ok(&["status", "--mavlink", &link, "--duration", "1.5", "--plain"]);
    assert!(text.contains("armed, flying, mode Hold"), "{text}");
    assert!(run_ok(&["land", "--mavlink", &link]).contains("land: Accepted"));
    // 2 m at 0.4 m/s, then 0.3 s on the floor and the disarm.
    beat(8);
    let text = run_ok(&["status", "--mavlink", &link, "--duration", "1.5", "--plain"]);
    assert!(text.contains("standby, not flying, mode Hold"), "{text}");
    common::signal(&procs.0[1], libc::SIGINT);
    assert!(exited_within(&mut procs.0[1], Duration::from_secs(10)).is_some());
    let log = std::fs::read_to_string(out.join("daemon.log")).unwrap();
    assert!(log.contains("landed at z"), "see {}", out.display());
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("sitl").join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["survived"], true, "{summary}");
    drop(procs);
    std::fs::remove_dir_all(&out).ok();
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
