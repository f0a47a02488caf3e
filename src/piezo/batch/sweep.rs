//! The piezo sweep (`flexarm sweep scenarios/sweep_piezo.toml --backend gpu|cpu|auto`): a
//! placement × gain × delay grid of the batched modal loop ([`super`]), on the CPU or the GPU.
//!
//! A sweep file is recognised as a piezo sweep by `kind = "piezo"` (or a `[piezo]` table):
//!
//! ```toml
//! kind = "piezo"
//! [piezo]
//! flp_file = "flp_beam.toml"     # beam, patch, hub (relative to this file; default built-in)
//! mount = "clamped"              # clamped | hub
//! sensor = "mid_patch"           # mid_patch | patch_average
//! patch_fraction = 0.1           # l_p / l_b (rounded to whole elements)
//! elements = 110                 # uniform mesh; the positions are its nodes
//! modes = 6                      # retained elastic modes (≤ 32)
//! zeta = 0.01                    # modal damping ratio (0: none)
//! dt_s = 2e-4                    # loop sample period = integration step, s
//! duration_s = 2.0               # T
//! tip_deflection_m = 0.01        # initial static tip deflection
//! v_max_v = 100.0                # voltage limit (absent: none)
//! law = "p"                      # p | rate | ppf
//! ppf_omega_ratio = 1.0          # PPF: ω_f / ω_1 at each position
//! ppf_zeta = 0.3                 # PPF: ζ_f
//! [grid]
//! x_frac = { linspace = [0.0, 0.9, 100] }  # mesh nodes k/elements whose patch fits
//! gain = { linspace = [-3e6, 3e6, 100] }    # or { values = [...] }, { logspace = [lo, hi, n] }
//! delay_s = { linspace = [0.0, 1.8e-3, 10] } # rounded to whole samples
//! [monte_carlo]                  # optional: uncertain plants, the same at every grid point
//! samples = 16
//! seed = 7
//! zeta = { uniform = [0.005, 0.02] }
//! "patch.d31_m_per_v" = { uniform_scale = [0.85, 1.15] }
//! "beam.thickness_m" = { normal = { mean_scale = 1.0, std_scale = 0.02 } }
//! [objectives]                   # optional
//! minimize = ["j1"]              # or ["j2"]
//! robust = "worst"               # or "mean", "cvar95": how a grid point's plants combine
//! report = ["mean"]              # further aggregates for the best points
//! ```
//!
//! Outputs in the output directory: `results.csv` (one row per rollout), `summary.json`
//! (backend and adapter, wall times, the best grid point, per delay the critical gains of
//! [`crate::piezo::delay::critical_gains`] at the best x_p next to the sweep's own stability
//! boundary), `j1_delay_<k>.png` (the objective over (x_p/l_b, K) per delay, unstable cells
//! grey), `best_placement.png` (the best x_p per gain, per delay) and `stability_map.png`
//! (stable / unstable in the (τ_d, K) plane at the best x_p, with the critical-gain curves).
//!
//! With `[monte_carlo]` every grid point runs on `samples` plants drawn by the arm sweeps'
//! sampler ([`crate::batch::montecarlo::draw`]: sample s's values depend on (seed, s) only,
//! common random numbers over the grid), each with its own modal tables; rollout index =
//! grid point × samples + sample, results.csv has `grid_point, sample, seed` and the drawn
//! values in each row, and the summary, the best point and the plots use each grid point's
//! combination of its samples ([`combine`]: the robust aggregate of the objective, unstable
//! when any sample is) — a robust placement. The per-delay critical gains are the nominal
//! plant's.
//!
//! `--resume`, `--shard i/N`, `--stop-after` and `flexarm sweep merge` are the batch
//! engine's ([`crate::batch::engine`]), the same as for the arm sweeps: the grid point is
//! (i_d n_x + i_x) n_g + i_g, a shard is the contiguous block [⌊iR/N⌋, ⌊(i+1)R/N⌋) of the R
//! rollouts, results.csv holds one row per rollout in index order with numbers in shortest
//! round-trip form (so rows read back are the metrics), and a resumed or merged sweep writes
//! the same results.csv and summary.json (but its run fields) as one run. The per-delay
//! analysis and the plots are written once every rollout is there.

use super::gpu::run_gpu;
use super::{
    ConfigSpec, ConfigTable, Law, MAX_DELAY_SAMPLES, MAX_MODES, Metrics, PiezoBatchError, Rollout,
    run_cpu,
};
use crate::batch::aggregate::{Robust, aggregate};
use crate::batch::engine::{self, EngineError, Exec, Family, Shard};
use crate::batch::gpu::{Backend, GpuContext, GpuError};
use crate::batch::montecarlo::{
    Distribution, McError, draw, parse_distribution, sample_seed, samples_and_seed,
};
use crate::batch::sweep::{SweepError, keys_in_file_order};
#[cfg(feature = "plots")]
use crate::output::plot::PlotError;
#[cfg(feature = "plots")]
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use crate::piezo::delay::critical_gains;
use crate::piezo::{FlpFile, Mount, PiezoError, Sensor};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Mount name in a sweep file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MountName {
    /// Clamped cantilever.
    Clamped,
    /// Hub with tip mass (the FLP file's `[hub]`).
    Hub,
}

/// The `[piezo]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PiezoTable {
    /// FLP configuration file, relative to the sweep file (default: the built-in one).
    #[serde(default)]
    pub flp_file: Option<String>,
    /// Mount.
    pub mount: MountName,
    /// Sensor.
    #[serde(default)]
    pub sensor: Sensor,
    /// l_p / l_b.
    pub patch_fraction: f64,
    /// Mesh elements.
    pub elements: usize,
    /// Retained modes.
    pub modes: usize,
    /// Modal damping ratio.
    #[serde(default)]
    pub zeta: f64,
    /// Sample period, s.
    pub dt_s: f64,
    /// Duration T, s.
    pub duration_s: f64,
    /// Initial tip deflection, m.
    #[serde(default = "one_cm")]
    pub tip_deflection_m: f64,
    /// Voltage limit, V (absent: none).
    #[serde(default)]
    pub v_max_v: Option<f64>,
    /// Control law.
    #[serde(default)]
    pub law: Law,
    /// PPF ω_f / ω_1.
    #[serde(default = "one")]
    pub ppf_omega_ratio: f64,
    /// PPF ζ_f.
    #[serde(default = "ppf_zeta")]
    pub ppf_zeta: f64,
}

fn one_cm() -> f64 {
    0.01
}
fn one() -> f64 {
    1.0
}
fn ppf_zeta() -> f64 {
    0.3
}

/// The `[grid]` table: each axis in the sweep files' one spelling, `{ values = [...] }` (or
/// a plain list), `{ linspace = [lo, hi, n] }` or `{ logspace = [lo, hi, n] }` (see
/// [`crate::batch::sweep`]).
#[derive(Debug, Clone, PartialEq, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GridTable {
    /// Patch positions x_p / l_b: each a node k / elements of the mesh whose patch fits,
    /// increasing.
    #[schemars(with = "serde_json::Value")]
    pub x_frac: toml::Value,
    /// Gains (V/strain; V·s/strain for rate).
    #[schemars(with = "serde_json::Value")]
    pub gain: toml::Value,
    /// Loop delays, s.
    #[schemars(with = "serde_json::Value")]
    pub delay_s: toml::Value,
}

/// The values of grid axis `key`; the old `{ from, to, points }` and `{ min, max }`
/// spellings are errors that show the new one.
fn axis_values(v: &toml::Value, file: &str, key: &str) -> Result<Vec<f64>, SweepError> {
    let spec = |message: String| SweepError::Spec {
        file: file.to_string(),
        key: key.to_string(),
        message,
    };
    if let Some(t) = v.as_table() {
        let num = |k: &str| t.get(k).map_or("…".to_string(), |x| x.to_string());
        if t.contains_key("from") || t.contains_key("to") || t.contains_key("points") {
            return Err(spec(format!(
                "{{ from, to, points }} is the old spelling: write {key} = \
                 {{ linspace = [{}, {}, {}] }}",
                num("from"),
                num("to"),
                num("points")
            )));
        }
        if t.contains_key("min") || t.contains_key("max") {
            return Err(spec(format!(
                "{{ min, max }} is the old spelling: list the mesh nodes \
                 k / elements, e.g. {key} = {{ linspace = [{}, x_last, n] }} with x_last ≤ {} \
                 a node",
                num("min"),
                num("max")
            )));
        }
    }
    crate::batch::sweep::grid_values(v, file, key)
}

