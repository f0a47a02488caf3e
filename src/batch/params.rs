//! Parameter paths into a scenario's TOML and the base scenario of a sweep.
//!
//! A path is a dotted list of TOML keys with an optional `[i]` index on any segment, e.g.
//! `controller.alpha`, `controller.beta[0]`, `plant.true_friction.elbow.scale`,
//! `robot.joints.shoulder.stiffness`. Paths starting with `robot.` are short for
//! `plant.robot.…` (the true arm; the controllers keep the URDF's values).
//!
//! Setting a value ([`BaseScenario::table_with`]):
//! * missing intermediate tables are created;
//! * a scalar set on an array (e.g. `controller.alpha` on `alpha = [20, 20, 20]`) sets every
//!   entry; `controller.beta[0]` sets one entry (a missing array is first created from its
//!   schema default, see [`BaseScenario::base_value`]);
//! * a value set where the TOML has an integer stays an integer when it is integral (e.g.
//!   `trajectory.shoulder.order`), otherwise it becomes a float.

use crate::model::{Model, urdf};
use crate::scenario::{Scenario, ScenarioError, ScenarioSpec, parse_spec};
use std::path::{Path, PathBuf};

/// Why a parameter path does not parse, or names no settable number of a scenario; the
/// message quotes the path (and the offending part).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// The path is empty.
    #[error("empty parameter path")]
    Empty,
    /// An index without its closing bracket.
    #[error("'{path}': segment '{segment}' must end with ']' after its index")]
    Bracket {
        /// The path.
        path: String,
        /// The segment.
        segment: String,
    },
    /// An index that is not a whole number.
    #[error("'{path}': index '[{index}]' must be a whole number ≥ 0")]
    Index {
        /// The path.
        path: String,
        /// The text between the brackets.
        index: String,
    },
    /// Two dots in a row (or a leading / trailing dot).
    #[error("'{path}': empty key between dots")]
    EmptyKey {
        /// The path.
        path: String,
    },
    /// A key with characters a TOML bare key cannot hold.
    #[error("'{path}': key '{key}' may only hold letters, digits, '_' and '-'")]
    Key {
        /// The path.
        path: String,
        /// The key.
        key: String,
    },
    /// The path parses but names no settable number of the scenario.
    #[error(
        "'{path}' is not a settable number of this scenario ({why}); nearest valid paths: {}",
        nearest.join(", ")
    )]
    NotSettable {
        /// The path as written.
        path: String,
        /// Why (what the scenario has there, or what the scenario check says).
        why: String,
        /// The valid paths nearest to it.
        nearest: Vec<String>,
    },
}

/// One segment of a [`ParamPath`]: a TOML key and an optional array index.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Segment {
    /// The TOML key.
    pub key: String,
    /// Array index (`key[i]`), 0-based.
    pub index: Option<usize>,
}

/// A validated parameter path: dotted scenario keys with optional `[i]` index, e.g.
/// `"controller.alpha"`, `"controller.beta[0]"`, `"plant.true_friction.elbow.scale"`,
/// `"robot.joints.shoulder.stiffness"` (alias of `"plant.robot.joints.shoulder.stiffness"`).
///
/// Equality and ordering compare the text as written first, then the resolved segments.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamPath {
    text: String,
    segments: Vec<Segment>,
}

impl ParamPath {
    /// Parses a path; the error says what is wrong with the text.
    pub fn parse(s: &str) -> Result<ParamPath, ParamError> {
        let text = s.trim();
        if text.is_empty() {
            return Err(ParamError::Empty);
        }
        let mut segments = Vec::new();
        for part in text.split('.') {
            let (key, index) = match part.find('[') {
                Some(open) => {
                    let Some(inner) = part[open + 1..].strip_suffix(']') else {
                        return Err(ParamError::Bracket {
                            path: text.into(),
                            segment: part.into(),
                        });
                    };
                    let i: usize = inner.parse().map_err(|_| ParamError::Index {
                        path: text.into(),
                        index: inner.into(),
                    })?;
                    (&part[..open], Some(i))
                }
                None => (part, None),
            };
            if key.is_empty() {
                return Err(ParamError::EmptyKey { path: text.into() });
            }
            if !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(ParamError::Key {
                    path: text.into(),
                    key: key.into(),
                });
            }
            segments.push(Segment {
                key: key.to_string(),
                index,
            });
        }
        if segments[0].key == "robot" && segments.len() > 1 {
            segments.insert(
                0,
                Segment {
                    key: "plant".into(),
                    index: None,
                },
            );
        }
        Ok(ParamPath {
            text: text.to_string(),
            segments,
        })
    }

    /// The path as the user wrote it.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// The resolved segments (`robot.…` expanded to `plant.robot.…`).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The resolved path as text (e.g. `plant.robot.joints.shoulder.stiffness`).
    pub fn resolved(&self) -> String {
        self.segments
            .iter()
            .map(|s| match s.index {
                Some(i) => format!("{}[{i}]", s.key),
                None => s.key.clone(),
            })
            .collect::<Vec<_>>()
            .join(".")
    }
}

