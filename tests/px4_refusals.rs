//! The shim's ground-station face refuses what PX4 SITL would (real processes on loopback,
//! real time): with the daemon idle there is no offboard signal, so OFFBOARD is
//! TEMPORARILY_REJECTED (arming in HOLD stays PX4's right, the plant stays frozen); once the
//! daemon flies the team, a plain DISARM from a ground station is TEMPORARILY_REJECTED
//! ("Disarming denied: not landed") and the team flies on. Before, the daemon's idle stream
//! let any ground station put the shim in offboard, and a plain DISARM dropped the team.

mod common;

use std::time::Duration;

use common::{Killed, command_until, exited_within, free_port, l_shape_fly_args, out_dir, spawn};
use link::{Command as Cmd, CommandResult, Endpoint, Inbound, Link};

const PX4: Endpoint = Endpoint {
    system: 1,
    component: 1,
};

/// Reads (and drops) what the shim sends for `d`: a ground station that stops reading lets
/// the shim's streams fill its socket buffer, and the next ACK would be dropped.
async fn listen(gcs: &Link, d: Duration) {
    let until = tokio::time::Instant::now() + d;
    while tokio::time::timeout_at(until, gcs.recv()).await.is_ok() {}
}

/// What the ground station reads back for one command to the shim: the ACK's result and
/// the STATUSTEXTs that came with it (within 1 s of the ACK).
async fn command_px4(gcs: &Link, cmd: Cmd) -> (CommandResult, Vec<String>) {
    listen(gcs, Duration::from_millis(50)).await;
    let msg = link::encode::command_long(PX4, cmd).unwrap();
    gcs.send(&msg).await.unwrap();
    let mut result = None;
    let mut texts = Vec::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    let mut until = deadline;
    while let Ok(Ok((h, m))) = tokio::time::timeout_at(until, gcs.recv()).await {
        match link::decode::decode(&h, &m) {
            Ok(Inbound::CommandAck(a)) if a.from == PX4 && a.body.command == cmd.id() => {
                result = Some(a.body.result);
                until = tokio::time::Instant::now() + Duration::from_secs(1);
            }
            Ok(Inbound::Status(s)) if s.from == PX4 => texts.push(s.text.as_str().to_string()),
            _ => {}
        }
    }
    (result.expect("the shim answers"), texts)
}

/// The shim's next heartbeat: (armed, PX4 main mode).
async fn px4_state(gcs: &Link) -> (bool, Option<u8>) {
    loop {
        let (h, m) = tokio::time::timeout(Duration::from_secs(5), gcs.recv())
            .await
            .expect("the shim's heartbeat")
            .unwrap();
        if let Ok(Inbound::Heartbeat(hb)) = link::decode::decode(&h, &m)
            && (hb.system, hb.component) == (1, 1)
        {
            return (hb.armed, hb.px4_main_mode());
        }
    }
}

#[test]
fn the_shim_refuses_offboard_without_a_signal_and_a_plain_disarm_in_the_air() {
    let out = out_dir("px4-refusals");
    let (px4, daemon_gcs, shim_gcs) = (free_port(), free_port(), free_port());
    let daemon = spawn(
        &l_shape_fly_args(px4, daemon_gcs, "monotonic"),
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
            "--mavlink",
            &format!("udpout:127.0.0.1:{px4}"),
            "--gcs",
            &format!("udpout:127.0.0.1:{shim_gcs}"),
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
        // The shim's ground-station face, as QGC or MAVSDK on 14550 would have it.
        let gcs = Link::connect_with(&format!("udpin:127.0.0.1:{shim_gcs}"), 255, 190, None)
            .await
            .unwrap();
        assert_eq!(px4_state(&gcs).await, (false, Some(4)), "HOLD, disarmed");
        // The daemon has heard PX4 for a while and is idle: no offboard signal.
        listen(&gcs, Duration::from_millis(1500)).await;
        let (r, texts) = command_px4(&gcs, Cmd::SetOffboard).await;
        assert_eq!(
            r,
            CommandResult::TemporarilyRejected,
            "see {}",
            out.display()
        );
        assert!(
            texts.contains(&"Switching to Offboard is currently not available".to_string()),
            "{texts:?}"
        );
        // Arming in HOLD is PX4's right; offboard stays out of reach.
        assert_eq!(
            command_px4(&gcs, Cmd::Arm(true)).await.0,
            CommandResult::Accepted
        );
        assert_eq!(
            command_px4(&gcs, Cmd::SetOffboard).await.0,
            CommandResult::TemporarilyRejected
        );
        assert_eq!(px4_state(&gcs).await, (true, Some(4)), "armed in HOLD");
        // On the ground a plain disarm is taken.
        assert_eq!(
            command_px4(&gcs, Cmd::Arm(false)).await.0,
            CommandResult::Accepted
        );

        // The daemon arms the team itself (its own ground-station port).
        let daemon_link =
            Link::connect_with(&format!("udpout:127.0.0.1:{daemon_gcs}"), 255, 190, None)
                .await
                .unwrap();
        let armed = command_until(
            &daemon_link,
            Cmd::Arm(true),
            Duration::from_secs(20),
            Duration::from_millis(1500),
            |r| r != CommandResult::Failed,
        )
        .await;
        assert_eq!(
            armed,
            Some(CommandResult::Accepted),
            "see {}",
            out.display()
        );
        listen(&gcs, Duration::from_millis(500)).await;
        assert_eq!(px4_state(&gcs).await, (true, Some(6)), "armed in OFFBOARD");
        // In the air a plain disarm is refused as PX4 refuses it.
        let (r, texts) = command_px4(&gcs, Cmd::Arm(false)).await;
        assert_eq!(r, CommandResult::TemporarilyRejected);
        assert!(
            texts.contains(&"Disarming denied: not landed".to_string()),
            "{texts:?}"
        );
        for _ in 0..2 {
            daemon_link
                .send(&link::encode::heartbeat_gcs())
                .await
                .unwrap();
            listen(&gcs, Duration::from_millis(500)).await;
        }
        assert_eq!(px4_state(&gcs).await, (true, Some(6)), "still flying");
    });
    common::signal(&procs.0[1], libc::SIGINT);
    assert!(exited_within(&mut procs.0[1], Duration::from_secs(10)).is_some());
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("sitl").join("sitl_report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["stream_losses"], 0, "{report}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("sitl").join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["survived"], true, "{summary}");
    drop(procs);
    std::fs::remove_dir_all(&out).ok();
}
