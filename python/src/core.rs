//! The adapter: every call from the extension into the flexarm library is in this module, in
//! plain Rust types (slices, vectors, strings), so that the Python layer (`lib.rs`) never
//! names a library item and this file alone follows the library's API.

use flexarm::batch::exec::{ExecOptions, run_jobs};
use flexarm::batch::gpu;
use flexarm::batch::params::{BaseScenario, ParamPath};
use flexarm::batch::rollout::{metric_names, record_of};
use flexarm::batch::sweep::{SweepOptions, SweepSpec, run_sweep};
use flexarm::dynamics::integrate::{Integrator, Simulator, State, StepReport};
use flexarm::dynamics::{Dynamics, RotorCoupling};
use flexarm::scenario::Scenario;
use flexarm::scenario::runner::{self, RunOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a call of the adapter fails with; Python raises it as `flexarm.Error` with this
/// message.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The library's error, its message unchanged (file, element or key, value).
    #[error(transparent)]
    Library(#[from] flexarm::Error),
    /// An argument of the Python call is wrong, or a rollout of a batch failed (the message
    /// names the argument or the rollout).
    #[error("{0}")]
    Argument(String),
}

impl From<String> for Error {
    fn from(message: String) -> Error {
        Error::Argument(message)
    }
}

/// A robot model loaded from URDF.
#[derive(Clone)]
pub struct Model {
    inner: Arc<flexarm::model::Model>,
}

impl Model {
    /// Loads a URDF with the flexarm extension.
    pub fn from_urdf(path: &Path) -> Result<Model, Error> {
        let m = flexarm::model::urdf::load_file(path).map_err(flexarm::Error::from)?;
        Ok(Model { inner: Arc::new(m) })
    }
    /// Robot name.
    pub fn name(&self) -> String {
        self.inner.name.clone()
    }
    /// Joint names (model order).
    pub fn joint_names(&self) -> Vec<String> {
        self.inner.joints.iter().map(|j| j.name.clone()).collect()
    }
    /// Names of the joints with a motor coordinate θ (compliant joints), in θ order.
    pub fn motor_joint_names(&self) -> Vec<String> {
        (0..self.inner.n_links())
            .filter(|&j| self.inner.motor_of_joint(j).is_some())
            .map(|j| self.inner.joints[j].name.clone())
            .collect()
    }
    /// Link coordinates.
    pub fn n_links(&self) -> usize {
        self.inner.n_links()
    }
    /// Motor coordinates θ.
    pub fn n_motors(&self) -> usize {
        self.inner.n_motors()
    }
    /// Modal amplitudes of flexible links.
    pub fn n_modes(&self) -> usize {
        self.inner.n_modes()
    }
    /// Moving mass, kg.
    pub fn moving_mass(&self) -> f64 {
        self.inner.moving_mass()
    }
}

/// A simulation state (time, positions [q; θ; δ], velocities, friction states).
#[derive(Clone)]
pub struct SimState {
    inner: State,
}

impl SimState {
    /// Time, s.
    pub fn t(&self) -> f64 {
        self.inner.t
    }
    /// Generalized positions x = [q; θ; δ].
    pub fn x(&self) -> &[f64] {
        self.inner.x.as_slice()
    }
    /// Generalized velocities.
    pub fn v(&self) -> &[f64] {
        self.inner.v.as_slice()
    }
    /// Sets positions and velocities (same lengths as now).
    pub fn set(&mut self, x: Option<&[f64]>, v: Option<&[f64]>, t: Option<f64>) {
        if let Some(x) = x {
            self.inner.x.as_mut_slice().copy_from_slice(x);
        }
        if let Some(v) = v {
            self.inner.v.as_mut_slice().copy_from_slice(v);
        }
        if let Some(t) = t {
            self.inner.t = t;
        }
    }
}

/// A single-rollout simulator.
#[derive(Clone)]
pub struct Sim {
    inner: Simulator,
    n_links: usize,
    n_motors: usize,
    n_x: usize,
    coupling: &'static str,
}

/// One rollout's trajectory: rows of every recorded instant (T + 1 of them).
pub struct Trace {
    /// Time, s (T + 1).
    pub t: Vec<f64>,
    /// Positions, row-major (T + 1) × n_x.
    pub x: Vec<f64>,
    /// Velocities, row-major (T + 1) × n_x.
    pub v: Vec<f64>,
    /// Friction torque per joint, row-major (T + 1) × n_links (0 at row 0), N·m.
    pub tau_friction: Vec<f64>,
    /// The final state.
    pub last: SimState,
    /// None: every step succeeded; else (time, joint, what) of the failed step.
    pub unstable: Option<(f64, String, String)>,
    /// Steps taken.
    pub steps: usize,
}

impl Sim {
    /// A simulator of `model` with coupling `reduced|full|thesis`, integrator
    /// `rk4|semi_implicit_euler`, step `dt` s.
    pub fn new(model: &Model, coupling: &str, integrator: &str, dt: f64) -> Result<Sim, Error> {
        let (variant, coupling) = match coupling {
            "reduced" => (RotorCoupling::Reduced, "reduced"),
            "full" => (RotorCoupling::Full, "full"),
            "thesis" => (RotorCoupling::Thesis, "thesis"),
            o => {
                return Err(
                    format!("coupling '{o}': expected one of 'reduced', 'full', 'thesis'").into(),
                );
            }
        };
        let integ = match integrator {
            "rk4" => Integrator::Rk4,
            "semi_implicit_euler" => Integrator::SemiImplicitEuler,
            o => {
                return Err(
                    format!("integrator '{o}': expected 'rk4' or 'semi_implicit_euler'").into(),
                );
            }
        };
        if !(dt.is_finite() && dt > 0.0) {
            return Err(format!("dt = {dt}: the step must be a positive number of seconds").into());
        }
        let dynamics = Dynamics::new(model.inner.clone(), variant)
            .map_err(|e| format!("{}: coupling '{coupling}': {e}", model.inner.name))?;
        let n_x = dynamics.n_x();
        let inner = Simulator::from_dynamics(dynamics, integ, dt);
        Ok(Sim {
            inner,
            n_links: model.n_links(),
            n_motors: model.n_motors(),
            n_x,
            coupling,
        })
    }
    /// Step, s.
    pub fn dt(&self) -> f64 {
        self.inner.dt()
    }
    /// Integrator name.
    pub fn integrator(&self) -> &'static str {
        self.inner.integrator().name()
    }
    /// Coupling name.
    pub fn coupling(&self) -> &'static str {
        self.coupling
    }
    /// Link coordinates n, motor coordinates, all coordinates.
    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.n_links, self.n_motors, self.n_x)
    }
    /// Rest state at x = 0.
    pub fn rest_state(&self) -> SimState {
        SimState {
            inner: self.inner.rest_state(),
        }
    }
    /// Checks that a state belongs to this simulator.
    pub fn check_state(&self, s: &SimState) -> Result<(), Error> {
        let r = self.inner.rest_state();
        if s.inner.x.len() != self.n_x || s.inner.friction.len() != r.friction.len() {
            return Err(format!(
                "state has {} coordinates and {} friction states; this simulator has {} and {}",
                s.inner.x.len(),
                s.inner.friction.len(),
                self.n_x,
                r.friction.len()
            )
            .into());
        }
        Ok(())
    }
    /// Total mechanical energy, J.
    pub fn energy(&mut self, s: &SimState) -> f64 {
        self.inner.energy(&s.inner)
    }
    /// One step with torques `tau` (N·m, one per joint); Err names the failed step.
    pub fn step(&mut self, s: &mut SimState, tau: &[f64]) -> Result<(), Error> {
        match self.inner.step(&mut s.inner, tau) {
            StepReport::Ok => Ok(()),
            StepReport::Unstable { t, joint, what } => Err(format!(
                "unstable at t = {t} s{}: {what}",
                if joint.is_empty() {
                    String::new()
                } else {
                    format!(" (joint '{joint}')")
                }
            )
            .into()),
        }
    }

    /// Rolls out T = `taus.len() / n_links` steps from `s0` with the torque rows of `taus`
    /// (row-major T × n_links, N·m). Stops at a failed step (the rows after it stay NaN) or
    /// when `cancel` is set.
    pub fn rollout(&mut self, s0: &SimState, taus: &[f64], cancel: &AtomicBool) -> Trace {
        let n = self.n_links;
        let nx = self.n_x;
        let steps = taus.len() / n;
        let rows = steps + 1;
        let mut t = vec![f64::NAN; rows];
        let mut x = vec![f64::NAN; rows * nx];
        let mut v = vec![f64::NAN; rows * nx];
        let mut tf = vec![f64::NAN; rows * n];
        let mut s = s0.inner.clone();
        let put = |s: &State, r: usize, t: &mut [f64], x: &mut [f64], v: &mut [f64]| {
            t[r] = s.t;
            x[r * nx..(r + 1) * nx].copy_from_slice(s.x.as_slice());
            v[r * nx..(r + 1) * nx].copy_from_slice(s.v.as_slice());
        };
        put(&s, 0, &mut t, &mut x, &mut v);
        tf[..n].fill(0.0);
        let mut unstable = None;
        let mut done = 0;
        for k in 0..steps {
            if k % 4096 == 0 && cancel.load(Ordering::Relaxed) {
                break;
            }
            match self.inner.step(&mut s, &taus[k * n..(k + 1) * n]) {
                StepReport::Ok => {}
                StepReport::Unstable { t, joint, what } => {
                    unstable = Some((t, joint, what));
                    break;
                }
            }
            done = k + 1;
            put(&s, k + 1, &mut t, &mut x, &mut v);
            self.inner
                .joint_friction_torques_into(&s, &mut tf[(k + 1) * n..(k + 2) * n]);
        }
        Trace {
            t,
            x,
            v,
            tau_friction: tf,
            last: SimState { inner: s },
            unstable,
            steps: done,
        }
    }
}

