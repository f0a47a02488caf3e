//! `flexarm tune`: the bounded ask/tell CMA-ES wrapper, tune runs on a tiny scenario, and
//! the validation of tune files.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use flexarm::batch::tune::{BoundedCmaes, BoundedVar};

/// Minimizes `f` with the bounded wrapper for `gens` generations; the best point and value.
fn minimize(
    vars: &[BoundedVar],
    pop: Option<usize>,
    seed: u64,
    gens: usize,
    f: impl Fn(&[f64]) -> f64,
) -> (Vec<f64>, f64, usize) {
    let mut es = BoundedCmaes::new(vars, pop, seed).unwrap();
    let mut best = (vec![], f64::INFINITY);
    let mut evals = 0;
    for _ in 0..gens {
        let Some(pts) = es.ask() else { break };
        let vals: Vec<f64> = pts.iter().map(|x| f(x)).collect();
        evals += vals.len();
        for (x, v) in pts.iter().zip(&vals) {
            for (xi, b) in x.iter().zip(vars) {
                assert!(
                    (b.lo..=b.hi).contains(xi),
                    "{xi} outside [{}, {}]",
                    b.lo,
                    b.hi
                );
            }
            if *v < best.1 {
                best = (x.clone(), *v);
            }
        }
        es.tell(&vals).unwrap();
    }
    (best.0, best.1, evals)
}

#[test]
fn bounded_cmaes_finds_interior_and_boundary_minima() {
    // Shifted, badly scaled quadratic: minimum at (30, 0.7) inside the box, and the third
    // variable's unconstrained minimum (−5) lies below its bound 0, so the answer is x = 0.
    let vars = [
        BoundedVar {
            lo: 0.0,
            hi: 200.0,
            x0: 20.0,
            sigma0: 0.3,
        },
        BoundedVar {
            lo: 0.5,
            hi: 2.0,
            x0: 1.0,
            sigma0: 0.3,
        },
        BoundedVar {
            lo: 0.0,
            hi: 10.0,
            x0: 5.0,
            sigma0: 0.1,
        },
    ];
    let f = |x: &[f64]| {
        ((x[0] - 30.0) / 200.0).powi(2) + 10.0 * (x[1] - 0.7).powi(2) + (x[2] + 5.0).powi(2) - 25.0
    };
    let (x, v, evals) = minimize(&vars, Some(10), 7, 150, f);
    assert!((x[0] - 30.0).abs() < 0.5, "{x:?}");
    assert!((x[1] - 0.7).abs() < 0.01, "{x:?}");
    assert!(x[2] < 1e-3, "{x:?}");
    assert!(v < 1e-4, "{v} after {evals} evaluations");
}

