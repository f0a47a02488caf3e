//! Closed-loop eigenvalues of the modal model under delayed strain feedback (SPEC §5: "above
//! a critical gain the loop is unstable, and the critical gain depends on the delay").
//!
//! With V(t) = −K_c ε(t − τ) − K_r ε̇(t − τ) and ε = Σ c_j q_j, the modal loop
//! q̈_i + 2ζω_i q̇_i + ω_i² q_i = b_i V has the characteristic quasi-polynomial
//!
//! ```text
//! F(s) = Π_i p_i(s) + (K_c + K_r s) e^{−sτ} Σ_j b_j c_j Π_{i≠j} p_i(s),   p_i = s² + 2ζω_i s + ω_i²
//! ```
//!
//! (retarded: the delay term has lower degree, so the delay's own root chains go to
//! Re s → −∞). Its roots near the structural modes are found by Newton's method, continued in
//! τ from the undelayed closed loop (the eigenvalues of the modal A − B K C). For small gain
//! and no damping a mode moves by δs ≈ i k e^{−iωτ}/(2ω), k = K_c b c: real part
//! k sin(ωτ)/(2ω), so a stiffening loop (k > 0) is anti-damped for ωτ ∈ (0, π) and a softening
//! one damped there.

use super::ModalModel;
use nalgebra::{Complex, DMatrix};

type C = Complex<f64>;

/// F(s) of the module docs.
pub fn characteristic(model: &ModalModel, gain_p: f64, gain_rate: f64, delay_s: f64, s: C) -> C {
    let m = model.omega.len();
    let p: Vec<C> = (0..m)
        .map(|i| s * s + s * (2.0 * model.zeta * model.omega[i]) + model.omega[i] * model.omega[i])
        .collect();
    let mut prod = C::new(1.0, 0.0);
    for pi in &p {
        prod *= pi;
    }
    let mut sum = C::new(0.0, 0.0);
    for j in 0..m {
        let mut t = C::new(model.b[j] * model.c[j], 0.0);
        for (i, pi) in p.iter().enumerate() {
            if i != j {
                t *= pi;
            }
        }
        sum += t;
    }
    prod + (s * gain_rate + gain_p) * (-s * delay_s).exp() * sum
}

/// Roots of F near each structural mode (one per mode, upper half plane), in mode order.
/// None if Newton's continuation fails to converge.
pub fn closed_loop_roots(
    model: &ModalModel,
    gain_p: f64,
    gain_rate: f64,
    delay_s: f64,
) -> Option<Vec<C>> {
    let m = model.omega.len();
    // Undelayed closed loop: A − B (K_c c, K_r c).
    let (mut a, b) = model.state_space();
    for i in 0..2 * m {
        for j in 0..m {
            a[(i, j)] -= b[(i, 0)] * gain_p * model.c[j];
            a[(i, m + j)] -= b[(i, 0)] * gain_rate * model.c[j];
        }
    }
    let mut start: Vec<C> = DMatrix::complex_eigenvalues(&a)
        .iter()
        .copied()
        .filter(|l| l.im > 0.0)
        .collect();
    start.sort_by(|x, y| x.im.total_cmp(&y.im));
    if start.len() != m {
        return None;
    }
    let steps = 40;
    let mut roots = start;
    for k in 1..=steps {
        let tau = delay_s * k as f64 / steps as f64;
        for r in roots.iter_mut() {
            let mut s = *r;
            let mut last = f64::INFINITY;
            for _ in 0..60 {
                let f = characteristic(model, gain_p, gain_rate, tau, s);
                let h = 1e-7 * s.norm().max(1.0);
                let df = (characteristic(model, gain_p, gain_rate, tau, s + h)
                    - characteristic(model, gain_p, gain_rate, tau, s - h))
                    / (2.0 * h);
                let ds = f / df;
                s -= ds;
                if !s.re.is_finite() {
                    return None;
                }
                last = ds.norm() / s.norm().max(1.0);
                if last < 1e-13 {
                    break;
                }
            }
            // F has terms of size ω^{2m}: accept round-off-level steps.
            if last > 1e-9 {
                return None;
            }
            *r = s;
        }
    }
    Some(roots)
}
