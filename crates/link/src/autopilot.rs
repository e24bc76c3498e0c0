//! What a PX4-like autopilot sends besides the state streams, for standard clients
//! (MAVSDK, QGroundControl, MAVProxy): ATTITUDE, GLOBAL_POSITION_INT and HOME_POSITION
//! around a stated home, SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE, AUTOPILOT_VERSION
//! and PARAM_VALUE (PX4's byte-wise parameter encoding). Builders from paper-frame values;
//! every conversion goes through [`crate::ned`].

use mavlink::dialects::common::{self as mav, MavMessage};

use crate::ned;
use crate::types::*;

/// The geodetic origin of the local frame: where the paper's (0, 0, 0) is on the Earth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude above mean sea level [m].
    pub alt_m: f64,
}

/// PX4 SITL's default home (`PX4_HOME_LAT/LON/ALT`: Zurich, 488 m AMSL).
pub const PX4_SITL_HOME: Home = Home {
    lat_deg: 47.397_742,
    lon_deg: 8.545_594,
    alt_m: 488.0,
};

/// Mean Earth radius [m] of the flat-Earth projection around the home (fine over the
/// tens of metres a rehearsal flies).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

impl Home {
    /// Latitude, longitude [deg] and altitude AMSL [m] of a paper-frame position.
    pub fn geodetic(&self, position: nalgebra::Vector3<f64>) -> (f64, f64, f64) {
        let p = ned::world_to_ned(position);
        let lat = self.lat_deg + (p.x / EARTH_RADIUS_M).to_degrees();
        let lon =
            self.lon_deg + (p.y / (EARTH_RADIUS_M * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon, self.alt_m - p.z)
    }
}

fn e7(deg: f64) -> i32 {
    (deg * 1e7).round() as i32
}

fn mm(m: f64) -> i32 {
    (m * 1000.0).round() as i32
}

fn cm_s(v: f64) -> i16 {
    (v * 100.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn time_boot_ms(time_us: u64) -> u32 {
    (time_us / 1000) as u32
}

/// ATTITUDE: PX4's Euler angles (NED/FRD) and body rates of a paper-frame sample.
pub fn attitude(s: &AttitudeSample) -> MavMessage {
    let e = ned::euler_world_to_ned(ned::Euler::of(&s.attitude));
    let r = ned::flu_to_frd(s.body_rates);
    MavMessage::ATTITUDE(mav::ATTITUDE_DATA {
        time_boot_ms: time_boot_ms(s.time_us),
        roll: e.roll as f32,
        pitch: e.pitch as f32,
        yaw: e.yaw as f32,
        rollspeed: r.x as f32,
        pitchspeed: r.y as f32,
        yawspeed: r.z as f32,
    })
}

/// GLOBAL_POSITION_INT of a paper-frame position and velocity around `home`, with the
/// heading of the paper-frame `yaw` [rad].
pub fn global_position_int(home: &Home, s: &PositionSample, yaw: f64) -> MavMessage {
    let (lat, lon, alt) = home.geodetic(s.position);
    let v = ned::world_to_ned(s.velocity);
    let hdg = ned::yaw_world_to_ned(yaw).to_degrees().rem_euclid(360.0);
    MavMessage::GLOBAL_POSITION_INT(mav::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: time_boot_ms(s.time_us),
        lat: e7(lat),
        lon: e7(lon),
        alt: mm(alt),
        relative_alt: mm(alt - home.alt_m),
        vx: cm_s(v.x),
        vy: cm_s(v.y),
        vz: cm_s(v.z),
        hdg: ((hdg * 100.0).round() as u16) % 36000,
    })
}

/// HOME_POSITION: `home`, at the local origin.
pub fn home_position(home: &Home, time_us: u64) -> MavMessage {
    MavMessage::HOME_POSITION(mav::HOME_POSITION_DATA {
        latitude: e7(home.lat_deg),
        longitude: e7(home.lon_deg),
        altitude: mm(home.alt_m),
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: f32::NAN,
        approach_y: f32::NAN,
        approach_z: f32::NAN,
        time_usec: time_us,
        ..Default::default()
    })
}

/// A battery as an autopilot reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    pub voltage_v: f64,
    /// Remaining charge [%], 0..=100.
    pub remaining_pct: u8,
}

/// What the autopilot's SYS_STATUS says besides the battery.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Health {
    /// Every motor output works (a failed motor clears MOTOR_OUTPUTS' health bit).
    pub motors_ok: bool,
    /// The pre-arm checks pass (PREARM_CHECK's health bit).
    pub armable: bool,
}

