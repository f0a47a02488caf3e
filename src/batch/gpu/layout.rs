//! Typed host ↔ device structs: each is declared once with `gpu_struct!`, which gives the
//! `#[repr(C)]` bytemuck struct the host writes and the WGSL declaration the kernel files
//! carry verbatim (a test compares the files' text with [`GpuStruct::wgsl`] and the Rust
//! sizes and member offsets with naga's layout of the parsed kernel).

/// A struct shared by the host and the kernels.
pub trait GpuStruct: bytemuck::Pod {
    /// The struct's name in WGSL (the Rust name).
    const NAME: &'static str;
    /// Its members: (name, WGSL type, byte offset in the Rust struct, byte size).
    fn members() -> Vec<(&'static str, &'static str, usize, usize)>;
    /// The WGSL declaration, as it appears in the kernel files (`struct Name { … }`), with
    /// the member docs as `//` comments.
    fn wgsl() -> String;
}

/// Declares a `#[repr(C)]` bytemuck struct and its WGSL twin from one description:
/// `member: RustType => "wgsl type"`, each member with a doc comment (copied into the WGSL).
/// The caller needs `bytemuck` (a dependency of this crate).
#[macro_export]
macro_rules! gpu_struct {
    (
        $(#[doc = $doc:literal])*
        pub struct $name:ident {
            $( $(#[doc = $fdoc:literal])* pub $f:ident : $t:ty => $w:literal ),* $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name {
            $( $(#[doc = $fdoc])* pub $f: $t ),*
        }
        impl $crate::batch::gpu::layout::GpuStruct for $name {
            const NAME: &'static str = stringify!($name);
            fn members() -> Vec<(&'static str, &'static str, usize, usize)> {
                vec![$( (
                    stringify!($f),
                    $w,
                    ::std::mem::offset_of!($name, $f),
                    ::std::mem::size_of::<$t>(),
                ) ),*]
            }
            fn wgsl() -> String {
                let mut s = String::new();
                $( s.push_str(&format!("//{}\n", $doc)); )*
                s.push_str(concat!("struct ", stringify!($name), " {\n"));
                $(
                    $( s.push_str(&format!("    //{}\n", $fdoc)); )*
                    s.push_str(concat!("    ", stringify!($f), ": ", $w, ",\n"));
                )*
                s.push_str("}\n");
                s
            }
        }
    };
}

gpu_struct! {
    /// What one dispatch of any batch kernel is told (uniform, binding 4).
    pub struct Dispatch {
        /// Rollouts of the chunk.
        pub count: u32 => "u32",
        /// Control periods one dispatch runs at most (arm kernels; pack::periods_per_dispatch).
        pub periods: u32 => "u32",
        /// Trip count of the loop-limiter probe (arm kernels), read from this uniform so that
        /// no compiler can unroll the probe away.
        pub probe: u32 => "u32",
        /// Invocations per row of the dispatch grid: rollout = gid.y * row_x + gid.x.
        pub row_x: u32 => "u32",
        /// Back-edges burnt after each dispatch's first period (arm kernels; 0 except in the
        /// tests of the roll-back).
        pub burn: u32 => "u32",
        /// Padding to 32 bytes.
        pub pad0: u32 => "u32",
        /// Padding.
        pub pad1: u32 => "u32",
        /// Padding.
        pub pad2: u32 => "u32",
    }
}

/// A struct's byte layout: its size and its members' (name, offset, size), bytes.
pub type StructLayout = (u32, Vec<(String, u32, u32)>);

/// The byte layout naga gives the struct `name` of a WGSL module: its size and its members'
/// (name, offset, size); None when the module has no such struct.
pub fn naga_layout(module: &naga::Module, name: &str) -> Option<StructLayout> {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).ok()?;
    module.types.iter().find_map(|(h, ty)| match &ty.inner {
        naga::TypeInner::Struct { members, span } if ty.name.as_deref() == Some(name) => {
            let _ = h;
            Some((
                *span,
                members
                    .iter()
                    .map(|m| {
                        (
                            m.name.clone().unwrap_or_default(),
                            m.offset,
                            layouter[m.ty].size,
                        )
                    })
                    .collect(),
            ))
        }
        _ => None,
    })
}

/// Checks that `T` and the struct of the same name in the WGSL `src` agree: the declaration
/// text is [`GpuStruct::wgsl`] verbatim, and naga's size and member offsets and sizes equal
/// Rust's. The error says what differs.
pub fn check_struct<T: GpuStruct>(src: &str, file: &str) -> Result<(), LayoutError> {
    let err = |what: String| LayoutError {
        file: file.to_string(),
        name: T::NAME,
        what,
    };
    if !src.contains(&T::wgsl()) {
        return Err(err(format!(
            "the declaration differs from the one its Rust twin generates:\n{}",
            T::wgsl()
        )));
    }
    let module = naga::front::wgsl::parse_str(src).map_err(|e| err(e.emit_to_string(src)))?;
    let (size, members) =
        naga_layout(&module, T::NAME).ok_or_else(|| err("no such struct".into()))?;
    if size as usize != std::mem::size_of::<T>() {
        return Err(err(format!(
            "{size} bytes in WGSL, {} in Rust",
            std::mem::size_of::<T>()
        )));
    }
    let rust: Vec<(String, u32, u32)> = T::members()
        .into_iter()
        .map(|(n, _, o, s)| (n.to_string(), o as u32, s as u32))
        .collect();
    if rust != members {
        return Err(err(format!(
            "members (name, offset, size) differ: WGSL {members:?}, Rust {rust:?}"
        )));
    }
    Ok(())
}

/// A WGSL struct that disagrees with its Rust twin ([`check_struct`]): the file, the struct
/// and what differs (declaration text, size, member offsets).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: struct {name}: {what}")]
pub struct LayoutError {
    /// The WGSL file.
    pub file: String,
    /// The struct.
    pub name: &'static str,
    /// What differs.
    pub what: String,
}
