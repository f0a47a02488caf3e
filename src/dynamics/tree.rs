//! Recursive algorithms over the *extended* kinematic tree: the model's link bodies plus,
//! for the `full` rotor coupling, one rotor body per rotor (thesis ch.2 eq.11–12, ch.3 eq.29–30).
//!
//! Each tree body b has a joint coordinate y_b = s_b x_{c(b)}, a fixed multiple of one
//! generalized coordinate of x = [q; θ]: link bodies use their joint's q (s = 1); the rotor of
//! joint j spins relative to its carrier (the joint's parent body) at N θ̇_j for a compliant
//! joint or N q̇_j for a rigid one (s = N). So ẏ = S ẋ with a constant selection-and-gear
//! matrix S, and the mass matrix and bias forces in x are Sᵀ M_y S and Sᵀ b_y.
//!
//! The rotor body is massless (its mass is part of the carrier link's URDF inertia) with
//! the axial inertia J_r a aᵀ, J_r = J / N², about the joint axis a at the joint origin, so
//! its kinetic energy is ½ J_r (a·ω_carrier + N θ̇)²: reflected inertia J, rotor–carrier
//! coupling J/N, and the gyroscopic torques of its spin when the carrier turns about
//! another axis.

use super::spatial::{Force, Motion, Scalar, SpatialInertia, Xform};
use crate::model::{JointKind, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

fn c<T: Scalar>(v: f64) -> T {
    nalgebra::convert(v)
}

/// One body of the extended tree.
#[derive(Debug, Clone)]
pub struct TreeBody {
    /// Parent tree body (`None` = base).
    pub parent: Option<usize>,
    /// Pose of the joint frame in the parent frame at y = 0.
    pub origin: Xform,
    /// Unit joint axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Spatial inertia about the body frame origin.
    pub inertia: SpatialInertia,
    /// Index of the generalized coordinate in x that drives it.
    pub coord: usize,
    /// y = scale · `x[coord]`.
    pub scale: f64,
}

/// The extended tree and its per-evaluation workspace.
#[derive(Debug, Clone)]
pub struct Tree {
    /// Bodies in topological order (parents first).
    pub bodies: Vec<TreeBody>,
    /// Dimension of x.
    pub n_x: usize,
}

/// Scratch space of the recursive algorithms (the mutable "data" half of the model/data
/// split); reused across calls so stepping allocates nothing for the tree passes.
#[derive(Debug, Clone)]
pub struct TreeData<T: Scalar = f64> {
    xf: Vec<Xform<T>>,
    vel: Vec<Motion<T>>,
    acc: Vec<Motion<T>>,
    force: Vec<Force<T>>,
    ic: Vec<SpatialInertia<T>>,
}

impl<T: Scalar> Default for TreeData<T> {
    fn default() -> Self {
        TreeData {
            xf: vec![],
            vel: vec![],
            acc: vec![],
            force: vec![],
            ic: vec![],
        }
    }
}

impl Tree {
    /// Builds the tree of the model's links, with rotor bodies when `with_rotors`.
    pub fn new(model: &Model, with_rotors: bool) -> Tree {
        let mut bodies = Vec::new();
        for (i, j) in model.joints.iter().enumerate() {
            let b = &model.bodies[i].inertia;
            bodies.push(TreeBody {
                parent: j.parent,
                origin: Xform::from_pose(&j.origin),
                axis: j.axis.into_inner(),
                kind: j.kind,
                inertia: SpatialInertia::from_com(b.mass, b.com, b.inertia_com),
                coord: i,
                scale: 1.0,
            });
        }
        if with_rotors {
            for (i, j) in model.joints.iter().enumerate() {
                let Some(r) = j.rotor else { continue };
                if r.inertia <= 0.0 {
                    continue;
                }
                let a = j.axis.into_inner();
                let jr = r.rotor_side_inertia();
                bodies.push(TreeBody {
                    parent: j.parent,
                    origin: Xform::from_pose(&j.origin),
                    axis: a,
                    kind: JointKind::Revolute,
                    inertia: SpatialInertia {
                        mass: 0.0,
                        h: Vector3::zeros(),
                        i_o: a * a.transpose() * jr,
                    },
                    coord: model.actuated_dof(i),
                    scale: r.gear_ratio,
                });
            }
        }
        Tree {
            bodies,
            n_x: model.n_dof(),
        }
    }

    fn joint_xform<T: Scalar>(b: &TreeBody, y: T) -> Xform<T> {
        let axis: Vector3<T> = b.axis.map(c);
        let local = match b.kind {
            JointKind::Revolute => Xform {
                rot: *Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), y).matrix(),
                pos: Vector3::zeros(),
            },
            JointKind::Prismatic => Xform {
                rot: Matrix3::identity(),
                pos: axis * y,
            },
        };
        b.origin.cast::<T>().compose(&local)
    }

    fn subspace<T: Scalar>(b: &TreeBody) -> Motion<T> {
        let axis: Vector3<T> = b.axis.map(c);
        match b.kind {
            JointKind::Revolute => Motion::new(axis, Vector3::zeros()),
            JointKind::Prismatic => Motion::new(Vector3::zeros(), axis),
        }
    }

    /// Sizes the workspace for this tree (no allocation once sized).
    fn size_workspace<T: Scalar>(&self, d: &mut TreeData<T>) {
        let nb = self.bodies.len();
        d.xf.resize(nb, Xform::identity());
        d.vel.resize(nb, Motion::zero());
        d.acc.resize(nb, Motion::zero());
        d.force.resize(nb, Force::zero());
        d.ic.resize(nb, SpatialInertia::zero());
    }

    fn prepare<T: Scalar>(&self, d: &mut TreeData<T>, x: &DVector<T>) {
        self.size_workspace(d);
        for (k, b) in self.bodies.iter().enumerate() {
            d.xf[k] = Self::joint_xform(b, x[b.coord] * c::<T>(b.scale));
        }
    }

    /// Recursive Newton–Euler: generalized forces Sᵀ τ_y needed for accelerations ẍ at
    /// (x, ẋ) under gravity `g` (base frame, m/s²). With ẍ = 0 this is the bias vector
    /// b = C ẋ + g(x).
    ///
    /// Generic in the scalar: with dual numbers whose derivative parts carry the time
    /// derivatives of (x, ẋ, ẍ) along a trajectory it returns the exact time derivatives of
    /// the generalized forces.
    pub fn rnea<T: Scalar>(
        &self,
        d: &mut TreeData<T>,
        x: &DVector<T>,
        xd: &DVector<T>,
        xdd: &DVector<T>,
        g: &Vector3<T>,
        out: &mut DVector<T>,
    ) {
        self.prepare(d, x);
        let base_acc = Motion::new(Vector3::zeros(), -g);
        for (k, b) in self.bodies.iter().enumerate() {
            let s = Self::subspace::<T>(b);
            let yd = xd[b.coord] * c::<T>(b.scale);
            let ydd = xdd[b.coord] * c::<T>(b.scale);
            let inertia = b.inertia.cast::<T>();
            let (vp, ap) = match b.parent {
                Some(p) => (d.vel[p], d.acc[p]),
                None => (Motion::zero(), base_acc),
            };
            let xf = d.xf[k];
            let sv = s.scale(yd);
            let v = xf.apply_motion(&vp) + sv;
            let a = xf.apply_motion(&ap) + s.scale(ydd) + v.cross_motion(&sv);
            let iv = inertia.mul_motion(&v);
            d.force[k] = inertia.mul_motion(&a) + v.cross_force(&iv);
            d.vel[k] = v;
            d.acc[k] = a;
        }
        out.fill(T::zero());
        for k in (0..self.bodies.len()).rev() {
            let b = &self.bodies[k];
            let s = Self::subspace::<T>(b);
            out[b.coord] += s.dot(&d.force[k]) * c::<T>(b.scale);
            if let Some(p) = b.parent {
                let fp = d.xf[k].apply_force_inv(&d.force[k]);
                d.force[p] += fp;
            }
        }
    }

    /// Composite-rigid-body algorithm: the joint-space mass matrix Sᵀ M_y S at x.
    pub fn crba(&self, d: &mut TreeData, x: &DVector<f64>, out: &mut DMatrix<f64>) {
        self.prepare(d, x);
        for (k, b) in self.bodies.iter().enumerate() {
            d.ic[k] = b.inertia;
        }
        for k in (0..self.bodies.len()).rev() {
            if let Some(p) = self.bodies[k].parent {
                let ip = d.ic[k].to_parent(&d.xf[k]);
                d.ic[p] += ip;
            }
        }
        out.fill(0.0);
        for (k, b) in self.bodies.iter().enumerate() {
            let s = Self::subspace::<f64>(b);
            let mut f = d.ic[k].mul_motion(&s);
            out[(b.coord, b.coord)] += b.scale * b.scale * s.dot(&f);
            let mut j = k;
            while let Some(p) = self.bodies[j].parent {
                f = d.xf[j].apply_force_inv(&f);
                j = p;
                let bj = &self.bodies[j];
                let m = b.scale * bj.scale * Self::subspace::<f64>(bj).dot(&f);
                out[(b.coord, bj.coord)] += m;
                out[(bj.coord, b.coord)] += m;
            }
        }
    }
}

