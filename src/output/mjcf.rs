//! Export of a flexarm arm as a MuJoCo model (MJCF XML) that MuJoCo integrates to the same
//! motion as flexarm's `reduced` and `full` rotor couplings (thesis ch.2 eq.3, the elastic
//! joint of Spong 1987 and its geared-rotor extension).
//!
//! Construction (MuJoCo has no scaled joint, no massless moving body and no body whose inertia
//! violates the triangle inequality, so each rotor is rebuilt from parts with the same kinetic
//! energy):
//!
//! * **Link bodies** are nested `<body>` elements with the URDF joint as a `hinge` / `slide`
//!   named after it and the body inertia as `fullinertia` at its centre of mass.
//! * **Compliant joint, `full` coupling**: a rotor body `rotor.J` on the stator-carrying link
//!   (the joint's parent) at the joint origin, spinning about the joint axis with the rotor-side
//!   angle φ = N θ (hinge `rotor.J`), inertia J_r = J / N² about the axis. MuJoCo needs a
//!   transverse inertia J_t = J_r / 2 and a mass (10⁻⁹ kg); both are taken off the carrier at
//!   the same point, so the carrier + rotor pair has flexarm's energy
//!   ½ J_r (a·ω_c + N θ̇)² exactly. Where the carrier only ever turns about axes parallel to the
//!   rotor axis, the transverse inertia never moves and is left on the rotor.
//! * **Compliant joint, `reduced` coupling**: the rotor body hangs from the world (no coupling
//!   to the carrier), hinge `rotor.J` with the link-side angle θ itself, inertia J.
//! * **The spring** k (θ − q) + d (θ̇ − q̇) is a fixed tendon `spring.J` of length q − θ driven
//!   by a zero-gain `general` actuator `spring.J` with affine bias −k L − d L̇, so the sensor
//!   `tau_spring.J` (its `actuatorfrc`) is the spring torque on the link.
//! * **Rigid joint with a rotor**: `reduced` adds J as `armature`; `full` puts the axial inertia
//!   J / N on the driven link, J − J / N as armature and takes J_r (N − 1) off the carrier's
//!   inertia about the axis (the same ½ J_r (a·ω_c + N q̇)²).
//! * **Actuators** named after the URDF joints: `motor` with `ctrl` the link-side torque τ
//!   (gear 1/N on φ). **Sensors** `q.J`, `theta.J` (link-side motor angle; q for a rigid
//!   joint) and `tau_spring.J`.
//! * URDF damping and Coulomb + viscous friction become `damping` / `frictionloss` on the
//!   actuated coordinate (scaled by 1/N² and 1/N on φ).
//!
//! Everything that is not exported exactly is listed in [`MjcfExport::notes`].

use crate::dynamics::{Integrator, RotorCoupling};
use crate::friction::{FrictionKind, FrictionSpec};
use crate::model::{JointKind, Model};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::fmt::Write as _;

/// Mass given to each rotor body, kg (MuJoCo rejects massless moving bodies); taken off the
/// carrier link at the same point.
pub const ROTOR_MASS_KG: f64 = 1e-9;

/// What to export besides the robot.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Rotor coupling to reproduce (`thesis` is exported as `full` with N = 1).
    pub coupling: RotorCoupling,
    /// Integration step, s.
    pub dt: f64,
    /// Integrator (RK4 → MuJoCo `RK4`; semi-implicit Euler → `Euler` without implicit damping).
    pub integrator: Integrator,
    /// Friction of each joint on its actuated coordinate (`None`: frictionless).
    pub friction: Vec<Option<FrictionSpec>>,
    /// Initial generalized positions x = [q; θ] (flexarm order), rad or m.
    pub x0: Vec<f64>,
    /// Initial generalized velocities, rad/s or m/s.
    pub v0: Vec<f64>,
    /// Saturate `ctrl` at the URDF effort limits (`ctrlrange`).
    pub effort_limits: bool,
}

impl ExportOptions {
    /// Defaults for a bare URDF: `full` coupling, RK4 at 1e-4 s, URDF friction, at rest at 0.
    pub fn for_model(model: &Model) -> ExportOptions {
        ExportOptions {
            coupling: RotorCoupling::Full,
            dt: 1e-4,
            integrator: Integrator::Rk4,
            friction: model
                .joints
                .iter()
                .map(|j| {
                    j.friction.or_else(|| {
                        (j.coulomb_friction > 0.0)
                            .then(|| FrictionSpec::coulomb_viscous(j.coulomb_friction, 0.0))
                    })
                })
                .collect(),
            x0: vec![0.0; model.n_dof()],
            v0: vec![0.0; model.n_dof()],
            effort_limits: true,
        }
    }
}

/// An exported model.
#[derive(Debug, Clone)]
pub struct MjcfExport {
    /// The MJCF document.
    pub xml: String,
    /// One line per property that MuJoCo does not reproduce exactly.
    pub notes: Vec<String>,
}

/// Error of an export.
#[derive(Debug, thiserror::Error)]
#[error("cannot export robot '{robot}' to MJCF: {message}")]
pub struct MjcfError {
    /// Robot name.
    pub robot: String,
    /// What is wrong.
    pub message: String,
}

