//! Joint friction (thesis ch.2 eq.1–5): parameters, presets and the friction laws that act on a
//! joint's motor-side velocity.
//!
//! Sign convention: a friction torque τ_f is positive when it opposes positive velocity; it is
//! subtracted from the motor torque (`J θ̈ = τ − τ_f − …`).

pub mod law;

pub use law::{FrictionLaw, FrictionState};

use serde::Serialize;

/// The friction model family of a joint (`<flexarm:friction model="…">`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionKind {
    /// Dynamic LuGre with bristle state z (thesis ch.2 eq.1–2).
    Lugre,
    /// Static Stribeck map sgn(v) g(v) + c_m v, set-valued at v = 0 (stiction).
    Stribeck,
    /// Coulomb + viscous: τ_c sgn(v) + c_m v, set-valued at v = 0.
    CoulombViscous,
}

impl FrictionKind {
    /// Parses the `model` attribute value.
    pub fn parse(s: &str) -> Option<FrictionKind> {
        match s {
            "lugre" => Some(FrictionKind::Lugre),
            "stribeck" => Some(FrictionKind::Stribeck),
            "coulomb_viscous" => Some(FrictionKind::CoulombViscous),
            _ => None,
        }
    }
}

/// Friction parameters for one direction of motion (magnitudes, all ≥ 0).
///
/// Steady-state map for this direction: |τ_f|(v) = g(v) + c_m |v| with
/// g(v) = τ_c + (τ_s − τ_c) exp(−(v/v_s)²) (thesis ch.2 eq.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Branch {
    /// Stiction level τ_s, N·m.
    pub stiction: f64,
    /// Coulomb level τ_c, N·m.
    pub coulomb: f64,
    /// Stribeck velocity v_s, rad/s (> 0).
    pub stribeck_velocity: f64,
    /// Viscous coefficient c_m (= σ2), N·m·s/rad.
    pub viscous: f64,
}

impl Branch {
    /// g(v) = τ_c + (τ_s − τ_c) exp(−(v/v_s)²), N·m.
    pub fn g(&self, v: f64) -> f64 {
        let r = v / self.stribeck_velocity;
        self.coulomb + (self.stiction - self.coulomb) * (-r * r).exp()
    }
}

/// Complete friction parameter set of a joint, as read from `<flexarm:friction>` or a preset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrictionSpec {
    /// Model family.
    pub kind: FrictionKind,
    /// Parameters for v > 0.
    pub positive: Branch,
    /// Parameters for v < 0 (magnitudes).
    pub negative: Branch,
    /// LuGre bristle stiffness σ0, N·m/rad (LuGre only).
    pub sigma0: f64,
    /// LuGre bristle damping σ1, N·m·s/rad (LuGre only).
    pub sigma1: f64,
    /// Stiction level when the joint comes to rest (decelerating), for v > 0 and v < 0,
    /// N·m; `None` = same as `stiction` (LuGre only; start/end stiction difference; guide, the realistic plant).
    pub stiction_end: Option<(f64, f64)>,
}

/// Default LuGre bristle stiffness for the thesis presets, N·m/rad (link side).
///
/// The thesis never gives σ0. Harmonic drives show a pre-sliding (micro-slip) range of a few
/// 1e-5 rad at the output before gross sliding; with the fitted friction levels of
/// 0.5–2 N·m, σ0 = τ_s / δ_presliding ≈ 1 N·m / 1e-5 rad = 1e5 N·m/rad. This also sits well
/// above the joint spring stiffness (3–30 N·m/rad), so the bristles never dominate the
/// compliance, and inside the 1e4–1e6 range of the literature (Canudas de Wit et al. 1995;
/// Tjahjowidodo et al. 2007 for harmonic drives).
pub const DEFAULT_SIGMA0: f64 = 1.0e5;

/// Default LuGre bristle damping for the thesis presets, N·m·s/rad.
///
/// Chosen to damp the bristle mode of the smallest thesis rotor critically:
/// σ1 = 2 √(σ0 J) with J = 0.0094 kg·m² (TRLFJ elbow, link side) and σ0 = 1e5 gives ≈ 61;
/// rounded to 60. Larger rotors are then slightly under-damped, as is usual.
pub const DEFAULT_SIGMA1: f64 = 60.0;

