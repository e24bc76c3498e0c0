//! Angle helpers: yaw wrapping, the heading rotation and ZYX Euler kinematics.
//!
//! Conventions (paper sec. 3): world x forward, y left, z up; attitude is the
//! right-handed ZYX Euler triple `[phi, theta, psi]` (roll, pitch, yaw), i.e.
//! `R = Rz(psi) Ry(theta) Rx(phi)` maps body vectors to world vectors.

use core::f64::consts::PI;
use nalgebra::{Matrix3, Vector2, Vector3};

/// Wrap an angle to `(-pi, pi]`.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    let r = a.rem_euclid(2.0 * PI); // [0, 2 pi)
    if r > PI { r - 2.0 * PI } else { r }
}

/// Express a world horizontal vector in the heading (yaw-rotated) frame:
/// `Rz(psi)^T v` restricted to x, y.
#[inline]
pub fn world_to_heading(psi: f64, v: Vector2<f64>) -> Vector2<f64> {
    let (s, c) = psi.sin_cos();
    Vector2::new(c * v.x + s * v.y, -s * v.x + c * v.y)
}

/// `W(phi, theta)` with `[phidot, thetadot, psidot]^T = W omega_body` (ZYX Euler).
///
/// Singular at `theta = +-pi/2` (the paper treats `|theta| >= 90 deg` as a crash).
#[inline]
pub fn euler_rate_matrix(phi: f64, theta: f64) -> Matrix3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let tt = st / ct;
    Matrix3::new(1.0, sp * tt, cp * tt, 0.0, cp, -sp, 0.0, sp / ct, cp / ct)
}

/// Time derivative of [`euler_rate_matrix`] along `(phidot, thetadot)`.
#[inline]
pub fn euler_rate_matrix_dot(phi: f64, theta: f64, phidot: f64, thetadot: f64) -> Matrix3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let tt = st / ct;
    let sec2 = 1.0 / (ct * ct);
    Matrix3::new(
        0.0,
        cp * tt * phidot + sp * sec2 * thetadot,
        -sp * tt * phidot + cp * sec2 * thetadot,
        0.0,
        -sp * phidot,
        -cp * phidot,
        0.0,
        cp / ct * phidot + sp * st * sec2 * thetadot,
        -sp / ct * phidot + cp * st * sec2 * thetadot,
    )
}

/// Exact ZYX conversion of body rates and body angular acceleration into
/// Euler-angle first and second derivatives:
/// `eul_dot = W omega`, `eul_ddot = W omega_dot + W_dot omega`.
#[inline]
pub fn body_to_euler_derivatives(
    euler: &Vector3<f64>,
    omega: &Vector3<f64>,
    omega_dot: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let w = euler_rate_matrix(euler.x, euler.y);
    let rates = w * omega;
    let wd = euler_rate_matrix_dot(euler.x, euler.y, rates.x, rates.y);
    (rates, w * omega_dot + wd * omega)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn wrap_pi_range_and_values() {
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert!((wrap_pi(3.0 * PI / 2.0) + FRAC_PI_2).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI / 2.0) - FRAC_PI_2).abs() < 1e-12);
        assert!((wrap_pi(0.1 + 6.0 * PI) - 0.1).abs() < 1e-9);
        assert!((wrap_pi(-0.1 - 4.0 * PI) + 0.1).abs() < 1e-9);
        for k in -50..50 {
            let w = wrap_pi(k as f64 * 0.37);
            assert!(w > -PI && w <= PI);
        }
    }

    #[test]
    fn heading_rotation_yaw_90() {
        // +1 m world x seen by a payload heading along world +y is 1 m to its right (-y).
        let v = world_to_heading(FRAC_PI_2, Vector2::new(1.0, 0.0));
        assert!((v - Vector2::new(0.0, -1.0)).norm() < 1e-12);
        let v = world_to_heading(FRAC_PI_2, Vector2::new(0.0, 1.0));
        assert!((v - Vector2::new(1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn euler_derivatives_match_finite_difference() {
        use nalgebra::{Rotation3, UnitQuaternion};
        // Integrate a body motion with constant angular acceleration, compare the
        // Euler-angle derivatives from the kinematics with central differences.
        let q0 = UnitQuaternion::from_euler_angles(0.2, -0.3, 0.7);
        let w0 = Vector3::new(0.4, -0.2, 0.3);
        let wd = Vector3::new(1.0, 0.5, -0.8);
        let att = |t: f64| -> Vector3<f64> {
            // fine Euler-integration of qdot = 1/2 q * omega (body)
            let n = 2000;
            let dt = t / n as f64;
            let mut q = q0;
            for k in 0..n {
                let tk = (k as f64 + 0.5) * dt;
                let w = w0 + wd * tk;
                q *= UnitQuaternion::from_scaled_axis(w * dt);
            }
            let r: Rotation3<f64> = q.to_rotation_matrix();
            let (a, b, c) = r.euler_angles();
            Vector3::new(a, b, c)
        };
        let t = 0.2;
        let dt = 1e-3;
        let (ep, e0, em) = (att(t + dt), att(t), att(t - dt));
        let num_rate = (ep - em) / (2.0 * dt);
        let num_acc = (ep - 2.0 * e0 + em) / (dt * dt);
        let (rate, acc) = body_to_euler_derivatives(&e0, &(w0 + wd * t), &wd);
        assert!((rate - num_rate).norm() < 1e-4, "{rate} vs {num_rate}");
        assert!((acc - num_acc).norm() < 2e-2, "{acc} vs {num_acc}");
    }
}
