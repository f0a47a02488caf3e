//! The piezo batch on a wgpu device: host side of `shaders/70_piezo.wgsl`, the WGSL twin of
//! [`super::rollout`] (f32 on the device; the transition matrices are computed in f64 on the
//! CPU and uploaded, the metric sums are two-float pairs). What is piezo-specific lives here:
//! the kernel's header of constants, the typed rollout block ([`PiezoRollout`]), the modal
//! table and the read-back through [`super::finish`] (the CPU's own formulas for the
//! metrics). Compiling, chunking to the adapter's limits, binding, dispatching and reading
//! back are the batch dispatcher's ([`crate::batch::gpu::Kernel`]); each dispatch advances a
//! rollout by a bounded number of steps (llvmpipe's loop limiter; see `src/batch/gpu/mod.rs`).

use super::{
    ConfigTable, MAX_DELAY_SAMPLES, MAX_MODES, Metrics, PiezoBatchError, Rollout, Sums, check_all,
    filter_step,
};
use crate::batch::gpu::{Dispatch, GpuContext, GpuError, Kernel, slot};
use crate::gpu_struct;

/// Sources of the kernel, in concatenation order after the header.
const SOURCES: [&str; 2] = [
    include_str!("../../../shaders/10_math.wgsl"),
    include_str!("../../../shaders/70_piezo.wgsl"),
];

gpu_struct! {
    /// One piezo rollout's parameters on the device (`params[r]`).
    pub struct PiezoRollout {
        /// Patch position: the node of the modal table.
        pub node: u32 => "u32",
        /// Control law (`ControlLaw::code`).
        pub law: u32 => "u32",
        /// Feedback gain (units of the law).
        pub gain: f32 => "f32",
        /// Sensor-to-actuator delay, samples.
        pub delay: u32 => "u32",
        /// Voltage limit, V (3e38: none).
        pub v_max: f32 => "f32",
        /// The PPF filter's transition matrix Φ (row-major).
        pub fphi: [f32; 4] => "array<f32, 4>",
        /// The filter's input matrix Γ0.
        pub fg0: [f32; 2] => "array<f32, 2>",
        /// The filter's input matrix Γ1.
        pub fg1: [f32; 2] => "array<f32, 2>",
        /// Padding to 64 bytes.
        pub pad: [u32; 3] => "array<u32, 3>",
    }
}

/// Floats per mode in the table.
const MODE_STRIDE: usize = 12;

/// f32 of the state block besides the 6 m of the modes (q, q̇, two window sums as pairs) and
/// the ring: xq, xv, volt, yt, y, w0, e0, gy, energy, peak, s1 and s2 as pairs.
const S_FIXED: usize = 14;

/// u32 per rollout in the status buffer.
const STATUS: usize = 4;

/// Workgroup size (`@workgroup_size(64)` in the kernel).
const WORKGROUP: u32 = 64;

/// The device's stand-in for an infinite voltage limit (f32 max is 3.4e38).
const NO_LIMIT: f32 = 3.0e38;

/// Steps per dispatch for `m` modes: the step loop nest makes about 2 + 5 m back-edges per
/// step (five loops over the modes at most), kept under llvmpipe's 65 535 per loop nest with
/// margin.
pub fn steps_per_dispatch(m: usize) -> usize {
    (60_000 / (2 + 5 * m)).max(1)
}

/// The WGSL header of constants for `m` modes, ring capacity `ring`, `steps` steps.
fn header(m: usize, ring: usize, steps: usize) -> String {
    let (k_half, k_q3) = super::windows(steps);
    let s_ring = S_FIXED + 6 * m;
    format!(
        "const M: u32 = {m}u;\nconst NODE_STRIDE: u32 = {}u;\n\
         const S_RING: u32 = {s_ring}u;\nconst S_STRIDE: u32 = {}u;\nconst STEPS: u32 = {steps}u;\n\
         const K_HALF: u32 = {k_half}u;\nconst K_Q3: u32 = {k_q3}u;\n\
         const STEPS_PER_DISPATCH: u32 = {}u;\n",
        MODE_STRIDE * m,
        s_ring + ring,
        steps_per_dispatch(m),
    )
}

/// The complete WGSL source of the piezo kernel for `modes` modes, a delay ring of `ring`
/// samples and `steps` steps: the header of constants and the kernel files (a pure function;
/// the shipped sweep's is checked in, `shaders/generated/`, and compiled from that file).
pub fn kernel_source(modes: usize, ring: usize, steps: usize) -> String {
    source_of(&header(modes, ring, steps))
}

/// The header then the kernel files, joined by newlines.
fn source_of(header: &str) -> String {
    std::iter::once(header)
        .chain(SOURCES)
        .collect::<Vec<_>>()
        .join("\n")
}

/// The table of a configuration: per node, per mode (Φ, Γ0, Γ1, c, t, q0, ω) in f32.
fn node_blocks(table: &ConfigTable) -> Vec<f32> {
    let mut out = Vec::new();
    for n in &table.nodes {
        for i in 0..n.omega.len() {
            let s = &n.step[i];
            out.extend(
                [
                    s.phi[0], s.phi[1], s.phi[2], s.phi[3], s.g0[0], s.g0[1], s.g1[0], s.g1[1],
                    n.c[i], n.t[i], n.q0[i], n.omega[i],
                ]
                .map(|v| v as f32),
            );
        }
    }
    out
}

/// A rollout's parameter block.
fn rollout_block(r: &Rollout, dt: f64) -> PiezoRollout {
    let f = filter_step(r, dt);
    let vmax = if r.v_max.is_finite() {
        r.v_max as f32
    } else {
        NO_LIMIT
    };
    PiezoRollout {
        node: r.node as u32,
        law: r.law.code(),
        gain: r.gain as f32,
        delay: r.delay_samples as u32,
        v_max: vmax,
        fphi: f.phi.map(|v| v as f32),
        fg0: [f.g0[0] as f32, f.g0[1] as f32],
        fg1: [f.g1[0] as f32, f.g1[1] as f32],
        pad: [0; 3],
    }
}

