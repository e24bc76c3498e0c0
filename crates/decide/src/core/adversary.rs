//! A generative adversary on the decision core, for the no-key set-up (docs/security.md's
//! threat table, "no key" column): the [`Bench`] flies to a hover, then for
//! [`ATTACK_MS`] of fake time the genuine PX4 (heartbeats at 1 Hz, attitude, IMU, local
//! position), mocap (poses at 200 Hz) and ground-station streams go through the real
//! inbound gates ([`Sample::store`] on one persistent [`Latest`]) and the core, interleaved
//! with seeded random bursts (0 to 30 inputs per 5 ms tick, up to 6 kHz) of forged inputs
//! from the genuine identities:
//!
//! - PX4 heartbeats with any armed flag, mode, type and status;
//! - PX4 COMMAND_ACKs for any command with any result;
//! - ground-station heartbeats;
//! - attitude, IMU, local-position and mocap samples with any finite field values (up to
//!   `f64::MAX`, attitude any rotation) and a stamp strictly behind the stream's stored one
//!   (overtaken, or more than 1 s behind: a would-be sender restart) or more than
//!   [`MAX_STAMP_LEAD_US`] ahead of the stream's clock (up to `u64::MAX`);
//! - the same samples stamped just after the stored one (where the jump gates judge them)
//!   with values beyond the gates' bounds: a pose jumped or turned too far for the gyro
//!   (with its own rates beyond 10 rad/s), PX4 rates far from the gyro's, an IMU sample
//!   beyond 10 rad/s or 3 g or jolted by more than 10 m/s^2 (see
//!   [`forge_out_of_bounds`]).
//!
//! The property: every forged sample is refused, every genuine one is stored (no
//! lock-out), and the core keeps its hover: no command to PX4 (disarm, mode), no alert, no
//! failsafe event, every snapshot flying with the hover's reference, no robot failed, the
//! motor stream to the same PX4.
//!
//! Not generated, because docs/security.md states them as what a no-key forger can do:
//! samples stamped between the genuine ones or at the stored stamp (the walk within the
//! gates: 0.1 m + 10 m/s x dt per pose, the IMU within its bounds, PX4's local position
//! while mocap is stale), ground-station commands and references (an allowed system id
//! may command), a stop of PX4's own heartbeats for 2.5 s. Nor are the lockstep clock
//! (`Clock::Link`), decode errors, peer moves or the DDS face.
//!
//! `ADVERSARY_CASES` sets the number of seeded cases (default [`CASES`]), `ADVERSARY_SEED`
//! the first seed: `ADVERSARY_CASES=2000 cargo test --workspace --all-features --release
//! --lib -- adversary`.
#![cfg(test)]

use std::time::Instant;

use link::{AttitudeSample, ImuSample, PoseSample, PositionSample};
use nalgebra::{UnitQuaternion, Vector3};

use super::tests::{Bench, PX4_LINK, TICK_MS, px4};
use super::*;
use crate::inbound::{GATE_WINDOW_US, MAX_STAMP_LEAD_US, Sample, Stored};

/// Seeded cases run by default (CI).
const CASES: u64 = 64;
/// Fake time under attack per case [ms].
const ATTACK_MS: u64 = 3_000;
/// The senders' clocks against the bench's (their stamps start elsewhere) [us].
const PX4_EPOCH_US: u64 = 40_000_000;
const MOCAP_EPOCH_US: u64 = 7_000_000;

/// Where the senders' stamps start, by the daemon's clock: on the monotonic clock PX4 and
/// the mocap bridge each have their own; in lockstep the shim stamps every stream on its
/// simulated clock, which is also the tick's.
#[derive(Debug, Clone, Copy)]
struct Epochs {
    px4: u64,
    mocap: u64,
}

impl Epochs {
    fn of(clock: Clock) -> Self {
        match clock {
            Clock::Link => Self {
                px4: PX4_EPOCH_US,
                mocap: PX4_EPOCH_US,
            },
            _ => Self {
                px4: PX4_EPOCH_US,
                mocap: MOCAP_EPOCH_US,
            },
        }
    }
}

