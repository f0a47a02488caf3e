//! Scenario files (TOML): which robot, plant options, controller, desired motion and
//! simulation settings; and the runner that executes them and writes the results.
//!
//! ```toml
//! name = "trlfj_appII_open_loop"
//! robot = "../urdf/trlfj_appII.urdf"   # relative to this file
//! gravity = [0.0, 0.0, 0.0]            # m/s², base frame
//! tip_link = "payload"                 # optional: default the last link
//!
//! [simulation]
//! dt = 1e-4                # s
//! duration = 2.0           # s
//! integrator = "rk4"       # or "semi_implicit_euler"
//! rotor_coupling = "full"  # "reduced" | "full" | "thesis"
//!
//! [controller]
//! kind = "open_loop"
//! torque = { shoulder = 0.3, elbow = 0.1 }   # N·m; a number or a signal table per joint
//!
//! [trajectory]             # optional desired link motion (metrics, controllers)
//! shoulder = { kind = "polynomial", order = 9, target = 1.0, duration = 2.0 }
//! ```
//!
//! Unknown keys are errors.

pub mod report;
pub mod runner;

use crate::control::trajectory::ReferenceSpec;
use crate::dynamics::{Integrator, RotorCoupling};
use crate::friction::{self, FrictionKind, FrictionSpec};
use crate::model::{Model, urdf};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Error loading or validating a scenario; the message names the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// File not readable.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// File.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax or schema error (unknown key, wrong type…).
    #[error("{file}: {message}")]
    Parse {
        /// File.
        file: String,
        /// Parser message with the key and position.
        message: String,
    },
    /// A value is wrong.
    #[error("{file}: key '{key}': {message}")]
    Invalid {
        /// File.
        file: String,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The robot description failed to load.
    #[error(transparent)]
    Model(#[from] urdf::ModelError),
}

/// Simulation settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Integration step Δt, s.
    pub dt: f64,
    /// Simulated duration, s.
    pub duration: f64,
    /// Integrator (default RK4).
    #[serde(default = "default_integrator")]
    pub integrator: Integrator,
    /// Rotor coupling variant (default full).
    #[serde(default = "default_coupling")]
    pub rotor_coupling: RotorCoupling,
    /// Steps between rows of `timeseries.csv`; default: every step up to 20 000 rows.
    pub record_every: Option<usize>,
    /// Simulation backend: "native" (flexarm's own dynamics, default) or "rapier".
    #[serde(default)]
    pub backend: Backend,
}

/// Which engine simulates the plant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// flexarm's native dynamics (any rotor coupling, RK4 / semi-implicit Euler).
    #[default]
    Native,
    /// A rapier multibody (`full` coupling; rapier's own integrator at Δt).
    Rapier,
}

fn default_integrator() -> Integrator {
    Integrator::Rk4
}
fn default_coupling() -> RotorCoupling {
    RotorCoupling::Full
}

/// Initial state, per joint name (missing joints start at 0). rad, rad/s.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Link positions.
    #[serde(default)]
    pub q_link: BTreeMap<String, f64>,
    /// Motor positions (compliant joints; default: equal to the link position).
    #[serde(default)]
    pub q_motor: BTreeMap<String, f64>,
    /// Link velocities.
    #[serde(default)]
    pub v_link: BTreeMap<String, f64>,
    /// Motor velocities (default: equal to the link velocity).
    #[serde(default)]
    pub v_motor: BTreeMap<String, f64>,
}

/// A torque given as a constant or as a time signal.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum SignalSpec {
    /// Constant value.
    Value(f64),
    /// A signal (`kind = "table" | "ramp" | …`).
    Signal(ReferenceSpec),
}

