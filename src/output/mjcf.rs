//! Export of a flexarm arm as a MuJoCo model (MJCF XML) that MuJoCo integrates to the same
//! motion as flexarm's `reduced` and `full` rotor couplings (thesis ch.2 eq.3, the elastic
//! joint of Spong 1987 and its geared-rotor extension).
//!
//! Construction (MuJoCo has no scaled joint, no massless moving body and no body whose inertia
//! violates the triangle inequality, so each rotor is rebuilt from parts with the same kinetic
//! energy):
//!
//! * **Link bodies** are nested `<body>` elements with the URDF joint as a `hinge` / `slide`
//!   named after it and the body inertia as `fullinertia` at its centre of mass.
//! * **Compliant joint, `full` coupling**: a rotor body `rotor.J` on the stator-carrying link
//!   (the joint's parent) at the joint origin, spinning about the joint axis with the rotor-side
//!   angle φ = N θ (hinge `rotor.J`), inertia J_r = J / N² about the axis. MuJoCo needs a
//!   transverse inertia J_t = J_r / 2 and a mass (10⁻⁹ kg); both are taken off the carrier at
//!   the same point, so the carrier + rotor pair has flexarm's energy
//!   ½ J_r (a·ω_c + N θ̇)² exactly. Where the carrier only ever turns about axes parallel to the
//!   rotor axis, the transverse inertia never moves and is left on the rotor.
//! * **Compliant joint, `reduced` coupling**: the rotor body hangs from the world (no coupling
//!   to the carrier), hinge `rotor.J` with the link-side angle θ itself, inertia J.
//! * **The spring** k (θ − q) + d (θ̇ − q̇) is a fixed tendon `spring.J` of length q − θ driven
//!   by a zero-gain `general` actuator `spring.J` with affine bias −k L − d L̇, so the sensor
//!   `tau_spring.J` (its `actuatorfrc`) is the spring torque on the link.
//! * **Rigid joint with a rotor**: `reduced` adds J as `armature`; `full` puts the axial inertia
//!   J / N on the driven link, J − J / N as armature and takes J_r (N − 1) off the carrier's
//!   inertia about the axis (the same ½ J_r (a·ω_c + N q̇)²).
//! * **Actuators** named after the URDF joints: `motor` with `ctrl` the link-side torque τ
//!   (gear 1/N on φ). **Sensors** `q.J`, `theta.J` (link-side motor angle; q for a rigid
//!   joint) and `tau_spring.J`.
//! * URDF damping and Coulomb + viscous friction become `damping` / `frictionloss` on the
//!   actuated coordinate (scaled by 1/N² and 1/N on φ).
//! * **Flexible links** (thesis ch.6: the Euler–Bernoulli beam of `<flexarm:flexible_link>`)
//!   become a chain of rigid segments, the lumped-spring (rigid finite element) beam: n
//!   hinges `LINK.bendK` about the bending axis at x_k = (k − ½) L/n in nested bodies
//!   `LINK.segK`, each a torsion spring EI n / L (joint `stiffness`, damping β times that for
//!   the stiffness-proportional damping β), each piece carrying its share of ρA and the rigid
//!   parts on it; the joints and rotors on the beam ride the piece at their abscissa.
//!   [`SegmentedLink`] states the construction and the first clamped modes of the chain
//!   ([`chain_clamped_frequencies_hz`]) against the beam's
//!   ([`crate::dynamics::flexible::clamped_frequencies_hz`]). Initial modal amplitudes become
//!   the hinge angles between the pieces' chords of the deflected beam.
//! * **Site `tip`** on the tip frame (a scenario's `tip_link`), with the sensor `tip`
//!   (`framepos`, m).
//!
//! Everything that is not exported exactly is listed in [`MjcfExport::notes`].

use crate::dynamics::{Integrator, RotorCoupling};
use crate::friction::{FrictionKind, FrictionSpec};
use crate::model::flexible::FlexibleLink;
use crate::model::{JointKind, Model};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::fmt::Write as _;

/// Mass given to each rotor body, kg (MuJoCo rejects massless moving bodies); taken off the
/// carrier link at the same point.
pub const ROTOR_MASS_KG: f64 = 1e-9;

/// What to export besides the robot.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Rotor coupling to reproduce (`thesis` is exported as `full` with N = 1).
    pub coupling: RotorCoupling,
    /// Integration step, s.
    pub dt: f64,
    /// Integrator (RK4 → MuJoCo `RK4`; semi-implicit Euler → `Euler` without implicit damping).
    pub integrator: Integrator,
    /// Friction of each joint on its actuated coordinate (`None`: frictionless).
    pub friction: Vec<Option<FrictionSpec>>,
    /// Initial generalized positions x = [q; θ] (flexarm order), rad or m.
    pub x0: Vec<f64>,
    /// Initial generalized velocities, rad/s or m/s.
    pub v0: Vec<f64>,
    /// Saturate `ctrl` at the URDF effort limits (`ctrlrange`).
    pub effort_limits: bool,
    /// Rigid segments per flexible link (`None`: the fewest from 2 to [`MAX_SEGMENTS`] whose
    /// first clamped mode is within [`AUTO_SEGMENT_TOL`] of the beam's).
    pub segments: Option<usize>,
    /// Initial modal amplitudes δ of each link (joint order; a missing or empty entry: zero), m.
    pub modal0: Vec<Vec<f64>>,
    /// Initial modal velocities δ̇ of each link (as `modal0`), m/s.
    pub modal_v0: Vec<Vec<f64>>,
    /// URDF frame whose origin becomes the site `tip` (`None`: the model's default tip frame,
    /// the last link's frame).
    pub tip_frame: Option<usize>,
}

impl ExportOptions {
    /// Defaults for a bare URDF: `full` coupling, RK4 at 1e-4 s, URDF friction, at rest at 0.
    pub fn for_model(model: &Model) -> ExportOptions {
        ExportOptions {
            coupling: RotorCoupling::Full,
            dt: 1e-4,
            integrator: Integrator::Rk4,
            friction: model
                .joints
                .iter()
                .map(|j| {
                    j.friction.or_else(|| {
                        (j.coulomb_friction > 0.0)
                            .then(|| FrictionSpec::coulomb_viscous(j.coulomb_friction, 0.0))
                    })
                })
                .collect(),
            x0: vec![0.0; model.n_dof()],
            v0: vec![0.0; model.n_dof()],
            effort_limits: true,
            segments: None,
            modal0: Vec::new(),
            modal_v0: Vec::new(),
            tip_frame: None,
        }
    }
}

/// An exported model.
#[derive(Debug, Clone)]
pub struct MjcfExport {
    /// The MJCF document.
    pub xml: String,
    /// One line per property that MuJoCo does not reproduce exactly.
    pub notes: Vec<String>,
    /// The flexible links, each exported as a chain of rigid segments (joint order).
    pub flexible: Vec<SegmentedLink>,
}

/// Error of an export.
#[derive(Debug, thiserror::Error)]
#[error("cannot export robot '{robot}' to MJCF: {message}")]
pub struct MjcfError {
    /// Robot name.
    pub robot: String,
    /// What is wrong.
    pub message: String,
}

/// Why a flexible link cannot be exported as a chain of rigid segments ([`segment_link`]):
/// the link (URDF name) and the values in the way.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SegmentError {
    /// A chain of zero hinges was asked for.
    #[error("a segment chain needs at least one hinge")]
    NoHinge,
    /// The clamped beam has no natural frequency (no mode).
    #[error("link '{link}': no clamped beam frequency found")]
    NoBeamFrequency {
        /// The link.
        link: String,
    },
    /// `--segments` outside 1..=[`MAX_SEGMENTS`].
    #[error("{segments} segments per flexible link (--segments): must be from 1 to {MAX_SEGMENTS}")]
    SegmentsOutOfRange {
        /// The count given.
        segments: usize,
    },
    /// The chain of `--segments` segments is too stiff for the time step.
    #[error(
        "link '{link}': {segments} segments (--segments) give a stiffest mode of \
         {stiffest_hz:.1} Hz, above the {max_hz:.1} Hz the time step integrates stably: use \
         fewer segments or a smaller step"
    )]
    TooStiff {
        /// The link.
        link: String,
        /// Segments asked for.
        segments: usize,
        /// The chain's stiffest mode, Hz.
        stiffest_hz: f64,
        /// The highest frequency the step integrates stably, Hz.
        max_hz: f64,
    },
    /// Even one segment is too stiff for the time step.
    #[error(
        "link '{link}': even one segment has a mode of {stiffest_hz:.1} Hz, above the \
         {max_hz:.1} Hz the time step integrates stably: use a smaller step"
    )]
    StepTooLong {
        /// The link.
        link: String,
        /// The one-segment chain's mode, Hz.
        stiffest_hz: f64,
        /// The highest frequency the step integrates stably, Hz.
        max_hz: f64,
    },
    /// Initial modal values of the wrong count.
    #[error("link '{link}': {given} initial modal values for its {modes} modes")]
    ModalValues {
        /// The link.
        link: String,
        /// Values given.
        given: usize,
        /// The link's modes.
        modes: usize,
    },
    /// The chain's eigenproblem failed.
    #[error(transparent)]
    Eigen(#[from] crate::dynamics::beam::fe::BeamError),
    /// The link's mode shapes could not be built.
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::DynamicsError),
}

/// Inertia about the body-frame origin: mass, first moment m c, rotational inertia I_o.
#[derive(Debug, Clone, Copy)]
struct OriginInertia {
    m: f64,
    h: Vector3<f64>,
    io: Matrix3<f64>,
}

fn skew_sq(p: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() * p.dot(p) - p * p.transpose()
}

