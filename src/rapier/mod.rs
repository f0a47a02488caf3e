//! The rapier backend: flexarm models as rapier multibodies with compliant joints and LuGre
//! friction, inside any rapier world, and [`RapierPlant`] so every controller runs on rapier.
//!
//! One source serves both precisions: the default feature `f32` uses `rapier3d`, the
//! feature `f64` uses `rapier3d-f64` (and wins when both are on); [`Real`] is the engine's
//! scalar. flexarm's own math stays nalgebra f64; conversion happens here only.
//!
//! Which rapier feature realizes which part of the model (design and measurements in
//! `docs/rapier-design.md`):
//!
//! * **Links**: dynamic rigid bodies with the URDF inertia (mass, centre of mass, full tensor),
//!   joined by revolute/prismatic multibody joints (reduced coordinates).
//! * **Compliant joint** (rotor + spring + link, `full` coupling): the multibody has the link
//!   coordinate q only (one DoF per joint, as a rigid arm); the rotor's motor coordinate θ is
//!   integrated by [`ArmDriver`] outside the multibody. Its kinetic energy
//!   ½ J_r (a·ω_c + N θ̇)², J_r = J/N², splits into the carrier-fixed ½ J_r (a·ω_c)² (an axial
//!   inertia J_r a aᵀ added to the carrier link) and the rotor momentum
//!   p_θ = J θ̇ + (J/N) a·ω_c with the reaction −d/dt((J/N) θ̇ a) on the carrier, i.e. the
//!   torque −(J/N)(θ̈ a + θ̇ ω_c × a) (gyroscopic terms included, exact in 3-D).
//! * **Spring and rotor step**: per step the driver solves one linear system for all rotors
//!   together: the rotors' momentum balance, the split spring σ = k δ − α k h δ̇ +
//!   (α k h + d) δ̇⁺ (δ = q − θ, α = [`SPRING_SPLIT`]: no numerical damping, stable at any
//!   step) and the multibody's response to σ and to the carrier torques through rapier's
//!   augmented-mass factorization (A⁻¹ of the last step, with the last step's free velocity
//!   increment repeated) — an implicit coupling, not an explicit force from the last state —
//!   with the gear friction solved on it by the native implicit law. σ and the carrier
//!   torques are applied as body torques; after rapier's step the rotors are integrated
//!   exactly with the σ applied and the carrier rate the multibody reached (momentum form),
//!   friction re-solved by the native law.
//! * **Gear friction** of a compliant joint (LuGre, Coulomb + viscous) acts on the outside
//!   rotor's θ̇ with the native model's implicit step (`friction::law`), start/end stiction
//!   included.
//! * **LuGre friction of a rigid joint** on q with the native model's discrete law (thesis
//!   ch.2 eq.1–5): per step the friction F(v) = σ0 z1 + σ1 (z1 − z0)/Δt + σ2 v, z1 the exact bristle
//!   update for frozen v, held over the step and consistent with the end velocity v (rapier's
//!   semi-implicit Euler: mean velocity = end velocity). Before the step F is linearized about
//!   the predicted end velocity v* (from the last step's friction-free velocity increment and
//!   compliance w = Δt (A⁻¹)_qq, read from rapier's augmented mass A): the slope b = F'(v*) ≥ 0
//!   goes into rapier's implicit per-DoF **damping** and the rest a = F(v*) − b v* is a torque.
//!   After the step the native implicit step is solved exactly against that step's coupling
//!   (v_free = v⁺ + w (a + b v⁺)); if its end velocity differs from rapier's by more than
//!   1e-7 rad/s the multibody is moved onto it through the response column A⁻¹ e_q
//!   (velocities, and coordinates by Δt Δv). The bristle state and the start/end stiction
//!   phase (`stiction_end`) advance exactly as in the native model. Coulomb + viscous
//!   friction of a rigid joint uses rapier's per-DoF **dry friction** row and damping; its
//!   torque is reported from the row's impulse.
//! * **Host forces**: `ArmDriver::pre_step` adds the arm's forces on top of whatever the host
//!   put on the arm's bodies and `post_step` restores the host's exactly.
//! * **Rigid joints with a rotor**: armature J on q (Spong's `reduced` coupling for that
//!   joint).
//! * **Motor torques**: on the outside rotor of a compliant joint; on a rigid joint equal and
//!   opposite moments on the two bodies of the DoF (rapier has no public per-DoF force), added
//!   every step and taken off again after it (so are σ and the carrier torques).

