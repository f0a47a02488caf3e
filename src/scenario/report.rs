//! Writes a run's results: `timeseries.csv`, `summary.json` and PNG plots.

use super::runner::{RunResult, TimeSeries};
use crate::model::input::num;
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use std::path::{Path, PathBuf};

/// Error writing results; names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// I/O.
    #[error("{path}: {message}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        message: String,
    },
    /// Plotting.
    #[error(transparent)]
    Plot(#[from] crate::output::plot::PlotError),
}

/// The divergence marker of the time plots: x = [t, t] of a vertical line at the divergence
/// time `t_div` (s; none for a stable run) and its legend label.
fn divergence_marker(t_div: Option<f64>) -> (Vec<f64>, String) {
    (
        t_div.map_or(vec![], |t| vec![t, t]),
        t_div.map_or(String::new(), |t| format!("diverged (t = {t:.4} s)")),
    )
}

/// [lo, hi] of the finite values of `ys` ([0, 0] when there are none): the range a
/// divergence marker spans.
fn finite_span<S: AsRef<[f64]>>(ys: &[S]) -> Vec<f64> {
    let (lo, hi) = ys
        .iter()
        .flat_map(|v| v.as_ref().iter())
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if lo <= hi {
        vec![lo, hi]
    } else {
        vec![0.0, 0.0]
    }
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Writes `timeseries.csv`: `t`, then per joint J `q_link.J, q_motor.J, v_link.J, v_motor.J,
/// q_des.J, tau_motor.J, tau_friction.J`, then `tip_x, tip_y, tip_z, tip_des_x, tip_des_y,
/// tip_des_z`. SI units; empty cells where a value does not exist (no desired motion).
pub fn write_timeseries(path: &Path, s: &TimeSeries) -> Result<(), ReportError> {
    let mut w = csv::Writer::from_path(path).map_err(|e| io_err(path, e))?;
    let cols = s.columns();
    w.write_record(cols.iter().map(|c| c.0.as_str()))
        .map_err(|e| io_err(path, e))?;
    let fmt = |v: f64| {
        if v.is_finite() {
            format!("{v:.10e}")
        } else {
            String::new()
        }
    };
    let mut row = Vec::with_capacity(cols.len());
    for r in 0..s.t.len() {
        row.clear();
        row.extend(cols.iter().map(|c| fmt(c.1[r])));
        w.write_record(&row).map_err(|e| io_err(path, e))?;
    }
    w.flush().map_err(|e| io_err(path, e))
}

/// Writes any serializable value as pretty JSON.
pub fn write_json<T: serde::Serialize>(path: &Path, v: &T) -> Result<(), ReportError> {
    let text = serde_json::to_string_pretty(v).map_err(|e| io_err(path, e))?;
    std::fs::write(path, text + "\n").map_err(|e| io_err(path, e))
}

fn panel<'a>(title: String, x: &str, y: &str, series: Vec<Series<'a>>) -> Panel<'a> {
    Panel {
        title,
        x_label: x.to_string(),
        y_label: y.to_string(),
        series,
        equal_aspect: false,
    }
}

fn line<'a>(label: &str, x: &'a [f64], y: &'a [f64], style: LineStyle) -> Series<'a> {
    Series {
        label: label.to_string(),
        x,
        y,
        style,
    }
}

/// Writes every output of a run into `dir` (created if needed); returns the files written.
pub fn write_all(dir: &Path, res: &RunResult) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let mut files = vec![];
    let p = dir.join("timeseries.csv");
    write_timeseries(&p, &res.series)?;
    files.push(p);
    let p = dir.join("summary.json");
    write_json(&p, &res.summary)?;
    files.push(p);
    let index = dir.join(PLOTS_INDEX);
    let _ = std::fs::remove_file(&index);
    // Without the `plots` feature a run writes its data files only.
    if cfg!(feature = "plots") {
        files.extend(write_plots(dir, res)?);
    }
    if let Some(h) = res.controller.as_ref().filter(|h| !h.t.is_empty()) {
        let t_div = res.summary.unstable.as_ref().map(|u| u.t);
        files.extend(write_histories(dir, h, &res.summary.controller, t_div)?);
    }
    if res
        .series
        .tip_deflection
        .first()
        .is_some_and(|c| c.len() == res.series.t.len())
    {
        files.extend(write_flexible(dir, res)?);
    }
    if index.exists() {
        files.push(index);
    }
    Ok(files)
}

