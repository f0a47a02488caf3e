//! The rapier driver allocates nothing of its own per step: a counting global allocator (per
//! thread) around `ArmDriver::pre_step` / `post_step` and the divergence check of
//! `RapierPlant::advance` (rapier's own `step` allocates — its LU factorizations — and is not
//! counted). The one allocation per step left is rapier's: any mutable access to a body
//! (`bodies[h]`, `get_mut`) records it in the set's modified-body list, which `step` takes
//! (`std::mem::take`), so the first access after a step grows a fresh list — measured here
//! against a bare `get_mut` per step.
#![cfg(any(feature = "rapier", feature = "rapier-f64"))]

use flexarm::model::urdf;
use flexarm::rapier::RapierPlant;
use std::path::Path;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocs;

/// Allocations inside the driver over `steps` steps after a 10-step warm-up, for the TRLFJ
/// (two compliant LuGre joints) at `dt` with spring stiffness × `stiff`.
fn driver_allocations(dt: f64, stiff: f64, steps: usize) -> usize {
    let m = urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/trlfj.urdf"))
        .unwrap()
        .with_joints_edited(|_, j| {
            if let Some(c) = j.compliance.as_mut() {
                c.stiffness *= stiff;
            }
        });
    let mut p = RapierPlant::new(&m, dt).unwrap();
    let mut counted = 0;
    for k in 0..steps + 10 {
        let tau = [1.5 * (k as f64 * 1e-3).sin(), 0.5];
        p.driver.set_torques(&tau);
        let w = &mut p.world;
        let a0 = allocs();
        p.driver.pre_step(
            &mut w.bodies,
            &mut w.multibody_joints,
            &w.integration_parameters,
        );
        let a1 = allocs();
        w.step();
        let a2 = allocs();
        p.driver.post_step(
            &mut w.bodies,
            &mut w.multibody_joints,
            &w.integration_parameters,
        );
        assert!(p.driver.diverged(&w.multibody_joints).is_none());
        let a3 = allocs();
        if k >= 10 {
            counted += (a1 - a0) + (a3 - a2);
        }
    }
    counted
}

/// Allocations of one bare mutable body access per step (rapier's modification tracking).
fn touch_allocations(dt: f64, steps: usize) -> usize {
    let m =
        urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/trlfj.urdf")).unwrap();
    let mut p = RapierPlant::new(&m, dt).unwrap();
    let h = p.driver.arm.joints[0].link_body;
    let mut counted = 0;
    for k in 0..steps + 10 {
        let w = &mut p.world;
        let a0 = allocs();
        let _ = w.bodies.get_mut(h);
        let a1 = allocs();
        w.step();
        if k >= 10 {
            counted += a1 - a0;
        }
    }
    counted
}

#[test]
fn the_driver_allocates_nothing_per_step() {
    let n = driver_allocations(1e-4, 1.0, 5_000);
    let touch = touch_allocations(1e-4, 5_000);
    println!(
        "allocations over 5 000 steps at Δt = 1e-4 s: pre_step/post_step {n}, one bare body \
         access per step {touch}"
    );
    assert_eq!(touch, 5_000, "rapier's modification tracking changed");
    assert_eq!(n, touch);
}
