//! The controllers' internal model ([`SlowModel`]): the plant model (or another one) with a
//! chosen rotor coupling, evaluated on the slow manifold of the singular perturbation (thesis
//! ch.2 §4): the rigid inverse dynamics τ_c0 and the spring torque σ0 with its first two
//! derivatives (exact, by second-order dual numbers), see [`super::model_based`].

use super::Sample;
use crate::dynamics::{Dynamics, RotorCoupling};
use crate::model::Model;
use nalgebra::{DMatrix, DVector};
use num_dual::Dual2;
use std::sync::Arc;

type D2 = Dual2<f64, f64>;

/// Slow-manifold quantities of the controller's model along the desired motion.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifoldPoint {
    /// Rigid inverse dynamics τ_c0 feed-forward per joint, N·m.
    pub tau_rigid: Vec<f64>,
    /// Spring torque σ0 per joint (0 for rigid joints), N·m.
    pub sigma: Vec<f64>,
    /// dσ0/dt, N·m/s.
    pub sigma_dot: Vec<f64>,
    /// d²σ0/dt², N·m/s².
    pub sigma_ddot: Vec<f64>,
}

/// The controller's internal model: the plant model (or another one) with a chosen rotor
/// coupling variant, evaluated on the slow manifold.
#[derive(Debug, Clone)]
pub struct SlowModel {
    dynamics: Dynamics,
}

/// Error building a model-based controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// The fast subsystem is not asymptotically stable with these gains.
    #[error(
        "fast subsystem not Hurwitz with these gains: eigenvalue {re:.4e} {im:+.4e}i at t = {t:.3} s \
         of the desired motion (fast gains must satisfy K_D,f > 0 and 1 + K_P,f > −J/D)"
    )]
    NotHurwitz {
        /// Real part of the offending eigenvalue, 1/s.
        re: f64,
        /// Imaginary part, 1/s.
        im: f64,
        /// Where along the desired motion, s.
        t: f64,
    },
    /// The model does not suit the controller.
    #[error("{0}")]
    Model(String),
    /// The cancel flag was set while the controller's tables were being built.
    #[error("interrupted while building the controller's feed-forward table")]
    Interrupted,
}

impl SlowModel {
    /// Builds the internal model for `variant` (`reduced` or `full`).
    pub fn new(model: &Model, variant: RotorCoupling) -> Result<SlowModel, ControllerError> {
        if variant == RotorCoupling::Thesis {
            return Err(ControllerError::Model(
                "the controllers' internal model must be 'reduced' or 'full'".into(),
            ));
        }
        let dynamics = Dynamics::new(Arc::new(model.clone()), variant)
            .map_err(|e| ControllerError::Model(e.to_string()))?;
        Ok(SlowModel { dynamics })
    }

    /// The rotor-coupling variant of the internal model.
    pub fn variant(&self) -> RotorCoupling {
        self.dynamics.variant()
    }

    /// The model.
    pub fn model(&self) -> &Model {
        self.dynamics.model()
    }

    /// σ0, σ̇0, σ̈0 and τ_c0 at the desired samples (one per joint).
    pub fn evaluate(&self, des: &[Sample]) -> ManifoldPoint {
        let m = self.dynamics.model();
        let n = m.n_links();
        let nx = m.n_dof();
        let mut x = DVector::from_element(nx, D2::from_re(0.0));
        let mut xd = x.clone();
        let mut xdd = x.clone();
        for j in 0..n {
            let s = des[j];
            let (p, v, a) = (
                D2::new(s.pos, s.vel, s.acc),
                D2::new(s.vel, s.acc, s.jerk),
                D2::new(s.acc, s.jerk, s.snap),
            );
            x[j] = p;
            xd[j] = v;
            xdd[j] = a;
            if let Some(mi) = m.motor_of_joint(j) {
                x[n + mi] = p;
                xd[n + mi] = v;
                xdd[n + mi] = a;
            }
        }
        let out = self
            .dynamics
            .inverse_dynamics_generic(&x, &xd, &xdd)
            .expect("reduced/full variants are generic");
        let mut p = ManifoldPoint {
            tau_rigid: vec![0.0; n],
            sigma: vec![0.0; n],
            sigma_dot: vec![0.0; n],
            sigma_ddot: vec![0.0; n],
        };
        for j in 0..n {
            match m.motor_of_joint(j) {
                Some(mi) => {
                    p.tau_rigid[j] = out[j].re + out[n + mi].re;
                    p.sigma[j] = out[j].re;
                    p.sigma_dot[j] = out[j].v1;
                    p.sigma_ddot[j] = out[j].v2;
                }
                None => p.tau_rigid[j] = out[j].re,
            }
        }
        p
    }

    /// τ_c0 = ID(q_d, q̇_d, q̈_d) alone, N·m per joint (the rigid feed-forward torque of
    /// [`SlowModel::evaluate`], thesis ch.2 §4), in plain `f64`: the same recursion without
    /// the second-order dual numbers σ̇0, σ̈0 need, for callers that want the torque only
    /// (the limit checks sample it along a whole run).
    pub fn rigid_torque(&self, des: &[Sample]) -> Vec<f64> {
        let m = self.dynamics.model();
        let n = m.n_links();
        let nx = m.n_dof();
        let mut x = DVector::zeros(nx);
        let mut xd = DVector::zeros(nx);
        let mut xdd = DVector::zeros(nx);
        for j in 0..n {
            let s = des[j];
            x[j] = s.pos;
            xd[j] = s.vel;
            xdd[j] = s.acc;
            if let Some(mi) = m.motor_of_joint(j) {
                x[n + mi] = s.pos;
                xd[n + mi] = s.vel;
                xdd[n + mi] = s.acc;
            }
        }
        let out = self
            .dynamics
            .inverse_dynamics_generic(&x, &xd, &xdd)
            .expect("reduced/full variants are generic");
        (0..n)
            .map(|j| match m.motor_of_joint(j) {
                Some(mi) => out[j] + out[n + mi],
                None => out[j],
            })
            .collect()
    }

    /// Mass matrix of the rigid model (θ ≡ q), (D + J + couplings)(q), kg·m².
    pub fn rigid_inertia(&self, q: &[f64]) -> DMatrix<f64> {
        let m = self.dynamics.model();
        let n = m.n_links();
        let full = self.full_mass(q);
        let rows = |i: usize| -> Vec<usize> {
            let mut v = vec![i];
            if let Some(mi) = m.motor_of_joint(i) {
                v.push(n + mi);
            }
            v
        };
        DMatrix::from_fn(n, n, |i, j| {
            rows(i)
                .iter()
                .flat_map(|&a| rows(j).into_iter().map(move |b| (a, b)))
                .map(|(a, b)| full[(a, b)])
                .sum()
        })
    }

    fn full_mass(&self, q: &[f64]) -> DMatrix<f64> {
        let m = self.dynamics.model();
        let n = m.n_links();
        let mut x = DVector::zeros(m.n_dof());
        for j in 0..n {
            x[j] = q[j];
            if let Some(mi) = m.motor_of_joint(j) {
                x[n + mi] = q[j];
            }
        }
        let mut data = self.dynamics.data();
        self.dynamics.mass_matrix(&mut data, &x);
        data.mass.clone()
    }

    /// Link-block mass matrix D(q) of the model with θ = q, kg·m².
    pub fn link_inertia(&self, q: &[f64]) -> DMatrix<f64> {
        let n = self.dynamics.model().n_links();
        self.full_mass(q).view((0, 0), (n, n)).into_owned()
    }
}
