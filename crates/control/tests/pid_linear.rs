//! The cascade PID on the paper's linear hover model, eq. (st4), simulated
//! here at 0.5 ms with a first-order motor lag (0.01 s, Table sim_env) and the
//! controller at h = 5 ms (zero-order hold).

use control::{
    BroadcastError, CascadePid, Measurement, PidBandwidths, PidConfig, PidGains, Reference,
    ThrustLimits,
};
use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3, Vector4};

const G: f64 = 9.81;
const H: f64 = 0.005;
const DT: f64 = 0.0005;
const N: [usize; 4] = [2, 2, 2, 2];
const LIMITS: ThrustLimits = ThrustLimits {
    min: 0.0,
    max: 15.0,
};

/// Rectangle: representative points (+-0.6, +-0.1), d = [-1, 1, -1, 1], J of Table sim_prm.
fn b_phi(com_shift: Vector2<f64>) -> Matrix3x4<f64> {
    let j_inv = Matrix3::from_diagonal(&Vector3::new(1.0 / 0.419, 1.0 / 0.010, 1.0 / 0.429));
    let r = [(0.6, 0.1), (-0.6, 0.1), (-0.6, -0.1), (0.6, -0.1)];
    let d = [-1.0, 1.0, -1.0, 1.0];
    let mut t = Matrix3x4::zeros();
    for i in 0..4 {
        let (rx, ry) = (r[i].0 - com_shift.x, r[i].1 - com_shift.y);
        t[(0, i)] = ry;
        t[(1, i)] = -rx;
        t[(2, i)] = d[i] * 0.162;
    }
    j_inv * t
}

fn pid(gains: PidGains) -> CascadePid {
    CascadePid::new(PidConfig {
        h: H,
        mass: 3.5,
        g: G,
        b_phi: b_phi(Vector2::zeros()),
        robots_per_quadrant: N,
        gains,
    })
    .unwrap()
}

struct Plant {
    m: f64,
    b_phi: Matrix3x4<f64>,
    p: Vector3<f64>,
    v: Vector3<f64>,
    eul: Vector3<f64>,
    w: Vector3<f64>,
    u: Vector4<f64>, // quadrant totals after the motor lag
    force_dist: Vector3<f64>,
    torque_dist: Vector3<f64>,
}

impl Plant {
    fn hover(m: f64, p: Vector3<f64>) -> Self {
        Self {
            m,
            b_phi: b_phi(Vector2::zeros()),
            p,
            v: Vector3::zeros(),
            eul: Vector3::zeros(),
            w: Vector3::zeros(),
            u: Vector4::repeat(m * G / 4.0),
            force_dist: Vector3::zeros(),
            torque_dist: Vector3::zeros(),
        }
    }

    fn accels(&self) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = self.eul.z.sin_cos();
        let (ah_x, ah_y) = (G * self.eul.y, -G * self.eul.x); // heading frame, eq. (dy)
        let a = Vector3::new(
            c * ah_x - s * ah_y,
            s * ah_x + c * ah_y,
            self.u.sum() / self.m - G,
        ) + self.force_dist / self.m;
        (a, self.b_phi * self.u + self.torque_dist)
    }

    fn measure(&self) -> Measurement {
        let (a, al) = self.accels();
        Measurement {
            position: self.p,
            velocity: self.v,
            euler: self.eul,
            euler_rates: self.w,
            euler_accel: al,
            zddot: a.z,
        }
    }

    fn advance(&mut self, cmd: &Vector4<f64>) {
        for _ in 0..(H / DT).round() as usize {
            self.u += (cmd - self.u) * (DT / 0.01);
            let (a, al) = self.accels();
            self.v += a * DT;
            self.p += self.v * DT;
            self.w += al * DT;
            self.eul += self.w * DT;
        }
    }
}

/// Per-quadrant totals actually applied: each robot's clipped share times n_i.
fn applied(c: &CascadePid, out: &control::PidOutput) -> Vector4<f64> {
    Vector4::from_fn(|i, _| c.robot_thrust(out, i, LIMITS) * N[i] as f64)
}

