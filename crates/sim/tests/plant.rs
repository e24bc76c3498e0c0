use nalgebra::{UnitQuaternion, Vector3};
use sim::metrics::{
    crash_time, crossing_time, final_position_error, max_position_error, rise_time,
};
use sim::{
    BodyState, ContactModel, CrashReason, Event, EventSchedule, Plant, PlantParams, Platform,
    RotorParams, SimConfig, TimedEvent, tilt_exceeded,
};

const G: f64 = 9.81;

/// Square of 4 robots at (+-a, +-a, 0), diagonal pairs with the same direction
/// so that equal thrusts cancel the yaw torques.
fn square(mass: f64, com: Vector3<f64>) -> PlantParams {
    let a = 0.3;
    let pos = [(a, a, 1.0), (-a, a, -1.0), (-a, -a, 1.0), (a, -a, -1.0)];
    PlantParams {
        g: G,
        mass,
        inertia: Vector3::new(0.419, 0.110, 0.429),
        com,
        robots: pos
            .iter()
            .map(|&(x, y, d)| RotorParams::new(Vector3::new(x, y, 0.0), d, 0.162, 0.0, 15.0))
            .collect(),
    }
}

fn hover_plant(mass: f64, z: f64) -> (Plant, Vec<f64>) {
    let mut p = Plant::new(square(mass, Vector3::zeros())).unwrap();
    p.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, z)));
    let u = vec![mass * G / 4.0; 4];
    p.set_thrusts(&u);
    (p, u)
}

fn run(p: &mut Plant, cmd: &[f64], seconds: f64) {
    let periods = (seconds / 0.005).round() as usize;
    for _ in 0..periods {
        p.advance(cmd, 0.005);
    }
}

#[test]
fn torque_free_spin_conserves_momentum_and_energy() {
    let mut params = square(3.0, Vector3::new(0.05, -0.02, 0.01));
    params.g = 0.0;
    params.inertia = Vector3::new(0.4, 0.14, 0.52);
    let j = params.inertia;
    let config = SimConfig {
        crash_rules: false,
        ..SimConfig::default()
    };
    let mut p = Plant::with_config(params, config).unwrap();
    // Mostly about the intermediate axis (x: Jy < Jx < Jz): the attitude tumbles.
    let w0 = Vector3::new(2.0, 0.3, 0.2);
    p.set_state(&BodyState {
        position: Vector3::new(1.0, 2.0, 3.0),
        velocity: Vector3::zeros(),
        attitude: UnitQuaternion::from_euler_angles(0.2, -0.3, 0.5),
        body_rates: w0,
    });
    let l_world = |p: &Plant| {
        let w = p.body_rates();
        p.attitude() * Vector3::new(j.x * w.x, j.y * w.y, j.z * w.z)
    };
    let energy = |p: &Plant| {
        let w = p.body_rates();
        0.5 * (j.x * w.x * w.x + j.y * w.y * w.y + j.z * w.z * w.z)
    };
    let (l0, e0, c0, vc0) = (l_world(&p), energy(&p), p.com_position(), p.com_velocity());
    // O at rest but spinning with an offset COM: the COM moves (v_c = R (w x c)).
    assert!(vc0.norm() > 0.01);
    let mut max_dl: f64 = 0.0;
    let mut max_de: f64 = 0.0;
    let mut min_wx = f64::MAX;
    for _ in 0..1000 {
        // 5 s
        p.advance(&[0.0; 4], 0.005);
        max_dl = max_dl.max((l_world(&p) - l0).norm() / l0.norm());
        max_de = max_de.max((energy(&p) - e0).abs() / e0);
        min_wx = min_wx.min(p.body_rates().x);
    }
    assert!(p.crash().is_none());
    assert!(max_dl < 1e-10, "angular momentum drift {max_dl:e}");
    assert!(max_de < 1e-10, "energy drift {max_de:e}");
    // The rates really changed (intermediate-axis flip), so the test is not trivial.
    assert!(min_wx < -1.0, "omega_x never flipped (min {min_wx})");
    eprintln!("spin: max |dL|/|L| = {max_dl:e}, max |dE|/E = {max_de:e}");
    // Force-free: the COM moves uniformly.
    assert!((p.com_velocity() - vc0).norm() < 1e-14);
    assert!((p.com_position() - (c0 + vc0 * 5.0)).norm() < 1e-9);
}

