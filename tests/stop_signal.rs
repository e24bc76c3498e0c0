//! Stopping and storage (docs/safety.md): real processes on 127.0.0.1 — the SITL shim in
//! lockstep (the L-shape hovering at 2 m over a floor), `scratchteam fly`, and this test as
//! the ground station.
//!
//! * SIGTERM (and SIGHUP, SIGQUIT) to the flying daemon: the first signal must land the
//!   team (the controlled descent, motors running, then touchdown and stop), not cut the
//!   motors; a second signal cuts at once.
//! * Failing records: a full disk under the tlog and the controller CSV (`/dev/full`) is
//!   announced in flight (STATUSTEXT, log line, counters), the report reaches stdout and
//!   the summary is written whole; a controller-CSV FIFO whose reader stalls drops rows
//!   (counted) and the flight is not disturbed.

mod common;

use std::path::PathBuf;
use std::process::{Child, Command};
use std::sync::Arc;
use std::time::Duration;

use common::{
    Killed, command_until, command_until_noting, exited_within, free_port, signal, spawn,
};
use link::{Inbound, Link};

fn out_dir(name: &str) -> PathBuf {
    common::out_dir(&format!("stop-{name}"))
}

/// How the shim and the daemon keep time.
#[derive(Clone, Copy)]
enum Timing {
    Lockstep,
    RealTime,
}

/// The shim and a daemon flying the hovering L-shape; the ground station's links.
struct Flight {
    procs: Killed,
    out: PathBuf,
    daemon: Arc<Link>,
    shim: Link,
}

impl Flight {
    /// The daemon records its controller CSV in the output directory.
    async fn start(name: &str) -> Flight {
        let out = out_dir(name);
        let csv = out.join("controller.csv").display().to_string();
        Flight::start_in(out, &["--controller-csv".into(), csv]).await
    }

    /// The daemon with `records` (its record options) writing into `out`.
    async fn start_in(out: PathBuf, records: &[String]) -> Flight {
        Flight::start_timed(out, records, Timing::Lockstep).await
    }

    async fn start_timed(out: PathBuf, records: &[String], timing: Timing) -> Flight {
        let (clock, shim_timing) = match timing {
            Timing::Lockstep => ("link", "--lockstep"),
            Timing::RealTime => ("monotonic", "--realtime"),
        };
        let (px4, gcs, shim_gcs) = (free_port(), free_port(), free_port());
        let s = |v: &str| v.to_string();
        let mut args = common::l_shape_fly_args(px4, gcs, clock);
        args.extend_from_slice(records);
        let daemon = spawn(&args, &out, "daemon");
        std::thread::sleep(Duration::from_millis(300));
        let shim = spawn(
            &[
                s("sitl"),
                s("--scenario"),
                s("sitl/scenarios/l_shape_mocap_gap.toml"),
                s(shim_timing),
                s("--skip-scenario-failures"),
                s("--out"),
                out.join("sitl").display().to_string(),
                s("--mavlink"),
                format!("udpout:127.0.0.1:{px4}"),
                s("--mavlink"),
                format!("udpout:127.0.0.1:{shim_gcs}"),
            ],
            &out,
            "sitl",
        );
        let procs = Killed(vec![daemon, shim]);
        let connect =
            |a: String| async move { Link::connect_with(&a, 255, 190, None).await.unwrap() };
        let daemon = connect(format!("udpout:127.0.0.1:{gcs}")).await;
        let shim = connect(format!("udpin:127.0.0.1:{shim_gcs}")).await;
        Flight {
            procs,
            out,
            daemon: Arc::new(daemon),
            shim,
        }
    }

    fn daemon_process(&self) -> &Child {
        &self.procs.0[0]
    }

    /// Heartbeat and ARM until the daemon accepts (it needs PX4's heartbeat first).
    async fn arm(&self) {
        self.arm_noting(None).await;
    }

    /// [`Flight::arm`], adding the STATUSTEXTs the daemon sends meanwhile to `texts`.
    async fn arm_noting(&self, texts: Option<&std::sync::Mutex<String>>) {
        let accepted = |r| r == link::CommandResult::Accepted;
        let arm = link::Command::Arm(true);
        let within = Duration::from_secs(30);
        let note = |m: &Inbound| {
            if let (Some(into), Inbound::Status(s)) = (texts, m) {
                into.lock().unwrap().push_str(s.text.as_str());
            }
        };
        let ack = command_until_noting(
            &self.daemon,
            arm,
            within,
            Duration::from_millis(2500),
            accepted,
            note,
        );
        if !ack.await.is_some_and(accepted) {
            panic!("the daemon did not arm; see {}", self.out.display());
        }
    }

