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
                "{} (v {}):",
                crate::scenario::report::joint_title(&r.joint),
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

    // Plot per joint: |τ| against |v| on a log₁₀ velocity axis (the Stribeck region at low
    // speed is visible), both directions, measured points, fitted and true maps; and the
    // residuals (measured − fitted) per direction.
    struct Curves {
        lv: [Vec<f64>; 2],
        pt: [Vec<f64>; 2],
        res: [Vec<f64>; 2],
        lgrid: Vec<f64>,
        fit: [Vec<f64>; 2],
        truth: [Vec<f64>; 2],
        zero_x: Vec<f64>,
        zero_y: Vec<f64>,
    }
    let curves: Vec<Curves> = ids
        .iter()
        .map(|id| {
            let speeds: Vec<f64> = id
                .points
                .iter()
                .map(|p| p.v.abs())
                .filter(|v| *v > 0.0)
                .collect();
            let vmax = speeds.iter().copied().fold(1e-3, f64::max);
            let vmin = speeds.iter().copied().fold(vmax, f64::min).min(vmax / 10.0);
            let (la, lb) = (vmin.log10() - 0.2, vmax.log10() + 0.1);
            let lgrid: Vec<f64> = (0..=200)
                .map(|i| la + (lb - la) * i as f64 / 200.0)
                .collect();
            let fits = [&id.positive, &id.negative];
            let mut c = Curves {
                lv: [vec![], vec![]],
                pt: [vec![], vec![]],
                res: [vec![], vec![]],
                fit: [vec![], vec![]],
                truth: [vec![], vec![]],
                zero_x: vec![la, lb],
                zero_y: vec![0.0, 0.0],
                lgrid,
            };
            for p in &id.points {
                if p.v == 0.0 {
                    continue;
                }
                let k = usize::from(p.v < 0.0);
                let (v, tau) = (p.v.abs(), p.tau * p.v.signum());
                c.lv[k].push(v.log10());
                c.pt[k].push(tau);
                c.res[k].push(fits[k].as_ref().map_or(f64::NAN, |f| tau - f.eval(v)));
            }
            for (k, fit) in fits.iter().enumerate() {
                let sign = if k == 0 { 1.0 } else { -1.0 };
                for &l in &c.lgrid {
                    let v = 10f64.powf(l);
                    c.fit[k].push(fit.as_ref().map_or(f64::NAN, |f| f.eval(v)));
                    c.truth[k].push(
                        id.truth
                            .map_or(f64::NAN, |t| sign * t.steady_state(sign * v)),
                    );
                }
            }
            c
        })
        .collect();
    let mut panels: Vec<Panel> = Vec::new();
    for (id, c) in ids.iter().zip(&curves) {
        let name = crate::scenario::report::joint_title(&id.joint);
        let mut series = vec![];
        for (k, dir) in ["v > 0", "v < 0"].iter().enumerate() {
            series.push(Series {
                label: format!("measured, {dir}"),
                x: &c.lv[k],
                y: &c.pt[k],
                style: LineStyle::Markers,
            });
        }
        for (k, dir) in ["v > 0", "v < 0"].iter().enumerate() {
            series.push(Series {
                label: format!("fit, {dir}"),
                x: &c.lgrid,
                y: &c.fit[k],
                style: LineStyle::Solid,
            });
        }
        if id.truth.is_some() {
            for (k, dir) in ["v > 0", "v < 0"].iter().enumerate() {
                series.push(Series {
                    label: format!("true, {dir}"),
                    x: &c.lgrid,
                    y: &c.truth[k],
                    style: LineStyle::Dashed,
                });
            }
        }
        panels.push(Panel {
            title: format!("{name}: steady-state friction"),
            x_label: "log₁₀ |motor speed| [rad/s]  (−2 = 0.01 rad/s)".into(),
            y_label: "|friction torque| [N·m]".into(),
            series,
            equal_aspect: false,
        });
        panels.push(Panel {
            title: format!("{name}: residuals of the fit"),
            x_label: "log₁₀ |motor speed| [rad/s]".into(),
            y_label: "measured − fitted [N·m]".into(),
            series: vec![
                Series {
                    label: "v > 0".into(),
                    x: &c.lv[0],
                    y: &c.res[0],
                    style: LineStyle::Markers,
                },
                Series {
                    label: "v < 0".into(),
                    x: &c.lv[1],
                    y: &c.res[1],
                    style: LineStyle::Markers,
                },
                Series {
                    label: String::new(),
                    x: &c.zero_x,
                    y: &c.zero_y,
                    style: LineStyle::Dashed,
                },
            ],
            equal_aspect: false,
        });
    }
    if !panels.is_empty() {
        let p = dir.join("friction_fit.png");
        write_png(
            &p,
            &Figure {
                title: "friction identification (triangle-wave experiments, LM fit per sign)"
                    .into(),
                panels,
                columns: 2,
                panel_size: (640, 460),
            },
        )?;
        files.push(p);
    }
    Ok(files)
}

