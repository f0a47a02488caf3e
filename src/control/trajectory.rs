//! Desired reference motions for one joint.
//!
//! Every reference maps a time `t` (s) to a [`Sample`]: the desired joint
//! coordinate `q_d(t)` (rad for a revolute joint, m for a prismatic one) and
//! its first four time derivatives. All quantities are SI and `f64`.
//!
//! Conventions shared by all references:
//!
//! * Piecewise definitions use half-open pieces `[t_a, t_b)`, so at a break
//!   point the sample belongs to the piece that starts there (right-continuous
//!   derivatives). The one exception is [`Polynomial`], whose motion interval
//!   `[t0, t0 + tf]` is closed so that the end conditions can be sampled.
//! * Sampling never panics. A NaN time yields a sample that may contain NaN.
//! * Constructors validate their parameters and return a [`TrajectoryError`]
//!   naming the offending parameter and its value.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest number of cycles accepted by [`TriangleWave::new`]; keeps
/// [`TriangleWave::constant_velocity_segments`] allocation bounded.
pub const MAX_CYCLES: u32 = 1_000_000;

/// Error returned when a reference is built from invalid parameters.
///
/// Every message names the parameter (as spelled in [`ReferenceSpec`]) and
/// the rejected value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// A scalar parameter is NaN or infinite.
    #[error("parameter `{name}` must be finite, got {value}")]
    NonFinite {
        /// Parameter name.
        name: &'static str,
        /// Rejected value.
        value: f64,
    },
    /// An element of a list parameter is NaN or infinite.
    #[error("parameter `{name}[{index}]` must be finite, got {value}")]
    NonFiniteElement {
        /// Parameter name.
        name: &'static str,
        /// Index of the rejected element.
        index: usize,
        /// Rejected value.
        value: f64,
    },
    /// A parameter that must be strictly positive is not.
    #[error("parameter `{name}` must be > 0, got {value}")]
    NotPositive {
        /// Parameter name.
        name: &'static str,
        /// Rejected value.
        value: f64,
    },
    /// The polynomial order is not one of 3, 5, 7, 9.
    #[error("parameter `order` must be 3, 5, 7 or 9, got {value}")]
    InvalidOrder {
        /// Rejected order.
        value: u32,
    },
    /// The number of triangle-wave cycles is outside `1..=MAX_CYCLES`.
    #[error("parameter `cycles` must be in 1..={max}, got {value}")]
    InvalidCycles {
        /// Rejected number of cycles.
        value: u32,
        /// Largest accepted value ([`MAX_CYCLES`]).
        max: u32,
    },
    /// `amplitude` and `speed` give a period `4·amplitude/speed` that is not
    /// a finite positive number of seconds.
    #[error(
        "parameters `amplitude` = {amplitude} and `speed` = {speed} give a period \
         4*amplitude/speed = {period} s, which must be finite and > 0"
    )]
    InvalidPeriod {
        /// Amplitude (rad or m).
        amplitude: f64,
        /// Speed (rad/s or m/s).
        speed: f64,
        /// Resulting period (s).
        period: f64,
    },
    /// The total duration of a reference is not a finite number of seconds.
    #[error("parameter `{name}` = {value} makes the end time {end} s non-finite")]
    NonFiniteEnd {
        /// Parameter name.
        name: &'static str,
        /// Rejected value.
        value: f64,
        /// Resulting end time (s).
        end: f64,
    },
    /// `end_time` is not after `start_time`.
    #[error("parameter `end_time` must be > `start_time` = {start_time}, got {value}")]
    EndNotAfterStart {
        /// Rejected end time (s).
        value: f64,
        /// Start time (s).
        start_time: f64,
    },
    /// A table has fewer than two points.
    #[error("parameter `times` must have at least 2 points, got {len}")]
    TooFewPoints {
        /// Number of points given.
        len: usize,
    },
    /// `times` and `values` differ in length.
    #[error(
        "parameters `times` (length {times}) and `values` (length {values}) must have equal lengths"
    )]
    LengthMismatch {
        /// Length of `times`.
        times: usize,
        /// Length of `values`.
        values: usize,
    },
    /// `times` is not strictly increasing.
    #[error(
        "parameter `times` must be strictly increasing, got times[{index}] = {value} \
         after times[{prev_index}] = {prev}",
        prev_index = .index - 1
    )]
    NotIncreasing {
        /// Index of the first offending element (≥ 1).
        index: usize,
        /// `times[index]` (s).
        value: f64,
        /// `times[index - 1]` (s).
        prev: f64,
    },
}

fn finite(name: &'static str, value: f64) -> Result<f64, TrajectoryError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(TrajectoryError::NonFinite { name, value })
    }
}

fn positive(name: &'static str, value: f64) -> Result<f64, TrajectoryError> {
    finite(name, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(TrajectoryError::NotPositive { name, value })
    }
}

fn finite_end(name: &'static str, value: f64, end: f64) -> Result<f64, TrajectoryError> {
    if end.is_finite() {
        Ok(end)
    } else {
        Err(TrajectoryError::NonFiniteEnd { name, value, end })
    }
}

/// Desired joint coordinate and its first four time derivatives at one time.
///
/// Units for a revolute joint (prismatic: replace rad by m): `pos` rad,
/// `vel` rad/s, `acc` rad/s², `jerk` rad/s³, `snap` rad/s⁴.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Sample {
    /// Position `q_d` (rad or m).
    pub pos: f64,
    /// Velocity `dq_d/dt` (rad/s or m/s).
    pub vel: f64,
    /// Acceleration `d²q_d/dt²` (rad/s² or m/s²).
    pub acc: f64,
    /// Jerk `d³q_d/dt³` (rad/s³ or m/s³).
    pub jerk: f64,
    /// Snap `d⁴q_d/dt⁴` (rad/s⁴ or m/s⁴).
    pub snap: f64,
}

impl Sample {
    /// Sample at rest at `pos` (rad or m): all derivatives are 0.
    pub fn rest(pos: f64) -> Self {
        Self {
            pos,
            ..Self::default()
        }
    }

    /// Sample moving at constant velocity: position `pos` (rad or m),
    /// velocity `vel` (rad/s or m/s), higher derivatives 0.
    pub fn cruise(pos: f64, vel: f64) -> Self {
        Self {
            pos,
            vel,
            ..Self::default()
        }
    }
}

/// A desired motion `t ↦ q_d(t)` of one joint.
pub trait Reference: Send + Sync + std::fmt::Debug {
    /// Desired position and derivatives at time `t` (s). Never panics.
    fn sample(&self, t: f64) -> Sample;

    /// Time (s) after which the reference is constant, i.e. the end of its
    /// defined motion. For references with no end (a constant, an unbounded
    /// ramp) it is the last time at which something changes; each
    /// implementation documents its choice.
    fn final_time(&self) -> f64;
}

