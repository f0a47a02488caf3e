//! The one batch engine behind every sweep: a [`Family`] of rollouts says how a job is made
//! from an index, how a block of jobs runs and how a record becomes a row; the engine alone
//! owns everything around that (after Drake's `MonteCarloSimulation`: a factory and an
//! output function, not a second engine):
//!
//! * index → job, shards ([`Shard`]: contiguous index blocks),
//! * streaming rows to `results.csv` in index order (the `csv` crate), flushed row by row,
//! * resume with torn-line recovery (a killed process leaves at most one line without its
//!   newline; it is dropped) and the check that the rows present are this sweep's,
//! * merge of shard directories in bounded memory (rows are copied, never held),
//! * output ownership (which files `--force` may remove: the family names them),
//! * run facts summed over resumed invocations and merged shards, progress bar, Ctrl-C.
//!
//! The arm sweeps ([`crate::batch::sweep`]) and the piezo sweeps
//! ([`crate::piezo::batch::sweep`]) are the two families.

pub mod results;

pub use results::{NotANumber, ResultsReader, copy_side_dir, for_each_row};

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Error of the engine: an output problem (names the file) or a failed job (names the
/// rollout index; the family adds what it knows about it).
#[derive(Debug, Clone, PartialEq)]
pub enum EngineError {
    /// Reading or writing an output failed, or an output is in the way.
    Output {
        /// File or directory.
        file: String,
        /// What went wrong.
        message: String,
    },
    /// A block of rollouts could not run (e.g. the device failed or is missing).
    Block {
        /// First rollout index of the block.
        first: usize,
        /// What went wrong.
        message: String,
    },
    /// The job of rollout `index` could not be made or run.
    Job {
        /// Rollout index.
        index: usize,
        /// What went wrong.
        message: String,
    },
}

impl std::fmt::Display for EngineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EngineError::Output { file, message } => write!(f, "{file}: {message}"),
            EngineError::Block { first, message } => {
                write!(f, "rollouts from {first}: {message}")
            }
            EngineError::Job { index, message } => write!(f, "rollout {index}: {message}"),
        }
    }
}

impl std::error::Error for EngineError {}

/// An output error naming `file`.
pub fn io_err(file: &Path, e: impl std::fmt::Display) -> EngineError {
    EngineError::Output {
        file: file.display().to_string(),
        message: e.to_string(),
    }
}

/// A `--shard` text that is not `i/N` with 0 ≤ i < N.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--shard '{text}': {why} (expected i/N with 0 ≤ i < N)")]
pub struct ShardError {
    /// The text given.
    pub text: String,
    /// What is wrong with it.
    pub why: &'static str,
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
    pub fn parse(s: &str) -> Result<Shard, ShardError> {
        let bad = |why: &'static str| ShardError {
            text: s.to_string(),
            why,
        };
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

    /// The index range [lo, hi) of this shard among `total` rollouts: [⌊i·R/N⌋, ⌊(i+1)·R/N⌋).
    pub fn range(&self, total: usize) -> (usize, usize) {
        let at = |i: usize| ((i as u128 * total as u128) / self.count as u128) as usize;
        (at(self.index), at(self.index + 1))
    }

    /// `i/N` as summary.json records it.
    pub fn label(&self) -> String {
        format!("{}/{}", self.index, self.count)
    }
}

/// What a block of jobs runs with: threads, the cancellation flag and the progress tick.
pub struct Exec<'a> {
    /// Worker threads (≥ 1).
    pub threads: usize,
    /// Once set, no new job (or block) starts; running ones finish and are delivered.
    pub cancel: &'a Arc<AtomicBool>,
    /// Advances the progress bar by this many rollouts.
    pub tick: &'a (dyn Fn(u64) + Sync),
}