/// Error of a piezo sweep; every message names the file and, where there is one, the key.
#[derive(Debug, thiserror::Error)]
pub enum PiezoSweepError {
    /// The sweep file is wrong.
    #[error("{file}: {message}")]
    Spec {
        /// The sweep file.
        file: String,
        /// The key and what is wrong with its value.
        message: String,
    },
    /// A grid axis of the sweep file is wrong.
    #[error(transparent)]
    Grid(#[from] SweepError),
    /// The batch engine failed (an output in the way, a block of rollouts).
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A plot could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] crate::output::plot::PlotError),
    /// The GPU backend could not be selected.
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// Why a block of the piezo family could not run, or why a row read back is not this sweep's
/// (the engine adds the rollout index or the file).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PiezoFamilyError {
    /// The batch kernels refused or failed.
    #[error(transparent)]
    Batch(#[from] PiezoBatchError),
    /// The GPU backend could not be selected.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// A Monte Carlo sweep run without its samples' tables (a bug of the caller).
    #[error("the samples' modal tables were not built")]
    NoSampleTables,
    /// A row read back lies beyond the sweep.
    #[error("rollout {index} is beyond the {total} rollouts of {file} (changed since?)")]
    Beyond {
        /// The row's index.
        index: usize,
        /// Rollouts of the sweep.
        total: usize,
        /// The sweep file.
        file: String,
    },
    /// A row read back is not the rollout of its index.
    #[error(
        "row of rollout {index} is not that rollout of {file} (position, gain, delay or \
         sampled values differ: changed since?); use --force to start over"
    )]
    NotThisRollout {
        /// The row's index.
        index: usize,
        /// The sweep file.
        file: String,
    },
}

/// Why a `[monte_carlo]` table of a piezo sweep is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PiezoMcError {
    /// `samples`, `seed` or a distribution is wrong.
    #[error(transparent)]
    Mc(#[from] McError),
    /// A key that is no uncertain parameter.
    #[error(
        "monte_carlo.{key}: unknown key{hint}; the uncertain keys are samples, seed, {keys}",
        keys = MC_KEYS.join(", ")
    )]
    UnknownKey {
        /// The key.
        key: String,
        /// A hint on quoting dotted keys (or empty).
        hint: String,
    },
    /// A hub key on the clamped beam.
    #[error("monte_carlo.\"{key}\": the clamped beam has no hub (mount = \"hub\" uses it)")]
    NoHub {
        /// The key.
        key: String,
    },
    /// No uncertain key.
    #[error("monte_carlo: no uncertain key (e.g. zeta = {{ uniform = [0.005, 0.02] }})")]
    Empty,
}

/// The piezo sweep file as written.
#[derive(Debug, Clone, PartialEq, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct FileText {
    /// `"piezo"` (optional: a `[piezo]` table alone marks a piezo sweep).
    #[serde(default)]
    kind: Option<String>,
    /// The beam, patch, loop and control law.
    piezo: PiezoTable,
    /// The placement × gain × delay grid.
    grid: GridTable,
    /// Uncertain parameters, drawn afresh for each of `samples` plants and run at every grid
    /// point (common random numbers): `samples` (≥ 1), `seed` (default 0) and, per uncertain
    /// key, a distribution as in the arm sweeps: `{ normal = { mean, std } }`,
    /// `{ normal = { mean_scale, std_scale } }`, `{ uniform = [lo, hi] }`,
    /// `{ uniform_scale = [lo, hi] }` (the scale forms multiply the nominal value). The
    /// uncertain keys (dotted ones quoted): `zeta`; `"beam.length_m"`, `"beam.width_m"`,
    /// `"beam.thickness_m"`, `"beam.youngs_pa"`, `"beam.density_kg_m3"`; `"patch.width_m"`,
    /// `"patch.thickness_m"`, `"patch.youngs_pa"`, `"patch.density_kg_m3"`,
    /// `"patch.d31_m_per_v"`; for `mount = "hub"` `"hub.hub_inertia_kg_m2"`,
    /// `"hub.tip_mass_kg"`, `"hub.tip_inertia_kg_m2"` (SI units, as in the FLP file).
    #[serde(default)]
    #[schemars(with = "Option<serde_json::Value>")]
    monte_carlo: Option<toml::Table>,
    /// What the best point minimizes and how the samples of a grid point combine.
    #[serde(default)]
    objectives: Option<ObjectivesTable>,
}

/// The `[objectives]` table of a piezo sweep.
#[derive(Debug, Clone, PartialEq, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectivesTable {
    /// The metric the best point minimizes, one of `["j1"]` (default) or `["j2"]`.
    #[serde(default)]
    pub minimize: Option<Vec<String>>,
    /// How the samples of a grid point combine into its value: `"worst"` (default), `"mean"`
    /// or `"cvar95"` (an unstable sample counts as +∞).
    #[serde(default)]
    pub robust: Option<Robust>,
    /// Further aggregates of the objective written for each best point in summary.json.
    #[serde(default)]
    pub report: Vec<Robust>,
}

/// The keys a piezo sweep's `[monte_carlo]` can draw: the modal damping ratio and the
/// FLP file's beam, patch and hub constants (named as in that file; the hub ones only for
/// `mount = "hub"`). The patch length is `patch_fraction`'s, not a sampled value.
pub const MC_KEYS: &[&str] = &[
    "zeta",
    "beam.length_m",
    "beam.width_m",
    "beam.thickness_m",
    "beam.youngs_pa",
    "beam.density_kg_m3",
    "patch.width_m",
    "patch.thickness_m",
    "patch.youngs_pa",
    "patch.density_kg_m3",
    "patch.d31_m_per_v",
    "hub.hub_inertia_kg_m2",
    "hub.tip_mass_kg",
    "hub.tip_inertia_kg_m2",
];

/// The value of [`MC_KEYS`] entry `key` in a configuration (None: not such a key).
fn param_mut<'a>(c: &'a mut ConfigSpec, key: &str) -> Option<&'a mut f64> {
    let f = &mut c.file;
    Some(match key {
        "zeta" => &mut c.zeta,
        "beam.length_m" => &mut f.beam.length_m,
        "beam.width_m" => &mut f.beam.width_m,
        "beam.thickness_m" => &mut f.beam.thickness_m,
        "beam.youngs_pa" => &mut f.beam.youngs_pa,
        "beam.density_kg_m3" => &mut f.beam.density_kg_m3,
        "patch.width_m" => &mut f.patch.width_m,
        "patch.thickness_m" => &mut f.patch.thickness_m,
        "patch.youngs_pa" => &mut f.patch.youngs_pa,
        "patch.density_kg_m3" => &mut f.patch.density_kg_m3,
        "patch.d31_m_per_v" => &mut f.patch.d31_m_per_v,
        "hub.hub_inertia_kg_m2" => &mut f.hub.hub_inertia_kg_m2,
        "hub.tip_mass_kg" => &mut f.hub.tip_mass_kg,
        "hub.tip_inertia_kg_m2" => &mut f.hub.tip_inertia_kg_m2,
        _ => return None,
    })
}

/// The `[monte_carlo]` block of a loaded piezo sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct PiezoMonteCarlo {
    /// Plants per grid point.
    pub samples: usize,
    /// Seed of the draws ([`crate::batch::montecarlo::sample_seed`]).
    pub seed: u64,
    /// The uncertain keys ([`MC_KEYS`]) with their distributions, in file order.
    pub dists: Vec<(String, Distribution)>,
}

/// The metric a piezo sweep minimizes (`[objectives] minimize`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// J1, the RMS of w_tip/w_tip(0) over [0, T].
    J1,
    /// J2, the RMS over [T/2, T].
    J2,
}

impl Objective {
    /// The name in files ("j1", "j2").
    pub fn name(self) -> &'static str {
        match self {
            Objective::J1 => "j1",
            Objective::J2 => "j2",
        }
    }
    /// The objective's value of a rollout (or of a grid point's robust metrics).
    pub fn of(self, m: &Metrics) -> f64 {
        match self {
            Objective::J1 => m.j1,
            Objective::J2 => m.j2,
        }
    }
}

/// The JSON schema of the piezo sweep file (every key with its doc comment); the guide's
/// reference page is generated from it.
pub fn file_schema() -> schemars::Schema {
    schemars::schema_for!(FileText)
}

/// A loaded piezo sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct PiezoSweep {
    /// The sweep file.
    pub path: PathBuf,
    /// The `[piezo]` table.
    pub piezo: PiezoTable,
    /// The configuration the modal tables are built from.
    pub config: ConfigSpec,
    /// First element of the patch at each position.
    pub first_elements: Vec<usize>,
    /// Gains.
    pub gains: Vec<f64>,
    /// Delays in samples (rounded from the file's seconds).
    pub delays: Vec<usize>,
    /// Steps N = round(T/Δt).
    pub steps: usize,
    /// `[monte_carlo]` (None: one nominal plant per grid point).
    pub monte_carlo: Option<PiezoMonteCarlo>,
    /// The metric the best point minimizes.
    pub objective: Objective,
    /// How a grid point's samples combine.
    pub robust: Robust,
    /// Further aggregates reported for the best points.
    pub report: Vec<Robust>,
}

/// Whether `path` is a piezo sweep file (`kind = "piezo"` or a `[piezo]` table); false when it
/// cannot be read or parsed (the arm sweep loader then reports the problem).
pub fn is_piezo_sweep(path: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else {
        return false;
    };
    let Ok(t) = text.parse::<toml::Table>() else {
        return false;
    };
    t.get("kind").and_then(|k| k.as_str()) == Some("piezo") || t.contains_key("piezo")
}

