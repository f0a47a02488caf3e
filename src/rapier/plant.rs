//! Driving a flexarm arm inside rapier: [`ArmDriver`] (for embedding in an existing rapier
//! app: call `pre_step` before and `post_step` after each pipeline step) and [`RapierPlant`]
//! (a world of its own behind the [`Plant`] trait).

use super::{
    LugreJoint, RapierArm, RapierError, Real, SPRING_SPLIT, engine, engine::prelude::*, r, to_f64,
};
use crate::control::{Measurement, Plant, Unstable};
use crate::friction::law::{LugreSlopeBound, StepCoupling};
use crate::friction::{FrictionKind, FrictionLaw, FrictionState};
use crate::model::Model;
use ::nalgebra::{Isometry3, Vector3};

/// Velocity defect (relative to 1 + |θ̇|, rad/s) between rapier's end velocity and the exact
/// implicit LuGre step of a rigid joint above which [`ArmDriver::post_step`] moves the
/// multibody onto the exact solution; below it the defect is left (a position error
/// < 1e-7 Δt per step).
const CORRECTION_TOLERANCE: f64 = 1e-7;

/// Coulomb + viscous rigid joint realized by rapier's dry-friction row and damping, for
/// reporting its torque.
#[derive(Debug, Clone, Copy)]
struct CoulombJoint {
    joint: usize,
    coulomb: f64,
    viscous: f64,
    v0: f64,
}

/// The rotor of a compliant joint, integrated by the driver outside rapier's multibody
/// (thesis ch.2 eq.11–12, ch.3 eq.29–30, `full` coupling): motor coordinate θ (link side, relative to the carrier),
/// kinetic energy ½ J_r (a·ω_c + N θ̇)² with J_r = J/N² — the carrier-fixed part ½ J_r (a·ω_c)²
/// is an inertia added to the carrier body, the rest gives the rotor momentum
/// p_θ = J θ̇ + (J/N) a·ω_c — the spring k (q − θ) with damper d between rotor and link, the
/// motor damping and the gear friction on θ̇.
#[derive(Debug, Clone)]
struct OutsideRotor {
    joint: usize,
    /// Multibody DoF of the joint's link coordinate q.
    dof: usize,
    /// Reflected inertia J, kg·m².
    inertia: f64,
    /// Rotor–carrier coupling J/N, kg·m².
    coupling: f64,
    /// Spring k (N·m/rad) and its damper d (N·m·s/rad).
    stiffness: f64,
    spring_damping: f64,
    /// Motor-side viscous damping (the joint's `damping`), N·m·s/rad.
    damping: f64,
    /// Gear friction on θ̇ (LuGre or Coulomb + viscous), with its state.
    friction: Option<(FrictionLaw, FrictionState)>,
    /// The carrier's multibody DoFs that turn it (revolute joints from the base to the
    /// carrier) with their joint indices; empty on the base.
    carrier_chain: Vec<(usize, usize)>,
    /// World axes u_j of `carrier_chain` at the start of the step (set by `pre_step`).
    chain_u: Vec<Vector3<f64>>,
    /// θ (rad) and θ̇ (rad/s).
    theta: f64,
    theta_dot: f64,
    // The step being taken (set by `pre_step`):
    /// Joint axis in the world a (f64 and rapier's precision), and the carrier's angular
    /// velocity ω_c (rad/s), at the start.
    axis_w: Vector3<f64>,
    axis_wr: Vector,
    carrier_w: Vector3<f64>,
    /// Spring torque of the step σ (on θ; −σ on q), N·m.
    sigma: f64,
    /// Predicted friction of the step, N·m (the start of the exact solve after the step).
    fric: f64,
    /// Whether the gear friction is LuGre (solved by [`lugre_native`] / [`lugre_refine`]).
    lugre: bool,
    /// Lower bound of the LuGre slope dF/dv for the step size in use (computed on the first
    /// step of a size).
    slope: Option<LugreSlopeBound>,
    /// The last LuGre evaluation of this step's solve (valid for the step's start state
    /// only: `post_step` starts its solve from it).
    eval: Option<LugreEval>,
    /// Friction-free end velocity θ̇ of the last solve in `pre_step`'s sweeps, rad/s.
    v_free_solved: f64,
    /// Friction of the last step and of the one before, N·m (their linear extrapolation
    /// starts the next step's solve).
    fric_last: f64,
    fric_before: f64,
    /// Motor torque of the step, N·m.
    tau: f64,
}

/// Solves A X = B in place by Gaussian elimination with partial pivoting: `a` (m × m,
/// row-major) is destroyed, `b` (m × k, row-major) overwritten by X; false if A is singular.
/// The arithmetic is exactly that of an LU factorization with partial pivoting followed by a
/// forward and a back substitution per column of B, done for all k columns at once (k
/// independent dependency chains that overlap instead of k serial solves), on fixed-size
/// arrays for the systems of up to 3 rotors (the loops unrolled, no index arithmetic).
/// Written out because nalgebra's LU allocates its permutation for dynamic sizes, and this
/// runs every step.
fn solve_in_place(a: &mut [f64], m: usize, b: &mut [f64], k: usize) -> bool {
    macro_rules! fixed {
        ($(($mm:literal, $kk:literal)),*) => {
            match (m, k) {
                $(($mm, $kk) => return solve_fixed::<$mm, $kk>(a, b),)*
                _ => {}
            }
        };
    }
    fixed!(
        (2, 1),
        (2, 2),
        (4, 1),
        (4, 2),
        (4, 3),
        (6, 1),
        (6, 2),
        (6, 3),
        (6, 4)
    );
    solve_dyn(a, m, b, k)
}

/// [`solve_in_place`] for any size.
fn solve_dyn(a: &mut [f64], m: usize, b: &mut [f64], k: usize) -> bool {
    for p in 0..m {
        let mut piv = p;
        for i in p + 1..m {
            if a[i * m + p].abs() > a[piv * m + p].abs() {
                piv = i;
            }
        }
        let d = a[piv * m + p];
        if d == 0.0 || !d.is_finite() {
            return false;
        }
        if piv != p {
            for c in p..m {
                a.swap(p * m + c, piv * m + c);
            }
            for c in 0..k {
                b.swap(p * k + c, piv * k + c);
            }
        }
        for i in p + 1..m {
            let l = a[i * m + p] / d;
            for c in p + 1..m {
                a[i * m + c] -= l * a[p * m + c];
            }
            for c in 0..k {
                b[i * k + c] -= l * b[p * k + c];
            }
        }
    }
    for i in (0..m).rev() {
        for c in i + 1..m {
            let aic = a[i * m + c];
            for col in 0..k {
                b[i * k + col] -= aic * b[c * k + col];
            }
        }
        let d = a[i * m + i];
        for col in 0..k {
            b[i * k + col] /= d;
        }
    }
    true
}

