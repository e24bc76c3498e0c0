//! First-order low-pass filter used to estimate `u0` (sec. 6.2: "the thrust
//! command of each robot with a 5.0-Hz low-pass filter").
//!
//! Exact discretization for a sample-and-hold input:
//! `y[k+1] = y[k] + alpha (u[k] - y[k])`, `alpha = 1 - exp(-2 pi fc h)`.

use crate::params::{ParamError, finite, positive};
use core::f64::consts::PI;

/// First-order low-pass, exact ZOH discretization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    alpha: f64,
    y: f64,
}

impl LowPass {
    /// Filter with cut-off `fc_hz` at sample period `h` (s), starting at `y0`.
    pub fn new(fc_hz: f64, h: f64, y0: f64) -> Result<Self, ParamError> {
        positive("cutoff_hz", fc_hz)?;
        positive("h", h)?;
        finite("y0", y0)?;
        Ok(Self {
            alpha: 1.0 - (-2.0 * PI * fc_hz * h).exp(),
            y: y0,
        })
    }

    /// Feed one sample (held for one period) and return the new output.
    #[inline]
    pub fn update(&mut self, u: f64) -> f64 {
        self.y += self.alpha * (u - self.y);
        self.y
    }

    /// Current output.
    #[inline]
    pub fn value(&self) -> f64 {
        self.y
    }

    /// Overwrite the state.
    #[inline]
    pub fn reset(&mut self, y: f64) {
        self.y = y;
    }

    /// Per-sample gain `alpha`.
    #[inline]
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_reaches_63_percent_at_time_constant_within_one_sample() {
        let fc = 5.0;
        let h = 0.005;
        let tau = 1.0 / (2.0 * PI * fc);
        let mut f = LowPass::new(fc, h, 0.0).unwrap();
        let target = 1.0 - (-1.0f64).exp();
        let mut k_cross = None;
        for k in 1..1000 {
            if f.update(1.0) >= target {
                k_cross = Some(k);
                break;
            }
        }
        let t = k_cross.unwrap() as f64 * h;
        assert!((t - tau).abs() <= h, "crossed at {t}, tau {tau}");
    }

    #[test]
    fn exact_discretization_matches_continuous_response() {
        let (fc, h) = (5.0, 0.001);
        let mut f = LowPass::new(fc, h, 2.0).unwrap();
        let n = 37;
        for _ in 0..n {
            f.update(5.0);
        }
        let t = n as f64 * h;
        let exact = 5.0 + (2.0 - 5.0) * (-2.0 * PI * fc * t).exp();
        assert!((f.value() - exact).abs() < 1e-12);
    }
}
