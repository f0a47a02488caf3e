//! Checks of a validated scenario that `flexarm check` and `flexarm run` report before any
//! step is taken: the largest stable step of the integrator, and whether the controller is
//! likely to exceed the URDF limits.
//!
//! **Largest stable Δt.** The joint friction is integrated implicitly in every step
//! ([`crate::friction::law`]: the end-of-step velocity and LuGre bristle state are solved
//! together), so the friction stiffness σ0 and damping σ1 bound no step size there. The
//! explicit part of the step is bounded by the fastest spring mode: for each compliant joint
//! the locked-rotor mode x'' + c x' + ω² x = 0 with ω² = k (1/J + 1/D), c = d (1/J + 1/D)
//! (D the outboard link inertia at q = 0, see [`crate::model::Model::natural_frequency_hz`]).
//! Its eigenvalues λ = ω(−ζ ± i√(1 − ζ²)), ζ = c/(2ω), must stay inside the integrator's
//! stability region:
//! * RK4: |1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1 with z = λ Δt (found by bisection along the ray;
//!   ωΔt ≤ 2√2 ≈ 2.83 for ζ = 0);
//! * semi-implicit Euler: ωΔt < 2(√(1 + ζ²) − ζ) (Jury criterion of its 2 × 2 step matrix;
//!   2 for ζ = 0).
//!
//! The estimate ignores the coupling between joints and the controller's feedback (a stiff
//! fast feedback raises the frequencies), so it is a necessary bound, not a sufficient one.

use super::{ControllerSpec, Scenario, SignalSpec};
use crate::control::trajectory::Sample;
use crate::dynamics::Integrator;
use crate::model::input::num;
use nalgebra::Complex;

/// The largest stable step and the mode that sets it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLimit {
    /// Largest stable Δt, s.
    pub dt_max: f64,
    /// Joint whose spring mode sets it.
    pub joint: String,
    /// Its locked-rotor natural frequency, Hz.
    pub freq_hz: f64,
    /// Its damping ratio.
    pub zeta: f64,
}

/// Largest ωΔt for which the integrator is stable on the mode of damping ratio `zeta`.
pub fn stable_omega_h(integrator: Integrator, zeta: f64) -> f64 {
    match integrator {
        Integrator::SemiImplicitEuler => 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta),
        Integrator::Rk4 => {
            let z = zeta.min(1.0);
            let dir = Complex::new(-z, (1.0 - z * z).sqrt());
            let amp = |s: f64| {
                let x = dir * s;
                (Complex::new(1.0, 0.0) + x + x * x / 2.0 + x * x * x / 6.0 + x * x * x * x / 24.0)
                    .norm()
            };
            // |amp| ≤ 1 from s = 0 to the first crossing; the region's extent is < 3.
            let (mut lo, mut hi) = (1e-9, 3.0);
            while amp(hi) <= 1.0 + 1e-12 {
                hi *= 2.0;
                if hi > 100.0 {
                    return hi;
                }
            }
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if amp(mid) <= 1.0 + 1e-12 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        }
    }
}

/// The largest stable Δt of the plant's integrator (native backend with compliant joints;
/// `None` otherwise: rapier uses its own integrator, a rigid arm has no spring mode).
pub fn stability_limit(sc: &Scenario) -> Option<StepLimit> {
    if sc.spec.simulation.backend != super::Backend::Native {
        return None;
    }
    let m = &sc.plant_model;
    let mut best: Option<StepLimit> = None;
    for (i, j) in m.joints.iter().enumerate() {
        let Some(c) = j.compliance else { continue };
        let d = m.outboard_inertia_about_axis(i, &vec![0.0; m.n_links()]);
        let jr = j.rotor_inertia();
        let inv = if jr > 0.0 { 1.0 / jr } else { 0.0 } + 1.0 / d;
        let w = (c.stiffness * inv).sqrt();
        if !(w.is_finite() && w > 0.0) {
            continue;
        }
        let zeta = c.damping * inv / (2.0 * w);
        let dt_max = stable_omega_h(integrator_of(sc), zeta) / w;
        if best.as_ref().is_none_or(|b| dt_max < b.dt_max) {
            best = Some(StepLimit {
                dt_max,
                joint: j.name.clone(),
                freq_hz: w / (2.0 * std::f64::consts::PI),
                zeta,
            });
        }
    }
    best
}