/// [`solve_in_place`] for M × M and M × K (the same operations in the same order; index
/// loops kept to mirror [`solve_dyn`] line by line).
#[allow(clippy::needless_range_loop)]
fn solve_fixed<const M: usize, const K: usize>(a: &mut [f64], b: &mut [f64]) -> bool {
    let mut x = [[0.0; M]; M];
    let mut y = [[0.0; K]; M];
    for i in 0..M {
        x[i].copy_from_slice(&a[i * M..(i + 1) * M]);
        y[i].copy_from_slice(&b[i * K..(i + 1) * K]);
    }
    for p in 0..M {
        let mut piv = p;
        for i in p + 1..M {
            if x[i][p].abs() > x[piv][p].abs() {
                piv = i;
            }
        }
        let d = x[piv][p];
        if d == 0.0 || !d.is_finite() {
            return false;
        }
        if piv != p {
            x.swap(p, piv);
            y.swap(p, piv);
        }
        for i in p + 1..M {
            let l = x[i][p] / d;
            for c in p + 1..M {
                x[i][c] -= l * x[p][c];
            }
            for c in 0..K {
                y[i][c] -= l * y[p][c];
            }
        }
    }
    for i in (0..M).rev() {
        for c in i + 1..M {
            let aic = x[i][c];
            for col in 0..K {
                y[i][col] -= aic * y[c][col];
            }
        }
        let d = x[i][i];
        for col in 0..K {
            y[i][col] /= d;
        }
    }
    for i in 0..M {
        b[i * K..(i + 1) * K].copy_from_slice(&y[i]);
    }
    true
}

/// One evaluation of a rotor's implicit LuGre step at friction τ (c = 1, rapier's
/// semi-implicit Euler: the mean velocity of the step is its end velocity): the end velocity
/// v = v_free − w τ, the friction F(v) it implies, dF/dv (N·m·s/rad) and the end bristle
/// state z1 ([`FrictionLaw::lugre_force`]).
#[derive(Debug, Clone, Copy)]
struct LugreEval {
    v: f64,
    f: f64,
    df: f64,
    z: f64,
}

fn lugre_eval(law: &FrictionLaw, st: &FrictionState, v: f64, h: f64) -> LugreEval {
    let (f, df, z) = law.lugre_force(st, v, h);
    LugreEval { v, f, df, z }
}

/// The native implicit LuGre step for c = 1 (the same root as
/// [`FrictionLaw::implicit_step_from`] with the warm start `guess`, N·m): r(τ) = τ − F(v_free − w τ),
/// F(v_free) first (the bracket [0, F(v_free)] of the native solver), then Newton's method from
/// `guess` clamped into it, accepted when |r| ≤ 1e-13 (1 + |F(v_free)|) inside the bracket —
/// exactly the native fast path; otherwise the native solver itself. Written out here (with
/// the public [`FrictionLaw::lugre_force`]) so that the caller keeps the last evaluation
/// (F, F', z1 at the root) to start the next solve of the same step from: the rotor's
/// `post_step` solve and the Gauss–Seidel sweeps then need one evaluation each instead of
/// two (each evaluation is an `exp` and an `expm1`, the plugin's most expensive operations).
fn lugre_native(
    law: &FrictionLaw,
    st: &FrictionState,
    v_free: f64,
    w: f64,
    h: f64,
    guess: f64,
    monotone: bool,
) -> (f64, LugreEval) {
    if monotone && guess.is_finite() {
        // r is strictly increasing (see `LugreSlopeBound`): its only root is the native one,
        // so Newton's method from the warm start needs no bracket (and no F(v_free)); the
        // tolerance 1e-13 (1 + |τ|) is at least as tight as the native 1e-13 (1 + |F(v_free)|),
        // the root lying in [0, F(v_free)].
        let mut t = guess;
        for _ in 0..8 {
            let e = lugre_eval(law, st, v_free - w * t, h);
            let r = t - e.f;
            if r.abs() <= 1e-13 * (1.0 + t.abs()) {
                return (t, e);
            }
            let dr = 1.0 + w * e.df;
            if !(dr > 0.0 && dr.is_finite()) {
                break;
            }
            t -= r / dr;
            if !t.is_finite() {
                break;
            }
        }
    }
    let e0 = lugre_eval(law, st, v_free, h);
    let tol = 1e-13 * (1.0 + e0.f.abs());
    if e0.f.abs() <= tol {
        return (0.0, e0);
    }
    if guess.is_finite() {
        let (lo, hi) = (e0.f.min(0.0), e0.f.max(0.0));
        let mut t = guess.clamp(lo, hi);
        for _ in 0..8 {
            let e = lugre_eval(law, st, v_free - w * t, h);
            let r = t - e.f;
            if r.abs() <= tol {
                return (t, e);
            }
            let dr = 1.0 + w * e.df;
            if !(dr > 0.0 && dr.is_finite()) {
                break;
            }
            t -= r / dr;
            if !(t >= lo && t <= hi) {
                break;
            }
        }
    }
    let k = StepCoupling {
        v_free,
        v_mean_free: v_free,
        w,
        c: 1.0,
        h,
    };
    let tau = law.implicit_step_from(st, &k, guess).tau;
    (tau, lugre_eval(law, st, v_free - w * tau, h))
}

/// Re-solves the implicit LuGre step (c = 1) after a small change of its coupling (another
/// rotor's friction in a Gauss–Seidel sweep, or the coupling the multibody really produced in
/// `post_step`), from the root `tau0` (N·m) and its evaluation `e0` for the same start state:
/// the root of the linearization about `e0` first, then Newton's method with evaluations until
/// |r| ≤ 1e-13 (1 + |τ|) — as [`FrictionLaw::implicit_step_refine`], accepted only within a
/// relative change of 1e-6 of `tau0` (the same branch of roots), otherwise [`lugre_native`].
/// Typically one evaluation.
#[allow(clippy::too_many_arguments)]
fn lugre_refine(
    law: &FrictionLaw,
    st: &FrictionState,
    v_free: f64,
    w: f64,
    h: f64,
    tau0: f64,
    e0: LugreEval,
    monotone: bool,
) -> (f64, LugreEval) {
    let d = 1.0 + w * e0.df;
    let mut t = if d > 0.0 && d.is_finite() {
        (e0.f + e0.df * (v_free - e0.v)) / d
    } else {
        tau0
    };
    if t.is_finite() && tau0.is_finite() {
        for _ in 0..4 {
            let e = lugre_eval(law, st, v_free - w * t, h);
            let r = t - e.f;
            if r.abs() <= 1e-13 * (1.0 + t.abs()) {
                if (t - tau0).abs() > 1e-6 * (1.0 + tau0.abs()) {
                    break;
                }
                return (t, e);
            }
            let dr = 1.0 + w * e.df;
            if !(dr > 0.0 && dr.is_finite()) {
                break;
            }
            t -= r / dr;
        }
    }
    lugre_native(law, st, v_free, w, h, tau0, monotone)
}

/// Whether r(τ) = τ − F(v_free − w τ) is provably strictly increasing for the start state
/// `st` (1 + w F′ ≥ 1e-3 with F′ bounded below by `bound`, the margin absorbing the bound's
/// own rounding).
fn monotone(bound: &Option<LugreSlopeBound>, st: &FrictionState, w: f64) -> bool {
    bound.is_some_and(|b| 1.0 + w * b.at(st.z) >= 1e-3)
}

fn nv(v: Vector) -> Vector3<f64> {
    Vector3::new(to_f64(v.x), to_f64(v.y), to_f64(v.z))
}

