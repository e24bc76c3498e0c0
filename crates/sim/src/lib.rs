//! # `sim`: the nonlinear team plant
//!
//! One rigid payload carried by `n` single-rotor robots, as in sec. 3 of the
//! paper (eq. (dy)), but without the hover linearisation: a full 6-DOF rigid
//! body with the gyroscopic (Coriolis) term and a first-order motor lag, which
//! is the simulation model of sec. 5.1 ("a model in which the Coriolis force
//! and a first-order approximation of the motor are included in eq. (dy)").
//! The crate is pure: no IO, no clock, no threads.
//!
//! ## Frames
//! World: x forward, y left, z up, gravity along `-z`. Body: FLU (x forward,
//! y left, z up). Attitude `q`/`R` maps body to world. Euler angles for
//! reporting are ZYX (roll, pitch, yaw), `R = Rz(yaw) Ry(pitch) Rx(roll)`.
//!
//! ## Model
//! Body reference point O (the mocap markers); COM `c` in the body frame from
//! O; robot `j` attached at `p_j` (body, from O), thrust `u_j` along body
//! `+z`, rotation direction `d_j`, thrust-to-torque coefficient `c_q,j`.
//! Each robot's actual attachment point is used (no quadrant averaging).
//!
//! ```text
//! m a_c            = R (sum_j u_j) e3 - m g e3                       (COM, world)
//! J w_dot + w x Jw = sum_j (p_j - c) x (u_j e3) + sum_j d_j c_q,j u_j e3   (body, J diagonal)
//! q_dot            = q (x) (0, w) / 2
//! u_dot_j          = (clamp(cmd_j, min_j, max_j) - u_j) / tau_j       (cmd_j := 0 if failed)
//! ```
//! O follows from the COM: `p_O = p_c - R c`, `v_O = v_c - R (w x c)`,
//! `a_O = a_c - R (w_dot x c + w x (w x c))`.
//!
//! ## State and integration
//! The integrated state is the COM: `p_c, v_c` (world), `q`, `w` (body rates),
//! plus the actual motor thrusts. Everything exposed is converted to O.
//! Fixed-step RK4 (default 10 us, Table `tb:sim_env`); the commands are held
//! (zero-order hold) over [`Plant::advance`]. The motor lag is linear with a
//! held target, so it is advanced exactly (`u(t+s) = target + (u - target)
//! e^{-s/tau}`) and sampled at the RK4 stage times; the rigid body is RK4 with
//! the quaternion renormalised after each step. No allocation in the step loop.
//!
//! ## Events
//! [`Event`]: mass change, COM shift, robot failure (command forced to 0, the
//! thrust decays through the motor lag), robot restore. Inertia is never
//! changed: the paper neglects its fluctuation. O's pose and velocity are
//! continuous across events (the COM state is re-derived at a COM shift).
//!
//! ## Crash rules (sec. 5.1) and contact
//! Crash when `|roll| > 90 deg` or `|pitch| > 90 deg`, or (no contact model)
//! when the altitude of O is below 0. With a [`ContactModel`] (floor at z = 0
//! plus rectangular platforms, for the take-off/landing flight of sec. 6.2),
//! O touching a surface from above with a downward speed `<= landing_speed`
//! is a landing: the body rests (O clamped to the surface, linear and angular
//! velocity zeroed: inelastic, no-slip) until the vertical thrust exceeds the
//! weight; a faster touchdown, or entering a platform from its side, is a crash.
//!
//! See `docs/plant.md` for the full description and the simplifications.

pub mod contact;
pub mod crash;
pub mod metrics;
pub mod params;
pub mod plant;

pub use contact::{ContactModel, DEFAULT_LANDING_SPEED, Platform};
pub use crash::{Crash, CrashReason, altitude_violated, sec51_rule, tilt_exceeded};
pub use params::{
    DEFAULT_G, DEFAULT_MOTOR_TIME_CONSTANT, DEFAULT_STEP, ParamError, PlantParams, RotorParams,
};
pub use plant::{
    BodyState, Event, EventError, EventSchedule, Measurement, Plant, SimConfig, TimedEvent,
};
