//! Gain study of the hub manoeuvre (`flexarm piezo gains`; thesis ch.5 §5).
//!
//! The single flexible link on the hub with its tip mass ([`Mount::Hub`]) turns by θ_f
//! (0.8 rad) in T_m (1 s) under the bang-bang hub torque of [`Manoeuvre::bang_bang`]; then the
//! hub is locked and the beam rings as a cantilever until T. For every controller and gain
//! (P: K_c; PPF: g; strain rate: K_r; and no control) the FE transient of [`simulate`] gives
//! the elastic tip deflection w(l_b, t), and:
//!
//! * three RMS norms, during [0, T_m], after [T_m, T] and over [0, T], each normalized by the
//!   uncontrolled run's RMS over the same window (1 = no improvement);
//! * the one-sided PSD of w over [0, T] ([`psd`]: Hann window, rustfft, m²/Hz) and its peaks in
//!   three bands: the manoeuvre band [0.5, 1.5]/T_m, and ±20 % around the first elastic mode of
//!   the locked (clamped, with tip mass) beam and the first elastic mode of the free hub, both
//!   from the FE model.
//!
//! Default gains come from the stability analysis of the undelayed loop (the study's default
//! τ_d = 0), in units of the static loop gain 1/G(0), G(0) = Σ_i b_i c_i/ω_i² (strain per
//! volt at DC): P control, K_c > 0, only stiffens (by K_c G(0) of the patch-collocated static
//! stiffness) and is stable at any gain (K_c > −1/G(0)), its defaults are 0.05 … 1 × 1/G(0);
//! PPF is stable below the static limit g_crit = 1/G(0)
//! ([`super::control::ppf_static_limit`], the smaller of the free-hub and locked values), so its
//! defaults are 0.1 … 0.9 g_crit; collocated undelayed strain-rate feedback is dissipative at any
//! K_r > 0, its defaults give the locked first mode (unsaturated) damping ratios
//! ζ₁ = K_r b₁ c₁/(2ω₁) of 0.01 … 0.2. With τ_d > 0 the critical gains of
//! [`super::delay::critical_gains`] apply; runs that diverge are reported as unstable (time),
//! never as numbers.

use super::control::{
    ControlLaw, Initial, Manoeuvre, PPF_ZETA_DEFAULT, PiezoControl, Record, RunSpec,
    ppf_static_limit, simulate,
};
use super::{FlpFile, ModalModel, Mount, PiezoBeam, PiezoError, Sensor};
use crate::dynamics::beam::fe::generalized_symmetric_eigen;
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use rayon::prelude::*;
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Options of the gain study.
#[derive(Debug, Clone, PartialEq)]
pub struct GainsOptions {
    /// Patch position x_p/l_b (snapped to the node grid).
    pub x_frac: f64,
    /// Sensor.
    pub sensor: Sensor,
    /// Manoeuvre angle θ_f, rad.
    pub angle_rad: f64,
    /// Manoeuvre duration T_m, s (the hub is locked then).
    pub manoeuvre_s: f64,
    /// Record length T, s.
    pub duration_s: f64,
    /// Loop delay, s.
    pub delay_s: f64,
    /// P gains K_c, V per unit strain (None: defaults, module docs).
    pub p_gains: Option<Vec<f64>>,
    /// PPF gains g, V per unit strain (None: defaults).
    pub ppf_gains: Option<Vec<f64>>,
    /// Strain-rate gains K_r, V·s per unit strain (None: defaults).
    pub rate_gains: Option<Vec<f64>>,
    /// PPF filter frequency, rad/s (None: the locked beam's first mode).
    pub ppf_omega: Option<f64>,
    /// PPF filter damping ratio.
    pub ppf_zeta: f64,
    /// Show a progress bar.
    pub progress: bool,
}