/// The per-step work of a flexarm arm in rapier: motor torques (held), the outside rotors of
/// the compliant joints (their spring, coupling and friction solved implicitly against the
/// multibody's response), the LuGre rows of rigid joints and their bristle states. Forces
/// the host app put on the arm's bodies are kept: [`ArmDriver::pre_step`] adds the arm's
/// forces on top of them and [`ArmDriver::post_step`] puts back exactly what the host had.
#[derive(Debug, Clone)]
pub struct ArmDriver {
    /// The arm's handles.
    pub arm: RapierArm,
    model: Model,
    tau: Vec<f64>,
    lugre: Vec<LugreJoint>,
    coulomb: Vec<CoulombJoint>,
    /// Per joint: index into `lugre`, if it has a LuGre row.
    lugre_of: Vec<Option<usize>>,
    rotors: Vec<OutsideRotor>,
    /// Per joint: index into `rotors`.
    rotor_of: Vec<Option<usize>>,
    /// Multibody DoF of each joint.
    dof_of: Vec<usize>,
    /// Unit joint axis of each joint in its joint frame, in rapier's precision (normalized once).
    unit_axis: Vec<Vector>,
    /// Host force and torque of each arm body when `pre_step` ran.
    host: Vec<(Vector, AngVector)>,
    /// Friction torque of each joint in the last step, N·m.
    friction: Vec<f64>,
    /// Scratch for the augmented-mass solves (no allocation per step).
    scratch: engine::math::DVector,
    /// Dimension of rapier's augmented-mass factorization when `scratch` was sized.
    lu_dim: Option<usize>,
    /// The outside rotors' coupling (all sized at insert; n = multibody DoFs, m = rotors):
    coupled: Coupled,
}

/// Work arrays of the rotor–multibody coupling (see [`ArmDriver::pre_step`]).
#[derive(Debug, Clone, Default)]
struct Coupled {
    n: usize,
    /// A⁻¹ of rapier's last augmented mass (row-major n × n): the multibody's velocity change
    /// per unit generalized impulse, s·rad/(kg·m²)·… (per DoF).
    minv: Vec<f64>,
    /// Whether `minv` holds a factorization.
    valid: bool,
    /// Multibody velocities at the start of the step.
    v0: Vec<f64>,
    /// Friction-free, coupling-free velocity increment of the last step (gravity, Coriolis,
    /// host forces, contacts), predicted to repeat.
    incr: Vec<f64>,
    /// Generalized forces the driver applied in the step.
    q_ours: Vec<f64>,
    /// Predicted end velocity without the rotors' spring and coupling, v*.
    v_star: Vec<f64>,
    /// Per rotor: g_i = J_cᵀ a (the carrier's axial rate per DoF), m × n.
    g: Vec<f64>,
    /// A⁻¹ g_i, m × n.
    mg: Vec<f64>,
    /// The 2m × 2m step system, its right-hand side, solution, and the solution's
    /// response to the rotors' friction torques (2m × m).
    z: Vec<f64>,
    rhs: Vec<f64>,
    /// The rotors with friction, and the right-hand sides solved at once (2m × (1 + their
    /// count), row-major: the system's right-hand side, then h e_j for each of them).
    fric_rotors: Vec<usize>,
    b: Vec<f64>,
    sol: Vec<f64>,
    w: Vec<f64>,
}

impl ArmDriver {
    /// Inserts `model` at `base_pose` into the given sets (untouched on error) and returns its
    /// driver.
    pub fn insert(
        model: &Model,
        base_pose: &Isometry3<f64>,
        bodies: &mut RigidBodySet,
        multibody_joints: &mut MultibodyJointSet,
    ) -> Result<ArmDriver, RapierError> {
        let arm = super::insert(model, base_pose, bodies, multibody_joints)?;
        let n_links = model.n_links();
        let mut dof_of = vec![0; n_links];
        let mut ndofs = 0;
        if let Some(first) = arm.joints.first() {
            // The bodies' mass properties are folded in by the pipeline's first step; the
            // first step's coupling needs them now (no colliders are attached yet).
            let none = ColliderSet::new();
            for b in &arm.bodies {
                bodies[*b].recompute_mass_properties_from_colliders(&none);
            }
            let (mb, _) = multibody_joints.get_mut(first.joint).expect("inserted");
            // Collapses the fixed root so that the DoF indices are final, and leaves the
            // mass matrix M's factorization for the first step's coupling.
            mb.forward_kinematics(bodies, false);
            mb.update_rigid_bodies(bodies, true);
            mb.dof_inverse_inertia(bodies);
            ndofs = mb.ndofs();
            for (j, jh) in arm.joints.iter().enumerate() {
                let (mb, id) = multibody_joints.get(jh.joint).expect("inserted");
                dof_of[j] = mb.link(id).expect("link").assembly_id();
            }
        }
        let mut lugre = vec![];
        let mut coulomb = vec![];
        let mut rotors = vec![];
        let mut lugre_of = vec![None; n_links];
        let mut rotor_of = vec![None; n_links];
        for (i, j) in model.joints.iter().enumerate() {
            if arm.joints[i].outside_rotor {
                let (rt, c) = (j.rotor.expect("rotor"), j.compliance.expect("compliant"));
                let spec = match j.friction {
                    Some(f) => Some(f),
                    None if j.coulomb_friction > 0.0 => Some(
                        crate::friction::FrictionSpec::coulomb_viscous(j.coulomb_friction, 0.0),
                    ),
                    None => None,
                };
                let mut chain = vec![];
                let mut b = j.parent;
                while let Some(p) = b {
                    if model.joints[p].kind == crate::model::JointKind::Revolute {
                        chain.push((p, dof_of[p]));
                    }
                    b = model.joints[p].parent;
                }
                rotor_of[i] = Some(rotors.len());
                rotors.push(OutsideRotor {
                    joint: i,
                    dof: dof_of[i],
                    inertia: rt.inertia,
                    coupling: rt.inertia / rt.gear_ratio,
                    stiffness: c.stiffness,
                    spring_damping: c.damping,
                    damping: j.damping,
                    lugre: spec.is_some_and(|s| s.kind == FrictionKind::Lugre),
                    eval: None,
                    slope: None,
                    v_free_solved: 0.0,
                    fric_last: 0.0,
                    fric_before: 0.0,
                    friction: spec.map(|s| (FrictionLaw::new(s), FrictionState::default())),
                    chain_u: vec![Vector3::zeros(); chain.len()],
                    carrier_chain: chain,
                    theta: 0.0,
                    theta_dot: 0.0,
                    axis_w: Vector3::zeros(),
                    axis_wr: Vector::ZERO,
                    carrier_w: Vector3::zeros(),
                    sigma: 0.0,
                    fric: 0.0,
                    tau: 0.0,
                });
                continue;
            }
            match j.friction {
                Some(f) if f.kind == FrictionKind::Lugre => {
                    lugre_of[i] = Some(lugre.len());
                    lugre.push(LugreJoint::new(i, FrictionLaw::new(f), j.damping));
                }
                Some(f) if f.kind == FrictionKind::CoulombViscous => coulomb.push(CoulombJoint {
                    joint: i,
                    coulomb: f.positive.coulomb,
                    viscous: f.positive.viscous,
                    v0: 0.0,
                }),
                None if j.coulomb_friction > 0.0 => coulomb.push(CoulombJoint {
                    joint: i,
                    coulomb: j.coulomb_friction,
                    viscous: 0.0,
                    v0: 0.0,
                }),
                _ => {}
            }
        }
        let (n, m) = (ndofs, rotors.len());
        let fric_rotors: Vec<usize> = (0..m).filter(|&i| rotors[i].friction.is_some()).collect();
        let unit_axis = arm
            .joints
            .iter()
            .map(|j| super::vec3(&j.axis).normalize())
            .collect();
        let coupled = Coupled {
            n,
            minv: vec![0.0; n * n],
            valid: false,
            v0: vec![0.0; n],
            incr: vec![0.0; n],
            q_ours: vec![0.0; n],
            v_star: vec![0.0; n],
            g: vec![0.0; m * n],
            mg: vec![0.0; m * n],
            z: vec![0.0; 4 * m * m],
            rhs: vec![0.0; 2 * m],
            b: vec![0.0; 2 * m * (1 + fric_rotors.len())],
            fric_rotors,
            sol: vec![0.0; 2 * m],
            w: vec![0.0; 2 * m * m],
        };
        let nb = arm.bodies.len();
        let mut d = ArmDriver {
            arm,
            model: model.clone(),
            tau: vec![0.0; n_links],
            lugre,
            coulomb,
            lugre_of,
            rotors,
            rotor_of,
            dof_of,
            unit_axis,
            host: vec![(Vector::ZERO, AngVector::ZERO); nb],
            friction: vec![0.0; n_links],
            scratch: engine::math::DVector::zeros(0),
            lu_dim: None,
            coupled,
        };
        d.refresh_minv(multibody_joints);
        Ok(d)
    }

