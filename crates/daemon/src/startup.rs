//! Start-up checks: the team config, the gain file and its certificate, the hosted robots
//! and whether the motor message can carry exactly those robots.

use std::collections::BTreeSet;

use control::RobotController;
use link::MotorOutput;
use team::Team;
use team::thrust::ThrustCurve;

use crate::error::Error;
use crate::options::{FlyOptions, Px4Backend};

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

    match &opts.px4 {
        Px4Backend::Mavlink => check_output(&team, &ids, opts.output)?,
        Px4Backend::Dds(_) => check_dds_motors(&team, &opts.config, &ids)?,
    }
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

/// Over DDS, robot channel c drives PX4's output function `Motor c+1`: every hosted
/// channel must be one of ActuatorMotors' 12 slots ([`team::limits::DDS_MOTOR_CHANNELS`]).
pub fn check_dds_motors(
    team: &Team,
    config: &std::path::Path,
    hosted: &BTreeSet<u32>,
) -> Result<(), Error> {
    let range = team::limits::DDS_MOTOR_CHANNELS;
    for (k, r) in team.robots.iter().enumerate() {
        if hosted.contains(&r.id) && !range.contains(&r.channel) {
            return Err(Error::Refused(format!(
                "{}: robot[{k}].channel = {} (robot {}): over DDS channel c drives PX4's output \
                 function Motor c+1, and ActuatorMotors has Motor 1..12 (channels {}..={})",
                config.display(),
                r.channel,
                r.id,
                range.start(),
                range.end()
            )));
        }
    }
    Ok(())
}

/// The DDS motor map of the hosted robots, in hosting order: channel c -> `Motor c+1`.
pub(crate) fn dds_motor_map(hosted: &[HostedRobot]) -> Result<px4dds::motors::MotorMap, Error> {
    let motors: Vec<u8> = hosted
        .iter()
        .map(|h| u8::try_from(h.channel + 1).unwrap_or(u8::MAX))
        .collect();
    px4dds::motors::MotorMap::new(&motors).map_err(|e| Error::Refused(e.to_string()))
}
