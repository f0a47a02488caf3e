//! The compiled model and the allocation-free step (Pinocchio's `Model`/`Data`, MuJoCo's
//! `mjModel`/`mjData`): a [`CompiledModel`] is built once from a [`Model`] and a rotor-coupling
//! variant and shared (`Arc`) by every rollout; all mutable work space lives in a [`Scratch`]
//! sized by the model, one per thread; the per-rollout state is the plain [`State`].
//!
//! **Coordinate layout.** The generalized coordinates are a flat vector split into address
//! blocks ([`Layout`], [`Block`]): the link coordinates q of every movable joint, then the
//! link-side motor coordinates θ of the compliant joints. Per joint, [`JointAddr`] gives where
//! its q, its θ and its actuated coordinate sit (MuJoCo's `jnt_qposadr`). Later blocks (modal
//! amplitudes of flexible links, piezo and filter states) are appended as further block kinds.
//!
//! **Mass matrix structure.** For every rotor-coupling variant the motor block of M is diagonal
//! (a rotor couples only to the links that carry it), so
//!
//! ```text
//! M = [ A   B ]      A: links × links, B: links × motors, J = diag(J_θ)
//!     [ Bᵀ  J ]
//! ```
//!
//! and M ẍ = f is solved through the Schur complement S = A − B J⁻¹ Bᵀ (one n_links × n_links
//! Cholesky factorization per evaluation, instead of one of size n_links + n_motors). The
//! factorization of the step's first stage is kept for the friction stage.
//!
//! **Planar fast path.** When the chain is serial, every joint revolute and every axis
//! parallel, M and b come from the closed-form planar expressions of [`super::planar`] evaluated
//! in relative coordinates (one sin/cos pair per link, O(n²) sums); rotors add a constant matrix
//! (massless rotors spinning about the common axis carry no velocity-dependent terms). Otherwise
//! the f64 composite-rigid-body and Newton–Euler passes of [`super::tree`] share one set of
//! joint transforms.
//!
//! The linear algebra is written out by hand (flat row-major slices, fixed loop order) because
//! it is the CPU twin of the WGSL kernels: the same operations in the same order, with no
//! allocation, which nalgebra's dynamically sized decompositions do not offer.

#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)] // index loops mirror the WGSL twins; `!(d > 0.0)` also rejects NaN

use super::flexible::{FlexChain, FlexWork, flex_mass_and_bias};
use super::lane::Lane;
use super::state::{DIVERGENCE_LIMIT, Integrator, State, StepReport};
use super::tree::{Tree, TreeData};
use super::{DynamicsError, RotorCoupling};
use crate::friction::law::{FrictionLaw, StepCoupling};
use crate::model::{JointKind, Model};
use nalgebra::{Vector2, Vector3};
use std::sync::Arc;

/// What an address block of the coordinate vector holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockKind {
    /// Link coordinates q, one per movable joint (rad or m).
    LinkAngles,
    /// Link-side motor coordinates θ, one per compliant joint (rad or m).
    MotorAngles,
    /// Modal amplitudes δ of the flexible links' assumed modes, per flexible link in joint
    /// order (deflection w = Σ φ_j δ_j, m; the shapes φ_j are dimensionless, normalized as in
    /// [`super::flexible::mode_shapes`], so δ is in m).
    ModalAmplitudes,
}

/// A contiguous range of the generalized coordinate vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Block {
    /// What it holds.
    pub kind: BlockKind,
    /// First index.
    pub start: usize,
    /// Number of coordinates.
    pub len: usize,
}

/// Where one joint's coordinates sit in the generalized coordinate vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct JointAddr {
    /// Index of its link coordinate q.
    pub q: usize,
    /// Index of its motor coordinate θ (compliant joints).
    pub theta: Option<usize>,
    /// Index of the coordinate the motor torque and the joint friction act on: θ for a
    /// compliant joint, q for a rigid one.
    pub actuated: usize,
}

/// The coordinate layout of a compiled model.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Layout {
    /// Number of link coordinates.
    pub n_links: usize,
    /// Number of motor coordinates.
    pub n_motors: usize,
    /// Total number of generalized coordinates.
    pub n_x: usize,
    /// Address of every joint, in model joint order.
    pub joints: Vec<JointAddr>,
    /// Address blocks in order.
    pub blocks: Vec<Block>,
    /// Number of modal amplitudes (flexible links).
    pub n_modes: usize,
    /// Per link (joint order): (first index, count) of its modal amplitudes; count 0 for a
    /// rigid link.
    pub modal: Vec<(usize, usize)>,
}

impl Layout {
    /// The layout of `model`: [q (links); θ (motors)].
    pub fn of(model: &Model) -> Layout {
        let n = model.n_links();
        let m = model.n_motors();
        let joints = (0..n)
            .map(|j| {
                let theta = model.motor_of_joint(j).map(|mi| n + mi);
                JointAddr {
                    q: j,
                    theta,
                    actuated: theta.unwrap_or(j),
                }
            })
            .collect();
        let mut blocks = vec![Block {
            kind: BlockKind::LinkAngles,
            start: 0,
            len: n,
        }];
        if m > 0 {
            blocks.push(Block {
                kind: BlockKind::MotorAngles,
                start: n,
                len: m,
            });
        }
        // Modal amplitudes last: [q; θ; δ].
        let mut modal = Vec::with_capacity(n);
        let mut next = n + m;
        for i in 0..n {
            let c = model.flexible_link(i).map_or(0, |f| f.modes);
            modal.push((next, c));
            next += c;
        }
        let n_modes = next - n - m;
        if n_modes > 0 {
            blocks.push(Block {
                kind: BlockKind::ModalAmplitudes,
                start: n + m,
                len: n_modes,
            });
        }
        Layout {
            n_links: n,
            n_motors: m,
            n_x: n + m + n_modes,
            joints,
            blocks,
            n_modes,
            modal,
        }
    }
}

/// Applied-force parameters of one joint (per lane for a block of rollouts, [`super::lane`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct JointForce<L = f64> {
    pub(crate) q: usize,
    pub(crate) actuated: usize,
    /// (θ index, k N·m/rad, d N·m·s/rad) of a compliant joint.
    pub(crate) spring: Option<(usize, L, L)>,
    /// URDF joint damping on the actuated coordinate, N·m·s/rad.
    pub(crate) damping: L,
}

/// A joint with friction: its joint index, friction coordinate and law.
#[derive(Debug, Clone)]
pub struct FrictionCoord {
    /// Joint index.
    pub joint: usize,
    /// Coordinate index (the joint's actuated coordinate).
    pub dof: usize,
    /// The law.
    pub law: FrictionLaw,
}

