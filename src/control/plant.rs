//! Plants: flexarm's own dynamics behind the [`Plant`] trait ([`NativePlant`], ideal sensors),
//! and [`SensedPlant`], which puts the hardware's imperfections between any plant and its
//! controller (guide, the realistic plant): encoder quantization, velocities from a low-pass filtered
//! difference of encoder positions, and motor torque saturation. Sampled control with
//! zero-order hold comes from the runner calling the controller at the control rate while the
//! plant holds the torque (see [`crate::scenario::runner`]).

use super::{Measurement, Plant, Unstable};
use crate::dynamics::{Simulator, State, StepReport};

/// flexarm's native model as a plant, with ideal sensors.
#[derive(Debug, Clone)]
pub struct NativePlant {
    sim: Simulator,
    state: State,
    tau: Vec<f64>,
    /// The tip point of a flexible arm ([`Measurement::tip`]).
    tip: Option<crate::dynamics::flexible::FlexPoint>,
}

impl NativePlant {
    /// Wraps a simulator and its initial state.
    pub fn new(sim: Simulator, state: State) -> NativePlant {
        let n = sim.dynamics().model().n_links();
        let tip = sim
            .compiled()
            .flexible()
            .map(|c| c.arm_tip(sim.dynamics().model()));
        NativePlant {
            sim,
            state,
            tau: vec![0.0; n],
            tip,
        }
    }

    /// Measures the true tip of a flexible arm at URDF frame `frame` (default: the last
    /// link's beam tip); no effect on a rigid arm.
    pub fn with_tip_frame(mut self, frame: usize) -> NativePlant {
        if let Some(c) = self.sim.compiled().flexible() {
            self.tip = c.frame_point(self.sim.dynamics().model(), frame);
        }
        self
    }
    /// The simulator.
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }
    /// The true state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// Exact measurement from a state (no sensor effects).
    pub fn ideal_measurement(sim: &Simulator, s: &State) -> Measurement {
        let mut out = Measurement::zeros(sim.dynamics().model().n_links());
        Self::ideal_measurement_into(sim, s, &mut out);
        out
    }

    /// [`Self::ideal_measurement`] into a buffer of the right size (no allocation); a
    /// flexible arm's tip is its last beam's tip.
    pub fn ideal_measurement_into(sim: &Simulator, s: &State, out: &mut Measurement) {
        Self::measurement_into(sim, s, None, out);
    }

    fn measurement_into(
        sim: &Simulator,
        s: &State,
        tip: Option<&crate::dynamics::flexible::FlexPoint>,
        out: &mut Measurement,
    ) {
        if let Some(c) = sim.compiled().flexible() {
            let lay = sim.compiled().layout();
            let x = s.x.as_slice();
            let n = lay.n_links;
            out.tip_deflection.resize(n, 0.0);
            out.tip_slope.resize(n, 0.0);
            for i in 0..n {
                let (w, sl) = c.tip_deflection(i, x);
                out.tip_deflection[i] = w;
                out.tip_slope[i] = sl;
            }
            let m0 = lay.n_links + lay.n_motors;
            out.modal.resize(lay.n_modes, 0.0);
            out.modal.copy_from_slice(&x[m0..m0 + lay.n_modes]);
            let p = match tip {
                Some(p) => c.point(x, p, false),
                None => c.point(x, &c.arm_tip(sim.dynamics().model()), false),
            };
            out.tip = Some([p.x, p.y, p.z]);
        }
        let lay = sim.compiled().layout();
        let n = lay.joints.len();
        for v in [
            &mut out.q_link,
            &mut out.q_motor,
            &mut out.v_link,
            &mut out.v_motor,
        ] {
            v.resize(n, 0.0);
        }
        out.t = s.t;
        for (j, a) in lay.joints.iter().enumerate() {
            out.q_link[j] = s.x[a.q];
            out.v_link[j] = s.v[a.q];
            out.q_motor[j] = s.x[a.actuated];
            out.v_motor[j] = s.v[a.actuated];
        }
    }
}

