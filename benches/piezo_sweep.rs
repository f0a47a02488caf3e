//! Wall time of the shipped piezo sweep (`scenarios/sweep_piezo.toml`: 100 positions × 100
//! gains × 10 delays = 100 000 rollouts of 2 s, 10 000 steps each) on the CPU batch kernel and
//! on the GPU kernel, measured side by side in one run (README "Batched piezo sweep").
//! `cargo bench --bench piezo_sweep` (FLEXARM_PIEZO_BENCH_DELAYS=k runs the first k delays
//! only). The modal tables are built once, outside the timings; each backend is warmed up on
//! a few rollouts first (thread pool, shader compilation).

use flexarm::batch::gpu::GpuContext;
use flexarm::piezo::batch::gpu::run_gpu;
use flexarm::piezo::batch::sweep::PiezoSweep;
use flexarm::piezo::batch::{ConfigTable, run_cpu};
use std::time::Instant;

fn main() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sweep_piezo.toml");
    let mut sweep = PiezoSweep::load(&path).expect("shipped sweep");
    if let Some(k) = std::env::var("FLEXARM_PIEZO_BENCH_DELAYS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        sweep.delays.truncate(k.max(1));
    }
    let t = Instant::now();
    let table = ConfigTable::build(&sweep.config, &sweep.first_elements).expect("tables");
    println!(
        "modal tables: {} positions × {} modes in {:.2} s",
        table.nodes.len(),
        sweep.config.modes,
        t.elapsed().as_secs_f64()
    );
    let rollouts = sweep.rollouts(&table);
    let steps = sweep.steps;
    let total = rollouts.len() as f64 * steps as f64;
    let warm = &rollouts[..64];
    run_cpu(&table, warm, steps, None, &|| {}).expect("cpu warm-up");
    let t = Instant::now();
    let cpu = run_cpu(&table, &rollouts, steps, None, &|| {}).expect("cpu");
    let cpu_s = t.elapsed().as_secs_f64();
    println!(
        "piezo sweep, CPU ({} threads): {} rollouts × {steps} steps in {cpu_s:.2} s ({:.3e} steps/s)",
        rayon::current_num_threads(),
        rollouts.len(),
        total / cpu_s
    );
    match GpuContext::new() {
        Err(e) => println!("piezo sweep, GPU: no adapter ({e})"),
        Ok(ctx) => {
            run_gpu(&ctx, &table, warm, steps, &|_| {}).expect("gpu warm-up");
            let t = Instant::now();
            let mut gpu = Vec::with_capacity(rollouts.len());
            for part in rollouts.chunks(8192) {
                gpu.extend(run_gpu(&ctx, &table, part, steps, &|_| {}).expect("gpu"));
            }
            let gpu_s = t.elapsed().as_secs_f64();
            println!(
                "piezo sweep, GPU {}: {} rollouts in {gpu_s:.2} s ({:.3e} steps/s)",
                ctx.info(),
                rollouts.len(),
                total / gpu_s
            );
            println!("GPU / CPU wall time: {:.2}", gpu_s / cpu_s);
            let flips = cpu
                .iter()
                .zip(&gpu)
                .filter(|(a, b)| a.stable != b.stable)
                .count();
            let worst = cpu
                .iter()
                .zip(&gpu)
                .filter(|(a, _)| a.j1.is_finite())
                .map(|(a, b)| (a.j1 - b.j1).abs() / a.j1)
                .fold(0.0, f64::max);
            let best = |m: &[flexarm::piezo::batch::Metrics]| {
                flexarm::piezo::batch::sweep::best_of(m, 0..m.len())
            };
            println!(
                "agreement: {flips} stable flags differ, worst J1 difference {worst:.2e}, best \
                 point CPU {:?} GPU {:?}",
                best(&cpu),
                best(&gpu)
            );
        }
    }
}
