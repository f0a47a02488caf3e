//! The piezo modal kernel on the GPU (`shaders/70_piezo.wgsl`, f32) against the CPU kernel
//! (`flexarm::piezo::batch`, f64).
//!
//! Tests that need an adapter skip, saying why, when there is none — unless
//! `FLEXARM_REQUIRE_GPU=1` (CI, with the software Vulkan device), where they fail.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use flexarm::batch::gpu::SplitLimits;
use flexarm::piezo::batch::gpu::run_gpu;
use flexarm::piezo::batch::{ConfigSpec, ConfigTable, Law, Metrics, Rollout, run_cpu};
use flexarm::piezo::{FlpFile, Mount, Sensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "common/piezo_sweep.rs"]
mod piezo_sweep;
use piezo_sweep::write_small_piezo_sweep;
#[path = "common/gpu_context.rs"]
mod gpu_context;
use gpu_context::context;
#[path = "common/validation.rs"]
mod validation;
use validation::{Check, record_gpu};

/// The sweep's configuration (scenarios/sweep_piezo.toml): clamped, mid-patch sensor,
/// l_p = 0.1 l_b on 40 elements, 6 modes, ζ = 1 %, Δt = 0.2 ms.
fn table() -> ConfigTable {
    let spec = ConfigSpec {
        file: FlpFile::builtin(),
        mount: Mount::Clamped,
        elements: 40,
        patch_elements: 4,
        sensor: Sensor::MidPatch,
        modes: 6,
        zeta: 0.01,
        dt_s: 2e-4,
        tip_deflection_m: 0.01,
    };
    let first: Vec<usize> = (0..=36).collect();
    ConfigTable::build(&spec, &first).unwrap()
}

fn random_rollouts(table: &ConfigTable, n: usize, seed: u64) -> Vec<Rollout> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w1 = table.nodes[0].omega[0];
    (0..n)
        .map(|_| {
            let law = [Law::P, Law::P, Law::Rate, Law::Ppf][rng.random_range(0..4)];
            let gain = match law {
                Law::P => rng.random_range(-2.5e6..2.5e6),
                Law::Rate => rng.random_range(-500.0..3000.0),
                Law::Ppf => rng.random_range(0.0..2e6),
            };
            Rollout {
                node: rng.random_range(0..table.nodes.len()),
                law,
                gain,
                delay_samples: rng.random_range(0..=10),
                v_max: if rng.random_bool(0.5) {
                    100.0
                } else {
                    f64::INFINITY
                },
                ppf_omega: w1 * rng.random_range(0.8..1.5),
                ppf_zeta: rng.random_range(0.1..0.5),
            }
        })
        .collect()
}

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a == b) || (a - b).abs() <= abs || (a - b).abs() <= rel * a.abs().max(b.abs())
}

/// 256 random (x_p, gain, τ_d, law, saturation) rollouts of 2 s: stable flags equal, J1 and J2
/// within 1 % relative or 1e-6 absolute, divergence times within 5 steps.
#[test]
fn piezo_kernel_gpu_vs_cpu() {
    let Some(ctx) = context() else { return };
    eprintln!("adapter: {}", ctx.info());
    let table = table();
    let rs = random_rollouts(&table, 256, 15);
    let steps = 10_000;
    let cpu = run_cpu(&table, &rs, steps, None, &|| {}).unwrap();
    let gpu = run_gpu(&ctx, &table, &rs, steps, &|_| {}).unwrap();
    let (mut worst_j, mut worst_e, mut unstable) = (0.0f64, 0.0f64, 0);
    for (i, (c, g)) in cpu.iter().zip(&gpu).enumerate() {
        let r = &rs[i];
        assert_eq!(
            c.stable, g.stable,
            "#{i} {r:?}: stable CPU {c:?} vs GPU {g:?}"
        );
        assert_eq!(
            c.diverged_at_s.is_some(),
            g.diverged_at_s.is_some(),
            "#{i} {r:?}"
        );
        if let (Some(a), Some(b)) = (c.diverged_at_s, g.diverged_at_s) {
            assert!(
                (a - b).abs() <= 5.0 * 2e-4 + 1e-12,
                "#{i}: diverged at {a} vs {b}"
            );
        }
        if !c.stable {
            unstable += 1;
        }
        if c.diverged_at_s.is_none() {
            for (a, b) in [(c.j1, g.j1), (c.j2, g.j2)] {
                assert!(
                    close(a, b, 0.01, 1e-6),
                    "#{i} {r:?}: J {a} vs {b}\n{c:?}\n{g:?}"
                );
                worst_j = worst_j.max((a - b).abs() / a.abs().max(1e-6));
            }
            worst_e = worst_e.max((c.energy_ratio - g.energy_ratio).abs() / c.energy_ratio);
        }
    }
    eprintln!(
        "{unstable} of 256 unstable on both; worst J difference {worst_j:.2e}, energy ratio \
         {worst_e:.2e}"
    );
    // The draw has both outcomes, so the flags are compared on both.
    assert!(unstable > 10 && unstable < 246, "{unstable}");
    record_gpu(
        &format!("{} ({})", ctx.info().name, ctx.info().driver),
        Check {
            id: "gpu-f32-piezo-beam",
            claim: "piezo beam WGSL kernel in f32, 256 random (patch position, gain, delay, law, \
                    saturation) rollouts of 2 s; stability flags equal, divergence within 5 steps",
            against: "the CPU piezo batch runner (f64) on the same rollouts",
            test: "tests/gpu_piezo.rs piezo_kernel_gpu_vs_cpu",
            gap: "largest |ΔJ| / max(|J|, 1e-6) over J1 and J2",
            measured: worst_j,
            bound: 0.01,
        },
    );
}

