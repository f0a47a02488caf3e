//! FE transient of the beam with its patch under strain feedback (thesis ch.5 §4, eq.14–15).
//!
//! M q̈ + C q̇ + K q = K_a f V(t), with the full FE matrices of [`PiezoBeam`], optional modal
//! damping C = M Φ diag(2 ζ ω_i) Φᵀ M (all FE modes; default ζ = 0, as in the thesis), and the
//! controller
//!
//! ```text
//! V(t) = sat_{±V_max}( −K_c ε(t − τ_d) − K_r ε̇(t − τ_d) ),   ε = sᵀ q
//! ```
//!
//! (K_r = 0: the thesis' proportional loop; K_c = 0: strain-rate feedback). Integration is
//! Newmark's average-acceleration rule (γ = ½, β = ¼): unconditionally stable and without
//! numerical damping, so any decay seen is the controller's (or ζ's) doing. With τ_d = 0 and no
//! saturation the feedback enters the effective matrix implicitly (exact closed loop); otherwise
//! V at step n+1 is computed from the sensor d = round(τ_d/Δt) steps earlier (at least one:
//! a sampled loop), kept in a ring buffer allocated once; V = 0 before the loop has a sample
//! (t < τ_d: the beam is held until release at t = 0).

use super::{Mount, PiezoBeam, PiezoError};
use crate::dynamics::beam::fe::generalized_symmetric_eigen;
use nalgebra::{DMatrix, DVector};

/// The feedback law and its loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback {
    /// Proportional gain K_c, V per unit strain (> 0 stiffens with the sign convention of
    /// [`super`]).
    pub gain_p: f64,
    /// Strain-rate gain K_r, V·s per unit strain.
    pub gain_rate: f64,
    /// Loop delay τ_d, s.
    pub delay_s: f64,
    /// Voltage limit, V (infinite: none).
    pub v_max: f64,
}

impl Feedback {
    /// No control.
    pub fn off() -> Feedback {
        Feedback {
            gain_p: 0.0,
            gain_rate: 0.0,
            delay_s: 0.0,
            v_max: f64::INFINITY,
        }
    }
}

/// Settings of a transient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransientSpec {
    /// Time step, s.
    pub dt_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Initial static tip deflection, m (released at rest at t = 0).
    pub tip_deflection_m: f64,
    /// Modal damping ratio of every FE mode (0: none).
    pub zeta: f64,
}

/// A computed transient.
#[derive(Debug, Clone)]
pub struct Transient {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Elastic tip deflection w(l_b, t), m.
    pub tip: Vec<f64>,
    /// Applied voltage, V.
    pub volt: Vec<f64>,
    /// Mechanical energy ½ q̇ᵀMq̇ + ½ qᵀKq, J.
    pub energy: Vec<f64>,
    /// Closed-loop energy with the P loop's stiffness, ½ q̇ᵀMq̇ + ½ qᵀ(K + K_a K_c f sᵀ)q, J
    /// (conserved by the exact collocated loop without delay or damping).
    pub energy_cl: Vec<f64>,
    /// pᵀ q(t) of the probe row, if one was given.
    pub probe: Vec<f64>,
    /// Time at which the response exceeded 1e4 × its initial deflection (unstable), if so.
    pub diverged_at_s: Option<f64>,
}

impl Transient {
    /// RMS of w_tip(t)/w_tip(0) over [t0, t1] (ch.5 eq.14–15 as read here: window 1 the whole
    /// record, window 2 its second half).
    pub fn rms_normalized(&self, t0: f64, t1: f64) -> f64 {
        let w0 = self.tip[0];
        let (mut s, mut n) = (0.0, 0usize);
        for (t, w) in self.t.iter().zip(&self.tip) {
            if *t >= t0 - 1e-12 && *t <= t1 + 1e-12 {
                s += (w / w0).powi(2);
                n += 1;
            }
        }
        (s / n.max(1) as f64).sqrt()
    }
}

/// (q0, eigenvalues ω², mass-normalized eigenvectors Φ) of [`initial_shape`].
pub type InitialShape = (DVector<f64>, Vec<f64>, DMatrix<f64>);

/// Static elastic deflection shape under a tip load, scaled to tip deflection `w0`
/// (pseudo-inverse over the elastic modes, so it also serves the free hub), and the modal
/// decomposition (ω², Φ) it used.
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

/// Runs the FE transient (module docs). Allocation-free inside the time loop.
pub fn transient(
    pb: &PiezoBeam,
    fb: &Feedback,
    spec: &TransientSpec,
) -> Result<Transient, PiezoError> {
    transient_with_probe(pb, fb, spec, None)
}

