//! CMA-ES with an ask/tell interface: the (μ/μ_w, λ) evolution strategy with covariance
//! matrix adaptation, cumulative step-size adaptation and the default strategy parameters of
//! N. Hansen, "The CMA Evolution Strategy: A Tutorial" (arXiv:1604.00772, 2016), Table 1 and
//! Fig. 6 (no active update, c_m = 1).
//!
//! Written here rather than taken from a crate because the crates on the registry either have
//! no ask/tell interface (they call the objective themselves, one point at a time, while
//! flexarm evaluates a whole generation as one batch of rollouts) or bring a second nalgebra
//! and rand into the tree. The algorithm is small (one eigendecomposition per generation of an
//! n × n matrix, n = a handful of design variables); it is checked against the reference
//! implementation's evaluation counts on the sphere, Rosenbrock and Rastrigin functions
//! (tests below).
//!
//! Deterministic: the same seed, mean, σ0, λ and told values give the same points.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Why [`Cmaes`] stopped by itself (Hansen's tutorial, appendix B.3, and the reference
/// implementation's defaults).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The best values of the last 10 + ⌈30 n / λ⌉ generations and all values of the last
    /// generation lie within 1e-12 of each other.
    TolFun,
    /// The standard deviation in every coordinate and the evolution path are below 1e-12 σ0.
    TolX,
    /// The condition number of C exceeds 1e14.
    ConditionCov,
    /// Adding 0.1 σ times a principal axis does not change the mean.
    NoEffectAxis,
    /// Adding 0.2 σ in a coordinate does not change the mean.
    NoEffectCoord,
    /// σ grew by more than 1e4 times the largest initial standard deviation: the objective
    /// is probably unbounded below or badly scaled.
    TolUpSigma,
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Termination::TolFun => "TolFun",
            Termination::TolX => "TolX",
            Termination::ConditionCov => "ConditionCov",
            Termination::NoEffectAxis => "NoEffectAxis",
            Termination::NoEffectCoord => "NoEffectCoord",
            Termination::TolUpSigma => "TolUpSigma",
        })
    }
}

/// A wrong setting or call of [`Cmaes`]; names the setting and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CmaesError {
    /// The initial mean is empty or not finite.
    #[error("initial mean {0:?}: needs at least one finite coordinate and no NaN or ±∞")]
    Mean(Vec<f64>),
    /// σ0 is not a positive finite number.
    #[error("sigma0 = {0} must be a positive finite number")]
    Sigma0(f64),
    /// λ < 2.
    #[error("population = {0} must be ≥ 2")]
    Population(usize),
    /// `tell` without a pending `ask`.
    #[error("tell without a pending ask")]
    NoPendingAsk,
    /// `tell` with the wrong number of values.
    #[error("told {told} values for {asked} asked points")]
    Count {
        /// Values given.
        told: usize,
        /// Points asked.
        asked: usize,
    },
    /// An objective value is NaN.
    #[error("objective value {index} of the generation is NaN")]
    NaN {
        /// Index of the point within the generation.
        index: usize,
    },
}

/// The default population size λ = 4 + ⌊3 ln n⌋ of an n-dimensional problem.
pub fn default_population(n: usize) -> usize {
    4 + (3.0 * (n.max(1) as f64).ln()).floor() as usize
}

/// An asked generation: the points x_k and their steps y_k = (x_k − m)/σ.
type Generation = (Vec<DVector<f64>>, Vec<DVector<f64>>);

/// CMA-ES state: distribution (mean m, step size σ, covariance C = B D² Bᵀ), evolution paths
/// and the pending generation. See the module docs.
#[derive(Debug, Clone)]
pub struct Cmaes {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    chi_n: f64,
    sigma0: f64,
    mean: DVector<f64>,
    sigma: f64,
    cov: DMatrix<f64>,
    b: DMatrix<f64>,
    d: DVector<f64>,
    p_sigma: DVector<f64>,
    p_c: DVector<f64>,
    rng: ChaCha8Rng,
    generation: usize,
    /// Best value of each told generation (for TolFun).
    best_history: Vec<f64>,
    /// Asked, not yet told.
    pending: Option<Generation>,
    stopped: Option<Vec<Termination>>,
}

