//! The plain data of a simulation: its state ([`State`]: time, positions, velocities,
//! friction states), the integrator's name ([`Integrator`]) and what a step reports
//! ([`StepReport`]). The ground floor of [`super::compiled`] and [`super::integrate`], which
//! both use it (re-exported from [`super::integrate`]).

use crate::friction::law::FrictionState;
use nalgebra::DVector;

/// Time integration scheme.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classical 4th-order Runge–Kutta (the thesis used it with Δt = 1e-4 s).
    Rk4,
    /// Semi-implicit (symplectic) Euler: v ← v + h a(x, v); x ← x + h v.
    SemiImplicitEuler,
}

impl Integrator {
    /// Name used in outputs.
    pub fn name(&self) -> &'static str {
        match self {
            Integrator::Rk4 => "rk4",
            Integrator::SemiImplicitEuler => "semi_implicit_euler",
        }
    }
    /// Every integrator.
    pub const ALL: [Integrator; 2] = [Integrator::Rk4, Integrator::SemiImplicitEuler];
    pub(crate) fn mean_velocity_factor(&self) -> f64 {
        match self {
            Integrator::Rk4 => 0.5,
            Integrator::SemiImplicitEuler => 1.0,
        }
    }
}

impl std::fmt::Display for Integrator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Integrator {
    type Err = crate::model::input::ParseChoiceError;
    /// `rk4` or `semi_implicit_euler` (the names of [`Integrator::name`]).
    ///
    /// ```
    /// use flexarm::prelude::*;
    /// assert_eq!("rk4".parse::<Integrator>(), Ok(Integrator::Rk4));
    /// assert_eq!(Integrator::SemiImplicitEuler.to_string(), "semi_implicit_euler");
    /// assert!("euler".parse::<Integrator>().is_err());
    /// ```
    fn from_str(s: &str) -> Result<Integrator, Self::Err> {
        Integrator::ALL
            .into_iter()
            .find(|v| v.name() == s.trim())
            .ok_or_else(|| crate::model::input::ParseChoiceError {
                what: "integrator",
                value: s.to_string(),
                expected: "rk4 or semi_implicit_euler",
            })
    }
}

/// Mutable simulation state: cheap to clone and batch.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Time, s.
    pub t: f64,
    /// Generalized positions x = [q; θ] (rad or m).
    pub x: DVector<f64>,
    /// Generalized velocities ẋ.
    pub v: DVector<f64>,
    /// Friction state of every friction coordinate (order of [`super::Simulator::friction_joints`]).
    pub friction: Vec<FrictionState>,
    /// Friction torque of each friction coordinate during the last step, N·m.
    pub friction_torque: Vec<f64>,
    /// Number of link coordinates q at the front of `x` (the model's movable joints).
    pub(crate) n_q: usize,
    /// Number of link-side motor coordinates θ following them (the compliant joints).
    pub(crate) n_theta: usize,
}

impl State {
    /// Link angles q, rad (or m for prismatic joints), one per movable joint in model joint
    /// order: the first block of x = [q; θ; δ] (thesis ch.3 eq.29).
    pub fn q(&self) -> &[f64] {
        &self.x.as_slice()[..self.n_q]
    }
    /// Link-side motor angles θ (rad), one per compliant joint in model joint order: the
    /// second block of x (rotor angle divided by the gear ratio N).
    pub fn theta(&self) -> &[f64] {
        &self.x.as_slice()[self.n_q..self.n_q + self.n_theta]
    }
    /// Link velocities q̇, rad/s (or m/s).
    pub fn qd(&self) -> &[f64] {
        &self.v.as_slice()[..self.n_q]
    }
    /// Link-side motor velocities θ̇, rad/s.
    pub fn thetad(&self) -> &[f64] {
        &self.v.as_slice()[self.n_q..self.n_q + self.n_theta]
    }
    /// Modal amplitudes δ of the flexible links (m per unit mode shape), after q and θ; empty
    /// for a rigid robot.
    pub fn modes(&self) -> &[f64] {
        &self.x.as_slice()[self.n_q + self.n_theta..]
    }
    /// Time, s.
    pub fn t(&self) -> f64 {
        self.t
    }
}

/// What happened during one step.
#[derive(Debug, Clone, PartialEq)]
pub enum StepReport {
    /// The step succeeded.
    Ok,
    /// The state became non-finite or exploded; the message names the coordinate.
    Unstable {
        /// Time at the start of the failed step, s.
        t: f64,
        /// Joint whose coordinate diverged.
        joint: String,
        /// Description.
        what: String,
    },
}

/// Bound on |ẋ| (rad/s or m/s) and |x| beyond which a simulation is declared unstable.
pub const DIVERGENCE_LIMIT: f64 = 1.0e6;
