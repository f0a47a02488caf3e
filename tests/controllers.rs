//! Model-based controllers: composite vs rigid, the slow-manifold derivatives, fast-subsystem
//! stability.

use flexarm::control::Sample;
use flexarm::control::model_based::{
    CompositeController, ControllerError, FastGains, LinkPid, SlowModel,
};
use flexarm::control::pid::GainUnits;
use flexarm::control::trajectory::{PolyOrder, Polynomial, Reference};
use flexarm::dynamics::RotorCoupling;
use flexarm::model::{Model, urdf};
use flexarm::scenario::{Scenario, parse_spec, runner};
use std::path::Path;

fn trlfj() -> Model {
    urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/trlfj.urdf")).unwrap()
}

fn scaled(m: &Model, factor: f64) -> Model {
    m.with_joints_edited(|_, j| {
        if let Some(c) = j.compliance.as_mut() {
            c.stiffness *= factor;
        }
    })
}

fn scenario(kind: &str, model: Model, dt: f64) -> Scenario {
    let text = format!(
        r#"
name = "trlfj_{kind}"
robot = "unused.urdf"
[simulation]
dt = {dt:e}
duration = 3.0
rotor_coupling = "full"
[plant]
friction = "none"
[controller]
kind = "{kind}"
model = "full"
gains = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}
compensator = {{ kind = "lugre_pd", gains = {{ shoulder = [500.0, 40.0], elbow = [15.0, 8.0] }} }}
[trajectory]
shoulder = {{ kind = "polynomial", order = 9, target = 1.0, duration = 2.0 }}
elbow = {{ kind = "polynomial", order = 9, target = 1.0, duration = 2.0 }}
"#
    );
    Scenario::assemble(
        parse_spec(&text, "test.toml").unwrap(),
        "test.toml".into(),
        model,
    )
    .unwrap()
}

fn max_errors(kind: &str, model: Model, dt: f64) -> [f64; 2] {
    let r = runner::run(&scenario(kind, model, dt), runner::RunOptions::default()).unwrap();
    assert!(
        r.summary.stable,
        "{kind} unstable: {:?}",
        r.summary.unstable
    );
    [
        r.summary.joints[0].max_abs_err_rad.unwrap(),
        r.summary.joints[1].max_abs_err_rad.unwrap(),
    ]
}

#[test]
fn composite_beats_rigid_and_both_converge_as_stiffness_grows() {
    let base = trlfj();
    let mut comp = vec![];
    let mut rigid = vec![];
    for f in [1.0, 10.0, 100.0] {
        let c = max_errors("composite", scaled(&base, f), 1e-4);
        let r = max_errors("rigid", scaled(&base, f), 1e-4);
        println!(
            "stiffness ×{f}: max |q − q_d| composite = [{:.3e}, {:.3e}] rad, rigid = [{:.3e}, {:.3e}] rad",
            c[0], c[1], r[0], r[1]
        );
        comp.push(c);
        rigid.push(r);
    }
    for j in 0..2 {
        assert!(
            comp[0][j] < rigid[0][j],
            "joint {j}: composite {} ≥ rigid {}",
            comp[0][j],
            rigid[0][j]
        );
        // A 10× stiffer spring must cut the composite error at least 8-fold (first-order
        // manifold: the neglected terms are O(1/k); 20 % slack) — until the error reaches the
        // floor of the sampled loop itself (torque held over each Δt = 1e-4 s step), which
        // scales with Δt, not 1/k: then halving Δt must nearly halve it.
        for w in 0..2 {
            let f = [1.0, 10.0, 100.0][w + 1];
            let ratio = comp[w][j] / comp[w + 1][j];
            println!(
                "joint {j}: composite error ratio for stiffness ×{} → ×{f}: {ratio:.1}",
                f / 10.0
            );
            if ratio <= 8.0 {
                let fine = max_errors("composite", scaled(&base, f), 5e-5)[j];
                let dt_ratio = comp[w + 1][j] / fine;
                println!(
                    "joint {j}: ×{f} error at Δt = 1e-4 / 5e-5 s: {:.3e} / {fine:.3e} (ratio {dt_ratio:.2}): sampling floor",
                    comp[w + 1][j]
                );
                assert!(
                    dt_ratio > 1.7,
                    "joint {j}: ×{f} error is neither O(1/k) nor Δt-limited ({dt_ratio:.2})"
                );
            }
        }
        let gaps: Vec<f64> = (0..3).map(|w| (rigid[w][j] - comp[w][j]).abs()).collect();
        assert!(
            gaps[2] < gaps[1] && gaps[1] < gaps[0],
            "joint {j}: controllers do not converge: {gaps:?}"
        );
    }
}

