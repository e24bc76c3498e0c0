//! Motor output: which MAVLink message carries the per-motor commands (docs/px4.md), the
//! thrust -> normalized command map, the message(s) for a set of channel commands and, for
//! the SITL shim, their inverse. All of the crate's motor-layout code is here.

use mavlink::dialects::common::{self as mav, MavMessage};
use team::thrust::ThrustCurve;

use crate::encode::EncodeError;
use crate::types::Endpoint;

/// Which message carries the per-motor commands to the autopilot (see docs/px4.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorOutput {
    /// SET_ACTUATOR_CONTROL_TARGET, 8 controls per message; channel `c` goes to group
    /// `group + c / 8`, index `c % 8`. Honoured by PX4 <= v1.13 in offboard actuator
    /// control, or a PX4 build with a module that maps it; ignored by stock PX4 >= v1.14.
    ActuatorControlTarget { group: u8 },
    /// HIL_ACTUATOR_CONTROLS, channels 0..15, for HIL/SITL set-ups (and the SITL shim).
    HilActuatorControls,
}

impl MotorOutput {
    /// Whether this message can carry `channel`.
    pub fn check_channel(self, channel: u32) -> Result<(), EncodeError> {
        let reason = match self {
            MotorOutput::HilActuatorControls if channel >= 16 => {
                "HIL_ACTUATOR_CONTROLS carries channels 0..15"
            }
            MotorOutput::ActuatorControlTarget { group }
                if u32::from(group) + channel / 8 > 255 =>
            {
                "beyond actuator group 255"
            }
            _ => return Ok(()),
        };
        Err(EncodeError::Channel { channel, reason })
    }
}

/// Normalized commands `(channel, command)` for thrusts in newtons, through each robot
/// type's thrust curve: `(channel, curve, thrust_n)` -> `(channel, curve.command(thrust_n))`.
pub fn thrust_commands(thrusts: &[(u32, ThrustCurve, f64)]) -> Vec<(u32, f64)> {
    thrusts
        .iter()
        .map(|(ch, curve, t)| (*ch, curve.command(*t)))
        .collect()
}

/// The message(s) carrying normalized motor commands in [0, 1] (values outside are clamped;
/// a non-finite command is an error rather than a silent motor stop). Channels not listed
/// are sent as NaN, "not this sender's": several daemons each command only the robots they
/// host (docs/sitl.md), and PX4 treats a NaN control as disarmed. `armed` goes into
/// HIL_ACTUATOR_CONTROLS' mode; `target` is the autopilot for SET_ACTUATOR_CONTROL_TARGET.
pub fn motor_message(
    kind: MotorOutput,
    target: Endpoint,
    armed: bool,
    commands: &[(u32, f64)],
    time_us: u64,
) -> Result<Vec<MavMessage>, EncodeError> {
    for &(channel, value) in commands {
        if !value.is_finite() {
            return Err(EncodeError::NonFiniteCommand { channel, value });
        }
        kind.check_channel(channel)?;
    }
    match kind {
        MotorOutput::HilActuatorControls => {
            let mut controls = [f32::NAN; 16];
            for &(channel, value) in commands {
                controls[channel as usize] = value.clamp(0.0, 1.0) as f32;
            }
            let mut mode = mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if armed {
                mode |= mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            Ok(vec![MavMessage::HIL_ACTUATOR_CONTROLS(
                mav::HIL_ACTUATOR_CONTROLS_DATA {
                    time_usec: time_us,
                    flags: mav::HilActuatorControlsFlags::empty(),
                    controls,
                    mode,
                },
            )])
        }
        MotorOutput::ActuatorControlTarget { group } => {
            // group index -> controls, in ascending group order.
            let mut groups: Vec<(u8, [f32; 8])> = Vec::new();
            for &(channel, value) in commands {
                // In range: checked above.
                let g = (u32::from(group) + channel / 8) as u8;
                let pos = match groups.iter().position(|(k, _)| *k == g) {
                    Some(p) => p,
                    None => {
                        groups.push((g, [f32::NAN; 8]));
                        groups.len() - 1
                    }
                };
                groups[pos].1[(channel % 8) as usize] = value.clamp(0.0, 1.0) as f32;
            }
            groups.sort_by_key(|(g, _)| *g);
            Ok(groups
                .into_iter()
                .map(|(g, controls)| {
                    MavMessage::SET_ACTUATOR_CONTROL_TARGET(mav::SET_ACTUATOR_CONTROL_TARGET_DATA {
                        time_usec: time_us,
                        controls,
                        group_mlx: g,
                        target_system: target.system,
                        target_component: target.component,
                    })
                })
                .collect())
        }
    }
}

/// The inverse of [`motor_message`] for the SITL shim: every channel the message commands,
/// as `(channel, command)` with the command clamped to [0, 1]. A non-finite control is not
/// a command: NaN is "not this sender's" and is left out, and so is an infinity. `None` if
/// `msg` is not the configured motor message (or is a group below the configured base
/// group).
pub fn decode_motor(kind: MotorOutput, msg: &MavMessage) -> Option<Vec<(u32, f64)>> {
    let clean = |(i, v): (u32, &f32)| {
        let v = f64::from(*v);
        v.is_finite().then(|| (i, v.clamp(0.0, 1.0)))
    };
    match (kind, msg) {
        (MotorOutput::HilActuatorControls, MavMessage::HIL_ACTUATOR_CONTROLS(d)) => Some(
            d.controls
                .iter()
                .enumerate()
                .filter_map(|(i, v)| clean((i as u32, v)))
                .collect(),
        ),
        (
            MotorOutput::ActuatorControlTarget { group },
            MavMessage::SET_ACTUATOR_CONTROL_TARGET(d),
        ) => {
            let rel = d.group_mlx.checked_sub(group)?;
            Some(
                d.controls
                    .iter()
                    .enumerate()
                    .filter_map(|(i, v)| clean((u32::from(rel) * 8 + i as u32, v)))
                    .collect(),
            )
        }
        _ => None,
    }
}

/// The armed flag of a HIL_ACTUATOR_CONTROLS message (for the SITL shim).
pub fn hil_armed(msg: &MavMessage) -> Option<bool> {
    match msg {
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => Some(
            d.mode
                .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        ),
        _ => None,
    }
}
