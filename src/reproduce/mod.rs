//! `flexarm reproduce`: the thesis experiments on the simulated realistic plant, with the
//! thesis' reported figure beside ours and a verdict on each of its conclusions (SPEC §5).
//!
//! The plant is "realistic" (SPEC §6): control sampled at 1 kHz with zero-order hold,
//! 0.0015 rad/count encoders on motors and links, velocities from a 50 Hz low-pass filtered
//! difference, and true friction = dynamic LuGre (the thesis' fitted maps, σ0 = 1e5 N·m/rad)
//! whose stiction at the start of a motion is higher than the fitted level (scaled by the
//! SRLFJ's measured breakaway over its fitted stiction) while the fitted level holds when
//! coming to rest — the start/end difference the thesis blames for its experimental errors.
//! The compensators see the steady-state fit only.
//!
//! Every generated scenario is written next to its results so that any run can be repeated
//! with `flexarm run`.

use crate::identify::IdentificationSpec;
use crate::identify::work_energy::work_energy;
use crate::model::urdf;
use crate::scenario::report::{self, ReportError};
use crate::scenario::runner::{self, RunOptions, RunResult};
use crate::scenario::{Scenario, ScenarioError, parse_spec};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const TRLFJ: &str = include_str!("../../urdf/trlfj.urdf");
const SRLFJ: &str = include_str!("../../urdf/srlfj.urdf");

/// One row of the side-by-side tables.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Thesis table.
    pub table: String,
    /// Case (e.g. "[1.0, 1.0] composite").
    pub case: String,
    /// Quantity compared.
    pub quantity: String,
    /// The thesis' figure (text as reported).
    pub thesis: String,
    /// Ours.
    pub ours: String,
}

/// A thesis conclusion and whether it holds in our simulation.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// Thesis table.
    pub table: String,
    /// The conclusion.
    pub conclusion: String,
    /// Holds?
    pub holds: bool,
    /// Our numbers behind the verdict.
    pub evidence: String,
}

/// Everything `reproduce` produced.
#[derive(Debug, Clone, Serialize)]
pub struct Reproduction {
    /// Side-by-side rows.
    pub rows: Vec<Row>,
    /// Verdicts.
    pub verdicts: Vec<Verdict>,
}

