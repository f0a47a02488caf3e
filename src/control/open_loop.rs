//! Open-loop control: motor torques as given functions of time (constant, tabulated, or any
//! reference signal), ignoring the measurement.

use super::{Measurement, Trajectory};

/// Applies τ_j(t) from one signal per joint (N·m).
#[derive(Debug, Clone)]
pub struct OpenLoop {
    /// One torque signal per joint (its `pos` is the torque, N·m).
    pub signals: Vec<Trajectory>,
}

impl OpenLoop {
    /// One torque signal per joint.
    pub fn new(signals: Vec<Trajectory>) -> OpenLoop {
        OpenLoop { signals }
    }

    /// τ_j = signal_j(t) into `out`.
    pub fn update(&self, m: &Measurement, out: &mut [f64]) {
        for (o, s) in out.iter_mut().zip(&self.signals) {
            *o = s.sample(m.t).pos;
        }
    }
}
