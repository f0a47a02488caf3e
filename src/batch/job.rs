//! One job of a batch on the CPU and the progress bar of a batch: the ground floor shared by
//! the CPU executor ([`super::exec`]) and the GPU executor ([`super::gpu`]), which runs the
//! jobs its kernels do not support through [`run_one`].

use super::params::{BaseScenario, ParamPath};
use super::rollout::{RolloutRecord, run_rollout_cached};

/// Runs one job: the base scenario with `values` set, then the rollout; errors (invalid
/// values, a controller that cannot be built, a panic in the simulation) become messages.
pub fn run_one(
    base: &BaseScenario,
    values: &[(ParamPath, f64)],
    trajectory_every: Option<usize>,
) -> Result<RolloutRecord, String> {
    let sc = base.scenario_with(values).map_err(|e| e.to_string())?;
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_rollout_cached(&sc, Some(&base.ff_cache), trajectory_every)
    }));
    match res {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(e.to_string()),
        Err(p) => Err(format!(
            "the simulation panicked: {}",
            p.downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| p.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)")
        )),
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
