//! The MAVLink attacks of issue #22 against real processes on 127.0.0.1: the SITL shim
//! (the L-shape hovering at 2 m), `scratchteam fly`, this test as the ground station, and
//! the attacker a separate UDP socket (docs/security.md). Each flight fell on the floor,
//! or lost its operator, before the fixes; here the team hovers on.
//!
//! * A signed set-up with default flags: a 20 Hz forged "disarmed" heartbeat burst, a pose
//!   with its own huge rates, a pose stamped 1.5 s in the past, a 30 rad/s IMU sample are
//!   all unsigned and refused (the secure default).
//! * Without a key, where every such frame is believed as far as the gates let it: the
//!   burst is not confirmation (PX4's own "armed" heartbeats void it), the attitude gate
//!   takes the gyro's rate only, a pose from the past is no restart, the IMU is gated.
//! * A 150 000/s garbage flood on the PX4 port (real time), and 3 s without PX4's
//!   heartbeat while its streams run: PX4 stays alive by its streams.
//! * Without a key: ground-station and undecodable frames on the PX4 port do not move the
//!   motor stream's peer; a forged PX4 heartbeat and pose before PX4 starts do not lock
//!   PX4 and the mocap out; a `status` listener on the operator's port does not take the
//!   operator's replies and raises no "peer moved" alert.

mod common;

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{Killed, command_until, free_port, spawn};
use link::encode::{self, VehicleType};
use link::mav::{self, MavHeader, MavMessage};
use link::{ImuSample, Inbound, Link, PoseSample, SigningConfig, frame_bytes};
use nalgebra::{UnitQuaternion, Vector3};
use tokio::net::UdpSocket;

fn header(system_id: u8, component_id: u8) -> MavHeader {
    MavHeader {
        system_id,
        component_id,
        sequence: 0,
    }
}

/// How the shim and the daemon keep time.
#[derive(Clone, Copy, PartialEq)]
enum Timing {
    Lockstep,
    RealTime,
}

/// What the test's ground-station side has seen.
#[derive(Default)]
struct Seen {
    /// Every STATUSTEXT of the daemon.
    texts: Vec<String>,
    /// The daemon's telemetry (NAMED_VALUE_FLOAT) frames.
    telemetry: u64,
    /// The daemon's last heartbeat said armed.
    armed: bool,
}

/// The shim and a daemon flying the hovering L-shape.
struct Flight {
    procs: Killed,
    out: PathBuf,
    key: Option<PathBuf>,
    /// The daemon's PX4 port and ground-station port.
    px4: u16,
    gcs: u16,
    shim_gcs: u16,
    timing: Timing,
    daemon: Arc<Link>,
    seen: Arc<Mutex<Seen>>,
    /// The shim's sim time [us] and the team's height [mm] from its stream.
    sim_us: Arc<AtomicU64>,
    height_mm: Arc<AtomicU64>,
}

fn write_key(out: &std::path::Path) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = out.join("signing.key");
    let hex: String = (0..32u8)
        .map(|i| format!("{:02x}", i.wrapping_mul(37).wrapping_add(11)))
        .collect();
    std::fs::write(&path, hex + "\n").unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

impl Flight {
    /// The daemon (with `daemon_args`) and, unless `shim_later`, the shim; signed with one
    /// key when `signed`.
    async fn start(name: &str, signed: bool, timing: Timing, daemon_args: &[&str]) -> Flight {
        let mut f = Flight::daemon_only(name, signed, timing, daemon_args).await;
        f.start_shim();
        f
    }

