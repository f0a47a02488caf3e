//! GPU kernels against the CPU batch runner (f32 on the device, f64 on the CPU).
//!
//! Tests that need an adapter skip, saying why, when there is none — unless
//! `FLEXARM_REQUIRE_GPU=1` (CI, with the software Vulkan device), where they fail.
//!
//! Built without the `f64` feature only: the feature switches rapier's precision, and neither
//! the kernels nor the native CPU runner they are checked against use rapier, so CI's second
//! pass (`--no-default-features --features rapier-f64`, `.ci/run`) would repeat these tests
//! identically (minutes of kernel compilation on llvmpipe).
#![cfg(not(feature = "rapier-f64"))]
// The GPU batch kernels: need the `gpu` feature.
#![cfg(feature = "gpu")]

use flexarm::batch::gpu::{GpuContext, GpuJob, SplitLimits, gpu_supported, run_batch};
use flexarm::batch::rollout::{RolloutRecord, run_rollout};
use flexarm::control::Controller;
use flexarm::model::urdf;
use flexarm::scenario::build::build_controller;
use flexarm::scenario::{Scenario, parse_spec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "common/gpu_context.rs"]
mod gpu_context;
use gpu_context::context;
#[path = "common/validation.rs"]
mod validation;
use validation::{Check, record_gpu};

/// The adapter a registry entry names: its name and driver (llvmpipe's name carries the LLVM
/// version and vector width, its driver the Mesa version).
fn adapter_of(ctx: &GpuContext) -> String {
    format!("{} ({})", ctx.info().name, ctx.info().driver)
}

const TRLFJ: &str = include_str!("../urdf/trlfj.urdf");
const SRLFJ: &str = include_str!("../urdf/srlfj.urdf");

fn assemble(text: &str, urdf_text: &str) -> Scenario {
    let model = urdf::load_str(urdf_text, "test.urdf").expect("URDF");
    let spec = parse_spec(text, "test.toml").unwrap_or_else(|e| panic!("{e}\n{text}"));
    Scenario::assemble(spec, "test.toml".into(), model).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// Controller kinds of the comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    OpenLoop,
    Rigid,
    Composite,
    Swarm,
    /// `Controller::MotorPid` (the identification experiments' motor PID, no scenario kind):
    /// the scenario's controller is open loop, and [`controller_of`] builds the PID from its
    /// `[identification] pid_bandwidth_hz` as `identify` does.
    MotorPid,
}

/// Friction of the plant in a random rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fric {
    Lugre,
    CoulombViscous,
    None,
    /// The static Stribeck law on the shoulder; Stribeck or LuGre on the elbow.
    Stribeck,
}

/// What a random batch varies beyond the controller kind (the plain batch: `default()`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct BatchOptions {
    /// URDF effort saturation (the default, on).
    saturate: bool,
    /// Every rollout realistic, with the tracking observer (`velocity_observer_hz`) in place
    /// of the filtered difference.
    observer: bool,
    /// Every rollout with Stribeck friction ([`Fric::Stribeck`]).
    stribeck: bool,
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            saturate: true,
            observer: false,
            stribeck: false,
        }
    }
}

/// A random TRLFJ scenario (seeded): gains, friction levels, targets, coupling, integrator,
/// realistic loop (1 kHz ZOH, 0.0015 rad encoders, 50 Hz filter or, with `observer`, a
/// 20–100 Hz tracking observer, torque limits) or ideal.
fn random_scenario(
    kind: Kind,
    fric: Fric,
    realistic: bool,
    saturate: bool,
    observer: bool,
    rng: &mut ChaCha8Rng,
) -> String {
    let u = |rng: &mut ChaCha8Rng, a: f64, b: f64| rng.random_range(a..b);
    let coupling = ["full", "reduced", "thesis"][rng.random_range(0..3)];
    let integrator = if rng.random_bool(0.7) {
        "rk4"
    } else {
        "semi_implicit_euler"
    };
    // `saturate`: URDF effort saturation (the default; the tests run with it on). With it on,
    // more rollouts differ beyond 1 % (llvmpipe: composite 48, rigid 16 of 256, against 24
    // and 8 without); the added ones are rollouts where the CPU's own result moves beyond 1 %
    // when the initial state moves by 1e-13 rad (24 of the 25 composite ones), see
    // `check_kind` and README "GPU backend".
    let mut t = format!(
        "name = \"r\"\nrobot = \"x.urdf\"\ntip_link = \"tip\"\n[simulation]\ndt = 1e-4\n\
         duration = 0.6\nrotor_coupling = \"{coupling}\"\nintegrator = \"{integrator}\"\n[plant]\nurdf_effort_limits = {saturate}\n"
    );
    if realistic {
        t += "control_rate_hz = 1000\nencoder_resolution_rad = 0.0015\n";
        if observer {
            // Below 132 Hz: at 1 kHz sampling the observer's error dynamics are stable only
            // for ω_o h < 0.83 (Jury: 4 − 4 ω_o h − (ω_o h)² > 0).
            t += &format!("velocity_observer_hz = {}\n", u(rng, 20.0, 100.0));
        } else {
            t += "velocity_filter_hz = 50\n";
        }
        t += &format!(
            "current_limit_a = {{ shoulder = {}, elbow = {} }}\n\
             torque_constant_nm_per_a = {{ shoulder = 1.0, elbow = 1.0 }}\n",
            u(rng, 3.0, 20.0),
            u(rng, 2.0, 10.0)
        );
    } else if kind != Kind::OpenLoop {
        // Ideal sensors, same 1 kHz sampling (one kernel for the whole batch).
        t += "control_rate_hz = 1000\n";
    }
    match fric {
        Fric::None => t += "friction = \"none\"\n",
        Fric::Lugre => {
            for j in ["shoulder", "elbow"] {
                t += &format!("[plant.true_friction.{j}]\nscale = {}\n", u(rng, 0.3, 1.5));
                if rng.random_bool(0.5) {
                    t += &format!("stiction_end = {}\n", u(rng, 0.2, 0.8));
                }
            }
        }
        Fric::Stribeck => {
            // The presets' levels and Stribeck velocities, scaled, as a static map.
            for j in ["shoulder", "elbow"] {
                let model = if j == "shoulder" || rng.random_bool(0.5) {
                    "stribeck"
                } else {
                    "lugre"
                };
                t += &format!(
                    "[plant.true_friction.{j}]\nmodel = \"{model}\"\nscale = {}\n",
                    u(rng, 0.3, 1.5)
                );
            }
        }
        Fric::CoulombViscous => {
            for j in ["shoulder", "elbow"] {
                t += &format!(
                    "[plant.true_friction.{j}]\nmodel = \"coulomb_viscous\"\ncoulomb = {}\n\
                     viscous = {}\n",
                    u(rng, 0.1, 1.5),
                    u(rng, 0.0, 3.0)
                );
            }
        }
    }
    let comp = match rng.random_range(0..3) {
        0 => "{ kind = \"none\" }".to_string(),
        1 => format!(
            "{{ kind = \"lugre_pd\", velocity = \"{}\", gains = {{ shoulder = [{}, {}], elbow = [{}, {}] }} }}",
            if rng.random_bool(0.5) {
                "desired"
            } else {
                "measured"
            },
            u(rng, 100.0, 600.0),
            u(rng, 10.0, 50.0),
            u(rng, 5.0, 30.0),
            u(rng, 2.0, 10.0)
        ),
        _ => format!(
            "{{ kind = \"work_energy\", a = {{ shoulder = {}, elbow = {} }}, b = {{ shoulder = {}, elbow = {} }} }}",
            u(rng, 0.0, 1.0),
            u(rng, 0.0, 0.5),
            -u(rng, 0.5, 4.0),
            -u(rng, 0.5, 4.0)
        ),
    };
    let g = |rng: &mut ChaCha8Rng, kp: f64, kd: f64| {
        format!(
            "[{}, {}, {}]",
            kp * u(rng, 0.7, 1.3),
            kd * u(rng, 0.7, 1.3),
            u(rng, 0.0, 2.0)
        )
    };
    let model = ["full", "reduced"][rng.random_range(0..2)];
    t += "[controller]\n";
    match kind {
        Kind::OpenLoop => {
            t += &format!(
                "kind = \"open_loop\"\ntorque = {{ shoulder = {}, elbow = {} }}\n",
                u(rng, -3.0, 3.0),
                u(rng, -1.0, 1.0)
            )
        }
        Kind::Rigid => {
            t += &format!(
                "kind = \"rigid\"\nmodel = \"{model}\"\ngains = {{ shoulder = {}, elbow = {} }}\ncompensator = {comp}\n",
                g(rng, 300.0, 40.0),
                g(rng, 60.0, 5.0)
            )
        }
        Kind::Composite => {
            t += &format!(
                "kind = \"composite\"\nmodel = \"{model}\"\ngains = {{ shoulder = {}, elbow = {} }}\n\
                 fast_kp = {}\ncompensator = {comp}\n",
                g(rng, 300.0, 40.0),
                g(rng, 60.0, 5.0),
                u(rng, 0.5, 2.0)
            )
        }
        Kind::MotorPid => {
            t += &format!(
                "kind = \"open_loop\"\n[identification]\n\
                 pid_bandwidth_hz = {{ shoulder = {}, elbow = {} }}\n",
                u(rng, 5.0, 30.0),
                u(rng, 5.0, 30.0)
            )
        }
        Kind::Swarm => {
            t += &format!(
                "kind = \"swarm\"\nmodel = \"{model}\"\ninitial_gains = {{ shoulder = {}, elbow = {} }}\n\
                 alpha = [{a}, {a}, {a}]\nbeta = [{b}, {b}, {b}]\nupdate_period = {}\ncompensator = {comp}\n",
                g(rng, 300.0, 40.0),
                g(rng, 60.0, 5.0),
                [0.001, 0.002, 0.005][rng.random_range(0..3)],
                a = u(rng, 0.0, 100.0),
                b = u(rng, 0.0, 100.0),
            )
        }
    }
    t += &format!(
        "[trajectory]\nshoulder = {{ kind = \"polynomial\", order = 9, target = {}, duration = 0.5 }}\n\
         elbow = {{ kind = \"polynomial\", order = 9, target = {}, duration = 0.5 }}\n",
        u(rng, -1.0, 1.0),
        u(rng, -1.0, 1.0)
    );
    if kind == Kind::OpenLoop {
        // The open-loop rollouts keep the desired motion for their metrics only.
        t = t.replace("duration = 0.5", "duration = 0.4");
    }
    t
}