/// [`transient`], also recording pᵀ q(t) for a probe row p (e.g. M φ₁, giving the first
/// modal coordinate) into [`Transient::probe`].
pub fn transient_with_probe(
    pb: &PiezoBeam,
    fb: &Feedback,
    spec: &TransientSpec,
    probe: Option<&DVector<f64>>,
) -> Result<Transient, PiezoError> {
    let bad = |w: &str, v: f64| PiezoError::Invalid {
        what: w.into(),
        value: v,
        why: "must be finite and > 0".into(),
    };
    if !(spec.dt_s.is_finite() && spec.dt_s > 0.0) {
        return Err(bad("dt_s", spec.dt_s));
    }
    if !(spec.duration_s.is_finite() && spec.duration_s > 0.0) {
        return Err(bad("duration_s", spec.duration_s));
    }
    if !(fb.delay_s.is_finite() && fb.delay_s >= 0.0) {
        return Err(bad("delay_s", fb.delay_s));
    }
    let n = pb.fe.dofs();
    let m = pb.fe.mass_matrix();
    let k = pb.fe.stiffness_matrix();
    let (q0, lam, phi) = initial_shape(pb, spec.tip_deflection_m)?;
    let mut c = DMatrix::<f64>::zeros(n, n);
    if spec.zeta > 0.0 {
        let mphi = m * &phi;
        let d = DVector::from_iterator(n, lam.iter().map(|l| 2.0 * spec.zeta * l.max(0.0).sqrt()));
        c = &mphi * DMatrix::from_diagonal(&d) * mphi.transpose();
    }
    let fa = &pb.f * pb.ka; // force per volt
    let kfb = &fa * pb.s.transpose() * fb.gain_p; // −(force) stiffness of the P loop
    let cfb = &fa * pb.s.transpose() * fb.gain_rate;
    let dt = spec.dt_s;
    let d_raw = (fb.delay_s / dt).round() as usize;
    let implicit = d_raw == 0 && fb.v_max.is_infinite();
    let d = if implicit { 0 } else { d_raw.max(1) };
    let (k_eff, c_eff) = if implicit {
        (k + &kfb, &c + &cfb)
    } else {
        (k.clone(), c.clone())
    };
    let lhs = m + &c_eff * (dt / 2.0) + &k_eff * (dt * dt / 4.0);
    let lu = lhs.lu();
    let steps = (spec.duration_s / dt).round() as usize;
    let mut out = Transient {
        t: Vec::with_capacity(steps + 1),
        tip: Vec::with_capacity(steps + 1),
        volt: Vec::with_capacity(steps + 1),
        energy: Vec::with_capacity(steps + 1),
        energy_cl: Vec::with_capacity(steps + 1),
        probe: Vec::with_capacity(if probe.is_some() { steps + 1 } else { 0 }),
        diverged_at_s: None,
    };
    let mut q = q0;
    let mut v = DVector::zeros(n);
    // Ring buffer of the last d sensor samples (ε, ε̇); None before the first sample.
    let mut ring: Vec<Option<(f64, f64)>> = vec![None; d.max(1)];
    let volt_of = |e: f64, ed: f64| (-fb.gain_p * e - fb.gain_rate * ed).clamp(-fb.v_max, fb.v_max);
    let mut volt = if implicit {
        volt_of(pb.s.dot(&q), 0.0)
    } else {
        0.0
    };
    // a0 from M a0 = K_a f V0 − C v0 − K q0 (implicit feedback already in K_eff).
    let mut rhs = &fa * if implicit { 0.0 } else { volt } - &k_eff * &q;
    let mut a = m
        .clone()
        .lu()
        .solve(&rhs)
        .ok_or(PiezoError::Output("singular mass matrix".into()))?;
    let mut tmp = DVector::zeros(n);
    let energy = |q: &DVector<f64>, v: &DVector<f64>, tmp: &mut DVector<f64>| {
        tmp.gemv(1.0, m, v, 0.0);
        let kin = 0.5 * v.dot(tmp);
        tmp.gemv(1.0, k, q, 0.0);
        let pot = 0.5 * q.dot(tmp);
        tmp.gemv(1.0, &kfb, q, 0.0);
        (kin + pot, kin + pot + 0.5 * q.dot(tmp))
    };
    let w0 = spec.tip_deflection_m.abs();
    let mut head = 0usize;
    for step in 0..=steps {
        let t = step as f64 * dt;
        let (e, ecl) = energy(&q, &v, &mut tmp);
        let tipw = pb.tip.dot(&q);
        out.t.push(t);
        out.tip.push(tipw);
        out.volt.push(volt);
        out.energy.push(e);
        out.energy_cl.push(ecl);
        if let Some(p) = probe {
            out.probe.push(p.dot(&q));
        }
        if !tipw.is_finite() || tipw.abs() > 1e4 * w0 {
            out.diverged_at_s = Some(t);
            break;
        }
        if step == steps {
            break;
        }
        // Sensor sample at step n goes into the ring; V_{n+1} uses the sample of n+1−d.
        if !implicit {
            ring[head] = Some((pb.s.dot(&q), pb.s.dot(&v)));
            head = (head + 1) % d;
            // After the write, ring[head] is the oldest entry: step n+1−d.
            volt = match ring[head] {
                Some((e, ed)) => volt_of(e, ed),
                None => 0.0,
            };
        }
        // rhs = F_{n+1} − C (v + dt/2 a) − K (q + dt v + dt²/4 a)
        tmp.copy_from(&v);
        tmp.axpy(dt / 2.0, &a, 1.0);
        rhs.gemv(-1.0, &c_eff, &tmp, 0.0);
        tmp.copy_from(&q);
        tmp.axpy(dt, &v, 1.0);
        tmp.axpy(dt * dt / 4.0, &a, 1.0);
        rhs.gemv(-1.0, &k_eff, &tmp, 1.0);
        if !implicit {
            rhs.axpy(volt, &fa, 1.0);
        }
        lu.solve_mut(&mut rhs);
        // q += dt v + dt²/4 (a + a'), v += dt/2 (a + a')
        q.axpy(dt, &v, 1.0);
        q.axpy(dt * dt / 4.0, &a, 1.0);
        q.axpy(dt * dt / 4.0, &rhs, 1.0);
        v.axpy(dt / 2.0, &a, 1.0);
        v.axpy(dt / 2.0, &rhs, 1.0);
        std::mem::swap(&mut a, &mut rhs);
        if implicit {
            volt = volt_of(pb.s.dot(&q), pb.s.dot(&v));
        }
    }
    Ok(out)
}
