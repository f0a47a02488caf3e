//! The typed host ↔ device structs against the kernel files: each WGSL declaration is the
//! text its Rust twin generates, and naga's layout of the parsed kernel (size, member
//! offsets and sizes) equals Rust's. No device needed.
#![cfg(feature = "gpu")] // the WGSL structs of the GPU kernels

use flexarm::batch::gpu::Dispatch;
use flexarm::batch::gpu::layout::{GpuStruct, check_struct, naga_layout};
use flexarm::piezo::batch::gpu::{PiezoRollout, kernel_source};

flexarm::gpu_struct! {
    /// A struct whose Rust layout differs from WGSL's (vec4 aligns to 16 bytes).
    pub struct Misaligned {
        /// One float.
        pub a: f32 => "f32",
        /// Four floats: offset 4 in Rust, 16 in WGSL.
        pub b: [f32; 4] => "vec4<f32>",
    }
}

#[test]
fn piezo_kernel_structs_match_their_rust_twins() {
    for (m, ring, steps) in [(1, 1, 10), (3, 4, 100), (6, 64, 50_000)] {
        let src = kernel_source(m, ring, steps);
        check_struct::<PiezoRollout>(&src, "70_piezo.wgsl").unwrap();
        check_struct::<Dispatch>(&src, "70_piezo.wgsl").unwrap();
    }
    assert_eq!(std::mem::size_of::<PiezoRollout>(), 64);
    assert_eq!(std::mem::size_of::<Dispatch>(), 32);
}

#[test]
fn arm_kernel_declares_the_shared_dispatch_struct() {
    // The same declaration text as the piezo kernel's, whose naga layout is checked above.
    let main = include_str!("../shaders/60_main.wgsl");
    assert!(
        main.contains(&Dispatch::wgsl()),
        "60_main.wgsl must declare Dispatch as flexarm::batch::gpu::Dispatch generates it:\n{}",
        Dispatch::wgsl()
    );
}

#[test]
fn the_check_finds_a_misaligned_member_and_a_changed_declaration() {
    let src = format!(
        "{}\n@group(0) @binding(0) var<uniform> u: Misaligned;\n",
        Misaligned::wgsl()
    );
    let module = naga::front::wgsl::parse_str(&src).unwrap();
    let (size, members) = naga_layout(&module, "Misaligned").unwrap();
    assert_eq!(
        (size, members[1].1),
        (32, 16),
        "naga aligns vec4 to 16 bytes"
    );
    let e = check_struct::<Misaligned>(&src, "t.wgsl").unwrap_err();
    assert_eq!((e.file.as_str(), e.name), ("t.wgsl", "Misaligned"));
    assert_eq!(e.what, "32 bytes in WGSL, 20 in Rust");
    let e = check_struct::<Dispatch>(&src, "t.wgsl")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("t.wgsl: struct Dispatch: the declaration differs"),
        "{e}"
    );
    let ok = format!(
        "{}\n@group(0) @binding(0) var<uniform> u: Dispatch;\n",
        Dispatch::wgsl()
    );
    check_struct::<Dispatch>(&ok, "t.wgsl").unwrap();
    // Members reordered: refused by the text check.
    let swapped = ok
        .replace("    count: u32,\n", "")
        .replace("    pad2: u32,\n", "    pad2: u32,\n    count: u32,\n");
    assert!(check_struct::<Dispatch>(&swapped, "t.wgsl").is_err());
}