/// The numeric parameters of a friction law as the files spell them: the attributes of
/// URDF `<flexarm:friction>` beside `model` and `preset`, and the keys of a scenario's
/// `[plant.true_friction.<joint>]` / `[plant.model_friction.<joint>]` beside `scale`. N·m,
/// rad/s, N·m·s/rad (viscous), N·m/rad (σ0), N·m·s/rad (σ1).
pub const PARAMETERS: [&str; 12] = [
    "stiction",
    "coulomb",
    "stribeck_velocity",
    "viscous",
    "stiction_neg",
    "coulomb_neg",
    "stribeck_velocity_neg",
    "viscous_neg",
    "sigma0",
    "sigma1",
    "stiction_end",
    "stiction_end_neg",
];

/// Named parameter sets of the thesis (thesis ch.2 eq.7–8, ch.3 eq.10).
pub fn preset(name: &str) -> Option<FrictionSpec> {
    // Fits are τ = ±[τ_c + (τ_s − τ_c) exp(−(v/v_s)²)] + c_m v; the printed constant is
    // τ_c and the exponential coefficient is τ_s − τ_c.
    let b = |tc: f64, ds: f64, vs: f64, cm: f64| Branch {
        stiction: tc + ds,
        coulomb: tc,
        stribeck_velocity: vs,
        viscous: cm,
    };
    let (pos, neg) = match name {
        "trlfj_shoulder" => (
            b(1.5729, -0.7919, 0.1900, 3.2587),
            b(1.9882, -0.8465, 0.1991, 2.9333),
        ),
        "trlfj_elbow" => (
            b(0.6761, -0.2992, 0.6050, 0.2532),
            b(0.6826, -0.2802, 0.4824, 0.3007),
        ),
        "srlfj" => (b(1.57, -0.792, 0.190, 3.26), b(1.99, -0.847, 0.199, 2.93)),
        _ => return None,
    };
    Some(FrictionSpec {
        kind: FrictionKind::Lugre,
        positive: pos,
        negative: neg,
        sigma0: DEFAULT_SIGMA0,
        sigma1: DEFAULT_SIGMA1,
        stiction_end: None,
    })
}

/// Names of the presets accepted by [`preset`].
pub const PRESET_NAMES: [&str; 3] = ["trlfj_shoulder", "trlfj_elbow", "srlfj"];

/// A friction parameter out of range ([`FrictionSpec::validate`]): the attribute (as the
/// URDF and scenario files spell it) and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrictionError {
    /// Not a finite number.
    #[error("{attribute} = {value} is not a finite number")]
    NotFinite {
        /// Attribute name (`coulomb`, `viscous_neg`, `sigma0`, …).
        attribute: String,
        /// Its value.
        value: f64,
    },
    /// Must be > 0.
    #[error("{attribute} = {value} must be > 0")]
    NotPositive {
        /// Attribute name.
        attribute: String,
        /// Its value.
        value: f64,
    },
    /// Must be ≥ 0.
    #[error("{attribute} = {value} must be ≥ 0")]
    Negative {
        /// Attribute name.
        attribute: String,
        /// Its value.
        value: f64,
    },
    /// LuGre's g(v) would vanish (thesis ch.2 eq.4): neither level is > 0 on one branch.
    #[error(
        "LuGre needs stiction{suffix} or coulomb{suffix} > 0 (g(v) > 0), got \
         stiction{suffix} = {stiction} and coulomb{suffix} = {coulomb}"
    )]
    NoLugreLevel {
        /// Branch: "" (positive velocities) or "_neg".
        suffix: &'static str,
        /// The branch's stiction level, N·m.
        stiction: f64,
        /// The branch's Coulomb level, N·m.
        coulomb: f64,
    },
}

impl FrictionError {
    /// The attribute(s) the error is about, as the files spell them.
    pub fn attributes(&self) -> Vec<String> {
        match self {
            FrictionError::NotFinite { attribute, .. }
            | FrictionError::NotPositive { attribute, .. }
            | FrictionError::Negative { attribute, .. } => vec![attribute.clone()],
            FrictionError::NoLugreLevel { suffix, .. } => {
                vec![format!("stiction{suffix}"), format!("coulomb{suffix}")]
            }
        }
    }
}

