//! `scratchteam`: one binary, one subcommand per program (see `scratchteam --help`).

mod cmd;
mod gcs;
mod logging;
mod progress;
mod shutdown;
mod signing_key;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "scratchteam",
    version,
    about = "Decentralized VG-ASSC + RFC flight control for a scratch team of single-rotor robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and validate team configs and print a one-screen summary of each.
    Check(cmd::check::Args),
    /// Solve the RFC LMIs for a team and write a gain file with its certificate.
    Design(cmd::design::Args),
    /// Re-check a gain file against its team config, independently of the solver.
    Verify(cmd::verify::Args),
    /// Fly a scenario in one process (no MAVLink) and write its time series and summary.
    Sim(cmd::sim::Args),
    /// Draw the paper-style figures from a time series (timeseries.csv).
    Plot(cmd::plot::Args),
    /// Fly many in-process flights over the design envelope: the robustness map.
    Sweep(cmd::sweep::Args),
    /// The SITL shim: the team plant behind a PX4-like MAVLink face and a mocap bridge.
    Sitl(cmd::sitl::Args),
    /// The offboard daemon: one VG-ASSC task per hosted robot, MAVLink to PX4.
    Fly(cmd::fly::Args),
    /// Fly the L-shape scenario end to end: the SITL shim and the daemon as two processes.
    Demo(cmd::demo::Args),
    /// Inject (or clear) a robot failure through the daemon: MAV_CMD_INJECT_FAILURE.
    Inject(cmd::inject::Args),
    /// Land the team where it is (MAV_CMD_NAV_LAND to the daemon), then it disarms.
    Land(cmd::flight::Args),
    /// Take the armed team off the floor to --alt M (MAV_CMD_NAV_TAKEOFF to the daemon).
    Takeoff(cmd::flight::TakeoffArgs),
    /// Hold the team where it is (PX4's HOLD to the daemon); OFFBOARD flies references again.
    Hold(cmd::flight::Args),
    /// Live view of the team from the daemon's ground-station link (a listener).
    ///
    /// Not an operator: its heartbeat is MAV_TYPE_GENERIC, not a ground station's, so it
    /// neither holds off nor starts the daemon's ground-station-loss failsafe (closing it
    /// starts no descent; a ground station must still be there). A robot's state is shown
    /// only while its telemetry is fresh ("stale" after 1 s), "flying" only while the
    /// daemon's heartbeat says armed (STANDBY after a disarm or a motor cut).
    Status(cmd::status::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check(args) => cmd::check::run(&args),
        Command::Design(args) => cmd::design::run(&args),
        Command::Verify(args) => cmd::verify::run(&args),
        Command::Sim(args) => cmd::sim::run(&args),
        Command::Plot(args) => cmd::plot::run(&args),
        Command::Sweep(args) => cmd::sweep::run(&args),
        Command::Sitl(args) => cmd::sitl::run(&args),
        Command::Fly(args) => cmd::fly::run(&args),
        Command::Demo(args) => cmd::demo::run(&args),
        Command::Inject(args) => cmd::inject::run(&args),
        Command::Land(args) => cmd::flight::land(&args),
        Command::Takeoff(args) => cmd::flight::takeoff(&args),
        Command::Hold(args) => cmd::flight::hold(&args),
        Command::Status(args) => cmd::status::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", render(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes, `outer: cause: root`, leaving out a cause whose text is
/// already printed: many errors show their source in their own message and also return
/// it from `source()`, which anyhow's `{:#}` would print twice.
fn render(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let cause = cause.to_string();
        if text.contains(cause.trim_end()) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(cause.trim_end());
    }
    text
}
