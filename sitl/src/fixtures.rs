//! Test fixtures shared by the shim's unit tests.

use nalgebra::{UnitQuaternion, Vector3};

/// A robot hovering level and at rest at `position` [m] (paper frame, z up) at time `t`
/// [s]: gravity alone on the accelerometer.
pub(crate) fn hover(t: f64, position: Vector3<f64>) -> sim::Measurement {
    sim::Measurement {
        t,
        position,
        velocity: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        euler: Vector3::zeros(),
        body_rates: Vector3::zeros(),
        angular_acceleration: Vector3::zeros(),
        linear_acceleration: Vector3::zeros(),
        specific_force: Vector3::new(0.0, 0.0, 9.81),
        resting: false,
    }
}
