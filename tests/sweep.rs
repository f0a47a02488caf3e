//! The batch sweep engine: determinism, shards, resume, equality with `runner::run`,
//! validation errors, Monte Carlo sampling, aggregates and the CLI.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use flexarm::batch::aggregate::{Robust, aggregate, pareto_front};
use flexarm::batch::montecarlo::{Distribution, McError, parse_distribution, sample_values};
use flexarm::batch::params::{BaseScenario, ParamPath};
use flexarm::batch::rollout::{objective, run_rollout};
use flexarm::batch::sweep::{Shard, SweepOptions, SweepSpec, merge, run_sweep};
use flexarm::scenario::{Scenario, runner};
use std::path::{Path, PathBuf};

#[path = "common/piezo_sweep.rs"]
mod piezo_sweep;
use piezo_sweep::write_small_piezo_sweep;

/// A fresh temporary directory for one test.
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm_sweep_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A short TRLFJ swarm scenario (0.3 s at Δt = 1e-4 s) referencing the repo's URDF.
fn write_base(dir: &Path) -> PathBuf {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/trlfj.urdf");
    let text = format!(
        r#"name = "short_swarm"
robot = "{urdf}"
tip_link = "tip"
[simulation]
dt = 1e-4
duration = 0.3
record_every = 10
[plant]
control_rate_hz = 1000
encoder_resolution_rad = 0.0015
velocity_filter_hz = 50
[plant.true_friction.shoulder]
stiction = 1.2046
[controller]
kind = "swarm"
initial_gains = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}
compensator = {{ kind = "lugre_pd", gains = {{ shoulder = [500.0, 40.0], elbow = [15.0, 8.0] }} }}
[trajectory]
shoulder = {{ kind = "polynomial", order = 9, target = 0.3, duration = 0.25 }}
elbow = {{ kind = "polynomial", order = 9, target = 0.3, duration = 0.25 }}
"#
    );
    let p = dir.join("base.toml");
    std::fs::write(&p, text).unwrap();
    p
}

const SWEEP: &str = r#"base = "base.toml"
[grid]
"controller.alpha" = { values = [0.0, 30.0] }
"controller.beta[0]" = { linspace = [10.0, 40.0, 3] }
[monte_carlo]
samples = 3
seed = 7
"robot.joints.shoulder.stiffness" = { normal = { mean_scale = 1.0, std_scale = 0.1 } }
"plant.true_friction.elbow.scale" = { uniform = [0.7, 1.3] }
[objectives]
minimize = ["tip.max_err_m", "joints.shoulder.max_abs_err_rad"]
robust = "worst"
report = ["mean", "cvar95"]
"#;

