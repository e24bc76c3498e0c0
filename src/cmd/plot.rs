//! `scratchteam plot LOG --out DIR`: the paper-style figures from a time series
//! (`timeseries.csv` as `sim` and `sitl` write it).

use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A timeseries.csv written by `scratchteam sim` or `scratchteam sitl`.
    log: PathBuf,
    /// Where to write the PNG figures.
    #[arg(long, default_value = "out/plot")]
    out: PathBuf,
    /// Figure title (default: the log's directory name).
    #[arg(long)]
    title: Option<String>,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let series = plot::TimeSeries::read_csv(&args.log)?;
    let title = args.title.clone().unwrap_or_else(|| {
        args.log
            .parent()
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "flight".into())
    });
    for path in plot::plot_all(&series, &title, &args.out)? {
        println!("{}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
