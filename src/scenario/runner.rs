//! The run loop: executes a scenario on its backend — measure, control, hold, advance —
//! recording the time series and accumulating the metrics ([`super::metrics`]) from the objects
//! [`super::build`] makes.

pub use super::build::*;
pub use super::metrics::*;

use super::{Backend, Scenario};
use crate::control::model_based::ControllerError;
use crate::control::plant::{NativePlant, SensedPlant};
use crate::control::trajectory::Sample;
use crate::control::{Controller, Measurement, Plant, Unstable};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Result of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub summary: Summary,
    /// Recorded signals.
    pub series: TimeSeries,
    /// The controller's internal signals (e.g. swarm gain histories).
    pub controller: Option<crate::control::Histories>,
    /// The run of the finite-element reference arm under the same controller
    /// (`[reference] fe = true`).
    pub reference: Option<Box<RunResult>>,
}

/// What a run records in its time series (the metrics are accumulated at every control
/// instant whatever is recorded, so they do not depend on this choice).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Recording {
    /// Every `simulation.record_every` control instants (default: up to 20 000 rows).
    #[default]
    Scenario,
    /// Every k-th control instant (a decimated trajectory), k ≥ 1.
    Every(usize),
    /// Nothing (metrics only: batch rollouts).
    Off,
}

/// Run options.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Report progress to the installed [`crate::progress::ProgressObserver`].
    pub progress: bool,
    /// What to record.
    pub record: Recording,
    /// Do not keep the controller's internal histories (swarm gains).
    pub no_histories: bool,
}

/// How often (in control periods) a cancellable run ([`run_cancellable`]) looks at its flag.
pub const CANCEL_CHECK_PERIODS: usize = 64;

/// Error of a scenario run (before any step is taken).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The controller could not be built (e.g. fast gains that are not Hurwitz).
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The rapier backend cannot realize this scenario.
    #[error("{0}")]
    Backend(String),
    /// The reference model cannot be built for this robot.
    #[error("{0}")]
    Reference(String),
    /// The cancel flag of [`run_cancellable`] was set: the run stopped before its end.
    #[error("{file}: interrupted at t = {t_s} s of {duration_s} s")]
    Interrupted {
        /// The scenario file.
        file: String,
        /// Simulated time reached, s.
        t_s: f64,
        /// The scenario's duration, s.
        duration_s: f64,
    },
}

/// What [`Scenario::run`] returns: the metrics keyed exactly like the metric columns of a
/// sweep's `results.csv` ([`crate::scenario::metrics::metric_names`]), the stability verdict and
/// the recorded time series (the `timeseries.csv` columns, [`TimeSeries::columns`]).
#[derive(Debug, Clone)]
pub struct ScenarioRun {
    /// Metric name → value: `tip.max_err_m`, `tip.rmse_m`, `tip.final_err_m` (m),
    /// `joints.<name>.rmse_rad`, `max_abs_err_rad`, `final_err_rad` (rad), `max_norm_err_pct`,
    /// `sse_pct` (%). A metric that does not exist (no desired motion, unstable) is absent.
    pub metrics: std::collections::BTreeMap<String, f64>,
    /// False when the simulation diverged.
    pub stable: bool,
    /// Time of the divergence, s.
    pub unstable_t_s: Option<f64>,
    /// Joint that diverged.
    pub unstable_joint: Option<String>,
    /// Integration steps taken.
    pub steps: usize,
    /// The recorded signals (every `simulation.record_every` control instants).
    pub series: TimeSeries,
    /// The run's summary (what `summary.json` holds).
    pub summary: Summary,
    /// The controller's internal signals (e.g. swarm gain histories).
    pub controller: Option<crate::control::Histories>,
    /// The run of the finite-element reference arm (`[reference] fe = true`).
    pub reference: Option<Box<RunResult>>,
}

