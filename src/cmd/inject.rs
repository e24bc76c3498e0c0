//! `scratchteam inject --mavlink CONN --robot N off|ok`: the operator's failure injection
//! (MAV_CMD_INJECT_FAILURE, motor, off/ok, instance = robot id) to the daemon, waiting for
//! its COMMAND_ACK.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use link::{Command, CommandResult, Endpoint, Inbound};

#[derive(clap::Args)]
pub struct Args {
    /// The daemon's ground-station link, e.g. udpout:127.0.0.1:14541.
    #[arg(long)]
    mavlink: String,
    /// Robot id (its `id` in the team config).
    #[arg(long)]
    robot: u32,
    /// off: force the robot's thrust to 0; ok: restore it.
    #[arg(value_enum)]
    state: State,
    /// The vehicle's system id.
    #[arg(long, default_value_t = 1)]
    system_id: u8,
    /// MAVLink 2 signing key FILE (64 hex characters), the daemon's: the command is signed.
    #[arg(long)]
    signing_key: Option<std::path::PathBuf>,
    /// Seconds to wait for the ACK (the command is sent up to three times).
    #[arg(long, default_value_t = 1.0)]
    timeout: f64,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum State {
    Off,
    Ok,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let signing = crate::gcs::signing(args.signing_key.as_deref())?;
        let link = crate::gcs::connect(&args.mavlink, signing).await?;
        let target = Endpoint::new(args.system_id, link::MAV_COMP_ID_ONBOARD_COMPUTER);
        let cmd = Command::InjectFailure {
            instance: args.robot,
            off: matches!(args.state, State::Off),
        };
        let msg = link::encode::command_long(target, cmd)?;
        for _ in 0..3 {
            link.send(&msg).await?;
            let wait = tokio::time::timeout(Duration::from_secs_f64(args.timeout), async {
                loop {
                    let (h, m) = link.recv().await?;
                    if let Ok(Inbound::CommandAck(a)) = link::decode(&h, &m)
                        && a.body.command == cmd.id()
                    {
                        return Ok::<_, anyhow::Error>(a.body.result);
                    }
                }
            });
            if let Ok(result) = wait.await {
                let result = result?;
                println!("robot {}: {:?}", args.robot, result);
                return Ok(if result == CommandResult::Accepted {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::FAILURE
                });
            }
        }
        bail!(
            "no COMMAND_ACK from the daemon on {} (is it running, and does it host robot {}?)",
            args.mavlink,
            args.robot
        )
    })
}
