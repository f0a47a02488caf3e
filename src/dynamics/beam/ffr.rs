//! Nonlinear finite-element model of a planar arm of flexible links on compliant joints
//! (floating frame of reference): the reference the assumed-modes model is checked against
//! (thesis ch.6, app.II; the thesis validated its model against a nonlinear FE model with ten beam
//! elements per link, ch.6).
//!
//! # Kinematics
//! Link i (0-based) has a floating frame with origin O_i at its joint and absolute angle φ_i.
//! Its elastic deflection w_i(x), x ∈ [0, L_i], is measured in that frame by the Hermite
//! elements of [`super::fe`], clamped at the hub (w_i(0) = w_i′(0) = 0), so the frame's x axis
//! is the link's tangent at the joint and w_i(L_i) is the tip offset from the rigid "shadow"
//! link. A point of link i is at
//!
//! ```text
//! r(x) = O_i + R(φ_i) (x, w_i(x))
//! O_0 = 0,  φ_0 = q_0
//! O_{i+1} = O_i + R(φ_i) (L_i, d_i),  φ_{i+1} = φ_i + s_i + q_{i+1}
//! ```
//!
//! with d_i = w_i(L_i), s_i = w_i′(L_i) the tip deflection and slope: link i's tip, including
//! its deflection and slope, carries link i + 1's joint (the "carrier frame" of joint i + 1
//! has angle φ_i + s_i; the base is the carrier of joint 0). Axial shortening and geometric
//! (centrifugal) stiffening are not modelled: linear elasticity in the floating frame, the
//! same assumption as the thesis' assumed-modes model (thesis ch.6, app.II), so the two are comparable.
//! Its known consequence: a link spinning at Ω softens, ω² ≈ ω₀² − Ω² for its bending modes
//! (the "spin-up" defect of Kane, Ryan & Banerjee 1987), which matters when Ω approaches the
//! first clamped frequency (TFLFJ link 1: 7.7 rad/s) and is absent from a real steel link.
//!
//! # Coordinates
//! x = [q_0 … q_{n−1}, e_0, …, e_{n−1}, θ_0 … θ_{n−1}]: joint angles q_i of link i relative to
//! its carrier frame (rad), the nodal (w, w′) of nodes 1..=N_i of link i (m, rad), and the
//! link-side rotor angles θ_i relative to the same carrier (rad), as in the `full` variant of
//! [`crate::dynamics::RotorCoupling`] with gear ratio 1 (≡ `thesis` form).
//!
//! # Energies and equations of motion
//! Kinetic energy: the beam mass by 4-point Gauss quadrature per element (exact for the
//! Hermite cubics), point masses m |ṙ|²/2 and their rotary inertias J (φ̇_i + ẇ_i′(x))²/2
//! (hubs at x = 0 of their link, the payload at the tip of the last link), rotors
//! J_r (φ̇_carrier + θ̇_i)²/2. Potential energy: ½ Σ eᵀ K_e e over elements, ½ Σ k_i (θ_i − q_i)²
//! and −Σ m g·r for an in-plane gravity g. With ṙ = J_r(x) ẋ for every mass point, Lagrange's
//! equations are
//!
//! ```text
//! M(x) ẍ = Q(x, ẋ, τ) − b(x, ẋ),   M = Σ m J_rᵀ J_r + Σ J G ᵀG,   b = Σ m J_rᵀ (J̇_r ẋ)
//! Q_q,i = k_i (θ_i − q_i) + d_i (θ̇_i − q̇_i),  Q_θ,i = τ_i − k_i (θ_i − q_i) − d_i (θ̇_i − q̇_i)
//! Q_e = −K (e + β ė) + Σ m J_rᵀ g
//! ```
//!
//! where J̇_r ẋ = Ö_i,bias − φ̇_i² R u + 2 φ̇_i ẇ S R e_y (u = (x, w), S the 90° rotation) and the
//! angular Jacobians G are constant (angles are linear in x). The step is classical RK4 with a
//! fixed Δt, allocation-free. RK4 is only conditionally stable: Δt must satisfy
//! ω_max Δt < 2√2 for the highest linearized frequency, see [`FfrArm::max_stable_dt`].

use super::fe::{
    BeamError, BeamSegment, GAUSS4, LeftEnd, Mesh, PointMass, element_stiffness, hermite,
};
use crate::dynamics::StepReport;
use crate::dynamics::compiled::{cholesky_in_place, cholesky_solve};
use nalgebra::{DMatrix, Matrix4};

/// One flexible link of an [`FfrArmSpec`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct FfrLink {
    /// The beam from the joint (x = 0) to the tip, as uniform segments.
    pub segments: Vec<BeamSegment>,
    /// Hermite elements per segment.
    pub elements_per_segment: usize,
    /// Hub mass at the link's joint (x = 0), kg. For links after the first it rides on the
    /// previous link's tip.
    pub hub_mass_kg: f64,
    /// Hub inertia about the joint axis, kg·m²; the hub is the link's clamp and turns with the
    /// link frame φ_i.
    pub hub_inertia_kg_m2: f64,
    /// Further rigid bodies on the link (e.g. the next motor's stator at x = L), in the link
    /// frame; a body at x turns with the beam's slope there.
    #[serde(default)]
    pub point_masses: Vec<PointMass>,
    /// Stiffness-proportional (Rayleigh β) structural damping, s: elastic force −K (e + β ė);
    /// mode j gets damping ratio β ω_j / 2. 0 for none.
    #[serde(default)]
    pub structural_damping_s: f64,
}

/// One compliant joint of an [`FfrArmSpec`]: a rotor on the carrier (base or previous link's
/// tip), a spring k (θ − q) and damper d (θ̇ − q̇) between rotor and link.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct FfrJoint {
    /// Spring stiffness k, N·m/rad.
    pub stiffness_n_m_per_rad: f64,
    /// Spring damping d, N·m·s/rad.
    pub damping_n_m_s_per_rad: f64,
    /// Link-side rotor inertia J_r about the joint axis, kg·m² (direct drive: rotor energy
    /// ½ J_r (φ̇_carrier + θ̇)²). Rotor mass belongs in the hub mass of the link.
    pub rotor_inertia_kg_m2: f64,
}

/// Plain description of a planar arm of flexible links on compliant joints (one joint per
/// link, joint i drives link i). All SI.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct FfrArmSpec {
    /// Links from the base.
    pub links: Vec<FfrLink>,
    /// Joints, one per link.
    pub joints: Vec<FfrJoint>,
    /// Payload mass at the tip of the last link, kg.
    pub payload_mass_kg: f64,
    /// Payload inertia about the axis normal to the plane, kg·m² (turns with the tip slope).
    pub payload_inertia_kg_m2: f64,
    /// Gravity in the plane of motion (base frame), m/s²; [0, 0] for the thesis' horizontal
    /// arm.
    #[serde(default)]
    pub gravity_m_s2: [f64; 2],
}

/// Steel of the TFLFJ (thesis app.II): Young's modulus fitted to the thesis' listed frequencies, Pa.
pub const TFLFJ_YOUNG_PA: f64 = 202.6e9;

