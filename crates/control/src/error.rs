//! The broadcast error: the state error `xi` of eq. (error) plus the
//! accelerations used by the output approximation, eq. (out4_0).
//!
//! Frame choices (see docs/control.md):
//! * `x_e, y_e` and `xdot_e, ydot_e` are expressed in the heading frame, i.e.
//!   the world frame rotated by the measured yaw: `Rz(psi)^T (p - p_r)` and
//!   `Rz(psi)^T v` (the paper's "positions on the world frame transformed using
//!   the yaw angle psi"). The velocity is the rotated world velocity (not the
//!   time derivative of the rotated error, which would add a `psidot x (p - p_r)`
//!   term); near a hover reference both coincide and the rotated velocity is
//!   the one that obeys `xddot = g theta`, `yddot = -g phi`.
//! * `z_e = z - z_r`, `zdot_e = zdot` (hover reference: `Xdot_r = 0`).
//! * `phi_e = phi`, `theta_e = theta` (hover reference attitude is level),
//!   `psi_e = wrap(psi - psi_r)` in `(-pi, pi]`.
//! * Rates and accelerations are Euler-angle derivatives (`phidot, thetadot,
//!   psidot`, `phiddot, ...`), the variables of eq. (dy). When the sensor gives
//!   body rates / body angular acceleration use [`Measurement::from_body`],
//!   which applies the exact ZYX kinematics (no near-hover approximation).

use crate::angles::{body_to_euler_derivatives, world_to_heading, wrap_pi};
use nalgebra::{SVector, UnitQuaternion, Vector2, Vector3, Vector4};

/// Length of the error state `xi` of eq. (error).
pub const STATE_DIM: usize = 12;

/// Indices into `xi` (eq. (error)).
pub mod idx {
    /// x_e (heading frame).
    pub const X: usize = 0;
    /// y_e (heading frame).
    pub const Y: usize = 1;
    /// z_e.
    pub const Z: usize = 2;
    /// xdot_e (heading frame).
    pub const VX: usize = 3;
    /// ydot_e (heading frame).
    pub const VY: usize = 4;
    /// zdot_e.
    pub const VZ: usize = 5;
    /// phi_e (roll).
    pub const ROLL: usize = 6;
    /// theta_e (pitch).
    pub const PITCH: usize = 7;
    /// psi_e (yaw, wrapped).
    pub const YAW: usize = 8;
    /// phidot_e.
    pub const ROLL_RATE: usize = 9;
    /// thetadot_e.
    pub const PITCH_RATE: usize = 10;
    /// psidot_e.
    pub const YAW_RATE: usize = 11;
}

/// Measured payload state in the paper's world frame (x forward, y left, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// COM position in the world frame, m.
    pub position: Vector3<f64>,
    /// COM velocity in the world frame, m/s.
    pub velocity: Vector3<f64>,
    /// ZYX Euler angles `[phi, theta, psi]`, rad.
    pub euler: Vector3<f64>,
    /// Euler-angle rates `[phidot, thetadot, psidot]`, rad/s.
    pub euler_rates: Vector3<f64>,
    /// Euler-angle second derivatives `[phiddot, thetaddot, psiddot]`, rad/s^2.
    pub euler_accel: Vector3<f64>,
    /// Kinematic vertical acceleration `zddot` in the world frame, m/s^2
    /// (0 in hover; an accelerometer's specific force minus gravity).
    pub zddot: f64,
}

impl Measurement {
    /// Build from body-frame rates and body angular acceleration.
    ///
    /// `attitude` is the body-to-world rotation; Euler rates and second
    /// derivatives follow exactly from `eul_dot = W omega` and
    /// `eul_ddot = W omega_dot + W_dot omega` (ZYX kinematics).
    pub fn from_body(
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        attitude: &UnitQuaternion<f64>,
        body_rates: Vector3<f64>,
        body_angular_accel: Vector3<f64>,
        zddot: f64,
    ) -> Self {
        let (roll, pitch, yaw) = attitude.euler_angles();
        let euler = Vector3::new(roll, pitch, yaw);
        let (euler_rates, euler_accel) =
            body_to_euler_derivatives(&euler, &body_rates, &body_angular_accel);
        Self {
            position,
            velocity,
            euler,
            euler_rates,
            euler_accel,
            zddot,
        }
    }
}

/// Hover reference: world position and yaw (roll/pitch references are 0 and
/// `Xdot_r = 0`, sec. 4.1.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Reference COM position in the world frame, m.
    pub position: Vector3<f64>,
    /// Reference yaw, rad.
    pub yaw: f64,
}

/// The error broadcast to every robot in a tick: `xi` of eq. (error) and the
/// accelerations `[zddot_e; phiddot_e]` used by eq. (out4_0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BroadcastError {
    /// `xi = [x_e, y_e, z_e, xdot_e, ydot_e, zdot_e, phi_e, theta_e, psi_e,
    /// phidot_e, thetadot_e, psidot_e]`, eq. (error).
    pub xi: SVector<f64, STATE_DIM>,
    /// `zddot_e`, m/s^2.
    pub zddot_e: f64,
    /// `[phiddot_e, thetaddot_e, psiddot_e]`, rad/s^2.
    pub phiddot_e: Vector3<f64>,
}

impl BroadcastError {
    /// Zero error (the equilibrium).
    pub fn zero() -> Self {
        Self {
            xi: SVector::zeros(),
            zddot_e: 0.0,
            phiddot_e: Vector3::zeros(),
        }
    }

