//! Plain-old-data packing of rollouts for the kernels: the WGSL header of constants (sizes,
//! structural choices, buffer offsets) shared by a group of rollouts, the per-rollout parameter
//! and state blocks (kept in f64 here, uploaded in the kernels' precision), and the group's table of control instants (desired samples,
//! feed-forward rows, open-loop torques, the swarm's gain-update schedule).

use super::Precision;
use super::header::Header;
use crate::batch::backend::GpuUnsupported;
use crate::control::Controller;
use crate::control::compensate::{Compensator, MapVelocity};
use crate::control::pid::GainUnits;
use crate::dynamics::Integrator;
use crate::friction::{FrictionKind, FrictionSpec};
use crate::scenario::Scenario;
use crate::scenario::build::{control_period, control_times, initial_state, sensor_options};
use nalgebra::{Vector2, Vector3};
use std::fmt::Write;
use std::sync::Arc;

/// Largest number of joints the kernels take (fixed-size private arrays).
pub const MAX_JOINTS: usize = 8;

/// Workgroup size of the kernels.
pub const WORKGROUP: u32 = 64;

/// Named offsets into a flat block of floats, allocated in order.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Default)]
struct Offsets {
    names: Vec<(&'static str, usize)>,
    len: usize,
}

impl Offsets {
    fn add(&mut self, name: &'static str, len: usize) -> usize {
        let o = self.len;
        self.names.push((name, o));
        self.len += len;
        o
    }
    fn get(&self, name: &str) -> usize {
        self.names
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, o)| *o)
            .expect("offset allocated")
    }
}

/// Integration steps one dispatch runs per rollout at most: keeps a dispatch far below
/// display-driver watchdogs on hardware GPUs (about 2 s; a step is a few µs per thread there).
pub const MAX_STEPS_PER_DISPATCH: usize = 2048;

/// Control periods one dispatch advances a rollout by at most: [`MAX_STEPS_PER_DISPATCH`]
/// worth of periods of `steps` integration steps (at least one). The kernel's loop over them
/// (`shaders/60_main.wgsl`, `main`) commits a period only when llvmpipe's loop limiter did not
/// cut it, so a software device may end a dispatch after fewer periods (the host dispatches
/// until every rollout is done); see [`backedge_bound_per_period`] for why this is not
/// decided statically.
pub fn periods_per_dispatch(steps: usize) -> usize {
    (MAX_STEPS_PER_DISPATCH / steps.max(1)).max(1)
}

/// Back-edges of llvmpipe's loop limiter (Mesa gallivm: 65535 per 8-lane chunk per
/// dispatch, shared by all loops, `LP_MAX_TGSI_LOOP_ITERATIONS`).
pub const LOOP_LIMITER: usize = 65535;

/// Upper bound on the back-edges one control period of `shape` costs llvmpipe's loop limiter,
/// from the trip counts of the kernel's loops (every loop counted as if the compiler unrolled
/// none; a loop instance costs max(trips, 1)): RK4's four `accel` calls (planar kernel,
/// applied forces, Schur factor and solve), the friction responses, and the friction stage
/// with its worst case of 50 Gauss–Seidel sweeps (the CPU's limit) of one Newton solve of
/// at most 49 passes per friction coordinate; plus the control update's loops over the
/// joints. The general (3-D tree) path adds its own per-body loops, counted as n² per
/// `accel`. With two LuGre joints the friction stage alone is 50 · (2 · (49 + 2) + 10) = 5600
/// per step, so a period of 10 steps is close to the whole [`LOOP_LIMITER`]: a static budget
/// would allow one period per dispatch, which is why the kernel checks the limiter at run
/// time instead. Planar kernels write their constant-trip loops out (`unroll.rs`), so for them
/// this bound counts far more than they take (measured: about 120 back-edges per 10-step
/// TRLFJ + LuGre period, against 2 400 before the write-out).
pub fn backedge_bound_per_period(shape: &Shape) -> usize {
    let l = |t: usize| t.max(1);
    let (n, m, nf) = (shape.n, shape.m, shape.nf);
    let nx = n + m;
    // cholesky_in_place: per column j, the d loop (j), the rows below (n − j − 1), each with
    // its own loop over k < j.
    let chol: usize = (0..n)
        .map(|j| l(j) + l(n - j - 1) + (n - j - 1) * l(j))
        .sum::<usize>();
    let chol = l(n) + chol;
    let chol_solve =
        l(n) + (0..n).map(l).sum::<usize>() + l(n) + (0..n).map(|i| l(n - 1 - i)).sum::<usize>();
    let factor = l(m) + l(n) + (0..n).map(|i| l(i + 1)).sum::<usize>() + chol;
    let solve = l(n) + n * l(m) + chol_solve + l(n) + l(m) + m * l(n);
    let kernel = if shape.tree {
        l(n * n) * 4
    } else {
        l(n) + (l(n) + n * l(n))
            + (l(n) + n * l(n - 1))
            + (l(n - 1) + (n - 1) * l(n))
            + l(nx * nx)
            + (l(n) + n * l(n))
            + l(nx - n)
    };
    let accel = kernel + (l(nx) + l(n)) + l(nx) + factor + solve + l(nx);
    let response = if nf > 0 {
        l(nf) + nf * (l(nx) + solve + l(nx))
    } else {
        0
    };
    let rk4 = l(nx) + accel + response + l(nx) + l(3) + 3 * (accel + l(nx)) + l(nx);
    let stage = if nf > 0 {
        // per sweep: the torque copy, each coordinate's coupling loop and Newton solve (49
        // passes at most), the scale and the predicted next change (a loop over b per a)
        let sweep = l(nf) + nf * (l(nf) + 49) + l(nf) + (l(nf) + nf * l(nf));
        (l(nf) + nf * l(nf)) + l(nf) + 50 * sweep + (l(nx) + nx * l(nf)) + l(nf)
    } else {
        0
    };
    let step = l(nx) + l(n) + rk4 + stage + l(nx);
    // measure, desired, control (up to a matrix–vector product), limits, the trajectory row,
    // accumulate, the tip's kinematics: a generous 16 loops over the joints and n² more.
    let control = 16 * l(n) + 2 * n * l(n);
    control + l(shape.steps) + shape.steps * step
}

