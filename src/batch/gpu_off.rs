//! Without the `gpu` feature there is no device: [`GpuContext`] has no value, so every path
//! that would run kernels is unreachable, [`select`] and [`select_sized`] choose the CPU for
//! `auto` and refuse `gpu` with the reason.

pub use super::backend::{AdapterInfo, Backend, GpuError, Precision};
use super::rollout::RolloutRecord;
use crate::control::Controller;
use crate::scenario::Scenario;

/// A GPU device context; none exists without the `gpu` feature (the type has no value).
#[derive(Debug)]
pub enum GpuContext {}

impl GpuContext {
    /// Always [`GpuError::NotBuilt`].
    pub fn new() -> Result<GpuContext, GpuError> {
        Err(GpuError::NotBuilt)
    }
    /// Always [`GpuError::NotBuilt`].
    pub fn with_precision(_precision: Precision) -> Result<GpuContext, GpuError> {
        Err(GpuError::NotBuilt)
    }
    /// The adapter (unreachable: there is no context).
    pub fn info(&self) -> &AdapterInfo {
        match *self {}
    }
}

/// Integration steps of one rollout of `sc` (duration / dt).
pub fn rollout_steps(sc: &Scenario) -> f64 {
    (sc.spec.simulation.duration / sc.plant.dt()).round()
}

/// [`select_sized`] in f32 for a batch of unknown size.
pub fn select(
    backend: Backend,
    sc: &Scenario,
    c: &Controller,
    trajectories: bool,
) -> Result<Option<std::sync::Arc<GpuContext>>, GpuError> {
    select_sized(backend, Precision::F32, sc, c, trajectories, None)
}

/// The engine for `backend`: the CPU (`Ok(None)`) for `auto` and `cpu`; for `gpu` the error
/// [`GpuError::NotBuilt`] (refused).
pub fn select_sized(
    backend: Backend,
    _precision: Precision,
    _sc: &Scenario,
    _c: &Controller,
    _trajectories: bool,
    _batch_steps: Option<f64>,
) -> Result<Option<std::sync::Arc<GpuContext>>, GpuError> {
    match backend {
        Backend::Gpu => Err(GpuError::Refused(Box::new(GpuError::NotBuilt))),
        Backend::Auto | Backend::Cpu => Ok(None),
    }
}

pub use super::job::GpuJobOptions;

/// Runs jobs on a context (unreachable: there is no context).
pub fn run_jobs_gpu(
    ctx: &GpuContext,
    _base: &super::params::BaseScenario,
    _jobs: &[(usize, Vec<(super::params::ParamPath, f64)>)],
    _opts: &GpuJobOptions,
    _on_done: impl FnMut(usize, Result<RolloutRecord, super::job::RolloutError>),
) -> usize {
    match *ctx {}
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without the `gpu` feature a context is a typed error that says so.
    #[test]
    fn no_context_without_the_gpu_feature() {
        assert_eq!(GpuContext::new().unwrap_err(), GpuError::NotBuilt);
        let e = GpuContext::with_precision(Precision::F64).unwrap_err();
        assert!(e.to_string().contains("without the `gpu` feature"), "{e}");
    }
}