impl PiezoSweep {
    /// Reads and checks a piezo sweep file; errors name the file and the key.
    pub fn load(path: &Path) -> Result<PiezoSweep, PiezoSweepError> {
        let err = |message: String| PiezoSweepError::Spec {
            file: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let f: FileText = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        if let Some(k) = &f.kind
            && k != "piezo"
        {
            return Err(err(format!(
                "kind = \"{k}\": a piezo sweep has kind = \"piezo\""
            )));
        }
        let p = &f.piezo;
        let file = match &p.flp_file {
            Some(rel) => {
                let fp = path.parent().unwrap_or(Path::new(".")).join(rel);
                FlpFile::load(&fp).map_err(|e| err(format!("piezo.flp_file: {e}")))?
            }
            None => FlpFile::builtin(),
        };
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(format!("piezo.{k} = {v}: must be finite and > 0")))
            }
        };
        pos("dt_s", p.dt_s)?;
        pos("duration_s", p.duration_s)?;
        pos("tip_deflection_m", p.tip_deflection_m)?;
        pos("ppf_omega_ratio", p.ppf_omega_ratio)?;
        if !(p.zeta.is_finite() && p.zeta >= 0.0) {
            return Err(err(format!(
                "piezo.zeta = {}: must be finite and ≥ 0",
                p.zeta
            )));
        }
        if !(p.ppf_zeta.is_finite() && p.ppf_zeta >= 0.0) {
            return Err(err(format!(
                "piezo.ppf_zeta = {}: must be finite and ≥ 0",
                p.ppf_zeta
            )));
        }
        if let Some(v) = p.v_max_v
            && (v.is_nan() || v <= 0.0)
        {
            return Err(err(format!(
                "piezo.v_max_v = {v}: must be > 0 (absent: no limit)"
            )));
        }
        if p.modes == 0 || p.modes > MAX_MODES {
            return Err(err(format!(
                "piezo.modes = {}: must be in 1..={MAX_MODES}",
                p.modes
            )));
        }
        if p.elements < 2 {
            return Err(err(format!("piezo.elements = {}: must be ≥ 2", p.elements)));
        }
        let np = (p.patch_fraction * p.elements as f64).round() as usize;
        if !(p.patch_fraction.is_finite() && np >= 1 && np < p.elements) {
            return Err(err(format!(
                "piezo.patch_fraction = {}: must cover 1..{} of the {} elements",
                p.patch_fraction,
                p.elements - 1,
                p.elements
            )));
        }
        let steps = (p.duration_s / p.dt_s).round() as usize;
        if steps < 4 {
            return Err(err(format!(
                "piezo.duration_s = {}: fewer than 4 steps of dt_s = {}",
                p.duration_s, p.dt_s
            )));
        }
        let n = p.elements;
        let fname = path.display().to_string();
        let xs = axis_values(&f.grid.x_frac, &fname, "grid.x_frac")?;
        let mut first_elements: Vec<usize> = Vec::with_capacity(xs.len());
        for &x in &xs {
            let k = (x * n as f64).round();
            if (x - k / n as f64).abs() > 1e-9 || k < 0.0 || k as usize > n - np {
                return Err(err(format!(
                    "grid.x_frac: {x} is not a node k/{n} (k = 0..={}) of the {n}-element mesh \
                     with the {np}-element patch on the beam",
                    n - np
                )));
            }
            if first_elements.last().is_some_and(|&l| k as usize <= l) {
                return Err(err(format!(
                    "grid.x_frac: {x} does not increase (positions ascending, each once)"
                )));
            }
            first_elements.push(k as usize);
        }
        let gains = axis_values(&f.grid.gain, &fname, "grid.gain")?;
        let delays_s = axis_values(&f.grid.delay_s, &fname, "grid.delay_s")?;
        let mut delays = Vec::new();
        for &d in &delays_s {
            let k = (d / p.dt_s).round();
            if d.is_nan() || d < 0.0 || k > MAX_DELAY_SAMPLES as f64 {
                return Err(err(format!(
                    "grid.delay_s: {d} s must be in [0, {MAX_DELAY_SAMPLES} dt_s]"
                )));
            }
            delays.push(k as usize);
        }
        let mount = match p.mount {
            MountName::Clamped => Mount::Clamped,
            MountName::Hub => file.hub_mount(),
        };
        let config = ConfigSpec {
            file,
            mount,
            elements: n,
            patch_elements: np,
            sensor: p.sensor,
            modes: p.modes,
            zeta: p.zeta,
            dt_s: p.dt_s,
            tip_deflection_m: p.tip_deflection_m,
        };
        let monte_carlo = match &f.monte_carlo {
            Some(t) => Some(parse_monte_carlo(t, &text, p.mount).map_err(|e| err(e.to_string()))?),
            None => None,
        };
        let mut objective = Objective::J1;
        let mut robust = Robust::Worst;
        let mut report = Vec::new();
        if let Some(o) = &f.objectives {
            if let Some(m) = &o.minimize {
                objective = match m.iter().map(String::as_str).collect::<Vec<_>>()[..] {
                    ["j1"] => Objective::J1,
                    ["j2"] => Objective::J2,
                    _ => {
                        return Err(err(format!(
                            "objectives.minimize = {m:?}: a piezo sweep minimizes one of \
                             [\"j1\"] or [\"j2\"]"
                        )));
                    }
                };
            }
            robust = o.robust.unwrap_or(Robust::Worst);
            for r in &o.report {
                if *r != robust && !report.contains(r) {
                    report.push(*r);
                }
            }
        }
        Ok(PiezoSweep {
            path: path.to_path_buf(),
            piezo: p.clone(),
            config,
            first_elements,
            gains,
            delays,
            steps,
            monte_carlo,
            objective,
            robust,
            report,
        })
    }

    /// Plants per grid point (1 without `[monte_carlo]`).
    pub fn samples(&self) -> usize {
        self.monte_carlo.as_ref().map_or(1, |m| m.samples)
    }

    /// Grid points: delays × positions × gains.
    pub fn grid_points(&self) -> usize {
        self.delays.len() * self.first_elements.len() * self.gains.len()
    }

    /// Rollouts: grid points × samples.
    pub fn total_rollouts(&self) -> usize {
        self.grid_points() * self.samples()
    }

    /// (grid point, sample) of a rollout index: index = grid point × samples + sample, the
    /// grid point (i_d n_x + i_x) n_g + i_g.
    pub fn split_index(&self, index: usize) -> (usize, usize) {
        (index / self.samples(), index % self.samples())
    }

    /// The values sample `s` draws for the keys of `[monte_carlo]` (in its order; empty
    /// without one). They depend on (seed, s) only.
    pub fn sample_values(&self, s: usize) -> Result<Vec<f64>, McError> {
        let Some(mc) = &self.monte_carlo else {
            return Ok(Vec::new());
        };
        let nominal = |k: &String| param_mut(&mut self.config.clone(), k).map(|v| *v);
        Ok(draw(&mc.dists, nominal, mc.seed, s)?
            .into_iter()
            .map(|(_, v)| v)
            .collect())
    }

    /// The configuration of a sample: the nominal one with `values` (of
    /// [`PiezoSweep::sample_values`]) set; the hub mount follows a sampled hub.
    pub fn sample_config(&self, values: &[f64]) -> ConfigSpec {
        let mut c = self.config.clone();
        if let Some(mc) = &self.monte_carlo {
            for ((k, _), v) in mc.dists.iter().zip(values) {
                if let Some(x) = param_mut(&mut c, k) {
                    *x = *v;
                }
            }
        }
        if self.piezo.mount == MountName::Hub {
            c.mount = c.file.hub_mount();
        }
        c
    }

    /// The modal tables of the sweep: the nominal configuration's and, with
    /// `[monte_carlo]`, every sample's (one FE eigenproblem per sample and position).
    /// Errors name the file and, for a sample, its drawn values.
    pub fn tables(&self) -> Result<SweepTables, PiezoSweepError> {
        let mut t = self.nominal_tables()?;
        if self.monte_carlo.is_some() {
            let nx = self.first_elements.len();
            let mut all = ConfigTable {
                spec: self.config.clone(),
                first_element: Vec::with_capacity(nx * t.values.len()),
                nodes: Vec::with_capacity(nx * t.values.len()),
            };
            for (s, v) in t.values.iter().enumerate() {
                let c = self.sample_config(v);
                let bad =
                    |e: PiezoError| self.spec_err(format!("{}: {e}", self.describe_sample(s, v)));
                c.file.validate().map_err(bad)?;
                let one = ConfigTable::build(&c, &self.first_elements).map_err(bad)?;
                all.first_element.extend(one.first_element);
                all.nodes.extend(one.nodes);
            }
            t.samples = Some(all);
        }
        Ok(t)
    }

    /// The nominal table and the samples' drawn values, without the samples' tables (what a
    /// merge needs to check and summarize rows).
    pub fn nominal_tables(&self) -> Result<SweepTables, PiezoSweepError> {
        let nominal = ConfigTable::build(&self.config, &self.first_elements)
            .map_err(|e| self.spec_err(e.to_string()))?;
        let values = if self.monte_carlo.is_some() {
            (0..self.samples())
                .map(|s| self.sample_values(s))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|m| self.spec_err(format!("monte_carlo: {m}")))?
        } else {
            Vec::new()
        };
        Ok(SweepTables {
            nominal,
            samples: None,
            values,
        })
    }

    fn spec_err(&self, message: String) -> PiezoSweepError {
        PiezoSweepError::Spec {
            file: self.path.display().to_string(),
            message,
        }
    }

    /// "monte_carlo sample s (key = v, …)".
    fn describe_sample(&self, s: usize, values: &[f64]) -> String {
        let kv: Vec<String> = self
            .monte_carlo
            .iter()
            .flat_map(|m| m.dists.iter())
            .zip(values)
            .map(|((k, _), v)| format!("{k} = {v}"))
            .collect();
        format!("monte_carlo sample {s} ({})", kv.join(", "))
    }

    /// The rollout of grid point `g` on the node `node` of `table` (the nominal table's
    /// position `ix`, or that position in a sample's block).
    fn make_rollout(&self, table: &ConfigTable, g: usize, node: usize) -> Rollout {
        let ng = self.gains.len();
        let nx = self.first_elements.len();
        let (ig, id) = (g % ng, g / (ng * nx));
        Rollout {
            node,
            law: self.piezo.law,
            gain: self.gains[ig],
            delay_samples: self.delays[id],
            v_max: self.piezo.v_max_v.unwrap_or(f64::INFINITY),
            ppf_omega: self.piezo.ppf_omega_ratio * table.nodes[node].omega[0],
            ppf_zeta: self.piezo.ppf_zeta,
        }
    }

    /// Position index i_x of grid point `g`.
    fn position_of(&self, g: usize) -> usize {
        (g / self.gains.len()) % self.first_elements.len()
    }

    /// Rollout `index` of the sweep on the tables it runs on.
    pub fn rollout_at(&self, tables: &SweepTables, index: usize) -> Rollout {
        let (g, s) = self.split_index(index);
        let ix = self.position_of(g);
        match &tables.samples {
            Some(t) => self.make_rollout(t, g, s * self.first_elements.len() + ix),
            None => self.make_rollout(&tables.nominal, g, ix),
        }
    }

    /// The header of this sweep's results.csv: [`RESULTS_HEADER`], with `[monte_carlo]`
    /// also `grid_point, sample, seed` after `index` and the drawn keys after
    /// `delay_samples`.
    pub fn results_header(&self) -> Vec<String> {
        let base: Vec<String> = RESULTS_HEADER.split(',').map(String::from).collect();
        let Some(mc) = &self.monte_carlo else {
            return base;
        };
        let mut h = vec![base[0].clone()];
        h.extend(["grid_point", "sample", "seed"].map(String::from));
        h.extend(base[1..KEY_COLUMNS].iter().cloned());
        h.extend(mc.dists.iter().map(|(k, _)| k.clone()));
        h.extend(base[KEY_COLUMNS..].iter().cloned());
        h
    }

    /// Columns before the metrics in results.csv.
    fn key_columns(&self) -> usize {
        KEY_COLUMNS + self.monte_carlo.as_ref().map_or(0, |m| 3 + m.dists.len())
    }

    /// The grid points' rollouts on the nominal `table`: delay-major, then position, then
    /// gain (grid point (i_d n_x + i_x) n_g + i_g; without `[monte_carlo]` these are the
    /// sweep's rollouts).
    pub fn rollouts(&self, table: &ConfigTable) -> Vec<Rollout> {
        (0..self.grid_points())
            .map(|g| self.make_rollout(table, g, self.position_of(g)))
            .collect()
    }
}

