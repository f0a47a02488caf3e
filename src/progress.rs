//! Progress reporting and cancellation hooks of the long library calls (scenario runs, batch
//! rollouts, gain studies).
//!
//! The library draws nothing itself: a long call asks the installed [`ProgressObserver`] for a
//! [`ProgressTask`] and reports to it how many of its units of work are done. Nothing is
//! installed by default (silent); the `flexarm` command line installs terminal progress bars,
//! a Python binding could install a callback. Cancellation is a shared flag
//! (`Arc<AtomicBool>`, e.g. [`crate::batch::exec::ExecOptions::cancel`]) that the caller sets
//! from a signal handler or another thread; a cancelled batch delivers the rollouts it
//! finished.
//!
//! ```
//! use flexarm::progress::{self, ProgressObserver, ProgressTask};
//! use std::sync::Arc;
//! use std::sync::atomic::{AtomicU64, Ordering};
//!
//! struct Count(Arc<AtomicU64>);
//! impl ProgressTask for Count {
//!     fn set_position(&self, done: u64) {
//!         self.0.store(done, Ordering::SeqCst);
//!     }
//! }
//! struct Observer(Arc<AtomicU64>);
//! impl ProgressObserver for Observer {
//!     fn start(&self, _label: &str, _total: u64) -> Box<dyn ProgressTask> {
//!         Box::new(Count(self.0.clone()))
//!     }
//! }
//! let done = Arc::new(AtomicU64::new(0));
//! progress::set_observer(Some(Arc::new(Observer(done.clone()))));
//! let task = progress::task(true, 10, "demo");
//! task.inc(3);
//! task.inc(4);
//! task.finish();
//! assert_eq!(done.load(Ordering::SeqCst), 7);
//! progress::set_observer(None);
//! ```

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

/// One long operation's progress sink (a progress bar, a callback).
pub trait ProgressTask: Send + Sync {
    /// `done` units of the operation's total are finished (monotone).
    fn set_position(&self, done: u64);
    /// Replaces the label shown with the progress.
    fn set_message(&self, _message: &str) {}
    /// The operation ended (completed or cancelled): remove what shows the progress.
    fn finish(&self) {}
}

/// Makes a [`ProgressTask`] for each long operation that reports progress.
pub trait ProgressObserver: Send + Sync {
    /// An operation named `label` of `total` units of work (rollouts, control periods)
    /// starts.
    fn start(&self, label: &str, total: u64) -> Box<dyn ProgressTask>;
}

static OBSERVER: RwLock<Option<Arc<dyn ProgressObserver>>> = RwLock::new(None);

/// Installs the process-wide progress observer (None: report nothing, the default).
pub fn set_observer(observer: Option<Arc<dyn ProgressObserver>>) {
    match OBSERVER.write() {
        Ok(mut g) => *g = observer,
        Err(p) => *p.into_inner() = observer,
    }
}

/// The installed observer, if any.
pub fn observer() -> Option<Arc<dyn ProgressObserver>> {
    match OBSERVER.read() {
        Ok(g) => g.clone(),
        Err(p) => p.into_inner().clone(),
    }
}

/// The progress of one operation as the library reports it: forwards to the installed
/// observer's task, or does nothing (not wanted, or no observer installed).
pub struct Task {
    sink: Option<Box<dyn ProgressTask>>,
    done: AtomicU64,
}

impl std::fmt::Debug for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Task")
            .field("observed", &self.sink.is_some())
            .field("done", &self.done.load(Ordering::Relaxed))
            .finish()
    }
}

impl Task {
    /// A task that reports nothing.
    pub fn hidden() -> Task {
        Task {
            sink: None,
            done: AtomicU64::new(0),
        }
    }
    /// `n` more units are done.
    pub fn inc(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::SeqCst) + n;
        if let Some(s) = &self.sink {
            s.set_position(done);
        }
    }
    /// `done` units are done in all.
    pub fn set_position(&self, done: u64) {
        self.done.store(done, Ordering::SeqCst);
        if let Some(s) = &self.sink {
            s.set_position(done);
        }
    }
    /// Units done so far.
    pub fn position(&self) -> u64 {
        self.done.load(Ordering::SeqCst)
    }
    /// Replaces the label.
    pub fn set_message(&self, message: &str) {
        if let Some(s) = &self.sink {
            s.set_message(message);
        }
    }
    /// The operation ended.
    pub fn finish(&self) {
        if let Some(s) = &self.sink {
            s.finish();
        }
    }
    /// Same as [`Task::finish`] (the name of the terminal progress bars' method).
    pub fn finish_and_clear(&self) {
        self.finish();
    }
}

/// The progress task of an operation `label` of `total` units: the installed observer's when
/// `show` and one is installed, else a hidden one.
pub fn task(show: bool, total: u64, label: &str) -> Task {
    let sink = if show {
        observer().map(|o| o.start(label, total))
    } else {
        None
    };
    Task {
        sink,
        done: AtomicU64::new(0),
    }
}
