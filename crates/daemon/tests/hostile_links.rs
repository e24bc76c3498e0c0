//! Attacks on the daemon's links over real UDP on 127.0.0.1 (docs/security.md), each one a
//! flight that fell before the peer rule: forged frames from a foreign socket must not
//! divert the motor stream (issue item 1) or the ground station's answers (item 5), and an
//! unsigned malformed command must be refused as unsigned, not decoded and echoed (item 6).

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use common::*;
use link::encode;
use link::mav::{self, MavHeader, MavMessage};
use link::{Command, CommandResult, MotorOutput, SigningConfig, frame_bytes};
use tokio::net::UdpSocket;

fn header(system_id: u8, component_id: u8) -> MavHeader {
    MavHeader {
        system_id,
        component_id,
        sequence: 0,
    }
}

fn unsigned_vehicle() -> daemon::AllowUnsigned {
    daemon::AllowUnsigned {
        px4: true,
        mocap: true,
        gcs: false,
    }
}

fn other_key() -> [u8; 32] {
    let mut k = test_key();
    k[0] ^= 1;
    k
}

/// A socket that counts every datagram the daemon sends it.
async fn attacker() -> (Arc<UdpSocket>, Arc<AtomicU64>, tokio::task::JoinHandle<()>) {
    let s = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let got = Arc::new(AtomicU64::new(0));
    let (rs, g) = (s.clone(), got.clone());
    let task = tokio::spawn(async move {
        let mut buf = [0u8; 512];
        while rs.recv(&mut buf).await.is_ok() {
            g.fetch_add(1, Ordering::Relaxed);
        }
    });
    (s, got, task)
}

