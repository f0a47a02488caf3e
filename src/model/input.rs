//! Bounded reading of input files and the helpers that keep error messages short.
//!
//! Every file flexarm reads (URDF, scenario, sweep and tune files) goes through
//! [`read_text`]: at most `limit` bytes are read (a file larger than its limit, or a device
//! such as `/dev/urandom`, is an error after reading `limit + 1` bytes, so memory stays
//! bounded), and text that is not UTF-8 is an error giving the byte offset, line and column
//! of the first bad byte. Values echoed in messages go through [`shorten`].

use std::io::Read;
use std::path::Path;

/// Largest URDF file read, bytes (the shipped 6-joint PUMA is 6 kB; meshes are referenced by
/// file name, never inlined).
pub const MAX_URDF_BYTES: u64 = 16 << 20;
/// Largest scenario, sweep or tune file read, bytes (the shipped ones are below 10 kB).
pub const MAX_TOML_BYTES: u64 = 1 << 20;
/// Deepest element nesting accepted in a URDF (the deepest URDF construct,
/// `robot/link/visual/geometry/mesh`, has depth 5). Checked before any XML parsing.
pub const MAX_XML_DEPTH: usize = 64;
/// Characters of a value kept when it is echoed in a message.
pub const ECHO_CHARS: usize = 80;

/// Why an input file could not be read as text.
#[derive(Debug)]
pub enum ReadError {
    /// Opening or reading failed.
    Io(std::io::Error),
    /// The file is larger than the limit, bytes.
    TooLarge(u64),
    /// Not UTF-8: byte offset (0-based), line and column (1-based) of the first bad byte.
    NotUtf8 {
        /// Byte offset.
        offset: usize,
        /// Line.
        line: usize,
        /// Column (in bytes).
        column: usize,
    },
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io(e) => write!(f, "{e}"),
            ReadError::TooLarge(limit) => write!(
                f,
                "larger than the {} limit for this kind of file (is it the right file?)",
                human_bytes(*limit)
            ),
            ReadError::NotUtf8 {
                offset,
                line,
                column,
            } => write!(
                f,
                "not UTF-8 text: invalid byte at offset {offset} (line {line}, column {column})"
            ),
        }
    }
}

fn human_bytes(n: u64) -> String {
    if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else if n >= 1 << 10 && n.is_multiple_of(1 << 10) {
        format!("{} KiB", n >> 10)
    } else {
        format!("{n} bytes")
    }
}

/// Reads at most `limit` bytes of `path` as UTF-8 text.
pub fn read_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    let f = std::fs::File::open(path).map_err(ReadError::Io)?;
    if f.metadata().is_ok_and(|m| m.is_dir()) {
        return Err(ReadError::Io(std::io::Error::other("is a directory")));
    }
    let mut bytes = Vec::new();
    f.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(ReadError::Io)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge(limit));
    }
    text_of(bytes)
}

/// `bytes` as a String, or where the first invalid UTF-8 byte is.
pub fn text_of(bytes: Vec<u8>) -> Result<String, ReadError> {
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let b = e.as_bytes();
        let (line, column) = line_col(b, offset);
        ReadError::NotUtf8 {
            offset,
            line,
            column,
        }
    })
}

/// 1-based line and byte column of `offset` in `b`.
pub fn line_col(b: &[u8], offset: usize) -> (usize, usize) {
    let before = &b[..offset.min(b.len())];
    let line = before.iter().filter(|&&c| c == b'\n').count() + 1;
    let col = before.iter().rev().take_while(|&&c| c != b'\n').count() + 1;
    (line, col)
}

/// `s` when short; otherwise its first [`ECHO_CHARS`] characters, an ellipsis and the total
/// length, so that a 200 kB attribute gives a one-line message.
pub fn shorten(s: &str) -> String {
    let n = s.chars().count();
    if n <= ECHO_CHARS {
        return s.to_string();
    }
    let head: String = s.chars().take(ECHO_CHARS).collect();
    format!("{head}… ({n} characters in all)")
}

/// Each line of a (parser) message cut with [`shorten`]-like rules at `max` characters,
/// and at most 12 lines: third-party parsers quote the offending line in full.
pub fn clip_lines(msg: &str, max: usize) -> String {
    let mut out: Vec<String> = Vec::new();
    for (i, l) in msg.lines().enumerate() {
        if i == 12 {
            out.push("…".into());
            break;
        }
        let n = l.chars().count();
        if n > max {
            let head: String = l.chars().take(max).collect();
            out.push(format!("{head}… ({n} characters)"));
        } else {
            out.push(l.to_string());
        }
    }
    out.join("\n")
}

