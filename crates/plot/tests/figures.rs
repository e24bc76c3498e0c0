//! End-to-end: synthetic `timeseries.csv` -> PNG figures.
//!
//! Set `PLOT_TEST_KEEP=1` to keep the temp directories (their paths are
//! printed) and look at the figures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use plot::{
    BarLabels, BarSeries, EventMark, PlotError, PlotOptions, TimeSeries, plot_all, plot_all_with,
};

/// A unique, empty temp directory, removed on drop unless PLOT_TEST_KEEP is set.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "plot-test-{}-{}-{}-{name}",
            std::process::id(),
            nanos,
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::env::var_os("PLOT_TEST_KEEP").is_some() {
            eprintln!("kept {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

struct Synth {
    robots: Vec<&'static str>,
    seconds: f64,
    phi_zero: bool,
    drop_column: Option<&'static str>,
}

impl Default for Synth {
    fn default() -> Self {
        Self {
            robots: vec!["r1", "r2", "r3", "r4"],
            seconds: 30.0,
            phi_zero: false,
            drop_column: None,
        }
    }
}

/// A step-response-like run at the 5 ms control tick: the reference steps in
/// X at 2 s, Y at 8 s, Z at 14 s and yaw at 20 s; the payload follows with a
/// damped second-order response.
fn synth_csv(s: &Synth) -> String {
    let mut header = vec![
        "t", "x", "y", "z", "roll", "pitch", "yaw", "x_ref", "y_ref", "z_ref", "yaw_ref",
    ]
    .into_iter()
    .map(str::to_string)
    .collect::<Vec<_>>();
    for group in ["thrust", "phi", "eta"] {
        for id in &s.robots {
            header.push(format!("{group}_{id}"));
        }
    }
    let keep: Vec<bool> = header
        .iter()
        .map(|h| Some(h.as_str()) != s.drop_column)
        .collect();
    let mut out = String::new();
    let names: Vec<&str> = header
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(h, _)| h.as_str())
        .collect();
    writeln!(out, "{}", names.join(",")).unwrap();

    let step = |t: f64, at: f64, to: f64| {
        if t < at {
            0.0
        } else {
            let tau = t - at;
            to * (1.0 - (-1.2 * tau).exp() * ((2.5 * tau).cos() + 0.48 * (2.5 * tau).sin()))
        }
    };
    let refv = |t: f64, at: f64, to: f64| if t < at { 0.0 } else { to };
    let n = (s.seconds / 0.005).round() as usize + 1;
    for i in 0..n {
        let t = i as f64 * 0.005;
        let (x, y) = (step(t, 2.0, 1.0), step(t, 8.0, -0.5));
        let z = 1.0 + step(t, 14.0, 0.5);
        let yaw = step(t, 20.0, 0.5);
        let mut row = vec![
            t,
            x,
            y,
            z,
            0.02 * (3.0 * t).sin(),
            -0.02 * (3.0 * t).cos(),
            yaw,
            refv(t, 2.0, 1.0),
            refv(t, 8.0, -0.5),
            1.0 + refv(t, 14.0, 0.5),
            refv(t, 20.0, 0.5),
        ];
        for (k, _) in s.robots.iter().enumerate() {
            let k = k as f64;
            row.push(4.9 + 0.8 * (-(t - 2.0 - k).powi(2)).exp() + 0.05 * (7.0 * t + k).sin());
        }
        for (k, _) in s.robots.iter().enumerate() {
            let phi = if s.phi_zero {
                0.0
            } else {
                0.1 * (k as f64 + 1.0) * (x - refv(t, 2.0, 1.0))
            };
            row.push(phi);
        }
        for (k, _) in s.robots.iter().enumerate() {
            row.push(0.01 * (t + k as f64).sin());
        }
        let fields: Vec<String> = row
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(v, _)| format!("{v:.6}"))
            .collect();
        writeln!(out, "{}", fields.join(",")).unwrap();
    }
    out
}

fn write_csv(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("timeseries.csv");
    std::fs::write(&path, text).unwrap();
    path
}

/// Checks the PNG signature and that IHDR (the first chunk) says `w`x`h`.
fn assert_png(path: &Path, w: u32, h: u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.len() > 33, "{}: too short", path.display());
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: bad signature",
        path.display()
    );
    assert_eq!(&bytes[8..12], &13u32.to_be_bytes(), "IHDR length");
    assert_eq!(&bytes[12..16], b"IHDR", "{}: first chunk", path.display());
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((width, height), (w, h), "{}: size", path.display());
    // A real figure, not an empty canvas: compressed size well above a blank one.
    assert!(
        bytes.len() > 10_000,
        "{}: only {} bytes",
        path.display(),
        bytes.len()
    );
}