    /// Sets the motor torques (N·m, link side), held until changed.
    pub fn set_torques(&mut self, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
    }

    /// Motor torques being applied.
    pub fn torques(&self) -> &[f64] {
        &self.tau
    }

    /// (q, θ, q̇, θ̇) of joint `j` (θ = q for a rigid joint), rad and rad/s.
    pub fn joint_state(&self, mj: &MultibodyJointSet, j: usize) -> (f64, f64, f64, f64) {
        let (q, qd) = self.arm.link_state(mj, j);
        match self.rotor_of[j] {
            Some(r) => (q, self.rotors[r].theta, qd, self.rotors[r].theta_dot),
            None => (q, q, qd, qd),
        }
    }

    /// Puts the arm in the state `m` (per joint: link and motor positions, rad, and
    /// velocities, rad/s; `q_motor`/`v_motor` are ignored for rigid joints), with relaxed
    /// bristles. Call before stepping or between steps.
    pub fn set_state(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &mut MultibodyJointSet,
        m: &Measurement,
    ) {
        let Some(first) = self.arm.joints.first() else {
            return;
        };
        let ndofs = mj.get(first.joint).expect("inserted").0.ndofs();
        let mut disp = vec![0.0 as Real; ndofs];
        let mut vel = vec![0.0 as Real; ndofs];
        for j in 0..self.arm.joints.len() {
            let (q0, _) = self.arm.link_state(mj, j);
            disp[self.dof_of[j]] = r(m.q_link[j] - q0);
            vel[self.dof_of[j]] = r(m.v_link[j]);
        }
        let (mb, _) = mj.get_mut(first.joint).expect("inserted");
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().copy_from_slice(&vel);
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
        mb.dof_inverse_inertia(bodies);
        for rt in &mut self.rotors {
            rt.theta = m.q_motor[rt.joint];
            rt.theta_dot = m.v_motor[rt.joint];
            (rt.fric, rt.fric_last, rt.fric_before, rt.eval) = (0.0, 0.0, 0.0, None);
            if let Some((_, st)) = rt.friction.as_mut() {
                *st = FrictionState::default();
            }
        }
        for lg in &mut self.lugre {
            let d = lg.base_damping;
            *lg = LugreJoint::new(lg.joint, lg.law.clone(), d);
        }
        self.coupled.incr.fill(0.0);
        self.refresh_minv(mj);
    }

    /// Fills `coupled.minv` from rapier's current augmented-mass factorization (the last
    /// step's, or M's after `dof_inverse_inertia`). The factorization is in rapier's
    /// kinematic-reduced DoF order, which is the plain order when no DoF is kinematic (always
    /// so for a flexarm arm): only then is it used. (Checked when the DoF count changes: `l()`
    /// unpacks, i.e. allocates.)
    fn refresh_minv(&mut self, mj: &MultibodyJointSet) {
        let Some(first) = self.arm.joints.first() else {
            return;
        };
        let (mb, _) = mj.get(first.joint).expect("inserted");
        if self.scratch.len() != mb.ndofs() || self.lu_dim.is_none() {
            self.scratch = engine::math::DVector::zeros(mb.ndofs());
            self.lu_dim = Some(mb.inv_augmented_mass().l().nrows());
        }
        let c = &mut self.coupled;
        c.valid = false;
        if self.rotors.is_empty() || self.lu_dim != Some(c.n) || mb.ndofs() != c.n {
            return;
        }
        let lu = mb.inv_augmented_mass();
        let n = c.n;
        for col in 0..n {
            self.scratch.fill(0.0);
            self.scratch[col] = 1.0;
            if !lu.solve_mut(&mut self.scratch) {
                return;
            }
            for row in 0..n {
                c.minv[row * n + col] = to_f64(self.scratch[row]);
            }
        }
        c.valid = c.minv.iter().all(|x| x.is_finite());
    }

    /// Call before each rapier step with the pipeline's integration parameters (step Δt and
    /// substeps `num_solver_iterations`): adds the motor torques of rigid joints, the outside
    /// rotors' spring and coupling torques and the LuGre rows' constant parts to the bodies'
    /// forces (on top of the host's) and sets the rows' slopes as implicit per-DoF damping.
    ///
    /// The outside rotors' step is solved implicitly with the multibody (all rotors at once):
    /// with x_i = θ̇_i⁺ − θ̇_i, the multibody's end velocity
    /// v⁺ = v* − h A⁻¹ Σ_i σ_i e_i − A⁻¹ Σ_i (J_i/N_i) x_i g_i (e_i the joint's DoF,
    /// g_i = J_cᵀ a_i the carrier's rate about the axis, A⁻¹ rapier's last augmented-mass
    /// factorization, v* the end velocity without the rotors: last step's free increment
    /// repeated plus the driver's known forces), the rotor momentum balance
    /// (J_i + h d_m) x_i + (J_i/N_i) g_iᵀ(v⁺ − v) − h σ_i = h (τ_i − F_i − d_m θ̇_i) and the split
    /// spring σ_i = k δ_i − α k h δ̇_i + (α k h + d) (δ̇_i⁺), δ = q − θ, form one 2m × 2m linear
    /// system; the gear friction F_i (the native implicit law) is solved on it by Gauss–Seidel
    /// over the rotors. σ_i is then applied to the link DoF and −(J_i/N_i)(x_i/h a + θ̇_i ω_c × a)
    /// to the carrier body; [`Self::post_step`] integrates the rotors exactly with the σ_i
    /// applied and the carrier rate rapier produced.
    pub fn pre_step(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &mut MultibodyJointSet,
        params: &IntegrationParameters,
    ) {
        let dt = to_f64(params.dt);
        for (h, b) in self.host.iter_mut().zip(&self.arm.bodies) {
            let rb = &bodies[*b];
            *h = (rb.user_force(), rb.user_torque());
        }
        for cj in &mut self.coulomb {
            cj.v0 = self.arm.link_state(mj, cj.joint).1;
        }
        self.coupled.q_ours.fill(0.0);
        for (i, jh) in self.arm.joints.iter().enumerate() {
            if jh.outside_rotor {
                continue;
            }
            let mut generalized = self.tau[i];
            if let Some(l) = self.lugre_of[i] {
                let lg = &mut self.lugre[l];
                let (mb, id) = mj.get_mut(jh.joint).expect("inserted");
                let v0 = to_f64(mb.joint_velocity(mb.link(id).expect("link"))[0]);
                lg.plan(v0, self.tau[i], dt);
                generalized -= lg.a;
                mb.damping_mut()[self.dof_of[i]] = r(lg.base_damping + lg.b);
            }
            self.coupled.q_ours[self.dof_of[i]] += generalized;
            let world_axis = *bodies[jh.link_body].rotation() * self.unit_axis[i];
            RapierArm::add_dof_force(
                bodies,
                self.arm.base,
                jh.carrier_body,
                jh.link_body,
                world_axis,
                jh.kind,
                generalized,
            );
        }
        if !self.rotors.is_empty() {
            self.plan_rotors(bodies, mj, dt);
        }
    }

