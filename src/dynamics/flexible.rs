//! Assumed-modes flexible links in planar serial chains (thesis ch.6 and the
//! app.II TFLFJ listing), the evaluation path of [`super::compiled`] for models with
//! `<flexarm:flexible_link>` links.
//!
//! **Kinematics.** Link i is a frame turned by the absolute angle Φ_i about the common joint
//! axis, carrying an Euler–Bernoulli beam clamped at its origin along its x axis:
//! w_i(x, t) = Σ_j φ_ij(x) δ_ij(t) is the deflection normal to the beam in the plane. A
//! point at abscissa x of link i lies at
//!
//! ```text
//! p_i(x) = O_i + x e_i + (y + w_i(x)) n_i,   e_i = (cos Φ_i, sin Φ_i), n_i = (−sin Φ_i, cos Φ_i)
//! O_{i+1} = p_i(a_i),   Φ_{i+1} = Φ_i + γ_{i+1} + s_{i+1} q_{i+1} + w_i′(a_i)
//! ```
//!
//! (y = 0 on the beam; rigid parts may sit off the axis), with a_i the abscissa of joint i+1
//! (usually L_i), γ the constant frame offsets and s_j = ±1 the joint axis signs: the joint
//! frame rides the deflected tip of the previous link, its angle includes the tip slope (the
//! thesis' q2 relative to link 1's tip frame), and the foreshortening of the beam is neglected,
//! as in the thesis. Generalized coordinates: link rotations q, rotor rotations θ, modal
//! amplitudes δ (the [`super::compiled::BlockKind::ModalAmplitudes`] block).
//!
//! **Dynamics.** Every position is p = P_i(q, δ) s with the "shape vector"
//! s = [1, x, φ_i1(x) … φ_im(x), y] of the mass element and P_i = [O_i, e_i, δ_i1 n_i …
//! δ_im n_i, n_i] (2 × (m+3)), so all the link's mass enters through the modal integrals
//! S_i = ∫ s sᵀ dm (∫dm, ∫x dm, ∫x² dm, v_j = ∫ρA φ_j, w_j = ∫ρA x φ_j, ∫ρA φ_j φ_k, plus the
//! point masses and rigid parts), computed once by Gauss–Legendre quadrature. With the
//! partial velocities G_r = ∂P/∂ξ_r, d'Alembert's principle (equivalent to Lagrange's
//! equations for these holonomic coordinates) gives, without linearization,
//!
//! ```text
//! M_rs = Σ_i tr(G_r S_i G_sᵀ) + M_const,   b_r = Σ_i tr(G_r S_i Bᵀ) − Σ_i G_r S_i[:,0] · g
//! M(x) ẍ + b(x, ẋ) + K x = Q(τ)
//! ```
//!
//! with B the velocity part of P̈ (centripetal −Φ̇² e, Coriolis −2 Φ̇ δ̇ e, and those of the
//! earlier links through O), M_const the rotary inertias of rotors and of bodies fixed to the
//! beams (their angles are linear in the coordinates), K = diag(k joints) ⊕ ∫EI φ″φ″ dx.
//! Energy: T = ½ ẋᵀ M ẋ, V = ½ δᵀ K_δ δ + ½ Σ k (θ − q)² − Σ_i g·∫p dm.

#![allow(clippy::needless_range_loop)] // index loops over flat row-major buffers

use super::compiled::{Layout, PlanarFast};
use super::{DynamicsError, RotorCoupling};
use crate::model::Model;
use crate::model::flexible::{FlexibleLink, ShapeFamily};
use nalgebra::{Vector2, Vector3};

