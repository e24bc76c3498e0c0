//! The seed inputs of the fuzz target `inbound` (fuzz/): real frames as the daemon's peers
//! send them, one message kind per file, plus short streams (a hover, a tilt through
//! gimbal lock, poses without velocity, clocks going backwards) and frames the link must
//! skip or flag (MAVLink 1, bad CRC, signed with the wrong key, replayed).
//!
//! `cargo test -p link --test fuzz_seeds -- --ignored` rewrites fuzz/corpus/inbound/seed-*
//! (deterministic: the same bytes every time); the other entries of that directory are
//! what the fuzzer found (fuzz/README.md). The non-ignored test checks that every seed
//! still yields the frames it is meant to.
//!
//! Addresses are the daemon's defaults, as the fuzz target assumes: PX4 is 1/1, the daemon
//! 1/191, the mocap bridge system 200 (component 197), the ground station 255/190. The
//! arrival gap the fuzz target derives from a frame is its sequence number x 0.5 ms, so
//! the streams use sequence 10 (5 ms, the control period) and 2 within one burst.

use std::path::PathBuf;

use link::encode::{self, VehicleType};
use link::mav::{self, MavHeader, MavMessage};
use link::*;
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw};
use nalgebra::{UnitQuaternion, Vector3};

/// The fuzz target's signing key (fuzz/fuzz_targets/inbound.rs).
const KEY: [u8; 32] = *b"scratchteam fuzz key, not secret";
/// Signature timestamps of the signed seeds: far in the future (about 2059), so that a
/// fresh replay state accepts the first frame of a stream for decades.
const FUTURE_TS: u64 = 1 << 47;

const PX4: Endpoint = Endpoint::new(1, MAV_COMP_ID_AUTOPILOT1);
const ME: Endpoint = Endpoint::new(1, MAV_COMP_ID_ONBOARD_COMPUTER);
const MOCAP: Endpoint = Endpoint::new(200, 197);
const GCS: Endpoint = Endpoint::new(255, 190);

fn header(from: Endpoint, sequence: u8) -> MavHeader {
    MavHeader {
        system_id: from.system,
        component_id: from.component,
        sequence,
    }
}

fn frame(from: Endpoint, sequence: u8, msg: &MavMessage) -> Vec<u8> {
    frame_bytes(header(from, sequence), msg, None)
}

/// A MAVLink 2 frame signed with `key` at signature timestamp `ts` (link id 0).
fn signed(from: Endpoint, sequence: u8, msg: &MavMessage, key: &[u8; 32], ts: u64) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header(from, sequence), msg);
    raw.signature_timestamp_bytes_mut()
        .copy_from_slice(&ts.to_le_bytes()[..6]);
    *raw.signature_link_id_mut() = 0;
    let mut sig = [0u8; 6];
    raw.calculate_signature(key, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    raw.raw_bytes().to_vec()
}

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

fn attitude(t_us: u64, q: UnitQuaternion<f64>, w: Vector3<f64>) -> MavMessage {
    encode::attitude_quaternion(&AttitudeSample {
        time_us: t_us,
        attitude: q,
        body_rates: w,
    })
}

fn imu(t_us: u64, f: Vector3<f64>, w: Vector3<f64>) -> MavMessage {
    encode::highres_imu(&ImuSample {
        time_us: t_us,
        specific_force_body: f,
        gyro_body: w,
    })
}

fn local(t_us: u64, p: Vector3<f64>, vel: Vector3<f64>) -> MavMessage {
    encode::local_position_ned(&PositionSample {
        time_us: t_us,
        position: p,
        velocity: vel,
    })
}

fn odometry(t_us: u64, p: Vector3<f64>, vel: Vector3<f64>, q: UnitQuaternion<f64>) -> MavMessage {
    encode::odometry(&PoseSample {
        time_us: t_us,
        position: p,
        velocity: Some(vel),
        attitude: q,
        body_rates: Some(v(0.01, -0.02, 0.03)),
    })
}

