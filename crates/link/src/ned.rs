//! Coordinate conversion: the one place that converts between PX4's coordinate systems
//! (NED/FRD) and the paper's (z up). In this crate "frame" means a MAVLink wire frame
//! (`wire`); coordinate systems live here.
//!
//! PX4 reports world quantities in local NED (x north, y east, z down) and body quantities
//! in FRD (x forward, y right, z down). scratchteam works in the paper's frame: world x
//! forward (taken as north), y left, z up; body FLU. Both conversions are the same constant
//! rotation by 180 degrees about x, `T = diag(1, -1, -1)`, which is its own inverse:
//!
//! | quantity | PX4 | paper |
//! |---|---|---|
//! | position, velocity, acceleration | `(n, e, d)` | `(n, -e, -d)` |
//! | body vectors (rates, specific force) | `(f, r, d)` | `(f, -r, -d)` |
//! | rotation body->world | `R_ned` | `T R_ned T` |
//! | Euler angles (Z-Y-X) | `(roll, pitch, yaw)` | `(roll, -pitch, -yaw)` |
//! | quaternion `(w, x, y, z)` | `q_ned` | `(w, x, -y, -z)` |
//!
//! No other module of the workspace converts coordinates; see `docs/frames.md`.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// `T v` with `T = diag(1, -1, -1)`.
#[inline]
fn flip(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, -v.y, -v.z)
}

/// A local NED world vector (position, velocity, acceleration) in the paper's world frame.
#[inline]
pub fn ned_to_world(v: Vector3<f64>) -> Vector3<f64> {
    flip(v)
}

/// A paper world vector in local NED.
#[inline]
pub fn world_to_ned(v: Vector3<f64>) -> Vector3<f64> {
    flip(v)
}

/// A body FRD vector (angular rate, specific force) in body FLU.
#[inline]
pub fn frd_to_flu(v: Vector3<f64>) -> Vector3<f64> {
    flip(v)
}

/// A body FLU vector in body FRD.
#[inline]
pub fn flu_to_frd(v: Vector3<f64>) -> Vector3<f64> {
    flip(v)
}

/// Attitude (body FRD -> local NED) as attitude in the paper's frame (body FLU -> world).
#[inline]
pub fn quat_ned_to_world(q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let q = q.quaternion();
    UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.i, -q.j, -q.k))
}

/// Attitude in the paper's frame as PX4 attitude (body FRD -> local NED).
#[inline]
pub fn quat_world_to_ned(q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    // The map (w, x, y, z) -> (w, x, -y, -z) is an involution.
    quat_ned_to_world(q)
}

/// Z-Y-X Euler angles `R = Rz(yaw) Ry(pitch) Rx(roll)` in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Euler {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl Euler {
    pub fn new(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self { roll, pitch, yaw }
    }

    /// The Euler angles of a rotation (pitch in [-pi/2, pi/2]).
    pub fn of(q: &UnitQuaternion<f64>) -> Self {
        let (roll, pitch, yaw) = q.euler_angles();
        Self { roll, pitch, yaw }
    }

    /// The rotation `Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn to_quaternion(self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(self.roll, self.pitch, self.yaw)
    }
}

/// PX4 Euler angles (NED/FRD) as the paper's Euler angles.
#[inline]
pub fn euler_ned_to_world(e: Euler) -> Euler {
    Euler::new(e.roll, -e.pitch, -e.yaw)
}

/// The paper's Euler angles as PX4 Euler angles (NED/FRD).
#[inline]
pub fn euler_world_to_ned(e: Euler) -> Euler {
    euler_ned_to_world(e)
}

/// A PX4 yaw angle (about NED down, 0 = north, +90 deg = east) as the paper's yaw.
#[inline]
pub fn yaw_ned_to_world(yaw: f64) -> f64 {
    -yaw
}