impl Tree {
    /// Joint transforms of every tree body at x (f64), computed once per evaluation and shared
    /// by [`Self::mass_and_bias_f64`]'s two passes: Rodrigues' formula with one sin/cos per
    /// revolute body.
    fn prepare_f64(&self, d: &mut TreeData, x: &[f64]) {
        self.size_workspace(d);
        for (k, b) in self.bodies.iter().enumerate() {
            let y = x[b.coord] * b.scale;
            let a = b.axis;
            d.xf[k] = match b.kind {
                JointKind::Revolute => {
                    let (s, cth) = y.sin_cos();
                    let t = 1.0 - cth;
                    let r = Matrix3::new(
                        cth + t * a.x * a.x,
                        t * a.x * a.y - s * a.z,
                        t * a.x * a.z + s * a.y,
                        t * a.x * a.y + s * a.z,
                        cth + t * a.y * a.y,
                        t * a.y * a.z - s * a.x,
                        t * a.x * a.z - s * a.y,
                        t * a.y * a.z + s * a.x,
                        cth + t * a.z * a.z,
                    );
                    Xform {
                        rot: b.origin.rot * r,
                        pos: b.origin.pos,
                    }
                }
                JointKind::Prismatic => Xform {
                    rot: b.origin.rot,
                    pos: b.origin.pos + b.origin.rot * (a * y),
                },
            };
        }
    }

