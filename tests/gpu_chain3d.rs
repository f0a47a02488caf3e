//! The GPU kernels' general chain path (`shaders/25_chain3d.wgsl`: extended tree, Newton–Euler
//! and composite-rigid-body passes, general Schur factorization, 3-D tip kinematics) against
//! the CPU batch runner (f64): the 6-joint PUMA 560 of `urdf/puma560_flex.urdf` (three
//! compliant joints, rotors on all six, LuGre), an 8-joint spatial chain, and planar models
//! through the general path against the planar path on the device.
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

use flexarm::batch::gpu::{GpuContext, GpuJob, gpu_supported, run_batch};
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

/// The controller kind's name in test names and registry ids.
fn kind_name(kind: Kind) -> &'static str {
    match kind {
        Kind::OpenLoop => "open_loop",
        Kind::Rigid => "rigid",
        Kind::Composite => "composite",
        Kind::Swarm => "swarm",
    }
}

const PUMA: &str = include_str!("../urdf/puma560_flex.urdf");
const TRLFJ: &str = include_str!("../urdf/trlfj.urdf");

fn assemble(text: &str, urdf_text: &str) -> Scenario {
    let model = urdf::load_str(urdf_text, "test.urdf").expect("URDF");
    let spec = parse_spec(text, "test.toml").unwrap_or_else(|e| panic!("{e}\n{text}"));
    Scenario::assemble(spec, "test.toml".into(), model).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// An 8-joint spatial chain: alternating z / y / x axes, 0.12–0.25 m links of 0.5–3 kg
/// (aluminium-tube-like inertias), harmonic-drive-like compliance (k = 1500–6000 N·m/rad)
/// with rotors on the first five joints, rigid wrist joints with light rotors, and LuGre
/// friction scaled from the thesis shoulder fit on the compliant joints.
fn chain8_urdf() -> String {
    let mut u = String::from(
        "<robot name=\"chain8\" xmlns:flexarm=\"urn:flexarm\">\n<link name=\"base\"/>\n",
    );
    let axes = [
        "0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "0 0 1", "0 1 0", "1 0 0",
    ];
    let len = [0.0, 0.25, 0.22, 0.2, 0.18, 0.15, 0.13, 0.12];
    let mass = [3.0, 2.5, 2.0, 1.5, 1.2, 0.9, 0.7, 0.5];
    for i in 0..8 {
        let m = mass[i];
        let l = if i + 1 < 8 { len[i + 1] } else { 0.08 };
        // Thin tube of length l along x: I_xx small, I_yy = I_zz = m l² / 12 + a bit.
        let it = m * l * l / 12.0 + 1e-3 * m;
        u += &format!(
            "<link name=\"l{i}\"><inertial><origin xyz=\"{} 0.01 0.005\"/><mass value=\"{m}\"/>\
             <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{it}\" iyz=\"0\" izz=\"{it}\"/>\
             </inertial></link>\n",
            l / 2.0,
            2e-3 * m
        );
        let parent = if i == 0 {
            "base".to_string()
        } else {
            format!("l{}", i - 1)
        };
        let mut j = format!(
            "<joint name=\"j{i}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"l{i}\"/>\
             <origin xyz=\"{} 0 0\" rpy=\"0 0 0\"/><axis xyz=\"{}\"/>\
             <limit lower=\"-3\" upper=\"3\" effort=\"150\" velocity=\"6\"/>",
            len[i], axes[i]
        );
        if i < 5 {
            let k = [6000.0, 6000.0, 4000.0, 2500.0, 1500.0][i];
            let jr = [0.5, 0.45, 0.3, 0.12, 0.08][i];
            let gear = [100.0, 100.0, 80.0, 60.0, 50.0][i];
            j += &format!(
                "<flexarm:compliance stiffness=\"{k}\" damping=\"{}\"/>\
                 <flexarm:rotor inertia=\"{jr}\" gear_ratio=\"{gear}\"/>\
                 <flexarm:friction model=\"lugre\" preset=\"trlfj_shoulder\"/>",
                k * 2e-3
            );
        } else {
            j += "<flexarm:rotor inertia=\"0.02\" gear_ratio=\"50\"/>";
        }
        u += &j;
        u += "</joint>\n";
    }
    u += "<link name=\"tool\"/><joint name=\"tool_mount\" type=\"fixed\"><parent link=\"l7\"/>\
          <child link=\"tool\"/><origin xyz=\"0.08 0 0\"/></joint>\n</robot>\n";
    u
}

/// Controller kinds of the comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    OpenLoop,
    Rigid,
    Composite,
    Swarm,
}

/// Friction of the plant in a random rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fric {
    Lugre,
    CoulombViscous,
    None,
}

/// The arm of a random scenario: its URDF, joints, compliant joints and tip link.
struct Arm {
    urdf: String,
    joints: Vec<String>,
    tip: &'static str,
    /// Joints with LuGre friction in the URDF.
    lugre: Vec<String>,
    /// Link PID scale (unit-inertia gains: 1/s², 1/s, 1/s³).
    kp: f64,
    kd: f64,
    /// Open-loop torque amplitude per joint, N·m.
    torque: Vec<f64>,
    /// Desired-motion amplitude, rad.
    target: f64,
}

