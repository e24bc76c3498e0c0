//! One robot's decentralized controller: RFC term (eq. (uf_dec)) plus
//! VG-ASSC (eqs. (assc), (sw_gain)) on its own row of the approximated
//! output (eq. (out4)), with the u0 estimation/latch of sec. 5.1 / 6.2.
//!
//! Discretization at period `h` (sample-and-hold `eta`), in this order:
//! ```text
//! eta_k   = (G_i C) xi_k + (G_i Dhat) a_k                     eq. (out4)
//! u_f,k   = -(F xi_k)_i                                      eq. (uf_dec)
//! phi_k+1 = clamp(phi_k - h k_low eta_k, phi_n, phi_p)       before the latch (sec. 5.1)
//!         = clamp(flow_h(phi_k; eta_k), phi_n, phi_p)        after: phi' = -K(phi, eta) eta
//!                                                            integrated exactly over h,
//!                                                            the switch inside the period
//!                                                            included (eq. (sw_gain))
//! u_s,k   = rho(phi_k+1) + u0                                eq. (assc), at the updated phi
//! u_k     = clamp(u_f,k + u_s,k, U_n, U_p)
//! y_k+1   = y_k + alpha (u_k - y_k), alpha = 1 - exp(-2 pi fc h)   u0 low-pass
//! ```
//! rho is evaluated at the updated `phi_k+1`, so the sample `eta_k` acts on the command of
//! the same tick (the integrator `h z/(z-1)`). Evaluating it at `phi_k` (before the update)
//! adds one sample of delay to the integral loop: on a static plant with loop gain
//! `a = h K slope b` the old order has the characteristic polynomial `z^2 - z + a` (stable
//! for `a < 1`), this order `z - 1 + a` (stable for `a < 2`): twice the gain margin.
//! Every type is fixed-size (stack only); `step` performs no allocation.

use crate::assc::{AsscGains, PhiStep, SwitchingFunction, integrate_phi};
use crate::error::{BroadcastError, STATE_DIM};
use crate::lowpass::LowPass;
use crate::output::{EtaRow, OutputApprox, OutputMatrix};
use crate::params::{ParamError, all_finite, finite, positive};
use nalgebra::{Matrix4, RowSVector, RowVector4, SMatrix};

/// Default u0 low-pass cut-off, Hz (sec. 6.2).
pub const DEFAULT_U0_CUTOFF_HZ: f64 = 5.0;

/// Thrust limits of one robot, N.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ThrustLimits {
    /// `U_n`: minimum thrust, N.
    pub min: f64,
    /// `U_p`: maximum thrust, N.
    pub max: f64,
}

/// Everything one robot needs; it owns only its own rows of `F` and `G`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams {
    /// Quadrant index `i` in `0..4`.
    pub quadrant: usize,
    /// Row `i` of the RFC gain `F` (1 x 12).
    pub f_row: RowSVector<f64, STATE_DIM>,
    /// Row `i` of `G` (1 x 4).
    pub g_row: RowVector4<f64>,
    /// Shared design constants `C`, `Dhat` (copied).
    pub output: OutputApprox,
    /// Own thrust limits `[U_n, U_p]`, N.
    pub limits: ThrustLimits,
    /// VG-ASSC gains and `rho` slope.
    pub gains: AsscGains,
    /// Initial hover thrust `u0`, N (design mass * g / number of robots).
    pub u0: f64,
    /// Control period, s.
    pub h: f64,
    /// Cut-off of the u0 low-pass, Hz.
    pub u0_cutoff_hz: f64,
}

