//! The nonlinear FFR finite-element flexible arm (`dynamics::beam::ffr`): energy conservation,
//! the stiff limit against the rigid-link compliant-joint model of `dynamics` (an independent
//! implementation: URDF → CompiledModel, `full` rotor coupling, N = 1), and its linearization
//! against the beam FE modal analysis of `fe.rs`.

use flexarm::dynamics::beam::{BeamFe, FfrArm, FfrArmSpec, LeftEnd, PointMass};
use flexarm::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator, StepReport};
use flexarm::model::urdf;
use std::sync::Arc;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocs;

#[test]
fn step_and_accessors_allocate_nothing() {
    let mut arm = FfrArm::new(FfrArmSpec::tflfj(4)).unwrap();
    arm.step(1e-4, &[0.1, 0.0]);
    let before = allocs();
    let mut acc = 0.0;
    for k in 0..500 {
        assert_eq!(
            arm.step(1e-4, &[0.1, -0.05 * (k as f64 * 1e-2).sin()]),
            StepReport::Ok
        );
        let tip = arm.tip_position();
        let shadow = arm.shadow_tip_position();
        acc += tip[0] + shadow[1] + arm.tip_deflection(1) + arm.tip_slope(0);
        acc += arm.link_angles()[1] + arm.rotor_angles()[0] + arm.deflection(0, 0.3).0;
    }
    let after = allocs();
    assert!(acc.is_finite());
    // The counter counts (sanity), then the loop above did not allocate.
    let v: Vec<u8> = Vec::with_capacity(3);
    assert!(allocs() > after && v.capacity() >= 3);
    assert_eq!(after - before, 0, "allocations in 500 steps");
}

/// A free, undamped TFLFJ (`ne` elements per link) in a large-angle, fast initial state:
/// relative energy drift over 2 s at RK4 step `dt`.
fn drift(ne: usize, dt: f64, gravity: [f64; 2]) -> f64 {
    let mut spec = FfrArmSpec::tflfj(ne);
    spec.gravity_m_s2 = gravity;
    let mut arm = FfrArm::new(spec).unwrap();
    let mut x = arm.positions().to_vec();
    let mut v = arm.velocities().to_vec();
    let r = arm.rotor_index(0);
    x[0] = 0.3;
    x[1] = -0.2;
    x[r] = 0.35;
    x[r + 1] = -0.25;
    v[0] = 0.5;
    v[1] = -0.8;
    v[r] = 0.4;
    let e1 = arm.elastic_range(1);
    x[e1.end - 2] = 0.01; // link 2 tip deflected 1 cm, slope 0
    arm.set_state(&x, &v);
    let e0 = arm.energy();
    let steps = (2.0 / dt).round() as usize;
    let mut worst: f64 = 0.0;
    for k in 0..steps {
        assert_eq!(
            arm.step(dt, &[0.0, 0.0]),
            StepReport::Ok,
            "t = {}",
            arm.time()
        );
        if k % 50 == 0 || k + 1 == steps {
            worst = worst.max(((arm.energy() - e0) / e0).abs());
        }
    }
    worst
}

#[test]
fn energy_is_conserved_without_damping_and_torque() {
    // RK4 cannot hold 1e-7 at Δt = 1e-4 s for any mesh: the highest FE mode of even one
    // element per link (≈ 100 Hz, ω Δt = 0.066) loses ≈ 1e-6 of the energy over 2 s. The
    // drift is RK4 truncation, shown by its h⁵ fall when Δt halves; 1e-7 holds at Δt = 5e-5 s
    // with one element per link and at Δt = 1e-5 s with two.
    let d1 = drift(1, 1e-4, [0.0, 0.0]);
    let d2 = drift(1, 5e-5, [0.0, 0.0]);
    println!("1 element/link: drift {d1:e} at 1e-4 s, {d2:e} at 5e-5 s");
    assert!(d2 < 1e-7, "{d2:e}");
    assert!(d1 / d2 > 16.0, "RK4 order: {d1:e} / {d2:e}");
    let d3 = drift(2, 1e-5, [0.0, 0.0]);
    println!("2 elements/link: drift {d3:e} at 1e-5 s");
    assert!(d3 < 1e-7, "{d3:e}");
    // In a vertical plane (gravity along −y): potential energy of every mass point.
    let d4 = drift(1, 2.5e-5, [0.0, -9.81]);
    println!("1 element/link, gravity: drift {d4:e} at 2.5e-5 s");
    assert!(d4 < 1e-7, "{d4:e}");
}