/// Parameters of a planar serial chain (the expressions of [`super::planar`]), shared by the
/// planar fast path here (relative coordinates) and [`super::planar::PlanarChain`] (absolute
/// angles, the `thesis` variant's reference form).
#[derive(Debug, Clone)]
pub(crate) struct PlanarFast {
    pub(crate) n: usize,
    /// Sign of each joint axis along the common normal.
    pub(crate) sign: Vec<f64>,
    /// a_jk, b_jk of D_jk(φ) = a_jk cos(φ_k − φ_j) − b_jk sin(φ_k − φ_j) + δ_jk I_j (n × n,
    /// row-major).
    pub(crate) a: Vec<f64>,
    pub(crate) b: Vec<f64>,
    /// Link inertias about the axis at their centres of mass, kg·m².
    pub(crate) inertia: Vec<f64>,
    /// Σ_i m_i u_ij per j (planar first moments for gravity), kg·m.
    pub(crate) grav: Vec<Vector2<f64>>,
    /// The same first moments as [x, y] pairs (the lane-generic kernel's form).
    pub(crate) grav_xy: Vec<[f64; 2]>,
    /// In-plane basis (e1, e2) with e1 × e2 = the common normal.
    pub(crate) e1: Vector3<f64>,
    pub(crate) e2: Vector3<f64>,
}

/// How M and b are evaluated.
#[derive(Debug, Clone)]
enum Kinematics {
    Planar(PlanarFast),
    Tree(Tree),
    /// Planar serial chain with flexible links (assumed modes, [`super::flexible`]).
    Flexible(Box<FlexChain>),
}

/// The compiled model: immutable, shared by every rollout and thread (module docs).
#[derive(Debug, Clone)]
pub struct CompiledModel {
    model: Arc<Model>,
    variant: RotorCoupling,
    layout: Layout,
    kin: Kinematics,
    /// Constant part of M (rotor inertias of the planar path, reduced rotors), n_x × n_x.
    mass_const: Vec<f64>,
    /// B J⁻¹ Bᵀ (n_links × n_links) and J⁻¹ when the motor blocks of M are constant (the
    /// planar path): the Schur complement then costs O(n²), not O(n² m).
    schur_const: Option<(Vec<f64>, Vec<f64>)>,
    forces: Vec<JointForce>,
    friction: Vec<FrictionCoord>,
    gravity: Vector3<f64>,
    integrator: Integrator,
    dt: f64,
}

