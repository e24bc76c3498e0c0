//! `scratchteam sweep CONFIG --out DIR [--shard K/N]` and `scratchteam sweep --merge DIR...`:
//! the robustness map over the design envelope (crates/scenario/src/sweep.rs), flown in
//! parallel in one process; shards let an existing batch scheduler (Slurm array jobs, GNU
//! parallel, Kubernetes Jobs) run a campaign larger than one machine.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use rayon::prelude::*;
use scenario::sweep::{self, CaseResult, SweepSpec};

#[derive(clap::Args)]
pub struct Args {
    /// Team config (its gain file is CONFIG with `.gains.toml`).
    #[arg(required_unless_present = "merge")]
    config: Option<PathBuf>,
    /// Output directory (sweep.csv, robustness.md, survival.png).
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Run only slice K of N (0-based), e.g. `--shard 3/16`.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Merge the sweep.csv files of these shard directories into --out instead of flying.
    #[arg(long, num_args = 1.., conflicts_with = "config")]
    merge: Vec<PathBuf>,
    /// Masses per grid over [m1, m2].
    #[arg(long, default_value_t = 3)]
    masses: usize,
    /// Controllers to fly, comma-separated: vgassc, pid (tuned to the paper's PID rise
    /// times), pid_vgassc (tuned to VG-ASSC's).
    #[arg(long, value_delimiter = ',', default_value = "vgassc,pid", value_parser = parse_controller)]
    controllers: Vec<scenario::ControllerKind>,
    /// Team name for the survival chart's title when merging (default: the team config's
    /// name; "merged shards" when merging without it).
    #[arg(long)]
    team: Option<String>,
}

fn parse_controller(s: &str) -> Result<scenario::ControllerKind, String> {
    scenario::ControllerKind::from_name(s)
        .ok_or_else(|| format!("unknown controller `{s}` (vgassc, pid, pid_vgassc)"))
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s.split_once('/').ok_or("expected K/N, e.g. 0/4")?;
    let (k, n): (usize, usize) = (
        k.parse().map_err(|_| format!("K `{k}` is not a number"))?,
        n.parse().map_err(|_| format!("N `{n}` is not a number"))?,
    );
    if n == 0 || k >= n {
        return Err(format!("need 0 <= K < N, got {k}/{n}"));
    }
    Ok((k, n))
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let results = if args.merge.is_empty() {
        fly(args)?
    } else {
        let mut all = Vec::new();
        for dir in &args.merge {
            all.extend(sweep::read_csv(&dir.join("sweep.csv"))?);
        }
        all.sort_by_key(|r| r.case.index);
        let before = all.len();
        all.dedup_by_key(|r| r.case.index);
        if all.len() != before {
            bail!(
                "the merged shards overlap: {} duplicate cases",
                before - all.len()
            );
        }
        all
    };
    let team_name = match (&args.team, &args.config) {
        (Some(name), _) => name.clone(),
        (None, Some(config)) => team::Team::load(config)?.team.config.name,
        (None, None) => "merged shards".to_string(),
    };
    write(&args.out, &team_name, &results)?;
    print!("{}", sweep::table(&results));
    println!("outputs in {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

fn fly(args: &Args) -> anyhow::Result<Vec<CaseResult>> {
    let config = args
        .config
        .as_ref()
        .expect("clap requires CONFIG without --merge");
    let team = team::Team::load(config)?.team;
    let g = rfc::load_certified(&team, &config.with_extension("gains.toml"))?.gains;
    let gains = control::TeamGains {
        f: g.f,
        g: g.g,
        phi_range: g.scale.phi_range,
    };
    let spec = SweepSpec {
        masses: args.masses,
        controllers: args.controllers.clone(),
        ..SweepSpec::default()
    };
    let mut cases = sweep::cases(&team, &spec);
    if let Some((k, n)) = args.shard {
        cases = sweep::shard(cases, k, n);
    }
    let progress = crate::progress::Progress::new("sweep".into(), cases.len() as u64, "flights");
    let results: Result<Vec<CaseResult>, _> = cases
        .par_iter()
        .map(|case| {
            let r = sweep::run_case(config, &team, &gains, &spec, case);
            progress.inc();
            r
        })
        .collect();
    progress.finish();
    Ok(results?)
}

fn write(dir: &Path, team: &str, results: &[CaseResult]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let csv = dir.join("sweep.csv");
    sweep::write_csv(
        std::io::BufWriter::new(
            std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?,
        ),
        results,
    )?;
    std::fs::write(dir.join("robustness.md"), sweep::table(results))?;
    survival_picture(&dir.join("survival.png"), team, results)
}

/// survival.png: per failing robot, the share of flights each controller survived, with
/// the counts behind each share.
fn survival_picture(path: &Path, team: &str, results: &[CaseResult]) -> anyhow::Result<()> {
    let mut robots: Vec<Option<u32>> = results.iter().map(|r| r.case.robot).collect();
    robots.sort();
    robots.dedup();
    let mut controllers: Vec<scenario::ControllerKind> =
        results.iter().map(|r| r.case.controller).collect();
    controllers.sort_by_key(|c| c.name());
    controllers.dedup();
    let series = controllers
        .iter()
        .map(|&c| {
            let cells: Vec<(usize, usize)> = robots
                .iter()
                .map(|&robot| {
                    let cell: Vec<&CaseResult> = results
                        .iter()
                        .filter(|r| r.case.controller == c && r.case.robot == robot)
                        .collect();
                    (cell.iter().filter(|r| r.survived).count(), cell.len())
                })
                .collect();
            plot::BarSeries {
                name: c.name().to_string(),
                values: cells
                    .iter()
                    .map(|&(ok, n)| 100.0 * ok as f64 / n.max(1) as f64)
                    .collect(),
                notes: cells.iter().map(|(ok, n)| format!("{ok}/{n}")).collect(),
            }
        })
        .collect::<Vec<_>>();
    let labels: Vec<String> = robots
        .iter()
        .map(|r| r.map_or("none".to_string(), |id| format!("robot {id}")))
        .collect();
    let title = format!("{team}: survival over the design envelope, by failing robot");
    plot::bar_chart(
        path,
        plot::BarLabels {
            title: &title,
            x_label: "robot that fails during the flight",
            y_label: "flights survived [%] (counts above the bars)",
        },
        &labels,
        &series,
        100.0,
    )?;
    Ok(())
}