    async fn daemon_only(name: &str, signed: bool, timing: Timing, daemon_args: &[&str]) -> Flight {
        let out = common::out_dir(&format!("hostile-{name}"));
        let key = signed.then(|| write_key(&out));
        let (px4, gcs, shim_gcs) = (free_port(), free_port(), free_port());
        let s = |v: &str| v.to_string();
        let clock = if timing == Timing::Lockstep {
            "link"
        } else {
            "monotonic"
        };
        let mut args = common::l_shape_fly_args(px4, gcs, clock);
        if let Some(k) = &key {
            args.extend([s("--signing-key"), k.display().to_string()]);
        }
        args.extend(daemon_args.iter().map(|a| s(a)));
        let daemon = spawn(&args, &out, "daemon");
        std::thread::sleep(Duration::from_millis(300));
        let signing = |id| {
            key.as_ref()
                .map(|k: &PathBuf| SigningConfig::from_key_file(k, id).unwrap())
        };
        let (gcs_signing, shim_signing) = (signing(1), signing(2));
        let daemon_link =
            Link::connect_with(&format!("udpout:127.0.0.1:{gcs}"), 255, 190, gcs_signing)
                .await
                .unwrap();
        let f = Flight {
            procs: Killed(vec![daemon]),
            out,
            px4,
            gcs,
            shim_gcs,
            timing,
            daemon: Arc::new(daemon_link),
            seen: Arc::new(Mutex::new(Seen::default())),
            sim_us: Arc::new(AtomicU64::new(0)),
            height_mm: Arc::new(AtomicU64::new(0)),
            key,
        };
        let shim = Link::connect_with(
            &format!("udpin:127.0.0.1:{}", f.shim_gcs),
            255,
            190,
            shim_signing,
        )
        .await
        .unwrap();
        let (sim, height) = (f.sim_us.clone(), f.height_mm.clone());
        tokio::spawn(async move {
            while let Ok((h, m)) = shim.recv().await {
                match link::decode::decode(&h, &m) {
                    Ok(Inbound::Imu(i)) => sim.store(i.time_us, Ordering::Relaxed),
                    Ok(Inbound::LocalPosition(p)) => {
                        let mm = (p.position.z.max(0.0) * 1000.0) as u64;
                        height.store(mm, Ordering::Relaxed);
                    }
                    _ => {}
                }
            }
        });
        f
    }

    fn start_shim(&mut self) {
        self.start_shim_with(&[]);
    }

    /// The shim, with `extra` arguments (e.g. `--faults FILE`).
    fn start_shim_with(&mut self, extra: &[String]) {
        let s = |v: &str| v.to_string();
        let mut args = vec![
            s("sitl"),
            s("--scenario"),
            s("sitl/scenarios/l_shape_hover_10min.toml"),
            s(if self.timing == Timing::Lockstep {
                "--lockstep"
            } else {
                "--realtime"
            }),
            s("--out"),
            self.out.join("sitl").display().to_string(),
            s("--mavlink"),
            format!("udpout:127.0.0.1:{}", self.px4),
            s("--mavlink"),
            format!("udpout:127.0.0.1:{}", self.shim_gcs),
        ];
        if let Some(k) = &self.key {
            args.extend([s("--signing-key"), k.display().to_string()]);
        }
        args.extend(extra.iter().cloned());
        self.procs.0.push(spawn(&args, &self.out, "sitl"));
    }