fn write_sweep(dir: &Path, text: &str) -> PathBuf {
    write_base(dir);
    let p = dir.join("sweep.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn opts(out: PathBuf, threads: usize) -> SweepOptions {
    SweepOptions {
        out,
        threads: Some(threads),
        ..Default::default()
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// summary.json without the fields that describe the invocation.
fn summary_sans_timing(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    let o = v.as_object_mut().unwrap();
    for k in [
        "threads",
        "wall_time_s",
        "rollouts_run",
        "steps_run",
        "rollouts_per_s",
        "steps_per_s",
    ] {
        o.remove(k);
    }
    v
}

#[test]
fn same_sweep_twice_is_byte_identical_whatever_the_threads() {
    let d = tmp("twice");
    let f = write_sweep(&d, SWEEP);
    let spec = SweepSpec::load(&f).unwrap();
    assert_eq!(spec.rollouts(), 18);
    let a = run_sweep(&spec, &opts(d.join("a"), 2)).unwrap();
    let b = run_sweep(&spec, &opts(d.join("b"), 1)).unwrap();
    assert!(a.complete && b.complete);
    assert_eq!(a.rows, 18);
    let ra = read(&d.join("a/results.csv"));
    assert_eq!(ra, read(&d.join("b/results.csv")));
    assert_eq!(ra.lines().count(), 19);
    assert_eq!(
        summary_sans_timing(&d.join("a")),
        summary_sans_timing(&d.join("b"))
    );
    let s = &a.summary;
    assert_eq!(s["complete"], true);
    assert_eq!(s["backend"], "cpu");
    assert_eq!(s["points"].as_array().unwrap().len(), 6);
    assert!(s["best"]["tip.max_err_m"]["grid_point"].is_u64());
    assert!(!s["pareto"].as_array().unwrap().is_empty());
    for f in [
        "heatmap_tip.max_err_m.png",
        "hist_tip.max_err_m.png",
        "pareto.png",
    ] {
        assert!(d.join("a").join(f).is_file(), "{f}");
    }
    // Grid order: the first key varies slowest.
    let row3: Vec<&str> = ra.lines().nth(4).unwrap().split(',').collect();
    assert_eq!(&row3[..6], &["3", "1", "0", row3[3], "0", "25"]);
    // The best scenario file reproduces the best grid point on the nominal plant.
    let best = d.join("a/best_tip.max_err_m.toml");
    let sc = Scenario::load(&best).unwrap();
    assert!(
        runner::run(&sc, runner::RunOptions::default())
            .unwrap()
            .summary
            .stable
    );
}

#[test]
fn shards_merged_equal_the_unsharded_sweep() {
    let d = tmp("shards");
    let f = write_sweep(&d, SWEEP);
    let spec = SweepSpec::load(&f).unwrap();
    run_sweep(&spec, &opts(d.join("full"), 2)).unwrap();
    let mut dirs = Vec::new();
    for i in 0..3 {
        let mut o = opts(d.join(format!("s{i}")), 1);
        o.shard = Some(Shard { index: i, count: 3 });
        let r = run_sweep(&spec, &o).unwrap();
        assert_eq!(r.rows, 6);
        assert!(r.complete);
        dirs.push(d.join(format!("s{i}")));
    }
    dirs.reverse(); // order of the arguments does not matter
    let m = merge(&dirs, &d.join("merged")).unwrap();
    assert!(m.complete);
    assert_eq!(
        read(&d.join("full/results.csv")),
        read(&d.join("merged/results.csv"))
    );
    assert_eq!(
        summary_sans_timing(&d.join("full")),
        summary_sans_timing(&d.join("merged"))
    );
    assert!(d.join("merged/pareto.png").is_file());
}

#[test]
fn stopped_then_resumed_equals_uninterrupted() {
    let d = tmp("resume");
    let f = write_sweep(&d, SWEEP);
    let spec = SweepSpec::load(&f).unwrap();
    run_sweep(&spec, &opts(d.join("full"), 2)).unwrap();
    let mut o = opts(d.join("part"), 2);
    o.stop_after = Some(5);
    let r = run_sweep(&spec, &o).unwrap();
    assert_eq!(r.rows, 5);
    assert!(!r.complete);
    assert_eq!(r.summary["complete"], false);
    // Refused without --resume or --force.
    let err = run_sweep(&spec, &opts(d.join("part"), 2))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("results.csv") && err.contains("--resume"),
        "{err}"
    );
    // A torn last line (killed mid-write) is dropped on resume.
    let rp = d.join("part/results.csv");
    let mut text = read(&rp);
    text.push_str("5,1,2,123");
    std::fs::write(&rp, text).unwrap();
    let mut o = opts(d.join("part"), 2);
    o.resume = true;
    let r = run_sweep(&spec, &o).unwrap();
    assert!(r.complete);
    assert_eq!(r.ran, 13);
    assert_eq!(read(&d.join("full/results.csv")), read(&rp));
    assert_eq!(
        summary_sans_timing(&d.join("full")),
        summary_sans_timing(&d.join("part"))
    );
    // --force starts over.
    let mut o = opts(d.join("part"), 2);
    o.force = true;
    o.stop_after = Some(2);
    assert_eq!(run_sweep(&spec, &o).unwrap().rows, 2);
}

#[test]
fn a_batched_rollout_equals_runner_run_on_its_written_scenario() {
    let d = tmp("equal");
    let f = write_sweep(&d, SWEEP);
    let spec = SweepSpec::load(&f).unwrap();
    let values = spec.rollout_values(13).unwrap();
    let batched = run_rollout(&spec.base.scenario_with(&values).unwrap()).unwrap();
    let p = d.join("rollout13.toml");
    std::fs::write(&p, toml::to_string(&spec.base.table_with(&values)).unwrap()).unwrap();
    let sc = Scenario::load(&p).unwrap();
    let s = runner::run(&sc, runner::RunOptions::default())
        .unwrap()
        .summary;
    let direct = flexarm::batch::rollout::record_of(&s);
    assert_eq!(batched.metrics.len(), 13);
    for (k, v) in &batched.metrics {
        assert_eq!(v.to_bits(), direct.metrics[k].to_bits(), "{k}");
    }
    assert_eq!(batched, direct);
    // The same values reach results.csv.
    let out = run_sweep(&spec, &opts(d.join("o"), 2)).unwrap();
    assert_eq!(out.rows, 18);
    let csv = read(&d.join("o/results.csv"));
    let row = csv.lines().nth(14).unwrap();
    assert_eq!(row, spec.csv_row(13, &values, &batched));
    assert_eq!(
        objective(&batched, "tip.max_err_m"),
        batched.metrics["tip.max_err_m"]
    );
}

#[test]
fn bad_sweep_files_name_the_file_and_key_and_write_nothing() {
    let d = tmp("bad");
    let cases: &[(&str, &str, &str)] = &[
        (
            "unknown path",
            "base = \"base.toml\"\n[grid]\n\"controller.alpah\" = { values = [1.0] }\n",
            "controller.alpha",
        ),
        (
            "unknown schema key",
            "base = \"base.toml\"\n[grid]\n\"plant.robot.joints.shoulder.stifness\" = { values = [1.0] }\n",
            "stiffness",
        ),
        (
            "empty range",
            "base = \"base.toml\"\n[grid]\n\"controller.alpha\" = { linspace = [0.0, 1.0, 0] }\n",
            "n = 0",
        ),
        (
            "empty values",
            "base = \"base.toml\"\n[grid]\n\"controller.alpha\" = { values = [] }\n",
            "empty",
        ),
        (
            "reversed",
            "base = \"base.toml\"\n[grid]\n\"controller.alpha\" = { linspace = [5.0, 1.0, 3] }\n",
            "reversed",
        ),
        (
            "nan",
            "base = \"base.toml\"\n[grid]\n\"controller.alpha\" = { values = [1.0, nan] }\n",
            "finite",
        ),
        (
            "inf",
            "base = \"base.toml\"\n[monte_carlo]\nsamples = 2\n\"controller.alpha\" = { uniform = [0.0, inf] }\n",
            "finite",
        ),
        (
            "negative std",
            "base = \"base.toml\"\n[monte_carlo]\nsamples = 2\n\"controller.alpha\" = { normal = { mean = 1.0, std = -1.0 } }\n",
            "negative",
        ),
        (
            "zero samples",
            "base = \"base.toml\"\n[monte_carlo]\nsamples = 0\n",
            "monte_carlo.samples",
        ),
        (
            "unknown objective",
            "base = \"base.toml\"\n[objectives]\nminimize = [\"joints.wrist.rmse_rad\"]\n",
            "objectives.minimize",
        ),
        (
            "unknown robust",
            "base = \"base.toml\"\n[objectives]\nrobust = \"median\"\n",
            "objectives.robust",
        ),
        (
            "invalid value",
            "base = \"base.toml\"\n[grid]\n\"robot.joints.shoulder.stiffness\" = { values = [10.0, -1.0] }\n",
            "-1",
        ),
        (
            "unknown top-level key",
            "base = \"base.toml\"\n[gird]\n",
            "gird",
        ),
    ];
    for (what, text, needle) in cases {
        let f = write_sweep(&d, text);
        let out = d.join("out");
        let err = SweepSpec::load(&f)
            .and_then(|s| run_sweep(&s, &opts(out.clone(), 1)))
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(err.contains("sweep.toml"), "{what}: {err}");
        assert!(err.contains(needle), "{what}: {err}");
        assert!(!out.exists(), "{what}: output written");
    }
    for bad in ["3/2", "0/0", "x/2", "1", "1/y", "-1/2"] {
        let e = Shard::parse(bad).unwrap_err();
        assert_eq!(e.text, bad);
        let e = e.to_string();
        assert!(e.contains("--shard") && e.contains(bad), "{e}");
    }
    assert_eq!(Shard::parse("2/3").unwrap(), Shard { index: 2, count: 3 });
    let s = Shard { index: 1, count: 3 };
    assert_eq!(s.range(10), (3, 6));
}

/// A sweep (and a tune file) whose `base` is wrong names the file, the key `base`, the path
/// as written and what is wrong: no such file (with the directory it was resolved against), a
/// file of another kind, a scenario that does not load (with the scenario's own key).
#[test]
fn a_wrong_base_names_the_sweep_file_and_the_key() {
    use flexarm::batch::params::BaseError;
    use flexarm::batch::sweep::SweepError;
    let d = tmp("bad_base");
    write_base(&d);
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/trlfj.urdf");
    std::fs::write(d.join("other_sweep.toml"), "base = \"base.toml\"\n").unwrap();
    std::fs::write(
        d.join("broken.toml"),
        format!("name = \"b\"\nrobot = \"{urdf}\"\n[simulation]\nduraton = 1.0\n"),
    )
    .unwrap();
    let sweep = |base: &str| {
        let p = d.join("sweep_bad.toml");
        std::fs::write(
            &p,
            format!("base = \"{base}\"\n[grid]\n\"controller.alpha\" = {{ values = [1.0] }}\n"),
        )
        .unwrap();
        SweepSpec::load(&p).unwrap_err()
    };
    let canon = std::fs::canonicalize(&d).unwrap().display().to_string();
    // Missing file: the directory it was resolved against, and that it is the sweep file's.
    let e = sweep("../nowhere/base.toml");
    assert!(
        matches!(&e, SweepError::Base(BaseError::Missing { base, dir, .. })
            if base == "../nowhere/base.toml" && dir == &canon),
        "{e:?}"
    );
    let m = e.to_string();
    assert!(
        m.starts_with(&format!(
            "{}: key 'base': \"../nowhere/base.toml\": no such file",
            d.join("sweep_bad.toml").display()
        )) && m.contains("not the current directory"),
        "{m}"
    );
    // Another kind of file: a sweep file, a robot.
    for (base, what) in [("other_sweep.toml", "a sweep file"), (urdf, "a robot")] {
        let e = sweep(base);
        assert!(
            matches!(&e, SweepError::Base(BaseError::Kind { .. })),
            "{e:?}"
        );
        let m = e.to_string();
        assert!(
            m.contains("sweep_bad.toml: key 'base'")
                && m.contains(what)
                && m.contains("base must be a scenario file"),
            "{m}"
        );
    }
    // A scenario that does not validate: the sweep's key, then the scenario's own message.
    let m = sweep("broken.toml").to_string();
    assert!(
        m.contains("sweep_bad.toml: key 'base': \"broken.toml\": ")
            && m.contains("broken.toml")
            && m.contains("duraton"),
        "{m}"
    );
    // The same for a tune file's base.
    let t = d.join("tune_bad.toml");
    std::fs::write(
        &t,
        "base = \"missing.toml\"\n[design]\n\"controller.alpha\" = { min = 0.0, max = 1.0 }\n\
         [objective]\nmetric = \"tip.max_err_m\"\n",
    )
    .unwrap();
    let m = flexarm::batch::tune::TuneSpec::load(&t)
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("tune_bad.toml: key 'base': \"missing.toml\": no such file"),
        "{m}"
    );
}

#[test]
fn parameter_paths_resolve_set_and_suggest() {
    let d = tmp("paths");
    let base = BaseScenario::load(&write_base(&d)).unwrap();
    let p = ParamPath::parse("robot.joints.shoulder.stiffness").unwrap();
    assert_eq!(p.as_str(), "robot.joints.shoulder.stiffness");
    assert_eq!(p.resolved(), "plant.robot.joints.shoulder.stiffness");
    assert!(base.check_path(&p).is_ok());
    let k = base.model.joints[0].compliance.unwrap().stiffness;
    assert_eq!(base.base_value(&p), Some(k));
    let tip = ParamPath::parse("robot.links.tip.added_mass").unwrap();
    assert!(base.check_path(&tip).is_ok());
    assert_eq!(base.base_value(&tip), Some(0.0));
    let scale = ParamPath::parse("plant.true_friction.elbow.scale").unwrap();
    assert!(base.check_path(&scale).is_ok());
    assert_eq!(base.base_value(&scale), Some(1.0));
    // A scalar sets every entry; an index sets one (from the schema default 20).
    let a = ParamPath::parse("controller.alpha").unwrap();
    let b0 = ParamPath::parse("controller.beta[0]").unwrap();
    let t = base.table_with(&[(a.clone(), 30.0), (b0.clone(), 5.0)]);
    assert_eq!(
        t["controller"]["alpha"],
        toml::Value::Array(vec![toml::Value::Float(30.0); 3])
    );
    let beta: Vec<f64> = t["controller"]["beta"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect();
    assert_eq!(beta, vec![5.0, 20.0, 20.0]);
    let sc = base.scenario_with(&[(a, 30.0), (b0, 5.0)]).unwrap();
    match sc.spec.controller {
        flexarm::scenario::ControllerSpec::Swarm { alpha, beta, .. } => {
            assert_eq!(alpha, [30.0; 3]);
            assert_eq!(beta, [5.0, 20.0, 20.0]);
        }
        _ => panic!("swarm expected"),
    }
    // Unknown paths are refused with the nearest valid ones.
    let e = base
        .check_path(&ParamPath::parse("controller.alpah").unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("controller.alpha"), "{e}");
    let e = base
        .check_path(&ParamPath::parse("robot.joints.shoulder.stifness").unwrap())
        .unwrap_err();
    // Typed: the path as written and the nearest valid ones, which the message lists.
    match &e {
        flexarm::batch::params::ParamError::NotSettable { path, nearest, .. } => {
            assert_eq!(path, "robot.joints.shoulder.stifness");
            assert_eq!(nearest[0], "plant.robot.joints.shoulder.stiffness");
        }
        other => panic!("{other:?}"),
    }
    let e = e.to_string();
    assert!(e.contains("plant.robot.joints.shoulder.stiffness"), "{e}");
    assert!(
        base.check_path(&ParamPath::parse("controller.kind").unwrap())
            .is_err()
    );
    assert!(
        base.check_path(&ParamPath::parse("controller.beta[3]").unwrap())
            .is_err()
    );
    for bad in ["", "a..b", "a[x]", "a[1", "a b"] {
        assert!(ParamPath::parse(bad).is_err(), "{bad}");
    }
    // Invalid values name the path and the value.
    let e = base.scenario_with(&[(p, -3.0)]).unwrap_err().to_string();
    assert!(
        e.contains("robot.joints.shoulder.stiffness") && e.contains("-3"),
        "{e}"
    );
}

#[test]
fn monte_carlo_values_are_reproducible_from_the_seed_and_differ_between_samples() {
    let d = tmp("mc");
    let base = BaseScenario::load(&write_base(&d)).unwrap();
    let v = |s: &str| -> toml::Value {
        toml::from_str::<toml::Table>(&format!("x = {s}")).unwrap()["x"].clone()
    };
    let k = ParamPath::parse("robot.joints.shoulder.stiffness").unwrap();
    let f = ParamPath::parse("plant.true_friction.elbow.scale").unwrap();
    let dk = parse_distribution(
        &v("{ normal = { mean_scale = 1.0, std_scale = 0.1 } }"),
        "k",
    )
    .unwrap();
    let df = parse_distribution(&v("{ uniform = [0.7, 1.3] }"), "f").unwrap();
    assert_eq!(df, Distribution::Uniform { lo: 0.7, hi: 1.3 });
    let dists = vec![(k, dk), (f, df)];
    let s0 = sample_values(&dists, &base, 7, 0).unwrap();
    assert_eq!(s0, sample_values(&dists, &base, 7, 0).unwrap());
    let s1 = sample_values(&dists, &base, 7, 1).unwrap();
    assert_ne!(s0[0].1, s1[0].1);
    assert_ne!(s0[1].1, s1[1].1);
    assert_ne!(s0, sample_values(&dists, &base, 8, 0).unwrap());
    let mut sum = 0.0;
    for s in 0..400 {
        let x = sample_values(&dists, &base, 7, s).unwrap();
        assert!((0.7..=1.3).contains(&x[1].1));
        sum += x[0].1;
    }
    let k0 = base.model.joints[0].compliance.unwrap().stiffness;
    assert!(
        (sum / 400.0 / k0 - 1.0).abs() < 0.03,
        "mean {}",
        sum / 400.0
    );
    let key = || "key.x".to_string();
    for (bad, needle, want) in [
        (
            "{ normal = { mean = 1.0, std = -0.1 } }",
            "negative",
            McError::NegativeStd {
                key: key(),
                std: -0.1,
            },
        ),
        (
            "{ uniform = [2.0, 1.0] }",
            "reversed",
            McError::Reversed {
                key: "key.x.uniform".into(),
                lo: 2.0,
                hi: 1.0,
            },
        ),
        (
            "{ uniform_scale = [1.0] }",
            "[lo, hi]",
            McError::NotRange {
                key: "key.x.uniform_scale".into(),
            },
        ),
        (
            "{ gamma = [1.0, 2.0] }",
            "unknown distribution",
            McError::UnknownKind {
                key: key(),
                kind: "gamma".into(),
            },
        ),
        (
            "{ normal = { mean = 1.0 } }",
            "mean and std",
            McError::NormalMoments { key: key() },
        ),
    ] {
        let e = parse_distribution(&v(bad), "key.x").unwrap_err();
        assert_eq!(e, want, "{bad}");
        let e = e.to_string();
        assert!(e.contains("key.x") && e.contains(needle), "{e}");
    }
}

#[test]
fn aggregates_have_their_closed_forms() {
    let v: Vec<f64> = (1..=20).map(f64::from).collect();
    assert_eq!(aggregate(&v, Robust::Worst), 20.0);
    assert_eq!(aggregate(&v, Robust::Mean), 10.5);
    // ⌈0.05·20⌉ = 1 → the largest value.
    assert_eq!(aggregate(&v, Robust::Cvar95), 20.0);
    let w: Vec<f64> = (1..=100).map(f64::from).collect();
    // ⌈0.05·100⌉ = 5 → mean of 96..=100.
    assert_eq!(aggregate(&w, Robust::Cvar95), 98.0);
    let x: Vec<f64> = (1..=30).map(f64::from).collect();
    // ⌈1.5⌉ = 2 → mean of 29, 30.
    assert_eq!(aggregate(&x, Robust::Cvar95), 29.5);
    let unstable = [1.0, f64::INFINITY, 2.0];
    for r in [Robust::Worst, Robust::Mean, Robust::Cvar95] {
        assert_eq!(aggregate(&unstable, r), f64::INFINITY);
        assert_eq!(aggregate(&[1.0, f64::NAN], r), f64::INFINITY);
        assert!(aggregate(&[], r).is_nan());
    }
    assert_eq!(Robust::parse("cvar95"), Some(Robust::Cvar95));
    assert_eq!(Robust::parse("median"), None);
}

#[test]
fn pareto_fronts_of_hand_made_sets() {
    let p = |v: &[[f64; 2]]| v.iter().map(|x| x.to_vec()).collect::<Vec<_>>();
    assert_eq!(
        pareto_front(&p(&[
            [1.0, 5.0],
            [2.0, 2.0],
            [5.0, 1.0],
            [3.0, 3.0],
            [2.0, 6.0]
        ])),
        vec![0, 1, 2]
    );
    assert_eq!(pareto_front(&p(&[[1.0, 1.0], [1.0, 1.0]])), vec![0, 1]);
    assert_eq!(pareto_front(&p(&[[1.0, 1.0], [1.0, 2.0]])), vec![0]);
    assert_eq!(pareto_front(&p(&[[f64::NAN, 0.0], [1.0, 1.0]])), vec![0, 1]);
    assert_eq!(
        pareto_front(&p(&[[f64::INFINITY, 1.0], [1.0, 1.0]])),
        vec![1]
    );
    assert!(pareto_front(&[]).is_empty());
    assert_eq!(pareto_front(&[vec![3.0], vec![1.0], vec![2.0]]), vec![1]);
}

#[test]
fn cli_smoke() {
    let d = tmp("cli");
    let f = write_sweep(
        &d,
        "base = \"base.toml\"\n[grid]\n\"controller.alpha\" = { values = [0.0, 20.0] }\n",
    );
    let exe = env!("CARGO_BIN_EXE_flexarm");
    let out = d.join("o");
    let run = |args: &[&str]| {
        std::process::Command::new(exe)
            .arg("sweep")
            .args(args)
            .output()
            .unwrap()
    };
    let fs = f.to_str().unwrap();
    let os = out.to_str().unwrap();
    let r = run(&[fs, "--out", os, "--threads", "2", "--quiet"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(read(&out.join("results.csv")).lines().count(), 3);
    assert!(out.join("line_tip.max_err_m.png").is_file());
    assert!(out.join("best_tip.max_err_m.toml").is_file());
    let r = run(&[fs, "--out", os]);
    assert_eq!(r.status.code(), Some(2));
    let bad_out = d.join("bad");
    let r = run(&[fs, "--out", bad_out.to_str().unwrap(), "--shard", "3/2"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--shard"));
    assert!(!bad_out.exists());
    let m = d.join("m");
    let r = run(&["merge", os, "--out", m.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(read(&m.join("results.csv")), read(&out.join("results.csv")));
}

/// `[trajectories] every = K` keeps each rollout's decimated trajectory: one file per rollout
/// with the `timeseries.csv` columns, a row every K control instants (0.3 s at 1 kHz, K = 10:
/// 31 rows), the metrics unchanged (results.csv byte-identical to the run without), and the
/// files come along through shards and merge.
#[test]
fn decimated_trajectories_are_written_and_leave_the_results_unchanged() {
    let d = tmp("traj");
    let f = write_sweep(&d, SWEEP);
    let spec = SweepSpec::load(&f).unwrap();
    run_sweep(&spec, &opts(d.join("plain"), 2)).unwrap();
    let g = d.join("sweep_traj.toml");
    std::fs::write(&g, format!("{SWEEP}[trajectories]\nevery = 10\n")).unwrap();
    let spec_t = SweepSpec::load(&g).unwrap();
    assert_eq!(spec_t.trajectory_every, Some(10));
    run_sweep(&spec_t, &opts(d.join("traj"), 2)).unwrap();
    assert_eq!(
        read(&d.join("plain/results.csv")),
        read(&d.join("traj/results.csv"))
    );
    let n = spec_t.rollouts();
    for i in 0..n {
        let t = read(&d.join(format!("traj/trajectories/rollout_{i}.csv")));
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[0].starts_with("t,q_link.shoulder"), "{}", lines[0]);
        assert_eq!(lines.len(), 1 + 31, "rollout {i}");
    }
    let mut dirs = vec![];
    for i in 0..2 {
        let mut o = opts(d.join(format!("s{i}")), 1);
        o.shard = Some(Shard { index: i, count: 2 });
        run_sweep(&spec_t, &o).unwrap();
        dirs.push(d.join(format!("s{i}")));
    }
    merge(&dirs, &d.join("merged")).unwrap();
    for i in 0..n {
        let name = format!("trajectories/rollout_{i}.csv");
        assert_eq!(
            read(&d.join("traj").join(&name)),
            read(&d.join("merged").join(&name))
        );
    }
    // A bad value is an error naming the key.
    std::fs::write(&g, format!("{SWEEP}[trajectories]\nevery = 0\n")).unwrap();
    let e = SweepSpec::load(&g).unwrap_err().to_string();
    assert!(e.contains("trajectories.every"), "{e}");
}

/// A small piezo sweep (`kind = "piezo"`: 13 positions × 15 gains × 3 delays of 0.5 s).
fn write_piezo_sweep(dir: &Path) -> PathBuf {
    write_small_piezo_sweep(dir, "sweep_piezo_small.toml", 40, 0.3, 15, 3, 0.5)
}

fn piezo_opts(out: PathBuf) -> flexarm::piezo::batch::sweep::RunOptions {
    flexarm::piezo::batch::sweep::RunOptions {
        out,
        threads: Some(2),
        backend: flexarm::batch::gpu::Backend::Cpu,
        ..Default::default()
    }
}

/// summary.json of a piezo sweep without the fields that describe the invocation.
fn piezo_summary_sans_timing(dir: &Path) -> serde_json::Value {
    let mut v = summary_sans_timing(dir);
    v.as_object_mut().unwrap().remove("table_time_s");
    v
}

/// Piezo sweeps: three shards merged give the unsharded run's results.csv byte for byte, its
/// summary.json (but the run fields) and its plots; a shard alone writes its rows and a
/// partial summary, no plots.
#[test]
fn piezo_shards_merged_equal_the_unsharded_sweep() {
    use flexarm::piezo::batch::sweep::{PiezoSweep, merge as piezo_merge, run};
    let d = tmp("piezo_shards");
    let sweep = PiezoSweep::load(&write_piezo_sweep(&d)).unwrap();
    let full = run(&sweep, &piezo_opts(d.join("full"))).unwrap();
    assert!(full.complete && full.metrics.len() == 585);
    assert_eq!(full.summary["per_delay"].as_array().unwrap().len(), 3);
    let mut dirs = Vec::new();
    for i in 0..3 {
        let mut o = piezo_opts(d.join(format!("s{i}")));
        o.shard = Some(Shard { index: i, count: 3 });
        let r = run(&sweep, &o).unwrap();
        assert_eq!((r.range, r.metrics.len()), ((195 * i, 195 * (i + 1)), 195));
        assert!(r.complete);
        assert_eq!(r.summary["shard"], format!("{i}/3"));
        assert!(r.summary["per_delay"].as_array().unwrap().is_empty());
        assert!(!d.join(format!("s{i}/stability_map.png")).exists());
        dirs.push(d.join(format!("s{i}")));
    }
    dirs.reverse(); // order of the arguments does not matter
    let m = piezo_merge(&dirs, &d.join("merged")).unwrap();
    assert!(m.complete);
    assert_eq!(m.best, full.best);
    assert_eq!(
        read(&d.join("full/results.csv")),
        read(&d.join("merged/results.csv"))
    );
    assert_eq!(
        piezo_summary_sans_timing(&d.join("full")),
        piezo_summary_sans_timing(&d.join("merged"))
    );
    assert_eq!(m.summary["rollouts_run"], 585);
    for f in ["stability_map.png", "best_placement.png", "j1_delay_2.png"] {
        assert!(d.join("merged").join(f).is_file(), "{f}");
    }
    // Two shards missing: merged but incomplete, no plots.
    let part = piezo_merge(&dirs[..1], &d.join("part")).unwrap();
    assert!(!part.complete && !d.join("part/stability_map.png").exists());
}

/// Piezo sweeps: stopped after 100 rollouts (with a torn last line, as a killed process
/// leaves it), refused without `resume` or `force`, then resumed: results.csv and
/// summary.json equal the uninterrupted run's.
#[test]
fn piezo_stopped_then_resumed_equals_uninterrupted() {
    use flexarm::piezo::batch::sweep::{PiezoSweep, run};
    let d = tmp("piezo_resume");
    let sweep = PiezoSweep::load(&write_piezo_sweep(&d)).unwrap();
    run(&sweep, &piezo_opts(d.join("full"))).unwrap();
    let mut o = piezo_opts(d.join("part"));
    o.stop_after = Some(100);
    let r = run(&sweep, &o).unwrap();
    assert_eq!((r.metrics.len(), r.complete), (100, false));
    assert_eq!(r.summary["complete"], false);
    let err = run(&sweep, &piezo_opts(d.join("part")))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("results.csv") && err.contains("--resume"),
        "{err}"
    );
    let rp = d.join("part/results.csv");
    let mut text = read(&rp);
    text.push_str("100,0.025000,-3000000,0,0,0.3");
    std::fs::write(&rp, text).unwrap();
    let mut o = piezo_opts(d.join("part"));
    o.resume = true;
    o.stop_after = Some(200);
    assert_eq!(run(&sweep, &o).unwrap().ran, 200);
    o.stop_after = None;
    let r = run(&sweep, &o).unwrap();
    assert!(r.complete);
    assert_eq!(r.ran, 285);
    assert_eq!(read(&d.join("full/results.csv")), read(&rp));
    assert_eq!(
        piezo_summary_sans_timing(&d.join("full")),
        piezo_summary_sans_timing(&d.join("part"))
    );
    assert_eq!(r.summary["rollouts_run"], 585);
    // Nor can a changed sweep file (16 gains instead of 15) resume or merge these rows.
    let changed = write_small_piezo_sweep(&d, "changed.toml", 40, 0.3, 16, 3, 0.5);
    let changed = PiezoSweep::load(&changed).unwrap();
    let mut o = piezo_opts(d.join("part"));
    o.resume = true;
    let e = run(&changed, &o).unwrap_err().to_string();
    assert!(
        e.contains("changed since") && e.contains("rollout 1 "),
        "{e}"
    );
    assert_eq!(read(&d.join("full/results.csv")), read(&rp));
    // A shard cannot resume another shard's rows.
    let mut o = piezo_opts(d.join("part"));
    o.resume = true;
    o.shard = Some(Shard { index: 1, count: 2 });
    assert!(
        run(&sweep, &o)
            .unwrap_err()
            .to_string()
            .contains("another shard")
    );
    // --force starts over.
    let mut o = piezo_opts(d.join("part"));
    o.force = true;
    o.stop_after = Some(7);
    assert_eq!(run(&sweep, &o).unwrap().metrics.len(), 7);
}

/// A small piezo sweep with `[monte_carlo]`: 13 positions × 5 gains × 2 delays × 4 plants
/// (520 rollouts of 0.5 s) under uncertain damping, d31 and beam thickness.
fn write_piezo_mc_sweep(dir: &Path, name: &str, mc: &str) -> PathBuf {
    let p = write_small_piezo_sweep(dir, name, 40, 0.3, 5, 2, 0.5);
    let text = read(&p);
    std::fs::write(&p, format!("{text}\n{mc}")).unwrap();
    p
}

const PIEZO_MC: &str = r#"[monte_carlo]
samples = 4
seed = 3
zeta = { uniform = [0.005, 0.02] }
"patch.d31_m_per_v" = { uniform_scale = [0.8, 1.2] }
"beam.thickness_m" = { normal = { mean_scale = 1.0, std_scale = 0.02 } }
[objectives]
robust = "worst"
report = ["mean", "cvar95"]
"#;

/// Piezo sweeps with `[monte_carlo]` go through the same engine as the arm sweeps: three
/// shards (whose borders fall inside grid points) merged, and a run stopped inside a grid
/// point with a torn last line then resumed, give the one run's results.csv byte for byte and
/// its summary.json (but the run fields).
#[test]
fn piezo_monte_carlo_sharded_merged_and_resumed_equal_one_run() {
    use flexarm::piezo::batch::sweep::{PiezoSweep, merge as piezo_merge, run};
    let d = tmp("piezo_mc");
    let sweep = PiezoSweep::load(&write_piezo_mc_sweep(&d, "mc.toml", PIEZO_MC)).unwrap();
    assert_eq!((sweep.grid_points(), sweep.samples()), (130, 4));
    let full = run(&sweep, &piezo_opts(d.join("full"))).unwrap();
    assert!(full.complete && full.metrics.len() == 130 && full.grid_first == 0);
    let text = read(&d.join("full/results.csv"));
    let header = text.lines().next().unwrap();
    assert!(
        header.starts_with(
            "index,grid_point,sample,seed,x_frac,gain,delay_s,delay_samples,zeta,\
             patch.d31_m_per_v,beam.thickness_m,j1,"
        ),
        "{header}"
    );
    assert_eq!(text.lines().count(), 1 + 520);
    assert_eq!(full.summary["samples"], 4);
    assert_eq!(full.summary["per_delay"].as_array().unwrap().len(), 2);
    let mut dirs = Vec::new();
    for i in 0..3 {
        let mut o = piezo_opts(d.join(format!("s{i}")));
        o.shard = Some(Shard { index: i, count: 3 });
        let r = run(&sweep, &o).unwrap();
        assert!(r.complete);
        // Shard 1 holds rollouts 173..346: grid points 44..86 are whole in it.
        if i == 1 {
            assert_eq!(
                (r.range, r.grid_first, r.metrics.len()),
                ((173, 346), 44, 42)
            );
            for (k, m) in r.metrics.iter().enumerate() {
                assert_eq!(m, &full.metrics[44 + k], "grid point {}", 44 + k);
            }
        }
        dirs.push(d.join(format!("s{i}")));
    }
    let m = piezo_merge(&dirs, &d.join("merged")).unwrap();
    assert!(m.complete);
    assert_eq!(m.best, full.best);
    assert_eq!(text, read(&d.join("merged/results.csv")));
    assert_eq!(
        piezo_summary_sans_timing(&d.join("full")),
        piezo_summary_sans_timing(&d.join("merged"))
    );
    // Stopped inside grid point 25 (rollout 101 = its sample 1), torn, resumed.
    let mut o = piezo_opts(d.join("part"));
    o.stop_after = Some(101);
    let r = run(&sweep, &o).unwrap();
    assert_eq!((r.complete, r.metrics.len()), (false, 25));
    let rp = d.join("part/results.csv");
    let mut torn = read(&rp);
    torn.push_str("101,25,1,");
    std::fs::write(&rp, torn).unwrap();
    let mut o = piezo_opts(d.join("part"));
    o.resume = true;
    let r = run(&sweep, &o).unwrap();
    assert!(r.complete && r.ran == 419);
    assert_eq!(text, read(&rp));
    assert_eq!(
        piezo_summary_sans_timing(&d.join("full")),
        piezo_summary_sans_timing(&d.join("part"))
    );
}

/// The robust value of a grid point is the aggregate of its samples' rows (recomputed here
/// from results.csv), the best grid point has the smallest one, and the sampled damping
/// reaches the model: at gain 0 (no control) J1 falls as ζ rises, sample by sample.
#[test]
fn piezo_monte_carlo_robust_values_come_from_the_samples() {
    use flexarm::piezo::batch::sweep::{PiezoSweep, run};
    let d = tmp("piezo_mc_robust");
    let only_zeta = "[monte_carlo]\nsamples = 4\nseed = 3\nzeta = { uniform = [0.005, 0.02] }\n\
                     [objectives]\nreport = [\"mean\", \"cvar95\"]\n";
    let sweep = PiezoSweep::load(&write_piezo_mc_sweep(&d, "mc.toml", only_zeta)).unwrap();
    let o = run(&sweep, &piezo_opts(d.join("out"))).unwrap();
    let mut rdr = csv::Reader::from_path(d.join("out/results.csv")).unwrap();
    let h = rdr.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (cg, cz, cgain, cj1, cst) = (
        col("grid_point"),
        col("zeta"),
        col("gain"),
        col("j1"),
        col("stable"),
    );
    let mut per_point: Vec<Vec<f64>> = vec![Vec::new(); 130];
    let mut free: Vec<Vec<(f64, f64)>> = vec![Vec::new(); 130];
    for rec in rdr.records() {
        let rec = rec.unwrap();
        let g: usize = rec[cg].parse().unwrap();
        let j1: f64 = rec[cj1].parse().unwrap();
        per_point[g].push(if &rec[cst] == "true" {
            j1
        } else {
            f64::INFINITY
        });
        if rec[cgain].parse::<f64>().unwrap() == 0.0 {
            free[g].push((rec[cz].parse().unwrap(), j1));
        }
    }
    let mut stable_points = 0;
    for (g, v) in per_point.iter().enumerate() {
        assert_eq!(v.len(), 4);
        let worst = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if worst.is_finite() {
            stable_points += 1;
            assert_eq!(o.metrics[g].j1, worst, "grid point {g}");
            assert!(o.metrics[g].stable);
        } else {
            assert!(!o.metrics[g].stable && o.metrics[g].j1.is_infinite());
        }
    }
    assert!(stable_points > 20, "{stable_points} stable grid points");
    let b = o.best.unwrap();
    let best_worst = o.metrics[b].j1;
    assert!(o.metrics.iter().all(|m| !m.stable || m.j1 >= best_worst));
    let s = &o.summary["best"];
    assert_eq!(s["grid_point"], b);
    let mean = s["report"]["mean"].as_f64().unwrap();
    let cvar = s["report"]["cvar95"].as_f64().unwrap();
    let direct_mean = per_point[b].iter().sum::<f64>() / 4.0;
    assert!(
        (mean - direct_mean).abs() <= 1e-15 * direct_mean,
        "{mean} vs {direct_mean}"
    );
    assert!(
        mean <= best_worst && cvar == best_worst,
        "{mean} {cvar} {best_worst}"
    );
    // Gain 0: the free decay; more damping, smaller RMS tip deflection.
    let mut checked = 0;
    for v in free.iter().filter(|v| !v.is_empty()) {
        let mut v = v.clone();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in v.windows(2) {
            assert!(
                w[1].1 < w[0].1,
                "ζ {} → {}: J1 {} → {}",
                w[0].0,
                w[1].0,
                w[0].1,
                w[1].1
            );
        }
        checked += 1;
    }
    assert_eq!(checked, 26);
}

/// `[monte_carlo]` with a distribution that draws the nominal value every time: each grid
/// point's samples equal the nominal sweep's rollout bit for bit, so the robust metrics are
/// the plain sweep's (an unstable point becomes J1 = +∞).
#[test]
fn piezo_monte_carlo_of_the_nominal_value_equals_the_plain_sweep() {
    use flexarm::piezo::batch::sweep::{PiezoSweep, run};
    let d = tmp("piezo_mc_nominal");
    let plain = PiezoSweep::load(&write_small_piezo_sweep(
        &d,
        "plain.toml",
        40,
        0.3,
        5,
        2,
        0.5,
    ))
    .unwrap();
    let mc = PiezoSweep::load(&write_piezo_mc_sweep(
        &d,
        "mc.toml",
        "[monte_carlo]\nsamples = 3\nzeta = { uniform = [0.01, 0.01] }\n",
    ))
    .unwrap();
    assert_eq!(plain.config.zeta, 0.01);
    let a = run(&plain, &piezo_opts(d.join("plain"))).unwrap();
    let b = run(&mc, &piezo_opts(d.join("mc"))).unwrap();
    assert_eq!(a.metrics.len(), b.metrics.len());
    for (g, (x, y)) in a.metrics.iter().zip(&b.metrics).enumerate() {
        assert_eq!(x.stable, y.stable, "grid point {g}");
        if x.stable {
            assert_eq!(
                (x.j1.to_bits(), x.j2.to_bits()),
                (y.j1.to_bits(), y.j2.to_bits())
            );
        } else {
            assert!(y.j1.is_infinite());
        }
        assert_eq!(x.steps * 3, y.steps);
    }
    assert_eq!(a.best, b.best);
}

/// Bad `[monte_carlo]` and `[objectives]` tables of a piezo sweep name the file and the key.
#[test]
fn piezo_monte_carlo_errors_name_the_key() {
    use flexarm::piezo::batch::sweep::PiezoSweep;
    let d = tmp("piezo_mc_bad");
    for (mc, key) in [
        (
            "[monte_carlo]\nsamples = 0\nzeta = { uniform = [0.0, 0.1] }\n",
            "monte_carlo.samples",
        ),
        (
            "[monte_carlo]\nzeta = { uniform = [0.0, 0.1] }\n",
            "monte_carlo.samples",
        ),
        ("[monte_carlo]\nsamples = 2\n", "no uncertain key"),
        (
            "[monte_carlo]\nsamples = 2\ndamping = { uniform = [0.0, 0.1] }\n",
            "monte_carlo.damping",
        ),
        (
            "[monte_carlo]\nsamples = 2\nbeam.thickness_m = { uniform = [0.001, 0.002] }\n",
            "quote a dotted key",
        ),
        (
            "[monte_carlo]\nsamples = 2\n\"hub.tip_mass_kg\" = { uniform = [0.1, 0.2] }\n",
            "no hub",
        ),
        (
            "[monte_carlo]\nsamples = 2\nzeta = { uniform = [0.1, 0.0] }\n",
            "monte_carlo.\"zeta\"",
        ),
        ("[objectives]\nminimize = [\"j3\"]\n", "objectives.minimize"),
        ("[objectives]\nrobust = \"median\"\n", "median"),
    ] {
        let p = write_piezo_mc_sweep(&d, "bad_mc.toml", mc);
        let e = PiezoSweep::load(&p).unwrap_err().to_string();
        assert!(e.contains("bad_mc.toml") && e.contains(key), "{mc}: {e}");
    }
    // A draw the model refuses (a negative thickness) names the sample and its values.
    let p = write_piezo_mc_sweep(
        &d,
        "neg.toml",
        "[monte_carlo]\nsamples = 2\n\"beam.thickness_m\" = { uniform = [-0.002, -0.001] }\n",
    );
    let s = PiezoSweep::load(&p).unwrap();
    let e = s.tables().unwrap_err().to_string();
    assert!(
        e.contains("neg.toml") && e.contains("monte_carlo sample 0 (beam.thickness_m = -0.00"),
        "{e}"
    );
}

/// A folder without a sweep's results.csv but with a file of a name the sweep writes (a
/// user's summary.json) is refused without `force`, for both families and before anything is
/// written; the user's file is left as it was. `force` replaces it.
#[test]
fn a_users_file_of_a_sweep_output_name_is_not_overwritten() {
    let d = tmp("users_summary");
    let f = write_sweep(&d, SWEEP);
    let spec = SweepSpec::load(&f).unwrap();
    let out = d.join("mine");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("summary.json"), "my notes\n").unwrap();
    let e = run_sweep(&spec, &opts(out.clone(), 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("summary.json") && e.contains("--force"), "{e}");
    assert_eq!(read(&out.join("summary.json")), "my notes\n");
    assert!(!out.join("results.csv").exists());
    let mut o = opts(out.clone(), 1);
    o.force = true;
    assert!(run_sweep(&spec, &o).unwrap().complete);
    assert_ne!(read(&out.join("summary.json")), "my notes\n");
    // The piezo family goes through the same engine.
    use flexarm::piezo::batch::sweep::{PiezoSweep, run};
    let sweep = PiezoSweep::load(&write_piezo_sweep(&d)).unwrap();
    let pout = d.join("pmine");
    std::fs::create_dir_all(&pout).unwrap();
    std::fs::write(pout.join("stability_map.png"), "not a png\n").unwrap();
    let e = run(&sweep, &piezo_opts(pout.clone()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("stability_map.png"), "{e}");
    assert_eq!(read(&pout.join("stability_map.png")), "not a png\n");
}
