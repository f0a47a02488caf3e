//! Piezoelectric vibration suppression of a flexible beam (thesis ch.5).
//!
//! A planar Euler–Bernoulli beam (aluminium, [`BeamSpec`]) carries one surface-bonded
//! piezoceramic patch ([`PatchSpec`]) over [x_p, x_p + l_p]. The beam is discretized with the
//! Hermite elements of [`crate::dynamics::beam::fe`] on a uniform mesh of `elements` equal
//! elements; the elements under the patch get the composite section (beam + patch layer:
//! E I about the shifted neutral axis, ρ A summed) unless the patch is declared non-structural.
//! The patch ends must lie on mesh nodes (the placement grid is the node grid).
//!
//! Actuation (ch.5 eq.1–3): a voltage V across the patch induces the moment
//! M_p = K_a V, K_a = E_p d31 b_p (t_b + t_p)/2, applied as equal and opposite moments at the
//! patch ends, i.e. the PDE load M_p [δ′(x − x_p) − δ′(x − x_p − l_p)]. Its virtual work
//! M_p (δw′(x_p + l_p) − δw′(x_p)) gives the generalized force `K_a V f` with
//! f = e_slope(x_p + l_p) − e_slope(x_p) in the dof order of [`BeamFe`]; in modal coordinates
//! b_i = K_a (φ_i′(x_p + l_p) − φ_i′(x_p)) (§2.4).
//!
//! Sensing: the collocated strain at the beam's top surface, ε = −(t_b/2) w″ (top fibre,
//! compressed for positive curvature), either at mid-patch from the element curvature
//! ([`Sensor::MidPatch`], as the thesis reads it) or averaged over the patch electrode,
//! ε = −(t_b/2)(w′(x_p + l_p) − w′(x_p))/l_p ([`Sensor::PatchAverage`], what a sensing patch's
//! charge measures; exactly collocated with the actuator: its row is proportional to fᵀ).
//!
//! Sign convention: d31 < 0 for PZT, so K_a < 0, and with V = −K_c ε the feedback
//! −K_c K_a (t_b/2) (…) adds the stiffness −K_a K_c t_b/(2 l_p) f fᵀ, positive definite for
//! K_c > 0 (a stiffening loop). K_c is in V per unit strain.
//!
//! Submodules: [`lyap`] (Lyapunov solver and Gramians), [`control`] (the FE transient under
//! P / PPF / strain-rate control with delay and saturation, and the hub manoeuvre),
//! [`gains`] (the gain study of `flexarm piezo gains`), [`place`] (the placement study of
//! `flexarm piezo place`), [`batch`] (the batched modal closed loop on the CPU and the GPU,
//! and the piezo sweep).

pub mod batch;
pub mod control;
pub mod delay;
pub mod gains;
pub mod lyap;
pub mod place;

use crate::dynamics::beam::fe::{
    BeamError, BeamFe, BeamSegment, LeftEnd, Modes, PointMass, hermite,
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors of the piezo models and studies.
#[derive(Debug, thiserror::Error)]
pub enum PiezoError {
    /// A parameter is out of range.
    #[error("{what} = {value} is invalid: {why}")]
    Invalid {
        /// Which parameter (file key path).
        what: String,
        /// The value.
        value: f64,
        /// What was expected.
        why: String,
    },
    /// The beam model could not be built.
    #[error("beam model: {0}")]
    Beam(#[from] BeamError),
    /// A configuration file could not be read or parsed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Writing outputs failed.
    #[error("{0}")]
    Output(String),
}

fn invalid(what: &str, value: f64, why: &str) -> PiezoError {
    PiezoError::Invalid {
        what: what.into(),
        value,
        why: why.into(),
    }
}

/// A rectangular beam of one isotropic material (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BeamSpec {
    /// Length l_b, m.
    pub length_m: f64,
    /// Width, m.
    pub width_m: f64,
    /// Thickness t_b, m (bending direction).
    pub thickness_m: f64,
    /// Young's modulus, Pa.
    pub youngs_pa: f64,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
}

impl BeamSpec {
    /// Bending stiffness E b t³/12, N·m².
    pub fn ei(&self) -> f64 {
        self.youngs_pa * self.width_m * self.thickness_m.powi(3) / 12.0
    }
    /// Mass per length ρ b t, kg/m.
    pub fn rho_a(&self) -> f64 {
        self.density_kg_m3 * self.width_m * self.thickness_m
    }
}

/// A piezoceramic patch bonded on the top surface (SI units), poled through its thickness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PatchSpec {
    /// Patch length l_p, m.
    pub length_m: f64,
    /// Width b_p, m.
    pub width_m: f64,
    /// Thickness t_p, m.
    pub thickness_m: f64,
    /// Young's modulus at constant field E_p = 1/s11^E, Pa.
    pub youngs_pa: f64,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Piezoelectric strain coefficient d31, m/V (negative for PZT).
    pub d31_m_per_v: f64,
    /// Whether the patch adds its mass and stiffness to the section (false: a massless,
    /// stiffness-free actuator, for checks against the bare beam).
    #[serde(default = "yes")]
    pub structural: bool,
}

