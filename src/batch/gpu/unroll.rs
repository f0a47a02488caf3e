//! Writes out the kernels' constant-trip loops before compilation (planar kernels only).
//!
//! A loop of the WGSL whose `for` line ends in `// unroll` is replaced, when the kernel is a
//! planar one (`HeaderKey::planar`) and its trip count follows from the header's `u32`
//! constants (their typed values, and the values of enclosing written-out loops), by one block
//! per trip that binds the loop variable as a constant:
//!
//! ```text
//! for (var i = 0u; i < N; i++) { // unroll      { // unrolled: i = 0u of `for (var i = 0u; i < N; i++)`
//!     S_A[i] = S_RHS[i];                    →        let i = 0u;
//! }                                                  S_A[i] = S_RHS[i];
//!                                                }
//!                                                { // unrolled: i = 1u of …
//! ```
//!
//! The body is kept word for word (same names, same order of operations), so a written-out
//! kernel computes the same expressions in the same order as the loop. Why: llvmpipe (Mesa's
//! software Vulkan device) left most of these loops as loops (measured from its loop limiter:
//! about 240 back-edges per TRLFJ step), and every
//! private array indexed by a loop variable then lives in per-lane stack memory; with
//! constant indices the driver keeps the arrays in registers. The Gauss–Seidel sweep and the
//! Newton loops (data-dependent trip counts) stay loops, and so does every loop of the 3-D
//! tree path (`shaders/25_chain3d.wgsl`, whose compile time on llvmpipe is already 17–102 s):
//! a tree kernel's source is left as it is.
//!
//! A marked loop must count up by `++` from its initial value while its condition holds, and
//! its body must not `break`, `continue` or assign the loop variable (checked: an error names
//! the loop). Loops of more than [`MAX_TRIPS`] trips stay loops (larger chains: compile time).
//! Written by hand: no crate rewrites WGSL loops (naga has no unrolling pass).

use std::collections::HashMap;

/// The marker at the end of a `for` line.
pub(super) const MARK: &str = "// unroll";

/// Why a kernel's source could not be written (a body file the generator cannot take): the
/// file, the loop or the built-in in the way. Errors of the shader files themselves, found by
/// the tests that regenerate `shaders/f64/` and `shaders/generated/`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SourceError {
    /// A loop marked `// unroll` that cannot be written out.
    #[error("unroll: `{head}`: {why}")]
    Unroll {
        /// The loop's first line.
        head: String,
        /// Why (no closing brace, not a counting loop, a `break`, a non-constant trip count).
        why: String,
    },
    /// The f64 twin would call 32-bit-only built-ins.
    #[error(
        "GPU kernel: the f64 variant calls {builtins} (32-bit-only built-ins in SPIR-V); add an \
         f64 version to shaders/11_math_f64.wgsl"
    )]
    F32Only {
        /// The built-ins, comma-separated.
        builtins: String,
    },
    /// An f64 tolerance declared by other than one body file.
    #[error(
        "GPU kernel: `const {name}: f32 = …;` (an f64 tolerance) is declared by {count} body \
         files, not one"
    )]
    Tolerance {
        /// The constant.
        name: &'static str,
        /// Files declaring it.
        count: usize,
    },
    /// The error of one body file.
    #[error("shaders/{file}: {source}")]
    InFile {
        /// The file, under `shaders/`.
        file: String,
        /// The error.
        source: Box<SourceError>,
    },
}

impl From<SourceError> for super::GpuError {
    fn from(e: SourceError) -> super::GpuError {
        super::GpuError::Kernel {
            kernel: "generated".into(),
            stage: "source",
            message: e.to_string(),
        }
    }
}

/// Loops of more trips than this stay loops (a 2-link, 2-rotor TRLFJ has at most 16: its
/// 4 × 4 mass matrix).
pub(super) const MAX_TRIPS: i64 = 16;