/// Floats per packed friction law (kind, two branches, σ0, σ1, end stiction).
const LAW: usize = 14;

/// Floats per packed LuGre slope bound (`Mono` in shaders/30_friction.wgsl: on, then
/// [`crate::friction::LugreSlopeBound::coefficients`]).
const MONO: usize = 6;

/// Velocity cells of the slope bound the kernels use: 64 instead of the rapier plant's 512
/// make it 8 times cheaper to compute (about 11 µs per law, once per distinct law and step) and
/// looser by 0.03 % on the thesis' LuGre maps, far from what the kernels' test needs.
const MONO_CELLS: usize = 64;

/// The packed slope bound of `law` for the step `h` (s) (zeros: none), from a small memo per
/// thread: the rollouts of a sweep mostly share their friction laws, and the bound costs
/// about 3 `exp` per cell and branch.
fn mono_of(law: &crate::friction::FrictionLaw, h: f64) -> [f64; MONO] {
    use std::cell::RefCell;
    type Memo = Vec<(FrictionSpec, u64, [f64; MONO])>;
    thread_local! {
        static MEMO: RefCell<Memo> = const { RefCell::new(Vec::new()) };
    }
    let spec = *law.spec();
    MEMO.with(|m| {
        let mut m = m.borrow_mut();
        if let Some((_, _, v)) = m.iter().find(|(s, hb, _)| *s == spec && *hb == h.to_bits()) {
            return *v;
        }
        let v = match law.lugre_slope_bound_cells(h, MONO_CELLS) {
            Some(b) => {
                let c = b.coefficients();
                [1.0, c[0], c[1], c[2], c[3], c[4]]
            }
            None => [0.0; MONO],
        };
        if m.len() >= 16 {
            m.remove(0);
        }
        m.push((spec, h.to_bits(), v));
        v
    })
}

/// The sizes and structural choices of a group of rollouts (one compiled kernel).
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    n: usize,
    m: usize,
    nf: usize,
    /// The general path (`shaders/25_chain3d.wgsl`), else the planar one.
    tree: bool,
    /// Trajectory rows per rollout (0: no trajectory), floats per row.
    pub traj_rows: usize,
    /// Floats per trajectory row.
    pub traj_row: usize,
    /// Integration steps per control period.
    pub steps: usize,
    params: Arc<Offsets>,
    state: Arc<Offsets>,
    row: Arc<Offsets>,
    /// The WGSL constants (everything the kernel is specialized on; shared by the rollouts
    /// of one shape).
    pub header: Arc<str>,
    /// Control periods of the run (control instants 0..=periods).
    pub periods: usize,
    /// Floats per rollout in the parameter buffer.
    pub p_stride: usize,
    /// Floats per rollout in the state buffer.
    pub s_stride: usize,
    /// Floats per control instant in the table.
    pub row_stride: usize,
    /// Control periods per dispatch ([`periods_per_dispatch`]).
    pub unroll: usize,
    /// What the kernel is specialized on ([`super::specialize::kernel_source`]).
    key: Arc<HeaderKey>,
}

/// One rollout, packed.
#[derive(Debug, Clone)]
pub struct Packed {
    /// The kernel shape.
    pub shape: Shape,
    /// Parameter block (f64; rounded to f32 at upload for the f32 kernels).
    pub params: Vec<f64>,
    /// Initial state block (pairs as in [`pair`]; f64, rounded at upload for f32).
    pub state: Vec<f64>,
    /// What the table depends on (rollouts with equal keys and shapes share one table).
    pub table_key: String,
}

/// Why a rollout cannot run on the kernels, or `Ok` when it can: the check behind
/// `--backend gpu` (refused) and `--backend auto` (falls back to the CPU).
pub fn gpu_supported(sc: &Scenario, c: &Controller) -> Result<(), GpuUnsupported> {
    let plant = &sc.plant;
    let n = plant.layout().n_links;
    if n > MAX_JOINTS {
        return Err(GpuUnsupported::TooManyJoints {
            robot: sc.model.name.clone(),
            joints: n,
            max: MAX_JOINTS,
        });
    }
    if plant.flexible().is_some() {
        return Err(GpuUnsupported::FlexibleLinks {
            robot: sc.model.name.clone(),
        });
    }
    let needs_ff = matches!(
        c,
        Controller::Rigid(_) | Controller::Composite(_) | Controller::Swarm(_)
    );
    if needs_ff {
        let ff = match c {
            Controller::Rigid(c) => c.ff.as_ref(),
            Controller::Composite(c) => c.ff.as_ref(),
            Controller::Swarm(c) => c.ff.as_ref(),
            _ => None,
        };
        if ff.is_none() {
            return Err(GpuUnsupported::NoFeedForward);
        }
    }
    if let Controller::Swarm(s) = c
        && s.tip_frame != sc.tip_frame
    {
        return Err(GpuUnsupported::TipFrame);
    }
    Ok(())
}

