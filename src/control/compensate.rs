//! Friction compensators (thesis ch.2 eq.5, ch.3 §3.2, ch.4 eq.21): torques added by a controller to cancel joint friction.

use super::Measurement;

/// A friction compensator (shared parameters; both kinds are stateless).
#[derive(Debug, Clone, PartialEq)]
pub enum Compensator {
    /// LuGre-PD.
    LugrePd(LugrePd),
    /// Work–Energy.
    WorkEnergy(WorkEnergy),
}

impl Compensator {
    /// The torque to add on joint `j` given the measurement and the controller's desired
    /// motor position and velocity (rad, rad/s), N·m.
    pub fn torque(&self, j: usize, m: &Measurement, theta_d: f64, theta_d_dot: f64) -> f64 {
        match self {
            Compensator::LugrePd(c) => c.torque(j, m, theta_d, theta_d_dot),
            Compensator::WorkEnergy(c) => c.torque(j, m),
        }
    }
}

/// Which velocity the LuGre-PD compensator evaluates its steady-state map at.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum MapVelocity {
    /// The desired motor velocity (noise-free; the thesis' choice).
    Desired,
    /// The measured (filtered) motor velocity.
    Measured,
}

/// LuGre-PD friction compensator (thesis ch.4 eq.21):
/// τ_f = τ_f^LG(v) + K_p (θ_d − θ) + K_d (θ̇_d − θ̇) on the motor, with τ_f^LG the
/// steady-state map the controller assumes and θ_d the desired motor motion of the
/// controller (q_d for the rigid controller, q_d + K⁻¹ σ0 on the slow manifold for the
/// composite one). The PD on the motor error is also the collocated damping that makes a
/// link-side PID through an undamped spring stable.
#[derive(Debug, Clone, PartialEq)]
pub struct LugrePd {
    /// Assumed friction per joint (None: no map, PD only).
    pub map: Vec<Option<crate::friction::FrictionSpec>>,
    /// Motor PD gains [K_p N·m/rad, K_d N·m·s/rad] per joint.
    pub gains: Vec<[f64; 2]>,
    /// Where the map is evaluated.
    pub velocity: MapVelocity,
}

impl LugrePd {
    /// τ_f^LG(v) + K_p (θ_d − θ) + K_d (θ̇_d − θ̇) of joint `j`, N·m.
    pub fn torque(&self, j: usize, m: &Measurement, theta_d: f64, theta_d_dot: f64) -> f64 {
        let v = match self.velocity {
            MapVelocity::Desired => theta_d_dot,
            MapVelocity::Measured => m.v_motor[j],
        };
        let map = self.map[j].map_or(0.0, |f| f.steady_state(v));
        let [kp, kd] = self.gains[j];
        map + kp * (theta_d - m.q_motor[j]) + kd * (theta_d_dot - m.v_motor[j])
    }
}

/// Work–Energy friction compensator (thesis ch.3 §3.2):
/// τ_f^WE = s (a + b t) for 0 ≤ t < −a/b (then 0), plus c_m θ̇ (measured motor velocity), with
/// s the direction of the desired motion. `a` is the breakaway torque, `b` (< 0) solves the
/// energy balance of a rest-to-rest motion (see [`crate::identify::work_energy`]).
#[derive(Debug, Clone, PartialEq)]
pub struct WorkEnergy {
    /// Per joint: (a N·m, b N·m/s, c_m N·m·s/rad, direction s = ±1).
    pub joints: Vec<(f64, f64, f64, f64)>,
}

impl WorkEnergy {
    /// The feed-forward part s (a + b t) of joint `j` at time t, N·m.
    pub fn feedforward(&self, j: usize, t: f64) -> f64 {
        let (a, b, _, s) = self.joints[j];
        let active = t >= 0.0 && (b >= 0.0 || t < -a / b);
        if active { s * (a + b * t) } else { 0.0 }
    }
}

impl WorkEnergy {
    /// s (a + b t) + c_m θ̇ of joint `j`, N·m.
    pub fn torque(&self, j: usize, m: &Measurement) -> f64 {
        self.feedforward(j, m.t) + self.joints[j].2 * m.v_motor[j]
    }
}
