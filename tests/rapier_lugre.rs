//! The rapier backend's LuGre rows against the native implicit LuGre law on a single rotor, the
//! host's forces, and the reported friction torques.
#![cfg(any(feature = "rapier", feature = "rapier-f64"))]

use flexarm::control::Plant;
use flexarm::control::plant::NativePlant;
use flexarm::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator};
use flexarm::friction::{Branch, FrictionKind, FrictionSpec};
use flexarm::model::{Model, urdf};
use flexarm::rapier::{RapierPlant, Real};
use std::path::Path;
use std::sync::Arc;

/// f64 → the engine's scalar (a no-op in the f64 build).
#[allow(clippy::unnecessary_cast)]
fn real(x: f64) -> Real {
    x as Real
}

fn is_f64() -> bool {
    std::mem::size_of::<Real>() == 8
}

/// The SRLFJ as one rigid rotor + link (J ≈ 0.22 kg·m² about a vertical axis, no gravity
/// torque) with the friction `spec`: the LuGre row then acts on the joint angle directly.
fn rotor(spec: Option<FrictionSpec>) -> Model {
    urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/srlfj.urdf"))
        .unwrap()
        .with_joints_edited(|_, j| {
            j.compliance = None;
            j.friction = spec;
        })
}

fn lugre(sigma0: f64, sigma1: f64, br: Branch, end: Option<f64>) -> FrictionSpec {
    FrictionSpec {
        kind: FrictionKind::Lugre,
        positive: br,
        negative: Branch {
            stiction: br.stiction * 1.1,
            coulomb: br.coulomb * 1.05,
            ..br
        },
        sigma0,
        sigma1,
        stiction_end: end.map(|e| (e, e * 1.1)),
    }
}

/// Torque profiles through stick, breakaway, sliding, reversal and rest, scaled by the
/// breakaway level `s` (N·m), as functions of t (s).
fn profile(kind: usize, s: f64, t: f64) -> f64 {
    match kind {
        // Ramp to 1.6 s by 0.5 s, hold, ramp through zero to −1.6 s by 1.2 s, release at 1.5 s.
        0 => {
            if t < 0.5 {
                1.6 * s * t / 0.5
            } else if t < 0.8 {
                1.6 * s
            } else if t < 1.2 {
                1.6 * s - 3.2 * s * (t - 0.8) / 0.4
            } else if t < 1.5 {
                -1.6 * s
            } else {
                0.0
            }
        }
        // A 1.5 Hz sine of amplitude 1.4 s faded out by 1.6 s (repeated stick–slip reversals).
        _ => {
            let fade = (1.0 - t / 1.6).max(0.0);
            1.4 * s * fade * (2.0 * std::f64::consts::PI * 1.5 * t).sin()
        }
    }
}

/// Max and final |Δθ| (rad) between rapier and the native model (RK4, implicit LuGre step)
/// over 2 s at `dt`, the torque updated every step; also the largest |θ| of the native run.
fn compare(m: &Model, kind: usize, dt: f64) -> (f64, f64, f64) {
    let s = m.joints[0]
        .friction
        .map_or(1.0, |f| f.breakaway_level(1.0).max(f.positive.coulomb));
    let d = Dynamics::new(Arc::new(m.clone()), RotorCoupling::Full).unwrap();
    let sim = Simulator::from_dynamics(d, Integrator::Rk4, dt);
    let st = sim.rest_state();
    let mut native = NativePlant::new(sim, st);
    let mut rap = RapierPlant::new(m, dt).unwrap();
    let (mut worst, mut range) = (0.0f64, 0.0f64);
    let steps = (2.0 / dt).round() as usize;
    let mut last = 0.0;
    for k in 0..steps {
        let tau = [profile(kind, s, k as f64 * dt)];
        native.apply(&tau);
        rap.apply(&tau);
        native.advance(dt).unwrap();
        rap.advance(dt).unwrap();
        let (a, b) = (native.truth().q_link[0], rap.truth().q_link[0]);
        last = (a - b).abs();
        worst = worst.max(last);
        range = range.max(a.abs());
    }
    (worst, last, range)
}

