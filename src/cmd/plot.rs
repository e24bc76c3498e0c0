//! `scratchteam plot LOG --out DIR`: the paper-style figures from a flight record: a
//! `timeseries.csv` (as `sim` and `sitl` write it: the plant's true state) or a
//! `controller.csv` (as `fly --controller-csv` writes it: what the daemon's controller
//! saw). The format is told by the header.
//!
//! From a controller.csv the position and yaw are the daemon's estimate rebuilt from the
//! reference and the error: `psi = yaw_ref + e_psi`, `[x, y] = [x_ref, y_ref] +
//! R(psi) [e_x, e_y]` (the error's horizontal components are in the heading frame),
//! `z = z_ref + e_z`, roll and pitch = `e_phi`, `e_theta` (the reference is level);
//! `thrust_<id>` is the controller's `u_<id>`; `phi_<id>` and `eta_<id>` are copied. Such
//! figures say so in their title ("daemon's estimate").
//!
//! Events are marked when a summary.json lies beside the log (as `sim`, `sitl` and `demo`
//! leave it): its `events` (u0 latch, targets, mass/COM, failures, crash) and, from a
//! daemon summary, its `failsafe_events`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};

#[derive(clap::Args)]
pub struct Args {
    /// A timeseries.csv (`scratchteam sim` / `sitl`) or a controller.csv
    /// (`scratchteam fly --controller-csv`).
    log: PathBuf,
    /// Where to write the PNG figures.
    #[arg(long, default_value = "out/plot")]
    out: PathBuf,
    /// Figure title (default: the log's directory name).
    #[arg(long)]
    title: Option<String>,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let (series, source) = read_series(&args.log)?;
    let mut title = args.title.clone().unwrap_or_else(|| {
        args.log
            .parent()
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "flight".into())
    });
    if source == Source::Controller {
        title.push_str(" (daemon's estimate)");
    }
    let summary = args.log.with_file_name("summary.json");
    let events = if summary.is_file() {
        let text = std::fs::read_to_string(&summary)
            .with_context(|| format!("reading {}", summary.display()))?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not JSON", summary.display()))?;
        event_marks(&value)
    } else {
        Vec::new()
    };
    for path in plot::plot_all(&series, &title, &events, &args.out)? {
        println!("{}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The event markers a summary holds: a flight summary's `events` (`t_s`, `what`) and a
/// daemon summary's `failsafe_events` (`time_s`, `rule`, `action`). Entries without a
/// finite time are skipped.
pub fn event_marks(summary: &serde_json::Value) -> Vec<plot::EventMark> {
    let list = |key: &str| {
        summary[key]
            .as_array()
            .map(Vec::as_slice)
            .unwrap_or_default()
            .to_vec()
    };
    let mut marks = Vec::new();
    for e in list("events") {
        if let (Some(t), Some(what)) = (e["t_s"].as_f64(), e["what"].as_str()) {
            marks.push(plot::EventMark::new(t, what));
        }
    }
    for e in list("failsafe_events") {
        if let (Some(t), Some(rule), Some(action)) = (
            e["time_s"].as_f64(),
            e["rule"].as_str(),
            e["action"].as_str(),
        ) {
            marks.push(plot::EventMark::new(
                t,
                format!("failsafe {rule}: {action}"),
            ));
        }
    }
    marks.retain(|m| m.t.is_finite());
    marks
}

/// The tick times and Z reference of a daemon's controller.csv, if it can be read (the
/// reference the daemon flew, which its failsafe descent lowers).
pub fn controller_reference(path: &Path) -> Option<(Vec<f64>, Vec<f64>)> {
    let text = std::fs::read_to_string(path).ok()?;
    let cols = columns(&text, path).ok()?;
    let get = |name: &str| cols.iter().find(|(n, _)| n == name).map(|(_, v)| v.clone());
    Some((get("t")?, get("z_ref")?))
}

/// Which kind of log a CSV is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// The plant's true state (`sim`, `sitl`).
    Timeseries,
    /// What the daemon's controller saw (`fly --controller-csv`).
    Controller,
}

/// A timeseries.csv as it is, a controller.csv (header has `e_x`, no `x`) mapped.
fn read_series(path: &Path) -> anyhow::Result<(plot::TimeSeries, Source)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let header: Vec<&str> = text
        .lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    if header.contains(&"e_x") && !header.contains(&"x") {
        Ok((controller_series(&text, path)?, Source::Controller))
    } else {
        Ok((
            plot::TimeSeries::parse_csv(&text, path)?,
            Source::Timeseries,
        ))
    }
}

