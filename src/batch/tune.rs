//! Robust controller tuning by CMA-ES (`flexarm tune`).
//!
//! # The optimizer
//!
//! CMA-ES is flexarm's own ask/tell implementation ([`super::cmaes`]): each generation is
//! asked as a whole and evaluated as one batch of population × Monte-Carlo rollouts run in
//! parallel, then told back.
//!
//! [`BoundedCmaes`] maps CMA-ES's unbounded coordinates onto boxes by a reflection (a
//! triangle wave): with y = (x − lo)/(hi − lo) the normalized design variable,
//! x = lo + (hi − lo)·T(y), T(y) = 1 − |1 − (y mod 2)|, i.e. identity on [0, 1] and mirrored
//! at each bound (continuous, piecewise linear, period 2). The initial mean is the base
//! design (y0 = its normalized value) and each variable's initial step is its own fraction of
//! its range (`sigma0`): CMA-ES runs on u = y/k with k_i = sigma0_i / max(sigma0), so one
//! global σ0 = max(sigma0) gives every variable its own initial spread.

use super::cmaes::{Cmaes, CmaesError};

/// A bounded design variable of [`BoundedCmaes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundedVar {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound (> lo).
    pub hi: f64,
    /// Initial value, in [lo, hi].
    pub x0: f64,
    /// Initial step as a fraction of hi − lo (> 0).
    pub sigma0: f64,
}

impl BoundedVar {
    /// Checks lo < hi (both finite), x0 ∈ [lo, hi] and sigma0 > 0; the error says which.
    pub fn validate(&self) -> Result<(), VarError> {
        let BoundedVar { lo, hi, x0, sigma0 } = *self;
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(VarError::NotFinite { lo, hi });
        }
        if lo >= hi {
            return Err(VarError::Empty { lo, hi });
        }
        if !(x0.is_finite() && (lo..=hi).contains(&x0)) {
            return Err(VarError::Outside { x0, lo, hi });
        }
        if !(sigma0.is_finite() && sigma0 > 0.0) {
            return Err(VarError::Sigma0 { sigma0 });
        }
        Ok(())
    }

    /// Normalized coordinate y → x (reflection at the bounds, module docs).
    pub fn from_unit(&self, y: f64) -> f64 {
        let m = y.rem_euclid(2.0);
        let t = 1.0 - (1.0 - m).abs();
        (self.lo + (self.hi - self.lo) * t).clamp(self.lo, self.hi)
    }

    /// x ∈ [lo, hi] → y ∈ [0, 1].
    pub fn to_unit(&self, x: f64) -> f64 {
        ((x - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)
    }
}

