//! The figures: drawing with plotters into an RGB buffer, encoding with png.

use std::error::Error;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::{CoordTranslate, Shift};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontStyle, register_font};

use crate::axes::{align_zero, equal_spans};
use crate::decimate::{MAX_POINTS_PER_LINE, line_segments, padded_range, stride_indices};
use crate::marks::label_rows;
use crate::{EventMark, PlotError, TimeSeries};

/// Font family name the embedded DejaVu Sans is registered under; it is
/// also plotters' default family, so every label uses it.
pub(crate) const FONT: &str = "sans-serif";

const TITLE_PX: u32 = 30;
const DESC_PX: u32 = 22;
const LABEL_PX: u32 = 18;
const LEGEND_PX: u32 = 18;
const LINE_PX: u32 = 2;
const REF_PX: u32 = 2;
const DASH_PX: u32 = 9;
const GAP_PX: u32 = 6;

/// matplotlib's "tab10" cycle, the look of the paper's figures.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const GRID: RGBColor = RGBColor(225, 225, 225);
const YAW: RGBColor = RGBColor(0, 0, 0);
const EVENT: RGBColor = RGBColor(90, 90, 90);
const FLOWN: RGBColor = RGBColor(0, 100, 0);
/// Optional column: the Z reference the daemon flew (see [`TimeSeries::with_held_column`]).
pub const FLOWN_Z_REF: &str = "z_ref_flown";
const EVENT_PX: u32 = 15;

/// Size of every figure in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlotOptions {
    pub width: u32,
    pub height: u32,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 800,
        }
    }
}

type DrawError = Box<dyn Error>;
type Area<'b> = DrawingArea<BitMapBackend<'b>, Shift>;

fn register_fonts() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// Draws into a white RGB canvas of `opts`' size and writes it to `path` as PNG.
pub(crate) fn render(
    path: &Path,
    opts: PlotOptions,
    draw: impl FnOnce(&Area<'_>) -> Result<(), DrawError>,
) -> Result<(), PlotError> {
    let PlotOptions { width, height } = opts;
    if !(200..=8000).contains(&width) || !(200..=8000).contains(&height) {
        return Err(PlotError::BadSize {
            path: path.to_path_buf(),
            width,
            height,
        });
    }
    register_fonts()?;
    let draw_error = |e: DrawError| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut buf = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(e.into()))?;
        draw(&root).map_err(draw_error)?;
        root.present().map_err(|e| draw_error(e.into()))?;
    }
    write_png(path, width, height, &buf)
}

fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), PlotError> {
    let file = File::create(path).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let encode_error = |e: png::EncodingError| PlotError::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(encode_error)?;
    writer.write_image_data(rgb).map_err(encode_error)?;
    writer.finish().map_err(encode_error)
}

fn required<'s>(series: &'s TimeSeries, name: &str) -> Result<&'s [f64], PlotError> {
    series.column(name).ok_or_else(|| PlotError::MissingColumn {
        path: series.source().to_path_buf(),
        column: name.to_string(),
    })
}

fn caption(title: &str, what: &str) -> String {
    if title.is_empty() {
        what.to_string()
    } else if what.is_empty() {
        title.to_string()
    } else {
        format!("{title} — {what}")
    }
}

/// Tick label formatter for an axis spanning `lo..hi`: as many decimals as
/// the tick step needs, and no "-0".
fn ticks(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let step = ((hi - lo).abs() / 10.0).max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        match s.strip_prefix('-') {
            Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
            _ => s,
        }
    }
}

/// How one line is drawn.
#[derive(Clone, Copy)]
struct Pen {
    color: RGBColor,
    dashed: bool,
}

impl Pen {
    fn solid(color: RGBColor) -> Self {
        Self {
            color,
            dashed: false,
        }
    }
    fn dashed(color: RGBColor) -> Self {
        Self {
            color,
            dashed: true,
        }
    }
    fn style(self) -> ShapeStyle {
        let w = if self.dashed { REF_PX } else { LINE_PX };
        self.color.stroke_width(w)
    }
}

/// What a legend entry shows before its label.
#[derive(Clone, Copy)]
enum Mark {
    Line(Pen),
    Dot(RGBColor),
    Triangle(RGBColor),
}

