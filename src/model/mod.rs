//! The immutable robot description: a fixed-base kinematic tree of rigid bodies joined by
//! one-degree-of-freedom joints, some of them compliant (rotor + torsional spring + link,
//! thesis ch.2 eq.11–12, ch.3 eq.29–30), with rotor inertias, gear ratios and joint friction.
//!
//! A [`Model`] is built once (usually from URDF, see [`urdf`]) and never mutated by a
//! simulation; the mutable part lives in [`crate::dynamics::State`] and the scratch space in
//! [`crate::dynamics::Data`], as MuJoCo separates `mjModel` from `mjData`.

pub mod flexible;
pub mod input;
pub mod urdf;

use crate::friction::FrictionSpec;
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// Kind of a movable joint (fixed joints are merged into their parent body at load time).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about `axis`; coordinate in rad.
    Revolute,
    /// Translation along `axis`; coordinate in m.
    Prismatic,
}

/// Position/velocity/effort limits of a joint (URDF `<limit>`); SI units of the joint's
/// coordinate (rad or m, rad/s or m/s, N·m or N).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Limits {
    /// Lower position limit; `-inf` for continuous joints.
    pub lower: f64,
    /// Upper position limit; `+inf` for continuous joints.
    pub upper: f64,
    /// Maximum effort (N·m or N); `inf` when unspecified.
    pub effort: f64,
    /// Maximum speed (rad/s or m/s); `inf` when unspecified.
    pub velocity: f64,
}

/// Elastic transmission of a compliant joint (`<flexarm:compliance>`): the motor coordinate
/// θ and the link coordinate q are joined by the torque k (θ − q) + d (θ̇ − q̇)
/// (thesis ch.2 eq.11–12, ch.3 eq.29–30, the K (q_L − q_m) term).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Compliance {
    /// Torsional stiffness k, N·m/rad (link side).
    pub stiffness: f64,
    /// Damping of the spring d, N·m·s/rad (link side).
    pub damping: f64,
}

/// The motor rotor of a joint (`<flexarm:rotor>`), mounted on the joint's parent body (which
/// carries the stator) and spinning about the joint axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Rotor {
    /// Reflected (link-side) rotor inertia J = J_r N², kg·m² (thesis ch.2 eq.11–12, ch.3 eq.29–30).
    pub inertia: f64,
    /// Gear ratio N (rotor turns per link-side turn), ≥ 1 for a reducer, 1 for direct drive.
    pub gear_ratio: f64,
}

impl Rotor {
    /// Motor-side rotor inertia J_r = J / N², kg·m².
    pub fn rotor_side_inertia(&self) -> f64 {
        self.inertia / (self.gear_ratio * self.gear_ratio)
    }
}

/// One movable joint; joint `i` moves body `i`.
#[derive(Debug, Clone)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute (also URDF `continuous`) or prismatic.
    pub kind: JointKind,
    /// True for a URDF `continuous` joint (no position limits).
    pub continuous: bool,
    /// Index of the parent body, `None` for the fixed base.
    pub parent: Option<usize>,
    /// Pose of the joint frame in the parent body frame at q = 0 (URDF `<origin>` composed with
    /// any fixed joints merged in between).
    pub origin: Isometry3<f64>,
    /// Unit joint axis in the joint frame (URDF `<axis>`).
    pub axis: Unit<Vector3<f64>>,
    /// Limits; `None` when the URDF gives none.
    pub limits: Option<Limits>,
    /// Viscous damping of the joint (URDF `<dynamics damping>`), N·m·s/rad, acting on the
    /// link velocity of a rigid joint and on the motor velocity of a compliant one.
    pub damping: f64,
    /// Coulomb friction of the joint (URDF `<dynamics friction>`), N·m; used when no
    /// `<flexarm:friction>` is given.
    pub coulomb_friction: f64,
    /// Elasticity; `None` for a rigid joint.
    pub compliance: Option<Compliance>,
    /// Rotor; `None` when the URDF gives no `<flexarm:rotor>`.
    pub rotor: Option<Rotor>,
    /// Motor-side joint friction (`<flexarm:friction>`).
    pub friction: Option<FrictionSpec>,
    /// Gear ratio from a URDF `<transmission>` naming this joint, if any.
    pub transmission_reduction: Option<f64>,
}

