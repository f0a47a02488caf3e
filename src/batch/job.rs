//! One job of a batch on the CPU and the progress bar of a batch: the ground floor shared by
//! the CPU executor ([`super::exec`]) and the GPU executor ([`super::gpu`]), which runs the
//! jobs its kernels do not support through [`run_one`].

use super::backend::GpuError;
use super::montecarlo::McError;
use super::params::{BaseScenario, ParamPath};
use super::rollout::{RolloutRecord, run_rollout_cached};
use crate::scenario::ScenarioError;
use crate::scenario::runner::RunError;

/// Why one rollout of a batch gave no record (its row is then missing and the sweep says
/// which rollout and why). A rollout that diverges is not an error: its record says
/// unstable, when and where.
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    /// The base with the rollout's values set is not a valid scenario (the message names the
    /// key and the value).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The rollout could not start (a controller that cannot be built, …).
    #[error(transparent)]
    Run(#[from] RunError),
    /// The simulation panicked (a bug: the message is the panic's).
    #[error("the simulation panicked: {message}")]
    Panicked {
        /// The panic's message.
        message: String,
    },
    /// The device could not run it (on `--backend gpu`; `auto` hands it to the CPU).
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// Its Monte Carlo values could not be drawn.
    #[error(transparent)]
    Draw(#[from] McError),
}

/// Runs one job: the base scenario with `values` set, then the rollout; errors (invalid
/// values, a controller that cannot be built, a panic in the simulation) are
/// [`RolloutError`]s.
pub fn run_one(
    base: &BaseScenario,
    values: &[(ParamPath, f64)],
    trajectory_every: Option<usize>,
) -> Result<RolloutRecord, RolloutError> {
    let sc = base.scenario_with(values)?;
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_rollout_cached(&sc, Some(&base.ff_cache), trajectory_every)
    }));
    match res {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(e.into()),
        Err(p) => Err(RolloutError::Panicked {
            message: p
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| p.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)")
                .to_string(),
        }),
    }
}

/// The progress of a batch of `len` rollouts, reported to the installed
/// [`crate::progress::ProgressObserver`] when `show` (silent otherwise; the CLI installs a
/// terminal bar with rollouts/s and ETA).
pub fn progress_bar(show: bool, len: u64, label: &str) -> crate::progress::Task {
    crate::progress::task(show, len, label)
}

/// How the GPU executor (`batch::gpu::run_jobs_gpu`) runs (the GPU executor's share of the batch engine's options).
#[derive(Debug, Clone, Default)]
pub struct GpuJobOptions {
    /// Threads that build the scenarios and controllers (None: all CPUs).
    pub threads: Option<usize>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// When set to true, no new device batch is started.
    pub cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Text in front of the progress bar.
    pub label: String,
    /// Keep each rollout's trajectory every this many control instants.
    pub trajectory_every: Option<usize>,
}
