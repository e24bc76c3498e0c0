//! The failsafe rules against the fake PX4 in lockstep over real UDP (docs/safety.md):
//! ground-station link loss, non-finite input and garbage on a link. The rules that need a
//! moving plant (mocap gap, landing) are flown against the SITL shim in tests/e2e.rs.

mod common;

use std::time::{Duration, Instant};

use common::*;
use daemon::failsafe::{Action, Rule};
use link::MotorOutput;
use team::{FailsafeAction, FailsafeConfig};

fn total_command(m: &Motor) -> f64 {
    m.controls[..10].iter().map(|&c| f64::from(c)).sum()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ground_station_silence_starts_a_bounded_controlled_descent() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.failsafe = Some(FailsafeConfig {
        gcs_timeout: 0.3,
        gcs_action: FailsafeAction::Descend,
        ..FailsafeConfig::default()
    });
    let daemon = start(opts);
    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect(ports[1]).await;
    gcs.heartbeat().await;
    gcs.arm().await;
    // Heartbeats at 10 Hz while 200 steps are flown, then silence.
    let mut last_heartbeat = Instant::now();
    while *vehicle.steps.borrow() < 200 {
        gcs.heartbeat().await;
        last_heartbeat = Instant::now();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let hover = total_command(&vehicle.last_motor(0).unwrap());
    vehicle
        .wait_for("the link-loss descent", |s| {
            s.statustext
                .iter()
                .any(|t| t.starts_with("failsafe gcs_link: controlled descent"))
        })
        .await;
    let after = last_heartbeat.elapsed();
    // The stated time: gcs_timeout (0.3 s) after the last heartbeat, checked every 20 ms,
    // acted on at the next tick. Bounded above loosely (a loaded machine), below strictly.
    assert!(
        after >= Duration::from_millis(300) && after < Duration::from_millis(1300),
        "descent started {after:?} after the last heartbeat"
    );
    // The fake plant does not sink: the reference runs away below it and the team
    // throttles down; the descent is cut when it has taken 10 s more than 2 m / 0.4 m/s.
    let steps = *vehicle.steps.borrow();
    vehicle.wait_steps(steps + 200).await;
    let descending = total_command(&vehicle.last_motor(0).unwrap());
    assert!(
        descending < hover,
        "thrust {descending} not below hover {hover}"
    );
    vehicle
        .wait_for("the descent timeout", |s| {
            s.statustext
                .iter()
                .any(|t| t.starts_with("failsafe gcs_link: descent not down"))
                && s.motors
                    .last()
                    .is_some_and(|m| m.controls[..10].iter().all(|&c| c == 0.0))
        })
        .await;
    let report = daemon.stop().await;
    assert_eq!(report.gcs_losses, 1);
    let actions: Vec<_> = report
        .failsafe_events
        .iter()
        .filter(|e| e.rule == Rule::GcsLink)
        .map(|e| (e.action, e.time_s))
        .collect();
    assert_eq!(actions.len(), 2, "{actions:?}");
    assert_eq!(actions[0].0, Action::Descend);
    assert_eq!(actions[1].0, Action::Cut);
    let took = actions[1].1 - actions[0].1;
    assert!(
        (15.0..15.1).contains(&took),
        "descent lasted {took} s of sim time, limit 2 / 0.4 + 10 s"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn non_finite_input_and_garbage_are_dropped_and_the_flight_goes_on() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let daemon = start(options(ports, output, None));
    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect(ports[1]).await;
    // The twin: the same flight, undisturbed, on ports of its own. The fake vehicle is no
    // plant: its IMU's 9.81 m/s^2 is an f32 (4.2e-7 above g), so the integral terms drift
    // by some 1e-6 N per second of flight whatever the inputs, and the twin's command at
    // the same stamp is the reference, not the hover trim.
    let twin_ports = free_ports();
    let twin = start(options(twin_ports, output, None));
    let twin_vehicle = common::vehicle(twin_ports[0], twin_ports[2], output, 0).await;
    let mut twin_gcs = Gcs::connect(twin_ports[1]).await;
    for g in [&mut gcs, &mut twin_gcs] {
        g.arm().await;
    }
    vehicle.wait_steps(50).await;

    // The mocap bridge sends a NaN pose before every good one.
    vehicle
        .corrupt_mocap
        .store(true, std::sync::atomic::Ordering::Relaxed);
    // A stranger floods every port with random datagrams for a second at 20,000 per
    // second, some 30 times the daemon's real inbound traffic (a flat-out flood from the
    // same 2-core machine is a denial of service, not a test of the parser).
    let flood = std::thread::spawn(move || {
        let noise = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut random = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let t0 = Instant::now();
        let mut datagrams = 0u64;
        while t0.elapsed() < Duration::from_secs(1) {
            if datagrams % 200 == 199 {
                std::thread::sleep(Duration::from_millis(10));
            }
            let len = (random() % 280) as usize + 1;
            let mut bytes: Vec<u8> = (0..len).map(|_| random() as u8).collect();
            // Half of them start like MAVLink 2 frames (the magic byte).
            if random() % 2 == 0 {
                bytes[0] = 0xfd;
            }
            let port = ports[(random() % 3) as usize];
            noise.send_to(&bytes, ("127.0.0.1", port)).unwrap();
            datagrams += 1;
        }
        datagrams
    });
    let start_steps = *vehicle.steps.borrow();
    let datagrams = tokio::task::spawn_blocking(move || flood.join().unwrap())
        .await
        .unwrap();
    let flown = *vehicle.steps.borrow() - start_steps;
    eprintln!("{datagrams} random datagrams in 1 s while {flown} steps were flown");
    assert!(flown >= 1000, "only {flown} steps flown during the flood");
    vehicle
        .corrupt_mocap
        .store(false, std::sync::atomic::Ordering::Relaxed);
    vehicle
        .wait_for("the dropped-input report", |s| {
            s.statustext
                .iter()
                .any(|t| t.starts_with("input dropped: ODOMETRY.x: not finite"))
        })
        .await;
    // Undisturbed: every step answered, the commands the twin gave at the same stamp.
    let m = vehicle.last_motor(0).unwrap();
    twin_vehicle
        .wait_for("the twin at the last stamp", |s| {
            s.motors
                .iter()
                .any(|t| t.group == 0 && t.time_us >= m.time_us)
        })
        .await;
    let reference = twin_vehicle
        .seen()
        .motors
        .iter()
        .find(|t| t.group == 0 && t.time_us == m.time_us)
        .cloned()
        .expect("the twin answered the same stamp");
    for &(id, ch, hover) in &hover_commands() {
        let (got, want) = (m.controls[ch as usize], reference.controls[ch as usize]);
        assert!(
            (got - want).abs() <= 1e-6,
            "robot {id} at {} us: {got} vs the twin's {want} (hover trim {hover})",
            m.time_us
        );
    }
    assert_eq!(vehicle.seen().missed, 0);
    twin.stop().await;
    let report = daemon.stop().await;
    eprintln!(
        "decode errors {}, skipped frames {}",
        report.decode_errors, report.link_skipped_frames
    );
    assert!(report.decode_errors > 0);
    assert!(report.link_skipped_frames > 0);
    assert!(
        report.failsafe_events.iter().all(|e| !e.critical()),
        "{:?}",
        report.failsafe_events
    );
}