impl FfrArmSpec {
    /// The TFLFJ (thesis app.II, ch.6) with `elements` Hermite elements per link:
    /// two steel links of 0.5 m, section 25 mm wide × 2 mm thick bending about its weak axis
    /// (the 2 mm dimension lies in the plane of motion: I = b t³/12 = 1.667e-11 m⁴, the only
    /// reading that gives the listed ≈ 1.2 Hz first mode), ρA = 8000 × 5e-5 = 0.4 kg/m,
    /// E = [`TFLFJ_YOUNG_PA`] (EI = 3.377 N·m²); 0.5 kg elbow hub, 0.1 kg payload with
    /// 5e-4 kg·m², k = 20 N·m/rad, rotors 0.01 kg·m², no damping, no gravity.
    pub fn tflfj(elements: usize) -> FfrArmSpec {
        let (b, t) = (0.025, 0.002);
        let ei = TFLFJ_YOUNG_PA * b * t * t * t / 12.0;
        let seg = BeamSegment {
            length_m: 0.5,
            ei_n_m2: ei,
            rho_a_kg_per_m: 8000.0 * b * t,
        };
        let link = |hub: f64| FfrLink {
            segments: vec![seg],
            elements_per_segment: elements,
            hub_mass_kg: hub,
            hub_inertia_kg_m2: 0.0,
            point_masses: vec![],
            structural_damping_s: 0.0,
        };
        let joint = FfrJoint {
            stiffness_n_m_per_rad: 20.0,
            damping_n_m_s_per_rad: 0.0,
            rotor_inertia_kg_m2: 0.01,
        };
        FfrArmSpec {
            links: vec![link(0.0), link(0.5)],
            joints: vec![joint, joint],
            payload_mass_kg: 0.1,
            payload_inertia_kg_m2: 5e-4,
            gravity_m_s2: [0.0, 0.0],
        }
    }
}

/// A mass point of a link: a Gauss point of the beam or a rigid attachment.
#[derive(Debug, Clone, Copy)]
struct MassPoint {
    elem: usize,
    xi: f64,
    x: f64,
    mass: f64,
    inertia: f64,
}

#[derive(Debug, Clone)]
struct LinkData {
    mesh: Mesh,
    length: f64,
    /// Index in x of node 1's w (the link's first elastic dof).
    eoff: usize,
    /// 2 N elastic dofs.
    ne: usize,
    ke: Vec<Matrix4<f64>>,
    beta: f64,
    points: Vec<MassPoint>,
    /// Common Jacobian columns of every point on this link: joint angles and tip dofs of the
    /// links before it, and this link's joint angle (last).
    cols: Vec<usize>,
    /// ∂φ_i/∂x on `cols`.
    phic: Vec<f64>,
    /// Translational mass invariants of the link's mass points (beam Gauss points and
    /// attached bodies), in the link frame: Σ m, Σ m x, Σ m x², Σ m N (ne), Σ m x N (ne),
    /// Σ m N Nᵀ (ne × ne, row-major), N the shape functions of the elastic dofs.
    m_tot: f64,
    sx: f64,
    sxx: f64,
    s1: Vec<f64>,
    s2: Vec<f64>,
    mee: Vec<f64>,
}

impl LinkData {
    /// Global index of local dof `a` (0..4) of element `e`, None for the clamped node 0.
    #[inline]
    fn dof(&self, e: usize, a: usize) -> Option<usize> {
        let l = 2 * e + a; // index in the full nodal vector [w_0, w′_0, w_1, …]
        (l >= 2).then(|| self.eoff + l - 2)
    }
    fn tip_w(&self) -> usize {
        self.eoff + self.ne - 2
    }
    fn tip_s(&self) -> usize {
        self.eoff + self.ne - 1
    }
}

/// Preallocated work space of one evaluation.
#[derive(Debug, Clone)]
struct Work {
    m: Vec<f64>,
    rhs: Vec<f64>,
    idx: Vec<usize>,
    jt: Vec<[f64; 2]>,
    jr: Vec<f64>,
    jo: Vec<[f64; 2]>,
    mv: Vec<f64>,
    /// L_E⁻¹ M_EC (nE × nC, row-major), the Schur complement S (nC × nC) and its factor.
    y: Vec<f64>,
    sc: Vec<f64>,
    ze: Vec<f64>,
    zc: Vec<f64>,
}

/// One evaluated mass point handed to a visitor.
struct PointEval<'a> {
    mass: f64,
    inertia: f64,
    idx: &'a [usize],
    /// ∂r/∂x on `idx`.
    jt: &'a [[f64; 2]],
    /// ∂(angle)/∂x on `idx`.
    jr: &'a [f64],
    /// J̇ ẋ, m/s².
    bias: [f64; 2],
    /// Position, m.
    r: [f64; 2],
}

/// The nonlinear FFR finite-element arm: spec, state (x, ẋ, t) and an allocation-free RK4
/// step. See the module docs for coordinates and equations.
#[derive(Debug, Clone)]
pub struct FfrArm {
    spec: FfrArmSpec,
    links: Vec<LinkData>,
    n: usize,
    nx: usize,
    /// The constant part of M (row-major): every rotational inertia (angles are linear in x)
    /// and the elastic–elastic blocks Σ m N Nᵀ.
    m_const: Vec<f64>,
    /// The structured solve (see [`FfrArm::solve`]): interior elastic dofs E (their block of
    /// M is constant and banded), coupling dofs C (joint and rotor angles, tip dofs of links
    /// carrying a next link), the constant band Cholesky factor L_E (nE × nE, row-major) and
    /// its half-bandwidth.
    e_idx: Vec<usize>,
    c_idx: Vec<usize>,
    le: Vec<f64>,
    bw: usize,
    x: Vec<f64>,
    v: Vec<f64>,
    t: f64,
    w: Work,
    // RK4 buffers
    x0: Vec<f64>,
    v0: Vec<f64>,
    xs: Vec<f64>,
    vs: Vec<f64>,
    kx: Vec<f64>,
    kv: Vec<f64>,
    acc: Vec<f64>,
}

/// Bound on |x|, |ẋ| beyond which the simulation is declared unstable.
const DIVERGENCE: f64 = 1.0e6;

