//! Assumed-modes flexible links: the TFLFJ of thesis app.II against the listed modal
//! frequencies, the floating-frame FE reference, the rigid-link limit and energy conservation.

use flexarm::dynamics::beam::ffr::FfrArm;
use flexarm::dynamics::compiled::CompiledModel;
use flexarm::dynamics::flexible::{self, clamped_frequencies_hz, end_load};
use flexarm::dynamics::{Integrator, RotorCoupling, State, StepReport};
use flexarm::model::{Model, urdf};
use std::path::Path;
use std::sync::Arc;

fn tflfj() -> Model {
    urdf::load_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/tflfj.urdf")).unwrap()
}

fn compiled(m: Model, dt: f64) -> CompiledModel {
    CompiledModel::new(Arc::new(m), RotorCoupling::Thesis, Integrator::Rk4, dt).unwrap()
}

fn with_modes(m: &Model, modes: usize) -> Model {
    m.with_flexible_edited(|_, f| f.modes = modes)
}

/// Smooth rest-to-rest torque pulses (N·m): a sin² pulse up over [0, 0.5] s, the mirror pulse
/// down over [0.5, 1] s, then zero.
fn pulses(t: f64, tau: &mut [f64]) {
    let amp = [0.4, 0.15];
    let s = if t < 0.5 {
        (std::f64::consts::PI * t / 0.5).sin().powi(2)
    } else if t < 1.0 {
        -(std::f64::consts::PI * (t - 0.5) / 0.5).sin().powi(2)
    } else {
        0.0
    };
    for (k, a) in tau.iter_mut().zip(amp) {
        *k = a * s;
    }
}

#[test]
fn tflfj_loads_with_the_listed_end_loads() {
    let m = tflfj();
    assert_eq!(m.n_links(), 2);
    assert_eq!(m.n_modes(), 4);
    let cm = compiled(m.clone(), 1e-4);
    assert_eq!(
        cm.layout().n_x,
        8,
        "2 link rotations, 2 rotors, 4 modal amplitudes"
    );
    // thesis app.II: link 1 carries 0.8 kg and 0.0522 kg·m² about the elbow (rotor 2 + link 2 +
    // payload), link 2 the payload 0.1 kg with 5e-4 kg·m².
    let (m1, j1) = end_load(&m, 0);
    let (m2, j2) = end_load(&m, 1);
    let j1_expected = 0.01 + 0.4 * 0.5f64.powi(3) / 3.0 + 0.1 * 0.25 + 5e-4;
    assert!((m1 - 0.8).abs() < 1e-12, "{m1}");
    assert!((j1 - j1_expected).abs() < 1e-12, "{j1} vs {j1_expected}");
    assert!(
        (m2 - 0.1).abs() < 1e-12 && (j2 - 5e-4).abs() < 1e-15,
        "{m2} {j2}"
    );
    // The rigid shadow carries the beams as rods: 0.2 kg each.
    assert!((m.bodies[0].inertia.mass - 0.2).abs() < 1e-12);
    assert!((m.bodies[1].inertia.mass - 0.8).abs() < 1e-12);
}

#[test]
fn clamped_free_roots_are_the_euler_bernoulli_values() {
    let r = flexible::clamped_mass_roots(0.0, 0.0, 4);
    for (got, want) in r
        .iter()
        .zip([1.875_104_07, 4.694_091_13, 7.854_757_44, 10.995_540_7])
    {
        assert!((got - want).abs() < 1e-7, "{got} vs {want}");
    }
}

#[test]
fn tflfj_link_frequencies_match_the_thesis_listing() {
    // thesis app.II: listed clamped-with-end-load frequencies, Hz.
    let m = tflfj();
    let listed = [[1.2220, 4.5214], [3.6762, 24.8624]];
    for (i, want) in listed.iter().enumerate() {
        let (mt, jt) = end_load(&m, i);
        let f = m.flexible_link(i).unwrap();
        let got = clamped_frequencies_hz(f, mt, jt, 2);
        eprintln!("link {i}: {got:?} Hz vs listed {want:?}");
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            // With E = 202.6 GPa (the fit of thesis app.II) three listed values agree to 0.03 %
            // (measured ≤ 2.6e-4, the listing's printed digits); link 2's second mode comes
            // out 0.28 % below the listed 24.8624 Hz (README: the listing's end inertia or
            // digits for that mode; no single E fits all four better).
            let tol = if (i, k) == (1, 1) { 3e-3 } else { 4e-4 };
            assert!(
                (g / w - 1.0).abs() < tol,
                "link {i}: {g} Hz vs listed {w} Hz"
            );
        }
    }
}

