//! # flexarm
//!
//! Simulation and control of robot manipulators with elastic, friction-laden joints
//! (harmonic drives, belts) and flexible links, after a PhD thesis (the guide,
//! `docs/`, cites it in full).
//!
//! * [`model`]: the immutable robot description, loaded from URDF with the flexarm extension.
//! * [`dynamics`]: the compiled model (coordinate layout, allocation-free step over plain
//!   state), mass matrix, bias forces and integrators for the three rotor-coupling variants
//!   (`reduced`, `full`, `thesis`).
//! * [`friction`]: joint friction laws (LuGre, Stribeck, Coulomb + viscous).
//! * [`control`]: desired trajectories, controllers (shared parameters + plain state) and
//!   their feed-forward tables.
//! * [`identify`]: the thesis' identification experiments on the simulated plant.
//! * [`scenario`]: TOML scenarios, the runner and its outputs (CSV, JSON, PNG).
//! * [`reproduce`]: the thesis experiments side by side with the thesis' figures.
//! * [`batch`]: the CPU batch engine: grid / Monte Carlo sweeps and robust tuning.
//! * [`piezo`]: beam with a bonded piezo patch, Gramian placement, strain feedback (FLP, ch.5).
//! * [`cli`]: the `flexarm` command line.
#![warn(missing_docs)]

/// The linear-algebra crate of flexarm's own math (f64), re-exported so that applications use
/// the same version as the API (rapier brings its own).
pub use nalgebra;

pub mod batch;
pub mod cli;
pub mod control;
pub mod dynamics;
pub mod friction;
pub mod identify;
pub mod model;
pub mod output;
pub mod piezo;
#[cfg(any(feature = "f32", feature = "f64"))]
pub mod rapier;
pub mod reproduce;
pub mod scenario;
