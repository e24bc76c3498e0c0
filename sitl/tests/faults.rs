//! Link faults (docs/sitl.md, "Link faults") in the shim over real UDP on 127.0.0.1, with a
//! minimal fake daemon that answers every HIGHRES_IMU with a command derived from its stamp.

mod common;

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use link::{Command, CommandResult, Inbound, Link, MotorOutput};
use sitl::faults::{Dropout, FaultConfig, StreamFaults};
use sitl::{Mode, SitlOptions, SitlRun};
use team::Team;
use team::thrust::ThrustCurve;

const STEP_US: u64 = 5000;

/// The fake daemon's command per channel for an IMU stamp: hover at 3.5 kg, modulated by
/// the step number so that which answer the plant flies is visible in its thrusts.
fn commands(team: &Team, stamp_us: u64) -> Vec<(u32, f64)> {
    let each = 3.5 * team.config.flight.g / team.robots.len() as f64;
    let wobble = 1.0 + 0.0005 * ((stamp_us / STEP_US) % 50) as f64;
    team.robots
        .iter()
        .map(|r| (r.channel, ThrustCurve::of(&r.kind).command(each) * wobble))
        .collect()
}

/// The thrust robot `j` gets from the answer to `stamp_us` (sent as f32).
fn thrust_of(team: &Team, j: usize, stamp_us: u64) -> f64 {
    let command = commands(team, stamp_us)[j].1 as f32;
    ThrustCurve::of(&team.robots[j].kind).thrust(f64::from(command))
}

#[derive(Default, Debug)]
struct Log {
    /// Stamps of the HIGHRES_IMU and ODOMETRY received, in arrival order, with the
    /// arrival time.
    imu: Vec<(u64, Instant)>,
    odometry: Vec<(u64, Instant)>,
}

/// Answers every HIGHRES_IMU with a HIL_ACTUATOR_CONTROLS stamped with it; after ten
/// answers asks for offboard, then arms.
async fn daemon(port: u16, team: Team, log: Arc<Mutex<Log>>) {
    let link = Link::connect(&format!("udpin:127.0.0.1:{port}"), 1, 191)
        .await
        .unwrap();
    let (mut answered, mut asked) = (0, false);
    loop {
        let (header, msg) = link.recv().await.unwrap();
        match link::decode(&header, &msg) {
            Ok(Inbound::Imu(imu)) => {
                log.lock().unwrap().imu.push((imu.time_us, Instant::now()));
                let cmds = commands(&team, imu.time_us);
                for m in link::motor_message(
                    MotorOutput::HilActuatorControls,
                    PX4,
                    true,
                    &cmds,
                    imu.time_us,
                )
                .unwrap()
                {
                    link.send(&m).await.unwrap();
                }
                answered += 1;
                if answered == 10 && !asked {
                    asked = true;
                    let c = link::encode::command_long(PX4, Command::SetOffboard).unwrap();
                    link.send(&c).await.unwrap();
                }
            }
            Ok(Inbound::CommandAck(a))
                if a.body.result == CommandResult::Accepted && a.body.command == 176 =>
            {
                let c = link::encode::command_long(PX4, Command::Arm(true)).unwrap();
                link.send(&c).await.unwrap();
            }
            Ok(Inbound::Pose(p)) => {
                log.lock()
                    .unwrap()
                    .odometry
                    .push((p.time_us, Instant::now()));
            }
            _ => {}
        }
    }
}

/// Runs the shim on `scenario` with `faults` against the fake daemon.
async fn fly(
    name: &str,
    duration: f64,
    faults: FaultConfig,
    tune: impl FnOnce(&mut SitlOptions),
) -> (SitlRun, Log, PathBuf) {
    let dir = temp_dir(name);
    let scenario = short_scenario(&dir, duration);
    let team = rectangle();
    let port = free_port();
    let log = Arc::new(Mutex::new(Log::default()));
    let d = tokio::spawn(daemon(port, team, log.clone()));
    let mut opts = SitlOptions {
        mavlink: vec![format!("udpout:127.0.0.1:{port}")],
        gcs: Vec::new(),
        out: Some(dir.clone()),
        rk4_step: 1e-4,
        faults: Some(faults),
        ..SitlOptions::new(scenario)
    };
    tune(&mut opts);
    let run = tokio::time::timeout(
        Duration::from_secs(60),
        sitl::run_full(opts, std::future::pending()),
    )
    .await
    .expect("the shim finishes")
    .expect("the shim runs");
    // Let the last packets arrive.
    tokio::time::sleep(Duration::from_millis(100)).await;
    d.abort();
    let log = std::mem::take(&mut *log.lock().unwrap());
    eprintln!("{name}: {:#?}", run.report);
    (run, log, dir)
}

