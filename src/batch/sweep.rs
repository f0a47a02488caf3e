//! Sweep files, the sweep run, `results.csv`, `summary.json`, shards, resume and merge.
//!
//! ```toml
//! base = "trlfj_swarm.toml"                 # scenario, relative to this file
//! [grid]                                     # full factorial over these
//! "controller.alpha" = { linspace = [0.0, 60.0, 7] }  # or { values = [...] },
//!                                                      # { logspace = [lo, hi, n] }
//! "controller.beta[0]" = { values = [10.0, 20.0, 40.0] }
//! [monte_carlo]                              # per grid point, seeded
//! samples = 200
//! seed = 7
//! "robot.joints.shoulder.stiffness" = { normal = { mean_scale = 1.0, std_scale = 0.1 } }
//! "plant.true_friction.elbow.scale" = { uniform = [0.7, 1.3] }
//! [objectives]
//! minimize = ["tip.max_err_m", "joints.shoulder.max_abs_err_rad"]
//! robust = "worst"                           # or "mean", "cvar95"
//! report = ["mean"]                          # optional: further aggregates in summary.json
//! [trajectories]                             # optional: each rollout's decimated trajectory
//! every = 10                                 # control instants → trajectories/rollout_<i>.csv
//! ```
//!
//! * `linspace = [lo, hi, n]`: n equally spaced values from lo to hi (both included);
//!   `logspace = [lo, hi, n]`: n geometrically spaced values from lo to hi (both > 0,
//!   the values themselves, not exponents); `values = [...]` (or a plain array): as given.
//! * Grid points are the full factorial of the grid keys in the order the file lists them,
//!   the first key varying slowest (row-major). Without `[grid]` there is one grid point.
//! * Rollout index = grid_point × samples + sample (samples = 1 without `[monte_carlo]`).
//! * `--shard i/N` runs the contiguous block of indices [⌊i·R/N⌋, ⌊(i+1)·R/N⌋) of the R
//!   rollouts.
//! * `results.csv`: one row per rollout in index order: `index, grid_point, sample, seed,
//!   <each varied path>, <each metric (sorted names)>, stable, unstable_t_s,
//!   unstable_joint`; numbers in Rust's shortest round-trip `{}` form, no wall-clock data:
//!   the same sweep gives a byte-identical file whatever the threads, shards or
//!   interruptions. `seed` is the RNG seed of the MC sample (empty without
//!   `[monte_carlo]`).
//! * `summary.json`: per grid point the robust aggregate of each objective over its MC
//!   samples (null when +inf, i.e. some sample unstable or lacking the metric) and the count
//!   of unstable samples (and, under `stable_only`, the same aggregates over the samples with
//!   a finite value); the best grid point per objective (only grid points with every
//!   sample done, finite aggregate, lowest index on ties); the Pareto front over the
//!   objectives' robust aggregates (grid points with every sample done and every aggregate
//!   finite). The run fields `threads`, `wall_time_s`, `rollouts_run`, `steps_run`
//!   (summed over the invocations of a resumed sweep and over merged shards),
//!   `rollouts_per_s`, `steps_per_s` describe the invocation(s), everything else depends
//!   on the sweep only.

use super::aggregate::{Robust, aggregate, pareto_front};
pub use super::engine::Shard;
use super::engine::{self, EngineError, Exec, Family, RunFacts};
use super::exec::{ExecOptions, run_jobs};
use super::montecarlo::{
    Distribution, McError, parse_distribution, sample_seed, sample_values, samples_and_seed,
};
use super::params::{BaseScenario, ParamPath};
use super::rollout::{RolloutRecord, metric_names};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Error of a sweep; every message names the file and, where there is one, the key.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file is wrong.
    #[error("{file}: key '{key}': {message}")]
    Spec {
        /// Sweep file.
        file: String,
        /// Key in it.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The base scenario is wrong.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// The `base` key names no scenario, or a scenario that does not load.
    #[error(transparent)]
    Base(#[from] super::params::BaseError),
    /// Reading or writing an output failed, or an output directory is in the way.
    #[error("{file}: {message}")]
    Output {
        /// File or directory.
        file: String,
        /// What went wrong.
        message: String,
    },
    /// A chart could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] crate::output::plot::PlotError),
    /// A rollout failed (invalid values, controller not buildable…).
    #[error(
        "{file}: rollout {index} (grid point {grid_point}, sample {sample}; {values}): {message}"
    )]
    Rollout {
        /// Sweep file.
        file: String,
        /// Rollout index.
        index: usize,
        /// Grid point.
        grid_point: usize,
        /// MC sample.
        sample: usize,
        /// The values set, `path = value, …`.
        values: String,
        /// What went wrong.
        message: String,
    },
}

/// One grid axis: a path and its values.
#[derive(Debug, Clone)]
pub struct GridAxis {
    /// The parameter.
    pub path: ParamPath,
    /// Its values, in order.
    pub values: Vec<f64>,
}

/// The `[monte_carlo]` section.
#[derive(Debug, Clone)]
pub struct MonteCarlo {
    /// Samples per grid point, ≥ 1.
    pub samples: usize,
    /// Seed of the sweep.
    pub seed: u64,
    /// Uncertain parameters in file order.
    pub dists: Vec<(ParamPath, Distribution)>,
}

