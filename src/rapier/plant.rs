//! Driving a flexarm arm inside rapier: [`ArmDriver`] (for embedding in an existing rapier
//! app: call `pre_step` before and `post_step` after each pipeline step) and [`RapierPlant`]
//! (a world of its own behind the [`Plant`] trait).

use super::{
    LugreJoint, RapierArm, RapierError, Real, SPRING_SPLIT, engine, engine::prelude::*, r, to_f64,
};
use crate::control::{Measurement, Plant, Unstable};
use crate::friction::{FrictionKind, FrictionLaw};
use crate::model::Model;
use ::nalgebra::Isometry3;

/// Velocity defect (relative to 1 + |θ̇|, rad/s) between rapier's end velocity and the exact
/// implicit LuGre step above which [`ArmDriver::post_step`] moves the multibody onto the exact
/// solution; below it the defect is left (a position error < 1e-7 Δt per step).
const CORRECTION_TOLERANCE: f64 = 1e-7;

/// Coulomb + viscous joint realized by rapier's dry-friction row and damping, for reporting its
/// torque.
#[derive(Debug, Clone, Copy)]
struct CoulombJoint {
    joint: usize,
    coulomb: f64,
    viscous: f64,
    v0: f64,
}

/// The per-step work of a flexarm arm in rapier: motor torques (held), the explicit part of
/// the split spring, the LuGre rows and their bristle states. Forces the host app put on the
/// arm's bodies are kept: [`ArmDriver::pre_step`] adds the arm's forces on top of them and
/// [`ArmDriver::post_step`] puts back exactly what the host had.
#[derive(Debug, Clone)]
pub struct ArmDriver {
    /// The arm's handles.
    pub arm: RapierArm,
    model: Model,
    tau: Vec<f64>,
    lugre: Vec<LugreJoint>,
    coulomb: Vec<CoulombJoint>,
    /// Per joint: index into `lugre`, if it has a LuGre row.
    lugre_of: Vec<Option<usize>>,
    /// Per joint: the spring stiffness k of a compliant joint, N·m/rad.
    stiffness: Vec<Option<f64>>,
    /// Host force and torque of each arm body when `pre_step` ran.
    host: Vec<(Vector, AngVector)>,
    /// Friction torque of each joint in the last step, N·m.
    friction: Vec<f64>,
    /// Scratch for the augmented-mass solves (no allocation per step).
    scratch: engine::math::DVector,
    /// Dimension of rapier's augmented-mass factorization when `scratch` was sized.
    lu_dim: Option<usize>,
}

impl ArmDriver {
    /// Inserts `model` at `base_pose` into the given sets (untouched on error) and returns its
    /// driver.
    pub fn insert(
        model: &Model,
        base_pose: &Isometry3<f64>,
        bodies: &mut RigidBodySet,
        multibody_joints: &mut MultibodyJointSet,
    ) -> Result<ArmDriver, RapierError> {
        let arm = super::insert(model, base_pose, bodies, multibody_joints)?;
        let mut lugre = vec![];
        let mut coulomb = vec![];
        let mut lugre_of = vec![None; model.n_links()];
        for (i, j) in model.joints.iter().enumerate() {
            match j.friction {
                Some(f) if f.kind == FrictionKind::Lugre => {
                    lugre_of[i] = Some(lugre.len());
                    lugre.push(LugreJoint::new(i, FrictionLaw::new(f), j.damping));
                }
                Some(f) if f.kind == FrictionKind::CoulombViscous => coulomb.push(CoulombJoint {
                    joint: i,
                    coulomb: f.positive.coulomb,
                    viscous: f.positive.viscous,
                    v0: 0.0,
                }),
                None if j.coulomb_friction > 0.0 => coulomb.push(CoulombJoint {
                    joint: i,
                    coulomb: j.coulomb_friction,
                    viscous: 0.0,
                    v0: 0.0,
                }),
                _ => {}
            }
        }
        let stiffness = model
            .joints
            .iter()
            .map(|j| {
                j.compliance
                    .filter(|_| j.rotor.is_some())
                    .map(|c| c.stiffness)
            })
            .collect();
        let nb = arm.bodies.len();
        Ok(ArmDriver {
            arm,
            model: model.clone(),
            tau: vec![0.0; model.n_links()],
            lugre,
            coulomb,
            lugre_of,
            stiffness,
            host: vec![(Vector::ZERO, AngVector::ZERO); nb],
            friction: vec![0.0; model.n_links()],
            scratch: engine::math::DVector::zeros(0),
            lu_dim: None,
        })
    }

    /// Sets the motor torques (N·m, link side), held until changed.
    pub fn set_torques(&mut self, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
    }