/// The modal tables a sweep runs on ([`PiezoSweep::tables`]).
#[derive(Debug, Clone)]
pub struct SweepTables {
    /// The nominal configuration's, one node per position (the grid's x_p; the per-delay
    /// analysis).
    pub nominal: ConfigTable,
    /// With `[monte_carlo]`: every sample's, node s·n_x + i_x (None without, or in a merge).
    pub samples: Option<ConfigTable>,
    /// The drawn values per sample (empty without `[monte_carlo]`).
    pub values: Vec<Vec<f64>>,
}

/// Parses `[monte_carlo]`: `samples`, `seed` and the distributions of [`MC_KEYS`] in file
/// order (the order of the draws).
fn parse_monte_carlo(
    t: &toml::Table,
    text: &str,
    mount: MountName,
) -> Result<PiezoMonteCarlo, PiezoMcError> {
    let (samples, seed) = samples_and_seed(t)?;
    let mut dists = Vec::new();
    for k in keys_in_file_order(text, "monte_carlo", t) {
        if k == "samples" || k == "seed" {
            continue;
        }
        let v = &t[&k];
        if !MC_KEYS.contains(&k.as_str()) {
            let hint = if v.is_table() && ["beam", "patch", "hub"].contains(&k.as_str()) {
                format!(" (quote a dotted key: \"{k}.…\" = {{ … }})")
            } else {
                String::new()
            };
            return Err(PiezoMcError::UnknownKey { key: k, hint });
        }
        if k.starts_with("hub.") && mount == MountName::Clamped {
            return Err(PiezoMcError::NoHub { key: k });
        }
        let d = parse_distribution(v, &format!("monte_carlo.\"{k}\""))?;
        dists.push((k, d));
    }
    if dists.is_empty() {
        return Err(PiezoMcError::Empty);
    }
    Ok(PiezoMonteCarlo {
        samples,
        seed,
        dists,
    })
}

/// Options of [`run`].
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Output directory.
    pub out: PathBuf,
    /// CPU worker threads (None: all).
    pub threads: Option<usize>,
    /// Engine.
    pub backend: Backend,
    /// Show a progress bar.
    pub progress: bool,
    /// Replace the outputs of a previous run.
    pub force: bool,
    /// Continue an interrupted run in `out` (keep its rows, run the rest; header must match).
    pub resume: bool,
    /// Run only this contiguous block of the rollout indices (`--shard i/N`, as the arm
    /// sweeps: [⌊iR/N⌋, ⌊(i+1)R/N⌋)).
    pub shard: Option<Shard>,
    /// Stop after this many rollouts of this invocation (tests; `--stop-after`).
    pub stop_after: Option<usize>,
    /// Cancellation flag (Ctrl-C): no new chunk of rollouts starts once it is set.
    pub cancel: Option<Arc<AtomicBool>>,
}

/// The result of a sweep.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Metrics of the grid points in results.csv, in order from grid point `grid_first`:
    /// without `[monte_carlo]` each rollout's, with it the combination of the grid point's
    /// samples ([`combine`]; only grid points with every sample in the file).
    pub metrics: Vec<Metrics>,
    /// The grid points' rollouts on the nominal table ([`PiezoSweep::rollouts`]).
    pub rollouts: Vec<Rollout>,
    /// The nominal modal tables.
    pub table: ConfigTable,
    /// The grid point of `metrics[0]`.
    pub grid_first: usize,
    /// Plants per grid point.
    pub samples: usize,
    /// "cpu" or the adapter.
    pub backend: String,
    /// Wall time of the rollouts, s (summed over the invocations of a resumed run).
    pub wall_s: f64,
    /// Wall time of the modal tables (FE eigenproblems), s.
    pub table_s: f64,
    /// The best grid point (smallest objective, stable: every sample stable) among those in
    /// results.csv.
    pub best: Option<usize>,
    /// The index range [lo, hi) of this run (the shard's, or every rollout).
    pub range: (usize, usize),
    /// Every rollout of `range` is in results.csv.
    pub complete: bool,
    /// Rollouts this invocation ran.
    pub ran: usize,
    /// summary.json.
    pub summary: serde_json::Value,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// The engine for `backend`: Some(context) for the GPU. Unlike the arm sweeps, `auto` takes
/// a software adapter too: the piezo kernel was measured faster on llvmpipe than on the CPU
/// batch kernel (`cargo bench --bench piezo_sweep`, README "Batched piezo sweep").
pub fn select(backend: Backend) -> Result<Option<GpuContext>, GpuError> {
    match backend {
        Backend::Cpu => Ok(None),
        Backend::Gpu => GpuContext::new()
            .map(Some)
            .map_err(|e| GpuError::Refused(Box::new(e))),
        Backend::Auto => match GpuContext::new() {
            Ok(c) => {
                eprintln!("backend auto: GPU adapter {}", c.info());
                Ok(Some(c))
            }
            Err(e) => {
                eprintln!("backend auto: CPU ({e})");
                Ok(None)
            }
        },
    }
}

/// Columns of [`RESULTS_HEADER`] before the metrics (index, x_frac, gain, delay_s,
/// delay_samples).
const KEY_COLUMNS: usize = 5;

/// The header of a piezo sweep's results.csv without `[monte_carlo]`.
pub const RESULTS_HEADER: &str = "index,x_frac,gain,delay_s,delay_samples,j1,j2,energy_ratio,peak_v,sat_frac,growth,stable,diverged_at_s";

