//! Dynamics of fixed-base chains with compliant joints (thesis ch.2 eq.11–12, ch.3 eq.29–30).
//!
//! Generalized coordinates x = [q; θ]: the link coordinates q of every movable joint, then
//! the link-side motor coordinates θ of the compliant joints (measured relative to the same
//! parent body as q), and for flexible links the modal amplitudes δ last ([`flexible`]:
//! assumed modes, x = [q; θ; δ], with the beams' elastic forces in Q). The equations of motion
//! are
//!
//! ```text
//! M(x) ẍ + b(x, ẋ) = Q(x, ẋ, τ) − Eᵀ τ_f
//! Q_q,j = k_j (θ_j − q_j) + d_j (θ̇_j − q̇_j)          (spring on the link, compliant j)
//! Q_θ,j = τ_j − k_j (θ_j − q_j) − d_j (θ̇_j − q̇_j)    (motor torque on the rotor)
//! Q_q,j = τ_j                                        (rigid joint)
//! ```
//!
//! minus URDF joint damping on the actuated coordinate; friction τ_f acts on the actuated
//! coordinate of each joint (θ̇ for compliant joints: rotor velocity relative to its stator).
//! M and b depend on the [`RotorCoupling`] variant.

pub mod beam;
pub mod compiled;
pub mod flexible;
pub mod integrate;
pub mod lane;
pub mod planar;
pub mod spatial;
pub mod state;
pub mod tree;

pub use integrate::{Integrator, Simulator, State, StepReport};

use crate::model::Model;
use nalgebra::{DMatrix, DVector};
use planar::PlanarChain;
use std::sync::Arc;
use tree::{Tree, TreeData};

/// How the rotor inertia couples to the links (thesis ch.2 eq.11–12, ch.3 eq.29–30). Named in every output.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum RotorCoupling {
    /// Spong (1987): rotor energy ½ J θ̇², no rotor–carrier coupling: M = diag(D(q), J).
    Reduced,
    /// Geared rotor bodies on the preceding link, spinning at N θ̇ relative to it: coupling
    /// J/N and gyroscopic terms in 3-D.
    Full,
    /// The thesis' H-matrix form in absolute angles (planar chains only): the full model with
    /// N = 1 whatever the gear.
    Thesis,
}

impl RotorCoupling {
    /// Name used in files and tables.
    pub fn name(&self) -> &'static str {
        match self {
            RotorCoupling::Reduced => "reduced",
            RotorCoupling::Full => "full",
            RotorCoupling::Thesis => "thesis",
        }
    }
}

impl std::fmt::Display for RotorCoupling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RotorCoupling {
    type Err = crate::model::input::ParseChoiceError;
    /// `reduced`, `full` or `thesis` (the names of [`RotorCoupling::name`]).
    ///
    /// ```
    /// use flexarm::prelude::*;
    /// assert_eq!("full".parse::<RotorCoupling>(), Ok(RotorCoupling::Full));
    /// assert!("fully".parse::<RotorCoupling>().unwrap_err().to_string().contains("'fully'"));
    /// ```
    fn from_str(s: &str) -> Result<RotorCoupling, Self::Err> {
        [
            RotorCoupling::Reduced,
            RotorCoupling::Full,
            RotorCoupling::Thesis,
        ]
        .into_iter()
        .find(|v| v.name() == s.trim())
        .ok_or_else(|| crate::model::input::ParseChoiceError {
            what: "rotor coupling",
            value: s.to_string(),
            expected: "one of reduced, full, thesis",
        })
    }
}

/// Error building a dynamics model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// A link or joint the flexible-link dynamics (or its FE reference) cannot take: the
    /// element kind ("link" or "joint"), its URDF name and why.
    #[error("{element} '{name}': {reason}")]
    Unsupported {
        /// "link" or "joint".
        element: &'static str,
        /// The URDF name.
        name: String,
        /// Why, with the offending value.
        reason: String,
    },
    /// The model is not the serial chain of revolute joints about parallel axes that the
    /// planar closed form (and so the flexible-link model) needs.
    #[error(transparent)]
    NotPlanarChain(#[from] compiled::NotPlanar),
    /// A numerical step of building the model failed (an eigenproblem, a factorization).
    #[error("{what}: {reason}")]
    Numerical {
        /// What was being computed.
        what: String,
        /// Why it failed.
        reason: String,
    },
    /// The variant does not apply to this model.
    #[error("rotor coupling '{variant}' cannot be used with robot '{robot}': {reason}")]
    Variant {
        /// Variant name.
        variant: &'static str,
        /// Robot name.
        robot: String,
        /// Why.
        reason: String,
    },
}

