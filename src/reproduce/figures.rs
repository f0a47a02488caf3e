//! Thesis-vs-ours figures of `flexarm reproduce`: a grouped bar chart per thesis table (the
//! thesis' figure beside ours for every case) and overlaid time histories of the headline
//! cases (headless PNG, the embedded font of [`crate::output::charts`]).

use crate::output::charts::{ensure_font, font};
use plotters::prelude::*;
use serde::Serialize;
use std::path::Path;

/// Bars of one thesis table: for each case, one value per series (thesis first).
#[derive(Debug, Clone, Serialize)]
pub struct BarChart {
    /// File stem of the PNG.
    pub file: String,
    /// Title (the thesis table).
    pub title: String,
    /// What the bars show, with unit.
    pub quantity: String,
    /// Series names (e.g. "thesis", "ours").
    pub series: Vec<String>,
    /// (case label, one value per series; None: not reported / diverged).
    pub groups: Vec<(String, Vec<Option<f64>>)>,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(127, 127, 127),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
];

/// Writes `chart` as a grouped bar chart to `path` (log scale when the values span more than
/// two decades; missing values leave a gap).
pub fn write_bars(path: &Path, chart: &BarChart) -> Result<(), crate::output::plot::PlotError> {
    ensure_font()?;
    let e = |x: &dyn std::fmt::Display| crate::output::plot::PlotError::Write {
        path: path.to_path_buf(),
        message: x.to_string(),
    };
    let vals: Vec<f64> = chart
        .groups
        .iter()
        .flat_map(|(_, v)| v.iter().flatten().copied())
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let hi = vals.iter().copied().fold(0.0, f64::max).max(1e-12) * 1.3;
    let lo_pos = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let log = lo_pos.is_finite() && hi / lo_pos > 100.0;
    let n = chart.groups.len().max(1);
    let k = chart.series.len().max(1);
    let width = (160 + 90 * n as u32).clamp(700, 2400);
    let root = BitMapBackend::new(path, (width, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let labels: Vec<String> = chart.groups.iter().map(|(c, _)| c.clone()).collect();
    let x_fmt = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
            labels[i as usize].clone()
        } else {
            String::new()
        }
    };
    let bar = |i: usize, s: usize| {
        let w = 0.8 / k as f64;
        let x0 = i as f64 - 0.4 + w * s as f64;
        (x0, x0 + w)
    };
    macro_rules! draw {
        ($chart:expr, $base:expr) => {{
            let mut c = $chart;
            c.configure_mesh()
                .disable_x_mesh()
                .x_labels(n)
                .x_label_formatter(&x_fmt)
                .label_style(font(12.0))
                .axis_desc_style(font(14.0))
                .y_desc(chart.quantity.as_str())
                .light_line_style(RGBColor(238, 238, 238))
                .draw()
                .map_err(|x| e(&x))?;
            for (s, name) in chart.series.iter().enumerate() {
                let color = COLORS[s % COLORS.len()];
                let rects: Vec<_> = chart
                    .groups
                    .iter()
                    .enumerate()
                    .filter_map(|(i, (_, v))| {
                        v.get(s)
                            .copied()
                            .flatten()
                            .filter(|v| v.is_finite())
                            .map(|y| {
                                let (x0, x1) = bar(i, s);
                                Rectangle::new([(x0, $base), (x1, y.max($base))], color.filled())
                            })
                    })
                    .collect();
                c.draw_series(rects)
                    .map_err(|x| e(&x))?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
                    });
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK)
                .label_font(font(13.0))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|x| e(&x))?;
        }};
    }
    let xr = -0.6..(n as f64 - 0.4);
    let mut b = ChartBuilder::on(&root);
    b.caption(chart.title.as_str(), font(17.0))
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(80);
    if log {
        let base = lo_pos / 2.0;
        let c = b
            .build_cartesian_2d(xr, (base..hi).log_scale())
            .map_err(|x| e(&x))?;
        draw!(c, base);
    } else {
        let c = b.build_cartesian_2d(xr, 0.0..hi).map_err(|x| e(&x))?;
        draw!(c, 0.0);
    }
    root.present().map_err(|x| e(&x))
}

/// A number from the start of a thesis cell ("12.6*", "0.0065 / 0.0063 rad" → 12.6, 0.0065).
pub fn leading_number(s: &str) -> Option<f64> {
    let t: String = s
        .trim()
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-' || *c == 'e')
        .collect();
    t.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_cells_parse() {
        assert_eq!(leading_number("12.6*"), Some(12.6));
        assert_eq!(leading_number("0.0065 / 0.0063 rad"), Some(0.0065));
        assert_eq!(leading_number("—"), None);
        assert_eq!(leading_number("(unreadable)"), None);
    }
}
