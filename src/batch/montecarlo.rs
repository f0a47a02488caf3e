//! Monte Carlo sampling of uncertain parameters (seeded, reproducible).
//!
//! Sample `s` of a sweep draws its values from a `ChaCha8Rng` seeded with
//! [`sample_seed`]`(seed, s)`, one draw per parameter in the order the `[monte_carlo]` table
//! lists them; so a sample's values depend only on (seed, sample, the list of
//! distributions), and every grid point sees the same plants (common random numbers).

use super::params::{BaseScenario, ParamPath};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Distribution of one uncertain parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distribution {
    /// Gaussian with this mean and standard deviation (in the parameter's unit).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation, ≥ 0.
        std: f64,
    },
    /// Gaussian relative to the base value: base × N(mean_scale, std_scale²).
    NormalScale {
        /// Mean factor (1 = the base value).
        mean_scale: f64,
        /// Standard deviation of the factor, ≥ 0.
        std_scale: f64,
    },
    /// Uniform on [lo, hi] (the parameter's unit).
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound, ≥ lo.
        hi: f64,
    },
    /// Uniform relative to the base value: base × U(lo, hi).
    UniformScale {
        /// Lower factor.
        lo: f64,
        /// Upper factor, ≥ lo.
        hi: f64,
    },
}

impl Distribution {
    /// True for the forms that multiply the base value.
    pub fn is_scale(&self) -> bool {
        matches!(
            self,
            Distribution::NormalScale { .. } | Distribution::UniformScale { .. }
        )
    }
}

/// A `[monte_carlo]` entry that is wrong: the key (as the file spells it, with the
/// distribution's field) and the value in the way. The arm and piezo sweeps and `tune` parse
/// their Monte Carlo tables with this one parser.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum McError {
    /// A bound or moment is not a number.
    #[error("{key}: expected a number, found a {found}")]
    NotNumber {
        /// The key.
        key: String,
        /// The TOML type found.
        found: &'static str,
    },
    /// A bound or moment is not finite.
    #[error("{key}: {value} is not a finite number")]
    NotFinite {
        /// The key.
        key: String,
        /// The value.
        value: f64,
    },
    /// A range is not `[lo, hi]`.
    #[error("{key}: expected [lo, hi]")]
    NotRange {
        /// The key.
        key: String,
    },
    /// A range with lo > hi.
    #[error("{key}: reversed range [{lo}, {hi}] (lo > hi)")]
    Reversed {
        /// The key.
        key: String,
        /// Lower bound given.
        lo: f64,
        /// Upper bound given.
        hi: f64,
    },
    /// The value is not a one-entry table naming a distribution.
    #[error(
        "{key}: expected one of {{ normal = {{ mean, std }} }}, {{ normal = {{ mean_scale, \
         std_scale }} }}, {{ uniform = [lo, hi] }}, {{ uniform_scale = [lo, hi] }}"
    )]
    NotDistribution {
        /// The key.
        key: String,
    },
    /// `normal = …` is not a table.
    #[error("{key}.normal: expected a table {{ mean, std }}")]
    NormalNotTable {
        /// The key.
        key: String,
    },
    /// `normal` has a field other than mean, std, mean_scale, std_scale.
    #[error("{key}.normal.{field}: unknown key (mean, std or mean_scale, std_scale)")]
    NormalField {
        /// The key.
        key: String,
        /// The unknown field.
        field: String,
    },
    /// `normal` mixes the absolute and the scale forms, or lacks one moment.
    #[error("{key}.normal: give either mean and std, or mean_scale and std_scale")]
    NormalMoments {
        /// The key.
        key: String,
    },
    /// A negative standard deviation.
    #[error("{key}.normal: negative standard deviation {std}")]
    NegativeStd {
        /// The key.
        key: String,
        /// The value given.
        std: f64,
    },
    /// An unknown distribution name.
    #[error("{key}: unknown distribution '{kind}' (normal, uniform, uniform_scale)")]
    UnknownKind {
        /// The key.
        key: String,
        /// The name given.
        kind: String,
    },
    /// A `*_scale` form on a key the base has no value for.
    #[error(
        "{key}: a *_scale distribution needs a base value, and the base has none for this \
         key; give absolute bounds instead"
    )]
    NoBaseValue {
        /// The key.
        key: String,
    },
    /// `samples` or `seed` is wrong.
    #[error("{key}: {why}")]
    Count {
        /// `monte_carlo.samples` or `monte_carlo.seed`.
        key: &'static str,
        /// What is wrong (with the value).
        why: String,
    },
}

fn num(v: &toml::Value, key: &str) -> Result<f64, McError> {
    let x = match v {
        toml::Value::Integer(i) => *i as f64,
        toml::Value::Float(f) => *f,
        other => {
            return Err(McError::NotNumber {
                key: key.to_string(),
                found: other.type_str(),
            });
        }
    };
    if !x.is_finite() {
        return Err(McError::NotFinite {
            key: key.to_string(),
            value: x,
        });
    }
    Ok(x)
}

fn pair(v: &toml::Value, key: &str) -> Result<(f64, f64), McError> {
    let a = v
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(|| McError::NotRange {
            key: key.to_string(),
        })?;
    let lo = num(&a[0], key)?;
    let hi = num(&a[1], key)?;
    if lo > hi {
        return Err(McError::Reversed {
            key: key.to_string(),
            lo,
            hi,
        });
    }
    Ok((lo, hi))
}