impl OriginInertia {
    fn from(i: &crate::model::Inertia) -> OriginInertia {
        OriginInertia {
            m: i.mass,
            h: i.com * i.mass,
            io: i.inertia_origin(),
        }
    }
    /// Adds a point mass `m` at `p` with rotational inertia `i_c` about `p` (negative to take
    /// it off).
    fn add(&mut self, m: f64, p: &Vector3<f64>, i_c: &Matrix3<f64>) {
        self.m += m;
        self.h += p * m;
        self.io += i_c + skew_sq(p) * m;
    }
    /// Centre of mass and inertia about it.
    fn com_form(&self) -> (Vector3<f64>, Matrix3<f64>) {
        let c = if self.m > 0.0 {
            self.h / self.m
        } else {
            Vector3::zeros()
        };
        (c, self.io - skew_sq(&c) * self.m)
    }
    /// True when MuJoCo accepts it for a moving body: positive mass, positive principal
    /// inertias satisfying the triangle inequality.
    fn valid(&self) -> bool {
        self.valid_by(-1e-12)
    }
    /// [`valid`](Self::valid) with the triangle inequality held by a relative `margin` of the
    /// inertia's trace (negative: a tolerance). MuJoCo's own eigen decomposition of what we
    /// write rejects an inertia that sits exactly on the limit (A + B = C), so a link whose
    /// extra transverse inertia costs nothing is filled up to a positive margin.
    fn valid_by(&self, margin: f64) -> bool {
        if self.m <= 1e-12 {
            return false;
        }
        let (_, ic) = self.com_form();
        let e = SymmetricEigen::new(ic).eigenvalues;
        let (a, b, c) = (e[0], e[1], e[2]);
        let m = margin * (a.abs() + b.abs() + c.abs());
        a > 1e-15 && b > 1e-15 && c > 1e-15 && a + b >= c + m && a + c >= b + m && b + c >= a + m
    }
}

/// Relative margin (of the inertia's trace) by which the triangle inequality of a filled
/// single-axis link's inertia must hold ([`OriginInertia::valid_by`]).
const FILL_MARGIN: f64 = 1e-9;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A number, shortest round-trip form.
fn n(x: f64) -> String {
    let x = if x == 0.0 { 0.0 } else { x };
    format!("{x:?}")
}

fn v3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", n(v.x), n(v.y), n(v.z))
}

fn quat(q: &nalgebra::UnitQuaternion<f64>) -> String {
    format!("{} {} {} {}", n(q.w), n(q.i), n(q.j), n(q.k))
}

fn full_inertia(i: &Matrix3<f64>) -> String {
    format!(
        "{} {} {} {} {} {}",
        n(i[(0, 0)]),
        n(i[(1, 1)]),
        n(i[(2, 2)]),
        n(i[(0, 1)]),
        n(i[(0, 2)]),
        n(i[(1, 2)])
    )
}

/// True when body `b` (or the base for `None`) only ever turns about axes parallel to `dir`
/// (unit, base frame at q = 0): every revolute joint from the base to it has that axis.
fn turns_only_about(model: &Model, b: Option<usize>, dir: &Vector3<f64>) -> bool {
    let poses = model.body_poses(&vec![0.0; model.n_links()]);
    let mut cur = b;
    while let Some(i) = cur {
        let j = &model.joints[i];
        if j.kind == JointKind::Revolute {
            let a = poses[i].rotation * j.axis.into_inner();
            if a.cross(dir).norm() > 1e-12 {
                return false;
            }
        }
        cur = j.parent;
    }
    true
}

/// True when the point `p` (body `b` frame) never moves: every joint from the base to `b` is
/// revolute with its axis through that point.
fn fixed_point(model: &Model, b: Option<usize>, p: &Vector3<f64>) -> bool {
    let poses = model.body_poses(&vec![0.0; model.n_links()]);
    let Some(b) = b else { return true };
    let pw = poses[b] * nalgebra::Point3::from(*p);
    let mut cur = Some(b);
    while let Some(i) = cur {
        let j = &model.joints[i];
        if j.kind != JointKind::Revolute {
            return false;
        }
        let a = poses[i].rotation * j.axis.into_inner();
        let r = pw.coords - poses[i].translation.vector;
        if a.cross(&r).norm() > 1e-12 {
            return false;
        }
        cur = j.parent;
    }
    true
}

/// Adds the massless rotational inertia `d` (carrier frame) to body `c`, keeping it physical:
/// directly when possible, else by moving the part α (I − a_c a_cᵀ) that does not notice the
/// carrier's own joint angle (a_c its axis) onto the carrier's parent, where the kinetic energy
/// is the same. Returns false when neither works.
fn add_rotational(
    model: &Model,
    inertia: &mut [OriginInertia],
    c: usize,
    d: &Matrix3<f64>,
) -> bool {
    let mut trial = inertia[c];
    trial.add(0.0, &Vector3::zeros(), d);
    if trial.valid() {
        inertia[c] = trial;
        return true;
    }
    let jc = &model.joints[c];
    let (Some(g), JointKind::Revolute) = (jc.parent, jc.kind) else {
        return false;
    };
    let ac = jc.axis.into_inner();
    let perp = Matrix3::identity() - ac * ac.transpose();
    let rot = jc.origin.rotation.to_rotation_matrix();
    let scale = d.norm();
    for k in 1..=40 {
        for sign in [-1.0, 1.0] {
            let alpha = sign * scale * k as f64 / 20.0;
            let mut tc = inertia[c];
            tc.add(0.0, &Vector3::zeros(), &(d - perp * alpha));
            let mut tg = inertia[g];
            tg.add(
                0.0,
                &Vector3::zeros(),
                &(rot.matrix() * perp * rot.matrix().transpose() * alpha),
            );
            if tc.valid() && tg.valid() {
                inertia[c] = tc;
                inertia[g] = tg;
                return true;
            }
        }
    }
    false
}

// ---- Flexible links as chains of rigid segments ----

/// Most rigid segments per flexible link.
pub const MAX_SEGMENTS: usize = 64;

/// Relative error of the first clamped mode that the default segment count reaches (the
/// chain's against the beam's [`crate::dynamics::flexible::clamped_frequencies_hz`]).
pub const AUTO_SEGMENT_TOL: f64 = 1e-3;

/// Clamped modes reported per flexible link.
const REPORTED_MODES: usize = 3;

/// A flexible link exported as a chain of rigid segments (the rigid-finite-element, or
/// lumped-spring, beam): the beam of length L is cut into `segments` pieces of length
/// h = L/n by hinges about the bending axis at x_k = (k − ½) h, k = 1 … n, each a torsion
/// spring of stiffness EI/h (the bending moment EI w″ over the length h it lumps) and damping
/// β EI/h (the link's stiffness-proportional damping β); the root piece [0, h/2] turns with
/// the link frame (the clamp), the tip piece is [L − h/2, L]; each piece carries its share of
/// the distributed mass ρA and the rigid parts whose centre of mass lies on it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SegmentedLink {
    /// URDF link name.
    pub link: String,
    /// Number of hinges n (n + 1 rigid pieces, the root piece turning with the link).
    pub segments: usize,
    /// h = L / n, m.
    pub segment_length_m: f64,
    /// Hinge stiffness EI / h, N·m/rad.
    pub hinge_stiffness_n_m_per_rad: f64,
    /// Hinge damping β EI / h, N·m·s/rad.
    pub hinge_damping_n_m_s_per_rad: f64,
    /// The end load of the clamped comparison ([`crate::dynamics::flexible::end_load`]):
    /// point mass kg, rotary inertia about the tip kg·m².
    pub end_load: (f64, f64),
    /// The chain's first natural frequencies, clamped at the root with the end load at
    /// x = L ([`chain_clamped_frequencies_hz`]), Hz.
    pub chain_hz: Vec<f64>,
    /// The continuous beam's, same boundary conditions
    /// ([`crate::dynamics::flexible::clamped_frequencies_hz`]), Hz.
    pub beam_hz: Vec<f64>,
    /// The chain's stiffest clamped mode (its n-th), Hz: what bounds the stable time step.
    pub stiffest_hz: f64,
}

impl SegmentedLink {
    /// (chain − beam) / beam per reported mode.
    pub fn relative_errors(&self) -> Vec<f64> {
        self.chain_hz
            .iter()
            .zip(&self.beam_hz)
            .map(|(c, b)| (c - b) / b)
            .collect()
    }
}

/// The n + 1 rigid pieces [a, b] (m) of a beam of length `length` cut by n hinges at
/// x_k = (k − ½) L/n: [0, h/2], n − 1 pieces of length h, [L − h/2, L].
pub fn piece_bounds(length: f64, n: usize) -> Vec<(f64, f64)> {
    let h = length / n as f64;
    (0..=n)
        .map(|j| {
            let a = if j == 0 { 0.0 } else { (j as f64 - 0.5) * h };
            let b = if j == n { length } else { (j as f64 + 0.5) * h };
            (a, b)
        })
        .collect()
}

/// The piece (index into [`piece_bounds`]) that carries abscissa `x` (m); a point on a hinge
/// belongs to the outer piece.
fn piece_of(length: f64, n: usize, x: f64) -> usize {
    let h = length / n as f64;
    ((x / h + 0.5).floor().max(0.0) as usize).min(n)
}

/// Mass, centre of mass (piece frame: origin at the piece's inner end a, x along the beam)
/// and inertia of the beam material of piece [a, b]; the inertia about the beam axis is 0.
fn beam_piece(f: &FlexibleLink, a: f64, b: f64) -> crate::model::Inertia {
    let len = b - a;
    let m = f.rho_a * len;
    let i = m * len * len / 12.0;
    crate::model::Inertia {
        mass: m,
        com: Vector3::new(0.5 * len, 0.0, 0.0),
        inertia_com: Matrix3::from_diagonal(&Vector3::new(0.0, i, i)),
    }
}