impl Cmaes {
    /// A strategy starting at `mean0` with step size `sigma0` (C = I); `population` None: the
    /// default λ = 4 + ⌊3 ln n⌋ ([`default_population`]). `seed` makes the sampling
    /// reproducible.
    pub fn new(
        mean0: Vec<f64>,
        sigma0: f64,
        population: Option<usize>,
        seed: u64,
    ) -> Result<Cmaes, CmaesError> {
        if mean0.is_empty() || mean0.iter().any(|v| !v.is_finite()) {
            return Err(CmaesError::Mean(mean0));
        }
        if !(sigma0.is_finite() && sigma0 > 0.0) {
            return Err(CmaesError::Sigma0(sigma0));
        }
        let n = mean0.len();
        let lambda = population.unwrap_or_else(|| default_population(n));
        if lambda < 2 {
            return Err(CmaesError::Population(lambda));
        }
        // Tutorial Table 1 (positive weights only, μ = ⌊λ/2⌋).
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu =
            (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Ok(Cmaes {
            n,
            lambda,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            sigma0,
            mean: DVector::from_vec(mean0),
            sigma: sigma0,
            cov: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            p_sigma: DVector::zeros(n),
            p_c: DVector::zeros(n),
            rng: ChaCha8Rng::seed_from_u64(seed),
            generation: 0,
            best_history: vec![],
            pending: None,
            stopped: None,
        })
    }

    /// Dimension n.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Points per generation (λ).
    pub fn population(&self) -> usize {
        self.lambda
    }

    /// Effective selection mass μ_eff = 1 / Σ wᵢ².
    pub fn mu_eff(&self) -> f64 {
        self.mu_eff
    }

    /// Generations told so far.
    pub fn generations(&self) -> usize {
        self.generation
    }

    /// Current step size σ (that of the next or pending generation).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Current distribution mean m.
    pub fn mean(&self) -> &[f64] {
        self.mean.as_slice()
    }

    /// Why the strategy stopped by itself, once it did.
    pub fn stopped(&self) -> Option<&[Termination]> {
        self.stopped.as_deref()
    }

    /// The next generation's λ points (x_k = m + σ B D z_k, z_k ~ N(0, I)), or None once a
    /// termination criterion holds. Asking twice without telling returns the same points.
    pub fn ask(&mut self) -> Option<Vec<Vec<f64>>> {
        if let Some((xs, _)) = &self.pending {
            return Some(xs.iter().map(|x| x.as_slice().to_vec()).collect());
        }
        if self.stopped.is_some() {
            return None;
        }
        let bd = &self.b * DMatrix::from_diagonal(&self.d);
        let mut xs = Vec::with_capacity(self.lambda);
        let mut ys = Vec::with_capacity(self.lambda);
        for _ in 0..self.lambda {
            let z = DVector::from_fn(self.n, |_, _| StandardNormal.sample(&mut self.rng));
            let y = &bd * z;
            xs.push(&self.mean + self.sigma * &y);
            ys.push(y);
        }
        let out = xs.iter().map(|x| x.as_slice().to_vec()).collect();
        self.pending = Some((xs, ys));
        Some(out)
    }

    /// The objective values (minimized) of the last asked points, in order. NaN is an error;
    /// ±∞ ranks as it compares (+∞ last). Updates m, σ, C and the paths (tutorial Fig. 6),
    /// then checks the termination criteria.
    pub fn tell(&mut self, values: &[f64]) -> Result<(), CmaesError> {
        let Some((xs, ys)) = self.pending.take() else {
            return Err(CmaesError::NoPendingAsk);
        };
        if values.len() != xs.len() {
            let asked = xs.len();
            self.pending = Some((xs, ys));
            return Err(CmaesError::Count {
                told: values.len(),
                asked,
            });
        }
        if let Some(index) = values.iter().position(|v| v.is_nan()) {
            self.pending = Some((xs, ys));
            return Err(CmaesError::NaN { index });
        }
        let n = self.n as f64;
        let mut order: Vec<usize> = (0..values.len()).collect();
        // Stable sort: ties keep the sampling order (deterministic).
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let mut y_w = DVector::zeros(self.n);
        for (w, &k) in self.weights.iter().zip(&order) {
            y_w += *w * &ys[k];
        }
        self.mean += self.sigma * &y_w;
        // C^{-1/2} y_w = B D^{-1} Bᵀ y_w.
        let bt_yw = self.b.transpose() * &y_w;
        let dinv_bt_yw = bt_yw.component_div(&self.d);
        let c_inv_sqrt_yw = &self.b * dinv_bt_yw;
        let cs = self.c_sigma;
        self.p_sigma =
            (1.0 - cs) * &self.p_sigma + (cs * (2.0 - cs) * self.mu_eff).sqrt() * c_inv_sqrt_yw;
        let g1 = (self.generation + 1) as f64;
        let ps_norm = self.p_sigma.norm();
        let h_sigma = ps_norm / (1.0 - (1.0 - cs).powf(2.0 * g1)).sqrt()
            < (1.4 + 2.0 / (n + 1.0)) * self.chi_n;
        let cc = self.c_c;
        self.p_c = (1.0 - cc) * &self.p_c;
        if h_sigma {
            self.p_c += (cc * (2.0 - cc) * self.mu_eff).sqrt() * &y_w;
        }
        let delta_h = if h_sigma { 0.0 } else { cc * (2.0 - cc) };
        let w_sum: f64 = self.weights.iter().sum(); // = 1 (positive weights only)
        let mut rank_mu = DMatrix::zeros(self.n, self.n);
        for (w, &k) in self.weights.iter().zip(&order) {
            rank_mu += *w * &ys[k] * ys[k].transpose();
        }
        self.cov = (1.0 + self.c_1 * delta_h - self.c_1 - self.c_mu * w_sum) * &self.cov
            + self.c_1 * &self.p_c * self.p_c.transpose()
            + self.c_mu * rank_mu;
        self.sigma *= ((cs / self.d_sigma) * (ps_norm / self.chi_n - 1.0)).exp();
        // Keep C exactly symmetric, then B and D from its eigendecomposition.
        self.cov = 0.5 * (&self.cov + self.cov.transpose());
        let eig = SymmetricEigen::new(self.cov.clone());
        self.b = eig.eigenvectors;
        self.d = eig.eigenvalues.map(|v| v.max(0.0).sqrt());
        self.generation += 1;
        self.best_history.push(values[order[0]]);
        self.check_termination(values);
        Ok(())
    }

    fn check_termination(&mut self, values: &[f64]) {
        let n = self.n;
        let mut why = vec![];
        // TolFun: range of the recent best values and of the current generation.
        let hist = 10 + (30.0 * n as f64 / self.lambda as f64).ceil() as usize;
        if self.best_history.len() >= hist {
            let recent = &self.best_history[self.best_history.len() - hist..];
            let finite = values.iter().chain(recent).all(|v| v.is_finite());
            let range = |it: &mut dyn Iterator<Item = f64>| {
                let (lo, hi) = it.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
                hi - lo
            };
            if finite
                && range(&mut recent.iter().copied()) < 1e-12
                && range(&mut values.iter().copied()) < 1e-12
            {
                why.push(Termination::TolFun);
            }
        }
        let tol_x = 1e-12 * self.sigma0;
        if (0..n).all(|i| {
            self.sigma * self.cov[(i, i)].sqrt() < tol_x && self.sigma * self.p_c[i].abs() < tol_x
        }) {
            why.push(Termination::TolX);
        }
        let (dmin, dmax) = self.d.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
        if dmin.is_nan() || dmin <= 0.0 || (dmax / dmin).powi(2) > 1e14 {
            why.push(Termination::ConditionCov);
        }
        let axis = self.generation % n;
        let shift = 0.1 * self.sigma * self.d[axis] * self.b.column(axis);
        if (0..n).all(|i| self.mean[i] + shift[i] == self.mean[i]) {
            why.push(Termination::NoEffectAxis);
        }
        if (0..n).any(|i| self.mean[i] + 0.2 * self.sigma * self.cov[(i, i)].sqrt() == self.mean[i])
        {
            why.push(Termination::NoEffectCoord);
        }
        if self.sigma * dmax > 1e4 * self.sigma0 {
            why.push(Termination::TolUpSigma);
        }
        if !why.is_empty() {
            self.stopped = Some(why);
        }
    }
}

#[cfg(test)]
mod tests {
    //! Checked against the reference implementation: Hansen's `cma` Python package 4.6.0
    //! (`CMAEvolutionStrategy` with `CMA_active=False`, every other option at its default,
    //! `ftarget = 1e-10`), 21 seeds per case. Its measured evaluation counts to reach
    //! f < 1e-10:
    //!
    //! | function (n = 10) | x0, σ0 | λ | successes | median evaluations (min–max) |
    //! |---|---|---|---|---|
    //! | sphere Σxᵢ² | 1, 0.5 | 10 | 21/21 | 1 640 (1 430–1 750) |
    //! | Rosenbrock | 0, 0.5 | 10 | 20/21 | 6 120 (5 300–6 960) |
    //! | Rastrigin | 3, 5 | 400 | 19/21 | 35 200 |
    //!
    //! This implementation, same cases and seeds 1–21 (its own sampling, so other points):
    //! sphere 21/21, median 1 650; Rosenbrock 21/21, median 6 280; Rastrigin 19/21, median
    //! 34 400. The medians are asserted within ±10 % of the reference's (the spread of the
    //! median over 21 seeds is about ±5 %), the success counts at most 2 below the
    //! reference's.
    use super::*;

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }
    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }
    fn rastrigin(x: &[f64]) -> f64 {
        10.0 * x.len() as f64
            + x.iter()
                .map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos())
                .sum::<f64>()
    }

    /// Evaluations until f < target (None: stopped or budget spent before).
    fn solve(
        f: fn(&[f64]) -> f64,
        x0: f64,
        s0: f64,
        lambda: Option<usize>,
        seed: u64,
    ) -> Option<usize> {
        let mut es = Cmaes::new(vec![x0; 10], s0, lambda, seed).unwrap();
        let mut evals = 0;
        while evals < 200_000 {
            let pts = es.ask()?;
            let vals: Vec<f64> = pts.iter().map(|p| f(p)).collect();
            evals += vals.len();
            if vals.iter().any(|&v| v < 1e-10) {
                return Some(evals);
            }
            es.tell(&vals).unwrap();
        }
        None
    }

    fn stats(f: fn(&[f64]) -> f64, x0: f64, s0: f64, lambda: Option<usize>) -> (usize, f64) {
        let mut ok: Vec<usize> = (1..=21)
            .filter_map(|s| solve(f, x0, s0, lambda, s))
            .collect();
        ok.sort_unstable();
        let median = if ok.is_empty() {
            f64::NAN
        } else {
            ok[ok.len() / 2] as f64
        };
        (ok.len(), median)
    }

    #[test]
    fn sphere_matches_the_reference_evaluation_count() {
        let (ok, median) = stats(sphere, 1.0, 0.5, None);
        assert_eq!(ok, 21);
        assert!((1476.0..=1804.0).contains(&median), "median {median}");
    }

    #[test]
    fn rosenbrock_matches_the_reference_evaluation_count() {
        let (ok, median) = stats(rosenbrock, 0.0, 0.5, None);
        assert!(ok >= 18, "{ok}/21 solved");
        assert!((5508.0..=6732.0).contains(&median), "median {median}");
    }

    #[test]
    fn rastrigin_with_a_large_population_finds_the_global_minimum() {
        let (ok, median) = stats(rastrigin, 3.0, 5.0, Some(400));
        assert!(ok >= 17, "{ok}/21 solved");
        assert!((31_680.0..=38_720.0).contains(&median), "median {median}");
    }

    #[test]
    fn same_seed_same_points_and_ask_is_idempotent() {
        let mut a = Cmaes::new(vec![0.5, -1.0, 2.0], 0.3, None, 7).unwrap();
        let mut b = Cmaes::new(vec![0.5, -1.0, 2.0], 0.3, None, 7).unwrap();
        for _ in 0..5 {
            let pa = a.ask().unwrap();
            assert_eq!(pa, a.ask().unwrap());
            let pb = b.ask().unwrap();
            assert_eq!(pa, pb);
            let v: Vec<f64> = pa.iter().map(|p| sphere(p)).collect();
            a.tell(&v).unwrap();
            b.tell(&v).unwrap();
        }
        assert_eq!(a.mean(), b.mean());
        let mut c = Cmaes::new(vec![0.5, -1.0, 2.0], 0.3, None, 8).unwrap();
        assert_ne!(
            c.ask().unwrap(),
            Cmaes::new(vec![0.5, -1.0, 2.0], 0.3, None, 7)
                .unwrap()
                .ask()
                .unwrap()
        );
    }

    #[test]
    fn default_parameters_are_the_tutorials() {
        // n = 10: λ = 10, μ = 5, μ_eff ≈ 3.1672 (tutorial Table 1 weights).
        let es = Cmaes::new(vec![0.0; 10], 1.0, None, 0).unwrap();
        assert_eq!(es.population(), 10);
        assert!((es.mu_eff() - 3.1672).abs() < 1e-4, "{}", es.mu_eff());
        assert_eq!(default_population(2), 6);
        assert_eq!(default_population(1), 4);
    }

    #[test]
    fn bad_settings_and_calls_are_errors() {
        assert!(matches!(
            Cmaes::new(vec![], 1.0, None, 0),
            Err(CmaesError::Mean(_))
        ));
        assert!(matches!(
            Cmaes::new(vec![f64::NAN], 1.0, None, 0),
            Err(CmaesError::Mean(_))
        ));
        assert_eq!(
            Cmaes::new(vec![0.0], 0.0, None, 0).unwrap_err(),
            CmaesError::Sigma0(0.0)
        );
        assert_eq!(
            Cmaes::new(vec![0.0], 1.0, Some(1), 0).unwrap_err(),
            CmaesError::Population(1)
        );
        let mut es = Cmaes::new(vec![0.0, 0.0], 1.0, None, 0).unwrap();
        assert_eq!(es.tell(&[1.0]), Err(CmaesError::NoPendingAsk));
        let pts = es.ask().unwrap();
        assert_eq!(
            es.tell(&[1.0]),
            Err(CmaesError::Count {
                told: 1,
                asked: pts.len()
            })
        );
        let mut v = vec![1.0; pts.len()];
        v[2] = f64::NAN;
        assert_eq!(es.tell(&v), Err(CmaesError::NaN { index: 2 }));
        // Still pending after the failed tells: the same points come back.
        assert_eq!(es.ask().unwrap(), pts);
    }

    #[test]
    fn stops_by_itself_on_a_flat_function() {
        let mut es = Cmaes::new(vec![1.0, 2.0, 3.0], 1.0, None, 3).unwrap();
        let mut g = 0;
        while let Some(p) = es.ask() {
            es.tell(&vec![4.0; p.len()]).unwrap();
            g += 1;
            assert!(g < 1000, "never stopped");
        }
        assert!(es.stopped().unwrap().contains(&Termination::TolFun));
    }
}