/// Inertia about the body-frame origin: mass, first moment m c, rotational inertia I_o.
#[derive(Debug, Clone, Copy)]
struct OriginInertia {
    m: f64,
    h: Vector3<f64>,
    io: Matrix3<f64>,
}

fn skew_sq(p: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() * p.dot(p) - p * p.transpose()
}

impl OriginInertia {
    fn from(i: &crate::model::Inertia) -> OriginInertia {
        OriginInertia {
            m: i.mass,
            h: i.com * i.mass,
            io: i.inertia_origin(),
        }
    }
    /// Adds a point mass `m` at `p` with rotational inertia `i_c` about `p` (negative to take
    /// it off).
    fn add(&mut self, m: f64, p: &Vector3<f64>, i_c: &Matrix3<f64>) {
        self.m += m;
        self.h += p * m;
        self.io += i_c + skew_sq(p) * m;
    }
    /// Centre of mass and inertia about it.
    fn com_form(&self) -> (Vector3<f64>, Matrix3<f64>) {
        let c = if self.m > 0.0 {
            self.h / self.m
        } else {
            Vector3::zeros()
        };
        (c, self.io - skew_sq(&c) * self.m)
    }
    /// True when MuJoCo accepts it for a moving body: positive mass, positive principal
    /// inertias satisfying the triangle inequality.
    fn valid(&self) -> bool {
        self.valid_by(-1e-12)
    }
    /// [`valid`](Self::valid) with the triangle inequality held by a relative `margin` of the
    /// inertia's trace (negative: a tolerance). MuJoCo's own eigen decomposition of what we
    /// write rejects an inertia that sits exactly on the limit (A + B = C), so a link whose
    /// extra transverse inertia costs nothing is filled up to a positive margin.
    fn valid_by(&self, margin: f64) -> bool {
        if self.m <= 1e-12 {
            return false;
        }
        let (_, ic) = self.com_form();
        let e = SymmetricEigen::new(ic).eigenvalues;
        let (a, b, c) = (e[0], e[1], e[2]);
        let m = margin * (a.abs() + b.abs() + c.abs());
        a > 1e-15 && b > 1e-15 && c > 1e-15 && a + b >= c + m && a + c >= b + m && b + c >= a + m
    }
}

/// Relative margin (of the inertia's trace) by which the triangle inequality of a filled
/// single-axis link's inertia must hold ([`OriginInertia::valid_by`]).
const FILL_MARGIN: f64 = 1e-9;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A number, shortest round-trip form.
fn n(x: f64) -> String {
    let x = if x == 0.0 { 0.0 } else { x };
    format!("{x:?}")
}

fn v3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", n(v.x), n(v.y), n(v.z))
}

fn quat(q: &nalgebra::UnitQuaternion<f64>) -> String {
    format!("{} {} {} {}", n(q.w), n(q.i), n(q.j), n(q.k))
}

fn full_inertia(i: &Matrix3<f64>) -> String {
    format!(
        "{} {} {} {} {} {}",
        n(i[(0, 0)]),
        n(i[(1, 1)]),
        n(i[(2, 2)]),
        n(i[(0, 1)]),
        n(i[(0, 2)]),
        n(i[(1, 2)])
    )
}

/// True when body `b` (or the base for `None`) only ever turns about axes parallel to `dir`
/// (unit, base frame at q = 0): every revolute joint from the base to it has that axis.
fn turns_only_about(model: &Model, b: Option<usize>, dir: &Vector3<f64>) -> bool {
    let poses = model.body_poses(&vec![0.0; model.n_links()]);
    let mut cur = b;
    while let Some(i) = cur {
        let j = &model.joints[i];
        if j.kind == JointKind::Revolute {
            let a = poses[i].rotation * j.axis.into_inner();
            if a.cross(dir).norm() > 1e-12 {
                return false;
            }
        }
        cur = j.parent;
    }
    true
}

/// True when the point `p` (body `b` frame) never moves: every joint from the base to `b` is
/// revolute with its axis through that point.
fn fixed_point(model: &Model, b: Option<usize>, p: &Vector3<f64>) -> bool {
    let poses = model.body_poses(&vec![0.0; model.n_links()]);
    let Some(b) = b else { return true };
    let pw = poses[b] * nalgebra::Point3::from(*p);
    let mut cur = Some(b);
    while let Some(i) = cur {
        let j = &model.joints[i];
        if j.kind != JointKind::Revolute {
            return false;
        }
        let a = poses[i].rotation * j.axis.into_inner();
        let r = pw.coords - poses[i].translation.vector;
        if a.cross(&r).norm() > 1e-12 {
            return false;
        }
        cur = j.parent;
    }
    true
}

