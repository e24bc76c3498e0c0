//! The latest-state store the receive tasks write and the tick reads (the source of the
//! broadcast snapshot), and the measurement built from it.

use std::time::{Duration, Instant};

use control::Measurement;
use link::{AttitudeSample, ImuSample, PoseSample, PositionSample};
use nalgebra::Vector3;

use crate::estimator::{RateDerivative, vertical_acceleration};
use crate::options::Clock;

/// A sample with the local instant it was received at.
#[derive(Debug, Clone, Copy)]
pub struct Stamped<T> {
    pub sample: T,
    pub received: Instant,
}

/// What the stamp gate of `inbound` (a sample's stamp may not lead the receive clock)
/// measures a stamp against.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum StampClock {
    /// The receive instant: per stream, the lead of `stamp - received` over its smallest
    /// value so far (the sender's clock offset, with the longest delay seen).
    #[default]
    Receive,
    /// PX4's HIGHRES_IMU stamp (lockstep, `Clock::Link`): other samples may not lead the
    /// newest IMU stamp; the IMU is the clock.
    Imu,
}

impl StampClock {
    pub fn of(clock: Clock) -> Self {
        match clock {
            Clock::Monotonic | Clock::Pose => Self::Receive,
            Clock::Link => Self::Imu,
        }
    }
}

/// Per-stream state of the stamp gate: the smallest `stamp - received` [us] seen, per
/// [`Latest`] stream (attitude, local position, IMU, mocap), since `epoch`.
#[derive(Debug, Clone, Copy, Default)]
pub struct StampAnchors {
    pub clock: StampClock,
    pub epoch: Option<Instant>,
    /// Per stream: the anchor of `stamp - received` [us] and the receive time [us since
    /// `epoch`] it was last moved at (see [`crate::inbound::MAX_ANCHOR_RATE`]).
    pub offset_anchor_us: [Option<(i128, i128)>; 4],
    /// Per stream: a run of stamps far behind the stored ones, not yet believed to be a
    /// sender restart (`crate::inbound::RESTART_CONFIRM`).
    pub restart: [Option<RestartRun>; 4],
}

/// A run of samples whose stamps restarted far behind the stream's stored one.
#[derive(Debug, Clone, Copy)]
pub struct RestartRun {
    /// When its first sample was received.
    pub since: Instant,
    pub last_stamp: u64,
    pub samples: u32,
}

/// Latest value of every input, with sender stamps and receive instants.
#[derive(Debug, Clone, Default)]
pub struct Latest {
    pub mocap: Option<Stamped<PoseSample>>,
    /// Finite-difference velocity of the last two mocap poses, for poses without velocity.
    pub mocap_fd_velocity: Option<Vector3<f64>>,
    pub local: Option<Stamped<PositionSample>>,
    pub attitude: Option<Stamped<AttitudeSample>>,
    pub imu: Option<Stamped<ImuSample>>,
    /// The stamp gate's state.
    pub anchors: StampAnchors,
}

impl Latest {
    /// An empty store whose stamp gate uses the receive clock of `clock`.
    pub fn new(clock: Clock) -> Self {
        Self {
            anchors: StampAnchors {
                clock: StampClock::of(clock),
                ..StampAnchors::default()
            },
            ..Self::default()
        }
    }

    pub fn put_mocap(&mut self, pose: PoseSample, received: Instant) {
        if pose.velocity.is_none() {
            if let Some(prev) = &self.mocap {
                let dt = (pose.time_us as f64 - prev.sample.time_us as f64) * 1e-6;
                if dt > 0.0 && dt <= 0.1 {
                    self.mocap_fd_velocity = Some((pose.position - prev.sample.position) / dt);
                } else if dt != 0.0 {
                    self.mocap_fd_velocity = None;
                }
            }
        } else {
            self.mocap_fd_velocity = None;
        }
        self.mocap = Some(Stamped {
            sample: pose,
            received,
        });
    }
}

/// Which body rates the measurement uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateSource {
    /// ATTITUDE_QUATERNION (PX4's estimate).
    Attitude,
    /// HIGHRES_IMU gyro.
    Gyro,
    /// Mocap ODOMETRY rates.
    Mocap,
}

