//! The batch entry point of the library: one rollout of a base scenario per index of
//! equal-length override arrays, run by the batch executor ([`super::exec::run_jobs`], CPU
//! threads or the GPU kernels) and returned as columns.
//!
//! ```
//! use flexarm::prelude::*;
//! let base = BaseScenario::load(std::path::Path::new("scenarios/trlfj_swarm.toml"))?;
//! let out = run_overrides(
//!     &base,
//!     &[
//!         ("controller.alpha", vec![10.0, 30.0]),
//!         ("simulation.duration", vec![0.2, 0.2]), // s: short rollouts for the example
//!     ],
//!     Backend::Cpu,
//! )?;
//! assert_eq!(out.len(), 2);
//! assert_eq!(out.stable, vec![true, true]);
//! assert_eq!(out.overrides["controller.alpha"], vec![10.0, 30.0]);
//! assert!(out.metrics["tip.max_err_m"].iter().all(|e| e.is_finite()));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::backend::{Backend, Precision};
use super::exec::{ExecOptions, run_jobs};
use super::params::{BaseScenario, ParamPath};
use super::rollout::metric_names;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Error of [`run_overrides`] before any rollout runs.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// An override path is not a settable number of the scenario.
    #[error("{file}: override '{path}': {message}")]
    Path {
        /// The base scenario file.
        file: String,
        /// The override path as given.
        path: String,
        /// What is wrong (with the nearest valid paths).
        message: String,
    },
    /// An override array's length differs from the first one's.
    #[error(
        "{file}: override '{path}' has {len} values, '{first}' has {expected}: the arrays must \
         have equal lengths (one rollout per index)"
    )]
    Length {
        /// The base scenario file.
        file: String,
        /// The override path.
        path: String,
        /// Its number of values.
        len: usize,
        /// The first override.
        first: String,
        /// The first override's number of values.
        expected: usize,
    },
    /// The same path is given twice.
    #[error("{file}: override '{path}' is given twice")]
    Duplicate {
        /// The base scenario file.
        file: String,
        /// The override path.
        path: String,
    },
    /// No override, or arrays of length 0.
    #[error("{file}: no rollout to run (no override or empty arrays)")]
    Empty {
        /// The base scenario file.
        file: String,
    },
    /// `threads` = 0.
    #[error("threads = 0: must be at least 1")]
    Threads,
    /// The backend cannot be honoured (`Backend::Gpu` without an adapter, or a scenario the
    /// kernels do not implement), or its controller cannot be built.
    #[error("{file}: backend {backend}: {message}")]
    Backend {
        /// The base scenario file.
        file: String,
        /// The backend asked for.
        backend: Backend,
        /// Why not.
        message: String,
    },
}

/// How [`run_overrides_with`] runs.
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Which engine runs the rollouts.
    pub backend: Backend,
    /// Floating-point precision of the GPU kernels.
    pub precision: Precision,
    /// Worker threads (None: all logical CPUs).
    pub threads: Option<usize>,
    /// Report progress to the installed [`crate::progress::ProgressObserver`].
    pub progress: bool,
    /// When set, no new rollout starts; the finished ones are returned (a prefix).
    pub cancel: Option<Arc<AtomicBool>>,
}

/// The results of a batch as columns, one entry per rollout in index order.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchColumns {
    /// The override values, keyed by the paths as given.
    pub overrides: BTreeMap<String, Vec<f64>>,
    /// Every metric a rollout of this scenario may report (the sweep's metric columns:
    /// `tip.max_err_m`, `joints.<name>.rmse_rad`, …; units in the names), NaN where a rollout
    /// lacks it (no desired motion, unstable, failed).
    pub metrics: BTreeMap<String, Vec<f64>>,
    /// False when the rollout diverged or failed.
    pub stable: Vec<bool>,
    /// Time of the divergence, s (NaN when stable).
    pub unstable_t_s: Vec<f64>,
    /// Integration steps taken (0 when the rollout failed).
    pub steps: Vec<usize>,
    /// Why a rollout could not run (its values are invalid, its controller cannot be built);
    /// None when it ran.
    pub error: Vec<Option<String>>,
    /// "cpu", or "gpu: " and the adapter.
    pub backend: String,
    /// False when the batch was cancelled: the columns then hold the finished prefix.
    pub complete: bool,
}

impl BatchColumns {
    /// Number of rollouts returned.
    pub fn len(&self) -> usize {
        self.stable.len()
    }
    /// True when no rollout was returned.
    pub fn is_empty(&self) -> bool {
        self.stable.is_empty()
    }
}