/// Legend entries in drawing order; drawn in a column right of the chart so
/// it never hides data.
#[derive(Default)]
struct Legend {
    entries: Vec<(String, Mark)>,
}

const LEGEND_SAMPLE_PX: i32 = 36;
const LEGEND_PAD_PX: i32 = 12;

impl Legend {
    fn push(&mut self, label: impl Into<String>, mark: Mark) {
        self.entries.push((label.into(), mark));
    }

    /// Width the legend column needs, from the widest label.
    fn width(&self, area: &Area<'_>) -> Result<u32, DrawError> {
        let font: TextStyle = (FONT, LEGEND_PX).into();
        let mut text = 0;
        for (label, _) in &self.entries {
            text = text.max(area.estimate_text_size(label, &font)?.0);
        }
        Ok(text + (LEGEND_SAMPLE_PX + 3 * LEGEND_PAD_PX) as u32 + 16)
    }

    /// Draws the boxed legend at the top of `area` (its own coordinates),
    /// shrinking rows when there are too many entries for the height.
    fn draw(&self, area: &Area<'_>, top: i32) -> Result<(), DrawError> {
        if self.entries.is_empty() {
            return Ok(());
        }
        let (w, h) = area.dim_in_pixel();
        let n = self.entries.len() as i32;
        let avail = h as i32 - top - 2 * LEGEND_PAD_PX - 10;
        let row = (avail / n).clamp(8, (LEGEND_PX as i32 * 3) / 2);
        let font_px = (LEGEND_PX as i32).min(row * 5 / 6).max(7);
        let font = (FONT, font_px)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        let (x0, x1) = (8, w as i32 - 8);
        let y1 = top + 2 * LEGEND_PAD_PX + n * row;
        area.draw(&Rectangle::new([(x0, top), (x1, y1)], WHITE.filled()))?;
        area.draw(&Rectangle::new([(x0, top), (x1, y1)], BLACK.mix(0.6)))?;
        for (k, (label, mark)) in self.entries.iter().enumerate() {
            let y = top + LEGEND_PAD_PX + k as i32 * row + row / 2;
            let sx = x0 + LEGEND_PAD_PX;
            let mid = sx + LEGEND_SAMPLE_PX / 2;
            match *mark {
                Mark::Line(pen) if pen.dashed => area.draw(&DashedPathElement::new(
                    vec![(sx, y), (sx + LEGEND_SAMPLE_PX, y)],
                    7,
                    4,
                    pen.style(),
                ))?,
                Mark::Line(pen) => area.draw(&PathElement::new(
                    vec![(sx, y), (sx + LEGEND_SAMPLE_PX, y)],
                    pen.style(),
                ))?,
                Mark::Dot(c) => area.draw(&Circle::new((mid, y), 6, c.filled()))?,
                Mark::Triangle(c) => area.draw(&TriangleMarker::new((mid, y), 8, c.filled()))?,
            }
            let tx = sx + LEGEND_SAMPLE_PX + LEGEND_PAD_PX;
            area.draw(&Text::new(label.clone(), (tx, y), font.clone()))?;
        }
        Ok(())
    }
}

/// Title across the top, then the chart area and the legend column.
fn layout<'b>(
    root: &Area<'b>,
    caption_text: &str,
    legend: &Legend,
) -> Result<(Area<'b>, Area<'b>), DrawError> {
    let body = root
        .margin(14, 0, 0, 0)
        .titled(caption_text, (FONT, TITLE_PX))?;
    let (w, _) = body.dim_in_pixel();
    let legend_w = legend.width(&body)?.min(w / 2);
    Ok(body.split_horizontally(w - legend_w))
}

