//! Executes a scenario: builds the plant and controller, steps them at the control rate,
//! records the time series and computes the error measures of SPEC §4.

use super::{Backend, CompensatorSpec, ControllerSpec, PlantFriction, Scenario, SignalSpec};
use crate::control::compensate::{Compensator, LugrePd, WorkEnergy};
use crate::control::model_based::{
    CompositeController, ControllerError, FastGains, LinkPid, RigidController, SlowModel,
};
use crate::control::open_loop::OpenLoop;
use crate::control::plant::{NativePlant, SensedPlant, SensorOptions};
use crate::control::swarm::{ProportionalGrowth, SwarmController};
use crate::control::trajectory::{Constant, Reference, Sample};
use crate::control::{Controller, Plant, Unstable};
use crate::dynamics::{Dynamics, Simulator};
use nalgebra::Vector3;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// Recorded signals, one row per recorded instant; per-joint vectors indexed `[joint][row]`.
#[derive(Debug, Clone, Default)]
pub struct TimeSeries {
    /// Joint names.
    pub joints: Vec<String>,
    /// Time, s.
    pub t: Vec<f64>,
    /// Link angle q, rad.
    pub q_link: Vec<Vec<f64>>,
    /// Motor angle θ (link side), rad.
    pub q_motor: Vec<Vec<f64>>,
    /// Link velocity, rad/s.
    pub v_link: Vec<Vec<f64>>,
    /// Motor velocity, rad/s.
    pub v_motor: Vec<Vec<f64>>,
    /// Motor velocity as the controller measured it (encoder + filter; = `v_motor` with ideal
    /// sensors), rad/s. Identification procedures compute works from this, as on hardware.
    pub v_motor_measured: Vec<Vec<f64>>,
    /// Desired link angle, rad (NaN where the joint has no desired motion).
    pub q_des: Vec<Vec<f64>>,
    /// Commanded motor torque, N·m.
    pub tau_motor: Vec<Vec<f64>>,
    /// Joint friction torque, N·m.
    pub tau_friction: Vec<Vec<f64>>,
    /// Tip position, m.
    pub tip: [Vec<f64>; 3],
    /// Desired tip position, m (NaN when not every joint has a desired motion).
    pub tip_des: [Vec<f64>; 3],
}

/// Per-joint error measures (SPEC §4); `None` when the joint has no desired motion.
#[derive(Debug, Clone, Serialize)]
pub struct JointMetrics {
    /// Joint name.
    pub joint: String,
    /// sqrt((1/t_f) ∫₀^{t_f} e² dt), rad.
    pub rmse_rad: Option<f64>,
    /// max |q_L − q_d|, rad.
    pub max_abs_err_rad: Option<f64>,
    /// max |q_L − q_d| / |q_f − q_0| · 100, %.
    pub max_norm_err_pct: Option<f64>,
    /// e(end) / (q_f − q_0) · 100, % (signed: negative = short of the target).
    pub sse_pct: Option<f64>,
    /// e(end) = q_L − q_d at the end of the run, rad.
    pub final_err_rad: Option<f64>,
}

/// Tip error measures.
#[derive(Debug, Clone, Serialize)]
pub struct TipMetrics {
    /// Tip link name.
    pub link: String,
    /// max ‖p_tip − p_tip,d‖, m.
    pub max_err_m: f64,
    /// sqrt((1/t_f) ∫₀^{t_f} ‖e‖² dt), m.
    pub rmse_m: f64,
    /// ‖e‖ at the end, m.
    pub final_err_m: f64,
}

/// Where and when a run diverged.
#[derive(Debug, Clone, Serialize)]
pub struct Divergence {
    /// Time, s.
    pub t: f64,
    /// Joint.
    pub joint: String,
    /// What.
    pub what: String,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub source: String,
    /// Robot name.
    pub robot: String,
    /// Simulation backend.
    pub backend: String,
    /// Rotor coupling variant of the plant.
    pub rotor_coupling: String,
    /// Controller name.
    pub controller: String,
    /// Integrator.
    pub integrator: String,
    /// Step, s.
    pub dt_s: f64,
    /// Steps taken.
    pub steps: usize,
    /// Simulated time reached, s.
    pub simulated_s: f64,
    /// Wall-clock time of the simulation, s.
    pub wall_time_s: f64,
    /// Window of the RMS measures [0, t_f], s.
    pub metrics_window_s: f64,
    /// False when the simulation diverged.
    pub stable: bool,
    /// Divergence details.
    pub unstable: Option<Divergence>,
    /// Per-joint metrics (null values when unstable or without a desired motion).
    pub joints: Vec<JointMetrics>,
    /// Tip metrics (null when unstable or without a full desired motion).
    pub tip: Option<TipMetrics>,
}

