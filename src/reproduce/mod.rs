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

/// The TRLFJ's joints (the start perturbation of its sensitivity runs).
const TRLFJ_JOINTS: [&str; 2] = ["shoulder", "elbow"];
/// The SRLFJ's joint.
const SRLFJ_JOINTS: [&str; 1] = ["joint"];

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
    /// Set when a figure of ours is more than [`FLAG_RATIO`]× off the thesis' (either way):
    /// the ratio and why.
    pub flag: Option<String>,
}

/// Side-by-side rows whose figures differ from the thesis' by more than this factor are
/// flagged with their explanation.
pub const FLAG_RATIO: f64 = 3.0;

/// What our simulation says of a thesis conclusion.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", content = "reason", rename_all = "snake_case")]
pub enum Status {
    /// The conclusion holds.
    Holds,
    /// The conclusion does not hold.
    DoesNotHold,
    /// The difference that would decide it is not larger than its run-to-run sensitivity
    /// (the change of the compared numbers when the start is perturbed by
    /// [`START_PERTURBATION_RAD`]): neither "holds" nor "does not hold" can be told apart from
    /// noise.
    WithinNoise,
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
    /// Short label: "holds", "does not hold", "within noise", "not reproducible".
    pub fn label(&self) -> &'static str {
        match self {
            Status::Holds => "holds",
            Status::DoesNotHold => "does not hold",
            Status::WithinNoise => "within noise",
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
    /// A verdict from the outcome of its comparisons.
    fn from_outcome(table: &str, conclusion: String, o: Outcome, evidence: String) -> Verdict {
        Verdict {
            table: table.into(),
            conclusion,
            status: o.status(),
            evidence,
        }
    }
    /// Whether the conclusion holds.
    pub fn holds(&self) -> bool {
        self.status == Status::Holds
    }
}

/// Start perturbation of the sensitivity runs, rad: every compared run is repeated with each
/// link (and its motor) starting this far from rest at 0, and the change of a compared number
/// is its run-to-run sensitivity.
pub const START_PERTURBATION_RAD: f64 = 1e-7;

/// A compared number with its run-to-run sensitivity: `value` from the nominal run (None:
/// unstable), `noise` = |value − value of the perturbed run| (infinite when only one of the
/// two runs diverged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// The nominal value (None: the run diverged).
    pub value: Option<f64>,
    /// Its run-to-run sensitivity, same unit, ≥ 0.
    pub noise: f64,
}

impl Measured {
    /// From the nominal and the perturbed run's values.
    pub fn new(nominal: Option<f64>, perturbed: Option<f64>) -> Measured {
        let noise = match (nominal, perturbed) {
            (Some(a), Some(b)) => (a - b).abs(),
            (None, None) => 0.0,
            _ => f64::INFINITY,
        };
        Measured {
            value: nominal,
            noise,
        }
    }
    /// An exact number (an analysis, not a run): no noise.
    pub fn exact(v: f64) -> Measured {
        Measured {
            value: Some(v),
            noise: 0.0,
        }
    }
    /// `f` of the nominal and of the perturbed run.
    fn of(r: &(RunResult, RunResult), f: impl Fn(&RunResult) -> Option<f64>) -> Measured {
        Measured::new(f(&r.0), f(&r.1))
    }
    /// `k × self`.
    pub fn scale(self, k: f64) -> Measured {
        Measured {
            value: self.value.map(|v| v * k),
            noise: self.noise * k.abs(),
        }
    }
    /// The sum of two measured numbers (noises add).
    pub fn plus(self, o: Measured) -> Measured {
        Measured {
            value: self.value.zip(o.value).map(|(a, b)| a + b),
            noise: self.noise + o.noise,
        }
    }
    /// |value|.
    pub fn abs(self) -> Measured {
        Measured {
            value: self.value.map(f64::abs),
            ..self
        }
    }
    /// "v ± n" with `digits` decimals after scaling by `scale` ("unstable" for None).
    pub fn fmt(&self, scale: f64, digits: usize) -> String {
        match self.value {
            Some(v) => format!(
                "{:.*} ± {:.*}",
                digits,
                v * scale,
                digits,
                self.noise * scale.abs()
            ),
            None => "unstable".into(),
        }
    }
}

/// The outcome of one comparison of measured numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// It holds by more than the margin.
    Holds,
    /// It fails by more than the margin (or the run that must be better diverged).
    Fails,
    /// The difference is not larger than the margin (the sum of the run-to-run
    /// sensitivities of the numbers compared).
    WithinNoise,
}

impl Outcome {
    /// `a < b`, decided with the margin `a.noise + b.noise`: an unstable `a` fails, an unstable
    /// `b` against a stable `a` holds.
    pub fn less(a: Measured, b: Measured) -> Outcome {
        match (a.value, b.value) {
            (None, _) => Outcome::Fails,
            (Some(_), None) => Outcome::Holds,
            (Some(x), Some(y)) => {
                let margin = a.noise + b.noise;
                if (y - x).abs() <= margin {
                    Outcome::WithinNoise
                } else if x < y {
                    Outcome::Holds
                } else {
                    Outcome::Fails
                }
            }
        }
    }
    /// `a < threshold` (an exact number), margin `a.noise`.
    pub fn below(a: Measured, threshold: f64) -> Outcome {
        Outcome::less(a, Measured::exact(threshold))
    }
    /// All of several comparisons: fails if any fails by more than its margin, else within
    /// noise if any is, else holds.
    pub fn all(outcomes: impl IntoIterator<Item = Outcome>) -> Outcome {
        let mut noise = false;
        for o in outcomes {
            match o {
                Outcome::Fails => return Outcome::Fails,
                Outcome::WithinNoise => noise = true,
                Outcome::Holds => {}
            }
        }
        if noise {
            Outcome::WithinNoise
        } else {
            Outcome::Holds
        }
    }
    /// The verdict status.
    pub fn status(self) -> Status {
        match self {
            Outcome::Holds => Status::Holds,
            Outcome::Fails => Status::DoesNotHold,
            Outcome::WithinNoise => Status::WithinNoise,
        }
    }
}

/// What was run: the report's first lines.
#[derive(Debug, Clone, Serialize)]
pub struct Header {
    /// "quick" (`--quick`: the CI subset) or "full".
    pub run_kind: String,
    /// flexarm's version (Cargo package version).
    pub version: String,
    /// When the run started, UTC, ISO 8601 (`2026-12-22T02:34:48Z`).
    pub date_utc: String,
    /// The command line of the process that ran it.
    pub command: String,
    /// Start perturbation of the sensitivity runs, rad ([`START_PERTURBATION_RAD`]).
    pub start_perturbation_rad: f64,
}