mod plant;

pub use plant::{ArmDriver, RapierPlant};

#[cfg(feature = "rapier-f64")]
pub use rapier3d_f64 as engine;

#[cfg(all(feature = "rapier", not(feature = "rapier-f64")))]
pub use rapier3d as engine;

use crate::friction::law::StepCoupling;
use crate::friction::{FrictionKind, FrictionLaw, FrictionState};
use crate::model::{JointKind, Model};
use ::nalgebra::{Isometry3, Matrix3, Vector3};
use engine::prelude::*;

/// The engine's scalar (f32 with the default feature, f64 with `f64`).
pub type Real = engine::math::Real;

/// Share α of the joint spring taken implicitly in the outside rotor's step: the spring torque
/// of a step is −k δ − α k h (δ̇⁺ − δ̇) (h the step). For a single linear oscillator that step
/// map has determinant 1 for every α (no numerical damping), is stable at any step for
/// α ≥ ¼, and its frequency is the exact one to (α/2 − 1/24)(ω h)² (tests/rapier.rs measures
/// the map's period). 0.3 was chosen with the earlier rotor-chain construction, where it
/// reduced a held load's creep at 1/60 s; kept for the same step map.
pub const SPRING_SPLIT: f64 = 0.3;

fn r(x: f64) -> Real {
    x as Real
}

/// Engine scalar → f64 (a no-op in the f64 build).
#[allow(clippy::unnecessary_cast)]
pub fn to_f64(x: Real) -> f64 {
    x as f64
}

use to_f64 as f;

fn vec3(v: &Vector3<f64>) -> Vector {
    Vector::new(r(v.x), r(v.y), r(v.z))
}

/// nalgebra pose (f64) → rapier pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        vec3(&iso.translation.vector),
        Rotation::from_xyzw(r(q.i), r(q.j), r(q.k), r(q.w)).normalize(),
    )
}

fn to_mat3(m: &Matrix3<f64>) -> Matrix {
    Matrix::from_cols(
        Vector::new(r(m[(0, 0)]), r(m[(1, 0)]), r(m[(2, 0)])),
        Vector::new(r(m[(0, 1)]), r(m[(1, 1)]), r(m[(2, 1)])),
        Vector::new(r(m[(0, 2)]), r(m[(1, 2)]), r(m[(2, 2)])),
    )
}

/// Rotation taking the joint frame's X axis (rapier's free axis) onto the joint axis `a`.
fn align_x(a: &Vector3<f64>) -> Rotation {
    Rotation::from_rotation_arc(Vector::X, vec3(a).normalize())
}

