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

pub mod build;
pub mod metrics;
pub mod report;
pub mod runner;
pub mod spec;

pub use spec::*;

use crate::control::trajectory::{Constant, Trajectory};
use crate::friction::FrictionSpec;
use crate::model::{Model, urdf};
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

/// A loaded, validated scenario with its robot model.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The parsed file it was assembled from. Everything below was validated and built from
    /// it: to change it, use [`Scenario::with_spec`], which validates again.
    pub spec: ScenarioSpec,
    /// The robot exactly as loaded from the URDF (before any scenario change).
    pub urdf: Model,
    /// Where it came from (a path or `builtin:…`).
    pub source: String,
    /// The robot as the URDF describes it, with the plant's true friction and gravity applied:
    /// what the controllers' internal models use.
    pub model: Model,
    /// The true arm the plant simulates: `model` with the `[plant.robot]` changes (and no
    /// friction when `plant.friction = "none"`).
    pub plant_model: Model,
    /// The plant's dynamics (reference evaluations: energies).
    pub plant_dynamics: crate::dynamics::Dynamics,
    /// The plant, compiled for its variant, integrator and step.
    pub plant: std::sync::Arc<crate::dynamics::compiled::CompiledModel>,
    /// The desired motion of every joint (`None`: no `[trajectory]` entry).
    pub desired: Vec<Option<Trajectory>>,
    /// The open-loop torque signal of every joint (empty for other controllers), N·m.
    pub signals: Vec<Trajectory>,
    /// Tip frame index in `model.frames`.
    pub tip_frame: usize,
    /// Per joint: the friction the compensators assume ([`Scenario::model_friction`]).
    assumed_friction: Vec<Option<FrictionSpec>>,
}