/// The TFLFJ as a rigid-link URDF: uniform rods (izz = m L²/12, no cross-section term, as the
/// Euler–Bernoulli beam), elbow hub as a point mass at link 1's tip, payload at link 2's tip,
/// direct-drive rotors.
const RIGID_TFLFJ: &str = r#"<?xml version="1.0"?>
<robot name="tflfj_rigid" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.25 0 0"/><mass value="0.2"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="4.1666666666666666e-3" iyz="0" izz="4.1666666666666666e-3"/></inertial>
  </link>
  <link name="hub2">
    <inertial><mass value="0.5"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.25 0 0"/><mass value="0.2"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="4.1666666666666666e-3" iyz="0" izz="4.1666666666666666e-3"/></inertial>
  </link>
  <link name="payload">
    <inertial><mass value="0.1"/><inertia ixx="2.5e-4" ixy="0" ixz="0" iyy="2.5e-4" iyz="0" izz="5e-4"/></inertial>
  </link>
  <joint name="shoulder" type="continuous">
    <parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
    <flexarm:compliance stiffness="20" damping="0"/>
    <flexarm:rotor inertia="0.01" gear_ratio="1"/>
  </joint>
  <joint name="hub2_mount" type="fixed">
    <origin xyz="0.5 0 0"/><parent link="link1"/><child link="hub2"/>
  </joint>
  <joint name="elbow" type="continuous">
    <origin xyz="0.5 0 0"/><parent link="link1"/><child link="link2"/><axis xyz="0 0 1"/>
    <flexarm:compliance stiffness="20" damping="0"/>
    <flexarm:rotor inertia="0.01" gear_ratio="1"/>
  </joint>
  <joint name="payload_mount" type="fixed">
    <origin xyz="0.5 0 0"/><parent link="link2"/><child link="payload"/>
  </joint>
</robot>
"#;

fn pulses(t: f64) -> [f64; 2] {
    use std::f64::consts::PI;
    [0.3 * (PI * t).sin(), -0.1 * (2.0 * PI * t).sin()]
}

#[test]
fn stiff_limit_reproduces_the_rigid_link_compliant_joint_model() {
    let model = urdf::load_str(RIGID_TFLFJ, "tflfj_rigid.urdf").unwrap();
    let dynamics = Dynamics::new(Arc::new(model), RotorCoupling::Full).unwrap();
    let dt_rigid = 1e-4;
    let mut rigid = Simulator::from_dynamics(dynamics, Integrator::Rk4, dt_rigid);
    let mut st = rigid.rest_state();

    // EI × 1e6 with one element per link: its elastic modes sit at ≈ 5–100 kHz, so RK4 needs
    // Δt below max_stable_dt (≈ 4e-6 s); 2e-6 s is used (50 substeps of the rigid step).
    let mut spec = FfrArmSpec::tflfj(1);
    for l in &mut spec.links {
        for s in &mut l.segments {
            s.ei_n_m2 *= 1e6;
        }
    }
    let mut arm = FfrArm::new(spec).unwrap();
    let dt_max = arm.max_stable_dt().unwrap();
    let sub = 50;
    let dt = dt_rigid / sub as f64;
    assert!(dt < 0.6 * dt_max, "Δt {dt:e} vs stable limit {dt_max:e}");
    let mut worst: f64 = 0.0;
    let mut range: f64 = 0.0;
    for k in 0..20000 {
        let t = k as f64 * dt_rigid;
        let tau = pulses(t);
        assert_eq!(rigid.step(&mut st, &tau), StepReport::Ok);
        for _ in 0..sub {
            assert_eq!(arm.step(dt, &tau), StepReport::Ok);
        }
        for i in 0..2 {
            worst = worst.max((arm.link_angles()[i] - st.x[i]).abs());
            worst = worst.max((arm.rotor_angles()[i] - st.x[2 + i]).abs());
            range = range.max(st.x[i].abs());
        }
    }
    println!("stiff limit: worst angle gap {worst:e} rad over a motion of {range:.3} rad");
    assert!(range > 0.2, "the test must move the arm ({range})");
    assert!(worst < 1e-4, "{worst:e}");
}