/// Largest deviation of a GPU metric from its CPU value beyond 1e-5 absolute, relative.
#[derive(Debug, Default)]
struct Gap {
    compared: usize,
    max_rel: f64,
    worst: String,
    failures: Vec<String>,
    stability_mismatch: Vec<String>,
    unstable_both: usize,
    rollouts_beyond: Vec<usize>,
    max_divergence_dt: f64,
    joint_mismatch: usize,
    /// Compare without asserting (the CPU against itself, perturbed): a stability or
    /// divergence-time mismatch is listed in `mismatched` instead.
    lenient: bool,
    mismatched: Vec<usize>,
}

fn compare_records(
    i: usize,
    sc: &Scenario,
    cpu: &RolloutRecord,
    gpu: &RolloutRecord,
    gap: &mut Gap,
    label: &str,
) {
    let spans: std::collections::BTreeMap<String, f64> = sc
        .model
        .joints
        .iter()
        .zip(&sc.desired)
        .filter_map(|(j, d)| {
            let r = d.as_ref()?;
            Some((
                j.name.clone(),
                r.sample(r.final_time()).pos - r.sample(0.0).pos,
            ))
        })
        .collect();
    let before = gap.failures.len();
    compare_inner(i, &spans, cpu, gpu, gap, label);
    if gap.failures.len() > before {
        gap.rollouts_beyond.push(i);
    }
}

fn compare_inner(
    i: usize,
    spans: &std::collections::BTreeMap<String, f64>,
    cpu: &RolloutRecord,
    gpu: &RolloutRecord,
    gap: &mut Gap,
    label: &str,
) {
    if gap.lenient
        && (cpu.stable != gpu.stable
            || (!cpu.stable
                && (cpu.unstable_t_s.unwrap() - gpu.unstable_t_s.unwrap()).abs()
                    > 0.1 * cpu.unstable_t_s.unwrap().max(1e-3)))
    {
        gap.mismatched.push(i);
        return;
    }
    if cpu.stable != gpu.stable {
        gap.stability_mismatch.push(format!(
            "{label} #{i}: cpu stable {} (t {:?}), gpu stable {} (t {:?})",
            cpu.stable, cpu.unstable_t_s, gpu.stable, gpu.unstable_t_s
        ));
        return;
    }
    if !cpu.stable {
        // Both diverged: the divergence time within 10 % (the growth is exponential from
        // state differences of f32 size, so the bound 1e6 is crossed up to a few ms apart:
        // measured 7.6 % at worst); the first coordinate over the bound may
        // differ when two grow together (counted).
        let (tc, tg) = (cpu.unstable_t_s.unwrap(), gpu.unstable_t_s.unwrap());
        assert!(
            (tc - tg).abs() <= 0.1 * tc.max(1e-3),
            "{label} #{i}: divergence at {tc} s (cpu) vs {tg} s (gpu)"
        );
        gap.unstable_both += 1;
        gap.max_divergence_dt = gap.max_divergence_dt.max((tc - tg).abs());
        if cpu.unstable_joint != gpu.unstable_joint {
            gap.joint_mismatch += 1;
        }
        return;
    }
    assert_eq!(cpu.steps, gpu.steps, "{label} #{i}: steps");
    assert_eq!(
        cpu.metrics.keys().collect::<Vec<_>>(),
        gpu.metrics.keys().collect::<Vec<_>>(),
        "{label} #{i}: metric names"
    );
    for (k, c) in &cpu.metrics {
        let g = gpu.metrics[k];
        let d = (g - c).abs();
        gap.compared += 1;
        // 1e-5 absolute in the metric's base unit (rad, m); the percentages are errors over
        // the joint's span × 100, so their absolute floor is 1e-5 rad · 100 / |span|.
        let floor = match k
            .strip_suffix("_pct")
            .and_then(|s| s.strip_prefix("joints."))
        {
            Some(rest) => {
                let joint = rest.split('.').next().unwrap_or("");
                1e-5 * 100.0 / spans.get(joint).copied().unwrap_or(1.0).abs()
            }
            None => 1e-5,
        };
        if d > floor {
            let rel = d / c.abs();
            if rel > gap.max_rel {
                gap.max_rel = rel;
                gap.worst = format!("{label} #{i} {k}: cpu {c:e} gpu {g:e}");
            }
            if rel > 0.01 {
                gap.failures.push(format!(
                    "{label} #{i} {k}: cpu {c:e} gpu {g:e} ({:.2} %)",
                    rel * 100.0
                ));
            }
        }
    }
}

