//! Metrics: the recorded time series and the error measures of thesis ch.2–4, accumulated while a
//! run goes (preallocated: recording allocates nothing per step), and the run summary.

use super::Scenario;
use crate::control::Unstable;
use crate::control::trajectory::{Sample, Trajectory};
use nalgebra::Vector3;
use serde::Serialize;

/// Recorded signals, one row per recorded instant; per-joint vectors indexed `[joint][row]`.
#[derive(Debug, Clone, Default, PartialEq)]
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
    /// Flexible arms (empty otherwise): per link, tip deflection from the rigid shadow link
    /// w_i(L_i), m (0 for rigid links).
    pub tip_deflection: Vec<Vec<f64>>,
    /// Flexible arms: per link, slope at the next joint w_i′(L_i), rad.
    pub tip_slope: Vec<Vec<f64>>,
    /// Flexible arms: per modal amplitude (layout order), m; `modal_names` names them.
    pub modal: Vec<Vec<f64>>,
    /// Names of the modal amplitudes, `<joint>.<k>` (k from 1).
    pub modal_names: Vec<String>,
    /// Flexible arms: distance of the true tip from the rigid shadow arm's tip (same q), m.
    pub tip_shadow_offset: Vec<f64>,
}

impl TimeSeries {
    /// The columns of `timeseries.csv` in file order, each with its header name: `t` (s), then
    /// per joint J `q_link.J, q_motor.J` (rad), `v_link.J, v_motor.J` (rad/s), `q_des.J` (rad,
    /// NaN without a desired motion), `tau_motor.J, tau_friction.J` (N·m), then `tip_x, tip_y,
    /// tip_z, tip_des_x, tip_des_y, tip_des_z` (m); flexible arms add `tip_deflection.J` (m),
    /// `tip_slope.J` (rad) per joint, `modal.<joint>.<k>` (m) and `tip_shadow_offset` (m).
    pub fn columns(&self) -> Vec<(String, &[f64])> {
        let mut out: Vec<(String, &[f64])> = vec![("t".into(), &self.t)];
        for (j, name) in self.joints.iter().enumerate() {
            for (c, col) in [
                ("q_link", &self.q_link[j]),
                ("q_motor", &self.q_motor[j]),
                ("v_link", &self.v_link[j]),
                ("v_motor", &self.v_motor[j]),
                ("q_des", &self.q_des[j]),
                ("tau_motor", &self.tau_motor[j]),
                ("tau_friction", &self.tau_friction[j]),
            ] {
                out.push((format!("{c}.{name}"), col));
            }
        }
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            out.push((format!("tip_{axis}"), &self.tip[a]));
        }
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            out.push((format!("tip_des_{axis}"), &self.tip_des[a]));
        }
        let flex = self
            .tip_deflection
            .first()
            .is_some_and(|c| c.len() == self.t.len());
        if flex {
            for (j, name) in self.joints.iter().enumerate() {
                out.push((format!("tip_deflection.{name}"), &self.tip_deflection[j]));
                out.push((format!("tip_slope.{name}"), &self.tip_slope[j]));
            }
            for (m, name) in self.modal.iter().zip(&self.modal_names) {
                out.push((format!("modal.{name}"), m));
            }
            out.push(("tip_shadow_offset".into(), &self.tip_shadow_offset));
        }
        out
    }

    /// An empty series for these joints with room for `rows` rows in every rigid-arm column
    /// (the flexible-arm columns stay empty), so that recording allocates nothing.
    pub fn with_capacity(joints: Vec<String>, rows: usize) -> TimeSeries {
        let n = joints.len();
        let col = || Vec::with_capacity(rows);
        let cols = || (0..n).map(|_| col()).collect::<Vec<_>>();
        TimeSeries {
            joints,
            t: col(),
            q_link: cols(),
            q_motor: cols(),
            v_link: cols(),
            v_motor: cols(),
            v_motor_measured: cols(),
            q_des: cols(),
            tau_motor: cols(),
            tau_friction: cols(),
            tip: [col(), col(), col()],
            tip_des: [col(), col(), col()],
            ..Default::default()
        }
    }
}

