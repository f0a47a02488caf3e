//! Specialization of the arm's rollout kernels, as pure functions of typed data: everything
//! that makes the WGSL that runs is here, and its results are files in the repository.
//!
//! * **f64 body files.** The f64 kernels (`--gpu-precision f64`) compile
//!   `shaders/f64/<name>.wgsl`, the f64 twin of each body file `shaders/<name>.wgsl`, written by
//!   [`f64_bodies`] ([`f64_source`] per file) and checked in; `shaders/11_math_f64.wgsl`
//!   (hand-written) follows them. The run time `include_str!`s one set or the other
//!   ([`BODIES_F32`], [`BODIES_F64`]) and rewrites no text.
//! * **The header of constants** is written from the shape's typed key
//!   ([`super::pack::HeaderKey`]) in the kernel's float type, with the friction stage's
//!   Gauss–Seidel sweep as a generated `fn friction_sweep()` (`shaders/20_compiled.wgsl` calls
//!   it).
//! * **Constant-trip loops** marked `// unroll` are written out (planar kernels only) from the
//!   header's typed constants (`unroll.rs`).
//!
//! [`kernel_source`] is the one function that puts these together. The complete kernels of the
//! shipped scenarios' shapes are checked in under `shaders/generated/` ([`GENERATED`]): at run
//! time a shape whose source equals one of them is compiled from that file's text
//! ([`checked_in`]), so the kernel that runs can be opened in the repository. Any other shape
//! (a user's own arm, another step or duration) gets its kernel from the same
//! [`kernel_source`] that wrote the checked-in files; [`super::GpuContext::set_dump_dir`]
//! writes it out. `tests/kernels_generated.rs` regenerates every generated file and fails on a
//! difference (`FLEXARM_BLESS=1 cargo test --release --test kernels_generated` rewrites them).

use super::Precision;
use super::pack::HeaderKey;

/// The command that regenerates the generated kernel files.
pub const REGENERATE: &str = "FLEXARM_BLESS=1 cargo test --release --test kernels_generated";

/// The arm kernel's body files (`shaders/`), in their fixed concatenation order after the
/// header (WGSL has no includes): (file name, f32 text).
pub const BODIES_F32: [(&str, &str); 7] = [
    (
        "10_math.wgsl",
        include_str!("../../../shaders/10_math.wgsl"),
    ),
    (
        "30_friction.wgsl",
        include_str!("../../../shaders/30_friction.wgsl"),
    ),
    (
        "20_compiled.wgsl",
        include_str!("../../../shaders/20_compiled.wgsl"),
    ),
    (
        "25_chain3d.wgsl",
        include_str!("../../../shaders/25_chain3d.wgsl"),
    ),
    (
        "40_control.wgsl",
        include_str!("../../../shaders/40_control.wgsl"),
    ),
    (
        "60_main.wgsl",
        include_str!("../../../shaders/60_main.wgsl"),
    ),
    (
        "65_trajectory.wgsl",
        include_str!("../../../shaders/65_trajectory.wgsl"),
    ),
];

/// The f64 kernels' files in concatenation order: the generated twins of [`BODIES_F32`]
/// (`shaders/f64/`, [`f64_bodies`]) and the hand-written `shaders/11_math_f64.wgsl` (the f64
/// versions of 10_math's f32-only functions).
pub const BODIES_F64: [(&str, &str); 8] = [
    (
        "f64/10_math.wgsl",
        include_str!("../../../shaders/f64/10_math.wgsl"),
    ),
    (
        "f64/30_friction.wgsl",
        include_str!("../../../shaders/f64/30_friction.wgsl"),
    ),
    (
        "f64/20_compiled.wgsl",
        include_str!("../../../shaders/f64/20_compiled.wgsl"),
    ),
    (
        "f64/25_chain3d.wgsl",
        include_str!("../../../shaders/f64/25_chain3d.wgsl"),
    ),
    (
        "f64/40_control.wgsl",
        include_str!("../../../shaders/f64/40_control.wgsl"),
    ),
    (
        "f64/60_main.wgsl",
        include_str!("../../../shaders/f64/60_main.wgsl"),
    ),
    (
        "f64/65_trajectory.wgsl",
        include_str!("../../../shaders/f64/65_trajectory.wgsl"),
    ),
    ("11_math_f64.wgsl", MATH_F64),
];