impl Scenario {
    /// Runs the scenario on its backend (as `flexarm run` does, without writing files or
    /// showing progress): the metrics equal those of `flexarm run` and of a sweep rollout of
    /// the same scenario bit for bit.
    ///
    /// ```
    /// use flexarm::prelude::*;
    /// let mut sc = Scenario::load("scenarios/trlfj_swarm.toml")?;
    /// // A shorter run for the example: 0.2 s.
    /// let mut spec = sc.spec.clone();
    /// spec.simulation.duration = 0.2;
    /// sc = sc.with_spec(spec)?;
    /// let r = sc.run()?;
    /// assert!(r.stable);
    /// assert!(r.metrics["joints.shoulder.rmse_rad"] >= 0.0);
    /// let t_end = r.series.t.last().copied().unwrap_or(0.0);
    /// assert!(t_end > 0.19 && t_end <= 0.2 + 1e-12); // s
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn run(&self) -> Result<ScenarioRun, RunError> {
        let res = run(self, RunOptions::default())?;
        let s = &res.summary;
        Ok(ScenarioRun {
            metrics: s.metrics(),
            stable: s.stable,
            unstable_t_s: s.unstable.as_ref().map(|u| u.t),
            unstable_joint: s.unstable.as_ref().map(|u| u.joint.clone()),
            steps: s.steps,
            series: res.series,
            summary: res.summary,
            controller: res.controller,
            reference: res.reference,
        })
    }
}

/// Runs a scenario on its backend (`simulation.backend`, native by default).
pub fn run(sc: &Scenario, opts: RunOptions) -> Result<RunResult, RunError> {
    run_with(sc, opts, None)
}

/// [`run`] taking the controller's feed-forward table from a batch's cache.
pub fn run_with(
    sc: &Scenario,
    opts: RunOptions,
    cache: Option<&FeedForwardCache>,
) -> Result<RunResult, RunError> {
    run_inner(sc, opts, cache, None)
}

/// [`run`] that stops once `cancel` is set (by a Ctrl-C handler, another thread), looked at
/// every [`CANCEL_CHECK_PERIODS`] control periods on every backend and in the FE reference
/// run; a stopped run returns [`RunError::Interrupted`] with the time it reached.
///
/// ```
/// use flexarm::scenario::{Scenario, runner::{self, RunError}};
/// use std::sync::atomic::AtomicBool;
/// let sc = Scenario::builtin();
/// let go_on = AtomicBool::new(false);
/// assert!(runner::run_cancellable(&sc, Default::default(), &go_on)?.summary.stable);
/// let stop = AtomicBool::new(true); // set before the start: stops at the first check
/// let e = runner::run_cancellable(&sc, Default::default(), &stop).unwrap_err();
/// assert!(matches!(e, RunError::Interrupted { t_s, .. } if t_s < 0.1), "{e}");
/// # Ok::<(), RunError>(())
/// ```
pub fn run_cancellable(
    sc: &Scenario,
    opts: RunOptions,
    cancel: &AtomicBool,
) -> Result<RunResult, RunError> {
    run_inner(sc, opts, None, Some(cancel))
}

