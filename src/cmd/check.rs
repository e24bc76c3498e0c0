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
                envelope_warnings(&loaded.team);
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

/// Warns, naming each, about the design polytope's vertices that some robot-level realization
/// cannot hover (no thrusts inside the robots' limits hold the payload still): the design
/// assumes they all can (sec. 4.1.2), and no controller flies one that cannot.
fn envelope_warnings(team: &Team) {
    let bad = scenario::hover::unhoverable_vertices(team);
    if bad.is_empty() {
        return;
    }
    let total = team::model::vertices(team).len();
    println!(
        "  warning: {} of the design's {total} polytope vertices cannot hover robot by robot (design.mass_range, design.com_range and the failures are wider than the robots can carry):",
        bad.len()
    );
    for v in &bad {
        let cases: Vec<String> = v
            .failing
            .iter()
            .map(|(ids, h)| {
                let off = if ids.is_empty() {
                    "none failed".to_string()
                } else {
                    let ids: Vec<String> = ids.iter().map(u32::to_string).collect();
                    format!("robot {} off", ids.join("+"))
                };
                match h {
                    Some(h) => format!("{off}: headroom {h:.3}"),
                    None => format!("{off}: no hover at all"),
                }
            })
            .collect();
        println!(
            "    {} ({} of {} realizations): {}",
            v.label,
            v.failing.len(),
            v.realizations,
            cases.join("; ")
        );
    }
}