fn names(paths: &[PathBuf]) -> Vec<String> {
    paths
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn plot_all_writes_four_valid_pngs() {
    let dir = TempDir::new("all");
    let csv = write_csv(&dir.0, &synth_csv(&Synth::default()));
    let series = TimeSeries::read_csv(&csv).unwrap();
    assert_eq!(series.len(), 6001);
    assert_eq!(series.robot_ids("thrust"), ["r1", "r2", "r3", "r4"]);
    assert_eq!(series.robot_ids("phi"), ["r1", "r2", "r3", "r4"]);
    assert!(series.robot_ids("nothing").is_empty());

    let out = dir.0.join("figures");
    let written = plot_all(&series, "Step response, 4 robots", &[], &out).unwrap();
    assert_eq!(
        names(&written),
        ["position.png", "path3d.png", "thrust.png", "phi.png"]
    );
    let opts = PlotOptions::default();
    for p in &written {
        assert!(p.starts_with(&out));
        assert_png(p, opts.width, opts.height);
    }
}

#[test]
fn requested_size_is_written_to_ihdr() {
    let dir = TempDir::new("size");
    let csv = write_csv(
        &dir.0,
        &synth_csv(&Synth {
            seconds: 5.0,
            ..Synth::default()
        }),
    );
    let series = TimeSeries::read_csv(&csv).unwrap();
    let opts = PlotOptions {
        width: 900,
        height: 640,
    };
    let written = plot_all_with(&series, "", &[], &dir.0, opts).unwrap();
    assert_eq!(written.len(), 4);
    for p in &written {
        assert_png(p, 900, 640);
    }
}

#[test]
fn no_robot_columns_gives_position_and_path_only() {
    let dir = TempDir::new("norobots");
    let csv = write_csv(
        &dir.0,
        &synth_csv(&Synth {
            robots: vec![],
            seconds: 4.0,
            ..Synth::default()
        }),
    );
    let series = TimeSeries::read_csv(&csv).unwrap();
    let written = plot_all(&series, "no robots", &[], &dir.0).unwrap();
    assert_eq!(names(&written), ["position.png", "path3d.png"]);
    assert!(!dir.0.join("thrust.png").exists());
}

#[test]
fn all_zero_phi_is_not_plotted() {
    let dir = TempDir::new("phizero");
    let csv = write_csv(
        &dir.0,
        &synth_csv(&Synth {
            robots: vec!["a", "b"],
            seconds: 3.0,
            phi_zero: true,
            ..Synth::default()
        }),
    );
    let series = TimeSeries::read_csv(&csv).unwrap();
    let written = plot_all(&series, "pid", &[], &dir.0).unwrap();
    assert_eq!(
        names(&written),
        ["position.png", "path3d.png", "thrust.png"]
    );
}

#[test]
fn missing_required_column_is_named() {
    let dir = TempDir::new("missing");
    let csv = write_csv(
        &dir.0,
        &synth_csv(&Synth {
            seconds: 1.0,
            drop_column: Some("z_ref"),
            ..Synth::default()
        }),
    );
    let err = TimeSeries::read_csv(&csv).unwrap_err();
    match &err {
        PlotError::MissingColumn { path, column } => {
            assert_eq!(column, "z_ref");
            assert_eq!(path, &csv);
        }
        other => panic!("expected MissingColumn, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("z_ref"), "{msg}");
    assert!(msg.contains("timeseries.csv"), "{msg}");
}

#[test]
fn bad_number_names_line_and_column() {
    let text = "t,x,y,z,yaw,x_ref,y_ref,z_ref,yaw_ref,thrust_r1\n\
                0.000,0,0,1,0,0,0,1,0,4.9\n\
                0.005,0,0,1,0,0,0,1,0,oops\n";
    let err = TimeSeries::parse_csv(text, Path::new("run/timeseries.csv")).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(&err, PlotError::BadNumber { line: 3, column, value, .. }
            if column == "thrust_r1" && value == "oops"),
        "{msg}"
    );
    assert!(
        msg.contains("run/timeseries.csv") && msg.contains("line 3"),
        "{msg}"
    );
}

#[test]
fn short_row_names_line() {
    let text = "t,x,y,z,yaw,x_ref,y_ref,z_ref,yaw_ref\n0,0,0,1,0,0,0,1,0\n0.005,0,0\n";
    let err = TimeSeries::parse_csv(text, Path::new("ts.csv")).unwrap_err();
    assert!(
        matches!(
            err,
            PlotError::FieldCount {
                line: 3,
                expected: 9,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn header_only_and_empty_files_are_errors() {
    let header = "t,x,y,z,yaw,x_ref,y_ref,z_ref,yaw_ref\n";
    assert!(matches!(
        TimeSeries::parse_csv(header, Path::new("h.csv")),
        Err(PlotError::NoRows { .. })
    ));
    assert!(matches!(
        TimeSeries::parse_csv("", Path::new("e.csv")),
        Err(PlotError::NoHeader { .. })
    ));
    assert!(matches!(
        TimeSeries::parse_csv("t,x,x\n", Path::new("d.csv")),
        Err(PlotError::DuplicateColumn { column, .. }) if column == "x"
    ));
}

#[test]
fn missing_file_is_named() {
    let dir = TempDir::new("nofile");
    let path = dir.0.join("absent.csv");
    let err = TimeSeries::read_csv(&path).unwrap_err();
    assert!(matches!(err, PlotError::Io { .. }));
    assert!(err.to_string().contains("absent.csv"), "{err}");
}

#[test]
fn nan_values_and_in_memory_series_still_plot() {
    let dir = TempDir::new("nan");
    let n = 400;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.005).collect();
    let mut x: Vec<f64> = t.iter().map(|t| t.sin()).collect();
    x[100] = f64::NAN;
    let mut cols = vec![("t".to_string(), t.clone()), ("x".to_string(), x)];
    for name in ["y", "z", "yaw", "x_ref", "y_ref", "z_ref", "yaw_ref"] {
        cols.push((name.to_string(), vec![0.5; n]));
    }
    cols.push(("thrust_7".to_string(), vec![f64::NAN; n]));
    let series = TimeSeries::from_columns(Path::new("memory"), cols).unwrap();
    assert_eq!(series.column("t"), Some(t.as_slice()));
    assert_eq!(series.robot_ids("thrust"), ["7"]);
    let written = plot_all(&series, "NaN", &[], &dir.0).unwrap();
    assert_eq!(
        names(&written),
        ["position.png", "path3d.png", "thrust.png"]
    );
    for p in &written {
        let bytes = std::fs::read(p).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }

    let short = vec![
        ("t".to_string(), vec![0.0, 1.0]),
        ("x".to_string(), vec![0.0]),
    ];
    assert!(matches!(
        TimeSeries::from_columns(Path::new("memory"), short),
        Err(PlotError::MissingColumn { .. })
    ));
}

#[test]
fn bar_chart_writes_a_png_and_checks_lengths() {
    let dir = TempDir::new("bars");
    let path = dir.0.join("bars.png");
    let categories: Vec<String> = (0..=10)
        .map(|i| {
            if i == 0 {
                "none".into()
            } else {
                format!("robot {i}")
            }
        })
        .collect();
    let bars = |name: &str, v: f64| BarSeries {
        name: name.into(),
        values: vec![v; categories.len()],
        notes: vec!["3/4".into(); categories.len()],
    };
    let labels = BarLabels {
        title: "survival",
        x_label: "failing robot",
        y_label: "%",
    };
    let series = [bars("vgassc", 75.0), bars("pid", 50.0)];
    plot::bar_chart(&path, labels, &categories, &series, 100.0).unwrap();
    assert_png(&path, 1280, 800);
    let mut short = bars("pid", 1.0);
    short.notes.pop();
    let err = plot::bar_chart(&path, labels, &categories, &[short], 100.0).unwrap_err();
    assert!(err.to_string().contains("pid (notes)"), "{err}");
}

#[test]
fn events_are_drawn_inside_the_time_range_only() {
    let dir = TempDir::new("events");
    let csv = write_csv(
        &dir.0,
        &synth_csv(&Synth {
            seconds: 4.0,
            ..Synth::default()
        }),
    );
    let series = TimeSeries::read_csv(&csv).unwrap();
    let png = |events: &[EventMark], sub: &str| {
        let out = dir.0.join(sub);
        plot_all(&series, "events", events, &out).unwrap();
        std::fs::read(out.join("position.png")).unwrap()
    };
    let none = png(&[], "none");
    let inside = png(&[EventMark::new(2.0, "robot 7 fails")], "inside");
    let outside = png(&[EventMark::new(99.0, "later")], "outside");
    assert_ne!(none, inside, "an event inside the range changes the figure");
    assert_eq!(none, outside, "an event outside the range is not drawn");
}

#[test]
fn a_held_column_follows_the_other_record_and_is_drawn() {
    let dir = TempDir::new("held");
    let t: Vec<f64> = (0..10).map(f64::from).collect();
    let mut cols = vec![("t".to_string(), t)];
    for name in ["x", "y", "z", "yaw", "x_ref", "y_ref", "z_ref", "yaw_ref"] {
        cols.push((name.to_string(), vec![1.0; 10]));
    }
    let series = TimeSeries::from_columns(Path::new("memory"), cols).unwrap();
    // The other record starts at 2.5 s and steps down at 6 s.
    let held = series
        .clone()
        .with_held_column(plot::FLOWN_Z_REF, &[2.5, 4.0, 6.0], &[2.0, 2.0, 0.5])
        .unwrap();
    let z = held.column(plot::FLOWN_Z_REF).unwrap();
    assert!(z[..3].iter().all(|v| v.is_nan()), "{z:?}");
    assert_eq!(&z[3..], &[2.0, 2.0, 2.0, 0.5, 0.5, 0.5, 0.5]);
    let err = held
        .clone()
        .with_held_column(plot::FLOWN_Z_REF, &[0.0], &[1.0])
        .unwrap_err();
    assert!(err.to_string().contains("more than once"), "{err}");
    let png = |s: &TimeSeries, sub: &str| {
        let out = dir.0.join(sub);
        plot_all(s, "held", &[], &out).unwrap();
        std::fs::read(out.join("position.png")).unwrap()
    };
    assert_ne!(png(&series, "plain"), png(&held, "flown"));
}