    /// Per-step-size constants of the outside rotors (the LuGre slope bounds, a few thousand
    /// `exp` each): computed on the first step of a size, or ahead by [`RapierPlant::new`].
    fn prepare_step_size(&mut self, h: f64) {
        for rt in &mut self.rotors {
            if rt.lugre && rt.slope.is_none_or(|b| b.h != h) {
                rt.slope = rt
                    .friction
                    .as_ref()
                    .and_then(|(law, _)| law.lugre_slope_bound(h));
            }
        }
    }

    /// The outside rotors' implicit step (see [`Self::pre_step`]); applies σ and the carrier
    /// torques. Dispatches the usual sizes (n multibody DoFs, m rotors) to copies of
    /// [`Self::plan_rotors_sized`] with n and m constant, so that its small loops unroll.
    fn plan_rotors(&mut self, bodies: &mut RigidBodySet, mj: &MultibodyJointSet, h: f64) {
        let (n, m) = (self.coupled.n, self.rotors.len());
        macro_rules! sized {
            ($(($nn:literal, $mm:literal)),*) => {
                match (n, m) {
                    $(($nn, $mm) => self.plan_rotors_sized(bodies, mj, h, $nn, $mm),)*
                    _ => self.plan_rotors_sized(bodies, mj, h, n, m),
                }
            };
        }
        sized!((1, 1), (2, 1), (2, 2), (3, 2), (3, 3), (6, 3));
    }

