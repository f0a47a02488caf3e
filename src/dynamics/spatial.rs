//! Minimal spatial (6-D) vector algebra in Featherstone's convention, enough for the
//! recursive Newton–Euler and composite-rigid-body algorithms.
//!
//! Written by hand because no maintained Rust crate provides f64 spatial algebra with
//! RNEA/CRBA for arbitrary trees (rapier's multibody is f32/f64 but engine-internal and
//! uses a different state layout); everything here is cross-checked in the tests against
//! energy (M = ∂²T/∂q̇²), closed-form planar models and round trips.
//!
//! Motion vectors m = (ω, v) and force vectors f = (n, f), both with the angular part first,
//! expressed in a body frame with the linear part at that frame's origin.

use nalgebra::{Isometry3, Matrix3, RealField, Vector3};

/// Scalar of the spatial algebra: f64 for simulation, dual numbers for exact derivatives
/// along a trajectory (the composite controller's ξ̈0).
pub trait Scalar: RealField + Copy {}
impl<T: RealField + Copy> Scalar for T {}

/// Spatial motion vector (ω rad/s, v m/s at the frame origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion<T: Scalar = f64> {
    /// Angular part.
    pub ang: Vector3<T>,
    /// Linear part.
    pub lin: Vector3<T>,
}

/// Spatial force vector (n N·m about the frame origin, f N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Force<T: Scalar = f64> {
    /// Moment part.
    pub ang: Vector3<T>,
    /// Force part.
    pub lin: Vector3<T>,
}

impl<T: Scalar> Force<T> {
    /// Zero force.
    pub fn zero() -> Self {
        Force {
            ang: Vector3::zeros(),
            lin: Vector3::zeros(),
        }
    }
}