/// A loaded, validated sweep file.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// The sweep file as given.
    pub file: PathBuf,
    /// Its canonical absolute path (recorded in summary.json, used by `sweep merge`).
    pub file_abs: PathBuf,
    /// `base` as written in the file.
    pub base_key: String,
    /// The base scenario.
    pub base: BaseScenario,
    /// Grid axes in file order (the first varies slowest).
    pub grid: Vec<GridAxis>,
    /// Monte Carlo section.
    pub monte_carlo: Option<MonteCarlo>,
    /// Objective metric names.
    pub objectives: Vec<String>,
    /// Robust aggregate used for best points and the Pareto front.
    pub robust: Robust,
    /// Further aggregates reported in summary.json.
    pub report: Vec<Robust>,
    /// Metric columns of results.csv (sorted).
    pub metrics: Vec<String>,
    /// Notes for the user (e.g. a compensator that follows the varied true friction).
    pub notes: Vec<String>,
    /// `[trajectories] every = K`: write each rollout's trajectory, every K control
    /// instants, to `trajectories/rollout_<index>.csv` (the `timeseries.csv` columns).
    pub trajectory_every: Option<usize>,
}

pub(crate) fn keys_in_file_order(text: &str, section: &str, t: &toml::Table) -> Vec<String> {
    #[derive(serde::Deserialize)]
    struct Order {
        #[serde(default)]
        grid: BTreeMap<toml::Spanned<String>, toml::Value>,
        #[serde(default)]
        monte_carlo: BTreeMap<toml::Spanned<String>, toml::Value>,
    }
    let mut keys: Vec<String> = t.keys().cloned().collect();
    if let Ok(o) = toml::from_str::<Order>(text) {
        let m = if section == "grid" {
            o.grid
        } else {
            o.monte_carlo
        };
        let mut spans: Vec<(usize, String)> = m
            .keys()
            .map(|k| (k.span().start, k.get_ref().clone()))
            .collect();
        spans.sort();
        if spans.len() == keys.len() {
            keys = spans.into_iter().map(|(_, k)| k).collect();
        }
    }
    keys
}

fn finite(v: &toml::Value, file: &str, key: &str) -> Result<f64, SweepError> {
    let err = |m: String| SweepError::Spec {
        file: file.into(),
        key: key.into(),
        message: m,
    };
    let x = match v {
        toml::Value::Integer(i) => *i as f64,
        toml::Value::Float(f) => *f,
        o => return Err(err(format!("expected a number, found a {}", o.type_str()))),
    };
    if !x.is_finite() {
        return Err(err(format!("{x} is not a finite number")));
    }
    Ok(x)
}

/// The values of a grid axis: `{ values = [...] }` (or a plain list), `{ linspace = [lo, hi,
/// n] }`, `{ logspace = [lo, hi, n] }`; errors name `file` and `key`.
pub fn grid_values(v: &toml::Value, file: &str, key: &str) -> Result<Vec<f64>, SweepError> {
    let err = |m: String| SweepError::Spec {
        file: file.into(),
        key: key.into(),
        message: m,
    };
    let list = |a: &[toml::Value]| -> Result<Vec<f64>, SweepError> {
        if a.is_empty() {
            return Err(err("empty list of values".into()));
        }
        a.iter().map(|x| finite(x, file, key)).collect()
    };
    let range = |body: &toml::Value, what: &str| -> Result<(f64, f64, usize), SweepError> {
        let a = body
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| err(format!("{what}: expected [lo, hi, n]")))?;
        let lo = finite(&a[0], file, key)?;
        let hi = finite(&a[1], file, key)?;
        let n = match &a[2] {
            toml::Value::Integer(n) if *n >= 0 => *n as usize,
            _ => return Err(err(format!("{what}: n must be a whole number ≥ 1"))),
        };
        if n == 0 {
            return Err(err(format!("{what}: empty range (n = 0)")));
        }
        if lo > hi {
            return Err(err(format!(
                "{what}: reversed range [{lo}, {hi}] (lo > hi)"
            )));
        }
        if n > 1_000_000 {
            return Err(err(format!("{what}: n = {n} is more than 1e6 values")));
        }
        Ok((lo, hi, n))
    };
    match v {
        toml::Value::Array(a) => list(a),
        toml::Value::Table(t) if t.len() == 1 => {
            let (kind, body) = t.iter().next().expect("one entry");
            match kind.as_str() {
                "values" => list(
                    body.as_array()
                        .ok_or_else(|| err("values: expected an array".into()))?,
                ),
                "linspace" => {
                    let (lo, hi, n) = range(body, "linspace")?;
                    Ok((0..n)
                        .map(|i| {
                            if n == 1 {
                                lo
                            } else if i + 1 == n {
                                hi
                            } else {
                                lo + (hi - lo) * i as f64 / (n - 1) as f64
                            }
                        })
                        .collect())
                }
                "logspace" => {
                    let (lo, hi, n) = range(body, "logspace")?;
                    if lo <= 0.0 {
                        return Err(err(format!("logspace: bounds must be > 0 (lo = {lo})")));
                    }
                    let (a, b) = (lo.ln(), hi.ln());
                    Ok((0..n)
                        .map(|i| {
                            if n == 1 {
                                lo
                            } else if i + 1 == n {
                                hi
                            } else {
                                (a + (b - a) * i as f64 / (n - 1) as f64).exp()
                            }
                        })
                        .collect())
                }
                other => Err(err(format!(
                    "unknown grid form '{other}' (values, linspace, logspace)"
                ))),
            }
        }
        _ => Err(err(
            "expected { values = [...] }, { linspace = [lo, hi, n] } or { logspace = [lo, hi, n] }"
                .into(),
        )),
    }
}