impl Plant for NativePlant {
    fn joint_names(&self) -> Vec<String> {
        self.sim
            .dynamics()
            .model()
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect()
    }
    fn time(&self) -> f64 {
        self.state.t
    }
    fn measure(&mut self) -> Measurement {
        let mut out = Measurement::zeros(self.tau.len());
        self.measure_into(&mut out);
        out
    }
    fn measure_into(&mut self, out: &mut Measurement) {
        Self::measurement_into(&self.sim, &self.state, self.tip.as_ref(), out);
    }
    fn truth(&self) -> Measurement {
        let mut out = Measurement::zeros(self.tau.len());
        self.truth_into(&mut out);
        out
    }
    fn truth_into(&self, out: &mut Measurement) {
        Self::measurement_into(&self.sim, &self.state, self.tip.as_ref(), out);
    }
    fn applied_into(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.tau);
    }
    fn friction_torques_into(&self, out: &mut [f64]) {
        self.sim.joint_friction_torques_into(&self.state, out);
    }
    fn apply(&mut self, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
    }
    fn applied(&self) -> Vec<f64> {
        self.tau.clone()
    }
    fn friction_torques(&self) -> Vec<f64> {
        self.sim.joint_friction_torques(&self.state)
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.sim.dt()).round().max(1.0) as usize;
        for _ in 0..steps {
            if let StepReport::Unstable { t, joint, what } =
                self.sim.step(&mut self.state, &self.tau)
            {
                return Err(Unstable { t, joint, what });
            }
        }
        Ok(())
    }
}

/// Sensor and actuator imperfections; `None` / infinite = ideal.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorOptions {
    /// Encoder resolution on motors and links, rad/count (thesis hardware: 0.0015). Counts are
    /// rounded to the nearest count from the position at start-up (encoders are zeroed there).
    pub encoder_resolution: Option<f64>,
    /// Cut-off of the first-order low-pass filter applied to the difference quotient of the
    /// (quantized) positions, Hz; `None` = the plant's exact velocity.
    pub velocity_filter_hz: Option<f64>,
    /// Motor torque limit per joint, N·m (current limit × K_t); `f64::INFINITY` = none.
    pub torque_limit: Vec<f64>,
    /// Velocities from a tracking observer of the (quantized) positions with this bandwidth,
    /// Hz, instead of the filtered difference ([`TrackingObserver`]); takes precedence over
    /// `velocity_filter_hz`.
    pub velocity_observer_hz: Option<f64>,
}

/// A second-order tracking observer of an angle from its samples (a "PLL" velocity
/// estimator): predict θ̂ ← θ̂ + h ω̂, then correct with the innovation ε = y − θ̂,
/// θ̂ ← θ̂ + l₁ ε, ω̂ ← ω̂ + (l₂ / h) ε. Its error dynamics are those of a double integrator
/// with the gains l₁ = 2 ζ ω_o h, l₂ = ω_o² h² (ζ = 1: critically damped, both poles at
/// ≈ −ω_o for ω_o h ≪ 1), so ω̂ follows the true velocity with bandwidth ω_o = 2π f_o and
/// the encoder's quantization enters ω̂ filtered by a second-order (not first-order) roll-off.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingObserver {
    /// Estimated angle, rad.
    pub theta: f64,
    /// Estimated velocity, rad/s.
    pub omega: f64,
}

impl TrackingObserver {
    /// The largest stable bandwidth, Hz, at sample period `h` s.
    ///
    /// With x = ω_o h (ω_o = 2π f_o), gains l1 = 2x and l2 = x², the error dynamics of
    /// [`TrackingObserver::update`] are e⁺ = A e with
    /// A = [[1 − l1, h (1 − l1)], [−l2/h, 1 − l2]], characteristic polynomial
    /// z² − (2 − l1 − l2) z + (1 − l1). Jury's conditions: 1 − l1 ∈ (−1, 1) (x < 1), l2 > 0,
    /// and 4 − 2 l1 − l2 > 0, i.e. x² + 4x − 4 < 0: x < 2√2 − 2 ≈ 0.828. The bound is
    /// f_o < (2√2 − 2) / (2π h): 131.8 Hz at 1 kHz sampling.
    pub fn max_stable_hz(h: f64) -> f64 {
        (2.0 * std::f64::consts::SQRT_2 - 2.0) / (2.0 * std::f64::consts::PI * h)
    }

