//! The device for the GPU tests: the first adapter wgpu offers (software Vulkan in CI).
//! Without one the test is skipped, unless `FLEXARM_REQUIRE_GPU=1` (CI sets it), where the
//! missing adapter fails the test instead.

use flexarm::batch::gpu::GpuContext;

/// A device context, or `None` (skip) when there is no adapter and none is required.
pub fn context() -> Option<GpuContext> {
    match GpuContext::new() {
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
