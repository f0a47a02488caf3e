//! The header of constants that opens every generated kernel ([`Header`]): WGSL
//! declarations written from typed values, with the scalar `u32` constants kept by value for
//! the loop write-out (`unroll.rs`). Written by the shape's parts: the planar and friction
//! constants (`pack.rs`), the 3-D tree (`chain3d.rs`) and the trajectory recording
//! (`traj.rs`).

use super::Precision;
use std::fmt::Write;

/// `x` as a WGSL abstract float literal at full f64 precision (the f32 kernels round it to the
/// nearest f32 when it concretizes, as `x as f32`).
fn f(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

/// The header of constants of a kernel, written from typed values: the WGSL text, and the
/// value of every scalar `u32` constant it declares (the loop write-out's trip counts,
/// `unroll.rs`), so nothing is parsed back out of the text.
#[derive(Debug, Clone)]
pub(super) struct Header {
    /// The WGSL declarations.
    pub(super) text: String,
    /// The scalar `u32` constants, by name.
    pub(super) u32s: std::collections::HashMap<String, i64>,
    /// The WGSL float type of the kernel ("f32" or "f64").
    float: &'static str,
}

impl Header {
    pub(super) fn new(precision: Precision) -> Header {
        Header {
            text: String::new(),
            u32s: Default::default(),
            float: precision.name(),
        }
    }
    /// `const NAME: u32 = Vu;`
    pub(super) fn u32(&mut self, name: &str, v: usize) {
        let _ = writeln!(self.text, "const {name}: u32 = {v}u;");
        self.u32s.insert(name.to_string(), v as i64);
    }
    /// `const NAME: u32 = 0x…u;` (hexadecimal).
    pub(super) fn u32_hex(&mut self, name: &str, v: u32) {
        let _ = writeln!(self.text, "const {name}: u32 = {v:#x}u;");
        self.u32s.insert(name.to_string(), v as i64);
    }
    /// `const NAME: f32 = x;` in the kernel's float type, `x` at full f64 precision (the f32
    /// kernels round it to the nearest f32 when the literal concretizes, as `x as f32`).
    pub(super) fn float(&mut self, name: &str, x: f64) {
        let _ = writeln!(self.text, "const {name}: {} = {};", self.float, f(x));
    }
    /// `const NAME: bool = b;`
    pub(super) fn bool(&mut self, name: &str, b: bool) {
        let _ = writeln!(self.text, "const {name}: bool = {b};");
    }
    /// A private `array<u32, len>` initialized with `vals` (padded with zeros to `len`).
    pub(super) fn arr_u32(&mut self, name: &str, len: usize, vals: &[u32]) {
        let mut v: Vec<String> = vals.iter().map(|x| format!("{x}u")).collect();
        while v.len() < len {
            v.push("0u".into());
        }
        let _ = writeln!(
            self.text,
            "var<private> {name}: array<u32, {len}> = array<u32, {len}>({});",
            v.join(", ")
        );
    }
}
