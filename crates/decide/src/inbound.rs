//! The sensor half of the receive path, as pure functions: which decoded messages are
//! sensor samples the daemon uses (PX4's ATTITUDE_QUATERNION, LOCAL_POSITION_NED and
//! HIGHRES_IMU from the autopilot of our own system; the mocap bridge's ODOMETRY and
//! ATT_POS_MOCAP from `mocap_system`), and how they go into the [`Latest`] store.
//!
//! The receive tasks call these for every decoded frame; the fuzz target (fuzz/) and the
//! hostile-input tests call the very same functions, so what they check is the daemon's
//! path from bytes to the controller input, not a copy of it.

use std::time::{Duration, Instant};

use link::mav::MavHeader;
use link::{
    AttitudeSample, Endpoint, ImuSample, Inbound, MAV_COMP_ID_AUTOPILOT1, PoseSample,
    PositionSample,
};
use nalgebra::UnitQuaternion;

use crate::state::{Latest, RestartRun, StampAnchors, StampClock, Stamped};

/// A sensor sample the estimator uses, as it goes into [`Latest`].
#[derive(Debug, Clone, Copy)]
pub enum Sample {
    /// ATTITUDE_QUATERNION from PX4.
    Attitude(AttitudeSample),
    /// LOCAL_POSITION_NED from PX4.
    LocalPosition(PositionSample),
    /// HIGHRES_IMU from PX4 (also the link clock's tick source).
    Imu(ImuSample),
    /// ODOMETRY (with or without velocity) or ATT_POS_MOCAP from the mocap bridge.
    Mocap(PoseSample),
}

/// Whether `h` is the autopilot (PX4) of our own system `me`.
pub fn is_px4(h: &MavHeader, me: Endpoint) -> bool {
    h.system_id == me.system && h.component_id == MAV_COMP_ID_AUTOPILOT1
}

/// The sensor sample `inbound` carries, if it is one the daemon uses from this sender:
/// PX4 samples only from the autopilot of system `me.system`, mocap poses only from
/// `mocap_system`. `None` for anything else (heartbeats, commands, other senders' samples).
pub fn sensor_sample(
    h: &MavHeader,
    inbound: &Inbound,
    me: Endpoint,
    mocap_system: u8,
) -> Option<Sample> {
    match *inbound {
        Inbound::Attitude(s) if is_px4(h, me) => Some(Sample::Attitude(s)),
        Inbound::LocalPosition(s) if is_px4(h, me) => Some(Sample::LocalPosition(s)),
        Inbound::Imu(s) if is_px4(h, me) => Some(Sample::Imu(s)),
        Inbound::Pose(p) if h.system_id == mocap_system => Some(Sample::Mocap(p)),
        _ => None,
    }
}

/// A sample whose stamp is older than the stored one by less than this was overtaken on
/// the way (reordered, a late duplicate) and is dropped; older by more, it may be the
/// first of a sender whose clock restarted, which [`RESTART_CONFIRM`] judges [us].
pub const CLOCK_RESTART_US: u64 = 1_000_000;

/// A sender restart (stamps far behind the stored ones, [`CLOCK_RESTART_US`]) is believed
/// only when its new stamps have run on consistently for this long while the stream's old
/// stamps were silent (docs/security.md): one datagram stamped in the past is held, and so
/// is a forged stream while the genuine sender goes on. Until then every sample of the new
/// run is held as overtaken; the stream goes stale and the failsafe's rules apply.
pub const RESTART_CONFIRM: Duration = Duration::from_millis(500);
/// ... and over at least this many samples of the new run.
pub const RESTART_SAMPLES: u32 = 10;

/// Why [`Sample::store`] did or did not store a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stored {
    Yes,
    /// Older than the stream's stored sample (reordered, a late duplicate).
    Overtaken,
    /// Stamped more than [`MAX_STAMP_LEAD_US`] ahead of the receive clock.
    AheadOfClock,
    /// A mocap position farther from the last one than the team can move.
    PoseJump,
    /// An attitude (mocap or PX4's) turned farther from the last one than the gyro's rate
    /// allows, PX4's reported rates far from the gyro's, or an implausible IMU sample.
    AttitudeJump,
}