/// Natural frequencies (Hz, ascending) of the chain of `n` rigid segments that
/// [`export`] writes for beam `f`, clamped at the root piece and carrying a point mass
/// `m_tip` (kg) and a rotary inertia `j_tip` (kg·m²) at x = L: the eigenvalues of
/// K α = ω² M α over the hinge angles α, linearized at the straight beam, with
/// K = (EI/h) I and M_kl = Σ_{j ≥ max(k, l)} [m_j (c_j − x_k)(c_j − x_l) + I_j]
/// + m_tip (L − x_k)(L − x_l) + j_tip (piece j: mass m_j, centre c_j, inertia I_j).
pub fn chain_clamped_frequencies_hz(
    f: &FlexibleLink,
    n: usize,
    m_tip: f64,
    j_tip: f64,
) -> Result<Vec<f64>, SegmentError> {
    if n == 0 {
        return Err(SegmentError::NoHinge);
    }
    let h = f.length / n as f64;
    let pieces = piece_bounds(f.length, n);
    let hinge = |k: usize| (k as f64 - 0.5) * h;
    let mut mass = nalgebra::DMatrix::zeros(n, n);
    for (j, &(a, b)) in pieces.iter().enumerate().skip(1) {
        let p = beam_piece(f, a, b);
        let c = a + p.com.x;
        for k in 1..=j {
            for l in 1..=j {
                mass[(k - 1, l - 1)] +=
                    p.mass * (c - hinge(k)) * (c - hinge(l)) + p.inertia_com[(2, 2)];
            }
        }
    }
    for k in 1..=n {
        for l in 1..=n {
            mass[(k - 1, l - 1)] += m_tip * (f.length - hinge(k)) * (f.length - hinge(l)) + j_tip;
        }
    }
    let stiff = nalgebra::DMatrix::identity(n, n) * (f.ei / h);
    let (lambda, _) = crate::dynamics::beam::fe::generalized_symmetric_eigen(&mass, &stiff)?;
    let mut hz: Vec<f64> = lambda
        .iter()
        .map(|l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
        .collect();
    hz.sort_by(f64::total_cmp);
    Ok(hz)
}

/// Fraction of an integrator's stability limit ω Δt that the stiffest mode of a segment
/// chain may use (the chain's highest mode couples a little with the rest of the arm).
pub const STEP_SAFETY: f64 = 0.7;

/// Largest ω Δt (rad) at which `integrator` keeps an undamped oscillator bounded: 2√2 for
/// RK4, 2 for semi-implicit Euler.
pub fn stability_limit(integrator: Integrator) -> f64 {
    match integrator {
        Integrator::Rk4 => 2.0 * std::f64::consts::SQRT_2,
        Integrator::SemiImplicitEuler => 2.0,
    }
}

/// The segmented export of flexible link `i` with `n` hinges (`None`: the fewest from 2 to
/// [`MAX_SEGMENTS`] whose first clamped mode is within [`AUTO_SEGMENT_TOL`] of the beam's,
/// fewer when more would not integrate stably). `max_hz` is the highest frequency the
/// export's step integrates stably (`STEP_SAFETY` × [`stability_limit`] / (2π Δt)): the
/// chain's stiffest mode, whose frequency grows as n², must stay below it.
pub fn segment_link(
    model: &Model,
    i: usize,
    n: Option<usize>,
    max_hz: f64,
) -> Result<Option<SegmentedLink>, SegmentError> {
    let Some(f) = model.flexible_link(i) else {
        return Ok(None);
    };
    let link = &model.bodies[i].link;
    let (m_tip, j_tip) = crate::dynamics::flexible::end_load(model, i);
    let beam = crate::dynamics::flexible::clamped_frequencies_hz(f, m_tip, j_tip, REPORTED_MODES);
    let Some(&beam1) = beam.first() else {
        return Err(SegmentError::NoBeamFrequency { link: link.clone() });
    };
    let top = |c: &[f64]| c.last().copied().unwrap_or(0.0);
    let n = match n {
        Some(n) if (1..=MAX_SEGMENTS).contains(&n) => {
            let c = chain_clamped_frequencies_hz(f, n, m_tip, j_tip)?;
            if top(&c) > max_hz {
                return Err(SegmentError::TooStiff {
                    link: link.clone(),
                    segments: n,
                    stiffest_hz: top(&c),
                    max_hz,
                });
            }
            n
        }
        Some(n) => {
            return Err(SegmentError::SegmentsOutOfRange { segments: n });
        }
        None => {
            let mut pick = 1;
            for n in 1..=MAX_SEGMENTS {
                let c = chain_clamped_frequencies_hz(f, n, m_tip, j_tip)?;
                if top(&c) > max_hz {
                    break;
                }
                pick = n;
                if n >= 2 && ((c[0] - beam1) / beam1).abs() <= AUTO_SEGMENT_TOL {
                    break;
                }
            }
            let c = chain_clamped_frequencies_hz(f, pick, m_tip, j_tip)?;
            if top(&c) > max_hz {
                return Err(SegmentError::StepTooLong {
                    link: link.clone(),
                    stiffest_hz: top(&c),
                    max_hz,
                });
            }
            pick
        }
    };
    let mut chain = chain_clamped_frequencies_hz(f, n, m_tip, j_tip)?;
    let stiffest_hz = top(&chain);
    chain.truncate(REPORTED_MODES.min(n));
    let mut beam = beam;
    beam.truncate(chain.len());
    let k = f.ei * n as f64 / f.length;
    Ok(Some(SegmentedLink {
        link: model.bodies[i].link.clone(),
        segments: n,
        segment_length_m: f.length / n as f64,
        hinge_stiffness_n_m_per_rad: k,
        hinge_damping_n_m_s_per_rad: f.stiffness_damping * k,
        end_load: (m_tip, j_tip),
        chain_hz: chain,
        beam_hz: beam,
        stiffest_hz,
    }))
}

/// What a flexible link's rigid pieces carry, in each piece's frame (origin at the piece's
/// inner end on the beam axis, the link frame's orientation).
struct Pieces {
    /// The segmentation.
    seg: SegmentedLink,
    /// Abscissa of each piece's frame origin, m (piece 0: 0).
    x0: Vec<f64>,
    /// Inertia of pieces 1 … n (piece 0 is the link body's `inertia` entry).
    inertia: Vec<OriginInertia>,
    /// Initial hinge angles and rates, rad and rad/s.
    alpha0: Vec<f64>,
    /// See `alpha0`.
    alpha_v0: Vec<f64>,
}

impl Pieces {
    fn length(&self) -> f64 {
        self.x0.last().copied().unwrap_or(0.0) + 0.5 * self.seg.segment_length_m
    }
    /// The piece carrying body-frame point `p` and `p` in that piece's frame.
    fn locate(&self, p: &Vector3<f64>) -> (usize, Vector3<f64>) {
        let e = piece_of(self.length(), self.seg.segments, p.x);
        (e, p - Vector3::new(self.x0[e], 0.0, 0.0))
    }
}

/// Chord angles of the pieces of a beam deflected by w(x) (rad; the root piece's is 0, the
/// clamp) and the hinge angles between them.
fn hinge_angles(bounds: &[(f64, f64)], w: &dyn Fn(f64) -> f64) -> Vec<f64> {
    let psi: Vec<f64> = bounds
        .iter()
        .enumerate()
        .map(|(j, &(a, b))| if j == 0 { 0.0 } else { (w(b) - w(a)) / (b - a) })
        .collect();
    psi.windows(2).map(|p| p[1] - p[0]).collect()
}

/// Cuts flexible link `i` into pieces: piece 0 (the link's own rigid parts, the root piece of
/// the beam and the attachments on it) replaces `root`; the others are returned.
fn build_pieces(
    model: &Model,
    i: usize,
    opts: &ExportOptions,
    root: &mut OriginInertia,
) -> Result<Option<Pieces>, SegmentError> {
    let max_hz =
        STEP_SAFETY * stability_limit(opts.integrator) / (2.0 * std::f64::consts::PI * opts.dt);
    let Some(seg) = segment_link(model, i, opts.segments, max_hz)? else {
        return Ok(None);
    };
    let f = model.flexible_link(i).expect("flexible");
    let bounds = piece_bounds(f.length, seg.segments);
    let x0: Vec<f64> = bounds.iter().map(|b| b.0).collect();
    let mut parts: Vec<crate::model::Inertia> =
        bounds.iter().map(|&(a, b)| beam_piece(f, a, b)).collect();
    parts[0] = parts[0].combined(&f.root);
    for a in &f.attachments {
        let e = piece_of(f.length, seg.segments, a.com.x);
        let shift = nalgebra::Isometry3::translation(-x0[e], 0.0, 0.0);
        parts[e] = parts[e].combined(&a.transformed(&shift));
    }
    // The pieces never turn about the beam axis (the arm is planar, the hinges are normal to
    // it): an inertia about it costs nothing and makes the rod physical for MuJoCo.
    let fill = |b: &mut OriginInertia| {
        if !b.valid_by(FILL_MARGIN) {
            let (_, ic) = b.com_form();
            let alpha = 1e-2 * ic.trace().max(1e-12);
            b.add(
                0.0,
                &Vector3::zeros(),
                &(Vector3::x() * Vector3::x().transpose() * alpha),
            );
        }
    };
    *root = OriginInertia::from(&parts[0]);
    fill(root);
    let inertia: Vec<OriginInertia> = parts[1..]
        .iter()
        .map(|p| {
            let mut b = OriginInertia::from(p);
            fill(&mut b);
            b
        })
        .collect();
    let delta = |v: &[Vec<f64>]| v.get(i).filter(|d| !d.is_empty()).cloned();
    for d in [delta(&opts.modal0), delta(&opts.modal_v0)]
        .iter()
        .flatten()
    {
        if d.len() != f.modes {
            return Err(SegmentError::ModalValues {
                link: model.bodies[i].link.clone(),
                given: d.len(),
                modes: f.modes,
            });
        }
    }
    let (alpha0, alpha_v0) = match (delta(&opts.modal0), delta(&opts.modal_v0)) {
        (None, None) => (vec![0.0; seg.segments], vec![0.0; seg.segments]),
        (d0, dv) => {
            let shapes = crate::dynamics::flexible::mode_shapes(model, i)?;
            let w = |d: &Option<Vec<f64>>| {
                let d = d.clone().unwrap_or_default();
                let shapes = &shapes;
                move |x: f64| {
                    shapes
                        .iter()
                        .zip(&d)
                        .map(|(s, a)| s.eval(x).0 * a)
                        .sum::<f64>()
                }
            };
            (
                hinge_angles(&bounds, &w(&d0)),
                hinge_angles(&bounds, &w(&dv)),
            )
        }
    };
    Ok(Some(Pieces {
        seg,
        x0,
        inertia,
        alpha0,
        alpha_v0,
    }))
}

/// Per-joint construction facts.
struct JointPlan {
    /// Gear ratio used for the rotor hinge (1 for `reduced`, N for `full`).
    gear: f64,
    /// Rotor body: carried by the parent (full) or the world (reduced).
    rotor_on_parent: bool,
    /// Rotor inertia tensor in the joint frame and mass.
    rotor_inertia: Matrix3<f64>,
    /// Armature on the link joint.
    armature: f64,
    /// Damping / frictionloss on the actuated coordinate (the rotor hinge or the link joint).
    damping: f64,
    frictionloss: f64,
}

/// Exports `model` as MJCF.
pub fn export(model: &Model, opts: &ExportOptions) -> Result<MjcfExport, MjcfError> {
    let err = |m: String| MjcfError {
        robot: model.name.clone(),
        message: m,
    };
    let nl = model.n_links();
    if opts.x0.len() != model.n_dof() || opts.v0.len() != model.n_dof() {
        return Err(err(format!(
            "initial state has {} positions and {} velocities, the model {} coordinates",
            opts.x0.len(),
            opts.v0.len(),
            model.n_dof()
        )));
    }
    if !(opts.dt.is_finite() && opts.dt > 0.0) {
        return Err(err(format!("timestep {} s is not positive", opts.dt)));
    }
    let mut notes = Vec::new();
    let full = match opts.coupling {
        RotorCoupling::Reduced => false,
        RotorCoupling::Full => true,
        RotorCoupling::Thesis => {
            notes.push(
                "rotor coupling `thesis`: exported as the `full` construction with every gear \
                 ratio N = 1 (the thesis' H-matrix form in absolute angles is that model)"
                    .to_string(),
            );
            true
        }
    };
    let mut inertia: Vec<OriginInertia> = model
        .bodies
        .iter()
        .map(|b| OriginInertia::from(&b.inertia))
        .collect();
    let poses_0 = model.body_poses(&vec![0.0; nl]);
    let mut pieces: Vec<Option<Pieces>> = Vec::with_capacity(nl);
    for i in 0..nl {
        if model.flexible_link(i).is_some() {
            let d = poses_0[i].rotation * model.joints[i].axis.into_inner();
            if !turns_only_about(model, Some(i), &d) {
                return Err(err(format!(
                    "flexible link '{}' is not on a planar arm (a joint on its way from the \
                     base turns about another axis): its segment chain needs every hinge \
                     parallel",
                    model.bodies[i].link
                )));
            }
        }
        pieces.push(build_pieces(model, i, opts, &mut inertia[i]).map_err(|e| err(e.to_string()))?);
    }
    for p in pieces.iter().flatten() {
        let s = &p.seg;
        let freqs: Vec<String> = s
            .chain_hz
            .iter()
            .zip(&s.beam_hz)
            .zip(s.relative_errors())
            .enumerate()
            .map(|(k, ((c, b), e))| {
                format!("f{} = {c:.4} Hz vs {b:.4} Hz ({:+.3} %)", k + 1, 100.0 * e)
            })
            .collect();
        notes.push(format!(
            "flexible link '{}': exported as a chain of {} rigid segments (lumped-spring beam: \
             hinges `{}.bend1` … `{}.bend{}` about the bending axis every h = {} m, from \
             x = h/2, each with stiffness EI/h = {} N·m/rad and damping {} N·m·s/rad; each \
             piece has its share of ρA and of the rigid parts), not flexarm's assumed modes. \
             Clamped with the end load {} kg, {} kg·m², the chain's first modes against the \
             beam's: {}; its stiffest mode {:.1} Hz (the step's stability bound with the \
             segment count). The chain's pieces shorten the beam's projection at second order \
             in the deflection (flexarm neglects it)",
            s.link,
            s.segments,
            s.link,
            s.link,
            s.segments,
            n(s.segment_length_m),
            n(s.hinge_stiffness_n_m_per_rad),
            n(s.hinge_damping_n_m_s_per_rad),
            n(s.end_load.0),
            n(s.end_load.1),
            freqs.join(", "),
            s.stiffest_hz
        ));
    }
    for (i, b) in inertia.iter_mut().enumerate() {
        if b.m <= 1e-12 && fixed_point(model, Some(i), &Vector3::zeros()) {
            // A massless link turning about a fixed axis: a point mass on that axis never
            // moves, so MuJoCo's minimum mass costs nothing there.
            b.add(ROTOR_MASS_KG, &Vector3::zeros(), &Matrix3::zeros());
        }
        // A link that only ever turns about one direction d (a planar chain) never feels its
        // inertia across d: fill in what MuJoCo needs there (e.g. a rod's zero moment about
        // its own axis).
        let j = &model.joints[i];
        let d = poses_0[i].rotation * j.axis.into_inner();
        if !b.valid_by(FILL_MARGIN) && b.m > 1e-12 && turns_only_about(model, Some(i), &d) {
            let db = j.axis.into_inner();
            let perp = Matrix3::identity() - db * db.transpose();
            let scale = b.io.norm().max(1e-12);
            // Fill to the margin where adding across d can reach it; where it cannot (a rod
            // about its own axis keeps A + B = C whatever is added across d), to the limit,
            // which MuJoCo then accepts as written.
            'fill: for margin in [FILL_MARGIN, -1e-12] {
                let mut alpha = 1e-9 * scale;
                while alpha <= scale {
                    let mut t = *b;
                    t.add(0.0, &Vector3::zeros(), &(perp * alpha));
                    if t.valid_by(margin) {
                        *b = t;
                        break 'fill;
                    }
                    alpha *= 10.0;
                }
            }
        }
    }
    let mut plans = Vec::with_capacity(nl);
    for (i, j) in model.joints.iter().enumerate() {
        let a = j.axis.into_inner();
        let jl = j.rotor_inertia();
        let gear_true = j.rotor.map_or(1.0, |r| r.gear_ratio);
        let gear = if !full || opts.coupling == RotorCoupling::Thesis {
            1.0
        } else {
            gear_true
        };
        let mut plan = JointPlan {
            gear,
            rotor_on_parent: full,
            rotor_inertia: Matrix3::zeros(),
            armature: 0.0,
            damping: j.damping,
            frictionloss: 0.0,
        };
        // Friction on the actuated coordinate (link side), then scaled onto φ.
        if let Some(f) = opts.friction.get(i).copied().flatten() {
            let (tc, cm) = friction_levels(&f, &j.name, &mut notes);
            plan.damping += cm;
            plan.frictionloss = tc;
        }
        let carrier_dir = j
            .parent
            .map(|p| model.body_poses(&vec![0.0; nl])[p].rotation * (j.origin.rotation * a));
        if j.is_compliant() {
            if jl <= 0.0 {
                return Err(err(format!(
                    "compliant joint '{}' has no rotor inertia: its motor coordinate has no \
                     mass in MuJoCo",
                    j.name
                )));
            }
            let jr = jl / (gear * gear);
            // MuJoCo needs A + B ≥ C: transverse inertia J_r / 2.
            let jt = jr / 2.0;
            plan.rotor_inertia = Matrix3::identity() * jt + a * a.transpose() * (jr - jt);
            plan.damping /= gear * gear;
            plan.frictionloss /= gear;
            if full && let Some(p) = j.parent {
                let pos = j.origin.translation.vector;
                let ac = j.origin.rotation * a;
                let transverse = (Matrix3::identity() - ac * ac.transpose()) * jt;
                let parallel = turns_only_about(model, Some(p), &carrier_dir.unwrap());
                let mut ok = true;
                // On a flexible carrier the rotor rides the piece of the beam at its joint.
                let (e, local) = pieces[p].as_ref().map_or((0, pos), |pc| pc.locate(&pos));
                if e > 0 || !fixed_point(model, Some(p), &pos) {
                    let target = match pieces[p].as_mut() {
                        Some(pc) if e > 0 => &mut pc.inertia[e - 1],
                        _ => &mut inertia[p],
                    };
                    let mut trial = *target;
                    trial.add(-ROTOR_MASS_KG, &local, &Matrix3::zeros());
                    ok = trial.valid();
                    if ok {
                        *target = trial;
                    } else {
                        notes.push(format!(
                            "joint '{}': the rotor body's {} kg could not be taken off link '{}'",
                            j.name,
                            n(ROTOR_MASS_KG),
                            model.bodies[p].link
                        ));
                    }
                }
                if ok && !parallel && !add_rotational(model, &mut inertia, p, &(-transverse)) {
                    notes.push(format!(
                        "joint '{}': the rotor body's transverse inertia {} kg·m² (MuJoCo needs \
                         one) could not be taken off link '{}' (its inertia would not be \
                         physical): the carrier is heavier by that much about axes across the \
                         rotor axis",
                        j.name,
                        n(jt),
                        model.bodies[p].link
                    ));
                }
            }
        } else if jl > 0.0 {
            if !full {
                plan.armature = jl;
            } else if j.kind == JointKind::Prismatic {
                plan.armature = jl;
                notes.push(format!(
                    "joint '{}': the geared rotor of a rigid prismatic joint is exported as \
                     armature J (its coupling to the carrier's rotation is left out)",
                    j.name
                ));
            } else {
                let jr = jl / (gear * gear);
                let x = jr * gear;
                let y = jr * (gear - 1.0);
                let mut trial = inertia.clone();
                let mut ok = add_rotational(model, &mut trial, i, &(a * a.transpose() * x));
                let mut on_piece = None;
                if let Some(p) = j.parent
                    && ok
                    && y > 0.0
                {
                    let ac = j.origin.rotation * a;
                    let d = -(ac * ac.transpose()) * y;
                    match pieces[p]
                        .as_ref()
                        .map(|pc| (pc, pc.locate(&j.origin.translation.vector).0))
                    {
                        Some((pc, e)) if e > 0 => {
                            let mut t = pc.inertia[e - 1];
                            t.add(0.0, &Vector3::zeros(), &d);
                            ok = t.valid();
                            on_piece = Some((p, e - 1, t));
                        }
                        _ => ok = add_rotational(model, &mut trial, p, &d),
                    }
                }
                if ok {
                    inertia = trial;
                    if let Some((p, e, t)) = on_piece {
                        pieces[p].as_mut().expect("flexible").inertia[e] = t;
                    }
                    plan.armature = jl - x;
                } else {
                    plan.armature = jl;
                    notes.push(format!(
                        "joint '{}': its rigid geared rotor is exported as armature J = {} kg·m²: \
                         the rotor–carrier coupling J/N = {} kg·m² and the rotor's gyroscopic \
                         terms are left out (the exact construction needs more inertia than the \
                         links around it have to give up)",
                        j.name,
                        n(jl),
                        n(x)
                    ));
                }
            }
        }
        plans.push(plan);
    }
    for p in pieces.iter().flatten() {
        if let Some(k) = p.inertia.iter().position(|b| !b.valid()) {
            return Err(err(format!(
                "segment {} of flexible link '{}' has a mass or inertia MuJoCo rejects for a \
                 moving body (mass {} kg)",
                k + 1,
                p.seg.link,
                n(p.inertia[k].m)
            )));
        }
    }
    for (i, b) in inertia.iter().enumerate() {
        if !b.valid() {
            return Err(err(format!(
                "link '{}' has a mass or inertia MuJoCo rejects for a moving body (mass {} kg; \
                 it needs positive principal inertias satisfying A + B ≥ C)",
                model.bodies[i].link,
                n(b.m)
            )));
        }
    }

    // ---- XML ----
    let mut x = String::new();
    let _ = writeln!(
        x,
        "<mujoco model=\"{}\">\n  <!-- written by flexarm: the `{}` rotor coupling; see the \
         export notes flexarm printed -->",
        esc(&model.name),
        opts.coupling.name()
    );
    let _ = writeln!(
        x,
        "  <compiler angle=\"radian\" autolimits=\"true\"/>\n  <option timestep=\"{}\" \
         integrator=\"{}\" gravity=\"{}\">\n    <flag contact=\"disable\" \
         eulerdamp=\"disable\"/>\n  </option>",
        n(opts.dt),
        match opts.integrator {
            Integrator::Rk4 => "RK4",
            Integrator::SemiImplicitEuler => "Euler",
        },
        v3(&model.gravity)
    );
    let _ = writeln!(
        x,
        "  <default>\n    <geom contype=\"0\" conaffinity=\"0\" group=\"1\" \
         rgba=\"0.6 0.6 0.7 1\"/>\n  </default>"
    );
    x.push_str("  <worldbody>\n");
    // The `tip` site: on the tip frame, unless another URDF frame already has that name.
    let tip_frame = opts.tip_frame.unwrap_or_else(|| model.default_tip_frame());
    let tip = (tip_frame < model.frames.len()
        && model
            .frames
            .iter()
            .enumerate()
            .all(|(k, f)| f.name != "tip" || k == tip_frame))
    .then_some(tip_frame);
    if tip.is_none() {
        notes
            .push("no site `tip`: a URDF link other than the tip frame is named 'tip'".to_string());
    }
    let ctx = BodyCtx {
        model,
        inertia: &inertia,
        plans: &plans,
        pieces: &pieces,
        tip,
    };
    // Sites of the URDF frames on the base.
    write_sites(&mut x, "    ", &ctx, None, 0);
    let poses0 = model.body_poses(&vec![0.0; nl]);
    // Reduced rotors hang from the world at the joint's pose at q = 0.
    for (i, j) in model.joints.iter().enumerate() {
        if j.is_compliant() && !plans[i].rotor_on_parent {
            let pose = j
                .parent
                .map_or(nalgebra::Isometry3::identity(), |p| poses0[p])
                * j.origin;
            write_rotor(&mut x, 2, j, &plans[i], &pose);
        }
    }
    write_children(&mut x, &ctx, None, 0, 2);
    x.push_str("  </worldbody>\n");

    // Tendons.
    let compliant: Vec<usize> = (0..nl)
        .filter(|&i| model.joints[i].is_compliant())
        .collect();
    if !compliant.is_empty() {
        x.push_str("  <tendon>\n");
        for &i in &compliant {
            let j = &model.joints[i];
            let g = plans[i].gear;
            let _ = writeln!(
                x,
                "    <fixed name=\"spring.{0}\">\n      <joint joint=\"{0}\" coef=\"1\"/>\n      \
                 <joint joint=\"rotor.{0}\" coef=\"{1}\"/>\n    </fixed>",
                esc(&j.name),
                n(-1.0 / g)
            );
            let _ = writeln!(
                x,
                "    <fixed name=\"theta.{0}\">\n      <joint joint=\"rotor.{0}\" \
                 coef=\"{1}\"/>\n    </fixed>",
                esc(&j.name),
                n(1.0 / g)
            );
        }
        x.push_str("  </tendon>\n");
    }

    // Actuators: the motors (ctrl = link-side τ) first, then the springs.
    x.push_str("  <actuator>\n");
    for (i, j) in model.joints.iter().enumerate() {
        let (target, gear) = if j.is_compliant() {
            (format!("rotor.{}", j.name), 1.0 / plans[i].gear)
        } else {
            (j.name.clone(), 1.0)
        };
        let range = match j.limits {
            Some(l) if opts.effort_limits && l.effort.is_finite() && l.effort > 0.0 => {
                format!(" ctrlrange=\"{} {}\"", n(-l.effort), n(l.effort))
            }
            _ => String::new(),
        };
        let _ = writeln!(
            x,
            "    <motor name=\"{}\" joint=\"{}\" gear=\"{}\"{range}/>",
            esc(&j.name),
            esc(&target),
            n(gear)
        );
    }
    for &i in &compliant {
        let j = &model.joints[i];
        let c = j.compliance.expect("compliant");
        let _ = writeln!(
            x,
            "    <general name=\"spring.{0}\" tendon=\"spring.{0}\" gainprm=\"0\" \
             biastype=\"affine\" biasprm=\"0 {1} {2}\"/>",
            esc(&j.name),
            n(-c.stiffness),
            n(-c.damping)
        );
    }
    x.push_str("  </actuator>\n");

    // Sensors.
    x.push_str("  <sensor>\n");
    for j in &model.joints {
        let name = esc(&j.name);
        let _ = writeln!(x, "    <jointpos name=\"q.{name}\" joint=\"{name}\"/>");
        if j.is_compliant() {
            let _ = writeln!(
                x,
                "    <tendonpos name=\"theta.{name}\" tendon=\"theta.{name}\"/>\n    \
                 <actuatorfrc name=\"tau_spring.{name}\" actuator=\"spring.{name}\"/>"
            );
        } else {
            let _ = writeln!(x, "    <jointpos name=\"theta.{name}\" joint=\"{name}\"/>");
        }
    }
    if tip.is_some() {
        x.push_str("    <framepos name=\"tip\" objtype=\"site\" objname=\"tip\"/>\n");
    }
    x.push_str("  </sensor>\n");

    // Keyframe: qpos / qvel in MuJoCo's order (depth-first over the bodies written above).
    let order = dof_order(model, &plans, &pieces);
    let mut qpos = Vec::new();
    let mut qvel = Vec::new();
    for d in &order {
        let (xi, scale) = match *d {
            Dof::Link(i) => (i, 1.0),
            Dof::Rotor(i) => (
                nl + model.motor_of_joint(i).expect("compliant"),
                plans[i].gear,
            ),
            Dof::Bend(i, k) => {
                let p = pieces[i].as_ref().expect("flexible");
                qpos.push(n(p.alpha0[k - 1]));
                qvel.push(n(p.alpha_v0[k - 1]));
                continue;
            }
        };
        qpos.push(n(opts.x0[xi] * scale));
        qvel.push(n(opts.v0[xi] * scale));
    }
    let _ = writeln!(
        x,
        "  <keyframe>\n    <key name=\"initial\" time=\"0\" qpos=\"{}\" qvel=\"{}\"/>\n  \
         </keyframe>",
        qpos.join(" "),
        qvel.join(" ")
    );
    x.push_str("</mujoco>\n");
    let flexible = pieces.into_iter().flatten().map(|p| p.seg).collect();
    Ok(MjcfExport {
        xml: x,
        notes,
        flexible,
    })
}

