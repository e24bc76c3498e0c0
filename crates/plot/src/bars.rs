//! A grouped bar chart (e.g. the robustness map's survival per failing robot and
//! controller).

use std::path::Path;

use plotters::prelude::*;

use crate::PlotError;
use crate::figures::{FONT, PALETTE, PlotOptions, render};

/// Bars of `series` (name, one value per category) over `categories`, values in
/// [0, `y_max`], written to `path`.
pub fn bar_chart(
    path: &Path,
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[(String, Vec<f64>)],
    y_max: f64,
) -> Result<(), PlotError> {
    if let Some((name, values)) = series.iter().find(|(_, v)| v.len() != categories.len()) {
        return Err(PlotError::ColumnLength {
            path: path.to_path_buf(),
            column: name.clone(),
            expected: categories.len(),
            found: values.len(),
        });
    }
    render(path, PlotOptions::default(), |root| {
        let n = categories.len().max(1);
        let k = series.len().max(1) as f64;
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 26))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(70)
            // Headroom above y_max keeps the legend off the bars.
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..y_max * 1.18)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    categories.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc(y_label)
            .label_style((FONT, 16))
            .draw()?;
        for (s, (name, values)) in series.iter().enumerate() {
            let color = PALETTE[s % PALETTE.len()];
            let width = 0.8 / k;
            chart
                .draw_series(values.iter().enumerate().map(|(i, &v)| {
                    let x0 = i as f64 - 0.4 + s as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width * 0.95, v)], color.filled())
                }))?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.filled())
                });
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
