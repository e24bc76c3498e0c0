//! A stranger on PX4's DDS domain (docs/security.md, "uXRCE-DDS"): real processes, the
//! SITL shim's DDS face standing in for PX4 and its agent (real time), `scratchteam fly
//! --px4 dds`, this test as the ground station, and `dds_stranger` (an example of
//! px4dds) as a second DDS participant writing what the red team wrote.
//!
//! * Hovering at 2 m, the stranger writes one vehicle_status + vehicle_control_mode that
//!   say "disarmed", an 8-byte sample on both topics, a 500 Hz burst of nav_state 4 for
//!   1.5 s, and (to PX4's side) an 8-byte ActuatorMotors and one at thrust 0 stamped 2^62.
//!   The team must fly on, level and at its height, to the operator's stop; the daemon
//!   counts the stranger's samples as refused, the shim's face drops the malformed one.
//! * By default the participant is on 127.0.0.1 only: a stranger in another network
//!   namespace, joined to the daemon's by a veth pair, is never heard
//!   (root only; skipped with a message otherwise).
//!
//! DDS stays on loopback (the default) in a domain of this test's own.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{Killed, command_until, exited_within, free_port, signal, spawn};
use link::Link;

/// The example beside this test's binary (cargo builds the examples for `cargo test`).
fn stranger_exe() -> PathBuf {
    let deps = std::env::current_exe().unwrap();
    let exe = deps
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("examples/dds_stranger");
    assert!(
        exe.exists(),
        "{} missing: build the examples",
        exe.display()
    );
    exe
}

fn domain(k: u32) -> String {
    (150 + (std::process::id() * 2 + k) % 80).to_string()
}

/// The shim (real time, DDS face) and the daemon on DDS domain `domain`; `wrap` runs each
/// inside something (a network namespace).
struct Flight {
    procs: Killed,
    out: PathBuf,
    gcs: Link,
    shim: Link,
}

impl Flight {
    async fn start(name: &str, domain: &str) -> Flight {
        let out = common::out_dir(&format!("dds-attack-{name}"));
        let (px4, gcs, shim_gcs) = (free_port(), free_port(), free_port());
        let s = |v: &str| v.to_string();
        let dds = [s("--px4"), s("dds"), s("--dds-domain"), s(domain)];
        let mut fly = common::l_shape_fly_args(px4, gcs, "link");
        fly.extend([
            s("--controller-csv"),
            out.join("controller.csv").display().to_string(),
        ]);
        fly.extend_from_slice(&dds);
        let daemon = spawn(&fly, &out, "daemon");
        std::thread::sleep(Duration::from_millis(300));
        let mut sitl = vec![
            s("sitl"),
            s("--scenario"),
            s("sitl/scenarios/l_shape_mocap_gap.toml"),
            s("--realtime"),
            s("--skip-scenario-failures"),
            s("--out"),
            out.join("sitl").display().to_string(),
            s("--mavlink"),
            format!("udpout:127.0.0.1:{px4}"),
            s("--mavlink"),
            format!("udpout:127.0.0.1:{shim_gcs}"),
        ];
        sitl.extend_from_slice(&dds);
        let shim = spawn(&sitl, &out, "sitl");
        let connect =
            |a: String| async move { Link::connect_with(&a, 255, 190, None).await.unwrap() };
        Flight {
            procs: Killed(vec![daemon, shim]),
            gcs: connect(format!("udpout:127.0.0.1:{gcs}")).await,
            shim: connect(format!("udpin:127.0.0.1:{shim_gcs}")).await,
            out,
        }
    }

    /// Heartbeat and ARM until the daemon accepts.
    async fn arm(&self) {
        let accepted = |r| r == link::CommandResult::Accepted;
        let arm = link::Command::Arm(true);
        let ack = command_until(
            &self.gcs,
            arm,
            Duration::from_secs(30),
            Duration::from_millis(1000),
            accepted,
        );
        if !ack.await.is_some_and(accepted) {
            panic!("the daemon did not arm; see {}", self.out.display());
        }
    }

    /// The shim's sim time once it is at least `t`.
    async fn until(&self, t: f64) -> f64 {
        common::shim_time_at_least(&self.shim, t).await
    }

