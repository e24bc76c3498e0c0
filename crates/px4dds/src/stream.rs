//! The motor-stream rule: what goes out to PX4 for one control-loop snapshot.
//!
//! - the OffboardControlMode heartbeat only from the control loop (no tick, no heartbeat:
//!   PX4 leaves offboard after `COM_OF_LOSS_T` when the loop stops, and it has no timeout
//!   on ActuatorMotors itself): on every snapshot before flight, on every
//!   [`FLYING_HEARTBEAT_EVERY`]th while flying;
//! - ActuatorMotors only while flying and PX4's gate is open (offboard with control
//!   allocation off: outside it the motors would fight PX4's allocator);
//! - on the first snapshot that is not flying after flight (a failsafe cut, a disarm, the
//!   stop) or the last one, NaN on every motor once (NaN = motor stopped; only through an
//!   open gate), then nothing ever again.
//!
//! The daemon applies it to each snapshot of its loop, the offboard gate
//! ([`crate::offboard::OffboardGate`]) to each tick between its handshake steps.

use crate::motors::{MotorError, MotorMap, NUM_CONTROLS};

/// While flying, the heartbeat goes with every this many snapshots: 20 Hz at the 200 Hz
/// loop, ten times the 2 Hz PX4 asks for. Each DDS sample costs a wake-up of a DDS thread
/// on both sides; with a heartbeat per snapshot it was half the samples of a lockstep
/// step (docs/performance.md). Before flight every snapshot beats.
pub const FLYING_HEARTBEAT_EVERY: u32 = 10;

/// What to publish for one snapshot, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Publish {
    /// OffboardControlMode with `direct_actuator` ([`crate::wire::offboard_direct_actuator`]).
    Heartbeat,
    /// ActuatorMotors with these controls, answering the sensor sample of this time [µs]
    /// ([`crate::wire::actuator_motors_sampled`]).
    Motors {
        control: [f32; NUM_CONTROLS],
        sample_us: u64,
    },
}

/// The motor-stream rule (pure; the module doc). One per vehicle.
#[derive(Debug, Clone)]
pub struct MotorStream {
    map: MotorMap,
    flown: bool,
    stopped: bool,
    fault: Option<MotorError>,
    /// Flying snapshots since the last heartbeat, modulo [`FLYING_HEARTBEAT_EVERY`].
    since_beat: u32,
}

impl MotorStream {
    pub fn new(map: MotorMap) -> Self {
        Self {
            map,
            flown: false,
            stopped: false,
            fault: None,
            since_beat: 0,
        }
    }

    /// The robot -> motor mapping the commands go through.
    pub fn map(&self) -> &MotorMap {
        &self.map
    }

    /// The stream ended for good (NaN sent or never flown, and the flight over).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// The bad command that stopped the stream with NaN, once (the caller reports it).
    pub fn take_fault(&mut self) -> Option<MotorError> {
        self.fault.take()
    }

    /// One snapshot: `flying`, `last` (the final one), whether PX4's gate is open
    /// (offboard, allocation off), the normalized command of each robot, and the
    /// snapshot's sensor time.
    pub fn snapshot(
        &mut self,
        flying: bool,
        last: bool,
        gate_open: bool,
        commands: &[f32],
        sample_us: u64,
    ) -> Vec<Publish> {
        if self.stopped {
            return Vec::new();
        }
        let nan = Publish::Motors {
            control: [f32::NAN; NUM_CONTROLS],
            sample_us,
        };
        if last || (self.flown && !flying) {
            self.stopped = true;
            return if self.flown && gate_open {
                vec![nan]
            } else {
                Vec::new()
            };
        }
        let mut out = Vec::with_capacity(2);
        if !flying || self.since_beat == 0 {
            out.push(Publish::Heartbeat);
        }
        if flying {
            self.flown = true;
            if gate_open {
                match self.map.controls(commands) {
                    Ok(control) => out.push(Publish::Motors { control, sample_us }),
                    Err(e) => {
                        self.fault = Some(e);
                        self.stopped = true;
                        return vec![nan];
                    }
                }
            }
        }
        self.since_beat = if flying {
            (self.since_beat + 1) % FLYING_HEARTBEAT_EVERY
        } else {
            0
        };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream() -> MotorStream {
        MotorStream::new(MotorMap::new(&[3, 1]).unwrap())
    }

    #[test]
    fn heartbeat_only_before_flight_motors_only_through_the_open_gate() {
        let mut s = stream();
        assert_eq!(
            s.snapshot(false, false, false, &[0.0, 0.0], 0),
            [Publish::Heartbeat]
        );
        assert_eq!(
            s.snapshot(true, false, false, &[0.5, 0.25], 5),
            [Publish::Heartbeat]
        );
        // The second flying snapshot: no heartbeat (every 10th), the motors.
        let out = s.snapshot(true, false, true, &[0.5, 0.25], 10);
        let [Publish::Motors { control, sample_us }] = &out[..] else {
            panic!("{out:?}")
        };
        assert_eq!((control[2], control[0], *sample_us), (0.5, 0.25, 10));
        assert!(control[1].is_nan(), "a slot nobody drives is stopped");
    }

    #[test]
    fn flying_beats_every_tenth_snapshot_and_before_flight_every_one() {
        let mut s = stream();
        let beats = |out: &[Publish]| out.iter().filter(|p| **p == Publish::Heartbeat).count();
        let before: usize = (0..5)
            .map(|k| beats(&s.snapshot(false, false, false, &[0.0, 0.0], k)))
            .sum();
        assert_eq!(before, 5);
        let flying: Vec<usize> = (0..25)
            .map(|k| beats(&s.snapshot(true, false, true, &[0.5, 0.25], 5 + k)))
            .collect();
        let at: Vec<usize> = (0..25).filter(|&k| flying[k] == 1).collect();
        assert_eq!(
            at,
            [0, 10, 20],
            "the first flying snapshot, then every 10th"
        );
        assert_eq!(FLYING_HEARTBEAT_EVERY, 10);
    }

    #[test]
    fn after_flight_one_nan_then_silence() {
        let mut s = stream();
        s.snapshot(true, false, true, &[0.5, 0.25], 5);
        let out = s.snapshot(false, false, true, &[0.0, 0.0], 10);
        assert!(
            matches!(&out[..], [Publish::Motors { control, .. }] if control.iter().all(|c| c.is_nan())),
            "{out:?}"
        );
        assert!(s.stopped());
        assert!(s.snapshot(false, false, true, &[0.0, 0.0], 15).is_empty());
        assert!(s.snapshot(true, false, true, &[0.1, 0.1], 20).is_empty());
    }

    #[test]
    fn the_last_snapshot_ends_the_stream_and_nan_only_if_flown() {
        let mut s = stream();
        assert!(s.snapshot(false, true, true, &[0.0, 0.0], 0).is_empty());
        assert!(s.stopped());
        let mut s = stream();
        s.snapshot(true, false, true, &[0.5, 0.25], 5);
        assert_eq!(s.snapshot(true, true, true, &[0.5, 0.25], 10).len(), 1);
    }

    #[test]
    fn a_bad_command_stops_with_nan() {
        let mut s = stream();
        let out = s.snapshot(true, false, true, &[f32::NAN, 0.25], 5);
        assert!(matches!(&out[..], [Publish::Motors { control, .. }] if control[2].is_nan()));
        assert!(s.stopped());
        assert!(matches!(
            s.take_fault(),
            Some(MotorError::NotFinite { robot: 0, .. })
        ));
        assert!(s.take_fault().is_none(), "reported once");
    }
}
