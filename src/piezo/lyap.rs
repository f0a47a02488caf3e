//! Controllability Gramians of the modal state space (thesis ch.5 eq.7–12).
//!
//! Infinite horizon: W solves the Lyapunov equation A W + W Aᵀ + B Bᵀ = 0 (A stable). It is
//! solved by Bartels–Stewart: the real Schur form A = U T Uᵀ (nalgebra's `Schur`, T upper
//! quasi-triangular with 2×2 blocks for complex pairs) turns it into T Y + Y Tᵀ = −Uᵀ B Bᵀ U,
//! solved block by block from the bottom-right corner, each block a 1×1…4×4 linear system;
//! W = U Y Uᵀ. Written by hand because nalgebra has no Sylvester/Lyapunov solver and no
//! well-kept pure-Rust crate provides one (LAPACK's `trsyl` needs a system LAPACK). The Schur
//! route is backward stable, unlike Kronecker-vectorization (O(n⁶), ill-conditioned) or the
//! modal-diagonalization formula (which divides by λ_i + λ_j and loses accuracy for the lightly
//! damped, widely spread modal systems here).
//!
//! Finite horizon W(T) = ∫₀ᵀ e^{At} B Bᵀ e^{Aᵀt} dt: for stable A, W(T) = W∞ − e^{AT} W∞ e^{AᵀT};
//! for the undamped modal model (where the Lyapunov operator is singular, λ + λ̄ = 0) it is
//! evaluated in closed form from q_i(t) = b_i sin(ω_i t)/ω_i, q̇_i(t) = b_i cos(ω_i t)
//! ([`gramian_finite_undamped`]). [`gramian_quadrature`] is a brute-force composite-Simpson
//! integral for the checks.

use super::ModalModel;
use nalgebra::{DMatrix, SymmetricEigen};

/// Why a Lyapunov equation could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LyapError {
    /// λ_i + λ_j ≈ 0 for two eigenvalues of A (e.g. an undamped or unstable mode).
    #[error("Lyapunov operator is singular: A has eigenvalues with λ_i + λ_j ≈ 0 (undamped?)")]
    Singular,
    /// Matrices of mismatched size or non-finite entries.
    #[error("bad Lyapunov input: {0}")]
    Input(String),
}

/// Solves A X + X Aᵀ + Q = 0 for X (Bartels–Stewart on the real Schur form; module docs).
pub fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, LyapError> {
    let n = a.nrows();
    if a.ncols() != n || q.nrows() != n || q.ncols() != n {
        return Err(LyapError::Input(format!(
            "A is {}×{}, Q is {}×{}",
            a.nrows(),
            a.ncols(),
            q.nrows(),
            q.ncols()
        )));
    }
    if a.iter().chain(q.iter()).any(|v| !v.is_finite()) {
        return Err(LyapError::Input("non-finite entry".into()));
    }
    let (u, t) = a.clone().schur().unpack();
    let c = -(u.transpose() * q * &u);
    // Diagonal blocks of the quasi-triangular T.
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < n {
        let two = i + 1 < n
            && t[(i + 1, i)].abs()
                > 1e-14 * (t[(i, i)].abs() + t[(i + 1, i + 1)].abs()).max(1e-300);
        let s = if two { 2 } else { 1 };
        blocks.push((i, s));
        i += s;
    }
    let scale = t.abs().max().max(1e-300);
    let mut y = DMatrix::<f64>::zeros(n, n);
    for &(j0, q_) in blocks.iter().rev() {
        for &(i0, p) in blocks.iter().rev() {
            // R = C_ij − Σ_{r ≥ i0+p} T[i, r] Y[r, j] − Σ_{r ≥ j0+q} Y[i, r] T[j, r].
            let mut r = c.view((i0, j0), (p, q_)).into_owned();
            for a_ in 0..p {
                for b_ in 0..q_ {
                    let mut acc = 0.0;
                    for k in (i0 + p)..n {
                        acc += t[(i0 + a_, k)] * y[(k, j0 + b_)];
                    }
                    for k in (j0 + q_)..n {
                        acc += y[(i0 + a_, k)] * t[(j0 + b_, k)];
                    }
                    r[(a_, b_)] -= acc;
                }
            }
            // (I_q ⊗ T_ii + T_jj ⊗ I_p) vec(Y_ij) = vec(R), column-major vec.
            let m = p * q_;
            let mut k = DMatrix::<f64>::zeros(m, m);
            for bb in 0..q_ {
                for aa in 0..p {
                    let row = bb * p + aa;
                    for a2 in 0..p {
                        k[(row, bb * p + a2)] += t[(i0 + aa, i0 + a2)];
                    }
                    for b2 in 0..q_ {
                        k[(row, b2 * p + aa)] += t[(j0 + bb, j0 + b2)];
                    }
                }
            }
            let rhs = nalgebra::DVector::from_iterator(
                m,
                (0..q_)
                    .flat_map(|bb| (0..p).map(move |aa| (aa, bb)))
                    .map(|(aa, bb)| r[(aa, bb)]),
            );
            let lu = k.clone().full_piv_lu();
            // Singular when |λ_i + λ_j| is at round-off level relative to ‖T‖.
            let det = lu.determinant().abs();
            if det.is_nan() || det <= (1e-13 * scale).powi(m as i32) {
                return Err(LyapError::Singular);
            }
            let sol = lu.solve(&rhs).ok_or(LyapError::Singular)?;
            for bb in 0..q_ {
                for aa in 0..p {
                    y[(i0 + aa, j0 + bb)] = sol[bb * p + aa];
                }
            }
        }
    }
    let x = &u * y * u.transpose();
    Ok((&x + x.transpose()) * 0.5)
}

