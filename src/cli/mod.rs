//! The `flexarm` command line.
//!
//! * `flexarm run [SCENARIO.toml] [--out DIR]` — runs a scenario (default: the built-in
//!   app.II open-loop TRLFJ) and writes `timeseries.csv`, `summary.json` and PNG plots.
//! * `flexarm sweep FILE` — grid / Monte Carlo sweep (see [`sweep`]).
//! * `flexarm check FILE` — validates a URDF or a scenario and prints the model facts.
//! * `flexarm modes URDF` — natural frequencies and mode shapes of flexible links.
//! * `flexarm tune FILE.toml [--out DIR] [--threads N]` — robust tuning by CMA-ES over
//!   Monte-Carlo plants (see [`tune`]).

pub mod bench;
pub mod export;
pub mod modes;
pub mod piezo;
pub mod piezo_sweep;
pub mod progress;
pub mod sweep;
pub mod tune;

use clap::{Parser, Subcommand};
use flexarm::model::input::num;
use flexarm::model::{Model, urdf};
use flexarm::output::policy::OutputDir;
use flexarm::scenario::kind::FileKind;
use flexarm::scenario::{Scenario, report, runner};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Elastic-joint robot arm simulation and control.
#[derive(Debug, Parser)]
#[command(name = "flexarm", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario and write timeseries.csv, summary.json and plots.
    ///
    /// Example: `flexarm run scenarios/trlfj_swarm.toml --duration 1 --set controller.alpha=30`.
    Run {
        /// Scenario TOML file (see scenarios/); omitted: the built-in default scenario.
        scenario: Option<PathBuf>,
        /// Output directory (default: `out/<scenario name>`). A non-empty directory that
        /// flexarm did not write is refused unless --force.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write into a non-empty output directory flexarm did not write (nothing in it is
        /// deleted).
        #[arg(long)]
        force: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Override `simulation.duration`, s (> 0).
        #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
        duration: Option<f64>,
        /// Override `simulation.dt` (the integration step), s (> 0).
        #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
        dt: Option<f64>,
        /// Override `simulation.backend`: native (flexarm's dynamics) or rapier.
        #[arg(long, value_parser = ["native", "rapier"])]
        backend: Option<String>,
        /// Set a value of the scenario (repeatable): a number as a sweep file's path names it,
        /// e.g. `--set controller.alpha=30`, `--set robot.joints.elbow.stiffness=4.5`,
        /// `--set plant.true_friction.shoulder.scale=1.2`; or a string or boolean at its TOML
        /// key, e.g. `--set simulation.backend=rapier`, `--set plant.urdf_effort_limits=false`.
        #[arg(long = "set", value_name = "PATH=VALUE", allow_hyphen_values = true)]
        set: Vec<String>,
        /// Do not saturate motor torques at the URDF effort limits (same as the scenario key
        /// `plant.urdf_effort_limits = false`).
        #[arg(long)]
        ignore_effort_limits: bool,
        /// Also write `arm.gif` (and `arm.mp4` when ffmpeg is on the PATH): the arm moving.
        #[command(flatten)]
        animate: AnimateArgs,
    },
    /// Identification experiments on the simulated plant.
    Identify {
        /// Which experiment.
        #[command(subcommand)]
        what: IdentifyWhat,
    },
    /// Run the thesis experiments on the simulated realistic plant and write the tables of
    /// thesis figures beside ours, with a verdict on each conclusion.
    Reproduce {
        /// Output directory (default: `out/reproduce`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write into a non-empty output directory flexarm did not write.
        #[arg(long)]
        force: bool,
        /// One case per table (as CI runs it).
        #[arg(long)]
        quick: bool,
    },
    /// Quick built-in throughput measurement (steps/s per rotor-coupling variant, LuGre cost).
    Bench {
        /// Steps per repetition of the open-loop cases.
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        /// Repetitions (the best is reported).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// Largest batch of the batch cases (1e2, 1e3, … up to this many rollouts).
        #[arg(long, default_value_t = 10_000)]
        max_batch: usize,
        /// Smallest batch of the batch cases (the powers of ten from 1e2 below it are skipped).
        #[arg(long, default_value_t = 100)]
        min_batch: usize,
        /// Threads of the all-threads batch rows (default: all CPUs).
        #[arg(long)]
        threads: Option<usize>,
        /// Also write the rows as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Batch rows on: auto (CPU and, when there is an adapter, GPU side by side) | gpu |
        /// cpu.
        #[arg(long, default_value = "auto")]
        backend: flexarm::batch::gpu::Backend,
        /// Precisions of the GPU rows, e.g. `f32,f64` for both side by side (one row per
        /// adapter × precision × batch size).
        #[arg(long, value_delimiter = ',', default_value = "f32")]
        gpu_precision: Vec<flexarm::batch::gpu::Precision>,
    },
    /// Grid / Monte Carlo parameter sweep of a base scenario (results.csv, summary.json,
    /// plots); `flexarm sweep merge DIR…` joins `--shard` outputs.
    Sweep(sweep::SweepArgs),
    /// Robust tuning of design variables by CMA-ES over Monte-Carlo plant variations; writes
    /// generations.csv, convergence.png, summary.json and best.toml.
    Tune {
        /// Tune file (TOML; README, Robust tuning; example scenarios/tune_swarm_robust.toml).
        file: PathBuf,
        /// Output directory (default: `out/<file stem>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Rollout threads (default: all logical CPUs).
        #[arg(long)]
        threads: Option<usize>,
        /// Write into a non-empty output directory (also one flexarm did not write or another
        /// command wrote).
        #[arg(long)]
        force: bool,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// Where the rollouts run: auto | gpu | cpu (as for `flexarm sweep`).
        #[arg(long, default_value = "auto")]
        backend: flexarm::batch::gpu::Backend,
        /// Float precision of the GPU kernels: f32 | f64 (as for `flexarm sweep`).
        #[arg(long, default_value = "f32")]
        gpu_precision: flexarm::batch::gpu::Precision,
    },
    /// Natural frequencies of a flexible-link arm (links clamped, with their end loads, on a
    /// free hub; the whole linearized arm) and a PNG of its mode shapes.
    Modes {
        /// URDF with `<flexarm:flexible_link>` links.
        urdf: PathBuf,
        /// Output directory (default: `out/modes`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Frequencies per link.
        #[arg(long, default_value_t = 4)]
        count: usize,
        /// Write into a non-empty output directory flexarm did not write (nothing in it is
        /// deleted).
        #[arg(long)]
        force: bool,
    },
    /// Piezo-patch vibration suppression studies of a flexible link: patch placement
    /// (`place`), the gain study of the hub manoeuvre (`gains`) and the delay stability map
    /// (`delay`).
    Piezo(piezo::PiezoArgs),
    /// Export an arm to another simulator: `flexarm export mjcf FILE --out FILE.xml`.
    Export(export::ExportArgs),
    /// Validate any flexarm file (robot URDF, scenario, sweep, tune or piezo configuration),
    /// say which kind it is and print what it describes.
    Check {
        /// The file.
        file: PathBuf,
    },
}

