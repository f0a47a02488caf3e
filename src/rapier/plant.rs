//! [`RapierPlant`]: a rapier world holding a flexarm arm, behind the [`Plant`] trait.

use super::{
    LugreJoint, RapierArm, RapierError, SPRING_SPLIT, engine::prelude::*, r, set_lugre_motor,
};
use crate::control::{Measurement, Plant, Unstable};
use crate::friction::{FrictionKind, FrictionLaw, FrictionState};
use crate::model::Model;
use ::nalgebra::Isometry3;

/// A rapier physics world with one flexarm arm; steps at a fixed Δt.
pub struct RapierPlant {
    /// The rapier world (bodies, joints, colliders, pipeline), open for embedding extra
    /// objects.
    pub world: PhysicsWorld,
    /// The arm's handles.
    pub arm: RapierArm,
    model: Model,
    dt: f64,
    t: f64,
    tau: Vec<f64>,
    lugre: Vec<LugreJoint>,
}

impl std::fmt::Debug for RapierPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierPlant")
            .field("robot", &self.arm.robot)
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
        let arm = super::insert(
            model,
            &Isometry3::identity(),
            &mut world.bodies,
            &mut world.multibody_joints,
        )?;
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
        Ok(RapierPlant {
            world,
            arm,
            model: model.clone(),
            dt,
            t: 0.0,
            tau: vec![0.0; model.n_links()],
            lugre,
        })
    }

    fn step_once(&mut self) {
        let h = self.dt;
        for b in &self.arm.bodies {
            self.world.bodies[*b].reset_torques(false);
            self.world.bodies[*b].reset_forces(false);
        }
        for (i, jh) in self.arm.joints.iter().enumerate() {
            let (motor_parent, motor_child) = match jh.rotor_body {
                Some(rot) => (jh.carrier_body, rot),
                None => (jh.carrier_body, jh.link_body),
            };
            RapierArm::add_dof_force(
                &mut self.world.bodies,
                self.arm.base,
                motor_parent,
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
                let (d, dd) = RapierArm::dof(&self.world.multibody_joints, sj, jh.kind);
                let k = c.stiffness;
                let f = -(1.0 - SPRING_SPLIT) * k * d + SPRING_SPLIT * k * h * dd;
                RapierArm::add_dof_force(
                    &mut self.world.bodies,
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
            let (_, _, _, v) = self.arm.joint_state(&self.world.multibody_joints, lg.joint);
            set_lugre_motor(&mut self.world.multibody_joints, jh, lg, v, h);
        }
        self.world.step();
        for lg in &mut self.lugre {
            let (_, _, _, v) = self.arm.joint_state(&self.world.multibody_joints, lg.joint);
            let z = lg
                .law
                .bristle_update(lg.state.z, v, h, lg.state.decelerating);
            lg.state.z = z;
            lg.last_torque = lg.law.torque(v, &lg.state);
        }
        self.t += h;
    }
}

impl Plant for RapierPlant {
    fn joint_names(&self) -> Vec<String> {
        self.model.joints.iter().map(|j| j.name.clone()).collect()
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn measure(&mut self) -> Measurement {
        self.truth()
    }
    fn truth(&self) -> Measurement {
        let n = self.model.n_links();
        let mut m = Measurement {
            t: self.t,
            ..Default::default()
        };
        for j in 0..n {
            let (q, th, qd, thd) = self.arm.joint_state(&self.world.multibody_joints, j);
            m.q_link.push(q);
            m.q_motor.push(th);
            m.v_link.push(qd);
            m.v_motor.push(thd);
        }
        m
    }
    fn apply(&mut self, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
    }
    fn applied(&self) -> Vec<f64> {
        self.tau.clone()
    }
    fn friction_torques(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.model.n_links()];
        for lg in &self.lugre {
            out[lg.joint] = lg.last_torque;
        }
        out
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.dt).round().max(1.0) as usize;
        for _ in 0..steps {
            let t0 = self.t;
            self.step_once();
            let m = self.truth();
            for (j, name) in self.model.joints.iter().map(|j| &j.name).enumerate() {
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
