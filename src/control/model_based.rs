//! Model-based controllers of the thesis: the rigid computed-torque controller τ_c0
//! (thesis ch.4 eq.4–8) and the composite controller from singular perturbation (thesis ch.2 §4, ch.3 §4).
//!
//! Notation (relative joint coordinates): σ = k (θ − q) is the spring torque on the link
//! (the thesis' elastic torque is ξ = K (q_L − q_m) = −σ) and μ = 1/k.
//!
//! **Slow manifold.** Along the desired link motion q_d(t) the rigid limit (θ = q) needs the
//! motor torque τ_c0 = ID_rigid(q_d, q̇_d, q̈_d), of which the spring must carry σ0(t), the link
//! rows of the inverse dynamics (for the `full` variant they include the rotor–carrier
//! coupling). The motor then runs on θ = q_d + K⁻¹ σ0, whose acceleration needs the extra
//! torque J K⁻¹ σ̈0: τ_c,s = τ_c0 + J K⁻¹ σ̈0, the thesis' τ_c0 + μ b3⁻¹ ξ̈0 (b3 ≈ −J⁻¹ in
//! relative coordinates, ξ0 = −σ0). σ0, σ̇0 and σ̈0 are computed exactly by running the
//! recursive Newton–Euler algorithm on second-order dual numbers seeded with the desired
//! motion's derivatives up to the fourth (hence the 9th-order references).
//!
//! **Fast part.** η = σ − σ0 measured from the motor and link encoders;
//! τ_c,f = −K_P,f η − K_D,f η̇. The fast subsystem (links frozen on the slow time scale)
//! η̈ = K [J⁻¹ τ_c,f − (J⁻¹ + D⁻¹) η] has the state matrix
//! A_f = [[0, I], [−K (J⁻¹ (I + K_P,f) + D⁻¹), −K J⁻¹ K_D,f]],
//! whose eigenvalues are checked at construction along the desired motion.

use super::compensate::Compensator;
use super::feedforward::{FeedForward, FfBuf, FfRow};
use super::pid::GainUnits;
pub use super::slow_model::{ControllerError, ManifoldPoint, SlowModel};
use super::{ControllerState, Measurement, Sample};
use nalgebra::DMatrix;
use std::sync::Arc;

/// PID gains on the link error e = q_d − q, in the units [`GainUnits`] says: torques
/// (N·m/rad, N·m·s/rad, N·m/(rad·s); the thesis' ch.4 eq.6) or unit-inertia gains scaled by
/// M_rigid(q_d) (1/s², 1/s, 1/s³).
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct LinkPid {
    /// Proportional gain.
    pub kp: f64,
    /// Derivative gain.
    pub kd: f64,
    /// Integral gain.
    pub ki: f64,
}

/// The feed-forward row for this update: the table's row when it has one for this tick and
/// time, else computed on the fly into `buf`.
pub(crate) fn ff_row<'a>(
    table: &'a Option<Arc<FeedForward>>,
    buf: &'a mut FfBuf,
    model: &SlowModel,
    tip_frame: Option<usize>,
    tick: usize,
    t: f64,
    des: &[Sample],
) -> FfRow<'a> {
    if let Some(row) = table.as_ref().and_then(|f| f.row_at(tick, t)) {
        return row;
    }
    buf.compute(model, tip_frame, des);
    buf.row()
}

#[allow(clippy::too_many_arguments)] // the flat inputs of the WGSL twin
/// Link PID u_j = K_P e + K_D ė + K_I ∫e (e = q_d − q) into `u`, integral in `integral`;
/// then out = u ([`GainUnits::Torque`]) or out = M_rigid(q_d) u ([`GainUnits::UnitInertia`]).
fn link_pid(
    gains: &[LinkPid],
    units: GainUnits,
    m_rigid: &[f64],
    m: &Measurement,
    des: &[Sample],
    dt: f64,
    integral: &mut [f64],
    u: &mut [f64],
    out: &mut [f64],
) {
    let n = gains.len();
    for j in 0..n {
        let g = gains[j];
        let e = des[j].pos - m.q_link[j];
        let ed = des[j].vel - m.v_link[j];
        integral[j] += e * dt;
        u[j] = g.kp * e + g.kd * ed + g.ki * integral[j];
    }
    scale_feedback(units, m_rigid, u, out);
}

/// out = u ([`GainUnits::Torque`]) or M_rigid u ([`GainUnits::UnitInertia`]).
pub(crate) fn scale_feedback(units: GainUnits, m_rigid: &[f64], u: &[f64], out: &mut [f64]) {
    match units {
        GainUnits::UnitInertia => mat_vec(m_rigid, u, out),
        GainUnits::Torque => out[..u.len()].copy_from_slice(u),
    }
}