/// A [`BoundedVar`] that is not a box with a start inside it.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum VarError {
    /// A bound is not finite.
    #[error("bounds [{lo}, {hi}] must be finite")]
    NotFinite {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// lo ≥ hi.
    #[error(
        "bounds [{lo}, {hi}] are {} (need lo < hi)",
        if lo > hi { "reversed" } else { "empty" }
    )]
    Empty {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// The start is outside the box.
    #[error("the base value {x0} lies outside the bounds [{lo}, {hi}]")]
    Outside {
        /// The start.
        x0: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// sigma0 ≤ 0 or not finite.
    #[error("sigma0 = {sigma0} must be a positive fraction of the range")]
    Sigma0 {
        /// The fraction given.
        sigma0: f64,
    },
}

/// Why a [`BoundedCmaes`] cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoundedCmaesError {
    /// Variable `index` is wrong.
    #[error("variable {index}: {why}")]
    Var {
        /// The variable's position.
        index: usize,
        /// Why.
        why: VarError,
    },
    /// The optimizer's settings are wrong.
    #[error(transparent)]
    Cmaes(#[from] CmaesError),
}

/// CMA-ES on a box, ask/tell (module docs: reflection mapping, per-variable steps).
#[derive(Debug, Clone)]
pub struct BoundedCmaes {
    vars: Vec<BoundedVar>,
    k: Vec<f64>,
    inner: Cmaes,
}

impl BoundedCmaes {
    /// Starts at the variables' `x0`; `population` None: the default 4 + ⌊3 ln n⌋.
    pub fn new(
        vars: &[BoundedVar],
        population: Option<usize>,
        seed: u64,
    ) -> Result<BoundedCmaes, BoundedCmaesError> {
        for (index, v) in vars.iter().enumerate() {
            v.validate()
                .map_err(|why| BoundedCmaesError::Var { index, why })?;
        }
        let smax = vars.iter().map(|v| v.sigma0).fold(0.0, f64::max);
        let k: Vec<f64> = vars.iter().map(|v| v.sigma0 / smax).collect();
        let u0 = vars
            .iter()
            .zip(&k)
            .map(|(v, k)| v.to_unit(v.x0) / k)
            .collect();
        Ok(BoundedCmaes {
            vars: vars.to_vec(),
            k,
            inner: Cmaes::new(u0, smax, population, seed)?,
        })
    }

    /// Points per generation.
    pub fn population(&self) -> usize {
        self.inner.population()
    }

    /// σ of the last asked generation, in units of the largest `sigma0`'s variable range.
    pub fn sigma(&self) -> f64 {
        self.inner.sigma()
    }

    /// The distribution mean of the last asked generation, mapped into the box.
    pub fn mean(&self) -> Vec<f64> {
        self.map(self.inner.mean())
    }

    /// The termination criteria that held once CMA-ES stopped by itself (TolFun, TolX, …).
    pub fn stopped(&self) -> Option<Vec<String>> {
        self.inner
            .stopped()
            .map(|r| r.iter().map(|x| x.to_string()).collect())
    }

    fn map(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .zip(&self.vars)
            .zip(&self.k)
            .map(|((u, v), k)| v.from_unit(u * k))
            .collect()
    }

    /// The next generation's points inside the box; None once CMA-ES stopped by itself.
    /// Asking twice without telling returns the same points.
    pub fn ask(&mut self) -> Option<Vec<Vec<f64>>> {
        self.inner
            .ask()
            .map(|pts| pts.iter().map(|u| self.map(u)).collect())
    }

    /// The objective values of the last asked points, in order (minimized). NaN is an error;
    /// +∞ ranks last.
    pub fn tell(&mut self, values: &[f64]) -> Result<(), CmaesError> {
        self.inner.tell(values)
    }
}

// ---------------------------------------------------------------------------------------
// Tune files and the tuning loop.
// ---------------------------------------------------------------------------------------

use super::aggregate::{Robust, aggregate};
use super::exec::{ExecOptions, run_jobs};
use super::montecarlo::{Distribution, parse_distribution, sample_values};
use super::params::{BaseScenario, ParamPath};
use super::rollout::{RolloutRecord, metric_names, objective};
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use crate::scenario::ScenarioError;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The name of the derived design variable that scales every swarm initial gain.
pub const INITIAL_GAIN_SCALE: &str = "controller.initial_gain_scale";

/// Objective value CMA-ES ranks a candidate by when its robust objective is not finite
/// (unstable or failed samples): `UNSTABLE_PENALTY · (1 + bad samples)`, so that among
/// failing candidates fewer failures rank better, and every failing one ranks behind every
/// finite one.
pub const UNSTABLE_PENALTY: f64 = 1e12;

/// Error of `flexarm tune`: names the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The tune file cannot be read or parsed.
    #[error("{file}: {message}")]
    Parse {
        /// Tune file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// A value of the tune file is wrong.
    #[error("{file}: key '{key}': {message}")]
    Invalid {
        /// Tune file.
        file: String,
        /// Dotted key in the tune file.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The base scenario is wrong.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The `base` key names no scenario, or a scenario that does not load.
    #[error(transparent)]
    Base(#[from] crate::batch::params::BaseError),
    /// Writing an output failed, or the output directory is taken.
    #[error("{path}: {message}")]
    Output {
        /// File or directory.
        path: String,
        /// What happened.
        message: String,
    },
    /// The optimization itself failed (the message says where).
    #[error("{0}")]
    Run(String),
}

/// What a design variable sets in the scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum DesignTarget {
    /// The value is set at this path.
    Path(ParamPath),
    /// The value is a factor: each path gets factor × its base value
    /// ([`INITIAL_GAIN_SCALE`]).
    Scale(Vec<(ParamPath, f64)>),
}

/// One bounded design variable.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignVar {
    /// Name as written in `[design]` (a scenario path or a derived name).
    pub name: String,
    /// What it sets.
    pub target: DesignTarget,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Its value in the base scenario (the initial CMA-ES mean); for a derived scale, 1.
    pub base: f64,
    /// Initial step as a fraction of the range.
    pub sigma0: f64,
}

/// CMA-ES settings of a tune file.
#[derive(Debug, Clone, PartialEq)]
pub struct CmaesSettings {
    /// λ (None: the default 4 + ⌊3 ln n⌋).
    pub population: Option<usize>,
    /// Generations after the base design's.
    pub max_generations: usize,
    /// Default initial step, fraction of each variable's range.
    pub sigma0: f64,
    /// CMA-ES seed.
    pub seed: u64,
}

/// A validated tune file (its keys: the `flexarm tune` reference in docs/).
#[derive(Debug, Clone)]
pub struct TuneSpec {
    /// The tune file.
    pub file: PathBuf,
    /// The base scenario.
    pub base: BaseScenario,
    /// Design variables, in the order of the `[design]` table.
    pub design: Vec<DesignVar>,
    /// Uncertain parameters.
    pub monte_carlo: Vec<(ParamPath, Distribution)>,
    /// MC samples per candidate (≥ 1).
    pub samples: usize,
    /// MC seed.
    pub mc_seed: u64,
    /// Metric to minimize (e.g. `tip.max_err_m`).
    pub objective: String,
    /// Aggregate over the samples.
    pub robust: Robust,
    /// Optimizer settings.
    pub cmaes: CmaesSettings,
}

fn num_of(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// Two paths set overlapping values (equal, or one an entry of the other's array).
fn overlaps(a: &ParamPath, b: &ParamPath) -> bool {
    let strip = |p: &ParamPath| {
        let mut s = p.segments().to_vec();
        if let Some(l) = s.last_mut() {
            l.index = None;
        }
        s
    };
    let (sa, sb) = (a.segments(), b.segments());
    sa == sb
        || (strip(a) == strip(b)
            && (sa.last().is_some_and(|s| s.index.is_none())
                || sb.last().is_some_and(|s| s.index.is_none())))
}

impl TuneSpec {
    /// Loads and validates a tune file and its base scenario: every error names the tune
    /// file (or the scenario file) and the key, and nothing is run or written.
    pub fn load(path: &Path) -> Result<TuneSpec, TuneError> {
        let file = path.display().to_string();
        // Bounded read (size cap, UTF-8 with position) shared with scenario files.
        let text = crate::scenario::read_toml_file(path).map_err(|e| TuneError::Parse {
            file: file.clone(),
            // The error names the file already; keep it once.
            message: e.detail(&file),
        })?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| TuneError::Parse {
            file: file.clone(),
            message: crate::model::input::clip_lines(e.to_string().trim_end(), 200),
        })?;
        let inv = |key: &str, message: String| TuneError::Invalid {
            file: file.clone(),
            key: key.to_string(),
            message,
        };
        for k in table.keys() {
            if !["base", "design", "monte_carlo", "objective", "cmaes"].contains(&k.as_str()) {
                return Err(inv(
                    k,
                    "unknown key (base, [design], [monte_carlo], [objective], [cmaes])".into(),
                ));
            }
        }
        let sub = |k: &str, required: bool| -> Result<Option<&toml::Table>, TuneError> {
            match table.get(k) {
                Some(toml::Value::Table(t)) => Ok(Some(t)),
                Some(v) => Err(inv(
                    k,
                    format!("expected a table, found a {}", v.type_str()),
                )),
                None if required => Err(inv(k, "missing section".into())),
                None => Ok(None),
            }
        };
        let uint = |key: &str, v: &toml::Value| -> Result<u64, TuneError> {
            match v {
                toml::Value::Integer(i) if *i >= 0 => Ok(*i as u64),
                other => Err(inv(
                    key,
                    format!("expected a whole number ≥ 0, found {other}"),
                )),
            }
        };

        // base
        let base_rel = match table.get("base") {
            Some(toml::Value::String(s)) => s.clone(),
            Some(v) => return Err(inv("base", format!("expected a path, found {v}"))),
            None => return Err(inv("base", "missing: the base scenario file".into())),
        };
        let base = crate::batch::params::load_base(path, &base_rel)?;

        // objective
        let obj = sub("objective", true)?.expect("required");
        for k in obj.keys() {
            if !["minimize", "robust"].contains(&k.as_str()) {
                return Err(inv(
                    &format!("objective.{k}"),
                    "unknown key (minimize, robust)".into(),
                ));
            }
        }
        let objective = match obj.get("minimize") {
            Some(toml::Value::String(s)) => s.clone(),
            Some(v) => {
                return Err(inv(
                    "objective.minimize",
                    format!("expected a metric name, found {v}"),
                ));
            }
            None => {
                return Err(inv(
                    "objective.minimize",
                    "missing: the metric to minimize".into(),
                ));
            }
        };
        let known = metric_names(&base.scenario);
        if !known.contains(&objective) {
            return Err(inv(
                "objective.minimize",
                format!("unknown metric '{objective}' (known: {})", known.join(", ")),
            ));
        }
        let robust = match obj.get("robust") {
            None => Robust::Worst,
            Some(toml::Value::String(s)) => Robust::parse(s).ok_or_else(|| {
                inv(
                    "objective.robust",
                    format!("unknown aggregate '{s}' (worst, mean, cvar95)"),
                )
            })?,
            Some(v) => {
                return Err(inv(
                    "objective.robust",
                    format!("expected worst, mean or cvar95, found {v}"),
                ));
            }
        };

        // cmaes
        let mut cmaes = CmaesSettings {
            population: None,
            max_generations: 20,
            sigma0: 0.3,
            seed: 0,
        };
        if let Some(c) = sub("cmaes", false)? {
            for (k, v) in c {
                let key = format!("cmaes.{k}");
                match k.as_str() {
                    "population" => {
                        let p = uint(&key, v)? as usize;
                        if p < 2 {
                            return Err(inv(&key, format!("{p} must be ≥ 2")));
                        }
                        cmaes.population = Some(p);
                    }
                    "max_generations" => {
                        let g = uint(&key, v)? as usize;
                        if g == 0 {
                            return Err(inv(&key, "must be ≥ 1".into()));
                        }
                        cmaes.max_generations = g;
                    }
                    "sigma0" => {
                        let s =
                            num_of(v)
                                .filter(|s| s.is_finite() && *s > 0.0)
                                .ok_or_else(|| {
                                    inv(
                                        &key,
                                        format!("{v} must be a positive fraction of the ranges"),
                                    )
                                })?;
                        cmaes.sigma0 = s;
                    }
                    "seed" => cmaes.seed = uint(&key, v)?,
                    _ => {
                        return Err(inv(
                            &key,
                            "unknown key (population, max_generations, sigma0, seed)".into(),
                        ));
                    }
                }
            }
        }

        // monte_carlo
        let mut samples = 1;
        let mut mc_seed = 0;
        let mut monte_carlo = vec![];
        if let Some(mc) = sub("monte_carlo", false)? {
            for (k, v) in mc {
                let key = format!("monte_carlo.\"{k}\"");
                match k.as_str() {
                    "samples" => {
                        samples = uint("monte_carlo.samples", v)? as usize;
                        if samples == 0 {
                            return Err(inv("monte_carlo.samples", "must be ≥ 1".into()));
                        }
                    }
                    "seed" => mc_seed = uint("monte_carlo.seed", v)?,
                    _ => {
                        let p = ParamPath::parse(k).map_err(|e| inv(&key, e.to_string()))?;
                        base.check_path(&p).map_err(|e| inv(&key, e.to_string()))?;
                        let d = parse_distribution(v, k).map_err(|e| inv(&key, e.to_string()))?;
                        if d.is_scale() && base.base_value(&p).is_none() {
                            return Err(inv(
                                &key,
                                "a *_scale distribution needs a base value, and the base \
                                 scenario has none here; give absolute bounds"
                                    .into(),
                            ));
                        }
                        monte_carlo.push((p, d));
                    }
                }
            }
        }

        // design
        let design_t = sub("design", true)?.expect("required");
        if design_t.is_empty() {
            return Err(inv("design", "no design variables".into()));
        }
        let mut design = vec![];
        for (name, v) in design_t {
            let key = format!("design.\"{name}\"");
            let t = v.as_table().ok_or_else(|| {
                inv(
                    &key,
                    "expected { bounds = [lo, hi] } (optional sigma0)".into(),
                )
            })?;
            for k in t.keys() {
                if !["bounds", "sigma0"].contains(&k.as_str()) {
                    return Err(inv(
                        &format!("{key}.{k}"),
                        "unknown key (bounds, sigma0)".into(),
                    ));
                }
            }
            let bkey = format!("{key}.bounds");
            let b = t
                .get("bounds")
                .ok_or_else(|| inv(&bkey, "missing: [lo, hi]".into()))?
                .as_array()
                .filter(|a| a.len() == 2)
                .ok_or_else(|| inv(&bkey, "expected [lo, hi]".into()))?;
            let (lo, hi) = match (num_of(&b[0]), num_of(&b[1])) {
                (Some(lo), Some(hi)) => (lo, hi),
                _ => return Err(inv(&bkey, "expected two numbers [lo, hi]".into())),
            };
            let sigma0 = match t.get("sigma0") {
                None => cmaes.sigma0,
                Some(s) => num_of(s)
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .ok_or_else(|| {
                        inv(
                            &format!("{key}.sigma0"),
                            format!("{s} must be a positive fraction of the range"),
                        )
                    })?,
            };
            let (target, base_v) = if name == INITIAL_GAIN_SCALE {
                let gains = base
                    .table
                    .get("controller")
                    .and_then(|c| c.get("initial_gains"))
                    .and_then(|g| g.as_table())
                    .filter(|g| !g.is_empty())
                    .ok_or_else(|| {
                        inv(
                            &key,
                            format!(
                                "scales controller.initial_gains.<joint>, which the base \
                                 scenario {} does not have (a swarm controller does)",
                                base.file.display()
                            ),
                        )
                    })?;
                let mut targets = vec![];
                for (joint, arr) in gains {
                    let a = arr.as_array().ok_or_else(|| {
                        inv(
                            &key,
                            format!("controller.initial_gains.{joint} is not an array"),
                        )
                    })?;
                    for (i, x) in a.iter().enumerate() {
                        let p = ParamPath::parse(&format!("controller.initial_gains.{joint}[{i}]"))
                            .map_err(|e| inv(&key, e.to_string()))?;
                        let x = num_of(x).ok_or_else(|| {
                            inv(
                                &key,
                                format!("controller.initial_gains.{joint}[{i}] is not a number"),
                            )
                        })?;
                        targets.push((p, x));
                    }
                }
                (DesignTarget::Scale(targets), 1.0)
            } else {
                let p = ParamPath::parse(name).map_err(|e| inv(&key, e.to_string()))?;
                base.check_path(&p).map_err(|e| inv(&key, e.to_string()))?;
                let bv = base.base_value(&p).unwrap_or(0.5 * (lo + hi));
                (DesignTarget::Path(p), bv)
            };
            let var = DesignVar {
                name: name.clone(),
                target,
                lo,
                hi,
                base: base_v,
                sigma0,
            };
            BoundedVar {
                lo,
                hi,
                x0: base_v,
                sigma0,
            }
            .validate()
            .map_err(|e| match e {
                VarError::Sigma0 { .. } => inv(&format!("{key}.sigma0"), e.to_string()),
                _ => inv(&bkey, e.to_string()),
            })?;
            design.push(var);
        }
        // No two variables (or a variable and an uncertain parameter) may set the same value.
        let paths = |d: &DesignVar| -> Vec<ParamPath> {
            match &d.target {
                DesignTarget::Path(p) => vec![p.clone()],
                DesignTarget::Scale(t) => t.iter().map(|(p, _)| p.clone()).collect(),
            }
        };
        for (i, a) in design.iter().enumerate() {
            for pa in paths(a) {
                for b in &design[i + 1..] {
                    if paths(b).iter().any(|pb| overlaps(&pa, pb)) {
                        return Err(inv(
                            &format!("design.\"{}\"", b.name),
                            format!("sets the same scenario value as design.\"{}\"", a.name),
                        ));
                    }
                }
                for (pm, _) in &monte_carlo {
                    if overlaps(&pa, pm) {
                        return Err(inv(
                            &format!("monte_carlo.\"{pm}\""),
                            format!(
                                "is also set by design variable \"{}\": a value is either \
                                 designed or uncertain",
                                a.name
                            ),
                        ));
                    }
                }
            }
        }
        let spec = TuneSpec {
            file: path.to_path_buf(),
            base,
            design,
            monte_carlo,
            samples,
            mc_seed,
            objective,
            robust,
            cmaes,
        };
        // The optimizer accepts the settings…
        BoundedCmaes::new(&spec.bounded_vars(), spec.cmaes.population, spec.cmaes.seed)
            .map_err(|e| inv("cmaes", e.to_string()))?;
        // …and every bound, and the first MC sample, give a valid scenario.
        for (i, d) in spec.design.iter().enumerate() {
            for x in [d.lo, d.hi] {
                let mut xs: Vec<f64> = spec.design.iter().map(|d| d.base).collect();
                xs[i] = x;
                spec.base.scenario_with(&spec.expand(&xs)).map_err(|e| {
                    inv(
                        &format!("design.\"{}\".bounds", d.name),
                        format!("the value {x} gives an invalid scenario: {e}"),
                    )
                })?;
            }
        }
        let s0 = sample_values(&spec.monte_carlo, &spec.base, spec.mc_seed, 0)
            .map_err(|e| inv("monte_carlo", e.to_string()))?;
        spec.base.scenario_with(&s0).map_err(|e| {
            inv(
                "monte_carlo",
                format!("sample 0 gives an invalid scenario: {e}"),
            )
        })?;
        Ok(spec)
    }

    /// The design variables as the optimizer sees them.
    pub fn bounded_vars(&self) -> Vec<BoundedVar> {
        self.design
            .iter()
            .map(|d| BoundedVar {
                lo: d.lo,
                hi: d.hi,
                x0: d.base,
                sigma0: d.sigma0,
            })
            .collect()
    }

    /// The base design (every variable at its base value).
    pub fn base_design(&self) -> Vec<f64> {
        self.design.iter().map(|d| d.base).collect()
    }

    /// The scenario values a design sets (derived variables expanded onto their paths).
    pub fn expand(&self, x: &[f64]) -> Vec<(ParamPath, f64)> {
        let mut out = vec![];
        for (d, &v) in self.design.iter().zip(x) {
            match &d.target {
                DesignTarget::Path(p) => out.push((p.clone(), v)),
                DesignTarget::Scale(t) => {
                    out.extend(t.iter().map(|(p, b)| (p.clone(), b * v)));
                }
            }
        }
        out
    }

    /// The default output directory: `out/<tune file stem>`.
    pub fn default_out(&self) -> PathBuf {
        let stem = self
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| "tune".into());
        Path::new("out").join(stem)
    }
}