fn poly(q: f64, tf: f64) -> Polynomial {
    Polynomial::new(PolyOrder::Ninth, 0.0, q, 0.0, tf).unwrap()
}

/// The plain-f64 rigid torque (`SlowModel::rigid_torque`, used by the limit checks) equals the
/// real part of the dual-number evaluation along a motion, both couplings, with gravity.
#[test]
fn rigid_torque_equals_the_dual_evaluation() {
    for variant in [RotorCoupling::Reduced, RotorCoupling::Full] {
        let sm = SlowModel::new(
            &trlfj().with_gravity(nalgebra::Vector3::new(0.0, -9.81, 0.0)),
            variant,
        )
        .unwrap();
        let p = [poly(1.2, 2.0), poly(-0.8, 2.0)];
        let mut largest = 0.0f64;
        for k in 0..=40 {
            let des: Vec<Sample> = p.iter().map(|r| r.sample(0.05 * k as f64)).collect();
            let dual = sm.evaluate(&des).tau_rigid;
            let plain = sm.rigid_torque(&des);
            for (a, b) in dual.iter().zip(&plain) {
                assert!(a.is_finite() && b.is_finite());
                largest = largest.max(a.abs());
                // The same operations on the real parts: equal up to the last bit.
                assert!(
                    (a - b).abs() <= 1e-12 * a.abs().max(1.0),
                    "{variant}: {a} vs {b}"
                );
            }
        }
        assert!(largest > 0.1, "the motion must load the joints: {largest}");
    }
}

#[test]
fn sigma_ddot_matches_a_high_order_finite_difference() {
    for variant in [RotorCoupling::Reduced, RotorCoupling::Full] {
        let sm = SlowModel::new(
            &trlfj().with_gravity(nalgebra::Vector3::new(0.0, -9.81, 0.0)),
            variant,
        )
        .unwrap();
        let p = [poly(1.2, 2.0), poly(-0.8, 2.0)];
        let at = |t: f64| -> Vec<Sample> { p.iter().map(|r| r.sample(t)).collect() };
        for t in [0.3, 0.77, 1.0, 1.41] {
            let h = 1e-3;
            // 8th-order central differences of σ0 for the first and second derivatives.
            let c1 = [4.0 / 5.0, -1.0 / 5.0, 4.0 / 105.0, -1.0 / 280.0];
            let c2 = [8.0 / 5.0, -1.0 / 5.0, 8.0 / 315.0, -1.0 / 560.0];
            let s = |t: f64| sm.evaluate(&at(t)).sigma;
            let s0 = s(t);
            let exact = sm.evaluate(&at(t));
            for (j, s0j) in s0.iter().enumerate() {
                let mut d1 = 0.0;
                let mut d2 = -205.0 / 72.0 * s0j;
                for (k, (a, b)) in c1.iter().zip(&c2).enumerate() {
                    let kk = (k + 1) as f64;
                    let (sp, sn) = (s(t + kk * h)[j], s(t - kk * h)[j]);
                    d1 += a * (sp - sn);
                    d2 += b * (sp + sn);
                }
                d1 /= h;
                d2 /= h * h;
                let e1 = (exact.sigma_dot[j] - d1).abs() / d1.abs().max(1e-3);
                let e2 = (exact.sigma_ddot[j] - d2).abs() / d2.abs().max(1e-3);
                println!(
                    "{variant} t = {t}, joint {j}: σ̈0 = {:.6e} (FD {d2:.6e}), rel. errors {e1:.1e} / {e2:.1e}",
                    exact.sigma_ddot[j]
                );
                assert!(
                    e1 < 1e-6 && e2 < 1e-6,
                    "{variant} joint {j} t = {t}: {e1:e} {e2:e}"
                );
            }
        }
    }
}

