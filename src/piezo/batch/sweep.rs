//! Piezo sweep.
