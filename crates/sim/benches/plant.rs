//! Plant throughput: a 90 s run at 10 us RK4 with a 200 Hz (5 ms) zero-order
//! hold, closed by a crude cascade PID (bench-only) so that the trajectory is
//! realistic: hover, 3 m step in X at 30 s, mass 3 -> 4 kg and COM shift at
//! 50 s, failure of robot 0 at 60 s (sec. 5.1 schedule).
//!
//! Run: `cargo bench -p sim --bench plant`

use nalgebra::{Matrix4, Vector3, Vector4};
use sim::{
    BodyState, Event, EventSchedule, Plant, PlantParams, RotorParams, SimConfig, TimedEvent,
};
use std::f64::consts::PI;
use std::time::{Duration, Instant};

const T_END: f64 = 90.0;
const PERIOD: f64 = 0.005;

fn team(n: usize) -> PlantParams {
    let robots = (0..n)
        .map(|k| {
            let a = 2.0 * PI * (k as f64 + 0.5) / n as f64;
            // Heterogeneous maxima; the 4-robot team needs 15 N each for 4 kg + COM shift.
            let max = if n == 4 { 15.0 } else { [12.0, 15.0][k % 2] };
            RotorParams::new(
                Vector3::new(0.6 * a.cos(), 0.4 * a.sin(), 0.0),
                if k % 2 == 0 { 1.0 } else { -1.0 },
                0.02,
                0.0,
                max,
            )
        })
        .collect();
    PlantParams {
        g: 9.81,
        mass: 3.0,
        inertia: Vector3::new(0.392, 0.142, 0.521),
        com: Vector3::zeros(),
        robots,
    }
}

/// Least-squares allocation rows: u = A [T, tau_x, tau_y, tau_z].
/// Failed robots get a zero column (the bench controller is told about failures).
fn allocation(p: &PlantParams, failed: &[bool]) -> Vec<[f64; 4]> {
    let cols: Vec<Vector4<f64>> = p
        .robots
        .iter()
        .zip(failed)
        .map(|(r, &f)| {
            if f {
                Vector4::zeros()
            } else {
                Vector4::new(1.0, r.position.y, -r.position.x, r.direction * r.c_q)
            }
        })
        .collect();
    let mut bbt = Matrix4::zeros();
    for c in &cols {
        bbt += c * c.transpose();
    }
    let inv = bbt.try_inverse().expect("allocation is full rank");
    cols.iter()
        .map(|c| {
            let row = inv * c;
            [row[0], row[1], row[2], row[3]]
        })
        .collect()
}

struct Outcome {
    total: Duration,
    plant: Duration,
    crashed: Option<f64>,
    final_pos: Vector3<f64>,
}

fn run(n: usize, with_failure: bool) -> Outcome {
    let params = team(n);
    let mut alloc = allocation(&params, &vec![false; n]);
    let nominal = params.clone();
    let j = params.inertia;
    let m_hat = 3.5;
    let g = params.g;
    let mut plant = Plant::with_config(params, SimConfig::default()).expect("valid params");
    plant.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, 2.0)));
    plant.set_thrusts(&vec![3.0 * g / n as f64; n]);
    let mut schedule = EventSchedule::new(
        vec![
            TimedEvent {
                t: 50.0,
                event: Event::SetMass(4.0),
            },
            TimedEvent {
                t: 50.0,
                event: Event::SetCom([0.05, 0.03, 0.0]),
            },
        ]
        .into_iter()
        .chain(with_failure.then_some(TimedEvent {
            t: 60.0,
            event: Event::FailRobot(0),
        }))
        .collect(),
    );
    let mut failure_seen = false;
    let mut cmd = vec![0.0; n];
    let mut integral = Vector3::zeros();
    let mut plant_time = Duration::ZERO;
    let start = Instant::now();
    let periods = (T_END / PERIOD).round() as usize;
    for k in 0..periods {
        let t = k as f64 * PERIOD;
        let m = plant.measure();
        if !failure_seen && plant.is_failed(0) {
            failure_seen = true;
            let failed: Vec<bool> = (0..n).map(|j| plant.is_failed(j)).collect();
            alloc = allocation(&nominal, &failed);
        }
        let r = if t >= 30.0 {
            Vector3::new(3.0, 0.0, 2.0)
        } else {
            Vector3::new(0.0, 0.0, 2.0)
        };
        let e = r - m.position;
        integral += e * PERIOD;
        let ax = (1.0 * e.x + 0.3 * integral.x - 1.4 * m.velocity.x).clamp(-3.0, 3.0);
        let ay = (1.0 * e.y + 0.3 * integral.y - 1.4 * m.velocity.y).clamp(-3.0, 3.0);
        let az = 4.0 * e.z + 2.0 * integral.z - 2.8 * m.velocity.z;
        let (pitch_d, roll_d) = (ax / g, -ay / g);
        let eu = m.euler;
        let w = m.body_rates;
        let thrust = m_hat * (g + az) / (eu.x.cos() * eu.y.cos()).max(0.5);
        let tau = [
            j.x * (100.0 * (roll_d - eu.x) - 14.0 * w.x),
            j.y * (100.0 * (pitch_d - eu.y) - 14.0 * w.y),
            j.z * (25.0 * (0.0 - eu.z) - 7.0 * w.z),
        ];
        for (c, a) in cmd.iter_mut().zip(&alloc) {
            *c = a[0] * thrust + a[1] * tau[0] + a[2] * tau[1] + a[3] * tau[2];
        }
        let t0 = Instant::now();
        plant
            .advance_with_events(&cmd, PERIOD, &mut schedule)
            .expect("valid events");
        plant_time += t0.elapsed();
        if plant.crash().is_some() {
            break;
        }
    }
    Outcome {
        total: start.elapsed(),
        plant: plant_time,
        crashed: plant.crash().map(|c| c.time),
        final_pos: plant.position(),
    }
}

fn main() {
    println!(
        "sim plant bench: {T_END} s simulated, RK4 step 10 us, ZOH 5 ms, cascade PID + events"
    );
    println!(
        "{:>6} | {:>9} | {:>9} | {:>12} | {:>9} | {:>24}",
        "robots*", "wall [s]", "plant [s]", "ns/RK4 step", "x realtime", "final O [m] / crash"
    );
    println!("{}", "-".repeat(86));
    println!("(* the 4-robot row has no robot failure: 3 rotors cannot hold 4 DOF)");
    for (n, with_failure) in [(4, false), (8, true), (10, true)] {
        let o = run(n, with_failure);
        let steps = T_END / 1.0e-5;
        let status = match o.crashed {
            Some(t) => format!("CRASHED at {t:.3} s"),
            None => format!(
                "[{:.2}, {:.2}, {:.2}]",
                o.final_pos.x, o.final_pos.y, o.final_pos.z
            ),
        };
        println!(
            "{:>6} | {:>9.3} | {:>9.3} | {:>12.1} | {:>9.1} | {:>24}",
            n,
            o.total.as_secs_f64(),
            o.plant.as_secs_f64(),
            o.plant.as_secs_f64() * 1e9 / steps,
            T_END / o.total.as_secs_f64(),
            status
        );
    }
}