/// Adds the massless rotational inertia `d` (carrier frame) to body `c`, keeping it physical:
/// directly when possible, else by moving the part α (I − a_c a_cᵀ) that does not notice the
/// carrier's own joint angle (a_c its axis) onto the carrier's parent, where the kinetic energy
/// is the same. Returns false when neither works.
fn add_rotational(
    model: &Model,
    inertia: &mut [OriginInertia],
    c: usize,
    d: &Matrix3<f64>,
) -> bool {
    let mut trial = inertia[c];
    trial.add(0.0, &Vector3::zeros(), d);
    if trial.valid() {
        inertia[c] = trial;
        return true;
    }
    let jc = &model.joints[c];
    let (Some(g), JointKind::Revolute) = (jc.parent, jc.kind) else {
        return false;
    };
    let ac = jc.axis.into_inner();
    let perp = Matrix3::identity() - ac * ac.transpose();
    let rot = jc.origin.rotation.to_rotation_matrix();
    let scale = d.norm();
    for k in 1..=40 {
        for sign in [-1.0, 1.0] {
            let alpha = sign * scale * k as f64 / 20.0;
            let mut tc = inertia[c];
            tc.add(0.0, &Vector3::zeros(), &(d - perp * alpha));
            let mut tg = inertia[g];
            tg.add(
                0.0,
                &Vector3::zeros(),
                &(rot.matrix() * perp * rot.matrix().transpose() * alpha),
            );
            if tc.valid() && tg.valid() {
                inertia[c] = tc;
                inertia[g] = tg;
                return true;
            }
        }
    }
    false
}

/// Per-joint construction facts.
struct JointPlan {
    /// Gear ratio used for the rotor hinge (1 for `reduced`, N for `full`).
    gear: f64,
    /// Rotor body: carried by the parent (full) or the world (reduced).
    rotor_on_parent: bool,
    /// Rotor inertia tensor in the joint frame and mass.
    rotor_inertia: Matrix3<f64>,
    /// Armature on the link joint.
    armature: f64,
    /// Damping / frictionloss on the actuated coordinate (the rotor hinge or the link joint).
    damping: f64,
    frictionloss: f64,
}

