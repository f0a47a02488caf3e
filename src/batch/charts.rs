//! The charts of a sweep (heat maps, line plots, histograms, Pareto front) from its rows,
//! drawn with the generic charts of [`crate::output`].

use super::sweep::{PointStats, SweepError, SweepSpec};
use crate::output::charts::{heatmap, histogram, safe};
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use crate::output::units::{axis_label, metric_unit};
use std::path::{Path, PathBuf};

/// Every chart of a finished (or partial) sweep in `dir`; returns the files written.
/// `robust[g][k]` is objective k's robust aggregate at grid point g (NaN: incomplete),
/// `front` the Pareto grid points; `values_at(g, k)` gives objective k's values over the
/// samples of grid point g (read back from results.csv, one grid point at a time).
/// Objectives are drawn in the units of the run plots (metres in mm, radians in mrad, see
/// [`crate::output::units`]).
pub fn sweep_plots(
    dir: &Path,
    spec: &SweepSpec,
    stats: &PointStats,
    robust: &[Vec<f64>],
    front: &[usize],
    values_at: &mut dyn FnMut(usize, usize) -> Result<Vec<f64>, SweepError>,
) -> Result<Vec<PathBuf>, SweepError> {
    let mut files = Vec::new();
    let rname = spec.robust.name();
    let over = if spec.samples() > 1 {
        format!("{rname} over {} samples", spec.samples())
    } else {
        "nominal plant".to_string()
    };
    let scale = |o: &str| metric_unit(o).display().0;
    for (k, o) in spec.objectives.iter().enumerate() {
        let f = scale(o);
        let label = axis_label(o);
        let z: Vec<f64> = robust
            .iter()
            .map(|r| {
                if r[k].is_nan() {
                    f64::INFINITY
                } else {
                    r[k] * f
                }
            })
            .collect();
        let any_data = stats.done.iter().any(|&n| n > 0);
        if !any_data {
            break;
        }
        match spec.grid.len() {
            2 => {
                let p = dir.join(format!("heatmap_{}.png", safe(o)));
                heatmap(
                    &p,
                    &format!("{label} ({over}; × = unstable)"),
                    (spec.grid[1].path.as_str(), &spec.grid[1].values),
                    (spec.grid[0].path.as_str(), &spec.grid[0].values),
                    &z,
                )?;
                files.push(p);
            }
            1 => {
                let p = dir.join(format!("line_{}.png", safe(o)));
                let xs = &spec.grid[0].values;
                let y: Vec<f64> = robust.iter().map(|r| r[k] * f).collect();
                let fig = Figure {
                    title: String::new(),
                    panels: vec![Panel {
                        title: format!("{label} ({over})"),
                        x_label: spec.grid[0].path.as_str().to_string(),
                        y_label: label.clone(),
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
                write_png(&p, &fig)?;
                files.push(p);
            }
            _ => {}
        }
        if spec.samples() > 1 {
            // The best grid point; when none has a finite aggregate (some sample unstable
            // everywhere), the one with the fewest unstable samples.
            let unstable = |g: usize| stats.unstable[g][k];
            let best = (0..robust.len())
                .filter(|&g| stats.done[g] > 0)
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
                let vals: Vec<f64> = values_at(g, k)?.iter().map(|v| v * f).collect();
                let p = dir.join(format!("hist_{}.png", safe(o)));
                histogram(
                    &p,
                    &format!(
                        "{label}: {} of {} MC samples at grid point {g} ({} unstable, not shown)",
                        vals.len() - unstable(g),
                        vals.len(),
                        unstable(g)
                    ),
                    &label,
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
                .map(|g| {
                    (
                        robust[g][0] * scale(&spec.objectives[0]),
                        robust[g][1] * scale(&spec.objectives[1]),
                    )
                })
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
                    x_label: axis_label(&spec.objectives[0]),
                    y_label: axis_label(&spec.objectives[1]),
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
            write_png(&p, &fig)?;
            files.push(p);
        }
    }
    Ok(files)
}