/// ODOMETRY with velocity and rates unknown (NaN): decodes as a pose without velocity.
fn odometry_no_velocity(t_us: u64, p: Vector3<f64>) -> MavMessage {
    let MavMessage::ODOMETRY(mut d) = odometry(t_us, p, Vector3::zeros(), level()) else {
        unreachable!()
    };
    d.vx = f32::NAN;
    d.vy = f32::NAN;
    d.vz = f32::NAN;
    d.rollspeed = f32::NAN;
    d.pitchspeed = f32::NAN;
    d.yawspeed = f32::NAN;
    MavMessage::ODOMETRY(d)
}

/// ATT_POS_MOCAP (no builder in link: the daemon only receives it). NED position.
fn att_pos_mocap(t_us: u64, ned: [f32; 3]) -> MavMessage {
    MavMessage::ATT_POS_MOCAP(mav::ATT_POS_MOCAP_DATA {
        time_usec: t_us,
        q: [1.0, 0.0, 0.0, 0.0],
        x: ned[0],
        y: ned[1],
        z: ned[2],
        covariance: [f32::NAN; 21],
    })
}

fn level() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3)
}

fn hover_imu(t_us: u64) -> MavMessage {
    imu(t_us, v(0.0, 0.0, 9.81), Vector3::zeros())
}

fn command(c: Command) -> MavMessage {
    encode::command_long(ME, c).unwrap()
}

