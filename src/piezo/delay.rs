//! Closed-loop eigenvalues of the modal model under delayed strain feedback (thesis ch.5: "above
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

/// F(s)/Π p_i(s) = 1 + (K_c + K_r s) e^{−sτ} Σ_j b_j c_j / p_j(s): the same roots as the
/// quasi-polynomial of the module docs away from the open-loop poles, without the products
/// of ω² that overflow for many modes.
pub fn characteristic(model: &ModalModel, gain_p: f64, gain_rate: f64, delay_s: f64, s: C) -> C {
    let mut g = C::new(0.0, 0.0);
    for j in 0..model.omega.len() {
        let w = model.omega[j];
        g += C::new(model.b[j] * model.c[j], 0.0) / (s * s + s * (2.0 * model.zeta * w) + w * w);
    }
    C::new(1.0, 0.0) + (s * gain_rate + gain_p) * (-s * delay_s).exp() * g
}

/// Roots of F near each structural mode (one per mode, upper half plane), in mode order;
/// None for a root whose Newton continuation did not converge, and None overall if the
/// undelayed closed loop has not one complex pair per mode (e.g. a statically diverged mode).
pub fn closed_loop_roots(
    model: &ModalModel,
    gain_p: f64,
    gain_rate: f64,
    delay_s: f64,
) -> Option<Vec<Option<C>>> {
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
    let mut roots: Vec<Option<C>> = start.into_iter().map(Some).collect();
    for k in 1..=steps {
        let tau = delay_s * k as f64 / steps as f64;
        for slot in roots.iter_mut() {
            let Some(r) = slot else { continue };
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
                    break;
                }
                last = ds.norm() / s.norm().max(1.0);
                if last < 1e-13 {
                    break;
                }
            }
            // Accept round-off-level steps (F is evaluated to ≈ 1e-12 near the poles).
            *slot = (last <= 1e-9 && s.re.is_finite()).then_some(s);
        }
    }
    Some(roots)
}

/// The loop transfer G(iω) = Σ_j b_j c_j / (ω_j² − ω² + 2iζω_jω) (strain per volt).
pub fn loop_transfer(model: &ModalModel, omega: f64) -> C {
    let mut g = C::new(0.0, 0.0);
    for j in 0..model.omega.len() {
        let wj = model.omega[j];
        g += C::new(model.b[j] * model.c[j], 0.0)
            / C::new(wj * wj - omega * omega, 2.0 * model.zeta * wj * omega);
    }
    g
}

/// Critical proportional gains of the delayed loop by crossing analysis: on s = iω,
/// 1 + K_c e^{−iωτ} G(iω) = 0 needs K_c = −e^{iωτ}/G(iω) real. Sweeping ω over
/// (0, `omega_max`] in `points` log-spaced steps (bisection on the sign changes of the
/// imaginary part), the crossing gains are collected; the loop, stable at K_c = 0 (ζ > 0),
/// stays stable for K_c in (k_neg, k_pos) with k_pos the smallest positive and k_neg the
/// largest negative crossing gain. Returns (k_neg, ω at k_neg, k_pos, ω at k_pos); a side
/// without crossing is ±∞. The static crossing ω = 0 (K_c = −1/G(0), a softening loop
/// cancelling the beam's stiffness: divergence, not flutter) is included, with ω = 0.
pub fn critical_gains(
    model: &ModalModel,
    delay_s: f64,
    omega_max: f64,
    points: usize,
) -> (f64, f64, f64, f64) {
    let k_of = |w: f64| -C::new(0.0, w * delay_s).exp() / loop_transfer(model, w);
    let w_min = model.omega[0] * 1e-3;
    let ratio = (omega_max / w_min).powf(1.0 / points as f64);
    let (mut kn, mut wn, mut kp, mut wp) = (f64::NEG_INFINITY, f64::NAN, f64::INFINITY, f64::NAN);
    let mut w0 = w_min;
    let mut k0 = k_of(w0);
    for _ in 0..points {
        let w1 = w0 * ratio;
        let k1 = k_of(w1);
        if k0.im.signum() != k1.im.signum() {
            let (mut a, mut b, mut ka) = (w0, w1, k0);
            for _ in 0..100 {
                let m = 0.5 * (a + b);
                let km = k_of(m);
                if km.im.signum() == ka.im.signum() {
                    a = m;
                    ka = km;
                } else {
                    b = m;
                }
            }
            let w = 0.5 * (a + b);
            let k = k_of(w);
            // A sign change through a pole of K (|K| → ∞) is not a crossing.
            if k.im.abs() < 1e-6 * k.norm() {
                if k.re > 0.0 && k.re < kp {
                    kp = k.re;
                    wp = w;
                }
                if k.re < 0.0 && k.re > kn {
                    kn = k.re;
                    wn = w;
                }
            }
        }
        w0 = w1;
        k0 = k1;
    }
    let k_static = -1.0 / loop_transfer(model, 0.0).re;
    if k_static < 0.0 && k_static > kn {
        kn = k_static;
        wn = 0.0;
    }
    if k_static > 0.0 && k_static < kp {
        kp = k_static;
        wp = 0.0;
    }
    (kn, wn, kp, wp)
}