impl SweepSpec {
    /// Loads and validates a sweep file and its base scenario. Every error names the file
    /// and the key; nothing is written.
    pub fn load(path: &Path) -> Result<SweepSpec, SweepError> {
        let file = path.display().to_string();
        let spec_err = |key: &str, m: String| SweepError::Spec {
            file: file.clone(),
            key: key.into(),
            message: m,
        };
        let mut head = [0u8; 64];
        let n = std::fs::File::open(path)
            .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
            .unwrap_or(0);
        if let Some(kind) = engine::other_file_kind(&String::from_utf8_lossy(&head[..n]), None) {
            return Err(SweepError::Output {
                file: file.clone(),
                message: engine::wants_a_sweep_file(kind),
            });
        }
        // Bounded read (size cap, UTF-8 with position) shared with scenario files.
        let text = crate::scenario::read_toml_file(path).map_err(|e| SweepError::Output {
            file: file.clone(),
            // The error names the file already; keep it once.
            message: e.detail(&file),
        })?;
        let parsed = toml::from_str::<toml::Table>(&text);
        if let Some(kind) = engine::other_file_kind(&text, parsed.as_ref().ok()) {
            return Err(SweepError::Output {
                file: file.clone(),
                message: engine::wants_a_sweep_file(kind),
            });
        }
        let top: toml::Table = parsed.map_err(|e| SweepError::Spec {
            file: file.clone(),
            key: "(syntax)".into(),
            message: crate::model::input::clip_lines(e.to_string().trim_end(), 200),
        })?;
        for k in top.keys() {
            if ![
                "base",
                "grid",
                "monte_carlo",
                "objectives",
                "trajectories",
                "name",
                "description",
            ]
            .contains(&k.as_str())
            {
                return Err(spec_err(
                    k,
                    "unknown key (base, grid, monte_carlo, objectives, trajectories, name, \
                     description)"
                        .into(),
                ));
            }
        }
        let base_key = top
            .get("base")
            .and_then(|v| v.as_str())
            .ok_or_else(|| spec_err("base", "missing: the base scenario file (a string)".into()))?
            .to_string();
        let base = super::params::load_base(path, &base_key)?;
        let check = |p: &ParamPath, key: &str| -> Result<(), SweepError> {
            base.check_path(p).map_err(|m| spec_err(key, m.to_string()))
        };
        let mut grid = Vec::new();
        if let Some(g) = top.get("grid") {
            let t = g
                .as_table()
                .ok_or_else(|| spec_err("grid", "expected a table".into()))?;
            for k in keys_in_file_order(&text, "grid", t) {
                let key = format!("grid.\"{k}\"");
                let p = ParamPath::parse(&k).map_err(|m| spec_err(&key, m.to_string()))?;
                check(&p, &key)?;
                let values = grid_values(&t[&k], &file, &key)?;
                grid.push(GridAxis { path: p, values });
            }
        }
        let mut monte_carlo = None;
        if let Some(m) = top.get("monte_carlo") {
            let t = m
                .as_table()
                .ok_or_else(|| spec_err("monte_carlo", "expected a table".into()))?;
            let (samples, seed) = samples_and_seed(t).map_err(|e| match e {
                McError::Count { key, why } => spec_err(key, why),
                e => spec_err("monte_carlo", e.to_string()),
            })?;
            let mut dists = Vec::new();
            for k in keys_in_file_order(&text, "monte_carlo", t) {
                if k == "samples" || k == "seed" {
                    continue;
                }
                let key = format!("monte_carlo.\"{k}\"");
                let p = ParamPath::parse(&k).map_err(|m| spec_err(&key, m.to_string()))?;
                check(&p, &key)?;
                if grid.iter().any(|a| a.path.resolved() == p.resolved()) {
                    return Err(spec_err(&key, "is also a grid key".into()));
                }
                let d =
                    parse_distribution(&t[&k], &k).map_err(|m| spec_err(&key, m.to_string()))?;
                dists.push((p, d));
            }
            sample_values(&dists, &base, seed, 0)
                .map_err(|m| spec_err("monte_carlo", m.to_string()))?;
            monte_carlo = Some(MonteCarlo {
                samples,
                seed,
                dists,
            });
        }
        let metrics = metric_names(&base.scenario);
        let mut objectives = vec!["tip.max_err_m".to_string()];
        let mut robust = Robust::Worst;
        let mut report = Vec::new();
        if let Some(o) = top.get("objectives") {
            let t = o
                .as_table()
                .ok_or_else(|| spec_err("objectives", "expected a table".into()))?;
            for k in t.keys() {
                if !["minimize", "robust", "report"].contains(&k.as_str()) {
                    return Err(spec_err(
                        &format!("objectives.{k}"),
                        "unknown key (minimize, robust, report)".into(),
                    ));
                }
            }
            if let Some(m) = t.get("minimize") {
                let a = m.as_array().ok_or_else(|| {
                    spec_err(
                        "objectives.minimize",
                        "expected a list of metric names".into(),
                    )
                })?;
                objectives.clear();
                for v in a {
                    let name = v.as_str().ok_or_else(|| {
                        spec_err("objectives.minimize", "metric names are strings".into())
                    })?;
                    if !metrics.iter().any(|m| m == name) {
                        let mut near: Vec<(f64, &String)> = metrics
                            .iter()
                            .map(|m| (strsim::jaro_winkler(name, m), m))
                            .collect();
                        near.sort_by(|a, b| b.0.total_cmp(&a.0));
                        return Err(spec_err(
                            "objectives.minimize",
                            format!(
                                "unknown metric '{name}'; nearest: {} (all: {})",
                                near.iter()
                                    .take(3)
                                    .map(|x| x.1.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", "),
                                metrics.join(", ")
                            ),
                        ));
                    }
                    if !objectives.iter().any(|o| o == name) {
                        objectives.push(name.to_string());
                    }
                }
                if objectives.is_empty() {
                    return Err(spec_err("objectives.minimize", "empty list".into()));
                }
            }
            let parse_robust = |v: &toml::Value, key: &str| -> Result<Robust, SweepError> {
                v.as_str().and_then(Robust::parse).ok_or_else(|| {
                    spec_err(
                        key,
                        format!("unknown robust aggregate {v} (worst, mean, cvar95)"),
                    )
                })
            };
            if let Some(r) = t.get("robust") {
                robust = parse_robust(r, "objectives.robust")?;
            }
            if let Some(r) = t.get("report") {
                let a = r.as_array().ok_or_else(|| {
                    spec_err("objectives.report", "expected a list of aggregates".into())
                })?;
                for v in a {
                    let x = parse_robust(v, "objectives.report")?;
                    if x != robust && !report.contains(&x) {
                        report.push(x);
                    }
                }
            }
        }
        let mut notes = Vec::new();
        let varied: Vec<&ParamPath> = grid
            .iter()
            .map(|a| &a.path)
            .chain(
                monte_carlo
                    .iter()
                    .flat_map(|m| m.dists.iter().map(|d| &d.0)),
            )
            .collect();
        for p in &varied {
            let s = p.segments();
            if s.len() >= 3 && s[0].key == "plant" && s[1].key == "true_friction" {
                let j = &s[2].key;
                if !base.scenario.spec.plant.model_friction.contains_key(j) {
                    let n = format!(
                        "note: {file}: '{p}' varies the plant's true friction of joint '{j}', \
                         and the base scenario does not pin [plant.model_friction.{j}], so the \
                         compensator's assumed friction follows it (it knows the true friction); \
                         set e.g. [plant.model_friction.{j}] preset = \"…\" for a robust study"
                    );
                    if !notes.contains(&n) {
                        notes.push(n);
                    }
                }
            }
        }
        let mut trajectory_every = None;
        if let Some(t) = top.get("trajectories") {
            let t = t
                .as_table()
                .ok_or_else(|| spec_err("trajectories", "expected a table".into()))?;
            for k in t.keys() {
                if k != "every" {
                    return Err(spec_err(
                        &format!("trajectories.{k}"),
                        "unknown key (every)".into(),
                    ));
                }
            }
            match t.get("every").map(|v| v.as_integer()) {
                Some(Some(e)) if e >= 1 => trajectory_every = Some(e as usize),
                Some(_) => {
                    return Err(spec_err(
                        "trajectories.every",
                        format!(
                            "{} must be a whole number ≥ 1 of control instants",
                            t["every"]
                        ),
                    ));
                }
                None => return Err(spec_err("trajectories.every", "missing".into())),
            }
        }
        let file_abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        Ok(SweepSpec {
            trajectory_every,
            file: path.to_path_buf(),
            file_abs,
            base_key,
            base,
            grid,
            monte_carlo,
            objectives,
            robust,
            report,
            metrics,
            notes,
        })
    }

