//! Batched modal closed loop of the beam with its patch (thesis
//! ch.5 §4): many rollouts of the 1 cm release transient under delayed strain feedback, on the
//! CPU ([`run_cpu`], rayon over rollouts) or on a wgpu device ([`gpu`], the WGSL twin
//! `shaders/70_piezo.wgsl`), and the placement × gain × delay sweep built on it ([`sweep`]).
//!
//! # Model
//! Per configuration (mount, patch length, mesh, sensor) and per patch position x_p on the node
//! grid, the FE model with the patch there ([`PiezoBeam`]) gives its first `m` elastic modes
//! (mass-normalized): ω_i, b_i = K_a φ_iᵀ f, c_i = sᵀ φ_i (or the strain rate), t_i = φ_i(l_b),
//! and the initial condition q_i(0) = φ_iᵀ M q_static (the static tip-load shape of 1 cm,
//! [`super::control::initial_shape`], projected on the retained modes; q̇(0) = 0). The modal loop
//!
//! ```text
//! q̈_i + 2ζ ω_i q̇_i + ω_i² q_i = b_i V(t),   y = Σ c_i q_i  (P, PPF)  or  Σ c_i q̇_i  (rate)
//! P:    V = sat(−K_c ε(t − τ_d))
//! rate: V = sat(−K_r ε̇(t − τ_d))
//! PPF:  ξ̈ + 2ζ_f ω_f ξ̇ + ω_f² ξ = ω_f² ε(t − τ_d),   V = sat(+g ξ)
//! ```
//!
//! is the modal form of the FE transient of [`super::control::simulate`] (the same sign convention, K_c > 0
//! stiffens).
//!
//! # Integration: exact modal step with a first-order hold
//! The loop is sampled every Δt: the sensor value y_k = y(kΔt) goes into a ring buffer, the
//! delayed value ỹ_k = y_{k−d}, d = round(τ_d/Δt), drives the law at t_k (ỹ_k = 0 for k < d:
//! the loop has no sample yet, as in [`super::control::simulate`]), and the input (V, or the PPF filter's
//! ω_f² ỹ) is taken linear between the samples (first-order hold). Each oscillator (mode, PPF
//! filter) then advances exactly:
//!
//! ```text
//! x_{k+1} = Φ x_k + Γ0 u_k + Γ1 u_{k+1},   x = [q, q̇]
//! ```
//!
//! with Φ = e^{AΔt} and Γ0, Γ1 the integrals of e^{A(Δt−s)} B against the hat functions,
//! computed once per mode in f64 from the exponential of the 4 × 4 augmented matrix
//! [[A, B, 0], [0, 0, 1/Δt], [0, 0, 0]] ([`Oscillator::new`]). Why this scheme: the free
//! dynamics are exact for any ωΔt (no period error, no numerical damping, unlike Newmark for the
//! high modes); the hold is second order, so the sampled loop represents the continuous
//! delayed loop to O(Δt²) — a zero-order hold would add an effective Δt/2 delay, which turns
//! part of an undelayed P loop's stiffness into damping or anti-damping that is not physics;
//! and the same few multiply-adds per mode and step run in f32 on the device with the same
//! matrices. With d = 0 the input at t_{k+1} depends on x_{k+1}; the loop equation is scalar
//! and linear in V_{k+1} (saturation: the clamp of its solution, unique while the loop's
//! instantaneous gain 1 + K g > 0), solved exactly ([`implicit_voltage`]).
//!
//! # Metrics per rollout ([`Metrics`])
//! J1, J2: RMS of w_tip(t)/w_tip(0) over the samples in [0, T] and [T/2, T] (place.rs' transient
//! criteria); the final modal energy ratio E(T)/E(0), E = ½ Σ (q̇_i² + ω_i² q_i²) (mechanical,
//! without the loop's stiffness term); peak |V|; the fraction of samples at which the law
//! saturated; divergence (|w_tip| > 1e4 |w_tip(0)| or non-finite: stopped there, the time
//! recorded, J1 = J2 = +∞); and the growth ratio of the mean modal energy over [3T/4, T] to
//! that over [T/2, 3T/4] — the rollout is `stable` when it did not diverge and that ratio is
//! ≤ 1 (a slowly growing mode that has not diverged within T counts as unstable).

