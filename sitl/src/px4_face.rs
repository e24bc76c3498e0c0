//! What the PX4 face tells standard clients (MAVSDK, QGroundControl, MAVProxy) besides the
//! state streams the daemon flies on: ATTITUDE, GLOBAL_POSITION_INT and HOME_POSITION
//! around a stated home, SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE at PX4-like rates
//! (of the shim's clock: wall time, or simulated time in lockstep), AUTOPILOT_VERSION and any of them on MAV_CMD_REQUEST_MESSAGE, and the
//! COMMAND_LONGs that `link::decode` leaves to the autopilot (REQUEST_MESSAGE,
//! REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION, DO_SET_MODE to a mode other than
//! OFFBOARD). Pure: the shim says when and what the plant is doing (docs/sitl.md,
//! "The PX4 face for standard clients").

use link::autopilot::{self, Battery, Health, Home, Landed};
use link::mav::{self, MavMessage};
use link::{AttitudeSample, MessageInterval, PositionSample};
use tokio::time::Instant;

use crate::streams::Rate;

/// Message ids of the telemetry below.
pub const SYS_STATUS: u32 = 1;
pub const ATTITUDE: u32 = 30;
pub const GLOBAL_POSITION_INT: u32 = 33;
pub const BATTERY_STATUS: u32 = 147;
pub const AUTOPILOT_VERSION: u32 = 148;
pub const HOME_POSITION: u32 = 242;
pub const EXTENDED_SYS_STATE: u32 = 245;
pub const ESC_STATUS: u32 = 291;

/// Rotor speed at full thrust [rpm]. The plant has no rotor-speed model: ESC_STATUS reports
/// `NOMINAL_RPM * sqrt(thrust / max_thrust)` (thrust grows with the square of the speed),
/// a stand-in whose point is that a motor that gives no thrust reports 0 rpm.
pub const NOMINAL_RPM: f64 = 10_000.0;

/// The periodic telemetry and its default rate [Hz].
const STREAMS: [(u32, f64); 7] = [
    (ATTITUDE, 20.0),
    (GLOBAL_POSITION_INT, 10.0),
    (SYS_STATUS, 1.0),
    (BATTERY_STATUS, 1.0),
    (EXTENDED_SYS_STATE, 2.0),
    (HOME_POSITION, 0.5),
    (ESC_STATUS, 10.0),
];

/// `MAV_CMD_GET_HOME_POSITION`, `MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES`,
/// `MAV_CMD_REQUEST_MESSAGE`.
const MAV_CMD_GET_HOME_POSITION: u16 = 410;
const MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: u16 = 520;
const MAV_CMD_REQUEST_MESSAGE: u16 = 512;

/// The plant has no battery model: a full 4S pack, always.
pub const BATTERY: Battery = Battery {
    voltage_v: 16.8,
    remaining_pct: 100,
};

/// The state of the plant and the vehicle the telemetry reports.
#[derive(Debug, Clone)]
pub struct Snapshot<'a> {
    pub t_us: u64,
    pub measurement: &'a sim::Measurement,
    pub landed: Landed,
    pub health: Health,
    /// Rotor speed per output channel [rpm] (0 for a channel without a robot).
    pub esc_rpm: Vec<i32>,
}

/// The speed [rpm] of a rotor giving `thrust` of `max_thrust` ([`NOMINAL_RPM`]).
pub fn rpm(thrust: f64, max_thrust: f64) -> i32 {
    if thrust > 0.0 && max_thrust > 0.0 {
        (NOMINAL_RPM * (thrust / max_thrust).min(1.0).sqrt()).round() as i32
    } else {
        0
    }
}

/// A COMMAND_LONG for the autopilot that `link` passes on as `Command::Other`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaceCommand {
    /// MAV_CMD_REQUEST_MESSAGE (param1), REQUEST_AUTOPILOT_CAPABILITIES (148),
    /// GET_HOME_POSITION (242).
    RequestMessage(u32),
}