/// One rollout of `base` per index of the equal-length override arrays (`(path, values)`,
/// paths as in sweep files, e.g. `controller.alpha`, `plant.true_friction.elbow.scale`), on
/// `backend` with all logical CPUs. The metrics equal those of the same scenario run alone
/// ([`crate::scenario::Scenario::run`]) bit for bit on the CPU.
pub fn run_overrides<S: AsRef<str>, V: AsRef<[f64]>>(
    base: &BaseScenario,
    overrides: &[(S, V)],
    backend: Backend,
) -> Result<BatchColumns, BatchError> {
    run_overrides_with(
        base,
        overrides,
        &BatchOptions {
            backend,
            ..Default::default()
        },
    )
}

/// [`run_overrides`] with threads, GPU precision, progress and cancellation.
pub fn run_overrides_with<S: AsRef<str>, V: AsRef<[f64]>>(
    base: &BaseScenario,
    overrides: &[(S, V)],
    opts: &BatchOptions,
) -> Result<BatchColumns, BatchError> {
    let file = base.file.display().to_string();
    if opts.threads == Some(0) {
        return Err(BatchError::Threads);
    }
    let mut paths: Vec<ParamPath> = Vec::with_capacity(overrides.len());
    for (name, values) in overrides {
        let name = name.as_ref();
        let bad = |e: crate::batch::params::ParamError| BatchError::Path {
            file: file.clone(),
            path: name.to_string(),
            message: e.to_string(),
        };
        let p = ParamPath::parse(name).map_err(bad)?;
        base.check_path(&p).map_err(bad)?;
        if paths.iter().any(|q| q.resolved() == p.resolved()) {
            return Err(BatchError::Duplicate {
                file: file.clone(),
                path: name.to_string(),
            });
        }
        let (first, expected) = (overrides[0].0.as_ref(), overrides[0].1.as_ref().len());
        if values.as_ref().len() != expected {
            return Err(BatchError::Length {
                file: file.clone(),
                path: name.to_string(),
                len: values.as_ref().len(),
                first: first.to_string(),
                expected,
            });
        }
        paths.push(p);
    }
    let n = overrides.first().map_or(0, |o| o.1.as_ref().len());
    if n == 0 {
        return Err(BatchError::Empty { file });
    }
    let jobs: Vec<(usize, Vec<(ParamPath, f64)>)> = (0..n)
        .map(|k| {
            let values = paths
                .iter()
                .zip(overrides)
                .map(|(p, (_, v))| (p.clone(), v.as_ref()[k]))
                .collect();
            (k, values)
        })
        .collect();
    let gpu = select(base, opts, n, &file)?;
    let backend = gpu
        .as_ref()
        .map_or("cpu".to_string(), |g| format!("gpu: {}", g.info()));
    let exec = ExecOptions {
        threads: opts.threads,
        progress: opts.progress,
        cancel: opts.cancel.clone(),
        label: "batch".into(),
        trajectory_every: None,
        gpu,
    };
    let names = metric_names(&base.scenario);
    let mut out = BatchColumns {
        overrides: BTreeMap::new(),
        metrics: names.iter().map(|m| (m.clone(), Vec::new())).collect(),
        stable: Vec::with_capacity(n),
        unstable_t_s: Vec::with_capacity(n),
        steps: Vec::with_capacity(n),
        error: Vec::with_capacity(n),
        backend,
        complete: false,
    };
    let done = run_jobs(base, &jobs, &exec, |_, r| match r {
        Ok(rec) => {
            for (m, col) in out.metrics.iter_mut() {
                col.push(rec.metrics.get(m).copied().unwrap_or(f64::NAN));
            }
            out.stable.push(rec.stable);
            out.unstable_t_s.push(rec.unstable_t_s.unwrap_or(f64::NAN));
            out.steps.push(rec.steps);
            out.error.push(None);
        }
        Err(e) => {
            for col in out.metrics.values_mut() {
                col.push(f64::NAN);
            }
            out.stable.push(false);
            out.unstable_t_s.push(f64::NAN);
            out.steps.push(0);
            out.error.push(Some(e.to_string()));
        }
    });
    for (name, values) in overrides {
        out.overrides
            .insert(name.as_ref().to_string(), values.as_ref()[..done].to_vec());
    }
    out.complete = done == n;
    Ok(out)
}

/// The GPU context for `opts.backend`, or None for the CPU.
fn select(
    base: &BaseScenario,
    opts: &BatchOptions,
    n: usize,
    file: &str,
) -> Result<Option<Arc<super::gpu::GpuContext>>, BatchError> {
    if opts.backend == Backend::Cpu {
        return Ok(None);
    }
    let fail = |message: String| BatchError::Backend {
        file: file.to_string(),
        backend: opts.backend,
        message,
    };
    let c = crate::scenario::build::build_controller_with(&base.scenario, Some(&base.ff_cache))
        .map_err(|e| fail(e.to_string()))?;
    let steps = n as f64 * super::gpu::rollout_steps(&base.scenario);
    super::gpu::select_sized(
        opts.backend,
        opts.precision,
        &base.scenario,
        &c,
        false,
        Some(steps),
    )
    .map_err(|e| fail(e.to_string()))
}