#[cfg(feature = "gpu")]
pub mod gpu;
/// The piezo device kernel when flexarm is built without the `gpu` feature.
#[cfg(not(feature = "gpu"))]
#[path = "gpu_off.rs"]
pub mod gpu;
pub mod sweep;

use super::{FlpFile, Mount, PiezoBeam, PiezoError, Sensor};
use crate::dynamics::beam::fe::generalized_symmetric_eigen;
use nalgebra::{DVector, Matrix4};
use rayon::prelude::*;

/// Largest loop delay in samples (the ring buffer's fixed capacity on the CPU and the bound of
/// a device batch's ring): 4096 samples, e.g. 0.82 s at Δt = 0.2 ms.
pub const MAX_DELAY_SAMPLES: usize = 4096;

/// Largest number of retained modes (the kernels' fixed-size arrays).
pub const MAX_MODES: usize = 32;

/// Divergence threshold: |w_tip| above this multiple of |w_tip(0)| (as [`super::control::simulate`] for a
/// 1 cm release).
pub const DIVERGED_FACTOR: f64 = 1e4;

/// Energy growth rate (1/s) above which a bounded rollout counts as unstable: the rate
/// σ of the energy ∝ e^{2σt} between the windows [T/2, 3T/4] and
/// [3T/4, T], whose centres are T/4 apart (σ = 2 ln(growth)/T). 0.02/s: above the window-mean
/// fluctuation of a conservative loop's modal energy (measured < 2e-3/s for T = 2 s), below any
/// growth that matters within a few seconds.
pub const GROWTH_RATE_TOL: f64 = 0.02;

/// The control law of a rollout.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    Default,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// V = sat(−K ε(t − τ_d)), K in V per unit strain.
    #[default]
    P,
    /// V = sat(−K ε̇(t − τ_d)), K in V·s per unit strain.
    Rate,
    /// Positive position feedback V = sat(+K ξ), ξ the filter output (V per unit strain).
    Ppf,
}

impl Law {
    /// Code in the kernels (0 P, 1 rate, 2 PPF).
    pub fn code(self) -> u32 {
        match self {
            Law::P => 0,
            Law::Rate => 1,
            Law::Ppf => 2,
        }
    }
    /// Name in files.
    pub fn name(self) -> &'static str {
        match self {
            Law::P => "p",
            Law::Rate => "rate",
            Law::Ppf => "ppf",
        }
    }
}

/// Exact sampled step of a damped oscillator ẍ + 2ζω ẋ + ω² x = g u(t) under a first-order
/// hold of u: x_{k+1} = Φ x_k + Γ0 u_k + Γ1 u_{k+1} (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oscillator {
    /// Φ = e^{AΔt}, row-major [Φ00, Φ01, Φ10, Φ11].
    pub phi: [f64; 4],
    /// Γ0 (on u_k), [q, q̇].
    pub g0: [f64; 2],
    /// Γ1 (on u_{k+1}), [q, q̇].
    pub g1: [f64; 2],
}

impl Oscillator {
    /// The step of ω (rad/s), ζ, input gain g, over Δt (s): exponential of the augmented
    /// matrix [[0, 1, 0, 0], [−ω², −2ζω, g, 0], [0, 0, 0, 1/Δt], [0, 0, 0, 0]] Δt acting on
    /// [q, q̇, u_k, (u_{k+1} − u_k)]: Φ its top-left block, Γ0 = E_u − E_s, Γ1 = E_s.
    pub fn new(omega: f64, zeta: f64, gain: f64, dt: f64) -> Oscillator {
        let a = Matrix4::new(
            0.0,
            1.0,
            0.0,
            0.0,
            -omega * omega,
            -2.0 * zeta * omega,
            gain,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
        );
        // The last state is s = (u_{k+1} − u_k) with u(t) = u_k + s t/Δt: scaling the (2,3)
        // entry by 1/Δt inside the exponent keeps the matrix well scaled.
        let mut a = a * dt;
        a[(2, 3)] = 1.0;
        let e = a.exp();
        Oscillator {
            phi: [e[(0, 0)], e[(0, 1)], e[(1, 0)], e[(1, 1)]],
            g0: [e[(0, 2)] - e[(0, 3)], e[(1, 2)] - e[(1, 3)]],
            g1: [e[(0, 3)], e[(1, 3)]],
        }
    }
}

