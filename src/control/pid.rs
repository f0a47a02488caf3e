//! Independent-joint PID on the motor coordinates, as used by the identification experiments
//! (a PID holds each motor on its position reference, thesis ch.2 eq.1–5).

use super::{Measurement, Sample};

/// PID gains of one joint: τ = K_P e + K_I ∫e dt + K_D ė with e = θ_ref − θ (rad).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PidGains {
    /// Proportional gain, N·m/rad.
    pub kp: f64,
    /// Integral gain, N·m/(rad·s).
    pub ki: f64,
    /// Derivative gain, N·m·s/rad.
    pub kd: f64,
}

impl PidGains {
    /// Critically damped PD at bandwidth ω = 2π f (K_P = J ω², K_D = 2 J ω) plus a slow
    /// integral K_I = K_P ω / 10, for a motor of link-side inertia J (kg·m²): the closed loop
    /// J s³ + K_D s² + K_P s + K_I is stable (Routh: K_D K_P > J K_I ⇔ 2 > 1/10).
    pub fn for_inertia(j: f64, bandwidth_hz: f64) -> PidGains {
        let w = 2.0 * std::f64::consts::PI * bandwidth_hz;
        PidGains {
            kp: j * w * w,
            kd: 2.0 * j * w,
            ki: j * w * w * w / 10.0,
        }
    }
}

/// PID on every joint's motor coordinate, tracking the references given as `desired`; a joint
/// may instead be driven open loop by a torque ramp τ = rate · t (the breakaway experiment).
#[derive(Debug, Clone, PartialEq)]
pub struct MotorPid {
    /// Gains per joint.
    pub gains: Vec<PidGains>,
    /// Per joint: `Some(rate)` (N·m/s) drives it with τ = rate · t instead of the PID.
    pub ramp: Vec<Option<f64>>,
}

impl MotorPid {
    /// A PID per joint.
    pub fn new(gains: Vec<PidGains>) -> MotorPid {
        let n = gains.len();
        MotorPid {
            gains,
            ramp: vec![None; n],
        }
    }
    /// Drives joint `j` open loop with τ_j = rate · t (N·m/s) instead of the PID.
    pub fn set_ramp(&mut self, j: usize, rate: f64) {
        self.ramp[j] = Some(rate);
    }

    /// Torques into `out`: K_P e + K_I ∫e dt + K_D ė per joint, or the ramp.
    pub fn update(
        &self,
        st: &mut super::ControllerState,
        m: &Measurement,
        desired: &[Sample],
        out: &mut [f64],
    ) {
        let dt = st.last_t.map_or(0.0, |t| m.t - t);
        st.last_t = Some(m.t);
        for j in 0..self.gains.len() {
            if let Some(rate) = self.ramp[j] {
                out[j] = rate * m.t;
                continue;
            }
            let g = self.gains[j];
            let e = desired[j].pos - m.q_motor[j];
            let ed = desired[j].vel - m.v_motor[j];
            st.integral[j] += e * dt;
            out[j] = g.kp * e + g.ki * st.integral[j] + g.kd * ed;
        }
    }
}

/// Units of the link-PID gains [K_P, K_D, K_I] of the rigid, composite and swarm controllers
/// (thesis ch.4 eq.5–8). The thesis writes the PID torque unscaled, τ = τ_c0 + K_P e + K_D ė +
/// K_I ∫e, so that on the rigid model the link error obeys its eq.7,
/// (D + J) ë + K_D ė + K_P e + K_I ∫e = 0, and picks the gains from its eq.8 (the derivative,
/// divided through "since the inertia matrix cannot be zero") read for unit inertia,
/// e⃛ + K_D ë + K_P ė + K_I e = 0 — which holds as written only for the PID scaled by the rigid
/// mass matrix.
///
/// Which reading the experiments used decides stability: the linearized closed loop
/// ([`crate::control::stability`]) of the TRLFJ with the thesis' gains (shoulder
/// [300, 40, 1], elbow [60, 5, 1]), its LuGre-PD motor PD and the friction's viscous part is
/// *unstable* with the gains as torques (a ≈ 4.6 Hz mode growing at +1.69 1/s for the rigid
/// and swarm laws, +1.50 1/s for the composite) and stable with unit-inertia gains (slowest
/// pole −3.5·10⁻⁴ 1/s, the integral). The thesis ran these gains stably, so the default is
/// [`GainUnits::UnitInertia`] (tests/gain_units.rs; README, Controllers).
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum GainUnits {
    /// Torque gains (the thesis' eq.6–7): the PID torque is added as it is; K_P in N·m/rad,
    /// K_D in N·m·s/rad, K_I in N·m/(rad·s).
    Torque,
    /// Unit-inertia gains: the PID output is multiplied by M_rigid(q_d), the rigid model's
    /// mass matrix at the desired configuration, so the rigid error equation is
    /// e⃛ + K_D ë + K_P ė + K_I e = 0 (K_P in 1/s², K_D in 1/s, K_I in 1/s³). The default.
    #[default]
    UnitInertia,
}

impl GainUnits {
    /// The scenario-file spelling ("torque" | "unit_inertia").
    pub fn as_str(self) -> &'static str {
        match self {
            GainUnits::Torque => "torque",
            GainUnits::UnitInertia => "unit_inertia",
        }
    }
}