impl Default for GainsOptions {
    fn default() -> Self {
        GainsOptions {
            x_frac: 0.0,
            sensor: Sensor::PatchAverage,
            angle_rad: 0.8,
            manoeuvre_s: 1.0,
            duration_s: 3.0,
            delay_s: 0.0,
            p_gains: None,
            ppf_gains: None,
            rate_gains: None,
            ppf_omega: None,
            ppf_zeta: PPF_ZETA_DEFAULT,
            progress: false,
        }
    }
}

/// The dominant frequencies of the manoeuvre, Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Frequencies {
    /// 1/T_m.
    pub manoeuvre_hz: f64,
    /// First elastic mode of the locked beam (clamped, patch and tip mass), FE.
    pub clamped_hz: f64,
    /// First elastic mode on the free hub, FE.
    pub free_hub_hz: f64,
}

/// One run of the study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GainRow {
    /// `off`, `p`, `ppf`, `rate`.
    pub law: String,
    /// K_c, g (V/strain) or K_r (V·s/strain).
    pub gain: f64,
    /// Normalized RMS during, after, whole (1 = uncontrolled).
    pub during: f64,
    /// After the manoeuvre.
    pub after: f64,
    /// Whole run.
    pub whole: f64,
    /// RMS of w_tip during, after, whole, m.
    pub rms_m: [f64; 3],
    /// PSD peaks in the manoeuvre, clamped-mode and free-hub-mode bands, m²/Hz.
    pub psd_peak: [f64; 3],
    /// Frequencies of those peaks, Hz.
    pub psd_peak_hz: [f64; 3],
    /// Largest |V|, V.
    pub v_peak: f64,
    /// Fraction of samples at the voltage limit.
    pub saturated: f64,
    /// Divergence time, s (None: stable over the run).
    pub diverged_at_s: Option<f64>,
}

/// Result of the study.
#[derive(Debug, Clone, Serialize)]
pub struct GainsResult {
    /// Frequencies of the bands.
    pub frequencies: Frequencies,
    /// Hub torque τ₀, N·m, and the rigid-body inertia J_tot, kg·m².
    pub torque_n_m: f64,
    /// J_tot = M_θθ.
    pub inertia_kg_m2: f64,
    /// Rigid-body angle one step before the lock, rad (θ_f − ½ α Δt² for the designed
    /// torque, α = τ₀/J_tot).
    pub rigid_angle_before_lock_rad: f64,
    /// PPF static limits g_crit on the free hub and locked, V/strain.
    pub ppf_g_crit: [f64; 2],
    /// PPF filter frequency used, rad/s, and damping ratio.
    pub ppf_omega_rad_s: f64,
    /// ζ_f.
    pub ppf_zeta: f64,
    /// Every run (the first is `off`).
    pub rows: Vec<GainRow>,
    /// Index into `rows` of each controller's best gain by the whole-run norm
    /// (`p`, `ppf`, `rate`; None when all its runs diverged).
    pub best: Vec<(String, Option<usize>)>,
    /// Free-release comparison (clamped beam, 1 cm, [`release_comparison`]).
    pub release: Vec<ReleaseRow>,
}

/// The beam of the study: hub mount, patch of the file's length (snapped to the grid) at
/// x_frac.
pub fn study_beam(
    file: &FlpFile,
    mount: Mount,
    x_frac: f64,
    sensor: Sensor,
) -> Result<PiezoBeam, PiezoError> {
    if !(0.0..1.0).contains(&x_frac) {
        return Err(PiezoError::Invalid {
            what: "x_frac".into(),
            value: x_frac,
            why: "must be in [0, 1)".into(),
        });
    }
    let n = file.study.elements;
    let h = file.beam.length_m / n as f64;
    let mut patch = file.patch;
    let np = ((patch.length_m / h).round() as usize).clamp(1, n);
    patch.length_m = np as f64 * h;
    let e0 = ((x_frac * n as f64).round() as usize).min(n - np);
    PiezoBeam::new(file.beam, patch, mount, n, e0 as f64 * h, sensor)
}