/// 5-point Gauss–Legendre nodes and weights on [−1, 1].
const GL5: [(f64, f64); 5] = [
    (0.0, 0.568_888_888_888_888_9),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

/// Quadrature panels along each beam (5 Gauss points each): the modal integrals of the
/// closed-form shapes converge to round-off well before this.
const PANELS: usize = 32;

/// One assumed mode shape φ(x) of a beam of length L, evaluable with its first two
/// derivatives.
#[derive(Debug, Clone)]
pub enum ModeShape {
    /// φ(x) = c · [C1 (cosh βx − cos βx) + C2 (sinh βx − sin βx)] (clamped at x = 0).
    Analytic {
        /// β, 1/m.
        beta: f64,
        /// C1, C2 (with the normalization folded in).
        c1: f64,
        /// See `c1`.
        c2: f64,
    },
    /// A finite-element mode shape (Hermite interpolation), scaled.
    Fe {
        /// The FE shape.
        shape: Box<super::beam::fe::ModeShape>,
        /// Scale factor.
        scale: f64,
    },
}

impl ModeShape {
    /// (φ(x), φ′(x), φ″(x)) in m⁰, 1/m, 1/m² per unit modal amplitude.
    pub fn eval(&self, x: f64) -> (f64, f64, f64) {
        match self {
            ModeShape::Analytic { beta, c1, c2 } => {
                let bx = beta * x;
                let (sh, ch) = (bx.sinh(), bx.cosh());
                let (s, c) = bx.sin_cos();
                (
                    c1 * (ch - c) + c2 * (sh - s),
                    beta * (c1 * (sh + s) + c2 * (ch - c)),
                    beta * beta * (c1 * (ch + c) + c2 * (sh + s)),
                )
            }
            ModeShape::Fe { shape, scale } => (
                scale * shape.elastic_w(x),
                scale * shape.elastic_slope(x),
                scale * shape.curvature(x),
            ),
        }
    }

    fn scaled(self, k: f64) -> ModeShape {
        match self {
            ModeShape::Analytic { beta, c1, c2 } => ModeShape::Analytic {
                beta,
                c1: c1 * k,
                c2: c2 * k,
            },
            ModeShape::Fe { shape, scale } => ModeShape::Fe {
                shape,
                scale: scale * k,
            },
        }
    }
}

/// Determinant of the tip boundary conditions of a clamped beam with a tip mass ratio
/// μ = M/(ρA L) and rotary inertia ratio j = J/(ρA L³), at λ = βL, scaled to O(1), and the
/// rows (r11, r12): EI φ″(L) = J ω² φ′(L), EI φ‴(L) = −M ω² φ(L).
fn clamped_mass_det(lam: f64, mu: f64, j: f64) -> (f64, f64, f64) {
    let (sh, ch) = (lam.sinh(), lam.cosh());
    let (s, c) = lam.sin_cos();
    let jl = j * lam.powi(3);
    let ml = mu * lam;
    let r11 = (ch + c) - jl * (sh + s);
    let r12 = (sh + s) - jl * (ch - c);
    let r21 = (sh - s) + ml * (ch - c);
    let r22 = (ch + c) + ml * (sh - s);
    let scale = ch * ch * (1.0 + jl) * (1.0 + ml);
    ((r11 * r22 - r12 * r21) / scale, r11, r12)
}

/// The first `count` eigenvalues λ_n = β_n L of a clamped beam with tip mass ratio `mu` and
/// rotary inertia ratio `j` (1 + cos λ cosh λ = 0 for μ = j = 0: 1.8751, 4.6941, 7.8548, …),
/// by a sign scan of the characteristic determinant and bisection.
pub fn clamped_mass_roots(mu: f64, j: f64, count: usize) -> Vec<f64> {
    let mut roots = Vec::with_capacity(count);
    let step = 0.005;
    let mut a = 1e-3;
    let mut fa = clamped_mass_det(a, mu, j).0;
    while roots.len() < count && a < 400.0 {
        let b = a + step;
        let fb = clamped_mass_det(b, mu, j).0;
        if fa == 0.0 || fa.signum() != fb.signum() {
            let (mut lo, mut hi, mut flo) = (a, b, fa);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                let fm = clamped_mass_det(mid, mu, j).0;
                if (fm < 0.0) == (flo < 0.0) && fm != 0.0 {
                    lo = mid;
                    flo = fm;
                } else {
                    hi = mid;
                }
                if hi - lo <= 1e-15 * hi {
                    break;
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        a = b;
        fa = fb;
    }
    roots
}

/// The end load a `clamped_mass` link carries: point mass (kg) and rotary inertia about
/// the tip (kg·m²): bodies fixed at x = L, everything outboard of a joint at x = L (links
/// straight, as the rigid shadow), and the rotor-side inertias J/N² of the outboard rotors;
/// no first-moment term (thesis app.II).
pub fn end_load(model: &Model, i: usize) -> (f64, f64) {
    let Some(f) = model.flexible_link(i) else {
        return (0.0, 0.0);
    };
    let tol = 1e-9 * (1.0 + f.length);
    let (mut m, mut j) = (0.0, 0.0);
    let normal = model.joints[i].axis.into_inner();
    for a in &f.attachments {
        if a.com.x >= f.length - tol {
            m += a.mass;
            j += normal.dot(&(a.inertia_com * normal));
        }
    }
    let q0 = vec![0.0; model.n_links()];
    for (c, cj) in model.joints.iter().enumerate() {
        if cj.parent != Some(i) || cj.origin.translation.vector.x < f.length - tol {
            continue;
        }
        j += model.outboard_inertia_about_axis(c, &q0);
        for b in 0..model.n_links() {
            if model.is_descendant(b, c) {
                m += model.bodies[b].inertia.mass;
                if let Some(r) = model.joints[b].rotor {
                    j += r.rotor_side_inertia();
                }
            }
        }
    }
    (m, j)
}

/// Point masses along beam `f` used for its `fe` shapes: the fixed bodies and the end load
/// of the joints on it, as (x m, mass kg, rotary inertia kg·m²).
fn point_loads(model: &Model, i: usize, f: &FlexibleLink) -> Vec<(f64, f64, f64)> {
    let tol = 1e-9 * (1.0 + f.length);
    let normal = model.joints[i].axis.into_inner();
    let mut out: Vec<(f64, f64, f64)> = f
        .attachments
        .iter()
        .filter(|a| a.com.x < f.length - tol)
        .map(|a| {
            (
                a.com.x.clamp(0.0, f.length),
                a.mass,
                normal.dot(&(a.inertia_com * normal)),
            )
        })
        .collect();
    let (m, j) = end_load(model, i);
    if m > 0.0 || j > 0.0 {
        out.push((f.length, m, j));
    }
    out
}

/// The assumed mode shapes of flexible link `i` of `model`, normalized so that
/// ∫ρAφ² + Σ (m φ(a)² + J φ′(a)²) = ρA L over the point loads the family includes (the
/// thesis' normalization), with φ(L) > 0.
pub fn mode_shapes(model: &Model, i: usize) -> Result<Vec<ModeShape>, DynamicsError> {
    let Some(f) = model.flexible_link(i) else {
        return Ok(Vec::new());
    };
    let (shapes, loads): (Vec<ModeShape>, Vec<(f64, f64, f64)>) = match f.shapes {
        ShapeFamily::ClampedFree | ShapeFamily::ClampedMass => {
            let (m, j) = if f.shapes == ShapeFamily::ClampedMass {
                end_load(model, i)
            } else {
                (0.0, 0.0)
            };
            let mb = f.beam_mass();
            let (mu, jr) = (m / mb, j / (mb * f.length * f.length));
            let roots = clamped_mass_roots(mu, jr, f.modes);
            if roots.len() < f.modes {
                return Err(DynamicsError::Unsupported {
                    element: "link",
                    name: model.bodies[i].link.clone(),
                    reason: format!(
                        "found only {} of {} clamped-mass eigenvalues",
                        roots.len(),
                        f.modes
                    ),
                });
            }
            let shapes = roots
                .iter()
                .map(|&lam| {
                    let (_, r11, r12) = clamped_mass_det(lam, mu, jr);
                    // (C1, C2) ⟂ row 1; scale by 1/cosh λ to keep them O(1).
                    let k = 1.0 / lam.cosh();
                    ModeShape::Analytic {
                        beta: lam / f.length,
                        c1: r12 * k,
                        c2: -r11 * k,
                    }
                })
                .collect();
            (shapes, vec![(f.length, m, j)])
        }
        ShapeFamily::Fe => {
            use super::beam::fe::{BeamFe, LeftEnd, PointMass};
            let loads = point_loads(model, i, f);
            let masses: Vec<PointMass> = loads
                .iter()
                .map(|&(x, m, j)| PointMass {
                    x_m: x,
                    mass_kg: m,
                    inertia_kg_m2: j,
                })
                .collect();
            let fe = BeamFe::uniform(
                f.length,
                f.ei,
                f.rho_a,
                f.fe_elements,
                LeftEnd::Clamped,
                &masses,
            )
            .map_err(|e| DynamicsError::Unsupported {
                element: "link",
                name: model.bodies[i].link.clone(),
                reason: format!("FE beam: {e}"),
            })?;
            let modes = fe.modes(f.modes).map_err(|e| DynamicsError::Unsupported {
                element: "link",
                name: model.bodies[i].link.clone(),
                reason: format!("FE modes: {e}"),
            })?;
            let shapes = modes
                .shapes
                .into_iter()
                .map(|s| ModeShape::Fe {
                    shape: Box::new(s),
                    scale: 1.0,
                })
                .collect();
            (shapes, loads)
        }
    };
    let panels = match f.shapes {
        ShapeFamily::Fe => f.fe_elements * PANELS.div_ceil(f.fe_elements),
        _ => PANELS,
    };
    let mut out = Vec::with_capacity(shapes.len());
    for sh in shapes {
        let mut norm = 0.0;
        quadrature(f.length, panels, |x, w| {
            let p = sh.eval(x).0;
            norm += w * f.rho_a * p * p;
        });
        for &(x, m, j) in &loads {
            let (p, d, _) = sh.eval(x);
            norm += m * p * p + j * d * d;
        }
        let mut k = (f.beam_mass() / norm).sqrt();
        if sh.eval(f.length).0 < 0.0 {
            k = -k;
        }
        out.push(sh.scaled(k));
    }
    Ok(out)
}

/// Composite Gauss–Legendre quadrature over [0, L]: calls `f(x, weight)`.
fn quadrature(length: f64, panels: usize, mut f: impl FnMut(f64, f64)) {
    let h = length / panels as f64;
    for p in 0..panels {
        let mid = (p as f64 + 0.5) * h;
        for &(t, w) in &GL5 {
            f(mid + 0.5 * h * t, 0.5 * h * w);
        }
    }
}

/// Natural frequencies (Hz) of a clamped uniform beam with tip mass ratio μ and rotary
/// inertia ratio j: f_n = λ_n² √(EI/(ρA L⁴)) / 2π.
pub fn clamped_frequencies_hz(f: &FlexibleLink, m_tip: f64, j_tip: f64, count: usize) -> Vec<f64> {
    let mb = f.beam_mass();
    let roots = clamped_mass_roots(m_tip / mb, j_tip / (mb * f.length * f.length), count);
    let c = (f.ei / (f.rho_a * f.length.powi(4))).sqrt() / (2.0 * std::f64::consts::PI);
    roots.iter().map(|l| l * l * c).collect()
}

/// Precomputed data of one link of the chain (rigid links have m = 0).
#[derive(Debug, Clone)]
pub struct FlexLinkData {
    /// Number of modes.
    pub m: usize,
    /// Columns of P: m + 3.
    pub nc: usize,
    /// ξ index of the first modal amplitude.
    pub d0: usize,
    /// Modal integrals S = ∫ s sᵀ dm, nc × nc, row-major (kg, kg·m, kg·m²).
    pub s: Vec<f64>,
    /// Shape vector of the next joint's origin.
    pub sj: Vec<f64>,
    /// Tip slope coefficients φ′_j at the next joint (rad per unit amplitude).
    pub slope_j: Vec<f64>,
    /// Modal stiffness ∫EI φ″_j φ″_k dx, m × m, row-major, N·m (per unit amplitude²).
    pub k: Vec<f64>,
    /// Modal damping β K_δ, m × m, N·m·s.
    pub d: Vec<f64>,
    /// φ_j(L), φ′_j(L) at the beam tip.
    pub tip: Vec<(f64, f64)>,
    /// Beam length L (m); 0 for rigid links.
    pub length: f64,
    /// The mode shapes.
    pub shapes: Vec<ModeShape>,
}

/// The assumed-modes chain: everything `flex_mass_and_bias` needs, built once.
#[derive(Debug, Clone)]
pub struct FlexChain {
    /// Number of links.
    pub n: usize,
    /// Number of (q, δ) coordinates ξ = [q; δ].
    pub nxi: usize,
    /// Largest nc.
    pub ncmax: usize,
    /// Per link.
    pub links: Vec<FlexLinkData>,
    /// Angle coefficients: Φ_i = Φ0_i + Σ_r a\[i\]\[r\] ξ_r, n × nxi row-major.
    pub a: Vec<f64>,
    /// Φ0_i, rad.
    pub phi0: Vec<f64>,
    /// ξ index → x index.
    pub xi_x: Vec<usize>,
    /// ξ indices that move link i (q_k, k ≤ i, and the amplitudes of links ≤ i).
    pub active: Vec<Vec<usize>>,
    /// In-plane world basis and normal.
    pub e1: Vector3<f64>,
    /// See `e1`.
    pub e2: Vector3<f64>,
    /// The common joint axis (world).
    pub normal: Vector3<f64>,
    /// World position of joint 0's origin, m.
    pub origin: Vector3<f64>,
    /// Rotary inertias with constant angle coefficients: (J kg·m², ξ coefficients).
    rotary: Vec<(f64, Vec<f64>)>,
    /// Body rotations at q = 0 and the in-plane axes (u along the beam, v = normal × u).
    rot0: Vec<nalgebra::UnitQuaternion<f64>>,
    axes: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// A point fixed to a link of the chain (riding the beam at abscissa x when the link is
/// flexible), for positions of the deflected arm: [`FlexChain::point`].
#[derive(Debug, Clone, PartialEq)]
pub struct FlexPoint {
    /// Link (body) index.
    pub link: usize,
    /// Abscissa along the link's beam axis, m.
    pub x: f64,
    /// Lateral offset in the plane, m.
    pub y: f64,
    /// Out-of-plane coordinate along the joint axis (constant), m.
    pub z: f64,
    /// φ_j(x) of the link's modes.
    phi: Vec<f64>,
}

impl FlexChain {
    /// Builds the chain of `model` (a planar serial chain, `planar` its parameters) with the
    /// coordinate layout `layout`.
    pub(crate) fn new(
        model: &Model,
        planar: &PlanarFast,
        layout: &Layout,
    ) -> Result<FlexChain, DynamicsError> {
        let n = model.n_links();
        let nd: usize = (0..n)
            .map(|i| model.flexible_link(i).map_or(0, |f| f.modes))
            .sum();
        let nxi = n + nd;
        let mut xi_x: Vec<usize> = (0..n).collect();
        for i in 0..n {
            let (start, len) = layout.modal[i];
            xi_x.extend(start..start + len);
        }
        let q0 = vec![0.0; n];
        let poses = model.body_poses(&q0);
        let nrm = planar.e1.cross(&planar.e2);
        let (e1, e2) = (planar.e1, planar.e2);
        let mut links = Vec::with_capacity(n);
        let mut phi0 = Vec::with_capacity(n);
        let mut frames: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(n);
        let mut d0 = n;
        // (link, J kg·m², slope coefficients (ξ index, φ′)) of the bodies fixed to beams.
        type Rotary = (usize, f64, Vec<(usize, f64)>);
        let mut rotary_local: Vec<Rotary> = Vec::new();
        for i in 0..n {
            let rot = poses[i].rotation;
            let bx = rot * Vector3::x();
            let mut u = bx - nrm * nrm.dot(&bx);
            if u.norm() < 1e-6 {
                let by = rot * Vector3::y();
                u = by - nrm * nrm.dot(&by);
            }
            let u = u.normalize();
            let v = nrm.cross(&u);
            phi0.push(u.dot(&e2).atan2(u.dot(&e1)));
            frames.push((u, v));
            // Local (x, y) of a body-frame point.
            let local = |p: &Vector3<f64>| {
                let w = rot * p;
                Vector2::new(w.dot(&u), w.dot(&v))
            };
            let flex = model.flexible_link(i);
            let shapes = mode_shapes(model, i)?;
            let m = shapes.len();
            let nc = m + 3;
            let yc = nc - 1;
            let mut s = vec![0.0; nc * nc];
            let add_point = |sv: &[f64], mass: f64, s: &mut Vec<f64>| {
                for a in 0..nc {
                    for b in 0..nc {
                        s[a * nc + b] += mass * sv[a] * sv[b];
                    }
                }
            };
            let planar_j = |inr: &crate::model::Inertia| {
                let nb = rot.inverse() * nrm;
                nb.dot(&(inr.inertia_com * nb))
            };
            let shape_vec = |x: f64, y: f64, modal: bool| -> Vec<f64> {
                let mut sv = vec![0.0; nc];
                sv[0] = 1.0;
                sv[1] = x;
                if modal {
                    for (j, sh) in shapes.iter().enumerate() {
                        sv[2 + j] = sh.eval(x).0;
                    }
                }
                sv[yc] = y;
                sv
            };
            // Rigid parts turning with the link frame.
            let rigid = match flex {
                Some(f) => f.root,
                None => model.bodies[i].inertia,
            };
            if rigid.mass > 0.0 || rigid.inertia_com.norm() > 0.0 {
                let c = local(&rigid.com);
                add_point(&shape_vec(c.x, c.y, false), rigid.mass, &mut s);
                let jz = planar_j(&rigid);
                s[nc + 1] += 0.5 * jz;
                s[yc * nc + yc] += 0.5 * jz;
            }
            let mut kmat = vec![0.0; m * m];
            let mut dmat = vec![0.0; m * m];
            let mut tip = Vec::new();
            let mut length = 0.0;
            if let Some(f) = flex {
                length = f.length;
                // The beam: ∫ ρA s sᵀ dx and ∫ EI φ″ φ″ dx.
                let panels = match f.shapes {
                    ShapeFamily::Fe => f.fe_elements * PANELS.div_ceil(f.fe_elements),
                    _ => PANELS,
                };
                let mut sv = vec![0.0; nc];
                let mut dd = vec![0.0; m];
                quadrature(f.length, panels, |x, w| {
                    sv[0] = 1.0;
                    sv[1] = x;
                    for (j, sh) in shapes.iter().enumerate() {
                        let (p, _, c) = sh.eval(x);
                        sv[2 + j] = p;
                        dd[j] = c;
                    }
                    sv[yc] = 0.0;
                    for a in 0..nc {
                        for b in 0..nc {
                            s[a * nc + b] += w * f.rho_a * sv[a] * sv[b];
                        }
                    }
                    for a in 0..m {
                        for b in 0..m {
                            kmat[a * m + b] += w * f.ei * dd[a] * dd[b];
                        }
                    }
                });
                for a in 0..m * m {
                    dmat[a] = f.stiffness_damping * kmat[a];
                }
                // Bodies fixed to the beam ride it at their centre of mass.
                for at in &f.attachments {
                    let c = local(&at.com);
                    add_point(&shape_vec(c.x, 0.0, true), at.mass, &mut s);
                    let jz = planar_j(at);
                    if jz > 0.0 {
                        let slopes: Vec<(usize, f64)> = shapes
                            .iter()
                            .enumerate()
                            .map(|(j, sh)| (d0 + j, sh.eval(c.x).1))
                            .collect();
                        rotary_local.push((i, jz, slopes));
                    }
                }
                tip = shapes
                    .iter()
                    .map(|sh| {
                        let (p, d, _) = sh.eval(f.length);
                        (p, d)
                    })
                    .collect();
            }
            // The next joint's origin.
            let (sj, slope_j) = match model.joints.iter().position(|j| j.parent == Some(i)) {
                Some(c) => {
                    let o = model.joints[c].origin.translation.vector;
                    let l = local(&o);
                    let sj = shape_vec(l.x, if flex.is_some() { 0.0 } else { l.y }, true);
                    let sl = shapes.iter().map(|sh| sh.eval(l.x).1).collect();
                    (sj, sl)
                }
                None => (shape_vec(0.0, 0.0, false), vec![0.0; m]),
            };
            links.push(FlexLinkData {
                m,
                nc,
                d0,
                s,
                sj,
                slope_j,
                k: kmat,
                d: dmat,
                tip,
                length,
                shapes,
            });
            d0 += m;
        }
        // Angle coefficients.
        let mut a = vec![0.0; n * nxi];
        for i in 0..n {
            if i > 0 {
                for r in 0..nxi {
                    a[i * nxi + r] = a[(i - 1) * nxi + r];
                }
                let prev = &links[i - 1];
                for j in 0..prev.m {
                    a[i * nxi + prev.d0 + j] += prev.slope_j[j];
                }
            }
            a[i * nxi + i] += planar.sign[i];
        }
        let active = (0..n)
            .map(|i| {
                let mut v: Vec<usize> = (0..=i).collect();
                for l in &links[..=i] {
                    v.extend(l.d0..l.d0 + l.m);
                }
                v
            })
            .collect();
        let rotary = rotary_local
            .into_iter()
            .map(|(i, jz, slopes)| {
                let mut c: Vec<f64> = a[i * nxi..(i + 1) * nxi].to_vec();
                for (r, s) in slopes {
                    c[r] += s;
                }
                (jz, c)
            })
            .collect();
        let ncmax = links.iter().map(|l| l.nc).max().unwrap_or(3);
        let origin = poses[0].translation.vector;
        let rot0 = poses.iter().map(|p| p.rotation).collect();
        Ok(FlexChain {
            n,
            nxi,
            ncmax,
            links,
            a,
            phi0,
            xi_x,
            active,
            e1,
            e2,
            normal: nrm,
            origin,
            rotary,
            rot0,
            axes: frames,
        })
    }

    /// The chain of `model` when it has flexible links (`Ok(None)` for a rigid model).
    pub fn of_model(model: &Model) -> Result<Option<FlexChain>, DynamicsError> {
        if !model.has_flexible_links() {
            return Ok(None);
        }
        let planar = super::compiled::planar_params(model)?;
        FlexChain::new(model, &planar, &Layout::of(model)).map(Some)
    }

    /// The point of link `link` at body-frame position `p` (m).
    pub fn body_point(&self, model: &Model, link: usize, p: &Vector3<f64>) -> FlexPoint {
        let q0 = vec![0.0; self.n];
        let poses = model.body_poses(&q0);
        let w = self.rot0[link] * p;
        let (u, v) = self.axes[link];
        let world0 = poses[link].translation.vector + w;
        let l = &self.links[link];
        let x = w.dot(&u);
        FlexPoint {
            link,
            x,
            y: w.dot(&v),
            z: self.normal.dot(&world0),
            phi: l.shapes.iter().map(|sh| sh.eval(x).0).collect(),
        }
    }

    /// The point of URDF frame `frame` (`None` for a frame on the base).
    pub fn frame_point(&self, model: &Model, frame: usize) -> Option<FlexPoint> {
        let f = &model.frames[frame];
        let b = f.body?;
        Some(self.body_point(model, b, &f.offset.translation.vector))
    }

    /// The beam tip of the last link (its frame origin when it is rigid): the arm's tip.
    pub fn arm_tip(&self, model: &Model) -> FlexPoint {
        let last = self.n - 1;
        let l = &self.links[last];
        self.body_point(model, last, &Vector3::new(l.length, 0.0, 0.0))
    }

    /// World position (m) of point `p` at coordinates `x` (layout order); with `shadow`, of
    /// the rigid shadow arm (every modal amplitude taken as 0, same q). Allocates nothing.
    pub fn point(&self, x: &[f64], p: &FlexPoint, shadow: bool) -> Vector3<f64> {
        let mut o = Vector2::zeros();
        let amp = |r: usize| if shadow { 0.0 } else { x[self.xi_x[r]] };
        let mut pos = o;
        for i in 0..=p.link.min(self.n - 1) {
            let l = &self.links[i];
            let mut phi = self.phi0[i];
            for r in 0..self.nxi {
                let c = self.a[i * self.nxi + r];
                if c != 0.0 {
                    phi += c * if r < self.n { x[self.xi_x[r]] } else { amp(r) };
                }
            }
            let (sn, cs) = phi.sin_cos();
            let e = Vector2::new(cs, sn);
            let nv = Vector2::new(-sn, cs);
            if i == p.link {
                let mut w = p.y;
                for j in 0..l.m {
                    w += p.phi[j] * amp(l.d0 + j);
                }
                pos = o + e * p.x + nv * w;
            } else {
                let mut w = l.sj[l.nc - 1];
                for j in 0..l.m {
                    w += l.sj[2 + j] * amp(l.d0 + j);
                }
                o += e * l.sj[1] + nv * w;
            }
        }
        let base = self.origin - self.normal * self.normal.dot(&self.origin);
        base + self.e1 * pos.x + self.e2 * pos.y + self.normal * p.z
    }

    /// The constant part of M (row-major n_x × n_x): rotors (by variant, as in the rigid
    /// planar path, with the carrier's angle including its tip slope) and the rotary inertia
    /// of the bodies fixed to the beams.
    pub(crate) fn constant_mass(
        &self,
        model: &Model,
        planar: &PlanarFast,
        variant: RotorCoupling,
        layout: &Layout,
    ) -> Vec<f64> {
        let nx = layout.n_x;
        let mut mc = vec![0.0; nx * nx];
        let add = |j: f64, bv: &[f64], mc: &mut Vec<f64>| {
            for a in 0..nx {
                if bv[a] == 0.0 {
                    continue;
                }
                for b in 0..nx {
                    mc[a * nx + b] += j * bv[a] * bv[b];
                }
            }
        };
        for (jz, c) in &self.rotary {
            let mut bv = vec![0.0; nx];
            for (r, &cr) in c.iter().enumerate() {
                bv[self.xi_x[r]] += cr;
            }
            add(*jz, &bv, &mut mc);
        }
        for (i, jt) in model.joints.iter().enumerate() {
            let Some(r) = jt.rotor else { continue };
            if r.inertia <= 0.0 {
                continue;
            }
            let dof = layout.joints[i].actuated;
            let gear = match variant {
                RotorCoupling::Reduced => {
                    mc[dof * nx + dof] += r.inertia;
                    continue;
                }
                RotorCoupling::Full => r.gear_ratio,
                RotorCoupling::Thesis => 1.0,
            };
            let mut bv = vec![0.0; nx];
            // Carrier tip-frame angle rate: Φ̇_i − s_i q̇_i.
            for rr in 0..self.nxi {
                let mut c = self.a[i * self.nxi + rr];
                if rr == i {
                    c -= planar.sign[i];
                }
                bv[self.xi_x[rr]] += c;
            }
            bv[dof] += planar.sign[i] * gear;
            add(r.inertia / (gear * gear), &bv, &mut mc);
        }
        mc
    }

    /// Scratch sizes: (G and H: nxi × 2 × ncmax, B: 2 × ncmax, dO: nxi × 2).
    pub(crate) fn work(&self) -> FlexWork {
        FlexWork {
            g: vec![0.0; self.nxi * 2 * self.ncmax],
            h: vec![0.0; self.nxi * 2 * self.ncmax],
            b: vec![0.0; 2 * self.ncmax],
            d_o: vec![0.0; self.nxi * 2],
            xi: vec![0.0; self.nxi],
            xid: vec![0.0; self.nxi],
            mxi: vec![0.0; self.nxi * self.nxi],
            bxi: vec![0.0; self.nxi],
        }
    }

    /// Modal elastic and damping forces: f_δ −= K_δ δ + D_δ δ̇ (N·m per unit amplitude).
    pub fn elastic_forces(&self, x: &[f64], v: &[f64], f: &mut [f64]) {
        for l in &self.links {
            for a in 0..l.m {
                let ia = self.xi_x[l.d0 + a];
                let mut s = 0.0;
                for b in 0..l.m {
                    let ib = self.xi_x[l.d0 + b];
                    s += l.k[a * l.m + b] * x[ib] + l.d[a * l.m + b] * v[ib];
                }
                f[ia] -= s;
            }
        }
    }

    /// Elastic energy of the beams ½ δᵀ K_δ δ, J.
    pub fn beam_energy(&self, x: &[f64]) -> f64 {
        let mut e = 0.0;
        for l in &self.links {
            for a in 0..l.m {
                for b in 0..l.m {
                    e += 0.5 * l.k[a * l.m + b] * x[self.xi_x[l.d0 + a]] * x[self.xi_x[l.d0 + b]];
                }
            }
        }
        e
    }

    /// Link frame angles Φ_i (rad) and origins O_i (m, in-plane, relative to joint 0) at x;
    /// `f(i, Φ_i, O_i)` is called per link, and the returned value is the in-plane position
    /// of the last link's beam tip (or of its frame origin for a rigid last link).
    pub fn walk(&self, x: &[f64], mut f: impl FnMut(usize, f64, Vector2<f64>)) -> Vector2<f64> {
        let mut o = Vector2::zeros();
        let mut tip = o;
        for i in 0..self.n {
            let l = &self.links[i];
            let mut phi = self.phi0[i];
            for r in 0..self.nxi {
                phi += self.a[i * self.nxi + r] * x[self.xi_x[r]];
            }
            f(i, phi, o);
            let (sn, cs) = phi.sin_cos();
            let e = Vector2::new(cs, sn);
            let nv = Vector2::new(-sn, cs);
            let point = |sv: &[f64]| {
                let mut p = o + e * sv[1] + nv * sv[l.nc - 1];
                for j in 0..l.m {
                    p += nv * (x[self.xi_x[l.d0 + j]] * sv[2 + j]);
                }
                p
            };
            tip = if l.m > 0 {
                let mut sv = vec![0.0; l.nc];
                sv[0] = 1.0;
                sv[1] = l.length;
                for j in 0..l.m {
                    sv[2 + j] = l.tip[j].0;
                }
                point(&sv)
            } else {
                o
            };
            o = point(&l.sj);
        }
        tip
    }

    /// Gravity potential −Σ_i g·∫p dm, J (g in the base frame, m/s²).
    pub fn gravity_energy(&self, x: &[f64], g: &Vector3<f64>) -> f64 {
        let gv = Vector2::new(g.dot(&self.e1), g.dot(&self.e2));
        if gv.norm() == 0.0 {
            return 0.0;
        }
        let mut v = 0.0;
        self.walk(x, |i, phi, o| {
            let l = &self.links[i];
            let (sn, cs) = phi.sin_cos();
            let e = Vector2::new(cs, sn);
            let nv = Vector2::new(-sn, cs);
            // ∫ p dm = Σ_a P[:, a] S[a][0]
            let mut p = o * l.s[0] + e * l.s[l.nc] + nv * l.s[(l.nc - 1) * l.nc];
            for j in 0..l.m {
                p += nv * (x[self.xi_x[l.d0 + j]] * l.s[(2 + j) * l.nc]);
            }
            v -= gv.dot(&p);
        });
        v
    }

    /// Tip deflection w_i(L_i) (m) and tip slope w_i′(L_i) (rad) of link i, relative to its
    /// rigid shadow (the root tangent); zeros for a rigid link.
    pub fn tip_deflection(&self, i: usize, x: &[f64]) -> (f64, f64) {
        let l = &self.links[i];
        let (mut w, mut s) = (0.0, 0.0);
        for j in 0..l.m {
            let d = x[self.xi_x[l.d0 + j]];
            w += l.tip[j].0 * d;
            s += l.tip[j].1 * d;
        }
        (w, s)
    }
}

/// Scratch of `flex_mass_and_bias`.
#[derive(Debug, Clone, Default)]
pub struct FlexWork {
    g: Vec<f64>,
    h: Vec<f64>,
    b: Vec<f64>,
    d_o: Vec<f64>,
    xi: Vec<f64>,
    xid: Vec<f64>,
    mxi: Vec<f64>,
    bxi: Vec<f64>,
}

/// M(x) and b(x, ẋ) of the assumed-modes chain (module docs) into `mass` (n_x × n_x,
/// row-major, starting from `mass_const`) and `bias`. Allocates nothing.
#[allow(clippy::too_many_arguments)]
pub(crate) fn flex_mass_and_bias(
    c: &FlexChain,
    w: &mut FlexWork,
    x: &[f64],
    v: &[f64],
    g: &Vector3<f64>,
    nx: usize,
    mass_const: &[f64],
    mass: &mut [f64],
    bias: &mut [f64],
) {
    let nxi = c.nxi;
    let ncm = c.ncmax;
    for r in 0..nxi {
        w.xi[r] = x[c.xi_x[r]];
        w.xid[r] = v[c.xi_x[r]];
    }
    let (gx, gy) = (g.dot(&c.e1), g.dot(&c.e2));
    w.d_o.fill(0.0);
    w.mxi.fill(0.0);
    w.bxi.fill(0.0);
    let (mut box_, mut boy) = (0.0, 0.0);
    // G_r[a] (2-vector) at g[(r * ncm + a) * 2 ..]; same for H; B[a] at b[a * 2 ..].
    for i in 0..c.n {
        let l = &c.links[i];
        let (nc, m) = (l.nc, l.m);
        let yc = nc - 1;
        let arow = &c.a[i * nxi..(i + 1) * nxi];
        let act = &c.active[i];
        let mut phi = c.phi0[i];
        let mut om = 0.0;
        for &r in act {
            phi += arow[r] * w.xi[r];
            om += arow[r] * w.xid[r];
        }
        let (sn, cs) = phi.sin_cos();
        let (ex, ey, nvx, nvy) = (cs, sn, -sn, cs);
        let om2 = om * om;
        // B: velocity part of P̈.
        w.b[0] = box_;
        w.b[1] = boy;
        w.b[2] = -om2 * ex;
        w.b[3] = -om2 * ey;
        for j in 0..m {
            let d = w.xi[l.d0 + j];
            let dd = w.xid[l.d0 + j];
            w.b[2 * (2 + j)] = -om2 * d * nvx - 2.0 * om * dd * ex;
            w.b[2 * (2 + j) + 1] = -om2 * d * nvy - 2.0 * om * dd * ey;
        }
        w.b[2 * yc] = -om2 * nvx;
        w.b[2 * yc + 1] = -om2 * nvy;
        // G_r.
        for &r in act {
            let ar = arow[r];
            let gr = &mut w.g[r * ncm * 2..(r * ncm + nc) * 2];
            gr[0] = w.d_o[2 * r];
            gr[1] = w.d_o[2 * r + 1];
            gr[2] = ar * nvx;
            gr[3] = ar * nvy;
            for j in 0..m {
                let d = w.xi[l.d0 + j];
                let (mut gx_, mut gy_) = (-ar * d * ex, -ar * d * ey);
                if r == l.d0 + j {
                    gx_ += nvx;
                    gy_ += nvy;
                }
                gr[2 * (2 + j)] = gx_;
                gr[2 * (2 + j) + 1] = gy_;
            }
            gr[2 * yc] = -ar * ex;
            gr[2 * yc + 1] = -ar * ey;
        }
        // H_r = G_r S, then M and b.
        for &r in act {
            for bcol in 0..nc {
                let (mut hx, mut hy) = (0.0, 0.0);
                for acol in 0..nc {
                    let sab = l.s[acol * nc + bcol];
                    hx += w.g[(r * ncm + acol) * 2] * sab;
                    hy += w.g[(r * ncm + acol) * 2 + 1] * sab;
                }
                w.h[(r * ncm + bcol) * 2] = hx;
                w.h[(r * ncm + bcol) * 2 + 1] = hy;
            }
            let mut br = 0.0;
            for bcol in 0..nc {
                br += w.h[(r * ncm + bcol) * 2] * w.b[2 * bcol]
                    + w.h[(r * ncm + bcol) * 2 + 1] * w.b[2 * bcol + 1];
            }
            br -= w.h[r * ncm * 2] * gx + w.h[r * ncm * 2 + 1] * gy;
            w.bxi[r] += br;
            for &s in act {
                if s > r {
                    continue;
                }
                let mut mrs = 0.0;
                for bcol in 0..nc {
                    mrs += w.h[(r * ncm + bcol) * 2] * w.g[(s * ncm + bcol) * 2]
                        + w.h[(r * ncm + bcol) * 2 + 1] * w.g[(s * ncm + bcol) * 2 + 1];
                }
                w.mxi[r * nxi + s] += mrs;
            }
        }
        // The next link's origin: dO = G_r s_J, B_O = B s_J.
        if i + 1 < c.n {
            for &r in act {
                let (mut ox, mut oy) = (0.0, 0.0);
                for acol in 0..nc {
                    ox += w.g[(r * ncm + acol) * 2] * l.sj[acol];
                    oy += w.g[(r * ncm + acol) * 2 + 1] * l.sj[acol];
                }
                w.d_o[2 * r] = ox;
                w.d_o[2 * r + 1] = oy;
            }
            let (mut ox, mut oy) = (0.0, 0.0);
            for acol in 0..nc {
                ox += w.b[2 * acol] * l.sj[acol];
                oy += w.b[2 * acol + 1] * l.sj[acol];
            }
            box_ = ox;
            boy = oy;
        }
    }
    mass.copy_from_slice(mass_const);
    bias.fill(0.0);
    for r in 0..nxi {
        let xr = c.xi_x[r];
        bias[xr] = w.bxi[r];
        for s in 0..=r {
            let xs = c.xi_x[s];
            let mrs = w.mxi[r * nxi + s];
            mass[xr * nx + xs] += mrs;
            if xs != xr {
                mass[xs * nx + xr] += mrs;
            }
        }
    }
}

/// The finite-element reference arm ([`super::beam::ffr`]) of the same physical arm as
/// `model`, with `elements` Hermite elements per link: every link flexible, every joint
/// compliant with a direct-drive rotor (the FFR model's `thesis`-form rotors), the joints at
/// the beam tips with aligned frames, rigid parts at the link roots (hubs) or on the beam axis
/// (point masses). Errors say what the FE model cannot represent.
pub fn ffr_spec(
    model: &Model,
    elements: usize,
) -> Result<super::beam::ffr::FfrArmSpec, DynamicsError> {
    use super::beam::fe::{BeamSegment, PointMass};
    use super::beam::ffr::{FfrArmSpec, FfrJoint, FfrLink};
    let planar = super::compiled::planar_params(model)?;
    let joint = |name: &str, reason: &str| DynamicsError::Unsupported {
        element: "joint",
        name: name.to_string(),
        reason: reason.to_string(),
    };
    let n = model.n_links();
    let q0 = vec![0.0; n];
    let poses = model.body_poses(&q0);
    let mut links = Vec::with_capacity(n);
    let mut joints = Vec::with_capacity(n);
    for i in 0..n {
        let name = &model.bodies[i].link;
        let f = model
            .flexible_link(i)
            .ok_or_else(|| DynamicsError::Unsupported {
                element: "link",
                name: name.clone(),
                reason: "is rigid: the FE reference needs every link flexible".into(),
            })?;
        let jt = &model.joints[i];
        if planar.sign[i] < 0.0 || (poses[i].rotation.angle() > 1e-12 && i == 0) {
            return Err(joint(
                &jt.name,
                "the FE reference needs +z joint axes and frames aligned with the base",
            ));
        }
        if i > 0 {
            let o = jt.origin.translation.vector;
            let prev = model.flexible_link(i - 1).map_or(0.0, |p| p.length);
            if (o.x - prev).abs() > 1e-9 * (1.0 + prev) || jt.origin.rotation.angle() > 1e-12 {
                return Err(joint(
                    &jt.name,
                    "is not at the previous beam's tip with an aligned frame",
                ));
            }
        }
        let (Some(c), Some(r)) = (jt.compliance, jt.rotor) else {
            return Err(joint(
                &jt.name,
                "the FE reference needs a compliant joint with a rotor",
            ));
        };
        let nz = jt.axis.into_inner();
        let planar_j = |inr: &crate::model::Inertia| nz.dot(&(inr.inertia_com * nz));
        if f.root.com.norm() > 1e-12 && f.root.mass > 0.0 {
            return Err(DynamicsError::Unsupported {
                element: "link",
                name: name.clone(),
                reason: "the FE reference needs the root <inertial> at the link origin (a hub)"
                    .into(),
            });
        }
        links.push(FfrLink {
            segments: vec![BeamSegment {
                length_m: f.length,
                ei_n_m2: f.ei,
                rho_a_kg_per_m: f.rho_a,
            }],
            elements_per_segment: elements,
            hub_mass_kg: f.root.mass,
            hub_inertia_kg_m2: planar_j(&f.root),
            point_masses: f
                .attachments
                .iter()
                .map(|a| PointMass {
                    x_m: a.com.x.clamp(0.0, f.length),
                    mass_kg: a.mass,
                    inertia_kg_m2: planar_j(a),
                })
                .collect(),
            structural_damping_s: f.stiffness_damping,
        });
        joints.push(FfrJoint {
            stiffness_n_m_per_rad: c.stiffness,
            damping_n_m_s_per_rad: c.damping,
            rotor_inertia_kg_m2: r.rotor_side_inertia(),
        });
    }
    let g = model.gravity;
    Ok(FfrArmSpec {
        links,
        joints,
        payload_mass_kg: 0.0,
        payload_inertia_kg_m2: 0.0,
        gravity_m_s2: [g.dot(&planar.e1), g.dot(&planar.e2)],
    })
}

/// Natural frequencies of a flexible-link arm (`flexarm modes`), Hz.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModesReport {
    /// Per flexible link.
    pub links: Vec<LinkModes>,
    /// The whole arm linearized about q = 0 (rest, straight): eigenvalues of
    /// K φ = ω² M(0) φ over every coordinate (joint springs, beams, rotors), Hz; the free
    /// rotation of the whole arm gives ≈ 0.
    pub arm_hz: Vec<f64>,
    /// The same arm's floating-frame FE model linearized at rest (when it maps onto one), Hz.
    pub arm_fe_hz: Option<Vec<f64>>,
}

/// Frequencies of one flexible link on its own, Hz.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinkModes {
    /// URDF link name.
    pub link: String,
    /// Shape family of its assumed modes.
    pub shapes: &'static str,
    /// Clamped at the root, nothing at the tip (β_n L = 1.8751, 4.6941, …).
    pub clamped_free_hz: Vec<f64>,
    /// Clamped at the root with the outboard end load ([`end_load`]): the thesis' listed
    /// frequencies' boundary conditions.
    pub clamped_end_load_hz: Vec<f64>,
    /// End load: mass kg, rotary inertia about the tip kg·m².
    pub end_load: (f64, f64),
    /// Root on a free hub (the link's root rigid parts, turning freely about the joint) with
    /// the same end load, FE with 40 elements: the first is the rigid rotation (≈ 0).
    pub free_hub_hz: Vec<f64>,
}

/// The natural frequencies of `model`'s flexible links and of the whole linearized arm
/// (`count` per link and for the FE checks).
pub fn modes_report(
    model: &Model,
    variant: RotorCoupling,
    count: usize,
) -> Result<ModesReport, DynamicsError> {
    use super::beam::fe::{BeamFe, LeftEnd, PointMass};
    let mut links = Vec::new();
    for i in 0..model.n_links() {
        let Some(f) = model.flexible_link(i) else {
            continue;
        };
        let (m, j) = end_load(model, i);
        let nz = model.joints[i].axis.into_inner();
        let r = &f.root;
        let hub =
            nz.dot(&(r.inertia_com * nz)) + r.mass * (r.com - nz * nz.dot(&r.com)).norm_squared();
        let masses = [PointMass {
            x_m: f.length,
            mass_kg: m,
            inertia_kg_m2: j,
        }];
        let fe = BeamFe::uniform(
            f.length,
            f.ei,
            f.rho_a,
            40,
            LeftEnd::Hub { inertia_kg_m2: hub },
            &masses,
        )
        .and_then(|b| b.modes(count + 1))
        .map_err(|e| DynamicsError::Unsupported {
            element: "link",
            name: model.bodies[i].link.clone(),
            reason: format!("free-hub FE modes: {e}"),
        })?;
        links.push(LinkModes {
            link: model.bodies[i].link.clone(),
            shapes: f.shapes.name(),
            clamped_free_hz: clamped_frequencies_hz(f, 0.0, 0.0, count),
            clamped_end_load_hz: clamped_frequencies_hz(f, m, j, count),
            end_load: (m, j),
            free_hub_hz: fe.freq_hz,
        });
    }
    let cm = super::compiled::CompiledModel::new(
        std::sync::Arc::new(model.clone()),
        variant,
        super::Integrator::Rk4,
        1e-4,
    )?;
    let nx = cm.layout().n_x;
    let mut s = cm.scratch();
    let zero = vec![0.0; nx];
    cm.mass_and_bias(&mut s, &zero, &zero);
    let mass = nalgebra::DMatrix::from_row_slice(nx, nx, &s.mass);
    // K = −∂Q/∂x at rest (the generalized forces are linear in x: springs and beams).
    let tau = vec![0.0; model.n_links()];
    let mut k = nalgebra::DMatrix::zeros(nx, nx);
    for c in 0..nx {
        let mut e = zero.clone();
        e[c] = 1.0;
        cm.applied_forces(&mut s, &e, &zero, &tau);
        for r in 0..nx {
            k[(r, c)] = -s.force[r];
        }
    }
    let k = (&k + k.transpose()) * 0.5;
    let (lambda, _) = super::beam::fe::generalized_symmetric_eigen(&mass, &k).map_err(|e| {
        DynamicsError::Numerical {
            what: "the linearized arm's eigenproblem".into(),
            reason: e.to_string(),
        }
    })?;
    let arm_hz = lambda
        .iter()
        .map(|l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
        .collect();
    let arm_fe_hz = ffr_spec(model, 10)
        .ok()
        .and_then(|spec| super::beam::ffr::FfrArm::new(spec).ok())
        .and_then(|a| a.linearized_frequencies_hz().ok())
        .map(|f| f.into_iter().take(nx).collect());
    Ok(ModesReport {
        links,
        arm_hz,
        arm_fe_hz,
    })
}