/// `src` with its marked loops written out (see the module docs); `consts`: the header's
/// scalar `u32` constants by name, as the header writer recorded them (`pack::Header`).
pub(super) fn unroll(src: &str, consts: &HashMap<String, i64>) -> Result<String, SourceError> {
    let mut out = String::with_capacity(src.len() * 3);
    expand(src, consts, false, &mut out)?;
    Ok(out)
}

/// Appends `src` to `out` with its marked loops written out; `env` holds the constants and
/// the values of the enclosing written-out loops (and, `in_body`, of their bodies' constant
/// `let`s).
fn expand(
    src: &str,
    env: &HashMap<String, i64>,
    in_body: bool,
    out: &mut String,
) -> Result<(), SourceError> {
    let mut env = env.clone();
    let mut rest = src;
    while !rest.is_empty() {
        let (line, tail) = match rest.find('\n') {
            Some(e) => (&rest[..=e], &rest[e + 1..]),
            None => (rest, ""),
        };
        let t = line.trim();
        let Some(head) = t.strip_suffix(MARK).map(str::trim_end) else {
            // A `let` with a constant value (e.g. `let i = N - 1u - ii;`) may bound an inner
            // written-out loop.
            if let Some((name, v)) = constant_let(t, &env).filter(|_| in_body) {
                env.insert(name, v);
            }
            out.push_str(line);
            rest = tail;
            continue;
        };
        let (body, after) = block(tail).ok_or_else(|| unroll_err(t, "no closing brace"))?;
        let (var, init, cond) =
            parse_for(head).ok_or_else(|| unroll_err(t, "not `for (var i = …; …; i++) {`"))?;
        check_body(body, &var, head)?;
        let indent = &line[..line.len() - line.trim_start().len()];
        let trips = trip_values(&var, &init, &cond, &env)
            .ok_or_else(|| unroll_err(head, "the trip count is not a constant"))?;
        match trips {
            Some(values) => {
                let for_ = head.trim_end_matches('{').trim_end();
                for v in values {
                    out.push_str(&format!(
                        "{indent}{{ // unrolled: {var} = {v}u of `{for_}`\n"
                    ));
                    out.push_str(&format!("{indent}    let {var} = {v}u;\n"));
                    let mut inner = env.clone();
                    inner.insert(var.clone(), v);
                    expand(body, &inner, true, out)?;
                    out.push_str(&format!("{indent}}}\n"));
                }
            }
            None => {
                // Too many trips: the loop stays (its inner marked loops are still expanded
                // where they can be).
                out.push_str(&line.replace(MARK, "// (too long to unroll)"));
                expand(body, &env, in_body, out)?;
                out.push_str(&format!("{indent}}}\n"));
            }
        }
        rest = after;
    }
    Ok(())
}

/// `let NAME = EXPR;` with a constant value.
fn constant_let(t: &str, env: &HashMap<String, i64>) -> Option<(String, i64)> {
    let (name, e) = t.strip_prefix("let ")?.split_once(" = ")?;
    let name = name.trim();
    if !name.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_') {
        return None;
    }
    Some((name.to_string(), eval(e.trim().strip_suffix(';')?, env)?))
}

/// The body of the block opened at the end of the previous line (up to, not including, the
/// line of its closing brace), and the text after that line.
fn block(s: &str) -> Option<(&str, &str)> {
    let b = s.as_bytes();
    let mut depth = 1;
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                i += s[i..].find('\n').unwrap_or(s.len() - i);
                continue;
            }
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    let line_start = s[..i].rfind('\n').map_or(0, |k| k + 1);
                    if !s[line_start..i].trim().is_empty() {
                        return None; // the closing brace must start its line
                    }
                    let end = s[i..].find('\n').map_or(s.len(), |k| i + k + 1);
                    return Some((&s[..line_start], &s[end..]));
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// `for (var i = INIT; COND; i++) {` → (i, INIT, COND).
fn parse_for(head: &str) -> Option<(String, String, String)> {
    let inner = head
        .strip_prefix("for (")?
        .strip_suffix('{')?
        .trim_end()
        .strip_suffix(')')?;
    let mut parts = inner.split(';').map(str::trim);
    let (init, cond, step) = (parts.next()?, parts.next()?, parts.next()?);
    let (var, init) = init.strip_prefix("var ")?.split_once(" = ")?;
    let var = var.trim();
    (step == format!("{var}++")).then(|| (var.to_string(), init.to_string(), cond.to_string()))
}