fn run_inner(
    sc: &Scenario,
    opts: RunOptions,
    cache: Option<&FeedForwardCache>,
    cancel: Option<&AtomicBool>,
) -> Result<RunResult, RunError> {
    let controller = match crate::scenario::build::build_controller_cancellable(sc, cache, cancel) {
        Err(ControllerError::Interrupted) => {
            return Err(RunError::Interrupted {
                file: sc.source.clone(),
                t_s: 0.0,
                duration_s: sc.spec.simulation.duration,
            });
        }
        r => r?,
    };
    if sc.spec.simulation.backend == Backend::Rapier && sc.model.has_flexible_links() {
        return Err(RunError::Backend(format!(
            "{}: simulation.backend = \"rapier\": rapier has no flexible links (use the native \
             backend, whose assumed-modes model simulates them)",
            sc.source
        )));
    }
    match sc.spec.simulation.backend {
        Backend::Native => {
            let sim = build_simulator(sc);
            let st = initial_state(sc, &sim);
            let info = BackendInfo {
                backend: "native".into(),
                rotor_coupling: sim.dynamics().variant().name().to_string(),
                integrator: sim.integrator().name().to_string(),
            };
            let native = NativePlant::new(sim, st).with_tip_frame(sc.tip_frame);
            let mut plant = SensedPlant::new(native, sensor_options(sc));
            let mut res = drive(sc, &mut plant, &controller, info, opts, cancel)?;
            if sc.spec.reference.fe {
                res.reference = Some(Box::new(fe_reference(sc, &controller, opts, cancel)?));
            }
            Ok(res)
        }
        Backend::Rapier => run_rapier(sc, &controller, opts, cancel),
    }
}

/// Runs the scenario's controller on the floating-frame FE arm of its (flexible-link) robot
/// ([`crate::control::ffr_plant::FfrPlant`], ideal sensors).
pub fn run_fe_reference(
    sc: &Scenario,
    controller: &Controller,
    opts: RunOptions,
) -> Result<RunResult, RunError> {
    fe_reference(sc, controller, opts, None)
}

fn fe_reference(
    sc: &Scenario,
    controller: &Controller,
    opts: RunOptions,
    cancel: Option<&AtomicBool>,
) -> Result<RunResult, RunError> {
    let elements = sc.spec.reference.fe_elements.unwrap_or(10);
    let bad = |m: String| RunError::Reference(format!("{}: [reference] fe: {m}", sc.source));
    let spec =
        crate::dynamics::flexible::ffr_spec(&sc.model, elements).map_err(|e| bad(e.to_string()))?;
    let arm = crate::dynamics::beam::ffr::FfrArm::new(spec).map_err(|e| bad(e.to_string()))?;
    let names = sc.model.joints.iter().map(|j| j.name.clone()).collect();
    let mut plant = crate::control::ffr_plant::FfrPlant::new(arm, names, sc.spec.simulation.dt)
        .map_err(|e| bad(e.to_string()))?;
    let info = BackendInfo {
        backend: format!("fe_ffr ({elements} elements per link)"),
        rotor_coupling: "thesis".into(),
        integrator: format!("rk4 ({} sub-steps)", plant.substeps()),
    };
    drive(
        sc,
        &mut plant,
        controller,
        info,
        RunOptions {
            progress: false,
            ..opts
        },
        cancel,
    )
}

#[cfg(any(feature = "rapier", feature = "rapier-f64"))]
fn run_rapier(
    sc: &Scenario,
    controller: &Controller,
    opts: RunOptions,
    cancel: Option<&AtomicBool>,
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
    if spec.simulation.integrator == Some(crate::dynamics::Integrator::Rk4) {
        return Err(bad(
            "simulation.integrator = \"rk4\" is not available: rapier integrates with its own \
             semi-implicit Euler (set integrator = \"semi_implicit_euler\" or leave it out)"
                .into(),
        ));
    }
    let sim = build_simulator(sc);
    let model = sim.dynamics().model().as_ref().clone();
    let mut plant = crate::rapier::RapierPlant::new(&model, spec.simulation.dt)
        .map_err(|e| bad(e.to_string()))?;
    // The [initial] state, as the native backend reads it (bristles relaxed).
    let st = initial_state(sc, &sim);
    let n = model.n_links();
    let mut m0 = crate::control::Measurement::default();
    for j in 0..n {
        let (th, thd) = match model.motor_of_joint(j) {
            Some(mi) => (st.x[n + mi], st.v[n + mi]),
            None => (st.x[j], st.v[j]),
        };
        m0.q_link.push(st.x[j]);
        m0.v_link.push(st.v[j]);
        m0.q_motor.push(th);
        m0.v_motor.push(thd);
    }
    plant.set_state(&m0);
    let info = BackendInfo {
        backend: format!(
            "rapier ({} bytes per real)",
            std::mem::size_of::<crate::rapier::Real>()
        ),
        rotor_coupling: "full".into(),
        integrator: "semi_implicit_euler (rapier)".into(),
    };
    let mut plant = SensedPlant::new(plant, sensor_options(sc));
    drive(sc, &mut plant, controller, info, opts, cancel)
}

