//! `scratchteam check CONFIG...`

use std::path::PathBuf;
use std::process::ExitCode;

use team::Team;

#[derive(clap::Args)]
pub struct Args {
    /// Team config files (TOML).
    #[arg(required = true)]
    configs: Vec<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let mut failed = false;
    for path in &args.configs {
        match Team::load(path) {
            Ok(loaded) => {
                println!("{}: ok", path.display());
                for w in &loaded.warnings {
                    println!("  {}", w.render(path));
                }
                print!("{}", team::summary::summary(&loaded.team));
            }
            Err(e) => {
                failed = true;
                eprint!("{e}");
            }
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
