//! Authenticated commands (docs/security.md): with a signing key the daemon takes
//! COMMAND_LONG / SET_POSITION_TARGET_LOCAL_NED only signed with it and fresh; with or
//! without a key only from the systems of `allowed_systems`. The fake PX4 and mocap stay
//! unsigned (a serial PX4 link usually is).

mod common;

use std::time::Duration;

use common::*;
use link::encode;
use link::{Command, CommandResult, Endpoint, Link, MotorOutput, SigningConfig};

const NO_ACK: Duration = Duration::from_millis(500);
/// Robot 3 is on channel 2 in config/l_shape.toml.
const ROBOT: u32 = 3;
const CHANNEL: usize = 2;

fn fail(off: bool) -> Command {
    Command::InjectFailure {
        instance: ROBOT,
        off,
    }
}

/// The last motor message's command for robot 3, a few steps from now.
async fn robot_command(vehicle: &mut Vehicle) -> f32 {
    let after = *vehicle.steps.borrow();
    vehicle.wait_steps(after + 5).await;
    vehicle.last_motor(0).unwrap().controls[CHANNEL]
}

/// One signed COMMAND_LONG's bytes, as an eavesdropper on the network would capture them.
async fn capture_signed(cmd: Command, link_id: u8) -> Vec<u8> {
    let cap = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let signer = Link::connect_with(
        &format!("udpout:{}", cap.local_addr().unwrap()),
        255,
        190,
        Some(SigningConfig::new(test_key(), link_id)),
    )
    .await
    .unwrap();
    let msg = encode::command_long(Endpoint::new(1, 191), cmd).unwrap();
    signer.send(&msg).await.unwrap();
    let mut buf = vec![0u8; 512];
    let n = tokio::time::timeout(WAIT, cap.recv(&mut buf))
        .await
        .unwrap()
        .unwrap();
    buf.truncate(n);
    buf
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_key_only_signed_fresh_commands_are_obeyed() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.signing_key = Some(write_key_file("obeyed"));
    // The fake vehicle does not sign: this test is about the ground station's commands.
    opts.allow_unsigned = daemon::AllowUnsigned {
        px4: true,
        mocap: true,
        gcs: false,
    };
    let daemon = start(opts);
    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect_with(ports[1], 255, Some(SigningConfig::new(test_key(), 1))).await;
    gcs.wait_daemon().await;
    assert_eq!(
        gcs.arm_result().await,
        Some(CommandResult::Accepted),
        "a signed ARM flies (the unsigned PX4 and mocap are still heard)"
    );
    vehicle.wait_steps(20).await;
    assert!(robot_command(&mut vehicle).await > 0.2, "hovering");

    // Unsigned failure injection from the ground station's own id: no ACK, no effect.
    let mut plain = Gcs::connect_with(ports[1], 255, None).await;
    assert_eq!(plain.command(fail(true), NO_ACK).await, None);
    assert!(
        robot_command(&mut vehicle).await > 0.2,
        "the unsigned command was refused"
    );

    // Signed with another key: refused too.
    let mut other = test_key();
    other[5] ^= 0x40;
    let mut forger = Gcs::connect_with(ports[1], 255, Some(SigningConfig::new(other, 2))).await;
    assert_eq!(forger.command(fail(true), NO_ACK).await, None);
    assert!(robot_command(&mut vehicle).await > 0.2);

    // Signed with the key: ACCEPTED and the robot is off.
    assert_eq!(
        gcs.command(fail(true), Duration::from_secs(5)).await,
        Some(CommandResult::Accepted)
    );
    assert_eq!(robot_command(&mut vehicle).await, 0.0, "robot 3 off");

    // A captured signed restore, sent once (obeyed), then replayed (refused) after the
    // ground station has switched the robot off again.
    let restore = capture_signed(fail(false), 9).await;
    let raw = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    raw.send_to(&restore, ("127.0.0.1", ports[1]))
        .await
        .unwrap();
    let restored = robot_command(&mut vehicle).await;
    assert!(restored > 0.2, "the original restore is obeyed: {restored}");
    assert_eq!(
        gcs.command(fail(true), Duration::from_secs(5)).await,
        Some(CommandResult::Accepted)
    );
    assert_eq!(robot_command(&mut vehicle).await, 0.0);
    raw.send_to(&restore, ("127.0.0.1", ports[1]))
        .await
        .unwrap();
    assert_eq!(
        robot_command(&mut vehicle).await,
        0.0,
        "the replayed restore is refused"
    );
    // The same bytes on the daemon's other link are a replay too (one state per key).
    raw.send_to(&restore, ("127.0.0.1", ports[2]))
        .await
        .unwrap();
    assert_eq!(robot_command(&mut vehicle).await, 0.0);
    // Let the (busy) mocap link's receive task get to it before the report is taken.
    tokio::time::sleep(Duration::from_millis(300)).await;

    let report = daemon.stop().await;
    assert_eq!(report.rejected_unsigned, 1, "{report:?}");
    assert!(report.rejected_bad_signature >= 1, "{report:?}");
    assert_eq!(report.rejected_replay, 2, "{report:?}");
    assert_eq!(report.rejected_system, 0);
    assert_eq!(report.handshakes_completed, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_a_key_only_allowed_systems_are_obeyed() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let opts = options(ports, output, None);
    assert_eq!(opts.allowed_systems, vec![255]);
    let daemon = start(opts);
    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect(ports[1]).await;
    gcs.wait_daemon().await;
    assert_eq!(gcs.arm_result().await, Some(CommandResult::Accepted));
    vehicle.wait_steps(20).await;

    let mut rogue = Gcs::connect_with(ports[1], 42, None).await;
    assert_eq!(rogue.command(fail(true), NO_ACK).await, None);
    assert!(
        robot_command(&mut vehicle).await > 0.2,
        "system 42 is not allowed"
    );
    assert_eq!(
        gcs.command(fail(true), Duration::from_secs(5)).await,
        Some(CommandResult::Accepted)
    );
    assert_eq!(robot_command(&mut vehicle).await, 0.0);

    let report = daemon.stop().await;
    assert_eq!(report.rejected_system, 1, "{report:?}");
    assert_eq!(report.rejected_unsigned, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn allow_list_is_configurable() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.allowed_systems = vec![42];
    let daemon = start(opts);
    let _vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut other = Gcs::connect_with(ports[1], 42, None).await;
    other.wait_daemon().await;
    let mut usual = Gcs::connect(ports[1]).await;
    assert_eq!(usual.command(Command::LatchU0, NO_ACK).await, None);
    assert_eq!(
        other
            .command(Command::LatchU0, Duration::from_secs(5))
            .await,
        Some(CommandResult::Accepted)
    );
    let report = daemon.stop().await;
    assert_eq!(report.rejected_system, 1, "{report:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_malformed_key_file_is_an_error_naming_it() {
    let dir = std::env::temp_dir().join(format!("daemon-badkey-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("short.key");
    std::fs::write(&path, "00112233").unwrap();
    let mut opts = options(free_ports(), MotorOutput::HilActuatorControls, None);
    opts.signing_key = Some(path.clone());
    let daemon = start(opts);
    let err = daemon.outcome().await.unwrap_err();
    let text = format!("{err:#}");
    assert!(text.contains("short.key"), "{text}");
    assert!(text.contains("64 hex"), "{text}");
}
