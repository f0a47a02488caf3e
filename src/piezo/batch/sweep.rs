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
//! x_frac = { min = 0.0, max = 1.0 }                # every node whose patch fits
//! gain = { from = -3e6, to = 3e6, points = 100 }   # or a list
//! delay_s = { from = 0.0, to = 1.8e-3, points = 10 } # rounded to whole samples
//! ```
//!
//! Outputs in the output directory: `results.csv` (one row per rollout), `summary.json`
//! (backend and adapter, wall times, the best point, per delay the critical gains of
//! [`crate::piezo::delay::critical_gains`] at the best x_p next to the sweep's own stability
//! boundary), `j1_delay_<k>.png` (J1 over (x_p/l_b, K) per delay, unstable cells grey),
//! `best_placement.png` (the best x_p per gain, per delay) and `stability_map.png` (stable /
//! unstable in the (τ_d, K) plane at the best x_p, with the critical-gain curves).
//!
//! `--resume`, `--shard i/N`, `--stop-after` and `flexarm sweep merge` work as for the arm
//! sweeps ([`crate::batch::sweep`]): the rollout index is (i_d n_x + i_x) n_g + i_g, a shard is
//! the contiguous block [⌊iR/N⌋, ⌊(i+1)R/N⌋), results.csv holds one row per rollout in index
//! order with numbers in shortest round-trip form (so rows read back are the metrics), and a
//! resumed or merged sweep writes the same results.csv and summary.json (but its run fields)
//! as one run. The per-delay analysis and the plots are written once every rollout is there.

use super::gpu::run_gpu;
use super::{
    ConfigSpec, ConfigTable, Law, MAX_DELAY_SAMPLES, MAX_MODES, Metrics, Rollout, run_cpu,
};
use crate::batch::gpu::{Backend, GpuContext};
use crate::batch::sweep::Shard;
#[cfg(feature = "plots")]
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use crate::piezo::delay::critical_gains;
use crate::piezo::{FlpFile, Mount, Sensor};
use serde::Deserialize;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Mount name in a sweep file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MountName {
    /// Clamped cantilever.
    Clamped,
    /// Hub with tip mass (the FLP file's `[hub]`).
    Hub,
}

/// The `[piezo]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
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

/// A grid axis: a list, or `points` values evenly spaced over [from, to].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Axis {
    /// Explicit values.
    List(Vec<f64>),
    /// Evenly spaced.
    Lin {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// Number of values (≥ 1).
        points: usize,
    },
}

impl Axis {
    fn values(&self, key: &str) -> Result<Vec<f64>, String> {
        let v = match self {
            Axis::List(v) => v.clone(),
            Axis::Lin { from, to, points } => {
                if *points == 0 {
                    return Err(format!("{key}.points = 0: must be ≥ 1"));
                }
                (0..*points)
                    .map(|i| {
                        if *points == 1 {
                            *from
                        } else {
                            from + (to - from) * i as f64 / (*points - 1) as f64
                        }
                    })
                    .collect()
            }
        };
        if v.is_empty() {
            return Err(format!("{key}: no values"));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(format!("{key}: value {x} is not finite"));
        }
        Ok(v)
    }
}

/// Range of patch positions (fractions of l_b).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct XRange {
    /// Smallest x_p / l_b.
    pub min: f64,
    /// Largest x_p / l_b.
    pub max: f64,
}

