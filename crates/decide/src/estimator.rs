//! What the daemon estimates itself from the latest messages: the body angular acceleration
//! (a filtered finite difference of the body rates) and the kinematic vertical acceleration
//! (from the accelerometer's specific force). Pure functions and plain state; no IO.

use nalgebra::{UnitQuaternion, Vector3};

/// Default cut-off of the angular-acceleration low-pass [Hz].
pub const DEFAULT_CUTOFF_HZ: f64 = 30.0;
/// A gap between two rate samples longer than this restarts the difference [s].
pub const MAX_RATE_GAP_S: f64 = 0.1;

/// Angular acceleration from body rates: the raw difference `(w_k - w_j) / (t_k - t_j)` of
/// the two latest *distinct* samples (sender stamps), held until the next new sample, fed
/// every tick through a first-order low-pass discretized exactly at the tick period `h`:
/// `y += alpha (raw - y)`, `alpha = 1 - exp(-2 pi fc h)`.
#[derive(Debug, Clone, Copy)]
pub struct RateDerivative {
    alpha: f64,
    last: Option<(u64, Vector3<f64>)>,
    raw: Vector3<f64>,
    filtered: Vector3<f64>,
}

impl RateDerivative {
    /// `cutoff_hz` > 0 and `h` > 0 (a non-positive cut-off disables the filter: alpha 1).
    pub fn new(cutoff_hz: f64, h: f64) -> Self {
        let alpha = if cutoff_hz > 0.0 && h > 0.0 {
            1.0 - (-2.0 * std::f64::consts::PI * cutoff_hz * h).exp()
        } else {
            1.0
        };
        Self {
            alpha,
            last: None,
            raw: Vector3::zeros(),
            filtered: Vector3::zeros(),
        }
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Forget everything (e.g. when the rate source changes).
    pub fn reset(&mut self) {
        self.last = None;
        self.raw = Vector3::zeros();
        self.filtered = Vector3::zeros();
    }

    /// One tick with the rate sample in use (`time_us` = its sender stamp). Returns the
    /// filtered body angular acceleration [rad/s^2].
    pub fn update(&mut self, time_us: u64, rates: Vector3<f64>) -> Vector3<f64> {
        match self.last {
            Some((t, _)) if t == time_us => {}
            Some((t, w)) if time_us > t => {
                let dt = (time_us - t) as f64 * 1e-6;
                self.raw = if dt <= MAX_RATE_GAP_S {
                    (rates - w) / dt
                } else {
                    Vector3::zeros()
                };
                self.last = Some((time_us, rates));
            }
            // First sample, or the sender's clock went backwards (restart): start over.
            _ => {
                self.raw = Vector3::zeros();
                self.last = Some((time_us, rates));
            }
        }
        self.filtered += (self.raw - self.filtered) * self.alpha;
        self.filtered
    }

    pub fn value(&self) -> Vector3<f64> {
        self.filtered
    }
}

/// Kinematic vertical acceleration `zddot` [m/s^2] (paper frame, z up): the world vertical
/// component of the specific force (body FLU, `+g` up at rest) minus `g`.
pub fn vertical_acceleration(
    attitude: &UnitQuaternion<f64>,
    specific_force_body: &Vector3<f64>,
    g: f64,
) -> f64 {
    (attitude * specific_force_body).z - g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_converges_to_its_slope() {
        let h = 0.005;
        let mut d = RateDerivative::new(30.0, h);
        let slope = Vector3::new(2.0, -1.0, 0.5);
        let mut out = Vector3::zeros();
        for k in 0..200u64 {
            let t = k * 5_000;
            out = d.update(t, slope * (t as f64 * 1e-6));
        }
        assert!((out - slope).norm() < 1e-9, "{out}");
    }

    #[test]
    fn filter_step_is_first_order() {
        let h = 0.005;
        let mut d = RateDerivative::new(30.0, h);
        let alpha = d.alpha();
        assert!((alpha - (1.0 - (-2.0 * std::f64::consts::PI * 30.0 * h).exp())).abs() < 1e-15);
        // A rate step of 1 rad/s over one sample: raw 200 rad/s^2 held afterwards.
        d.update(0, Vector3::zeros());
        let first = d.update(5_000, Vector3::new(1.0, 0.0, 0.0));
        assert!((first.x - alpha * 200.0).abs() < 1e-9);
        // Same sample again (no new data this tick): raw is held, the filter still moves.
        let second = d.update(5_000, Vector3::new(1.0, 0.0, 0.0));
        assert!((second.x - (first.x + alpha * (200.0 - first.x))).abs() < 1e-9);
        // A constant rate after that: raw 0, decays.
        let third = d.update(10_000, Vector3::new(1.0, 0.0, 0.0));
        assert!((third.x - second.x * (1.0 - alpha)).abs() < 1e-9);
    }

    #[test]
    fn slower_samples_use_their_own_spacing() {
        // Samples every 10 ms, ticks every 5 ms: the difference uses 10 ms.
        let mut d = RateDerivative::new(1e6, 0.005); // alpha ~ 1: no filtering
        d.update(0, Vector3::zeros());
        d.update(0, Vector3::zeros());
        let a = d.update(10_000, Vector3::new(0.0, 0.0, 0.1));
        assert!((a.z - 10.0).abs() < 1e-6);
        let b = d.update(10_000, Vector3::new(0.0, 0.0, 0.1));
        assert!((b.z - 10.0).abs() < 1e-6);
    }

    #[test]
    fn gap_and_restart_reset_the_difference() {
        let mut d = RateDerivative::new(1e6, 0.005);
        d.update(1_000_000, Vector3::zeros());
        let a = d.update(2_000_000, Vector3::new(5.0, 0.0, 0.0));
        assert!(a.norm() < 1e-9, "1 s gap is not differentiated");
        let b = d.update(0, Vector3::new(5.0, 0.0, 0.0));
        assert!(b.norm() < 1e-9, "clock went backwards");
    }

    #[test]
    fn vertical_acceleration_level_and_tilted() {
        let g = 9.81;
        let level = UnitQuaternion::identity();
        assert!(vertical_acceleration(&level, &Vector3::new(0.0, 0.0, g), g).abs() < 1e-12);
        assert!(
            (vertical_acceleration(&level, &Vector3::new(0.0, 0.0, g + 1.0), g) - 1.0).abs()
                < 1e-12
        );
        // Tilted 30 deg in roll, thrust along body z giving exactly hover: f_z = g / cos.
        let roll = 30f64.to_radians();
        let q = UnitQuaternion::from_euler_angles(roll, 0.0, 0.0);
        let f = Vector3::new(0.0, 0.0, g / roll.cos());
        assert!(vertical_acceleration(&q, &f, g).abs() < 1e-12);
        // Free fall: no specific force.
        assert!((vertical_acceleration(&q, &Vector3::zeros(), g) + g).abs() < 1e-12);
    }
}
