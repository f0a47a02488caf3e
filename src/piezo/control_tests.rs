//! Tests of the controllers of the FE transient, the hub manoeuvre and the gain study.

use super::*;
use crate::piezo::gains::{self, GainsOptions};
use crate::piezo::{FlpFile, Mount, PiezoBeam, Sensor};
use nalgebra::{Complex, DMatrix, DVector};

fn file() -> FlpFile {
    FlpFile::builtin()
}

fn beam(mount: Mount, sensor: Sensor) -> PiezoBeam {
    let f = file();
    let m = match mount {
        Mount::Clamped => Mount::Clamped,
        Mount::Hub { .. } => f.hub_mount(),
    };
    PiezoBeam::new(f.beam, f.patch, m, 40, 0.0, sensor).unwrap()
}

fn hub() -> Mount {
    file().hub_mount()
}

// Decay (σ) or growth rate and damped frequency of a signal (shared with the piezo tests).
use crate::piezo::tests::rate_and_freq;

/// The FE engine against an independent formulation of the same closed loop. Newmark's
/// average-acceleration rule is the trapezoidal rule on the first-order form of
/// M q̈ + K q = K_a f V with x = [q; q̇]: q_{n+1} − q_n = Δt/2 (q̇_n + q̇_{n+1}) and
/// M(q̇_{n+1} − q̇_n) = Δt/2 (F_n + F_{n+1} − K(q_n + q_{n+1})) are both rules. The reference
/// solves that 2n × 2n linear step each time with the law V_k = sat(ℓᵀ x_{k−d}),
/// ℓ = [−K_c s; −K_r s] (V_k = 0 for k < d); without delay V_{n+1} is the fixed point of
/// V = sat(ℓᵀx_{n+1}(V)), x_{n+1} affine in V. It shares with the engine neither the
/// second-order Newmark update nor its scalar voltage solve nor its ring buffer. Cases: off
/// (the round-off floor), P, delayed P, strain rate, delayed P + rate, saturated with and
/// without delay; clamped and hub. Also the discrete work–energy balance, exact for the rule:
/// E_{n+1} − E_n = K_a (fᵀq_{n+1} − fᵀq_n)(V_n + V_{n+1})/2 (C = 0).
#[test]
fn engine_matches_the_trapezoidal_closed_loop_and_its_energy_balance() {
    let (dt, duration): (f64, f64) = (2e-4, 0.3);
    let steps = (duration / dt).round() as usize;
    for mount in [Mount::Clamped, hub()] {
        let pb = beam(mount, Sensor::PatchAverage);
        let n = pb.fe.dofs();
        // The rule in the scaled variables y = [q; Δt/2 q̇] (no M⁻¹; second block row × Δt/2):
        // [[I, −I], [Δt²/4 K, M]] y_{n+1}
        //     = [[I, I], [−Δt²/4 K, M]] y_n + [0; Δt²/4 K_a f] (V_n + V_{n+1}).
        let h2 = dt * dt / 4.0;
        let (m, kk) = (pb.fe.mass_matrix(), pb.fe.stiffness_matrix());
        let eye = DMatrix::<f64>::identity(n, n);
        let mut lhs = DMatrix::<f64>::zeros(2 * n, 2 * n);
        let mut rhs_m = DMatrix::<f64>::zeros(2 * n, 2 * n);
        lhs.view_mut((0, 0), (n, n)).copy_from(&eye);
        lhs.view_mut((0, n), (n, n)).copy_from(&(-&eye));
        lhs.view_mut((n, 0), (n, n)).copy_from(&(kk * h2));
        lhs.view_mut((n, n), (n, n)).copy_from(m);
        rhs_m.view_mut((0, 0), (n, n)).copy_from(&eye);
        rhs_m.view_mut((0, n), (n, n)).copy_from(&eye);
        rhs_m.view_mut((n, 0), (n, n)).copy_from(&(kk * -h2));
        rhs_m.view_mut((n, n), (n, n)).copy_from(m);
        let lhs = lhs.lu();
        let mut b = DVector::<f64>::zeros(2 * n);
        b.rows_mut(n, n).copy_from(&(&pb.f * (pb.ka * h2)));
        let g = lhs.solve(&b).unwrap();
        for (k_c, k_r, delay_s, v_max) in [
            (0.0, 0.0, 0.0, f64::INFINITY),
            (2e5, 0.0, 0.0, f64::INFINITY),
            (-2e5, 0.0, 1e-3, f64::INFINITY),
            (0.0, 300.0, 0.0, f64::INFINITY),
            (1e5, 100.0, 4e-4, f64::INFINITY),
            (2e5, 0.0, 0.0, 20.0),
            (1e5, 100.0, 4e-4, 20.0),
        ] {
            let ctl = PiezoControl {
                law: ControlLaw::from_gains(k_c, k_r),
                delay_s,
                v_max,
            };
            let spec = RunSpec {
                dt_s: dt,
                duration_s: duration,
                zeta: 0.0,
                initial: Initial::TipDeflection(0.01),
                manoeuvre: None,
            };
            let rec = simulate(&pb, &ctl, &spec, Some(&pb.f)).unwrap();
            assert_eq!(rec.tip.len(), steps + 1);
            // The reference.
            let mut ell = DVector::<f64>::zeros(2 * n);
            ell.rows_mut(0, n).axpy(-k_c, &pb.s, 0.0);
            ell.rows_mut(n, n).axpy(-k_r * 2.0 / dt, &pb.s, 0.0);
            let d = (delay_s / dt).round() as usize;
            let (q0, _, _) = initial_shape(&pb, 0.01).unwrap();
            let mut xs = vec![DVector::<f64>::zeros(2 * n)];
            xs[0].rows_mut(0, n).copy_from(&q0);
            let sat = |u: f64| u.clamp(-v_max, v_max);
            let mut vs = vec![if d == 0 { sat(ell.dot(&xs[0])) } else { 0.0 }];
            for k in 0..steps {
                let mut xp = lhs.solve(&(&rhs_m * &xs[k])).unwrap();
                xp.axpy(vs[k], &g, 1.0);
                let v1 = if d == 0 {
                    // x_{k+1} = xp + g V: V = sat(ℓᵀxp + ℓᵀg V), unique since ℓᵀg < 1.
                    let (u0, u1) = (ell.dot(&xp), ell.dot(&g));
                    assert!(u1 < 1.0);
                    sat(u0 / (1.0 - u1))
                } else if k + 1 >= d {
                    sat(ell.dot(&xs[k + 1 - d]))
                } else {
                    0.0
                };
                xp.axpy(v1, &g, 1.0);
                xs.push(xp);
                vs.push(v1);
            }
            let (mut dtip, mut dv) = (0.0f64, 0.0f64);
            for k in 0..=steps {
                let tip = pb.tip.dot(&xs[k].rows(0, n)); // y_q = q
                dtip = dtip.max((rec.tip[k] - tip).abs());
                dv = dv.max((rec.volt[k] - vs[k]).abs());
            }
            let vpeak = vs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            // Energy balance of the recorded run.
            let e0 = rec.energy[0];
            let mut de = 0.0f64;
            for k in 0..steps {
                let work =
                    pb.ka * (rec.probe[k + 1] - rec.probe[k]) * (rec.volt[k] + rec.volt[k + 1])
                        / 2.0;
                de = de.max((rec.energy[k + 1] - rec.energy[k] - work).abs());
            }
            let saturated = rec.volt.iter().filter(|v| v.abs() >= v_max).count();
            eprintln!(
                "{} {:?} τ {delay_s} V_max {v_max}: tip gap {dtip:.2e} m, V gap {dv:.2e} V \
                 (peak {vpeak:.1} V, {saturated} samples saturated), energy-balance gap \
                 {:.2e} of E(0)",
                mount.name(),
                ctl.law,
                de / e0
            );
            if k_c != 0.0 || k_r != 0.0 {
                assert!(vpeak > 1.0, "the loop acts");
            }
            if v_max.is_finite() {
                assert!(saturated > 100, "saturation is exercised");
            }
            // Measured (clamped | hub): tip ≤ 6.8e-12 | 1.24e-11 m of 1 cm, V ≤ 2.5e-9 of the
            // peak, energy balance ≤ 1.5e-10 E(0) — the same with control off: the round-off
            // floor of two solves with the stiff FE matrices (ω_max²Δt² ≈ 1e8), not a scheme gap.
            assert!(dtip < 5e-11, "tip differs by {dtip} m");
            assert!(dv <= 1e-8 * vpeak, "V differs by {dv}");
            assert!(de < 5e-10 * e0, "energy balance off by {de}");
        }
    }
}