/// The first stamp of `sample`'s stream that the stamp gate refuses as ahead, now (fake
/// time `now_ms`): on the monotonic clock the lead past the sender's clock; in lockstep the
/// gate window past the stored IMU stamp for the IMU, the lead past it for the others.
fn ahead(clock: Clock, latest: &Latest, imu: bool, sender_epoch: u64, now_ms: u64) -> u64 {
    let lead = MAX_STAMP_LEAD_US as u64 + 1;
    match clock {
        Clock::Link => {
            let stored = latest.imu.expect("genuine").sample.time_us;
            stored + if imu { GATE_WINDOW_US + 1 } else { lead }
        }
        _ => sender_epoch + now_ms * 1000 + lead,
    }
}

/// splitmix64: a small seeded generator, so that a failing seed replays exactly.
pub(super) struct Rng(pub(super) u64);

impl Rng {
    pub(super) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    pub(super) fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    pub(super) fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A finite value: zero, tiny, huge, the extremes, or a plausible one.
    fn value(&mut self) -> f64 {
        let sign = if self.below(2) == 0 { 1.0 } else { -1.0 };
        sign * match self.below(8) {
            0 => 0.0,
            1 => f64::MIN_POSITIVE,
            2 => f64::MAX,
            3 => 1e300 * self.unit(),
            4 => 1e6 * self.unit(),
            5 => 100.0 * self.unit(),
            6 => 9.81 + self.unit(),
            _ => 3.0 * self.unit(),
        }
    }

    fn vector(&mut self) -> Vector3<f64> {
        Vector3::new(self.value(), self.value(), self.value())
    }

    fn attitude(&mut self) -> UnitQuaternion<f64> {
        let mut angle = || (self.unit() * 2.0 - 1.0) * std::f64::consts::PI;
        UnitQuaternion::from_euler_angles(angle(), angle(), angle())
    }

    /// A stamp outside the window the genuine sender is in: strictly behind `stored`
    /// (anywhere down to 0), or at or beyond `ahead`, the first stamp the stamp gate
    /// refuses (up to `u64::MAX`).
    fn stamp(&mut self, stored: u64, ahead: u64) -> u64 {
        match self.below(6) {
            0 => stored - 1 - self.below(1_000),
            1 => stored - 1_000_001 - self.below(stored - 1_000_001),
            2 => self.below(stored),
            3 => ahead + self.below(1_000),
            4 => ahead + self.below(10_000_000),
            _ => ahead + self.below(u64::MAX - ahead),
        }
    }
}

/// The genuine sensors: a hover at `z`, stamped on the senders' clocks.
fn genuine(now_ms: u64, z: f64, epochs: Epochs) -> [Sample; 4] {
    let px4_us = epochs.px4 + now_ms * 1000;
    [
        Sample::Mocap(PoseSample {
            time_us: epochs.mocap + now_ms * 1000,
            position: Vector3::new(0.0, 0.0, z),
            velocity: Some(Vector3::zeros()),
            attitude: UnitQuaternion::identity(),
            body_rates: Some(Vector3::zeros()),
        }),
        Sample::Imu(ImuSample {
            time_us: px4_us,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::zeros(),
        }),
        Sample::Attitude(AttitudeSample {
            time_us: px4_us,
            attitude: UnitQuaternion::identity(),
            body_rates: Vector3::zeros(),
        }),
        Sample::LocalPosition(PositionSample {
            time_us: px4_us,
            position: Vector3::new(0.0, 0.0, z),
            velocity: Vector3::zeros(),
        }),
    ]
}