#[cfg(not(any(feature = "rapier", feature = "rapier-f64")))]
fn run_rapier(
    sc: &Scenario,
    _: &Controller,
    _: RunOptions,
    _: Option<&AtomicBool>,
) -> Result<RunResult, RunError> {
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
/// true state and accumulate the error measures. With a native plant and a fully specified
/// desired motion it allocates nothing once started (see [`Rollout`]).
pub fn run_loop<P: Plant>(
    sc: &Scenario,
    plant: &mut P,
    controller: &Controller,
    info: BackendInfo,
    opts: RunOptions,
) -> RunResult {
    match drive(sc, plant, controller, info, opts, None) {
        Ok(r) => r,
        // Without a flag there is nothing to stop the loop.
        Err(_) => unreachable!("a run without a cancel flag is never interrupted"),
    }
}

/// [`run_loop`], stopping with [`RunError::Interrupted`] once `cancel` is set (looked at
/// every [`CANCEL_CHECK_PERIODS`] control periods).
fn drive<P: Plant>(
    sc: &Scenario,
    plant: &mut P,
    controller: &Controller,
    info: BackendInfo,
    opts: RunOptions,
    cancel: Option<&AtomicBool>,
) -> Result<RunResult, RunError> {
    let mut r = Rollout::new(sc, plant, controller, opts);
    let bar = progress_bar(opts.progress, r.periods as u64, &sc.spec.name);
    let start = Instant::now();
    while r.period() {
        if r.k.is_multiple_of(256) {
            bar.set_position(r.k as u64);
        }
        if r.k.is_multiple_of(CANCEL_CHECK_PERIODS)
            && cancel.is_some_and(|c| c.load(Ordering::Relaxed))
        {
            bar.finish_and_clear();
            return Err(RunError::Interrupted {
                file: sc.source.clone(),
                t_s: r.k as f64 * r.hc,
                duration_s: sc.spec.simulation.duration,
            });
        }
    }
    bar.finish_and_clear();
    Ok(r.finish(info, start.elapsed().as_secs_f64()))
}

/// One rollout of a scenario's control loop, advanced one control period at a time by
/// [`Rollout::period`]: the state of [`run_loop`] (controller state, buffers, recorder), all
/// preallocated when it is created.
pub struct Rollout<'a, P: Plant> {
    sc: &'a Scenario,
    plant: &'a mut P,
    controller: &'a Controller,
    cst: crate::control::ControllerState,
    rec: Recorder,
    record_every: Option<usize>,
    hc: f64,
    /// Number of control periods of the run.
    pub periods: usize,
    /// Control instants handled so far.
    pub k: usize,
    done: bool,
    unstable: Option<Unstable>,
    des: Vec<Sample>,
    meas: Measurement,
    truth: Measurement,
    tau: Vec<f64>,
    applied: Vec<f64>,
    fric: Vec<f64>,
    limits: LimitMonitor,
}