/// A number formatted for a message: plain for ordinary magnitudes, scientific with 4
/// significant digits otherwise (never 300 digits for 1e300).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&a) {
        let s = format!("{v}");
        if s.len() <= 16 {
            return s;
        }
    }
    format!("{v:.4e}")
}

/// The first element nested deeper than `max` in an XML text, as (line, depth), found by a
/// linear scan of the tags (comments, CDATA, processing instructions and quoted attribute
/// values skipped) before any parser recurses into it.
pub fn xml_too_deep(text: &str, max: usize) -> Option<(usize, usize)> {
    let b = text.as_bytes();
    let mut i = 0;
    let mut depth = 0usize;
    let find = |from: usize, pat: &[u8]| -> usize {
        b[from.min(b.len())..]
            .windows(pat.len())
            .position(|w| w == pat)
            .map_or(b.len(), |p| from + p + pat.len())
    };
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &b[i..];
        if rest.starts_with(b"<!--") {
            i = find(i + 4, b"-->");
        } else if rest.starts_with(b"<![CDATA[") {
            i = find(i + 9, b"]]>");
        } else if rest.starts_with(b"<?") {
            i = find(i + 2, b"?>");
        } else if rest.starts_with(b"<!") {
            i = find(i + 2, b">");
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            i = find(i + 2, b">");
        } else {
            // A start tag: find its end outside quotes.
            let start = i;
            let mut j = i + 1;
            let mut quote = 0u8;
            while j < b.len() {
                let c = b[j];
                if quote != 0 {
                    if c == quote {
                        quote = 0;
                    }
                } else if c == b'"' || c == b'\'' {
                    quote = c;
                } else if c == b'>' {
                    break;
                }
                j += 1;
            }
            let self_closing = j < b.len() && j > start && b[j - 1] == b'/';
            if !self_closing {
                depth += 1;
                if depth > max {
                    return Some((line_col(b, start).0, depth));
                }
            }
            i = j + 1;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_scan_counts_only_open_elements() {
        let ok = "<a><!-- <x><x><x> --><b x='<y>'/><c><![CDATA[<z><z>]]></c></a>";
        assert_eq!(xml_too_deep(ok, 2), None);
        let deep = format!("<r>\n{}", "<e>".repeat(10));
        // <r> is depth 1; the third <e> is depth 4 > 3, on line 2.
        assert_eq!(xml_too_deep(&deep, 3), Some((2, 4)));
    }

    #[test]
    fn shorten_keeps_short_values_and_counts_long_ones() {
        assert_eq!(shorten("1.5"), "1.5");
        let long = "x".repeat(200_000);
        let s = shorten(&long);
        assert!(s.len() < 200, "{s}");
        assert!(s.ends_with("(200000 characters in all)"), "{s}");
    }

    #[test]
    fn numbers_print_compactly() {
        assert_eq!(num(1.5729), "1.5729");
        assert_eq!(num(1e300), "1.0000e300");
        assert_eq!(num(-2.5e-7), "-2.5000e-7");
        assert_eq!(num(0.0), "0");
    }

    #[test]
    fn utf8_error_points_at_the_byte() {
        let e = text_of(b"ab\ncd\xffe".to_vec()).unwrap_err();
        match e {
            ReadError::NotUtf8 {
                offset,
                line,
                column,
            } => assert_eq!((offset, line, column), (5, 2, 3)),
            other => panic!("{other}"),
        }
    }
}

/// A name that is none of the allowed ones (a backend, precision, integrator, rotor coupling,
/// view …): what it names, the text given and the allowed names.
///
/// ```
/// use flexarm::prelude::*;
/// let e = "euler".parse::<Integrator>().unwrap_err();
/// assert_eq!((e.what, e.value.as_str()), ("integrator", "euler"));
/// assert_eq!(e.to_string(), "integrator 'euler': expected rk4 or semi_implicit_euler");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} '{value}': expected {expected}")]
pub struct ParseChoiceError {
    /// What the name names: `backend`, `precision`, `integrator`, `rotor coupling`, `view`.
    pub what: &'static str,
    /// The name given.
    pub value: String,
    /// The allowed names.
    pub expected: &'static str,
}
