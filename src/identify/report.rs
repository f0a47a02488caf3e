//! Output of the friction identification: `points.csv`, `fit.json`, `friction_fit.png` and a
//! printed table of true vs identified parameters.

use super::JointIdentification;
use super::fit::{FitResult, rms_against};
use crate::friction::Branch;
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use crate::scenario::report::{ReportError, write_json};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Comparison of one fitted branch against the plant's truth.
#[derive(Debug, Clone, Serialize)]
pub struct BranchReport {
    /// "positive" or "negative".
    pub sign: String,
    /// True parameters [τ_s, τ_c, v_s, c_m] (magnitudes).
    pub truth: Option<[f64; 4]>,
    /// The fit.
    pub fit: Option<FitResult>,
    /// Relative error of each parameter against the truth, %.
    pub rel_err_pct: Option<[f64; 4]>,
    /// RMS of fitted minus true map over the tested speed range, N·m.
    pub rms_vs_truth_nm: Option<f64>,
    /// Breakaway torque `a` from the ramp experiment, N·m.
    pub breakaway_nm: Option<f64>,
    /// The model's breakaway (stiction) level, N·m.
    pub breakaway_truth_nm: Option<f64>,
}

/// Per-joint report.
#[derive(Debug, Clone, Serialize)]
pub struct JointReport {
    /// Joint.
    pub joint: String,
    /// v > 0 and v < 0.
    pub branches: Vec<BranchReport>,
}

fn arr(b: &Branch) -> [f64; 4] {
    [b.stiction, b.coulomb, b.stribeck_velocity, b.viscous]
}

/// Builds the comparison reports.
pub fn reports(ids: &[JointIdentification]) -> Vec<JointReport> {
    ids.iter()
        .map(|id| {
            let branches = [
                ("positive", &id.positive, 1.0),
                ("negative", &id.negative, -1.0),
            ]
            .into_iter()
            .map(|(name, fit, sign)| {
                let tb = id
                    .truth
                    .map(|t| if sign > 0.0 { t.positive } else { t.negative });
                let vs: Vec<f64> = id
                    .points
                    .iter()
                    .filter(|p| p.v * sign > 0.0)
                    .map(|p| p.v.abs())
                    .collect();
                let (vmin, vmax) = vs
                    .iter()
                    .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
                BranchReport {
                    sign: name.into(),
                    truth: tb.as_ref().map(arr),
                    fit: fit.clone(),
                    rel_err_pct: match (fit, &tb) {
                        (Some(f), Some(t)) => {
                            let a = arr(&f.branch());
                            let b = arr(t);
                            Some([0, 1, 2, 3].map(|k| (a[k] - b[k]) / b[k] * 100.0))
                        }
                        _ => None,
                    },
                    rms_vs_truth_nm: match (fit, &tb) {
                        (Some(f), Some(t)) if vmax > 0.0 => {
                            Some(rms_against(f, t, vmin, vmax, 200))
                        }
                        _ => None,
                    },
                    breakaway_nm: if sign > 0.0 {
                        id.breakaway_pos
                    } else {
                        id.breakaway_neg
                    },
                    breakaway_truth_nm: id.truth.map(|t| t.breakaway_level(sign)),
                }
            })
            .collect();
            JointReport {
                joint: id.joint.clone(),
                branches,
            }
        })
        .collect()
}

/// The printed table.
pub fn table(reps: &[JointReport]) -> String {
    let mut s = String::new();
    let names = ["τ_s [N·m]", "τ_c [N·m]", "v_s [rad/s]", "c_m [N·m·s/rad]"];
    for r in reps {
        for b in &r.branches {
            let _ = writeln!(
                s,
                "joint {} (v {}):",
                r.joint,
                if b.sign == "positive" { "> 0" } else { "< 0" }
            );
            let _ = writeln!(
                s,
                "  {:<16} {:>10} {:>22} {:>9}",
                "parameter", "true", "identified ± 95 %", "error"
            );
            let Some(f) = &b.fit else {
                let _ = writeln!(s, "  (too few points to fit)");
                continue;
            };
            let fa = arr(&f.branch());
            for k in 0..4 {
                let t = b.truth.map_or("—".to_string(), |t| format!("{:.4}", t[k]));
                let e = b
                    .rel_err_pct
                    .map_or("—".to_string(), |e| format!("{:+.2} %", e[k]));
                let _ = writeln!(
                    s,
                    "  {:<16} {:>10} {:>13.4} ± {:<7.4} {:>9}",
                    names[k], t, fa[k], f.ci95[k], e
                );
            }
            if let Some(r) = b.rms_vs_truth_nm {
                let _ = writeln!(
                    s,
                    "  RMS of fitted − true map over the tested speeds: {r:.2e} N·m ({} points)",
                    f.points
                );
            }
            if let Some(a) = b.breakaway_nm {
                let t = b
                    .breakaway_truth_nm
                    .map_or(String::new(), |t| format!(" (model stiction {t:.4} N·m)"));
                let _ = writeln!(s, "  breakaway torque a = {a:.4} N·m{t}");
            }
        }
    }
    s
}