    /// Two SIGTERMs (land, then cut at once); the daemon's report.
    fn stop(&mut self) -> serde_json::Value {
        let daemon = &mut self.procs.0[0];
        signal(daemon, libc::SIGTERM);
        std::thread::sleep(Duration::from_millis(300));
        signal(daemon, libc::SIGTERM);
        let status = exited_within(daemon, Duration::from_secs(10))
            .unwrap_or_else(|| panic!("the daemon did not stop; see {}", self.out.display()));
        assert!(
            status.success(),
            "daemon: {status}; see {}",
            self.out.display()
        );
        let text = std::fs::read_to_string(self.out.join("daemon.out")).unwrap();
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    /// The largest |e_z| [m] and tilt error [rad] over the controller record's rows.
    fn worst_errors(&self) -> (f64, f64, usize) {
        let csv = std::fs::read_to_string(self.out.join("controller.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (z, phi, theta) = (col("e_z"), col("e_phi"), col("e_theta"));
        let (mut ez, mut tilt, mut rows) = (0.0f64, 0.0f64, 0);
        for l in lines {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            ez = ez.max(v[z].abs());
            tilt = tilt.max(v[phi].abs()).max(v[theta].abs());
            rows += 1;
        }
        (ez, tilt, rows)
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

/// `dds_stranger` with `args`, run to its end inside `prefix` (e.g. `nsenter ...`).
fn stranger(prefix: &[&str], args: &[&str], out: &Path) -> String {
    let mut cmd = match prefix.split_first() {
        Some((first, rest)) => {
            let mut c = Command::new(first);
            c.args(rest).arg(stranger_exe());
            c
        }
        None => Command::new(stranger_exe()),
    };
    let o = cmd.args(args).stderr(Stdio::inherit()).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    std::fs::write(out.join("stranger.out"), &text).unwrap();
    assert!(o.status.success(), "dds_stranger: {}", o.status);
    text
}

#[test]
fn a_stranger_on_the_domain_cannot_cut_close_or_ground() {
    let rt = runtime();
    let d = domain(0);
    let mut f = rt.block_on(Flight::start("stranger", &d));
    rt.block_on(f.arm());
    let gcs = async {
        let mut every = tokio::time::interval(Duration::from_secs(1));
        loop {
            every.tick().await;
            let _ = f.gcs.send(&link::encode::heartbeat_gcs()).await;
        }
    };
    let attacked = rt.block_on(async {
        tokio::select! {
            _ = gcs => unreachable!(),
            t = async {
                f.until(3.0).await;
                let args = ["--domain", &d, "status", "short", "burst", "motors"];
                let sent = tokio::task::block_in_place(|| stranger(&[], &args, &f.out));
                eprintln!("{sent}");
                // A second after the attack, the team still flies.
                let t = f.until(0.0).await;
                f.until(t + 1.0).await
            } => t,
        }
    });
    let report = f.stop();
    let events: Vec<String> = report["failsafe_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            format!(
                "{} {}",
                e["rule"].as_str().unwrap(),
                e["action"].as_str().unwrap()
            )
        })
        .collect();
    eprintln!("events {events:?}, stopped at {attacked:.2} s");
    assert_eq!(events, ["stop_signal descend"], "{report}");
    assert_eq!(report["px4_heartbeat_losses"], 0, "{report}");
    let refused = report["dds_refused_strangers"].as_u64().unwrap();
    assert!(refused >= 4, "refused {refused}: {report}");
    let (ez, tilt, rows) = f.worst_errors();
    eprintln!(
        "refused {refused}; worst |e_z| {ez:.3} m, tilt error {tilt:.3} rad over {rows} rows"
    );
    assert!(ez < 0.2 && tilt < 0.1, "|e_z| {ez} m, tilt {tilt} rad");
    let shim_log = std::fs::read_to_string(f.out.join("sitl.log")).unwrap();
    assert!(
        shim_log.contains("dropped a sample that does not decode"),
        "the shim's face did not see the malformed ActuatorMotors"
    );
    std::fs::remove_dir_all(&f.out).ok();
}

/// `ip ...` in the current network namespace, or in the one of process `pid`.
fn ip(pid: Option<u32>, args: &str) {
    let mut c = match pid {
        Some(p) => {
            let mut c = Command::new("nsenter");
            c.args(["-t", &p.to_string(), "-n", "ip"]);
            c
        }
        None => Command::new("ip"),
    };
    let s = c.args(args.split(' ')).status().unwrap();
    assert!(s.success(), "ip {args}");
}

#[test]
fn by_default_a_participant_on_another_interface_is_not_heard() {
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: needs root for two network namespaces and a veth pair");
        return;
    }
    // Two namespaces made here: the flight's ("ours", this test re-run inside it would
    // need a helper; instead every process of the flight runs under nsenter) and the
    // stranger's, joined by a veth pair 10.203.0.1 <-> 10.203.0.2, multicast on both.
    let holder = |name: &str| {
        Command::new("unshare")
            .args(["-n", "sleep", "60"])
            .spawn()
            .unwrap_or_else(|e| panic!("unshare for {name}: {e}"))
    };
    let (ours, theirs) = (holder("the flight"), holder("the stranger"));
    std::thread::sleep(Duration::from_millis(100));
    let (o, t) = (ours.id(), theirs.id());
    let _holders = Killed(vec![ours, theirs]);
    ip(Some(o), "link set lo up");
    ip(Some(t), "link set lo up");
    ip(
        Some(o),
        &format!("link add st-a type veth peer name st-b netns {t}"),
    );
    ip(Some(o), "addr add 10.203.0.1/24 dev st-a");
    ip(Some(t), "addr add 10.203.0.2/24 dev st-b");
    ip(Some(o), "link set st-a up multicast on");
    ip(Some(t), "link set st-b up multicast on");
    ip(Some(o), "route add 224.0.0.0/4 dev lo");
    ip(Some(t), "route add 224.0.0.0/4 dev st-b");

    // The daemon alone in its namespace (no shim), the stranger on every interface of
    // the other, answering the daemon's message_format_requests as PX4's agent would.
    // Heard, it passes the daemon's start-up check ("message formats match"); not heard,
    // the daemon waits for an answer.
    let out = common::out_dir("dds-attack-netns");
    let d = domain(1);
    let attempt = |extra: &[&str]| {
        let fly = Command::new("nsenter")
            .args(["-t", &o.to_string(), "-n"])
            .arg(env!("CARGO_BIN_EXE_scratchteam"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["fly", "--config", "config/l_shape.toml"])
            .args(["--gains", "config/l_shape.gains.toml"])
            .args([
                "--mavlink",
                "udpin:127.0.0.1:14999",
                "--px4",
                "dds",
                "--dds-domain",
                &d,
            ])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(out.join("daemon.log")).unwrap())
            .spawn()
            .unwrap();
        let mut procs = Killed(vec![fly]);
        let t_s = t.to_string();
        let prefix = ["nsenter", "-t", &t_s, "-n"];
        let args = [
            "--domain",
            &d,
            "--all-interfaces",
            "--wait",
            "0.5",
            "answer",
        ];
        let answered = stranger(&prefix, &args, &out);
        signal(&procs.0[0], libc::SIGTERM);
        exited_within(&mut procs.0[0], Duration::from_secs(5));
        let log = std::fs::read_to_string(out.join("daemon.log")).unwrap();
        eprintln!("{extra:?}: stranger {answered}");
        log
    };
    // The set-up works: with the veth's address added, the stranger is heard.
    let widened = attempt(&["--dds-interface", "10.203.0.1"]);
    assert!(widened.contains("127.0.0.1, 10.203.0.1"), "{widened}");
    assert!(
        widened.contains("message formats match"),
        "not heard even through --dds-interface:\n{widened}"
    );
    // By default it is not.
    let log = attempt(&[]);
    assert!(log.contains("on 127.0.0.1 only"), "{log}");
    assert!(
        !log.contains("message formats match"),
        "the stranger on another interface reached the daemon:\n{log}"
    );
    std::fs::remove_dir_all(&out).ok();
}