/// Coulomb level and viscous coefficient MuJoCo gets for a friction law (link side), noting
/// what is lost.
fn friction_levels(f: &FrictionSpec, joint: &str, notes: &mut Vec<String>) -> (f64, f64) {
    let (p, q) = (f.positive, f.negative);
    let tc = 0.5 * (p.coulomb + q.coulomb);
    let cm = 0.5 * (p.viscous + q.viscous);
    let asym = p.coulomb != q.coulomb || p.viscous != q.viscous || p.stiction != q.stiction;
    let what = match f.kind {
        FrictionKind::CoulombViscous => None,
        FrictionKind::Stribeck => Some("the Stribeck map"),
        FrictionKind::Lugre => Some("LuGre"),
    };
    if let Some(w) = what {
        notes.push(format!(
            "joint '{joint}': {w} friction exported as Coulomb τ_c = {} N·m (frictionloss) + \
             viscous {} N·m·s/rad (damping): the stiction peak τ_s = {} N·m, the Stribeck \
             velocity and {}are left out",
            n(tc),
            n(cm),
            n(0.5 * (p.stiction + q.stiction)),
            if f.kind == FrictionKind::Lugre {
                "the bristle dynamics (σ0, σ1) "
            } else {
                ""
            }
        ));
        if f.kind == FrictionKind::Lugre {
            // MuJoCo's `dcmotor` actuator has a LuGre friction model, but its control is the
            // motor voltage (back-EMF through its motor constant and resistance): the actuator
            // contract here is that `ctrl` is the link-side torque τ.
            notes.push(format!(
                "joint '{joint}': MuJoCo's dcmotor LuGre is not used: its ctrl is a motor \
                 voltage, while the exported actuators take the link-side torque τ"
            ));
        }
    }
    if asym {
        notes.push(format!(
            "joint '{joint}': asymmetric friction exported with the mean of its v > 0 and v < 0 \
             levels"
        ));
    }
    if f.stiction_end.is_some() {
        notes.push(format!(
            "joint '{joint}': the start/end stiction difference is left out"
        ));
    }
    if tc > 0.0 {
        notes.push(format!(
            "joint '{joint}': dry friction is MuJoCo's frictionloss, a soft constraint (slight \
             creep below τ_c, set by solreffriction), not flexarm's implicit set-valued law"
        ));
    }
    (tc, cm)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Dof {
    Link(usize),
    Rotor(usize),
    /// Hinge k (from 1) of flexible link i.
    Bend(usize, usize),
}

/// The piece of `parent` (0 for a rigid parent or the base) carrying point `p` of its frame,
/// and `p` in that piece's frame.
fn place(
    pieces: &[Option<Pieces>],
    parent: Option<usize>,
    p: &Vector3<f64>,
) -> (usize, Vector3<f64>) {
    match parent.and_then(|b| pieces[b].as_ref()) {
        Some(pc) => pc.locate(p),
        None => (0, *p),
    }
}

/// Children joints of `parent` whose origin lies on its piece `e`.
fn children_on(
    model: &Model,
    pieces: &[Option<Pieces>],
    parent: Option<usize>,
    e: usize,
) -> Vec<usize> {
    model
        .children(parent)
        .filter(|&c| place(pieces, parent, &model.joints[c].origin.translation.vector).0 == e)
        .collect()
}

/// Joint `c`'s origin in the frame of the piece of its parent that carries it.
fn local_origin(model: &Model, pieces: &[Option<Pieces>], c: usize) -> nalgebra::Isometry3<f64> {
    let j = &model.joints[c];
    let (_, p) = place(pieces, j.parent, &j.origin.translation.vector);
    nalgebra::Isometry3::from_parts(p.into(), j.origin.rotation)
}

/// Degrees of freedom in the order MuJoCo numbers them for the document [`export`] writes.
fn dof_order(model: &Model, plans: &[JointPlan], pieces: &[Option<Pieces>]) -> Vec<Dof> {
    let mut out = Vec::new();
    for (i, j) in model.joints.iter().enumerate() {
        if j.is_compliant() && !plans[i].rotor_on_parent {
            out.push(Dof::Rotor(i));
        }
    }
    fn walk(
        model: &Model,
        parent: Option<usize>,
        e: usize,
        plans: &[JointPlan],
        pieces: &[Option<Pieces>],
        out: &mut Vec<Dof>,
    ) {
        let on = children_on(model, pieces, parent, e);
        // Rotors carried by the piece come first (they are written before its child links).
        for &c in &on {
            if model.joints[c].is_compliant() && plans[c].rotor_on_parent {
                out.push(Dof::Rotor(c));
            }
        }
        for &c in &on {
            out.push(Dof::Link(c));
            walk(model, Some(c), 0, plans, pieces, out);
            if let Some(p) = &pieces[c] {
                for k in 1..=p.seg.segments {
                    out.push(Dof::Bend(c, k));
                    walk(model, Some(c), k, plans, pieces, out);
                }
            }
        }
    }
    walk(model, None, 0, plans, pieces, &mut out);
    out
}

fn write_rotor(
    x: &mut String,
    depth: usize,
    j: &crate::model::Joint,
    plan: &JointPlan,
    pose: &nalgebra::Isometry3<f64>,
) {
    let pad = "  ".repeat(depth);
    let a = j.axis.into_inner();
    let _ = writeln!(
        x,
        "{pad}<body name=\"rotor.{0}\" pos=\"{1}\" quat=\"{2}\">\n{pad}  <joint \
         name=\"rotor.{0}\" type=\"hinge\" axis=\"{3}\" damping=\"{4}\" \
         frictionloss=\"{5}\"/>\n{pad}  <inertial pos=\"0 0 0\" mass=\"{6}\" \
         fullinertia=\"{7}\"/>",
        esc(&j.name),
        v3(&pose.translation.vector),
        quat(&pose.rotation),
        v3(&a),
        n(plan.damping),
        n(plan.frictionloss),
        n(ROTOR_MASS_KG),
        full_inertia(&plan.rotor_inertia)
    );
    let r = plan.rotor_inertia[(0, 0)].max(plan.rotor_inertia[(2, 2)]);
    let radius = (2.0 * r.sqrt()).clamp(0.005, 0.05);
    let _ = writeln!(
        x,
        "{pad}  <geom type=\"cylinder\" fromto=\"{} {}\" size=\"{}\" mass=\"0\" \
         rgba=\"0.8 0.4 0.1 1\"/>\n{pad}</body>",
        v3(&(-a * radius * 0.5)),
        v3(&(a * radius * 0.5)),
        n(radius)
    );
}

/// What the document draws and names on one body (a rigid link, a flexible link's piece):
/// the URDF collision primitives on it (else a capsule to each child joint, or along the
/// piece), the sites of the URDF frames on it (and `tip`), then the rotors and links it
/// carries.
struct BodyCtx<'a> {
    model: &'a Model,
    inertia: &'a [OriginInertia],
    plans: &'a [JointPlan],
    pieces: &'a [Option<Pieces>],
    /// Frame of the `tip` site (None: no such site).
    tip: Option<usize>,
}