#[test]
fn torque_free_spin_without_crash_rules_interfering() {
    // Same as above but spinning about z (no tilt): check rates stay constant.
    let mut params = square(3.0, Vector3::zeros());
    params.g = 0.0;
    let mut p = Plant::new(params).unwrap();
    p.set_state(&BodyState {
        position: Vector3::new(0.0, 0.0, 1.0),
        velocity: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rates: Vector3::new(0.0, 0.0, 3.0),
    });
    run(&mut p, &[0.0; 4], 2.0);
    assert!(p.crash().is_none());
    assert!((p.body_rates() - Vector3::new(0.0, 0.0, 3.0)).norm() < 1e-12);
    let yaw = p.euler().z;
    let expect = (6.0f64 + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
        - std::f64::consts::PI;
    assert!((yaw - expect).abs() < 1e-9, "yaw {yaw} vs {expect}");
}

#[test]
fn hover_at_exact_thrust_stays_put() {
    let (mut p, u) = hover_plant(3.0, 2.0);
    run(&mut p, &u, 10.0);
    assert!(p.crash().is_none());
    let drift = (p.position() - Vector3::new(0.0, 0.0, 2.0)).norm();
    assert!(drift < 1e-6, "drift {drift:e} m");
    assert!(p.euler().norm() < 1e-9);
    assert!((p.time() - 10.0).abs() < 1e-9);
    // Ideal accelerometer reads +g along body z in hover.
    let f = p.specific_force();
    assert!((f - Vector3::new(0.0, 0.0, G)).norm() < 1e-9, "{f:?}");
    assert!(p.linear_acceleration().norm() < 1e-9);
}

#[test]
fn pure_yaw_torque_matches_hand_value() {
    let mut params = square(3.0, Vector3::zeros());
    for r in &mut params.robots {
        r.direction = 1.0;
    }
    let jzz = params.inertia.z;
    let mut p = Plant::new(params).unwrap();
    p.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, 5.0)));
    let u = [2.0, 2.0, 2.0, 2.0];
    p.set_thrusts(&u);
    let hand = 4.0 * 0.162 * 2.0 / jzz;
    let wd = p.angular_acceleration();
    assert!((wd.z - hand).abs() < 1e-12, "{} vs {hand}", wd.z);
    assert!(wd.x.abs() < 1e-15 && wd.y.abs() < 1e-15);
    p.advance(&u, 0.1);
    assert!((p.body_rates().z - hand * 0.1).abs() < 1e-10);
}

#[test]
fn com_offset_produces_expected_roll_pitch_torque() {
    let c = Vector3::new(0.1, -0.05, 0.0);
    let params = square(3.0, c);
    let j = params.inertia;
    let mut p = Plant::new(params).unwrap();
    p.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, 5.0)));
    p.set_thrusts(&[5.0; 4]);
    // tau = sum (p_j - c) x (u e3) = 4u (-c_y, c_x, 0); yaw cancels.
    let tau = Vector3::new(-4.0 * 5.0 * c.y, 4.0 * 5.0 * c.x, 0.0);
    assert_eq!(tau, Vector3::new(1.0, 2.0, 0.0));
    let wd = p.angular_acceleration();
    assert!((wd.x - tau.x / j.x).abs() < 1e-12);
    assert!((wd.y - tau.y / j.y).abs() < 1e-12);
    assert!(wd.z.abs() < 1e-12);
    // Physically: COM forward-right sags, i.e. positive pitch (nose down) and
    // positive roll (right side down).
    p.advance(&[5.0; 4], 0.05);
    assert!(p.euler().x > 0.0 && p.euler().y > 0.0);
}

