//! VG-ASSC building blocks, eqs. (assc) and (sw_gain).
//!
//! * [`SwitchingFunction`]: `rho(phi) = clamp(slope phi, U_n - u0, U_p - u0)`,
//!   so `u_s = rho(phi) + u0` always lies in `[U_n, U_p]`. The paper's slope
//!   `(U_p - U_n)/(phi_p - phi_n)` is circular (phi_p, phi_n are defined by the
//!   slope), so the slope is a free parameter and `phi_p = (U_p - u0)/slope`,
//!   `phi_n = (U_n - u0)/slope` follow from it.
//! * [`switching_gain`]: `K = k_high` if `phi eta > 0` else `k_low`.
//! * [`integrate_phi`]: one control period of `phi' = -K eta`, integrated exactly.

use crate::params::{ParamError, finite, positive};
use serde::{Deserialize, Serialize};

/// `rho` of eq. (assc) for one robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwitchingFunction {
    slope: f64,
    lo: f64,
    hi: f64,
}

impl SwitchingFunction {
    /// `rho` with the given slope (N per unit phi) for limits `[u_min, u_max]`
    /// around the offset `u0`. Requires `u_min <= u0 <= u_max`.
    pub fn new(slope: f64, u_min: f64, u_max: f64, u0: f64) -> Result<Self, ParamError> {
        positive("slope", slope)?;
        finite("u_min", u_min)?;
        finite("u_max", u_max)?;
        finite("u0", u0)?;
        if u_min >= u_max {
            return Err(ParamError::InvalidThrustLimits {
                min: u_min,
                max: u_max,
            });
        }
        if !(u_min..=u_max).contains(&u0) {
            return Err(ParamError::U0OutOfRange {
                u0,
                min: u_min,
                max: u_max,
            });
        }
        Ok(Self {
            slope,
            lo: u_min - u0,
            hi: u_max - u0,
        })
    }

    /// `rho(phi)`, eq. (assc).
    #[inline]
    pub fn eval(&self, phi: f64) -> f64 {
        (self.slope * phi).clamp(self.lo, self.hi)
    }

    /// `phi_n`: below it `rho = U_n - u0`.
    #[inline]
    pub fn phi_n(&self) -> f64 {
        self.lo / self.slope
    }

    /// `phi_p`: above it `rho = U_p - u0`.
    #[inline]
    pub fn phi_p(&self) -> f64 {
        self.hi / self.slope
    }

    /// Clamp `phi` to `[phi_n, phi_p]` (integrator anti-windup).
    #[inline]
    pub fn clamp_phi(&self, phi: f64) -> f64 {
        phi.clamp(self.phi_n(), self.phi_p())
    }

    /// Inverse of the linear part, clamped: the `phi` in `[phi_n, phi_p]`
    /// whose `rho(phi)` is closest to `rho_value`.
    #[inline]
    pub fn inverse(&self, rho_value: f64) -> f64 {
        self.clamp_phi(rho_value / self.slope)
    }

    /// Slope of the linear part.
    #[inline]
    pub fn slope(&self) -> f64 {
        self.slope
    }
}

/// Variable switching gain `K(phi, eta)`, eq. (sw_gain).
#[inline]
pub fn switching_gain(phi: f64, eta: f64, k_low: f64, k_high: f64) -> f64 {
    if phi * eta > 0.0 { k_high } else { k_low }
}

/// `phi` after one period `h` of `phi' = -K(phi, eta) eta` (eqs. (assc), (sw_gain)) with
/// `eta` held, integrated exactly, the gain switch included.
///
/// While `phi eta > 0`, `phi` runs towards 0 at `k_high |eta|`; if it reaches 0 inside the
/// period (at `t* = phi / (k_high eta)`), the rest of the period runs at `k_low` away from
/// 0: `phi_new = -k_low eta (h - t*) = (k_low / k_high) phi - h k_low eta`. With
/// `phi eta <= 0` the gain is `k_low` for the whole period. The result is continuous in
/// `phi`: a residue of 1e-13 on either side of 0 gives the same update to within 1e-13, so
/// rounding no longer chooses between `k_high` and `k_low` (an Euler step with `K` taken at
/// the start of the period is discontinuous at `phi = 0`).
#[inline]
pub fn integrate_phi(phi: f64, eta: f64, h: f64, k_low: f64, k_high: f64) -> PhiStep {
    if phi * eta > 0.0 {
        let full = phi - h * k_high * eta;
        if full * phi > 0.0 {
            // still on the k_high side at the end of the period
            PhiStep {
                phi: full,
                k: k_high,
            }
        } else {
            let t_switch = phi / (k_high * eta);
            PhiStep {
                phi: (k_low / k_high) * phi - h * k_low * eta,
                k: (k_high * t_switch + k_low * (h - t_switch)) / h,
            }
        }
    } else {
        PhiStep {
            phi: phi - h * k_low * eta,
            k: k_low,
        }
    }
}

/// One period of [`integrate_phi`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiStep {
    /// `phi` at the end of the period.
    pub phi: f64,
    /// The gain averaged over the period: `k_low` or `k_high`, or between them when the
    /// switch fell inside the period.
    pub k: f64,
}

/// Gains of one robot's VG-ASSC.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AsscGains {
    /// `underline k`: gain when `phi eta <= 0`, and the fixed gain before the u0 latch.
    pub k_low: f64,
    /// `overline k`: gain when `phi eta > 0` (after the latch).
    pub k_high: f64,
    /// Slope of `rho` in N per unit `phi`.
    pub slope: f64,
}