/// Modal model (all modes) of the locked beam: the hub model with the hub dof removed.
pub fn locked_modal(pb: &PiezoBeam) -> Result<ModalModel, PiezoError> {
    let n = pb.fe.dofs();
    let (m, k) = (pb.fe.mass_matrix(), pb.fe.stiffness_matrix());
    let (o, len) = if matches!(pb.mount, Mount::Hub { .. }) {
        (1, n - 1)
    } else {
        (0, n)
    };
    let mw = m.view((o, o), (len, len)).into_owned();
    let kw = k.view((o, o), (len, len)).into_owned();
    let (lam, phi) = generalized_symmetric_eigen(&mw, &kw)?;
    let mut idx: Vec<usize> = (0..len).collect();
    idx.sort_by(|&a, &b| lam[a].total_cmp(&lam[b]));
    let (f, s, t) = (pb.f.rows(o, len), pb.s.rows(o, len), pb.tip.rows(o, len));
    let mut mm = ModalModel {
        omega: vec![],
        zeta: 0.0,
        b: vec![],
        c: vec![],
        t: vec![],
    };
    for j in idx {
        let col = phi.column(j);
        mm.omega.push(lam[j].max(0.0).sqrt());
        mm.b.push(pb.ka * f.dot(&col));
        mm.c.push(s.dot(&col));
        mm.t.push(t.dot(&col));
    }
    Ok(mm)
}

/// One-sided power spectral density of `y` sampled at `fs_hz`, Hann window
/// w_n = sin²(π n/(N − 1)), zero-padded to the next power of two N_f:
/// P_k = c_k |Σ w_n y_n e^{−2πi kn/N_f}|² / (f_s Σ w_n²), c_k = 2 except 1 at k = 0 and at
/// N_f/2; units \[y\]²/Hz, so Σ_k P_k Δf (Δf = f_s/N_f) = Σ (w y)² / Σ w² (Parseval: the
/// window-weighted mean square). Returns (f_k, P_k) for k = 0 … N_f/2.
pub fn psd(y: &[f64], fs_hz: f64) -> (Vec<f64>, Vec<f64>) {
    let n = y.len();
    if n < 2 {
        return (vec![0.0], vec![0.0]);
    }
    let nf = n.next_power_of_two();
    let w: Vec<f64> = (0..n)
        .map(|i| {
            (std::f64::consts::PI * i as f64 / (n - 1) as f64)
                .sin()
                .powi(2)
        })
        .collect();
    let sw2: f64 = w.iter().map(|x| x * x).sum();
    let mut buf: Vec<Complex<f64>> = (0..nf)
        .map(|i| Complex::new(if i < n { w[i] * y[i] } else { 0.0 }, 0.0))
        .collect();
    FftPlanner::new().plan_fft_forward(nf).process(&mut buf);
    let half = nf / 2;
    let f = (0..=half).map(|k| k as f64 * fs_hz / nf as f64).collect();
    let p = (0..=half)
        .map(|k| {
            let c = if k == 0 || k == half { 1.0 } else { 2.0 };
            c * buf[k].norm_sqr() / (fs_hz * sw2)
        })
        .collect();
    (f, p)
}

/// Largest PSD value with f in [f0, f1] and its frequency (0, NaN when the band is empty).
pub fn band_peak(f: &[f64], p: &[f64], f0: f64, f1: f64) -> (f64, f64) {
    let mut best = (0.0, f64::NAN);
    for (fi, pi) in f.iter().zip(p) {
        if *fi >= f0 && *fi <= f1 && *pi > best.0 {
            best = (*pi, *fi);
        }
    }
    best
}

/// The three analysis bands (Hz) of the module docs.
pub fn bands(fr: &Frequencies) -> [(f64, f64); 3] {
    [
        (0.5 * fr.manoeuvre_hz, 1.5 * fr.manoeuvre_hz),
        (0.8 * fr.clamped_hz, 1.2 * fr.clamped_hz),
        (0.8 * fr.free_hub_hz, 1.2 * fr.free_hub_hz),
    ]
}

