//! encode -> decode round trips in the paper frame, and the motor output.

use link::encode::{self, VehicleType};
use link::mav::{MavHeader, MavMessage};
use link::*;
use nalgebra::{UnitQuaternion, Vector3};

fn hdr() -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    }
}

fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
    (a - b).norm() < 1e-5
}

fn attitude() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5)
}

#[test]
fn odometry_round_trip() {
    let pose = PoseSample {
        time_us: 1_234_567,
        position: Vector3::new(1.0, -2.0, 3.0),
        velocity: Some(Vector3::new(0.3, 0.4, -0.5)),
        attitude: attitude(),
        body_rates: Some(Vector3::new(0.01, -0.02, 0.03)),
    };
    let Inbound::Pose(back) = decode(&hdr(), &encode::odometry(&pose)).unwrap() else {
        panic!("not odometry")
    };
    assert_eq!(back.time_us, pose.time_us);
    assert!(close(back.position, pose.position));
    assert!(
        close(back.velocity.unwrap(), pose.velocity.unwrap()),
        "{:?} vs {:?}",
        back.velocity,
        pose.velocity
    );
    assert!(back.attitude.angle_to(&pose.attitude) < 1e-6);
    assert!(close(back.body_rates.unwrap(), pose.body_rates.unwrap()));

    let no_rates = PoseSample {
        body_rates: None,
        ..pose
    };
    let Inbound::Pose(back) = decode(&hdr(), &encode::odometry(&no_rates)).unwrap() else {
        panic!()
    };
    assert_eq!(back.body_rates, None);
}

#[test]
fn sensor_round_trips() {
    let att = AttitudeSample {
        time_us: 5_000,
        attitude: attitude(),
        body_rates: Vector3::new(0.5, -0.25, 1.0),
    };
    let Inbound::Attitude(a) = decode(&hdr(), &encode::attitude_quaternion(&att)).unwrap() else {
        panic!()
    };
    assert_eq!(a.time_us, 5_000);
    assert!(a.attitude.angle_to(&att.attitude) < 1e-6);
    assert!(close(a.body_rates, att.body_rates));

    let imu = ImuSample {
        time_us: 77,
        specific_force_body: Vector3::new(0.1, 0.2, 9.81),
        gyro_body: Vector3::new(-0.1, 0.0, 0.3),
    };
    let Inbound::Imu(i) = decode(&hdr(), &encode::highres_imu(&imu)).unwrap() else {
        panic!()
    };
    assert!(close(i.specific_force_body, imu.specific_force_body));
    assert!(close(i.gyro_body, imu.gyro_body));
    // PX4 sees the specific force at rest as -g along FRD z.
    let MavMessage::HIGHRES_IMU(raw) = encode::highres_imu(&imu) else {
        panic!()
    };
    assert!((raw.zacc + 9.81).abs() < 1e-5);

    let pos = PositionSample {
        time_us: 9_000,
        position: Vector3::new(4.0, 5.0, 6.0),
        velocity: Vector3::new(-1.0, 0.5, 0.25),
    };
    let Inbound::LocalPosition(p) = decode(&hdr(), &encode::local_position_ned(&pos)).unwrap()
    else {
        panic!()
    };
    assert_eq!(p, pos);
}

#[test]
fn reference_round_trip() {
    let r = ReferenceCmd {
        position: Vector3::new(2.0, 1.0, 1.5),
        yaw: Some(0.7),
    };
    let msg = encode::set_position_target(Endpoint::new(1, 191), 10_000, &r);
    let Inbound::Reference(back) = decode(&hdr(), &msg).unwrap() else {
        panic!()
    };
    assert_eq!(back.target, Endpoint::new(1, 191));
    assert!(back.is_for(Endpoint::new(1, 191)));
    assert!(!back.is_for(Endpoint::new(2, 191)));
    assert!(close(back.body.position, r.position));
    assert!((back.body.yaw.unwrap() - 0.7).abs() < 1e-6);
    let r = ReferenceCmd { yaw: None, ..r };
    let msg = encode::set_position_target(Endpoint::new(1, 191), 10_000, &r);
    let Inbound::Reference(back) = decode(&hdr(), &msg).unwrap() else {
        panic!()
    };
    assert_eq!(back.body.yaw, None);
}

