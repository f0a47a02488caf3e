//! `flexarm piezo …`: piezo-patch vibration suppression studies (see [`crate::piezo`]).

use crate::piezo::delay::stability_map;
use crate::piezo::place::{PlaceOptions, run};
use crate::piezo::sim::Feedback;
use crate::piezo::{FlpFile, Mount, PiezoBeam, Sensor};
use clap::{Args, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `flexarm piezo`.
#[derive(Debug, Args)]
pub struct PiezoArgs {
    /// Which study.
    #[command(subcommand)]
    pub what: PiezoWhat,
}

/// Sensor choice on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SensorArg {
    /// Strain at mid-patch from the element curvature.
    Mid,
    /// Strain averaged over the patch.
    Average,
}

/// The piezo studies.
#[derive(Debug, Subcommand)]
pub enum PiezoWhat {
    /// Patch placement: Gramian λ_min (infinite / finite horizon) and FE-transient norms
    /// against x_p/l_b for the clamped and hub beams; writes placement.csv, optimum.csv and
    /// placement_<mount>.png.
    Place {
        /// FLP configuration (default: the built-in copy of scenarios/flp_beam.toml).
        #[arg(long)]
        file: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/piezo_place")]
        out: PathBuf,
        /// Elastic modes in the Gramian (default: the file's study.modes).
        #[arg(long)]
        modes: Option<usize>,
        /// P gain of the transients, V per unit strain (default: the file's).
        #[arg(long, allow_hyphen_values = true)]
        gain: Option<f64>,
        /// Strain-rate gain of the transients, V·s per unit strain.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        rate_gain: f64,
        /// Loop delay of the transients, s (default: the file's).
        #[arg(long)]
        delay: Option<f64>,
        /// Sensor.
        #[arg(long, value_enum, default_value = "mid")]
        sensor: SensorArg,
        /// Skip the FE transients (Gramian criteria only).
        #[arg(long)]
        no_transient: bool,
    },
    /// Stability map of the delayed P loop: critical gains against the loop delay by crossing
    /// analysis of the modal closed loop (first --modes FE modes, modal damping ζ); writes
    /// delay_map.csv and delay_map.png.
    Delay {
        /// FLP configuration (default: the built-in copy of scenarios/flp_beam.toml).
        #[arg(long)]
        file: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/piezo_delay")]
        out: PathBuf,
        /// Mount: clamped or hub.
        #[arg(long, default_value = "clamped")]
        mount: String,
        /// Patch position x_p / l_b (snapped to the node grid).
        #[arg(long, default_value_t = 0.0)]
        x_frac: f64,
        /// Modal damping ratio (default: the file's study.zeta).
        #[arg(long)]
        zeta: Option<f64>,
        /// Elastic modes in the loop model.
        #[arg(long, default_value_t = 6)]
        modes: usize,
        /// Largest delay, s.
        #[arg(long, default_value_t = 5e-3)]
        tau_max: f64,
        /// Number of delays (from tau_max/points to tau_max).
        #[arg(long, default_value_t = 50)]
        points: usize,
    },
}

/// Executes `flexarm piezo …`.
pub fn execute(a: PiezoArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    match a.what {
        PiezoWhat::Place {
            file,
            out,
            modes,
            gain,
            rate_gain,
            delay,
            sensor,
            no_transient,
        } => {
            let f = match &file {
                Some(p) => FlpFile::load(p)?,
                None => FlpFile::builtin(),
            };
            let modes = modes.unwrap_or(f.study.modes);
            if modes == 0 {
                return Err("--modes must be ≥ 1".into());
            }
            let delay = delay.unwrap_or(f.study.delay_s);
            if !(delay.is_finite() && delay >= 0.0) {
                return Err(format!("--delay {delay} must be finite and ≥ 0").into());
            }
            let opt = PlaceOptions {
                modes,
                feedback: (!no_transient).then_some(Feedback {
                    gain_p: gain.unwrap_or(f.study.gain_v_per_strain),
                    gain_rate: rate_gain,
                    delay_s: delay,
                    v_max: f.study.v_max,
                }),
                sensor: match sensor {
                    SensorArg::Mid => Sensor::MidPatch,
                    SensorArg::Average => Sensor::PatchAverage,
                },
            };
            let table = run(&f, &opt, &out)?;
            print!("{table}");
            println!(
                "wrote {}/placement.csv, optimum.csv, placement_*.png",
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        PiezoWhat::Delay {
            file,
            out,
            mount,
            x_frac,
            zeta,
            modes,
            tau_max,
            points,
        } => {
            let f = match &file {
                Some(p) => FlpFile::load(p)?,
                None => FlpFile::builtin(),
            };
            let mount = match mount.as_str() {
                "clamped" => Mount::Clamped,
                "hub" => f.hub_mount(),
                other => return Err(format!("--mount {other}: expected clamped or hub").into()),
            };
            let zeta = zeta.unwrap_or(f.study.zeta);
            if !(zeta.is_finite() && zeta > 0.0) {
                return Err(format!(
                    "--zeta {zeta} must be > 0 (the undamped loop is unstable for any delay)"
                )
                .into());
            }
            if !(tau_max.is_finite() && tau_max > 0.0) || points == 0 {
                return Err("--tau-max must be > 0 and --points ≥ 1".into());
            }
            if !(0.0..1.0).contains(&x_frac) {
                return Err(format!("--x-frac {x_frac} must be in [0, 1)").into());
            }
            let n = f.study.elements;
            let h = f.beam.length_m / n as f64;
            let mut patch = f.patch;
            let np = ((patch.length_m / h).round() as usize).clamp(1, n);
            patch.length_m = np as f64 * h;
            let e0 = ((x_frac * n as f64).round() as usize).min(n - np);
            let pb = PiezoBeam::new(f.beam, patch, mount, n, e0 as f64 * h, Sensor::MidPatch)?;
            let delays: Vec<f64> = (1..=points)
                .map(|k| tau_max * k as f64 / points as f64)
                .collect();
            let rows = stability_map(&pb, modes.max(1), zeta, &delays, &out)?;
            println!("delay_s,k_crit_neg,omega_neg,k_crit_pos,omega_pos");
            for r in rows.iter().step_by((points / 10).max(1)) {
                println!(
                    "{:.3e},{:.4e},{:.1},{:.4e},{:.1}",
                    r.delay_s, r.k_neg, r.w_neg, r.k_pos, r.w_pos
                );
            }
            println!("wrote {}/delay_map.csv, delay_map.png", out.display());
            Ok(ExitCode::SUCCESS)
        }
    }
}