#[test]
fn fast_subsystem_is_hurwitz_for_the_thesis_arms_and_bad_gains_are_refused() {
    for file in ["urdf/trlfj.urdf", "urdf/srlfj.urdf"] {
        let m = urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join(file)).unwrap();
        let n = m.n_links();
        let sm = SlowModel::new(&m, RotorCoupling::Full).unwrap();
        let q0 = vec![0.0; n];
        let fast = CompositeController::default_fast_gains(&sm, &q0, 1.0, 0.7);
        let pid = vec![
            LinkPid {
                kp: 0.0,
                kd: 0.0,
                ki: 0.0
            };
            n
        ];
        let checks: Vec<(f64, Vec<Sample>)> = (0..5)
            .map(|i| {
                (
                    i as f64,
                    (0..n)
                        .map(|_| Sample {
                            pos: 0.5 * i as f64,
                            ..Default::default()
                        })
                        .collect(),
                )
            })
            .collect();
        let c = CompositeController::new(
            sm.clone(),
            pid.clone(),
            GainUnits::UnitInertia,
            fast.clone(),
            &checks,
        )
        .unwrap();
        let ev = c.fast_matrix(&q0).complex_eigenvalues();
        println!(
            "{file}: fast eigenvalues {:?}",
            ev.iter().map(|e| (e.re, e.im)).collect::<Vec<_>>()
        );
        assert!(ev.iter().all(|e| e.re < 0.0));
        // Negative fast damping is refused with an error naming the eigenvalue.
        let bad: Vec<Option<FastGains>> = fast
            .iter()
            .map(|g| {
                g.map(|g| FastGains {
                    kp: g.kp,
                    kd: -g.kd,
                })
            })
            .collect();
        match CompositeController::new(sm, pid, GainUnits::UnitInertia, bad, &checks) {
            Err(e @ ControllerError::NotHurwitz { .. }) => {
                let s = e.to_string();
                assert!(s.contains("not Hurwitz") && s.contains("eigenvalue"), "{s}");
            }
            other => panic!("expected NotHurwitz, got {other:?}"),
        }
    }
}

#[test]
fn swarm_gains_freeze_after_tf_and_never_go_negative_and_divergence_is_reported() {
    let text = r#"
name = "trlfj_swarm"
robot = "unused.urdf"
tip_link = "tip"
[simulation]
dt = 1e-4
duration = 3.0
[plant]
# Thesis motor PD (K_d = 40 N·m·s/rad on J = 0.011 kg·m²) needs the hardware's filtered
# velocity at 1 kHz; with exact velocities the controller runs at every 1e-4 s step.
velocity_filter_hz = 200
[controller]
kind = "swarm"
initial_gains = { shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }
compensator = { kind = "lugre_pd", gains = { shoulder = [500.0, 40.0], elbow = [15.0, 8.0] } }
[trajectory]
shoulder = { kind = "polynomial", order = 9, target = 1.0, duration = 2.0 }
elbow = { kind = "polynomial", order = 9, target = 1.0, duration = 2.0 }
"#;
    let sc = Scenario::assemble(
        parse_spec(text, "s.toml").unwrap(),
        "s.toml".into(),
        trlfj(),
    )
    .unwrap();
    let r = runner::run(&sc, runner::RunOptions::default()).unwrap();
    assert!(r.summary.stable);
    let h = r
        .controller
        .expect("the swarm controller records its gains");
    // Gains are recorded at every update; none after t_f = 2 s, all ≥ their start and ≥ 0,
    // and they grew (the errors are not zero).
    assert!(h.t.iter().all(|&t| t < 2.0 + 1e-9), "an update after t_f");
    for (name, col) in h.columns.iter().filter(|c| c.0.starts_with('k')) {
        assert!(col.iter().all(|&k| k >= 0.0), "{name} negative");
        assert!(col.windows(2).all(|w| w[1] >= w[0]), "{name} decreased");
        println!("{name}: {:.3} → {:.3}", col[0], col.last().unwrap());
    }
    let kp = &h.columns[0].1;
    assert!(kp.last().unwrap() > &kp[0]);
    // An absurd initial gain set makes the loop diverge: reported unstable, no NaN metrics.
    let bad = text.replace(
        "shoulder = [300.0, 40.0, 1.0]",
        "shoulder = [3.0e6, -4.0e4, 1.0e6]",
    );
    match Scenario::assemble(
        parse_spec(&bad, "b.toml").unwrap(),
        "b.toml".into(),
        trlfj(),
    ) {
        Err(e) => assert!(e.to_string().contains("initial_gains"), "{e}"),
        Ok(_) => panic!("negative initial gains accepted"),
    }
    let huge = text.replace(
        "shoulder = [300.0, 40.0, 1.0]",
        "shoulder = [3.0e7, 0.0, 1.0e7]",
    );
    let mut spec = parse_spec(&huge, "h.toml").unwrap();
    // Unsaturated: the URDF effort limits (20 / 5 N·m) would keep this loop bounded.
    spec.plant.urdf_effort_limits = false;
    let sc = Scenario::assemble(spec, "h.toml".into(), trlfj()).unwrap();
    let r = runner::run(&sc, runner::RunOptions::default()).unwrap();
    assert!(
        !r.summary.stable,
        "a 3e7 1/s² gain on a 1 kHz loop should diverge"
    );
    assert!(r.summary.joints.iter().all(|j| j.max_abs_err_rad.is_none()));
    assert!(!serde_json::to_string(&r.summary).unwrap().contains("NaN"));
}