/// Parses `key = value` overrides into parameter paths checked against `base`.
fn checked_values(
    base: &BaseScenario,
    values: &[(String, f64)],
) -> Result<Vec<(ParamPath, f64)>, Error> {
    let mut out = Vec::with_capacity(values.len());
    for (k, v) in values {
        let p = ParamPath::parse(k).map_err(|e| format!("{}: {e}", base.file.display()))?;
        base.check_path(&p)
            .map_err(|e| format!("{}: {e}", base.file.display()))?;
        out.push((p, *v));
    }
    Ok(out)
}

/// A loaded scenario with its overrides.
#[derive(Clone)]
pub struct Scen {
    base: Arc<BaseScenario>,
    values: Vec<(ParamPath, f64)>,
    scenario: Scenario,
}

/// What a scenario run gives.
pub struct RunOut {
    /// The sweep's metric columns of this run (absent metrics left out).
    pub metrics: Vec<(String, f64)>,
    /// False when the run diverged.
    pub stable: bool,
    /// Steps taken.
    pub steps: usize,
    /// summary.json as `flexarm run` writes it.
    pub summary_json: String,
    /// The timeseries.csv columns (name, values; NaN for empty cells).
    pub timeseries: Vec<(String, Vec<f64>)>,
}

/// timeseries.csv's columns, in its order (see `flexarm::scenario::report::write_timeseries`).
fn columns(s: &runner::TimeSeries) -> Vec<(String, Vec<f64>)> {
    let mut out = vec![("t".to_string(), s.t.clone())];
    for (j, name) in s.joints.iter().enumerate() {
        for (c, col) in [
            ("q_link", &s.q_link[j]),
            ("q_motor", &s.q_motor[j]),
            ("v_link", &s.v_link[j]),
            ("v_motor", &s.v_motor[j]),
            ("q_des", &s.q_des[j]),
            ("tau_motor", &s.tau_motor[j]),
            ("tau_friction", &s.tau_friction[j]),
        ] {
            out.push((format!("{c}.{name}"), col.clone()));
        }
    }
    for (a, c) in ["tip_x", "tip_y", "tip_z"].iter().enumerate() {
        out.push((c.to_string(), s.tip[a].clone()));
    }
    for (a, c) in ["tip_des_x", "tip_des_y", "tip_des_z"].iter().enumerate() {
        out.push((c.to_string(), s.tip_des[a].clone()));
    }
    if s.tip_deflection
        .first()
        .is_some_and(|c| c.len() == s.t.len())
    {
        for (j, name) in s.joints.iter().enumerate() {
            out.push((
                format!("tip_deflection.{name}"),
                s.tip_deflection[j].clone(),
            ));
            out.push((format!("tip_slope.{name}"), s.tip_slope[j].clone()));
        }
        for (m, name) in s.modal_names.iter().enumerate() {
            out.push((format!("modal.{name}"), s.modal[m].clone()));
        }
        out.push(("tip_shadow_offset".into(), s.tip_shadow_offset.clone()));
    }
    out
}