    /// Motor torques being applied.
    pub fn torques(&self) -> &[f64] {
        &self.tau
    }

    /// Puts the arm in the state `m` (per joint: link and motor positions, rad, and
    /// velocities, rad/s; `q_motor`/`v_motor` are ignored for rigid joints), with relaxed
    /// bristles. Call before stepping or between steps.
    pub fn set_state(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &mut MultibodyJointSet,
        m: &Measurement,
    ) {
        let Some(first) = self.arm.joints.first() else {
            return;
        };
        {
            let (mb, _) = mj.get_mut(first.motor_joint).expect("inserted");
            // Collapses the fixed root so that the DoF indices are final.
            mb.forward_kinematics(bodies, false);
        }
        let ndofs = mj.get(first.motor_joint).expect("inserted").0.ndofs();
        let mut disp = vec![0.0 as Real; ndofs];
        let mut vel = vec![0.0 as Real; ndofs];
        for (j, jh) in self.arm.joints.iter().enumerate() {
            let (th0, _) = RapierArm::dof(mj, jh.motor_joint, jh.kind);
            let (th, thd) = match jh.spring_joint {
                Some(_) => (m.q_motor[j], m.v_motor[j]),
                None => (m.q_link[j], m.v_link[j]),
            };
            let id = Self::dof_index(mj, jh.motor_joint);
            disp[id] = r(th - th0);
            vel[id] = r(thd);
            if let Some(sj) = jh.spring_joint {
                let (d0, _) = RapierArm::dof(mj, sj, jh.kind);
                let id = Self::dof_index(mj, sj);
                disp[id] = r(m.q_link[j] - th - d0);
                vel[id] = r(m.v_link[j] - thd);
            }
        }
        let (mb, _) = mj.get_mut(first.motor_joint).expect("inserted");
        mb.apply_displacements(&disp);
        let n = mb.ndofs();
        mb.generalized_velocity_mut().copy_from_slice(&vel[..n]);
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
        for lg in &mut self.lugre {
            let d = lg.base_damping;
            *lg = LugreJoint::new(lg.joint, lg.law.clone(), d);
        }
    }

    /// Index of a multibody joint's single DoF in its multibody's generalized vectors.
    fn dof_index(mj: &MultibodyJointSet, h: MultibodyJointHandle) -> usize {
        let (mb, id) = mj.get(h).expect("inserted");
        mb.link(id).expect("link").assembly_id()
    }

    /// Call before each rapier step with the pipeline's integration parameters (step Δt and
    /// substeps `num_solver_iterations`): adds the motor torques, the explicit spring part and
    /// the LuGre rows' constant parts to the bodies' forces (on top of the host's) and sets the
    /// rows' slopes as implicit per-DoF damping.
    pub fn pre_step(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &mut MultibodyJointSet,
        params: &IntegrationParameters,
    ) {
        let dt = to_f64(params.dt);
        let h_sub = dt / params.num_solver_iterations.max(1) as f64;
        for (h, b) in self.host.iter_mut().zip(&self.arm.bodies) {
            let rb = &bodies[*b];
            *h = (rb.user_force(), rb.user_torque());
        }
        for cj in &mut self.coulomb {
            cj.v0 = self.arm.joint_state(mj, cj.joint).3;
        }
        for (i, jh) in self.arm.joints.iter().enumerate() {
            let motor_child = jh.rotor_body.unwrap_or(jh.link_body);
            let mut generalized = self.tau[i];
            if let Some(l) = self.lugre_of[i] {
                let lg = &mut self.lugre[l];
                let (v0, dof) = {
                    let (mb, id) = mj.get(jh.motor_joint).expect("inserted");
                    let link = mb.link(id).expect("link");
                    (to_f64(mb.joint_velocity(link)[0]), link.assembly_id())
                };
                lg.plan(v0, self.tau[i], dt);
                generalized -= lg.a;
                let (mb, _) = mj.get_mut(jh.motor_joint).expect("inserted");
                mb.damping_mut()[dof] = r(lg.base_damping + lg.b);
            }
            RapierArm::add_dof_force(
                bodies,
                self.arm.base,
                jh.carrier_body,
                motor_child,
                &jh.axis,
                jh.kind,
                generalized,
            );
            if let (Some(sj), Some(k), Some(rot)) =
                (jh.spring_joint, self.stiffness[i], jh.rotor_body)
            {
                let (d, dd) = RapierArm::dof(mj, sj, jh.kind);
                // (Balances the implicit part's −α k h v⁺ of each substep h.)
                let f = -(1.0 - SPRING_SPLIT) * k * d + SPRING_SPLIT * k * h_sub * dd;
                RapierArm::add_dof_force(
                    bodies,
                    self.arm.base,
                    rot,
                    jh.link_body,
                    &jh.axis,
                    jh.kind,
                    f,
                );
            }
        }
    }

