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
use super::exec::{ExecOptions, run_jobs};
use super::montecarlo::{Distribution, parse_distribution, sample_seed, sample_values};
use super::params::{BaseScenario, ParamPath};
use super::rollout::{RolloutRecord, metric_names};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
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
    /// Reading or writing an output failed, or an output directory is in the way.
    #[error("{file}: {message}")]
    Output {
        /// File or directory.
        file: String,
        /// What went wrong.
        message: String,
    },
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

/// A `--shard i/N` selection: block `index` (0-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Block, 0-based, < count.
    pub index: usize,
    /// Number of blocks, ≥ 1.
    pub count: usize,
}

impl Shard {
    /// Parses `i/N` with 0 ≤ i < N; the error names `--shard`.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = |why: &str| format!("--shard '{s}': {why} (expected i/N with 0 ≤ i < N)");
        let (a, b) = s.split_once('/').ok_or_else(|| bad("no '/'"))?;
        let index: usize = a
            .trim()
            .parse()
            .map_err(|_| bad("i is not a whole number"))?;
        let count: usize = b
            .trim()
            .parse()
            .map_err(|_| bad("N is not a whole number"))?;
        if count == 0 {
            return Err(bad("N must be ≥ 1"));
        }
        if index >= count {
            return Err(bad("i must be < N"));
        }
        Ok(Shard { index, count })
    }

    /// The index range [lo, hi) of this shard among `total` rollouts.
    pub fn range(&self, total: usize) -> (usize, usize) {
        let at = |i: usize| ((i as u128 * total as u128) / self.count as u128) as usize;
        (at(self.index), at(self.index + 1))
    }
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