/// Animation options of `flexarm run` and `flexarm sweep` ([`flexarm::output::animate`]).
#[derive(Debug, Clone, clap::Args)]
pub struct AnimateArgs {
    /// Write `arm.gif` (and `arm.mp4` when ffmpeg is on the PATH) of the arm moving.
    #[arg(long)]
    pub animate: bool,
    /// Frames per second of the animation (1–50).
    #[arg(long, default_value_t = 20.0, value_name = "FPS")]
    pub fps: f64,
    /// Orthographic view: along x, y, z (top view) or iso.
    #[arg(long, default_value = "z", value_name = "x|y|z|iso")]
    pub view: flexarm::output::animate::View,
    /// Exaggeration factor of the flexible links' bending in the animation.
    #[arg(long, default_value_t = 1.0, value_name = "FACTOR")]
    pub exaggerate: f64,
}

impl AnimateArgs {
    /// The drawing options.
    pub fn options(&self) -> flexarm::output::animate::AnimateOptions {
        flexarm::output::animate::AnimateOptions {
            fps: self.fps,
            view: self.view,
            exaggeration: self.exaggerate,
            ..Default::default()
        }
    }
}

/// Identification experiments.
#[derive(Debug, Subcommand)]
pub enum IdentifyWhat {
    /// Friction map by triangle-wave experiments and LM fit, plus the breakaway ramp;
    /// writes points.csv, fit.json and friction_fit.png.
    Friction {
        /// Scenario with the plant (and an optional `[identification]` section).
        scenario: PathBuf,
        /// Output directory (default: `out/<scenario name>/identify_friction`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write into a non-empty output directory flexarm did not write.
        #[arg(long)]
        force: bool,
    },
    /// Work–Energy friction compensation: breakaway torque a, calibration works, slope b
    /// (README, Identification).
    WorkEnergy {
        /// Scenario with a model-based controller and a desired rest-to-rest motion.
        scenario: PathBuf,
        /// Then repeat the calibration with the compensator in place until the energy
        /// balance closes on the compensated run (at most this many runs, default 20).
        #[arg(long, value_name = "MAX_RUNS", num_args = 0..=1, default_missing_value = "20")]
        refine: Option<usize>,
        /// Output directory (default: `out/<scenario name>/identify_work_energy`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write into a non-empty output directory flexarm did not write.
        #[arg(long)]
        force: bool,
    },
}

