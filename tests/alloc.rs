//! Zero heap allocations per step in steady state (batch engine, part 1): a counting global
//! allocator (per thread, so parallel tests do not disturb each other) around the closed-loop
//! TRLFJ swarm + LuGre rollout and the open-loop rollout of every rotor-coupling variant.

use flexarm::control::plant::{NativePlant, SensedPlant};
use flexarm::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator, StepReport};
use flexarm::model::urdf;
use flexarm::scenario::Scenario;
use flexarm::scenario::runner::{self, Recording, Rollout, RunOptions};
use std::path::Path;
use std::sync::Arc;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocs;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Allocations during control periods 2 … end of a scenario's rollout (period 1 is the
/// warm-up: the first measurement starts the sensor filters).
fn closed_loop_allocations(file: &str, record: Recording) -> (usize, usize) {
    let sc = Scenario::load(root().join(file)).unwrap();
    let controller = runner::build_controller(&sc).unwrap();
    let sim = runner::build_simulator(&sc);
    let st = runner::initial_state(&sc, &sim);
    let mut plant = SensedPlant::new(NativePlant::new(sim, st), runner::sensor_options(&sc));
    let opts = RunOptions {
        progress: false,
        record,
        no_histories: false,
    };
    let mut r = Rollout::new(&sc, &mut plant, &controller, opts);
    assert!(r.period());
    let before = allocs();
    let mut periods = 1;
    while r.period() {
        periods += 1;
    }
    let n = allocs() - before;
    let res = r.finish(
        runner::BackendInfo {
            backend: "native".into(),
            rotor_coupling: "full".into(),
            integrator: "rk4".into(),
        },
        0.0,
    );
    assert!(res.summary.stable, "{file}: {:?}", res.summary.unstable);
    (n, periods)
}

#[test]
fn the_counter_counts() {
    let before = allocs();
    let v = std::hint::black_box(vec![1.0f64; 16]);
    assert_eq!(allocs() - before, 1, "{v:?}");
}

#[test]
fn closed_loop_swarm_lugre_rollout_allocates_nothing_per_step() {
    // The realistic plant: 1 kHz sampled control, encoders, velocity filter, two LuGre joints,
    // swarm gains (with their histories recorded) and LuGre-PD; 10 integration steps per period.
    for record in [Recording::Off, Recording::Scenario] {
        let (n, periods) = closed_loop_allocations("scenarios/trlfj_swarm.toml", record);
        println!("swarm, {record:?}: {n} allocations over {periods} control periods");
        assert_eq!(n, 0, "{record:?}: {n} allocations over {periods} periods");
    }
    let (n, periods) = closed_loop_allocations("scenarios/trlfj_composite.toml", Recording::Off);
    assert_eq!(n, 0, "composite: {n} allocations over {periods} periods");
}

#[test]
fn open_loop_steps_allocate_nothing_for_every_variant() {
    let appii = urdf::load_file(&root().join("urdf/trlfj_appII.urdf")).unwrap();
    let trlfj = urdf::load_file(&root().join("urdf/trlfj.urdf")).unwrap();
    let puma = urdf::load_file(&root().join("urdf/puma560_flex.urdf"))
        .unwrap()
        .with_gravity(nalgebra::Vector3::new(0.0, 0.0, -9.81));
    let tflfj = urdf::load_file(&root().join("urdf/tflfj.urdf")).unwrap();
    let cases = [
        (
            "TFLFJ thesis (assumed modes)",
            tflfj.clone(),
            RotorCoupling::Thesis,
            Integrator::Rk4,
        ),
        (
            "TFLFJ reduced (assumed modes)",
            tflfj,
            RotorCoupling::Reduced,
            Integrator::Rk4,
        ),
        (
            "app.II reduced",
            appii.clone(),
            RotorCoupling::Reduced,
            Integrator::Rk4,
        ),
        (
            "app.II full",
            appii.clone(),
            RotorCoupling::Full,
            Integrator::Rk4,
        ),
        (
            "app.II thesis",
            appii.clone(),
            RotorCoupling::Thesis,
            Integrator::Rk4,
        ),
        (
            "app.II full, semi-implicit",
            appii,
            RotorCoupling::Full,
            Integrator::SemiImplicitEuler,
        ),
        (
            "TRLFJ full, LuGre",
            trlfj,
            RotorCoupling::Full,
            Integrator::Rk4,
        ),
        (
            "PUMA 560 full (tree)",
            puma.clone(),
            RotorCoupling::Full,
            Integrator::Rk4,
        ),
        (
            "PUMA 560 reduced (tree)",
            puma,
            RotorCoupling::Reduced,
            Integrator::Rk4,
        ),
    ];
    for (name, m, v, integ) in cases {
        let n = m.n_links();
        let tau: Vec<f64> = (0..n).map(|i| 0.3 / (1.0 + i as f64)).collect();
        let mut sim = Simulator::from_dynamics(Dynamics::new(Arc::new(m), v).unwrap(), integ, 1e-4);
        let mut st = sim.rest_state();
        assert_eq!(sim.step(&mut st, &tau), StepReport::Ok);
        let before = allocs();
        for _ in 0..2000 {
            assert_eq!(sim.step(&mut st, &tau), StepReport::Ok, "{name}");
        }
        let a = allocs() - before;
        assert_eq!(a, 0, "{name}: {a} allocations in 2000 steps");
    }
}

/// The piezo FE transient (`piezo::control::simulate`): the allocations of a run do not grow
/// with its number of steps (all buffers, records included, are sized before the time loop), for
/// every law, delayed and saturated, through the hub manoeuvre and its lock.
#[test]
fn piezo_simulate_allocations_do_not_grow_with_steps() {
    use flexarm::piezo::control::{
        ControlLaw, Initial, Manoeuvre, PiezoControl, RunSpec, simulate,
    };
    use flexarm::piezo::{FlpFile, PiezoBeam, Sensor};
    let f = FlpFile::builtin();
    let pb = PiezoBeam::new(
        f.beam,
        f.patch,
        f.hub_mount(),
        20,
        0.0,
        Sensor::PatchAverage,
    )
    .unwrap();
    let mv = Manoeuvre::bang_bang(&pb, 0.8, 0.2).unwrap();
    for law in [
        ControlLaw::Proportional { k_c: 4e5 },
        ControlLaw::StrainRate { k_r: 100.0 },
        ControlLaw::Ppf {
            g: 1e6,
            omega_f: 80.0,
            zeta_f: 0.3,
        },
    ] {
        for delay_s in [0.0, 1e-3] {
            let ctl = PiezoControl {
                law,
                delay_s,
                v_max: 100.0,
            };
            let count = |duration_s: f64| {
                let spec = RunSpec {
                    dt_s: 1e-4,
                    duration_s,
                    zeta: 0.01,
                    initial: Initial::Rest,
                    manoeuvre: Some(mv),
                };
                let before = allocs();
                let r = simulate(&pb, &ctl, &spec, None).unwrap();
                let a = allocs() - before;
                assert!(r.diverged_at_s.is_none() && r.lock_index.is_some());
                a
            };
            let (short, long) = (count(0.3), count(0.6));
            assert_eq!(
                short, long,
                "{law:?} τ {delay_s}: {short} vs {long} allocations"
            );
        }
    }
}