/// The error of the marked loop that starts with `head`.
fn unroll_err(head: &str, why: &str) -> SourceError {
    SourceError::Unroll {
        head: head.to_string(),
        why: why.to_string(),
    }
}

/// No `break`/`continue`, no declaration of or assignment to the loop variable (the error
/// names the loop, `head`, and says which).
fn check_body(body: &str, var: &str, head: &str) -> Result<(), SourceError> {
    let toks = tokens(body);
    for (k, t) in toks.iter().enumerate() {
        if t == "break" || t == "continue" {
            return Err(unroll_err(head, &format!("the body has `{t}`")));
        }
        if t == var {
            let prev = k.checked_sub(1).map(|p| toks[p].as_str());
            let next = toks.get(k + 1).map(String::as_str);
            if matches!(prev, Some("let" | "var"))
                || matches!(next, Some("=" | "+=" | "-=" | "*=" | "++" | "--"))
            {
                return Err(unroll_err(
                    head,
                    &format!("the body declares or assigns `{var}`"),
                ));
            }
        }
    }
    Ok(())
}

/// The loop variable's values, None when more than [`MAX_TRIPS`]; outer None when INIT or
/// COND is not constant.
fn trip_values(
    var: &str,
    init: &str,
    cond: &str,
    env: &HashMap<String, i64>,
) -> Option<Option<Vec<i64>>> {
    let mut v = eval(init, env)?;
    let mut env = env.clone();
    let mut values = vec![];
    loop {
        env.insert(var.to_string(), v);
        if eval(cond, &env)? == 0 {
            return Some(Some(values));
        }
        if values.len() as i64 >= MAX_TRIPS {
            return Some(None);
        }
        values.push(v);
        v += 1;
    }
}

/// Tokens of WGSL text (comments dropped): words, numbers and operators.
fn tokens(s: &str) -> Vec<String> {
    let b = s.as_bytes();
    let mut out = vec![];
    let mut i = 0;
    let word = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            i += s[i..].find('\n').unwrap_or(s.len() - i);
        } else if word(c) {
            let st = i;
            while i < b.len() && word(b[i]) {
                i += 1;
            }
            out.push(s[st..i].to_string());
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else {
            let two = s.get(i..i + 2).unwrap_or("");
            if [
                "<=", ">=", "==", "!=", "+=", "-=", "*=", "++", "--", "&&", "||",
            ]
            .contains(&two)
            {
                out.push(two.to_string());
                i += 2;
            } else {
                let ch = s[i..].chars().next().expect("in bounds");
                out.push(ch.to_string());
                i += ch.len_utf8();
            }
        }
    }
    out
}

/// Value of an integer expression of literals (`2u`, `2`), names in `env`, `+ - * / %`,
/// parentheses and one comparison (`< <= > >= == !=`, 1 for true); None when anything else
/// (a runtime value) appears.
fn eval(e: &str, env: &HashMap<String, i64>) -> Option<i64> {
    let toks = tokens(e);
    let mut p = Parser {
        t: &toks,
        k: 0,
        env,
    };
    let v = p.cmp()?;
    (p.k == toks.len()).then_some(v)
}

