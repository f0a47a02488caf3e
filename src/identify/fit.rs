//! Nonlinear least-squares fit of the steady-state friction map of one direction of motion,
//! τ(v) = τ_c + (τ_s − τ_c) exp(−(v/v_s)²) + c_m v (thesis ch.2 eq.5; the thesis used
//! MATLAB lsqcurvefit), by Levenberg–Marquardt (the `levenberg-marquardt` crate).

use crate::friction::Branch;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn, U4, Vector4};
use serde::Serialize;

/// Fitted parameters ψ = [τ_s, τ_c, v_s, c_m] with 95 % confidence half-widths.
#[derive(Debug, Clone, Serialize)]
pub struct FitResult {
    /// Stiction level τ_s, N·m.
    pub stiction: f64,
    /// Coulomb level τ_c, N·m.
    pub coulomb: f64,
    /// Stribeck velocity v_s, rad/s.
    pub stribeck_velocity: f64,
    /// Viscous coefficient c_m, N·m·s/rad.
    pub viscous: f64,
    /// 95 % confidence half-widths of [τ_s, τ_c, v_s, c_m] (Student t on the linearized
    /// covariance s² (JᵀJ)⁻¹).
    pub ci95: [f64; 4],
    /// RMS residual of the fit, N·m.
    pub rms_residual: f64,
    /// Number of points.
    pub points: usize,
    /// Optimizer termination.
    pub termination: String,
}

impl FitResult {
    /// The fit as a friction branch.
    pub fn branch(&self) -> Branch {
        Branch {
            stiction: self.stiction,
            coulomb: self.coulomb,
            stribeck_velocity: self.stribeck_velocity,
            viscous: self.viscous,
        }
    }
    /// Fitted map at speed v ≥ 0, N·m.
    pub fn eval(&self, v: f64) -> f64 {
        model(
            &Vector4::new(
                self.stiction,
                self.coulomb,
                self.stribeck_velocity,
                self.viscous,
            ),
            v,
        )
    }
}

fn model(p: &Vector4<f64>, v: f64) -> f64 {
    let e = (-(v / p[2]).powi(2)).exp();
    p[1] + (p[0] - p[1]) * e + p[3] * v
}

struct Problem {
    v: Vec<f64>,
    tau: Vec<f64>,
    p: Vector4<f64>,
}

impl LeastSquaresProblem<f64, Dyn, U4> for Problem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U4>;
    type ParameterStorage = Owned<f64, U4>;

    fn set_params(&mut self, p: &Vector4<f64>) {
        self.p = *p;
    }
    fn params(&self) -> Vector4<f64> {
        self.p
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        Some(DVector::from_iterator(
            self.v.len(),
            self.v
                .iter()
                .zip(&self.tau)
                .map(|(&v, &t)| model(&self.p, v) - t),
        ))
    }
    fn jacobian(&self) -> Option<nalgebra::OMatrix<f64, Dyn, U4>> {
        let p = self.p;
        let mut j = nalgebra::OMatrix::<f64, Dyn, U4>::zeros(self.v.len());
        for (r, &v) in self.v.iter().enumerate() {
            let e = (-(v / p[2]).powi(2)).exp();
            j[(r, 0)] = e;
            j[(r, 1)] = 1.0 - e;
            j[(r, 2)] = (p[0] - p[1]) * e * 2.0 * v * v / p[2].powi(3);
            j[(r, 3)] = v;
        }
        Some(j)
    }
}

/// Two-sided 95 % Student-t quantile for `nu` degrees of freedom (Cornish–Fisher expansion
/// about the normal quantile; better than 1e-3 relative for ν ≥ 3). Written here because the
/// crates of the field used by flexarm carry no statistical distributions.
pub fn t975(nu: f64) -> f64 {
    let z: f64 = 1.959_963_984_540_054;
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * nu)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * nu * nu)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * nu.powi(3))
}

/// Fewest points [`fit_branch`] fits: the four parameters and one degree of freedom for the
/// confidence intervals.
pub const MIN_POINTS: usize = 5;

