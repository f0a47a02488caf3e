//! Work–Energy friction compensation (thesis ch.3 §3.2): the energy balance is
//! checked against an independent one-dimensional search over b on the final position error.
//!
//! Why the plain "computed b within 5 % of the b that zeroes the final error" cannot be
//! asserted on a pure Coulomb + viscous plant: there the measured breakaway a equals the
//! Coulomb level τ_c, so any ramp a + b t with b < 0 under-supplies Coulomb friction and the
//! controller's position feedback must make up the rest; the arm then sticks in the feedback's
//! dead band unless the ramp is still at ≈ τ_c when it stops, i.e. b* → 0⁻ (constant, exact
//! Coulomb compensation). `coulomb_plant_*` shows exactly that, and that the energy balance
//! evaluated on the compensated run finds the same b ≈ 0, while the thesis' one-shot b from an
//! uncompensated calibration run (−0.97 N·m/s) leaves the dead-band error. The ramp models what
//! the thesis built it for — stiction at the start of a motion above the friction while
//! sliding — so the 5 % comparison is made on the compensator's Coulomb + viscous model with a
//! breakaway level above τ_c (`breakaway_above_coulomb_*`).

use flexarm::identify::work_energy::{Refinement, refine, run_with, run_with_energy, work_energy};
use flexarm::scenario::{Scenario, parse_spec};
use std::collections::BTreeMap;
use std::path::Path;

const TARGET: f64 = 0.5;

/// The SRLFJ Work–Energy scenarios (ideal sensors, 9th-order motion to 0.5 rad in 2 s, run for
/// 4 s) with link gains `gains`: `scenarios/srlfj_work_energy.toml` (plant = the compensator's
/// Coulomb + viscous model, τ_c = 1.2, c_m = 3.26) or, with `breakaway`,
/// `scenarios/srlfj_work_energy_breakaway.toml` (the same model with τ_c = 0.9 and a breakaway
/// level τ_s = 1.2 N·m reached below 5 mm/s).
fn scenario(gains: [f64; 3], breakaway: bool) -> Scenario {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (file, line) = if breakaway {
        (
            "srlfj_work_energy_breakaway.toml",
            "joint = [0.0, 0.0, 0.0]",
        )
    } else {
        ("srlfj_work_energy.toml", "joint = [300.0, 40.0, 0.0]")
    };
    let p = root.join("scenarios").join(file);
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace(
            line,
            &format!("joint = [{:?}, {:?}, {:?}]", gains[0], gains[1], gains[2]),
        )
        .replace("duration = 3.0", "duration = 4.0");
    assert!(text.contains("duration = 4.0"));
    let spec = parse_spec(&text, file).unwrap();
    let model = flexarm::model::urdf::load_file(&root.join("urdf/srlfj.urdf")).unwrap();
    Scenario::assemble(spec, p.display().to_string(), model).unwrap()
}

fn one(v: f64) -> BTreeMap<String, f64> {
    BTreeMap::from([("joint".to_string(), v)])
}

/// Final rest-position error of the compensated run with slope b, rad: the motor's final
/// position (link side) minus q_f. The motor sticks at the end; without link damping the link
/// keeps ringing on its spring about that position, so a snapshot of q_L would sample the
/// ringing's phase.
fn final_error(sc: &Scenario, a: f64, b: f64) -> f64 {
    let (e, moving) = final_error_and_motion(sc, a, b);
    assert!(!moving, "motor still moving at the end (b = {b})");
    e
}

/// The final rest-position error, and whether the motor is still moving at the end.
fn final_error_and_motion(sc: &Scenario, a: f64, b: f64) -> (f64, bool) {
    let r = run_with(sc, &one(a), &one(b)).unwrap();
    let n = r.series.t.len() - 1;
    (
        r.series.q_motor[0][n] - TARGET,
        r.series.v_motor[0][n].abs() > 1e-6,
    )
}

/// The b ∈ [−3, −1e-3] N·m/s that zeroes the final error, by bisection (independent of any
/// energy computation). A run whose motor is still moving at the end has overshot (the ramp
/// outlasts the motion); at the root the motor must be at rest.
fn search(sc: &Scenario, a: f64) -> f64 {
    let (mut lo, mut hi) = (-3.0, -1e-3);
    let (elo, ehi) = (
        final_error_and_motion(sc, a, lo).0,
        final_error_and_motion(sc, a, hi).0,
    );
    assert!(
        elo < 0.0 && ehi > 0.0,
        "no sign change of the final error on [−3, −1e-3]: {elo:.3e}, {ehi:.3e}"
    );
    for _ in 0..20 {
        let m = 0.5 * (lo + hi);
        if final_error_and_motion(sc, a, m).0 < 0.0 {
            lo = m;
        } else {
            hi = m;
        }
    }
    let b = 0.5 * (lo + hi);
    let (e, moving) = final_error_and_motion(sc, a, b);
    assert!(
        !moving && e.abs() < 1e-4,
        "search ended at b = {b}: error {e:.3e}, moving {moving}"
    );
    b
}

struct Case {
    a: f64,
    b_one_shot: f64,
    refined: Refinement,
}

