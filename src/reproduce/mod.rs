//! `flexarm reproduce`: the thesis experiments on the simulated realistic plant, with the
//! thesis' reported figure beside ours and a verdict on each of its conclusions (thesis ch.2–5).
//!
//! The plant is "realistic" (guide, the realistic plant): control sampled at 1 kHz with zero-order hold,
//! 0.0015 rad/count encoders on motors and links, velocities from a 25 Hz low-pass filtered
//! difference ([`VELOCITY_ESTIMATE`]), amplifier limits of 20 / 5 N·m (`amplifier`), and
//! true friction = dynamic LuGre (the thesis' fitted maps, σ0 = 1e5 N·m/rad)
//! whose stiction at the start of a motion is higher than the fitted level (scaled by the
//! SRLFJ's measured breakaway over its fitted stiction, on the SRLFJ and on the TRLFJ
//! shoulder, which shares its fitted map; the TRLFJ elbow keeps its fitted map) while the
//! fitted level holds when coming to rest — the start/end difference the thesis blames for
//! its experimental errors.
//! The compensators see the steady-state fit only.
//!
//! Every generated scenario is written next to its results so that any run can be repeated
//! with `flexarm run`.

pub mod figures;

use crate::identify::IdentificationSpec;
use crate::identify::work_energy::work_energy;
use crate::model::urdf;
use crate::scenario::report::{self, ReportError};
use crate::scenario::runner::{self, RunOptions, RunResult};
use crate::scenario::{Scenario, ScenarioError, parse_spec};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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

/// What our simulation says of a thesis conclusion.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", content = "reason", rename_all = "snake_case")]
pub enum Status {
    /// The conclusion holds.
    Holds,
    /// The conclusion does not hold.
    DoesNotHold,
    /// The conclusion cannot follow from the design the thesis documents (the reason says
    /// why): no documented gain, limit or model choice produces it, so neither a "holds" nor
    /// a "does not hold" would be a statement about the thesis.
    NotReproducible(String),
}

impl Status {
    /// `Holds` or `DoesNotHold`.
    pub fn from_bool(holds: bool) -> Status {
        if holds {
            Status::Holds
        } else {
            Status::DoesNotHold
        }
    }
    /// Short label: "holds", "does not hold", "not reproducible".
    pub fn label(&self) -> &'static str {
        match self {
            Status::Holds => "holds",
            Status::DoesNotHold => "does not hold",
            Status::NotReproducible(_) => "not reproducible",
        }
    }
    /// The verdict as the report writes it ("not reproducible from the documented design
    /// (reason)" for the third kind).
    pub fn text(&self) -> String {
        match self {
            Status::NotReproducible(r) => {
                format!("not reproducible from the documented design ({r})")
            }
            s => s.label().to_string(),
        }
    }
}

/// A thesis conclusion and what our simulation says of it.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// Thesis table.
    pub table: String,
    /// The conclusion.
    pub conclusion: String,
    /// The verdict.
    pub status: Status,
    /// Our numbers behind the verdict.
    pub evidence: String,
}

impl Verdict {
    /// A holds / does-not-hold verdict.
    fn from_bool(table: &str, conclusion: String, holds: bool, evidence: String) -> Verdict {
        Verdict {
            table: table.into(),
            conclusion,
            status: Status::from_bool(holds),
            evidence,
        }
    }
    /// A not-reproducible verdict with its reason.
    fn not_reproducible(
        table: &str,
        conclusion: String,
        reason: String,
        evidence: String,
    ) -> Verdict {
        Verdict {
            table: table.into(),
            conclusion,
            status: Status::NotReproducible(reason),
            evidence,
        }
    }
    /// Whether the conclusion holds.
    pub fn holds(&self) -> bool {
        self.status == Status::Holds
    }
}

/// Everything `reproduce` produced.
#[derive(Debug, Clone, Serialize)]
pub struct Reproduction {
    /// Side-by-side rows.
    pub rows: Vec<Row>,
    /// Verdicts.
    pub verdicts: Vec<Verdict>,
    /// Overlaid time histories of the headline cases written under `figures/`: (title,
    /// file name).
    pub histories: Vec<(String, String)>,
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
    /// Stopped by the user (Ctrl-C) before the run named; the tables of the experiments that
    /// finished were written.
    #[error(
        "interrupted before run '{before}': the {done} runs that finished are in their folders and \
         the {verdicts} verdicts reached so far in the tables (verdicts.csv, reproduce.md)"
    )]
    Interrupted {
        /// The run that was about to start.
        before: String,
        /// Runs finished.
        done: u64,
        /// Verdicts reached.
        verdicts: usize,
    },
}

/// Ratio of the true start (breakaway) stiction to the fitted map's stiction: the SRLFJ
/// breakaway torque measured on the hardware, a = 1.2 N·m (ch.3 §5.2), over the fitted
/// τ_s = 1.57 − 0.792 = 0.778 N·m (ch.3 eq.10).
pub const START_STICTION_RATIO: f64 = 1.2 / 0.778;

/// Ratio of the true start stiction to the fitted one for a joint with friction preset
/// `preset`: [`START_STICTION_RATIO`] where the breakaway was measured — the SRLFJ, and the
/// TRLFJ shoulder, whose fitted map is the SRLFJ's (the same drive: ch.2 eq.7 and ch.3 eq.10
/// agree to 0.2 %) — and 1 (the fitted map at start and end) for the TRLFJ elbow, a different
/// drive whose breakaway the thesis never measured.
pub fn start_stiction_ratio(preset: &str) -> f64 {
    match preset {
        "srlfj" | "trlfj_shoulder" => START_STICTION_RATIO,
        _ => 1.0,
    }
}

/// The realistic plant block shared by every experiment (module docs), for the given joints
/// and their preset names: the true friction is the preset's LuGre whose stiction at the start
/// of a motion is [`start_stiction_ratio`] × the fitted one, while the fitted level applies
/// when coming to rest (the thesis: "the stiction at the beginning of the manoeuvre is usually
/// greater than that at the end").
fn plant_block(joints: &[(&str, &str)]) -> String {
    plant_block_with(joints, VELOCITY_ESTIMATE)
}

