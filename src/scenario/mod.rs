//! Scenario files and the runner.