struct Parser<'a> {
    t: &'a [String],
    k: usize,
    env: &'a HashMap<String, i64>,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&str> {
        self.t.get(self.k).map(String::as_str)
    }
    fn cmp(&mut self) -> Option<i64> {
        let a = self.sum()?;
        let op = match self.peek() {
            Some(op @ ("<" | "<=" | ">" | ">=" | "==" | "!=")) => op.to_string(),
            _ => return Some(a),
        };
        self.k += 1;
        let b = self.sum()?;
        Some(match op.as_str() {
            "<" => a < b,
            "<=" => a <= b,
            ">" => a > b,
            ">=" => a >= b,
            "==" => a == b,
            _ => a != b,
        } as i64)
    }
    fn sum(&mut self) -> Option<i64> {
        let mut a = self.product()?;
        while let Some(op @ ("+" | "-")) = self.peek() {
            let plus = op == "+";
            self.k += 1;
            let b = self.product()?;
            a = if plus { a + b } else { a - b };
        }
        Some(a)
    }
    fn product(&mut self) -> Option<i64> {
        let mut a = self.atom()?;
        while let Some(op @ ("*" | "/" | "%")) = self.peek() {
            let op = op.to_string();
            self.k += 1;
            let b = self.atom()?;
            a = match op.as_str() {
                "*" => a * b,
                "/" => a.checked_div(b)?,
                _ => a.checked_rem(b)?,
            };
        }
        Some(a)
    }
    fn atom(&mut self) -> Option<i64> {
        let t = self.peek()?.to_string();
        self.k += 1;
        if t == "(" {
            let v = self.sum()?;
            (self.peek() == Some(")")).then_some(())?;
            self.k += 1;
            return Some(v);
        }
        if t.as_bytes()[0].is_ascii_digit() {
            return t.trim_end_matches('u').parse().ok();
        }
        self.env.get(&t).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env() -> HashMap<String, i64> {
        [("N", 2), ("NX", 4), ("NONE", 0xffff_ffff)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect()
    }

    #[test]
    fn constant_expressions() {
        let e = env();
        assert_eq!(eval("N - 2u - 0u", &e), Some(0));
        assert_eq!(eval("(NX + 1u) * N % 3u", &e), Some(1));
        assert_eq!(eval("1u + 1u < N", &e), Some(0));
        assert_eq!(eval("i < N", &e), None);
    }

    #[test]
    fn nested_loops_with_dependent_bounds_are_written_out() {
        let src = "\
fn f() {
    for (var ii = 0u; ii < N; ii++) { // unroll
        let i = N - 1u - ii;
        for (var k = i + 1u; k < N; k++) { // unroll
            v -= S[k * N + i];
        }
    }
}
";
        let out = unroll(src, &env()).unwrap();
        // ii = 0: i = 1, no inner trip; ii = 1: i = 0, one inner trip k = 1.
        assert_eq!(out.matches("let ii = ").count(), 2);
        assert_eq!(out.matches("let k = 1u;").count(), 1);
        assert_eq!(out.matches("v -= S[k * N + i];").count(), 1);
        assert!(!out.lines().any(|l| l.trim_start().starts_with("for (")));
        assert_eq!(out.matches('{').count(), out.matches('}').count());
    }

    #[test]
    fn long_and_unmarked_loops_stay_and_bad_bodies_are_refused() {
        let long = "for (var i = 0u; i < 17u; i++) { // unroll\n    x += 1.0;\n}\n";
        let out = unroll(long, &env()).unwrap();
        assert!(out.starts_with("for (var i = 0u; i < 17u; i++) {"));
        assert!(!out.contains("let i"));
        let plain = "for (var i = 0u; i < N; i++) {\n    x += 1.0;\n}\n";
        assert_eq!(unroll(plain, &env()).unwrap(), plain);
        let brk = "for (var i = 0u; i < N; i++) { // unroll\n    if x { break; }\n}\n";
        assert_eq!(
            unroll(brk, &env()).unwrap_err(),
            SourceError::Unroll {
                head: "for (var i = 0u; i < N; i++) {".into(),
                why: "the body has `break`".into()
            }
        );
        let runtime = "for (var i = 0u; i < n; i++) { // unroll\n    x += 1.0;\n}\n";
        assert!(
            unroll(runtime, &env())
                .unwrap_err()
                .to_string()
                .contains("not a constant")
        );
    }
}
