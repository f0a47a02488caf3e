//! The front door: the prelude's constructors, `Scenario::run` and the batch entry point,
//! cross-checked against the lower-level paths they wrap. Core only (no optional feature).

use flexarm::batch::params::ParamPath;
use flexarm::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn simulator_new_steps_like_the_dynamics_constructor_and_state_views_slice_x() {
    let model = Model::from_urdf_file(root().join("urdf/trlfj_appII.urdf")).unwrap();
    let mut a = Simulator::new(&model, RotorCoupling::Full, Integrator::Rk4, 1e-4).unwrap();
    let d = flexarm::dynamics::Dynamics::new(Arc::new(model.clone()), RotorCoupling::Full).unwrap();
    let mut b = Simulator::from_dynamics(d, Integrator::Rk4, 1e-4);
    let (mut sa, mut sb) = (a.rest_state(), b.rest_state());
    for _ in 0..5000 {
        assert_eq!(a.step(&mut sa, &[0.3, 0.1]), StepReport::Ok);
        b.step(&mut sb, &[0.3, 0.1]);
    }
    assert_eq!(sa, sb, "the two constructors must give the same simulator");
    let n = model.n_links();
    let m = model.n_motors();
    assert_eq!((n, m), (2, 2));
    assert_eq!(sa.q(), &sa.x.as_slice()[..n]);
    assert_eq!(sa.theta(), &sa.x.as_slice()[n..n + m]);
    assert_eq!(sa.qd(), &sa.v.as_slice()[..n]);
    assert_eq!(sa.thetad(), &sa.v.as_slice()[n..n + m]);
    assert!(sa.modes().is_empty());
    // Under a positive motor torque the motors lead the links through the springs.
    assert!(sa.theta()[0] > sa.q()[0] && sa.q()[0] > 0.0);
    // The layout the compiled model reports agrees with the views.
    let lay = a.compiled().layout();
    for (j, addr) in lay.joints.iter().enumerate() {
        assert_eq!(sa.q()[j], sa.x[addr.q]);
        assert_eq!(sa.theta()[j], sa.x[addr.theta.unwrap()]);
    }
}

#[test]
fn simulator_new_rejects_a_bad_step_and_model_loading_names_the_file() {
    let model = Model::from_urdf_file(root().join("urdf/trlfj_appII.urdf")).unwrap();
    for dt in [0.0, -1e-4, f64::NAN, f64::INFINITY] {
        let e = Simulator::new(&model, RotorCoupling::Full, Integrator::Rk4, dt).unwrap_err();
        assert!(e.to_string().contains("dt ="), "{e}");
    }
    let e = Model::from_urdf_file("urdf/no_such_robot.urdf").unwrap_err();
    assert!(e.to_string().contains("urdf/no_such_robot.urdf"), "{e}");
}

#[test]
fn names_parse_back() {
    for c in [
        RotorCoupling::Reduced,
        RotorCoupling::Full,
        RotorCoupling::Thesis,
    ] {
        assert_eq!(c.to_string().parse::<RotorCoupling>(), Ok(c));
    }
    for i in Integrator::ALL {
        assert_eq!(i.to_string().parse::<Integrator>(), Ok(i));
    }
    for b in Backend::ALL {
        assert_eq!(b.to_string().parse::<Backend>(), Ok(b));
    }
}

fn short_base() -> BaseScenario {
    BaseScenario::load(&root().join("scenarios/trlfj_swarm.toml")).unwrap()
}

fn with(base: &BaseScenario, values: &[(&str, f64)]) -> Scenario {
    let v: Vec<(ParamPath, f64)> = values
        .iter()
        .map(|(p, x)| (ParamPath::parse(p).unwrap(), *x))
        .collect();
    base.scenario_with(&v).unwrap()
}

#[test]
fn scenario_run_metrics_are_the_sweep_columns_and_equal_a_batch_rollout() {
    let base = short_base();
    let sc = with(&base, &[("simulation.duration", 0.3)]);
    let r = sc.run().unwrap();
    assert!(r.stable && r.unstable_t_s.is_none());
    assert_eq!(r.steps, 3000);
    // Every metric is one of the sweep's columns, and with a desired motion on every joint
    // all of them are there.
    let cols = flexarm::batch::rollout::metric_names(&sc);
    assert_eq!(r.metrics.keys().cloned().collect::<Vec<_>>(), cols);
    // The batch rollout (nothing recorded) gives the same numbers bit for bit.
    let rec = flexarm::batch::rollout::run_rollout(&sc).unwrap();
    assert_eq!(rec.metrics, r.metrics);
    // The time series: 0.3 s recorded every 5 control periods of 1 ms from t = 0.
    let t = &r.series.t;
    assert_eq!(t[0], 0.0);
    assert!((t[1] - 0.005).abs() < 1e-12, "{}", t[1]);
    assert!((t[t.len() - 1] - 0.3).abs() <= 0.005 + 1e-12);
    let cols = r.series.columns();
    assert_eq!(cols[0].0, "t");
    assert!(cols.iter().all(|c| c.1.len() == t.len()));
    assert!(cols.iter().any(|c| c.0 == "q_link.elbow"));
}

