//! `scratchteam design CONFIG -o GAINS`: solves the RFC LMIs (sec. 4.2) with clarabel and
//! writes a gain file whose certificate has been verified independently.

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
    let problem = rfc::DesignProblem::for_team(&loaded.team);
    eprintln!(
        "{}: solving the RFC LMIs over {} vertices",
        args.config.display(),
        problem.vertices.len()
    );
    match rfc::design(&problem, &rfc::DesignSettings::default()) {
        Ok(outcome) => {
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
         `cargo build --release --features design` (needs libopenblas-dev, libgfortran-12-dev, pkg-config)"
    )
}