impl Stored {
    /// The held and refused outcomes, for counters indexed by [`Stored::index`].
    pub const REFUSED: [Stored; 4] = [
        Stored::Overtaken,
        Stored::AheadOfClock,
        Stored::PoseJump,
        Stored::AttitudeJump,
    ];

    /// The position in [`Stored::REFUSED`]; `None` for [`Stored::Yes`].
    pub fn index(self) -> Option<usize> {
        Self::REFUSED.iter().position(|s| *s == self)
    }

    pub fn reason(self) -> &'static str {
        match self {
            Stored::Yes => "stored",
            Stored::Overtaken => "older than the stored sample",
            Stored::AheadOfClock => "stamped ahead of the receive clock",
            Stored::PoseJump => "position jump",
            Stored::AttitudeJump => "attitude or IMU inconsistent with the gyro or implausible",
        }
    }
}

/// How far a sample's stamp may lead the receive clock [us] (docs/security.md): the
/// newest IMU stamp in lockstep, otherwise the receive instant against the stream's
/// anchor of `stamp - received` (see [`MAX_ANCHOR_RATE`]; network jitter stays well
/// below it).
pub const MAX_STAMP_LEAD_US: i64 = 100_000;
/// How fast a stream's offset anchor may move forward [us of offset per us received].
///
/// The anchor is the largest offset `stamp - received` seen (the sample with the least
/// delay), but it may rise only at this rate: a sender clock running fast is followed (a
/// crystal is off by 50 ppm, this allows 1 000), a pose stamped up to
/// [`MAX_STAMP_LEAD_US`] ahead cannot carry the anchor, and the allowed lead along with
/// it, further than 1 ms per second. A sample that arrives late (the daemon's receive
/// stalled, the network queued it) has a smaller offset and moves nothing, so the
/// on-time samples after a stall pass.
pub const MAX_ANCHOR_RATE: f64 = 1e-3;
/// The fastest the team's reference point moves, for the pose-jump gate [m/s].
pub const MAX_POSE_SPEED_M_S: f64 = 10.0;
/// Position noise allowed on top of the speed bound [m].
pub const POSE_JUMP_M: f64 = 0.1;
/// Rate allowed on top of the measured body rate when bounding an attitude change [rad/s].
pub const RATE_SLACK_RAD_S: f64 = 2.0;
/// Attitude noise allowed on top of the rate bound [rad] (about 3 deg).
pub const ATTITUDE_JUMP_RAD: f64 = 0.05;
/// The jump gates compare with the stored sample when it is at most this much older in
/// sender time [us]; after a longer gap a sample is taken as is (but for the IMU's bounds).
pub const GATE_WINDOW_US: u64 = 200_000;
/// The largest body rate a HIGHRES_IMU sample may report [rad/s] (about 570 deg/s; the
/// team is a rigid payload on several vehicles, its tilt limit is tens of degrees).
pub const MAX_GYRO_RAD_S: f64 = 10.0;
/// The largest angular acceleration between two IMU samples [rad/s^2] ...
pub const MAX_ANGULAR_ACCEL_RAD_S2: f64 = 200.0;
/// ... plus this much rate noise [rad/s].
pub const GYRO_JUMP_RAD_S: f64 = 1.0;
/// The largest specific force a HIGHRES_IMU sample may report [m/s^2] (3 g: hover is 1 g).
pub const MAX_SPECIFIC_FORCE_M_S2: f64 = 29.4;
/// The largest change of specific force between two IMU samples [m/s^2] (vibration
/// included; a forged -40 m/s^2 against the hover's -9.8 is three times that).
pub const FORCE_JUMP_M_S2: f64 = 10.0;

impl Sample {
    fn time_us(&self) -> u64 {
        match self {
            Sample::Attitude(s) => s.time_us,
            Sample::LocalPosition(s) => s.time_us,
            Sample::Imu(s) => s.time_us,
            Sample::Mocap(p) => p.time_us,
        }
    }

    /// The index of its stream in [`crate::state::StampAnchors::offset_anchor_us`].
    fn stream(&self) -> usize {
        match self {
            Sample::Attitude(_) => 0,
            Sample::LocalPosition(_) => 1,
            Sample::Imu(_) => 2,
            Sample::Mocap(_) => 3,
        }
    }