/// Per-joint error measures (thesis ch.2–4); `None` when the joint has no desired motion.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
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
    /// q_f − q_0 of the whole desired motion, rad: what the % errors are divided by (None:
    /// no desired motion, or one that returns to its start).
    pub q_f_rad: Option<f64>,
}

/// Tip error measures.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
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

/// A URDF limit a run went beyond (first crossing and the extreme over the run), in
/// `summary.json` and on the console.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LimitViolation {
    /// Joint.
    pub joint: String,
    /// "position" (rad or m), "velocity" (rad/s or m/s) of the link, or "effort" (N·m or N:
    /// the torque the controller demanded).
    pub kind: String,
    /// First time the limit was exceeded, s.
    pub t_s: f64,
    /// The value at that time.
    pub value: f64,
    /// The limit it crossed (the lower or upper bound, or the magnitude limit).
    pub limit: f64,
    /// The most extreme value over the run (largest magnitude beyond the limit).
    pub peak: f64,
    /// Effort only: the plant saturated the torque at the limit (`plant.urdf_effort_limits`).
    pub saturated: bool,
}

/// First crossing of a limit: (first t, value at first, limit, extreme value so far).
type Crossing = (f64, f64, f64, f64);

/// Watches the URDF limits at every control instant without allocating: link positions
/// against `[lower, upper]`, link speeds against `velocity`, demanded motor torques against
/// `effort`. It also stops a diverging run: a link beyond its position limits by more than
/// their span, or faster than 10 × its velocity limit, has left any physical motion (the
/// model has no joint stops), so the run is reported unstable there instead of running on to
/// NaN.
#[derive(Debug, Clone)]
pub struct LimitMonitor {
    limits: Vec<crate::model::Limits>,
    saturating: bool,
    /// Per joint and kind (position, velocity, effort).
    first: Vec<[Option<Crossing>; 3]>,
}

impl LimitMonitor {
    /// A monitor for the scenario's joints.
    pub fn new(sc: &Scenario) -> LimitMonitor {
        let inf = crate::model::Limits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            effort: f64::INFINITY,
            velocity: f64::INFINITY,
        };
        let limits: Vec<_> = sc
            .model
            .joints
            .iter()
            .map(|j| j.limits.unwrap_or(inf))
            .collect();
        LimitMonitor {
            first: vec![[None; 3]; limits.len()],
            limits,
            saturating: sc.spec.plant.urdf_effort_limits,
        }
    }

    fn note(slot: &mut Option<Crossing>, t: f64, v: f64, limit: f64) {
        match slot {
            None => *slot = Some((t, v, limit, v)),
            Some(s) if v.abs() > s.3.abs() => s.3 = v,
            _ => {}
        }
    }

    /// Checks one control instant (`q`, `v`: true link positions and velocities, `tau`: the
    /// demanded motor torques); returns `(joint, what)` when the run must stop as diverged.
    pub fn observe(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
    ) -> Option<(usize, String)> {
        let mut stop = None;
        for (j, l) in self.limits.iter().enumerate() {
            let slot = &mut self.first[j];
            if q[j] < l.lower || q[j] > l.upper {
                let lim = if q[j] < l.lower { l.lower } else { l.upper };
                Self::note(&mut slot[0], t, q[j], lim);
                let span = l.upper - l.lower;
                if stop.is_none() && (q[j] < l.lower - span || q[j] > l.upper + span) {
                    stop = Some((
                        j,
                        format!(
                            "the link reached q = {:.4} rad, beyond its URDF position limits \
                             [{}, {}] rad by more than their span (first outside at t = {:.4} s): \
                             diverging",
                            q[j],
                            l.lower,
                            l.upper,
                            slot[0].map_or(t, |s| s.0)
                        ),
                    ));
                }
            }
            if v[j].abs() > l.velocity {
                Self::note(&mut slot[1], t, v[j], l.velocity);
                if stop.is_none() && v[j].abs() > 10.0 * l.velocity {
                    stop = Some((
                        j,
                        format!(
                            "the link speed reached {:.4} rad/s, 10 × its URDF velocity limit {} \
                             rad/s (first beyond at t = {:.4} s): diverging",
                            v[j],
                            l.velocity,
                            slot[1].map_or(t, |s| s.0)
                        ),
                    ));
                }
            }
            if tau[j].abs() > l.effort {
                Self::note(&mut slot[2], t, tau[j], l.effort);
            }
        }
        stop
    }

    /// The limits exceeded, joint by joint (position, velocity, effort).
    pub fn violations(&self, names: &[String]) -> Vec<LimitViolation> {
        let mut out = Vec::new();
        for (j, kinds) in self.first.iter().enumerate() {
            for (k, slot) in kinds.iter().enumerate() {
                if let Some((t, value, limit, peak)) = slot {
                    out.push(LimitViolation {
                        joint: names[j].clone(),
                        kind: ["position", "velocity", "effort"][k].into(),
                        t_s: *t,
                        value: *value,
                        limit: if k == 0 { *limit } else { limit.abs() },
                        peak: *peak,
                        saturated: k == 2 && self.saturating,
                    });
                }
            }
        }
        out
    }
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
    /// URDF limits exceeded during the run (empty: none).
    pub limit_violations: Vec<LimitViolation>,
    /// Flexible-link measures (absent for rigid arms).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flexible: Option<FlexMetrics>,
}