/// Result of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub summary: Summary,
    /// Recorded signals.
    pub series: TimeSeries,
    /// The controller's internal signals (e.g. swarm gain histories).
    pub controller: Option<crate::control::Histories>,
}

/// Run options.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Show a progress bar on stderr (hidden automatically when stderr is not a terminal).
    pub progress: bool,
}

/// Builds the native simulator of a scenario.
pub fn build_simulator(sc: &Scenario) -> Simulator {
    let spec = &sc.spec;
    let mut model = sc.plant_model.clone();
    if spec.plant.friction == PlantFriction::None {
        model = model.with_joints_edited(|_, j| {
            j.friction = None;
            j.coulomb_friction = 0.0;
        });
    }
    let dynamics = Dynamics::new(Arc::new(model), spec.simulation.rotor_coupling)
        .expect("variant validated when the scenario was assembled");
    Simulator::new(dynamics, spec.simulation.integrator, spec.simulation.dt)
}

/// Initial state from the scenario's `[initial]` section.
pub fn initial_state(sc: &Scenario, sim: &Simulator) -> crate::dynamics::State {
    let m = sim.dynamics().model();
    let n = m.n_links();
    let mut st = sim.rest_state();
    let init = &sc.spec.initial;
    for (j, joint) in m.joints.iter().enumerate() {
        let q = init.q_link.get(&joint.name).copied().unwrap_or(0.0);
        let v = init.v_link.get(&joint.name).copied().unwrap_or(0.0);
        st.x[j] = q;
        st.v[j] = v;
        if let Some(mi) = m.motor_of_joint(j) {
            st.x[n + mi] = init.q_motor.get(&joint.name).copied().unwrap_or(q);
            st.v[n + mi] = init.v_motor.get(&joint.name).copied().unwrap_or(v);
        }
    }
    st
}

/// Desired motion of every joint (`None` for joints without one).
pub fn desired_motions(sc: &Scenario) -> Vec<Option<Box<dyn Reference>>> {
    sc.model
        .joints
        .iter()
        .map(|j| {
            sc.spec
                .trajectory
                .get(&j.name)
                .map(|r| r.build().expect("validated"))
        })
        .collect()
}

/// Builds the scenario's controller; model-based controllers use the plant's model (with its
/// URDF parameters) and their own rotor-coupling variant.
pub fn build_controller(sc: &Scenario) -> Result<Box<dyn Controller>, ControllerError> {
    let link_gains = |g: &std::collections::BTreeMap<String, [f64; 3]>| -> Vec<LinkPid> {
        sc.model
            .joints
            .iter()
            .map(|j| {
                let v = g.get(&j.name).copied().unwrap_or([0.0; 3]);
                LinkPid {
                    kp: v[0],
                    kd: v[1],
                    ki: v[2],
                }
            })
            .collect()
    };
    Ok(match &sc.spec.controller {
        ControllerSpec::Rigid {
            model,
            gains,
            normalize_gains,
            compensator,
        } => {
            let m = SlowModel::new(&sc.model, *model)?;
            let mut c = RigidController::new(m, link_gains(gains), *normalize_gains);
            if let Some(comp) = build_compensator(sc, compensator) {
                c = c.with_compensator(comp);
            }
            Box::new(c)
        }
        ControllerSpec::Composite {
            model,
            gains,
            normalize_gains,
            fast,
            fast_kp,
            fast_zeta,
            compensator,
        } => {
            let m = SlowModel::new(&sc.model, *model)?;
            let desired = desired_motions(sc);
            let sample_at = |t: f64| -> Vec<Sample> {
                desired
                    .iter()
                    .enumerate()
                    .map(|(j, d)| match d {
                        Some(r) => r.sample(t),
                        None => Sample {
                            pos: initial_q(sc, j),
                            ..Default::default()
                        },
                    })
                    .collect()
            };
            let q0: Vec<f64> = sample_at(0.0).iter().map(|s| s.pos).collect();
            let mut fg = CompositeController::default_fast_gains(&m, &q0, *fast_kp, *fast_zeta);
            for (name, g) in fast {
                let j = sc.model.joint_index(name).expect("validated");
                fg[j] = Some(FastGains { kp: g[0], kd: g[1] });
            }
            let dur = sc.spec.simulation.duration;
            let checks: Vec<(f64, Vec<Sample>)> = (0..=20)
                .map(|i| dur * i as f64 / 20.0)
                .map(|t| (t, sample_at(t)))
                .collect();
            let mut c =
                CompositeController::new(m, link_gains(gains), *normalize_gains, fg, &checks)?;
            if let Some(comp) = build_compensator(sc, compensator) {
                c = c.with_compensator(comp);
            }
            Box::new(c)
        }
        ControllerSpec::Swarm {
            model,
            initial_gains,
            alpha,
            beta,
            update_period,
            freeze_at,
            compensator,
        } => {
            let m = SlowModel::new(&sc.model, *model)?;
            let tf = desired_motions(sc)
                .iter()
                .flatten()
                .map(|r| r.final_time())
                .fold(0.0, f64::max);
            let law = ProportionalGrowth {
                alpha: *alpha,
                beta: *beta,
            };
            let mut c = SwarmController::new(
                m,
                link_gains(initial_gains),
                Box::new(law),
                *update_period,
                freeze_at.unwrap_or(tf),
                sc.tip_frame,
            );
            if let Some(comp) = build_compensator(sc, compensator) {
                c = c.with_compensator(comp);
            }
            Box::new(c)
        }
        ControllerSpec::OpenLoop { torque } => {
            let signals = sc
                .model
                .joints
                .iter()
                .map(|j| -> Box<dyn Reference> {
                    match torque.get(&j.name) {
                        Some(SignalSpec::Value(v)) => Box::new(Constant::new(*v).expect("finite")),
                        Some(SignalSpec::Signal(r)) => r.build().expect("validated"),
                        None => Box::new(Constant::new(0.0).expect("finite")),
                    }
                })
                .collect();
            Box::new(OpenLoop::new(signals))
        }
    })
}

