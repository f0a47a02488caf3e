//! Identification experiments on the simulated plant, as the thesis ran them on hardware.
//!
//! * Friction map (ch.2 §3.2, ch.3 §3.1): a PID holds the motor of one joint on a triangle-wave
//!   position reference at N speeds (the other joints held at their start). On each
//!   constant-velocity segment the motor acceleration is zero, so the applied torque balances
//!   friction (plus the spring torque k(θ − q), which the encoders on motor and link measure
//!   and which is subtracted when `spring_correction` is on — the thesis did not, its arms were
//!   identified with the links attached); the mean over the settled part of the segment is one
//!   (v, τ) point. A Levenberg–Marquardt fit gives ψ = [τ_s, τ_c, v_s, c_m] for each sign of v
//!   with 95 % confidence intervals from the Jacobian at the optimum.
//! * Breakaway (Work–Energy method, ch.3 §3.2): the motor torque is ramped open loop until the
//!   encoder sees the motor move by more than `breakaway_threshold_rad`; the torque then is the
//!   breakaway torque `a`.

pub mod fit;
pub mod report;
pub mod work_energy;

use crate::control::pid::{MotorPid, PidGains};
use crate::control::plant::{NativePlant, SensedPlant};
use crate::control::trajectory::{Reference, Sample, TriangleWave};
use crate::control::{ControllerState, Plant};
use crate::friction::FrictionSpec;
use crate::scenario::{Scenario, runner};
use fit::{FitResult, fit_branch};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};

pub use crate::scenario::spec::{IdentificationSpec, PerJoint};

/// One measured friction point.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrictionPoint {
    /// Mean motor velocity over the averaged window, rad/s.
    pub v: f64,
    /// Mean friction torque, N·m.
    pub tau: f64,
    /// Commanded speed of the segment, rad/s (signed).
    pub v_ref: f64,
    /// Samples averaged.
    pub samples: usize,
}

/// Identification result for one joint.
#[derive(Debug, Clone, Serialize)]
pub struct JointIdentification {
    /// Joint name.
    pub joint: String,
    /// The plant's true friction (for comparison), if any.
    pub truth: Option<FrictionSpec>,
    /// Measured points.
    pub points: Vec<FrictionPoint>,
    /// Fit for v > 0.
    pub positive: Option<FitResult>,
    /// Fit for v < 0 (magnitudes).
    pub negative: Option<FitResult>,
    /// Breakaway torque for a positive push, N·m.
    pub breakaway_pos: Option<f64>,
    /// Breakaway torque for a negative push (magnitude), N·m.
    pub breakaway_neg: Option<f64>,
}

/// Error of an identification run.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// Bad settings.
    #[error("{file}: key '{key}': {message}")]
    Invalid {
        /// File.
        file: String,
        /// Key.
        key: String,
        /// Message.
        message: String,
    },
    /// The plant diverged.
    #[error(transparent)]
    Unstable(#[from] crate::control::Unstable),
    /// Stopped by the caller's cancel flag (Ctrl-C) during joint `joint`: `partial` holds the
    /// joints finished and the stopped joint with the experiments it finished (its points, the
    /// fits where a branch has enough of them, the breakaway ramps that ended); the experiment
    /// that was running is dropped.
    #[error(
        "interrupted during joint '{joint}' after {done} of {total} experiments (the finished \
         experiments' points are kept)"
    )]
    Interrupted {
        /// What finished.
        partial: Vec<JointIdentification>,
        /// The joint whose experiment was running.
        joint: String,
        /// Experiments finished (as counted by the progress callback).
        done: usize,
        /// Experiments the whole identification has.
        total: usize,
    },
}

/// How often (control periods) a running experiment looks at the cancel flag: a relaxed
/// atomic load per 64 periods costs nothing and answers Ctrl-C within a few milliseconds.
const CANCEL_POLL: usize = 64;

fn cancelled(cancel: Option<&AtomicBool>) -> bool {
    cancel.is_some_and(|c| c.load(Ordering::Relaxed))
}