/// The f64 versions of 10_math's f32-only functions (`--gpu-precision f64`).
pub const MATH_F64: &str = include_str!("../../../shaders/11_math_f64.wgsl");

pub use super::unroll::SourceError;

/// The complete WGSL source of the arm's rollout kernel for the shape `key` in `precision`:
/// the header of constants ([`super::pack::HeaderKey`], in the precision's float type, with
/// `friction_sweep`), then the body files of the precision ([`BODIES_F32`] or
/// [`BODIES_F64`]), joined by newlines, with the constant-trip loops marked `// unroll`
/// written out on the planar path (`unroll.rs`). A pure function: equal keys give equal text.
pub fn kernel_source(key: &HeaderKey, precision: Precision) -> Result<String, SourceError> {
    let header = super::pack::header(key, precision);
    let bodies: &[(&str, &str)] = match precision {
        Precision::F32 => &BODIES_F32,
        Precision::F64 => &BODIES_F64,
    };
    let src = std::iter::once(header.text.as_str())
        .chain(bodies.iter().map(|(_, text)| *text))
        .collect::<Vec<_>>()
        .join("\n");
    if key.planar() {
        super::unroll::unroll(&src, &header.u32s)
    } else {
        Ok(src)
    }
}

/// Which shipped shape a checked-in kernel is the kernel of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shipped {
    /// The arm rollout kernel of a scenario file's rollout (no trajectory recorded), in a
    /// precision.
    Arm {
        /// The scenario, relative to the repository root.
        scenario: &'static str,
        /// The kernels' precision.
        precision: Precision,
    },
    /// The piezo kernel of a piezo sweep: `modes` modes, a delay ring of `ring` samples,
    /// `steps` steps (`flexarm::piezo::batch::gpu::kernel_source`).
    Piezo {
        /// The sweep file, relative to the repository root.
        sweep: &'static str,
        /// Modes.
        modes: usize,
        /// Delay ring capacity, samples (the largest loop delay of a block of the sweep).
        ring: usize,
        /// Steps of a rollout.
        steps: usize,
    },
}

/// A checked-in complete kernel (`shaders/generated/`).
#[derive(Debug, Clone, Copy)]
pub struct Generated {
    /// The file name in `shaders/generated/`.
    pub file: &'static str,
    /// The shape it is the kernel of.
    pub shipped: Shipped,
    /// The file's text: [`preamble`] then the kernel source.
    pub text: &'static str,
}

macro_rules! generated {
    ($file:literal, $shipped:expr) => {
        Generated {
            file: $file,
            shipped: $shipped,
            text: include_str!(concat!("../../../shaders/generated/", $file)),
        }
    };
}

/// The complete kernels of the shipped scenarios' shapes, checked in.
/// The piezo sweep's kernels are one per delay ring: a block of its delay-major rollouts gets
/// a ring of the block's largest delay (1 to 9 samples).
pub const GENERATED: [Generated; 15] = [
    generated!(
        "trlfj_swarm-f32.wgsl",
        Shipped::Arm {
            scenario: "scenarios/trlfj_swarm.toml",
            precision: Precision::F32
        }
    ),
    generated!(
        "trlfj_swarm-f64.wgsl",
        Shipped::Arm {
            scenario: "scenarios/trlfj_swarm.toml",
            precision: Precision::F64
        }
    ),
    generated!(
        "trlfj_appII_open_loop-f32.wgsl",
        Shipped::Arm {
            scenario: "scenarios/trlfj_appII_open_loop.toml",
            precision: Precision::F32
        }
    ),
    generated!(
        "trlfj_appII_open_loop-f64.wgsl",
        Shipped::Arm {
            scenario: "scenarios/trlfj_appII_open_loop.toml",
            precision: Precision::F64
        }
    ),
    generated!(
        "puma560_composite-f32.wgsl",
        Shipped::Arm {
            scenario: "scenarios/puma560_composite.toml",
            precision: Precision::F32
        }
    ),
    generated!(
        "puma560_composite-f64.wgsl",
        Shipped::Arm {
            scenario: "scenarios/puma560_composite.toml",
            precision: Precision::F64
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring1.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 1,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring2.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 2,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring3.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 3,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring4.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 4,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring5.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 5,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring6.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 6,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring7.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 7,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring8.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 8,
            steps: 10_000,
        }
    ),
    generated!(
        "piezo-sweep_piezo-ring9.wgsl",
        Shipped::Piezo {
            sweep: "scenarios/sweep_piezo.toml",
            modes: 6,
            ring: 9,
            steps: 10_000,
        }
    ),
];