/// The feed-forward row of this update and the link PID feedback into `out` (the common
/// start of the rigid and composite laws).
#[allow(clippy::too_many_arguments)]
fn feedforward_and_pid<'a>(
    table: &'a Option<Arc<FeedForward>>,
    model: &SlowModel,
    gains: &[LinkPid],
    units: GainUnits,
    st: &'a mut ControllerState,
    m: &Measurement,
    des: &[Sample],
    out: &mut [f64],
) -> FfRow<'a> {
    let dt = st.last_t.map_or(0.0, |t| m.t - t);
    st.last_t = Some(m.t);
    let row = ff_row(table, &mut st.ff, model, None, st.tick, m.t, des);
    link_pid(
        gains,
        units,
        row.m_rigid,
        m,
        des,
        dt,
        &mut st.integral,
        &mut st.u,
        out,
    );
    row
}

/// out = M u for a row-major n × n matrix (sums in column order, as nalgebra's gemv).
pub(crate) fn mat_vec(m: &[f64], u: &[f64], out: &mut [f64]) {
    let n = u.len();
    for i in 0..n {
        let mut v = 0.0;
        for j in 0..n {
            v += m[i * n + j] * u[j];
        }
        out[i] = v;
    }
}

/// Rigid computed-torque controller τ_c0 = ID_rigid(q_d, q̇_d, q̈_d) + PID(e) (thesis ch.4 eq.4–8).
#[derive(Debug, Clone)]
pub struct RigidController {
    /// The controller's internal model.
    pub model: SlowModel,
    /// Link PID gains per joint.
    pub gains: Vec<LinkPid>,
    /// Units of the link-PID gains.
    pub gain_units: GainUnits,
    /// Friction compensator (motor desired motion θ_d = q_d).
    pub comp: Option<Compensator>,
    /// Feed-forward table along the desired motion, if tabulated.
    pub ff: Option<Arc<FeedForward>>,
}

impl RigidController {
    /// With the controller's model and link PID gains per joint in `gain_units`.
    pub fn new(model: SlowModel, gains: Vec<LinkPid>, gain_units: GainUnits) -> RigidController {
        RigidController {
            model,
            gains,
            gain_units,
            comp: None,
            ff: None,
        }
    }
    /// Adds a friction compensator (motor desired motion θ_d = q_d).
    pub fn with_compensator(mut self, c: Compensator) -> Self {
        self.comp = Some(c);
        self
    }

    /// Torques into `out`.
    pub fn update(
        &self,
        st: &mut ControllerState,
        m: &Measurement,
        des: &[Sample],
        out: &mut [f64],
    ) {
        let row = feedforward_and_pid(
            &self.ff,
            &self.model,
            &self.gains,
            self.gain_units,
            st,
            m,
            des,
            out,
        );
        rigid_torque(&row, self.comp.as_ref(), m, des, out);
    }
}

/// out ← τ_c0 feed-forward + feedback (in `out`) + compensation (motor desired motion
/// θ_d = q_d): the torque of the rigid and swarm controllers.
pub(crate) fn rigid_torque(
    row: &FfRow,
    comp: Option<&Compensator>,
    m: &Measurement,
    des: &[Sample],
    out: &mut [f64],
) {
    for j in 0..des.len() {
        let c = comp.map_or(0.0, |c| c.torque(j, m, des[j].pos, des[j].vel));
        out[j] = row.tau_rigid[j] + out[j] + c;
    }
}

/// Fast-feedback gains of one compliant joint: τ_c,f = −K_P,f η − K_D,f η̇ (η in N·m,
/// K_P,f dimensionless, K_D,f in s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FastGains {
    /// K_P,f.
    pub kp: f64,
    /// K_D,f, s.
    pub kd: f64,
}

impl FastGains {
    /// The documented rule: keep K_P,f = `kp` and place the decoupled fast mode of each joint,
    /// η̈ + (k K_D,f / J) η̇ + k ((1 + K_P,f)/J + 1/D_jj) η = 0, at damping ratio ζ:
    /// K_D,f = 2 ζ ω_f J / k with ω_f² = k ((1 + K_P,f)/J + 1/D_jj).
    pub fn by_damping(k: f64, j: f64, d_jj: f64, kp: f64, zeta: f64) -> FastGains {
        let w = (k * ((1.0 + kp) / j + 1.0 / d_jj)).sqrt();
        FastGains {
            kp,
            kd: 2.0 * zeta * w * j / k,
        }
    }
}

/// Composite controller τ = τ_c0 + J K⁻¹ σ̈0 − K_P,f η − K_D,f η̇ (module docs; thesis ch.2 §4, ch.3 §4).
#[derive(Debug, Clone)]
pub struct CompositeController {
    /// The controller's internal model.
    pub model: SlowModel,
    /// Link PID gains per joint.
    pub gains: Vec<LinkPid>,
    /// Units of the link-PID gains.
    pub gain_units: GainUnits,
    /// Fast gains per joint (compliant joints).
    pub fast: Vec<Option<FastGains>>,
    /// Friction compensator (motor desired motion on the slow manifold).
    pub comp: Option<Compensator>,
    /// Feed-forward table along the desired motion, if tabulated.
    pub ff: Option<Arc<FeedForward>>,
}