/// How [`tune`] runs.
#[derive(Debug, Clone, Default)]
pub struct TuneOptions {
    /// Output directory (None: nothing is written).
    pub out: Option<PathBuf>,
    /// Write into an existing output directory.
    pub force: bool,
    /// Rollout threads (None: all logical CPUs).
    pub threads: Option<usize>,
    /// Progress bar and one line per generation on stderr.
    pub progress: bool,
    /// Set to true to stop after the running rollouts (the result holds the finished
    /// generations).
    pub cancel: Option<Arc<AtomicBool>>,
    /// Run the rollouts on this GPU context (`--backend`); None: the CPU threads.
    pub gpu: Option<Arc<super::gpu::GpuContext>>,
}

/// One evaluated candidate design.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Candidate {
    /// Generation (0: the base design).
    pub generation: usize,
    /// Index in its generation.
    pub candidate: usize,
    /// Design values, in [`TuneSpec::design`] order.
    pub x: Vec<f64>,
    /// Robust objective over the MC samples (+∞ if a sample is unstable, for worst/mean/cvar95).
    pub robust: f64,
    /// The objective of each MC sample (+∞: unstable or failed).
    pub per_sample: Vec<f64>,
    /// Samples that were unstable or failed to run.
    pub unstable: usize,
}

impl Candidate {
    /// What CMA-ES minimizes and "best" means: the robust objective when finite, else
    /// [`UNSTABLE_PENALTY`] · (1 + unstable samples) (fewer failures rank better).
    pub fn rank(&self) -> f64 {
        if self.robust.is_finite() {
            self.robust
        } else {
            UNSTABLE_PENALTY * (1.0 + self.unstable.max(1) as f64)
        }
    }
}