/// Identification experiments run on flexarm's native dynamics; say so when the scenario asks
/// for another backend.
fn note_identification_backend(sc: &Scenario) {
    if sc.spec.simulation.backend != flexarm::scenario::Backend::Native {
        eprintln!(
            "note: {}: identification experiments run on the native backend (the scenario's \
             simulation.backend is used by `flexarm run`)",
            sc.source
        );
    }
}

/// Exit status of a command stopped by Ctrl-C after writing its partial output (128 + SIGINT,
/// as shells report an interrupted command).
pub const INTERRUPTED: u8 = 130;

/// The cancel flag a Ctrl-C sets, printing `what` ("interrupted: …") on stderr. The handler is
/// installed once per process; where one is already installed (a second command in the same
/// process, e.g. a test) the flag is never set by Ctrl-C.
pub(crate) fn interrupt_flag(what: &'static str) -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let cancel = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = cancel.clone();
    let _ = ctrlc::set_handler(move || {
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
        eprintln!("\ninterrupted: {what}");
    });
    cancel
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    // `flexarm … | head -1`: a closed pipe ends the process quietly, as for other Unix tools,
    // instead of a panic in `println!`.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    flexarm::progress::set_observer(Some(std::sync::Arc::new(progress::TerminalProgress)));
    match execute(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Executes a parsed command line.
pub fn execute(cli: Cli) -> Result<ExitCode, Box<dyn std::error::Error>> {
    match cli.command {
        Command::Run {
            scenario,
            out,
            force,
            quiet,
            duration,
            dt,
            backend,
            set,
            ignore_effort_limits,
            animate,
        } => {
            if let Some(p) = &scenario {
                flexarm::scenario::kind::expect_kind(p, "run", &[FileKind::Scenario])?;
            }
            let mut set = set;
            if let Some(b) = backend {
                set.push(format!("simulation.backend={b}"));
            }
            let mut sc = flexarm::scenario::overrides::load_with_overrides(
                scenario.as_deref(),
                duration,
                dt,
                &set,
            )?;
            if ignore_effort_limits {
                let mut spec = sc.spec.clone();
                spec.plant.urdf_effort_limits = false;
                sc = sc.with_spec(spec)?;
            }
            let dir = out.unwrap_or_else(|| Path::new("out").join(&sc.spec.name));
            let od = OutputDir::prepare(&dir, force)?;
            if let Some(p) = flexarm::scenario::checks::step_problem(&sc) {
                eprintln!("warning: {}: {p}", sc.source);
            }
            for w in flexarm::scenario::checks::limit_warnings(&sc) {
                eprintln!("warning: {}: {w}", sc.source);
            }
            eprintln!(
                "running '{}' ({}; {} s at Δt = {:e} s, {})",
                sc.spec.name,
                sc.source,
                sc.spec.simulation.duration,
                sc.spec.simulation.dt,
                backend_line(&sc.spec.simulation)
            );
            let res = runner::run(
                &sc,
                runner::RunOptions {
                    progress: !quiet,
                    ..Default::default()
                },
            )?;
            let mut files = report::write_all(&dir, &res)?;
            if animate.animate {
                files.extend(flexarm::output::animate::write(
                    &dir,
                    &sc.plant_model,
                    &res,
                    &animate.options(),
                )?);
            }
            od.record_all(&files);
            od.finish()?;
            print_summary(&res.summary);
            if !res.summary.stable
                && let Some(p) = flexarm::scenario::checks::step_problem(&sc)
            {
                println!("  likely cause: {p}");
            }
            for f in files {
                println!("wrote {}", f.display());
            }
            Ok(if res.summary.stable {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Identify {
            what:
                IdentifyWhat::Friction {
                    scenario,
                    out,
                    force,
                },
        } => {
            flexarm::scenario::kind::expect_kind(
                &scenario,
                "identify friction",
                &[FileKind::Scenario],
            )?;
            let sc = Scenario::load(&scenario)?;
            note_identification_backend(&sc);
            let spec = sc.spec.identification.clone().unwrap_or_default();
            let dir = out.unwrap_or_else(|| {
                Path::new("out")
                    .join(&sc.spec.name)
                    .join("identify_friction")
            });
            let od = OutputDir::prepare_for(&dir, "identify friction", force)?;
            eprintln!(
                "identifying friction on '{}' ({} speeds per joint, control at {} Hz)",
                sc.spec.name,
                spec.speed_list().len(),
                1.0 / runner::control_period(&sc)
            );
            let n_joints = spec.joints.as_ref().map_or_else(
                || {
                    (0..sc.model.n_links())
                        .filter(|&j| sc.true_friction(j).is_some())
                        .count()
                },
                |j| j.len(),
            );
            let per = flexarm::identify::experiments_per_joint(&spec);
            let bar = runner::progress_bar(true, (n_joints * per) as u64, "identify friction");
            let cancel = interrupt_flag("stopping; writing what has finished");
            let result = flexarm::identify::identify_friction_cancellable(
                &sc,
                &spec,
                &mut |joint, done| {
                    bar.set_message(&format!("identify friction: joint '{joint}'"));
                    bar.set_position(done as u64);
                },
                Some(&cancel),
            );
            bar.finish_and_clear();
            let (ids, stopped) = match result {
                Ok(ids) => (ids, None),
                Err(flexarm::identify::IdentifyError::Interrupted {
                    partial,
                    joint,
                    done,
                    total,
                }) => (partial, Some((joint, done, total))),
                Err(e) => return Err(e.into()),
            };
            let reps = flexarm::identify::report::reports(&ids);
            print!("{}", flexarm::identify::report::table(&reps));
            let total = stopped.as_ref().map_or(n_joints * per, |s| s.2);
            let (written, summary) = flexarm::identify::report::write_run(
                &dir,
                &sc.spec.name,
                &ids,
                total,
                stopped.as_ref().map(|s| (s.0.as_str(), s.1)),
            )?;
            od.record_all(&written);
            od.finish()?;
            for f in written {
                println!("wrote {}", f.display());
            }
            if let Some((joint, done, total)) = stopped {
                eprintln!(
                    "interrupted during joint '{joint}' after {done} of {total} experiments: the \
                     finished experiments' points, the fits with enough points and \
                     summary.json (\"interrupted\": true) are in {}",
                    dir.display()
                );
                for j in &summary.joints {
                    for (dir_name, f) in [("v > 0", &j.fit_positive), ("v < 0", &j.fit_negative)] {
                        if f != "fitted" {
                            eprintln!("  joint '{}' {dir_name}: not fitted ({f})", j.joint);
                        }
                    }
                }
                return Ok(ExitCode::from(INTERRUPTED));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Identify {
            what:
                IdentifyWhat::WorkEnergy {
                    scenario,
                    refine,
                    out,
                    force,
                },
        } => {
            flexarm::scenario::kind::expect_kind(
                &scenario,
                "identify work-energy",
                &[FileKind::Scenario],
            )?;
            let sc = Scenario::load(&scenario)?;
            note_identification_backend(&sc);
            let dir = out.unwrap_or_else(|| {
                Path::new("out")
                    .join(&sc.spec.name)
                    .join("identify_work_energy")
            });
            let od = OutputDir::prepare_for(&dir, "identify work-energy", force)?;
            let spec = sc.spec.identification.clone().unwrap_or_default();
            let res = flexarm::identify::work_energy::work_energy(&sc, &spec)?;
            if sc.model.n_links() > 1 {
                println!(
                    "note: {} joints — each joint's balance leaves out the work the joints do on \
                     each other, so the procedure is exact only for a single joint (the thesis \
                     uses it on the SRLFJ)",
                    sc.model.n_links()
                );
            }
            for r in &res {
                println!("{}:", report::joint_title(&r.joint));
                println!("  breakaway torque a      = {:.4} N·m", r.a);
                println!("  W_τc  (applied torque)  = {:.4} J", r.w_tau_c);
                println!("  W_viscous (c_m = {:.3})  = {:.4} J", r.c_m, r.w_viscous);
                println!(
                    "  W_coulomb (τ_c = {:.3}) = {:.4} J",
                    r.tau_coulomb, r.w_coulomb
                );
                if r.e_stored.abs() > 1e-4 * r.w_tau_c.abs().max(1e-9) {
                    println!("  ΔE_stored (calibration end) = {:.4} J", r.e_stored);
                    println!(
                        "  W_τf = −(W_τc − ΔE_stored) + W_viscous + W_coulomb = {:.4} J",
                        r.w_tau_f
                    );
                } else {
                    println!(
                        "  W_τf = −W_τc + W_viscous + W_coulomb = {:.4} J",
                        r.w_tau_f
                    );
                }
                if r.b.is_finite() {
                    println!(
                        "  b = {:.4} N·m/s  →  τ_f^WE = {:.4} {:+.4} t + {:.3} θ̇  (0 < t < {:.3} s)",
                        r.b,
                        r.a,
                        r.b,
                        r.c_m,
                        -r.a / r.b
                    );
                    if r.saturated {
                        println!(
                            "  (saturated: even this longest ramp cannot deliver W_τf along the \
                             calibration run's motion; try --refine)"
                        );
                    }
                } else {
                    println!(
                        "  b = −∞: W_τf ≤ 0, the calibration run already delivers what the model \
                         dissipates; no ramp (τ_f^WE = {:.3} θ̇)",
                        r.c_m
                    );
                }
            }
            let mut refinement = None;
            if let Some(max_runs) = refine {
                let a: BTreeMap<String, f64> = res.iter().map(|r| (r.joint.clone(), r.a)).collect();
                let b0: BTreeMap<String, f64> = res
                    .iter()
                    .map(|r| (r.joint.clone(), if r.b.is_finite() { r.b } else { -10.0 }))
                    .collect();
                let rf = flexarm::identify::work_energy::refine(&sc, &a, &b0, max_runs, 1e-4)?;
                println!("refinement (energy balance on the compensated run):");
                for (k, it) in rf.iterates.iter().enumerate() {
                    for (name, w) in &it.works {
                        println!(
                            "  run {k} {}: b = {:+.5} N·m/s, missing energy {:+.3e} J, \
                             final error link {:+.3e} / motor {:+.3e} rad",
                            report::joint_title(name),
                            it.b[name],
                            w.missing,
                            w.final_err_rad,
                            w.final_motor_err_rad
                        );
                    }
                }
                for (name, b) in &rf.b {
                    println!(
                        "  refined b[{name}] = {b:.5} N·m/s{}",
                        if rf.converged { "" } else { " (not converged)" }
                    );
                }
                refinement = Some(rf);
            }
            let written =
                flexarm::identify::work_energy::write(&dir, &sc, &res, refinement.as_ref())?;
            od.record_all(&written);
            od.finish()?;
            for f in written {
                println!("wrote {}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Reproduce { out, quick, force } => {
            let dir = out.unwrap_or_else(|| Path::new("out").join("reproduce"));
            let od = OutputDir::prepare_for(&dir, "reproduce", force)?;
            eprintln!("reproducing the thesis experiments into {}", dir.display());
            let cancel = interrupt_flag("stopping after the running experiment");
            let rep = match flexarm::reproduce::reproduce_with(&dir, quick, true, Some(cancel)) {
                Ok(rep) => rep,
                Err(e) => {
                    if let flexarm::reproduce::ReproduceError::Interrupted { files, .. } = &e {
                        // The partial output is flexarm's: mark it as such.
                        od.record_all(files);
                        od.finish()?;
                        eprintln!("{e}");
                        return Ok(ExitCode::from(INTERRUPTED));
                    }
                    return Err(e.into());
                }
            };
            od.record_all(&rep.files);
            od.finish()?;
            let held = rep.verdicts.iter().filter(|v| v.holds()).count();
            for v in &rep.verdicts {
                println!(
                    "[{}] {} — {} ({})",
                    v.status.text(),
                    v.table,
                    v.conclusion,
                    v.evidence
                );
            }
            println!(
                "{held} of {} thesis conclusions hold; tables in {}",
                rep.verdicts.len(),
                dir.join("reproduce.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Modes {
            urdf,
            out,
            count,
            force,
        } => {
            flexarm::scenario::kind::expect_kind(&urdf, "modes", &[FileKind::Robot])?;
            let out = out.unwrap_or_else(|| Path::new("out").join("modes"));
            modes::run(&urdf, &out, count, force)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            steps,
            reps,
            max_batch,
            min_batch,
            threads,
            json,
            backend,
            gpu_precision,
        } => {
            for (flag, v) in [
                ("--steps", steps),
                ("--reps", reps),
                ("--max-batch", max_batch),
            ] {
                if v == 0 {
                    return Err(format!("bench {flag} must be ≥ 1").into());
                }
            }
            if threads == Some(0) {
                return Err("bench --threads must be ≥ 1".into());
            }
            if min_batch > max_batch {
                return Err(format!(
                    "bench --min-batch {min_batch} must not exceed --max-batch {max_batch}"
                )
                .into());
            }
            if let Some(p) = &json {
                // Fail now, not after minutes of measuring.
                std::fs::write(p, "").map_err(|e| format!("{}: {e}", p.display()))?;
            }
            eprintln!("measuring (all rows in one process, side by side)…");
            let machine = bench::Machine::current();
            let rows = bench::run(bench::BenchOptions {
                steps,
                reps,
                max_batch,
                min_batch,
                threads,
                backend,
                gpu_precision,
            });
            println!(
                "{:<62} {:>7} {:>7} {:>13} {:>10} {:>12} {:>8}",
                "case", "threads", "batch", "steps/s", "µs/step", "rollouts/s", "target"
            );
            let num = |v: f64, d: usize| {
                if v.is_finite() {
                    format!("{v:.d$}")
                } else {
                    "—".into()
                }
            };
            for r in &rows {
                let target = match (r.target_steps_per_s, r.target_ratio) {
                    (Some(t), Some(x)) if x >= 1.0 => format!("met ({:.1e})", t),
                    (Some(t), Some(x)) => format!("{:.0} % of {:.1e}", 100.0 * x, t),
                    (None, Some(x)) if x >= 1.0 => "≤ 1.5: met".into(),
                    (None, Some(_)) => "> 1.5: missed".into(),
                    _ => r
                        .vs_scalar
                        .map_or(String::new(), |x| format!("{x:.2}× the scalar row")),
                };
                println!(
                    "{:<62} {:>7} {:>7} {:>13} {:>10} {:>12} {}",
                    r.case,
                    r.threads,
                    r.batch,
                    num(r.steps_per_s, 0),
                    num(r.us_per_step, 3),
                    r.rollouts_per_s.map_or(String::new(), |v| num(v, 0)),
                    target
                );
            }
            if let Some(p) = &json {
                report::write_json(p, &bench::BenchReport { machine, rows })?;
                println!("wrote {}", p.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep(args) => sweep::execute(args),
        Command::Piezo(args) => piezo::execute(args),
        Command::Export(args) => export::execute(args),
        Command::Tune {
            file,
            out,
            threads,
            force,
            quiet,
            backend,
            gpu_precision,
        } => tune::run(&file, out, threads, force, quiet, backend, gpu_precision),
        Command::Check { file } => {
            // A file that cannot be classified (unreadable, not TOML, no known keys) goes to the
            // loader its extension names, which reports what is wrong with it and where.
            let kind = flexarm::scenario::kind::detect_kind(&file).unwrap_or(
                if file.extension().is_some_and(|e| e == "toml") {
                    FileKind::Scenario
                } else {
                    FileKind::Robot
                },
            );
            println!("{}: {}", file.display(), kind.describe());
            match kind {
                FileKind::Robot => {
                    let model = urdf::load_file(&file)?;
                    print_model(&model);
                    println!("ok");
                    return Ok(ExitCode::SUCCESS);
                }
                FileKind::Scenario => {}
                FileKind::Sweep => {
                    let spec = flexarm::batch::sweep::SweepSpec::load(&file)?;
                    for n in &spec.notes {
                        println!("{n}");
                    }
                    println!(
                        "sweep of '{}' ({}): {} grid points × {} samples = {} rollouts",
                        spec.base.scenario.spec.name,
                        spec.base.file.display(),
                        spec.grid_points(),
                        spec.samples(),
                        spec.rollouts()
                    );
                    println!("ok");
                    return Ok(ExitCode::SUCCESS);
                }
                FileKind::PiezoSweep => {
                    flexarm::piezo::batch::sweep::PiezoSweep::load(&file)?;
                    println!("ok");
                    return Ok(ExitCode::SUCCESS);
                }
                FileKind::Tune => {
                    let spec = flexarm::batch::tune::TuneSpec::load(&file)?;
                    println!(
                        "tune of '{}' ({}): {} design variables ({}), {} Monte-Carlo samples per \
                         candidate, objective {} {}",
                        spec.base.scenario.spec.name,
                        spec.base.file.display(),
                        spec.design.len(),
                        spec.design
                            .iter()
                            .map(|d| d.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                        spec.samples,
                        spec.robust.name(),
                        spec.objective
                    );
                    println!("ok");
                    return Ok(ExitCode::SUCCESS);
                }
                FileKind::Piezo => {
                    let f = flexarm::piezo::FlpFile::load(&file)?;
                    println!(
                        "flexible link with piezo patch: beam {} m, {} elements, {} modes in the \
                         study",
                        num(f.beam.length_m),
                        f.study.elements,
                        f.study.modes
                    );
                    println!("ok");
                    return Ok(ExitCode::SUCCESS);
                }
            }
            let sc = Scenario::load(&file)?;
            let sim = &sc.spec.simulation;
            println!(
                "scenario '{}': {} s at Δt = {} s ({} steps), integrator {}, rotor coupling {}, \
                 backend {}, tip link '{}'",
                sc.spec.name,
                num(sim.duration),
                num(sim.dt),
                (sim.duration / sim.dt).round(),
                flexarm::scenario::checks::integrator_of(&sc).name(),
                sim.rotor_coupling.name(),
                match sim.backend {
                    flexarm::scenario::Backend::Native => "native",
                    flexarm::scenario::Backend::Rapier => "rapier",
                },
                sc.model.frames[sc.tip_frame].name
            );
            print_model(&sc.model);
            if let Some(l) = flexarm::scenario::checks::stability_limit(&sc) {
                println!(
                    "largest stable Δt of {} ≈ {:.3e} s (linearized plant at the initial state, \
                     {} mode{}; the limiting one at {:.4} Hz, ζ = {:.3}, is mostly the {}, \
                     {:.0} % of its kinetic energy)",
                    flexarm::scenario::checks::integrator_of(&sc).name(),
                    l.dt_max,
                    l.modes,
                    if l.modes == 1 { "" } else { "s" },
                    l.freq_hz,
                    l.zeta,
                    l.coordinate,
                    100.0 * l.energy_share
                );
            }
            for b in flexarm::scenario::checks::bristle_modes(&sc) {
                println!(
                    "LuGre bristles of joint '{}': {:.4} Hz, ζ = {:.3}; an explicit friction step \
                     would need Δt ≤ {:.3e} s, flexarm's is implicit and adds no bound",
                    b.joint, b.freq_hz, b.zeta, b.explicit_dt_max
                );
            }
            let warnings = flexarm::scenario::checks::limit_warnings(&sc);
            for w in &warnings {
                println!("warning: {w}");
            }
            if let Some(p) = flexarm::scenario::checks::step_problem(&sc) {
                eprintln!("error: {}: {p}", sc.source);
                return Ok(ExitCode::from(1));
            }
            println!(
                "ok{}",
                if warnings.is_empty() {
                    String::new()
                } else {
                    format!(
                        " ({} warning{})",
                        warnings.len(),
                        if warnings.len() == 1 { "" } else { "s" }
                    )
                }
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Prints DOF, masses and compliant joints with their locked-rotor natural frequencies.
pub fn print_model(m: &Model) {
    println!(
        "robot '{}': {} movable joints, {} compliant → {} degrees of freedom (q: {}, θ: {})",
        m.name,
        m.n_links(),
        m.n_motors(),
        m.n_dof(),
        m.n_links(),
        m.n_motors()
    );
    if m.has_flexible_links() {
        println!(
            "  + {} modal amplitudes of flexible links → {} coordinates (the masses below are \
             the rigid shadow: beams as rods)",
            m.n_modes(),
            m.n_dof() + m.n_modes()
        );
    }
    println!("moving mass {:.4} kg", m.moving_mass());
    for (i, j) in m.joints.iter().enumerate() {
        let b = &m.bodies[i];
        println!(
            "  joint '{}' ({}) moves '{}': {} kg, centre of mass [{:.4}, {:.4}, {:.4}] m",
            j.name,
            match (j.kind, j.continuous) {
                (_, true) => "continuous",
                (flexarm::model::JointKind::Revolute, false) => "revolute",
                (flexarm::model::JointKind::Prismatic, false) => "prismatic",
            },
            b.link,
            num(b.inertia.mass),
            b.inertia.com.x,
            b.inertia.com.y,
            b.inertia.com.z
        );
        if let Some(f) = m.flexible_link(i) {
            println!(
                "      flexible: L = {} m, EI = {:.4} N·m², ρA = {:.4} kg/m, {} {} modes",
                f.length,
                f.ei,
                f.rho_a,
                f.modes,
                f.shapes.name()
            );
        }
        if let Some(r) = j.rotor {
            println!(
                "      rotor: J = {} kg·m² (link side), N = {}",
                num(r.inertia),
                num(r.gear_ratio)
            );
        }
        if let Some(c) = j.compliance {
            let d = m.outboard_inertia_about_axis(i, &vec![0.0; m.n_links()]);
            println!(
                "      compliant: k = {} N·m/rad, d = {} N·m·s/rad; outboard inertia {:.5} kg·m² at q = 0; \
                 locked-rotor natural frequency √(k(1/J + 1/D))/2π = {:.4} Hz",
                num(c.stiffness),
                num(c.damping),
                d,
                m.natural_frequency_hz(i).unwrap_or(f64::NAN)
            );
        }
        if let Some(l) = j.limits {
            let unit = if j.kind == flexarm::model::JointKind::Prismatic {
                ("m", "N")
            } else {
                ("rad", "N·m")
            };
            let mut parts = Vec::new();
            if l.lower.is_finite() || l.upper.is_finite() {
                parts.push(format!(
                    "position [{}, {}] {}",
                    num(l.lower),
                    num(l.upper),
                    unit.0
                ));
            }
            if l.velocity.is_finite() {
                parts.push(format!("velocity {} {}/s", num(l.velocity), unit.0));
            }
            if l.effort.is_finite() {
                parts.push(format!("effort {} {}", num(l.effort), unit.1));
            }
            if !parts.is_empty() {
                println!("      limits: {}", parts.join(", "));
            }
        }
        if let Some(f) = &j.friction {
            println!(
                "      friction: {}, breakaway +{}/−{} N·m",
                match f.kind {
                    flexarm::friction::FrictionKind::Lugre => "LuGre",
                    flexarm::friction::FrictionKind::Stribeck => "Stribeck",
                    flexarm::friction::FrictionKind::CoulombViscous => "Coulomb + viscous",
                },
                num(f.breakaway_level(1.0)),
                num(f.breakaway_level(-1.0))
            );
        }
    }
}

/// Five significant digits, plain for ordinary magnitudes.
fn sig(v: f64) -> String {
    if v != 0.0 && v.is_finite() && (1e-3..1e6).contains(&v.abs()) {
        let d = (4 - v.abs().log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.d$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        };
        return s;
    }
    num(v)
}

fn print_summary(s: &runner::Summary) {
    if s.stable {
        println!(
            "'{}' finished: {} steps, {:.3} s simulated in {:.3} s wall",
            s.scenario, s.steps, s.simulated_s, s.wall_time_s
        );
    } else if let Some(u) = &s.unstable {
        let joint = if u.joint.is_empty() {
            String::new()
        } else {
            format!(" (joint '{}')", u.joint)
        };
        println!(
            "'{}' UNSTABLE at t = {:.4} s{joint}: {}",
            s.scenario, u.t, u.what
        );
    }
    for v in &s.limit_violations {
        let unit = match v.kind.as_str() {
            "position" => "rad",
            "velocity" => "rad/s",
            _ => "N·m",
        };
        println!(
            "  limit: joint '{}' {} {} {unit} beyond the URDF limit {} {unit} at t = {:.4} s \
             (extreme {} {unit}){}",
            v.joint,
            v.kind,
            sig(v.value),
            num(v.limit),
            v.t_s,
            sig(v.peak),
            if v.saturated {
                "; the applied torque was saturated at the limit"
            } else {
                ""
            }
        );
    }
    for j in &s.joints {
        if let (Some(r), Some(m)) = (j.rmse_rad, j.max_abs_err_rad) {
            println!(
                "  {}: RMSE {:.4e} rad, max |e| {:.4e} rad, max norm. {:.4} %, SSE {:.4} %",
                j.joint,
                r,
                m,
                j.max_norm_err_pct.unwrap_or(f64::NAN),
                j.sse_pct.unwrap_or(f64::NAN)
            );
        }
    }
    if let Some(t) = &s.tip {
        println!(
            "  tip '{}': max error {:.4} mm, RMSE {:.4} mm",
            t.link,
            t.max_err_m * 1e3,
            t.rmse_m * 1e3
        );
    }
}

/// The backend, integrator and rotor coupling of a run, as the console header shows them.
fn backend_line(sim: &flexarm::scenario::spec::SimulationSpec) -> String {
    match sim.backend {
        flexarm::scenario::Backend::Native => format!(
            "native, {}, {}",
            sim.integrator().name(),
            sim.rotor_coupling.name()
        ),
        flexarm::scenario::Backend::Rapier => format!(
            "rapier backend ({}), rapier's semi-implicit Euler, {}",
            if cfg!(feature = "rapier-f64") {
                "f64"
            } else {
                "f32"
            },
            sim.rotor_coupling.name()
        ),
    }
}