/// About `secs` of a flood to `port`: unsigned frames of a stranger and of the ground
/// station's id, and PX4 and ground-station frames signed with another key.
async fn flood(s: &UdpSocket, port: u16, secs: f64) -> u64 {
    let forged = SigningConfig::new(other_key(), 0);
    let frames = [
        frame_bytes(header(9, 9), &encode::heartbeat_onboard(), None),
        frame_bytes(header(255, 190), &encode::heartbeat_gcs(), None),
        frame_bytes(header(1, 1), &encode::heartbeat_onboard(), Some(&forged)),
        frame_bytes(header(255, 190), &encode::heartbeat_gcs(), Some(&forged)),
    ];
    let bursts = (secs * 100.0) as u64;
    let mut sent = 0;
    for _ in 0..bursts {
        for _ in 0..5 {
            for f in &frames {
                s.send_to(f, ("127.0.0.1", port)).await.unwrap();
                sent += 1;
            }
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    sent
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_frames_do_not_divert_the_motor_stream() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.signing_key = Some(write_key_file("divert"));
    // The fake PX4 and mocap do not sign (`--allow-unsigned px4,mocap`).
    opts.allow_unsigned = unsigned_vehicle();
    let daemon = start(opts);
    let vehicle = vehicle(ports[0], ports[2], output, 0).await;
    // Flying, so that the motor stream runs (an idle daemon sends PX4 none).
    let mut gcs = Gcs::connect_with(ports[1], 255, Some(SigningConfig::new(test_key(), 1))).await;
    gcs.wait_daemon().await;
    gcs.arm().await;
    let (s, got, task) = attacker().await;
    let before = vehicle.seen().motors.len();
    let sent = flood(&s, ports[0], 1.0).await;
    let during = vehicle.seen().motors.len() - before;
    tokio::time::sleep(Duration::from_millis(100)).await;
    task.abort();
    assert_eq!(
        got.load(Ordering::Relaxed),
        0,
        "nothing of the daemon's went to the attacker"
    );
    assert!(
        during >= 20,
        "the motor stream kept going to PX4: {during} messages in 1 s"
    );
    let report = daemon.stop().await;
    assert_eq!(report.link_peer_moves, 0, "{report:?}");
    assert!(
        report.rejected_bad_signature >= sent / 2,
        "{} of {sent}",
        report.rejected_bad_signature
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_frames_do_not_blind_the_ground_station() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.signing_key = Some(write_key_file("blind"));
    let daemon = start(opts);
    let _vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect_with(ports[1], 255, Some(SigningConfig::new(test_key(), 1))).await;
    gcs.wait_daemon().await;
    let (s, got, task) = attacker().await;
    flood(&s, ports[1], 0.3).await;
    assert_eq!(
        gcs.command(Command::LatchU0, Duration::from_secs(5)).await,
        Some(CommandResult::Accepted),
        "the ACK reaches the ground station"
    );
    flood(&s, ports[1], 0.2).await;
    gcs.heartbeat().await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    task.abort();
    assert_eq!(got.load(Ordering::Relaxed), 0, "nothing went to the forger");
    let report = daemon.stop().await;
    assert_eq!(report.link_peer_moves, 0, "{report:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unsigned_malformed_command_is_refused_before_decoding() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.signing_key = Some(write_key_file("undecoded"));
    // The fake PX4 and mocap do not sign (`--allow-unsigned px4,mocap`).
    opts.allow_unsigned = unsigned_vehicle();
    let daemon = start(opts);
    let vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect_with(ports[1], 255, Some(SigningConfig::new(test_key(), 1))).await;
    gcs.wait_daemon().await;
    let malformed = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 191,
        command: mav::MavCmd::MAV_CMD_INJECT_FAILURE,
        param1: f32::NAN,
        ..Default::default()
    });
    let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    for _ in 0..3 {
        s.send_to(
            &frame_bytes(header(255, 190), &malformed, None),
            ("127.0.0.1", ports[1]),
        )
        .await
        .unwrap();
    }
    // A signed command after them, so they have all been read when it is answered.
    assert_eq!(
        gcs.command(Command::LatchU0, Duration::from_secs(5)).await,
        Some(CommandResult::Accepted)
    );
    let report = daemon.stop().await;
    assert_eq!(report.decode_errors, 0, "{report:?}");
    assert_eq!(report.rejected_unsigned, 3, "{report:?}");
    let echoed: Vec<String> = vehicle
        .seen()
        .statustext
        .iter()
        .filter(|t| t.contains("input dropped"))
        .cloned()
        .collect();
    assert!(echoed.is_empty(), "{echoed:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_require_signed_an_unsigned_px4_is_not_heard_and_gets_no_motors() {
    let ports = free_ports();
    let mut opts = options(ports, MotorOutput::HilActuatorControls, None);
    opts.require_signed = daemon::RequireSigned {
        px4: true,
        mocap: true,
        gcs: false,
    };
    unsigned_sources_are_not_heard(opts, ports, Some("--require-signed needs a --signing-key"))
        .await;
}

/// With a key every source must sign by default: no --require-signed needed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_key_an_unsigned_px4_is_not_heard_by_default() {
    let ports = free_ports();
    let opts = options(ports, MotorOutput::HilActuatorControls, None);
    unsigned_sources_are_not_heard(opts, ports, None).await;
}

/// Opting a source out of signing and requiring it to sign contradict: refused at start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn allowing_unsigned_what_is_required_signed_is_refused() {
    let ports = free_ports();
    let mut opts = options(ports, MotorOutput::HilActuatorControls, None);
    opts.signing_key = Some(write_key_file(&format!("contradict-{}", ports[0])));
    opts.require_signed.px4 = true;
    opts.allow_unsigned.px4 = true;
    let error = start(opts).outcome().await.unwrap_err();
    assert!(
        error
            .to_string()
            .contains("--require-signed and --allow-unsigned both name px4"),
        "{error:#}"
    );
}

/// The same rule from the team config's `[security] require_signed`, not the option.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_config_requiring_signatures_is_the_same_rule() {
    let ports = free_ports();
    let mut opts = options(ports, MotorOutput::HilActuatorControls, None);
    let dir = std::env::temp_dir().join(format!("daemon-security-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("l_shape_signed.toml");
    let text = std::fs::read_to_string(&opts.config).unwrap()
        + "\n[security]\nrequire_signed = [\"px4\", \"mocap\"]\n";
    std::fs::write(&config, text).unwrap();
    opts.config = config.clone();
    let refused = format!(
        "[security] require_signed in {} needs a --signing-key",
        config.display()
    );
    unsigned_sources_are_not_heard(opts, ports, Some(&refused)).await;
    std::fs::remove_dir_all(&dir).ok();
}

/// With `refused`, `opts` requires PX4 and mocap to sign: without a key the daemon
/// refuses to start (`refused` in the error). With a key an unsigned PX4 and mocap are
/// not heard.
async fn unsigned_sources_are_not_heard(
    mut opts: daemon::FlyOptions,
    ports: [u16; 3],
    refused: Option<&str>,
) {
    let output = opts.output;
    if let Some(refused) = refused {
        let error = start(opts.clone()).outcome().await.unwrap_err();
        assert!(error.to_string().contains(refused), "{error:#}");
    }

    opts.signing_key = Some(write_key_file(&format!("require-{}", ports[0])));
    let daemon = start(opts);
    // The unsigned fake PX4 and mocap (an attacker claiming their ids looks the same).
    let vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect_with(ports[1], 255, Some(SigningConfig::new(test_key(), 1))).await;
    gcs.wait_daemon().await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_ne!(
        gcs.command(Command::Arm(true), Duration::from_secs(2))
            .await,
        Some(CommandResult::Accepted),
        "no signed PX4 heard: no arming"
    );
    assert_eq!(vehicle.seen().motors.len(), 0, "no motor stream to it");
    let report = daemon.stop().await;
    assert!(report.rejected_unsigned >= 5, "{report:?}");
    assert_eq!(report.link_peer_moves, 0);
}