impl CompiledModel {
    /// Compiles `model` for `variant`, integrated by `integrator` at step `dt` (s); the
    /// friction laws come from the joints (`<flexarm:friction>`, else URDF `<dynamics
    /// friction>` as Coulomb friction).
    pub fn new(
        model: Arc<Model>,
        variant: RotorCoupling,
        integrator: Integrator,
        dt: f64,
    ) -> Result<CompiledModel, DynamicsError> {
        let layout = Layout::of(&model);
        let nx = layout.n_x;
        let planar = planar_params(&model);
        if model.has_flexible_links() {
            return Self::new_flexible(model, variant, integrator, dt, layout, planar);
        }
        let kin = match (variant, planar) {
            (_, Ok(p)) => Kinematics::Planar(p),
            (RotorCoupling::Thesis, Err(reason)) => {
                return Err(DynamicsError::Variant {
                    variant: variant.name(),
                    robot: model.name.clone(),
                    reason: reason.to_string(),
                });
            }
            (_, Err(_)) => Kinematics::Tree(Tree::new(&model, variant == RotorCoupling::Full)),
        };
        let mut mass_const = vec![0.0; nx * nx];
        let planar_kin = matches!(kin, Kinematics::Planar(_));
        for (i, j) in model.joints.iter().enumerate() {
            let Some(r) = j.rotor else { continue };
            if r.inertia <= 0.0 {
                continue;
            }
            let dof = layout.joints[i].actuated;
            match variant {
                RotorCoupling::Reduced => mass_const[dof * nx + dof] += r.inertia,
                RotorCoupling::Full | RotorCoupling::Thesis if planar_kin => {
                    // Rotor speed about the common axis: ψ̇ = Σ_{k ≤ carrier} s_k q̇_k + s_j N ẋ_dof
                    // (N = 1 for the thesis variant); energy ½ J_r ψ̇², J_r = J / N².
                    let Kinematics::Planar(p) = &kin else {
                        unreachable!()
                    };
                    let gear = if variant == RotorCoupling::Full {
                        r.gear_ratio
                    } else {
                        1.0
                    };
                    let jr = r.inertia / (gear * gear);
                    let mut bv = vec![0.0; nx];
                    if let Some(c) = j.parent {
                        for k in 0..=c {
                            bv[k] += p.sign[k];
                        }
                    }
                    bv[dof] += p.sign[i] * gear;
                    for a in 0..nx {
                        for b in 0..nx {
                            mass_const[a * nx + b] += jr * bv[a] * bv[b];
                        }
                    }
                }
                _ => {} // full variant on the tree: rotor bodies of the extended tree
            }
        }
        let schur_const = planar_kin.then(|| {
            let (n, m) = (layout.n_links, layout.n_motors);
            let jinv: Vec<f64> = (0..m)
                .map(|i| 1.0 / mass_const[(n + i) * nx + n + i])
                .collect();
            let mut c = vec![0.0; n * n];
            for i in 0..n {
                for k in 0..n {
                    for (mi, ji) in jinv.iter().enumerate() {
                        c[i * n + k] +=
                            mass_const[i * nx + n + mi] * mass_const[k * nx + n + mi] * ji;
                    }
                }
            }
            (c, jinv)
        });
        let forces = model
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| {
                let a = layout.joints[i];
                JointForce {
                    q: a.q,
                    actuated: a.actuated,
                    spring: match (j.compliance, a.theta) {
                        (Some(c), Some(t)) => Some((t, c.stiffness, c.damping)),
                        _ => None,
                    },
                    damping: j.damping,
                }
            })
            .collect();
        let friction = model
            .joints
            .iter()
            .enumerate()
            .filter_map(|(i, j)| {
                let spec = match (&j.friction, j.coulomb_friction) {
                    (Some(s), _) => Some(*s),
                    (None, c) if c > 0.0 => {
                        Some(crate::friction::FrictionSpec::coulomb_viscous(c, 0.0))
                    }
                    _ => None,
                }?;
                Some(FrictionCoord {
                    joint: i,
                    dof: layout.joints[i].actuated,
                    law: FrictionLaw::new(spec),
                })
            })
            .collect();
        Ok(CompiledModel {
            gravity: model.gravity,
            model,
            variant,
            layout,
            kin,
            mass_const,
            schur_const,
            forces,
            friction,
            integrator,
            dt,
        })
    }

    /// [`Self::new`] for a model with flexible links: the assumed-modes path (planar serial
    /// chains of revolute joints only).
    fn new_flexible(
        model: Arc<Model>,
        variant: RotorCoupling,
        integrator: Integrator,
        dt: f64,
        layout: Layout,
        planar: Result<PlanarFast, NotPlanar>,
    ) -> Result<CompiledModel, DynamicsError> {
        let err = |reason: String| DynamicsError::Variant {
            variant: variant.name(),
            robot: model.name.clone(),
            reason,
        };
        let p = planar.map_err(|r| {
            err(format!(
                "flexible links need a planar serial chain of revolute joints ({r})"
            ))
        })?;
        let chain = FlexChain::new(&model, &p, &layout).map_err(|e| err(e.to_string()))?;
        let mass_const = chain.constant_mass(&model, &p, variant, &layout);
        let rigid = CompiledModel::new(Arc::new(model.rigid_shadow()), variant, integrator, dt)?;
        Ok(CompiledModel {
            gravity: model.gravity,
            model,
            variant,
            layout,
            kin: Kinematics::Flexible(Box::new(chain)),
            mass_const,
            schur_const: None,
            forces: rigid.forces,
            friction: rigid.friction,
            integrator,
            dt,
        })
    }

    /// The assumed-modes chain when the model has flexible links.
    pub fn flexible(&self) -> Option<&FlexChain> {
        match &self.kin {
            Kinematics::Flexible(c) => Some(c),
            _ => None,
        }
    }

    /// Total mechanical energy T + V at (x, ẋ), J: ½ ẋᵀ M ẋ, the joint springs, the beams'
    /// strain energy and gravity (the flexible path's own expressions; for rigid models the
    /// same as [`super::Dynamics`]'s).
    pub fn energy(&self, s: &mut Scratch, x: &[f64], v: &[f64]) -> f64 {
        let nx = self.layout.n_x;
        self.mass_and_bias(s, x, v);
        let mut t = 0.0;
        for a in 0..nx {
            for b in 0..nx {
                t += 0.5 * v[a] * s.mass[a * nx + b] * v[b];
            }
        }
        let mut pe = 0.0;
        for j in &self.forces {
            if let Some((th, k, _)) = j.spring {
                let d = x[th] - x[j.q];
                pe += 0.5 * k * d * d;
            }
        }
        match &self.kin {
            Kinematics::Flexible(c) => {
                pe += c.beam_energy(x) + c.gravity_energy(x, &self.gravity);
            }
            _ => {
                let q = &x[..self.layout.n_links];
                let poses = self.model.body_poses(q);
                for (i, b) in self.model.bodies.iter().enumerate() {
                    let c = poses[i].transform_point(&nalgebra::Point3::from(b.inertia.com));
                    pe -= b.inertia.mass * self.gravity.dot(&c.coords);
                }
            }
        }
        t + pe
    }

    /// The source model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// The rotor-coupling variant.
    pub fn variant(&self) -> RotorCoupling {
        self.variant
    }
    /// The coordinate layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// The integrator.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }
    /// The step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// True when the planar fast path evaluates M and b.
    pub fn is_planar(&self) -> bool {
        matches!(self.kin, Kinematics::Planar(_))
    }
    /// Joints with friction, in the order of [`State::friction`].
    pub fn friction(&self) -> &[FrictionCoord] {
        &self.friction
    }

    /// Replaces the friction law of joint `joint` (`None` removes it).
    pub fn set_friction(&mut self, joint: usize, law: Option<FrictionLaw>) {
        self.friction.retain(|f| f.joint != joint);
        if let Some(l) = law {
            let dof = self.layout.joints[joint].actuated;
            self.friction.push(FrictionCoord { joint, dof, law: l });
            self.friction.sort_by_key(|f| f.joint);
        }
    }

    /// Fresh scratch space for this model.
    pub fn scratch(&self) -> Scratch {
        let n = self.layout.n_links;
        let m = self.layout.n_motors;
        let nx = self.layout.n_x;
        let nf = self.friction.len();
        let (schur_len, flex) = match &self.kin {
            Kinematics::Flexible(c) => (nx * nx, c.work()),
            _ => (n * n, FlexWork::default()),
        };
        Scratch {
            flex,
            cphi: vec![0.0; n],
            sphi: vec![0.0; n],
            phid: vec![0.0; n],
            dmat: vec![0.0; n * n],
            hg: vec![0.0; n],
            tree: TreeData::default(),
            mass: vec![0.0; nx * nx],
            bias: vec![0.0; nx],
            force: vec![0.0; nx],
            schur: vec![0.0; schur_len],
            jinv: vec![0.0; m],
            tq: vec![0.0; n],
            x0: vec![0.0; nx],
            v0: vec![0.0; nx],
            xs: vec![0.0; nx],
            vs: vec![0.0; nx],
            a: vec![0.0; nx],
            acc_x: vec![0.0; nx],
            acc_v: vec![0.0; nx],
            y: vec![0.0; nx * nf],
            w: vec![0.0; nf * nf],
            ftau: vec![0.0; nf],
            fstates: vec![Default::default(); nf],
        }
    }

    /// A state at rest at x = 0 with friction states at zero.
    pub fn rest_state(&self) -> State {
        let nx = self.layout.n_x;
        let nf = self.friction.len();
        State {
            t: 0.0,
            x: nalgebra::DVector::zeros(nx),
            v: nalgebra::DVector::zeros(nx),
            friction: vec![Default::default(); nf],
            friction_torque: vec![0.0; nf],
            n_q: self.layout.n_links,
            n_theta: self.layout.n_motors,
        }
    }

    /// Mass matrix M(x) into `s.mass` (row-major n_x × n_x) and bias forces
    /// b(x, ẋ) = C ẋ + g(x) into `s.bias`, N·m (thesis ch.2 eq.11–12, ch.3 eq.29–30).
    pub fn mass_and_bias(&self, s: &mut Scratch, x: &[f64], v: &[f64]) {
        let nx = self.layout.n_x;
        match &self.kin {
            Kinematics::Planar(p) => {
                planar_mass_and_bias(p, s, x, v, &self.gravity, nx, &self.mass_const)
            }
            Kinematics::Tree(t) => {
                t.mass_and_bias_f64(&mut s.tree, x, v, &self.gravity, &mut s.mass, &mut s.bias);
                for (m, c) in s.mass.iter_mut().zip(&self.mass_const) {
                    *m += c;
                }
            }
            Kinematics::Flexible(c) => flex_mass_and_bias(
                c,
                &mut s.flex,
                x,
                v,
                &self.gravity,
                nx,
                &self.mass_const,
                &mut s.mass,
                &mut s.bias,
            ),
        }
    }

    /// Applied generalized forces Q(x, ẋ, τ) of the springs, spring dampers, URDF joint
    /// damping and motor torques `tau` (one per joint, N·m) into `s.force`.
    pub fn applied_forces(&self, s: &mut Scratch, x: &[f64], v: &[f64], tau: &[f64]) {
        let f = &mut s.force;
        applied_forces_lanes(&self.forces, f, x, v, tau);
        if let Kinematics::Flexible(c) = &self.kin {
            c.elastic_forces(x, v, f);
        }
    }

    /// Factorizes `s.mass` through the Schur complement of its diagonal motor block (module
    /// docs) into `s.schur` (Cholesky factor L, lower, row-major) and `s.jinv`. False when M
    /// is not positive definite.
    pub fn factor(&self, s: &mut Scratch) -> bool {
        let (n, m) = (self.layout.n_links, self.layout.n_motors);
        if let Some((c, jinv)) = &self.schur_const {
            return factor_const(s, n, c, jinv);
        }
        if let Kinematics::Flexible(_) = &self.kin {
            // Dense Cholesky of the whole M: the modal block couples to everything.
            let nx = self.layout.n_x;
            s.schur.copy_from_slice(&s.mass);
            return cholesky_in_place(&mut s.schur, nx);
        }
        macro_rules! sizes {
            ($(($a:literal, $b:literal)),*) => {
                match (n, m) {
                    $(($a, $b) => factor_kernel::<$a, $b>(s, $a, $b),)*
                    (n, m) => factor_kernel::<0, 0>(s, n, m),
                }
            };
        }
        sizes!(
            (2, 2),
            (2, 0),
            (3, 3),
            (3, 0),
            (4, 4),
            (6, 3),
            (6, 6),
            (6, 0)
        )
    }

    /// Solves M a = rhs with the factorization of [`Self::factor`], in place on `rhs`.
    pub fn solve_in_place(&self, s: &mut Scratch, rhs: &mut [f64]) {
        let (n, m) = (self.layout.n_links, self.layout.n_motors);
        if let Kinematics::Flexible(_) = &self.kin {
            cholesky_solve(&s.schur, self.layout.n_x, rhs);
            return;
        }
        let parts = SolveParts {
            mass: &s.mass,
            jinv: &s.jinv,
            schur: &s.schur,
            tq: &mut s.tq,
        };
        solve_lanes(parts, rhs, n, m);
    }

    /// Forward dynamics ẍ = M⁻¹ (Q − b) into `s.a`; false when M is not positive definite.
    pub fn accel(&self, s: &mut Scratch, x: &[f64], v: &[f64], tau: &[f64]) -> bool {
        let mut a = std::mem::take(&mut s.a);
        let ok = self.accel_into(s, x, v, tau, &mut a);
        s.a = a;
        ok
    }

    /// [`Self::accel`] into `a` (n_x).
    fn accel_into(
        &self,
        s: &mut Scratch,
        x: &[f64],
        v: &[f64],
        tau: &[f64],
        a: &mut [f64],
    ) -> bool {
        self.mass_and_bias(s, x, v);
        self.applied_forces(s, x, v, tau);
        for i in 0..self.layout.n_x {
            a[i] = s.force[i] - s.bias[i];
        }
        if !self.factor(s) {
            return false;
        }
        self.solve_in_place(s, a);
        true
    }

    /// Y = M⁻¹ Eᵀ for the friction coordinates (velocity change per unit impulse), from the
    /// current factorization, into `s.y` (column k at `s.y[k * n_x ..]`).
    fn friction_response(&self, s: &mut Scratch) {
        let nx = self.layout.n_x;
        let mut y = std::mem::take(&mut s.y);
        for (k, f) in self.friction.iter().enumerate() {
            let col = &mut y[k * nx..(k + 1) * nx];
            col.fill(0.0);
            col[f.dof] = 1.0;
            self.solve_in_place(s, col);
        }
        s.y = y;
    }

    /// Advances `st` by one step with motor torques `tau` (N·m, one per joint) held constant
    /// (zero-order hold): the smooth dynamics by RK4 or semi-implicit Euler, then the implicit
    /// friction stage (see [`super::integrate`]). Allocates nothing.
    pub fn step(&self, s: &mut Scratch, st: &mut State, tau: &[f64]) -> StepReport {
        let h = self.dt;
        s.x0.copy_from_slice(st.x.as_slice());
        s.v0.copy_from_slice(st.v.as_slice());
        let x0 = std::mem::take(&mut s.x0);
        let v0 = std::mem::take(&mut s.v0);
        let ok = match self.integrator {
            Integrator::Rk4 => self.rk4(s, &x0, &v0, tau, st),
            Integrator::SemiImplicitEuler => self.semi_implicit(s, &x0, &v0, tau, st),
        };
        if ok && !self.friction.is_empty() {
            self.friction_stage(s, st, &x0);
        }
        s.x0 = x0;
        s.v0 = v0;
        if !ok {
            return StepReport::Unstable {
                t: st.t,
                joint: String::new(),
                what: "mass matrix not positive definite".into(),
            };
        }
        st.t += h;
        self.check(st)
    }

    fn rk4(&self, s: &mut Scratch, x0: &[f64], v0: &[f64], tau: &[f64], st: &mut State) -> bool {
        let mut b = Rk4Bufs {
            a: std::mem::take(&mut s.a),
            acc_x: std::mem::take(&mut s.acc_x),
            acc_v: std::mem::take(&mut s.acc_v),
            xs: std::mem::take(&mut s.xs),
            vs: std::mem::take(&mut s.vs),
        };
        let friction = !self.friction.is_empty();
        let ok = rk4_lanes(
            self.dt,
            self.layout.n_x,
            x0,
            v0,
            &mut b,
            |stage, x, v, a| {
                let ok = self.accel_into(s, x, v, tau, a);
                // Stage 1's factorization serves the friction stage.
                if ok && stage == 0 && friction {
                    self.friction_response(s);
                }
                ok as u32
            },
            st.x.as_mut_slice(),
            st.v.as_mut_slice(),
        );
        (s.a, s.acc_x, s.acc_v, s.xs, s.vs) = (b.a, b.acc_x, b.acc_v, b.xs, b.vs);
        ok == 1
    }

    fn semi_implicit(
        &self,
        s: &mut Scratch,
        x0: &[f64],
        v0: &[f64],
        tau: &[f64],
        st: &mut State,
    ) -> bool {
        let h = self.dt;
        if !self.accel(s, x0, v0, tau) {
            return false;
        }
        if !self.friction.is_empty() {
            self.friction_response(s);
        }
        let x = st.x.as_mut_slice();
        let v = st.v.as_mut_slice();
        for i in 0..self.layout.n_x {
            v[i] = v0[i] + s.a[i] * h;
            x[i] = x0[i] + v[i] * h;
        }
        true
    }

    /// The implicit friction impulse of [`super::integrate`]: projected Gauss–Seidel over the
    /// friction coordinates on W = h E M⁻¹ Eᵀ, each scalar law solved implicitly, starting from
    /// the previous step's torques.
    fn friction_stage(&self, s: &mut Scratch, st: &mut State, x0: &[f64]) {
        let h = self.dt;
        let c = self.integrator.mean_velocity_factor();
        let nf = self.friction.len();
        let nx = self.layout.n_x;
        for a in 0..nf {
            for b in 0..nf {
                s.w[a * nf + b] = h * s.y[b * nx + self.friction[a].dof];
            }
        }
        if st.friction_torque.len() == nf {
            s.ftau.copy_from_slice(&st.friction_torque);
        } else {
            s.ftau.fill(0.0);
        }
        s.fstates.copy_from_slice(&st.friction);
        let max_iter = if nf == 1 { 1 } else { 50 };
        for sweep in 0..max_iter {
            let mut change: f64 = 0.0;
            for a in 0..nf {
                let dof = self.friction[a].dof;
                let mut others = 0.0;
                for b in 0..nf {
                    if b != a {
                        others += s.w[a * nf + b] * s.ftau[b];
                    }
                }
                let k = StepCoupling {
                    v_free: st.v[dof] - others,
                    v_mean_free: (st.x[dof] - x0[dof]) / h - c * others,
                    w: s.w[a * nf + a],
                    c,
                    h,
                };
                let law = &self.friction[a].law;
                let r = if sweep == 0 {
                    law.implicit_step_from(&st.friction[a], &k, s.ftau[a])
                } else {
                    law.implicit_step_refine(&st.friction[a], &k, s.ftau[a])
                };
                change = change.max((r.tau - s.ftau[a]).abs());
                s.ftau[a] = r.tau;
                s.fstates[a] = r.state;
            }
            let scale = s.ftau.iter().fold(0.0f64, |m, t| m.max(t.abs()));
            if change <= 1e-12 * (1.0 + scale) {
                break;
            }
        }
        let x = st.x.as_mut_slice();
        let v = st.v.as_mut_slice();
        for i in 0..nx {
            let mut dv = 0.0;
            for k in 0..nf {
                dv += s.y[k * nx + i] * s.ftau[k];
            }
            let dv = dv * h;
            v[i] -= dv;
            x[i] -= dv * (c * h);
        }
        st.friction.copy_from_slice(&s.fstates);
        if st.friction_torque.len() == nf {
            st.friction_torque.copy_from_slice(&s.ftau);
        } else {
            st.friction_torque = s.ftau.clone();
        }
    }

    fn check(&self, st: &State) -> StepReport {
        let bad = |v: f64| !v.is_finite() || v.abs() > DIVERGENCE_LIMIT;
        for i in 0..st.x.len() {
            if bad(st.x[i]) || bad(st.v[i]) {
                return self.unstable_at(st.t - self.dt, i, st.x[i], st.v[i]);
            }
        }
        if let Kinematics::Flexible(c) = &self.kin {
            // The assumed modes are a small-deflection model: a tip deflection beyond the beam
            // length is a diverged run, not a motion.
            for (i, l) in c.links.iter().enumerate() {
                let (w, _) = c.tip_deflection(i, st.x.as_slice());
                if l.m > 0 && !(w.abs() <= l.length) {
                    return StepReport::Unstable {
                        t: st.t - self.dt,
                        joint: self.model.joints[i].name.clone(),
                        what: format!(
                            "tip deflection {w:.3e} m of the link exceeds its length {} m \
                             (outside the small-deflection assumed-modes model)",
                            l.length
                        ),
                    };
                }
            }
        }
        StepReport::Ok
    }

    fn unstable_at(&self, t: f64, coord: usize, x: f64, v: f64) -> StepReport {
        let m = &self.model;
        let n = m.n_links();
        let (joint, kind) = if coord < n {
            (m.joints[coord].name.clone(), "link")
        } else if coord < n + self.layout.n_motors {
            (m.joints[m.joint_of_motor(coord - n)].name.clone(), "motor")
        } else {
            let link = (0..n)
                .find(|&i| {
                    let (a, c) = self.layout.modal[i];
                    (a..a + c).contains(&coord)
                })
                .unwrap_or(0);
            (m.joints[link].name.clone(), "modal amplitude")
        };
        StepReport::Unstable {
            t,
            joint,
            what: format!("{kind} coordinate diverged (position {x:e}, velocity {v:e})"),
        }
    }
}