/// Strokes a polyline given in backend pixels onto `root`.
///
/// plotters fills a wide path as one polygon, which leaves holes where the
/// path doubles back (a step response overshooting and returning, min/max
/// pairs). So the pixels are de-duplicated and the path is cut into pieces
/// at every turn sharper than 90 degrees and every 64 points; each piece is
/// filled on its own. Dashed pens keep their dash phase within a piece.
fn stroke_pixels(
    root: &Area<'_>,
    pixels: impl IntoIterator<Item = (i32, i32)>,
    pen: Pen,
) -> Result<(), DrawError> {
    let base = root.get_base_pixel();
    let style = pen.style();
    let flush = |piece: Vec<(i32, i32)>| -> Result<(), DrawError> {
        match piece.len() {
            0 => {}
            1 => root.draw(&Circle::new(piece[0], LINE_PX.div_ceil(2), style.filled()))?,
            _ if pen.dashed => root.draw(&DashedPathElement::new(piece, DASH_PX, GAP_PX, style))?,
            _ => root.draw(&PathElement::new(piece, style))?,
        }
        Ok(())
    };
    let mut piece: Vec<(i32, i32)> = Vec::new();
    for (px, py) in pixels {
        let p = (px - base.0, py - base.1);
        if piece.last() == Some(&p) {
            continue;
        }
        if let [.., a, b] = piece[..] {
            let turn_back = (b.0 - a.0) * (p.0 - b.0) + (b.1 - a.1) * (p.1 - b.1) < 0;
            if turn_back || piece.len() >= 64 {
                flush(std::mem::take(&mut piece))?;
                piece.push(b);
            }
        }
        piece.push(p);
    }
    flush(piece)
}

/// Draws data points through `coord` (a chart's coordinate spec) onto `root`.
fn stroke<C: CoordTranslate>(
    root: &Area<'_>,
    coord: &C,
    points: impl IntoIterator<Item = C::From>,
    pen: Pen,
) -> Result<(), DrawError> {
    stroke_pixels(root, points.into_iter().map(|p| coord.translate(&p)), pen)
}

/// Draws one (t, y) line, broken at non-finite values and decimated.
fn draw_line<C: CoordTranslate<From = (f64, f64)>>(
    root: &Area<'_>,
    coord: &C,
    t: &[f64],
    y: &[f64],
    pen: Pen,
) -> Result<(), DrawError> {
    for seg in line_segments(t, y, MAX_POINTS_PER_LINE) {
        stroke(root, coord, seg, pen)?;
    }
    Ok(())
}

/// Marks each event inside `t0..t1` with a dotted vertical line over the value range
/// `v0..v1` of the chart `coord`, and its label near the top; labels of close events are
/// stacked in rows so that none hides another, and a label that would run past the right
/// edge is put left of its line. An event just after the last sample (a crash ends the
/// series within one step of it) is drawn at the end.
fn draw_events<C: CoordTranslate<From = (f64, f64)>>(
    root: &Area<'_>,
    coord: &C,
    events: &[EventMark],
    (t0, t1): (f64, f64),
    (v0, v1): (f64, f64),
) -> Result<(), DrawError> {
    let slack = 0.005 * (t1 - t0);
    let shown: Vec<(f64, &str)> = events
        .iter()
        .filter(|e| e.t.is_finite() && e.t >= t0 && e.t <= t1 + slack)
        .map(|e| (e.t.min(t1), e.label.as_str()))
        .collect();
    if shown.is_empty() {
        return Ok(());
    }
    let font = (FONT, EVENT_PX)
        .into_font()
        .color(&EVENT)
        .pos(Pos::new(HPos::Left, VPos::Top));
    let base = root.get_base_pixel();
    let local = |(x, y): (i32, i32)| (x - base.0, y - base.1);
    let right = local(coord.translate(&(t1, v1))).0;
    let mut starts = Vec::with_capacity(shown.len());
    let mut widths = Vec::with_capacity(shown.len());
    for &(t, label) in &shown {
        let x = local(coord.translate(&(t, v1))).0;
        let w = root.estimate_text_size(label, &font)?.0;
        starts.push(if x + 3 + w as i32 <= right {
            x + 3
        } else {
            x - 3 - w as i32
        });
        widths.push(w);
    }
    let rows = label_rows(&starts, &widths, 6);
    let style = EVENT.mix(0.8).stroke_width(1);
    for ((&(t, label), &x), row) in shown.iter().zip(&starts).zip(rows) {
        let top = local(coord.translate(&(t, v1)));
        let bottom = local(coord.translate(&(t, v0)));
        root.draw(&DashedPathElement::new(vec![top, bottom], 3, 4, style))?;
        let y = top.1 + 4 + row as i32 * (EVENT_PX as i32 + 3);
        root.draw(&Text::new(label.to_string(), (x, y), font.clone()))?;
    }
    Ok(())
}

/// Top of the plotting area inside `area`, to align the legend with it.
const CHART_MARGIN_PX: i32 = 20;