    /// Arm (the daemon needs PX4's heartbeat first), then hear the daemon: its
    /// STATUSTEXT, telemetry and heartbeat, and send the ground station's 1 Hz heartbeat.
    async fn arm(&self) {
        let accepted = |r| r == link::CommandResult::Accepted;
        let ack = command_until(
            &self.daemon,
            link::Command::Arm(true),
            Duration::from_secs(20),
            Duration::from_millis(2500),
            accepted,
        );
        if !ack.await.is_some_and(accepted) {
            panic!("the daemon did not arm; see {}", self.out.display());
        }
        let (link, seen) = (self.daemon.clone(), self.seen.clone());
        tokio::spawn(async move {
            while let Ok((h, m)) = link.recv().await {
                let mut s = seen.lock().unwrap();
                match &m {
                    MavMessage::NAMED_VALUE_FLOAT(_) => s.telemetry += 1,
                    MavMessage::HEARTBEAT(d) if h.component_id == 191 => {
                        s.armed = d
                            .base_mode
                            .contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                    }
                    _ => {
                        if let Ok(Inbound::Status(t)) = link::decode::decode(&h, &m) {
                            s.texts.push(t.text.as_str().to_owned());
                        }
                    }
                }
            }
        });
        let link = self.daemon.clone();
        tokio::spawn(async move {
            loop {
                let _ = link.send(&encode::heartbeat_gcs()).await;
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        });
        // The daemon's next heartbeat (1 Hz) says armed.
        let t0 = Instant::now();
        while !self.seen.lock().unwrap().armed {
            assert!(t0.elapsed() < Duration::from_secs(3), "no armed heartbeat");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Wait until the shim's sim time is `t` [s] (at most `WAIT` of wall time).
    async fn until(&self, t: f64) -> u64 {
        let t0 = Instant::now();
        loop {
            let now = self.sim_us.load(Ordering::Relaxed);
            if now as f64 * 1e-6 >= t {
                return now;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "the shim's stream stalled at {now} us; see {}",
                self.out.display()
            );
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }

    fn height(&self) -> f64 {
        self.height_mm.load(Ordering::Relaxed) as f64 * 1e-3
    }

    /// Still flying at 2 m: armed, no failsafe message, no "disarmed".
    fn assert_hovering(&self, what: &str) {
        let s = self.seen.lock().unwrap();
        let bad: Vec<_> = s
            .texts
            .iter()
            .filter(|t| t.contains("failsafe") || t.contains("motors off") || t.contains("disarm"))
            .collect();
        assert!(
            bad.is_empty() && s.armed && (1.8..2.2).contains(&self.height()),
            "{what}: armed {}, height {:.2} m, {bad:?}; see {}",
            s.armed,
            self.height(),
            self.out.display()
        );
    }

    /// Stop the daemon at once (two SIGINTs) and take its report.
    fn report(&mut self) -> serde_json::Value {
        let d = &self.procs.0[0];
        common::signal(d, libc::SIGINT);
        std::thread::sleep(Duration::from_millis(100));
        common::signal(d, libc::SIGINT);
        common::exited_within(&mut self.procs.0[0], Duration::from_secs(10))
            .expect("the daemon stops");
        let text = std::fs::read_to_string(self.out.join("daemon.out")).unwrap();
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

async fn attacker() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").await.unwrap()
}

/// `frame` from `s` to `port` every `every` for `secs` of wall time; how many went.
async fn repeat(s: &UdpSocket, port: u16, frame: &[u8], every: Duration, secs: f64) -> u64 {
    let t0 = Instant::now();
    let mut n = 0;
    while t0.elapsed().as_secs_f64() < secs {
        s.send_to(frame, ("127.0.0.1", port)).await.unwrap();
        n += 1;
        tokio::time::sleep(every).await;
    }
    n
}

fn disarmed_heartbeat() -> Vec<u8> {
    let hb = encode::heartbeat_px4(VehicleType::Multirotor(4), false, 6);
    frame_bytes(header(1, 1), &hb, None)
}

/// A mocap pose at `time_us`: level at 2 m, or rolled `roll_deg` with `roll_rate` rad/s.
fn pose(time_us: u64, roll_deg: f64, roll_rate: f64) -> Vec<u8> {
    let msg = encode::odometry(&PoseSample {
        time_us,
        position: Vector3::new(0.0, 0.0, 2.0),
        velocity: Some(Vector3::zeros()),
        attitude: UnitQuaternion::from_euler_angles(roll_deg.to_radians(), 0.0, 0.0),
        body_rates: Some(Vector3::new(roll_rate, 0.0, 0.0)),
    });
    frame_bytes(header(200, 197), &msg, None)
}

fn imu(time_us: u64, force: Vector3<f64>, gyro: Vector3<f64>) -> Vec<u8> {
    let msg = encode::highres_imu(&ImuSample {
        time_us,
        specific_force_body: force,
        gyro_body: gyro,
    });
    frame_bytes(header(1, 1), &msg, None)
}

/// The sensor attacks: a pose rolled 65 deg claiming 99 rad/s, a pose stamped 1.5 s in
/// the past rolled 65 deg followed by a stream from there, a 30 rad/s gyro and a 4 g
/// specific force, each stamped at the shim's current sim time (lockstep).
async fn sensor_attacks(f: &Flight, s: &UdpSocket) {
    let to = ("127.0.0.1", f.px4);
    // Ahead of the step the stream showed (the shim steps on meanwhile), within the
    // 0.1 s the daemon allows ahead of PX4's newest IMU stamp.
    let lead = 90_000;
    let now = f.until(4.0).await;
    s.send_to(&pose(now + lead, 65.0, 99.0), to).await.unwrap();
    let now = f.until(5.0).await;
    let past = now - 1_500_000;
    for k in 0..20u64 {
        s.send_to(&pose(past + k * 5_000, 65.0, 0.0), to)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let now = f.until(6.0).await;
    let level = Vector3::new(0.0, 0.0, 9.81);
    s.send_to(&imu(now + lead, level, Vector3::new(30.0, 0.0, 0.0)), to)
        .await
        .unwrap();
    let now = f.until(6.5).await;
    s.send_to(
        &imu(now + lead, Vector3::new(0.0, 0.0, 40.0), Vector3::zeros()),
        to,
    )
    .await
    .unwrap();
    f.until(7.5).await;
}

#[test]
fn a_signed_setup_with_default_flags_refuses_every_unsigned_source() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("signed", true, Timing::Lockstep, &[]));
    rt.block_on(async {
        f.arm().await;
        f.until(3.0).await;
        let s = attacker().await;
        let hb = disarmed_heartbeat();
        let burst = repeat(&s, f.px4, &hb, Duration::from_millis(50), 3.0);
        let sent = burst.await;
        assert!(sent >= 50, "{sent} forged heartbeats");
        f.assert_hovering("after the disarmed burst");
        sensor_attacks(&f, &s).await;
        f.assert_hovering("after the forged samples");
    });
    let report = f.report();
    assert!(
        report["rejected_unsigned"].as_u64().unwrap() >= 54,
        "{report}"
    );
    assert_eq!(
        report["unsigned_allowed"],
        serde_json::json!([]),
        "{report}"
    );
    std::fs::remove_dir_all(&f.out).ok();
}

#[test]
fn without_a_key_a_disarmed_burst_is_not_confirmation() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("nokey-burst", false, Timing::Lockstep, &[]));
    rt.block_on(async {
        f.arm().await;
        f.until(3.0).await;
        let s = attacker().await;
        let hb = disarmed_heartbeat();
        repeat(&s, f.px4, &hb, Duration::from_millis(50), 3.5).await;
        f.assert_hovering("after the disarmed burst");
    });
    let report = f.report();
    assert!(
        report["px4_disarms_held"].as_u64().unwrap() >= 50,
        "{report}"
    );
    std::fs::remove_dir_all(&f.out).ok();
}

#[test]
fn without_a_key_forged_px4_and_mocap_samples_are_gated() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("nokey", false, Timing::Lockstep, &[]));
    rt.block_on(async {
        f.arm().await;
        let s = attacker().await;
        sensor_attacks(&f, &s).await;
        f.assert_hovering("after the forged samples");
    });
    let report = f.report();
    assert!(
        report["held_attitude_jumps"].as_u64().unwrap() >= 3,
        "{report}"
    );
    assert!(
        report["overtaken_samples"].as_u64().unwrap() >= 20,
        "{report}"
    );
    std::fs::remove_dir_all(&f.out).ok();
}

