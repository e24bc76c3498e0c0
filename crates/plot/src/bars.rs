//! A grouped bar chart (e.g. the robustness map's survival per failing robot and
//! controller).

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::PlotError;
use crate::figures::{FONT, PALETTE, PlotOptions, render};

/// One group member of a bar chart: a name for the legend, one value per category and
/// the text written above each bar (e.g. the counts "13/15" behind a percentage; empty
/// for none).
#[derive(Debug, Clone, PartialEq)]
pub struct BarSeries {
    pub name: String,
    pub values: Vec<f64>,
    pub notes: Vec<String>,
}

/// What the chart says around its bars.
#[derive(Debug, Clone, Copy)]
pub struct BarLabels<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
}

/// Bars of `series` over `categories` (every category is labelled under its group), values
/// in [0, `y_max`], each bar's note above it, written to `path`.
pub fn bar_chart(
    path: &Path,
    labels: BarLabels<'_>,
    categories: &[String],
    series: &[BarSeries],
    y_max: f64,
) -> Result<(), PlotError> {
    let bad = series.iter().find_map(|s| {
        [("values", s.values.len()), ("notes", s.notes.len())]
            .into_iter()
            .find(|&(_, n)| n != categories.len())
            .map(|(what, n)| (format!("{} ({what})", s.name), n))
    });
    if let Some((column, found)) = bad {
        return Err(PlotError::ColumnLength {
            path: path.to_path_buf(),
            column,
            expected: categories.len(),
            found,
        });
    }
    render(path, PlotOptions::default(), |root| {
        let n = categories.len().max(1);
        let k = series.len().max(1) as f64;
        let mut chart = ChartBuilder::on(root)
            .caption(labels.title, (FONT, 26))
            .margin(20)
            .x_label_area_size(70)
            .y_label_area_size(70)
            // Headroom above y_max keeps the legend and the notes off the bars.
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..y_max * 1.22)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            // Category names are drawn below, one per group: tick placement would skip
            // some of them once there are more than about ten.
            .x_labels(0)
            .x_desc(labels.x_label)
            .y_desc(labels.y_label)
            // The headroom is not part of the scale.
            .y_label_formatter(&|v| {
                if *v <= y_max * (1.0 + 1e-9) {
                    format!("{v}")
                } else {
                    String::new()
                }
            })
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()?;
        let under = (FONT, 15)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Top));
        for (i, name) in categories.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(i as f64, 0.0));
            root.draw(&Text::new(name.clone(), (x, y + 8), under.clone()))?;
        }
        let above = (FONT, 13)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Bottom));
        let width = 0.8 / k;
        for (s, bars) in series.iter().enumerate() {
            let color = PALETTE[s % PALETTE.len()];
            chart
                .draw_series(bars.values.iter().enumerate().map(|(i, &v)| {
                    let x0 = i as f64 - 0.4 + s as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width * 0.95, v)], color.filled())
                }))?
                .label(bars.name.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.filled())
                });
            for (i, (&v, note)) in bars.values.iter().zip(&bars.notes).enumerate() {
                let centre = i as f64 - 0.4 + (s as f64 + 0.475) * width;
                let (x, y) = chart.backend_coord(&(centre, v.max(0.0)));
                root.draw(&Text::new(note.clone(), (x, y - 3), above.clone()))?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font((FONT, 16))
            .draw()?;
        Ok(())
    })
}
