//! Feed-forward along the desired motion, tabulated once per control instant.
//!
//! The model-based controllers (rigid, composite, swarm) need at every control instant the
//! slow-manifold quantities of their internal model along the desired motion — the rigid
//! inverse dynamics τ_c0, the spring torque σ0 and its derivatives (thesis ch.2 §4, ch.3 §4) — plus the
//! rigid mass matrix M_rigid(q_d) for the inertia-normalized PID and the desired tip position.
//! When every joint has a desired motion these depend on time only, so they are computed once
//! for the control instants of a run and shared (`Arc`) by every rollout of a batch: the inner
//! loop then allocates nothing and evaluates no dual-number dynamics. The same table is what the
//! GPU kernels upload. Off the table (a joint without desired motion, or a time not on it) the
//! row is computed on the fly with the very same functions, so results do not depend on
//! whether a table is used.

use super::slow_model::SlowModel;
use super::trajectory::{Sample, Trajectory};

/// One row of feed-forward, borrowed from a table or a buffer (per joint, model joint order).
#[derive(Debug, Clone, Copy)]
pub struct FfRow<'a> {
    /// Rigid inverse dynamics τ_c0, N·m.
    pub tau_rigid: &'a [f64],
    /// Spring torque σ0 (0 for rigid joints), N·m.
    pub sigma: &'a [f64],
    /// dσ0/dt, N·m/s.
    pub sigma_dot: &'a [f64],
    /// d²σ0/dt², N·m/s².
    pub sigma_ddot: &'a [f64],
    /// Rigid mass matrix M_rigid(q_d), row-major n × n, kg·m².
    pub m_rigid: &'a [f64],
    /// Desired tip position (the controller's tip frame), m.
    pub tip_des: [f64; 3],
}

/// Storage for one row computed on the fly.
#[derive(Debug, Clone, Default)]
pub struct FfBuf {
    tau_rigid: Vec<f64>,
    sigma: Vec<f64>,
    sigma_dot: Vec<f64>,
    sigma_ddot: Vec<f64>,
    m_rigid: Vec<f64>,
    tip_des: [f64; 3],
}

impl FfBuf {
    /// A buffer for `n` joints.
    pub fn new(n: usize) -> FfBuf {
        FfBuf {
            tau_rigid: vec![0.0; n],
            sigma: vec![0.0; n],
            sigma_dot: vec![0.0; n],
            sigma_ddot: vec![0.0; n],
            m_rigid: vec![0.0; n * n],
            tip_des: [0.0; 3],
        }
    }

    /// Computes the row at the desired samples `des` (allocating: dual-number RNEA and CRBA).
    pub fn compute(&mut self, model: &SlowModel, tip_frame: Option<usize>, des: &[Sample]) {
        let n = des.len();
        if self.tau_rigid.len() != n {
            *self = FfBuf::new(n);
        }
        let p = model.evaluate(des);
        self.tau_rigid.copy_from_slice(&p.tau_rigid);
        self.sigma.copy_from_slice(&p.sigma);
        self.sigma_dot.copy_from_slice(&p.sigma_dot);
        self.sigma_ddot.copy_from_slice(&p.sigma_ddot);
        let q: Vec<f64> = des.iter().map(|s| s.pos).collect();
        let mr = model.rigid_inertia(&q);
        for i in 0..n {
            for j in 0..n {
                self.m_rigid[i * n + j] = mr[(i, j)];
            }
        }
        self.tip_des = match tip_frame {
            Some(f) => {
                let p = model.model().frame_position(&q, f);
                [p.x, p.y, p.z]
            }
            None => [0.0; 3],
        };
    }

    /// The row it holds.
    pub fn row(&self) -> FfRow<'_> {
        FfRow {
            tau_rigid: &self.tau_rigid,
            sigma: &self.sigma,
            sigma_dot: &self.sigma_dot,
            sigma_ddot: &self.sigma_ddot,
            m_rigid: &self.m_rigid,
            tip_des: self.tip_des,
        }
    }
}