impl RobotParams {
    /// Pick row `quadrant` of the team design matrices `F` (4 x 12) and `G` (4 x 4).
    #[allow(clippy::too_many_arguments)]
    pub fn from_design(
        quadrant: usize,
        f: &SMatrix<f64, 4, STATE_DIM>,
        g: &Matrix4<f64>,
        c: &OutputMatrix,
        d_hat: &Matrix4<f64>,
        limits: ThrustLimits,
        gains: AsscGains,
        u0: f64,
        h: f64,
    ) -> Result<Self, ParamError> {
        if quadrant >= 4 {
            return Err(ParamError::InvalidQuadrant(quadrant));
        }
        Ok(Self {
            quadrant,
            f_row: f.row(quadrant).into_owned(),
            g_row: g.row(quadrant).into_owned(),
            output: OutputApprox::new(*c, *d_hat),
            limits,
            gains,
            u0,
            h,
            u0_cutoff_hz: DEFAULT_U0_CUTOFF_HZ,
        })
    }
}

/// Internals of one step, for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotStep {
    /// `eta_i` (eq. (out4)).
    pub eta: f64,
    /// `phi_k+1`: the integrator state this step's output used (after the update).
    pub phi: f64,
    /// Gain `K` of the integrator update, averaged over the period (between `k_low` and
    /// `k_high` when the switch fell inside it).
    pub k: f64,
    /// RFC term `u_f = -(F xi)_i`, N.
    pub u_f: f64,
    /// VG-ASSC term `u_s = rho(phi) + u0`, N.
    pub u_s: f64,
    /// Command sent to the actuator, N (0 when failed).
    pub u: f64,
    /// `u_f + u_s` was outside `[U_n, U_p]` and got clipped.
    pub clipped: bool,
    /// The robot was flagged failed.
    pub failed: bool,
    /// u0 had been latched (variable gain active).
    pub latched: bool,
}

/// Decentralized controller of robot `j` in quadrant `i`.
#[derive(Debug, Clone, Copy)]
pub struct RobotController {
    params: RobotParams,
    eta_row: EtaRow,
    rho: SwitchingFunction,
    u0: f64,
    phi: f64,
    filter: LowPass,
    latched: bool,
    failed: bool,
    last: RobotStep,
}

impl RobotController {
    /// Validate the parameters and start at `phi = 0`, filter at `u0`, not latched.
    pub fn new(params: RobotParams) -> Result<Self, ParamError> {
        if params.quadrant >= 4 {
            return Err(ParamError::InvalidQuadrant(params.quadrant));
        }
        all_finite("f_row", params.f_row.iter())?;
        all_finite("g_row", params.g_row.iter())?;
        all_finite("C", params.output.c.iter())?;
        all_finite("Dhat", params.output.d_hat.iter())?;
        params.gains.validate()?;
        positive("h", params.h)?;
        finite("u0", params.u0)?;
        let rho = SwitchingFunction::new(
            params.gains.slope,
            params.limits.min,
            params.limits.max,
            params.u0,
        )?;
        let filter = LowPass::new(params.u0_cutoff_hz, params.h, params.u0)?;
        Ok(Self {
            eta_row: params.output.fold_row(&params.g_row),
            rho,
            u0: params.u0,
            phi: 0.0,
            filter,
            latched: false,
            failed: false,
            last: RobotStep {
                eta: 0.0,
                phi: 0.0,
                k: params.gains.k_low,
                u_f: 0.0,
                u_s: params.u0,
                u: params.u0,
                clipped: false,
                failed: false,
                latched: false,
            },
            params,
        })
    }

    /// One control period: returns the thrust command in N.
    #[inline]
    pub fn step(&mut self, e: &BroadcastError) -> f64 {
        self.step_detailed(e).u
    }