    /// The ground station's 1 Hz heartbeat from now on (the daemon's link-loss rule).
    fn heartbeat(&self, rt: &tokio::runtime::Runtime) {
        let link = self.daemon.clone();
        rt.spawn(async move {
            let mut every = tokio::time::interval(Duration::from_secs(1));
            loop {
                every.tick().await;
                let _ = link.send(&link::encode::heartbeat_gcs()).await;
            }
        });
    }

    /// Wait until the shim's sim time is `t`.
    async fn until(&self, t: f64) -> f64 {
        common::shim_time_at_least(&self.shim, t).await
    }

    /// Wait for the daemon to exit; its report (stdout).
    fn report(&mut self, within: Duration) -> serde_json::Value {
        let status = exited_within(&mut self.procs.0[0], within).unwrap_or_else(|| {
            panic!(
                "the daemon did not stop within {within:?}; see {}",
                self.out.display()
            )
        });
        assert!(
            status.success(),
            "daemon: {status}; see {}",
            self.out.display()
        );
        let text = std::fs::read_to_string(self.out.join("daemon.out")).unwrap();
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    /// (t, z_ref, u of the first robot) of every flying tick (controller CSV).
    fn controller(&self) -> Vec<(f64, f64, f64)> {
        let csv = std::fs::read_to_string(self.out.join("controller.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (t, z) = (col("t"), col("z_ref"));
        let u = header
            .iter()
            .position(|h| h.starts_with("u_") && !h.starts_with("u_f") && !h.starts_with("u_s"))
            .unwrap();
        lines
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                (v[t], v[z], v[u])
            })
            .collect()
    }
}

/// (action, time) of the report's `stop_signal` events; every event of the run.
fn stop_events(report: &serde_json::Value) -> (Vec<(String, f64)>, Vec<String>) {
    let all = report["failsafe_events"].as_array().unwrap();
    let stop = all
        .iter()
        .filter(|e| e["rule"] == "stop_signal")
        .map(|e| {
            (
                e["action"].as_str().unwrap().to_owned(),
                e["time_s"].as_f64().unwrap(),
            )
        })
        .collect();
    let names = all
        .iter()
        .map(|e| {
            format!(
                "{} {}",
                e["rule"].as_str().unwrap(),
                e["action"].as_str().unwrap()
            )
        })
        .collect();
    (stop, names)
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

#[test]
fn sigterm_in_flight_lands_the_team_then_stops() {
    lands_on("land", libc::SIGTERM);
}

/// A closed terminal or a dropped ssh session (SIGHUP) lands the team as SIGTERM does,
/// with its report; before, it killed `fly` at once, motors holding their last command.
#[test]
fn sighup_in_flight_lands_the_team_with_a_report() {
    lands_on("hup", libc::SIGHUP);
}

/// Ctrl-\ (SIGQUIT) too.
#[test]
fn sigquit_in_flight_lands_the_team_with_a_report() {
    lands_on("quit", libc::SIGQUIT);
}

/// `sig` at 5 s of hover: the controlled descent, touchdown, the report.
fn lands_on(name: &str, sig: i32) {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start(name));
    rt.block_on(f.arm());
    f.heartbeat(&rt);
    let t_signal = rt.block_on(f.until(5.0));
    signal(f.daemon_process(), sig);
    let report = f.report(Duration::from_secs(30));
    let (stop, all) = stop_events(&report);
    eprintln!("{stop:?} / {all:?}");
    assert_eq!(
        all,
        ["stop_signal descend", "stop_signal landed"],
        "{report}"
    );
    let (descend, landed) = (stop[0].1, stop[1].1);
    assert!(
        descend >= t_signal && descend < t_signal + 0.5,
        "descent at {descend}"
    );
    // The reference sinks from 2 m at 0.4 m/s to 0.1 m below the floor (5.25 s); the
    // team follows it with some lag and is landed 0.3 s after it is down and still.
    let took = landed - descend;
    assert!(
        (5.25..=8.0).contains(&took),
        "landed {took:.2} s after the descent began"
    );
    // The motors ran through the descent: the reference sank, the thrust stayed up.
    let rows: Vec<_> = f
        .controller()
        .into_iter()
        .filter(|r| r.0 >= descend)
        .collect();
    let flown = rows.last().unwrap().0 - rows[0].0;
    assert!(flown >= 4.8, "flew {flown:.2} s of the descent");
    assert!(
        rows.windows(2).all(|w| w[1].1 <= w[0].1 + 1e-9),
        "z_ref sinks"
    );
    assert!(
        rows[0].1 > 1.9 && rows.last().unwrap().1 < 0.1,
        "{:?}",
        (rows[0], rows.last())
    );
    let mid = rows[rows.len() / 2];
    assert!(mid.2 > 1.0, "thrust mid-descent {} N", mid.2);
    std::fs::remove_dir_all(&f.out).ok();
}

#[test]
fn a_second_sigterm_cuts_at_once() {
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("cut"));
    rt.block_on(f.arm());
    f.heartbeat(&rt);
    let t_signal = rt.block_on(f.until(5.0));
    signal(f.daemon_process(), libc::SIGTERM);
    let t_second = rt.block_on(f.until(t_signal + 1.0));
    signal(f.daemon_process(), libc::SIGTERM);
    let report = f.report(Duration::from_secs(10));
    let (stop, all) = stop_events(&report);
    eprintln!("{stop:?} / {all:?}");
    assert_eq!(all, ["stop_signal descend"], "{report}");
    // The last flying tick is right after the second signal: no landing was waited for.
    let last = f.controller().last().unwrap().0;
    assert!(
        last < t_second + 0.5,
        "flew until {last:.2} s, second signal at {t_second:.2} s"
    );
    assert!(
        last > t_signal + 0.5,
        "the first signal did not cut: flew until {last:.2} s"
    );
    std::fs::remove_dir_all(&f.out).ok();
}