/// The comment block that opens a generated complete kernel: what it is, how it was written
/// and the command that rewrites it.
pub fn preamble(file: &str, shipped: &Shipped) -> String {
    let what = match shipped {
        Shipped::Arm {
            scenario,
            precision,
        } => format!(
            "// The arm rollout kernel ({}) of the shape of {scenario} (one rollout, no\n\
             // trajectory), as compiled: flexarm::batch::gpu::specialize::kernel_source(key, {})\n\
             // = the header of constants from the shape's typed key, then shaders/{}, with the\n\
             // loops marked `// unroll` written out on the planar path (src/batch/gpu/unroll.rs).\n",
            precision.name(),
            match precision {
                Precision::F32 => "F32",
                Precision::F64 => "F64",
            },
            match precision {
                Precision::F32 => "10..65_*.wgsl",
                Precision::F64 => "f64/10..65_*.wgsl and 11_math_f64.wgsl",
            }
        ),
        Shipped::Piezo {
            sweep,
            modes,
            ring,
            steps,
        } => format!(
            "// The piezo kernel of {sweep} ({modes} modes, a delay ring of {ring} samples, {steps}\n\
             // steps), as compiled: flexarm::piezo::batch::gpu::kernel_source({modes}, {ring}, {steps})\n\
             // = the header of constants, then shaders/10_math.wgsl and shaders/70_piezo.wgsl.\n"
        ),
    };
    format!(
        "// GENERATED FILE shaders/generated/{file}: do not edit.\n{what}\
         // At run time a kernel whose source equals the text below is compiled from this file.\n\
         // Regenerate: {REGENERATE}\n\n"
    )
}

/// The checked-in complete kernel whose source is `src`, if any ([`GENERATED`]).
pub fn checked_in(src: &str) -> Option<&'static Generated> {
    GENERATED.iter().find(|g| {
        g.text.len() > src.len()
            && g.text.ends_with(src)
            && g.text[..g.text.len() - src.len()] == preamble(g.file, &g.shipped)
    })
}

/// The text a kernel of source `src` compiles: the checked-in file's when `src` is one of
/// [`GENERATED`], else `src` itself.
pub fn compiled_text(src: String) -> String {
    match checked_in(&src) {
        Some(g) => g.text.to_string(),
        None => src,
    }
}

// ---- The f64 body files (`--gpu-precision f64`), derived from the f32 ones -----------------

/// The CPU's tolerance for the LuGre root, which the f64 kernels use in place of the f32 one
/// (`FrictionLaw::lugre_newton`, |r| ≤ 1e-13 (1 + |F(0)|)); the Gauss–Seidel sweep's
/// (`GS_TOL`) is written by the header in each precision ([`super::pack::gs_tol`]).
const F64_TOLERANCES: [(&str, &str); 1] = [("LUGRE_TOL", "1e-13")];

/// Built-ins that SPIR-V (GLSL.std.450) takes in 32 bits only: refused in the f64 kernels
/// (`exp` itself is mapped to `exp_f64` of 11_math_f64.wgsl).
const F32_ONLY_BUILTINS: [&str; 18] = [
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh",
    "atanh", "exp2", "log", "log2", "pow", "degrees",
];

