//! Robust aggregates over Monte Carlo samples and Pareto fronts.

use serde::{Deserialize, Serialize};

/// How the values of one objective over the MC samples of a grid point are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Robust {
    /// The largest value (worst case).
    Worst,
    /// The arithmetic mean.
    Mean,
    /// Conditional value at risk at 95 %: the mean of the ⌈0.05·n⌉ largest values (at
    /// least one), i.e. the mean of the worst 5 % tail.
    Cvar95,
}

impl Robust {
    /// Parses "worst" | "mean" | "cvar95".
    pub fn parse(s: &str) -> Option<Robust> {
        match s {
            "worst" => Some(Robust::Worst),
            "mean" => Some(Robust::Mean),
            "cvar95" => Some(Robust::Cvar95),
            _ => None,
        }
    }

    /// The name as in sweep files and summary.json.
    pub fn name(&self) -> &'static str {
        match self {
            Robust::Worst => "worst",
            Robust::Mean => "mean",
            Robust::Cvar95 => "cvar95",
        }
    }
}

/// Robust aggregate of one objective over MC samples. Unstable samples (or samples that
/// lack the metric) enter as +inf, and NaN counts as +inf: so worst, mean and cvar95 are
/// +inf as soon as one sample is unstable (cvar95 always includes the largest value).
/// An empty slice gives NaN (no evidence).
pub fn aggregate(values: &[f64], r: Robust) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let clean = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
    match r {
        Robust::Worst => values
            .iter()
            .copied()
            .map(clean)
            .fold(f64::NEG_INFINITY, f64::max),
        Robust::Mean => values.iter().copied().map(clean).sum::<f64>() / values.len() as f64,
        Robust::Cvar95 => {
            let mut v: Vec<f64> = values.iter().copied().map(clean).collect();
            v.sort_by(|a, b| b.total_cmp(a));
            let k = (0.05 * v.len() as f64).ceil().max(1.0) as usize;
            v[..k].iter().sum::<f64>() / k as f64
        }
    }
}

/// Indices (ascending) of the non-dominated points, minimizing every column: point i is
/// dominated when some j is ≤ in every column and < in at least one. NaN counts as +inf;
/// equal points are all kept. Points of differing length are compared on the common columns.
pub fn pareto_front(points: &[Vec<f64>]) -> Vec<usize> {
    let clean = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
    let dominates = |a: &[f64], b: &[f64]| {
        let mut strict = false;
        for (x, y) in a.iter().zip(b) {
            let (x, y) = (clean(*x), clean(*y));
            if x > y {
                return false;
            }
            if x < y {
                strict = true;
            }
        }
        strict
    };
    (0..points.len())
        .filter(|&i| !(0..points.len()).any(|j| j != i && dominates(&points[j], &points[i])))
        .collect()
}