#[test]
fn motor_lag_reaches_63_percent_after_one_time_constant() {
    let mut p = Plant::new(square(3.0, Vector3::zeros())).unwrap();
    p.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, 100.0)));
    p.advance(&[10.0, 0.0, 0.0, 0.0], 0.01);
    let expect = 10.0 * (1.0 - (-1.0f64).exp());
    assert!((p.thrust(0) - expect).abs() < 1e-9, "{}", p.thrust(0));
    assert!((p.thrust(0) / 10.0 - 0.632).abs() < 1e-3);
    // Commands are clamped to [min, max] before the lag.
    p.advance(&[100.0, -5.0, 0.0, 0.0], 0.2);
    assert!((p.thrust(0) - 15.0).abs() < 1e-6);
    assert_eq!(p.thrust(1), 0.0);
    // Non-multiple duration: a final partial step keeps the lag exact.
    let mut q = Plant::new(square(3.0, Vector3::zeros())).unwrap();
    q.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, 100.0)));
    q.advance(&[10.0, 0.0, 0.0, 0.0], 0.012_345_6);
    let expect = 10.0 * (1.0 - (-1.234_56f64).exp());
    assert!((q.thrust(0) - expect).abs() < 1e-9);
    assert!((q.time() - 0.012_345_6).abs() < 1e-15);
}

#[test]
fn failure_forces_thrust_to_decay_and_restore_recovers() {
    let (mut p, u) = hover_plant(3.0, 50.0);
    let u0 = u[2];
    p.apply(&Event::FailRobot(2)).unwrap();
    assert!(p.is_failed(2));
    p.advance(&u, 0.01);
    assert!((p.thrust(2) - u0 * (-1.0f64).exp()).abs() < 1e-9);
    assert!((p.thrust(1) - u0).abs() < 1e-12);
    p.advance(&u, 0.09);
    assert!(p.thrust(2) < 1e-4 * u0);
    assert_eq!(p.motor_targets()[2], 0.0);
    p.apply(&Event::RestoreRobot(2)).unwrap();
    p.advance(&u, 0.1);
    assert!((p.thrust(2) - u0).abs() < 1e-3 * u0);
    assert!(p.apply(&Event::FailRobot(4)).is_err());
}

#[test]
fn scheduled_failure_applies_mid_period() {
    let (mut p, u) = hover_plant(3.0, 50.0);
    let u0 = u[0];
    let mut s = EventSchedule::new(vec![TimedEvent {
        t: 0.0123,
        event: Event::FailRobot(0),
    }]);
    p.advance_with_events(&u, 0.005, &mut s).unwrap();
    p.advance_with_events(&u, 0.005, &mut s).unwrap();
    assert!((p.thrust(0) - u0).abs() < 1e-12);
    p.advance_with_events(&u, 0.005, &mut s).unwrap();
    assert!(s.pending().is_empty());
    // Failed at 12.3 ms, now 15 ms: decayed for 2.7 ms.
    let expect = u0 * (-0.27f64).exp();
    assert!(
        (p.thrust(0) - expect).abs() < 1e-9,
        "{} vs {expect}",
        p.thrust(0)
    );
    assert!((p.time() - 0.015).abs() < 1e-12);
}

#[test]
fn events_keep_o_pose_and_velocity_continuous() {
    let (mut p, u) = hover_plant(3.0, 2.0);
    p.set_state(&BodyState {
        position: Vector3::new(0.5, -0.2, 2.0),
        velocity: Vector3::new(0.3, 0.1, -0.2),
        attitude: UnitQuaternion::from_euler_angles(0.1, -0.05, 0.7),
        body_rates: Vector3::new(0.2, -0.4, 0.3),
    });
    p.advance(&u, 0.005);
    let before = p.state();
    p.apply(&Event::SetCom([0.08, -0.04, 0.02])).unwrap();
    p.apply(&Event::SetMass(4.0)).unwrap();
    let after = p.state();
    assert!((before.position - after.position).norm() < 1e-14);
    assert!((before.velocity - after.velocity).norm() < 1e-14);
    assert!(before.attitude.angle_to(&after.attitude) < 1e-14);
    assert_eq!(before.body_rates, after.body_rates);
    assert_eq!(p.params().mass, 4.0);
    assert_eq!(p.params().com, Vector3::new(0.08, -0.04, 0.02));
    // Inertia unchanged.
    assert_eq!(p.params().inertia, square(3.0, Vector3::zeros()).inertia);
    // Heavier now: hover thrust no longer enough, so it sinks.
    run(&mut p, &u, 0.2);
    assert!(p.velocity().z < -0.2);
}