    /// Store into `latest`, received at `received`, unless a gate holds it: older than
    /// the sample of its stream already there (a sender restart only once confirmed, see
    /// [`RESTART_CONFIRM`]), stamped ahead of the receive clock ([`MAX_STAMP_LEAD_US`]), a
    /// pose or attitude jump (see [`MAX_POSE_SPEED_M_S`], [`RATE_SLACK_RAD_S`]) or an
    /// implausible IMU sample ([`MAX_GYRO_RAD_S`], [`MAX_SPECIFIC_FORCE_M_S2`]). A held
    /// sample changes nothing but a restart's confirmation.
    pub fn store(self, latest: &mut Latest, received: Instant) -> Stored {
        let stored = match self {
            Sample::Attitude(_) => latest.attitude.map(|s| (s.sample.time_us, s.received)),
            Sample::LocalPosition(_) => latest.local.map(|s| (s.sample.time_us, s.received)),
            Sample::Imu(_) => latest.imu.map(|s| (s.sample.time_us, s.received)),
            Sample::Mocap(_) => latest.mocap.map(|s| (s.sample.time_us, s.received)),
        };
        let old = stored.map(|(t, _)| t);
        let stamp = self.time_us();
        let mut restarted = false;
        if let Some((old, last_stored)) = stored
            && stamp < old
        {
            if old - stamp <= CLOCK_RESTART_US {
                return Stored::Overtaken;
            }
            if !self.confirm_restart(latest, last_stored, received) {
                return Stored::Overtaken;
            }
            restarted = true;
        }
        let anchors = latest.anchors;
        if !self.within_lead(latest, received, old, restarted) {
            return Stored::AheadOfClock;
        }
        if let Some(held) = self.jump(latest) {
            // A held sample carries no anchor: refused samples stamped ahead would
            // otherwise raise it, and the lead allowed with it, at MAX_ANCHOR_RATE.
            latest.anchors = StampAnchors {
                restart: latest.anchors.restart,
                ..anchors
            };
            return held;
        }
        latest.anchors.restart[self.stream()] = None;
        match self {
            Sample::Attitude(sample) => latest.attitude = Some(Stamped { sample, received }),
            Sample::LocalPosition(sample) => latest.local = Some(Stamped { sample, received }),
            Sample::Imu(sample) => latest.imu = Some(Stamped { sample, received }),
            Sample::Mocap(pose) => latest.put_mocap(pose, received),
        }
        Stored::Yes
    }

    /// A sample stamped far behind the stream's stored one: part of a new run of stamps
    /// (a sender restart), which is believed once it has gone on for [`RESTART_CONFIRM`]
    /// and [`RESTART_SAMPLES`] with rising stamps, no further apart than the gate window,
    /// while the stream stored nothing (its old stamps silent: `last_stored` is before the
    /// run began). A genuine sender that goes on keeps storing and so voids the run.
    fn confirm_restart(
        &self,
        latest: &mut Latest,
        last_stored: Instant,
        received: Instant,
    ) -> bool {
        let stamp = self.time_us();
        let slot = &mut latest.anchors.restart[self.stream()];
        let run = match *slot {
            Some(r)
                if last_stored < r.since
                    && stamp > r.last_stamp
                    && stamp - r.last_stamp <= GATE_WINDOW_US =>
            {
                RestartRun {
                    last_stamp: stamp,
                    samples: r.samples + 1,
                    ..r
                }
            }
            _ => RestartRun {
                since: received,
                last_stamp: stamp,
                samples: 1,
            },
        };
        *slot = Some(run);
        run.samples >= RESTART_SAMPLES
            && received.saturating_duration_since(run.since) >= RESTART_CONFIRM
    }