/// Order of a rest-to-rest polynomial `p(s)`, `s ∈ [0, 1]`, with
/// `p(0) = 0`, `p(1) = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PolyOrder {
    /// `p(s) = −2s³ + 3s²`; velocity vanishes at both ends.
    Third,
    /// `p(s) = 6s⁵ − 15s⁴ + 10s³`; derivatives 1–2 vanish at both ends.
    Fifth,
    /// `p(s) = −20s⁷ + 70s⁶ − 84s⁵ + 35s⁴`; derivatives 1–3 vanish at both ends.
    Seventh,
    /// `p(s) = 70s⁹ − 315s⁸ + 540s⁷ − 420s⁶ + 126s⁵`; derivatives 1–4 vanish
    /// at both ends.
    Ninth,
}

impl PolyOrder {
    /// Polynomial degree: 3, 5, 7 or 9.
    pub fn degree(self) -> u32 {
        match self {
            Self::Third => 3,
            Self::Fifth => 5,
            Self::Seventh => 7,
            Self::Ninth => 9,
        }
    }

    /// Number of time derivatives (starting at the first) that vanish at
    /// both ends: `(degree − 1) / 2`, i.e. 1, 2, 3 or 4.
    pub fn vanishing_derivatives(self) -> u32 {
        (self.degree() - 1) / 2
    }

    /// Order from its degree (3, 5, 7 or 9).
    pub fn from_degree(degree: u32) -> Result<Self, TrajectoryError> {
        match degree {
            3 => Ok(Self::Third),
            5 => Ok(Self::Fifth),
            7 => Ok(Self::Seventh),
            9 => Ok(Self::Ninth),
            value => Err(TrajectoryError::InvalidOrder { value }),
        }
    }

    /// Peak of `dp/ds`, reached at `s = 1/2`: 3/2, 15/8, 35/16, 630/256.
    pub fn peak_slope(self) -> f64 {
        match self {
            Self::Third => 1.5,
            Self::Fifth => 15.0 / 8.0,
            Self::Seventh => 35.0 / 16.0,
            Self::Ninth => 630.0 / 256.0,
        }
    }

    /// `k`-th derivative `dᵏp/dsᵏ` (dimensionless) at `s`.
    ///
    /// Uses the factored form `p'(s) = C·sᵐ(1 − s)ᵐ`, `m = (degree − 1)/2`,
    /// `C = 6, 30, 140, 630`, differentiated by Leibniz' rule, and
    /// `p(s) = 1 − p(1 − s)` for `s > 1/2`, so that values near both ends are
    /// accurate to rounding (no cancellation of large coefficients).
    pub fn eval(self, s: f64, k: u32) -> f64 {
        self.eval_split(s, 1.0 - s, k)
    }

    /// [`Self::eval`] with `r = 1 − s` supplied separately, so a caller that
    /// knows the distance to the end exactly (e.g. `r = 0` at `t = t0 + tf`)
    /// gets exact end values.
    fn eval_split(self, s: f64, r: f64, k: u32) -> f64 {
        let m = self.vanishing_derivatives();
        if k == 0 {
            return if s <= 0.5 {
                self.eval_position(s)
            } else {
                1.0 - self.eval_position(r)
            };
        }
        let c = self.peak_slope() * 4f64.powi(m as i32);
        let j = k - 1;
        let mut sum = 0.0;
        for i in 0..=j {
            let l = j - i;
            if i > m || l > m {
                continue;
            }
            let a = falling(m, i) * s.powi((m - i) as i32);
            let sign = if l.is_multiple_of(2) { 1.0 } else { -1.0 };
            let b = sign * falling(m, l) * r.powi((m - l) as i32);
            sum += binomial(j, i) * a * b;
        }
        c * sum
    }

    /// `p(s)` from the expanded coefficients (accurate for `s ≤ 1/2`).
    fn eval_position(self, s: f64) -> f64 {
        let s2 = s * s;
        match self {
            Self::Third => s2 * (3.0 - 2.0 * s),
            Self::Fifth => s2 * s * (10.0 + s * (-15.0 + 6.0 * s)),
            Self::Seventh => s2 * s2 * (35.0 + s * (-84.0 + s * (70.0 - 20.0 * s))),
            Self::Ninth => {
                s2 * s2 * s * (126.0 + s * (-420.0 + s * (540.0 + s * (-315.0 + 70.0 * s))))
            }
        }
    }
}

/// Falling factorial `n·(n−1)···(n−k+1)` (1 for `k = 0`, 0 for `k > n`).
fn falling(n: u32, k: u32) -> f64 {
    if k > n {
        return 0.0;
    }
    ((n - k + 1)..=n).map(f64::from).product()
}

/// Binomial coefficient `C(n, k)`.
fn binomial(n: u32, k: u32) -> f64 {
    falling(n, k) / falling(k, k)
}

impl TryFrom<u32> for PolyOrder {
    type Error = TrajectoryError;

    fn try_from(degree: u32) -> Result<Self, Self::Error> {
        Self::from_degree(degree)
    }
}

/// Rest-to-rest polynomial from `start` = q0 to `target` = qf (rad or m),
/// starting at `start_time` = t0 (s) and lasting `duration` = tf (s).
///
/// With `s = (t − t0)/tf` and `Δq = qf − q0`:
/// `q_d = q0 + p(s)·Δq`, `dᵏq_d/dtᵏ = Δq · p⁽ᵏ⁾(s) / tfᵏ` for `t ∈ [t0, t0+tf]`;
/// `q_d = q0` for `t < t0` and `q_d = qf` for `t > t0 + tf`, with all
/// derivatives 0 there. `p` is given by [`PolyOrder`].
#[derive(Debug, Clone, PartialEq)]
pub struct Polynomial {
    order: PolyOrder,
    start: f64,
    target: f64,
    start_time: f64,
    duration: f64,
}

impl Polynomial {
    /// Builds the polynomial; `start`, `target` (rad or m) and `start_time`
    /// (s) must be finite, `duration` (s) finite and > 0, and
    /// `start_time + duration` finite.
    pub fn new(
        order: PolyOrder,
        start: f64,
        target: f64,
        start_time: f64,
        duration: f64,
    ) -> Result<Self, TrajectoryError> {
        finite("start", start)?;
        finite("target", target)?;
        finite("start_time", start_time)?;
        positive("duration", duration)?;
        finite_end("duration", duration, start_time + duration)?;
        finite_end("target", target, target - start)?;
        Ok(Self {
            order,
            start,
            target,
            start_time,
            duration,
        })
    }

    /// Polynomial order.
    pub fn order(&self) -> PolyOrder {
        self.order
    }

    /// Initial position q0 (rad or m).
    pub fn start(&self) -> f64 {
        self.start
    }

    /// Final position qf (rad or m).
    pub fn target(&self) -> f64 {
        self.target
    }

