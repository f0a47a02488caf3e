//! `flexarm bench [--json FILE]`: the built-in throughput table (no criterion needed). All
//! numbers of one call are measured side by side in the same process (the machines here are
//! noisy: compare ratios within one table); use `cargo bench` for statistically careful
//! figures of the single-rollout cases.
//!
//! Cases (rows `{case, backend, threads, batch, steps_per_s, …}`):
//! * open-loop app.II per rotor-coupling variant, RK4 at Δt = 1e-4 s, one thread;
//! * four app.II open-loop rollouts on the scalar step and in one block of `f64x4` SIMD lanes
//!   (`batch::simd`), one thread, with the ratio (`vs_scalar`);
//! * the TRLFJ open loop with and without its two LuGre joints (the cost of one LuGre joint);
//! * closed-loop TRLFJ swarm and composite controllers with LuGre-PD on the realistic plant
//!   (1 kHz sampled control, encoders, velocity filter), one rollout, one thread;
//! * batches of 1e2 … `--max-batch` (up to 1e6) short closed-loop swarm rollouts (each its own
//!   α) through the sweep engine, on one thread (up to 1e4 rollouts: a thread's rate does not
//!   depend on the batch size) and on all threads, and on the GPU: steps/s and rollouts/s
//!   including every per-rollout cost (scenario assembly, plant compilation, controller
//!   build); `--min-batch` skips the smaller batches;
//! * batches of 1e2 … 1e4 short PUMA 560 composite rollouts (the general 3-D path of the
//!   kernels; each its own fast-loop gain), GPU and CPU side by side;
//! * per-step cost of planar compliant chains of 2 … 12 links (open loop, `full`), and the
//!   fitted growth exponent.
//!
//! Rows with a target (batch engine, part 1) say whether it is met and by how much it is
//! missed.

use flexarm::batch::exec::{ExecOptions, run_jobs};
use flexarm::batch::params::{BaseScenario, ParamPath};
use flexarm::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator};
use flexarm::model::{Model, urdf};
use flexarm::scenario::{BUILTIN_URDF, Scenario, parse_spec, runner};
use std::sync::Arc;
use std::time::Instant;

/// One measured case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchRow {
    /// What was run.
    pub case: String,
    /// "cpu", or "gpu: " and the adapter's name.
    pub backend: String,
    /// Float precision of the rows' arithmetic: "f64" on the CPU, the kernels' on the GPU.
    pub precision: String,
    /// GPU rows: the kernel's warm-up before the timed rows (pipeline compilation and one
    /// rollout), s.
    pub compile_s: Option<f64>,
    /// Worker threads.
    pub threads: usize,
    /// Rollouts in the batch (1 for single-rollout cases).
    pub batch: usize,
    /// Simulated steps per wall-clock second (best of the repetitions), or NaN for derived
    /// rows.
    pub steps_per_s: f64,
    /// Wall-clock time per step, µs.
    pub us_per_step: f64,
    /// Rollouts per second (batch rows).
    pub rollouts_per_s: Option<f64>,
    /// The target of the batch-engine issue for this case, steps/s.
    pub target_steps_per_s: Option<f64>,
    /// steps_per_s / target (≥ 1: met).
    pub target_ratio: Option<f64>,
    /// SIMD rows: steps_per_s over that of the same rollouts on the scalar step, measured
    /// in the same run (the row above).
    pub vs_scalar: Option<f64>,
}

impl BenchRow {
    fn new(case: String, threads: usize, batch: usize, steps_per_s: f64) -> BenchRow {
        BenchRow {
            case,
            backend: "cpu".into(),
            precision: "f64".into(),
            compile_s: None,
            threads,
            batch,
            steps_per_s,
            us_per_step: 1e6 / steps_per_s,
            rollouts_per_s: None,
            target_steps_per_s: None,
            target_ratio: None,
            vs_scalar: None,
        }
    }
    fn target(mut self, t: f64) -> BenchRow {
        self.target_steps_per_s = Some(t);
        self.target_ratio = Some(self.steps_per_s / t);
        self
    }
}