/// Parses `{ normal = { mean_scale, std_scale } }`, `{ normal = { mean, std } }`,
/// `{ uniform = [lo, hi] }`, `{ uniform_scale = [lo, hi] }` (scale forms multiply the base
/// value). `key` names the parameter in error messages.
pub fn parse_distribution(v: &toml::Value, key: &str) -> Result<Distribution, McError> {
    let key_s = || key.to_string();
    let (kind, body) = v
        .as_table()
        .filter(|t| t.len() == 1)
        .and_then(|t| t.iter().next())
        .ok_or_else(|| McError::NotDistribution { key: key_s() })?;
    match kind.as_str() {
        "normal" => {
            let b = body
                .as_table()
                .ok_or_else(|| McError::NormalNotTable { key: key_s() })?;
            let get = |k: &str| -> Result<Option<f64>, McError> {
                b.get(k)
                    .map(|x| num(x, &format!("{key}.normal.{k}")))
                    .transpose()
            };
            for k in b.keys() {
                if !["mean", "std", "mean_scale", "std_scale"].contains(&k.as_str()) {
                    return Err(McError::NormalField {
                        key: key_s(),
                        field: k.clone(),
                    });
                }
            }
            let d = match (
                get("mean")?,
                get("std")?,
                get("mean_scale")?,
                get("std_scale")?,
            ) {
                (Some(mean), Some(std), None, None) => Distribution::Normal { mean, std },
                (None, None, Some(mean_scale), Some(std_scale)) => Distribution::NormalScale {
                    mean_scale,
                    std_scale,
                },
                _ => return Err(McError::NormalMoments { key: key_s() }),
            };
            match d {
                Distribution::Normal { std, .. }
                | Distribution::NormalScale { std_scale: std, .. }
                    if std < 0.0 =>
                {
                    Err(McError::NegativeStd { key: key_s(), std })
                }
                d => Ok(d),
            }
        }
        "uniform" => {
            let (lo, hi) = pair(body, &format!("{key}.uniform"))?;
            Ok(Distribution::Uniform { lo, hi })
        }
        "uniform_scale" => {
            let (lo, hi) = pair(body, &format!("{key}.uniform_scale"))?;
            Ok(Distribution::UniformScale { lo, hi })
        }
        other => Err(McError::UnknownKind {
            key: key_s(),
            kind: other.to_string(),
        }),
    }
}

/// `samples` (required, ≥ 1) and `seed` (default 0) of a `[monte_carlo]` table, as both sweep
/// families spell them; the error names the key.
pub fn samples_and_seed(t: &toml::Table) -> Result<(usize, u64), McError> {
    let count = |key: &'static str, why: String| McError::Count { key, why };
    let samples = match t.get("samples") {
        Some(toml::Value::Integer(n)) if *n >= 1 => *n as usize,
        Some(toml::Value::Integer(n)) => {
            return Err(count(
                "monte_carlo.samples",
                format!("{n}: needs at least 1 sample"),
            ));
        }
        Some(_) => {
            return Err(count(
                "monte_carlo.samples",
                "must be a whole number ≥ 1".into(),
            ));
        }
        None => {
            return Err(count(
                "monte_carlo.samples",
                "missing (plants per grid point)".into(),
            ));
        }
    };
    let seed = match t.get("seed") {
        Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
        Some(_) => {
            return Err(count(
                "monte_carlo.seed",
                "must be a whole number ≥ 0".into(),
            ));
        }
        None => 0,
    };
    Ok((samples, seed))
}

/// splitmix64 finalizer.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The RNG seed of MC sample `sample` (0-based) of a sweep with seed `seed`: a splitmix64
/// hash of both, so neighbouring samples get unrelated streams.
pub fn sample_seed(seed: u64, sample: usize) -> u64 {
    mix(mix(seed) ^ (sample as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

/// Values of MC sample `sample` (0-based): depend only on (seed, sample), so every grid
/// point sees the same plants (common random numbers). Deterministic:
/// `rand_chacha::ChaCha8Rng`. Scale forms need a base value (error otherwise).
pub fn sample_values(
    dists: &[(ParamPath, Distribution)],
    base: &BaseScenario,
    seed: u64,
    sample: usize,
) -> Result<Vec<(ParamPath, f64)>, McError> {
    draw(dists, |p| base.base_value(p), seed, sample)
}

/// The draws of MC sample `sample` for any family of parameters: `base_value` gives the
/// nominal value of a key (for the `*_scale` forms). One uniform and one standard normal
/// are drawn per key, in the order of `dists`, whatever the distribution kind, so the
/// stream of a key does not depend on the kinds of the others. The arm sweeps
/// ([`sample_values`]) and the piezo sweeps draw through this one function.
pub fn draw<K: Clone + std::fmt::Display>(
    dists: &[(K, Distribution)],
    base_value: impl Fn(&K) -> Option<f64>,
    seed: u64,
    sample: usize,
) -> Result<Vec<(K, f64)>, McError> {
    let mut rng = ChaCha8Rng::seed_from_u64(sample_seed(seed, sample));
    let mut out = Vec::with_capacity(dists.len());
    for (p, d) in dists {
        let base_v = || base_value(p).ok_or_else(|| McError::NoBaseValue { key: p.to_string() });
        // Draw first, so that the stream does not depend on the distribution kinds.
        let u: f64 = rng.random();
        let z: f64 = rng.sample(StandardNormal);
        let v = match *d {
            Distribution::Normal { mean, std } => mean + std * z,
            Distribution::NormalScale {
                mean_scale,
                std_scale,
            } => base_v()? * (mean_scale + std_scale * z),
            Distribution::Uniform { lo, hi } => lo + (hi - lo) * u,
            Distribution::UniformScale { lo, hi } => base_v()? * (lo + (hi - lo) * u),
        };
        out.push((p.clone(), v));
    }
    Ok(out)
}