/// A family of rollouts (the arm sweeps, the piezo sweeps): what differs between them. The
/// engine ([`run`], [`merge`]) does the rest.
pub trait Family {
    /// A job: what one rollout needs beyond the family (e.g. the values set).
    type Job;
    /// What one rollout gives.
    type Record;
    /// Why a job could not be made or run, why a block failed, why a row read back is not
    /// this sweep's (the family's typed error; the engine names the index or the file).
    type Error: std::fmt::Display;
    /// Number of rollouts of the whole sweep.
    fn rollouts(&self) -> usize;
    /// Column names of results.csv.
    fn header(&self) -> Vec<String>;
    /// The job of rollout `index`.
    fn job(&self, index: usize) -> Result<Self::Job, Self::Error>;
    /// Runs `jobs` (index, job), calling `done` IN THE ORDER OF `jobs`; stops starting work
    /// once `exec.cancel` is set, so the delivered jobs are a prefix. An `Err` of the
    /// block as a whole (e.g. the device failed) ends the run.
    fn run_block(
        &self,
        jobs: &[(usize, Self::Job)],
        exec: &Exec<'_>,
        done: &mut dyn FnMut(usize, Result<Self::Record, Self::Error>),
    ) -> Result<(), Self::Error>;
    /// The fields of rollout `index`'s row, in [`Family::header`] order.
    fn row(&self, index: usize, job: &Self::Job, record: &Self::Record) -> Vec<String>;
    /// Integration steps a record took (for steps/s).
    fn steps(&self, record: &Self::Record) -> usize;
    /// Checks that a row read back (resume, merge) is rollout `index` of this sweep; the
    /// message says why not.
    fn check_row(&self, _index: usize, _row: &csv::StringRecord) -> Result<(), Self::Error> {
        Ok(())
    }
    /// Writes what a record has besides its row (e.g. a trajectory file) into `dir`.
    fn side_output(
        &self,
        _dir: &Path,
        _index: usize,
        _record: &Self::Record,
    ) -> Result<(), EngineError> {
        Ok(())
    }
    /// Is `name`, a plain file in the output directory, one this family writes (and so
    /// `--force` removes)? `results.csv` and `summary.json` always are.
    fn owns(&self, name: &str) -> bool;
    /// A subdirectory the family writes (removed by `--force`, copied by [`merge`]).
    fn side_dir(&self) -> Option<&str> {
        None
    }
    /// Rollouts per block: rows are written as they come, cancellation is checked between
    /// blocks (and by the family within one).
    fn block_size(&self) -> usize {
        8192
    }
}

/// Options of [`run`].
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Worker threads (None: all CPUs).
    pub threads: Option<usize>,
    /// Continue an interrupted sweep in `out` (keep the rows present; they must be this
    /// sweep's).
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
    /// Text in front of the progress bar.
    pub label: String,
}

/// Facts about the invocation(s), for summary.json: summed over the invocations of a resumed
/// sweep and over merged shards (threads: the most of them).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunFacts {
    /// Worker threads.
    pub threads: usize,
    /// Wall time of the rollouts, s.
    pub wall_time_s: f64,
    /// Rollouts run.
    pub rollouts_run: usize,
    /// Integration steps of those rollouts.
    pub steps_run: usize,
}

impl RunFacts {
    /// Adds the run fields of a summary.json (`wall_time_s`, `rollouts_run`, `steps_run`;
    /// `threads` as the maximum); absent fields count 0.
    pub fn add_summary(&mut self, v: &serde_json::Value) {
        self.threads = self
            .threads
            .max(v["threads"].as_u64().unwrap_or(0) as usize);
        self.wall_time_s += v["wall_time_s"].as_f64().unwrap_or(0.0);
        self.rollouts_run += v["rollouts_run"].as_u64().unwrap_or(0) as usize;
        self.steps_run += v["steps_run"].as_u64().unwrap_or(0) as usize;
    }

    /// Rollouts per second of wall time (0 without wall time).
    pub fn rollouts_per_s(&self) -> f64 {
        per_s(self.rollouts_run, self.wall_time_s)
    }

    /// Steps per second of wall time (0 without wall time).
    pub fn steps_per_s(&self) -> f64 {
        per_s(self.steps_run, self.wall_time_s)
    }
}

fn per_s(n: usize, t: f64) -> f64 {
    if t > 0.0 { n as f64 / t } else { 0.0 }
}