    /// Start time t0 (s).
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    /// Duration tf (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Velocity at the midpoint `s = 1/2` (rad/s or m/s), which is the
    /// extreme velocity of all four orders: `p'(1/2)·Δq/tf`, with
    /// `p'(1/2)` = 3/2, 15/8, 35/16, 630/256 for orders 3, 5, 7, 9. Signed
    /// like `Δq = qf − q0`.
    pub fn peak_velocity(&self) -> f64 {
        self.order.peak_slope() * (self.target - self.start) / self.duration
    }
}

impl Reference for Polynomial {
    fn sample(&self, t: f64) -> Sample {
        let end = self.start_time + self.duration;
        if t < self.start_time {
            return Sample::rest(self.start);
        }
        if t > end {
            return Sample::rest(self.target);
        }
        // s measured from the start, r = 1 − s measured from the end, so
        // both t = t0 and t = t0 + tf map exactly onto the polynomial's ends.
        let s = ((t - self.start_time) / self.duration).clamp(0.0, 1.0);
        let r = ((end - t) / self.duration).clamp(0.0, 1.0);
        let dq = self.target - self.start;
        let inv = 1.0 / self.duration;
        let o = self.order;
        let pos = if s <= 0.5 {
            self.start + dq * o.eval_split(s, r, 0)
        } else {
            self.target - dq * o.eval_position(r)
        };
        Sample {
            pos,
            vel: dq * o.eval_split(s, r, 1) * inv,
            acc: dq * o.eval_split(s, r, 2) * inv * inv,
            jerk: dq * o.eval_split(s, r, 3) * inv * inv * inv,
            snap: dq * o.eval_split(s, r, 4) * inv * inv * inv * inv,
        }
    }

    /// `t0 + tf` (s).
    fn final_time(&self) -> f64 {
        self.start_time + self.duration
    }
}

/// Constant reference `q_d(t) = value` (rad or m); all derivatives 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    value: f64,
}

impl Constant {
    /// Builds the constant; `value` (rad or m) must be finite.
    pub fn new(value: f64) -> Result<Self, TrajectoryError> {
        Ok(Self {
            value: finite("value", value)?,
        })
    }

    /// The constant position (rad or m).
    pub fn value(&self) -> f64 {
        self.value
    }
}

impl Reference for Constant {
    fn sample(&self, _t: f64) -> Sample {
        Sample::rest(self.value)
    }

    /// Always 0 s: nothing ever changes.
    fn final_time(&self) -> f64 {
        0.0
    }
}

/// Ramp: `q_d = start` for `t < start_time`,
/// `q_d = start + rate·(t − start_time)` with `dq_d/dt = rate` for
/// `start_time ≤ t < end_time`, and `q_d = start + rate·(end_time − start_time)`
/// for `t ≥ end_time` (only when `end_time` is given). Positions in rad or m,
/// `rate` in rad/s or m/s, times in s; higher derivatives are 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Ramp {
    start: f64,
    rate: f64,
    start_time: f64,
    end_time: Option<f64>,
}

impl Ramp {
    /// Builds the ramp; all values must be finite and `end_time`, if given,
    /// must be > `start_time`.
    pub fn new(
        start: f64,
        rate: f64,
        start_time: f64,
        end_time: Option<f64>,
    ) -> Result<Self, TrajectoryError> {
        finite("start", start)?;
        finite("rate", rate)?;
        finite("start_time", start_time)?;
        if let Some(end) = end_time {
            finite("end_time", end)?;
            if end <= start_time {
                return Err(TrajectoryError::EndNotAfterStart {
                    value: end,
                    start_time,
                });
            }
            finite_end("rate", rate, start + rate * (end - start_time))?;
        }
        Ok(Self {
            start,
            rate,
            start_time,
            end_time,
        })
    }

    /// Position before `start_time` (rad or m).
    pub fn start(&self) -> f64 {
        self.start
    }

    /// Slope (rad/s or m/s).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// Time the ramp begins (s).
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    /// Time the ramp stops (s), if it does.
    pub fn end_time(&self) -> Option<f64> {
        self.end_time
    }
}

impl Reference for Ramp {
    fn sample(&self, t: f64) -> Sample {
        if t < self.start_time {
            return Sample::rest(self.start);
        }
        if let Some(end) = self.end_time
            && t >= end
        {
            return Sample::rest(self.start + self.rate * (end - self.start_time));
        }
        Sample::cruise(self.start + self.rate * (t - self.start_time), self.rate)
    }

    /// `end_time` (s) if given; otherwise `start_time` (s), the last time the
    /// ramp's velocity changes (an unbounded ramp never becomes constant).
    fn final_time(&self) -> f64 {
        self.end_time.unwrap_or(self.start_time)
    }
}

/// Triangle wave around `center` (rad or m) with `amplitude` A
/// (rad or m, > 0) and slope magnitude `speed` v (rad/s or m/s, > 0), starting at
/// `start_time` t0 (s) and running `cycles` N periods.
///
/// Period `T = 4A/v`. With phase `φ = (t − t0) mod T`, for
/// `t0 ≤ t < t0 + N·T`:
/// `q_d = center + v·φ` (vel `+v`) for `φ < T/4`;
/// `q_d = center + A − v·(φ − T/4)` (vel `−v`) for `T/4 ≤ φ < 3T/4`;
/// `q_d = center − A + v·(φ − 3T/4)` (vel `+v`) for `φ ≥ 3T/4`.
/// Outside that interval `q_d = center` at rest. Higher derivatives are 0.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleWave {
    center: f64,
    amplitude: f64,
    speed: f64,
    start_time: f64,
    cycles: u32,
}

impl TriangleWave {
    /// Builds the wave; `center` and `start_time` finite, `amplitude` and
    /// `speed` finite and > 0 with a finite positive period `4A/v`,
    /// `cycles` in `1..=MAX_CYCLES`, and a finite end time `t0 + N·T`.
    pub fn new(
        center: f64,
        amplitude: f64,
        speed: f64,
        start_time: f64,
        cycles: u32,
    ) -> Result<Self, TrajectoryError> {
        finite("center", center)?;
        positive("amplitude", amplitude)?;
        positive("speed", speed)?;
        finite("start_time", start_time)?;
        finite_end("center", center, center + amplitude)?;
        finite_end("center", center, center - amplitude)?;
        if !(1..=MAX_CYCLES).contains(&cycles) {
            return Err(TrajectoryError::InvalidCycles {
                value: cycles,
                max: MAX_CYCLES,
            });
        }
        let period = 4.0 * amplitude / speed;
        if !(period.is_finite() && period > 0.0) {
            return Err(TrajectoryError::InvalidPeriod {
                amplitude,
                speed,
                period,
            });
        }
        finite_end(
            "cycles",
            f64::from(cycles),
            start_time + f64::from(cycles) * period,
        )?;
        Ok(Self {
            center,
            amplitude,
            speed,
            start_time,
            cycles,
        })
    }

    /// Center position (rad or m).
    pub fn center(&self) -> f64 {
        self.center
    }