/// Flexible arms: `deflection.png` (per link the tip deflection from the rigid shadow link,
/// with the FE reference's curve beside the assumed-modes one when it was run, and the link
/// angles of both), `modes.png` (modal amplitudes and tip slopes), and with a reference
/// `reference_timeseries.csv` / `reference_summary.json`.
pub fn write_flexible(dir: &Path, res: &RunResult) -> Result<Vec<PathBuf>, ReportError> {
    let s = &res.series;
    let r = res.reference.as_deref();
    let mut files = vec![];
    let title = format!("{} — flexible links", res.summary.scenario);
    let mm = |v: &[f64]| v.iter().map(|x| x * 1000.0).collect::<Vec<f64>>();
    let am_w: Vec<Vec<f64>> = s.tip_deflection.iter().map(|v| mm(v)).collect();
    let fe_w: Vec<Vec<f64>> = r
        .map(|r| r.series.tip_deflection.iter().map(|v| mm(v)).collect())
        .unwrap_or_default();
    // The divergence marker of the other time plots (write_plots), here too.
    let t_div = res.summary.unstable.as_ref().map(|u| u.t);
    let (div_x, div_label) = divergence_marker(t_div);
    let span_of = finite_span::<&[f64]>;
    let w_spans: Vec<Vec<f64>> = (0..s.joints.len()).map(|j| span_of(&[&am_w[j]])).collect();
    let q_spans: Vec<Vec<f64>> = (0..s.joints.len())
        .map(|j| span_of(&[&s.q_link[j]]))
        .collect();
    // Modal amplitudes in mm, as the tip deflections (the shapes are normalized to a unit
    // tip value, so δ is a length).
    let modal_mm: Vec<Vec<f64>> = s.modal.iter().map(|v| mm(v)).collect();
    let modal_refs: Vec<&[f64]> = modal_mm.iter().map(|v| v.as_slice()).collect();
    let modal_span = span_of(&modal_refs);
    let slope_refs: Vec<&[f64]> = s.tip_slope.iter().map(|v| v.as_slice()).collect();
    let slope_span = span_of(&slope_refs);
    let mut panels = Vec::new();
    for (j, name) in s.joints.iter().enumerate() {
        let mut ser = vec![line("assumed modes", &s.t, &am_w[j], LineStyle::Solid)];
        if let Some(r) = r
            && j < fe_w.len()
        {
            ser.push(line(
                "FE reference",
                &r.series.t,
                &fe_w[j],
                LineStyle::Dashed,
            ));
        }
        if t_div.is_some() {
            ser.push(line(&div_label, &div_x, &w_spans[j], LineStyle::Dashed));
        }
        panels.push(panel(
            format!(
                "link of {}: tip deflection from its rigid shadow",
                joint_title(name)
            ),
            "t [s]",
            "w(L) [mm]",
            ser,
        ));
        let mut ser = vec![line("assumed modes", &s.t, &s.q_link[j], LineStyle::Solid)];
        if let Some(r) = r {
            ser.push(line(
                "FE reference",
                &r.series.t,
                &r.series.q_link[j],
                LineStyle::Dashed,
            ));
        }
        if t_div.is_some() {
            ser.push(line(&div_label, &div_x, &q_spans[j], LineStyle::Dashed));
        }
        panels.push(panel(
            format!("{}: link angle", joint_title(name)),
            "t [s]",
            "q [rad]",
            ser,
        ));
    }
    files.push(fig(dir, "deflection.png", &title, panels, 2)?);
    // Legends "shoulder, mode 1" (the CSV column is modal.shoulder.1).
    let modal_labels: Vec<String> = s
        .modal_names
        .iter()
        .map(|n| match n.rsplit_once('.') {
            Some((j, k)) => format!("{j}, mode {k}"),
            None => n.clone(),
        })
        .collect();
    let mut modal_series: Vec<Series> = modal_mm
        .iter()
        .zip(&modal_labels)
        .map(|(m, n)| line(n, &s.t, m, LineStyle::Solid))
        .collect();
    let mut slope_series: Vec<Series> = s
        .tip_slope
        .iter()
        .zip(&s.joints)
        .map(|(m, n)| line(n, &s.t, m, LineStyle::Solid))
        .collect();
    if t_div.is_some() {
        modal_series.push(line(&div_label, &div_x, &modal_span, LineStyle::Dashed));
        slope_series.push(line(&div_label, &div_x, &slope_span, LineStyle::Dashed));
    }
    let panels = vec![
        panel("modal amplitudes".into(), "t [s]", "δ [mm]", modal_series),
        // An ASCII prime: the embedded font's renderer drops U+2032 ("w′(L)" drew as "w(L)").
        panel(
            "link slopes at the next joint".into(),
            "t [s]",
            "slope w'(L) [rad]",
            slope_series,
        ),
    ];
    files.push(fig(dir, "modes.png", &title, panels, 2)?);
    if let Some(r) = r {
        let p = dir.join("reference_timeseries.csv");
        write_timeseries(&p, &r.series)?;
        files.push(p);
        let p = dir.join("reference_summary.json");
        write_json(&p, &r.summary)?;
        files.push(p);
    }
    Ok(files)
}