/// The names of the module-scope functions of `math` (`fn name(` at the start of a line).
fn function_names(math: &str) -> Vec<String> {
    math.lines()
        .filter_map(|l| l.strip_prefix("fn "))
        .filter_map(|l| l.split('(').next())
        .map(|s| s.trim().to_string())
        .collect()
}

/// The f64 twin of one f32 body file `src` (`--gpu-precision f64`): the functions that `math`
/// (11_math_f64.wgsl) defines again are dropped; `f32` becomes `f64` as a whole word (types,
/// conversions, storage arrays); calls of the built-in `exp` become `exp_f64`; a `let`/`var`
/// initialized by a bare float literal gets the type `f64` (WGSL concretizes an abstract
/// float to f32 there), as does a `select` of two bare float literals; an f32 solver
/// tolerance the file declares becomes the CPU's (`F64_TOLERANCES`). A call of a
/// 32-bit-only built-in is an error naming it. `math` itself is not appended (it is the last
/// file of [`BODIES_F64`]).
pub fn f64_source(src: &str, math: &str) -> Result<String, SourceError> {
    let body = drop_functions(src, &function_names(math));
    let mut refused = vec![];
    let body = map_identifiers(&body, |tok, next| match (tok, next) {
        ("f32", _) => Some("f64".into()),
        ("exp", Some('(')) => Some("exp_f64".into()),
        (t, Some('(')) if F32_ONLY_BUILTINS.contains(&t) => {
            refused.push(t.to_string());
            None
        }
        _ => None,
    });
    if !refused.is_empty() {
        refused.sort();
        refused.dedup();
        return Err(SourceError::F32Only {
            builtins: refused.join(", "),
        });
    }
    let mut out = String::with_capacity(body.len());
    for line in body.lines() {
        out.push_str(&typed_select_literals(&typed_float_let(line)));
        out.push('\n');
    }
    for (name, value) in F64_TOLERANCES {
        let key = format!("const {name}: f64 = ");
        if let Some(start) = out.find(&key) {
            let end = start + out[start..].find(';').expect("a const ends with ;");
            out.replace_range(start + key.len()..end, value);
        }
    }
    Ok(out)
}

/// The comment that opens a generated f64 body file.
fn f64_preamble(name: &str) -> String {
    format!(
        "// GENERATED FILE shaders/f64/{name}: do not edit. The f64 twin of shaders/{name}\n\
         // (`--gpu-precision f64`), written by flexarm::batch::gpu::specialize::f64_source:\n\
         // f32 -> f64, exp -> exp_f64, float-literal lets and selects typed f64, the CPU's LuGre\n\
         // tolerance; the functions of shaders/11_math_f64.wgsl dropped.\n\
         // Regenerate: {REGENERATE}\n"
    )
}

/// The f64 body files of `files` ((name, f32 text), [`f64_source`] of each, opened by a
/// comment saying how it was written): (`f64/<name>`, text). Every tolerance of
/// `F64_TOLERANCES` must be declared by exactly one file (an error names it otherwise).
pub fn f64_set(files: &[(&str, &str)], math: &str) -> Result<Vec<(String, String)>, SourceError> {
    let mut out = Vec::with_capacity(files.len());
    for (name, src) in files {
        let body = f64_source(src, math).map_err(|e| SourceError::InFile {
            file: name.to_string(),
            source: Box::new(e),
        })?;
        out.push((format!("f64/{name}"), f64_preamble(name) + &body));
    }
    for (name, _) in F64_TOLERANCES {
        let key = format!("const {name}: f64 = ");
        let n = out.iter().filter(|(_, t)| t.contains(&key)).count();
        if n != 1 {
            return Err(SourceError::Tolerance { name, count: n });
        }
    }
    Ok(out)
}

/// The f64 body files as [`f64_set`] writes them from the f32 body files ([`BODIES_F32`]):
/// what `shaders/f64/` must hold.
pub fn f64_bodies() -> Result<Vec<(String, String)>, SourceError> {
    f64_set(&BODIES_F32, MATH_F64)
}