fn build_compensator(sc: &Scenario, spec: &CompensatorSpec) -> Option<Box<dyn Compensator>> {
    match spec {
        CompensatorSpec::None => None,
        CompensatorSpec::LugrePd {
            velocity,
            gains,
            use_map,
        } => Some(Box::new(LugrePd {
            map: (0..sc.model.n_links())
                .map(|j| if *use_map { sc.model_friction(j) } else { None })
                .collect(),
            gains: sc
                .model
                .joints
                .iter()
                .map(|j| gains.get(&j.name).copied().unwrap_or([0.0, 0.0]))
                .collect(),
            velocity: *velocity,
        })),
        CompensatorSpec::WorkEnergy { a, b, viscous } => {
            Some(Box::new(work_energy_compensator(sc, a, b, viscous)))
        }
    }
}

/// The Work–Energy compensator of a scenario for given a, b (per joint name).
pub fn work_energy_compensator(
    sc: &Scenario,
    a: &std::collections::BTreeMap<String, f64>,
    b: &std::collections::BTreeMap<String, f64>,
    viscous: &std::collections::BTreeMap<String, f64>,
) -> WorkEnergy {
    let desired = desired_motions(sc);
    WorkEnergy {
        joints: sc
            .model
            .joints
            .iter()
            .enumerate()
            .map(|(j, jt)| {
                let dir = desired[j].as_ref().map_or(1.0, |r| {
                    let d = r.sample(r.final_time()).pos - r.sample(0.0).pos;
                    if d < 0.0 { -1.0 } else { 1.0 }
                });
                // Default c_m: the model's viscous coefficient in the direction of the motion.
                let cm = viscous.get(&jt.name).copied().unwrap_or_else(|| {
                    sc.model_friction(j).map_or(0.0, |f| {
                        if dir > 0.0 {
                            f.positive.viscous
                        } else {
                            f.negative.viscous
                        }
                    })
                });
                (
                    a.get(&jt.name).copied().unwrap_or(0.0),
                    b.get(&jt.name).copied().unwrap_or(0.0),
                    cm,
                    dir,
                )
            })
            .collect(),
    }
}

fn initial_q(sc: &Scenario, j: usize) -> f64 {
    sc.spec
        .initial
        .q_link
        .get(&sc.model.joints[j].name)
        .copied()
        .unwrap_or(0.0)
}