/// Writes a controller's internal signals as `controller.csv` and `controller.png` (with the
/// divergence marked at `t_div`, s, as in the other time plots).
pub fn write_histories(
    dir: &Path,
    h: &crate::control::Histories,
    name: &str,
    t_div: Option<f64>,
) -> Result<Vec<PathBuf>, ReportError> {
    let p = dir.join("controller.csv");
    let mut w = csv::Writer::from_path(&p).map_err(|e| io_err(&p, e))?;
    let mut header = vec!["t [s]".to_string()];
    header.extend(h.columns.iter().map(|c| c.0.clone()));
    w.write_record(&header).map_err(|e| io_err(&p, e))?;
    for r in 0..h.t.len() {
        let mut row = vec![format!("{:.6e}", h.t[r])];
        row.extend(h.columns.iter().map(|c| format!("{:.6e}", c.1[r])));
        w.write_record(&row).map_err(|e| io_err(&p, e))?;
    }
    w.flush().map_err(|e| io_err(&p, e))?;
    // One panel per unit group ([K_P], [K_D], [K_I], tip error). Columns are named
    // "K_P.shoulder [1/s²]", "tip_error [m]"; lengths are drawn in mm as in tip.png.
    let split = |col: &str| -> (String, String) {
        let (name, unit) = match col.split_once(" [") {
            Some((n, u)) => (n.to_string(), u.trim_end_matches(']').to_string()),
            None => (col.to_string(), String::new()),
        };
        (name, unit)
    };
    let mm: Vec<Vec<f64>> = h
        .columns
        .iter()
        .map(|(col, v)| {
            if split(col).1 == "m" {
                v.iter().map(|x| x * 1e3).collect()
            } else {
                Vec::new()
            }
        })
        .collect();
    let mut groups: Vec<(String, String, Vec<usize>)> = vec![];
    for (i, (col, _)) in h.columns.iter().enumerate() {
        let (name, unit) = split(col);
        let unit = if unit == "m" { "mm".to_string() } else { unit };
        let quantity = name.split('.').next().unwrap_or(&name).replace('_', " ");
        let key = if unit.is_empty() {
            quantity.clone()
        } else {
            format!("{quantity} [{unit}]")
        };
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.2.push(i),
            None => groups.push((key, quantity, vec![i])),
        }
    }
    let column = |i: usize| -> &[f64] {
        if mm[i].is_empty() {
            &h.columns[i].1
        } else {
            &mm[i]
        }
    };
    let (div_x, div_label) = divergence_marker(t_div);
    let div_spans: Vec<Vec<f64>> = groups
        .iter()
        .map(|(_, _, idx)| {
            let (lo, hi) = idx
                .iter()
                .flat_map(|&i| column(i).iter())
                .filter(|v| v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            if lo <= hi {
                vec![lo, hi]
            } else {
                vec![0.0, 0.0]
            }
        })
        .collect();
    let panels = groups
        .iter()
        .zip(&div_spans)
        .map(|((axis, quantity, idx), span)| {
            let mut ser: Vec<Series> = idx
                .iter()
                .map(|&i| {
                    let (name, _) = split(&h.columns[i].0);
                    // The legend names the joint (the panel names the quantity).
                    let label = name.split_once('.').map_or("", |(_, j)| j);
                    line(label, &h.t, column(i), LineStyle::Solid)
                })
                .collect();
            if t_div.is_some() {
                ser.push(line(&div_label, &div_x, span, LineStyle::Dashed));
            }
            panel(quantity.clone(), "t [s]", axis, ser)
        })
        .collect();
    let png = fig(
        dir,
        "controller.png",
        &format!("{name}: internal signals"),
        panels,
        2,
    )?;
    Ok(vec![p, png])
}