/// The modal data of one patch position (one entry of a [`ConfigTable`]).
#[derive(Debug, Clone, PartialEq)]
pub struct NodeModes {
    /// x_p / l_b.
    pub x_frac: f64,
    /// ω_i, rad/s.
    pub omega: Vec<f64>,
    /// b_i, modal input per volt.
    pub b: Vec<f64>,
    /// c_i, strain per unit modal coordinate.
    pub c: Vec<f64>,
    /// t_i, tip deflection per unit modal coordinate, m.
    pub t: Vec<f64>,
    /// q_i(0), the static 1 cm shape projected on the modes.
    pub q0: Vec<f64>,
    /// Each mode's sampled step with input gain b_i.
    pub step: Vec<Oscillator>,
}

impl NodeModes {
    /// w_tip(0) = Σ t_i q_i(0), m.
    pub fn tip0(&self) -> f64 {
        self.t.iter().zip(&self.q0).map(|(t, q)| t * q).sum()
    }

    /// The [`super::ModalModel`] of these modes (for the quasi-polynomial of
    /// [`super::delay`]), damping ratio ζ.
    pub fn modal_model(&self, zeta: f64) -> super::ModalModel {
        super::ModalModel {
            omega: self.omega.clone(),
            zeta,
            b: self.b.clone(),
            c: self.c.clone(),
            t: self.t.clone(),
        }
    }
}

/// What a configuration is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigSpec {
    /// The FLP file (beam, patch material, hub).
    pub file: FlpFile,
    /// Mount.
    pub mount: Mount,
    /// Elements of the uniform mesh (the position grid is its node grid).
    pub elements: usize,
    /// Patch length in elements.
    pub patch_elements: usize,
    /// Sensor.
    pub sensor: Sensor,
    /// Retained elastic modes m.
    pub modes: usize,
    /// Modal damping ratio (0: none).
    pub zeta: f64,
    /// Sample period Δt, s.
    pub dt_s: f64,
    /// Initial static tip deflection, m.
    pub tip_deflection_m: f64,
}

/// The per-position modal tables of one configuration, computed once ([`ConfigTable::build`])
/// and indexed by the rollouts' `node`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigTable {
    /// What it was built from.
    pub spec: ConfigSpec,
    /// First element under the patch of each entry of `nodes`.
    pub first_element: Vec<usize>,
    /// The modes per position.
    pub nodes: Vec<NodeModes>,
}

impl ConfigTable {
    /// Builds the tables for the patch starting at each element index in `first_elements`
    /// (rayon over positions; each is one generalized eigenproblem of the FE model).
    pub fn build(spec: &ConfigSpec, first_elements: &[usize]) -> Result<ConfigTable, PiezoError> {
        let bad = |what: &str, v: f64, why: &str| PiezoError::Invalid {
            what: what.into(),
            value: v,
            why: why.into(),
        };
        if spec.modes == 0 || spec.modes > MAX_MODES {
            return Err(bad(
                "modes",
                spec.modes as f64,
                &format!("must be in 1..={MAX_MODES}"),
            ));
        }
        if !(spec.dt_s.is_finite() && spec.dt_s > 0.0) {
            return Err(bad("dt_s", spec.dt_s, "must be finite and > 0"));
        }
        if !(spec.zeta.is_finite() && spec.zeta >= 0.0) {
            return Err(bad("zeta", spec.zeta, "must be finite and ≥ 0"));
        }
        let n = spec.elements;
        if spec.patch_elements == 0 || spec.patch_elements >= n {
            return Err(bad(
                "patch elements",
                spec.patch_elements as f64,
                &format!("must be in 1..{n}"),
            ));
        }
        let h = spec.file.beam.length_m / n as f64;
        let mut patch = spec.file.patch;
        patch.length_m = spec.patch_elements as f64 * h;
        let nodes: Vec<NodeModes> = first_elements
            .par_iter()
            .map(|&e0| {
                if e0 + spec.patch_elements > n {
                    return Err(bad(
                        "patch first element",
                        e0 as f64,
                        &format!("the patch must end on the {n}-element beam"),
                    ));
                }
                let xp = e0 as f64 * h;
                let pb = PiezoBeam::new(spec.file.beam, patch, spec.mount, n, xp, spec.sensor)?;
                node_modes(&pb, spec, xp / spec.file.beam.length_m)
            })
            .collect::<Result<_, _>>()?;
        Ok(ConfigTable {
            spec: spec.clone(),
            first_element: first_elements.to_vec(),
            nodes,
        })
    }
}