#[test]
fn command_round_trips() {
    let target = Endpoint::new(1, 1);
    for c in [
        Command::Arm(true),
        Command::Arm(false),
        Command::SetOffboard,
        Command::InjectFailure {
            instance: 2,
            off: true,
        },
        Command::InjectFailure {
            instance: 0,
            off: false,
        },
        Command::LatchU0,
        Command::SetMessageInterval {
            message_id: 105,
            interval: MessageInterval::Micros(5000),
        },
        Command::SetMessageInterval {
            message_id: 32,
            interval: MessageInterval::Default,
        },
        Command::ForceDisarm,
        Command::Land,
        Command::Takeoff {
            height_mm: Some(1500),
        },
        Command::Takeoff { height_mm: None },
        Command::Other(31011),
    ] {
        let msg = encode::command_long(target, c).unwrap();
        let Inbound::Command(back) = decode(&hdr(), &msg).unwrap() else {
            panic!()
        };
        assert_eq!(back.body, c);
        assert_eq!(back.target, target);
    }
    assert!(encode::command_long(target, Command::Other(9999)).is_err());
}

#[test]
fn stream_requests_at_200_hz() {
    let msgs = encode::request_streams(Endpoint::new(1, 1), encode::DEFAULT_STREAM_RATE_HZ);
    let got: Vec<Command> = msgs
        .iter()
        .map(|m| match decode(&hdr(), m).unwrap() {
            Inbound::Command(c) => c.body,
            other => panic!("{other:?}"),
        })
        .collect();
    let want: Vec<Command> = [31, 105, 32]
        .into_iter()
        .map(|message_id| Command::SetMessageInterval {
            message_id,
            interval: MessageInterval::Micros(5000),
        })
        .collect();
    assert_eq!(got, want);
}

#[test]
fn ack_round_trip() {
    let msg = encode::command_ack(Endpoint::new(255, 190), 420, CommandResult::Denied).unwrap();
    let Inbound::CommandAck(a) = decode(&hdr(), &msg).unwrap() else {
        panic!()
    };
    assert_eq!(a.target, Endpoint::new(255, 190));
    assert_eq!(
        a.body,
        CommandAck {
            command: 420,
            result: CommandResult::Denied
        }
    );
    assert!(encode::command_ack(Endpoint::new(1, 1), 12345, CommandResult::Accepted).is_err());
}

#[test]
fn heartbeats() {
    let Inbound::Heartbeat(h) = decode(&hdr(), &encode::heartbeat_onboard()).unwrap() else {
        panic!()
    };
    assert_eq!((h.mav_type, h.autopilot, h.armed), (18, 8, false));
    assert_eq!(h.px4_main_mode(), None);

    let msg = encode::heartbeat_px4(VehicleType::Quadrotor, true, PX4_MAIN_MODE_OFFBOARD);
    let MavMessage::HEARTBEAT(raw) = &msg else {
        panic!()
    };
    assert_eq!(raw.custom_mode, 6 << 16);
    let Inbound::Heartbeat(h) = decode(&hdr(), &msg).unwrap() else {
        panic!()
    };
    assert!(h.armed && h.is_offboard());
    assert_eq!((h.autopilot, h.mav_type), (12, 2));
    let Inbound::Heartbeat(h) = decode(
        &hdr(),
        &encode::heartbeat_px4(VehicleType::Generic, false, 3),
    )
    .unwrap() else {
        panic!()
    };
    assert!(!h.armed && !h.is_offboard());
    assert_eq!((h.mav_type, h.px4_main_mode()), (0, Some(3)));
}

fn text_of(m: &MavMessage) -> (String, u16, u8) {
    let MavMessage::STATUSTEXT(d) = m else {
        panic!()
    };
    let bytes: Vec<u8> = d.text.iter().copied().take_while(|b| *b != 0).collect();
    (String::from_utf8(bytes).unwrap(), d.id, d.chunk_seq)
}

#[test]
fn statustext_splits_long_text() {
    let short = encode::statustext(Severity::Info, "motor 3 off");
    assert_eq!(short.len(), 1);
    assert_eq!(text_of(&short[0]), ("motor 3 off".into(), 0, 0));

    let long: String = "robot 3 failure injected; u0 re-estimated — ok ".repeat(3);
    let parts = encode::statustext(Severity::Warning, &long);
    assert!(parts.len() >= 3);
    let id = text_of(&parts[0]).1;
    assert_ne!(id, 0);
    let mut joined = String::new();
    for (i, p) in parts.iter().enumerate() {
        let (t, pid, seq) = text_of(p);
        assert_eq!((pid, seq as usize), (id, i));
        assert!(t.len() <= 50);
        joined += &t;
    }
    assert_eq!(joined, long);

    // Exactly 100 bytes: two full chunks and an empty terminator.
    let parts = encode::statustext(Severity::Info, &"x".repeat(100));
    assert_eq!(parts.len(), 3);
    assert_eq!(text_of(&parts[2]).0, "");
}