/// The parameter, state and table-row layouts of a shape with `n` links, `m` motors, `nx`
/// coordinates, `nf` friction coordinates and `nb` tree bodies: a function of those alone,
/// shared by the rollouts of a shape (a one-entry memo per thread).
fn layouts(n: usize, m: usize, nx: usize, nf: usize, nb: usize) -> [Arc<Offsets>; 3] {
    use std::cell::RefCell;
    type Memo = Option<([usize; 5], [Arc<Offsets>; 3])>;
    thread_local! {
        static LAST: RefCell<Memo> = const { RefCell::new(None) };
    }
    let key = [n, m, nx, nf, nb];
    if let Some(v) = LAST.with(|l| {
        l.borrow()
            .as_ref()
            .and_then(|(k, v)| (*k == key).then(|| v.clone()))
    }) {
        return v;
    }
    let mut po = Offsets::default();
    for (name, len) in [
        ("O_SIGN", n),
        ("O_PA", n * n),
        ("O_PB", n * n),
        ("O_INERTIA", n),
        ("O_GRAV", 2 * n),
        ("O_G", 2),
        ("O_MASS_CONST", nx * nx),
        ("O_SCHUR_C", n * n),
        ("O_JINV_C", m.max(1)),
        ("O_SPR_K", n),
        ("O_SPR_D", n),
        ("O_DAMP", n),
        ("O_FR", LAW * nf.max(1)),
        ("O_FR_MONO", MONO * nf.max(1)),
        ("O_ENC", 1),
        ("O_ALPHA", 1),
        ("O_TLIM", n),
        ("O_LIM", 3 * n),
        ("O_GAINS", 3 * n),
        ("O_FAST", 2 * n),
        ("O_FAST_ON", n),
        ("O_K_NOM", n),
        ("O_JM_NOM", n),
        ("O_RAMP", 2 * n),
        ("O_SW_ALPHA", 3),
        ("O_SW_BETA", 3),
        ("O_CMAP", LAW * n),
        ("O_CMAP_ON", n),
        ("O_CGAIN", 2 * n),
        ("O_WE", 4 * n),
        ("O_WE_KEND", n),
        ("O_FK_SIGN", n),
        ("O_FK_O0", 2),
        ("O_FK_R", 2 * n),
        ("O_FK_C", 2),
        ("O_FLAGS", 6),
        ("O_ENC_SPLIT", 2),
        ("O_OBS", 2),
    ]
    .into_iter()
    .chain(super::chain3d::offsets(nb, n))
    {
        po.add(name, len);
    }
    let mut so = Offsets::default();
    for (name, len) in [
        ("SO_X", 2 * nx),
        ("SO_V", 2 * nx),
        ("SO_FST", 3 * nf.max(1)),
        ("SO_FTAU", nf.max(1)),
        ("SO_ZQL", 2 * n),
        ("SO_ZQM", 2 * n),
        ("SO_PQL", 2 * n),
        ("SO_PQM", 2 * n),
        ("SO_VFL", n),
        ("SO_VFM", n),
        ("SO_INTEG", n),
        ("SO_KST", 3 * n),
        ("SO_SQ", 2 * n),
        ("SO_MAXE", n),
        ("SO_LASTE", n),
        ("SO_TIP", 4),
    ] {
        so.add(name, len);
    }
    let mut ro = Offsets::default();
    for (name, len) in [
        ("R_T", 1),
        ("R_DT", 1),
        ("R_WINDOW", 1),
        ("R_SWARM", 1),
        ("R_POS", 2 * n),
        ("R_VEL", n),
        ("R_TAU", n),
        ("R_SIGMA", n),
        ("R_SIGMA_DOT", n),
        ("R_SIGMA_DDOT", n),
        ("R_MRIGID", n * n),
        ("R_TIP", 3),
        ("R_OPEN", n),
    ] {
        ro.add(name, len);
    }
    let v = [Arc::new(po), Arc::new(so), Arc::new(ro)];
    LAST.with(|l| *l.borrow_mut() = Some((key, v.clone())));
    v
}

/// Everything the kernel header of a rollout is made of: the header is a function of this and
/// the precision alone, so rollouts with equal keys share one header (and one compiled
/// kernel), and the f32 text that groups them is written once per distinct key
/// (`header_of`) instead of once per rollout (it is a few kB of formatted constants, the
/// larger part of packing's host time). [`super::specialize::kernel_source`] turns a key into
/// the complete kernel.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct HeaderKey {
    n: usize,
    m: usize,
    nx: usize,
    nf: usize,
    steps: usize,
    periods: usize,
    ctrl: usize,
    tip_body: u32,
    /// Δt and the control period, s (their f64 bits).
    dt_bits: u64,
    hc_bits: u64,
    all_des: bool,
    stribeck: bool,
    /// Parameter, state and table-row layouts.
    offsets: [Arc<Offsets>; 3],
    act: Vec<u32>,
    theta: Vec<u32>,
    fr_dof: Vec<u32>,
    has_des: Vec<u32>,
    tree: super::chain3d::TreeKey,
    trajectory_every: Option<usize>,
    fr_joint: Vec<u32>,
}

impl HeaderKey {
    /// Whether the kernel takes the planar fast path (its constant-trip loops are written
    /// out, `unroll.rs`), not the general 3-D tree path.
    pub fn planar(&self) -> bool {
        !self.tree.tree()
    }
}

/// The f32 header text of `k`, from a one-entry memo per thread (the rollouts of a batch
/// mostly share their shape; a new key replaces the old one): the rollouts' grouping key.
fn header_of(k: &HeaderKey) -> Arc<str> {
    use std::cell::RefCell;
    thread_local! {
        static LAST: RefCell<Option<(HeaderKey, Arc<str>)>> = const { RefCell::new(None) };
    }
    LAST.with(|last| {
        let mut last = last.borrow_mut();
        if let Some((key, text)) = last.as_ref()
            && key == k
        {
            return text.clone();
        }
        let text: Arc<str> = header(k, Precision::F32).text.into();
        *last = Some((k.clone(), text.clone()));
        text
    })
}

/// Tolerance of the friction stage's Gauss–Seidel sweep (`GS_TOL`): 1e-6 in f32, and the
/// CPU's in f64 (`CompiledModel::friction_stage`, change ≤ 1e-12 (1 + max |τ|)).
pub fn gs_tol(precision: Precision) -> f64 {
    match precision {
        Precision::F32 => 1e-6,
        Precision::F64 => 1e-12,
    }
}