#[test]
fn bounded_var_validation_and_reflection() {
    let ok = BoundedVar {
        lo: 0.0,
        hi: 2.0,
        x0: 0.5,
        sigma0: 0.3,
    };
    assert!(ok.validate().is_ok());
    for (v, what) in [
        (
            BoundedVar {
                lo: 2.0,
                hi: 0.0,
                ..ok
            },
            "reversed",
        ),
        (
            BoundedVar {
                lo: 1.0,
                hi: 1.0,
                x0: 1.0,
                ..ok
            },
            "empty",
        ),
        (BoundedVar { lo: f64::NAN, ..ok }, "finite"),
        (BoundedVar { x0: 3.0, ..ok }, "outside"),
        (BoundedVar { sigma0: 0.0, ..ok }, "sigma0"),
    ] {
        let e = v.validate().unwrap_err().to_string();
        assert!(e.contains(what), "{e}");
    }
    // y = 0.25 → 0.5, y = 1.25 → mirrored at hi → 1.5, y = −0.25 → mirrored at lo → 0.5.
    assert!((ok.from_unit(0.25) - 0.5).abs() < 1e-12);
    assert!((ok.from_unit(1.25) - 1.5).abs() < 1e-12);
    assert!((ok.from_unit(-0.25) - 0.5).abs() < 1e-12);
    assert!((ok.from_unit(ok.to_unit(1.3)) - 1.3).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------
// Tune runs on a tiny scenario (TRLFJ swarm, 0.3 s) and tune-file validation.
// ---------------------------------------------------------------------------------------

use flexarm::batch::tune::{TuneError, TuneOptions, TuneSpec, tune};
use std::path::{Path, PathBuf};

/// A fresh temporary directory for one test.
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm-tune-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn urdf() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("urdf/trlfj.urdf")
        .display()
        .to_string()
}

/// The tiny base: TRLFJ swarm + LuGre-PD on the realistic plant (1 kHz, encoders, filtered
/// velocities), the first 0.3 s of the thesis' 4 s motion to 1 rad.
fn tiny_swarm(dir: &Path) -> PathBuf {
    let p = dir.join("tiny_swarm.toml");
    std::fs::write(
        &p,
        format!(
            r#"name = "tiny_swarm"
robot = "{}"
tip_link = "tip"
[simulation]
dt = 1e-4
duration = 0.3
[plant]
control_rate_hz = 1000
encoder_resolution_rad = 0.0015
velocity_filter_hz = 50
[plant.model_friction.shoulder]
preset = "trlfj_shoulder"
[controller]
kind = "swarm"
initial_gains = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}
compensator = {{ kind = "lugre_pd", gains = {{ shoulder = [500.0, 40.0], elbow = [15.0, 8.0] }} }}
[trajectory]
shoulder = {{ kind = "polynomial", order = 9, target = 1.0, duration = 4.0 }}
elbow = {{ kind = "polynomial", order = 9, target = 1.0, duration = 4.0 }}
"#,
            urdf()
        ),
    )
    .unwrap();
    p
}

const TINY_TUNE: &str = r#"base = "tiny_swarm.toml"
[design]
"controller.alpha" = { bounds = [0.0, 200.0] }
"controller.beta[0]" = { bounds = [0.0, 100.0], sigma0 = 0.2 }
"controller.initial_gain_scale" = { bounds = [0.5, 2.0] }
[monte_carlo]
samples = 3
seed = 5
"robot.joints.shoulder.stiffness" = { uniform_scale = [0.8, 1.2] }
"plant.true_friction.elbow.scale" = { uniform_scale = [0.7, 1.3] }
"robot.links.tip.added_mass" = { uniform = [0.0, 0.1] }
[objective]
minimize = "tip.rmse_m"
robust = "worst"
[cmaes]
population = 4
max_generations = 3
sigma0 = 0.3
seed = 3
"#;

