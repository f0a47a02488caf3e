//! The GPU backend of the batch engine: wgpu compute kernels (WGSL, `shaders/`), one
//! invocation per rollout, f32 by default or f64 ([`Precision`]: checked-in f64 twins of the f32
//! sources, `shaders/f64/`, on adapters with 64-bit shader support).
//!
//! * [`GpuContext`]: adapter and device selection ([`GpuContext::new`]) and its description
//!   ([`AdapterInfo`]: name, driver, backend) for the console and `summary.json`.
//! * [`pack`]: what a rollout becomes on the device — the kernel's constants (sizes and
//!   structural choices, so one compiled pipeline serves a group of rollouts), a parameter
//!   block and a state block per rollout, and a table of the control instants per group
//!   (desired samples, feed-forward rows and open-loop torques computed once on the CPU).
//! * [`specialize`]: the complete kernel of a shape ([`specialize::kernel_source`], a pure
//!   function of the shape's typed key and the precision); the shipped scenarios' kernels are
//!   checked in under `shaders/generated/` and compiled from those files, any other shape's
//!   kernel is written by the same function (and [`GpuContext::set_dump_dir`] writes it out).
//! * [`run_batch`]: groups the rollouts, splits each group into chunks that fit the device's
//!   buffer and dispatch limits, dispatches each chunk in slices of control periods with the
//!   state kept in storage buffers, and reads back the same [`RolloutRecord`] the CPU batch
//!   runner produces (so sweeps, tuning and aggregation are shared).
//!
//! The kernels mirror the CPU code function by function (see the comments in `shaders/`);
//! what they do not implement is refused by [`gpu_supported`] with the reason. Precision: the
//! state is kept in two-float pairs and the spring deflections, bristle increments and error
//! integrals are formed without cancellation, so f32 arithmetic stays within the tolerances of
//! `tests/gpu.rs` (README, "GPU backend"); the f64 kernels match the CPU to rounding except
//! where the closed loop itself is hypersensitive.

mod chain3d;
mod dispatch;
mod header;
pub mod layout;
pub mod pack;
pub mod specialize;
mod traj;
mod unroll;

pub use dispatch::{Kernel, slot};
pub use layout::{Dispatch, GpuStruct};
pub use pack::{MAX_JOINTS, gpu_supported};

use super::job::RolloutError;
use super::rollout::RolloutRecord;
use crate::control::Controller;
use crate::scenario::Scenario;
use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;

pub use super::backend::{AdapterInfo, Backend, GpuError, Precision};

/// The graphics APIs a context may open: every primary backend this build has (Vulkan on
/// Linux and Windows, Metal on Apple, DX12 on Windows), or those named in wgpu's own
/// `WGPU_BACKEND` variable (e.g. `vulkan`, `dx12`, `metal`). The f32 kernels run on all of
/// them; the f64 kernels need `SHADER_F64` and `SHADER_INT64`, which wgpu offers on Vulkan
/// only (an adapter of another API refuses `--gpu-precision f64` with that reason).
pub fn backends() -> wgpu::Backends {
    wgpu::Backends::PRIMARY.with_env()
}

/// A wgpu instance over [`backends`], created without the noise of Mesa's Vulkan
/// device-selection layer.
///
/// wgpu enables `VK_KHR_wayland_surface` whenever the driver offers it; the implicit layer
/// `VK_LAYER_MESA_device_select` (installed with `mesa-vulkan-drivers`) then asks the Wayland
/// compositor which GPU it renders on, and libwayland prints "error: XDG_RUNTIME_DIR is
/// invalid or not set in the environment." on each physical-device enumeration when there is
/// no session. Without `XDG_RUNTIME_DIR` there is no compositor to ask, so the layer can only
/// reorder the devices, which wgpu's own adapter choice does not use: the layer's documented
/// switch `NODEVICE_SELECT=1` is set for the instance creation only (the loader reads it when
/// the instance is created), unless the user set it or asked the layer for a device
/// (`MESA_VK_DEVICE_SELECT`, `DRI_PRIME`).
fn instance() -> wgpu::Instance {
    let desc = wgpu::InstanceDescriptor {
        backends: backends(),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    };
    let no_session =
        std::env::var_os("XDG_RUNTIME_DIR").is_none_or(|d| !std::path::Path::new(&d).is_dir());
    let user_choice = ["NODEVICE_SELECT", "MESA_VK_DEVICE_SELECT", "DRI_PRIME"]
        .iter()
        .any(|v| std::env::var_os(v).is_some());
    if !(cfg!(target_os = "linux") && no_session && !user_choice) {
        return wgpu::Instance::new(desc);
    }
    let _guard = ENV_LOCK.lock();
    // SAFETY: set and removed under ENV_LOCK around the one call that reads it; no other code
    // of this crate reads or writes the process environment while a context is created.
    unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    let instance = wgpu::Instance::new(desc);
    unsafe { std::env::remove_var("NODEVICE_SELECT") };
    instance
}

/// Serializes [`instance`]'s environment edit between threads creating contexts.
static ENV_LOCK: Mutex<()> = Mutex::new(());

