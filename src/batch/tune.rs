//! Robust controller tuning by CMA-ES (`flexarm tune`).
//!
//! # The optimizer
//!
//! CMA-ES comes from the `cmaes` crate (0.2). That crate has no ask/tell interface: its
//! `next()` samples a generation and calls the objective once per point, and `next_parallel()`
//! calls it once per point from rayon's pool, so neither can hand flexarm a whole generation
//! at once. [`AskTell`] adapts it without touching its algorithm: the crate is deterministic
//! for a given seed (and `parallel_update = false`), so to *ask* for generation g the adapter
//! builds a fresh `CMAES` with the same options and replays generations 0 … g−1 with the
//! objective values already told (checking bit for bit that the replay samples the same
//! points), then lets it sample generation g with a recording objective. *Tell* stores the
//! values. The replay costs O(g) CMA-ES updates per generation — microseconds for the few
//! design variables here, negligible next to one generation of rollouts — and in exchange
//! each generation is one batch of population × Monte-Carlo rollouts run in parallel.
//!
//! [`BoundedCmaes`] maps CMA-ES's unbounded coordinates onto boxes by a reflection (a
//! triangle wave): with y = (x − lo)/(hi − lo) the normalized design variable,
//! x = lo + (hi − lo)·T(y), T(y) = 1 − |1 − (y mod 2)|, i.e. identity on [0, 1] and mirrored
//! at each bound (continuous, piecewise linear, period 2). The initial mean is the base
//! design (y0 = its normalized value) and each variable's initial step is its own fraction of
//! its range (`sigma0`): CMA-ES runs on u = y/k with k_i = sigma0_i / max(sigma0), so one
//! global σ0 = max(sigma0) gives every variable its own initial spread.

use cmaes::{CMAESOptions, DVector, TerminationReason};

/// Ask/tell driver of the `cmaes` crate (module docs: replay of the told generations).
#[derive(Debug, Clone)]
pub struct AskTell {
    mean0: Vec<f64>,
    sigma0: f64,
    population: usize,
    seed: u64,
    /// Told generations: the asked points and their values.
    told: Vec<(Vec<DVector<f64>>, Vec<f64>)>,
    /// Asked, not yet told.
    pending: Option<Vec<DVector<f64>>>,
    sigma: f64,
    mean: Vec<f64>,
    stopped: Option<Vec<TerminationReason>>,
}

impl AskTell {
    /// A driver starting at `mean0` with step size `sigma0`; `population` None: the crate's
    /// default 4 + ⌊3 ln n⌋. Errors name the offending setting.
    pub fn new(
        mean0: Vec<f64>,
        sigma0: f64,
        population: Option<usize>,
        seed: u64,
    ) -> Result<AskTell, String> {
        if mean0.is_empty() {
            return Err("no design variables".into());
        }
        if mean0.iter().any(|v| !v.is_finite()) {
            return Err(format!("initial mean {mean0:?} is not finite"));
        }
        if !(sigma0.is_normal() && sigma0 > 0.0) {
            return Err(format!("sigma0 = {sigma0} must be a positive number"));
        }
        let default_pop = CMAESOptions::new(mean0.clone(), sigma0).population_size;
        let population = population.unwrap_or(default_pop);
        if population < 2 {
            return Err(format!("population = {population} must be ≥ 2"));
        }
        let at = AskTell {
            sigma: sigma0,
            mean: mean0.clone(),
            mean0,
            sigma0,
            population,
            seed,
            told: vec![],
            pending: None,
            stopped: None,
        };
        // The crate validates the rest; fail here rather than at the first ask.
        at.options()
            .build(|_: &DVector<f64>| 0.0)
            .map_err(|e| format!("CMA-ES options: {e:?}"))?;
        Ok(at)
    }

    fn options(&self) -> CMAESOptions {
        CMAESOptions::new(self.mean0.clone(), self.sigma0)
            .population_size(self.population)
            .seed(self.seed)
            .parallel_update(false)
    }

    /// Points per generation (λ).
    pub fn population(&self) -> usize {
        self.population
    }

