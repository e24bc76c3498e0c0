//! The sensor half of the receive path, as pure functions: which decoded messages are
//! sensor samples the daemon uses (PX4's ATTITUDE_QUATERNION, LOCAL_POSITION_NED and
//! HIGHRES_IMU from the autopilot of our own system; the mocap bridge's ODOMETRY and
//! ATT_POS_MOCAP from `mocap_system`), and how they go into the [`Latest`] store.
//!
//! The receive tasks call these for every decoded frame; the fuzz target (fuzz/) and the
//! hostile-input tests call the very same functions, so what they check is the daemon's
//! path from bytes to the controller input, not a copy of it.

use std::time::Instant;

use link::mav::MavHeader;
use link::{
    AttitudeSample, Endpoint, ImuSample, Inbound, MAV_COMP_ID_AUTOPILOT1, PoseSample,
    PositionSample,
};

use crate::state::{Latest, Stamped};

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
/// the way (reordered, a late duplicate) and is dropped; older by more, the sender's clock
/// restarted and it is taken [us].
pub const CLOCK_RESTART_US: u64 = 1_000_000;

/// Whether a sample stamped `new` replaces one stamped `old`.
fn replaces(old: Option<u64>, new: u64) -> bool {
    old.is_none_or(|old| new >= old || old - new > CLOCK_RESTART_US)
}

impl Sample {
    fn time_us(&self) -> u64 {
        match self {
            Sample::Attitude(s) => s.time_us,
            Sample::LocalPosition(s) => s.time_us,
            Sample::Imu(s) => s.time_us,
            Sample::Mocap(p) => p.time_us,
        }
    }

    /// Store into `latest`, received at `received`, unless it is older than the sample of
    /// its stream already there (see [`CLOCK_RESTART_US`]). Returns whether it was stored.
    pub fn store(self, latest: &mut Latest, received: Instant) -> bool {
        let old = match self {
            Sample::Attitude(_) => latest.attitude.map(|s| s.sample.time_us),
            Sample::LocalPosition(_) => latest.local.map(|s| s.sample.time_us),
            Sample::Imu(_) => latest.imu.map(|s| s.sample.time_us),
            Sample::Mocap(_) => latest.mocap.map(|s| s.sample.time_us),
        };
        if !replaces(old, self.time_us()) {
            return false;
        }
        match self {
            Sample::Attitude(sample) => latest.attitude = Some(Stamped { sample, received }),
            Sample::LocalPosition(sample) => latest.local = Some(Stamped { sample, received }),
            Sample::Imu(sample) => latest.imu = Some(Stamped { sample, received }),
            Sample::Mocap(pose) => latest.put_mocap(pose, received),
        }
        true
    }
}

/// [`sensor_sample`] and [`Sample::store`] in one: store `inbound` into `latest` if it is a
/// sensor sample the daemon uses from this sender; returns whether it was.
pub fn store_sample(
    latest: &mut Latest,
    h: &MavHeader,
    inbound: &Inbound,
    received: Instant,
    me: Endpoint,
    mocap_system: u8,
) -> bool {
    match sensor_sample(h, inbound, me, mocap_system) {
        Some(s) => {
            s.store(latest, received);
            true
        }
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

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
        assert!(imu(50_000).store(&mut l, now));
        assert!(!imu(45_000).store(&mut l, now), "reordered: dropped");
        assert_eq!(l.imu.unwrap().sample.time_us, 50_000);
        assert!(
            imu(50_000).store(&mut l, now),
            "a republished stamp is taken"
        );
        assert!(imu(3_000_000).store(&mut l, now));
        // Far older: the sender restarted its clock.
        assert!(imu(10).store(&mut l, now));
        assert_eq!(l.imu.unwrap().sample.time_us, 10);
    }
}
