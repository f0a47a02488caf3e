// Included twice by lib.rs: once with `rapier = rapier3d_f64`, once with `rapier = rapier3d`.
// Everything here is written against `Real` so one source serves both precisions.
use rapier::prelude::*;
pub type R = Real;

fn r(x: f64) -> R { x as R }

/// Revolute joint about world/body z at `anchor1` (parent frame) -> origin of child.
fn rev_z(anchor1: [f64; 3]) -> GenericJoint {
    RevoluteJointBuilder::new(Vector::Z)
        .local_anchor1(Vector::new(r(anchor1[0]), r(anchor1[1]), r(anchor1[2])))
        .local_anchor2(Vector::ZERO)
        .build()
        .into()
}

fn body(w: &mut PhysicsWorld, mass: f64, com_x: f64, izz: f64, ixx: f64, iyy: f64, x0: f64) -> RigidBodyHandle {
    let mp = MassProperties::new(Vector::new(r(com_x), 0.0, 0.0), r(mass), Vector::new(r(ixx), r(iyy), r(izz)));
    let rb = RigidBodyBuilder::dynamic()
        .translation(Vector::new(r(x0), 0.0, 0.0))
        .additional_mass_properties(mp)
        .can_sleep(false)
        .build();
    w.bodies.insert(rb)
}

/// Which construction of the compliant joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Construction {
    /// (a) carrier -rev(θ)-> rotor -rev(δ = q−θ, implicit spring k)-> link. Tree multibody.
    RotorChainSpring,
    /// (a') same tree, spring applied as explicit generalized torques each step.
    RotorChainExplicit,
    /// (b) rotor and link both children of the carrier (multibody), spring = impulse-joint
    /// (loop) revolute between rotor and link, ForceBased motor, stiffness k, target 0.
    LoopImpulseSpring,
    /// (a'') same tree; implicit spring α·k via `set_spring` plus explicit generalized torque
    /// −(1−α)k·δ_n + α·k·h·δ̇_n, i.e. F = −k δ_n − α k h (δ̇⁺ − δ̇_n): area-preserving, and
    /// unconditionally stable (linear) for α ≥ 1/4.
    RotorChainSplit(f64),
}

pub struct Dof { pub link_h: MultibodyJointHandle }

pub struct Arm {
    pub w: PhysicsWorld,
    pub base: RigidBodyHandle,
    pub rotor: [RigidBodyHandle; 2],
    pub link: [RigidBodyHandle; 2],
    /// joint handle of rotor (θ coordinate, rel. carrier) and of link (δ or q)
    pub jh_rotor: [MultibodyJointHandle; 2],
    pub jh_link: [MultibodyJointHandle; 2],
    pub cons: Construction,
    pub k: f64,
}

pub struct ArmParams { pub k: f64, pub j: f64, pub n: f64 }