#[test]
fn accelerations_of_o_match_finite_differences() {
    let params = square(3.0, Vector3::new(0.1, -0.07, 0.05));
    let mut p = Plant::new(params).unwrap();
    p.set_state(&BodyState {
        position: Vector3::new(0.0, 0.0, 10.0),
        velocity: Vector3::new(0.5, 0.0, 0.0),
        attitude: UnitQuaternion::from_euler_angles(0.2, 0.1, -0.4),
        body_rates: Vector3::new(1.0, -2.0, 0.5),
    });
    let u = [6.0, 8.0, 7.0, 9.0];
    p.set_thrusts(&u);
    let h = 1e-4;
    let m = p.measure();
    let v0 = p.velocity();
    let w0 = p.body_rates();
    p.advance(&u, h);
    let a_fd = (p.velocity() - v0) / h;
    let wd_fd = (p.body_rates() - w0) / h;
    assert!((a_fd - m.linear_acceleration).norm() < 1e-2 * m.linear_acceleration.norm());
    assert!((wd_fd - m.angular_acceleration).norm() < 1e-2 * m.angular_acceleration.norm());
    let f = m
        .attitude
        .inverse_transform_vector(&(m.linear_acceleration + Vector3::z() * G));
    assert!((f - m.specific_force).norm() < 1e-12);
    // Velocity of O from the COM kinematics matches a finite difference of its position.
    let mut q = Plant::new(square(3.0, Vector3::new(0.1, -0.07, 0.05))).unwrap();
    q.set_state(&BodyState {
        position: Vector3::new(0.0, 0.0, 10.0),
        velocity: Vector3::new(0.5, 0.0, 0.0),
        attitude: UnitQuaternion::from_euler_angles(0.2, 0.1, -0.4),
        body_rates: Vector3::new(1.0, -2.0, 0.5),
    });
    q.set_thrusts(&u);
    let (p0, v_0) = (q.position(), q.velocity());
    q.advance(&u, 1e-5);
    let v_fd = (q.position() - p0) / 1e-5;
    assert!((v_fd - v_0).norm() < 1e-3);
}

#[test]
fn free_fall_crashes_on_altitude_without_contact() {
    let mut p = Plant::new(square(3.0, Vector3::zeros())).unwrap();
    p.set_state(&BodyState::at_rest(Vector3::new(0.0, 0.0, 1.0)));
    let m = p.measure();
    assert!(m.specific_force.norm() < 1e-12, "free fall reads 0");
    run(&mut p, &[0.0; 4], 1.0);
    let c = p.crash().expect("crashed");
    assert_eq!(c.reason, CrashReason::Altitude);
    let t = (2.0 / G).sqrt();
    assert!((c.time - t).abs() < 2e-5, "{} vs {t}", c.time);
    // Frozen after the crash, clock still runs.
    let z = p.position().z;
    p.advance(&[0.0; 4], 0.005);
    assert_eq!(p.position().z, z);
    assert!((p.time() - 1.005).abs() < 1e-9);
}

#[test]
fn tilt_crash_detected() {
    let (mut p, u) = hover_plant(3.0, 20.0);
    p.set_state(&BodyState {
        position: Vector3::new(0.0, 0.0, 20.0),
        velocity: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rates: Vector3::new(10.0, 0.0, 0.0),
    });
    run(&mut p, &u, 1.0);
    let c = p.crash().expect("crashed");
    assert_eq!(c.reason, CrashReason::Tilt);
    // Pure roll about a principal axis at constant rate: crosses 90 deg at pi/20 s.
    let t = std::f64::consts::FRAC_PI_2 / 10.0;
    assert!((c.time - t).abs() < 2e-5, "{} vs {t}", c.time);
    // Pitching over is caught too.
    let (mut p, u) = hover_plant(3.0, 20.0);
    p.set_state(&BodyState {
        position: Vector3::new(0.0, 0.0, 20.0),
        velocity: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rates: Vector3::new(0.0, 5.0, 0.0),
    });
    run(&mut p, &u, 1.0);
    let c = p.crash().expect("crashed");
    assert_eq!(c.reason, CrashReason::Tilt);
    assert!((c.time - std::f64::consts::FRAC_PI_2 / 5.0).abs() < 2e-5);
}

