//! The native plant: flexarm's own dynamics ([`Simulator`]) behind the [`Plant`] trait.

use super::{Measurement, Plant, Unstable};
use crate::dynamics::{Simulator, State, StepReport};

/// flexarm's native model as a plant, with ideal sensors.
#[derive(Debug, Clone)]
pub struct NativePlant {
    sim: Simulator,
    state: State,
    tau: Vec<f64>,
}

impl NativePlant {
    /// Wraps a simulator and its initial state.
    pub fn new(sim: Simulator, state: State) -> NativePlant {
        let n = sim.dynamics().model().n_links();
        NativePlant {
            sim,
            state,
            tau: vec![0.0; n],
        }
    }
    /// The simulator.
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }
    /// The true state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// Motor torques being applied, N·m.
    pub fn applied(&self) -> &[f64] {
        &self.tau
    }
    /// Friction torque of each joint during the last step, N·m.
    pub fn friction_torques(&self) -> Vec<f64> {
        self.sim.joint_friction_torques(&self.state)
    }
    /// Exact measurement from a state (no sensor effects).
    pub fn ideal_measurement(sim: &Simulator, s: &State) -> Measurement {
        let m = sim.dynamics().model();
        let n = m.n_links();
        let mut out = Measurement {
            t: s.t,
            q_link: Vec::with_capacity(n),
            q_motor: Vec::with_capacity(n),
            v_link: Vec::with_capacity(n),
            v_motor: Vec::with_capacity(n),
        };
        for j in 0..n {
            let d = m.actuated_dof(j);
            out.q_link.push(s.x[j]);
            out.v_link.push(s.v[j]);
            out.q_motor.push(s.x[d]);
            out.v_motor.push(s.v[d]);
        }
        out
    }
}

impl Plant for NativePlant {
    fn joint_names(&self) -> Vec<String> {
        self.sim
            .dynamics()
            .model()
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect()
    }
    fn time(&self) -> f64 {
        self.state.t
    }
    fn measure(&mut self) -> Measurement {
        Self::ideal_measurement(&self.sim, &self.state)
    }
    fn apply(&mut self, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.sim.dt()).round().max(1.0) as usize;
        for _ in 0..steps {
            if let StepReport::Unstable { t, joint, what } = self.sim.step(&mut self.state, &self.tau)
            {
                return Err(Unstable { t, joint, what });
            }
        }
        Ok(())
    }
}