/// The controller of a random rollout: the scenario's, or for [`Kind::MotorPid`] batches (an
/// `[identification]` section) the motor PID of `identify` (`PidGains::for_inertia` with the
/// rotor inertia of the compliant joint and the section's bandwidth).
fn controller_of(sc: &Scenario) -> Controller {
    use flexarm::control::pid::{MotorPid, PidGains};
    match &sc.spec.identification {
        Some(id) => Controller::MotorPid(MotorPid::new(
            sc.model
                .joints
                .iter()
                .map(|j| {
                    assert!(j.is_compliant());
                    PidGains::for_inertia(j.rotor_inertia(), id.pid_bandwidth_hz.get(&j.name))
                })
                .collect(),
        )),
        None => build_controller(sc).expect("controller"),
    }
}

/// The CPU run of one rollout under [`controller_of`] (`run_rollout` for the scenario kinds;
/// the native runner's loop with the motor PID otherwise).
fn cpu_record(sc: &Scenario) -> RolloutRecord {
    use flexarm::batch::rollout::record_of;
    use flexarm::control::plant::{NativePlant, SensedPlant};
    use flexarm::scenario::runner;
    if sc.spec.identification.is_none() {
        return run_rollout(sc).expect("cpu");
    }
    let sim = runner::build_simulator(sc);
    let st = runner::initial_state(sc, &sim);
    let info = runner::BackendInfo {
        backend: "native".into(),
        rotor_coupling: sim.dynamics().variant().name().to_string(),
        integrator: sim.integrator().name().to_string(),
    };
    let native = NativePlant::new(sim, st).with_tip_frame(sc.tip_frame);
    let mut plant = SensedPlant::new(native, runner::sensor_options(sc));
    let opts = runner::RunOptions {
        progress: false,
        record: runner::Recording::Off,
        no_histories: true,
    };
    record_of(&runner::run_loop(sc, &mut plant, &controller_of(sc), info, opts).summary)
}

fn run_both(ctx: &GpuContext, scs: &[Scenario]) -> (Vec<RolloutRecord>, Vec<RolloutRecord>) {
    let cs: Vec<Controller> = scs.iter().map(controller_of).collect();
    let jobs: Vec<GpuJob> = scs
        .iter()
        .zip(&cs)
        .map(|(s, c)| {
            gpu_supported(s, c).expect("supported");
            GpuJob {
                scenario: s,
                controller: c,
            }
        })
        .collect();
    let gpu: Vec<RolloutRecord> = run_batch(ctx, &jobs)
        .expect("device")
        .into_iter()
        .map(|r| r.expect("rollout"))
        .collect();
    let cpu: Vec<RolloutRecord> = scs.iter().map(cpu_record).collect();
    (cpu, gpu)
}

fn random_batch(kind: Kind, count: usize, seed: u64) -> Vec<Scenario> {
    random_batch_with(kind, count, seed, BatchOptions::default(), 0.0)
}

/// [`random_batch`] with the options and the initial link positions moved by `perturb` rad
/// (shoulder +, elbow −; 0: the plain batch).
fn random_batch_with(
    kind: Kind,
    count: usize,
    seed: u64,
    opts: BatchOptions,
    perturb: f64,
) -> Vec<Scenario> {
    random_texts(kind, count, seed, opts, perturb)
        .iter()
        .map(|t| assemble(t, TRLFJ))
        .collect()
}

/// The scenario texts of [`random_batch_with`].
fn random_texts(
    kind: Kind,
    count: usize,
    seed: u64,
    opts: BatchOptions,
    perturb: f64,
) -> Vec<String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|i| {
            let fric = if opts.stribeck {
                Fric::Stribeck
            } else {
                [Fric::Lugre, Fric::None, Fric::CoulombViscous][i % 3]
            };
            let realistic = opts.observer || (i / 3) % 2 == 0;
            let mut t = random_scenario(
                kind,
                fric,
                realistic,
                opts.saturate,
                opts.observer,
                &mut rng,
            );
            if perturb != 0.0 {
                t += &format!(
                    "[initial]\nq_link = {{ shoulder = {perturb:e}, elbow = {:e} }}\n",
                    -perturb
                );
            }
            t
        })
        .collect()
}

/// The initial-state perturbation of the CPU's own sensitivity run, rad: about one f32 ulp of
/// a link angle near 1 rad (ulp(1.0f32) = 1.2e-7), the least an f32 kernel perturbs a rollout
/// by (its parameters alone are rounded by up to 6e-8 relative).
const F32_PERTURBATION: f64 = 1e-7;

/// The controller kind's name in test names and registry ids.
fn kind_name(kind: Kind) -> &'static str {
    match kind {
        Kind::OpenLoop => "open_loop",
        Kind::Rigid => "rigid",
        Kind::Composite => "composite",
        Kind::Swarm => "swarm",
        Kind::MotorPid => "motor_pid",
    }
}

/// GPU against CPU over 256 random rollouts of `kind` (URDF effort saturation on, the
/// default). A rollout whose metrics differ beyond 1 % / 1e-5 must be one where the CPU
/// itself differs beyond 1 % from its own run with the initial link positions moved by
/// [`F32_PERTURBATION`]; at most `max_gpu_only` rollouts may break that rule (counted and
/// listed), and stability flags must all agree.
fn check_kind(kind: Kind, seed: u64, max_gpu_only: usize) {
    check_kind_with(kind, seed, max_gpu_only, 256, BatchOptions::default());
}

