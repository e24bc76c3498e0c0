//! `scratchteam sitl --scenario S [--mavlink CONN]... [--gcs CONN]... [--lockstep|--realtime] [--out DIR]
//! [--faults FILE [--fault-seed N]]`:
//! the SITL shim (crate `sitl`): the team plant behind a PX4-like MAVLink face and a mocap
//! bridge (docs/sitl.md).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use crate::cmd::output::OutputArg;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (sitl/scenarios/*.toml).
    #[arg(long)]
    scenario: PathBuf,
    /// Offboard MAVLink address (rust-mavlink syntax), repeatable; default
    /// udpout:127.0.0.1:14540. Only motor messages on these links drive the plant and let
    /// the PX4 face enter OFFBOARD (PX4's rule).
    #[arg(long)]
    mavlink: Vec<String>,
    /// Ground-station MAVLink address, repeatable; default udpout:127.0.0.1:14550. The
    /// same PX4 face (telemetry, commands, parameters), but motor messages are ignored.
    #[arg(long)]
    gcs: Vec<String>,
    /// Advance one control period per set of motor commands (fast, repeatable; the
    /// daemon must run `fly --clock link`).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Advance in wall-clock time (the default: it flies with `fly`'s default clock).
    #[arg(long)]
    realtime: bool,
    /// Motor message the daemon sends.
    #[arg(long, value_enum, default_value = "actuator-control")]
    output: OutputArg,
    /// Mocap ODOMETRY rate in real time [Hz].
    #[arg(long, default_value_t = 200.0)]
    mocap_rate: f64,
    /// Leave the scenario's failures out: a ground station injects them over MAVLink.
    #[arg(long)]
    skip_scenario_failures: bool,
    /// Lockstep: seconds to wait for a step's commands before flying the last ones.
    #[arg(long, default_value_t = 2.0)]
    lockstep_timeout: f64,
    /// Where to write summary.json, timeseries.csv and sitl_report.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// RK4 step of the plant [s].
    #[arg(long, default_value_t = sim::DEFAULT_STEP)]
    rk4_step: f64,
    /// Record every MAVLink frame the shim sends and receives here (.tlog).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// MAVLink 2 signing key FILE (64 hex characters; the key is never taken on the
    /// command line): sign what the shim sends, take only frames signed with it.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Link faults per stream from this TOML FILE (loss, latency, jitter, duplicates,
    /// reordering, drop-outs; docs/sitl.md "Link faults", examples in sitl/faults/).
    #[arg(long, value_name = "FILE")]
    faults: Option<PathBuf>,
    /// Seed of the link faults' random draws, instead of the faults file's `seed`.
    #[arg(long, value_name = "N", requires = "faults")]
    fault_seed: Option<u64>,
    #[command(flatten)]
    px4: crate::cmd::px4_args::Px4Args,
    /// With --px4 dds: PX4's COM_OF_LOSS_T, the OffboardControlMode heartbeat age at
    /// which the offboard-loss failsafe acts [s].
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    com_of_loss_t: f64,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    crate::logging::init();
    let mut opts = sitl::SitlOptions::new(args.scenario.clone());
    if !args.mavlink.is_empty() {
        opts.mavlink = args.mavlink.clone();
    }
    if !args.gcs.is_empty() {
        opts.gcs = args.gcs.clone();
    }
    opts.mode = if args.lockstep {
        sitl::Mode::Lockstep
    } else {
        sitl::Mode::Realtime
    };
    tracing::info!(
        "wiring: offboard {}; ground stations {}; {}",
        opts.mavlink.join(", "),
        opts.gcs.join(", "),
        match opts.mode {
            sitl::Mode::Lockstep => "lockstep: the daemon must run `fly --clock link`",
            sitl::Mode::Realtime => "real time: the daemon runs `fly` with its default clock",
        }
    );
    opts.output = args.output.into();
    opts.mocap_rate_hz = args.mocap_rate;
    opts.skip_scenario_failures = args.skip_scenario_failures;
    opts.lockstep_timeout = Duration::from_secs_f64(args.lockstep_timeout);
    opts.out = args.out.clone();
    opts.rk4_step = args.rk4_step;
    opts.tlog = args.tlog.clone();
    opts.signing_key = args.signing_key.clone();
    if !(args.com_of_loss_t.is_finite() && args.com_of_loss_t > 0.0) {
        anyhow::bail!("--com-of-loss-t {} is not a time > 0 s", args.com_of_loss_t);
    }
    opts.dds = args.px4.sitl(Duration::from_secs_f64(args.com_of_loss_t));
    if let Some(key) = &args.signing_key {
        crate::signing_key::warn_if_exposed(key);
    }
    if let Some(path) = &args.faults {
        let mut faults = sitl::faults::FaultConfig::load(path)?;
        if let Some(seed) = args.fault_seed {
            faults.seed = seed;
        }
        opts.faults = Some(faults);
    }
    // One thread: the links' receive tasks, the heartbeats and the stepping loop take
    // turns, so that a message received is handed to the loop without waking another
    // thread (in lockstep a step is a few tens of microseconds: a cross-thread wake-up per
    // message cost as much as the plant).
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let summary = runtime.block_on(sitl::run(opts, crate::shutdown::signal()))?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(ExitCode::SUCCESS)
}
