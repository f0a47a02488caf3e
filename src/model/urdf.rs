//! URDF loading with the flexarm extension.
//!
//! Standard URDF is read with `urdf-rs`: links' `<inertial>` (mass, origin, full inertia
//! tensor), joints' origin, axis, type (revolute, continuous, prismatic, fixed), limits,
//! `<dynamics damping friction>`. The document is also walked with `roxmltree` (urdf-rs keeps
//! no positions and ignores unknown elements) to give errors with line numbers, to read
//! `<transmission>` reductions and the flexarm extension: child elements of `<joint>` in the
//! XML namespace `urn:flexarm` (bound to the prefix `flexarm`):
//!
//! ```xml
//! <robot name="arm" xmlns:flexarm="urn:flexarm">
//!   <joint name="shoulder" type="revolute"> …
//!     <flexarm:compliance stiffness="10.3" damping="0.0"/>   <!-- N·m/rad, N·m·s/rad -->
//!     <flexarm:rotor inertia="0.011" gear_ratio="80"/>      <!-- kg·m² link side, N -->
//!     <flexarm:friction model="lugre" preset="trlfj_shoulder" sigma0="1e5"/>
//!   </joint>
//! ```
//!
//! `<flexarm:friction>` attributes: `model` (lugre | stribeck | coulomb_viscous, required),
//! `preset` (trlfj_shoulder | trlfj_elbow | srlfj), then any of `stiction`, `coulomb` (N·m),
//! `stribeck_velocity` (rad/s), `viscous` (N·m·s/rad) for v > 0 and the same names with
//! `_neg` for v < 0 (magnitudes; default: the v > 0 values), `sigma0` (N·m/rad), `sigma1`
//! (N·m·s/rad), `stiction_end`, `stiction_end_neg` (N·m, stiction when coming to rest).
//!
//! A joint without `<flexarm:compliance>` is rigid. Every value is checked; an error names the
//! file, the element (with its line) and the attribute.

use super::input::{self, shorten};
use super::{Body, Compliance, Frame, Inertia, Joint, JointKind, Limits, Model, Rotor};
use crate::friction::{self, Branch, FrictionKind, FrictionSpec};
use nalgebra::{Isometry3, Matrix3, SymmetricEigen, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The XML namespace of the flexarm URDF extension.
pub const FLEXARM_NS: &str = "urn:flexarm";

/// Largest magnitude accepted for any numeric attribute (SI units): far beyond any arm
/// (a LuGre σ0 of 1e8 N·m/rad is stiff), far below where squares and products overflow.
pub const MAX_MAGNITUDE: f64 = 1e12;
/// Largest gear ratio accepted (harmonic drives reach a few hundred).
pub const MAX_GEAR_RATIO: f64 = 1e4;

/// Attributes of `<flexarm:friction>` beside the law's parameters ([`friction::PARAMETERS`]).
const FRICTION_ATTRS: &[&str] = &["model", "preset"];

/// Error while loading a robot description. Messages name the file, the element (with its
/// line) and the attribute.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{file}: cannot read file: {source}")]
    Io {
        /// File path.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Malformed XML.
    #[error("{file}: malformed XML: {message}")]
    Xml {
        /// File path.
        file: String,
        /// Parser message (with line and column).
        message: String,
    },
    /// A bad or missing value.
    #[error("{file}: {element}: attribute '{attribute}': {message}")]
    Invalid {
        /// File path.
        file: String,
        /// Element, e.g. `line 12 <joint name="elbow">`.
        element: String,
        /// Attribute (or child element) concerned.
        attribute: String,
        /// What is wrong.
        message: String,
    },
    /// A structural problem of the tree (dangling parent, cycle, several roots…).
    #[error("{file}: {element}: {message}")]
    Structure {
        /// File path.
        file: String,
        /// Element concerned.
        element: String,
        /// What is wrong.
        message: String,
    },
}

/// Loads a URDF file (at most [`input::MAX_URDF_BYTES`] bytes of UTF-8 text).
pub fn load_file(path: &Path) -> Result<Model, ModelError> {
    let file = path.display().to_string();
    let text = input::read_text(path, input::MAX_URDF_BYTES).map_err(|e| match e {
        input::ReadError::Io(source) => ModelError::Io {
            file: file.clone(),
            source,
        },
        input::ReadError::TooLarge(_) => ModelError::Io {
            file: file.clone(),
            source: std::io::Error::other(e.to_string()),
        },
        input::ReadError::NotUtf8 { .. } => ModelError::Xml {
            file: file.clone(),
            message: e.to_string(),
        },
    })?;
    load_str(&text, &file)
}

/// Loads a URDF document from a string; `file` names it in error messages.
pub fn load_str(text: &str, file: &str) -> Result<Model, ModelError> {
    Loader::new(text, file)?.build()
}

/// Parsed flexarm extension and positions of one joint.
#[derive(Default)]
struct JointExt {
    line: String,
    compliance: Option<Compliance>,
    rotor: Option<(f64, Option<f64>)>,
    friction: Option<FrictionSpec>,
}

struct Loader<'a> {
    file: String,
    doc: roxmltree::Document<'a>,
    robot: urdf_rs::Robot,
}

fn describe(doc: &roxmltree::Document, n: roxmltree::Node) -> String {
    let pos = doc.text_pos_at(n.range().start);
    let name = n
        .attribute("name")
        .map(|s| format!(" name=\"{}\"", shorten(s)))
        .unwrap_or_default();
    let tag = match n.tag_name().namespace() {
        Some(FLEXARM_NS) => format!("flexarm:{}", n.tag_name().name()),
        _ => n.tag_name().name().to_string(),
    };
    // A nested element (<mass>, <axis>, <flexarm:…>…) also names the <link>/<joint> it is in.
    let owner = n
        .ancestors()
        .skip(1)
        .find(|a| a.parent_element() == Some(doc.root_element()))
        .and_then(|a| {
            a.attribute("name")
                .map(|s| format!(" in <{} name=\"{}\">", a.tag_name().name(), shorten(s)))
        })
        .unwrap_or_default();
    format!("line {} <{tag}{name}>{owner}", pos.row)
}