/// The machine a bench ran on, written beside the rows (`flexarm bench --json`) so that a
/// table of throughputs always says where it was measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Machine {
    /// The CPU's model name (`/proc/cpuinfo` on Linux; "unknown" elsewhere).
    pub cpu: String,
    /// Logical CPUs the process may use.
    pub logical_cpus: usize,
    /// Operating system and architecture (`linux x86_64`).
    pub os: String,
    /// The SIMD extensions the CPU reports (x86-64: sse4.2, avx, avx2, fma, avx512f; aarch64:
    /// neon), those the CPU batch runner can use.
    pub simd: Vec<String>,
    /// The one-minute load average when the bench started (Linux; a noisy machine reads high).
    pub load_avg_1min: Option<f64>,
    /// The flexarm version that measured.
    pub flexarm: String,
    /// When the bench started, UTC (ISO 8601).
    pub started_utc: String,
}

impl Machine {
    /// The machine this process runs on. The CPU's name and the load average are read from
    /// `/proc` by hand: the few lines needed do not justify a system-information crate.
    pub fn current() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name") || l.starts_with("Model"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let load_avg_1min = std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|t| t.split_whitespace().next().and_then(|v| v.parse().ok()));
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Machine {
            cpu,
            logical_cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
            os: format!("{} {}", std::env::consts::OS, std::env::consts::ARCH),
            simd: simd_features(),
            load_avg_1min,
            flexarm: env!("CARGO_PKG_VERSION").into(),
            started_utc: flexarm::reproduce::utc_iso8601(secs),
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn simd_features() -> Vec<String> {
    let mut f = vec![];
    if std::arch::is_x86_feature_detected!("sse4.2") {
        f.push("sse4.2".to_string());
    }
    if std::arch::is_x86_feature_detected!("avx") {
        f.push("avx".to_string());
    }
    if std::arch::is_x86_feature_detected!("avx2") {
        f.push("avx2".to_string());
    }
    if std::arch::is_x86_feature_detected!("fma") {
        f.push("fma".to_string());
    }
    if std::arch::is_x86_feature_detected!("avx512f") {
        f.push("avx512f".to_string());
    }
    f
}

#[cfg(target_arch = "aarch64")]
fn simd_features() -> Vec<String> {
    if std::arch::is_aarch64_feature_detected!("neon") {
        vec!["neon".to_string()]
    } else {
        vec![]
    }
}

#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
fn simd_features() -> Vec<String> {
    vec![]
}

/// What `flexarm bench --json FILE` writes: the machine, then the rows.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    /// Where the rows were measured.
    pub machine: Machine,
    /// The measured cases, in the order of the table.
    pub rows: Vec<BenchRow>,
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Steps per repetition of the open-loop cases.
    pub steps: usize,
    /// Repetitions (the best is reported).
    pub reps: usize,
    /// Largest batch (rollouts) of the batch cases.
    pub max_batch: usize,
    /// Smallest batch (rollouts) of the batch cases (rounded up to a power of ten ≥ 100).
    pub min_batch: usize,
    /// Threads of the "all threads" batch rows (default: all CPUs).
    pub threads: Option<usize>,
    /// Which engines the batch rows measure (auto: the CPU and, when there is an adapter,
    /// the GPU).
    pub backend: flexarm::batch::gpu::Backend,
    /// Precisions of the GPU rows (one context, warm-up and set of rows each).
    pub gpu_precision: Vec<flexarm::batch::gpu::Precision>,
}

fn time_steps(model: Model, variant: RotorCoupling, tau: &[f64], steps: usize, reps: usize) -> f64 {
    let d = Dynamics::new(Arc::new(model), variant).expect("variant applies to the built-in arms");
    let mut sim = Simulator::from_dynamics(d, Integrator::Rk4, 1e-4);
    let init = sim.rest_state();
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let mut s = init.clone();
        let t0 = Instant::now();
        for _ in 0..steps {
            sim.step(&mut s, tau);
        }
        best = best.min(t0.elapsed().as_secs_f64());
        std::hint::black_box(&s);
    }
    best / steps as f64
}