/// Work space of one thread's evaluations and steps (the mutable "data" half), sized by
/// [`CompiledModel::scratch`]; nothing in it outlives a call.
#[derive(Debug, Clone)]
pub struct Scratch {
    flex: FlexWork,
    cphi: Vec<f64>,
    sphi: Vec<f64>,
    phid: Vec<f64>,
    dmat: Vec<f64>,
    hg: Vec<f64>,
    tree: TreeData,
    /// M(x), row-major n_x × n_x, kg·m² (after [`CompiledModel::mass_and_bias`]).
    pub mass: Vec<f64>,
    /// b(x, ẋ), N·m.
    pub bias: Vec<f64>,
    /// Q(x, ẋ, τ), N·m.
    pub force: Vec<f64>,
    schur: Vec<f64>,
    jinv: Vec<f64>,
    tq: Vec<f64>,
    x0: Vec<f64>,
    v0: Vec<f64>,
    xs: Vec<f64>,
    vs: Vec<f64>,
    /// ẍ of the last [`CompiledModel::accel`].
    pub a: Vec<f64>,
    acc_x: Vec<f64>,
    acc_v: Vec<f64>,
    y: Vec<f64>,
    w: Vec<f64>,
    ftau: Vec<f64>,
    fstates: Vec<crate::friction::FrictionState>,
}

