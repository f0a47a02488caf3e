//! The device for the GPU tests: the first adapter wgpu offers (software Vulkan in CI).
//! Without one the test is skipped, unless `FLEXARM_REQUIRE_GPU=1` (CI sets it), where the
//! missing adapter fails the test instead.

use flexarm::batch::gpu::GpuContext;

/// A device context, or `None` (skip) when there is no adapter and none is required.
pub fn context() -> Option<GpuContext> {
    context_with(flexarm::batch::gpu::Precision::F32)
}

/// [`context`] with the batch kernels in f64 (`--gpu-precision f64`). An adapter without
/// 64-bit shader support fails the test under `FLEXARM_REQUIRE_GPU=1` too (the software
/// Vulkan device of CI has it).
#[allow(dead_code)]
pub fn context_f64() -> Option<GpuContext> {
    context_with(flexarm::batch::gpu::Precision::F64)
}

fn context_with(precision: flexarm::batch::gpu::Precision) -> Option<GpuContext> {
    match GpuContext::with_precision(precision) {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("FLEXARM_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("FLEXARM_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping: {e}");
            None
        }
    }
}