fn run(
    c: &mut CascadePid,
    plant: &mut Plant,
    r: &Reference,
    seconds: f64,
    mut log: impl FnMut(&Plant),
) {
    for _ in 0..(seconds / H).round() as usize {
        let e = BroadcastError::new(&plant.measure(), r);
        let out = c.step(&e);
        plant.advance(&applied(c, &out));
        log(plant);
    }
}

fn rise_time(samples: &[f64], y0: f64, y1: f64) -> f64 {
    let frac = |y: f64| (y - y0) / (y1 - y0);
    let t10 = samples.iter().position(|&y| frac(y) >= 0.1).unwrap();
    let t90 = samples.iter().position(|&y| frac(y) >= 0.9).unwrap();
    (t90 - t10) as f64 * H
}

#[test]
fn hover_equilibrium_gives_hover_thrusts() {
    let mut c = pid(PidGains::default());
    for _ in 0..1000 {
        let out = c.step(&BroadcastError::zero());
        for i in 0..4 {
            assert!((out.totals[i] - 3.5 * G / 4.0).abs() < 1e-9);
            assert!((c.robot_thrust(&out, i, LIMITS) - 3.5 * G / 8.0).abs() < 1e-9);
        }
        assert!((out.totals.sum() - 3.5 * G).abs() < 1e-9);
    }
    assert_eq!(c.integrators(), [0.0; 6]);
}

#[test]
fn integrators_remove_constant_disturbances() {
    let mut c = pid(PidGains::default());
    // true mass 4.0 kg vs nominal 3.5, COM shifted (torques), side force, yaw torque
    let mut plant = Plant::hover(4.0, Vector3::new(0.0, 0.0, 2.0));
    plant.b_phi = b_phi(Vector2::new(0.005, 0.05)); // J_yy = 0.01: keep the pitch torque moderate
    plant.force_dist = Vector3::new(1.0, -0.5, 0.0);
    plant.torque_dist = Vector3::new(0.0, 0.0, 0.3);
    let r = Reference {
        position: Vector3::new(0.0, 0.0, 2.0),
        yaw: 0.0,
    };
    let mut worst_tilt: f64 = 0.0;
    run(&mut c, &mut plant, &r, 120.0, |p| {
        worst_tilt = worst_tilt.max(p.eul.x.abs()).max(p.eul.y.abs())
    });
    assert!((plant.p - r.position).norm() < 1e-3, "{}", plant.p);
    assert!(plant.eul.z.abs() < 1e-3, "yaw {}", plant.eul.z);
    assert!(plant.v.norm() < 1e-3);
    assert!(worst_tilt < 0.5, "worst tilt {worst_tilt}");
    let i = c.integrators();
    assert!(i[2] > 0.5, "z integrator carries the missing 0.5 kg: {i:?}");
    assert!(i.iter().all(|v| v.is_finite()));
}

#[test]
fn tilt_limit_and_derivative_on_measurement() {
    let mut c = pid(PidGains::default());
    let mut e = BroadcastError::zero();
    e.xi[0] = -30.0; // 30 m behind the reference
    e.xi[1] = 30.0;
    let out = c.step(&e);
    assert!(out.att_sp.xy().norm() <= 0.5 + 1e-12);
    assert!(out.att_sp.y > 0.0, "pitch forward to move +x");
    assert!(out.att_sp.x > 0.0, "roll right (positive) to move -y");

    // D acts on the measurement: a reference step gives the same first output with or without kd.
    let mut g = PidGains::default();
    g.z.vel.kd = 0.5;
    g.roll.rate.kd = 0.05;
    let mut with_d = pid(g);
    let mut without_d = pid(PidGains::default());
    let mut e = BroadcastError::zero();
    e.xi[2] = -2.0;
    e.xi[0] = 0.3;
    let a = with_d.step(&e);
    let b = without_d.step(&e);
    assert!((a.totals - b.totals).norm() < 1e-12);
    // ... and it does act on a measured acceleration
    e.zddot_e = 1.0;
    let a = with_d.step(&e);
    let b = without_d.step(&e);
    assert!(a.accel_cmd[0] < b.accel_cmd[0] - 0.4);
}