/// Every seed: (file name without the `seed-` prefix, bytes).
fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let mut s: Vec<(&'static str, Vec<u8>)> = Vec::new();
    let hover = v(0.0, 0.0, 2.0);

    // One message of every kind the daemon reads.
    let t = 1_000_000;
    s.push((
        "attitude",
        frame(PX4, 0, &attitude(t, level(), v(0.1, -0.2, 0.3))),
    ));
    s.push(("imu", frame(PX4, 0, &hover_imu(t))));
    s.push((
        "local-position",
        frame(PX4, 0, &local(t, hover, v(0.1, 0.0, -0.1))),
    ));
    s.push((
        "odometry",
        frame(MOCAP, 0, &odometry(t, hover, v(0.2, 0.0, 0.0), level())),
    ));
    s.push((
        "odometry-no-velocity",
        frame(MOCAP, 0, &odometry_no_velocity(t, hover)),
    ));
    s.push((
        "att-pos-mocap",
        frame(MOCAP, 0, &att_pos_mocap(t, [0.0, 0.0, -2.0])),
    ));
    s.push((
        "heartbeat-px4",
        frame(
            PX4,
            0,
            &encode::heartbeat_px4(VehicleType::Quadrotor, true, 6),
        ),
    ));
    s.push(("heartbeat-gcs", frame(GCS, 0, &encode::heartbeat_gcs())));
    let target = |yaw| ReferenceCmd {
        position: v(3.0, -1.0, 2.5),
        yaw,
    };
    s.push((
        "reference",
        frame(
            GCS,
            0,
            &encode::set_position_target(ME, t, &target(Some(0.5))),
        ),
    ));
    s.push((
        "reference-no-yaw",
        frame(GCS, 0, &encode::set_position_target(ME, t, &target(None))),
    ));
    s.push(("command-arm", frame(GCS, 0, &command(Command::Arm(true)))));
    s.push((
        "command-offboard",
        frame(GCS, 0, &command(Command::SetOffboard)),
    ));
    s.push((
        "command-inject-failure",
        frame(
            GCS,
            0,
            &command(Command::InjectFailure {
                instance: 3,
                off: true,
            }),
        ),
    ));
    s.push((
        "command-latch-u0",
        frame(GCS, 0, &command(Command::LatchU0)),
    ));
    s.push((
        "command-message-interval",
        frame(
            GCS,
            0,
            &command(Command::SetMessageInterval {
                message_id: 105,
                interval: MessageInterval::Micros(5_000),
            }),
        ),
    ));
    s.push((
        "command-ack",
        frame(
            PX4,
            0,
            &encode::command_ack(ME, MAV_CMD_COMPONENT_ARM_DISARM, CommandResult::Accepted)
                .unwrap(),
        ),
    ));
    s.push((
        "named-value",
        frame(ME, 0, &encode::named_value(t, "u3", 4.5).unwrap()),
    ));
    s.push((
        "statustext",
        frame(
            PX4,
            0,
            &encode::statustext(Severity::Warning, "fuzz seed")[0],
        ),
    ));

    // Streams: PX4's three messages and the mocap pose every 5 ms.
    let stream = |n: u64, pose: &dyn Fn(u64) -> (Vector3<f64>, UnitQuaternion<f64>)| {
        let mut b = Vec::new();
        for k in 0..n {
            let t = 1_000_000 + k * 5_000;
            let (p, q) = pose(k);
            let w = v(0.0, 0.4, 0.0);
            b.extend(frame(PX4, 10, &imu(t, q.inverse() * v(0.0, 0.0, 9.81), w)));
            b.extend(frame(PX4, 2, &attitude(t, q, w)));
            b.extend(frame(PX4, 2, &local(t, p, v(0.1, 0.0, 0.0))));
            b.extend(frame(MOCAP, 2, &odometry(t, p, v(0.1, 0.0, 0.0), q)));
        }
        b
    };
    s.push((
        "stream-hover",
        stream(8, &|k| (hover + v(0.0005 * k as f64, 0.0, 0.0), level())),
    ));
    // Pitch 80, 85, 89.9, 90, 90.1 ... degrees: the Euler-rate matrix is singular at 90.
    s.push((
        "stream-gimbal-lock",
        stream(8, &|k| {
            let pitch = [80.0, 85.0, 89.9, 90.0, 90.1, 95.0, 90.0, 89.99][k as usize];
            (
                hover,
                UnitQuaternion::from_euler_angles(0.2, f64::to_radians(pitch), 0.3),
            )
        }),
    ));
    // Mocap only, without velocity: the finite-difference velocity (and its 0.1 s limit).
    let mut b = Vec::new();
    for (k, t) in [0u64, 5_000, 10_000, 10_000, 10_001, 200_000, 205_000]
        .into_iter()
        .enumerate()
    {
        b.extend(frame(
            MOCAP,
            10,
            &odometry_no_velocity(t, hover + v(0.01 * k as f64, 0.0, 0.0)),
        ));
        b.extend(frame(
            MOCAP,
            2,
            &att_pos_mocap(t + 1, [0.0, -0.01 * k as f32, -2.0]),
        ));
    }
    s.push(("stream-mocap-no-velocity", b));
    // Sender clocks going backwards and jumping: the rate derivative restarts.
    let mut b = Vec::new();
    for t in [
        5_000_000u64,
        5_005_000,
        1_000,
        1_001,
        u64::MAX / 2,
        u64::MAX,
        0,
    ] {
        b.extend(frame(
            PX4,
            10,
            &imu(t, v(0.0, 0.0, 9.81), v(1.0, -1.0, 0.5)),
        ));
        b.extend(frame(PX4, 2, &attitude(t, level(), v(1.0, -1.0, 0.5))));
        b.extend(frame(PX4, 2, &local(t, hover, Vector3::zeros())));
    }
    s.push(("stream-clock-jumps", b));
    // The largest values decode accepts.
    let mut b = Vec::new();
    b.extend(frame(
        PX4,
        10,
        &imu(t, v(1000.0, -1000.0, 1000.0), v(100.0, -100.0, 100.0)),
    ));
    // PX4's rates agree with its gyro (the daemon holds an attitude whose rates do not).
    b.extend(frame(
        PX4,
        2,
        &attitude(t, level(), v(100.0, -100.0, 100.0)),
    ));
    b.extend(frame(
        PX4,
        2,
        &local(t, v(1e4, -1e4, 1e4), v(100.0, -100.0, 100.0)),
    ));
    b.extend(frame(
        PX4,
        2,
        &imu(t + 1, v(-1000.0, 1000.0, -1000.0), v(-100.0, 100.0, -100.0)),
    ));
    b.extend(frame(
        PX4,
        2,
        &attitude(t + 1, level(), v(-100.0, 100.0, -100.0)),
    ));
    s.push(("stream-limits", b));
    // A reference, then the arm / offboard sequence of a ground station, between samples.
    let mut b = stream(2, &|_| (hover, level()));
    b.extend(frame(
        GCS,
        2,
        &encode::set_position_target(ME, t, &target(Some(3.0))),
    ));
    b.extend(frame(GCS, 2, &command(Command::SetOffboard)));
    b.extend(frame(GCS, 2, &command(Command::Arm(true))));
    b.extend(stream(2, &|_| (hover, level())));
    s.push(("stream-ground-station", b));

    // What the link skips or flags.
    let one = frame(PX4, 0, &hover_imu(t));
    let mut v1 = MAVLinkV1MessageRaw::new();
    v1.serialize_message(header(PX4, 0), &hover_imu(t));
    s.push(("mavlink1", v1.raw_bytes().to_vec()));
    let mut bad_crc = one.clone();
    *bad_crc.last_mut().unwrap() ^= 0xff;
    bad_crc.extend(&one);
    s.push(("bad-crc-then-good", bad_crc));
    // A MAVLink 2 marker with unsupported incompatibility flags, a MAVLink 1 marker, noise.
    // (A marker with a plausible header would hold the frames after it back until its
    // length is complete: at the end of the bytes they would be lost.)
    let mut noisy = b"\xfd\x09\xf0garbage\xfe\x09".to_vec();
    noisy.extend(&one);
    noisy.extend(&one[..one.len() / 2]);
    s.push(("garbage-frame-truncated", noisy));
    let arm = command(Command::Arm(true));
    s.push(("signed-command", signed(GCS, 0, &arm, &KEY, FUTURE_TS)));
    s.push((
        "signed-wrong-key",
        signed(GCS, 0, &arm, &[7; 32], FUTURE_TS),
    ));
    let mut replay = signed(GCS, 0, &arm, &KEY, FUTURE_TS);
    replay.extend(signed(GCS, 1, &arm, &KEY, FUTURE_TS + 1));
    replay.extend(signed(GCS, 2, &arm, &KEY, FUTURE_TS + 1));
    s.push(("signed-replay", replay));
    let mut b = Vec::new();
    b.extend(signed(PX4, 10, &hover_imu(t), &KEY, FUTURE_TS));
    b.extend(signed(
        PX4,
        2,
        &attitude(t, level(), Vector3::zeros()),
        &KEY,
        FUTURE_TS + 1,
    ));
    b.extend(signed(
        MOCAP,
        2,
        &odometry(t, hover, Vector3::zeros(), level()),
        &KEY,
        FUTURE_TS,
    ));
    s.push(("signed-samples", b));
    s
}