/// "joint shoulder", but "joint" alone for a joint already called e.g. "joint" or "joint1".
pub fn joint_title(name: &str) -> String {
    if name.to_lowercase().starts_with("joint") {
        name.to_string()
    } else {
        format!("joint {name}")
    }
}

/// The tracking error of joint `j` as `error.png` draws it, with its axis label: divided by
/// q_f − q_0 of the whole desired motion (the summary's `q_f_rad`, the same normalization as
/// its `max_norm_err_pct`, thesis ch.3), in %; in mrad when there is no such span.
pub fn error_series(res: &RunResult, j: usize) -> (Vec<f64>, &'static str) {
    let s = &res.series;
    let q_f = res
        .summary
        .joints
        .get(j)
        .and_then(|m| m.q_f_rad)
        .filter(|v| v.is_finite() && v.abs() > 1e-12);
    let e = (0..s.t.len()).map(|r| s.q_link[j][r] - s.q_des[j][r]);
    match q_f {
        Some(qf) => (e.map(|e| e / qf * 100.0).collect(), "(q − q_d)/q_f [%]"),
        None => (e.map(|e| e * 1e3).collect(), "q − q_d [mrad]"),
    }
}

/// The standard plots of a run: `angles.png` (link, motor and desired angles), `error.png`
/// (normalized tracking error; a joint without desired motion shows its spring deflection,
/// and a run without any desired motion writes `spring_deflection.png` instead), `torque.png`
/// (applied motor and friction torques) and `tip.png` (tip path with start and end markers,
/// and tip error, both in mm). A diverged run marks the divergence time in every time plot.
pub fn write_plots(dir: &Path, res: &RunResult) -> Result<Vec<PathBuf>, ReportError> {
    let s = &res.series;
    let sm = &res.summary;
    let title = format!(
        "{} — {} / {} / {}",
        sm.scenario, sm.backend, sm.rotor_coupling, sm.controller
    );
    let nj = s.joints.len();
    let cols = nj.clamp(1, 2);
    let mut files = vec![];
    let t_div = sm.unstable.as_ref().map(|u| u.t);
    // A vertical dashed line at the divergence over the range of `ys`.
    let (div_x, div_label) = divergence_marker(t_div);
    let span_of = finite_span::<&Vec<f64>>;
    // URDF limits the run crossed (summary.limit_violations), drawn as horizontal dashed
    // lines over the run: the effort limit ± in torque.png, the crossed position bound in
    // angles.png. Only crossed limits are drawn, so they never set the range of a plot whose
    // data stay well inside them.
    let t_ends: Vec<f64> = match (s.t.first(), s.t.last()) {
        (Some(&a), Some(&b)) => vec![a, b],
        _ => vec![],
    };
    let crossed = |j: usize, kind: &str| {
        sm.limit_violations
            .iter()
            .find(|v| v.kind == kind && v.joint == s.joints[j])
    };
    let limit_lines: Vec<Vec<LimitLine>> = (0..nj)
        .map(|j| {
            let mut out = vec![];
            if t_ends.is_empty() {
                return out;
            }
            if let Some(v) = crossed(j, "effort") {
                let l = v.limit.abs();
                let what = if v.saturated {
                    "saturated"
                } else {
                    "not enforced"
                };
                // ±l as one series (one colour, one legend entry), broken by a NaN.
                let (a, b) = (t_ends[0], t_ends[1]);
                out.push((
                    format!("effort limit ±{} N·m ({what})", num(l)),
                    vec![a, b, f64::NAN, a, b],
                    vec![l, l, f64::NAN, -l, -l],
                ));
            }
            if let Some(v) = crossed(j, "position") {
                out.push((
                    format!("position limit {} rad", num(v.limit)),
                    t_ends.clone(),
                    vec![v.limit, v.limit],
                ));
            }
            out
        })
        .collect();

    // Link vs desired angle.
    let angle_spans: Vec<Vec<f64>> = (0..nj)
        .map(|j| span_of(&[&s.q_link[j], &s.q_motor[j]]))
        .collect();
    let panels = (0..nj)
        .map(|j| {
            let mut ser = vec![
                line("link q", &s.t, &s.q_link[j], LineStyle::Solid),
                line("motor θ", &s.t, &s.q_motor[j], LineStyle::Solid),
            ];
            if s.q_des[j].iter().any(|v| v.is_finite()) {
                ser.push(line("desired", &s.t, &s.q_des[j], LineStyle::Dashed));
            }
            if t_div.is_some() {
                ser.push(line(&div_label, &div_x, &angle_spans[j], LineStyle::Dashed));
            }
            for (label, x, y) in limit_lines[j]
                .iter()
                .filter(|l| l.0.starts_with("position"))
            {
                ser.push(line(label, x, y, LineStyle::Dashed));
            }
            panel(
                format!("{}: angles", joint_title(&s.joints[j])),
                "t [s]",
                "angle [rad]",
                ser,
            )
        })
        .collect();
    files.push(fig(dir, "angles.png", &title, panels, cols)?);

    // Error: normalized by the motion amplitude when a desired motion exists.
    let (err, err_labels): (Vec<Vec<f64>>, Vec<&str>) =
        (0..nj).map(|j| error_series(res, j)).unzip();
    let has_des: Vec<bool> = (0..nj)
        .map(|j| s.q_des[j].iter().any(|v| v.is_finite()))
        .collect();
    let defl: Vec<Vec<f64>> = (0..nj)
        .map(|j| {
            (0..s.t.len())
                .map(|r| s.q_motor[j][r] - s.q_link[j][r])
                .collect()
        })
        .collect();
    let err_spans: Vec<Vec<f64>> = (0..nj)
        .map(|j| span_of(&[if has_des[j] { &err[j] } else { &defl[j] }]))
        .collect();
    let panels = (0..nj)
        .map(|j| {
            let mut p = if has_des[j] {
                panel(
                    format!(
                        "{}: {}",
                        joint_title(&s.joints[j]),
                        if err_labels[j].ends_with("[%]") {
                            "normalized error"
                        } else {
                            "tracking error"
                        }
                    ),
                    "t [s]",
                    err_labels[j],
                    vec![line("", &s.t, &err[j], LineStyle::Solid)],
                )
            } else {
                panel(
                    format!(
                        "{}: spring deflection (no desired motion)",
                        joint_title(&s.joints[j])
                    ),
                    "t [s]",
                    "θ − q [rad]",
                    vec![line("", &s.t, &defl[j], LineStyle::Solid)],
                )
            };
            if t_div.is_some() {
                p.series
                    .push(line(&div_label, &div_x, &err_spans[j], LineStyle::Dashed));
            }
            p
        })
        .collect();
    let err_name = if has_des.iter().any(|&h| h) {
        "error.png"
    } else {
        "spring_deflection.png"
    };
    files.push(fig(dir, err_name, &title, panels, cols)?);

    // Torques.
    let tau_spans: Vec<Vec<f64>> = (0..nj)
        .map(|j| span_of(&[&s.tau_motor[j], &s.tau_friction[j]]))
        .collect();
    let panels = (0..nj)
        .map(|j| {
            let mut ser = vec![
                line("motor (applied)", &s.t, &s.tau_motor[j], LineStyle::Solid),
                line("friction", &s.t, &s.tau_friction[j], LineStyle::Solid),
            ];
            if t_div.is_some() {
                ser.push(line(&div_label, &div_x, &tau_spans[j], LineStyle::Dashed));
            }
            for (label, x, y) in limit_lines[j].iter().filter(|l| l.0.starts_with("effort")) {
                ser.push(line(label, x, y, LineStyle::Dashed));
            }
            panel(
                format!("{}: torques", joint_title(&s.joints[j])),
                "t [s]",
                "torque [N·m]",
                ser,
            )
        })
        .collect();
    files.push(fig(dir, "torque.png", &title, panels, cols)?);

    // Tip path in the plane of largest spread, and tip error over time, in mm.
    let spread = |v: &Vec<f64>| {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        hi - lo
    };
    let mut axes: Vec<usize> = vec![0, 1, 2];
    axes.sort_by(|&a, &b| spread(&s.tip[b]).total_cmp(&spread(&s.tip[a])));
    let (a0, a1) = (axes[0].min(axes[1]), axes[0].max(axes[1]));
    let names = ["x", "y", "z"];
    let mm = |v: &Vec<f64>| -> Vec<f64> { v.iter().map(|x| x * 1e3).collect() };
    let (px, py) = (mm(&s.tip[a0]), mm(&s.tip[a1]));
    let (dx, dy) = (mm(&s.tip_des[a0]), mm(&s.tip_des[a1]));
    let ends = |v: &Vec<f64>, last: bool| -> Vec<f64> {
        let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        match (last, f.first(), f.last()) {
            (false, Some(a), _) => vec![*a],
            (true, _, Some(b)) => vec![*b],
            _ => vec![],
        }
    };
    let (sx, sy, ex, ey) = (
        ends(&px, false),
        ends(&py, false),
        ends(&px, true),
        ends(&py, true),
    );
    let mut path_series = vec![line("tip", &px, &py, LineStyle::Solid)];
    let has_tip_des = s.tip_des[0].iter().any(|v| v.is_finite());
    if has_tip_des {
        path_series.push(line("desired", &dx, &dy, LineStyle::Dashed));
    }
    path_series.push(line("start", &sx, &sy, LineStyle::Markers));
    path_series.push(line(
        if t_div.is_some() {
            "end (diverged)"
        } else {
            "end"
        },
        &ex,
        &ey,
        LineStyle::Markers,
    ));
    let mut path_panel = panel(
        "tip path".into(),
        &format!("{} [mm]", names[a0]),
        &format!("{} [mm]", names[a1]),
        path_series,
    );
    path_panel.equal_aspect = true;
    let tip_err: Vec<f64> = (0..s.t.len())
        .map(|r| {
            let d: f64 = (0..3)
                .map(|a| (s.tip[a][r] - s.tip_des[a][r]).powi(2))
                .sum();
            d.sqrt() * 1000.0
        })
        .collect();
    let tip_span = span_of(&[&tip_err]);
    let mut panels = vec![path_panel];
    if has_tip_des {
        let mut ser = vec![line("", &s.t, &tip_err, LineStyle::Solid)];
        if t_div.is_some() {
            ser.push(line(&div_label, &div_x, &tip_span, LineStyle::Dashed));
        }
        panels.push(panel("tip error".into(), "t [s]", "‖p − p_d‖ [mm]", ser));
    }
    let n = panels.len();
    files.push(fig(dir, "tip.png", &title, panels, n)?);
    Ok(files)
}

fn fig(
    dir: &Path,
    name: &str,
    title: &str,
    panels: Vec<Panel>,
    columns: usize,
) -> Result<PathBuf, ReportError> {
    let p = dir.join(name);
    let f = Figure {
        title: title.to_string(),
        panels,
        columns,
        panel_size: (640, 420),
    };
    write_png(&p, &f)?;
    // Append this figure's description to plots.json (write_all removes the file of an
    // earlier run first and lists it with the files written).
    let index = dir.join(PLOTS_INDEX);
    let mut all: Vec<serde_json::Value> = std::fs::read_to_string(&index)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    all.push(
        serde_json::to_value(crate::output::plot::FigureMeta::of(name, &f)).map_err(|e| {
            ReportError::Io {
                path: index.display().to_string(),
                message: e.to_string(),
            }
        })?,
    );
    write_json(&index, &all)?;
    Ok(p)
}

/// A crossed URDF limit drawn in a plot: legend, x and y of its dashed line(s).
type LimitLine = (String, Vec<f64>, Vec<f64>);

/// The file beside a run's PNGs describing them ([`crate::output::plot::FigureMeta`]: titles,
/// axis labels, plotted ranges, series labels and point counts).
pub const PLOTS_INDEX: &str = "plots.json";
