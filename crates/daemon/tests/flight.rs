//! The daemon against a fake PX4 in lockstep over real UDP: handshake, hover commands,
//! failure injection, u0 latch, a subset of robots, shutdown.

mod common;

use std::time::Duration;

use common::*;
use link::{Command, CommandResult, MotorOutput};

const TOL: f64 = 1e-4;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn all_robots_handshake_hover_failure_latch_shutdown() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let summary = std::env::temp_dir().join(format!("daemon-flight-{}.json", std::process::id()));
    let opts = options(ports, output, None);
    let daemon = start(opts);
    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    let mut gcs = Gcs::connect(ports[1]).await;

    // Pre-flight: the daemon asked for PX4's streams and sends no motor stream (an idle
    // daemon gives PX4 no offboard signal).
    vehicle
        .wait_for("stream requests", |s| s.intervals.len() >= 3)
        .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(vehicle.seen().motors.is_empty(), "no stream while idle");
    assert_eq!(*vehicle.steps.borrow(), 0);

    // ARM from the ground station: the stream starts (zeros, disarmed), then offboard,
    // then arm, then flying.
    gcs.arm().await;
    {
        let s = vehicle.seen();
        assert!(s.offboard && s.armed);
        assert_eq!((s.set_mode, s.arm), (1, 1));
        let m = s.motors.first().unwrap();
        assert_eq!(m.armed, Some(false));
        // The team's channels 0..9 at zero, the unused 10..15 "not mine" (NaN).
        assert!(
            m.controls[..10].iter().all(|&c| c == 0.0),
            "{:?}",
            m.controls
        );
        assert!(
            m.controls[10..].iter().all(|c| c.is_nan()),
            "{:?}",
            m.controls
        );
        assert_eq!(m.time_us, 0, "frozen at t = 0");
    }
    vehicle.wait_steps(40).await;
    let hover = hover_commands();
    let m = vehicle.last_motor(0).unwrap();
    assert_eq!(m.armed, Some(true));
    assert!(m.time_us >= 39 * STEP_US && m.time_us % STEP_US == 0);
    for &(id, ch, want) in &hover {
        let got = f64::from(m.controls[ch as usize]);
        assert!(
            (got - want).abs() < TOL,
            "robot {id} channel {ch}: {got} vs hover {want}"
        );
    }
    assert!(
        m.controls[10..].iter().all(|c| c.is_nan()),
        "unused channels are nobody's (NaN)"
    );

    // Motor failure on robot 3 (channel 2): ACCEPTED, its channel goes to 0.
    let ack = gcs
        .command(
            Command::InjectFailure {
                instance: 3,
                off: true,
            },
            Duration::from_secs(5),
        )
        .await;
    assert_eq!(ack, Some(CommandResult::Accepted));
    let after = *vehicle.steps.borrow();
    vehicle.wait_steps(after + 3).await;
    let m = vehicle.last_motor(0).unwrap();
    assert_eq!(m.controls[2], 0.0, "robot 3 off");
    for &(id, ch, _) in hover.iter().filter(|h| h.0 != 3) {
        assert!(m.controls[ch as usize] > 0.2, "robot {id} still flying");
    }

    // Restore it, latch u0, and a robot that is not in the team.
    let ack = gcs
        .command(
            Command::InjectFailure {
                instance: 3,
                off: false,
            },
            Duration::from_secs(5),
        )
        .await;
    assert_eq!(ack, Some(CommandResult::Accepted));
    let ack = gcs.command(Command::LatchU0, Duration::from_secs(5)).await;
    assert_eq!(ack, Some(CommandResult::Accepted));
    let ack = gcs
        .command(
            Command::InjectFailure {
                instance: 42,
                off: true,
            },
            Duration::from_secs(5),
        )
        .await;
    assert_eq!(ack, Some(CommandResult::Denied));
    let after = *vehicle.steps.borrow();
    vehicle.wait_steps(after + 5).await;
    let m = vehicle.last_motor(0).unwrap();
    let (_, ch3, want3) = hover[2];
    assert!(
        (f64::from(m.controls[ch3 as usize]) - want3).abs() < 1e-3,
        "robot 3 back at hover after restore and latch: {}",
        m.controls[ch3 as usize]
    );
    {
        let s = vehicle.seen();
        let texts = s.statustext.join(" | ");
        assert!(texts.contains("armed in offboard"), "{texts}");
        assert!(texts.contains("failure injected: robot 3"), "{texts}");
        assert!(texts.contains("u0 latched"), "{texts}");
    }

    // Shutdown: the last motor message is all zeros, disarmed; PX4 gets a disarm.
    let report = daemon.stop().await;
    assert_eq!(
        report.tick_thread_skipped, None,
        "lockstep has no tick thread"
    );
    assert_eq!(
        report.flight_thread.fifo,
        daemon::clock::Privilege::NotAsked,
        "the flight thread asks for SCHED_FIFO only on the real-time clocks"
    );
    vehicle
        .wait_for("disarm after shutdown", |s| s.disarm >= 1)
        .await;
    // Each lockstep step was answered exactly once, stamped with its time.
    {
        let s = vehicle.seen();
        let flown: Vec<u64> = s
            .motors
            .iter()
            .filter(|m| m.armed == Some(true))
            .map(|m| m.time_us)
            .collect();
        assert_eq!(flown[0], 0, "the first step after arming is t = 0 again");
        assert!(
            flown.windows(2).all(|w| w[1] == w[0] + STEP_US),
            "one message per step"
        );
        assert_eq!(s.missed, 0, "every lockstep step answered");
    }
    let m = vehicle.last_motor(0).unwrap();
    assert_eq!(m.armed, Some(false));
    assert!(
        m.controls[..10].iter().all(|&c| c == 0.0),
        "{:?}",
        m.controls
    );

    assert_eq!(report.clock, "link");
    assert_eq!(report.robots, (1..=10).collect::<Vec<_>>());
    assert!(report.flying_ticks >= 48, "{report:?}");
    assert_eq!(report.handshakes_completed, 1);
    assert_eq!(report.late_robot_results, 0, "{report:?}");
    assert_eq!(report.decode_errors, 0);
    assert!(report.tick_lateness_us.is_none());
    assert!(report.compute_time_us.count > 0 && report.pose_age_us.count > 0);
    assert!(report.motor_messages >= report.flying_ticks);
    report.write_json(&summary).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(json["flying_ticks"], report.flying_ticks);
    let _ = std::fs::remove_file(&summary);
    eprintln!("{}", serde_json::to_string_pretty(&report).unwrap());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn subset_sends_only_its_own_group_and_ignores_other_robots() {
    let ports = free_ports();
    let output = MotorOutput::ActuatorControlTarget { group: 0 };
    let daemon = start(options(ports, output, Some(vec![9, 10])));
    // Robots 9 and 10 are channels 8 and 9: group 1.
    let mut vehicle = vehicle(ports[0], ports[2], output, 1).await;
    let mut gcs = Gcs::connect(ports[1]).await;
    gcs.arm().await;
    vehicle.wait_steps(20).await;

    let hover = hover_commands();
    {
        let s = vehicle.seen();
        assert!(
            s.motors.iter().all(|m| m.group == 1),
            "group 0 is left alone"
        );
        let m = s.motors.last().unwrap();
        for &(id, ch, want) in hover.iter().filter(|h| h.0 >= 9) {
            let got = f64::from(m.controls[(ch - 8) as usize]);
            assert!((got - want).abs() < TOL, "robot {id}: {got} vs {want}");
        }
        // Channels 10..15 of group 1 are nobody's: NaN, left alone.
        assert!(
            m.controls[2..].iter().all(|c| c.is_nan()),
            "{:?}",
            m.controls
        );
    }

    // Robot 3 is in the team but hosted elsewhere: no ACK from this daemon.
    let ack = gcs
        .command(
            Command::InjectFailure {
                instance: 3,
                off: true,
            },
            Duration::from_millis(300),
        )
        .await;
    assert_eq!(ack, None);
    // Robot 9 is ours (quadrant 3 keeps robots 7 and 8).
    let ack = gcs
        .command(
            Command::InjectFailure {
                instance: 9,
                off: true,
            },
            Duration::from_secs(5),
        )
        .await;
    assert_eq!(ack, Some(CommandResult::Accepted));
    let after = *vehicle.steps.borrow();
    vehicle.wait_steps(after + 3).await;
    let m = vehicle.last_motor(1).unwrap();
    assert_eq!(m.controls[0], 0.0);
    assert!(m.controls[1] > 0.2);
    // Robot 10 is quadrant 4 alone: its failure loses a moment axis, and the
    // quadrant-loss failsafe (default: cut) stops every motor of this daemon.
    let ack = gcs
        .command(
            Command::InjectFailure {
                instance: 10,
                off: true,
            },
            Duration::from_secs(5),
        )
        .await;
    assert_eq!(ack, Some(CommandResult::Accepted));
    vehicle
        .wait_for("the quadrant-loss failsafe", |s| {
            s.statustext
                .iter()
                .any(|t| t.contains("every robot of quadrant 4"))
                && s.statustext
                    .iter()
                    .any(|t| t.contains("failsafe quadrant_failed"))
                && s.motors
                    .last()
                    .is_some_and(|m| m.controls[..2].iter().all(|&c| c == 0.0))
        })
        .await;

    let report = daemon.stop().await;
    vehicle
        .wait_for("zeros after shutdown", |s| {
            s.motors
                .last()
                .is_some_and(|m| m.controls[..2].iter().all(|&c| c == 0.0))
        })
        .await;
    assert_eq!(report.robots, vec![9, 10]);
    let cuts: Vec<_> = report
        .failsafe_events
        .iter()
        .map(|e| (e.rule, e.action))
        .collect();
    assert_eq!(
        cuts,
        [(
            daemon::failsafe::Rule::QuadrantFailed,
            daemon::failsafe::Action::Cut
        )]
    );
    assert!(vehicle.seen().motors.iter().all(|m| m.group == 1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arm_fails_without_px4_and_on_heartbeat_loss_motors_stop() {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.failsafe = Some(team::FailsafeConfig {
        px4_timeout: 0.4,
        ..Default::default()
    });
    let daemon = start(opts);
    let mut gcs = Gcs::connect(ports[1]).await;
    // No PX4 yet: FAILED.
    gcs.wait_daemon().await;
    let ack = gcs
        .command(Command::Arm(true), Duration::from_secs(5))
        .await;
    assert_eq!(ack, Some(CommandResult::Failed));

    let mut vehicle = vehicle(ports[0], ports[2], output, 0).await;
    // Once the daemon has heard PX4 (it asks for the streams) and a few poses, the arm
    // succeeds at once: one failed handshake in the report, the one above.
    vehicle
        .wait_for("stream requests", |s| s.intervals.len() >= 3)
        .await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    gcs.arm().await;
    vehicle.wait_steps(10).await;
    // PX4 goes silent, its heartbeat and its streams (its liveness is every stream of
    // it, not the heartbeat alone): the daemon cuts the motors.
    vehicle
        .heartbeat
        .store(false, std::sync::atomic::Ordering::Relaxed);
    vehicle
        .px4_streams
        .store(false, std::sync::atomic::Ordering::Relaxed);
    vehicle
        .wait_for("the heartbeat-loss STATUSTEXT", |s| {
            s.statustext
                .iter()
                .any(|t| t.contains("PX4 heartbeat lost"))
        })
        .await;
    // Its streams back (lockstep: the next tick), the motor stream is zeros, disarmed.
    vehicle
        .px4_streams
        .store(true, std::sync::atomic::Ordering::Relaxed);
    vehicle
        .wait_for("zero commands after heartbeat loss", |s| {
            s.motors.last().is_some_and(|m| {
                m.armed == Some(false) && m.controls[..10].iter().all(|&c| c == 0.0)
            })
        })
        .await;
    let report = daemon.stop().await;
    assert_eq!(report.px4_heartbeat_losses, 1);
    assert_eq!(report.handshakes_failed, 1);
}

/// A daemon on `clock` against a real-time vehicle (motors on HIL_ACTUATOR_CONTROLS, a
/// mocap bridge on its own port) and a ground station, once the daemon has asked for
/// PX4's streams.
async fn real_time_flight(clock: daemon::Clock) -> (Daemon, Vehicle, Gcs) {
    let ports = free_ports();
    let output = MotorOutput::HilActuatorControls;
    let mut opts = options(ports, output, None);
    opts.clock = clock;
    let daemon = start(opts);
    let vehicle = vehicle_with(ports[0], ports[2], output, 0, true).await;
    let gcs = Gcs::connect(ports[1]).await;
    vehicle
        .wait_for("stream requests", |s| s.intervals.len() >= 3)
        .await;
    (daemon, vehicle, gcs)
}

/// The last motor message holds every robot at its hover thrust, within 1e-3.
fn assert_hovering(vehicle: &Vehicle) {
    let m = vehicle.last_motor(0).unwrap();
    for &(id, ch, want) in &hover_commands() {
        let got = f64::from(m.controls[ch as usize]);
        assert!((got - want).abs() < 1e-3, "robot {id}: {got} vs {want}");
    }
}

/// The monotonic clock end to end against a real-time vehicle: ticks at 5 ms on the tick
/// thread, lateness measured. Timing is only reported (shared machine), barely asserted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn monotonic_clock_flies_and_measures_lateness() {
    let (daemon, mut vehicle, mut gcs) = real_time_flight(daemon::Clock::Monotonic).await;
    gcs.arm().await;
    vehicle.wait_steps(200).await; // about a second of flight
    assert_hovering(&vehicle);
    let r = daemon.stop().await;
    let late = r
        .tick_lateness_us
        .expect("monotonic clock measures lateness");
    let dispatch = r.tick_dispatch_us.unwrap();
    eprintln!(
        "monotonic: {} ticks ({} flying, {} skipped); lateness {late}; dispatch {dispatch}; compute {}; tick->send {}; pose age {}; imu age {}; late robot results {}",
        r.ticks,
        r.flying_ticks,
        r.skipped_ticks,
        r.compute_time_us,
        r.tick_to_send_us,
        r.pose_age_us,
        r.imu_age_us,
        r.late_robot_results
    );
    assert!(r.flying_ticks >= 150, "{r:?}");
    let thread_skipped = r
        .tick_thread_skipped
        .expect("the monotonic clock has a tick thread");
    assert!(thread_skipped <= r.skipped_ticks, "{r:?}");
    assert_ne!(
        r.flight_thread.fifo,
        daemon::clock::Privilege::NotAsked,
        "on the monotonic clock the flight thread asks for SCHED_FIFO (granted or refused): {:?}",
        r.flight_thread
    );
    assert!(late.count >= r.ticks);
    assert!(late.p50_us < 2_000, "median lateness {late}");
}

/// The pose clock end to end against a real-time vehicle whose mocap bridge sends an
/// ODOMETRY every 5 ms on its own UDP port: the daemon ticks on each pose (pose-in to
/// command-out measured), and while the pose stream pauses the fallback deadline keeps
/// the motor stream going.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pose_clock_ticks_on_each_pose_and_falls_back_to_the_deadline() {
    let (daemon, mut vehicle, mut gcs) = real_time_flight(daemon::Clock::Pose).await;

    gcs.arm().await;
    vehicle.wait_steps(100).await;
    // No pose for 300 ms in flight (within the failsafe's mocap hold): the deadline
    // ticks every period + grace.
    vehicle
        .mocap_paused
        .store(true, std::sync::atomic::Ordering::Relaxed);
    tokio::time::sleep(Duration::from_millis(20)).await;
    let before = vehicle.seen().motors.len();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let during_gap = vehicle.seen().motors.len() - before;
    vehicle
        .mocap_paused
        .store(false, std::sync::atomic::Ordering::Relaxed);
    // 300 ms / 6 ms = 50 fallback ticks; allow for a loaded machine, not for a stop.
    assert!(
        during_gap >= 25,
        "{during_gap} motor messages in 300 ms without a pose"
    );
    let steps = *vehicle.steps.borrow();
    vehicle.wait_steps(steps + 200).await; // about a second more of flight
    assert_hovering(&vehicle);
    let r = daemon.stop().await;
    let pose = r
        .pose_to_send_us
        .expect("the pose clock measures pose->send");
    let clock = r.pose_clock.clone().expect("the pose clock reports");
    eprintln!(
        "pose clock: {} ticks ({} flying, {} by the fallback, {} poses too soon); interval {}; pose->send {pose}; dispatch {}; compute {}; tick->send {}; fallback lateness {}; pose age {}; tick thread {:?}",
        r.ticks,
        r.flying_ticks,
        clock.fallback_ticks,
        clock.poses_too_soon,
        clock.interval_us,
        r.tick_dispatch_us.unwrap(),
        r.compute_time_us,
        r.tick_to_send_us,
        r.tick_lateness_us.unwrap(),
        r.pose_age_us,
        r.tick_thread.as_ref().map(|t| t.describe()),
    );
    assert_eq!(r.clock, "pose");
    assert!(r.flying_ticks >= 150, "{r:?}");
    assert!(
        clock.fallback_ticks >= during_gap as u64 * 9 / 10,
        "the gap's ticks came from the fallback: {clock:?}, {during_gap} in the gap"
    );
    // Most ticks are the poses' own: the fallback fills gaps, it does not take over.
    assert!(
        pose.count >= (r.ticks - clock.fallback_ticks) * 8 / 10 && pose.count >= 150,
        "{} of {} ticks by a pose",
        pose.count,
        r.ticks
    );
    // A pose waits for no tick: half a period (2.5 ms) on average on the monotonic clock.
    assert!(pose.p50_us < 1_000, "pose->send {pose}");
    // The period follows the pose stream: 5 ms on average.
    assert!(
        (4_000..6_000).contains(&clock.interval_us.p50_us),
        "{:?}",
        clock.interval_us
    );
}