    /// Number of grid points (1 without a grid).
    pub fn grid_points(&self) -> usize {
        self.grid.iter().map(|a| a.values.len()).product()
    }

    /// MC samples per grid point (1 without `[monte_carlo]`).
    pub fn samples(&self) -> usize {
        self.monte_carlo.as_ref().map_or(1, |m| m.samples)
    }

    /// Total rollouts: grid points × samples.
    pub fn rollouts(&self) -> usize {
        self.grid_points() * self.samples()
    }

    /// The grid values of grid point `g` (first axis slowest).
    pub fn grid_values(&self, g: usize) -> Vec<(ParamPath, f64)> {
        let mut rest = g;
        let mut idx = vec![0; self.grid.len()];
        for (k, a) in self.grid.iter().enumerate().rev() {
            idx[k] = rest % a.values.len();
            rest /= a.values.len();
        }
        self.grid
            .iter()
            .zip(idx)
            .map(|(a, i)| (a.path.clone(), a.values[i]))
            .collect()
    }

    /// Grid point and sample of a rollout index.
    pub fn split_index(&self, index: usize) -> (usize, usize) {
        (index / self.samples(), index % self.samples())
    }

    /// Every value a rollout sets: its grid point's, then its MC sample's.
    pub fn rollout_values(&self, index: usize) -> Result<Vec<(ParamPath, f64)>, McError> {
        let (g, s) = self.split_index(index);
        let mut v = self.grid_values(g);
        if let Some(m) = &self.monte_carlo {
            v.extend(sample_values(&m.dists, &self.base, m.seed, s)?);
        }
        Ok(v)
    }

    /// The varied paths: grid keys, then MC keys.
    pub fn varied(&self) -> Vec<&ParamPath> {
        self.grid
            .iter()
            .map(|a| &a.path)
            .chain(
                self.monte_carlo
                    .iter()
                    .flat_map(|m| m.dists.iter().map(|d| &d.0)),
            )
            .collect()
    }

