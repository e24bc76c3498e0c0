//! Centralized cascade PID baseline (appendix, Fig. pid_arch):
//! position (P) -> velocity (PID) -> attitude (P) -> rate (PID) -> allocation.
//!
//! ```text
//! v_sp     = clamp(-kp_pos x_e, +-vel_max)                 heading frame, per axis x, y, z
//! a_sp     = PID_vel(v_sp - v; d/dt v measured)             x, y: filtered finite difference of v,
//!                                                           z: measured zddot
//! pitch_sp = a_x / g,  roll_sp = -a_y / g                   from xddot = g theta, yddot = -g phi,
//!                                                           (roll, pitch) norm-clamped to tilt_limit
//! w_sp     = clamp(kp_att (att_sp - att), +-rate_max)       roll, pitch; yaw: att_sp = 0 (psi_e)
//! al_sp    = PID_rate(w_sp - w; measured Euler accel)       roll, pitch, yaw
//! U        = M^{-1} [ (a_z + g)/(cos phi cos theta) - g ; al_sp ] + hover,  M = [1^T/m; B_Phi] nominal
//! ```
//! Every PID has: integrator (forward Euler, `integ += ki h e`), derivative on
//! the measurement (no setpoint kick), output clamp and anti-windup by both
//! conditional integration (no integration while the output is saturated in
//! the direction the error pushes) and an integrator clamp `+-i_limit`.
//! All state is fixed-size; `step` performs no allocation.

use crate::allocation::NominalAllocation;
use crate::error::{BroadcastError, idx};
use crate::params::{ParamError, finite, non_negative, positive};
use crate::robot::ThrustLimits;
use core::f64::consts::PI;
use nalgebra::{Matrix3x4, Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// Gains of one PID loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (per second).
    pub ki: f64,
    /// Derivative gain on the measurement (s).
    pub kd: f64,
    /// Integrator clamp (output units).
    pub i_limit: f64,
    /// Output clamp (output units).
    pub out_limit: f64,
}

/// Translational axis: position P -> velocity PID -> acceleration (m/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TranslationGains {
    /// Position gain, 1/s (velocity setpoint per metre of error).
    pub pos_kp: f64,
    /// Velocity setpoint clamp, m/s.
    pub vel_max: f64,
    /// Velocity loop, outputs acceleration in m/s^2.
    pub vel: LoopGains,
}

/// Rotational axis: angle P -> rate PID -> angular acceleration (rad/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotationGains {
    /// Angle gain, 1/s (rate setpoint per rad of error).
    pub att_kp: f64,
    /// Rate setpoint clamp, rad/s.
    pub rate_max: f64,
    /// Rate loop, outputs Euler-angle acceleration in rad/s^2.
    pub rate: LoopGains,
}

/// Bandwidth-style parametrization of [`PidGains`] (what the lead tunes).
///
/// For an axis with outer bandwidth `w` (rad/s) and separation `s`:
/// position/angle `kp = w`; inner loop `kp = s w`, `ki = kp (s w) / integral_ratio`.
/// Roll/pitch are the inner loops of y/x, so their angle loop is `s^2 w_y`
/// (`s^2 w_x`) and their rate loop `s^3 w_y` (`s^3 w_x`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidBandwidths {
    /// Outer bandwidth of x (forward), rad/s.
    pub x: f64,
    /// Outer bandwidth of y (left), rad/s.
    pub y: f64,
    /// Outer bandwidth of z, rad/s.
    pub z: f64,
    /// Outer bandwidth of yaw, rad/s.
    pub yaw: f64,
    /// Bandwidth ratio between successive cascade loops.
    pub separation: f64,
    /// Inner-loop PI zero at `inner bandwidth / integral_ratio`.
    pub integral_ratio: f64,
    /// Derivative gain of the rate loops (s), on the measured Euler acceleration.
    pub rate_kd: f64,
}