fn keys_in_file_order(text: &str, section: &str, t: &toml::Table) -> Vec<String> {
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

fn grid_values(v: &toml::Value, file: &str, key: &str) -> Result<Vec<f64>, SweepError> {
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
        // Bounded read (size cap, UTF-8 with position) shared with scenario files.
        let text = crate::scenario::read_toml_file(path).map_err(|e| SweepError::Output {
            file: file.clone(),
            // The error names the file already; keep it once.
            message: e
                .to_string()
                .trim_start_matches(&format!("{file}: "))
                .to_string(),
        })?;
        let top: toml::Table = toml::from_str(&text).map_err(|e| SweepError::Spec {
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
        let base_path = crate::model::urdf::resolve_relative(path, &base_key);
        let base = BaseScenario::load(&base_path)?;
        let check = |p: &ParamPath, key: &str| -> Result<(), SweepError> {
            base.check_path(p).map_err(|m| spec_err(key, m))
        };
        let mut grid = Vec::new();
        if let Some(g) = top.get("grid") {
            let t = g
                .as_table()
                .ok_or_else(|| spec_err("grid", "expected a table".into()))?;
            for k in keys_in_file_order(&text, "grid", t) {
                let key = format!("grid.\"{k}\"");
                let p = ParamPath::parse(&k).map_err(|m| spec_err(&key, m))?;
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
            let samples = match t.get("samples") {
                Some(toml::Value::Integer(n)) if *n >= 1 => *n as usize,
                Some(toml::Value::Integer(n)) => {
                    return Err(spec_err(
                        "monte_carlo.samples",
                        format!("{n}: needs at least 1 sample"),
                    ));
                }
                Some(_) => {
                    return Err(spec_err(
                        "monte_carlo.samples",
                        "must be a whole number ≥ 1".into(),
                    ));
                }
                None => return Err(spec_err("monte_carlo.samples", "missing".into())),
            };
            let seed = match t.get("seed") {
                Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
                Some(_) => {
                    return Err(spec_err(
                        "monte_carlo.seed",
                        "must be a whole number ≥ 0".into(),
                    ));
                }
                None => 0,
            };
            let mut dists = Vec::new();
            for k in keys_in_file_order(&text, "monte_carlo", t) {
                if k == "samples" || k == "seed" {
                    continue;
                }
                let key = format!("monte_carlo.\"{k}\"");
                let p = ParamPath::parse(&k).map_err(|m| spec_err(&key, m))?;
                check(&p, &key)?;
                if grid.iter().any(|a| a.path.resolved() == p.resolved()) {
                    return Err(spec_err(&key, "is also a grid key".into()));
                }
                let d = parse_distribution(&t[&k], &k).map_err(|m| spec_err(&key, m))?;
                dists.push((p, d));
            }
            sample_values(&dists, &base, seed, 0).map_err(|m| spec_err("monte_carlo", m))?;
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
    pub fn rollout_values(&self, index: usize) -> Result<Vec<(ParamPath, f64)>, String> {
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

    /// The results.csv row of a rollout (no trailing newline).
    pub fn csv_row(&self, index: usize, values: &[(ParamPath, f64)], r: &RolloutRecord) -> String {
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
        f.push(r.unstable_joint.as_deref().map_or(String::new(), csv_quote));
        f.join(",")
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

    fn rollout_error(&self, index: usize, values: &[(ParamPath, f64)], m: String) -> SweepError {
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
            message: m,
        }
    }
}

fn csv_quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Splits a CSV line (RFC 4180 quoting).
fn csv_split(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', true) => quoted = false,
            ('"', false) if cur.is_empty() => quoted = true,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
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

/// One parsed row of results.csv.
#[derive(Debug, Clone)]
pub struct Row {
    /// The line as written.
    pub raw: String,
    /// Rollout index.
    pub index: usize,
    /// Grid point.
    pub grid_point: usize,
    /// MC sample.
    pub sample: usize,
    /// The rollout's record (metrics, stability).
    pub record: RolloutRecord,
}

fn io_err(file: &Path, e: impl std::fmt::Display) -> SweepError {
    SweepError::Output {
        file: file.display().to_string(),
        message: e.to_string(),
    }
}

/// Reads results.csv: its header and rows (a torn last line, without newline, is dropped).
pub fn read_results(path: &Path) -> Result<(Vec<String>, Vec<Row>), SweepError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    let complete_text = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    let mut lines = complete_text.lines();
    let header: Vec<String> = match lines.next() {
        Some(h) => csv_split(h),
        None => return Ok((Vec::new(), Vec::new())),
    };
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(ci), Some(cg), Some(cs), Some(cst), Some(ct), Some(cj)) = (
        col("index"),
        col("grid_point"),
        col("sample"),
        col("stable"),
        col("unstable_t_s"),
        col("unstable_joint"),
    ) else {
        return Err(io_err(path, "not a results.csv of flexarm sweep (header)"));
    };
    let metric_cols: Vec<(usize, String)> = header
        .iter()
        .enumerate()
        .filter(|(_, h)| h.starts_with("tip.") || h.starts_with("joints."))
        .map(|(i, h)| (i, h.clone()))
        .collect();
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let f = csv_split(line);
        let bad = |what: &str| io_err(path, format!("line {}: {what}", n + 2));
        if f.len() != header.len() {
            return Err(bad("wrong number of fields"));
        }
        let int = |i: usize| f[i].parse::<usize>().map_err(|_| bad("not a whole number"));
        let mut metrics = BTreeMap::new();
        for (i, name) in &metric_cols {
            if !f[*i].is_empty() {
                let v: f64 = f[*i].parse().map_err(|_| bad("not a number"))?;
                metrics.insert(name.clone(), v);
            }
        }
        let record = RolloutRecord {
            metrics,
            stable: f[cst] == "true",
            unstable_t_s: if f[ct].is_empty() {
                None
            } else {
                Some(f[ct].parse().map_err(|_| bad("not a number"))?)
            },
            unstable_joint: (!f[cj].is_empty()).then(|| f[cj].clone()),
            steps: 0,
            trajectory: None,
        };
        rows.push(Row {
            raw: line.to_string(),
            index: int(ci)?,
            grid_point: int(cg)?,
            sample: int(cs)?,
            record,
        });
    }
    Ok((header, rows))
}

/// Is this a file a sweep writes (removed by `--force`)?
fn owned_output(name: &str) -> bool {
    name == "results.csv"
        || name == "summary.json"
        || name == "pareto.png"
        || (name.starts_with("best_") && name.ends_with(".toml"))
        || ((name.starts_with("heatmap_")
            || name.starts_with("hist_")
            || name.starts_with("line_"))
            && name.ends_with(".png"))
}

fn remove_owned(dir: &Path) -> Result<(), SweepError> {
    let traj = dir.join("trajectories");
    if traj.is_dir() {
        std::fs::remove_dir_all(&traj).map_err(|e| io_err(&traj, e))?;
    }
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if owned_output(&name) && e.path().is_file() {
            std::fs::remove_file(e.path()).map_err(|er| io_err(&e.path(), er))?;
        }
    }
    Ok(())
}

/// The run fields of an earlier summary.json (None if absent or unreadable).
fn previous_facts(path: &Path) -> Option<RunFacts> {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    Some(RunFacts {
        threads: v["threads"].as_u64()? as usize,
        wall_time_s: v["wall_time_s"].as_f64()?,
        rollouts_run: v["rollouts_run"].as_u64()? as usize,
        steps_run: v["steps_run"].as_u64()? as usize,
        backend: None,
    })
}

/// Facts about the invocation(s) for summary.json.
#[derive(Debug, Clone, Default)]
pub struct RunFacts {
    /// Worker threads.
    pub threads: usize,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Rollouts run.
    pub rollouts_run: usize,
    /// Integration steps of those rollouts.
    pub steps_run: usize,
    /// The GPU adapter that ran them (None: the CPU).
    pub backend: Option<super::gpu::AdapterInfo>,
}

/// Runs a sweep (or its shard) into `opts.out`: results.csv (streamed in index order),
/// summary.json, `best_<objective>.toml` and plots. Everything is validated before anything is
/// written. When interrupted (cancel flag, `stop_after`) the finished rows are kept and
/// summary.json says `"complete": false`; `resume` completes it.
pub fn run_sweep(spec: &SweepSpec, opts: &SweepOptions) -> Result<SweepOutcome, SweepError> {
    let total = spec.rollouts();
    let (lo, hi) = opts.shard.map_or((0, total), |s| s.range(total));
    spec.prevalidate()?;
    let dir = &opts.out;
    let results = dir.join("results.csv");
    let header = spec.header();
    let header_line = header
        .iter()
        .map(|h| csv_quote(h))
        .collect::<Vec<_>>()
        .join(",");
    let mut done = 0usize;
    let mut previous: Option<RunFacts> = None;
    if results.exists() {
        if opts.force {
            remove_owned(dir)?;
        } else if opts.resume {
            let (h, rows) = read_results(&results)?;
            if !h.is_empty() && h != header {
                return Err(io_err(
                    &results,
                    "its header differs from this sweep's (different sweep file?): cannot \
                     --resume; use --force to start over",
                ));
            }
            for (k, r) in rows.iter().enumerate() {
                if r.index != lo + k {
                    return Err(io_err(
                        &results,
                        format!(
                            "row {} has index {}, expected {} (another shard?): cannot --resume",
                            k + 1,
                            r.index,
                            lo + k
                        ),
                    ));
                }
            }
            if lo + rows.len() > hi {
                return Err(io_err(&results, "more rows than this shard has rollouts"));
            }
            done = rows.len();
            previous = previous_facts(&dir.join("summary.json"));
            // Drop a torn last line and rewrite the file as its complete rows.
            let mut text = format!("{header_line}\n");
            for r in &rows {
                text.push_str(&r.raw);
                text.push('\n');
            }
            std::fs::write(&results, text).map_err(|e| io_err(&results, e))?;
        } else {
            return Err(io_err(
                &results,
                "exists: use --resume to continue this sweep, or --force to start over",
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    if !results.exists() {
        std::fs::write(&results, format!("{header_line}\n")).map_err(|e| io_err(&results, e))?;
    }
    let mut pending: Vec<usize> = (lo + done..hi).collect();
    if let Some(k) = opts.stop_after {
        pending.truncate(k);
    }
    let jobs: Vec<(usize, Vec<(ParamPath, f64)>)> = pending
        .iter()
        .map(|&i| {
            spec.rollout_values(i)
                .map(|v| (i, v))
                .map_err(|m| spec.rollout_error(i, &[], m))
        })
        .collect::<Result<_, _>>()?;
    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .open(&results)
        .map_err(|e| io_err(&results, e))?;
    let threads = opts
        .threads
        .unwrap_or_else(rayon::current_num_threads)
        .max(1);
    let cancel = opts
        .cancel
        .clone()
        .unwrap_or_else(|| Arc::new(AtomicBool::new(false)));
    let exec = ExecOptions {
        gpu: opts.gpu.clone(),
        threads: Some(threads),
        progress: opts.progress,
        cancel: Some(cancel.clone()),
        label: spec
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
        trajectory_every: spec.trajectory_every,
    };
    let traj_dir = dir.join("trajectories");
    if spec.trajectory_every.is_some() {
        std::fs::create_dir_all(&traj_dir).map_err(|e| io_err(&traj_dir, e))?;
    }
    let start = std::time::Instant::now();
    let mut steps = 0usize;
    let mut first_err: Option<SweepError> = None;
    let mut write_err: Option<SweepError> = None;
    let mut ran = 0usize;
    let by_index: BTreeMap<usize, usize> = jobs.iter().enumerate().map(|(k, j)| (j.0, k)).collect();
    run_jobs(&spec.base, &jobs, &exec, |index, r| {
        if first_err.is_some() || write_err.is_some() {
            return;
        }
        let values = &jobs[by_index[&index]].1;
        match r {
            Ok(rec) => {
                steps += rec.steps;
                ran += 1;
                if let Some(t) = &rec.trajectory {
                    let p = traj_dir.join(format!("rollout_{index}.csv"));
                    if let Err(e) = crate::scenario::report::write_timeseries(&p, t) {
                        write_err = Some(io_err(&p, e));
                        cancel.store(true, std::sync::atomic::Ordering::SeqCst);
                        return;
                    }
                }
                let line = spec.csv_row(index, values, &rec);
                if let Err(e) = writeln!(file, "{line}").and_then(|_| file.flush()) {
                    write_err = Some(io_err(&results, e));
                    cancel.store(true, std::sync::atomic::Ordering::SeqCst);
                }
            }
            Err(m) => {
                first_err = Some(spec.rollout_error(index, values, m));
                cancel.store(true, std::sync::atomic::Ordering::SeqCst);
            }
        }
    });
    drop(file);
    let mut facts = RunFacts {
        threads,
        wall_time_s: start.elapsed().as_secs_f64(),
        rollouts_run: ran,
        steps_run: steps,
        backend: opts.gpu.as_ref().map(|g| g.info().clone()),
    };
    if let Some(p) = &previous {
        // A resumed sweep reports the invocations together.
        facts.wall_time_s += p.wall_time_s;
        facts.rollouts_run += p.rollouts_run;
        facts.steps_run += p.steps_run;
    }
    if let Some(e) = write_err {
        return Err(e);
    }
    let (_, rows) = read_results(&results)?;
    let shard_txt = opts.shard.map(|s| format!("{}/{}", s.index, s.count));
    let out = finish(spec, dir, &rows, (lo, hi), shard_txt, &facts)?;
    if let Some(e) = first_err {
        return Err(e);
    }
    Ok(SweepOutcome { ran, ..out })
}

/// Writes summary.json, best_<objective>.toml and plots from the rows.
fn finish(
    spec: &SweepSpec,
    dir: &Path,
    rows: &[Row],
    range: (usize, usize),
    shard: Option<String>,
    facts: &RunFacts,
) -> Result<SweepOutcome, SweepError> {
    let complete = rows.len() == range.1 - range.0;
    let s = spec.samples();
    let g_n = spec.grid_points();
    let mut per_point: Vec<Vec<&Row>> = vec![Vec::new(); g_n];
    for r in rows {
        if r.grid_point < g_n {
            per_point[r.grid_point].push(r);
        }
    }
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
    let mut robust_of = vec![vec![f64::NAN; spec.objectives.len()]; g_n];
    let mut points = Vec::new();
    for g in 0..g_n {
        let rs = &per_point[g];
        let unstable = rs.iter().filter(|r| !r.record.stable).count();
        let mut objs = serde_json::Map::new();
        for (k, o) in spec.objectives.iter().enumerate() {
            let vals: Vec<f64> = rs
                .iter()
                .map(|r| super::rollout::objective(&r.record, o))
                .collect();
            let a = aggregate(&vals, spec.robust);
            robust_of[g][k] = if rs.len() == s { a } else { f64::NAN };
            let mut m = serde_json::Map::new();
            m.insert(spec.robust.name().into(), num(a));
            for r in &spec.report {
                m.insert(r.name().into(), num(aggregate(&vals, *r)));
            }
            m.insert(
                "unstable".into(),
                json!(vals.iter().filter(|v| !v.is_finite()).count()),
            );
            // The same aggregates over the samples with a finite value only (null if none).
            let fin: Vec<f64> = vals.iter().copied().filter(|v| v.is_finite()).collect();
            let mut st = serde_json::Map::new();
            for r in std::iter::once(&spec.robust).chain(&spec.report) {
                st.insert(r.name().into(), num(aggregate(&fin, *r)));
            }
            m.insert("stable_only".into(), Value::Object(st));
            objs.insert(o.clone(), Value::Object(m));
        }
        points.push(json!({
            "grid_point": g,
            "values": values_json(g),
            "samples_done": rs.len(),
            "unstable_samples": unstable,
            "objectives": objs,
        }));
    }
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
    let per_s = |n: usize| {
        if facts.wall_time_s > 0.0 {
            n as f64 / facts.wall_time_s
        } else {
            0.0
        }
    };
    let summary = json!({
        "sweep_file": spec.file_abs.display().to_string(),
        "base": spec.base_key,
        "backend": facts.backend.as_ref().map_or(json!("cpu"), |a| json!({
            "kind": "gpu", "adapter": a.name, "driver": a.driver, "api": a.api,
            "device_type": a.device_type, "precision": a.precision,
        })),
        "threads": facts.threads,
        "wall_time_s": facts.wall_time_s,
        "rollouts_run": facts.rollouts_run,
        "steps_run": facts.steps_run,
        "rollouts_per_s": per_s(facts.rollouts_run),
        "steps_per_s": per_s(facts.steps_run),
        "rollouts": rows.len(),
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
    let mut files = vec![dir.join("results.csv")];
    let sp = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| io_err(&sp, e))?;
    std::fs::write(&sp, text + "\n").map_err(|e| io_err(&sp, e))?;
    files.push(sp);
    for (o, b) in spec.objectives.iter().zip(&best_points) {
        if let Some((g, v)) = b {
            let p = dir.join(format!("best_{o}.toml"));
            let mut t = spec.base.table_with(&spec.grid_values(*g));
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
            let vals = spec
                .grid_values(*g)
                .iter()
                .map(|(p, v)| format!("{p} = {v}"))
                .collect::<Vec<_>>()
                .join(", ");
            let head = format!(
                "# Written by `flexarm sweep {}`: the base scenario at the grid point best in \
                 {o} ({} = {v} over {} samples),\n# grid point {g}: {vals}; nominal plant \
                 (no Monte Carlo values).\n",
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
    files.extend(
        super::charts::sweep_plots(dir, spec, &per_point, &robust_of, &front)
            .map_err(|e| io_err(dir, e))?,
    );
    Ok(SweepOutcome {
        out: dir.to_path_buf(),
        rows: rows.len(),
        ran: facts.rollouts_run,
        complete,
        summary,
        files,
    })
}

/// Joins shard directories into `out`: results.csv with every row in index order
/// (byte-identical to the unsharded sweep's), summary.json and plots. The sweep file is the
/// one the shards' summary.json names. Run fields: threads = the most of the shards', wall
/// time, rollouts and steps run = their sums.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<SweepOutcome, SweepError> {
    if dirs.is_empty() {
        return Err(io_err(
            out,
            "sweep merge needs at least one shard directory",
        ));
    }
    let mut sweep_file: Option<String> = None;
    let mut facts = RunFacts::default();
    let mut header: Option<Vec<String>> = None;
    let mut all: Vec<Row> = Vec::new();
    for d in dirs {
        let sp = d.join("summary.json");
        let text = std::fs::read_to_string(&sp).map_err(|e| io_err(&sp, e))?;
        let v: Value = serde_json::from_str(&text).map_err(|e| io_err(&sp, e))?;
        let f = v["sweep_file"]
            .as_str()
            .ok_or_else(|| io_err(&sp, "key 'sweep_file' missing"))?
            .to_string();
        match &sweep_file {
            None => sweep_file = Some(f),
            Some(s) if *s != f => {
                return Err(io_err(
                    &sp,
                    format!("key 'sweep_file': {f} differs from the other shards' {s}"),
                ));
            }
            _ => {}
        }
        facts.threads = facts
            .threads
            .max(v["threads"].as_u64().unwrap_or(0) as usize);
        facts.wall_time_s += v["wall_time_s"].as_f64().unwrap_or(0.0);
        facts.rollouts_run += v["rollouts_run"].as_u64().unwrap_or(0) as usize;
        facts.steps_run += v["steps_run"].as_u64().unwrap_or(0) as usize;
        let rp = d.join("results.csv");
        let (h, rows) = read_results(&rp)?;
        match &header {
            None => header = Some(h),
            Some(h0) if *h0 != h => {
                return Err(io_err(&rp, "header differs from the other shards'"));
            }
            _ => {}
        }
        all.extend(rows);
    }
    let sweep_file = sweep_file.unwrap_or_default();
    let spec = SweepSpec::load(Path::new(&sweep_file))?;
    if header.as_ref() != Some(&spec.header()) {
        return Err(io_err(
            Path::new(&sweep_file),
            "the shards' results.csv header differs from this sweep file's (changed since?)",
        ));
    }
    all.sort_by_key(|r| r.index);
    for w in all.windows(2) {
        if w[0].index == w[1].index {
            return Err(io_err(
                out,
                format!("rollout {} appears in more than one shard", w[0].index),
            ));
        }
    }
    if out.join("results.csv").exists() && !dirs.iter().any(|d| d == out) {
        remove_owned(out)?;
    }
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let rp = out.join("results.csv");
    let mut text = spec
        .header()
        .iter()
        .map(|h| csv_quote(h))
        .collect::<Vec<_>>()
        .join(",");
    text.push('\n');
    for r in &all {
        text.push_str(&r.raw);
        text.push('\n');
    }
    std::fs::write(&rp, text).map_err(|e| io_err(&rp, e))?;
    // Per-rollout trajectories (`[trajectories]`) come along.
    for d in dirs.iter().filter(|d| *d != out) {
        let td = d.join("trajectories");
        let Ok(rd) = std::fs::read_dir(&td) else {
            continue;
        };
        let to = out.join("trajectories");
        std::fs::create_dir_all(&to).map_err(|e| io_err(&to, e))?;
        for e in rd.flatten() {
            let dst = to.join(e.file_name());
            std::fs::copy(e.path(), &dst).map_err(|er| io_err(&dst, er))?;
        }
    }
    let total = spec.rollouts();
    let complete_cover = all.len() == total && all.iter().enumerate().all(|(k, r)| r.index == k);
    let mut o = finish(&spec, out, &all, (0, total), None, &facts)?;
    o.complete = complete_cover;
    Ok(o)
}
