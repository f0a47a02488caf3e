//! The scenario file's schema (TOML, serde): every section and key, with units and defaults.
//! These are plain, unvalidated spec types; [`super::Scenario::assemble`] validates them
//! against the robot and builds the objects a run needs.

use crate::control::trajectory::ReferenceSpec;
use crate::dynamics::{Integrator, RotorCoupling};
use crate::friction::{self, FrictionKind, FrictionSpec};
use serde::Deserialize;
use std::collections::BTreeMap;

/// Simulation settings.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Integration step Δt, s.
    pub dt: f64,
    /// Simulated duration, s.
    pub duration: f64,
    /// Integrator of the native backend (default RK4, see [`SimulationSpec::integrator`]);
    /// `None` when the file does not set it. The rapier backend integrates with rapier's own
    /// semi-implicit Euler and refuses `rk4` set explicitly.
    #[serde(default)]
    pub integrator: Option<Integrator>,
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, serde::Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// flexarm's native dynamics (any rotor coupling, RK4 / semi-implicit Euler).
    #[default]
    Native,
    /// A rapier multibody (`full` coupling; rapier's own integrator at Δt).
    Rapier,
}

impl SimulationSpec {
    /// The native backend's integrator: the file's, else RK4.
    pub fn integrator(&self) -> Integrator {
        self.integrator.unwrap_or(Integrator::Rk4)
    }
}

fn default_coupling() -> RotorCoupling {
    RotorCoupling::Full
}

/// Initial state, per joint name (missing joints start at 0). rad, rad/s.
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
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
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum SignalSpec {
    /// Constant value.
    Value(f64),
    /// A signal (`kind = "table" | "ramp" | …`).
    Signal(ReferenceSpec),
}

/// Controller section.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// Motor torques as functions of time, N·m; joints not listed get 0.
    OpenLoop {
        /// Per joint name.
        #[serde(default)]
        torque: BTreeMap<String, SignalSpec>,
    },
    /// Rigid computed torque τ_c0 = ID_rigid(q_d) + PID on the link error (thesis ch.4 eq.4–8).
    Rigid {
        /// Internal model variant: "reduced" or "full" (default full).
        #[serde(default = "default_coupling")]
        model: RotorCoupling,
        /// Link PID [K_P, K_D, K_I] per joint.
        gains: BTreeMap<String, [f64; 3]>,
        /// Units of the gains: "unit_inertia" (default: scaled by the rigid mass matrix
        /// M_rigid(q_d), 1/s², 1/s, 1/s³) or "torque" (N·m/rad, N·m·s/rad, N·m/(rad·s), the
        /// thesis' ch.4 eq.6 as written); why the default: [`crate::control::pid::GainUnits`].
        #[serde(default)]
        gain_units: crate::control::pid::GainUnits,
        /// Friction compensator.
        #[serde(default)]
        compensator: CompensatorSpec,
    },
    /// Composite controller: τ_c0 + J K⁻¹ σ̈0 plus fast feedback on η = σ − σ0 (thesis ch.2 §4, ch.3 §4).
    Composite {
        /// Internal model variant: "reduced" or "full" (default full).
        #[serde(default = "default_coupling")]
        model: RotorCoupling,
        /// Link PID [K_P, K_D, K_I] per joint.
        gains: BTreeMap<String, [f64; 3]>,
        /// As for `rigid`.
        #[serde(default)]
        gain_units: crate::control::pid::GainUnits,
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
    /// Swarm controller: inverse dynamics + variable-gain PID (thesis ch.4 §4).
    Swarm {
        /// Internal model variant (default full).
        #[serde(default = "default_coupling")]
        model: RotorCoupling,
        /// Initial [K_P, K_D, K_I] per joint (thesis: shoulder [300, 40, 1], elbow
        /// [60, 5, 1]), in `gain_units`.
        initial_gains: BTreeMap<String, [f64; 3]>,
        /// As for `rigid`.
        #[serde(default)]
        gain_units: crate::control::pid::GainUnits,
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
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CompensatorSpec {
    /// None.
    #[default]
    None,
    /// LuGre-PD: the assumed steady-state map (`[plant.model_friction]`, default the true
    /// friction) plus PD on the motor error (thesis ch.4 eq.21).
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
    /// Work–Energy: s (a + b t) for 0 < t < −a/b, plus c_m θ̇ (thesis ch.3 §3.2). `flexarm identify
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

/// Plant options (guide, the realistic plant: what made the experiments differ from simulation). Every option is
/// off unless the scenario sets it.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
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
    /// Velocities from a second-order tracking observer of the encoder positions with this
    /// bandwidth, Hz, instead of the filtered difference (exclusive with
    /// `velocity_filter_hz`): [`crate::control::plant::TrackingObserver`].
    pub velocity_observer_hz: Option<f64>,
    /// Amplifier current limit per joint, A (with `torque_constant_nm_per_a` gives the
    /// motor torque limit, link side).
    #[serde(default)]
    pub current_limit_a: BTreeMap<String, f64>,
    /// Torque constant per joint, N·m/A, link side (thesis: 8.92 shoulder, 1.31 elbow).
    #[serde(default)]
    pub torque_constant_nm_per_a: BTreeMap<String, f64>,
    /// Saturate each motor torque at its joint's URDF `<limit effort>` (default true; the
    /// tighter of this and the current limit applies). `false` lets the controller apply any
    /// torque (`flexarm run --ignore-effort-limits`).
    #[serde(default = "d_true")]
    pub urdf_effort_limits: bool,
    /// The true arm where it differs from the URDF (`[plant.robot.joints.<joint>]`,
    /// `[plant.robot.links.<link>]`): the plant simulates these values while the controllers'
    /// internal models keep the URDF's (an uncertain or mis-identified plant). Sweep paths
    /// `robot.…` are short for `plant.robot.…`.
    #[serde(default)]
    pub robot: PlantRobotSpec,
}

impl Default for PlantSpec {
    fn default() -> Self {
        PlantSpec {
            friction: PlantFriction::default(),
            true_friction: BTreeMap::new(),
            model_friction: BTreeMap::new(),
            control_rate_hz: None,
            encoder_resolution_rad: None,
            velocity_filter_hz: None,
            velocity_observer_hz: None,
            current_limit_a: BTreeMap::new(),
            torque_constant_nm_per_a: BTreeMap::new(),
            urdf_effort_limits: true,
            robot: PlantRobotSpec::default(),
        }
    }
}

/// Differences of the true arm from its URDF (see [`PlantSpec::robot`]).
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize, schemars::JsonSchema)]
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
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize, schemars::JsonSchema)]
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
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkEdit {
    /// A point mass at the link frame's origin (e.g. a payload at the tip frame), kg, added to
    /// the body the link belongs to.
    pub added_mass: Option<f64>,
    /// Flexible links: the plant's bending stiffness EI times this factor (> 0).
    pub ei_scale: Option<f64>,
    /// Flexible links: `true` makes the plant's link rigid (its rigid shadow: the beam as a
    /// rigid rod), e.g. to measure what the flexibility costs a controller.
    pub rigid: Option<bool>,
}