    /// The stamp gate; records the stream's offset when the sample passes. While the
    /// sender's stamps stand still (`old` is this stamp: PX4 or the shim frozen before
    /// take-off), the anchor follows the offset down, so that it is the offset of the
    /// last frozen sample when the stamps start to move, not of the first one.
    fn within_lead(
        &self,
        latest: &mut Latest,
        received: Instant,
        old: Option<u64>,
        restarted: bool,
    ) -> bool {
        // i128: stamps are any u64 a sender claims; their differences must not overflow.
        let stamp = i128::from(self.time_us());
        let a = &mut latest.anchors;
        match a.clock {
            // Lockstep: the IMU is the clock; its stamps may step forward by at most the
            // gate window (a forged stamp far ahead would stop the genuine ones and move
            // the tick clock), the other streams' may not lead it.
            StampClock::Imu => match (self, latest.imu) {
                (_, None) => true,
                (Sample::Imu(_), Some(imu)) => {
                    restarted
                        || stamp - i128::from(imu.sample.time_us) <= i128::from(GATE_WINDOW_US)
                }
                (_, Some(imu)) => {
                    stamp - i128::from(imu.sample.time_us) <= i128::from(MAX_STAMP_LEAD_US)
                }
            },
            StampClock::Receive => {
                let epoch = *a.epoch.get_or_insert(received);
                let rx_us = received.saturating_duration_since(epoch).as_micros() as i128;
                let offset = stamp - rx_us;
                let slot = &mut a.offset_anchor_us[self.stream()];
                match *slot {
                    Some((anchor, _)) if !restarted && old == Some(self.time_us()) => {
                        if offset < anchor {
                            *slot = Some((offset, rx_us));
                        }
                    }
                    Some((anchor, moved)) if !restarted => {
                        if offset - anchor > i128::from(MAX_STAMP_LEAD_US) {
                            return false;
                        }
                        if offset > anchor {
                            let rise = ((rx_us - moved).max(0) as f64 * MAX_ANCHOR_RATE) as i128;
                            *slot = Some((offset.min(anchor + rise), rx_us));
                        }
                    }
                    _ => *slot = Some((offset, rx_us)),
                }
                true
            }
        }
    }

    /// The jump gates, against the stored sample of the stream when it is recent.
    fn jump(&self, latest: &Latest) -> Option<Stored> {
        let recent = |old: u64| {
            let new = self.time_us();
            (new >= old && new - old <= GATE_WINDOW_US).then(|| (new - old) as f64 * 1e-6)
        };
        // The body rate that bounds an attitude change: the gyro's, the one sensor that
        // measures it (never a rate the attitude or pose sample claims for itself).
        let rate = latest.imu.map_or(0.0, |i| i.sample.gyro_body.norm());
        let turned_too_far =
            |from: &UnitQuaternion<f64>, to: &UnitQuaternion<f64>, dt: f64, w: f64| {
                from.angle_to(to) > (w + RATE_SLACK_RAD_S) * dt + ATTITUDE_JUMP_RAD
            };
        match self {
            Sample::Mocap(p) => {
                let old = latest.mocap?.sample;
                let dt = recent(old.time_us)?;
                if (p.position - old.position).norm() > MAX_POSE_SPEED_M_S * dt + POSE_JUMP_M {
                    return Some(Stored::PoseJump);
                }
                turned_too_far(&old.attitude, &p.attitude, dt, rate).then_some(Stored::AttitudeJump)
            }
            Sample::Attitude(s) => {
                // PX4's rates against the gyro of about the same time.
                if let Some(imu) = latest.imu {
                    let apart = s.time_us.abs_diff(imu.sample.time_us);
                    if apart <= GATE_WINDOW_US / 4
                        && (s.body_rates - imu.sample.gyro_body).norm() > RATE_SLACK_RAD_S
                    {
                        return Some(Stored::AttitudeJump);
                    }
                }
                let old = latest.attitude?.sample;
                let dt = recent(old.time_us)?;
                turned_too_far(&old.attitude, &s.attitude, dt, rate).then_some(Stored::AttitudeJump)
            }
            Sample::Imu(s) => {
                let implausible = s.gyro_body.norm() > MAX_GYRO_RAD_S
                    || s.specific_force_body.norm() > MAX_SPECIFIC_FORCE_M_S2;
                if implausible {
                    return Some(Stored::AttitudeJump);
                }
                let old = latest.imu?.sample;
                let dt = recent(old.time_us)?;
                let spun = (s.gyro_body - old.gyro_body).norm()
                    > MAX_ANGULAR_ACCEL_RAD_S2 * dt + GYRO_JUMP_RAD_S;
                let jolted =
                    (s.specific_force_body - old.specific_force_body).norm() > FORCE_JUMP_M_S2;
                (spun || jolted).then_some(Stored::AttitudeJump)
            }
            Sample::LocalPosition(_) => None,
        }
    }
}