impl FrictionSpec {
    /// A plain Coulomb + viscous spec (symmetric), e.g. from URDF `<dynamics friction>`.
    pub fn coulomb_viscous(coulomb: f64, viscous: f64) -> FrictionSpec {
        let br = Branch {
            stiction: coulomb,
            coulomb,
            stribeck_velocity: 1.0,
            viscous,
        };
        FrictionSpec {
            kind: FrictionKind::CoulombViscous,
            positive: br,
            negative: br,
            sigma0: DEFAULT_SIGMA0,
            sigma1: DEFAULT_SIGMA1,
            stiction_end: None,
        }
    }

    /// Checks every parameter; the error names the offending attribute and value.
    ///
    /// ```
    /// use flexarm::friction::{FrictionSpec, FrictionError};
    /// let mut f = FrictionSpec::coulomb_viscous(0.1, 0.01);
    /// f.positive.viscous = -1.0;
    /// assert_eq!(
    ///     f.validate(),
    ///     Err(FrictionError::Negative { attribute: "viscous".into(), value: -1.0 })
    /// );
    /// ```
    pub fn validate(&self) -> Result<(), FrictionError> {
        let check = |name: &str, v: f64, positive: bool| -> Result<(), FrictionError> {
            let attribute = name.to_string();
            if !v.is_finite() {
                return Err(FrictionError::NotFinite {
                    attribute,
                    value: v,
                });
            }
            if positive && v <= 0.0 {
                return Err(FrictionError::NotPositive {
                    attribute,
                    value: v,
                });
            }
            if v < 0.0 {
                return Err(FrictionError::Negative {
                    attribute,
                    value: v,
                });
            }
            Ok(())
        };
        for (suffix, br) in [("", &self.positive), ("_neg", &self.negative)] {
            check(&format!("coulomb{suffix}"), br.coulomb, false)?;
            check(&format!("viscous{suffix}"), br.viscous, false)?;
            if self.kind != FrictionKind::CoulombViscous {
                check(&format!("stiction{suffix}"), br.stiction, false)?;
                check(
                    &format!("stribeck_velocity{suffix}"),
                    br.stribeck_velocity,
                    true,
                )?;
            }
        }
        if self.kind == FrictionKind::Lugre {
            check("sigma0", self.sigma0, true)?;
            check("sigma1", self.sigma1, false)?;
            if let Some((p, n)) = self.stiction_end {
                check("stiction_end", p, false)?;
                check("stiction_end_neg", n, false)?;
            }
            for (suffix, br) in [("", &self.positive), ("_neg", &self.negative)] {
                if br.stiction.max(br.coulomb) <= 0.0 {
                    return Err(FrictionError::NoLugreLevel {
                        suffix,
                        stiction: br.stiction,
                        coulomb: br.coulomb,
                    });
                }
            }
        }
        Ok(())
    }

    /// Steady-state friction map τ_f(v) = sgn(v) g(v) + c_m v with the branch of v's sign,
    /// N·m (thesis ch.2 eq.5). Returns 0 at v = 0.
    pub fn steady_state(&self, v: f64) -> f64 {
        if v > 0.0 {
            let b = &self.positive;
            match self.kind {
                FrictionKind::CoulombViscous => b.coulomb + b.viscous * v,
                _ => b.g(v) + b.viscous * v,
            }
        } else if v < 0.0 {
            let b = &self.negative;
            match self.kind {
                FrictionKind::CoulombViscous => -b.coulomb + b.viscous * v,
                _ => -b.g(v) + b.viscous * v,
            }
        } else {
            0.0
        }
    }

    /// Breakaway (static) friction level for a push in the direction `sign` (±1), N·m:
    /// the largest torque that does not start gross sliding.
    pub fn breakaway_level(&self, sign: f64) -> f64 {
        let b = if sign >= 0.0 {
            &self.positive
        } else {
            &self.negative
        };
        match self.kind {
            FrictionKind::CoulombViscous => b.coulomb,
            _ => b.stiction,
        }
    }
}