/// The true friction of a joint under the plant's friction selection (None: frictionless).
fn joint_true_friction(jt: &crate::model::Joint, sel: PlantFriction) -> Option<FrictionSpec> {
    match sel {
        PlantFriction::None => None,
        PlantFriction::Urdf => jt.friction.or_else(|| {
            (jt.coulomb_friction > 0.0)
                .then(|| FrictionSpec::coulomb_viscous(jt.coulomb_friction, 0.0))
        }),
    }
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
        joint_true_friction(&self.model.joints[j], self.spec.plant.friction)
    }

    /// The friction the controller's compensator assumes for joint `j`: the plant's true
    /// friction with the `[plant.model_friction]` changes, computed and validated once when
    /// the scenario was assembled (the same base in both places).
    pub fn model_friction(&self, j: usize) -> Option<FrictionSpec> {
        self.assumed_friction[j]
    }

    /// Validates a parsed spec against its model.
    /// The same scenario with another spec, validated and built again on the same URDF.
    pub fn with_spec(&self, spec: ScenarioSpec) -> Result<Scenario, ScenarioError> {
        Self::assemble(spec, self.source.clone(), self.urdf.clone())
    }

    /// Validates a parsed spec against its model and builds what a run needs.
    pub fn assemble(
        spec: ScenarioSpec,
        file: String,
        model: Model,
    ) -> Result<Scenario, ScenarioError> {
        let urdf = model.clone();
        let inv = |key: &str, message: String| ScenarioError::Invalid {
            file: file.clone(),
            key: key.to_string(),
            message,
        };
        let model = apply_robot_edits(&model, &spec.robot_edits, "robot_edits")
            .map_err(|(k, m)| inv(&k, m))?;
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
            if let PerJoint::Each(m) = &id.pid_bandwidth_hz {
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
        positive("plant.velocity_observer_hz", p.velocity_observer_hz)?;
        if p.velocity_observer_hz.is_some() && p.velocity_filter_hz.is_some() {
            return Err(inv(
                "plant.velocity_observer_hz",
                "give either velocity_filter_hz (filtered difference) or velocity_observer_hz \
                 (tracking observer), not both"
                    .into(),
            ));
        }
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
        let names: Vec<String> = model.joints.iter().map(|j| j.name.clone()).collect();
        for (j, name) in names.into_iter().enumerate() {
            let Some(o) = p.true_friction.get(&name) else {
                continue;
            };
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
        // The compensators' friction: changes on top of the plant's true friction (none when
        // `plant.friction = "none"`), validated here on the same base the run uses.
        let mut assumed_friction = Vec::with_capacity(model.n_links());
        for jt in &model.joints {
            let truth = joint_true_friction(jt, p.friction);
            assumed_friction.push(match p.model_friction.get(&jt.name) {
                None => truth,
                Some(o) => Some(o.apply(truth).map_err(|e| {
                    let why = if truth.is_none() && p.friction == PlantFriction::None {
                        format!(
                            "{e} (plant.friction = \"none\": the plant has no friction to change; \
                             give the assumed friction explicitly, e.g. preset = \"…\")"
                        )
                    } else {
                        e
                    };
                    inv(&format!("plant.model_friction.{}", jt.name), why)
                })?),
            });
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
        let mut plant_model = apply_plant_robot(&model, &p.robot).map_err(|(k, m)| inv(&k, m))?;
        if p.friction == PlantFriction::None {
            plant_model = plant_model.with_joints_edited(|_, j| {
                j.friction = None;
                j.coulomb_friction = 0.0;
            });
        }
        let arc = std::sync::Arc::new(plant_model.clone());
        let sim = &spec.simulation;
        let plant_dynamics = crate::dynamics::Dynamics::new(arc.clone(), sim.rotor_coupling)
            .map_err(|e| inv("simulation.rotor_coupling", e.to_string()))?;
        let plant = crate::dynamics::compiled::CompiledModel::new(
            arc,
            sim.rotor_coupling,
            sim.integrator,
            sim.dt,
        )
        .map_err(|e| inv("simulation.rotor_coupling", e.to_string()))?;
        let mut desired = Vec::with_capacity(model.n_links());
        for j in &model.joints {
            desired.push(match spec.trajectory.get(&j.name) {
                Some(r) => Some(
                    r.build()
                        .map_err(|e| inv(&format!("trajectory.{}", j.name), e.to_string()))?,
                ),
                None => None,
            });
        }
        let mut signals = vec![];
        if let ControllerSpec::OpenLoop { torque } = &spec.controller {
            for j in &model.joints {
                let key = format!("controller.torque.{}", j.name);
                signals.push(match torque.get(&j.name) {
                    Some(SignalSpec::Value(v)) => Trajectory::Constant(
                        Constant::new(*v).map_err(|e| inv(&key, e.to_string()))?,
                    ),
                    Some(SignalSpec::Signal(r)) => {
                        r.build().map_err(|e| inv(&key, e.to_string()))?
                    }
                    None => Trajectory::Constant(
                        Constant::new(0.0).map_err(|e| inv(&key, e.to_string()))?,
                    ),
                });
            }
        }
        Ok(Scenario {
            spec,
            urdf,
            source: file,
            model,
            plant_model,
            plant_dynamics,
            plant: std::sync::Arc::new(plant),
            desired,
            signals,
            tip_frame,
            assumed_friction,
        })
    }
}

/// The true arm: `model` with the `[plant.robot]` changes; the error is (key, message).
fn apply_plant_robot(model: &Model, edits: &PlantRobotSpec) -> Result<Model, (String, String)> {
    apply_robot_edits(model, edits, "plant.robot")
}

/// `model` with the joint and link changes of `edits`; error keys start with `section`.
fn apply_robot_edits(
    model: &Model,
    edits: &PlantRobotSpec,
    section: &str,
) -> Result<Model, (String, String)> {
    let mut out = model.clone();
    for (name, e) in &edits.joints {
        let key = |f: &str| format!("{section}.joints.{name}.{f}");
        let Some(j) = model.joint_index(name) else {
            return Err((
                format!("{section}.joints.{name}"),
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
                format!("{section}.links.{name}"),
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
                    format!("{section}.links.{name}.added_mass"),
                    format!("{m} must be finite and ≥ 0"),
                ));
            }
            let fr = &model.frames[f];
            let Some(b) = fr.body else {
                return Err((
                    format!("{section}.links.{name}.added_mass"),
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
