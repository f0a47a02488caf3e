//! Flexible links: steps per second of the TFLFJ (thesis app.II) finite-element FFR reference
//! (`dynamics::beam::ffr`), RK4. Criterion's throughput is in elements/s = steps/s.
//!
//! Meshes of 1, 2, 4 and 6 Hermite elements per link run at Δt = 1e-4 s (6 is the finest
//! mesh RK4 keeps stable there: max stable Δt 1.34e-4 s); 10 elements per link (the thesis'
//! mesh, max stable Δt 4.8e-5 s) runs at Δt = 2.5e-5 s, i.e. 4 steps per 1e-4 s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use flexarm::dynamics::beam::{FfrArm, FfrArmSpec};
use std::hint::black_box;

const STEPS: usize = 1_000;

fn ffr(c: &mut Criterion) {
    let mut g = c.benchmark_group("tflfj_ffr_rk4");
    g.throughput(Throughput::Elements(STEPS as u64));
    for (ne, dt) in [(1, 1e-4), (2, 1e-4), (4, 1e-4), (6, 1e-4), (10, 2.5e-5)] {
        let init = FfrArm::new(FfrArmSpec::tflfj(ne)).unwrap();
        g.bench_function(format!("{ne}_elements_per_link_dt_{dt:e}"), |b| {
            b.iter(|| {
                let mut arm = init.clone();
                for k in 0..STEPS {
                    // A smooth shoulder pulse keeps the arm moving (and the elastic dofs busy).
                    let t = k as f64 * dt;
                    arm.step(dt, black_box(&[0.3 * (1e3 * t).sin(), 0.0]));
                }
                black_box(arm.tip_position())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, ffr);
criterion_main!(benches);
