//! The shim over real UDP on 127.0.0.1, flown by fake daemons written with `link`.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use link::mav::{self, MavMessage};
use link::{Command, CommandResult, Endpoint, Inbound, Link, MessageInterval, MotorOutput};
use sitl::{Mode, SitlOptions};
use team::Team;
use team::thrust::ThrustCurve;

/// Hover command per channel at 3.5 kg (the scenario's mass).
fn hover(team: &Team) -> Vec<(u32, f64)> {
    let each = 3.5 * team.config.flight.g / team.robots.len() as f64;
    team.robots
        .iter()
        .map(|r| (r.channel, ThrustCurve::of(&r.kind).command(each)))
        .collect()
}

/// What a fake daemon does.
#[derive(Clone)]
struct Plan {
    /// Channels it hosts and their commands; the others are sent as NaN.
    commands: Vec<(u32, f64)>,
    /// Hosts every channel: send with `link::motor_message`.
    all_channels: bool,
    handshake: bool,
    /// Stop answering once the IMU stamp reaches this [us].
    stop_at_us: Option<u64>,
    /// Inject a motor failure of this robot id at this stamp [us].
    inject: Option<(u32, u64)>,
    /// Ask for HIGHRES_IMU at this interval first.
    imu_interval_us: Option<u32>,
}

#[derive(Default, Debug)]
struct Log {
    acks: Vec<(u16, CommandResult)>,
    imu: u64,
    answered: u64,
    statustext: Vec<String>,
    armed_heartbeat: bool,
    offboard_heartbeat: bool,
    mocap: u64,
    /// The stamps of the PX4 face's ATTITUDE messages [ms].
    attitude_ms: Vec<u32>,
}

fn motor(plan: &Plan, time_us: u64) -> Vec<MavMessage> {
    if plan.all_channels {
        link::motor_message(
            MotorOutput::HilActuatorControls,
            PX4,
            true,
            &plan.commands,
            time_us,
        )
        .unwrap()
    } else {
        let mut controls = [f32::NAN; 16];
        for &(c, v) in &plan.commands {
            controls[c as usize] = v as f32;
        }
        vec![MavMessage::HIL_ACTUATOR_CONTROLS(
            mav::HIL_ACTUATOR_CONTROLS_DATA {
                time_usec: time_us,
                controls,
                ..Default::default()
            },
        )]
    }
}

async fn command(link: &Link, c: Command) {
    link.send(&link::encode::command_long(PX4, c).unwrap())
        .await
        .unwrap();
}