/// SYS_STATUS: gyro, accelerometer, magnetometer, barometer, GPS (present, enabled and
/// healthy: the plant's sensors are perfect), the control loops, motor outputs and
/// pre-arm check as `health` says, and the battery.
pub fn sys_status(health: Health, battery: Battery) -> MavMessage {
    use mav::MavSysStatusSensor as S;
    let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY;
    let present = sensors | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | S::MAV_SYS_STATUS_PREARM_CHECK;
    let mut healthy = sensors;
    if health.motors_ok {
        healthy |= S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    }
    if health.armable {
        healthy |= S::MAV_SYS_STATUS_PREARM_CHECK;
    }
    MavMessage::SYS_STATUS(mav::SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: healthy,
        voltage_battery: (battery.voltage_v * 1000.0).round() as u16,
        current_battery: -1,
        battery_remaining: battery.remaining_pct.min(100) as i8,
        ..Default::default()
    })
}

/// BATTERY_STATUS of battery 0 (all functions, LiPo): the pack voltage in the first cell
/// slot, the others unused (as PX4 reports a pack without cell monitoring); current and
/// consumption unknown.
pub fn battery_status(battery: Battery) -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    voltages[0] = (battery.voltage_v * 1000.0).round() as u16;
    MavMessage::BATTERY_STATUS(mav::BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: mav::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: mav::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: battery.remaining_pct.min(100) as i8,
        ..Default::default()
    })
}

/// The landed state of EXTENDED_SYS_STATE.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Landed {
    OnGround,
    InAir,
}

/// EXTENDED_SYS_STATE of a multirotor (VTOL state MC).
pub fn extended_sys_state(landed: Landed) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(mav::EXTENDED_SYS_STATE_DATA {
        vtol_state: mav::MavVtolState::MAV_VTOL_STATE_MC,
        landed_state: match landed {
            Landed::OnGround => mav::MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            Landed::InAir => mav::MavLandedState::MAV_LANDED_STATE_IN_AIR,
        },
    })
}

/// AUTOPILOT_VERSION: the capabilities the PX4 face implements (MAVLink 2, the
/// parameter protocol with PX4's byte-wise encoding) and
/// `flight_sw_version` as (major, minor, patch), a development build.
pub fn autopilot_version(flight_sw_version: (u8, u8, u8), uid: u64) -> MavMessage {
    use mav::MavProtocolCapability as C;
    let (major, minor, patch) = flight_sw_version;
    MavMessage::AUTOPILOT_VERSION(mav::AUTOPILOT_VERSION_DATA {
        capabilities: C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        uid,
        // FIRMWARE_VERSION_TYPE_DEV (0) in the low byte.
        flight_sw_version: (u32::from(major) << 24)
            | (u32::from(minor) << 16)
            | (u32::from(patch) << 8),
        ..Default::default()
    })
}

/// ESC_STATUS messages for the motor outputs' speeds `rpm` (one per channel, from channel
/// 0 on), four channels per message; voltage and current unknown (NaN).
pub fn esc_status(time_us: u64, rpm: &[i32]) -> Vec<MavMessage> {
    rpm.chunks(4)
        .enumerate()
        .map(|(k, chunk)| {
            let mut four = [0; 4];
            four[..chunk.len()].copy_from_slice(chunk);
            MavMessage::ESC_STATUS(mav::ESC_STATUS_DATA {
                time_usec: time_us,
                rpm: four,
                voltage: [f32::NAN; 4],
                current: [f32::NAN; 4],
                index: (4 * k) as u8,
            })
        })
        .collect()
}

/// A parameter's value as PX4 keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    Float(f32),
    Int32(i32),
}

impl ParamValue {
    /// The wire form, PX4's byte-wise encoding: an INT32's four bytes in the float field.
    pub fn to_wire(self) -> (f32, mav::MavParamType) {
        match self {
            ParamValue::Float(v) => (v, mav::MavParamType::MAV_PARAM_TYPE_REAL32),
            ParamValue::Int32(v) => (
                f32::from_bits(v as u32),
                mav::MavParamType::MAV_PARAM_TYPE_INT32,
            ),
        }
    }