/// The SIMD lane path against the scalar step on the same rollouts, one thread: four app.II
/// open-loop rollouts (`full`, RK4 1e-4 s, different torques, `steps` steps each) one after
/// another on the scalar step, then in one block of `f64x4` lanes (`batch::simd`; every lane
/// equals its scalar rollout bit for bit, tests/simd.rs). Steps/s count rollout steps.
fn simd_rows(appii: &Model, steps: usize, reps: usize) -> Vec<BenchRow> {
    use flexarm::batch::simd::{OpenLoopRollout, run_lanes, run_scalar};
    use flexarm::dynamics::compiled::CompiledModel;
    let cm = Arc::new(
        CompiledModel::new(
            Arc::new(appii.clone()),
            RotorCoupling::Full,
            Integrator::Rk4,
            1e-4,
        )
        .expect("the built-in arm compiles"),
    );
    let nx = cm.layout().n_x;
    let rs: Vec<OpenLoopRollout> = (0..4)
        .map(|i| OpenLoopRollout {
            model: cm.clone(),
            x0: vec![0.0; nx],
            v0: vec![0.0; nx],
            tau: vec![0.3 + 0.1 * i as f64, 0.1],
            steps,
        })
        .collect();
    let best = |f: &dyn Fn() -> f64| {
        let mut t = f64::INFINITY;
        for _ in 0..reps {
            let t0 = Instant::now();
            std::hint::black_box(f());
            t = t.min(t0.elapsed().as_secs_f64());
        }
        (4 * steps) as f64 / t
    };
    let scalar = best(&|| rs.iter().map(|r| run_scalar(r).x[0]).sum());
    let Ok(lanes) = run_lanes::<wide::f64x4>(&rs) else {
        return vec![];
    };
    std::hint::black_box(lanes);
    let simd = best(&|| run_lanes::<wide::f64x4>(&rs).map_or(f64::NAN, |e| e[0].x[0]));
    let mut lane_row = BenchRow::new(
        "app.II open loop, full, 4 rollouts, f64x4 SIMD lanes".into(),
        1,
        4,
        simd,
    );
    lane_row.vs_scalar = Some(simd / scalar);
    vec![
        BenchRow::new(
            "app.II open loop, full, 4 rollouts, scalar step".into(),
            1,
            4,
            scalar,
        ),
        lane_row,
    ]
}

/// Closed-loop rollout of a scenario (metrics only, no recording): steps/s of the best of
/// `reps` runs, one thread.
pub fn closed_loop_steps_per_s(sc: &Scenario, reps: usize) -> f64 {
    let opts = runner::RunOptions {
        progress: false,
        record: runner::Recording::Off,
        no_histories: true,
    };
    let mut best: f64 = 0.0;
    for _ in 0..reps {
        let r = runner::run(sc, opts).expect("the built-in scenario runs");
        best = best.max(r.summary.steps as f64 / r.summary.wall_time_s);
    }
    best
}

fn builtin_scenario(text: &str, name: &str) -> Scenario {
    let model = urdf::load_str(TRLFJ, "builtin:urdf/trlfj.urdf").expect("built-in URDF");
    let spec = parse_spec(text, name).expect("built-in scenario parses");
    Scenario::assemble(spec, name.into(), model).expect("built-in scenario is valid")
}

/// A planar chain of `n` compliant links (0.3 m, 1 kg, rotors 0.01 kg·m², N = 50, k = 50),
/// URDF text.
pub fn planar_chain_urdf(n: usize) -> String {
    let mut s =
        String::from("<robot name=\"chain\" xmlns:flexarm=\"urn:flexarm\">\n<link name=\"l0\"/>\n");
    for i in 1..=n {
        s += &format!(
            "<link name=\"l{i}\"><inertial><origin xyz=\"0.15 0 0\"/><mass value=\"1\"/>\
             <inertia ixx=\"1e-4\" ixy=\"0\" ixz=\"0\" iyy=\"0.0075\" iyz=\"0\" izz=\"0.0075\"/>\
             </inertial></link>\n<joint name=\"j{i}\" type=\"continuous\"><parent link=\"l{}\"/>\
             <child link=\"l{i}\"/><origin xyz=\"{}\"/><axis xyz=\"0 0 1\"/>\
             <flexarm:compliance stiffness=\"50\"/><flexarm:rotor inertia=\"0.01\" gear_ratio=\"50\"/>\
             </joint>\n",
            i - 1,
            if i == 1 { "0 0 0" } else { "0.3 0 0" }
        );
    }
    s + "</robot>\n"
}