    /// Amplitude A (rad or m).
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Slope magnitude v (rad/s or m/s).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Start time t0 (s).
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    /// Number of periods N.
    pub fn cycles(&self) -> u32 {
        self.cycles
    }

    /// Period `T = 4A/v` (s).
    pub fn period(&self) -> f64 {
        4.0 * self.amplitude / self.speed
    }

    /// Every maximal constant-velocity segment as `(t_start, t_end, velocity)`
    /// in (s, s, rad/s or m/s), in time order.
    ///
    /// Adjacent pieces with the same velocity are merged: the rise back to
    /// `center` at the end of one cycle and the rise at the start of the next
    /// form one segment. So there are `2N + 1` segments: `[t0, t0 + T/4)` at
    /// `+v`, then alternately `T/2` long at `−v` and `+v`, and a last
    /// `T/4`-long one at `+v` ending at `t0 + N·T`.
    pub fn constant_velocity_segments(&self) -> Vec<(f64, f64, f64)> {
        let period = self.period();
        let v = self.speed;
        let n = self.cycles as usize;
        let mut out = Vec::with_capacity(2 * n + 1);
        out.push((self.start_time, self.start_time + 0.25 * period, v));
        for k in 0..n {
            let base = self.start_time + k as f64 * period;
            out.push((base + 0.25 * period, base + 0.75 * period, -v));
            let end = if k + 1 == n {
                base + period
            } else {
                base + 1.25 * period
            };
            out.push((base + 0.75 * period, end, v));
        }
        out
    }
}

impl Reference for TriangleWave {
    fn sample(&self, t: f64) -> Sample {
        let period = self.period();
        let tau = t - self.start_time;
        if !(tau >= 0.0 && tau < f64::from(self.cycles) * period) {
            return Sample::rest(self.center);
        }
        let phase = tau.rem_euclid(period);
        let (a, v) = (self.amplitude, self.speed);
        if phase < 0.25 * period {
            Sample::cruise(self.center + v * phase, v)
        } else if phase < 0.75 * period {
            Sample::cruise(self.center + a - v * (phase - 0.25 * period), -v)
        } else {
            Sample::cruise(self.center - a + v * (phase - 0.75 * period), v)
        }
    }

    /// `t0 + N·T` (s), after which the wave rests at `center`.
    fn final_time(&self) -> f64 {
        self.start_time + f64::from(self.cycles) * self.period()
    }
}

/// Piecewise-linear table through points `(times[i], values[i])`
/// (s, rad or m).
///
/// For `times[i] ≤ t < times[i+1]`:
/// `q_d = values[i] + (t − times[i])·m_i`, `dq_d/dt = m_i`,
/// `m_i = (values[i+1] − values[i])/(times[i+1] − times[i])`.
/// Held at `values[0]` before `times[0]` and at the last value from the last
/// time on, at rest. Higher derivatives are 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    times: Vec<f64>,
    values: Vec<f64>,
}

impl Table {
    /// Builds the table; needs ≥ 2 points, equal lengths, finite entries and
    /// strictly increasing `times` with finite slopes.
    pub fn new(times: Vec<f64>, values: Vec<f64>) -> Result<Self, TrajectoryError> {
        if times.len() != values.len() {
            return Err(TrajectoryError::LengthMismatch {
                times: times.len(),
                values: values.len(),
            });
        }
        if times.len() < 2 {
            return Err(TrajectoryError::TooFewPoints { len: times.len() });
        }
        for (name, list) in [("times", &times), ("values", &values)] {
            if let Some((index, &value)) = list.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(TrajectoryError::NonFiniteElement { name, index, value });
            }
        }
        for i in 1..times.len() {
            let slope = (values[i] - values[i - 1]) / (times[i] - times[i - 1]);
            if times[i] <= times[i - 1] || !slope.is_finite() {
                return Err(TrajectoryError::NotIncreasing {
                    index: i,
                    value: times[i],
                    prev: times[i - 1],
                });
            }
        }
        Ok(Self { times, values })
    }

    /// Knot times (s), strictly increasing.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Knot values (rad or m).
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

impl Reference for Table {
    fn sample(&self, t: f64) -> Sample {
        let n = self.times.len();
        // Number of knots with times[j] <= t.
        let i = self.times.partition_point(|&x| x <= t);
        if i == 0 {
            return Sample::rest(self.values[0]);
        }
        if i >= n {
            return Sample::rest(self.values[n - 1]);
        }
        let (t0, t1) = (self.times[i - 1], self.times[i]);
        let (v0, v1) = (self.values[i - 1], self.values[i]);
        let slope = (v1 - v0) / (t1 - t0);
        Sample::cruise(v0 + slope * (t - t0), slope)
    }

    /// Last knot time (s).
    fn final_time(&self) -> f64 {
        self.times[self.times.len() - 1]
    }
}

fn default_cycles() -> u32 {
    1
}

/// Shape of a [`Pulse`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PulseShape {
    /// A sin² lobe up over the first half, its mirror image down over the second: C¹.
    Sine,
    /// +amplitude over the first half, −amplitude over the second (bang-bang).
    Square,
}

/// A bipolar rest-to-rest pulse (open-loop torques, e.g. for flexible links): with
/// s = (t − start_time)/duration ∈ [0, 1], value = amplitude · sin²(2π s) · sgn(½ − s)
/// ([`PulseShape::Sine`]) or amplitude · sgn(½ − s) ([`PulseShape::Square`]); 0 outside.
/// The two halves carry opposite impulses, so a rigid body driven by it ends at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct Pulse {
    amplitude: f64,
    start_time: f64,
    duration: f64,
    shape: PulseShape,
}

impl Pulse {
    /// Builds the pulse (amplitude in the signal's unit, times in s, `duration` > 0).
    pub fn new(
        amplitude: f64,
        start_time: f64,
        duration: f64,
        shape: PulseShape,
    ) -> Result<Self, TrajectoryError> {
        let duration = finite("duration", duration)?;
        if duration <= 0.0 {
            return Err(TrajectoryError::NotPositive {
                name: "duration",
                value: duration,
            });
        }
        Ok(Self {
            amplitude: finite("amplitude", amplitude)?,
            start_time: finite("start_time", start_time)?,
            duration,
            shape,
        })
    }
}

impl Reference for Pulse {
    fn sample(&self, t: f64) -> Sample {
        let s = (t - self.start_time) / self.duration;
        if !(0.0..1.0).contains(&s) {
            return Sample::rest(0.0);
        }
        let sign = if s < 0.5 { 1.0 } else { -1.0 };
        match self.shape {
            PulseShape::Square => Sample::rest(sign * self.amplitude),
            PulseShape::Sine => {
                // sin²(2πs) = (1 − cos 4πs)/2; derivatives in t.
                let w = 4.0 * std::f64::consts::PI / self.duration;
                let (sn, cs) = (w * (t - self.start_time)).sin_cos();
                let a = 0.5 * sign * self.amplitude;
                Sample {
                    pos: a * (1.0 - cs),
                    vel: a * w * sn,
                    acc: a * w * w * cs,
                    jerk: -a * w * w * w * sn,
                    snap: -a * w * w * w * w * cs,
                }
            }
        }
    }

