//! The command line's terminal progress bars (indicatif on stderr, hidden when stderr is not
//! a terminal): the [`crate::progress::ProgressObserver`] the binary installs.

use crate::progress::{ProgressObserver, ProgressTask};

/// Draws one indicatif bar per long operation.
#[derive(Debug, Default)]
pub struct TerminalProgress;

struct Bar(indicatif::ProgressBar);

impl ProgressTask for Bar {
    fn set_position(&self, done: u64) {
        self.0.set_position(done);
    }
    fn set_message(&self, message: &str) {
        self.0.set_message(message.to_string());
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl ProgressObserver for TerminalProgress {
    fn start(&self, label: &str, total: u64) -> Box<dyn ProgressTask> {
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} {per_sec}, {elapsed} elapsed, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(label.to_string());
        Box::new(Bar(bar))
    }
}