/// The piezo family of the batch engine ([`crate::batch::engine`]): rollout `index` is
/// [`PiezoSweep::rollout_at`], run in blocks on the CPU batch kernel or the GPU.
pub struct PiezoFamily<'a> {
    /// The sweep.
    pub sweep: &'a PiezoSweep,
    /// Its modal tables (a merge, which runs nothing, needs no sample tables).
    pub tables: &'a SweepTables,
    /// The engine `--backend` asks for; the GPU context is made when the first block runs.
    pub backend: Backend,
    gpu: std::sync::OnceLock<Option<GpuContext>>,
}

impl<'a> PiezoFamily<'a> {
    /// The family of `sweep` on its tables.
    pub fn new(
        sweep: &'a PiezoSweep,
        tables: &'a SweepTables,
        backend: Backend,
    ) -> PiezoFamily<'a> {
        PiezoFamily {
            sweep,
            tables,
            backend,
            gpu: std::sync::OnceLock::new(),
        }
    }

    /// "cpu", or the GPU adapter that ran the blocks.
    fn backend_name(&self) -> String {
        match self.gpu.get() {
            Some(Some(c)) => c.info().to_string(),
            _ => "cpu".to_string(),
        }
    }

    fn uses_gpu(&self) -> bool {
        matches!(self.gpu.get(), Some(Some(_)))
    }

    /// The rollout's own columns of row `i` (everything before the metrics).
    fn key(&self, i: usize) -> Vec<String> {
        let sw = self.sweep;
        let (g, smp) = sw.split_index(i);
        let r = sw.rollout_at(self.tables, i);
        let x_frac = self.tables.nominal.nodes[sw.position_of(g)].x_frac;
        let mut f = row_key(i, x_frac, &r, sw.config.dt_s);
        if let Some(mc) = &sw.monte_carlo {
            f.splice(
                1..1,
                [
                    g.to_string(),
                    smp.to_string(),
                    sample_seed(mc.seed, smp).to_string(),
                ],
            );
            f.extend(self.tables.values[smp].iter().map(|v| format!("{v}")));
        }
        f
    }
}

impl Family for PiezoFamily<'_> {
    type Job = ();
    type Record = Metrics;
    type Error = PiezoFamilyError;

    fn rollouts(&self) -> usize {
        self.sweep.total_rollouts()
    }

    fn header(&self) -> Vec<String> {
        self.sweep.results_header()
    }

    fn job(&self, _index: usize) -> Result<(), PiezoFamilyError> {
        Ok(())
    }

    fn run_block(
        &self,
        jobs: &[(usize, ())],
        exec: &Exec<'_>,
        done: &mut dyn FnMut(usize, Result<Metrics, PiezoFamilyError>),
    ) -> Result<(), PiezoFamilyError> {
        let Some(&(lo, _)) = jobs.first() else {
            return Ok(());
        };
        if self.sweep.monte_carlo.is_some() && self.tables.samples.is_none() {
            return Err(PiezoFamilyError::NoSampleTables);
        }
        let table = self.tables.samples.as_ref().unwrap_or(&self.tables.nominal);
        let part: Vec<Rollout> = (lo..lo + jobs.len())
            .map(|i| self.sweep.rollout_at(self.tables, i))
            .collect();
        if self.gpu.get().is_none() {
            let g = select(self.backend)?;
            let _ = self.gpu.set(g);
        }
        let got = match self.gpu.get().and_then(Option::as_ref) {
            Some(ctx) => run_gpu(ctx, table, &part, self.sweep.steps, &|n| {
                (exec.tick)(n as u64)
            })?,
            None => run_cpu(table, &part, self.sweep.steps, Some(exec.threads), &|| {
                (exec.tick)(1)
            })?,
        };
        for (k, m) in got.into_iter().enumerate() {
            done(lo + k, Ok(m));
        }
        Ok(())
    }

    fn row(&self, index: usize, _job: &(), m: &Metrics) -> Vec<String> {
        let mut f = self.key(index);
        f.extend([
            format!("{}", m.j1),
            format!("{}", m.j2),
            format!("{}", m.energy_ratio),
            format!("{}", m.peak_v),
            format!("{}", m.sat_frac),
            format!("{}", m.growth),
            m.stable.to_string(),
            m.diverged_at_s.map_or(String::new(), |t| format!("{t}")),
        ]);
        f
    }

    fn steps(&self, m: &Metrics) -> usize {
        m.steps
    }

    /// A row read back must be the rollout of its index in this sweep (a changed sweep file
    /// cannot be resumed or merged into).
    fn check_row(&self, i: usize, row: &csv::StringRecord) -> Result<(), PiezoFamilyError> {
        if i >= self.sweep.total_rollouts() {
            return Err(PiezoFamilyError::Beyond {
                index: i,
                total: self.sweep.total_rollouts(),
                file: self.sweep.path.display().to_string(),
            });
        }
        if self.key(i).iter().zip(row.iter()).any(|(a, b)| a != b) {
            return Err(PiezoFamilyError::NotThisRollout {
                index: i,
                file: self.sweep.path.display().to_string(),
            });
        }
        Ok(())
    }

    fn owns(&self, name: &str) -> bool {
        name == "best_placement.png"
            || name == "stability_map.png"
            || (name.starts_with("j1_delay_") && name.ends_with(".png"))
            || (name.starts_with("j2_delay_") && name.ends_with(".png"))
    }
}

/// The rollout's own columns of its row: index, x_frac, gain, delay_s, delay_samples.
fn row_key(i: usize, x_frac: f64, r: &Rollout, dt: f64) -> Vec<String> {
    vec![
        i.to_string(),
        format!("{x_frac:.6}"),
        format!("{}", r.gain),
        format!("{}", r.delay_samples as f64 * dt),
        r.delay_samples.to_string(),
    ]
}

/// The metrics of a results.csv row whose metric columns start at `off` (the columns of
/// [`RESULTS_HEADER`] after its keys).
fn parse_metrics(
    r: &engine::ResultsReader,
    f: &csv::StringRecord,
    off: usize,
) -> Result<Metrics, EngineError> {
    let num = |i: usize| {
        f[off + i]
            .parse::<f64>()
            .map_err(|_| r.error(format!("'{}' is not a number", &f[off + i])))
    };
    Ok(Metrics {
        j1: num(0)?,
        j2: num(1)?,
        energy_ratio: num(2)?,
        peak_v: num(3)?,
        sat_frac: num(4)?,
        growth: num(5)?,
        stable: match &f[off + 6] {
            "true" => true,
            "false" => false,
            _ => return Err(r.error("stable: not true/false")),
        },
        diverged_at_s: if f[off + 7].is_empty() {
            None
        } else {
            Some(num(7)?)
        },
        steps: 0,
    })
}

/// A grid point's metrics over its samples: J1, J2 and the energy ratio the `robust`
/// aggregate (an unstable sample's J1 and J2 count as +∞), peak voltage, saturated fraction
/// and growth the largest, stable when every sample is, the earliest divergence. One sample:
/// that sample's metrics unchanged.
pub fn combine(samples: &[Metrics], robust: Robust) -> Metrics {
    if let [m] = samples {
        return *m;
    }
    let agg = |f: fn(&Metrics) -> f64, unstable_inf: bool| {
        let v: Vec<f64> = samples
            .iter()
            .map(|m| {
                if unstable_inf && !m.stable {
                    f64::INFINITY
                } else {
                    f(m)
                }
            })
            .collect();
        aggregate(&v, robust)
    };
    let max = |f: fn(&Metrics) -> f64| samples.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    Metrics {
        j1: agg(|m| m.j1, true),
        j2: agg(|m| m.j2, true),
        energy_ratio: agg(|m| m.energy_ratio, false),
        peak_v: max(|m| m.peak_v),
        sat_frac: max(|m| m.sat_frac),
        growth: max(|m| m.growth),
        stable: samples.iter().all(|m| m.stable),
        diverged_at_s: samples
            .iter()
            .filter_map(|m| m.diverged_at_s)
            .reduce(f64::min),
        steps: samples.iter().map(|m| m.steps).sum(),
    }
}

/// The grid points of a piezo results.csv: each complete grid point's combined metrics
/// ([`combine`]), the count of its unstable samples and the objective under each reported
/// aggregate.
#[derive(Debug, Clone, Default)]
pub struct GridRows {
    /// Combined metrics of grid points `first`, `first` + 1, … (only those with every
    /// sample in the file).
    pub metrics: Vec<Metrics>,
    /// Unstable samples of each.
    pub unstable: Vec<usize>,
    /// The objective under each of the sweep's `report` aggregates, per grid point.
    pub report: Vec<Vec<f64>>,
    /// The first complete grid point (None: none).
    pub first: Option<usize>,
    /// Rows read.
    pub rows: usize,
}