impl Summary {
    /// The run's metrics keyed like the metric columns of a sweep's `results.csv`
    /// ([`metric_names`]): `tip.*_m` and `joints.<joint>.*` (rad, %), only those the run has.
    pub fn metrics(&self) -> std::collections::BTreeMap<String, f64> {
        let mut metrics = std::collections::BTreeMap::new();
        if let Some(t) = &self.tip {
            metrics.insert("tip.max_err_m".into(), t.max_err_m);
            metrics.insert("tip.rmse_m".into(), t.rmse_m);
            metrics.insert("tip.final_err_m".into(), t.final_err_m);
        }
        for j in &self.joints {
            for (m, v) in [
                ("rmse_rad", j.rmse_rad),
                ("max_abs_err_rad", j.max_abs_err_rad),
                ("max_norm_err_pct", j.max_norm_err_pct),
                ("sse_pct", j.sse_pct),
                ("final_err_rad", j.final_err_rad),
            ] {
                if let Some(v) = v {
                    metrics.insert(format!("joints.{}.{m}", j.joint), v);
                }
            }
        }
        metrics
    }
}

/// Every metric column a run of `sc` can have (the columns of a sweep's `results.csv`,
/// sorted): `tip.{max_err,rmse,final_err}_m` and per joint `joints.<joint>.{rmse_rad,
/// max_abs_err_rad, max_norm_err_pct, sse_pct, final_err_rad}`.
pub fn metric_names(sc: &Scenario) -> Vec<String> {
    let mut out: Vec<String> = ["tip.max_err_m", "tip.rmse_m", "tip.final_err_m"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for j in &sc.model.joints {
        for m in [
            "rmse_rad",
            "max_abs_err_rad",
            "max_norm_err_pct",
            "sse_pct",
            "final_err_rad",
        ] {
            out.push(format!("joints.{}.{m}", j.name));
        }
    }
    out.sort();
    out
}

/// Deflection measures of a flexible arm's run (the tip of every link from its rigid shadow).
#[derive(Debug, Clone, Serialize)]
pub struct FlexMetrics {
    /// Per link (joint order, rigid links included with zeros): max |w_i(L_i)|, m.
    pub max_abs_tip_deflection_m: Vec<f64>,
    /// Per link: max |w_i(L_i)| after the desired motion ends (t ≥ t_f; the whole run
    /// without a desired motion): the residual vibration, m.
    pub residual_tip_deflection_m: Vec<f64>,
    /// Per link: w_i(L_i) at the end, m.
    pub final_tip_deflection_m: Vec<f64>,
    /// Per link: max |w_i′(L_i)|, rad.
    pub max_abs_tip_slope_rad: Vec<f64>,
    /// max distance of the true tip from the rigid shadow arm's tip, m.
    pub max_tip_shadow_offset_m: f64,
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
    /// URDF limits exceeded.
    pub limit_violations: Vec<LimitViolation>,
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
    poses: Vec<nalgebra::Isometry3<f64>>,
    qd: Vec<f64>,
    /// Flexible arms: max |w|, residual max |w|, last w, max |slope| per link, max offset.
    flex: Option<FlexAcc>,
}

#[derive(Debug, Clone)]
struct FlexAcc {
    max_w: Vec<f64>,
    resid_w: Vec<f64>,
    last_w: Vec<f64>,
    max_slope: Vec<f64>,
    max_offset: f64,
}

/// The latest end time of the desired motions, s (0 when no joint has one).
pub fn desired_end(desired: &[Option<Trajectory>]) -> f64 {
    desired
        .iter()
        .flatten()
        .map(|r| r.final_time())
        .fold(0.0, f64::max)
}

/// The window the tracking metrics cover, s: until the desired motions end, at most the
/// run's `duration` (the whole run when no joint has a desired motion).
pub fn metrics_window(desired: &[Option<Trajectory>], duration: f64) -> f64 {
    let tf = desired_end(desired);
    if tf > 0.0 { tf.min(duration) } else { duration }
}

impl Recorder {
    /// A recorder for a scenario with the given desired motions, with room for `rows`
    /// recorded rows (so recording allocates nothing while the run goes).
    pub fn new(sc: &Scenario, desired: &[Option<Trajectory>], rows: usize) -> Recorder {
        let n = sc.model.n_links();
        let window = metrics_window(desired, sc.spec.simulation.duration);
        let col = || Vec::with_capacity(rows);
        let cols = || (0..n).map(|_| col()).collect::<Vec<_>>();
        let joints = sc.model.joints.iter().map(|j| j.name.clone()).collect();
        let mut series = TimeSeries::with_capacity(joints, rows);
        let flexible = sc.plant_model.has_flexible_links();
        if flexible {
            series.tip_deflection = cols();
            series.tip_slope = cols();
            series.tip_shadow_offset = col();
            for (i, j) in sc.model.joints.iter().enumerate() {
                for k in 0..sc.plant_model.flexible_link(i).map_or(0, |f| f.modes) {
                    series.modal_names.push(format!("{}.{}", j.name, k + 1));
                    series.modal.push(col());
                }
            }
        }
        let flex = flexible.then(|| FlexAcc {
            max_w: vec![0.0; n],
            resid_w: vec![0.0; n],
            last_w: vec![0.0; n],
            max_slope: vec![0.0; n],
            max_offset: 0.0,
        });
        Recorder {
            series,
            flex,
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
            poses: Vec::with_capacity(n),
            qd: vec![0.0; n],
        }
    }

    /// Tip positions of the measured q and of the desired samples (allocation-free).
    fn tips(
        &mut self,
        q: &[f64],
        true_tip: Option<[f64; 3]>,
        des: &[Sample],
    ) -> (Vector3<f64>, Vector3<f64>) {
        for (d, s) in self.qd.iter_mut().zip(des) {
            *d = s.pos;
        }
        // A flexible arm's true (deflected) tip when the plant measures it.
        let tip = match true_tip {
            Some(p) => Vector3::from(p),
            None => self
                .model
                .frame_position_with(q, self.tip_frame, &mut self.poses),
        };
        let tip_d = self
            .model
            .frame_position_with(&self.qd, self.tip_frame, &mut self.poses);
        (tip, tip_d)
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
        if let Some(f) = &mut self.flex
            && m.tip_deflection.len() == f.max_w.len()
        {
            let after = m.t >= self.window - 1e-12;
            for i in 0..f.max_w.len() {
                let w = m.tip_deflection[i];
                f.max_w[i] = f.max_w[i].max(w.abs());
                f.max_slope[i] = f.max_slope[i].max(m.tip_slope[i].abs());
                if after || self.has_des.iter().all(|&h| !h) {
                    f.resid_w[i] = f.resid_w[i].max(w.abs());
                }
                f.last_w[i] = w;
            }
            if let Some(p) = m.tip {
                let rigid =
                    self.model
                        .frame_position_with(&m.q_link, self.tip_frame, &mut self.poses);
                f.max_offset = f.max_offset.max((Vector3::from(p) - rigid).norm());
            }
        }
        if self.has_des.iter().all(|&h| h) {
            let (tip, tip_d) = self.tips(&m.q_link, m.tip, des);
            let e = (tip - tip_d).norm();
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
        if !self.series.tip_deflection.is_empty() && m.tip_deflection.len() == m.q_link.len() {
            let s = &mut self.series;
            for j in 0..m.q_link.len() {
                s.tip_deflection[j].push(m.tip_deflection[j]);
                s.tip_slope[j].push(m.tip_slope[j]);
            }
            for (k, col) in s.modal.iter_mut().enumerate() {
                col.push(m.modal.get(k).copied().unwrap_or(f64::NAN));
            }
            let off = match m.tip {
                Some(p) => {
                    let rigid =
                        self.model
                            .frame_position_with(&m.q_link, self.tip_frame, &mut self.poses);
                    (Vector3::from(p) - rigid).norm()
                }
                None => f64::NAN,
            };
            self.series.tip_shadow_offset.push(off);
        }
        let (tip, tip_d) = self.tips(&m.q_link, m.tip, des);
        let all = self.has_des.iter().all(|&h| h);
        let tip_d = if all {
            tip_d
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
        desired: &[Option<Trajectory>],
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
                    q_f_rad: span.filter(|s| s.abs() > 1e-12),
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
            // Whole steps: drop the rounding residue of summing Δt (1.9999999999997962).
            simulated_s: (info.simulated * 1e9).round() / 1e9,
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
            limit_violations: info.limit_violations,
            flexible: self.flex.as_ref().map(|f| FlexMetrics {
                max_abs_tip_deflection_m: f.max_w.clone(),
                residual_tip_deflection_m: f.resid_w.clone(),
                final_tip_deflection_m: f.last_w.clone(),
                max_abs_tip_slope_rad: f.max_slope.clone(),
                max_tip_shadow_offset_m: f.max_offset,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Limits;

    fn monitor() -> LimitMonitor {
        LimitMonitor {
            limits: vec![Limits {
                lower: -1.0,
                upper: 2.0,
                effort: 5.0,
                velocity: 3.0,
            }],
            saturating: true,
            first: vec![[None; 3]],
        }
    }

    /// First crossing and extreme of each kind; the run stops beyond the span (3 rad past a
    /// bound) or at 10 × the velocity limit, not before.
    #[test]
    fn limits_are_recorded_and_divergence_stops() {
        let mut m = monitor();
        assert!(m.observe(0.0, &[0.0], &[0.0], &[1.0]).is_none());
        assert!(m.observe(0.1, &[2.5], &[-3.5], &[-6.0]).is_none());
        assert!(m.observe(0.2, &[4.9], &[29.0], &[7.0]).is_none());
        let v = m.violations(&["j".into()]);
        assert_eq!(v.len(), 3);
        assert_eq!(
            (
                v[0].kind.as_str(),
                v[0].t_s,
                v[0].value,
                v[0].limit,
                v[0].peak
            ),
            ("position", 0.1, 2.5, 2.0, 4.9)
        );
        assert_eq!(
            (v[1].kind.as_str(), v[1].value, v[1].limit, v[1].peak),
            ("velocity", -3.5, 3.0, 29.0)
        );
        assert_eq!(
            (v[2].kind.as_str(), v[2].value, v[2].peak, v[2].saturated),
            ("effort", -6.0, 7.0, true)
        );
        // 5.1 > 2 + span 3: stop.
        let stop = m.observe(0.3, &[5.1], &[0.0], &[0.0]).expect("stops");
        assert_eq!(stop.0, 0);
        assert!(
            stop.1.contains("first outside at t = 0.1000 s"),
            "{}",
            stop.1
        );
        let mut m = monitor();
        assert!(m.observe(0.0, &[0.0], &[30.0], &[0.0]).is_none());
        assert!(
            m.observe(0.1, &[0.0], &[-30.1], &[0.0])
                .expect("stops")
                .1
                .contains("10 ×")
        );
    }
}