impl Default for PidBandwidths {
    /// Calibrated on the nominal linear model (3.5 kg, rectangle, h = 5 ms) so
    /// that the 10-90 % rise times of the appendix steps (X, Y 0->3 m, Z 1->3 m,
    /// psi 0->0.5 rad) are close to the paper's PID row of Table f
    /// (2.76, 2.99, 2.13, 2.21 s); see the test `default_rise_times`.
    fn default() -> Self {
        Self {
            x: 0.393,
            y: 0.358,
            z: 0.605,
            yaw: 0.583,
            separation: 3.0,
            integral_ratio: 4.0,
            rate_kd: 0.0,
        }
    }
}

/// All gains of the cascade.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidGains {
    /// x (heading frame, forward).
    pub x: TranslationGains,
    /// y (heading frame, left).
    pub y: TranslationGains,
    /// z (up).
    pub z: TranslationGains,
    /// Roll.
    pub roll: RotationGains,
    /// Pitch.
    pub pitch: RotationGains,
    /// Yaw.
    pub yaw: RotationGains,
    /// Maximum commanded tilt `sqrt(roll_sp^2 + pitch_sp^2)`, rad.
    pub tilt_limit: f64,
    /// Cut-off of the finite-difference derivative filter, Hz.
    pub d_filter_hz: f64,
    /// Divide the vertical command by `cos(phi) cos(theta)`.
    pub tilt_compensation: bool,
}

impl Default for PidGains {
    fn default() -> Self {
        Self::from_bandwidths(&PidBandwidths::default())
    }
}

impl PidGains {
    /// Gains from bandwidths; limits: tilt 0.5 rad, vel 5 m/s (xy) / 3 m/s (z),
    /// vertical accel +-0.5 g, rates 3 rad/s (roll/pitch) / 2 rad/s (yaw),
    /// angular accel 500 rad/s^2, integrators clamped to half the output range.
    pub fn from_bandwidths(b: &PidBandwidths) -> Self {
        const G: f64 = 9.81;
        let tilt_limit = 0.5;
        let s = b.separation;
        let ir = b.integral_ratio;
        let inner = |w_inner: f64, out_limit: f64, kd: f64| LoopGains {
            kp: w_inner,
            ki: w_inner * w_inner / ir,
            kd,
            i_limit: 0.5 * out_limit,
            out_limit,
        };
        let translation = |w: f64, vel_max: f64, a_max: f64| TranslationGains {
            pos_kp: w,
            vel_max,
            vel: inner(s * w, a_max, 0.0),
        };
        let rotation = |w_att: f64, rate_max: f64| RotationGains {
            att_kp: w_att,
            rate_max,
            rate: inner(s * w_att, 500.0, b.rate_kd),
        };
        Self {
            x: translation(b.x, 5.0, G * tilt_limit),
            y: translation(b.y, 5.0, G * tilt_limit),
            z: translation(b.z, 3.0, 0.5 * G),
            roll: rotation(s * s * b.y, 3.0),
            pitch: rotation(s * s * b.x, 3.0),
            yaw: rotation(b.yaw, 2.0),
            tilt_limit,
            d_filter_hz: 20.0,
            tilt_compensation: true,
        }
    }

    fn validate(&self) -> Result<(), ParamError> {
        for t in [&self.x, &self.y, &self.z] {
            non_negative("pos_kp", t.pos_kp)?;
            positive("vel_max", t.vel_max)?;
            t.vel.validate()?;
        }
        for r in [&self.roll, &self.pitch, &self.yaw] {
            non_negative("att_kp", r.att_kp)?;
            positive("rate_max", r.rate_max)?;
            r.rate.validate()?;
        }
        positive("tilt_limit", self.tilt_limit)?;
        positive("d_filter_hz", self.d_filter_hz)?;
        Ok(())
    }
}

impl LoopGains {
    fn validate(&self) -> Result<(), ParamError> {
        non_negative("kp", self.kp)?;
        non_negative("ki", self.ki)?;
        non_negative("kd", self.kd)?;
        non_negative("i_limit", self.i_limit)?;
        positive("out_limit", self.out_limit)?;
        Ok(())
    }
}