impl Scen {
    /// Loads a scenario file with `overrides` (sweep-file parameter paths → values).
    pub fn load(path: &Path, overrides: &[(String, f64)]) -> Result<Scen, Error> {
        // In the order `flexarm run FILE [--set …]` loads, so that errors read the same.
        let (base, values, scenario) = if overrides.is_empty() {
            let scenario = Scenario::load(path).map_err(flexarm::Error::from)?;
            let base = BaseScenario::load(path).map_err(flexarm::Error::from)?;
            (base, Vec::new(), scenario)
        } else {
            let base = BaseScenario::load(path).map_err(flexarm::Error::from)?;
            let values = checked_values(&base, overrides)?;
            let scenario = base.scenario_with(&values).map_err(flexarm::Error::from)?;
            (base, values, scenario)
        };
        Ok(Scen {
            base: Arc::new(base),
            values,
            scenario,
        })
    }
    /// Scenario name.
    pub fn name(&self) -> String {
        self.scenario.spec.name.clone()
    }
    /// File it came from.
    pub fn source(&self) -> String {
        self.scenario.source.clone()
    }
    /// Duration, s; step, s.
    pub fn timing(&self) -> (f64, f64) {
        (
            self.scenario.spec.simulation.duration,
            self.scenario.spec.simulation.dt,
        )
    }
    /// The overrides it was loaded with.
    pub fn overrides(&self) -> Vec<(String, f64)> {
        self.values
            .iter()
            .map(|(p, v)| (p.as_str().to_string(), *v))
            .collect()
    }
    /// Every metric a rollout of this scenario may report (the sweep's metric columns).
    pub fn metric_names(&self) -> Vec<String> {
        metric_names(&self.scenario)
    }
    /// Every settable numeric parameter path.
    pub fn parameters(&self) -> Vec<String> {
        self.base.catalogue().to_vec()
    }