/// The retained modes of one FE model, their sampled steps and the projected initial shape.
///
/// The static tip-load shape is formed here in modal form, q_static = P Σ_j φ_j t_j/λ_j over
/// every elastic mode (scaled so that w_tip = `tip_deflection_m`), i.e. q_i(0) = P t_i/λ_i.
/// The rigid-body mode is the first one of the hub mount, none for the clamped beam (checked:
/// |λ| below 1e-6 of the first elastic one) — not a threshold relative to the largest
/// eigenvalue, which on a fine mesh (λ_max ∝ elements⁴) would drop the first elastic modes.
fn node_modes(pb: &PiezoBeam, spec: &ConfigSpec, x_frac: f64) -> Result<NodeModes, PiezoError> {
    let (lam, phi) = generalized_symmetric_eigen(pb.fe.mass_matrix(), pb.fe.stiffness_matrix())?;
    let rigid = usize::from(matches!(pb.mount, Mount::Hub { .. }));
    let bad = |why: String| PiezoError::Invalid {
        what: "modes".into(),
        value: spec.modes as f64,
        why,
    };
    if lam.len() < rigid + spec.modes {
        return Err(bad(format!(
            "the FE model has only {} elastic modes",
            lam.len() - rigid
        )));
    }
    if rigid == 1 && lam[0].abs() > 1e-6 * lam[1] {
        return Err(bad(format!(
            "the hub beam's first eigenvalue {} is not a rigid-body mode",
            lam[0]
        )));
    }
    if lam[rigid] <= 0.0 {
        return Err(bad(format!(
            "eigenvalue {} of an elastic mode is ≤ 0",
            lam[rigid]
        )));
    }
    let tips: Vec<f64> = (0..lam.len()).map(|j| pb.tip.dot(&phi.column(j))).collect();
    let flex: f64 = (rigid..lam.len()).map(|j| tips[j] * tips[j] / lam[j]).sum();
    let load = spec.tip_deflection_m / flex;
    let mut nm = NodeModes {
        x_frac,
        omega: vec![],
        b: vec![],
        c: vec![],
        t: vec![],
        q0: vec![],
        step: vec![],
    };
    for j in rigid..rigid + spec.modes {
        let col: DVector<f64> = phi.column(j).into_owned();
        let w = lam[j].sqrt();
        let b = pb.ka * pb.f.dot(&col);
        nm.omega.push(w);
        nm.b.push(b);
        nm.c.push(pb.s.dot(&col));
        nm.t.push(tips[j]);
        nm.q0.push(load * tips[j] / lam[j]);
        nm.step.push(Oscillator::new(w, spec.zeta, b, spec.dt_s));
    }
    Ok(nm)
}

/// One rollout: position, law, gain, delay, saturation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rollout {
    /// Index into [`ConfigTable::nodes`].
    pub node: usize,
    /// The law.
    pub law: Law,
    /// K_c (V/strain), K_r (V·s/strain) or g (V/strain), by `law`.
    pub gain: f64,
    /// Loop delay in samples d = round(τ_d/Δt) (≤ [`MAX_DELAY_SAMPLES`]).
    pub delay_samples: usize,
    /// Voltage limit, V (infinite: none).
    pub v_max: f64,
    /// PPF filter frequency ω_f, rad/s (PPF only).
    pub ppf_omega: f64,
    /// PPF filter damping ratio ζ_f (PPF only).
    pub ppf_zeta: f64,
}

/// The metrics of one rollout (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// RMS of w_tip/w_tip(0) over [0, T] (+∞ when diverged).
    pub j1: f64,
    /// RMS over [T/2, T] (+∞ when diverged).
    pub j2: f64,
    /// E(T)/E(0) of the modal energy (+∞ when diverged).
    pub energy_ratio: f64,
    /// Largest |V| applied, V.
    pub peak_v: f64,
    /// Fraction of the samples at which the law saturated.
    pub sat_frac: f64,
    /// Largest per-mode ratio of the mean modal energy over [3T/4, T] to that over
    /// [T/2, 3T/4] (+∞ when diverged).
    pub growth: f64,
    /// Whether the rollout neither diverged nor grew (module docs).
    pub stable: bool,
    /// Time of divergence, s (None: did not diverge).
    pub diverged_at_s: Option<f64>,
    /// Steps taken.
    pub steps: usize,
}

