//! The choice of batch engine ([`Backend`]) and of the device kernels' precision
//! ([`Precision`]), and the description of a device ([`AdapterInfo`]): always compiled, so that
//! sweeps, tuning and their files are the same with or without the `gpu` feature.

/// Which engine runs a batch (`--backend`; [`std::str::FromStr`] / [`std::fmt::Display`] spell it `auto`, `gpu`, `cpu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// A GPU adapter when there is one and the rollouts are supported, else the CPU.
    #[default]
    Auto,
    /// The GPU kernels; an error when there is no adapter or a rollout is unsupported.
    Gpu,
    /// The CPU batch runner.
    Cpu,
}

/// Floating-point precision of the batch kernels on the device (`--gpu-precision`). The
/// kernels are written in f32 and run on every backend (Vulkan, Metal, DX12); the f64 variant
/// compiles their checked-in f64 twins (`shaders/f64/`, `batch::gpu::specialize`) and needs an
/// adapter with `SHADER_F64` and `SHADER_INT64`, which wgpu 30 offers on Vulkan only (not
/// Metal, not DX12). The piezo kernel stays f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// 32-bit floats with compensated (two-float) state sums: fast on any device.
    #[default]
    F32,
    /// 64-bit floats, as the CPU (the state pairs become double-double): tracks the CPU's
    /// trajectories to ~1e-12 (README "GPU backend").
    F64,
}

impl Precision {
    /// "f32" or "f64".
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
    /// Bytes per float on the device.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F64 => 8,
        }
    }
}

/// The adapter a context runs on.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AdapterInfo {
    /// Adapter name (e.g. "llvmpipe (LLVM 19.1.7, 256 bits)", "NVIDIA H100").
    pub name: String,
    /// Driver name and version.
    pub driver: String,
    /// Graphics API backend ("vulkan", …).
    pub api: String,
    /// Device type ("Cpu" for a software rasterizer, "DiscreteGpu", …).
    pub device_type: String,
    /// Precision of the batch kernels on this context ("f32" or "f64", [`Precision`]).
    pub precision: String,
}

impl std::fmt::Display for AdapterInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}, {}, {}), {} kernels",
            self.name, self.driver, self.api, self.device_type, self.precision
        )
    }
}

pub use crate::model::input::ParseChoiceError;

impl std::str::FromStr for Backend {
    type Err = ParseChoiceError;
    /// `auto`, `gpu` or `cpu`.
    fn from_str(s: &str) -> Result<Backend, ParseChoiceError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Backend::Auto),
            "gpu" => Ok(Backend::Gpu),
            "cpu" => Ok(Backend::Cpu),
            other => Err(ParseChoiceError {
                what: "backend",
                value: other.to_string(),
                expected: "one of auto, gpu, cpu",
            }),
        }
    }
}