/// A model together with a rotor-coupling variant: evaluates M(x), b(x, ẋ), Q and energies.
/// Immutable and shareable; scratch space is passed in as [`Data`].
#[derive(Debug, Clone)]
pub struct Dynamics {
    model: Arc<Model>,
    variant: RotorCoupling,
    tree: Tree,
    planar: Option<PlanarChain>,
}

/// Per-evaluation scratch (the mutable "data" half): reuse one per thread.
#[derive(Debug, Clone)]
pub struct Data {
    pub(crate) tree: TreeData,
    pub(crate) mass: DMatrix<f64>,
    pub(crate) bias: DVector<f64>,
    pub(crate) force: DVector<f64>,
    pub(crate) zero: DVector<f64>,
}

impl Data {
    /// The mass matrix of the last evaluation, kg·m².
    pub fn mass(&self) -> &DMatrix<f64> {
        &self.mass
    }
    /// The bias forces of the last evaluation, N·m.
    pub fn bias(&self) -> &DVector<f64> {
        &self.bias
    }

    /// Scratch sized for a model of `n_x` coordinates.
    pub fn new(n_x: usize) -> Data {
        Data {
            tree: TreeData::default(),
            mass: DMatrix::zeros(n_x, n_x),
            bias: DVector::zeros(n_x),
            force: DVector::zeros(n_x),
            zero: DVector::zeros(n_x),
        }
    }
}

impl Dynamics {
    /// Builds the dynamics of `model` for `variant`.
    pub fn new(model: Arc<Model>, variant: RotorCoupling) -> Result<Dynamics, DynamicsError> {
        let tree = Tree::new(&model, variant == RotorCoupling::Full);
        let planar = if variant == RotorCoupling::Thesis {
            Some(
                PlanarChain::new(&model).map_err(|reason| DynamicsError::Variant {
                    variant: variant.name(),
                    robot: model.name.clone(),
                    reason: reason.to_string(),
                })?,
            )
        } else {
            None
        };
        Ok(Dynamics {
            model,
            variant,
            tree,
            planar,
        })
    }

    /// The model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// The variant.
    pub fn variant(&self) -> RotorCoupling {
        self.variant
    }
    /// Number of generalized coordinates.
    pub fn n_x(&self) -> usize {
        self.model.n_dof()
    }
    /// Fresh scratch space.
    pub fn data(&self) -> Data {
        Data::new(self.n_x())
    }

    /// Mass matrix M(x) (kg·m²) into `data.mass`.
    pub fn mass_matrix(&self, data: &mut Data, x: &DVector<f64>) {
        match &self.planar {
            Some(p) => {
                let zero = data.zero.clone();
                p.mass_and_bias(
                    x,
                    &zero,
                    &self.model.gravity,
                    &mut data.mass,
                    &mut data.bias,
                );
            }
            None => {
                self.tree.crba(&mut data.tree, x, &mut data.mass);
                if self.variant == RotorCoupling::Reduced {
                    self.add_reduced_rotors(&mut data.mass);
                }
            }
        }
    }

    fn add_reduced_rotors(&self, m: &mut DMatrix<f64>) {
        for (i, j) in self.model.joints.iter().enumerate() {
            let dof = self.model.actuated_dof(i);
            m[(dof, dof)] += j.rotor_inertia();
        }
    }

    /// Bias forces b(x, ẋ) = C(x, ẋ) ẋ + g(x) (N·m) into `data.bias`.
    pub fn bias(&self, data: &mut Data, x: &DVector<f64>, xd: &DVector<f64>) {
        match &self.planar {
            Some(p) => p.mass_and_bias(x, xd, &self.model.gravity, &mut data.mass, &mut data.bias),
            None => {
                let zero = std::mem::replace(&mut data.zero, DVector::zeros(0));
                self.tree.rnea(
                    &mut data.tree,
                    x,
                    xd,
                    &zero,
                    &self.model.gravity,
                    &mut data.bias,
                );
                data.zero = zero;
            }
        }
    }

    /// Both M and b in one call (`data.mass`, `data.bias`).
    pub fn mass_and_bias(&self, data: &mut Data, x: &DVector<f64>, xd: &DVector<f64>) {
        match &self.planar {
            Some(p) => p.mass_and_bias(x, xd, &self.model.gravity, &mut data.mass, &mut data.bias),
            None => {
                self.mass_matrix(data, x);
                self.bias(data, x, xd);
            }
        }
    }

