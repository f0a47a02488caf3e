//! The realistic plant options: encoder quantization, filtered velocities, torque limits,
//! sampled control with zero-order hold, and the true/model friction split.

use flexarm::control::plant::{NativePlant, SensedPlant, SensorOptions, low_pass};
use flexarm::control::{Measurement, Plant, Unstable};
use flexarm::scenario::{Scenario, ScenarioError, parse_spec, runner};
use std::path::Path;

/// A scripted plant: position ramps at 1 rad/s, velocity exact; records the applied torque.
struct Ramp {
    t: f64,
    tau: Vec<f64>,
}

impl Plant for Ramp {
    fn joint_names(&self) -> Vec<String> {
        vec!["j".into()]
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn measure(&mut self) -> Measurement {
        self.truth()
    }
    fn truth(&self) -> Measurement {
        Measurement {
            t: self.t,
            q_link: vec![0.1234 + self.t],
            q_motor: vec![0.1234 + 2.0 * self.t],
            v_link: vec![1.0],
            v_motor: vec![2.0],
            ..Default::default()
        }
    }
    fn apply(&mut self, tau: &[f64]) {
        self.tau = tau.to_vec();
    }
    fn applied(&self) -> Vec<f64> {
        self.tau.clone()
    }
    fn friction_torques(&self) -> Vec<f64> {
        vec![0.0]
    }
    fn advance(&mut self, d: f64) -> Result<(), Unstable> {
        self.t += d;
        Ok(())
    }
}

#[test]
fn encoders_quantize_from_the_start_position_and_velocities_are_filtered_differences() {
    let res = 0.0015;
    let mut p = SensedPlant::new(
        Ramp {
            t: 0.0,
            tau: vec![0.0],
        },
        SensorOptions {
            encoder_resolution: Some(res),
            velocity_filter_hz: Some(50.0),
            torque_limit: vec![2.0],
            velocity_observer_hz: None,
        },
    );
    let dt = 1e-3;
    let mut last = Measurement::default();
    for k in 0..400 {
        let m = p.measure();
        let truth = p.truth();
        // Counts are whole multiples of the resolution away from the start position.
        let counts = (m.q_link[0] - 0.1234) / res;
        assert!(
            (counts - counts.round()).abs() < 1e-9,
            "not a whole count at step {k}"
        );
        assert!((m.q_link[0] - truth.q_link[0]).abs() <= 0.5 * res + 1e-12);
        last = m;
        p.advance(dt).unwrap();
    }
    // After 0.4 s (20 filter time constants) the filtered difference of a 1 rad/s ramp is
    // 1 rad/s up to the quantization of one step's difference (res/dt = 1.5 rad/s, averaged).
    assert!(
        (last.v_link[0] - 1.0).abs() < 0.05,
        "filtered link velocity {}",
        last.v_link[0]
    );
    assert!(
        (last.v_motor[0] - 2.0).abs() < 0.05,
        "filtered motor velocity {}",
        last.v_motor[0]
    );
    // Saturation: the applied torque is clamped to ±2 N·m.
    p.apply(&[5.0]);
    assert_eq!(p.applied(), vec![2.0]);
    p.apply(&[-7.0]);
    assert_eq!(p.applied(), vec![-2.0]);
    p.apply(&[1.5]);
    assert_eq!(p.applied(), vec![1.5]);
}

#[test]
fn low_pass_has_the_first_order_step_response() {
    // y after time T of a unit step through 1/(τ s + 1), τ = 1/(2π f_c): 1 − e^{−T/τ}.
    let (fc, dt) = (10.0, 1e-4);
    let mut y = 0.0;
    let n = 159; // ≈ one time constant
    for _ in 0..n {
        y = low_pass(y, 1.0, fc, dt);
    }
    let t = n as f64 * dt;
    let expect = 1.0 - (-t * 2.0 * std::f64::consts::PI * fc).exp();
    assert!((y - expect).abs() < 1e-12, "{y} vs {expect}");
}

fn appii_spec(extra: &str) -> Result<Scenario, ScenarioError> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text =
        std::fs::read_to_string(root.join("scenarios/trlfj_appII_open_loop.toml")).unwrap() + extra;
    let model = flexarm::model::urdf::load_file(&root.join("urdf/trlfj.urdf")).unwrap();
    let text = text.replace("tip_link = \"payload\"", "tip_link = \"tip\"");
    Scenario::assemble(parse_spec(&text, "p.toml")?, "p.toml".into(), model)
}

#[test]
fn sampled_control_holds_the_torque_between_samples_and_saturation_is_recorded() {
    // Open-loop torque ramp 10 N·m/s, control at 100 Hz, limit 0.5 A × 1.31 N·m/A on the elbow.
    let sc = appii_spec(
        "\n[plant]\ncontrol_rate_hz = 100\ncurrent_limit_a = { elbow = 0.5 }\n\
         torque_constant_nm_per_a = { elbow = 1.31 }\n",
    )
    .unwrap();
    let mut spec = sc.spec.clone();
    spec.controller = flexarm::scenario::ControllerSpec::OpenLoop {
        torque: [(
            "elbow".to_string(),
            flexarm::scenario::SignalSpec::Signal(
                flexarm::control::trajectory::ReferenceSpec::Ramp {
                    start: 0.0,
                    rate: 10.0,
                    start_time: 0.0,
                    end_time: None,
                },
            ),
        )]
        .into_iter()
        .collect(),
    };
    let sc = sc.with_spec(spec).unwrap();
    let r = runner::run(&sc, runner::RunOptions::default()).unwrap();
    let s = &r.series;
    // One row per 10 ms control period; the applied torque is the sample at the period start
    // (zero-order hold), saturated at 0.655 N·m.
    let dt = s.t[1] - s.t[0];
    assert!((dt - 0.01).abs() < 1e-12, "rows every {dt} s");
    for (k, &t) in s.t.iter().enumerate() {
        let want = (10.0 * t).min(0.5 * 1.31);
        assert!(
            (s.tau_motor[1][k] - want).abs() < 1e-9,
            "t = {t}: {} vs {want}",
            s.tau_motor[1][k]
        );
    }
}