    /// Runs it as `flexarm run` does (recording as the scenario says); stops within
    /// [`runner::CANCEL_CHECK_PERIODS`] control periods once `cancel` is set (then Ok(None)),
    /// on every backend and in the FE reference run.
    pub fn run(&self, cancel: &AtomicBool) -> Result<Option<RunOut>, Error> {
        let res = match runner::run_cancellable(&self.scenario, RunOptions::default(), cancel) {
            Ok(r) => r,
            Err(runner::RunError::Interrupted { .. }) => return Ok(None),
            Err(e) => return Err(flexarm::Error::from(e).into()),
        };
        let rec = record_of(&res.summary);
        Ok(Some(RunOut {
            metrics: rec.metrics.into_iter().collect(),
            stable: rec.stable,
            steps: rec.steps,
            summary_json: serde_json::to_string(&res.summary).map_err(|e| e.to_string())?,
            timeseries: columns(&res.series),
        }))
    }
}

/// What a batch gives: one entry per rollout index.
pub struct BatchOut {
    /// Metric name → values (NaN where a rollout lacks it), every metric of the scenario.
    pub metrics: Vec<(String, Vec<f64>)>,
    /// Stable flags.
    pub stable: Vec<bool>,
    /// Divergence time, s (NaN when stable).
    pub unstable_t_s: Vec<f64>,
    /// Joint that diverged ("" when stable).
    pub unstable_joint: Vec<String>,
    /// Steps taken.
    pub steps: Vec<f64>,
    /// Rollouts completed (a prefix; fewer when cancelled).
    pub done: usize,
    /// "cpu" or "gpu".
    pub backend: &'static str,
}