#[test]
fn conditional_integration_stops_windup() {
    let mut c = pid(PidGains::default());
    let mut e = BroadcastError::zero();
    e.xi[2] = -100.0; // z far below: velocity loop saturates at +0.5 g
    for _ in 0..10_000 {
        let out = c.step(&e);
        assert!(out.accel_cmd[0] <= 0.5 * G + 1e-12);
    }
    let i = c.integrators()[2];
    assert!(i <= PidGains::default().z.vel.i_limit + 1e-12, "{i}");
}

/// Rise times (10-90 %) of the appendix steps on the nominal 3.5 kg model.
fn rise_times(b: &PidBandwidths) -> [f64; 4] {
    let gains = PidGains::from_bandwidths(b);
    let mut out = [0.0; 4];
    let cases: [(Vector3<f64>, Reference, usize); 4] = [
        (
            Vector3::new(0.0, 0.0, 2.0),
            Reference {
                position: Vector3::new(3.0, 0.0, 2.0),
                yaw: 0.0,
            },
            0,
        ),
        (
            Vector3::new(0.0, 0.0, 2.0),
            Reference {
                position: Vector3::new(0.0, 3.0, 2.0),
                yaw: 0.0,
            },
            1,
        ),
        (
            Vector3::new(0.0, 0.0, 1.0),
            Reference {
                position: Vector3::new(0.0, 0.0, 3.0),
                yaw: 0.0,
            },
            2,
        ),
        (
            Vector3::new(0.0, 0.0, 2.0),
            Reference {
                position: Vector3::new(0.0, 0.0, 2.0),
                yaw: 0.5,
            },
            3,
        ),
    ];
    for (k, (p0, r, axis)) in cases.iter().enumerate() {
        let mut c = pid(gains);
        let mut plant = Plant::hover(3.5, *p0);
        let mut ys = Vec::new();
        run(&mut c, &mut plant, r, 20.0, |p| {
            ys.push(if *axis == 3 { p.eul.z } else { p.p[*axis] })
        });
        let (y0, y1) = if *axis == 3 {
            (0.0, r.yaw)
        } else {
            (p0[*axis], r.position[*axis])
        };
        out[k] = rise_time(&ys, y0, y1);
        let last = *ys.last().unwrap();
        assert!(
            (last - y1).abs() < 0.02 * (y1 - y0).abs(),
            "axis {axis} settles: {last}"
        );
    }
    out
}

#[test]
fn default_rise_times_match_paper_pid_row() {
    let paper = [2.76, 2.99, 2.13, 2.21]; // Table f, rectangle, PID
    let t = rise_times(&PidBandwidths::default());
    println!("rise times X Y Z psi: {t:?} (paper PID {paper:?})");
    for k in 0..4 {
        assert!(
            (t[k] - paper[k]).abs() < 0.1 * paper[k],
            "axis {k}: {} vs {}",
            t[k],
            paper[k]
        );
    }
}

#[test]
fn rise_time_scales_inversely_with_bandwidth() {
    let b = PidBandwidths::default();
    let t1 = rise_times(&b);
    let b2 = PidBandwidths {
        x: 1.2 * b.x,
        y: 1.2 * b.y,
        z: 1.2 * b.z,
        yaw: 1.2 * b.yaw,
        ..b
    };
    let t2 = rise_times(&b2);
    for k in 0..4 {
        assert!(t2[k] < t1[k], "axis {k}");
        let ratio = t1[k] / t2[k];
        assert!((1.05..1.35).contains(&ratio), "axis {k}: ratio {ratio}");
    }
}