fn yes() -> bool {
    true
}

impl PatchSpec {
    /// K_a = E_p d31 b_p (t_b + t_p)/2, N·m/V (ch.5 eq.3; neglects the neutral-axis shift,
    /// as the thesis does).
    pub fn ka(&self, beam: &BeamSpec) -> f64 {
        self.youngs_pa * self.d31_m_per_v * self.width_m * (beam.thickness_m + self.thickness_m)
            / 2.0
    }

    /// Composite section (E I about the composite neutral axis, ρ A) of beam + patch layer.
    pub fn composite(&self, beam: &BeamSpec) -> (f64, f64) {
        if !self.structural {
            return (beam.ei(), beam.rho_a());
        }
        let (eb, bb, tb) = (beam.youngs_pa, beam.width_m, beam.thickness_m);
        let (ep, bp, tp) = (self.youngs_pa, self.width_m, self.thickness_m);
        let (sb, sp) = (eb * bb * tb, ep * bp * tp);
        let zn = (sb * tb / 2.0 + sp * (tb + tp / 2.0)) / (sb + sp);
        let ei = eb * (bb * tb.powi(3) / 12.0 + bb * tb * (tb / 2.0 - zn).powi(2))
            + ep * (bp * tp.powi(3) / 12.0 + bp * tp * (tb + tp / 2.0 - zn).powi(2));
        (ei, beam.rho_a() + self.density_kg_m3 * bp * tp)
    }
}

/// Boundary configuration of the beam.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Mount {
    /// Clamped cantilever.
    Clamped,
    /// Clamped to a hub turning freely (inertia J_h), with a tip mass at x = l_b
    /// ("flexible link manipulator", thesis ch.5).
    Hub {
        /// Hub inertia, kg·m².
        hub_inertia_kg_m2: f64,
        /// Tip mass, kg.
        tip_mass_kg: f64,
        /// Tip mass rotary inertia, kg·m².
        #[serde(default)]
        tip_inertia_kg_m2: f64,
    },
}

impl Mount {
    /// Short name for files and tables.
    pub fn name(&self) -> &'static str {
        match self {
            Mount::Clamped => "clamped",
            Mount::Hub { .. } => "hub",
        }
    }
}

/// Which strain the collocated sensor reports (module docs).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    /// Top-surface strain at mid-patch from the element curvature (mean of the two sides if
    /// mid-patch is a node).
    #[default]
    MidPatch,
    /// Top-surface strain averaged over the patch.
    PatchAverage,
}

/// The documented FLP configuration file (`scenarios/flp_beam.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FlpFile {
    /// The beam.
    pub beam: BeamSpec,
    /// The patch (its location is a study variable).
    pub patch: PatchSpec,
    /// Hub configuration (the clamped one needs no parameters).
    pub hub: HubSpec,
    /// Numerics and defaults of the studies.
    pub study: StudySpec,
}

/// Hub and tip mass of the flexible-link configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HubSpec {
    /// Hub inertia, kg·m².
    pub hub_inertia_kg_m2: f64,
    /// Tip mass, kg.
    pub tip_mass_kg: f64,
    /// Tip rotary inertia, kg·m².
    #[serde(default)]
    pub tip_inertia_kg_m2: f64,
}