impl<T: Scalar> Motion<T> {
    /// Zero motion.
    pub fn zero() -> Self {
        Motion {
            ang: Vector3::zeros(),
            lin: Vector3::zeros(),
        }
    }
    /// (ω, v).
    pub fn new(ang: Vector3<T>, lin: Vector3<T>) -> Self {
        Motion { ang, lin }
    }
    /// Spatial cross product for motions, m × m2.
    pub fn cross_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }
    /// Spatial cross product for forces, m ×* f.
    pub fn cross_force(&self, f: &Force<T>) -> Force<T> {
        Force {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }
    /// Scalar power m · f.
    pub fn dot(&self, f: &Force<T>) -> T {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
    /// m · s
    pub fn scale(&self, s: T) -> Motion<T> {
        Motion {
            ang: self.ang * s,
            lin: self.lin * s,
        }
    }
}

impl<T: Scalar> std::ops::Add for Motion<T> {
    type Output = Motion<T>;
    fn add(self, o: Motion<T>) -> Motion<T> {
        Motion {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }
}

impl<T: Scalar> std::ops::Add for Force<T> {
    type Output = Force<T>;
    fn add(self, o: Force<T>) -> Force<T> {
        Force {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }
}

impl<T: Scalar> std::ops::AddAssign for Force<T> {
    fn add_assign(&mut self, o: Force<T>) {
        self.ang += o.ang;
        self.lin += o.lin;
    }
}

/// Plücker transform between a parent frame A and a child frame B, stored as the pose of B
/// in A: rotation `rot` (B's axes in A) and B's origin `pos` in A.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xform<T: Scalar = f64> {
    /// Rotation matrix of B in A.
    pub rot: Matrix3<T>,
    /// Origin of B in A, m.
    pub pos: Vector3<T>,
}

impl Xform<f64> {
    /// From an isometry giving the pose of B in A.
    pub fn from_pose(p: &Isometry3<f64>) -> Xform {
        Xform {
            rot: *p.rotation.to_rotation_matrix().matrix(),
            pos: p.translation.vector,
        }
    }
    /// The same transform in another scalar type.
    pub fn cast<T: Scalar>(&self) -> Xform<T> {
        Xform {
            rot: self.rot.map(|v| T::from_f64(v).expect("f64 converts")),
            pos: self.pos.map(|v| T::from_f64(v).expect("f64 converts")),
        }
    }
}

impl<T: Scalar> Xform<T> {
    /// Identity.
    pub fn identity() -> Self {
        Xform {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
        }
    }
    /// Motion in A coordinates → B coordinates.
    pub fn apply_motion(&self, m: &Motion<T>) -> Motion<T> {
        let rt = self.rot.transpose();
        Motion {
            ang: rt * m.ang,
            lin: rt * (m.lin - self.pos.cross(&m.ang)),
        }
    }
    /// Force in B coordinates → A coordinates (the transpose of the motion transform).
    pub fn apply_force_inv(&self, f: &Force<T>) -> Force<T> {
        let fa = self.rot * f.lin;
        Force {
            ang: self.rot * f.ang + self.pos.cross(&fa),
            lin: fa,
        }
    }
    /// Composition: pose of C in A given self = pose of B in A and `o` = pose of C in B.
    pub fn compose(&self, o: &Xform<T>) -> Xform<T> {
        Xform {
            rot: self.rot * o.rot,
            pos: self.pos + self.rot * o.pos,
        }
    }
}

/// Spatial rigid-body inertia about a frame origin: mass m, first moment h = m c, and
/// rotational inertia about the origin Ī (kg·m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialInertia<T: Scalar = f64> {
    /// Mass, kg.
    pub mass: T,
    /// First moment m·c, kg·m.
    pub h: Vector3<T>,
    /// Rotational inertia about the frame origin, kg·m².
    pub i_o: Matrix3<T>,
}

impl SpatialInertia<f64> {
    /// The same inertia in another scalar type.
    pub fn cast<T: Scalar>(&self) -> SpatialInertia<T> {
        let c = |v: f64| T::from_f64(v).expect("f64 converts");
        SpatialInertia {
            mass: c(self.mass),
            h: self.h.map(c),
            i_o: self.i_o.map(c),
        }
    }
}

impl<T: Scalar> SpatialInertia<T> {
    /// Zero inertia.
    pub fn zero() -> Self {
        SpatialInertia {
            mass: T::zero(),
            h: Vector3::zeros(),
            i_o: Matrix3::zeros(),
        }
    }
    /// From mass, centre of mass and inertia about the centre of mass.
    pub fn from_com(mass: T, com: Vector3<T>, i_com: Matrix3<T>) -> Self {
        SpatialInertia {
            mass,
            h: com * mass,
            i_o: i_com + (Matrix3::identity() * com.dot(&com) - com * com.transpose()) * mass,
        }
    }
    /// f = I m: momentum of a body moving with m.
    pub fn mul_motion(&self, m: &Motion<T>) -> Force<T> {
        // linear momentum p = m v − h × ω ; angular momentum about origin L = Ī ω + h × v
        Force {
            ang: self.i_o * m.ang + self.h.cross(&m.lin),
            lin: m.lin * self.mass - self.h.cross(&m.ang),
        }
    }
    /// Expresses an inertia given in child frame B in the parent frame A (X = pose of B in A):
    /// Xᵀ I X in Featherstone's notation.
    pub fn to_parent(&self, x: &Xform<T>) -> SpatialInertia<T> {
        let r = &x.rot;
        let p = &x.pos;
        let rh = r * self.h;
        let ri = r * self.i_o * r.transpose();
        let two = T::one() + T::one();
        let i_o =
            ri + Matrix3::identity() * (p.dot(&rh) * two) - rh * p.transpose() - p * rh.transpose()
                + (Matrix3::identity() * p.dot(p) - p * p.transpose()) * self.mass;
        SpatialInertia {
            mass: self.mass,
            h: rh + p * self.mass,
            i_o,
        }
    }
}

impl<T: Scalar> std::ops::AddAssign for SpatialInertia<T> {
    fn add_assign(&mut self, o: SpatialInertia<T>) {
        self.mass += o.mass;
        self.h += o.h;
        self.i_o += o.i_o;
    }
}
