//! The piezo modal kernel on the GPU (`shaders/70_piezo.wgsl`, f32) against the CPU kernel
//! (`flexarm::piezo::batch`, f64).
//!
//! Tests that need an adapter skip, saying why, when there is none — unless
//! `FLEXARM_REQUIRE_GPU=1` (CI, with the software Vulkan device), where they fail.

use flexarm::batch::gpu::{GpuContext, SplitLimits};
use flexarm::piezo::batch::gpu::run_gpu;
use flexarm::piezo::batch::{ConfigSpec, ConfigTable, Law, Metrics, Rollout, run_cpu};
use flexarm::piezo::{FlpFile, Mount, Sensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> Option<GpuContext> {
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
        assert_eq!(c.diverged_at_s.is_some(), g.diverged_at_s.is_some(), "#{i} {r:?}");
        if let (Some(a), Some(b)) = (c.diverged_at_s, g.diverged_at_s) {
            assert!((a - b).abs() <= 5.0 * 2e-4 + 1e-12, "#{i}: diverged at {a} vs {b}");
        }
        if !c.stable {
            unstable += 1;
        }
        if c.diverged_at_s.is_none() {
            for (a, b) in [(c.j1, g.j1), (c.j2, g.j2)] {
                assert!(close(a, b, 0.01, 1e-6), "#{i} {r:?}: J {a} vs {b}\n{c:?}\n{g:?}");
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
