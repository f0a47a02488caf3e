//! `flexarm piezo …`: piezo-patch vibration suppression studies (see [`crate::piezo`]).

use crate::piezo::place::{PlaceOptions, run};
use crate::piezo::sim::Feedback;
use crate::piezo::{FlpFile, Sensor};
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
    }
}