/// The WGSL constants of a kernel shape in `precision` (everything the kernel is specialized
/// on), and `friction_sweep`, the friction stage's Gauss–Seidel sweep written out as one
/// `gs_coordinate(a)` call per friction coordinate (`shaders/20_compiled.wgsl`).
pub(super) fn header(k: &HeaderKey, precision: Precision) -> Header {
    let (n, m, nx, nf) = (k.n, k.m, k.nx, k.nf);
    let [po, so, ro] = &k.offsets;
    let mut h = Header::new(precision);
    h.u32("N", n);
    h.u32("M", m);
    h.u32("MS", m.max(1));
    h.u32("NX", nx);
    h.u32("NN", n * n);
    h.u32("NXNX", nx * nx);
    h.u32("NF", nf);
    h.u32("NFS", nf.max(1));
    h.u32("NXNF", (nx * nf).max(1));
    h.u32("NFNF", (nf * nf).max(1));
    h.u32("STEPS", k.steps);
    h.u32("UNROLL", periods_per_dispatch(k.steps));
    h.u32("PERIODS", k.periods);
    h.u32("ROW", ro.len);
    h.u32("CTRL", k.ctrl);
    h.u32("P_STRIDE", po.len);
    h.u32("S_STRIDE", so.len);
    h.u32_hex("NONE", u32::MAX);
    h.u32("TIP_BODY", k.tip_body as usize);
    h.u32("WG", WORKGROUP as usize);
    h.float("H", f64::from_bits(k.dt_bits));
    h.float("HC", f64::from_bits(k.hc_bits));
    h.float("GS_TOL", gs_tol(precision));
    h.bool("ALL_DES", k.all_des);
    h.bool("STRIBECK", k.stribeck);
    for o in [po, so, ro] {
        for (name, off) in &o.names {
            h.u32(name, *off);
        }
    }
    h.arr_u32("JF_ACT", n, &k.act);
    h.arr_u32("JF_THETA", n, &k.theta);
    h.arr_u32("FR_DOF", nf.max(1), &k.fr_dof);
    h.arr_u32("HAS_DES", n, &k.has_des);
    super::chain3d::header(&k.tree, &mut h);
    super::traj::header(k.trajectory_every, k.periods, n, &k.fr_joint, &mut h);
    h.text.push_str(
        "// friction_stage's Gauss–Seidel sweep, one gs_coordinate call per friction coordinate \
         (shaders/20_compiled.wgsl).\nfn friction_sweep() {\n",
    );
    for a in 0..nf {
        let _ = writeln!(h.text, "    gs_coordinate({a}u);");
    }
    h.text.push_str("}\n");
    h
}

/// Encodes a friction spec as the kernel's `Law` (kind: 0 LuGre, 1 Coulomb–viscous,
/// 2 Stribeck: the plant's static law and the compensator's map).
fn push_law(out: &mut [f64], s: &FrictionSpec) {
    let kind = match s.kind {
        FrictionKind::Lugre => 0.0,
        FrictionKind::CoulombViscous => 1.0,
        FrictionKind::Stribeck => 2.0,
    };
    let (ep, en) = s.stiction_end.unwrap_or((0.0, 0.0));
    let v = [
        kind,
        s.positive.stiction,
        s.positive.coulomb,
        s.positive.stribeck_velocity,
        s.positive.viscous,
        s.negative.stiction,
        s.negative.coulomb,
        s.negative.stribeck_velocity,
        s.negative.viscous,
        s.sigma0,
        s.sigma1,
        if s.stiction_end.is_some() { 1.0 } else { 0.0 },
        ep,
        en,
    ];
    for (o, x) in out.iter_mut().zip(v) {
        *o = x;
    }
}

/// An f64 as an (hi, lo) pair with hi = x rounded to f32 and lo = x − hi exactly: uploaded
/// to the f32 kernels (lo rounded) hi + lo ≈ x to ~1e-14 relative; to the f64 kernels
/// hi + lo = x (a double-double pair).
pub fn pair(x: f64) -> [f64; 2] {
    let hi = x as f32 as f64;
    [hi, x - hi]
}

/// `x` as hi + lo with hi of 11 significant bits (so n · hi is exact in f32 for integers
/// |n| < 2^13) and lo the exact rest, rounded to f32 at upload for the f32 kernels (the
/// encoder resolution of the kernels' exact-count quantization, `shaders/40_control.wgsl`).
pub fn split_11(x: f64) -> [f64; 2] {
    if x == 0.0 || !x.is_finite() {
        return [x, 0.0];
    }
    let e = x.abs().log2().floor();
    let scale = (2f64).powf(10.0 - e);
    let hi = (x * scale).round() / scale;
    [hi, x - hi]
}

/// The metrics window of the recorder, s ([`crate::scenario::runner::Recorder`]).
pub fn metrics_window(sc: &Scenario) -> f64 {
    crate::scenario::metrics::metrics_window(&sc.desired, sc.spec.simulation.duration)
}

/// Packs one rollout (call [`gpu_supported`] first).
pub fn pack(sc: &Scenario, c: &Controller) -> Packed {
    pack_with(sc, c, false, None)
}

