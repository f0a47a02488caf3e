//! Controllers, the plant interface they drive, and desired motions.
//!
//! Every controller talks to a plant only through [`Plant`]: it reads a [`Measurement`] (what
//! the sensors give) and writes motor torques. So a controller runs unchanged on the native
//! model ([`plant::NativePlant`]) or on any other backend implementing the trait.

pub mod compensate;
pub mod feedforward;
pub mod ffr_plant;
pub mod model_based;
pub mod open_loop;
pub mod pid;
pub mod plant;
pub mod slow_model;
pub mod stability;
pub mod swarm;
pub mod trajectory;

pub use feedforward::{FeedForward, FfRow};
pub use trajectory::{Reference, Sample, Trajectory};

/// What a controller sees of the plant at a sampling instant, per joint (URDF joint order),
/// SI units (rad, rad/s). For a rigid joint the motor values equal the link values.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Measurement {
    /// Time, s.
    pub t: f64,
    /// Link positions q, rad.
    pub q_link: Vec<f64>,
    /// Link-side motor positions θ, rad.
    pub q_motor: Vec<f64>,
    /// Link velocities, rad/s.
    pub v_link: Vec<f64>,
    /// Link-side motor velocities, rad/s.
    pub v_motor: Vec<f64>,
    /// Flexible arms: the true (deflected) tip position in the base frame, m; `None` for a
    /// rigid arm (controllers then use the rigid kinematics of `q_link`).
    pub tip: Option<[f64; 3]>,
    /// Flexible arms: tip deflection w_i(L_i) of each link from its rigid shadow (the root
    /// tangent), m; empty for a rigid arm, 0 for a rigid link.
    pub tip_deflection: Vec<f64>,
    /// Flexible arms: tip slope w_i′(L_i) of each link (its slope at the next joint), rad.
    pub tip_slope: Vec<f64>,
    /// Flexible arms: modal amplitudes δ in layout order (assumed-modes plants only), m.
    pub modal: Vec<f64>,
}

impl Measurement {
    /// All zeros for `n` joints (a buffer for [`Plant::measure_into`]).
    pub fn zeros(n: usize) -> Measurement {
        Measurement {
            t: 0.0,
            q_link: vec![0.0; n],
            q_motor: vec![0.0; n],
            v_link: vec![0.0; n],
            v_motor: vec![0.0; n],
            tip: None,
            tip_deflection: Vec::new(),
            tip_slope: Vec::new(),
            modal: Vec::new(),
        }
    }

    /// Copies `o` into `self` without allocating when the sizes match.
    pub fn copy_from(&mut self, o: &Measurement) {
        self.t = o.t;
        for (d, s) in [
            (&mut self.q_link, &o.q_link),
            (&mut self.q_motor, &o.q_motor),
            (&mut self.v_link, &o.v_link),
            (&mut self.v_motor, &o.v_motor),
            (&mut self.tip_deflection, &o.tip_deflection),
            (&mut self.tip_slope, &o.tip_slope),
            (&mut self.modal, &o.modal),
        ] {
            d.clear();
            d.extend_from_slice(s);
        }
        self.tip = o.tip;
    }
}

/// A plant diverged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("simulation unstable at t = {t:.6} s, joint '{joint}': {what}")]
pub struct Unstable {
    /// Time of divergence, s.
    pub t: f64,
    /// Joint concerned (empty if unknown).
    pub joint: String,
    /// What happened.
    pub what: String,
}

/// The small interface between controllers and simulated (or real) arms.
pub trait Plant {
    /// URDF names of the joints, in the order of every per-joint vector.
    fn joint_names(&self) -> Vec<String>;
    /// Current time, s.
    fn time(&self) -> f64;
    /// The sensor readings now (each call is one sampling instant of the sensors).
    fn measure(&mut self) -> Measurement;
    /// [`Self::measure`] into `out` (plants override it to avoid allocation).
    fn measure_into(&mut self, out: &mut Measurement) {
        *out = self.measure();
    }
    /// [`Self::truth`] into `out`.
    fn truth_into(&self, out: &mut Measurement) {
        *out = self.truth();
    }
    /// [`Self::applied`] into `out`.
    fn applied_into(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.applied());
    }
    /// [`Self::friction_torques`] into `out`.
    fn friction_torques_into(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.friction_torques());
    }
    /// The true state, for recording and metrics (never for control).
    fn truth(&self) -> Measurement;
    /// Sets the motor torques (N·m, link side), held until the next call.
    fn apply(&mut self, tau: &[f64]);
    /// The motor torques actually applied (after any saturation), N·m.
    fn applied(&self) -> Vec<f64>;
    /// Joint friction torques during the last step, N·m (0 where unknown).
    fn friction_torques(&self) -> Vec<f64>;
    /// Advances the plant by `duration` seconds.
    fn advance(&mut self, duration: f64) -> Result<(), Unstable>;
}