/// One generation.
#[derive(Debug, Clone, PartialEq)]
pub struct Generation {
    /// Number (0: the base design).
    pub generation: usize,
    /// CMA-ES σ it was sampled with (0 for generation 0).
    pub sigma: f64,
    /// CMA-ES mean it was sampled around, in design units.
    pub mean: Vec<f64>,
    /// Its candidates.
    pub candidates: Vec<Candidate>,
}

/// The result of [`tune`].
#[derive(Debug, Clone)]
pub struct TuneResult {
    /// Every generation, the base design's first.
    pub generations: Vec<Generation>,
    /// The best candidate of all (the base design included).
    pub best: Candidate,
    /// The base design on the same MC samples.
    pub base: Candidate,
    /// Why it stopped: "max_generations", "cmaes: …" (its termination criteria), "cancelled".
    pub termination: String,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// Rollouts run.
    pub rollouts: usize,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Nominal-plant rollouts (no MC draw) of the base and the best design, if they ran.
    pub nominal: Option<(RolloutRecord, RolloutRecord)>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// First rollout error message, if any rollout failed to run.
    pub first_error: Option<String>,
}

fn out_err(path: &Path, e: impl std::fmt::Display) -> TuneError {
    TuneError::Output {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Evaluates candidates (each on every MC sample) as ONE batch of rollouts.
struct Evaluator<'a> {
    spec: &'a TuneSpec,
    samples: Vec<Vec<(ParamPath, f64)>>,
    opts: &'a TuneOptions,
    rollouts: usize,
    first_error: Option<String>,
}

impl Evaluator<'_> {
    /// None when cancelled before the batch finished.
    fn evaluate(&mut self, xs: &[Vec<f64>], label: &str) -> Option<Vec<(Vec<f64>, usize)>> {
        let s = self.samples.len();
        let mut jobs = Vec::with_capacity(xs.len() * s);
        for (c, x) in xs.iter().enumerate() {
            let design = self.spec.expand(x);
            for (k, sample) in self.samples.iter().enumerate() {
                let mut v = design.clone();
                v.extend(sample.iter().cloned());
                jobs.push((c * s + k, v));
            }
        }
        let mut vals = vec![vec![f64::INFINITY; s]; xs.len()];
        let mut bad = vec![0usize; xs.len()];
        let exec = ExecOptions {
            gpu: self.opts.gpu.clone(),
            threads: self.opts.threads,
            progress: self.opts.progress,
            cancel: self.opts.cancel.clone(),
            label: label.to_string(),
            trajectory_every: None,
        };
        let objective_name = &self.spec.objective;
        let first_error = &mut self.first_error;
        let done = run_jobs(&self.spec.base, &jobs, &exec, |i, r| {
            let (c, k) = (i / s, i % s);
            match r {
                Ok(rec) => {
                    vals[c][k] = objective(&rec, objective_name);
                    if !rec.stable {
                        bad[c] += 1;
                    }
                }
                Err(e) => {
                    bad[c] += 1;
                    if first_error.is_none() {
                        *first_error = Some(e.to_string());
                    }
                }
            }
        });
        self.rollouts += done;
        if done < jobs.len() {
            return None;
        }
        Some(vals.into_iter().zip(bad).collect())
    }
}