/// One rollout per index of the equal-length `params` columns, on the base scenario of `sc`
/// with its overrides and then these values set; `backend` is `auto|cpu|gpu` as
/// `flexarm sweep --backend`.
pub fn batch(
    sc: &Scen,
    params: &[(String, Vec<f64>)],
    backend: &str,
    threads: Option<usize>,
    cancel: Arc<AtomicBool>,
) -> Result<BatchOut, Error> {
    let base = &sc.base;
    let file = base.file.display().to_string();
    let len = params.first().map_or(1, |p| p.1.len());
    for (k, v) in params {
        if v.len() != len {
            return Err(format!(
                "{file}: batch parameter '{k}' has {} values, '{}' has {len}: every array must \
                 have the same length",
                v.len(),
                params[0].0
            )
            .into());
        }
    }
    let names: Vec<(String, f64)> = params.iter().map(|(k, _)| (k.clone(), 0.0)).collect();
    let paths = checked_values(base, &names)?;
    let jobs: Vec<(usize, Vec<(ParamPath, f64)>)> = (0..len)
        .map(|i| {
            let mut vals = sc.values.clone();
            vals.extend(
                paths
                    .iter()
                    .zip(params)
                    .map(|((p, _), (_, v))| (p.clone(), v[i])),
            );
            (i, vals)
        })
        .collect();
    // The first rollout's scenario is valid (the error names the path and value); a later
    // invalid one stops the batch below.
    if let Some((i, vals)) = jobs.first() {
        base.scenario_with(vals)
            .map_err(|e| format!("rollout {i}: {e}"))?;
    }
    let which = match backend {
        "auto" => gpu::Backend::Auto,
        "cpu" => gpu::Backend::Cpu,
        "gpu" => gpu::Backend::Gpu,
        o => return Err(format!("backend '{o}': expected 'auto', 'cpu' or 'gpu'").into()),
    };
    if threads == Some(0) {
        return Err(Error::Argument("threads: must be ≥ 1".into()));
    }
    let ctx = if which == gpu::Backend::Cpu {
        None
    } else {
        let c = runner::build_controller_with(&base.scenario, Some(&base.ff_cache))
            .map_err(flexarm::Error::from)?;
        let steps = len as f64 * gpu::rollout_steps(&base.scenario);
        gpu::select_sized(
            which,
            gpu::Precision::F32,
            &base.scenario,
            &c,
            false,
            Some(steps),
        )
        .map_err(flexarm::Error::from)?
    };
    let used = if ctx.is_some() { "gpu" } else { "cpu" };
    let opts = ExecOptions {
        threads,
        progress: false,
        cancel: Some(cancel.clone()),
        label: String::new(),
        trajectory_every: None,
        gpu: ctx,
    };
    let all = metric_names(&sc.scenario);
    let mut metrics: Vec<(String, Vec<f64>)> = all
        .iter()
        .map(|m| (m.clone(), vec![f64::NAN; len]))
        .collect();
    let mut stable = vec![false; len];
    let mut ut = vec![f64::NAN; len];
    let mut uj = vec![String::new(); len];
    let mut steps = vec![f64::NAN; len];
    let mut first_err: Option<String> = None;
    let done = run_jobs(base, &jobs, &opts, |i, r| match r {
        Ok(r) => {
            for (name, col) in metrics.iter_mut() {
                if let Some(v) = r.metrics.get(name) {
                    col[i] = *v;
                }
            }
            stable[i] = r.stable;
            ut[i] = r.unstable_t_s.unwrap_or(f64::NAN);
            uj[i] = r.unstable_joint.unwrap_or_default();
            steps[i] = r.steps as f64;
        }
        Err(e) => {
            // No new rollout starts after an error.
            cancel.store(true, Ordering::SeqCst);
            if first_err.is_none() {
                first_err = Some(format!("rollout {i}: {e}"));
            }
        }
    });
    if let Some(e) = first_err {
        return Err(Error::Argument(e));
    }
    Ok(BatchOut {
        metrics,
        stable,
        unstable_t_s: ut,
        unstable_joint: uj,
        steps,
        done,
        backend: used,
    })
}