/// Changes to a joint's friction parameters (same names as the URDF `<flexarm:friction>`
/// attributes), applied on top of a base set; `scale` multiplies every level (stiction,
/// Coulomb, viscous, end stiction) of both directions, e.g. 1.1 for +10 %.
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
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
    pub fn apply(&self, base: Option<FrictionSpec>) -> Result<FrictionSpec, FrictionOverrideError> {
        let mut spec = match (&self.preset, base) {
            (Some(p), _) => friction::preset(p)
                .ok_or_else(|| FrictionOverrideError::UnknownPreset { preset: p.clone() })?,
            (None, Some(b)) => b,
            (None, None) => {
                let c = self.coulomb.ok_or(FrictionOverrideError::NoBase)?;
                FrictionSpec::coulomb_viscous(c, self.viscous.unwrap_or(0.0))
            }
        };
        if let Some(m) = &self.model {
            spec.kind = FrictionKind::parse(m)
                .ok_or_else(|| FrictionOverrideError::UnknownModel { model: m.clone() })?;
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
                return Err(FrictionOverrideError::BadScale { scale: k });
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

/// Why a friction override ([`FrictionOverride::apply`]) does not apply; the message starts
/// with the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrictionOverrideError {
    /// `preset` names no preset.
    #[error("preset: unknown preset '{preset}' (known: {known})", known = friction::PRESET_NAMES.join(", "))]
    UnknownPreset {
        /// The name given.
        preset: String,
    },
    /// Neither a preset nor a base friction nor `coulomb`.
    #[error("the joint has no friction to modify: give a preset, or at least coulomb")]
    NoBase,
    /// `model` names no friction law.
    #[error("model: unknown friction model '{model}' (lugre, stribeck, coulomb_viscous)")]
    UnknownModel {
        /// The name given.
        model: String,
    },
    /// `scale` is negative or not finite.
    #[error("scale: {scale} must be a finite factor ≥ 0")]
    BadScale {
        /// The factor given.
        scale: f64,
    },
    /// A number beyond [`crate::model::urdf::MAX_MAGNITUDE`] in magnitude.
    #[error(
        "{key}: {shown} is beyond {max:e} in magnitude: not a physical value",
        shown = crate::model::input::num(*value),
        max = crate::model::urdf::MAX_MAGNITUDE
    )]
    TooLarge {
        /// The key.
        key: &'static str,
        /// Its value.
        value: f64,
    },
    /// The friction that results is out of range.
    #[error(transparent)]
    Friction(#[from] friction::FrictionError),
}