#[test]
fn linearization_of_one_free_link_equals_the_beam_on_a_hub() {
    // One link on a joint without spring: the rotor decouples (a zero mode) and the link is a
    // beam on a freely turning hub: exactly fe.rs's LeftEnd::Hub of the same mesh.
    let mut spec = FfrArmSpec::tflfj(6);
    spec.links.truncate(1);
    spec.joints.truncate(1);
    spec.joints[0].stiffness_n_m_per_rad = 0.0;
    spec.links[0].hub_inertia_kg_m2 = 0.02;
    spec.links[0].point_masses.push(PointMass {
        x_m: 0.31,
        mass_kg: 0.05,
        inertia_kg_m2: 1e-4,
    });
    let arm = FfrArm::new(spec).unwrap();
    let f_arm = arm.linearized_frequencies_hz().unwrap();
    // link_beam carries the hub body as a point mass at x = 0: the Hub end itself is massless.
    let beam = arm
        .link_beam(0, LeftEnd::Hub { inertia_kg_m2: 0.0 })
        .unwrap();
    let f_fe = beam.modes(beam.dofs()).unwrap().freq_hz;
    assert!(f_arm[0].abs() < 1e-6 && f_arm[1].abs() < 1e-6 && f_fe[0].abs() < 1e-6);
    for j in 1..f_fe.len() {
        let rel = (f_arm[j + 1] - f_fe[j]) / f_fe[j];
        assert!(
            rel.abs() < 1e-8,
            "mode {j}: {} vs {} Hz",
            f_arm[j + 1],
            f_fe[j]
        );
    }
}