/// `position.png`: X, Y, Z (solid) and references (dashed) on the left
/// axis, yaw and its reference on the right axis (its zero on the left axis' zero), the
/// events as vertical lines.
pub(crate) fn position(
    series: &TimeSeries,
    title: &str,
    events: &[EventMark],
    path: &Path,
    opts: PlotOptions,
) -> Result<(), PlotError> {
    let t = series.t();
    let axes = [
        ("x", "x_ref", "X", PALETTE[0]),
        ("y", "y_ref", "Y", PALETTE[1]),
        ("z", "z_ref", "Z", PALETTE[2]),
    ];
    let mut lines = Vec::new();
    let mut legend = Legend::default();
    for (name, ref_name, label, color) in axes {
        lines.push((required(series, name)?, Pen::solid(color)));
        lines.push((required(series, ref_name)?, Pen::dashed(color)));
        legend.push(label, Mark::Line(Pen::solid(color)));
        legend.push(format!("{label} ref"), Mark::Line(Pen::dashed(color)));
    }
    // The reference the daemon flew (a failsafe descent lowers it), when recorded.
    let flown = series.column(FLOWN_Z_REF);
    if let Some(z) = flown {
        lines.push((z, Pen::dashed(FLOWN)));
        legend.push("Z ref flown by the daemon", Mark::Line(Pen::dashed(FLOWN)));
    }
    let yaw = required(series, "yaw")?;
    let yaw_ref = required(series, "yaw_ref")?;
    legend.push("Yaw (right axis)", Mark::Line(Pen::solid(YAW)));
    legend.push("Yaw ref (right axis)", Mark::Line(Pen::dashed(YAW)));

    let (t0, t1) = padded_range(t, 0.0);
    let ((p0, p1), (w0, w1)) = align_zero(
        padded_range(lines.iter().flat_map(|(v, _)| v.iter()), 0.08),
        padded_range(yaw.iter().chain(yaw_ref), 0.08),
    );

    let (ft, fp, fw) = (ticks(t0, t1), ticks(p0, p1), ticks(w0, w1));
    render(path, opts, |root| {
        let (plot_area, legend_area) = layout(root, &caption(title, "position and yaw"), &legend)?;
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(CHART_MARGIN_PX)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .right_y_label_area_size(90)
            .build_cartesian_2d(t0..t1, p0..p1)?
            .set_secondary_coord(t0..t1, w0..w1);
        chart
            .configure_mesh()
            .x_desc("Time [s]")
            .y_desc("Position [m]")
            .x_label_formatter(&ft)
            .y_label_formatter(&fp)
            .axis_desc_style((FONT, DESC_PX))
            .label_style((FONT, LABEL_PX))
            .light_line_style(GRID)
            .bold_line_style(GRID)
            .draw()?;
        chart
            .configure_secondary_axes()
            .y_desc("Yaw [rad]")
            .y_label_formatter(&fw)
            .axis_desc_style((FONT, DESC_PX))
            .label_style((FONT, LABEL_PX))
            .draw()?;
        // References first so the responses are drawn over them.
        let left = chart.as_coord_spec();
        let right = chart.borrow_secondary().as_coord_spec();
        for (values, pen) in lines.iter().filter(|(_, p)| p.dashed) {
            draw_line(root, left, t, values, *pen)?;
        }
        draw_line(root, right, t, yaw_ref, Pen::dashed(YAW))?;
        draw_line(root, right, t, yaw, Pen::solid(YAW))?;
        for (values, pen) in lines.iter().filter(|(_, p)| !p.dashed) {
            draw_line(root, left, t, values, *pen)?;
        }
        draw_events(root, left, events, (t0, t1), (p0, p1))?;
        legend.draw(&legend_area, CHART_MARGIN_PX)
    })
}

/// Reference positions where the reference changes (waypoints), at most
/// `max` of them; `None` when the reference moves continuously.
fn waypoints(xr: &[f64], yr: &[f64], zr: &[f64], max: usize) -> Option<Vec<(f64, f64, f64)>> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for ((&x, &y), &z) in xr.iter().zip(yr).zip(zr) {
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            continue;
        }
        if out.last() != Some(&(x, y, z)) {
            if out.len() == max {
                return None;
            }
            out.push((x, y, z));
        }
    }
    Some(out)
}