/// Writes `points.csv`, `fit.json` and `friction_fit.png` into `dir`.
pub fn write(dir: &Path, ids: &[JointIdentification]) -> Result<Vec<PathBuf>, ReportError> {
    let io = |p: &Path, e: &dyn std::fmt::Display| ReportError::Io {
        path: p.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, &e))?;
    let mut files = vec![];
    let p = dir.join("points.csv");
    let mut w = csv::Writer::from_path(&p).map_err(|e| io(&p, &e))?;
    w.write_record(["joint", "v_ref_rad_s", "v_rad_s", "tau_nm", "samples"])
        .map_err(|e| io(&p, &e))?;
    for id in ids {
        for pt in &id.points {
            w.write_record([
                id.joint.clone(),
                format!("{:.6e}", pt.v_ref),
                format!("{:.6e}", pt.v),
                format!("{:.6e}", pt.tau),
                pt.samples.to_string(),
            ])
            .map_err(|e| io(&p, &e))?;
        }
    }
    w.flush().map_err(|e| io(&p, &e))?;
    files.push(p);
    let reps = reports(ids);
    let p = dir.join("fit.json");
    write_json(&p, &reps)?;
    files.push(p);

    // Plot: points and fitted / true maps over ±v per joint.
    struct Curves {
        pv: Vec<f64>,
        pt: Vec<f64>,
        v: Vec<f64>,
        fit: Vec<f64>,
        truth: Vec<f64>,
    }
    let curves: Vec<Curves> = ids
        .iter()
        .map(|id| {
            let vmax = id
                .points
                .iter()
                .map(|p| p.v.abs())
                .fold(0.0, f64::max)
                .max(1e-3);
            let v: Vec<f64> = (-200..=200)
                .map(|i| i as f64 / 200.0 * vmax)
                .filter(|v| *v != 0.0)
                .collect();
            let fit = v
                .iter()
                .map(|&x| {
                    let f = if x > 0.0 { &id.positive } else { &id.negative };
                    f.as_ref()
                        .map_or(f64::NAN, |f| x.signum() * f.eval(x.abs()))
                })
                .collect();
            let truth = v
                .iter()
                .map(|&x| id.truth.map_or(f64::NAN, |t| t.steady_state(x)))
                .collect();
            Curves {
                pv: id.points.iter().map(|p| p.v).collect(),
                pt: id.points.iter().map(|p| p.tau).collect(),
                v,
                fit,
                truth,
            }
        })
        .collect();
    let panels: Vec<Panel> = ids
        .iter()
        .zip(&curves)
        .map(|(id, c)| Panel {
            title: format!("joint {}: steady-state friction", id.joint),
            x_label: "motor velocity [rad/s]".into(),
            y_label: "friction torque [N·m]".into(),
            series: vec![
                Series {
                    label: "measured points".into(),
                    x: &c.pv,
                    y: &c.pt,
                    style: LineStyle::Markers,
                },
                Series {
                    label: "fitted map".into(),
                    x: &c.v,
                    y: &c.fit,
                    style: LineStyle::Solid,
                },
                Series {
                    label: "true map".into(),
                    x: &c.v,
                    y: &c.truth,
                    style: LineStyle::Dashed,
                },
            ],
            equal_aspect: false,
        })
        .collect();
    if !panels.is_empty() {
        let p = dir.join("friction_fit.png");
        let n = panels.len();
        write_png(
            &p,
            &Figure {
                title: "friction identification (triangle-wave experiments, LM fit per sign)"
                    .into(),
                panels,
                columns: n.min(2),
                panel_size: (640, 460),
            },
        )?;
        files.push(p);
    }
    Ok(files)
}