impl Joint {
    /// True when the joint has a spring between motor and link.
    pub fn is_compliant(&self) -> bool {
        self.compliance.is_some()
    }
    /// Link-side rotor inertia J (0 without a rotor), kg·m².
    pub fn rotor_inertia(&self) -> f64 {
        self.rotor.map_or(0.0, |r| r.inertia)
    }
}

/// Rigid-body inertia expressed in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, body axes, kg·m².
    pub inertia_com: Matrix3<f64>,
}

impl Inertia {
    /// Zero inertia.
    pub fn zero() -> Self {
        Inertia {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia_com: Matrix3::zeros(),
        }
    }

    /// Rotational inertia about the frame origin (parallel-axis theorem), kg·m².
    pub fn inertia_origin(&self) -> Matrix3<f64> {
        let c = self.com;
        self.inertia_com + self.mass * (Matrix3::identity() * c.dot(&c) - c * c.transpose())
    }

    /// This inertia expressed in another frame, where `pose` is the pose of this body frame in
    /// the other frame.
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Inertia {
        let r = pose.rotation.to_rotation_matrix();
        Inertia {
            mass: self.mass,
            com: pose.transform_point(&Point3::from(self.com)).coords,
            inertia_com: r.matrix() * self.inertia_com * r.matrix().transpose(),
        }
    }

    /// Sum of two inertias given in the same frame.
    pub fn combined(&self, other: &Inertia) -> Inertia {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            return Inertia {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia_com: self.inertia_com + other.inertia_com,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / m;
        let shift = |i: &Inertia| {
            let d = i.com - com;
            i.inertia_com + i.mass * (Matrix3::identity() * d.dot(&d) - d * d.transpose())
        };
        Inertia {
            mass: m,
            com,
            inertia_com: shift(self) + shift(other),
        }
    }
}

/// A URDF `<collision>` primitive (m); meshes are not kept.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Shape {
    /// Box with full edge lengths.
    Box {
        /// Edge lengths x, y, z.
        size: [f64; 3],
    },
    /// Cylinder along the local z axis.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Length.
        length: f64,
    },
    /// Capsule along the local z axis (length of the cylindrical part).
    Capsule {
        /// Radius.
        radius: f64,
        /// Length.
        length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
}

/// A collision primitive placed in a body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// Pose of the shape in the body frame.
    pub origin: Isometry3<f64>,
    /// The primitive.
    pub shape: Shape,
}

/// A rigid body of the tree: a URDF link plus every link fixed to it.
#[derive(Debug, Clone)]
pub struct Body {
    /// Name of the URDF link whose frame is the body frame.
    pub link: String,
    /// Inertia in the body frame.
    pub inertia: Inertia,
    /// Collision primitives (URDF `<collision>` of this link and the links fixed to it).
    pub collisions: Vec<Collision>,
}

/// A named URDF link frame, rigidly attached to a body (or the base).
#[derive(Debug, Clone)]
pub struct Frame {
    /// URDF link name.
    pub name: String,
    /// Body index it is fixed to; `None` for the base.
    pub body: Option<usize>,
    /// Pose of the link frame in that body frame (or in the base frame).
    pub offset: Isometry3<f64>,
}