#[test]
fn telemetry_names() {
    let msgs = encode::robot_telemetry(1000, 3, &[("u", 4.5), ("phi", -0.1)]).unwrap();
    let names: Vec<String> = msgs
        .iter()
        .map(|m| {
            let MavMessage::NAMED_VALUE_FLOAT(d) = m else {
                panic!()
            };
            d.name.to_str().unwrap().to_owned()
        })
        .collect();
    assert_eq!(names, ["u3", "phi3"]);
    assert!(encode::robot_telemetry(0, 12345, &[("thrust", 1.0)]).is_err());
}

#[test]
fn hil_actuator_controls() {
    let cmds = [(0, 0.25), (3, 1.5), (15, -0.2)];
    let msgs = motor_message(
        MotorOutput::HilActuatorControls,
        Endpoint::new(1, 1),
        true,
        &cmds,
        42,
    )
    .unwrap();
    assert_eq!(msgs.len(), 1);
    assert_eq!(link::motor::hil_armed(&msgs[0]), Some(true));
    let back = decode_motor(MotorOutput::HilActuatorControls, &msgs[0]).unwrap();
    // Unlisted channels travel as NaN ("not this sender's") and are not read back.
    assert_eq!(
        back,
        vec![(0, 0.25), (3, 1.0), (15, 0.0)],
        "clamped to [0, 1]"
    );
    match &msgs[0] {
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => assert!(d.controls[7].is_nan()),
        other => panic!("{other:?}"),
    }
    assert!(
        motor_message(
            MotorOutput::HilActuatorControls,
            Endpoint::new(1, 1),
            true,
            &[(16, 0.5)],
            0
        )
        .is_err()
    );
    assert!(
        motor_message(
            MotorOutput::HilActuatorControls,
            Endpoint::new(1, 1),
            true,
            &[(1, f64::NAN)],
            0
        )
        .is_err()
    );
}

#[test]
fn actuator_control_target_groups() {
    let kind = MotorOutput::ActuatorControlTarget { group: 1 };
    let cmds = [(0, 0.5), (7, 0.75), (9, 0.125)];
    let msgs = motor_message(kind, Endpoint::new(1, 1), true, &cmds, 42).unwrap();
    assert_eq!(msgs.len(), 2);
    let groups: Vec<u8> = msgs
        .iter()
        .map(|m| match m {
            MavMessage::SET_ACTUATOR_CONTROL_TARGET(d) => {
                assert_eq!((d.target_system, d.target_component), (1, 1));
                d.group_mlx
            }
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(groups, [1, 2]);
    let mut all: Vec<(u32, f64)> = msgs
        .iter()
        .flat_map(|m| decode_motor(kind, m).unwrap())
        .collect();
    all.sort_by_key(|(c, _)| *c);
    assert_eq!(all, cmds);
    // A message of the other kind, or below the base group, is not ours.
    assert!(decode_motor(MotorOutput::HilActuatorControls, &msgs[0]).is_none());
    assert!(decode_motor(MotorOutput::ActuatorControlTarget { group: 3 }, &msgs[0]).is_none());
}

#[test]
fn thrust_to_commands() {
    let curve = team::thrust::ThrustCurve {
        max_thrust: 10.0,
        factor: 1.0,
    };
    let cmds = link::motor::thrust_commands(&[(2, curve, 2.5), (5, curve, 50.0)]);
    assert_eq!(cmds.len(), 2);
    assert_eq!(cmds[0].0, 2);
    assert!((cmds[0].1 - 0.5).abs() < 1e-12);
    assert_eq!(cmds[1], (5, 1.0));
}

#[test]
fn telemetry_and_statustext_decode() {
    let h = link::mav::MavHeader {
        system_id: 1,
        component_id: 191,
        sequence: 0,
    };
    let msgs = encode::robot_telemetry(2_500_000, 7, &[("u", 3.25)]).unwrap();
    match link::decode(&h, &msgs[0]).unwrap() {
        link::Inbound::Telemetry(t) => {
            assert_eq!(t.name.as_str(), "u7");
            assert_eq!(t.value, 3.25);
            assert_eq!(t.time_ms, 2500);
            assert_eq!(t.from, Endpoint::new(1, 191));
        }
        other => panic!("{other:?}"),
    }
    let msgs = encode::statustext(link::Severity::Warning, "robot 7 motor off");
    match link::decode(&h, &msgs[0]).unwrap() {
        link::Inbound::Status(s) => {
            assert_eq!(s.text.as_str(), "robot 7 motor off");
            assert_eq!(s.severity, link::Severity::Warning);
        }
        other => panic!("{other:?}"),
    }
    let nan = encode::named_value(0, "u1", f64::NAN).unwrap();
    assert!(link::decode(&h, &nan).is_err());
}
