//! Controllers, the plant interface they drive, and desired motions.
//!
//! Every controller talks to a plant only through [`Plant`]: it reads a [`Measurement`] (what
//! the sensors give) and writes motor torques. So a controller runs unchanged on the native
//! model ([`plant::NativePlant`]) or on any other backend implementing the trait.

pub mod compensate;
pub mod model_based;
pub mod open_loop;
pub mod pid;
pub mod plant;
pub mod swarm;
pub mod trajectory;

pub use trajectory::{Reference, Sample};

/// What a controller sees of the plant at a sampling instant, per joint (URDF joint order),
/// SI units (rad, rad/s). For a rigid joint the motor values equal the link values.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Measurement {
    /// Time, s.
    pub t: f64,
    /// Link positions q, rad.
    pub q_link: Vec<f64>,
    /// Link-side motor positions θ, rad.
    pub q_motor: Vec<f64>,
    /// Link velocities, rad/s.
    pub v_link: Vec<f64>,
    /// Link-side motor velocities, rad/s.
    pub v_motor: Vec<f64>,
}

/// A plant diverged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("simulation unstable at t = {t:.6} s, joint '{joint}': {what}")]
pub struct Unstable {
    /// Time of divergence, s.
    pub t: f64,
    /// Joint concerned (empty if unknown).
    pub joint: String,
    /// What happened.
    pub what: String,
}

/// The small interface between controllers and simulated (or real) arms.
pub trait Plant {
    /// URDF names of the joints, in the order of every per-joint vector.
    fn joint_names(&self) -> Vec<String>;
    /// Current time, s.
    fn time(&self) -> f64;
    /// The sensor readings now (each call is one sampling instant of the sensors).
    fn measure(&mut self) -> Measurement;
    /// The true state, for recording and metrics (never for control).
    fn truth(&self) -> Measurement;
    /// Sets the motor torques (N·m, link side), held until the next call.
    fn apply(&mut self, tau: &[f64]);
    /// The motor torques actually applied (after any saturation), N·m.
    fn applied(&self) -> Vec<f64>;
    /// Joint friction torques during the last step, N·m (0 where unknown).
    fn friction_torques(&self) -> Vec<f64>;
    /// Advances the plant by `duration` seconds.
    fn advance(&mut self, duration: f64) -> Result<(), Unstable>;
}

/// A feedback (or feed-forward) law producing motor torques at each sampling instant.
pub trait Controller {
    /// Short name for outputs.
    fn name(&self) -> &str;
    /// Motor torques (N·m, one per joint) from the measurement and the desired link motion
    /// (one sample per joint; position and up to four derivatives).
    fn update(&mut self, m: &Measurement, desired: &[Sample]) -> Vec<f64>;
    /// Internal signals worth recording (e.g. adaptive gain histories), if any.
    fn histories(&self) -> Option<Histories> {
        None
    }
}

/// Named internal signals of a controller sampled at times `t` (written to
/// `controller.csv` and plotted).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Histories {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// (column name with unit, values).
    pub columns: Vec<(String, Vec<f64>)>,
}