/// Reads a piezo results.csv, streamed row by row (a torn last line is dropped), at most
/// `limit` rows from the first, and combines each grid point's samples as they come: one
/// grid point's rows are held at a time. Errors name the file and line.
pub fn read_grid(sweep: &PiezoSweep, path: &Path, limit: usize) -> Result<GridRows, EngineError> {
    let mut r = engine::ResultsReader::open(path)?;
    if !r.header().is_empty() && r.header() != sweep.results_header().as_slice() {
        return Err(engine::io_err(
            path,
            "not the results.csv of this piezo sweep (header)",
        ));
    }
    let (s, off) = (sweep.samples(), sweep.key_columns());
    let mut out = GridRows::default();
    let mut cur: Vec<Metrics> = Vec::with_capacity(s);
    let mut cur_g: Option<usize> = None;
    while out.rows < limit
        && let Some((i, rec)) = r.next_row()?
    {
        out.rows += 1;
        let m = parse_metrics(&r, &rec, off)?;
        let (g, smp) = sweep.split_index(i);
        if cur_g != Some(g) {
            cur.clear();
            cur_g = Some(g);
        }
        // A grid point counts from its sample 0 (a shard may begin inside one).
        if smp != cur.len() {
            continue;
        }
        cur.push(m);
        if cur.len() == s {
            let first = *out.first.get_or_insert(g);
            if g != first + out.metrics.len() {
                return Err(r.error(format!("grid point {g} out of order")));
            }
            let obj: Vec<f64> = cur
                .iter()
                .map(|m| {
                    if m.stable {
                        sweep.objective.of(m)
                    } else {
                        f64::INFINITY
                    }
                })
                .collect();
            out.report
                .push(sweep.report.iter().map(|a| aggregate(&obj, *a)).collect());
            out.unstable.push(cur.iter().filter(|m| !m.stable).count());
            out.metrics.push(combine(&cur, sweep.robust));
            cur.clear();
        }
    }
    Ok(out)
}

/// Run fields of summary.json: summed over the invocations of a resumed run and over merged
/// shards.
#[derive(Debug, Clone, Copy, Default)]
struct RunFacts {
    wall_s: f64,
    table_s: f64,
    rollouts_run: usize,
    steps_run: usize,
}

/// Runs the sweep (or its shard) and writes its outputs (module docs) through the batch
/// engine: results.csv is appended in index order, block by block; an interrupted run
/// (Ctrl-C, `stop_after`, a killed process) keeps its finished rows and `resume` completes
/// it. Per-delay analysis and plots need every rollout: they are written by a complete
/// unsharded run and by `sweep merge`.
pub fn run(sweep: &PiezoSweep, opts: &RunOptions) -> Result<Outcome, PiezoSweepError> {
    let dir = &opts.out;
    let t0 = Instant::now();
    let tables = sweep.tables()?;
    let table_s = t0.elapsed().as_secs_f64();
    let fam = PiezoFamily::new(sweep, &tables, opts.backend);
    let eo = engine::RunOptions {
        out: dir.clone(),
        threads: opts.threads,
        resume: opts.resume,
        force: opts.force,
        shard: opts.shard,
        stop_after: opts.stop_after,
        progress: opts.progress,
        cancel: opts.cancel.clone(),
        label: "piezo sweep".into(),
    };
    let r = engine::run(&fam, &eo)?;
    if let Some(e) = r.failed {
        return Err(e.into());
    }
    let prev = r.previous.as_ref();
    let prev_table_s = prev.and_then(|v| v["table_time_s"].as_f64()).unwrap_or(0.0);
    let facts = RunFacts {
        wall_s: r.facts.wall_time_s,
        table_s: prev_table_s + table_s,
        rollouts_run: r.facts.rollouts_run,
        steps_run: r.facts.steps_run,
    };
    let threads = if fam.uses_gpu() {
        serde_json::Value::Null
    } else {
        serde_json::json!(opts.threads.unwrap_or_else(rayon::current_num_threads))
    };
    let backend = fam.backend_name();
    let grid = read_grid(sweep, &engine::results_path(dir), usize::MAX)?;
    let shard = opts.shard.map(|s| s.label());
    let o = finish(
        sweep,
        dir,
        tables.nominal,
        grid,
        r.range,
        shard,
        backend,
        threads,
        facts,
    )?;
    Ok(Outcome { ran: r.ran, ..o })
}

/// Writes summary.json (and, when `grid` covers every grid point, the per-delay analysis and
/// the plots) from the rows of `range`.
#[allow(clippy::too_many_arguments)]
fn finish(
    sweep: &PiezoSweep,
    dir: &Path,
    table: ConfigTable,
    grid: GridRows,
    (lo, hi): (usize, usize),
    shard: Option<String>,
    backend: String,
    threads: serde_json::Value,
    facts: RunFacts,
) -> Result<Outcome, PiezoSweepError> {
    let dt = sweep.config.dt_s;
    let (nx, ng) = (table.nodes.len(), sweep.gains.len());
    let s = sweep.samples();
    let obj = sweep.objective;
    let rollouts = sweep.rollouts(&table);
    let metrics = grid.metrics;
    let complete = grid.rows == hi - lo;
    let all = complete && lo == 0 && hi == sweep.total_rollouts();
    let g_lo = grid.first.unwrap_or(lo.div_ceil(s));
    let best = best_of_by(&metrics, 0..metrics.len(), obj).map(|b| g_lo + b);
    // A grid point's entry in summary.json (k: its position in `metrics`).
    let point = |k: usize| {
        let g = g_lo + k;
        let (r, m) = (&rollouts[g], &metrics[k]);
        let mut v = serde_json::json!({
            "grid_point": g,
            "x_frac": table.nodes[r.node].x_frac,
            "gain": r.gain,
            "delay_samples": r.delay_samples,
            "j1": m.j1,
            "j2": m.j2,
        });
        if sweep.monte_carlo.is_some() {
            v["unstable_samples"] = serde_json::json!(grid.unstable[k]);
            let rep: serde_json::Map<String, serde_json::Value> = sweep
                .report
                .iter()
                .zip(&grid.report[k])
                .map(|(a, x)| (a.name().to_string(), json_num(*x)))
                .collect();
            v["report"] = serde_json::Value::Object(rep);
        }
        v
    };
    // Per delay (complete runs only): the critical gains at the best x_p (quasi-polynomial
    // crossing analysis of the nominal modes) and the sweep's own boundary there.
    let best_node = best.map(|b| rollouts[b].node);
    let mut per_delay = Vec::new();
    if all {
        for (id, &d) in sweep.delays.iter().enumerate() {
            let range = id * nx * ng..(id + 1) * nx * ng;
            let b = best_of_by(&metrics, range.clone(), obj);
            let mut row = serde_json::json!({
                "delay_s": d as f64 * dt,
                "delay_samples": d,
                "best": b.map(point),
                "unstable_fraction": metrics[range].iter().filter(|m| !m.stable).count() as f64 / (nx * ng) as f64,
            });
            if let (Some(bn), Law::P) = (best_node, sweep.piezo.law) {
                let model = table.nodes[bn].modal_model(sweep.config.zeta);
                let wmax = 4.0 * model.omega[model.omega.len() - 1];
                let (kn, _, kp, _) = critical_gains(&model, d as f64 * dt, wmax, 20_000);
                let (on, op) = observed_boundary(sweep, &metrics, id, bn, nx);
                row["critical_gain_neg"] = json_num(kn);
                row["critical_gain_pos"] = json_num(kp);
                row["sweep_boundary_neg"] = json_num(on);
                row["sweep_boundary_pos"] = json_num(op);
            }
            per_delay.push(row);
        }
    }
    let mc = sweep.monte_carlo.as_ref();
    let summary = serde_json::json!({
        "kind": "piezo",
        "sweep_file": sweep.path.display().to_string(),
        "backend": backend,
        "law": sweep.piezo.law.name(),
        "mount": sweep.config.mount.name(),
        "modes": sweep.config.modes,
        "zeta": sweep.config.zeta,
        "dt_s": dt,
        "duration_s": sweep.steps as f64 * dt,
        "v_max_v": sweep.piezo.v_max_v,
        "positions": nx,
        "gains": ng,
        "delays": sweep.delays.len(),
        "grid_points": sweep.grid_points(),
        "samples": s,
        "seed": mc.map(|m| m.seed),
        "monte_carlo_keys": mc.iter().flat_map(|m| m.dists.iter().map(|d| d.0.as_str())).collect::<Vec<_>>(),
        "objective": obj.name(),
        "robust": sweep.robust.name(),
        "report": sweep.report.iter().map(|r| r.name()).collect::<Vec<_>>(),
        "rollouts": sweep.total_rollouts(),
        "range": [lo, hi],
        "shard": shard,
        "rows": grid.rows,
        "grid_points_done": metrics.len(),
        "complete": complete,
        "wall_time_s": facts.wall_s,
        "table_time_s": facts.table_s,
        "rollouts_run": facts.rollouts_run,
        "steps_run": facts.steps_run,
        "rollouts_per_s": facts.rollouts_run as f64 / facts.wall_s.max(1e-9),
        "steps_per_s": facts.steps_run as f64 / facts.wall_s.max(1e-9),
        "threads": threads,
        "best": best.map(|b| point(b - g_lo)),
        "per_delay": per_delay,
    });
    let sp = dir.join("summary.json");
    std::fs::write(
        &sp,
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )
    .map_err(|e| engine::io_err(&sp, e))?;
    #[cfg_attr(not(feature = "plots"), allow(unused_mut))]
    let mut files = vec![dir.join("results.csv"), sp];
    // Without the `plots` feature the sweep writes its data files only.
    #[cfg(feature = "plots")]
    if all {
        files.extend(plots(dir, sweep, &table, &rollouts, &metrics, best_node)?);
    }
    Ok(Outcome {
        metrics,
        rollouts,
        table,
        backend,
        wall_s: facts.wall_s,
        table_s: facts.table_s,
        best,
        range: (lo, hi),
        grid_first: g_lo,
        samples: s,
        complete,
        ran: facts.rollouts_run,
        summary,
        files,
    })
}