/// Numerics of the studies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Elements on the uniform mesh (placement grid spacing l_b / elements).
    pub elements: usize,
    /// Modes kept in the modal state space (elastic ones; ≥ 1).
    pub modes: usize,
    /// Modal damping ratio of the infinite-horizon Gramian.
    pub zeta: f64,
    /// Horizon of the finite-horizon (undamped) Gramian, s.
    pub horizon_s: f64,
    /// Proportional gain of the transient criteria, V per unit strain.
    pub gain_v_per_strain: f64,
    /// Loop delay of the transient criteria, s.
    pub delay_s: f64,
    /// Voltage limit, V.
    pub v_max: f64,
    /// Time step of the FE transients, s.
    pub dt_s: f64,
    /// Duration of the FE transients, s (window 1 = [0, T], window 2 = [T/2, T]).
    pub duration_s: f64,
    /// Initial tip deflection of the transients, m.
    pub tip_deflection_m: f64,
    /// Patch lengths of the study, as fractions of l_b.
    pub patch_fractions: Vec<f64>,
}

impl FlpFile {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<FlpFile, PiezoError> {
        let err = |m: String| PiezoError::File {
            path: path.display().to_string(),
            message: m,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let f: FlpFile = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        f.validate().map_err(|e| err(e.to_string()))?;
        Ok(f)
    }

    /// The built-in configuration (same numbers as `scenarios/flp_beam.toml`).
    pub fn builtin() -> FlpFile {
        toml::from_str(include_str!("../../scenarios/flp_beam.toml")).expect("built-in FLP file")
    }

    /// Checks every number.
    pub fn validate(&self) -> Result<(), PiezoError> {
        let pos = |w: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(w, v, "must be finite and > 0"))
            }
        };
        let b = &self.beam;
        pos("beam.length_m", b.length_m)?;
        pos("beam.width_m", b.width_m)?;
        pos("beam.thickness_m", b.thickness_m)?;
        pos("beam.youngs_pa", b.youngs_pa)?;
        pos("beam.density_kg_m3", b.density_kg_m3)?;
        let p = &self.patch;
        pos("patch.length_m", p.length_m)?;
        pos("patch.width_m", p.width_m)?;
        pos("patch.thickness_m", p.thickness_m)?;
        pos("patch.youngs_pa", p.youngs_pa)?;
        pos("patch.density_kg_m3", p.density_kg_m3)?;
        if !p.d31_m_per_v.is_finite() || p.d31_m_per_v == 0.0 {
            return Err(invalid(
                "patch.d31_m_per_v",
                p.d31_m_per_v,
                "must be finite, ≠ 0",
            ));
        }
        let h = &self.hub;
        for (w, v) in [
            ("hub.hub_inertia_kg_m2", h.hub_inertia_kg_m2),
            ("hub.tip_mass_kg", h.tip_mass_kg),
            ("hub.tip_inertia_kg_m2", h.tip_inertia_kg_m2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(w, v, "must be finite and ≥ 0"));
            }
        }
        let s = &self.study;
        if s.elements < 2 {
            return Err(invalid("study.elements", s.elements as f64, "must be ≥ 2"));
        }
        if s.modes < 1 {
            return Err(invalid("study.modes", 0.0, "must be ≥ 1"));
        }
        pos("study.zeta", s.zeta)?;
        pos("study.horizon_s", s.horizon_s)?;
        pos("study.dt_s", s.dt_s)?;
        pos("study.duration_s", s.duration_s)?;
        pos("study.tip_deflection_m", s.tip_deflection_m)?;
        if s.v_max.is_nan() || s.v_max <= 0.0 {
            return Err(invalid(
                "study.v_max",
                s.v_max,
                "must be > 0 (inf: no limit)",
            ));
        }
        if !(s.gain_v_per_strain.is_finite()) {
            return Err(invalid(
                "study.gain_v_per_strain",
                s.gain_v_per_strain,
                "must be finite",
            ));
        }
        if !(s.delay_s.is_finite() && s.delay_s >= 0.0) {
            return Err(invalid(
                "study.delay_s",
                s.delay_s,
                "must be finite and ≥ 0",
            ));
        }
        for (i, &f) in s.patch_fractions.iter().enumerate() {
            if !(f.is_finite() && f > 0.0 && f < 1.0) {
                return Err(invalid(
                    &format!("study.patch_fractions[{i}]"),
                    f,
                    "must be in (0, 1)",
                ));
            }
        }
        Ok(())
    }

    /// The hub mount of this file.
    pub fn hub_mount(&self) -> Mount {
        Mount::Hub {
            hub_inertia_kg_m2: self.hub.hub_inertia_kg_m2,
            tip_mass_kg: self.hub.tip_mass_kg,
            tip_inertia_kg_m2: self.hub.tip_inertia_kg_m2,
        }
    }
}

