//! Batch rollouts: grid and Monte Carlo parameter sweeps of a base scenario
//! (`flexarm sweep`).
//!
//! * [`params`]: parameter paths into a scenario and the base scenario of a sweep.
//! * [`montecarlo`]: seeded distributions of uncertain parameters.
//! * [`aggregate`]: robust aggregates over MC samples and Pareto fronts.
//! * [`rollout`]: one rollout and its flattened metrics (the one call into the simulation).
//! * [`job`]: one job on the CPU and the progress bar, below both executors.
//! * [`exec`]: parallel execution with in-order delivery, cancellation and progress.
//! * [`gpu`]: the same rollouts on wgpu compute kernels (`--backend gpu|auto`).
//! * [`sweep`]: sweep files, `results.csv`, `summary.json`, shards, resume and merge.
//! * [`charts`]: the sweep's heat maps, histograms and Pareto plot.
//! * [`tune`]: robust tuning of design variables by CMA-ES (`flexarm tune`).

pub mod aggregate;
pub mod charts;
pub mod exec;
pub mod gpu;
pub mod job;
pub mod montecarlo;
pub mod params;
pub mod rollout;
pub mod sweep;
pub mod tune;