/// Runs the assumed-modes model for `t_end` s under [`pulses`], returning per step
/// (q1, q2, w1(L), w2(L)).
fn run_am(m: Model, dt: f64, t_end: f64) -> Vec<[f64; 4]> {
    let cm = compiled(m, dt);
    let mut s = cm.scratch();
    let mut st = cm.rest_state();
    let chain = cm.flexible().unwrap().clone();
    let steps = (t_end / dt).round() as usize;
    let mut tau = [0.0; 2];
    let mut out = Vec::with_capacity(steps + 1);
    let rec = |st: &State, out: &mut Vec<[f64; 4]>| {
        let x = st.x.as_slice();
        out.push([
            x[0],
            x[1],
            chain.tip_deflection(0, x).0,
            chain.tip_deflection(1, x).0,
        ]);
    };
    rec(&st, &mut out);
    for _ in 0..steps {
        pulses(st.t, &mut tau);
        assert!(matches!(cm.step(&mut s, &mut st, &tau), StepReport::Ok));
        rec(&st, &mut out);
    }
    out
}

/// The FE reference under the same torques, sampled every `dt` (sub-stepped for RK4
/// stability when its mesh needs it).
fn run_fe(m: &Model, elements: usize, dt: f64, t_end: f64) -> Vec<[f64; 4]> {
    let spec = flexible::ffr_spec(m, elements).unwrap();
    let mut arm = FfrArm::new(spec).unwrap();
    let sub = (dt / (0.8 * arm.max_stable_dt().unwrap())).ceil().max(1.0) as usize;
    let h = dt / sub as f64;
    let steps = (t_end / dt).round() as usize;
    let mut tau = [0.0; 2];
    let rec = |a: &FfrArm| {
        let q = a.link_angles();
        [q[0], q[1], a.tip_deflection(0), a.tip_deflection(1)]
    };
    let mut out = vec![rec(&arm)];
    for k in 0..steps {
        pulses(k as f64 * dt, &mut tau);
        for _ in 0..sub {
            assert!(matches!(arm.step(h, &tau), StepReport::Ok));
        }
        out.push(rec(&arm));
    }
    out
}

/// (max |Δq_i| / range q_i, max |Δw_i| / peak |w_i|) per link.
fn gaps(am: &[[f64; 4]], fe: &[[f64; 4]]) -> [f64; 4] {
    let mut out = [0.0; 4];
    for c in 0..4 {
        let (lo, hi) = fe
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), r| (l.min(r[c]), h.max(r[c])));
        let scale = if c < 2 {
            hi - lo
        } else {
            lo.abs().max(hi.abs())
        };
        let d = am
            .iter()
            .zip(fe)
            .fold(0.0f64, |m, (a, b)| m.max((a[c] - b[c]).abs()));
        out[c] = d / scale;
    }
    out
}