/// The velocity estimate of the reproduce plant (the `[plant]` key and value): the thesis'
/// first-order low-pass filtered difference of the encoder positions, at 25 Hz (the thesis
/// gives no cut-off). Chosen by the motor-loop evidence `flexarm reproduce` prints (table
/// "plant: shoulder motor loop"): with the thesis' K_d = 40 N·m·s/rad on the shoulder motor
/// (J = 0.011 kg·m², sampled at 1 kHz) every estimate at 50 Hz or more drives the amplifier
/// into its 20 N·m limit (the old 50 Hz filter: 95 % of |τ| up to 19.3 N·m, chatter 6.8 N·m
/// RMS), while at 25 Hz the filtered difference stays below the limit (peak 16.1 N·m, chatter
/// 3.2 N·m RMS) with the same tracking (0.40 / 0.55 % max normalized error); the tracking
/// observer at 25 Hz chatters a little less (2.7 N·m) but doubles the elbow's error (1.9 %),
/// and 15 Hz lags more (see the table).
pub const VELOCITY_ESTIMATE: (&str, f64) = ("velocity_filter_hz", 25.0);

/// Amplifier limits of the reproduce plant per joint preset: (current limit A, K_t N·m/A,
/// link side). K_t is the thesis' (8.92 shoulder, 1.31 elbow); the thesis gives no current
/// limit, so the limit is the URDF's `<limit effort>` (20 N·m shoulder and SRLFJ, 5 N·m elbow)
/// over K_t — a torque the drive can produce, well above what the thesis' motions need.
fn amplifier(preset: &str) -> (f64, f64) {
    match preset {
        "trlfj_elbow" => (5.0 / 1.31, 1.31),
        _ => (20.0 / 8.92, 8.92),
    }
}

/// [`plant_block`] with a given velocity estimate (`[plant]` key, Hz).
fn plant_block_with(joints: &[(&str, &str)], velocity: (&str, f64)) -> String {
    let mut s = format!(
        "[plant]\ncontrol_rate_hz = 1000\nencoder_resolution_rad = 0.0015\n{} = {:?}\n",
        velocity.0, velocity.1
    );
    let (mut cur, mut kt) = (String::new(), String::new());
    for (j, preset) in joints {
        let (i, k) = amplifier(preset);
        let _ = write!(
            cur,
            "{}{j} = {i:.4}",
            if cur.is_empty() { "" } else { ", " }
        );
        let _ = write!(kt, "{}{j} = {k:?}", if kt.is_empty() { "" } else { ", " });
    }
    let _ = writeln!(
        s,
        "current_limit_a = {{ {cur} }}\ntorque_constant_nm_per_a = {{ {kt} }}"
    );
    for (j, preset) in joints {
        let f = crate::friction::preset(preset).expect("known preset");
        let ratio = start_stiction_ratio(preset);
        if ratio == 1.0 {
            continue; // the URDF's fitted map as it is
        }
        let _ = writeln!(
            s,
            "[plant.true_friction.{j}]\nstiction = {:.4}\nstiction_neg = {:.4}\nstiction_end = {:.4}\nstiction_end_neg = {:.4}",
            f.positive.stiction * ratio,
            f.negative.stiction * ratio,
            f.positive.stiction,
            f.negative.stiction
        );
    }
    s
}

struct Ctx {
    out: PathBuf,
    /// One tick per finished run (hidden without progress output).
    bar: indicatif::ProgressBar,
    /// Set by the caller (Ctrl-C) to stop before the next run.
    cancel: Option<Arc<AtomicBool>>,
    /// Overlaid histories written so far (title, file under `figures/`).
    histories: std::cell::RefCell<Vec<(String, String)>>,
}

impl Ctx {
    fn run(
        &self,
        name: &str,
        toml: &str,
        urdf_text: &str,
        urdf_name: &str,
    ) -> Result<(Scenario, RunResult), ReproduceError> {
        if self
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
        {
            return Err(ReproduceError::Interrupted {
                before: name.to_string(),
                done: self.bar.position(),
                verdicts: 0,
            });
        }
        let sc = assemble(name, toml, urdf_text, urdf_name)?;
        let dir = self.out.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| ReportError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        // The run folder holds the scenario as run and the URDF it names (the repository's
        // file, unchanged; variants are `[robot_edits]` in the scenario), so that
        // `flexarm run <dir>/scenario.toml` repeats the run anywhere.
        let io = |e: std::io::Error| ReportError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        };
        std::fs::write(dir.join(urdf_name), urdf_text).map_err(io)?;
        std::fs::write(dir.join("scenario.toml"), toml).map_err(io)?;
        self.bar.set_message(name.to_string());
        let r = runner::run(&sc, RunOptions::default())?;
        report::write_all(&dir, &r)?;
        self.bar.inc(1);
        Ok((sc, r))
    }
}

/// One curve of an overlay: (legend, t s, y).
type Curve<'a> = (String, &'a [f64], Vec<f64>);