/// A daemon: listens on `udpin:127.0.0.1:port` as 1/191 and follows `plan`.
async fn daemon(port: u16, plan: Plan, log: Arc<Mutex<Log>>) {
    let link = Link::connect(&format!("udpin:127.0.0.1:{port}"), 1, 191)
        .await
        .unwrap();
    #[derive(PartialEq, Debug)]
    enum Stage {
        /// Probe arming and offboard before any stream.
        Probe,
        WaitProbeArm,
        WaitProbeMode,
        Streaming,
        WaitMode,
        WaitArm,
        Armed,
    }
    let mut stage = if plan.handshake {
        Stage::Probe
    } else {
        Stage::Armed
    };
    let mut injected = false;
    let mut answered_before_mode = 0;
    loop {
        let (header, msg) = link.recv().await.unwrap();
        if stage == Stage::Probe {
            // The link now knows where the shim is.
            if let Some(us) = plan.imu_interval_us {
                command(
                    &link,
                    Command::SetMessageInterval {
                        message_id: 105,
                        interval: MessageInterval::Micros(us),
                    },
                )
                .await;
            }
            command(&link, Command::Arm(true)).await;
            stage = Stage::WaitProbeArm;
        }
        match link::decode(&header, &msg) {
            Ok(Inbound::CommandAck(a)) if a.is_for(Endpoint::new(1, 191)) => {
                log.lock()
                    .unwrap()
                    .acks
                    .push((a.body.command, a.body.result));
                match (&stage, a.body.command) {
                    (Stage::WaitProbeArm, 400) => {
                        command(&link, Command::SetOffboard).await;
                        stage = Stage::WaitProbeMode;
                    }
                    (Stage::WaitProbeMode, 176) => stage = Stage::Streaming,
                    (Stage::WaitMode, 176) if a.body.result == CommandResult::Accepted => {
                        command(&link, Command::Arm(true)).await;
                        stage = Stage::WaitArm;
                    }
                    (Stage::WaitArm, 400) if a.body.result == CommandResult::Accepted => {
                        stage = Stage::Armed;
                    }
                    _ => {}
                }
            }
            Ok(Inbound::Imu(imu)) => {
                log.lock().unwrap().imu += 1;
                let streaming = matches!(
                    stage,
                    Stage::Streaming | Stage::WaitMode | Stage::WaitArm | Stage::Armed
                );
                let stopped = plan.stop_at_us.is_some_and(|s| imu.time_us >= s);
                if streaming && !stopped {
                    for m in motor(&plan, imu.time_us) {
                        link.send(&m).await.unwrap();
                    }
                    log.lock().unwrap().answered += 1;
                    if stage == Stage::Streaming {
                        answered_before_mode += 1;
                        if answered_before_mode == 10 {
                            command(&link, Command::SetOffboard).await;
                            stage = Stage::WaitMode;
                        }
                    }
                }
                if let Some((robot, at)) = plan.inject
                    && !injected
                    && imu.time_us >= at
                {
                    injected = true;
                    command(
                        &link,
                        Command::InjectFailure {
                            instance: robot,
                            off: true,
                        },
                    )
                    .await;
                }
            }
            Ok(Inbound::Heartbeat(hb)) if hb.system == 1 && hb.component == 1 => {
                let mut l = log.lock().unwrap();
                l.armed_heartbeat |= hb.armed;
                l.offboard_heartbeat |= hb.is_offboard();
            }
            Ok(Inbound::Pose(_)) => {
                assert_eq!((header.system_id, header.component_id), (200, 197));
                log.lock().unwrap().mocap += 1;
            }
            _ => {}
        }
        if let MavMessage::STATUSTEXT(s) = &msg {
            let text = s.text.to_str().unwrap_or("").to_string();
            log.lock().unwrap().statustext.push(text);
        }
        if let MavMessage::ATTITUDE(a) = &msg {
            log.lock().unwrap().attitude_ms.push(a.time_boot_ms);
        }
    }
}