/// Where the measurement's position came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PositionSource {
    Mocap,
    /// LOCAL_POSITION_NED (mocap stale or absent).
    LocalPosition,
}

/// The measurement of one tick and what it was made of.
#[derive(Debug, Clone, Copy)]
pub struct Inputs {
    pub measurement: Measurement,
    pub position_source: PositionSource,
    pub rate_source: Option<RateSource>,
    /// Receive instant of the pose data used (mocap or LOCAL_POSITION_NED).
    pub pose_received: Instant,
    /// Receive instant of the IMU data used (for zddot), if any.
    pub imu_received: Option<Instant>,
    /// Measured yaw (for the initial reference).
    pub yaw: f64,
}

/// How the tick judges whether a sample is current.
#[derive(Debug, Clone, Copy)]
pub struct Freshness {
    pub clock: Clock,
    /// Older samples are not used.
    pub max_age: Duration,
}

/// Default freshness limit.
pub const MAX_INPUT_AGE: Duration = Duration::from_millis(100);

impl Freshness {
    /// `Clock::Link`: in sender (sim) time against the tick's stamp, since wall time means
    /// nothing in lockstep. `Clock::Monotonic` and `Clock::Pose`: receive instant against now (sender clocks
    /// of PX4 and the mocap differ).
    fn fresh(&self, stamp_us: u64, received: Instant, now: Instant, tick_us: u64) -> bool {
        match self.clock {
            Clock::Link => tick_us.saturating_sub(stamp_us) <= self.max_age.as_micros() as u64,
            Clock::Monotonic | Clock::Pose => {
                now.saturating_duration_since(received) <= self.max_age
            }
        }
    }
}

/// The angular-acceleration estimator with the rate source it is differentiating.
#[derive(Debug, Clone, Copy)]
pub struct Estimator {
    pub derivative: RateDerivative,
    pub source: Option<RateSource>,
    pub g: f64,
}

impl Estimator {
    pub fn new(cutoff_hz: f64, h: f64, g: f64) -> Self {
        Self {
            derivative: RateDerivative::new(cutoff_hz, h),
            source: None,
            g,
        }
    }