impl std::fmt::Display for ParamPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// Why the `base` of a sweep or tune file cannot be loaded; the message names that file, the
/// key `base` and the path as written.
#[derive(Debug, thiserror::Error)]
pub enum BaseError {
    /// There is no file at the path.
    #[error(
        "{file}: key 'base': \"{base}\": no such file ({resolved} from the directory of {file}, \
         {dir}); a relative path is resolved against the directory of the file that names it, \
         not the current directory"
    )]
    Missing {
        /// The sweep or tune file.
        file: String,
        /// `base` as written (shortened).
        base: String,
        /// The path it resolves to.
        resolved: String,
        /// The directory it was resolved against (absolute where it exists).
        dir: String,
    },
    /// The file is not a scenario.
    #[error("{file}: key 'base': \"{base}\" is {what}, but base must be a scenario file")]
    Kind {
        /// The sweep or tune file.
        file: String,
        /// `base` as written (shortened).
        base: String,
        /// What the file is ([`crate::scenario::kind::FileKind::describe`]).
        what: &'static str,
    },
    /// The base scenario itself does not load or validate.
    #[error("{file}: key 'base': \"{base}\": {source}")]
    Scenario {
        /// The sweep or tune file.
        file: String,
        /// `base` as written (shortened).
        base: String,
        /// The scenario's own error (its file, key and value).
        source: Box<ScenarioError>,
    },
}

/// Loads `base`, the value of the `base` key of the sweep or tune file `file` (a path relative
/// to that file's directory), checking that it is a scenario file.
pub fn load_base(file: &Path, base: &str) -> Result<BaseScenario, BaseError> {
    use crate::model::input::shorten;
    use crate::scenario::kind::{FileKind, detect_kind};
    let resolved = urdf::resolve_relative(file, base);
    let shown = || (file.display().to_string(), shorten(base));
    if !resolved.is_file() {
        let dir = file.parent().filter(|d| !d.as_os_str().is_empty());
        let dir = dir.unwrap_or(Path::new("."));
        let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
        let (file, base) = shown();
        return Err(BaseError::Missing {
            file,
            base,
            resolved: shorten(&resolved.display().to_string()),
            dir: dir.display().to_string(),
        });
    }
    if let Ok(k) = detect_kind(&resolved)
        && k != FileKind::Scenario
    {
        let (file, base) = shown();
        return Err(BaseError::Kind {
            file,
            base,
            what: k.describe(),
        });
    }
    BaseScenario::load(&resolved).map_err(|source| {
        let (file, base) = shown();
        BaseError::Scenario {
            file,
            base,
            source: Box::new(source),
        }
    })
}

/// The base scenario of a sweep: its TOML table and its robot, loaded once.
#[derive(Debug, Clone)]
pub struct BaseScenario {
    /// The scenario file.
    pub file: std::path::PathBuf,
    /// Its TOML table as written (the `robot` key made absolute, so that scenarios built
    /// from it load from anywhere).
    pub table: toml::Table,
    /// The robot as its URDF describes it (shared by every rollout).
    pub model: Model,
    /// The base scenario, validated.
    pub scenario: Scenario,
    /// Feed-forward tables shared by the rollouts (built once per distinct desired motion).
    pub ff_cache: std::sync::Arc<crate::scenario::build::FeedForwardCache>,
    /// Every settable numeric path of this scenario, resolved (for suggestions).
    catalogue: Vec<String>,
}