/// Controller section.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// Motor torques as functions of time, N·m; joints not listed get 0.
    OpenLoop {
        /// Per joint name.
        #[serde(default)]
        torque: BTreeMap<String, SignalSpec>,
    },
    /// Rigid computed torque τ_c0 = ID_rigid(q_d) + PID on the link error (SPEC §3.2).
    Rigid {
        /// Internal model variant: "reduced" or "full" (default full).
        #[serde(default = "default_coupling")]
        model: RotorCoupling,
        /// Link PID [K_P, K_D, K_I] per joint.
        gains: BTreeMap<String, [f64; 3]>,
        /// Gains of the unit-inertia error equation e⃛ + K_D ë + K_P ė + K_I e = 0, scaled
        /// by the rigid mass matrix (default, the thesis' form); false: plain N·m/rad gains.
        #[serde(default = "default_true")]
        normalize_gains: bool,
        /// Friction compensator.
        #[serde(default)]
        compensator: CompensatorSpec,
    },
    /// Composite controller: τ_c0 + J K⁻¹ σ̈0 plus fast feedback on η = σ − σ0 (SPEC §3.3).
    Composite {
        /// Internal model variant: "reduced" or "full" (default full).
        #[serde(default = "default_coupling")]
        model: RotorCoupling,
        /// Link PID [K_P, K_D, K_I] per joint.
        gains: BTreeMap<String, [f64; 3]>,
        /// As for `rigid`.
        #[serde(default = "default_true")]
        normalize_gains: bool,
        /// Fast gains [K_P,f (–), K_D,f (s)] per compliant joint; default by the damping rule
        /// with `fast_kp` and `fast_zeta`.
        #[serde(default)]
        fast: BTreeMap<String, [f64; 2]>,
        /// K_P,f of the default rule (default 1).
        #[serde(default = "default_fast_kp")]
        fast_kp: f64,
        /// Damping ratio of the default rule (default 0.7).
        #[serde(default = "default_fast_zeta")]
        fast_zeta: f64,
        /// Friction compensator.
        #[serde(default)]
        compensator: CompensatorSpec,
    },
    /// Swarm controller: inverse dynamics + variable-gain PID (SPEC §3.4).
    Swarm {
        /// Internal model variant (default full).
        #[serde(default = "default_coupling")]
        model: RotorCoupling,
        /// Initial [K_P, K_D, K_I] per joint of the unit-inertia error equation (thesis:
        /// shoulder [300, 40, 1], elbow [60, 5, 1]).
        initial_gains: BTreeMap<String, [f64; 3]>,
        /// α for [P, D, I], 1/(rad·s) (default 20 each).
        #[serde(default = "default_swarm_coef")]
        alpha: [f64; 3],
        /// β for [P, D, I], 1/(m·s) (default 20 each).
        #[serde(default = "default_swarm_coef")]
        beta: [f64; 3],
        /// Gain update period Δ, s (default 0.01).
        #[serde(default = "default_update_period")]
        update_period: f64,
        /// Freeze time, s (default: the end of the desired motion, t_f).
        freeze_at: Option<f64>,
        /// Friction compensator.
        #[serde(default)]
        compensator: CompensatorSpec,
    },
}

fn default_swarm_coef() -> [f64; 3] {
    [20.0; 3]
}
fn default_update_period() -> f64 {
    0.01
}

/// Friction compensator of a model-based controller.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CompensatorSpec {
    /// None.
    #[default]
    None,
    /// LuGre-PD: the assumed steady-state map (`[plant.model_friction]`, default the true
    /// friction) plus PD on the motor error (SPEC §3.5).
    LugrePd {
        /// Map velocity: "desired" (default) or "measured".
        #[serde(default = "default_map_velocity")]
        velocity: crate::control::compensate::MapVelocity,
        /// Motor PD [K_p N·m/rad, K_d N·m·s/rad] per joint (thesis: shoulder [500, 40],
        /// elbow [15, 8]).
        gains: BTreeMap<String, [f64; 2]>,
        /// Use the friction map (false: the motor PD alone).
        #[serde(default = "default_true")]
        use_map: bool,
    },
    /// Work–Energy: s (a + b t) for 0 < t < −a/b, plus c_m θ̇ (SPEC §3.5). `flexarm identify
    /// work-energy` computes a and b.
    WorkEnergy {
        /// Breakaway torque a per joint, N·m (joints not listed: 0).
        #[serde(default)]
        a: BTreeMap<String, f64>,
        /// Slope b per joint, N·m/s (joints not listed: 0).
        #[serde(default)]
        b: BTreeMap<String, f64>,
        /// c_m per joint, N·m·s/rad (default: the viscous coefficient of the model friction
        /// in the direction of the desired motion).
        #[serde(default)]
        viscous: BTreeMap<String, f64>,
    },
}

