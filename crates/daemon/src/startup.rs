//! Start-up checks: the team config, the gain file and its certificate, the hosted robots
//! and whether the motor message can carry exactly those robots.

use std::collections::BTreeSet;

use control::RobotController;
use link::MotorOutput;
use team::Team;
use team::thrust::ThrustCurve;

use crate::error::Error;
use crate::options::FlyOptions;

/// A robot this daemon flies.
#[derive(Debug, Clone)]
pub struct HostedRobot {
    /// Index into `team.robots`.
    pub index: usize,
    pub id: u32,
    pub channel: u32,
    pub curve: ThrustCurve,
    pub controller: RobotController,
}

/// Everything checked before any socket is opened.
#[derive(Debug, Clone)]
pub struct Setup {
    pub team: Team,
    pub hosted: Vec<HostedRobot>,
}

impl Setup {
    pub fn hosted_ids(&self) -> Vec<u32> {
        self.hosted.iter().map(|h| h.id).collect()
    }
}

/// Most robots one daemon hosts (a bit mask carries the failed flags).
pub const MAX_HOSTED: usize = 64;

/// Load and check everything, cheap checks first: errors name the file and field (config), the first
/// certificate violation (gains), the unknown robot id, or the channel conflict.
pub fn prepare(opts: &FlyOptions) -> Result<Setup, Error> {
    let loaded = Team::load(&opts.config)?;
    for w in &loaded.warnings {
        tracing::warn!("{}", w.render(&loaded.file));
    }
    let team = loaded.team;
    let all: Vec<u32> = team.robots.iter().map(|r| r.id).collect();
    let ids: BTreeSet<u32> = match &opts.robots {
        None => all.iter().copied().collect(),
        Some(list) => {
            if list.is_empty() {
                return Err(Error::Refused("--robots: the list is empty".into()));
            }
            for id in list {
                if !all.contains(id) {
                    return Err(Error::Refused(format!(
                        "--robots: robot id {id} is not in team {:?} (its ids: {})",
                        team.config.name,
                        join(&all)
                    )));
                }
            }
            list.iter().copied().collect()
        }
    };
    if ids.len() > MAX_HOSTED {
        return Err(Error::Refused(format!(
            "one daemon hosts at most {MAX_HOSTED} robots, asked for {}",
            ids.len()
        )));
    }
    let period = team.config.flight.control_period;
    if !(period.is_finite() && period > 0.0) {
        return Err(Error::Refused(format!(
            "{}: flight.control_period must be > 0",
            opts.config.display()
        )));
    }

    check_output(&team, &ids, opts.output)?;
    let certified = rfc::load_certified(&team, &opts.gains).map_err(|error| Error::Gains {
        config: opts.config.clone(),
        error,
    })?;
    tracing::info!(
        "gain file {} verified against {} ({} vertices)",
        opts.gains.display(),
        opts.config.display(),
        certified.vertices
    );
    let g = &certified.gains;
    let controllers = control::from_team::robot_controllers(
        &team,
        &control::TeamGains {
            f: g.f,
            g: g.g,
            phi_range: g.scale.phi_range,
        },
    )
    .map_err(Error::Controllers)?;
    let hosted: Vec<HostedRobot> = team
        .robots
        .iter()
        .zip(controllers)
        .enumerate()
        .filter(|(_, (r, _))| ids.contains(&r.id))
        .map(|(index, (r, controller))| HostedRobot {
            index,
            id: r.id,
            channel: r.channel,
            curve: ThrustCurve::of(&r.kind),
            controller,
        })
        .collect();
    Ok(Setup { team, hosted })
}

fn join(ids: &[u32]) -> String {
    ids.iter()
        .map(u32::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The hosted channels must fit the motor message. Channels of robots hosted elsewhere
/// travel as NaN ("not mine", see `link::motor_message`), so any subset works.
pub fn check_output(team: &Team, hosted: &BTreeSet<u32>, output: MotorOutput) -> Result<(), Error> {
    for r in team.robots.iter().filter(|r| hosted.contains(&r.id)) {
        output
            .check_channel(r.channel)
            .map_err(|e| Error::Refused(format!("robot {}: {e}", r.id)))?;
    }
    Ok(())
}