/// Closed-loop PPF eigenpairs of the modal model with all FE modes (exact for τ_d = 0) and the
/// FE transient started in the real part of an eigenvector: the tip deflection is then one
/// damped sinusoid whose decay rate and frequency must equal the eigenvalue's.
#[test]
fn ppf_transient_matches_modal_closed_loop_eigenvalues() {
    for (mount, sensor) in [
        (Mount::Clamped, Sensor::PatchAverage),
        (hub(), Sensor::PatchAverage),
        (Mount::Clamped, Sensor::MidPatch),
    ] {
        let pb = beam(mount, sensor);
        let rigid = usize::from(matches!(mount, Mount::Hub { .. }));
        let count = pb.fe.dofs() - rigid;
        let modal = pb.modal(count, 0.0).unwrap();
        let modes = pb.fe.modes(count + rigid).unwrap();
        let gcrit = ppf_static_limit(&modal);
        let (g, omega_f, zeta_f) = (0.5 * gcrit, modal.omega[0], PPF_ZETA_DEFAULT);
        let a = ppf_state_matrix(&modal, g, omega_f, zeta_f);
        let eig = a.clone().complex_eigenvalues();
        // The two closed-loop roots near ω₁ (structure and filter).
        let mut near: Vec<Complex<f64>> = eig
            .iter()
            .copied()
            .filter(|l| l.im > 0.0 && l.im < 2.0 * omega_f)
            .collect();
        near.sort_by(|x, y| x.im.total_cmp(&y.im));
        assert_eq!(near.len(), 2, "{near:?}");
        let m = count;
        for lam in near {
            // Eigenvector by inverse iteration on the complex matrix (A − λ I) v = v_prev.
            let ac = a.map(|x| Complex::new(x, 0.0));
            let shift = ac - DMatrix::identity(2 * m + 2, 2 * m + 2) * (lam * (1.0 + 1e-12));
            let lu = shift.lu();
            let mut v = nalgebra::DVector::from_element(2 * m + 2, Complex::new(1.0, 0.0));
            for _ in 0..3 {
                v = lu.solve(&v).unwrap();
                let nrm = v.norm();
                v /= Complex::new(nrm, 0.0);
            }
            let mut q = DVector::zeros(pb.fe.dofs());
            let mut qd = DVector::zeros(pb.fe.dofs());
            for j in 0..m {
                let phi = DVector::from_column_slice(&modes.shapes[j + rigid].dofs);
                q.axpy(v[j].re, &phi, 1.0);
                qd.axpy(v[m + j].re, &phi, 1.0);
            }
            let scale = 0.01 / pb.tip.dot(&q).abs().max(1e-300);
            let ctl = PiezoControl {
                law: ControlLaw::Ppf { g, omega_f, zeta_f },
                delay_s: 0.0,
                v_max: f64::INFINITY,
            };
            let rec = simulate(
                &pb,
                &ctl,
                &RunSpec {
                    dt_s: 1e-4,
                    duration_s: (4.0 / lam.re.abs())
                        .max(6.0 * 2.0 * std::f64::consts::PI / lam.im)
                        .min(1.5),
                    zeta: 0.0,
                    initial: Initial::State {
                        q: q * scale,
                        v: qd * scale,
                        xi: v[2 * m].re * scale,
                        xi_dot: v[2 * m + 1].re * scale,
                    },
                    manoeuvre: None,
                },
                None,
            )
            .unwrap();
            let (sigma, omega) = rate_and_freq(&rec.t, &rec.tip, 0.0);
            eprintln!(
                "{} {sensor:?}: g = {g:.4e} (g_crit {gcrit:.4e}), eigenvalue {:.4} {:+.4}i, FE σ {sigma:.4} ω {omega:.4}",
                mount.name(),
                lam.re,
                lam.im
            );
            // Measured: σ within 0.12 %, ω within 0.04 % (Newmark period error (ωΔt)²/12 ≈ 1e-5;
            // σ from the peaks of a sampled sinusoid).
            assert!(
                (sigma - lam.re).abs() < 0.003 * lam.re.abs(),
                "σ {sigma} vs {}",
                lam.re
            );
            assert!(
                (omega - lam.im).abs() < 1e-3 * lam.im,
                "ω {omega} vs {}",
                lam.im
            );
        }
    }
}