fn puma() -> Arm {
    Arm {
        urdf: PUMA.to_string(),
        joints: (1..=6).map(|i| format!("j{i}")).collect(),
        tip: "tool",
        lugre: (1..=6).map(|i| format!("j{i}")).collect(),
        kp: 100.0,
        kd: 20.0,
        // Roughly the static gravity load and a swing (j2 holds ≈ 40 N·m at q = 0).
        torque: vec![20.0, 40.0, 15.0, 2.0, 2.0, 1.0],
        target: 0.5,
    }
}

fn chain8() -> Arm {
    Arm {
        urdf: chain8_urdf(),
        joints: (0..8).map(|i| format!("j{i}")).collect(),
        tip: "tool",
        lugre: (0..5).map(|i| format!("j{i}")).collect(),
        kp: 100.0,
        kd: 20.0,
        torque: vec![10.0, 30.0, 15.0, 5.0, 3.0, 1.0, 1.0, 0.5],
        target: 0.4,
    }
}

/// A random scenario on `arm` (seeded): gains, friction levels, targets, coupling (full or
/// reduced: the thesis variant needs a planar chain), integrator, realistic loop (1 kHz ZOH,
/// 0.0015 rad encoders, 50 Hz filter, torque limits) or ideal.
fn random_scenario(
    arm: &Arm,
    kind: Kind,
    fric: Fric,
    realistic: bool,
    coupling: Option<&str>,
    rng: &mut ChaCha8Rng,
) -> String {
    let u = |rng: &mut ChaCha8Rng, a: f64, b: f64| rng.random_range(a..b);
    let pick = ["full", "reduced"][rng.random_range(0..2)];
    let coupling = coupling.unwrap_or(pick);
    let integrator = if rng.random_bool(0.7) {
        "rk4"
    } else {
        "semi_implicit_euler"
    };
    let per_joint = |rng: &mut ChaCha8Rng, f: &mut dyn FnMut(&mut ChaCha8Rng, usize) -> String| {
        let items: Vec<String> = (0..arm.joints.len())
            .map(|i| format!("{} = {}", arm.joints[i], f(rng, i)))
            .collect();
        format!("{{ {} }}", items.join(", "))
    };
    let mut t = format!(
        "name = \"r\"\nrobot = \"x.urdf\"\ntip_link = \"{}\"\ngravity = [0.0, 0.0, -9.81]\n\
         [simulation]\ndt = 1e-4\nduration = 0.3\nrotor_coupling = \"{coupling}\"\n\
         integrator = \"{integrator}\"\n[plant]\nurdf_effort_limits = false\n",
        arm.tip
    );
    if realistic {
        t += "control_rate_hz = 1000\nencoder_resolution_rad = 0.0015\nvelocity_filter_hz = 50\n";
        let lim = per_joint(rng, &mut |rng, i| {
            format!("{}", arm.torque[i] * u(rng, 2.0, 6.0))
        });
        let kt = per_joint(rng, &mut |_, _| "1.0".to_string());
        t += &format!("current_limit_a = {lim}\ntorque_constant_nm_per_a = {kt}\n");
    } else if kind != Kind::OpenLoop {
        t += "control_rate_hz = 1000\n";
    }
    match fric {
        Fric::None => t += "friction = \"none\"\n",
        Fric::Lugre => {
            // The URDF's LuGre joints, scaled.
            for j in &arm.lugre {
                t += &format!("[plant.true_friction.{j}]\nscale = {}\n", u(rng, 0.3, 1.5));
                if rng.random_bool(0.5) {
                    t += &format!("stiction_end = {}\n", u(rng, 0.2, 0.8));
                }
            }
        }
        Fric::CoulombViscous => {
            // On the friction joints of the URDF (all joints of PUMA and TRLFJ), so that a
            // batch has one kernel shape (friction coordinates) per arm.
            for j in &arm.lugre {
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
        1 => {
            let v = if rng.random_bool(0.5) {
                "desired"
            } else {
                "measured"
            };
            let g = per_joint(rng, &mut |rng, _| {
                format!("[{}, {}]", u(rng, 100.0, 600.0), u(rng, 10.0, 50.0))
            });
            format!("{{ kind = \"lugre_pd\", velocity = \"{v}\", gains = {g} }}")
        }
        _ => {
            let a = per_joint(rng, &mut |rng, _| format!("{}", u(rng, 0.0, 1.0)));
            let b = per_joint(rng, &mut |rng, _| format!("{}", -u(rng, 0.5, 4.0)));
            format!("{{ kind = \"work_energy\", a = {a}, b = {b} }}")
        }
    };
    let (kp, kd) = (arm.kp, arm.kd);
    let gains = per_joint(rng, &mut |rng, _| {
        format!(
            "[{}, {}, {}]",
            kp * u(rng, 0.7, 1.3),
            kd * u(rng, 0.7, 1.3),
            u(rng, 0.0, 2.0)
        )
    });
    let model = ["full", "reduced"][rng.random_range(0..2)];
    t += "[controller]\n";
    match kind {
        Kind::OpenLoop => {
            let tq = per_joint(rng, &mut |rng, i| {
                format!("{}", arm.torque[i] * u(rng, -1.0, 1.0))
            });
            t += &format!("kind = \"open_loop\"\ntorque = {tq}\n");
        }
        Kind::Rigid => {
            t += &format!(
                "kind = \"rigid\"\nmodel = \"{model}\"\ngains = {gains}\ncompensator = {comp}\n"
            )
        }
        Kind::Composite => {
            t += &format!(
                "kind = \"composite\"\nmodel = \"{model}\"\ngains = {gains}\n\
                 fast_kp = {}\ncompensator = {comp}\n",
                u(rng, 0.5, 2.0)
            )
        }
        Kind::Swarm => {
            t += &format!(
                "kind = \"swarm\"\nmodel = \"{model}\"\ninitial_gains = {gains}\n\
                 alpha = [{a}, {a}, {a}]\nbeta = [{b}, {b}, {b}]\nupdate_period = {}\ncompensator = {comp}\n",
                [0.001, 0.002, 0.005][rng.random_range(0..3)],
                a = u(rng, 0.0, 100.0),
                b = u(rng, 0.0, 100.0),
            )
        }
    }
    let dur = if kind == Kind::OpenLoop { 0.2 } else { 0.25 };
    let target = arm.target;
    t += "[trajectory]\n";
    for j in &arm.joints {
        t += &format!(
            "{j} = {{ kind = \"polynomial\", order = 9, target = {}, duration = {dur} }}\n",
            u(rng, -target, target)
        );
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
}

/// Compares two records of one rollout (the metrics within 1 % relative or 1e-5 absolute in
/// the metric's base unit; both stable or both diverged, within 10 % of the time).
fn compare(
    i: usize,
    sc: &Scenario,
    a: &RolloutRecord,
    b: &RolloutRecord,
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
    if a.stable != b.stable {
        gap.stability_mismatch.push(format!(
            "{label} #{i}: stable {} (t {:?}) vs {} (t {:?})",
            a.stable, a.unstable_t_s, b.stable, b.unstable_t_s
        ));
        gap.rollouts_beyond.push(i);
        return;
    }
    if !a.stable {
        let (tc, tg) = (a.unstable_t_s.unwrap(), b.unstable_t_s.unwrap());
        gap.unstable_both += 1;
        if (tc - tg).abs() > 0.1 * tc.max(1e-3) {
            // Both diverged, but more than 10 % apart in time: counted against the kind's
            // bound, not asserted. Seen once after the reworked LuGre solve was merged (TRLFJ
            // swarm #45 of seed 24: CPU 0.0627 s, general device path 0.0727 s, the planar
            // device path within 10 % of the general one): an ill-conditioned divergence
            // time, not a kernel difference (`trlfj_swarm_45_divergence_time_is_ill_conditioned`).
            gap.failures
                .push(format!("{label} #{i}: divergence at {tc} s vs {tg} s"));
            gap.rollouts_beyond.push(i);
        }
        gap.max_divergence_dt = gap.max_divergence_dt.max((tc - tg).abs());
        return;
    }
    assert_eq!(a.steps, b.steps, "{label} #{i}: steps");
    assert_eq!(
        a.metrics.keys().collect::<Vec<_>>(),
        b.metrics.keys().collect::<Vec<_>>(),
        "{label} #{i}: metric names"
    );
    let before = gap.failures.len();
    for (k, c) in &a.metrics {
        let g = b.metrics[k];
        let d = (g - c).abs();
        gap.compared += 1;
        // The percentages are errors over the joint's span × 100: their floor is
        // 1e-5 rad · 100 / |span|.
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
                gap.worst = format!("{label} #{i} {k}: {c:e} vs {g:e}");
            }
            if rel > 0.01 {
                gap.failures.push(format!(
                    "{label} #{i} {k}: {c:e} vs {g:e} ({:.2} %)",
                    rel * 100.0
                ));
            }
        }
    }
    if gap.failures.len() > before {
        gap.rollouts_beyond.push(i);
    }
}

fn jobs<'a>(scs: &'a [Scenario], cs: &'a [Controller]) -> Vec<GpuJob<'a>> {
    scs.iter()
        .zip(cs)
        .map(|(s, c)| {
            gpu_supported(s, c).expect("supported");
            GpuJob {
                scenario: s,
                controller: c,
            }
        })
        .collect()
}

fn gpu_records(ctx: &GpuContext, scs: &[Scenario]) -> Vec<RolloutRecord> {
    let cs: Vec<Controller> = scs
        .iter()
        .map(|s| build_controller(s).expect("controller"))
        .collect();
    run_batch(ctx, &jobs(scs, &cs))
        .expect("device")
        .into_iter()
        .map(|r| r.expect("rollout"))
        .collect()
}

/// `count` random scenarios: friction LuGre / none / Coulomb–viscous in turn (`frictionless`
/// false: LuGre / Coulomb–viscous only, the same kernel shape), realistic loop on every other
/// triple, the coupling random or fixed.
fn random_batch(
    arm: &Arm,
    kind: Kind,
    count: usize,
    seed: u64,
    coupling: Option<&str>,
    frictionless: bool,
) -> Vec<Scenario> {
    random_texts(arm, kind, count, seed, coupling, frictionless)
        .iter()
        .map(|t| assemble(t, &arm.urdf))
        .collect()
}

/// The scenario texts of [`random_batch`].
fn random_texts(
    arm: &Arm,
    kind: Kind,
    count: usize,
    seed: u64,
    coupling: Option<&str>,
    frictionless: bool,
) -> Vec<String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|i| {
            let fric = if frictionless {
                [Fric::Lugre, Fric::None, Fric::CoulombViscous][i % 3]
            } else {
                [Fric::Lugre, Fric::Lugre, Fric::CoulombViscous][i % 3]
            };
            let realistic = (i / 3) % 2 == 0;
            random_scenario(arm, kind, fric, realistic, coupling, &mut rng)
        })
        .collect()
}

