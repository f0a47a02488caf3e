//! Sweep charts (headless PNG, embedded font, as [`super::plot`]): heatmaps of a robust
//! objective over a 2-D grid, line plots over a 1-D grid, histograms over the MC samples and
//! the Pareto scatter.

use super::plot::{Figure, LineStyle, Panel, Series, write_png};
use crate::batch::rollout::objective;
use crate::batch::sweep::{Row, SweepSpec};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The embedded font (DejaVu Sans), the same file [`super::plot`] uses.
static FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));
const FONT_FAMILY: &str = "sans-serif";

fn ensure_font() -> Result<(), String> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok = *OK.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("embedded font could not be loaded".into())
    }
}

fn font(size: f64) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_font().color(&BLACK)
}

/// Viridis-like colour of t ∈ [0, 1].
fn ramp(t: f64) -> RGBColor {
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

fn safe(name: &str) -> String {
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
) -> Result<(), String> {
    ensure_font()?;
    let (nx, ny) = (x.1.len(), y.1.len());
    if nx == 0 || ny == 0 || z.len() != nx * ny {
        return Err(format!("{}: heatmap needs nx × ny values", path.display()));
    }
    let fin: Vec<f64> = z.iter().copied().filter(|v| v.is_finite()).collect();
    let lo = fin.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (w, h) = (900u32, 720u32);
    let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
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
) -> Result<(), String> {
    ensure_font()?;
    let fin: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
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

/// Every chart of a finished (or partial) sweep in `dir`; returns the files written.
/// `robust[g][k]` is objective k's robust aggregate at grid point g (NaN: incomplete),
/// `front` the Pareto grid points.
pub fn sweep_plots(
    dir: &Path,
    spec: &SweepSpec,
    per_point: &[Vec<&Row>],
    robust: &[Vec<f64>],
    front: &[usize],
) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    let rname = spec.robust.name();
    let over = if spec.samples() > 1 {
        format!("{rname} over {} samples", spec.samples())
    } else {
        "nominal plant".to_string()
    };
    for (k, o) in spec.objectives.iter().enumerate() {
        let z: Vec<f64> = robust
            .iter()
            .map(|r| if r[k].is_nan() { f64::INFINITY } else { r[k] })
            .collect();
        let any_data = per_point.iter().any(|p| !p.is_empty());
        if !any_data {
            break;
        }
        match spec.grid.len() {
            2 => {
                let p = dir.join(format!("heatmap_{}.png", safe(o)));
                heatmap(
                    &p,
                    &format!("{o} ({over}; × = unstable)"),
                    (spec.grid[1].path.as_str(), &spec.grid[1].values),
                    (spec.grid[0].path.as_str(), &spec.grid[0].values),
                    &z,
                )?;
                files.push(p);
            }
            1 => {
                let p = dir.join(format!("line_{}.png", safe(o)));
                let xs = &spec.grid[0].values;
                let y: Vec<f64> = robust.iter().map(|r| r[k]).collect();
                let fig = Figure {
                    title: String::new(),
                    panels: vec![Panel {
                        title: format!("{o} ({over})"),
                        x_label: spec.grid[0].path.as_str().to_string(),
                        y_label: o.clone(),
                        series: vec![
                            Series {
                                label: rname.to_string(),
                                x: xs,
                                y: &y,
                                style: LineStyle::Solid,
                            },
                            Series {
                                label: String::new(),
                                x: xs,
                                y: &y,
                                style: LineStyle::Markers,
                            },
                        ],
                        equal_aspect: false,
                    }],
                    columns: 1,
                    panel_size: (900, 600),
                };
                write_png(&p, &fig).map_err(|e| e.to_string())?;
                files.push(p);
            }
            _ => {}
        }
        if spec.samples() > 1 {
            // The best grid point; when none has a finite aggregate (some sample unstable
            // everywhere), the one with the fewest unstable samples.
            let unstable = |g: usize| {
                per_point[g]
                    .iter()
                    .filter(|r| !objective(&r.record, o).is_finite())
                    .count()
            };
            let best = (0..robust.len())
                .filter(|&g| !per_point[g].is_empty())
                .min_by(|&a, &b| {
                    let key = |g: usize| {
                        let v = robust[g][k];
                        if v.is_finite() { v } else { f64::INFINITY }
                    };
                    key(a)
                        .total_cmp(&key(b))
                        .then(unstable(a).cmp(&unstable(b)))
                        .then(a.cmp(&b))
                });
            if let Some(g) = best {
                let vals: Vec<f64> = per_point[g]
                    .iter()
                    .map(|r| objective(&r.record, o))
                    .collect();
                let p = dir.join(format!("hist_{}.png", safe(o)));
                histogram(
                    &p,
                    &format!(
                        "{o}: {} of {} MC samples at grid point {g} ({} unstable, not shown)",
                        vals.len() - unstable(g),
                        vals.len(),
                        unstable(g)
                    ),
                    o,
                    &vals,
                    30,
                )?;
                files.push(p);
            }
        }
    }
    if spec.objectives.len() >= 2 {
        let pick = |gs: &mut dyn Iterator<Item = usize>| -> (Vec<f64>, Vec<f64>) {
            gs.filter(|&g| robust[g][0].is_finite() && robust[g][1].is_finite())
                .map(|g| (robust[g][0], robust[g][1]))
                .unzip()
        };
        let (ax, ay) = pick(&mut (0..robust.len()));
        let mut fr: Vec<usize> = front.to_vec();
        fr.sort_by(|&a, &b| robust[a][0].total_cmp(&robust[b][0]));
        let (fx, fy) = pick(&mut fr.into_iter());
        if !ax.is_empty() {
            let p = dir.join("pareto.png");
            let fig = Figure {
                title: String::new(),
                panels: vec![Panel {
                    title: format!("{rname} aggregates per grid point; Pareto front"),
                    x_label: spec.objectives[0].clone(),
                    y_label: spec.objectives[1].clone(),
                    series: vec![
                        Series {
                            label: "grid points".into(),
                            x: &ax,
                            y: &ay,
                            style: LineStyle::Markers,
                        },
                        Series {
                            label: "Pareto front".into(),
                            x: &fx,
                            y: &fy,
                            style: LineStyle::Solid,
                        },
                    ],
                    equal_aspect: false,
                }],
                columns: 1,
                panel_size: (900, 650),
            };
            write_png(&p, &fig).map_err(|e| e.to_string())?;
            files.push(p);
        }
    }
    Ok(files)
}