/// The curves of [`assumed_modes_match_the_fe_reference`] in one figure:
/// `target/flexible/tflfj_am_vs_fe.png` (tip deflections and link rotations, 1–3 modes per
/// link against the FE arm; decimated to every 10th step).
#[cfg(feature = "plots")]
fn plot_curves(am: &[Vec<[f64; 4]>], fe: &[[f64; 4]], dt: f64) {
    use flexarm::output::plot::{Figure, LineStyle, Panel, Series, write_png};
    let t: Vec<f64> = (0..fe.len()).step_by(10).map(|k| k as f64 * dt).collect();
    let col = |rows: &[[f64; 4]], c: usize, scale: f64| -> Vec<f64> {
        rows.iter().step_by(10).map(|r| r[c] * scale).collect()
    };
    let what = [
        ("shoulder link angle q1", "q [rad]", 1.0),
        ("elbow link angle q2", "q [rad]", 1.0),
        ("link 1 tip deflection", "w(L) [mm]", 1e3),
        ("link 2 tip deflection", "w(L) [mm]", 1e3),
    ];
    let data: Vec<(Vec<Vec<f64>>, Vec<f64>)> = (0..4)
        .map(|c| {
            (
                am.iter().map(|a| col(a, c, what[c].2)).collect(),
                col(fe, c, what[c].2),
            )
        })
        .collect();
    let panels = (0..4)
        .map(|c| {
            let mut series: Vec<Series> = data[c]
                .0
                .iter()
                .enumerate()
                .map(|(k, y)| Series {
                    label: format!("assumed modes, {} per link", k + 1),
                    x: &t,
                    y,
                    style: LineStyle::Solid,
                })
                .collect();
            series.push(Series {
                label: "FE (FFR, 10 elements per link)".into(),
                x: &t,
                y: &data[c].1,
                style: LineStyle::Dashed,
            });
            Panel {
                title: what[c].0.into(),
                x_label: "t [s]".into(),
                y_label: what[c].1.into(),
                series,
                equal_aspect: false,
            }
        })
        .collect();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/flexible");
    std::fs::create_dir_all(&dir).unwrap();
    let fig = Figure {
        title: "TFLFJ, sin² torque pulses: assumed modes vs FE".into(),
        panels,
        columns: 2,
        panel_size: (640, 420),
    };
    write_png(&dir.join("tflfj_am_vs_fe.png"), &fig).unwrap();
}

#[test]
fn assumed_modes_match_the_fe_reference() {
    let m = tflfj();
    let (dt, t_end) = (1e-4, 2.0);
    let fe = run_fe(&m, 10, dt, t_end);
    let mut prev = [f64::MAX; 4];
    let mut curves = Vec::new();
    for modes in [1, 2, 3] {
        let am = run_am(with_modes(&m, modes), dt, t_end);
        let g = gaps(&am, &fe);
        curves.push(am);
        eprintln!(
            "modes {modes}: gaps q1 {:.4} q2 {:.4} w1 {:.4} w2 {:.4}",
            g[0], g[1], g[2], g[3]
        );
        if modes >= 2 {
            assert!(g[0] < 0.02 && g[1] < 0.02, "link rotations: {g:?}");
            assert!(g[2] < 0.05 && g[3] < 0.05, "tip deflections: {g:?}");
        }
        if modes == 2 {
            // Measured 8e-4 / 4e-4 and 2.6e-3 / 4.7e-3: the README's numbers, with 2.5× slack.
            assert!(
                g[0] < 2e-3 && g[1] < 1e-3 && g[2] < 7e-3 && g[3] < 1.2e-2,
                "{g:?}"
            );
        }
        let worst = g.iter().cloned().fold(0.0, f64::max);
        let prev_worst = prev.iter().cloned().fold(0.0, f64::max);
        assert!(
            worst < prev_worst,
            "the gap falls with more modes: {worst} after {prev_worst}"
        );
        prev = g;
    }
    #[cfg(feature = "plots")]
    plot_curves(&curves, &fe, dt);
    // The `fe` shape family (clamped FE modes with the same end loads) is as close.
    let fe_shapes = m.with_flexible_edited(|_, f| {
        f.shapes = flexarm::model::flexible::ShapeFamily::Fe;
        f.fe_elements = 20;
    });
    let g = gaps(&run_am(fe_shapes, dt, t_end), &fe);
    eprintln!(
        "fe shapes, 2 modes: gaps q1 {:.4} q2 {:.4} w1 {:.4} w2 {:.4}",
        g[0], g[1], g[2], g[3]
    );
    assert!(
        g[0] < 2e-3 && g[1] < 1e-3 && g[2] < 7e-3 && g[3] < 1.2e-2,
        "{g:?}"
    );
}

