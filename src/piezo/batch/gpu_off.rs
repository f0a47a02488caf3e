//! Without the `gpu` feature the piezo batch has no device kernel: [`run_gpu`] takes a
//! [`GpuContext`], which has no value in such a build.

use super::{ConfigTable, Metrics, Rollout};
use crate::batch::gpu::GpuContext;

/// Runs rollouts on a device (unreachable: without the `gpu` feature there is no context).
pub fn run_gpu(
    ctx: &GpuContext,
    _table: &ConfigTable,
    _rollouts: &[Rollout],
    _steps: usize,
    _on_done: &dyn Fn(usize),
) -> Result<Vec<Metrics>, super::PiezoBatchError> {
    match *ctx {}
}