impl BaseScenario {
    /// Loads a scenario file and its URDF (relative to the file) and validates it.
    pub fn load(path: &Path) -> Result<BaseScenario, ScenarioError> {
        let file = path.display().to_string();
        let text = crate::scenario::read_toml_file(path)?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| ScenarioError::Parse {
            file: file.clone(),
            message: crate::model::input::clip_lines(e.to_string().trim_end(), 200),
        })?;
        let spec = parse_spec(&text, &file)?;
        let urdf_path: PathBuf = crate::scenario::robot_path(path, &spec.robot)?;
        let model = urdf::load_file(&urdf_path)?;
        let abs = std::fs::canonicalize(&urdf_path).unwrap_or(urdf_path);
        table.insert(
            "robot".into(),
            toml::Value::String(abs.display().to_string()),
        );
        let scenario = Scenario::assemble(spec, file, model.clone())?;
        let mut base = BaseScenario {
            file: path.to_path_buf(),
            table,
            model,
            scenario,
            ff_cache: Default::default(),
            catalogue: Vec::new(),
        };
        base.catalogue = base.build_catalogue();
        Ok(base)
    }

    /// Every settable numeric path of this scenario (resolved form, sorted): the numeric
    /// leaves of the base TOML plus the schema's optional numeric keys for this robot's
    /// joints and links and this controller kind.
    pub fn catalogue(&self) -> &[String] {
        &self.catalogue
    }

    fn build_catalogue(&self) -> Vec<String> {
        let mut out = Vec::new();
        fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
            match v {
                toml::Value::Integer(_) | toml::Value::Float(_) => out.push(prefix.to_string()),
                toml::Value::Array(a) if a.iter().all(is_number) && !a.is_empty() => {
                    out.push(prefix.to_string());
                    for i in 0..a.len() {
                        out.push(format!("{prefix}[{i}]"));
                    }
                }
                toml::Value::Table(t) => {
                    for (k, v) in t {
                        let p = if prefix.is_empty() {
                            k.clone()
                        } else {
                            format!("{prefix}.{k}")
                        };
                        walk(&p, v, out);
                    }
                }
                _ => {}
            }
        }
        walk("", &toml::Value::Table(self.table.clone()), &mut out);
        let m = &self.model;
        for j in &m.joints {
            let jp = format!("plant.robot.joints.{}", j.name);
            if j.compliance.is_some() {
                out.push(format!("{jp}.stiffness"));
                out.push(format!("{jp}.damping"));
            }
            if j.rotor.is_some() {
                out.push(format!("{jp}.rotor_inertia"));
                out.push(format!("{jp}.gear_ratio"));
            }
            if j.friction.is_some() || j.coulomb_friction > 0.0 {
                for sec in ["true_friction", "model_friction"] {
                    // `scale` and the law's parameters.
                    for k in std::iter::once("scale").chain(crate::friction::PARAMETERS) {
                        out.push(format!("plant.{sec}.{}.{k}", j.name));
                    }
                }
            }
        }
        for f in &m.frames {
            if let Some(b) = f.body {
                out.push(format!("plant.robot.links.{}.added_mass", f.name));
                if m.flexible_link(b).is_some() && m.bodies[b].link == f.name {
                    out.push(format!("plant.robot.links.{}.ei_scale", f.name));
                }
            }
        }
        for k in [
            "plant.control_rate_hz",
            "plant.encoder_resolution_rad",
            "plant.velocity_filter_hz",
            "simulation.dt",
            "simulation.duration",
        ] {
            out.push(k.into());
        }
        for i in 0..3 {
            out.push(format!("gravity[{i}]"));
        }
        out.push("gravity".into());
        use crate::scenario::ControllerSpec as C;
        match &self.scenario.spec.controller {
            C::Swarm { .. } => {
                for k in ["alpha", "beta"] {
                    out.push(format!("controller.{k}"));
                    for i in 0..3 {
                        out.push(format!("controller.{k}[{i}]"));
                    }
                }
                out.push("controller.update_period".into());
                out.push("controller.freeze_at".into());
                for j in &m.joints {
                    for i in 0..3 {
                        out.push(format!("controller.initial_gains.{}[{i}]", j.name));
                    }
                }
            }
            C::Composite { .. } => {
                out.push("controller.fast_kp".into());
                out.push("controller.fast_zeta".into());
            }
            _ => {}
        }
        for j in &m.joints {
            for sec in ["q_link", "q_motor", "v_link", "v_motor"] {
                out.push(format!("initial.{sec}.{}", j.name));
            }
        }
        out.sort();
        out.dedup();
        out
    }

    /// The valid paths nearest to `p` (at most `n`), by string similarity.
    pub fn nearest_paths(&self, p: &ParamPath, n: usize) -> Vec<String> {
        let target = p.resolved();
        let mut scored: Vec<(f64, &String)> = self
            .catalogue
            .iter()
            .map(|c| (strsim::jaro_winkler(&target, c), c))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(b.1)));
        scored.into_iter().take(n).map(|(_, c)| c.clone()).collect()
    }

    /// Ok if the path names a settable number of this scenario; else a message listing the
    /// valid paths nearest to it.
    pub fn check_path(&self, p: &ParamPath) -> Result<(), ParamError> {
        let fail = |why: String| {
            Err(ParamError::NotSettable {
                path: p.as_str().to_string(),
                why,
                nearest: self.nearest_paths(p, 5),
            })
        };
        if let Some(v) = lookup(&self.table, p.segments())
            && !(is_number(v) || matches!(v, toml::Value::Array(a) if a.iter().all(is_number)))
        {
            return fail(format!("the scenario has a {} there", v.type_str()));
        }
        let probe = self.base_value(p).unwrap_or(1.0);
        let table = match set_in(&self.table, p, probe) {
            Ok(t) => t,
            Err(e) => return fail(e.to_string()),
        };
        match toml::Value::Table(table).try_into::<ScenarioSpec>() {
            Ok(spec) => {
                match Scenario::assemble(spec, self.file.display().to_string(), self.model.clone())
                {
                    Ok(_) => Ok(()),
                    Err(e) => fail(e.to_string()),
                }
            }
            Err(e) => fail(e.to_string().trim_end().replace('\n', " ")),
        }
    }

    /// The value the path has in the base scenario (TOML value, schema default, or for
    /// `robot.*` the URDF value), if any. For an unindexed array the first entry.
    pub fn base_value(&self, p: &ParamPath) -> Option<f64> {
        if let Some(v) = lookup(&self.table, p.segments()) {
            return match v {
                toml::Value::Array(a) => a.first().and_then(as_f64),
                v => as_f64(v),
            };
        }
        let segs: Vec<&str> = p.segments().iter().map(|s| s.key.as_str()).collect();
        let sc = &self.scenario;
        let m = &self.model;
        match segs.as_slice() {
            ["controller", "alpha" | "beta"] => Some(20.0),
            ["controller", "update_period"] => Some(0.01),
            ["controller", "fast_kp"] => Some(1.0),
            ["controller", "fast_zeta"] => Some(0.7),
            ["gravity"] => Some(0.0),
            ["initial", _, _] => Some(0.0),
            ["plant", "robot", "links", _, "added_mass"] => Some(0.0),
            ["plant", "robot", "links", _, "ei_scale"] => Some(1.0),
            ["plant", "robot", "joints", j, field] => {
                let jt = &m.joints[m.joint_index(j)?];
                match *field {
                    "stiffness" => jt.compliance.map(|c| c.stiffness),
                    "damping" => jt.compliance.map(|c| c.damping),
                    "rotor_inertia" => jt.rotor.map(|r| r.inertia),
                    "gear_ratio" => jt.rotor.map(|r| r.gear_ratio),
                    _ => None,
                }
            }
            [
                "plant",
                sec @ ("true_friction" | "model_friction"),
                j,
                field,
            ] => {
                let ji = m.joint_index(j)?;
                let f = if *sec == "true_friction" {
                    sc.true_friction(ji)?
                } else {
                    sc.model_friction(ji)?
                };
                match *field {
                    "scale" => Some(1.0),
                    "stiction" => Some(f.positive.stiction),
                    "coulomb" => Some(f.positive.coulomb),
                    "stribeck_velocity" => Some(f.positive.stribeck_velocity),
                    "viscous" => Some(f.positive.viscous),
                    "stiction_neg" => Some(f.negative.stiction),
                    "coulomb_neg" => Some(f.negative.coulomb),
                    "stribeck_velocity_neg" => Some(f.negative.stribeck_velocity),
                    "viscous_neg" => Some(f.negative.viscous),
                    "sigma0" => Some(f.sigma0),
                    "sigma1" => Some(f.sigma1),
                    "stiction_end" => Some(f.stiction_end.map_or(f.positive.stiction, |s| s.0)),
                    "stiction_end_neg" => Some(f.stiction_end.map_or(f.negative.stiction, |s| s.1)),
                    _ => None,
                }
            }
            _ => None,
        }
    }

    /// The base TOML with these values set (paths that cannot be set are skipped; check
    /// them with [`BaseScenario::check_path`] first).
    pub fn table_with(&self, values: &[(ParamPath, f64)]) -> toml::Table {
        let mut t = self.table.clone();
        for (p, v) in values {
            if let Ok(n) = set_in(&t, p, *v) {
                t = n;
            }
        }
        t
    }

    /// The validated scenario with these values set (errors name the path and value).
    pub fn scenario_with(&self, values: &[(ParamPath, f64)]) -> Result<Scenario, ScenarioError> {
        let file = self.file.display().to_string();
        let what = || {
            values
                .iter()
                .map(|(p, v)| format!("{p} = {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut t = self.table.clone();
        for (p, v) in values {
            t = set_in(&t, p, *v).map_err(|m| ScenarioError::Invalid {
                file: file.clone(),
                key: p.as_str().to_string(),
                message: format!("cannot set {v}: {m}"),
            })?;
        }
        let spec: ScenarioSpec =
            toml::Value::Table(t)
                .try_into()
                .map_err(|e: toml::de::Error| ScenarioError::Invalid {
                    file: file.clone(),
                    key: what(),
                    message: e.to_string().trim_end().replace('\n', " "),
                })?;
        Scenario::assemble(spec, file.clone(), self.model.clone()).map_err(|e| match e {
            // Already names the file and the key: say which settings led there, once.
            ScenarioError::Invalid { key, message, .. } => ScenarioError::Invalid {
                file: file.clone(),
                key,
                message: format!("{message} (with {})", what()),
            },
            e => ScenarioError::Invalid {
                file: file.clone(),
                key: what(),
                message: e.to_string(),
            },
        })
    }
}

fn is_number(v: &toml::Value) -> bool {
    matches!(v, toml::Value::Integer(_) | toml::Value::Float(_))
}

fn as_f64(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// The value at `segs` in `t`, if present.
fn lookup<'a>(t: &'a toml::Table, segs: &[Segment]) -> Option<&'a toml::Value> {
    let (first, rest) = segs.split_first()?;
    let mut v = t.get(&first.key)?;
    if let Some(i) = first.index {
        v = v.as_array()?.get(i)?;
    }
    for s in rest {
        v = v.as_table()?.get(&s.key)?;
        if let Some(i) = s.index {
            v = v.as_array()?.get(i)?;
        }
    }
    Some(v)
}

/// Schema defaults of array keys that may be missing from the TOML.
fn default_array(resolved_prefix: &str) -> Option<Vec<toml::Value>> {
    match resolved_prefix {
        "controller.alpha" | "controller.beta" => Some(vec![toml::Value::Float(20.0); 3]),
        "gravity" => Some(vec![toml::Value::Float(0.0); 3]),
        _ => None,
    }
}

/// A number of the same TOML type as `old` where that is exact.
fn number_like(old: Option<&toml::Value>, v: f64) -> toml::Value {
    match old {
        Some(toml::Value::Integer(_)) if v.fract() == 0.0 && v.abs() < 9.0e15 => {
            toml::Value::Integer(v as i64)
        }
        _ => toml::Value::Float(v),
    }
}

/// Why a number cannot be set at a path of a scenario table ([`BaseScenario::scenario_with`]):
/// the part of the path in the way (`prefix`) and what is there.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SetError {
    /// An array that holds other than numbers.
    #[error("'{prefix}' is not an array of numbers")]
    NotNumbers {
        /// The path up to the array.
        prefix: String,
    },
    /// A value that is not a number.
    #[error("'{prefix}' is a {found}")]
    NotNumber {
        /// The path up to the value.
        prefix: String,
        /// Its TOML type.
        found: &'static str,
    },
    /// An index into an array the scenario does not have (and has no default for).
    #[error("the scenario has no array '{prefix}'")]
    NoArray {
        /// The path up to the array.
        prefix: String,
    },
    /// An index past the array's end.
    #[error("'{prefix}' has {entries} entries, index {index} is outside")]
    Outside {
        /// The path up to the array.
        prefix: String,
        /// Its entries.
        entries: usize,
        /// The index given.
        index: usize,
    },
    /// An indexed table that is not there.
    #[error("the scenario has no table at '{prefix}'")]
    NoTable {
        /// The path up to the table.
        prefix: String,
    },
    /// A segment that holds a value where a table is needed.
    #[error("'{prefix}' is a {found}, not a table")]
    NotTable {
        /// The path up to the value.
        prefix: String,
        /// Its TOML type.
        found: &'static str,
    },
}