/// The initial-state perturbation of the CPU's own sensitivity runs for the planar arm, rad:
/// about one f32 ulp of a link angle near 1 rad (as `F32_PERTURBATION` of tests/gpu.rs).
const F32_PERTURBATION: f64 = 1e-7;

/// The same for the spatial arms (PUMA 560, 8-joint chain), rad. A start moved by 1e-7 rad
/// decays in these closed loops before their discrete events (encoder counts, stick/slip),
/// while the general path's f32 rounding keeps entering at every step through the tree
/// passes and the 8 × 8 Schur factorization: measured on llvmpipe, of the rollouts beyond
/// 1 % that the CPU does not reach under 1e-7 rad (PUMA composite 40, chain8 42 of 256), the
/// CPU reaches 25 and 20 under 1e-6 rad and 31 and 34 under 1e-5 rad. So the 3-D tests ask
/// "is this rollout ill-conditioned at the 1 % level?" with 1e-5 rad (80 ulps of 1 rad), and
/// bound the rest.
const PERTURBATION_3D: f64 = 1e-5;

/// Of the rollouts `beyond` (CPU against the device beyond 1 % or flipped), those the CPU
/// itself does not move beyond 1 % (nor flip) when the initial link positions of `texts`
/// (the batch's scenario texts) move by `perturbation` rad, signs alternating over the
/// joints: the device-only gaps.
fn device_only(
    arm: &Arm,
    texts: &[String],
    cpu: &[RolloutRecord],
    beyond: &[usize],
    label: &str,
    perturbation: f64,
) -> Vec<usize> {
    let moved: Vec<String> = arm
        .joints
        .iter()
        .enumerate()
        .map(|(k, j)| {
            let d = if k % 2 == 0 { 1.0 } else { -1.0 } * perturbation;
            format!("{j} = {d:e}")
        })
        .collect();
    let initial = format!("[initial]\nq_link = {{ {} }}\n", moved.join(", "));
    let mut own = Gap::default();
    for &i in beyond {
        let sc = assemble(&format!("{}{initial}", texts[i]), &arm.urdf);
        let m = run_rollout(&sc).expect("cpu");
        compare(i, &sc, &cpu[i], &m, &mut own, "cpu-moved");
    }
    let only: Vec<usize> = beyond
        .iter()
        .copied()
        .filter(|i| !own.rollouts_beyond.contains(i))
        .collect();
    eprintln!(
        "{label}: of {} rollouts beyond 1 % or flipped, the CPU moved by {perturbation:e} \
         rad is itself beyond in {}; device-only {} {only:?}",
        beyond.len(),
        own.rollouts_beyond.len(),
        only.len()
    );
    only
}

