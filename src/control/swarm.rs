//! The bio-inspired swarm controller (thesis ch.4 §4).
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
//! negative. Like the rigid controller, the PID gains are in the units
//! [`GainUnits`] says (by default unit-inertia gains scaled by the rigid mass matrix; or
//! torques, the thesis' ch.4 eq.6 as written). Other laws are further variants of [`GainLaw`].

use super::compensate::Compensator;
use super::feedforward::FeedForward;
use super::model_based::{LinkPid, SlowModel, ff_row, rigid_torque, scale_feedback};
use super::pid::GainUnits;
use super::{ControllerState, Histories, Measurement, Sample};
use std::sync::Arc;

/// A gain-regeneration law (shared parameters, dispatched by kind).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum GainLaw {
    /// The default law (module docs).
    Proportional(ProportionalGrowth),
}

impl GainLaw {
    /// Updates `k` = [K_P, K_D, K_I] of a joint given its initial gains, its error |e_i|
    /// (rad), the tip error E (m) and the update step Δ (s).
    pub fn update(&self, k: &mut [f64; 3], k0: &[f64; 3], e_abs: f64, tip_err: f64, dt: f64) {
        match self {
            GainLaw::Proportional(p) => p.update(k, k0, e_abs, tip_err, dt),
        }
    }
}

/// The default law (module docs): relative growth driven by local and global errors.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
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

impl ProportionalGrowth {
    /// K_X ← max(0, K_X + max(0, K_X(0) (α_X |e| + β_X E) Δ)).
    pub fn update(&self, k: &mut [f64; 3], k0: &[f64; 3], e_abs: f64, tip_err: f64, dt: f64) {
        for x in 0..3 {
            let inc = k0[x] * (self.alpha[x] * e_abs + self.beta[x] * tip_err) * dt;
            k[x] = (k[x] + inc.max(0.0)).max(0.0);
        }
    }
}

/// The swarm controller (shared parameters; gains and integrals live in the state).
#[derive(Debug, Clone)]
pub struct SwarmController {
    /// The controller's internal model.
    pub model: SlowModel,
    /// Frame whose origin is the tip (for E).
    pub tip_frame: usize,
    /// Initial gains [K_P, K_D, K_I] per joint.
    pub k0: Vec<[f64; 3]>,
    /// Units of the PID gains (default [`GainUnits::UnitInertia`]).
    pub gain_units: GainUnits,
    /// The gain law.
    pub law: GainLaw,
    /// Gain update period Δ, s.
    pub update_period: f64,
    /// Gains frozen from this time on, s (t_f of the desired motion).
    pub freeze_at: f64,
    /// Friction compensator (motor desired motion θ_d = q_d).
    pub comp: Option<Compensator>,
    /// Feed-forward table along the desired motion, if tabulated.
    pub ff: Option<Arc<FeedForward>>,
}

impl SwarmController {
    /// Builds the controller: initial gains per joint, the law, Δ (s), the freeze time t_f (s)
    /// and the tip frame used for E; the gains are in the default [`GainUnits`] (set
    /// `gain_units` for the other reading).
    pub fn new(
        model: SlowModel,
        initial: Vec<LinkPid>,
        law: GainLaw,
        update_period: f64,
        freeze_at: f64,
        tip_frame: usize,
    ) -> SwarmController {
        SwarmController {
            model,
            tip_frame,
            k0: initial.iter().map(|g| [g.kp, g.kd, g.ki]).collect(),
            gain_units: GainUnits::default(),
            law,
            update_period,
            freeze_at,
            comp: None,
            ff: None,
        }
    }

    /// Adds a friction compensator (motor desired motion θ_d = q_d).
    pub fn with_compensator(mut self, c: Compensator) -> Self {
        self.comp = Some(c);
        self
    }

    /// Empty gain histories with room for every update of a run of `duration` s.
    pub(crate) fn history_template(&self, duration: f64) -> Histories {
        let updates = (duration.min(self.freeze_at) / self.update_period).max(0.0);
        let cap = (updates.min(1e7) as usize) + 2;
        let mut columns = vec![];
        for j in &self.model.model().joints {
            let units = match self.gain_units {
                GainUnits::UnitInertia => ["1/s²", "1/s", "1/s³"],
                GainUnits::Torque => ["N·m/rad", "N·m·s/rad", "N·m/(rad·s)"],
            };
            for (x, unit) in ["kp", "kd", "ki"].into_iter().zip(units) {
                columns.push((format!("{x}.{} [{unit}]", j.name), Vec::with_capacity(cap)));
            }
        }
        columns.push(("tip_error [m]".to_string(), Vec::with_capacity(cap)));
        Histories {
            t: Vec::with_capacity(cap),
            columns,
        }
    }

    /// Torques into `out` (module docs).
    #[allow(clippy::needless_range_loop)] // per-joint loops over several parallel arrays
    pub fn update(
        &self,
        st: &mut ControllerState,
        m: &Measurement,
        des: &[Sample],
        out: &mut [f64],
    ) {
        let n = des.len();
        let dt = st.last_t.map_or(0.0, |t| m.t - t);
        st.last_t = Some(m.t);
        let model = self.model.model();
        let row = ff_row(
            &self.ff,
            &mut st.ff,
            &self.model,
            Some(self.tip_frame),
            st.tick,
            m.t,
            des,
        );
        // A flexible arm's plant measures the true, deflected tip; a rigid one's comes from
        // the link angles.
        let tip = match m.tip {
            Some(p) => nalgebra::Vector3::from(p),
            None => model.frame_position_with(&m.q_link, self.tip_frame, &mut st.poses),
        };
        let tip_err = (tip - nalgebra::Vector3::from(row.tip_des)).norm();
        if m.t < self.freeze_at && m.t - st.last_update >= self.update_period - 1e-12 {
            let step = if st.last_update.is_finite() {
                m.t - st.last_update
            } else {
                0.0
            };
            for j in 0..n {
                let e = des[j].pos - m.q_link[j];
                let k0 = self.k0[j];
                self.law
                    .update(&mut st.gains[j], &k0, e.abs(), tip_err, step);
            }
            st.last_update = m.t;
            if let Some(h) = st.history.as_mut() {
                h.t.push(m.t);
                let mut c = 0;
                for j in 0..n {
                    for x in 0..3 {
                        h.columns[c].1.push(st.gains[j][x]);
                        c += 1;
                    }
                }
                h.columns[c].1.push(tip_err);
            }
        }
        for j in 0..n {
            let e = des[j].pos - m.q_link[j];
            st.integral[j] += e * dt;
            let [kp, kd, ki] = st.gains[j];
            st.u[j] = kp * e + kd * (des[j].vel - m.v_link[j]) + ki * st.integral[j];
        }
        scale_feedback(self.gain_units, row.m_rigid, &st.u, out);
        rigid_torque(&row, self.comp.as_ref(), m, des, out);
    }
}