/// [`pack`]; `general`: a planar chain through the general path too (the cross-check of the
/// two on the device; the `thesis` coupling, which has no tree form, keeps the planar path);
/// `trajectory_every`: record the decimated trajectory every that many control instants
/// (`shaders/65_trajectory.wgsl`).
pub fn pack_with(
    sc: &Scenario,
    c: &Controller,
    general: bool,
    trajectory_every: Option<usize>,
) -> Packed {
    let plant = &sc.plant;
    let lay = plant.layout();
    let (n, m, nx) = (lay.n_links, lay.n_motors, lay.n_x);
    let fr = plant.friction();
    let nf = fr.len();
    // The general path (shaders/25_chain3d.wgsl) or the planar fast path.
    let tree = super::chain3d::tree_of(sc, general);
    let nb = super::chain3d::n_bodies(tree.as_ref());
    let planar = match tree {
        Some(_) => None,
        None => Some((
            plant.planar_fast().expect("planar when there is no tree"),
            crate::dynamics::compiled::planar_params(&sc.model).expect("planar"),
        )),
    };
    let hc = control_period(sc);
    let dt = plant.dt();
    let periods = (sc.spec.simulation.duration / hc).round() as usize;
    let steps = (hc / dt).round().max(1.0) as usize;

    // Parameter, state and table-row layouts.
    let [po, so, ro] = layouts(n, m, nx, nf, nb);

    // Structural choices.
    let sens = sensor_options(sc);
    let (ctrl, comp, normalized, map_measured) = match c {
        Controller::OpenLoop(_) => (0, None, false, false),
        Controller::MotorPid(_) => (1, None, false, false),
        Controller::Rigid(r) => (
            2,
            r.comp.as_ref(),
            r.gain_units == GainUnits::UnitInertia,
            false,
        ),
        Controller::Composite(r) => (
            3,
            r.comp.as_ref(),
            r.gain_units == GainUnits::UnitInertia,
            false,
        ),
        Controller::Swarm(s) => (
            4,
            s.comp.as_ref(),
            s.gain_units == GainUnits::UnitInertia,
            false,
        ),
    };
    let (comp_kind, map_measured) = match comp {
        None => (0, map_measured),
        Some(Compensator::LugrePd(l)) => (1, l.velocity == MapVelocity::Measured),
        Some(Compensator::WorkEnergy(_)) => (2, false),
    };
    let forces = plant.joint_forces();
    let act: Vec<u32> = forces.iter().map(|f| f.0 as u32).collect();
    let theta: Vec<u32> = forces
        .iter()
        .map(|f| f.1.map_or(u32::MAX, |s| s.0 as u32))
        .collect();
    let fr_dof: Vec<u32> = fr.iter().map(|f| f.dof as u32).collect();
    let has_des: Vec<u32> = sc.desired.iter().map(|d| d.is_some() as u32).collect();
    let all_des = sc.desired.iter().all(|d| d.is_some());
    let tip_body = sc.model.frames[sc.tip_frame]
        .body
        .map_or(u32::MAX, |b| b as u32);

    let unroll = periods_per_dispatch(steps);
    let rk4 = plant.integrator() == Integrator::Rk4;
    // The static Stribeck law's set-valued solve (shaders/30_friction.wgsl) is compiled only
    // into kernels of rollouts that have a Stribeck joint (llvmpipe would run its bisection
    // under a mask on every friction call otherwise).
    let stribeck = fr
        .iter()
        .any(|f| f.law.spec().kind == FrictionKind::Stribeck);
    let fr_joint: Vec<u32> = fr.iter().map(|f| f.joint as u32).collect();
    let traj_rows = super::traj::rows(trajectory_every, periods);
    let key = HeaderKey {
        n,
        m,
        nx,
        nf,
        steps,
        periods,
        ctrl,
        tip_body,
        dt_bits: dt.to_bits(),
        hc_bits: hc.to_bits(),
        all_des,
        stribeck,
        offsets: [po.clone(), so.clone(), ro.clone()],
        act,
        theta,
        fr_dof,
        has_des,
        tree: super::chain3d::header_key(sc, tree.as_ref()),
        trajectory_every,
        fr_joint,
    };
    let h = header_of(&key);
    let key = Arc::new(key);

    // Parameters.
    let mut pv = vec![0.0f64; po.len];
    let put = |pv: &mut Vec<f64>, name: &str, vals: &[f64]| {
        let o = po.get(name);
        for (i, v) in vals.iter().enumerate() {
            pv[o + i] = *v;
        }
    };
    let v2 = |v: &[Vector2<f64>]| v.iter().flat_map(|g| [g.x, g.y]).collect::<Vec<f64>>();
    match (&planar, &tree) {
        (Some((p, _)), _) => {
            put(&mut pv, "O_SIGN", &p.sign);
            put(&mut pv, "O_PA", &p.a);
            put(&mut pv, "O_PB", &p.b);
            put(&mut pv, "O_INERTIA", &p.inertia);
            put(&mut pv, "O_GRAV", &v2(&p.grav));
            let g: Vector3<f64> = plant.gravity();
            put(&mut pv, "O_G", &[g.dot(&p.e1), g.dot(&p.e2)]);
            put(&mut pv, "O_MASS_CONST", plant.mass_const());
            let (sc_c, sc_j) = plant.schur_const().expect("planar path");
            put(&mut pv, "O_SCHUR_C", sc_c);
            put(&mut pv, "O_JINV_C", sc_j);
        }
        (None, Some(t)) => {
            put(&mut pv, "O_MASS_CONST", &t.mass_const);
            super::chain3d::put_params(sc, t, |name, vals| put(&mut pv, name, vals));
        }
        (None, None) => unreachable!("one of the two paths"),
    }
    put(
        &mut pv,
        "O_SPR_K",
        &forces
            .iter()
            .map(|f| f.1.map_or(0.0, |s| s.1))
            .collect::<Vec<_>>(),
    );
    put(
        &mut pv,
        "O_SPR_D",
        &forces
            .iter()
            .map(|f| f.1.map_or(0.0, |s| s.2))
            .collect::<Vec<_>>(),
    );
    put(
        &mut pv,
        "O_DAMP",
        &forces.iter().map(|f| f.2).collect::<Vec<_>>(),
    );
    for (a, fc) in fr.iter().enumerate() {
        let o = po.get("O_FR") + LAW * a;
        push_law(&mut pv[o..o + LAW], fc.law.spec());
        let o = po.get("O_FR_MONO") + MONO * a;
        pv[o..o + MONO].copy_from_slice(&mono_of(&fc.law, dt));
    }
    let res = sens.encoder_resolution.unwrap_or(1.0);
    put(&mut pv, "O_ENC", &[res]);
    put(&mut pv, "O_ENC_SPLIT", &split_11(res));
    let alpha = sens.velocity_filter_hz.map_or(0.0, |fc| {
        1.0 - (-2.0 * std::f64::consts::PI * fc * hc).exp()
    });
    put(&mut pv, "O_ALPHA", &[alpha]);
    // The tracking observer (on, ω_o = 2π f_o rad/s), TrackingObserver::update.
    let obs = sens
        .velocity_observer_hz
        .map_or([0.0, 0.0], |fo| [1.0, 2.0 * std::f64::consts::PI * fo]);
    put(&mut pv, "O_OBS", &obs);
    put(
        &mut pv,
        "O_TLIM",
        &sens
            .torque_limit
            .iter()
            .map(|l| l.min(f32::MAX as f64))
            .collect::<Vec<_>>(),
    );
    // LimitMonitor's divergence stop: per joint (lower − span, upper + span, 10 × velocity
    // limit) of the URDF limits (unbounded without limits).
    let big = f32::MAX as f64;
    let lim: Vec<f64> = sc
        .model
        .joints
        .iter()
        .flat_map(|j| match j.limits {
            Some(l) => {
                let span = l.upper - l.lower;
                [
                    (l.lower - span).max(-big),
                    (l.upper + span).min(big),
                    (10.0 * l.velocity).min(big),
                ]
            }
            None => [-big, big, big],
        })
        .collect();
    put(&mut pv, "O_LIM", &lim);
    let mut gains = vec![0.0; 3 * n];
    let mut k0 = vec![0.0; 3 * n];
    match c {
        Controller::MotorPid(pid) => {
            for (j, g) in pid.gains.iter().enumerate() {
                gains[3 * j..3 * j + 3].copy_from_slice(&[g.kp, g.kd, g.ki]);
            }
            let ramp: Vec<f64> = pid
                .ramp
                .iter()
                .flat_map(|r| match r {
                    Some(rate) => [1.0, *rate],
                    None => [0.0, 0.0],
                })
                .collect();
            put(&mut pv, "O_RAMP", &ramp);
        }
        Controller::Rigid(r) => {
            for (j, g) in r.gains.iter().enumerate() {
                gains[3 * j..3 * j + 3].copy_from_slice(&[g.kp, g.kd, g.ki]);
            }
        }
        Controller::Composite(r) => {
            for (j, g) in r.gains.iter().enumerate() {
                gains[3 * j..3 * j + 3].copy_from_slice(&[g.kp, g.kd, g.ki]);
            }
            let fast: Vec<f64> = r
                .fast
                .iter()
                .flat_map(|f| f.map_or([0.0, 0.0], |g| [g.kp, g.kd]))
                .collect();
            put(&mut pv, "O_FAST", &fast);
            let on: Vec<f64> = r.fast.iter().map(|f| f.is_some() as u8 as f64).collect();
            put(&mut pv, "O_FAST_ON", &on);
        }
        Controller::Swarm(s) => {
            for (j, g) in s.k0.iter().enumerate() {
                gains[3 * j..3 * j + 3].copy_from_slice(g);
                k0[3 * j..3 * j + 3].copy_from_slice(g);
            }
            let crate::control::swarm::GainLaw::Proportional(law) = s.law;
            put(&mut pv, "O_SW_ALPHA", &law.alpha);
            put(&mut pv, "O_SW_BETA", &law.beta);
        }
        Controller::OpenLoop(_) => {}
    }
    put(&mut pv, "O_GAINS", &gains);
    let knom: Vec<f64> = sc
        .model
        .joints
        .iter()
        .map(|j| j.compliance.map_or(0.0, |c| c.stiffness))
        .collect();
    put(&mut pv, "O_K_NOM", &knom);
    let jm: Vec<f64> = sc.model.joints.iter().map(|j| j.rotor_inertia()).collect();
    put(&mut pv, "O_JM_NOM", &jm);
    let times = control_times(sc);
    match comp {
        Some(Compensator::LugrePd(l)) => {
            for j in 0..n {
                if let Some(s) = &l.map[j] {
                    let o = po.get("O_CMAP") + LAW * j;
                    push_law(&mut pv[o..o + LAW], s);
                    pv[po.get("O_CMAP_ON") + j] = 1.0;
                }
                pv[po.get("O_CGAIN") + 2 * j] = l.gains[j][0];
                pv[po.get("O_CGAIN") + 2 * j + 1] = l.gains[j][1];
            }
        }
        Some(Compensator::WorkEnergy(w)) => {
            for (j, &(a, b, cm, s)) in w.joints.iter().enumerate() {
                let o = po.get("O_WE") + 4 * j;
                for (i, v) in [a, b, cm, s].into_iter().enumerate() {
                    pv[o + i] = v;
                }
                // WorkEnergy::feedforward is active on a leading run of control instants.
                let kend = times
                    .iter()
                    .position(|&t| !(t >= 0.0 && (b >= 0.0 || t < -a / b)))
                    .unwrap_or(times.len());
                pv[po.get("O_WE_KEND") + j] = kend as f64;
            }
        }
        None => {}
    }
    // Planar forward kinematics of the tip on the nominal model (metrics and the swarm's E;
    // the general path's 3-D kinematics are in its own block).
    if let Some((_, fk)) = &planar {
        let proj = |v: Vector3<f64>| [v.dot(&fk.e1), v.dot(&fk.e2)];
        let q0 = vec![0.0; n];
        let poses = sc.model.body_poses(&q0);
        let origin = |i: usize| poses[i].translation.vector;
        put(&mut pv, "O_FK_SIGN", &fk.sign);
        put(&mut pv, "O_FK_O0", &proj(origin(0)));
        let mut r = vec![0.0; 2 * n];
        for i in 0..n.saturating_sub(1) {
            let d = proj(origin(i + 1) - origin(i));
            r[2 * i] = d[0];
            r[2 * i + 1] = d[1];
        }
        put(&mut pv, "O_FK_R", &r);
        let tip0 = sc.model.frame_position(&q0, sc.tip_frame);
        let c_tip = match sc.model.frames[sc.tip_frame].body {
            Some(b) => proj(tip0 - origin(b)),
            None => proj(tip0),
        };
        put(&mut pv, "O_FK_C", &c_tip);
    }
    // Choices that vary between rollouts of one kernel (runtime branches, so that one
    // compiled kernel and one dispatch serve a mixed batch).
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    put(
        &mut pv,
        "O_FLAGS",
        &[
            comp_kind as f64,
            flag(map_measured),
            flag(sens.encoder_resolution.is_some()),
            flag(sens.velocity_filter_hz.is_some()),
            flag(rk4),
            flag(normalized),
        ],
    );

    // Initial state.
    let sim = crate::scenario::build::build_simulator(sc);
    let st = initial_state(sc, &sim);
    let mut sv = vec![0.0f64; so.len];
    let put2 = |sv: &mut Vec<f64>, o: usize, x: f64| {
        let pr = pair(x);
        sv[o] = pr[0];
        sv[o + 1] = pr[1];
    };
    for i in 0..nx {
        put2(&mut sv, so.get("SO_X") + 2 * i, st.x[i]);
        put2(&mut sv, so.get("SO_V") + 2 * i, st.v[i]);
    }
    for (j, a) in lay.joints.iter().enumerate() {
        put2(&mut sv, so.get("SO_ZQL") + 2 * j, st.x[a.q]);
        put2(&mut sv, so.get("SO_ZQM") + 2 * j, st.x[a.actuated]);
    }
    for (j, v) in k0.iter().enumerate() {
        sv[so.get("SO_KST") + j] = *v;
    }

    // What the table depends on.
    let ff_ptr = match c {
        Controller::Rigid(c) => c.ff.as_ref().map(|f| Arc::as_ptr(f) as usize),
        Controller::Composite(c) => c.ff.as_ref().map(|f| Arc::as_ptr(f) as usize),
        Controller::Swarm(c) => c.ff.as_ref().map(|f| Arc::as_ptr(f) as usize),
        _ => None,
    };
    let swarm = match c {
        Controller::Swarm(s) => Some((s.update_period, s.freeze_at)),
        _ => None,
    };
    let signals = match c {
        Controller::OpenLoop(o) => format!("{:?}", o.signals),
        _ => String::new(),
    };
    let table_key = format!(
        "{ff_ptr:?}|{:?}|{signals}|{swarm:?}|{}|{}|{}|{}|{:?}",
        sc.desired,
        sc.spec.simulation.dt,
        sc.spec.simulation.duration,
        hc,
        sc.tip_frame,
        sc.model.name
    );
    Packed {
        shape: Shape {
            n,
            m,
            nf,
            tree: tree.is_some(),
            traj_rows,
            traj_row: super::traj::row_len(n),
            steps,
            p_stride: po.len,
            s_stride: so.len,
            row_stride: ro.len,
            params: po,
            state: so,
            row: ro,
            header: h,
            periods,
            unroll,
            key,
        },
        params: pv,
        state: sv,
        table_key,
    }
}