/// Per-thread scratch of [`rollout`] (allocated once; the time loop allocates nothing).
#[derive(Debug, Clone)]
pub struct Scratch {
    q: [f64; MAX_MODES],
    v: [f64; MAX_MODES],
    ring: Vec<f64>,
}

/// Per-mode window sums of the modal energy ½(q̇_i² + ω_i² q_i²).
pub type ModeSums = [f64; MAX_MODES];

impl Default for Scratch {
    fn default() -> Self {
        Scratch {
            q: [0.0; MAX_MODES],
            v: [0.0; MAX_MODES],
            ring: vec![0.0; MAX_DELAY_SAMPLES.max(1)],
        }
    }
}

/// The law's output for the (delayed) sensor value `y` and PPF filter position `xi`, before
/// saturation (`shaders/70_piezo.wgsl` `law_raw`).
#[inline]
fn law_raw(law: Law, gain: f64, y: f64, xi: f64) -> f64 {
    match law {
        Law::P | Law::Rate => -gain * y,
        Law::Ppf => gain * xi,
    }
}

/// Saturation: (clamped value, whether it clamped) (`shaders/70_piezo.wgsl` `saturate`).
#[inline]
fn saturate(v: f64, v_max: f64) -> (f64, bool) {
    if v > v_max {
        (v_max, true)
    } else if v < -v_max {
        (-v_max, true)
    } else {
        (v, false)
    }
}

/// The d = 0 loop equation at t_{k+1}: the sensor is y = a + gy V (V = V_{k+1}), the PPF
/// filter position ξ = pf + hf y; solves V = sat(law(y, ξ)) (linear; the clamp of the linear
/// solution, module docs). Returns (V, saturated) (`shaders/70_piezo.wgsl`
/// `implicit_voltage`).
#[inline]
pub fn implicit_voltage(
    law: Law,
    gain: f64,
    v_max: f64,
    a: f64,
    gy: f64,
    pf: f64,
    hf: f64,
) -> (f64, bool) {
    let v = match law {
        Law::P | Law::Rate => -gain * a / (1.0 + gain * gy),
        Law::Ppf => gain * (pf + hf * a) / (1.0 - gain * hf * gy),
    };
    saturate(v, v_max)
}

/// The PPF filter's sampled step over Δt (input ω_f² ỹ), or a dummy for the other laws.
pub fn filter_step(r: &Rollout, dt: f64) -> Oscillator {
    if r.law == Law::Ppf {
        Oscillator::new(r.ppf_omega, r.ppf_zeta, r.ppf_omega * r.ppf_omega, dt)
    } else {
        Oscillator {
            phi: [0.0; 4],
            g0: [0.0; 2],
            g1: [0.0; 2],
        }
    }
}

/// Sample windows of the metrics for N steps: (first sample of [T/2, T], first of [3T/4, T]).
pub fn windows(steps: usize) -> (usize, usize) {
    (steps.div_ceil(2), (3 * steps).div_ceil(4))
}

/// Runs one rollout (module docs) on the modes of `node` with the PPF filter step `filt`
/// ([`filter_step`]), N = `steps` samples of Δt. Allocation-free; mirrored step by step by
/// `shaders/70_piezo.wgsl` (`main` and the functions it calls).
pub fn rollout(
    node: &NodeModes,
    r: &Rollout,
    filt: &Oscillator,
    steps: usize,
    dt: f64,
    s: &mut Scratch,
) -> Metrics {
    rollout_observed(node, r, filt, steps, dt, s, |_, _, _, _| {})
}