fn write_sites(x: &mut String, pad: &str, ctx: &BodyCtx, body: Option<usize>, e: usize) {
    for (fi, f) in ctx.model.frames.iter().enumerate() {
        if f.body != body {
            continue;
        }
        let (fe, p) = place(ctx.pieces, body, &f.offset.translation.vector);
        if fe != e {
            continue;
        }
        let mut names = vec![f.name.as_str()];
        if ctx.tip == Some(fi) && f.name != "tip" {
            names.push("tip");
        }
        for name in names {
            let _ = writeln!(
                x,
                "{pad}<site name=\"{}\" pos=\"{}\" quat=\"{}\"/>",
                esc(name),
                v3(&p),
                quat(&f.offset.rotation)
            );
        }
    }
}

fn write_children(x: &mut String, ctx: &BodyCtx, parent: Option<usize>, e: usize, depth: usize) {
    let model = ctx.model;
    let pad = "  ".repeat(depth);
    let on = children_on(model, ctx.pieces, parent, e);
    for &c in &on {
        let j = &model.joints[c];
        if j.is_compliant() && ctx.plans[c].rotor_on_parent {
            write_rotor(
                x,
                depth,
                j,
                &ctx.plans[c],
                &local_origin(model, ctx.pieces, c),
            );
        }
    }
    for &c in &on {
        let j = &model.joints[c];
        let b = &model.bodies[c];
        let origin = local_origin(model, ctx.pieces, c);
        let _ = writeln!(
            x,
            "{pad}<body name=\"{}\" pos=\"{}\" quat=\"{}\">",
            esc(&b.link),
            v3(&origin.translation.vector),
            quat(&origin.rotation)
        );
        let plan = &ctx.plans[c];
        let (act_damp, act_fric) = if j.is_compliant() {
            (0.0, 0.0)
        } else {
            (plan.damping, plan.frictionloss)
        };
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"{}\" type=\"{}\" axis=\"{}\" limited=\"false\" \
             armature=\"{}\" damping=\"{}\" frictionloss=\"{}\"/>",
            esc(&j.name),
            match j.kind {
                JointKind::Revolute => "hinge",
                JointKind::Prismatic => "slide",
            },
            v3(&j.axis.into_inner()),
            n(plan.armature),
            n(act_damp),
            n(act_fric)
        );
        write_inertial(x, &pad, &ctx.inertia[c]);
        write_geoms(x, &pad, ctx, c, 0);
        write_sites(x, &format!("{pad}  "), ctx, Some(c), 0);
        write_children(x, ctx, Some(c), 0, depth + 1);
        let mut open = 0;
        if let Some(p) = &ctx.pieces[c] {
            let axis = v3(&j.axis.into_inner());
            for k in 1..=p.seg.segments {
                let pk = "  ".repeat(depth + k);
                let _ = writeln!(
                    x,
                    "{pk}<body name=\"{0}.seg{k}\" pos=\"{1} 0 0\">\n{pk}  <joint \
                     name=\"{0}.bend{k}\" type=\"hinge\" axis=\"{axis}\" limited=\"false\" \
                     stiffness=\"{2}\" springref=\"0\" damping=\"{3}\"/>",
                    esc(&b.link),
                    n(p.x0[k] - p.x0[k - 1]),
                    n(p.seg.hinge_stiffness_n_m_per_rad),
                    n(p.seg.hinge_damping_n_m_s_per_rad)
                );
                write_inertial(x, &pk, &p.inertia[k - 1]);
                write_geoms(x, &pk, ctx, c, k);
                write_sites(x, &format!("{pk}  "), ctx, Some(c), k);
                write_children(x, ctx, Some(c), k, depth + k + 1);
                open += 1;
            }
        }
        for k in (1..=open).rev() {
            let _ = writeln!(x, "{}</body>", "  ".repeat(depth + k));
        }
        let _ = writeln!(x, "{pad}</body>");
    }
}