/// Energy drift over 2 s of free motion at step `dt` (moving and deflected start).
fn energy_drift(dt: f64) -> f64 {
    let cm = compiled(tflfj(), dt);
    let mut s = cm.scratch();
    let mut st = cm.rest_state();
    // Link rates, rotor rates, modal amplitudes (m) and rates.
    let x0 = [0.3, -0.2, 0.25, -0.1, 0.004, 0.0005, -0.003, 0.0002];
    let v0 = [0.8, -1.2, 0.5, 0.9, 0.02, -0.05, 0.03, 0.04];
    st.x.as_mut_slice().copy_from_slice(&x0);
    st.v.as_mut_slice().copy_from_slice(&v0);
    let e0 = cm.energy(&mut s, st.x.as_slice(), st.v.as_slice());
    let mut worst: f64 = 0.0;
    for _ in 0..(2.0 / dt).round() as usize {
        assert!(matches!(
            cm.step(&mut s, &mut st, &[0.0, 0.0]),
            StepReport::Ok
        ));
        let e = cm.energy(&mut s, st.x.as_slice(), st.v.as_slice());
        worst = worst.max(((e - e0) / e0).abs());
    }
    worst
}

#[test]
fn energy_is_conserved_without_damping_and_torque() {
    // RK4 is not symplectic: its energy error falls as Δt⁴ or faster. The start excites the
    // arm's 92 and 105 Hz modes, so at Δt = 1e-4 s the drift is RK4's 2.7e-6 (measured); the
    // order of that error shows it is truncation, not an inconsistency of the model, and at
    // Δt = 2.5e-5 s it is below the bound.
    let d1 = energy_drift(1e-4);
    let d2 = energy_drift(5e-5);
    let d4 = energy_drift(2.5e-5);
    eprintln!(
        "relative energy drift over 2 s: {d1:e} (1e-4 s), {d2:e} (5e-5 s), {d4:e} (2.5e-5 s)"
    );
    assert!(d1 / d2 > 16.0 && d2 / d4 > 16.0, "{d1:e} {d2:e} {d4:e}");
    assert!(d4 < 1e-7, "{d4:e}");
}

#[test]
fn stiff_links_reproduce_the_rigid_link_model() {
    let m = tflfj();
    let stiff = m.with_flexible_edited(|_, f| *f = f.with_ei_scaled(1e6));
    // The arm's highest mode (105 Hz) goes to ≈ 105 kHz: RK4 needs Δt < 2√2/ω ≈ 4.3e-6 s.
    let dt = 2e-6;
    let t_end = 0.5;
    let flex = compiled(stiff, dt);
    let rigid = compiled(m.rigid_shadow(), dt);
    let (mut sf, mut sr) = (flex.scratch(), rigid.scratch());
    let (mut xf, mut xr) = (flex.rest_state(), rigid.rest_state());
    let mut tau = [0.0; 2];
    let mut worst: f64 = 0.0;
    let mut range: f64 = 0.0;
    for _ in 0..(t_end / dt) as usize {
        pulses(xr.t, &mut tau);
        assert!(matches!(flex.step(&mut sf, &mut xf, &tau), StepReport::Ok));
        assert!(matches!(rigid.step(&mut sr, &mut xr, &tau), StepReport::Ok));
        for k in 0..4 {
            worst = worst.max((xf.x[k] - xr.x[k]).abs());
        }
        range = range.max(xr.x[0].abs());
    }
    eprintln!("stiff limit: worst |Δ| {worst:e} rad over a {range} rad motion");
    assert!(range > 0.03, "the test must move the arm");
    assert!(worst < 1e-4, "{worst}");
}

