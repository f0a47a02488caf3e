//! Parallel execution of rollouts with in-order delivery.

use super::params::{BaseScenario, ParamPath};
use super::rollout::RolloutRecord;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// How [`run_jobs`] runs.
#[derive(Debug, Clone, Default)]
pub struct ExecOptions {
    /// Worker threads (None: rayon's default, the number of logical CPUs).
    pub threads: Option<usize>,
    /// Report progress to the installed [`crate::progress::ProgressObserver`].
    pub progress: bool,
    /// When set to true, no new job is started (running ones finish and are delivered).
    pub cancel: Option<Arc<AtomicBool>>,
    /// Text in front of the progress bar.
    pub label: String,
    /// Keep each rollout's trajectory every this many control instants.
    pub trajectory_every: Option<usize>,
    /// Run the rollouts on this GPU context instead of the CPU threads (see
    /// [`super::gpu::select`]).
    pub gpu: Option<Arc<super::gpu::GpuContext>>,
}

pub use super::job::{RolloutError, run_one};

/// Runs `jobs` (index, values) in parallel on a rayon pool of `threads`; calls `on_done`
/// IN THE ORDER OF `jobs` (a reorder buffer) as results become available, so streamed
/// output is deterministic. Jobs are started in that order too, so when `cancel` is set
/// the finished jobs are always a prefix of `jobs`: no new job starts, the running ones
/// finish and are delivered. Progress goes to the installed [`crate::progress::ProgressObserver`].
/// Returns how many were completed (delivered).
pub fn run_jobs(
    base: &BaseScenario,
    jobs: &[(usize, Vec<(ParamPath, f64)>)],
    opts: &ExecOptions,
    mut on_done: impl FnMut(usize, Result<RolloutRecord, RolloutError>),
) -> usize {
    if jobs.is_empty() {
        return 0;
    }
    if let Some(ctx) = &opts.gpu {
        let gpu_opts = super::gpu::GpuJobOptions {
            threads: opts.threads,
            progress: opts.progress,
            cancel: opts.cancel.clone(),
            label: opts.label.clone(),
            trajectory_every: opts.trajectory_every,
        };
        return super::gpu::run_jobs_gpu(ctx, base, jobs, &gpu_opts, on_done);
    }
    let threads = opts
        .threads
        .unwrap_or_else(rayon::current_num_threads)
        .clamp(1, jobs.len());
    let bar = progress_bar(opts.progress, jobs.len() as u64, &opts.label);
    let never = Arc::new(AtomicBool::new(false));
    let cancel = opts.cancel.clone().unwrap_or(never);
    let next = AtomicUsize::new(0);
    let (tx, rx) =
        std::sync::mpsc::channel::<(usize, Option<Result<RolloutRecord, RolloutError>>)>();
    let mut delivered = 0;
    let work = |tx: std::sync::mpsc::Sender<_>| {
        loop {
            if cancel.load(Ordering::SeqCst) {
                break;
            }
            let k = next.fetch_add(1, Ordering::SeqCst);
            if k >= jobs.len() {
                break;
            }
            let r = run_one(base, &jobs[k].1, opts.trajectory_every);
            if tx.send((k, Some(r))).is_err() {
                break;
            }
        }
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
    let mut receive =
        |rx: std::sync::mpsc::Receiver<(usize, Option<Result<RolloutRecord, RolloutError>>)>| {
            let mut buffer: BTreeMap<usize, Result<RolloutRecord, RolloutError>> = BTreeMap::new();
            let mut want = 0;
            for (k, r) in rx.iter() {
                if let Some(r) = r {
                    buffer.insert(k, r);
                }
                while let Some(r) = buffer.remove(&want) {
                    on_done(jobs[want].0, r);
                    want += 1;
                    delivered += 1;
                    bar.inc(1);
                }
            }
        };
    match pool {
        Ok(pool) => pool.in_place_scope(|s| {
            for _ in 0..threads {
                let tx = tx.clone();
                s.spawn(|_| work(tx));
            }
            drop(tx);
            receive(rx);
        }),
        Err(_) => {
            // No pool could be built: run on this thread.
            work(tx);
            receive(rx);
        }
    }
    bar.finish_and_clear();
    delivered
}

pub(crate) use super::job::progress_bar;