/// Fits one branch to points (v > 0, τ) (use magnitudes for the negative branch). `None`
/// with fewer than [`MIN_POINTS`] points.
pub fn fit_branch(points: &[(f64, f64)]) -> Option<FitResult> {
    if points.len() < MIN_POINTS {
        return None;
    }
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let v: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let tau: Vec<f64> = pts.iter().map(|p| p.1).collect();
    // Initial guess: a line through the upper half of the speeds gives τ_c and c_m; the
    // lowest-speed point gives τ_s; v_s where the deviation from the line falls by 1/e.
    let half = pts.len() / 2;
    let (vx, ty) = (&v[half..], &tau[half..]);
    let nn = vx.len() as f64;
    let mx = vx.iter().sum::<f64>() / nn;
    let my = ty.iter().sum::<f64>() / nn;
    let sxx: f64 = vx.iter().map(|x| (x - mx).powi(2)).sum();
    let sxy: f64 = vx.iter().zip(ty).map(|(x, y)| (x - mx) * (y - my)).sum();
    let cm = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let tc = my - cm * mx;
    let dev0 = tau[0] - (tc + cm * v[0]);
    let ts = tc + dev0;
    let vs = v
        .iter()
        .zip(&tau)
        .find(|(x, y)| ((*y - (tc + cm * *x)) / dev0).abs() < (-1.0f64).exp())
        .map_or(0.1, |(x, _)| *x)
        .max(1e-3);
    let problem = Problem {
        v: v.clone(),
        tau: tau.clone(),
        p: Vector4::new(ts, tc, vs, cm),
    };
    let (res, report) = LevenbergMarquardt::new()
        .with_patience(500)
        .minimize(problem);
    let p = res.p;
    let r = res.residuals()?;
    let n = v.len();
    let ssr = r.norm_squared();
    let dof = (n as f64 - 4.0).max(1.0);
    let s2 = ssr / dof;
    let j = res.jacobian()?;
    let jtj: DMatrix<f64> =
        DMatrix::from_fn(4, 4, |a, b| (0..n).map(|k| j[(k, a)] * j[(k, b)]).sum());
    let ci = match jtj.try_inverse() {
        Some(inv) => {
            let t = t975(dof);
            [0, 1, 2, 3].map(|k| t * (s2 * inv[(k, k)]).max(0.0).sqrt())
        }
        None => [f64::INFINITY; 4],
    };
    Some(FitResult {
        stiction: p[0],
        coulomb: p[1],
        stribeck_velocity: p[2].abs(),
        viscous: p[3],
        ci95: ci,
        rms_residual: (ssr / n as f64).sqrt(),
        points: n,
        termination: termination_text(&report.termination),
    })
}

/// The optimizer's stop reason in words (not Rust debug text).
pub fn termination_text(t: &levenberg_marquardt::TerminationReason) -> String {
    use levenberg_marquardt::TerminationReason as T;
    match t {
        T::Converged { ftol, xtol } => match (ftol, xtol) {
            (true, true) => "converged (cost and parameter tolerances)".into(),
            (true, false) => "converged (cost tolerance)".into(),
            _ => "converged (parameter tolerance)".into(),
        },
        T::ResidualsZero => "converged (zero residuals)".into(),
        T::Orthogonal => "converged (gradient orthogonal to the residuals)".into(),
        T::LostPatience => "stopped: iteration limit".into(),
        T::NoImprovementPossible(w) => format!("stopped: no improvement possible ({w})"),
        T::Numerical(w) => format!("failed: numerical problem ({w})"),
        T::User(w) => format!("stopped: {w}"),
        T::NoParameters => "failed: no parameters".into(),
        T::NoResiduals => "failed: no data points".into(),
        T::WrongDimensions(w) => format!("failed: wrong dimensions ({w})"),
    }
}

/// RMS difference between a fitted branch and a reference branch's map over
/// `samples` log-spaced speeds in [v_min, v_max], N·m.
pub fn rms_against(fit: &FitResult, truth: &Branch, v_min: f64, v_max: f64, samples: usize) -> f64 {
    let (a, b) = (v_min.ln(), v_max.ln());
    let s: f64 = (0..samples)
        .map(|i| {
            let v = (a + (b - a) * i as f64 / (samples - 1).max(1) as f64).exp();
            (fit.eval(v) - (truth.g(v) + truth.viscous * v)).powi(2)
        })
        .sum();
    (s / samples as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_exact_parameters_from_noise_free_points() {
        let truth = Vector4::new(0.78, 1.57, 0.19, 3.26);
        let pts: Vec<(f64, f64)> = (0..20)
            .map(|i| {
                let v = 0.02 * (100.0f64).powf(i as f64 / 19.0);
                (v, model(&truth, v))
            })
            .collect();
        let f = fit_branch(&pts).unwrap();
        for (a, b) in [f.stiction, f.coulomb, f.stribeck_velocity, f.viscous]
            .iter()
            .zip(truth.iter())
        {
            assert!((a - b).abs() < 1e-6 * b.abs(), "{a} vs {b}");
        }
        assert!(f.rms_residual < 1e-9);
    }

    #[test]
    fn t_quantile_matches_tables() {
        // Standard tables: t_{0.975} for ν = 5, 10, 30: 2.571, 2.228, 2.042.
        for (nu, t) in [(5.0, 2.571), (10.0, 2.228), (30.0, 2.042)] {
            assert!((t975(nu) - t).abs() < 0.01, "ν = {nu}: {}", t975(nu));
        }
    }
}