/// A beam with a bonded patch on a uniform mesh: FE matrices, actuator and sensor vectors.
#[derive(Debug, Clone)]
pub struct PiezoBeam {
    /// The FE beam (composite section under the patch).
    pub fe: BeamFe,
    /// The beam.
    pub beam: BeamSpec,
    /// The patch.
    pub patch: PatchSpec,
    /// The mount.
    pub mount: Mount,
    /// First and one-past-last element index under the patch.
    pub patch_elements: (usize, usize),
    /// K_a, N·m/V.
    pub ka: f64,
    /// f = e_slope(x_p + l_p) − e_slope(x_p) in the dof order of [`BeamFe`] (the generalized
    /// force is K_a V f).
    pub f: DVector<f64>,
    /// Sensor row s: ε = sᵀ q (strain, dimensionless).
    pub s: DVector<f64>,
    /// Row giving the elastic tip deflection w(l_b) = tᵀ q, m.
    pub tip: DVector<f64>,
}

/// Index of nodal entry `i` of [w_0, w′_0, w_1, …] in the dof order of [`BeamFe`] (its
/// documented layout: hub angle first, then the unconstrained nodal values).
fn dof_of(left: LeftEnd, i: usize) -> Option<usize> {
    let (first, off) = match left {
        LeftEnd::Clamped => (2, 0),
        LeftEnd::Hub { .. } => (2, 1),
        LeftEnd::Pinned => (1, 0),
        LeftEnd::Free => (0, 0),
    };
    (i >= first).then(|| i - first + off)
}

impl PiezoBeam {
    /// Builds the model: `elements` equal elements, the patch of length `patch.length_m`
    /// starting at `x_p_m` (both ends must fall on nodes to 1e-9 of an element), sensor kind.
    pub fn new(
        beam: BeamSpec,
        patch: PatchSpec,
        mount: Mount,
        elements: usize,
        x_p_m: f64,
        sensor: Sensor,
    ) -> Result<PiezoBeam, PiezoError> {
        let h = beam.length_m / elements as f64;
        let e0f = x_p_m / h;
        let e1f = (x_p_m + patch.length_m) / h;
        let e0 = e0f.round();
        let e1 = e1f.round();
        if (e0f - e0).abs() > 1e-9
            || (e1f - e1).abs() > 1e-9
            || e0 < 0.0
            || e1 as usize > elements
            || e1 <= e0
        {
            return Err(invalid(
                "patch x_p_m",
                x_p_m,
                &format!(
                    "patch [{x_p_m}, {}] m must lie on the beam with both ends on nodes of the \
                     {elements}-element mesh (spacing {h} m)",
                    x_p_m + patch.length_m
                ),
            ));
        }
        let (e0, e1) = (e0 as usize, e1 as usize);
        let (ei_c, ra_c) = patch.composite(&beam);
        let segments: Vec<BeamSegment> = (0..elements)
            .map(|e| {
                let on = e >= e0 && e < e1;
                BeamSegment {
                    length_m: h,
                    ei_n_m2: if on { ei_c } else { beam.ei() },
                    rho_a_kg_per_m: if on { ra_c } else { beam.rho_a() },
                }
            })
            .collect();
        let (left, masses) = match mount {
            Mount::Clamped => (LeftEnd::Clamped, vec![]),
            Mount::Hub {
                hub_inertia_kg_m2,
                tip_mass_kg,
                tip_inertia_kg_m2,
            } => (
                LeftEnd::Hub {
                    inertia_kg_m2: hub_inertia_kg_m2,
                },
                vec![PointMass {
                    x_m: beam.length_m,
                    mass_kg: tip_mass_kg,
                    inertia_kg_m2: tip_inertia_kg_m2,
                }],
            ),
        };
        let fe = BeamFe::new(&segments, 1, left, &masses)?;
        let n = fe.dofs();
        let mut f = DVector::zeros(n);
        if let Some(d) = dof_of(left, 2 * e1 + 1) {
            f[d] += 1.0;
        }
        if let Some(d) = dof_of(left, 2 * e0 + 1) {
            f[d] -= 1.0;
        }
        let half_t = beam.thickness_m / 2.0;
        let mut s = DVector::zeros(n);
        match sensor {
            Sensor::PatchAverage => s.axpy(-half_t / patch.length_m, &f, 0.0),
            Sensor::MidPatch => {
                // Curvature row at mid-patch: mean of the adjacent elements' values at a node.
                let mid = x_p_m + patch.length_m / 2.0;
                let em = mid / h;
                let sides: Vec<(usize, f64)> = if (em - em.round()).abs() < 1e-9 {
                    let k = em.round() as usize;
                    vec![(k - 1, 1.0), (k, 0.0)]
                } else {
                    vec![(em.floor() as usize, em - em.floor())]
                };
                let wgt = -half_t / sides.len() as f64;
                for (e, xi) in sides {
                    let (_, _, dd) = hermite(xi, h);
                    for a in 0..4 {
                        if let Some(d) = dof_of(left, 2 * e + a) {
                            s[d] += wgt * dd[a];
                        }
                    }
                }
            }
        }
        let mut tip = DVector::zeros(n);
        tip[dof_of(left, 2 * elements).expect("tip is free")] = 1.0;
        Ok(PiezoBeam {
            fe,
            beam,
            patch,
            mount,
            patch_elements: (e0, e1),
            ka: patch.ka(&beam),
            f,
            s,
            tip,
        })
    }

