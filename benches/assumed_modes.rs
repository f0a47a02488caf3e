//! Flexible links: simulated steps per second of the TFLFJ (thesis app.II, 8 DOF with 2 modes per
//! link) assumed-modes rollout through the compiled core, RK4 at Δt = 1e-4 s, with the
//! floating-frame FE reference (10 Hermite elements per link, the thesis' mesh) in the same
//! group for the ratio: the FE arm needs Δt ≤ 4.8e-5 s for RK4 stability, so each of its
//! 1e-4 s steps is 4 sub-steps of 2.5e-5 s. Throughput in elements/s = (1e-4 s) steps/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use flexarm::dynamics::beam::{FfrArm, FfrArmSpec};
use flexarm::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator};
use flexarm::model::urdf;
use std::hint::black_box;
use std::sync::Arc;

const STEPS: usize = 2_000;

fn tflfj(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/tflfj.urdf");
    let model = urdf::load_file(std::path::Path::new(path)).unwrap();
    let mut g = c.benchmark_group("tflfj_pulse_rk4_1e-4");
    g.throughput(Throughput::Elements(STEPS as u64));
    let tau = |k: usize| {
        let t = k as f64 * 1e-4;
        let s = (std::f64::consts::PI * t / 0.5).sin().powi(2);
        [0.4 * s, 0.15 * s]
    };
    for modes in [2, 3] {
        let m = model.with_flexible_edited(|_, f| f.modes = modes);
        let mut sim = Simulator::from_dynamics(
            Dynamics::new(Arc::new(m), RotorCoupling::Thesis).unwrap(),
            Integrator::Rk4,
            1e-4,
        );
        let init = sim.rest_state();
        g.bench_function(format!("assumed_modes_{modes}_per_link"), |b| {
            b.iter(|| {
                let mut s = init.clone();
                for k in 0..STEPS {
                    sim.step(&mut s, black_box(&tau(k)));
                }
                black_box(s.x[0])
            })
        });
    }
    let init = FfrArm::new(FfrArmSpec::tflfj(10)).unwrap();
    g.bench_function("fe_ffr_10_elements_4_substeps", |b| {
        b.iter(|| {
            let mut arm = init.clone();
            for k in 0..STEPS {
                let t = tau(k);
                for _ in 0..4 {
                    arm.step(2.5e-5, black_box(&t));
                }
            }
            black_box(arm.tip_position())
        })
    });
    g.finish();
}

criterion_group!(benches, tflfj);
criterion_main!(benches);