/// The table of control instants of a group (built from any one of its rollouts).
pub fn table(shape: &Shape, sc: &Scenario, c: &Controller) -> Vec<f64> {
    let n = shape.n;
    let ro = &shape.row;
    let times = control_times(sc);
    let stride = shape.row_stride;
    let mut out = vec![0.0f64; stride * (shape.periods + 1)];
    let window = metrics_window(sc);
    // The desired tip: in-plane coordinates on the planar path, base-frame xyz on the general.
    let fk = (!shape.tree)
        .then(|| crate::dynamics::compiled::planar_params(&sc.model).expect("planar path"));
    let ff = match c {
        Controller::Rigid(c) => c.ff.clone(),
        Controller::Composite(c) => c.ff.clone(),
        Controller::Swarm(c) => c.ff.clone(),
        _ => None,
    };
    let mut last_update = f64::NEG_INFINITY;
    let mut qd = vec![0.0; n];
    for k in 0..=shape.periods {
        let t = times[k];
        let r = &mut out[k * stride..(k + 1) * stride];
        r[ro.get("R_T")] = t;
        r[ro.get("R_DT")] = if k == 0 { 0.0 } else { t - times[k - 1] };
        r[ro.get("R_WINDOW")] = if t < window - 1e-12 { 1.0 } else { 0.0 };
        // SwarmController::update's gain-update test on the runner's clock.
        r[ro.get("R_SWARM")] = -1.0;
        if let Controller::Swarm(s) = c
            && t < s.freeze_at
            && t - last_update >= s.update_period - 1e-12
        {
            let step = if last_update.is_finite() {
                t - last_update
            } else {
                0.0
            };
            last_update = t;
            r[ro.get("R_SWARM")] = step;
        }
        for (j, d) in sc.desired.iter().enumerate() {
            if let Some(traj) = d {
                let s = traj.sample(t);
                let pr = pair(s.pos);
                r[ro.get("R_POS") + 2 * j] = pr[0];
                r[ro.get("R_POS") + 2 * j + 1] = pr[1];
                r[ro.get("R_VEL") + j] = s.vel;
                qd[j] = s.pos;
            }
        }
        if sc.desired.iter().all(|d| d.is_some()) {
            let p = sc.model.frame_position(&qd, sc.tip_frame);
            let o = ro.get("R_TIP");
            match &fk {
                Some(fk) => {
                    r[o] = p.dot(&fk.e1);
                    r[o + 1] = p.dot(&fk.e2);
                }
                None => {
                    for a in 0..3 {
                        r[o + a] = p[a];
                    }
                }
            }
        }
        if let Some(row) = ff.as_ref().and_then(|f| f.row_at(k, t)) {
            for j in 0..n {
                r[ro.get("R_TAU") + j] = row.tau_rigid[j];
                r[ro.get("R_SIGMA") + j] = row.sigma[j];
                r[ro.get("R_SIGMA_DOT") + j] = row.sigma_dot[j];
                r[ro.get("R_SIGMA_DDOT") + j] = row.sigma_ddot[j];
            }
            for i in 0..n * n {
                r[ro.get("R_MRIGID") + i] = row.m_rigid[i];
            }
        }
        if let Controller::OpenLoop(o) = c {
            for (j, s) in o.signals.iter().enumerate() {
                r[ro.get("R_OPEN") + j] = s.sample(t).pos;
            }
        }
    }
    out
}