impl FfrArm {
    /// Builds the arm at rest (all coordinates 0: straight along the base x axis). Errors
    /// name the link, joint or property that is invalid.
    pub fn new(spec: FfrArmSpec) -> Result<FfrArm, BeamError> {
        let n = spec.links.len();
        if n == 0 {
            return Err(BeamError::Invalid {
                what: "arm link count".into(),
                value: 0.0,
                why: "at least one link is needed",
            });
        }
        if spec.joints.len() != n {
            return Err(BeamError::Invalid {
                what: "arm joint count".into(),
                value: spec.joints.len() as f64,
                why: "must equal the number of links",
            });
        }
        let nonneg = |what: String, v: f64| -> Result<(), BeamError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(BeamError::Invalid {
                    what,
                    value: v,
                    why: "must be finite and ≥ 0",
                })
            }
        };
        for (i, j) in spec.joints.iter().enumerate() {
            nonneg(
                format!("joint {i} stiffness_n_m_per_rad"),
                j.stiffness_n_m_per_rad,
            )?;
            nonneg(
                format!("joint {i} damping_n_m_s_per_rad"),
                j.damping_n_m_s_per_rad,
            )?;
            nonneg(
                format!("joint {i} rotor_inertia_kg_m2"),
                j.rotor_inertia_kg_m2,
            )?;
        }
        nonneg("payload_mass_kg".into(), spec.payload_mass_kg)?;
        nonneg("payload_inertia_kg_m2".into(), spec.payload_inertia_kg_m2)?;
        for (c, g) in spec.gravity_m_s2.iter().enumerate() {
            if !g.is_finite() {
                return Err(BeamError::Invalid {
                    what: format!("gravity_m_s2[{c}]"),
                    value: *g,
                    why: "must be finite",
                });
            }
        }
        let mut links = Vec::with_capacity(n);
        let mut eoff = n;
        let mut cols: Vec<usize> = Vec::new();
        let mut phic: Vec<f64> = Vec::new();
        for (i, l) in spec.links.iter().enumerate() {
            let mesh = Mesh::new(&l.segments, l.elements_per_segment).map_err(|e| match e {
                BeamError::Invalid { what, value, why } => BeamError::Invalid {
                    what: format!("link {i} {what}"),
                    value,
                    why,
                },
                other => other,
            })?;
            nonneg(format!("link {i} hub_mass_kg"), l.hub_mass_kg)?;
            nonneg(format!("link {i} hub_inertia_kg_m2"), l.hub_inertia_kg_m2)?;
            nonneg(
                format!("link {i} structural_damping_s"),
                l.structural_damping_s,
            )?;
            let length = mesh.length_m();
            let mut points = Vec::new();
            for (e, el) in mesh.elements.iter().enumerate() {
                for &(xi, wq) in &GAUSS4 {
                    points.push(MassPoint {
                        elem: e,
                        xi,
                        x: el.x0_m + xi * el.h_m,
                        mass: wq * el.h_m * el.rho_a_kg_per_m,
                        inertia: 0.0,
                    });
                }
            }
            let mut attach = vec![PointMass {
                x_m: 0.0,
                mass_kg: l.hub_mass_kg,
                inertia_kg_m2: l.hub_inertia_kg_m2,
            }];
            attach.extend(l.point_masses.iter().copied());
            if i + 1 == n {
                attach.push(PointMass {
                    x_m: length,
                    mass_kg: spec.payload_mass_kg,
                    inertia_kg_m2: spec.payload_inertia_kg_m2,
                });
            }
            for (k, p) in attach.iter().enumerate() {
                if !(p.x_m.is_finite() && p.x_m >= 0.0 && p.x_m <= length * (1.0 + 1e-12)) {
                    return Err(BeamError::Invalid {
                        what: format!("link {i} point mass {k} x_m"),
                        value: p.x_m,
                        why: "must lie on the link (0 ≤ x ≤ L)",
                    });
                }
                nonneg(format!("link {i} point mass {k} mass_kg"), p.mass_kg)?;
                nonneg(
                    format!("link {i} point mass {k} inertia_kg_m2"),
                    p.inertia_kg_m2,
                )?;
                if p.mass_kg == 0.0 && p.inertia_kg_m2 == 0.0 {
                    continue;
                }
                let (e, xi) = mesh.locate(p.x_m);
                points.push(MassPoint {
                    elem: e,
                    xi,
                    x: p.x_m,
                    mass: p.mass_kg,
                    inertia: p.inertia_kg_m2,
                });
            }
            let ne = 2 * mesh.elements.len();
            if i > 0 {
                let prev: &LinkData = &links[i - 1];
                cols.push(prev.tip_w());
                phic.push(0.0);
                cols.push(prev.tip_s());
                phic.push(1.0);
            }
            cols.push(i);
            phic.push(1.0);
            let ke = mesh
                .elements
                .iter()
                .map(|el| element_stiffness(el.ei_n_m2, el.h_m))
                .collect();
            let (mut m_tot, mut sx, mut sxx) = (0.0, 0.0, 0.0);
            let (mut s1, mut s2, mut mee) = (vec![0.0; ne], vec![0.0; ne], vec![0.0; ne * ne]);
            for p in &points {
                m_tot += p.mass;
                sx += p.mass * p.x;
                sxx += p.mass * p.x * p.x;
                let (nn, _, _) = hermite(p.xi, mesh.elements[p.elem].h_m);
                for a in 0..4 {
                    let la = 2 * p.elem + a;
                    if la < 2 {
                        continue;
                    }
                    s1[la - 2] += p.mass * nn[a];
                    s2[la - 2] += p.mass * p.x * nn[a];
                    for b in 0..4 {
                        let lb = 2 * p.elem + b;
                        if lb >= 2 {
                            mee[(la - 2) * ne + lb - 2] += p.mass * nn[a] * nn[b];
                        }
                    }
                }
            }
            links.push(LinkData {
                mesh,
                length,
                eoff,
                ne,
                ke,
                beta: l.structural_damping_s,
                points,
                cols: cols.clone(),
                phic: phic.clone(),
                m_tot,
                sx,
                sxx,
                s1,
                s2,
                mee,
            });
            eoff += ne;
        }
        let nx = eoff + n;
        let cap = cols.len() + 4;
        let w = Work {
            m: vec![0.0; nx * nx],
            rhs: vec![0.0; nx],
            idx: Vec::with_capacity(cap),
            jt: Vec::with_capacity(cap),
            jr: Vec::with_capacity(cap),
            jo: Vec::with_capacity(cap),
            mv: vec![0.0; links.iter().map(|l| l.ne).max().unwrap_or(0)],
            y: Vec::new(),
            sc: Vec::new(),
            ze: Vec::new(),
            zc: Vec::new(),
        };
        let mut c_idx: Vec<usize> = (0..n).collect();
        for l in links.iter().take(n - 1) {
            c_idx.push(l.tip_w());
            c_idx.push(l.tip_s());
        }
        c_idx.extend(nx - n..nx);
        c_idx.sort_unstable();
        let e_idx: Vec<usize> = (0..nx).filter(|i| !c_idx.contains(i)).collect();
        let z = vec![0.0; nx];
        let mut arm = FfrArm {
            spec,
            links,
            n,
            nx,
            m_const: vec![0.0; nx * nx],
            e_idx,
            c_idx,
            le: Vec::new(),
            bw: 0,
            x: z.clone(),
            v: z.clone(),
            t: 0.0,
            w,
            x0: z.clone(),
            v0: z.clone(),
            xs: z.clone(),
            vs: z.clone(),
            kx: z.clone(),
            kv: z.clone(),
            acc: z,
        };
        arm.m_const = arm.constant_mass();
        arm.factor_interior()?;
        // Positive definite mass matrix at rest (catches massless links or rotors).
        let mut probe = arm.clone();
        let (x, v) = (arm.x.clone(), arm.v.clone());
        probe.assemble(&x, &v, &vec![0.0; n]);
        if !cholesky_in_place(&mut probe.w.m, nx) {
            return Err(BeamError::MassNotPositiveDefinite);
        }
        Ok(arm)
    }

    /// The description it was built from.
    pub fn spec(&self) -> &FfrArmSpec {
        &self.spec
    }

    /// Number of links (= joints = rotors).
    pub fn n_links(&self) -> usize {
        self.n
    }

    /// Number of generalized coordinates.
    pub fn dofs(&self) -> usize {
        self.nx
    }

    /// Range in x of link `i`'s elastic dofs (w, w′ of nodes 1..=N).
    pub fn elastic_range(&self, i: usize) -> std::ops::Range<usize> {
        let l = &self.links[i];
        l.eoff..l.eoff + l.ne
    }

    /// Index in x of rotor `i`'s angle.
    pub fn rotor_index(&self, i: usize) -> usize {
        self.nx - self.n + i
    }

    /// Simulation time, s.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Generalized positions x (see module docs).
    pub fn positions(&self) -> &[f64] {
        &self.x
    }

    /// Generalized velocities ẋ.
    pub fn velocities(&self) -> &[f64] {
        &self.v
    }

    /// Sets the state (time unchanged). Panics if the lengths differ from [`FfrArm::dofs`].
    pub fn set_state(&mut self, x: &[f64], v: &[f64]) {
        self.x.copy_from_slice(x);
        self.v.copy_from_slice(v);
    }

    /// Sets the time, s.
    pub fn set_time(&mut self, t: f64) {
        self.t = t;
    }

    /// Joint angles q_i, rad: link i relative to its carrier frame (the previous link's tip
    /// frame, including its tip slope; the base for link 0).
    pub fn link_angles(&self) -> &[f64] {
        &self.x[..self.n]
    }

    /// Joint velocities q̇_i, rad/s.
    pub fn link_velocities(&self) -> &[f64] {
        &self.v[..self.n]
    }

    /// Link-side rotor angles θ_i relative to the same carrier as q_i, rad.
    pub fn rotor_angles(&self) -> &[f64] {
        &self.x[self.nx - self.n..]
    }

    /// Rotor velocities θ̇_i, rad/s.
    pub fn rotor_velocities(&self) -> &[f64] {
        &self.v[self.nx - self.n..]
    }

    /// Absolute angle φ_i of link `i`'s frame (its tangent at the joint), rad.
    pub fn absolute_link_angle(&self, i: usize) -> f64 {
        let l = &self.links[i];
        l.cols
            .iter()
            .zip(&l.phic)
            .map(|(&c, &p)| p * self.x[c])
            .sum()
    }

    /// Tip deflection d_i = w_i(L_i) of link `i` in its frame: the tip's transverse offset
    /// from the rigid shadow link along the frame axis, m.
    pub fn tip_deflection(&self, i: usize) -> f64 {
        self.x[self.links[i].tip_w()]
    }

    /// Tip slope s_i = w_i′(L_i) of link `i` in its frame (the link's slope at the next joint;
    /// its slope at its own joint is 0 by the clamp), rad.
    pub fn tip_slope(&self, i: usize) -> f64 {
        self.x[self.links[i].tip_s()]
    }

    /// Deflection and slope (w, w′) of link `i` at abscissa x ∈ [0, L_i] in its frame.
    pub fn deflection(&self, i: usize, x_m: f64) -> (f64, f64) {
        let l = &self.links[i];
        let (e, xi) = l.mesh.locate(x_m);
        let (n, d, _) = hermite(xi, l.mesh.elements[e].h_m);
        let (mut w, mut s) = (0.0, 0.0);
        for a in 0..4 {
            if let Some(g) = l.dof(e, a) {
                w += n[a] * self.x[g];
                s += d[a] * self.x[g];
            }
        }
        (w, s)
    }

    /// Position of the arm's tip (last link's deflected tip) in the base frame, m.
    pub fn tip_position(&self) -> [f64; 2] {
        self.tip_position_with(true)
    }

    /// Tip of the rigid shadow arm: same joint angles q, every deflection and slope 0, m.
    pub fn shadow_tip_position(&self) -> [f64; 2] {
        self.tip_position_with(false)
    }

    fn tip_position_with(&self, elastic: bool) -> [f64; 2] {
        let (mut o, mut phi) = ([0.0, 0.0], 0.0);
        for (i, l) in self.links.iter().enumerate() {
            phi += self.x[i];
            let (d, s) = if elastic {
                (self.x[l.tip_w()], self.x[l.tip_s()])
            } else {
                (0.0, 0.0)
            };
            let (c, sn) = (phi.cos(), phi.sin());
            o[0] += c * l.length - sn * d;
            o[1] += sn * l.length + c * d;
            phi += s;
        }
        o
    }

    /// Visits every mass point (beam Gauss points, attached bodies) and rotor with its
    /// Jacobians at (x, ẋ). Rotors come as points of zero mass. (An associated function on
    /// disjoint borrows of the arm's fields, so callers can keep `w` apart from the rest.)
    #[allow(clippy::too_many_arguments)]
    fn visit(
        links: &[LinkData],
        n: usize,
        nx: usize,
        rotors: &[FfrJoint],
        x: &[f64],
        v: &[f64],
        w: &mut Work,
        mut f: impl FnMut(&PointEval),
    ) {
        let mut o = [0.0f64; 2];
        let mut ao = [0.0f64; 2];
        w.jo.clear();
        for (i, l) in links.iter().enumerate() {
            let nc = l.cols.len();
            // jo holds ∂O_i/∂x on cols of link i (0 for the entries this link adds).
            while w.jo.len() < nc {
                w.jo.push([0.0, 0.0]);
            }
            let (mut phi, mut phid) = (0.0, 0.0);
            for k in 0..nc {
                phi += l.phic[k] * x[l.cols[k]];
                phid += l.phic[k] * v[l.cols[k]];
            }
            let (c, s) = (phi.cos(), phi.sin());
            let rey = [-s, c]; // R e_y
            let srey = [-c, -s]; // S R e_y
            // Rotor i: angle = carrier angle + θ_i; carrier coefficients = phic without q_i.
            {
                w.idx.clear();
                w.jt.clear();
                w.jr.clear();
                for k in 0..nc - 1 {
                    w.idx.push(l.cols[k]);
                    w.jt.push([0.0, 0.0]);
                    w.jr.push(l.phic[k]);
                }
                w.idx.push(nx - n + i);
                w.jt.push([0.0, 0.0]);
                w.jr.push(1.0);
                f(&PointEval {
                    mass: 0.0,
                    inertia: rotors[i].rotor_inertia_kg_m2,
                    idx: &w.idx,
                    jt: &w.jt,
                    jr: &w.jr,
                    bias: [0.0, 0.0],
                    r: o,
                });
            }
            for p in &l.points {
                let h = l.mesh.elements[p.elem].h_m;
                let (nn, dn, _) = hermite(p.xi, h);
                let (mut wv, mut wd) = (0.0, 0.0);
                w.idx.clear();
                w.jt.clear();
                w.jr.clear();
                for k in 0..nc {
                    w.idx.push(l.cols[k]);
                    w.jt.push([0.0, 0.0]);
                    w.jr.push(l.phic[k]);
                }
                for a in 0..4 {
                    if let Some(g) = l.dof(p.elem, a) {
                        wv += nn[a] * x[g];
                        wd += nn[a] * v[g];
                        w.idx.push(g);
                        w.jt.push([rey[0] * nn[a], rey[1] * nn[a]]);
                        w.jr.push(dn[a]);
                    }
                }
                let ru = [c * p.x - s * wv, s * p.x + c * wv];
                let sru = [-ru[1], ru[0]];
                for k in 0..nc {
                    w.jt[k] = [
                        w.jo[k][0] + sru[0] * l.phic[k],
                        w.jo[k][1] + sru[1] * l.phic[k],
                    ];
                }
                let bias = [
                    ao[0] - phid * phid * ru[0] + 2.0 * phid * wd * srey[0],
                    ao[1] - phid * phid * ru[1] + 2.0 * phid * wd * srey[1],
                ];
                f(&PointEval {
                    mass: p.mass,
                    inertia: p.inertia,
                    idx: &w.idx,
                    jt: &w.jt,
                    jr: &w.jr,
                    bias,
                    r: [o[0] + ru[0], o[1] + ru[1]],
                });
            }
            // Next link's origin: O_{i+1} = O_i + R (L, d).
            if i + 1 < links.len() {
                let (d, dd) = (x[l.tip_w()], v[l.tip_w()]);
                let ru = [c * l.length - s * d, s * l.length + c * d];
                let sru = [-ru[1], ru[0]];
                for k in 0..nc {
                    w.jo[k][0] += sru[0] * l.phic[k];
                    w.jo[k][1] += sru[1] * l.phic[k];
                }
                // New columns of link i+1: tip w, tip slope, q_{i+1}.
                w.jo.push(rey);
                w.jo.push([0.0, 0.0]);
                w.jo.push([0.0, 0.0]);
                // The link i+1 cols are [cols_i without nothing removed..., tip_w, tip_s, q]:
                // cols_i itself ends with q_i, which stays at its place.
                ao = [
                    ao[0] - phid * phid * ru[0] + 2.0 * phid * dd * srey[0],
                    ao[1] - phid * phid * ru[1] + 2.0 * phid * dd * srey[1],
                ];
                o = [o[0] + ru[0], o[1] + ru[1]];
            }
        }
    }

    /// Assembles M(x) (row-major, full) in `w.m` and Q − b in `w.rhs` point by point from
    /// the visitor's Jacobians: the direct form of the equations, kept as the reference the
    /// invariant form [`FfrArm::assemble`] is tested against.
    #[cfg_attr(not(test), allow(dead_code))]
    fn assemble_points(&mut self, x: &[f64], v: &[f64], tau: &[f64]) {
        let nx = self.nx;
        let n = self.n;
        let g = self.spec.gravity_m_s2;
        let w = &mut self.w;
        w.m.iter_mut().for_each(|a| *a = 0.0);
        w.rhs.iter_mut().for_each(|a| *a = 0.0);
        let mut m = std::mem::take(&mut w.m);
        let mut rhs = std::mem::take(&mut w.rhs);
        Self::visit(&self.links, n, nx, &self.spec.joints, x, v, w, |p| {
            let k = p.idx.len();
            for a in 0..k {
                let ia = p.idx[a];
                let (ja, ra) = (p.jt[a], p.jr[a]);
                let (mja0, mja1, ira) = (p.mass * ja[0], p.mass * ja[1], p.inertia * ra);
                rhs[ia] += mja0 * (g[0] - p.bias[0]) + mja1 * (g[1] - p.bias[1]);
                let row = &mut m[ia * nx..(ia + 1) * nx];
                for b in 0..k {
                    row[p.idx[b]] += mja0 * p.jt[b][0] + mja1 * p.jt[b][1] + ira * p.jr[b];
                }
            }
        });
        self.add_internal_forces(x, v, tau, &mut rhs);
        let w = &mut self.w;
        w.m = m;
        w.rhs = rhs;
    }

    /// The constant part of M: rotational inertias and Σ m N Nᵀ (see `m_const`).
    fn constant_mass(&self) -> Vec<f64> {
        let nx = self.nx;
        let mut m = vec![0.0; nx * nx];
        let mut w = self.w.clone();
        let z = vec![0.0; nx];
        let links = &self.links;
        // Points are visited link by link; the element entries follow the nc common ones.
        let mut link_of_point: Vec<usize> = Vec::new();
        for (i, l) in links.iter().enumerate() {
            link_of_point.push(i); // the rotor
            link_of_point.extend(std::iter::repeat_n(i, l.points.len()));
        }
        let mut k = 0;
        Self::visit(links, self.n, nx, &self.spec.joints, &z, &z, &mut w, |p| {
            let nc = links[link_of_point[k]].cols.len();
            k += 1;
            for a in 0..p.idx.len() {
                for b in 0..p.idx.len() {
                    let mut v = p.inertia * p.jr[a] * p.jr[b];
                    if a >= nc && b >= nc {
                        v += p.mass * (p.jt[a][0] * p.jt[b][0] + p.jt[a][1] * p.jt[b][1]);
                    }
                    m[p.idx[a] * nx + p.idx[b]] += v;
                }
            }
        });
        m
    }

    /// Assembles M(x) (row-major, full) in `w.m` and Q − b in `w.rhs` from the links' mass
    /// invariants: with u = (x, w) the link-frame position of a point, SRu·Re_y = x,
    /// Re_y·Re_y = 1 and SRu·SRe_y = w, the sums over mass points reduce to
    ///
    /// ```text
    /// M_kl += m jo_k·jo_l + (φc_l jo_k + φc_k jo_l)·S R Σmu + φc_k φc_l (Σmx² + eᵀ Mee e)
    /// M_ka += (jo_k·R e_y) Σ m N_a + φc_k Σ m x N_a
    /// f_k  += jo_k·(m G + φ̇² R Σmu − 2 φ̇ (Σ m ẇ) S R e_y) + φc_k ((S R Σmu)·G − 2 φ̇ eᵀ Mee ė)
    /// f_a  += Σ m N_a (R e_y·G) + φ̇² (Mee e)_a,     G = g − Ö_i,bias
    /// ```
    ///
    /// (k, l over the common columns, a over the link's elastic dofs, jo = ∂O_i/∂x); the
    /// constant rest of M is copied from `m_const`.
    fn assemble(&mut self, x: &[f64], v: &[f64], tau: &[f64]) {
        let nx = self.nx;
        let g = self.spec.gravity_m_s2;
        let w = &mut self.w;
        w.m.copy_from_slice(&self.m_const);
        w.rhs.iter_mut().for_each(|a| *a = 0.0);
        let (m, rhs) = (&mut w.m, &mut w.rhs);
        let mut ao = [0.0f64; 2];
        w.jo.clear();
        for (i, l) in self.links.iter().enumerate() {
            let nc = l.cols.len();
            while w.jo.len() < nc {
                w.jo.push([0.0, 0.0]);
            }
            let (mut phi, mut phid) = (0.0, 0.0);
            for k in 0..nc {
                phi += l.phic[k] * x[l.cols[k]];
                phid += l.phic[k] * v[l.cols[k]];
            }
            let (c, s) = (phi.cos(), phi.sin());
            let rey = [-s, c];
            let srey = [-c, -s];
            let ne = l.ne;
            let (e, ed) = (&x[l.eoff..l.eoff + ne], &v[l.eoff..l.eoff + ne]);
            let (mut se, mut sed, mut emee_ed, mut emee_e) = (0.0, 0.0, 0.0, 0.0);
            for a in 0..ne {
                se += l.s1[a] * e[a];
                sed += l.s1[a] * ed[a];
                let row = &l.mee[a * ne..(a + 1) * ne];
                let mut mva = 0.0;
                for b in 0..ne {
                    mva += row[b] * e[b];
                }
                w.mv[a] = mva;
                emee_e += mva * e[a];
                emee_ed += mva * ed[a];
            }
            let rsmu = [c * l.sx - s * se, s * l.sx + c * se];
            let srsmu = [-rsmu[1], rsmu[0]];
            let smuu = l.sxx + emee_e;
            let gg = [g[0] - ao[0], g[1] - ao[1]];
            let pd2 = phid * phid;
            let f = [
                l.m_tot * gg[0] + pd2 * rsmu[0] - 2.0 * phid * sed * srey[0],
                l.m_tot * gg[1] + pd2 * rsmu[1] - 2.0 * phid * sed * srey[1],
            ];
            let fphi = srsmu[0] * gg[0] + srsmu[1] * gg[1] - 2.0 * phid * emee_ed;
            for k in 0..nc {
                let ck = l.cols[k];
                let (jk, pk) = (w.jo[k], l.phic[k]);
                let jk_s = jk[0] * srsmu[0] + jk[1] * srsmu[1];
                for ll in 0..nc {
                    let (jl, pl) = (w.jo[ll], l.phic[ll]);
                    let jl_s = jl[0] * srsmu[0] + jl[1] * srsmu[1];
                    m[ck * nx + l.cols[ll]] += l.m_tot * (jk[0] * jl[0] + jk[1] * jl[1])
                        + pl * jk_s
                        + pk * jl_s
                        + pk * pl * smuu;
                }
                let jk_rey = jk[0] * rey[0] + jk[1] * rey[1];
                for a in 0..ne {
                    let val = jk_rey * l.s1[a] + pk * l.s2[a];
                    m[ck * nx + l.eoff + a] += val;
                    m[(l.eoff + a) * nx + ck] += val;
                }
                rhs[ck] += jk[0] * f[0] + jk[1] * f[1] + pk * fphi;
            }
            let rey_g = rey[0] * gg[0] + rey[1] * gg[1];
            for a in 0..ne {
                rhs[l.eoff + a] += l.s1[a] * rey_g + pd2 * w.mv[a];
            }
            if i + 1 < self.links.len() {
                let (d, dd) = (x[l.tip_w()], v[l.tip_w()]);
                let ru = [c * l.length - s * d, s * l.length + c * d];
                let sru = [-ru[1], ru[0]];
                for k in 0..nc {
                    w.jo[k][0] += sru[0] * l.phic[k];
                    w.jo[k][1] += sru[1] * l.phic[k];
                }
                w.jo.push(rey);
                w.jo.push([0.0, 0.0]);
                w.jo.push([0.0, 0.0]);
                ao = [
                    ao[0] - pd2 * ru[0] + 2.0 * phid * dd * srey[0],
                    ao[1] - pd2 * ru[1] + 2.0 * phid * dd * srey[1],
                ];
            }
        }
        let mut rhs = std::mem::take(&mut self.w.rhs);
        self.add_internal_forces(x, v, tau, &mut rhs);
        self.w.rhs = rhs;
    }

    /// Elastic forces −K (e + β ė), joint springs, dampers and motor torques, into `rhs`.
    fn add_internal_forces(&self, x: &[f64], v: &[f64], tau: &[f64], rhs: &mut [f64]) {
        let (nx, n) = (self.nx, self.n);
        // Elastic forces −K (e + β ė), element by element.
        for l in &self.links {
            for (e, ke) in l.ke.iter().enumerate() {
                let mut u = [0.0; 4];
                let mut gi = [usize::MAX; 4];
                for a in 0..4 {
                    if let Some(gg) = l.dof(e, a) {
                        gi[a] = gg;
                        u[a] = x[gg] + l.beta * v[gg];
                    }
                }
                for a in 0..4 {
                    if gi[a] != usize::MAX {
                        let mut fa = 0.0;
                        for b in 0..4 {
                            fa += ke[(a, b)] * u[b];
                        }
                        rhs[gi[a]] -= fa;
                    }
                }
            }
        }
        // Joint springs, dampers and motor torques.
        for (i, j) in self.spec.joints.iter().enumerate() {
            let r = nx - n + i;
            let f =
                j.stiffness_n_m_per_rad * (x[r] - x[i]) + j.damping_n_m_s_per_rad * (v[r] - v[i]);
            rhs[i] += f;
            rhs[r] += tau[i] - f;
        }
    }

    /// Accelerations ẍ at (x, ẋ, τ) into `acc`; false if M is not positive definite.
    fn accel(&mut self, x: &[f64], v: &[f64], tau: &[f64]) -> bool {
        self.assemble(x, v, tau);
        self.solve()
    }

    /// Factors the constant interior block M_EE = L_E L_Eᵀ once (banded Cholesky) and sizes
    /// the work space of [`FfrArm::solve`].
    fn factor_interior(&mut self) -> Result<(), BeamError> {
        let (nx, ne, nc) = (self.nx, self.e_idx.len(), self.c_idx.len());
        let mut le = vec![0.0; ne * ne];
        let mut bw = 0;
        for (r, &i) in self.e_idx.iter().enumerate() {
            for (c, &j) in self.e_idx.iter().enumerate() {
                let v = self.m_const[i * nx + j];
                le[r * ne + c] = v;
                if v != 0.0 {
                    bw = bw.max(r.abs_diff(c));
                }
            }
        }
        // Dense factorization of a banded matrix keeps the band (no fill outside it), so the
        // per-step solves below may loop over the band only.
        if !cholesky_in_place(&mut le, ne) {
            return Err(BeamError::MassNotPositiveDefinite);
        }
        self.le = le;
        self.bw = bw;
        self.w.y = vec![0.0; ne * nc];
        self.w.sc = vec![0.0; nc * nc];
        self.w.ze = vec![0.0; ne];
        self.w.zc = vec![0.0; nc];
        Ok(())
    }

    /// Solves M a = f (M in `w.m`, f in `w.rhs`) into `acc` by the Schur complement on the
    /// coupling dofs, hand-written because it exploits this model's structure (no crate does):
    ///
    /// ```text
    /// Y = L_E⁻¹ M_EC,  S = M_CC − Yᵀ Y = L_S L_Sᵀ,  z_E = L_E⁻¹ f_E,
    /// a_C = S⁻¹ (f_C − Yᵀ z_E),  a_E = L_E⁻ᵀ (z_E − Y a_C)
    /// ```
    ///
    /// with band-limited triangular solves against the constant L_E: O(nE · bw · nC) per call
    /// instead of the O(n³) dense factorization. False if S is not positive definite.
    fn solve(&mut self) -> bool {
        let (nx, ne, nc, bw) = (self.nx, self.e_idx.len(), self.c_idx.len(), self.bw);
        let (le, e_idx, c_idx) = (&self.le, &self.e_idx, &self.c_idx);
        let w = &mut self.w;
        let (m, f) = (&w.m, &w.rhs);
        // Y = L_E⁻¹ M_EC and z_E = L_E⁻¹ f_E by banded forward substitution.
        for r in 0..ne {
            let lo = r.saturating_sub(bw);
            let lrow = &le[r * ne..(r + 1) * ne];
            let inv = 1.0 / lrow[r];
            let mr = &m[e_idx[r] * nx..(e_idx[r] + 1) * nx];
            for c in 0..nc {
                let mut v = mr[c_idx[c]];
                for (k, lk) in (lo..r).zip(&lrow[lo..r]) {
                    v -= lk * w.y[k * nc + c];
                }
                w.y[r * nc + c] = v * inv;
            }
            let dot: f64 = lrow[lo..r]
                .iter()
                .zip(&w.ze[lo..r])
                .map(|(a, b)| a * b)
                .sum();
            w.ze[r] = (f[e_idx[r]] - dot) * inv;
        }
        // S = M_CC − Yᵀ Y and the reduced right-hand side f_C − Yᵀ z_E.
        for a in 0..nc {
            let ma = &m[c_idx[a] * nx..(c_idx[a] + 1) * nx];
            for b in 0..nc {
                let mut v = ma[c_idx[b]];
                for r in 0..ne {
                    v -= w.y[r * nc + a] * w.y[r * nc + b];
                }
                w.sc[a * nc + b] = v;
            }
            let mut v = f[c_idx[a]];
            for r in 0..ne {
                v -= w.y[r * nc + a] * w.ze[r];
            }
            w.zc[a] = v;
        }
        if !cholesky_in_place(&mut w.sc, nc) {
            return false;
        }
        cholesky_solve(&w.sc, nc, &mut w.zc);
        // a_E = L_E⁻ᵀ (z_E − Y a_C) by banded back substitution.
        for r in 0..ne {
            let mut v = w.ze[r];
            for c in 0..nc {
                v -= w.y[r * nc + c] * w.zc[c];
            }
            w.ze[r] = v;
        }
        for r in (0..ne).rev() {
            let hi = (r + bw + 1).min(ne);
            let mut v = w.ze[r];
            for k in r + 1..hi {
                v -= le[k * ne + r] * w.ze[k];
            }
            w.ze[r] = v / le[r * ne + r];
        }
        for (c, &i) in c_idx.iter().enumerate() {
            self.acc[i] = w.zc[c];
        }
        for (r, &i) in e_idx.iter().enumerate() {
            self.acc[i] = w.ze[r];
        }
        true
    }

    /// One classical RK4 step of `dt` seconds with motor torques `tau` (N·m, one per joint)
    /// held constant. Allocation-free. Reports instability (non-finite or |x|, |ẋ| > 1e6, or
    /// M not positive definite) naming the coordinate; the state is then left as it was.
    pub fn step(&mut self, dt: f64, tau: &[f64]) -> StepReport {
        assert_eq!(tau.len(), self.n, "one motor torque per joint");
        let nx = self.nx;
        self.x0.copy_from_slice(&self.x);
        self.v0.copy_from_slice(&self.v);
        self.kx.iter_mut().for_each(|a| *a = 0.0);
        self.kv.iter_mut().for_each(|a| *a = 0.0);
        let weights = [1.0, 2.0, 2.0, 1.0];
        let stage_dt = [0.0, 0.5 * dt, 0.5 * dt, dt];
        // Stage s evaluates at (x0 + c_s k_{s−1}x, v0 + c_s k_{s−1}v); xs, vs carry it.
        self.xs.copy_from_slice(&self.x0);
        self.vs.copy_from_slice(&self.v0);
        for s in 0..4 {
            if s > 0 {
                for i in 0..nx {
                    // xs, vs were set to the previous stage's derivative below.
                    let (dx, dv) = (self.xs[i], self.vs[i]);
                    self.xs[i] = self.x0[i] + stage_dt[s] * dx;
                    self.vs[i] = self.v0[i] + stage_dt[s] * dv;
                }
            }
            let xs = std::mem::take(&mut self.xs);
            let vs = std::mem::take(&mut self.vs);
            let ok = self.accel(&xs, &vs, tau);
            self.xs = xs;
            self.vs = vs;
            if !ok {
                return StepReport::Unstable {
                    t: self.t,
                    joint: String::new(),
                    what: "FFR mass matrix not positive definite".into(),
                };
            }
            for i in 0..nx {
                let dx = self.vs[i];
                let dv = self.acc[i];
                self.kx[i] += weights[s] * dx;
                self.kv[i] += weights[s] * dv;
                // Hand this stage's derivative to the next stage through xs, vs.
                self.xs[i] = dx;
                self.vs[i] = dv;
            }
        }
        for i in 0..nx {
            self.x[i] = self.x0[i] + dt / 6.0 * self.kx[i];
            self.v[i] = self.v0[i] + dt / 6.0 * self.kv[i];
        }
        for i in 0..nx {
            if !(self.x[i].is_finite()
                && self.v[i].is_finite()
                && self.x[i].abs() < DIVERGENCE
                && self.v[i].abs() < DIVERGENCE)
            {
                let what = format!(
                    "FFR coordinate {} diverged (x = {}, v = {})",
                    self.coordinate_name(i),
                    self.x[i],
                    self.v[i]
                );
                self.x.copy_from_slice(&self.x0);
                self.v.copy_from_slice(&self.v0);
                return StepReport::Unstable {
                    t: self.t,
                    joint: self.coordinate_name(i),
                    what,
                };
            }
        }
        self.t += dt;
        StepReport::Ok
    }

    /// Human-readable name of coordinate `i` ("q1", "link 2 node 3 w", "theta0", …).
    pub fn coordinate_name(&self, i: usize) -> String {
        if i < self.n {
            return format!("q{i}");
        }
        if i >= self.nx - self.n {
            return format!("theta{}", i - (self.nx - self.n));
        }
        for (k, l) in self.links.iter().enumerate() {
            if (l.eoff..l.eoff + l.ne).contains(&i) {
                let r = i - l.eoff;
                let what = if r.is_multiple_of(2) { "w" } else { "slope" };
                return format!("link {k} node {} {what}", r / 2 + 1);
            }
        }
        format!("x{i}")
    }

    /// Mass matrix M(x) at the current state (allocates; not for the inner loop).
    pub fn mass_matrix(&self) -> DMatrix<f64> {
        let mut a = self.clone();
        let (x, v) = (self.x.clone(), self.v.clone());
        a.assemble(&x, &v, &vec![0.0; self.n]);
        DMatrix::from_row_slice(self.nx, self.nx, &a.w.m)
    }

    /// Total mechanical energy, J: kinetic (beam, attached bodies, rotors) + elastic (beam
    /// strain, joint springs) + gravitational (−Σ m g·r). Allocates; not for the inner loop.
    pub fn energy(&self) -> f64 {
        let mut w = self.w.clone();
        let g = self.spec.gravity_m_s2;
        let (x, v) = (&self.x, &self.v);
        let mut e = 0.0;
        Self::visit(
            &self.links,
            self.n,
            self.nx,
            &self.spec.joints,
            x,
            v,
            &mut w,
            |p| {
                let (mut rd, mut om) = ([0.0, 0.0], 0.0);
                for a in 0..p.idx.len() {
                    let va = v[p.idx[a]];
                    rd[0] += p.jt[a][0] * va;
                    rd[1] += p.jt[a][1] * va;
                    om += p.jr[a] * va;
                }
                e += 0.5 * p.mass * (rd[0] * rd[0] + rd[1] * rd[1]) + 0.5 * p.inertia * om * om
                    - p.mass * (g[0] * p.r[0] + g[1] * p.r[1]);
            },
        );
        for l in &self.links {
            for (el, ke) in l.ke.iter().enumerate() {
                let mut u = [0.0; 4];
                for (a, ua) in u.iter_mut().enumerate() {
                    if let Some(gg) = l.dof(el, a) {
                        *ua = x[gg];
                    }
                }
                for a in 0..4 {
                    for b in 0..4 {
                        e += 0.5 * u[a] * ke[(a, b)] * u[b];
                    }
                }
            }
        }
        for (i, j) in self.spec.joints.iter().enumerate() {
            let d = x[self.nx - self.n + i] - x[i];
            e += 0.5 * j.stiffness_n_m_per_rad * d * d;
        }
        e
    }

    /// Linearized stiffness −∂(Q − b)/∂x at the current positions with ẋ = 0 and τ = 0, by
    /// central differences (exact up to round-off without gravity, where Q is linear in x),
    /// symmetrized.
    pub fn linearized_stiffness(&self) -> DMatrix<f64> {
        let mut a = self.clone();
        let nx = self.nx;
        let zero_v = vec![0.0; nx];
        let tau = vec![0.0; self.n];
        let mut k = DMatrix::<f64>::zeros(nx, nx);
        let mut xp = self.x.clone();
        for j in 0..nx {
            let h = 1e-6 * (1.0 + self.x[j].abs());
            xp[j] = self.x[j] + h;
            a.assemble(&xp, &zero_v, &tau);
            let fp = a.w.rhs.clone();
            xp[j] = self.x[j] - h;
            a.assemble(&xp, &zero_v, &tau);
            for i in 0..nx {
                k[(i, j)] = -(fp[i] - a.w.rhs[i]) / (2.0 * h);
            }
            xp[j] = self.x[j];
        }
        (&k + k.transpose()) * 0.5
    }

    /// Natural frequencies of the arm linearized about the current configuration (which must
    /// be an equilibrium, e.g. any rest pose without gravity), Hz, ascending; rigid-body modes
    /// (a free base joint has none: the rotor–link pair of joint 0 turns freely) read 0.
    pub fn linearized_frequencies_hz(&self) -> Result<Vec<f64>, BeamError> {
        let (lambda, _) = super::fe::generalized_symmetric_eigen(
            &self.mass_matrix(),
            &self.linearized_stiffness(),
        )?;
        Ok(lambda
            .iter()
            .map(|l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect())
    }

    /// Largest RK4 step that is linearly stable about the current configuration:
    /// 2√2 / ω_max (RK4's stability boundary on the imaginary axis), s.
    pub fn max_stable_dt(&self) -> Result<f64, BeamError> {
        let f = self.linearized_frequencies_hz()?;
        let wmax = 2.0 * std::f64::consts::PI * f.last().copied().unwrap_or(0.0);
        Ok(if wmax > 0.0 {
            2.0 * std::f64::consts::SQRT_2 / wmax
        } else {
            f64::INFINITY
        })
    }

    /// Number of equal RK4 substeps to split a step of `dt` seconds into so that each is at
    /// most half the linear stability limit [`FfrArm::max_stable_dt`] about the current
    /// configuration (≥ 1). Unresolved high FE modes are then damped by RK4, not amplified.
    pub fn substeps_for(&self, dt: f64) -> Result<usize, BeamError> {
        let lim = 0.5 * self.max_stable_dt()?;
        Ok(((dt / lim).ceil() as usize).max(1))
    }

    /// The beam model of link `i` alone (for comparisons with [`super::fe::BeamFe`]): its
    /// segments and mesh, left end as given, and the link's bodies as point masses (the hub at
    /// x = 0 — so pair it with a massless `LeftEnd::Hub { inertia_kg_m2: 0.0 }` or a clamp —,
    /// attachments, and the payload on the last link).
    pub fn link_beam(&self, i: usize, left: LeftEnd) -> Result<super::fe::BeamFe, BeamError> {
        let l = &self.spec.links[i];
        let mut masses = vec![PointMass {
            x_m: 0.0,
            mass_kg: l.hub_mass_kg,
            inertia_kg_m2: l.hub_inertia_kg_m2,
        }];
        masses.extend(l.point_masses.iter().copied());
        if i + 1 == self.n {
            masses.push(PointMass {
                x_m: self.links[i].length,
                mass_kg: self.spec.payload_mass_kg,
                inertia_kg_m2: self.spec.payload_inertia_kg_m2,
            });
        }
        super::fe::BeamFe::new(&l.segments, l.elements_per_segment, left, &masses)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (columns, ∂r/∂x, ∂angle/∂x, J̇ẋ, r) of one mass point.
    type Pt = (Vec<usize>, Vec<[f64; 2]>, Vec<f64>, [f64; 2], [f64; 2]);

    /// Jacobians, bias and position of every mass point (not the rotors) as the visitor
    /// reports them, in visit order.
    fn points(arm: &FfrArm, x: &[f64], v: &[f64]) -> Vec<Pt> {
        let mut w = arm.w.clone();
        let mut out = Vec::new();
        FfrArm::visit(
            &arm.links,
            arm.n,
            arm.nx,
            &arm.spec.joints,
            x,
            v,
            &mut w,
            |p| {
                // Rotors (mass 0) report no translational Jacobian: bodies with mass only.
                if p.mass > 0.0 {
                    out.push((p.idx.to_vec(), p.jt.to_vec(), p.jr.to_vec(), p.bias, p.r));
                }
            },
        );
        out
    }

    /// The Jacobians the equations of motion are built from equal the finite-difference
    /// derivatives of the point positions r(x) (and of the body angles), and the bias J̇ẋ
    /// equals the derivative of J ẋ along ẋ: M and b are those of the stated kinematics.
    #[test]
    fn jacobians_and_bias_match_finite_differences_of_the_kinematics() {
        let mut spec = FfrArmSpec::tflfj(3);
        spec.links[0].point_masses.push(PointMass {
            x_m: 0.2,
            mass_kg: 0.05,
            inertia_kg_m2: 1e-4,
        });
        let arm = FfrArm::new(spec).unwrap();
        let nx = arm.nx;
        // A bent, moving state (deflections of cm, slopes of 0.1 rad).
        let x: Vec<f64> = (0..nx)
            .map(|i| {
                0.3 * ((i as f64 * 1.7).sin()) * if (2..nx - 2).contains(&i) { 0.1 } else { 1.0 }
            })
            .collect();
        let v: Vec<f64> = (0..nx)
            .map(|i| 0.8 * (i as f64 * 0.9 + 0.3).cos())
            .collect();
        let base = points(&arm, &x, &v);
        let h = 1e-6;
        // Translational Jacobians against central differences of r(x); the angular Jacobians
        // (angle = φ_i + w′, linear in x) must not change with x.
        for k in 0..nx {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[k] += h;
            xm[k] -= h;
            let (pp, pm) = (points(&arm, &xp, &v), points(&arm, &xm, &v));
            for (p, (a, b)) in base.iter().zip(pp.iter().zip(&pm)) {
                let col = p.0.iter().position(|&c| c == k);
                let (jx, jy) = col.map_or((0.0, 0.0), |c| (p.1[c][0], p.1[c][1]));
                let fx = (a.4[0] - b.4[0]) / (2.0 * h);
                let fy = (a.4[1] - b.4[1]) / (2.0 * h);
                assert!(
                    (fx - jx).abs() < 1e-7 && (fy - jy).abs() < 1e-7,
                    "dr/dx{k}: ({fx}, {fy}) vs ({jx}, {jy}) at {:?} {:?}",
                    p.0,
                    p.1
                );
                // Angular Jacobians are constant (angles are linear in x).
                assert_eq!(a.2, p.2);
            }
        }
        // Bias: J̇ ẋ = d/dε [J(x + ε ẋ) ẋ] at ε = 0.
        let (mut xp, mut xm) = (x.clone(), x.clone());
        for i in 0..nx {
            xp[i] += h * v[i];
            xm[i] -= h * v[i];
        }
        let (pp, pm) = (points(&arm, &xp, &v), points(&arm, &xm, &v));
        let jv = |p: &Pt| {
            let mut s = [0.0; 2];
            for (c, &i) in p.0.iter().enumerate() {
                s[0] += p.1[c][0] * v[i];
                s[1] += p.1[c][1] * v[i];
            }
            s
        };
        for (p, (a, b)) in base.iter().zip(pp.iter().zip(&pm)) {
            let (ja, jb) = (jv(a), jv(b));
            for d in 0..2 {
                let fd = (ja[d] - jb[d]) / (2.0 * h);
                assert!(
                    (fd - p.3[d]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "bias {d}: {fd} vs {}",
                    p.3[d]
                );
            }
        }
        // The invariant assembly equals the point-by-point one (M and Q − b), with gravity.
        let mut a1 = arm.clone();
        a1.spec.gravity_m_s2 = [1.3, -9.81];
        let mut a2 = a1.clone();
        let tau = [0.2, -0.1];
        a1.assemble(&x, &v, &tau);
        a2.assemble_points(&x, &v, &tau);
        let dm =
            a1.w.m
                .iter()
                .zip(&a2.w.m)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
        let df =
            a1.w.rhs
                .iter()
                .zip(&a2.w.rhs)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
        let scale = a2.w.m.iter().map(|p| p.abs()).fold(0.0, f64::max);
        assert!(dm < 1e-13 * scale, "M differs by {dm:e} (scale {scale:e})");
        assert!(df < 1e-11, "Q − b differs by {df:e}");
        // The structured (Schur complement) solve equals a dense Cholesky solve of M a = f.
        assert!(a1.solve());
        let mut dense = a1.w.m.clone();
        let mut sol = a1.w.rhs.clone();
        assert!(cholesky_in_place(&mut dense, nx));
        cholesky_solve(&dense, nx, &mut sol);
        let da = a1
            .acc
            .iter()
            .zip(&sol)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        let sa = sol.iter().map(|p| p.abs()).fold(0.0, f64::max);
        assert!(da < 1e-9 * sa, "solve differs by {da:e} (scale {sa:e})");
        // The last point of link 1 (the payload) sits at the arm's tip.
        let tip = base.last().unwrap().4;
        let mut a2 = arm.clone();
        a2.set_state(&x, &v);
        let t = a2.tip_position();
        assert!((tip[0] - t[0]).abs() < 1e-14 && (tip[1] - t[1]).abs() < 1e-14);
    }
}