    /// One sample y (rad) after h seconds, observer bandwidth `f_o` Hz (ζ = 1).
    pub fn update(&mut self, y: f64, h: f64, f_o: f64) {
        let w = 2.0 * std::f64::consts::PI * f_o;
        let (l1, l2) = (2.0 * w * h, w * w * h * h);
        self.theta += h * self.omega;
        let e = y - self.theta;
        self.theta += l1 * e;
        self.omega += l2 / h * e;
    }
}

impl SensorOptions {
    /// Ideal sensors and unlimited torque for `n` joints.
    pub fn ideal(n: usize) -> SensorOptions {
        SensorOptions {
            encoder_resolution: None,
            velocity_filter_hz: None,
            torque_limit: vec![f64::INFINITY; n],
            velocity_observer_hz: None,
        }
    }
}

/// A plant seen through encoders, a velocity filter and saturating amplifiers.
#[derive(Debug, Clone)]
pub struct SensedPlant<P: Plant> {
    inner: P,
    opts: SensorOptions,
    zero: Option<Measurement>,
    prev: Option<Measurement>,
    truth: Measurement,
    v_link: Vec<f64>,
    v_motor: Vec<f64>,
    obs_link: Vec<TrackingObserver>,
    obs_motor: Vec<TrackingObserver>,
    sat: Vec<f64>,
}

impl<P: Plant> SensedPlant<P> {
    /// Wraps `inner`.
    pub fn new(inner: P, opts: SensorOptions) -> SensedPlant<P> {
        SensedPlant {
            inner,
            opts,
            zero: None,
            prev: None,
            truth: Measurement::default(),
            v_link: vec![],
            v_motor: vec![],
            obs_link: vec![],
            obs_motor: vec![],
            sat: vec![],
        }
    }
    /// The wrapped plant.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    fn quantize(&self, q: f64, q0: f64) -> f64 {
        match self.opts.encoder_resolution {
            Some(r) => q0 + ((q - q0) / r).round() * r,
            None => q,
        }
    }
}

/// Discrete first-order low-pass step: y += α (u − y), α = 1 − exp(−2π f_c Δt).
pub fn low_pass(y: f64, u: f64, fc_hz: f64, dt: f64) -> f64 {
    let a = 1.0 - (-2.0 * std::f64::consts::PI * fc_hz * dt).exp();
    y + a * (u - y)
}