/// A feedback (or feed-forward) law producing motor torques at each sampling instant: shared,
/// immutable parameters (one value serves every rollout of a batch), dispatched by kind in the
/// inner loop. Its per-rollout state is the plain [`ControllerState`].
#[derive(Debug, Clone)]
pub enum Controller {
    /// Motor torques as functions of time.
    OpenLoop(open_loop::OpenLoop),
    /// Independent-joint PID on the motor coordinates (identification experiments).
    MotorPid(pid::MotorPid),
    /// Rigid computed torque (thesis ch.4 eq.4–8).
    Rigid(model_based::RigidController),
    /// Composite controller (thesis ch.2 §4, ch.3 §4).
    Composite(model_based::CompositeController),
    /// Swarm controller (thesis ch.4 §4).
    Swarm(swarm::SwarmController),
}

/// The per-rollout state of a controller: plain data, preallocated by
/// [`Controller::initial_state`] so that [`Controller::update`] never allocates.
#[derive(Debug, Clone, Default)]
pub struct ControllerState {
    /// Number of updates so far (the row of a feed-forward table).
    pub tick: usize,
    /// Time of the last update, s.
    pub last_t: Option<f64>,
    /// Integral of the error per joint, rad·s.
    pub integral: Vec<f64>,
    /// Current adaptive gains [K_P, K_D, K_I] per joint (swarm).
    pub gains: Vec<[f64; 3]>,
    /// Time of the last gain update, s (swarm; −∞ before the first).
    pub last_update: f64,
    /// Recorded internal signals (swarm gain histories), if recording.
    pub history: Option<Histories>,
    /// Scratch: per-joint feedback before inertia scaling.
    pub(crate) u: Vec<f64>,
    /// Scratch: body poses for forward kinematics.
    pub(crate) poses: Vec<nalgebra::Isometry3<f64>>,
    /// Scratch: a feed-forward row computed on the fly (no table, or off the table's times).
    pub(crate) ff: feedforward::FfBuf,
}

impl Controller {
    /// Short name for outputs.
    pub fn name(&self) -> &'static str {
        match self {
            Controller::OpenLoop(_) => "open_loop",
            Controller::MotorPid(_) => "motor_pid",
            Controller::Rigid(_) => "rigid",
            Controller::Composite(_) => "composite",
            Controller::Swarm(_) => "swarm",
        }
    }

    /// Number of joints it drives.
    pub fn n_joints(&self) -> usize {
        match self {
            Controller::OpenLoop(c) => c.signals.len(),
            Controller::MotorPid(c) => c.gains.len(),
            Controller::Rigid(c) => c.model.model().n_links(),
            Controller::Composite(c) => c.model.model().n_links(),
            Controller::Swarm(c) => c.model.model().n_links(),
        }
    }

    /// A fresh state; `record` keeps internal signal histories (swarm gains), preallocated
    /// for a run of `duration` s.
    pub fn initial_state(&self, record: bool, duration: f64) -> ControllerState {
        let n = self.n_joints();
        let mut st = ControllerState {
            integral: vec![0.0; n],
            last_update: f64::NEG_INFINITY,
            u: vec![0.0; n],
            poses: Vec::with_capacity(n),
            ff: feedforward::FfBuf::new(n),
            ..Default::default()
        };
        if let Controller::Swarm(c) = self {
            st.gains = c.k0.clone();
            if record {
                st.history = Some(c.history_template(duration));
            }
        }
        st
    }

    /// Motor torques (N·m, one per joint) into `out`, from the measurement and the desired
    /// link motion (one sample per joint: position and up to four derivatives).
    pub fn update(
        &self,
        st: &mut ControllerState,
        m: &Measurement,
        desired: &[Sample],
        out: &mut [f64],
    ) {
        match self {
            Controller::OpenLoop(c) => c.update(m, out),
            Controller::MotorPid(c) => c.update(st, m, desired, out),
            Controller::Rigid(c) => c.update(st, m, desired, out),
            Controller::Composite(c) => c.update(st, m, desired, out),
            Controller::Swarm(c) => c.update(st, m, desired, out),
        }
        st.tick += 1;
    }

    /// [`Self::update`] returning a new vector (convenience for one-off use).
    pub fn update_vec(
        &self,
        st: &mut ControllerState,
        m: &Measurement,
        desired: &[Sample],
    ) -> Vec<f64> {
        let mut out = vec![0.0; self.n_joints()];
        self.update(st, m, desired, &mut out);
        out
    }
}

/// Named internal signals of a controller sampled at times `t` (written to
/// `controller.csv` and plotted).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Histories {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// (column name with unit, values).
    pub columns: Vec<(String, Vec<f64>)>,
}