impl CompositeController {
    /// Builds the controller and checks that the fast subsystem is Hurwitz at the samples
    /// `check_along` of the desired motion (each a full set of per-joint samples with its time).
    pub fn new(
        model: SlowModel,
        gains: Vec<LinkPid>,
        gain_units: GainUnits,
        fast: Vec<Option<FastGains>>,
        check_along: &[(f64, Vec<Sample>)],
    ) -> Result<CompositeController, ControllerError> {
        let c = CompositeController {
            model,
            gains,
            gain_units,
            fast,
            comp: None,
            ff: None,
        };
        for (t, des) in check_along {
            let q: Vec<f64> = des.iter().map(|s| s.pos).collect();
            if let Some((re, im)) = c.unstable_fast_eigenvalue(&q) {
                return Err(ControllerError::NotHurwitz { re, im, t: *t });
            }
        }
        Ok(c)
    }

    /// Adds a friction compensator (motor desired motion on the slow manifold,
    /// θ_d = q_d + K⁻¹ σ0).
    pub fn with_compensator(mut self, c: Compensator) -> Self {
        self.comp = Some(c);
        self
    }
    /// Default fast gains by [`FastGains::by_damping`] with K_P,f = `kp`, ζ = `zeta`, using
    /// the controller model's D_jj at configuration q.
    pub fn default_fast_gains(
        model: &SlowModel,
        q: &[f64],
        kp: f64,
        zeta: f64,
    ) -> Vec<Option<FastGains>> {
        let d = model.link_inertia(q);
        model
            .model()
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| {
                j.compliance.map(|c| {
                    FastGains::by_damping(c.stiffness, j.rotor_inertia(), d[(i, i)], kp, zeta)
                })
            })
            .collect()
    }

    /// The fast-subsystem state matrix A_f at configuration q (compliant joints only).
    pub fn fast_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        let m = self.model.model();
        let idx: Vec<usize> = (0..m.n_links())
            .filter(|&j| m.joints[j].is_compliant())
            .collect();
        let nm = idx.len();
        let d = self.model.link_inertia(q);
        let dinv = d
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(d.nrows(), d.ncols()));
        let mut a = DMatrix::zeros(2 * nm, 2 * nm);
        for r in 0..nm {
            a[(r, nm + r)] = 1.0;
            let jr = idx[r];
            let k = m.joints[jr].compliance.map_or(0.0, |c| c.stiffness);
            let jm = m.joints[jr].rotor_inertia();
            let g = self.fast[jr].unwrap_or(FastGains { kp: 0.0, kd: 0.0 });
            for cidx in 0..nm {
                let jc = idx[cidx];
                let mut stiff = k * dinv[(jr, jc)];
                if cidx == r {
                    stiff += k * (1.0 + g.kp) / jm;
                    a[(nm + r, nm + cidx)] = -k * g.kd / jm;
                }
                a[(nm + r, cidx)] = -stiff;
            }
        }
        a
    }

    fn unstable_fast_eigenvalue(&self, q: &[f64]) -> Option<(f64, f64)> {
        let a = self.fast_matrix(q);
        if a.nrows() == 0 {
            return None;
        }
        let ev = a.complex_eigenvalues();
        ev.iter().find(|e| e.re >= 0.0).map(|e| (e.re, e.im))
    }

    /// Torques into `out`.
    pub fn update(
        &self,
        st: &mut ControllerState,
        m: &Measurement,
        des: &[Sample],
        out: &mut [f64],
    ) {
        let row = feedforward_and_pid(
            &self.ff,
            &self.model,
            &self.gains,
            self.gain_units,
            st,
            m,
            des,
            out,
        );
        let model = self.model.model();
        for j in 0..des.len() {
            let mut tau = row.tau_rigid[j] + out[j];
            let (mut th, mut thd) = (des[j].pos, des[j].vel);
            if let Some(c) = model.joints[j].compliance {
                th += row.sigma[j] / c.stiffness;
                thd += row.sigma_dot[j] / c.stiffness;
            }
            if let Some(c) = self.comp.as_ref() {
                tau += c.torque(j, m, th, thd);
            }
            if let (Some(c), Some(g)) = (model.joints[j].compliance, self.fast[j]) {
                let k = c.stiffness;
                let jm = model.joints[j].rotor_inertia();
                tau += jm / k * row.sigma_ddot[j];
                let eta = k * (m.q_motor[j] - m.q_link[j]) - row.sigma[j];
                let eta_d = k * (m.v_motor[j] - m.v_link[j]) - row.sigma_dot[j];
                tau -= g.kp * eta + g.kd * eta_d;
            }
            out[j] = tau;
        }
    }
}