/// Random bytes, 150 000 datagrams/s at most, from four sockets to `port` for `secs`.
async fn garbage_flood(port: u16, secs: f64) -> u64 {
    let mut tasks = Vec::new();
    for k in 0..4u64 {
        tasks.push(tokio::spawn(async move {
            let s = attacker().await;
            let t0 = Instant::now();
            let mut x = 0x9e37_79b9_7f4a_7c15u64 ^ k;
            let mut n = 0u64;
            while t0.elapsed().as_secs_f64() < secs {
                // 37 500/s per socket: a batch of 375 every 10 ms.
                for _ in 0..375 {
                    let mut buf = [0u8; 64];
                    for b in &mut buf {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        *b = x as u8;
                    }
                    let len = 8 + (x % 56) as usize;
                    let to = std::net::SocketAddr::from(([127, 0, 0, 1], port));
                    let _ = s.try_send_to(&buf[..len], to);
                    n += 1;
                }
                let next = Duration::from_millis(10) * ((n / 375) as u32);
                tokio::time::sleep(next.saturating_sub(t0.elapsed())).await;
            }
            n
        }));
    }
    let mut sent = 0;
    for t in tasks {
        sent += t.await.unwrap();
    }
    sent
}

#[test]
fn a_garbage_flood_on_the_px4_port_does_not_cut_the_motors() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("flood", true, Timing::RealTime, &[]));
    rt.block_on(async {
        f.arm().await;
        tokio::time::sleep(Duration::from_secs(2)).await;
        let t0 = Instant::now();
        let sent = garbage_flood(f.px4, 3.0).await;
        let took = t0.elapsed().as_secs_f64();
        eprintln!("flood: {sent} datagrams in {took:.2} s");
        assert!(sent <= 460_000 && took < 4.0, "{sent} in {took} s");
        tokio::time::sleep(Duration::from_millis(500)).await;
        f.assert_hovering("after the flood");
    });
    let report = f.report();
    assert_eq!(report["px4_heartbeat_losses"], 0, "{report}");
    std::fs::remove_dir_all(&f.out).ok();
}

