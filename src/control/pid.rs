//! Independent-joint PID on the motor coordinates, as used by the identification experiments
//! (a PID holds each motor on its position reference, SPEC §2.2).

use super::{Controller, Measurement, Sample};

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

/// An open-loop torque as a function of time, N·m.
pub type TorqueFn = Box<dyn Fn(f64) -> f64 + Send>;

/// PID on every joint's motor coordinate, tracking the references given as `desired`, with an
/// optional feed-forward torque per joint from a closure of time.
pub struct MotorPid {
    gains: Vec<PidGains>,
    integral: Vec<f64>,
    last_t: Option<f64>,
    /// Joints whose torque is not the PID's but `open_loop(t)` (used by the breakaway ramp).
    open_loop: Vec<Option<TorqueFn>>,
}

impl std::fmt::Debug for MotorPid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MotorPid")
            .field("gains", &self.gains)
            .finish()
    }
}

impl MotorPid {
    /// A PID per joint.
    pub fn new(gains: Vec<PidGains>) -> MotorPid {
        let n = gains.len();
        MotorPid {
            gains,
            integral: vec![0.0; n],
            last_t: None,
            open_loop: (0..n).map(|_| None).collect(),
        }
    }
    /// Drives joint `j` open loop with τ_j = f(t) instead of the PID.
    pub fn set_open_loop(&mut self, j: usize, f: TorqueFn) {
        self.open_loop[j] = Some(f);
    }
}

impl Controller for MotorPid {
    fn name(&self) -> &str {
        "motor_pid"
    }
    fn update(&mut self, m: &Measurement, desired: &[Sample]) -> Vec<f64> {
        let dt = self.last_t.map_or(0.0, |t| m.t - t);
        self.last_t = Some(m.t);
        (0..self.gains.len())
            .map(|j| {
                if let Some(f) = &self.open_loop[j] {
                    return f(m.t);
                }
                let g = self.gains[j];
                let e = desired[j].pos - m.q_motor[j];
                let ed = desired[j].vel - m.v_motor[j];
                self.integral[j] += e * dt;
                g.kp * e + g.ki * self.integral[j] + g.kd * ed
            })
            .collect()
    }
}