/// Error while building a rapier multibody.
#[derive(Debug, thiserror::Error)]
pub enum RapierError {
    /// The model uses something the rapier backend does not realize.
    #[error("robot '{robot}', joint '{joint}': {message}")]
    Unsupported {
        /// Robot.
        robot: String,
        /// Joint.
        joint: String,
        /// What.
        message: String,
    },
    /// The robot description failed to load.
    #[error(transparent)]
    Model(#[from] crate::model::urdf::ModelError),
}

/// Handles of one flexarm joint in the rapier sets.
#[derive(Debug, Clone)]
pub struct JointHandles {
    /// URDF joint name.
    pub name: String,
    /// Body moved by the joint (the link).
    pub link_body: RigidBodyHandle,
    /// Body carrying the stator (the parent link or the base).
    pub carrier_body: RigidBodyHandle,
    /// Multibody joint of the link coordinate q.
    pub joint: MultibodyJointHandle,
    /// Joint axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// A compliant joint whose rotor (θ) is integrated by [`ArmDriver`] outside the
    /// multibody.
    pub outside_rotor: bool,
}

/// A flexarm model inserted into rapier sets: the handle map from URDF joint names to rapier
/// handles and DoFs.
#[derive(Debug, Clone)]
pub struct RapierArm {
    /// Robot name.
    pub robot: String,
    /// The fixed base body.
    pub base: RigidBodyHandle,
    /// Per joint, in the model's joint order.
    pub joints: Vec<JointHandles>,
    /// Every body created (links and rotors), for bookkeeping.
    pub bodies: Vec<RigidBodyHandle>,
}

/// Checks that the rapier backend can realize `model` (called before anything is inserted,
/// so a refused model leaves the caller's sets untouched).
pub fn check_model(model: &Model) -> Result<(), RapierError> {
    for j in &model.joints {
        let unsupported = |m: &str| RapierError::Unsupported {
            robot: model.name.clone(),
            joint: j.name.clone(),
            message: m.to_string(),
        };
        if let Some(f) = &j.friction {
            if f.kind == FrictionKind::Stribeck {
                return Err(unsupported(
                    "Stribeck friction without bristles is not realized on the rapier backend (use lugre or coulomb_viscous)",
                ));
            }
            if f.kind == FrictionKind::CoulombViscous
                && (f.positive.coulomb != f.negative.coulomb
                    || f.positive.viscous != f.negative.viscous)
            {
                return Err(unsupported(
                    "asymmetric Coulomb + viscous friction is not realized on the rapier backend (use lugre)",
                ));
            }
        }
        if let (Some(r), true) = (j.rotor, j.is_compliant())
            && r.gear_ratio <= 0.0
        {
            return Err(unsupported("gear ratio must be > 0"));
        }
    }
    Ok(())
}

/// Inserts `model` at `base_pose` into the caller's sets; the base link becomes a fixed body.
/// One multibody DoF per joint (the link coordinate q): the rotors of compliant joints are
/// not in the multibody (their coordinates θ are integrated by [`ArmDriver`]); each such
/// rotor's carrier-fixed axial inertia J_r = J/N² is added to its carrier link. The model is
/// validated first: on error nothing has been inserted.
pub fn insert(
    model: &Model,
    base_pose: &Isometry3<f64>,
    bodies: &mut RigidBodySet,
    multibody_joints: &mut MultibodyJointSet,
) -> Result<RapierArm, RapierError> {
    check_model(model)?;
    let n = model.n_links();
    let poses = model.body_poses(&vec![0.0; n]);
    // Carrier inertia of the outside rotors: + J_r a aᵀ (a massless axial inertia is the same
    // tensor about any point, so it is added about the carrier's centre of mass).
    let mut correction = vec![Matrix3::<f64>::zeros(); n];
    for j in &model.joints {
        if let (Some(rt), true, Some(p)) = (j.rotor, j.is_compliant(), j.parent) {
            let a = j.origin.rotation * j.axis.into_inner();
            correction[p] += a * a.transpose() * rt.rotor_side_inertia();
        }
    }
    let base = bodies.insert(RigidBodyBuilder::fixed().pose(to_pose(base_pose)).build());
    let mut link_bodies = Vec::with_capacity(n);
    let mut all = vec![];
    for (i, b) in model.bodies.iter().enumerate() {
        let inr = &b.inertia;
        let tensor = inr.inertia_com + correction[i];
        let mp = MassProperties::with_inertia_matrix(vec3(&inr.com), r(inr.mass), to_mat3(&tensor));
        let h = bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&(base_pose * poses[i])))
                .additional_mass_properties(mp)
                .can_sleep(false)
                .build(),
        );
        link_bodies.push(h);
        all.push(h);
    }
    let mut joints = vec![];
    for j in &model.joints {
        let i = joints.len();
        let carrier = j.parent.map_or(base, |p| link_bodies[p]);
        let a = j.axis.into_inner();
        let rot = align_x(&a);
        let locked = match j.kind {
            JointKind::Revolute => JointAxesMask::LOCKED_REVOLUTE_AXES,
            JointKind::Prismatic => JointAxesMask::LOCKED_PRISMATIC_AXES,
        };
        let frame1 = to_pose(&j.origin) * Pose::from_rotation(rot);
        let frame_child = Pose::from_rotation(rot);
        let data = GenericJointBuilder::new(locked)
            .local_frame1(frame1)
            .local_frame2(frame_child)
            .contacts_enabled(false)
            .build();
        let mj = multibody_joints
            .insert(carrier, link_bodies[i], data, true)
            .ok_or_else(|| RapierError::Unsupported {
                robot: model.name.clone(),
                joint: j.name.clone(),
                message: "rapier refused the multibody joint".into(),
            })?;
        joints.push(JointHandles {
            name: j.name.clone(),
            link_body: link_bodies[i],
            carrier_body: carrier,
            joint: mj,
            axis: a,
            kind: j.kind,
            outside_rotor: j.rotor.is_some() && j.is_compliant(),
        });
    }
    let arm = RapierArm {
        robot: model.name.clone(),
        base,
        joints,
        bodies: all,
    };
    arm.configure(model, multibody_joints);
    Ok(arm)
}