impl Flight {
    /// Every STATUSTEXT chunk (50 characters) the daemon sends to the ground station from
    /// now on, run together: a text's chunks go out one after the other.
    fn statustexts(&self, rt: &tokio::runtime::Runtime) -> Arc<std::sync::Mutex<String>> {
        let seen = Arc::new(std::sync::Mutex::new(String::new()));
        let (link, into) = (self.daemon.clone(), seen.clone());
        rt.spawn(async move {
            while let Ok((h, m)) = link.recv().await {
                if let Ok(Inbound::Status(s)) = link::decode::decode(&h, &m) {
                    into.lock().unwrap().push_str(s.text.as_str());
                }
            }
        });
        seen
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.out.join("daemon.log")).unwrap()
    }
}

/// SIGTERM at `t`, then the report once the team has landed.
fn land_at(rt: &tokio::runtime::Runtime, f: &mut Flight, t: f64) -> serde_json::Value {
    rt.block_on(f.until(t));
    signal(f.daemon_process(), libc::SIGTERM);
    let report = f.report(Duration::from_secs(30));
    let (_, all) = stop_events(&report);
    assert_eq!(
        all,
        ["stop_signal descend", "stop_signal landed"],
        "{report}"
    );
    report
}

#[test]
fn a_full_disk_under_the_records_is_announced_and_the_report_survives() {
    let rt = runtime();
    let out = out_dir("full");
    let summary = out.join("daemon.json");
    let args: Vec<String> = [
        "--tlog",
        "/dev/full",
        "--controller-csv",
        "/dev/full",
        "--summary",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([summary.display().to_string()])
    .collect();
    // In real time: a failing record is announced again every 5 s (REPORT_EVERY) of wall
    // time, so the ground station hears it during the flight even if the first
    // announcement came before it had sent anything (the first errors come at the records'
    // first flush, 0.5 s after they open). In lockstep the flight would be over first.
    let mut f = rt.block_on(Flight::start_timed(out, &args, Timing::RealTime));
    let before = std::sync::Mutex::new(String::new());
    rt.block_on(f.arm_noting(Some(&before)));
    f.heartbeat(&rt);
    let texts = f.statustexts(&rt);
    let report = land_at(&rt, &mut f, 3.0);
    // A log line for each file, naming it and the cause, and a STATUSTEXT for the tlog
    // (one for the controller record too, but it may come before the ground station's
    // first command, when the daemon has no one to send it to).
    let log = f.log();
    for what in ["tlog /dev/full", "controller record /dev/full"] {
        let line = log
            .lines()
            .find(|l| l.contains(&format!("{what}: ")) && l.contains("the flight goes on"))
            .unwrap_or_else(|| panic!("no log line for {what}"));
        assert!(line.contains("No space left on device"), "{line}");
    }
    let texts = before.into_inner().unwrap() + texts.lock().unwrap().as_str();
    let at = texts
        .find("tlog /dev/full: ")
        .unwrap_or_else(|| panic!("no STATUSTEXT for the tlog: {texts}"));
    assert!(texts[at..].contains("No space left on device"), "{texts}");
    assert!(report["tlog_errors"].as_u64().unwrap() > 0, "{report}");
    assert!(report["controller_csv_errors"].as_u64().unwrap() > 0);
    assert!(report["recorder_faults"].as_u64().unwrap() >= 2);
    // The report went to stdout (parsed by `report`), and the summary is the same report,
    // whole, with no temporary file left beside it.
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(written, report);
    assert!(!f.out.join(".daemon.json.tmp").exists());
    std::fs::remove_dir_all(&f.out).ok();
}

#[test]
fn a_stalled_controller_csv_reader_drops_rows_and_the_flight_goes_on() {
    let rt = runtime();
    let out = out_dir("fifo");
    let fifo = out.join("controller.csv");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    // A reader that opens the pipe and never reads: the pipe (64 kB) and the writer's
    // queue fill within seconds of flight.
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::File::open(fifo).unwrap())
    };
    let args = ["--controller-csv".to_string(), fifo.display().to_string()];
    let mut f = rt.block_on(Flight::start_in(out, &args));
    let _stalled = reader.join().unwrap();
    rt.block_on(f.arm());
    f.heartbeat(&rt);
    let report = land_at(&rt, &mut f, 25.0);
    let dropped = report["controller_csv_dropped"].as_u64().unwrap();
    assert!(dropped > 0, "{report}");
    // The ticks were not disturbed: every robot's result in time, no tick lost.
    assert_eq!(report["late_robot_results"], 0, "{report}");
    assert_eq!(report["skipped_ticks"], 0, "{report}");
    assert!(report["flying_ticks"].as_u64().unwrap() > 5000, "{report}");
    assert!(
        f.log()
            .contains("records dropped: the record is incomplete")
    );
    std::fs::remove_dir_all(&f.out).ok();
}