impl Arm {
    /// app.II arm. Geared rotors (n != 1) use: rotor body axial inertia J/N, armature J − J/N
    /// on θ, and carrier inertia corrected by −(J/N − J/N²) about the axis (exact, see DESIGN.md).
    pub fn new_app2(cons: Construction, dt: f64, p: &ArmParams) -> Arm {
        let mut w = PhysicsWorld::new();
        w.gravity = Vector::ZERO;
        w.integration_parameters.dt = r(dt);
        w.integration_parameters.num_solver_iterations = 1;
        let (k, j, n) = (p.k, p.j, p.n);
        let i_rot = j / n; // rotor proxy axial inertia
        let corr = j / n - j / (n * n); // to remove from carrier about the joint axis
        let base = w.bodies.insert(RigidBodyBuilder::fixed().build());
        // link1: 0.39 kg, com 0.25, izz 8.12825e-3 + elbow stator 3e-4 (ixx/iyy 1.5e-4)
        //        − corr for the elbow rotor (about elbow axis; pure z-inertia shift, planar)
        let l1 = body(&mut w, 0.39, 0.25, 8.12825e-3 + 3e-4 - corr, 6.5e-6 + 1.5e-4, 8.12825e-3 + 1.5e-4, 0.0);
        // link2 + payload: m = 0.59, com = (0.39*0.25 + 0.2*0.5)/0.59
        let m2 = 0.59;
        let c2 = (0.39 * 0.25 + 0.2 * 0.5) / m2;
        let izz2 = 8.12825e-3 + 0.39 * (0.25 - c2).powi(2) + 1e-3 + 0.2 * (0.5 - c2).powi(2);
        let iyy2 = 8.12825e-3 + 0.39 * (0.25 - c2).powi(2) + 5e-4 + 0.2 * (0.5 - c2).powi(2);
        let l2 = body(&mut w, m2, c2, izz2, 6.5e-6 + 5e-4, iyy2, 0.5);
        // rotors: massless, axial inertia J/N, tiny transverse inertia (keeps the world
        // inertia invertible; irrelevant for planar motion).
        let r1 = body(&mut w, 0.0, 0.0, i_rot, 1e-12, 1e-12, 0.0);
        let r2 = body(&mut w, 0.0, 0.0, i_rot, 1e-12, 1e-12, 0.5);
        let mj = &mut w.multibody_joints;
        let (jr1, jl1, jr2, jl2);
        match cons {
            Construction::RotorChainSpring | Construction::RotorChainExplicit | Construction::RotorChainSplit(_) => {
                jr1 = mj.insert(base, r1, rev_z([0.0; 3]), true).unwrap();
                jl1 = mj.insert(r1, l1, rev_z([0.0; 3]), true).unwrap();
                jr2 = mj.insert(l1, r2, rev_z([0.5, 0.0, 0.0]), true).unwrap();
                jl2 = mj.insert(r2, l2, rev_z([0.0; 3]), true).unwrap();
            }
            Construction::LoopImpulseSpring => {
                jr1 = mj.insert(base, r1, rev_z([0.0; 3]), true).unwrap();
                jl1 = mj.insert(base, l1, rev_z([0.0; 3]), true).unwrap();
                jr2 = mj.insert(l1, r2, rev_z([0.5, 0.0, 0.0]), true).unwrap();
                jl2 = mj.insert(l1, l2, rev_z([0.5, 0.0, 0.0]), true).unwrap();
            }
        }
        let mut arm = Arm { w, base, rotor: [r1, r2], link: [l1, l2], jh_rotor: [jr1, jr2], jh_link: [jl1, jl2], cons, k };
        // zero rapier's default 0.1 N·m·s/rad per-angular-DoF damping
        {
            let (mb, _) = arm.w.multibody_joints.get_mut(jr1).unwrap();
            mb.damping_mut().fill(0.0);
        }
        for i in 0..2 {
            let arm_j = j - i_rot; // armature on θ
            if arm_j != 0.0 {
                let (mb, id) = arm.w.multibody_joints.get_mut(arm.jh_rotor[i]).unwrap();
                let a = mb.link(id).unwrap().assembly_id();
                mb.armature_mut()[a] = r(arm_j);
            }
        }
        match cons {
            Construction::RotorChainSpring => {
                for i in 0..2 {
                    let (mb, id) = arm.w.multibody_joints.get_mut(arm.jh_link[i]).unwrap();
                    // axis index 3 = AngX of the joint frame = the revolute DoF
                    mb.link_mut(id).unwrap().joint.set_spring(3, r(k), 0.0);
                }
            }
            Construction::LoopImpulseSpring => {
                for i in 0..2 {
                    let jnt = RevoluteJointBuilder::new(Vector::Z)
                        .motor_model(MotorModel::ForceBased)
                        .motor_position(0.0, r(k), 0.0)
                        .contacts_enabled(false)
                        .build();
                    arm.w.impulse_joints.insert(arm.rotor[i], arm.link[i], jnt, true);
                }
            }
            Construction::RotorChainSplit(alpha) => {
                for i in 0..2 {
                    let (mb, id) = arm.w.multibody_joints.get_mut(arm.jh_link[i]).unwrap();
                    mb.link_mut(id).unwrap().joint.set_spring(3, r(alpha * k), 0.0);
                }
            }
            Construction::RotorChainExplicit => {}
        }
        arm
    }