/// Calls `f(identifier, next non-blank character)` on every identifier of a WGSL source
/// outside `//` comments and replaces it by what `f` returns (numbers such as `1e-6` or
/// `0x7fu` are single tokens and never seen as identifiers).
fn map_identifiers(src: &str, mut f: impl FnMut(&str, Option<char>) -> Option<String>) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len() + src.len() / 16);
    let mut i = 0;
    let word = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            let end = src[i..].find('\n').map_or(b.len(), |e| i + e);
            out.push_str(&src[i..end]);
            i = end;
        } else if word(b[i]) {
            let start = i;
            while i < b.len() && word(b[i]) {
                i += 1;
            }
            let tok = &src[start..i];
            let next = src[i..].chars().find(|c| !c.is_whitespace());
            match (b[start].is_ascii_digit(), f(tok, next)) {
                (false, Some(r)) => out.push_str(&r),
                _ => out.push_str(tok),
            }
        } else {
            let c = src[i..].chars().next().expect("in bounds");
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// `src` without the module-scope functions named in `names` (from `fn name(` at the start
/// of a line to its matching closing brace).
fn drop_functions(src: &str, names: &[String]) -> String {
    let mut out = src.to_string();
    for name in names {
        let key = format!("\nfn {name}(");
        let Some(start) = out.find(&key) else {
            continue;
        };
        let Some(open) = out[start..].find('{') else {
            continue;
        };
        let mut depth = 0;
        let mut end = None;
        for (k, c) in out[start + open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = Some(start + open + k + 1);
                        break;
                    }
                }
                _ => {}
            }
        }
        if let Some(end) = end {
            out.replace_range(start + 1..end, "");
        }
    }
    out
}

/// Whether `s` is a bare float literal (`0.5`, `-1e-12`; not an integer or hex literal).
fn float_literal(s: &str) -> bool {
    let s = s.trim();
    s.trim_start_matches('-').parse::<f64>().is_ok()
        && s.contains(['.', 'e', 'E'])
        && !s.contains(['x', 'X'])
}

/// `select(1.0, 0.5, c)` (both values bare float literals) → `select(f64(1.0), f64(0.5), c)`:
/// WGSL concretizes the abstract pair to f32.
fn typed_select_literals(line: &str) -> String {
    let mut out = String::new();
    let mut rest = line;
    while let Some(k) = rest.find("select(") {
        let (head, tail) = rest.split_at(k + "select(".len());
        out.push_str(head);
        let mut parts = tail.splitn(3, ',');
        match (parts.next(), parts.next(), parts.next()) {
            (Some(a), Some(b), Some(c)) if float_literal(a) && float_literal(b) => {
                out.push_str(&format!("f64({}), f64({}),{c}", a.trim(), b.trim()));
                return out;
            }
            _ => rest = tail,
        }
    }
    out.push_str(rest);
    out
}

