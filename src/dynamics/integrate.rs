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

use super::{Data, Dynamics};
use crate::friction::law::{FrictionLaw, FrictionState, StepCoupling};
use nalgebra::{DMatrix, DVector};

/// Time integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
    fn mean_velocity_factor(&self) -> f64 {
        match self {
            Integrator::Rk4 => 0.5,
            Integrator::SemiImplicitEuler => 1.0,
        }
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
    /// Friction state of every friction coordinate (order of [`Simulator::friction_joints`]).
    pub friction: Vec<FrictionState>,
    /// Friction torque of each friction coordinate during the last step, N·m.
    pub friction_torque: Vec<f64>,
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

/// A model, a variant, an integrator, a step and the friction laws: advances [`State`]s.
#[derive(Debug, Clone)]
pub struct Simulator {
    dynamics: Dynamics,
    integrator: Integrator,
    dt: f64,
    /// (joint index, coordinate index in x, law) of every joint with friction.
    friction: Vec<(usize, usize, FrictionLaw)>,
    data: Data,
}

/// Bound on |ẋ| (rad/s or m/s) and |x| beyond which a simulation is declared unstable.
pub const DIVERGENCE_LIMIT: f64 = 1.0e6;

impl Simulator {
    /// Builds a simulator; friction laws are taken from the model's joints
    /// (`<flexarm:friction>`, else URDF `<dynamics friction>` as Coulomb friction).
    pub fn new(dynamics: Dynamics, integrator: Integrator, dt: f64) -> Simulator {
        let model = dynamics.model().clone();
        let mut friction = Vec::new();
        for (i, j) in model.joints.iter().enumerate() {
            let spec = match (&j.friction, j.coulomb_friction) {
                (Some(s), _) => Some(*s),
                (None, c) if c > 0.0 => {
                    Some(crate::friction::FrictionSpec::coulomb_viscous(c, 0.0))
                }
                _ => None,
            };
            if let Some(s) = spec {
                friction.push((i, model.actuated_dof(i), FrictionLaw::new(s)));
            }
        }
        let data = dynamics.data();
        Simulator {
            dynamics,
            integrator,
            dt,
            friction,
            data,
        }
    }

    /// Replaces the friction law of joint `joint` (None removes it).
    pub fn set_friction(&mut self, joint: usize, law: Option<FrictionLaw>) {
        self.friction.retain(|f| f.0 != joint);
        if let Some(l) = law {
            let dof = self.dynamics.model().actuated_dof(joint);
            self.friction.push((joint, dof, l));
            self.friction.sort_by_key(|f| f.0);
        }
    }

    /// The dynamics.
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }
    /// Step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Integrator.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }
    /// Joints with friction, in the order of `State::friction`.
    pub fn friction_joints(&self) -> Vec<usize> {
        self.friction.iter().map(|f| f.0).collect()
    }
    /// Friction law of joint `j`, if any.
    pub fn friction_law(&self, j: usize) -> Option<&FrictionLaw> {
        self.friction.iter().find(|f| f.0 == j).map(|f| &f.2)
    }

    /// A state at rest at x = 0 with friction states at zero.
    pub fn rest_state(&self) -> State {
        let n = self.dynamics.n_x();
        State {
            t: 0.0,
            x: DVector::zeros(n),
            v: DVector::zeros(n),
            friction: vec![FrictionState::default(); self.friction.len()],
            friction_torque: vec![0.0; self.friction.len()],
        }
    }

    fn accel(&mut self, x: &DVector<f64>, v: &DVector<f64>, tau: &[f64]) -> Option<DVector<f64>> {
        self.dynamics
            .forward_dynamics(&mut self.data, x, v, tau, None)
    }

    /// Advances `s` by one step with motor torques `tau` (N·m, one per joint) held constant.
    pub fn step(&mut self, s: &mut State, tau: &[f64]) -> StepReport {
        let h = self.dt;
        let x0 = s.x.clone();
        let v0 = s.v.clone();
        let (x_free, v_free, mass) = match self.integrator {
            Integrator::Rk4 => {
                let Some(a1) = self.accel(&x0, &v0, tau) else {
                    return self.unstable(s, "mass matrix not positive definite");
                };
                let mass = self.data.mass.clone();
                let x2 = &x0 + &v0 * (0.5 * h);
                let v2 = &v0 + &a1 * (0.5 * h);
                let Some(a2) = self.accel(&x2, &v2, tau) else {
                    return self.unstable(s, "mass matrix not positive definite");
                };
                let x3 = &x0 + &v2 * (0.5 * h);
                let v3 = &v0 + &a2 * (0.5 * h);
                let Some(a3) = self.accel(&x3, &v3, tau) else {
                    return self.unstable(s, "mass matrix not positive definite");
                };
                let x4 = &x0 + &v3 * h;
                let v4 = &v0 + &a3 * h;
                let Some(a4) = self.accel(&x4, &v4, tau) else {
                    return self.unstable(s, "mass matrix not positive definite");
                };
                let xf = &x0 + (&v0 + &v2 * 2.0 + &v3 * 2.0 + &v4) * (h / 6.0);
                let vf = &v0 + (&a1 + &a2 * 2.0 + &a3 * 2.0 + &a4) * (h / 6.0);
                (xf, vf, mass)
            }
            Integrator::SemiImplicitEuler => {
                let Some(a) = self.accel(&x0, &v0, tau) else {
                    return self.unstable(s, "mass matrix not positive definite");
                };
                let mass = self.data.mass.clone();
                let vf = &v0 + &a * h;
                let xf = &x0 + &vf * h;
                (xf, vf, mass)
            }
        };
        s.x = x_free;
        s.v = v_free;
        if !self.friction.is_empty() {
            self.friction_stage(s, &x0, mass);
        }
        s.t += h;
        self.check(s)
    }

    /// Implicit friction impulse (module docs).
    fn friction_stage(&mut self, s: &mut State, x0: &DVector<f64>, mass: DMatrix<f64>) {
        let h = self.dt;
        let c = self.integrator.mean_velocity_factor();
        let nf = self.friction.len();
        let n = mass.nrows();
        let Some(chol) = mass.cholesky() else { return };
        let mut e = DMatrix::zeros(n, nf);
        for (k, f) in self.friction.iter().enumerate() {
            e[(f.1, k)] = 1.0;
        }
        // Y = M⁻¹ Eᵀ: velocity change per unit impulse of each friction coordinate.
        let y = chol.solve(&e);
        let w = DMatrix::from_fn(nf, nf, |a, b| h * y[(self.friction[a].1, b)]);
        let mut tau = s.friction_torque.clone();
        if tau.len() != nf {
            tau = vec![0.0; nf];
        }
        let mut states = s.friction.clone();
        let max_iter = if nf == 1 { 1 } else { 50 };
        for _ in 0..max_iter {
            let mut change: f64 = 0.0;
            for a in 0..nf {
                let dof = self.friction[a].1;
                let others: f64 = (0..nf)
                    .filter(|&b| b != a)
                    .map(|b| w[(a, b)] * tau[b])
                    .sum();
                let k = StepCoupling {
                    v_free: s.v[dof] - others,
                    v_mean_free: (s.x[dof] - x0[dof]) / h - c * others,
                    w: w[(a, a)],
                    c,
                    h,
                };
                let r = self.friction[a].2.implicit_step(&s.friction[a], &k);
                change = change.max((r.tau - tau[a]).abs());
                tau[a] = r.tau;
                states[a] = r.state;
            }
            if change <= 1e-12 * (1.0 + tau.iter().fold(0.0f64, |m, t| m.max(t.abs()))) {
                break;
            }
        }
        let t = DVector::from_vec(tau.clone());
        let dv = &y * t * h;
        s.v -= &dv;
        s.x -= &dv * (c * h);
        s.friction = states;
        s.friction_torque = tau;
    }

    fn check(&self, s: &State) -> StepReport {
        for i in 0..s.x.len() {
            let bad = |v: f64| !v.is_finite() || v.abs() > DIVERGENCE_LIMIT;
            if bad(s.x[i]) || bad(s.v[i]) {
                return self.unstable_at(s.t - self.dt, i, s.x[i], s.v[i]);
            }
        }
        StepReport::Ok
    }

    fn unstable(&self, s: &State, what: &str) -> StepReport {
        StepReport::Unstable {
            t: s.t,
            joint: String::new(),
            what: what.to_string(),
        }
    }

    fn unstable_at(&self, t: f64, coord: usize, x: f64, v: f64) -> StepReport {
        let m = self.dynamics.model();
        let n = m.n_links();
        let (joint, kind) = if coord < n {
            (m.joints[coord].name.clone(), "link")
        } else {
            (m.joints[m.joint_of_motor(coord - n)].name.clone(), "motor")
        };
        StepReport::Unstable {
            t,
            joint,
            what: format!("{kind} coordinate diverged (position {x:e}, velocity {v:e})"),
        }
    }

    /// Total mechanical energy T + V at state `s`, J.
    pub fn energy(&mut self, s: &State) -> f64 {
        let t = self.dynamics.kinetic_energy(&mut self.data, &s.x, &s.v);
        t + self.dynamics.potential_energy(&s.x)
    }

    /// Friction torque of every joint (0 without friction) from the last step, N·m.
    pub fn joint_friction_torques(&self, s: &State) -> Vec<f64> {
        let mut out = vec![0.0; self.dynamics.model().n_links()];
        for (k, f) in self.friction.iter().enumerate() {
            out[f.0] = s.friction_torque.get(k).copied().unwrap_or(0.0);
        }
        out
    }
}