fn default_map_velocity() -> crate::control::compensate::MapVelocity {
    crate::control::compensate::MapVelocity::Desired
}

fn default_true() -> bool {
    true
}
fn default_fast_kp() -> f64 {
    1.0
}
fn default_fast_zeta() -> f64 {
    0.7
}

/// Plant options (SPEC §6: what made the experiments differ from simulation). Every option is
/// off unless the scenario sets it.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Joint friction of the plant: "urdf" (as the URDF says, the default) or "none".
    #[serde(default)]
    pub friction: PlantFriction,
    /// Per joint: changes to the plant's true friction on top of the URDF.
    #[serde(default)]
    pub true_friction: BTreeMap<String, FrictionOverride>,
    /// Per joint: the friction the controller's compensator assumes, as changes on top of the
    /// plant's true friction (default: the true parameters; compensators use its
    /// steady-state map).
    #[serde(default)]
    pub model_friction: BTreeMap<String, FrictionOverride>,
    /// Sampled control with zero-order hold at this rate, Hz (the thesis hardware: 1000);
    /// omitted: the controller runs at every integration step.
    pub control_rate_hz: Option<f64>,
    /// Encoder resolution on motors and links, rad/count (thesis hardware: 0.0015).
    pub encoder_resolution_rad: Option<f64>,
    /// Velocities from a first-order low-pass filtered difference of the encoder positions,
    /// with this cut-off, Hz; omitted: exact velocities.
    pub velocity_filter_hz: Option<f64>,
    /// Amplifier current limit per joint, A (with `torque_constant_nm_per_a` gives the
    /// motor torque limit, link side).
    #[serde(default)]
    pub current_limit_a: BTreeMap<String, f64>,
    /// Torque constant per joint, N·m/A, link side (thesis: 8.92 shoulder, 1.31 elbow).
    #[serde(default)]
    pub torque_constant_nm_per_a: BTreeMap<String, f64>,
    /// The true arm where it differs from the URDF (`[plant.robot.joints.<joint>]`,
    /// `[plant.robot.links.<link>]`): the plant simulates these values while the controllers'
    /// internal models keep the URDF's (an uncertain or mis-identified plant). Sweep paths
    /// `robot.…` are short for `plant.robot.…`.
    #[serde(default)]
    pub robot: PlantRobotSpec,
}

/// Differences of the true arm from its URDF (see [`PlantSpec::robot`]).
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlantRobotSpec {
    /// Per joint name.
    #[serde(default)]
    pub joints: BTreeMap<String, JointEdit>,
    /// Per URDF link name.
    #[serde(default)]
    pub links: BTreeMap<String, LinkEdit>,
}

/// True values of a joint that differ from the URDF; each replaces the URDF's value.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct JointEdit {
    /// Spring stiffness k, N·m/rad (compliant joints only).
    pub stiffness: Option<f64>,
    /// Spring damping d, N·m·s/rad (compliant joints only).
    pub damping: Option<f64>,
    /// Link-side rotor inertia J, kg·m² (joints with a rotor only).
    pub rotor_inertia: Option<f64>,
    /// Gear ratio N (joints with a rotor only).
    pub gear_ratio: Option<f64>,
}

/// Changes to a link of the true arm.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinkEdit {
    /// A point mass at the link frame's origin (e.g. a payload at the tip frame), kg, added to
    /// the body the link belongs to.
    pub added_mass: Option<f64>,
}