    /// Generations told so far.
    pub fn generations(&self) -> usize {
        self.told.len()
    }

    /// Step size σ of the distribution the last asked generation was sampled from.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Mean of the distribution the last asked generation was sampled from.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Why the crate stopped (its own termination criteria: TolFun, TolX, …), if it did.
    pub fn stopped(&self) -> Option<&[TerminationReason]> {
        self.stopped.as_deref()
    }

    /// The next generation's λ points, or None once the crate's termination criteria hold.
    /// Asking twice without telling returns the same points.
    pub fn ask(&mut self) -> Result<Option<Vec<Vec<f64>>>, String> {
        if let Some(p) = &self.pending {
            return Ok(Some(p.iter().map(|v| v.as_slice().to_vec()).collect()));
        }
        if self.stopped.is_some() {
            return Ok(None);
        }
        let mismatch = std::cell::Cell::new(false);
        // Replay: one closure answering from the told values in call order.
        let told = &self.told;
        let gen_ix = std::cell::Cell::new(0usize);
        let call_ix = std::cell::Cell::new(0usize);
        let recorded = std::cell::RefCell::new(Vec::<DVector<f64>>::new());
        let objective = |x: &DVector<f64>| -> f64 {
            let (g, i) = (gen_ix.get(), call_ix.get());
            call_ix.set(i + 1);
            match told.get(g) {
                Some((pts, vals)) => {
                    if pts.get(i) != Some(x) {
                        mismatch.set(true);
                    }
                    vals.get(i).copied().unwrap_or(0.0)
                }
                None => {
                    recorded.borrow_mut().push(x.clone());
                    0.0
                }
            }
        };
        let mut cm = self
            .options()
            .build(objective)
            .map_err(|e| format!("CMA-ES options: {e:?}"))?;
        for g in 0..told.len() {
            gen_ix.set(g);
            call_ix.set(0);
            if let Some(t) = cm.next() {
                if mismatch.get() {
                    return Err(replay_error(g));
                }
                if g + 1 == told.len() {
                    self.stopped = Some(t.reasons);
                    return Ok(None);
                }
                return Err(format!(
                    "CMA-ES replay stopped early at generation {g} ({:?})",
                    t.reasons
                ));
            }
        }
        if mismatch.get() {
            return Err(replay_error(told.len()));
        }
        let sigma = cm.sigma();
        let mean = cm.mean().as_slice().to_vec();
        gen_ix.set(told.len());
        call_ix.set(0);
        let _ = cm.next(); // samples (and records) the new generation; its update is discarded
        drop(cm);
        let pts = recorded.into_inner();
        if pts.len() != self.population {
            return Err(format!(
                "CMA-ES sampled {} points, expected {}",
                pts.len(),
                self.population
            ));
        }
        self.sigma = sigma;
        self.mean = mean;
        let out = pts.iter().map(|v| v.as_slice().to_vec()).collect();
        self.pending = Some(pts);
        Ok(Some(out))
    }

    /// The values of the points of the last [`ask`](Self::ask), in the same order. NaN is an
    /// error; +∞ is replaced by `f64::MAX` (ranked last, keeps the crate's statistics finite).
    pub fn tell(&mut self, values: &[f64]) -> Result<(), String> {
        let Some(pts) = self.pending.take() else {
            return Err("tell without a pending ask".into());
        };
        if values.len() != pts.len() {
            let n = pts.len();
            self.pending = Some(pts);
            return Err(format!("told {} values for {n} points", values.len()));
        }
        if values.iter().any(|v| v.is_nan()) {
            self.pending = Some(pts);
            return Err("an objective value is NaN".into());
        }
        let vals = values
            .iter()
            .map(|&v| if v.is_finite() { v } else { f64::MAX })
            .collect();
        self.told.push((pts, vals));
        Ok(())
    }
}

fn replay_error(g: usize) -> String {
    format!(
        "CMA-ES replay diverged at generation {g}: the crate sampled other points than before \
         (it is not deterministic for this seed)"
    )
}

