//! Open-loop control: motor torques as given functions of time (constant, tabulated, or any
//! [`Reference`] signal), ignoring the measurement.

use super::{Controller, Measurement, Reference, Sample};

/// Applies τ_j(t) from one signal per joint (N·m).
#[derive(Debug)]
pub struct OpenLoop {
    signals: Vec<Box<dyn Reference>>,
}

impl OpenLoop {
    /// One torque signal per joint.
    pub fn new(signals: Vec<Box<dyn Reference>>) -> OpenLoop {
        OpenLoop { signals }
    }
}

impl Controller for OpenLoop {
    fn name(&self) -> &str {
        "open_loop"
    }
    fn update(&mut self, m: &Measurement, _desired: &[Sample]) -> Vec<f64> {
        self.signals.iter().map(|s| s.sample(m.t).pos).collect()
    }
}