/// The integrator the scenario's backend steps with: the file's (else RK4) on the native
/// backend; rapier's semi-implicit Euler on the rapier backend.
pub fn integrator_of(sc: &Scenario) -> Integrator {
    match sc.spec.simulation.backend {
        crate::scenario::Backend::Rapier => Integrator::SemiImplicitEuler,
        crate::scenario::Backend::Native => sc.spec.simulation.integrator(),
    }
}

/// The message for a step beyond the limit, or None when Δt is within it.
pub fn step_problem(sc: &Scenario) -> Option<String> {
    let l = stability_limit(sc)?;
    let dt = sc.spec.simulation.dt;
    (dt > l.dt_max).then(|| {
        format!(
            "simulation.dt = {} s exceeds the largest stable step ≈ {} s of {} for the spring \
             mode of joint '{}' ({} Hz, ζ = {}): the run will diverge; use dt ≤ {} s",
            num(dt),
            sig3(l.dt_max),
            integrator_of(sc).name(),
            l.joint,
            sig3(l.freq_hz),
            sig3(l.zeta),
            sig3(l.dt_max / 2.0)
        )
    })
}

/// Three significant digits.
fn sig3(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let e = v.abs().log10().floor() as i32;
    if (-3..5).contains(&e) {
        let d = (2 - e).max(0) as usize;
        format!("{v:.d$}")
    } else {
        format!("{v:.2e}")
    }
}