/// [`CompiledModel::factor`] with a constant B J⁻¹ Bᵀ (`c`) and J⁻¹: S = A − c, then
/// Cholesky.
fn factor_const(s: &mut Scratch, n: usize, c: &[f64], jinv: &[f64]) -> bool {
    factor_const_lanes(n, c, jinv, &s.mass, &mut s.jinv, &mut s.schur) == 1
}

/// [`factor_const`] for any lane type: S = A − c of `mass` into `schur` and Cholesky, `jinv`
/// copied into `jinv_out`; the mask of the lanes whose S is positive definite.
pub(crate) fn factor_const_lanes<L: Lane>(
    n: usize,
    c: &[L],
    jinv: &[L],
    mass: &[L],
    jinv_out: &mut [L],
    schur: &mut [L],
) -> u32 {
    // Fixed sizes for the common chains (unrolled, no bounds checks, no memcpy call); the
    // arithmetic is the same for every N.
    macro_rules! sizes {
        ($($a:literal),*) => {
            match n {
                $($a => factor_const_kernel::<L, $a>($a, c, jinv, mass, jinv_out, schur),)*
                _ => factor_const_kernel::<L, 0>(n, c, jinv, mass, jinv_out, schur),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8, 10, 12)
}

/// [`factor_const_lanes`] for N links (N = 0: any number, `n`).
#[inline(always)]
fn factor_const_kernel<L: Lane, const N: usize>(
    n: usize,
    c: &[L],
    jinv: &[L],
    mass: &[L],
    jinv_out: &mut [L],
    schur: &mut [L],
) -> u32 {
    let n = if N == 0 { n } else { N };
    let nx = n + jinv.len();
    for (d, j) in jinv_out.iter_mut().zip(jinv) {
        *d = *j;
    }
    let (mass, schur, c) = (&mass[..nx * nx], &mut schur[..n * n], &c[..n * n]);
    for i in 0..n {
        for k in 0..=i {
            schur[i * n + k] = mass[i * nx + k] - c[i * n + k];
        }
    }
    cholesky_lanes(schur, n)
}

/// [`CompiledModel::factor`] for N links and M motors (N = 0: the dynamic sizes `n`, `m`);
/// fixed sizes let the compiler unroll, with the same arithmetic in the same order.
fn factor_kernel<const N: usize, const M: usize>(s: &mut Scratch, n: usize, m: usize) -> bool {
    let (n, m) = if N == 0 { (n, m) } else { (N, M) };
    let nx = n + m;
    let mass = &s.mass[..nx * nx];
    let jinv = &mut s.jinv[..m];
    for i in 0..m {
        let d = mass[(n + i) * nx + n + i];
        if !(d > 0.0) {
            return false;
        }
        jinv[i] = 1.0 / d;
    }
    let schur = &mut s.schur[..n * n];
    for i in 0..n {
        for k in 0..=i {
            let mut v = mass[i * nx + k];
            for mi in 0..m {
                v -= mass[i * nx + n + mi] * mass[k * nx + n + mi] * jinv[mi];
            }
            schur[i * n + k] = v;
        }
    }
    cholesky_in_place(schur, n)
}

/// Work space and factors of [`solve_lanes`]: M (n_x × n_x), J⁻¹ (motors), the Cholesky factor
/// of the Schur complement (links × links) and a links-sized buffer.
pub(crate) struct SolveParts<'a, L> {
    pub(crate) mass: &'a [L],
    pub(crate) jinv: &'a [L],
    pub(crate) schur: &'a [L],
    pub(crate) tq: &'a mut [L],
}

/// [`CompiledModel::solve_in_place`] on the Schur-complement factorization for any lane type.
pub(crate) fn solve_lanes<L: Lane>(p: SolveParts<L>, rhs: &mut [L], n: usize, m: usize) {
    macro_rules! sizes {
        ($(($a:literal, $b:literal)),*) => {
            match (n, m) {
                $(($a, $b) => solve_kernel::<L, $a, $b>(p, rhs, $a, $b),)*
                (n, m) => solve_kernel::<L, 0, 0>(p, rhs, n, m),
            }
        };
    }
    sizes!(
        (1, 1),
        (2, 2),
        (2, 0),
        (3, 3),
        (3, 0),
        (4, 4),
        (5, 5),
        (6, 3),
        (6, 6),
        (6, 0),
        (7, 7),
        (8, 8),
        (10, 10),
        (12, 12)
    )
}

/// [`solve_lanes`] for N links and M motors (N = 0: dynamic sizes).
#[inline(always)]
fn solve_kernel<L: Lane, const N: usize, const M: usize>(
    p: SolveParts<L>,
    rhs: &mut [L],
    n: usize,
    m: usize,
) {
    let (n, m) = if N == 0 { (n, m) } else { (N, M) };
    let nx = n + m;
    let (mass, jinv, tq, schur) = (
        &p.mass[..nx * nx],
        &p.jinv[..m],
        &mut p.tq[..n],
        &p.schur[..n * n],
    );
    let rhs = &mut rhs[..nx];
    // t_q = f_q − B J⁻¹ f_θ
    for i in 0..n {
        let mut v = rhs[i];
        for mi in 0..m {
            v -= mass[i * nx + n + mi] * jinv[mi] * rhs[n + mi];
        }
        tq[i] = v;
    }
    cholesky_solve_lanes(schur, n, tq);
    rhs[..n].copy_from_slice(tq);
    // a_θ = J⁻¹ (f_θ − Bᵀ a_q)
    for mi in 0..m {
        let mut v = rhs[n + mi];
        for i in 0..n {
            v -= mass[i * nx + n + mi] * rhs[i];
        }
        rhs[n + mi] = v * jinv[mi];
    }
}

/// In-place Cholesky factorization of the lower triangle of the row-major n × n matrix `a`
/// (A = L Lᵀ, L overwrites the lower triangle); false if A is not positive definite.
#[inline(always)]
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    cholesky_lanes(a, n) == 1
}