#[test]
fn tilt_rule_matches_r33_sign() {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..10_000 {
        let q = UnitQuaternion::from_euler_angles(
            rnd() * std::f64::consts::PI,
            rnd() * std::f64::consts::PI,
            rnd() * std::f64::consts::PI,
        );
        let (r, p, _) = q.euler_angles();
        let r33 = q.to_rotation_matrix()[(2, 2)];
        if r33.abs() > 1e-12 {
            assert_eq!(tilt_exceeded(r, p), r33 < 0.0);
        }
    }
    assert!(tilt_exceeded(0.0, 1.6));
    assert!(!tilt_exceeded(1.5, -1.5));
}

fn contact_plant(model: ContactModel, start: Vector3<f64>) -> Plant {
    let mut p = Plant::with_config(
        square(3.0, Vector3::zeros()),
        SimConfig {
            contact: Some(model),
            ..SimConfig::default()
        },
    )
    .unwrap();
    p.set_state(&BodyState::at_rest(start));
    p
}

fn platform() -> Platform {
    Platform {
        height: 0.5,
        x_min: 2.5,
        x_max: 3.5,
        y_min: -0.5,
        y_max: 0.5,
    }
}

#[test]
fn soft_landing_on_platform_rests_then_lifts_off() {
    let model = ContactModel::with_platforms(vec![platform()]);
    let mut p = contact_plant(model, Vector3::new(3.0, 0.1, 1.0));
    let hover = 3.0 * G / 4.0;
    let down = [0.95 * hover; 4];
    p.set_thrusts(&down);
    run(&mut p, &down, 3.0);
    assert!(p.crash().is_none(), "{:?}", p.crash());
    assert_eq!(p.resting_on(), Some(0.5));
    let s = p.state();
    assert!((s.position.z - 0.5).abs() < 1e-12);
    assert!((s.position.x - 3.0).abs() < 1e-9 && (s.position.y - 0.1).abs() < 1e-9);
    assert_eq!(s.velocity, Vector3::zeros());
    assert_eq!(s.body_rates, Vector3::zeros());
    let m = p.measure();
    assert!(m.resting && m.linear_acceleration == Vector3::zeros());
    assert!((m.specific_force - Vector3::new(0.0, 0.0, G)).norm() < 1e-12);
    // More thrust than weight: lifts off and climbs.
    let up = [1.1 * hover; 4];
    run(&mut p, &up, 1.0);
    assert!(p.resting_on().is_none());
    assert!(p.position().z > 0.6);
}