/// b(x, ẋ) = Ṁ ẋ − ½ ∂(ẋᵀ M ẋ)/∂x (Lagrange's velocity terms), with ∂M/∂x by central
/// differences of the code's own M: checks the d'Alembert assembly of b against its M.
#[test]
fn bias_is_lagranges_velocity_term_of_the_mass_matrix() {
    let m = tflfj();
    let flex = compiled(m.clone(), 1e-4);
    let mut s = flex.scratch();
    let x = [0.3, -0.7, 0.2, -0.5, 0.004, 0.0005, -0.003, 0.0002];
    let v = [0.8, -1.2, 0.5, 0.9, 0.02, -0.05, 0.03, 0.04];
    let nx = 8;
    let mass_at = |s: &mut flexarm::dynamics::compiled::Scratch, xx: &[f64]| {
        flex.mass_and_bias(s, xx, &v);
        s.mass.clone()
    };
    let h = 1e-6;
    // dM/dt = Σ_k ∂M/∂x_k v_k ; ∂T/∂x_r = ½ vᵀ ∂M/∂x_r v
    let mut dm = vec![vec![0.0; nx * nx]; nx];
    for k in 0..nx {
        let mut xp = x;
        xp[k] += h;
        let mut xm = x;
        xm[k] -= h;
        let mp = mass_at(&mut s, &xp);
        let mm = mass_at(&mut s, &xm);
        for a in 0..nx * nx {
            dm[k][a] = (mp[a] - mm[a]) / (2.0 * h);
        }
    }
    let mut bnum = vec![0.0; nx];
    for r in 0..nx {
        let mut t = 0.0;
        for k in 0..nx {
            for c in 0..nx {
                t += dm[k][r * nx + c] * v[k] * v[c];
            }
        }
        let mut u = 0.0;
        for a in 0..nx {
            for c in 0..nx {
                u += 0.5 * v[a] * dm[r][a * nx + c] * v[c];
            }
        }
        bnum[r] = t - u;
    }
    flex.mass_and_bias(&mut s, &x, &v);
    let scale = bnum.iter().fold(0.0f64, |m, b| m.max(b.abs()));
    for (r, (code, num)) in s.bias.iter().zip(&bnum).enumerate() {
        // Central differences with h = 1e-6: truncation ~1e-12, round-off ~1e-10 relative.
        assert!((code - num).abs() < 1e-7 * scale, "{r}: {code} vs {num}");
    }
}

/// Max tip error (m) of a scenario run, or None when it diverged.
fn tip_error(sc: &flexarm::scenario::Scenario) -> Option<f64> {
    use flexarm::scenario::runner::{self, Recording, RunOptions};
    let res = runner::run(
        sc,
        RunOptions {
            progress: false,
            record: Recording::Off,
            no_histories: true,
        },
    )
    .unwrap();
    res.summary.tip.map(|t| t.max_err_m)
}

/// The controllers designed on the rigid-link model, unchanged, on the TFLFJ: on the rigid
/// shadow arm, on the arm with 100× and 10× stiffer links, and on the true arm. What the
/// flexibility costs each (printed; README "Flexible links").
#[test]
fn controllers_run_on_flexible_arms() {
    use flexarm::scenario::{LinkEdit, Scenario};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for name in ["tflfj_rigid", "tflfj_composite", "tflfj_swarm"] {
        let base = Scenario::load(root.join(format!("scenarios/{name}.toml"))).unwrap();
        let variant = |edit: LinkEdit| {
            let mut spec = base.spec.clone();
            for l in ["link1", "link2"] {
                spec.plant.robot.links.insert(l.to_string(), edit.clone());
            }
            base.with_spec(spec).unwrap()
        };
        let shadow = tip_error(&variant(LinkEdit {
            rigid: Some(true),
            ..Default::default()
        }));
        let stiff: Vec<Option<f64>> = [100.0, 10.0]
            .iter()
            .map(|&k| {
                tip_error(&variant(LinkEdit {
                    ei_scale: Some(k),
                    ..Default::default()
                }))
            })
            .collect();
        let flexible = tip_error(&base);
        let mm =
            |e: Option<f64>| e.map_or("unstable".to_string(), |v| format!("{:.3} mm", v * 1e3));
        eprintln!(
            "{name}: max tip error — rigid shadow {}, EI×100 {}, EI×10 {}, true TFLFJ {}",
            mm(shadow),
            mm(stiff[0]),
            mm(stiff[1]),
            mm(flexible)
        );
        // Every controller, tuned on the rigid model, tracks the rigid shadow; at the TFLFJ's
        // own stiffness each diverges or loses its tip accuracy by more than 10× (the stiffer
        // variants are printed: README "Flexible links").
        let Some(s) = shadow else {
            panic!("{name}: diverged on the rigid shadow");
        };
        assert!(s < 5e-3, "{name}: rigid shadow tip error {s}");
        assert!(
            flexible.is_none_or(|v| v > 10.0 * s),
            "{name}: {flexible:?} vs {s}"
        );
    }
}