/// Runs the benchmark (module docs).
pub fn run(o: BenchOptions) -> Vec<BenchRow> {
    let (steps, reps) = (o.steps.max(1), o.reps.max(1));
    let appii =
        urdf::load_str(BUILTIN_URDF, "builtin:urdf/trlfj_appII.urdf").expect("built-in URDF");
    // Warm-up (CPU frequency, caches): the first case once, not reported.
    time_steps(appii.clone(), RotorCoupling::Full, &[0.3, 0.1], steps, 2);
    let mut out = vec![];
    for v in [
        RotorCoupling::Reduced,
        RotorCoupling::Full,
        RotorCoupling::Thesis,
    ] {
        let t = time_steps(appii.clone(), v, &[0.3, 0.1], steps, reps);
        let mut row = BenchRow::new(format!("app.II open loop, {v}, RK4 1e-4 s"), 1, 1, 1.0 / t);
        if v == RotorCoupling::Full {
            row = row.target(3e6);
        }
        out.push(row);
    }
    out.extend(simd_rows(&appii, steps, reps));
    let trlfj = urdf::load_str(TRLFJ, "builtin:urdf/trlfj.urdf").expect("built-in URDF");
    let bare = trlfj.with_joints_edited(|_, j| j.friction = None);
    let t0 = time_steps(bare, RotorCoupling::Full, &[1.5, 0.5], steps, reps);
    let t1 = time_steps(trlfj, RotorCoupling::Full, &[1.5, 0.5], steps, reps);
    out.push(BenchRow::new(
        "TRLFJ open loop, full, no friction".into(),
        1,
        1,
        1.0 / t0,
    ));
    out.push(BenchRow::new(
        "TRLFJ open loop, full, 2 LuGre joints".into(),
        1,
        1,
        1.0 / t1,
    ));
    let mut lugre = BenchRow::new("cost of one LuGre joint per step".into(), 1, 1, f64::NAN);
    lugre.us_per_step = (t1 - t0) / 2.0 * 1e6;
    out.push(lugre);
    let sw = builtin_scenario(SWARM, "builtin:scenarios/trlfj_swarm.toml");
    let sps = closed_loop_steps_per_s(&sw, reps);
    out.push(
        BenchRow::new(
            "TRLFJ closed loop, swarm + LuGre-PD, realistic".into(),
            1,
            1,
            sps,
        )
        .target(1.6e6),
    );
    let co = builtin_scenario(COMPOSITE, "builtin:scenarios/trlfj_composite.toml");
    let sps = closed_loop_steps_per_s(&co, reps);
    out.push(BenchRow::new(
        "TRLFJ closed loop, composite + LuGre-PD, realistic".into(),
        1,
        1,
        sps,
    ));
    out.extend(batch_rows(&o));
    out.extend(chain3d_rows(&o));
    out.extend(scaling_rows(steps.min(5000), reps));
    out
}