/// Device limits that decide how a batch is split (the device's own, or forced smaller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitLimits {
    /// Largest storage buffer binding, bytes.
    pub max_buffer_bytes: u64,
    /// Largest number of workgroups per dispatch dimension.
    pub max_workgroups: u32,
    /// Rollouts per chunk at most (besides the buffer limit).
    pub max_rollouts: usize,
    /// Dispatches per queue submission at most (0: automatic). Each dispatch advances every
    /// rollout by at most [`pack::MAX_STEPS_PER_DISPATCH`] integration steps
    /// ([`pack::periods_per_dispatch`]), so one dispatch stays far below display-driver
    /// watchdogs.
    pub dispatches_per_submit: usize,
}

/// A wgpu device and queue with the compiled kernels.
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: AdapterInfo,
    limits: SplitLimits,
    /// The device's own storage-binding limit, bytes (the tables always use it).
    device_buffer_bytes: u64,
    pipelines: Mutex<HashMap<String, wgpu::ComputePipeline>>,
    /// Planar chains through the general path too ([`Self::set_general_path`]).
    general_path: bool,
    /// Precision of the batch kernels.
    precision: Precision,
    /// Periods per dispatch forced by [`Self::set_periods_per_dispatch`].
    periods_override: Option<usize>,
    /// Back-edges each dispatch burns after its first period ([`Self::set_limiter_burn`]).
    burn: u32,
    /// Dispatch counts of the runs so far ([`Self::dispatch_stats`]).
    stats: Mutex<DispatchStats>,
    /// Print the time of each stage of a batch on stderr ([`Self::set_timing`]).
    timing: bool,
    /// Folder the source of each compiled kernel goes to ([`Self::set_dump_dir`]).
    dump_dir: Option<std::path::PathBuf>,
}

/// What the dispatch loop did over a context's runs so far ([`GpuContext::set_timing`]
/// prints it per chunk): dispatches issued and the control periods run in them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DispatchStats {
    /// Dispatches issued.
    pub dispatches: usize,
    /// Rounds of dispatches followed by a status read-back.
    pub rounds: usize,
    /// Control periods committed, summed over the rollouts.
    pub periods: usize,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("info", &self.info)
            .finish()
    }
}

impl GpuContext {
    /// Opens the highest-performance adapter wgpu finds (any vendor; the software Vulkan
    /// device llvmpipe on a machine without a GPU), or says why there is none.
    pub fn new() -> Result<GpuContext, GpuError> {
        Self::with_precision(Precision::F32)
    }

    /// [`Self::new`] with the batch kernels in `precision`; f64 requests the adapter's
    /// `SHADER_F64` feature and is an error naming the adapter when it lacks it.
    pub fn with_precision(precision: Precision) -> Result<GpuContext, GpuError> {
        let instance = instance();
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter {
            reason: e.to_string(),
        })?;
        let ai = adapter.get_info();
        let info = AdapterInfo {
            name: ai.name.clone(),
            driver: format!("{} {}", ai.driver, ai.driver_info)
                .trim()
                .to_string(),
            api: format!("{:?}", ai.backend).to_lowercase(),
            device_type: format!("{:?}", ai.device_type),
            precision: precision.name().into(),
        };
        let al = adapter.limits();
        let required_features = match precision {
            Precision::F32 => wgpu::Features::empty(),
            Precision::F64 => {
                // f64 arithmetic, and 64-bit integers for the bit test of non_finite.
                let need = wgpu::Features::SHADER_F64 | wgpu::Features::SHADER_INT64;
                let missing = need - adapter.features();
                if !missing.is_empty() {
                    return Err(GpuError::NoF64 {
                        adapter: info.name.clone(),
                        driver: info.driver.clone(),
                        api: info.api.clone(),
                        missing: format!("{missing:?}"),
                    });
                }
                need
            }
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("flexarm batch"),
            required_features,
            required_limits: al.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: info.name.clone(),
            reason: e.to_string(),
        })?;
        let limits = SplitLimits {
            max_buffer_bytes: (al.max_storage_buffer_binding_size as u64).min(al.max_buffer_size),
            max_workgroups: al.max_compute_workgroups_per_dimension,
            max_rollouts: usize::MAX,
            dispatches_per_submit: 0,
        };
        Ok(GpuContext {
            device,
            queue,
            info,
            device_buffer_bytes: limits.max_buffer_bytes,
            limits,
            pipelines: Mutex::new(HashMap::new()),
            general_path: false,
            precision,
            periods_override: None,
            burn: 0,
            stats: Mutex::new(DispatchStats::default()),
            timing: false,
            dump_dir: None,
        })
    }

    /// The device's own storage-binding limit, bytes (whatever [`Self::set_limits`] forced).
    pub fn device_buffer_bytes(&self) -> u64 {
        self.device_buffer_bytes
    }

    /// Precision of the batch kernels.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The adapter.
    pub fn info(&self) -> &AdapterInfo {
        &self.info
    }

    /// The device's split limits.
    pub fn limits(&self) -> SplitLimits {
        self.limits
    }

    /// The same context with smaller split limits (tests of the splitting).
    pub fn set_limits(&mut self, l: SplitLimits) {
        self.limits = SplitLimits {
            max_buffer_bytes: l.max_buffer_bytes.min(self.limits.max_buffer_bytes),
            max_workgroups: l.max_workgroups.min(self.limits.max_workgroups),
            ..l
        };
    }

    /// Runs planar chains through the general (3-D tree) path of the kernels as well: the
    /// device cross-check of the two paths (`tests/gpu.rs`); off by default.
    pub fn set_general_path(&mut self, on: bool) {
        self.general_path = on;
    }

    /// Runs at most `periods` control periods per dispatch instead of
    /// [`pack::periods_per_dispatch`] (None: that); tests compare 1 with many.
    pub fn set_periods_per_dispatch(&mut self, periods: Option<usize>) {
        self.periods_override = periods.map(|p| p.max(1));
    }

    /// Spends `back_edges` of llvmpipe's loop limiter after the first period of every dispatch
    /// (0: none), so that later periods run out of it and are redone: the test of the
    /// kernel's roll-back (`shaders/60_main.wgsl`). No effect on the results, only on speed.
    pub fn set_limiter_burn(&mut self, back_edges: u32) {
        self.burn = back_edges;
    }

    /// Prints the wall time of each stage of a batch (packing, tables, kernel, records) and
    /// the dispatch counts of each chunk on stderr (kernel development; no effect on results).
    pub fn set_timing(&mut self, on: bool) {
        self.timing = on;
    }

    /// Writes the complete WGSL source of every kernel this context compiles to `dir`
    /// (`<label>-<hash>.wgsl`), so that the kernel that runs can be read and diffed; None: off.
    pub fn set_dump_dir(&mut self, dir: Option<std::path::PathBuf>) {
        self.dump_dir = dir;
    }

    /// Dispatches, rounds and committed periods of this context's runs so far.
    pub fn dispatch_stats(&self) -> DispatchStats {
        self.stats.lock().map(|s| *s).unwrap_or_default()
    }

    fn pipeline(&self, shape: &pack::Shape) -> Result<wgpu::ComputePipeline, GpuError> {
        self.pipeline_of(&ArmKernel {
            shape,
            precision: self.precision,
        })
    }
}