#[test]
fn timeseries_columns_are_the_csv_header() {
    let base = short_base();
    let r = with(&base, &[("simulation.duration", 0.05)]).run().unwrap();
    let dir = root().join("target/front_test");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("timeseries.csv");
    flexarm::scenario::report::write_timeseries(&p, &r.series).unwrap();
    let mut rd = csv::Reader::from_path(&p).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let names: Vec<String> = r.series.columns().into_iter().map(|c| c.0).collect();
    assert_eq!(header, names);
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), r.series.t.len());
    let last: f64 = rows[rows.len() - 1][0].parse().unwrap();
    // The file holds 11 significant digits (`{:.10e}`).
    let want = r.series.t[r.series.t.len() - 1];
    assert!(
        (last - want).abs() <= 1e-10 * want.abs(),
        "{last} vs {want}"
    );
}

#[test]
fn run_overrides_equals_the_scenarios_run_one_by_one() {
    let base = short_base();
    let alphas = [5.0, 20.0, 60.0];
    let scales = [0.8, 1.0, 1.25];
    let out = run_overrides(
        &base,
        &[
            ("controller.alpha", alphas.to_vec()),
            ("plant.true_friction.elbow.scale", scales.to_vec()),
            ("simulation.duration", vec![0.2; 3]),
        ],
        Backend::Cpu,
    )
    .unwrap();
    assert_eq!(out.len(), 3);
    assert!(out.complete);
    assert_eq!(out.backend, "cpu");
    assert_eq!(out.overrides["controller.alpha"], alphas.to_vec());
    for k in 0..3 {
        let sc = with(
            &base,
            &[
                ("controller.alpha", alphas[k]),
                ("plant.true_friction.elbow.scale", scales[k]),
                ("simulation.duration", 0.2),
            ],
        );
        let r = sc.run().unwrap();
        assert_eq!(out.stable[k], r.stable);
        assert_eq!(out.steps[k], r.steps);
        assert!(out.error[k].is_none());
        for (m, col) in &out.metrics {
            let want = r.metrics.get(m).copied().unwrap_or(f64::NAN);
            assert!(
                col[k] == want || (col[k].is_nan() && want.is_nan()),
                "rollout {k}, {m}: batch {} vs run {want}",
                col[k]
            );
        }
    }
    // The friction level matters: the three rollouts differ.
    let e = &out.metrics["joints.elbow.rmse_rad"];
    assert!(e[0] != e[1] && e[1] != e[2]);
}

#[test]
fn run_overrides_names_the_file_and_path_of_bad_input() {
    let base = short_base();
    let file = base.file.display().to_string();
    let e = run_overrides(
        &base,
        &[
            ("controller.alpha", vec![1.0, 2.0]),
            ("simulation.duration", vec![0.1]),
        ],
        Backend::Cpu,
    )
    .unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains(&file) && m.contains("'simulation.duration' has 1 values"),
        "{m}"
    );
    let e = run_overrides(&base, &[("controller.alpah", vec![1.0])], Backend::Cpu).unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("controller.alpah") && m.contains("controller.alpha"),
        "{m}"
    );
    let none: [(&str, Vec<f64>); 0] = [];
    assert!(matches!(
        run_overrides(&base, &none, Backend::Cpu),
        Err(BatchError::Empty { .. })
    ));
    let e = run_overrides(
        &base,
        &[
            ("controller.alpha", vec![1.0]),
            ("controller.alpha", vec![2.0]),
        ],
        Backend::Cpu,
    )
    .unwrap_err();
    assert!(matches!(e, BatchError::Duplicate { .. }), "{e}");
    // An invalid value is reported for its rollout, the others run.
    let out = run_overrides(
        &base,
        &[
            ("robot.joints.elbow.stiffness", vec![-1.0, 50.0]),
            ("simulation.duration", vec![0.05, 0.05]),
        ],
        Backend::Cpu,
    )
    .unwrap();
    assert!(!out.stable[0] && out.error[0].as_deref().unwrap().contains("stiffness"));
    assert!(out.metrics["tip.max_err_m"][0].is_nan());
    assert!(out.error[1].is_none() && out.stable[1]);
}

#[test]
fn a_cancelled_batch_returns_the_finished_prefix() {
    let base = short_base();
    let cancel = Arc::new(std::sync::atomic::AtomicBool::new(true));
    let out = flexarm::batch::front::run_overrides_with(
        &base,
        &[("simulation.duration", vec![0.05; 4])],
        &flexarm::batch::front::BatchOptions {
            backend: Backend::Cpu,
            cancel: Some(cancel),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!out.complete);
    assert_eq!(out.len(), 0);
    assert_eq!(out.overrides["simulation.duration"].len(), 0);
}

#[cfg(not(feature = "gpu"))]
#[test]
fn without_the_gpu_feature_auto_runs_on_the_cpu_and_gpu_is_refused() {
    let base = short_base();
    let o = [("simulation.duration", vec![0.02])];
    assert_eq!(
        run_overrides(&base, &o, Backend::Auto).unwrap().backend,
        "cpu"
    );
    let e = run_overrides(&base, &o, Backend::Gpu).unwrap_err();
    assert!(e.to_string().contains("without the `gpu` feature"), "{e}");
}

#[test]
fn scenario_load_takes_any_path_form() {
    let p = root().join("scenarios/trlfj_swarm.toml");
    let a = Scenario::load(&p).unwrap();
    let b = Scenario::load(p.to_str().unwrap()).unwrap();
    let c = Scenario::load(Path::new(&p)).unwrap();
    assert_eq!(a.spec.name, b.spec.name);
    assert_eq!(b.source, c.source);
}