#[test]
fn linearization_of_the_arm_with_a_locked_elbow_equals_one_continuous_beam() {
    // TFLFJ with a free shoulder (k1 = 0) and a locked elbow: spring k2 = 1e9 and a brake of
    // 1e9 N·m/rad holding rotor 2 on its carrier (added to the linearized stiffness here; the
    // arm has no brake). Links 1 and 2 then form one straight 1 m beam on a massless hub,
    // carrying the elbow hub (0.5 kg) and rotor 2 (0.01 kg·m², turning with link 1's tip
    // slope) at 0.5 m and the payload at 1 m. This checks the chain coupling: link 1's tip
    // deflection and slope carrying link 2.
    let ne = 5;
    let lock = 1e9;
    let mut spec = FfrArmSpec::tflfj(ne);
    spec.joints[0].stiffness_n_m_per_rad = 0.0;
    spec.joints[1].stiffness_n_m_per_rad = lock;
    let arm = FfrArm::new(spec.clone()).unwrap();
    let mut k = arm.linearized_stiffness();
    let r2 = arm.rotor_index(1);
    k[(r2, r2)] += lock;
    let (lambda, _) =
        flexarm::dynamics::beam::fe::generalized_symmetric_eigen(&arm.mass_matrix(), &k).unwrap();
    let f_arm: Vec<f64> = lambda
        .iter()
        .map(|l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
        .collect();
    let seg = spec.links[0].segments[0];
    let beam = BeamFe::new(
        &[seg, spec.links[1].segments[0]],
        ne,
        LeftEnd::Hub { inertia_kg_m2: 0.0 },
        &[
            PointMass {
                x_m: 0.5,
                mass_kg: 0.5,
                inertia_kg_m2: 0.01,
            },
            PointMass {
                x_m: 1.0,
                mass_kg: 0.1,
                inertia_kg_m2: 5e-4,
            },
        ],
    )
    .unwrap();
    let f_fe = beam.modes(6).unwrap().freq_hz;
    println!(
        "locked elbow: FFR {:?}\n              FE  {:?}",
        &f_arm[..7],
        f_fe
    );
    // FFR: rotor 1 (0 Hz), the hub rigid mode (0 Hz), then the beam modes.
    assert!(f_arm[0].abs() < 1e-5 && f_arm[1].abs() < 1e-5);
    for j in 1..6 {
        let rel = (f_arm[j + 1] - f_fe[j]) / f_fe[j];
        // The finite lock (joint modes ≳ 20 kHz) perturbs the beam modes by O((f/20 kHz)²);
        // measured ≤ 3.4e-7.
        assert!(
            rel.abs() < 2e-6,
            "mode {j}: {} vs {} Hz ({rel:e})",
            f_arm[j + 1],
            f_fe[j]
        );
    }
}

#[test]
fn bad_spec_is_an_error_naming_the_value() {
    let mut spec = FfrArmSpec::tflfj(2);
    spec.links[1].segments[0].rho_a_kg_per_m = f64::NAN;
    let e = FfrArm::new(spec).unwrap_err().to_string();
    assert!(e.contains("link 1") && e.contains("rho_a"), "{e}");
    let mut spec = FfrArmSpec::tflfj(2);
    spec.joints[0].rotor_inertia_kg_m2 = -1.0;
    let e = FfrArm::new(spec).unwrap_err().to_string();
    assert!(e.contains("joint 0") && e.contains("-1"), "{e}");
}

#[test]
fn divergence_is_reported_not_nan() {
    // Ten elements per link at Δt = 1e-3 s is far beyond RK4's stability limit.
    let mut arm = FfrArm::new(FfrArmSpec::tflfj(10)).unwrap();
    let mut x = arm.positions().to_vec();
    let r = arm.rotor_index(0);
    x[r] = 0.5;
    arm.set_state(&x, &vec![0.0; x.len()]);
    let mut report = StepReport::Ok;
    for _ in 0..10000 {
        report = arm.step(1e-3, &[0.0, 0.0]);
        if report != StepReport::Ok {
            break;
        }
    }
    match report {
        StepReport::Unstable { what, .. } => assert!(what.contains("diverged"), "{what}"),
        StepReport::Ok => panic!("expected divergence"),
    }
    assert!(arm.positions().iter().all(|v| v.is_finite()));
}

#[test]
fn tflfj_linearized_frequencies_converge_under_mesh_refinement() {
    // The full TFLFJ arm linearized at rest (two free rotor–link rotations at 0 Hz, then the
    // coupled joint/link modes): frequencies with 2, 4, 8 and 16 elements per link. The
    // Hermite mesh converges as h⁴, so the successive differences fall ≈ 16× per halving; the
    // 16-element values are the converged FE reference for the assumed-modes comparison.
    let mut prev: Option<Vec<f64>> = None;
    let mut prev_diff: Option<Vec<f64>> = None;
    for ne in [2, 4, 8, 16] {
        let arm = FfrArm::new(FfrArmSpec::tflfj(ne)).unwrap();
        let f = arm.linearized_frequencies_hz().unwrap()[2..8].to_vec();
        println!("{ne:2} elements/link: {f:.5?} Hz");
        if let Some(p) = &prev {
            let d: Vec<f64> = f.iter().zip(p).map(|(a, b)| (b - a) / a).collect();
            // Consistent mass: the FE frequencies fall monotonically towards the limit.
            assert!(d.iter().all(|&x| x > -1e-12), "{d:?}");
            if let Some(pd) = &prev_diff {
                for j in 0..6 {
                    let order = (pd[j] / d[j]).log2();
                    // Each mode that has not reached round-off (1e-11) converges at ≈ h⁴.
                    if d[j] > 1e-11 {
                        assert!(order > 3.5, "mode {j}: order {order} ({d:?})");
                    }
                }
            }
            prev_diff = Some(d);
        }
        prev = Some(f);
    }
}

#[test]
fn substeps_keep_the_thesis_mesh_stable_at_the_thesis_step() {
    // Ten elements per link (the thesis' mesh) is unstable with one RK4 step of 1e-4 s
    // (limit ≈ 4.8e-5 s) and stable with the suggested substeps.
    let arm = FfrArm::new(FfrArmSpec::tflfj(10)).unwrap();
    let lim = arm.max_stable_dt().unwrap();
    assert!(lim < 1e-4 && lim > 4e-5, "{lim:e}");
    let sub = arm.substeps_for(1e-4).unwrap();
    assert_eq!(sub, (1e-4 / (0.5 * lim)).ceil() as usize);
    let mut arm = arm;
    for k in 0..2000 {
        let t = k as f64 * 1e-4;
        for _ in 0..sub {
            assert_eq!(
                arm.step(1e-4 / sub as f64, &[0.3 * (10.0 * t).sin(), 0.0]),
                StepReport::Ok
            );
        }
    }
    assert!(arm.tip_deflection(0).abs() > 1e-4 && arm.tip_deflection(0).abs() < 0.1);
}

#[test]
fn tflfj_pulse_response_converges_under_mesh_refinement() {
    // A smooth rest-to-rest shoulder pulse (one period of 1 − cos over 0.5 s, 0.3 N·m peak)
    // and an elbow pulse of the opposite sign, 1.5 s: the tip deflections of link 1 and link 2
    // and the joint angles with 2, 4 and 8 elements per link (RK4 substeps at half the stable
    // limit). The gap to the next finer mesh must fall with refinement and be small on the
    // 4 → 8 step: the FE reference is converged for the assumed-modes comparison.
    use std::f64::consts::PI;
    let tau = |t: f64| {
        let p = if t < 0.5 {
            1.0 - (2.0 * PI * t / 0.5).cos()
        } else {
            0.0
        };
        [0.15 * p, -0.05 * p]
    };
    let run = |ne: usize| -> Vec<[f64; 4]> {
        let mut arm = FfrArm::new(FfrArmSpec::tflfj(ne)).unwrap();
        let dt = 1e-4;
        let sub = arm.substeps_for(dt).unwrap();
        let mut out = Vec::new();
        for k in 0..15000 {
            let u = tau(k as f64 * dt);
            for _ in 0..sub {
                assert_eq!(arm.step(dt / sub as f64, &u), StepReport::Ok);
            }
            if k % 10 == 0 {
                let q = arm.link_angles();
                out.push([q[0], q[1], arm.tip_deflection(0), arm.tip_deflection(1)]);
            }
        }
        out
    };
    let (r2, r4, r8) = (run(2), run(4), run(8));
    let gap = |a: &[[f64; 4]], b: &[[f64; 4]], c: usize| {
        let peak = b.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
        let d = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x[c] - y[c]).abs())
            .fold(0.0, f64::max);
        (d / peak, peak)
    };
    for (c, name) in ["q1", "q2", "link 1 tip deflection", "link 2 tip deflection"]
        .iter()
        .enumerate()
    {
        let (g24, peak) = gap(&r2, &r4, c);
        let (g48, _) = gap(&r4, &r8, c);
        println!("{name}: peak {peak:.4e}, gap 2→4 {g24:.2e}, 4→8 {g48:.2e} (of the peak)");
        assert!(peak > 1e-3, "{name} must move");
        // Measured: the gap falls 12–13× per halving (≈ h^3.6) and is ≤ 8e-5 of the peak on
        // 4 → 8 elements.
        assert!(
            g48 * 6.0 < g24,
            "{name}: refinement must close the gap ({g24:e} → {g48:e})"
        );
        assert!(
            g48 < 5e-4,
            "{name}: 4 → 8 elements differ by {g48:e} of the peak"
        );
    }
}