    /// End of the pulse, s.
    fn final_time(&self) -> f64 {
        self.start_time + self.duration
    }
}

/// Serde configuration of a reference, tagged by `kind`
/// (`polynomial`, `constant`, `ramp`, `triangle`, `table`). Unknown fields are
/// rejected. Build the reference with [`ReferenceSpec::build`].
///
/// Example (JSON): `{"kind": "polynomial", "order": 9, "target": 1.0, "duration": 2.0}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// Rest-to-rest polynomial, see [`Polynomial`]:
    /// `q_d = start + p((t − start_time)/duration)·(target − start)`.
    Polynomial {
        /// Degree of `p`: 3, 5, 7 or 9.
        order: u32,
        /// Initial position q0 (rad or m); default 0.
        #[serde(default)]
        start: f64,
        /// Final position qf (rad or m).
        target: f64,
        /// Start time t0 (s); default 0.
        #[serde(default)]
        start_time: f64,
        /// Duration tf (s), > 0.
        duration: f64,
    },
    /// Constant position, see [`Constant`]: `q_d = value`.
    Constant {
        /// Position (rad or m).
        value: f64,
    },
    /// Ramp, see [`Ramp`]: `q_d = start + rate·(t − start_time)` between
    /// `start_time` and `end_time`.
    Ramp {
        /// Position before `start_time` (rad or m); default 0.
        #[serde(default)]
        start: f64,
        /// Slope (rad/s or m/s).
        rate: f64,
        /// Time the ramp begins (s); default 0.
        #[serde(default)]
        start_time: f64,
        /// Time the ramp stops (s), > `start_time`; default none (never stops).
        #[serde(default)]
        end_time: Option<f64>,
    },
    /// Triangle wave, see [`TriangleWave`]: period `4·amplitude/speed`.
    Triangle {
        /// Center position (rad or m); default 0.
        #[serde(default)]
        center: f64,
        /// Amplitude (rad or m), > 0.
        amplitude: f64,
        /// Slope magnitude (rad/s or m/s), > 0.
        speed: f64,
        /// Start time (s); default 0.
        #[serde(default)]
        start_time: f64,
        /// Number of periods, 1..=[`MAX_CYCLES`]; default 1.
        #[serde(default = "default_cycles")]
        cycles: u32,
    },
    /// Bipolar rest-to-rest pulse, see [`Pulse`].
    Pulse {
        /// Peak value (the signal's unit, e.g. N·m).
        amplitude: f64,
        /// Start time (s); default 0.
        #[serde(default)]
        start_time: f64,
        /// Duration of both halves together (s), > 0.
        duration: f64,
        /// `sine` (default) or `square` (bang-bang).
        #[serde(default = "default_pulse_shape")]
        shape: PulseShape,
    },
    /// Piecewise-linear table, see [`Table`].
    Table {
        /// Knot times (s), strictly increasing, ≥ 2 points.
        times: Vec<f64>,
        /// Knot positions (rad or m), same length as `times`.
        values: Vec<f64>,
    },
}

/// A validated reference of any kind, as plain data (Clone, no Box): what
/// [`ReferenceSpec::build`] returns and what controllers and runners hold. It samples itself
/// by dispatching on its kind.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    /// See [`Polynomial`].
    Polynomial(Polynomial),
    /// See [`Constant`].
    Constant(Constant),
    /// See [`Ramp`].
    Ramp(Ramp),
    /// See [`TriangleWave`].
    Triangle(TriangleWave),
    /// See [`Table`].
    Table(Table),
    /// See [`Pulse`].
    Pulse(Pulse),
}

fn default_pulse_shape() -> PulseShape {
    PulseShape::Sine
}

impl Trajectory {
    /// Desired position and derivatives at time `t` (s) ([`Reference::sample`]).
    pub fn sample(&self, t: f64) -> Sample {
        Reference::sample(self, t)
    }
    /// End of the defined motion, s ([`Reference::final_time`]).
    pub fn final_time(&self) -> f64 {
        Reference::final_time(self)
    }
}

impl Reference for Trajectory {
    fn sample(&self, t: f64) -> Sample {
        match self {
            Trajectory::Polynomial(r) => r.sample(t),
            Trajectory::Constant(r) => r.sample(t),
            Trajectory::Ramp(r) => r.sample(t),
            Trajectory::Triangle(r) => r.sample(t),
            Trajectory::Table(r) => r.sample(t),
            Trajectory::Pulse(r) => r.sample(t),
        }
    }
    fn final_time(&self) -> f64 {
        match self {
            Trajectory::Polynomial(r) => r.final_time(),
            Trajectory::Constant(r) => r.final_time(),
            Trajectory::Ramp(r) => r.final_time(),
            Trajectory::Triangle(r) => r.final_time(),
            Trajectory::Table(r) => r.final_time(),
            Trajectory::Pulse(r) => r.final_time(),
        }
    }
}

