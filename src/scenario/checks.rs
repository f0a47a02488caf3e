//! Checks of a validated scenario that `flexarm check` and `flexarm run` report before any
//! step is taken: the largest stable step of the integrator, and whether the controller is
//! likely to exceed the URDF limits.
//!
//! **Largest stable Δt.** The explicit part of a step is the smooth dynamics
//! ẍ = a(x, ẋ, τ) = M(x)⁻¹ (Q − b) of every coordinate — link angles, rotors and the modal
//! amplitudes of flexible links ([`crate::dynamics::flexible`]) — with the joint springs and
//! dampers, URDF joint damping and the beams' modal stiffness and damping in Q. It is
//! linearized about the scenario's initial state (τ = 0): A = [[0, I], [∂a/∂x, ∂a/∂ẋ]] by
//! central differences of the simulator's own `accel` (so the mass matrix, the coupling
//! between joints, gravity's gradient and the rotor-coupling variant are those of the run).
//! Then, exactly for that linearization:
//! * RK4: every eigenvalue λ of A must satisfy |R(λΔt)| ≤ 1, R(z) = 1 + z + z²/2 + z³/6 +
//!   z⁴/24; the first crossing along each eigenvalue's ray is found by bisection (|λ|Δt ≤ 2√2
//!   ≈ 2.828 on the imaginary axis, ζ = 0; 2.785 on the negative real axis, ζ = 1), and the
//!   smallest Δt over the eigenvalues is the bound;
//! * semi-implicit Euler (v ← v + Δt a, x ← x + Δt v): the spectral radius of its step matrix
//!   [[I + Δt A_v, Δt A_x], [Δt (I + Δt A_v), I + Δt² A_x]] must be ≤ 1; the first Δt where it
//!   exceeds 1 is found by a scan and bisection (for one mode x'' + 2ζω x' + ω² x = 0 this is
//!   ωΔt < 2(√(1 + ζ²) − ζ), the Jury test of its 2 × 2 step matrix; 2 at ζ = 0).
//!
//! Eigenvalues with Re λ > 0 (an arm that falls under gravity from its initial pose) are
//! physical instabilities, not numerical ones, and are left out; rigid-body modes (λ ≈ 0)
//! bound nothing.
//!
//! **Friction.** The joint friction is not in `a`: it is applied after the smooth step as one
//! implicit impulse ([`crate::friction::law`]: the end-of-step velocity and the LuGre bristle
//! state are solved together, the bristles by their exact exponential for frozen velocity),
//! on the native backend with either integrator, on rapier ([`crate::rapier`], the same law as
//! a linearized implicit row) and in the GPU kernel. So the bristle mode — stiffness σ0 on the
//! friction coordinate's inertia, ω_b = √(σ0 (M⁻¹)_jj), damped by σ1 + c_m — bounds no step:
//! [`bristle_modes`] reports what an explicit scheme would need, and `tests/friction.rs` holds
//! a σ0 = 1e6 N·m/rad joint at Δt = 1e-3 s, 3.4 × beyond that explicit bound.
//!
//! The estimate ignores the controller's feedback (a stiff fast feedback raises the
//! frequencies) and the change of M(x) along the motion, so it is a necessary bound, not a
//! sufficient one.

use super::{ControllerSpec, Scenario, SignalSpec};
use crate::control::trajectory::Sample;
use crate::dynamics::Integrator;
use crate::dynamics::compiled::BlockKind;
use crate::model::input::num;
use nalgebra::{Complex, DMatrix};

/// The largest stable step and the mode that sets it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLimit {
    /// Largest stable Δt, s.
    pub dt_max: f64,
    /// The joint of the coordinate that holds the largest share of the mode's kinetic energy
    /// (for a bending mode: the joint that drives the link).
    pub joint: String,
    /// That coordinate in words: "rotor of joint 'shoulder'", "link of joint 'elbow'",
    /// "bending mode 2 of link 'link2'".
    pub coordinate: String,
    /// Its share of the mode's kinetic energy, 0…1.
    pub energy_share: f64,
    /// The mode's natural frequency |λ|/2π, Hz.
    pub freq_hz: f64,
    /// Its damping ratio −Re λ / |λ|.
    pub zeta: f64,
    /// Modes of the linearized plant (pairs of complex eigenvalues count once).
    pub modes: usize,
}

