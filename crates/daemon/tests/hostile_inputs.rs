//! Forged sensor and PX4 frames against a flying daemon over real UDP on 127.0.0.1
//! (docs/security.md), each a flight that fell before: a single "disarmed" PX4 heartbeat
//! cut the motors, a pose with 65 deg of roll cut them (tilt rule), an offset pose
//! steered the team, and a pose stamped 0.95 s ahead blanked the real mocap (issue items
//! 2 and 3). Here each is refused or held, counted, and the team keeps hovering.

mod common;

use common::*;
use link::encode::{self, VehicleType};
use link::mav::MavHeader;
use link::{MotorOutput, PoseSample, frame_bytes};
use nalgebra::{UnitQuaternion, Vector3};
use tokio::net::UdpSocket;

/// Robot 3 is on channel 2 in config/l_shape.toml.
const CHANNEL: usize = 2;
/// How far ahead of the last step the forged poses are stamped [us]: 10 steps, within the
/// daemon's 0.1 s bound on stamps ahead of PX4's newest IMU.
const LEAD_US: u64 = 50_000;

fn header(system_id: u8, component_id: u8) -> MavHeader {
    MavHeader {
        system_id,
        component_id,
        sequence: 0,
    }
}

fn pose(time_us: u64, position: Vector3<f64>, roll_deg: f64) -> Vec<u8> {
    let msg = encode::odometry(&PoseSample {
        time_us,
        position,
        velocity: Some(Vector3::zeros()),
        attitude: UnitQuaternion::from_euler_angles(roll_deg.to_radians(), 0.0, 0.0),
        body_rates: None,
    });
    frame_bytes(header(200, 197), &msg, None)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_disarm_and_implausible_poses_do_not_bring_the_team_down() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let daemon = start(options(ports, output, None));
    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect(ports[1]).await;
    gcs.wait_daemon().await;
    gcs.arm().await;
    vehicle.wait_steps(20).await;
    let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();

    // One "disarmed" PX4 heartbeat on the ground-station link: PX4's identity belongs to
    // the link it was first heard on.
    let disarmed = encode::heartbeat_px4(VehicleType::Generic, false, 6);
    s.send_to(
        &frame_bytes(header(1, 1), &disarmed, None),
        ("127.0.0.1", ports[1]),
    )
    .await
    .unwrap();

    // Poses claiming the mocap bridge, on the link the real poses come on (lockstep: the
    // PX4 port), stamped a few steps ahead of the real ones (inside the 0.1 s bound, so
    // that the real pose of the next step cannot overtake them however fast the shim
    // steps): 65 deg of roll, 1.5 m off, then 0.95 s ahead.
    for k in 0..3u64 {
        let t = vehicle.last_motor(0).unwrap().time_us + LEAD_US;
        let level = Vector3::new(0.0, 0.0, 2.0);
        let frames = [
            pose(t, level, 65.0),
            pose(t, Vector3::new(1.5, 0.0, 2.0), 0.0),
            pose(t + 950_000 - LEAD_US, level, 0.0),
        ];
        s.send_to(&frames[k as usize], ("127.0.0.1", ports[0]))
            .await
            .unwrap();
        let at = *vehicle.steps.borrow();
        vehicle.wait_steps(at + 10).await;
    }
    let at = *vehicle.steps.borrow();
    vehicle.wait_steps(at + 40).await;
    let u = vehicle.last_motor(0).unwrap().controls[CHANNEL];
    assert!(u > 0.2, "still hovering: robot 3 at {u}");
    let report = daemon.stop().await;
    assert_eq!(report.rejected_link, 1, "{report:?}");
    assert_eq!(report.held_attitude_jumps, 1, "{report:?}");
    assert_eq!(report.held_pose_jumps, 1, "{report:?}");
    assert_eq!(report.refused_future_stamps, 1, "{report:?}");
    assert_eq!(report.px4_heartbeat_losses, 0);
    assert!(
        report.failsafe_events.is_empty(),
        "{:?}",
        report.failsafe_events
    );
}
