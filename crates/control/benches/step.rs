//! Plain timing bench (no harness): `cargo bench -p control --bench step`.
//!
//! Measures `RobotController::step`, `BroadcastError::new` and
//! `CascadePid::step` on the paper's rectangle design constants.

use control::{
    AsscGains, BroadcastError, CascadePid, Measurement, OutputCoeffs, PidConfig, PidGains,
    Reference, RobotController, RobotParams, ThrustLimits,
};
use nalgebra::{Matrix3, Matrix3x4, Matrix4, SMatrix, Vector3};
use std::hint::black_box;
use std::time::Instant;

const G: f64 = 9.81;

fn measurements(n: usize) -> Vec<BroadcastError> {
    let r = Reference {
        position: Vector3::new(3.0, 0.0, 2.0),
        yaw: 0.0,
    };
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.005;
            let m = Measurement {
                position: Vector3::new(t.sin(), 0.1 * t.cos(), 2.0 + 0.05 * t.sin()),
                velocity: Vector3::new(t.cos(), -0.1 * t.sin(), 0.05 * t.cos()),
                euler: Vector3::new(0.01 * t.sin(), 0.02 * t.cos(), 0.1 * t.sin()),
                euler_rates: Vector3::new(0.01 * t.cos(), -0.02 * t.sin(), 0.1 * t.cos()),
                euler_accel: Vector3::new(-0.01 * t.sin(), -0.02 * t.cos(), -0.1 * t.sin()),
                zddot: -0.05 * t.sin(),
            };
            BroadcastError::new(&m, &r)
        })
        .collect()
}

fn time_ns<F: FnMut(usize)>(iters: usize, mut f: F) -> f64 {
    for k in 0..iters / 10 {
        f(k);
    }
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        for k in 0..iters {
            f(k);
        }
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / iters as f64);
    }
    best
}

fn main() {
    let oa = OutputCoeffs::paper_rectangle().output_approx(G);
    let mut f = SMatrix::<f64, 4, 12>::zeros();
    for i in 0..4 {
        for k in 0..12 {
            f[(i, k)] = 0.3 * ((i * 12 + k) as f64).sin();
        }
    }
    let g = Matrix4::new(
        1.0, 0.1, 0.2, 0.0, 0.1, 1.0, 0.0, 0.3, 0.2, 0.0, 1.0, 0.1, 0.0, 0.3, 0.1, 1.0,
    );
    let params = RobotParams::from_design(
        1,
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
        0.005,
    )
    .expect("params");
    let mut robot = RobotController::new(params).expect("robot");
    let errs = measurements(1024);
    let n = 2_000_000;

    let t_robot = time_ns(n, |k| {
        black_box(robot.step(black_box(&errs[k & 1023])));
    });
    let mut latched = robot;
    latched.latch_u0();
    let t_latched = time_ns(n, |k| {
        black_box(latched.step_detailed(black_box(&errs[k & 1023])));
    });

    let r = Reference {
        position: Vector3::new(3.0, 0.0, 2.0),
        yaw: 0.0,
    };
    let m = Measurement {
        position: Vector3::new(0.1, 0.2, 1.9),
        velocity: Vector3::new(0.3, 0.0, 0.1),
        euler: Vector3::new(0.01, 0.02, 0.3),
        euler_rates: Vector3::new(0.01, -0.02, 0.1),
        euler_accel: Vector3::zeros(),
        zddot: 0.0,
    };
    let t_err = time_ns(n, |_| {
        black_box(BroadcastError::new(black_box(&m), black_box(&r)));
    });

    let j_inv = Matrix3::from_diagonal(&Vector3::new(1.0 / 0.419, 1.0 / 0.010, 1.0 / 0.429));
    let pts = [(0.6, 0.1), (-0.6, 0.1), (-0.6, -0.1), (0.6, -0.1)];
    let d = [-1.0, 1.0, -1.0, 1.0];
    let mut t = Matrix3x4::zeros();
    for i in 0..4 {
        t[(0, i)] = pts[i].1;
        t[(1, i)] = -pts[i].0;
        t[(2, i)] = d[i] * 0.162;
    }
    let mut pid = CascadePid::new(PidConfig {
        h: 0.005,
        mass: 3.5,
        g: G,
        b_phi: j_inv * t,
        robots_per_quadrant: [2, 2, 2, 2],
        gains: PidGains::default(),
    })
    .expect("pid");
    let t_pid = time_ns(n, |k| {
        black_box(pid.step(black_box(&errs[k & 1023])));
    });

    println!("{:<44} {:>10}", "operation", "ns/call");
    println!("{:-<44} {:->10}", "", "");
    println!(
        "{:<44} {:>10.1}",
        "RobotController::step (fixed gain)", t_robot
    );
    println!(
        "{:<44} {:>10.1}",
        "RobotController::step_detailed (latched)", t_latched
    );
    println!("{:<44} {:>10.1}", "BroadcastError::new", t_err);
    println!("{:<44} {:>10.1}", "CascadePid::step (whole team)", t_pid);
}