/// Batches of short swarm rollouts through the sweep engine (module docs).
fn batch_rows(o: &BenchOptions) -> Vec<BenchRow> {
    let text = SWARM
        .replace("robot = \"../urdf/trlfj.urdf\"", "robot = \"trlfj.urdf\"")
        .replace("duration = 5", "duration = 0.05")
        .replace("duration = 4 }", "duration = 0.04 }");
    let Some(base) = short_base("trlfj_swarm_short.toml", &text, ("trlfj.urdf", TRLFJ)) else {
        return vec![];
    };
    let alpha = ParamPath::parse("controller.alpha").expect("valid path");
    let all = o.threads.unwrap_or_else(rayon::current_num_threads).max(1);
    let mut out = vec![];
    let mut gpus: Vec<(flexarm::batch::gpu::GpuContext, f64)> = vec![];
    if o.backend != flexarm::batch::gpu::Backend::Cpu {
        for &p in &o.gpu_precision {
            match flexarm::batch::gpu::GpuContext::with_precision(p) {
                Ok(c) => {
                    eprintln!("bench: GPU {} rows on adapter {}", p.name(), c.info());
                    gpus.push((c, f64::NAN))
                }
                Err(e) => eprintln!("bench: no GPU {} rows ({e})", p.name()),
            }
        }
    }
    // The GPU rows: the same 50 distinct rollouts (α = 10 … 59) repeated to the batch size,
    // built once (building a scenario per rollout would time the TOML parser, not the
    // device); packing and read-back are timed.
    let distinct = if !gpus.is_empty() {
        distinct_rollouts(&base, &alpha, |i| 10.0 + i as f64)
    } else {
        vec![]
    };
    for (ctx, compile_s) in &mut gpus {
        let Some((s, c)) = distinct.first() else {
            break;
        };
        // Warm-up: the kernel compiles once per shape, outside the timed rows.
        let t = Instant::now();
        let _ = flexarm::batch::gpu::run_batch(
            ctx,
            &[flexarm::batch::gpu::GpuJob {
                scenario: s,
                controller: c,
            }],
        );
        *compile_s = t.elapsed().as_secs_f64();
        eprintln!(
            "bench: GPU {} kernel warm-up (compilation + 1 rollout) {:.1} s",
            ctx.precision().name(),
            compile_s
        );
    }
    let mut batch = 100;
    while batch < o.min_batch {
        batch *= 10;
    }
    while batch <= o.max_batch.max(100) {
        for (ctx, compile_s) in gpus.iter().filter(|_| !distinct.is_empty()) {
            let jobs: Vec<flexarm::batch::gpu::GpuJob> = (0..batch)
                .map(|i| {
                    let (s, c) = &distinct[i % distinct.len()];
                    flexarm::batch::gpu::GpuJob {
                        scenario: s,
                        controller: c,
                    }
                })
                .collect();
            let t = Instant::now();
            if let Ok(recs) = flexarm::batch::gpu::run_batch(ctx, &jobs) {
                let wall = t.elapsed().as_secs_f64();
                let steps: usize = recs.iter().flatten().map(|r| r.steps).sum();
                let done = recs.iter().filter(|r| r.is_ok()).count();
                let mut row = BenchRow::new(
                    format!(
                        "batch: TRLFJ swarm + LuGre, {batch} rollouts × 0.05 s (GPU {})",
                        ctx.precision().name()
                    ),
                    1,
                    batch,
                    steps as f64 / wall,
                )
                .target(1e7);
                row.backend = format!("gpu: {}", ctx.info().name);
                row.precision = ctx.precision().name().into();
                row.compile_s = Some(*compile_s);
                row.rollouts_per_s = Some(done as f64 / wall);
                out.push(row);
            }
        }
        if o.backend == flexarm::batch::gpu::Backend::Gpu {
            batch *= 10;
            continue;
        }
        let jobs: Vec<(usize, Vec<(ParamPath, f64)>)> = (0..batch)
            .map(|i| (i, vec![(alpha.clone(), 10.0 + (i % 50) as f64)]))
            .collect();
        // One thread's rate is that of its rollouts, whatever the batch size: measured up to
        // 1e4 rollouts, not repeated for the long batches.
        let mut threads_list = vec![];
        if all == 1 || batch <= 10_000 {
            threads_list.push(1);
        }
        if all > 1 {
            threads_list.push(all);
        }
        for threads in threads_list {
            let mut row = cpu_batch_row(
                format!("batch: TRLFJ swarm + LuGre, {batch} rollouts × 0.05 s"),
                &base,
                &jobs,
                threads,
            );
            if threads > 1 {
                // 5.3 M steps/s on 2 threads (50× MuJoCo's RK4 rollout on the 2-core
                // reference machine), scaled per thread.
                row = row.target(2.65e6 * threads as f64);
            }
            out.push(row);
        }
        batch *= 10;
    }
    out
}