/// Collision groups of an arm's colliders: they collide with everything except each other
/// (neighbouring links overlap at their joints).
pub fn arm_collision_groups() -> InteractionGroups {
    InteractionGroups::new(
        Group::GROUP_2,
        Group::ALL.difference(Group::GROUP_2),
        InteractionTestMode::And,
    )
}

impl RapierArm {
    /// Adds the model's URDF `<collision>` primitives (boxes, cylinders, capsules, spheres;
    /// meshes are not kept by flexarm) as massless colliders on the link bodies, in
    /// [`arm_collision_groups`]; returns their handles.
    pub fn insert_colliders(
        &self,
        model: &Model,
        colliders: &mut ColliderSet,
        bodies: &mut RigidBodySet,
    ) -> Vec<ColliderHandle> {
        use crate::model::Shape;
        let mut out = vec![];
        for (i, b) in model.bodies.iter().enumerate() {
            for c in &b.collisions {
                // rapier cylinders run along y; URDF cylinders and capsules along z.
                let (builder, fix) = match c.shape {
                    Shape::Box { size } => (
                        ColliderBuilder::cuboid(
                            r(size[0] / 2.0),
                            r(size[1] / 2.0),
                            r(size[2] / 2.0),
                        ),
                        false,
                    ),
                    Shape::Cylinder { radius, length } => {
                        (ColliderBuilder::cylinder(r(length / 2.0), r(radius)), true)
                    }
                    Shape::Capsule { radius, length } => (
                        ColliderBuilder::capsule_z(r(length / 2.0), r(radius)),
                        false,
                    ),
                    Shape::Sphere { radius } => (ColliderBuilder::ball(r(radius)), false),
                };
                let mut pose = to_pose(&c.origin);
                if fix {
                    pose *= Pose::from_rotation(Rotation::from_rotation_x(r(
                        std::f64::consts::FRAC_PI_2,
                    )));
                }
                let col = builder
                    .position(pose)
                    .density(0.0)
                    .collision_groups(arm_collision_groups())
                    .build();
                out.push(colliders.insert_with_parent(col, self.joints[i].link_body, bodies));
            }
        }
        out
    }