/// Error of a reproduction run.
#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    /// A generated scenario was rejected (a bug).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Writing results.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A run could not start.
    #[error(transparent)]
    Run(#[from] crate::scenario::runner::RunError),
    /// Identification failed.
    #[error(transparent)]
    Identify(#[from] crate::identify::IdentifyError),
}

/// Ratio of the true start (breakaway) stiction to the fitted map's stiction: the SRLFJ
/// breakaway torque measured on the hardware, a = 1.2 N·m (ch.3 §5.2), over the fitted
/// τ_s = 1.57 − 0.792 = 0.778 N·m (ch.3 eq.10).
pub const START_STICTION_RATIO: f64 = 1.2 / 0.778;

/// The realistic plant block shared by every experiment (module docs), for the given joints
/// and their preset names: the true friction is the preset's LuGre whose stiction at the start
/// of a motion is [`START_STICTION_RATIO`] × the fitted one, while the fitted level applies
/// when coming to rest (the thesis: "the stiction at the beginning of the manoeuvre is usually
/// greater than that at the end").
fn plant_block(joints: &[(&str, &str)]) -> String {
    let mut s = String::from(
        "[plant]\ncontrol_rate_hz = 1000\nencoder_resolution_rad = 0.0015\nvelocity_filter_hz = 50\n",
    );
    for (j, preset) in joints {
        let f = crate::friction::preset(preset).expect("known preset");
        let _ = writeln!(
            s,
            "[plant.true_friction.{j}]\nstiction = {:.4}\nstiction_neg = {:.4}\nstiction_end = {:.4}\nstiction_end_neg = {:.4}",
            f.positive.stiction * START_STICTION_RATIO,
            f.negative.stiction * START_STICTION_RATIO,
            f.positive.stiction,
            f.negative.stiction
        );
    }
    s
}

struct Ctx {
    out: PathBuf,
    progress: bool,
}

impl Ctx {
    fn run(
        &self,
        name: &str,
        toml: &str,
        urdf_text: &str,
        urdf_name: &str,
    ) -> Result<(Scenario, RunResult), ReproduceError> {
        let sc = assemble(name, toml, urdf_text, urdf_name)?;
        let dir = self.out.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| ReportError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        // The copy next to the results names the repository's URDF by absolute path so that
        // `flexarm run <dir>/scenario.toml` works from anywhere on this machine.
        let urdf_abs = format!(
            "{}/{}",
            env!("CARGO_MANIFEST_DIR"),
            urdf_name.trim_start_matches("builtin:")
        );
        let rerun = toml.replace(
            &format!(
                "robot = \"../{}\"",
                urdf_name.trim_start_matches("builtin:")
            ),
            &format!("robot = \"{urdf_abs}\""),
        );
        std::fs::write(dir.join("scenario.toml"), rerun).map_err(|e| ReportError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        if self.progress {
            eprintln!("  {name}");
        }
        let r = runner::run(&sc, RunOptions::default())?;
        report::write_all(&dir, &r)?;
        Ok((sc, r))
    }
}

fn assemble(
    name: &str,
    toml: &str,
    urdf_text: &str,
    urdf_name: &str,
) -> Result<Scenario, ReproduceError> {
    let file = format!("reproduce:{name}.toml");
    let spec = parse_spec(toml, &file)?;
    let model = urdf::load_str(urdf_text, urdf_name).map_err(ScenarioError::from)?;
    Ok(Scenario::assemble(spec, file, model)?)
}

fn fmt_e(v: Option<f64>, scale: f64, digits: usize) -> String {
    match v {
        Some(x) => format!("{:.*}", digits, x * scale),
        None => "unstable".into(),
    }
}

/// TRLFJ scenario text on the realistic plant: two joints to (qs, qe) in tf, controller
/// section given.
fn trlfj_toml(name: &str, qs: f64, qe: f64, tf: f64, controller: &str) -> String {
    trlfj_toml_on(
        name,
        qs,
        qe,
        tf,
        controller,
        &plant_block(&[("shoulder", "trlfj_shoulder"), ("elbow", "trlfj_elbow")]),
    )
}

/// TRLFJ scenario text with a given `[plant]` block.
fn trlfj_toml_on(name: &str, qs: f64, qe: f64, tf: f64, controller: &str, plant: &str) -> String {
    format!(
        "name = \"{name}\"\nrobot = \"../urdf/trlfj.urdf\"\ntip_link = \"tip\"\n\n[simulation]\ndt = 1e-4\n\
         duration = {dur}\nrotor_coupling = \"full\"\nrecord_every = 5\n\n{plant}\n{controller}\n\
         [trajectory]\nshoulder = {{ kind = \"polynomial\", order = 9, target = {qs}, duration = {tf} }}\n\
         elbow = {{ kind = \"polynomial\", order = 9, target = {qe}, duration = {tf} }}\n",
        dur = tf + 1.0,
    )
}

const LUGRE_PD: &str = "compensator = { kind = \"lugre_pd\", gains = { shoulder = [500.0, 40.0], elbow = [15.0, 8.0] } }";

fn trlfj_controller(kind: &str, gains: [[f64; 3]; 2]) -> String {
    let g = format!(
        "{{ shoulder = [{:?}, {:?}, {:?}], elbow = [{:?}, {:?}, {:?}] }}",
        gains[0][0], gains[0][1], gains[0][2], gains[1][0], gains[1][1], gains[1][2]
    );
    match kind {
        "swarm" => format!("[controller]\nkind = \"swarm\"\ninitial_gains = {g}\n{LUGRE_PD}\n"),
        "composite_reduced" => format!(
            "[controller]\nkind = \"composite\"\nmodel = \"reduced\"\ngains = {g}\n{LUGRE_PD}\n"
        ),
        k => format!("[controller]\nkind = \"{k}\"\nmodel = \"full\"\ngains = {g}\n{LUGRE_PD}\n"),
    }
}

const THESIS_GAINS: [[f64; 3]; 2] = [[300.0, 40.0, 1.0], [60.0, 5.0, 1.0]];

/// Runs the experiments (`quick`: one case per table, for CI) into `out`.
pub fn reproduce(out: &Path, quick: bool, progress: bool) -> Result<Reproduction, ReproduceError> {
    let ctx = Ctx {
        out: out.to_path_buf(),
        progress,
    };
    let mut rows = vec![];
    let mut verdicts = vec![];
    trlfj_composite_vs_rigid(&ctx, quick, &mut rows, &mut verdicts)?;
    rotor_coupling_claim(&ctx, &mut rows, &mut verdicts)?;
    trlfj_swarm(&ctx, quick, &mut rows, &mut verdicts)?;
    srlfj_compensators(&ctx, quick, &mut rows, &mut verdicts)?;
    let rep = Reproduction { rows, verdicts };
    write_tables(out, &rep)?;
    Ok(rep)
}

fn max_norm(r: &RunResult, j: usize) -> Option<f64> {
    r.summary.joints[j].max_norm_err_pct
}

/// ch.2 Table 3: TRLFJ composite vs rigid, 9th order, t_f = 2 s.
fn trlfj_composite_vs_rigid(
    ctx: &Ctx,
    quick: bool,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let table = "ch.2 Table 3 (TRLFJ, max |e|/q_f ×1e-2)";
    let cases: &[([f64; 2], [&str; 4])] = &[
        ([1.0, 1.0], ["0.868", "1.09", "1.58", "1.94"]),
        ([1.5, 1.0], ["0.984", "12.6*", "1.68", "99.6*"]),
        ([1.0, 1.5], ["1.21", "13.1*", "2.10", "65.8*"]),
        ([1.5, 1.5], ["1.17", "8.94*", "1.43", "67.2*"]),
    ];
    let n = if quick { 1 } else { cases.len() };
    let mut rigid_base: Option<[Option<f64>; 2]> = None;
    for (qf, thesis) in &cases[..n] {
        let mut res = vec![];
        for kind in ["composite", "rigid"] {
            let name = format!("trlfj_{kind}_{}_{}", qf[0], qf[1]);
            let toml = trlfj_toml(
                &name,
                qf[0],
                qf[1],
                2.0,
                &trlfj_controller(kind, THESIS_GAINS),
            );
            res.push(ctx.run(&name, &toml, TRLFJ, "builtin:urdf/trlfj.urdf")?.1);
        }
        let (c, r) = (&res[0], &res[1]);
        let case = format!("[{}, {}]", qf[0], qf[1]);
        let ours = [
            max_norm(c, 0),
            max_norm(r, 0),
            max_norm(c, 1),
            max_norm(r, 1),
        ];
        for (k, label) in [
            "shoulder CSTT",
            "shoulder rigid",
            "elbow CSTT",
            "elbow rigid",
        ]
        .iter()
        .enumerate()
        {
            rows.push(Row {
                table: table.into(),
                case: case.clone(),
                quantity: label.to_string(),
                thesis: thesis[k].into(),
                ours: fmt_e(ours[k], 1.0, 3),
            });
        }
        let beats = (0..2).all(|j| match (max_norm(c, j), max_norm(r, j)) {
            (Some(a), Some(b)) => a < b,
            (Some(_), None) => true,
            _ => false,
        });
        verdicts.push(Verdict {
            table: table.into(),
            conclusion: format!("composite beats rigid at {case} (both joints)"),
            holds: beats,
            evidence: format!(
                "max norm. error composite {} / {} %, rigid {} / {} %",
                fmt_e(ours[0], 1.0, 3),
                fmt_e(ours[2], 1.0, 3),
                fmt_e(ours[1], 1.0, 3),
                fmt_e(ours[3], 1.0, 3)
            ),
        });
        if rigid_base.is_none() {
            rigid_base = Some([ours[1], ours[3]]);
        }
        if thesis[1].ends_with('*') {
            // The thesis' rigid response was unstable here while it tracked at [1.0, 1.0]:
            // the verdict asks for divergence, or an error at least 3× the [1.0, 1.0] one.
            let base = rigid_base.expect("set by the first case");
            let worse = |now: Option<f64>, b: Option<f64>| match (now, b) {
                (None, _) => true,
                (Some(x), Some(y)) => x >= 3.0 * y,
                (Some(_), None) => false,
            };
            let bad = !r.summary.stable || worse(ours[1], base[0]) || worse(ours[3], base[1]);
            verdicts.push(Verdict {
                table: table.into(),
                conclusion: format!(
                    "rigid controller unstable at {case} (while it tracks at [1.0, 1.0])"
                ),
                holds: bad,
                evidence: format!(
                    "rigid: stable = {}, max norm. error {} / {} % vs {} / {} % at [1.0, 1.0]",
                    r.summary.stable,
                    fmt_e(ours[1], 1.0, 3),
                    fmt_e(ours[3], 1.0, 3),
                    fmt_e(base[0], 1.0, 3),
                    fmt_e(base[1], 1.0, 3)
                ),
            });
        }
    }
    Ok(())
}

/// ch.3 claim: modelling the rotor–carrier coupling (`full` internal model) makes the composite
/// controller more accurate than building it on Spong's `reduced` model. The plant is `full`.
fn rotor_coupling_claim(
    ctx: &Ctx,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let table = "ch.3 claim (TRLFJ [1.0, 1.0], composite, full-variant plant)";
    // Runs the composite controller on its `full` and on its `reduced` internal model and
    // records one row each; returns the max link errors of both.
    let mut pair =
        |prefix: &str, case: &str, plant: &str, urdf: &str, digits: usize, thesis: &str| {
            let mut errs = vec![];
            for (kind, label) in [("composite", "full"), ("composite_reduced", "reduced")] {
                let name = format!("{prefix}_{label}");
                let toml = trlfj_toml_on(
                    &name,
                    1.0,
                    1.0,
                    2.0,
                    &trlfj_controller(kind, THESIS_GAINS),
                    plant,
                );
                let r = ctx.run(&name, &toml, urdf, "builtin:urdf/trlfj.urdf")?.1;
                let e = [
                    r.summary.joints[0].max_abs_err_rad,
                    r.summary.joints[1].max_abs_err_rad,
                ];
                rows.push(Row {
                    table: table.into(),
                    case: format!("{case}internal model {label}"),
                    quantity: "max err s/e [rad]".into(),
                    thesis: thesis.into(),
                    ours: format!(
                        "{} / {}",
                        fmt_e(e[0], 1.0, digits),
                        fmt_e(e[1], 1.0, digits)
                    ),
                });
                errs.push(e);
            }
            Ok::<_, ReproduceError>(errs)
        };
    let realistic = plant_block(&[("shoulder", "trlfj_shoulder"), ("elbow", "trlfj_elbow")]);
    let errs = pair(
        "trlfj_composite_model",
        "",
        &realistic,
        TRLFJ,
        5,
        "full more accurate",
    )?;
    // The same with direct-drive rotors (N = 1), ideal sensors and no friction: where the
    // rotor–carrier coupling is largest and nothing else masks it.
    let dd_urdf = TRLFJ
        .replace("gear_ratio=\"80\"", "gear_ratio=\"1\"")
        .replace("gear_ratio=\"100\"", "gear_ratio=\"1\"")
        .replace(
            "<mechanicalReduction>80</mechanicalReduction>",
            "<mechanicalReduction>1</mechanicalReduction>",
        )
        .replace(
            "<mechanicalReduction>100</mechanicalReduction>",
            "<mechanicalReduction>1</mechanicalReduction>",
        );
    let errs_dd = pair(
        "trlfj_direct_drive_composite_model",
        "direct drive (N = 1), ideal plant, ",
        "[plant]\nfriction = \"none\"\n",
        &dd_urdf,
        6,
        "—",
    )?;
    let sum = |e: &[Option<f64>; 2]| e.iter().map(|v| v.unwrap_or(f64::INFINITY)).sum::<f64>();
    verdicts.push(Verdict {
        table: table.into(),
        conclusion: "with direct-drive rotors, the full-coupling composite controller is more accurate than the reduced one".into(),
        holds: sum(&errs_dd[0]) < sum(&errs_dd[1]),
        evidence: format!(
            "sum of max link errors: full {:.2e} rad, reduced {:.2e} rad",
            sum(&errs_dd[0]),
            sum(&errs_dd[1])
        ),
    });
    verdicts.push(Verdict {
        table: table.into(),
        conclusion: "a composite controller built on the full rotor-coupling model is more accurate than one on the reduced model".into(),
        holds: sum(&errs[0]) < sum(&errs[1]),
        evidence: format!(
            "sum of max link errors: full {:.5} rad, reduced {:.5} rad (gear ratios 80 / 100: the J/N coupling is small)",
            sum(&errs[0]),
            sum(&errs[1])
        ),
    });
    Ok(())
}

fn tip_mm(r: &RunResult) -> Option<f64> {
    r.summary.tip.as_ref().map(|t| t.max_err_m * 1e3)
}

/// ch.4 Tables 2–5: swarm + LuGre-PD on the TRLFJ.
fn trlfj_swarm(
    ctx: &Ctx,
    quick: bool,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let swarm =
        |name: &str, q: f64, tf: f64, gains: [[f64; 3]; 2]| -> Result<RunResult, ReproduceError> {
            let toml = trlfj_toml(name, q, q, tf, &trlfj_controller("swarm", gains));
            Ok(ctx.run(name, &toml, TRLFJ, "builtin:urdf/trlfj.urdf")?.1)
        };
    // Table 2: amplitudes.
    let t2 = "ch.4 Table 2 (TRLFJ swarm, t_f = 4 s)";
    let amps: &[(f64, &str, &str, &str)] = &[
        (0.5, "0.0034 / 0.0070", "0.68 / 1.4", "0.34 mm"),
        (1.5, "0.0058 / 0.015", "0.39 / 1.02", "2.0 mm"),
        (2.5, "0.015 / 0.019", "0.60 / 0.77", "(unreadable)"),
    ];
    let n = if quick { 1 } else { amps.len() };
    let mut worst_norm: f64 = 0.0;
    let mut all_stable = true;
    for (q, err, norm, tip) in &amps[..n] {
        let r = swarm(&format!("trlfj_swarm_{q}"), *q, 4.0, THESIS_GAINS)?;
        let j = &r.summary.joints;
        all_stable &= r.summary.stable;
        for jj in j {
            worst_norm = worst_norm.max(jj.max_norm_err_pct.unwrap_or(f64::INFINITY));
        }
        let pair = |a: Option<f64>, b: Option<f64>, d| {
            format!("{} / {}", fmt_e(a, 1.0, d), fmt_e(b, 1.0, d))
        };
        for (quantity, thesis, ours) in [
            (
                "max err s/e [rad]",
                err.to_string(),
                pair(j[0].max_abs_err_rad, j[1].max_abs_err_rad, 4),
            ),
            (
                "max norm. s/e [%]",
                norm.to_string(),
                pair(j[0].max_norm_err_pct, j[1].max_norm_err_pct, 2),
            ),
            (
                "max tip error",
                tip.to_string(),
                format!("{} mm", fmt_e(tip_mm(&r), 1.0, 2)),
            ),
        ] {
            rows.push(Row {
                table: t2.into(),
                case: format!("q_f = {q}"),
                quantity: quantity.into(),
                thesis,
                ours,
            });
        }
    }
    verdicts.push(Verdict {
        table: t2.into(),
        conclusion: "swarm tracks every amplitude stably within 1.5 % normalized error".into(),
        holds: all_stable && worst_norm < 1.5,
        evidence: format!("worst max normalized error {worst_norm:.3} %"),
    });
    // Table 3: swarm vs rigid at 1.0 rad.
    let t3 = "ch.4 Table 3 (TRLFJ, q_f = 1.0, t_f = 4 s)";
    let s1 = swarm("trlfj_swarm_1.0", 1.0, 4.0, THESIS_GAINS)?;
    let toml = trlfj_toml(
        "trlfj_rigid_tf4_1.0",
        1.0,
        1.0,
        4.0,
        &trlfj_controller("rigid", THESIS_GAINS),
    );
    let r1 = ctx
        .run(
            "trlfj_rigid_tf4_1.0",
            &toml,
            TRLFJ,
            "builtin:urdf/trlfj.urdf",
        )?
        .1;
    for (label, th, r) in [
        ("swarm", "0.0065 / 0.0063 rad, 3.6 mm", &s1),
        ("rigid", "0.035 / 0.020 rad, 17 mm", &r1),
    ] {
        rows.push(Row {
            table: t3.into(),
            case: label.into(),
            quantity: "max err s/e, max tip".into(),
            thesis: th.into(),
            ours: format!(
                "{} / {} rad, {} mm",
                fmt_e(r.summary.joints[0].max_abs_err_rad, 1.0, 4),
                fmt_e(r.summary.joints[1].max_abs_err_rad, 1.0, 4),
                fmt_e(tip_mm(r), 1.0, 2)
            ),
        });
    }
    let (ts, tr) = (tip_mm(&s1), tip_mm(&r1));
    verdicts.push(Verdict {
        table: t3.into(),
        conclusion: "swarm max tip error ≥ 3× smaller than rigid".into(),
        holds: match (ts, tr) {
            (Some(a), Some(b)) => b >= 3.0 * a,
            (Some(_), None) => true,
            _ => false,
        },
        evidence: format!(
            "swarm {} mm, rigid {} mm",
            fmt_e(ts, 1.0, 2),
            fmt_e(tr, 1.0, 2)
        ),
    });
    if quick {
        return Ok(());
    }
    // Table 4: speed study at 1.5 rad.
    let t4 = "ch.4 Table 4 (TRLFJ swarm, q_f = 1.5)";
    let speeds = [
        (4.0, "0.0058 / 0.015"),
        (3.0, "0.015 / 0.011"),
        (2.5, "0.024 / 0.011"),
    ];
    let mut sh = vec![];
    for (tf, th) in speeds {
        let r = swarm(&format!("trlfj_swarm_1.5_tf{tf}"), 1.5, tf, THESIS_GAINS)?;
        sh.push(r.summary.joints[0].max_abs_err_rad);
        rows.push(Row {
            table: t4.into(),
            case: format!("t_f = {tf} s"),
            quantity: "max err s/e [rad]".into(),
            thesis: th.into(),
            ours: format!(
                "{} / {}",
                fmt_e(r.summary.joints[0].max_abs_err_rad, 1.0, 4),
                fmt_e(r.summary.joints[1].max_abs_err_rad, 1.0, 4)
            ),
        });
    }
    let grows = sh.windows(2).all(|w| match (w[0], w[1]) {
        (Some(a), Some(b)) => b > a,
        _ => false,
    });
    verdicts.push(Verdict {
        table: t4.into(),
        conclusion: "the shoulder error grows with speed (t_f = 4 → 3 → 2.5 s)".into(),
        holds: grows,
        evidence: format!(
            "shoulder max error {} rad",
            sh.iter()
                .map(|v| fmt_e(*v, 1.0, 4))
                .collect::<Vec<_>>()
                .join(" → ")
        ),
    });
    // Table 5: ±20 % initial gains.
    let t5 = "ch.4 Table 5 (TRLFJ swarm, q_f = 1.5, t_f = 4 s)";
    let mut tips = vec![];
    for f in [0.8, 1.0, 1.2] {
        let g = THESIS_GAINS.map(|row| row.map(|k| k * f));
        let r = swarm(&format!("trlfj_swarm_1.5_gains{f}"), 1.5, 4.0, g)?;
        tips.push(tip_mm(&r));
        rows.push(Row {
            table: t5.into(),
            case: format!("initial gains ×{f}"),
            quantity: "max tip error".into(),
            thesis: "1.8–2.3 mm over ±20 %".into(),
            ours: format!("{} mm", fmt_e(tip_mm(&r), 1.0, 2)),
        });
    }
    let vals: Vec<f64> = tips.iter().flatten().copied().collect();
    let spread = if vals.len() == 3 {
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(0.0, f64::max);
        (hi - lo) / vals[1]
    } else {
        f64::INFINITY
    };
    verdicts.push(Verdict {
        table: t5.into(),
        conclusion: "±20 % initial gains change the max tip error by less than ±25 %".into(),
        holds: spread < 0.5,
        evidence: format!(
            "max tip errors {} mm for ×0.8 / ×1 / ×1.2 (spread {:.0} % of nominal)",
            tips.iter()
                .map(|v| fmt_e(*v, 1.0, 2))
                .collect::<Vec<_>>()
                .join(" / "),
            spread * 100.0
        ),
    });
    Ok(())
}

/// SRLFJ scenario text.
fn srlfj_toml(name: &str, order: u32, kind: &str, compensator: &str) -> String {
    format!(
        "name = \"{name}\"\nrobot = \"../urdf/srlfj.urdf\"\n\n[simulation]\ndt = 1e-4\nduration = 3.0\n\
         rotor_coupling = \"full\"\nrecord_every = 5\n\n{plant}\n[controller]\nkind = \"{kind}\"\nmodel = \"full\"\n\
         gains = {{ joint = [300.0, 40.0, 1.0] }}\n{compensator}\n\n[trajectory]\n\
         joint = {{ kind = \"polynomial\", order = {order}, target = 0.5, duration = 2.0 }}\n\n\
         [identification]\nbreakaway_rate = 0.05\nbreakaway_threshold_rad = 3e-3\n",
        plant = plant_block(&[("joint", "srlfj")]),
    )
}

/// The thesis' Work–Energy compensator on the SRLFJ (ch.3 eq.21): a = 1.2 N·m, b = −0.9941 N·m/s.
const THESIS_WE_A: f64 = 1.2;
/// See [`THESIS_WE_A`].
const THESIS_WE_B: f64 = -0.9941;

/// ch.3 Table 1: SRLFJ compensators (WE with computed b, mis-tuned ±20 %, steady-state LuGre)
/// and rigid vs composite.
fn srlfj_compensators(
    ctx: &Ctx,
    quick: bool,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let table = "ch.3 Table 1 (SRLFJ composite, θ_f = 0.5, t_f = 2 s)";
    let orders: &[u32] = if quick { &[9] } else { &[9, 7, 5, 3] };
    for &order in orders {
        // The Work–Energy procedure on this trajectory.
        let base = srlfj_toml(
            &format!("srlfj_we_calibration_{order}"),
            order,
            "composite",
            "",
        );
        let sc = assemble(
            "srlfj_we_calibration",
            &base,
            SRLFJ,
            "builtin:urdf/srlfj.urdf",
        )?;
        let spec = sc
            .spec
            .identification
            .clone()
            .unwrap_or_else(IdentificationSpec::default);
        let we = work_energy(&sc, &spec)?;
        let (a, b, w_tau_f) = we
            .first()
            .map_or((0.0, f64::NEG_INFINITY, 0.0), |w| (w.a, w.b, w.w_tau_f));
        // W_τf ≤ 0: the calibration run already delivered what the model dissipates, so the
        // procedure asks for no ramp (a pulse shorter than a control period stands for it) and
        // there is no slope of ours to mis-tune; the sensitivity study then uses the thesis'
        // own compensator τ = 1.2 − 0.9941 t (+ c_m θ̇) and its ±20 % slopes on our plant.
        let ramp = b.is_finite();
        let b = if ramp { b } else { -a / 1e-6 };
        let (sa, sb, whose) = if ramp {
            (a, b, "computed")
        } else {
            (THESIS_WE_A, THESIS_WE_B, "thesis'")
        };
        let we = |a: f64, b: f64| {
            format!(
                "compensator = {{ kind = \"work_energy\", a = {{ joint = {a} }}, b = {{ joint = {b} }} }}"
            )
        };
        // (label, run-name suffix, compensator, thesis RMSE, thesis SSE, case text)
        let mut comps: Vec<(&str, &str, String, &str, &str, String)> = vec![];
        comps.push((
            "WE",
            "WE",
            we(a, b),
            if ramp { "2.55" } else { "—" },
            if ramp { "0.428" } else { "—" },
            if ramp {
                format!("order {order}, WE (a = {a:.3} N·m, b = {b:.3} N·m/s)")
            } else {
                format!("order {order}, WE without ramp (W_τf = {w_tau_f:.4} J ≤ 0: c_m θ̇ only)")
            },
        ));
        for (f, label, suffix, th_rmse, th_sse) in [
            (1.0, "WE ×1.0 b", "WE_b1_0", "2.55", "0.428"),
            (1.2, "WE ×1.2 b", "WE_b1_2", "4.16", "14.6"),
            (0.8, "WE ×0.8 b", "WE_b0_8", "4.25", "8.43"),
        ] {
            if ramp && f == 1.0 {
                continue; // the computed b is the "WE" row itself
            }
            comps.push((
                label,
                suffix,
                we(sa, f * sb),
                th_rmse,
                th_sse,
                format!(
                    "order {order}, {label}, {whose} (a = {sa:.3} N·m, b = {:.3} N·m/s)",
                    f * sb
                ),
            ));
        }
        comps.push((
            "LuGre",
            "LuGre",
            "compensator = { kind = \"lugre_pd\", gains = { joint = [0.0, 0.0] } }".to_string(),
            "3.44",
            "9.72",
            format!("order {order}, steady-state LuGre map"),
        ));
        let mut sse = std::collections::BTreeMap::new();
        let mut rmse = std::collections::BTreeMap::new();
        for (label, suffix, comp, th_rmse, th_sse, case) in &comps {
            let name = format!("srlfj_o{order}_{suffix}");
            let (_, r) = ctx.run(
                &name,
                &srlfj_toml(&name, order, "composite", comp),
                SRLFJ,
                "builtin:urdf/srlfj.urdf",
            )?;
            let j = &r.summary.joints[0];
            sse.insert(*label, j.sse_pct.map(f64::abs));
            rmse.insert(*label, j.rmse_rad);
            rows.push(Row {
                table: table.into(),
                case: case.clone(),
                quantity: "RMSE ×1e-2 rad / |SSE| %".into(),
                thesis: if order == 9 {
                    format!("{th_rmse} / {th_sse}")
                } else {
                    "—".into()
                },
                ours: format!(
                    "{} / {}",
                    fmt_e(j.rmse_rad, 100.0, 2),
                    fmt_e(j.sse_pct.map(f64::abs), 1.0, 3)
                ),
            });
        }
        verdicts.push(Verdict {
            table: table.into(),
            conclusion: format!("order {order}: WE SSE below LuGre SSE"),
            holds: matches!((sse["WE"], sse["LuGre"]), (Some(a), Some(b)) if a < b),
            evidence: format!(
                "|SSE| WE {} %, LuGre {} %",
                fmt_e(sse["WE"], 1.0, 3),
                fmt_e(sse["LuGre"], 1.0, 3)
            ),
        });
        let nominal = if ramp { "WE" } else { "WE ×1.0 b" };
        let (s0, s1, s2) = (sse[nominal], sse["WE ×1.2 b"], sse["WE ×0.8 b"]);
        verdicts.push(Verdict {
            table: table.into(),
            conclusion: format!(
                "order {order}: the energy-balance b beats the ±20 % mis-tuned slopes (SSE)"
            ),
            holds: matches!((s0, s1, s2), (Some(a), Some(b), Some(c)) if a < b && a < c),
            evidence: format!(
                "{}|SSE| b {} %, ×1.2 {} %, ×0.8 {} %",
                if ramp {
                    String::new()
                } else {
                    format!(
                        "our one-shot procedure gives W_τf = {w_tau_f:.4} J ≤ 0 (no ramp), so the \
                         thesis' a = {THESIS_WE_A}, b = {THESIS_WE_B} are used: "
                    )
                },
                fmt_e(s0, 1.0, 3),
                fmt_e(s1, 1.0, 3),
                fmt_e(s2, 1.0, 3)
            ),
        });
        if order == 9 {
            let comp = &comps[0].2;
            let name = format!("srlfj_o{order}_rigid_WE");
            let (_, r) = ctx.run(
                &name,
                &srlfj_toml(&name, order, "rigid", comp),
                SRLFJ,
                "builtin:urdf/srlfj.urdf",
            )?;
            let j = &r.summary.joints[0];
            rows.push(Row {
                table: table.into(),
                case: "order 9, rigid + WE".into(),
                quantity: "RMSE ×1e-2 rad / |SSE| %".into(),
                thesis: "4.10 / 5.2".into(),
                ours: format!(
                    "{} / {}",
                    fmt_e(j.rmse_rad, 100.0, 2),
                    fmt_e(j.sse_pct.map(f64::abs), 1.0, 3)
                ),
            });
            verdicts.push(Verdict {
                table: table.into(),
                conclusion: "composite + WE beats rigid + WE (RMSE)".into(),
                holds: matches!((rmse["WE"], j.rmse_rad), (Some(a), Some(b)) if a < b)
                    || (rmse["WE"].is_some() && !r.summary.stable),
                evidence: format!(
                    "RMSE composite {} , rigid {} ×1e-2 rad",
                    fmt_e(rmse["WE"], 100.0, 2),
                    fmt_e(j.rmse_rad, 100.0, 2)
                ),
            });
        }
    }
    Ok(())
}

/// Writes `reproduce.md`, `reproduce.csv`, `verdicts.csv` and `reproduce.json`.
pub fn write_tables(out: &Path, rep: &Reproduction) -> Result<Vec<PathBuf>, ReportError> {
    let io = |p: &Path, e: &dyn std::fmt::Display| ReportError::Io {
        path: p.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| io(out, &e))?;
    let mut md = String::from(
        "# flexarm reproduce: thesis figures beside ours\n\nSimulated realistic plant: 1 kHz sampled control, \
         0.0015 rad encoders, 50 Hz velocity filter, dynamic LuGre friction whose start stiction is 1.54 × \
         the fitted level (end: fitted); compensators see the steady-state fit. \"unstable\" = the \
         simulation diverged.\n\n## Conclusions\n\n\
         | table | thesis conclusion | holds here | our numbers |\n|---|---|---|---|\n",
    );
    let c = |t: &str| t.replace('|', "\\|");
    for v in &rep.verdicts {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            c(&v.table),
            c(&v.conclusion),
            if v.holds { "yes" } else { "**no**" },
            c(&v.evidence)
        );
    }
    md.push_str(
        "\n## Side by side\n\n| table | case | quantity | thesis | ours |\n|---|---|---|---|---|\n",
    );
    for r in &rep.rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} |",
            c(&r.table),
            c(&r.case),
            c(&r.quantity),
            c(&r.thesis),
            c(&r.ours)
        );
    }
    let p_md = out.join("reproduce.md");
    std::fs::write(&p_md, md).map_err(|e| io(&p_md, &e))?;
    let p_csv = out.join("reproduce.csv");
    let mut w = csv::Writer::from_path(&p_csv).map_err(|e| io(&p_csv, &e))?;
    w.write_record(["table", "case", "quantity", "thesis", "ours"])
        .map_err(|e| io(&p_csv, &e))?;
    for r in &rep.rows {
        w.write_record([&r.table, &r.case, &r.quantity, &r.thesis, &r.ours])
            .map_err(|e| io(&p_csv, &e))?;
    }
    w.flush().map_err(|e| io(&p_csv, &e))?;
    let p_v = out.join("verdicts.csv");
    let mut w = csv::Writer::from_path(&p_v).map_err(|e| io(&p_v, &e))?;
    w.write_record(["table", "conclusion", "holds", "evidence"])
        .map_err(|e| io(&p_v, &e))?;
    for v in &rep.verdicts {
        w.write_record([&v.table, &v.conclusion, &v.holds.to_string(), &v.evidence])
            .map_err(|e| io(&p_v, &e))?;
    }
    w.flush().map_err(|e| io(&p_v, &e))?;
    let p_json = out.join("reproduce.json");
    report::write_json(&p_json, rep)?;
    Ok(vec![p_md, p_csv, p_v, p_json])
}