type P3 = (f64, f64, f64);

fn finite3(p: &P3) -> bool {
    p.0.is_finite() && p.1.is_finite() && p.2.is_finite()
}

/// World (x, y, z) decimated by uniform stride, as plotters points
/// (x, z, y), split at non-finite points.
fn path_segments(x: &[f64], y: &[f64], z: &[f64]) -> Vec<Vec<P3>> {
    let mut segs = vec![Vec::new()];
    for i in stride_indices(x.len(), MAX_POINTS_PER_LINE) {
        let p = (x[i], z[i], y[i]);
        if finite3(&p) {
            if let Some(seg) = segs.last_mut() {
                seg.push(p);
            }
        } else if segs.last().is_some_and(|s| !s.is_empty()) {
            segs.push(Vec::new());
        }
    }
    segs.retain(|s| !s.is_empty());
    segs
}

/// `path3d.png`: the payload's 3-D path with the reference path and its
/// waypoints, one scale on all three axes. Plotters' vertical 3-D axis is its y, so world
/// Z is drawn on it: points are passed as (x, z, y).
pub(crate) fn path3d(
    series: &TimeSeries,
    title: &str,
    path: &Path,
    opts: PlotOptions,
) -> Result<(), PlotError> {
    let x = required(series, "x")?;
    let y = required(series, "y")?;
    let z = required(series, "z")?;
    let xr = required(series, "x_ref")?;
    let yr = required(series, "y_ref")?;
    let zr = required(series, "z_ref")?;

    let [(x0, x1), (y0, y1), (z0, z1)] = equal_spans([
        padded_range(x.iter().chain(xr), 0.05),
        padded_range(y.iter().chain(yr), 0.05),
        padded_range(z.iter().chain(zr), 0.05),
    ]);

    let actual = path_segments(x, y, z);
    let reference = path_segments(xr, yr, zr);
    let marks = waypoints(xr, yr, zr, 60);
    let start = (0..x.len()).map(|i| (x[i], z[i], y[i])).find(finite3);
    let end = (0..x.len()).rev().map(|i| (x[i], z[i], y[i])).find(finite3);

    let path_pen = Pen::solid(PALETTE[0]);
    let ref_pen = Pen::dashed(PALETTE[3]);
    let mut legend = Legend::default();
    legend.push("Path", Mark::Line(path_pen));
    legend.push("Reference", Mark::Line(ref_pen));
    if marks.is_some() {
        legend.push("Reference points", Mark::Dot(PALETTE[3]));
    }
    if start.is_some() {
        legend.push("Start", Mark::Triangle(PALETTE[2]));
        legend.push("End", Mark::Dot(PALETTE[0]));
    }

    let (fx, fy, fz) = (ticks(x0, x1), ticks(y0, y1), ticks(z0, z1));
    render(path, opts, |root| {
        let (plot_area, legend_area) = layout(root, &caption(title, "3-D path"), &legend)?;
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(CHART_MARGIN_PX + 10)
            .build_cartesian_3d(x0..x1, z0..z1, y0..y1)?;
        chart.with_projection(|mut p| {
            p.pitch = 0.45;
            p.yaw = 0.65;
            p.scale = 0.78;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .label_style((FONT, LABEL_PX))
            .light_grid_style(GRID)
            .bold_grid_style(GRID)
            .max_light_lines(3)
            .x_formatter(&fx)
            .y_formatter(&fz)
            .z_formatter(&fy)
            .draw()?;

        for seg in reference {
            stroke(root, chart.as_coord_spec(), seg, ref_pen)?;
        }
        for seg in actual {
            stroke(root, chart.as_coord_spec(), seg, path_pen)?;
        }
        if let Some(points) = marks {
            let style = PALETTE[3].filled();
            chart.draw_series(
                points
                    .into_iter()
                    .map(|(px, py, pz)| Circle::new((px, pz, py), 6, style)),
            )?;
        }
        if let (Some(start), Some(end)) = (start, end) {
            chart.draw_series([TriangleMarker::new(start, 9, PALETTE[2].filled())])?;
            chart.draw_series([Circle::new(end, 5, PALETTE[0].filled())])?;
        }

        // Axis names beside the edges plotters put the ticks on: the lowest
        // on screen for the horizontal axes, the leftmost for the vertical.
        let coord = chart.as_coord_spec();
        let px = |p: P3| coord.translate(&p);
        let center = px(((x0 + x1) / 2.0, z0, (y0 + y1) / 2.0));
        let mid = |a: P3, b: P3| {
            let (pa, pb) = (px(a), px(b));
            ((pa.0 + pb.0) / 2, (pa.1 + pb.1) / 2)
        };
        let lowest = |edges: [(P3, P3); 2]| {
            let m = edges.map(|(a, b)| mid(a, b));
            if m[0].1 >= m[1].1 { m[0] } else { m[1] }
        };
        let x_edge = lowest([((x0, z0, y0), (x1, z0, y0)), ((x0, z0, y1), (x1, z0, y1))]);
        let y_edge = lowest([((x0, z0, y0), (x0, z0, y1)), ((x1, z0, y0), (x1, z0, y1))]);
        let z_edge = [(x0, y0), (x0, y1), (x1, y0), (x1, y1)]
            .map(|(ex, ey)| (px((ex, z0, ey)), px((ex, z1, ey))))
            .into_iter()
            .min_by_key(|(bottom, _)| bottom.0)
            .map(|(_, top)| top)
            .unwrap_or(center);
        let outward = |(mx, my): (i32, i32), dist: f64| {
            let (dx, dy) = ((mx - center.0) as f64, (my - center.1) as f64);
            let len = dx.hypot(dy).max(1.0);
            (mx + (dist * dx / len) as i32, my + (dist * dy / len) as i32)
        };
        let desc = (FONT, DESC_PX)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center));
        let base = root.get_base_pixel();
        let local = |(bx, by): (i32, i32)| (bx - base.0, by - base.1);
        root.draw(&Text::new(
            "X [m]",
            local(outward(x_edge, 88.0)),
            desc.clone(),
        ))?;
        root.draw(&Text::new(
            "Y [m]",
            local(outward(y_edge, 88.0)),
            desc.clone(),
        ))?;
        root.draw(&Text::new(
            "Z [m]",
            local((z_edge.0, z_edge.1 - 2 * DESC_PX as i32)),
            desc,
        ))?;

        legend.draw(&legend_area, CHART_MARGIN_PX)
    })
}

