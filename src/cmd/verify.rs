//! `scratchteam verify CONFIG GAINS`: re-checks a gain file against its team config with
//! nalgebra eigenvalues only (no solver), vertex by vertex, and checks that the switching
//! gains it states (`[switching]`, eq. (sw_gain)) are the config's.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use rfc::{DesignProblem, GainFile};
use team::Team;

#[derive(clap::Args)]
pub struct Args {
    /// Team config (TOML).
    config: PathBuf,
    /// Gain file written by `scratchteam design`.
    gains: PathBuf,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let loaded = Team::load(&args.config)?;
    let gains = GainFile::load(&args.gains)
        .with_context(|| format!("loading gain file {}", args.gains.display()))?;
    match &gains.switching {
        Some(sw) => {
            if let Some((field, config, file)) = sw.mismatch(&loaded.team.config.design) {
                eprintln!(
                    "{}: REJECTED against {}: the gain file was designed with {field} = {file} ({}), the config says {config}",
                    args.gains.display(),
                    args.config.display(),
                    sw.rule
                );
                return Ok(ExitCode::FAILURE);
            }
            println!(
                "switching gains: k_low = {}, k_high = {} ({}), as in the config",
                sw.k_low, sw.k_high, sw.rule
            );
        }
        None => println!(
            "switching gains: not in the gain file (written before the k_low rule); the config's k_low = {}, k_high = {} fly",
            loaded.team.config.design.k_low, loaded.team.config.design.k_high
        ),
    }
    let problem = DesignProblem::for_team(&loaded.team);
    let report = rfc::verify(&problem, &gains);
    println!("{report}");
    match report.first_violation() {
        None => {
            println!(
                "{}: certificate verified against {} ({} vertices)",
                args.gains.display(),
                args.config.display(),
                problem.vertices.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(v) => {
            eprintln!(
                "{}: REJECTED against {}: first violation: {v}",
                args.gains.display(),
                args.config.display()
            );
            Ok(ExitCode::FAILURE)
        }
    }
}
