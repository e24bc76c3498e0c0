//! Draws the figures for one run:
//! `cargo run -p plot --example plot_csv -- <timeseries.csv> <out_dir> [title]`

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (csv, out) = match (args.first(), args.get(1)) {
        (Some(csv), Some(out)) => (PathBuf::from(csv), PathBuf::from(out)),
        _ => {
            eprintln!("usage: plot_csv <timeseries.csv> <out_dir> [title]");
            return ExitCode::from(2);
        }
    };
    let title = args.get(2).map(String::as_str).unwrap_or("");
    let result = plot::TimeSeries::read_csv(&csv)
        .and_then(|series| plot::plot_all(&series, title, &[], &out));
    match result {
        Ok(paths) => {
            for p in paths {
                println!("{}", p.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