/// The arm's rollout kernel for one [`pack::Shape`] (its header of constants) and precision.
struct ArmKernel<'a> {
    shape: &'a pack::Shape,
    precision: Precision,
}

impl Kernel for ArmKernel<'_> {
    fn label(&self) -> &'static str {
        match self.precision {
            Precision::F32 => "rollout-f32",
            Precision::F64 => "rollout-f64",
        }
    }
    fn key(&self) -> &str {
        &self.shape.header
    }
    /// [`specialize::kernel_source`] of the shape, compiled from its checked-in file when it
    /// is one (`shaders/generated/`, [`specialize::checked_in`]).
    fn source(&self) -> Result<String, GpuError> {
        Ok(specialize::compiled_text(specialize::kernel_source(
            self.shape.key(),
            self.precision,
        )?))
    }
    fn capabilities(&self) -> naga::valid::Capabilities {
        match self.precision {
            Precision::F32 => naga::valid::Capabilities::empty(),
            Precision::F64 => {
                naga::valid::Capabilities::FLOAT64 | naga::valid::Capabilities::SHADER_INT64
            }
        }
    }
    /// Every loop of the kernels has a bounded trip count (constants of the header: joints,
    /// coordinates, stages, STEPS; at most 48 Newton passes and 50 Gauss–Seidel sweeps; the
    /// uniform's period count and probe trips).
    fn loops_bounded(&self) -> bool {
        true
    }
    fn workgroup(&self) -> u32 {
        pack::WORKGROUP
    }
    fn bytes_per_rollout(&self) -> u64 {
        let shape = self.shape;
        self.precision.bytes() as u64
            * shape
                .p_stride
                .max(2 * shape.s_stride)
                .max(STATUS)
                .max(shape.traj_rows * shape.traj_row) as u64
    }
}

/// One rollout of a GPU batch: the scenario and its built controller.
#[derive(Debug, Clone, Copy)]
pub struct GpuJob<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// Its controller ([`crate::scenario::build::build_controller_with`]).
    pub controller: &'a Controller,
}

/// Runs the rollouts on the device; the records come back in the order of `jobs`. A job the
/// kernels do not support ([`gpu_supported`]) gets `Err(`[`GpuError::Unsupported`]`)`; a
/// device failure is an `Err` of the whole call.
pub fn run_batch(
    ctx: &GpuContext,
    jobs: &[GpuJob],
) -> Result<Vec<Result<RolloutRecord, GpuError>>, GpuError> {
    run_batch_with(ctx, jobs, None)
}

/// [`run_batch`] keeping each rollout's decimated trajectory every `trajectory_every` control
/// instants ([`RolloutRecord::trajectory`], as the CPU runner's `Recording::Every`). A
/// rollout whose trajectory alone exceeds the device's buffer limit gets `Err`.
pub fn run_batch_with(
    ctx: &GpuContext,
    jobs: &[GpuJob],
    trajectory_every: Option<usize>,
) -> Result<Vec<Result<RolloutRecord, GpuError>>, GpuError> {
    let t_start = std::time::Instant::now();
    let timing = ctx.timing;
    let mut out: Vec<Option<Result<RolloutRecord, GpuError>>> = Vec::with_capacity(jobs.len());
    for block in jobs.chunks(PACK_BLOCK) {
        out.extend(run_block(ctx, block, trajectory_every, t_start, timing)?);
    }
    Ok(out
        .into_iter()
        .map(|r| r.unwrap_or(Err(GpuError::NotRun)))
        .collect())
}