/// Splitting with forced-small limits (chunks of 37 rollouts, one dispatch per submission,
/// a small buffer limit) gives identical results.
#[test]
fn piezo_splitting_is_exact() {
    let Some(mut ctx) = context() else { return };
    let table = table();
    let rs = random_rollouts(&table, 100, 7);
    let steps = 2_500;
    let whole: Vec<Metrics> = run_gpu(&ctx, &table, &rs, steps, &|_| {}).unwrap();
    ctx.set_limits(SplitLimits {
        max_buffer_bytes: 40 * 4 * 60,
        max_workgroups: 1,
        max_rollouts: 37,
        dispatches_per_submit: 1,
    });
    let chunks = std::sync::atomic::AtomicUsize::new(0);
    let split = run_gpu(&ctx, &table, &rs, steps, &|_| {
        chunks.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    })
    .unwrap();
    assert!(chunks.into_inner() >= 3);
    assert_eq!(whole, split);
}

/// The sweep end to end on a small grid (13 positions × 15 gains × 3 delays of 2 s): the CLI
/// dispatches the piezo file and writes every output; the CPU and GPU runs agree on every
/// stable flag and on the best point.
#[test]
fn small_piezo_sweep_cpu_and_gpu_agree() {
    use flexarm::batch::gpu::Backend;
    use flexarm::piezo::batch::sweep::{PiezoSweep, RunOptions, run};
    let dir = std::env::temp_dir().join(format!("flexarm_gpu_piezo_{}", std::process::id()));
    let file = write_small_piezo_sweep(&dir, "sweep_piezo_small.toml", 40, 0.3, 15, 3, 2.0);
    // The CLI on the CPU.
    let out_cli = dir.join("cli");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args([
            "sweep",
            file.to_str().unwrap(),
            "--backend",
            "cpu",
            "--quiet",
            "--force",
        ])
        .arg("--out")
        .arg(&out_cli)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("585 of 585 rollouts (complete) on cpu") && stdout.contains("best J1"),
        "{stdout}"
    );
    for f in [
        "results.csv",
        "summary.json",
        "j1_delay_0.png",
        "j1_delay_2.png",
        "best_placement.png",
        "stability_map.png",
    ] {
        assert!(out_cli.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(out_cli.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 586);
    // --resume on a complete run has nothing left to run and leaves results.csv as it was.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args([
            "sweep",
            file.to_str().unwrap(),
            "--backend",
            "cpu",
            "--quiet",
            "--resume",
        ])
        .arg("--out")
        .arg(&out_cli)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && stdout.contains("ran 0"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(out_cli.join("results.csv")).unwrap(),
        csv
    );
    let Some(_) = context() else { return };
    let sweep = PiezoSweep::load(&file).unwrap();
    let opts = |b: Backend, name: &str| RunOptions {
        out: dir.join(name),
        backend: b,
        force: true,
        ..Default::default()
    };
    let cpu = run(&sweep, &opts(Backend::Cpu, "cpu")).unwrap();
    let gpu = run(&sweep, &opts(Backend::Gpu, "gpu")).unwrap();
    assert_eq!(cpu.backend, "cpu");
    assert_ne!(gpu.backend, "cpu");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("gpu/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["backend"].as_str().unwrap(), gpu.backend);
    assert!(summary["wall_time_s"].as_f64().unwrap() > 0.0);
    let flips = cpu
        .metrics
        .iter()
        .zip(&gpu.metrics)
        .filter(|(a, b)| a.stable != b.stable)
        .count();
    assert_eq!(flips, 0);
    assert!(cpu.best.is_some());
    assert_eq!(cpu.best, gpu.best);
    let b = cpu.best.unwrap();
    let (a, g) = (cpu.metrics[b].j1, gpu.metrics[b].j1);
    assert!((a - g).abs() < 0.01 * a, "{a} vs {g}");
    // Two GPU shards merged: the one-go GPU run's results.csv byte for byte (the kernel's
    // results do not depend on how the batch is split). Two more runs of the same kernel
    // shape: compiled once per process by Mesa's cache, ≈ 1 s each here.
    let mut dirs = Vec::new();
    for i in 0..2 {
        let mut o = opts(Backend::Gpu, &format!("gpu_s{i}"));
        o.shard = Some(flexarm::batch::sweep::Shard { index: i, count: 2 });
        assert!(run(&sweep, &o).unwrap().complete);
        dirs.push(dir.join(format!("gpu_s{i}")));
    }
    let m = flexarm::piezo::batch::sweep::merge(&dirs, &dir.join("gpu_merged")).unwrap();
    assert!(m.complete);
    assert_eq!(
        std::fs::read_to_string(dir.join("gpu_merged/results.csv")).unwrap(),
        std::fs::read_to_string(dir.join("gpu/results.csv")).unwrap()
    );
}