/// What [`run`] did.
#[derive(Debug)]
pub struct RunReport {
    /// The index range [lo, hi) of this run.
    pub range: (usize, usize),
    /// Rows in results.csv now.
    pub rows: usize,
    /// Rollouts this invocation ran.
    pub ran: usize,
    /// Run facts of this invocation plus those of the earlier ones (resume).
    pub facts: RunFacts,
    /// The earlier summary.json of a resumed sweep (its family-specific run fields).
    pub previous: Option<serde_json::Value>,
    /// The first failed job (the rows before it are written; the run stopped there).
    pub failed: Option<EngineError>,
}

impl RunReport {
    /// Every rollout of the range is in results.csv.
    pub fn complete(&self) -> bool {
        self.rows == self.range.1 - self.range.0
    }
}

/// The results file of an output directory.
pub fn results_path(dir: &Path) -> PathBuf {
    dir.join("results.csv")
}

/// Removes what a family writes in `dir`: results.csv, results.parquet, summary.json, the files it
/// [`Family::owns`] and its [`Family::side_dir`]; everything else is left alone.
pub fn remove_owned<F: Family + ?Sized>(fam: &F, dir: &Path) -> Result<(), EngineError> {
    if let Some(s) = fam.side_dir() {
        let p = dir.join(s);
        if p.is_dir() {
            std::fs::remove_dir_all(&p).map_err(|e| io_err(&p, e))?;
        }
    }
    for p in owned_files(fam, dir) {
        std::fs::remove_file(&p).map_err(|er| io_err(&p, er))?;
    }
    Ok(())
}

/// The files in `dir` (not below it) that a family writes: results.csv, results.parquet,
/// summary.json and those it [`Family::owns`], sorted.
fn owned_files<F: Family + ?Sized>(fam: &F, dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = rd
        .flatten()
        .filter(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            (name == "results.csv"
                || name == "results.parquet"
                || name == "summary.json"
                || fam.owns(&name))
                && e.path().is_file()
        })
        .map(|e| e.path())
        .collect();
    out.sort();
    out
}

/// Reads summary.json of `dir` (None if absent or unreadable).
pub fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()
}

