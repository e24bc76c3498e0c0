//! Paper-style PNG figures from the simulator's `timeseries.csv`.
//!
//! The figures mirror the paper's (Fig. sim_rec and friends):
//! - `position.png`: X, Y, Z and their references against time on the left
//!   axis, yaw and its reference on the right axis, and the Z reference the daemon
//!   flew when the series has a [`FLOWN_Z_REF`] column;
//! - `path3d.png`: the payload's 3-D path with the reference;
//! - `thrust.png`: thrust per robot (when `thrust_<id>` columns exist);
//! - `phi.png`: the VG-ASSC integrator φ per robot (when `phi_<id>`
//!   columns exist and are not all zero).
//!
//! Events ([`EventMark`]: u0 latch, target, mass/COM change, failure, failsafe, crash) are
//! vertical lines on every time-axis figure. The yaw axis puts its zero on the position
//! axis' zero, the 3-D path has one scale on all axes, and robots with identical values
//! share one line named for all of them.
//!
//! Text is drawn with an embedded DejaVu Sans (no system fonts needed) and
//! PNGs are encoded directly from an RGB buffer. Every line is reduced to at
//! most [`MAX_POINTS_PER_LINE`] points (min/max bucketing keeps spikes).
//!
//! ```no_run
//! use std::path::Path;
//! let series = plot::TimeSeries::read_csv(Path::new("out/timeseries.csv"))?;
//! let events = [plot::EventMark::new(18.0, "u0 latch")];
//! let written = plot::plot_all(&series, "Hover, 4 robots", &events, Path::new("out/figures"))?;
//! # Ok::<(), plot::PlotError>(())
//! ```

mod axes;
mod bars;
mod decimate;
mod error;
mod figures;
mod marks;
mod series;

use std::path::{Path, PathBuf};

pub use bars::{BarLabels, BarSeries, bar_chart};
pub use decimate::MAX_POINTS_PER_LINE;
pub use error::PlotError;
pub use figures::{FLOWN_Z_REF, PlotOptions, plot_all_with};
pub use marks::EventMark;
pub use series::{REQUIRED_COLUMNS, TimeSeries};

/// Draws every figure the series has data for into `out_dir` at the default
/// size ([`PlotOptions::default`], 1280x800) and returns the written paths.
pub fn plot_all(
    series: &TimeSeries,
    title: &str,
    events: &[EventMark],
    out_dir: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    plot_all_with(series, title, events, out_dir, PlotOptions::default())
}
