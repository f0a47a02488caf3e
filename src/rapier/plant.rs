//! Driving a flexarm arm inside rapier: [`ArmDriver`] (for embedding in an existing rapier
//! app: call `pre_step` before and `post_step` after each pipeline step) and [`RapierPlant`]
//! (a world of its own behind the [`Plant`] trait).

use super::{
    LugreJoint, RapierArm, RapierError, SPRING_SPLIT, engine::prelude::*, r, set_lugre_motor,
};
use crate::control::{Measurement, Plant, Unstable};
use crate::friction::{FrictionKind, FrictionLaw, FrictionState};
use crate::model::Model;
use ::nalgebra::Isometry3;

/// The per-step work of a flexarm arm in rapier: motor torques (held), the explicit part of
/// the split spring, the LuGre friction rows and their bristle states.
#[derive(Debug, Clone)]
pub struct ArmDriver {
    /// The arm's handles.
    pub arm: RapierArm,
    model: Model,
    tau: Vec<f64>,
    lugre: Vec<LugreJoint>,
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
        let lugre = model
            .joints
            .iter()
            .enumerate()
            .filter_map(|(i, j)| {
                j.friction
                    .filter(|f| f.kind == FrictionKind::Lugre)
                    .map(|f| LugreJoint {
                        joint: i,
                        law: FrictionLaw::new(f),
                        state: FrictionState::default(),
                        last_torque: 0.0,
                    })
            })
            .collect();
        Ok(ArmDriver {
            arm,
            model: model.clone(),
            tau: vec![0.0; model.n_links()],
            lugre,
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

    /// Call before each rapier step of length `dt` (s): applies the motor torques, the
    /// explicit spring part and sets the LuGre rows.
    pub fn pre_step(&self, bodies: &mut RigidBodySet, mj: &mut MultibodyJointSet, dt: f64) {
        for b in &self.arm.bodies {
            bodies[*b].reset_torques(false);
            bodies[*b].reset_forces(false);
        }
        for (i, jh) in self.arm.joints.iter().enumerate() {
            let motor_child = jh.rotor_body.unwrap_or(jh.link_body);
            RapierArm::add_dof_force(
                bodies,
                self.arm.base,
                jh.carrier_body,
                motor_child,
                &jh.axis,
                jh.kind,
                self.tau[i],
            );
            if let (Some(sj), Some(c), Some(rot)) = (
                jh.spring_joint,
                self.model.joints[i].compliance,
                jh.rotor_body,
            ) {
                let (d, dd) = RapierArm::dof(mj, sj, jh.kind);
                let k = c.stiffness;
                let f = -(1.0 - SPRING_SPLIT) * k * d + SPRING_SPLIT * k * dt * dd;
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
        for lg in &self.lugre {
            let jh = &self.arm.joints[lg.joint];
            let (_, _, _, v) = self.arm.joint_state(mj, lg.joint);
            set_lugre_motor(mj, jh, lg, v, dt);
        }
    }

    /// Call after each rapier step: advances the LuGre bristle states.
    pub fn post_step(&mut self, mj: &MultibodyJointSet, dt: f64) {
        for lg in &mut self.lugre {
            let (_, _, _, v) = self.arm.joint_state(mj, lg.joint);
            lg.state.z = lg
                .law
                .bristle_update(lg.state.z, v, dt, lg.state.decelerating);
            let (decel, peak) = lg.law.motion_phase(&lg.state, v.abs());
            lg.state.decelerating = decel;
            lg.state.peak_speed = peak;
            lg.last_torque = lg.law.torque(v, &lg.state);
        }
    }

    /// Joint friction torques (N·m) of the last step.
    pub fn friction_torques(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.model.n_links()];
        for lg in &self.lugre {
            out[lg.joint] = lg.last_torque;
        }
        out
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

    fn step_once(&mut self) {
        self.driver.pre_step(
            &mut self.world.bodies,
            &mut self.world.multibody_joints,
            self.dt,
        );
        self.world.step();
        self.driver.post_step(&self.world.multibody_joints, self.dt);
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
        self.driver.friction_torques()
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.dt).round().max(1.0) as usize;
        for _ in 0..steps {
            let t0 = self.t;
            self.step_once();
            let m = self.truth();
            for (j, name) in self.joint_names().iter().enumerate() {
                let bad = |x: f64| {
                    !x.is_finite() || x.abs() > crate::dynamics::integrate::DIVERGENCE_LIMIT
                };
                if bad(m.q_link[j]) || bad(m.v_link[j]) || bad(m.q_motor[j]) || bad(m.v_motor[j]) {
                    return Err(Unstable {
                        t: t0,
                        joint: name.clone(),
                        what: "rapier state diverged".into(),
                    });
                }
            }
        }
        Ok(())
    }
}