/// PPF static limit: g_crit = 1/Σ b_i c_i/ω_i² (all modes) equals the closed form
/// 1/(sᵀ K⁻¹ K_a f) of the FE matrices; the modal closed loop is stable at 0.9 g_crit and has a
/// real positive root at 1.1 g_crit; the FE transient decays at 0.9 and diverges at 1.1.
#[test]
fn ppf_static_limit_separates_decay_from_divergence() {
    for sensor in [Sensor::PatchAverage, Sensor::MidPatch] {
        let pb = beam(Mount::Clamped, sensor);
        let n = pb.fe.dofs();
        let modal = pb.modal(n, 0.0).unwrap();
        let gcrit = ppf_static_limit(&modal);
        let kinv_f = pb
            .fe
            .stiffness_matrix()
            .clone()
            .lu()
            .solve(&(&pb.f * pb.ka))
            .unwrap();
        let closed = 1.0 / pb.s.dot(&kinv_f);
        assert!(
            (gcrit - closed).abs() < 1e-8 * closed,
            "{gcrit} vs {closed}"
        );
        let omega_f = modal.omega[0];
        // A truncated modal sum misses the patch's local static compliance: 10 modes give a
        // g_crit 17 % too high (measured), so the limit needs all modes (or a static residual).
        let g10 = ppf_static_limit(&pb.modal(10, 0.0).unwrap());
        assert!(g10 > 1.16 * gcrit && g10 < 1.18 * gcrit, "{g10} vs {gcrit}");
        for (frac, stable) in [(0.9, true), (1.1, false)] {
            let g = frac * gcrit;
            // Static loop stiffness K − g K_a f sᵀ: definite below g_crit, not above.
            let ks = pb.fe.stiffness_matrix() - (&pb.f * pb.ka) * pb.s.transpose() * g;
            let ev = ks.complex_eigenvalues();
            let min_re = ev.iter().map(|l| l.re).fold(f64::INFINITY, f64::min);
            assert_eq!(
                min_re > 0.0,
                stable,
                "{frac}: static stiffness eigenvalue {min_re}"
            );
            let eig = ppf_state_matrix(&modal, g, omega_f, PPF_ZETA_DEFAULT).complex_eigenvalues();
            let re_max = eig.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max);
            // Round-off of the undamped high modes (|λ| up to 4e4 s⁻¹) is ≈ 1e-3 s⁻¹ in Re
            // (measured 1.2e-3 at 0.9 g_crit); the divergent root at 1.1 g_crit is real and ≫.
            if stable {
                assert!(re_max < 1e-2, "{frac}: max Re {re_max}");
            } else {
                assert!(
                    eig.iter().any(|l| l.re > 1.0 && l.im.abs() < 1e-6 * l.re),
                    "{frac}: no real divergent root, max Re {re_max}"
                );
            }
            let rec = simulate(
                &pb,
                &PiezoControl {
                    law: ControlLaw::Ppf {
                        g,
                        omega_f,
                        zeta_f: PPF_ZETA_DEFAULT,
                    },
                    delay_s: 0.0,
                    v_max: f64::INFINITY,
                },
                &RunSpec {
                    dt_s: 2e-4,
                    duration_s: 3.0,
                    zeta: 0.0,
                    initial: Initial::TipDeflection(0.01),
                    manoeuvre: None,
                },
                None,
            )
            .unwrap();
            let last = rec
                .tip
                .iter()
                .rev()
                .take(500)
                .fold(0.0f64, |m, w| m.max(w.abs()));
            eprintln!(
                "{sensor:?} PPF {frac} g_crit ({g:.4e}): max Re {re_max:.4}, final |w| {last:.3e}, diverged {:?}",
                rec.diverged_at_s
            );
            if stable {
                assert!(rec.diverged_at_s.is_none() && last < 0.01 * 0.5);
            } else {
                assert!(rec.diverged_at_s.is_some());
            }
        }
    }
}