fn procedure(sc: &Scenario) -> Case {
    let spec = sc.spec.identification.clone().unwrap();
    let we = work_energy(sc, &spec).unwrap();
    let (a, b_one_shot) = (we[0].a, we[0].b);
    println!(
        "one-shot: a = {a:.4} N·m, W_τc = {:.4} J, W_viscous = {:.4} J, W_coulomb = {:.4} J, \
         b = {b_one_shot:.4} N·m/s",
        we[0].w_tau_c, we[0].w_viscous, we[0].w_coulomb
    );
    let b0 = if b_one_shot.is_finite() {
        b_one_shot
    } else {
        -10.0
    };
    let refined = refine(sc, &one(a), &one(b0), 20, 1e-4).unwrap();
    for (k, it) in refined.iterates.iter().enumerate() {
        let w = &it.works["joint"];
        println!(
            "  iterate {k}: b = {:+.5} N·m/s, missing energy {:+.3e} J, stored {:+.3e} J, final \
             error motor {:+.3e} / link {:+.3e} rad",
            it.b["joint"], w.missing, w.e_stored, w.final_motor_err_rad, w.final_err_rad
        );
    }
    assert!(refined.converged, "the refinement did not converge");
    Case {
        a,
        b_one_shot,
        refined,
    }
}

#[test]
fn energy_balance_closes_on_a_rest_to_rest_run() {
    // Plant friction = the compensator's Coulomb + viscous model, so the model works on the
    // run's own velocity are what the plant dissipates: W_motor = W_viscous + W_coulomb + ΔE,
    // ΔE the mechanical energy still stored at the end (kinetic + spring).
    let sc = scenario([300.0, 40.0, 0.0], false);
    for b in [-2.0, -0.8, -0.2] {
        let (r, de) = run_with_energy(&sc, &one(1.2), &one(b)).unwrap();
        let s = &r.series;
        let (mut wm, mut wd) = (0.0, 0.0);
        for k in 0..s.t.len() - 1 {
            let dt = s.t[k + 1] - s.t[k];
            let v = s.v_motor[0][k];
            wm += s.tau_motor[0][k] * v * dt;
            wd += (3.26 * v * v + 1.2 * v.abs()) * dt;
        }
        println!(
            "b = {b}: W_motor = {wm:.6} J, W_viscous + W_coulomb = {wd:.6} J, stored at the end \
             {:.2e} J",
            de[0]
        );
        assert!(
            (wm - wd - de[0]).abs() < 1e-3 * wm,
            "energy balance off by {:.3e} J",
            wm - wd - de[0]
        );
    }
}

#[test]
fn coulomb_plant_needs_the_constant_ramp_and_the_balance_finds_it() {
    let sc = scenario([300.0, 40.0, 0.0], false);
    let c = procedure(&sc);
    let e_one_shot = final_error(&sc, c.a, c.b_one_shot);
    let b_ref = c.refined.b["joint"];
    let e_ref = final_error(&sc, c.a, b_ref);
    let b_star = search(&sc, c.a);
    println!(
        "Coulomb plant: one-shot b = {:.4} (final error {e_one_shot:+.3e} rad), refined b = \
         {b_ref:.5} (final error {e_ref:+.3e} rad), search b* = {b_star:.5} N·m/s",
        c.b_one_shot
    );
    // a equals τ_c (to the ramp experiment's resolution): b* vanishes on the scale of the
    // one-shot b, and so does the refined b.
    assert!(
        (c.a - 1.2).abs() < 0.01 * 1.2,
        "breakaway {:.4} vs τ_c 1.2",
        c.a
    );
    assert!(b_star.abs() < 0.01 * c.b_one_shot.abs(), "b* = {b_star}");
    assert!(
        (b_ref - b_star).abs() < 0.05 * c.b_one_shot.abs(),
        "refined b {b_ref} vs b* {b_star}"
    );
    assert!(e_ref.abs() < 0.01 * e_one_shot.abs());
}

#[test]
fn breakaway_above_coulomb_feedforward_b_within_5_percent_of_the_search() {
    // Feed-forward only (exact flexible-joint inverse dynamics, no link feedback): the final
    // position is set by the energy the ramp delivers.
    let sc = scenario([0.0, 0.0, 0.0], true);
    let c = procedure(&sc);
    let b_ref = c.refined.b["joint"];
    let b_star = search(&sc, c.a);
    let rel = (b_ref - b_star).abs() / b_star.abs();
    println!(
        "feed-forward, τ_s 1.2 > τ_c 0.9: refined b = {b_ref:.5}, search b* = {b_star:.5} N·m/s \
         ({:.2} %)",
        100.0 * rel
    );
    assert!(rel < 0.05, "refined b {b_ref} vs b* {b_star}");
}

#[test]
fn breakaway_above_coulomb_with_feedback_b_within_5_percent_and_error_removed() {
    let sc = scenario([300.0, 40.0, 0.0], true);
    let c = procedure(&sc);
    let b_ref = c.refined.b["joint"];
    let e_one_shot = final_error(&sc, c.a, c.b_one_shot);
    let e_ref = final_error(&sc, c.a, b_ref);
    let b_star = search(&sc, c.a);
    println!(
        "PD, τ_s 1.2 > τ_c 0.9: one-shot b = {:.4} (final error {e_one_shot:+.3e} rad), refined \
         b = {b_ref:.5} (final error {e_ref:+.3e} rad), search b* = {b_star:.5} N·m/s ({:.1} %)",
        c.b_one_shot,
        100.0 * (b_ref - b_star).abs() / b_star.abs()
    );
    assert!(e_ref.abs() < 0.05 * e_one_shot.abs());
    assert!(
        (b_ref - b_star).abs() < 0.05 * b_star.abs(),
        "refined b {b_ref} vs b* {b_star}"
    );
}