/// [`check_kind`] over `count` rollouts of a batch with the options.
fn check_kind_with(kind: Kind, seed: u64, max_gpu_only: usize, count: usize, opts: BatchOptions) {
    let Some(ctx) = context() else { return };
    let scs = random_batch_with(kind, count, seed, opts, 0.0);
    let label = if opts == BatchOptions::default() {
        format!("{kind:?}")
    } else {
        format!("{kind:?} {opts:?}")
    };
    let (cpu, gpu) = run_both(&ctx, &scs);
    let mut gap = Gap::default();
    for (i, (c, g)) in cpu.iter().zip(&gpu).enumerate() {
        compare_records(i, &scs[i], c, g, &mut gap, &label);
    }
    // The CPU against itself, perturbed: which rollouts are this sensitive in f64.
    let moved = random_batch_with(kind, count, seed, opts, F32_PERTURBATION);
    let cpu_moved: Vec<RolloutRecord> = moved.iter().map(cpu_record).collect();
    let mut own = Gap {
        lenient: true,
        ..Default::default()
    };
    for (i, (c, m)) in cpu.iter().zip(&cpu_moved).enumerate() {
        compare_records(i, &scs[i], c, m, &mut own, "cpu-moved");
    }
    let sensitive = |i: &usize| own.rollouts_beyond.contains(i) || own.mismatched.contains(i);
    let gpu_only: Vec<usize> = gap
        .rollouts_beyond
        .iter()
        .copied()
        .filter(|i| !sensitive(i))
        .collect();
    let unstable = cpu.iter().filter(|r| !r.stable).count();
    eprintln!(
        "{label}: {} metrics compared, {unstable} unstable on the CPU, max relative gap beyond 1e-5 \
         absolute {:.3e} ({}), stability mismatches {}; diverged on both: {} (divergence \
         times up to {:.2e} s apart, first diverging joint differs in {})",
        gap.compared,
        gap.max_rel,
        gap.worst,
        gap.stability_mismatch.len(),
        gap.unstable_both,
        gap.max_divergence_dt,
        gap.joint_mismatch
    );
    eprintln!(
        "{label}: rollouts with a metric beyond 1 %: GPU vs CPU {} {:?}; CPU vs CPU moved by \
         {F32_PERTURBATION:e} rad {} (+{} stability flips); GPU-only {} {gpu_only:?}",
        gap.rollouts_beyond.len(),
        gap.rollouts_beyond,
        own.rollouts_beyond.len(),
        own.mismatched.len(),
        gpu_only.len(),
    );
    for i in &gpu_only {
        for f in gap
            .failures
            .iter()
            .filter(|f| f.contains(&format!(" #{i} ")))
        {
            eprintln!("  {f}");
        }
    }
    // Measured on llvmpipe (saturation on): GPU-only Swarm 3 (4 with the friction solve
    // before the slope-bound start and the early Gauss–Seidel stop), Rigid 4, Composite 6,
    // OpenLoop 1 of 256 (their metrics 1–5 % apart, but composite #148: 15 % of an 8e-5 rad
    // error, 1.1e-5 rad, just above the floor; the open-loop free swing #213 3.6 %). Before
    // the LuGre solve's final Newton update (`lugre_newton`, 30_friction.wgsl) two open-loop
    // free swings with end stiction were 2–8 % apart (#138, #204) and swarm had 5. About half
    // of the closed-loop ones are CPU-sensitive too, only under other initial perturbations
    // (signs (−, +) or (+, +), sizes 3e-8–3e-7 rad, or 1e-8 on the shoulder alone: swarm 4 of
    // those 5, composite 3 of 6, rigid 1 of 4); the open-loop ones under none of them
    // (#213: a motion-phase rest test that the CPU misses by 4.5 % and f32 cannot resolve,
    // `open_loop_213_is_a_rest_test_near_threshold`).
    // The bounds add ≈ 30 % for other devices' rounding (fused multiply-adds differ).
    assert!(
        gpu_only.len() <= max_gpu_only,
        "{} rollouts beyond 1 % on the GPU that the CPU does not reach under a \
         {F32_PERTURBATION:e} rad perturbation (bound {max_gpu_only}): {gpu_only:?}",
        gpu_only.len(),
    );
    assert!(
        gap.stability_mismatch.is_empty(),
        "{:#?}",
        gap.stability_mismatch
    );
    if opts == BatchOptions::default() && count == 256 {
        let name = kind_name(kind);
        record_gpu(
            &adapter_of(&ctx),
            Check {
                id: &format!("gpu-f32-trlfj-{}", name.replace('_', "-")),
                claim: &format!(
                    "WGSL kernels in f32, 256 random TRLFJ {name} rollouts (LuGre, \
                     Coulomb–viscous or no friction; ideal or realistic plant); stability \
                     flags all equal"
                ),
                against: "the CPU runner (f64) on the same rollouts, and the CPU's own run with \
                          the start moved by 1e-7 rad (one f32 ulp)",
                test: &format!("tests/gpu.rs {name}_matches_cpu"),
                gap: "rollouts with a metric beyond 1 % that the moved CPU run does not reach",
                measured: gpu_only.len() as f64,
                bound: max_gpu_only as f64,
            },
        );
    }
}

#[test]
fn swarm_matches_cpu() {
    check_kind(Kind::Swarm, 1, 7);
}

#[test]
fn rigid_matches_cpu() {
    check_kind(Kind::Rigid, 2, 6);
}

#[test]
fn composite_matches_cpu() {
    check_kind(Kind::Composite, 3, 8);
}

#[test]
fn open_loop_matches_cpu() {
    check_kind(Kind::OpenLoop, 4, 3);
}

/// The motor PID of the identification experiments (`Controller::MotorPid`; the issue's
/// "PID"), 5–30 Hz bandwidths on the motor coordinates, 256 rollouts of the same random
/// plants. Measured on llvmpipe: none diverged, 1 rollout beyond 1 % (#97, an elbow final
/// error 1.4 % apart, which the CPU's own perturbed run also moves beyond 1 %; the CPU moves
/// 14 beyond 1 % under the perturbation), GPU-only 0; bound 2 for other devices' rounding.
/// 45 s wall on this loaded 2-core machine (one more kernel shape: the controller kind is a
/// header constant).
#[test]
fn motor_pid_matches_cpu() {
    check_kind(Kind::MotorPid, 5, 2);
}