/// The manoeuvre: the rigid-body angle (e_θᵀ M q)/M_θθ reaches the design angle at the lock
/// (its equation J_tot ψ̈ = τ is integrated exactly by Newmark with the re-solved acceleration
/// at the switch), under every controller (the patch moment is internal); the work–energy
/// balance E(t) = ∫ τ θ̇ dt holds step by step in the free phase (trapezoidal rule, exact for the
/// discrete scheme) and energy is conserved after the lock (no control, no damping); the
/// lock conserves the elastic momentum.
#[test]
fn manoeuvre_rigid_angle_work_and_lock() {
    let f = file();
    let pb = beam(hub(), Sensor::PatchAverage);
    let mv = Manoeuvre::bang_bang(&pb, 0.8, 1.0).unwrap();
    let jt = pb.fe.mass_matrix()[(0, 0)];
    // J_tot in closed form: J_h + ρA l³/3 + ρ_p A_p l_p³/3 (root patch) + m_t l² = 8.3347e-3.
    let (b, p) = (f.beam, f.patch);
    let closed = f.hub.hub_inertia_kg_m2
        + b.rho_a() * b.length_m.powi(3) / 3.0
        + p.density_kg_m3 * p.width_m * p.thickness_m * p.length_m.powi(3) / 3.0
        + f.hub.tip_mass_kg * b.length_m.powi(2);
    assert!((jt - closed).abs() < 1e-12 * closed, "{jt} vs {closed}");
    assert!((jt - 8.3347e-3).abs() < 1e-7);
    assert!((mv.torque_n_m - 3.2 * jt).abs() < 1e-15);
    let spec = RunSpec {
        dt_s: f.study.dt_s,
        duration_s: 2.0,
        zeta: 0.0,
        initial: Initial::Rest,
        manoeuvre: Some(mv),
    };
    for law in [
        ControlLaw::Off,
        ControlLaw::Proportional { k_c: 4e5 },
        ControlLaw::StrainRate { k_r: 200.0 },
        ControlLaw::Ppf {
            g: 5e5,
            omega_f: 70.0,
            zeta_f: 0.3,
        },
    ] {
        let ctl = PiezoControl {
            law,
            delay_s: 0.0,
            v_max: 100.0,
        };
        let rec = simulate(&pb, &ctl, &spec, None).unwrap();
        assert!(rec.diverged_at_s.is_none());
        let li = rec.lock_index.unwrap();
        assert_eq!(li, 5000);
        let psi = rec.rigid_angle[li - 1..=li - 1][0];
        // One step before the lock: ψ(T − Δt) = θ_f − ½ α Δt² exactly.
        let alpha = mv.torque_n_m / jt;
        let expect = 0.8 - 0.5 * alpha * spec.dt_s * spec.dt_s;
        assert!((psi - expect).abs() < 1e-12, "{law:?}: ψ {psi} vs {expect}");
        // Mid-manoeuvre: ψ(t_s) = ½ α t_s².
        assert!((rec.rigid_angle[2500] - 0.5 * alpha * 0.25).abs() < 1e-12);
        if law == ControlLaw::Off {
            // Work–energy in the free phase: E_n = Σ τ_k (θ_{k+1} − θ_k).
            let mut work = 0.0;
            let mut worst: f64 = 0.0;
            for k in 0..li - 1 {
                let tau = if k < 2500 {
                    mv.torque_n_m
                } else {
                    -mv.torque_n_m
                };
                work += tau * (rec.hub_angle[k + 1] - rec.hub_angle[k]);
                worst = worst.max((rec.energy[k + 1] - work).abs());
            }
            let emax = rec.energy[..li].iter().fold(0.0f64, |m, e| m.max(*e));
            assert!(worst < 1e-10 * emax, "work–energy gap {worst} of {emax}");
            // After the lock: conserved.
            let e_after = &rec.energy[li..];
            let spread = e_after
                .iter()
                .fold(0.0f64, |m, e| m.max((e - e_after[0]).abs()));
            assert!(
                spread < 1e-9 * e_after[0],
                "energy after lock drifts {spread}"
            );
            // Elastic energy of the ringing ≪ the rigid kinetic energy at mid-manoeuvre.
            eprintln!(
                "E at mid-manoeuvre {:.4e} J, ringing energy after lock {:.4e} J, θ_lock {:.6}",
                rec.energy[2500], e_after[0], rec.hub_angle[li]
            );
        }
    }
}