#[test]
fn hard_landing_on_platform_is_a_crash() {
    let model = ContactModel::with_platforms(vec![platform()]);
    let mut p = contact_plant(model, Vector3::new(3.0, 0.0, 1.0));
    run(&mut p, &[0.0; 4], 1.0);
    let c = p.crash().expect("crashed");
    match c.reason {
        CrashReason::HardLanding { speed, surface } => {
            assert_eq!(surface, 0.5);
            assert!((speed - (2.0 * G * 0.5).sqrt()).abs() < 1e-3);
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn flying_into_platform_side_is_a_crash() {
    let model = ContactModel::with_platforms(vec![platform()]);
    let mut p = contact_plant(model, Vector3::new(2.0, 0.0, 0.3));
    p.set_state(&BodyState {
        position: Vector3::new(2.0, 0.0, 0.3),
        velocity: Vector3::new(1.0, 0.0, 0.0),
        attitude: UnitQuaternion::identity(),
        body_rates: Vector3::zeros(),
    });
    let hover = [3.0 * G / 4.0; 4];
    p.set_thrusts(&hover);
    run(&mut p, &hover, 1.0);
    let c = p.crash().expect("crashed");
    assert_eq!(c.reason, CrashReason::SideImpact { surface: 0.5 });
    assert!((c.time - 0.5).abs() < 2e-5);
}

#[test]
fn take_off_from_floor() {
    let mut p = contact_plant(ContactModel::floor_only(), Vector3::zeros());
    let hover = 3.0 * G / 4.0;
    // Idle on the floor: rests, does not crash on "altitude < 0".
    run(&mut p, &[0.5 * hover; 4], 1.0);
    assert!(p.crash().is_none());
    assert_eq!(p.resting_on(), Some(0.0));
    assert_eq!(p.position().z, 0.0);
    run(&mut p, &[1.2 * hover; 4], 1.0);
    assert!(p.crash().is_none());
    assert!(p.resting_on().is_none());
    assert!(p.position().z > 0.5);
    // Without the contact model, the same start crashes on altitude.
    let mut q = Plant::new(square(3.0, Vector3::zeros())).unwrap();
    run(&mut q, &[0.5 * hover; 4], 0.1);
    assert_eq!(q.crash().unwrap().reason, CrashReason::Altitude);
}

#[test]
fn rise_time_of_first_order_is_ln9_t() {
    let tc = 0.5;
    let t: Vec<f64> = (0..5000).map(|i| i as f64 * 1e-3).collect();
    let y: Vec<f64> = t
        .iter()
        .map(|&t| 1.0 + 2.0 * (1.0 - (-t / tc).exp()))
        .collect();
    let rt = rise_time(&t, &y, 1.0, 3.0).unwrap();
    assert!((rt - 9f64.ln() * tc).abs() < 1e-6, "{rt}");
    // Decreasing step works the same way.
    let yd: Vec<f64> = y.iter().map(|v| -v).collect();
    let rt = rise_time(&t, &yd, -1.0, -3.0).unwrap();
    assert!((rt - 9f64.ln() * tc).abs() < 1e-6);
    // Never reaching 90 % of a larger target: None.
    assert_eq!(rise_time(&t, &y, 1.0, 10.0), None);
    assert_eq!(rise_time(&t, &y, 1.0, 1.0), None);
    assert!((crossing_time(&t, &y, 1.0, 3.0, 0.5).unwrap() - tc * 2f64.ln()).abs() < 1e-6);
}

#[test]
fn position_error_and_crash_time_metrics() {
    let t = [0.0, 1.0, 2.0, 3.0];
    let r = [Vector3::new(3.0, 0.0, 2.0); 4];
    let p = [
        Vector3::new(0.0, 0.0, 2.0),
        Vector3::new(2.0, 0.0, 2.0),
        Vector3::new(3.5, 0.0, 2.0),
        Vector3::new(3.0, 0.1, 2.0),
    ];
    assert_eq!(max_position_error(&t, &p, &r, 0.0, 3.0), Some(3.0));
    assert_eq!(max_position_error(&t, &p, &r, 1.5, 3.0), Some(0.5));
    assert_eq!(max_position_error(&t, &p, &r, 5.0, 6.0), None);
    assert!((final_position_error(&p, &r).unwrap() - 0.1).abs() < 1e-12);
    let z = [2.0, 1.0, -0.1, -1.0];
    let roll = [0.0, 0.0, 0.0, 2.0];
    let pitch = [0.0; 4];
    assert_eq!(
        crash_time(&t, &z, &roll, &pitch),
        Some((2.0, CrashReason::Altitude))
    );
    let roll = [0.0, 1.6, 0.0, 0.0];
    assert_eq!(
        crash_time(&t, &z, &roll, &pitch),
        Some((1.0, CrashReason::Tilt))
    );
}

#[test]
fn params_from_toml_and_validation() {
    let text = r#"
        mass = 3.0
        inertia = [0.419, 0.010, 0.429]
        com = [0.0, 0.0, 0.0]
        [[robot]]
        position = [0.3, 0.3, 0.0]
        direction = -1.0
        c_q = 0.162
        min_thrust = 0.0
        max_thrust = 7.0
    "#;
    let p: PlantParams = toml::from_str(text).unwrap();
    assert_eq!(p.g, 9.81);
    assert_eq!(p.robots[0].time_constant, 0.01);
    assert!(p.validate().is_ok());
    let mut bad = p.clone();
    bad.robots[0].direction = 0.5;
    assert!(Plant::new(bad).is_err());
    let mut bad = p.clone();
    bad.mass = -1.0;
    assert!(bad.validate().is_err());
    let mut pl = Plant::new(p).unwrap();
    assert!(pl.set_mass(0.0).is_err());
    assert!(
        Plant::with_config(
            square(3.0, Vector3::zeros()),
            SimConfig {
                step: 0.0,
                ..SimConfig::default()
            }
        )
        .is_err()
    );
}