/// Changes to a joint's friction parameters (same names as the URDF `<flexarm:friction>`
/// attributes), applied on top of a base set; `scale` multiplies every level (stiction,
/// Coulomb, viscous, end stiction) of both directions, e.g. 1.1 for +10 %.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct FrictionOverride {
    /// lugre | stribeck | coulomb_viscous
    pub model: Option<String>,
    /// trlfj_shoulder | trlfj_elbow | srlfj: replaces the base set.
    pub preset: Option<String>,
    pub scale: Option<f64>,
    pub stiction: Option<f64>,
    pub coulomb: Option<f64>,
    pub stribeck_velocity: Option<f64>,
    pub viscous: Option<f64>,
    pub stiction_neg: Option<f64>,
    pub coulomb_neg: Option<f64>,
    pub stribeck_velocity_neg: Option<f64>,
    pub viscous_neg: Option<f64>,
    pub sigma0: Option<f64>,
    pub sigma1: Option<f64>,
    pub stiction_end: Option<f64>,
    pub stiction_end_neg: Option<f64>,
}

impl FrictionOverride {
    /// Applies the changes to `base` (None: no friction so far); the error names the key.
    pub fn apply(&self, base: Option<FrictionSpec>) -> Result<FrictionSpec, String> {
        let mut spec = match (&self.preset, base) {
            (Some(p), _) => friction::preset(p).ok_or_else(|| {
                format!(
                    "preset: unknown preset '{p}' (known: {})",
                    friction::PRESET_NAMES.join(", ")
                )
            })?,
            (None, Some(b)) => b,
            (None, None) => {
                let c = self.coulomb.ok_or(
                    "the joint has no friction to modify: give a preset, or at least coulomb",
                )?;
                FrictionSpec::coulomb_viscous(c, self.viscous.unwrap_or(0.0))
            }
        };
        if let Some(m) = &self.model {
            spec.kind = FrictionKind::parse(m).ok_or_else(|| {
                format!("model: unknown friction model '{m}' (lugre, stribeck, coulomb_viscous)")
            })?;
        }
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut spec.positive.stiction, self.stiction);
        set(&mut spec.positive.coulomb, self.coulomb);
        set(&mut spec.positive.stribeck_velocity, self.stribeck_velocity);
        set(&mut spec.positive.viscous, self.viscous);
        set(&mut spec.negative.stiction, self.stiction_neg);
        set(&mut spec.negative.coulomb, self.coulomb_neg);
        set(
            &mut spec.negative.stribeck_velocity,
            self.stribeck_velocity_neg,
        );
        set(&mut spec.negative.viscous, self.viscous_neg);
        set(&mut spec.sigma0, self.sigma0);
        set(&mut spec.sigma1, self.sigma1);
        if self.stiction_end.is_some() || self.stiction_end_neg.is_some() {
            let p = self.stiction_end.unwrap_or(spec.positive.stiction);
            spec.stiction_end = Some((p, self.stiction_end_neg.unwrap_or(p)));
        }
        if let Some(k) = self.scale {
            if !(k.is_finite() && k >= 0.0) {
                return Err(format!("scale: {k} must be a finite factor ≥ 0"));
            }
            for b in [&mut spec.positive, &mut spec.negative] {
                b.stiction *= k;
                b.coulomb *= k;
                b.viscous *= k;
            }
            spec.stiction_end = spec.stiction_end.map(|(p, n)| (p * k, n * k));
        }
        spec.validate()?;
        Ok(spec)
    }
}

/// Plant friction selection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantFriction {
    /// Friction as given in the URDF.
    #[default]
    Urdf,
    /// No friction at all.
    None,
}

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Name, used in outputs.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// URDF path, relative to the scenario file.
    pub robot: String,
    /// Gravity in the base frame, m/s².
    #[serde(default)]
    pub gravity: [f64; 3],
    /// Link whose origin is the tip (default: the last link of the chain).
    pub tip_link: Option<String>,
    /// Simulation settings.
    pub simulation: SimulationSpec,
    /// Initial state.
    #[serde(default)]
    pub initial: InitialSpec,
    /// Plant options.
    #[serde(default)]
    pub plant: PlantSpec,
    /// Controller.
    pub controller: ControllerSpec,
    /// Desired link motion per joint name.
    #[serde(default)]
    pub trajectory: BTreeMap<String, ReferenceSpec>,
    /// Settings of `flexarm identify friction` (defaults when omitted).
    pub identification: Option<crate::identify::IdentificationSpec>,
}