/// The lock conserves the elastic momentum M_wθ θ̇ + M_ww ẇ: checked on a free hub spinning
/// with an elastic velocity, whose locked continuation must be the clamped beam's transient
/// from ẇ⁺ = ẇ⁻ + M_ww⁻¹ M_wθ θ̇⁻ computed here independently, for one step of Newmark.
#[test]
fn lock_carries_the_state_over() {
    let pb = beam(hub(), Sensor::PatchAverage);
    let n = pb.fe.dofs();
    let m = pb.fe.mass_matrix();
    // Rigid spin at 1 rad/s plus an elastic velocity of mode 1.
    let modes = pb.fe.modes(2).unwrap();
    let phi = DVector::from_column_slice(&modes.shapes[1].dofs);
    let mut v = phi.clone() * 0.1;
    v[0] += 1.0;
    let dt = 1e-4;
    let mv = Manoeuvre {
        torque_n_m: 0.0,
        switch_s: dt,
        lock_s: dt,
    };
    let rec = simulate(
        &pb,
        &PiezoControl::off(),
        &RunSpec {
            dt_s: dt,
            duration_s: 0.05,
            zeta: 0.0,
            initial: Initial::State {
                q: DVector::zeros(n),
                v: v.clone(),
                xi: 0.0,
                xi_dot: 0.0,
            },
            manoeuvre: Some(mv),
        },
        None,
    )
    .unwrap();
    // Independent: the clamped (locked) beam from the state after one free step.
    let mww = m.view((1, 1), (n - 1, n - 1)).into_owned();
    let kww = pb
        .fe
        .stiffness_matrix()
        .view((1, 1), (n - 1, n - 1))
        .into_owned();
    // One free Newmark step from q = 0, v, a0 = M⁻¹(−K·0) = 0 (no force): q1 = dt v, v1 = v
    // (K q enters at second order: solve it properly).
    let k = pb.fe.stiffness_matrix();
    let lhs = m + k * (dt * dt / 4.0);
    let rhs = -(k * (&v * dt));
    let a1 = lhs.lu().solve(&rhs).unwrap();
    let q1 = &v * dt + &a1 * (dt * dt / 4.0);
    let v1 = &v + &a1 * (dt / 2.0);
    let p = m.view((1, 0), (n - 1, n)) * &v1; // elastic momentum before the lock
    let wd = mww.clone().lu().solve(&p).unwrap();
    let w = q1.rows(1, n - 1).into_owned();
    // Locked energy from this state must equal the recorded energy after the lock.
    let e_expect = 0.5 * wd.dot(&(&mww * &wd)) + 0.5 * w.dot(&(&kww * &w));
    let li = rec.lock_index.unwrap();
    assert_eq!(li, 1);
    assert!(
        (rec.energy[li] - e_expect).abs() < 1e-12 * e_expect,
        "{} vs {e_expect}",
        rec.energy[li]
    );
    assert!((rec.tip[li] - pb.tip.dot(&q1)).abs() < 1e-15);
    // The lock dissipates ½ Δvᵀ M Δv ≥ 0 (a plastic impact): energy after < before.
    let e_before = 0.5 * v1.dot(&(m * &v1)) + 0.5 * q1.dot(&(k * &q1));
    assert!(rec.energy[li] < e_before);
}