/// Plant friction selection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlantFriction {
    /// Friction as given in the URDF.
    #[default]
    Urdf,
    /// No friction at all.
    None,
}

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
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
    /// Changes to the robot of the URDF that everything sees — the controllers' internal
    /// models and the plant (`[robot_edits.joints.<joint>]`, `[robot_edits.links.<link>]`,
    /// the keys of `[plant.robot]`): a variant of a robot without a second URDF file.
    #[serde(default)]
    pub robot_edits: PlantRobotSpec,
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
    pub identification: Option<IdentificationSpec>,
    /// Reference models run alongside (flexible arms: the finite-element arm).
    #[serde(default)]
    pub reference: ReferenceModelsSpec,
}

/// `[reference]` section: independent models run under the same controller beside the
/// plant, their curves drawn next to the plant's.
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReferenceModelsSpec {
    /// Run the nonlinear floating-frame finite-element arm
    /// ([`crate::dynamics::beam::ffr`]) of a flexible-link robot.
    #[serde(default)]
    pub fe: bool,
    /// Hermite elements per link of that FE arm (default 10, the thesis' mesh).
    pub fe_elements: Option<usize>,
}

/// Most test speeds an identification may ask for.
pub const MAX_ID_SPEEDS: usize = 200;

/// `[identification]` section of a scenario.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IdentificationSpec {
    /// Joints to identify (default: every joint with friction).
    pub joints: Option<Vec<String>>,
    /// Explicit test speeds, rad/s (motor, link side); default: `n_speeds` log-spaced in
    /// [`speed_min`, `speed_max`].
    pub speeds: Option<Vec<f64>>,
    /// Lowest test speed, rad/s.
    #[serde(default = "d_speed_min")]
    pub speed_min: f64,
    /// Highest test speed, rad/s.
    #[serde(default = "d_speed_max")]
    pub speed_max: f64,
    /// Number of speeds (the thesis used 22–57 runs).
    #[serde(default = "d_n_speeds")]
    pub n_speeds: usize,
    /// Wanted duration of each constant-velocity segment, s.
    #[serde(default = "d_segment")]
    pub segment_s: f64,
    /// Largest triangle amplitude, rad.
    #[serde(default = "d_max_amp")]
    pub max_amplitude_rad: f64,
    /// Fraction of each segment skipped before averaging (PID and spring transients).
    #[serde(default = "d_settle")]
    pub settle_fraction: f64,
    /// Bandwidth of the position PID, Hz: one number, or a table per joint name (gains from the
    /// rotor inertia, see [`crate::control::pid::PidGains::for_inertia`]). With quantized encoders the bandwidth
    /// trades tracking against torque chatter (K_P × resolution should stay well below the
    /// joint's friction) and must stay clear of the joint's spring resonance.
    #[serde(default = "d_bw")]
    pub pid_bandwidth_hz: PerJoint,
    /// Subtract the measured spring torque k(θ − q) from the applied torque.
    #[serde(default = "d_true")]
    pub spring_correction: bool,
    /// Breakaway torque ramp rate, N·m/s.
    #[serde(default = "d_rate")]
    pub breakaway_rate: f64,
    /// Motor displacement that counts as "moving", rad (raised to 2 encoder counts when the
    /// plant has encoders).
    #[serde(default = "d_thr")]
    pub breakaway_threshold_rad: f64,
}

fn d_speed_min() -> f64 {
    0.02
}
fn d_speed_max() -> f64 {
    2.0
}
fn d_n_speeds() -> usize {
    20
}
fn d_segment() -> f64 {
    1.5
}
fn d_max_amp() -> f64 {
    1.5
}
fn d_settle() -> f64 {
    0.3
}
fn d_bw() -> PerJoint {
    PerJoint::All(20.0)
}

/// A value for every joint, or one per joint name.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum PerJoint {
    /// Same value for all joints.
    All(f64),
    /// Per joint name (joints not listed: 20).
    Each(std::collections::BTreeMap<String, f64>),
}