/// The friction shapes of the comparison: rising friction (the SRLFJ preset, stiction below
/// Coulomb), a classic Stribeck dip (stiction 1.6 × Coulomb), a narrow dip with start/end
/// stiction, and for each several bristle stiffnesses and dampings.
fn cases() -> Vec<(&'static str, FrictionSpec)> {
    let rising = Branch {
        stiction: 0.778,
        coulomb: 1.57,
        stribeck_velocity: 0.19,
        viscous: 3.26,
    };
    let dip = Branch {
        stiction: 1.2,
        coulomb: 0.75,
        stribeck_velocity: 0.1,
        viscous: 0.8,
    };
    let narrow = Branch {
        stiction: 1.0,
        coulomb: 0.6,
        stribeck_velocity: 0.02,
        viscous: 1.5,
    };
    vec![
        ("rising, σ0 1e4, σ1 0", lugre(1e4, 0.0, rising, None)),
        ("rising, σ0 1e5, σ1 60", lugre(1e5, 60.0, rising, None)),
        ("dip, σ0 3e4, σ1 160", lugre(3e4, 160.0, dip, None)),
        ("dip, σ0 1e5, σ1 300", lugre(1e5, 300.0, dip, None)),
        (
            "narrow dip, end stiction, σ0 2e4, σ1 20",
            lugre(2e4, 20.0, narrow, Some(0.7)),
        ),
    ]
}

#[test]
fn single_rotor_rapier_follows_the_native_lugre_law_through_stick_slip_and_reversal() {
    let dt = 1e-4;
    let (mut worst, mut worst_final) = (0.0f64, 0.0f64);
    for (name, spec) in cases() {
        for kind in 0..2 {
            let m = rotor(Some(spec));
            let (max, fin, range) = compare(&m, kind, dt);
            println!(
                "{} bytes Real, {name}, profile {kind}: max |Δθ| {max:.2e}, final {fin:.2e} rad (native |θ| up to {range:.2})",
                std::mem::size_of::<Real>()
            );
            // The profiles must actually slide (not just pre-slide).
            // (50× the pre-sliding range τ/σ0 of the softest bristles.)
            assert!(range > 0.01, "{name}: no gross sliding ({range})");
            worst = worst.max(max);
            worst_final = worst_final.max(fin);
        }
    }
    println!("worst: max |Δθ| {worst:.2e}, final {worst_final:.2e} rad");
    // The bounds, in both precisions.
    assert!(worst <= 1e-3, "max |Δθ| = {worst}");
    assert!(worst_final <= 5e-4, "final |Δθ| = {worst_final}");
}

#[test]
fn single_rotor_gap_shrinks_with_the_step() {
    // f64 only: in f32 the rounding of 1e5 steps is of the size of the f64 gap at the finer
    // step.
    if !is_f64() {
        return;
    }
    for (name, spec) in cases().into_iter().step_by(2) {
        let m = rotor(Some(spec));
        let (coarse, _, _) = compare(&m, 0, 1e-4);
        let (fine, _, _) = compare(&m, 0, 2.5e-5);
        println!("{name}: max |Δθ| {coarse:.2e} at 1e-4 s, {fine:.2e} at 2.5e-5 s");
        // First order (rapier's semi-implicit Euler): ≈ 4× smaller; asked: at least 2×.
        assert!(fine < 0.5 * coarse, "{name}: {coarse} → {fine}");
    }
}

