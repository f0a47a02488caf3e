//! The Work–Energy friction compensation procedure (thesis ch.3 §3.2).
//!
//! A rest-to-rest motion starts and ends with zero kinetic energy, so over the motion the work
//! of the motor torques equals the energy friction dissipates:
//! W_τc + W_τf − W_viscous − W_coulomb = 0. The compensator τ_fd = a + b t (0 < t < −a/b) must
//! supply what the controller alone does not:
//!
//! 1. `a` = breakaway torque from a slow torque ramp ([`super::breakaway`]);
//! 2. a calibration run of the scenario's controller with only the viscous part c_m θ̇ of the
//!    compensator measures W_τc = ∫ τ θ̇ dt (all applied motor torque, θ̇ the motor velocity
//!    as the controller measured it: encoder and filter under realistic sensors); the compensator's
//!    Coulomb + viscous model gives what the desired motion dissipates, W_viscous = ∫ c_m q̇_d² dt
//!    and W_coulomb = ∫ τ_c |q̇_d| dt (in simulation with exact friction, the works along the
//!    run's own motion would balance W_τc identically: the deficit is the energy the run
//!    lacked to complete the desired motion);
//! 3. `b` solves ∫₀^{min(t_end, −a/b)} (a + b t) |θ̇| dt = −W_τc + W_viscous + W_coulomb on the
//!    calibration velocity (a one-dimensional monotone root, found by bisection on the cut-off
//!    time −a/b).
//!
//! The balance is per joint: on a chain of several joints each joint's motor also does work on
//! (and receives work from) the others through the coupling torques, which no per-joint account
//! holds, so the procedure is exact only for a single joint (the thesis applies it to the SRLFJ)
//! and approximate elsewhere. The model's friction enters W_viscous and W_coulomb: where the
//! plant dissipates differently (dynamic LuGre, start stiction), the balance has a bias.
//!
//! [`refine`] then repeats the calibration with the compensator in place until the balance
//! closes on the compensated run itself (the one-shot b is too steep under position feedback).

use super::{IdentificationSpec, IdentifyError, breakaway};
use crate::control::plant::{NativePlant, SensedPlant};
use crate::scenario::{CompensatorSpec, ControllerSpec, Scenario, runner};
use serde::Serialize;
use std::collections::BTreeMap;

/// Result for one joint.
#[derive(Debug, Clone, Serialize)]
pub struct WorkEnergyJoint {
    /// Joint name.
    pub joint: String,
    /// Breakaway torque a, N·m.
    pub a: f64,
    /// Work of the applied motor torque on the calibration run, J.
    pub w_tau_c: f64,
    /// Viscous dissipation ∫ c_m θ̇² dt, J.
    pub w_viscous: f64,
    /// Coulomb dissipation ∫ τ_c |θ̇| dt, J.
    pub w_coulomb: f64,
    /// Energy the compensator must supply, −(W_τc − ΔE_stored) + W_viscous + W_coulomb, J.
    pub w_tau_f: f64,
    /// Mechanical energy the joint still holds at the end of the calibration run (kinetic +
    /// spring, [`run_with_energy`]; ≈ 0 for a run that ends at rest), J.
    pub e_stored: f64,
    /// Slope b, N·m/s.
    pub b: f64,
    /// Viscous coefficient c_m in the direction of the motion, N·m·s/rad.
    pub c_m: f64,
    /// Coulomb level τ_c in the direction of the motion, N·m.
    pub tau_coulomb: f64,
    /// Even the longest ramp considered (−a/b = 100 t_end) cannot deliver W_τf along the
    /// calibration run's motion (e.g. a feed-forward calibration run that never broke away):
    /// b is then that bound and says nothing; use [`refine`].
    pub saturated: bool,
}