    /// Inverse dynamics: the generalized force M ẍ + b at (x, ẋ, ẍ), N·m.
    pub fn inverse_dynamics(
        &self,
        data: &mut Data,
        x: &DVector<f64>,
        xd: &DVector<f64>,
        xdd: &DVector<f64>,
    ) -> DVector<f64> {
        match (&self.planar, self.variant) {
            (None, RotorCoupling::Full) => {
                let mut out = DVector::zeros(self.n_x());
                self.tree
                    .rnea(&mut data.tree, x, xd, xdd, &self.model.gravity, &mut out);
                out
            }
            (None, _) => {
                let mut out = DVector::zeros(self.n_x());
                self.tree
                    .rnea(&mut data.tree, x, xd, xdd, &self.model.gravity, &mut out);
                for (i, j) in self.model.joints.iter().enumerate() {
                    let dof = self.model.actuated_dof(i);
                    out[dof] += j.rotor_inertia() * xdd[dof];
                }
                out
            }
            (Some(_), _) => {
                self.mass_and_bias(data, x, xd);
                &data.mass * xdd + &data.bias
            }
        }
    }

    /// Inverse dynamics M ẍ + b in any scalar type (`reduced` and `full` variants; `None` for
    /// `thesis`, whose closed form is f64 only). With second-order dual numbers carrying the
    /// first and second time derivatives of (x, ẋ, ẍ) along a trajectory, the result carries
    /// the exact time derivatives of the generalized forces (used for the composite
    /// controller's ξ̈0, thesis ch.2 §4, ch.3 §4).
    pub fn inverse_dynamics_generic<T: spatial::Scalar>(
        &self,
        x: &DVector<T>,
        xd: &DVector<T>,
        xdd: &DVector<T>,
    ) -> Option<DVector<T>> {
        if self.planar.is_some() {
            return None;
        }
        let mut data = TreeData::<T>::default();
        let mut out = DVector::from_element(self.n_x(), T::zero());
        let g = self.model.gravity.map(nalgebra::convert::<f64, T>);
        self.tree.rnea(&mut data, x, xd, xdd, &g, &mut out);
        if self.variant == RotorCoupling::Reduced {
            for (i, j) in self.model.joints.iter().enumerate() {
                let dof = self.model.actuated_dof(i);
                out[dof] += xdd[dof] * nalgebra::convert::<f64, T>(j.rotor_inertia());
            }
        }
        Some(out)
    }

    /// Applied generalized forces Q(x, ẋ, τ) of the springs, spring dampers, URDF joint
    /// damping and motor torques `tau` (one per joint, N·m), into `data.force`.
    pub fn applied_forces(
        &self,
        data: &mut Data,
        x: &DVector<f64>,
        xd: &DVector<f64>,
        tau: &[f64],
    ) {
        let m = &self.model;
        let n = m.n_links();
        let f = &mut data.force;
        f.fill(0.0);
        for (i, j) in m.joints.iter().enumerate() {
            let dof = m.actuated_dof(i);
            f[dof] += tau[i] - j.damping * xd[dof];
            if let (Some(c), Some(mi)) = (j.compliance, m.motor_of_joint(i)) {
                let t = n + mi;
                let s = c.stiffness * (x[t] - x[i]) + c.damping * (xd[t] - xd[i]);
                f[i] += s;
                f[t] -= s;
            }
        }
    }

    /// Kinetic energy ½ ẋᵀ M ẋ, J.
    pub fn kinetic_energy(&self, data: &mut Data, x: &DVector<f64>, xd: &DVector<f64>) -> f64 {
        self.mass_matrix(data, x);
        0.5 * xd.dot(&(&data.mass * xd))
    }

    /// Potential energy of gravity (−Σ m g·c) and of the joint springs (½ Σ k (θ − q)²), J.
    pub fn potential_energy(&self, x: &DVector<f64>) -> f64 {
        let m = &self.model;
        let n = m.n_links();
        let q: Vec<f64> = (0..n).map(|i| x[i]).collect();
        let poses = m.body_poses(&q);
        let mut v = 0.0;
        for (i, b) in m.bodies.iter().enumerate() {
            let c = poses[i].transform_point(&nalgebra::Point3::from(b.inertia.com));
            v -= b.inertia.mass * m.gravity.dot(&c.coords);
        }
        for (i, j) in m.joints.iter().enumerate() {
            if let (Some(c), Some(mi)) = (j.compliance, m.motor_of_joint(i)) {
                let d = x[n + mi] - x[i];
                v += 0.5 * c.stiffness * d * d;
            }
        }
        v
    }

    /// Forward dynamics ẍ = M⁻¹ (Q − b) for motor torques `tau` and extra generalized forces
    /// `extra` (e.g. friction, already signed), returning ẍ. Errors if M is not positive
    /// definite.
    pub fn forward_dynamics(
        &self,
        data: &mut Data,
        x: &DVector<f64>,
        xd: &DVector<f64>,
        tau: &[f64],
        extra: Option<&DVector<f64>>,
    ) -> Option<DVector<f64>> {
        self.mass_and_bias(data, x, xd);
        self.applied_forces(data, x, xd, tau);
        let mut rhs = &data.force - &data.bias;
        if let Some(e) = extra {
            rhs += e;
        }
        let chol = data.mass.clone().cholesky()?;
        Some(chol.solve(&rhs))
    }
}