    /// Per-DoF settings: zero rapier's default damping, then the rigid joints' rotor armature
    /// (J on q: Spong's `reduced` coupling for that joint), damping and Coulomb friction from
    /// the model. Compliant joints' link DoFs get nothing: their motor damping, friction and
    /// spring act on the outside rotor ([`ArmDriver`]).
    fn configure(&self, model: &Model, mj: &mut MultibodyJointSet) {
        if let Some((mb, _)) = self.joints.first().and_then(|f| mj.get_mut(f.joint)) {
            mb.damping_mut().fill(0.0);
        }
        for (jh, j) in self.joints.iter().zip(&model.joints) {
            if jh.outside_rotor {
                continue;
            }
            let (mb, id) = mj.get_mut(jh.joint).expect("inserted");
            let dof = mb.link(id).expect("link").assembly_id();
            mb.armature_mut()[dof] = r(j.rotor_inertia());
            let mut damping = j.damping;
            if let Some(f) = &j.friction {
                if f.kind == FrictionKind::CoulombViscous {
                    damping += f.positive.viscous;
                    mb.frictions_mut()[dof] = r(f.positive.coulomb);
                }
            } else if j.coulomb_friction > 0.0 {
                mb.frictions_mut()[dof] = r(j.coulomb_friction);
            }
            mb.damping_mut()[dof] = r(damping);
        }
    }

    /// Coordinate and velocity of the single DoF of a multibody joint.
    fn dof(mj: &MultibodyJointSet, h: MultibodyJointHandle, kind: JointKind) -> (f64, f64) {
        let (mb, id) = mj.get(h).expect("inserted");
        let link = mb.link(id).expect("link");
        let c = link.joint().coords();
        let q = match kind {
            JointKind::Revolute => c[3],
            JointKind::Prismatic => c[0],
        };
        (f(q), f(mb.joint_velocity(link)[0]))
    }

    /// Link coordinate and velocity (q, q̇) of joint `j`, rad and rad/s (m, m/s if
    /// prismatic).
    pub fn link_state(&self, mj: &MultibodyJointSet, j: usize) -> (f64, f64) {
        let jh = &self.joints[j];
        Self::dof(mj, jh.joint, jh.kind)
    }

    /// Applies a generalized force `f` (N·m or N) on the DoF between `parent` and `child` about
    /// or along `world_axis` (the joint's unit axis in the world: the child's rotation times
    /// the unit joint-frame axis), as equal and opposite moments or forces.
    fn add_dof_force(
        bodies: &mut RigidBodySet,
        base: RigidBodyHandle,
        parent: RigidBodyHandle,
        child: RigidBodyHandle,
        world_axis: Vector,
        kind: JointKind,
        f: f64,
    ) {
        let v = world_axis * r(f);
        match kind {
            JointKind::Revolute => {
                bodies[child].add_torque(v, true);
                if parent != base {
                    bodies[parent].add_torque(-v, true);
                }
            }
            JointKind::Prismatic => {
                // Equal and opposite forces through the same point (the child's frame origin,
                // on the joint line), so they add no moment to the rest of the chain.
                let at = bodies[child].translation();
                bodies[child].add_force_at_point(v, at, true);
                if parent != base {
                    bodies[parent].add_force_at_point(-v, at, true);
                }
            }
        }
    }
}

/// Per-joint LuGre state of the rapier backend and the linearized row of the coming step.
#[derive(Debug, Clone)]
pub(crate) struct LugreJoint {
    /// Joint index (model order).
    pub(crate) joint: usize,
    pub(crate) law: FrictionLaw,
    pub(crate) state: FrictionState,
    /// The θ DoF's own damping (the joint's), N·m·s/rad; the row's slope is added to it.
    pub(crate) base_damping: f64,
    /// Row of the coming step: friction a + b v⁺ (N·m; b ≥ 0, N·m·s/rad, implicit).
    pub(crate) a: f64,
    pub(crate) b: f64,
    /// θ̇ at the start of the step, rad/s.
    pub(crate) v0: f64,
    /// Motor torque on θ during the step, N·m.
    pub(crate) tau_motor: f64,
    /// Friction-free velocity increment of the last step, rad/s (v_free − v0).
    pub(crate) incr: f64,
    /// Velocity change per unit constant torque on θ over the last step, rad/s per N·m
    /// (w = h (M⁻¹)_θθ of rapier's augmented mass without the row; NaN before the first step).
    pub(crate) w: f64,
    /// Friction torque applied in the last step, N·m.
    pub(crate) last_torque: f64,
}