/// Replaces the compensator of a model-based controller spec.
pub fn with_compensator(c: &ControllerSpec, comp: CompensatorSpec) -> ControllerSpec {
    let mut c = c.clone();
    match &mut c {
        ControllerSpec::Rigid { compensator, .. }
        | ControllerSpec::Composite { compensator, .. }
        | ControllerSpec::Swarm { compensator, .. } => *compensator = comp,
        ControllerSpec::OpenLoop { .. } => {}
    }
    c
}

/// Runs `sc` with Work–Energy compensation (a, b per joint) and returns the run.
pub fn run_with(
    sc: &Scenario,
    a: &BTreeMap<String, f64>,
    b: &BTreeMap<String, f64>,
) -> Result<runner::RunResult, IdentifyError> {
    run_with_energy(sc, a, b).map(|(r, _)| r)
}

/// [`run_with`], and per joint (model order) the change of the mechanical energy stored in
/// that joint from start to end, J: ½ Σ ẋ_c (M ẋ)_c over its link and motor coordinates c (an
/// exact split of the kinetic energy) plus its spring's ½ k (θ − q)². On a one-joint model the
/// change of gravity's potential is included; on chains it is not split per joint.
pub fn run_with_energy(
    sc: &Scenario,
    a: &BTreeMap<String, f64>,
    b: &BTreeMap<String, f64>,
) -> Result<(runner::RunResult, Vec<f64>), IdentifyError> {
    let mut spec = sc.spec.clone();
    spec.controller = with_compensator(
        &sc.spec.controller,
        CompensatorSpec::WorkEnergy {
            a: a.clone(),
            b: b.clone(),
            viscous: BTreeMap::new(),
        },
    );
    spec.simulation.record_every = Some(1);
    let s2 = sc.with_spec(spec).map_err(|e| IdentifyError::Invalid {
        file: sc.source.clone(),
        key: "controller.compensator".into(),
        message: e.to_string(),
    })?;
    let sim = runner::build_simulator(&s2);
    let st = runner::initial_state(&s2, &sim);
    let st0 = st.clone();
    let info = runner::BackendInfo {
        backend: "native".into(),
        rotor_coupling: sim.dynamics().variant().name().into(),
        integrator: sim.integrator().name().into(),
    };
    let mut plant = SensedPlant::new(NativePlant::new(sim, st), runner::sensor_options(&s2));
    let ctl = runner::build_controller(&s2).map_err(|e| IdentifyError::Invalid {
        file: sc.source.clone(),
        key: "controller".into(),
        message: e.to_string(),
    })?;
    let r = runner::run_loop(&s2, &mut plant, &ctl, info, runner::RunOptions::default());
    if let Some(u) = &r.summary.unstable {
        return Err(IdentifyError::Unstable(crate::control::Unstable {
            t: u.t,
            joint: u.joint.clone(),
            what: u.what.clone(),
        }));
    }
    let sim = plant.inner().simulator();
    let e1 = joint_energies(sim, plant.inner().state());
    let e0 = joint_energies(sim, &st0);
    let mut de: Vec<f64> = e1.iter().zip(&e0).map(|(x, y)| x - y).collect();
    if de.len() == 1 {
        // Gravity's share of the potential energy (the springs are already counted).
        let gravity = |s: &crate::dynamics::State| {
            sim.dynamics().potential_energy(&s.x) - spring_energy(sim, s)
        };
        de[0] += gravity(plant.inner().state()) - gravity(&st0);
    }
    Ok((r, de))
}

/// Spring energy ½ Σ k (θ − q)² of a state, J.
fn spring_energy(sim: &crate::dynamics::Simulator, s: &crate::dynamics::State) -> f64 {
    let m = sim.dynamics().model();
    let n = m.n_links();
    (0..n)
        .filter_map(|j| {
            let c = m.joints[j].compliance.as_ref()?;
            let t = n + m.motor_of_joint(j)?;
            let d = s.x[t] - s.x[j];
            Some(0.5 * c.stiffness * d * d)
        })
        .sum()
}