/// [`rollout`], calling `observe(k, q, q̇, V)` after each sample k ≥ 1 (tests: histories of
/// the modal coordinates; a no-op closure compiles away).
pub fn rollout_observed(
    node: &NodeModes,
    r: &Rollout,
    filt: &Oscillator,
    steps: usize,
    dt: f64,
    s: &mut Scratch,
    mut observe: impl FnMut(usize, &[f64], &[f64], f64),
) -> Metrics {
    let m = node.omega.len().min(MAX_MODES);
    let d = r.delay_samples.min(MAX_DELAY_SAMPLES);
    let ring_len = d.max(1);
    let rate = r.law == Law::Rate;
    let (k_half, k_q3) = windows(steps);
    // Initial state and its sums.
    let (mut y, mut tip, mut energy) = (0.0, 0.0, 0.0);
    for i in 0..m {
        s.q[i] = node.q0[i];
        s.v[i] = 0.0;
        y += node.c[i] * if rate { s.v[i] } else { s.q[i] };
        tip += node.t[i] * s.q[i];
        energy += 0.5 * (s.v[i] * s.v[i] + node.omega[i] * node.omega[i] * s.q[i] * s.q[i]);
    }
    let w0 = tip;
    let e0 = energy;
    // Sensitivity of the sensor at t_{k+1} to V_{k+1} (the d = 0 loop equation).
    let mut gy = 0.0;
    for i in 0..m {
        gy += node.c[i] * node.step[i].g1[usize::from(rate)];
    }
    let (mut xq, mut xv) = (0.0f64, 0.0f64);
    let mut yt = if d == 0 { y } else { 0.0 };
    let (mut volt, sat0) = saturate(law_raw(r.law, r.gain, yt, xq), r.v_max);
    let mut sat_count = usize::from(sat0);
    let mut peak = volt.abs();
    let (mut s1, mut s2) = ((tip / w0).powi(2), 0.0);
    let (mut ea, mut eb) = ([0.0; MAX_MODES], [0.0; MAX_MODES]);
    if k_half == 0 {
        s2 += (tip / w0).powi(2);
    }
    let mut diverged = false;
    let mut taken = 0;
    for k in 0..steps {
        s.ring[k % ring_len] = y;
        let (v_next, sat, yt_next);
        let (fq, fv);
        if d >= 1 {
            yt_next = if k + 1 >= d {
                s.ring[(k + 1 - d) % ring_len]
            } else {
                0.0
            };
            fq = filt.phi[0] * xq + filt.phi[1] * xv + filt.g0[0] * yt + filt.g1[0] * yt_next;
            fv = filt.phi[2] * xq + filt.phi[3] * xv + filt.g0[1] * yt + filt.g1[1] * yt_next;
            (v_next, sat) = saturate(law_raw(r.law, r.gain, yt_next, fq), r.v_max);
            for i in 0..m {
                let st = &node.step[i];
                let q =
                    st.phi[0] * s.q[i] + st.phi[1] * s.v[i] + st.g0[0] * volt + st.g1[0] * v_next;
                let v =
                    st.phi[2] * s.q[i] + st.phi[3] * s.v[i] + st.g0[1] * volt + st.g1[1] * v_next;
                s.q[i] = q;
                s.v[i] = v;
            }
        } else {
            // Predicted state without V_{k+1}, then the scalar loop equation.
            let mut a = 0.0;
            for i in 0..m {
                let st = &node.step[i];
                let q = st.phi[0] * s.q[i] + st.phi[1] * s.v[i] + st.g0[0] * volt;
                let v = st.phi[2] * s.q[i] + st.phi[3] * s.v[i] + st.g0[1] * volt;
                s.q[i] = q;
                s.v[i] = v;
                a += node.c[i] * if rate { v } else { q };
            }
            let pf = filt.phi[0] * xq + filt.phi[1] * xv + filt.g0[0] * yt;
            (v_next, sat) = implicit_voltage(r.law, r.gain, r.v_max, a, gy, pf, filt.g1[0]);
            yt_next = a + gy * v_next;
            fq = pf + filt.g1[0] * yt_next;
            fv = filt.phi[2] * xq + filt.phi[3] * xv + filt.g0[1] * yt + filt.g1[1] * yt_next;
            for i in 0..m {
                let st = &node.step[i];
                s.q[i] += st.g1[0] * v_next;
                s.v[i] += st.g1[1] * v_next;
            }
        }
        xq = fq;
        xv = fv;
        volt = v_next;
        yt = yt_next;
        // Sums of the new state.
        y = 0.0;
        tip = 0.0;
        energy = 0.0;
        for i in 0..m {
            y += node.c[i] * if rate { s.v[i] } else { s.q[i] };
            tip += node.t[i] * s.q[i];
            energy += 0.5 * (s.v[i] * s.v[i] + node.omega[i] * node.omega[i] * s.q[i] * s.q[i]);
        }
        taken = k + 1;
        observe(taken, &s.q[..m], &s.v[..m], volt);
        if !tip.is_finite() || tip.abs() > DIVERGED_FACTOR * w0.abs() {
            diverged = true;
            break;
        }
        sat_count += usize::from(sat);
        peak = peak.max(volt.abs());
        let w2 = (tip / w0).powi(2);
        s1 += w2;
        if taken >= k_half {
            s2 += w2;
            let sums = if taken >= k_q3 { &mut eb } else { &mut ea };
            for (i, e) in sums.iter_mut().enumerate().take(m) {
                *e += 0.5 * (s.v[i] * s.v[i] + node.omega[i] * node.omega[i] * s.q[i] * s.q[i]);
            }
        }
    }
    finish(
        &Sums {
            s1,
            s2,
            ea,
            eb,
            energy,
            e0,
            peak,
            sat_count,
            taken,
            diverged,
            modes: m,
        },
        steps,
        dt,
    )
}