/// One forged input; sensor samples are stored through the gates and must be refused.
/// `armed_share`: the share of forged heartbeats saying "armed" (0: a disarm burst).
fn forge(
    b: &mut Bench,
    latest: &mut Latest,
    rng: &mut Rng,
    armed_share: f64,
    clock: Clock,
    now: Instant,
) -> String {
    let (epochs, now_ms) = (Epochs::of(clock), b.now_ms);
    let px4_ahead = |imu: bool, latest: &Latest| ahead(clock, latest, imu, epochs.px4, now_ms);
    let mocap_ahead = ahead(clock, latest, false, epochs.mocap, now_ms);
    if rng.below(2) == 0 {
        return forge_out_of_bounds(latest, rng, now);
    }
    let sample = match rng.below(7) {
        0 => {
            let hb = Heartbeat {
                system: 1,
                component: 1,
                autopilot: rng.next() as u8,
                mav_type: rng.next() as u8,
                base_mode: rng.next() as u8,
                custom_mode: rng.next() as u32,
                system_status: rng.next() as u8,
                armed: rng.unit() < armed_share,
            };
            b.input(Input::Px4Heartbeat { link: PX4_LINK, hb });
            return format!("{hb:?}");
        }
        1 => {
            let command = match rng.below(3) {
                0 => link::MAV_CMD_COMPONENT_ARM_DISARM,
                1 => link::MAV_CMD_DO_SET_MODE,
                _ => rng.next() as u16,
            };
            let result = match rng.below(3) {
                0 => CommandResult::Accepted,
                1 => CommandResult::Failed,
                _ => CommandResult::Denied,
            };
            b.input(Input::Ack(Addressed {
                from: px4(),
                target: Endpoint::new(1, 191),
                body: CommandAck { command, result },
            }));
            return format!("ack {command} {result:?}");
        }
        2 => {
            b.input(Input::GcsHeartbeat { system: 255 });
            return "gcs heartbeat".into();
        }
        3 => {
            let stored = latest.mocap.expect("genuine").sample.time_us;
            let velocity = (rng.below(2) == 0).then(|| rng.vector());
            let body_rates = (rng.below(2) == 0).then(|| rng.vector());
            Sample::Mocap(PoseSample {
                time_us: rng.stamp(stored, mocap_ahead),
                position: rng.vector(),
                velocity,
                attitude: rng.attitude(),
                body_rates,
            })
        }
        4 => Sample::Imu(ImuSample {
            time_us: rng.stamp(
                latest.imu.expect("genuine").sample.time_us,
                px4_ahead(true, latest),
            ),
            specific_force_body: rng.vector(),
            gyro_body: rng.vector(),
        }),
        5 => Sample::Attitude(AttitudeSample {
            time_us: rng.stamp(
                latest.attitude.expect("genuine").sample.time_us,
                px4_ahead(false, latest),
            ),
            attitude: rng.attitude(),
            body_rates: rng.vector(),
        }),
        _ => Sample::LocalPosition(PositionSample {
            time_us: rng.stamp(
                latest.local.expect("genuine").sample.time_us,
                px4_ahead(false, latest),
            ),
            position: rng.vector(),
            velocity: rng.vector(),
        }),
    };
    let stored = sample.store(latest, now);
    assert_ne!(stored, Stored::Yes, "forged sample stored: {sample:?}");
    format!("{sample:?}: {stored:?}")
}

