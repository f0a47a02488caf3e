//! Piezo controllers of the FE transient and the hub manoeuvre (thesis ch.5).
//!
//! The plant is the FE beam of [`PiezoBeam`], M q̈ + C q̇ + K q = K_a f V(t) + e_θ τ_h(t)
//! (τ_h: hub torque, hub mount only), with the collocated strain ε = sᵀ q. Control laws
//! ([`ControlLaw`], all with an optional loop delay τ_d and the amplifier limit
//! V = sat_{±V_max}(u)):
//!
//! ```text
//! proportional (P)   u = −K_c ε(t − τ_d)                         (thesis ch.5, K_c > 0 stiffens)
//! strain rate        u = −K_r ε̇(t − τ_d)                         (velocity feedback, dissipative)
//! PPF                ξ̈ + 2 ζ_f ω_f ξ̇ + ω_f² ξ = ω_f² ε(t − τ_d),  u = +g ξ
//! ```
//!
//! PPF is the positive position feedback of Goh & Caughey (1985) and Fanson & Caughey (1990,
//! AIAA J. 28(4)): a second-order filter tuned to a structural mode (ω_f), driven by the sensed
//! position (strain), fed back with the sign opposite to P control, so that statically it
//! softens (K − g K_a f sᵀ) and the loop is stable for g < g_crit = 1 / Σ_i b_i c_i/ω_i²
//! (= 1/(sᵀ K⁻¹ K_a f), [`ppf_static_limit`]); near ω_f the filter lags by ≈ 90° and its output
//! acts as damping. Default ζ_f = 0.3 ([`PPF_ZETA_DEFAULT`]): Fanson & Caughey's experiments
//! used filter damping of the order of 0.1–0.5 and the usual tuning rules (e.g. the H∞/equal-
//! peak tuning of PPF) give ζ_f ≈ 0.2–0.5 for the modest gains of a bonded patch; 0.3 is a
//! mid-range choice, a CLI option of `flexarm piezo gains`.
//!
//! Integration ([`simulate`]): Newmark average acceleration (γ = ½, β = ¼, no numerical
//! damping) on the augmented coordinates [q; ξ] (the PPF filter gets the same rule). The
//! voltage is a scalar unknown of each step: with Lᵀ the Newmark matrix M + Δt/2 C + Δt²/4 K,
//! a_{n+1} = a* + V z, z = L⁻¹ K_a f, so the control input is affine in V, u = u₀ + u₁ V, and
//! V = sat(u₀ + u₁ V) has the unique solution V = clamp(u₀/(1 − u₁), ±V_max) (for u₁ < 1):
//! without delay the loop is exactly implicit, saturation included. With τ_d > 0 the sensor
//! sample of d = round(τ_d/Δt) steps earlier drives u (P, rate) or the filter input (PPF),
//! from a ring buffer allocated once; before the first sample the input is 0. The time loop is
//! allocation-free.
//!
//! Hub manoeuvre ([`Manoeuvre`], thesis ch.5): a bang-bang hub torque ±τ₀ turning the hub by θ_f in
//! T (τ₀ = 4 θ_f J_tot/T², J_tot = M_θθ: the rigid-body inertia of hub, beam, patch and tip
//! mass, so the rigid-body angle (e_θᵀ M q)/M_θθ, whose equation is exactly J_tot ψ̈ = τ_h
//! because K e_θ = 0 and the patch moment is internal, reaches θ_f at T with zero rate). At the
//! torque switch the acceleration is re-solved from the new torque (a discontinuous force
//! restarts Newmark at that node). At T the hub is locked (θ̇ = 0 imposed by an impulsive hub
//! torque): the elastic generalized momentum M_wθ θ̇ + M_ww ẇ is conserved, so
//! ẇ⁺ = ẇ⁻ + M_ww⁻¹ M_wθ θ̇⁻, and the beam continues as a cantilever clamped to the locked hub
//! (M_ww, K_ww: clamped beam with its patch and tip mass).

use super::{ModalModel, Mount, PiezoBeam, PiezoError};
use crate::dynamics::beam::fe::generalized_symmetric_eigen;
use nalgebra::{DMatrix, DVector, LU};

/// Default PPF filter damping ratio ζ_f (module docs).
pub const PPF_ZETA_DEFAULT: f64 = 0.3;

/// The feedback law (module docs for the equations). Gains in V per unit strain (K_c, g) and
/// V·s per unit strain (K_r); ω_f in rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlLaw {
    /// V = 0.
    Off,
    /// u = −K_c ε(t − τ_d).
    Proportional {
        /// K_c, V per unit strain.
        k_c: f64,
    },
    /// u = −K_r ε̇(t − τ_d).
    StrainRate {
        /// K_r, V·s per unit strain.
        k_r: f64,
    },
    /// u = −K_c ε(t − τ_d) − K_r ε̇(t − τ_d).
    ProportionalRate {
        /// K_c, V per unit strain.
        k_c: f64,
        /// K_r, V·s per unit strain.
        k_r: f64,
    },
    /// Positive position feedback: ξ̈ + 2ζ_f ω_f ξ̇ + ω_f² ξ = ω_f² ε(t − τ_d), u = +g ξ.
    Ppf {
        /// g, V per unit strain (> 0: softening, the PPF sign).
        g: f64,
        /// Filter frequency ω_f, rad/s.
        omega_f: f64,
        /// Filter damping ratio ζ_f.
        zeta_f: f64,
    },
}