/// State of one PID loop.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct LoopState {
    integ: f64,
}

impl LoopState {
    /// `u = clamp(kp e + I - kd dmeas)`; then `I += ki h e` unless that pushes
    /// a saturated output further, `I` clamped to `+-i_limit`.
    #[inline]
    fn update(&mut self, g: &LoopGains, err: f64, dmeas: f64, h: f64) -> f64 {
        let raw = g.kp * err + self.integ - g.kd * dmeas;
        let out = raw.clamp(-g.out_limit, g.out_limit);
        let di = g.ki * h * err;
        let pushes_further = (raw > g.out_limit && di > 0.0) || (raw < -g.out_limit && di < 0.0);
        if !pushes_further {
            self.integ = (self.integ + di).clamp(-g.i_limit, g.i_limit);
        }
        out
    }
}

/// Filtered finite-difference derivative of a measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Differentiator {
    alpha: f64,
    prev: f64,
    y: f64,
    primed: bool,
}

impl Differentiator {
    fn new(fc_hz: f64, h: f64) -> Self {
        Self {
            alpha: 1.0 - (-2.0 * PI * fc_hz * h).exp(),
            prev: 0.0,
            y: 0.0,
            primed: false,
        }
    }

    #[inline]
    fn update(&mut self, x: f64, h: f64) -> f64 {
        if self.primed {
            self.y += self.alpha * ((x - self.prev) / h - self.y);
        }
        self.prev = x;
        self.primed = true;
        self.y
    }
}

/// Configuration of the centralized baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidConfig {
    /// Control period, s.
    pub h: f64,
    /// Nominal mass, kg (3.5 kg in the paper's tuning).
    pub mass: f64,
    /// Gravity, m/s^2.
    pub g: f64,
    /// Nominal `B_Phi` (3 x 4) at the representative points, includes `J^{-1}`.
    pub b_phi: Matrix3x4<f64>,
    /// Robots per quadrant `n_i`.
    pub robots_per_quadrant: [usize; 4],
    /// Gains.
    pub gains: PidGains,
}

/// Internals and result of one PID step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidOutput {
    /// Quadrant totals `U`, N.
    pub totals: Vector4<f64>,
    /// Commanded `[zddot; phiddot; thetaddot; psiddot]` (before tilt compensation).
    pub accel_cmd: Vector4<f64>,
    /// Velocity setpoint (heading frame), m/s.
    pub vel_sp: Vector3<f64>,
    /// Attitude setpoint `[roll, pitch, yaw error setpoint = 0]`, rad.
    pub att_sp: Vector3<f64>,
    /// Euler-rate setpoint, rad/s.
    pub rate_sp: Vector3<f64>,
}

/// The cascade PID baseline.
#[derive(Debug, Clone, Copy)]
pub struct CascadePid {
    cfg: PidConfig,
    alloc: NominalAllocation,
    vel: [LoopState; 3],
    rate: [LoopState; 3],
    dvx: Differentiator,
    dvy: Differentiator,
}

impl CascadePid {
    /// Validate and build.
    pub fn new(cfg: PidConfig) -> Result<Self, ParamError> {
        positive("h", cfg.h)?;
        finite("g", cfg.g)?;
        cfg.gains.validate()?;
        let alloc = NominalAllocation::new(cfg.mass, &cfg.b_phi, cfg.robots_per_quadrant, cfg.g)?;
        let d = Differentiator::new(cfg.gains.d_filter_hz, cfg.h);
        Ok(Self {
            cfg,
            alloc,
            vel: [LoopState::default(); 3],
            rate: [LoopState::default(); 3],
            dvx: d,
            dvy: d,
        })
    }

