//! A scenario loaded with overrides, as `flexarm run` takes them: `--duration`, `--dt` and
//! `--set PATH=VALUE` (numbers at a sweep file's parameter paths, [`crate::batch::params`];
//! strings and booleans at their dotted TOML key). Every override is validated like the file
//! itself, and an error names the file, the key and the value.
//!
//! ```
//! use flexarm::scenario::overrides::load_with_overrides;
//! let p = std::path::Path::new("scenarios/trlfj_swarm.toml");
//! let set = ["controller.alpha=30".to_string()];
//! let sc = load_with_overrides(Some(p), Some(0.5), None, &set)?;
//! assert_eq!(sc.spec.simulation.duration, 0.5);
//! let err = load_with_overrides(Some(p), Some(-1.0), None, &[]).unwrap_err();
//! assert_eq!(err.to_string(), "--duration -1: must be a positive number of seconds");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::batch::params::{BaseScenario, ParamError, ParamPath};
use crate::model::input::shorten;
use crate::scenario::{Scenario, ScenarioError};
use std::path::Path;

/// Why a scenario could not be loaded with its overrides.
#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    /// `--duration` or `--dt` is not a positive number of seconds.
    #[error("{flag} {value}: must be a positive number of seconds")]
    NotPositive {
        /// `--duration` or `--dt`.
        flag: &'static str,
        /// The value given, s.
        value: f64,
    },
    /// A `--set` argument without `=`.
    #[error("--set '{text}': expected PATH=VALUE, e.g. controller.alpha=30")]
    Syntax {
        /// The argument (shortened).
        text: String,
    },
    /// The parameter path of a numeric `--set` does not parse.
    #[error("--set: {0}")]
    Path(#[source] ParamError),
    /// A string or boolean `--set` whose key is not a dotted TOML key.
    #[error(
        "--set '{key}': a string or boolean value needs a dotted TOML key, e.g. \
         simulation.backend=rapier"
    )]
    LiteralKey {
        /// The key given (shortened).
        key: String,
    },
    /// Overrides given without a scenario file.
    #[error(
        "--duration, --dt and --set need a scenario file (the built-in one is \
         scenarios/trlfj_appII_open_loop.toml)"
    )]
    NeedsFile,
    /// A numeric path that is not a settable number of the scenario.
    #[error("{file}: --set {source}")]
    NotSettable {
        /// The scenario file.
        file: String,
        /// Why (with the nearest valid paths).
        source: ParamError,
    },
    /// A string or boolean that cannot be set at its key.
    #[error("{file}: --set {key}: {why}")]
    Literal {
        /// The scenario file.
        file: String,
        /// The dotted key.
        key: String,
        /// What is in the way.
        why: LiteralError,
    },
    /// The scenario (with the overrides) does not validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// What is in the way of a string or boolean `--set` ([`OverrideError::Literal`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LiteralError {
    /// A segment of the dotted key holds a value, not a table.
    #[error("'{segment}' is not a table")]
    NotATable {
        /// The segment.
        segment: String,
    },
    /// The key names a table.
    #[error("'{key}' is a table, not a value")]
    IsTable {
        /// The last segment.
        key: String,
    },
    /// The key holds a number: the value given is not one.
    #[error("'{value}' is not a number")]
    IsNumber {
        /// The value given (shortened).
        value: String,
    },
}

/// Loads the scenario at `scenario` (None: the built-in one, [`Scenario::builtin`], which
/// takes no overrides) with `duration_s` (`simulation.duration`, s), `dt_s`
/// (`simulation.dt`, s) and `set` (`PATH=VALUE` texts) applied, as `flexarm run` does.
pub fn load_with_overrides(
    scenario: Option<&Path>,
    duration_s: Option<f64>,
    dt_s: Option<f64>,
    set: &[String],
) -> Result<Scenario, OverrideError> {
    let mut values: Vec<(ParamPath, f64)> = Vec::new();
    let mut literal: Vec<(String, toml::Value)> = Vec::new();
    for (flag, k, v) in [
        ("--duration", "simulation.duration", duration_s),
        ("--dt", "simulation.dt", dt_s),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                return Err(OverrideError::NotPositive { flag, value: v });
            }
            values.push((ParamPath::parse(k).map_err(OverrideError::Path)?, v));
        }
    }
    for s in set {
        let Some((k, v)) = s.split_once('=') else {
            return Err(OverrideError::Syntax { text: shorten(s) });
        };
        let (k, v) = (k.trim(), v.trim());
        if let Ok(x) = v.parse::<f64>() {
            values.push((ParamPath::parse(k).map_err(OverrideError::Path)?, x));
        } else {
            // A string or a boolean, at its literal TOML key.
            if k.is_empty()
                || !k
                    .split('.')
                    .all(|s| !s.is_empty() && s.chars().all(|c| c.is_alphanumeric() || c == '_'))
            {
                return Err(OverrideError::LiteralKey { key: shorten(k) });
            }
            let val = match v {
                "true" => toml::Value::Boolean(true),
                "false" => toml::Value::Boolean(false),
                _ => toml::Value::String(v.trim_matches('"').to_string()),
            };
            literal.push((k.to_string(), val));
        }
    }
    let Some(path) = scenario else {
        if values.is_empty() && literal.is_empty() {
            return Ok(Scenario::builtin());
        }
        return Err(OverrideError::NeedsFile);
    };
    if values.is_empty() && literal.is_empty() {
        return Ok(Scenario::load(path)?);
    }
    let mut base = BaseScenario::load(path)?;
    for (p, _) in &values {
        base.check_path(p)
            .map_err(|source| OverrideError::NotSettable {
                file: path.display().to_string(),
                source,
            })?;
    }
    for (k, v) in &literal {
        set_literal(&mut base.table, k, v.clone()).map_err(|why| OverrideError::Literal {
            file: path.display().to_string(),
            key: k.clone(),
            why,
        })?;
    }
    base.scenario_with(&values).map_err(|e| match e {
        // Only strings/booleans were set: name them as the key.
        ScenarioError::Invalid { file, key, message } if key.is_empty() => ScenarioError::Invalid {
            file,
            key: literal
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect::<Vec<_>>()
                .join(", "),
            message,
        }
        .into(),
        e => e.into(),
    })
}

/// Sets the string or boolean `v` at the dotted key `k` of a scenario table (tables on the way
/// are created); refuses to replace a table or a number (numbers go through the sweep paths).
/// The error says what is in the way.
fn set_literal(t: &mut toml::Table, k: &str, v: toml::Value) -> Result<(), LiteralError> {
    let mut segs: Vec<&str> = k.split('.').collect();
    let last = segs.pop().unwrap_or_default();
    let mut cur = t;
    for s in segs {
        cur = cur
            .entry(s.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .ok_or_else(|| LiteralError::NotATable {
                segment: s.to_string(),
            })?;
    }
    match cur.get(last) {
        Some(toml::Value::Table(_)) => Err(LiteralError::IsTable {
            key: last.to_string(),
        }),
        Some(toml::Value::Integer(_) | toml::Value::Float(_)) => Err(LiteralError::IsNumber {
            value: shorten(&v.to_string()),
        }),
        _ => {
            cur.insert(last.to_string(), v);
            Ok(())
        }
    }
}
