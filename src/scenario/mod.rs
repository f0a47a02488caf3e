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
pub mod checks;
pub mod kind;
pub mod metrics;
pub mod overrides;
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

/// The robot file of the scenario at `scenario` (its `robot` key, a relative path resolved
/// against the scenario file's directory); an error names the key, the path and that directory
/// when there is no such file.
pub fn robot_path(scenario: &Path, robot: &str) -> Result<PathBuf, ScenarioError> {
    let p = urdf::resolve_relative(scenario, robot);
    if p.is_file() || Path::new(robot).is_absolute() && p.exists() {
        return Ok(p);
    }
    let dir = scenario.parent().unwrap_or(Path::new("."));
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let shown = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    Err(ScenarioError::Invalid {
        file: scenario.display().to_string(),
        key: "robot".into(),
        message: if Path::new(robot).is_absolute() {
            format!("{}: no such file", crate::model::input::shorten(robot))
        } else {
            format!(
                "{}: no such file ({} from the scenario file's directory {}); a relative \
                 path is resolved against the directory of the scenario file, not the \
                 current directory",
                crate::model::input::shorten(robot),
                crate::model::input::shorten(&p.display().to_string()),
                shown.display()
            )
        },
    })
}

/// Largest gravity magnitude accepted, m/s² (100 g: beyond it the arm is not an arm).
pub const MAX_GRAVITY: f64 = 1e3;