    /// One control period, returning the internals as well.
    pub fn step_detailed(&mut self, e: &BroadcastError) -> RobotStep {
        let eta = self.eta_row.eval(e); // eq. (out4), own row only
        let u_f = -self.params.f_row.dot(&e.xi.transpose()); // eq. (uf_dec)
        let AsscGains { k_low, k_high, .. } = self.params.gains;
        let h = self.params.h;
        // phi' = -K eta (eqs. (assc), (sw_gain)) over the period, before rho is evaluated
        // (module docs); k_low is the fixed gain until u0 is known (sec. 5.1).
        let step = if self.latched {
            integrate_phi(self.phi, eta, h, k_low, k_high)
        } else {
            PhiStep {
                phi: self.phi - h * k_low * eta,
                k: k_low,
            }
        };
        let (phi_next, k) = (step.phi, step.k);
        if !self.failed {
            self.phi = self.rho.clamp_phi(phi_next);
        }
        let u_s = self.rho.eval(self.phi) + self.u0; // eq. (assc)
        let raw = u_f + u_s;
        let lim = self.params.limits;
        let clipped = raw < lim.min || raw > lim.max;
        let u = if self.failed {
            // Failed rotor: no thrust, integrator and u0 filter frozen.
            0.0
        } else {
            let u = raw.clamp(lim.min, lim.max);
            self.filter.update(u);
            u
        };
        self.last = RobotStep {
            eta,
            phi: self.phi,
            k,
            u_f,
            u_s,
            u,
            clipped,
            failed: self.failed,
            latched: self.latched,
        };
        self.last
    }

    /// Latch `u0` := the low-passed own command and switch to the variable
    /// gain. `phi` is shifted so that `u_s = rho(phi) + u0` is unchanged
    /// (no thrust step at the latch).
    pub fn latch_u0(&mut self) {
        let lim = self.params.limits;
        let u_s_old = self.rho.eval(self.phi) + self.u0;
        let u0_new = self.filter.value().clamp(lim.min, lim.max);
        // Cannot fail: slope validated, limits validated, u0_new within limits.
        if let Ok(rho) = SwitchingFunction::new(self.params.gains.slope, lim.min, lim.max, u0_new) {
            self.rho = rho;
            self.u0 = u0_new;
            self.phi = self.rho.inverse(u_s_old - u0_new);
            self.latched = true;
        }
    }

    /// Flag the robot failed (`true`) or healthy (`false`).
    ///
    /// A failed robot outputs 0 N and freezes `phi` and the u0 filter: its
    /// thrust no longer acts on the payload, so integrating `eta` would only
    /// wind `phi` up along an open loop, and filtering 0 N would corrupt a
    /// later latch. On recovery it resumes from the pre-failure state.
    pub fn set_failed(&mut self, failed: bool) {
        self.failed = failed;
    }

    /// Internals of the last step.
    #[inline]
    pub fn last(&self) -> RobotStep {
        self.last
    }

    /// Current integrator state `phi` (the one the last output used).
    #[inline]
    pub fn phi(&self) -> f64 {
        self.phi
    }

    /// Hover offset `u0` in use, N.
    #[inline]
    pub fn u0(&self) -> f64 {
        self.u0
    }

    /// Low-passed own command (the value a latch would take), N.
    #[inline]
    pub fn u0_estimate(&self) -> f64 {
        self.filter.value()
    }

    /// Whether `latch_u0` has been called.
    #[inline]
    pub fn is_latched(&self) -> bool {
        self.latched
    }

    /// Whether the robot is flagged failed.
    #[inline]
    pub fn is_failed(&self) -> bool {
        self.failed
    }

    /// `[phi_n, phi_p]` of the current `rho`.
    #[inline]
    pub fn phi_range(&self) -> (f64, f64) {
        (self.rho.phi_n(), self.rho.phi_p())
    }