    fn coord(&self, h: MultibodyJointHandle) -> (f64, f64) {
        let (mb, id) = self.w.multibody_joints.get(h).unwrap();
        let link = mb.link(id).unwrap();
        let q = link.joint().coords()[3] as f64;
        let v = mb.joint_velocity(link)[0] as f64;
        (q, v)
    }

    /// (q_link, q_motor) relative angles + velocities for joint i.
    pub fn state(&self, i: usize) -> (f64, f64, f64, f64) {
        let (th, thd) = self.coord(self.jh_rotor[i]);
        let (x, xd) = self.coord(self.jh_link[i]);
        match self.cons {
            Construction::LoopImpulseSpring => (x, th, xd, thd),
            _ => (th + x, th, thd + xd, xd + thd),
        }
    }

    /// Generalized torque `tau` on the DoF of multibody joint `h` whose child is `child` and
    /// parent `parent`: +τ z on child, −τ z on parent (pure moments; exact for a revolute DoF).
    fn add_dof_torque(&mut self, parent: RigidBodyHandle, child: RigidBodyHandle, tau: f64) {
        self.w.bodies[child].add_torque(Vector::new(0.0, 0.0, r(tau)), true);
        if parent != self.base {
            self.w.bodies[parent].add_torque(Vector::new(0.0, 0.0, r(-tau)), true);
        }
    }

    pub fn step(&mut self, tau: [f64; 2]) {
        for h in [self.rotor[0], self.rotor[1], self.link[0], self.link[1]] {
            self.w.bodies[h].reset_torques(false);
        }
        let carrier = [self.base, self.link[0]];
        for i in 0..2 {
            self.add_dof_torque(carrier[i], self.rotor[i], tau[i]);
            if self.cons == Construction::RotorChainExplicit {
                let (q, th, _, _) = self.state(i);
                self.add_dof_torque(self.rotor[i], self.link[i], self.k * (th - q));
            }
            if let Construction::RotorChainSplit(alpha) = self.cons {
                let (d, dd) = self.coord(self.jh_link[i]);
                let h = self.w.integration_parameters.dt as f64;
                self.add_dof_torque(self.rotor[i], self.link[i], -(1.0 - alpha) * self.k * d + alpha * self.k * h * dd);
            }
        }
        self.w.step();
    }
}

/// Runs the app.II test; returns (max |Δq_link|, max |Δq_motor|) vs the reference rows.
pub fn run_app2(cons: Construction, dt: f64, refr: &[[f64; 5]], p: &ArmParams, t_end: f64, tau: [f64; 2]) -> (f64, f64, Vec<[f64; 5]>) {
    let mut arm = Arm::new_app2(cons, dt, p);
    let per_ms = (1e-3 / dt).round() as usize;
    let n_ms = (t_end * 1e3).round() as usize;
    let (mut el, mut em) = (0.0f64, 0.0f64);
    let mut out = Vec::new();
    for ms in 0..=n_ms {
        let (q1, t1, _, _) = arm.state(0);
        let (q2, t2, _, _) = arm.state(1);
        let row = [ms as f64 * 1e-3, q1, t1, q2, t2];
        if ms < refr.len() {
            let rf = refr[ms];
            el = el.max((q1 - rf[1]).abs()).max((q2 - rf[3]).abs());
            em = em.max((t1 - rf[2]).abs()).max((t2 - rf[4]).abs());
        }
        out.push(row);
        if !(q1.is_finite() && q2.is_finite()) { el = f64::NAN; break; }
        if ms == n_ms { break; }
        for _ in 0..per_ms { arm.step(tau); }
    }
    (el, em, out)
}

