//! One COMMAND_LONG to the daemon on its ground-station link, waiting for its COMMAND_ACK:
//! the connection of `scratchteam inject`, `land`, `takeoff` and `hold`.

use std::time::Duration;

use anyhow::bail;
use link::{Command, CommandResult, Endpoint, Inbound};

/// Where the daemon is and how to reach it.
#[derive(clap::Args)]
pub struct Target {
    /// The daemon's ground-station link, e.g. udpout:127.0.0.1:14541.
    #[arg(long)]
    pub mavlink: String,
    /// The vehicle's system id.
    #[arg(long, default_value_t = 1)]
    pub system_id: u8,
    /// MAVLink 2 signing key FILE (64 hex characters), the daemon's: the command is signed.
    #[arg(long)]
    pub signing_key: Option<std::path::PathBuf>,
    /// Seconds to wait for the ACK (the command is sent up to three times).
    #[arg(long, default_value_t = 1.0)]
    pub timeout: f64,
}

/// Sends `cmd` to the daemon (system `system_id`, component 191) up to three times, each
/// time waiting `timeout` for its COMMAND_ACK; the ACK's result, or an error that names
/// the link when none came (`hint` says what else may be wrong).
pub fn send(target: &Target, cmd: Command, hint: &str) -> anyhow::Result<CommandResult> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let signing = crate::gcs::signing(target.signing_key.as_deref())?;
        let link = crate::gcs::connect(&target.mavlink, signing).await?;
        let to = Endpoint::new(target.system_id, link::MAV_COMP_ID_ONBOARD_COMPUTER);
        let msg = link::encode::command_long(to, cmd)?;
        for _ in 0..3 {
            link.send(&msg).await?;
            let wait = tokio::time::timeout(Duration::from_secs_f64(target.timeout), async {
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
                return result;
            }
        }
        bail!(
            "no COMMAND_ACK from the daemon on {} (is it running{hint}?)",
            target.mavlink
        )
    })
}