fn corpus_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/inbound")
}

#[test]
#[ignore = "writes fuzz/corpus/inbound/seed-*: run with --ignored to regenerate"]
fn write_fuzz_seeds() {
    let dir = corpus_dir();
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in seeds() {
        std::fs::write(dir.join(format!("seed-{name}")), bytes).unwrap();
    }
}

#[test]
fn seeds_hold_the_frames_they_are_meant_to() {
    for (name, bytes) in seeds() {
        // A fresh replay state per seed, as the fuzz target has per input.
        let signing = SigningConfig::new(KEY, 0);
        let frames: Vec<Received> = parse_frames(&bytes, Some(&signing)).collect();
        let decoded = frames
            .iter()
            .filter(|r| decode(&r.header, &r.message).is_ok())
            .count();
        let status: Vec<SignatureStatus> = frames.iter().map(|r| r.signature).collect();
        match name {
            "mavlink1" => assert!(frames.is_empty(), "{name}: MAVLink 1 is skipped"),
            "bad-crc-then-good" | "garbage-frame-truncated" => {
                assert_eq!(frames.len(), 1, "{name}")
            }
            "signed-wrong-key" => assert_eq!(status, [SignatureStatus::Rejected], "{name}"),
            "signed-replay" => assert_eq!(
                status,
                [
                    SignatureStatus::Verified,
                    SignatureStatus::Verified,
                    SignatureStatus::Replayed
                ],
                "{name}"
            ),
            _ => {
                assert!(!frames.is_empty(), "{name}: no frame");
                assert_eq!(decoded, frames.len(), "{name}: a frame does not decode");
                if name.starts_with("signed") {
                    assert!(
                        status.iter().all(|s| *s == SignatureStatus::Verified),
                        "{name}: {status:?}"
                    );
                }
            }
        }
    }
}