/// Warnings that the scenario's controller is likely to exceed the URDF limits: the desired
/// motion outside the position limits or faster than the velocity limit, and a torque beyond
/// the effort limit (an open-loop signal, or the rigid feed-forward torque τ_c0 = ID(q_d) of
/// a model-based controller, sampled at 2000 instants of the run).
pub fn limit_warnings(sc: &Scenario) -> Vec<String> {
    let m = &sc.model;
    let n = m.n_links();
    let dur = sc.spec.simulation.duration;
    let samples = 2000;
    let mut out = Vec::new();
    let times: Vec<f64> = (0..=samples)
        .map(|k| dur * k as f64 / samples as f64)
        .collect();
    // Desired positions and velocities.
    for (j, d) in sc.desired.iter().enumerate() {
        let (Some(d), Some(l)) = (d, m.joints[j].limits) else {
            continue;
        };
        let name = &m.joints[j].name;
        let mut q_bad: Option<(f64, f64)> = None;
        let mut v_peak = (0.0f64, 0.0f64);
        for &t in &times {
            let s = d.sample(t);
            if q_bad.is_none() && (s.pos < l.lower || s.pos > l.upper) {
                q_bad = Some((t, s.pos));
            }
            if s.vel.abs() > v_peak.1.abs() {
                v_peak = (t, s.vel);
            }
        }
        if let Some((t, q)) = q_bad {
            out.push(format!(
                "joint '{name}': the desired motion reaches q = {} rad at t = {} s, outside \
                 the URDF position limits [{}, {}] rad",
                sig3(q),
                sig3(t),
                num(l.lower),
                num(l.upper)
            ));
        }
        if v_peak.1.abs() > l.velocity {
            out.push(format!(
                "joint '{name}': the desired velocity reaches {} rad/s at t = {} s, beyond the \
                 URDF velocity limit {} rad/s",
                sig3(v_peak.1),
                sig3(v_peak.0),
                num(l.velocity)
            ));
        }
    }
    let effort: Vec<f64> = m
        .joints
        .iter()
        .map(|j| j.limits.map_or(f64::INFINITY, |l| l.effort))
        .collect();
    if effort.iter().all(|e| e.is_infinite()) {
        return out;
    }
    let mut peak = vec![(0.0f64, 0.0f64); n];
    let what = match &sc.spec.controller {
        ControllerSpec::OpenLoop { torque } => {
            for (j, jt) in m.joints.iter().enumerate() {
                if !torque.contains_key(&jt.name) {
                    continue;
                }
                for &t in &times {
                    let v = match &torque[&jt.name] {
                        SignalSpec::Value(v) => *v,
                        SignalSpec::Signal(_) => sc.signals[j].sample(t).pos,
                    };
                    if v.abs() > peak[j].1.abs() {
                        peak[j] = (t, v);
                    }
                }
            }
            "the open-loop torque"
        }
        _ => {
            let Ok(slow) = crate::control::model_based::SlowModel::new(
                m,
                crate::dynamics::RotorCoupling::Full,
            ) else {
                return out;
            };
            let mut des = vec![Sample::default(); n];
            for &t in &times {
                for (j, d) in sc.desired.iter().enumerate() {
                    des[j] = d.as_ref().map_or(Sample::default(), |d| d.sample(t));
                }
                let p = slow.evaluate(&des);
                for (pk, &v) in peak.iter_mut().zip(&p.tau_rigid) {
                    if v.abs() > pk.1.abs() {
                        *pk = (t, v);
                    }
                }
            }
            "the feed-forward torque τ_c0 = ID(q_d) alone"
        }
    };
    for j in 0..n {
        if peak[j].1.abs() > effort[j] {
            out.push(format!(
                "joint '{}': {what} reaches {} N·m at t = {} s, beyond the URDF effort limit {} \
                 N·m{}",
                m.joints[j].name,
                sig3(peak[j].1),
                sig3(peak[j].0),
                num(effort[j]),
                if sc.spec.plant.urdf_effort_limits {
                    " (the motor torque will be saturated there)"
                } else {
                    " (not enforced: plant.urdf_effort_limits = false)"
                }
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ζ = 0: the classical bounds 2√2 (RK4, imaginary axis) and 2 (symplectic Euler).
    #[test]
    fn undamped_bounds_are_the_classical_ones() {
        let rk4 = stable_omega_h(Integrator::Rk4, 0.0);
        assert!((rk4 - 8f64.sqrt()).abs() < 1e-6, "{rk4}");
        assert_eq!(stable_omega_h(Integrator::SemiImplicitEuler, 0.0), 2.0);
        // Critically damped: λ = −ω on the real axis, where RK4's region ends at 2.7853.
        let r = stable_omega_h(Integrator::Rk4, 1.0);
        assert!((r - 2.7853).abs() < 1e-3, "{r}");
    }

    /// The symplectic Euler bound from the Jury test agrees with the spectral radius of the
    /// step matrix just inside and outside it.
    #[test]
    fn semi_implicit_bound_matches_the_step_matrix() {
        for zeta in [0.0, 0.1, 0.5] {
            let b = stable_omega_h(Integrator::SemiImplicitEuler, zeta);
            let radius = |wh: f64| {
                let (w, h) = (1.0, wh);
                let c = 2.0 * zeta * w;
                // [v, x]' = [[1 − hc, −hω²], [h(1 − hc), 1 − h²ω²]] [v, x]
                let (a, bb, cc, d) = (
                    1.0 - h * c,
                    -h * w * w,
                    h * (1.0 - h * c),
                    1.0 - h * h * w * w,
                );
                let tr = a + d;
                let det = a * d - bb * cc;
                let disc = Complex::new(tr * tr - 4.0 * det, 0.0).sqrt();
                let l1 = (Complex::new(tr, 0.0) + disc) / 2.0;
                let l2 = (Complex::new(tr, 0.0) - disc) / 2.0;
                l1.norm().max(l2.norm())
            };
            assert!(radius(0.999 * b) <= 1.0 + 1e-9, "ζ {zeta}");
            assert!(radius(1.001 * b) > 1.0, "ζ {zeta}");
        }
    }
}
