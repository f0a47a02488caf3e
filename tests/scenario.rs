//! Scenario files, the runner and its outputs.
// Checks the PNG figures runs write: needs the `plots` feature.
#![cfg(feature = "plots")]

use flexarm::scenario::{Scenario, ScenarioError, parse_spec, report, runner};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn shipped_scenarios_load() {
    for e in std::fs::read_dir(root().join("scenarios")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            // Sweep and tune files (a top-level `base` scenario) are checked by their own
            // tests (tests/sweep.rs, tests/tune.rs).
            let text = std::fs::read_to_string(&p).unwrap();
            let table: toml::Table = toml::from_str(&text).unwrap();
            if table.contains_key("base") {
                continue;
            }
            // FLP piezo-beam files (`[beam]` + `[patch]`) are `flexarm::piezo::FlpFile`s,
            // checked in src/piezo/tests.rs.
            if table.contains_key("beam") && table.contains_key("patch") {
                continue;
            }
            // Piezo sweeps (`kind = "piezo"`) are checked in src/piezo/batch/sweep.rs' tests.
            if table.contains_key("piezo") {
                continue;
            }
            Scenario::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
}

#[test]
fn unknown_keys_are_errors_naming_the_key() {
    let base =
        std::fs::read_to_string(root().join("scenarios/trlfj_appII_open_loop.toml")).unwrap();
    let cases = [
        (
            base.replace("duration = 2.0", "duration = 2.0\ndurration = 3.0"),
            "durration",
        ),
        (base.replace("gravity =", "gravityy ="), "gravityy"),
        (
            base.replace("kind = \"open_loop\"", "kind = \"open_loop\"\ngain = 3"),
            "gain",
        ),
        (
            base.replace("integrator = \"rk4\"", "integrator = \"rk5\""),
            "rk5",
        ),
        (
            base.replace("rotor_coupling = \"full\"", "rotor_coupling = \"fulll\""),
            "fulll",
        ),
    ];
    for (text, key) in cases {
        let err = parse_spec(&text, "test.toml").unwrap_err().to_string();
        assert!(err.contains("test.toml") && err.contains(key), "{err}");
    }
}

#[test]
fn bad_values_are_errors_naming_the_key() {
    let base =
        std::fs::read_to_string(root().join("scenarios/trlfj_appII_open_loop.toml")).unwrap();
    let model = || flexarm::model::urdf::load_file(&root().join("urdf/trlfj_appII.urdf")).unwrap();
    let cases = [
        (base.replace("dt = 1e-4", "dt = -1e-4"), "simulation.dt"),
        (
            base.replace("duration = 2.0", "duration = 0.0"),
            "simulation.duration",
        ),
        (
            base.replace("shoulder = 0.3", "shouldr = 0.3"),
            "controller.torque.shouldr",
        ),
        (
            base.replace("tip_link = \"payload\"", "tip_link = \"nothing\""),
            "tip_link",
        ),
        (
            base.clone()
                + "\n[trajectory]\nelbow = { kind = \"polynomial\", order = 4, target = 1.0, duration = 2.0 }\n",
            "trajectory.elbow",
        ),
        (
            // unstable above 131.8 Hz at 1 kHz sampling (TrackingObserver::max_stable_hz)
            base.clone() + "\n[plant]\ncontrol_rate_hz = 1000.0\nvelocity_observer_hz = 140.0\n",
            "plant.velocity_observer_hz",
        ),
        (
            // without a control rate it samples every step (1e-4 s): below 1318 Hz
            base.clone() + "\n[plant]\nvelocity_observer_hz = 1400.0\n",
            "plant.velocity_observer_hz",
        ),
    ];
    for (text, key) in cases {
        let spec = parse_spec(&text, "t.toml").unwrap();
        match Scenario::assemble(spec, "t.toml".into(), model()) {
            Err(e @ ScenarioError::Invalid { .. }) => {
                let s = e.to_string();
                assert!(s.contains(key) && s.contains("t.toml"), "{s}");
            }
            other => panic!("expected an error for {key}, got {other:?}"),
        }
    }
}

#[test]
fn run_writes_the_three_outputs_with_the_documented_columns() {
    let sc = Scenario::builtin();
    let res = runner::run(&sc, runner::RunOptions::default()).unwrap();
    assert!(res.summary.stable);
    assert_eq!(res.summary.steps, 20_000);
    assert_eq!(res.summary.rotor_coupling, "full");
    let dir = tmpdir("run");
    let files = report::write_all(&dir, &res).unwrap();
    for f in [
        "timeseries.csv",
        "summary.json",
        "angles.png",
        // open loop without desired motion: the spring deflection, named for what it is
        "spring_deflection.png",
        "torque.png",
        "tip.png",
    ] {
        let p = dir.join(f);
        assert!(
            files.contains(&p) && p.metadata().unwrap().len() > 100,
            "{f}"
        );
    }
    let mut rd = csv::Reader::from_path(dir.join("timeseries.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let mut expect = vec!["t".to_string()];
    for j in ["shoulder", "elbow"] {
        for c in [
            "q_link",
            "q_motor",
            "v_link",
            "v_motor",
            "q_des",
            "tau_motor",
            "tau_friction",
        ] {
            expect.push(format!("{c}.{j}"));
        }
    }
    for c in [
        "tip_x",
        "tip_y",
        "tip_z",
        "tip_des_x",
        "tip_des_y",
        "tip_des_z",
    ] {
        expect.push(c.into());
    }
    assert_eq!(header, expect);
    // The applied torques are the scenario's, and the tip starts at the stretched arm's end.
    let first = rd.records().next().unwrap().unwrap();
    assert_eq!(first[6].parse::<f64>().unwrap(), 0.3);
    assert_eq!(first[13].parse::<f64>().unwrap(), 0.1);
    assert!((first[15].parse::<f64>().unwrap() - 1.0).abs() < 1e-12);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for k in [
        "scenario",
        "rotor_coupling",
        "integrator",
        "dt_s",
        "steps",
        "wall_time_s",
        "stable",
    ] {
        assert!(json.get(k).is_some(), "summary.json lacks {k}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tracking_metrics_follow_their_definitions() {
    // A rigid-body check of the metric code: with the motors commanded to zero torque the arm
    // stays at rest, so against a desired ramp q_d = r t the error is −r t exactly.
    let base =
        std::fs::read_to_string(root().join("scenarios/trlfj_appII_open_loop.toml")).unwrap();
    let text = base.replace("torque = { shoulder = 0.3, elbow = 0.1 }", "torque = {}")
        + "\n[trajectory]\nshoulder = { kind = \"ramp\", rate = 0.5, end_time = 2.0 }\n\
           elbow = { kind = \"ramp\", rate = -0.25, end_time = 2.0 }\n";
    let spec = parse_spec(&text, "m.toml").unwrap();
    let model = flexarm::model::urdf::load_file(&root().join("urdf/trlfj_appII.urdf")).unwrap();
    let sc = Scenario::assemble(spec, "m.toml".into(), model).unwrap();
    let res = runner::run(&sc, runner::RunOptions::default()).unwrap();
    let s = &res.summary;
    assert!((s.metrics_window_s - 2.0).abs() < 1e-12);
    for (j, r) in [(0, 0.5f64), (1, -0.25f64)] {
        let m = &s.joints[j];
        // RMSE of e = r t over [0, 2]: |r| sqrt(4/3); max |e| = 2|r|; normalized by the span 2r.
        let rmse = r.abs() * (4.0f64 / 3.0).sqrt();
        assert!((m.rmse_rad.unwrap() - rmse).abs() < 1e-3 * rmse, "{m:?}");
        assert!((m.max_abs_err_rad.unwrap() - 2.0 * r.abs()).abs() < 1e-9);
        assert!((m.max_norm_err_pct.unwrap() - 100.0).abs() < 1e-6);
        assert!((m.sse_pct.unwrap() + 100.0).abs() < 1e-6);
    }
    let tip = s.tip.as_ref().unwrap();
    assert!(tip.max_err_m > 0.0 && tip.rmse_m < tip.max_err_m);
}

#[test]
fn a_diverging_run_is_reported_unstable_without_nan_metrics() {
    let base =
        std::fs::read_to_string(root().join("scenarios/trlfj_appII_open_loop.toml")).unwrap();
    // 1e-2 s steps on 30 N·m/rad springs and 1e-3 kg·m² rotors: ω Δt ≈ 2.4 (RK4 limit 2.8)
    // is still stable; 5e-2 s is not.
    let text = base
        .replace("dt = 1e-4", "dt = 5e-2")
        .replace("duration = 2.0", "duration = 50.0")
        + "\n[trajectory]\nshoulder = { kind = \"constant\", value = 0.0 }\nelbow = { kind = \"constant\", value = 0.0 }\n";
    let spec = parse_spec(&text, "u.toml").unwrap();
    let model = flexarm::model::urdf::load_file(&root().join("urdf/trlfj_appII.urdf")).unwrap();
    let sc = Scenario::assemble(spec, "u.toml".into(), model).unwrap();
    let res = runner::run(&sc, runner::RunOptions::default()).unwrap();
    assert!(!res.summary.stable);
    let u = res.summary.unstable.as_ref().unwrap();
    assert!(u.t > 0.0 && u.t < 50.0 && !u.joint.is_empty(), "{u:?}");
    let json = serde_json::to_string(&res.summary).unwrap();
    assert!(!json.contains("NaN") && !json.contains("nan"));
    assert!(res.summary.joints.iter().all(|j| j.rmse_rad.is_none()));
    assert!(res.series.q_link.iter().flatten().all(|v| v.is_finite()));
}