/// Options of [`sweep`], as the CLI's flags.
pub struct SweepArgs {
    /// Sweep file.
    pub file: PathBuf,
    /// Output directory (None: `out/<file stem>`).
    pub out: Option<PathBuf>,
    /// `--force`.
    pub force: bool,
    /// `--resume`.
    pub resume: bool,
    /// `--threads`.
    pub threads: Option<usize>,
    /// `--backend`.
    pub backend: String,
}

/// Runs a sweep file as `flexarm sweep` does; returns (summary.json text, output dir,
/// complete, files written).
pub fn sweep(
    a: &SweepArgs,
    cancel: Arc<AtomicBool>,
) -> Result<(String, PathBuf, bool, Vec<PathBuf>), Error> {
    if a.threads == Some(0) {
        return Err(Error::Argument("threads: must be ≥ 1".into()));
    }
    if a.force && a.resume {
        return Err(Error::Argument(
            "force and resume exclude each other".into(),
        ));
    }
    let which = match a.backend.as_str() {
        "auto" => gpu::Backend::Auto,
        "cpu" => gpu::Backend::Cpu,
        "gpu" => gpu::Backend::Gpu,
        o => return Err(format!("backend '{o}': expected 'auto', 'cpu' or 'gpu'").into()),
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| "sweep".into());
        Path::new("out").join(stem)
    });
    if flexarm::piezo::batch::sweep::is_piezo_sweep(&a.file) {
        // The piezo family of the same engine (placement × gain × delay, `[monte_carlo]`).
        use flexarm::piezo::batch::sweep::{PiezoSweep, RunOptions, run};
        let sweep = PiezoSweep::load(&a.file).map_err(flexarm::Error::from)?;
        let o = run(
            &sweep,
            &RunOptions {
                out: out.clone(),
                threads: a.threads,
                backend: which,
                progress: false,
                force: a.force,
                resume: a.resume,
                shard: None,
                stop_after: None,
                cancel: Some(cancel),
            },
        )
        .map_err(flexarm::Error::from)?;
        return Ok((o.summary.to_string(), out, o.complete, o.files));
    }
    let spec = SweepSpec::load(&a.file).map_err(flexarm::Error::from)?;
    let ctx = if which == gpu::Backend::Cpu {
        None
    } else {
        let c = runner::build_controller_with(&spec.base.scenario, Some(&spec.base.ff_cache))
            .map_err(flexarm::Error::from)?;
        let steps = spec.rollouts() as f64 * gpu::rollout_steps(&spec.base.scenario);
        gpu::select_sized(
            which,
            gpu::Precision::F32,
            &spec.base.scenario,
            &c,
            spec.trajectory_every.is_some(),
            Some(steps),
        )
        .map_err(flexarm::Error::from)?
    };
    let opts = SweepOptions {
        out,
        threads: a.threads,
        resume: a.resume,
        force: a.force,
        shard: None,
        stop_after: None,
        progress: false,
        cancel: Some(cancel),
        gpu: ctx,
    };
    let o = run_sweep(&spec, &opts).map_err(flexarm::Error::from)?;
    Ok((o.summary.to_string(), o.out, o.complete, o.files))
}