/// [`sensor_sample`] and [`Sample::store`] in one: store `inbound` into `latest` if it is a
/// sensor sample the daemon uses from this sender and no gate holds it; returns whether it
/// was stored.
pub fn store_sample(
    latest: &mut Latest,
    h: &MavHeader,
    inbound: &Inbound,
    received: Instant,
    me: Endpoint,
    mocap_system: u8,
) -> bool {
    match sensor_sample(h, inbound, me, mocap_system) {
        Some(s) => s.store(latest, received) == Stored::Yes,
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::options::Clock;
    use nalgebra::Vector3;

    const ME: Endpoint = Endpoint::new(1, 191);

    fn hdr(system_id: u8, component_id: u8) -> MavHeader {
        MavHeader {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    #[test]
    fn px4_samples_only_from_our_autopilot() {
        let imu = Inbound::Imu(ImuSample {
            time_us: 7,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::zeros(),
        });
        let now = Instant::now();
        let mut l = Latest::default();
        assert!(!store_sample(&mut l, &hdr(2, 1), &imu, now, ME, 200));
        assert!(!store_sample(&mut l, &hdr(1, 191), &imu, now, ME, 200));
        assert!(l.imu.is_none());
        assert!(store_sample(&mut l, &hdr(1, 1), &imu, now, ME, 200));
        assert_eq!(l.imu.unwrap().sample.time_us, 7);
    }

    #[test]
    fn mocap_only_from_the_mocap_system() {
        let m = Inbound::Pose(PoseSample {
            time_us: 10,
            position: Vector3::new(1.0, 2.0, 3.0),
            velocity: None,
            attitude: UnitQuaternion::identity(),
            body_rates: None,
        });
        let now = Instant::now();
        let mut l = Latest::default();
        assert!(!store_sample(&mut l, &hdr(1, 1), &m, now, ME, 200));
        assert!(store_sample(&mut l, &hdr(200, 197), &m, now, ME, 200));
        let pose = l.mocap.unwrap().sample;
        assert_eq!(pose.velocity, None);
        assert_eq!(pose.position, Vector3::new(1.0, 2.0, 3.0));
        assert!(!store_sample(
            &mut l,
            &hdr(1, 1),
            &Inbound::Ignored(2),
            now,
            ME,
            200
        ));
    }

    #[test]
    fn an_overtaken_sample_does_not_replace_a_newer_one() {
        let imu = |t: u64| {
            Sample::Imu(ImuSample {
                time_us: t,
                specific_force_body: Vector3::new(0.0, 0.0, 9.81),
                gyro_body: Vector3::zeros(),
            })
        };
        let now = Instant::now();
        let mut l = Latest::default();
        let later = |us: u64| now + Duration::from_micros(us);
        assert_eq!(imu(50_000).store(&mut l, now), Stored::Yes);
        assert_eq!(
            imu(45_000).store(&mut l, now),
            Stored::Overtaken,
            "reordered"
        );
        assert_eq!(l.imu.unwrap().sample.time_us, 50_000);
        assert_eq!(
            imu(50_000).store(&mut l, now),
            Stored::Yes,
            "a republished stamp is taken"
        );
        assert_eq!(imu(3_000_000).store(&mut l, later(2_950_000)), Stored::Yes);
        // Far older: one datagram does not make a restart ...
        assert_eq!(imu(10).store(&mut l, later(3_000_000)), Stored::Overtaken);
        assert_eq!(l.imu.unwrap().sample.time_us, 3_000_000);
    }

    #[test]
    fn a_sender_restart_is_believed_only_after_its_new_stamps_ran_on_alone() {
        let imu = |t: u64| {
            Sample::Imu(ImuSample {
                time_us: t,
                specific_force_body: Vector3::new(0.0, 0.0, 9.81),
                gyro_body: Vector3::zeros(),
            })
        };
        let t0 = Instant::now();
        let at = |us: u64| t0 + Duration::from_micros(us);
        let mut l = Latest::default();
        // The genuine stream at 100 Hz, stamps 5 s ahead of the receive clock; a forger
        // sends stamps restarted at 0 between its samples for a whole second: never taken.
        for k in 0..100u64 {
            let rx = k * 10_000;
            assert_eq!(imu(5_000_000 + rx).store(&mut l, at(rx)), Stored::Yes);
            assert_eq!(
                imu(rx + 10).store(&mut l, at(rx + 5_000)),
                Stored::Overtaken
            );
        }
        // The sender restarts: its old stamps stop, the new ones run on. Held for
        // RESTART_CONFIRM, then believed.
        let mut taken = None;
        for k in 0..100u64 {
            let rx = 1_000_000 + k * 10_000;
            if imu(k * 10_000).store(&mut l, at(rx)) == Stored::Yes {
                taken.get_or_insert(k);
            }
        }
        assert_eq!(taken, Some(50), "after 0.5 s of the new stamps alone");
        assert_eq!(l.imu.unwrap().sample.time_us, 990_000);
    }

    #[test]
    fn stamps_at_the_ends_of_u64_do_not_overflow_the_stamp_gate() {
        // The fuzz target's finding: stamps near u64::MAX and near 0 on one stream.
        let now = Instant::now();
        for clock in [Clock::Monotonic, Clock::Link] {
            let mut l = Latest::new(clock);
            for t in [u64::MAX, 0, u64::MAX - 1, 1, u64::MAX / 2 + 1, u64::MAX] {
                let _ = pose(t, 0.0, 0.0).store(&mut l, now);
                let _ = Sample::Imu(ImuSample {
                    time_us: t,
                    specific_force_body: Vector3::new(0.0, 0.0, 9.81),
                    gyro_body: Vector3::zeros(),
                })
                .store(&mut l, now);
            }
        }
        // A stamp at the top of u64 is far ahead of PX4's newest IMU, not behind it (as a
        // cast to i64 would have it: -1).
        let mut l = Latest::new(Clock::Link);
        let imu = Sample::Imu(ImuSample {
            time_us: 1_000,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::zeros(),
        });
        assert_eq!(imu.store(&mut l, now), Stored::Yes);
        assert_eq!(
            pose(u64::MAX, 0.0, 0.0).store(&mut l, now),
            Stored::AheadOfClock
        );
    }

    fn pose(t_us: u64, x: f64, roll: f64) -> Sample {
        Sample::Mocap(PoseSample {
            time_us: t_us,
            position: Vector3::new(x, 0.0, 2.0),
            velocity: None,
            attitude: UnitQuaternion::from_euler_angles(roll, 0.0, 0.0),
            body_rates: None,
        })
    }

    #[test]
    fn a_pose_jump_or_an_attitude_jump_is_held() {
        let t0 = Instant::now();
        let at = |us: u64| t0 + Duration::from_micros(us);
        let mut l = Latest::default();
        assert_eq!(pose(0, 0.0, 0.0).store(&mut l, at(0)), Stored::Yes);
        assert_eq!(
            pose(10_000, 0.05, 0.01).store(&mut l, at(10_000)),
            Stored::Yes
        );
        // 1.5 m in 10 ms, and 65 deg of roll in 10 ms with no body rate.
        assert_eq!(
            pose(20_000, 1.55, 0.01).store(&mut l, at(20_000)),
            Stored::PoseJump
        );
        assert_eq!(
            pose(20_000, 0.1, 65f64.to_radians()).store(&mut l, at(20_000)),
            Stored::AttitudeJump
        );
        assert_eq!(
            l.mocap.unwrap().sample.time_us,
            10_000,
            "held: nothing changed"
        );
        assert_eq!(
            pose(20_000, 0.1, 0.02).store(&mut l, at(20_000)),
            Stored::Yes
        );
        // After a gap longer than the gate window the stream starts over.
        assert_eq!(
            pose(500_000, 3.0, 0.5).store(&mut l, at(500_000)),
            Stored::Yes
        );
    }

    #[test]
    fn a_sample_stamped_ahead_of_the_receive_clock_is_refused() {
        let t0 = Instant::now();
        let at = |us: u64| t0 + Duration::from_micros(us);
        let mut l = Latest::default();
        // The sender's clock is 7 s ahead of ours: that is its offset, not a lead.
        assert_eq!(pose(7_000_000, 0.0, 0.0).store(&mut l, at(0)), Stored::Yes);
        assert_eq!(
            pose(7_010_000, 0.0, 0.0).store(&mut l, at(10_000)),
            Stored::Yes
        );
        // The attack: one pose 0.95 s in the future.
        assert_eq!(
            pose(7_970_000, 0.0, 0.0).store(&mut l, at(20_000)),
            Stored::AheadOfClock
        );
        assert_eq!(
            pose(7_030_000, 0.0, 0.0).store(&mut l, at(30_000)),
            Stored::Yes
        );

        // Lockstep: the newest IMU stamp is the clock.
        let mut l = Latest::new(Clock::Link);
        let imu = Sample::Imu(ImuSample {
            time_us: 1_000_000,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::zeros(),
        });
        assert_eq!(imu.store(&mut l, t0), Stored::Yes);
        assert_eq!(pose(1_005_000, 0.0, 0.0).store(&mut l, t0), Stored::Yes);
        assert_eq!(
            pose(1_950_000, 0.0, 0.0).store(&mut l, t0),
            Stored::AheadOfClock
        );
    }

    #[test]
    fn the_samples_after_a_receive_stall_pass_the_stamp_gate() {
        let t0 = Instant::now();
        let at = |us: u64| t0 + Duration::from_micros(us);
        let mut l = Latest::default();
        // 200 Hz, on time, 1 ms of network delay.
        for k in 0..100u64 {
            let t = k * 5_000;
            assert_eq!(pose(t, 0.0, 0.0).store(&mut l, at(t + 1_000)), Stored::Yes);
        }
        // The daemon does not read for 300 ms: the 60 poses sent meanwhile are received
        // in one burst at its end.
        for k in 100..160u64 {
            assert_eq!(
                pose(k * 5_000, 0.0, 0.0).store(&mut l, at(800_000)),
                Stored::Yes
            );
        }
        // On time again: none of these leads the clock.
        for k in 160..400u64 {
            let t = k * 5_000;
            assert_eq!(
                pose(t, 0.0, 0.0).store(&mut l, at(t + 1_000)),
                Stored::Yes,
                "pose {k}"
            );
        }
    }

    #[test]
    fn poses_stamped_just_inside_the_lead_cannot_carry_the_anchor_forward() {
        let t0 = Instant::now();
        let at = |us: u64| t0 + Duration::from_micros(us);
        let mut l = Latest::default();
        assert_eq!(pose(0, 0.0, 0.0).store(&mut l, at(0)), Stored::Yes);
        // For 10 s, every pose claims to be 99 ms ahead of the receive clock, and each
        // is accepted (inside the lead) ...
        let mut lead = 99_000;
        for k in 1..=2_000u64 {
            let rx = k * 5_000;
            assert_eq!(pose(rx + lead, 0.0, 0.0).store(&mut l, at(rx)), Stored::Yes);
        }
        // ... but the anchor rose by at most 1 ms a second: after 10 s the stamp may lead
        // by 100 + 10 ms, not by 2 000 x 99 ms.
        lead = 111_000;
        let rx = 10_005_000;
        assert_eq!(
            pose(rx + lead, 0.0, 0.0).store(&mut l, at(rx)),
            Stored::AheadOfClock
        );
    }

    #[test]
    fn a_sender_clock_that_runs_fast_is_followed() {
        let t0 = Instant::now();
        let at = |us: u64| t0 + Duration::from_micros(us);
        let mut l = Latest::default();
        // 200 ppm fast for an hour: 720 ms ahead at the end, at 20 Hz.
        for k in 0..72_000u64 {
            let rx = k * 50_000;
            let stamp = rx + rx / 5_000;
            assert_eq!(
                pose(stamp, 0.0, 0.0).store(&mut l, at(rx)),
                Stored::Yes,
                "sample {k}"
            );
        }
    }
}