/// [`cholesky_in_place`] for any lane type: the mask of the lanes whose matrix is positive
/// definite (the others are left with NaN or garbage in their lane).
#[inline(always)]
pub(crate) fn cholesky_lanes<L: Lane>(a: &mut [L], n: usize) -> u32 {
    let a = &mut a[..n * n];
    let mut ok = L::all();
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        ok &= d.positive_finite();
        if ok == 0 {
            return 0;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        let inv = L::splat(1.0) / d;
        for i in (j + 1)..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v * inv;
        }
    }
    ok
}

/// Solves L Lᵀ x = b in place with the factor of [`cholesky_in_place`].
#[inline(always)]
pub fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    cholesky_solve_lanes(l, n, b)
}

/// [`cholesky_solve`] for any lane type.
#[inline(always)]
pub(crate) fn cholesky_solve_lanes<L: Lane>(l: &[L], n: usize, b: &mut [L]) {
    let (l, b) = (&l[..n * n], &mut b[..n]);
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * n + k] * b[k];
        }
        b[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in (i + 1)..n {
            v -= l[k * n + i] * b[k];
        }
        b[i] = v / l[i * n + i];
    }
}

/// Why a model is not a planar serial chain of revolute joints about parallel axes (the
/// chain of the planar closed form, thesis ch.3 eq.29, and of the flexible-link model).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NotPlanar {
    /// The model has no movable joint.
    #[error("the model has no movable joint")]
    NoJoint,
    /// The joints branch.
    #[error("the thesis variant needs a serial chain")]
    NotSerial,
    /// A joint is not revolute.
    #[error("joint '{joint}' is not revolute")]
    NotRevolute {
        /// The URDF joint name.
        joint: String,
    },
    /// A joint's parent is not the joint before it.
    #[error("joint '{joint}' does not follow joint {previous}")]
    OutOfOrder {
        /// The URDF joint name.
        joint: String,
        /// Index of the joint it should follow.
        previous: usize,
    },
    /// A joint's axis is not parallel to the first joint's.
    #[error("joint '{joint}' axis is not parallel to the first joint axis")]
    AxisNotParallel {
        /// The URDF joint name.
        joint: String,
    },
}