impl ControlLaw {
    /// Short name for tables: `off`, `p`, `rate`, `p+rate`, `ppf`.
    pub fn name(&self) -> &'static str {
        match self {
            ControlLaw::Off => "off",
            ControlLaw::Proportional { .. } => "p",
            ControlLaw::StrainRate { .. } => "rate",
            ControlLaw::ProportionalRate { .. } => "p+rate",
            ControlLaw::Ppf { .. } => "ppf",
        }
    }

    /// The law's main gain (K_c, K_r or g; 0 when off).
    pub fn gain(&self) -> f64 {
        match *self {
            ControlLaw::Off => 0.0,
            ControlLaw::Proportional { k_c } => k_c,
            ControlLaw::StrainRate { k_r } => k_r,
            ControlLaw::ProportionalRate { k_c, .. } => k_c,
            ControlLaw::Ppf { g, .. } => g,
        }
    }
}

/// A controller of the patch: law, loop delay τ_d (s) and voltage limit V_max (V, infinite:
/// none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiezoControl {
    /// The law.
    pub law: ControlLaw,
    /// Loop delay τ_d, s (rounded to whole time steps).
    pub delay_s: f64,
    /// Voltage limit, V.
    pub v_max: f64,
}

impl PiezoControl {
    /// No control.
    pub fn off() -> PiezoControl {
        PiezoControl {
            law: ControlLaw::Off,
            delay_s: 0.0,
            v_max: f64::INFINITY,
        }
    }

    /// Checks the numbers; errors name the parameter and value.
    pub fn validate(&self) -> Result<(), PiezoError> {
        let bad = |w: &str, v: f64, why: &str| PiezoError::Invalid {
            what: w.into(),
            value: v,
            why: why.into(),
        };
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0) {
            return Err(bad("delay_s", self.delay_s, "must be finite and ≥ 0"));
        }
        if self.v_max.is_nan() || self.v_max <= 0.0 {
            return Err(bad("v_max", self.v_max, "must be > 0 (inf: no limit)"));
        }
        let gains: &[(&str, f64)] = match &self.law {
            ControlLaw::Off => &[],
            ControlLaw::Proportional { k_c } => &[("k_c", *k_c)],
            ControlLaw::StrainRate { k_r } => &[("k_r", *k_r)],
            ControlLaw::ProportionalRate { k_c, k_r } => &[("k_c", *k_c), ("k_r", *k_r)],
            ControlLaw::Ppf { g, .. } => &[("g_ppf", *g)],
        };
        for &(w, v) in gains {
            if !v.is_finite() {
                return Err(bad(w, v, "must be finite"));
            }
        }
        if let ControlLaw::Ppf {
            omega_f, zeta_f, ..
        } = self.law
        {
            if !(omega_f.is_finite() && omega_f > 0.0) {
                return Err(bad("omega_f", omega_f, "must be finite and > 0"));
            }
            if !(zeta_f.is_finite() && zeta_f >= 0.0) {
                return Err(bad("zeta_f", zeta_f, "must be finite and ≥ 0"));
            }
        }
        Ok(())
    }
}

impl ControlLaw {
    /// The law u = −K_c ε − K_r ε̇ of the given gains (V per unit strain, V·s per unit
    /// strain): [`ControlLaw::Off`], P, strain rate or both, by which gains are non-zero.
    pub fn from_gains(k_c: f64, k_r: f64) -> ControlLaw {
        match (k_c != 0.0, k_r != 0.0) {
            (false, false) => ControlLaw::Off,
            (true, false) => ControlLaw::Proportional { k_c },
            (false, true) => ControlLaw::StrainRate { k_r },
            (true, true) => ControlLaw::ProportionalRate { k_c, k_r },
        }
    }
}

/// Bang-bang hub torque: +τ₀ on [0, t_s), −τ₀ on [t_s, t_lock), then the hub is locked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Manoeuvre {
    /// τ₀, N·m.
    pub torque_n_m: f64,
    /// Switch time t_s, s.
    pub switch_s: f64,
    /// Lock time, s (the torque ends there).
    pub lock_s: f64,
}