/// Rollouts packed and run at a time by [`run_batch_with`]: bounds the host memory of the
/// packed blocks (a few kB per rollout) for batches of millions; each block is grouped by
/// shape and split to the device limits on its own (the records do not depend on it).
const PACK_BLOCK: usize = 1 << 16;

/// One block of [`run_batch_with`]: the records of `jobs`, in their order.
fn run_block(
    ctx: &GpuContext,
    jobs: &[GpuJob],
    trajectory_every: Option<usize>,
    t_start: std::time::Instant,
    timing: bool,
) -> Result<Vec<Option<Result<RolloutRecord, GpuError>>>, GpuError> {
    let mut out: Vec<Option<Result<RolloutRecord, GpuError>>> = vec![None; jobs.len()];
    // Packing is host work of about 10 µs per rollout, as much as a short rollout's share of
    // the kernel on a software device: it runs on all CPU threads (each job on its own; the
    // order of `jobs` is kept).
    let pack_one = |j: &GpuJob| -> Result<pack::Packed, GpuError> {
        gpu_supported(j.scenario, j.controller)?;
        let p = pack::pack_with(j.scenario, j.controller, ctx.general_path, trajectory_every);
        let traj_bytes =
            ctx.precision.bytes() as u64 * (p.shape.traj_rows * p.shape.traj_row) as u64;
        if traj_bytes > ctx.limits.max_buffer_bytes {
            return Err(GpuError::TrajectoryTooLarge {
                rows: p.shape.traj_rows,
                row: p.shape.traj_row,
                limit_bytes: ctx.limits.max_buffer_bytes,
            });
        }
        Ok(p)
    };
    let packed: Vec<Result<pack::Packed, GpuError>> = {
        use rayon::prelude::*;
        jobs.par_iter().map(pack_one).collect()
    };
    // Group by kernel shape; within a group, equal tables are uploaded once.
    let mut groups: BTreeMap<std::sync::Arc<str>, Vec<(usize, pack::Packed)>> = BTreeMap::new();
    for (i, p) in packed.into_iter().enumerate() {
        match p {
            Ok(p) => groups
                .entry(p.shape.header.clone())
                .or_default()
                .push((i, p)),
            Err(e) => out[i] = Some(Err(e)),
        }
    }
    if timing {
        eprintln!("gpu timing: pack {:.3} s", t_start.elapsed().as_secs_f64());
    }
    for members in groups.values() {
        let shape = &members[0].1.shape;
        let pipeline = ctx.pipeline(shape)?;
        // Every rollout of a chunk may have its own desired motion: cut the chunk so that its
        // tables (row_stride × (periods + 1) floats each) fit one storage buffer.
        let table_bytes = (ctx.precision.bytes() * shape.row_stride * (shape.periods + 1)) as u64;
        let by_table = (ctx.device_buffer_bytes / table_bytes.max(1)).max(1) as usize;
        let kernel = ArmKernel {
            shape,
            precision: ctx.precision,
        };
        let chunk = ctx.chunk_len(&kernel).min(by_table).max(1);
        for part in members.chunks(chunk) {
            // The distinct tables of this chunk, concatenated.
            let mut table: Vec<f64> = Vec::new();
            let mut base_of: HashMap<&str, u32> = HashMap::new();
            let mut bases = Vec::with_capacity(part.len());
            for (i, p) in part {
                let b = match base_of.get(p.table_key.as_str()) {
                    Some(b) => *b,
                    None => {
                        let b = table.len() as u32;
                        let j = jobs[*i];
                        table.extend(pack::table(shape, j.scenario, j.controller));
                        base_of.insert(&p.table_key, b);
                        b
                    }
                };
                bases.push(b);
            }
            if (ctx.precision.bytes() * table.len()) as u64 > ctx.device_buffer_bytes {
                return Err(GpuError::TablesTooLarge {
                    motions: base_of.len(),
                    limit_bytes: ctx.device_buffer_bytes,
                });
            }
            let table_buf = ctx.storage(
                "table",
                &to_device(ctx.precision, &table),
                wgpu::BufferUsages::empty(),
            );
            if timing {
                eprintln!(
                    "gpu timing: tables {:.3} s",
                    t_start.elapsed().as_secs_f64()
                );
            }
            let recs = run_chunk(ctx, &pipeline, shape, &table_buf, part, &bases)?;
            if timing {
                eprintln!(
                    "gpu timing: kernel {:.3} s",
                    t_start.elapsed().as_secs_f64()
                );
            }
            for ((i, _), r) in part.iter().zip(recs) {
                out[*i] = Some(r.map(|f| f(jobs[*i].scenario)));
            }
            if timing {
                eprintln!(
                    "gpu timing: records {:.3} s",
                    t_start.elapsed().as_secs_f64()
                );
            }
        }
    }
    Ok(out)
}