fn write_inertial(x: &mut String, pad: &str, b: &OriginInertia) {
    let (com, ic) = b.com_form();
    let _ = writeln!(
        x,
        "{pad}  <inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{}\"/>",
        v3(&com),
        n(b.m),
        full_inertia(&ic)
    );
}

/// Geoms of body `c`'s piece `e` (0: the link body itself).
fn write_geoms(x: &mut String, pad: &str, ctx: &BodyCtx, c: usize, e: usize) {
    let model = ctx.model;
    let b = &model.bodies[c];
    let mut drew = false;
    for col in &b.collisions {
        let (ce, p) = place(ctx.pieces, Some(c), &col.origin.translation.vector);
        if ce != e {
            continue;
        }
        let (ty, size) = match col.shape {
            crate::model::Shape::Box { size } => (
                "box",
                format!(
                    "{} {} {}",
                    n(size[0] / 2.0),
                    n(size[1] / 2.0),
                    n(size[2] / 2.0)
                ),
            ),
            crate::model::Shape::Cylinder { radius, length } => {
                ("cylinder", format!("{} {}", n(radius), n(length / 2.0)))
            }
            crate::model::Shape::Capsule { radius, length } => {
                ("capsule", format!("{} {}", n(radius), n(length / 2.0)))
            }
            crate::model::Shape::Sphere { radius } => ("sphere", n(radius)),
        };
        drew = true;
        let _ = writeln!(
            x,
            "{pad}  <geom type=\"{ty}\" size=\"{size}\" pos=\"{}\" quat=\"{}\" mass=\"0\"/>",
            v3(&p),
            quat(&col.origin.rotation)
        );
    }
    let capsule = |x: &mut String, p: &Vector3<f64>, r: f64| {
        let _ = writeln!(
            x,
            "{pad}  <geom type=\"capsule\" fromto=\"0 0 0 {}\" size=\"{}\" mass=\"0\"/>",
            v3(p),
            n(r)
        );
    };
    if let Some(pc) = &ctx.pieces[c] {
        // The beam's piece, always drawn (a thin strip along x).
        let end = if e < pc.seg.segments {
            pc.x0[e + 1] - pc.x0[e]
        } else {
            pc.length() - pc.x0[e]
        };
        capsule(
            x,
            &Vector3::new(end, 0.0, 0.0),
            (0.02 * pc.length()).clamp(0.002, 0.01),
        );
    } else if !drew {
        for k in model.children(Some(c)) {
            let p = model.joints[k].origin.translation.vector;
            if p.norm() > 1e-9 {
                capsule(x, &p, (0.03 * p.norm()).clamp(0.003, 0.03));
            }
        }
    }
}