/// Per joint: ½ Σ ẋ_c (M ẋ)_c over its link and motor coordinates + its spring energy, J.
fn joint_energies(sim: &crate::dynamics::Simulator, s: &crate::dynamics::State) -> Vec<f64> {
    let dy = sim.dynamics();
    let m = dy.model();
    let n = m.n_links();
    let mut data = crate::dynamics::Data::new(s.x.len());
    dy.mass_matrix(&mut data, &s.x);
    let p = &data.mass * &s.v;
    (0..n)
        .map(|j| {
            let mut e = 0.5 * s.v[j] * p[j];
            if let Some(mi) = m.motor_of_joint(j) {
                let t = n + mi;
                e += 0.5 * s.v[t] * p[t];
                if let Some(c) = m.joints[j].compliance.as_ref() {
                    let d = s.x[t] - s.x[j];
                    e += 0.5 * c.stiffness * d * d;
                }
            }
            e
        })
        .collect()
}

/// Runs the procedure on every joint with a desired motion and friction.
pub fn work_energy(
    sc: &Scenario,
    spec: &IdentificationSpec,
) -> Result<Vec<WorkEnergyJoint>, IdentifyError> {
    if matches!(sc.spec.controller, ControllerSpec::OpenLoop { .. }) {
        return Err(IdentifyError::Invalid {
            file: sc.source.clone(),
            key: "controller.kind".into(),
            message: "the Work–Energy procedure needs a rigid, composite or swarm controller"
                .into(),
        });
    }
    let joints: Vec<usize> = (0..sc.model.n_links())
        .filter(|&j| {
            sc.spec.trajectory.contains_key(&sc.model.joints[j].name)
                && sc.model_friction(j).is_some()
        })
        .collect();
    let desired = runner::desired_motions(sc);
    let mut a_map = BTreeMap::new();
    for &j in &joints {
        let r = desired[j].as_ref().expect("joints with a trajectory");
        let up = r.sample(r.final_time()).pos >= r.sample(0.0).pos;
        let (bp, bn) = breakaway(sc, spec, j)?;
        let a = if up { bp } else { bn }.unwrap_or(0.0);
        a_map.insert(sc.model.joints[j].name.clone(), a);
    }
    let zero: BTreeMap<String, f64> = BTreeMap::new();
    let (calib, stored) = run_with_energy(sc, &zero, &zero)?;
    let s = &calib.series;
    let mut out = vec![];
    for &j in &joints {
        let name = sc.model.joints[j].name.clone();
        let f = sc.model_friction(j).expect("filtered");
        let vis = |v: f64| {
            if v >= 0.0 {
                f.positive.viscous
            } else {
                f.negative.viscous
            }
        };
        // W_τc: work the motor torque delivered on the calibration run; W_viscous and
        // W_coulomb: what the model says the *desired* motion dissipates. Their difference is
        // the energy the calibration run lacked to complete the desired motion.
        let r = desired[j].as_ref().expect("joints with a trajectory");
        let up = r.sample(r.final_time()).pos >= r.sample(0.0).pos;
        let c_m = vis(if up { 1.0 } else { -1.0 });
        let (mut wt, mut wv, mut wc) = (0.0, 0.0, 0.0);
        let mut pts = vec![];
        for k in 0..s.t.len().saturating_sub(1) {
            let dt = s.t[k + 1] - s.t[k];
            let v = s.v_motor_measured[j][k];
            wt += s.tau_motor[j][k] * v * dt;
            let vd = r.sample(s.t[k]).vel;
            let tc = if vd >= 0.0 {
                f.positive.coulomb
            } else {
                f.negative.coulomb
            };
            wv += vis(vd) * vd * vd * dt;
            wc += tc * vd.abs() * dt;
            pts.push((s.t[k], v.abs(), dt));
        }
        // Energy the calibration run still holds at its end was delivered but not dissipated.
        let e_stored = stored.get(j).copied().unwrap_or(0.0);
        let rhs = -(wt - e_stored) + wv + wc;
        let a = a_map[&name];
        let tau_c = if up {
            f.positive.coulomb
        } else {
            f.negative.coulomb
        };
        let (b, saturated) = if rhs <= 0.0 || a <= 0.0 {
            // Nothing to supply: the shortest possible pulse.
            (f64::NEG_INFINITY, false)
        } else {
            solve_slope_checked(&pts, a, rhs, s.t.last().copied().unwrap_or(1.0))
        };
        out.push(WorkEnergyJoint {
            joint: name,
            a,
            w_tau_c: wt,
            w_viscous: wv,
            w_coulomb: wc,
            w_tau_f: rhs,
            e_stored,
            b,
            c_m,
            tau_coulomb: tau_c,
            saturated,
        });
    }
    Ok(out)
}