    /// Mass matrix Sᵀ M_y S (row-major n_x × n_x into `m_out`) and bias forces
    /// Sᵀ b_y = C ẋ + g(x) (into `b_out`) at (x, ẋ) under gravity `g` (base frame, m/s²), f64:
    /// the composite-rigid-body and Newton–Euler passes of [`Self::crba`] and [`Self::rnea`]
    /// on one set of joint transforms, without allocation after the first call.
    pub fn mass_and_bias_f64(
        &self,
        d: &mut TreeData,
        x: &[f64],
        xd: &[f64],
        g: &Vector3<f64>,
        m_out: &mut [f64],
        b_out: &mut [f64],
    ) {
        let nx = self.n_x;
        self.prepare_f64(d, x);
        let base_acc = Motion::new(Vector3::zeros(), -g);
        for (k, b) in self.bodies.iter().enumerate() {
            let s = Self::subspace::<f64>(b);
            let yd = xd[b.coord] * b.scale;
            let (vp, ap) = match b.parent {
                Some(p) => (d.vel[p], d.acc[p]),
                None => (Motion::zero(), base_acc),
            };
            let xf = d.xf[k];
            let sv = s.scale(yd);
            let v = xf.apply_motion(&vp) + sv;
            let a = xf.apply_motion(&ap) + v.cross_motion(&sv);
            let iv = b.inertia.mul_motion(&v);
            d.force[k] = b.inertia.mul_motion(&a) + v.cross_force(&iv);
            d.vel[k] = v;
            d.acc[k] = a;
            d.ic[k] = b.inertia;
        }
        b_out.fill(0.0);
        m_out.fill(0.0);
        for k in (0..self.bodies.len()).rev() {
            let b = &self.bodies[k];
            let s = Self::subspace::<f64>(b);
            b_out[b.coord] += s.dot(&d.force[k]) * b.scale;
            if let Some(p) = b.parent {
                let fp = d.xf[k].apply_force_inv(&d.force[k]);
                d.force[p] += fp;
                let ip = d.ic[k].to_parent(&d.xf[k]);
                d.ic[p] += ip;
            }
        }
        for (k, b) in self.bodies.iter().enumerate() {
            let s = Self::subspace::<f64>(b);
            let mut f = d.ic[k].mul_motion(&s);
            m_out[b.coord * nx + b.coord] += b.scale * b.scale * s.dot(&f);
            let mut j = k;
            while let Some(p) = self.bodies[j].parent {
                f = d.xf[j].apply_force_inv(&f);
                j = p;
                let bj = &self.bodies[j];
                let m = b.scale * bj.scale * Self::subspace::<f64>(bj).dot(&f);
                m_out[b.coord * nx + bj.coord] += m;
                m_out[bj.coord * nx + b.coord] += m;
            }
        }
    }
}
