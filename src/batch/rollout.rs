//! One closed-loop rollout and its flattened metrics: the only place where the batch engine
//! calls the simulation core.

use crate::scenario::Scenario;
use crate::scenario::runner::{self, RunError, RunOptions};
use std::collections::BTreeMap;

/// Metrics of one rollout, flattened from [`runner::Summary`]: `"tip.max_err_m"`,
/// `"tip.rmse_m"`, `"tip.final_err_m"` (m), `"joints.<name>.rmse_rad"`, `max_abs_err_rad`,
/// `final_err_rad` (rad), `max_norm_err_pct`, `sse_pct` (%). Missing (no desired motion, or
/// unstable) = absent.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutRecord {
    /// Metric name → value.
    pub metrics: BTreeMap<String, f64>,
    /// False when the simulation diverged.
    pub stable: bool,
    /// Time of the divergence, s.
    pub unstable_t_s: Option<f64>,
    /// Joint that diverged.
    pub unstable_joint: Option<String>,
    /// Integration steps taken.
    pub steps: usize,
    /// The decimated trajectory, when asked for ([`run_rollout_cached`]).
    pub trajectory: Option<Box<crate::scenario::runner::TimeSeries>>,
}

pub use crate::scenario::metrics::metric_names;

/// Flattens a run summary into a record.
pub fn record_of(s: &runner::Summary) -> RolloutRecord {
    let metrics = s.metrics();
    RolloutRecord {
        metrics,
        stable: s.stable,
        unstable_t_s: s.unstable.as_ref().map(|u| u.t),
        unstable_joint: s.unstable.as_ref().map(|u| u.joint.clone()),
        steps: s.steps,
        trajectory: None,
    }
}

/// Runs one rollout (no progress bar, nothing recorded: the metrics are accumulated the same
/// way whatever is recorded, so they equal `flexarm run`'s bit for bit) and flattens its
/// summary.
pub fn run_rollout(sc: &Scenario) -> Result<RolloutRecord, RunError> {
    run_rollout_cached(sc, None, None)
}

/// [`run_rollout`] taking the controller's feed-forward table from a batch's cache, and
/// keeping the trajectory every `trajectory_every` control instants when asked.
pub fn run_rollout_cached(
    sc: &Scenario,
    cache: Option<&crate::scenario::build::FeedForwardCache>,
    trajectory_every: Option<usize>,
) -> Result<RolloutRecord, RunError> {
    let opts = RunOptions {
        progress: false,
        record: trajectory_every.map_or(runner::Recording::Off, runner::Recording::Every),
        no_histories: true,
    };
    let res = runner::run_with(sc, opts, cache)?;
    let mut rec = record_of(&res.summary);
    if trajectory_every.is_some() {
        rec.trajectory = Some(Box::new(res.series));
    }
    Ok(rec)
}

/// Objective value for aggregation: the metric, or +inf when the rollout is unstable or
/// lacks it (NaN also becomes +inf).
pub fn objective(r: &RolloutRecord, name: &str) -> f64 {
    if !r.stable {
        return f64::INFINITY;
    }
    match r.metrics.get(name) {
        Some(v) if !v.is_nan() => *v,
        _ => f64::INFINITY,
    }
}