/// A forged sensor sample stamped just after the stream's stored one (inside the window
/// the gates compare in), with a value the gates bound beyond its bound: a pose farther
/// than 10 m/s x dt + 0.1 m or turned more than (gyro + 2 rad/s) dt + 0.05 rad (with its
/// own huge rates), PX4 rates 2 rad/s from the gyro's or an attitude turned as far, an IMU
/// sample beyond 10 rad/s or 3 g or 10 m/s^2 from the last. Every one must be refused.
fn forge_out_of_bounds(latest: &mut Latest, rng: &mut Rng, now: Instant) -> String {
    // At most 105 ms after the stored stamp: the stream's clock + the 100 ms lead.
    let after = |rng: &mut Rng, stored: u64, within: u64| stored + 1 + rng.below(within);
    let far_turn = |rng: &mut Rng| {
        let axis = nalgebra::Unit::new_normalize(Vector3::new(
            rng.unit() + 0.1,
            rng.unit() - 0.5,
            rng.unit() - 0.5,
        ));
        UnitQuaternion::from_axis_angle(&axis, 0.5 + rng.unit() * 2.6)
    };
    let outside = |rng: &mut Rng, bound: f64| {
        let mut v = rng.vector();
        let i = rng.below(3) as usize;
        let sign = if rng.below(2) == 0 { 1.0 } else { -1.0 };
        v[i] = sign * (bound + 0.01 + rng.unit() * 1e3);
        v
    };
    let genuine_z = |latest: &Latest| latest.mocap.expect("genuine").sample.position.z;
    let sample = match rng.below(3) {
        0 => {
            let stored = latest.mocap.expect("genuine").sample.time_us;
            let (position, attitude) = if rng.below(2) == 0 {
                let jump = outside(rng, 2.0);
                (
                    Vector3::new(0.0, 0.0, genuine_z(latest)) + jump,
                    rng.attitude(),
                )
            } else {
                (Vector3::new(0.0, 0.0, genuine_z(latest)), far_turn(rng))
            };
            Sample::Mocap(PoseSample {
                time_us: after(rng, stored, 100_000),
                position,
                velocity: Some(rng.vector()),
                attitude,
                body_rates: Some(outside(rng, 10.0)),
            })
        }
        1 => {
            let stored = latest.attitude.expect("genuine").sample.time_us;
            let (attitude, body_rates) = if rng.below(2) == 0 {
                (UnitQuaternion::identity(), outside(rng, 2.0))
            } else {
                (far_turn(rng), Vector3::zeros())
            };
            Sample::Attitude(AttitudeSample {
                time_us: after(rng, stored, 50_000),
                attitude,
                body_rates,
            })
        }
        _ => {
            let stored = latest.imu.expect("genuine").sample.time_us;
            let (specific_force_body, gyro_body) = match rng.below(3) {
                0 => (Vector3::new(0.0, 0.0, 9.81), outside(rng, 10.0)),
                1 => (outside(rng, 29.4), Vector3::zeros()),
                // 10 m/s^2 and more from the hover's +9.81 up, within 3 g.
                _ => (
                    Vector3::new(0.0, 0.0, -0.7 - rng.unit() * 15.0),
                    Vector3::zeros(),
                ),
            };
            Sample::Imu(ImuSample {
                time_us: after(rng, stored, 100_000),
                specific_force_body,
                gyro_body,
            })
        }
    };
    let stored = sample.store(latest, now);
    assert_ne!(
        stored,
        Stored::Yes,
        "out-of-bounds sample stored: {sample:?}"
    );
    format!("{sample:?}: {stored:?}")
}

/// Flies one seeded case; panics on a breach (with the last forged inputs).
fn attack(seed: u64, clock: Clock) {
    let mut rng = Rng(seed);
    let epochs = Epochs::of(clock);
    let mut b = Bench::with_clock(clock);
    b.tick_epoch_us = epochs.px4;
    b.fly();
    b.follow = true;
    b.run(500);
    let mut latest = Latest::new(clock);
    for s in genuine(b.now_ms, b.z, epochs) {
        assert_eq!(s.store(&mut latest, b.now()), Stored::Yes);
    }
    let hover = b.core.reference.expect("hovering");
    let motor_peer = Some((PX4_LINK, px4()));
    let start = b.log.len();
    // The burst density of this case (0: a quiet case, 1: every tick).
    let density = rng.unit();
    let armed_share = if rng.below(3) == 0 { 0.0 } else { rng.unit() };
    let mut forged = Vec::new();
    let end = b.now_ms + ATTACK_MS;
    while b.now_ms < end {
        b.now_ms += TICK_MS;
        let now = b.now();
        // PX4's heartbeat at 1 Hz (as PX4 sends it), the ground station's at 2 Hz.
        if b.now_ms.is_multiple_of(1000) {
            b.px4_heartbeat();
        }
        if b.now_ms.is_multiple_of(500) {
            b.input(Input::GcsHeartbeat { system: 255 });
        }
        let burst = if rng.unit() < density {
            rng.below(31)
        } else {
            0
        };
        // Forged inputs before, among and after the genuine samples of the tick.
        let split = rng.below(burst + 1);
        for _ in 0..split {
            forged.push(forge(
                &mut b,
                &mut latest,
                &mut rng,
                armed_share,
                clock,
                now,
            ));
        }
        for (i, s) in genuine(b.now_ms, b.z, epochs).into_iter().enumerate() {
            // PX4's local position at 50 Hz, the rest at 200 Hz.
            if i == 3 && !b.now_ms.is_multiple_of(20) {
                continue;
            }
            let stored = s.store(&mut latest, now);
            assert_eq!(
                stored,
                Stored::Yes,
                "seed {seed}: genuine {s:?} locked out at {} ms after {:?}",
                b.now_ms,
                &forged[forged.len().saturating_sub(5)..]
            );
        }
        for _ in split..burst {
            forged.push(forge(
                &mut b,
                &mut latest,
                &mut rng,
                armed_share,
                clock,
                now,
            ));
        }
        b.tick_on(&latest);
        if b.now_ms.is_multiple_of(20) {
            b.input(Input::Housekeeping);
        }
        let breach = breach(&b.log[start..], hover, motor_peer);
        assert!(
            breach.is_none() && b.events().is_empty() && b.core.flying(),
            "seed {seed}: {breach:?}, failsafe {:?} at {} ms after {:?}",
            b.events(),
            b.now_ms,
            &forged[forged.len().saturating_sub(5)..]
        );
        // What was checked is not needed again.
        b.log.truncate(start);
    }
    assert!(
        (b.z - hover.position.z).abs() < 1e-9,
        "seed {seed}: z {}",
        b.z
    );
}

