//! `scratchteam land`, `takeoff [--alt M]` and `hold`: the flight commands for an operator
//! without a ground station, sent to the daemon's ground-station link as a ground station
//! sends them to PX4 (docs/operations.md): MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF (param7 =
//! the height above the floor, or the daemon's default) and MAV_CMD_DO_SET_MODE to PX4's
//! HOLD (AUTO, sub mode LOITER). Each prints the COMMAND_ACK's result and exits 0 only on
//! ACCEPTED.

use std::process::ExitCode;

use anyhow::bail;
use link::{Command, CommandResult};

use super::to_daemon::{self, Target};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    target: Target,
}

#[derive(clap::Args)]
pub struct TakeoffArgs {
    #[command(flatten)]
    target: Target,
    /// Height above the floor to climb to [m]; without it the daemon's default (2 m).
    #[arg(long)]
    alt: Option<f64>,
}

pub fn land(args: &Args) -> anyhow::Result<ExitCode> {
    run(&args.target, "land", Command::Land)
}

pub fn hold(args: &Args) -> anyhow::Result<ExitCode> {
    let hold = Command::SetMode {
        main: link::PX4_MAIN_MODE_AUTO,
        sub: link::PX4_SUB_MODE_AUTO_LOITER,
    };
    run(&args.target, "hold", hold)
}

pub fn takeoff(args: &TakeoffArgs) -> anyhow::Result<ExitCode> {
    let height_mm = match args.alt {
        None => None,
        Some(m) if m.is_finite() && m > 0.0 && m <= link::MAX_TAKEOFF_HEIGHT_M => {
            Some((m * 1000.0).round() as u32)
        }
        Some(m) => bail!(
            "--alt {m}: expected a height above 0 m and at most {} m",
            link::MAX_TAKEOFF_HEIGHT_M
        ),
    };
    run(&args.target, "takeoff", Command::Takeoff { height_mm })
}

fn run(target: &Target, what: &str, cmd: Command) -> anyhow::Result<ExitCode> {
    let result = to_daemon::send(target, cmd, "")?;
    println!("{what}: {result:?}");
    Ok(if result == CommandResult::Accepted {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