/// A ground station that only learns where the shim's socket is and throws garbage at it.
async fn garbage(port: u16, sent: Arc<Mutex<u64>>) {
    let socket = tokio::net::UdpSocket::bind(("127.0.0.1", port))
        .await
        .unwrap();
    let mut peers = Vec::new();
    let mut buf = [0u8; 512];
    while peers.is_empty() {
        let (_, from) = socket.recv_from(&mut buf).await.unwrap();
        if !peers.contains(&from) {
            peers.push(from);
        }
    }
    let junk: Vec<Vec<u8>> = vec![
        vec![],
        vec![0xfd],
        vec![0xfd, 0xff, 0, 0, 0, 1, 1, 93, 0, 0],
        (0..=255u8).collect(),
        vec![0xfd; 300],
        vec![0xfe, 9, 0, 1, 1, 0, 1, 2, 3, 4],
        b"hello, not mavlink".to_vec(),
    ];
    loop {
        for peer in &peers {
            for j in &junk {
                let _ = socket.send_to(j, peer).await;
                *sent.lock().unwrap() += 1;
            }
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
}

fn options(scenario: PathBuf, ports: &[u16], out: &Path) -> SitlOptions {
    SitlOptions {
        mavlink: ports
            .iter()
            .map(|p| format!("udpout:127.0.0.1:{p}"))
            .collect(),
        gcs: Vec::new(),
        out: Some(out.to_path_buf()),
        // A coarser RK4 step than the paper's 10 us keeps the debug-build test quick.
        rk4_step: 1e-4,
        ..SitlOptions::new(scenario)
    }
}

fn plan_all(team: &Team) -> Plan {
    Plan {
        commands: hover(team),
        all_channels: true,
        handshake: true,
        stop_at_us: None,
        inject: None,
        imu_interval_us: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_flight_with_handshake_failure_injection_and_garbage() {
    let dir = temp_dir("lockstep");
    let scenario = short_scenario(&dir, 2.0);
    let team = rectangle();
    let failed_robot = team.robots[2].id;
    let failed_index = 2;
    let (daemon_port, gcs_port) = (free_port(), free_port());
    let log = Arc::new(Mutex::new(Log::default()));
    let plan = Plan {
        inject: Some((failed_robot, 1_500_000)),
        ..plan_all(&team)
    };
    let d = tokio::spawn(daemon(daemon_port, plan, log.clone()));
    let junk_sent = Arc::new(Mutex::new(0));
    let g = tokio::spawn(garbage(gcs_port, junk_sent.clone()));
    let out = dir.join("out");
    let opts = SitlOptions {
        gcs: vec![format!("udpout:127.0.0.1:{gcs_port}")],
        ..options(scenario, &[daemon_port], &out)
    };
    let started = Instant::now();
    let run = tokio::time::timeout(
        Duration::from_secs(60),
        sitl::run_full(opts, std::future::pending()),
    )
    .await
    .expect("the shim finishes")
    .expect("the shim runs");
    let wall = started.elapsed();
    d.abort();
    g.abort();
    let log = log.lock().unwrap();
    eprintln!("report: {:#?}", run.report);

    // Handshake: arming in HOLD is accepted at once (the plant stays frozen), OFFBOARD is
    // refused before a stream is live (PX4's TEMPORARILY_REJECTED) and accepted after.
    let acks = &log.acks;
    assert_eq!(acks[0], (400, CommandResult::Accepted), "{acks:?}");
    assert_eq!(
        acks[1],
        (176, CommandResult::TemporarilyRejected),
        "{acks:?}"
    );
    assert_eq!(acks[2], (176, CommandResult::Accepted), "{acks:?}");
    assert_eq!(acks[3], (400, CommandResult::Accepted), "{acks:?}");
    assert_eq!(acks[4], (420, CommandResult::Accepted), "{acks:?}");
    assert!(log.armed_heartbeat && log.offboard_heartbeat);
    assert!(log.mocap > 0, "ODOMETRY from the mocap bridge");
    assert!(*junk_sent.lock().unwrap() > 0, "garbage was sent");

    // Lockstep: every step answered, much faster than real time.
    let r = &run.report;
    assert_eq!(r.missed_steps, 0);
    assert_eq!(r.stream_losses, 0);
    assert!(r.steps > 300, "steps {}", r.steps);
    assert!(
        r.flight_wall_time_s < 0.5 * r.flight_sim_time_s,
        "lockstep {} s wall for {} s simulated",
        r.flight_wall_time_s,
        r.flight_sim_time_s
    );
    assert!(wall < Duration::from_secs(30));
    // The PX4 face's telemetry runs on simulated time in lockstep: ATTITUDE at its 20 Hz,
    // every 50 ms of flight (on the wall clock it would be 50 ms of wall time apart, many
    // steps of lockstep).
    let in_flight: Vec<u32> = log
        .attitude_ms
        .iter()
        .copied()
        .filter(|&ms| ms > 0)
        .collect();
    assert!(in_flight.len() >= 20, "ATTITUDE stamps {in_flight:?}");
    assert!(
        in_flight.windows(2).all(|w| w[1] - w[0] == 50),
        "ATTITUDE stamps {in_flight:?}"
    );
    assert_eq!(r.commands.accepted, 4);
    assert_eq!(r.commands.denied, 1);
    assert!(r.motor_messages.applied >= r.steps);
    assert_eq!(r.injected_failures.len(), 1);
    assert_eq!(r.injected_failures[0].robot, failed_robot);

    // The recorded thrusts: hover, then 0 for the failed robot.
    let t_fail = r.injected_failures[0].time_s;
    assert!((1.5..1.52).contains(&t_fail), "t_fail {t_fail}");
    let curve = ThrustCurve::of(&team.robots[failed_index].kind);
    let hover_cmd = hover(&team)[failed_index].1;
    for s in &run.samples {
        let u = s.thrust[failed_index];
        if s.t < t_fail - 1e-9 {
            assert!(
                (u - curve.thrust(hover_cmd)).abs() < 1e-3,
                "t {} u {u}",
                s.t
            );
        } else if s.t > t_fail + 1e-9 {
            assert_eq!(u, 0.0, "t {}", s.t);
        }
        for (j, &other) in s.thrust.iter().enumerate() {
            if j != failed_index {
                assert!(other > 0.0);
            }
        }
    }
    assert!(run.samples.iter().any(|s| s.t > t_fail + 1e-9));

    // The files.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for field in [
        "scenario",
        "team",
        "controller",
        "duration_s",
        "survived",
        "crash_time_s",
        "final_position_error_m",
        "peak_thrust_ratio",
    ] {
        assert!(summary.get(field).is_some(), "summary.json lacks {field}");
    }
    assert_eq!(summary["scenario"], "rectangle_step_z");
    assert_eq!(summary["survived"], serde_json::json!(run.summary.survived));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sitl_report.json")).unwrap())
            .unwrap();
    assert_eq!(report["missed_steps"], 0);
    assert!(report["motor_messages"]["received"].as_u64().unwrap() > 0);
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), run.samples.len() + 1);
    assert!(csv.starts_with("t,x,y,z"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_daemons_each_fly_half_the_team_in_lockstep() {
    let dir = temp_dir("two");
    let scenario = short_scenario(&dir, 0.5);
    let team = rectangle();
    let cmds = hover(&team);
    let (a_port, b_port) = (free_port(), free_port());
    let low: Vec<(u32, f64)> = cmds.iter().copied().filter(|(c, _)| *c < 4).collect();
    // The second daemon commands 1 % more, so the merge is visible.
    let high: Vec<(u32, f64)> = cmds
        .iter()
        .copied()
        .filter(|(c, _)| *c >= 4)
        .map(|(c, v)| (c, v * 1.01))
        .collect();
    let a_log = Arc::new(Mutex::new(Log::default()));
    let b_log = Arc::new(Mutex::new(Log::default()));
    let a = tokio::spawn(daemon(
        a_port,
        Plan {
            commands: low,
            all_channels: false,
            ..plan_all(&team)
        },
        a_log.clone(),
    ));
    let b = tokio::spawn(daemon(
        b_port,
        Plan {
            commands: high.clone(),
            all_channels: false,
            handshake: false,
            ..plan_all(&team)
        },
        b_log.clone(),
    ));
    let opts = options(scenario, &[a_port, b_port], &dir);
    let run = tokio::time::timeout(
        Duration::from_secs(60),
        sitl::run_full(opts, std::future::pending()),
    )
    .await
    .unwrap()
    .unwrap();
    a.abort();
    b.abort();
    assert_eq!(run.report.missed_steps, 0, "{:#?}", run.report);
    assert_eq!(run.report.steps, 101);
    assert!(b_log.lock().unwrap().answered >= 101);
    for s in &run.samples {
        for (j, r) in team.robots.iter().enumerate() {
            let curve = ThrustCurve::of(&r.kind);
            let want = match high.iter().find(|(c, _)| *c == r.channel) {
                Some(&(_, v)) => curve.thrust(v),
                None => curve.thrust(cmds[j].1),
            };
            assert!(
                (s.thrust[j] - want).abs() < 1e-4,
                "t {} robot {}",
                s.t,
                r.id
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_loss_disarms_and_the_team_falls() {
    let dir = temp_dir("loss");
    let scenario = short_scenario(&dir, 5.0);
    let team = rectangle();
    let port = free_port();
    let log = Arc::new(Mutex::new(Log::default()));
    let plan = Plan {
        stop_at_us: Some(250_000),
        ..plan_all(&team)
    };
    let d = tokio::spawn(daemon(port, plan, log.clone()));
    let opts = options(scenario, &[port], &dir);
    let run = tokio::time::timeout(
        Duration::from_secs(60),
        sitl::run_full(opts, std::future::pending()),
    )
    .await
    .unwrap()
    .unwrap();
    // The fake daemon receives asynchronously: give the shim's last STATUSTEXT time to
    // arrive before stopping it.
    for _ in 0..100 {
        if log
            .lock()
            .unwrap()
            .statustext
            .iter()
            .any(|t| t.contains("stream lost"))
        {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    d.abort();
    let r = &run.report;
    assert_eq!(r.stream_losses, 1, "{r:#?}");
    assert_eq!(r.missed_steps, 1);
    assert!(
        !run.summary.survived,
        "no thrust after the loss: the team falls"
    );
    assert!(r.disarmed_at_s.unwrap() >= 0.25);
    let log = log.lock().unwrap();
    assert!(
        log.statustext.iter().any(|t| t.contains("stream lost")),
        "{:?}",
        log.statustext
    );
    let after: Vec<_> = run
        .samples
        .iter()
        .filter(|s| s.t > r.disarmed_at_s.unwrap() + 1e-9)
        .collect();
    assert!(!after.is_empty());
    assert!(after.iter().all(|s| s.thrust.iter().all(|&u| u == 0.0)));
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_follows_the_wall_clock_and_honours_stream_intervals() {
    let dir = temp_dir("realtime");
    let scenario = short_scenario(&dir, 0.4);
    let team = rectangle();
    let port = free_port();
    let log = Arc::new(Mutex::new(Log::default()));
    let plan = Plan {
        imu_interval_us: Some(5000),
        ..plan_all(&team)
    };
    let d = tokio::spawn(daemon(port, plan, log.clone()));
    let opts = SitlOptions {
        mode: Mode::Realtime,
        ..options(scenario, &[port], &dir)
    };
    let run = tokio::time::timeout(
        Duration::from_secs(60),
        sitl::run_full(opts, std::future::pending()),
    )
    .await
    .unwrap()
    .unwrap();
    d.abort();
    let r = &run.report;
    assert_eq!(r.mode, Mode::Realtime);
    assert_eq!(r.steps, 81);
    assert!(
        r.flight_wall_time_s >= 0.38,
        "realtime: {} s wall",
        r.flight_wall_time_s
    );
    let log = log.lock().unwrap();
    assert_eq!(
        log.acks[0],
        (511, CommandResult::Accepted),
        "{:?}",
        log.acks
    );
    // 200 Hz asked for: far more HIGHRES_IMU than the 50 Hz default would give.
    assert!(log.imu > 60, "imu {}", log.imu);
    assert!(run.summary.survived);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_ends_a_run_that_never_arms() {
    let dir = temp_dir("shutdown");
    let scenario = short_scenario(&dir, 1.0);
    let port = free_port();
    let opts = options(scenario, &[port], &dir);
    let run = tokio::time::timeout(
        Duration::from_secs(10),
        sitl::run_full(opts, tokio::time::sleep(Duration::from_millis(200))),
    )
    .await
    .unwrap()
    .unwrap();
    assert!(run.report.interrupted);
    assert_eq!(run.report.steps, 0);
    assert!(dir.join("summary.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