/// Runs the tuning: generation 0 evaluates the base design, then each CMA-ES generation is
/// one batch of population × samples rollouts ([`run_jobs`]); writes the outputs when
/// `opts.out` is set (as the `flexarm tune` reference in docs/ describes). Deterministic: the same spec
/// gives the same generations, whatever the thread count.
pub fn tune(spec: &TuneSpec, opts: &TuneOptions) -> Result<TuneResult, TuneError> {
    let t0 = std::time::Instant::now();
    if let Some(dir) = &opts.out
        && dir.exists()
        && !opts.force
        && std::fs::read_dir(dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(TuneError::Output {
            path: dir.display().to_string(),
            message: "exists and is not empty: choose another --out or pass --force".into(),
        });
    }
    let samples = (0..spec.samples)
        .map(|k| sample_values(&spec.monte_carlo, &spec.base, spec.mc_seed, k))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| TuneError::Invalid {
            file: spec.file.display().to_string(),
            key: "monte_carlo".into(),
            message: e.to_string(),
        })?;
    let mut ev = Evaluator {
        spec,
        samples,
        opts,
        rollouts: 0,
        first_error: None,
    };
    let mut es = BoundedCmaes::new(&spec.bounded_vars(), spec.cmaes.population, spec.cmaes.seed)
        .map_err(|e| TuneError::Run(e.to_string()))?;
    let mut csv_out: Option<(PathBuf, std::io::BufWriter<std::fs::File>)> = None;
    let mut files = vec![];
    let mut generations: Vec<Generation> = vec![];
    let mut best: Option<Candidate> = None;
    let mut termination = "max_generations".to_string();
    let g_max = spec.cmaes.max_generations;

    for g in 0..=g_max {
        let (xs, sigma, mean) = if g == 0 {
            (vec![spec.base_design()], 0.0, spec.base_design())
        } else {
            match es.ask() {
                Some(xs) => (xs, es.sigma(), es.mean()),
                None => {
                    termination = format!("cmaes: {}", es.stopped().unwrap_or_default().join(", "));
                    break;
                }
            }
        };
        let label = if g == 0 {
            "base design".to_string()
        } else {
            format!("gen {g}/{g_max}")
        };
        let Some(evals) = ev.evaluate(&xs, &label) else {
            termination = "cancelled".into();
            break;
        };
        let cands: Vec<Candidate> = xs
            .iter()
            .zip(evals)
            .enumerate()
            .map(|(c, (x, (per_sample, unstable)))| Candidate {
                generation: g,
                candidate: c,
                x: x.clone(),
                robust: aggregate(&per_sample, spec.robust),
                per_sample,
                unstable,
            })
            .collect();
        if g > 0 {
            let ranked: Vec<f64> = cands.iter().map(Candidate::rank).collect();
            es.tell(&ranked)
                .map_err(|e| TuneError::Run(format!("CMA-ES generation {g}: {e}")))?;
        }
        for c in &cands {
            if best.as_ref().is_none_or(|b| c.rank() < b.rank()) {
                best = Some(c.clone());
            }
        }
        // The output directory is created once the base design ran (validation is over).
        if g == 0
            && let Some(dir) = &opts.out
        {
            std::fs::create_dir_all(dir).map_err(|e| out_err(dir, e))?;
            let p = dir.join("generations.csv");
            let f = std::fs::File::create(&p).map_err(|e| out_err(&p, e))?;
            let mut w = std::io::BufWriter::new(f);
            let mut header = vec!["generation".to_string(), "candidate".into()];
            header.extend(spec.design.iter().map(|d| d.name.clone()));
            header.push(format!("{}({})", spec.robust.name(), spec.objective));
            header.push("unstable_samples".into());
            writeln!(w, "{}", header.join(",")).map_err(|e| out_err(&p, e))?;
            csv_out = Some((p, w));
        }
        if let Some((p, w)) = &mut csv_out {
            for c in &cands {
                let mut row = vec![c.generation.to_string(), c.candidate.to_string()];
                row.extend(c.x.iter().map(|v| format!("{v:.10e}")));
                row.push(fmt_obj(c.robust));
                row.push(c.unstable.to_string());
                writeln!(w, "{}", row.join(",")).map_err(|e| out_err(p, e))?;
            }
            w.flush().map_err(|e| out_err(p, e))?;
        }
        if opts.progress {
            let gb = cands.iter().map(|c| c.robust).fold(f64::INFINITY, f64::min);
            let unstable: usize = cands.iter().map(|c| c.unstable).sum();
            let b = best.as_ref().map_or(f64::INFINITY, |b| b.robust);
            if g == 0 {
                eprintln!(
                    "gen 0 (base design): {} {} = {}{}",
                    spec.robust.name(),
                    spec.objective,
                    fmt_obj(gb),
                    if unstable > 0 {
                        format!(", {unstable} unstable samples")
                    } else {
                        String::new()
                    }
                );
            } else {
                eprintln!(
                    "gen {g}/{g_max}: best {} (so far {}), sigma {:.4}{}",
                    fmt_obj(gb),
                    fmt_obj(b),
                    sigma,
                    if unstable > 0 {
                        format!(", {unstable} unstable samples")
                    } else {
                        String::new()
                    }
                );
            }
        }
        generations.push(Generation {
            generation: g,
            sigma,
            mean,
            candidates: cands,
        });
    }
    if let Some((p, w)) = csv_out.take() {
        drop(w);
        files.push(p);
    }
    let Some(base) = generations.first().map(|g| g.candidates[0].clone()) else {
        return Err(TuneError::Run(
            "cancelled before the base design was evaluated".into(),
        ));
    };
    let best = best.unwrap_or_else(|| base.clone());
    if base.unstable == spec.samples
        && let Some(e) = &ev.first_error
    {
        return Err(TuneError::Run(format!(
            "every rollout of the base design failed; the first: {e}"
        )));
    }
    // The nominal plant (no MC draw) with the base and the best design, for comparison.
    let nominal = if termination != "cancelled" {
        let jobs = vec![(0, spec.expand(&base.x)), (1, spec.expand(&best.x))];
        let mut recs = vec![];
        let exec = ExecOptions {
            gpu: opts.gpu.clone(),
            threads: opts.threads,
            progress: false,
            cancel: opts.cancel.clone(),
            label: "nominal".into(),
            trajectory_every: None,
        };
        run_jobs(&spec.base, &jobs, &exec, |_, r| recs.push(r));
        ev.rollouts += recs.len();
        match (recs.first(), recs.get(1)) {
            (Some(Ok(a)), Some(Ok(b))) => Some((a.clone(), b.clone())),
            _ => None,
        }
    } else {
        None
    };
    let evaluations = generations.iter().map(|g| g.candidates.len()).sum();
    let mut res = TuneResult {
        generations,
        best,
        base,
        termination,
        evaluations,
        rollouts: ev.rollouts,
        wall_time_s: t0.elapsed().as_secs_f64(),
        nominal,
        files,
        first_error: ev.first_error,
    };
    if let Some(dir) = &opts.out {
        write_outputs(dir, spec, &mut res)?;
    }
    Ok(res)
}