/// PSD: Parseval with the stated normalization (Σ P Δf = Σ (w y)²/Σ w²) to round-off, and a
/// sinusoid's peak at its frequency (within a bin).
#[test]
fn psd_normalization_and_peak() {
    let fs = 5000.0;
    let n = 15001;
    let y: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            0.003 * (2.0 * std::f64::consts::PI * 17.3 * t).sin() + 0.001 * (7.0 * t).cos()
        })
        .collect();
    let (f, p) = gains::psd(&y, fs);
    let df = f[1] - f[0];
    let w: Vec<f64> = (0..n)
        .map(|i| {
            (std::f64::consts::PI * i as f64 / (n - 1) as f64)
                .sin()
                .powi(2)
        })
        .collect();
    let lhs: f64 = p.iter().sum::<f64>() * df;
    let rhs: f64 = w.iter().zip(&y).map(|(a, b)| (a * b).powi(2)).sum::<f64>()
        / w.iter().map(|a| a * a).sum::<f64>();
    assert!((lhs - rhs).abs() < 1e-12 * rhs, "{lhs} vs {rhs}");
    let (pk, fk) = gains::band_peak(&f, &p, 10.0, 30.0);
    assert!(pk > 0.0 && (fk - 17.3).abs() <= df, "{fk}");
}

/// FE first mode of the locked beam (clamped, tip mass) with a non-structural patch equals the
/// Euler–Bernoulli cantilever with tip mass: 1 + cos βL cosh βL + μ βL (cos βL sinh βL −
/// sin βL cosh βL) = 0, μ = m_t/(ρAL).
#[test]
fn locked_first_mode_matches_cantilever_with_tip_mass() {
    let f = file();
    let mut patch = f.patch;
    patch.structural = false;
    let pb = PiezoBeam::new(f.beam, patch, f.hub_mount(), 40, 0.0, Sensor::PatchAverage).unwrap();
    let w = gains::locked_modal(&pb).unwrap().omega[0];
    let l = f.beam.length_m;
    let mu = f.hub.tip_mass_kg / (f.beam.rho_a() * l);
    let g = |x: f64| 1.0 + x.cos() * x.cosh() + mu * x * (x.cos() * x.sinh() - x.sin() * x.cosh());
    let (mut a, mut b) = (0.5, 1.875);
    assert!(g(a) * g(b) < 0.0);
    for _ in 0..200 {
        let c = 0.5 * (a + b);
        if g(a) * g(c) <= 0.0 {
            b = c;
        } else {
            a = c;
        }
    }
    let bl = 0.5 * (a + b);
    let w_eb = (bl / l).powi(2) * (f.beam.ei() / f.beam.rho_a()).sqrt();
    assert!((w - w_eb).abs() < 1e-6 * w_eb, "{w} vs {w_eb}");
}

