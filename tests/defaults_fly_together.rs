//! `scratchteam sitl` and `scratchteam fly` started with their defaults fly together (real
//! processes on the default ports 14540, 14541 and 14550, real time): the shim in real time
//! and the daemon on the monotonic clock, the daemon listening where the shim sends, and a
//! ground station on the daemon's default ground-station port. Before, the shim defaulted
//! to lockstep and the team fell within a second.

mod common;

use std::process::Child;
use std::time::Duration;

use common::{Killed, command_until, exited_within, out_dir, signal, spawn};
use link::{Command as Cmd, CommandResult, Link};

/// COMMAND_LONG to the daemon, repeated until it answers with something other than
/// FAILED (it needs PX4's heartbeat first) or `within` is over; the last answer.
async fn command(gcs: &Link, cmd: Cmd, within: Duration) -> Option<CommandResult> {
    command_until(gcs, cmd, within, Duration::from_millis(1500), |r| {
        r != CommandResult::Failed
    })
    .await
}

fn interrupt(child: &Child) {
    signal(child, libc::SIGINT);
}

fn wait(child: &mut Child, within: Duration) {
    assert!(
        exited_within(child, within).is_some(),
        "a process did not stop"
    );
}

#[test]
fn sitl_and_fly_with_their_defaults_hover_and_land() {
    let out = out_dir("defaults");
    let daemon = spawn(
        &[
            "fly",
            "--config",
            "config/l_shape.toml",
            "--gains",
            "config/l_shape.gains.toml",
        ],
        &out,
        "daemon",
    );
    std::thread::sleep(Duration::from_millis(300));
    let sitl_out = out.join("sitl").display().to_string();
    let shim = spawn(
        &[
            "sitl",
            "--scenario",
            "sitl/scenarios/l_shape_mocap_gap.toml",
            "--skip-scenario-failures",
            "--out",
            &sitl_out,
        ],
        &out,
        "sitl",
    );
    let mut procs = Killed(vec![daemon, shim]);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let gcs = Link::connect_with("udpout:127.0.0.1:14541", 255, 190, None)
            .await
            .unwrap();
        let armed = command(&gcs, Cmd::Arm(true), Duration::from_secs(20)).await;
        assert_eq!(
            armed,
            Some(CommandResult::Accepted),
            "see {}",
            out.display()
        );
        // Hover 3 s (real time), heartbeats going, then land.
        for _ in 0..3 {
            gcs.send(&link::encode::heartbeat_gcs()).await.unwrap();
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        let land = command(&gcs, Cmd::Land, Duration::from_secs(5)).await;
        assert_eq!(land, Some(CommandResult::Accepted));
        // 2 m at 0.4 m/s, then 0.3 s on the floor.
        for _ in 0..7 {
            gcs.send(&link::encode::heartbeat_gcs()).await.unwrap();
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    });
    interrupt(&procs.0[1]);
    wait(&mut procs.0[1], Duration::from_secs(10));
    interrupt(&procs.0[0]);
    wait(&mut procs.0[0], Duration::from_secs(10));
    let log = std::fs::read_to_string(out.join("daemon.log")).unwrap();
    assert!(
        log.contains(
            "wiring: link 0 udpin:0.0.0.0:14540, link 1 udpin:0.0.0.0:14541; clock monotonic"
        ),
        "the daemon prints its wiring"
    );
    let shim_log = std::fs::read_to_string(out.join("sitl.log")).unwrap();
    assert!(
        shim_log.contains(
            "wiring: offboard udpout:127.0.0.1:14540; ground stations udpout:127.0.0.1:14550; real time"
        ),
        "the shim prints its wiring:\n{shim_log}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("daemon.out")).unwrap()).unwrap();
    assert_eq!(report["handshakes_completed"], 1, "{report}");
    let events: Vec<String> = report["failsafe_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            format!(
                "{} {}",
                e["rule"].as_str().unwrap(),
                e["action"].as_str().unwrap()
            )
        })
        .collect();
    // The landing, and nothing that ends a flight on its own (a loaded machine may stall
    // the process long enough for a pose hold that recovers: that is allowed).
    let landing: Vec<&String> = events.iter().filter(|e| e.starts_with("land ")).collect();
    assert_eq!(landing, ["land descend", "land landed"], "{report}");
    assert!(
        events
            .iter()
            .all(|e| e.starts_with("land ") || e.ends_with(" hold") || e.ends_with(" recovered")),
        "{events:?}"
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("sitl").join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["survived"], true, "{summary}");
    std::fs::remove_dir_all(&out).ok();
}
