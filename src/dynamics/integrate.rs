//! Fixed-step integrators with an implicit friction stage.
//!
//! A step first advances the smooth dynamics (springs, gravity, Coriolis, motor torques held
//! constant over the step: zero-order hold) by classical RK4 or by semi-implicit (symplectic)
//! Euler, then applies the joint friction as one implicit impulse (see
//! [`crate::friction::law`]): W = h M⁻¹ restricted to the friction coordinates couples the
//! joints, the friction torques are solved by projected Gauss–Seidel on the scalar implicit
//! laws, and the state is corrected by Δẋ = −h M⁻¹ Eᵀ τ_f and Δx = −c h Δẋ (c = ½ for RK4,
//! whose positions see a constant force as ½ h² a; 1 for semi-implicit Euler). Internal friction
//! states (LuGre bristles) are advanced inside that stage by their own exact update, so the
//! smooth integrator never sees their stiffness.

use super::Dynamics;
use super::compiled::{CompiledModel, Scratch};
pub use super::state::{DIVERGENCE_LIMIT, Integrator, State, StepReport};
use crate::friction::law::FrictionLaw;
use std::sync::Arc;

/// Error building a [`Simulator`] with [`Simulator::new`].
#[derive(Debug, thiserror::Error)]
pub enum SimulatorError {
    /// The time step is not a positive finite number.
    #[error("time step dt = {dt} s: must be a positive finite number of seconds")]
    Step {
        /// The step given, s.
        dt: f64,
    },
    /// The rotor-coupling variant does not apply to this robot.
    #[error(transparent)]
    Dynamics(#[from] super::DynamicsError),
}

/// A compiled model with its own scratch space: the convenient single-rollout form of
/// [`CompiledModel::step`] (batch runners share one `Arc<CompiledModel>` and keep one
/// [`Scratch`] per thread instead).
#[derive(Debug, Clone)]
pub struct Simulator {
    dynamics: Dynamics,
    compiled: Arc<CompiledModel>,
    scratch: Scratch,
}

impl Simulator {
    /// Builds a simulator of `model` with rotor coupling `coupling`, integrated by
    /// `integrator` at the fixed step `dt` (s); friction laws are taken from the model's joints
    /// (`<flexarm:friction>`, else URDF `<dynamics friction>` as Coulomb friction).
    ///
    /// ```
    /// use flexarm::prelude::*;
    /// let model = Model::from_urdf_file("urdf/trlfj_appII.urdf")?;
    /// let mut sim = Simulator::new(&model, RotorCoupling::Full, Integrator::Rk4, 1e-4)?;
    /// let mut s = sim.rest_state();
    /// assert_eq!((s.q().len(), s.theta().len()), (2, 2));
    /// for _ in 0..100 {
    ///     assert_eq!(sim.step(&mut s, &[0.3, 0.1]), StepReport::Ok);
    /// }
    /// assert!((s.t - 0.01).abs() < 1e-12);
    /// assert!(s.thetad()[0] > 0.0); // the motor accelerates under +0.3 N·m
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// A step that is not a positive number is an error:
    /// ```
    /// use flexarm::prelude::*;
    /// let model = Model::from_urdf_file("urdf/trlfj_appII.urdf")?;
    /// let e = Simulator::new(&model, RotorCoupling::Full, Integrator::Rk4, 0.0).unwrap_err();
    /// assert!(e.to_string().contains("dt = 0"));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(
        model: &crate::model::Model,
        coupling: super::RotorCoupling,
        integrator: Integrator,
        dt: f64,
    ) -> Result<Simulator, SimulatorError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimulatorError::Step { dt });
        }
        let dynamics = Dynamics::new(Arc::new(model.clone()), coupling)?;
        Ok(Simulator::from_dynamics(dynamics, integrator, dt))
    }

    /// Builds a simulator from an already built [`Dynamics`] (model and rotor coupling),
    /// integrated by `integrator` at step `dt` (s).
    pub fn from_dynamics(dynamics: Dynamics, integrator: Integrator, dt: f64) -> Simulator {
        let compiled =
            CompiledModel::new(dynamics.model().clone(), dynamics.variant(), integrator, dt)
                .expect("the variant was accepted by Dynamics::new");
        let scratch = compiled.scratch();
        Simulator {
            dynamics,
            compiled: Arc::new(compiled),
            scratch,
        }
    }

    /// A simulator from an already compiled model (of the same model and variant as
    /// `dynamics`).
    pub fn from_compiled(dynamics: Dynamics, compiled: Arc<CompiledModel>) -> Simulator {
        let scratch = compiled.scratch();
        Simulator {
            dynamics,
            compiled,
            scratch,
        }
    }

    /// Replaces the friction law of joint `joint` (None removes it).
    pub fn set_friction(&mut self, joint: usize, law: Option<FrictionLaw>) {
        Arc::make_mut(&mut self.compiled).set_friction(joint, law);
        self.scratch = self.compiled.scratch();
    }

    /// The dynamics (reference implementation: energies, inverse dynamics).
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }
    /// The compiled model that steps.
    pub fn compiled(&self) -> &Arc<CompiledModel> {
        &self.compiled
    }
    /// Step, s.
    pub fn dt(&self) -> f64 {
        self.compiled.dt()
    }
    /// Integrator.
    pub fn integrator(&self) -> Integrator {
        self.compiled.integrator()
    }
    /// Joints with friction, in the order of `State::friction`.
    pub fn friction_joints(&self) -> Vec<usize> {
        self.compiled.friction().iter().map(|f| f.joint).collect()
    }
    /// Friction law of joint `j`, if any.
    pub fn friction_law(&self, j: usize) -> Option<&FrictionLaw> {
        self.compiled
            .friction()
            .iter()
            .find(|f| f.joint == j)
            .map(|f| &f.law)
    }

    /// A state at rest at x = 0 with friction states at zero.
    pub fn rest_state(&self) -> State {
        self.compiled.rest_state()
    }

    /// Advances `s` by one step with motor torques `tau` (N·m, one per joint) held constant.
    pub fn step(&mut self, s: &mut State, tau: &[f64]) -> StepReport {
        self.compiled.step(&mut self.scratch, s, tau)
    }

    /// Total mechanical energy T + V at state `s`, J.
    pub fn energy(&mut self, s: &State) -> f64 {
        if self.compiled.flexible().is_some() {
            return self
                .compiled
                .energy(&mut self.scratch, s.x.as_slice(), s.v.as_slice());
        }
        let mut data = self.dynamics.data();
        let t = self.dynamics.kinetic_energy(&mut data, &s.x, &s.v);
        t + self.dynamics.potential_energy(&s.x)
    }

    /// Friction torque of every joint (0 without friction) from the last step, N·m.
    pub fn joint_friction_torques(&self, s: &State) -> Vec<f64> {
        let mut out = vec![0.0; self.dynamics.model().n_links()];
        self.joint_friction_torques_into(s, &mut out);
        out
    }

    /// [`Self::joint_friction_torques`] into `out` (one per joint), without allocation.
    pub fn joint_friction_torques_into(&self, s: &State, out: &mut [f64]) {
        out.fill(0.0);
        for (k, f) in self.compiled.friction().iter().enumerate() {
            out[f.joint] = s.friction_torque.get(k).copied().unwrap_or(0.0);
        }
    }
}