    /// Build this tick's measurement. Position, velocity and attitude come from the mocap
    /// when it is current; otherwise position and velocity from LOCAL_POSITION_NED and the
    /// attitude from ATTITUDE_QUATERNION. `None` if there is no current position or attitude.
    pub fn measure(
        &mut self,
        l: &Latest,
        f: &Freshness,
        now: Instant,
        tick_us: u64,
    ) -> Option<Inputs> {
        let ok = |stamp: u64, rx: Instant| f.fresh(stamp, rx, now, tick_us);
        let mocap = l.mocap.filter(|m| ok(m.sample.time_us, m.received));
        let local = l.local.filter(|m| ok(m.sample.time_us, m.received));
        let att = l.attitude.filter(|m| ok(m.sample.time_us, m.received));
        let imu = l.imu.filter(|m| ok(m.sample.time_us, m.received));

        let (position, velocity, attitude, source, pose_received) = match (mocap, local, att) {
            (Some(m), _, _) => {
                let v = m
                    .sample
                    .velocity
                    .or(local.map(|p| p.sample.velocity))
                    .or(l.mocap_fd_velocity)
                    .unwrap_or_else(Vector3::zeros);
                (
                    m.sample.position,
                    v,
                    m.sample.attitude,
                    PositionSource::Mocap,
                    m.received,
                )
            }
            (None, Some(p), Some(a)) => (
                p.sample.position,
                p.sample.velocity,
                a.sample.attitude,
                PositionSource::LocalPosition,
                p.received,
            ),
            _ => return None,
        };

        let rates = if let Some(a) = att {
            Some((RateSource::Attitude, a.sample.time_us, a.sample.body_rates))
        } else if let Some(i) = imu {
            Some((RateSource::Gyro, i.sample.time_us, i.sample.gyro_body))
        } else {
            mocap.and_then(|m| {
                m.sample
                    .body_rates
                    .map(|w| (RateSource::Mocap, m.sample.time_us, w))
            })
        };
        let (omega, omega_dot, rate_source) = match rates {
            Some((src, stamp, w)) => {
                if self.source != Some(src) {
                    self.derivative.reset();
                    self.source = Some(src);
                }
                (w, self.derivative.update(stamp, w), Some(src))
            }
            None => {
                self.derivative.reset();
                self.source = None;
                (Vector3::zeros(), Vector3::zeros(), None)
            }
        };
        let zddot = imu
            .map(|i| vertical_acceleration(&attitude, &i.sample.specific_force_body, self.g))
            .unwrap_or(0.0);
        let measurement =
            Measurement::from_body(position, velocity, &attitude, omega, omega_dot, zddot);
        Some(Inputs {
            measurement,
            position_source: source,
            rate_source,
            pose_received,
            imu_received: imu.map(|i| i.received),
            yaw: measurement.euler.z,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn hover(now: Instant, t_us: u64) -> Latest {
        let mut l = Latest::default();
        l.put_mocap(
            PoseSample {
                time_us: t_us,
                position: Vector3::new(0.0, 0.0, 2.0),
                velocity: Some(Vector3::zeros()),
                attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
                body_rates: None,
            },
            now,
        );
        l.imu = Some(Stamped {
            sample: ImuSample {
                time_us: t_us,
                specific_force_body: Vector3::new(0.0, 0.0, 9.81),
                gyro_body: Vector3::zeros(),
            },
            received: now,
        });
        l
    }

    #[test]
    fn hover_measurement_from_mocap_and_imu() {
        let now = Instant::now();
        let l = hover(now, 1_000_000);
        let mut e = Estimator::new(30.0, 0.005, 9.81);
        let f = Freshness {
            clock: Clock::Link,
            max_age: MAX_INPUT_AGE,
        };
        let i = e.measure(&l, &f, now, 1_000_000).unwrap();
        assert_eq!(i.position_source, PositionSource::Mocap);
        assert_eq!(i.rate_source, Some(RateSource::Gyro));
        assert!((i.measurement.position.z - 2.0).abs() < 1e-12);
        assert!(i.measurement.zddot.abs() < 1e-12);
        assert!((i.yaw - 0.3).abs() < 1e-12);
        // Stale in sim time: nothing usable.
        assert!(e.measure(&l, &f, now, 1_200_000).is_none());
    }

    #[test]
    fn falls_back_to_local_position_and_attitude() {
        let now = Instant::now();
        let mut l = Latest {
            local: Some(Stamped {
                sample: PositionSample {
                    time_us: 10_000,
                    position: Vector3::new(1.0, 2.0, 3.0),
                    velocity: Vector3::new(0.1, 0.0, 0.0),
                },
                received: now,
            }),
            ..Latest::default()
        };
        let f = Freshness {
            clock: Clock::Monotonic,
            max_age: MAX_INPUT_AGE,
        };
        let mut e = Estimator::new(30.0, 0.005, 9.81);
        assert!(e.measure(&l, &f, now, 0).is_none(), "no attitude yet");
        l.attitude = Some(Stamped {
            sample: AttitudeSample {
                time_us: 10_000,
                attitude: UnitQuaternion::identity(),
                body_rates: Vector3::new(0.0, 0.0, 0.2),
            },
            received: now,
        });
        let i = e.measure(&l, &f, now, 0).unwrap();
        assert_eq!(i.position_source, PositionSource::LocalPosition);
        assert_eq!(i.rate_source, Some(RateSource::Attitude));
        assert!((i.measurement.euler_rates.z - 0.2).abs() < 1e-12);
        assert!((i.measurement.velocity.x - 0.1).abs() < 1e-12);
    }

    #[test]
    fn finite_difference_velocity_for_poses_without_velocity() {
        let now = Instant::now();
        let mut l = Latest::default();
        let pose = |t: u64, x: f64| PoseSample {
            time_us: t,
            position: Vector3::new(x, 0.0, 1.0),
            velocity: None,
            attitude: UnitQuaternion::identity(),
            body_rates: None,
        };
        l.put_mocap(pose(0, 0.0), now);
        l.put_mocap(pose(10_000, 0.01), now);
        assert!((l.mocap_fd_velocity.unwrap().x - 1.0).abs() < 1e-9);
        l.put_mocap(pose(10_000, 0.01), now);
        assert!(
            l.mocap_fd_velocity.is_some(),
            "a republished pose keeps the last difference"
        );
    }
}