fn fmt_obj(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6e}")
    } else {
        "inf".into()
    }
}

/// The base scenario with a design applied (for `best.toml`), named `<name>_tuned`.
pub fn tuned_table(spec: &TuneSpec, x: &[f64]) -> toml::Table {
    let mut t = spec.base.table_with(&spec.expand(x));
    let name = t
        .get("name")
        .and_then(|n| n.as_str())
        .unwrap_or("scenario")
        .to_string();
    t.insert("name".into(), toml::Value::String(format!("{name}_tuned")));
    t
}

/// The thesis' swarm design (thesis ch.4 §4): initial gains [K_P, K_D, K_I] per joint.
const THESIS_GAINS: [(&str, [f64; 3]); 2] = [
    ("shoulder", [300.0, 40.0, 1.0]),
    ("elbow", [60.0, 5.0, 1.0]),
];

/// The thesis' comparison values when the base design is the thesis' (initial gains of
/// thesis ch.4 §4, flexarm's default α = β = 20 since the thesis' are unreadable), with its
/// reported swarm results of ch.4 Table 2 where the motion matches.
fn thesis_reference(spec: &TuneSpec) -> Option<serde_json::Value> {
    use crate::scenario::ControllerSpec;
    let ControllerSpec::Swarm {
        initial_gains,
        alpha,
        beta,
        ..
    } = &spec.base.scenario.spec.controller
    else {
        return None;
    };
    let thesis = initial_gains.len() == THESIS_GAINS.len()
        && THESIS_GAINS
            .iter()
            .all(|(j, g)| initial_gains.get(*j) == Some(g))
        && *alpha == [20.0; 3]
        && *beta == [20.0; 3];
    if !thesis {
        return None;
    }
    // ch.4 Table 2: swarm + LuGre-PD, 9th order, t_f = 4 s, both links to q_f.
    // The table's motion: 9th order from rest at 0, t_f = 4 s, both links to the same q_f.
    use crate::control::trajectory::ReferenceSpec;
    let traj = &spec.base.scenario.spec.trajectory;
    let targets: Vec<f64> = traj
        .values()
        .filter_map(|r| match r {
            ReferenceSpec::Polynomial {
                order: 9,
                start,
                target,
                start_time,
                duration,
            } if *start == 0.0 && *start_time == 0.0 && (duration - 4.0).abs() < 1e-9 => {
                Some(*target)
            }
            _ => None,
        })
        .collect();
    let targets = if targets.len() == traj.len() {
        targets
    } else {
        vec![]
    };
    let qf = targets.first().copied();
    let same = qf.is_some_and(|q| targets.iter().all(|t| (t - q).abs() < 1e-9));
    let reported = match qf {
        Some(q) if same && (q - 0.5).abs() < 1e-9 => Some(serde_json::json!({
            "q_f_rad": 0.5, "max_err_rad": {"shoulder": 0.0034, "elbow": 0.0070},
            "max_tip_error_m": 0.00034})),
        Some(q) if same && (q - 1.5).abs() < 1e-9 => Some(serde_json::json!({
            "q_f_rad": 1.5, "max_err_rad": {"shoulder": 0.0058, "elbow": 0.015},
            "max_tip_error_m": 0.0020})),
        Some(q) if same && (q - 2.5).abs() < 1e-9 => Some(serde_json::json!({
            "q_f_rad": 2.5, "max_err_rad": {"shoulder": 0.015, "elbow": 0.019}})),
        _ => None,
    };
    Some(serde_json::json!({
        "initial_gains": THESIS_GAINS.iter().map(|(j, g)| (j.to_string(), g.to_vec())).collect::<BTreeMap<_, _>>(),
        "alpha": [20.0, 20.0, 20.0],
        "beta": [20.0, 20.0, 20.0],
        "note": "the base design is the thesis' (initial gains of ch.4 §4; its α, β are \
                 unreadable, flexarm's default 20 stands in): base.robust_objective is its \
                 value on the same MC samples",
        "reported_hardware_ch4_table2": reported,
    }))
}