/// The slope b < 0 for which the ramp a (1 − t/t_cut), t_cut = −a/b, does the work `target`
/// (J) against the motion `pts` = (t s, velocity along the direction of the desired motion
/// rad/s, dt s): a one-dimensional monotone root, by bisection on t_cut in
/// [1e-6 s, 100 t_end]; a target beyond the longest ramp gives b = −a/(100 t_end).
fn solve_slope(pts: &[(f64, f64, f64)], a: f64, target: f64, t_end: f64) -> f64 {
    solve_slope_checked(pts, a, target, t_end).0
}

/// [`solve_slope`], and whether the target was beyond the longest ramp (b saturated).
fn solve_slope_checked(pts: &[(f64, f64, f64)], a: f64, target: f64, t_end: f64) -> (f64, bool) {
    let work = |tcut: f64| -> f64 {
        pts.iter()
            .filter(|p| p.0 < tcut)
            .map(|&(t, v, dt)| a * (1.0 - t / tcut) * v * dt)
            .sum()
    };
    let (mut lo, mut hi) = (1e-6, 100.0 * t_end.max(1e-3));
    if work(hi) <= target {
        return (-a / hi, true);
    }
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if work(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi / lo < 1.0 + 1e-12 {
            break;
        }
    }
    (-a / (0.5 * (lo + hi)), false)
}

/// Energy accounting of one joint on one run of a Work–Energy compensated controller, J.
#[derive(Debug, Clone, Serialize)]
pub struct RunWorks {
    /// ∫ τ θ̇ dt of all applied motor torque (controller + compensator).
    pub w_motor: f64,
    /// ∫ s (a + b t) θ̇ dt of the compensator's ramp.
    pub w_ramp: f64,
    /// ∫ c_m θ̇² dt on the run (the compensator's viscous model).
    pub w_viscous_run: f64,
    /// ∫ τ_c |θ̇| dt on the run (the compensator's Coulomb model).
    pub w_coulomb_run: f64,
    /// ∫ τ_c |q̇_d| dt along the desired motion.
    pub w_coulomb_desired: f64,
    /// Mechanical energy still stored in the joint at the end of the run minus at its start
    /// (kinetic + spring; [`run_with_energy`]), J: a link ringing on its spring about a stuck
    /// motor holds energy the friction has not dissipated.
    pub e_stored: f64,
    /// Energy the run lacked to dissipate the desired motion's Coulomb work:
    /// W_coulomb(desired) + W_viscous(run) + ΔE_stored − W_motor (positive: stopped short).
    pub missing: f64,
    /// Final link error q_L − q_d at the end of the run, rad.
    pub final_err_rad: f64,
    /// Final motor error θ − q_d at the end of the run (link side), rad: the rest position
    /// the link rings about when the motor has stuck.
    pub final_motor_err_rad: f64,
}