impl Header {
    /// The header of a run started now by this process.
    pub fn now(quick: bool) -> Header {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Header {
            run_kind: if quick { "quick" } else { "full" }.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            date_utc: utc_iso8601(secs),
            command: std::env::args()
                .map(|a| shell_quote(&a))
                .collect::<Vec<_>>()
                .join(" "),
            start_perturbation_rad: START_PERTURBATION_RAD,
        }
    }
}

/// An argument as a POSIX shell would need it written (single-quoted when it holds anything
/// but letters, digits and `-_./=:,+@%`).
fn shell_quote(a: &str) -> String {
    if !a.is_empty()
        && a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', "'\\''"))
    }
}

/// Seconds since 1970-01-01T00:00:00Z as `YYYY-MM-DDThh:mm:ssZ` (proleptic Gregorian
/// calendar; days to civil date by Hinnant's `civil_from_days`).
pub fn utc_iso8601(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Everything `reproduce` produced.
#[derive(Debug, Clone, Serialize)]
pub struct Reproduction {
    /// What was run.
    pub header: Header,
    /// Side-by-side rows.
    pub rows: Vec<Row>,
    /// Verdicts.
    pub verdicts: Vec<Verdict>,
    /// Overlaid time histories of the headline cases written under `figures/`: (title,
    /// file name).
    pub histories: Vec<(String, String)>,
    /// Every file the reproduction wrote (run folders, figures, tables), in the order
    /// written: what the command's output folder records as its own.
    #[serde(skip)]
    pub files: Vec<PathBuf>,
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
        /// The files written before it stopped (the finished runs, figures and the partial
        /// tables).
        files: Vec<PathBuf>,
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
    bar: crate::progress::Task,
    /// Set by the caller (Ctrl-C) to stop before the next run.
    cancel: Option<Arc<AtomicBool>>,
    /// Overlaid histories written so far (title, file under `figures/`).
    histories: std::cell::RefCell<Vec<(String, String)>>,
    /// Files written so far.
    files: std::cell::RefCell<Vec<PathBuf>>,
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
                files: Vec::new(),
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
        self.files
            .borrow_mut()
            .extend([dir.join(urdf_name), dir.join("scenario.toml")]);
        self.bar.set_message(name);
        let r = runner::run(&sc, RunOptions::default())?;
        let written = report::write_all(&dir, &r)?;
        self.files.borrow_mut().extend(written);
        self.bar.inc(1);
        Ok((sc, r))
    }
}