/// Groups of robot ids whose columns hold the same values (to 1e-9 relative), in first
/// appearance order: robots with equal commands are drawn once and named together, since
/// one line would hide the other.
fn equal_groups<'s>(columns: &[(&'s str, &'s [f64])]) -> Vec<(Vec<&'s str>, &'s [f64])> {
    let same = |a: &[f64], b: &[f64]| {
        a.len() == b.len()
            && a.iter().zip(b).all(|(x, y)| {
                (x.is_nan() && y.is_nan()) || (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs()))
            })
    };
    let mut groups: Vec<(Vec<&str>, &[f64])> = Vec::new();
    for &(id, values) in columns {
        match groups.iter_mut().find(|(_, v)| same(v, values)) {
            Some((ids, _)) => ids.push(id),
            None => groups.push((vec![id], values)),
        }
    }
    groups
}

/// One line per robot id for the group `prefix` (`thrust`, `phi`, ...); robots with
/// identical values share one line whose legend entry names them all.
#[allow(clippy::too_many_arguments)]
fn per_robot(
    series: &TimeSeries,
    prefix: &str,
    ids: &[String],
    caption_text: &str,
    y_desc: &str,
    events: &[EventMark],
    path: &Path,
    opts: PlotOptions,
) -> Result<(), PlotError> {
    let t = series.t();
    let mut columns = Vec::with_capacity(ids.len());
    for id in ids {
        columns.push((id.as_str(), required(series, &format!("{prefix}_{id}"))?));
    }
    let mut lines = Vec::with_capacity(ids.len());
    let mut legend = Legend::default();
    for (k, (group, values)) in equal_groups(&columns).into_iter().enumerate() {
        let pen = Pen::solid(PALETTE[k % PALETTE.len()]);
        lines.push((values, pen));
        let label = match group.as_slice() {
            [one] => one.to_string(),
            many => format!("{} (equal)", many.join(" = ")),
        };
        legend.push(label, Mark::Line(pen));
    }
    let (t0, t1) = padded_range(t, 0.0);
    let (v0, v1) = padded_range(lines.iter().flat_map(|(v, _)| v.iter()), 0.08);
    let (ft, fv) = (ticks(t0, t1), ticks(v0, v1));
    render(path, opts, |root| {
        let (plot_area, legend_area) = layout(root, caption_text, &legend)?;
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(CHART_MARGIN_PX)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(t0..t1, v0..v1)?;
        chart
            .configure_mesh()
            .x_desc("Time [s]")
            .y_desc(y_desc)
            .x_label_formatter(&ft)
            .y_label_formatter(&fv)
            .axis_desc_style((FONT, DESC_PX))
            .label_style((FONT, LABEL_PX))
            .light_line_style(GRID)
            .bold_line_style(GRID)
            .draw()?;
        for (values, pen) in &lines {
            draw_line(root, chart.as_coord_spec(), t, values, *pen)?;
        }
        draw_events(root, chart.as_coord_spec(), events, (t0, t1), (v0, v1))?;
        legend.draw(&legend_area, CHART_MARGIN_PX)
    })
}