/// The `[grid]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridTable {
    /// Patch positions.
    pub x_frac: XRange,
    /// Gains (V/strain; V·s/strain for rate).
    pub gain: Axis,
    /// Loop delays, s.
    pub delay_s: Axis,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileText {
    #[serde(default)]
    kind: Option<String>,
    piezo: PiezoTable,
    grid: GridTable,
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
    pub fn load(path: &Path) -> Result<PiezoSweep, String> {
        let err = |m: String| format!("{}: {m}", path.display());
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
        let xr = f.grid.x_frac;
        if !(xr.min.is_finite() && xr.max.is_finite() && xr.min <= xr.max) {
            return Err(err(format!(
                "grid.x_frac = {{ min = {}, max = {} }}: need finite min ≤ max",
                xr.min, xr.max
            )));
        }
        let n = p.elements;
        let first_elements: Vec<usize> = (0..=n - np)
            .filter(|&e| {
                let x = e as f64 / n as f64;
                x >= xr.min - 1e-12 && x <= xr.max + 1e-12
            })
            .collect();
        if first_elements.is_empty() {
            return Err(err(format!(
                "grid.x_frac = {{ min = {}, max = {} }}: no node of the {n}-element mesh with the \
                 patch on the beam",
                xr.min, xr.max
            )));
        }
        let gains = f.grid.gain.values("grid.gain").map_err(err)?;
        let delays_s = f.grid.delay_s.values("grid.delay_s").map_err(err)?;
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
        Ok(PiezoSweep {
            path: path.to_path_buf(),
            piezo: p.clone(),
            config,
            first_elements,
            gains,
            delays,
            steps,
        })
    }

    /// Rollouts: delay-major, then position, then gain (index = (i_d n_x + i_x) n_g + i_g).
    pub fn rollouts(&self, table: &ConfigTable) -> Vec<Rollout> {
        let mut out = Vec::with_capacity(self.delays.len() * table.nodes.len() * self.gains.len());
        for &d in &self.delays {
            for (ix, node) in table.nodes.iter().enumerate() {
                for &g in &self.gains {
                    out.push(Rollout {
                        node: ix,
                        law: self.piezo.law,
                        gain: g,
                        delay_samples: d,
                        v_max: self.piezo.v_max_v.unwrap_or(f64::INFINITY),
                        ppf_omega: self.piezo.ppf_omega_ratio * node.omega[0],
                        ppf_zeta: self.piezo.ppf_zeta,
                    });
                }
            }
        }
        out
    }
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
    /// Metrics of the rollouts in results.csv, in index order from `range.0` (all of
    /// [`PiezoSweep::rollouts`] for a complete unsharded run).
    pub metrics: Vec<Metrics>,
    /// Rollouts (all of the sweep, order of [`PiezoSweep::rollouts`]).
    pub rollouts: Vec<Rollout>,
    /// Modal tables.
    pub table: ConfigTable,
    /// "cpu" or the adapter.
    pub backend: String,
    /// Wall time of the rollouts, s (summed over the invocations of a resumed run).
    pub wall_s: f64,
    /// Wall time of the modal tables (FE eigenproblems), s.
    pub table_s: f64,
    /// Index of the best (smallest J1, stable) rollout among those in results.csv.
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
pub fn select(backend: Backend) -> Result<Option<GpuContext>, String> {
    match backend {
        Backend::Cpu => Ok(None),
        Backend::Gpu => GpuContext::new()
            .map(Some)
            .map_err(|e| format!("--backend gpu: {e}")),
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

/// The header of a piezo sweep's results.csv.
pub const RESULTS_HEADER: &str = "index,x_frac,gain,delay_s,delay_samples,j1,j2,energy_ratio,peak_v,sat_frac,growth,stable,diverged_at_s";

/// One row of results.csv: numbers in Rust's shortest round-trip `{}` form (as the arm
/// sweeps), so that the rows read back by `--resume` and `sweep merge` are the metrics
/// themselves and every output is the same whether the sweep ran in one go or not.
fn csv_row(i: usize, x_frac: f64, r: &Rollout, dt: f64, m: &Metrics) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{}",
        row_key(i, x_frac, r, dt),
        m.j1,
        m.j2,
        m.energy_ratio,
        m.peak_v,
        m.sat_frac,
        m.growth,
        m.stable,
        m.diverged_at_s.map_or(String::new(), |t| format!("{t}"))
    )
}

/// The rollout's own columns of its row: index, x_frac, gain, delay_s, delay_samples.
fn row_key(i: usize, x_frac: f64, r: &Rollout, dt: f64) -> String {
    format!(
        "{i},{x_frac:.6},{},{},{}",
        r.gain,
        r.delay_samples as f64 * dt,
        r.delay_samples
    )
}

/// Checks that every row read back is the rollout of its index in this sweep (a changed
/// sweep file cannot be resumed or merged into).
fn check_rows<'a>(
    sweep: &PiezoSweep,
    table: &ConfigTable,
    rollouts: &[Rollout],
    rows: impl Iterator<Item = (usize, &'a str)>,
    file: &Path,
) -> Result<(), String> {
    for (i, raw) in rows {
        let Some(r) = rollouts.get(i) else {
            return Err(format!(
                "{}: rollout {i} is beyond the {} rollouts of {} (changed since?)",
                file.display(),
                rollouts.len(),
                sweep.path.display()
            ));
        };
        let key = row_key(i, table.nodes[r.node].x_frac, r, sweep.config.dt_s);
        if !raw.starts_with(&format!("{key},")) {
            return Err(format!(
                "{}: row of rollout {i} is not that rollout of {} (position, gain or delay \
                 differ: changed since?); use --force to start over",
                file.display(),
                sweep.path.display()
            ));
        }
    }
    Ok(())
}

/// Reads a piezo results.csv: (index, raw line, metrics) per complete row (a torn last line,
/// without its newline, is dropped). Errors name the file and line.
pub fn read_results(path: &Path) -> Result<Vec<(usize, String, Metrics)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let text = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    let mut lines = text.lines();
    match lines.next() {
        None => return Ok(Vec::new()),
        Some(h) if h == RESULTS_HEADER => {}
        Some(_) => {
            return Err(format!(
                "{}: not the results.csv of a piezo sweep (header)",
                path.display()
            ));
        }
    }
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate() {
        let bad = |what: &str| format!("{}: line {}: {what}", path.display(), k + 2);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 13 {
            return Err(bad("wrong number of fields"));
        }
        let num = |i: usize| f[i].parse::<f64>().map_err(|_| bad("not a number"));
        let m = Metrics {
            j1: num(5)?,
            j2: num(6)?,
            energy_ratio: num(7)?,
            peak_v: num(8)?,
            sat_frac: num(9)?,
            growth: num(10)?,
            stable: match f[11] {
                "true" => true,
                "false" => false,
                _ => return Err(bad("stable: not true/false")),
            },
            diverged_at_s: if f[12].is_empty() {
                None
            } else {
                Some(num(12)?)
            },
            steps: 0,
        };
        let index = f[0].parse().map_err(|_| bad("index: not a whole number"))?;
        rows.push((index, line.to_string(), m));
    }
    Ok(rows)
}

