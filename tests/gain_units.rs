//! Gain units of the link PIDs (thesis ch.4 eq.5–8) and the compensators' assumed friction.
//!
//! The linearized closed loop of the rigid controller on a rigid-joint arm has the poles of the
//! thesis' error equation (D + J) ë + K_D ė + K_P e + K_I ∫e = 0 with torque gains, and those
//! of e⃛ + K_D ë + K_P ė + K_I e = 0 with unit-inertia gains. On the flexible TRLFJ the
//! thesis' gains are unstable as torques and stable as unit-inertia gains: the default.

use flexarm::control::stability::{error_equation_poles, linearize};
use flexarm::model::{Model, urdf};
use flexarm::scenario::build::build_controller;
use flexarm::scenario::{Scenario, ScenarioError, parse_spec};
use nalgebra::{Complex, DMatrix};
use std::path::Path;

fn load(name: &str) -> Model {
    urdf::load_file(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("urdf")
            .join(name),
    )
    .unwrap()
}

fn scenario(model: Model, robot: &str, body: &str) -> Result<Scenario, ScenarioError> {
    let text = format!(
        "name = \"t\"\nrobot = \"../urdf/{robot}\"\n[simulation]\ndt = 1e-4\nduration = 1.0\n{body}"
    );
    let spec = parse_spec(&text, "t.toml")?;
    Scenario::assemble(spec, "t.toml".into(), model)
}

/// Every pole of `a` has a partner in `b` within `tol` (relative to its magnitude), and the
/// counts agree.
fn same_poles(a: &[Complex<f64>], b: &[Complex<f64>], tol: f64) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} poles vs {}", a.len(), b.len()));
    }
    for p in a {
        let d = b
            .iter()
            .map(|q| (p - q).norm())
            .fold(f64::INFINITY, f64::min);
        if d > tol * p.norm().max(1.0) {
            return Err(format!("pole {p} has no match in {b:?}"));
        }
    }
    Ok(())
}

/// The rigid controller, no compensator, on the TRLFJ with its springs removed (rigid joints:
/// the rotor inertia rides on the link), linearized at q = (0.3, 0.8).
fn rigid_loop(units: Option<&str>) -> (Vec<Complex<f64>>, DMatrix<f64>) {
    let model = load("trlfj.urdf").with_joints_edited(|_, j| j.compliance = None);
    let units = units.map_or(String::new(), |u| format!("gain_units = \"{u}\"\n"));
    let sc = scenario(
        model,
        "trlfj.urdf",
        &format!(
            "[plant]\nfriction = \"none\"\n[controller]\nkind = \"rigid\"\n{units}\
             gains = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}\n"
        ),
    )
    .unwrap();
    let c = build_controller(&sc).unwrap();
    let q = [0.3, 0.8];
    let lin = linearize(&c, &sc.plant_dynamics, &q, &[]).unwrap();
    // The plant's own mass matrix at q (rigid joints: D + J on the diagonal).
    let mut data = sc.plant_dynamics.data();
    let x = nalgebra::DVector::from_column_slice(&q);
    sc.plant_dynamics.mass_matrix(&mut data, &x);
    (lin.poles, data.mass().clone())
}

const GAINS: [[f64; 3]; 2] = [[300.0, 40.0, 1.0], [60.0, 5.0, 1.0]];

#[test]
fn torque_gains_give_the_thesis_error_equation() {
    let (poles, mass) = rigid_loop(Some("torque"));
    let thesis = error_equation_poles(&mass, &GAINS).unwrap();
    // Central differences of a loop that is linear at rest: agreement to ~1e-7 relative
    // (measured ≲ 1e-8); 1e-6 leaves room for the eigen-solver on a stiff (10⁻²…10³ 1/s) set.
    same_poles(&poles, &thesis, 1e-6).unwrap();
    // The unit-inertia reading is a different loop.
    let unit = error_equation_poles(&DMatrix::identity(2, 2), &GAINS).unwrap();
    assert!(same_poles(&poles, &unit, 1e-3).is_err());
}

#[test]
fn unit_inertia_gains_give_the_unit_inertia_equation() {
    let (poles, _) = rigid_loop(Some("unit_inertia"));
    let unit = error_equation_poles(&DMatrix::identity(2, 2), &GAINS).unwrap();
    same_poles(&poles, &unit, 1e-6).unwrap();
    let (default, _) = rigid_loop(None);
    same_poles(&poles, &default, 1e-9).unwrap();
}