    #[inline(always)]
    fn plan_rotors_sized(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &MultibodyJointSet,
        h: f64,
        n: usize,
        m: usize,
    ) {
        self.prepare_step_size(h);
        let c = &mut self.coupled;
        debug_assert!(n == c.n && m == self.rotors.len());
        for rt in &mut self.rotors {
            rt.eval = None;
        }
        {
            let (mb, _) = mj.get(self.arm.joints[0].joint).expect("inserted");
            let v = mb.generalized_velocity();
            for (k, x) in c.v0.iter_mut().enumerate() {
                *x = to_f64(v[k]);
            }
        }
        // Axes, carrier rates, g_i, and the explicit gyroscopic carrier torque into q_ours.
        for (ri, rt) in self.rotors.iter_mut().enumerate() {
            let jh = &self.arm.joints[rt.joint];
            rt.axis_wr = *bodies[jh.link_body].rotation() * self.unit_axis[rt.joint];
            rt.axis_w = nv(rt.axis_wr);
            rt.tau = self.tau[rt.joint];
            // ω_c = Σ u_j q̇_j over the carrier's revolute chain, from the multibody's
            // velocities (the bodies' velocities are those of the step before: rapier writes
            // them at the start of its step).
            let g = &mut c.g[ri * n..(ri + 1) * n];
            g.fill(0.0);
            rt.carrier_w = Vector3::zeros();
            for (&(j, dof), u) in rt.carrier_chain.iter().zip(rt.chain_u.iter_mut()) {
                let pj = &self.arm.joints[j];
                *u = nv(*bodies[pj.link_body].rotation() * self.unit_axis[j]);
                g[dof] = rt.axis_w.dot(u);
                rt.carrier_w += *u * c.v0[dof];
            }
            let gyro = rt.carrier_w.cross(&rt.axis_w) * (-rt.coupling * rt.theta_dot);
            for (&(_, dof), u) in rt.carrier_chain.iter().zip(&rt.chain_u) {
                c.q_ours[dof] += u.dot(&gyro);
            }
        }
        // v* = v0 + incr + h A⁻¹ q_known, and A⁻¹ g_i.
        let valid = c.valid;
        for row in 0..n {
            let mut acc = 0.0;
            if valid {
                for col in 0..n {
                    acc += c.minv[row * n + col] * c.q_ours[col];
                }
            }
            c.v_star[row] = c.v0[row] + c.incr[row] + h * acc;
        }
        for ri in 0..m {
            for row in 0..n {
                let mut acc = 0.0;
                if valid {
                    for col in 0..n {
                        acc += c.minv[row * n + col] * c.g[ri * n + col];
                    }
                }
                c.mg[ri * n + row] = acc;
            }
        }
        // The 2m × 2m system in (x, σ); rows 0..m: rotors, m..2m: springs.
        let mm = 2 * m;
        c.z.fill(0.0);
        let minv_at = |c: &Coupled, row: usize, col: usize| {
            if c.valid { c.minv[row * n + col] } else { 0.0 }
        };
        for (i, ri) in self.rotors.iter().enumerate() {
            let gi = &c.g[i * n..(i + 1) * n];
            let gv: f64 = gi
                .iter()
                .zip(c.v_star.iter().zip(&c.v0))
                .map(|(g, (vs, v0))| g * (vs - v0))
                .sum();
            for (j, rj) in self.rotors.iter().enumerate() {
                let gmg: f64 = gi
                    .iter()
                    .zip(&c.mg[j * n..(j + 1) * n])
                    .map(|(a, b)| a * b)
                    .sum();
                // g_i · A⁻¹ e_j
                let gme: f64 = (0..n).map(|k| gi[k] * minv_at(c, k, rj.dof)).sum();
                c.z[i * mm + j] = -ri.coupling * rj.coupling * gmg;
                c.z[i * mm + m + j] = -h * ri.coupling * gme;
                // spring row i
                let beta = SPRING_SPLIT * ri.stiffness * h + ri.spring_damping;
                let mee = minv_at(c, ri.dof, rj.dof);
                c.z[(m + i) * mm + j] = beta * rj.coupling * c.mg[j * n + ri.dof];
                c.z[(m + i) * mm + m + j] = h * beta * mee;
            }
            c.z[i * mm + i] += ri.inertia + h * ri.damping;
            c.z[i * mm + m + i] -= h;
            let beta = SPRING_SPLIT * ri.stiffness * h + ri.spring_damping;
            c.z[(m + i) * mm + i] += beta;
            c.z[(m + i) * mm + m + i] += 1.0;
            c.rhs[i] = h * (ri.tau - ri.damping * ri.theta_dot) - ri.coupling * gv;
            let q = self.arm.link_state(mj, ri.joint).0;
            let (d, dd) = (q - ri.theta, c.v0[ri.dof] - ri.theta_dot);
            let s0 = ri.stiffness * d - SPRING_SPLIT * ri.stiffness * h * dd;
            c.rhs[m + i] = s0 + beta * (c.v_star[ri.dof] - ri.theta_dot);
        }
        // The solution without friction, and its response to the friction torques:
        // column j of `w` (2m × m, row-major) = Z⁻¹ h e_j, so X = X₀ − w F; all in one
        // elimination.
        let k = 1 + c.fric_rotors.len();
        c.b.fill(0.0);
        for i in 0..mm {
            c.b[i * k] = c.rhs[i];
        }
        for (q, &j) in c.fric_rotors.iter().enumerate() {
            c.b[j * k + 1 + q] = h;
        }
        let ok = solve_in_place(&mut c.z, mm, &mut c.b, k);
        if ok {
            for i in 0..mm {
                c.sol[i] = c.b[i * k];
                for (q, &j) in c.fric_rotors.iter().enumerate() {
                    c.w[i * m + j] = c.b[i * k + 1 + q];
                }
            }
            // Gauss–Seidel over the rotors with friction, the native implicit step each
            // against its compliance W_ii, until no rotor's free velocity has moved by more
            // than 1e-9 (1 + |θ̇|) rad/s since its last solve (at most 8 sweeps). The rotors
            // couple only through the links' response to the springs: at Δt = 1e-4 s one
            // sweep and one refinement of the first rotors suffice; at 1/60 s with stiff
            // bristles the converged solution is what keeps the split spring's implicit part
            // consistent with the friction post_step solves (a single sweep there let a held
            // arm's link mode grow). The first sweep is the native solve (its root); later
            // sweeps refine from the last evaluation (one evaluation each).
            for sweep in 0..8 {
                let mut moved = false;
                for i in 0..m {
                    let rt = &self.rotors[i];
                    let Some((law, st)) = rt.friction.as_ref() else {
                        continue;
                    };
                    let mut v_free = rt.theta_dot + c.sol[i];
                    for j in 0..m {
                        if j != i && self.rotors[j].friction.is_some() {
                            v_free -= c.w[i * m + j] * self.rotors[j].fric;
                        }
                    }
                    if sweep > 0
                        && (v_free - rt.v_free_solved).abs() <= 1e-9 * (1.0 + rt.theta_dot.abs())
                    {
                        continue;
                    }
                    let w = c.w[i * m + i];
                    if !(w.is_finite() && w > 0.0) {
                        continue;
                    }
                    moved = true;
                    let (tau, eval) = match (rt.lugre, rt.eval) {
                        (true, Some(e0)) if sweep > 0 => {
                            let mono = monotone(&rt.slope, st, w);
                            let (t, e) = lugre_refine(law, st, v_free, w, h, rt.fric, e0, mono);
                            (t, Some(e))
                        }
                        (true, _) => {
                            // Warm start: the last two steps' friction extrapolated (any
                            // start gives the native root; a closer one saves evaluations).
                            let guess = 2.0 * rt.fric_last - rt.fric_before;
                            let mono = monotone(&rt.slope, st, w);
                            let (t, e) = lugre_native(law, st, v_free, w, h, guess, mono);
                            (t, Some(e))
                        }
                        (false, _) => {
                            let k = StepCoupling {
                                v_free,
                                v_mean_free: v_free,
                                w,
                                c: 1.0,
                                h,
                            };
                            (law.implicit_step(st, &k).tau, None)
                        }
                    };
                    let rt = &mut self.rotors[i];
                    rt.fric = tau;
                    rt.eval = eval;
                    rt.v_free_solved = v_free;
                }
                if !moved || m == 1 {
                    break;
                }
            }
            for j in 0..m {
                if self.rotors[j].friction.is_some() {
                    let fj = self.rotors[j].fric;
                    for i in 0..mm {
                        c.sol[i] -= c.w[i * m + j] * fj;
                    }
                }
            }
        } else {
            // No usable factorization: the explicit spring (a first step without one only).
            for i in 0..m {
                c.sol[i] = 0.0;
                c.sol[m + i] = c.rhs[m + i];
            }
        }
        for (i, rt) in self.rotors.iter_mut().enumerate() {
            rt.sigma = c.sol[m + i];
            let x = c.sol[i];
            let jh = &self.arm.joints[rt.joint];
            // −σ on q (equal and opposite on link and carrier).
            RapierArm::add_dof_force(
                bodies,
                self.arm.base,
                jh.carrier_body,
                jh.link_body,
                rt.axis_wr,
                jh.kind,
                -rt.sigma,
            );
            c.q_ours[rt.dof] -= rt.sigma;
            if jh.carrier_body != self.arm.base {
                let t = (rt.axis_w * (x / h) + rt.carrier_w.cross(&rt.axis_w) * rt.theta_dot)
                    * (-rt.coupling);
                bodies[jh.carrier_body].add_torque(super::vec3(&t), true);
                // The gyroscopic part is already in q_ours.
                let gi = &c.g[i * n..(i + 1) * n];
                for (k, g) in gi.iter().enumerate() {
                    c.q_ours[k] -= rt.coupling * x / h * g;
                }
            }
        }
    }

