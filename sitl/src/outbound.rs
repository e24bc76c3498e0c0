//! What the PX4 face and the mocap bridge send, built from the plant's state: the state
//! streams of one step, the PX4 heartbeat, and the stamps read back from messages (the
//! telemetry for standard clients is `px4_face`'s). Pure:
//! the shim decides when and to which face (all frame conversion is in `link::encode`).

use link::encode::{self, VehicleType};
use link::mav::MavMessage;
use link::{AttitudeSample, ImuSample, PoseSample, PositionSample};

use crate::vehicle::Vehicle;

/// Sim time [s] as a MAVLink stamp [us].
pub(crate) fn stamp_us(t: f64) -> u64 {
    (t * 1e6).round().max(0.0) as u64
}

/// The heartbeat's state bits of `v`.
pub(crate) fn heartbeat_bits(v: &Vehicle) -> u8 {
    let mut bits = 0;
    if v.armed {
        bits |= HB_ARMED;
    }
    if v.offboard {
        bits |= HB_OFFBOARD;
    }
    bits
}

pub(crate) const HB_ARMED: u8 = 1;
pub(crate) const HB_OFFBOARD: u8 = 2;

/// The PX4 heartbeat of a multirotor of `rotors` rotors in the state `state`
/// ([`heartbeat_bits`]): OFFBOARD or HOLD, armed or not.
pub(crate) fn heartbeat(state: u8, rotors: usize) -> MavMessage {
    let v = Vehicle {
        armed: state & HB_ARMED != 0,
        offboard: state & HB_OFFBOARD != 0,
    };
    let (main, sub) = v.mode();
    encode::heartbeat_px4_mode(VehicleType::Multirotor(rotors), v.armed, main, sub)
}

/// The state messages of one step at `t_us`, for the streams `enabled` (ATTITUDE_QUATERNION,
/// LOCAL_POSITION_NED, ODOMETRY, HIGHRES_IMU): in that order.
pub(crate) fn state_messages(
    t_us: u64,
    m: &sim::Measurement,
    enabled: [bool; 4],
) -> [Option<MavMessage>; 4] {
    let [att, pos, mocap, imu] = enabled;
    let attitude = att.then(|| {
        encode::attitude_quaternion(&AttitudeSample {
            time_us: t_us,
            attitude: m.attitude,
            body_rates: m.body_rates,
        })
    });
    let position = pos.then(|| {
        encode::local_position_ned(&PositionSample {
            time_us: t_us,
            position: m.position,
            velocity: m.velocity,
        })
    });
    let odometry = mocap.then(|| {
        encode::odometry(&PoseSample {
            time_us: t_us,
            position: m.position,
            velocity: Some(m.velocity),
            attitude: m.attitude,
            body_rates: Some(m.body_rates),
        })
    });
    let imu = imu.then(|| {
        encode::highres_imu(&ImuSample {
            time_us: t_us,
            specific_force_body: m.specific_force,
            gyro_body: m.body_rates,
        })
    });
    [attitude, position, odometry, imu]
}

pub(crate) fn imu_stamp(msg: &MavMessage) -> Option<u64> {
    match msg {
        MavMessage::HIGHRES_IMU(d) => Some(d.time_usec),
        _ => None,
    }
}

pub(crate) fn motor_stamp(msg: &MavMessage) -> Option<u64> {
    match msg {
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => Some(d.time_usec),
        MavMessage::SET_ACTUATOR_CONTROL_TARGET(d) => Some(d.time_usec),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::hover;
    use crate::vehicle;
    use nalgebra::Vector3;

    #[test]
    fn only_the_enabled_streams_are_built_in_order() {
        let [a, p, o, i] = state_messages(
            1_500_000,
            &hover(1.5, Vector3::new(1.0, 2.0, 3.0)),
            [true, false, true, true],
        );
        assert!(matches!(a, Some(MavMessage::ATTITUDE_QUATERNION(_))));
        assert!(p.is_none());
        assert!(matches!(o, Some(MavMessage::ODOMETRY(_))));
        let i = i.unwrap();
        assert_eq!(imu_stamp(&i), Some(1_500_000));
        assert_eq!(motor_stamp(&i), None);
    }

    #[test]
    fn the_heartbeat_says_armed_and_offboard() {
        let v = Vehicle {
            armed: true,
            offboard: true,
        };
        let hb = heartbeat(heartbeat_bits(&v), 10);
        let MavMessage::HEARTBEAT(d) = &hb else {
            panic!("{hb:?}")
        };
        assert_eq!(d.mavtype, link::mav::MavType::MAV_TYPE_DECAROTOR);
        let main_mode = (d.custom_mode >> 16) & 0xff;
        assert_eq!(main_mode, u32::from(link::PX4_MAIN_MODE_OFFBOARD));
        let idle = heartbeat(heartbeat_bits(&Vehicle::default()), 10);
        let MavMessage::HEARTBEAT(d0) = &idle else {
            panic!("{idle:?}")
        };
        assert_ne!(d.base_mode, d0.base_mode, "the armed flag is in base_mode");
        assert_eq!(
            d0.custom_mode,
            link::px4_custom_mode(vehicle::MAIN_MODE_AUTO, vehicle::SUB_MODE_LOITER),
            "HOLD"
        );
    }

    #[test]
    fn stamps_round_to_microseconds() {
        assert_eq!(stamp_us(0.0050004), 5000);
        assert_eq!(stamp_us(-1.0), 0);
    }
}