impl Flight {
    /// COMMAND_LONG to the daemon; its COMMAND_ACK result. Resent after 1 s without an
    /// ACK, as the MAVLink command protocol does (this socket is not read between
    /// commands, so on a loaded machine its queue of telemetry can crowd out one ACK).
    async fn command(&self, cmd: link::Command) -> link::CommandResult {
        let within = Duration::from_secs(5);
        let ack = command_until(&self.daemon, cmd, within, Duration::from_secs(1), |_| true);
        ack.await.unwrap_or_else(|| {
            panic!(
                "no COMMAND_ACK for {cmd:?} within {within:?}; see {}",
                self.out.display()
            )
        })
    }
}

#[test]
fn nav_land_lands_the_team_and_a_disarm_in_the_air_is_refused() {
    use link::{Command, CommandResult};
    let rt = runtime();
    let mut f = rt.block_on(Flight::start("nav_land"));
    rt.block_on(f.arm());
    f.heartbeat(&rt);
    rt.block_on(f.until(3.0));
    assert_eq!(
        rt.block_on(f.command(Command::Arm(false))),
        CommandResult::Denied
    );
    let t_land = rt.block_on(f.until(3.5));
    assert_eq!(
        rt.block_on(f.command(Command::Land)),
        CommandResult::Accepted
    );
    // 2 m at 0.4 m/s, then 0.3 s still on the floor: landed well before 8 s later.
    rt.block_on(f.until(t_land + 8.0));
    let rows = f.controller();
    let last = rows.last().unwrap();
    assert!(
        last.0 < t_land + 8.0 && last.1 < 0.1,
        "flew until {:.2} s, z_ref {:.2} m",
        last.0,
        last.1
    );
    // Landed and disarmed, the daemon still runs (a landing is not a stop).
    assert!(
        f.procs.0[0].try_wait().unwrap().is_none(),
        "the daemon runs on"
    );
    signal(f.daemon_process(), libc::SIGTERM);
    let report = f.report(Duration::from_secs(5));
    let (_, all) = stop_events(&report);
    assert_eq!(all, ["land descend", "land landed"], "{report}");
    assert_eq!(report["disarms_refused"], 1, "{report}");
    // The shim flies its scenario to the end: the touchdown was a landing, not a crash.
    assert!(
        exited_within(&mut f.procs.0[1], Duration::from_secs(60)).is_some(),
        "the shim did not finish"
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(f.out.join("sitl").join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["survived"], true, "{summary}");
    std::fs::remove_dir_all(&f.out).ok();
}