impl Ctx {
    /// Writes `figures/<file>.png`: one panel per (panel title, y label, curves), each curve
    /// (legend, t s, y) drawn over the others.
    fn overlay(
        &self,
        file: &str,
        title: &str,
        panels: &[(&str, &str, Vec<Curve<'_>>)],
    ) -> Result<(), ReproduceError> {
        use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
        let dir = self.out.join("figures");
        std::fs::create_dir_all(&dir).map_err(|e| ReportError::Io {
            path: dir.display().to_string(),
            message: e.to_string(),
        })?;
        let fig = Figure {
            title: title.into(),
            panels: panels
                .iter()
                .map(|(pt, yl, curves)| Panel {
                    title: pt.to_string(),
                    x_label: "t [s]".into(),
                    y_label: yl.to_string(),
                    series: curves
                        .iter()
                        .map(|(l, t, y)| Series {
                            label: l.clone(),
                            x: t,
                            y,
                            style: LineStyle::Solid,
                        })
                        .collect(),
                    equal_aspect: false,
                })
                .collect(),
            columns: panels.len().min(2),
            panel_size: (700, 420),
        };
        let name = format!("{file}.png");
        write_png(&dir.join(&name), &fig).map_err(ReportError::from)?;
        self.histories.borrow_mut().push((title.into(), name));
        Ok(())
    }
}

/// Normalized link error (q − q_d)/q_f of joint `j` of a run, %.
fn norm_err(r: &RunResult, j: usize, qf: f64) -> Vec<f64> {
    let s = &r.series;
    s.q_link[j]
        .iter()
        .zip(&s.q_des[j])
        .map(|(q, d)| (q - d) / qf * 100.0)
        .collect()
}

/// Tip error ‖p − p_d‖ of a run, mm.
fn tip_err_mm(r: &RunResult) -> Vec<f64> {
    let s = &r.series;
    (0..s.t.len())
        .map(|i| {
            (0..3)
                .map(|k| (s.tip[k][i] - s.tip_des[k][i]).powi(2))
                .sum::<f64>()
                .sqrt()
                * 1e3
        })
        .collect()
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
    trlfj_toml_edited(name, qs, qe, tf, controller, plant, "")
}

/// TRLFJ scenario text with a given `[plant]` block and `[robot_edits]` tables (`edits`).
fn trlfj_toml_edited(
    name: &str,
    qs: f64,
    qe: f64,
    tf: f64,
    controller: &str,
    plant: &str,
    edits: &str,
) -> String {
    format!(
        "name = \"{name}\"\nrobot = \"trlfj.urdf\"\ntip_link = \"tip\"\n\n{edits}\n[simulation]\ndt = 1e-4\n\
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
        "swarm" => format!(
            "[controller]\nkind = \"swarm\"\nalpha = [{a:?}, {a:?}, {a:?}]\nbeta = [{b:?}, {b:?}, {b:?}]\n\
             initial_gains = {g}\n{LUGRE_PD}\n",
            a = SWARM_ALPHA,
            b = SWARM_BETA
        ),
        "composite_reduced" => format!(
            "[controller]\nkind = \"composite\"\nmodel = \"reduced\"\ngains = {g}\n{LUGRE_PD}\n"
        ),
        k => format!("[controller]\nkind = \"{k}\"\nmodel = \"full\"\ngains = {g}\n{LUGRE_PD}\n"),
    }
}

const THESIS_GAINS: [[f64; 3]; 2] = [[300.0, 40.0, 1.0], [60.0, 5.0, 1.0]];

/// Swarm update coefficient α (1/(rad·s), every gain) of the reproduce runs, unreadable in
/// the thesis: chosen by `flexarm tune scenarios/tune_swarm_alpha_beta.toml` (CMA-ES,
/// 49 evaluations, worst max tip error over 8 perturbed plants at q_f = 1.5 rad, t_f = 4 s —
/// the base case of the Table 4 and 5 trend studies; the Table 2 and 3 cases at 0.5, 1.0 and
/// 2.5 rad were not tuned on): α = 579, β = 103 cut it from 12.2 mm (α = β = 20) to 7.96 mm;
/// rounded.
pub const SWARM_ALPHA: f64 = 580.0;
/// Swarm update coefficient β (1/(m·s)), see [`SWARM_ALPHA`].
pub const SWARM_BETA: f64 = 500.0;

/// Runs the experiments (`quick`: one case per table, for CI) into `out`.
pub fn reproduce(out: &Path, quick: bool, progress: bool) -> Result<Reproduction, ReproduceError> {
    reproduce_with(out, quick, progress, None)
}

/// [`reproduce`], stopping before the next run once `cancel` is set (Ctrl-C): the tables of
/// what finished are written and [`ReproduceError::Interrupted`] is returned.
pub fn reproduce_with(
    out: &Path,
    quick: bool,
    progress: bool,
    cancel: Option<Arc<AtomicBool>>,
) -> Result<Reproduction, ReproduceError> {
    let bar = if progress {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} reproduce: {pos} runs done, running {msg} ({elapsed})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(200));
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let ctx = Ctx {
        out: out.to_path_buf(),
        bar,
        cancel,
        histories: Default::default(),
    };
    let mut rows = vec![];
    let mut verdicts = vec![];
    let res = (|| {
        gain_units_analysis(&mut rows, &mut verdicts)?;
        motor_loop_evidence(&ctx, &mut rows)?;
        trlfj_composite_vs_rigid(&ctx, quick, &mut rows, &mut verdicts)?;
        rotor_coupling_claim(&ctx, &mut rows, &mut verdicts)?;
        trlfj_swarm(&ctx, quick, &mut rows, &mut verdicts)?;
        srlfj_compensators(&ctx, quick, &mut rows, &mut verdicts)
    })();
    ctx.bar.finish_and_clear();
    let rep = Reproduction {
        rows,
        verdicts,
        histories: ctx.histories.take(),
    };
    match res {
        Ok(()) => {
            write_tables(out, &rep)?;
            Ok(rep)
        }
        Err(ReproduceError::Interrupted { before, done, .. }) => {
            // Partial output: the finished experiments' rows and verdicts.
            write_tables(out, &rep)?;
            Err(ReproduceError::Interrupted {
                before,
                done,
                verdicts: rep.verdicts.len(),
            })
        }
        Err(e) => Err(e),
    }
}

fn max_norm(r: &RunResult, j: usize) -> Option<f64> {
    r.summary.joints[j].max_norm_err_pct
}

/// ch.4 eq.5–8: the thesis' gains in both readings of their units
/// ([`crate::control::pid::GainUnits`]), by the linearized closed loop of each controller on
/// the flexible TRLFJ at q = (0.5, 0.5) rad with the LuGre-PD motor PD and the friction's
/// viscous part as motor dampers ([`crate::control::stability`]).
fn gain_units_analysis(
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let table = "ch.4 eq.5–8 (TRLFJ gains [300, 40, 1] / [60, 5, 1], linearized loop)";
    let model = urdf::load_str(TRLFJ, "trlfj.urdf").map_err(ScenarioError::from)?;
    let viscous: Vec<f64> = model
        .joints
        .iter()
        .map(|j| {
            j.friction
                .map_or(0.0, |f| 0.5 * (f.positive.viscous + f.negative.viscous))
        })
        .collect();
    let mut worst = std::collections::BTreeMap::new();
    for units in ["unit_inertia", "torque"] {
        for kind in ["rigid", "composite", "swarm"] {
            let controller = trlfj_controller(kind, THESIS_GAINS).replacen(
                "\n",
                &format!("\ngain_units = \"{units}\"\n"),
                1,
            );
            let toml = format!(
                "name = \"gain_units\"\nrobot = \"trlfj.urdf\"\n[simulation]\ndt = 1e-4\nduration = 2.0\n\
                 [plant]\nfriction = \"none\"\n{controller}"
            );
            let sc = assemble("gain_units", &toml, TRLFJ, "trlfj.urdf")?;
            let c = crate::scenario::build::build_controller(&sc).map_err(|e| {
                ScenarioError::Invalid {
                    file: sc.source.clone(),
                    key: "controller".into(),
                    message: e.to_string(),
                }
            })?;
            let lin =
                crate::control::stability::linearize(&c, &sc.plant_dynamics, &[0.5, 0.5], &viscous);
            let re = lin.as_ref().map_or(f64::NAN, |l| l.max_real());
            let hz = lin.as_ref().map_or(f64::NAN, |l| {
                l.poles
                    .iter()
                    .copied()
                    .fold(None::<nalgebra::Complex<f64>>, |acc, p| match acc {
                        Some(a) if a.re >= p.re => Some(a),
                        _ => Some(p),
                    })
                    .map_or(0.0, |p| p.im.abs() / std::f64::consts::TAU)
            });
            worst.insert((units, kind), re);
            rows.push(Row {
                table: table.into(),
                case: format!("{kind}, gain_units = {units}"),
                quantity: "max Re of the closed-loop poles [1/s] (at Hz)".into(),
                thesis: "stable (eq.8 roots negative)".into(),
                ours: format!("{re:+.3e} ({hz:.2} Hz)"),
            });
        }
    }
    let default = crate::control::pid::GainUnits::default().as_str();
    let stable = ["rigid", "composite", "swarm"]
        .iter()
        .all(|k| worst[&(default, *k)] < 0.0);
    verdicts.push(Verdict::from_bool(
        table,
        format!(
            "the gains chosen from the rigid error equation (8) are a stable start on the \
             flexible-joint arm (gain_units = {default}, the default)"
        ),
        stable,
        format!(
            "max Re of the poles, rigid / composite / swarm: unit-inertia {:+.2e} / {:+.2e} / {:+.2e} 1/s, \
             torque {:+.2} / {:+.2} / {:+.2} 1/s",
            worst[&("unit_inertia", "rigid")],
            worst[&("unit_inertia", "composite")],
            worst[&("unit_inertia", "swarm")],
            worst[&("torque", "rigid")],
            worst[&("torque", "composite")],
            worst[&("torque", "swarm")],
        ),
    ));
    Ok(())
}

/// Shoulder motor torque of a run: (peak |τ|, 95th percentile of |τ|, RMS of τ minus its
/// zero-phase 10 Hz low-pass: the chatter), N·m.
fn torque_stats(r: &RunResult, j: usize) -> (f64, f64, f64) {
    let tau = &r.series.tau_motor[j];
    let t = &r.series.t;
    if tau.len() < 2 {
        return (0.0, 0.0, 0.0);
    }
    let h = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    let mut smooth = tau.clone();
    let mut y = smooth[0];
    for v in smooth.iter_mut() {
        y = crate::control::plant::low_pass(y, *v, 10.0, h);
        *v = y;
    }
    let mut y = smooth[smooth.len() - 1];
    for v in smooth.iter_mut().rev() {
        y = crate::control::plant::low_pass(y, *v, 10.0, h);
        *v = y;
    }
    let mut abs: Vec<f64> = tau.iter().map(|v| v.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let peak = abs[abs.len() - 1];
    let p95 = abs[(0.95 * (abs.len() - 1) as f64).round() as usize];
    let chatter = (tau
        .iter()
        .zip(&smooth)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / tau.len() as f64)
        .sqrt();
    (peak, p95, chatter)
}

/// The evidence behind [`VELOCITY_ESTIMATE`]: the TRLFJ composite controller at [1.0, 1.0]
/// with the thesis' shoulder motor PD (K_p = 500, K_d = 40 on J = 0.011 kg·m², sampled at
/// 1 kHz) under both velocity estimates at 50 Hz, amplifier limits on.
fn motor_loop_evidence(ctx: &Ctx, rows: &mut Vec<Row>) -> Result<(), ReproduceError> {
    let table =
        "plant: shoulder motor loop (TRLFJ composite [1.0, 1.0], 1 kHz, 0.0015 rad encoders)";
    let joints = [("shoulder", "trlfj_shoulder"), ("elbow", "trlfj_elbow")];
    for (what, key, stem) in [
        (
            "filtered difference",
            "velocity_filter_hz",
            "filtered_difference",
        ),
        (
            "tracking observer",
            "velocity_observer_hz",
            "tracking_observer",
        ),
    ] {
        for hz in [15.0, 25.0, 50.0, 100.0] {
            let name = format!("plant_velocity_{stem}_{hz}");
            let plant = plant_block_with(&joints, (key, hz));
            let controller = trlfj_controller("composite", THESIS_GAINS);
            let toml = trlfj_toml_on(&name, 1.0, 1.0, 2.0, &controller, &plant);
            let (_, r) = ctx.run(&name, &toml, TRLFJ, "trlfj.urdf")?;
            let (peak, p95, chatter) = torque_stats(&r, 0);
            rows.push(Row {
                table: table.into(),
                case: format!("{what} {hz} Hz"),
                quantity:
                    "shoulder τ: peak / 95th pct |τ| / chatter RMS [N·m]; max norm. err s/e [%]"
                        .into(),
                thesis: "— (amplifier limit here 20 N·m)".into(),
                ours: format!(
                    "{peak:.2} / {p95:.2} / {chatter:.2}; {} / {}",
                    fmt_e(max_norm(&r, 0), 1.0, 3),
                    fmt_e(max_norm(&r, 1), 1.0, 3)
                ),
            });
        }
    }
    Ok(())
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
        let mut rigid_sc = None; // the last one run: the rigid controller's scenario
        for kind in ["composite", "rigid"] {
            let name = format!("trlfj_{kind}_{}_{}", qf[0], qf[1]);
            let toml = trlfj_toml(
                &name,
                qf[0],
                qf[1],
                2.0,
                &trlfj_controller(kind, THESIS_GAINS),
            );
            let (sc, r) = ctx.run(&name, &toml, TRLFJ, "trlfj.urdf")?;
            res.push(r);
            rigid_sc = Some(sc);
        }
        let (c, r) = (&res[0], &res[1]);
        let case = format!("[{}, {}]", qf[0], qf[1]);
        if rigid_base.is_none() {
            let curves = |j: usize| {
                vec![
                    (
                        "composite".to_string(),
                        &c.series.t[..],
                        norm_err(c, j, qf[j]),
                    ),
                    ("rigid".to_string(), &r.series.t[..], norm_err(r, j, qf[j])),
                ]
            };
            ctx.overlay(
                "trlfj_composite_vs_rigid_1_1",
                &format!("ch.2 Table 3, TRLFJ {case}: composite vs rigid (thesis max: shoulder 0.868 / 1.09 %, elbow 1.58 / 1.94 %)"),
                &[
                    ("shoulder", "(q − q_d)/q_f [%]", curves(0)),
                    ("elbow", "(q − q_d)/q_f [%]", curves(1)),
                ],
            )?;
        }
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
            status: Status::from_bool(beats),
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
            // The thesis' rigid response was unstable here while it tracked at [1.0, 1.0].
            // Our rigid loop (τ_c0 feed-forward + link PID + the motor PD pulling θ to q_d) is
            // linear in the amplitude — its normalized error is the same at every [q_f] and
            // its linearized loop is stable at every configuration — so nothing documented
            // produces an amplitude threshold (the evidence keeps our numbers).
            let base = rigid_base.expect("set by the first case");
            verdicts.push(Verdict::not_reproducible(
                table,
                format!("rigid controller unstable at {case} (while it tracks at [1.0, 1.0])"),
                "the rigid loop of the documented structure is linear in the amplitude, so its \
                 normalized error cannot grow with it; no documented gain, current limit or \
                 friction gives a threshold, and the thesis' starred elbow errors are all ≈ 1 rad \
                 (0.996, 0.987, 1.008), as from a hardware stop or safety cut-off"
                    .into(),
                format!(
                    "rigid: stable = {}, max norm. error {} / {} % vs {} / {} % at [1.0, 1.0]",
                    r.summary.stable,
                    fmt_e(ours[1], 1.0, 3),
                    fmt_e(ours[3], 1.0, 3),
                    fmt_e(base[0], 1.0, 3),
                    fmt_e(base[1], 1.0, 3)
                ),
            ));
        }
        // What the structure does imply: the motor PD holds θ near q_d while the spring needs
        // the deflection σ0/k, so the rigid link lags by about (σ0/k) K_p / (K_p + K_L)
        // (quasi-static balance of the motor PD K_p and the link PID's K_L = K_P M_jj(q_d) in
        // unit-inertia gains); the composite moves the motor onto q_d + σ0/k.
        let Some(rigid_sc) = rigid_sc else {
            continue;
        };
        let bound = deflection_lag_pct(&rigid_sc, qf)?;
        // Stated for the shoulder, which carries the large spring torque (σ0/k ≈ 5–6 % of
        // q_f against 1.6–2.8 % on the elbow) and where the thesis' own rigid error (1.09 %
        // at [1.0, 1.0]) lies below the lag; on the elbow the quasi-static balance is only an
        // estimate (its spring mode is 4× faster and the shoulder's motion drives it), and
        // the evidence gives its numbers too.
        let follows =
            matches!((ours[1], ours[0]), (Some(rg), Some(cs)) if rg >= bound[0] && cs < bound[0]);
        verdicts.push(Verdict::from_bool(
            table,
            format!(
                "(follows from the thesis' design) at {case} the rigid shoulder error is at least \
                 the spring-deflection lag, which the composite removes"
            ),
            follows,
            format!(
                "deflection lag max (σ0/k)·K_p/(K_p + K_L) {:.3} / {:.3} %; rigid {} / {} %, composite {} / {} % (shoulder / elbow)",
                bound[0],
                bound[1],
                fmt_e(ours[1], 1.0, 3),
                fmt_e(ours[3], 1.0, 3),
                fmt_e(ours[0], 1.0, 3),
                fmt_e(ours[2], 1.0, 3)
            ),
        ));
    }
    Ok(())
}