    /// Elastic modal model of the first `count` elastic modes (rigid-body modes, ω below
    /// 1e-6 of the highest kept frequency, are skipped), damping ratio ζ.
    pub fn modal(&self, count: usize, zeta: f64) -> Result<ModalModel, PiezoError> {
        let rigid = usize::from(matches!(self.mount, Mount::Hub { .. }));
        let modes = self.fe.modes(count + rigid)?;
        Ok(ModalModel::from_modes(
            &modes, rigid, &self.f, &self.s, &self.tip, self.ka, zeta,
        ))
    }
}

/// Modal model q̈_i + 2ζ ω_i q̇_i + ω_i² q_i = b_i V, ε = Σ c_i q_i, w_tip = Σ t_i q_i
/// (mass-normalized modes of the FE model; ch.5 eq.4–6).
#[derive(Debug, Clone)]
pub struct ModalModel {
    /// ω_i, rad/s.
    pub omega: Vec<f64>,
    /// Damping ratio (same for all modes).
    pub zeta: f64,
    /// b_i = K_a φ_iᵀ f, input gain per volt.
    pub b: Vec<f64>,
    /// c_i = sᵀ φ_i, strain per unit modal coordinate.
    pub c: Vec<f64>,
    /// t_i = φ_i(l_b), tip deflection per unit modal coordinate, m.
    pub t: Vec<f64>,
}

impl ModalModel {
    fn from_modes(
        modes: &Modes,
        skip: usize,
        f: &DVector<f64>,
        s: &DVector<f64>,
        tip: &DVector<f64>,
        ka: f64,
        zeta: f64,
    ) -> ModalModel {
        let mut m = ModalModel {
            omega: vec![],
            zeta,
            b: vec![],
            c: vec![],
            t: vec![],
        };
        for j in skip..modes.shapes.len() {
            let phi = DVector::from_column_slice(&modes.shapes[j].dofs);
            m.omega.push(modes.omega_rad_s[j]);
            m.b.push(ka * f.dot(&phi));
            m.c.push(s.dot(&phi));
            m.t.push(tip.dot(&phi));
        }
        m
    }

    /// State matrices of x = [q_1..q_m, q̇_1..q̇_m]: (A, B).
    pub fn state_space(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let m = self.omega.len();
        let mut a = DMatrix::zeros(2 * m, 2 * m);
        let mut b = DMatrix::zeros(2 * m, 1);
        for i in 0..m {
            a[(i, m + i)] = 1.0;
            a[(m + i, i)] = -self.omega[i] * self.omega[i];
            a[(m + i, m + i)] = -2.0 * self.zeta * self.omega[i];
            b[(m + i, 0)] = self.b[i];
        }
        (a, b)
    }
}

#[cfg(test)]
mod tests;