    /// The parameters this controller was built with.
    #[inline]
    pub fn params(&self) -> &RobotParams {
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::idx;
    use crate::output::OutputCoeffs;
    use nalgebra::{SVector, Vector3, Vector4};

    const G: f64 = 9.81;
    const H: f64 = 0.005;

    fn f_matrix() -> SMatrix<f64, 4, 12> {
        let mut f = SMatrix::<f64, 4, 12>::zeros();
        for i in 0..4 {
            for k in 0..12 {
                f[(i, k)] = (i as f64 + 1.0) * 0.1 + 0.01 * k as f64;
            }
        }
        f
    }

    fn params(quadrant: usize, f: SMatrix<f64, 4, 12>, g: Matrix4<f64>) -> RobotParams {
        let oa = OutputCoeffs::paper_rectangle().output_approx(G);
        RobotParams::from_design(
            quadrant,
            &f,
            &g,
            &oa.c,
            &oa.d_hat,
            ThrustLimits {
                min: 0.0,
                max: 12.0,
            },
            AsscGains::default(),
            3.5 * G / 8.0,
            H,
        )
        .unwrap()
    }

    fn err_with(xi: SVector<f64, 12>) -> BroadcastError {
        BroadcastError {
            xi,
            zddot_e: 0.0,
            phiddot_e: Vector3::zeros(),
        }
    }

    /// Error whose only nonzero entry is z_e: with G = I row 2 gives eta = c_z0 z_e.
    fn z_error(z: f64) -> BroadcastError {
        let mut xi = SVector::zeros();
        xi[idx::Z] = z;
        err_with(xi)
    }

    #[test]
    fn rfc_term_sign_and_row_selection() {
        let f = f_matrix();
        let mut xi = SVector::<f64, 12>::zeros();
        xi[idx::Z] = 0.3;
        xi[idx::PITCH] = -0.2;
        xi[idx::YAW_RATE] = 0.5;
        for i in 0..4 {
            let mut c = RobotController::new(params(i, f, Matrix4::zeros())).unwrap();
            let s = c.step_detailed(&err_with(xi));
            let expected = -(f.row(i) * xi)[0];
            assert!((s.u_f - expected).abs() < 1e-12, "quadrant {i}");
            // G = 0 -> eta = 0, phi = 0 -> u = u0 + u_f
            assert!((s.u - (c.u0() + expected)).abs() < 1e-12);
        }
        assert!(
            RobotParams::from_design(
                4,
                &f,
                &Matrix4::zeros(),
                &OutputMatrix::zeros(),
                &Matrix4::zeros(),
                ThrustLimits { min: 0.0, max: 1.0 },
                AsscGains::default(),
                0.5,
                H
            )
            .is_err()
        );
    }

    #[test]
    fn eta_uses_only_own_row_of_g() {
        let g = Matrix4::new(
            1.0, 0.0, 2.0, 0.0, //
            0.0, 3.0, 0.0, 0.0, //
            0.0, 0.0, 5.0, 0.0, //
            0.0, 0.0, 0.0, 7.0,
        );
        let e = z_error(0.1);
        let oa = OutputCoeffs::paper_rectangle().output_approx(G);
        let full = oa.eta_hat(&g, &e);
        for i in 0..4 {
            let mut c = RobotController::new(params(i, SMatrix::zeros(), g)).unwrap();
            assert!((c.step_detailed(&e).eta - full[i]).abs() < 1e-12);
        }
        assert!((full - Vector4::new(0.2, 0.0, 0.5, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn equilibrium_zero_error_exact_u0() {
        let mut c = RobotController::new(params(1, f_matrix(), Matrix4::identity())).unwrap();
        for _ in 0..1000 {
            let u = c.step(&BroadcastError::zero());
            assert_eq!(u, c.u0());
            assert_eq!(c.phi(), 0.0);
        }
        c.latch_u0();
        assert_eq!(c.phi(), 0.0);
        for _ in 0..100 {
            assert_eq!(c.step(&BroadcastError::zero()), c.u0());
        }
        assert!((c.u0() - 3.5 * G / 8.0).abs() < 1e-12);
    }

    #[test]
    fn sustained_positive_eta_lowers_phi_and_thrust() {
        let mut c = RobotController::new(params(2, SMatrix::zeros(), Matrix4::identity())).unwrap();
        let e = z_error(0.2); // above the reference: eta > 0
        let s0 = c.step_detailed(&e);
        assert!(s0.eta > 0.0);
        let mut prev = c.phi();
        assert!(prev < 0.0);
        assert!(
            (prev + H * 7.0 * s0.eta).abs() < 1e-15,
            "forward Euler, k_low"
        );
        for _ in 0..50 {
            c.step(&e);
            assert!(c.phi() < prev);
            prev = c.phi();
        }
        assert!(c.last().u < c.u0());
    }

    /// The discrete integral loop on a static plant `z_e,k = b (u_k-1 - u*)` with loop gain
    /// `a = h k slope b = 1.5`: beyond the old order's bound (a < 1, roots of z^2 - z + a) and
    /// inside this order's (a < 2, root 1 - a). The command must settle on the trim u*.
    #[test]
    fn integral_loop_is_stable_beyond_the_delayed_orders_bound() {
        let slope = 10.0;
        let a = 1.5;
        let b = a / (H * 7.0 * slope);
        // The order rho(phi_k) (one sample of delay) has |z| = sqrt(a) > 1 here.
        assert!(a.sqrt() > 1.0 && (1.0f64 - a).abs() < 1.0);
        let mut p = params(2, SMatrix::zeros(), Matrix4::identity());
        p.gains.slope = slope;
        let mut c = RobotController::new(p).unwrap();
        let u_trim = c.u0() + 0.7;
        let mut u = c.u0();
        let mut worst_late = 0.0f64;
        for k in 0..400 {
            u = c.step(&z_error(b * (u - u_trim)));
            if k >= 300 {
                worst_late = worst_late.max((u - u_trim).abs());
            }
        }
        assert!(worst_late < 1e-9, "|u - u*| = {worst_late}");
        // and the step is the one the module docs state: u_s,k = rho(phi_k+1) + u0
        let s = c.step_detailed(&z_error(0.01));
        assert!((s.u_s - (c.u0() + slope * s.phi)).abs() < 1e-12);
        assert_eq!(s.phi, c.phi());
    }

    #[test]
    fn variable_gain_only_after_latch() {
        let mut c = RobotController::new(params(2, SMatrix::zeros(), Matrix4::identity())).unwrap();
        c.step(&z_error(0.2)); // phi < 0
        // phi < 0, eta < 0 -> phi eta > 0, still k_low before the latch
        assert_eq!(c.step_detailed(&z_error(-0.2)).k, 7.0);
        c.step(&z_error(0.2));
        c.step(&z_error(0.2));
        c.latch_u0();
        assert!(c.phi() < 0.0);
        assert_eq!(c.step_detailed(&z_error(-0.01)).k, 49.0);
        assert!(c.phi() < 0.0);
        assert_eq!(c.step_detailed(&z_error(0.01)).k, 7.0);
    }

    #[test]
    fn integrator_antiwindup_and_total_clipping() {
        let mut c = RobotController::new(params(2, SMatrix::zeros(), Matrix4::identity())).unwrap();
        let e = z_error(50.0);
        for _ in 0..10_000 {
            let s = c.step_detailed(&e);
            assert!((0.0..=12.0).contains(&s.u) && (0.0..=12.0).contains(&s.u_s));
        }
        let (phi_n, _) = c.phi_range();
        assert_eq!(c.phi(), phi_n);
        assert_eq!(c.last().u, 0.0);
        // recovery starts immediately: one step of opposite error moves u up
        c.step(&z_error(-1.0));
        assert!(c.step(&z_error(-1.0)) > 0.0);

        // total clipping of u_f + u_s
        let mut f = SMatrix::<f64, 4, 12>::zeros();
        f[(0, idx::Z)] = 100.0;
        let mut c = RobotController::new(params(0, f, Matrix4::zeros())).unwrap();
        let s = c.step_detailed(&z_error(-1.0));
        assert!(s.clipped && s.u == 12.0 && (s.u_f - 100.0).abs() < 1e-12);
        let s = c.step_detailed(&z_error(1.0));
        assert!(s.clipped && s.u == 0.0);
        let s = c.step_detailed(&z_error(0.01));
        assert!(!s.clipped && (s.u - (c.u0() - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn u0_latch_causes_no_thrust_step() {
        // Constant RFC offset moves the command (and so the u0 estimate) away
        // from the initial u0; a constant z error keeps eta != 0 so phi moves.
        let mut f = SMatrix::<f64, 4, 12>::zeros();
        f[(3, idx::Z)] = -20.0;
        let mut g = Matrix4::zeros();
        g[(3, 2)] = 1.0; // eta_3 = c_z0 z_e
        let p = params(3, f, g);
        let mut a = RobotController::new(p).unwrap();
        let e = z_error(0.02); // u_f = +0.4 N, eta = 0.02 (phi stays unsaturated)
        for _ in 0..200 {
            a.step(&e);
        }
        let mut b = a; // twin that never latches
        let before = a.step_detailed(&e);
        b.step(&e);
        a.latch_u0();
        assert!(a.is_latched());
        assert!(
            (a.u0() - p.u0).abs() > 0.1,
            "u0 moved: {} vs {}",
            a.u0(),
            p.u0
        );
        assert!(!before.clipped);
        let after = a.step_detailed(&e);
        let twin = b.step_detailed(&e);
        // same input, only one integrator increment between the two outputs
        let increment = p.gains.slope * (-p.h * p.gains.k_low * before.eta);
        assert!(((after.u - before.u) - increment).abs() < 1e-9);
        assert!((after.u - twin.u).abs() < 1e-9);
        assert!((after.u_s - twin.u_s).abs() < 1e-9);
        assert!(
            increment.abs() > 1e-4,
            "the test must see a non-trivial increment"
        );
        // and phi really moved to compensate the new u0
        assert!((a.phi() - b.phi()).abs() > 0.1);
    }

    #[test]
    fn u0_filter_in_controller_reaches_63_percent_at_tau() {
        // G = 0 -> eta = 0 -> u = u0 + u_f constant: the filter sees a step.
        let mut f = SMatrix::<f64, 4, 12>::zeros();
        f[(0, idx::Z)] = -1.0;
        let mut c = RobotController::new(params(0, f, Matrix4::zeros())).unwrap();
        let e = z_error(1.0); // u_f = +1 N
        let u0 = c.u0();
        let tau = 1.0 / (2.0 * core::f64::consts::PI * DEFAULT_U0_CUTOFF_HZ);
        let mut k = 0;
        while c.u0_estimate() - u0 < 1.0 - (-1.0f64).exp() {
            c.step(&e);
            k += 1;
        }
        assert!((k as f64 * H - tau).abs() <= H, "{} vs {tau}", k as f64 * H);
        c.latch_u0();
        assert!((c.u0() - c.u0_estimate()).abs() < 1e-15);
    }

    #[test]
    fn failed_robot_outputs_zero_and_freezes() {
        let mut c = RobotController::new(params(2, SMatrix::zeros(), Matrix4::identity())).unwrap();
        let e = z_error(0.3);
        for _ in 0..10 {
            c.step(&e);
        }
        let (phi, est) = (c.phi(), c.u0_estimate());
        c.set_failed(true);
        for _ in 0..100 {
            let s = c.step_detailed(&e);
            assert_eq!(s.u, 0.0);
            assert!(s.failed && s.eta > 0.0);
        }
        assert_eq!(c.phi(), phi);
        assert_eq!(c.u0_estimate(), est);
        c.set_failed(false);
        assert!(c.step(&e) > 0.0);
        assert!(c.phi() < phi);
    }

    #[test]
    fn invalid_params_rejected() {
        let mut p = params(0, SMatrix::zeros(), Matrix4::zeros());
        p.u0 = 20.0;
        assert!(RobotController::new(p).is_err());
        let mut p = params(0, SMatrix::zeros(), Matrix4::zeros());
        p.h = 0.0;
        assert!(RobotController::new(p).is_err());
        let mut p = params(0, SMatrix::zeros(), Matrix4::zeros());
        p.f_row[3] = f64::NAN;
        assert!(RobotController::new(p).is_err());
    }
}