#[test]
fn plant_options_are_validated() {
    for (extra, key) in [
        (
            "\n[plant]\ncontrol_rate_hz = 3000\n",
            "plant.control_rate_hz",
        ),
        (
            "\n[plant]\nencoder_resolution_rad = -1.0\n",
            "plant.encoder_resolution_rad",
        ),
        (
            "\n[plant]\ncurrent_limit_a = { elbow = 1.0 }\n",
            "plant.current_limit_a.elbow",
        ),
        (
            "\n[plant.true_friction.elbow]\nsigma0 = 0.0\n",
            "plant.true_friction.elbow",
        ),
        (
            "\n[plant.true_friction.elbow]\nstribeck_velocity = 0.0\n",
            "plant.true_friction.elbow",
        ),
        (
            "\n[plant.true_friction.elbow]\nstiction = -1.0\n",
            "plant.true_friction.elbow",
        ),
        (
            "\n[plant.model_friction.elbow]\npreset = \"nope\"\n",
            "plant.model_friction.elbow",
        ),
        (
            "\n[plant.model_friction.wrist]\nscale = 1.1\n",
            "plant.model_friction.wrist",
        ),
    ] {
        match appii_spec(extra) {
            Err(e) => {
                let s = e.to_string();
                assert!(s.contains(key) && s.contains("p.toml"), "{s}");
            }
            Ok(_) => panic!("accepted: {extra}"),
        }
    }
}

#[test]
fn true_and_model_friction_overrides_apply_on_top_of_the_urdf() {
    let sc = appii_spec(
        "\n[plant.true_friction.shoulder]\nstiction_end = 1.5\nsigma0 = 1e6\n\
         [plant.model_friction.shoulder]\nscale = 1.1\n\
         [plant.model_friction.elbow]\npreset = \"srlfj\"\nmodel = \"stribeck\"\n",
    )
    .unwrap();
    let urdf = flexarm::friction::preset("trlfj_shoulder").unwrap();
    let t = sc.true_friction(0).unwrap();
    assert_eq!(t.sigma0, 1e6);
    assert_eq!(t.stiction_end, Some((1.5, 1.5)));
    assert_eq!(t.positive.coulomb, urdf.positive.coulomb);
    let m = sc.model_friction(0).unwrap();
    assert!((m.positive.coulomb - 1.1 * urdf.positive.coulomb).abs() < 1e-12);
    assert!((m.negative.viscous - 1.1 * urdf.negative.viscous).abs() < 1e-12);
    let e = sc.model_friction(1).unwrap();
    assert_eq!(e.kind, flexarm::friction::FrictionKind::Stribeck);
    assert_eq!(
        e.positive.coulomb,
        flexarm::friction::preset("srlfj").unwrap().positive.coulomb
    );
    // friction = "none" removes the plant's friction but keeps an explicit model friction.
    let sc = appii_spec(
        "\n[plant]\nfriction = \"none\"\n[plant.model_friction.elbow]\npreset = \"srlfj\"\n",
    )
    .unwrap();
    assert!(sc.true_friction(1).is_none());
    assert!(sc.model_friction(1).is_some());
    let sim = runner::build_simulator(&sc);
    assert!(sim.friction_joints().is_empty());
    let _ = NativePlant::new(sim.clone(), sim.rest_state());
}

/// The tracking observer follows a constant velocity without steady-state error (a type-2
/// loop), and on a quantized slow ramp its velocity noise is below the filtered difference's
/// at the same bandwidth (second- vs first-order roll-off of the quantization steps).
#[test]
fn tracking_observer_tracks_a_ramp_and_attenuates_quantization() {
    use flexarm::control::plant::{TrackingObserver, low_pass};
    let (h, v, fo) = (1e-3, 0.7, 50.0);
    let mut o = TrackingObserver::default();
    for k in 1..=2000 {
        o.update(v * k as f64 * h, h, fo);
    }
    // Exact samples of a ramp: the error decays as (1 − ω_o h)^k ≈ e^{−628 t}: gone by 2 s.
    assert!((o.omega - v).abs() < 1e-9, "ω̂ = {}", o.omega);
    assert!((o.theta - v * 2.0).abs() < 1e-9);
    // Quantized slow ramp (0.3 rad/s: one 0.0015 rad count every 5 ms).
    let (res, v) = (0.0015, 0.3);
    let q = |t: f64| (v * t / res).round() * res;
    let mut o = TrackingObserver {
        theta: 0.0,
        omega: v,
    };
    let (mut vf, mut prev) = (v, 0.0);
    let (mut e_obs, mut e_flt) = (0.0, 0.0);
    let n = 4000;
    for k in 1..=n {
        let y = q(k as f64 * h);
        o.update(y, h, fo);
        vf = low_pass(vf, (y - prev) / h, fo, h);
        prev = y;
        if k > 1000 {
            e_obs += (o.omega - v).powi(2);
            e_flt += (vf - v).powi(2);
        }
    }
    let (e_obs, e_flt) = ((e_obs / 3000.0).sqrt(), (e_flt / 3000.0).sqrt());
    println!("RMS velocity error: observer {e_obs:.4}, filtered difference {e_flt:.4} rad/s");
    assert!(e_obs < 0.8 * e_flt, "observer {e_obs}, filter {e_flt}");
}
