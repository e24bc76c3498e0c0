//! The check behind the fuzz target `inbound` (fuzz_targets/inbound.rs) and the stable
//! hostile-input tests (crates/daemon/tests/hostile_inbound.rs include this file): hostile
//! bytes through the daemon's whole inbound path, with the daemon's own functions.
//!
//! raw bytes -> `link::parse_frames` (rust-mavlink's frame decoder, CRC, MAVLink 2 only,
//! signature verification with a fixed key: what `Link::recv_frame` does) -> `link::decode`
//! -> `decide::inbound::sensor_sample` + `Sample::store` into a `decide::state::Latest`
//! (what the receive task does) -> after every frame `Estimator::measure` under both
//! clocks (`Clock::Monotonic` and `Clock::Link`) -> `control::BroadcastError::new`, the
//! controller input, against a fixed reference, the first pose (the daemon's initial
//! reference) and the last SET_POSITION_TARGET_LOCAL_NED.
//!
//! Findings: a panic (arithmetic overflow and debug assertions included: the fuzz build
//! has both on), a hang, or a non-finite or out-of-range value in a decoded message, a
//! measurement or a broadcast error. Every decoded message is checked, not only the sensor
//! samples: COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED and NAMED_VALUE_FLOAT too.
//!
//! Arrival times come from the input: a frame arrives `sequence` x 0.5 ms after the
//! previous one (so samples go stale and fresh again on the monotonic clock), and the link
//! clock ticks on PX4's HIGHRES_IMU stamps as in lockstep.

use std::time::{Duration, Instant};

use control::{BroadcastError, Measurement, Reference};
use decide::inbound::{self, Sample};
use decide::options::{Clock, DEFAULT_MOCAP_SYSTEM, DEFAULT_SYSTEM_ID};
use decide::state::{Estimator, Freshness, Inputs, Latest, MAX_INPUT_AGE};
use link::decode::{MAX_POSITION_M, MAX_RATE_RAD_S, MAX_SPECIFIC_FORCE_M_S2, MAX_SPEED_M_S};
use link::{Command, Endpoint, Inbound, SigningConfig};
use nalgebra::{UnitQuaternion, Vector3};

/// The key the signed seed frames are signed with (crates/link/tests/fuzz_seeds.rs):
/// 32 ASCII bytes, not a secret.
pub const KEY: [u8; 32] = *b"scratchteam fuzz key, not secret";
/// The control period of the configs in config/ [s] and the gravity [m/s^2].
const PERIOD_S: f64 = 0.005;
const G: f64 = 9.81;

/// The daemon's defaults: who "me" (PX4's system) and the mocap bridge are, and the
/// estimator's cut-off (what `daemon::FlyOptions::new` starts from).
struct Defaults {
    system_id: u8,
    component_id: u8,
    mocap_system: u8,
    angular_accel_cutoff_hz: f64,
}

const DEFAULTS: Defaults = Defaults {
    system_id: DEFAULT_SYSTEM_ID,
    component_id: link::MAV_COMP_ID_ONBOARD_COMPUTER,
    mocap_system: DEFAULT_MOCAP_SYSTEM,
    angular_accel_cutoff_hz: decide::estimator::DEFAULT_CUTOFF_HZ,
};

/// One estimator as the snapshot task runs it, under one clock.
struct Lane {
    estimator: Estimator,
    freshness: Freshness,
    /// The daemon's initial reference: the first measured pose.
    initial: Option<Reference>,
}

/// What one input reached: for tests that a seed gets as far as it should.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Reached {
    /// Frames out of the frame decoder.
    pub frames: usize,
    /// Of those, messages `link::decode` accepted.
    pub decoded: usize,
    /// Of those, sensor samples stored into `Latest`.
    pub samples: usize,
    /// Measurements (both clocks together), each checked with every reference.
    pub measurements: usize,
}

/// Run `data` through the inbound path; panics on a finding (see the module docs).
pub fn check_inbound_bytes(data: &[u8]) -> Reached {
    let mut reached = Reached::default();
    let opts = &DEFAULTS;
    let me = Endpoint::new(opts.system_id, opts.component_id);
    let lane = |clock| Lane {
        estimator: Estimator::new(opts.angular_accel_cutoff_hz, PERIOD_S, G),
        freshness: Freshness {
            clock,
            max_age: MAX_INPUT_AGE,
        },
        initial: None,
    };
    let mut lanes = [lane(Clock::Monotonic), lane(Clock::Link)];
    let fixed = Reference {
        position: Vector3::new(0.0, 0.0, 2.0),
        yaw: 0.3,
    };
    let mut commanded: Option<Reference> = None;
    let mut latest = Latest::default();
    let start = Instant::now();
    let mut now = start;
    let mut imu_stamp = 0u64;

    // A fresh config per input: its replay state must not carry over between inputs.
    let signing = SigningConfig::new(KEY, 0);
    for frame in link::parse_frames(data, Some(&signing)) {
        reached.frames += 1;
        now += Duration::from_micros(500 * u64::from(frame.header.sequence));
        let Ok(msg) = link::decode(&frame.header, &frame.message) else {
            continue;
        };
        reached.decoded += 1;
        check_inbound(&msg);
        if let Inbound::Reference(r) = &msg {
            commanded = Some(Reference {
                position: r.body.position,
                yaw: r.body.yaw.unwrap_or(fixed.yaw),
            });
        }
        // The receive task stores sensor samples whatever the signature says (only
        // commands and references need one), so every sample goes in here too.
        if let Some(sample) = inbound::sensor_sample(&frame.header, &msg, me, opts.mocap_system) {
            if let Sample::Imu(s) = sample {
                imu_stamp = s.time_us;
            }
            sample.store(&mut latest, now);
            reached.samples += 1;
        }
        for lane in &mut lanes {
            let tick_us = match lane.freshness.clock {
                Clock::Link => imu_stamp,
                // The tick grid of the monotonic clock (its freshness uses instants, as
                // the pose clock's does).
                Clock::Monotonic | Clock::Pose => (now - start).as_micros() as u64 / 5_000 * 5_000,
            };
            let Some(inputs) = lane
                .estimator
                .measure(&latest, &lane.freshness, now, tick_us)
            else {
                continue;
            };
            reached.measurements += 1;
            check_inputs(&inputs);
            let m = &inputs.measurement;
            let initial = *lane.initial.get_or_insert(Reference {
                position: m.position,
                yaw: inputs.yaw,
            });
            for r in [Some(fixed), Some(initial), commanded]
                .into_iter()
                .flatten()
            {
                check_error(&BroadcastError::new(m, &r), m, &r);
            }
        }
    }
    reached
}