/// The controllers and gains of a study (defaults: module docs), after `off`.
pub fn controllers(
    file: &FlpFile,
    pb: &PiezoBeam,
    opt: &GainsOptions,
) -> Result<(Vec<PiezoControl>, [f64; 2], f64), PiezoError> {
    let free = pb.modal(pb.fe.dofs() - 1, 0.0)?;
    let locked = locked_modal(pb)?;
    let gcrit = [ppf_static_limit(&free), ppf_static_limit(&locked)];
    let omega_f = opt.ppf_omega.unwrap_or(locked.omega[0]);
    let ctl = |law| PiezoControl {
        law,
        delay_s: opt.delay_s,
        v_max: file.study.v_max,
    };
    let gmin = gcrit[0].min(gcrit[1]);
    let p = opt.p_gains.clone().unwrap_or_else(|| {
        [0.05, 0.1, 0.25, 0.5, 1.0]
            .iter()
            .map(|x| x * gmin)
            .collect()
    });
    let ppf = opt.ppf_gains.clone().unwrap_or_else(|| {
        [0.1, 0.25, 0.5, 0.75, 0.9]
            .iter()
            .map(|x| x * gmin)
            .collect()
    });
    let bc = locked.b[0] * locked.c[0];
    let rate = opt.rate_gains.clone().unwrap_or_else(|| {
        [0.01, 0.02, 0.05, 0.1, 0.2]
            .iter()
            .map(|z| 2.0 * z * locked.omega[0] / bc)
            .collect()
    });
    let mut v = vec![ctl(ControlLaw::Off)];
    v.extend(p.iter().map(|&k_c| ctl(ControlLaw::Proportional { k_c })));
    v.extend(ppf.iter().map(|&g| {
        ctl(ControlLaw::Ppf {
            g,
            omega_f,
            zeta_f: opt.ppf_zeta,
        })
    }));
    v.extend(rate.iter().map(|&k_r| ctl(ControlLaw::StrainRate { k_r })));
    for c in &v {
        c.validate()?;
    }
    Ok((v, gcrit, omega_f))
}

fn row_of(
    ctl: &PiezoControl,
    rec: &Record,
    opt: &GainsOptions,
    fr: &Frequencies,
    fs: f64,
) -> GainRow {
    let tm = opt.manoeuvre_s;
    let tt = opt.duration_s;
    let rms_m = [rec.rms(0.0, tm), rec.rms(tm, tt), rec.rms(0.0, tt)];
    let (mut psd_peak, mut psd_peak_hz) = ([f64::NAN; 3], [f64::NAN; 3]);
    if rec.diverged_at_s.is_none() {
        let (f, p) = psd(&rec.tip, fs);
        for (k, (f0, f1)) in bands(fr).into_iter().enumerate() {
            (psd_peak[k], psd_peak_hz[k]) = band_peak(&f, &p, f0, f1);
        }
    }
    let v_peak = rec.volt.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let sat = rec
        .volt
        .iter()
        .filter(|v| v.abs() >= ctl.v_max * (1.0 - 1e-12))
        .count() as f64
        / rec.volt.len() as f64;
    GainRow {
        law: ctl.law.name().into(),
        gain: ctl.law.gain(),
        during: f64::NAN,
        after: f64::NAN,
        whole: f64::NAN,
        rms_m,
        psd_peak,
        psd_peak_hz,
        v_peak,
        saturated: sat,
        diverged_at_s: rec.diverged_at_s,
    }
}

/// Runs the manoeuvre of the study for one controller.
pub fn manoeuvre_run(
    file: &FlpFile,
    pb: &PiezoBeam,
    ctl: &PiezoControl,
    opt: &GainsOptions,
) -> Result<Record, PiezoError> {
    let mv = Manoeuvre::bang_bang(pb, opt.angle_rad, opt.manoeuvre_s)?;
    simulate(
        pb,
        ctl,
        &RunSpec {
            dt_s: file.study.dt_s,
            duration_s: opt.duration_s,
            zeta: 0.0,
            initial: Initial::Rest,
            manoeuvre: Some(mv),
        },
        None,
    )
}