/// Draws every figure the series has data for into `out_dir` (created if
/// missing), with `events` marked on the time-axis figures, and returns the written paths
/// in the order position, path3d, thrust, phi.
pub fn plot_all_with(
    series: &TimeSeries,
    title: &str,
    events: &[EventMark],
    out_dir: &Path,
    opts: PlotOptions,
) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(out_dir).map_err(|source| PlotError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();

    let p = out_dir.join("position.png");
    position(series, title, events, &p, opts)?;
    written.push(p);

    let p = out_dir.join("path3d.png");
    path3d(series, title, &p, opts)?;
    written.push(p);

    let ids = series.robot_ids("thrust");
    if !ids.is_empty() {
        let p = out_dir.join("thrust.png");
        per_robot(
            series,
            "thrust",
            &ids,
            &caption(title, "thrust per robot"),
            "Thrust [N]",
            events,
            &p,
            opts,
        )?;
        written.push(p);
    }

    let ids = series.robot_ids("phi");
    let any_nonzero = ids.iter().any(|id| {
        series
            .column(&format!("phi_{id}"))
            .is_some_and(|v| v.iter().any(|&x| x != 0.0 && x.is_finite()))
    });
    if any_nonzero {
        let p = out_dir.join("phi.png");
        per_robot(
            series,
            "phi",
            &ids,
            &caption(title, "VG-ASSC integrator φ per robot"),
            "Integrator φ",
            events,
            &p,
            opts,
        )?;
        written.push(p);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_have_step_precision_and_no_negative_zero() {
        let f = ticks(-0.45, 0.12);
        assert_eq!(f(&-0.0), "0.00");
        assert_eq!(f(&-1e-17), "0.00");
        assert_eq!(f(&0.05), "0.05");
        assert_eq!(f(&-0.4), "-0.40");
        let t = ticks(0.0, 30.0);
        assert_eq!(t(&5.0), "5");
        assert_eq!(t(&-0.0), "0");
    }

    #[test]
    fn captions_join_title_and_figure() {
        assert_eq!(caption("Run", "3-D path"), "Run — 3-D path");
        assert_eq!(caption("", "3-D path"), "3-D path");
    }

    #[test]
    fn waypoints_dedupe_steps_and_give_up_on_continuous_references() {
        let xr = [0.0, 0.0, 1.0, 1.0, f64::NAN, 1.0];
        let yr = [0.0; 6];
        let zr = [1.0; 6];
        assert_eq!(
            waypoints(&xr, &yr, &zr, 10),
            Some(vec![(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)])
        );
        let ramp: Vec<f64> = (0..100).map(f64::from).collect();
        assert_eq!(waypoints(&ramp, &[0.0; 100], &[0.0; 100], 10), None);
    }

    #[test]
    fn robots_with_equal_values_are_grouped() {
        let a = [1.0, 2.0, f64::NAN];
        let b = [1.0, 2.0 + 1e-12, f64::NAN];
        let c = [1.0, 2.5, f64::NAN];
        let groups = equal_groups(&[("1", &a), ("2", &c), ("3", &b)]);
        let ids: Vec<Vec<&str>> = groups.into_iter().map(|(ids, _)| ids).collect();
        assert_eq!(ids, [vec!["1", "3"], vec!["2"]]);
    }
}