impl ReferenceSpec {
    /// Validates the configuration and builds the reference it describes.
    pub fn build(&self) -> Result<Trajectory, TrajectoryError> {
        Ok(match self {
            Self::Polynomial {
                order,
                start,
                target,
                start_time,
                duration,
            } => Trajectory::Polynomial(Polynomial::new(
                PolyOrder::from_degree(*order)?,
                *start,
                *target,
                *start_time,
                *duration,
            )?),
            Self::Constant { value } => Trajectory::Constant(Constant::new(*value)?),
            Self::Ramp {
                start,
                rate,
                start_time,
                end_time,
            } => Trajectory::Ramp(Ramp::new(*start, *rate, *start_time, *end_time)?),
            Self::Triangle {
                center,
                amplitude,
                speed,
                start_time,
                cycles,
            } => Trajectory::Triangle(TriangleWave::new(
                *center,
                *amplitude,
                *speed,
                *start_time,
                *cycles,
            )?),
            Self::Table { times, values } => {
                Trajectory::Table(Table::new(times.clone(), values.clone())?)
            }
            Self::Pulse {
                amplitude,
                start_time,
                duration,
                shape,
            } => Trajectory::Pulse(Pulse::new(*amplitude, *start_time, *duration, *shape)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORDERS: [PolyOrder; 4] = [
        PolyOrder::Third,
        PolyOrder::Fifth,
        PolyOrder::Seventh,
        PolyOrder::Ninth,
    ];

    fn derivs(s: &Sample) -> [f64; 5] {
        [s.pos, s.vel, s.acc, s.jerk, s.snap]
    }

    /// Small deterministic xorshift generator, uniform in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn poly(order: PolyOrder) -> Polynomial {
        Polynomial::new(order, 0.3, -1.2, 0.7, 1.9).unwrap()
    }

    #[test]
    fn polynomial_endpoints() {
        for o in ORDERS {
            let p = poly(o);
            assert!((p.sample(0.7).pos - 0.3).abs() < 1e-12, "{o:?}");
            assert!((p.sample(0.7 + 1.9).pos + 1.2).abs() < 1e-12, "{o:?}");
            assert!((p.final_time() - 2.6).abs() < 1e-15);
        }
    }

    #[test]
    fn polynomial_coefficients_match_spec() {
        let s: f64 = 0.37;
        let expect = [
            -2.0 * s.powi(3) + 3.0 * s.powi(2),
            6.0 * s.powi(5) - 15.0 * s.powi(4) + 10.0 * s.powi(3),
            -20.0 * s.powi(7) + 70.0 * s.powi(6) - 84.0 * s.powi(5) + 35.0 * s.powi(4),
            70.0 * s.powi(9) - 315.0 * s.powi(8) + 540.0 * s.powi(7) - 420.0 * s.powi(6)
                + 126.0 * s.powi(5),
        ];
        for (o, e) in ORDERS.iter().zip(expect) {
            assert!((o.eval(s, 0) - e).abs() < 1e-14, "{o:?}");
        }
    }

    #[test]
    fn polynomial_derivatives_vanish_at_ends() {
        for o in ORDERS {
            let p = poly(o);
            let dq: f64 = 1.5;
            for t in [p.start_time(), p.final_time()] {
                let d = derivs(&p.sample(t));
                for (k, val) in d.iter().enumerate().skip(1) {
                    let scale = dq / p.duration().powi(k as i32);
                    if k as u32 <= o.vanishing_derivatives() {
                        assert!(val.abs() < 1e-12 * scale, "{o:?} d{k} at {t}: {val}");
                    }
                }
            }
            // The next derivative does not vanish at the start (shows the
            // check above is discriminating).
            let k = o.vanishing_derivatives() as usize + 1;
            if k <= 4 {
                assert!(derivs(&p.sample(p.start_time()))[k].abs() > 1e-3);
            }
        }
    }

    #[test]
    fn polynomial_derivatives_match_finite_differences() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for o in ORDERS {
            let p = poly(o);
            let h = 1e-5 * p.duration();
            for _ in 0..50 {
                let t = p.start_time() + p.duration() * (0.01 + 0.98 * rng.next());
                let lo = derivs(&p.sample(t - h));
                let hi = derivs(&p.sample(t + h));
                let mid = derivs(&p.sample(t));
                for k in 1..5 {
                    let fd = (hi[k - 1] - lo[k - 1]) / (2.0 * h);
                    let scale = mid[k].abs().max(1.5 / p.duration().powi(k as i32));
                    let rel = (fd - mid[k]).abs() / scale;
                    assert!(rel < 1e-6, "{o:?} d{k} t={t}: fd {fd} vs {}", mid[k]);
                }
            }
        }
    }

    #[test]
    fn ninth_order_peak_speed() {
        let p = Polynomial::new(PolyOrder::Ninth, 0.3, 1.8, 0.5, 2.0).unwrap();
        let expect = 630.0 / 256.0 * 1.5 / 2.0;
        assert!((p.peak_velocity() - expect).abs() < 1e-12);
        assert!((p.sample(1.5).vel - expect).abs() < 1e-12);
        for o in ORDERS {
            let p = poly(o);
            let mid = p.sample(p.start_time() + 0.5 * p.duration()).vel;
            assert!((p.peak_velocity() - mid).abs() < 1e-12, "{o:?}");
            let max = (0..=1000)
                .map(|i| {
                    p.sample(p.start_time() + p.duration() * i as f64 / 1000.0)
                        .vel
                })
                .fold(0.0_f64, |m, v| m.max(v.abs()));
            assert!((max - p.peak_velocity().abs()).abs() < 1e-12, "{o:?}");
        }
    }

    #[test]
    fn polynomial_holds_outside() {
        for o in ORDERS {
            let p = poly(o);
            assert_eq!(p.sample(0.0), Sample::rest(0.3));
            assert_eq!(p.sample(0.7 - 1e-9), Sample::rest(0.3));
            assert_eq!(p.sample(2.6 + 1e-9), Sample::rest(-1.2));
            assert_eq!(p.sample(100.0), Sample::rest(-1.2));
        }
    }

    #[test]
    fn constant_and_ramp() {
        let c = Constant::new(0.4).unwrap();
        assert_eq!(c.sample(-3.0), Sample::rest(0.4));
        assert_eq!(c.sample(1e9), Sample::rest(0.4));

        let r = Ramp::new(1.0, 0.5, 2.0, Some(6.0)).unwrap();
        assert_eq!(r.sample(1.0), Sample::rest(1.0));
        assert_eq!(r.sample(2.0), Sample::cruise(1.0, 0.5));
        assert_eq!(r.sample(4.0), Sample::cruise(2.0, 0.5));
        assert_eq!(r.sample(6.0), Sample::rest(3.0));
        assert_eq!(r.sample(10.0), Sample::rest(3.0));
        assert_eq!(r.final_time(), 6.0);

        let r = Ramp::new(0.0, -2.0, 1.0, None).unwrap();
        assert_eq!(r.sample(11.0), Sample::cruise(-20.0, -2.0));
        assert_eq!(r.final_time(), 1.0);
    }

    fn tri() -> TriangleWave {
        // Period 4·0.5/0.25 = 8 s.
        TriangleWave::new(0.2, 0.5, 0.25, 1.0, 3).unwrap()
    }

    #[test]
    fn triangle_segments_velocities() {
        let w = tri();
        assert_eq!(w.period(), 8.0);
        let segs = w.constant_velocity_segments();
        assert_eq!(segs.len(), 7);
        assert_eq!(segs[0], (1.0, 3.0, 0.25));
        assert_eq!(segs[1], (3.0, 7.0, -0.25));
        assert_eq!(segs[2], (7.0, 11.0, 0.25));
        assert_eq!(segs[6], (23.0, 25.0, 0.25));
        assert_eq!(w.final_time(), 25.0);
        for pair in segs.windows(2) {
            assert_eq!(pair[0].1, pair[1].0, "segments are contiguous");
            assert_eq!(pair[0].2, -pair[1].2, "velocities alternate");
        }
        for &(a, b, v) in &segs {
            for f in [0.01, 0.25, 0.5, 0.75, 0.99] {
                let t = a + f * (b - a);
                let s = w.sample(t);
                assert_eq!(s.vel, v, "t={t}");
                // Velocity is also the slope of the position.
                let h = 1e-6;
                let fd = (w.sample(t + h).pos - w.sample(t - h).pos) / (2.0 * h);
                assert!((fd - v).abs() < 1e-8, "t={t}");
            }
        }
    }

    #[test]
    fn triangle_position_continuous_and_bounded() {
        let w = tri();
        assert_eq!(w.sample(0.5), Sample::rest(0.2));
        assert_eq!(w.sample(1.0).pos, 0.2);
        assert!((w.sample(3.0).pos - 0.7).abs() < 1e-12);
        assert!((w.sample(7.0).pos + 0.3).abs() < 1e-12);
        assert!((w.sample(9.0).pos - 0.2).abs() < 1e-12);
        assert_eq!(w.sample(30.0), Sample::rest(0.2));
        let dt = 1e-3;
        let mut prev = w.sample(0.0).pos;
        let mut t = 0.0;
        while t < 30.0 {
            t += dt;
            let p = w.sample(t).pos;
            assert!((p - prev).abs() <= 0.25 * dt + 1e-9, "jump at t={t}");
            assert!((-0.3 - 1e-12..=0.7 + 1e-12).contains(&p));
            prev = p;
        }
        // Continuity at every segment boundary, from both sides.
        for (a, _, _) in w.constant_velocity_segments() {
            let eps = 1e-9;
            assert!((w.sample(a - eps).pos - w.sample(a + eps).pos).abs() < 1e-8);
        }
        let end = w.final_time();
        assert!((w.sample(end - 1e-9).pos - 0.2).abs() < 1e-8);
    }

    #[test]
    fn table_interpolation() {
        let tb = Table::new(vec![0.0, 1.0, 3.0, 4.0], vec![1.0, 3.0, 2.0, 2.0]).unwrap();
        for (t, v) in [(0.0, 1.0), (1.0, 3.0), (3.0, 2.0), (4.0, 2.0)] {
            assert_eq!(tb.sample(t).pos, v, "knot {t}");
        }
        let mid = tb.sample(0.5);
        assert_eq!(mid, Sample::cruise(2.0, 2.0));
        assert_eq!(tb.sample(2.0), Sample::cruise(2.5, -0.5));
        assert_eq!(tb.sample(3.5), Sample::cruise(2.0, 0.0));
        assert_eq!(tb.sample(-1.0), Sample::rest(1.0));
        assert_eq!(tb.sample(9.0), Sample::rest(2.0));
        assert_eq!(tb.final_time(), 4.0);
    }

    fn assert_err_names<T: std::fmt::Debug>(r: Result<T, TrajectoryError>, name: &str) {
        let e = r.expect_err("expected an error");
        let msg = e.to_string();
        assert!(msg.contains(&format!("`{name}")), "{msg:?} lacks `{name}`");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let nan = f64::NAN;
        let inf = f64::INFINITY;
        let o = PolyOrder::Fifth;
        assert_err_names(Polynomial::new(o, nan, 1.0, 0.0, 1.0), "start");
        assert_err_names(Polynomial::new(o, 0.0, inf, 0.0, 1.0), "target");
        assert_err_names(Polynomial::new(o, 0.0, 1.0, nan, 1.0), "start_time");
        assert_err_names(Polynomial::new(o, 0.0, 1.0, 0.0, 0.0), "duration");
        assert_err_names(Polynomial::new(o, 0.0, 1.0, 0.0, -1.0), "duration");
        assert_err_names(Polynomial::new(o, 0.0, 1.0, 0.0, nan), "duration");
        assert_err_names(Polynomial::new(o, 0.0, 1.0, 1e308, 1e308), "duration");
        assert_err_names(Polynomial::new(o, -1e308, 1e308, 0.0, 1.0), "target");
        assert_err_names(PolyOrder::from_degree(4), "order");
        assert_err_names(PolyOrder::try_from(11), "order");
        assert_err_names(Constant::new(nan), "value");
        assert_err_names(Ramp::new(inf, 1.0, 0.0, None), "start");
        assert_err_names(Ramp::new(0.0, nan, 0.0, None), "rate");
        assert_err_names(Ramp::new(0.0, 1.0, -inf, None), "start_time");
        assert_err_names(Ramp::new(0.0, 1.0, 0.0, Some(nan)), "end_time");
        assert_err_names(Ramp::new(0.0, 1.0, 2.0, Some(2.0)), "end_time");
        assert_err_names(Ramp::new(0.0, 1.0, 2.0, Some(1.0)), "end_time");
        assert_err_names(Ramp::new(0.0, 1e308, 0.0, Some(1e10)), "rate");
        assert_err_names(TriangleWave::new(nan, 1.0, 1.0, 0.0, 1), "center");
        assert_err_names(TriangleWave::new(0.0, 0.0, 1.0, 0.0, 1), "amplitude");
        assert_err_names(TriangleWave::new(0.0, -1.0, 1.0, 0.0, 1), "amplitude");
        assert_err_names(TriangleWave::new(0.0, 1.0, 0.0, 0.0, 1), "speed");
        assert_err_names(TriangleWave::new(0.0, 1.0, inf, 0.0, 1), "speed");
        assert_err_names(TriangleWave::new(0.0, 1.0, 1.0, nan, 1), "start_time");
        assert_err_names(TriangleWave::new(0.0, 1.0, 1.0, 0.0, 0), "cycles");
        assert_err_names(TriangleWave::new(0.0, 1.0, 1.0, 0.0, u32::MAX), "cycles");
        assert_err_names(TriangleWave::new(0.0, 1e300, 1e-300, 0.0, 1), "amplitude");
        assert_err_names(TriangleWave::new(0.0, 1e-300, 1e300, 0.0, 1), "speed");
        assert_err_names(TriangleWave::new(1e308, 1e308, 1.0, 0.0, 1), "center");
        assert_err_names(Table::new(vec![0.0], vec![1.0]), "times");
        assert_err_names(Table::new(vec![], vec![]), "times");
        assert_err_names(Table::new(vec![0.0, 1.0], vec![1.0]), "values");
        assert_err_names(Table::new(vec![0.0, nan], vec![1.0, 2.0]), "times[1]");
        assert_err_names(Table::new(vec![0.0, 1.0], vec![inf, 2.0]), "values[0]");
        assert_err_names(
            Table::new(vec![0.0, 1.0, 1.0], vec![1.0, 2.0, 3.0]),
            "times",
        );
        assert_err_names(
            Table::new(vec![0.0, 2.0, 1.0], vec![1.0, 2.0, 3.0]),
            "times",
        );
        assert_err_names(Table::new(vec![0.0, 1e-320], vec![-1e308, 1e308]), "times");
    }

    #[test]
    fn error_messages_carry_values() {
        let e = Polynomial::new(PolyOrder::Third, 0.0, 1.0, 0.0, -2.5).unwrap_err();
        assert_eq!(e.to_string(), "parameter `duration` must be > 0, got -2.5");
        let e = Table::new(vec![0.0, 2.0, 1.0], vec![0.0; 3]).unwrap_err();
        assert!(
            e.to_string().contains("times[2] = 1 after times[1] = 2"),
            "{e}"
        );
        let e = PolyOrder::from_degree(6).unwrap_err();
        assert!(e.to_string().contains("got 6"));
    }

    #[test]
    fn sampling_never_panics() {
        let refs: Vec<Box<dyn Reference>> = vec![
            Box::new(poly(PolyOrder::Ninth)),
            Box::new(Constant::new(1.0).unwrap()),
            Box::new(Ramp::new(0.0, 1.0, 0.0, Some(1.0)).unwrap()),
            Box::new(tri()),
            Box::new(Table::new(vec![0.0, 1.0], vec![0.0, 1.0]).unwrap()),
        ];
        for r in &refs {
            for t in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                -1e308,
                1e308,
                0.0,
            ] {
                let _ = r.sample(t);
            }
        }
    }

    /// Minimal self-describing deserializer so the serde config can be
    /// tested without a format crate.
    mod de {
        use serde::de::value::{MapDeserializer, SeqDeserializer};
        use serde::de::{self, IntoDeserializer, Visitor};
        use std::marker::PhantomData;

        #[derive(Clone, Debug)]
        pub enum V {
            S(&'static str),
            F(f64),
            U(u64),
            L(Vec<f64>),
            Null,
        }

        pub struct VDe<E>(V, PhantomData<E>);

        impl<'de, E: de::Error> IntoDeserializer<'de, E> for V {
            type Deserializer = VDe<E>;
            fn into_deserializer(self) -> VDe<E> {
                VDe(self, PhantomData)
            }
        }

        impl<'de, E: de::Error> de::Deserializer<'de> for VDe<E> {
            type Error = E;
            fn deserialize_any<W: Visitor<'de>>(self, v: W) -> Result<W::Value, E> {
                match self.0 {
                    V::S(s) => v.visit_borrowed_str(s),
                    V::F(x) => v.visit_f64(x),
                    V::U(x) => v.visit_u64(x),
                    V::L(xs) => v.visit_seq(SeqDeserializer::new(xs.into_iter())),
                    V::Null => v.visit_none(),
                }
            }
            fn deserialize_option<W: Visitor<'de>>(self, v: W) -> Result<W::Value, E> {
                match self.0 {
                    V::Null => v.visit_none(),
                    _ => v.visit_some(self),
                }
            }
            serde::forward_to_deserialize_any! {
                bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
                bytes byte_buf unit unit_struct newtype_struct seq tuple
                tuple_struct map struct enum identifier ignored_any
            }
        }

        pub fn parse(
            fields: Vec<(&'static str, V)>,
        ) -> Result<super::ReferenceSpec, de::value::Error> {
            let map = MapDeserializer::<_, de::value::Error>::new(fields.into_iter());
            serde::Deserialize::deserialize(map)
        }
    }

    use de::{V, parse};

    #[test]
    fn spec_polynomial_defaults_and_build() {
        let spec = parse(vec![
            ("kind", V::S("polynomial")),
            ("order", V::U(9)),
            ("target", V::F(1.5)),
            ("duration", V::F(2.0)),
        ])
        .unwrap();
        assert_eq!(
            spec,
            ReferenceSpec::Polynomial {
                order: 9,
                start: 0.0,
                target: 1.5,
                start_time: 0.0,
                duration: 2.0
            }
        );
        let r = spec.build().unwrap();
        assert_eq!(r.final_time(), 2.0);
        assert!((r.sample(1.0).vel - 630.0 / 256.0 * 1.5 / 2.0).abs() < 1e-12);
    }

    #[test]
    fn spec_all_kinds_build() {
        let specs = [
            parse(vec![("kind", V::S("constant")), ("value", V::F(0.5))]).unwrap(),
            parse(vec![
                ("kind", V::S("ramp")),
                ("rate", V::F(0.1)),
                ("end_time", V::F(3.0)),
            ])
            .unwrap(),
            parse(vec![
                ("kind", V::S("ramp")),
                ("rate", V::F(0.1)),
                ("end_time", V::Null),
            ])
            .unwrap(),
            parse(vec![
                ("kind", V::S("triangle")),
                ("amplitude", V::F(0.5)),
                ("speed", V::F(0.25)),
            ])
            .unwrap(),
            parse(vec![
                ("kind", V::S("table")),
                ("times", V::L(vec![0.0, 1.0])),
                ("values", V::L(vec![0.0, 2.0])),
            ])
            .unwrap(),
        ];
        let finals: Vec<f64> = specs
            .iter()
            .map(|s| s.build().unwrap().final_time())
            .collect();
        assert_eq!(finals, vec![0.0, 3.0, 0.0, 8.0, 1.0]);
        assert_eq!(
            specs[3],
            ReferenceSpec::Triangle {
                center: 0.0,
                amplitude: 0.5,
                speed: 0.25,
                start_time: 0.0,
                cycles: 1
            }
        );
    }

    #[test]
    fn spec_rejects_unknown_fields_and_kinds() {
        let e = parse(vec![
            ("kind", V::S("constant")),
            ("value", V::F(0.5)),
            ("valu", V::F(0.5)),
        ])
        .unwrap_err();
        assert!(e.to_string().contains("valu"), "{e}");
        assert!(parse(vec![("kind", V::S("spline")), ("value", V::F(0.5))]).is_err());
        assert!(parse(vec![("kind", V::S("polynomial")), ("order", V::U(5))]).is_err());
    }

    #[test]
    fn spec_build_validates() {
        let cases = [
            (
                ReferenceSpec::Polynomial {
                    order: 8,
                    start: 0.0,
                    target: 1.0,
                    start_time: 0.0,
                    duration: 1.0,
                },
                "order",
            ),
            (
                ReferenceSpec::Polynomial {
                    order: 7,
                    start: 0.0,
                    target: 1.0,
                    start_time: 0.0,
                    duration: 0.0,
                },
                "duration",
            ),
            (ReferenceSpec::Constant { value: f64::NAN }, "value"),
            (
                ReferenceSpec::Ramp {
                    start: 0.0,
                    rate: 1.0,
                    start_time: 1.0,
                    end_time: Some(0.5),
                },
                "end_time",
            ),
            (
                ReferenceSpec::Triangle {
                    center: 0.0,
                    amplitude: 1.0,
                    speed: -1.0,
                    start_time: 0.0,
                    cycles: 1,
                },
                "speed",
            ),
            (
                ReferenceSpec::Triangle {
                    center: 0.0,
                    amplitude: 1.0,
                    speed: 1.0,
                    start_time: 0.0,
                    cycles: 0,
                },
                "cycles",
            ),
            (
                ReferenceSpec::Table {
                    times: vec![0.0, 1.0, 2.0],
                    values: vec![0.0, 1.0],
                },
                "times",
            ),
            (
                ReferenceSpec::Table {
                    times: vec![1.0, 0.0],
                    values: vec![0.0, 1.0],
                },
                "times",
            ),
        ];
        for (spec, name) in cases {
            assert_err_names(spec.build(), name);
        }
    }
}