/// What one joint's identification reached (`summary.json → joints`).
#[derive(Debug, Clone, Serialize)]
pub struct JointStatus {
    /// Joint.
    pub joint: String,
    /// Measured (v, τ) points.
    pub points: usize,
    /// "fitted", or why not (e.g. "too few points: 3 of 5").
    pub fit_positive: String,
    /// The same for v < 0.
    pub fit_negative: String,
    /// Breakaway ramps that found a breakaway torque (of 2).
    pub breakaway_ramps: usize,
}

/// `summary.json` of `flexarm identify friction`.
#[derive(Debug, Clone, Serialize)]
pub struct IdentifySummary {
    /// Scenario name.
    pub scenario: String,
    /// True when stopped (Ctrl-C) before every experiment finished: the files hold what had
    /// finished.
    pub interrupted: bool,
    /// The joint whose experiment was running when stopped.
    pub stopped_in_joint: Option<String>,
    /// Experiments finished.
    pub experiments_done: usize,
    /// Experiments of the whole identification.
    pub experiments_total: usize,
    /// Per joint reached (joints not started are absent).
    pub joints: Vec<JointStatus>,
}

impl IdentifySummary {
    /// The summary of `ids`; `stopped = Some((joint, done))` when interrupted.
    pub fn new(
        scenario: &str,
        ids: &[JointIdentification],
        total: usize,
        stopped: Option<(&str, usize)>,
    ) -> Self {
        let fit_text = |fit: &Option<FitResult>, id: &JointIdentification, sign: f64| {
            if fit.is_some() {
                "fitted".to_string()
            } else {
                let n = id.points.iter().filter(|p| p.v * sign > 0.0).count();
                format!("too few points: {n} of {}", super::fit::MIN_POINTS)
            }
        };
        Self {
            scenario: scenario.into(),
            interrupted: stopped.is_some(),
            stopped_in_joint: stopped.map(|s| s.0.to_string()),
            experiments_done: stopped.map_or(total, |s| s.1),
            experiments_total: total,
            joints: ids
                .iter()
                .map(|id| JointStatus {
                    joint: id.joint.clone(),
                    points: id.points.len(),
                    fit_positive: fit_text(&id.positive, id, 1.0),
                    fit_negative: fit_text(&id.negative, id, -1.0),
                    breakaway_ramps: usize::from(id.breakaway_pos.is_some())
                        + usize::from(id.breakaway_neg.is_some()),
                })
                .collect(),
        }
    }
}

/// Writes `summary.json` into `dir`.
pub fn write_summary(dir: &Path, s: &IdentifySummary) -> Result<PathBuf, ReportError> {
    let p = dir.join("summary.json");
    write_json(&p, s)?;
    Ok(p)
}

/// Writes everything `flexarm identify friction` writes — `points.csv`, `fit.json`,
/// `friction_fit.png` (see [`write()`]) and `summary.json` — for a finished run
/// (`stopped = None`) or for the part of an interrupted one that finished
/// (`stopped = Some((joint, experiments done))`, marked `"interrupted": true`).
pub fn write_run(
    dir: &Path,
    scenario: &str,
    ids: &[JointIdentification],
    total: usize,
    stopped: Option<(&str, usize)>,
) -> Result<(Vec<PathBuf>, IdentifySummary), ReportError> {
    let summary = IdentifySummary::new(scenario, ids, total, stopped);
    let mut files = write(dir, ids)?;
    files.push(write_summary(dir, &summary)?);
    Ok((files, summary))
}
