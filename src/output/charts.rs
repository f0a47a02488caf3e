//! Grid charts (headless PNG, embedded font, as [`super::plot`]): heat maps of a value over
//! a 2-D grid and histograms (the sweep assembles them: `crate::batch::charts`).

use super::plot::PlotError;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::OnceLock;

/// The embedded font (DejaVu Sans), the same file [`super::plot`] uses.
static FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));
const FONT_FAMILY: &str = "sans-serif";

pub(crate) fn ensure_font() -> Result<(), PlotError> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok = *OK.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

pub(crate) fn font(size: f64) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_font().color(&BLACK)
}

/// Viridis-like colour of t ∈ [0, 1].
pub(crate) fn ramp(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 5] = [
        (68, 1, 84),
        (59, 82, 139),
        (33, 145, 140),
        (94, 201, 98),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn short(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&v.abs()) {
        format!("{:.4}", v)
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    } else {
        format!("{v:.2e}")
    }
}

/// `name` made safe for a file name.
pub fn safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Heatmap of `z[i0 * nx + i1]` over a 2-D grid: rows = first axis (y), columns = second
/// (x). Non-finite cells (an unstable sample) are drawn grey with "×".
pub fn heatmap(
    path: &Path,
    title: &str,
    x: (&str, &[f64]),
    y: (&str, &[f64]),
    z: &[f64],
) -> Result<(), PlotError> {
    ensure_font()?;
    let (nx, ny) = (x.1.len(), y.1.len());
    if nx == 0 || ny == 0 || z.len() != nx * ny {
        return Err(PlotError::InvalidFigure(format!(
            "{}: a heatmap needs nx × ny values ({nx} × {ny}), got {}",
            path.display(),
            z.len()
        )));
    }
    let fin: Vec<f64> = z.iter().copied().filter(|v| v.is_finite()).collect();
    let lo = fin.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (w, h) = (900u32, 720u32);
    let e = |e: &dyn std::fmt::Display| PlotError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (main, bar) = root.split_horizontally(w - 110);
    let mut chart = ChartBuilder::on(&main)
        .caption(title, font(18.0))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (0..nx as i32 - 1).into_segmented(),
            (0..ny as i32 - 1).into_segmented(),
        )
        .map_err(|x| e(&x))?;
    let xs = x.1.to_vec();
    let ys = y.1.to_vec();
    let label_of = |vals: &[f64], v: &SegmentValue<i32>| match v {
        SegmentValue::CenterOf(i) if *i >= 0 && (*i as usize) < vals.len() => {
            short(vals[*i as usize])
        }
        _ => String::new(),
    };
    let xf = |v: &SegmentValue<i32>| label_of(&xs, v);
    let yf = |v: &SegmentValue<i32>| label_of(&ys, v);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx + 1)
        .y_labels(ny + 1)
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style(font(13.0))
        .axis_desc_style(font(15.0))
        .x_desc(x.0)
        .y_desc(y.0)
        .draw()
        .map_err(|x| e(&x))?;
    let norm = |v: f64| {
        if hi > lo { (v - lo) / (hi - lo) } else { 0.5 }
    };
    let annotate = nx * ny <= 196;
    for iy in 0..ny {
        for ix in 0..nx {
            let v = z[iy * nx + ix];
            let (x0, y0) = (ix as i32, iy as i32);
            let col = if v.is_finite() {
                ramp(norm(v))
            } else {
                RGBColor(150, 150, 150)
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [
                        (SegmentValue::Exact(x0), SegmentValue::Exact(y0)),
                        (SegmentValue::Exact(x0 + 1), SegmentValue::Exact(y0 + 1)),
                    ],
                    col.filled(),
                )))
                .map_err(|x| e(&x))?;
            let label = if v.is_finite() {
                if annotate { short(v) } else { String::new() }
            } else {
                "×".into()
            };
            if !label.is_empty() {
                let dark = !v.is_finite() || norm(v) < 0.6;
                let style = font(if v.is_finite() { 13.0 } else { 24.0 })
                    .color(if dark { &WHITE } else { &BLACK })
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                chart
                    .draw_series(std::iter::once(Text::new(
                        label,
                        (SegmentValue::CenterOf(x0), SegmentValue::CenterOf(y0)),
                        style,
                    )))
                    .map_err(|x| e(&x))?;
            }
        }
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(62)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(
            0f64..1f64,
            if hi > lo {
                lo..hi
            } else {
                (lo - 1.0)..(lo + 1.0)
            },
        )
        .map_err(|x| e(&x))?;
    if fin.is_empty() {
        return root.present().map_err(|x| e(&x));
    }
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_formatter(&|v: &f64| short(*v))
        .label_style(font(11.0))
        .draw()
        .map_err(|x| e(&x))?;
    let steps = 100;
    let (a, b) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    };
    cb.draw_series((0..steps).map(|k| {
        let y0 = a + (b - a) * k as f64 / steps as f64;
        let y1 = a + (b - a) * (k + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, y0), (1.0, y1)],
            ramp(k as f64 / (steps - 1) as f64).filled(),
        )
    }))
    .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

/// Histogram of the finite `values` with `bins` bars; `note` goes into the caption.
pub fn histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
) -> Result<(), PlotError> {
    ensure_font()?;
    let fin: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let e = |e: &dyn std::fmt::Display| PlotError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let lo = fin.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if fin.is_empty() {
        (0.0, 1.0)
    } else if hi > lo {
        (lo, hi)
    } else {
        (
            lo - 0.5 * lo.abs().max(1e-12),
            hi + 0.5 * hi.abs().max(1e-12),
        )
    };
    let bins = bins.max(1);
    let wdt = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for v in &fin {
        let i = (((v - lo) / wdt).floor() as usize).min(bins - 1);
        counts[i] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.08;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, font(18.0))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(lo..hi, 0f64..top)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_labels(7)
        .y_labels(6)
        .x_label_formatter(&|v: &f64| short(*v))
        .y_label_formatter(&|v: &f64| {
            if v.fract().abs() < 1e-9 {
                format!("{v:.0}")
            } else {
                String::new()
            }
        })
        .label_style(font(13.0))
        .axis_desc_style(font(15.0))
        .x_desc(x_label)
        .y_desc("samples")
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(|x| e(&x))?;
    let color = RGBColor(31, 119, 180);
    chart
        .draw_series(counts.iter().enumerate().map(|(i, c)| {
            let x0 = lo + wdt * i as f64;
            Rectangle::new([(x0, 0.0), (x0 + wdt, *c as f64)], color.mix(0.8).filled())
        }))
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}
