//! `scratchteam design CONFIG -o GAINS`: solves the RFC LMIs (sec. 4.2) with clarabel and
//! writes a gain file whose certificate has been verified independently, with the switching
//! gains it was designed with (`[switching]`): the k_low rule's (docs/control.md), or, with
//! a warning, the config's own pair.

use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Team config (TOML).
    config: PathBuf,
    /// Where to write the gain file.
    #[arg(short, long)]
    output: PathBuf,
}

#[cfg(feature = "design")]
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    use anyhow::Context;

    let loaded = team::Team::load(&args.config)?;
    let design = &loaded.team.config.design;
    let mut switching = rfc::Switching::by_rule(design.k_high);
    if let Some((field, config, rule)) = switching.mismatch(design) {
        eprintln!(
            "{}: warning: {field} = {config} is not the design's rule ({}, which gives {rule}); the gain file records the config's pair",
            args.config.display(),
            switching.rule
        );
        switching = rfc::Switching {
            k_low: design.k_low,
            k_high: design.k_high,
            rule: format!("as configured (not {})", rfc::switching::RULE),
        };
    }
    let problem = rfc::DesignProblem::for_team(&loaded.team);
    eprintln!(
        "{}: solving the RFC LMIs over {} vertices",
        args.config.display(),
        problem.vertices.len()
    );
    match rfc::design(&problem, &rfc::DesignSettings::default()) {
        Ok(mut outcome) => {
            outcome.gains.switching = Some(switching);
            println!("{outcome}");
            outcome
                .gains
                .save(&args.output)
                .with_context(|| format!("writing {}", args.output.display()))?;
            println!("wrote {}", args.output.display());
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("{}: {e}", args.config.display());
            Ok(ExitCode::FAILURE)
        }
    }
}

#[cfg(not(feature = "design"))]
pub fn run(_args: &Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!(
        "this scratchteam was built without the LMI solver; rebuild with \
         `cargo build --release --features design` (needs libopenblas-dev)"
    )
}