/// Runs a family's sweep (or its shard) into `opts.out`'s results.csv, streamed in index
/// order. An existing results.csv is an error unless `resume` (its complete rows must be
/// rollouts lo, lo+1, … of this sweep; a torn last line is dropped) or `force` (the
/// family's outputs are removed first). A failed job stops the run after the rows before it
/// ([`RunReport::failed`]); an output error is returned.
pub fn run<F: Family + ?Sized>(fam: &F, opts: &RunOptions) -> Result<RunReport, EngineError> {
    let total = fam.rollouts();
    let (lo, hi) = opts.shard.map_or((0, total), |s| s.range(total));
    let dir = &opts.out;
    let results = results_path(dir);
    let header = fam.header();
    let mut done = 0usize;
    let mut previous = None;
    if results.exists() {
        if opts.force {
            remove_owned(fam, dir)?;
        } else if opts.resume {
            done = results::recover(fam, &results, &header, lo, hi)?;
            previous = read_summary(dir);
        } else {
            return Err(io_err(
                &results,
                "exists: use --resume to continue this sweep, or --force to start over",
            ));
        }
    } else if !opts.force
        && !opts.resume
        && let Some(p) = owned_files(fam, dir).first()
    {
        // No results.csv, so not this sweep's output: a file of the name the sweep would
        // write is someone else's and is not overwritten.
        return Err(io_err(
            p,
            "exists, and the folder holds no sweep's results.csv: the sweep would overwrite \
             it; use another --out, or --force to replace it",
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    if !results.exists() {
        results::write_header(&results, &header)?;
    }
    if let Some(s) = fam.side_dir() {
        let p = dir.join(s);
        std::fs::create_dir_all(&p).map_err(|e| io_err(&p, e))?;
    }
    let mut pending = lo + done..hi;
    if let Some(k) = opts.stop_after {
        pending.end = pending.end.min(pending.start + k);
    }
    let threads = opts
        .threads
        .unwrap_or_else(rayon::current_num_threads)
        .max(1);
    let cancel = opts
        .cancel
        .clone()
        .unwrap_or_else(|| Arc::new(AtomicBool::new(false)));
    let bar = progress_bar(opts.progress, pending.len() as u64, &opts.label);
    let tick = |n: u64| bar.inc(n);
    let exec = Exec {
        threads,
        cancel: &cancel,
        tick: &tick,
    };
    let mut out = results::RowWriter::append(&results)?;
    let start = std::time::Instant::now();
    let (mut ran, mut steps) = (0usize, 0usize);
    let mut failed: Option<EngineError> = None;
    let mut write_err: Option<EngineError> = None;
    let mut at = pending.start;
    while at < pending.end && failed.is_none() && write_err.is_none() {
        if cancel.load(Ordering::SeqCst) {
            break;
        }
        let end = at.saturating_add(fam.block_size().max(1)).min(pending.end);
        let mut jobs = Vec::with_capacity(end - at);
        let mut make_err = None;
        for i in at..end {
            match fam.job(i) {
                Ok(j) => jobs.push((i, j)),
                Err(m) => {
                    make_err = Some(EngineError::Job {
                        index: i,
                        message: m.to_string(),
                    });
                    break;
                }
            }
        }
        let mut k = 0usize;
        let block = fam.run_block(&jobs, &exec, &mut |index, r| {
            let pos = k;
            k += 1;
            if failed.is_some() || write_err.is_some() {
                return;
            }
            debug_assert_eq!(jobs[pos].0, index, "jobs delivered out of order");
            match r {
                Ok(rec) => {
                    if let Err(e) = fam.side_output(dir, index, &rec) {
                        write_err = Some(e);
                        cancel.store(true, Ordering::SeqCst);
                        return;
                    }
                    let fields = fam.row(index, &jobs[pos].1, &rec);
                    if let Err(e) = out.write(&fields) {
                        write_err = Some(e);
                        cancel.store(true, Ordering::SeqCst);
                        return;
                    }
                    steps += fam.steps(&rec);
                    ran += 1;
                }
                Err(m) => {
                    failed = Some(EngineError::Job {
                        index,
                        message: m.to_string(),
                    });
                    cancel.store(true, Ordering::SeqCst);
                }
            }
        });
        if let Err(m) = block {
            bar.finish_and_clear();
            return Err(EngineError::Block {
                first: at,
                message: m.to_string(),
            });
        }
        if failed.is_none() {
            failed = make_err;
        }
        if k < jobs.len() || failed.is_some() {
            break; // cancelled or failed within the block
        }
        at = end;
    }
    bar.finish_and_clear();
    drop(out);
    if let Some(e) = write_err {
        return Err(e);
    }
    let mut facts = RunFacts {
        threads,
        wall_time_s: start.elapsed().as_secs_f64(),
        rollouts_run: ran,
        steps_run: steps,
    };
    if let Some(p) = &previous {
        let t = facts.threads;
        facts.add_summary(p);
        facts.threads = t;
    }
    Ok(RunReport {
        range: (lo, hi),
        rows: done + ran,
        ran,
        facts,
        previous,
        failed,
    })
}

/// What [`merge`] did.
#[derive(Debug)]
pub struct MergeReport {
    /// The shards' summary.json files, in the order of the arguments.
    pub summaries: Vec<serde_json::Value>,
    /// Their run facts, summed.
    pub facts: RunFacts,
    /// Rows in the merged results.csv.
    pub rows: usize,
    /// The rows are exactly rollouts 0, 1, …, total − 1.
    pub complete: bool,
    /// Length of the run of rows 0, 1, 2, … at the start of the merged file.
    pub prefix: usize,
}

/// The shards' summary.json files (each must exist and name the same sweep file) and their
/// summed run facts. Returns the sweep file they name.
pub fn shard_summaries(
    dirs: &[PathBuf],
    out: &Path,
) -> Result<(String, Vec<serde_json::Value>, RunFacts), EngineError> {
    if dirs.is_empty() {
        return Err(io_err(
            out,
            "sweep merge needs at least one shard directory",
        ));
    }
    let mut sweep_file: Option<String> = None;
    let mut facts = RunFacts::default();
    let mut all = Vec::new();
    for d in dirs {
        let sp = d.join("summary.json");
        let text = std::fs::read_to_string(&sp).map_err(|e| io_err(&sp, e))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| io_err(&sp, e))?;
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
        facts.add_summary(&v);
        all.push(v);
    }
    Ok((sweep_file.unwrap_or_default(), all, facts))
}

/// Joins the results.csv of shard directories into `out`'s, streaming (bounded memory):
/// the shards are ordered by their first rollout index and their rows copied in index
/// order; every header must be the family's, every row must pass [`Family::check_row`] and
/// no index may appear twice. The result is byte-identical to the unsharded sweep's when
/// the shards cover it. The family's side directories are copied along. An earlier sweep's
/// outputs in `out` (not one of the shards) are removed first.
pub fn merge<F: Family + ?Sized>(
    fam: &F,
    dirs: &[PathBuf],
    out: &Path,
    facts: RunFacts,
    summaries: Vec<serde_json::Value>,
) -> Result<MergeReport, EngineError> {
    let header = fam.header();
    // Order the shards by their first index (empty shards last, they add nothing).
    let mut firsts = Vec::new();
    for d in dirs {
        let rp = results_path(d);
        let mut r = ResultsReader::open(&rp)?;
        if r.header() != header.as_slice() {
            if r.header().is_empty() {
                continue;
            }
            return Err(io_err(
                &rp,
                "its header differs from this sweep file's (changed since?) or from the other \
                 shards'",
            ));
        }
        let first = r.next_row()?.map(|(i, _)| i);
        firsts.push((first.unwrap_or(usize::MAX), rp));
    }
    firsts.sort();
    if out.join("results.csv").exists() && !dirs.iter().any(|d| d == out) {
        remove_owned(fam, out)?;
    }
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let rp = results_path(out);
    let tmp = out.join("results.csv.merging");
    let mut w = results::RowWriter::create(&tmp, &header)?;
    let (mut rows, mut prefix, mut last): (usize, usize, Option<usize>) = (0, 0, None);
    for (_, p) in &firsts {
        let mut r = ResultsReader::open(p)?;
        while let Some((i, rec)) = r.next_row()? {
            if last.is_some_and(|l| i <= l) {
                let _ = std::fs::remove_file(&tmp);
                return Err(io_err(
                    out,
                    format!("rollout {i} appears in more than one shard (or out of order)"),
                ));
            }
            if let Err(m) = fam.check_row(i, &rec) {
                let _ = std::fs::remove_file(&tmp);
                return Err(io_err(p, m));
            }
            if i == prefix && prefix == rows {
                prefix += 1;
            }
            w.write_record(&rec)?;
            last = Some(i);
            rows += 1;
        }
    }
    w.flush()?;
    drop(w);
    std::fs::rename(&tmp, &rp).map_err(|e| io_err(&rp, e))?;
    if let Some(s) = fam.side_dir() {
        for d in dirs.iter().filter(|d| *d != out) {
            copy_side_dir(&d.join(s), &out.join(s))?;
        }
    }
    Ok(MergeReport {
        summaries,
        facts,
        rows,
        complete: rows == fam.rollouts() && prefix == rows,
        prefix,
    })
}

pub use super::job::progress_bar;

/// What kind of flexarm file `text` (parsed as `top`, if it parses) is when it is not a sweep
/// file: a robot (URDF), a tune file, a scenario, an FLP beam configuration. None when it
/// looks like a sweep file (`base` or `[piezo]`) or like nothing known.
pub fn other_file_kind(text: &str, top: Option<&toml::Table>) -> Option<&'static str> {
    let t = text.trim_start();
    if t.starts_with('<') {
        return Some("a robot description (URDF/XML)");
    }
    let top = top?;
    if top.contains_key("piezo") || (top.contains_key("base") && !top.contains_key("design")) {
        return None;
    }
    if top.contains_key("design") {
        Some("a tune file ([design])")
    } else if ["simulation", "plant", "controller", "trajectory", "robot"]
        .iter()
        .any(|k| top.contains_key(*k))
    {
        Some("a scenario file")
    } else if top.contains_key("beam") || top.contains_key("patch") {
        Some("a piezo beam (FLP) configuration")
    } else {
        None
    }
}

/// The message for a file of another kind given to `flexarm sweep`.
pub fn wants_a_sweep_file(kind: &str) -> String {
    format!(
        "this is {kind}, not a sweep file: flexarm sweep wants a sweep file (base = \
         \"scenario.toml\" or a [piezo] table, with [grid], [monte_carlo], [objectives])"
    )
}