use crate::model::input::num;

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
    /// Loads a scenario file (TOML) and its robot (the `robot` URDF, relative to the file).
    ///
    /// ```
    /// use flexarm::prelude::*;
    /// let sc = Scenario::load("scenarios/trlfj_swarm.toml")?;
    /// assert_eq!(sc.model.joints.len(), 2);
    /// assert_eq!(sc.spec.simulation.dt, 1e-4);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// A missing file is an error naming it:
    /// ```
    /// use flexarm::prelude::*;
    /// let e = Scenario::load("scenarios/no_such.toml").unwrap_err();
    /// assert!(e.to_string().contains("scenarios/no_such.toml"));
    /// ```
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = read_toml_file(path)?;
        let spec = parse_spec(&text, &file)?;
        let urdf_path = robot_path(path, &spec.robot)?;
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
        check_name(&spec.name).map_err(|m| inv("name", m.to_string()))?;
        let model = apply_robot_edits(&model, &spec.robot_edits, "robot_edits")
            .map_err(|e| inv(&e.key, e.message))?;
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
        if sim.dt > sim.duration {
            return Err(inv(
                "simulation.dt",
                format!(
                    "Δt = {} s is longer than the duration {} s: the run would take no step",
                    num(sim.dt),
                    num(sim.duration)
                ),
            ));
        }
        if sim.backend == Backend::Rapier
            && sim.rotor_coupling != crate::dynamics::RotorCoupling::Full
        {
            return Err(inv(
                "simulation.rotor_coupling",
                format!(
                    "the rapier backend realizes the `full` rotor coupling, not `{}`",
                    sim.rotor_coupling.name()
                ),
            ));
        }
        if sim.record_every == Some(0) {
            return Err(inv("simulation.record_every", "must be ≥ 1".into()));
        }
        let g_norm = spec.gravity.iter().map(|g| g * g).sum::<f64>().sqrt();
        if spec.gravity.iter().any(|g| !g.is_finite()) || g_norm.is_nan() || g_norm > MAX_GRAVITY {
            return Err(inv(
                "gravity",
                format!(
                    "[{}] m/s² must be finite and at most {MAX_GRAVITY} m/s² in magnitude",
                    spec.gravity.map(num).join(", ")
                ),
            ));
        }
        let known = |section: &str,
                     names: &mut dyn Iterator<Item = &String>|
         -> Result<(), ScenarioError> {
            for n in names {
                if model.joint_index(n).is_none() {
                    let n = crate::model::input::shorten(n);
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
            id.validate().map_err(|e| inv(&e.key, e.message))?;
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
        if let Some(fo) = p.velocity_observer_hz {
            // The observer samples at the control rate (every step without one); above this
            // bandwidth its error dynamics are unstable and every run diverges.
            let h = p.control_rate_hz.map_or(sim.dt, |r| 1.0 / r);
            let max = crate::control::plant::TrackingObserver::max_stable_hz(h);
            if fo >= max {
                return Err(inv(
                    "plant.velocity_observer_hz",
                    format!(
                        "{fo} Hz is unstable at the observer's sample period {h} s: it must be \
                         below (2√2 − 2)/(2π·{h} s) = {max:.1} Hz"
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
            let spec_j = override_magnitudes(o)
                .and_then(|_| o.apply(base))
                .map_err(|e| inv(&format!("plant.true_friction.{name}"), e.to_string()))?;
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
                Some(o) => Some(override_magnitudes(o).and_then(|_| o.apply(truth)).map_err(|e| {
                    let why = if truth.is_none() && p.friction == PlantFriction::None {
                        format!(
                            "{e} (plant.friction = \"none\": the plant has no friction to change; \
                             give the assumed friction explicitly, e.g. preset = \"…\")"
                        )
                    } else {
                        e.to_string()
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
        let mut plant_model =
            apply_plant_robot(&model, &p.robot).map_err(|e| inv(&e.key, e.message))?;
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
            sim.integrator(),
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

/// Every number of a friction override at most [`urdf::MAX_MAGNITUDE`] (as in the URDF),
/// checked before the override is applied so that the message names the value.
fn override_magnitudes(o: &FrictionOverride) -> Result<(), spec::FrictionOverrideError> {
    let vals = [
        ("scale", o.scale),
        ("stiction", o.stiction),
        ("coulomb", o.coulomb),
        ("stribeck_velocity", o.stribeck_velocity),
        ("viscous", o.viscous),
        ("stiction_neg", o.stiction_neg),
        ("coulomb_neg", o.coulomb_neg),
        ("stribeck_velocity_neg", o.stribeck_velocity_neg),
        ("viscous_neg", o.viscous_neg),
        ("sigma0", o.sigma0),
        ("sigma1", o.sigma1),
        ("stiction_end", o.stiction_end),
        ("stiction_end_neg", o.stiction_end_neg),
    ];
    for (k, v) in vals {
        if let Some(v) = v
            && v.abs() > urdf::MAX_MAGNITUDE
        {
            return Err(spec::FrictionOverrideError::TooLarge { key: k, value: v });
        }
    }
    Ok(())
}

/// The true arm: `model` with the `[plant.robot]` changes; the error names the key.
fn apply_plant_robot(model: &Model, edits: &PlantRobotSpec) -> Result<Model, InvalidKey> {
    apply_robot_edits(model, edits, "plant.robot")
}

/// `model` with the joint and link changes of `edits`; error keys start with `section`.
fn apply_robot_edits(
    model: &Model,
    edits: &PlantRobotSpec,
    section: &str,
) -> Result<Model, InvalidKey> {
    let mut out = model.clone();
    for (name, e) in &edits.joints {
        let key = |f: &str| format!("{section}.joints.{name}.{f}");
        let Some(j) = model.joint_index(name) else {
            return Err(InvalidKey::new(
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
        let check = |f: &str, v: f64, strictly: bool| -> Result<f64, InvalidKey> {
            let cap = if f == "gear_ratio" {
                urdf::MAX_GEAR_RATIO
            } else {
                urdf::MAX_MAGNITUDE
            };
            if !v.is_finite() || v < 0.0 || (strictly && v <= 0.0) || v > cap {
                let bound = if strictly { "> 0" } else { "≥ 0" };
                return Err(InvalidKey::new(
                    key(f),
                    format!("{} must be finite, {bound} and ≤ {cap:e}", num(v)),
                ));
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
                return Err(InvalidKey::new(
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
                return Err(InvalidKey::new(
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
            return Err(InvalidKey::new(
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
                return Err(InvalidKey::new(
                    format!("{section}.links.{name}.added_mass"),
                    format!("{m} must be finite and ≥ 0"),
                ));
            }
            let fr = &model.frames[f];
            let Some(b) = fr.body else {
                return Err(InvalidKey::new(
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
            if let Some(fl) = out.flexible_link_mut(b) {
                // On a flexible link the mass rides the beam at its abscissa.
                let on_axis = crate::model::flexible::check_on_axis(
                    &point.com,
                    &model.joints[b].axis.into_inner(),
                    fl.length,
                );
                if let Err(msg) = on_axis {
                    return Err(InvalidKey::new(
                        format!("plant.robot.links.{name}.added_mass"),
                        format!("link '{name}' is on a flexible link and its origin {msg}"),
                    ));
                }
                fl.attachments.push(point);
            }
        }
        let flex_body = model.frames[f]
            .body
            .filter(|&b| model.flexible_link(b).is_some());
        if let Some(k) = e.ei_scale {
            let key = format!("plant.robot.links.{name}.ei_scale");
            let Some(b) = flex_body else {
                return Err(InvalidKey::new(
                    key,
                    format!("link '{name}' is not a flexible link"),
                ));
            };
            if !(k.is_finite() && k > 0.0) {
                return Err(InvalidKey::new(key, format!("{k} must be finite and > 0")));
            }
            if let Some(fl) = out.flexible_link_mut(b) {
                fl.ei *= k;
            }
        }
        if e.rigid == Some(true) {
            let Some(b) = flex_body else {
                return Err(InvalidKey::new(
                    format!("plant.robot.links.{name}.rigid"),
                    format!("link '{name}' is not a flexible link"),
                ));
            };
            out = out.with_rigid_link(b);
        }
    }
    Ok(out.with_joints_edited(|_, _| {}))
}

impl ScenarioError {
    /// The error's text without its leading `FILE: ` (for a caller whose own error names
    /// `file` already).
    pub fn detail(&self, file: &str) -> String {
        self.to_string()
            .trim_start_matches(&format!("{file}: "))
            .to_string()
    }
}

/// Reads a scenario (or sweep, tune) TOML file: at most
/// [`crate::model::input::MAX_TOML_BYTES`] bytes of UTF-8 text; the error names the file.
/// A URDF given by mistake gets a hint.
pub fn read_toml_file(path: &Path) -> Result<String, ScenarioError> {
    use crate::model::input;
    let file = path.display().to_string();
    if path.extension().is_some_and(|e| e == "urdf" || e == "xml") {
        return Err(ScenarioError::Parse {
            file,
            message: "this is a robot description, not a scenario: a scenario is a TOML file \
                      naming the robot (`robot = \"path/to/robot.urdf\"`), see \
                      scenarios/*.toml; `flexarm check FILE.urdf` validates a URDF"
                .into(),
        });
    }
    let text = input::read_text(path, input::MAX_TOML_BYTES).map_err(|e| match e {
        input::ReadError::Io(source) => ScenarioError::Io {
            file: file.clone(),
            source,
        },
        other => ScenarioError::Parse {
            file: file.clone(),
            message: other.to_string(),
        },
    })?;
    if text.trim_start().starts_with('<') {
        return Err(ScenarioError::Parse {
            file,
            message: "this looks like XML (a URDF?), not a scenario: a scenario is a TOML file \
                      naming the robot (`robot = \"path/to/robot.urdf\"`), see scenarios/*.toml"
                .into(),
        });
    }
    Ok(text)
}

/// A scenario's `name` is used as a directory name under the output folder: it must be one
/// plain path component (no `/`, `\\`, `..`, `.`, leading dot, control characters; 1–100
/// characters). The error says why.
pub fn check_name(name: &str) -> Result<(), NameError> {
    use crate::model::input::shorten;
    if name.trim().is_empty() {
        return Err(NameError::Empty);
    }
    if name.chars().count() > 100 {
        return Err(NameError::TooLong {
            name: shorten(name),
        });
    }
    if name == "." || name == ".." || name.starts_with('.') {
        return Err(NameError::LeadingDot {
            name: name.to_string(),
        });
    }
    if let Some(c) = name
        .chars()
        .find(|c| matches!(c, '/' | '\\' | ':') || c.is_control())
    {
        return Err(NameError::Separator {
            name: shorten(name),
            char: c,
        });
    }
    Ok(())
}

/// Why a scenario `name` cannot name its output directory ([`check_name`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// Empty or blank.
    #[error("the name is empty (it names the output directory)")]
    Empty,
    /// Over 100 characters.
    #[error("'{name}' is longer than 100 characters")]
    TooLong {
        /// The name (shortened).
        name: String,
    },
    /// `.`, `..` or a leading dot.
    #[error("'{name}' must not start with '.' (it names a directory under --out)")]
    LeadingDot {
        /// The name.
        name: String,
    },
    /// A path separator, `:` or a control character.
    #[error(
        "'{name}' contains {char:?}: the name must be a single directory name (letters, \
         digits, '_', '-', '.', spaces)"
    )]
    Separator {
        /// The name (shortened).
        name: String,
        /// The character.
        char: char,
    },
}

/// Parses scenario TOML text (`file` names it in errors; the parser's quote of the offending
/// line is shortened).
pub fn parse_spec(text: &str, file: &str) -> Result<ScenarioSpec, ScenarioError> {
    toml::from_str(text).map_err(|e| ScenarioError::Parse {
        file: file.to_string(),
        message: crate::model::input::clip_lines(e.to_string().trim_end(), 200),
    })
}