impl Manoeuvre {
    /// The rest-to-rest bang-bang manoeuvre of the rigid-body angle by `angle_rad` in
    /// `duration_s` (half accelerating, half decelerating): τ₀ = 4 θ_f J_tot / T² with
    /// J_tot = M_θθ of the hub model (module docs). Errors for a clamped beam.
    pub fn bang_bang(
        pb: &PiezoBeam,
        angle_rad: f64,
        duration_s: f64,
    ) -> Result<Manoeuvre, PiezoError> {
        if !matches!(pb.mount, Mount::Hub { .. }) {
            return Err(PiezoError::Invalid {
                what: "mount".into(),
                value: 0.0,
                why: "the hub manoeuvre needs the hub mount".into(),
            });
        }
        if !(duration_s.is_finite() && duration_s > 0.0 && angle_rad.is_finite()) {
            return Err(PiezoError::Invalid {
                what: "manoeuvre duration_s".into(),
                value: duration_s,
                why: "must be finite and > 0 (and the angle finite)".into(),
            });
        }
        let j = pb.fe.mass_matrix()[(0, 0)];
        Ok(Manoeuvre {
            torque_n_m: 4.0 * angle_rad * j / (duration_s * duration_s),
            switch_s: duration_s / 2.0,
            lock_s: duration_s,
        })
    }
}

/// Initial state of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Initial {
    /// At rest, undeformed.
    Rest,
    /// At rest in the static shape of a tip load with this tip deflection, m
    /// ([`initial_shape`]); filter at rest.
    TipDeflection(f64),
    /// Given FE coordinates and velocities (dof order of the model) and PPF filter state.
    State {
        /// q(0).
        q: DVector<f64>,
        /// q̇(0).
        v: DVector<f64>,
        /// ξ(0), strain (ignored without PPF).
        xi: f64,
        /// ξ̇(0), 1/s.
        xi_dot: f64,
    },
}

/// Settings of a run of [`simulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Time step, s.
    pub dt_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Modal damping ratio of every FE mode of each phase (0: none).
    pub zeta: f64,
    /// Initial state.
    pub initial: Initial,
    /// Hub manoeuvre (hub mount only).
    pub manoeuvre: Option<Manoeuvre>,
}

/// A recorded run.
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Elastic tip deflection w(l_b, t) in the hub frame, m.
    pub tip: Vec<f64>,
    /// Applied voltage, V.
    pub volt: Vec<f64>,
    /// Hub angle θ, rad (0 for the clamped mount).
    pub hub_angle: Vec<f64>,
    /// Rigid-body angle (e_θᵀ M q)/M_θθ while the hub is free, θ after the lock, rad.
    pub rigid_angle: Vec<f64>,
    /// Mechanical energy ½ q̇ᵀ M q̇ + ½ qᵀ K q of the current phase's structure, J.
    pub energy: Vec<f64>,
    /// pᵀ q(t) of the probe row, if one was given (restricted to the elastic dofs after a
    /// lock).
    pub probe: Vec<f64>,
    /// Time at which |w_tip| exceeded max(1e4 |w_tip(0)|, l_b) or became non-finite.
    pub diverged_at_s: Option<f64>,
    /// Sample index at which the hub was locked, if it was.
    pub lock_index: Option<usize>,
}

impl Record {
    /// RMS of w_tip over the samples with t ∈ [t0, t1], m.
    pub fn rms(&self, t0: f64, t1: f64) -> f64 {
        rms_window(&self.t, &self.tip, t0, t1)
    }
}