/// What a rollout accumulates (the CPU's locals; the device's read-back state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sums {
    /// Σ (w/w0)² over the samples of [0, T].
    pub s1: f64,
    /// Σ (w/w0)² over [T/2, T].
    pub s2: f64,
    /// Σ E_i over [T/2, 3T/4), per mode.
    pub ea: ModeSums,
    /// Σ E_i over [3T/4, T], per mode.
    pub eb: ModeSums,
    /// E at the last sample.
    pub energy: f64,
    /// E(0).
    pub e0: f64,
    /// max |V|.
    pub peak: f64,
    /// Saturated samples.
    pub sat_count: usize,
    /// Steps taken.
    pub taken: usize,
    /// Whether the run stopped at a divergence (after `taken` steps).
    pub diverged: bool,
    /// Modes summed.
    pub modes: usize,
}

/// The metrics from the sums of a run of `steps` steps of Δt (shared by the CPU kernel and
/// the device read-back).
pub fn finish(s: &Sums, steps: usize, dt: f64) -> Metrics {
    let (k_half, k_q3) = windows(steps);
    let samples = (s.taken + 1) as f64;
    let inf = f64::INFINITY;
    if s.diverged {
        return Metrics {
            j1: inf,
            j2: inf,
            energy_ratio: inf,
            peak_v: s.peak,
            sat_frac: s.sat_count as f64 / samples,
            growth: inf,
            stable: false,
            diverged_at_s: Some(s.taken as f64 * dt),
            steps: s.taken,
        };
    }
    let na = (k_q3 - k_half) as f64;
    let nb = (steps + 1 - k_q3) as f64;
    // The largest per-mode growth (a growing mode of small amplitude is not hidden by the
    // decay of the energetic ones); modes without energy are skipped.
    let mut growth: f64 = 0.0;
    for i in 0..s.modes {
        if s.ea[i] > 0.0 && s.ea[i].is_finite() {
            growth = growth.max((s.eb[i] / nb) / (s.ea[i] / na));
        }
    }
    let rate = 2.0 * growth.ln() / (steps as f64 * dt);
    Metrics {
        j1: (s.s1 / samples).sqrt(),
        j2: (s.s2 / (steps + 1 - k_half) as f64).sqrt(),
        energy_ratio: s.energy / s.e0,
        peak_v: s.peak,
        sat_frac: s.sat_count as f64 / samples,
        growth,
        stable: rate <= GROWTH_RATE_TOL,
        diverged_at_s: None,
        steps: s.taken,
    }
}

/// Why a rollout cannot run on its table ([`check`]): the field and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BadRollout {
    /// The patch position is not a node of the table.
    #[error("node {node} out of range ({nodes} positions)")]
    Node {
        /// The node given.
        node: usize,
        /// Positions in the table.
        nodes: usize,
    },
    /// The delay exceeds the kernels' ring buffer.
    #[error("delay of {samples} samples exceeds the ring buffer ({MAX_DELAY_SAMPLES})")]
    Delay {
        /// Delay, samples.
        samples: usize,
    },
    /// A gain that is not finite.
    #[error("gain {gain} is not finite")]
    Gain {
        /// The gain.
        gain: f64,
    },
    /// A voltage limit that is not > 0.
    #[error("v_max {v_max} must be > 0 (inf: none)")]
    VMax {
        /// The limit, V.
        v_max: f64,
    },
    /// A PPF filter that is not a filter.
    #[error("PPF filter ω_f = {omega} rad/s, ζ_f = {zeta} must be > 0 and ≥ 0")]
    Ppf {
        /// ω_f, rad/s.
        omega: f64,
        /// ζ_f.
        zeta: f64,
    },
}