/// One row of the stability map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapRow {
    /// Loop delay, s.
    pub delay_s: f64,
    /// Largest negative critical gain (softening side), V per unit strain.
    pub k_neg: f64,
    /// Crossing frequency there, rad/s (0: static divergence).
    pub w_neg: f64,
    /// Smallest positive critical gain (stiffening side).
    pub k_pos: f64,
    /// Crossing frequency there, rad/s.
    pub w_pos: f64,
}

/// Stability map of the P loop in the (τ_d, K_c) plane for one beam (its first `modes`
/// elastic FE modes, modal damping ζ): writes `delay_map.csv` and `delay_map.png` into `out`.
/// Keep `modes` to the mesh-converged ones: the highest FE modes of a coarse mesh are
/// artefacts, and with a mid-patch sensor they are not collocated.
pub fn stability_map(
    pb: &super::PiezoBeam,
    modes: usize,
    zeta: f64,
    delays: &[f64],
    out: &std::path::Path,
) -> Result<Vec<MapRow>, super::PiezoError> {
    use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
    use std::fmt::Write as _;
    let err = |e: String| super::PiezoError::Output(e);
    let n = modes.min(pb.fe.dofs() - usize::from(matches!(pb.mount, super::Mount::Hub { .. })));
    let modal = pb.modal(n, zeta)?;
    let wmax = 4.0 * modal.omega[n - 1];
    let rows: Vec<MapRow> = delays
        .iter()
        .map(|&d| {
            let (k_neg, w_neg, k_pos, w_pos) = critical_gains(&modal, d, wmax, 20_000);
            MapRow {
                delay_s: d,
                k_neg,
                w_neg,
                k_pos,
                w_pos,
            }
        })
        .collect();
    std::fs::create_dir_all(out).map_err(|e| err(format!("{}: {e}", out.display())))?;
    let mut csv = String::from("delay_s,k_crit_neg,omega_neg_rad_s,k_crit_pos,omega_pos_rad_s\n");
    for r in &rows {
        let _ = writeln!(
            csv,
            "{:.6e},{:.6e},{:.3},{:.6e},{:.3}",
            r.delay_s, r.k_neg, r.w_neg, r.k_pos, r.w_pos
        );
    }
    let p = out.join("delay_map.csv");
    std::fs::write(&p, csv).map_err(|e| err(format!("{}: {e}", p.display())))?;
    let x: Vec<f64> = rows.iter().map(|r| r.delay_s * 1e3).collect();
    let yp: Vec<f64> = rows.iter().map(|r| r.k_pos).collect();
    let yn: Vec<f64> = rows.iter().map(|r| r.k_neg).collect();
    let fig = Figure {
        title: format!(
            "P loop stability map ({} beam, {n} modes, ζ = {zeta}): stable between the curves",
            pb.mount.name()
        ),
        panels: vec![Panel {
            title: String::new(),
            x_label: "loop delay τ_d [ms]".into(),
            y_label: "critical K_c [V / strain]".into(),
            series: vec![
                Series {
                    label: "K_crit+ (stiffening)".into(),
                    x: &x,
                    y: &yp,
                    style: LineStyle::Solid,
                },
                Series {
                    label: "K_crit− (softening)".into(),
                    x: &x,
                    y: &yn,
                    style: LineStyle::Solid,
                },
            ],
            equal_aspect: false,
        }],
        columns: 1,
        panel_size: (800, 500),
    };
    write_png(&out.join("delay_map.png"), &fig).map_err(|e| err(e.to_string()))?;
    Ok(rows)
}