/// Bad `<flexarm:flexible_link>` input: an error naming the file, the element (with the
/// link) and the attribute, never a panic.
#[test]
fn bad_flexible_links_are_rejected_with_pointed_errors() {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/tflfj.urdf"))
            .unwrap();
    let first = r#"<flexarm:flexible_link length="0.5" youngs_modulus="202.6e9" density="8000"
                           width="0.025" thickness="0.002" modes="2" shapes="clamped_mass"/>"#;
    assert!(text.contains(first));
    let cases = [
        (
            r#"<flexarm:flexible_link youngs_modulus="2e11" rho_a="0.4" width="0.025" thickness="0.002"/>"#,
            "'length'",
            "missing",
        ),
        (
            r#"<flexarm:flexible_link length="-0.5" ei="3" rho_a="0.4"/>"#,
            "'length'",
            "must be > 0",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" youngs_modulus="2e11" rho_a="0.4"/>"#,
            "'youngs_modulus'",
            "needs both 'width' and 'thickness'",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" ei="3" youngs_modulus="2e11" rho_a="0.4" width="0.025" thickness="0.002"/>"#,
            "'youngs_modulus'",
            "not both",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" ei="3"/>"#,
            "'rho_a'",
            "missing mass per length",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" ei="3" rho_a="0.4" modes="0"/>"#,
            "'modes'",
            "from 1 to 8",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" ei="3" rho_a="0.4" shapes="pinned"/>"#,
            "'shapes'",
            "unknown shape family 'pinned'",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" ei="abc" rho_a="0.4"/>"#,
            "'ei'",
            "not a finite number",
        ),
        (
            r#"<flexarm:flexible_link length="0.5" ei="3" rho_a="0.4" colour="red"/>"#,
            "'colour'",
            "unknown attribute",
        ),
        // The elbow sits at x = 0.5 m: a 0.4 m beam does not reach it.
        (
            r#"<flexarm:flexible_link length="0.4" ei="3" rho_a="0.4"/>"#,
            "elbow",
            "outside the beam",
        ),
    ];
    for (elem, attr, msg) in cases {
        let bad = text.replacen(first, elem, 1);
        let err = urdf::load_str(&bad, "tflfj_bad.urdf")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("tflfj_bad.urdf: line"), "{err}");
        assert!(err.contains("link1"), "names the link: {err}");
        assert!(err.contains(attr) && err.contains(msg), "{elem}: {err}");
    }
    // The element belongs to a <link>, not a <joint>.
    let bad = text.replacen(
        "<flexarm:compliance stiffness=\"20\" damping=\"0\"/>",
        "<flexarm:compliance stiffness=\"20\" damping=\"0\"/><flexarm:flexible_link length=\"0.5\"/>",
        1,
    );
    let err = urdf::load_str(&bad, "x.urdf").unwrap_err().to_string();
    assert!(err.contains("flexible_link"), "{err}");
}

#[test]
fn pulse_signals_are_rest_to_rest() {
    use flexarm::control::trajectory::{Pulse, PulseShape, Reference};
    for shape in [PulseShape::Sine, PulseShape::Square] {
        let p = Pulse::new(0.4, 0.2, 1.0, shape).unwrap();
        // Zero net impulse over the pulse (trapezoid rule, 1e-5 s).
        let h = 1e-5;
        let impulse: f64 = (0..120_000).map(|k| p.sample(k as f64 * h).pos * h).sum();
        assert!(impulse.abs() < 1e-6, "{shape:?}: {impulse}");
        assert_eq!(p.sample(0.1).pos, 0.0);
        assert_eq!(p.sample(1.3).pos, 0.0);
    }
    let p = Pulse::new(0.4, 0.0, 1.0, PulseShape::Sine).unwrap();
    // Derivatives agree with finite differences away from the C¹ joint at s = ½, where value
    // and slope are continuous (0).
    for t in [0.1, 0.37, 0.62, 0.8] {
        let d = 1e-6;
        let fd = (p.sample(t + d).pos - p.sample(t - d).pos) / (2.0 * d);
        assert!(
            (fd - p.sample(t).vel).abs() < 1e-6,
            "{t}: {fd} vs {}",
            p.sample(t).vel
        );
    }
    assert!((p.sample(0.25).pos - 0.4).abs() < 1e-12 && (p.sample(0.75).pos + 0.4).abs() < 1e-12);
    for t in [0.5 - 1e-9, 0.5 + 1e-9] {
        assert!(
            p.sample(t).pos.abs() < 1e-15 && p.sample(t).vel.abs() < 1e-6,
            "{t}"
        );
    }
}