    /// Call after each rapier step (same integration parameters): puts the host's forces back
    /// on the arm's bodies, integrates the outside rotors (the exact native friction step with
    /// the step's spring torque and the carrier rate rapier produced), solves the rigid joints'
    /// LuGre steps exactly (moving the multibody onto that solution where the row's
    /// prediction was off), advances the bristle states and records the friction torques.
    pub fn post_step(
        &mut self,
        bodies: &mut RigidBodySet,
        mj: &mut MultibodyJointSet,
        params: &IntegrationParameters,
    ) {
        let dt = to_f64(params.dt);
        let h_sub = dt / params.num_solver_iterations.max(1) as f64;
        for (h, b) in self.host.iter().zip(&self.arm.bodies) {
            let rb = &mut bodies[*b];
            rb.reset_forces(false);
            rb.reset_torques(false);
            rb.add_force(h.0, false);
            rb.add_torque(h.1, false);
        }
        let Some(first) = self.arm.joints.first().map(|f| f.joint) else {
            return;
        };
        if !self.rotors.is_empty() {
            // The free increment of this step: v⁺ − v0 − h A⁻¹ q_ours with this step's A.
            self.refresh_minv(mj);
            let c = &mut self.coupled;
            let n = c.n;
            let (mb, _) = mj.get(first).expect("inserted");
            let v = mb.generalized_velocity();
            for row in 0..n {
                let mut acc = 0.0;
                if c.valid {
                    for col in 0..n {
                        acc += c.minv[row * n + col] * c.q_ours[col];
                    }
                }
                c.incr[row] = to_f64(v[row]) - c.v0[row] - dt * acc;
            }
        }
        let (mb, _) = mj.get(first).expect("inserted");
        if self.scratch.len() != mb.ndofs() || self.lu_dim.is_none() {
            self.scratch = engine::math::DVector::zeros(mb.ndofs());
            self.lu_dim = Some(mb.inv_augmented_mass().l().nrows());
        }
        let usable = self.lu_dim == Some(mb.ndofs());
        // Each rigid LuGre joint in turn (Gauss–Seidel over joints): the exact native step
        // against this step's coupling; where the end velocity differs from rapier's (the row
        // was linearized about a predicted velocity), the difference is applied as the
        // impulse on q that makes it, through the multibody's response column A⁻¹ e_q
        // (velocities, and coordinates by h Δv as rapier's semi-implicit Euler would have
        // moved them).
        let mut moved = false;
        for lg in &mut self.lugre {
            let dof = self.dof_of[lg.joint];
            let (mb, _) = mj
                .get_mut(self.arm.joints[lg.joint].joint)
                .expect("inserted");
            let v1 = to_f64(mb.generalized_velocity()[dof]);
            let m = if usable {
                self.scratch.fill(0.0);
                self.scratch[dof] = 1.0;
                mb.inv_augmented_mass()
                    .solve_mut(&mut self.scratch)
                    .then(|| to_f64(self.scratch[dof]))
            } else {
                None
            };
            let v_end = lg.finish(v1, m, dt, h_sub);
            self.friction[lg.joint] = lg.last_torque;
            let dv = v_end - v1;
            if let Some(m) = m
                && dv.abs() > CORRECTION_TOLERANCE * (1.0 + v1.abs())
            {
                let s = r(dv / m);
                self.scratch.scale_mut(s);
                mb.generalized_velocity_mut().axpy(1.0, &self.scratch, 1.0);
                self.scratch.scale_mut(r(dt));
                mb.apply_displacements(self.scratch.as_slice());
                moved = true;
            }
        }
        if moved {
            let (mb, _) = mj.get_mut(first).expect("inserted");
            mb.forward_kinematics(bodies, false);
            mb.update_rigid_bodies(bodies, true);
        }
        let (mb, _) = mj.get(first).expect("inserted");
        let lu = mb.inv_augmented_mass();
        for cj in &self.coulomb {
            let dof = self.dof_of[cj.joint];
            let v1 = to_f64(mb.generalized_velocity()[dof]);
            // The dry-friction row's impulse, from the velocity it took away from the
            // row-free end velocity v0 + h a (a: rapier's generalized acceleration of the
            // step, damping implicit): λ = (v0 + h a − v1) / (A⁻¹)_jj, clamped to the row's
            // bound (exact with one substep when it is the only row acting on the multibody;
            // with substeps the last substep's acceleration stands for the step's).
            let acc = to_f64(mb.generalized_acceleration()[dof]);
            let m = if usable {
                self.scratch.fill(0.0);
                self.scratch[dof] = 1.0;
                lu.solve_mut(&mut self.scratch)
                    .then(|| to_f64(self.scratch[dof]))
            } else {
                None
            };
            let dry = match m {
                Some(m) if m > 0.0 => {
                    ((cj.v0 + dt * acc - v1) / (dt * m)).clamp(-cj.coulomb, cj.coulomb)
                }
                _ => cj.coulomb * v1.signum() * (v1 != 0.0) as u8 as f64,
            };
            self.friction[cj.joint] = dry + cj.viscous * v1;
        }
        // The outside rotors: p_θ⁺ = p_θ + h (τ − F + σ), p_θ = J θ̇ + (J/N) a·ω_c, with the
        // carrier rate rapier produced and the native implicit friction step.
        for rt in &mut self.rotors {
            let jh = &self.arm.joints[rt.joint];
            // a·ω_c at the end of the step, from the multibody's end velocities and poses.
            let c1 = {
                let (mb, _) = mj.get(first).expect("inserted");
                let v = mb.generalized_velocity();
                let a1 = nv(*bodies[jh.link_body].rotation() * self.unit_axis[rt.joint]);
                let mut wc = Vector3::zeros();
                for &(j, dof) in &rt.carrier_chain {
                    let pj = &self.arm.joints[j];
                    wc += nv(*bodies[pj.link_body].rotation() * self.unit_axis[j]) * to_f64(v[dof]);
                }
                a1.dot(&wc)
            };
            let c0 = rt.axis_w.dot(&rt.carrier_w);
            let denom = rt.inertia + dt * rt.damping;
            let v_free =
                (rt.inertia * rt.theta_dot + rt.coupling * (c0 - c1) + dt * (rt.tau + rt.sigma))
                    / denom;
            let w = dt / denom;
            let fr = match (rt.friction.as_mut(), rt.eval.take()) {
                // LuGre from this step's last evaluation in `pre_step` (same start state).
                (Some((law, st)), Some(e0)) => {
                    let mono = monotone(&rt.slope, st, w);
                    let (tau, e) = lugre_refine(law, st, v_free, w, dt, rt.fric, e0, mono);
                    let (decelerating, peak_speed) = law.motion_phase(st, e.v.abs());
                    *st = FrictionState {
                        z: e.z,
                        peak_speed,
                        decelerating,
                    };
                    tau
                }
                (Some((law, st)), None) => {
                    let k = StepCoupling {
                        v_free,
                        v_mean_free: v_free,
                        w,
                        c: 1.0,
                        h: dt,
                    };
                    let res = law.implicit_step_refine(st, &k, rt.fric);
                    *st = res.state;
                    res.tau
                }
                (None, _) => 0.0,
            };
            rt.fric_before = rt.fric_last;
            rt.fric = fr;
            rt.fric_last = fr;
            rt.theta_dot = v_free - w * fr;
            rt.theta += dt * rt.theta_dot;
            self.friction[rt.joint] = fr;
        }
    }

    /// Joint friction torques (N·m) of the last step: the native friction step of the
    /// outside rotors, the LuGre rows' a + b q̇⁺ of rigid joints and, for Coulomb + viscous
    /// rigid joints, the dry-friction row's impulse / Δt + c_m q̇⁺.
    pub fn friction_torques(&self) -> &[f64] {
        &self.friction
    }

    /// Link and motor positions and velocities of every joint.
    pub fn measurement(&self, mj: &MultibodyJointSet, t: f64) -> Measurement {
        let mut m = Measurement {
            t,
            ..Default::default()
        };
        for j in 0..self.model.n_links() {
            let (q, th, qd, thd) = self.joint_state(mj, j);
            m.q_link.push(q);
            m.q_motor.push(th);
            m.v_link.push(qd);
            m.v_motor.push(thd);
        }
        m
    }

    /// The first joint whose state is not finite or beyond
    /// [`crate::dynamics::integrate::DIVERGENCE_LIMIT`], if any (allocation-free).
    pub fn diverged(&self, mj: &MultibodyJointSet) -> Option<usize> {
        let bad = |x: f64| !x.is_finite() || x.abs() > crate::dynamics::integrate::DIVERGENCE_LIMIT;
        (0..self.arm.joints.len()).find(|&j| {
            let (q, th, qd, thd) = self.joint_state(mj, j);
            bad(q) || bad(th) || bad(qd) || bad(thd)
        })
    }
}

