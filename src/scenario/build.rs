//! Build: from a validated [`Scenario`] to the objects a run needs — the plant simulator, its
//! initial state, the sensor options, the controller (with its feed-forward table) — without
//! re-validating anything (the scenario was validated when assembled).

use super::{CompensatorSpec, ControllerSpec, Scenario};
use crate::control::Controller;
use crate::control::compensate::{Compensator, LugrePd, WorkEnergy};
use crate::control::feedforward::FeedForward;
use crate::control::model_based::{
    CompositeController, ControllerError, FastGains, LinkPid, RigidController, SlowModel,
};
use crate::control::open_loop::OpenLoop;
use crate::control::plant::SensorOptions;
use crate::control::swarm::{GainLaw, ProportionalGrowth, SwarmController};
use crate::control::trajectory::{Sample, Trajectory};
use crate::dynamics::Simulator;
use std::collections::BTreeMap;
use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// The native simulator of a scenario's plant (the true arm, `[plant.robot]` applied).
pub fn build_simulator(sc: &Scenario) -> Simulator {
    Simulator::from_compiled(sc.plant_dynamics.clone(), sc.plant.clone())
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
pub fn desired_motions(sc: &Scenario) -> Vec<Option<Trajectory>> {
    sc.desired.clone()
}

/// The control instants of a native run, s: the times the plant's clock shows at each control
/// update (t advanced by Δt per step, `steps` steps per control period), so that tables built
/// on them match the loop's clock exactly.
pub fn control_times(sc: &Scenario) -> Vec<f64> {
    let dt = sc.spec.simulation.dt;
    let hc = control_period(sc);
    let periods = (sc.spec.simulation.duration / hc).round() as usize;
    let steps = (hc / dt).round().max(1.0) as usize;
    let mut out = Vec::with_capacity(periods + 1);
    let mut t = 0.0;
    for _ in 0..=periods {
        out.push(t);
        for _ in 0..steps {
            t += dt;
        }
    }
    out
}

/// Feed-forward tables shared by the rollouts of a batch, keyed by what they depend on (the
/// controller's internal model, the desired motion and the control instants).
#[derive(Debug, Default)]
pub struct FeedForwardCache {
    tables: Mutex<HashMap<String, Arc<FeedForward>>>,
}

impl FeedForwardCache {
    /// An empty cache.
    pub fn new() -> FeedForwardCache {
        FeedForwardCache::default()
    }

    fn get_or_build<E>(
        &self,
        key: String,
        build: impl FnOnce() -> Result<FeedForward, E>,
    ) -> Result<Arc<FeedForward>, E> {
        if let Some(t) = self.tables.lock().ok().and_then(|m| m.get(&key).cloned()) {
            return Ok(t);
        }
        let t = Arc::new(build()?);
        if let Ok(mut m) = self.tables.lock() {
            m.insert(key, t.clone());
        }
        Ok(t)
    }
}

/// The feed-forward table of a model-based controller, when every joint has a desired motion.
/// `Err(Interrupted)` once `cancel` is set while the table is built (nothing is cached then).
fn feedforward(
    sc: &Scenario,
    model: &SlowModel,
    tip_frame: Option<usize>,
    cache: Option<&FeedForwardCache>,
    cancel: Option<&AtomicBool>,
) -> Result<Option<Arc<FeedForward>>, ControllerError> {
    let Some(desired) = sc
        .desired
        .iter()
        .cloned()
        .collect::<Option<Vec<Trajectory>>>()
    else {
        return Ok(None);
    };
    let times = control_times(sc);
    let never = AtomicBool::new(false);
    let cancel = cancel.unwrap_or(&never);
    let build = || {
        FeedForward::build_cancellable(model, tip_frame, &desired, &times, cancel)
            .ok_or(ControllerError::Interrupted)
    };
    Ok(Some(match cache {
        Some(c) => {
            // Everything the table depends on: the nominal model (fixed per cache user: one
            // base scenario), the controller's variant, tip frame, desired motion and clock.
            let key = format!(
                "{}|{:?}|{:?}|{:?}|{}|{}|{:?}|{:?}",
                sc.model.name,
                model.variant(),
                tip_frame,
                sc.spec.trajectory,
                sc.spec.simulation.dt,
                sc.spec.simulation.duration,
                sc.spec.plant.control_rate_hz,
                sc.spec.gravity,
            );
            c.get_or_build(key, build)?
        }
        None => Arc::new(build()?),
    }))
}

/// Builds the scenario's controller; model-based controllers use the URDF's model (the
/// nominal arm, not `[plant.robot]`) and their own rotor-coupling variant.
pub fn build_controller(sc: &Scenario) -> Result<Controller, ControllerError> {
    build_controller_with(sc, None)
}

/// [`build_controller`] taking feed-forward tables from a batch's cache.
pub fn build_controller_with(
    sc: &Scenario,
    cache: Option<&FeedForwardCache>,
) -> Result<Controller, ControllerError> {
    build_controller_cancellable(sc, cache, None)
}

/// [`build_controller_with`] that stops building once `cancel` is set
/// ([`ControllerError::Interrupted`]): the feed-forward table of a long scenario takes
/// seconds.
pub fn build_controller_cancellable(
    sc: &Scenario,
    cache: Option<&FeedForwardCache>,
    cancel: Option<&AtomicBool>,
) -> Result<Controller, ControllerError> {
    let link_gains = |g: &BTreeMap<String, [f64; 3]>| -> Vec<LinkPid> {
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
            gain_units,
            compensator,
        } => {
            let m = SlowModel::new(&sc.model, *model)?;
            let mut c = RigidController::new(m, link_gains(gains), *gain_units);
            c.comp = build_compensator(sc, compensator);
            c.ff = feedforward(sc, &c.model, None, cache, cancel)?;
            Controller::Rigid(c)
        }
        ControllerSpec::Composite {
            model,
            gains,
            gain_units,
            fast,
            fast_kp,
            fast_zeta,
            compensator,
        } => {
            let m = SlowModel::new(&sc.model, *model)?;
            let sample_at = |t: f64| -> Vec<Sample> {
                sc.desired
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
            for (j, jt) in sc.model.joints.iter().enumerate() {
                if let Some(g) = fast.get(&jt.name) {
                    fg[j] = Some(FastGains { kp: g[0], kd: g[1] });
                }
            }
            let dur = sc.spec.simulation.duration;
            let checks: Vec<(f64, Vec<Sample>)> = (0..=20)
                .map(|i| dur * i as f64 / 20.0)
                .map(|t| (t, sample_at(t)))
                .collect();
            let mut c = CompositeController::new(m, link_gains(gains), *gain_units, fg, &checks)?;
            c.comp = build_compensator(sc, compensator);
            c.ff = feedforward(sc, &c.model, None, cache, cancel)?;
            Controller::Composite(c)
        }
        ControllerSpec::Swarm {
            model,
            initial_gains,
            gain_units,
            alpha,
            beta,
            update_period,
            freeze_at,
            compensator,
        } => {
            let m = SlowModel::new(&sc.model, *model)?;
            let tf = super::metrics::desired_end(&sc.desired);
            let law = GainLaw::Proportional(ProportionalGrowth {
                alpha: *alpha,
                beta: *beta,
            });
            let mut c = SwarmController::new(
                m,
                link_gains(initial_gains),
                law,
                *update_period,
                freeze_at.unwrap_or(tf),
                sc.tip_frame,
            );
            c.gain_units = *gain_units;
            c.comp = build_compensator(sc, compensator);
            c.ff = feedforward(sc, &c.model, Some(sc.tip_frame), cache, cancel)?;
            Controller::Swarm(c)
        }
        ControllerSpec::OpenLoop { .. } => Controller::OpenLoop(OpenLoop::new(sc.signals.clone())),
    })
}

