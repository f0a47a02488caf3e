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

use nalgebra::{Isometry3, Matrix3, Vector3};

/// Spatial motion vector (ω rad/s, v m/s at the frame origin).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Angular part.
    pub ang: Vector3<f64>,
    /// Linear part.
    pub lin: Vector3<f64>,
}

/// Spatial force vector (n N·m about the frame origin, f N).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Moment part.
    pub ang: Vector3<f64>,
    /// Force part.
    pub lin: Vector3<f64>,
}

impl Motion {
    /// Zero motion.
    pub fn zero() -> Self {
        Self::default()
    }
    /// (ω, v).
    pub fn new(ang: Vector3<f64>, lin: Vector3<f64>) -> Self {
        Motion { ang, lin }
    }
    /// Spatial cross product for motions, m × m2.
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }
    /// Spatial cross product for forces, m ×* f.
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }
    /// Scalar power m · f.
    pub fn dot(&self, f: &Force) -> f64 {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
    /// m · s
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            ang: self.ang * s,
            lin: self.lin * s,
        }
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    fn add(self, o: Motion) -> Motion {
        Motion {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }
}

impl std::ops::Add for Force {
    type Output = Force;
    fn add(self, o: Force) -> Force {
        Force {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }
}

impl std::ops::AddAssign for Force {
    fn add_assign(&mut self, o: Force) {
        self.ang += o.ang;
        self.lin += o.lin;
    }
}

/// Plücker transform between a parent frame A and a child frame B, stored as the pose of B
/// in A: rotation `rot` (B's axes in A) and B's origin `pos` in A.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xform {
    /// Rotation matrix of B in A.
    pub rot: Matrix3<f64>,
    /// Origin of B in A, m.
    pub pos: Vector3<f64>,
}

impl Xform {
    /// From an isometry giving the pose of B in A.
    pub fn from_pose(p: &Isometry3<f64>) -> Xform {
        Xform {
            rot: *p.rotation.to_rotation_matrix().matrix(),
            pos: p.translation.vector,
        }
    }
    /// Motion in A coordinates → B coordinates.
    pub fn apply_motion(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion {
            ang: rt * m.ang,
            lin: rt * (m.lin - self.pos.cross(&m.ang)),
        }
    }
    /// Force in B coordinates → A coordinates (the transpose of the motion transform).
    pub fn apply_force_inv(&self, f: &Force) -> Force {
        let fa = self.rot * f.lin;
        Force {
            ang: self.rot * f.ang + self.pos.cross(&fa),
            lin: fa,
        }
    }
    /// Composition: pose of C in A given self = pose of B in A and `o` = pose of C in B.
    pub fn compose(&self, o: &Xform) -> Xform {
        Xform {
            rot: self.rot * o.rot,
            pos: self.pos + self.rot * o.pos,
        }
    }
}

/// Spatial rigid-body inertia about a frame origin: mass m, first moment h = m c, and
/// rotational inertia about the origin Ī (kg·m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialInertia {
    /// Mass, kg.
    pub mass: f64,
    /// First moment m·c, kg·m.
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin, kg·m².
    pub i_o: Matrix3<f64>,
}

impl SpatialInertia {
    /// Zero inertia.
    pub fn zero() -> Self {
        SpatialInertia {
            mass: 0.0,
            h: Vector3::zeros(),
            i_o: Matrix3::zeros(),
        }
    }
    /// From mass, centre of mass and inertia about the centre of mass.
    pub fn from_com(mass: f64, com: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        SpatialInertia {
            mass,
            h: com * mass,
            i_o: i_com + mass * (Matrix3::identity() * com.dot(&com) - com * com.transpose()),
        }
    }
    /// f = I m: momentum of a body moving with m.
    pub fn mul_motion(&self, m: &Motion) -> Force {
        // linear momentum p = m v − h × ω ; angular momentum about origin L = Ī ω + h × v
        Force {
            ang: self.i_o * m.ang + self.h.cross(&m.lin),
            lin: m.lin * self.mass - self.h.cross(&m.ang),
        }
    }
    /// Expresses an inertia given in child frame B in the parent frame A (X = pose of B in A):
    /// Xᵀ I X in Featherstone's notation.
    pub fn to_parent(&self, x: &Xform) -> SpatialInertia {
        let r = &x.rot;
        let p = &x.pos;
        let rh = r * self.h;
        let ri = r * self.i_o * r.transpose();
        let i_o = ri + Matrix3::identity() * (2.0 * p.dot(&rh)) - rh * p.transpose() - p * rh.transpose()
            + self.mass * (Matrix3::identity() * p.dot(p) - p * p.transpose());
        SpatialInertia {
            mass: self.mass,
            h: rh + p * self.mass,
            i_o,
        }
    }
}

impl std::ops::AddAssign for SpatialInertia {
    fn add_assign(&mut self, o: SpatialInertia) {
        self.mass += o.mass;
        self.h += o.h;
        self.i_o += o.i_o;
    }
}