/// One row of the free-release comparison: the clamped beam released from the file's tip
/// deflection (1 cm) over the file's duration (1 s), window 1 = [0, T], window 2 = [T/2, T]
/// (the transient criteria of `flexarm piezo place`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReleaseRow {
    /// Controller name.
    pub law: String,
    /// Its gain.
    pub gain: f64,
    /// RMS of w/w(0) over [0, T].
    pub j1: f64,
    /// RMS of w/w(0) over [T/2, T].
    pub j2: f64,
    /// Largest |w| over the last tenth of the run, m.
    pub final_amplitude_m: f64,
    /// Divergence time, s.
    pub diverged_at_s: Option<f64>,
}

/// The free-release comparison (clamped beam, patch at x_frac, the file's P gain, PPF at
/// ½ g_crit tuned to the first mode, strain rate giving ζ₁ = 0.05, and no control), the file's
/// voltage limit and delay.
pub fn release_comparison(
    file: &FlpFile,
    x_frac: f64,
    sensor: Sensor,
    ppf_zeta: f64,
) -> Result<Vec<ReleaseRow>, PiezoError> {
    let pb = study_beam(file, Mount::Clamped, x_frac, sensor)?;
    let modal = pb.modal(pb.fe.dofs(), 0.0)?;
    let s = &file.study;
    let ctl = |law| PiezoControl {
        law,
        delay_s: s.delay_s,
        v_max: s.v_max,
    };
    let laws = [
        ControlLaw::Off,
        ControlLaw::Proportional {
            k_c: s.gain_v_per_strain,
        },
        ControlLaw::Ppf {
            g: 0.5 * ppf_static_limit(&modal),
            omega_f: modal.omega[0],
            zeta_f: ppf_zeta,
        },
        ControlLaw::StrainRate {
            k_r: 2.0 * 0.05 * modal.omega[0] / (modal.b[0] * modal.c[0]),
        },
    ];
    laws.par_iter()
        .map(|&law| {
            let rec = simulate(
                &pb,
                &ctl(law),
                &RunSpec {
                    dt_s: s.dt_s,
                    duration_s: s.duration_s,
                    zeta: 0.0,
                    initial: Initial::TipDeflection(s.tip_deflection_m),
                    manoeuvre: None,
                },
                None,
            )?;
            let w0 = s.tip_deflection_m;
            let tt = s.duration_s;
            let last = rec
                .t
                .iter()
                .zip(&rec.tip)
                .filter(|(t, _)| **t >= 0.9 * tt)
                .fold(0.0f64, |m, (_, w)| m.max(w.abs()));
            Ok(ReleaseRow {
                law: law.name().into(),
                gain: law.gain(),
                j1: rec.rms(0.0, tt) / w0,
                j2: rec.rms(tt / 2.0, tt) / w0,
                final_amplitude_m: last,
                diverged_at_s: rec.diverged_at_s,
            })
        })
        .collect()
}

/// The frequencies of the study beam (hub mount).
pub fn frequencies(pb: &PiezoBeam, manoeuvre_s: f64) -> Result<Frequencies, PiezoError> {
    let two_pi = 2.0 * std::f64::consts::PI;
    Ok(Frequencies {
        manoeuvre_hz: 1.0 / manoeuvre_s,
        clamped_hz: locked_modal(pb)?.omega[0] / two_pi,
        free_hub_hz: pb.modal(1, 0.0)?.omega[0] / two_pi,
    })
}