impl PerJoint {
    /// Value for joint `name`.
    pub fn get(&self, name: &str) -> f64 {
        match self {
            PerJoint::All(v) => *v,
            PerJoint::Each(m) => m.get(name).copied().unwrap_or(20.0),
        }
    }
    fn values(&self) -> Vec<(String, f64)> {
        match self {
            PerJoint::All(v) => vec![(String::new(), *v)],
            PerJoint::Each(m) => m.iter().map(|(k, v)| (format!(".{k}"), *v)).collect(),
        }
    }
}
fn d_true() -> bool {
    true
}
fn d_rate() -> f64 {
    0.05
}
fn d_thr() -> f64 {
    1e-3
}

impl Default for IdentificationSpec {
    fn default() -> Self {
        IdentificationSpec {
            joints: None,
            speeds: None,
            speed_min: d_speed_min(),
            speed_max: d_speed_max(),
            n_speeds: d_n_speeds(),
            segment_s: d_segment(),
            max_amplitude_rad: d_max_amp(),
            settle_fraction: d_settle(),
            pid_bandwidth_hz: d_bw(),
            spring_correction: true,
            breakaway_rate: d_rate(),
            breakaway_threshold_rad: d_thr(),
        }
    }
}

/// A value of a scenario file that is wrong: the dotted key and what is wrong with its value
/// (the scenario loader adds the file, [`crate::scenario::ScenarioError::Invalid`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("key '{key}': {message}")]
pub struct InvalidKey {
    /// Dotted key.
    pub key: String,
    /// What is wrong, with the value.
    pub message: String,
}

impl InvalidKey {
    /// The error of `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> InvalidKey {
        InvalidKey {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl IdentificationSpec {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), InvalidKey> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InvalidKey::new(
                    format!("identification.{k}"),
                    format!("{v} must be > 0"),
                ))
            }
        };
        pos("speed_min", self.speed_min)?;
        pos("speed_max", self.speed_max)?;
        pos("segment_s", self.segment_s)?;
        pos("max_amplitude_rad", self.max_amplitude_rad)?;
        for (k, v) in self.pid_bandwidth_hz.values() {
            pos(&format!("pid_bandwidth_hz{k}"), v)?;
        }
        pos("breakaway_rate", self.breakaway_rate)?;
        pos("breakaway_threshold_rad", self.breakaway_threshold_rad)?;
        if self.speed_max <= self.speed_min {
            return Err(InvalidKey::new(
                "identification.speed_max",
                "must exceed speed_min",
            ));
        }
        if self.n_speeds < 5 {
            return Err(InvalidKey::new(
                "identification.n_speeds",
                format!(
                    "{} is too few for a 4-parameter fit per sign (≥ 5)",
                    self.n_speeds
                ),
            ));
        }
        if self.n_speeds > MAX_ID_SPEEDS
            || self
                .speeds
                .as_ref()
                .is_some_and(|s| s.len() > MAX_ID_SPEEDS)
        {
            let n = self.speeds.as_ref().map_or(self.n_speeds, |s| s.len());
            return Err(InvalidKey::new(
                if self.speeds.is_some() {
                    "identification.speeds"
                } else {
                    "identification.n_speeds"
                },
                format!(
                    "{n} speeds is more than {MAX_ID_SPEEDS} (each is a triangle-wave run; the \
                     thesis used 22–57)"
                ),
            ));
        }
        if self.breakaway_threshold_rad >= self.max_amplitude_rad {
            return Err(InvalidKey::new(
                "identification.breakaway_threshold_rad",
                format!(
                    "{} rad must be below max_amplitude_rad = {} rad (the motion that counts \
                     as breakaway must be small; default 1e-3 rad)",
                    crate::model::input::num(self.breakaway_threshold_rad),
                    crate::model::input::num(self.max_amplitude_rad)
                ),
            ));
        }
        if !(0.0..0.9).contains(&self.settle_fraction) {
            return Err(InvalidKey::new(
                "identification.settle_fraction",
                format!("{} must be in [0, 0.9)", self.settle_fraction),
            ));
        }
        if let Some(s) = &self.speeds
            && (s.len() < 5 || s.iter().any(|v| !(v.is_finite() && *v > 0.0)))
        {
            return Err(InvalidKey::new(
                "identification.speeds",
                "needs at least 5 positive speeds",
            ));
        }
        Ok(())
    }

    /// The test speeds, rad/s.
    pub fn speed_list(&self) -> Vec<f64> {
        match &self.speeds {
            Some(s) => s.clone(),
            None => {
                let (a, b) = (self.speed_min.ln(), self.speed_max.ln());
                (0..self.n_speeds)
                    .map(|i| (a + (b - a) * i as f64 / (self.n_speeds - 1) as f64).exp())
                    .collect()
            }
        }
    }
}