/// A parameter of a COMMAND_LONG as a whole number in `0..=max`.
fn whole(name: &'static str, v: f32, max: f64) -> Result<u32, String> {
    let v = f64::from(v);
    if v.is_finite() && v >= 0.0 && v <= max && v.fract() == 0.0 {
        Ok(v as u32)
    } else {
        Err(format!(
            "{name} = {v}: expected a whole number in [0, {max}]"
        ))
    }
}

/// The autopilot command in `d`, `Ok(None)` when it is none of [`FaceCommand`]'s, an
/// error naming the parameter when one is malformed.
pub fn face_command(d: &mav::COMMAND_LONG_DATA) -> Result<Option<FaceCommand>, String> {
    Ok(match d.command as u16 {
        MAV_CMD_REQUEST_MESSAGE => Some(FaceCommand::RequestMessage(whole(
            "param1",
            d.param1,
            f64::from(0x00ff_ffffu32),
        )?)),
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
            Some(FaceCommand::RequestMessage(AUTOPILOT_VERSION))
        }
        MAV_CMD_GET_HOME_POSITION => Some(FaceCommand::RequestMessage(HOME_POSITION)),
        _ => None,
    })
}

/// The telemetry schedule.
#[derive(Debug, Clone)]
pub struct Px4Face {
    home: Home,
    rates: [Rate; STREAMS.len()],
    /// AUTOPILOT_VERSION's uid and version.
    uid: u64,
    version: (u8, u8, u8),
}

impl Px4Face {
    pub fn new(home: Home, now: Instant) -> Self {
        let version = (
            env!("CARGO_PKG_VERSION_MAJOR").parse().unwrap_or(0),
            env!("CARGO_PKG_VERSION_MINOR").parse().unwrap_or(0),
            env!("CARGO_PKG_VERSION_PATCH").parse().unwrap_or(0),
        );
        Self {
            home,
            rates: STREAMS.map(|(_, hz)| Rate::hz(hz, now)),
            uid: 0x5343_5241_5443_4801,
            version,
        }
    }

    /// Whether `message_id` is one of the periodic streams (MAV_CMD_SET_MESSAGE_INTERVAL).
    pub fn streams(message_id: u32) -> bool {
        STREAMS.iter().any(|(id, _)| *id == message_id)
    }

    /// Apply a MAV_CMD_SET_MESSAGE_INTERVAL of one of [`Px4Face::streams`].
    pub fn set_interval(&mut self, message_id: u32, interval: MessageInterval, now: Instant) {
        if let Some(k) = STREAMS.iter().position(|(id, _)| *id == message_id) {
            match interval {
                MessageInterval::Default => {
                    self.rates[k] = Rate::hz(STREAMS[k].1, now);
                }
                _ => self.rates[k].set(interval, now),
            }
        }
    }

    /// The periodic telemetry due at `now`.
    pub fn due(&mut self, now: Instant, s: &Snapshot) -> Vec<MavMessage> {
        let mut out: Vec<u32> = Vec::new();
        for ((id, _), rate) in STREAMS.iter().zip(self.rates.iter_mut()) {
            if rate.due(now) {
                out.push(*id);
            }
        }
        let mut msgs: Vec<MavMessage> = Vec::new();
        for id in out {
            if id == ESC_STATUS {
                msgs.extend(autopilot::esc_status(s.t_us, &s.esc_rpm));
            } else {
                msgs.extend(self.message(id, s));
            }
        }
        msgs
    }

