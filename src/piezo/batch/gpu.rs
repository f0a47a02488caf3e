//! The piezo batch on a wgpu device: host side of `shaders/70_piezo.wgsl`, the WGSL twin of
//! [`super::rollout`] (f32 on the device; the transition matrices are computed in f64 on the
//! CPU and uploaded, the metric sums are two-float pairs). Reuses the adapter and device of
//! [`crate::batch::gpu::GpuContext`] and its split limits: a batch is cut into chunks that fit
//! the storage-binding and dispatch limits, and each chunk advances by a bounded number of
//! steps per dispatch (llvmpipe's loop limiter; see `src/batch/gpu/mod.rs`). The read-back goes
//! through [`super::finish`], the CPU's own formulas for the metrics.

use super::{
    ConfigTable, MAX_DELAY_SAMPLES, MAX_MODES, Metrics, Rollout, Sums, check, filter_step,
};
use crate::batch::gpu::{GpuContext, read_back_buffer, storage_buffer};

/// Sources of the kernel, in concatenation order after the header.
const SOURCES: [&str; 2] = [
    include_str!("../../../shaders/10_math.wgsl"),
    include_str!("../../../shaders/70_piezo.wgsl"),
];

/// f32 per rollout in the parameter buffer.
const P_STRIDE: usize = 16;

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
        "const M: u32 = {m}u;\nconst NODE_STRIDE: u32 = {}u;\nconst P_STRIDE: u32 = {P_STRIDE}u;\n\
         const S_RING: u32 = {s_ring}u;\nconst S_STRIDE: u32 = {}u;\nconst STEPS: u32 = {steps}u;\n\
         const K_HALF: u32 = {k_half}u;\nconst K_Q3: u32 = {k_q3}u;\n\
         const STEPS_PER_DISPATCH: u32 = {}u;\n",
        MODE_STRIDE * m,
        s_ring + ring,
        steps_per_dispatch(m),
    )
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
fn rollout_block(r: &Rollout, dt: f64) -> [f32; P_STRIDE] {
    let f = filter_step(r, dt);
    let vmax = if r.v_max.is_finite() {
        r.v_max as f32
    } else {
        NO_LIMIT
    };
    let mut p = [0.0f32; P_STRIDE];
    p[0] = r.node as f32;
    p[1] = r.law.code() as f32;
    p[2] = r.gain as f32;
    p[3] = r.delay_samples as f32;
    p[4] = vmax;
    for j in 0..4 {
        p[5 + j] = f.phi[j] as f32;
    }
    p[9] = f.g0[0] as f32;
    p[10] = f.g0[1] as f32;
    p[11] = f.g1[0] as f32;
    p[12] = f.g1[1] as f32;
    p
}