/// One iterate of [`refine`].
#[derive(Debug, Clone, Serialize)]
pub struct RefineIterate {
    /// Slope b per joint used on this run, N·m/s.
    pub b: BTreeMap<String, f64>,
    /// Energy accounting per joint.
    pub works: BTreeMap<String, RunWorks>,
}

/// Result of [`refine`].
#[derive(Debug, Clone, Serialize)]
pub struct Refinement {
    /// Breakaway torques a per joint, N·m (held fixed).
    pub a: BTreeMap<String, f64>,
    /// The refined slopes, N·m/s.
    pub b: BTreeMap<String, f64>,
    /// Every run, in order (the last one used `b`).
    pub iterates: Vec<RefineIterate>,
    /// Whether every joint's missing energy fell below the tolerance on the last run (false
    /// also when b stopped moving without balancing, e.g. at the longest ramp considered,
    /// −a/(100 t_end), when the compensator's friction model dissipates less than the plant).
    pub converged: bool,
}

/// (t s, velocity along the direction of the desired motion rad/s, dt s).
type Sample = (f64, f64, f64);

/// Energy accounting of every Work–Energy joint of `sc` on the run `r` with ramps (a, b).
fn run_works(
    sc: &Scenario,
    r: &runner::RunResult,
    stored: &[f64],
    a: &BTreeMap<String, f64>,
    b: &BTreeMap<String, f64>,
) -> BTreeMap<String, (RunWorks, Vec<Sample>)> {
    let desired = runner::desired_motions(sc);
    let comp = runner::work_energy_compensator(sc, a, b, &BTreeMap::new());
    let s = &r.series;
    let mut out = BTreeMap::new();
    for (j, d) in desired.iter().enumerate() {
        let name = &sc.model.joints[j].name;
        let (Some(f), Some(d)) = (sc.model_friction(j), d.as_ref()) else {
            continue;
        };
        if !a.contains_key(name) {
            continue;
        }
        let c_m = comp.joints[j].2;
        let dir = comp.joints[j].3;
        let coul = |v: f64| {
            if v >= 0.0 {
                f.positive.coulomb
            } else {
                f.negative.coulomb
            }
        };
        let mut w = RunWorks {
            w_motor: 0.0,
            w_ramp: 0.0,
            w_viscous_run: 0.0,
            w_coulomb_run: 0.0,
            w_coulomb_desired: 0.0,
            e_stored: stored.get(j).copied().unwrap_or(0.0),
            missing: 0.0,
            final_err_rad: 0.0,
            final_motor_err_rad: 0.0,
        };
        let mut pts = vec![];
        for k in 0..s.t.len().saturating_sub(1) {
            let dt = s.t[k + 1] - s.t[k];
            let v = s.v_motor_measured[j][k];
            let vd = d.sample(s.t[k]).vel;
            w.w_motor += s.tau_motor[j][k] * v * dt;
            w.w_ramp += comp.feedforward(j, s.t[k]) * v * dt;
            w.w_viscous_run += c_m * v * v * dt;
            w.w_coulomb_run += coul(v) * v.abs() * dt;
            w.w_coulomb_desired += coul(vd) * vd.abs() * dt;
            pts.push((s.t[k], dir * v, dt));
        }
        w.missing = w.w_coulomb_desired + w.w_viscous_run + w.e_stored - w.w_motor;
        let n = s.t.len() - 1;
        w.final_err_rad = s.q_link[j][n] - d.sample(s.t[n]).pos;
        w.final_motor_err_rad = s.q_motor[j][n] - d.sample(s.t[n]).pos;
        out.insert(name.clone(), (w, pts));
    }
    out
}

