//! Crash rules of the paper's sec. 5.1 and the crash record.

use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// Why the plant crashed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum CrashReason {
    /// |roll| > 90 deg or |pitch| > 90 deg (ZYX Euler angles), sec. 5.1.
    Tilt,
    /// Altitude of O below 0 with the contact model disabled, sec. 5.1.
    Altitude,
    /// With the contact model: O touched a surface from above faster than the landing threshold.
    HardLanding {
        /// Downward vertical speed of O at touchdown [m/s].
        speed: f64,
        /// Height of the surface that was hit [m].
        surface: f64,
    },
    /// With the contact model: O entered a platform's footprint below its top (hit its side).
    SideImpact {
        /// Height of the platform that was hit [m].
        surface: f64,
    },
}

/// A crash: when and why. After a crash the plant state is frozen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Crash {
    /// Simulation time at the end of the integration step that violated a rule [s].
    pub time: f64,
    pub reason: CrashReason,
}

/// Tilt rule of sec. 5.1: `|roll| > 90 deg` or `|pitch| > 90 deg`.
///
/// With ZYX Euler angles the pitch lies in [-90, 90] deg, so in practice the rule
/// fires through the roll: `|roll| > 90 deg` is equivalent to the body z axis
/// pointing below the horizontal plane (`R[2][2] < 0`).
pub fn tilt_exceeded(roll: f64, pitch: f64) -> bool {
    roll.abs() > FRAC_PI_2 || pitch.abs() > FRAC_PI_2
}

/// Altitude rule of sec. 5.1 (no contact model): the altitude of O is below 0.
pub fn altitude_violated(z: f64) -> bool {
    z < 0.0
}

/// Both rules of sec. 5.1 for one sample (tilt is checked first).
pub fn sec51_rule(z: f64, roll: f64, pitch: f64) -> Option<CrashReason> {
    if tilt_exceeded(roll, pitch) {
        Some(CrashReason::Tilt)
    } else if altitude_violated(z) {
        Some(CrashReason::Altitude)
    } else {
        None
    }
}