fn build_compensator(sc: &Scenario, spec: &CompensatorSpec) -> Option<Compensator> {
    match spec {
        CompensatorSpec::None => None,
        CompensatorSpec::LugrePd {
            velocity,
            gains,
            use_map,
        } => Some(Compensator::LugrePd(LugrePd {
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
        CompensatorSpec::WorkEnergy { a, b, viscous } => Some(Compensator::WorkEnergy(
            work_energy_compensator(sc, a, b, viscous),
        )),
    }
}

/// The Work–Energy compensator of a scenario for given a, b (per joint name).
pub fn work_energy_compensator(
    sc: &Scenario,
    a: &BTreeMap<String, f64>,
    b: &BTreeMap<String, f64>,
    viscous: &BTreeMap<String, f64>,
) -> WorkEnergy {
    WorkEnergy {
        joints: sc
            .model
            .joints
            .iter()
            .enumerate()
            .map(|(j, jt)| {
                let dir = sc.desired[j].as_ref().map_or(1.0, |r| {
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
        velocity_observer_hz: p.velocity_observer_hz,
        torque_limit: sc
            .model
            .joints
            .iter()
            .map(|j| {
                let current = match (
                    p.current_limit_a.get(&j.name),
                    p.torque_constant_nm_per_a.get(&j.name),
                ) {
                    (Some(i), Some(k)) => i * k,
                    _ => f64::INFINITY,
                };
                let effort = match j.limits {
                    Some(l) if p.urdf_effort_limits => l.effort,
                    _ => f64::INFINITY,
                };
                current.min(effort)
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
