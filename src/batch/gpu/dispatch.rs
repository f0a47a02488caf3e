//! The one dispatcher of every batch kernel (the arm's rollout kernels, the piezo kernel):
//! compiles and caches pipelines, splits a batch into chunks that fit the adapter's limits,
//! binds the buffers in the one slot convention ([`slot`]), dispatches and reads back. A
//! kernel says what it is through [`Kernel`]; what it does between dispatches (the arm's
//! rounds sized by its status, the piezo's fixed step count) stays with it.

use super::GpuContext;
use super::GpuError;
use super::layout::Dispatch;

/// Binding slots of group 0, the same in every kernel (`@group(0) @binding(n)`).
pub mod slot {
    /// Per-rollout parameters (read-only storage).
    pub const PARAMS: u32 = 0;
    /// Tables shared by the rollouts of a chunk (read-only storage).
    pub const TABLE: u32 = 1;
    /// Per-rollout state (read-write storage).
    pub const STATE: u32 = 2;
    /// Per-rollout status words (read-write storage, u32).
    pub const STATUS: u32 = 3;
    /// The [`super::Dispatch`] uniform.
    pub const DISPATCH: u32 = 4;
    /// Per-rollout recorded output (read-write storage; arm kernels' trajectories).
    pub const OUTPUT: u32 = 5;
}

/// A batch kernel: one complete WGSL source per specialization, compiled once per context.
pub trait Kernel {
    /// Name for the device objects and error messages ("rollout", "piezo").
    fn label(&self) -> &'static str;
    /// What distinguishes this specialization from the kernel's others (the pipeline cache
    /// key, with [`Self::label`]).
    fn key(&self) -> &str;
    /// The complete WGSL source of this specialization.
    fn source(&self) -> Result<String, GpuError>;
    /// The naga capabilities the source needs (64-bit floats for f64 kernels).
    fn capabilities(&self) -> naga::valid::Capabilities {
        naga::valid::Capabilities::empty()
    }
    /// Whether every loop of the source has a bounded trip count, so that wgpu's loop
    /// bounding (a 64-bit counter on every loop) may be left out.
    fn loops_bounded(&self) -> bool {
        false
    }
    /// Invocations per workgroup (`@workgroup_size` of `main`).
    fn workgroup(&self) -> u32;
    /// Device bytes per rollout in the largest per-rollout buffer (chunking).
    fn bytes_per_rollout(&self) -> u64;
}