impl Shape {
    /// What the kernel of this shape is specialized on.
    pub fn key(&self) -> &HeaderKey {
        &self.key
    }
    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.n
    }
    /// Number of motor coordinates.
    pub fn n_motors(&self) -> usize {
        self.m
    }
    /// Number of friction coordinates.
    pub fn n_friction(&self) -> usize {
        self.nf
    }
    /// Offset of a named state entry.
    pub fn state_offset(&self, name: &str) -> usize {
        self.state.get(name)
    }
}

#[cfg(test)]
mod tests {
    use super::split_11;

    #[test]
    fn split_11_products_exact_in_f32() {
        for &r in &[0.0015, 1e-4, 2.0 * std::f64::consts::PI / 4096.0, 0.37] {
            let [hi, lo] = split_11(r);
            // Exact in f64 (the f64 kernels); with lo rounded to f32 (the f32 kernels):
            // |lo| ≤ 2^-11 |r|, 2^-24 relative: |hi + lo − r| ≤ 2^-35 |r|.
            assert_eq!(hi + lo, r);
            let lo32 = lo as f32 as f64;
            assert!(
                ((hi + lo32) - r).abs() <= 2.92e-11 * r,
                "{r}: {hi} + {lo32}"
            );
            let h = hi as f32;
            assert_eq!(h as f64, hi);
            for n in [1.0f32, 3.0, 777.0, 4095.0, 8191.0, -8191.0] {
                // exact: the f32 product equals the f64 product
                assert_eq!((n * h) as f64, n as f64 * hi, "{r} × {n}");
            }
        }
    }