/// u32 per rollout in the status buffer (`shaders/60_main.wgsl`).
const STATUS: usize = 8;

/// Trip count of the kernel's loop-limiter probe (`PROBE_TRIPS` in `shaders/60_main.wgsl`).
const PROBE_TRIPS: u32 = 2;

type Finisher = Box<dyn Fn(&Scenario) -> RolloutRecord>;

fn run_chunk(
    ctx: &GpuContext,
    pipeline: &wgpu::ComputePipeline,
    shape: &pack::Shape,
    table: &wgpu::Buffer,
    part: &[(usize, pack::Packed)],
    table_bases: &[u32],
) -> Result<Vec<Result<Finisher, GpuError>>, GpuError> {
    let count = part.len();
    let mut params = Vec::with_capacity(count * shape.p_stride);
    // Two state slots per rollout (the kernel commits each period to the other one).
    let mut state = Vec::with_capacity(2 * count * shape.s_stride);
    for (_, p) in part {
        params.extend_from_slice(&p.params);
        state.extend_from_slice(&p.state);
        state.extend_from_slice(&p.state);
    }
    let mut status = vec![0u32; STATUS * count];
    for (r, b) in table_bases.iter().enumerate() {
        status[STATUS * r + 4] = *b;
    }
    // The trajectory rows (one float when none is recorded: the binding always exists).
    let traj_len = (count * shape.traj_rows * shape.traj_row).max(1);
    let tbuf = ctx.storage(
        "trajectory",
        &to_device(ctx.precision, &vec![0.0; traj_len]),
        wgpu::BufferUsages::COPY_SRC,
    );
    let pbuf = ctx.storage(
        "params",
        &to_device(ctx.precision, &params),
        wgpu::BufferUsages::empty(),
    );
    let sbuf = ctx.storage(
        "state",
        &to_device(ctx.precision, &state),
        wgpu::BufferUsages::COPY_SRC,
    );
    let stbuf = ctx.storage(
        "status",
        bytemuck::cast_slice(&status),
        wgpu::BufferUsages::COPY_SRC,
    );
    let kernel = ArmKernel {
        shape,
        precision: ctx.precision,
    };
    let grid = ctx.grid(&kernel, count);
    let per = ctx.periods_override.unwrap_or(shape.unroll).max(1);
    let ubuf = ctx.dispatch_uniform(&Dispatch {
        count: count as u32,
        periods: per as u32,
        probe: PROBE_TRIPS,
        row_x: grid.0 * pack::WORKGROUP,
        burn: ctx.burn,
        ..Dispatch::default()
    });
    let bind = ctx.bind(
        pipeline,
        &[
            (slot::PARAMS, &pbuf),
            (slot::TABLE, table),
            (slot::STATE, &sbuf),
            (slot::STATUS, &stbuf),
            (slot::DISPATCH, &ubuf),
            (slot::OUTPUT, &tbuf),
        ],
    );
    // Rounds of dispatches, each followed by a look at the status: a dispatch commits up to
    // `per` periods of every running rollout, fewer where a software device's loop limiter
    // ran out (the kernel then redoes the period in the next dispatch), and at least one or
    // the rollout stops (phase 3). The next round is sized by the slowest rollout's progress.
    let left = |status: &[u32]| -> (usize, usize) {
        let mut most = 0;
        let mut running = 0;
        for r in 0..count {
            if status[STATUS * r] == 0 {
                running += 1;
                most = most.max(shape.periods + 1 - status[STATUS * r + 3] as usize);
            }
        }
        (most, running)
    };
    let mut remaining = shape.periods + 1;
    let mut rate = per;
    let mut stats = DispatchStats::default();
    let status = loop {
        let dispatches = remaining.div_ceil(rate).max(1);
        ctx.dispatch(pipeline, &bind, grid, dispatches)?;
        stats.dispatches += dispatches;
        stats.rounds += 1;
        let st = ctx.read_back::<u32>(&stbuf, STATUS * count)?;
        let (most, running) = left(&st);
        if running == 0 {
            break st;
        }
        // Periods per dispatch of the slowest rollout in this round (at least one).
        rate = ((remaining - most) / dispatches).max(1);
        remaining = most;
    };
    stats.periods = (0..count).map(|r| status[STATUS * r + 3] as usize).sum();
    if ctx.timing {
        eprintln!(
            "gpu timing: {count} rollouts, {} periods of {} steps, up to {per} per dispatch \
             (static loop-limiter bound: {} back-edges per period): {} dispatches in {} rounds",
            shape.periods + 1,
            shape.steps,
            pack::backedge_bound_per_period(shape),
            stats.dispatches,
            stats.rounds
        );
    }
    if let Ok(mut s) = ctx.stats.lock() {
        s.dispatches += stats.dispatches;
        s.rounds += stats.rounds;
        s.periods += stats.periods;
    }
    let st = read_floats(ctx, &sbuf, state.len())?;
    let traj_data = if shape.traj_rows > 0 {
        read_floats(ctx, &tbuf, traj_len)?
    } else {
        vec![]
    };
    let mut out: Vec<Result<Finisher, GpuError>> = Vec::with_capacity(count);
    for r in 0..count {
        // The committed slot (status[STATUS r + 6]).
        let slot = 2 * r + status[STATUS * r + 6] as usize;
        let block = st[slot * shape.s_stride..(slot + 1) * shape.s_stride].to_vec();
        let stat = [
            status[STATUS * r],
            status[STATUS * r + 1],
            status[STATUS * r + 2],
        ];
        if stat[0] == 3 || stat[0] == 0 {
            out.push(Err(GpuError::LoopCut));
            continue;
        }
        let shape = shape.clone();
        let per = shape.traj_rows * shape.traj_row;
        let rows = (status[STATUS * r + 5] as usize).min(shape.traj_rows);
        let tr = (per > 0).then(|| traj_data[r * per..(r + 1) * per].to_vec());
        out.push(Ok(Box::new(move |sc: &Scenario| {
            let mut rec = record(&shape, sc, &block, stat);
            if let Some(d) = &tr {
                rec.trajectory = Some(Box::new(traj::series(sc, d, rows, shape.steps)));
            }
            rec
        })));
    }
    Ok(out)
}