fn make_plant(sc: &Scenario) -> SensedPlant<NativePlant> {
    let sim = runner::build_simulator(sc);
    let st = runner::initial_state(sc, &sim);
    SensedPlant::new(NativePlant::new(sim, st), runner::sensor_options(sc))
}

fn pid_for(sc: &Scenario, spec: &IdentificationSpec) -> Vec<PidGains> {
    sc.model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let inertia = if j.is_compliant() {
                j.rotor_inertia()
            } else {
                sc.model
                    .outboard_inertia_about_axis(i, &vec![0.0; sc.model.n_links()])
                    + j.rotor_inertia()
            };
            PidGains::for_inertia(inertia, spec.pid_bandwidth_hz.get(&j.name))
        })
        .collect()
}

/// Runs the friction-map experiment and the breakaway ramps on every selected joint.
pub fn identify_friction(
    sc: &Scenario,
    spec: &IdentificationSpec,
) -> Result<Vec<JointIdentification>, IdentifyError> {
    identify_friction_with(sc, spec, &mut |_, _| {})
}

/// Number of simulated experiments [`identify_friction`] runs per joint: one triangle wave per
/// speed and two breakaway ramps.
pub fn experiments_per_joint(spec: &IdentificationSpec) -> usize {
    spec.speed_list().len() + 2
}

/// [`identify_friction`], calling `progress(joint, experiments done)` after every simulated
/// experiment (see [`experiments_per_joint`]).
pub fn identify_friction_with(
    sc: &Scenario,
    spec: &IdentificationSpec,
    progress: &mut dyn FnMut(&str, usize),
) -> Result<Vec<JointIdentification>, IdentifyError> {
    identify_friction_cancellable(sc, spec, progress, None)
}

/// [`identify_friction_with`] that stops once `cancel` is set (the CLI sets it on Ctrl-C; it is
/// polled before each experiment and every `CANCEL_POLL` control periods inside one), with
/// [`IdentifyError::Interrupted`] carrying what finished.
pub fn identify_friction_cancellable(
    sc: &Scenario,
    spec: &IdentificationSpec,
    progress: &mut dyn FnMut(&str, usize),
    cancel: Option<&AtomicBool>,
) -> Result<Vec<JointIdentification>, IdentifyError> {
    spec.validate().map_err(|e| IdentifyError::Invalid {
        file: sc.source.clone(),
        key: e.key,
        message: e.message,
    })?;
    let joints = selected_joints(sc, spec)?;
    let total = joints.len() * experiments_per_joint(spec);
    let mut out = vec![];
    let mut done = 0usize;
    for j in joints {
        let name = sc.model.joints[j].name.clone();
        let (points, complete) = friction_points_until(
            sc,
            spec,
            j,
            &mut |_| {
                done += 1;
                progress(&name, done);
            },
            cancel,
        )?;
        let (ramps, ramps_done) = if complete {
            breakaway_until(sc, spec, j, cancel)?
        } else {
            ([None, None], 0)
        };
        let complete = complete && ramps_done == 2;
        done += ramps_done;
        if complete {
            progress(&name, done);
        }
        out.push(joint_identification(sc, j, points, ramps));
        if !complete {
            return Err(IdentifyError::Interrupted {
                partial: out,
                joint: name,
                done,
                total,
            });
        }
    }
    Ok(out)
}

/// The joints the identification runs on: `identification.joints`, or every joint with a
/// true friction.
pub fn selected_joints(
    sc: &Scenario,
    spec: &IdentificationSpec,
) -> Result<Vec<usize>, IdentifyError> {
    let joints: Vec<usize> = match &spec.joints {
        Some(names) => names
            .iter()
            .map(|n| {
                sc.model
                    .joint_index(n)
                    .ok_or_else(|| IdentifyError::Invalid {
                        file: sc.source.clone(),
                        key: "identification.joints".into(),
                        message: format!("no joint '{n}'"),
                    })
            })
            .collect::<Result<_, _>>()?,
        None => (0..sc.model.n_links())
            .filter(|&j| sc.true_friction(j).is_some())
            .collect(),
    };
    if joints.is_empty() {
        return Err(IdentifyError::Invalid {
            file: sc.source.clone(),
            key: "identification.joints".into(),
            message: format!(
                "no joint of robot '{}' has friction to identify (the plant's friction is none or \
                 the URDF gives no <flexarm:friction>)",
                sc.model.name
            ),
        });
    }
    Ok(joints)
}

