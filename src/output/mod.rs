//! Result files: PNG plots (headless, embedded font), CSV and JSON helpers.

#[cfg(feature = "plots")]
pub mod charts;
pub mod plot;
pub mod policy;
pub mod units;