    /// Header of results.csv.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["index", "grid_point", "sample", "seed"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        h.extend(self.varied().iter().map(|p| p.as_str().to_string()));
        h.extend(self.metrics.iter().cloned());
        h.extend(["stable", "unstable_t_s", "unstable_joint"].map(String::from));
        h
    }

    /// The results.csv fields of a rollout, in [`SweepSpec::header`] order.
    pub fn row_fields(
        &self,
        index: usize,
        values: &[(ParamPath, f64)],
        r: &RolloutRecord,
    ) -> Vec<String> {
        let (g, s) = self.split_index(index);
        let mut f: Vec<String> = vec![index.to_string(), g.to_string(), s.to_string()];
        f.push(
            self.monte_carlo
                .as_ref()
                .map_or(String::new(), |m| sample_seed(m.seed, s).to_string()),
        );
        f.extend(values.iter().map(|(_, v)| format!("{v}")));
        for m in &self.metrics {
            f.push(r.metrics.get(m).map_or(String::new(), |v| format!("{v}")));
        }
        f.push(r.stable.to_string());
        f.push(r.unstable_t_s.map_or(String::new(), |t| format!("{t}")));
        f.push(r.unstable_joint.clone().unwrap_or_default());
        f
    }

    /// The results.csv row of a rollout as written (no trailing newline).
    pub fn csv_row(&self, index: usize, values: &[(ParamPath, f64)], r: &RolloutRecord) -> String {
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        let _ = w.write_record(self.row_fields(index, values, r));
        let bytes = w.into_inner().unwrap_or_default();
        String::from_utf8_lossy(&bytes)
            .trim_end_matches('\n')
            .to_string()
    }

    /// Checks that every grid point (nominal plant) and every MC sample (at grid point 0)
    /// gives a valid scenario; the error names the rollout, the paths and the values.
    pub fn prevalidate(&self) -> Result<(), SweepError> {
        let s = self.samples();
        let check = |index: usize, values: Vec<(ParamPath, f64)>| -> Result<(), SweepError> {
            self.base
                .scenario_with(&values)
                .map(|_| ())
                .map_err(|e| self.rollout_error(index, &values, e.to_string()))
        };
        for g in 0..self.grid_points() {
            check(g * s, self.grid_values(g))?;
        }
        if self.monte_carlo.is_some() {
            for k in 0..s {
                let v = self
                    .rollout_values(k)
                    .map_err(|m| self.rollout_error(k, &[], m))?;
                check(k, v)?;
            }
        }
        Ok(())
    }

    fn rollout_error(
        &self,
        index: usize,
        values: &[(ParamPath, f64)],
        m: impl std::fmt::Display,
    ) -> SweepError {
        let (g, s) = self.split_index(index);
        SweepError::Rollout {
            file: self.file.display().to_string(),
            index,
            grid_point: g,
            sample: s,
            values: values
                .iter()
                .map(|(p, v)| format!("{p} = {v}"))
                .collect::<Vec<_>>()
                .join(", "),
            message: m.to_string(),
        }
    }
}

/// Options of a sweep run.
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Worker threads (None: all CPUs).
    pub threads: Option<usize>,
    /// Continue an interrupted sweep in `out` (skip the rows present; the header must match).
    pub resume: bool,
    /// Start over: remove the outputs of a previous sweep in `out`.
    pub force: bool,
    /// Run only this block of the rollout indices.
    pub shard: Option<Shard>,
    /// Stop after this many rollouts of this invocation (tests; `--stop-after`).
    pub stop_after: Option<usize>,
    /// Progress bar on stderr.
    pub progress: bool,
    /// Cancellation flag (Ctrl-C): no new rollouts start once it is set.
    pub cancel: Option<Arc<AtomicBool>>,
    /// Run the rollouts on this GPU context (`--backend`, [`super::gpu::select`]); None: the
    /// CPU threads.
    pub gpu: Option<Arc<super::gpu::GpuContext>>,
}

/// What a sweep run or merge did.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// Output directory.
    pub out: PathBuf,
    /// Rows in results.csv.
    pub rows: usize,
    /// Rollouts this invocation ran.
    pub ran: usize,
    /// Every rollout of the (shard's) range is in results.csv.
    pub complete: bool,
    /// summary.json as written.
    pub summary: Value,
    /// Files written.
    pub files: Vec<PathBuf>,
}

fn io_err(file: &Path, e: impl std::fmt::Display) -> SweepError {
    SweepError::Output {
        file: file.display().to_string(),
        message: e.to_string(),
    }
}

impl SweepSpec {
    fn engine_err(&self, e: EngineError) -> SweepError {
        match e {
            EngineError::Output { file, message } => SweepError::Output { file, message },
            EngineError::Block { first, message } => SweepError::Output {
                file: self.file.display().to_string(),
                message: format!("rollouts from {first}: {message}"),
            },
            EngineError::Job { index, message } => {
                let values = self.rollout_values(index).unwrap_or_default();
                self.rollout_error(index, &values, message)
            }
        }
    }
}

/// The arm family of the batch engine: rollouts of a base scenario with grid and Monte Carlo
/// values set, on the CPU threads or a GPU context.
pub struct ArmFamily<'a> {
    /// The sweep.
    pub spec: &'a SweepSpec,
    /// The GPU context the rollouts run on (None: the CPU threads).
    pub gpu: Option<Arc<super::gpu::GpuContext>>,
}