    /// A PARAM_SET's value in PX4's byte-wise encoding; `None` for a type PX4 does not
    /// keep (only REAL32 and INT32).
    pub fn from_wire(value: f32, kind: mav::MavParamType) -> Option<Self> {
        match kind {
            mav::MavParamType::MAV_PARAM_TYPE_REAL32 => Some(ParamValue::Float(value)),
            mav::MavParamType::MAV_PARAM_TYPE_INT32 => {
                Some(ParamValue::Int32(value.to_bits() as i32))
            }
            _ => None,
        }
    }
}

/// PARAM_VALUE of parameter `index` of `count`.
pub fn param_value(name: &str, value: ParamValue, index: u16, count: u16) -> MavMessage {
    let (param_value, param_type) = value.to_wire();
    MavMessage::PARAM_VALUE(mav::PARAM_VALUE_DATA {
        param_value,
        param_count: count,
        param_index: index,
        param_id: name.into(),
        param_type,
    })
}

/// A parameter name as sent (16 bytes, NUL-padded when shorter).
pub fn param_name(raw: &[u8; 16]) -> String {
    ShortText::from_bytes(raw).as_str().to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn global_position_is_north_east_up_of_home() {
        // The paper's frame: x forward = north, y left = west, z up.
        let s = PositionSample {
            time_us: 2_000_000,
            position: Vector3::new(111.0, -10.0, 2.0),
            velocity: Vector3::new(1.0, 0.0, 0.5),
        };
        let MavMessage::GLOBAL_POSITION_INT(g) = global_position_int(&PX4_SITL_HOME, &s, 0.0)
        else {
            panic!()
        };
        let dlat = f64::from(g.lat) * 1e-7 - PX4_SITL_HOME.lat_deg;
        assert!((dlat - 111.0 / 111_194.9).abs() < 2e-7, "{dlat}");
        assert!(
            f64::from(g.lon) * 1e-7 > PX4_SITL_HOME.lon_deg,
            "y = -10 is east"
        );
        assert_eq!(g.relative_alt, 2000);
        assert_eq!(g.alt, 490_000);
        assert_eq!((g.vx, g.vy, g.vz), (100, 0, -50));
        assert_eq!(g.time_boot_ms, 2000);
    }

    #[test]
    fn attitude_is_in_ned_frd() {
        let s = AttitudeSample {
            time_us: 0,
            // Yaw of +0.3 rad about z up is -0.3 rad about NED down.
            attitude: UnitQuaternion::from_euler_angles(0.1, 0.0, 0.3),
            body_rates: Vector3::new(0.0, 0.2, 0.0),
        };
        let MavMessage::ATTITUDE(a) = attitude(&s) else {
            panic!()
        };
        assert!(
            (a.roll - 0.1).abs() < 1e-6 && (a.yaw + 0.3).abs() < 1e-6,
            "{a:?}"
        );
        assert!((a.pitchspeed + 0.2).abs() < 1e-6);
    }

    #[test]
    fn esc_status_goes_four_channels_a_message_and_decodes() {
        let msgs = esc_status(5, &[1, 2, 3, 4, 5, 6]);
        assert_eq!(msgs.len(), 2);
        let h = mavlink::MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        assert_eq!(
            crate::decode(&h, &msgs[1]),
            Ok(Inbound::EscRpm(EscRpm {
                first: 4,
                rpm: [5, 6, 0, 0]
            }))
        );
    }

    #[test]
    fn int_params_go_byte_wise() {
        let (wire, kind) = ParamValue::Int32(1).to_wire();
        assert_eq!(wire.to_bits(), 1);
        assert_eq!(
            ParamValue::from_wire(wire, kind),
            Some(ParamValue::Int32(1))
        );
        let (wire, kind) = ParamValue::Float(0.5).to_wire();
        assert_eq!(
            ParamValue::from_wire(wire, kind),
            Some(ParamValue::Float(0.5))
        );
        assert_eq!(
            ParamValue::from_wire(1.0, mav::MavParamType::MAV_PARAM_TYPE_UINT8),
            None
        );
        let MavMessage::PARAM_VALUE(p) = param_value("SYS_FAILURE_EN", ParamValue::Int32(1), 2, 5)
        else {
            panic!()
        };
        assert_eq!(param_name(&p.param_id.into()), "SYS_FAILURE_EN");
        assert_eq!((p.param_index, p.param_count), (2, 5));
    }
}