impl<'a, P: Plant> Rollout<'a, P> {
    /// A rollout at the plant's current state.
    pub fn new(
        sc: &'a Scenario,
        plant: &'a mut P,
        controller: &'a Controller,
        opts: RunOptions,
    ) -> Rollout<'a, P> {
        let hc = control_period(sc);
        let periods = (sc.spec.simulation.duration / hc).round() as usize;
        let record_every = match opts.record {
            Recording::Scenario => Some(
                sc.spec
                    .simulation
                    .record_every
                    .unwrap_or_else(|| periods.div_ceil(20_000).max(1)),
            ),
            Recording::Every(k) => Some(k.max(1)),
            Recording::Off => None,
        };
        let rows = record_every.map_or(0, |k| periods / k + 2);
        let n = sc.model.n_links();
        Rollout {
            sc,
            rec: Recorder::new(sc, &sc.desired, rows),
            cst: controller.initial_state(!opts.no_histories, sc.spec.simulation.duration),
            plant,
            controller,
            record_every,
            hc,
            periods,
            k: 0,
            done: false,
            unstable: None,
            des: vec![Sample::default(); n],
            meas: Measurement::zeros(n),
            truth: Measurement::zeros(n),
            tau: vec![0.0; n],
            applied: vec![0.0; n],
            fric: vec![0.0; n],
            limits: LimitMonitor::new(sc),
        }
    }

    /// Handles control instant k (measure, control, record) and, unless it is the last,
    /// advances the plant by one control period. False once the run is over (last instant
    /// handled, or the plant diverged).
    pub fn period(&mut self) -> bool {
        if self.done {
            return false;
        }
        let k = self.k;
        let last = k == self.periods;
        self.plant.measure_into(&mut self.meas);
        for (j, d) in self.sc.desired.iter().enumerate() {
            self.des[j] = match d {
                Some(r) => r.sample(self.meas.t),
                None => Sample {
                    pos: self.meas.q_link[j],
                    ..Default::default()
                },
            };
        }
        self.controller
            .update(&mut self.cst, &self.meas, &self.des, &mut self.tau);
        self.plant.apply(&self.tau);
        self.plant.truth_into(&mut self.truth);
        let stop = self.limits.observe(
            self.truth.t,
            &self.truth.q_link,
            &self.truth.v_link,
            &self.tau,
        );
        self.rec.accumulate(&self.truth, &self.des, self.hc, last);
        // The instant a diverging run stops at is recorded: the plots show where it went.
        if let Some(every) = self.record_every
            && (k.is_multiple_of(every) || last || stop.is_some())
        {
            self.plant.applied_into(&mut self.applied);
            self.plant.friction_torques_into(&mut self.fric);
            self.rec
                .record(&self.truth, &self.des, &self.applied, &self.fric);
            for (j, v) in self.meas.v_motor.iter().enumerate() {
                self.rec.series.v_motor_measured[j].push(*v);
            }
        }
        if let Some((j, what)) = stop {
            self.unstable = Some(Unstable {
                t: self.truth.t,
                joint: self.sc.model.joints[j].name.clone(),
                what,
            });
            self.done = true;
            return false;
        }
        if last {
            self.done = true;
            return false;
        }
        if let Err(u) = self.plant.advance(self.hc) {
            self.unstable = Some(u);
            self.done = true;
            return false;
        }
        self.k += 1;
        true
    }

    /// The result (`wall`: the wall-clock time it took, s).
    pub fn finish(self, info: BackendInfo, wall: f64) -> RunResult {
        let steps = (self.plant.time() / self.sc.spec.simulation.dt).round() as usize;
        let summary = self.rec.summary(
            self.sc,
            &self.sc.desired,
            SummaryInfo {
                backend: info.backend,
                rotor_coupling: info.rotor_coupling,
                controller: self.controller.name().to_string(),
                integrator: info.integrator,
                steps,
                simulated: self.plant.time(),
                wall,
                unstable: self.unstable,
                limit_violations: self.limits.violations(&self.rec.series.joints),
            },
        );
        RunResult {
            summary,
            series: self.rec.series,
            controller: self.cst.history,
            reference: None,
        }
    }
}

/// The progress of a run of `len` control periods named `name`, reported to the installed
/// [`crate::progress::ProgressObserver`] when `show` (silent otherwise).
pub fn progress_bar(show: bool, len: u64, name: &str) -> crate::progress::Task {
    crate::progress::task(show, len, name)
}