// ---------------------------------------------------------------------------------------
// LuGre as a per-step linearized constraint on one DoF (rotor on a fixed base).

#[derive(Clone, Copy, Debug)]
pub struct LuGre { pub sigma0: f64, pub sigma1: f64, pub sigma2: f64, pub fc: f64, pub fs: f64, pub vs: f64 }

impl LuGre {
    pub fn g(&self, v: f64) -> f64 { self.fc + (self.fs - self.fc) * (-(v / self.vs).powi(2)).exp() }
    /// Exact bristle update for frozen velocity v over h.
    pub fn z_next(&self, z: f64, v: f64, h: f64) -> f64 {
        if v == 0.0 { return z; }
        let g = self.g(v);
        let zss = g / self.sigma0 * v.signum();
        let a = self.sigma0 * v.abs() / g;
        zss + (z - zss) * (-a * h).exp()
    }
    /// Friction over the step as a function of the end velocity v (backward Euler in v):
    /// F(v) = σ0 z⁺ + σ1 (z⁺ − z)/h + σ2 v.
    pub fn force(&self, z: f64, v: f64, h: f64) -> f64 {
        let zn = self.z_next(z, v, h);
        self.sigma0 * zn + self.sigma1 * (zn - z) / h + self.sigma2 * v
    }
    /// Affine model F ≈ F0 + c v⁺ around v_lin: c = dF/dv (clamped ≥ σ2), F0 = F(v_lin) − c v_lin.
    pub fn affine(&self, z: f64, v_lin: f64, h: f64) -> (f64, f64) {
        let e = 1e-7_f64.max(1e-6 * v_lin.abs());
        let c = ((self.force(z, v_lin + e, h) - self.force(z, v_lin - e, h)) / (2.0 * e)).max(self.sigma2);
        (self.force(z, v_lin, h) - c * v_lin, c)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrictionRealization {
    /// implicit per-DoF damping c (Multibody::damping_mut) + generalized torque −F0
    MultibodyDamping,
    /// joint motor: target velocity −F0/c, damping c, ForceBased, max force = bound
    JointMotor,
    /// joint motor, stick linearization: damping c = σ0 h + σ1 + σ2, target velocity −σ0 z/c
    /// (so F = σ0 z + c v⁺ = the bristle law with z⁺ = z + h v⁺), max force g(v_n) + σ2 |v_n|
    /// (slip = Stribeck/Coulomb + viscous bound, lagged one step). ForceBased model.
    JointMotorStick,
    /// rapier's own dry joint friction (`Multibody::frictions_mut`, MuJoCo frictionloss) = fs:
    /// Coulomb only, no bristle.
    FrictionLoss,
}

/// One rotor (inertia J) on a fixed base with LuGre friction; constant torque `tau`.
/// Returns (θ at t_settle, θ at t_end, final v, final friction torque).
pub fn lugre_stick(real: FrictionRealization, lg: LuGre, jrot: f64, tau: f64, dt: f64, t_settle: f64, t_end: f64, log: bool) -> (f64, f64, f64, f64) {
    let mut w = PhysicsWorld::new();
    w.gravity = Vector::ZERO;
    w.integration_parameters.dt = r(dt);
    w.integration_parameters.num_solver_iterations = 1;
    let base = w.bodies.insert(RigidBodyBuilder::fixed().build());
    let rot = body(&mut w, 0.0, 0.0, jrot, 1e-12, 1e-12, 0.0);
    let h = w.multibody_joints.insert(base, rot, rev_z([0.0; 3]), true).unwrap();
    {
        let (mb, _) = w.multibody_joints.get_mut(h).unwrap();
        mb.damping_mut().fill(0.0);
    }
    let mut z = 0.0f64;
    let nsteps = (t_end / dt).round() as usize;
    let nset = (t_settle / dt).round() as usize;
    let (mut th_set, mut v, mut f) = (0.0, 0.0, 0.0);
    let mut th = 0.0;
    for s in 0..nsteps {
        let (mut f0, mut c) = lg.affine(z, v, dt);
        if real == FrictionRealization::JointMotorStick {
            c = lg.sigma0 * dt + lg.sigma1 + lg.sigma2;
            f0 = lg.sigma0 * z;
        }
        w.bodies[rot].reset_torques(false);
        match real {
            FrictionRealization::MultibodyDamping => {
                let (mb, id) = w.multibody_joints.get_mut(h).unwrap();
                let a = mb.link(id).unwrap().assembly_id(); // NOT 0: before the first step the fixed root still has 6 DoFs
                mb.damping_mut()[a] = r(c);
                w.bodies[rot].add_torque(Vector::new(0.0, 0.0, r(tau - f0)), true);
            }
            FrictionRealization::JointMotor => {
                let (mb, id) = w.multibody_joints.get_mut(h).unwrap();
                let jd = &mut mb.link_mut(id).unwrap().joint.data;
                jd.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
                jd.set_motor(JointAxis::AngX, 0.0, r(-f0 / c), 0.0, r(c));
                // bound: steady-state LuGre friction can't exceed σ0 z⁺-limit ~ fs + σ1,σ2 terms;
                // use a generous bound so that the affine law is what acts.
                jd.set_motor_max_force(JointAxis::AngX, r(10.0 * lg.fs + lg.sigma2 * v.abs()));
                w.bodies[rot].add_torque(Vector::new(0.0, 0.0, r(tau)), true);
            }
            FrictionRealization::JointMotorStick => {
                let (mb, id) = w.multibody_joints.get_mut(h).unwrap();
                let jd = &mut mb.link_mut(id).unwrap().joint.data;
                jd.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
                jd.set_motor(JointAxis::AngX, 0.0, r(-f0 / c), 0.0, r(c));
                jd.set_motor_max_force(JointAxis::AngX, r(lg.g(v) + lg.sigma2 * v.abs()));
                w.bodies[rot].add_torque(Vector::new(0.0, 0.0, r(tau)), true);
            }
            FrictionRealization::FrictionLoss => {
                let (mb, id) = w.multibody_joints.get_mut(h).unwrap();
                let a = mb.link(id).unwrap().assembly_id();
                mb.frictions_mut()[a] = r(lg.fs);
                w.bodies[rot].add_torque(Vector::new(0.0, 0.0, r(tau)), true);
            }
        }
        w.step();
        let (mb, id) = w.multibody_joints.get(h).unwrap();
        let link = mb.link(id).unwrap();
        th = link.joint().coords()[3] as f64;
        v = mb.joint_velocity(link)[0] as f64;
        f = match real {
            FrictionRealization::JointMotorStick => (c * (v + f0 / c)).clamp(-(lg.g(0.0)), lg.g(0.0)).clamp(-(lg.g(v) + lg.sigma2 * v.abs()).max(-1e9), 1e9),
            FrictionRealization::FrictionLoss => f64::NAN,
            _ => f0 + c * v,
        };
        z = lg.z_next(z, v, dt);
        if s + 1 == nset { th_set = th; }
        if log && (s < 5 || s % 60 == 0) { println!("    step {s:5} θ={th:.6e} v={v:.3e} F={f:.6} z={z:.3e}"); }
    }
    (th_set, th, v, f)
}

/// Independent planar Lagrangian of the `full` model (x = [q1, q2, θ1, θ2]), RK4, for
/// checking geared rotors (N ≠ 1) where no flexarm reference file exists.
pub mod native {
    pub struct P { pub k: f64, pub j: f64, pub n: f64 }
    fn mass(p: &P, q2: f64) -> ([[f64; 4]; 4], [[f64; 4]; 4]) {
        let (m1, c1, i1, l1) = (0.39, 0.25, 8.12825e-3 + 3e-4, 0.5);
        let m2: f64 = 0.59; let c2: f64 = (0.39 * 0.25 + 0.2 * 0.5) / m2;
        let i2 = 8.12825e-3 + 0.39 * (0.25 - c2).powi(2) + 1e-3 + 0.2 * (0.5 - c2).powi(2);
        let jr = p.j / (p.n * p.n);
        let (cs, sn) = (q2.cos(), q2.sin());
        let mut m = [[0.0; 4]; 4];
        m[0][0] = i1 + m1 * c1 * c1 + i2 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * cs) + jr;
        m[0][1] = i2 + m2 * (c2 * c2 + l1 * c2 * cs); m[1][0] = m[0][1];
        m[1][1] = i2 + m2 * c2 * c2;
        m[2][2] = p.j; m[3][3] = p.j;
        m[0][3] = p.j / p.n; m[3][0] = m[0][3];
        let mut dm = [[0.0; 4]; 4];
        dm[0][0] = -2.0 * m2 * l1 * c2 * sn; dm[0][1] = -m2 * l1 * c2 * sn; dm[1][0] = dm[0][1];
        (m, dm)
    }
    fn solve4(mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> [f64; 4] {
        for c in 0..4 { let p = a[c][c]; for r in (c + 1)..4 { let f = a[r][c] / p; for k in c..4 { a[r][k] -= f * a[c][k]; } b[r] -= f * b[c]; } }
        let mut x = [0.0; 4];
        for c in (0..4).rev() { let mut s = b[c]; for k in (c + 1)..4 { s -= a[c][k] * x[k]; } x[c] = s / a[c][c]; }
        x
    }
    fn f(p: &P, tau: [f64; 2], s: &[f64; 8]) -> [f64; 8] {
        let (x, v) = (&s[0..4], &s[4..8]);
        let (m, dm) = mass(p, x[1]);
        let mut rhs = [0.0; 4];
        rhs[0] = -p.k * (x[0] - x[2]); rhs[1] = -p.k * (x[1] - x[3]);
        rhs[2] = tau[0] + p.k * (x[0] - x[2]); rhs[3] = tau[1] + p.k * (x[1] - x[3]);
        // − Ṁ v + ½ vᵀ ∂M/∂q2 v on the q2 row
        let mut vdv = 0.0;
        for i in 0..4 { for j in 0..4 { vdv += v[i] * dm[i][j] * v[j]; } }
        for i in 0..4 { for j in 0..4 { rhs[i] -= dm[i][j] * v[1] * v[j]; } }
        rhs[1] += 0.5 * vdv;
        let a = solve4(m, rhs);
        [v[0], v[1], v[2], v[3], a[0], a[1], a[2], a[3]]
    }
    /// rows every 1 ms: t, q1, θ1, q2, θ2
    pub fn run(p: &P, tau: [f64; 2], dt: f64, t_end: f64) -> Vec<[f64; 5]> {
        let mut s = [0.0f64; 8];
        let per = (1e-3 / dt).round() as usize;
        let mut out = vec![];
        for ms in 0..=((t_end * 1e3).round() as usize) {
            out.push([ms as f64 * 1e-3, s[0], s[2], s[1], s[3]]);
            for _ in 0..per {
                let k1 = f(p, tau, &s);
                let mut t = s; for i in 0..8 { t[i] = s[i] + 0.5 * dt * k1[i]; }
                let k2 = f(p, tau, &t);
                for i in 0..8 { t[i] = s[i] + 0.5 * dt * k2[i]; }
                let k3 = f(p, tau, &t);
                for i in 0..8 { t[i] = s[i] + dt * k3[i]; }
                let k4 = f(p, tau, &t);
                for i in 0..8 { s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]); }
            }
        }
        out
    }
}