impl Family for ArmFamily<'_> {
    type Job = Vec<(ParamPath, f64)>;
    type Record = RolloutRecord;
    type Error = super::job::RolloutError;

    fn rollouts(&self) -> usize {
        self.spec.rollouts()
    }

    fn header(&self) -> Vec<String> {
        self.spec.header()
    }

    fn job(&self, index: usize) -> Result<Self::Job, Self::Error> {
        Ok(self.spec.rollout_values(index)?)
    }

    fn run_block(
        &self,
        jobs: &[(usize, Self::Job)],
        exec: &Exec<'_>,
        done: &mut dyn FnMut(usize, Result<RolloutRecord, Self::Error>),
    ) -> Result<(), Self::Error> {
        let opts = ExecOptions {
            gpu: self.gpu.clone(),
            threads: Some(exec.threads),
            progress: false,
            cancel: Some(exec.cancel.clone()),
            label: String::new(),
            trajectory_every: self.spec.trajectory_every,
        };
        run_jobs(&self.spec.base, jobs, &opts, |i, r| {
            (exec.tick)(1);
            done(i, r)
        });
        Ok(())
    }

    fn row(&self, index: usize, job: &Self::Job, r: &RolloutRecord) -> Vec<String> {
        self.spec.row_fields(index, job, r)
    }

    fn steps(&self, r: &RolloutRecord) -> usize {
        r.steps
    }

    fn side_output(&self, dir: &Path, index: usize, r: &RolloutRecord) -> Result<(), EngineError> {
        if let Some(t) = &r.trajectory {
            let p = dir
                .join("trajectories")
                .join(format!("rollout_{index}.csv"));
            crate::scenario::report::write_timeseries(&p, t)
                .map_err(|e| super::engine::io_err(&p, e))?;
        }
        Ok(())
    }

    fn owns(&self, name: &str) -> bool {
        name == "pareto.png"
            || (name.starts_with("best_") && name.ends_with(".toml"))
            || ((name.starts_with("heatmap_")
                || name.starts_with("hist_")
                || name.starts_with("line_"))
                && name.ends_with(".png"))
    }

    fn side_dir(&self) -> Option<&str> {
        self.spec.trajectory_every.map(|_| "trajectories")
    }

    fn block_size(&self) -> usize {
        // The executors (CPU threads, GPU batches) stream and cancel within a block: one
        // block holds every pending rollout, so the GPU packs as many as it can.
        usize::MAX
    }
}

/// Runs a sweep (or its shard) into `opts.out`: results.csv (streamed in index order),
/// summary.json, `best_<objective>.toml` and plots. Everything is validated before anything is
/// written. When interrupted (cancel flag, `stop_after`) the finished rows are kept and
/// summary.json says `"complete": false`; `resume` completes it.
pub fn run_sweep(spec: &SweepSpec, opts: &SweepOptions) -> Result<SweepOutcome, SweepError> {
    spec.prevalidate()?;
    let fam = ArmFamily {
        spec,
        gpu: opts.gpu.clone(),
    };
    let eo = engine::RunOptions {
        out: opts.out.clone(),
        threads: opts.threads,
        resume: opts.resume,
        force: opts.force,
        shard: opts.shard,
        stop_after: opts.stop_after,
        progress: opts.progress,
        cancel: opts.cancel.clone(),
        label: spec
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
    };
    let r = engine::run(&fam, &eo).map_err(|e| spec.engine_err(e))?;
    let backend = opts.gpu.as_ref().map(|g| g.info().clone());
    let shard = opts.shard.map(|s| s.label());
    let out = finish(spec, &opts.out, r.range, shard, &r.facts, backend.as_ref())?;
    if let Some(e) = r.failed {
        return Err(spec.engine_err(e));
    }
    Ok(SweepOutcome { ran: r.ran, ..out })
}

/// An objective's value in a row: +inf when the rollout is unstable or lacks the metric
/// (or it is NaN), as [`super::rollout::objective`] of the record.
fn row_objective(stable: bool, field: &str) -> Result<f64, engine::NotANumber> {
    if !stable || field.is_empty() {
        return Ok(f64::INFINITY);
    }
    let v: f64 = field.parse().map_err(|_| engine::NotANumber {
        value: field.to_string(),
    })?;
    Ok(if v.is_nan() { f64::INFINITY } else { v })
}

/// Per grid point: rows present and, per objective, how many have no finite value.
#[derive(Debug, Clone)]
pub struct PointStats {
    /// Rows of each grid point.
    pub done: Vec<usize>,
    /// `unstable[g][k]`: rows of grid point g without a finite value of objective k.
    pub unstable: Vec<Vec<usize>>,
}

/// The column positions a summary reads.
struct Cols {
    grid_point: usize,
    stable: usize,
    objectives: Vec<usize>,
}

fn cols(r: &engine::ResultsReader, spec: &SweepSpec) -> Result<Cols, EngineError> {
    Ok(Cols {
        grid_point: r.column("grid_point")?,
        stable: r.column("stable")?,
        objectives: spec
            .objectives
            .iter()
            .map(|o| r.column(o))
            .collect::<Result<_, _>>()?,
    })
}

/// Streams results.csv once more and returns objective k's values of the rows of grid
/// point g with their indices (for a histogram and the row a best_*.toml reproduces).
fn point_values(
    spec: &SweepSpec,
    path: &Path,
    g: usize,
    k: usize,
) -> Result<Vec<(usize, f64)>, EngineError> {
    let mut r = engine::ResultsReader::open(path)?;
    let c = cols(&r, spec)?;
    let mut out = Vec::new();
    while let Some((i, rec)) = r.next_row()? {
        let gp: usize = rec[c.grid_point]
            .parse()
            .map_err(|_| r.error("grid_point: not a whole number"))?;
        if gp == g {
            let v = row_objective(&rec[c.stable] == "true", &rec[c.objectives[k]])
                .map_err(|m| r.error(m))?;
            out.push((i, v));
        } else if gp > g {
            break;
        }
    }
    Ok(out)
}