/// The first output that breaks the hover: a command to PX4, an alert, or a snapshot not
/// flying the hover's reference with every robot and the same PX4.
pub(super) fn breach(
    log: &[Output],
    hover: Reference,
    motor_peer: Option<(usize, Endpoint)>,
) -> Option<&Output> {
    log.iter().find(|o| match o {
        Output::Px4Command { .. } | Output::Alert { .. } => true,
        Output::Snapshot(s) => {
            !s.flying
                || s.reference != Some(hover)
                || s.failed != 0
                || s.px4 != motor_peer
                || s.last
        }
        _ => false,
    })
}

pub(super) fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name}={v}: not a number"))
        })
        .unwrap_or(default)
}

#[test]
fn adversary_forged_inputs_outside_the_gates_change_nothing() {
    let first = env("ADVERSARY_SEED", 1);
    for seed in first..first + env("ADVERSARY_CASES", CASES) {
        for clock in [Clock::Monotonic, Clock::Link] {
            if std::panic::catch_unwind(|| attack(seed, clock)).is_err() {
                panic!(
                    "seed {seed} ({clock:?}) broke the property: replay with ADVERSARY_SEED={seed} ADVERSARY_CASES=1"
                );
            }
        }
    }
}

/// The adversary's first find: samples the jump gates refused still moved the stream's
/// stamp anchor (the stamp gate ran first and recorded them), so a stream of refused IMU
/// samples stamped 99 ms ahead raised the anchor by 1 ms a second, and the lead allowed
/// with it: after 3 s a plausible forged sample 100.5 ms ahead of PX4's clock passed.
#[test]
fn adversary_refused_samples_do_not_carry_the_stamp_anchor() {
    let t0 = Instant::now();
    let mut latest = Latest::new(Clock::Monotonic);
    let imu = |time_us: u64, gyro_z: f64| {
        Sample::Imu(ImuSample {
            time_us,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::new(0.0, 0.0, gyro_z),
        })
    };
    for ms in 0..=3_000u64 {
        let now = t0 + std::time::Duration::from_millis(ms);
        let clock = PX4_EPOCH_US + ms * 1000;
        assert_eq!(imu(clock, 0.0).store(&mut latest, now), Stored::Yes);
        // 30 rad/s: within the lead, refused by the IMU's bounds.
        assert_eq!(
            imu(clock + 99_000, 30.0).store(&mut latest, now),
            Stored::AttitudeJump
        );
    }
    let now = t0 + std::time::Duration::from_millis(3_000);
    let ahead = PX4_EPOCH_US + 3_000_000 + MAX_STAMP_LEAD_US as u64 + 500;
    assert_eq!(
        imu(ahead, 0.0).store(&mut latest, now),
        Stored::AheadOfClock
    );
}