/// A loaded, validated scenario with its robot model.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The parsed file.
    pub spec: ScenarioSpec,
    /// Where it came from (a path or `builtin:…`).
    pub source: String,
    /// The robot as the URDF describes it, with the plant's true friction and gravity applied:
    /// what the controllers' internal models use.
    pub model: Model,
    /// The true arm the plant simulates: `model` with the `[plant.robot]` changes.
    pub plant_model: Model,
    /// Tip frame index in `model.frames`.
    pub tip_frame: usize,
}

/// The built-in default scenario (app.II open-loop TRLFJ) and its URDF, embedded so that
/// `flexarm run` works from any directory.
pub const BUILTIN_SCENARIO: &str = include_str!("../../scenarios/trlfj_appII_open_loop.toml");
/// URDF of the built-in scenario.
pub const BUILTIN_URDF: &str = include_str!("../../urdf/trlfj_appII.urdf");

impl Scenario {
    /// Loads a scenario file and its robot.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            file: file.clone(),
            source: e,
        })?;
        let spec = parse_spec(&text, &file)?;
        let urdf_path: PathBuf = urdf::resolve_relative(path, &spec.robot);
        let model = urdf::load_file(&urdf_path)?;
        Self::assemble(spec, file, model)
    }

    /// The built-in default scenario.
    pub fn builtin() -> Scenario {
        let file = "builtin:scenarios/trlfj_appII_open_loop.toml".to_string();
        let spec = parse_spec(BUILTIN_SCENARIO, &file).expect("built-in scenario parses");
        let model = urdf::load_str(BUILTIN_URDF, "builtin:urdf/trlfj_appII.urdf")
            .expect("built-in URDF loads");
        Self::assemble(spec, file, model).expect("built-in scenario is valid")
    }

    /// The plant's true friction of joint `j` (None: frictionless).
    pub fn true_friction(&self, j: usize) -> Option<FrictionSpec> {
        match self.spec.plant.friction {
            PlantFriction::None => None,
            PlantFriction::Urdf => {
                let jt = &self.model.joints[j];
                jt.friction.or_else(|| {
                    (jt.coulomb_friction > 0.0)
                        .then(|| FrictionSpec::coulomb_viscous(jt.coulomb_friction, 0.0))
                })
            }
        }
    }

    /// The friction the controller's compensator assumes for joint `j`.
    pub fn model_friction(&self, j: usize) -> Option<FrictionSpec> {
        let name = &self.model.joints[j].name;
        match self.spec.plant.model_friction.get(name) {
            Some(o) => o.apply(self.true_friction(j)).ok(),
            None => self.true_friction(j),
        }
    }

    /// Validates a parsed spec against its model.
    pub fn assemble(
        spec: ScenarioSpec,
        file: String,
        model: Model,
    ) -> Result<Scenario, ScenarioError> {
        let inv = |key: &str, message: String| ScenarioError::Invalid {
            file: file.clone(),
            key: key.to_string(),
            message,
        };
        let sim = &spec.simulation;
        if !(sim.dt.is_finite() && sim.dt > 0.0) {
            return Err(inv(
                "simulation.dt",
                format!("{} must be a positive number of seconds", sim.dt),
            ));
        }
        if !(sim.duration.is_finite() && sim.duration > 0.0) {
            return Err(inv(
                "simulation.duration",
                format!("{} must be a positive number of seconds", sim.duration),
            ));
        }
        if sim.duration / sim.dt > 1e9 {
            return Err(inv("simulation.dt", "more than 1e9 steps requested".into()));
        }
        if sim.record_every == Some(0) {
            return Err(inv("simulation.record_every", "must be ≥ 1".into()));
        }
        if spec.gravity.iter().any(|g| !g.is_finite()) {
            return Err(inv("gravity", format!("{:?} must be finite", spec.gravity)));
        }
        let known = |section: &str,
                     names: &mut dyn Iterator<Item = &String>|
         -> Result<(), ScenarioError> {
            for n in names {
                if model.joint_index(n).is_none() {
                    return Err(inv(
                        &format!("{section}.{n}"),
                        format!(
                            "no movable joint '{n}' in robot '{}' (joints: {})",
                            model.name,
                            model
                                .joints
                                .iter()
                                .map(|j| j.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ));
                }
            }
            Ok(())
        };
        let check_compensator = |c: &CompensatorSpec| -> Result<(), ScenarioError> {
            match c {
                CompensatorSpec::None => Ok(()),
                CompensatorSpec::LugrePd { gains, .. } => {
                    known("controller.compensator.gains", &mut gains.keys())
                }
                CompensatorSpec::WorkEnergy { a, b, viscous } => {
                    for (key, map) in [("a", a), ("b", b), ("viscous", viscous)] {
                        known(&format!("controller.compensator.{key}"), &mut map.keys())?;
                        for (j, v) in map {
                            if !v.is_finite() {
                                return Err(inv(
                                    &format!("controller.compensator.{key}.{j}"),
                                    format!("{v} is not finite"),
                                ));
                            }
                        }
                    }
                    Ok(())
                }
            }
        };
        known("initial.q_link", &mut spec.initial.q_link.keys())?;
        known("initial.q_motor", &mut spec.initial.q_motor.keys())?;
        known("initial.v_link", &mut spec.initial.v_link.keys())?;
        known("initial.v_motor", &mut spec.initial.v_motor.keys())?;
        known("trajectory", &mut spec.trajectory.keys())?;
        for (sec, map) in [
            ("initial.q_link", &spec.initial.q_link),
            ("initial.q_motor", &spec.initial.q_motor),
            ("initial.v_link", &spec.initial.v_link),
            ("initial.v_motor", &spec.initial.v_motor),
        ] {
            for (k, v) in map {
                if !v.is_finite() {
                    return Err(inv(&format!("{sec}.{k}"), format!("{v} is not finite")));
                }
            }
        }
        for (k, t) in &spec.trajectory {
            t.build()
                .map_err(|e| inv(&format!("trajectory.{k}"), e.to_string()))?;
        }
        match &spec.controller {
            ControllerSpec::Swarm {
                initial_gains,
                alpha,
                beta,
                update_period,
                compensator,
                ..
            } => {
                known("controller.initial_gains", &mut initial_gains.keys())?;
                for (k, g) in initial_gains {
                    if g.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                        return Err(inv(
                            &format!("controller.initial_gains.{k}"),
                            format!("{g:?} must be finite and ≥ 0"),
                        ));
                    }
                }
                for (k, v) in [("alpha", alpha), ("beta", beta)] {
                    if v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                        return Err(inv(
                            &format!("controller.{k}"),
                            format!("{v:?} must be finite and ≥ 0"),
                        ));
                    }
                }
                if !(update_period.is_finite() && *update_period > 0.0) {
                    return Err(inv(
                        "controller.update_period",
                        format!("{update_period} must be > 0"),
                    ));
                }
                check_compensator(compensator)?;
            }
            ControllerSpec::Rigid {
                gains, compensator, ..
            }
            | ControllerSpec::Composite {
                gains, compensator, ..
            } => {
                known("controller.gains", &mut gains.keys())?;
                check_compensator(compensator)?;
                for (k, g) in gains {
                    if g.iter().any(|v| !v.is_finite()) {
                        return Err(inv(
                            &format!("controller.gains.{k}"),
                            format!("{g:?} must be finite"),
                        ));
                    }
                }
                if let ControllerSpec::Composite {
                    fast,
                    fast_zeta,
                    fast_kp,
                    ..
                } = &spec.controller
                {
                    known("controller.fast", &mut fast.keys())?;
                    if !(fast_zeta.is_finite() && *fast_zeta > 0.0) {
                        return Err(inv(
                            "controller.fast_zeta",
                            format!("{fast_zeta} must be > 0"),
                        ));
                    }
                    if !fast_kp.is_finite() {
                        return Err(inv(
                            "controller.fast_kp",
                            format!("{fast_kp} must be finite"),
                        ));
                    }
                }
            }
            ControllerSpec::OpenLoop { torque } => {
                known("controller.torque", &mut torque.keys())?;
                for (k, s) in torque {
                    match s {
                        SignalSpec::Value(v) if !v.is_finite() => {
                            return Err(inv(
                                &format!("controller.torque.{k}"),
                                format!("{v} is not finite"),
                            ));
                        }
                        SignalSpec::Signal(r) => {
                            r.build().map_err(|e| {
                                inv(&format!("controller.torque.{k}"), e.to_string())
                            })?;
                        }
                        _ => {}
                    }
                }
            }
        }
        if let Some(id) = &spec.identification {
            id.validate().map_err(|(k, m)| inv(&k, m))?;
            if let Some(js) = &id.joints {
                known("identification.joints", &mut js.iter())?;
            }
            if let crate::identify::PerJoint::Each(m) = &id.pid_bandwidth_hz {
                known("identification.pid_bandwidth_hz", &mut m.keys())?;
            }
        }
        let p = &spec.plant;
        known("plant.true_friction", &mut p.true_friction.keys())?;
        known("plant.model_friction", &mut p.model_friction.keys())?;
        known("plant.current_limit_a", &mut p.current_limit_a.keys())?;
        known(
            "plant.torque_constant_nm_per_a",
            &mut p.torque_constant_nm_per_a.keys(),
        )?;
        let positive = |key: &str, v: Option<f64>| -> Result<(), ScenarioError> {
            match v {
                Some(x) if !(x.is_finite() && x > 0.0) => {
                    Err(inv(key, format!("{x} must be a positive number")))
                }
                _ => Ok(()),
            }
        };
        positive("plant.control_rate_hz", p.control_rate_hz)?;
        positive("plant.encoder_resolution_rad", p.encoder_resolution_rad)?;
        positive("plant.velocity_filter_hz", p.velocity_filter_hz)?;
        for (k, v) in p.current_limit_a.iter().chain(&p.torque_constant_nm_per_a) {
            positive(&format!("plant.{k}"), Some(*v))?;
        }
        for k in p.current_limit_a.keys() {
            if !p.torque_constant_nm_per_a.contains_key(k) {
                return Err(inv(
                    &format!("plant.current_limit_a.{k}"),
                    "needs plant.torque_constant_nm_per_a for the same joint".into(),
                ));
            }
        }
        if let Some(rate) = p.control_rate_hz {
            let ratio = 1.0 / (rate * sim.dt);
            if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
                return Err(inv(
                    "plant.control_rate_hz",
                    format!(
                        "the control period 1/{rate} s must be a whole multiple of simulation.dt = {} s",
                        sim.dt
                    ),
                ));
            }
        }
        let mut model = model;
        for (name, o) in &p.true_friction {
            let j = model.joint_index(name).expect("checked above");
            let base = model.joints[j].friction;
            let spec_j = o
                .apply(base)
                .map_err(|e| inv(&format!("plant.true_friction.{name}"), e))?;
            model = model.with_joints_edited(|i, jt| {
                if i == j {
                    jt.friction = Some(spec_j);
                }
            });
        }
        for (name, o) in &p.model_friction {
            let j = model.joint_index(name).expect("checked above");
            o.apply(model.joints[j].friction)
                .map_err(|e| inv(&format!("plant.model_friction.{name}"), e))?;
        }
        let tip_frame = match &spec.tip_link {
            Some(l) => model.frame_index(l).ok_or_else(|| {
                inv(
                    "tip_link",
                    format!("no link '{l}' in robot '{}'", model.name),
                )
            })?,
            None => model.default_tip_frame(),
        };
        let model = model.with_gravity(nalgebra::Vector3::from(spec.gravity));
        let plant_model = apply_plant_robot(&model, &p.robot).map_err(|(k, m)| inv(&k, m))?;
        crate::dynamics::Dynamics::new(
            std::sync::Arc::new(plant_model.clone()),
            spec.simulation.rotor_coupling,
        )
        .map_err(|e| inv("simulation.rotor_coupling", e.to_string()))?;
        Ok(Scenario {
            spec,
            source: file,
            model,
            plant_model,
            tip_frame,
        })
    }
}