/// Writes summary.json, best_<objective>.toml and plots from results.csv, streamed: one grid
/// point's samples are held at a time.
fn finish(
    spec: &SweepSpec,
    dir: &Path,
    range: (usize, usize),
    shard: Option<String>,
    facts: &RunFacts,
    backend: Option<&super::gpu::AdapterInfo>,
) -> Result<SweepOutcome, SweepError> {
    let results = engine::results_path(dir);
    let s = spec.samples();
    let g_n = spec.grid_points();
    let n_obj = spec.objectives.len();
    let values_json = |g: usize| -> Value {
        Value::Object(
            spec.grid_values(g)
                .into_iter()
                .map(|(p, v)| (p.as_str().to_string(), json!(v)))
                .collect(),
        )
    };
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    // robust aggregate [grid point][objective]
    let mut robust_of = vec![vec![f64::NAN; n_obj]; g_n];
    let mut stats = PointStats {
        done: vec![0; g_n],
        unstable: vec![vec![0; n_obj]; g_n],
    };
    let mut points = Vec::with_capacity(g_n);
    // One grid point's objective values [k][sample] and its unstable rows.
    let mut close = |g: usize, vals: &[Vec<f64>], unstable_rows: usize| {
        let mut objs = serde_json::Map::new();
        let n_rows = vals.first().map_or(0, Vec::len);
        for (k, o) in spec.objectives.iter().enumerate() {
            let vals = &vals[k];
            let a = aggregate(vals, spec.robust);
            robust_of[g][k] = if n_rows == s { a } else { f64::NAN };
            let mut m = serde_json::Map::new();
            m.insert(spec.robust.name().into(), num(a));
            for r in &spec.report {
                m.insert(r.name().into(), num(aggregate(vals, *r)));
            }
            let unstable = vals.iter().filter(|v| !v.is_finite()).count();
            stats.unstable[g][k] = unstable;
            m.insert("unstable".into(), json!(unstable));
            // The same aggregates over the samples with a finite value only (null if none).
            let fin: Vec<f64> = vals.iter().copied().filter(|v| v.is_finite()).collect();
            let mut st = serde_json::Map::new();
            for r in std::iter::once(&spec.robust).chain(&spec.report) {
                st.insert(r.name().into(), num(aggregate(&fin, *r)));
            }
            m.insert("stable_only".into(), Value::Object(st));
            objs.insert(o.clone(), Value::Object(m));
        }
        stats.done[g] = n_rows;
        points.push(json!({
            "grid_point": g,
            "values": values_json(g),
            "samples_done": n_rows,
            "unstable_samples": unstable_rows,
            "objectives": objs,
        }));
    };
    let empty = vec![Vec::new(); n_obj];
    let mut cur_g = 0usize;
    let mut cur: Vec<Vec<f64>> = vec![Vec::new(); n_obj];
    let mut cur_unstable = 0usize;
    let mut rows = 0usize;
    {
        let mut r = engine::ResultsReader::open(&results).map_err(|e| spec.engine_err(e))?;
        if !r.header().is_empty() {
            let c = cols(&r, spec).map_err(|e| spec.engine_err(e))?;
            while let Some((_, rec)) = r.next_row().map_err(|e| spec.engine_err(e))? {
                let g: usize = rec[c.grid_point]
                    .parse()
                    .map_err(|_| spec.engine_err(r.error("grid_point: not a whole number")))?;
                if g >= g_n || g < cur_g {
                    return Err(spec.engine_err(r.error(format!(
                        "grid point {g} out of order or beyond the {g_n} of this sweep"
                    ))));
                }
                while cur_g < g {
                    close(cur_g, &cur, cur_unstable);
                    cur.iter_mut().for_each(Vec::clear);
                    cur_unstable = 0;
                    cur_g += 1;
                }
                let stable = &rec[c.stable] == "true";
                if !stable {
                    cur_unstable += 1;
                }
                for (k, &ci) in c.objectives.iter().enumerate() {
                    let v =
                        row_objective(stable, &rec[ci]).map_err(|m| spec.engine_err(r.error(m)))?;
                    cur[k].push(v);
                }
                rows += 1;
            }
        }
    }
    if g_n > 0 {
        close(cur_g, &cur, cur_unstable);
        for g in cur_g + 1..g_n {
            close(g, &empty, 0);
        }
    }
    let complete = rows == range.1 - range.0;
    let mut best = serde_json::Map::new();
    let mut best_points = Vec::new();
    for (k, o) in spec.objectives.iter().enumerate() {
        let mut b: Option<(usize, f64)> = None;
        for (g, row) in robust_of.iter().enumerate() {
            let v = row[k];
            if v.is_finite() && b.is_none_or(|(_, bv)| v < bv) {
                b = Some((g, v));
            }
        }
        best_points.push(b);
        best.insert(
            o.clone(),
            match b {
                Some((g, v)) => json!({ "grid_point": g, "values": values_json(g), "value": v }),
                None => Value::Null,
            },
        );
    }
    let eligible: Vec<usize> = (0..g_n)
        .filter(|&g| robust_of[g].iter().all(|v| v.is_finite()))
        .collect();
    let pts: Vec<Vec<f64>> = eligible.iter().map(|&g| robust_of[g].clone()).collect();
    let front: Vec<usize> = pareto_front(&pts)
        .into_iter()
        .map(|i| eligible[i])
        .collect();
    let pareto: Vec<Value> = front
        .iter()
        .map(|&g| {
            json!({
                "grid_point": g,
                "values": values_json(g),
                "objectives": spec.objectives.iter().zip(&robust_of[g])
                    .map(|(o, v)| (o.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
            })
        })
        .collect();
    let summary = json!({
        "sweep_file": spec.file_abs.display().to_string(),
        "base": spec.base_key,
        "backend": backend.map_or(json!("cpu"), |a| json!({
            "kind": "gpu", "adapter": a.name, "driver": a.driver, "api": a.api,
            "device_type": a.device_type, "precision": a.precision,
        })),
        "threads": facts.threads,
        "wall_time_s": facts.wall_time_s,
        "rollouts_run": facts.rollouts_run,
        "steps_run": facts.steps_run,
        "rollouts_per_s": facts.rollouts_per_s(),
        "steps_per_s": facts.steps_per_s(),
        "rollouts": rows,
        "rollouts_total": spec.rollouts(),
        "range": [range.0, range.1],
        "shard": shard,
        "complete": complete,
        "grid_keys": spec.grid.iter().map(|a| a.path.as_str()).collect::<Vec<_>>(),
        "monte_carlo_keys": spec.monte_carlo.iter()
            .flat_map(|m| m.dists.iter().map(|d| d.0.as_str())).collect::<Vec<_>>(),
        "grid_points": g_n,
        "samples": s,
        "seed": spec.monte_carlo.as_ref().map(|m| m.seed),
        "objectives": spec.objectives,
        "robust": spec.robust.name(),
        "report": spec.report.iter().map(|r| r.name()).collect::<Vec<_>>(),
        "points": points,
        "best": best,
        "pareto": pareto,
    });
    let mut files = vec![results.clone()];
    let sp = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| io_err(&sp, e))?;
    std::fs::write(&sp, text + "\n").map_err(|e| io_err(&sp, e))?;
    files.push(sp);
    for (k, (o, b)) in spec.objectives.iter().zip(&best_points).enumerate() {
        if let Some((g, v)) = b {
            let p = dir.join(format!("best_{o}.toml"));
            // With Monte Carlo: the sample of the grid point with the largest value of the
            // objective (the worst case, lowest sample on ties), its sampled values set, so
            // that `flexarm run` of the file reproduces that row.
            let (values, which) = if spec.monte_carlo.is_some() {
                let vals = point_values(spec, &results, *g, k).map_err(|e| spec.engine_err(e))?;
                let worst = vals
                    .iter()
                    .copied()
                    .reduce(|a, b| if b.1 > a.1 { b } else { a });
                match worst {
                    Some((i, w)) => {
                        let (_, smp) = spec.split_index(i);
                        let seed = spec
                            .monte_carlo
                            .as_ref()
                            .map_or(0, |m| sample_seed(m.seed, smp));
                        (
                            spec.rollout_values(i)
                                .map_err(|m| spec.rollout_error(i, &[], m))?,
                            format!(
                                "rollout {i} = sample {smp} (seed {seed}), the largest {o} = {w} \
                                 of its samples, with its Monte Carlo values"
                            ),
                        )
                    }
                    None => (spec.grid_values(*g), "nominal plant".to_string()),
                }
            } else {
                (spec.grid_values(*g), "nominal plant".to_string())
            };
            let mut t = spec.base.table_with(&values);
            let name = t
                .get("name")
                .and_then(|n| n.as_str())
                .unwrap_or("scenario")
                .to_string();
            t.insert(
                "name".into(),
                toml::Value::String(format!("{name}_best_{}", o.replace('.', "_"))),
            );
            let body = toml::to_string(&t).map_err(|e| io_err(&p, e))?;
            let vals = values
                .iter()
                .map(|(p, v)| format!("{p} = {v}"))
                .collect::<Vec<_>>()
                .join(", ");
            let head = format!(
                "# Written by `flexarm sweep {}`: the base scenario at the grid point best in \
                 {o} ({} = {v} over {} samples),\n# grid point {g}; {which}:\n# {vals}\n",
                spec.file.display(),
                spec.robust.name(),
                s
            );
            std::fs::write(&p, head + &body).map_err(|e| io_err(&p, e))?;
            files.push(p);
        }
    }
    // Without the `plots` feature the sweep writes its data files only.
    #[cfg(feature = "plots")]
    {
        let mut values_at = |g: usize, k: usize| -> Result<Vec<f64>, SweepError> {
            point_values(spec, &results, g, k)
                .map(|v| v.into_iter().map(|x| x.1).collect())
                .map_err(|e| spec.engine_err(e))
        };
        let axes: Vec<(&str, &[f64])> = spec
            .grid
            .iter()
            .map(|a| (a.path.as_str(), a.values.as_slice()))
            .collect();
        let data = super::charts::SweepChartData {
            axes: &axes,
            objectives: &spec.objectives,
            robust: spec.robust,
            samples: spec.samples(),
            done: &stats.done,
            unstable: &stats.unstable,
            robust_values: &robust_of,
            front: &front,
        };
        let plots = super::charts::sweep_plots(dir, &data, &mut values_at)?;
        files.extend(plots);
    }
    Ok(SweepOutcome {
        out: dir.to_path_buf(),
        rows,
        ran: facts.rollouts_run,
        complete,
        summary,
        files,
    })
}

/// Joins shard directories into `out`: results.csv with every row in index order
/// (byte-identical to the unsharded sweep's), summary.json and plots. The sweep file is the
/// one the shards' summary.json names. Run fields: threads = the most of the shards', wall
/// time, rollouts and steps run = their sums. Streamed: rows are copied, not held.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<SweepOutcome, SweepError> {
    let (sweep_file, summaries, facts) =
        engine::shard_summaries(dirs, out).map_err(|e| match e {
            EngineError::Output { file, message } => SweepError::Output { file, message },
            e => io_err(out, e),
        })?;
    let spec = SweepSpec::load(Path::new(&sweep_file))?;
    let fam = ArmFamily {
        spec: &spec,
        gpu: None,
    };
    let m = engine::merge(&fam, dirs, out, facts, summaries).map_err(|e| spec.engine_err(e))?;
    let total = spec.rollouts();
    let mut o = finish(&spec, out, (0, total), None, &m.facts, None)?;
    o.complete = m.complete;
    Ok(o)
}