/// Fits both branches of joint `j`'s points (a branch with fewer than five points has no fit).
fn joint_identification(
    sc: &Scenario,
    j: usize,
    points: Vec<FrictionPoint>,
    ramps: [Option<f64>; 2],
) -> JointIdentification {
    let pos: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.v > 0.0)
        .map(|p| (p.v, p.tau))
        .collect();
    let neg: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.v < 0.0)
        .map(|p| (-p.v, -p.tau))
        .collect();
    JointIdentification {
        joint: sc.model.joints[j].name.clone(),
        truth: sc.true_friction(j),
        positive: fit_branch(&pos),
        negative: fit_branch(&neg),
        points,
        breakaway_pos: ramps[0],
        breakaway_neg: ramps[1],
    }
}

/// Simulates the triangle-wave experiments of joint `j` and extracts the (v, τ) points.
pub fn friction_points(
    sc: &Scenario,
    spec: &IdentificationSpec,
    j: usize,
) -> Result<Vec<FrictionPoint>, IdentifyError> {
    friction_points_with(sc, spec, j, &mut |_| {})
}

/// [`friction_points`], calling `progress(speed index)` after each speed's experiment.
pub fn friction_points_with(
    sc: &Scenario,
    spec: &IdentificationSpec,
    j: usize,
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<FrictionPoint>, IdentifyError> {
    Ok(friction_points_until(sc, spec, j, progress, None)?.0)
}

/// [`friction_points_with`] that stops when `cancel` is set: the points of the experiments
/// that finished and whether all did (the running experiment is dropped).
fn friction_points_until(
    sc: &Scenario,
    spec: &IdentificationSpec,
    j: usize,
    progress: &mut dyn FnMut(usize),
    cancel: Option<&AtomicBool>,
) -> Result<(Vec<FrictionPoint>, bool), IdentifyError> {
    let hc = runner::control_period(sc);
    let gains = pid_for(sc, spec);
    let n = sc.model.n_links();
    let k_spring = sc.model.joints[j].compliance.map_or(0.0, |c| c.stiffness);
    let mut points = vec![];
    for (speed_index, v) in spec.speed_list().into_iter().enumerate() {
        let amp = (v * spec.segment_s / 2.0).min(spec.max_amplitude_rad);
        let tri = TriangleWave::new(0.0, amp, v, 0.0, 2).map_err(|e| IdentifyError::Invalid {
            file: sc.source.clone(),
            key: "identification.speeds".into(),
            message: format!("speed {v} rad/s: {e}"),
        })?;
        let mut plant = make_plant(sc);
        let pid = MotorPid::new(gains.clone());
        let mut cst = ControllerState {
            integral: vec![0.0; n],
            ..Default::default()
        };
        let mut tau = vec![0.0; n];
        let start = plant.measure();
        let hold: Vec<f64> = start.q_motor.clone();
        let t_end = tri.final_time();
        let periods = (t_end / hc).round() as usize;
        let mut log_t = Vec::with_capacity(periods + 1);
        let mut log_q = Vec::with_capacity(periods + 1);
        let mut log_tau = Vec::with_capacity(periods + 1);
        let mut des = vec![Sample::default(); n];
        for period in 0..=periods {
            if period.is_multiple_of(CANCEL_POLL) && cancelled(cancel) {
                return Ok((points, false));
            }
            let m = plant.measure();
            for (i, d) in des.iter_mut().enumerate() {
                *d = if i == j {
                    let mut s = tri.sample(m.t);
                    s.pos += hold[i];
                    s
                } else {
                    Sample {
                        pos: hold[i],
                        ..Default::default()
                    }
                };
            }
            pid.update(&mut cst, &m, &des, &mut tau);
            plant.apply(&tau);
            let applied = plant.applied()[j];
            let spring = k_spring * (m.q_motor[j] - m.q_link[j]);
            log_t.push(m.t);
            log_q.push(m.q_motor[j]);
            log_tau.push(if spec.spring_correction {
                applied - spring
            } else {
                applied
            });
            plant.advance(hc)?;
        }
        // Inner (full-length) segments only: the first and last run from/to rest.
        let segs = tri.constant_velocity_segments();
        for &(t0, t1, vel) in segs.iter().skip(1).take(segs.len().saturating_sub(2)) {
            let ta = t0 + spec.settle_fraction * (t1 - t0);
            let idx: Vec<usize> = (0..log_t.len())
                .filter(|&k| log_t[k] >= ta && log_t[k] < t1)
                .collect();
            if idx.len() < 10 {
                continue;
            }
            let (a, b) = (idx[0], *idx.last().expect("non-empty"));
            let vm = (log_q[b] - log_q[a]) / (log_t[b] - log_t[a]);
            let tm = idx.iter().map(|&k| log_tau[k]).sum::<f64>() / idx.len() as f64;
            points.push(FrictionPoint {
                v: vm,
                tau: tm,
                v_ref: vel,
                samples: idx.len(),
            });
        }
        progress(speed_index);
    }
    Ok((points, true))
}

/// Breakaway torques of joint `j` for a positive and a negative ramp (others held by the PID).
pub fn breakaway(
    sc: &Scenario,
    spec: &IdentificationSpec,
    j: usize,
) -> Result<(Option<f64>, Option<f64>), IdentifyError> {
    let ([p, n], _) = breakaway_until(sc, spec, j, None)?;
    Ok((p, n))
}

/// [`breakaway`] that stops when `cancel` is set: the ramps' results ([positive, negative];
/// a ramp that did not run or was stopped is `None`) and how many ramps ran to their end.
fn breakaway_until(
    sc: &Scenario,
    spec: &IdentificationSpec,
    j: usize,
    cancel: Option<&AtomicBool>,
) -> Result<([Option<f64>; 2], usize), IdentifyError> {
    let hc = runner::control_period(sc);
    let gains = pid_for(sc, spec);
    let n = sc.model.n_links();
    let thr = spec
        .breakaway_threshold_rad
        .max(2.0 * sc.spec.plant.encoder_resolution_rad.unwrap_or(0.0));
    let limit = sc.true_friction(j).map_or(10.0, |f| {
        3.0 * f.breakaway_level(1.0).max(f.breakaway_level(-1.0)).max(0.1)
    });
    let mut res = [None, None];
    for (k, sign) in [1.0f64, -1.0].into_iter().enumerate() {
        let mut plant = make_plant(sc);
        let mut pid = MotorPid::new(gains.clone());
        let rate = spec.breakaway_rate;
        pid.set_ramp(j, sign * rate);
        let mut cst = ControllerState {
            integral: vec![0.0; n],
            ..Default::default()
        };
        let mut tau = vec![0.0; n];
        let m0 = plant.measure();
        let hold = m0.q_motor.clone();
        let des: Vec<Sample> = (0..n)
            .map(|i| Sample {
                pos: hold[i],
                ..Default::default()
            })
            .collect();
        let t_max = limit / rate;
        let mut t = 0.0;
        let mut period = 0usize;
        while t < t_max {
            if period.is_multiple_of(CANCEL_POLL) && cancelled(cancel) {
                return Ok((res, k));
            }
            period += 1;
            let m = plant.measure();
            if (m.q_motor[j] - hold[j]).abs() > thr {
                res[k] = Some(plant.applied()[j].abs());
                break;
            }
            pid.update(&mut cst, &m, &des, &mut tau);
            plant.apply(&tau);
            plant.advance(hc)?;
            t = m.t + hc;
        }
    }
    Ok((res, 2))
}
