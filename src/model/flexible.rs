//! Flexible links: the `<flexarm:flexible_link>` URDF element (thesis ch.6).
//!
//! A `<link>` with a `<flexarm:flexible_link>` child is an Euler–Bernoulli beam clamped at
//! the link frame's origin and lying along the link frame's +x axis, from x = 0 to
//! x = `length`, bending in the plane normal to its joint axis (the arm's plane of motion):
//!
//! ```xml
//! <link name="link1">
//!   <inertial> … rigid parts fixed to the beam's root (a hub, a clamp); may be mass 0 … </inertial>
//!   <flexarm:flexible_link length="0.5" youngs_modulus="200e9" density="8000"
//!                          width="0.025" thickness="0.002" modes="2" shapes="clamped_mass"/>
//! </link>
//! ```
//!
//! Attributes (SI units):
//! - `length` (m, required): beam length L.
//! - bending stiffness: `ei` (N·m²), or `youngs_modulus` (Pa) with `width` and `thickness`
//!   (m) of a rectangular section; `thickness` is the dimension *in the plane of motion*
//!   (the bending direction), so I = width · thickness³ / 12.
//! - mass per length: `rho_a` (kg/m), or `density` (kg/m³) with `width` and `thickness`
//!   (ρA = density · width · thickness).
//! - `modes` (default 2, 1–8): number m of assumed modes.
//! - `shapes` (default `clamped_free`): `clamped_free` (uniform cantilever, β_n L = 1.8751,
//!   4.6941, …), `clamped_mass` (cantilever carrying the end load of everything outboard: the
//!   masses fixed at x = L, the outboard links straight and the outboard rotors, as a point
//!   mass and a rotary inertia about the tip, no first-moment term — the thesis' choice, thesis
//!   app.II) or `fe` (modes of a clamped finite-element beam with every point mass the link
//!   carries, [`crate::dynamics::beam::fe`]).
//! - `fe_elements` (default 20): elements of the `fe` shapes.
//! - `stiffness_damping` (s, default 0): stiffness-proportional modal damping β, the damping
//!   force −β K δ̇ on the modal amplitudes (the thesis has no material damping).
//!
//! The beam's own mass ρA·L is *not* part of the link's `<inertial>`: that element holds the
//! rigid parts that turn with the beam's root. Links fixed to a flexible link (URDF `fixed`
//! joints: a payload, the next motor's hub) ride the beam at the abscissa of their centre of
//! mass, which must lie on the beam axis; the next movable joint's origin must lie on the beam
//! axis too (usually at x = L). The loader adds the beam, as a uniform rigid rod, to the
//! body's inertia, so every consumer that knows nothing of flexibility (the rigid dynamics,
//! controllers' models, rapier) sees the rigid "shadow" arm.

use super::Inertia;
use nalgebra::{Matrix3, Vector3};

/// Attributes of `<flexarm:flexible_link>`.
pub const FLEXIBLE_LINK_ATTRS: &[&str] = &[
    "length",
    "ei",
    "youngs_modulus",
    "rho_a",
    "density",
    "width",
    "thickness",
    "modes",
    "shapes",
    "fe_elements",
    "stiffness_damping",
];

/// Largest number of assumed modes per link.
pub const MAX_MODES: usize = 8;

/// Mode-shape family of the assumed modes.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ShapeFamily {
    /// Uniform clamped-free cantilever modes.
    ClampedFree,
    /// Clamped modes with the outboard end load (point mass and rotary inertia at x = L).
    ClampedMass,
    /// Clamped finite-element modes with the link's point masses.
    Fe,
}

impl ShapeFamily {
    /// Name used in URDF and outputs.
    pub fn name(&self) -> &'static str {
        match self {
            ShapeFamily::ClampedFree => "clamped_free",
            ShapeFamily::ClampedMass => "clamped_mass",
            ShapeFamily::Fe => "fe",
        }
    }
}