/// The gain study with its defaults: every default gain stable; the reported numbers of
/// README (measured; tolerances in the comments).
#[test]
fn gain_study_comparison() {
    let f = file();
    let opt = GainsOptions::default();
    let r = gains::run(&f, &opt, None).unwrap();
    for row in &r.rows {
        eprintln!(
            "{:>5} {:>11.4e}: during {:.4} after {:.4} whole {:.4}  rms {:.3e} {:.3e} {:.3e}  psd {:.3e}@{:.2} {:.3e}@{:.2} {:.3e}@{:.2}  Vpk {:.1} sat {:.3}",
            row.law,
            row.gain,
            row.during,
            row.after,
            row.whole,
            row.rms_m[0],
            row.rms_m[1],
            row.rms_m[2],
            row.psd_peak[0],
            row.psd_peak_hz[0],
            row.psd_peak[1],
            row.psd_peak_hz[1],
            row.psd_peak[2],
            row.psd_peak_hz[2],
            row.v_peak,
            row.saturated
        );
        assert!(row.diverged_at_s.is_none(), "{row:?}");
    }
    for rr in &r.release {
        eprintln!(
            "release {:>5} {:.4e}: J1 {:.4} J2 {:.4} final {:.3e}",
            rr.law, rr.gain, rr.j1, rr.j2, rr.final_amplitude_m
        );
    }
    eprintln!(
        "freqs {:?} τ0 {} J {} ψ {} gcrit {:?} ω_f {}",
        r.frequencies,
        r.torque_n_m,
        r.inertia_kg_m2,
        r.rigid_angle_before_lock_rad,
        r.ppf_g_crit,
        r.ppf_omega_rad_s
    );
    // README numbers. The values below are this deterministic run's (measured); ±0.005 on the
    // norms covers platform round-off in 15000 Newmark steps with kinks from saturation.
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol;
    let fr = r.frequencies;
    assert!(close(fr.clamped_hz, 13.09, 0.005) && close(fr.free_hub_hz, 33.85, 0.005));
    // Free-hub and locked static limits agree: the patch moment is self-equilibrated, so the
    // elastic static deflection is that of the clamped beam in both.
    assert!((r.ppf_g_crit[0] - r.ppf_g_crit[1]).abs() < 1e-6 * r.ppf_g_crit[1]);
    assert!(close(r.ppf_g_crit[1], 5.428e6, 1e3));
    assert!((r.rigid_angle_before_lock_rad - 0.8).abs() < 1e-6); // one step before the lock
    let row = |law: &str, frac: f64| {
        r.rows
            .iter()
            .find(|x| x.law == law && (x.gain - frac).abs() <= 1e-6 * frac.abs().max(1.0))
            .unwrap()
    };
    let g0 = r.ppf_g_crit[1];
    let best = |l: &str| &r.rows[r.best.iter().find(|b| b.0 == l).unwrap().1.unwrap()];
    // Best P (by the whole-run norm) is 0.1/G(0) = 5.43e5 V/strain: whole 0.940, during 0.952,
    // after 0.243; at 1/G(0) the stiffened beam rings after the lock at 12× the uncontrolled
    // RMS (P removes no energy; the lock-time state decides the ringing).
    let p = best("p");
    assert!(close(p.gain, 0.1 * g0, 1.0));
    assert!(close(p.whole, 0.940, 0.005) && close(p.during, 0.952, 0.005));
    assert!(close(p.after, 0.243, 0.005));
    assert!(close(row("p", g0).after, 12.12, 0.06));
    // PPF: its static softening raises the manoeuvre's quasi-static deflection (during > 1 from
    // 0.25 g_crit on, 1.52 at 0.9 g_crit) while it damps the ringing after the lock (0.137 at
    // 0.25 g_crit); best whole 0.981 at 0.1 g_crit.
    assert!(close(row("ppf", 0.25 * g0).after, 0.137, 0.005));
    assert!(close(row("ppf", 0.9 * g0).during, 1.516, 0.005));
    for frac in [0.25, 0.5, 0.75, 0.9] {
        assert!(row("ppf", frac * g0).during > 1.0);
    }
    let ppf = best("ppf");
    assert!(close(ppf.gain, 0.1 * g0, 1.0) && close(ppf.whole, 0.981, 0.005));
    assert!(close(ppf.during, 0.994, 0.005) && close(ppf.after, 0.212, 0.005));
    // Strain rate: the best whole-run norm of the three, 0.834 at ζ₁ = 0.1; it damps the
    // free-hub ringing during the manoeuvre (during 0.831, PSD peak at the free-hub mode 12×
    // lower), but the quasi-static deflection it leaves at the lock then rings (after 0.93).
    let rate = best("rate");
    assert!(close(rate.whole, 0.834, 0.005) && close(rate.during, 0.831, 0.005));
    assert!(close(rate.after, 0.932, 0.005));
    let ratio = r.rows[0].psd_peak[2] / rate.psd_peak[2];
    assert!(ratio > 11.8 && ratio < 12.8, "{ratio}"); // measured 12.3
    // Uncontrolled RMS during and after: 0.247 mm and 29 µm.
    assert!(close(r.rows[0].rms_m[0], 2.471e-4, 1e-6) && close(r.rows[0].rms_m[1], 2.905e-5, 2e-7));
    assert!(rate.whole < p.whole && p.whole < ppf.whole && ppf.whole < 1.0);
    // Free release of the clamped beam from 1 cm (1 s, 100 V): no control J1 = 0.687, J2 = 0.688;
    // P (2e5, τ = 0) the same (no energy removed), still 9.95 mm after 1 s; PPF (½ g_crit,
    // ω_f = ω₁) J1 0.337, J2 0.088, 0.45 mm left; strain rate (ζ₁ = 0.05) J1 0.347, J2 0.107,
    // 0.42 mm left.
    let rel = |l: &str| r.release.iter().find(|x| x.law == l).unwrap();
    for (l, j1, j2, fin) in [
        ("off", 0.687, 0.688, 9.94e-3),
        ("p", 0.688, 0.687, 9.95e-3),
        ("ppf", 0.337, 0.088, 4.5e-4),
        ("rate", 0.347, 0.107, 4.2e-4),
    ] {
        let x = rel(l);
        assert!(x.diverged_at_s.is_none());
        assert!(close(x.j1, j1, 0.003) && close(x.j2, j2, 0.003), "{x:?}");
        assert!(close(x.final_amplitude_m, fin, 0.05 * fin), "{x:?}");
    }
}

