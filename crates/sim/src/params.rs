//! Physical parameters of the team plant.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Default first-order motor time constant [s] (Table `tb:sim_env`).
pub const DEFAULT_MOTOR_TIME_CONSTANT: f64 = 0.01;

/// Default RK4 step [s] (Table `tb:sim_env`: 10 us).
pub const DEFAULT_STEP: f64 = 1.0e-5;

/// Default gravitational acceleration [m/s^2].
pub const DEFAULT_G: f64 = 9.81;

fn default_time_constant() -> f64 {
    DEFAULT_MOTOR_TIME_CONSTANT
}

fn default_g() -> f64 {
    DEFAULT_G
}

/// One single-rotor robot attached rigidly to the payload.
///
/// The robot produces a thrust `u` along body `+z` at `position`, and a reaction
/// yaw torque `direction * c_q * u` about body `z`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorParams {
    /// Attachment point in the body frame (FLU), measured from the body reference point O [m].
    #[serde(with = "serde_vec3")]
    pub position: Vector3<f64>,
    /// Rotation direction `d` (+1 or -1).
    pub direction: f64,
    /// Thrust-to-torque coefficient `c_q` [m] (yaw torque = `d c_q u`).
    pub c_q: f64,
    /// Lower bound of the thrust command [N].
    pub min_thrust: f64,
    /// Upper bound of the thrust command [N].
    pub max_thrust: f64,
    /// First-order motor lag time constant [s] (default 0.01 s). Zero means no lag.
    #[serde(default = "default_time_constant")]
    pub time_constant: f64,
}

impl RotorParams {
    /// A rotor with the default motor time constant (0.01 s).
    pub fn new(
        position: Vector3<f64>,
        direction: f64,
        c_q: f64,
        min_thrust: f64,
        max_thrust: f64,
    ) -> Self {
        Self {
            position,
            direction,
            c_q,
            min_thrust,
            max_thrust,
            time_constant: DEFAULT_MOTOR_TIME_CONSTANT,
        }
    }
}

/// Rigid-body parameters of the whole team (payload + robots) plus the robots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Gravitational acceleration [m/s^2] (>= 0; 0 gives a gravity-free body).
    #[serde(default = "default_g")]
    pub g: f64,
    /// Total mass [kg].
    pub mass: f64,
    /// Diagonal of the inertia tensor about the COM, in body axes [kg m^2].
    #[serde(with = "serde_vec3")]
    pub inertia: Vector3<f64>,
    /// COM in the body frame, measured from the reference point O [m].
    #[serde(with = "serde_vec3")]
    pub com: Vector3<f64>,
    /// The robots, in command order.
    #[serde(rename = "robot")]
    pub robots: Vec<RotorParams>,
}

/// Invalid plant parameters.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    #[error("gravity g must be finite and >= 0, got {0}")]
    Gravity(f64),
    #[error("mass must be finite and > 0, got {0}")]
    Mass(f64),
    #[error("inertia diagonal must be finite and > 0, got [{0}, {1}, {2}]")]
    Inertia(f64, f64, f64),
    #[error("COM must be finite")]
    Com,
    #[error("the team has no robots")]
    NoRobots,
    #[error("robot {index}: {what}")]
    Robot { index: usize, what: String },
    #[error("integration step must be finite and > 0, got {0}")]
    Step(f64),
    #[error("contact model: {0}")]
    Contact(String),
}

impl PlantParams {
    /// Checks every field; called by [`crate::Plant::new`].
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.g.is_finite() && self.g >= 0.0) {
            return Err(ParamError::Gravity(self.g));
        }
        validate_mass(self.mass)?;
        let j = self.inertia;
        if !j.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(ParamError::Inertia(j.x, j.y, j.z));
        }
        validate_com(&self.com)?;
        if self.robots.is_empty() {
            return Err(ParamError::NoRobots);
        }
        for (index, r) in self.robots.iter().enumerate() {
            let bad = |what: &str| ParamError::Robot {
                index,
                what: what.to_string(),
            };
            if !r.position.iter().all(|v| v.is_finite()) {
                return Err(bad("position must be finite"));
            }
            if r.direction != 1.0 && r.direction != -1.0 {
                return Err(bad("direction must be +1 or -1"));
            }
            if !(r.c_q.is_finite() && r.c_q >= 0.0) {
                return Err(bad("c_q must be finite and >= 0"));
            }
            if !(r.min_thrust.is_finite() && r.max_thrust.is_finite()) {
                return Err(bad("thrust bounds must be finite"));
            }
            if r.min_thrust > r.max_thrust {
                return Err(bad("min_thrust must be <= max_thrust"));
            }
            if !(r.time_constant.is_finite() && r.time_constant >= 0.0) {
                return Err(bad("time_constant must be finite and >= 0"));
            }
        }
        Ok(())
    }

    /// Number of robots.
    pub fn n_robots(&self) -> usize {
        self.robots.len()
    }
}

pub(crate) fn validate_mass(mass: f64) -> Result<(), ParamError> {
    if mass.is_finite() && mass > 0.0 {
        Ok(())
    } else {
        Err(ParamError::Mass(mass))
    }
}

pub(crate) fn validate_com(com: &Vector3<f64>) -> Result<(), ParamError> {
    if com.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ParamError::Com)
    }
}

/// Serialises a `Vector3<f64>` as a plain `[x, y, z]` array (keeps nalgebra's
/// serde feature off for the whole workspace).
pub mod serde_vec3 {
    use nalgebra::Vector3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
        [v.x, v.y, v.z].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vector3<f64>, D::Error> {
        let a = <[f64; 3]>::deserialize(d)?;
        Ok(Vector3::new(a[0], a[1], a[2]))
    }
}
