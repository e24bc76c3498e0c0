//! Hostile input through the daemon's whole inbound path on stable `cargo test`: bytes ->
//! frames -> `link::decode` -> `daemon::inbound` into `Latest` -> `Estimator::measure`
//! (both clocks) -> `BroadcastError`, nothing panics and nothing non-finite reaches the
//! controller input. The check is the fuzz target's own (fuzz/src/lib.rs, included here);
//! this file drives it with proptest (random bytes, streams of real frames with hostile
//! fields, mutated streams) and replays every input of the committed fuzz corpus.
//! crates/link/tests/hostile_bytes.rs covers the link alone.

#[path = "../../../fuzz/src/lib.rs"]
mod harness;

use std::path::PathBuf;

use link::mav::{self, MavHeader, MavMessage};
use link::{Endpoint, SigningConfig, frame_bytes};
use proptest::prelude::*;

/// A float that is usually plausible, sometimes at or past a limit, sometimes not finite.
fn value(scale: f32) -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -scale..scale,
        1 => prop_oneof![
            Just(0.0f32),
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            Just(f32::MAX),
            Just(f32::MIN_POSITIVE),
            Just(1e4f32),
            Just(100.0f32),
            Just(1000.0f32),
            any::<f32>(),
        ],
    ]
}

/// A quaternion [w, x, y, z]: usually a rotation (often near or at gimbal lock), sometimes
/// arbitrary components.
fn quaternion() -> impl Strategy<Value = [f32; 4]> {
    let pitch = prop_oneof![
        -1.6f64..1.6,
        Just(std::f64::consts::FRAC_PI_2),
        Just(-std::f64::consts::FRAC_PI_2),
        // Within 1e-4 rad of it.
        (std::f64::consts::FRAC_PI_2 - 1e-4..std::f64::consts::FRAC_PI_2 + 1e-4),
    ];
    prop_oneof![
        6 => (-3.2f64..3.2, pitch, -3.2f64..3.2).prop_map(|(r, p, y)| {
            let q = nalgebra::UnitQuaternion::from_euler_angles(r, p, y);
            [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
        }),
        1 => prop::array::uniform4(value(1.1)),
    ]
}

/// The plain content of one frame (strategies stay small: the MAVLink message is built in
/// the test body).
#[derive(Debug, Clone)]
enum Msg {
    Attitude([f32; 4], [f32; 3]),
    Imu([f32; 3], [f32; 3]),
    Local([f32; 3], [f32; 3]),
    Odometry([f32; 3], [f32; 4], [f32; 3], [f32; 3], bool),
    AttPosMocap([f32; 3], [f32; 4]),
    Reference([f32; 3], f32, u16),
    Command(u16, [f32; 7]),
    Named(f32),
}

fn msg() -> impl Strategy<Value = Msg> {
    let v3 = |s| prop::array::uniform3(value(s));
    prop_oneof![
        (quaternion(), v3(5.0)).prop_map(|(q, w)| Msg::Attitude(q, w)),
        (v3(30.0), v3(5.0)).prop_map(|(a, w)| Msg::Imu(a, w)),
        (v3(20.0), v3(5.0)).prop_map(|(p, v)| Msg::Local(p, v)),
        (v3(20.0), quaternion(), v3(5.0), v3(5.0), any::<bool>())
            .prop_map(|(p, q, v, w, nan)| Msg::Odometry(p, q, v, w, nan)),
        (v3(20.0), quaternion()).prop_map(|(p, q)| Msg::AttPosMocap(p, q)),
        (v3(20.0), value(7.0), any::<u16>()).prop_map(|(p, y, m)| Msg::Reference(p, y, m)),
        (
            prop::sample::select(vec![400u16, 176, 420, 31010, 511, 22]),
            prop::array::uniform7(value(300.0))
        )
            .prop_map(|(c, p)| Msg::Command(c, p)),
        value(10.0).prop_map(Msg::Named),
    ]
}

/// One frame: its content, the sender (usually the right one), the sequence number (the
/// harness's arrival gap) and the sender's clock step.
fn frame() -> impl Strategy<Value = (Msg, u8, u8, u32)> {
    (
        msg(),
        prop_oneof![8 => Just(0u8), 1 => any::<u8>()],
        prop_oneof![4 => 0u8..=12, 1 => any::<u8>()],
        prop_oneof![8 => 0u32..=10_000, 1 => any::<u32>()],
    )
}

fn to_mav(m: &Msg, t_us: u64) -> MavMessage {
    use mav::MavFrame as F;
    let t_ms = (t_us / 1000) as u32;
    match *m {
        Msg::Attitude(q, w) => MavMessage::ATTITUDE_QUATERNION(mav::ATTITUDE_QUATERNION_DATA {
            time_boot_ms: t_ms,
            q1: q[0],
            q2: q[1],
            q3: q[2],
            q4: q[3],
            rollspeed: w[0],
            pitchspeed: w[1],
            yawspeed: w[2],
            ..Default::default()
        }),
        Msg::Imu(a, w) => MavMessage::HIGHRES_IMU(mav::HIGHRES_IMU_DATA {
            time_usec: t_us,
            xacc: a[0],
            yacc: a[1],
            zacc: a[2] - 9.81,
            xgyro: w[0],
            ygyro: w[1],
            zgyro: w[2],
            ..Default::default()
        }),
        Msg::Local(p, v) => MavMessage::LOCAL_POSITION_NED(mav::LOCAL_POSITION_NED_DATA {
            time_boot_ms: t_ms,
            x: p[0],
            y: p[1],
            z: p[2],
            vx: v[0],
            vy: v[1],
            vz: v[2],
        }),
        Msg::Odometry(p, q, v, w, unknown_velocity) => {
            let (v, w) = if unknown_velocity {
                ([f32::NAN; 3], [f32::NAN; 3])
            } else {
                (v, w)
            };
            MavMessage::ODOMETRY(mav::ODOMETRY_DATA {
                time_usec: t_us,
                frame_id: F::MAV_FRAME_LOCAL_NED,
                child_frame_id: F::MAV_FRAME_BODY_FRD,
                x: p[0],
                y: p[1],
                z: p[2],
                q,
                vx: v[0],
                vy: v[1],
                vz: v[2],
                rollspeed: w[0],
                pitchspeed: w[1],
                yawspeed: w[2],
                ..Default::default()
            })
        }
        Msg::AttPosMocap(p, q) => MavMessage::ATT_POS_MOCAP(mav::ATT_POS_MOCAP_DATA {
            time_usec: t_us,
            q,
            x: p[0],
            y: p[1],
            z: p[2],
            ..Default::default()
        }),
        Msg::Reference(p, yaw, mask) => {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: t_ms,
                target_system: 1,
                target_component: 191,
                coordinate_frame: F::MAV_FRAME_LOCAL_NED,
                // Position always used; yaw used or not; the rest as sent.
                type_mask: mav::PositionTargetTypemask::from_bits_retain(mask & !0b111),
                x: p[0],
                y: p[1],
                z: p[2],
                yaw,
                ..Default::default()
            })
        }
        Msg::Command(c, p) => MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 191,
            command: num_cmd(c),
            confirmation: 0,
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
        }),
        Msg::Named(x) => MavMessage::NAMED_VALUE_FLOAT(mav::NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: t_ms,
            name: "u3".into(),
            value: x,
        }),
    }
}