    /// Call after each rapier step (same integration parameters): puts the host's forces back
    /// on the arm's bodies, solves the LuGre steps exactly (moving the multibody onto that
    /// solution where the row's prediction was off), advances the bristle states and records
    /// the friction torques.
    pub fn post_step(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &mut MultibodyJointSet,
        params: &IntegrationParameters,
    ) {
        let dt = to_f64(params.dt);
        let h_sub = dt / params.num_solver_iterations.max(1) as f64;
        for (h, b) in self.host.iter().zip(&self.arm.bodies) {
            let rb = &mut bodies[*b];
            rb.reset_forces(false);
            rb.reset_torques(false);
            rb.add_force(h.0, false);
            rb.add_torque(h.1, false);
        }
        let Some(first) = self.arm.joints.first() else {
            return;
        };
        let (mb, _) = mj.get(first.motor_joint).expect("inserted");
        // The factorization is in rapier's kinematic-reduced DoF order, which is the plain
        // order when no DoF is kinematic (always so for a flexarm arm): only then is it used.
        // (Checked when the DoF count changes: `l()` unpacks, i.e. allocates.)
        if self.scratch.len() != mb.ndofs() || self.lu_dim.is_none() {
            self.scratch = engine::math::DVector::zeros(mb.ndofs());
            self.lu_dim = Some(mb.inv_augmented_mass().l().nrows());
        }
        let usable = self.lu_dim == Some(mb.ndofs());
        // Each LuGre joint in turn (Gauss–Seidel over joints): the exact native step against
        // this step's coupling; where the end velocity differs from rapier's (the row was
        // linearized about a predicted velocity), the difference is applied as the impulse on θ
        // that makes it, through the multibody's response column A⁻¹ e_θ (velocities, and
        // coordinates by h Δv as rapier's semi-implicit Euler would have moved them).
        let mut moved = false;
        for lg in &mut self.lugre {
            let jh = &self.arm.joints[lg.joint];
            let (mb, id) = mj.get_mut(jh.motor_joint).expect("inserted");
            let dof = mb.link(id).expect("link").assembly_id();
            let v1 = to_f64(mb.generalized_velocity()[dof]);
            let m = if usable {
                self.scratch.fill(0.0);
                self.scratch[dof] = 1.0;
                mb.inv_augmented_mass()
                    .solve_mut(&mut self.scratch)
                    .then(|| to_f64(self.scratch[dof]))
            } else {
                None
            };
            let v_end = lg.finish(v1, m, dt, h_sub);
            self.friction[lg.joint] = lg.last_torque;
            let dv = v_end - v1;
            if let Some(m) = m
                && dv.abs() > CORRECTION_TOLERANCE * (1.0 + v1.abs())
            {
                let s = r(dv / m);
                self.scratch.scale_mut(s);
                mb.generalized_velocity_mut().axpy(1.0, &self.scratch, 1.0);
                self.scratch.scale_mut(r(dt));
                mb.apply_displacements(self.scratch.as_slice());
                moved = true;
            }
        }
        if moved {
            let (mb, _) = mj.get_mut(first.motor_joint).expect("inserted");
            mb.forward_kinematics(bodies, false);
            mb.update_rigid_bodies(bodies, true);
        }
        let (mb, _) = mj.get(first.motor_joint).expect("inserted");
        let lu = mb.inv_augmented_mass();
        for cj in &self.coulomb {
            let jh = &self.arm.joints[cj.joint];
            let (mb, id) = mj.get(jh.motor_joint).expect("inserted");
            let link = mb.link(id).expect("link");
            let dof = link.assembly_id();
            let v1 = to_f64(mb.joint_velocity(link)[0]);
            // The dry-friction row's impulse, from the velocity it took away from the
            // row-free end velocity v0 + h a (a: rapier's generalized acceleration of the
            // step, damping implicit): λ = (v0 + h a − v1) / (A⁻¹)_jj, clamped to the row's
            // bound (exact with one substep when it is the only row acting on the multibody;
            // with substeps the last substep's acceleration stands for the step's).
            let acc = to_f64(mb.generalized_acceleration()[dof]);
            let m = if usable {
                self.scratch.fill(0.0);
                self.scratch[dof] = 1.0;
                lu.solve_mut(&mut self.scratch)
                    .then(|| to_f64(self.scratch[dof]))
            } else {
                None
            };
            let dry = match m {
                Some(m) if m > 0.0 => {
                    ((cj.v0 + dt * acc - v1) / (dt * m)).clamp(-cj.coulomb, cj.coulomb)
                }
                _ => cj.coulomb * v1.signum() * (v1 != 0.0) as u8 as f64,
            };
            self.friction[cj.joint] = dry + cj.viscous * v1;
        }
    }