impl Ctx {
    /// [`Ctx::run`], then the same scenario with every joint of `joints` starting
    /// [`START_PERTURBATION_RAD`] off (link and motor; not written to disk): the pair from
    /// which [`Measured`] takes each compared number's run-to-run sensitivity.
    fn run_measured(
        &self,
        name: &str,
        toml: &str,
        urdf_text: &str,
        urdf_name: &str,
        joints: &[&str],
    ) -> Result<(Scenario, (RunResult, RunResult)), ReproduceError> {
        let (sc, r) = self.run(name, toml, urdf_text, urdf_name)?;
        let pname = format!("{name} (start +{START_PERTURBATION_RAD:e} rad)");
        if self
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
        {
            return Err(ReproduceError::Interrupted {
                before: pname,
                done: self.bar.position(),
                verdicts: 0,
                files: Vec::new(),
            });
        }
        let q = joints
            .iter()
            .map(|j| format!("{j} = {START_PERTURBATION_RAD:e}"))
            .collect::<Vec<_>>()
            .join(", ");
        let perturbed = format!("{toml}\n[initial]\nq_link = {{ {q} }}\n");
        let psc = assemble(name, &perturbed, urdf_text, urdf_name)?;
        self.bar.set_message(&pname);
        let rp = runner::run(&psc, RunOptions::default())?;
        self.bar.inc(1);
        Ok((sc, (r, rp)))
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
        self.files.borrow_mut().push(dir.join(&name));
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
    // Runs are counted, not known in advance (total 0: the observer shows a spinner).
    let bar = crate::progress::task(progress, 0, "reproduce");
    let header = Header::now(quick);
    let ctx = Ctx {
        out: out.to_path_buf(),
        bar,
        cancel,
        histories: Default::default(),
        files: Default::default(),
    };
    let mut rows = vec![];
    let mut verdicts = vec![];
    let res = (|| {
        gain_units_analysis(&mut rows, &mut verdicts)?;
        motor_loop_evidence(&ctx, quick, &mut rows)?;
        trlfj_composite_vs_rigid(&ctx, quick, &mut rows, &mut verdicts)?;
        rotor_coupling_claim(&ctx, &mut rows, &mut verdicts)?;
        trlfj_swarm(&ctx, quick, &mut rows, &mut verdicts)?;
        let realistic = srlfj_compensators(&ctx, quick, &mut rows, &mut verdicts)?;
        ch3_simulation_conditions(&ctx, quick, &realistic, &mut rows, &mut verdicts)
    })();
    ctx.bar.finish_and_clear();
    flag_rows(&mut rows);
    let mut rep = Reproduction {
        header,
        rows,
        verdicts,
        histories: ctx.histories.take(),
        files: ctx.files.take(),
    };
    match res {
        Ok(()) => {
            let tables = write_tables(out, &rep)?;
            rep.files.extend(tables);
            Ok(rep)
        }
        Err(ReproduceError::Interrupted { before, done, .. }) => {
            // Partial output: the finished experiments' rows and verdicts.
            let tables = write_tables(out, &rep)?;
            rep.files.extend(tables);
            Err(ReproduceError::Interrupted {
                before,
                done,
                verdicts: rep.verdicts.len(),
                files: rep.files,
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
                flag: None,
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
///
/// `quick` runs the two cases the verdict on the choice rests on (filtered difference at 25 and
/// 50 Hz).
fn motor_loop_evidence(ctx: &Ctx, quick: bool, rows: &mut Vec<Row>) -> Result<(), ReproduceError> {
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
            if quick && (key != VELOCITY_ESTIMATE.0 || !(hz == 25.0 || hz == 50.0)) {
                continue;
            }
            let name = format!("plant_velocity_{stem}_{hz}");
            let plant = plant_block_with(&joints, (key, hz));
            let controller = trlfj_controller("composite", THESIS_GAINS);
            let toml = trlfj_toml_on(&name, 1.0, 1.0, 2.0, &controller, &plant);
            let (_, r) = ctx.run(&name, &toml, TRLFJ, "trlfj.urdf")?;
            let (peak, p95, chatter) = torque_stats(&r, 0);
            rows.push(Row {
                flag: None,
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
            let (sc, r) = ctx.run_measured(&name, &toml, TRLFJ, "trlfj.urdf", &TRLFJ_JOINTS)?;
            res.push(r);
            rigid_sc = Some(sc);
        }
        let (cm, rm) = (&res[0], &res[1]);
        let (c, r) = (&cm.0, &rm.0);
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
        let mn = |x: &(RunResult, RunResult), j: usize| Measured::of(x, |r| max_norm(r, j));
        let ms = [mn(cm, 0), mn(rm, 0), mn(cm, 1), mn(rm, 1)];
        let ours = ms.map(|m| m.value);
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
                flag: None,
                table: table.into(),
                case: case.clone(),
                quantity: label.to_string(),
                thesis: thesis[k].into(),
                ours: fmt_e(ours[k], 1.0, 3),
            });
        }
        let beats = Outcome::all([Outcome::less(ms[0], ms[1]), Outcome::less(ms[2], ms[3])]);
        verdicts.push(Verdict::from_outcome(
            table,
            format!("composite beats rigid at {case} (both joints)"),
            beats,
            format!(
                "max norm. error composite {} / {} %, rigid {} / {} %",
                ms[0].fmt(1.0, 3),
                ms[2].fmt(1.0, 3),
                ms[1].fmt(1.0, 3),
                ms[3].fmt(1.0, 3)
            ),
        ));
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
        let follows = Outcome::all([
            Outcome::less(Measured::exact(bound[0]), ms[1]),
            Outcome::below(ms[0], bound[0]),
        ]);
        verdicts.push(Verdict::from_outcome(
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
                ms[1].fmt(1.0, 3),
                ms[3].fmt(1.0, 3),
                ms[0].fmt(1.0, 3),
                ms[2].fmt(1.0, 3)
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
                let r = ctx
                    .run_measured(&name, &toml, TRLFJ, "trlfj.urdf", &TRLFJ_JOINTS)?
                    .1;
                let e = [
                    Measured::of(&r, |r| r.summary.joints[0].max_abs_err_rad),
                    Measured::of(&r, |r| r.summary.joints[1].max_abs_err_rad),
                ];
                rows.push(Row {
                    flag: None,
                    table: table.into(),
                    case: format!("{case}internal model {label}"),
                    quantity: "max err s/e [rad]".into(),
                    thesis: thesis.into(),
                    ours: format!(
                        "{} / {}",
                        fmt_e(e[0].value, 1.0, digits),
                        fmt_e(e[1].value, 1.0, digits)
                    ),
                });
                errs.push(e[0].plus(e[1]));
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
    verdicts.push(Verdict::from_outcome(
        table,
        "with direct-drive rotors, the full-coupling composite controller is more accurate than the reduced one".into(),
        Outcome::less(errs_dd[0], errs_dd[1]),
        format!(
            "sum of max link errors: full {} rad, reduced {} rad",
            errs_dd[0].fmt(1.0, 7),
            errs_dd[1].fmt(1.0, 7)
        ),
    ));
    verdicts.push(Verdict::from_outcome(
        table,
        "a composite controller built on the full rotor-coupling model is more accurate than one on the reduced model".into(),
        Outcome::less(errs[0], errs[1]),
        format!(
            "sum of max link errors: full {} rad, reduced {} rad (gear ratios 80 / 100: the J/N coupling is small)",
            errs[0].fmt(1.0, 5),
            errs[1].fmt(1.0, 5)
        ),
    ));
    Ok(())
}

fn tip_mm(r: &RunResult) -> Option<f64> {
    r.summary.tip.as_ref().map(|t| t.max_err_m * 1e3)
}

/// ch.4 Tables 2–5: swarm + LuGre-PD on the TRLFJ. Table 2's conclusion is about every
/// amplitude, so all three run also in `quick`; Tables 4 and 5 only in a full run.
fn trlfj_swarm(
    ctx: &Ctx,
    quick: bool,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let swarm = |name: &str,
                 q: f64,
                 tf: f64,
                 gains: [[f64; 3]; 2]|
     -> Result<(RunResult, RunResult), ReproduceError> {
        let toml = trlfj_toml(name, q, q, tf, &trlfj_controller("swarm", gains));
        Ok(ctx
            .run_measured(name, &toml, TRLFJ, "trlfj.urdf", &TRLFJ_JOINTS)?
            .1)
    };
    let tip = |x: &(RunResult, RunResult)| Measured::of(x, tip_mm);
    // Table 2: amplitudes.
    let t2 = "ch.4 Table 2 (TRLFJ swarm, t_f = 4 s)";
    let amps: &[(f64, &str, &str, &str)] = &[
        (0.5, "0.0034 / 0.0070", "0.68 / 1.4", "0.34 mm"),
        (1.5, "0.0058 / 0.015", "0.39 / 1.02", "2.0 mm"),
        (2.5, "0.015 / 0.019", "0.60 / 0.77", "(unreadable)"),
    ];
    let mut per_amp = vec![];
    let mut evidence = vec![];
    for (q, err, norm, tipth) in amps {
        let rr = swarm(&format!("trlfj_swarm_{q}"), *q, 4.0, THESIS_GAINS)?;
        let r = &rr.0;
        let j = &r.summary.joints;
        let norms: Vec<Measured> = (0..2)
            .map(|k| Measured::of(&rr, |r| r.summary.joints[k].max_norm_err_pct))
            .collect();
        per_amp.push(Outcome::all(norms.iter().map(|m| Outcome::below(*m, 1.5))));
        evidence.push(format!(
            "q_f = {q}: {} / {} %",
            norms[0].fmt(1.0, 3),
            norms[1].fmt(1.0, 3)
        ));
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
                tipth.to_string(),
                format!("{} mm", fmt_e(tip_mm(r), 1.0, 2)),
            ),
        ] {
            rows.push(Row {
                flag: None,
                table: t2.into(),
                case: format!("q_f = {q}"),
                quantity: quantity.into(),
                thesis,
                ours,
            });
        }
    }
    verdicts.push(Verdict::from_outcome(
        t2,
        "swarm tracks every amplitude (q_f = 0.5, 1.5, 2.5 rad) stably within 1.5 % normalized error"
            .into(),
        Outcome::all(per_amp),
        format!(
            "max normalized error s/e: {}",
            evidence.join("; ")
        ),
    ));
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
        .run_measured(
            "trlfj_rigid_tf4_1.0",
            &toml,
            TRLFJ,
            "trlfj.urdf",
            &TRLFJ_JOINTS,
        )?
        .1;
    for (label, th, r) in [
        ("swarm", "0.0065 / 0.0063 rad, 3.6 mm", &s1.0),
        ("rigid", "0.035 / 0.020 rad, 17 mm", &r1.0),
    ] {
        rows.push(Row {
            flag: None,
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
                ("swarm".to_string(), &s1.0.series.t[..], tip_err_mm(&s1.0)),
                ("rigid".to_string(), &r1.0.series.t[..], tip_err_mm(&r1.0)),
            ],
        )],
    )?;
    let (ts, tr) = (tip(&s1), tip(&r1));
    verdicts.push(Verdict::from_outcome(
        t3,
        "swarm max tip error ≥ 3× smaller than rigid".into(),
        Outcome::less(ts.scale(3.0), tr),
        format!("swarm {} mm, rigid {} mm", ts.fmt(1.0, 3), tr.fmt(1.0, 3)),
    ));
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
        let rr = swarm(&format!("trlfj_swarm_1.5_tf{tf}"), 1.5, tf, THESIS_GAINS)?;
        sh.push(Measured::of(&rr, |r| r.summary.joints[0].max_abs_err_rad));
        let r = &rr.0;
        rows.push(Row {
            flag: None,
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
    verdicts.push(Verdict::from_outcome(
        t4,
        "the shoulder error grows with speed (t_f = 4 → 3 → 2.5 s)".into(),
        Outcome::all(sh.windows(2).map(|w| Outcome::less(w[0], w[1]))),
        format!(
            "shoulder max error {} rad",
            sh.iter()
                .map(|v| v.fmt(1.0, 5))
                .collect::<Vec<_>>()
                .join(" → ")
        ),
    ));
    // Table 5: ±20 % initial gains.
    let t5 = "ch.4 Table 5 (TRLFJ swarm, q_f = 1.5, t_f = 4 s)";
    let mut tips = vec![];
    for f in [0.8, 1.0, 1.2] {
        let g = THESIS_GAINS.map(|row| row.map(|k| k * f));
        let rr = swarm(&format!("trlfj_swarm_1.5_gains{f}"), 1.5, 4.0, g)?;
        tips.push(tip(&rr));
        rows.push(Row {
            flag: None,
            table: t5.into(),
            case: format!("initial gains ×{f}"),
            quantity: "max tip error".into(),
            thesis: "1.8–2.3 mm over ±20 %".into(),
            ours: format!("{} mm", fmt_e(tip_mm(&rr.0), 1.0, 2)),
        });
    }
    // Spread (max − min) / nominal, its noise the sum of the extremes' noises over the nominal.
    let spread = match (tips[0].value, tips[1].value, tips[2].value) {
        (Some(a), Some(n), Some(b)) => {
            let (lo, hi) = (a.min(n).min(b), a.max(n).max(b));
            let noise: f64 = tips.iter().map(|m| m.noise).sum::<f64>() / n;
            Measured {
                value: Some((hi - lo) / n),
                noise,
            }
        }
        _ => Measured {
            value: None,
            noise: 0.0,
        },
    };
    verdicts.push(Verdict::from_outcome(
        t5,
        "±20 % initial gains change the max tip error by less than ±25 %".into(),
        Outcome::below(spread, 0.5),
        format!(
            "max tip errors {} mm for ×0.8 / ×1 / ×1.2 (spread {} % of nominal)",
            tips.iter()
                .map(|v| v.fmt(1.0, 3))
                .collect::<Vec<_>>()
                .join(" / "),
            spread.fmt(100.0, 1)
        ),
    ));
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

/// SRLFJ scenario text (link PD with K_P = `kp` N·m/rad, K_D = `kp` / 10, torque units) on
/// the plant `plant` (a `[plant]` block).
fn srlfj_toml_on(
    name: &str,
    kp: f64,
    order: u32,
    kind: &str,
    compensator: &str,
    plant: &str,
) -> String {
    let kd = kp / 10.0;
    format!(
        "name = \"{name}\"\nrobot = \"srlfj.urdf\"\n\n[simulation]\ndt = 1e-4\nduration = 3.0\n\
         rotor_coupling = \"full\"\nrecord_every = 5\n\n{plant}\n[controller]\nkind = \"{kind}\"\nmodel = \"full\"\n\
         gain_units = \"torque\"\ngains = {{ joint = [{kp:?}, {kd:?}, 0.0] }}\n{compensator}\n\n[trajectory]\n\
         joint = {{ kind = \"polynomial\", order = {order}, target = 0.5, duration = 2.0 }}\n\n\
         [identification]\nbreakaway_rate = 0.05\nbreakaway_threshold_rad = 3e-3\n",
    )
}

/// Outcome of one conclusion over [`SRLFJ_KP_BAND`]: per gain, the outcome (None: could not
/// be evaluated, e.g. no ramp) and the numbers.
pub type BandOutcome = Vec<(f64, Option<Outcome>, String)>;

/// The verdict of a conclusion evaluated over the gain band: holds (does not hold) when it
/// holds (fails) by more than the noise at every gain; not reproducible when it holds at some
/// gains and fails at others; within noise when the gains it is not decided at are within
/// noise.
pub fn band_verdict(table: &str, conclusion: String, out: &BandOutcome) -> Verdict {
    let evidence = out
        .iter()
        .map(|(k, _, e)| format!("K_P = {k}: {e}"))
        .collect::<Vec<_>>()
        .join("; ");
    let pick = |f: &dyn Fn(&Option<Outcome>) -> bool| -> Vec<f64> {
        out.iter()
            .filter(|(_, o, _)| f(o))
            .map(|(k, _, _)| *k)
            .collect()
    };
    let held = pick(&|o| *o == Some(Outcome::Holds));
    let failed = pick(&|o| matches!(o, Some(Outcome::Fails) | None));
    let noise = pick(&|o| *o == Some(Outcome::WithinNoise));
    let list = |v: &[f64]| {
        v.iter()
            .map(|k| format!("{k}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let status = if failed.is_empty() && noise.is_empty() {
        Status::Holds
    } else if held.is_empty() && noise.is_empty() {
        Status::DoesNotHold
    } else if !held.is_empty() && !failed.is_empty() {
        Status::NotReproducible(format!(
            "the thesis documents no link feedback for ch.3; with the PD its protocol implies \
             it holds at K_P = {} and not at K_P = {} N·m/rad{}",
            list(&held),
            list(&failed),
            if noise.is_empty() {
                String::new()
            } else {
                format!(" (within noise at K_P = {})", list(&noise))
            }
        ))
    } else {
        Status::WithinNoise
    };
    Verdict {
        table: table.into(),
        conclusion,
        status,
        evidence,
    }
}

/// What one plant gives for the ch.3 Table 1 protocol at one link gain (see
/// [`ch3_protocol`]).
struct Ch3Outcomes {
    /// WE SSE below LuGre SSE, per order.
    we_vs_lugre: Vec<(Option<Outcome>, String)>,
    /// The energy-balance b beats ±20 %, per order (None: no ramp).
    b_vs_mistuned: Vec<(Option<Outcome>, String)>,
    /// Composite + WE beats rigid + WE (RMSE, order 9).
    comp_vs_rigid: (Option<Outcome>, String),
    /// Order-9 |SSE| % and RMSE rad of WE and of LuGre: the "near-perfect" figures.
    order9: [(Measured, Measured); 2],
}

/// ch.3 Table 1's protocol at link gain `kp` on the plant `plant` (a `[plant]` block): the
/// Work–Energy procedure on the 9th-order trajectory, then the composite controller with WE
/// (computed b, ×1.2, ×0.8) and with the steady-state LuGre map for each of `orders`, and
/// the rigid controller with WE at order 9; every run with its start-perturbed twin. Rows
/// are written when `table` is given.
fn ch3_protocol(
    ctx: &Ctx,
    prefix: &str,
    kp: f64,
    orders: &[u32],
    plant: &str,
    mut rows: Option<(&str, &mut Vec<Row>)>,
) -> Result<Ch3Outcomes, ReproduceError> {
    let we_comp = |a: f64, b: f64| {
        format!(
            "compensator = {{ kind = \"work_energy\", a = {{ joint = {a:?} }}, b = {{ joint = {b:?} }} }}"
        )
    };
    // The Work–Energy procedure on the 9th-order trajectory.
    let cal = format!("{prefix}_we_calibration");
    let base = srlfj_toml_on(&cal, kp, 9, "composite", "", plant);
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
    if let Some((table, rows)) = rows.as_mut() {
        rows.push(Row {
            flag: None,
            table: table.to_string(),
            case: format!("K_P = {kp} N·m/rad: Work–Energy procedure, order 9"),
            quantity: "a [N·m], W_τc / W_viscous / W_coulomb / W_τf [J], b [N·m/s]".into(),
            thesis: if table.starts_with("ch.3 in simulation") {
                "— (hardware: 1.2, 1.0377 / 0.6995 / 0.4975 / 0.1574, −0.9941)".into()
            } else {
                "1.2, 1.0377 / 0.6995 / 0.4975 / 0.1574, −0.9941".into()
            },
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
    }
    let no_ramp = format!("no ramp (W_τf = {w_tau_f:.4} J)");
    let mut rmse_we9 = Measured::new(None, None);
    let mut order9 = [(Measured::new(None, None), Measured::new(None, None)); 2];
    let mut rigid_comp = we_comp(a, -a / 1e-6);
    let mut out = Ch3Outcomes {
        we_vs_lugre: vec![],
        b_vs_mistuned: vec![],
        comp_vs_rigid: (None, String::new()),
        order9,
    };
    for &order in orders {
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
            let name = format!("{prefix}_o{order}_{suffix}");
            let toml = srlfj_toml_on(&name, kp, order, "composite", comp, plant);
            let (_, rr) = ctx.run_measured(&name, &toml, SRLFJ, "srlfj.urdf", &SRLFJ_JOINTS)?;
            let s_m = Measured::of(&rr, |r| r.summary.joints[0].sse_pct);
            let r_m = Measured::of(&rr, |r| r.summary.joints[0].rmse_rad);
            sse.insert(*label, s_m.abs());
            if order == 9 && *label == "WE" {
                rmse_we9 = r_m;
                order9[0] = (s_m.abs(), r_m);
            }
            if order == 9 && *label == "LuGre" {
                order9[1] = (s_m.abs(), r_m);
            }
            if let Some((table, rows)) = rows.as_mut() {
                rows.push(Row {
                    flag: None,
                    table: table.to_string(),
                    case: format!("K_P = {kp}: order {order}, {label}"),
                    quantity: "RMSE ×1e-2 rad / SSE %".into(),
                    thesis: if order != 9 {
                        "—".into()
                    } else if table.starts_with("ch.3 in simulation") {
                        // The thesis' figure is a hardware one: shown, not compared.
                        format!("— (hardware: {th})")
                    } else {
                        th.to_string()
                    },
                    ours: format!(
                        "{} / {}",
                        r_m.fmt(100.0, 2),
                        Measured::of(&rr, |r| r.summary.joints[0].sse_pct).fmt(1.0, 3)
                    ),
                });
            }
        }
        out.we_vs_lugre.push((
            Some(Outcome::less(sse["WE"], sse["LuGre"])),
            format!(
                "|SSE| WE {} %, LuGre {} %",
                sse["WE"].fmt(1.0, 3),
                sse["LuGre"].fmt(1.0, 3)
            ),
        ));
        out.b_vs_mistuned.push(if ramp {
            let (s0, s1, s2) = (sse["WE"], sse["WE ×1.2 b"], sse["WE ×0.8 b"]);
            (
                Some(Outcome::all([Outcome::less(s0, s1), Outcome::less(s0, s2)])),
                format!(
                    "|SSE| b {} %, ×1.2 {} %, ×0.8 {} % (b = {b:.3})",
                    s0.fmt(1.0, 3),
                    s1.fmt(1.0, 3),
                    s2.fmt(1.0, 3)
                ),
            )
        } else {
            (None, no_ramp.clone())
        });
    }
    out.order9 = order9;
    let name = format!("{prefix}_o9_rigid_WE");
    let toml = srlfj_toml_on(&name, kp, 9, "rigid", &rigid_comp, plant);
    let (_, rr) = ctx.run_measured(&name, &toml, SRLFJ, "srlfj.urdf", &SRLFJ_JOINTS)?;
    let rigid = Measured::of(&rr, |r| r.summary.joints[0].rmse_rad);
    if let Some((table, rows)) = rows.as_mut() {
        rows.push(Row {
            flag: None,
            table: table.to_string(),
            case: format!("K_P = {kp}: order 9, rigid + WE"),
            quantity: "RMSE ×1e-2 rad / SSE %".into(),
            thesis: "4.10 / 5.2".into(),
            ours: format!(
                "{} / {}",
                rigid.fmt(100.0, 2),
                Measured::of(&rr, |r| r.summary.joints[0].sse_pct).fmt(1.0, 3)
            ),
        });
    }
    let rigid_eff = if rr.0.summary.stable {
        rigid
    } else {
        Measured::new(None, None)
    };
    out.comp_vs_rigid = (
        Some(Outcome::less(rmse_we9, rigid_eff)),
        format!(
            "RMSE composite {}, rigid {} ×1e-2 rad",
            rmse_we9.fmt(100.0, 3),
            rigid.fmt(100.0, 3)
        ),
    );
    Ok(out)
}

/// The ch.3 Table 1 conclusions (title, per-gain outcome picker).
type Ch3Conclusion = (
    String,
    Box<dyn Fn(&Ch3Outcomes) -> (Option<Outcome>, String)>,
);

/// The ch.3 Table 1 conclusions for `orders`.
fn ch3_conclusions(orders: &[u32]) -> Vec<Ch3Conclusion> {
    let mut c: Vec<Ch3Conclusion> = vec![];
    for (oi, &order) in orders.iter().enumerate() {
        c.push((
            format!("order {order}: WE SSE below LuGre SSE"),
            Box::new(move |o: &Ch3Outcomes| o.we_vs_lugre[oi].clone()),
        ));
        c.push((
            format!("order {order}: the energy-balance b beats the ±20 % mis-tuned slopes (SSE)"),
            Box::new(move |o: &Ch3Outcomes| o.b_vs_mistuned[oi].clone()),
        ));
    }
    c.push((
        "composite + WE beats rigid + WE (RMSE)".into(),
        Box::new(|o: &Ch3Outcomes| o.comp_vs_rigid.clone()),
    ));
    c
}

/// ch.3 Table 1: SRLFJ compensators (WE with computed b, mis-tuned ±20 %, steady-state LuGre)
/// and rigid vs composite, over the link-gain band [`SRLFJ_KP_BAND`], on the realistic plant.
/// As in the thesis, the Work–Energy procedure runs once, on the 9th-order trajectory, and that
/// one compensator serves the 7th, 5th and 3rd-order ones.
fn srlfj_compensators(
    ctx: &Ctx,
    quick: bool,
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<Vec<Verdict>, ReproduceError> {
    let table = "ch.3 Table 1 (SRLFJ composite, θ_f = 0.5, t_f = 2 s)";
    let orders: &[u32] = if quick { &[9] } else { &[9, 7, 5, 3] };
    let plant = plant_block(&[("joint", "srlfj")]);
    let mut per_kp = vec![];
    for kp in SRLFJ_KP_BAND {
        let prefix = format!("srlfj_kp{kp}");
        per_kp.push((
            kp,
            ch3_protocol(ctx, &prefix, kp, orders, &plant, Some((table, &mut *rows)))?,
        ));
    }
    let mut out = vec![];
    for (title, pick) in ch3_conclusions(orders) {
        let band: BandOutcome = per_kp
            .iter()
            .map(|(kp, o)| {
                let (x, e) = pick(o);
                (*kp, x, e)
            })
            .collect();
        out.push(band_verdict(table, title, &band));
    }
    verdicts.extend(out.iter().cloned());
    Ok(out)
}

/// "Near-perfect" (the thesis on its ch.3 simulations, Figure 10: "the tracking error was
/// almost zero for both cases"): RMSE and |SSE| at most a tenth of the best hardware result
/// of ch.3 Table 1 (WE: 2.55e-2 rad, 0.428 %) — next to the hardware curves that set the
/// figure's scale, a tenth of the smallest is what reads as "almost zero".
pub const NEAR_PERFECT: (f64, f64) = (0.1 * 2.55e-2, 0.1 * 0.428);

/// The ideal plant of the ch.3 simulations: exact sensors, continuous control, no torque
/// limits, and the plant's friction the static steady-state map the LuGre compensator uses
/// (the fitted ch.3 eq.10, stiction set-valued at rest).
const IDEAL_SRLFJ_PLANT: &str =
    "[plant]\nurdf_effort_limits = false\n[plant.true_friction.joint]\nmodel = \"stribeck\"\n";

/// The realistic effects of [`plant_block`], each on top of [`IDEAL_SRLFJ_PLANT`] alone:
/// (label, run-name stem, `[plant]` block).
fn srlfj_effects() -> Vec<(&'static str, &'static str, String)> {
    let f = crate::friction::preset("srlfj").expect("known preset");
    let (i, kt) = amplifier("srlfj");
    let base = "[plant]\nurdf_effort_limits = false\n";
    let stat = "[plant.true_friction.joint]\nmodel = \"stribeck\"\n";
    vec![
        ("ideal (none)", "ideal", IDEAL_SRLFJ_PLANT.to_string()),
        (
            "dynamic LuGre (σ0 = 1e5 N·m/rad, fitted map)",
            "dynamic_lugre",
            base.to_string(),
        ),
        (
            "dynamic LuGre with start stiction 1.54 × fitted (end: fitted)",
            "start_end_stiction",
            format!(
                "{base}[plant.true_friction.joint]\nstiction = {:.4}\nstiction_neg = {:.4}\nstiction_end = {:.4}\nstiction_end_neg = {:.4}\n",
                f.positive.stiction * START_STICTION_RATIO,
                f.negative.stiction * START_STICTION_RATIO,
                f.positive.stiction,
                f.negative.stiction
            ),
        ),
        (
            "encoders 0.0015 rad/count",
            "encoders",
            format!("{base}encoder_resolution_rad = 0.0015\n{stat}"),
        ),
        (
            "25 Hz filtered-difference velocity",
            "filter",
            format!(
                "{base}{} = {:?}\n{stat}",
                VELOCITY_ESTIMATE.0, VELOCITY_ESTIMATE.1
            ),
        ),
        (
            "1 kHz sampled control (zero-order hold)",
            "sampling",
            format!("{base}control_rate_hz = 1000\n{stat}"),
        ),
        (
            "amplifier limit 20 N·m",
            "limits",
            format!(
                "[plant]\ncurrent_limit_a = {{ joint = {i:.4} }}\ntorque_constant_nm_per_a = {{ joint = {kt:?} }}\n{stat}"
            ),
        ),
    ]
}

/// ch.3 under the thesis' own simulation conditions, then effect by effect.
///
/// (1) The thesis' simulation model (ch.3 eq.37–38): the compensating torque is taken equal
/// to the joint friction ("the joint friction can be eliminated from the dynamic
/// equations"), i.e. a frictionless plant driven by the composite torque τ_c, with exact
/// sensors and continuous control — the same run for both compensators. (2) The plant whose
/// friction is the LuGre compensator's steady-state map ([`IDEAL_SRLFJ_PLANT`]), each
/// compensator as the thesis builds it (LuGre map at the measured velocity; WE by its
/// procedure on this plant). (3) For each ch.3 Table 1 conclusion, the protocol on the plant
/// of (2) with one realistic effect switched on at a time. At K_P = 10 N·m/rad (the middle of
/// [`SRLFJ_KP_BAND`]) in `quick`, over the band otherwise.
fn ch3_simulation_conditions(
    ctx: &Ctx,
    quick: bool,
    realistic: &[Verdict],
    rows: &mut Vec<Row>,
    verdicts: &mut Vec<Verdict>,
) -> Result<(), ReproduceError> {
    let table = "ch.3 in simulation (SRLFJ composite, θ_f = 0.5, t_f = 2 s, K_P = 10)";
    let (tol_rmse, tol_sse) = NEAR_PERFECT;
    let kp = 10.0;
    let near = |sse: Measured, rmse: Measured| {
        Outcome::all([Outcome::below(rmse, tol_rmse), Outcome::below(sse, tol_sse)])
    };
    // (1) Friction eliminated (thesis eq.37–38).
    let name = "srlfj_thesis_simulation_model";
    let toml = srlfj_toml_on(
        name,
        kp,
        9,
        "composite",
        "",
        "[plant]\nfriction = \"none\"\nurdf_effort_limits = false\n",
    );
    let (_, rr) = ctx.run_measured(name, &toml, SRLFJ, "srlfj.urdf", &SRLFJ_JOINTS)?;
    let sse = Measured::of(&rr, |r| r.summary.joints[0].sse_pct).abs();
    let rmse = Measured::of(&rr, |r| r.summary.joints[0].rmse_rad);
    rows.push(Row {
        flag: None,
        table: table.into(),
        case: "thesis' simulation model: friction = compensating torque (eq.37–38)".into(),
        quantity: "RMSE ×1e-2 rad / |SSE| %".into(),
        thesis: "— (no figure: \"almost zero\", Fig. 10, both compensators)".into(),
        ours: format!("{} / {}", rmse.fmt(100.0, 4), sse.fmt(1.0, 4)),
    });
    verdicts.push(Verdict::from_outcome(
        table,
        format!(
            "in the thesis' simulation model both compensators are near-perfect (RMSE < {:.3e} rad, |SSE| < {:.4} %)",
            tol_rmse, tol_sse
        ),
        near(sse, rmse),
        format!(
            "friction eliminated (the compensator cancels it by construction, the same run for WE \
             and LuGre): RMSE {} rad, |SSE| {} %",
            rmse.fmt(1.0, 7),
            sse.fmt(1.0, 5)
        ),
    ));
    // (2) Plant friction = the fitted steady-state map.
    let lugre = "compensator = { kind = \"lugre_pd\", velocity = \"measured\", gains = { joint = [0.0, 0.0] } }";
    let name = "srlfj_ideal_map_LuGre";
    let toml = srlfj_toml_on(name, kp, 9, "composite", lugre, IDEAL_SRLFJ_PLANT);
    let (_, rr) = ctx.run_measured(name, &toml, SRLFJ, "srlfj.urdf", &SRLFJ_JOINTS)?;
    let lg = (
        Measured::of(&rr, |r| r.summary.joints[0].sse_pct).abs(),
        Measured::of(&rr, |r| r.summary.joints[0].rmse_rad),
    );
    let ideal = ch3_protocol(
        ctx,
        "srlfj_ideal_map",
        kp,
        &[9],
        IDEAL_SRLFJ_PLANT,
        Some((table, &mut *rows)),
    )?;
    let we = ideal.order9[0];
    rows.push(Row {
        flag: None,
        table: table.into(),
        case: "plant friction = fitted steady-state map; LuGre map at the measured velocity".into(),
        quantity: "RMSE ×1e-2 rad / |SSE| %".into(),
        thesis: "— (no figure: \"almost zero\", Fig. 10)".into(),
        ours: format!("{} / {}", lg.1.fmt(100.0, 4), lg.0.fmt(1.0, 4)),
    });
    verdicts.push(Verdict::from_outcome(
        table,
        "on a plant whose friction is the fitted steady-state map (exact sensors, continuous \
         control, no limits), the LuGre compensator is near-perfect"
            .into(),
        near(lg.0, lg.1),
        format!(
            "LuGre map at the measured / desired velocity: RMSE {} / {} rad, |SSE| {} / {} %",
            lg.1.fmt(1.0, 6),
            ideal.order9[1].1.fmt(1.0, 6),
            lg.0.fmt(1.0, 4),
            ideal.order9[1].0.fmt(1.0, 4)
        ),
    ));
    verdicts.push(Verdict::from_outcome(
        table,
        "on the same plant, the Work–Energy compensator calibrated by its procedure is near-perfect"
            .into(),
        near(we.0, we.1),
        format!(
            "RMSE {} rad, |SSE| {} %; the fitted map's Coulomb level (1.57 N·m) is above its \
             stiction (0.78 N·m), so a ramp a + b t that starts at the breakaway torque a and \
             falls cannot supply the Coulomb work τ_c θ_f of a whole move once the controller's \
             own work is short of it (the procedure then reports a saturated, longest ramp)",
            we.1.fmt(1.0, 6),
            we.0.fmt(1.0, 4)
        ),
    ));
    // (3) Effect by effect.
    let table3 = "ch.3 Table 1 effect by effect (SRLFJ, fitted-map plant + one realistic effect)";
    let band: Vec<f64> = if quick {
        vec![kp]
    } else {
        SRLFJ_KP_BAND.to_vec()
    };
    let effects = srlfj_effects();
    let mut results = vec![];
    for (label, stem, plant) in &effects {
        let mut per_kp = vec![];
        for &k in &band {
            let prefix = format!("srlfj_effect_{stem}_kp{k}");
            per_kp.push((k, ch3_protocol(ctx, &prefix, k, &[9], plant, None)?));
        }
        results.push((label, per_kp));
    }
    for (title, pick) in ch3_conclusions(&[9]) {
        // Only the conclusions that do not hold on the realistic plant.
        let on_realistic = realistic.iter().find(|v| v.conclusion == title);
        if on_realistic.is_some_and(|v| v.holds()) {
            continue;
        }
        let mut parts = vec![];
        let mut ideal_status = Status::DoesNotHold;
        let mut breaks = vec![];
        for (i, (label, per_kp)) in results.iter().enumerate() {
            let b: BandOutcome = per_kp
                .iter()
                .map(|(k, o)| {
                    let (x, e) = pick(o);
                    (*k, x, e)
                })
                .collect();
            let v = band_verdict(table3, title.clone(), &b);
            if i == 0 {
                ideal_status = v.status.clone();
            } else if ideal_status == Status::Holds && v.status != Status::Holds {
                breaks.push(label.to_string());
            }
            parts.push(format!("{label}: {} ({})", v.status.label(), v.evidence));
            rows.push(Row {
                flag: None,
                table: table3.into(),
                case: format!("{title}; effect: {label}"),
                quantity: "verdict at K_P (N·m/rad)".into(),
                thesis: "holds (hardware)".into(),
                ours: format!("{}: {}", v.status.label(), v.evidence),
            });
        }
        let summary = if ideal_status != Status::Holds {
            "already not so on the fitted-map plant with no realistic effect: the friction model \
             and the compensator's structure decide it, not a realistic effect"
                .to_string()
        } else if breaks.is_empty() {
            "no single effect breaks it: only their combination does".to_string()
        } else {
            format!("broken by: {}", breaks.join("; "))
        };
        verdicts.push(Verdict {
            table: table3.into(),
            conclusion: format!(
                "{title} — on the fitted-map plant without realistic effects ({}; realistic plant: {})",
                summary,
                on_realistic.map_or("—".into(), |v| v.status.label().to_string())
            ),
            status: ideal_status,
            evidence: parts.join(" | "),
        });
    }
    Ok(())
}

/// The numbers of a table cell in order, without the "± noise" parts.
fn cell_numbers(cell: &str) -> Vec<f64> {
    let mut out = vec![];
    let mut skip = false;
    for tok in cell.split(|c: char| c.is_whitespace() || c == '/' || c == ',' || c == ';') {
        if tok == "±" {
            skip = true;
            continue;
        }
        let t = tok.trim_matches(|c: char| {
            !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+' || c == 'e')
        });
        let t = t.trim_end_matches('*');
        if let Ok(v) = t.replace('−', "-").parse::<f64>() {
            if skip {
                skip = false;
                continue;
            }
            out.push(v);
        }
        skip = false;
    }
    out
}

/// Why the figures of a table can be more than [`FLAG_RATIO`]× off the thesis' (by table
/// prefix).
fn flag_explanation(table: &str, case: &str) -> &'static str {
    if table.starts_with("ch.4 Table 3") && case == "rigid" {
        "the rigid controller here is the documented τ_c0 + link PID + LuGre-PD with the thesis' \
         gains on the simulated plant, the thesis' figure a hardware one (its ch.2 Table 3 rigid \
         figures likewise differ from what the documented structure gives)"
    } else if table.starts_with("ch.2 Table 3") {
        "the rigid loop of the documented structure lags by the spring deflection \
         (σ0/k)·K_p/(K_p + K_L), which the thesis' own rigid figure lies below (verdict \"follows \
         from the thesis' design\"); starred thesis figures are responses the thesis calls \
         unstable, which the documented rigid loop cannot produce (verdict \"not reproducible\")"
    } else if table.starts_with("ch.3 Table 1") {
        "hardware figures against a simulated plant whose link gain the thesis does not give \
         (band K_P = 6–16 N·m/rad): the SSE of a PD stopped by friction scales with τ_c / K_P, and \
         the thesis blames its errors on friction effects the fitted map cannot express"
    } else if table.starts_with("ch.4") {
        "the swarm update law and its coefficients α, β are unreadable in the thesis (α = 580, \
         β = 500 tuned here on q_f = 1.5 rad), and the thesis' figures are hardware measurements"
    } else {
        "no explanation recorded"
    }
}

/// Flags each row with a figure more than [`FLAG_RATIO`]× off the thesis' (numbers paired
/// in order; a zero against a non-zero counts as off).
fn flag_rows(rows: &mut [Row]) {
    for r in rows.iter_mut() {
        if r.thesis.starts_with('—') {
            continue; // no thesis figure
        }
        let th = cell_numbers(&r.thesis);
        let ours = cell_numbers(&r.ours);
        let worst = th
            .iter()
            .zip(&ours)
            .map(|(a, b)| {
                let (a, b) = (a.abs(), b.abs());
                if a == b {
                    1.0
                } else if a == 0.0 || b == 0.0 {
                    f64::INFINITY
                } else {
                    (a / b).max(b / a)
                }
            })
            .fold(1.0, f64::max);
        if worst > FLAG_RATIO {
            r.flag = Some(format!(
                "{worst:.1}× off the thesis: {}",
                flag_explanation(&r.table, &r.case)
            ));
        }
    }
}

/// Writes `reproduce.md`, `reproduce.csv`, `verdicts.csv` and `reproduce.json`.
pub fn write_tables(out: &Path, rep: &Reproduction) -> Result<Vec<PathBuf>, ReportError> {
    let io = |p: &Path, e: &dyn std::fmt::Display| ReportError::Io {
        path: p.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| io(out, &e))?;
    let h = &rep.header;
    let mut md = format!(
        "# flexarm reproduce: thesis figures beside ours\n\n\
         - run kind: **{}**{}\n- flexarm version: {}\n- date (UTC): {}\n- command: `{}`\n\n\
         Every verdict is decided with a margin: each compared run is repeated with the start \
         perturbed by {:e} rad, and a compared number's run-to-run sensitivity is how much it \
         changed (written \"value ± sensitivity\"); a difference not larger than the sum of the \
         sensitivities of the numbers compared is \"within noise\". Side-by-side rows more than \
         {}× off the thesis are flagged (⚑) with the reason.\n\n",
        h.run_kind,
        if h.run_kind == "quick" {
            " (`--quick`: one case per table except ch.4 Table 2's three amplitudes; ch.4 Tables 4–5 and orders 7 / 5 / 3 left out)"
        } else {
            ""
        },
        h.version,
        h.date_utc,
        h.command.replace('`', "'"),
        h.start_perturbation_rad,
        FLAG_RATIO
    );
    md.push_str(
        "Simulated realistic plant: 1 kHz sampled control, \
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
                Status::WithinNoise => "*within noise*".to_string(),
                Status::DoesNotHold => "**does not hold**".to_string(),
                st => format!("*{}*", st.text()),
            },
            c(&v.evidence)
        );
    }
    md.push_str(
        "\n## Side by side\n\n| table | case | quantity | thesis | ours | flag |\n|---|---|---|---|---|---|\n",
    );
    for r in &rep.rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            c(&r.table),
            c(&r.case),
            c(&r.quantity),
            c(&r.thesis),
            c(&r.ours),
            r.flag
                .as_ref()
                .map_or(String::new(), |f| format!("⚑ {}", c(f)))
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
    let mut bars = Vec::with_capacity(charts.len());
    for c in &charts {
        let name = format!("{}.png", c.file);
        figures::write_bars(&fig_dir.join(&name), c).map_err(|m| ReportError::Io {
            path: fig_dir.join(&name).display().to_string(),
            message: m.to_string(),
        })?;
        bars.push(fig_dir.join(&name));
        let _ = writeln!(md, "{}\n\n![{}](figures/{name})\n", c.title, c.title);
    }
    for (title, file) in &rep.histories {
        let _ = writeln!(md, "{title}\n\n![{title}](figures/{file})\n");
    }
    let p_md = out.join("reproduce.md");
    std::fs::write(&p_md, md).map_err(|e| io(&p_md, &e))?;
    let p_csv = out.join("reproduce.csv");
    let mut w = csv::Writer::from_path(&p_csv).map_err(|e| io(&p_csv, &e))?;
    w.write_record(["table", "case", "quantity", "thesis", "ours", "flag"])
        .map_err(|e| io(&p_csv, &e))?;
    for r in &rep.rows {
        let flag = r.flag.clone().unwrap_or_default();
        w.write_record([&r.table, &r.case, &r.quantity, &r.thesis, &r.ours, &flag])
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
    bars.extend([p_md, p_csv, p_v, p_json]);
    Ok(bars)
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