fn compile(ctx: &GpuContext, header: &str) -> Result<wgpu::ComputePipeline, String> {
    let src = std::iter::once(header.to_string())
        .chain(SOURCES.iter().map(|s| s.to_string()))
        .collect::<Vec<_>>()
        .join("\n");
    let module = naga::front::wgsl::parse_str(&src).map_err(|e| {
        format!(
            "piezo GPU kernel does not compile: {}",
            e.emit_to_string(&src)
        )
    })?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| {
        format!(
            "piezo GPU kernel does not validate: {}",
            e.emit_to_string(&src)
        )
    })?;
    let dev = ctx.device();
    let sm = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("flexarm piezo"),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    Ok(
        dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("flexarm piezo"),
            layout: None,
            module: &sm,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        }),
    )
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
) -> Result<Vec<Metrics>, String> {
    if steps == 0 {
        return Err("a piezo batch needs at least one step".into());
    }
    if steps > u32::MAX as usize / 2 {
        return Err(format!("{steps} steps exceed the kernel's counter"));
    }
    for (i, r) in rollouts.iter().enumerate() {
        check(table, r).map_err(|e| format!("rollout {i}: {e}"))?;
    }
    let m = table.spec.modes;
    let dt = table.spec.dt_s;
    let ring = rollouts
        .iter()
        .map(|r| r.delay_samples)
        .max()
        .unwrap_or(1)
        .clamp(1, MAX_DELAY_SAMPLES);
    let head = header(m, ring, steps);
    let pipeline = compile(ctx, &head)?;
    let s_stride = S_FIXED + 6 * m + ring;
    let nodes = node_blocks(table);
    if 4 * nodes.len() as u64 > ctx.device_buffer_bytes() {
        return Err(format!(
            "the modal table ({} bytes) exceeds the device's storage buffer limit ({} bytes)",
            4 * nodes.len(),
            ctx.device_buffer_bytes()
        ));
    }
    let tbuf = storage_buffer(
        ctx,
        "piezo modes",
        bytemuck::cast_slice(&nodes),
        wgpu::BufferUsages::empty(),
    );
    let l = ctx.limits();
    let per_rollout = 4 * s_stride.max(P_STRIDE) as u64;
    let by_buffer = (l.max_buffer_bytes / per_rollout).max(1) as usize;
    let by_dispatch =
        l.max_workgroups as usize * l.max_workgroups.min(65535) as usize * WORKGROUP as usize;
    let chunk = by_buffer.min(by_dispatch).min(l.max_rollouts).max(1);
    let dispatches = steps.div_ceil(steps_per_dispatch(m));
    let per_submit = if l.dispatches_per_submit > 0 {
        l.dispatches_per_submit
    } else {
        64
    };
    let mut out = Vec::with_capacity(rollouts.len());
    for part in rollouts.chunks(chunk) {
        let count = part.len();
        let mut params = Vec::with_capacity(count * P_STRIDE);
        for r in part {
            params.extend_from_slice(&rollout_block(r, dt));
        }
        let state = vec![0.0f32; count * s_stride];
        let status = vec![0u32; STATUS * count];
        let pbuf = storage_buffer(
            ctx,
            "piezo params",
            bytemuck::cast_slice(&params),
            wgpu::BufferUsages::empty(),
        );
        let sbuf = storage_buffer(
            ctx,
            "piezo state",
            bytemuck::cast_slice(&state),
            wgpu::BufferUsages::COPY_SRC,
        );
        let stbuf = storage_buffer(
            ctx,
            "piezo status",
            bytemuck::cast_slice(&status),
            wgpu::BufferUsages::COPY_SRC,
        );
        let dev = ctx.device();
        let ubuf = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("piezo dispatch"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let groups = count.div_ceil(WORKGROUP as usize) as u32;
        let gx = groups.min(l.max_workgroups).max(1);
        let gy = groups.div_ceil(gx);
        let u: [u32; 4] = [count as u32, gx * WORKGROUP, 0, 0];
        ctx.queue().write_buffer(&ubuf, 0, bytemuck::cast_slice(&u));
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("piezo rollouts"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: tbuf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: pbuf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: sbuf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: stbuf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: ubuf.as_entire_binding(),
                },
            ],
        });
        let mut done = 0;
        while done < dispatches {
            let n = per_submit.min(dispatches - done);
            let mut enc = dev.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind, &[]);
                for _ in 0..n {
                    pass.dispatch_workgroups(gx, gy, 1);
                }
            }
            ctx.queue().submit([enc.finish()]);
            dev.poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| format!("GPU device: {e}"))?;
            done += n;
        }
        let st = read_back_buffer::<f32>(ctx, &sbuf, state.len())?;
        let stat = read_back_buffer::<u32>(ctx, &stbuf, status.len())?;
        for (j, r) in part.iter().enumerate() {
            let (phase, taken, sat) =
                (stat[STATUS * j], stat[STATUS * j + 1], stat[STATUS * j + 2]);
            if phase != 1 && phase != 2 {
                return Err(format!(
                    "the GPU driver cut a piezo rollout short (status {phase} after {taken} of \
                     {steps} steps; a software rasterizer's loop limit?): node {}, {} gain {}",
                    r.node,
                    r.law.name(),
                    r.gain
                ));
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
