//! `check`'s largest stable Δt on a flexible-link arm (TFLFJ: two assumed-mode links on two
//! elastic joints): the fastest mode of the linearized coupled plant is a bending mode, found
//! by a second path (the symmetric K, M eigenproblem of `flexarm modes`), and the simulator
//! itself grows a small disturbance just above the bound and not just below it.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use flexarm::dynamics::{Integrator, RotorCoupling, StepReport};
use flexarm::scenario::{Scenario, build, checks, parse_spec};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Free vibration of the TFLFJ from a `q_motor` offset (rad), no torque, no gravity.
fn text(integrator: &str, dt: f64, offset: f64) -> String {
    format!(
        "name = \"tflfj_free\"\nrobot = \"{}\"\ntip_link = \"payload\"\n\
         [simulation]\ndt = {dt:e}\nduration = 3.0\nintegrator = \"{integrator}\"\n\
         rotor_coupling = \"thesis\"\n\
         [initial]\nq_motor = {{ shoulder = {offset:e}, elbow = {neg:e} }}\n\
         [controller]\nkind = \"open_loop\"\n",
        root().join("urdf/tflfj.urdf").display(),
        neg = -offset
    )
}

fn scenario(integrator: &str, dt: f64, offset: f64) -> Scenario {
    let spec = parse_spec(&text(integrator, dt, offset), "tflfj_free.toml").unwrap();
    let model = flexarm::model::urdf::load_file(&root().join("urdf/tflfj.urdf")).unwrap();
    Scenario::assemble(spec, "tflfj_free.toml".into(), model).unwrap()
}

/// Largest |x| over `steps` steps from the scenario's initial state, or None on divergence.
fn peak(sc: &Scenario, steps: usize) -> Option<f64> {
    let mut sim = build::build_simulator(sc);
    let mut st = build::initial_state(sc, &sim);
    let tau = vec![0.0; 2];
    let mut p = 0.0f64;
    for _ in 0..steps {
        if !matches!(sim.step(&mut st, &tau), StepReport::Ok) {
            return None;
        }
        p = p.max(st.x.iter().fold(0.0f64, |a, b| a.max(b.abs())));
    }
    Some(p)
}

#[test]
fn the_bending_mode_sets_the_limit_and_the_simulator_agrees() {
    let model = flexarm::model::urdf::load_file(&root().join("urdf/tflfj.urdf")).unwrap();
    let modes =
        flexarm::dynamics::flexible::modes_report(&model, RotorCoupling::Thesis, 4).expect("modes");
    let f_max = modes.arm_hz.iter().copied().fold(0.0, f64::max);
    // The old estimate (fastest locked-rotor joint-spring mode): √(k (1/J + 1/D)) / 2π.
    let f_spring = (0..2)
        .filter_map(|i| model.natural_frequency_hz(i))
        .fold(0.0, f64::max);
    for (integ, name, extent) in [
        // RK4 on the imaginary axis: 2√2; semi-implicit Euler: 2 (undamped modes).
        (Integrator::Rk4, "rk4", 8f64.sqrt()),
        (Integrator::SemiImplicitEuler, "semi_implicit_euler", 2.0),
    ] {
        let offset = 1e-6;
        let sc = scenario(name, 1e-4, offset);
        assert_eq!(checks::integrator_of(&sc), integ);
        let l = checks::stability_limit(&sc).expect("a limit");
        println!(
            "{name}: {l:?}; modes report {f_max:.4} Hz; joint-spring estimate {f_spring:.4} Hz"
        );
        // The same frequency by the symmetric eigenproblem (different code path), to 1e-6.
        assert!(
            (l.freq_hz - f_max).abs() < 1e-6 * f_max,
            "{} vs {f_max}",
            l.freq_hz
        );
        assert!(l.coordinate.contains("bending mode"), "{}", l.coordinate);
        // README's numbers: 105.17 Hz, and 7.92 Hz for the fastest joint-spring mode.
        assert!((l.freq_hz - 105.17).abs() < 0.005, "{}", l.freq_hz);
        assert!((f_spring - 7.92).abs() < 0.005, "{f_spring}");
        assert!(
            l.freq_hz > 3.0 * f_spring,
            "flexible modes are faster than the springs"
        );
        assert!(l.zeta < 1e-9, "undamped: {}", l.zeta);
        let w = 2.0 * std::f64::consts::PI * l.freq_hz;
        assert!((l.dt_max * w - extent).abs() < 1e-6, "{}", l.dt_max * w);

        // The simulator (nonlinear, the run's own step): a 1e-6 rad disturbance stays at
        // that size at 0.97 Δt_max and grows by orders of magnitude at 1.03 Δt_max (RK4:
        // |R| = 1.23 per step there, semi-implicit Euler: a pair of real multipliers
        // beyond −1). 3000 steps ≈ 13 s of motion.
        let below = peak(&scenario(name, 0.97 * l.dt_max, offset), 3000).expect("stable");
        let above = peak(&scenario(name, 1.03 * l.dt_max, offset), 3000);
        println!("{name}: peak |x| below {below:.3e}, above {above:?}");
        assert!(below < 100.0 * offset, "{name} below: {below:e}");
        assert!(
            above.is_none_or(|p| p > 1e3 * offset),
            "{name} above: {above:?}"
        );
    }
}

fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
}

/// `check` errors just above the bound and passes just below; `run` diverges above (its
/// divergence checks catch the growth at 1.1 Δt_max within the run: between the bound and
/// ≈ 1.1 × it the growth can saturate in a bounded numerical oscillation of the assumed-modes
/// model, see README) and finishes below.
#[test]
fn check_and_run_agree_with_the_bound_on_the_flexible_arm() {
    let dir = std::env::temp_dir().join(format!("flexarm-stab-flex-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let l = checks::stability_limit(&scenario("rk4", 1e-4, 0.01)).unwrap();
    for (factor, ok) in [(0.97, true), (1.1, false)] {
        let p = dir.join(format!("f{factor}.toml"));
        std::fs::write(&p, text("rk4", factor * l.dt_max, 0.01)).unwrap();
        let o = bin().arg("check").arg(&p).output().unwrap();
        let msg = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(msg.contains("largest stable Δt of rk4"), "{msg}");
        assert!(msg.contains("bending mode 2 of link 'link1'"), "{msg}");
        assert_eq!(o.status.success(), ok, "check at {factor}: {msg}");
        if !ok {
            assert!(msg.contains("exceeds the largest stable step"), "{msg}");
        }
        let o = bin()
            .arg("run")
            .arg(&p)
            .args(["--quiet", "--force", "--out"])
            .arg(dir.join(format!("out{factor}")))
            .output()
            .unwrap();
        let msg = String::from_utf8_lossy(&o.stdout).to_string();
        assert_eq!(o.status.success(), ok, "run at {factor}: {msg}");
        assert_eq!(msg.contains("UNSTABLE"), !ok, "{msg}");
        if !ok {
            assert!(msg.contains("likely cause"), "{msg}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lugre_bristles_are_reported_but_bound_nothing() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/trlfj_swarm.toml");
    let sc = Scenario::load(&p).unwrap();
    let b = checks::bristle_modes(&sc);
    assert_eq!(b.len(), 2, "{b:?}");
    let sim = build::build_simulator(&sc);
    let cm = sim.compiled();
    for m in &b {
        // Independent: σ0 on the rotor alone, ω ≥ √(σ0 / J_rotor) ((M⁻¹)_jj ≥ 1 / M_jj).
        let j = sc.plant_model.joint_index(&m.joint).unwrap();
        let f = cm.friction().iter().find(|f| f.joint == j).unwrap();
        let sigma0 = f.law.spec().sigma0;
        let jr = sc.plant_model.joints[j].rotor_inertia();
        let w_lo = (sigma0 / jr).sqrt();
        assert!(
            2.0 * std::f64::consts::PI * m.freq_hz >= w_lo * (1.0 - 1e-9),
            "{m:?}"
        );
        // The explicit bound is far below the scenario's step limit from the springs, which
        // alone sets `stability_limit`.
        let l = checks::stability_limit(&sc).unwrap();
        assert!(m.explicit_dt_max < 0.05 * l.dt_max, "{m:?} vs {l:?}");
    }
}