/// Sensor and actuator options of the scenario's `[plant]` section.
pub fn sensor_options(sc: &Scenario) -> SensorOptions {
    let p = &sc.spec.plant;
    SensorOptions {
        encoder_resolution: p.encoder_resolution_rad,
        velocity_filter_hz: p.velocity_filter_hz,
        torque_limit: sc
            .model
            .joints
            .iter()
            .map(|j| {
                match (
                    p.current_limit_a.get(&j.name),
                    p.torque_constant_nm_per_a.get(&j.name),
                ) {
                    (Some(i), Some(k)) => i * k,
                    _ => f64::INFINITY,
                }
            })
            .collect(),
    }
}

/// Control period of the scenario, s: 1 / `plant.control_rate_hz`, or the integration step.
pub fn control_period(sc: &Scenario) -> f64 {
    sc.spec
        .plant
        .control_rate_hz
        .map_or(sc.spec.simulation.dt, |r| 1.0 / r)
}

/// Error of a scenario run (before any step is taken).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The controller could not be built (e.g. fast gains that are not Hurwitz).
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The rapier backend cannot realize this scenario.
    #[error("{0}")]
    Backend(String),
}

/// Runs a scenario on its backend (`simulation.backend`, native by default).
pub fn run(sc: &Scenario, opts: RunOptions) -> Result<RunResult, RunError> {
    let mut controller = build_controller(sc)?;
    match sc.spec.simulation.backend {
        Backend::Native => {
            let sim = build_simulator(sc);
            let st = initial_state(sc, &sim);
            let info = BackendInfo {
                backend: "native".into(),
                rotor_coupling: sim.dynamics().variant().name().to_string(),
                integrator: sim.integrator().name().to_string(),
            };
            let mut plant = SensedPlant::new(NativePlant::new(sim, st), sensor_options(sc));
            Ok(run_loop(sc, &mut plant, controller.as_mut(), info, opts))
        }
        Backend::Rapier => run_rapier(sc, controller.as_mut(), opts),
    }
}

#[cfg(any(feature = "f32", feature = "f64"))]
fn run_rapier(
    sc: &Scenario,
    controller: &mut dyn Controller,
    opts: RunOptions,
) -> Result<RunResult, RunError> {
    let bad = |m: String| {
        RunError::Backend(format!(
            "{}: simulation.backend = \"rapier\": {m}",
            sc.source
        ))
    };
    let spec = &sc.spec;
    if spec.simulation.rotor_coupling != crate::dynamics::RotorCoupling::Full {
        return Err(bad(format!(
            "rapier realizes the `full` rotor coupling, not `{}`",
            spec.simulation.rotor_coupling.name()
        )));
    }
    let init = &spec.initial;
    if !(init.q_link.is_empty()
        && init.q_motor.is_empty()
        && init.v_link.is_empty()
        && init.v_motor.is_empty())
    {
        return Err(bad(
            "a non-zero [initial] state is not supported on the rapier backend yet".into(),
        ));
    }
    let sim = build_simulator(sc);
    let model = sim.dynamics().model().as_ref().clone();
    let plant = crate::rapier::RapierPlant::new(&model, spec.simulation.dt)
        .map_err(|e| bad(e.to_string()))?;
    let info = BackendInfo {
        backend: format!(
            "rapier ({} bytes per real)",
            std::mem::size_of::<crate::rapier::Real>()
        ),
        rotor_coupling: "full".into(),
        integrator: "rapier".into(),
    };
    let mut plant = SensedPlant::new(plant, sensor_options(sc));
    Ok(run_loop(sc, &mut plant, controller, info, opts))
}

#[cfg(not(any(feature = "f32", feature = "f64")))]
fn run_rapier(sc: &Scenario, _: &mut dyn Controller, _: RunOptions) -> Result<RunResult, RunError> {
    Err(RunError::Backend(format!(
        "{}: flexarm was built without a rapier feature (f32 or f64)",
        sc.source
    )))
}

/// Names of the backend, variant and integrator, for the summary.
#[derive(Debug, Clone)]
pub struct BackendInfo {
    /// "native", "rapier", …
    pub backend: String,
    /// Rotor coupling variant.
    pub rotor_coupling: String,
    /// Integrator.
    pub integrator: String,
}

