//! `scratchteam demo [--out DIR]`: the whole system on one machine. Starts the SITL shim
//! and the daemon(s) as separate processes talking MAVLink over UDP on 127.0.0.1, flies the
//! scenario (the L-shape of the paper by default) as a ground station would — arm, u0
//! latch, references, the failure injected over MAVLink — and reports where the summary,
//! time series, logs and figures are.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use scenario::ScenarioFile;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario to fly.
    #[arg(long, default_value = "sitl/scenarios/l_shape_fluctuation.toml")]
    pub scenario: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Number of daemons sharing the team's robots (1 or 2).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub daemons: u8,
    /// Wall-clock SITL instead of lockstep.
    #[arg(long)]
    pub realtime: bool,
    /// With `--realtime`: the daemon ticks on each mocap pose (`fly --clock pose`) instead
    /// of its 5 ms monotonic clock.
    #[arg(long, requires = "realtime")]
    pub pose_clock: bool,
    /// The daemon's runtime threads at SCHED_FIFO (`fly --rt-workers`).
    #[arg(long)]
    pub rt_workers: bool,
    /// MAVLink 2 signing key FILE (64 hex characters): given to the daemon(s) and the
    /// shim, and used to sign the ground station's links.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Link faults for the shim (docs/sitl.md, e.g. sitl/faults/mocap_gap_1s.toml).
    #[arg(long, value_name = "FILE")]
    pub faults: Option<PathBuf>,
    /// PX4's flight side over MAVLink (default) or DDS (`--px4 dds`, one daemon; DDS stays
    /// on 127.0.0.1).
    #[command(flatten)]
    pub px4: crate::cmd::px4_args::Px4Args,
    /// Do not land at the end: fly the scenario's last reference to its end. (A scenario
    /// with a floor, `[contact]`, otherwise ends with MAV_CMD_NAV_LAND.)
    #[arg(long)]
    pub no_land: bool,
}

/// Time left after the touchdown before the scenario ends [s]: the land detector's 0.3 s
/// and the disarm, with room for a slow descent.
const LANDED_BEFORE_END_S: f64 = 3.0;

/// When the ground station lands the team: early enough for the descent from the last
/// reference's height at the team's `descent_rate`, and only over a floor (a scenario
/// without `[contact]` would count the touchdown as the altitude rule's crash).
fn land_time(file: &ScenarioFile, team: &team::Team) -> Option<f64> {
    file.scenario.contact.as_ref()?;
    let f = &team.config.failsafe;
    let z = file.scenario.references.last()?.position[2];
    let descent = (z - f.ground_z).max(0.0) / f.descent_rate;
    let t = file.scenario.duration - descent - LANDED_BEFORE_END_S;
    (t > 0.0).then_some(t)
}