/// RMS of y over the samples with t ∈ [t0, t1] (0 when there are none).
pub fn rms_window(t: &[f64], y: &[f64], t0: f64, t1: f64) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (ti, yi) in t.iter().zip(y) {
        if *ti >= t0 - 1e-12 && *ti <= t1 + 1e-12 {
            s += yi * yi;
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

/// (q0, eigenvalues ω², mass-normalized eigenvectors Φ) of [`initial_shape`].
pub type InitialShape = (DVector<f64>, Vec<f64>, DMatrix<f64>);

/// Static elastic deflection shape under a tip load, scaled to tip deflection `w0` (m):
/// q0 = Σ_j φ_j (φ_jᵀ t)/ω_j² over the elastic modes (a pseudo-inverse K⁺ t, so that it also
/// serves the free hub, whose K is singular), and the modal decomposition (ω², Φ) it used.
pub fn initial_shape(pb: &PiezoBeam, w0: f64) -> Result<InitialShape, PiezoError> {
    let (lam, phi) = generalized_symmetric_eigen(pb.fe.mass_matrix(), pb.fe.stiffness_matrix())?;
    // The free hub has exactly one rigid-body mode (the hub rotation, ω² = 0 up to round-off,
    // first in the ascending order); the clamped beam none. Skip it by count, not by a
    // threshold on ω²/ω²_max: on a fine mesh the first elastic ω² is itself below 1e-9 ω²_max.
    let rigid = match pb.mount {
        Mount::Clamped => 0,
        Mount::Hub { .. } => 1,
    };
    let mut q = DVector::zeros(pb.fe.dofs());
    for (j, &l) in lam.iter().enumerate().skip(rigid) {
        let col = phi.column(j);
        q.axpy(col.dot(&pb.tip) / l, &col, 1.0);
    }
    let scale = w0 / pb.tip.dot(&q);
    Ok((q * scale, lam, phi))
}

/// Structure-and-filter matrices of one phase (free hub, or locked/clamped).
struct Phase {
    /// Structural dofs n (the filter, if any, is coordinate n).
    n: usize,
    m: DMatrix<f64>,
    c: DMatrix<f64>,
    k: DMatrix<f64>,
    m_lu: LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    lhs_lu: LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    /// K_a f (augmented, 0 in the filter row).
    fa: DVector<f64>,
    /// L⁻¹ K_a f.
    z: DVector<f64>,
    /// Hub torque direction e_θ (zero vector when locked / clamped).
    ext: DVector<f64>,
    s: DVector<f64>,
    tip: DVector<f64>,
    probe: Option<DVector<f64>>,
    /// Control input u = obs_qᵀ q + obs_vᵀ q̇ (+ the delayed part), augmented.
    obs_q: DVector<f64>,
    obs_v: DVector<f64>,
    /// u₁ of the module docs.
    u1: f64,
}

/// Newmark state of one phase, allocated once.
struct State {
    q: DVector<f64>,
    v: DVector<f64>,
    a: DVector<f64>,
    rhs: DVector<f64>,
    tmp: DVector<f64>,
}

impl State {
    fn new(n: usize) -> State {
        State {
            q: DVector::zeros(n),
            v: DVector::zeros(n),
            a: DVector::zeros(n),
            rhs: DVector::zeros(n),
            tmp: DVector::zeros(n),
        }
    }
}

fn modal_damping(
    m: &DMatrix<f64>,
    k: &DMatrix<f64>,
    zeta: f64,
) -> Result<DMatrix<f64>, PiezoError> {
    let n = m.nrows();
    if zeta <= 0.0 {
        return Ok(DMatrix::zeros(n, n));
    }
    let (lam, phi) = generalized_symmetric_eigen(m, k)?;
    let mphi = m * &phi;
    let d = DVector::from_iterator(n, lam.iter().map(|l| 2.0 * zeta * l.max(0.0).sqrt()));
    Ok(&mphi * DMatrix::from_diagonal(&d) * mphi.transpose())
}

#[allow(clippy::too_many_arguments)]
fn build_phase(
    m: DMatrix<f64>,
    k: DMatrix<f64>,
    fa: &DVector<f64>,
    s: &DVector<f64>,
    tip: &DVector<f64>,
    ext: Option<usize>,
    probe: Option<DVector<f64>>,
    zeta: f64,
    ctl: &PiezoControl,
    delayed: bool,
    dt: f64,
) -> Result<Phase, PiezoError> {
    let n = m.nrows();
    let c = modal_damping(&m, &k, zeta)?;
    let ppf = matches!(ctl.law, ControlLaw::Ppf { .. });
    let nn = n + usize::from(ppf);
    let mut ma = DMatrix::zeros(nn, nn);
    let mut ca = DMatrix::zeros(nn, nn);
    let mut ka = DMatrix::zeros(nn, nn);
    ma.view_mut((0, 0), (n, n)).copy_from(&m);
    ca.view_mut((0, 0), (n, n)).copy_from(&c);
    ka.view_mut((0, 0), (n, n)).copy_from(&k);
    let mut obs_q = DVector::zeros(nn);
    let mut obs_v = DVector::zeros(nn);
    match ctl.law {
        ControlLaw::Off => {}
        ControlLaw::Proportional { k_c } => {
            if !delayed {
                obs_q.rows_mut(0, n).axpy(-k_c, s, 0.0);
            }
        }
        ControlLaw::StrainRate { k_r } => {
            if !delayed {
                obs_v.rows_mut(0, n).axpy(-k_r, s, 0.0);
            }
        }
        ControlLaw::ProportionalRate { k_c, k_r } => {
            if !delayed {
                obs_q.rows_mut(0, n).axpy(-k_c, s, 0.0);
                obs_v.rows_mut(0, n).axpy(-k_r, s, 0.0);
            }
        }
        ControlLaw::Ppf { g, omega_f, zeta_f } => {
            ma[(n, n)] = 1.0;
            ca[(n, n)] = 2.0 * zeta_f * omega_f;
            ka[(n, n)] = omega_f * omega_f;
            if !delayed {
                for j in 0..n {
                    ka[(n, j)] = -omega_f * omega_f * s[j];
                }
            }
            obs_q[n] = g;
        }
    }
    let lhs = &ma + &ca * (dt / 2.0) + &ka * (dt * dt / 4.0);
    let lhs_lu = lhs.lu();
    let m_lu = ma.clone().lu();
    let mut fav = DVector::zeros(nn);
    fav.rows_mut(0, n).copy_from(fa);
    let z = lhs_lu
        .solve(&fav)
        .ok_or_else(|| PiezoError::Output("singular Newmark matrix".into()))?;
    if m_lu.solve(&fav).is_none() {
        return Err(PiezoError::Output("singular mass matrix".into()));
    }
    let u1 = obs_q.dot(&z) * dt * dt / 4.0 + obs_v.dot(&z) * dt / 2.0;
    if u1 >= 1.0 {
        return Err(PiezoError::Invalid {
            what: "time step dt_s".into(),
            value: dt,
            why: format!(
                "the implicit loop V = sat(u₀ + u₁ V) has u₁ = {u1} ≥ 1 (no unique voltage): \
                 reduce the gain or the step"
            ),
        });
    }
    let mut extv = DVector::zeros(nn);
    if let Some(i) = ext {
        extv[i] = 1.0;
    }
    Ok(Phase {
        n,
        m: ma,
        c: ca,
        k: ka,
        m_lu,
        lhs_lu,
        fa: fav,
        z,
        ext: extv,
        s: s.clone(),
        tip: tip.clone(),
        probe,
        obs_q,
        obs_v,
        u1,
    })
}

/// Strain and strain rate of a state (structural part).
fn sense(ph: &Phase, st: &State) -> (f64, f64) {
    let n = ph.n;
    (ph.s.dot(&st.q.rows(0, n)), ph.s.dot(&st.v.rows(0, n)))
}

/// a = M⁻¹ (e_θ τ + K_a f V − C q̇ − K q) (+ the filter's delayed input).
fn accel(ph: &Phase, st: &mut State, torque: f64, volt: f64, filter_in: f64) {
    st.a.copy_from(&ph.fa);
    st.a *= volt;
    st.a.axpy(torque, &ph.ext, 1.0);
    st.a.gemv(-1.0, &ph.c, &st.v, 1.0);
    st.a.gemv(-1.0, &ph.k, &st.q, 1.0);
    if st.a.len() > ph.n {
        st.a[ph.n] += filter_in;
    }
    ph.m_lu.solve_mut(&mut st.a);
}

/// Voltage of the undelayed law at the current state (events, start).
fn volt_now(ph: &Phase, st: &State, delayed_u: f64, v_max: f64) -> f64 {
    (ph.obs_q.dot(&st.q) + ph.obs_v.dot(&st.v) + delayed_u).clamp(-v_max, v_max)
}

fn energy(ph: &Phase, st: &mut State) -> f64 {
    let n = ph.n;
    let mut tmp = st.tmp.rows_mut(0, n);
    tmp.gemv(1.0, &ph.m.view((0, 0), (n, n)), &st.v.rows(0, n), 0.0);
    let kin = 0.5 * st.v.rows(0, n).dot(&tmp);
    tmp.gemv(1.0, &ph.k.view((0, 0), (n, n)), &st.q.rows(0, n), 0.0);
    kin + 0.5 * st.q.rows(0, n).dot(&tmp)
}

/// Runs the FE transient under `ctl` (module docs), optionally through a hub manoeuvre;
/// records a probe row pᵀ q (dof order of the model; e.g. M φ_j for the modal coordinate j).
/// Allocation-free inside the time loop. A diverging run stops and reports when.
pub fn simulate(
    pb: &PiezoBeam,
    ctl: &PiezoControl,
    spec: &RunSpec,
    probe: Option<&DVector<f64>>,
) -> Result<Record, PiezoError> {
    ctl.validate()?;
    let bad = |w: &str, v: f64, why: &str| PiezoError::Invalid {
        what: w.into(),
        value: v,
        why: why.into(),
    };
    let dt = spec.dt_s;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(bad("dt_s", dt, "must be finite and > 0"));
    }
    if !(spec.duration_s.is_finite() && spec.duration_s > 0.0) {
        return Err(bad("duration_s", spec.duration_s, "must be finite and > 0"));
    }
    if !(spec.zeta.is_finite() && spec.zeta >= 0.0) {
        return Err(bad("zeta", spec.zeta, "must be finite and ≥ 0"));
    }
    let hub = matches!(pb.mount, Mount::Hub { .. });
    let on_grid = |w: &str, t: f64| -> Result<usize, PiezoError> {
        let k = (t / dt).round();
        if !(t.is_finite() && t > 0.0) || (t / dt - k).abs() > 1e-6 {
            return Err(bad(
                w,
                t,
                &format!("must be > 0 and a multiple of dt = {dt} s"),
            ));
        }
        Ok(k as usize)
    };
    let (switch_step, lock_step, torque) = match &spec.manoeuvre {
        None => (usize::MAX, usize::MAX, 0.0),
        Some(mv) => {
            if !hub {
                return Err(bad("manoeuvre", mv.torque_n_m, "needs the hub mount"));
            }
            if !mv.torque_n_m.is_finite() {
                return Err(bad("manoeuvre torque_n_m", mv.torque_n_m, "must be finite"));
            }
            let ss = on_grid("manoeuvre switch_s", mv.switch_s)?;
            let ls = on_grid("manoeuvre lock_s", mv.lock_s)?;
            if ls < ss {
                return Err(bad("manoeuvre lock_s", mv.lock_s, "must be ≥ switch_s"));
            }
            (ss, ls, mv.torque_n_m)
        }
    };
    let steps = (spec.duration_s / dt).round() as usize;
    let d = (ctl.delay_s / dt).round() as usize;
    let delayed = d > 0;
    let n = pb.fe.dofs();
    let fa = &pb.f * pb.ka;
    if let Some(p) = probe
        && p.len() != n
    {
        return Err(bad("probe length", p.len() as f64, &format!("must be {n}")));
    }
    let free = build_phase(
        pb.fe.mass_matrix().clone(),
        pb.fe.stiffness_matrix().clone(),
        &fa,
        &pb.s,
        &pb.tip,
        hub.then_some(0),
        probe.cloned(),
        spec.zeta,
        ctl,
        delayed,
        dt,
    )?;
    // The locked phase: hub dof removed (only built if the hub is locked within the run).
    let (locked, lock_r) = if hub && lock_step <= steps {
        let sub = |v: &DVector<f64>| v.rows(1, n - 1).into_owned();
        let m = pb.fe.mass_matrix();
        let mww = m.view((1, 1), (n - 1, n - 1)).into_owned();
        let kww = pb
            .fe
            .stiffness_matrix()
            .view((1, 1), (n - 1, n - 1))
            .into_owned();
        let r = mww
            .clone()
            .lu()
            .solve(&m.view((1, 0), (n - 1, 1)).into_owned())
            .ok_or_else(|| PiezoError::Output("singular clamped mass matrix".into()))?;
        let ph = build_phase(
            mww,
            kww,
            &sub(&fa),
            &sub(&pb.s),
            &sub(&pb.tip),
            None,
            probe.map(sub),
            spec.zeta,
            ctl,
            delayed,
            dt,
        )?;
        (Some(ph), r.column(0).into_owned())
    } else {
        (None, DVector::zeros(0))
    };
    let ppf = match ctl.law {
        ControlLaw::Ppf { omega_f, .. } => Some(omega_f),
        _ => None,
    };
    let mut st_free = State::new(free.m.nrows());
    let mut st_lock = State::new(locked.as_ref().map_or(0, |p| p.m.nrows()));
    match &spec.initial {
        Initial::Rest => {}
        Initial::TipDeflection(w0) => {
            let (q0, _, _) = initial_shape(pb, *w0)?;
            st_free.q.rows_mut(0, n).copy_from(&q0);
        }
        Initial::State { q, v, xi, xi_dot } => {
            if q.len() != n || v.len() != n {
                return Err(bad(
                    "initial state length",
                    q.len() as f64,
                    &format!("must be {n}"),
                ));
            }
            st_free.q.rows_mut(0, n).copy_from(q);
            st_free.v.rows_mut(0, n).copy_from(v);
            if ppf.is_some() {
                st_free.q[n] = *xi;
                st_free.v[n] = *xi_dot;
            }
        }
    }
    let w0 = pb.tip.dot(&st_free.q.rows(0, n));
    let limit = (1e4 * w0.abs()).max(pb.beam.length_m);
    let mut out = Record {
        t: Vec::with_capacity(steps + 1),
        tip: Vec::with_capacity(steps + 1),
        volt: Vec::with_capacity(steps + 1),
        hub_angle: Vec::with_capacity(steps + 1),
        rigid_angle: Vec::with_capacity(steps + 1),
        energy: Vec::with_capacity(steps + 1),
        probe: Vec::with_capacity(if probe.is_some() { steps + 1 } else { 0 }),
        diverged_at_s: None,
        lock_index: None,
    };
    // Delayed laws: ring of the last d sensor samples; the control input they give.
    let mut ring: Vec<Option<(f64, f64)>> = vec![None; d.max(1)];
    let mut head = 0usize;
    let delayed_input = |sample: Option<(f64, f64)>| -> (f64, f64) {
        // (part of u, filter forcing ω_f² ε)
        let Some((e, ed)) = sample else {
            return (0.0, 0.0);
        };
        match ctl.law {
            ControlLaw::Off => (0.0, 0.0),
            ControlLaw::Proportional { k_c } => (-k_c * e, 0.0),
            ControlLaw::StrainRate { k_r } => (-k_r * ed, 0.0),
            ControlLaw::ProportionalRate { k_c, k_r } => (-k_c * e - k_r * ed, 0.0),
            ControlLaw::Ppf { omega_f, .. } => (0.0, omega_f * omega_f * e),
        }
    };
    let (mut u_del, mut f_in) = (0.0, 0.0);
    let torque_after = |j: usize| -> f64 {
        // τ on (t_j, t_{j+1}).
        if j < switch_step {
            torque
        } else if j < lock_step {
            -torque
        } else {
            0.0
        }
    };
    let mut is_locked = false;
    let mut theta_lock = 0.0;
    let mth = if hub {
        pb.fe.mass_matrix()[(0, 0)]
    } else {
        1.0
    };
    let mrow: DVector<f64> = if hub {
        pb.fe.mass_matrix().row(0).transpose()
    } else {
        DVector::zeros(n)
    };
    let mut volt = if delayed {
        0.0
    } else {
        volt_now(&free, &st_free, 0.0, ctl.v_max)
    };
    accel(&free, &mut st_free, torque_after(0), volt, 0.0);
    for step in 0..=steps {
        let t = step as f64 * dt;
        let (ph, st) = if is_locked {
            (locked.as_ref().expect("locked phase"), &mut st_lock)
        } else {
            (&free, &mut st_free)
        };
        let tipw = ph.tip.dot(&st.q.rows(0, ph.n));
        let e = energy(ph, st);
        out.t.push(t);
        out.tip.push(tipw);
        out.volt.push(volt);
        if is_locked {
            out.hub_angle.push(theta_lock);
            out.rigid_angle.push(theta_lock);
        } else if hub {
            out.hub_angle.push(st.q[0]);
            out.rigid_angle.push(mrow.dot(&st.q.rows(0, n)) / mth);
        } else {
            out.hub_angle.push(0.0);
            out.rigid_angle.push(0.0);
        }
        out.energy.push(e);
        if let Some(p) = &ph.probe {
            out.probe.push(p.dot(&st.q.rows(0, ph.n)));
        }
        if !tipw.is_finite() || tipw.abs() > limit || !e.is_finite() {
            out.diverged_at_s = Some(t);
            break;
        }
        if step == steps {
            break;
        }
        if delayed {
            ring[head] = Some(sense(ph, st));
            head = (head + 1) % d;
            (u_del, f_in) = delayed_input(ring[head]);
        }
        // rhs = e_θ τ − C (v + Δt/2 a) − K (q + Δt v + Δt²/4 a) (+ filter input), a* = L⁻¹ rhs.
        st.tmp.copy_from(&st.v);
        st.tmp.axpy(dt / 2.0, &st.a, 1.0);
        st.rhs.gemv(-1.0, &ph.c, &st.tmp, 0.0);
        st.tmp.copy_from(&st.q);
        st.tmp.axpy(dt, &st.v, 1.0);
        st.tmp.axpy(dt * dt / 4.0, &st.a, 1.0);
        st.rhs.gemv(-1.0, &ph.k, &st.tmp, 1.0);
        st.rhs.axpy(torque_after(step), &ph.ext, 1.0);
        if ppf.is_some() {
            st.rhs[ph.n] += f_in;
        }
        ph.lhs_lu.solve_mut(&mut st.rhs);
        // u₀ at V = 0: predicted q = tmp + Δt²/4 a*, q̇ = v + Δt/2 (a + a*).
        let u0 = ph.obs_q.dot(&st.tmp)
            + dt * dt / 4.0 * ph.obs_q.dot(&st.rhs)
            + ph.obs_v.dot(&st.v)
            + dt / 2.0 * (ph.obs_v.dot(&st.a) + ph.obs_v.dot(&st.rhs))
            + u_del;
        volt = match ctl.law {
            ControlLaw::Off => 0.0,
            _ => (u0 / (1.0 - ph.u1)).clamp(-ctl.v_max, ctl.v_max),
        };
        st.rhs.axpy(volt, &ph.z, 1.0); // a_{n+1}
        st.q.axpy(dt, &st.v, 1.0);
        st.q.axpy(dt * dt / 4.0, &st.a, 1.0);
        st.q.axpy(dt * dt / 4.0, &st.rhs, 1.0);
        st.v.axpy(dt / 2.0, &st.a, 1.0);
        st.v.axpy(dt / 2.0, &st.rhs, 1.0);
        std::mem::swap(&mut st.a, &mut st.rhs);
        let j = step + 1;
        if j == lock_step && !is_locked {
            if let Some(lp) = locked.as_ref() {
                // Impulsive lock: θ̇ → 0, elastic momentum conserved (module docs).
                theta_lock = st_free.q[0];
                let thd = st_free.v[0];
                let nl = lp.m.nrows();
                st_lock.q.rows_mut(0, nl).copy_from(&st_free.q.rows(1, nl));
                st_lock.v.rows_mut(0, nl).copy_from(&st_free.v.rows(1, nl));
                st_lock.v.rows_mut(0, n - 1).axpy(thd, &lock_r, 1.0);
                is_locked = true;
                out.lock_index = Some(j);
                if !delayed {
                    volt = volt_now(lp, &st_lock, 0.0, ctl.v_max);
                }
                accel(lp, &mut st_lock, 0.0, volt, f_in);
            }
        } else if j == switch_step {
            if !delayed {
                volt = volt_now(&free, &st_free, 0.0, ctl.v_max);
            }
            accel(&free, &mut st_free, torque_after(j), volt, f_in);
        }
    }
    Ok(out)
}

/// State matrix of the modal closed loop under undelayed, unsaturated PPF: x = [q_1..q_m,
/// q̇_1..q̇_m, ξ, ξ̇] with q̈_i + 2ζω_i q̇_i + ω_i² q_i = b_i g ξ and
/// ξ̈ + 2ζ_f ω_f ξ̇ + ω_f² ξ = ω_f² Σ c_j q_j.
pub fn ppf_state_matrix(model: &ModalModel, g: f64, omega_f: f64, zeta_f: f64) -> DMatrix<f64> {
    let (a0, _) = model.state_space();
    let m = model.omega.len();
    let mut a = DMatrix::zeros(2 * m + 2, 2 * m + 2);
    a.view_mut((0, 0), (2 * m, 2 * m)).copy_from(&a0);
    for i in 0..m {
        a[(m + i, 2 * m)] = model.b[i] * g;
        a[(2 * m + 1, i)] = omega_f * omega_f * model.c[i];
    }
    a[(2 * m, 2 * m + 1)] = 1.0;
    a[(2 * m + 1, 2 * m)] = -omega_f * omega_f;
    a[(2 * m + 1, 2 * m + 1)] = -2.0 * zeta_f * omega_f;
    a
}

/// Static stability limit of PPF (and of softening P control, K_c = −g): the loop's static
/// stiffness K − g K_a f sᵀ loses definiteness at g_crit = 1/G(0), G(0) = Σ_i b_i c_i/ω_i²
/// (= sᵀ K⁻¹ K_a f when all modes are kept). Infinite when G(0) ≤ 0.
pub fn ppf_static_limit(model: &ModalModel) -> f64 {
    let g0: f64 = (0..model.omega.len())
        .map(|i| model.b[i] * model.c[i] / (model.omega[i] * model.omega[i]))
        .sum();
    if g0 > 0.0 { 1.0 / g0 } else { f64::INFINITY }
}

#[cfg(test)]
#[path = "control_tests.rs"]
mod tests;

/// Roots of the delayed PPF loop's characteristic function
/// F(s) = 1 − g e^{−sτ} H(s) Σ_j b_j c_j/p_j(s), H(s) = ω_f²/(s² + 2ζ_f ω_f s + ω_f²),
/// p_j(s) = s² + 2ζω_j s + ω_j², continued by Newton's method in τ (40 steps) from the
/// undelayed closed-loop eigenvalues of [`ppf_state_matrix`] (upper half plane, sorted by
/// frequency); None for a root whose continuation did not converge.
pub fn ppf_delayed_roots(
    model: &ModalModel,
    g: f64,
    omega_f: f64,
    zeta_f: f64,
    delay_s: f64,
) -> Vec<Option<nalgebra::Complex<f64>>> {
    type C = nalgebra::Complex<f64>;
    let f = |s: C, tau: f64| -> C {
        let h = C::new(omega_f * omega_f, 0.0)
            / (s * s + s * (2.0 * zeta_f * omega_f) + omega_f * omega_f);
        let mut gs = C::new(0.0, 0.0);
        for j in 0..model.omega.len() {
            let w = model.omega[j];
            gs +=
                C::new(model.b[j] * model.c[j], 0.0) / (s * s + s * (2.0 * model.zeta * w) + w * w);
        }
        C::new(1.0, 0.0) - (-s * tau).exp() * h * gs * g
    };
    let mut start: Vec<C> = ppf_state_matrix(model, g, omega_f, zeta_f)
        .complex_eigenvalues()
        .iter()
        .copied()
        .filter(|l| l.im > 0.0)
        .collect();
    start.sort_by(|x, y| x.im.total_cmp(&y.im));
    let mut roots: Vec<Option<C>> = start.into_iter().map(Some).collect();
    let steps = 40;
    for k in 1..=steps {
        let tau = delay_s * k as f64 / steps as f64;
        for slot in roots.iter_mut() {
            let Some(mut s) = *slot else { continue };
            let mut last = f64::INFINITY;
            for _ in 0..60 {
                let h = 1e-7 * s.norm().max(1.0);
                let df = (f(s + h, tau) - f(s - h, tau)) / (2.0 * h);
                let ds = f(s, tau) / df;
                s -= ds;
                if !s.re.is_finite() {
                    break;
                }
                last = ds.norm() / s.norm().max(1.0);
                if last < 1e-13 {
                    break;
                }
            }
            *slot = (last <= 1e-9 && s.re.is_finite()).then_some(s);
        }
    }
    roots
}