/// `let x = 0.5;` / `var x = -1e-12;` (a bare float literal) → `… x: f64 = …`.
fn typed_float_let(line: &str) -> std::borrow::Cow<'_, str> {
    let t = line.trim_start();
    let Some(rest) = t.strip_prefix("let ").or_else(|| t.strip_prefix("var ")) else {
        return line.into();
    };
    let Some((name, init)) = rest.split_once(" = ") else {
        return line.into();
    };
    let Some(lit) = init.trim_end().strip_suffix(';') else {
        return line.into();
    };
    let ident = !name.is_empty() && name.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_');
    if !(ident && float_literal(lit)) {
        return line.into();
    }
    let indent = &line[..line.len() - t.len()];
    format!("{indent}{} {name}: f64 = {lit};", &t[..3]).into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f64_source_substitutes_types_calls_and_literals() {
        let src = "const H: f32 = 0.1;\nconst GS_TOL: f32 = 1e-6;\nconst LUGRE_TOL: f32 = 2e-6;\n\
                   // f32 in a comment, exp(x) too\n\
                   fn non_finite(x: f32) -> bool {\n    return (bitcast<u32>(x) & 1u) == 1u;\n}\n\
                   fn g(v: vec2<f32>) -> f32 {\n    var a = 0.0;\n    let b = -1e-12;\n    \
                   let c = 2u;\n    var my_f32 = f32(c) + exp (a) + expm1(b) + 1e6;\n    \
                   a = select(1.0, 0.5, c > 1u) + select(a, 0.5, true);\n    return a;\n}\n";
        let math = "fn non_finite(x: f64) -> bool {\n    return false;\n}\n";
        let out = f64_source(src, math).unwrap();
        assert!(out.contains("const H: f64 = 0.1;"), "{out}");
        // GS_TOL is the header's, written in each precision (pack::gs_tol): only typed here.
        assert!(out.contains("const GS_TOL: f64 = 1e-6;"), "{out}");
        assert!(out.contains("const LUGRE_TOL: f64 = 1e-13;"), "{out}");
        assert!(out.contains("// f32 in a comment, exp(x) too"), "{out}");
        assert!(
            !out.contains("bitcast<u32>"),
            "the f32 non_finite is dropped: {out}"
        );
        assert!(out.contains("fn g(v: vec2<f64>) -> f64 {"), "{out}");
        assert!(out.contains("    var a: f64 = 0.0;"), "{out}");
        assert!(out.contains("    let b: f64 = -1e-12;"), "{out}");
        assert!(out.contains("    let c = 2u;"), "{out}");
        assert!(
            out.contains("var my_f32 = f64(c) + exp_f64 (a) + expm1(b) + 1e6;"),
            "{out}"
        );
        assert!(
            out.contains("a = select(f64(1.0), f64(0.5), c > 1u) + select(a, 0.5, true);"),
            "{out}"
        );
        assert!(
            !out.contains("return false;"),
            "math is not appended: {out}"
        );
        let e = f64_source("const GS_TOL: f32 = 1e-6;\nconst LUGRE_TOL: f32 = 1.0;\nfn h(x: f32) -> f32 { return sin(x) + tanh(x); }", "").unwrap_err();
        assert_eq!(
            e,
            SourceError::F32Only {
                builtins: "sin, tanh".into()
            }
        );
        let e = f64_set(&[("a.wgsl", "fn h() {}")], "").unwrap_err();
        assert!(e.to_string().contains("LUGRE_TOL"), "{e}");
        let two = "const LUGRE_TOL: f32 = 2e-6;\n";
        let e = f64_set(&[("a.wgsl", two), ("b.wgsl", two)], "").unwrap_err();
        assert_eq!(
            e,
            SourceError::Tolerance {
                name: "LUGRE_TOL",
                count: 2
            }
        );
        let set = f64_set(&[("a.wgsl", src)], math).unwrap();
        assert_eq!(set[0].0, "f64/a.wgsl");
        assert!(set[0].1.starts_with("// GENERATED FILE shaders/f64/a.wgsl"));
        assert!(set[0].1.ends_with(&out));
    }

    /// The f64 set ends with the hand-written math file, and every f32 body has its twin in
    /// the same order.
    #[test]
    fn f64_files_follow_the_f32_ones() {
        assert_eq!(BODIES_F64.len(), BODIES_F32.len() + 1);
        for ((a, _), (b, _)) in BODIES_F32.iter().zip(&BODIES_F64) {
            assert_eq!(format!("f64/{a}"), *b);
        }
        assert_eq!(BODIES_F64[7].1, MATH_F64);
    }

    /// A checked-in kernel is found from its source alone, and a source that differs by one
    /// character (or lacks the preamble's match) is not.
    #[test]
    fn checked_in_matches_the_whole_source_only() {
        let g = &GENERATED[0];
        let pre = preamble(g.file, &g.shipped);
        assert!(g.text.starts_with(&pre), "{}", g.file);
        let src = &g.text[pre.len()..];
        assert_eq!(checked_in(src).map(|h| h.file), Some(g.file));
        let mut other = src.to_string();
        other.push(' ');
        assert!(checked_in(&other).is_none());
        assert!(checked_in(&src[1..]).is_none());
        assert_eq!(compiled_text(src.to_string()), g.text);
        assert_eq!(compiled_text(other.clone()), other);
    }
}