    /// `message_id` now (MAV_CMD_REQUEST_MESSAGE); `None` for a message the face does not
    /// produce.
    pub fn message(&self, message_id: u32, s: &Snapshot) -> Option<MavMessage> {
        let m = s.measurement;
        Some(match message_id {
            ATTITUDE => autopilot::attitude(&AttitudeSample {
                time_us: s.t_us,
                attitude: m.attitude,
                body_rates: m.body_rates,
            }),
            GLOBAL_POSITION_INT => autopilot::global_position_int(
                &self.home,
                &PositionSample {
                    time_us: s.t_us,
                    position: m.position,
                    velocity: m.velocity,
                },
                m.euler.z,
            ),
            SYS_STATUS => autopilot::sys_status(s.health, BATTERY),
            BATTERY_STATUS => autopilot::battery_status(BATTERY),
            EXTENDED_SYS_STATE => autopilot::extended_sys_state(s.landed),
            HOME_POSITION => autopilot::home_position(&self.home, s.t_us),
            AUTOPILOT_VERSION => autopilot::autopilot_version(self.version, self.uid),
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::hover;
    use nalgebra::Vector3;
    use std::time::Duration;

    fn long(command: u16, p: [f32; 3]) -> mav::COMMAND_LONG_DATA {
        mav::COMMAND_LONG_DATA {
            command: match command {
                512 => mav::MavCmd::MAV_CMD_REQUEST_MESSAGE,
                // Superseded by REQUEST_MESSAGE, still sent by older clients.
                #[allow(deprecated)]
                520 => mav::MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                176 => mav::MavCmd::MAV_CMD_DO_SET_MODE,
                _ => mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            },
            param1: p[0],
            param2: p[1],
            param3: p[2],
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }
    }

    #[test]
    fn requests_and_modes_are_read_with_their_parameters_checked() {
        assert_eq!(
            face_command(&long(512, [148.0, 0.0, 0.0])),
            Ok(Some(FaceCommand::RequestMessage(148)))
        );
        assert_eq!(
            face_command(&long(520, [1.0, 0.0, 0.0])),
            Ok(Some(FaceCommand::RequestMessage(AUTOPILOT_VERSION)))
        );
        let err = face_command(&long(512, [f32::NAN, 0.0, 0.0])).unwrap_err();
        assert!(err.contains("param1"), "{err}");
        assert_eq!(face_command(&long(400, [1.0, 0.0, 0.0])), Ok(None));
    }

    #[test]
    fn the_streams_come_at_their_rates_and_on_request() {
        let t0 = Instant::now();
        let mut face = Px4Face::new(autopilot::PX4_SITL_HOME, t0);
        let m = hover(0.0, Vector3::new(0.0, 0.0, 2.0));
        let s = Snapshot {
            t_us: 0,
            measurement: &m,
            landed: Landed::OnGround,
            health: Health {
                motors_ok: true,
                armable: true,
            },
            esc_rpm: vec![rpm(2.0, 8.0), 0, 0, 0, rpm(8.0, 8.0)],
        };
        assert_eq!(s.esc_rpm[0], 5000);
        let first = face.due(t0, &s);
        // Two ESC_STATUS for five channels.
        assert_eq!(
            first.len(),
            STREAMS.len() + 1,
            "everything at once at the start"
        );
        let mut attitude = 0;
        let mut status = 0;
        for ms in (10..=1000).step_by(10) {
            for msg in face.due(t0 + Duration::from_millis(ms), &s) {
                match msg {
                    MavMessage::ATTITUDE(_) => attitude += 1,
                    MavMessage::SYS_STATUS(_) => status += 1,
                    _ => {}
                }
            }
        }
        assert_eq!((attitude, status), (20, 1));
        face.set_interval(ATTITUDE, MessageInterval::Disabled, t0);
        assert!(
            face.due(t0 + Duration::from_secs(5), &s)
                .iter()
                .all(|m| !matches!(m, MavMessage::ATTITUDE(_)))
        );
        let Some(MavMessage::AUTOPILOT_VERSION(v)) = face.message(AUTOPILOT_VERSION, &s) else {
            panic!()
        };
        assert!(
            v.capabilities
                .contains(mav::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        );
        let Some(MavMessage::GLOBAL_POSITION_INT(g)) = face.message(GLOBAL_POSITION_INT, &s) else {
            panic!()
        };
        assert_eq!(g.relative_alt, 2000);
        assert_eq!(
            face.message(105, &s),
            None,
            "HIGHRES_IMU is the shim's own stream"
        );
    }
}