/// Runs the study (module docs) and, if `out` is given, writes `gains.csv`, `psd.csv`,
/// `release.csv`, `summary.json`, `deflection.png`, `spectra.png` and `norms.png` there.
pub fn run(
    file: &FlpFile,
    opt: &GainsOptions,
    out: Option<&Path>,
) -> Result<GainsResult, PiezoError> {
    let bad = |w: &str, v: f64, why: &str| PiezoError::Invalid {
        what: w.into(),
        value: v,
        why: why.into(),
    };
    if !(opt.manoeuvre_s.is_finite() && opt.manoeuvre_s > 0.0) {
        return Err(bad(
            "manoeuvre_s",
            opt.manoeuvre_s,
            "must be finite and > 0",
        ));
    }
    if !(opt.duration_s.is_finite() && opt.duration_s > opt.manoeuvre_s) {
        return Err(bad(
            "duration_s",
            opt.duration_s,
            "must be finite and longer than the manoeuvre",
        ));
    }
    let pb = study_beam(file, file.hub_mount(), opt.x_frac, opt.sensor)?;
    let fr = frequencies(&pb, opt.manoeuvre_s)?;
    let (ctls, gcrit, omega_f) = controllers(file, &pb, opt)?;
    let mv = Manoeuvre::bang_bang(&pb, opt.angle_rad, opt.manoeuvre_s)?;
    let fs = 1.0 / file.study.dt_s;
    let bar = crate::progress::task(opt.progress, ctls.len() as u64, "gains");
    let recs: Vec<Record> = ctls
        .par_iter()
        .map(|c| {
            let r = manoeuvre_run(file, &pb, c, opt);
            bar.inc(1);
            r
        })
        .collect::<Result<_, _>>()?;
    bar.finish_and_clear();
    let mut rows: Vec<GainRow> = ctls
        .iter()
        .zip(&recs)
        .map(|(c, r)| row_of(c, r, opt, &fr, fs))
        .collect();
    let off = rows[0].rms_m;
    for r in rows.iter_mut() {
        if r.diverged_at_s.is_none() {
            r.during = r.rms_m[0] / off[0];
            r.after = r.rms_m[1] / off[1];
            r.whole = r.rms_m[2] / off[2];
        }
    }
    let best: Vec<(String, Option<usize>)> = ["p", "ppf", "rate"]
        .iter()
        .map(|&l| {
            let i = (0..rows.len())
                .filter(|&i| rows[i].law == l && rows[i].diverged_at_s.is_none())
                .min_by(|&a, &b| rows[a].whole.total_cmp(&rows[b].whole));
            (l.to_string(), i)
        })
        .collect();
    let lock = recs[0].lock_index.unwrap_or(0);
    let release = release_comparison(file, opt.x_frac, opt.sensor, opt.ppf_zeta)?;
    let res = GainsResult {
        frequencies: fr,
        torque_n_m: mv.torque_n_m,
        inertia_kg_m2: pb.fe.mass_matrix()[(0, 0)],
        rigid_angle_before_lock_rad: recs[0].rigid_angle[lock.saturating_sub(1)],
        ppf_g_crit: gcrit,
        ppf_omega_rad_s: omega_f,
        ppf_zeta: opt.ppf_zeta,
        rows,
        best,
        release,
    };
    if let Some(out) = out {
        write_outputs(&res, &recs, opt, fs, out)?;
    }
    Ok(res)
}

