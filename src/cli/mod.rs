//! The `flexarm` command line.
//!
//! * `flexarm run [SCENARIO.toml] [--out DIR]` — runs a scenario (default: the built-in
//!   app.II open-loop TRLFJ) and writes `timeseries.csv`, `summary.json` and PNG plots.
//! * `flexarm sweep FILE` — grid / Monte Carlo sweep (see [`sweep`]).
//! * `flexarm check FILE` — validates a URDF or a scenario and prints the model facts.
//! * `flexarm tune FILE.toml [--out DIR] [--threads N]` — robust tuning by CMA-ES over
//!   Monte-Carlo plants (see [`tune`]).

pub mod bench;
pub mod piezo;
pub mod sweep;
pub mod tune;

use crate::model::{Model, urdf};
use crate::scenario::{Scenario, report, runner};
use clap::{Parser, Subcommand};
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
    Run {
        /// Scenario TOML file; omitted: the built-in default scenario.
        scenario: Option<PathBuf>,
        /// Output directory (default: `out/<scenario name>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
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
        /// Threads of the all-threads batch rows (default: all CPUs).
        #[arg(long)]
        threads: Option<usize>,
        /// Also write the rows as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Grid / Monte Carlo parameter sweep of a base scenario (results.csv, summary.json,
    /// plots); `flexarm sweep merge DIR…` joins `--shard` outputs.
    Sweep(sweep::SweepArgs),
    /// Robust tuning of design variables by CMA-ES over Monte-Carlo plant variations; writes
    /// generations.csv, convergence.png, summary.json and best.toml.
    Tune {
        /// Tune file (TOML, see `flexarm::cli::tune`).
        file: PathBuf,
        /// Output directory (default: `out/<file stem>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Rollout threads (default: all logical CPUs).
        #[arg(long)]
        threads: Option<usize>,
        /// Write into an existing output directory.
        #[arg(long)]
        force: bool,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
    /// Piezo-patch vibration suppression studies (placement).
    Piezo(piezo::PiezoArgs),
    /// Validate a URDF (.urdf) or scenario (.toml) file and print the model.
    Check {
        /// The file.
        file: PathBuf,
    },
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
    },
    /// Work–Energy compensation: breakaway a, calibration works, slope b (SPEC §3.5).
    WorkEnergy {
        /// Scenario with a model-based controller and a desired rest-to-rest motion.
        scenario: PathBuf,
        /// Then repeat the calibration with the compensator in place until the energy
        /// balance closes on the compensated run (at most this many runs; see
        /// `identify::work_energy::refine`).
        #[arg(long, value_name = "MAX_RUNS", num_args = 0..=1, default_missing_value = "20")]
        refine: Option<usize>,
        /// Output directory (default: `out/<scenario name>/identify_work_energy`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Identification experiments run on flexarm's native dynamics; say so when the scenario asks
/// for another backend.
fn note_identification_backend(sc: &Scenario) {
    if sc.spec.simulation.backend != crate::scenario::Backend::Native {
        eprintln!(
            "note: {}: identification experiments run on the native backend (the scenario's \
             simulation.backend is used by `flexarm run`)",
            sc.source
        );
    }
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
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
            quiet,
        } => {
            let sc = match &scenario {
                Some(p) => Scenario::load(p)?,
                None => Scenario::builtin(),
            };
            let dir = out.unwrap_or_else(|| Path::new("out").join(&sc.spec.name));
            eprintln!(
                "running '{}' ({}; {} s at Δt = {:e} s, {}, {})",
                sc.spec.name,
                sc.source,
                sc.spec.simulation.duration,
                sc.spec.simulation.dt,
                sc.spec.simulation.integrator.name(),
                sc.spec.simulation.rotor_coupling.name()
            );
            let res = runner::run(
                &sc,
                runner::RunOptions {
                    progress: !quiet,
                    ..Default::default()
                },
            )?;
            let files = report::write_all(&dir, &res)?;
            print_summary(&res.summary);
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
            what: IdentifyWhat::Friction { scenario, out },
        } => {
            let sc = Scenario::load(&scenario)?;
            note_identification_backend(&sc);
            let spec = sc.spec.identification.clone().unwrap_or_default();
            let dir = out.unwrap_or_else(|| {
                Path::new("out")
                    .join(&sc.spec.name)
                    .join("identify_friction")
            });
            eprintln!(
                "identifying friction on '{}' ({} speeds per joint, control at {} Hz)",
                sc.spec.name,
                spec.speed_list().len(),
                1.0 / runner::control_period(&sc)
            );
            let ids = crate::identify::identify_friction(&sc, &spec)?;
            let reps = crate::identify::report::reports(&ids);
            print!("{}", crate::identify::report::table(&reps));
            for f in crate::identify::report::write(&dir, &ids)? {
                println!("wrote {}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Identify {
            what:
                IdentifyWhat::WorkEnergy {
                    scenario,
                    refine,
                    out,
                },
        } => {
            let sc = Scenario::load(&scenario)?;
            note_identification_backend(&sc);
            let spec = sc.spec.identification.clone().unwrap_or_default();
            let res = crate::identify::work_energy::work_energy(&sc, &spec)?;
            if sc.model.n_links() > 1 {
                println!(
                    "note: {} joints — each joint's balance leaves out the work the joints do on \
                     each other, so the procedure is exact only for a single joint (the thesis \
                     uses it on the SRLFJ)",
                    sc.model.n_links()
                );
            }
            for r in &res {
                println!("joint {}:", r.joint);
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
                let rf = crate::identify::work_energy::refine(&sc, &a, &b0, max_runs, 1e-4)?;
                println!("refinement (energy balance on the compensated run):");
                for (k, it) in rf.iterates.iter().enumerate() {
                    for (name, w) in &it.works {
                        println!(
                            "  run {k} joint {name}: b = {:+.5} N·m/s, missing energy {:+.3e} J, \
                             final error link {:+.3e} / motor {:+.3e} rad",
                            it.b[name], w.missing, w.final_err_rad, w.final_motor_err_rad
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
            let dir = out.unwrap_or_else(|| {
                Path::new("out")
                    .join(&sc.spec.name)
                    .join("identify_work_energy")
            });
            for f in crate::identify::work_energy::write(&dir, &sc, &res, refinement.as_ref())? {
                println!("wrote {}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Reproduce { out, quick } => {
            let dir = out.unwrap_or_else(|| Path::new("out").join("reproduce"));
            eprintln!("reproducing the thesis experiments into {}", dir.display());
            let rep = crate::reproduce::reproduce(&dir, quick, true)?;
            let held = rep.verdicts.iter().filter(|v| v.holds).count();
            for v in &rep.verdicts {
                println!(
                    "[{}] {} — {} ({})",
                    if v.holds { "holds" } else { "FAILS" },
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
        Command::Bench {
            steps,
            reps,
            max_batch,
            threads,
            json,
        } => {
            if let Some(p) = &json {
                // Fail now, not after minutes of measuring.
                std::fs::write(p, "").map_err(|e| format!("{}: {e}", p.display()))?;
            }
            eprintln!("measuring (all rows in one process, side by side)…");
            let rows = bench::run(bench::BenchOptions {
                steps,
                reps,
                max_batch,
                threads,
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
                    _ => String::new(),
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
                report::write_json(p, &rows)?;
                println!("wrote {}", p.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep(args) => sweep::execute(args),
        Command::Piezo(args) => piezo::execute(args),
        Command::Tune {
            file,
            out,
            threads,
            force,
            quiet,
        } => tune::run(&file, out, threads, force, quiet),
        Command::Check { file } => {
            let is_toml = file.extension().is_some_and(|e| e == "toml");
            let model = if is_toml {
                let sc = Scenario::load(&file)?;
                println!(
                    "scenario '{}': {} s at Δt = {:e} s, integrator {}, rotor coupling {}, tip link '{}'",
                    sc.spec.name,
                    sc.spec.simulation.duration,
                    sc.spec.simulation.dt,
                    sc.spec.simulation.integrator.name(),
                    sc.spec.simulation.rotor_coupling.name(),
                    sc.model.frames[sc.tip_frame].name
                );
                sc.model
            } else {
                urdf::load_file(&file)?
            };
            print_model(&model);
            println!("ok");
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
    println!("moving mass {:.4} kg", m.moving_mass());
    for (i, j) in m.joints.iter().enumerate() {
        let b = &m.bodies[i];
        println!(
            "  joint '{}' ({:?}{}) moves '{}' : {:.4} kg, centre of mass [{:.4}, {:.4}, {:.4}] m",
            j.name,
            j.kind,
            if j.continuous { ", continuous" } else { "" },
            b.link,
            b.inertia.mass,
            b.inertia.com.x,
            b.inertia.com.y,
            b.inertia.com.z
        );
        if let Some(r) = j.rotor {
            println!(
                "      rotor: J = {:.5} kg·m² (link side), N = {}",
                r.inertia, r.gear_ratio
            );
        }
        if let Some(c) = j.compliance {
            let d = m.outboard_inertia_about_axis(i, &vec![0.0; m.n_links()]);
            println!(
                "      compliant: k = {} N·m/rad, d = {} N·m·s/rad; outboard inertia {:.5} kg·m² at q = 0; \
                 locked-rotor natural frequency √(k(1/J + 1/D))/2π = {:.4} Hz",
                c.stiffness,
                c.damping,
                d,
                m.natural_frequency_hz(i).unwrap_or(f64::NAN)
            );
        }
        if let Some(f) = &j.friction {
            println!(
                "      friction: {:?}, breakaway +{:.4}/−{:.4} N·m",
                f.kind,
                f.breakaway_level(1.0),
                f.breakaway_level(-1.0)
            );
        }
    }
}

fn print_summary(s: &runner::Summary) {
    if s.stable {
        println!(
            "'{}' finished: {} steps, {:.3} s simulated in {:.3} s wall",
            s.scenario, s.steps, s.simulated_s, s.wall_time_s
        );
    } else if let Some(u) = &s.unstable {
        println!(
            "'{}' UNSTABLE at t = {:.4} s (joint '{}'): {}",
            s.scenario, u.t, u.joint, u.what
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