/// Exports `model` as MJCF.
pub fn export(model: &Model, opts: &ExportOptions) -> Result<MjcfExport, MjcfError> {
    let err = |m: String| MjcfError {
        robot: model.name.clone(),
        message: m,
    };
    let nl = model.n_links();
    if opts.x0.len() != model.n_dof() || opts.v0.len() != model.n_dof() {
        return Err(err(format!(
            "initial state has {} positions and {} velocities, the model {} coordinates",
            opts.x0.len(),
            opts.v0.len(),
            model.n_dof()
        )));
    }
    if !(opts.dt.is_finite() && opts.dt > 0.0) {
        return Err(err(format!("timestep {} s is not positive", opts.dt)));
    }
    let mut notes = Vec::new();
    let full = match opts.coupling {
        RotorCoupling::Reduced => false,
        RotorCoupling::Full => true,
        RotorCoupling::Thesis => {
            notes.push(
                "rotor coupling `thesis`: exported as the `full` construction with every gear \
                 ratio N = 1 (the thesis' H-matrix form in absolute angles is that model)"
                    .to_string(),
            );
            true
        }
    };
    if model.has_flexible_links() {
        let names: Vec<&str> = (0..nl)
            .filter(|&i| model.flexible_link(i).is_some())
            .map(|i| model.bodies[i].link.as_str())
            .collect();
        notes.push(format!(
            "flexible links {} exported rigid (their rigid shadow: the beam as a rigid rod); \
             the assumed-modes bending has no counterpart in this export",
            names.join(", ")
        ));
    }
    let mut inertia: Vec<OriginInertia> = model
        .bodies
        .iter()
        .map(|b| OriginInertia::from(&b.inertia))
        .collect();
    let poses_0 = model.body_poses(&vec![0.0; nl]);
    for (i, b) in inertia.iter_mut().enumerate() {
        if b.m <= 1e-12 && fixed_point(model, Some(i), &Vector3::zeros()) {
            // A massless link turning about a fixed axis: a point mass on that axis never
            // moves, so MuJoCo's minimum mass costs nothing there.
            b.add(ROTOR_MASS_KG, &Vector3::zeros(), &Matrix3::zeros());
        }
        // A link that only ever turns about one direction d (a planar chain) never feels its
        // inertia across d: fill in what MuJoCo needs there (e.g. a rod's zero moment about
        // its own axis).
        let j = &model.joints[i];
        let d = poses_0[i].rotation * j.axis.into_inner();
        if !b.valid_by(FILL_MARGIN) && b.m > 1e-12 && turns_only_about(model, Some(i), &d) {
            let db = j.axis.into_inner();
            let perp = Matrix3::identity() - db * db.transpose();
            let scale = b.io.norm().max(1e-12);
            // Fill to the margin where adding across d can reach it; where it cannot (a rod
            // about its own axis keeps A + B = C whatever is added across d), to the limit,
            // which MuJoCo then accepts as written.
            'fill: for margin in [FILL_MARGIN, -1e-12] {
                let mut alpha = 1e-9 * scale;
                while alpha <= scale {
                    let mut t = *b;
                    t.add(0.0, &Vector3::zeros(), &(perp * alpha));
                    if t.valid_by(margin) {
                        *b = t;
                        break 'fill;
                    }
                    alpha *= 10.0;
                }
            }
        }
    }
    let mut plans = Vec::with_capacity(nl);
    for (i, j) in model.joints.iter().enumerate() {
        let a = j.axis.into_inner();
        let jl = j.rotor_inertia();
        let gear_true = j.rotor.map_or(1.0, |r| r.gear_ratio);
        let gear = if !full || opts.coupling == RotorCoupling::Thesis {
            1.0
        } else {
            gear_true
        };
        let mut plan = JointPlan {
            gear,
            rotor_on_parent: full,
            rotor_inertia: Matrix3::zeros(),
            armature: 0.0,
            damping: j.damping,
            frictionloss: 0.0,
        };
        // Friction on the actuated coordinate (link side), then scaled onto φ.
        if let Some(f) = opts.friction.get(i).copied().flatten() {
            let (tc, cm) = friction_levels(&f, &j.name, &mut notes);
            plan.damping += cm;
            plan.frictionloss = tc;
        }
        let carrier_dir = j
            .parent
            .map(|p| model.body_poses(&vec![0.0; nl])[p].rotation * (j.origin.rotation * a));
        if j.is_compliant() {
            if jl <= 0.0 {
                return Err(err(format!(
                    "compliant joint '{}' has no rotor inertia: its motor coordinate has no \
                     mass in MuJoCo",
                    j.name
                )));
            }
            let jr = jl / (gear * gear);
            // MuJoCo needs A + B ≥ C: transverse inertia J_r / 2.
            let jt = jr / 2.0;
            plan.rotor_inertia = Matrix3::identity() * jt + a * a.transpose() * (jr - jt);
            plan.damping /= gear * gear;
            plan.frictionloss /= gear;
            if full && let Some(p) = j.parent {
                let pos = j.origin.translation.vector;
                let ac = j.origin.rotation * a;
                let transverse = (Matrix3::identity() - ac * ac.transpose()) * jt;
                let parallel = turns_only_about(model, Some(p), &carrier_dir.unwrap());
                let mut ok = true;
                if !fixed_point(model, Some(p), &pos) {
                    let mut trial = inertia[p];
                    trial.add(-ROTOR_MASS_KG, &pos, &Matrix3::zeros());
                    ok = trial.valid();
                    if ok {
                        inertia[p] = trial;
                    } else {
                        notes.push(format!(
                            "joint '{}': the rotor body's {} kg could not be taken off link '{}'",
                            j.name,
                            n(ROTOR_MASS_KG),
                            model.bodies[p].link
                        ));
                    }
                }
                if ok && !parallel && !add_rotational(model, &mut inertia, p, &(-transverse)) {
                    notes.push(format!(
                        "joint '{}': the rotor body's transverse inertia {} kg·m² (MuJoCo needs \
                         one) could not be taken off link '{}' (its inertia would not be \
                         physical): the carrier is heavier by that much about axes across the \
                         rotor axis",
                        j.name,
                        n(jt),
                        model.bodies[p].link
                    ));
                }
            }
        } else if jl > 0.0 {
            if !full {
                plan.armature = jl;
            } else if j.kind == JointKind::Prismatic {
                plan.armature = jl;
                notes.push(format!(
                    "joint '{}': the geared rotor of a rigid prismatic joint is exported as \
                     armature J (its coupling to the carrier's rotation is left out)",
                    j.name
                ));
            } else {
                let jr = jl / (gear * gear);
                let x = jr * gear;
                let y = jr * (gear - 1.0);
                let mut trial = inertia.clone();
                let mut ok = add_rotational(model, &mut trial, i, &(a * a.transpose() * x));
                if let Some(p) = j.parent
                    && ok
                    && y > 0.0
                {
                    let ac = j.origin.rotation * a;
                    ok = add_rotational(model, &mut trial, p, &(-(ac * ac.transpose()) * y));
                }
                if ok {
                    inertia = trial;
                    plan.armature = jl - x;
                } else {
                    plan.armature = jl;
                    notes.push(format!(
                        "joint '{}': its rigid geared rotor is exported as armature J = {} kg·m²: \
                         the rotor–carrier coupling J/N = {} kg·m² and the rotor's gyroscopic \
                         terms are left out (the exact construction needs more inertia than the \
                         links around it have to give up)",
                        j.name,
                        n(jl),
                        n(x)
                    ));
                }
            }
        }
        plans.push(plan);
    }
    for (i, b) in inertia.iter().enumerate() {
        if !b.valid() {
            return Err(err(format!(
                "link '{}' has a mass or inertia MuJoCo rejects for a moving body (mass {} kg; \
                 it needs positive principal inertias satisfying A + B ≥ C)",
                model.bodies[i].link,
                n(b.m)
            )));
        }
    }

    // ---- XML ----
    let mut x = String::new();
    let _ = writeln!(
        x,
        "<mujoco model=\"{}\">\n  <!-- written by flexarm: the `{}` rotor coupling; see the \
         export notes flexarm printed -->",
        esc(&model.name),
        opts.coupling.name()
    );
    let _ = writeln!(
        x,
        "  <compiler angle=\"radian\" autolimits=\"true\"/>\n  <option timestep=\"{}\" \
         integrator=\"{}\" gravity=\"{}\">\n    <flag contact=\"disable\" \
         eulerdamp=\"disable\"/>\n  </option>",
        n(opts.dt),
        match opts.integrator {
            Integrator::Rk4 => "RK4",
            Integrator::SemiImplicitEuler => "Euler",
        },
        v3(&model.gravity)
    );
    let _ = writeln!(
        x,
        "  <default>\n    <geom contype=\"0\" conaffinity=\"0\" group=\"1\" \
         rgba=\"0.6 0.6 0.7 1\"/>\n  </default>"
    );
    x.push_str("  <worldbody>\n");
    // Sites of the URDF frames on the base.
    for f in model.frames.iter().filter(|f| f.body.is_none()) {
        let _ = writeln!(
            x,
            "    <site name=\"{}\" pos=\"{}\" quat=\"{}\"/>",
            esc(&f.name),
            v3(&f.offset.translation.vector),
            quat(&f.offset.rotation)
        );
    }
    let poses0 = model.body_poses(&vec![0.0; nl]);
    // Reduced rotors hang from the world at the joint's pose at q = 0.
    for (i, j) in model.joints.iter().enumerate() {
        if j.is_compliant() && !plans[i].rotor_on_parent {
            let pose = j
                .parent
                .map_or(nalgebra::Isometry3::identity(), |p| poses0[p])
                * j.origin;
            write_rotor(&mut x, 2, j, &plans[i], &pose);
        }
    }
    write_children(&mut x, model, None, 2, &inertia, &plans);
    x.push_str("  </worldbody>\n");

    // Tendons.
    let compliant: Vec<usize> = (0..nl)
        .filter(|&i| model.joints[i].is_compliant())
        .collect();
    if !compliant.is_empty() {
        x.push_str("  <tendon>\n");
        for &i in &compliant {
            let j = &model.joints[i];
            let g = plans[i].gear;
            let _ = writeln!(
                x,
                "    <fixed name=\"spring.{0}\">\n      <joint joint=\"{0}\" coef=\"1\"/>\n      \
                 <joint joint=\"rotor.{0}\" coef=\"{1}\"/>\n    </fixed>",
                esc(&j.name),
                n(-1.0 / g)
            );
            let _ = writeln!(
                x,
                "    <fixed name=\"theta.{0}\">\n      <joint joint=\"rotor.{0}\" \
                 coef=\"{1}\"/>\n    </fixed>",
                esc(&j.name),
                n(1.0 / g)
            );
        }
        x.push_str("  </tendon>\n");
    }

    // Actuators: the motors (ctrl = link-side τ) first, then the springs.
    x.push_str("  <actuator>\n");
    for (i, j) in model.joints.iter().enumerate() {
        let (target, gear) = if j.is_compliant() {
            (format!("rotor.{}", j.name), 1.0 / plans[i].gear)
        } else {
            (j.name.clone(), 1.0)
        };
        let range = match j.limits {
            Some(l) if opts.effort_limits && l.effort.is_finite() && l.effort > 0.0 => {
                format!(" ctrlrange=\"{} {}\"", n(-l.effort), n(l.effort))
            }
            _ => String::new(),
        };
        let _ = writeln!(
            x,
            "    <motor name=\"{}\" joint=\"{}\" gear=\"{}\"{range}/>",
            esc(&j.name),
            esc(&target),
            n(gear)
        );
    }
    for &i in &compliant {
        let j = &model.joints[i];
        let c = j.compliance.expect("compliant");
        let _ = writeln!(
            x,
            "    <general name=\"spring.{0}\" tendon=\"spring.{0}\" gainprm=\"0\" \
             biastype=\"affine\" biasprm=\"0 {1} {2}\"/>",
            esc(&j.name),
            n(-c.stiffness),
            n(-c.damping)
        );
    }
    x.push_str("  </actuator>\n");

    // Sensors.
    x.push_str("  <sensor>\n");
    for j in &model.joints {
        let name = esc(&j.name);
        let _ = writeln!(x, "    <jointpos name=\"q.{name}\" joint=\"{name}\"/>");
        if j.is_compliant() {
            let _ = writeln!(
                x,
                "    <tendonpos name=\"theta.{name}\" tendon=\"theta.{name}\"/>\n    \
                 <actuatorfrc name=\"tau_spring.{name}\" actuator=\"spring.{name}\"/>"
            );
        } else {
            let _ = writeln!(x, "    <jointpos name=\"theta.{name}\" joint=\"{name}\"/>");
        }
    }
    x.push_str("  </sensor>\n");

    // Keyframe: qpos / qvel in MuJoCo's order (depth-first over the bodies written above).
    let order = dof_order(model, &plans);
    let mut qpos = Vec::new();
    let mut qvel = Vec::new();
    for d in &order {
        let (xi, scale) = match *d {
            Dof::Link(i) => (i, 1.0),
            Dof::Rotor(i) => (
                nl + model.motor_of_joint(i).expect("compliant"),
                plans[i].gear,
            ),
        };
        qpos.push(n(opts.x0[xi] * scale));
        qvel.push(n(opts.v0[xi] * scale));
    }
    let _ = writeln!(
        x,
        "  <keyframe>\n    <key name=\"initial\" time=\"0\" qpos=\"{}\" qvel=\"{}\"/>\n  \
         </keyframe>",
        qpos.join(" "),
        qvel.join(" ")
    );
    x.push_str("</mujoco>\n");
    Ok(MjcfExport { xml: x, notes })
}