fn write_tune(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn opts(out: &Path, threads: usize) -> TuneOptions {
    TuneOptions {
        out: Some(out.to_path_buf()),
        threads: Some(threads),
        ..Default::default()
    }
}

#[test]
fn tiny_tune_is_deterministic_beats_base_and_writes_outputs() {
    let dir = tmp("det");
    tiny_swarm(&dir);
    let f = write_tune(&dir, "tiny.toml", TINY_TUNE);
    let spec = TuneSpec::load(&f).unwrap();
    // The derived scale expands onto the six initial gains.
    let ex = spec.expand(&[20.0, 20.0, 1.5]);
    let g: Vec<(String, f64)> = ex
        .iter()
        .map(|(p, v)| (p.as_str().to_string(), *v))
        .collect();
    assert!(
        g.contains(&("controller.initial_gains.shoulder[0]".into(), 450.0)),
        "{g:?}"
    );
    assert!(
        g.contains(&("controller.initial_gains.elbow[2]".into(), 1.5)),
        "{g:?}"
    );

    let (a, b) = (dir.join("a"), dir.join("b"));
    let ra = tune(&spec, &opts(&a, 1)).unwrap();
    let rb = tune(&spec, &opts(&b, 2)).unwrap();
    let csv = |d: &Path| std::fs::read_to_string(d.join("generations.csv")).unwrap();
    assert_eq!(
        csv(&a),
        csv(&b),
        "same file → same generations, any thread count"
    );
    assert_eq!(
        csv(&a).lines().count(),
        1 + 1 + 3 * 4,
        "header, base, 3 × 4 candidates"
    );
    assert_eq!(ra.evaluations, 13);
    assert!(ra.base.robust.is_finite());
    assert!(
        ra.best.robust <= ra.base.robust,
        "{} vs {}",
        ra.best.robust,
        ra.base.robust
    );
    assert_eq!(ra.best.robust, rb.best.robust);
    for name in [
        "generations.csv",
        "convergence.png",
        "summary.json",
        "best.toml",
    ] {
        assert!(a.join(name).is_file(), "{name}");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["base"]["robust_objective"].as_f64(), Some(ra.base.robust));
    assert_eq!(s["best"]["robust_objective"].as_f64(), Some(ra.best.robust));
    assert_eq!(s["evaluations"].as_u64(), Some(13));
    assert!(
        s["thesis"]["initial_gains"]["shoulder"].is_array(),
        "{}",
        s["thesis"]
    );
    // best.toml is a scenario `flexarm run` accepts, with the best design in it.
    let best = flexarm::scenario::Scenario::load(a.join("best.toml")).unwrap();
    let flexarm::scenario::ControllerSpec::Swarm {
        alpha,
        beta,
        initial_gains,
        ..
    } = &best.spec.controller
    else {
        panic!("swarm expected");
    };
    let x = &ra.best.x;
    assert_eq!(*alpha, [x[0]; 3]);
    assert_eq!(beta[0], x[1]);
    assert_eq!(beta[1], 20.0);
    assert!((initial_gains["shoulder"][0] - 300.0 * x[2]).abs() < 1e-9);
    // An existing tune directory is refused without --force, and kept.
    let before = csv(&a);
    let e = tune(&spec, &opts(&a, 2)).unwrap_err();
    assert!(matches!(e, TuneError::Output { .. }), "{e}");
    assert!(e.to_string().contains("--force"), "{e}");
    assert_eq!(csv(&a), before);
}

#[test]
fn composite_fast_and_lugre_pd_gains_are_ordinary_design_paths() {
    let dir = tmp("composite");
    std::fs::write(
        dir.join("tiny_composite.toml"),
        format!(
            r#"name = "tiny_composite"
robot = "{}"
[simulation]
dt = 1e-4
duration = 0.3
[controller]
kind = "composite"
gains = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}
compensator = {{ kind = "lugre_pd", gains = {{ shoulder = [500.0, 40.0], elbow = [15.0, 8.0] }} }}
[trajectory]
shoulder = {{ kind = "polynomial", order = 9, target = 1.0, duration = 4.0 }}
elbow = {{ kind = "polynomial", order = 9, target = 1.0, duration = 4.0 }}
"#,
            urdf()
        ),
    )
    .unwrap();
    let f = write_tune(
        &dir,
        "composite.toml",
        r#"base = "tiny_composite.toml"
[design]
"controller.fast_kp" = { bounds = [0.0, 3.0] }
"controller.fast_zeta" = { bounds = [0.2, 2.0] }
"controller.compensator.gains.shoulder[0]" = { bounds = [100.0, 1000.0] }
[objective]
minimize = "joints.elbow.max_abs_err_rad"
[cmaes]
population = 3
max_generations = 1
"#,
    );
    let spec = TuneSpec::load(&f).unwrap();
    let base: Vec<f64> = spec.design.iter().map(|d| d.base).collect();
    // Alphabetical order of the [design] table.
    assert_eq!(base, vec![500.0, 1.0, 0.7]);
    assert_eq!(spec.samples, 1);
    let r = tune(
        &spec,
        &TuneOptions {
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.evaluations, 1 + 3);
    assert!(
        r.base.robust.is_finite(),
        "the tiny composite base is stable"
    );
    assert!(r.best.robust <= r.base.robust);
    assert!(r.files.is_empty(), "no --out, nothing written");
}

#[test]
fn bad_tune_files_name_the_file_and_key_and_write_nothing() {
    let dir = tmp("bad");
    tiny_swarm(&dir);
    let cases: Vec<(String, &str, &str)> = vec![
        (
            TINY_TUNE.replace("\"controller.alpha\"", "\"controller.alpah\""),
            "design.\"controller.alpah\"",
            "nearest",
        ),
        (
            TINY_TUNE.replace("[0.0, 200.0]", "[200.0, 0.0]"),
            "design.\"controller.alpha\".bounds",
            "reversed",
        ),
        (
            TINY_TUNE.replace("[0.0, 200.0]", "[5.0, 5.0]"),
            "design.\"controller.alpha\".bounds",
            "empty",
        ),
        (
            TINY_TUNE.replace("[0.0, 200.0]", "[nan, 200.0]"),
            "design.\"controller.alpha\".bounds",
            "finite",
        ),
        (
            TINY_TUNE.replace("[0.0, 200.0]", "[50.0, 200.0]"),
            "design.\"controller.alpha\".bounds",
            "outside",
        ),
        (
            TINY_TUNE.replace("[0.5, 2.0]", "[-1.0, 2.0]"),
            "design.\"controller.initial_gain_scale\".bounds",
            "invalid scenario",
        ),
        (
            TINY_TUNE.replace("robust = \"worst\"", "robust = \"median\""),
            "objective.robust",
            "median",
        ),
        (
            TINY_TUNE.replace("\"tip.rmse_m\"", "\"tip.rms\""),
            "objective.minimize",
            "unknown metric",
        ),
        (
            TINY_TUNE.replace("samples = 3", "samples = 0"),
            "monte_carlo.samples",
            "≥ 1",
        ),
        (
            TINY_TUNE.replace("population = 4", "population = 1"),
            "cmaes.population",
            "≥ 2",
        ),
        (
            TINY_TUNE.replace("max_generations = 3", "max_generations = 0"),
            "cmaes.max_generations",
            "≥ 1",
        ),
        (
            TINY_TUNE.replace("sigma0 = 0.3\n", "sigma0 = -1\n"),
            "cmaes.sigma0",
            "positive",
        ),
        (
            TINY_TUNE.replace("seed = 3", "seeed = 3"),
            "cmaes.seeed",
            "unknown key",
        ),
        (
            TINY_TUNE.replace("tiny_swarm.toml", "missing.toml"),
            "base",
            "missing.toml",
        ),
        (
            TINY_TUNE.replace(
                "\"plant.true_friction.elbow.scale\"",
                "\"controller.alpha[1]\"",
            ),
            "monte_carlo.\"controller.alpha[1]\"",
            "designed or uncertain",
        ),
        (
            TINY_TUNE.replace("{ uniform = [0.0, 0.1] }", "{ uniform = [0.1, 0.0] }"),
            "monte_carlo.\"robot.links.tip.added_mass\"",
            "reversed",
        ),
        (
            TINY_TUNE.replace("[design]", "[desing]"),
            "desing",
            "unknown key",
        ),
    ];
    for (i, (text, key, what)) in cases.iter().enumerate() {
        let f = write_tune(&dir, &format!("bad{i}.toml"), text);
        let e = TuneSpec::load(&f).unwrap_err().to_string();
        assert!(
            e.contains(&f.display().to_string()),
            "case {i}: file missing in: {e}"
        );
        assert!(
            e.contains(&format!("'{key}'")),
            "case {i}: key {key} missing in: {e}"
        );
        assert!(e.contains(what), "case {i}: '{what}' missing in: {e}");
    }
    // Through the command line: exit status 2, the message on stderr, no output directory.
    let f = dir.join("bad1.toml");
    let out = dir.join("out_bad");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["tune", f.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad1.toml") && err.contains("bounds") && err.contains("reversed"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}
