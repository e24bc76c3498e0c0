//! The nonlinear team plant: 6-DOF rigid body + first-order motors, fixed-step RK4.

use crate::contact::{ContactModel, Touch};
use crate::crash::{Crash, CrashReason};
use crate::params::{DEFAULT_STEP, ParamError, PlantParams, validate_com, validate_mass};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Integration settings and the optional contact model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// RK4 step [s] (default 10 us, Table `tb:sim_env`).
    #[serde(default = "default_step")]
    pub step: f64,
    /// Ground/platform contact. `None` (the paper's sec. 5 runs): altitude < 0 is a crash.
    #[serde(default)]
    pub contact: Option<ContactModel>,
    /// Apply the sec. 5.1 crash rules (default true). When false, the tilt and
    /// altitude rules are not checked (contact, if enabled, still works and a
    /// hard landing or side impact still crashes).
    #[serde(default = "default_true")]
    pub crash_rules: bool,
}

fn default_true() -> bool {
    true
}

fn default_step() -> f64 {
    DEFAULT_STEP
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            step: DEFAULT_STEP,
            contact: None,
            crash_rules: true,
        }
    }
}

/// Kinematic state of the body reference point O (the mocap point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Position of O in the world frame [m].
    pub position: Vector3<f64>,
    /// Velocity of O in the world frame [m/s].
    pub velocity: Vector3<f64>,
    /// Attitude, body -> world.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rates (body frame) [rad/s].
    pub body_rates: Vector3<f64>,
}

impl BodyState {
    /// At rest at `position`, level, yaw 0.
    pub fn at_rest(position: Vector3<f64>) -> Self {
        Self {
            position,
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rates: Vector3::zeros(),
        }
    }
}

/// Ideal sensor readout at one instant (no noise, no filtering).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Simulation time [s].
    pub t: f64,
    /// Position of O, world [m].
    pub position: Vector3<f64>,
    /// Velocity of O, world [m/s].
    pub velocity: Vector3<f64>,
    /// Attitude, body -> world.
    pub attitude: UnitQuaternion<f64>,
    /// ZYX Euler angles (roll, pitch, yaw) [rad].
    pub euler: Vector3<f64>,
    /// Body angular rates [rad/s].
    pub body_rates: Vector3<f64>,
    /// Body angular acceleration [rad/s^2].
    pub angular_acceleration: Vector3<f64>,
    /// Linear acceleration of O, world [m/s^2].
    pub linear_acceleration: Vector3<f64>,
    /// Accelerometer specific force at O, body frame: `R^T (a_O + g e3)` [m/s^2].
    pub specific_force: Vector3<f64>,
    /// Whether the body rests on a surface (contact model).
    pub resting: bool,
}

/// A parameter change applied at a given time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Event {
    /// New total mass [kg]. Inertia is kept (sec. 3: its fluctuation is neglected).
    SetMass(f64),
    /// New COM in the body frame from O [m]. Inertia is kept.
    SetCom([f64; 3]),
    /// Robot failure (by index): its thrust command is forced to 0.
    FailRobot(usize),
    /// Robot restored: its command is taken again (from the last commands given).
    RestoreRobot(usize),
}

/// An event with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimedEvent {
    /// Time [s].
    pub t: f64,
    pub event: Event,
}

/// Events sorted by time (stable for equal times), consumed in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EventSchedule {
    events: Vec<TimedEvent>,
    next: usize,
}

impl EventSchedule {
    /// Sorts the events by time (stable).
    pub fn new(mut events: Vec<TimedEvent>) -> Self {
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        Self { events, next: 0 }
    }

    /// Time of the next pending event.
    pub fn next_time(&self) -> Option<f64> {
        self.events.get(self.next).map(|e| e.t)
    }

    /// Pops the next pending event if its time is `<= t`.
    pub fn pop_due(&mut self, t: f64) -> Option<Event> {
        let e = self.events.get(self.next).filter(|e| e.t <= t)?;
        self.next += 1;
        Some(e.event)
    }

