//! The frame test of the whole chain: a ground station sends a target in PX4's local NED,
//! written here as raw MAVLink fields (north, east, down, NED yaw) without the project's
//! frame module, to a real daemon flying the real shim; the plant, in the paper's z-up
//! frame, must end at the same physical place: north = +x, east = -y, down = -z, and a
//! yaw towards east (NED +0.5 rad) is paper yaw -0.5 rad. A NED/ENU or FRD/FLU mix-up
//! anywhere between the message and the plant moves the payload elsewhere.

mod common;

use common::{Killed, free_port};

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use link::mav::{self, MavMessage};
use link::{CommandResult, Endpoint, Inbound, Link};

fn spawn(args: &[String], log: &std::path::Path) -> Child {
    let file = std::fs::File::create(log).unwrap();
    Command::new(env!("CARGO_BIN_EXE_scratchteam"))
        .args(args)
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .stdin(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn a_ned_target_is_reached_at_the_same_physical_place() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("scratchteam-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("hover.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"ned_target\"\nteam = \"{}\"\nduration = 30.0\n\
             [initial]\nposition = [0.0, 0.0, 2.0]\nmass = 3.5\n\
             [[reference]]\ntime = 0.0\nposition = [0.0, 0.0, 2.0]\n",
            root.join("config/rectangle.toml").display()
        ),
    )
    .unwrap();
    let (offboard, daemon_gcs, gcs) = (free_port(), free_port(), free_port());
    let s = |x: &str| x.to_string();
    let mut procs = Killed(vec![spawn(
        &[
            s("fly"),
            s("--config"),
            root.join("config/rectangle.toml").display().to_string(),
            s("--gains"),
            root.join("config/rectangle.gains.toml")
                .display()
                .to_string(),
            s("--mavlink"),
            format!("udpin:127.0.0.1:{offboard}"),
            s("--mavlink"),
            format!("udpin:127.0.0.1:{daemon_gcs}"),
            s("--clock"),
            s("link"),
        ],
        &dir.join("daemon.log"),
    )]);
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(spawn(
        &[
            s("sitl"),
            s("--scenario"),
            scenario.display().to_string(),
            s("--lockstep"),
            s("--mavlink"),
            format!("udpout:127.0.0.1:{offboard}"),
            s("--mavlink"),
            format!("udpout:127.0.0.1:{gcs}"),
            s("--out"),
            dir.join("sitl").display().to_string(),
        ],
        &dir.join("sitl.log"),
    ));

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let daemon = Link::connect(&format!("udpout:127.0.0.1:{daemon_gcs}"), 255, 190)
            .await
            .unwrap();
        let target = Endpoint::new(1, link::MAV_COMP_ID_ONBOARD_COMPUTER);
        // Arm (the daemon does the offboard handshake once it has heard the shim's PX4).
        let arm = link::encode::command_long(target, link::Command::Arm(true)).unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        'arm: loop {
            assert!(Instant::now() < deadline, "the daemon never armed");
            daemon.send(&arm).await.unwrap();
            let wait = tokio::time::sleep(Duration::from_millis(500));
            tokio::pin!(wait);
            loop {
                tokio::select! {
                    _ = &mut wait => break,
                    r = daemon.recv() => {
                        let (h, m) = r.unwrap();
                        if let Ok(Inbound::CommandAck(a)) = link::decode::decode(&h, &m)
                            && a.body.result == CommandResult::Accepted {
                                break 'arm;
                            }
                    }
                }
            }
        }
        // The target, as raw LOCAL_NED fields: 1 m north, 2 m east, 2.5 m up, facing
        // 0.5 rad towards east.
        use mav::PositionTargetTypemask as T;
        let msg =
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
                x: 1.0,
                y: 2.0,
                z: -2.5,
                yaw: 0.5,
                type_mask: T::POSITION_TARGET_TYPEMASK_VX_IGNORE
                    | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
                    | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
                    | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
                    | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
                    | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
                    | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
                target_system: 1,
                target_component: link::MAV_COMP_ID_ONBOARD_COMPUTER,
                coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            });
        for _ in 0..3 {
            daemon.send(&msg).await.unwrap();
        }
    });

    // The shim ends the flight after 30 s of sim time and exits.
    let shim = procs.0.last_mut().unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while shim.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the shim did not finish");
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(procs);
    let csv = std::fs::read_to_string(dir.join("sitl/timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let last: Vec<f64> = lines
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let at = |name: &str| last[header.iter().position(|h| *h == name).unwrap()];
    let (x, y, z, yaw) = (at("x"), at("y"), at("z"), at("yaw"));
    assert!(
        (x - 1.0).abs() < 0.1 && (y + 2.0).abs() < 0.1 && (z - 2.5).abs() < 0.1,
        "paper-frame position ({x:.3}, {y:.3}, {z:.3}), expected (1, -2, 2.5)"
    );
    assert!(
        (yaw + 0.5).abs() < 0.05,
        "paper yaw {yaw:.3}, expected -0.5"
    );
    std::fs::remove_dir_all(dir).ok();
}