/// A flexible link: the beam and the rigid parts it carries, all in the link (body) frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleLink {
    /// Beam length L, m.
    pub length: f64,
    /// Bending stiffness EI, N·m².
    pub ei: f64,
    /// Mass per unit length ρA, kg/m.
    pub rho_a: f64,
    /// Number of assumed modes.
    pub modes: usize,
    /// Mode-shape family.
    pub shapes: ShapeFamily,
    /// Elements of the `fe` shapes.
    pub fe_elements: usize,
    /// Stiffness-proportional damping β, s.
    pub stiffness_damping: f64,
    /// The link's own `<inertial>` (rigid with the beam root), body frame.
    pub root: Inertia,
    /// Bodies fixed to the link (URDF fixed joints), body frame; each rides the beam at the
    /// abscissa of its centre of mass.
    pub attachments: Vec<Inertia>,
}

impl FlexibleLink {
    /// Beam mass ρA L, kg.
    pub fn beam_mass(&self) -> f64 {
        self.rho_a * self.length
    }

    /// The beam as a uniform rigid rod along +x (mass ρA L, centre at L/2, ρA L³/12 about
    /// the transverse axes), body frame.
    pub fn rod_inertia(&self) -> Inertia {
        let m = self.beam_mass();
        let i = m * self.length * self.length / 12.0;
        Inertia {
            mass: m,
            com: Vector3::new(0.5 * self.length, 0.0, 0.0),
            inertia_com: Matrix3::from_diagonal(&Vector3::new(0.0, i, i)),
        }
    }

    /// A copy with EI scaled by `factor` (stiff-limit studies).
    pub fn with_ei_scaled(&self, factor: f64) -> FlexibleLink {
        FlexibleLink {
            ei: self.ei * factor,
            ..self.clone()
        }
    }
}

/// The values of a `<flexarm:flexible_link>` element (before the link's inertias are known).
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleLinkAttrs {
    /// m.
    pub length: f64,
    /// N·m².
    pub ei: f64,
    /// kg/m.
    pub rho_a: f64,
    /// Number of modes.
    pub modes: usize,
    /// Family.
    pub shapes: ShapeFamily,
    /// FE elements.
    pub fe_elements: usize,
    /// s.
    pub stiffness_damping: f64,
}

