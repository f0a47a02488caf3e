//! The Work–Energy friction compensation procedure (SPEC §3.5, thesis ch.3 §3.2).
//!
//! A rest-to-rest motion starts and ends with zero kinetic energy, so over the motion the work
//! of the motor torques equals the energy friction dissipates:
//! W_τc + W_τf − W_viscous − W_coulomb = 0. The compensator τ_fd = a + b t (0 < t < −a/b) must
//! supply what the controller alone does not:
//!
//! 1. `a` = breakaway torque from a slow torque ramp ([`super::breakaway`]);
//! 2. a calibration run of the scenario's controller with only the viscous part c_m θ̇ of the
//!    compensator measures W_τc = ∫ τ θ̇ dt (all applied motor torque); the compensator's
//!    Coulomb + viscous model gives what the desired motion dissipates, W_viscous = ∫ c_m q̇_d² dt
//!    and W_coulomb = ∫ τ_c |q̇_d| dt (in simulation with exact friction, the works along the
//!    run's own motion would balance W_τc identically: the deficit is the energy the run
//!    lacked to complete the desired motion);
//! 3. `b` solves ∫₀^{min(t_end, −a/b)} (a + b t) |θ̇| dt = −W_τc + W_viscous + W_coulomb on the
//!    calibration velocity (a one-dimensional monotone root, found by bisection on the cut-off
//!    time −a/b).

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
    /// Energy the compensator must supply, −W_τc + W_viscous + W_coulomb, J.
    pub w_tau_f: f64,
    /// Slope b, N·m/s.
    pub b: f64,
    /// Viscous coefficient c_m used, N·m·s/rad.
    pub c_m: f64,
    /// Coulomb level τ_c used, N·m.
    pub tau_coulomb: f64,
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
    let mut s2 = sc.clone();
    s2.spec.controller = with_compensator(
        &sc.spec.controller,
        CompensatorSpec::WorkEnergy {
            a: a.clone(),
            b: b.clone(),
            viscous: BTreeMap::new(),
        },
    );
    s2.spec.simulation.record_every = Some(1);
    let sim = runner::build_simulator(&s2);
    let st = runner::initial_state(&s2, &sim);
    let info = runner::BackendInfo {
        backend: "native".into(),
        rotor_coupling: sim.dynamics().variant().name().into(),
        integrator: sim.integrator().name().into(),
    };
    let mut plant = SensedPlant::new(NativePlant::new(sim, st), runner::sensor_options(&s2));
    let mut ctl = runner::build_controller(&s2).map_err(|e| IdentifyError::Invalid {
        file: sc.source.clone(),
        key: "controller".into(),
        message: e.to_string(),
    })?;
    let r = runner::run_loop(
        &s2,
        &mut plant,
        ctl.as_mut(),
        info,
        runner::RunOptions::default(),
    );
    if let Some(u) = &r.summary.unstable {
        return Err(IdentifyError::Unstable(crate::control::Unstable {
            t: u.t,
            joint: u.joint.clone(),
            what: u.what.clone(),
        }));
    }
    Ok(r)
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
    let calib = run_with(sc, &zero, &zero)?;
    let s = &calib.series;
    let mut out = vec![];
    for &j in &joints {
        let name = sc.model.joints[j].name.clone();
        let f = sc.model_friction(j).expect("filtered");
        let c_m = 0.5 * (f.positive.viscous + f.negative.viscous);
        // W_τc: work the motor torque delivered on the calibration run; W_viscous and
        // W_coulomb: what the model says the *desired* motion dissipates. Their difference is
        // the energy the calibration run lacked to complete the desired motion.
        let r = desired[j].as_ref().expect("joints with a trajectory");
        let (mut wt, mut wv, mut wc) = (0.0, 0.0, 0.0);
        let mut pts = vec![];
        for k in 0..s.t.len().saturating_sub(1) {
            let dt = s.t[k + 1] - s.t[k];
            let v = s.v_motor[j][k];
            wt += s.tau_motor[j][k] * v * dt;
            let vd = r.sample(s.t[k]).vel;
            let tc = if vd >= 0.0 {
                f.positive.coulomb
            } else {
                f.negative.coulomb
            };
            wv += c_m * vd * vd * dt;
            wc += tc * vd.abs() * dt;
            pts.push((s.t[k], v.abs(), dt));
        }
        let rhs = -wt + wv + wc;
        let a = a_map[&name];
        let tau_c = 0.5 * (f.positive.coulomb + f.negative.coulomb);
        let work = |tcut: f64| -> f64 {
            pts.iter()
                .filter(|p| p.0 < tcut)
                .map(|&(t, v, dt)| a * (1.0 - t / tcut) * v * dt)
                .sum()
        };
        let b = if rhs <= 0.0 || a <= 0.0 {
            // Nothing to supply: the shortest possible pulse.
            f64::NEG_INFINITY
        } else {
            let t_end = s.t.last().copied().unwrap_or(1.0);
            let (mut lo, mut hi) = (1e-6, 100.0 * t_end);
            for _ in 0..200 {
                let mid = (lo * hi).sqrt();
                if work(mid) < rhs {
                    lo = mid;
                } else {
                    hi = mid;
                }
                if hi / lo < 1.0 + 1e-12 {
                    break;
                }
            }
            -a / (0.5 * (lo + hi))
        };
        out.push(WorkEnergyJoint {
            joint: name,
            a,
            w_tau_c: wt,
            w_viscous: wv,
            w_coulomb: wc,
            w_tau_f: rhs,
            b,
            c_m,
            tau_coulomb: tau_c,
        });
    }
    Ok(out)
}