fn num_cmd(c: u16) -> mav::MavCmd {
    use mav::MavCmd as C;
    match c {
        400 => C::MAV_CMD_COMPONENT_ARM_DISARM,
        176 => C::MAV_CMD_DO_SET_MODE,
        420 => C::MAV_CMD_INJECT_FAILURE,
        31010 => C::MAV_CMD_USER_1,
        511 => C::MAV_CMD_SET_MESSAGE_INTERVAL,
        _ => C::MAV_CMD_NAV_TAKEOFF,
    }
}

/// The sender the daemon listens to for this message: PX4 (1/1), the mocap bridge (200),
/// the ground station (255); `other` != 0 replaces the system id.
fn sender(m: &Msg, other: u8) -> Endpoint {
    let e = match m {
        Msg::Attitude(..) | Msg::Imu(..) | Msg::Local(..) => Endpoint::new(1, 1),
        Msg::Odometry(..) | Msg::AttPosMocap(..) => Endpoint::new(200, 197),
        Msg::Reference(..) | Msg::Command(..) => Endpoint::new(255, 190),
        Msg::Named(..) => Endpoint::new(1, 191),
    };
    if other == 0 {
        e
    } else {
        Endpoint::new(other, e.component)
    }
}

/// The frames as a peer sends them; every fourth frame signed with the harness's key.
fn stream(frames: &[(Msg, u8, u8, u32)]) -> Vec<u8> {
    let key = SigningConfig::new(harness::KEY, 0);
    let mut t_us = 1_000_000u64;
    let mut bytes = Vec::new();
    for (k, (m, other, sequence, dt)) in frames.iter().enumerate() {
        t_us = t_us.wrapping_add(u64::from(*dt));
        let from = sender(m, *other);
        let header = MavHeader {
            system_id: from.system,
            component_id: from.component,
            sequence: *sequence,
        };
        let signing = (k % 4 == 3).then_some(&key);
        bytes.extend(frame_bytes(header, &to_mav(m, t_us), signing));
    }
    bytes
}

