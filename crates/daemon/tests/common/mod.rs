//! A fake PX4 + mocap bridge + ground station over real UDP on 127.0.0.1, written with
//! `link::Link` and `link::encode` only. The vehicle runs in lockstep as the SITL shim does
//! (docs/sitl.md): frozen at t = 0 (republished every 20 ms) until armed in offboard, then
//! one 5 ms step at a time starting with t = 0 again (no sooner than 20 ms after the last
//! republication), each waiting for a motor message stamped with that step's time and
//! received after the step was published. The plant does not
//! move: it is a level hover at 2 m, so the daemon's commands must be hover commands.

#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use daemon::{Clock, FlyOptions, HandshakeOptions, StopRequest};
use link::encode::{self, VehicleType};
use link::mav::MavMessage;
use link::*;
use nalgebra::{UnitQuaternion, Vector3};
use tokio::sync::{mpsc, watch};

pub const STEP_US: u64 = 5_000;
pub const WAIT: Duration = Duration::from_secs(10);

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Three distinct free UDP ports (the sockets are held until all three are chosen, so the
/// kernel cannot hand out the same port twice).
pub fn free_ports() -> [u16; 3] {
    let socks: Vec<std::net::UdpSocket> = (0..3)
        .map(|_| std::net::UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    std::array::from_fn(|k| socks[k].local_addr().unwrap().port())
}

/// One motor message as the fake PX4 received it, raw (NaN stays NaN).
#[derive(Debug, Clone)]
pub struct Motor {
    pub time_us: u64,
    /// HIL: 0; actuator control target: the group.
    pub group: u8,
    pub controls: Vec<f32>,
    pub armed: Option<bool>,
}

#[derive(Debug, Default)]
pub struct Seen {
    pub armed: bool,
    pub offboard: bool,
    pub last_motor_at: Option<Instant>,
    pub motors: Vec<Motor>,
    pub set_mode: u32,
    pub arm: u32,
    pub disarm: u32,
    pub intervals: Vec<u32>,
    pub statustext: Vec<String>,
    /// Lockstep steps not answered within 2 s.
    pub missed: u64,
}

pub struct Vehicle {
    pub seen: Arc<Mutex<Seen>>,
    /// Steps flown (after arming).
    pub steps: watch::Receiver<u64>,
    pub heartbeat: Arc<std::sync::atomic::AtomicBool>,
    /// While cleared, PX4 sends none of its streams (attitude, IMU) either: silent.
    pub px4_streams: Arc<std::sync::atomic::AtomicBool>,
    /// While set, the mocap bridge sends an ODOMETRY with a NaN position before each good
    /// one (a bridge emitting corrupt frames between good ones).
    pub corrupt_mocap: Arc<std::sync::atomic::AtomicBool>,
    /// While set, the mocap bridge sends nothing (a pose stream gap).
    pub mocap_paused: Arc<std::sync::atomic::AtomicBool>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Drop for Vehicle {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

impl Vehicle {
    pub fn seen(&self) -> std::sync::MutexGuard<'_, Seen> {
        self.seen.lock().unwrap()
    }

    pub fn last_motor(&self, group: u8) -> Option<Motor> {
        self.seen()
            .motors
            .iter()
            .rev()
            .find(|m| m.group == group)
            .cloned()
    }

    /// Wait until `steps` lockstep steps have been flown.
    pub async fn wait_steps(&mut self, steps: u64) {
        tokio::time::timeout(WAIT, self.steps.wait_for(|&s| s >= steps))
            .await
            .expect("steps flown in time")
            .unwrap();
    }

    pub async fn wait_for(&self, what: &str, f: impl Fn(&Seen) -> bool) {
        let t0 = Instant::now();
        while !f(&self.seen()) {
            if t0.elapsed() > WAIT {
                let s = self.seen();
                panic!(
                    "timed out waiting for {what}: {} motor messages, set_mode {}, arm {}, intervals {:?}, statustext {:?}",
                    s.motors.len(),
                    s.set_mode,
                    s.arm,
                    s.intervals,
                    s.statustext
                );
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
}

fn state(t_us: u64) -> (PoseSample, AttitudeSample, ImuSample) {
    let q = UnitQuaternion::identity();
    (
        PoseSample {
            time_us: t_us,
            position: Vector3::new(0.0, 0.0, 2.0),
            velocity: Some(Vector3::zeros()),
            attitude: q,
            body_rates: None,
        },
        AttitudeSample {
            time_us: t_us,
            attitude: q,
            body_rates: Vector3::zeros(),
        },
        ImuSample {
            time_us: t_us,
            specific_force_body: Vector3::new(0.0, 0.0, 9.81),
            gyro_body: Vector3::zeros(),
        },
    )
}

async fn publish(px4: &Link, mocap: &Link, t_us: u64, faults: &MocapFaults) {
    let (pose, att, imu) = state(t_us);
    let on = |f: &std::sync::atomic::AtomicBool| f.load(std::sync::atomic::Ordering::Relaxed);
    if !on(&faults.paused) {
        if on(&faults.corrupt) {
            let mut bad = pose;
            bad.position.x = f64::NAN;
            let _ = mocap.send(&encode::odometry(&bad)).await;
        }
        let _ = mocap.send(&encode::odometry(&pose)).await;
    }
    if !on(&faults.px4_streams) {
        return;
    }
    let _ = px4.send(&encode::attitude_quaternion(&att)).await;
    // HIGHRES_IMU last: the step's marker.
    let _ = px4.send(&encode::highres_imu(&imu)).await;
}

/// The mocap bridge's switches ([`Vehicle::corrupt_mocap`], [`Vehicle::mocap_paused`])
/// and PX4's ([`Vehicle::px4_streams`]).
struct MocapFaults {
    corrupt: Arc<std::sync::atomic::AtomicBool>,
    paused: Arc<std::sync::atomic::AtomicBool>,
    px4_streams: Arc<std::sync::atomic::AtomicBool>,
}

/// Start the fake vehicle talking to the daemon's PX4 port and mocap port. `motor_group`
/// is the group whose stamp marks a step as answered (0 for HIL).
pub async fn vehicle(
    px4_port: u16,
    mocap_port: u16,
    output: MotorOutput,
    motor_group: u8,
) -> Vehicle {
    vehicle_with(px4_port, mocap_port, output, motor_group, false).await
}

/// `realtime`: publish every 5 ms of wall time, stamped with wall time, never wait for the
/// daemon (`sitl --realtime`); a step counts when a motor message arrives while armed.
pub async fn vehicle_with(
    px4_port: u16,
    mocap_port: u16,
    output: MotorOutput,
    motor_group: u8,
    realtime: bool,
) -> Vehicle {
    let px4 = Arc::new(
        Link::connect(&format!("udpout:127.0.0.1:{px4_port}"), 1, 1)
            .await
            .unwrap(),
    );
    // Lockstep: the mocap pose shares the PX4 address, as in the shim, so it reaches the
    // daemon in order with the step's HIGHRES_IMU marker (through a separate link the
    // daemon's receive tasks may take it after the tick, and the pose would look one
    // sim-time gap older). Realtime: its own link, as a mocap bridge on a second port.
    let mocap_to = if realtime { mocap_port } else { px4_port };
    let mocap = Arc::new(
        Link::connect(&format!("udpout:127.0.0.1:{mocap_to}"), 200, 197)
            .await
            .unwrap(),
    );
    let seen = Arc::new(Mutex::new(Seen::default()));
    let (stamp_tx, stamp_rx) = watch::channel((0u64, u64::MAX));
    let (steps_tx, steps_rx) = watch::channel(0u64);
    let heartbeat = Arc::new(std::sync::atomic::AtomicBool::new(true));
    let px4_streams = Arc::new(std::sync::atomic::AtomicBool::new(true));
    let corrupt_mocap = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mocap_paused = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut tasks = Vec::new();

    // Heartbeat, 10 Hz (PX4 sends 1 Hz; faster keeps the tests short).
    {
        let (px4, seen, on) = (px4.clone(), seen.clone(), heartbeat.clone());
        tasks.push(tokio::spawn(async move {
            loop {
                if on.load(std::sync::atomic::Ordering::Relaxed) {
                    let (armed, offboard) = {
                        let s = seen.lock().unwrap();
                        (s.armed, s.offboard)
                    };
                    let mode = if offboard { PX4_MAIN_MODE_OFFBOARD } else { 1 };
                    let _ = px4
                        .send(&encode::heartbeat_px4(VehicleType::Generic, armed, mode))
                        .await;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }));
    }

    // Serializes "change the armed flag + ACK" against "read the flag + publish", as a
    // single-threaded shim would: no frozen republication follows an ARM ACK.
    let order = Arc::new(tokio::sync::Mutex::new(()));

    // Receive: commands (ACK as PX4 would), motor messages, STATUSTEXT. A udpin peer
    // answers whichever socket sent to it last, so both sockets listen (as in the shim).
    let stamp_tx = Arc::new(stamp_tx);
    for rx_link in [px4.clone(), mocap.clone()] {
        let (px4, seen, order) = (px4.clone(), seen.clone(), order.clone());
        let stamp_tx = stamp_tx.clone();
        tasks.push(tokio::spawn(async move {
            loop {
                let Ok((h, msg)) = rx_link.recv().await else {
                    continue;
                };
                let from = Endpoint::new(h.system_id, h.component_id);
                let now = Instant::now();
                match &msg {
                    MavMessage::HIL_ACTUATOR_CONTROLS(d) => {
                        let mut s = seen.lock().unwrap();
                        s.last_motor_at = Some(now);
                        s.motors.push(Motor {
                            time_us: d.time_usec,
                            group: 0,
                            controls: d.controls.to_vec(),
                            armed: link::motor::hil_armed(&msg),
                        });
                        if motor_group == 0 && output == MotorOutput::HilActuatorControls {
                            stamp_tx.send_modify(|(n, t)| {
                                *n += 1;
                                *t = d.time_usec;
                            });
                        }
                    }
                    MavMessage::SET_ACTUATOR_CONTROL_TARGET(d) => {
                        let mut s = seen.lock().unwrap();
                        s.last_motor_at = Some(now);
                        s.motors.push(Motor {
                            time_us: d.time_usec,
                            group: d.group_mlx,
                            controls: d.controls.to_vec(),
                            armed: None,
                        });
                        if d.group_mlx == motor_group {
                            stamp_tx.send_modify(|(n, t)| {
                                *n += 1;
                                *t = d.time_usec;
                            });
                        }
                    }
                    MavMessage::STATUSTEXT(d) => {
                        seen.lock()
                            .unwrap()
                            .statustext
                            .push(d.text.to_str().unwrap_or("").to_owned());
                    }
                    _ => {}
                }
                let Ok(Inbound::Command(c)) = decode(&h, &msg) else {
                    continue;
                };
                if !c.is_for(Endpoint::new(1, 1)) {
                    continue;
                }
                let _order = order.lock().await;
                let result = {
                    let mut s = seen.lock().unwrap();
                    let live = s
                        .last_motor_at
                        .is_some_and(|t| now.duration_since(t) < Duration::from_millis(500));
                    match c.body {
                        Command::SetOffboard => {
                            s.set_mode += 1;
                            if live {
                                s.offboard = true;
                                CommandResult::Accepted
                            } else {
                                CommandResult::Denied
                            }
                        }
                        Command::Arm(true) => {
                            s.arm += 1;
                            if live && s.offboard {
                                s.armed = true;
                                CommandResult::Accepted
                            } else {
                                CommandResult::Denied
                            }
                        }
                        Command::Arm(false) | Command::ForceDisarm => {
                            s.disarm += 1;
                            s.armed = false;
                            CommandResult::Accepted
                        }
                        Command::SetMessageInterval { message_id, .. } => {
                            s.intervals.push(message_id);
                            CommandResult::Accepted
                        }
                        _ => CommandResult::Unsupported,
                    }
                };
                let ack = encode::command_ack(from, c.body.id(), result).unwrap();
                let _ = px4.send(&ack).await;
            }
        }));
    }

    // Lockstep publisher.
    {
        let (px4, mocap, seen) = (px4.clone(), mocap.clone(), seen.clone());
        let faults = MocapFaults {
            corrupt: corrupt_mocap.clone(),
            paused: mocap_paused.clone(),
            px4_streams: px4_streams.clone(),
        };
        let mut stamps = stamp_rx;
        let order = order.clone();
        tasks.push(tokio::spawn(async move {
            let mut t = 0u64;
            let mut steps = 0u64;
            if realtime {
                let t0 = Instant::now();
                let mut ticker = tokio::time::interval(Duration::from_millis(5));
                loop {
                    ticker.tick().await;
                    let now_us = t0.elapsed().as_micros() as u64;
                    publish(&px4, &mocap, now_us, &faults).await;
                    let s = seen.lock().unwrap();
                    if s.armed {
                        let flown =
                            s.motors.iter().filter(|m| m.armed != Some(false)).count() as u64;
                        let _ = steps_tx.send(flown);
                    }
                }
            }
            loop {
                {
                    let _order = order.lock().await;
                    let armed = seen.lock().unwrap().armed;
                    if !armed {
                        publish(&px4, &mocap, t, &faults).await;
                        drop(_order);
                        tokio::time::sleep(Duration::from_millis(20)).await;
                        continue;
                    }
                }
                if steps == 0 {
                    // First step: t = 0 again, 20 ms after the last republication.
                    tokio::time::sleep(Duration::from_millis(20)).await;
                } else {
                    t += STEP_US;
                }
                let seq = stamps.borrow().0;
                publish(&px4, &mocap, t, &faults).await;
                let answered = tokio::time::timeout(
                    Duration::from_secs(2),
                    stamps.wait_for(|&(n, s)| n > seq && s == t),
                )
                .await
                .is_ok();
                if !answered {
                    seen.lock().unwrap().missed += 1;
                }
                if answered {
                    steps += 1;
                    let _ = steps_tx.send(steps);
                }
            }
        }));
    }

    Vehicle {
        seen,
        steps: steps_rx,
        heartbeat,
        px4_streams,
        corrupt_mocap,
        mocap_paused,
        tasks,
    }
}

/// A ground station on its own daemon port.
pub struct Gcs {
    link: Arc<Link>,
    rx: mpsc::UnboundedReceiver<(Endpoint, Inbound)>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Gcs {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl Gcs {
    pub async fn connect(port: u16) -> Self {
        Self::connect_with(port, 255, None).await
    }

    /// A ground station with system id `system`, signing (and requiring signed answers)
    /// when given a config.
    pub async fn connect_with(port: u16, system: u8, signing: Option<SigningConfig>) -> Self {
        let link = Arc::new(
            Link::connect_with(&format!("udpout:127.0.0.1:{port}"), system, 190, signing)
                .await
                .unwrap(),
        );
        let (tx, rx) = mpsc::unbounded_channel();
        let l = link.clone();
        let task = tokio::spawn(async move {
            loop {
                let Ok((h, m)) = l.recv().await else { continue };
                if let Ok(i) = decode(&h, &m) {
                    let _ = tx.send((Endpoint::new(h.system_id, h.component_id), i));
                }
            }
        });
        // Say hello so the daemon's udpin link knows where we are.
        link.send(&encode::heartbeat_onboard()).await.unwrap();
        Self { link, rx, task }
    }

    /// One ground-station HEARTBEAT (MAV_TYPE_GCS), as QGroundControl sends at 1 Hz.
    pub async fn heartbeat(&self) {
        self.link.send(&encode::heartbeat_gcs()).await.unwrap();
    }

    /// Send any message on the ground station's link.
    pub async fn send(&self, msg: &MavMessage) {
        self.link.send(msg).await.unwrap();
    }

    /// Until the daemon answers: a harmless command (SET_MESSAGE_INTERVAL, which the daemon
    /// answers UNSUPPORTED) every 100 ms, so its udpin link knows where we are.
    pub async fn wait_daemon(&mut self) {
        let cmd = Command::SetMessageInterval {
            message_id: 0,
            interval: MessageInterval::Default,
        };
        let t0 = Instant::now();
        while self
            .command(cmd, Duration::from_millis(100))
            .await
            .is_none()
        {
            assert!(t0.elapsed() < WAIT, "daemon did not answer");
        }
    }

    /// ARM the daemon; it must answer ACCEPTED (the offboard handshake done) within 10 s.
    pub async fn arm(&mut self) {
        assert_eq!(
            self.arm_result().await,
            Some(CommandResult::Accepted),
            "ARM"
        );
    }

    /// ARM, again every 100 ms while the daemon does not answer (it is still starting)
    /// or answers FAILED (it has not heard PX4 or the mocap yet: an idle daemon sends PX4
    /// nothing that would show it ready), for up to 10 s; the final answer (IN_PROGRESS is
    /// waited through).
    pub async fn arm_result(&mut self) -> Option<CommandResult> {
        let arm = Command::Arm(true);
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let mut ack = self.command(arm, Duration::from_secs(2)).await;
            while ack == Some(CommandResult::InProgress) {
                ack = self.next_ack(arm, Duration::from_secs(10)).await;
            }
            match ack {
                None | Some(CommandResult::Failed) if Instant::now() < deadline => {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                other => return other,
            }
        }
    }

    /// Send a command to the daemon (1/191) and wait up to `wait` for its ACK.
    pub async fn command(&mut self, cmd: Command, wait: Duration) -> Option<CommandResult> {
        while self.rx.try_recv().is_ok() {}
        let msg = encode::command_long(Endpoint::new(1, 191), cmd).unwrap();
        self.link.send(&msg).await.unwrap();
        self.next_ack(cmd, wait).await
    }

    /// The daemon's next ACK of `cmd` within `wait`.
    async fn next_ack(&mut self, cmd: Command, wait: Duration) -> Option<CommandResult> {
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some((from, Inbound::CommandAck(a))))
                    if from == Endpoint::new(1, 191) && a.body.command == cmd.id() =>
                {
                    return Some(a.body.result);
                }
                Ok(Some(_)) => continue,
                _ => return None,
            }
        }
    }
}

/// `daemon::fly` running in this test's runtime.
pub struct Daemon {
    stop: tokio::sync::mpsc::UnboundedSender<StopRequest>,
    task: tokio::task::JoinHandle<Result<daemon::FlightReport, daemon::Error>>,
}

impl Daemon {
    /// Ask the daemon to stop at once (as a second SIGINT would) and take its report.
    pub async fn stop(self) -> daemon::FlightReport {
        self.request(StopRequest::Now);
        self.report().await
    }

    /// Send a stop request (as SIGTERM / SIGINT do).
    pub fn request(&self, r: StopRequest) {
        self.stop
            .send(r)
            .expect("the daemon listens for stop requests");
    }

    /// Wait until the daemon has stopped and take its report.
    pub async fn report(self) -> daemon::FlightReport {
        tokio::time::timeout(WAIT, self.task)
            .await
            .expect("the daemon stops")
            .expect("the daemon task did not panic")
            .expect("the daemon's report")
    }

    /// What `fly` returns without being asked to stop (a refused start).
    pub async fn outcome(self) -> Result<daemon::FlightReport, daemon::Error> {
        let _keep_running = self.stop;
        tokio::time::timeout(WAIT, self.task)
            .await
            .expect("the daemon ends by itself")
            .expect("the daemon task did not panic")
    }
}

/// Run the daemon with `opts`.
pub fn start(opts: FlyOptions) -> Daemon {
    let (stop, stops) = tokio::sync::mpsc::unbounded_channel();
    let task = tokio::spawn(daemon::fly(opts, stops));
    Daemon { stop, task }
}

/// The test signing key.
pub fn test_key() -> [u8; 32] {
    std::array::from_fn(|i| (i as u8).wrapping_mul(37).wrapping_add(11))
}

/// `test_key()` as a key file (64 hex characters, owner-only permissions) in a fresh
/// temporary directory named after `tag`.
pub fn write_key_file(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("daemon-key-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("signing.key");
    let hex: String = test_key().iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(&path, hex + "\n").unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    path
}

/// Daemon options for the tests: lockstep, three links (PX4, GCS, mocap), fast handshake.
pub fn options(ports: [u16; 3], output: MotorOutput, robots: Option<Vec<u32>>) -> FlyOptions {
    let mut o = FlyOptions::new(
        root().join("config/l_shape.toml"),
        root().join("config/l_shape.gains.toml"),
    );
    o.mavlink = ports
        .iter()
        .map(|p| format!("udpin:127.0.0.1:{p}"))
        .collect();
    o.clock = Clock::Link;
    o.output = output;
    o.robots = robots;
    o.handshake = HandshakeOptions {
        warmup: Duration::from_millis(200),
        step_timeout: Duration::from_millis(500),
        attempts: 3,
    };
    o
}

/// The normalized hover command of every robot of the team, by channel.
pub fn hover_commands() -> Vec<(u32, u32, f64)> {
    let team = team::Team::load(root().join("config/l_shape.toml"))
        .unwrap()
        .team;
    let u0 = team.initial_u0();
    team.robots
        .iter()
        .map(|r| {
            (
                r.id,
                r.channel,
                team::thrust::ThrustCurve::of(&r.kind).command(u0),
            )
        })
        .collect()
}