/// The bytes of `v` as the kernels' floats: rounded to f32, or f64 as they are (the one place
/// where host values, kept in f64, become device floats).
fn to_device(p: Precision, v: &[f64]) -> Vec<u8> {
    match p {
        Precision::F32 => {
            let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            bytemuck::cast_slice(&v).to_vec()
        }
        Precision::F64 => bytemuck::cast_slice(v).to_vec(),
    }
}

/// `len` device floats of `buf`, as f64.
fn read_floats(ctx: &GpuContext, buf: &wgpu::Buffer, len: usize) -> Result<Vec<f64>, GpuError> {
    Ok(match ctx.precision {
        Precision::F32 => ctx
            .read_back::<f32>(buf, len)?
            .into_iter()
            .map(f64::from)
            .collect(),
        Precision::F64 => ctx.read_back::<f64>(buf, len)?,
    })
}

/// `status` code of a run stopped by the URDF-limit divergence check (`shaders/60_main.wgsl`).
const LIMIT_STOP: usize = 0x8000_0000;

/// The rollout's record from its read-back state, as [`super::rollout::record_of`] flattens
/// the CPU run's summary (metric names, stability, divergence time and joint, steps).
fn record(shape: &pack::Shape, sc: &Scenario, st: &[f64], status: [u32; 3]) -> RolloutRecord {
    let n = shape.n_joints();
    let dt = sc.spec.simulation.dt;
    let steps = status[2] as usize;
    let stable = status[0] == 1;
    let (mut unstable_t_s, mut unstable_joint) = (None, None);
    if !stable {
        // The runner's clock: t advanced by Δt per step taken.
        let mut t = 0.0;
        for _ in 0..steps {
            t += dt;
        }
        let code = status[1] as usize;
        let m = &sc.plant_model;
        if code & LIMIT_STOP != 0 {
            // LimitMonitor's stop at a control instant, before the period's steps.
            unstable_t_s = Some(t);
            unstable_joint = Some(sc.model.joints[code & !LIMIT_STOP].name.clone());
        } else if code == 0 {
            unstable_t_s = Some(t);
            unstable_joint = Some(String::new());
        } else {
            let coord = code - 1;
            unstable_t_s = Some(t - dt);
            let joint = if coord < n {
                coord
            } else {
                m.joint_of_motor(coord - n)
            };
            unstable_joint = Some(m.joints[joint].name.clone());
        }
    }
    let mut metrics = BTreeMap::new();
    let window = pack::metrics_window(sc);
    let get = |name: &str, i: usize| st[shape.state_offset(name) + i];
    if stable {
        for (j, joint) in sc.model.joints.iter().enumerate() {
            let Some(r) = &sc.desired[j] else { continue };
            let tf = r.final_time();
            let span = r.sample(tf).pos - r.sample(0.0).pos;
            let norm = |e: f64| (span.abs() > 1e-12).then(|| e / span * 100.0);
            let sq = get("SO_SQ", 2 * j) + get("SO_SQ", 2 * j + 1);
            let max = get("SO_MAXE", j);
            let last = get("SO_LASTE", j);
            let name = &joint.name;
            metrics.insert(format!("joints.{name}.rmse_rad"), (sq / window).sqrt());
            metrics.insert(format!("joints.{name}.max_abs_err_rad"), max);
            if let Some(v) = norm(max) {
                metrics.insert(format!("joints.{name}.max_norm_err_pct"), v.abs());
            }
            if let Some(v) = norm(last) {
                metrics.insert(format!("joints.{name}.sse_pct"), v);
            }
            metrics.insert(format!("joints.{name}.final_err_rad"), last);
        }
        if sc.desired.iter().all(|d| d.is_some()) {
            let sq = get("SO_TIP", 0) + get("SO_TIP", 1);
            metrics.insert("tip.max_err_m".into(), get("SO_TIP", 2));
            metrics.insert("tip.rmse_m".into(), (sq / window).sqrt());
            metrics.insert("tip.final_err_m".into(), get("SO_TIP", 3));
        }
    }
    RolloutRecord {
        metrics,
        stable,
        unstable_t_s,
        unstable_joint,
        steps,
        trajectory: None,
    }
}