#[test]
fn presliding_displacement_matches_the_native_model_within_one_percent() {
    // A torque ramped to 40 % of breakaway and held: pure pre-sliding (bristle deflection).
    let dt = 1e-4;
    for (name, spec) in cases() {
        let m = rotor(Some(spec));
        let d = Dynamics::new(Arc::new(m.clone()), RotorCoupling::Full).unwrap();
        let sim = Simulator::from_dynamics(d, Integrator::Rk4, dt);
        let st = sim.rest_state();
        let mut native = NativePlant::new(sim, st);
        let mut rap = RapierPlant::new(&m, dt).unwrap();
        let level = 0.4 * spec.breakaway_level(1.0).min(spec.positive.coulomb);
        // Ramp over 0.3 s, hold to 1 s; the displacement is the mean over the last 0.5 s (the
        // undamped bristles of σ1 = 0 ring about it).
        let (mut a, mut b) = (0.0, 0.0);
        for k in 0..10_000 {
            let tau = [level * (k as f64 / 3000.0).min(1.0)];
            native.apply(&tau);
            rap.apply(&tau);
            native.advance(dt).unwrap();
            rap.advance(dt).unwrap();
            if k >= 5_000 {
                a += native.truth().q_link[0] / 5_000.0;
                b += rap.truth().q_link[0] / 5_000.0;
            }
        }
        let rel = (b - a).abs() / a.abs();
        println!(
            "{name}: pre-sliding θ native {a:.4e}, rapier {b:.4e} rad (rel {rel:.2e}; τ/σ0 = {:.4e})",
            level / spec.sigma0
        );
        assert!(
            a > 0.0 && a < 10.0 * level / spec.sigma0,
            "not pre-sliding: {a}"
        );
        assert!(rel < 0.01, "{name}: {rel}");
    }
}

#[test]
fn a_host_force_on_a_link_survives_the_step() {
    use flexarm::rapier::engine::prelude::*;
    // A frictionless rigid rotor: a host torque T about the joint axis on the link body is the
    // same generalized force as a motor torque T. Run A drives with the motor, run B only with
    // a host torque added once before the first step: if the driver wiped it, B would stop
    // accelerating after one step.
    let m = rotor(None);
    let dt = 1e-3;
    let torque = 0.25;
    let mut a = RapierPlant::new(&m, dt).unwrap();
    a.apply(&[torque]);
    let mut b = RapierPlant::new(&m, dt).unwrap();
    b.apply(&[0.0]);
    let jh = b.driver.arm.joints[0].clone();
    let axis = {
        let ax = jh.axis;
        let rot = *b.world.bodies[jh.link_body].rotation();
        rot * Vector::new(real(ax.x), real(ax.y), real(ax.z))
    };
    let host = axis * real(torque);
    b.world.bodies[jh.link_body].add_torque(host, true);
    for _ in 0..500 {
        a.advance(dt).unwrap();
        b.advance(dt).unwrap();
        let kept = b.world.bodies[jh.link_body].user_torque();
        assert_eq!(kept, host, "the host torque changed");
    }
    let (qa, qb) = (a.truth().q_link[0], b.truth().q_link[0]);
    // ½ (T/J) t² with J ≈ 0.22 kg·m²: ≈ 0.14 rad after 0.5 s.
    println!("motor torque: q = {qa:.6e}; host torque: q = {qb:.6e} rad");
    assert!(qa > 0.1);
    // Same generalized force, applied through the same body torque accumulator: equal to
    // rounding (f32: relative 1e-6 per step over 500 steps).
    assert!((qa - qb).abs() <= 1e-5 * qa, "{qa} vs {qb}");
}