    /// Joint friction torques (N·m) of the last step: the LuGre rows' a + b θ̇⁺ and, for
    /// Coulomb + viscous joints, the dry-friction row's impulse / Δt + c_m θ̇⁺.
    pub fn friction_torques(&self) -> &[f64] {
        &self.friction
    }

    /// Link and motor positions and velocities of every joint.
    pub fn measurement(&self, mj: &MultibodyJointSet, t: f64) -> Measurement {
        let mut m = Measurement {
            t,
            ..Default::default()
        };
        for j in 0..self.model.n_links() {
            let (q, th, qd, thd) = self.arm.joint_state(mj, j);
            m.q_link.push(q);
            m.q_motor.push(th);
            m.v_link.push(qd);
            m.v_motor.push(thd);
        }
        m
    }

    /// The first joint whose state is not finite or beyond
    /// [`crate::dynamics::integrate::DIVERGENCE_LIMIT`], if any (allocation-free).
    pub fn diverged(&self, mj: &MultibodyJointSet) -> Option<usize> {
        let bad = |x: f64| !x.is_finite() || x.abs() > crate::dynamics::integrate::DIVERGENCE_LIMIT;
        (0..self.arm.joints.len()).find(|&j| {
            let (q, th, qd, thd) = self.arm.joint_state(mj, j);
            bad(q) || bad(th) || bad(qd) || bad(thd)
        })
    }
}

/// A rapier physics world with one flexarm arm; steps at a fixed Δt.
pub struct RapierPlant {
    /// The rapier world (bodies, joints, colliders, pipeline), open for embedding extra
    /// objects.
    pub world: PhysicsWorld,
    /// The arm and its per-step driver.
    pub driver: ArmDriver,
    dt: f64,
    t: f64,
}

impl std::fmt::Debug for RapierPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierPlant")
            .field("robot", &self.driver.arm.robot)
            .field("dt", &self.dt)
            .field("t", &self.t)
            .finish()
    }
}

impl RapierPlant {
    /// A new world (gravity from the model) with the arm at the origin, stepping at `dt` s.
    pub fn new(model: &Model, dt: f64) -> Result<RapierPlant, RapierError> {
        let mut world = PhysicsWorld::new();
        let g = model.gravity;
        world.gravity = Vector::new(r(g.x), r(g.y), r(g.z));
        world.integration_parameters.dt = r(dt);
        world.integration_parameters.num_solver_iterations = 1;
        let driver = ArmDriver::insert(
            model,
            &Isometry3::identity(),
            &mut world.bodies,
            &mut world.multibody_joints,
        )?;
        Ok(RapierPlant {
            world,
            driver,
            dt,
            t: 0.0,
        })
    }

    /// Puts the arm in the state `m` (see [`ArmDriver::set_state`]); the time is unchanged.
    pub fn set_state(&mut self, m: &Measurement) {
        self.driver
            .set_state(&mut self.world.bodies, &mut self.world.multibody_joints, m);
    }

    fn step_once(&mut self) {
        self.driver.pre_step(
            &mut self.world.bodies,
            &mut self.world.multibody_joints,
            &self.world.integration_parameters,
        );
        self.world.step();
        self.driver.post_step(
            &mut self.world.bodies,
            &mut self.world.multibody_joints,
            &self.world.integration_parameters,
        );
        self.t += self.dt;
    }
}

impl Plant for RapierPlant {
    fn joint_names(&self) -> Vec<String> {
        self.driver
            .arm
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect()
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn measure(&mut self) -> Measurement {
        self.truth()
    }
    fn truth(&self) -> Measurement {
        self.driver
            .measurement(&self.world.multibody_joints, self.t)
    }
    fn apply(&mut self, tau: &[f64]) {
        self.driver.set_torques(tau);
    }
    fn applied(&self) -> Vec<f64> {
        self.driver.torques().to_vec()
    }
    fn friction_torques(&self) -> Vec<f64> {
        self.driver.friction_torques().to_vec()
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.dt).round().max(1.0) as usize;
        for _ in 0..steps {
            let t0 = self.t;
            self.step_once();
            if let Some(j) = self.driver.diverged(&self.world.multibody_joints) {
                return Err(Unstable {
                    t: t0,
                    joint: self.driver.arm.joints[j].name.clone(),
                    what: "rapier state diverged".into(),
                });
            }
        }
        Ok(())
    }
}