/// Item 5's cause without the flood: this machine keeps PX4's 1 Hz heartbeats under the
/// 150 000/s flood above (that test holds on the code before the fix too), so here the
/// shim itself sends no HEARTBEAT for 3 s of flight, twice the 1.5 s heartbeat timeout,
/// while its attitude, IMU and position streams go on. PX4 is alive by its streams: the
/// team hovers on. Before the fix the daemon declared PX4 lost and cut the motors.
#[test]
fn px4_heartbeats_lost_while_its_streams_run_do_not_cut_the_motors() {
    let rt = runtime();
    let mut f = rt.block_on(async {
        let mut f = Flight::daemon_only("heartbeat-gap", true, Timing::RealTime, &[]).await;
        let faults = f.out.join("heartbeat_gap.toml");
        std::fs::write(
            &faults,
            "[[heartbeat.dropout]]\nstart_s = 2.0\nduration_s = 3.0\n",
        )
        .unwrap();
        f.start_shim_with(&["--faults".into(), faults.display().to_string()]);
        f
    });
    rt.block_on(async {
        f.arm().await;
        f.until(2.0).await;
        f.until(5.5).await;
        f.assert_hovering("3 s without a PX4 heartbeat");
    });
    let report = f.report();
    assert_eq!(report["px4_heartbeat_losses"], 0, "{report}");
    common::signal(&f.procs.0[1], libc::SIGINT);
    common::exited_within(&mut f.procs.0[1], Duration::from_secs(10)).expect("the shim stops");
    let sitl = std::fs::read_to_string(f.out.join("sitl/sitl_report.json")).unwrap();
    let sitl: serde_json::Value = serde_json::from_str(&sitl).unwrap();
    let dropped = sitl["faults"]["heartbeats_dropped"].as_u64().unwrap_or(0);
    assert!(
        dropped >= 4,
        "{dropped} heartbeats dropped (2 faces, 3 s at 1 Hz)"
    );
    std::fs::remove_dir_all(&f.out).ok();
}

/// Counts every datagram the daemon sends to the socket.
fn count_received(s: Arc<UdpSocket>) -> Arc<AtomicU64> {
    let got = Arc::new(AtomicU64::new(0));
    let g = got.clone();
    tokio::spawn(async move {
        let mut buf = [0u8; 2048];
        while s.recv(&mut buf).await.is_ok() {
            g.fetch_add(1, Ordering::Relaxed);
        }
    });
    got
}

