//! `scratchteam sim SCENARIO --controller vgassc|pid [--pid-tuning paper|vgassc] --out DIR`: the closed loop in one
//! process (no MAVLink), writing timeseries.csv, summary.json and the figures.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use control::TeamGains;
use scenario::{ControllerKind, RunOptions, ScenarioFile};
use team::Team;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (sitl/scenarios/*.toml).
    scenario: PathBuf,
    /// Which controller flies the team.
    #[arg(long, value_enum, default_value = "vgassc")]
    controller: Controller,
    /// The PID's tuning: to the paper's PID rise times (the paper's comparison), or to our
    /// VG-ASSC's rise times on this team.
    #[arg(long, value_enum, default_value = "paper")]
    pid_tuning: PidTuning,
    /// Output directory.
    #[arg(long, default_value = "out/sim")]
    out: PathBuf,
    /// RK4 step [s].
    #[arg(long, default_value_t = sim::DEFAULT_STEP)]
    rk4_step: f64,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Controller {
    Vgassc,
    Pid,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum PidTuning {
    Paper,
    Vgassc,
}

/// The team, and its gain file checked against it (as the daemon does at start-up).
pub fn load_flight(file: &ScenarioFile) -> anyhow::Result<(Team, TeamGains)> {
    let loaded = Team::load(file.team_path())?;
    let g = rfc::load_certified(&loaded.team, &file.gains_path())?.gains;
    let gains = TeamGains {
        f: g.f,
        g: g.g,
        phi_range: g.scale.phi_range,
    };
    Ok((loaded.team, gains))
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let file = ScenarioFile::load(&args.scenario)?;
    let (team, gains) = load_flight(&file)?;
    let options = RunOptions {
        controller: match args.controller {
            Controller::Vgassc => ControllerKind::Vgassc,
            Controller::Pid if args.pid_tuning == PidTuning::Vgassc => ControllerKind::PidVgassc,
            Controller::Pid => ControllerKind::Pid,
        },
        rk4_step: args.rk4_step,
    };
    let progress = crate::progress::Progress::new(
        format!("{} ({})", file.scenario.name, options.controller.name()),
        file.scenario.duration.ceil() as u64,
        "s simulated",
    );
    let result = scenario::run(&file, &team, &gains, &options, &mut |t| {
        progress.set(t as u64)
    })?;
    progress.finish();
    write_outputs(&args.out, &team, &result)?;
    println!("{}", serde_json::to_string_pretty(&result.summary)?);
    println!("outputs in {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

/// timeseries.csv, summary.json and the PNG figures.
pub fn write_outputs(dir: &Path, team: &Team, result: &scenario::RunResult) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let csv = dir.join("timeseries.csv");
    let w = std::io::BufWriter::new(
        std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?,
    );
    scenario::summary::write_timeseries(w, team, &result.samples)?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&result.summary)? + "\n",
    )?;
    let series = plot::TimeSeries::read_csv(&csv)?;
    let title = format!(
        "{} ({})",
        result.summary.scenario,
        result.summary.controller.name()
    );
    let events = super::plot::event_marks(&serde_json::to_value(&result.summary)?);
    plot::plot_all(&series, &title, &events, dir)?;
    Ok(())
}