#[test]
fn reported_friction_torques_are_the_applied_ones() {
    // LuGre: in steady sliding under a constant torque T the friction equals T; held below
    // breakaway it equals T too (static). Coulomb + viscous: the same.
    let lug = lugre(
        1e5,
        60.0,
        Branch {
            stiction: 0.778,
            coulomb: 1.57,
            stribeck_velocity: 0.19,
            viscous: 3.26,
        },
        None,
    );
    let cv = FrictionSpec::coulomb_viscous(0.8, 0.5);
    let dt = 1e-3;
    for (name, spec, stick, slide) in [("lugre", lug, 0.5, 3.0), ("coulomb_viscous", cv, 0.5, 1.5)]
    {
        let m = rotor(Some(spec));
        for tau in [stick, slide, -slide] {
            let mut p = RapierPlant::new(&m, dt).unwrap();
            p.apply(&[tau]);
            // 10 s: ≥ 20 time constants J/c_m of the sliding motion.
            p.advance(10.0).unwrap();
            let f = p.friction_torques()[0];
            let v = p.truth().v_link[0];
            println!("{name}: τ = {tau}: friction {f:.6} N·m at v = {v:.4e} rad/s");
            // Steady state (acceleration ≈ 0): friction = applied torque (1e-4 relative:
            // the residual acceleration after the settling time; f32 rounding is below).
            assert!(
                (f - tau).abs() < 1e-4 * tau.abs().max(1.0),
                "{name} {tau}: {f}"
            );
        }
    }
}

#[test]
fn rapier_backend_starts_from_the_initial_state_and_refuses_rk4() {
    use flexarm::scenario::{Backend, Scenario, runner};
    let mut sc = Scenario::builtin();
    let names: Vec<String> = sc.model.joints.iter().map(|j| j.name.clone()).collect();
    sc.spec.initial.q_link.insert(names[0].clone(), 0.3);
    sc.spec.initial.q_motor.insert(names[0].clone(), 0.31);
    sc.spec.initial.v_link.insert(names[1].clone(), -0.5);
    let native = runner::run(&sc, runner::RunOptions::default()).unwrap();
    sc.spec.simulation.backend = Backend::Rapier;
    sc.spec.simulation.integrator = None;
    let rap = runner::run(&sc, runner::RunOptions::default()).unwrap();
    assert!(rap.summary.stable);
    assert_eq!(rap.series.t[0], 0.0);
    // The first recorded sample is the initial state (f32: rounding of the stored angle).
    assert!((rap.series.q_link[0][0] - 0.3).abs() < 1e-6);
    assert!((rap.series.q_motor[0][0] - 0.31).abs() < 1e-6);
    assert!((rap.series.v_link[1][0] + 0.5).abs() < 1e-6);
    let last = native.series.t.len() - 1;
    for j in 0..2 {
        let d = (native.series.q_link[j][last] - rap.series.q_link[j][last]).abs();
        println!("from a non-zero initial state, joint {j}: final |Δq| = {d:.2e} rad");
        // The open-loop bound of tests/rapier.rs (f32: 2e-3).
        assert!(d < if is_f64() { 1e-3 } else { 2e-3 }, "{d}");
    }
    // rk4 set explicitly is refused on rapier, naming the key; semi-implicit Euler is taken.
    sc.spec.simulation.integrator = Some(Integrator::Rk4);
    let e = runner::run(&sc, runner::RunOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("simulation.integrator") && e.contains("rk4"),
        "{e}"
    );
    sc.spec.simulation.integrator = Some(Integrator::SemiImplicitEuler);
    let r = runner::run(&sc, runner::RunOptions::default()).unwrap();
    assert!(r.summary.integrator.contains("semi_implicit_euler"));
}