/// Iterated Work–Energy procedure: repeats the calibration with the compensator in place
/// until the energy balance closes on the compensated run itself.
///
/// Why: the one-shot procedure ([`work_energy`], the thesis' ch.3 §3.2) measures W_τc on a
/// run without the ramp. Once the ramp is added the controller's own feedback does less work
/// (it no longer has to push through the friction deficit), so the one-shot b over-shortens
/// the ramp whenever the controller has position feedback. Here each run k with (a, b_k)
/// is accounted as W_motor = W_viscous + W_coulomb (+ ΔE = 0, rest to rest); with the
/// compensator's c_m θ̇ covering the viscous part on whatever motion happens, the ramp must
/// deliver R = W_coulomb(desired) + W_viscous(run) + ΔE_stored − (W_motor − W_ramp) (ΔE_stored:
/// what the joint still holds at the end, e.g. a link ringing about a stuck motor), and b_{k+1} makes
/// the ramp do the work R against the run's own velocity (the bisection of the one-shot
/// procedure). That first step alone converges slowly under position feedback (the feedback
/// gives back most of what the ramp adds), so later steps treat the missing energy
/// W_coulomb(desired) + W_viscous(run) + ΔE_stored − W_motor as a function of b and find its root: by
/// secant while it keeps its sign, by regula falsi (Illinois) once two iterates bracket it. Stops when every joint's missing energy is below `tol_rel` × W_coulomb(desired),
/// when b stops moving, or after `max_iter` runs.
///
/// Only energies enter the iteration, never the position error: that the refined b also
/// zeroes the final position error (see tests/work_energy.rs) is an independent check of
/// the energy balance.
pub fn refine(
    sc: &Scenario,
    a: &BTreeMap<String, f64>,
    b0: &BTreeMap<String, f64>,
    max_iter: usize,
    tol_rel: f64,
) -> Result<Refinement, IdentifyError> {
    if let Some(k) = a.keys().find(|k| !b0.contains_key(*k)) {
        return Err(IdentifyError::Invalid {
            file: sc.source.clone(),
            key: format!("b.{k}"),
            message: "the refinement needs a starting slope for every joint with a breakaway a"
                .into(),
        });
    }
    let mut b = b0.clone();
    let mut iterates: Vec<RefineIterate> = vec![];
    // Per joint: the last bracket (b, missing) on each side of zero missing energy.
    let mut lo: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    let mut hi: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    let mut side: BTreeMap<String, i8> = BTreeMap::new();
    let mut seen: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let mut converged = false;
    for _ in 0..max_iter.max(1) {
        let (r, stored) = run_with_energy(sc, a, &b)?;
        let t_end = r.series.t.last().copied().unwrap_or(1.0);
        let works = run_works(sc, &r, &stored, a, &b);
        let mut next = b.clone();
        let mut done = true;
        let mut within = true;
        for (name, (w, pts)) in &works {
            let bj = b[name];
            let aj = a[name];
            if w.missing.abs() <= tol_rel * w.w_coulomb_desired.abs().max(1e-12) || aj <= 0.0 {
                continue;
            }
            within = false;
            // Missing energy > 0: the run stopped short, the ramp must last longer (b up).
            if w.missing > 0.0 {
                lo.insert(name.clone(), (bj, w.missing));
            } else {
                hi.insert(name.clone(), (bj, w.missing));
            }
            let b_max = -aj / (100.0 * t_end.max(1e-3));
            let hist = seen.entry(name.clone()).or_default();
            hist.push((bj, w.missing));
            let nb = match (lo.get(name), hi.get(name)) {
                (Some(&(bl, ml)), Some(&(bh, mh))) => {
                    // Bracketed: Illinois (halve the stale end's weight when a side repeats).
                    let s_now: i8 = if w.missing > 0.0 { 1 } else { -1 };
                    let (mut ml, mut mh) = (ml, mh);
                    if side.get(name) == Some(&s_now) {
                        if s_now > 0 {
                            mh *= 0.5;
                            hi.insert(name.clone(), (bh, mh));
                        } else {
                            ml *= 0.5;
                            lo.insert(name.clone(), (bl, ml));
                        }
                    }
                    side.insert(name.clone(), s_now);
                    (bl * mh - bh * ml) / (mh - ml)
                }
                _ if hist.len() >= 2 => {
                    // Secant on the missing energy, kept on the admissible side b < 0.
                    let (b1, m1) = hist[hist.len() - 2];
                    let (b2, m2) = hist[hist.len() - 1];
                    let sec = if (m2 - m1).abs() > 0.0 {
                        b2 - m2 * (b2 - b1) / (m2 - m1)
                    } else {
                        f64::NAN
                    };
                    // Missing energy > 0 asks for a longer ramp (b up), < 0 for a shorter one;
                    // a secant against that (noise, stick-slip) falls back to the energy step.
                    let wanted_up = w.missing > 0.0;
                    if sec.is_finite() && ((sec > bj) == wanted_up) {
                        // Beyond the longest ramp (or b ≥ 0): try the longest ramp.
                        sec.min(b_max)
                    } else {
                        solve_slope(pts, aj, w.w_ramp + w.missing, t_end)
                    }
                }
                _ => {
                    // First step: the ramp work the energy balance asks for, on this run's
                    // velocity.
                    solve_slope(pts, aj, w.w_ramp + w.missing, t_end)
                }
            };
            if (nb - bj).abs() > 1e-9 * (1.0 + bj.abs()) {
                done = false;
            }
            next.insert(name.clone(), nb);
        }
        iterates.push(RefineIterate {
            b: b.clone(),
            works: works.into_iter().map(|(k, (w, _))| (k, w)).collect(),
        });
        if done {
            // Every joint balanced, or b stopped moving (at the longest ramp considered, or a
            // fixed point of a noisy balance): only the former counts as converged.
            converged = within;
            break;
        }
        b = next;
    }
    Ok(Refinement {
        a: a.clone(),
        b: iterates.last().map(|it| it.b.clone()).unwrap_or(b),
        iterates,
        converged,
    })
}