impl<P: Plant> Plant for SensedPlant<P> {
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names()
    }
    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn measure(&mut self) -> Measurement {
        let mut m = Measurement::default();
        self.measure_into(&mut m);
        m
    }
    fn measure_into(&mut self, m: &mut Measurement) {
        let mut truth = std::mem::take(&mut self.truth);
        self.inner.measure_into(&mut truth);
        if self.zero.is_none() {
            self.zero = Some(truth.clone());
        }
        m.copy_from(&truth);
        if let Some(zero) = self.zero.as_ref() {
            for j in 0..m.q_link.len() {
                m.q_link[j] = self.quantize(truth.q_link[j], zero.q_link[j]);
                m.q_motor[j] = self.quantize(truth.q_motor[j], zero.q_motor[j]);
            }
        }
        if let Some(fo) = self.opts.velocity_observer_hz {
            match &mut self.prev {
                Some(p) if m.t > p.t => {
                    let h = m.t - p.t;
                    for j in 0..m.q_link.len() {
                        self.obs_link[j].update(m.q_link[j], h, fo);
                        self.obs_motor[j].update(m.q_motor[j], h, fo);
                    }
                }
                Some(_) => {}
                None => {
                    // Start on the true state (the observer has been running before t0).
                    let init = |q: &[f64], v: &[f64]| {
                        q.iter()
                            .zip(v)
                            .map(|(&theta, &omega)| TrackingObserver { theta, omega })
                            .collect::<Vec<_>>()
                    };
                    self.obs_link = init(&m.q_link, &truth.v_link);
                    self.obs_motor = init(&m.q_motor, &truth.v_motor);
                }
            }
            for j in 0..m.q_link.len() {
                m.v_link[j] = self.obs_link[j].omega;
                m.v_motor[j] = self.obs_motor[j].omega;
            }
            match &mut self.prev {
                Some(p) => p.copy_from(m),
                None => self.prev = Some(m.clone()),
            }
        } else if let Some(fc) = self.opts.velocity_filter_hz {
            match &mut self.prev {
                Some(p) if m.t > p.t => {
                    let dt = m.t - p.t;
                    for j in 0..m.q_link.len() {
                        let dl = (m.q_link[j] - p.q_link[j]) / dt;
                        let dm = (m.q_motor[j] - p.q_motor[j]) / dt;
                        self.v_link[j] = low_pass(self.v_link[j], dl, fc, dt);
                        self.v_motor[j] = low_pass(self.v_motor[j], dm, fc, dt);
                    }
                }
                Some(_) => {}
                None => {
                    // Start from the true velocity (the filter has been running before t0).
                    self.v_link = truth.v_link.clone();
                    self.v_motor = truth.v_motor.clone();
                }
            }
            m.v_link.copy_from_slice(&self.v_link);
            m.v_motor.copy_from_slice(&self.v_motor);
            match &mut self.prev {
                Some(p) => p.copy_from(m),
                None => self.prev = Some(m.clone()),
            }
        }
        self.truth = truth;
    }
    fn truth(&self) -> Measurement {
        self.inner.truth()
    }
    fn truth_into(&self, out: &mut Measurement) {
        self.inner.truth_into(out);
    }
    fn apply(&mut self, tau: &[f64]) {
        self.sat.clear();
        self.sat.extend(
            tau.iter()
                .zip(&self.opts.torque_limit)
                .map(|(t, l)| t.clamp(-l, *l)),
        );
        self.inner.apply(&self.sat);
    }
    fn applied(&self) -> Vec<f64> {
        self.inner.applied()
    }
    fn applied_into(&self, out: &mut [f64]) {
        self.inner.applied_into(out);
    }
    fn friction_torques(&self) -> Vec<f64> {
        self.inner.friction_torques()
    }
    fn friction_torques_into(&self, out: &mut [f64]) {
        self.inner.friction_torques_into(out);
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        self.inner.advance(duration)
    }
}

#[cfg(test)]
mod tests {
    use super::TrackingObserver;

    /// Largest |error| over the last 100 of 2000 samples of a constant signal, started 1 rad
    /// off: the closed-form bound of `max_stable_hz` against the update itself.
    fn late_error(f_o: f64, h: f64) -> f64 {
        let mut o = TrackingObserver {
            theta: 1.0,
            omega: 0.0,
        };
        let mut worst = 0.0_f64;
        for k in 0..2000 {
            o.update(0.0, h, f_o);
            if k >= 1900 {
                worst = worst.max(o.theta.abs());
            }
        }
        worst
    }

    #[test]
    fn observer_stability_bound_is_the_closed_form_one() {
        let h = 1e-3;
        let max = TrackingObserver::max_stable_hz(h);
        assert!((max - 131.848).abs() < 1e-3, "{max}");
        // Just below: the error decays (the slowest pole is near |z| = 1, so only slowly).
        assert!(
            late_error(0.99 * max, h) < 1e-6,
            "{}",
            late_error(0.99 * max, h)
        );
        // Just above: it grows from 1 rad.
        assert!(
            late_error(1.01 * max, h) > 1e3,
            "{}",
            late_error(1.01 * max, h)
        );
        // Scales with the sample period.
        assert!((TrackingObserver::max_stable_hz(1e-4) - 10.0 * max).abs() < 1e-9);
    }
}