/// The paper's yaw as a PX4 yaw angle.
#[inline]
pub fn yaw_world_to_ned(yaw: f64) -> f64 {
    -yaw
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// SplitMix64: a small deterministic generator so the tests need no extra crate.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn vector(&mut self) -> Vector3<f64> {
            Vector3::new(
                self.uniform(-10.0, 10.0),
                self.uniform(-10.0, 10.0),
                self.uniform(-10.0, 10.0),
            )
        }
        fn quaternion(&mut self) -> UnitQuaternion<f64> {
            loop {
                let q = Quaternion::new(
                    self.uniform(-1.0, 1.0),
                    self.uniform(-1.0, 1.0),
                    self.uniform(-1.0, 1.0),
                    self.uniform(-1.0, 1.0),
                );
                if q.norm() > 0.1 {
                    return UnitQuaternion::from_quaternion(q);
                }
            }
        }
    }

    fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn vectors_round_trip() {
        let mut rng = Rng(1);
        for _ in 0..200 {
            let v = rng.vector();
            assert!(close(world_to_ned(ned_to_world(v)), v));
            assert!(close(ned_to_world(world_to_ned(v)), v));
            assert!(close(flu_to_frd(frd_to_flu(v)), v));
            assert!(close(frd_to_flu(flu_to_frd(v)), v));
        }
    }

    #[test]
    fn ned_position_hand_value() {
        // 1 m north, 2 m east, 3 m down: forward 1, right 2 (y = -2), below (z = -3).
        let p = ned_to_world(Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(p, Vector3::new(1.0, -2.0, -3.0));
        // An accelerometer at rest in FRD reads -g along body z (specific force up).
        let f = frd_to_flu(Vector3::new(0.0, 0.0, -9.81));
        assert_eq!(f, Vector3::new(0.0, 0.0, 9.81));
    }

    #[test]
    fn quaternions_round_trip_and_rotate_consistently() {
        let mut rng = Rng(7);
        for _ in 0..500 {
            let q_ned = rng.quaternion();
            let q_paper = quat_ned_to_world(q_ned);
            let back = quat_world_to_ned(q_paper);
            assert!(back.angle_to(&q_ned) < 1e-9, "round trip");
            assert!((q_paper.quaternion().norm() - 1.0).abs() < 1e-12);

            // A body FRD vector rotated into NED, then converted, equals the vector
            // converted to FLU and rotated with the paper attitude.
            let v_frd = rng.vector();
            let via_ned = ned_to_world(q_ned * v_frd);
            let via_paper = q_paper * frd_to_flu(v_frd);
            assert!(close(via_ned, via_paper), "{via_ned} vs {via_paper}");

            // Rotation matrices: R_paper = T R_ned T.
            let t = nalgebra::Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
            let r = t * q_ned.to_rotation_matrix().matrix() * t;
            assert!((r - q_paper.to_rotation_matrix().matrix()).norm() < 1e-9);
        }
    }

    #[test]
    fn euler_matches_quaternion_conversion() {
        let mut rng = Rng(11);
        for _ in 0..500 {
            let e_ned = Euler::new(
                rng.uniform(-3.0, 3.0),
                rng.uniform(-1.5, 1.5),
                rng.uniform(-3.0, 3.0),
            );
            let e_paper = euler_ned_to_world(e_ned);
            assert_eq!(euler_world_to_ned(e_paper), e_ned);
            let via_quat = quat_ned_to_world(e_ned.to_quaternion());
            assert!(via_quat.angle_to(&e_paper.to_quaternion()) < 1e-9);
            let e_back = Euler::of(&via_quat);
            assert!((e_back.roll - e_paper.roll).abs() < 1e-9);
            assert!((e_back.pitch - e_paper.pitch).abs() < 1e-9);
            assert!((e_back.yaw - e_paper.yaw).abs() < 1e-9);
        }
    }

    #[test]
    fn nose_up_is_positive_px4_pitch_and_negative_paper_pitch() {
        let pitch = 0.3;
        let q_ned = Euler::new(0.0, pitch, 0.0).to_quaternion();
        // Nose (body +x) in NED points up: negative down component.
        let nose_ned = q_ned * Vector3::x();
        assert!(nose_ned.z < 0.0);
        let q_paper = quat_ned_to_world(q_ned);
        let nose_paper = q_paper * Vector3::x();
        assert!(nose_paper.z > 0.0, "nose up in the z-up frame");
        let e = Euler::of(&q_paper);
        assert!((e.pitch + pitch).abs() < 1e-12, "paper pitch {}", e.pitch);
        // And a positive paper pitch tips the thrust (body +z) forward, as in the model.
        let tipped = Euler::new(0.0, 0.2, 0.0).to_quaternion() * Vector3::z();
        assert!(tipped.x > 0.0);
    }

    #[test]
    fn facing_east_is_negative_paper_yaw() {
        let q_ned = Euler::new(0.0, 0.0, FRAC_PI_2).to_quaternion();
        let nose_ned = q_ned * Vector3::x();
        assert!(close(nose_ned, Vector3::new(0.0, 1.0, 0.0)), "east");
        let q_paper = quat_ned_to_world(q_ned);
        let nose_paper = q_paper * Vector3::x();
        assert!(
            close(nose_paper, Vector3::new(0.0, -1.0, 0.0)),
            "right = -y"
        );
        let e = Euler::of(&q_paper);
        assert!((e.yaw + FRAC_PI_2).abs() < 1e-12);
        assert_eq!(yaw_ned_to_world(FRAC_PI_2), -FRAC_PI_2);
        assert_eq!(yaw_world_to_ned(yaw_ned_to_world(0.4)), 0.4);
    }

    #[test]
    fn roll_keeps_its_sign() {
        // PX4 roll right-wing-down = +roll about forward; in FLU that is the left side up,
        // which is also + roll about forward.
        let q_ned = Euler::new(0.25, 0.0, 0.0).to_quaternion();
        let e = Euler::of(&quat_ned_to_world(q_ned));
        assert!((e.roll - 0.25).abs() < 1e-12);
        let left_wing_paper = quat_ned_to_world(q_ned) * Vector3::y();
        assert!(left_wing_paper.z > 0.0, "left side lifts");
    }
}