/// Coulomb level and viscous coefficient MuJoCo gets for a friction law (link side), noting
/// what is lost.
fn friction_levels(f: &FrictionSpec, joint: &str, notes: &mut Vec<String>) -> (f64, f64) {
    let (p, q) = (f.positive, f.negative);
    let tc = 0.5 * (p.coulomb + q.coulomb);
    let cm = 0.5 * (p.viscous + q.viscous);
    let asym = p.coulomb != q.coulomb || p.viscous != q.viscous || p.stiction != q.stiction;
    let what = match f.kind {
        FrictionKind::CoulombViscous => None,
        FrictionKind::Stribeck => Some("the Stribeck map"),
        FrictionKind::Lugre => Some("LuGre"),
    };
    if let Some(w) = what {
        notes.push(format!(
            "joint '{joint}': {w} friction exported as Coulomb τ_c = {} N·m (frictionloss) + \
             viscous {} N·m·s/rad (damping): the stiction peak τ_s = {} N·m, the Stribeck \
             velocity and {}are left out",
            n(tc),
            n(cm),
            n(0.5 * (p.stiction + q.stiction)),
            if f.kind == FrictionKind::Lugre {
                "the bristle dynamics (σ0, σ1) "
            } else {
                ""
            }
        ));
    }
    if asym {
        notes.push(format!(
            "joint '{joint}': asymmetric friction exported with the mean of its v > 0 and v < 0 \
             levels"
        ));
    }
    if f.stiction_end.is_some() {
        notes.push(format!(
            "joint '{joint}': the start/end stiction difference is left out"
        ));
    }
    if tc > 0.0 {
        notes.push(format!(
            "joint '{joint}': dry friction is MuJoCo's frictionloss, a soft constraint (slight \
             creep below τ_c, set by solreffriction), not flexarm's implicit set-valued law"
        ));
    }
    (tc, cm)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Dof {
    Link(usize),
    Rotor(usize),
}

/// Degrees of freedom in the order MuJoCo numbers them for the document [`export`] writes.
fn dof_order(model: &Model, plans: &[JointPlan]) -> Vec<Dof> {
    let mut out = Vec::new();
    for (i, j) in model.joints.iter().enumerate() {
        if j.is_compliant() && !plans[i].rotor_on_parent {
            out.push(Dof::Rotor(i));
        }
    }
    fn walk(model: &Model, parent: Option<usize>, plans: &[JointPlan], out: &mut Vec<Dof>) {
        // Rotors carried by `parent` come first (they are written before its child links).
        for c in model.children(parent) {
            if model.joints[c].is_compliant() && plans[c].rotor_on_parent {
                out.push(Dof::Rotor(c));
            }
        }
        for c in model.children(parent) {
            out.push(Dof::Link(c));
            walk(model, Some(c), plans, out);
        }
    }
    walk(model, None, plans, &mut out);
    out
}

fn write_rotor(
    x: &mut String,
    depth: usize,
    j: &crate::model::Joint,
    plan: &JointPlan,
    pose: &nalgebra::Isometry3<f64>,
) {
    let pad = "  ".repeat(depth);
    let a = j.axis.into_inner();
    let _ = writeln!(
        x,
        "{pad}<body name=\"rotor.{0}\" pos=\"{1}\" quat=\"{2}\">\n{pad}  <joint \
         name=\"rotor.{0}\" type=\"hinge\" axis=\"{3}\" damping=\"{4}\" \
         frictionloss=\"{5}\"/>\n{pad}  <inertial pos=\"0 0 0\" mass=\"{6}\" \
         fullinertia=\"{7}\"/>",
        esc(&j.name),
        v3(&pose.translation.vector),
        quat(&pose.rotation),
        v3(&a),
        n(plan.damping),
        n(plan.frictionloss),
        n(ROTOR_MASS_KG),
        full_inertia(&plan.rotor_inertia)
    );
    let r = plan.rotor_inertia[(0, 0)].max(plan.rotor_inertia[(2, 2)]);
    let radius = (2.0 * r.sqrt()).clamp(0.005, 0.05);
    let _ = writeln!(
        x,
        "{pad}  <geom type=\"cylinder\" fromto=\"{} {}\" size=\"{}\" mass=\"0\" \
         rgba=\"0.8 0.4 0.1 1\"/>\n{pad}</body>",
        v3(&(-a * radius * 0.5)),
        v3(&(a * radius * 0.5)),
        n(radius)
    );
}

fn write_children(
    x: &mut String,
    model: &Model,
    parent: Option<usize>,
    depth: usize,
    inertia: &[OriginInertia],
    plans: &[JointPlan],
) {
    let pad = "  ".repeat(depth);
    for c in model.children(parent) {
        let j = &model.joints[c];
        if j.is_compliant() && plans[c].rotor_on_parent {
            write_rotor(x, depth, j, &plans[c], &j.origin);
        }
    }
    for c in model.children(parent) {
        let j = &model.joints[c];
        let b = &model.bodies[c];
        let _ = writeln!(
            x,
            "{pad}<body name=\"{}\" pos=\"{}\" quat=\"{}\">",
            esc(&b.link),
            v3(&j.origin.translation.vector),
            quat(&j.origin.rotation)
        );
        let (act_damp, act_fric) = if j.is_compliant() {
            (0.0, 0.0)
        } else {
            (plans[c].damping, plans[c].frictionloss)
        };
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"{}\" type=\"{}\" axis=\"{}\" limited=\"false\" \
             armature=\"{}\" damping=\"{}\" frictionloss=\"{}\"/>",
            esc(&j.name),
            match j.kind {
                JointKind::Revolute => "hinge",
                JointKind::Prismatic => "slide",
            },
            v3(&j.axis.into_inner()),
            n(plans[c].armature),
            n(act_damp),
            n(act_fric)
        );
        let (com, ic) = inertia[c].com_form();
        let _ = writeln!(
            x,
            "{pad}  <inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{}\"/>",
            v3(&com),
            n(inertia[c].m),
            full_inertia(&ic)
        );
        // Drawing: the URDF collision primitives, else a capsule to each child joint.
        let mut drew = false;
        for col in &b.collisions {
            let (ty, size) = match col.shape {
                crate::model::Shape::Box { size } => (
                    "box",
                    format!(
                        "{} {} {}",
                        n(size[0] / 2.0),
                        n(size[1] / 2.0),
                        n(size[2] / 2.0)
                    ),
                ),
                crate::model::Shape::Cylinder { radius, length } => {
                    ("cylinder", format!("{} {}", n(radius), n(length / 2.0)))
                }
                crate::model::Shape::Capsule { radius, length } => {
                    ("capsule", format!("{} {}", n(radius), n(length / 2.0)))
                }
                crate::model::Shape::Sphere { radius } => ("sphere", n(radius)),
            };
            drew = true;
            let _ = writeln!(
                x,
                "{pad}  <geom type=\"{ty}\" size=\"{size}\" pos=\"{}\" quat=\"{}\" mass=\"0\"/>",
                v3(&col.origin.translation.vector),
                quat(&col.origin.rotation)
            );
        }
        if !drew {
            for k in model.children(Some(c)) {
                let p = model.joints[k].origin.translation.vector;
                if p.norm() > 1e-9 {
                    let _ = writeln!(
                        x,
                        "{pad}  <geom type=\"capsule\" fromto=\"0 0 0 {}\" size=\"{}\" \
                         mass=\"0\"/>",
                        v3(&p),
                        n((0.03 * p.norm()).clamp(0.003, 0.03))
                    );
                }
            }
        }
        for f in model.frames.iter().filter(|f| f.body == Some(c)) {
            let _ = writeln!(
                x,
                "{pad}  <site name=\"{}\" pos=\"{}\" quat=\"{}\"/>",
                esc(&f.name),
                v3(&f.offset.translation.vector),
                quat(&f.offset.rotation)
            );
        }
        write_children(x, model, Some(c), depth + 1, inertia, plans);
        let _ = writeln!(x, "{pad}</body>");
    }
}