/// Writes the results of `flexarm identify work-energy` into `dir`: `work_energy.json` (the
/// one-shot procedure and, if run, the refinement), `refine.csv` (one row per run and joint)
/// and `work_energy.png` (link error and motor torque per joint for the calibration run, the
/// one-shot b and the refined b; the runs are repeated here).
pub fn write(
    dir: &std::path::Path,
    sc: &Scenario,
    one_shot: &[WorkEnergyJoint],
    refinement: Option<&Refinement>,
) -> Result<Vec<std::path::PathBuf>, IdentifyOutputError> {
    use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
    use crate::scenario::report::{ReportError, write_json};
    let io = |p: &std::path::Path, e: &dyn std::fmt::Display| ReportError::Io {
        path: p.display().to_string(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, &e))?;
    let mut files = vec![];
    #[derive(Serialize)]
    struct Out<'a> {
        one_shot: &'a [WorkEnergyJoint],
        refinement: Option<&'a Refinement>,
    }
    let p = dir.join("work_energy.json");
    write_json(
        &p,
        &Out {
            one_shot,
            refinement,
        },
    )?;
    files.push(p);
    if let Some(rf) = refinement {
        let p = dir.join("refine.csv");
        let mut w = csv::Writer::from_path(&p).map_err(|e| io(&p, &e))?;
        w.write_record([
            "run",
            "joint",
            "b_nm_per_s",
            "missing_energy_j",
            "w_motor_j",
            "w_ramp_j",
            "w_viscous_run_j",
            "w_coulomb_run_j",
            "w_coulomb_desired_j",
            "e_stored_j",
            "final_err_rad",
            "final_motor_err_rad",
        ])
        .map_err(|e| io(&p, &e))?;
        for (k, it) in rf.iterates.iter().enumerate() {
            for (name, x) in &it.works {
                w.write_record([
                    k.to_string(),
                    name.clone(),
                    format!("{:.6e}", it.b[name]),
                    format!("{:.6e}", x.missing),
                    format!("{:.6e}", x.w_motor),
                    format!("{:.6e}", x.w_ramp),
                    format!("{:.6e}", x.w_viscous_run),
                    format!("{:.6e}", x.w_coulomb_run),
                    format!("{:.6e}", x.w_coulomb_desired),
                    format!("{:.6e}", x.e_stored),
                    format!("{:.6e}", x.final_err_rad),
                    format!("{:.6e}", x.final_motor_err_rad),
                ])
                .map_err(|e| io(&p, &e))?;
            }
        }
        w.flush().map_err(|e| io(&p, &e))?;
        files.push(p);
    }
    // The runs behind the numbers.
    let a: BTreeMap<String, f64> = one_shot.iter().map(|r| (r.joint.clone(), r.a)).collect();
    let zero: BTreeMap<String, f64> = BTreeMap::new();
    type PerJoint = BTreeMap<String, f64>;
    let mut cases: Vec<(String, PerJoint, PerJoint)> =
        vec![("calibration (no ramp)".into(), zero.clone(), zero.clone())];
    // A saturated one-shot b says nothing (and its endless ramp would swamp the plot).
    if one_shot.iter().all(|r| r.b.is_finite() && !r.saturated) {
        let b = one_shot.iter().map(|r| (r.joint.clone(), r.b)).collect();
        cases.push(("one-shot b".into(), a.clone(), b));
    }
    if let Some(rf) = refinement {
        cases.push(("refined b".into(), a.clone(), rf.b.clone()));
    }
    let mut runs = vec![];
    for (label, a, b) in &cases {
        runs.push((label.clone(), run_with(sc, a, b)?));
    }
    let errs: Vec<Vec<Vec<f64>>> = runs
        .iter()
        .map(|(_, r)| {
            let s = &r.series;
            (0..s.joints.len())
                .map(|j| {
                    s.q_link[j]
                        .iter()
                        .zip(&s.q_des[j])
                        .map(|(q, d)| 1e3 * (q - d))
                        .collect()
                })
                .collect()
        })
        .collect();
    let mut panels = vec![];
    for r in one_shot {
        let Some(j) = runs[0].1.series.joints.iter().position(|n| *n == r.joint) else {
            continue;
        };
        panels.push(Panel {
            title: format!(
                "{}: link error q_L − q_d",
                crate::scenario::report::joint_title(&r.joint)
            ),
            x_label: "time [s]".into(),
            y_label: "error [mrad]".into(),
            series: runs
                .iter()
                .zip(&errs)
                .map(|((label, run), e)| Series {
                    label: label.clone(),
                    x: &run.series.t,
                    y: &e[j],
                    style: LineStyle::Solid,
                })
                .collect(),
            equal_aspect: false,
        });
        panels.push(Panel {
            title: format!(
                "{}: motor torque",
                crate::scenario::report::joint_title(&r.joint)
            ),
            x_label: "time [s]".into(),
            y_label: "torque [N·m]".into(),
            series: runs
                .iter()
                .map(|(label, run)| Series {
                    label: label.clone(),
                    x: &run.series.t,
                    y: &run.series.tau_motor[j],
                    style: LineStyle::Solid,
                })
                .collect(),
            equal_aspect: false,
        });
    }
    if !panels.is_empty() {
        let p = dir.join("work_energy.png");
        write_png(
            &p,
            &Figure {
                title: format!("Work–Energy compensation on '{}'", sc.spec.name),
                panels,
                columns: 2,
                panel_size: (640, 420),
            },
        )
        .map_err(ReportError::from)?;
        files.push(p);
    }
    Ok(files)
}

/// Errors of [`write()`].
#[derive(Debug, thiserror::Error)]
pub enum IdentifyOutputError {
    /// Writing a file.
    #[error(transparent)]
    Report(#[from] crate::scenario::report::ReportError),
    /// Repeating a run.
    #[error(transparent)]
    Identify(#[from] IdentifyError),
}