/// A bounded design variable of [`BoundedCmaes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundedVar {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound (> lo).
    pub hi: f64,
    /// Initial value, in [lo, hi].
    pub x0: f64,
    /// Initial step as a fraction of hi − lo (> 0).
    pub sigma0: f64,
}

impl BoundedVar {
    /// Checks lo < hi (both finite), x0 ∈ [lo, hi] and sigma0 > 0; the message says which.
    pub fn validate(&self) -> Result<(), String> {
        let BoundedVar { lo, hi, x0, sigma0 } = *self;
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(format!("bounds [{lo}, {hi}] must be finite"));
        }
        if lo >= hi {
            return Err(format!(
                "bounds [{lo}, {hi}] are {} (need lo < hi)",
                if lo > hi { "reversed" } else { "empty" }
            ));
        }
        if !(x0.is_finite() && (lo..=hi).contains(&x0)) {
            return Err(format!(
                "the base value {x0} lies outside the bounds [{lo}, {hi}]"
            ));
        }
        if !(sigma0.is_finite() && sigma0 > 0.0) {
            return Err(format!(
                "sigma0 = {sigma0} must be a positive fraction of the range"
            ));
        }
        Ok(())
    }

    /// Normalized coordinate y → x (reflection at the bounds, module docs).
    pub fn from_unit(&self, y: f64) -> f64 {
        let m = y.rem_euclid(2.0);
        let t = 1.0 - (1.0 - m).abs();
        (self.lo + (self.hi - self.lo) * t).clamp(self.lo, self.hi)
    }

    /// x ∈ [lo, hi] → y ∈ [0, 1].
    pub fn to_unit(&self, x: f64) -> f64 {
        ((x - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)
    }
}

/// CMA-ES on a box, ask/tell (module docs: reflection mapping, per-variable steps).
#[derive(Debug, Clone)]
pub struct BoundedCmaes {
    vars: Vec<BoundedVar>,
    k: Vec<f64>,
    inner: AskTell,
}

impl BoundedCmaes {
    /// Starts at the variables' `x0`; `population` None: the crate's default.
    pub fn new(
        vars: &[BoundedVar],
        population: Option<usize>,
        seed: u64,
    ) -> Result<BoundedCmaes, String> {
        for (i, v) in vars.iter().enumerate() {
            v.validate().map_err(|e| format!("variable {i}: {e}"))?;
        }
        let smax = vars.iter().map(|v| v.sigma0).fold(0.0, f64::max);
        let k: Vec<f64> = vars.iter().map(|v| v.sigma0 / smax).collect();
        let u0 = vars
            .iter()
            .zip(&k)
            .map(|(v, k)| v.to_unit(v.x0) / k)
            .collect();
        Ok(BoundedCmaes {
            vars: vars.to_vec(),
            k,
            inner: AskTell::new(u0, smax, population, seed)?,
        })
    }

    /// Points per generation.
    pub fn population(&self) -> usize {
        self.inner.population()
    }

    /// σ of the last asked generation, in units of the largest `sigma0`'s variable range.
    pub fn sigma(&self) -> f64 {
        self.inner.sigma()
    }

    /// The distribution mean of the last asked generation, mapped into the box.
    pub fn mean(&self) -> Vec<f64> {
        self.map(self.inner.mean())
    }

    /// The crate's termination reasons once it stopped by itself.
    pub fn stopped(&self) -> Option<Vec<String>> {
        self.inner
            .stopped()
            .map(|r| r.iter().map(|x| format!("{x:?}")).collect())
    }

    fn map(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .zip(&self.vars)
            .zip(&self.k)
            .map(|((u, v), k)| v.from_unit(u * k))
            .collect()
    }

    /// The next generation's points inside the box; None once CMA-ES stopped by itself.
    pub fn ask(&mut self) -> Result<Option<Vec<Vec<f64>>>, String> {
        Ok(self
            .inner
            .ask()?
            .map(|pts| pts.iter().map(|u| self.map(u)).collect()))
    }

    /// The objective values of the last asked points, in order (minimized).
    pub fn tell(&mut self, values: &[f64]) -> Result<(), String> {
        self.inner.tell(values)
    }
}
