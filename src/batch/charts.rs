//! The charts of a sweep (heat maps, line plots, histograms, Pareto front) from its rows,
//! drawn with the generic charts of [`crate::output`].

use super::aggregate::Robust;
use crate::output::charts::{heatmap, histogram, safe};
use crate::output::plot::{Figure, LineStyle, Panel, PlotError, Series, write_png};
use crate::output::units::{axis_label, metric_unit};
use std::path::{Path, PathBuf};

/// What the charts of a sweep are drawn from: plain data the sweep fills in (so the charts
/// know nothing of the sweep's own types).
#[derive(Debug, Clone, Copy)]
pub struct SweepChartData<'a> {
    /// Grid axes in file order (the first varies slowest): parameter path and values.
    pub axes: &'a [(&'a str, &'a [f64])],
    /// Objective metric names.
    pub objectives: &'a [String],
    /// The robust aggregate over a grid point's samples.
    pub robust: Robust,
    /// Monte Carlo samples per grid point (1: the nominal plant).
    pub samples: usize,
    /// Rows present per grid point.
    pub done: &'a [usize],
    /// `unstable[g][k]`: rows of grid point g without a finite value of objective k.
    pub unstable: &'a [Vec<usize>],
    /// `robust_values[g][k]`: objective k's robust aggregate at grid point g (NaN: incomplete).
    pub robust_values: &'a [Vec<f64>],
    /// The Pareto grid points.
    pub front: &'a [usize],
}

/// Every chart of a finished (or partial) sweep in `dir`; returns the files written.
/// `values_at(g, k)` gives objective k's values over the samples of grid point g (read back
/// from results.csv, one grid point at a time). Objectives are drawn in the units of the run
/// plots (metres in mm, radians in mrad, see [`crate::output::units`]).
pub fn sweep_plots<E: From<PlotError>>(
    dir: &Path,
    d: &SweepChartData<'_>,
    values_at: &mut dyn FnMut(usize, usize) -> Result<Vec<f64>, E>,
) -> Result<Vec<PathBuf>, E> {
    let (robust, front) = (d.robust_values, d.front);
    let mut files = Vec::new();
    let rname = d.robust.name();
    let over = if d.samples > 1 {
        format!("{rname} over {} samples", d.samples)
    } else {
        "nominal plant".to_string()
    };
    let scale = |o: &str| metric_unit(o).display().0;
    for (k, o) in d.objectives.iter().enumerate() {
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
        let any_data = d.done.iter().any(|&n| n > 0);
        if !any_data {
            break;
        }
        match d.axes.len() {
            2 => {
                let p = dir.join(format!("heatmap_{}.png", safe(o)));
                heatmap(
                    &p,
                    &format!("{label} ({over}; × = unstable)"),
                    (d.axes[1].0, d.axes[1].1),
                    (d.axes[0].0, d.axes[0].1),
                    &z,
                )?;
                files.push(p);
            }
            1 => {
                let p = dir.join(format!("line_{}.png", safe(o)));
                let xs = d.axes[0].1;
                let y: Vec<f64> = robust.iter().map(|r| r[k] * f).collect();
                let fig = Figure {
                    title: String::new(),
                    panels: vec![Panel {
                        title: format!("{label} ({over})"),
                        x_label: d.axes[0].0.to_string(),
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
        if d.samples > 1 {
            // The best grid point; when none has a finite aggregate (some sample unstable
            // everywhere), the one with the fewest unstable samples.
            let unstable = |g: usize| d.unstable[g][k];
            let best = (0..robust.len())
                .filter(|&g| d.done[g] > 0)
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
    if d.objectives.len() >= 2 {
        let pick = |gs: &mut dyn Iterator<Item = usize>| -> (Vec<f64>, Vec<f64>) {
            gs.filter(|&g| robust[g][0].is_finite() && robust[g][1].is_finite())
                .map(|g| {
                    (
                        robust[g][0] * scale(&d.objectives[0]),
                        robust[g][1] * scale(&d.objectives[1]),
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
                    x_label: axis_label(&d.objectives[0]),
                    y_label: axis_label(&d.objectives[1]),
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
