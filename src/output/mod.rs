//! Result files: PNG plots (headless, embedded font), CSV and JSON helpers.

pub mod animate;
pub mod charts;
pub mod mjcf;
pub mod plot;
pub mod policy;