    /// Events not applied yet.
    pub fn pending(&self) -> &[TimedEvent] {
        &self.events[self.next..]
    }
}

/// An event could not be applied.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EventError {
    #[error("robot index {index} out of range (team has {n} robots)")]
    RobotIndex { index: usize, n: usize },
    #[error(transparent)]
    Param(#[from] ParamError),
}

/// Rigid-body state integrated by RK4, at the COM:
/// `[p_c (3, world), v_c (3, world), q (w, i, j, k; body -> world), omega (3, body)]`.
type X = [f64; 13];

/// Constants of the derivative, refreshed at events.
#[derive(Debug, Clone, Copy)]
struct Consts {
    inv_m: f64,
    g: f64,
    inv_j: [f64; 3],
    /// `[Jy - Jz, Jz - Jx, Jx - Jy]` (gyroscopic term for diagonal J).
    dj: [f64; 3],
}

/// Total thrust [N] and torque about the COM (body) [N m] of the robots.
#[derive(Debug, Clone, Copy, Default)]
struct Wrench {
    thrust: f64,
    torque: [f64; 3],
}

/// Rigid-body derivative for a held wrench (eq. (dy) plus Coriolis/gyroscopic term).
#[inline(always)]
fn deriv(x: &X, w: &Wrench, k: &Consts) -> X {
    let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
    let (ox, oy, oz) = (x[10], x[11], x[12]);
    // R e3 (homogeneous form: exact for unit q, smooth for RK4 stage values).
    let s = w.thrust * k.inv_m;
    let ax = s * 2.0 * (qx * qz + qw * qy);
    let ay = s * 2.0 * (qy * qz - qw * qx);
    let az = s * (qw * qw - qx * qx - qy * qy + qz * qz) - k.g;
    [
        x[3],
        x[4],
        x[5],
        ax,
        ay,
        az,
        // q_dot = q (x) (0, omega) / 2
        -0.5 * (qx * ox + qy * oy + qz * oz),
        0.5 * (qw * ox + qy * oz - qz * oy),
        0.5 * (qw * oy + qz * ox - qx * oz),
        0.5 * (qw * oz + qx * oy - qy * ox),
        // J omega_dot = tau - omega x J omega (J diagonal)
        (w.torque[0] + k.dj[0] * oy * oz) * k.inv_j[0],
        (w.torque[1] + k.dj[1] * oz * ox) * k.inv_j[1],
        (w.torque[2] + k.dj[2] * ox * oy) * k.inv_j[2],
    ]
}

#[inline(always)]
fn axpy(x: &X, h: f64, k: &X) -> X {
    let mut out = *x;
    for i in 0..13 {
        out[i] += h * k[i];
    }
    out
}

/// The team plant. See the crate documentation for the model.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    step: f64,
    contact: Option<ContactModel>,
    crash_rules: bool,
    consts: Consts,
    x: X,
    time: f64,
    // Per-robot data, struct-of-arrays, allocated once in `new`.
    /// Torque per newton about body x: `(p_j - c)_y`.
    arm_x: Vec<f64>,
    /// Torque per newton about body y: `-(p_j - c)_x`.
    arm_y: Vec<f64>,
    /// Torque per newton about body z: `d_j c_q,j`.
    arm_z: Vec<f64>,
    /// Actual thrusts.
    u: Vec<f64>,
    /// Last raw commands.
    cmd: Vec<f64>,
    /// Held motor targets: `clamp(cmd, min, max)`, or 0 if failed.
    target: Vec<f64>,
    /// `exp(-h / (2 tau))` and `exp(-h / tau)` for the nominal step.
    decay_half: Vec<f64>,
    decay_full: Vec<f64>,
    failed: Vec<bool>,
    /// Wrench of the current actual thrusts.
    wrench: Wrench,
    /// Height of the surface the body rests on.
    resting: Option<f64>,
    /// Altitude of O at the end of the previous step (contact detection).
    z_prev: f64,
    crash: Option<Crash>,
}