/// The planar fast path's parameters, or why the model is not a planar serial chain of
/// revolute joints with parallel axes.
pub(crate) fn planar_params(model: &Model) -> Result<PlanarFast, NotPlanar> {
    let n = model.n_links();
    if n == 0 {
        return Err(NotPlanar::NoJoint);
    }
    if !model.is_serial_chain() {
        return Err(NotPlanar::NotSerial);
    }
    for (i, j) in model.joints.iter().enumerate() {
        if j.kind != JointKind::Revolute {
            return Err(NotPlanar::NotRevolute {
                joint: j.name.clone(),
            });
        }
        if i > 0 && j.parent != Some(i - 1) {
            return Err(NotPlanar::OutOfOrder {
                joint: j.name.clone(),
                previous: i - 1,
            });
        }
    }
    let q0 = vec![0.0; n];
    let poses = model.body_poses(&q0);
    let axis_w = |i: usize| poses[i].rotation * model.joints[i].axis.into_inner();
    let nrm = axis_w(0);
    let mut sign = Vec::with_capacity(n);
    for i in 0..n {
        let d = axis_w(i).dot(&nrm);
        if (d.abs() - 1.0).abs() > 1e-9 {
            return Err(NotPlanar::AxisNotParallel {
                joint: model.joints[i].name.clone(),
            });
        }
        sign.push(d.signum());
    }
    let e1 = {
        let t = if nrm.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (t - nrm * nrm.dot(&t)).normalize()
    };
    let e2 = nrm.cross(&e1);
    let proj = |v: Vector3<f64>| Vector2::new(v.dot(&e1), v.dot(&e2));
    let origin = |i: usize| poses[i].translation.vector;
    let mut c = Vec::with_capacity(n);
    let mut r = Vec::with_capacity(n);
    let mut m = Vec::with_capacity(n);
    let mut inertia = Vec::with_capacity(n);
    for (i, pose) in poses.iter().enumerate() {
        let ib = model.bodies[i].inertia.transformed(pose);
        c.push(proj(ib.com - origin(i)));
        m.push(ib.mass);
        inertia.push(nrm.dot(&(ib.inertia_com * nrm)));
        r.push(if i + 1 < n {
            proj(origin(i + 1) - origin(i))
        } else {
            Vector2::zeros()
        });
    }
    let u = |i: usize, j: usize| -> Vector2<f64> {
        if j < i {
            r[j]
        } else if j == i {
            c[i]
        } else {
            Vector2::zeros()
        }
    };
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n * n];
    let mut grav = vec![Vector2::zeros(); n];
    for j in 0..n {
        for k in 0..n {
            for (i, &mi) in m.iter().enumerate().skip(j.max(k)) {
                let (uj, uk) = (u(i, j), u(i, k));
                a[j * n + k] += mi * uj.dot(&uk);
                b[j * n + k] += mi * (uj.x * uk.y - uj.y * uk.x);
            }
        }
        for (i, &mi) in m.iter().enumerate().skip(j) {
            grav[j] += u(i, j) * mi;
        }
    }
    Ok(PlanarFast {
        n,
        sign,
        a,
        b,
        inertia,
        grav_xy: grav.iter().map(|g| [g.x, g.y]).collect(),
        grav,
        e1,
        e2,
    })
}

/// M and b of the planar chain in relative coordinates: with φ_i = Σ_{k≤i} s_k q_k,
/// M_q,ik = s_i s_k Σ_{j≥i} Σ_{l≥k} D_jl(φ) and b_q,i = s_i Σ_{j≥i} (h_j + G_j) (the
/// expressions of [`super::planar`]; A_jk = s_k for k ≤ j maps relative to absolute rates).
fn planar_mass_and_bias(
    p: &PlanarFast,
    s: &mut Scratch,
    x: &[f64],
    v: &[f64],
    g: &Vector3<f64>,
    nx: usize,
    mass_const: &[f64],
) {
    let view = PlanarView {
        n: p.n,
        sign: &p.sign,
        a: &p.a,
        b: &p.b,
        inertia: &p.inertia,
        grav: &p.grav_xy,
        gx: g.dot(&p.e1),
        gy: g.dot(&p.e2),
    };
    let work = PlanarWork {
        sphi: &mut s.sphi,
        cphi: &mut s.cphi,
        phid: &mut s.phid,
        dmat: &mut s.dmat,
        hg: &mut s.hg,
    };
    planar_mass_and_bias_lanes(&view, work, x, v, nx, mass_const, &mut s.mass, &mut s.bias);
}

/// The planar chain's parameters per lane (one rollout per lane; for `f64` the slices of
/// [`PlanarFast`]), with the gravity's in-plane components gx = g·e1, gy = g·e2 (m/s²).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlanarView<'a, L> {
    pub(crate) n: usize,
    pub(crate) sign: &'a [L],
    pub(crate) a: &'a [L],
    pub(crate) b: &'a [L],
    pub(crate) inertia: &'a [L],
    pub(crate) grav: &'a [[L; 2]],
    pub(crate) gx: L,
    pub(crate) gy: L,
}

/// Work space of [`planar_mass_and_bias_lanes`].
pub(crate) struct PlanarWork<'a, L> {
    pub(crate) sphi: &'a mut [L],
    pub(crate) cphi: &'a mut [L],
    pub(crate) phid: &'a mut [L],
    pub(crate) dmat: &'a mut [L],
    pub(crate) hg: &'a mut [L],
}

