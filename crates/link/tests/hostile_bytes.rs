//! Hostile input on the inbound path: raw bytes -> MAVLink frames -> domain types. Random
//! and mutated frames must never panic, and whatever `decode` lets through must be finite
//! (nothing non-finite may reach a controller).

use link::mav::{self, MavHeader, MavMessage};
use link::{Inbound, decode::decode};
use mavlink::MavlinkReader;
use proptest::prelude::*;

/// Every frame the bytes hold, decoded; panics are the test failing.
fn decode_all(bytes: &[u8]) -> Vec<Inbound> {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    loop {
        match reader.read_any_message::<MavMessage>() {
            Ok((header, msg)) => {
                if let Ok(inbound) = decode(&header, &msg) {
                    out.push(inbound);
                }
            }
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => {} // bad CRC, unknown id: skipped, as the link does
        }
    }
    out
}

/// No NaN or infinity anywhere in a decoded value (its Debug form prints every float).
fn assert_finite(inbound: &Inbound) {
    let text = format!("{inbound:?}");
    let bad = text
        .split(|c: char| !c.is_ascii_alphanumeric())
        .any(|token| token == "NaN" || token == "inf");
    assert!(!bad, "{text}");
}

fn frame(msg: &MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    let header = MavHeader {
        system_id: 200,
        component_id: 197,
        sequence: 7,
    };
    mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
    buf
}

/// A float that is often hostile: NaN, infinities, huge, tiny, or ordinary.
fn hostile_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(-1e30f32),
        Just(0.0f32),
        -10.0f32..10.0,
        any::<f32>(),
    ]
}

fn messages() -> impl Strategy<Value = MavMessage> {
    let v = || prop::array::uniform3(hostile_f32());
    let q = || prop::array::uniform4(hostile_f32());
    prop_oneof![
        (v(), v(), q(), v()).prop_map(|(p, vel, q, w)| {
            MavMessage::ODOMETRY(mav::ODOMETRY_DATA {
                x: p[0],
                y: p[1],
                z: p[2],
                vx: vel[0],
                vy: vel[1],
                vz: vel[2],
                q,
                rollspeed: w[0],
                pitchspeed: w[1],
                yawspeed: w[2],
                frame_id: mav::MavFrame::MAV_FRAME_LOCAL_NED,
                child_frame_id: mav::MavFrame::MAV_FRAME_BODY_FRD,
                ..Default::default()
            })
        }),
        (q(), v()).prop_map(|(q, w)| {
            MavMessage::ATTITUDE_QUATERNION(mav::ATTITUDE_QUATERNION_DATA {
                q1: q[0],
                q2: q[1],
                q3: q[2],
                q4: q[3],
                rollspeed: w[0],
                pitchspeed: w[1],
                yawspeed: w[2],
                ..Default::default()
            })
        }),
        (v(), v()).prop_map(|(a, g)| {
            MavMessage::HIGHRES_IMU(mav::HIGHRES_IMU_DATA {
                xacc: a[0],
                yacc: a[1],
                zacc: a[2],
                xgyro: g[0],
                ygyro: g[1],
                zgyro: g[2],
                ..Default::default()
            })
        }),
        (v(), hostile_f32()).prop_map(|(p, yaw)| {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
                x: p[0],
                y: p[1],
                z: p[2],
                yaw,
                coordinate_frame: mav::MavFrame::MAV_FRAME_LOCAL_NED,
                target_system: 1,
                target_component: 191,
                ..Default::default()
            })
        }),
        prop::array::uniform7(hostile_f32()).prop_map(|p| {
            MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
                command: mav::MavCmd::MAV_CMD_INJECT_FAILURE,
                param1: p[0],
                param2: p[1],
                param3: p[2],
                param4: p[3],
                param5: p[4],
                param6: p[5],
                param7: p[6],
                target_system: 1,
                target_component: 191,
                confirmation: 0,
            })
        }),
    ]
}

/// Runs a property on a thread with a large stack: `MavMessage` is a large enum and the
/// strategies hold several of them (debug builds overflow the default test stack).
fn check<S: Strategy + Send + 'static>(strategy: S, test: fn(S::Value)) {
    std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(move || {
            let mut runner = proptest::test_runner::TestRunner::default();
            runner
                .run(&strategy, |v| {
                    test(v);
                    Ok(())
                })
                .unwrap();
        })
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn random_bytes_never_panic() {
    check(prop::collection::vec(any::<u8>(), 0..2048), |bytes| {
        for inbound in decode_all(&bytes) {
            assert_finite(&inbound);
        }
    });
}

#[test]
fn hostile_field_values_are_rejected_or_finite() {
    check(messages(), |msg| {
        for inbound in decode_all(&frame(&msg)) {
            assert_finite(&inbound);
        }
    });
}

#[test]
fn mutated_frames_never_panic() {
    let strategy = (
        messages(),
        prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        prop::collection::vec(any::<u8>(), 0..64),
    );
    check(strategy, |(msg, flips, noise)| {
        let mut bytes = frame(&msg);
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        bytes.extend(noise);
        bytes.extend(frame(&msg));
        for inbound in decode_all(&bytes) {
            assert_finite(&inbound);
        }
    });
}