impl Plant {
    /// A plant at rest at the world origin, level, all thrusts 0, with the
    /// default settings (10 us step, no contact).
    pub fn new(params: PlantParams) -> Result<Self, ParamError> {
        Self::with_config(params, SimConfig::default())
    }

    /// A plant at rest at the world origin, level, all thrusts 0.
    pub fn with_config(params: PlantParams, config: SimConfig) -> Result<Self, ParamError> {
        params.validate()?;
        if !(config.step.is_finite() && config.step > 0.0) {
            return Err(ParamError::Step(config.step));
        }
        if let Some(c) = &config.contact {
            c.validate()?;
        }
        let n = params.robots.len();
        let h = config.step;
        let decay_half: Vec<f64> = params
            .robots
            .iter()
            .map(|r| decay(0.5 * h, r.time_constant))
            .collect();
        let decay_full = params
            .robots
            .iter()
            .map(|r| decay(h, r.time_constant))
            .collect();
        let mut plant = Self {
            consts: consts_of(&params),
            params,
            step: h,
            contact: config.contact,
            crash_rules: config.crash_rules,
            x: [0.0; 13],
            time: 0.0,
            arm_x: vec![0.0; n],
            arm_y: vec![0.0; n],
            arm_z: vec![0.0; n],
            u: vec![0.0; n],
            cmd: vec![0.0; n],
            target: vec![0.0; n],
            decay_half,
            decay_full,
            failed: vec![false; n],
            wrench: Wrench::default(),
            resting: None,
            z_prev: 0.0,
            crash: None,
        };
        plant.refresh_arms();
        for j in 0..n {
            plant.target[j] = plant.effective_target(j);
        }
        plant.set_state(&BodyState::at_rest(Vector3::zeros()));
        Ok(plant)
    }

    // ----------------------------------------------------------------- state

    /// Sets the kinematic state of O (the COM state is derived from it).
    /// Clears the resting flag (contact is re-detected by the next step) and
    /// does not touch the motors, the time or a recorded crash.
    pub fn set_state(&mut self, s: &BodyState) {
        let q = s.attitude;
        let c = self.params.com;
        let pc = s.position + q * c;
        let vc = s.velocity + q * s.body_rates.cross(&c);
        self.x = pack(&pc, &vc, &q, &s.body_rates);
        self.resting = None;
        self.z_prev = s.position.z;
    }

    /// Sets the actual motor thrusts (e.g. to start in hover). Values are taken as given.
    ///
    /// # Panics
    /// If `thrusts.len()` differs from the number of robots.
    pub fn set_thrusts(&mut self, thrusts: &[f64]) {
        assert_eq!(thrusts.len(), self.u.len(), "one thrust per robot");
        self.u.copy_from_slice(thrusts);
        self.wrench = self.wrench_of_u();
    }

    /// Sets the simulation clock [s].
    pub fn set_time(&mut self, t: f64) {
        self.time = t;
    }

    /// Kinematic state of O.
    pub fn state(&self) -> BodyState {
        BodyState {
            position: self.position(),
            velocity: self.velocity(),
            attitude: self.attitude(),
            body_rates: self.body_rates(),
        }
    }

    /// Simulation time [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// RK4 step [s].
    pub fn step_size(&self) -> f64 {
        self.step
    }

    /// Current parameters (mass and COM reflect applied events).
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The contact model, if enabled.
    pub fn contact(&self) -> Option<&ContactModel> {
        self.contact.as_ref()
    }

    /// Number of robots.
    pub fn n_robots(&self) -> usize {
        self.u.len()
    }

    /// The crash, if one happened (the state is then frozen).
    pub fn crash(&self) -> Option<Crash> {
        self.crash
    }

    /// Height of the surface the body rests on, if resting (contact model).
    pub fn resting_on(&self) -> Option<f64> {
        self.resting
    }

    // ---------------------------------------------------------- measurements

    /// Position of O, world [m].
    pub fn position(&self) -> Vector3<f64> {
        let q = self.attitude();
        Vector3::new(self.x[0], self.x[1], self.x[2]) - q * self.params.com
    }