/// Why a piezo batch ([`run_cpu`], [`gpu::run_gpu`]) cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PiezoBatchError {
    /// Rollout `index` (of the batch) cannot run on its table.
    #[error("rollout {index}: {why}")]
    Rollout {
        /// Position in the batch.
        index: usize,
        /// Why.
        why: BadRollout,
    },
    /// Zero steps.
    #[error("a piezo batch needs at least one step")]
    NoSteps,
    /// More steps than the kernel's 32-bit counter.
    #[error("{steps} steps exceed the kernel's counter")]
    TooManySteps {
        /// Steps asked for.
        steps: usize,
    },
    /// The modal table exceeds the device's storage buffer.
    #[error(
        "the modal table ({bytes} bytes) exceeds the device's storage buffer limit \
         ({limit_bytes} bytes)"
    )]
    TableTooLarge {
        /// The table's size, bytes.
        bytes: u64,
        /// The device's limit, bytes.
        limit_bytes: u64,
    },
    /// The driver cut a rollout short (never a silent result).
    #[error(
        "the GPU driver cut a piezo rollout short (status {phase} after {taken} of {steps} \
         steps; a software rasterizer's loop limit?): node {node}, {law} gain {gain}"
    )]
    LoopCut {
        /// The kernel's status.
        phase: u32,
        /// Steps taken.
        taken: u32,
        /// Steps asked for.
        steps: usize,
        /// The rollout's node.
        node: usize,
        /// Its law.
        law: &'static str,
        /// Its gain.
        gain: f64,
    },
    /// The device failed.
    #[error(transparent)]
    Gpu(#[from] crate::batch::backend::GpuError),
    /// The worker threads could not be started.
    #[error("thread pool: {message}")]
    Threads {
        /// rayon's error.
        message: String,
    },
}

/// Checks a rollout against its table; the reason when it cannot run.
pub fn check(table: &ConfigTable, r: &Rollout) -> Result<(), BadRollout> {
    if r.node >= table.nodes.len() {
        return Err(BadRollout::Node {
            node: r.node,
            nodes: table.nodes.len(),
        });
    }
    if r.delay_samples > MAX_DELAY_SAMPLES {
        return Err(BadRollout::Delay {
            samples: r.delay_samples,
        });
    }
    if !r.gain.is_finite() {
        return Err(BadRollout::Gain { gain: r.gain });
    }
    if r.v_max.is_nan() || r.v_max <= 0.0 {
        return Err(BadRollout::VMax { v_max: r.v_max });
    }
    if r.law == Law::Ppf && !(r.ppf_omega.is_finite() && r.ppf_omega > 0.0 && r.ppf_zeta >= 0.0) {
        return Err(BadRollout::Ppf {
            omega: r.ppf_omega,
            zeta: r.ppf_zeta,
        });
    }
    Ok(())
}

/// Every rollout of a batch checked ([`check`]); the error names the first bad one.
pub fn check_all(table: &ConfigTable, rollouts: &[Rollout]) -> Result<(), PiezoBatchError> {
    for (index, r) in rollouts.iter().enumerate() {
        check(table, r).map_err(|why| PiezoBatchError::Rollout { index, why })?;
    }
    Ok(())
}

/// Runs the rollouts on the CPU (rayon over rollouts, `threads` workers or all; results in
/// the order of `rollouts`). `on_done` is called once per finished rollout (progress).
pub fn run_cpu(
    table: &ConfigTable,
    rollouts: &[Rollout],
    steps: usize,
    threads: Option<usize>,
    on_done: &(dyn Fn() + Sync),
) -> Result<Vec<Metrics>, PiezoBatchError> {
    check_all(table, rollouts)?;
    let dt = table.spec.dt_s;
    let work = || {
        rollouts
            .par_iter()
            .map_init(Scratch::default, |s, r| {
                let f = filter_step(r, dt);
                let out = rollout(&table.nodes[r.node], r, &f, steps, dt, s);
                on_done();
                out
            })
            .collect()
    };
    match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .map_err(|e| PiezoBatchError::Threads {
                message: e.to_string(),
            })
            .map(|p| p.install(work)),
        None => Ok(work()),
    }
}

#[cfg(test)]
mod tests;