/// GPU vs CPU over `count` random rollouts of `kind` on `arm`; at most `max_beyond` rollouts
/// with a metric beyond 1 % or a stability flip, and of them at most `max_device_only` that
/// the CPU does not reach itself under a start perturbation of [`PERTURBATION_3D`]
/// ([`device_only`]).
fn check(
    arm: &Arm,
    label: &str,
    kind: Kind,
    count: usize,
    seed: u64,
    max_beyond: usize,
    max_device_only: usize,
) {
    let Some(ctx) = context() else { return };
    // One kernel shape per test (llvmpipe compiles each shape for minutes on this machine):
    // the coupling fixed per controller kind, friction on every joint.
    let coupling = match kind {
        Kind::OpenLoop | Kind::Composite => "full",
        Kind::Rigid | Kind::Swarm => "reduced",
    };
    let texts = random_texts(arm, kind, count, seed, Some(coupling), false);
    let scs: Vec<Scenario> = texts.iter().map(|t| assemble(t, &arm.urdf)).collect();
    let t0 = std::time::Instant::now();
    let gpu = gpu_records(&ctx, &scs);
    let t1 = std::time::Instant::now();
    let cpu: Vec<RolloutRecord> = scs.iter().map(|s| run_rollout(s).expect("cpu")).collect();
    eprintln!(
        "{label} {kind:?}: device {:.1} s, cpu {:.1} s",
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    let mut gap = Gap::default();
    for (i, (c, g)) in cpu.iter().zip(&gpu).enumerate() {
        compare(i, &scs[i], c, g, &mut gap, &format!("{label} {kind:?}"));
    }
    let unstable = cpu.iter().filter(|r| !r.stable).count();
    let discrete = |i: usize| (i / 3).is_multiple_of(2) || i % 3 == 2;
    let (d, smooth): (Vec<usize>, Vec<usize>) =
        gap.rollouts_beyond.iter().partition(|&&i| discrete(i));
    eprintln!(
        "{label} {kind:?}: {} metrics compared, {unstable} of {count} unstable on the CPU, max \
         relative gap beyond 1e-5 absolute {:.3e} ({}); stability flips {}; diverged on both \
         {} (times up to {:.2e} s apart); rollouts beyond 1 %: {} with discrete events {d:?}, \
         {} smooth {smooth:?}",
        gap.compared,
        gap.max_rel,
        gap.worst,
        gap.stability_mismatch.len(),
        gap.unstable_both,
        gap.max_divergence_dt,
        d.len(),
        smooth.len(),
    );
    if !gap.failures.is_empty() || !gap.stability_mismatch.is_empty() {
        eprintln!("{:#?}\n{:#?}", gap.failures, gap.stability_mismatch);
    }
    let label = format!("{label} {kind:?}");
    let only = device_only(
        arm,
        &texts,
        &cpu,
        &gap.rollouts_beyond,
        &label,
        PERTURBATION_3D,
    );
    for i in &only {
        let tag = format!(" #{i} ");
        if let Some(f) = gap.failures.iter().find(|f| f.contains(&tag)) {
            eprintln!("  device-only: {f}");
        }
    }
    assert!(
        only.len() <= max_device_only,
        "{label}: {} device-only rollouts beyond 1 % (bound {max_device_only}): {only:?}",
        only.len()
    );
    assert!(
        gap.rollouts_beyond.len() <= max_beyond,
        "{label}: {} rollouts beyond 1 % or flipped (bound {max_beyond}): {:?}",
        gap.rollouts_beyond.len(),
        gap.rollouts_beyond
    );
    let (name, arm_name) = (kind_name(kind), label.split(' ').next().unwrap_or_default());
    let robot = match arm_name {
        "puma" => "PUMA 560",
        "chain8" => "8-joint 3-D chain",
        other => other,
    };
    record_gpu(
        &adapter_of(&ctx),
        Check {
            id: &format!("gpu-f32-{arm_name}-{}", name.replace('_', "-")),
            claim: &format!(
                "WGSL kernels in f32, general (3-D tree) path, {count} random {robot} {name} \
                 rollouts, LuGre on every joint; stability flags all equal"
            ),
            against: "the CPU runner (f64) on the same rollouts, and the CPU's own run with the \
                      start moved by 1e-5 rad",
            test: &format!("tests/gpu_chain3d.rs {arm_name}_{name}_matches_cpu"),
            gap: "rollouts with a metric beyond 1 % that the moved CPU run does not reach",
            measured: only.len() as f64,
            bound: max_device_only as f64,
        },
    );
}

#[test]
fn puma_smoke_composite() {
    let Some(ctx) = context() else { return };
    let text = include_str!("../scenarios/puma560_composite.toml")
        .replace(
            "robot = \"../urdf/puma560_flex.urdf\"",
            "robot = \"x.urdf\"",
        )
        .replace("duration = 3.0", "duration = 0.3");
    let sc = assemble(&text, PUMA);
    let gpu = gpu_records(&ctx, std::slice::from_ref(&sc));
    let cpu = run_rollout(&sc).unwrap();
    eprintln!("cpu {:?}\ngpu {:?}", cpu.metrics, gpu[0].metrics);
    let mut gap = Gap::default();
    compare(0, &sc, &cpu, &gpu[0], &mut gap, "puma");
    assert!(
        gap.failures.is_empty() && gap.stability_mismatch.is_empty(),
        "{gap:#?}"
    );
}

/// Rollouts per controller kind in the random comparisons: the 256. Measured on
/// llvmpipe (this shared 2-core machine at load 6–9, Mesa's shader cache off as in a clean CI
/// run; one test at a time): the four PUMA tests took 3.6–4.4 min of wall time each at 256
/// (device 91–112 s — one kernel compile plus 256 rollouts —, CPU 9–13 s) against 0.9–2.3 min
/// at 64. The bounds below: the measured count (rollouts beyond 1 % or flipped, and of them
/// the device-only ones of [`PERTURBATION_3D`]) plus about 30 % for other devices' rounding
/// (fused multiply-adds differ). Most rollouts beyond 1 % have a discrete event (an encoder
/// count of the realistic loop, a Coulomb stick/slip switch; `check` lists the smooth ones
/// apart); none diverged.
const COUNT: usize = 256;

#[test]
fn puma_open_loop_matches_cpu() {
    // Measured on llvmpipe: 0 of 256 beyond 1 % (largest gap 5.7e-5 relative), no flip. The
    // ideal-sensor half of this batch (one control period per step) has more tables than one
    // storage buffer holds (127 distinct desired motions, > 128 MiB): the batch runner cuts
    // such a group into chunks whose tables fit (`run_batch_with`; here 122 + 5 rollouts).
    check(&puma(), "puma", Kind::OpenLoop, COUNT, 11, 2, 2);
}

#[test]
fn puma_rigid_matches_cpu() {
    // Measured on llvmpipe: 48 of 256 beyond 1 % (37 with a discrete event, 11 smooth),
    // device-only 24 at 1e-5 rad (36 at 1e-7 rad with the earlier friction solve); no
    // stability flip.
    check(&puma(), "puma", Kind::Rigid, COUNT, 12, 62, 30);
}

#[test]
fn puma_composite_matches_cpu() {
    // Measured on llvmpipe: 59 of 256 beyond 1 % (54 with a discrete event, 5 smooth),
    // device-only 9 at 1e-5 rad (40 at 1e-7 rad with the earlier friction solve); no
    // stability flip.
    check(&puma(), "puma", Kind::Composite, COUNT, 13, 80, 12);
}

#[test]
fn puma_swarm_matches_cpu() {
    // Measured on llvmpipe: 36 of 256 beyond 1 % (30 with a discrete event, 6 smooth),
    // device-only 11 at 1e-5 rad (22 at 1e-7 rad with the earlier friction solve); no
    // stability flip.
    check(&puma(), "puma", Kind::Swarm, COUNT, 14, 46, 13);
}

/// Largest deviation of a GPU trajectory from the CPU's: (signal, row, cpu, gpu) beyond
/// 1 % relative and 1e-5 absolute, and the count of such samples.
fn trajectory_gap(
    c: &flexarm::scenario::runner::TimeSeries,
    g: &flexarm::scenario::runner::TimeSeries,
) -> (usize, usize, String) {
    assert_eq!(c.t.len(), g.t.len(), "rows");
    assert_eq!(c.t, g.t, "times");
    let mut beyond = 0;
    let mut compared = 0;
    let mut worst = (0.0, String::new());
    let mut cmp = |name: &str, a: &[f64], b: &[f64]| {
        assert_eq!(a.len(), b.len(), "{name}");
        for (r, (x, y)) in a.iter().zip(b).enumerate() {
            if x.is_nan() || y.is_nan() {
                assert!(x.is_nan() && y.is_nan(), "{name} row {r}: {x} vs {y}");
                continue;
            }
            compared += 1;
            let d = (x - y).abs();
            if d > 1e-5 {
                let rel = d / x.abs();
                if rel > worst.0 {
                    worst = (rel, format!("{name} row {r}: cpu {x:e} gpu {y:e}"));
                }
                if rel > 0.01 {
                    beyond += 1;
                }
            }
        }
    };
    for j in 0..c.joints.len() {
        let n = &c.joints[j];
        cmp(&format!("q_link {n}"), &c.q_link[j], &g.q_link[j]);
        cmp(&format!("q_motor {n}"), &c.q_motor[j], &g.q_motor[j]);
        cmp(&format!("v_link {n}"), &c.v_link[j], &g.v_link[j]);
        cmp(&format!("v_motor {n}"), &c.v_motor[j], &g.v_motor[j]);
        cmp(
            &format!("v_motor_measured {n}"),
            &c.v_motor_measured[j],
            &g.v_motor_measured[j],
        );
        cmp(&format!("q_des {n}"), &c.q_des[j], &g.q_des[j]);
        cmp(&format!("tau_motor {n}"), &c.tau_motor[j], &g.tau_motor[j]);
        cmp(
            &format!("tau_friction {n}"),
            &c.tau_friction[j],
            &g.tau_friction[j],
        );
    }
    for a in 0..3 {
        cmp(&format!("tip {a}"), &c.tip[a], &g.tip[a]);
        cmp(&format!("tip_des {a}"), &c.tip_des[a], &g.tip_des[a]);
    }
    (
        compared,
        beyond,
        format!("max relative {:.3e} at {}", worst.0, worst.1),
    )
}

/// The decimated trajectory on the device equals the CPU runner's (`Recording::Every`), on the
/// planar path (TRLFJ swarm + LuGre) and the general one (PUMA 560 composite + LuGre-PD).
#[test]
fn trajectory_matches_cpu() {
    use flexarm::batch::gpu::run_batch_with;
    use flexarm::batch::rollout::run_rollout_cached;
    let Some(ctx) = context() else { return };
    let trlfj = assemble(
        &include_str!("../scenarios/trlfj_swarm.toml")
            .replace("../urdf/trlfj.urdf", "x.urdf")
            .replace("duration = 5\n", "duration = 0.5\n")
            // Ideal sensors: no encoder count to flip between f32 and f64.
            .replace("encoder_resolution_rad = 0.0015\n", "")
            .replace("velocity_filter_hz = 50\n", ""),
        TRLFJ,
    );
    let puma = assemble(
        &include_str!("../scenarios/puma560_composite.toml")
            .replace(
                "robot = \"../urdf/puma560_flex.urdf\"",
                "robot = \"x.urdf\"",
            )
            .replace("duration = 3.0", "duration = 0.3"),
        PUMA,
    );
    let every = 7;
    for (label, sc) in [("trlfj swarm", &trlfj), ("puma composite", &puma)] {
        let c = build_controller(sc).unwrap();
        let g = run_batch_with(
            &ctx,
            &jobs(std::slice::from_ref(sc), std::slice::from_ref(&c)),
            Some(every),
        )
        .unwrap()
        .remove(0)
        .unwrap();
        let cpu = run_rollout_cached(sc, None, Some(every)).unwrap();
        let (gt, ct) = (
            g.trajectory.expect("gpu trajectory"),
            cpu.trajectory.expect("cpu"),
        );
        let rows = ct.t.len();
        let (compared, beyond, worst) = trajectory_gap(&ct, &gt);
        eprintln!(
            "{label}: {rows} rows, {compared} samples compared, {beyond} beyond 1 % and 1e-5; {worst}"
        );
        assert!(rows >= 20, "{label}: {rows} rows");
        assert_eq!(beyond, 0, "{label}: {worst}");
    }
}

fn trlfj() -> Arm {
    Arm {
        urdf: TRLFJ.to_string(),
        joints: vec!["shoulder".into(), "elbow".into()],
        tip: "tip",
        lugre: vec!["shoulder".into(), "elbow".into()],
        kp: 200.0,
        kd: 25.0,
        torque: vec![3.0, 1.0],
        target: 1.0,
    }
}

/// Planar chains through the general path on the device against the planar path on the
/// device (two f32 implementations of the same dynamics), and the general path against the
/// CPU: random TRLFJ rollouts of every controller kind.
#[test]
fn planar_through_general_path_matches_planar_path() {
    let Some(mut ctx) = context() else { return };
    let mut broken = vec![];
    for (kind, seed) in [
        (Kind::OpenLoop, 21),
        (Kind::Rigid, 22),
        (Kind::Composite, 23),
        (Kind::Swarm, 24),
    ] {
        // One coupling per kind and friction on both joints: two kernel shapes per kind
        // (planar, general), as llvmpipe compiles each shape for minutes here.
        let coupling = match kind {
            Kind::OpenLoop | Kind::Composite => "full",
            Kind::Rigid | Kind::Swarm => "reduced",
        };
        let texts = random_texts(&trlfj(), kind, COUNT_PLANAR, seed, Some(coupling), false);
        let scs: Vec<Scenario> = texts.iter().map(|t| assemble(t, TRLFJ)).collect();
        ctx.set_general_path(false);
        let planar = gpu_records(&ctx, &scs);
        ctx.set_general_path(true);
        let general = gpu_records(&ctx, &scs);
        let cpu: Vec<RolloutRecord> = scs.iter().map(|s| run_rollout(s).expect("cpu")).collect();
        // Bounds: PLANAR_BOUNDS (measured counts and their slack there).
        for (what, a, (bound, only_bound)) in [
            ("planar vs general", &planar, (PLANAR_BOUNDS.0, None)),
            (
                "cpu vs general",
                &cpu,
                (PLANAR_BOUNDS.1, Some(PLANAR_BOUNDS.2)),
            ),
        ] {
            let mut gap = Gap::default();
            for i in 0..scs.len() {
                compare(
                    i,
                    &scs[i],
                    &a[i],
                    &general[i],
                    &mut gap,
                    &format!("{what} {kind:?}"),
                );
            }
            eprintln!(
                "trlfj {what} {kind:?}: {} metrics compared, max relative gap {:.3e} ({}), \
                 stability flips {}, diverged on both {}, rollouts beyond 1 %: {:?}",
                gap.compared,
                gap.max_rel,
                gap.worst,
                gap.stability_mismatch.len(),
                gap.unstable_both,
                gap.rollouts_beyond
            );
            if gap.rollouts_beyond.len() > bound {
                broken.push(format!(
                    "{what} {kind:?}: {} beyond (bound {bound}): {:#?}",
                    gap.rollouts_beyond.len(),
                    gap.failures
                ));
            }
            if let Some(only_bound) = only_bound {
                let label = format!("trlfj {what} {kind:?}");
                let only = device_only(
                    &trlfj(),
                    &texts,
                    &cpu,
                    &gap.rollouts_beyond,
                    &label,
                    F32_PERTURBATION,
                );
                if only.len() > only_bound {
                    broken.push(format!(
                        "{label}: {} device-only (bound {only_bound}): {only:?}",
                        only.len()
                    ));
                }
            }
        }
    }
    assert!(broken.is_empty(), "{broken:#?}");
}

/// Rollouts per controller kind of the planar cross-check.
const COUNT_PLANAR: usize = 256;
/// Bounds of the planar cross-check per kind: rollouts beyond 1 % between the two device
/// paths; between the CPU and the general path; and of those, device-only ([`device_only`]
/// at [`F32_PERTURBATION`], as tests/gpu.rs). Measured on llvmpipe, 256 per kind: between the
/// device paths 0 in every kind (largest gap 0.094 %, swarm; 0.41 % with the earlier
/// friction solve); CPU against the general path 0
/// (open loop), 5 (rigid: near-threshold tip and elbow final errors), 2 (composite), 1
/// (swarm), device-only 0, 3, 1, 0; plus slack for other devices' rounding. The test took
/// 4.3 min (wall, one test at a time, load 6–9) against 2.3 min at 64 per kind.
const PLANAR_BOUNDS: (usize, usize, usize) = (2, 7, 4);

/// The 8-joint spatial chain, composite controller (`full` coupling: 16 tree bodies; one
/// kernel shape: LuGre or Coulomb–viscous on the five friction joints). Measured on llvmpipe,
/// 256 rollouts: 75 beyond 1 %, 63 with a discrete event (encoder count or Coulomb
/// stick/slip), 12 smooth; no stability flip (7 diverged on both, at the same instants). The
/// CPU itself moves 67 of the 75 beyond 1 % under 1e-5 rad ([`PERTURBATION_3D`]; 32 of the 74
/// of the earlier friction solve under 1e-7 rad); the other 8 are all small final errors of
/// LuGre joints come to rest (3.5e-6 … 1.04e-3 rad, 1.0e-5 … 2.3e-5 rad apart: just above the
/// 1e-5 floor).
/// Bounds 96 and 11 (+30 % for other devices' rounding). Cost: one compile of this 16-body
/// shape ≈ 100 s of CPU (against ≈ 20 s for a 2-joint chain: LLVM's register allocation of
/// the fully inlined kernel, about 40 % of it in the tree passes, measured by probing the
/// kernel's parts); the test took 4.1 min of wall time here at 256 (device 232 s, CPU
/// 20 s) against 1.7 min at 32.
#[test]
fn chain8_composite_matches_cpu() {
    check(
        &chain8(),
        "chain8",
        Kind::Composite,
        CHAIN8_COUNT,
        31,
        96,
        11,
    );
}

/// Rollouts of the 8-joint chain test: the 256.
const CHAIN8_COUNT: usize = 256;

/// The divergence-time gap of TRLFJ swarm #45 of seed 24 (planar cross-check, `reduced`,
/// RK4, LuGre, ideal sensors, α = β ≈ 81: a gain run-away): CPU 0.0627 s, general device path
/// 0.0727 s. Not a kernel difference: the divergence time itself is ill-conditioned. Moving
/// the CPU's start by ±1e-7 rad (one joint, link and motor together) moved it over
/// 0.0566 … 0.0868 s (measured: shoulder +1e-7 0.0566, −1e-7 0.0868; elbow +1e-7 0.0578,
/// −1e-7 0.0848), far more than the 10 % of `compare`; the device's time lies inside that
/// spread. f32 rounding is a perturbation of that order (1e-7 relative), so no f32 kernel
/// can be expected to meet the 10 % here.
#[test]
fn trlfj_swarm_45_divergence_time_is_ill_conditioned() {
    let text = &random_texts(
        &trlfj(),
        Kind::Swarm,
        COUNT_PLANAR,
        24,
        Some("reduced"),
        false,
    )[45];
    let base = run_rollout(&assemble(text, TRLFJ)).expect("cpu");
    let t0 = base.unstable_t_s.expect("#45 diverges on the CPU");
    let mut times = vec![t0];
    for joint in ["shoulder", "elbow"] {
        for d in [1e-7, -1e-7] {
            let moved = format!("{text}[initial]\nq_link = {{ {joint} = {d:e} }}\n");
            let r = run_rollout(&assemble(&moved, TRLFJ)).expect("cpu");
            times.push(r.unstable_t_s.expect("diverges from the moved start too"));
        }
    }
    let (lo, hi) = times
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    eprintln!("trlfj swarm #45: CPU divergence times {times:?}");
    // Measured spread 0.0302 s (48 % of t0); the compare criterion is 10 %.
    assert!(
        hi - lo > 0.3 * t0,
        "spread {lo} … {hi} s: the divergence time is well-conditioned after all"
    );
    let Some(mut ctx) = context() else { return };
    ctx.set_general_path(true);
    let g = gpu_records(&ctx, &[assemble(text, TRLFJ)]).remove(0);
    let tg = g.unstable_t_s.expect("#45 diverges on the device");
    eprintln!("trlfj swarm #45: device (general path) {tg} s");
    assert!(
        (lo..=hi).contains(&tg),
        "device {tg} s outside the CPU's spread {lo} … {hi} s"
    );
}

/// The general path in f64 (`--gpu-precision f64`): `count` random composite rollouts of
/// `arm` through the general path (one kernel shape) against the CPU, stability equal and
/// every metric within `tol` relative (1e-12 absolute floor); then the same batch with the
/// device limits forced small gives identical records.
/// `test`: the calling test function (the registry entry names it).
fn general_f64_check(arm: &Arm, label: &str, test: &str, count: usize, tol: f64) {
    use flexarm::batch::gpu::SplitLimits;
    let Some(mut ctx) = gpu_context::context_f64() else {
        return;
    };
    ctx.set_general_path(true);
    let scs = random_batch(arm, Kind::Composite, count, 21, Some("full"), false);
    let cs: Vec<Controller> = scs
        .iter()
        .map(|s| build_controller(s).expect("controller"))
        .collect();
    let one = run_batch(&ctx, &jobs(&scs, &cs)).expect("device");
    let mut worst = (0.0, 0, String::new());
    for (i, (s, g)) in scs.iter().zip(&one).enumerate() {
        let g = g.as_ref().expect("rollout");
        let c = run_rollout(s).expect("cpu");
        assert_eq!(c.stable, g.stable, "{label} #{i}: stable");
        assert_eq!(c.steps, g.steps, "{label} #{i}: steps");
        for (k, cv) in &c.metrics {
            let d = (g.metrics[k] - cv).abs();
            if d > 1e-12 && d / cv.abs() > worst.0 {
                worst = (
                    d / cv.abs(),
                    i,
                    format!("{k}: cpu {cv:e} gpu {:e}", g.metrics[k]),
                );
            }
        }
    }
    eprintln!("{label} f64 general path: largest relative gap {worst:?}");
    assert!(worst.0 <= tol, "{label}: {worst:?}");
    record_gpu(
        &adapter_of(&ctx),
        Check {
            id: &format!("gpu-f64-{label}-general-composite"),
            claim: &format!(
                "WGSL kernels in f64, general (3-D tree) path, {count} random {} composite \
                 rollouts (`full` coupling, LuGre); stability flags and steps equal; split \
                 dispatches identical",
                label.to_uppercase()
            ),
            against: "the CPU runner (f64) on the same rollouts",
            test: &format!("tests/gpu_chain3d.rs {test}"),
            gap: "largest relative metric gap (1e-12 absolute floor)",
            measured: worst.0,
            bound: tol,
        },
    );
    ctx.set_limits(SplitLimits {
        max_buffer_bytes: 1 << 16,
        max_workgroups: 1,
        max_rollouts: 3,
        dispatches_per_submit: 2,
    });
    let split = run_batch(&ctx, &jobs(&scs, &cs)).expect("device");
    assert_eq!(one, split);
}

/// TRLFJ through the general path in f64 (a 2-joint tree with the `full` coupling's rotor
/// bodies: compiles in CI time on llvmpipe).
#[test]
fn trlfj_general_path_f64_matches_cpu_and_splits() {
    general_f64_check(
        &trlfj(),
        "trlfj",
        "trlfj_general_path_f64_matches_cpu_and_splits",
        16,
        1e-9,
    );
}

/// The PUMA 560 in f64: measured on llvmpipe, 16 composite rollouts, largest relative gap
/// 1.3e-11 (`joints.j1.sse_pct`), split identical. `#[ignore]`d: 516 s on this shared 2-core
/// machine, almost all of it compiling the 6-joint f64 tree kernel.
#[test]
#[ignore]
fn puma_f64_matches_cpu_and_splits() {
    general_f64_check(&puma(), "puma", "puma_f64_matches_cpu_and_splits", 16, 1e-9);
}