impl Default for AsscGains {
    /// Table sim_prm: `k_high = 49`, `k_low = 7`; slope 1 N per unit phi.
    fn default() -> Self {
        Self {
            k_low: 7.0,
            k_high: 49.0,
            slope: 1.0,
        }
    }
}

impl AsscGains {
    /// Check `0 < k_low <= k_high` and `slope > 0`.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("k_low", self.k_low)?;
        positive("k_high", self.k_high)?;
        positive("slope", self.slope)?;
        if self.k_low > self.k_high {
            return Err(ParamError::InvalidSwitchingGains {
                k_low: self.k_low,
                k_high: self.k_high,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rho_saturation_keeps_us_within_limits() {
        let (umin, umax, u0) = (0.5, 12.0, 4.3);
        for &slope in &[0.2, 1.0, 7.5] {
            let r = SwitchingFunction::new(slope, umin, umax, u0).unwrap();
            for k in -400..=400 {
                let phi = k as f64 * 0.25;
                let us = r.eval(phi) + u0;
                assert!((umin - 1e-12..=umax + 1e-12).contains(&us), "{us}");
            }
            assert!((r.eval(r.phi_p()) + u0 - umax).abs() < 1e-12);
            assert!((r.eval(r.phi_n()) + u0 - umin).abs() < 1e-12);
            assert!((r.eval(1e9) + u0 - umax).abs() < 1e-12);
            assert!((r.eval(-1e9) + u0 - umin).abs() < 1e-12);
            // linear part
            assert!((r.eval(0.3) - slope * 0.3).abs() < 1e-12);
            assert_eq!(r.eval(0.0), 0.0);
        }
    }

    #[test]
    fn inverse_is_clamped_inverse_of_linear_part() {
        let r = SwitchingFunction::new(2.0, 0.0, 10.0, 4.0).unwrap();
        assert!((r.inverse(3.0) - 1.5).abs() < 1e-15);
        assert!((r.eval(r.inverse(-3.9)) + 3.9).abs() < 1e-12);
        assert_eq!(r.inverse(100.0), r.phi_p());
        assert_eq!(r.inverse(-100.0), r.phi_n());
    }

    #[test]
    fn switching_gain_four_sign_cases() {
        let (kl, kh) = (7.0, 49.0);
        assert_eq!(switching_gain(1.0, 2.0, kl, kh), kh); // + +
        assert_eq!(switching_gain(-1.0, -2.0, kl, kh), kh); // - -
        assert_eq!(switching_gain(1.0, -2.0, kl, kh), kl); // + -
        assert_eq!(switching_gain(-1.0, 2.0, kl, kh), kl); // - +
        assert_eq!(switching_gain(0.0, 2.0, kl, kh), kl); // boundary: phi eta = 0
        assert_eq!(switching_gain(1.0, 0.0, kl, kh), kl);
    }

    /// The exact step against a fine Euler integration of the switched ODE, on both sides of
    /// the switch and across it.
    #[test]
    fn integrate_phi_is_the_exact_switched_flow() {
        let (h, kl, kh) = (0.005, 7.0, 49.0);
        let fine = |mut phi: f64, eta: f64| {
            let n = 200_000;
            for _ in 0..n {
                phi -= h / n as f64 * switching_gain(phi, eta, kl, kh) * eta;
            }
            phi
        };
        for &(phi, eta) in &[
            (0.3, 1.0),    // k_high throughout
            (0.1, 1.0),    // crosses 0 at t* = 0.1/49 < h
            (-0.1, -1.0),  // the same, mirrored
            (0.1, -1.0),   // k_low throughout
            (0.0, 2.0),    // from 0: k_low
            (1e-13, 2.0),  // a residue either side of 0 ...
            (-1e-13, 2.0), // ... gives the same update
        ] {
            let exact = integrate_phi(phi, eta, h, kl, kh).phi;
            // the reference's own error: one sub-step at the wrong gain, h/n k_high |eta| = 5e-6
            assert!((exact - fine(phi, eta)).abs() < 1e-5, "{phi} {eta}");
        }
        let a = integrate_phi(1e-13, 2.0, h, kl, kh).phi;
        let b = integrate_phi(-1e-13, 2.0, h, kl, kh).phi;
        assert_eq!(integrate_phi(0.3, 1.0, h, kl, kh).k, kh);
        assert_eq!(integrate_phi(0.1, -1.0, h, kl, kh).k, kl);
        let crossing = integrate_phi(0.1, 1.0, h, kl, kh).k;
        assert!(kl < crossing && crossing < kh);
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        // the Euler step with K at the start of the period is not continuous there
        let euler = |phi: f64| phi - h * switching_gain(phi, 2.0, kl, kh) * 2.0;
        assert!((euler(1e-13) - euler(-1e-13)).abs() > 0.4);
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        assert!(SwitchingFunction::new(0.0, 0.0, 1.0, 0.5).is_err());
        assert!(SwitchingFunction::new(1.0, 1.0, 1.0, 1.0).is_err());
        assert!(SwitchingFunction::new(1.0, 0.0, 1.0, 1.5).is_err());
        assert!(
            AsscGains {
                k_low: 50.0,
                k_high: 49.0,
                slope: 1.0
            }
            .validate()
            .is_err()
        );
        assert!(AsscGains::default().validate().is_ok());
    }
}
