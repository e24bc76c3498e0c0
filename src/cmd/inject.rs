//! `scratchteam inject --mavlink CONN --robot N off|ok`: the operator's failure injection
//! (MAV_CMD_INJECT_FAILURE, motor, off/ok, instance = robot id) to the daemon, waiting for
//! its COMMAND_ACK.

use std::process::ExitCode;

use link::{Command, CommandResult};

use super::to_daemon::{self, Target};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    target: Target,
    /// Robot id (its `id` in the team config).
    #[arg(long)]
    robot: u32,
    /// off: force the robot's thrust to 0; ok: restore it.
    #[arg(value_enum)]
    state: State,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum State {
    Off,
    Ok,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let cmd = Command::InjectFailure {
        instance: args.robot,
        off: matches!(args.state, State::Off),
    };
    let hint = format!(", and does it host robot {}", args.robot);
    let result = to_daemon::send(&args.target, cmd, &hint)?;
    println!("robot {}: {:?}", args.robot, result);
    Ok(if result == CommandResult::Accepted {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