/// Open-loop #213 of [`open_loop_matches_cpu`]'s batch (seed 4: `thesis` coupling, RK4, LuGre
/// with `stiction_end` on both joints, ideal sensors), its one GPU-only rollout beyond 1 %:
/// the f32 kernels' elbow final error is −0.14336 rad against the CPU's −0.13840 (3.6 %), and
/// the CPU does not move under any initial-state perturbation tried. The cause is a discrete
/// event on a threshold that f32 cannot resolve, not a state that f32 loses: the elbow motor
/// sticks at 0.24 s (the link swings on the spring), its creep velocity crosses zero at
/// 0.4365 s, and there the CPU's speed is 1.045e-9 rad/s, 4.5 % above the rest test of
/// `FrictionLaw::motion_phase` (speed < 1e-9 rad/s ends the deceleration phase, and with it
/// the `stiction_end` level). The CPU just misses the test and keeps the end stiction; the
/// f32 kernel's speed there is 0 (its stuck-joint speed is v_free − w τ, a difference of
/// nearly equal f32 values: over the stick, 0.25–0.436 s, it is 7e-10 rad/s RMS and 3.3e-9 at
/// most from the CPU's, in steps of 2^-31 = 4.7e-10), so it passes the test, takes the start
/// stiction, and the motor breaks away at 0.44 s. Measured on llvmpipe: the f64 kernels with
/// the rest test moved from 1e-9 to 1.1e-9 rad/s (edited kernel files) give the f32 result
/// (−0.1433590), with 0.95e-9 the CPU's. The stuck joint's friction torque is 1.2e-6 N·m
/// (2e-6 relative) apart between f32 and the CPU; the CPU with the elbow torque moved by
/// 3e-6 relative keeps its result, by 5e-6 (2.9e-6 N·m) it flips to the f32 kernel's. No
/// formulation change fits: resolving 4.5e-11 rad/s would need the whole smooth step
/// (a friction-free velocity increment of ~1e-2 rad/s per step) to ~1e-9 relative, i.e.
/// two-float arithmetic through the dynamics, not only in the state sums.
#[test]
fn open_loop_213_is_a_rest_test_near_threshold() {
    use flexarm::batch::rollout::run_rollout_cached;
    let text = random_texts(Kind::OpenLoop, 214, 4, BatchOptions::default(), 0.0).remove(213);
    let sc = assemble(&text, TRLFJ);
    let cpu = run_rollout_cached(&sc, None, Some(1)).expect("cpu");
    let ts = cpu.trajectory.as_ref().expect("trajectory");
    // The elbow motor's least speed around its zero crossing, 0.43–0.44 s.
    let (t_min, v_min) =
        ts.t.iter()
            .zip(&ts.v_motor[1])
            .filter(|(t, _)| (0.43..=0.44).contains(*t))
            .map(|(t, v)| (*t, v.abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
    eprintln!("#213: elbow motor speed {v_min:e} rad/s at {t_min} s");
    // Measured 1.045e-9 at 0.4365 s: above the rest test, by less than 10 %.
    assert!(
        (1e-9..1.1e-9).contains(&v_min),
        "#213: elbow motor speed {v_min:e} rad/s at {t_min} s is not near the 1e-9 rest test"
    );
    let elbow = |r: &RolloutRecord| r.metrics["joints.elbow.final_err_rad"];
    let torque_line = text.lines().find(|l| l.starts_with("torque = ")).unwrap();
    let y = torque_line.rsplit("elbow = ").next().unwrap();
    let y: f64 = y.trim_end_matches(" }").parse().unwrap();
    let moved = |rel: f64| {
        let line = torque_line.replace(
            &format!("elbow = {y}"),
            &format!("elbow = {}", y * (1.0 + rel)),
        );
        assert_ne!(line, torque_line);
        run_rollout(&assemble(&text.replace(torque_line, &line), TRLFJ)).expect("cpu")
    };
    let (base, flipped) = (elbow(&cpu), elbow(&moved(5e-6)));
    eprintln!("#213: CPU elbow final error {base}, with the elbow torque × (1 + 5e-6) {flipped}");
    // Measured −0.138398 and −0.143361 (3.6 %); with 3e-6 −0.138399.
    assert!(
        (flipped - base).abs() > 0.02 * base.abs(),
        "#213: the CPU does not flip under a 5e-6 torque change: {base} vs {flipped}"
    );
    let Some(ctx) = context() else { return };
    let gpu = run_both(&ctx, std::slice::from_ref(&sc)).1.remove(0);
    eprintln!("#213: f32 kernel elbow final error {}", elbow(&gpu));
    // Measured −0.1433588: the flipped CPU run's branch, 1.5e-5 relative from it.
    assert!(
        (elbow(&gpu) - flipped).abs() <= 1e-3 * flipped.abs(),
        "#213: the device ({}) is on neither branch: CPU {base}, flipped CPU {flipped}",
        elbow(&gpu)
    );
}

// The tracking observer and the static Stribeck law, 256 rollouts each, like the controller
// kinds (the Stribeck batch compiles its own kernel, STRIBECK; with the written-out loops a few
// seconds on llvmpipe). Measured on llvmpipe: observer (composite, all realistic) 58 of 256
// rollouts beyond 1 %, the CPU's own perturbed run 81, GPU-only 9 (final errors 1.0–13.7 %
// apart, one of them also its equal maximum; a little above the 4–6 of 256 of the plain
// kinds); Stribeck (rigid) 18 beyond 1 %, CPU perturbed 20, GPU-only 6 (final errors
// 1.1–4.7 % apart). No stability flag differs. The bounds add ≈ 30 % for other devices'
// rounding. (At 64 rollouts: 1 and 0 GPU-only.)

#[test]
fn observer_matches_cpu() {
    let opts = BatchOptions {
        observer: true,
        ..Default::default()
    };
    check_kind_with(Kind::Composite, 11, 12, 256, opts);
}

#[test]
fn stribeck_matches_cpu() {
    let opts = BatchOptions {
        stribeck: true,
        ..Default::default()
    };
    check_kind_with(Kind::Rigid, 12, 8, 256, opts);
}

#[test]
fn srlfj_work_energy_matches_cpu() {
    let Some(ctx) = context() else { return };
    let text = include_str!("../scenarios/srlfj_work_energy.toml")
        .replace("robot = \"../urdf/srlfj.urdf\"", "robot = \"x.urdf\"");
    let sc = assemble(&text, SRLFJ);
    let (cpu, gpu) = run_both(&ctx, std::slice::from_ref(&sc));
    let mut gap = Gap::default();
    compare_records(0, &sc, &cpu[0], &gpu[0], &mut gap, "srlfj");
    assert!(gap.failures.is_empty(), "{:#?}", gap.failures);
    assert!(gap.stability_mismatch.is_empty());
}

#[test]
fn splitting_gives_identical_results() {
    let Some(ctx) = context() else { return };
    assert_splitting_identical(
        ctx,
        40,
        SplitLimits {
            max_buffer_bytes: 4096,
            max_workgroups: 1,
            max_rollouts: 7,
            dispatches_per_submit: 3,
        },
    );
}

/// `count` random swarm rollouts on `ctx` in one chunk and again with the device limits
/// forced down to `small`: the records must be identical.
fn assert_splitting_identical(mut ctx: GpuContext, count: usize, small: SplitLimits) {
    let scs = random_batch(Kind::Swarm, count, 9);
    let cs: Vec<Controller> = scs.iter().map(|s| build_controller(s).unwrap()).collect();
    let jobs: Vec<GpuJob> = scs
        .iter()
        .zip(&cs)
        .map(|(s, c)| GpuJob {
            scenario: s,
            controller: c,
        })
        .collect();
    let one = run_batch(&ctx, &jobs).unwrap();
    ctx.set_limits(small);
    let split = run_batch(&ctx, &jobs).unwrap();
    assert_eq!(one, split);
}

/// Several control periods per dispatch (the default, `pack::periods_per_dispatch`) give the
/// results of one period per dispatch bit for bit, also when llvmpipe's loop limiter runs out
/// in the middle of a dispatch and the kernel redoes the cut period in the next one (forced
/// here by burning most of the limiter after each dispatch's first period).
#[test]
fn periods_per_dispatch_and_limiter_rollback_identical() {
    let Some(mut ctx) = context() else { return };
    let scs = random_batch(Kind::Swarm, 40, 11);
    let cs: Vec<Controller> = scs.iter().map(|s| build_controller(s).unwrap()).collect();
    let jobs: Vec<GpuJob> = scs
        .iter()
        .zip(&cs)
        .map(|(s, c)| GpuJob {
            scenario: s,
            controller: c,
        })
        .collect();
    let many = run_batch(&ctx, &jobs).unwrap();
    let d_many = ctx.dispatch_stats();
    ctx.set_periods_per_dispatch(Some(1));
    let one = run_batch(&ctx, &jobs).unwrap();
    let d_one = ctx.dispatch_stats();
    assert_eq!(one, many);
    assert!(one.iter().all(|r| r.is_ok()));
    // One period per dispatch: each chunk needs periods + 1 dispatches, far more than with
    // the default (600-odd periods of 10 steps, 204 per dispatch).
    let one_dispatches = d_one.dispatches - d_many.dispatches;
    assert!(
        one_dispatches > 10 * d_many.dispatches,
        "{d_many:?} {d_one:?}"
    );
    // All 65535 back-edges burnt after the first period (the planar kernels' written-out loops
    // leave about 120 back-edges per TRLFJ period, so 65000 would still let a few periods fit):
    // the second period of every dispatch runs out and is redone by the next dispatch, so every
    // dispatch commits one period (as many dispatches as with one period per dispatch), and the
    // results are the same.
    ctx.set_periods_per_dispatch(None);
    ctx.set_limiter_burn(65535);
    let cut = run_batch(&ctx, &jobs).unwrap();
    let d_cut = ctx.dispatch_stats();
    assert_eq!(cut, many);
    assert!(
        d_cut.dispatches - d_one.dispatches >= one_dispatches,
        "{d_one:?} {d_cut:?}"
    );
    // A smaller burn: several periods fit after the first (about 1400 back-edges are left),
    // then the limiter runs out.
    ctx.set_limiter_burn(64000);
    let part = run_batch(&ctx, &jobs).unwrap();
    let d_part = ctx.dispatch_stats();
    assert_eq!(part, many);
    let part_dispatches = d_part.dispatches - d_cut.dispatches;
    assert!(
        part_dispatches > d_many.dispatches && part_dispatches < one_dispatches,
        "{d_many:?} {d_cut:?} {d_part:?}"
    );
}

/// The shipped grid sweep on the GPU and on the CPU: what agrees (see the comments; the
/// same-argmin criterion of the issue is not met: the CPU itself does not meet it against its
/// own run with the initial state moved by 1e-7 rad, README "GPU backend").
#[test]
fn shipped_sweep_gpu_vs_cpu() {
    use flexarm::batch::sweep::{SweepOptions, SweepSpec, run_sweep};
    let Some(ctx) = context() else { return };
    let spec = SweepSpec::load(std::path::Path::new("scenarios/sweep_swarm_gains.toml")).unwrap();
    let root = std::env::temp_dir().join(format!("flexarm-gpu-sweep-{}", std::process::id()));
    let run = |name: &str, gpu: Option<std::sync::Arc<GpuContext>>| {
        let o = run_sweep(
            &spec,
            &SweepOptions {
                out: root.join(name),
                gpu,
                force: true,
                ..Default::default()
            },
        )
        .unwrap();
        o.summary
    };
    let cpu = run("cpu", None);
    let gpu = run("gpu", Some(std::sync::Arc::new(ctx)));
    let _ = std::fs::remove_dir_all(&root);
    assert_eq!(gpu["backend"]["kind"], "gpu");
    // Per grid point the robust objectives (worst over one rollout: the metric itself).
    let objective = |s: &serde_json::Value, g: usize, k: &str| {
        s["points"][g]["objectives"][k]["worst"].as_f64().unwrap()
    };
    let n = cpu["points"].as_array().unwrap().len();
    let mut gaps = vec![];
    for k in cpu["best"].as_object().unwrap().keys() {
        for g in 0..n {
            let (c, v) = (objective(&cpu, g, k), objective(&gpu, g, k));
            gaps.push(((v - c).abs() / c, g, k.clone()));
        }
        // NOT the criterion (same argmin), which f32 cannot meet here: these 5 s
        // realistic-loop rollouts are so sensitive that the CPU itself, with the initial link
        // positions moved by 1e-7 rad, changes its picks (shoulder 48 → 42, tip 47 → 48;
        // 20 of 98 objectives within 1 %, median gap 2.5 %, up to 10.8 %; at 1e-10 rad
        // 94 of 98, up to 6.2 %: single encoder-count flips). The GPU lies in between
        // (measured on llvmpipe: 54 of 98 within 1 %, up to 10.5 %; picks shoulder 48, tip
        // 47 as the CPU, and before the friction-stage changes of 30_friction.wgsl /
        // friction_stage 46 and 48). What holds and is asserted: the GPU's pick is within
        // 5 % of the best on the CPU's own values (measured 0 %; before, 2.1 % and 0.3 %; the
        // CPU's perturbed pick is 4.9 % and 0.3 % off).
        let gb = gpu["best"][k]["grid_point"].as_u64().unwrap() as usize;
        let cb = cpu["best"][k]["value"].as_f64().unwrap();
        let on_cpu = objective(&cpu, gb, k);
        assert!(
            on_cpu <= cb * 1.05,
            "{k}: GPU best point {gb} is {on_cpu} on the CPU, best {cb}"
        );
    }
    gaps.sort_by(|a, b| b.0.total_cmp(&a.0));
    let within = gaps.iter().filter(|g| g.0 <= 0.01).count();
    eprintln!(
        "sweep: {within} of {} grid-point objectives within 1 %, largest gaps {:?}",
        gaps.len(),
        &gaps[..5]
    );
    // Measured 54 of 98 within 1 % on llvmpipe (the rest: encoder-count flips, README).
    assert!(
        within * 100 >= gaps.len() * 40,
        "{within} of {} within 1 %",
        gaps.len()
    );
    let front = |s: &serde_json::Value| -> Vec<u64> {
        s["pareto"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["grid_point"].as_u64().unwrap())
            .collect()
    };
    eprintln!(
        "best cpu {} gpu {}; Pareto front cpu {:?} gpu {:?}",
        cpu["best"],
        gpu["best"],
        front(&cpu),
        front(&gpu)
    );
}

/// A chain beyond the kernels' maximum is refused with a clear message on `gpu` and falls
/// back to the CPU on `auto`.
#[test]
fn unsupported_refused_on_gpu_and_cpu_on_auto() {
    use flexarm::batch::gpu::{Backend, MAX_JOINTS, select};
    let mut urdf_text =
        String::from("<robot name=\"chain\" xmlns:flexarm=\"urn:flexarm\">\n<link name=\"l0\"/>\n");
    let n = MAX_JOINTS + 1;
    for i in 1..=n {
        urdf_text += &format!(
            "<link name=\"l{i}\"><inertial><origin xyz=\"0.15 0 0\"/><mass value=\"1\"/>\
             <inertia ixx=\"1e-4\" ixy=\"0\" ixz=\"0\" iyy=\"0.0075\" iyz=\"0\" izz=\"0.0075\"/>\
             </inertial></link>\n<joint name=\"j{i}\" type=\"continuous\"><parent link=\"l{}\"/>\
             <child link=\"l{i}\"/><origin xyz=\"{}\"/><axis xyz=\"0 0 1\"/></joint>\n",
            i - 1,
            if i == 1 { "0 0 0" } else { "0.3 0 0" }
        );
    }
    urdf_text += "</robot>\n";
    let text = "name = \"c\"\nrobot = \"x.urdf\"\n[simulation]\ndt = 1e-3\nduration = 0.01\n\
                [controller]\nkind = \"open_loop\"\n";
    let sc = assemble(text, &urdf_text);
    let c = build_controller(&sc).unwrap();
    let e = gpu_supported(&sc, &c).unwrap_err();
    assert_eq!(
        e,
        flexarm::batch::backend::GpuUnsupported::TooManyJoints {
            robot: sc.model.name.clone(),
            joints: 9,
            max: MAX_JOINTS
        }
    );
    let e = e.to_string();
    assert!(
        e.contains(&format!("at most {MAX_JOINTS} joints")) && e.contains("has 9"),
        "{e}"
    );
    let e = select(Backend::Gpu, &sc, &c, false).unwrap_err();
    assert!(
        matches!(e, flexarm::batch::gpu::GpuError::Refused(_)),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("--backend gpu: "), "{e}");
    assert!(select(Backend::Auto, &sc, &c, false).unwrap().is_none());
    assert!(select(Backend::Cpu, &sc, &c, false).unwrap().is_none());
    // A supported scenario asking for trajectories runs on the device (they are recorded
    // there: tests/gpu_chain3d.rs, trajectory_matches_cpu).
    let sw = assemble(
        &include_str!("../scenarios/trlfj_swarm.toml").replace("../urdf/trlfj.urdf", "x.urdf"),
        TRLFJ,
    );
    let cs = build_controller(&sw).unwrap();
    assert!(gpu_supported(&sw, &cs).is_ok());
    if context().is_some() {
        assert!(select(Backend::Gpu, &sw, &cs, true).unwrap().is_some());
    }
}

/// The observer and Stribeck scenarios are accepted, and only kernels of rollouts with a
/// Stribeck joint compile the set-valued solve (`STRIBECK` in the generated header; no adapter
/// needed).
#[test]
fn stribeck_solve_only_in_stribeck_kernels() {
    use flexarm::batch::gpu::pack::pack;
    let header_of = |opts: BatchOptions| {
        let sc = random_batch_with(Kind::Rigid, 1, 5, opts, 0.0).remove(0);
        let c = build_controller(&sc).unwrap();
        gpu_supported(&sc, &c).unwrap();
        pack(&sc, &c).shape.header
    };
    let stribeck = header_of(BatchOptions {
        stribeck: true,
        ..Default::default()
    });
    assert!(stribeck.contains("const STRIBECK: bool = true;"));
    let observer = header_of(BatchOptions {
        observer: true,
        ..Default::default()
    });
    assert!(observer.contains("const STRIBECK: bool = false;"));
}

// ---- f64 kernels (`--gpu-precision f64`) ----------------------------------------------------

/// Largest relative gap between a rollout's GPU and CPU metrics, with an absolute floor of
/// `floor` (metric units), and the metric's name.
fn max_rel_gap(cpu: &RolloutRecord, gpu: &RolloutRecord, floor: f64) -> (f64, String) {
    let mut worst = (0.0, String::new());
    for (k, c) in &cpu.metrics {
        let g = gpu.metrics[k];
        let d = (g - c).abs();
        if d > floor && d / c.abs() > worst.0 {
            worst = (d / c.abs(), format!("{k}: cpu {c:e} gpu {g:e}"));
        }
    }
    worst
}

/// f64 kernels against the CPU over `count` random rollouts of `kind` (the batches of
/// [`check_kind`]): stability flags, steps and divergence times equal, and every metric
/// within `tol` relative (1e-12 absolute floor) except rollouts that the CPU itself moves by
/// more than `tol` when its initial link positions move by 1e-13 rad (hypersensitive: the
/// f64 kernels differ from the CPU by rounding, i.e. ~1e-16 relative per operation).
fn check_kind_f64(kind: Kind, seed: u64, count: usize, tol: f64) {
    let Some(ctx) = gpu_context::context_f64() else {
        return;
    };
    let scs = random_batch(kind, count, seed);
    let (cpu, gpu) = run_both(&ctx, &scs);
    let mut gaps = vec![];
    for (i, (c, g)) in cpu.iter().zip(&gpu).enumerate() {
        assert_eq!(
            c.stable, g.stable,
            "{kind:?} #{i}: stable cpu {c:?} gpu {g:?}"
        );
        assert_eq!(c.steps, g.steps, "{kind:?} #{i}: steps");
        if !c.stable {
            let (tc, tg) = (c.unstable_t_s.unwrap(), g.unstable_t_s.unwrap());
            assert!(
                (tc - tg).abs() <= 1e-9,
                "{kind:?} #{i}: divergence at {tc} s (cpu) vs {tg} s (gpu)"
            );
            continue;
        }
        assert_eq!(
            c.metrics.keys().collect::<Vec<_>>(),
            g.metrics.keys().collect::<Vec<_>>()
        );
        let (rel, what) = max_rel_gap(c, g, 1e-12);
        gaps.push((rel, i, what));
    }
    gaps.sort_by(|a, b| b.0.total_cmp(&a.0));
    let beyond: Vec<usize> = gaps.iter().filter(|g| g.0 > tol).map(|g| g.1).collect();
    // The CPU against itself with the start moved by 1e-13 rad, for the rollouts beyond.
    let moved = random_batch_with(kind, count, seed, BatchOptions::default(), 1e-13);
    let mut cpu_only = vec![];
    for &i in &beyond {
        let m = run_rollout(&moved[i]).expect("cpu");
        let own = if m.stable == cpu[i].stable {
            max_rel_gap(&cpu[i], &m, 1e-12).0
        } else {
            f64::INFINITY
        };
        eprintln!(
            "{kind:?} f64 #{i}: gap {:.2e} ({}); CPU vs CPU moved 1e-13 rad: {own:.2e}",
            gaps.iter().find(|g| g.1 == i).unwrap().0,
            gaps.iter().find(|g| g.1 == i).unwrap().2
        );
        if own <= tol {
            cpu_only.push(i);
        }
    }
    let med = gaps.get(gaps.len() / 2).map_or(0.0, |g| g.0);
    let within = |t: f64| gaps.iter().filter(|g| g.0 <= t).count();
    eprintln!(
        "{kind:?} f64: per-rollout largest gap = 0 (bit-identical metrics) in {}, ≤ 1e-14 in \
         {}, ≤ 1e-12 in {}, ≤ 1e-9 in {} of {} stable; the largest ten {:?}",
        within(0.0),
        within(1e-14),
        within(1e-12),
        within(1e-9),
        gaps.len(),
        gaps.iter().take(10).map(|g| (g.1, g.0)).collect::<Vec<_>>()
    );
    eprintln!(
        "{kind:?} f64: {} rollouts ({} stable), median of the per-rollout largest relative gap \
         {med:.2e}, largest {:?}; beyond {tol:e}: {beyond:?}, of which not hypersensitive on \
         the CPU: {cpu_only:?}",
        count,
        gaps.len(),
        gaps.first(),
    );
    assert!(
        cpu_only.is_empty(),
        "{kind:?}: rollouts beyond {tol:e} on the f64 kernels that the CPU does not reach \
         under a 1e-13 rad perturbation: {cpu_only:?}"
    );
    // The typical rollout agrees to rounding: measured 0 to 3e-15 on llvmpipe.
    record_gpu(
        &adapter_of(&ctx),
        Check {
            id: &format!("gpu-f64-trlfj-{}", kind_name(kind).replace('_', "-")),
            claim: &format!(
                "WGSL kernels in f64, {count} random TRLFJ {} rollouts; stability flags, \
                 steps and divergence times equal; every rollout beyond {tol:e} one the CPU \
                 itself moves by more under a 1e-13 rad perturbation",
                kind_name(kind)
            ),
            against: "the CPU runner (f64) on the same rollouts",
            test: "tests/gpu.rs f64_kernels_match_cpu_per_kind",
            gap: "median over the rollouts of the largest relative metric gap (1e-12 absolute \
                  floor)",
            measured: med,
            bound: 1e-12,
        },
    );
}

#[test]
fn f64_kernels_match_cpu_per_kind() {
    for (kind, seed) in [
        (Kind::Swarm, 1),
        (Kind::Rigid, 2),
        (Kind::Composite, 3),
        (Kind::OpenLoop, 4),
    ] {
        check_kind_f64(kind, seed, F64_BATCH, F64_TOL);
    }
}

/// Rollouts per kind of the f64 comparison: the 256. On llvmpipe (Mesa's shader
/// cache off, as in a clean CI run) the four kinds took 46 s of CPU time (85 s wall on this
/// shared machine), against 34 s (55 s) at 64: the kernel compiles (two shapes per kind) do
/// not grow with the count, the rollouts are cheap.
const F64_BATCH: usize = 256;
/// Relative tolerance of the f64 comparison (beyond it a rollout must be one the CPU itself
/// moves by more under a 1e-13 rad perturbation). Measured on llvmpipe, 256 per kind: the
/// median per-rollout gap is 0 to 3e-15 in every kind; beyond 1e-9 were 23 swarm, 25 rigid,
/// 31 composite and 0 open-loop rollouts (their gaps 3.4e-9 … 26), all hypersensitive (the
/// CPU moved by 1e-13 rad differs from itself by 2.5e-5 … 36 there); the largest open-loop
/// gap 1.9e-12.
const F64_TOL: f64 = 1e-9;

/// The shipped grid sweep on the f64 kernels: the criterion, the same best grid
/// point for every objective and the same Pareto front as the CPU, and every objective close.
#[test]
fn shipped_sweep_f64_same_argmin_and_front() {
    use flexarm::batch::sweep::{SweepOptions, SweepSpec, run_sweep};
    let Some(ctx) = gpu_context::context_f64() else {
        return;
    };
    let spec = SweepSpec::load(std::path::Path::new("scenarios/sweep_swarm_gains.toml")).unwrap();
    let root = std::env::temp_dir().join(format!("flexarm-gpu64-sweep-{}", std::process::id()));
    let run = |name: &str, gpu: Option<std::sync::Arc<GpuContext>>| {
        run_sweep(
            &spec,
            &SweepOptions {
                out: root.join(name),
                gpu,
                force: true,
                ..Default::default()
            },
        )
        .unwrap()
        .summary
    };
    let cpu = run("cpu", None);
    let gpu = run("gpu", Some(std::sync::Arc::new(ctx)));
    let _ = std::fs::remove_dir_all(&root);
    assert_eq!(gpu["backend"]["kind"], "gpu");
    assert_eq!(gpu["backend"]["precision"], "f64");
    let objective = |s: &serde_json::Value, g: usize, k: &str| {
        s["points"][g]["objectives"][k]["worst"].as_f64().unwrap()
    };
    let n = cpu["points"].as_array().unwrap().len();
    let mut worst: (f64, usize, String) = (0.0, 0, String::new());
    for k in cpu["best"].as_object().unwrap().keys() {
        assert_eq!(
            gpu["best"][k]["grid_point"], cpu["best"][k]["grid_point"],
            "{k}: best grid point"
        );
        for g in 0..n {
            let (c, v) = (objective(&cpu, g, k), objective(&gpu, g, k));
            let rel = (v - c).abs() / c.abs();
            if rel > worst.0 {
                worst = (rel, g, k.clone());
            }
        }
    }
    let front = |s: &serde_json::Value| -> Vec<u64> {
        s["pareto"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["grid_point"].as_u64().unwrap())
            .collect()
    };
    eprintln!(
        "sweep f64: best cpu {} gpu {}; Pareto cpu {:?} gpu {:?}; largest objective gap {:?}",
        cpu["best"],
        gpu["best"],
        front(&cpu),
        front(&gpu),
        worst
    );
    assert_eq!(front(&gpu), front(&cpu), "Pareto front");
    assert!(worst.0 <= SWEEP_F64_TOL, "largest objective gap {worst:?}");
}

/// Relative tolerance of the shipped sweep's objectives on the f64 kernels. Measured on
/// llvmpipe: best points 48 / 47 and front [47, 48] as on the CPU, largest objective gap
/// 1.6e-11. The CPU against itself with the start moved by 1e-13 rad moves them by up to
/// 2.6e-9 (these 5 s realistic-loop rollouts amplify rounding), so another device's rounding
/// (contracted multiply-adds) may move them further than llvmpipe's: 1e-9.
const SWEEP_F64_TOL: f64 = 1e-9;

/// Splitting in f64: with the device limits forced small, results identical to one dispatch.
#[test]
fn f64_splitting_gives_identical_results() {
    let Some(ctx) = gpu_context::context_f64() else {
        return;
    };
    assert_splitting_identical(
        ctx,
        24,
        SplitLimits {
            max_buffer_bytes: 8192,
            max_workgroups: 1,
            max_rollouts: 5,
            dispatches_per_submit: 3,
        },
    );
}