/// One CPU batch-runner row: `jobs` (index, parameter values) of `base` on `threads` threads,
/// timed as a whole (steps/s and rollouts/s).
fn cpu_batch_row(
    case: String,
    base: &BaseScenario,
    jobs: &[(usize, Vec<(ParamPath, f64)>)],
    threads: usize,
) -> BenchRow {
    let opts = ExecOptions {
        gpu: None,
        threads: Some(threads),
        progress: false,
        cancel: None,
        label: String::new(),
        trajectory_every: None,
    };
    let mut steps = 0usize;
    let t = Instant::now();
    let done = run_jobs(base, jobs, &opts, |_, r| {
        if let Ok(r) = r {
            steps += r.steps;
        }
    });
    let wall = t.elapsed().as_secs_f64();
    let mut row = BenchRow::new(case, threads, jobs.len(), steps as f64 / wall);
    row.rollouts_per_s = Some(done as f64 / wall);
    row
}

/// Per-step cost of planar compliant chains of n = 2 … 12 links and the fitted exponent of
/// cost ∝ n^p (target p ≤ 1.5).
fn scaling_rows(steps: usize, reps: usize) -> Vec<BenchRow> {
    let mut out = vec![];
    let mut pts = vec![];
    for n in [2usize, 3, 4, 6, 8, 10, 12] {
        let Ok(m) = urdf::load_str(&planar_chain_urdf(n), "builtin:chain.urdf") else {
            continue;
        };
        let tau: Vec<f64> = (0..n).map(|i| 0.5 / (1.0 + i as f64)).collect();
        let t = time_steps(m, RotorCoupling::Full, &tau, steps, reps);
        pts.push(((n as f64).ln(), t.ln()));
        out.push(BenchRow::new(
            format!("planar chain, {n} compliant links, open loop, full"),
            1,
            1,
            1.0 / t,
        ));
    }
    if pts.len() >= 2 {
        let k = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / k,
            pts.iter().map(|p| p.1).sum::<f64>() / k,
        );
        let p = pts.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum::<f64>()
            / pts.iter().map(|q| (q.0 - mx).powi(2)).sum::<f64>();
        let mut row = BenchRow::new(
            format!("per-step cost growth exponent p (cost ∝ n^p, n = 2 … 12): {p:.2}"),
            1,
            1,
            f64::NAN,
        );
        row.us_per_step = f64::NAN;
        row.target_steps_per_s = None;
        row.target_ratio = Some(1.5 / p);
        out.push(row);
    }
    out
}

const TRLFJ: &str = include_str!("../../urdf/trlfj.urdf");

/// The 50 distinct rollouts of the GPU batch rows: `base` with `path` set to `value(i)`,
/// i = 0 … 49, each with its controller (built once, outside the timings).
fn distinct_rollouts(
    base: &BaseScenario,
    path: &ParamPath,
    value: impl Fn(usize) -> f64,
) -> Vec<(Scenario, flexarm::control::Controller)> {
    (0..50)
        .filter_map(|i| {
            let sc = base.scenario_with(&[(path.clone(), value(i))]).ok()?;
            let c =
                flexarm::scenario::build::build_controller_with(&sc, Some(&base.ff_cache)).ok()?;
            Some((sc, c))
        })
        .collect()
}

/// A sweep base loaded from a shortened built-in scenario `text` written, with its URDF
/// `(file name, text)`, to a temporary folder (removed again); `None` when that fails (the
/// rows are then left out).
fn short_base(file: &str, text: &str, (urdf_name, urdf): (&str, &str)) -> Option<BaseScenario> {
    let dir = std::env::temp_dir().join(format!("flexarm-bench-{}-{file}", std::process::id()));
    let written = std::fs::create_dir_all(&dir).is_ok()
        && std::fs::write(dir.join(urdf_name), urdf).is_ok()
        && std::fs::write(dir.join(file), text).is_ok();
    let base = written.then(|| BaseScenario::load(&dir.join(file)));
    let _ = std::fs::remove_dir_all(&dir);
    base?.ok()
}
const SWARM: &str = include_str!("../../scenarios/trlfj_swarm.toml");
const COMPOSITE: &str = include_str!("../../scenarios/trlfj_composite.toml");