/// The feed-forward of a controller model along a fully specified desired motion at given
/// control instants (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FeedForward {
    n: usize,
    /// The control instants, s (row k belongs to `times[k]`).
    pub times: Vec<f64>,
    tau_rigid: Vec<f64>,
    sigma: Vec<f64>,
    sigma_dot: Vec<f64>,
    sigma_ddot: Vec<f64>,
    m_rigid: Vec<f64>,
    tip_des: Vec<[f64; 3]>,
}

/// Rows of a feed-forward table between two looks at the cancel flag of
/// [`FeedForward::build_cancellable`] (about 10 ms of work).
pub const FF_CANCEL_ROWS: usize = 2048;

impl FeedForward {
    /// Tabulates the rows at `times` (s) for the desired motion of every joint.
    pub fn build(
        model: &SlowModel,
        tip_frame: Option<usize>,
        desired: &[Trajectory],
        times: &[f64],
    ) -> FeedForward {
        let never = std::sync::atomic::AtomicBool::new(false);
        Self::build_cancellable(model, tip_frame, desired, times, &never).expect("never cancelled")
    }

    /// [`FeedForward::build`] that gives up (None) once `cancel` is set, checked every
    /// [`FF_CANCEL_ROWS`] rows: the table of a long scenario takes seconds (one row per
    /// control instant), and a Ctrl-C must not wait for it.
    pub fn build_cancellable(
        model: &SlowModel,
        tip_frame: Option<usize>,
        desired: &[Trajectory],
        times: &[f64],
        cancel: &std::sync::atomic::AtomicBool,
    ) -> Option<FeedForward> {
        let n = desired.len();
        let k = times.len();
        let mut ff = FeedForward {
            n,
            times: times.to_vec(),
            tau_rigid: Vec::with_capacity(k * n),
            sigma: Vec::with_capacity(k * n),
            sigma_dot: Vec::with_capacity(k * n),
            sigma_ddot: Vec::with_capacity(k * n),
            m_rigid: Vec::with_capacity(k * n * n),
            tip_des: Vec::with_capacity(k),
        };
        let mut buf = FfBuf::new(n);
        let mut des = vec![Sample::default(); n];
        for (k, &t) in times.iter().enumerate() {
            if k % FF_CANCEL_ROWS == 0 && cancel.load(std::sync::atomic::Ordering::Relaxed) {
                return None;
            }
            for (d, r) in des.iter_mut().zip(desired) {
                *d = r.sample(t);
            }
            buf.compute(model, tip_frame, &des);
            ff.tau_rigid.extend_from_slice(&buf.tau_rigid);
            ff.sigma.extend_from_slice(&buf.sigma);
            ff.sigma_dot.extend_from_slice(&buf.sigma_dot);
            ff.sigma_ddot.extend_from_slice(&buf.sigma_ddot);
            ff.m_rigid.extend_from_slice(&buf.m_rigid);
            ff.tip_des.push(buf.tip_des);
        }
        Some(ff)
    }

    /// Row `k` if the table has one for time `t` exactly (the runner's clock), else `None`.
    pub fn row_at(&self, k: usize, t: f64) -> Option<FfRow<'_>> {
        if self.times.get(k) != Some(&t) {
            return None;
        }
        let n = self.n;
        Some(FfRow {
            tau_rigid: &self.tau_rigid[k * n..(k + 1) * n],
            sigma: &self.sigma[k * n..(k + 1) * n],
            sigma_dot: &self.sigma_dot[k * n..(k + 1) * n],
            sigma_ddot: &self.sigma_ddot[k * n..(k + 1) * n],
            m_rigid: &self.m_rigid[k * n * n..(k + 1) * n * n],
            tip_des: self.tip_des[k],
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.times.len()
    }
    /// True when it has no rows.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
}