/// The control loop: at every control instant measure, compute the controller's torques,
/// apply them (held: zero-order hold) and advance the plant by one control period; record the
/// true state and accumulate the error measures.
pub fn run_loop(
    sc: &Scenario,
    plant: &mut dyn Plant,
    controller: &mut dyn Controller,
    info: BackendInfo,
    opts: RunOptions,
) -> RunResult {
    let desired = desired_motions(sc);
    let mut rec = Recorder::new(sc, &desired);
    let hc = control_period(sc);
    let periods = (sc.spec.simulation.duration / hc).round() as usize;
    let record_every = sc
        .spec
        .simulation
        .record_every
        .unwrap_or_else(|| periods.div_ceil(20_000).max(1));
    let bar = progress_bar(opts.progress, periods as u64, &sc.spec.name);
    let start = Instant::now();
    let mut unstable: Option<Unstable> = None;
    let mut taken = 0;
    let n = sc.model.n_links();
    let mut des = vec![Sample::default(); n];
    for k in 0..=periods {
        let meas = plant.measure();
        for (j, d) in desired.iter().enumerate() {
            des[j] = match d {
                Some(r) => r.sample(meas.t),
                None => Sample {
                    pos: meas.q_link[j],
                    ..Default::default()
                },
            };
        }
        let tau = controller.update(&meas, &des);
        plant.apply(&tau);
        let truth = plant.truth();
        rec.accumulate(&truth, &des, hc, k == periods);
        if k % record_every == 0 || k == periods {
            rec.record(&truth, &des, &plant.applied(), &plant.friction_torques());
            for (j, v) in meas.v_motor.iter().enumerate() {
                rec.series.v_motor_measured[j].push(*v);
            }
        }
        if k == periods {
            break;
        }
        if let Err(u) = plant.advance(hc) {
            unstable = Some(u);
            break;
        }
        taken += 1;
        if taken % 256 == 0 {
            bar.set_position(taken as u64);
        }
    }
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let steps = (plant.time() / sc.spec.simulation.dt).round() as usize;
    let summary = rec.summary(
        sc,
        &desired,
        SummaryInfo {
            backend: info.backend,
            rotor_coupling: info.rotor_coupling,
            controller: controller.name().to_string(),
            integrator: info.integrator,
            steps,
            simulated: plant.time(),
            wall,
            unstable,
        },
    );
    RunResult {
        summary,
        series: rec.series,
        controller: controller.histories(),
    }
}

/// A progress bar for `len` steps (hidden when not wanted or not on a terminal).
pub fn progress_bar(show: bool, len: u64, name: &str) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {percent:>3}% {elapsed}/{duration}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(name.to_string());
    bar
}

/// Facts about a finished run that the recorder does not know.
#[derive(Debug, Clone)]
pub struct SummaryInfo {
    /// Backend name.
    pub backend: String,
    /// Rotor coupling variant.
    pub rotor_coupling: String,
    /// Controller name.
    pub controller: String,
    /// Integrator name.
    pub integrator: String,
    /// Steps taken.
    pub steps: usize,
    /// Simulated time reached, s.
    pub simulated: f64,
    /// Wall time, s.
    pub wall: f64,
    /// Divergence, if any.
    pub unstable: Option<Unstable>,
}

/// Accumulates the time series and the error integrals of a run.
#[derive(Debug, Clone)]
pub struct Recorder {
    /// Recorded rows.
    pub series: TimeSeries,
    tip_frame: usize,
    model: crate::model::Model,
    window: f64,
    has_des: Vec<bool>,
    sq_err: Vec<f64>,
    max_err: Vec<f64>,
    last_err: Vec<f64>,
    tip_sq: f64,
    tip_max: f64,
    tip_last: f64,
}

impl Recorder {
    /// A recorder for a scenario with the given desired motions.
    pub fn new(sc: &Scenario, desired: &[Option<Box<dyn Reference>>]) -> Recorder {
        let n = sc.model.n_links();
        let tf = desired
            .iter()
            .flatten()
            .map(|r| r.final_time())
            .fold(0.0, f64::max);
        let dur = sc.spec.simulation.duration;
        let window = if tf > 0.0 { tf.min(dur) } else { dur };
        let series = TimeSeries {
            joints: sc.model.joints.iter().map(|j| j.name.clone()).collect(),
            q_link: vec![vec![]; n],
            q_motor: vec![vec![]; n],
            v_link: vec![vec![]; n],
            v_motor: vec![vec![]; n],
            v_motor_measured: vec![vec![]; n],
            q_des: vec![vec![]; n],
            tau_motor: vec![vec![]; n],
            tau_friction: vec![vec![]; n],
            ..Default::default()
        };
        Recorder {
            series,
            tip_frame: sc.tip_frame,
            model: sc.model.clone(),
            window,
            has_des: desired.iter().map(|d| d.is_some()).collect(),
            sq_err: vec![0.0; n],
            max_err: vec![0.0; n],
            last_err: vec![0.0; n],
            tip_sq: 0.0,
            tip_max: 0.0,
            tip_last: 0.0,
        }
    }