    /// Build the error of measurement `m` with respect to reference `r`
    /// (eq. (error), heading-frame horizontal components, wrapped yaw).
    pub fn new(m: &Measurement, r: &Reference) -> Self {
        let psi = m.euler.z;
        let dp = m.position - r.position;
        let pe = world_to_heading(psi, Vector2::new(dp.x, dp.y));
        let ve = world_to_heading(psi, Vector2::new(m.velocity.x, m.velocity.y));
        let mut xi = SVector::<f64, STATE_DIM>::zeros();
        xi[idx::X] = pe.x;
        xi[idx::Y] = pe.y;
        xi[idx::Z] = dp.z;
        xi[idx::VX] = ve.x;
        xi[idx::VY] = ve.y;
        xi[idx::VZ] = m.velocity.z;
        xi[idx::ROLL] = m.euler.x;
        xi[idx::PITCH] = m.euler.y;
        xi[idx::YAW] = wrap_pi(psi - r.yaw);
        xi[idx::ROLL_RATE] = m.euler_rates.x;
        xi[idx::PITCH_RATE] = m.euler_rates.y;
        xi[idx::YAW_RATE] = m.euler_rates.z;
        Self {
            xi,
            zddot_e: m.zddot,
            phiddot_e: m.euler_accel,
        }
    }

    /// `[zddot_e; phiddot_e]`, the vector multiplied by `Dhat` in eq. (out4_0).
    #[inline]
    pub fn accel(&self) -> Vector4<f64> {
        Vector4::new(
            self.zddot_e,
            self.phiddot_e.x,
            self.phiddot_e.y,
            self.phiddot_e.z,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{FRAC_PI_2, PI};

    fn hover(position: Vector3<f64>, yaw: f64) -> Measurement {
        Measurement {
            position,
            velocity: Vector3::zeros(),
            euler: Vector3::new(0.0, 0.0, yaw),
            euler_rates: Vector3::zeros(),
            euler_accel: Vector3::zeros(),
            zddot: 0.0,
        }
    }

    #[test]
    fn yaw_90_rotates_world_x_error_to_minus_y() {
        let m = hover(Vector3::new(1.0, 0.0, 2.0), FRAC_PI_2);
        let r = Reference {
            position: Vector3::new(0.0, 0.0, 2.0),
            yaw: FRAC_PI_2,
        };
        let e = BroadcastError::new(&m, &r);
        assert!(e.xi[idx::X].abs() < 1e-12);
        assert!((e.xi[idx::Y] + 1.0).abs() < 1e-12);
        assert!(e.xi[idx::Z].abs() < 1e-12);
        assert!(e.xi[idx::YAW].abs() < 1e-12);
    }

    #[test]
    fn velocity_is_rotated_too_and_vertical_is_not() {
        let mut m = hover(Vector3::new(0.0, 0.0, 1.5), FRAC_PI_2);
        m.velocity = Vector3::new(0.0, 2.0, -0.5);
        let r = Reference {
            position: Vector3::new(0.0, 0.0, 2.0),
            yaw: 0.0,
        };
        let e = BroadcastError::new(&m, &r);
        // world +y velocity is "forward" when heading along +y.
        assert!((e.xi[idx::VX] - 2.0).abs() < 1e-12);
        assert!(e.xi[idx::VY].abs() < 1e-12);
        assert!((e.xi[idx::VZ] + 0.5).abs() < 1e-12);
        assert!((e.xi[idx::Z] + 0.5).abs() < 1e-12);
        assert!((e.xi[idx::YAW] - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn yaw_error_wraps_across_pi() {
        let m = hover(Vector3::zeros(), PI - 0.1);
        let r = Reference {
            position: Vector3::zeros(),
            yaw: -PI + 0.1,
        };
        let e = BroadcastError::new(&m, &r);
        assert!((e.xi[idx::YAW] + 0.2).abs() < 1e-12);
        let m = hover(Vector3::zeros(), -PI + 0.1);
        let r = Reference {
            position: Vector3::zeros(),
            yaw: PI - 0.1,
        };
        assert!((BroadcastError::new(&m, &r).xi[idx::YAW] - 0.2).abs() < 1e-12);
    }

    #[test]
    fn attitude_rates_and_accels_are_copied() {
        let m = Measurement {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            euler: Vector3::new(0.1, -0.2, 0.3),
            euler_rates: Vector3::new(1.0, 2.0, 3.0),
            euler_accel: Vector3::new(4.0, 5.0, 6.0),
            zddot: 7.0,
        };
        let r = Reference {
            position: Vector3::zeros(),
            yaw: 0.0,
        };
        let e = BroadcastError::new(&m, &r);
        assert_eq!(e.xi[idx::ROLL], 0.1);
        assert_eq!(e.xi[idx::PITCH], -0.2);
        assert!((e.xi[idx::YAW] - 0.3).abs() < 1e-15);
        assert_eq!(e.xi[idx::ROLL_RATE], 1.0);
        assert_eq!(e.xi[idx::YAW_RATE], 3.0);
        assert_eq!(e.accel(), Vector4::new(7.0, 4.0, 5.0, 6.0));
    }

    #[test]
    fn from_body_at_level_attitude_is_identity_kinematics() {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4);
        let m = Measurement::from_body(
            Vector3::zeros(),
            Vector3::zeros(),
            &q,
            Vector3::new(0.1, 0.2, 0.3),
            Vector3::new(1.0, 2.0, 3.0),
            0.0,
        );
        assert!((m.euler - Vector3::new(0.0, 0.0, 0.4)).norm() < 1e-12);
        assert!((m.euler_rates - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-12);
        // W_dot omega is second order in the rates: small but present.
        assert!((m.euler_accel - Vector3::new(1.0, 2.0, 3.0)).norm() < 0.1);
    }
}