/// `t` with `v` set at `p` (see the module docs); the error says why it cannot be set.
fn set_in(t: &toml::Table, p: &ParamPath, v: f64) -> Result<toml::Table, SetError> {
    let mut out = t.clone();
    let segs = p.segments();
    let mut cur: &mut toml::Table = &mut out;
    let mut prefix = String::new();
    for (k, s) in segs.iter().enumerate() {
        if !prefix.is_empty() {
            prefix.push('.');
        }
        prefix.push_str(&s.key);
        let last = k + 1 == segs.len();
        if last {
            let entry = cur.get_mut(&s.key);
            match (s.index, entry) {
                (None, Some(toml::Value::Array(a))) => {
                    if !a.iter().all(is_number) {
                        return Err(SetError::NotNumbers { prefix });
                    }
                    for x in a.iter_mut() {
                        *x = number_like(Some(x), v);
                    }
                }
                (None, Some(old)) => {
                    if !is_number(old) {
                        return Err(SetError::NotNumber {
                            prefix,
                            found: old.type_str(),
                        });
                    }
                    *old = number_like(Some(old), v);
                }
                (None, None) => {
                    let val = match default_array(&prefix) {
                        Some(a) => toml::Value::Array(vec![toml::Value::Float(v); a.len()]),
                        None => toml::Value::Float(v),
                    };
                    cur.insert(s.key.clone(), val);
                }
                (Some(i), entry) => {
                    let arr = match entry {
                        Some(toml::Value::Array(a)) => a,
                        Some(other) => {
                            return Err(SetError::NotNumber {
                                prefix,
                                found: other.type_str(),
                            });
                        }
                        None => {
                            let Some(a) = default_array(&prefix) else {
                                return Err(SetError::NoArray { prefix });
                            };
                            cur.insert(s.key.clone(), toml::Value::Array(a));
                            let Some(a) = cur.get_mut(&s.key).and_then(|x| x.as_array_mut()) else {
                                return Err(SetError::NoArray { prefix });
                            };
                            a
                        }
                    };
                    let n = arr.len();
                    let Some(slot) = arr.get_mut(i) else {
                        return Err(SetError::Outside {
                            prefix,
                            entries: n,
                            index: i,
                        });
                    };
                    if !is_number(slot) {
                        return Err(SetError::NotNumber {
                            prefix: format!("{prefix}[{i}]"),
                            found: slot.type_str(),
                        });
                    }
                    *slot = number_like(Some(slot), v);
                }
            }
            return Ok(out);
        }
        if s.index.is_some() {
            let i = s.index.unwrap_or(0);
            let next = cur
                .get_mut(&s.key)
                .and_then(|x| x.as_array_mut())
                .and_then(|a| a.get_mut(i))
                .and_then(|x| x.as_table_mut())
                .ok_or_else(|| SetError::NoTable {
                    prefix: format!("{prefix}[{i}]"),
                })?;
            cur = next;
            continue;
        }
        let entry = cur
            .entry(s.key.clone())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            other => {
                return Err(SetError::NotTable {
                    prefix,
                    found: other.type_str(),
                });
            }
        };
    }
    Ok(out)
}