/// Largest real part of the linearized loop of `kind` on the flexible TRLFJ at q = (0.5, 0.5)
/// with the thesis' gains in `units`, the LuGre-PD motor PD (shoulder [500, 40], elbow
/// [15, 8]) and the friction's viscous part (mean of the two directions) as motor dampers.
fn flexible_trlfj_max_real(kind: &str, units: &str) -> f64 {
    let model = load("trlfj.urdf");
    let viscous: Vec<f64> = model
        .joints
        .iter()
        .map(|j| {
            j.friction
                .map_or(0.0, |f| 0.5 * (f.positive.viscous + f.negative.viscous))
        })
        .collect();
    let key = if kind == "swarm" {
        "initial_gains"
    } else {
        "gains"
    };
    let sc = scenario(
        model,
        "trlfj.urdf",
        &format!(
            "[plant]\nfriction = \"none\"\n[controller]\nkind = \"{kind}\"\ngain_units = \"{units}\"\n\
             {key} = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}\n\
             compensator = {{ kind = \"lugre_pd\", gains = {{ shoulder = [500.0, 40.0], elbow = [15.0, 8.0] }} }}\n"
        ),
    )
    .unwrap();
    let c = build_controller(&sc).unwrap();
    linearize(&c, &sc.plant_dynamics, &[0.5, 0.5], &viscous)
        .unwrap()
        .max_real()
}

#[test]
fn thesis_gains_are_unstable_as_torques_and_stable_as_unit_inertia_gains() {
    for kind in ["rigid", "composite", "swarm"] {
        // Measured: torque +1.69 (rigid, swarm) / +1.50 (composite) 1/s at ≈ 4.6 Hz;
        // unit-inertia −3.5e-4 1/s (the slow integral pole).
        let torque = flexible_trlfj_max_real(kind, "torque");
        let unit = flexible_trlfj_max_real(kind, "unit_inertia");
        assert!(torque > 1.0, "{kind}: torque gains max Re {torque}");
        assert!(
            unit < 0.0 && unit > -1e-3,
            "{kind}: unit-inertia max Re {unit}"
        );
    }
    // Hence the default (the thesis ran these gains stably).
    assert_eq!(
        flexarm::control::pid::GainUnits::default(),
        flexarm::control::pid::GainUnits::UnitInertia
    );
}

#[test]
fn model_friction_errors_are_reported_and_use_the_true_friction() {
    let srlfj = || load("srlfj.urdf");
    let comp = "[controller]\nkind = \"rigid\"\ngains = { joint = [10.0, 1.0, 0.0] }\n\
                compensator = { kind = \"lugre_pd\", gains = { joint = [0.0, 0.0] } }\n";
    // A frictionless plant has no friction to scale: an error naming the key, not a silently
    // empty compensator map (the old behaviour).
    let err = scenario(
        srlfj(),
        "srlfj.urdf",
        &format!("[plant]\nfriction = \"none\"\n[plant.model_friction.joint]\nscale = 1.1\n{comp}"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("plant.model_friction.joint") && err.contains("plant.friction = \"none\""),
        "{err}"
    );
    // An explicit preset works on a frictionless plant.
    let sc = scenario(
        srlfj(),
        "srlfj.urdf",
        &format!(
            "[plant]\nfriction = \"none\"\n[plant.model_friction.joint]\npreset = \"srlfj\"\n{comp}"
        ),
    )
    .unwrap();
    assert_eq!(sc.true_friction(0), None);
    assert_eq!(sc.model_friction(0), flexarm::friction::preset("srlfj"));
    // With friction, the scale applies on top of the true friction — including its
    // [plant.true_friction] changes (the validation's base and the run's base are the same).
    let sc = scenario(
        srlfj(),
        "srlfj.urdf",
        &format!(
            "[plant.true_friction.joint]\nstiction = 2.0\n[plant.model_friction.joint]\nscale = 1.1\n{comp}"
        ),
    )
    .unwrap();
    let t = sc.true_friction(0).unwrap();
    let m = sc.model_friction(0).unwrap();
    assert_eq!(t.positive.stiction, 2.0);
    assert!((m.positive.stiction - 2.2).abs() < 1e-12);
    assert!((m.positive.coulomb - 1.1 * t.positive.coulomb).abs() < 1e-12);
    // A bad override value is an error naming the key on a plant with friction too.
    let err = scenario(
        srlfj(),
        "srlfj.urdf",
        &format!("[plant.model_friction.joint]\nscale = -1.0\n{comp}"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("plant.model_friction.joint") && err.contains("scale"),
        "{err}"
    );
}