/// The piezo kernel for one header of constants ([`header`]).
struct PiezoKernel {
    header: String,
    s_stride: usize,
}

impl Kernel for PiezoKernel {
    fn label(&self) -> &'static str {
        "piezo"
    }
    fn key(&self) -> &str {
        &self.header
    }
    fn source(&self) -> Result<String, GpuError> {
        let src = source_of(&self.header);
        // Compiled from its checked-in file when it is the shipped sweep's kernel
        // (`shaders/generated/`).
        Ok(crate::batch::gpu::specialize::compiled_text(src))
    }
    fn workgroup(&self) -> u32 {
        WORKGROUP
    }
    fn bytes_per_rollout(&self) -> u64 {
        (4 * self.s_stride).max(std::mem::size_of::<PiezoRollout>()) as u64
    }
}

/// Runs the rollouts on the device (results in the order of `rollouts`); `on_done(n)` after
/// each chunk with the number of rollouts it finished. A rollout the driver cut short
/// (status 3) is an error of the call, never a silent result.
pub fn run_gpu(
    ctx: &GpuContext,
    table: &ConfigTable,
    rollouts: &[Rollout],
    steps: usize,
    on_done: &dyn Fn(usize),
) -> Result<Vec<Metrics>, PiezoBatchError> {
    if steps == 0 {
        return Err(PiezoBatchError::NoSteps);
    }
    if steps > u32::MAX as usize / 2 {
        return Err(PiezoBatchError::TooManySteps { steps });
    }
    check_all(table, rollouts)?;
    let m = table.spec.modes;
    let dt = table.spec.dt_s;
    let ring = rollouts
        .iter()
        .map(|r| r.delay_samples)
        .max()
        .unwrap_or(1)
        .clamp(1, MAX_DELAY_SAMPLES);
    let s_stride = S_FIXED + 6 * m + ring;
    let kernel = PiezoKernel {
        header: header(m, ring, steps),
        s_stride,
    };
    let pipeline = ctx.pipeline_of(&kernel)?;
    let nodes = node_blocks(table);
    if 4 * nodes.len() as u64 > ctx.device_buffer_bytes() {
        return Err(PiezoBatchError::TableTooLarge {
            bytes: 4 * nodes.len() as u64,
            limit_bytes: ctx.device_buffer_bytes(),
        });
    }
    let tbuf = ctx.storage(
        "piezo modes",
        bytemuck::cast_slice(&nodes),
        wgpu::BufferUsages::empty(),
    );
    let chunk = ctx.chunk_len(&kernel);
    let dispatches = steps.div_ceil(steps_per_dispatch(m));
    let mut out = Vec::with_capacity(rollouts.len());
    for part in rollouts.chunks(chunk) {
        let count = part.len();
        let params: Vec<PiezoRollout> = part.iter().map(|r| rollout_block(r, dt)).collect();
        let state = vec![0.0f32; count * s_stride];
        let status = vec![0u32; STATUS * count];
        let pbuf = ctx.storage(
            "piezo params",
            bytemuck::cast_slice(&params),
            wgpu::BufferUsages::empty(),
        );
        let sbuf = ctx.storage(
            "piezo state",
            bytemuck::cast_slice(&state),
            wgpu::BufferUsages::COPY_SRC,
        );
        let stbuf = ctx.storage(
            "piezo status",
            bytemuck::cast_slice(&status),
            wgpu::BufferUsages::COPY_SRC,
        );
        let grid = ctx.grid(&kernel, count);
        let ubuf = ctx.dispatch_uniform(&Dispatch {
            count: count as u32,
            row_x: grid.0 * WORKGROUP,
            ..Dispatch::default()
        });
        let bind = ctx.bind(
            &pipeline,
            &[
                (slot::PARAMS, &pbuf),
                (slot::TABLE, &tbuf),
                (slot::STATE, &sbuf),
                (slot::STATUS, &stbuf),
                (slot::DISPATCH, &ubuf),
            ],
        );
        ctx.dispatch(&pipeline, &bind, grid, dispatches)?;
        let st = ctx.read_back::<f32>(&sbuf, state.len())?;
        let stat = ctx.read_back::<u32>(&stbuf, status.len())?;
        for (j, r) in part.iter().enumerate() {
            let (phase, taken, sat) =
                (stat[STATUS * j], stat[STATUS * j + 1], stat[STATUS * j + 2]);
            if phase != 1 && phase != 2 {
                return Err(PiezoBatchError::LoopCut {
                    phase,
                    taken,
                    steps,
                    node: r.node,
                    law: r.law.name(),
                    gain: r.gain,
                });
            }
            let o = j * s_stride + 2 * m;
            let pair = |i: usize| st[o + i] as f64 + st[o + i + 1] as f64;
            let (mut ea, mut eb) = ([0.0; MAX_MODES], [0.0; MAX_MODES]);
            for i in 0..m {
                ea[i] = pair(14 + 2 * i);
                eb[i] = pair(14 + 2 * m + 2 * i);
            }
            let sums = Sums {
                s1: pair(10),
                s2: pair(12),
                ea,
                eb,
                modes: m,
                energy: st[o + 8] as f64,
                e0: st[o + 6] as f64,
                peak: st[o + 9] as f64,
                sat_count: sat as usize,
                taken: taken as usize,
                diverged: phase == 2,
            };
            out.push(super::finish(&sums, steps, dt));
        }
        on_done(count);
    }
    Ok(out)
}