/// A Monte Carlo piezo sweep (13 positions × 15 gains × 2 delays × 4 plants of 2 s, damping
/// and d31 uncertain) on the GPU: each plant's modal tables go to the device in one table,
/// and the GPU agrees with the CPU on every row's stable flag, on every grid point's robust
/// stability and on the robust best point; the CLI prints the plants and the robust value.
#[test]
fn monte_carlo_piezo_sweep_cpu_and_gpu_agree() {
    use flexarm::batch::gpu::Backend;
    use flexarm::piezo::batch::sweep::{PiezoSweep, RunOptions, run};
    let dir = std::env::temp_dir().join(format!("flexarm_gpu_piezo_mc_{}", std::process::id()));
    let file = write_small_piezo_sweep(&dir, "sweep_piezo_mc.toml", 40, 0.3, 15, 2, 2.0);
    let text = std::fs::read_to_string(&file).unwrap();
    std::fs::write(
        &file,
        format!(
            "{text}\n[monte_carlo]\nsamples = 4\nseed = 11\nzeta = {{ uniform = [0.005, 0.02] }}\n\
             \"patch.d31_m_per_v\" = {{ uniform_scale = [0.8, 1.2] }}\n"
        ),
    )
    .unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args([
            "sweep",
            file.to_str().unwrap(),
            "--backend",
            "cpu",
            "--quiet",
            "--force",
        ])
        .arg("--out")
        .arg(dir.join("cli"))
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("× 4 plants = 1560 rollouts")
            && stdout.contains("1560 of 1560 rollouts (complete)")
            && stdout.contains("worst over 4 plants"),
        "{stdout}\n{stderr}"
    );
    let Some(_) = context() else { return };
    let sweep = PiezoSweep::load(&file).unwrap();
    let opts = |b: Backend, name: &str| RunOptions {
        out: dir.join(name),
        backend: b,
        force: true,
        ..Default::default()
    };
    let cpu = run(&sweep, &opts(Backend::Cpu, "cpu")).unwrap();
    let gpu = run(&sweep, &opts(Backend::Gpu, "gpu")).unwrap();
    assert_ne!(gpu.backend, "cpu");
    let rows = |name: &str| -> Vec<(String, f64)> {
        let mut r = csv::Reader::from_path(dir.join(name).join("results.csv")).unwrap();
        let h = r.headers().unwrap().clone();
        let (cs, cj) = (
            h.iter().position(|x| x == "stable").unwrap(),
            h.iter().position(|x| x == "j1").unwrap(),
        );
        r.records()
            .map(|x| {
                let x = x.unwrap();
                (x[cs].to_string(), x[cj].parse().unwrap())
            })
            .collect()
    };
    let (rc, rg) = (rows("cpu"), rows("gpu"));
    assert_eq!(rc.len(), 1560);
    let flips = rc.iter().zip(&rg).filter(|(a, b)| a.0 != b.0).count();
    assert_eq!(flips, 0);
    for (a, b) in cpu.metrics.iter().zip(&gpu.metrics) {
        assert_eq!(a.stable, b.stable);
    }
    assert!(cpu.best.is_some());
    assert_eq!(cpu.best, gpu.best);
    let b = cpu.best.unwrap();
    let (a, g) = (cpu.metrics[b].j1, gpu.metrics[b].j1);
    assert!((a - g).abs() < 0.01 * a, "{a} vs {g}");
}