impl LugreJoint {
    pub(crate) fn new(joint: usize, law: FrictionLaw, base_damping: f64) -> LugreJoint {
        LugreJoint {
            joint,
            law,
            state: FrictionState::default(),
            base_damping,
            a: 0.0,
            b: 0.0,
            v0: 0.0,
            tau_motor: 0.0,
            incr: 0.0,
            w: f64::NAN,
            last_torque: 0.0,
        }
    }

    /// Sets the row (a, b) of the coming step from θ̇ = `v0` and the motor torque `tau_motor`
    /// (module docs): F linearized about the predicted end velocity
    /// v* = v_free − w τ_prev, with the friction-free end velocity predicted from the last step,
    /// v_free = v0 + incr + w (τ_m − τ_m,prev), and the last step's friction τ_prev:
    /// b = max(F'(v*), 0), a = F(v*) − b v*. (A cheap prediction: [`Self::finish`] solves the
    /// step exactly afterwards and corrects the rare step where it was off.)
    pub(crate) fn plan(&mut self, v0: f64, tau_motor: f64, dt: f64) {
        let v_star = if self.w.is_finite() && self.w > 0.0 {
            let v_free = v0 + self.incr + self.w * (tau_motor - self.tau_motor);
            v_free - self.w * self.last_torque
        } else {
            v0
        };
        let (f, df, _) = self.law.lugre_force(&self.state, v_star, dt);
        self.b = if df.is_finite() { df.max(0.0) } else { 0.0 };
        self.a = f - self.b * v_star;
        self.v0 = v0;
        self.tau_motor = tau_motor;
    }

    /// After the step: θ̇ = `v1` reached, `m` = (A⁻¹)_θθ of rapier's augmented mass A for the
    /// step (which holds the row's h b on its diagonal; `None` if unavailable). Solves the
    /// native implicit LuGre step exactly against the step's friction-free end velocity
    /// v_free = v1 + w (a + b v1) and compliance w = h (A₀⁻¹)_θθ (Sherman–Morrison:
    /// (A₀⁻¹)_θθ = m / (1 − h b m), h the substep), advances the bristle state and the start/end stiction phase
    /// as the native law does, and returns the end velocity of that solution, v_end (the
    /// caller moves the multibody onto it; equal to `v1` up to the prediction error).
    /// With substeps of length `h_sub` < `h` the damping enters A per substep and the
    /// compliance of the whole step is w ≈ h (A₀⁻¹)_θθ.
    pub(crate) fn finish(&mut self, v1: f64, m: Option<f64>, h: f64, h_sub: f64) -> f64 {
        let applied = self.a + self.b * v1;
        let w = m
            .filter(|m| m.is_finite() && *m > 0.0)
            .map(|m| h * m / (1.0 - h_sub * self.b * m))
            .filter(|w| w.is_finite() && *w > 0.0);
        let st = self.state;
        match w {
            Some(w) => {
                let v_free = v1 + w * applied;
                let k = StepCoupling {
                    v_free,
                    v_mean_free: v_free,
                    w,
                    c: 1.0,
                    h,
                };
                let res = self.law.implicit_step_refine(&st, &k, applied);
                self.w = w;
                self.incr = v_free - self.v0;
                self.last_torque = res.tau;
                self.state = res.state;
                v_free - w * res.tau
            }
            None => {
                self.last_torque = applied;
                self.state.z = self.law.bristle_update(st.z, v1, h, st.decelerating);
                let (decel, peak) = self.law.motion_phase(&st, v1.abs());
                self.state.decelerating = decel;
                self.state.peak_speed = peak;
                v1
            }
        }
    }
}