fn write_outputs(
    res: &GainsResult,
    recs: &[Record],
    opt: &GainsOptions,
    fs: f64,
    out: &Path,
) -> Result<(), PiezoError> {
    let err = |p: &Path, e: String| PiezoError::Output(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(out).map_err(|e| err(out, e.to_string()))?;
    let w = |name: &str, text: &str| {
        let p = out.join(name);
        std::fs::write(&p, text).map_err(|e| err(&p, e.to_string()))
    };
    let num = |x: f64| {
        if x.is_finite() {
            format!("{x:.6e}")
        } else {
            String::new()
        }
    };
    let mut csv = String::from(
        "law,gain,during,after,whole,rms_during_m,rms_after_m,rms_whole_m,\
         psd_manoeuvre_m2_hz,f_manoeuvre_hz,psd_clamped_m2_hz,f_clamped_hz,psd_hub_m2_hz,\
         f_hub_hz,v_peak,saturated_fraction,stable,diverged_at_s\n",
    );
    for r in &res.rows {
        let _ = writeln!(
            csv,
            "{},{:.6e},{},{},{},{},{},{},{},{},{},{},{},{},{:.3},{:.4},{},{}",
            r.law,
            r.gain,
            num(r.during),
            num(r.after),
            num(r.whole),
            num(r.rms_m[0]),
            num(r.rms_m[1]),
            num(r.rms_m[2]),
            num(r.psd_peak[0]),
            num(r.psd_peak_hz[0]),
            num(r.psd_peak[1]),
            num(r.psd_peak_hz[1]),
            num(r.psd_peak[2]),
            num(r.psd_peak_hz[2]),
            r.v_peak,
            r.saturated,
            r.diverged_at_s.is_none(),
            r.diverged_at_s
                .map(|t| format!("{t:.4}"))
                .unwrap_or_default()
        );
    }
    w("gains.csv", &csv)?;
    let mut rel = String::from("law,gain,j1,j2,final_amplitude_m,stable\n");
    for r in &res.release {
        let _ = writeln!(
            rel,
            "{},{:.6e},{},{},{},{}",
            r.law,
            r.gain,
            num(r.j1),
            num(r.j2),
            num(r.final_amplitude_m),
            r.diverged_at_s.is_none()
        );
    }
    w("release.csv", &rel)?;
    // PSD of every stable run up to 4 × the free-hub mode.
    let fmax = 4.0 * res.frequencies.free_hub_hz;
    let spectra: Vec<Option<(Vec<f64>, Vec<f64>)>> = recs
        .iter()
        .map(|r| r.diverged_at_s.is_none().then(|| psd(&r.tip, fs)))
        .collect();
    let freq = spectra
        .iter()
        .flatten()
        .next()
        .map(|s| s.0.clone())
        .unwrap_or_default();
    let kmax = freq.iter().take_while(|f| **f <= fmax).count();
    let mut p = String::from("f_hz");
    for r in &res.rows {
        let _ = write!(p, ",{}_{:.4e}", r.law, r.gain);
    }
    p.push('\n');
    for k in 0..kmax {
        let _ = write!(p, "{:.4}", freq[k]);
        for s in &spectra {
            match s {
                Some((_, v)) => {
                    let _ = write!(p, ",{:.6e}", v[k]);
                }
                None => p.push(','),
            }
        }
        p.push('\n');
    }
    w("psd.csv", &p)?;
    let json = serde_json::to_string_pretty(res).map_err(|e| err(out, e.to_string()))?;
    w("summary.json", &(json + "\n"))?;
    plot_outputs(res, recs, &spectra, kmax, opt, out)
}

fn plot_outputs(
    res: &GainsResult,
    recs: &[Record],
    spectra: &[Option<(Vec<f64>, Vec<f64>)>],
    kmax: usize,
    opt: &GainsOptions,
    out: &Path,
) -> Result<(), PiezoError> {
    let perr = |e: crate::output::plot::PlotError| PiezoError::Output(e.to_string());
    let mut shown = vec![(0usize, "no control".to_string())];
    for (l, i) in &res.best {
        if let Some(i) = i {
            shown.push((*i, format!("{l}, gain {:.3e}", res.rows[*i].gain)));
        }
    }
    let tips: Vec<Vec<f64>> = shown
        .iter()
        .map(|(i, _)| recs[*i].tip.iter().map(|w| w * 1e3).collect())
        .collect();
    let idx: Vec<(usize, usize)> = (0..tips.len()).map(|k| (k, shown[k].0)).collect();
    let fig = Figure {
        title: format!(
            "hub manoeuvre {} rad in {} s, locked after: tip deflection (best gain by the whole-run norm)",
            opt.angle_rad, opt.manoeuvre_s
        ),
        panels: vec![Panel {
            title: String::new(),
            x_label: "t [s]".into(),
            y_label: "w(l_b) [mm]".into(),
            series: idx
                .iter()
                .map(|&(k, i)| Series {
                    label: shown[k].1.clone(),
                    x: &recs[i].t[..tips[k].len()],
                    y: &tips[k],
                    style: LineStyle::Solid,
                })
                .collect(),
            equal_aspect: false,
        }],
        columns: 1,
        panel_size: (1000, 500),
    };
    write_png(&out.join("deflection.png"), &fig).map_err(perr)?;
    // Spectra: log10 PSD of the shown runs, with the three frequencies marked.
    let logs: Vec<Option<(Vec<f64>, Vec<f64>)>> = shown
        .iter()
        .map(|(i, _)| {
            spectra[*i].as_ref().map(|(f, p)| {
                (
                    f[..kmax].to_vec(),
                    p[..kmax].iter().map(|v| v.max(1e-300).log10()).collect(),
                )
            })
        })
        .collect();
    let (lo, hi) = logs
        .iter()
        .flatten()
        .flat_map(|(_, y)| y.iter().copied())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let fr = res.frequencies;
    let marks: Vec<(String, [f64; 2], [f64; 2])> = [
        ("manoeuvre", fr.manoeuvre_hz),
        ("1st clamped", fr.clamped_hz),
        ("1st free hub", fr.free_hub_hz),
    ]
    .iter()
    .map(|(n, f)| (format!("{n} {f:.2} Hz"), [*f, *f], [lo.max(hi - 14.0), hi]))
    .collect();
    let mut ser: Vec<Series> = logs
        .iter()
        .enumerate()
        .filter_map(|(k, l)| {
            l.as_ref().map(|(f, y)| Series {
                label: shown[k].1.clone(),
                x: f,
                y,
                style: LineStyle::Solid,
            })
        })
        .collect();
    for (name, x, y) in &marks {
        ser.push(Series {
            label: name.clone(),
            x,
            y,
            style: LineStyle::Dashed,
        });
    }
    let fig = Figure {
        title: "PSD of the tip deflection over the whole run (Hann, one-sided)".into(),
        panels: vec![Panel {
            title: String::new(),
            x_label: "f [Hz]".into(),
            y_label: "log10 PSD [m²/Hz]".into(),
            series: ser,
            equal_aspect: false,
        }],
        columns: 1,
        panel_size: (1000, 500),
    };
    write_png(&out.join("spectra.png"), &fig).map_err(perr)?;
    // Norms against gain, one panel per controller.
    let mut data: Vec<(String, Vec<f64>, [Vec<f64>; 3])> = vec![];
    for (l, unit) in [
        ("p", "K_c [V/strain]"),
        ("ppf", "g [V/strain]"),
        ("rate", "K_r [V·s/strain]"),
    ] {
        let rs: Vec<&GainRow> = res.rows.iter().filter(|r| r.law == l).collect();
        data.push((
            format!("{l}: {unit}"),
            rs.iter().map(|r| r.gain).collect(),
            [
                rs.iter().map(|r| r.during).collect(),
                rs.iter().map(|r| r.after).collect(),
                rs.iter().map(|r| r.whole).collect(),
            ],
        ));
    }
    let panels: Vec<Panel> = data
        .iter()
        .map(|(xl, x, ys)| Panel {
            title: String::new(),
            x_label: xl.clone(),
            y_label: "RMS / RMS uncontrolled".into(),
            series: ["during", "after", "whole"]
                .iter()
                .zip(ys)
                .map(|(n, y)| Series {
                    label: n.to_string(),
                    x,
                    y,
                    style: LineStyle::Markers,
                })
                .collect(),
            equal_aspect: false,
        })
        .collect();
    let fig = Figure {
        title: "normalized tip-deflection norms against gain".into(),
        panels,
        columns: 3,
        panel_size: (450, 400),
    };
    write_png(&out.join("norms.png"), &fig).map_err(perr)
}