    /// Clear integrators and derivative filters.
    pub fn reset(&mut self) {
        *self = Self {
            vel: [LoopState::default(); 3],
            rate: [LoopState::default(); 3],
            dvx: Differentiator::new(self.cfg.gains.d_filter_hz, self.cfg.h),
            dvy: Differentiator::new(self.cfg.gains.d_filter_hz, self.cfg.h),
            ..*self
        };
    }

    /// One control period on the (centralized) error in the paper frame.
    pub fn step(&mut self, e: &BroadcastError) -> PidOutput {
        let gs = &self.cfg.gains;
        let (h, g) = (self.cfg.h, self.cfg.g);
        let xi = &e.xi;
        let t = [&gs.x, &gs.y, &gs.z];

        // position loops (P)
        let mut vel_sp = Vector3::zeros();
        for k in 0..3 {
            vel_sp[k] = (-t[k].pos_kp * xi[idx::X + k]).clamp(-t[k].vel_max, t[k].vel_max);
        }
        // velocity loops (PID, derivative on measurement)
        let dv = [
            self.dvx.update(xi[idx::VX], h),
            self.dvy.update(xi[idx::VY], h),
            e.zddot_e,
        ];
        let mut acc = Vector3::zeros();
        for k in 0..3 {
            acc[k] = self.vel[k].update(&t[k].vel, vel_sp[k] - xi[idx::VX + k], dv[k], h);
        }
        // acceleration -> tilt (xddot = g theta, yddot = -g phi)
        let mut roll_sp = -acc.y / g;
        let mut pitch_sp = acc.x / g;
        let tilt = roll_sp.hypot(pitch_sp);
        if tilt > gs.tilt_limit {
            let s = gs.tilt_limit / tilt;
            roll_sp *= s;
            pitch_sp *= s;
        }
        let att_sp = Vector3::new(roll_sp, pitch_sp, 0.0);
        // attitude loops (P)
        let r = [&gs.roll, &gs.pitch, &gs.yaw];
        let mut rate_sp = Vector3::zeros();
        for k in 0..3 {
            rate_sp[k] = (r[k].att_kp * (att_sp[k] - xi[idx::ROLL + k]))
                .clamp(-r[k].rate_max, r[k].rate_max);
        }
        // rate loops (PID, derivative on measured Euler acceleration)
        let mut alpha = Vector3::zeros();
        for k in 0..3 {
            alpha[k] = self.rate[k].update(
                &r[k].rate,
                rate_sp[k] - xi[idx::ROLL_RATE + k],
                e.phiddot_e[k],
                h,
            );
        }
        let accel_cmd = Vector4::new(acc.z, alpha.x, alpha.y, alpha.z);
        let mut alloc_in = accel_cmd;
        if gs.tilt_compensation {
            let c = (xi[idx::ROLL].cos() * xi[idx::PITCH].cos()).max(0.5);
            alloc_in[0] = (acc.z + g) / c - g;
        }
        PidOutput {
            totals: self.alloc.quadrant_totals(&alloc_in),
            accel_cmd,
            vel_sp,
            att_sp,
            rate_sp,
        }
    }

    /// Robot `j` of quadrant `i`: `U_i / n_i` clipped to its own limits.
    #[inline]
    pub fn robot_thrust(&self, out: &PidOutput, quadrant: usize, limits: ThrustLimits) -> f64 {
        self.alloc.robot_share(&out.totals, quadrant, limits)
    }

    /// The nominal allocation.
    #[inline]
    pub fn allocation(&self) -> &NominalAllocation {
        &self.alloc
    }

    /// The configuration.
    #[inline]
    pub fn config(&self) -> &PidConfig {
        &self.cfg
    }

    /// Integrator states `[vel x, vel y, vel z, rate roll, rate pitch, rate yaw]`.
    pub fn integrators(&self) -> [f64; 6] {
        [
            self.vel[0].integ,
            self.vel[1].integ,
            self.vel[2].integ,
            self.rate[0].integ,
            self.rate[1].integ,
            self.rate[2].integ,
        ]
    }
}