/// Exports a scenario's plant (its `[plant.robot]` changes, true friction, gravity, step,
/// integrator, rotor coupling and `[initial]` state).
pub fn export_scenario(sc: &crate::scenario::Scenario) -> Result<MjcfExport, MjcfError> {
    let model = &sc.plant_model;
    let sim = crate::scenario::runner::build_simulator(sc);
    let st = crate::scenario::runner::initial_state(sc, &sim);
    let nd = model.n_dof();
    let opts = ExportOptions {
        coupling: sc.spec.simulation.rotor_coupling,
        dt: sc.spec.simulation.dt,
        integrator: crate::scenario::checks::integrator_of(sc),
        friction: (0..model.n_links()).map(|j| sc.true_friction(j)).collect(),
        x0: st.x.iter().take(nd).copied().collect(),
        v0: st.v.iter().take(nd).copied().collect(),
        effort_limits: sc.spec.plant.urdf_effort_limits,
    };
    let mut out = export(model, &opts)?;
    let spec = &sc.spec;
    if !matches!(
        spec.controller,
        crate::scenario::spec::ControllerSpec::OpenLoop { .. }
    ) {
        out.notes.push(
            "the controller is not exported: MuJoCo's ctrl takes the link-side motor torques"
                .to_string(),
        );
    } else {
        out.notes.push(
            "the open-loop torque signals are not exported: set ctrl (link-side N·m) from them"
                .to_string(),
        );
    }
    let p = &spec.plant;
    let mut plant = Vec::new();
    if p.control_rate_hz.is_some() {
        plant.push("control rate");
    }
    if p.encoder_resolution_rad.is_some() {
        plant.push("encoder quantization");
    }
    if p.velocity_filter_hz.is_some() || p.velocity_observer_hz.is_some() {
        plant.push("velocity filter/observer");
    }
    if !p.current_limit_a.is_empty() {
        plant.push("current limits");
    }
    if !plant.is_empty() {
        out.notes.push(format!(
            "the realistic plant's {} are not exported (they act on the controller's side)",
            plant.join(", ")
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(xml: &str) -> roxmltree::Document<'_> {
        roxmltree::Document::parse(xml).expect("well-formed XML")
    }

    fn names<'a>(d: &'a roxmltree::Document<'a>, tag: &str) -> Vec<&'a str> {
        d.descendants()
            .filter(|n| n.has_tag_name(tag))
            .filter_map(|n| n.attribute("name"))
            .collect()
    }

    fn appii() -> Model {
        crate::model::urdf::load_str(crate::scenario::BUILTIN_URDF, "trlfj_appII.urdf").unwrap()
    }

    #[test]
    fn appii_full_structure() {
        let m = appii();
        let e = export(&m, &ExportOptions::for_model(&m)).unwrap();
        let d = doc(&e.xml);
        assert_eq!(
            names(&d, "body"),
            ["rotor.shoulder", "link1", "rotor.elbow", "link2"]
        );
        assert_eq!(
            names(&d, "joint").len(),
            4,
            "the tendons' joint references have no name"
        );
        let hinges: Vec<_> = d
            .descendants()
            .filter(|n| n.has_tag_name("joint") && n.attribute("type").is_some())
            .filter_map(|n| n.attribute("name"))
            .collect();
        assert_eq!(
            hinges,
            ["rotor.shoulder", "shoulder", "rotor.elbow", "elbow"]
        );
        assert_eq!(
            names(&d, "fixed"),
            [
                "spring.shoulder",
                "theta.shoulder",
                "spring.elbow",
                "theta.elbow"
            ]
        );
        assert_eq!(names(&d, "motor"), ["shoulder", "elbow"]);
        assert_eq!(names(&d, "general"), ["spring.shoulder", "spring.elbow"]);
        let sensors: Vec<_> = ["jointpos", "tendonpos", "actuatorfrc"]
            .iter()
            .flat_map(|t| names(&d, t))
            .collect();
        assert_eq!(
            sensors,
            [
                "q.shoulder",
                "q.elbow",
                "theta.shoulder",
                "theta.elbow",
                "tau_spring.shoulder",
                "tau_spring.elbow"
            ]
        );
        let key = d.descendants().find(|n| n.has_tag_name("key")).unwrap();
        assert_eq!(key.attribute("name"), Some("initial"));
        assert_eq!(key.attribute("qpos").unwrap().split(' ').count(), 4);
        // The elbow rotor rides on link 1, whose turning axis is parallel to it: only the
        // 1e-9 kg rotor mass is taken off link 1.
        let link1 = d
            .descendants()
            .find(|n| n.attribute("name") == Some("link1") && n.has_tag_name("body"))
            .unwrap();
        let mass: f64 = link1
            .children()
            .find(|n| n.has_tag_name("inertial"))
            .and_then(|n| n.attribute("mass"))
            .unwrap()
            .parse()
            .unwrap();
        assert!((mass - (0.39 - ROTOR_MASS_KG)).abs() < 1e-15, "{mass}");
        // The spring bias is −k, the rotor coefficient −1/N (N = 1).
        assert!(
            e.xml.contains("biasprm=\"0 -30.0 -0.0\"") || e.xml.contains("biasprm=\"0 -30.0 0.0\"")
        );
    }

    #[test]
    fn reduced_rotors_hang_from_the_world() {
        let m = appii();
        let mut o = ExportOptions::for_model(&m);
        o.coupling = RotorCoupling::Reduced;
        let e = export(&m, &o).unwrap();
        let d = doc(&e.xml);
        let world = d
            .descendants()
            .find(|n| n.has_tag_name("worldbody"))
            .unwrap();
        let top: Vec<_> = world
            .children()
            .filter(|n| n.has_tag_name("body"))
            .filter_map(|n| n.attribute("name"))
            .collect();
        assert_eq!(top, ["rotor.shoulder", "rotor.elbow", "link1"]);
        // The rotor hinge is θ itself (gear 1), the rotor inertia J = 0.001 about z.
        assert!(
            e.xml
                .contains("fullinertia=\"0.0005 0.0005 0.001 0.0 0.0 0.0\"")
        );
    }

    #[test]
    fn puma_full_mass_bookkeeping_and_notes() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/puma560_flex.urdf");
        let m = crate::model::urdf::load_file(std::path::Path::new(path)).unwrap();
        let e = export(&m, &ExportOptions::for_model(&m)).unwrap();
        let d = doc(&e.xml);
        assert_eq!(names(&d, "motor").len(), 6);
        assert_eq!(names(&d, "general").len(), 3, "j1–j3 are compliant");
        assert_eq!(names(&d, "body").len(), 6 + 3);
        // Every rotor's mass is taken off its carrier: the exported masses sum to the model's.
        let total: f64 = d
            .descendants()
            .filter(|n| n.has_tag_name("inertial"))
            .map(|n| n.attribute("mass").unwrap().parse::<f64>().unwrap())
            .sum();
        // 1e-9 kg each where nothing is taken off because the point never moves: j1's rotor
        // (on the base), j2's rotor and the massless link 1 (both on the j1 axis).
        let rotors_on_world = 3.0;
        assert!(
            (total - (m.moving_mass() + rotors_on_world * ROTOR_MASS_KG)).abs() < 1e-12,
            "{total} vs {}",
            m.moving_mass()
        );
        // Rigid geared joints: armature J − J/N on the link hinge.
        let j4 = &m.joints[3];
        let r = j4.rotor.unwrap();
        let want = n(r.inertia - r.inertia / (r.gear_ratio * r.gear_ratio) * r.gear_ratio);
        assert!(e.xml.contains(&format!("armature=\"{want}\"")), "{want}");
        assert!(
            e.notes
                .iter()
                .any(|s| s.contains("LuGre friction exported"))
        );
        assert!(
            !e.notes.iter().any(|s| s.contains("could not be taken off")),
            "{:?}",
            e.notes
        );
    }
}