    /// Velocity of O, world [m/s]: `v_c - R (omega x c)`.
    pub fn velocity(&self) -> Vector3<f64> {
        let q = self.attitude();
        Vector3::new(self.x[3], self.x[4], self.x[5])
            - q * self.body_rates().cross(&self.params.com)
    }

    /// Position of the COM, world [m].
    pub fn com_position(&self) -> Vector3<f64> {
        Vector3::new(self.x[0], self.x[1], self.x[2])
    }

    /// Velocity of the COM, world [m/s].
    pub fn com_velocity(&self) -> Vector3<f64> {
        Vector3::new(self.x[3], self.x[4], self.x[5])
    }

    /// Attitude, body -> world.
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::new_unchecked(Quaternion::new(self.x[6], self.x[7], self.x[8], self.x[9]))
    }

    /// ZYX Euler angles (roll, pitch, yaw) [rad].
    pub fn euler(&self) -> Vector3<f64> {
        let (r, p, y) = self.attitude().euler_angles();
        Vector3::new(r, p, y)
    }

    /// Body angular rates [rad/s].
    pub fn body_rates(&self) -> Vector3<f64> {
        Vector3::new(self.x[10], self.x[11], self.x[12])
    }

    /// Body angular acceleration [rad/s^2] at the current state and actual thrusts
    /// (0 while resting or after a crash).
    pub fn angular_acceleration(&self) -> Vector3<f64> {
        if self.held() {
            return Vector3::zeros();
        }
        let d = deriv(&self.x, &self.wrench, &self.consts);
        Vector3::new(d[10], d[11], d[12])
    }

    /// Linear acceleration of O, world [m/s^2]:
    /// `a_O = a_c - R (omega_dot x c + omega x (omega x c))` (0 while resting or after a crash).
    pub fn linear_acceleration(&self) -> Vector3<f64> {
        if self.held() {
            return Vector3::zeros();
        }
        let d = deriv(&self.x, &self.wrench, &self.consts);
        let ac = Vector3::new(d[3], d[4], d[5]);
        let wd = Vector3::new(d[10], d[11], d[12]);
        let w = self.body_rates();
        let c = self.params.com;
        ac - self.attitude() * (wd.cross(&c) + w.cross(&w.cross(&c)))
    }

    /// Accelerometer specific force at O in the body frame: `R^T (a_O + g e3)` [m/s^2].
    pub fn specific_force(&self) -> Vector3<f64> {
        let a = self.linear_acceleration() + Vector3::new(0.0, 0.0, self.consts.g);
        self.attitude().inverse_transform_vector(&a)
    }

    /// All ideal measurements at once.
    pub fn measure(&self) -> Measurement {
        let linear_acceleration = self.linear_acceleration();
        let attitude = self.attitude();
        Measurement {
            t: self.time,
            position: self.position(),
            velocity: self.velocity(),
            attitude,
            euler: self.euler(),
            body_rates: self.body_rates(),
            angular_acceleration: self.angular_acceleration(),
            linear_acceleration,
            specific_force: attitude.inverse_transform_vector(
                &(linear_acceleration + Vector3::new(0.0, 0.0, self.consts.g)),
            ),
            resting: self.resting.is_some(),
        }
    }

    /// Actual thrust of robot `j` [N].
    ///
    /// # Panics
    /// If `j` is out of range.
    pub fn thrust(&self, j: usize) -> f64 {
        self.u[j]
    }

    /// Actual thrusts of all robots [N].
    pub fn thrusts(&self) -> &[f64] {
        &self.u
    }

    /// Held motor targets (clamped commands, 0 for failed robots) [N].
    pub fn motor_targets(&self) -> &[f64] {
        &self.target
    }

    /// Whether robot `j` is failed.
    ///
    /// # Panics
    /// If `j` is out of range.
    pub fn is_failed(&self, j: usize) -> bool {
        self.failed[j]
    }

    // ----------------------------------------------------------------- events

    /// Applies an event now. O's position, velocity, attitude and rates are
    /// continuous across every event; inertia is never changed.
    pub fn apply(&mut self, event: &Event) -> Result<(), EventError> {
        match *event {
            Event::SetMass(m) => self.set_mass(m)?,
            Event::SetCom(c) => self.set_com(Vector3::new(c[0], c[1], c[2]))?,
            Event::FailRobot(j) => self.fail_robot(j)?,
            Event::RestoreRobot(j) => self.restore_robot(j)?,
        }
        Ok(())
    }

    /// New total mass [kg]; COM and inertia unchanged.
    pub fn set_mass(&mut self, mass: f64) -> Result<(), ParamError> {
        validate_mass(mass)?;
        self.params.mass = mass;
        self.consts = consts_of(&self.params);
        Ok(())
    }

    /// New COM (body frame, from O) [m]; inertia unchanged. The COM state is
    /// re-derived so that O's pose and velocity do not jump.
    pub fn set_com(&mut self, com: Vector3<f64>) -> Result<(), ParamError> {
        validate_com(&com)?;
        let s = self.state();
        let resting = self.resting;
        self.params.com = com;
        self.refresh_arms();
        self.set_state(&s);
        self.resting = resting;
        Ok(())
    }

    /// Robot `j` fails: its command is forced to 0 and its thrust decays to 0
    /// through the motor lag.
    pub fn fail_robot(&mut self, j: usize) -> Result<(), EventError> {
        self.check_index(j)?;
        self.failed[j] = true;
        self.target[j] = self.effective_target(j);
        Ok(())
    }

    /// Robot `j` takes its commands again (from the last commands given).
    pub fn restore_robot(&mut self, j: usize) -> Result<(), EventError> {
        self.check_index(j)?;
        self.failed[j] = false;
        self.target[j] = self.effective_target(j);
        Ok(())
    }

    // ------------------------------------------------------------ integration

    /// Holds `commands` (one per robot, N) for `duration` seconds and integrates
    /// with fixed RK4 steps (a final shorter step if `duration` is not a multiple
    /// of the step). Stops integrating at a crash (the time still advances, the
    /// state is frozen). Returns the crash, if any.
    ///
    /// A non-finite command is treated as 0 before clamping to `[min, max]`.
    ///
    /// # Panics
    /// If `commands.len()` differs from the number of robots.
    pub fn advance(&mut self, commands: &[f64], duration: f64) -> Option<Crash> {
        assert_eq!(commands.len(), self.u.len(), "one command per robot");
        for (j, &c) in commands.iter().enumerate() {
            self.cmd[j] = if c.is_finite() { c } else { 0.0 };
            self.target[j] = self.effective_target(j);
        }
        if duration.is_nan() || duration <= 0.0 {
            return self.crash;
        }
        let h = self.step;
        let t0 = self.time;
        let ratio = duration / h;
        let n_full = (ratio + 1e-9).floor();
        let rem = duration - n_full * h;
        // A remainder below 1e-9 steps is rounding, not a step.
        let partial = rem > 1e-9 * h;
        let n_full = n_full as u64;
        for k in 0..n_full {
            if self.crash.is_some() {
                break;
            }
            self.step_once(h, None);
            self.time = t0 + (k + 1) as f64 * h;
            self.post_step();
        }
        if partial && self.crash.is_none() {
            self.step_once(rem, Some(rem));
            self.time = t0 + duration;
            self.post_step();
        }
        self.time = t0 + duration;
        self.crash
    }

    /// Like [`Plant::advance`], but applies the scheduled events that fall in
    /// the interval at their times (rounded to the step grid), splitting the
    /// integration there. Events due at or before the start are applied first.
    pub fn advance_with_events(
        &mut self,
        commands: &[f64],
        duration: f64,
        schedule: &mut EventSchedule,
    ) -> Result<Option<Crash>, EventError> {
        let t_end = self.time + duration;
        let half = 0.5 * self.step;
        loop {
            while let Some(e) = schedule.pop_due(self.time + half) {
                self.apply(&e)?;
            }
            let seg_end = match schedule.next_time() {
                Some(t) if t < t_end - half => t,
                _ => t_end,
            };
            self.advance(commands, seg_end - self.time);
            if seg_end >= t_end {
                self.time = t_end;
                return Ok(self.crash);
            }
        }
    }

    // -------------------------------------------------------------- internals

    fn held(&self) -> bool {
        self.resting.is_some() || self.crash.is_some()
    }

    fn check_index(&self, j: usize) -> Result<(), EventError> {
        if j < self.u.len() {
            Ok(())
        } else {
            Err(EventError::RobotIndex {
                index: j,
                n: self.u.len(),
            })
        }
    }

    fn effective_target(&self, j: usize) -> f64 {
        if self.failed[j] {
            0.0
        } else {
            let r = &self.params.robots[j];
            self.cmd[j].clamp(r.min_thrust, r.max_thrust)
        }
    }

    /// Recomputes the per-robot torque arms about the current COM.
    fn refresh_arms(&mut self) {
        let c = self.params.com;
        for (j, r) in self.params.robots.iter().enumerate() {
            let arm = r.position - c;
            // (p_j - c) x (u e3) = u [arm_y, -arm_x, 0]
            self.arm_x[j] = arm.y;
            self.arm_y[j] = -arm.x;
            self.arm_z[j] = r.direction * r.c_q;
        }
        self.wrench = self.wrench_of_u();
    }

    fn wrench_of_u(&self) -> Wrench {
        let mut w = Wrench::default();
        for j in 0..self.u.len() {
            let u = self.u[j];
            w.thrust += u;
            w.torque[0] += u * self.arm_x[j];
            w.torque[1] += u * self.arm_y[j];
            w.torque[2] += u * self.arm_z[j];
        }
        w
    }

    /// One step of length `h`. `custom` is `Some(h)` for a step that is not the
    /// nominal one (its motor decay factors are computed on the fly).
    #[inline]
    fn step_once(&mut self, h: f64, custom: Option<f64>) {
        // Motors: u_dot = (target - u) / tau is linear with a held target, so it
        // is advanced exactly, and sampled at the RK4 stage times t, t+h/2, t+h.
        let w0 = self.wrench;
        let mut wh = Wrench::default();
        let mut wf = Wrench::default();
        let n = self.u.len();
        let (u, target) = (&mut self.u[..n], &self.target[..n]);
        let (dh, df) = (&self.decay_half[..n], &self.decay_full[..n]);
        let (ax, ay, az) = (&self.arm_x[..n], &self.arm_y[..n], &self.arm_z[..n]);
        for j in 0..n {
            let (a_half, a_full) = match custom {
                None => (dh[j], df[j]),
                Some(hc) => {
                    let tau = self.params.robots[j].time_constant;
                    (decay(0.5 * hc, tau), decay(hc, tau))
                }
            };
            // Snap to the target when the lag error is negligible (keeps the
            // decay of a failed robot out of subnormal floats, which are slow).
            let e = u[j] - target[j];
            let e = if e.abs() < SNAP { 0.0 } else { e };
            let uh = target[j] + e * a_half;
            let uf = target[j] + e * a_full;
            u[j] = uf;
            wh.thrust += uh;
            wh.torque[0] += uh * ax[j];
            wh.torque[1] += uh * ay[j];
            wh.torque[2] += uh * az[j];
            wf.thrust += uf;
            wf.torque[0] += uf * ax[j];
            wf.torque[1] += uf * ay[j];
            wf.torque[2] += uf * az[j];
        }
        self.wrench = wf;

        if self.resting.is_some() {
            // Resting: lift off only when the vertical thrust exceeds the weight.
            let q = &self.x[6..10];
            let r33 = q[0] * q[0] - q[1] * q[1] - q[2] * q[2] + q[3] * q[3];
            if w0.thrust * r33 > self.params.mass * self.consts.g {
                self.resting = None;
            } else {
                return;
            }
        }

        let k = &self.consts;
        let x = &self.x;
        let k1 = deriv(x, &w0, k);
        let k2 = deriv(&axpy(x, 0.5 * h, &k1), &wh, k);
        let k3 = deriv(&axpy(x, 0.5 * h, &k2), &wh, k);
        let k4 = deriv(&axpy(x, h, &k3), &wf, k);
        let h6 = h / 6.0;
        let mut xn = *x;
        for i in 0..13 {
            xn[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        let qn = (xn[6] * xn[6] + xn[7] * xn[7] + xn[8] * xn[8] + xn[9] * xn[9]).sqrt();
        let inv = 1.0 / qn;
        for v in &mut xn[6..10] {
            *v *= inv;
        }
        self.x = xn;
    }

    /// Crash rules and contact after a step; `self.time` is the step end.
    fn post_step(&mut self) {
        if self.resting.is_some() {
            return;
        }
        let x = &self.x;
        let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
        // Tilt rule: |roll| > 90 deg <=> R33 < 0 (ZYX pitch is within +-90 deg).
        let r33 = 1.0 - 2.0 * (qx * qx + qy * qy);
        if r33 < 0.0 && self.crash_rules {
            self.crash = Some(Crash {
                time: self.time,
                reason: CrashReason::Tilt,
            });
            return;
        }
        // Altitude of O: z_c - (R c)_z.
        let c = &self.params.com;
        let r31 = 2.0 * (qx * qz - qw * qy);
        let r32 = 2.0 * (qy * qz + qw * qx);
        let z_o = x[2] - (r31 * c.x + r32 * c.y + r33 * c.z);
        let Some(contact) = &self.contact else {
            if z_o < 0.0 && self.crash_rules {
                self.crash = Some(Crash {
                    time: self.time,
                    reason: CrashReason::Altitude,
                });
            }
            return;
        };
        let z_prev = self.z_prev;
        self.z_prev = z_o;
        if z_o >= contact.max_height() {
            return;
        }
        let p = self.position();
        let v = self.velocity();
        match contact.classify(p.x, p.y, p.z, z_prev) {
            None => {}
            Some(Touch::Side(h)) => {
                self.crash = Some(Crash {
                    time: self.time,
                    reason: CrashReason::SideImpact { surface: h },
                });
            }
            Some(Touch::Top(h)) => {
                let speed = -v.z;
                if speed > contact.landing_speed {
                    self.crash = Some(Crash {
                        time: self.time,
                        reason: CrashReason::HardLanding { speed, surface: h },
                    });
                } else {
                    // Inelastic, no-slip contact: O clamped to the surface, body at rest.
                    let s = BodyState {
                        position: Vector3::new(p.x, p.y, h),
                        velocity: Vector3::zeros(),
                        attitude: self.attitude(),
                        body_rates: Vector3::zeros(),
                    };
                    self.set_state(&s);
                    self.resting = Some(h);
                    self.z_prev = h;
                }
            }
        }
    }
}

/// Motor lag errors below this are snapped to the target [N].
const SNAP: f64 = 1.0e-12;

fn decay(h: f64, tau: f64) -> f64 {
    if tau > 0.0 { (-h / tau).exp() } else { 0.0 }
}

fn consts_of(p: &PlantParams) -> Consts {
    let j = p.inertia;
    Consts {
        inv_m: 1.0 / p.mass,
        g: p.g,
        inv_j: [1.0 / j.x, 1.0 / j.y, 1.0 / j.z],
        dj: [j.y - j.z, j.z - j.x, j.x - j.y],
    }
}

fn pack(pc: &Vector3<f64>, vc: &Vector3<f64>, q: &UnitQuaternion<f64>, w: &Vector3<f64>) -> X {
    let q = q.quaternion();
    [
        pc.x, pc.y, pc.z, vc.x, vc.y, vc.z, q.w, q.i, q.j, q.k, w.x, w.y, w.z,
    ]
}