/// A rapier physics world with one flexarm arm; steps at a fixed Δt.
pub struct RapierPlant {
    /// The rapier world (bodies, joints, colliders, pipeline), open for embedding extra
    /// objects.
    pub world: PhysicsWorld,
    /// The arm and its per-step driver.
    pub driver: ArmDriver,
    dt: f64,
    t: f64,
}

impl std::fmt::Debug for RapierPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierPlant")
            .field("robot", &self.driver.arm.robot)
            .field("dt", &self.dt)
            .field("t", &self.t)
            .finish()
    }
}

impl RapierPlant {
    /// A new world (gravity from the model) with the arm at the origin, stepping at `dt` s.
    pub fn new(model: &Model, dt: f64) -> Result<RapierPlant, RapierError> {
        let mut world = PhysicsWorld::new();
        let g = model.gravity;
        world.gravity = Vector::new(r(g.x), r(g.y), r(g.z));
        world.integration_parameters.dt = r(dt);
        world.integration_parameters.num_solver_iterations = 1;
        let mut driver = ArmDriver::insert(
            model,
            &Isometry3::identity(),
            &mut world.bodies,
            &mut world.multibody_joints,
        )?;
        driver.prepare_step_size(to_f64(world.integration_parameters.dt));
        Ok(RapierPlant {
            world,
            driver,
            dt,
            t: 0.0,
        })
    }

    /// Puts the arm in the state `m` (see [`ArmDriver::set_state`]); the time is unchanged.
    pub fn set_state(&mut self, m: &Measurement) {
        self.driver
            .set_state(&mut self.world.bodies, &mut self.world.multibody_joints, m);
    }

    fn step_once(&mut self) {
        self.driver.pre_step(
            &mut self.world.bodies,
            &mut self.world.multibody_joints,
            &self.world.integration_parameters,
        );
        self.world.step();
        self.driver.post_step(
            &mut self.world.bodies,
            &mut self.world.multibody_joints,
            &self.world.integration_parameters,
        );
        self.t += self.dt;
    }
}

impl Plant for RapierPlant {
    fn joint_names(&self) -> Vec<String> {
        self.driver
            .arm
            .joints
            .iter()
            .map(|j| j.name.clone())
            .collect()
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn measure(&mut self) -> Measurement {
        self.truth()
    }
    fn truth(&self) -> Measurement {
        self.driver
            .measurement(&self.world.multibody_joints, self.t)
    }
    fn apply(&mut self, tau: &[f64]) {
        self.driver.set_torques(tau);
    }
    fn applied(&self) -> Vec<f64> {
        self.driver.torques().to_vec()
    }
    fn friction_torques(&self) -> Vec<f64> {
        self.driver.friction_torques().to_vec()
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.dt).round().max(1.0) as usize;
        for _ in 0..steps {
            let t0 = self.t;
            self.step_once();
            if let Some(j) = self.driver.diverged(&self.world.multibody_joints) {
                return Err(Unstable {
                    t: t0,
                    joint: self.driver.arm.joints[j].name.clone(),
                    what: "rapier state diverged".into(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_size_elimination_is_the_dynamic_one_and_solves() {
        // Every fixed size against the general loop (bit for bit: the same operations), and
        // both against nalgebra's LU (residual-free to 1e-12 relative), on seeded random
        // diagonally weak systems (pivoting exercised).
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for (m, k) in [
            (2, 1),
            (2, 2),
            (4, 1),
            (4, 2),
            (4, 3),
            (6, 1),
            (6, 2),
            (6, 3),
            (6, 4),
            (8, 3),
        ] {
            for _ in 0..50 {
                let a: Vec<f64> = (0..m * m).map(|_| rng.random_range(-1.0..1.0)).collect();
                let b: Vec<f64> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
                let (mut a1, mut b1, mut a2, mut b2) = (a.clone(), b.clone(), a.clone(), b.clone());
                assert!(solve_in_place(&mut a1, m, &mut b1, k));
                assert!(solve_dyn(&mut a2, m, &mut b2, k));
                assert_eq!(b1, b2, "{m} × {k}");
                let lu = ::nalgebra::DMatrix::from_row_slice(m, m, &a).lu();
                let x = lu
                    .solve(&::nalgebra::DMatrix::from_row_slice(m, k, &b))
                    .unwrap();
                for i in 0..m {
                    for c in 0..k {
                        let e = (x[(i, c)] - b1[i * k + c]).abs() / (1.0 + x[(i, c)].abs());
                        assert!(e <= 1e-10, "{m} × {k}: {e:e}");
                    }
                }
            }
        }
        let mut singular = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!solve_in_place(&mut singular, 2, &mut [1.0, 1.0], 1));
    }

    #[test]
    fn bracket_free_newton_finds_the_native_root() {
        // The TRLFJ's gear laws at Δt = 1e-4 s with w = h/J: start states over the reachable
        // bristle range in both stiction phases, friction-free velocities through rest and
        // sliding both ways, warm starts from far off to near the root. Where the slope bound
        // proves r monotone (everywhere here), `lugre_native`'s bracket-free Newton returns
        // the native solver's root (`implicit_step_from`) to 1e-12 (1 + |τ|) (the two stop
        // at different iterates within their 1e-13 tolerances).
        let h = 1e-4;
        let mut worst: f64 = 0.0;
        for (name, j) in [("trlfj_shoulder", 0.011), ("trlfj_elbow", 0.0094)] {
            let law = FrictionLaw::new(crate::friction::preset(name).unwrap());
            let bound = law.lugre_slope_bound(h);
            let w = h / j;
            let sp = *law.spec();
            let zmax = sp.positive.coulomb.max(sp.positive.stiction) / sp.sigma0;
            let zmin = -sp.negative.coulomb.max(sp.negative.stiction) / sp.sigma0;
            for kz in 0..=10 {
                let z = zmin + (zmax - zmin) * kz as f64 / 10.0;
                for decelerating in [false, true] {
                    let st = FrictionState {
                        z,
                        peak_speed: 0.5,
                        decelerating,
                    };
                    assert!(monotone(&bound, &st, w), "{name} z {z}");
                    for v_free in [-3.0, -0.2, -0.01, -1e-5, 0.0, 1e-6, 0.003, 0.05, 0.3, 10.0] {
                        let k = StepCoupling {
                            v_free,
                            v_mean_free: v_free,
                            w,
                            c: 1.0,
                            h,
                        };
                        let native = law.implicit_step_from(&st, &k, 0.0).tau;
                        for guess in [native, native + 1e-6, native - 0.3, 0.0, 5.0, -5.0] {
                            let (tau, e) = lugre_native(&law, &st, v_free, w, h, guess, true);
                            worst = worst.max((tau - native).abs() / (1.0 + native.abs()));
                            // A root (1e-13 (1 + |τ|) on the bracket-free path; the
                            // native fallback's tolerance is relative to |F(v_free)|).
                            assert!((tau - e.f).abs() <= 1e-11 * (1.0 + tau.abs()));
                            assert_eq!(e.v, v_free - w * tau);
                        }
                    }
                }
            }
        }
        println!("worst |τ − τ_native| / (1 + |τ|) = {worst:.1e}");
        assert!(worst <= 1e-12, "{worst:e}");
    }
}