fn finite(what: &str, x: f64) {
    assert!(x.is_finite(), "{what} = {x}: not finite");
}

fn vector(what: &str, v: &Vector3<f64>, limit: f64) {
    for x in v.iter() {
        finite(what, *x);
        assert!(x.abs() <= limit, "{what} = {v:?}: beyond {limit}");
    }
}

fn unit(what: &str, q: &UnitQuaternion<f64>) {
    for x in q.coords.iter() {
        finite(what, *x);
    }
    assert!((q.norm() - 1.0).abs() < 1e-9, "{what} = {q:?}: not unit");
}

fn wrapped(what: &str, a: f64) {
    finite(what, a);
    assert!(
        a > -std::f64::consts::PI - 1e-12 && a <= std::f64::consts::PI + 1e-12,
        "{what} = {a}: not in (-pi, pi]"
    );
}

/// What `link::decode` promises: every float finite and within its documented limit
/// (converted to the paper's frame; a body velocity rotated into the world frame may
/// reach sqrt(3) x the per-component limit).
fn check_inbound(msg: &Inbound) {
    let rotated_speed = MAX_SPEED_M_S * 3f64.sqrt();
    match msg {
        Inbound::Attitude(s) => {
            unit("ATTITUDE_QUATERNION attitude", &s.attitude);
            vector("ATTITUDE_QUATERNION rates", &s.body_rates, MAX_RATE_RAD_S);
        }
        Inbound::Imu(s) => {
            vector(
                "HIGHRES_IMU acc",
                &s.specific_force_body,
                MAX_SPECIFIC_FORCE_M_S2,
            );
            vector("HIGHRES_IMU gyro", &s.gyro_body, MAX_RATE_RAD_S);
        }
        Inbound::LocalPosition(s) => {
            vector("LOCAL_POSITION_NED position", &s.position, MAX_POSITION_M);
            vector("LOCAL_POSITION_NED velocity", &s.velocity, MAX_SPEED_M_S);
        }
        Inbound::Pose(p) => {
            vector("pose position", &p.position, MAX_POSITION_M);
            if let Some(v) = &p.velocity {
                vector("pose velocity", v, rotated_speed);
            }
            unit("pose attitude", &p.attitude);
            if let Some(w) = &p.body_rates {
                vector("pose rates", w, MAX_RATE_RAD_S);
            }
        }
        Inbound::Reference(r) => {
            vector(
                "SET_POSITION_TARGET_LOCAL_NED position",
                &r.body.position,
                MAX_POSITION_M,
            );
            if let Some(yaw) = r.body.yaw {
                wrapped("SET_POSITION_TARGET_LOCAL_NED yaw", yaw);
            }
        }
        // Whole numbers only, by construction: nothing here can be non-finite, but every
        // variant is named so that a new one with a float has to be checked here.
        Inbound::Command(c) => match c.body {
            Command::Takeoff { height_mm } => {
                assert!(
                    height_mm.is_none_or(|mm| f64::from(mm) <= link::MAX_TAKEOFF_HEIGHT_M * 1e3),
                    "take-off height {height_mm:?} mm beyond the bound"
                );
            }
            Command::Arm(_)
            | Command::ForceDisarm
            | Command::Land
            | Command::SetOffboard
            | Command::SetMode { .. }
            | Command::InjectFailure { .. }
            | Command::LatchU0
            | Command::SetMessageInterval { .. }
            | Command::Other(_) => {}
        },
        Inbound::Telemetry(t) => finite("NAMED_VALUE_FLOAT value", t.value),
        Inbound::EscRpm(e) => assert!(
            e.rpm.iter().all(|r| *r >= 0),
            "ESC_STATUS rpm {:?}: negative",
            e.rpm
        ),
        Inbound::Heartbeat(_)
        | Inbound::CommandAck(_)
        | Inbound::Status(_)
        | Inbound::Ignored(_) => {}
    }
}

fn check_measurement(m: &Measurement) {
    let all = [
        ("position", &m.position),
        ("velocity", &m.velocity),
        ("euler", &m.euler),
        ("euler_rates", &m.euler_rates),
        ("euler_accel", &m.euler_accel),
    ];
    for (what, v) in all {
        for x in v.iter() {
            finite(what, *x);
        }
    }
    finite("zddot", m.zddot);
}

fn check_inputs(i: &Inputs) {
    check_measurement(&i.measurement);
    wrapped("yaw", i.yaw);
}

fn check_error(e: &BroadcastError, m: &Measurement, r: &Reference) {
    let ok = e.xi.iter().all(|x| x.is_finite())
        && e.zddot_e.is_finite()
        && e.phiddot_e.iter().all(|x| x.is_finite());
    assert!(
        ok,
        "broadcast error {e:?} not finite: measurement {m:?}, reference {r:?}"
    );
}