impl Backend {
    /// "auto", "gpu" or "cpu".
    pub fn name(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Gpu => "gpu",
            Backend::Cpu => "cpu",
        }
    }
    /// Every backend, in the order of the command line's help.
    pub const ALL: [Backend; 3] = [Backend::Auto, Backend::Gpu, Backend::Cpu];
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Precision {
    type Err = ParseChoiceError;
    /// `f32` or `f64`.
    fn from_str(s: &str) -> Result<Precision, ParseChoiceError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            other => Err(ParseChoiceError {
                what: "precision",
                value: other.to_string(),
                expected: "f32 or f64",
            }),
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why no GPU context could be made ([`super::gpu::GpuContext::new`]); always compiled, so
/// that a build without the `gpu` feature says so with the same type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GpuError {
    /// wgpu found no adapter on any backend.
    #[error(
        "no GPU adapter found ({reason}); on a machine without a GPU install the software \
         Vulkan driver (Debian/Ubuntu: mesa-vulkan-drivers)"
    )]
    NoAdapter {
        /// wgpu's reason.
        reason: String,
    },
    /// f64 kernels were asked for on an adapter without 64-bit shader arithmetic.
    #[error(
        "--gpu-precision f64: GPU adapter '{adapter}' ({driver}, {api}) lacks the shader \
         feature(s) {missing} (64-bit floats and integers, which wgpu offers on Vulkan only); \
         use --gpu-precision f32"
    )]
    NoF64 {
        /// Adapter name.
        adapter: String,
        /// Driver.
        driver: String,
        /// Graphics API (vulkan, metal, dx12).
        api: String,
        /// The missing wgpu features.
        missing: String,
    },
    /// The adapter would not open a device.
    #[error("GPU adapter '{adapter}': cannot open a device: {reason}")]
    Device {
        /// Adapter name.
        adapter: String,
        /// wgpu's reason.
        reason: String,
    },
    /// flexarm was built without the `gpu` feature.
    #[error("flexarm was built without the `gpu` feature (no GPU backend)")]
    NotBuilt,
    /// `--backend gpu` cannot be honoured (the reason: no device, or a rollout the kernels
    /// do not support).
    #[error("--backend gpu: {0}")]
    Refused(Box<GpuError>),
    /// The kernels do not implement this rollout.
    #[error(transparent)]
    Unsupported(#[from] GpuUnsupported),
    /// A kernel's source could not be produced, or does not compile or validate.
    #[error("{kernel} GPU kernel {stage}: {message}")]
    Kernel {
        /// The kernel's label (`rollout-f32`, `piezo-f64`, …).
        kernel: String,
        /// `does not compile`, `does not validate`, `source` (generation failed).
        stage: &'static str,
        /// naga's diagnostic, with the source line.
        message: String,
    },
    /// The kernel dump folder (`--dump-kernels`) could not be written.
    #[error("kernel dump {file}: {message}")]
    Dump {
        /// The file.
        file: String,
        /// The I/O error.
        message: String,
    },
    /// The device was lost or failed while running.
    #[error("GPU device: {message}")]
    Lost {
        /// wgpu's error.
        message: String,
    },
    /// A buffer could not be mapped back to the host.
    #[error("GPU read back: {message}")]
    ReadBack {
        /// wgpu's error.
        message: String,
    },
    /// A rollout's recorded trajectory exceeds the device's buffer limit.
    #[error(
        "the rollout's trajectory ({rows} rows of {row} floats) exceeds the device's buffer \
         limit ({limit_bytes} bytes); record it every more control instants"
    )]
    TrajectoryTooLarge {
        /// Rows recorded.
        rows: usize,
        /// Floats per row.
        row: usize,
        /// The device's limit, bytes.
        limit_bytes: u64,
    },
    /// The desired-motion tables of one chunk exceed the device's storage buffer limit.
    #[error(
        "the tables of {motions} distinct desired motions exceed the device's storage buffer \
         limit ({limit_bytes} bytes)"
    )]
    TablesTooLarge {
        /// Distinct desired motions in the chunk.
        motions: usize,
        /// The device's limit, bytes.
        limit_bytes: u64,
    },
    /// The driver cut a rollout's step loop short (a software rasterizer's loop limit).
    #[error(
        "the GPU driver cut the rollout's step loop short (a software rasterizer's loop \
         limit); run it on the CPU"
    )]
    LoopCut,
    /// A batch whose device run failed earlier did not run this rollout.
    #[error("not run")]
    NotRun,
}

/// Why the GPU kernels do not implement a rollout ([`super::gpu::gpu_supported`]): the check
/// behind `--backend gpu` (refused) and `--backend auto` (the CPU runs it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GpuUnsupported {
    /// More joints than the kernels' chains take.
    #[error("the GPU kernels take chains of at most {max} joints; '{robot}' has {joints}")]
    TooManyJoints {
        /// The robot.
        robot: String,
        /// Its joints.
        joints: usize,
        /// The kernels' limit.
        max: usize,
    },
    /// Flexible links (the assumed-modes path is CPU-only).
    #[error(
        "'{robot}' has flexible links: the GPU kernels implement rigid links on compliant \
         joints only (the assumed-modes path runs on the CPU)"
    )]
    FlexibleLinks {
        /// The robot.
        robot: String,
    },
    /// A model-based controller without a desired motion for every joint.
    #[error(
        "model-based controllers run on the GPU only with a desired motion for every joint \
         (their feed-forward is tabulated on the CPU)"
    )]
    NoFeedForward,
    /// The swarm controller's tip frame is not the scenario's.
    #[error("the swarm controller's tip frame differs from the scenario's")]
    TipFrame,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_names_are_named() {
        for b in Backend::ALL {
            assert_eq!(b.to_string().parse::<Backend>(), Ok(b));
        }
        for p in [Precision::F32, Precision::F64] {
            assert_eq!(p.to_string().parse::<Precision>(), Ok(p));
        }
        assert_eq!("GPU".parse::<Backend>(), Ok(Backend::Gpu));
        let e = "tpu".parse::<Backend>().unwrap_err();
        assert_eq!(e.value, "tpu");
        let e = e.to_string();
        assert!(e.contains("'tpu'") && e.contains("auto, gpu, cpu"), "{e}");
        assert!(
            "f16"
                .parse::<Precision>()
                .unwrap_err()
                .to_string()
                .contains("'f16'")
        );
    }
}