/// Exports a scenario's plant (its `[plant.robot]` changes, true friction, gravity, step,
/// integrator, rotor coupling, `[initial]` state and tip link), with `segments` rigid segments
/// per flexible link (`None`: [`ExportOptions::segments`]' default).
pub fn export_scenario(
    sc: &crate::scenario::Scenario,
    segments: Option<usize>,
) -> Result<MjcfExport, MjcfError> {
    let model = &sc.plant_model;
    let sim = crate::scenario::runner::build_simulator(sc);
    let st = crate::scenario::runner::initial_state(sc, &sim);
    let nd = model.n_dof();
    let layout = crate::dynamics::compiled::Layout::of(model);
    let modal = |x: &[f64]| -> Vec<Vec<f64>> {
        layout
            .modal
            .iter()
            .map(|&(s, c)| x.get(s..s + c).map(<[f64]>::to_vec).unwrap_or_default())
            .collect()
    };
    let opts = ExportOptions {
        coupling: sc.spec.simulation.rotor_coupling,
        dt: sc.spec.simulation.dt,
        integrator: crate::scenario::checks::integrator_of(sc),
        friction: (0..model.n_links()).map(|j| sc.true_friction(j)).collect(),
        x0: st.x.iter().take(nd).copied().collect(),
        v0: st.v.iter().take(nd).copied().collect(),
        effort_limits: sc.spec.plant.urdf_effort_limits,
        segments,
        modal0: modal(st.x.as_slice()),
        modal_v0: modal(st.v.as_slice()),
        tip_frame: Some(sc.tip_frame),
    };
    let mut out = export(model, &opts)?;
    let spec = &sc.spec;
    if !matches!(
        spec.controller,
        crate::scenario::spec::ControllerSpec::OpenLoop { .. }
    ) {
        out.notes.push(
            "the controller is not exported: MuJoCo's ctrl takes the link-side motor torques"
                .to_string(),
        );
    } else {
        out.notes.push(
            "the open-loop torque signals are not exported: set ctrl (link-side N·m) from them"
                .to_string(),
        );
    }
    let p = &spec.plant;
    let mut plant = Vec::new();
    if p.control_rate_hz.is_some() {
        plant.push("control rate");
    }
    if p.encoder_resolution_rad.is_some() {
        plant.push("encoder quantization");
    }
    if p.velocity_filter_hz.is_some() || p.velocity_observer_hz.is_some() {
        plant.push("velocity filter/observer");
    }
    if !p.current_limit_a.is_empty() {
        plant.push("current limits");
    }
    if !plant.is_empty() {
        out.notes.push(format!(
            "the realistic plant's {} are not exported (they act on the controller's side)",
            plant.join(", ")
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(xml: &str) -> roxmltree::Document<'_> {
        roxmltree::Document::parse(xml).expect("well-formed XML")
    }

    fn names<'a>(d: &'a roxmltree::Document<'a>, tag: &str) -> Vec<&'a str> {
        d.descendants()
            .filter(|n| n.has_tag_name(tag))
            .filter_map(|n| n.attribute("name"))
            .collect()
    }

    fn appii() -> Model {
        crate::model::urdf::load_str(crate::scenario::BUILTIN_URDF, "trlfj_appII.urdf").unwrap()
    }

    #[test]
    fn appii_full_structure() {
        let m = appii();
        let e = export(&m, &ExportOptions::for_model(&m)).unwrap();
        let d = doc(&e.xml);
        assert_eq!(
            names(&d, "body"),
            ["rotor.shoulder", "link1", "rotor.elbow", "link2"]
        );
        assert_eq!(
            names(&d, "joint").len(),
            4,
            "the tendons' joint references have no name"
        );
        let hinges: Vec<_> = d
            .descendants()
            .filter(|n| n.has_tag_name("joint") && n.attribute("type").is_some())
            .filter_map(|n| n.attribute("name"))
            .collect();
        assert_eq!(
            hinges,
            ["rotor.shoulder", "shoulder", "rotor.elbow", "elbow"]
        );
        assert_eq!(
            names(&d, "fixed"),
            [
                "spring.shoulder",
                "theta.shoulder",
                "spring.elbow",
                "theta.elbow"
            ]
        );
        assert_eq!(names(&d, "motor"), ["shoulder", "elbow"]);
        assert_eq!(names(&d, "general"), ["spring.shoulder", "spring.elbow"]);
        let sensors: Vec<_> = ["jointpos", "tendonpos", "actuatorfrc"]
            .iter()
            .flat_map(|t| names(&d, t))
            .collect();
        assert_eq!(
            sensors,
            [
                "q.shoulder",
                "q.elbow",
                "theta.shoulder",
                "theta.elbow",
                "tau_spring.shoulder",
                "tau_spring.elbow"
            ]
        );
        let key = d.descendants().find(|n| n.has_tag_name("key")).unwrap();
        assert_eq!(key.attribute("name"), Some("initial"));
        assert_eq!(key.attribute("qpos").unwrap().split(' ').count(), 4);
        // The elbow rotor rides on link 1, whose turning axis is parallel to it: only the
        // 1e-9 kg rotor mass is taken off link 1.
        let link1 = d
            .descendants()
            .find(|n| n.attribute("name") == Some("link1") && n.has_tag_name("body"))
            .unwrap();
        let mass: f64 = link1
            .children()
            .find(|n| n.has_tag_name("inertial"))
            .and_then(|n| n.attribute("mass"))
            .unwrap()
            .parse()
            .unwrap();
        assert!((mass - (0.39 - ROTOR_MASS_KG)).abs() < 1e-15, "{mass}");
        // The spring bias is −k, the rotor coefficient −1/N (N = 1).
        assert!(
            e.xml.contains("biasprm=\"0 -30.0 -0.0\"") || e.xml.contains("biasprm=\"0 -30.0 0.0\"")
        );
    }

    #[test]
    fn reduced_rotors_hang_from_the_world() {
        let m = appii();
        let mut o = ExportOptions::for_model(&m);
        o.coupling = RotorCoupling::Reduced;
        let e = export(&m, &o).unwrap();
        let d = doc(&e.xml);
        let world = d
            .descendants()
            .find(|n| n.has_tag_name("worldbody"))
            .unwrap();
        let top: Vec<_> = world
            .children()
            .filter(|n| n.has_tag_name("body"))
            .filter_map(|n| n.attribute("name"))
            .collect();
        assert_eq!(top, ["rotor.shoulder", "rotor.elbow", "link1"]);
        // The rotor hinge is θ itself (gear 1), the rotor inertia J = 0.001 about z.
        assert!(
            e.xml
                .contains("fullinertia=\"0.0005 0.0005 0.001 0.0 0.0 0.0\"")
        );
    }

    #[test]
    fn puma_full_mass_bookkeeping_and_notes() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/puma560_flex.urdf");
        let m = crate::model::urdf::load_file(std::path::Path::new(path)).unwrap();
        let e = export(&m, &ExportOptions::for_model(&m)).unwrap();
        let d = doc(&e.xml);
        assert_eq!(names(&d, "motor").len(), 6);
        assert_eq!(names(&d, "general").len(), 3, "j1–j3 are compliant");
        assert_eq!(names(&d, "body").len(), 6 + 3);
        // Every rotor's mass is taken off its carrier: the exported masses sum to the model's.
        let total: f64 = d
            .descendants()
            .filter(|n| n.has_tag_name("inertial"))
            .map(|n| n.attribute("mass").unwrap().parse::<f64>().unwrap())
            .sum();
        // 1e-9 kg each where nothing is taken off because the point never moves: j1's rotor
        // (on the base), j2's rotor and the massless link 1 (both on the j1 axis).
        let rotors_on_world = 3.0;
        assert!(
            (total - (m.moving_mass() + rotors_on_world * ROTOR_MASS_KG)).abs() < 1e-12,
            "{total} vs {}",
            m.moving_mass()
        );
        // Rigid geared joints: armature J − J/N on the link hinge.
        let j4 = &m.joints[3];
        let r = j4.rotor.unwrap();
        let want = n(r.inertia - r.inertia / (r.gear_ratio * r.gear_ratio) * r.gear_ratio);
        assert!(e.xml.contains(&format!("armature=\"{want}\"")), "{want}");
        assert!(
            e.notes
                .iter()
                .any(|s| s.contains("LuGre friction exported"))
        );
        assert!(
            e.notes
                .iter()
                .any(|s| s.contains("dcmotor LuGre is not used"))
        );
        assert!(
            !e.notes.iter().any(|s| s.contains("could not be taken off")),
            "{:?}",
            e.notes
        );
    }

    fn tflfj() -> Model {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/tflfj.urdf");
        crate::model::urdf::load_file(std::path::Path::new(path)).unwrap()
    }

    #[test]
    fn segment_chain_converges_to_the_clamped_beam() {
        // The chain's clamped frequencies against the continuous beam's closed form
        // (β_n L roots of the clamped-with-end-load beam), for no end load and for each TFLFJ
        // link's: the error falls as h² (÷ ≈ 4 per doubling) and is below 0.1 % at 32.
        let m = tflfj();
        for i in 0..2 {
            let f = m.flexible_link(i).unwrap();
            for (mt, jt) in [(0.0, 0.0), crate::dynamics::flexible::end_load(&m, i)] {
                let beam = crate::dynamics::flexible::clamped_frequencies_hz(f, mt, jt, 2);
                let err = |n: usize| {
                    let c = chain_clamped_frequencies_hz(f, n, mt, jt).unwrap();
                    (c[0] - beam[0]) / beam[0]
                };
                let (e8, e16, e32) = (err(8), err(16), err(32));
                assert!(e32.abs() < 1e-3, "{e32}");
                let r = e8 / e16;
                assert!(
                    (3.0..5.0).contains(&r),
                    "link {i} load {mt}: {e8} {e16} ratio {r}"
                );
                assert!(e16.abs() > e32.abs());
            }
        }
    }

    #[test]
    fn tflfj_segments_carry_the_links_mass_and_stiffness() {
        let m = tflfj();
        let mut o = ExportOptions::for_model(&m);
        o.coupling = RotorCoupling::Reduced;
        o.segments = Some(10);
        let e = export(&m, &o).unwrap();
        let d = doc(&e.xml);
        assert_eq!(e.flexible.len(), 2);
        let body_mass = |name: &str| -> f64 {
            d.descendants()
                .find(|n| n.has_tag_name("body") && n.attribute("name") == Some(name))
                .and_then(|b| b.children().find(|n| n.has_tag_name("inertial")))
                .and_then(|n| n.attribute("mass"))
                .unwrap()
                .parse()
                .unwrap()
        };
        for (i, link) in ["link1", "link2"].iter().enumerate() {
            let f = m.flexible_link(i).unwrap();
            // The link body and its 10 pieces weigh what flexarm's rigid shadow does (root,
            // beam ρA L and the payload), nothing taken off in the reduced coupling.
            let total: f64 = body_mass(link)
                + (1..=10)
                    .map(|k| body_mass(&format!("{link}.seg{k}")))
                    .sum::<f64>();
            assert!((total - m.bodies[i].inertia.mass).abs() < 1e-12, "{total}");
            let k = f.ei / (f.length / 10.0);
            let hinge = d
                .descendants()
                .find(|n| n.attribute("name") == Some(&format!("{link}.bend10")))
                .unwrap();
            let ks: f64 = hinge.attribute("stiffness").unwrap().parse().unwrap();
            assert!((ks - k).abs() < 1e-9 * k);
            assert!(e.notes.iter().any(|s| s.contains(&format!(
                "flexible link '{link}': exported as a chain of 10 rigid segments"
            ))));
        }
        // The elbow sits on link 1's tip piece, h/2 from its hinge; the keyframe has every
        // hinge: 2 rotors, 2 joints, 20 bends.
        let link2 = d
            .descendants()
            .find(|n| n.has_tag_name("body") && n.attribute("name") == Some("link2"))
            .unwrap();
        assert_eq!(
            link2.parent().and_then(|p| p.attribute("name")),
            Some("link1.seg10")
        );
        let key = d.descendants().find(|n| n.has_tag_name("key")).unwrap();
        assert_eq!(key.attribute("qpos").unwrap().split(' ').count(), 24);
        assert!(names(&d, "site").contains(&"tip"));
        assert!(names(&d, "framepos").contains(&"tip"));
    }

    #[test]
    fn segment_count_respects_the_stable_step() {
        // The chain's stiffest mode grows as n²: at Δt = 1e-4 s (RK4) 32 segments of link 2
        // are refused with --segments and the default stops below them; at 1e-5 s they pass.
        let m = tflfj();
        let mut o = ExportOptions::for_model(&m);
        o.segments = Some(32);
        let e = export(&m, &o).unwrap_err().to_string();
        assert!(
            e.contains("--segments") && e.contains("integrates stably"),
            "{e}"
        );
        o.dt = 1e-5;
        let e = export(&m, &o).unwrap();
        let lim = STEP_SAFETY * stability_limit(o.integrator) / (2.0 * std::f64::consts::PI * 1e-5);
        assert!(
            e.flexible
                .iter()
                .all(|s| s.segments == 32 && s.stiffest_hz <= lim)
        );
        // Default at a coarse step: fewer segments, each chain inside the bound.
        o.segments = None;
        o.dt = 1e-3;
        let lim = STEP_SAFETY * stability_limit(o.integrator) / (2.0 * std::f64::consts::PI * 1e-3);
        let e = export(&m, &o).unwrap();
        for s in &e.flexible {
            assert!(s.stiffest_hz <= lim, "{} {}", s.stiffest_hz, lim);
            let more = chain_clamped_frequencies_hz(
                m.flexible_link(if s.link == "link1" { 0 } else { 1 })
                    .unwrap(),
                s.segments + 1,
                s.end_load.0,
                s.end_load.1,
            )
            .unwrap();
            let err1 = (s.chain_hz[0] - s.beam_hz[0]) / s.beam_hz[0];
            // Stopped by the step (the next count is unstable) or by the tolerance.
            assert!(*more.last().unwrap() > lim || err1.abs() <= AUTO_SEGMENT_TOL);
        }
    }

    #[test]
    fn initial_deflection_becomes_hinge_angles() {
        // A first-mode deflection δ: the chain's pieces follow the beam's chords, so the tip
        // hinge angles sum to the chord slope of the tip piece, and the linearized tip
        // deflection Σ α_k (L − x_k) is w(L) − w(h/2) (the root piece is the clamp).
        let m = tflfj();
        let mut o = ExportOptions::for_model(&m);
        o.segments = Some(8);
        o.modal0 = vec![vec![0.01, 0.0], vec![]];
        let e = export(&m, &o).unwrap();
        let d = doc(&e.xml);
        let key = d.descendants().find(|n| n.has_tag_name("key")).unwrap();
        let qpos: Vec<f64> = key
            .attribute("qpos")
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        // full coupling: rotor.shoulder on the world, shoulder, bend1..8, rotor.elbow, elbow, …
        let alpha = &qpos[2..10];
        let shapes = crate::dynamics::flexible::mode_shapes(&m, 0).unwrap();
        let w = |x: f64| shapes[0].eval(x).0 * 0.01;
        let (l, h) = (0.5, 0.5 / 8.0);
        let tip: f64 = alpha
            .iter()
            .enumerate()
            .map(|(k, a)| a * (l - (k as f64 + 0.5) * h))
            .sum();
        let want = w(l) - w(h / 2.0);
        assert!(
            (tip - want).abs() < 1e-12 * want.abs().max(1e-3),
            "{tip} vs {want}"
        );
        assert!(w(l) > 1e-3);
        assert_eq!(qpos[10], 0.0, "rotor.elbow at rest");
        let mut bad = o.clone();
        bad.modal0 = vec![vec![0.01]];
        assert!(
            export(&m, &bad)
                .unwrap_err()
                .to_string()
                .contains("1 initial modal values")
        );
    }
}