impl<'a> Loader<'a> {
    fn new(text: &'a str, file: &str) -> Result<Loader<'a>, ModelError> {
        // Nesting is bounded before any parser sees the text: urdf-rs (serde) recurses per
        // level and a 100 000-deep document overflows the stack.
        if let Some((line, depth)) = input::xml_too_deep(text, input::MAX_XML_DEPTH) {
            return Err(ModelError::Xml {
                file: file.to_string(),
                message: format!(
                    "line {line}: elements nested {depth} deep (a URDF needs at most 5; the \
                     limit is {})",
                    input::MAX_XML_DEPTH
                ),
            });
        }
        let doc = roxmltree::Document::parse(text).map_err(|e| {
            let pos = match e {
                // roxmltree gives no position for these: the end of the text is where the
                // document stops.
                roxmltree::Error::UnexpectedEndOfStream => {
                    let (l, c) = input::line_col(text.as_bytes(), text.len());
                    roxmltree::TextPos::new(l as u32, c as u32)
                }
                _ => e.pos(),
            };
            let mut message = input::clip_lines(&e.to_string(), 200);
            let at = format!(" at {}:{}", pos.row, pos.col);
            if let Some(stripped) = message.strip_suffix(&at) {
                message = stripped.to_string();
            }
            message = format!("line {}, column {}: {message}", pos.row, pos.col);
            ModelError::Xml {
                file: file.to_string(),
                message,
            }
        })?;
        let root = doc.root_element();
        if root.tag_name().name() != "robot" {
            return Err(ModelError::Structure {
                file: file.to_string(),
                element: describe(&doc, root),
                message: "the root element must be <robot>".into(),
            });
        }
        let l = Loader {
            file: file.to_string(),
            doc,
            robot: urdf_rs::Robot {
                name: String::new(),
                version: None,
                links: vec![],
                joints: vec![],
                materials: vec![],
            },
        };
        l.precheck()?;
        let robot = urdf_rs::read_from_string(text).map_err(|e| {
            let parser = input::clip_lines(&e.to_string(), 200);
            // urdf-rs's serde errors carry no position: find the element they mean.
            l.locate_parser_error(&parser)
                .unwrap_or_else(|| ModelError::Xml {
                    file: file.to_string(),
                    message: format!("URDF parser: {parser}"),
                })
        })?;
        Ok(Loader { robot, ..l })
    }

    /// The element, attribute and value an error of urdf-rs (serde, without a position) is
    /// about, found on the XML tree: a child element or attribute given twice ("duplicate
    /// field"), a required one missing ("missing field"), a value none of the allowed ones
    /// ("unknown variant"). None when it cannot be told.
    fn locate_parser_error(&self, parser: &str) -> Option<ModelError> {
        let quoted = |after: &str| -> Option<String> {
            let i = parser.find(after)? + after.len();
            let rest = &parser[i..];
            Some(rest[..rest.find('`')?].to_string())
        };
        let cause = format!("(URDF parser: {parser})");
        let root = self.doc.root_element();
        let urdf_elements = || {
            root.descendants()
                .filter(|n| n.is_element() && n.tag_name().namespace() != Some(FLEXARM_NS))
        };
        if let Some(field) = quoted("duplicate field `") {
            for e in urdf_elements() {
                let mut same = e.children().filter(|c| c.has_tag_name(field.as_str()));
                let first = same.next();
                if let Some(second) = same.next() {
                    return Some(self.invalid(
                        second,
                        &field,
                        format!(
                            "<{field}> appears again in <{}>, which takes one {cause}",
                            e.tag_name().name()
                        ),
                    ));
                }
                if let (Some(c), Some(v)) = (first, e.attribute(field.as_str())) {
                    return Some(self.invalid(
                        c,
                        &field,
                        format!(
                            "given both as the attribute {field}=\"{}\" of <{}> and as this \
                             child element {cause}",
                            shorten(v),
                            e.tag_name().name()
                        ),
                    ));
                }
            }
        }
        if let Some(field) = quoted("missing field `") {
            // The fields urdf-rs requires, by element.
            const REQUIRED: &[(&str, &[&str])] = &[
                ("robot", &["name"]),
                ("link", &["name"]),
                ("joint", &["name", "type", "parent", "child"]),
                ("inertial", &["mass", "inertia"]),
                ("mass", &["value"]),
                ("inertia", &["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]),
                ("visual", &["geometry"]),
                ("collision", &["geometry"]),
                ("box", &["size"]),
                ("cylinder", &["radius", "length"]),
                ("capsule", &["radius", "length"]),
                ("sphere", &["radius"]),
                ("mesh", &["filename"]),
                ("material", &["name"]),
                ("color", &["rgba"]),
                ("texture", &["filename"]),
                ("parent", &["link"]),
                ("child", &["link"]),
                ("axis", &["xyz"]),
                ("limit", &["velocity"]),
                ("mimic", &["joint"]),
                ("safety_controller", &["k_velocity"]),
                ("transmission", &["name"]),
            ];
            for e in urdf_elements() {
                let tag = e.tag_name().name();
                let wants = REQUIRED
                    .iter()
                    .any(|(t, f)| *t == tag && f.contains(&field.as_str()));
                if wants
                    && e.attribute(field.as_str()).is_none()
                    && !e.children().any(|c| c.has_tag_name(field.as_str()))
                {
                    return Some(self.invalid(e, &field, format!("missing {cause}")));
                }
            }
        }
        if let Some(value) = quoted("unknown variant `") {
            for e in urdf_elements() {
                if let Some(a) = e.attributes().find(|a| a.value() == value) {
                    return Some(self.invalid(
                        e,
                        a.name(),
                        format!("'{}' is not an allowed value {cause}", shorten(&value)),
                    ));
                }
                if e.tag_name().name() == value {
                    return Some(self.invalid(
                        e,
                        "(element)",
                        format!("<{}> is not allowed here {cause}", shorten(&value)),
                    ));
                }
            }
        }
        None
    }

    fn invalid(&self, n: roxmltree::Node, attr: &str, msg: impl Into<String>) -> ModelError {
        ModelError::Invalid {
            file: self.file.clone(),
            element: describe(&self.doc, n),
            attribute: attr.to_string(),
            message: msg.into(),
        }
    }

    fn structure(&self, element: String, msg: impl Into<String>) -> ModelError {
        ModelError::Structure {
            file: self.file.clone(),
            element,
            message: msg.into(),
        }
    }

    /// Checks done on the raw XML before urdf-rs, so that its terse serde errors never reach
    /// the user: element presence, joint types and numeric attributes.
    fn precheck(&self) -> Result<(), ModelError> {
        let root = self.doc.root_element();
        for n in root.descendants().filter(|n| n.is_element()) {
            if n.tag_name().namespace() == Some(FLEXARM_NS) {
                let parent_is_joint = n
                    .parent_element()
                    .is_some_and(|p| p.tag_name().name() == "joint" && p.parent() == Some(root));
                // <flexarm:flexible_link> belongs to a <link> (super::flexible).
                let flexible_in_link = n.tag_name().name() == "flexible_link"
                    && n.parent_element()
                        .is_some_and(|p| p.tag_name().name() == "link" && p.parent() == Some(root));
                if !parent_is_joint && !flexible_in_link {
                    return Err(self.invalid(
                        n,
                        "(element)",
                        "flexarm extension elements must be direct children of a <joint>",
                    ));
                }
            }
        }
        for m in root.children().filter(|n| n.has_tag_name("material")) {
            self.precheck_material(m)?;
        }
        for link in root.children().filter(|n| n.has_tag_name("link")) {
            if link.attribute("name").is_none_or(|s| s.is_empty()) {
                return Err(self.invalid(link, "name", "missing link name"));
            }
            self.precheck_shapes(link)?;
            if let Some(inertial) = link.children().find(|n| n.has_tag_name("inertial")) {
                let mass = inertial.children().find(|n| n.has_tag_name("mass"));
                let Some(mass) = mass else {
                    return Err(self.invalid(inertial, "mass", "<inertial> has no <mass>"));
                };
                self.number(mass, "value")?;
                let Some(inertia) = inertial.children().find(|n| n.has_tag_name("inertia")) else {
                    return Err(self.invalid(inertial, "inertia", "<inertial> has no <inertia>"));
                };
                for a in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"] {
                    self.number(inertia, a)?;
                }
                if let Some(o) = inertial.children().find(|n| n.has_tag_name("origin")) {
                    self.vector(o, "xyz")?;
                    self.vector(o, "rpy")?;
                }
            }
        }
        for joint in root.children().filter(|n| n.has_tag_name("joint")) {
            if joint.attribute("name").is_none_or(|s| s.is_empty()) {
                return Err(self.invalid(joint, "name", "missing joint name"));
            }
            match joint.attribute("type") {
                None => return Err(self.invalid(joint, "type", "missing joint type")),
                Some("revolute" | "continuous" | "prismatic" | "fixed") => {}
                Some(t @ ("floating" | "planar" | "spherical")) => {
                    return Err(self.invalid(
                        joint,
                        "type",
                        format!(
                            "joint type '{t}' is not supported (flexarm models fixed-base \
                             chains of revolute, continuous, prismatic and fixed joints)"
                        ),
                    ));
                }
                Some(t) => {
                    return Err(self.invalid(
                        joint,
                        "type",
                        format!(
                            "unknown joint type '{t}' (expected revolute, continuous, \
                             prismatic or fixed)"
                        ),
                    ));
                }
            }
            for tag in ["parent", "child"] {
                let Some(e) = joint.children().find(|n| n.has_tag_name(tag)) else {
                    return Err(self.invalid(joint, tag, format!("missing <{tag} link=…>")));
                };
                if e.attribute("link").is_none_or(|s| s.is_empty()) {
                    return Err(self.invalid(e, "link", "missing link name"));
                }
            }
            if let Some(o) = joint.children().find(|n| n.has_tag_name("origin")) {
                self.vector(o, "xyz")?;
                self.vector(o, "rpy")?;
            }
            if let Some(a) = joint.children().find(|n| n.has_tag_name("axis")) {
                self.vector(a, "xyz")?;
            }
            for (tag, attrs) in [
                ("calibration", &["rising", "falling"][..]),
                ("mimic", &["multiplier", "offset"][..]),
                (
                    "safety_controller",
                    &[
                        "soft_lower_limit",
                        "soft_upper_limit",
                        "k_position",
                        "k_velocity",
                    ][..],
                ),
            ] {
                if let Some(e) = joint.children().find(|n| n.has_tag_name(tag)) {
                    for a in attrs {
                        if e.attribute(*a).is_some() {
                            self.number(e, a)?;
                        }
                    }
                    if tag == "safety_controller" && e.attribute("k_velocity").is_none() {
                        return Err(self.invalid(e, "k_velocity", "required by URDF"));
                    }
                    if tag == "mimic" && e.attribute("joint").is_none() {
                        return Err(self.invalid(e, "joint", "required by URDF"));
                    }
                }
            }
            if let Some(l) = joint.children().find(|n| n.has_tag_name("limit")) {
                for a in [
                    "lower",
                    "upper",
                    "effort",
                    "velocity",
                    "acceleration",
                    "deceleration",
                    "jerk",
                ] {
                    if l.attribute(a).is_some() {
                        self.number(l, a)?;
                    }
                }
                let t = joint.attribute("type").unwrap_or("");
                if (t == "revolute" || t == "prismatic") && l.attribute("velocity").is_none() {
                    return Err(self.invalid(l, "velocity", "required by URDF for <limit>"));
                }
            }
            if let Some(d) = joint.children().find(|n| n.has_tag_name("dynamics")) {
                for a in ["damping", "friction"] {
                    if d.attribute(a).is_some() {
                        let v = self.number(d, a)?;
                        if v < 0.0 {
                            return Err(self.invalid(d, a, format!("{v} must be ≥ 0")));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Parses a required finite number attribute.
    fn number(&self, n: roxmltree::Node, attr: &str) -> Result<f64, ModelError> {
        let Some(s) = n.attribute(attr) else {
            return Err(self.invalid(n, attr, "missing"));
        };
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| self.invalid(n, attr, format!("'{}' is not a number", shorten(s))))?;
        if !v.is_finite() && attr != "lower" && attr != "upper" {
            return Err(self.invalid(n, attr, format!("'{}' is not a finite number", shorten(s))));
        }
        if v.is_nan() {
            return Err(self.invalid(n, attr, format!("'{}' is not a number", shorten(s))));
        }
        if v.is_finite() && v.abs() > MAX_MAGNITUDE {
            return Err(self.invalid(
                n,
                attr,
                format!(
                    "{} is beyond {MAX_MAGNITUDE:e} in magnitude: not a physical value for a \
                     robot arm in SI units (the dynamics would overflow)",
                    input::num(v)
                ),
            ));
        }
        Ok(v)
    }

    /// Checks an optional "x y z" attribute.
    fn vector(&self, n: roxmltree::Node, attr: &str) -> Result<(), ModelError> {
        self.numbers(n, attr, 3, false).map(|_| ())
    }

    /// Checks an optional attribute of `count` finite numbers (`positive`: each > 0).
    fn numbers(
        &self,
        n: roxmltree::Node,
        attr: &str,
        count: usize,
        positive: bool,
    ) -> Result<Option<Vec<f64>>, ModelError> {
        let Some(s) = n.attribute(attr) else {
            return Ok(None);
        };
        let words = [
            "",
            "one number",
            "two numbers",
            "three numbers",
            "four numbers",
        ];
        let what = words.get(count).copied().unwrap_or("numbers");
        let parts: Vec<&str> = s.split_whitespace().collect();
        if parts.len() != count {
            return Err(self.invalid(
                n,
                attr,
                format!(
                    "'{}' must be {what} (found {} value{})",
                    shorten(s),
                    parts.len(),
                    if parts.len() == 1 { "" } else { "s" }
                ),
            ));
        }
        let mut out = Vec::with_capacity(count);
        for p in parts {
            match p.parse::<f64>() {
                Ok(v) if v.is_finite() && (!positive || v > 0.0) => out.push(v),
                _ => {
                    let kind = if positive { "positive" } else { "finite" };
                    return Err(self.invalid(
                        n,
                        attr,
                        format!("'{}' must be {what}, each {kind}", shorten(s)),
                    ));
                }
            }
        }
        Ok(Some(out))
    }

    /// Checks the `<visual>` and `<collision>` elements of a link: origin, exactly one known
    /// geometry with positive finite sizes, and a visual's material colour.
    fn precheck_shapes(&self, link: roxmltree::Node) -> Result<(), ModelError> {
        for v in link
            .children()
            .filter(|n| n.has_tag_name("visual") || n.has_tag_name("collision"))
        {
            let kind = v.tag_name().name();
            if let Some(o) = v.children().find(|n| n.has_tag_name("origin")) {
                self.vector(o, "xyz")?;
                self.vector(o, "rpy")?;
            }
            let Some(g) = v.children().find(|n| n.has_tag_name("geometry")) else {
                return Err(self.invalid(v, "geometry", format!("<{kind}> has no <geometry>")));
            };
            let shapes: Vec<_> = g.children().filter(|n| n.is_element()).collect();
            let [shape] = shapes.as_slice() else {
                return Err(self.invalid(
                    g,
                    "(element)",
                    format!(
                        "<geometry> must hold exactly one of <box>, <cylinder>, <capsule>, \
                         <sphere>, <mesh> (found {})",
                        shapes.len()
                    ),
                ));
            };
            let required: &[&str] = match shape.tag_name().name() {
                "box" => &["size"],
                "cylinder" | "capsule" => &["radius", "length"],
                "sphere" => &["radius"],
                "mesh" => &["filename"],
                other => {
                    return Err(self.invalid(
                        *shape,
                        "(element)",
                        format!(
                            "unknown geometry <{}> (expected box, cylinder, capsule, sphere \
                             or mesh)",
                            shorten(other)
                        ),
                    ));
                }
            };
            for a in required {
                if shape.attribute(*a).is_none() {
                    return Err(self.invalid(*shape, a, "missing"));
                }
                match *a {
                    "size" => {
                        self.numbers(*shape, a, 3, true)?;
                    }
                    "filename" => {}
                    _ => {
                        let x = self.number(*shape, a)?;
                        if x <= 0.0 {
                            return Err(self.invalid(
                                *shape,
                                a,
                                format!("{} must be > 0 m", input::num(x)),
                            ));
                        }
                    }
                }
            }
            if shape.has_tag_name("mesh") {
                self.numbers(*shape, "scale", 3, false)?;
            }
            if let Some(m) = v.children().find(|n| n.has_tag_name("material")) {
                self.precheck_material(m)?;
            }
        }
        Ok(())
    }

    /// A `<material>`: `<color rgba="r g b a">` with four finite numbers.
    fn precheck_material(&self, m: roxmltree::Node) -> Result<(), ModelError> {
        if let Some(c) = m.children().find(|n| n.has_tag_name("color")) {
            if c.attribute("rgba").is_none() {
                return Err(self.invalid(c, "rgba", "missing"));
            }
            self.numbers(c, "rgba", 4, false)?;
        }
        Ok(())
    }

    fn joint_nodes(&self) -> HashMap<String, roxmltree::Node<'_, 'a>> {
        self.doc
            .root_element()
            .children()
            .filter(|n| n.has_tag_name("joint"))
            .filter_map(|n| n.attribute("name").map(|s| (s.to_string(), n)))
            .collect()
    }

    /// Reads `<transmission>` elements: joint name → mechanical reduction.
    fn transmissions(&self) -> Result<HashMap<String, f64>, ModelError> {
        let mut out = HashMap::new();
        let root = self.doc.root_element();
        for t in root.children().filter(|n| n.has_tag_name("transmission")) {
            let joints: Vec<_> = t.children().filter(|n| n.has_tag_name("joint")).collect();
            let reduction_node = t
                .descendants()
                .find(|n| n.has_tag_name("mechanicalReduction"));
            let Some(rn) = reduction_node else { continue };
            let txt = rn.text().unwrap_or("").trim();
            let r: f64 = txt
                .parse()
                .map_err(|_| self.invalid(rn, "(text)", format!("'{txt}' is not a number")))?;
            if !r.is_finite() || r == 0.0 {
                return Err(self.invalid(
                    rn,
                    "(text)",
                    format!("mechanicalReduction {r} must be finite and non-zero"),
                ));
            }
            for j in joints {
                if let Some(name) = j.attribute("name") {
                    out.insert(name.to_string(), r.abs());
                }
            }
        }
        Ok(out)
    }

    fn joint_extension(&self, jn: roxmltree::Node) -> Result<JointExt, ModelError> {
        let mut ext = JointExt {
            line: describe(&self.doc, jn),
            ..Default::default()
        };
        for e in jn.children().filter(|n| n.is_element()) {
            if e.tag_name().namespace() != Some(FLEXARM_NS) {
                continue;
            }
            let name = e.tag_name().name();
            let allowed: &[&str] = match name {
                "compliance" => &["stiffness", "damping"],
                "rotor" => &["inertia", "gear_ratio"],
                "friction" => FRICTION_ATTRS,
                other => {
                    return Err(self.invalid(
                        e,
                        "(element)",
                        format!(
                            "unknown flexarm element '{other}' (expected compliance, rotor or \
                             friction)"
                        ),
                    ));
                }
            };
            let params: &[&str] = if name == "friction" {
                &friction::PARAMETERS
            } else {
                &[]
            };
            for a in e.attributes() {
                let known = allowed.contains(&a.name()) || params.contains(&a.name());
                if !known || a.namespace().is_some() {
                    return Err(self.invalid(
                        e,
                        a.name(),
                        format!(
                            "unknown attribute of flexarm:{name} (allowed: {})",
                            [allowed, params].concat().join(", ")
                        ),
                    ));
                }
            }
            let seen = match name {
                "compliance" => ext.compliance.is_some(),
                "rotor" => ext.rotor.is_some(),
                _ => ext.friction.is_some(),
            };
            if seen {
                return Err(self.invalid(e, "(element)", "given twice in one joint"));
            }
            match name {
                "compliance" => {
                    let k = self.number(e, "stiffness")?;
                    if k <= 0.0 {
                        return Err(self.invalid(e, "stiffness", format!("{k} must be > 0")));
                    }
                    let d = if e.attribute("damping").is_some() {
                        self.number(e, "damping")?
                    } else {
                        0.0
                    };
                    if d < 0.0 {
                        return Err(self.invalid(e, "damping", format!("{d} must be ≥ 0")));
                    }
                    ext.compliance = Some(Compliance {
                        stiffness: k,
                        damping: d,
                    });
                }
                "rotor" => {
                    let j = self.number(e, "inertia")?;
                    if j < 0.0 {
                        return Err(self.invalid(e, "inertia", format!("{j} must be ≥ 0")));
                    }
                    let n = if e.attribute("gear_ratio").is_some() {
                        let n = self.number(e, "gear_ratio")?;
                        if n <= 0.0 || n > MAX_GEAR_RATIO {
                            return Err(self.invalid(
                                e,
                                "gear_ratio",
                                format!("{} must be > 0 and ≤ {MAX_GEAR_RATIO:e}", input::num(n)),
                            ));
                        }
                        Some(n)
                    } else {
                        None
                    };
                    ext.rotor = Some((j, n));
                }
                _ => ext.friction = Some(self.friction(e)?),
            }
        }
        Ok(ext)
    }

    fn friction(&self, e: roxmltree::Node) -> Result<FrictionSpec, ModelError> {
        let Some(model) = e.attribute("model") else {
            return Err(self.invalid(e, "model", "missing (lugre, stribeck or coulomb_viscous)"));
        };
        let Some(kind) = FrictionKind::parse(model) else {
            return Err(self.invalid(
                e,
                "model",
                format!("unknown friction model '{model}' (lugre, stribeck or coulomb_viscous)"),
            ));
        };
        let mut spec = match e.attribute("preset") {
            Some(p) => friction::preset(p).ok_or_else(|| {
                self.invalid(
                    e,
                    "preset",
                    format!(
                        "unknown preset '{p}' (known: {})",
                        friction::PRESET_NAMES.join(", ")
                    ),
                )
            })?,
            None => {
                let zero = Branch {
                    stiction: f64::NAN,
                    coulomb: f64::NAN,
                    stribeck_velocity: f64::NAN,
                    viscous: 0.0,
                };
                FrictionSpec {
                    kind,
                    positive: zero,
                    negative: zero,
                    sigma0: friction::DEFAULT_SIGMA0,
                    sigma1: friction::DEFAULT_SIGMA1,
                    stiction_end: None,
                }
            }
        };
        spec.kind = kind;
        let opt = |a: &str| -> Result<Option<f64>, ModelError> {
            if e.attribute(a).is_some() {
                self.number(e, a).map(Some)
            } else {
                Ok(None)
            }
        };
        let mut neg_given = [false; 4];
        for (i, a) in ["stiction", "coulomb", "stribeck_velocity", "viscous"]
            .iter()
            .enumerate()
        {
            if let Some(v) = opt(a)? {
                let f = field(&mut spec.positive, i);
                *f = v;
            }
            if let Some(v) = opt(&format!("{a}_neg"))? {
                *field(&mut spec.negative, i) = v;
                neg_given[i] = true;
            }
        }
        if e.attribute("preset").is_none() {
            // Without a preset the negative branch defaults to the positive one.
            for (i, given) in neg_given.iter().enumerate() {
                if !given {
                    let v = *field(&mut spec.positive, i);
                    *field(&mut spec.negative, i) = v;
                }
            }
            if kind == FrictionKind::CoulombViscous {
                spec.positive.stiction = spec.positive.coulomb;
                spec.negative.stiction = spec.negative.coulomb;
                spec.positive.stribeck_velocity = 1.0;
                spec.negative.stribeck_velocity = 1.0;
            }
            let missing = match kind {
                FrictionKind::CoulombViscous => vec!["coulomb"],
                _ => vec!["stiction", "coulomb", "stribeck_velocity"],
            };
            for (i, a) in ["stiction", "coulomb", "stribeck_velocity"]
                .iter()
                .enumerate()
            {
                if missing.contains(a) && field(&mut spec.positive, i).is_nan() {
                    return Err(self.invalid(e, a, "missing (no preset given)"));
                }
            }
        }
        if let Some(v) = opt("sigma0")? {
            spec.sigma0 = v;
        }
        if let Some(v) = opt("sigma1")? {
            spec.sigma1 = v;
        }
        let se = opt("stiction_end")?;
        let sen = opt("stiction_end_neg")?;
        if se.is_some() || sen.is_some() {
            let p = se.unwrap_or(spec.positive.stiction);
            spec.stiction_end = Some((p, sen.unwrap_or(p)));
        }
        spec.validate()
            .map_err(|err| self.invalid(e, &err.attributes().join(", "), err.to_string()))?;
        Ok(spec)
    }

    fn build(self) -> Result<Model, ModelError> {
        let jnodes = self.joint_nodes();
        let trans = self.transmissions()?;
        let root_el = self.doc.root_element();
        let link_nodes: HashMap<&str, roxmltree::Node> = root_el
            .children()
            .filter(|n| n.has_tag_name("link"))
            .filter_map(|n| n.attribute("name").map(|s| (s, n)))
            .collect();
        let link_desc = |name: &str| {
            link_nodes
                .get(name)
                .map(|n| describe(&self.doc, *n))
                .unwrap_or_else(|| format!("<link name=\"{name}\">"))
        };
        // Unique names.
        let mut link_idx: HashMap<&str, usize> = HashMap::new();
        for (i, l) in self.robot.links.iter().enumerate() {
            if link_idx.insert(l.name.as_str(), i).is_some() {
                return Err(self.structure(link_desc(&l.name), "duplicate link name"));
            }
        }
        if self.robot.links.is_empty() {
            return Err(self.structure("<robot>".into(), "the robot has no links"));
        }
        // The URDF parser and the XML reader must see the same links and joints (they can
        // differ on odd markup, e.g. entities or whitespace in names, or elements nested where
        // URDF does not put them); everything below relies on it.
        for l in &self.robot.links {
            if !link_nodes.contains_key(l.name.as_str()) {
                return Err(self.structure(
                    format!("<link name=\"{}\">", shorten(&l.name)),
                    "this link is not a direct <link name=…> child of <robot> as written (check \
                     its name for entities or surrounding spaces, and its place in the file)",
                ));
            }
        }
        for j in &self.robot.joints {
            if !jnodes.contains_key(&j.name) {
                return Err(self.structure(
                    format!("<joint name=\"{}\">", shorten(&j.name)),
                    "this joint is not a direct <joint name=…> child of <robot> as written \
                     (check its name for entities or surrounding spaces, and its place in the \
                     file)",
                ));
            }
        }
        let jdesc = |name: &str| {
            jnodes
                .get(name)
                .map(|n| describe(&self.doc, *n))
                .unwrap_or_else(|| format!("<joint name=\"{name}\">"))
        };
        let mut seen_joint = std::collections::HashSet::new();
        let mut parent_joint: HashMap<&str, usize> = HashMap::new();
        for (ji, j) in self.robot.joints.iter().enumerate() {
            if !seen_joint.insert(j.name.as_str()) {
                return Err(self.structure(jdesc(&j.name), "duplicate joint name"));
            }
            for (role, l) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !link_idx.contains_key(l.as_str()) {
                    return Err(self.structure(
                        jdesc(&j.name),
                        format!("{role} link '{l}' is not defined (dangling reference)"),
                    ));
                }
            }
            if j.parent.link == j.child.link {
                return Err(self.structure(jdesc(&j.name), "parent and child are the same link"));
            }
            if let Some(prev) = parent_joint.insert(j.child.link.as_str(), ji) {
                return Err(self.structure(
                    jdesc(&j.name),
                    format!(
                        "link '{}' is the child of two joints ('{}' and '{}'): not a tree",
                        j.child.link, self.robot.joints[prev].name, j.name
                    ),
                ));
            }
        }
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !parent_joint.contains_key(n))
            .collect();
        if roots.is_empty() {
            // Follow parent joints from the first link until a link repeats: that is a cycle.
            let mut on_path: Vec<usize> = Vec::new();
            let mut link = self.robot.links[0].name.as_str();
            let cycle = loop {
                let ji = parent_joint[link];
                if let Some(p) = on_path.iter().position(|&k| k == ji) {
                    break on_path.split_off(p);
                }
                on_path.push(ji);
                link = self.robot.joints[ji].parent.link.as_str();
            };
            let first = *cycle.iter().min().unwrap_or(&0);
            let names: Vec<String> = cycle
                .iter()
                .rev()
                .map(|&k| format!("'{}'", self.robot.joints[k].name))
                .collect();
            return Err(self.structure(
                jdesc(&self.robot.joints[first].name),
                format!(
                    "the joints {} form a cycle (every link has a parent joint, so there is \
                     no root link)",
                    names.join(", ")
                ),
            ));
        }
        if roots.len() > 1 {
            return Err(self.structure(
                link_desc(roots[1]),
                format!(
                    "several root links ({}): the links are not connected into one tree, or \
                     a cycle detaches some of them",
                    roots.join(", ")
                ),
            ));
        }
        let root = roots[0];
        // Children lists in document order.
        let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
        for (ji, j) in self.robot.joints.iter().enumerate() {
            children.entry(j.parent.link.as_str()).or_default().push(ji);
        }
        // Depth-first walk from the root; unreached links lie on a cycle.
        let mut order: Vec<usize> = Vec::new(); // joint indices, preorder
        let mut stack: Vec<usize> = children.get(root).cloned().unwrap_or_default();
        stack.reverse();
        let mut reached = std::collections::HashSet::from([root]);
        while let Some(ji) = stack.pop() {
            let j = &self.robot.joints[ji];
            if !reached.insert(j.child.link.as_str()) {
                return Err(self.structure(jdesc(&j.name), "the joints form a cycle"));
            }
            order.push(ji);
            if let Some(ch) = children.get(j.child.link.as_str()) {
                for &c in ch.iter().rev() {
                    stack.push(c);
                }
            }
        }
        if let Some(l) = self
            .robot
            .links
            .iter()
            .find(|l| !reached.contains(l.name.as_str()))
        {
            return Err(self.structure(
                link_desc(&l.name),
                "this link is not connected to the root: the joints form a cycle",
            ));
        }

        // Link inertias (validated).
        let mut link_inertia: HashMap<&str, Option<Inertia>> = HashMap::new();
        for l in &self.robot.links {
            let node = link_nodes[l.name.as_str()];
            let has = node.children().any(|n| n.has_tag_name("inertial"));
            if !has {
                link_inertia.insert(l.name.as_str(), None);
                continue;
            }
            let inode = node
                .children()
                .find(|n| n.has_tag_name("inertial"))
                .unwrap_or(node);
            let m = l.inertial.mass.value;
            let mnode = inode
                .children()
                .find(|n| n.has_tag_name("mass"))
                .unwrap_or(inode);
            if !m.is_finite() || m < 0.0 {
                return Err(self.invalid(
                    mnode,
                    "value",
                    format!("mass {m} must be finite and ≥ 0"),
                ));
            }
            let i = &l.inertial.inertia;
            let tensor = Matrix3::new(
                i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
            );
            let inode2 = inode
                .children()
                .find(|n| n.has_tag_name("inertia"))
                .unwrap_or(inode);
            let eig = SymmetricEigen::new(tensor).eigenvalues;
            let scale = tensor.abs().max().max(1e-30);
            if eig.iter().any(|&e| e < -1e-9 * scale) {
                return Err(self.invalid(
                    inode2,
                    "ixx..izz",
                    format!(
                        "inertia tensor is not positive semi-definite (eigenvalues {:.4e}, \
                         {:.4e}, {:.4e} kg·m²)",
                        eig[0], eig[1], eig[2]
                    ),
                ));
            }
            let (a, b, c) = (eig[0], eig[1], eig[2]);
            let tol = 1e-9 * scale;
            if a + b < c - tol || a + c < b - tol || b + c < a - tol {
                return Err(self.invalid(
                    inode2,
                    "ixx..izz",
                    format!(
                        "principal moments {a:.4e}, {b:.4e}, {c:.4e} kg·m² violate the triangle \
                         inequality: no physical body has this inertia"
                    ),
                ));
            }
            let pose = pose_of(&l.inertial.origin);
            let inertia = Inertia {
                mass: m,
                com: Vector3::zeros(),
                inertia_com: tensor,
            }
            .transformed(&pose);
            link_inertia.insert(l.name.as_str(), Some(inertia));
        }

        // Movable joints become bodies; fixed joints merge into the parent body.
        // For every link: (body index or None for base, pose of link frame in that body frame).
        let mut link_body: HashMap<&str, (Option<usize>, Isometry3<f64>)> = HashMap::new();
        link_body.insert(root, (None, Isometry3::identity()));
        let mut joints: Vec<Joint> = Vec::new();
        let mut bodies: Vec<Body> = Vec::new();
        for &ji in &order {
            let uj = &self.robot.joints[ji];
            let jnode = jnodes[&uj.name];
            let (pbody, poff) = link_body[uj.parent.link.as_str()];
            let origin = poff * pose_of(&uj.origin);
            let movable = uj.joint_type != urdf_rs::JointType::Fixed;
            let ext = self.joint_extension(jnode)?;
            if !movable {
                if ext.compliance.is_some() || ext.rotor.is_some() || ext.friction.is_some() {
                    return Err(self.invalid(
                        jnode,
                        "(flexarm extension)",
                        "a fixed joint cannot carry compliance, rotor or friction",
                    ));
                }
                link_body.insert(uj.child.link.as_str(), (pbody, origin));
                if let Some(Some(inr)) = link_inertia.get(uj.child.link.as_str())
                    && let Some(b) = pbody
                {
                    bodies[b].inertia = bodies[b].inertia.combined(&inr.transformed(&origin));
                }
                if let Some(b) = pbody {
                    let child = &self.robot.links[link_idx[uj.child.link.as_str()]];
                    for c in collisions_of(child) {
                        bodies[b].collisions.push(super::Collision {
                            origin: origin * c.origin,
                            shape: c.shape,
                        });
                    }
                }
                continue;
            }
            let axis_v = Vector3::from(uj.axis.xyz.0);
            let axis_node = jnode
                .children()
                .find(|n| n.has_tag_name("axis"))
                .unwrap_or(jnode);
            if axis_v.norm() < 1e-12 {
                return Err(self.invalid(axis_node, "xyz", "the joint axis is zero"));
            }
            // Scale by the largest component first: the norm of e.g. (1e300, 1e300, 0)
            // overflows and would normalize to the zero vector.
            let axis = Unit::new_normalize(axis_v / axis_v.amax());
            let (kind, continuous) = match uj.joint_type {
                urdf_rs::JointType::Revolute => (JointKind::Revolute, false),
                urdf_rs::JointType::Continuous => (JointKind::Revolute, true),
                urdf_rs::JointType::Prismatic => (JointKind::Prismatic, false),
                _ => unreachable!("prechecked joint types"),
            };
            let limits = if continuous {
                Some(Limits {
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                    effort: inf_if_zero(uj.limit.effort),
                    velocity: inf_if_zero(uj.limit.velocity),
                })
            } else if jnode.children().any(|n| n.has_tag_name("limit")) {
                let l = &uj.limit;
                let lnode = jnode
                    .children()
                    .find(|n| n.has_tag_name("limit"))
                    .unwrap_or(jnode);
                if l.lower > l.upper {
                    return Err(self.invalid(
                        lnode,
                        "lower",
                        format!("lower limit {} exceeds upper limit {}", l.lower, l.upper),
                    ));
                }
                if l.effort < 0.0 || l.velocity < 0.0 {
                    return Err(self.invalid(lnode, "effort", "effort and velocity must be ≥ 0"));
                }
                Some(Limits {
                    lower: l.lower,
                    upper: l.upper,
                    effort: inf_if_zero(l.effort),
                    velocity: inf_if_zero(l.velocity),
                })
            } else {
                None
            };
            let (damping, coulomb) = uj
                .dynamics
                .as_ref()
                .map_or((0.0, 0.0), |d| (d.damping, d.friction));
            let reduction = trans.get(&uj.name).copied();
            let rotor = match ext.rotor {
                Some((inertia, ratio)) => {
                    let gear_ratio = match (ratio, reduction) {
                        (Some(n), Some(r)) if ((n - r) / r).abs() > 1e-9 => {
                            return Err(self.invalid(
                                jnode,
                                "flexarm:rotor gear_ratio",
                                format!(
                                    "gear_ratio {n} contradicts the <transmission> \
                                     mechanicalReduction {r}"
                                ),
                            ));
                        }
                        (Some(n), _) => n,
                        (None, Some(r)) => r,
                        (None, None) => 1.0,
                    };
                    Some(Rotor {
                        inertia,
                        gear_ratio,
                    })
                }
                None => None,
            };
            if ext.compliance.is_some() {
                if kind != JointKind::Revolute {
                    return Err(self.invalid(
                        jnode,
                        "flexarm:compliance",
                        "compliance is supported on revolute and continuous joints only",
                    ));
                }
                if rotor.is_none_or(|r| r.inertia <= 0.0) {
                    return Err(self.invalid(
                        jnode,
                        "flexarm:rotor inertia",
                        "a compliant joint needs a <flexarm:rotor inertia=…> > 0 (the motor \
                         coordinate has no other inertia)",
                    ));
                }
            }
            if rotor.is_some() && kind != JointKind::Revolute {
                return Err(self.invalid(
                    jnode,
                    "flexarm:rotor",
                    "rotors are supported on revolute and continuous joints only",
                ));
            }
            let child_inertia = match link_inertia.get(uj.child.link.as_str()) {
                Some(Some(i)) => *i,
                _ => {
                    return Err(self.invalid(
                        link_nodes[uj.child.link.as_str()],
                        "inertial",
                        format!(
                            "link '{}' is moved by joint '{}' but has no <inertial>",
                            uj.child.link, uj.name
                        ),
                    ));
                }
            };
            let _ = &ext.line;
            let bi = bodies.len();
            joints.push(Joint {
                name: uj.name.clone(),
                kind,
                continuous,
                parent: pbody,
                origin,
                axis,
                limits,
                damping,
                coulomb_friction: coulomb,
                compliance: ext.compliance,
                rotor,
                friction: ext.friction,
                transmission_reduction: reduction,
            });
            bodies.push(Body {
                link: uj.child.link.clone(),
                inertia: child_inertia,
                collisions: collisions_of(&self.robot.links[link_idx[uj.child.link.as_str()]]),
            });
            link_body.insert(uj.child.link.as_str(), (Some(bi), Isometry3::identity()));
        }
        if joints.is_empty() {
            return Err(self.structure("<robot>".into(), "the robot has no movable joint"));
        }
        let flexible = collect_flexible(
            &self.robot,
            &link_nodes,
            &joints,
            &mut bodies,
            &|n, a, m| self.invalid(n, a, m),
        )?;
        // A body whose whole inertia is zero makes the mass matrix singular.
        for (i, b) in bodies.iter().enumerate() {
            let inr = &b.inertia;
            if inr.mass <= 0.0 && inr.inertia_com.norm() <= 0.0 {
                return Err(self.invalid(
                    link_nodes[b.link.as_str()],
                    "inertial",
                    format!(
                        "link '{}' (moved by joint '{}') has zero mass and inertia: the mass \
                         matrix would be singular",
                        b.link, joints[i].name
                    ),
                ));
            }
        }
        let frames = self
            .robot
            .links
            .iter()
            .map(|l| {
                let (body, offset) = link_body[l.name.as_str()];
                Frame {
                    name: l.name.clone(),
                    body,
                    offset,
                }
            })
            .collect();
        Ok(Model::new(
            self.robot.name.clone(),
            root.to_string(),
            joints,
            bodies,
            frames,
        )
        .with_flexible_links(flexible))
    }
}

/// The link's `<collision>` primitives in the link frame (meshes are skipped: flexarm keeps no
/// mesh geometry).
fn collisions_of(l: &urdf_rs::Link) -> Vec<super::Collision> {
    l.collision
        .iter()
        .filter_map(|c| {
            let shape = match &c.geometry {
                urdf_rs::Geometry::Box { size } => super::Shape::Box { size: size.0 },
                urdf_rs::Geometry::Cylinder { radius, length } => super::Shape::Cylinder {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Capsule { radius, length } => super::Shape::Capsule {
                    radius: *radius,
                    length: *length,
                },
                urdf_rs::Geometry::Sphere { radius } => super::Shape::Sphere { radius: *radius },
                urdf_rs::Geometry::Mesh { .. } => return None,
            };
            Some(super::Collision {
                origin: pose_of(&c.origin),
                shape,
            })
        })
        .collect()
}

fn field(b: &mut Branch, i: usize) -> &mut f64 {
    match i {
        0 => &mut b.stiction,
        1 => &mut b.coulomb,
        2 => &mut b.stribeck_velocity,
        _ => &mut b.viscous,
    }
}

fn inf_if_zero(v: f64) -> f64 {
    if v > 0.0 { v } else { f64::INFINITY }
}

/// URDF pose (xyz, fixed-axis roll-pitch-yaw) as an isometry.
pub fn pose_of(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [r, pi, y] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(p.xyz.0[0], p.xyz.0[1], p.xyz.0[2]),
        UnitQuaternion::from_euler_angles(r, pi, y),
    )
}

/// The path of a URDF file given relative to another file (e.g. a scenario).
pub fn resolve_relative(base_file: &Path, rel: &str) -> PathBuf {
    let p = Path::new(rel);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base_file.parent().unwrap_or(Path::new(".")).join(p)
    }
}

/// The loader's pass over the flexible links (once the bodies are built): parses every `<flexarm:flexible_link>`, checks the geometry (beam axis normal to
/// the joint axis, the next joint and the fixed bodies on the beam axis), adds the beam as a
/// rigid rod to the body inertia, and returns one entry per body. `invalid(node, attribute,
/// message)` builds the loader's error.
fn collect_flexible<'a, 'input: 'a, E>(
    robot: &urdf_rs::Robot,
    link_nodes: &std::collections::HashMap<&str, roxmltree::Node<'a, 'input>>,
    joints: &[super::Joint],
    bodies: &mut [super::Body],
    invalid: &dyn Fn(roxmltree::Node<'a, 'input>, &str, String) -> E,
) -> Result<Vec<Option<super::flexible::FlexibleLink>>, E> {
    use super::flexible::{AXIS_TOL, FlexibleLink, check_on_axis, parse_attrs};
    let flex_node = |link: &str| {
        link_nodes.get(link).and_then(|n| {
            n.children().find(|c| {
                c.is_element()
                    && c.tag_name().namespace() == Some(FLEXARM_NS)
                    && c.tag_name().name() == "flexible_link"
            })
        })
    };
    // A flexible link that became no body (root link, or fixed to another link).
    for l in &robot.links {
        if let Some(e) = flex_node(&l.name)
            && !bodies.iter().any(|b| b.link == l.name)
        {
            return Err(invalid(
                e,
                "(element)",
                format!(
                    "link '{}' is not moved by a movable joint (it is the root or fixed to \
                     another link): a flexible link must be the child of a revolute joint",
                    l.name
                ),
            ));
        }
    }
    let inertia_of = |l: &urdf_rs::Link| -> Inertia {
        let has = link_nodes
            .get(l.name.as_str())
            .is_some_and(|n| n.children().any(|c| c.has_tag_name("inertial")));
        if !has {
            return Inertia::zero();
        }
        let i = &l.inertial.inertia;
        Inertia {
            mass: l.inertial.mass.value,
            com: Vector3::zeros(),
            inertia_com: Matrix3::new(
                i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
            ),
        }
        .transformed(&pose_of(&l.inertial.origin))
    };
    let mut out = vec![None; bodies.len()];
    for (bi, body) in bodies.iter_mut().enumerate() {
        let Some(e) = flex_node(&body.link) else {
            continue;
        };
        let a = parse_attrs(e, &|attr, msg| invalid(e, attr, msg))?;
        let joint = &joints[bi];
        if joint.kind != super::JointKind::Revolute {
            return Err(invalid(
                e,
                "(element)",
                format!(
                    "joint '{}' moving a flexible link must be revolute or continuous",
                    joint.name
                ),
            ));
        }
        let normal = joint.axis.into_inner();
        if normal.x.abs() > AXIS_TOL {
            return Err(invalid(
                e,
                "(element)",
                format!(
                    "the beam lies along the link's x axis, which must be normal to the axis \
                     of joint '{}' ({:?} in the link frame)",
                    joint.name,
                    normal.as_slice()
                ),
            ));
        }
        let Some(link) = robot.links.iter().find(|l| l.name == body.link) else {
            continue;
        };
        let root = inertia_of(link);
        // Bodies fixed to this link, through chains of fixed joints.
        let mut attachments = Vec::new();
        let mut stack = vec![(body.link.clone(), nalgebra::Isometry3::identity())];
        while let Some((name, pose)) = stack.pop() {
            for j in &robot.joints {
                if j.parent.link != name || j.joint_type != urdf_rs::JointType::Fixed {
                    continue;
                }
                let p = pose * pose_of(&j.origin);
                if let Some(child) = robot.links.iter().find(|l| l.name == j.child.link) {
                    let inr = inertia_of(child).transformed(&p);
                    if inr.mass > 0.0 || inr.inertia_com.norm() > 0.0 {
                        if let Err(msg) = check_on_axis(&inr.com, &normal, a.length) {
                            let node = link_nodes.get(child.name.as_str()).copied().unwrap_or(e);
                            return Err(invalid(
                                node,
                                "inertial",
                                format!(
                                    "link '{}' is fixed to flexible link '{}' and its centre of \
                                     mass {msg}",
                                    child.name, body.link
                                ),
                            ));
                        }
                        attachments.push(inr);
                    }
                }
                stack.push((j.child.link.clone(), p));
            }
        }
        for cj in joints.iter().filter(|j| j.parent == Some(bi)) {
            if let Err(msg) = check_on_axis(&cj.origin.translation.vector, &normal, a.length) {
                return Err(invalid(
                    e,
                    "length",
                    format!(
                        "the origin of joint '{}' (on flexible link '{}') {msg}",
                        cj.name, body.link
                    ),
                ));
            }
        }
        let flex = FlexibleLink {
            length: a.length,
            ei: a.ei,
            rho_a: a.rho_a,
            modes: a.modes,
            shapes: a.shapes,
            fe_elements: a.fe_elements,
            stiffness_damping: a.stiffness_damping,
            root,
            attachments,
        };
        body.inertia = body.inertia.combined(&flex.rod_inertia());
        out[bi] = Some(flex);
    }
    Ok(out)
}
