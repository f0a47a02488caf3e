//! Result files: PNG plots (headless, embedded font), CSV and JSON helpers.

#[cfg(feature = "plots")]
pub mod animate;
#[cfg(feature = "plots")]
pub mod charts;
pub mod mjcf;
pub mod plot;
pub mod policy;
pub mod units;