/// The quasi-static spring-deflection lag of the rigid controller (see its verdict), per
/// joint, as a max normalized error (% of q_f) along the desired motion of scenario `sc`.
fn deflection_lag_pct(sc: &Scenario, qf: &[f64; 2]) -> Result<[f64; 2], ReproduceError> {
    use crate::control::model_based::SlowModel;
    let model = SlowModel::new(&sc.model, crate::dynamics::RotorCoupling::Full).map_err(|e| {
        ScenarioError::Invalid {
            file: sc.source.clone(),
            key: "controller.model".into(),
            message: e.to_string(),
        }
    })?;
    let (link_kp, motor_kp) = match &sc.spec.controller {
        crate::scenario::ControllerSpec::Rigid {
            gains, compensator, ..
        } => {
            let motor = match compensator {
                crate::scenario::CompensatorSpec::LugrePd { gains: g, .. } => g.clone(),
                _ => Default::default(),
            };
            (gains.clone(), motor)
        }
        _ => Default::default(),
    };
    let desired: Vec<_> = sc.desired.iter().flatten().collect();
    let tf = desired.iter().map(|r| r.final_time()).fold(0.0, f64::max);
    let mut out = [0.0f64; 2];
    for i in 0..=400 {
        let t = tf * i as f64 / 400.0;
        let des: Vec<_> = desired.iter().map(|r| r.sample(t)).collect();
        let q: Vec<f64> = des.iter().map(|s| s.pos).collect();
        let p = model.evaluate(&des);
        let m = model.rigid_inertia(&q);
        for (j, jt) in sc.model.joints.iter().enumerate().take(2) {
            let Some(c) = jt.compliance else { continue };
            let kl = link_kp.get(&jt.name).map_or(0.0, |g| g[0]) * m[(j, j)];
            let kp = motor_kp.get(&jt.name).map_or(0.0, |g| g[0]);
            let lag = (p.sigma[j] / c.stiffness).abs() * kp / (kp + kl);
            out[j] = out[j].max(lag / qf[j].abs() * 100.0);
        }
    }
    Ok(out)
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
        |prefix: &str, case: &str, plant: &str, edits: &str, digits: usize, thesis: &str| {
            let mut errs = vec![];
            for (kind, label) in [("composite", "full"), ("composite_reduced", "reduced")] {
                let name = format!("{prefix}_{label}");
                let toml = trlfj_toml_edited(
                    &name,
                    1.0,
                    1.0,
                    2.0,
                    &trlfj_controller(kind, THESIS_GAINS),
                    plant,
                    edits,
                );
                let r = ctx.run(&name, &toml, TRLFJ, "trlfj.urdf")?.1;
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
        "",
        5,
        "full more accurate",
    )?;
    // The same with direct-drive rotors (N = 1, for the controllers' models and the plant
    // alike), ideal sensors and no friction: where the rotor–carrier coupling is largest and
    // nothing else masks it.
    let errs_dd = pair(
        "trlfj_direct_drive_composite_model",
        "direct drive (N = 1), ideal plant, ",
        "[plant]\nfriction = \"none\"\n",
        "[robot_edits.joints.shoulder]\ngear_ratio = 1.0\n[robot_edits.joints.elbow]\ngear_ratio = 1.0\n",
        6,
        "—",
    )?;
    let sum = |e: &[Option<f64>; 2]| e.iter().map(|v| v.unwrap_or(f64::INFINITY)).sum::<f64>();
    verdicts.push(Verdict {
        table: table.into(),
        conclusion: "with direct-drive rotors, the full-coupling composite controller is more accurate than the reduced one".into(),
        status: Status::from_bool(sum(&errs_dd[0]) < sum(&errs_dd[1])),
        evidence: format!(
            "sum of max link errors: full {:.2e} rad, reduced {:.2e} rad",
            sum(&errs_dd[0]),
            sum(&errs_dd[1])
        ),
    });
    verdicts.push(Verdict {
        table: table.into(),
        conclusion: "a composite controller built on the full rotor-coupling model is more accurate than one on the reduced model".into(),
        status: Status::from_bool(sum(&errs[0]) < sum(&errs[1])),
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
            Ok(ctx.run(name, &toml, TRLFJ, "trlfj.urdf")?.1)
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
        status: Status::from_bool(all_stable && worst_norm < 1.5),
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
        .run("trlfj_rigid_tf4_1.0", &toml, TRLFJ, "trlfj.urdf")?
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
    ctx.overlay(
        "trlfj_swarm_vs_rigid_1_0",
        "ch.4 Table 3, TRLFJ q_f = 1.0, t_f = 4 s: swarm vs rigid (thesis max tip error 3.6 vs 17 mm)",
        &[(
            "tip error",
            "‖p − p_d‖ [mm]",
            vec![
                ("swarm".to_string(), &s1.series.t[..], tip_err_mm(&s1)),
                ("rigid".to_string(), &r1.series.t[..], tip_err_mm(&r1)),
            ],
        )],
    )?;
    let (ts, tr) = (tip_mm(&s1), tip_mm(&r1));
    verdicts.push(Verdict {
        table: t3.into(),
        conclusion: "swarm max tip error ≥ 3× smaller than rigid".into(),
        status: Status::from_bool(match (ts, tr) {
            (Some(a), Some(b)) => b >= 3.0 * a,
            (Some(_), None) => true,
            _ => false,
        }),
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
        status: Status::from_bool(grows),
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
        status: Status::from_bool(spread < 0.5),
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

/// Link feedback of the ch.3 SRLFJ experiments: a PD in torque units, no integral, with
/// K_P over this band (N·m/rad; K_D = K_P / 10 N·m·s/rad). The thesis gives no link gains
/// for ch.3; its Work–Energy protocol implies the structure but not the gain. (i) The
/// compensator is feed-forward ("did not need any feedback") and the final error depends on b
/// (Table 1: SSE 0.43 % with b, 14.6 % / 8.4 % with ±20 %): no integral, which would remove
/// any final error whatever b is. (ii) The calibration run fell short of the energy friction
/// takes (W_τf = 0.157 J > 0): a position loop weak enough that Coulomb friction stops the
/// link early. A PD stopped by Coulomb friction leaves about τ_c² / K_P undelivered, which
/// with the thesis' W_τf puts K_P between τ_c² / W_τf = 6 (its W_coulomb / θ_f = 0.995 N·m) and
/// 16 N·m/rad (the fitted τ_c = 1.57 N·m): the band spans that range. A conclusion holds when
/// it holds over the whole band, does not hold when it fails over the whole band, and is
/// "not reproducible" when it depends on the undocumented gain.
pub const SRLFJ_KP_BAND: [f64; 5] = [6.0, 8.0, 10.0, 12.0, 16.0];

/// SRLFJ scenario text (link PD with K_P = `kp` N·m/rad, K_D = `kp` / 10, torque units).
fn srlfj_toml(name: &str, kp: f64, order: u32, kind: &str, compensator: &str) -> String {
    let kd = kp / 10.0;
    format!(
        "name = \"{name}\"\nrobot = \"srlfj.urdf\"\n\n[simulation]\ndt = 1e-4\nduration = 3.0\n\
         rotor_coupling = \"full\"\nrecord_every = 5\n\n{plant}\n[controller]\nkind = \"{kind}\"\nmodel = \"full\"\n\
         gain_units = \"torque\"\ngains = {{ joint = [{kp:?}, {kd:?}, 0.0] }}\n{compensator}\n\n[trajectory]\n\
         joint = {{ kind = \"polynomial\", order = {order}, target = 0.5, duration = 2.0 }}\n\n\
         [identification]\nbreakaway_rate = 0.05\nbreakaway_threshold_rad = 3e-3\n",
        plant = plant_block(&[("joint", "srlfj")]),
    )
}

/// Outcome of one conclusion over [`SRLFJ_KP_BAND`]: per gain, holds? (None: could not be
/// evaluated, e.g. no ramp) and the numbers.
type BandOutcome = Vec<(f64, Option<bool>, String)>;

/// The verdict of a conclusion evaluated over the gain band.
fn band_verdict(table: &str, conclusion: String, out: &BandOutcome) -> Verdict {
    let evidence = out
        .iter()
        .map(|(k, _, e)| format!("K_P = {k}: {e}"))
        .collect::<Vec<_>>()
        .join("; ");
    let held: Vec<f64> = out
        .iter()
        .filter(|(_, h, _)| *h == Some(true))
        .map(|(k, _, _)| *k)
        .collect();
    let failed: Vec<f64> = out
        .iter()
        .filter(|(_, h, _)| *h != Some(true))
        .map(|(k, _, _)| *k)
        .collect();
    let list = |v: &[f64]| {
        v.iter()
            .map(|k| format!("{k}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if failed.is_empty() {
        Verdict::from_bool(table, conclusion, true, evidence)
    } else if held.is_empty() {
        Verdict::from_bool(table, conclusion, false, evidence)
    } else {
        Verdict::not_reproducible(
            table,
            conclusion,
            format!(
                "the thesis documents no link feedback for ch.3; with the PD its protocol implies \
                 it holds at K_P = {} and not at K_P = {} N·m/rad",
                list(&held),
                list(&failed)
            ),
            evidence,
        )
    }
}

/// ch.3 Table 1: SRLFJ compensators (WE with computed b, mis-tuned ±20 %, steady-state LuGre)
/// and rigid vs composite, over the link-gain band [`SRLFJ_KP_BAND`]. As in the thesis, the
/// Work–Energy procedure runs once, on the 9th-order trajectory, and that one compensator
/// serves the 7th, 5th and 3rd-order ones.
fn srlfj_compensators(
    ctx: &Ctx,
    quick: bool,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let table = "ch.3 Table 1 (SRLFJ composite, θ_f = 0.5, t_f = 2 s)";
    let orders: &[u32] = if quick { &[9] } else { &[9, 7, 5, 3] };
    let mut we_vs_lugre: Vec<BandOutcome> = vec![vec![]; orders.len()];
    let mut b_vs_mistuned: Vec<BandOutcome> = vec![vec![]; orders.len()];
    let mut comp_vs_rigid: BandOutcome = vec![];
    let we_comp = |a: f64, b: f64| {
        format!(
            "compensator = {{ kind = \"work_energy\", a = {{ joint = {a:?} }}, b = {{ joint = {b:?} }} }}"
        )
    };
    let abs = |v: Option<f64>| v.map(f64::abs);
    for kp in SRLFJ_KP_BAND {
        // The Work–Energy procedure on the 9th-order trajectory.
        let cal = format!("srlfj_kp{kp}_we_calibration");
        let base = srlfj_toml(&cal, kp, 9, "composite", "");
        let sc = assemble(&cal, &base, SRLFJ, "srlfj.urdf")?;
        let spec = sc
            .spec
            .identification
            .clone()
            .unwrap_or_else(IdentificationSpec::default);
        let we = work_energy(&sc, &spec)?;
        let w = we.first();
        let (a, b, w_tau_f) = w.map_or((0.0, f64::NEG_INFINITY, 0.0), |w| (w.a, w.b, w.w_tau_f));
        let ramp = b.is_finite() && b < 0.0 && !w.is_some_and(|w| w.saturated);
        rows.push(Row {
            table: table.into(),
            case: format!("K_P = {kp} N·m/rad: Work–Energy procedure, order 9"),
            quantity: "a [N·m], W_τc / W_viscous / W_coulomb / W_τf [J], b [N·m/s]".into(),
            thesis: "1.2, 1.0377 / 0.6995 / 0.4975 / 0.1574, −0.9941".into(),
            ours: w.map_or("—".into(), |w| {
                format!(
                    "{:.3}, {:.4} / {:.4} / {:.4} / {:.4}, {}",
                    w.a,
                    w.w_tau_c,
                    w.w_viscous,
                    w.w_coulomb,
                    w.w_tau_f,
                    if ramp {
                        format!("{:.4}", w.b)
                    } else {
                        "no ramp".into()
                    }
                )
            }),
        });
        let no_ramp = format!("no ramp (W_τf = {w_tau_f:.4} J)");
        let mut rmse_we9 = None;
        let mut rigid_comp = we_comp(a, -a / 1e-6);
        for (oi, &order) in orders.iter().enumerate() {
            // (label, run-name suffix, compensator, thesis RMSE / SSE)
            let mut comps: Vec<(&str, &str, String, &str)> = vec![];
            if ramp {
                for (f, label, suffix, th) in [
                    (1.0, "WE", "WE", "2.55 / 0.428"),
                    (1.2, "WE ×1.2 b", "WE_b1_2", "4.16 / 14.6"),
                    (0.8, "WE ×0.8 b", "WE_b0_8", "4.25 / 8.43"),
                ] {
                    comps.push((label, suffix, we_comp(a, f * b), th));
                }
                rigid_comp = we_comp(a, b);
            } else {
                comps.push(("WE", "WE", we_comp(a, -a / 1e-6), "2.55 / 0.428"));
            }
            comps.push((
                "LuGre",
                "LuGre",
                "compensator = { kind = \"lugre_pd\", gains = { joint = [0.0, 0.0] } }".into(),
                "3.44 / 9.72",
            ));
            let mut sse = std::collections::BTreeMap::new();
            for (label, suffix, comp, th) in &comps {
                let name = format!("srlfj_kp{kp}_o{order}_{suffix}");
                let toml = srlfj_toml(&name, kp, order, "composite", comp);
                let (_, r) = ctx.run(&name, &toml, SRLFJ, "srlfj.urdf")?;
                let j = &r.summary.joints[0];
                sse.insert(*label, j.sse_pct);
                if order == 9 && *label == "WE" {
                    rmse_we9 = j.rmse_rad;
                }
                rows.push(Row {
                    table: table.into(),
                    case: format!("K_P = {kp}: order {order}, {label}"),
                    quantity: "RMSE ×1e-2 rad / SSE %".into(),
                    thesis: if order == 9 {
                        th.to_string()
                    } else {
                        "—".into()
                    },
                    ours: format!(
                        "{} / {}",
                        fmt_e(j.rmse_rad, 100.0, 2),
                        fmt_e(j.sse_pct, 1.0, 3)
                    ),
                });
            }
            we_vs_lugre[oi].push((
                kp,
                Some(matches!((abs(sse["WE"]), abs(sse["LuGre"])), (Some(a), Some(b)) if a < b)),
                format!(
                    "SSE WE {} %, LuGre {} %",
                    fmt_e(sse["WE"], 1.0, 2),
                    fmt_e(sse["LuGre"], 1.0, 2)
                ),
            ));
            b_vs_mistuned[oi].push(if ramp {
                let (s0, s1, s2) = (abs(sse["WE"]), abs(sse["WE ×1.2 b"]), abs(sse["WE ×0.8 b"]));
                (
                    kp,
                    Some(matches!((s0, s1, s2), (Some(a), Some(b), Some(c)) if a < b && a < c)),
                    format!(
                        "SSE b {} %, ×1.2 {} %, ×0.8 {} % (b = {b:.3})",
                        fmt_e(sse["WE"], 1.0, 2),
                        fmt_e(sse["WE ×1.2 b"], 1.0, 2),
                        fmt_e(sse["WE ×0.8 b"], 1.0, 2)
                    ),
                )
            } else {
                (kp, None, no_ramp.clone())
            });
        }
        let name = format!("srlfj_kp{kp}_o9_rigid_WE");
        let toml = srlfj_toml(&name, kp, 9, "rigid", &rigid_comp);
        let (_, r) = ctx.run(&name, &toml, SRLFJ, "srlfj.urdf")?;
        let j = &r.summary.joints[0];
        rows.push(Row {
            table: table.into(),
            case: format!("K_P = {kp}: order 9, rigid + WE"),
            quantity: "RMSE ×1e-2 rad / SSE %".into(),
            thesis: "4.10 / 5.2".into(),
            ours: format!(
                "{} / {}",
                fmt_e(j.rmse_rad, 100.0, 2),
                fmt_e(j.sse_pct, 1.0, 3)
            ),
        });
        comp_vs_rigid.push((
            kp,
            Some(
                matches!((rmse_we9, j.rmse_rad), (Some(a), Some(b)) if a < b)
                    || (rmse_we9.is_some() && !r.summary.stable),
            ),
            format!(
                "RMSE composite {}, rigid {} ×1e-2 rad",
                fmt_e(rmse_we9, 100.0, 2),
                fmt_e(j.rmse_rad, 100.0, 2)
            ),
        ));
    }
    for (oi, &order) in orders.iter().enumerate() {
        verdicts.push(band_verdict(
            table,
            format!("order {order}: WE SSE below LuGre SSE"),
            &we_vs_lugre[oi],
        ));
        verdicts.push(band_verdict(
            table,
            format!("order {order}: the energy-balance b beats the ±20 % mis-tuned slopes (SSE)"),
            &b_vs_mistuned[oi],
        ));
    }
    verdicts.push(band_verdict(
        table,
        "composite + WE beats rigid + WE (RMSE)".into(),
        &comp_vs_rigid,
    ));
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
         0.0015 rad encoders, 25 Hz velocity filter, amplifier limits 20 / 5 N·m, dynamic LuGre friction whose start stiction is 1.54 × \
         the fitted level on the SRLFJ and the TRLFJ shoulder (end: fitted; TRLFJ elbow: fitted map); compensators see the steady-state fit. \"unstable\" = the \
         simulation diverged.\n\n## Conclusions\n\n\
         | table | thesis conclusion | verdict here | our numbers |\n|---|---|---|---|\n",
    );
    let c = |t: &str| t.replace('|', "\\|");
    for v in &rep.verdicts {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            c(&v.table),
            c(&v.conclusion),
            match &v.status {
                Status::Holds => "holds".to_string(),
                Status::DoesNotHold => "**does not hold**".to_string(),
                st => format!("*{}*", st.text()),
            },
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
    // Thesis-vs-ours bars: one chart per (table, quantity), from the rows whose thesis and
    // our cells both start with a number (absolute values; "unstable" leaves a gap).
    let mut charts: Vec<figures::BarChart> = vec![];
    for r in &rep.rows {
        let th = figures::leading_number(&r.thesis).map(f64::abs);
        if th.is_none() {
            continue;
        }
        let ours = figures::leading_number(&r.ours).map(f64::abs);
        let title = format!("{}: {}", r.table, r.quantity);
        let idx = match charts.iter().position(|c| c.title == title) {
            Some(i) => i,
            None => {
                charts.push(figures::BarChart {
                    file: format!("bars_{}", charts.len() + 1),
                    title: title.clone(),
                    quantity: format!("{} (first figure, |·|)", r.quantity),
                    series: vec!["thesis".into(), "ours".into()],
                    groups: vec![],
                });
                charts.len() - 1
            }
        };
        charts[idx].groups.push((r.case.clone(), vec![th, ours]));
    }
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(|e| io(&fig_dir, &e))?;
    md.push_str("\n## Figures: thesis beside ours\n\n");
    for c in &charts {
        let name = format!("{}.png", c.file);
        figures::write_bars(&fig_dir.join(&name), c).map_err(|m| ReportError::Io {
            path: fig_dir.join(&name).display().to_string(),
            message: m,
        })?;
        let _ = writeln!(md, "{}\n\n![{}](figures/{name})\n", c.title, c.title);
    }
    for (title, file) in &rep.histories {
        let _ = writeln!(md, "{title}\n\n![{title}](figures/{file})\n");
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
    w.write_record(["table", "conclusion", "verdict", "evidence"])
        .map_err(|e| io(&p_v, &e))?;
    for v in &rep.verdicts {
        w.write_record([&v.table, &v.conclusion, &v.status.text(), &v.evidence])
            .map_err(|e| io(&p_v, &e))?;
    }
    w.flush().map_err(|e| io(&p_v, &e))?;
    let p_json = out.join("reproduce.json");
    report::write_json(&p_json, rep)?;
    Ok(vec![p_md, p_csv, p_v, p_json])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The start-stiction ratio measured on the SRLFJ carries over only to a drive with the
    /// same fitted map: the TRLFJ shoulder's fit equals the SRLFJ's, the elbow's does not.
    #[test]
    fn start_stiction_ratio_follows_the_measured_drive() {
        let f = |p| crate::friction::preset(p).expect("preset");
        let (s, sh, el) = (f("srlfj"), f("trlfj_shoulder"), f("trlfj_elbow"));
        let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * b.abs();
        // Printed fits: 1.57 / 1.5729 etc. (3 digits vs 4): the levels agree to 0.3 %; the
        // stiction is a difference of two printed numbers (1.57 − 0.792 vs 1.5729 − 0.7919,
        // ±0.0075 of rounding on 0.78): 0.4 % measured, 1 % allowed.
        assert!(close(sh.positive.coulomb, s.positive.coulomb, 3e-3));
        assert!(close(sh.positive.stiction, s.positive.stiction, 1e-2));
        assert!(close(sh.negative.coulomb, s.negative.coulomb, 3e-3));
        assert!(!close(el.positive.coulomb, s.positive.coulomb, 0.3));
        assert_eq!(start_stiction_ratio("srlfj"), START_STICTION_RATIO);
        assert_eq!(start_stiction_ratio("trlfj_shoulder"), START_STICTION_RATIO);
        // The old choice gave the elbow the SRLFJ's ratio too.
        assert_eq!(start_stiction_ratio("trlfj_elbow"), 1.0);
        let block = plant_block(&[("shoulder", "trlfj_shoulder"), ("elbow", "trlfj_elbow")]);
        assert!(block.contains("[plant.true_friction.shoulder]"));
        assert!(!block.contains("[plant.true_friction.elbow]"));
    }
}