    /// The header writer's text and its record of the `u32` constants (what the loop
    /// write-out takes instead of parsing the text), in the kernel's float type.
    #[test]
    fn header_writer_records_what_it_writes() {
        use super::*;
        let mut h = Header::new(Precision::F64);
        h.u32("N", 2);
        h.u32_hex("NONE", u32::MAX);
        h.float("H", 1e-4);
        h.float("G", 9.0);
        h.bool("T", true);
        h.arr_u32("A", 3, &[1]);
        assert_eq!(
            h.text,
            "const N: u32 = 2u;\nconst NONE: u32 = 0xffffffffu;\nconst H: f64 = 0.0001;\n\
             const G: f64 = 9.0;\nconst T: bool = true;\n\
             var<private> A: array<u32, 3> = array<u32, 3>(1u, 0u, 0u);\n"
        );
        assert_eq!(h.u32s.len(), 2);
        assert_eq!(h.u32s["N"], 2);
        assert_eq!(h.u32s["NONE"], 0xffff_ffff);
        let mut h = Header::new(Precision::F32);
        h.float("GS_TOL", gs_tol(Precision::F32));
        assert_eq!(h.text, "const GS_TOL: f32 = 1e-6;\n");
    }

    /// The TRLFJ swarm + LuGre period (10 steps of 1e-4 s at 1 kHz): its friction stage alone
    /// may take 50 sweeps × (2 coordinates × (2 + 49 Newton passes) + 10) = 5600 back-edges
    /// per step, so a static budget allows one period per dispatch, and the step cap 204.
    #[test]
    fn static_backedge_budget_allows_one_trlfj_lugre_period() {
        use super::*;
        let model =
            crate::model::urdf::load_str(include_str!("../../../urdf/trlfj.urdf"), "trlfj.urdf")
                .expect("URDF");
        let text = include_str!("../../../scenarios/trlfj_swarm.toml")
            .replace("duration = 5", "duration = 0.05");
        let spec = crate::scenario::parse_spec(&text, "trlfj_swarm.toml").expect("spec");
        let sc = Scenario::assemble(spec, "trlfj_swarm.toml".into(), model).expect("scenario");
        let c = crate::scenario::build::build_controller(&sc).expect("controller");
        let p = pack(&sc, &c);
        assert_eq!(p.shape.steps, 10);
        let b = backedge_bound_per_period(&p.shape);
        assert!((10 * 5600..LOOP_LIMITER).contains(&b), "{b}");
        assert_eq!(LOOP_LIMITER / b, 1);
        assert_eq!(periods_per_dispatch(p.shape.steps), 204);
    }

    /// The header is a function of its key: rollouts of one shape share the text (one
    /// allocation), a changed step gives another header, and the text names the same
    /// constants whether it came from the memo or not. The friction coordinates carry the
    /// LuGre slope bound (on, and the kernels' coefficients).
    #[test]
    fn header_memo_and_slope_bound_block() {
        use super::*;
        let model =
            crate::model::urdf::load_str(include_str!("../../../urdf/trlfj.urdf"), "trlfj.urdf")
                .expect("URDF");
        let build = |dt: &str| {
            let text = include_str!("../../../scenarios/trlfj_swarm.toml")
                .replace("duration = 5", "duration = 0.05")
                .replace("dt = 1e-4", dt);
            let spec = crate::scenario::parse_spec(&text, "trlfj_swarm.toml").expect("spec");
            let sc =
                Scenario::assemble(spec, "trlfj_swarm.toml".into(), model.clone()).expect("sc");
            let c = crate::scenario::build::build_controller(&sc).expect("controller");
            (sc, c)
        };
        let (a, ca) = build("dt = 1e-4");
        let (b, cb) = build("dt = 5e-5");
        let pa = pack(&a, &ca);
        let pa2 = pack(&a, &ca);
        let pb = pack(&b, &cb);
        let pa3 = pack(&a, &ca);
        assert!(std::sync::Arc::ptr_eq(&pa.shape.header, &pa2.shape.header));
        assert_eq!(pa.shape.header, pa3.shape.header);
        assert_ne!(pa.shape.header, pb.shape.header);
        assert!(pa.shape.header.contains("const H: f32 = 0.0001;"));
        assert!(pb.shape.header.contains("const H: f32 = 5e-5;"));
        // the memo's text is header() of the key, not a stale one
        assert!(pb.shape.header.contains("const STEPS: u32 = 20u;"));
        let o = pa.shape.params.get("O_FR_MONO");
        for (i, f) in a.plant.friction().iter().enumerate() {
            let m = &pa.params[o + MONO * i..o + MONO * (i + 1)];
            let c = f
                .law
                .lugre_slope_bound_cells(1e-4, MONO_CELLS)
                .expect("LuGre")
                .coefficients();
            assert_eq!(m[0], 1.0);
            assert_eq!(&m[1..], &c[..]);
        }
    }
}