/// Is `dir` the output of a piezo sweep (its summary.json says `"kind": "piezo"`)?
pub fn is_piezo_output(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v["kind"] == "piezo")
}

/// `flexarm sweep merge DIR…` for piezo shards: joins their results.csv rows into `out` in
/// index order through the batch engine (streamed; byte-identical to the unsharded run's),
/// then writes summary.json and, when the rows cover the sweep, the per-delay analysis and
/// the plots — as the arm sweeps' merge. The sweep file is the one the shards'
/// summary.json names. Run fields: wall time, table time, rollouts and steps run are the
/// shards' sums; threads the most of theirs.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Outcome, PiezoSweepError> {
    let (sweep_file, summaries, sums) = engine::shard_summaries(dirs, out)?;
    let mut threads = serde_json::Value::Null;
    let mut backend: Option<String> = None;
    let mut table_s = 0.0;
    for v in &summaries {
        table_s += v["table_time_s"].as_f64().unwrap_or(0.0);
        if v["threads"].as_u64() > threads.as_u64() {
            threads = v["threads"].clone();
        }
        if let Some(b) = v["backend"].as_str()
            && backend.is_none()
        {
            backend = Some(b.to_string());
        }
    }
    let facts = RunFacts {
        wall_s: sums.wall_time_s,
        table_s,
        rollouts_run: sums.rollouts_run,
        steps_run: sums.steps_run,
    };
    let sweep = PiezoSweep::load(Path::new(&sweep_file))?;
    let tables = sweep.nominal_tables()?;
    let total = sweep.total_rollouts();
    let fam = PiezoFamily::new(&sweep, &tables, Backend::Cpu);
    let m = engine::merge(&fam, dirs, out, sums, summaries)?;
    // The rows must be one contiguous block from 0 for the summary of a whole sweep; any
    // other cover is summarized as incomplete over its first contiguous run of indices.
    let grid = read_grid(&sweep, &engine::results_path(out), m.prefix)?;
    let mut o = finish(
        &sweep,
        out,
        tables.nominal.clone(),
        grid,
        (0, total),
        None,
        backend.unwrap_or_else(|| "cpu".into()),
        threads,
        facts,
    )?;
    o.complete = o.complete && m.prefix == m.rows;
    Ok(o)
}

fn json_num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::json!(format!("{v}"))
    }
}

/// The stable rollout of smallest J1 in `range` (first on ties).
pub fn best_of(metrics: &[Metrics], range: std::ops::Range<usize>) -> Option<usize> {
    best_of_by(metrics, range, Objective::J1)
}

/// The stable entry of smallest objective in `range` (first on ties).
pub fn best_of_by(
    metrics: &[Metrics],
    range: std::ops::Range<usize>,
    objective: Objective,
) -> Option<usize> {
    let mut best: Option<usize> = None;
    for i in range {
        let v = objective.of(&metrics[i]);
        if metrics[i].stable && v.is_finite() && best.is_none_or(|b| v < objective.of(&metrics[b]))
        {
            best = Some(i);
        }
    }
    best
}

/// The sweep's stability boundary at position `node` and delay index `id`: starting from the
/// stable gain nearest 0, the first unstable gain below (negative side) and above; ±∞ when
/// none on the grid.
fn observed_boundary(
    sweep: &PiezoSweep,
    metrics: &[Metrics],
    id: usize,
    node: usize,
    nx: usize,
) -> (f64, f64) {
    let ng = sweep.gains.len();
    let base = (id * nx + node) * ng;
    let mut order: Vec<usize> = (0..ng).collect();
    order.sort_by(|&a, &b| sweep.gains[a].total_cmp(&sweep.gains[b]));
    // The stable gain of smallest magnitude.
    let Some(start) = order
        .iter()
        .enumerate()
        .filter(|(_, g)| metrics[base + **g].stable)
        .min_by(|a, b| sweep.gains[*a.1].abs().total_cmp(&sweep.gains[*b.1].abs()))
        .map(|(k, _)| k)
    else {
        return (f64::NAN, f64::NAN);
    };
    let mut neg = f64::NEG_INFINITY;
    for &g in order[..start].iter().rev() {
        if !metrics[base + g].stable {
            neg = sweep.gains[g];
            break;
        }
    }
    let mut pos = f64::INFINITY;
    for &g in &order[start + 1..] {
        if !metrics[base + g].stable {
            pos = sweep.gains[g];
            break;
        }
    }
    (neg, pos)
}

#[cfg(feature = "plots")]
fn plots(
    dir: &Path,
    sweep: &PiezoSweep,
    table: &ConfigTable,
    rollouts: &[Rollout],
    metrics: &[Metrics],
    best_node: Option<usize>,
) -> Result<Vec<PathBuf>, PlotError> {
    let mut files = Vec::new();
    let dt = sweep.config.dt_s;
    let (nx, ng) = (table.nodes.len(), sweep.gains.len());
    let xs: Vec<f64> = table.nodes.iter().map(|n| n.x_frac).collect();
    let gname = match sweep.piezo.law {
        Law::P => "K_c [V/strain]",
        Law::Rate => "K_r [V·s/strain]",
        Law::Ppf => "g [V/strain]",
    };
    let obj = sweep.objective;
    // "J1", or "worst J1 of 16 plants" with Monte Carlo.
    let what = match sweep.samples() {
        1 => obj.name().to_uppercase(),
        s => format!(
            "{} {} of {s} plants",
            sweep.robust.name(),
            obj.name().to_uppercase()
        ),
    };
    for (id, &d) in sweep.delays.iter().enumerate() {
        let z: Vec<f64> = (0..nx * ng)
            .map(|k| {
                let m = &metrics[id * nx * ng + k];
                if m.stable { obj.of(m) } else { f64::INFINITY }
            })
            .collect();
        let p = dir.join(format!("{}_delay_{id}.png", obj.name()));
        heatmap(
            &p,
            &format!(
                "{what} ({} law), τ_d = {:.2} ms ({d} samples); grey: unstable",
                sweep.piezo.law.name(),
                d as f64 * dt * 1e3
            ),
            &xs,
            &sweep.gains,
            &z,
            gname,
        )?;
        files.push(p);
    }
    // Best placement per gain, per delay.
    let mut lines: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for (id, &d) in sweep.delays.iter().enumerate() {
        let (mut gx, mut bx) = (vec![], vec![]);
        for (ig, &g) in sweep.gains.iter().enumerate() {
            let idx = (0..nx).map(|ix| (id * nx + ix) * ng + ig);
            let mut best: Option<usize> = None;
            for i in idx {
                let m = &metrics[i];
                if m.stable && best.is_none_or(|b| obj.of(m) < obj.of(&metrics[b])) {
                    best = Some(i);
                }
            }
            if let Some(b) = best {
                gx.push(g);
                bx.push(table.nodes[rollouts[b].node].x_frac);
            }
        }
        lines.push((format!("τ_d = {:.2} ms", d as f64 * dt * 1e3), gx, bx));
    }
    let fig = Figure {
        title: format!("best patch position (smallest {what} among stable) per gain"),
        panels: vec![Panel {
            title: String::new(),
            x_label: gname.into(),
            y_label: "best x_p / l_b".into(),
            series: lines
                .iter()
                .map(|(l, x, y)| Series {
                    label: l.clone(),
                    x,
                    y,
                    style: LineStyle::Markers,
                })
                .collect(),
            equal_aspect: false,
        }],
        columns: 1,
        panel_size: (900, 560),
    };
    let p = dir.join("best_placement.png");
    write_png(&p, &fig)?;
    files.push(p);
    // Stability map at the best position.
    if let Some(bn) = best_node {
        let (mut sx, mut sy, mut ux, mut uy) = (vec![], vec![], vec![], vec![]);
        for (id, &d) in sweep.delays.iter().enumerate() {
            for (ig, &g) in sweep.gains.iter().enumerate() {
                let m = &metrics[(id * nx + bn) * ng + ig];
                let t = d as f64 * dt * 1e3;
                if m.stable {
                    sx.push(t);
                    sy.push(g);
                } else {
                    ux.push(t);
                    uy.push(g);
                }
            }
        }
        let (mut cx, mut cp, mut cnx, mut cn) = (vec![], vec![], vec![], vec![]);
        if sweep.piezo.law == Law::P {
            let model = table.nodes[bn].modal_model(sweep.config.zeta);
            let wmax = 4.0 * model.omega[model.omega.len() - 1];
            let gmin = sweep.gains.iter().copied().fold(f64::INFINITY, f64::min);
            let gmax = sweep
                .gains
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            let tmax = *sweep.delays.iter().max().unwrap_or(&0) as f64 * dt;
            for k in 0..=60 {
                let tau = tmax * k as f64 / 60.0;
                let (kn, _, kp, _) = critical_gains(&model, tau, wmax, 20_000);
                if kp.is_finite() && kp <= gmax {
                    cx.push(tau * 1e3);
                    cp.push(kp);
                }
                if kn.is_finite() && kn >= gmin {
                    cnx.push(tau * 1e3);
                    cn.push(kn);
                }
            }
        }
        let mut series = vec![
            Series {
                label: "stable (kernel)".into(),
                x: &sx,
                y: &sy,
                style: LineStyle::Markers,
            },
            Series {
                label: "unstable (kernel)".into(),
                x: &ux,
                y: &uy,
                style: LineStyle::Markers,
            },
        ];
        if !cx.is_empty() {
            series.push(Series {
                label: "K_crit+ (quasi-polynomial)".into(),
                x: &cx,
                y: &cp,
                style: LineStyle::Solid,
            });
        }
        if !cnx.is_empty() {
            series.push(Series {
                label: "K_crit− (quasi-polynomial)".into(),
                x: &cnx,
                y: &cn,
                style: LineStyle::Solid,
            });
        }
        let fig = Figure {
            title: format!(
                "stability map at the best x_p / l_b = {:.3} ({} modes, ζ = {})",
                table.nodes[bn].x_frac, sweep.config.modes, sweep.config.zeta
            ),
            panels: vec![Panel {
                title: String::new(),
                x_label: "loop delay τ_d [ms]".into(),
                y_label: gname.into(),
                series,
                equal_aspect: false,
            }],
            columns: 1,
            panel_size: (900, 600),
        };
        let p = dir.join("stability_map.png");
        write_png(&p, &fig)?;
        files.push(p);
    }
    Ok(files)
}