/// Batches of short PUMA 560 rollouts (6 joints, 3 compliant, rotors on all, LuGre; composite
/// controller with LuGre-PD, `full` coupling: the general 3-D path of the kernels,
/// `shaders/25_chain3d.wgsl`): 50 distinct rollouts (fast-loop gain 0.5 … 1.48) repeated to
/// the batch size, 1e2 … min(max_batch, 1e4) rollouts, on the GPU (kernel compiled outside
/// the timing, packing and read-back timed) and the CPU batch runner on all threads, in the
/// same process.
fn chain3d_rows(o: &BenchOptions) -> Vec<BenchRow> {
    let text = PUMA_COMPOSITE
        .replace("../urdf/puma560_flex.urdf", "puma560_flex.urdf")
        .replace("duration = 3.0", "duration = 0.05")
        .replace("duration = 2.0 }", "duration = 0.04 }");
    let Some(base) = short_base(
        "puma560_composite_short.toml",
        &text,
        ("puma560_flex.urdf", PUMA),
    ) else {
        return vec![];
    };
    let fast = ParamPath::parse("controller.fast_kp").expect("valid path");
    let value = |i: usize| 0.5 + 0.02 * (i % 50) as f64;
    let all = o.threads.unwrap_or_else(rayon::current_num_threads).max(1);
    let gpu = if o.backend == flexarm::batch::gpu::Backend::Cpu {
        None
    } else {
        flexarm::batch::gpu::GpuContext::new().ok()
    };
    let distinct = if gpu.is_some() {
        distinct_rollouts(&base, &fast, value)
    } else {
        vec![]
    };
    fn job((s, c): &(Scenario, flexarm::control::Controller)) -> flexarm::batch::gpu::GpuJob<'_> {
        flexarm::batch::gpu::GpuJob {
            scenario: s,
            controller: c,
        }
    }
    if let (Some(ctx), Some(first)) = (&gpu, distinct.first()) {
        // Warm-up: the kernel compiles once per shape, outside the timed rows.
        let _ = flexarm::batch::gpu::run_batch(ctx, &[job(first)]);
    }
    let case = |batch: usize| {
        format!("batch: PUMA 560 composite + LuGre (3-D), {batch} rollouts × 0.05 s")
    };
    let mut out = vec![];
    let mut batch = 100;
    while batch < o.min_batch {
        batch *= 10;
    }
    while batch <= o.max_batch.clamp(100, 10_000) {
        if let Some(ctx) = &gpu
            && !distinct.is_empty()
        {
            let jobs: Vec<flexarm::batch::gpu::GpuJob> = (0..batch)
                .map(|i| job(&distinct[i % distinct.len()]))
                .collect();
            let t = Instant::now();
            if let Ok(recs) = flexarm::batch::gpu::run_batch(ctx, &jobs) {
                let wall = t.elapsed().as_secs_f64();
                let steps: usize = recs.iter().flatten().map(|r| r.steps).sum();
                let done = recs.iter().filter(|r| r.is_ok()).count();
                let label = format!("{} (GPU {})", case(batch), ctx.precision().name());
                let mut row = BenchRow::new(label, 1, batch, steps as f64 / wall);
                row.backend = format!("gpu: {}", ctx.info().name);
                row.precision = ctx.precision().name().into();
                row.rollouts_per_s = Some(done as f64 / wall);
                out.push(row);
            }
        }
        if o.backend != flexarm::batch::gpu::Backend::Gpu {
            let jobs: Vec<(usize, Vec<(ParamPath, f64)>)> = (0..batch)
                .map(|i| (i, vec![(fast.clone(), value(i))]))
                .collect();
            out.push(cpu_batch_row(case(batch), &base, &jobs, all));
        }
        batch *= 10;
    }
    out
}

const PUMA: &str = include_str!("../../urdf/puma560_flex.urdf");
const PUMA_COMPOSITE: &str = include_str!("../../scenarios/puma560_composite.toml");