fn stamps(received: &[(u64, Instant)]) -> BTreeSet<u64> {
    received.iter().map(|&(s, _)| s).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mocap_dropout_removes_odometry_in_its_window_while_highres_imu_goes_on() {
    let faults = FaultConfig {
        mocap: Some(StreamFaults {
            dropout: vec![Dropout {
                start_s: 0.3,
                duration_s: 0.3,
            }],
            ..StreamFaults::default()
        }),
        ..FaultConfig::default()
    };
    let (run, log, dir) = fly("mocap-gap", 1.0, faults, |_| {}).await;
    let r = &run.report;
    assert_eq!(r.missed_steps, 0);
    assert_eq!(r.steps, 201);
    assert!(run.summary.survived);
    // 0.3 s <= t < 0.6 s: steps 60..119.
    assert_eq!(r.faults.mocap.dropped_dropout, 60);
    assert_eq!(r.faults.mocap.offered, 201);
    assert_eq!(r.faults.mocap.sent, 141);
    assert_eq!(r.faults.imu.sent, 201);
    assert_eq!(r.faults.steps_without_imu, 0);
    assert_eq!(r.faults.stale_command_steps, 0);

    let odometry = stamps(&log.odometry);
    let imu = stamps(&log.imu);
    let window = 300_000..600_000;
    assert!(
        odometry.iter().all(|s| !window.contains(s)),
        "ODOMETRY inside the window: {:?}",
        odometry
            .iter()
            .filter(|s| window.contains(s))
            .collect::<Vec<_>>()
    );
    for k in 1..=200u64 {
        let t = k * STEP_US;
        assert!(imu.contains(&t), "HIGHRES_IMU of {t} us missing");
        if !window.contains(&t) {
            assert!(odometry.contains(&t), "ODOMETRY of {t} us missing");
        }
    }

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sitl_report.json")).unwrap())
            .unwrap();
    assert_eq!(report["faults"]["mocap"]["dropped_dropout"], 60);
    assert_eq!(report["faults"]["seed"], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropped_imu_and_motor_messages_do_not_cost_the_lockstep_timeout() {
    let faults = FaultConfig {
        seed: 5,
        imu: Some(StreamFaults {
            loss: 0.2,
            dropout: vec![Dropout {
                start_s: 0.5,
                duration_s: 0.05,
            }],
            ..StreamFaults::default()
        }),
        motors: Some(StreamFaults {
            loss: 0.1,
            ..StreamFaults::default()
        }),
        ..FaultConfig::default()
    };
    // A wait for an answer that cannot come would cost 10 s each.
    let (run, log, dir) = fly("imu-loss", 1.0, faults, |o| {
        o.lockstep_timeout = Duration::from_secs(10);
    })
    .await;
    let r = &run.report;
    let f = &r.faults;
    assert_eq!(r.missed_steps, 0);
    assert_eq!(r.stream_losses, 0);
    assert_eq!(r.steps, 201);
    assert!(
        r.flight_wall_time_s < 5.0,
        "{} s of wall time",
        r.flight_wall_time_s
    );
    assert_eq!(f.imu.dropped_dropout, 10);
    assert!((20..70).contains(&f.imu.dropped_random), "{f:?}");
    assert!(f.motors.dropped_random > 0, "{f:?}");
    // One HIGHRES_IMU per step: every lost one is a step without one.
    assert_eq!(
        f.steps_without_imu,
        f.imu.dropped_random + f.imu.dropped_dropout
    );
    // One motor message per answered step: a step flies old commands when its IMU or its
    // answer was lost.
    assert_eq!(
        f.stale_command_steps,
        f.steps_without_imu + f.motors.dropped_random
    );
    assert_eq!(f.motors.sent + f.motors.dropped_random, f.motors.offered);

    // The plant flew the last delivered answer at every step.
    let team = rectangle();
    let got = stamps(&log.imu);
    let mut last = 0;
    let mut old = 0u64;
    for s in run.samples.iter().skip(1) {
        let t = (s.t * 1e6).round() as u64;
        let matches = |stamp: u64| (s.thrust[0] - thrust_of(&team, 0, stamp)).abs() < 1e-9;
        if matches(t) {
            assert!(
                got.contains(&t),
                "flew the answer to an IMU never sent: {t}"
            );
            last = t;
        } else {
            assert!(matches(last), "t {t}: not the last answer ({last})");
            old += 1;
        }
    }
    // Step 0 (skipped: the frozen phase's answers are stamped 0 too) may be stale as well.
    assert!(
        f.stale_command_steps - old <= 1,
        "{old} steps flew an old answer, {} counted",
        f.stale_command_steps
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delayed_imu_and_motors_apply_each_answer_at_the_step_its_delay_ends() {
    let faults = FaultConfig {
        imu: Some(StreamFaults {
            latency_ms: 10.0,
            ..StreamFaults::default()
        }),
        motors: Some(StreamFaults {
            latency_ms: 20.0,
            ..StreamFaults::default()
        }),
        ..FaultConfig::default()
    };
    let (run, log, dir) = fly("latency", 0.5, faults, |_| {}).await;
    let r = &run.report;
    let f = &r.faults;
    assert_eq!(r.missed_steps, 0);
    assert!(run.summary.survived);
    assert_eq!(r.steps, 101);
    // The IMU of step k goes out at step k + 2; its answer reaches the motors 4 steps later.
    assert_eq!(f.steps_without_imu, 2);
    assert_eq!((f.imu.delayed, f.imu.sent, f.imu.pending), (101, 99, 2));
    assert_eq!(f.motors.delayed, f.motors.offered);
    assert_eq!(f.stale_command_steps, 101);
    let team = rectangle();
    for (k, s) in run.samples.iter().enumerate() {
        let answered = (k as u64).saturating_sub(6) * STEP_US;
        for j in 0..team.robots.len() {
            let want = thrust_of(&team, j, answered);
            assert!(
                (s.thrust[j] - want).abs() < 1e-9,
                "step {k} robot {j}: {} N, want the answer to {answered} us ({want} N)",
                s.thrust[j]
            );
        }
    }
    // The daemon saw old stamps: each IMU arrives two steps late but keeps its stamp.
    let imu: Vec<u64> = log.imu.iter().map(|&(s, _)| s).filter(|&s| s > 0).collect();
    assert_eq!(imu.first(), Some(&STEP_US));
    assert_eq!(imu.last(), Some(&(98 * STEP_US)));
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_delays_run_on_the_wall_clock() {
    let faults = FaultConfig {
        mocap: Some(StreamFaults {
            latency_ms: 30.0,
            ..StreamFaults::default()
        }),
        motors: Some(StreamFaults {
            loss: 0.3,
            ..StreamFaults::default()
        }),
        ..FaultConfig::default()
    };
    let (run, log, dir) = fly("realtime", 0.4, faults, |o| o.mode = Mode::Realtime).await;
    let r = &run.report;
    let f = &r.faults;
    assert_eq!(r.stream_losses, 0);
    assert!(run.summary.survived);
    assert_eq!(f.mocap.delayed, f.mocap.offered);
    assert!(f.mocap.offered >= 60, "{f:?}");
    assert!(f.motors.dropped_random > 0, "{f:?}");
    // ODOMETRY of a stamp comes 30 ms of wall time after the HIGHRES_IMU of the same
    // stamp, which is not delayed (both are due every 20 ms at the defaults).
    let mut lags: Vec<f64> = log
        .odometry
        .iter()
        .filter(|&&(s, _)| s > 0)
        .filter_map(|&(s, at)| {
            let imu = log.imu.iter().find(|&&(i, _)| i == s)?;
            Some(at.saturating_duration_since(imu.1).as_secs_f64() * 1e3)
        })
        .collect();
    assert!(lags.len() >= 10, "{} matched stamps", lags.len());
    lags.sort_by(f64::total_cmp);
    let median = lags[lags.len() / 2];
    assert!(
        (25.0..60.0).contains(&median),
        "median lag {median} ms: {lags:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