/// Is this a file a piezo sweep writes (removed by `--force`)?
fn owned_output(name: &str) -> bool {
    name == "results.csv"
        || name == "summary.json"
        || name == "best_placement.png"
        || name == "stability_map.png"
        || (name.starts_with("j1_delay_") && name.ends_with(".png"))
}

fn remove_owned(dir: &Path) -> Result<(), String> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if owned_output(&name) && e.path().is_file() {
            std::fs::remove_file(e.path()).map_err(|er| format!("{}: {er}", e.path().display()))?;
        }
    }
    Ok(())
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

fn previous_facts(path: &Path) -> RunFacts {
    let Some(v) = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    else {
        return RunFacts::default();
    };
    RunFacts {
        wall_s: v["wall_time_s"].as_f64().unwrap_or(0.0),
        table_s: v["table_time_s"].as_f64().unwrap_or(0.0),
        rollouts_run: v["rollouts_run"].as_u64().unwrap_or(0) as usize,
        steps_run: v["steps_run"].as_u64().unwrap_or(0) as usize,
    }
}

/// Rollouts per chunk: rows are appended to results.csv after each chunk, and Ctrl-C stops
/// between chunks.
const CHUNK: usize = 8192;

/// Runs the sweep (or its shard) and writes its outputs (module docs). results.csv is
/// appended chunk by chunk in index order; an interrupted run (Ctrl-C, `stop_after`, a killed
/// process) keeps its finished rows and `resume` completes it. Per-delay analysis and plots
/// need every rollout: they are written by a complete unsharded run and by `sweep merge`.
pub fn run(sweep: &PiezoSweep, opts: &RunOptions) -> Result<Outcome, String> {
    let dir = &opts.out;
    let results = dir.join("results.csv");
    let nx = sweep.first_elements.len();
    let total = sweep.delays.len() * nx * sweep.gains.len();
    let (lo, hi) = opts.shard.map_or((0, total), |s| s.range(total));
    let mut kept: Vec<(String, Metrics)> = Vec::new();
    let mut previous = RunFacts::default();
    if results.exists() {
        if opts.force {
            remove_owned(dir)?;
        } else if opts.resume {
            for (k, (index, raw, m)) in read_results(&results)?.into_iter().enumerate() {
                if index != lo + k {
                    return Err(format!(
                        "{}: row {} has index {index}, expected {} (another shard?): cannot \
                         --resume",
                        results.display(),
                        k + 1,
                        lo + k
                    ));
                }
                kept.push((raw, m));
            }
            if lo + kept.len() > hi {
                return Err(format!(
                    "{}: more rows than this shard has rollouts: cannot --resume",
                    results.display()
                ));
            }
            previous = previous_facts(&dir.join("summary.json"));
        } else {
            return Err(format!(
                "{}: exists: use --resume to continue this sweep, or --force to start over",
                results.display()
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    // Rewrite results.csv as its complete rows (drops a torn last line).
    let mut text = format!("{RESULTS_HEADER}\n");
    for (raw, _) in &kept {
        text.push_str(raw);
        text.push('\n');
    }
    std::fs::write(&results, text).map_err(|e| format!("{}: {e}", results.display()))?;
    let t0 = Instant::now();
    let table = ConfigTable::build(&sweep.config, &sweep.first_elements)
        .map_err(|e| format!("{}: {e}", sweep.path.display()))?;
    let table_s = t0.elapsed().as_secs_f64();
    let rollouts = sweep.rollouts(&table);
    let kept_rows = kept
        .iter()
        .enumerate()
        .map(|(k, (raw, _))| (lo + k, raw.as_str()));
    check_rows(sweep, &table, &rollouts, kept_rows, &results)?;
    let mut pending = lo + kept.len()..hi;
    if let Some(k) = opts.stop_after {
        pending.end = pending.end.min(pending.start + k);
    }
    let gpu = if pending.is_empty() {
        None
    } else {
        select(opts.backend)?
    };
    let backend = gpu
        .as_ref()
        .map_or("cpu".to_string(), |c| c.info().to_string());
    let dt = sweep.config.dt_s;
    let bar = crate::batch::exec::progress_bar(opts.progress, pending.len() as u64, "piezo sweep");
    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .open(&results)
        .map_err(|e| format!("{}: {e}", results.display()))?;
    let t1 = Instant::now();
    let (mut ran, mut steps) = (0usize, 0usize);
    let mut metrics: Vec<Metrics> = kept.into_iter().map(|(_, m)| m).collect();
    let mut start = pending.start;
    while start < pending.end {
        if opts
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::SeqCst))
        {
            break;
        }
        let end = (start + CHUNK).min(pending.end);
        let part = &rollouts[start..end];
        let got = match gpu.as_ref() {
            Some(ctx) => run_gpu(ctx, &table, part, sweep.steps, &|n| bar.inc(n as u64))?,
            None => run_cpu(&table, part, sweep.steps, opts.threads, &|| bar.inc(1))?,
        };
        let mut text = String::new();
        for (k, m) in got.iter().enumerate() {
            let r = &rollouts[start + k];
            text.push_str(&csv_row(start + k, table.nodes[r.node].x_frac, r, dt, m));
            text.push('\n');
        }
        file.write_all(text.as_bytes())
            .and_then(|_| file.flush())
            .map_err(|e| format!("{}: {e}", results.display()))?;
        ran += got.len();
        steps += got.iter().map(|m| m.steps).sum::<usize>();
        metrics.extend(got);
        start = end;
    }
    bar.finish_and_clear();
    drop(file);
    let facts = RunFacts {
        wall_s: previous.wall_s + t1.elapsed().as_secs_f64(),
        table_s: previous.table_s + table_s,
        rollouts_run: previous.rollouts_run + ran,
        steps_run: previous.steps_run + steps,
    };
    let threads = if gpu.is_some() {
        serde_json::Value::Null
    } else {
        serde_json::json!(opts.threads.unwrap_or_else(rayon::current_num_threads))
    };
    let shard = opts.shard.map(|s| format!("{}/{}", s.index, s.count));
    let o = finish(
        sweep,
        dir,
        table,
        rollouts,
        metrics,
        (lo, hi),
        shard,
        backend,
        threads,
        facts,
    )?;
    Ok(Outcome { ran, ..o })
}

/// Writes summary.json (and, when `metrics` covers every rollout, the per-delay analysis and
/// the plots) from the rows of `range`.
#[allow(clippy::too_many_arguments)]
fn finish(
    sweep: &PiezoSweep,
    dir: &Path,
    table: ConfigTable,
    rollouts: Vec<Rollout>,
    metrics: Vec<Metrics>,
    (lo, hi): (usize, usize),
    shard: Option<String>,
    backend: String,
    threads: serde_json::Value,
    facts: RunFacts,
) -> Result<Outcome, String> {
    let dt = sweep.config.dt_s;
    let (nx, ng) = (table.nodes.len(), sweep.gains.len());
    let complete = metrics.len() == hi - lo;
    let all = complete && lo == 0 && hi == rollouts.len();
    let best = best_of(&metrics, 0..metrics.len()).map(|b| lo + b);
    // Per delay (complete runs only): the critical gains at the best x_p (quasi-polynomial
    // crossing analysis of the same modes) and the sweep's own boundary there.
    let best_node = best.map(|b| rollouts[b].node);
    let mut per_delay = Vec::new();
    if all {
        for (id, &d) in sweep.delays.iter().enumerate() {
            let range = id * nx * ng..(id + 1) * nx * ng;
            let b = best_of(&metrics, range.clone());
            let mut row = serde_json::json!({
                "delay_s": d as f64 * dt,
                "delay_samples": d,
                "best": b.map(|b| point(&table, &rollouts[b], &metrics[b])),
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
        "rollouts": rollouts.len(),
        "range": [lo, hi],
        "shard": shard,
        "rows": metrics.len(),
        "complete": complete,
        "wall_time_s": facts.wall_s,
        "table_time_s": facts.table_s,
        "rollouts_run": facts.rollouts_run,
        "steps_run": facts.steps_run,
        "rollouts_per_s": facts.rollouts_run as f64 / facts.wall_s.max(1e-9),
        "steps_per_s": facts.steps_run as f64 / facts.wall_s.max(1e-9),
        "threads": threads,
        "best": best.map(|b| point(&table, &rollouts[b], &metrics[b - lo])),
        "per_delay": per_delay,
    });
    let sp = dir.join("summary.json");
    std::fs::write(
        &sp,
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )
    .map_err(|e| format!("{}: {e}", sp.display()))?;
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
/// index order (byte-identical to the unsharded run's), then writes summary.json and, when
/// the rows cover the sweep, the per-delay analysis and the plots — as the arm sweeps' merge.
/// The sweep file is the one the shards' summary.json names. Run fields: wall time, table
/// time, rollouts and steps run are the shards' sums; threads the most of theirs.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Outcome, String> {
    if dirs.is_empty() {
        return Err("sweep merge needs at least one shard directory".into());
    }
    let mut sweep_file: Option<String> = None;
    let mut facts = RunFacts::default();
    let mut threads = serde_json::Value::Null;
    let mut backend: Option<String> = None;
    let mut all: Vec<(usize, String, Metrics)> = Vec::new();
    for d in dirs {
        let sp = d.join("summary.json");
        let v: serde_json::Value = std::fs::read_to_string(&sp)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
            .map_err(|e| format!("{}: {e}", sp.display()))?;
        let f = v["sweep_file"]
            .as_str()
            .ok_or_else(|| format!("{}: key 'sweep_file' missing", sp.display()))?
            .to_string();
        match &sweep_file {
            None => sweep_file = Some(f),
            Some(s) if *s != f => {
                return Err(format!(
                    "{}: key 'sweep_file': {f} differs from the other shards' {s}",
                    sp.display()
                ));
            }
            _ => {}
        }
        let p = previous_facts(&sp);
        facts.wall_s += p.wall_s;
        facts.table_s += p.table_s;
        facts.rollouts_run += p.rollouts_run;
        facts.steps_run += p.steps_run;
        if v["threads"].as_u64() > threads.as_u64() {
            threads = v["threads"].clone();
        }
        if let Some(b) = v["backend"].as_str()
            && backend.is_none()
        {
            backend = Some(b.to_string());
        }
        all.extend(read_results(&d.join("results.csv"))?);
    }
    let sweep_file = sweep_file.unwrap_or_default();
    let sweep = PiezoSweep::load(Path::new(&sweep_file))?;
    all.sort_by_key(|r| r.0);
    for w in all.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(format!(
                "{}: rollout {} appears in more than one shard",
                out.display(),
                w[0].0
            ));
        }
    }
    let table = ConfigTable::build(&sweep.config, &sweep.first_elements)
        .map_err(|e| format!("{}: {e}", sweep.path.display()))?;
    let rollouts = sweep.rollouts(&table);
    let total = rollouts.len();
    let rows = all.iter().map(|r| (r.0, r.1.as_str()));
    check_rows(&sweep, &table, &rollouts, rows, out)?;
    if out.join("results.csv").exists() && !dirs.iter().any(|d| d == out) {
        remove_owned(out)?;
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let rp = out.join("results.csv");
    let mut text = format!("{RESULTS_HEADER}\n");
    for (_, raw, _) in &all {
        text.push_str(raw);
        text.push('\n');
    }
    std::fs::write(&rp, text).map_err(|e| format!("{}: {e}", rp.display()))?;
    // The rows must be one contiguous block from 0 for the summary of a whole sweep; any
    // other cover is summarized as incomplete over its first contiguous run of indices.
    let cover = all
        .iter()
        .enumerate()
        .take_while(|(k, r)| r.0 == *k)
        .count();
    let whole = cover == all.len();
    let metrics: Vec<Metrics> = all.into_iter().take(cover).map(|r| r.2).collect();
    let mut o = finish(
        &sweep,
        out,
        table,
        rollouts,
        metrics,
        (0, total),
        None,
        backend.unwrap_or_else(|| "cpu".into()),
        threads,
        facts,
    )?;
    o.complete = o.complete && whole;
    Ok(o)
}

fn json_num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::json!(format!("{v}"))
    }
}

fn point(table: &ConfigTable, r: &Rollout, m: &Metrics) -> serde_json::Value {
    serde_json::json!({
        "x_frac": table.nodes[r.node].x_frac,
        "gain": r.gain,
        "delay_samples": r.delay_samples,
        "j1": m.j1,
        "j2": m.j2,
    })
}

/// The stable rollout of smallest J1 in `range` (first on ties).
pub fn best_of(metrics: &[Metrics], range: std::ops::Range<usize>) -> Option<usize> {
    let mut best: Option<usize> = None;
    for i in range {
        let m = &metrics[i];
        if m.stable && m.j1.is_finite() && best.is_none_or(|b| m.j1 < metrics[b].j1) {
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
) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    let dt = sweep.config.dt_s;
    let (nx, ng) = (table.nodes.len(), sweep.gains.len());
    let xs: Vec<f64> = table.nodes.iter().map(|n| n.x_frac).collect();
    let gname = match sweep.piezo.law {
        Law::P => "K_c [V/strain]",
        Law::Rate => "K_r [V·s/strain]",
        Law::Ppf => "g [V/strain]",
    };
    for (id, &d) in sweep.delays.iter().enumerate() {
        let z: Vec<f64> = (0..nx * ng)
            .map(|k| {
                let m = &metrics[id * nx * ng + k];
                if m.stable { m.j1 } else { f64::INFINITY }
            })
            .collect();
        let p = dir.join(format!("j1_delay_{id}.png"));
        heatmap(
            &p,
            &format!(
                "J1 ({} law), τ_d = {:.2} ms ({d} samples); grey: unstable",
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
                if m.stable && best.is_none_or(|b| m.j1 < metrics[b].j1) {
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
        title: "best patch position (smallest J1 among stable) per gain".into(),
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
    write_png(&p, &fig).map_err(|e| e.to_string())?;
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
        write_png(&p, &fig).map_err(|e| e.to_string())?;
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
) -> Result<(), String> {
    use crate::output::charts::{ensure_font, font, ramp};
    use plotters::prelude::*;
    ensure_font()?;
    let e = |x: &dyn std::fmt::Display| format!("{}: {x}", path.display());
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

/// `flexarm sweep FILE` for a piezo sweep file (the hook of `cli::sweep`): runs it (or its
/// shard, or resumes it) and prints the summary. Exit status 130 when `cancel` was set
/// (the command line sets it on Ctrl-C; `--resume` continues).
#[allow(clippy::too_many_arguments)]
pub fn execute_cli(
    file: &Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
    backend: Backend,
    quiet: bool,
    force: bool,
    resume: bool,
    shard: Option<Shard>,
    stop_after: Option<usize>,
    cancel: Arc<AtomicBool>,
) -> Result<std::process::ExitCode, String> {
    if threads == Some(0) {
        return Err("--threads: must be ≥ 1".into());
    }
    let sweep = PiezoSweep::load(file)?;
    let out = out.unwrap_or_else(|| {
        Path::new("out").join(
            file.file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "sweep_piezo".into()),
        )
    });
    let total = sweep.first_elements.len() * sweep.gains.len() * sweep.delays.len();
    eprintln!(
        "piezo sweep {}: {} positions × {} gains × {} delays = {total} rollouts of {} steps{} → {}",
        file.display(),
        sweep.first_elements.len(),
        sweep.gains.len(),
        sweep.delays.len(),
        sweep.steps,
        shard.map_or(String::new(), |s| {
            let (lo, hi) = s.range(total);
            format!(" (shard {}/{}: {lo}..{hi})", s.index, s.count)
        }),
        out.display()
    );
    let o = run(
        &sweep,
        &RunOptions {
            out,
            threads,
            backend,
            progress: !quiet,
            force,
            resume,
            shard,
            stop_after,
            cancel: Some(cancel.clone()),
        },
    )?;
    report(&o, sweep.config.dt_s);
    Ok(if cancel.load(Ordering::SeqCst) && !o.complete {
        std::process::ExitCode::from(130)
    } else {
        std::process::ExitCode::SUCCESS
    })
}

/// `flexarm sweep merge DIR… --out DIR` for piezo shards ([`merge`]), printing the summary.
pub fn merge_cli(dirs: &[PathBuf], out: &Path) -> Result<(), String> {
    let o = merge(dirs, out)?;
    report(&o, o.summary["dt_s"].as_f64().unwrap_or(0.0));
    Ok(())
}

fn report(o: &Outcome, dt: f64) {
    let (lo, hi) = o.range;
    println!(
        "{} of {} rollouts ({}) on {}; ran {} in {:.2} s ({:.3e} steps/s; modal tables {:.2} s)",
        o.metrics.len(),
        hi - lo,
        if o.complete { "complete" } else { "INCOMPLETE" },
        o.backend,
        o.ran,
        o.wall_s,
        o.summary["steps_per_s"].as_f64().unwrap_or(0.0),
        o.table_s
    );
    if let Some(b) = o.best {
        let r = &o.rollouts[b];
        let m = &o.metrics[b - lo];
        println!(
            "  best J1 = {:.4} (J2 = {:.4}) at x_p/l_b = {:.4}, gain = {:.4e}, τ_d = {:.2} ms",
            m.j1,
            m.j2,
            o.table.nodes[r.node].x_frac,
            r.gain,
            r.delay_samples as f64 * dt * 1e3
        );
    } else {
        println!("  best: none (no stable rollout)");
    }
    for f in &o.files {
        println!("wrote {}", f.display());
    }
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
            (
                "to = 1.8e-3, points = 10",
                "to = -1.8e-3, points = 10",
                "grid.delay_s",
            ),
            ("points = 100 }", "points = 0 }", "grid.gain.points"),
            ("max = 1.0 }", "max = -1.0 }", "grid.x_frac"),
            ("zeta = 0.01", "zeta = -0.01", "piezo.zeta"),
            ("kind = \"piezo\"", "kind = \"arm\"", "kind"),
        ] {
            assert!(base.contains(from), "{from}");
            let p = write("bad_piezo.toml", &base.replacen(from, to, 1));
            let e = PiezoSweep::load(&p).unwrap_err();
            assert!(
                e.contains("bad_piezo.toml") && e.contains(key),
                "{from} → {to}: {e}"
            );
        }
        let p = write("bad_flp.toml", &base.replace("flp_beam.toml", "nope.toml"));
        let e = PiezoSweep::load(&p).unwrap_err();
        assert!(
            e.contains("piezo.flp_file") && e.contains("nope.toml"),
            "{e}"
        );
    }
}