fn design_map(spec: &TuneSpec, x: &[f64]) -> BTreeMap<String, f64> {
    spec.design
        .iter()
        .zip(x)
        .map(|(d, v)| (d.name.clone(), *v))
        .collect()
}

fn json_num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

fn write_outputs(dir: &Path, spec: &TuneSpec, res: &mut TuneResult) -> Result<(), TuneError> {
    std::fs::create_dir_all(dir).map_err(|e| out_err(dir, e))?;
    // best.toml
    let p = dir.join("best.toml");
    let text = toml::to_string(&tuned_table(spec, &res.best.x)).map_err(|e| out_err(&p, e))?;
    let header = format!(
        "# {} with the best design of `flexarm tune {}` ({} = {}):\n# {}\n",
        spec.base.file.display(),
        spec.file.display(),
        spec.robust.name(),
        fmt_obj(res.best.robust),
        spec.design
            .iter()
            .zip(&res.best.x)
            .map(|(d, v)| format!("{} = {v:.6}", d.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    std::fs::write(&p, header + &text).map_err(|e| out_err(&p, e))?;
    res.files.push(p);

    // convergence.png
    let p = dir.join("convergence.png");
    let gens: Vec<f64> = res
        .generations
        .iter()
        .map(|g| g.generation as f64)
        .collect();
    let gen_best: Vec<f64> = res
        .generations
        .iter()
        .map(|g| {
            g.candidates
                .iter()
                .map(|c| c.robust)
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut so_far = vec![];
    let mut best_x: Vec<Vec<f64>> = vec![];
    let mut cur: Option<&Candidate> = None;
    for g in &res.generations {
        for c in &g.candidates {
            if cur.is_none_or(|b| c.rank() < b.rank()) {
                cur = Some(c);
            }
        }
        let b = cur.expect("generation 0 has the base design");
        so_far.push(b.robust);
        best_x.push(b.x.clone());
    }
    let per_var: Vec<(Vec<f64>, Vec<f64>)> = (0..spec.design.len())
        .map(|i| {
            (
                best_x.iter().map(|x| x[i]).collect(),
                res.generations.iter().map(|g| g.mean[i]).collect(),
            )
        })
        .collect();
    // Metres and radians are plotted in milli-units (the axis labels keep 3 digits).
    let (unit, k) = if spec.objective.ends_with("_m") {
        ("mm", 1e3)
    } else if spec.objective.ends_with("_rad") {
        ("mrad", 1e3)
    } else {
        ("", 1.0)
    };
    let so_far: Vec<f64> = so_far.iter().map(|v| v * k).collect();
    let gen_best: Vec<f64> = gen_best.iter().map(|v| v * k).collect();
    let unstable: Vec<f64> = res
        .generations
        .iter()
        .map(|g| g.candidates.iter().map(|c| c.unstable).sum::<usize>() as f64)
        .collect();
    let evaluated: Vec<f64> = res
        .generations
        .iter()
        .map(|g| (g.candidates.len() * spec.samples) as f64)
        .collect();
    let base_note = if res.base.robust.is_finite() {
        format!("base {:.4} {unit}", res.base.robust * k)
    } else {
        format!(
            "base unstable in {}/{} samples",
            res.base.unstable, spec.samples
        )
    };
    let mut panels = vec![Panel {
        title: format!(
            "{} {} over {} MC samples ({base_note})",
            spec.robust.name(),
            spec.objective,
            spec.samples
        ),
        x_label: "generation".into(),
        y_label: crate::output::units::axis_label(&spec.objective),
        series: vec![
            Series {
                label: "best so far".into(),
                x: &gens,
                y: &so_far,
                style: LineStyle::Solid,
            },
            Series {
                label: "generation best".into(),
                x: &gens,
                y: &gen_best,
                style: LineStyle::Markers,
            },
        ],
        equal_aspect: false,
    }];
    panels.push(Panel {
        title: "unstable (or failed) rollouts per generation".into(),
        x_label: "generation".into(),
        y_label: "rollouts".into(),
        series: vec![
            Series {
                label: "unstable".into(),
                x: &gens,
                y: &unstable,
                style: LineStyle::Solid,
            },
            Series {
                label: "run".into(),
                x: &gens,
                y: &evaluated,
                style: LineStyle::Dashed,
            },
        ],
        equal_aspect: false,
    });
    for (d, (bx, mx)) in spec.design.iter().zip(&per_var) {
        panels.push(Panel {
            title: format!("{} [{}, {}]", d.name, d.lo, d.hi),
            x_label: "generation".into(),
            y_label: d.name.clone(),
            series: vec![
                Series {
                    label: "best so far".into(),
                    x: &gens,
                    y: bx,
                    style: LineStyle::Solid,
                },
                Series {
                    label: "CMA-ES mean".into(),
                    x: &gens,
                    y: mx,
                    style: LineStyle::Dashed,
                },
            ],
            equal_aspect: false,
        });
    }
    let fig = Figure {
        title: format!("flexarm tune {}", spec.file.display()),
        panels,
        columns: 2,
        panel_size: (640, 400),
    };
    write_png(&p, &fig).map_err(|e| out_err(&p, e))?;
    res.files.push(p);

    // summary.json
    let p = dir.join("summary.json");
    let rollouts_per_s = res.rollouts as f64 / res.wall_time_s.max(1e-9);
    let cand_json = |c: &Candidate| {
        serde_json::json!({
            "design": design_map(spec, &c.x),
            "robust_objective": json_num(c.robust),
            "unstable_samples": c.unstable,
            "per_sample_objective": c.per_sample.iter().map(|v| json_num(*v)).collect::<Vec<_>>(),
            "generation": c.generation,
            "candidate": c.candidate,
        })
    };
    let nominal = res.nominal.as_ref().map(|(a, b)| {
        serde_json::json!({
            "base": {"stable": a.stable, "metrics": a.metrics},
            "best": {"stable": b.stable, "metrics": b.metrics},
        })
    });
    let improvement = if res.base.robust.is_finite() && res.base.robust > 0.0 {
        json_num(100.0 * (res.base.robust - res.best.robust) / res.base.robust)
    } else {
        serde_json::Value::Null
    };
    let mut files: Vec<String> = res.files.iter().map(|f| f.display().to_string()).collect();
    files.push(p.display().to_string());
    let summary = serde_json::json!({
        "tune_file": spec.file.display().to_string(),
        "base_scenario": spec.base.file.display().to_string(),
        "objective": spec.objective,
        "robust": spec.robust.name(),
        "design_variables": spec.design.iter().map(|d| serde_json::json!({
            "name": d.name, "bounds": [d.lo, d.hi], "base": d.base, "sigma0": d.sigma0,
            "sets": match &d.target {
                DesignTarget::Path(p) => vec![p.resolved()],
                DesignTarget::Scale(t) => t.iter().map(|(p, b)| format!("{} = {b} × value", p.resolved())).collect(),
            },
        })).collect::<Vec<_>>(),
        "monte_carlo": {
            "samples": spec.samples,
            "seed": spec.mc_seed,
            "parameters": spec.monte_carlo.iter().map(|(p, d)| (p.as_str().to_string(), format!("{d:?}"))).collect::<BTreeMap<_, _>>(),
        },
        "cmaes": {
            "implementation": "flexarm::batch::cmaes (Hansen 2016 defaults, ask/tell, reflection at the bounds)",
            "population": res.generations.get(1).map_or(spec.cmaes.population.unwrap_or(0), |g| g.candidates.len()),
            "max_generations": spec.cmaes.max_generations,
            "sigma0": spec.cmaes.sigma0,
            "seed": spec.cmaes.seed,
            "final_sigma": res.generations.last().map_or(0.0, |g| g.sigma),
        },
        "best": cand_json(&res.best),
        "base": cand_json(&res.base),
        "improvement_over_base_pct": improvement,
        "nominal_plant": nominal,
        "thesis": thesis_reference(spec),
        "generations": res.generations.len().saturating_sub(1),
        "evaluations": res.evaluations,
        "rollouts": res.rollouts,
        "wall_time_s": res.wall_time_s,
        "rollouts_per_s": rollouts_per_s,
        "termination": res.termination,
        "first_rollout_error": res.first_error,
        "files": files,
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| out_err(&p, e))?;
    std::fs::write(&p, text + "\n").map_err(|e| out_err(&p, e))?;
    res.files.push(p);
    Ok(())
}