/// The true arm: `model` with the `[plant.robot]` changes; the error is (key, message).
fn apply_plant_robot(model: &Model, edits: &PlantRobotSpec) -> Result<Model, (String, String)> {
    let mut out = model.clone();
    for (name, e) in &edits.joints {
        let key = |f: &str| format!("plant.robot.joints.{name}.{f}");
        let Some(j) = model.joint_index(name) else {
            return Err((
                format!("plant.robot.joints.{name}"),
                format!(
                    "no movable joint '{name}' in robot '{}' (joints: {})",
                    model.name,
                    model
                        .joints
                        .iter()
                        .map(|j| j.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        };
        let jt = &mut out.joints[j];
        let check = |f: &str, v: f64, strictly: bool| -> Result<f64, (String, String)> {
            if !v.is_finite() || v < 0.0 || (strictly && v <= 0.0) {
                let bound = if strictly { "> 0" } else { "≥ 0" };
                return Err((key(f), format!("{v} must be finite and {bound}")));
            }
            Ok(v)
        };
        if e.stiffness.is_some() || e.damping.is_some() {
            let Some(c) = jt.compliance.as_mut() else {
                let f = if e.stiffness.is_some() {
                    "stiffness"
                } else {
                    "damping"
                };
                return Err((
                    key(f),
                    format!("joint '{name}' is rigid in the URDF (no <flexarm:compliance>)"),
                ));
            };
            if let Some(k) = e.stiffness {
                c.stiffness = check("stiffness", k, true)?;
            }
            if let Some(d) = e.damping {
                c.damping = check("damping", d, false)?;
            }
        }
        if e.rotor_inertia.is_some() || e.gear_ratio.is_some() {
            let Some(r) = jt.rotor.as_mut() else {
                let f = if e.rotor_inertia.is_some() {
                    "rotor_inertia"
                } else {
                    "gear_ratio"
                };
                return Err((
                    key(f),
                    format!("joint '{name}' has no rotor in the URDF (no <flexarm:rotor>)"),
                ));
            };
            if let Some(v) = e.rotor_inertia {
                r.inertia = check("rotor_inertia", v, true)?;
            }
            if let Some(v) = e.gear_ratio {
                r.gear_ratio = check("gear_ratio", v, true)?;
            }
        }
    }
    for (name, e) in &edits.links {
        let Some(f) = model.frame_index(name) else {
            return Err((
                format!("plant.robot.links.{name}"),
                format!(
                    "no link '{name}' in robot '{}' (links: {})",
                    model.name,
                    model
                        .frames
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        };
        if let Some(m) = e.added_mass {
            if !(m.is_finite() && m >= 0.0) {
                return Err((
                    format!("plant.robot.links.{name}.added_mass"),
                    format!("{m} must be finite and ≥ 0"),
                ));
            }
            let fr = &model.frames[f];
            let Some(b) = fr.body else {
                return Err((
                    format!("plant.robot.links.{name}.added_mass"),
                    format!("link '{name}' is fixed to the base: a mass there does not move"),
                ));
            };
            let point = crate::model::Inertia {
                mass: m,
                com: fr.offset.translation.vector,
                inertia_com: nalgebra::Matrix3::zeros(),
            };
            out.bodies[b].inertia = out.bodies[b].inertia.combined(&point);
        }
    }
    Ok(out.with_joints_edited(|_, _| {}))
}

/// Parses scenario TOML text (`file` names it in errors).
pub fn parse_spec(text: &str, file: &str) -> Result<ScenarioSpec, ScenarioError> {
    toml::from_str(text).map_err(|e| ScenarioError::Parse {
        file: file.to_string(),
        message: e.to_string().trim_end().to_string(),
    })
}