/// The whole linearized arm: assumed modes vs the FE arm (thesis app.II: two clamped-with-end-load
/// modes per link are within 1 % for the lowest modes and miss the 6th by ≈ 16 %; three per
/// link are within 0.3 % up to ≈ 50 Hz).
#[test]
fn linearized_arm_frequencies_match_the_fe_arm() {
    let m = tflfj();
    for (modes, upto_hz, tol) in [(2, 22.0, 0.01), (3, 55.0, 0.003)] {
        let r = flexible::modes_report(&with_modes(&m, modes), RotorCoupling::Thesis, 3).unwrap();
        let fe = r.arm_fe_hz.clone().unwrap();
        eprintln!(
            "{modes} modes/link: AM {:?}\n                FE {:?}",
            r.arm_hz, fe
        );
        assert!(
            r.arm_hz[0] < 1e-3 && r.arm_hz[1] < 1e-3,
            "two free joint rotations"
        );
        for (a, f) in r.arm_hz.iter().zip(&fe).skip(2) {
            if *f < upto_hz {
                assert!((a / f - 1.0).abs() < tol, "{modes} modes: {a} vs FE {f}");
            }
        }
        if modes == 2 {
            let gap = r.arm_hz[5] / fe[5] - 1.0;
            assert!(gap > 0.1, "the 6th mode is missed: {gap}");
        }
    }
}

#[cfg(feature = "cli")]
#[test]
fn flexarm_modes_writes_frequencies_and_shapes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = root.join("target/flexible/modes");
    let _ = std::fs::remove_dir_all(&out);
    let modes = |urdf: &str, out: &Path| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
            .arg("modes")
            .arg(root.join(urdf))
            .arg("--out")
            .arg(out)
            .args(["--count", "3"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    };
    modes("urdf/tflfj.urdf", &out);
    assert!(
        std::fs::metadata(out.join("mode_shapes.png"))
            .unwrap()
            .len()
            > 1000
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("modes.json")).unwrap()).unwrap();
    assert_eq!(json["arm_hz"].as_array().unwrap().len(), 8);
    let l1 = &json["links"][0];
    // The clamped-with-end-load values are the listing's boundary conditions (tested above);
    // the free-hub first mode is the rigid rotation.
    assert!((l1["clamped_end_load_hz"][0].as_f64().unwrap() - 1.2222).abs() < 1e-3);
    assert!(l1["free_hub_hz"][0].as_f64().unwrap() < 1e-3);
    // A robot with rigid links has no link modes: it gets its joints' locked-rotor
    // frequencies on stdout and nothing is written.
    let rigid_out = root.join("target/flexible/modes_rigid");
    let _ = std::fs::remove_dir_all(&rigid_out);
    modes("urdf/trlfj.urdf", &rigid_out);
    assert!(!rigid_out.join("modes.json").exists());
}

/// The flexible-link builders fail with typed errors naming the element: the FE reference of
/// a robot with a rigid link names that link; a 3-D arm is not a planar chain.
#[test]
fn flexible_builders_name_the_element_in_typed_errors() {
    use flexarm::dynamics::DynamicsError;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rigid = urdf::load_file(&root.join("urdf/trlfj.urdf")).unwrap();
    match flexible::ffr_spec(&rigid, 10) {
        Err(DynamicsError::Unsupported {
            element,
            name,
            reason,
        }) => {
            assert_eq!(element, "link");
            assert_eq!(name, rigid.bodies[0].link);
            assert!(reason.contains("is rigid"), "{reason}");
        }
        other => panic!("expected Unsupported, got {other:?}"),
    }
    let puma = urdf::load_file(&root.join("urdf/puma560_flex.urdf")).unwrap();
    let e = flexible::ffr_spec(&puma, 10).unwrap_err();
    assert!(
        matches!(
            e,
            DynamicsError::NotPlanarChain(_) | DynamicsError::Unsupported { .. }
        ),
        "{e:?}"
    );
    // Through `?` into the crate's one error type, the message unchanged.
    let f = || -> Result<(), flexarm::Error> {
        flexible::ffr_spec(&rigid, 10)?;
        Ok(())
    };
    assert_eq!(
        f().unwrap_err().to_string(),
        flexible::ffr_spec(&rigid, 10).unwrap_err().to_string()
    );
}
