//! The link faults of every stream the shim carries (docs/sitl.md, "Link faults"): one
//! [`FaultChannel`] per outbound stream and one for the inbound motor messages. Pure: the
//! shim offers packets with its clock's time and sends what is released.

use link::mav::{MavHeader, MavMessage};

use crate::faults::{FaultChannel, FaultConfig, FaultReport, Stream};

/// A received message and the face (address index) it came in on.
#[derive(Clone)]
pub(crate) struct Received {
    pub(crate) face: usize,
    pub(crate) header: MavHeader,
    pub(crate) message: MavMessage,
}

/// The fault channel of every stream (docs/sitl.md, "Link faults"). Outbound streams are
/// faulted once, before the faces: every face gets the same packets.
pub(crate) struct LinkFaults {
    pub(crate) seed: Option<u64>,
    pub(crate) attitude: FaultChannel<MavMessage>,
    pub(crate) local_position: FaultChannel<MavMessage>,
    pub(crate) mocap: FaultChannel<MavMessage>,
    pub(crate) imu: FaultChannel<MavMessage>,
    pub(crate) motors: FaultChannel<Received>,
    /// HIGHRES_IMU goes through untouched (a daemon answering another stamp than the
    /// step's is then worth a warning).
    pub(crate) imu_clean: bool,
}

impl LinkFaults {
    pub(crate) fn new(config: Option<&FaultConfig>) -> Self {
        let seed = config.map_or(0, |c| c.seed);
        let stream = |s: Stream| config.and_then(|c| c.stream(s));
        Self {
            seed: config.map(|c| c.seed),
            attitude: FaultChannel::new(stream(Stream::Attitude), seed, Stream::Attitude),
            local_position: FaultChannel::new(
                stream(Stream::LocalPosition),
                seed,
                Stream::LocalPosition,
            ),
            mocap: FaultChannel::new(stream(Stream::Mocap), seed, Stream::Mocap),
            imu: FaultChannel::new(stream(Stream::Imu), seed, Stream::Imu),
            motors: FaultChannel::new(stream(Stream::Motors), seed, Stream::Motors),
            imu_clean: config.is_none_or(|c| c.is_clean(Stream::Imu)),
        }
    }

    /// The packets of every outbound stream due at `now_us`, in sending order
    /// (ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY, HIGHRES_IMU).
    pub(crate) fn release(&mut self, now_us: u64) -> [Vec<MavMessage>; 4] {
        [
            self.attitude.release(now_us),
            self.local_position.release(now_us),
            self.mocap.release(now_us),
            self.imu.release(now_us),
        ]
    }

    pub(crate) fn next_release_us(&self) -> Option<u64> {
        [
            self.attitude.next_release_us(),
            self.local_position.next_release_us(),
            self.mocap.next_release_us(),
            self.imu.next_release_us(),
            self.motors.next_release_us(),
        ]
        .into_iter()
        .flatten()
        .min()
    }

    pub(crate) fn report(&self, into: &mut FaultReport) {
        into.seed = self.seed;
        into.attitude = self.attitude.counts();
        into.local_position = self.local_position.counts();
        into.mocap = self.mocap.counts();
        into.imu = self.imu.counts();
        into.motors = self.motors.counts();
    }
}
