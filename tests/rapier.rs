//! The rapier backend against flexarm's native model.
#![cfg(any(feature = "f32", feature = "f64"))]

use flexarm::control::Plant;
use flexarm::control::plant::NativePlant;
use flexarm::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator};
use flexarm::model::{Model, urdf};
use flexarm::rapier::{RapierPlant, Real};
use std::path::Path;
use std::sync::Arc;

fn load(rel: &str) -> Model {
    urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap()
}

/// Max |Δq| (link) and |Δθ| (motor) between rapier and the native `full` model over `t_end`.
fn compare(model: &Model, tau: &[f64], dt: f64, t_end: f64) -> (f64, f64) {
    let d = Dynamics::new(Arc::new(model.clone()), RotorCoupling::Full).unwrap();
    let sim = Simulator::new(d, Integrator::Rk4, dt);
    let st = sim.rest_state();
    let mut native = NativePlant::new(sim, st);
    let mut rap = RapierPlant::new(model, dt).unwrap();
    native.apply(tau);
    rap.apply(tau);
    let (mut el, mut em) = (0.0f64, 0.0f64);
    let per = (1e-3 / dt).round();
    for _ in 0..(t_end * 1e3).round() as usize {
        native.advance(per * dt).unwrap();
        rap.advance(per * dt).unwrap();
        let (a, b) = (native.truth(), rap.truth());
        for j in 0..a.q_link.len() {
            el = el.max((a.q_link[j] - b.q_link[j]).abs());
            em = em.max((a.q_motor[j] - b.q_motor[j]).abs());
        }
    }
    (el, em)
}

/// Tolerance of the open-loop comparison: 1e-3 rad in f64 (the bound; measured
/// ≈ 1.7e-4, the O(Δt) error of rapier's semi-implicit integrator); in f32 the same bound
/// holds because the integrator error dominates f32 rounding (≈ 1e-7 × 2e4 steps ≈ 2e-3 at worst,
/// measured ≈ 1.7e-4) — 2e-3 is stated as the f32 tolerance.
fn tolerance() -> f64 {
    if std::mem::size_of::<Real>() == 8 {
        1e-3
    } else {
        2e-3
    }
}

#[test]
fn open_loop_app_ii_matches_the_native_full_model() {
    let m = load("urdf/trlfj_appII.urdf");
    let (el, em) = compare(&m, &[0.3, 0.1], 1e-4, 2.0);
    println!(
        "rapier ({} bytes Real) vs native full, app.II open loop 2 s: max |Δq| = {el:.3e}, max |Δθ| = {em:.3e} rad",
        std::mem::size_of::<Real>()
    );
    assert!(el < tolerance() && em < tolerance(), "{el} {em}");
}

#[test]
fn geared_rotors_match_the_native_full_model() {
    // The TRLFJ without friction: N = 80 / 100, coupling J/N on the carrier.
    let m = load("urdf/trlfj.urdf").with_joints_edited(|_, j| j.friction = None);
    let (el, em) = compare(&m, &[0.4, 0.1], 1e-4, 2.0);
    println!(
        "rapier vs native full, TRLFJ geared open loop 2 s: max |Δq| = {el:.3e}, max |Δθ| = {em:.3e} rad"
    );
    assert!(el < tolerance() && em < tolerance(), "{el} {em}");
}