#[test]
fn ground_station_and_undecodable_frames_do_not_move_the_motor_peer() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("peer", false, Timing::Lockstep, &[]));
    rt.block_on(async {
        f.arm().await;
        f.until(3.0).await;
        let s = Arc::new(attacker().await);
        let got = count_received(s.clone());
        // The ground station's identity, and PX4's attitude with a NaN quaternion.
        let gcs = frame_bytes(header(255, 190), &encode::heartbeat_gcs(), None);
        let nan = MavMessage::ATTITUDE_QUATERNION(mav::ATTITUDE_QUATERNION_DATA {
            q1: f32::NAN,
            ..Default::default()
        });
        let nan = frame_bytes(header(1, 1), &nan, None);
        for _ in 0..300 {
            s.send_to(&gcs, ("127.0.0.1", f.px4)).await.unwrap();
            s.send_to(&nan, ("127.0.0.1", f.px4)).await.unwrap();
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        f.until(f.sim_us.load(Ordering::Relaxed) as f64 * 1e-6 + 1.0)
            .await;
        let n = got.load(Ordering::Relaxed);
        f.assert_hovering("after the frames");
        assert_eq!(
            n, 0,
            "datagrams of the daemon (motor messages) went to the attacker"
        );
    });
    let report = f.report();
    assert_eq!(report["link_peer_moves"], 0, "{report}");
    std::fs::remove_dir_all(&f.out).ok();
}

#[test]
fn a_forged_first_px4_heartbeat_and_pose_do_not_lock_px4_out() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::daemon_only("first", false, Timing::Lockstep, &[]));
    rt.block_on(async {
        let s = attacker().await;
        let hb = encode::heartbeat_px4(VehicleType::Multirotor(4), false, 1);
        let hb = frame_bytes(header(1, 1), &hb, None);
        s.send_to(&hb, ("127.0.0.1", f.gcs)).await.unwrap();
        s.send_to(&pose(0, 0.0, 0.0), ("127.0.0.1", f.gcs))
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
    });
    f.start_shim();
    rt.block_on(async {
        f.arm().await;
        f.until(3.0).await;
        f.assert_hovering("armed after the forged first frames");
    });
    f.report();
    std::fs::remove_dir_all(&f.out).ok();
}

#[test]
fn a_status_listener_does_not_take_the_operators_replies() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("status", false, Timing::Lockstep, &[]));
    rt.block_on(async {
        f.arm().await;
        f.until(2.0).await;
        // `scratchteam status` on the operator's port: its listener heartbeat every 0.5 s.
        let status = Arc::new(
            Link::connect(&format!("udpout:127.0.0.1:{}", f.gcs), 255, 190)
                .await
                .unwrap(),
        );
        let heard = Arc::new(AtomicU64::new(0));
        let (l, h) = (status.clone(), heard.clone());
        tokio::spawn(async move {
            while l.recv().await.is_ok() {
                h.fetch_add(1, Ordering::Relaxed);
            }
        });
        let before = f.seen.lock().unwrap().telemetry;
        let t0 = Instant::now();
        for _ in 0..8 {
            status.send(&encode::heartbeat_listener()).await.unwrap();
            tokio::time::sleep(Duration::from_millis(250)).await;
            f.daemon.send(&encode::heartbeat_gcs()).await.unwrap();
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        let secs = t0.elapsed().as_secs_f64();
        let s = f.seen.lock().unwrap();
        let rate = (s.telemetry - before) as f64 / secs;
        let moved: Vec<_> = s
            .texts
            .iter()
            .filter(|t| t.contains("peer moved"))
            .collect();
        let heard = heard.load(Ordering::Relaxed);
        eprintln!("operator telemetry {rate:.1} frames/s; the listener heard {heard} frames");
        assert!(moved.is_empty(), "{moved:?}");
        assert!(heard > 0, "the listener hears the daemon");
        assert!(rate > 0.0, "the operator hears the telemetry");
    });
    let report = f.report();
    assert_eq!(report["link_peer_moves"], 0, "{report}");
    std::fs::remove_dir_all(&f.out).ok();
}
