use super::*;
use crate::piezo::control::{ControlLaw, Initial, PiezoControl, RunSpec, simulate};
use crate::piezo::delay::closed_loop_roots;
use nalgebra::{Complex, DMatrix};

fn spec(sensor: Sensor, modes: usize, zeta: f64, dt: f64) -> ConfigSpec {
    ConfigSpec {
        file: FlpFile::builtin(),
        mount: Mount::Clamped,
        elements: 40,
        patch_elements: 4,
        sensor,
        modes,
        zeta,
        dt_s: dt,
        tip_deflection_m: 0.01,
    }
}

fn p_rollout(gain: f64, d: usize, law: Law) -> Rollout {
    Rollout {
        node: 0,
        law,
        gain,
        delay_samples: d,
        v_max: f64::INFINITY,
        ppf_omega: 0.0,
        ppf_zeta: 0.0,
    }
}

/// Decay (σ < 0) or growth rate and damped frequency of a record: linear regression of
/// ln|peak| over the local extrema after `from`, and the mean period between upward zero
/// crossings (as in `piezo/tests.rs`).
fn rate_and_freq(dt: f64, y: &[f64], from: f64) -> (f64, f64) {
    let (mut pt, mut pl, mut ups) = (vec![], vec![], vec![]);
    for i in 1..y.len() - 1 {
        let t = i as f64 * dt;
        if t < from {
            continue;
        }
        if y[i].abs() >= y[i - 1].abs() && y[i].abs() > y[i + 1].abs() && y[i].abs() > 0.0 {
            pt.push(t);
            pl.push(y[i].abs().ln());
        }
        if y[i - 1] < 0.0 && y[i] >= 0.0 {
            ups.push(t - dt + dt * (-y[i - 1]) / (y[i] - y[i - 1]));
        }
    }
    let n = pt.len() as f64;
    let (mt, ml) = (pt.iter().sum::<f64>() / n, pl.iter().sum::<f64>() / n);
    let num: f64 = pt.iter().zip(&pl).map(|(a, b)| (a - mt) * (b - ml)).sum();
    let den: f64 = pt.iter().map(|a| (a - mt).powi(2)).sum();
    let period = (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64;
    (num / den, 2.0 * std::f64::consts::PI / period)
}

/// History of modal coordinate j under rollout r (from the static 1 cm shape, or from
/// q_j(0) = q0_j alone when `single`).
fn history(
    node: &NodeModes,
    r: &Rollout,
    dt: f64,
    steps: usize,
    j: usize,
    single: bool,
) -> Vec<f64> {
    let mut n = node.clone();
    if single {
        for (i, q) in n.q0.iter_mut().enumerate() {
            if i != j {
                *q = 0.0;
            }
        }
        // Keep w_tip(0) ≠ 0 for the normalization.
        n.q0[j] = 1e-3 / n.t[j];
    }
    let mut y = vec![n.q0[j]];
    let mut s = Scratch::default();
    let f = filter_step(r, dt);
    let _ = rollout_observed(&n, r, &f, steps, dt, &mut s, |_, q, _, _| y.push(q[j]));
    y
}

#[test]
fn oscillator_step_is_exact() {
    // Free undamped step: a rotation by ωΔt; forced with a constant input u: the static
    // offset g u/ω² is reached exactly.
    let (w, dt) = (300.0, 1e-3);
    let o = Oscillator::new(w, 0.0, 2.0, dt);
    let (c, s) = ((w * dt).cos(), (w * dt).sin());
    for (a, b) in o.phi.iter().zip([c, s / w, -w * s, c]) {
        assert!((a - b).abs() < 1e-12 * b.abs().max(1.0), "{a} vs {b}");
    }
    let xs = 2.0 / (w * w);
    let q1 = o.phi[0] * xs + (o.g0[0] + o.g1[0]) * 1.0;
    let v1 = o.phi[2] * xs + (o.g0[1] + o.g1[1]) * 1.0;
    assert!((q1 - xs).abs() < 1e-15 && v1.abs() < 1e-12, "{q1} {v1}");
    // A ramp u = t/Δt over one step from rest: q(Δt) = g/ω² (Δt − sin(ωΔt)/ω)/Δt.
    let q = o.g1[0];
    let want = 2.0 / (w * w) * (dt - s / w) / dt;
    assert!((q - want).abs() < 1e-10 * want.abs(), "{q} vs {want}");
}

/// The kernel's decay/growth rate and frequency equal the quasi-polynomial roots of
/// `piezo::delay` (the same modes) within 2 %, for P loops with delays and both gain signs
/// and undelayed rate feedback: mode 1 and the fastest-growing mode.
#[test]
fn kernel_rates_match_quasi_polynomial_roots() {
    let dt = 5e-5;
    let cs = spec(Sensor::PatchAverage, 6, 0.0, dt);
    let table = ConfigTable::build(&cs, &[0]).unwrap();
    let node = &table.nodes[0];
    let model = node.modal_model(0.0);
    let mut worst = (0.0f64, 0.0f64);
    for (gain_p, gain_r, delay) in [
        (-2e5, 0.0, 1e-3),
        (2e5, 0.0, 1e-3),
        (-2e5, 0.0, 4e-3),
        (-5e5, 0.0, 0.5e-3),
        (0.0, 300.0, 0.0),
    ] {
        let roots: Vec<Complex<f64>> = closed_loop_roots(&model, gain_p, gain_r, delay)
            .unwrap()
            .into_iter()
            .map(|r| r.unwrap())
            .collect();
        let k = (0..roots.len())
            .filter(|&k| roots[k].re > 0.0)
            .max_by(|&a, &b| roots[a].re.total_cmp(&roots[b].re))
            .unwrap_or(0);
        let d = (delay / dt).round() as usize;
        let (law, gain) = if gain_r != 0.0 {
            (Law::Rate, gain_r)
        } else {
            (Law::P, gain_p)
        };
        let r = p_rollout(gain, d, law);
        for j in [0, k] {
            // Long enough for ≈ 40 periods of the watched mode, at most 1 s.
            let dur = (80.0 * std::f64::consts::PI / roots[j].im).clamp(0.1, 1.0);
            let steps = (dur / dt) as usize;
            let y = history(node, &r, dt, steps, j, true);
            let (sigma, omega) = rate_and_freq(dt, &y, 0.1 * dur);
            let es = (sigma - roots[j].re).abs() / roots[j].re.abs();
            let ew = (omega - roots[j].im).abs() / roots[j].im;
            worst = (worst.0.max(es), worst.1.max(ew));
            assert!(
                es < 0.02 && ew < 0.02,
                "K_c {gain_p} K_r {gain_r} τ {delay}: mode {j}: kernel σ {sigma} ω {omega}, \
                 root {}",
                roots[j]
            );
        }
    }
    eprintln!("worst relative error: σ {:.2e}, ω {:.2e}", worst.0, worst.1);
}

/// PPF: the kernel's mode-1 rate and frequency equal the eigenvalue of the augmented state
/// space [q, q̇, ξ, ξ̇] (no delay, modal damping 0) within 2 %.
#[test]
fn ppf_rates_match_augmented_eigenvalues() {
    let dt = 5e-5;
    let cs = spec(Sensor::MidPatch, 4, 0.0, dt);
    let table = ConfigTable::build(&cs, &[0]).unwrap();
    let node = &table.nodes[0];
    let m = node.omega.len();
    let w1 = node.omega[0];
    for (g, wf_ratio, zf, d) in [
        (3e5, 1.5, 0.3, 0usize),
        (1e6, 2.0, 0.3, 0),
        (6e5, 1.2, 0.5, 0),
    ] {
        let wf = wf_ratio * w1;
        let mut a = DMatrix::<f64>::zeros(2 * m + 2, 2 * m + 2);
        for i in 0..m {
            a[(i, m + i)] = 1.0;
            a[(m + i, i)] = -node.omega[i].powi(2);
            a[(m + i, 2 * m)] = node.b[i] * g;
            a[(2 * m + 1, i)] = wf * wf * node.c[i];
        }
        a[(2 * m, 2 * m + 1)] = 1.0;
        a[(2 * m + 1, 2 * m)] = -wf * wf;
        a[(2 * m + 1, 2 * m + 1)] = -2.0 * zf * wf;
        let eig = a.complex_eigenvalues();
        // The structural root nearest ω1 (the filter's own root is the other one near ω_f).
        // The least damped root within 50 % of ω1 (the filter's own root near ω_f is the more
        // damped one for these ζ_f).
        let root = eig
            .iter()
            .filter(|l| l.im > 0.5 * w1 && l.im < 1.5 * w1)
            .max_by(|x, y| x.re.total_cmp(&y.re))
            .copied()
            .unwrap();
        let r = Rollout {
            law: Law::Ppf,
            ppf_omega: wf,
            ppf_zeta: zf,
            ..p_rollout(g, d, Law::Ppf)
        };
        let steps = (0.6 / dt) as usize;
        let y = history(node, &r, dt, steps, 0, false);
        let (sigma, omega) = rate_and_freq(dt, &y, 0.15);
        let es = (sigma - root.re).abs() / root.re.abs();
        let ew = (omega - root.im).abs() / root.im;
        eprintln!(
            "PPF g {g} ω_f/ω1 {wf_ratio}: σ {sigma:.4} vs {:.4}, ω {omega:.3} vs {:.3}",
            root.re, root.im
        );
        assert!(root.re < 0.0, "PPF damps mode 1: {root}");
        assert!(es < 0.02 && ew < 0.02, "σ {sigma} ω {omega} vs {root}");
    }
}

/// τ_d = 0, no damping, P control with the collocated patch-average sensor (c ∝ b): the
/// closed-loop energy ½ Σ(q̇² + ω² q²) + ½ K_c (Σ b q)(Σ c q) is conserved.
#[test]
fn undelayed_p_control_conserves_the_modal_energy() {
    let dt = 2e-4;
    let cs = spec(Sensor::PatchAverage, 6, 0.0, dt);
    let table = ConfigTable::build(&cs, &[0, 10, 20]).unwrap();
    let mut worst = 0.0f64;
    for node in &table.nodes {
        for gain in [-3e5, 2e5, 1e6] {
            let r = p_rollout(gain, 0, Law::P);
            let e_cl = |q: &[f64], v: &[f64]| {
                let mut e = 0.0;
                let (mut bq, mut cq) = (0.0, 0.0);
                for i in 0..q.len() {
                    e += 0.5 * (v[i] * v[i] + node.omega[i].powi(2) * q[i] * q[i]);
                    bq += node.b[i] * q[i];
                    cq += node.c[i] * q[i];
                }
                e + 0.5 * gain * bq * cq
            };
            let zero = vec![0.0; node.q0.len()];
            let e0 = e_cl(&node.q0, &zero);
            let mut dev = 0.0f64;
            let mut s = Scratch::default();
            let f = filter_step(&r, dt);
            let met = rollout_observed(node, &r, &f, 10_000, dt, &mut s, |_, q, v, _| {
                dev = dev.max((e_cl(q, v) - e0).abs() / e0);
            });
            assert!(met.diverged_at_s.is_none());
            worst = worst.max(dev);
        }
    }
    eprintln!("worst closed-loop energy deviation over 2 s: {worst:.2e}");
    // Measured 2.8e-5 (Δt = 0.2 ms: the first-order hold's O(Δt²) error of the sampled loop;
    // the free modal steps themselves are exact).
    assert!(worst < 1e-4, "{worst}");
}

/// The modal kernel with many modes against the FE Newmark transient of
/// `piezo::control::simulate`
/// (40 elements, 30 of 80 modes, 2 % modal damping in both): J1, J2 within 3e-4 relative for
/// delayed P loops of both signs and undelayed rate feedback, 3e-3 for a saturated delayed P
/// loop (the Newmark period error and the truncated modes).
#[test]
fn modal_kernel_matches_the_fe_transient() {
    let dt = 1e-4;
    // Modal damping 2 % (both models, all modes): without it a delayed loop anti-damps some of
    // the 30 modes and the comparison would be between two growing high modes.
    let zeta = 0.02;
    let cs = spec(Sensor::PatchAverage, 30, zeta, dt);
    let table = ConfigTable::build(&cs, &[6]).unwrap();
    let node = &table.nodes[0];
    let pb = PiezoBeam::new(
        cs.file.beam,
        {
            let mut p = cs.file.patch;
            p.length_m = 4.0 * cs.file.beam.length_m / 40.0;
            p
        },
        Mount::Clamped,
        40,
        6.0 * cs.file.beam.length_m / 40.0,
        Sensor::PatchAverage,
    )
    .unwrap();
    let duration = 1.0;
    let steps = (duration / dt).round() as usize;
    let (mut worst, mut worst_sat) = (0.0f64, 0.0f64);
    for (law, gain, delay, v_max) in [
        (Law::P, -2e5, 1e-3, f64::INFINITY),
        (Law::P, 2e5, 0.5e-3, f64::INFINITY),
        (Law::P, -1e6, 0.5e-3, 100.0),
        (Law::Rate, 300.0, 0.0, f64::INFINITY),
    ] {
        let d = (delay / dt).round() as usize;
        let r = Rollout {
            v_max,
            ..p_rollout(gain, d, law)
        };
        let mut s = Scratch::default();
        let met = rollout(node, &r, &filter_step(&r, dt), steps, dt, &mut s);
        let ctl = PiezoControl {
            law: match law {
                Law::Rate => ControlLaw::StrainRate { k_r: gain },
                _ => ControlLaw::Proportional { k_c: gain },
            },
            delay_s: delay,
            v_max,
        };
        let tr = simulate(
            &pb,
            &ctl,
            &RunSpec {
                dt_s: dt,
                duration_s: duration,
                zeta,
                initial: Initial::TipDeflection(0.01),
                manoeuvre: None,
            },
            None,
        )
        .unwrap();
        eprintln!(
            "FE diverged {:?}, kernel {:?} growth {}",
            tr.diverged_at_s, met.diverged_at_s, met.growth
        );
        let (j1, j2) = (
            tr.rms(0.0, duration) / tr.tip[0],
            tr.rms(duration / 2.0, duration) / tr.tip[0],
        );
        let e1 = (met.j1 - j1).abs() / j1;
        let e2 = (met.j2 - j2).abs() / j2;
        eprintln!(
            "{law:?} {gain} τ {delay}: J1 {:.5} vs FE {j1:.5}, J2 {:.5} vs {j2:.5}",
            met.j1, met.j2
        );
        if v_max.is_finite() {
            worst_sat = worst_sat.max(e1).max(e2);
        } else {
            worst = worst.max(e1).max(e2);
        }
    }
    eprintln!("worst relative J difference modal vs FE: {worst:.2e}, saturated {worst_sat:.2e}");
    // Measured 1.4e-4 (linear loops) and 2.0e-3 (saturated: the two integrators place the
    // switching instants of the clipped voltage differently within a step).
    assert!(worst < 3e-4, "{worst}");
    assert!(worst_sat < 3e-3, "{worst_sat}");
}

/// Same results with 1 and 2 threads and on a second run; bad rollouts are refused.
#[test]
fn deterministic_and_checked() {
    let cs = spec(Sensor::MidPatch, 6, 0.01, 2e-4);
    let table = ConfigTable::build(&cs, &[0, 5, 12]).unwrap();
    let rs: Vec<Rollout> = (0..24)
        .map(|i| Rollout {
            node: i % 3,
            v_max: if i % 2 == 0 { 100.0 } else { f64::INFINITY },
            ..p_rollout(
                -4e5 + 5e4 * i as f64,
                i % 7,
                [Law::P, Law::Rate, Law::P][i % 3],
            )
        })
        .collect();
    let a = run_cpu(&table, &rs, 2000, Some(1), &|| {}).unwrap();
    let b = run_cpu(&table, &rs, 2000, Some(2), &|| {}).unwrap();
    assert_eq!(a, b);
    let mut bad = rs[0];
    bad.delay_samples = MAX_DELAY_SAMPLES + 1;
    let e = run_cpu(&table, &[rs[1], bad], 10, None, &|| {}).unwrap_err();
    assert_eq!(
        e,
        PiezoBatchError::Rollout {
            index: 1,
            why: BadRollout::Delay {
                samples: MAX_DELAY_SAMPLES + 1
            }
        }
    );
    assert!(e.to_string().contains("ring buffer"), "{e}");
    bad = rs[0];
    bad.node = 3;
    assert!(
        check(&table, &bad)
            .unwrap_err()
            .to_string()
            .contains("node 3")
    );
}

/// The kernel's stability flag against the critical gains of `piezo::delay` (crossing
/// analysis of the same 6 modes, ζ = 1 %, mid-patch sensor): stable at 0.95 K_crit and
/// unstable at 1.05 K_crit on both sides, for three delays (Δt = 50 µs, 2 s).
#[test]
fn stability_flag_matches_the_critical_gains() {
    use crate::piezo::delay::critical_gains;
    let dt = 5e-5;
    let cs = spec(Sensor::MidPatch, 6, 0.01, dt);
    let table = ConfigTable::build(&cs, &[0, 12]).unwrap();
    let steps = (2.0 / dt) as usize;
    for (n, node) in table.nodes.iter().enumerate() {
        let model = node.modal_model(0.01);
        let wmax = 4.0 * model.omega[5];
        for tau in [0.4e-3, 1.0e-3, 1.6e-3] {
            let (kn, _, kp, _) = critical_gains(&model, tau, wmax, 20_000);
            let d = (tau / dt).round() as usize;
            for (k, want) in [
                (0.95 * kp, true),
                (1.05 * kp, false),
                (0.95 * kn, true),
                (1.05 * kn, false),
            ] {
                let r = Rollout {
                    node: n,
                    ..p_rollout(k, d, Law::P)
                };
                let m = run_cpu(&table, &[r], steps, Some(1), &|| {}).unwrap()[0];
                assert_eq!(
                    m.stable, want,
                    "x_p {} τ {tau}: K {k:.4e} (K_crit {kn:.4e} / {kp:.4e}): {m:?}",
                    node.x_frac
                );
            }
        }
    }
}