    fn tip_of(&self, q: &[f64]) -> Vector3<f64> {
        self.model.frame_position(q, self.tip_frame)
    }

    /// Adds one control instant to the error integrals (rectangle rule on [t, t + dt)).
    pub fn accumulate(
        &mut self,
        m: &crate::control::Measurement,
        des: &[Sample],
        dt: f64,
        last: bool,
    ) {
        let in_window = m.t < self.window - 1e-12;
        for (j, d) in des.iter().enumerate() {
            if !self.has_des[j] {
                continue;
            }
            let e = m.q_link[j] - d.pos;
            if in_window {
                self.sq_err[j] += e * e * dt;
            }
            self.max_err[j] = self.max_err[j].max(e.abs());
            if last {
                self.last_err[j] = e;
            }
        }
        if self.has_des.iter().all(|&h| h) {
            let qd: Vec<f64> = des.iter().map(|d| d.pos).collect();
            let e = (self.tip_of(&m.q_link) - self.tip_of(&qd)).norm();
            if in_window {
                self.tip_sq += e * e * dt;
            }
            self.tip_max = self.tip_max.max(e);
            if last {
                self.tip_last = e;
            }
        }
    }

    /// Records one row.
    pub fn record(
        &mut self,
        m: &crate::control::Measurement,
        des: &[Sample],
        tau: &[f64],
        fric: &[f64],
    ) {
        let s = &mut self.series;
        s.t.push(m.t);
        for j in 0..m.q_link.len() {
            s.q_link[j].push(m.q_link[j]);
            s.q_motor[j].push(m.q_motor[j]);
            s.v_link[j].push(m.v_link[j]);
            s.v_motor[j].push(m.v_motor[j]);
            s.q_des[j].push(if self.has_des[j] {
                des[j].pos
            } else {
                f64::NAN
            });
            s.tau_motor[j].push(tau[j]);
            s.tau_friction[j].push(fric[j]);
        }
        let tip = self.tip_of(&m.q_link);
        let all = self.has_des.iter().all(|&h| h);
        let tip_d = if all {
            let qd: Vec<f64> = des.iter().map(|d| d.pos).collect();
            self.tip_of(&qd)
        } else {
            Vector3::repeat(f64::NAN)
        };
        for a in 0..3 {
            self.series.tip[a].push(tip[a]);
            self.series.tip_des[a].push(tip_d[a]);
        }
    }

    /// Builds the summary.
    pub fn summary(
        &self,
        sc: &Scenario,
        desired: &[Option<Box<dyn Reference>>],
        info: SummaryInfo,
    ) -> Summary {
        let stable = info.unstable.is_none();
        let joints = sc
            .model
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                let ok = stable && self.has_des[j];
                let span = desired[j].as_ref().map(|r| {
                    let tf = r.final_time();
                    r.sample(tf).pos - r.sample(0.0).pos
                });
                let norm = |e: f64| span.filter(|s| s.abs() > 1e-12).map(|s| e / s * 100.0);
                JointMetrics {
                    joint: joint.name.clone(),
                    rmse_rad: ok.then(|| (self.sq_err[j] / self.window).sqrt()),
                    max_abs_err_rad: ok.then_some(self.max_err[j]),
                    max_norm_err_pct: if ok {
                        norm(self.max_err[j]).map(f64::abs)
                    } else {
                        None
                    },
                    sse_pct: if ok { norm(self.last_err[j]) } else { None },
                    final_err_rad: ok.then_some(self.last_err[j]),
                }
            })
            .collect();
        let tip = (stable && self.has_des.iter().all(|&h| h)).then(|| TipMetrics {
            link: self.model.frames[self.tip_frame].name.clone(),
            max_err_m: self.tip_max,
            rmse_m: (self.tip_sq / self.window).sqrt(),
            final_err_m: self.tip_last,
        });
        Summary {
            scenario: sc.spec.name.clone(),
            source: sc.source.clone(),
            robot: sc.model.name.clone(),
            backend: info.backend,
            rotor_coupling: info.rotor_coupling,
            controller: info.controller,
            integrator: info.integrator,
            dt_s: sc.spec.simulation.dt,
            steps: info.steps,
            simulated_s: info.simulated,
            wall_time_s: info.wall,
            metrics_window_s: self.window,
            stable,
            unstable: info.unstable.map(|u| Divergence {
                t: u.t,
                joint: u.joint,
                what: u.what,
            }),
            joints,
            tip,
        }
    }
}