/// [`planar_mass_and_bias`] for any lane type (the scalar path is `L = f64`): M into `mass`
/// (n_x × n_x, kg·m²), b into `bias` (N·m).
#[allow(clippy::too_many_arguments)]
pub(crate) fn planar_mass_and_bias_lanes<L: Lane>(
    p: &PlanarView<L>,
    w: PlanarWork<L>,
    x: &[L],
    v: &[L],
    nx: usize,
    mass_const: &[L],
    mass: &mut [L],
    bias: &mut [L],
) {
    // Fixed sizes for the common chains let the compiler unroll the loops and drop the bounds
    // checks; the arithmetic (and so every result bit) is the same for every N.
    macro_rules! sizes {
        ($($a:literal),*) => {
            match p.n {
                $($a => planar_kernel::<L, $a>(p, w, x, v, nx, mass_const, mass, bias),)*
                _ => planar_kernel::<L, 0>(p, w, x, v, nx, mass_const, mass, bias),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8, 10, 12)
}

/// [`planar_mass_and_bias_lanes`] for N links (N = 0: any number, `p.n`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn planar_kernel<L: Lane, const N: usize>(
    p: &PlanarView<L>,
    w: PlanarWork<L>,
    x: &[L],
    v: &[L],
    nx: usize,
    mass_const: &[L],
    mass: &mut [L],
    bias: &mut [L],
) {
    let n = if N == 0 { p.n } else { N };
    let (x, v, sign) = (&x[..n], &v[..n], &p.sign[..n]);
    let (sphi, cphi, phidv) = (&mut w.sphi[..n], &mut w.cphi[..n], &mut w.phid[..n]);
    let (dmat, hg) = (&mut w.dmat[..n * n], &mut w.hg[..n]);
    let (pa, pb, inertia, grav) = (&p.a[..n * n], &p.b[..n * n], &p.inertia[..n], &p.grav[..n]);
    let zero = L::splat(0.0);
    let (mut phi, mut phid) = (zero, zero);
    for i in 0..n {
        phi += sign[i] * x[i];
        phid += sign[i] * v[i];
        let (sn, cs) = phi.sin_cos();
        sphi[i] = sn;
        cphi[i] = cs;
        phidv[i] = phid;
    }
    let (gx, gy) = (p.gx, p.gy);
    // D(φ) (absolute), and h + G.
    for j in 0..n {
        let mut hj = zero;
        for k in 0..n {
            // Δ = φ_k − φ_j
            let cd = cphi[k] * cphi[j] + sphi[k] * sphi[j];
            let sd = sphi[k] * cphi[j] - cphi[k] * sphi[j];
            let a = pa[j * n + k];
            let b = pb[j * n + k];
            let mut d = a * cd - b * sd;
            if j == k {
                d += inertia[j];
            }
            dmat[j * n + k] = d;
            hj += (-a * sd - b * cd) * phidv[k] * phidv[k];
        }
        // G_j = −g · R(φ_j + π/2) grav_j
        let [ux, uy] = grav[j];
        let rx = -sphi[j] * ux - cphi[j] * uy;
        let ry = cphi[j] * ux - sphi[j] * uy;
        hg[j] = hj - (gx * rx + gy * ry);
    }
    // Suffix sums: row suffix over l ≥ k, then column suffix over j ≥ i.
    for j in 0..n {
        for k in (0..n.saturating_sub(1)).rev() {
            let t = dmat[j * n + k + 1];
            dmat[j * n + k] += t;
        }
    }
    for j in (0..n.saturating_sub(1)).rev() {
        for k in 0..n {
            let t = dmat[(j + 1) * n + k];
            dmat[j * n + k] += t;
        }
        let t = hg[j + 1];
        hg[j] += t;
    }
    // M = (link block) + the constant rotor part; b has no motor-row terms.
    let (mass, mass_const) = (&mut mass[..nx * nx], &mass_const[..nx * nx]);
    for (m, c) in mass.iter_mut().zip(mass_const) {
        *m = *c;
    }
    for i in 0..n {
        let (row, drow) = (&mut mass[i * nx..i * nx + n], &dmat[i * n..(i + 1) * n]);
        for k in 0..n {
            row[k] += sign[i] * sign[k] * drow[k];
        }
        bias[i] = sign[i] * hg[i];
    }
    for b in &mut bias[n..nx] {
        *b = zero;
    }
}

/// Applied generalized forces of the springs, spring dampers, joint damping and motor
/// torques `tau` into `f` (n_x) for any lane type ([`CompiledModel::applied_forces`]).
pub(crate) fn applied_forces_lanes<L: Lane>(
    forces: &[JointForce<L>],
    f: &mut [L],
    x: &[L],
    v: &[L],
    tau: &[L],
) {
    f.fill(L::splat(0.0));
    for (i, j) in forces.iter().enumerate() {
        f[j.actuated] += tau[i] - j.damping * v[j.actuated];
        if let Some((t, k, d)) = j.spring {
            let sp = k * (x[t] - x[j.q]) + d * (v[t] - v[j.q]);
            f[j.q] += sp;
            f[t] -= sp;
        }
    }
}

/// Buffers of [`rk4_lanes`] (n_x each): the stage acceleration, the RK4 sums and the stage
/// state.
#[derive(Debug, Clone)]
pub(crate) struct Rk4Bufs<L> {
    pub(crate) a: Vec<L>,
    pub(crate) acc_x: Vec<L>,
    pub(crate) acc_v: Vec<L>,
    pub(crate) xs: Vec<L>,
    pub(crate) vs: Vec<L>,
}

impl<L: Lane> Rk4Bufs<L> {
    pub(crate) fn new(nx: usize) -> Rk4Bufs<L> {
        let z = vec![L::splat(0.0); nx];
        Rk4Bufs {
            a: z.clone(),
            acc_x: z.clone(),
            acc_v: z.clone(),
            xs: z.clone(),
            vs: z,
        }
    }
}

/// One classical RK4 step of ẍ = a(x, ẋ) from (x0, v0) over `h` (s) into (x, v) for any lane
/// type; `accel(stage, x, v, a_out)` evaluates stage 0…3 and returns the mask of the lanes
/// it could evaluate (M positive definite). Returns the mask of the lanes every stage
/// evaluated; stops early only when no lane is left (the scalar path: at the first failure).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn rk4_lanes<L: Lane>(
    h: f64,
    nx: usize,
    x0: &[L],
    v0: &[L],
    b: &mut Rk4Bufs<L>,
    mut accel: impl FnMut(usize, &[L], &[L], &mut [L]) -> u32,
    x: &mut [L],
    v: &mut [L],
) -> u32 {
    let mut ok = accel(0, x0, v0, &mut b.a);
    if ok == 0 {
        return 0;
    }
    let half = L::splat(0.5 * h);
    // acc_x = v1 + 2 v2 + 2 v3 + v4, acc_v = a1 + 2 a2 + 2 a3 + a4 (in that order).
    for i in 0..nx {
        b.acc_x[i] = v0[i];
        b.acc_v[i] = b.a[i];
        b.xs[i] = x0[i] + v0[i] * half;
        b.vs[i] = v0[i] + b.a[i] * half;
    }
    for stage in 0..3 {
        ok &= accel(stage + 1, &b.xs, &b.vs, &mut b.a);
        if ok == 0 {
            return 0;
        }
        let weight = L::splat(if stage < 2 { 2.0 } else { 1.0 });
        let frac = L::splat(if stage == 0 { 0.5 * h } else { h });
        for i in 0..nx {
            b.acc_x[i] += b.vs[i] * weight;
            b.acc_v[i] += b.a[i] * weight;
            if stage < 2 {
                b.xs[i] = x0[i] + b.vs[i] * frac;
                b.vs[i] = v0[i] + b.a[i] * frac;
            }
        }
    }
    let sixth = L::splat(h / 6.0);
    for i in 0..nx {
        x[i] = x0[i] + b.acc_x[i] * sixth;
        v[i] = v0[i] + b.acc_v[i] * sixth;
    }
    ok
}

/// Read access for the GPU kernels' parameter packing (`batch::gpu`): the planar parameters,
/// the constant mass and Schur parts, the joint forces and the gravity of the compiled model.
#[cfg_attr(not(feature = "gpu"), allow(dead_code))]
impl CompiledModel {
    /// The planar fast path's parameters (None on the tree path).
    pub(crate) fn planar_fast(&self) -> Option<&PlanarFast> {
        match &self.kin {
            Kinematics::Planar(p) => Some(p),
            Kinematics::Tree(_) | Kinematics::Flexible(_) => None,
        }
    }
    /// The extended tree of the general path (None on the planar and flexible paths).
    pub(crate) fn tree(&self) -> Option<&Tree> {
        match &self.kin {
            Kinematics::Tree(t) => Some(t),
            Kinematics::Planar(_) | Kinematics::Flexible(_) => None,
        }
    }
    /// Constant part of M, row-major n_x × n_x, kg·m².
    pub(crate) fn mass_const(&self) -> &[f64] {
        &self.mass_const
    }
    /// B J⁻¹ Bᵀ (n_links × n_links) and J⁻¹ of the planar path.
    pub(crate) fn schur_const(&self) -> Option<(&[f64], &[f64])> {
        self.schur_const
            .as_ref()
            .map(|(c, j)| (c.as_slice(), j.as_slice()))
    }
    /// Per joint: (actuated coordinate, spring (θ index, k N·m/rad, d N·m·s/rad), URDF
    /// damping N·m·s/rad).
    #[allow(clippy::type_complexity)] // the plain tuple of the private JointForce
    pub(crate) fn joint_forces(&self) -> Vec<(usize, Option<(usize, f64, f64)>, f64)> {
        self.forces
            .iter()
            .map(|f| (f.actuated, f.spring, f.damping))
            .collect()
    }
    /// Gravity, m/s².
    pub(crate) fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
}