/// Parses the attributes of a `<flexarm:flexible_link>` element. `invalid(attribute,
/// message)` builds the loader's error (it names the file and the element).
pub fn parse_attrs<E>(
    e: roxmltree::Node,
    invalid: &dyn Fn(&str, String) -> E,
) -> Result<FlexibleLinkAttrs, E> {
    for a in e.attributes() {
        if !FLEXIBLE_LINK_ATTRS.contains(&a.name()) || a.namespace().is_some() {
            return Err(invalid(
                a.name(),
                format!(
                    "unknown attribute of flexarm:flexible_link (allowed: {})",
                    FLEXIBLE_LINK_ATTRS.join(", ")
                ),
            ));
        }
    }
    let num = |attr: &str| -> Result<Option<f64>, E> {
        let Some(s) = e.attribute(attr) else {
            return Ok(None);
        };
        match s.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(invalid(attr, format!("'{s}' is not a finite number"))),
        }
    };
    let positive = |attr: &str| -> Result<Option<f64>, E> {
        match num(attr)? {
            Some(v) if v <= 0.0 => Err(invalid(attr, format!("{v} must be > 0"))),
            v => Ok(v),
        }
    };
    let Some(length) = positive("length")? else {
        return Err(invalid("length", "missing (the beam length, m)".into()));
    };
    let width = positive("width")?;
    let thickness = positive("thickness")?;
    let section = |what: &str, attr: &str| -> Result<(f64, f64), E> {
        match (width, thickness) {
            (Some(w), Some(t)) => Ok((w, t)),
            _ => Err(invalid(
                attr,
                format!("{what} from '{attr}' needs both 'width' and 'thickness' (m)"),
            )),
        }
    };
    let ei = match (positive("ei")?, positive("youngs_modulus")?) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "youngs_modulus",
                "give either 'ei' or 'youngs_modulus', not both".into(),
            ));
        }
        (Some(ei), None) => ei,
        (None, Some(modulus)) => {
            let (w, t) = section("EI", "youngs_modulus")?;
            modulus * w * t * t * t / 12.0
        }
        (None, None) => {
            return Err(invalid(
                "ei",
                "missing bending stiffness: give 'ei' (N·m²) or 'youngs_modulus' (Pa) with \
                 'width' and 'thickness'"
                    .into(),
            ));
        }
    };
    let rho_a = match (positive("rho_a")?, positive("density")?) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "density",
                "give either 'rho_a' or 'density', not both".into(),
            ));
        }
        (Some(r), None) => r,
        (None, Some(rho)) => {
            let (w, t) = section("ρA", "density")?;
            rho * w * t
        }
        (None, None) => {
            return Err(invalid(
                "rho_a",
                "missing mass per length: give 'rho_a' (kg/m) or 'density' (kg/m³) with \
                 'width' and 'thickness'"
                    .into(),
            ));
        }
    };
    let count = |attr: &str, default: usize, lo: usize, hi: usize| -> Result<usize, E> {
        let Some(s) = e.attribute(attr) else {
            return Ok(default);
        };
        match s.trim().parse::<usize>() {
            Ok(v) if (lo..=hi).contains(&v) => Ok(v),
            _ => Err(invalid(
                attr,
                format!(
                    "'{}' must be a whole number from {lo} to {hi}",
                    crate::model::input::shorten(s)
                ),
            )),
        }
    };
    let modes = count("modes", 2, 1, MAX_MODES)?;
    let fe_elements = count("fe_elements", 20, 2, 400)?;
    let shapes = match e.attribute("shapes").map(str::trim) {
        None | Some("clamped_free") => ShapeFamily::ClampedFree,
        Some("clamped_mass") => ShapeFamily::ClampedMass,
        Some("fe") => ShapeFamily::Fe,
        Some(other) => {
            return Err(invalid(
                "shapes",
                format!(
                    "unknown shape family '{}' (expected clamped_free, clamped_mass or fe)",
                    crate::model::input::shorten(other)
                ),
            ));
        }
    };
    if shapes == ShapeFamily::Fe && fe_elements < modes + 1 {
        return Err(invalid(
            "fe_elements",
            format!("{fe_elements} elements cannot resolve {modes} modes (need more elements)"),
        ));
    }
    let stiffness_damping = match num("stiffness_damping")? {
        Some(v) if v < 0.0 => {
            return Err(invalid("stiffness_damping", format!("{v} must be ≥ 0")));
        }
        v => v.unwrap_or(0.0),
    };
    Ok(FlexibleLinkAttrs {
        length,
        ei,
        rho_a,
        modes,
        shapes,
        fe_elements,
        stiffness_damping,
    })
}

/// Relative tolerance of "on the beam axis" checks.
pub(crate) const AXIS_TOL: f64 = 1e-9;

/// Where a point that should ride a flexible link's beam lies instead ([`check_on_axis`]); the
/// message completes a sentence naming the point ("the origin of joint 'j' …").
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum OffAxis {
    /// Off the beam axis (the body x axis) in the plane of motion.
    #[error("lies {lateral_m:e} m off the beam axis (the body x axis) in the plane of motion")]
    Lateral {
        /// Distance from the axis in the plane of motion, m.
        lateral_m: f64,
    },
    /// On the axis but beyond the beam's ends.
    #[error("lies at x = {x_m} m, outside the beam (0 … {length_m} m)")]
    Outside {
        /// Abscissa, m.
        x_m: f64,
        /// Beam length, m.
        length_m: f64,
    },
}

/// Checks that a point `p` (body frame, m) lies on the beam axis of a flexible link of length
/// `length` whose plane normal in the body frame is `normal`, between x = 0 and x = L.
pub fn check_on_axis(p: &Vector3<f64>, normal: &Vector3<f64>, length: f64) -> Result<(), OffAxis> {
    let lateral = normal.cross(&Vector3::x()).dot(p);
    let tol = AXIS_TOL * (1.0 + length);
    if lateral.abs() > tol {
        return Err(OffAxis::Lateral { lateral_m: lateral });
    }
    if p.x < -tol || p.x > length + tol {
        return Err(OffAxis::Outside {
            x_m: p.x,
            length_m: length,
        });
    }
    Ok(())
}