/// `f` on a thread with a large stack: unoptimized, proptest's trees of these strategies,
/// rust-mavlink's message parsing and the large `MavMessage` enum overflow the default
/// test-thread stack.
fn big_stack<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(256 << 20)
            .spawn_scoped(s, f)
            .unwrap()
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

/// `test` on 512 cases of `strategy` (shrinking a failure), on a large stack.
fn property<S: Strategy + Send>(strategy: S, test: fn(S::Value)) {
    big_stack(move || {
        let config = ProptestConfig {
            cases: 512,
            ..ProptestConfig::default()
        };
        proptest::test_runner::TestRunner::new(config)
            .run(&strategy, |v| {
                test(v);
                Ok(())
            })
            .unwrap();
    });
}

#[test]
fn random_bytes() {
    property(prop::collection::vec(any::<u8>(), 0..2048), |bytes| {
        harness::check_inbound_bytes(&bytes);
    });
}

#[test]
fn streams_of_hostile_frames() {
    property(prop::collection::vec(frame(), 1..40), |frames| {
        let r = harness::check_inbound_bytes(&stream(&frames));
        assert_eq!(
            r.frames,
            frames.len(),
            "every frame comes out of the decoder"
        );
    });
}

#[test]
fn mutated_streams() {
    let strategy = (
        prop::collection::vec(frame(), 1..24),
        prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
    );
    property(strategy, |(frames, flips, noise)| {
        let mut bytes = stream(&frames);
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        for (at, value) in noise {
            let i = at.index(bytes.len() + 1);
            bytes.insert(i, value);
        }
        harness::check_inbound_bytes(&bytes);
    });
}

fn corpus() -> Vec<(String, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/inbound");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect()
}

/// Every committed corpus input (seeds and what the fuzzer kept) still passes, and the
/// seed streams get as far as the controller input.
#[test]
fn fuzz_corpus_replays_clean() {
    let corpus = corpus();
    assert!(
        corpus.len() >= 20,
        "fuzz/corpus/inbound has {} files",
        corpus.len()
    );
    let mut total = harness::Reached::default();
    for (name, bytes) in &corpus {
        let r = big_stack(|| harness::check_inbound_bytes(bytes));
        if name.starts_with("seed-stream-") {
            assert!(r.measurements > 0, "{name}: no measurement ({r:?})");
        }
        total.frames += r.frames;
        total.decoded += r.decoded;
        total.samples += r.samples;
        total.measurements += r.measurements;
    }
    assert!(total.decoded > 0 && total.samples > 0, "{total:?}");
}
