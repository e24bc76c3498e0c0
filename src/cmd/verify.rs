//! `scratchteam verify CONFIG GAINS`: re-checks a gain file against its team config with
//! nalgebra eigenvalues only (no solver), vertex by vertex.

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