fn free_udp_port() -> anyhow::Result<u16> {
    Ok(UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

struct Processes(Vec<(String, Child)>);

impl Processes {
    /// Asks every process to stop (SIGINT, as a user's Ctrl-C) and waits for it. A daemon
    /// still running half a second later gets a second SIGINT: the shim (the vehicle) is
    /// gone, so a flying daemon must not wait for a descent that cannot happen
    /// (docs/safety.md: the first signal lands, the second cuts).
    fn stop(&mut self) {
        self.interrupt();
        let again = Instant::now() + Duration::from_millis(500);
        while self.running() && Instant::now() < again {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.interrupt();
        let deadline = Instant::now() + Duration::from_secs(10);
        for (_, child) in &mut self.0 {
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Processes {
    /// SIGINT to every process still running.
    fn interrupt(&mut self) {
        for (_, child) in &mut self.0 {
            if let Ok(None) = child.try_wait() {
                // SAFETY: plain kill(2) on a child we spawned and have not reaped.
                unsafe {
                    libc::kill(child.id() as i32, libc::SIGINT);
                }
            }
        }
    }

    fn running(&mut self) -> bool {
        self.0
            .iter_mut()
            .any(|(_, child)| matches!(child.try_wait(), Ok(None)))
    }
}

impl Drop for Processes {
    fn drop(&mut self) {
        self.stop();
    }
}

/// `flight.tlog` for daemon 0, `flight1.tlog` for daemon 1, …
fn record_name(stem: &str, daemon: usize, ext: &str) -> String {
    if daemon == 0 {
        format!("{stem}.{ext}")
    } else {
        format!("{stem}{daemon}.{ext}")
    }
}

fn spawn(name: &str, args: &[String], log: &Path) -> anyhow::Result<(String, Child)> {
    let exe = std::env::current_exe().context("finding the scratchteam binary")?;
    let file = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let child = Command::new(exe)
        .args(args)
        .stdout(file.try_clone()?)
        .stderr(file)
        .stdin(Stdio::null())
        .spawn()
        .with_context(|| format!("starting {name}"))?;
    Ok((name.to_string(), child))
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let file = ScenarioFile::load(&args.scenario)?;
    let team = team::Team::load(file.team_path())?.team;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let out = args.out.canonicalize()?;
    let n = usize::from(args.daemons);
    let px4 = args.px4.clone();
    if px4.dds().is_some() && n > 1 {
        bail!(
            "--px4 dds flies one daemon (--daemons 1): ActuatorMotors has one writer per vehicle here"
        );
    }
    // Checked here (an error names the file), passed on as an absolute path.
    let signing = crate::gcs::signing(args.signing_key.as_deref())?;
    let signing_key = match &args.signing_key {
        Some(p) => Some(p.canonicalize()?),
        None => None,
    };

    let gcs_port = free_udp_port()?;
    let offboard: Vec<u16> = (0..n).map(|_| free_udp_port()).collect::<Result<_, _>>()?;
    let daemon_gcs: Vec<u16> = (0..n).map(|_| free_udp_port()).collect::<Result<_, _>>()?;
    let ids: Vec<u32> = team.robots.iter().map(|r| r.id).collect();
    let share = ids.len().div_ceil(n);

    let mut procs = Processes(Vec::new());
    for k in 0..n {
        let hosted: Vec<String> = ids
            .iter()
            .skip(k * share)
            .take(share)
            .map(u32::to_string)
            .collect();
        let mut a: Vec<String> = vec![
            "fly".into(),
            "--config".into(),
            file.team_path().display().to_string(),
            "--gains".into(),
            file.gains_path().display().to_string(),
            "--mavlink".into(),
            format!("udpin:127.0.0.1:{}", offboard[k]),
            "--mavlink".into(),
            format!("udpin:127.0.0.1:{}", daemon_gcs[k]),
            "--clock".into(),
            match (args.realtime, args.pose_clock) {
                (true, true) => "pose",
                (true, false) => "monotonic",
                (false, _) => "link",
            }
            .into(),
            "--summary".into(),
            out.join(format!("daemon{k}.json")).display().to_string(),
            // Flight records: flight.tlog / controller.csv (daemon 0), flight1.tlog, …
            "--tlog".into(),
            out.join(record_name("flight", k, "tlog"))
                .display()
                .to_string(),
            "--controller-csv".into(),
            out.join(record_name("controller", k, "csv"))
                .display()
                .to_string(),
        ];
        if n > 1 {
            a.extend(["--robots".into(), hosted.join(",")]);
        }
        a.extend(px4.to_args());
        if let Some(key) = &signing_key {
            a.extend(["--signing-key".into(), key.display().to_string()]);
        }
        if args.rt_workers {
            a.push("--rt-workers".into());
        }
        procs.0.push(spawn(
            &format!("daemon {k}"),
            &a,
            &out.join(format!("daemon{k}.log")),
        )?);
    }
    // The wiring, so that an operator can attach a tool of their own (status, MAVProxy).
    for k in 0..n {
        eprintln!(
            "demo: daemon {k}: PX4/mocap side udpin:127.0.0.1:{}, ground-station side udpin:127.0.0.1:{}",
            offboard[k], daemon_gcs[k]
        );
    }
    eprintln!(
        "demo: shim: sends to every daemon's PX4 side and its ground-station stream to udpin:127.0.0.1:{gcs_port}; logs in {}",
        out.display()
    );
    // The daemons bind their ports before the shim starts sending.
    std::thread::sleep(Duration::from_millis(300));
    let mut a: Vec<String> = vec![
        "sitl".into(),
        "--scenario".into(),
        args.scenario.display().to_string(),
        if args.realtime {
            "--realtime"
        } else {
            "--lockstep"
        }
        .into(),
        "--skip-scenario-failures".into(),
        "--out".into(),
        out.join("sitl").display().to_string(),
    ];
    if let Some(key) = &signing_key {
        a.extend(["--signing-key".into(), key.display().to_string()]);
    }
    if let Some(f) = &args.faults {
        a.extend(["--faults".into(), f.display().to_string()]);
    }
    a.extend(px4.to_args());
    for p in offboard.iter().chain(std::iter::once(&gcs_port)) {
        a.extend(["--mavlink".into(), format!("udpout:127.0.0.1:{p}")]);
    }
    procs.0.push(spawn("sitl", &a, &out.join("sitl.log"))?);

    let land_at = if args.no_land {
        None
    } else {
        land_time(&file, &team)
    };
    match land_at {
        Some(t) => eprintln!("demo: the team lands at {t:.1} s (MAV_CMD_NAV_LAND)"),
        None => eprintln!("demo: no landing at the end (--no-land, or no floor in the scenario)"),
    }
    let started = Instant::now();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let log = runtime.block_on(async {
        // One replay state, a link id per link (0: the shim, 1..: the daemons).
        let sign = |id: u8| signing.as_ref().map(|c| c.with_link_id(id));
        let shim = crate::gcs::connect(&format!("udpin:127.0.0.1:{gcs_port}"), sign(0)).await?;
        let mut daemons = Vec::new();
        for (k, p) in daemon_gcs.iter().enumerate() {
            daemons.push(
                crate::gcs::connect(&format!("udpout:127.0.0.1:{p}"), sign(k as u8 + 1)).await?,
            );
        }
        crate::gcs::fly(&file, shim, daemons, land_at).await
    });
    let log = match log {
        Ok(log) => log,
        Err(e) => {
            procs.stop();
            bail!("{e:#} (see the logs in {})", out.display());
        }
    };
    // The shim ends the flight at the scenario's duration and exits.
    let shim_exit = {
        let (_, shim) = procs.0.last_mut().expect("the shim was started");
        let deadline = Instant::now() + Duration::from_secs(600);
        loop {
            if let Some(status) = shim.try_wait()? {
                break Some(status);
            }
            if Instant::now() > deadline {
                break None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    procs.stop();
    let wall = started.elapsed().as_secs_f64();
    match shim_exit {
        Some(s) if s.success() => {}
        other => bail!(
            "the SITL shim did not finish cleanly ({other:?}); see {}",
            out.join("sitl.log").display()
        ),
    }

    std::fs::write(
        out.join("gcs.json"),
        serde_json::to_string_pretty(&log)? + "\n",
    )?;
    let summary_path = out.join("sitl").join("summary.json");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&summary_path)
            .with_context(|| format!("reading {}", summary_path.display()))?,
    )?;
    let series = plot::TimeSeries::read_csv(&out.join("sitl").join("timeseries.csv"))?;
    // The Z reference daemon 0 flew (its failsafe descent lowers it), beside the scenario's.
    let series =
        match super::plot::controller_reference(&out.join(record_name("controller", 0, "csv"))) {
            Some((t, z)) => series.with_held_column(plot::FLOWN_Z_REF, &t, &z)?,
            None => series,
        };
    // The scenario's events and the crash (the shim's summary), and what the failsafes of
    // the daemons did.
    let mut events = super::plot::event_marks(&summary);
    let mut timing = Vec::new();
    for k in 0..n {
        let path = out.join(format!("daemon{k}.json"));
        if let Ok(text) = std::fs::read_to_string(&path) {
            let report: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: not JSON", path.display()))?;
            events.extend(super::plot::event_marks(&report));
            timing.push(format!("daemon{k} timing: {}", timing_line(&report)));
        }
    }
    let figures = plot::plot_all(
        &series,
        &format!(
            "{} over {}",
            file.scenario.name,
            if px4.dds().is_some() {
                "DDS"
            } else {
                "MAVLink"
            }
        ),
        &events,
        &out,
    )?;
    std::fs::copy(&summary_path, out.join("summary.json"))?;

    println!(
        "{}: {} in {:.1} s of wall time ({} daemon{}, {})",
        file.scenario.name,
        if summary["survived"].as_bool() == Some(true) {
            "survived"
        } else {
            "CRASHED"
        },
        wall,
        n,
        if n == 1 { "" } else { "s" },
        if args.realtime {
            "real time"
        } else {
            "lockstep"
        }
    );
    // The shim's flight loop alone (no start-up, handshake or figures): the lockstep
    // benchmark of docs/performance.md.
    let report_path = out.join("sitl").join("sitl_report.json");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&report_path)
            .with_context(|| format!("reading {}", report_path.display()))?,
    )?;
    let number = |k: &str| report[k].as_f64().unwrap_or(f64::NAN);
    let (sim_s, wall_s) = (number("flight_sim_time_s"), number("flight_wall_time_s"));
    println!(
        "flight loop: {sim_s:.1} s simulated in {wall_s:.2} s of wall time, {} steps ({:.0} steps/s, {:.1}x real time), {} missed",
        report["steps"],
        number("steps_per_second"),
        sim_s / wall_s,
        report["missed_steps"]
    );
    for line in &timing {
        println!("{line}");
    }
    for (t, what, result) in &log.actions {
        println!("  {t:7.2} s  {what}: {result}");
    }
    println!("{}", serde_json::to_string_pretty(&summary)?);
    println!("summary:     {}", out.join("summary.json").display());
    println!(
        "time series: {}",
        out.join("sitl").join("timeseries.csv").display()
    );
    println!("logs:        {}", out.display());
    println!(
        "records:     {} {}",
        out.join("flight.tlog").display(),
        out.join("controller.csv").display()
    );
    for f in figures {
        println!("figure:      {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The daemon's own timing from its flight report (docs/daemon.md, "What is measured"):
/// the percentiles docs/performance.md compares, those the clock has.
fn timing_line(report: &serde_json::Value) -> String {
    let pct = |key: &str| {
        let s = &report[key];
        s["p99_us"].as_u64().map(|p99| {
            format!(
                "{} p50 / p99 {} / {p99} us",
                key.trim_end_matches("_us").replace('_', " "),
                s["p50_us"].as_u64().unwrap_or(0)
            )
        })
    };
    let skipped = format!(
        "skipped ticks {}{}",
        report["skipped_ticks"],
        report["tick_thread_skipped"]
            .as_u64()
            .map(|k| format!(" ({k} by the tick thread)"))
            .unwrap_or_default()
    );
    ["compute_time_us", "pose_to_send_us", "tick_lateness_us"]
        .iter()
        .filter_map(|k| pct(k))
        .chain([skipped])
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::timing_line;

    #[test]
    fn the_timing_line_has_what_the_clock_measured() {
        let pose = serde_json::json!({
            "compute_time_us": {"p50_us": 52, "p99_us": 148},
            "pose_to_send_us": {"p50_us": 97, "p99_us": 267},
            "tick_lateness_us": {"p50_us": 0, "p99_us": 135},
            "skipped_ticks": 4,
            "tick_thread_skipped": 0,
        });
        assert_eq!(
            timing_line(&pose),
            "compute time p50 / p99 52 / 148 us, pose to send p50 / p99 97 / 267 us, \
             tick lateness p50 / p99 0 / 135 us, skipped ticks 4 (0 by the tick thread)"
        );
        // Lockstep: no pose clock, no tick thread.
        let lockstep = serde_json::json!({
            "compute_time_us": {"p50_us": 43, "p99_us": 166},
            "pose_to_send_us": null,
            "tick_lateness_us": null,
            "skipped_ticks": 0,
            "tick_thread_skipped": null,
        });
        assert_eq!(
            timing_line(&lockstep),
            "compute time p50 / p99 43 / 166 us, skipped ticks 0"
        );
    }
}