/// Rollouts per device batch of [`run_jobs_gpu`] (bounds the host memory of the packed
/// blocks and lets a cancellation stop between batches).
const JOBS_PER_BATCH: usize = 1 << 16;

pub use super::job::GpuJobOptions;

/// The batch engine's `run_jobs` on the GPU: the scenarios and controllers are built on the CPU
/// threads, the rollouts run on `ctx` in batches, and `on_done` is called in the order of
/// `jobs`. A job the kernels do not support runs on the CPU ([`super::job::run_one`]), as
/// does every job when the device fails (after a message on stderr).
pub fn run_jobs_gpu(
    ctx: &GpuContext,
    base: &super::params::BaseScenario,
    jobs: &[(usize, Vec<(super::params::ParamPath, f64)>)],
    opts: &GpuJobOptions,
    mut on_done: impl FnMut(usize, Result<RolloutRecord, RolloutError>),
) -> usize {
    use rayon::prelude::*;
    let bar = super::job::progress_bar(opts.progress, jobs.len() as u64, &opts.label);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(
            opts.threads
                .unwrap_or_else(rayon::current_num_threads)
                .max(1),
        )
        .build()
        .ok();
    let mut delivered = 0;
    let mut device_failed = false;
    for block in jobs.chunks(JOBS_PER_BATCH) {
        if opts
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(std::sync::atomic::Ordering::SeqCst))
        {
            break;
        }
        let build = |(_, values): &(usize, Vec<(super::params::ParamPath, f64)>)| {
            let sc = base.scenario_with(values)?;
            let c = crate::scenario::build::build_controller_with(&sc, Some(&base.ff_cache))
                .map_err(|e| RolloutError::Run(e.into()))?;
            Ok::<_, RolloutError>((sc, c))
        };
        let mut built: Vec<Result<(Scenario, Controller), RolloutError>> = match &pool {
            Some(p) => p.install(|| block.par_iter().map(build).collect()),
            None => block.iter().map(build).collect(),
        };
        let ok: Vec<(usize, GpuJob)> = built
            .iter()
            .enumerate()
            .filter_map(|(i, b)| b.as_ref().ok().map(|(s, c)| (i, (s, c))))
            .filter(|(_, (s, c))| gpu_supported(s, c).is_ok())
            .map(|(i, (s, c))| {
                (
                    i,
                    GpuJob {
                        scenario: s,
                        controller: c,
                    },
                )
            })
            .collect();
        let mut results: Vec<Option<Result<RolloutRecord, GpuError>>> = vec![None; block.len()];
        if !device_failed {
            let gjobs: Vec<GpuJob> = ok.iter().map(|(_, j)| *j).collect();
            match run_batch_with(ctx, &gjobs, opts.trajectory_every) {
                Ok(recs) => {
                    for ((i, _), r) in ok.iter().zip(recs) {
                        results[*i] = Some(r);
                    }
                }
                Err(e) => {
                    eprintln!("GPU backend failed ({e}); running the rollouts on the CPU");
                    device_failed = true;
                }
            }
        }
        for (i, job) in block.iter().enumerate() {
            let built_i =
                std::mem::replace(&mut built[i], Err(RolloutError::Gpu(GpuError::NotRun)));
            let r = match (results[i].take(), built_i) {
                (_, Err(e)) => Err(e),
                (Some(Ok(r)), _) => Ok(r),
                _ => super::job::run_one(base, &job.1, opts.trajectory_every),
            };
            on_done(job.0, r);
            delivered += 1;
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    delivered
}

/// Integration steps of one rollout of `sc` (duration / Δt): with the rollout count, the
/// batch size [`select`] weighs against a software device's compile time.
pub fn rollout_steps(sc: &Scenario) -> f64 {
    (sc.spec.simulation.duration / sc.plant.dt()).round()
}

/// Integration steps (rollouts × steps per rollout) from which `auto` takes a software
/// device (llvmpipe): where its measured speed-up over the CPU batch runner repays its
/// kernel compile time. From `flexarm bench` on the 2-core machine (README "GPU backend"),
/// with the planar kernels' constant-trip loops written out (`unroll.rs`), old and new
/// kernels side by side at load ≈ 8: the software device ran the closed loop at 1.9–7.1× the
/// CPU runner on 2 threads (1.6–2.9 M against 0.4–0.84 M steps/s at 1e2–1e4 rollouts), and
/// a cold kernel compile (Mesa's shader cache off, one rollout included) took 3.2 s in f32 and
/// 4.0 s in f64 (7.7 s / 8.3 s before the write-out). Taking the GPU at only 2× the quiet
/// CPU runner (1.5 M steps/s) saves 1/1.5e6 − 1/3e6 ≈ 3.3e-7 s per step, which repays 8 s of
/// compile from 2.4e7 steps per shape; with a factor 2 of margin for the noise of those
/// numbers: 5e7 (1e8 before the write-out, at a 1.1–1.8× speed-up).
pub const SOFTWARE_DEVICE_MIN_STEPS: f64 = 5e7;

/// `auto`'s choice between an adapter of `device_type` (wgpu's device type, "Cpu" for a
/// software rasterizer) and the CPU batch runner for a batch of `batch_steps` integration
/// steps (all rollouts together; None: not known): a hardware GPU always; a software device
/// only from [`SOFTWARE_DEVICE_MIN_STEPS`] on.
pub fn auto_prefers_device(device_type: &str, batch_steps: Option<f64>) -> bool {
    device_type != "Cpu" || batch_steps.is_some_and(|s| s >= SOFTWARE_DEVICE_MIN_STEPS)
}

/// Why `auto` took the adapter `info` for a batch of `batch_steps` steps: one clause naming
/// the adapter, whether it is hardware or software, and the criterion
/// ([`auto_prefers_device`]).
pub fn auto_reason(info: &AdapterInfo, batch_steps: Option<f64>) -> String {
    if info.device_type == "Cpu" {
        format!(
            "adapter {info}: a software device, taken because this batch of {} steps reaches \
             the {SOFTWARE_DEVICE_MIN_STEPS:.0e} steps from which its measured speed-up over \
             the CPU runner repays its kernel compilation",
            batch_steps.map_or("?".into(), |s| format!("{s:.2e}"))
        )
    } else {
        format!(
            "adapter {info}: a hardware GPU ({}), taken for any batch size",
            info.device_type
        )
    }
}

/// [`select_sized`] in f32 for a batch of unknown size (`auto` then keeps the CPU on a
/// software device).
pub fn select(
    backend: Backend,
    sc: &Scenario,
    c: &Controller,
    trajectories: bool,
) -> Result<Option<std::sync::Arc<GpuContext>>, GpuError> {
    select_sized(backend, Precision::F32, sc, c, trajectories, None)
}

/// The engine chosen for a batch of rollouts like `sc` (a rollout of it, built) by `backend`:
/// `Ok(Some(context))` for the GPU, `Ok(None)` for the CPU, or the reason `--backend gpu`
/// cannot be honoured. `auto` says on stderr which it picked and why: a hardware adapter, or
/// a software one for a batch of at least [`SOFTWARE_DEVICE_MIN_STEPS`] steps
/// (`batch_steps`: all rollouts × [`rollout_steps`]; [`auto_prefers_device`]).
/// `trajectories`: whether the batch records decimated trajectories (the device records them
/// too, so it no longer changes the choice; kept for the callers). `precision`: the kernels'
/// (`--gpu-precision`); f64 on an adapter without 64-bit shader support is an error on `gpu`
/// and the CPU on `auto`.
pub fn select_sized(
    backend: Backend,
    precision: Precision,
    sc: &Scenario,
    c: &Controller,
    trajectories: bool,
    batch_steps: Option<f64>,
) -> Result<Option<std::sync::Arc<GpuContext>>, GpuError> {
    if backend == Backend::Cpu {
        return Ok(None);
    }
    let _ = trajectories;
    let why_not = gpu_supported(sc, c);
    let refuse = |e: GpuError| -> Result<Option<std::sync::Arc<GpuContext>>, GpuError> {
        if backend == Backend::Gpu {
            Err(GpuError::Refused(Box::new(e)))
        } else {
            eprintln!("backend auto: CPU ({e})");
            Ok(None)
        }
    };
    if let Err(e) = why_not {
        return refuse(e.into());
    }
    match GpuContext::with_precision(precision) {
        Ok(ctx) => {
            if backend == Backend::Auto {
                if !auto_prefers_device(&ctx.info().device_type, batch_steps) {
                    eprintln!(
                        "backend auto: CPU (the only adapter, {}, is a software device: its \
                         kernel compilation outweighs its measured speed-up below {:.0e} steps, \
                         this batch is {}; --backend gpu uses it)",
                        ctx.info(),
                        SOFTWARE_DEVICE_MIN_STEPS,
                        batch_steps.map_or("of unknown size".into(), |s| format!("{s:.2e}"))
                    );
                    return Ok(None);
                }
                eprintln!(
                    "backend auto: GPU ({})",
                    auto_reason(ctx.info(), batch_steps)
                );
            } else {
                eprintln!("backend gpu: adapter {}", ctx.info());
            }
            Ok(Some(std::sync::Arc::new(ctx)))
        }
        Err(e) => refuse(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_takes_hardware_always_and_software_only_for_large_batches() {
        for t in ["DiscreteGpu", "IntegratedGpu", "VirtualGpu", "Other"] {
            assert!(auto_prefers_device(t, None));
            assert!(auto_prefers_device(t, Some(1.0)));
        }
        assert!(!auto_prefers_device("Cpu", None));
        // The shipped swarm sweep (49 × 5 s at 1e-4 s: 2.45e6 steps) stays on the CPU.
        assert!(!auto_prefers_device("Cpu", Some(2.45e6)));
        assert!(!auto_prefers_device(
            "Cpu",
            Some(0.99 * SOFTWARE_DEVICE_MIN_STEPS)
        ));
        assert!(auto_prefers_device("Cpu", Some(SOFTWARE_DEVICE_MIN_STEPS)));
        assert!(auto_prefers_device("Cpu", Some(1e10)));
    }
}