impl GpuContext {
    /// The pipeline of `k`, compiled on first use and cached per (label, key): the source is
    /// validated by naga first (a readable error instead of a device loss), written to the
    /// dump folder when one is set ([`Self::set_dump_dir`]), and compiled with wgpu's runtime
    /// checks (loop bounding left out where [`Kernel::loops_bounded`]).
    pub fn pipeline_of(&self, k: &dyn Kernel) -> Result<wgpu::ComputePipeline, GpuError> {
        let cache_key = format!("{}\n{}", k.label(), k.key());
        if let Some(p) = self
            .pipelines
            .lock()
            .ok()
            .and_then(|m| m.get(&cache_key).cloned())
        {
            return Ok(p);
        }
        let src = k.source()?;
        if let Some(dir) = &self.dump_dir {
            let mut hash = std::collections::hash_map::DefaultHasher::new();
            std::hash::Hash::hash(&src, &mut hash);
            let name = format!(
                "{}-{:016x}.wgsl",
                k.label(),
                std::hash::Hasher::finish(&hash)
            );
            let path = dir.join(name);
            std::fs::write(&path, &src).map_err(|e| GpuError::Dump {
                file: path.display().to_string(),
                message: e.to_string(),
            })?;
        }
        let label = k.label();
        let module = naga::front::wgsl::parse_str(&src).map_err(|e| GpuError::Kernel {
            kernel: label.to_string(),
            stage: "does not compile",
            message: e.emit_to_string(&src),
        })?;
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), k.capabilities())
            .validate(&module)
            .map_err(|e| GpuError::Kernel {
                kernel: label.to_string(),
                stage: "does not validate",
                message: e.emit_to_string(&src),
            })?;
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        };
        let sm = if k.loops_bounded() {
            // wgpu's checks minus its loop bounding: naga would give every loop an extra
            // 64-bit iteration counter (decremented with carry on every pass) and exit, pure
            // overhead for kernels whose loops are all bounded. Bounds checks stay on.
            let checks = wgpu::ShaderRuntimeChecks {
                force_loop_bounding: false,
                ..wgpu::ShaderRuntimeChecks::checked()
            };
            // SAFETY: the one check left out is loop bounding, whose only purpose is to stop
            // infinite loops; the kernel states (Kernel::loops_bounded) that every loop it
            // has runs a bounded number of times.
            unsafe { self.device.create_shader_module_trusted(desc, checks) }
        } else {
            self.device.create_shader_module(desc)
        };
        let p = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &sm,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
        if let Ok(mut m) = self.pipelines.lock() {
            m.insert(cache_key, p.clone());
        }
        Ok(p)
    }

    /// Rollouts per chunk of `k`: as many as fit the storage-binding limit
    /// ([`Kernel::bytes_per_rollout`]), the dispatch grid (two dimensions of workgroups) and
    /// [`super::SplitLimits::max_rollouts`], at least one.
    pub fn chunk_len(&self, k: &dyn Kernel) -> usize {
        let l = self.limits;
        let by_buffer = (l.max_buffer_bytes / k.bytes_per_rollout().max(1)).max(1) as usize;
        let by_dispatch = l.max_workgroups as usize
            * l.max_workgroups.min(65535) as usize
            * k.workgroup() as usize;
        by_buffer.min(by_dispatch).min(l.max_rollouts).max(1)
    }

    /// The dispatch grid for `count` rollouts of `k`: (workgroups in x, in y); the kernels
    /// index rollouts as `gid.y * row_x + gid.x` with `row_x` = x · workgroup.
    pub fn grid(&self, k: &dyn Kernel, count: usize) -> (u32, u32) {
        let groups = count.div_ceil(k.workgroup() as usize) as u32;
        let gx = groups.min(self.limits.max_workgroups).max(1);
        (gx, groups.div_ceil(gx))
    }

    /// A uniform buffer holding `d` (binding [`slot::DISPATCH`]).
    pub fn dispatch_uniform(&self, d: &Dispatch) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("dispatch"),
                contents: bytemuck::bytes_of(d),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// The bind group of `pipeline` with `buffers` as (slot, buffer) ([`slot`]).
    pub fn bind(
        &self,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .map(|(b, buf)| wgpu::BindGroupEntry {
                binding: *b,
                resource: buf.as_entire_binding(),
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("rollouts"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// Issues `n` dispatches of `grid` with `bind`, in submissions of at most
    /// [`super::SplitLimits::dispatches_per_submit`] (64 when 0), waiting for each.
    pub fn dispatch(
        &self,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        grid: (u32, u32),
        n: usize,
    ) -> Result<(), GpuError> {
        let per_submit = if self.limits.dispatches_per_submit > 0 {
            self.limits.dispatches_per_submit
        } else {
            64
        };
        let mut done = 0;
        while done < n {
            let m = per_submit.min(n - done);
            let mut enc = self.device.create_command_encoder(&Default::default());
            {
                let mut pass = enc.begin_compute_pass(&Default::default());
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, bind, &[]);
                for _ in 0..m {
                    pass.dispatch_workgroups(grid.0, grid.1, 1);
                }
            }
            self.queue.submit([enc.finish()]);
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| GpuError::Lost {
                    message: e.to_string(),
                })?;
            done += m;
        }
        Ok(())
    }

    /// A storage buffer initialized with `data`, with the usages `extra` besides STORAGE.
    pub fn storage(&self, label: &str, data: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: data,
                usage: wgpu::BufferUsages::STORAGE | extra,
            })
    }

    /// The first `len` values of `buf`, copied back to the host.
    pub fn read_back<T: bytemuck::Pod>(
        &self,
        buf: &wgpu::Buffer,
        len: usize,
    ) -> Result<Vec<T>, GpuError> {
        let size = (len * std::mem::size_of::<T>()) as u64;
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read back"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(buf, 0, &staging, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Lost {
                message: e.to_string(),
            })?;
        let read_back = |e: &dyn std::fmt::Display| GpuError::ReadBack {
            message: e.to_string(),
        };
        rx.recv()
            .map_err(|e| read_back(&e))?
            .map_err(|e| read_back(&e))?;
        let data = slice.get_mapped_range().map_err(|e| read_back(&e))?;
        let v = bytemuck::cast_slice::<u8, T>(&data).to_vec();
        drop(data);
        staging.unmap();
        Ok(v)
    }
}