/// Not a check: a fixed workload for `valgrind --tool=callgrind` (where the plugin's time
/// goes): 20 000 steps of the TRLFJ on rapier at Δt = 1e-4 s — rigid joints without and with
/// LuGre, compliant without friction, compliant + LuGre (`FLEXARM_PROFILE=rigid | rigid_lugre
/// | compliant | full`, or `native` for the native model (RK4) on the same workload, picks
/// one; `FLEXARM_PROFILE_CHUNK` splits it into fresh plants). Run with `--ignored
/// profile_workload`.
#[test]
#[ignore]
fn profile_workload() {
    let full =
        urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/trlfj.urdf")).unwrap();
    let rigid = full.with_joints_edited(|_, j| {
        j.compliance = None;
        j.friction = None;
        j.rotor = None;
    });
    let rigid_lugre = full.with_joints_edited(|_, j| {
        j.compliance = None;
        j.rotor = None;
    });
    let compliant = full.with_joints_edited(|_, j| j.friction = None);
    let which = std::env::var("FLEXARM_PROFILE").unwrap_or_default();
    for (name, m) in [
        ("rigid", &rigid),
        ("rigid_lugre", &rigid_lugre),
        ("compliant", &compliant),
        ("full", &full),
    ] {
        if !which.is_empty() && which != name {
            continue;
        }
        // FLEXARM_PROFILE_CHUNK=k: 20 000 / k fresh plants of k steps each (k = 2000 is the
        // criterion bench's workload: the first 0.2 s from rest).
        let chunk: usize = std::env::var("FLEXARM_PROFILE_CHUNK")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(20_000);
        for _ in 0..20_000 / chunk.clamp(1, 20_000) {
            let mut p = RapierPlant::new(m, 1e-4).unwrap();
            p.apply(&[1.5, 0.5]);
            p.advance(chunk as f64 * 1e-4).unwrap();
            println!("{name}: q = {:?}", p.truth().q_link);
        }
    }
    if which.is_empty() || which == "native" {
        let d = Dynamics::new(Arc::new(full.clone()), RotorCoupling::Full).unwrap();
        let mut sim = Simulator::from_dynamics(d, Integrator::Rk4, 1e-4);
        let mut s = sim.rest_state();
        for _ in 0..20_000 {
            sim.step(&mut s, &[1.5, 0.5]);
        }
        println!("native: x = {:?}", s.x.as_slice());
    }
}

#[test]
fn substeps_keep_the_native_lugre_law() {
    // rapier's default of 4 substeps per step (what an embedding app usually runs): the rows
    // take the substep from the integration parameters; the same bounds as with one substep.
    let dt = 1e-4;
    for (name, spec) in cases().into_iter().step_by(2) {
        let m = rotor(Some(spec));
        let d = Dynamics::new(Arc::new(m.clone()), RotorCoupling::Full).unwrap();
        let sim = Simulator::from_dynamics(d, Integrator::Rk4, dt);
        let st = sim.rest_state();
        let mut native = NativePlant::new(sim, st);
        let mut rap = RapierPlant::new(&m, dt).unwrap();
        rap.world.integration_parameters.num_solver_iterations = 4;
        let s = spec.breakaway_level(1.0).max(spec.positive.coulomb);
        let mut worst: f64 = 0.0;
        for k in 0..20_000 {
            let tau = [profile(0, s, k as f64 * dt)];
            native.apply(&tau);
            rap.apply(&tau);
            native.advance(dt).unwrap();
            rap.advance(dt).unwrap();
            worst = worst.max((native.truth().q_link[0] - rap.truth().q_link[0]).abs());
        }
        println!("{name}, 4 substeps: max |Δθ| {worst:.2e} rad");
        assert!(worst <= 1e-3, "{name}: {worst}");
    }
}

#[cfg(feature = "cli")]
#[test]
fn flexarm_run_names_the_rapier_backend_in_its_header() {
    // The swarm scenario, 0.05 s, on rapier: the console header names the backend and rapier's
    // integrator, never the native default "rk4".
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/trlfj_swarm.toml"))
        .unwrap()
        .replace(
            "robot = \"../urdf/trlfj.urdf\"",
            &format!(
                "robot = {:?}",
                root.join("urdf/trlfj.urdf").display().to_string()
            ),
        )
        .replace("duration = 5", "duration = 0.05\nbackend = \"rapier\"");
    let dir = std::env::temp_dir().join(format!("flexarm-rapier-header-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("swarm_rapier.toml");
    std::fs::write(&file, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["run", file.to_str().unwrap(), "--quiet", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{err}");
    assert!(out.status.success(), "{err}");
    let header = err.lines().find(|l| l.starts_with("running")).unwrap();
    assert!(
        header.contains("rapier backend") && header.contains("semi-implicit Euler"),
        "{header}"
    );
    assert!(!header.contains("rk4"), "{header}");
    std::fs::remove_dir_all(&dir).ok();
}
