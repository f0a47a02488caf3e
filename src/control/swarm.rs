//! The bio-inspired swarm controller (SPEC §3.4, thesis ch.4 §4).
//!
//! Each link is a particle and the end effector the swarm centre. The torque is
//! τ = τ_id + τ_sw + τ_f: the rigid inverse dynamics along the desired motion, a variable-gain
//! PID per joint, and a friction compensator. The PID gains are regenerated every update step
//! Δ from their remembered values, the joint's own error e_i = q_d,i − q_i and the global tip
//! error E = ‖p_tip − p_tip,d‖, and frozen from t_f on (otherwise a constant final error makes
//! them grow without bound). The thesis' exact update terms are unreadable; the default law
//! ([`ProportionalGrowth`]) is
//!
//! ```text
//! K_X(t + Δ) = K_X(t) + K_X(0) (α_X |e_i| + β_X E) Δ,      X ∈ {P, D, I}
//! ```
//!
//! i.e. each gain grows, relative to its initial value, at a rate proportional to the local
//! and global errors (α in 1/(rad·s), β in 1/(m·s)). Gains never decrease and never become
//! negative. Like the rigid controller, the PID is normalized by the rigid mass matrix so the
//! initial gains (shoulder [300, 40, 1], elbow [60, 5, 1] as [K_P, K_D, K_I]) make the rigid
//! error equation e⃛ + K_D ë + K_P ė + K_I e = 0 stable. Any other law can be plugged in through
//! [`GainLaw`].

use super::compensate::Compensator;
use super::model_based::{LinkPid, SlowModel, rigid_torque};
use super::{Controller, Histories, Measurement, Sample};
use nalgebra::DVector;

/// A gain-regeneration law.
pub trait GainLaw: std::fmt::Debug + Send {
    /// Updates `k` = [K_P, K_D, K_I] of a joint given its initial gains, its error |e_i|
    /// (rad), the tip error E (m) and the update step Δ (s).
    fn update(&self, k: &mut [f64; 3], k0: &[f64; 3], e_abs: f64, tip_err: f64, dt: f64);
}

/// The default law (module docs): relative growth driven by local and global errors.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProportionalGrowth {
    /// α for [P, D, I], 1/(rad·s).
    pub alpha: [f64; 3],
    /// β for [P, D, I], 1/(m·s).
    pub beta: [f64; 3],
}

impl Default for ProportionalGrowth {
    /// α = 20 /(rad·s) and β = 20 /(m·s) for every gain: over a 4 s motion with errors of a
    /// few mrad and mm the gains grow by tens of percent, inside the stability range of the
    /// thesis cases (checked by the tests and `flexarm reproduce`).
    fn default() -> Self {
        ProportionalGrowth {
            alpha: [20.0; 3],
            beta: [20.0; 3],
        }
    }
}

impl GainLaw for ProportionalGrowth {
    fn update(&self, k: &mut [f64; 3], k0: &[f64; 3], e_abs: f64, tip_err: f64, dt: f64) {
        for x in 0..3 {
            let inc = k0[x] * (self.alpha[x] * e_abs + self.beta[x] * tip_err) * dt;
            k[x] = (k[x] + inc.max(0.0)).max(0.0);
        }
    }
}

/// The swarm controller.
#[derive(Debug)]
pub struct SwarmController {
    model: SlowModel,
    tip_frame: usize,
    k0: Vec<[f64; 3]>,
    k: Vec<[f64; 3]>,
    law: Box<dyn GainLaw>,
    /// Gain update period Δ, s.
    update_period: f64,
    /// Gains frozen from this time on, s (t_f of the desired motion).
    freeze_at: f64,
    integral: Vec<f64>,
    last_t: Option<f64>,
    last_update: f64,
    comp: Option<Box<dyn Compensator>>,
    hist: Histories,
}

impl SwarmController {
    /// Builds the controller: initial gains per joint, the law, Δ (s), the freeze time t_f (s)
    /// and the tip frame used for E.
    pub fn new(
        model: SlowModel,
        initial: Vec<LinkPid>,
        law: Box<dyn GainLaw>,
        update_period: f64,
        freeze_at: f64,
        tip_frame: usize,
    ) -> SwarmController {
        let k0: Vec<[f64; 3]> = initial.iter().map(|g| [g.kp, g.kd, g.ki]).collect();
        let n = k0.len();
        let names = model
            .model()
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect::<Vec<_>>();
        let mut columns = vec![];
        for name in &names {
            for (x, unit) in [("kp", "1/s²"), ("kd", "1/s"), ("ki", "1/s³")] {
                columns.push((format!("{x}.{name} [{unit}]"), vec![]));
            }
        }
        columns.push(("tip_error [m]".to_string(), vec![]));
        SwarmController {
            model,
            tip_frame,
            k: k0.clone(),
            k0,
            law,
            update_period,
            freeze_at,
            integral: vec![0.0; n],
            last_t: None,
            last_update: f64::NEG_INFINITY,
            comp: None,
            hist: Histories { t: vec![], columns },
        }
    }

    /// Adds a friction compensator (motor desired motion θ_d = q_d).
    pub fn with_compensator(mut self, c: Box<dyn Compensator>) -> Self {
        self.comp = Some(c);
        self
    }

    /// Current gains [K_P, K_D, K_I] per joint.
    pub fn gains(&self) -> &[[f64; 3]] {
        &self.k
    }
}

impl Controller for SwarmController {
    fn name(&self) -> &str {
        "swarm"
    }
    fn update(&mut self, m: &Measurement, des: &[Sample]) -> Vec<f64> {
        let n = des.len();
        let dt = self.last_t.map_or(0.0, |t| m.t - t);
        self.last_t = Some(m.t);
        let model = self.model.model();
        let qd: Vec<f64> = des.iter().map(|s| s.pos).collect();
        let tip_err = (model.frame_position(&m.q_link, self.tip_frame)
            - model.frame_position(&qd, self.tip_frame))
        .norm();
        let e: Vec<f64> = (0..n).map(|j| des[j].pos - m.q_link[j]).collect();
        if m.t < self.freeze_at && m.t - self.last_update >= self.update_period - 1e-12 {
            let step = if self.last_update.is_finite() {
                m.t - self.last_update
            } else {
                0.0
            };
            for (j, ej) in e.iter().enumerate() {
                let k0 = self.k0[j];
                self.law
                    .update(&mut self.k[j], &k0, ej.abs(), tip_err, step);
            }
            self.last_update = m.t;
            self.hist.t.push(m.t);
            let mut c = 0;
            for j in 0..n {
                for x in 0..3 {
                    self.hist.columns[c].1.push(self.k[j][x]);
                    c += 1;
                }
            }
            self.hist.columns[c].1.push(tip_err);
        }
        let u: Vec<f64> = (0..n)
            .map(|j| {
                self.integral[j] += e[j] * dt;
                let [kp, kd, ki] = self.k[j];
                kp * e[j] + kd * (des[j].vel - m.v_link[j]) + ki * self.integral[j]
            })
            .collect();
        let fb = self.model.rigid_inertia(&qd) * DVector::from_vec(u);
        let p = self.model.evaluate(des);
        let fb: Vec<f64> = fb.iter().copied().collect();
        rigid_torque(&p, &fb, self.comp.as_deref_mut(), m, des)
    }
    fn histories(&self) -> Option<Histories> {
        Some(self.hist.clone())
    }
}