/// Relative residual ‖A X + X Aᵀ + Q‖_F / (2 ‖A‖_F ‖X‖_F + ‖Q‖_F).
pub fn lyapunov_residual(a: &DMatrix<f64>, x: &DMatrix<f64>, q: &DMatrix<f64>) -> f64 {
    let r = a * x + x * a.transpose() + q;
    r.norm() / (2.0 * a.norm() * x.norm() + q.norm())
}

/// Infinite-horizon controllability Gramian of a stable (A, B).
pub fn gramian_infinite(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<DMatrix<f64>, LyapError> {
    lyapunov(a, &(b * b.transpose()))
}

/// Finite-horizon Gramian of a stable (A, B): W∞ − e^{AT} W∞ e^{AᵀT}.
pub fn gramian_finite_stable(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    horizon_s: f64,
) -> Result<DMatrix<f64>, LyapError> {
    let w = gramian_infinite(a, b)?;
    let e = (a * horizon_s).exp();
    Ok(&w - &e * &w * e.transpose())
}

/// Finite-horizon Gramian over [0, T] of the undamped modal model (ζ ignored), closed form,
/// state order [q_1..q_m, q̇_1..q̇_m]; every ω_i must be > 0 (elastic modes only).
pub fn gramian_finite_undamped(model: &ModalModel, horizon_s: f64) -> DMatrix<f64> {
    let m = model.omega.len();
    let tt = horizon_s;
    // ∫₀ᵀ cos(c t) dt and ∫₀ᵀ sin(c t) dt without cancellation.
    let ic = |c: f64| {
        if (c * tt).abs() < 1e-8 {
            tt
        } else {
            (c * tt).sin() / c
        }
    };
    let is = |c: f64| {
        if (c * tt).abs() < 1e-8 {
            c * tt * tt / 2.0
        } else {
            2.0 * (c * tt / 2.0).sin().powi(2) / c
        }
    };
    let mut w = DMatrix::zeros(2 * m, 2 * m);
    for i in 0..m {
        for j in 0..m {
            let (a, b) = (model.omega[i], model.omega[j]);
            let bb = model.b[i] * model.b[j];
            // ∫ sin a sin b, ∫ sin a cos b, ∫ cos a cos b.
            let ss = 0.5 * (ic(a - b) - ic(a + b));
            let sc = 0.5 * (is(a + b) + is(a - b));
            let cc = 0.5 * (ic(a - b) + ic(a + b));
            let pos_pos = ss / (a * b);
            let pos_vel = sc / a;
            w[(i, j)] = bb * pos_pos;
            w[(i, m + j)] = bb * pos_vel;
            w[(m + j, i)] = bb * pos_vel;
            w[(m + i, m + j)] = bb * cc;
        }
    }
    w
}

/// Brute-force ∫₀ᵀ e^{At} B Bᵀ e^{Aᵀt} dt by composite Simpson over `intervals` (even)
/// sub-intervals, e^{At} propagated by the exact step e^{Ah}.
pub fn gramian_quadrature(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    horizon_s: f64,
    intervals: usize,
) -> DMatrix<f64> {
    let n = intervals + intervals % 2;
    let h = horizon_s / n as f64;
    let step = (a * h).exp();
    let mut g = b.clone();
    let mut w = DMatrix::zeros(a.nrows(), a.nrows());
    for k in 0..=n {
        let wt = if k == 0 || k == n {
            1.0
        } else if k % 2 == 1 {
            4.0
        } else {
            2.0
        };
        w += &g * g.transpose() * (wt * h / 3.0);
        g = &step * g;
    }
    w
}

/// Smallest eigenvalue of a symmetric matrix.
pub fn lambda_min(w: &DMatrix<f64>) -> f64 {
    SymmetricEigen::new(w.clone())
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}
