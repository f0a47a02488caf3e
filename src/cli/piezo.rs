//! `flexarm piezo …`: piezo-patch vibration suppression studies (see [`crate::piezo`]).

use crate::piezo::control::{ControlLaw, PiezoControl};
use crate::piezo::delay::stability_map;
use crate::piezo::gains::{GainsOptions, run as run_gains};
use crate::piezo::place::{PlaceOptions, run};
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
    /// `placement_<mount>.png`.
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
    /// Gain study of the hub manoeuvre (bang-bang hub torque, θ_f in T_m, then locked): P,
    /// PPF and strain-rate control at lists of gains; deflection norms during / after / whole,
    /// PSD peaks at the manoeuvre, first clamped and first free-hub frequencies, and the 1 cm
    /// free-release comparison; writes gains.csv, psd.csv, release.csv, summary.json,
    /// deflection.png, spectra.png, norms.png.
    Gains {
        /// FLP configuration (default: the built-in copy of scenarios/flp_beam.toml).
        #[arg(long)]
        file: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/piezo_gains")]
        out: PathBuf,
        /// Patch position x_p / l_b (snapped to the node grid).
        #[arg(long, default_value_t = 0.0)]
        x_frac: f64,
        /// Sensor (average: the patch-averaged strain, collocated with the actuator).
        #[arg(long, value_enum, default_value = "average")]
        sensor: SensorArg,
        /// Manoeuvre angle, rad.
        #[arg(long, default_value_t = 0.8, allow_hyphen_values = true)]
        angle: f64,
        /// Manoeuvre duration (the hub is locked then), s.
        #[arg(long, default_value_t = 1.0)]
        manoeuvre_time: f64,
        /// Record length, s.
        #[arg(long, default_value_t = 3.0)]
        duration: f64,
        /// Loop delay, s.
        #[arg(long, default_value_t = 0.0)]
        delay: f64,
        /// P gains K_c, V per unit strain, comma-separated (default: 0.05 … 1 × the static loop gain 1/G(0)).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        p_gains: Option<Vec<f64>>,
        /// PPF gains g, V per unit strain (default: 0.1 … 0.9 of the static limit).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        ppf_gains: Option<Vec<f64>>,
        /// Strain-rate gains K_r, V·s per unit strain (default: ζ₁ = 0.01 … 0.2).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        rate_gains: Option<Vec<f64>>,
        /// PPF filter frequency, rad/s (default: the locked beam's first mode).
        #[arg(long)]
        ppf_omega: Option<f64>,
        /// PPF filter damping ratio.
        #[arg(long, default_value_t = crate::piezo::control::PPF_ZETA_DEFAULT)]
        ppf_zeta: f64,
        /// No progress bar.
        #[arg(long)]
        no_progress: bool,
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
                feedback: (!no_transient).then_some(PiezoControl {
                    law: ControlLaw::from_gains(
                        gain.unwrap_or(f.study.gain_v_per_strain),
                        rate_gain,
                    ),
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
        PiezoWhat::Gains {
            file,
            out,
            x_frac,
            sensor,
            angle,
            manoeuvre_time,
            duration,
            delay,
            p_gains,
            ppf_gains,
            rate_gains,
            ppf_omega,
            ppf_zeta,
            no_progress,
        } => {
            let f = match &file {
                Some(p) => FlpFile::load(p)?,
                None => FlpFile::builtin(),
            };
            if !(delay.is_finite() && delay >= 0.0) {
                return Err(format!("--delay {delay} must be finite and ≥ 0").into());
            }
            let opt = GainsOptions {
                x_frac,
                sensor: match sensor {
                    SensorArg::Mid => Sensor::MidPatch,
                    SensorArg::Average => Sensor::PatchAverage,
                },
                angle_rad: angle,
                manoeuvre_s: manoeuvre_time,
                duration_s: duration,
                delay_s: delay,
                p_gains,
                ppf_gains,
                rate_gains,
                ppf_omega,
                ppf_zeta,
                progress: !no_progress,
            };
            let r = run_gains(&f, &opt, Some(&out))?;
            let fr = r.frequencies;
            println!(
                "bands: manoeuvre {:.2} Hz, first clamped (locked) mode {:.2} Hz, first free-hub mode {:.2} Hz; τ₀ = {:.4} N·m, rigid angle one step before the lock {:.8} rad",
                fr.manoeuvre_hz,
                fr.clamped_hz,
                fr.free_hub_hz,
                r.torque_n_m,
                r.rigid_angle_before_lock_rad
            );
            println!(
                "PPF: ω_f = {:.2} rad/s, ζ_f = {}, static limit g_crit = {:.4e} (free hub) / {:.4e} (locked) V/strain",
                r.ppf_omega_rad_s, r.ppf_zeta, r.ppf_g_crit[0], r.ppf_g_crit[1]
            );
            println!("law,gain,during,after,whole,psd_man,psd_clamped,psd_hub,v_peak,stable");
            for row in &r.rows {
                println!(
                    "{},{:.4e},{:.4},{:.4},{:.4},{:.3e},{:.3e},{:.3e},{:.1},{}",
                    row.law,
                    row.gain,
                    row.during,
                    row.after,
                    row.whole,
                    row.psd_peak[0],
                    row.psd_peak[1],
                    row.psd_peak[2],
                    row.v_peak,
                    row.diverged_at_s.is_none()
                );
            }
            println!("free release (clamped, 1 cm): law,gain,J1,J2,final amplitude m");
            for row in &r.release {
                println!(
                    "{},{:.4e},{:.4},{:.4},{:.3e}",
                    row.law, row.gain, row.j1, row.j2, row.final_amplitude_m
                );
            }
            println!(
                "wrote {}/gains.csv, psd.csv, release.csv, summary.json, deflection.png, spectra.png, norms.png",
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
