//! The plausible range of every number in a team file, and the limits of what the rest of
//! the system can carry (robot count, ids, motor channels, file size). Validation checks a
//! team against these once, so `check`, `verify`, `design`, `sim`, `sweep`, `sitl` and
//! `fly` accept and refuse the same files. docs/model.md says why each range is what it is.

use std::fmt;
use std::ops::RangeInclusive;

/// Most robots in a team: the flight daemon carries the failed robots as a 64-bit mask.
pub const MAX_ROBOTS: usize = 64;

/// Robot ids. 0 is MAV_CMD_INJECT_FAILURE's "all instances" (param3 = 0), so a robot 0
/// could not be failed alone; the decoder takes instances up to 65535.
pub const ROBOT_IDS: RangeInclusive<u32> = 1..=65535;

/// Motor channels of the widest supported output: SET_ACTUATOR_CONTROL_TARGET from
/// group 0, 8 controls in each of the groups 0..=255. HIL_ACTUATOR_CONTROLS carries only
/// 0..=15; `fly` and `sitl` check the chosen output at start-up.
pub const CHANNELS: RangeInclusive<u32> = 0..=(256 * 8 - 1);

/// Motor channels over PX4's uXRCE-DDS ActuatorMotors (`fly --px4 dds`): channel c drives
/// output function `Motor c+1`, and the message has 12 slots (Motor 1..12).
pub const DDS_MOTOR_CHANNELS: RangeInclusive<u32> = 0..=11;

/// Largest config file read (team, faults). A team of 64 robots is about 20 kB; the cap
/// stops a device or a runaway file (`/dev/zero`) from being read until memory runs out.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A closed range `min..=max` of a physical quantity in `unit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

const fn bounds(min: f64, max: f64, unit: &'static str) -> Bounds {
    Bounds { min, max, unit }
}

impl Bounds {
    pub fn contains(&self, v: f64) -> bool {
        (self.min..=self.max).contains(&v)
    }

    /// `None` inside the range, else `"1e300 s is outside 0.01..=10 s"`.
    pub fn violation(&self, v: f64) -> Option<String> {
        (!self.contains(v)).then(|| format!("{} is outside {self}", self.quantity(v)))
    }

    /// `v` with the unit: `0.5 s`.
    pub fn quantity(&self, v: f64) -> String {
        if self.unit.is_empty() {
            number(v)
        } else {
            format!("{} {}", number(v), self.unit)
        }
    }
}

impl fmt::Display for Bounds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..={}", number(self.min), number(self.max))?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// A number as people write it: `0.005`, `60`, and exponent notation outside
/// 1e-4..1e5 (`1e300`, `1e-9`) where plain digits would run on.
pub fn number(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e5).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

// Lengths and the payload.
/// Any coordinate in the body or mocap frame (positions, COM, representative points,
/// the floor height).
pub const COORDINATE: Bounds = bounds(-100.0, 100.0, "m");
pub const ROBOT_OFFSET_TOLERANCE: Bounds = bounds(0.0, 100.0, "m");
/// Payload mass, design masses and the u0 design mass.
pub const MASS: Bounds = bounds(0.01, 10_000.0, "kg");
pub const INERTIA: Bounds = bounds(1e-6, 1e5, "kg m^2");

// Robot types.
pub const MAX_THRUST: Bounds = bounds(0.01, 1000.0, "N");
pub const C_Q: Bounds = bounds(1e-4, 1.0, "m");
pub const MOTOR_TIME_CONSTANT: Bounds = bounds(1e-3, 1.0, "s");
pub const THR_MDL_FAC: Bounds = bounds(0.0, 1.0, "");

// The design (sec. 4.2, 4.3).
/// Every output coefficient c_x, c_y, c_z, c_psi (eq. out1), by magnitude.
pub const OUTPUT_COEFFICIENT: Bounds = bounds(-1000.0, 1000.0, "");
/// The pole region's rates tau1, tau2 (eq. lmi_c1, lmi_c2).
pub const POLE_RATE: Bounds = bounds(1e-3, 1e4, "1/s");
/// tau3, the tangent of the sector's half-angle (eq. lmi_c3).
pub const SECTOR_TANGENT: Bounds = bounds(1e-3, 1000.0, "");
/// k_low and k_high (eq. sw_gain).
pub const SWITCHING_GAIN: Bounds = bounds(1e-3, 1e4, "");
/// The LMIs' strictness margin (docs/rfc.md).
pub const LMI_MARGIN: Bounds = bounds(1e-12, 0.1, "");

// The PID baseline.
pub const PID_BANDWIDTH: Bounds = bounds(1e-3, 100.0, "rad/s");
pub const PID_SEPARATION: Bounds = bounds(1.1, 100.0, "");
pub const PID_INTEGRAL_RATIO: Bounds = bounds(0.1, 1000.0, "");

// The flight.
pub const GRAVITY: Bounds = bounds(1.0, 20.0, "m/s^2");
pub const CONTROL_PERIOD: Bounds = bounds(5e-4, 0.1, "s");
/// Lower end of the u0 filter's cut-off; the upper end is Nyquist of the control period.
pub const MIN_U0_CUTOFF_HZ: f64 = 0.01;

// The failsafe rules (docs/safety.md). `max_input_age` runs from one control period up.
pub const MAX_INPUT_AGE_MAX: f64 = 1.0;
pub const MOCAP_HOLD: Bounds = bounds(0.01, 10.0, "s");
pub const POSE_HOLD: Bounds = bounds(0.01, 2.0, "s");
pub const PX4_TIMEOUT: Bounds = bounds(0.2, 10.0, "s");
pub const GCS_TIMEOUT: Bounds = bounds(0.2, 300.0, "s");
pub const MAX_TILT: Bounds = bounds(10.0, 90.0, "deg");
pub const DESCENT_RATE: Bounds = bounds(0.05, 3.0, "m/s");
pub const LAND_HEIGHT: Bounds = bounds(0.005, 1.0, "m");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_short() {
        assert_eq!(number(1e300), "1e300");
        assert_eq!(number(1e-9), "1e-9");
        assert_eq!(number(0.005), "0.005");
        assert_eq!(number(60.0), "60");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(
            MOCAP_HOLD.violation(1e300).unwrap(),
            "1e300 s is outside 0.01..=10 s"
        );
        assert_eq!(MOCAP_HOLD.violation(0.5), None);
    }
}