/// The immutable model of a fixed-base manipulator.
#[derive(Debug, Clone)]
pub struct Model {
    /// Robot name (URDF `<robot name>`).
    pub name: String,
    /// Name of the root (base) link.
    pub base_link: String,
    /// Movable joints in topological order; joint `i` moves body `i` and its parent precedes it.
    pub joints: Vec<Joint>,
    /// Bodies, `bodies[i]` moved by `joints[i]`.
    pub bodies: Vec<Body>,
    /// Every URDF link frame.
    pub frames: Vec<Frame>,
    /// Gravity acceleration in the base frame, m/s² (default zero: the thesis arms are
    /// horizontal; scenarios set it).
    pub gravity: Vector3<f64>,
    /// For each joint, the index of its motor coordinate among the compliant joints.
    motor_index: Vec<Option<usize>>,
    /// For each motor coordinate, its joint.
    motor_joint: Vec<usize>,
    /// For each body, its flexible-link description (`<flexarm:flexible_link>`); empty when
    /// every link is rigid.
    flexible: Vec<Option<flexible::FlexibleLink>>,
}

impl Model {
    /// Loads a robot from a URDF file with the flexarm extension (at most
    /// [`input::MAX_URDF_BYTES`] bytes of UTF-8 text); errors name the file, the element and
    /// the value.
    ///
    /// ```
    /// use flexarm::prelude::*;
    /// let m = Model::from_urdf_file("urdf/trlfj_appII.urdf")?;
    /// assert_eq!((m.n_links(), m.n_motors()), (2, 2));
    /// let e = Model::from_urdf_file("urdf/missing.urdf").unwrap_err();
    /// assert!(e.to_string().contains("urdf/missing.urdf"));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Model, urdf::ModelError> {
        urdf::load_file(path.as_ref())
    }

    /// Loads a robot from URDF text; `file` names it in error messages.
    pub fn from_urdf_str(text: &str, file: &str) -> Result<Model, urdf::ModelError> {
        urdf::load_str(text, file)
    }

    /// Builds a model and its index tables; `joints` must be topologically ordered.
    pub fn new(
        name: String,
        base_link: String,
        joints: Vec<Joint>,
        bodies: Vec<Body>,
        frames: Vec<Frame>,
    ) -> Model {
        let mut motor_index = Vec::with_capacity(joints.len());
        let mut motor_joint = Vec::new();
        for (i, j) in joints.iter().enumerate() {
            if j.is_compliant() {
                motor_index.push(Some(motor_joint.len()));
                motor_joint.push(i);
            } else {
                motor_index.push(None);
            }
        }
        Model {
            name,
            base_link,
            joints,
            bodies,
            frames,
            gravity: Vector3::zeros(),
            motor_index,
            motor_joint,
            flexible: Vec::new(),
        }
    }

    /// Returns a copy whose bodies carry the flexible-link descriptions `flex` (one entry per
    /// body; the body inertias are expected to include the beams as rigid rods, as the URDF
    /// loader builds them).
    pub fn with_flexible_links(mut self, flex: Vec<Option<flexible::FlexibleLink>>) -> Model {
        self.flexible = if flex.iter().any(Option::is_some) {
            flex
        } else {
            Vec::new()
        };
        self
    }

    /// The flexible-link description of body `i`, if it is flexible.
    pub fn flexible_link(&self, i: usize) -> Option<&flexible::FlexibleLink> {
        self.flexible.get(i).and_then(Option::as_ref)
    }

    /// True when some link is flexible.
    pub fn has_flexible_links(&self) -> bool {
        !self.flexible.is_empty()
    }

    /// Total number of assumed modes over the flexible links.
    pub fn n_modes(&self) -> usize {
        self.flexible.iter().flatten().map(|f| f.modes).sum()
    }

    /// The rigid "shadow" arm: the same model with every link rigid (the beams stay in the
    /// body inertias as rigid rods).
    pub fn rigid_shadow(&self) -> Model {
        let mut m = self.clone();
        m.flexible = Vec::new();
        m
    }

    /// The flexible-link description of body `i`, mutable (the body inertia is not updated:
    /// change only the elastic properties, or fix the body inertia too).
    pub fn flexible_link_mut(&mut self, i: usize) -> Option<&mut flexible::FlexibleLink> {
        self.flexible.get_mut(i).and_then(Option::as_mut)
    }

    /// A copy where body `i` is rigid (its rigid shadow) and the others are unchanged.
    pub fn with_rigid_link(&self, i: usize) -> Model {
        let mut m = self.clone();
        if let Some(f) = m.flexible.get_mut(i) {
            *f = None;
        }
        if m.flexible.iter().all(Option::is_none) {
            m.flexible = Vec::new();
        }
        m
    }

    /// A copy with every flexible link passed through `edit` (e.g. to scale EI).
    pub fn with_flexible_edited(
        &self,
        mut edit: impl FnMut(usize, &mut flexible::FlexibleLink),
    ) -> Model {
        let mut m = self.clone();
        for (i, f) in m.flexible.iter_mut().enumerate() {
            if let Some(f) = f {
                edit(i, f);
            }
        }
        m
    }

    /// A copy with every joint passed through `edit` (e.g. to make joints rigid or change a
    /// gear ratio), index tables rebuilt.
    pub fn with_joints_edited(&self, mut edit: impl FnMut(usize, &mut Joint)) -> Model {
        let mut joints = self.joints.clone();
        for (i, j) in joints.iter_mut().enumerate() {
            edit(i, j);
        }
        Model::new(
            self.name.clone(),
            self.base_link.clone(),
            joints,
            self.bodies.clone(),
            self.frames.clone(),
        )
        .with_gravity(self.gravity)
        .with_flexible_links(self.flexible.clone())
    }

    /// Number of link coordinates q (= movable joints).
    pub fn n_links(&self) -> usize {
        self.joints.len()
    }
    /// Number of motor coordinates θ (= compliant joints).
    pub fn n_motors(&self) -> usize {
        self.motor_joint.len()
    }
    /// Total number of generalized coordinates, n_links + n_motors.
    pub fn n_dof(&self) -> usize {
        self.n_links() + self.n_motors()
    }
    /// Motor coordinate index of joint `j`, if it is compliant.
    pub fn motor_of_joint(&self, j: usize) -> Option<usize> {
        self.motor_index[j]
    }
    /// Joint of motor coordinate `m`.
    pub fn joint_of_motor(&self, m: usize) -> usize {
        self.motor_joint[m]
    }
    /// Index in the generalized coordinate vector x = [q; θ] of the coordinate the motor of
    /// joint `j` drives: θ_j for a compliant joint, q_j for a rigid one.
    pub fn actuated_dof(&self, j: usize) -> usize {
        match self.motor_index[j] {
            Some(m) => self.n_links() + m,
            None => j,
        }
    }
    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    /// Index of the link frame called `name`.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }
    /// Total mass of the moving bodies, kg.
    pub fn moving_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.mass).sum()
    }
    /// Returns a copy with a different gravity vector (m/s², base frame).
    pub fn with_gravity(mut self, g: Vector3<f64>) -> Model {
        self.gravity = g;
        self
    }
    /// Children bodies of body `i` (or of the base for `None`).
    pub fn children(&self, parent: Option<usize>) -> impl Iterator<Item = usize> + '_ {
        self.joints
            .iter()
            .enumerate()
            .filter(move |(_, j)| j.parent == parent)
            .map(|(i, _)| i)
    }
    /// True when every body has at most one child: a serial chain.
    pub fn is_serial_chain(&self) -> bool {
        (0..self.n_links()).all(|i| self.children(Some(i)).count() <= 1)
            && self.children(None).count() <= 1
    }
    /// Default tip frame: the frame of the last body of the chain (the last joint's child link).
    pub fn default_tip_frame(&self) -> usize {
        let last = self.n_links().saturating_sub(1);
        let link = &self.bodies[last].link;
        self.frame_index(link).unwrap_or(0)
    }

    /// Pose of the frame of joint `i`'s child body given q (forward kinematics), in the base
    /// frame.
    pub fn body_poses(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(self.n_links());
        for (i, j) in self.joints.iter().enumerate() {
            let parent = j.parent.map_or(Isometry3::identity(), |p| poses[p]);
            poses.push(parent * j.origin * joint_motion(j, q[i]));
        }
        poses
    }

    /// Position of frame `frame` in the base frame given link coordinates q, m.
    pub fn frame_position(&self, q: &[f64], frame: usize) -> Vector3<f64> {
        let poses = self.body_poses(q);
        self.frame_position_from(&poses, frame)
    }

    /// [`Self::body_poses`] into `poses` (cleared first; no allocation once it has capacity).
    pub fn body_poses_into(&self, q: &[f64], poses: &mut Vec<Isometry3<f64>>) {
        poses.clear();
        for (i, j) in self.joints.iter().enumerate() {
            let parent = j.parent.map_or(Isometry3::identity(), |p| poses[p]);
            poses.push(parent * j.origin * joint_motion(j, q[i]));
        }
    }

    /// [`Self::frame_position`] with a caller-owned pose buffer (no allocation once it has
    /// capacity for every body), m.
    pub fn frame_position_with(
        &self,
        q: &[f64],
        frame: usize,
        poses: &mut Vec<Isometry3<f64>>,
    ) -> Vector3<f64> {
        self.body_poses_into(q, poses);
        self.frame_position_from(poses, frame)
    }

    /// Position of frame `frame` from precomputed body poses, m.
    pub fn frame_position_from(&self, poses: &[Isometry3<f64>], frame: usize) -> Vector3<f64> {
        let f = &self.frames[frame];
        let base = f.body.map_or(Isometry3::identity(), |b| poses[b]);
        (base * f.offset).translation.vector
    }

    /// Locked-rotor natural frequency of compliant joint `j` at configuration q = 0, Hz:
    /// f = √(k (1/J + 1/D_jj)) / 2π with D_jj the link inertia about the joint seen with the
    /// other joints locked (the outboard composite inertia). For a rotor-less joint the motor
    /// side is ignored: f = √(k / D_jj) / 2π.
    pub fn natural_frequency_hz(&self, j: usize) -> Option<f64> {
        let c = self.joints[j].compliance?;
        let d = self.outboard_inertia_about_axis(j, &vec![0.0; self.n_links()]);
        let jr = self.joints[j].rotor_inertia();
        let inv = if jr > 0.0 { 1.0 / jr } else { 0.0 } + 1.0 / d;
        Some((c.stiffness * inv).sqrt() / (2.0 * std::f64::consts::PI))
    }

    /// Inertia of everything outboard of joint `j` about (or, for a prismatic joint, along)
    /// its axis at configuration q, kg·m² (or kg).
    pub fn outboard_inertia_about_axis(&self, j: usize, q: &[f64]) -> f64 {
        let poses = self.body_poses(q);
        let jp = poses[j];
        let axis_w = jp.rotation * self.joints[j].axis.into_inner();
        let origin_w = jp.translation.vector;
        let mut total = 0.0;
        for (b, pose) in poses.iter().enumerate() {
            if !self.is_descendant(b, j) {
                continue;
            }
            let ib = self.bodies[b].inertia.transformed(pose);
            match self.joints[j].kind {
                JointKind::Revolute => {
                    let r = ib.com - origin_w;
                    let perp = r - axis_w * axis_w.dot(&r);
                    total += axis_w.dot(&(ib.inertia_com * axis_w)) + ib.mass * perp.norm_squared();
                }
                JointKind::Prismatic => total += ib.mass,
            }
        }
        total
    }

    /// True when body `b` is `a` or one of its descendants.
    pub fn is_descendant(&self, b: usize, a: usize) -> bool {
        let mut cur = Some(b);
        while let Some(c) = cur {
            if c == a {
                return true;
            }
            cur = self.joints[c].parent;
        }
        false
    }
}

/// The joint's own motion at coordinate `q`: rotation about or translation along its axis.
pub fn joint_motion(j: &Joint, q: f64) -> Isometry3<f64> {
    match j.kind {
        JointKind::Revolute => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&j.axis, q),
        ),
        JointKind::Prismatic => Isometry3::from_parts(
            Translation3::from(j.axis.into_inner() * q),
            UnitQuaternion::identity(),
        ),
    }
}