/// The bristle mode of a LuGre joint (module docs): what an explicit friction step would need.
#[derive(Debug, Clone, PartialEq)]
pub struct BristleMode {
    /// Joint.
    pub joint: String,
    /// ω_b / 2π = √(σ0 (M⁻¹)_jj) / 2π, Hz.
    pub freq_hz: f64,
    /// ζ_b = (σ1 + c_m) (M⁻¹)_jj / (2 ω_b).
    pub zeta: f64,
    /// The largest Δt of the scenario's integrator for this mode if it were explicit, s.
    pub explicit_dt_max: f64,
}

/// Largest ωΔt for which the integrator is stable on the mode of damping ratio `zeta`.
pub fn stable_omega_h(integrator: Integrator, zeta: f64) -> f64 {
    match integrator {
        Integrator::SemiImplicitEuler => 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta),
        Integrator::Rk4 => {
            let z = zeta.min(1.0);
            rk4_extent(Complex::new(-z, (1.0 - z * z).sqrt()))
        }
    }
}

/// Largest Δt of RK4 for the eigenvalue direction `dir` (|dir| = 1, Re ≤ 0), in units of
/// 1/|λ|: the first crossing of |R(s·dir)| = 1 along the ray.
fn rk4_extent(dir: Complex<f64>) -> f64 {
    let amp = |s: f64| {
        let x = dir * s;
        (Complex::new(1.0, 0.0) + x + x * x / 2.0 + x * x * x / 6.0 + x * x * x * x / 24.0).norm()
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

/// Largest Δt for one mode x'' + 2ζω x' + ω² x = 0 (ω in rad/s): RK4 on its eigenvalues
/// (for ζ > 1 the faster real one, ω(ζ + √(ζ² − 1))), semi-implicit Euler by the Jury bound.
pub fn mode_dt_max(integrator: Integrator, omega: f64, zeta: f64) -> f64 {
    match integrator {
        Integrator::Rk4 if zeta > 1.0 => {
            rk4_extent(Complex::new(-1.0, 0.0)) / (omega * (zeta + (zeta * zeta - 1.0).sqrt()))
        }
        _ => stable_omega_h(integrator, zeta) / omega,
    }
}

/// The linearization A = [[0, I], [∂a/∂x, ∂a/∂ẋ]] (2 n_x × 2 n_x, state [x; ẋ]) of the
/// plant's smooth dynamics about the scenario's initial state with τ = 0, by central
/// differences of [`crate::dynamics::compiled::CompiledModel::accel`]; with M(x₀). None when
/// M is not positive definite there.
pub fn linearized_plant(sc: &Scenario) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let sim = super::build::build_simulator(sc);
    let st = super::build::initial_state(sc, &sim);
    let cm = sim.compiled();
    let nx = cm.layout().n_x;
    let mut s = cm.scratch();
    let tau = vec![0.0; cm.layout().n_links];
    let (x0, v0) = (st.x.as_slice().to_vec(), st.v.as_slice().to_vec());
    let mut a = DMatrix::zeros(2 * nx, 2 * nx);
    for i in 0..nx {
        a[(i, nx + i)] = 1.0;
    }
    let (mut x, mut v) = (x0.clone(), v0.clone());
    // Central differences: a is smooth; its linear parts (springs, beams, dampers) are exact
    // for any step, the rest (gravity, M(x)) are O(ε²) off.
    for k in 0..2 * nx {
        let (buf, idx) = if k < nx {
            (&mut x, k)
        } else {
            (&mut v, k - nx)
        };
        let base = buf[idx];
        let eps = 1e-6 * base.abs().max(1.0);
        buf[idx] = base + eps;
        if !cm.accel(&mut s, &x, &v, &tau) {
            return None;
        }
        let plus = s.a.clone();
        let (buf, _) = if k < nx {
            (&mut x, k)
        } else {
            (&mut v, k - nx)
        };
        buf[idx] = base - eps;
        if !cm.accel(&mut s, &x, &v, &tau) {
            return None;
        }
        for r in 0..nx {
            a[(nx + r, k)] = (plus[r] - s.a[r]) / (2.0 * eps);
        }
        let (buf, _) = if k < nx {
            (&mut x, k)
        } else {
            (&mut v, k - nx)
        };
        buf[idx] = base;
    }
    cm.mass_and_bias(&mut s, &x0, &v0);
    let m = DMatrix::from_row_slice(nx, nx, &s.mass[..nx * nx]);
    Some((a, m))
}

/// Eigenvalues of `m` by nalgebra's real Schur form with an iteration cap (its
/// `complex_eigenvalues` iterates without one, so a non-finite or pathological matrix from a
/// fuzzed input could hang it); None when `m` is not finite or the iteration fails.
fn eigenvalues(m: DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let schur = nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 10_000)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// Spectral radius of the semi-implicit Euler step matrix of the linear system `a` at `h`.
fn semi_implicit_radius(a: &DMatrix<f64>, nx: usize, h: f64) -> f64 {
    let ax = a.view((nx, 0), (nx, nx));
    let av = a.view((nx, nx), (nx, nx));
    let id = DMatrix::<f64>::identity(nx, nx);
    let vv = &id + av * h;
    let mut sm = DMatrix::zeros(2 * nx, 2 * nx);
    // State order [x; v]: v1 = (I + h A_v) v0 + h A_x x0; x1 = x0 + h v1.
    sm.view_mut((nx, nx), (nx, nx)).copy_from(&vv);
    sm.view_mut((nx, 0), (nx, nx)).copy_from(&(ax * h));
    sm.view_mut((0, nx), (nx, nx)).copy_from(&(&vv * h));
    sm.view_mut((0, 0), (nx, nx))
        .copy_from(&(&id + ax * (h * h)));
    // Rigid-body modes (λ = 0, a Jordan block) map to μ = 1, which rounding splits into
    // 1 ± O(√ε): polynomial drift, not growth, so they are left out.
    let Some(eig) = eigenvalues(sm) else {
        return f64::INFINITY; // no convergence: treated as unstable
    };
    eig.iter()
        .filter(|m| (*m - Complex::new(1.0, 0.0)).norm() > 1e-6)
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

/// The largest stable Δt of the plant's integrator on the native backend (module docs);
/// `None` on rapier (its own integrator and joint springs) or when the plant has no mode
/// that bounds the step (a rigid arm without springs).
pub fn stability_limit(sc: &Scenario) -> Option<StepLimit> {
    if sc.spec.simulation.backend != super::Backend::Native {
        return None;
    }
    let (a, mass) = linearized_plant(sc)?;
    let nx = mass.nrows();
    let eig = eigenvalues(a.clone())?;
    let wmax = eig.iter().map(|l| l.norm()).fold(0.0, f64::max);
    if !(wmax.is_finite() && wmax > 0.0) {
        return None;
    }
    let integ = integrator_of(sc);
    // Oscillatory and decaying modes; the upper half-plane of each conjugate pair.
    let modes: Vec<Complex<f64>> = eig
        .iter()
        .copied()
        .filter(|l| l.norm() > 1e-7 * wmax && l.im >= 0.0 && l.re <= 1e-6 * l.norm())
        .collect();
    let rk4_dt = |l: &Complex<f64>| {
        let r = l.norm();
        rk4_extent(Complex::new((l.re / r).min(0.0), l.im / r)) / r
    };
    let (dt_max, lam) = match integ {
        Integrator::Rk4 => modes
            .iter()
            .map(|l| (rk4_dt(l), *l))
            .min_by(|p, q| p.0.total_cmp(&q.0))?,
        Integrator::SemiImplicitEuler => {
            let fastest = *modes.iter().max_by(|p, q| p.norm().total_cmp(&q.norm()))?;
            let stable = |h: f64| semi_implicit_radius(&a, nx, h) <= 1.0 + 1e-9;
            let mut lo = 0.1 / wmax;
            while !stable(lo) {
                lo *= 0.5;
                if lo < 1e-12 / wmax {
                    return None;
                }
            }
            let mut hi = lo * 1.05;
            while stable(hi) {
                lo = hi;
                hi *= 1.05;
                if hi > 1e3 / wmax {
                    return None;
                }
            }
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if stable(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (lo, fastest)
        }
    };
    let (coordinate, joint, energy_share) = describe_mode(sc, &a, &mass, lam);
    Some(StepLimit {
        dt_max,
        joint,
        coordinate,
        energy_share,
        freq_hz: lam.norm() / (2.0 * std::f64::consts::PI),
        zeta: (-lam.re / lam.norm()).max(0.0),
        modes: modes.len(),
    })
}

/// The coordinate with the largest share of the kinetic energy ½ Re(ẏᴴ M ẏ) of the mode of
/// eigenvalue `lam` (its eigenvector by two steps of inverse iteration on A − λI).
fn describe_mode(
    sc: &Scenario,
    a: &DMatrix<f64>,
    mass: &DMatrix<f64>,
    lam: Complex<f64>,
) -> (String, String, f64) {
    let n2 = a.nrows();
    let nx = n2 / 2;
    let mu = lam + Complex::new(1e-9, 1e-9) * lam.norm();
    let shifted = DMatrix::from_fn(n2, n2, |r, c| {
        Complex::new(a[(r, c)], 0.0) - if r == c { mu } else { Complex::new(0.0, 0.0) }
    });
    let lu = shifted.lu();
    let mut y = nalgebra::DVector::from_element(n2, Complex::new(1.0, 0.0));
    for _ in 0..3 {
        let Some(z) = lu.solve(&y) else { break };
        let norm = z.norm();
        if !(norm.is_finite() && norm > 0.0) {
            break;
        }
        y = z / Complex::new(norm, 0.0);
    }
    // Velocity part ẏ = y[nx..]; the share of coordinate i is Re(conj(ẏ_i) (M ẏ)_i) / ẏᴴ M ẏ.
    let vel = y.rows(nx, nx).into_owned();
    let mc = mass.map(|m| Complex::new(m, 0.0));
    let mv = &mc * &vel;
    let shares: Vec<f64> = (0..nx).map(|i| (vel[i].conj() * mv[i]).re).collect();
    let total: f64 = shares.iter().sum();
    let (best, share) = shares
        .iter()
        .enumerate()
        .max_by(|p, q| p.1.total_cmp(q.1))
        .map_or((0, 0.0), |(i, s)| (i, *s));
    let share = if total > 0.0 { share / total } else { 0.0 };
    let m = &sc.plant_model;
    let lay = crate::dynamics::compiled::Layout::of(m);
    let kind = lay
        .blocks
        .iter()
        .find(|b| (b.start..b.start + b.len).contains(&best))
        .map(|b| b.kind);
    let (coord, joint) = match kind {
        Some(BlockKind::MotorAngles) => {
            let j = lay.joints.iter().position(|ja| ja.theta == Some(best));
            let name = j.map_or(String::new(), |j| m.joints[j].name.clone());
            (format!("rotor of joint '{name}'"), name)
        }
        Some(BlockKind::ModalAmplitudes) => {
            let (j, k) = lay
                .modal
                .iter()
                .enumerate()
                .find(|(_, (s, c))| (*s..s + c).contains(&best))
                .map_or((0, 0), |(j, (s, _))| (j, best - s));
            (
                format!("bending mode {} of link '{}'", k + 1, m.bodies[j].link),
                m.joints[j].name.clone(),
            )
        }
        _ => {
            let name = m.joints.get(best).map_or(String::new(), |j| j.name.clone());
            (format!("link of joint '{name}'"), name)
        }
    };
    (coord, joint, share)
}

/// The bristle modes of the plant's LuGre joints at the initial state (module docs): bounds
/// an explicit friction step would impose; flexarm's implicit friction stage has none.
pub fn bristle_modes(sc: &Scenario) -> Vec<BristleMode> {
    if sc.spec.simulation.backend != super::Backend::Native {
        return vec![];
    }
    let sim = super::build::build_simulator(sc);
    let st = super::build::initial_state(sc, &sim);
    let cm = sim.compiled();
    let nx = cm.layout().n_x;
    let mut s = cm.scratch();
    cm.mass_and_bias(&mut s, st.x.as_slice(), st.v.as_slice());
    let Some(minv) = DMatrix::from_row_slice(nx, nx, &s.mass[..nx * nx]).try_inverse() else {
        return vec![];
    };
    let integ = integrator_of(sc);
    cm.friction()
        .iter()
        .filter(|f| f.law.spec().kind == crate::friction::FrictionKind::Lugre)
        .map(|f| {
            let spec = f.law.spec();
            let w_inv = minv[(f.dof, f.dof)];
            let omega = (spec.sigma0 * w_inv).sqrt();
            let damping = spec.sigma1 + spec.positive.viscous.max(spec.negative.viscous);
            let zeta = damping * w_inv / (2.0 * omega);
            BristleMode {
                joint: sc.plant_model.joints[f.joint].name.clone(),
                freq_hz: omega / (2.0 * std::f64::consts::PI),
                zeta,
                explicit_dt_max: mode_dt_max(integ, omega, zeta),
            }
        })
        .collect()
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
            "simulation.dt = {} s exceeds the largest stable step ≈ {} s of {} for the mode at \
             {} Hz (ζ = {}; mostly the {}): the run will diverge; use dt ≤ {} s",
            num(dt),
            sig3(l.dt_max),
            integrator_of(sc).name(),
            sig3(l.freq_hz),
            sig3(l.zeta),
            l.coordinate,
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
                for (pk, v) in peak.iter_mut().zip(slow.rigid_torque(&des)) {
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