#[test]
fn spinning_link_softens_as_linear_ffr_predicts() {
    // One link on a hub of huge inertia spinning at Ω (so Ω stays constant), released with a
    // 1 mm tip deflection in its first clamped mode. Linear FFR without geometric stiffening
    // gives M_ee ë + (K − Ω² M_ee) e = 0 in the rotating frame: the mode vibrates at
    // √(ω₀² − Ω²), ω₀ from `fe.rs` (the documented spin-softening of the model; it checks the
    // centrifugal velocity terms). Frequency from zero crossings of the tip deflection.
    let ne = 6;
    let omega_spin = 20.0;
    let mut spec = FfrArmSpec::tflfj(ne);
    spec.links.truncate(1);
    spec.joints.truncate(1);
    spec.joints[0].stiffness_n_m_per_rad = 0.0;
    spec.links[0].hub_inertia_kg_m2 = 1e5;
    spec.payload_mass_kg = 0.0;
    spec.payload_inertia_kg_m2 = 0.0;
    let mut arm = FfrArm::new(spec).unwrap();
    let beam = arm.link_beam(0, LeftEnd::Clamped).unwrap();
    let modes = beam.modes(1).unwrap();
    let w0 = modes.omega_rad_s[0];
    let shape = &modes.shapes[0];
    let scale = 1e-3 / shape.w(0.5);
    let mut x = vec![0.0; arm.dofs()];
    let mut v = vec![0.0; arm.dofs()];
    let er = arm.elastic_range(0);
    for (k, i) in er.clone().enumerate() {
        x[i] = scale * shape.dofs[k];
    }
    v[0] = omega_spin;
    arm.set_state(&x, &v);
    let dt = 1e-4;
    let (mut prev, mut first, mut last, mut count) = (arm.tip_deflection(0), None, 0.0, 0);
    for _ in 0..20000 {
        assert_eq!(arm.step(dt, &[0.0]), StepReport::Ok);
        let d = arm.tip_deflection(0);
        if prev.signum() != d.signum() {
            // Linear interpolation of the crossing time.
            let t = arm.time() - dt * d / (d - prev);
            if first.is_none() {
                first = Some(t);
            } else {
                count += 1;
            }
            last = t;
        }
        prev = d;
    }
    let measured = std::f64::consts::PI * count as f64 / (last - first.unwrap());
    let predicted = (w0 * w0 - omega_spin * omega_spin).sqrt();
    let spin_end = arm.velocities()[0];
    println!(
        "ω₀ {w0:.4} rad/s, Ω {omega_spin}: predicted {predicted:.4}, measured {measured:.4} \
         ({count} half periods, Ω at the end {spin_end:.6})"
    );
    assert!((spin_end - omega_spin).abs() < 1e-3 * omega_spin);
    // Measured equal to 6 digits (35.6338); bound 5e-4 for the zero-crossing estimate.
    assert!(
        (measured / predicted - 1.0).abs() < 5e-4,
        "{measured} vs {predicted}"
    );
    assert!(measured < 0.9 * w0, "the softening is large here");
}