/// Columns of a plain CSV of floats, by header name, in header order.
fn columns(text: &str, path: &Path) -> anyhow::Result<Vec<(String, Vec<f64>)>> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        bail!("{}: empty file", path.display());
    };
    let mut cols: Vec<(String, Vec<f64>)> = header
        .split(',')
        .map(|h| (h.trim().to_owned(), Vec::new()))
        .collect();
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != cols.len() {
            // The last line of a killed daemon may be cut short: stop there.
            if i + 1 == text.lines().count() {
                break;
            }
            bail!(
                "{}:{}: {} fields, the header has {}",
                path.display(),
                i + 1,
                fields.len(),
                cols.len()
            );
        }
        for (c, f) in cols.iter_mut().zip(fields) {
            let v: f64 = f.trim().parse().with_context(|| {
                format!("{}:{}: {:?} is not a number", path.display(), i + 1, f)
            })?;
            c.1.push(v);
        }
    }
    Ok(cols)
}

/// A controller.csv mapped to the columns `plot` draws (see the module doc).
fn controller_series(text: &str, path: &Path) -> anyhow::Result<plot::TimeSeries> {
    let cols = columns(text, path)?;
    let get = |name: &str| -> anyhow::Result<&[f64]> {
        cols.iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
            .with_context(|| format!("{}: no column {name}", path.display()))
    };
    let (xr, yr, zr, yawr) = (get("x_ref")?, get("y_ref")?, get("z_ref")?, get("yaw_ref")?);
    let (ex, ey, ez, epsi) = (get("e_x")?, get("e_y")?, get("e_z")?, get("e_psi")?);
    let n = xr.len();
    let mut x = Vec::with_capacity(n);
    let mut y = Vec::with_capacity(n);
    let mut z = Vec::with_capacity(n);
    let mut yaw = Vec::with_capacity(n);
    for k in 0..n {
        let psi = yawr[k] + epsi[k];
        let (s, c) = psi.sin_cos();
        let psi = s.atan2(c); // wrapped to (-pi, pi]
        x.push(xr[k] + c * ex[k] - s * ey[k]);
        y.push(yr[k] + s * ex[k] + c * ey[k]);
        z.push(zr[k] + ez[k]);
        yaw.push(psi);
    }
    let mut out: Vec<(String, Vec<f64>)> = vec![
        ("t".into(), get("t")?.to_vec()),
        ("x".into(), x),
        ("y".into(), y),
        ("z".into(), z),
        ("roll".into(), get("e_phi")?.to_vec()),
        ("pitch".into(), get("e_theta")?.to_vec()),
        ("yaw".into(), yaw),
        ("x_ref".into(), xr.to_vec()),
        ("y_ref".into(), yr.to_vec()),
        ("z_ref".into(), zr.to_vec()),
        ("yaw_ref".into(), yawr.to_vec()),
    ];
    for (name, v) in &cols {
        if let Some(id) = name
            .strip_prefix("u_")
            .filter(|id| id.parse::<u32>().is_ok())
        {
            out.push((format!("thrust_{id}"), v.clone()));
        }
    }
    for (name, v) in &cols {
        if name.starts_with("phi_") || name.starts_with("eta_") {
            out.push((name.clone(), v.clone()));
        }
    }
    Ok(plot::TimeSeries::from_columns(path, out)?)
}
