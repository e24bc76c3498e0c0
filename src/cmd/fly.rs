//! `scratchteam fly --config C --gains G [--mavlink CONN]... [--robots 1,2,5] [--clock pose|link]`:
//! the offboard daemon (crate `daemon`, docs/daemon.md) on the companion computer.

use anyhow::Context as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use crate::cmd::output::OutputArg;

/// How `fly` stops; shown by `scratchteam fly --help` (docs/safety.md).
const STOP_HELP: &str = "\
Stopping (SIGTERM, SIGINT / Ctrl-C, SIGHUP (terminal closed), SIGQUIT / Ctrl-\\;
`systemctl stop` sends SIGTERM):
  not flying   the daemon stops at once (last motor message 0, disarmed).
  flying       the first signal starts the controlled descent of the failsafe (rule
               stop_signal, the team config's descent_rate down to ground_z); the motors
               are cut at touchdown, by any cut rule on the way, or --stop-descent-max
               seconds after the signal, whichever comes first; then the daemon stops.
  again        a second signal cuts the motors at once and stops.";

#[derive(clap::Args)]
#[command(after_help = STOP_HELP)]
pub struct Args {
    /// Team config (TOML).
    #[arg(long)]
    config: PathBuf,
    /// Gain file; it must verify against the config or the daemon refuses to start.
    #[arg(long)]
    gains: PathBuf,
    /// MAVLink address (rust-mavlink syntax), repeatable; default udpin:0.0.0.0:14540
    /// (PX4, mocap: where `sitl` sends) and udpin:0.0.0.0:14541 (ground stations,
    /// `status`, `inject`).
    #[arg(long)]
    mavlink: Vec<String>,
    /// Robot ids this daemon hosts (default: all), e.g. `--robots 1,2,5`.
    #[arg(long, value_delimiter = ',')]
    robots: Option<Vec<u32>>,
    /// Tick source: the monotonic clock (real flight, and `sitl` in real time, its
    /// default), the arrival of each mocap pose with the 5 ms deadline as a fallback
    /// (`pose`: lower pose-to-motor latency), or the SITL shim's lockstep stamps
    /// (`sitl --lockstep`).
    #[arg(long, value_enum, default_value = "monotonic")]
    clock: ClockArg,
    /// Motor message to send.
    #[arg(long, value_enum, default_value = "actuator-control")]
    output: OutputArg,
    /// The vehicle's MAVLink system id.
    #[arg(long, default_value_t = 1)]
    system_id: u8,
    /// System id of the mocap bridge whose ODOMETRY is used.
    #[arg(long, default_value_t = 200)]
    mocap_system: u8,
    /// Write the run's measurements (tick lateness, latencies, counters) as JSON here.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Record every MAVLink frame the daemon sends and receives here (.tlog).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Write the controller's internals per flying tick here (CSV; about 1.6 kB a row
    /// for 10 robots, 0.3 MB/s at 200 Hz).
    #[arg(long)]
    controller_csv: Option<PathBuf>,
    /// Write one controller-CSV row per N flying ticks (N = 40 at 200 Hz: 5 rows/s).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    controller_csv_every: u32,
    /// Cap each flight record (--tlog, --controller-csv) at this many MB; later records
    /// are counted in the report (tlog_capped, controller_csv_capped), not written.
    #[arg(long, value_name = "MB", value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    record_max_mb: Option<u64>,
    /// MAVLink 2 signing key FILE (64 hex characters; the key is never taken on the
    /// command line). Commands must then be signed with it; the daemon signs what it sends.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// System id whose COMMAND_LONG / SET_POSITION_TARGET_LOCAL_NED are accepted,
    /// repeatable (default: 255, the ground station).
    #[arg(long = "allow-system", value_name = "N")]
    allow_system: Vec<u8>,
    /// The longest a stop signal in flight may fly the descent before the motors are cut [s].
    #[arg(long, value_name = "SECONDS", default_value_t = daemon::DEFAULT_STOP_DESCENT_MAX.as_secs_f64(), value_parser = stop_descent_max)]
    stop_descent_max: f64,
    /// With --signing-key, accept PX4's / the mocap bridge's frames only signed with the
    /// key (comma-separated: px4, mocap); joined with the team config's `[security]
    /// require_signed`.
    #[arg(long, value_delimiter = ',', value_name = "px4,mocap")]
    require_signed: Vec<SignedSource>,
    /// With --signing-key, let these sources send unsigned frames (comma-separated: px4,
    /// mocap, gcs). With a key every source must sign by default; each opt-out is a
    /// warning at start and in the report (`unsigned_allowed`), docs/security.md.
    #[arg(long, value_delimiter = ',', value_name = "px4,mocap,gcs")]
    allow_unsigned: Vec<UnsignedSource>,
    /// Run the daemon's runtime threads (the receive tasks; the core, robot tasks and
    /// writer are on the flight thread, SCHED_FIFO 8 when permitted) at SCHED_FIFO
    /// priority 5, below the tick thread's 10 (docs/daemon.md, "Tick source and jitter"):
    /// a pose no longer waits behind normal processes for a core.
    /// Needs root, CAP_SYS_NICE or an rtprio limit; refused, the threads stay normal and
    /// the daemon says so.
    #[arg(long)]
    rt_workers: bool,
    #[command(flatten)]
    px4: crate::cmd::px4_args::Px4Args,
}

/// `--rt-workers`: each runtime thread asks for SCHED_FIFO as it starts; says what it got
/// (every thread, the blocking pool's too: a refusal is the same for all of them, so it is
/// logged once).
fn rt_worker() {
    use daemon::clock::{Privilege, WORKER_FIFO_PRIORITY, fifo_for_this_thread};
    static REFUSED: std::sync::Once = std::sync::Once::new();
    static GRANTED: std::sync::Once = std::sync::Once::new();
    match fifo_for_this_thread(true, WORKER_FIFO_PRIORITY) {
        Privilege::Granted => GRANTED.call_once(|| {
            tracing::info!("runtime threads: SCHED_FIFO {WORKER_FIFO_PRIORITY}: granted")
        }),
        Privilege::Refused(e) => REFUSED.call_once(|| {
            tracing::warn!(
                "runtime threads: SCHED_FIFO {WORKER_FIFO_PRIORITY}: refused ({e}); they run at normal priority"
            )
        }),
        Privilege::NotAsked => {}
    }
}

fn stop_descent_max(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && (0.0..=600.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not a time in 0..=600 s"))
    }
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum SignedSource {
    Px4,
    Mocap,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum UnsignedSource {
    Px4,
    Mocap,
    Gcs,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ClockArg {
    Monotonic,
    Pose,
    Link,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    crate::logging::init();
    if let Some(path) = &args.summary {
        daemon::summary_path_ok(path).with_context(|| format!("--summary {}", path.display()))?;
    }
    let mut opts = daemon::FlyOptions::new(&args.config, &args.gains);
    if !args.mavlink.is_empty() {
        opts.mavlink = args.mavlink.clone();
    }
    opts.robots = args.robots.clone();
    opts.clock = match args.clock {
        ClockArg::Monotonic => daemon::Clock::Monotonic,
        ClockArg::Pose => daemon::Clock::Pose,
        ClockArg::Link => daemon::Clock::Link,
    };
    opts.output = args.output.into();
    opts.px4 = args.px4.backend();
    opts.system_id = args.system_id;
    opts.mocap_system = args.mocap_system;
    opts.tlog = args.tlog.clone();
    opts.controller_csv = args.controller_csv.clone();
    opts.controller_csv_every = args.controller_csv_every;
    opts.record_max_bytes = args.record_max_mb.map(|mb| mb * 1_000_000);
    opts.signing_key = args.signing_key.clone();
    if let Some(key) = &args.signing_key {
        crate::signing_key::warn_if_exposed(key);
    }
    if !args.allow_system.is_empty() {
        opts.allowed_systems = args.allow_system.clone();
    }
    opts.require_signed = daemon::RequireSigned {
        px4: args.require_signed.contains(&SignedSource::Px4),
        mocap: args.require_signed.contains(&SignedSource::Mocap),
        gcs: false,
    };
    opts.allow_unsigned = daemon::AllowUnsigned {
        px4: args.allow_unsigned.contains(&UnsignedSource::Px4),
        mocap: args.allow_unsigned.contains(&UnsignedSource::Mocap),
        gcs: args.allow_unsigned.contains(&UnsignedSource::Gcs),
    };
    let mut builder = tokio::runtime::Builder::new_multi_thread();
    builder
        .worker_threads(2)
        .thread_name("scratchteam-fly")
        .enable_all();
    if args.rt_workers {
        builder.on_thread_start(rt_worker);
    }
    let runtime = builder.build()?;
    opts.stop_descent_max = std::time::Duration::from_secs_f64(args.stop_descent_max);
    let report =
        runtime.block_on(async { daemon::fly(opts, crate::shutdown::stop_requests()).await })?;
    // The report on stdout first: a file that cannot be written (a full disk) does not
    // lose it. A stdout that is gone (the terminal closed: SIGHUP) does not lose the
    // summary either.
    let text = serde_json::to_string_pretty(&report)?;
    if let Err(e) = writeln!(std::io::stdout(), "{text}") {
        tracing::warn!("the report could not go to stdout: {e}");
    }
    if let Some(path) = &args.summary {
        report.write_json(path)?;
    }
    Ok(ExitCode::SUCCESS)
}