/// Delayed PPF: the decay rate and frequency of the slow closed-loop root near ω₁ seen in the
/// FE transient (first modal coordinate, started in the undelayed eigenvector, read after the
/// fast root has died out) equal the root of the delayed characteristic function (asked: 5 %).
#[test]
fn delayed_ppf_matches_quasi_polynomial_root() {
    let pb = beam(Mount::Clamped, Sensor::PatchAverage);
    let n = pb.fe.dofs();
    let modal = pb.modal(n, 0.0).unwrap();
    let modes = pb.fe.modes(n).unwrap();
    let gcrit = ppf_static_limit(&modal);
    let (g, omega_f, zeta_f) = (0.5 * gcrit, modal.omega[0], PPF_ZETA_DEFAULT);
    let a = ppf_state_matrix(&modal, g, omega_f, zeta_f);
    for delay_s in [1e-3, 3e-3] {
        let roots = ppf_delayed_roots(&modal, g, omega_f, zeta_f, delay_s);
        // The slow one of the two roots near ω₁ (the second in frequency order).
        let r = roots[1].unwrap();
        let r0 = roots[0].unwrap();
        // Start in the undelayed slow eigenvector.
        let lam0 = {
            let mut e: Vec<Complex<f64>> = a
                .clone()
                .complex_eigenvalues()
                .iter()
                .copied()
                .filter(|l| l.im > 0.0)
                .collect();
            e.sort_by(|x, y| x.im.total_cmp(&y.im));
            e[1]
        };
        let ac = a.map(|x| Complex::new(x, 0.0));
        let lu = (ac - DMatrix::identity(2 * n + 2, 2 * n + 2) * (lam0 * (1.0 + 1e-12))).lu();
        let mut v = DVector::from_element(2 * n + 2, Complex::new(1.0, 0.0));
        for _ in 0..3 {
            v = lu.solve(&v).unwrap();
            let nrm = v.norm();
            v /= Complex::new(nrm, 0.0);
        }
        let mut q = DVector::zeros(n);
        let mut qd = DVector::zeros(n);
        for j in 0..n {
            let phi = DVector::from_column_slice(&modes.shapes[j].dofs);
            q.axpy(v[j].re, &phi, 1.0);
            qd.axpy(v[n + j].re, &phi, 1.0);
        }
        let scale = 0.01 / pb.tip.dot(&q).abs();
        let probe = pb.fe.mass_matrix() * DVector::from_column_slice(&modes.shapes[0].dofs);
        let rec = simulate(
            &pb,
            &PiezoControl {
                law: ControlLaw::Ppf { g, omega_f, zeta_f },
                delay_s,
                v_max: f64::INFINITY,
            },
            &RunSpec {
                dt_s: 5e-5,
                duration_s: 0.8,
                zeta: 0.0,
                initial: Initial::State {
                    q: q * scale,
                    v: qd * scale,
                    xi: v[2 * n].re * scale,
                    xi_dot: v[2 * n + 1].re * scale,
                },
                manoeuvre: None,
            },
            Some(&probe),
        )
        .unwrap();
        let (sigma, omega) = rate_and_freq(&rec.t, &rec.probe, 0.3);
        eprintln!(
            "τ {delay_s}: roots {:.4}{:+.4}i (fast), {:.4}{:+.4}i (slow); FE σ {sigma:.4} ω {omega:.4}",
            r0.re, r0.im, r.re, r.im
        );
        assert!(rec.diverged_at_s.is_none());
        // Measured: σ to 1e-5 relative, ω to 3e-6 (Newmark period error (ωΔt)²/12 = 3e-6);
        // the slow roots are −5.714 s⁻¹ (1 ms) and −4.416 s⁻¹ (3 ms), −6.433 s⁻¹ undelayed.
        assert!(
            (sigma - r.re).abs() < 1e-3 * r.re.abs(),
            "σ {sigma} vs {}",
            r.re
        );
        assert!((omega - r.im).abs() < 1e-4 * r.im, "ω {omega} vs {}", r.im);
        let expect = if delay_s < 2e-3 { -5.714 } else { -4.416 };
        assert!((r.re - expect).abs() < 1e-3);
    }
}

/// Bad input: errors name the parameter and the value, never a panic.
#[test]
fn bad_input_is_reported() {
    let f = file();
    let clamped = beam(Mount::Clamped, Sensor::PatchAverage);
    let e = Manoeuvre::bang_bang(&clamped, 0.8, 1.0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("mount") && e.contains("hub"), "{e}");
    let pb = beam(hub(), Sensor::PatchAverage);
    let mut mv = Manoeuvre::bang_bang(&pb, 0.8, 1.0).unwrap();
    mv.switch_s = 0.50003;
    let spec = RunSpec {
        dt_s: 2e-4,
        duration_s: 1.5,
        zeta: 0.0,
        initial: Initial::Rest,
        manoeuvre: Some(mv),
    };
    let e = simulate(&pb, &PiezoControl::off(), &spec, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("switch_s") && e.contains("0.50003"), "{e}");
    let bad = PiezoControl {
        law: ControlLaw::Ppf {
            g: 1e6,
            omega_f: -3.0,
            zeta_f: 0.3,
        },
        delay_s: 0.0,
        v_max: 100.0,
    };
    let e = simulate(&pb, &bad, &spec, None).unwrap_err().to_string();
    assert!(e.contains("omega_f") && e.contains("-3"), "{e}");
    let opt = GainsOptions {
        duration_s: 0.5,
        ..GainsOptions::default()
    };
    let e = gains::run(&f, &opt, None).unwrap_err().to_string();
    assert!(e.contains("duration_s") && e.contains("0.5"), "{e}");
    let opt = GainsOptions {
        x_frac: 1.2,
        ..GainsOptions::default()
    };
    let e = gains::run(&f, &opt, None).unwrap_err().to_string();
    assert!(e.contains("x_frac") && e.contains("1.2"), "{e}");
}