/// Heat map of z[ix · ny + iy] (x = position, y = gain) without cell labels; non-finite cells
/// grey.
#[cfg(feature = "plots")]
fn heatmap(
    path: &Path,
    title: &str,
    x: &[f64],
    y: &[f64],
    z: &[f64],
    y_label: &str,
) -> Result<(), PlotError> {
    use crate::output::charts::{ensure_font, font, ramp};
    use plotters::prelude::*;
    ensure_font()?;
    let e = |x: &dyn std::fmt::Display| PlotError::Write {
        path: path.to_path_buf(),
        message: x.to_string(),
    };
    let fin: Vec<f64> = z.iter().copied().filter(|v| v.is_finite()).collect();
    let lo = fin.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let half = |v: &[f64], i: usize| -> (f64, f64) {
        let n = v.len();
        let w = if n > 1 {
            (v[n - 1] - v[0]) / (n - 1) as f64
        } else {
            1.0
        };
        (v[i] - w / 2.0, v[i] + w / 2.0)
    };
    let (x0, x1) = (half(x, 0).0, half(x, x.len() - 1).1);
    let (y0, y1) = (half(y, 0).0, half(y, y.len() - 1).1);
    let root = BitMapBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let caption = if fin.is_empty() {
        format!("{title}\n(no stable cell)")
    } else {
        format!("{title} — colour {lo:.3} (dark) … {hi:.3} (yellow)")
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, font(16.0))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x_p / l_b")
        .y_desc(y_label)
        .label_style(font(13.0))
        .axis_desc_style(font(15.0))
        .draw()
        .map_err(|x| e(&x))?;
    let ny = y.len();
    chart
        .draw_series((0..x.len()).flat_map(|ix| {
            (0..ny).map(move |iy| {
                let v = z[ix * ny + iy];
                let col = if v.is_finite() {
                    ramp(if hi > lo { (v - lo) / (hi - lo) } else { 0.5 })
                } else {
                    RGBColor(170, 170, 170)
                };
                let (a, b) = half(x, ix);
                let (c, d) = half(y, iy);
                Rectangle::new([(a, c), (b, d)], col.filled())
            })
        }))
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flexarm_pzsweep_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn shipped() -> String {
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sweep_piezo.toml"),
        )
        .unwrap()
        .replace(
            "flp_file = \"flp_beam.toml\"",
            &format!(
                "flp_file = \"{}/scenarios/flp_beam.toml\"",
                env!("CARGO_MANIFEST_DIR")
            ),
        )
    }

    /// The shipped sweep is a piezo sweep of at least 100 × 100 × 10 points of 2 s.
    #[test]
    fn shipped_sweep_has_the_grid_of_the_issue() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sweep_piezo.toml");
        assert!(is_piezo_sweep(&p));
        let s = PiezoSweep::load(&p).unwrap();
        assert_eq!(
            (s.first_elements.len(), s.gains.len(), s.delays.len()),
            (100, 100, 10)
        );
        assert_eq!(s.steps as f64 * s.config.dt_s, 2.0);
        assert_eq!(s.delays, (0..10).collect::<Vec<_>>());
        assert!(!is_piezo_sweep(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sweep_swarm_gains.toml")
        ));
    }

    /// The shipped robust placement sweep: the shipped sweep's positions on 16 plants of
    /// uncertain damping, d31 and beam thickness, judged by their worst J1.
    #[test]
    fn shipped_robust_sweep_draws_sixteen_plants() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sweep_piezo_robust.toml");
        let s = PiezoSweep::load(&p).unwrap();
        assert_eq!(
            (
                s.first_elements.len(),
                s.gains.len(),
                s.delays.clone(),
                s.samples()
            ),
            (100, 21, vec![0, 2, 5], 16)
        );
        assert_eq!((s.objective, s.robust), (Objective::J1, Robust::Worst));
        let keys: Vec<&str> = s
            .monte_carlo
            .as_ref()
            .unwrap()
            .dists
            .iter()
            .map(|d| d.0.as_str())
            .collect();
        assert_eq!(keys, ["zeta", "patch.d31_m_per_v", "beam.thickness_m"]);
        // The draws are within their bounds and differ between samples.
        let v: Vec<Vec<f64>> = (0..16).map(|k| s.sample_values(k).unwrap()).collect();
        let d31 = s.config.file.patch.d31_m_per_v;
        for x in &v {
            assert!((0.005..=0.02).contains(&x[0]));
            assert!(x[1] / d31 >= 0.85 - 1e-12 && x[1] / d31 <= 1.15 + 1e-12);
        }
        assert!(v.windows(2).all(|w| w[0] != w[1]));
        assert_eq!(s.sample_config(&v[3]).zeta, v[3][0]);
        assert_eq!(s.sample_config(&v[3]).file.beam.thickness_m, v[3][2]);
        // The reference page (from the schema) lists every uncertain key.
        let schema = serde_json::to_string(&file_schema()).unwrap();
        for k in MC_KEYS {
            assert!(
                schema.contains(&format!("`{k}`")) || schema.contains(&format!("`\\\"{k}\\\"`")),
                "{k}"
            );
        }
    }

    /// Bad values and keys: errors naming the file and the key, nothing run.
    #[test]
    fn bad_sweep_files_name_the_file_and_key() {
        let base = shipped();
        for (from, to, key) in [
            ("modes = 6 ", "modes = 40 ", "piezo.modes"),
            ("modes = 6 ", "modez = 6 ", "modez"),
            (
                "patch_fraction = 0.1",
                "patch_fraction = 0.0",
                "piezo.patch_fraction",
            ),
            ("dt_s = 2.0e-4", "dt_s = -1.0", "piezo.dt_s"),
            ("law = \"p\"", "law = \"pid\"", "law"),
            ("[0.0, 1.8e-3, 10]", "[0.0, -1.8e-3, 10]", "grid.delay_s"),
            ("3.0e6, 100]", "3.0e6, 0]", "grid.gain"),
            ("[0.0, 0.9, 100]", "[0.0, 0.95, 100]", "grid.x_frac"),
            ("[0.0, 0.9, 100]", "[0.9, 0.0, 100]", "grid.x_frac"),
            (
                "{ linspace = [-3.0e6, 3.0e6, 100] }",
                "{ from = -3.0e6, to = 3.0e6, points = 100 }",
                "linspace = [-3000000.0, 3000000.0, 100]",
            ),
            (
                "{ linspace = [0.0, 0.9, 100] }",
                "{ min = 0.0, max = 1.0 }",
                "old spelling",
            ),
            ("zeta = 0.01", "zeta = -0.01", "piezo.zeta"),
            ("kind = \"piezo\"", "kind = \"arm\"", "kind"),
        ] {
            assert!(base.contains(from), "{from}");
            let p = write("bad_piezo.toml", &base.replacen(from, to, 1));
            let e = PiezoSweep::load(&p).unwrap_err().to_string();
            assert!(
                e.contains("bad_piezo.toml") && e.contains(key),
                "{from} → {to}: {e}"
            );
        }
        let p = write("bad_flp.toml", &base.replace("flp_beam.toml", "nope.toml"));
        let e = PiezoSweep::load(&p).unwrap_err();
        assert!(matches!(e, PiezoSweepError::Spec { .. }), "{e:?}");
        let e = e.to_string();
        assert!(
            e.contains("piezo.flp_file") && e.contains("nope.toml"),
            "{e}"
        );
    }
}
