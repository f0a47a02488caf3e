//! The floating-frame finite-element arm ([`crate::dynamics::beam::ffr`]) behind the
//! [`Plant`] trait, with ideal sensors: the independent reference a flexible-link scenario
//! runs beside its assumed-modes plant (`[reference] fe = true`), under the same controller.

use super::{Measurement, Plant, Unstable};
use crate::dynamics::StepReport;
use crate::dynamics::beam::ffr::FfrArm;

/// An [`FfrArm`] as a plant, stepped by RK4 at the scenario's Δt divided into as many equal
/// sub-steps as its linear stability needs (RK4 needs ω_max Δt < 2√2; the stiffest FE
/// modes are far above the assumed modes').
#[derive(Debug, Clone)]
pub struct FfrPlant {
    arm: FfrArm,
    names: Vec<String>,
    tau: Vec<f64>,
    /// Sub-step, s.
    h: f64,
    /// Sub-steps per scenario step.
    sub: usize,
    dt: f64,
}

impl FfrPlant {
    /// Wraps `arm` (joint names `names`) stepped at `dt` (s) in stable sub-steps (80 % of the
    /// RK4 limit about the rest configuration).
    pub fn new(
        arm: FfrArm,
        names: Vec<String>,
        dt: f64,
    ) -> Result<FfrPlant, crate::dynamics::beam::fe::BeamError> {
        let lim = arm.max_stable_dt()?;
        let sub = (dt / (0.8 * lim)).ceil().max(1.0) as usize;
        let n = arm.n_links();
        Ok(FfrPlant {
            arm,
            names,
            tau: vec![0.0; n],
            h: dt / sub as f64,
            sub,
            dt,
        })
    }
    /// The arm.
    pub fn arm(&self) -> &FfrArm {
        &self.arm
    }
    /// Sub-steps per scenario step.
    pub fn substeps(&self) -> usize {
        self.sub
    }
}

impl Plant for FfrPlant {
    fn joint_names(&self) -> Vec<String> {
        self.names.clone()
    }
    fn time(&self) -> f64 {
        self.arm.time()
    }
    fn measure(&mut self) -> Measurement {
        self.truth()
    }
    fn measure_into(&mut self, out: &mut Measurement) {
        self.truth_into(out);
    }
    fn truth(&self) -> Measurement {
        let mut m = Measurement::zeros(self.tau.len());
        self.truth_into(&mut m);
        m
    }
    fn truth_into(&self, out: &mut Measurement) {
        let n = self.tau.len();
        for v in [
            &mut out.q_link,
            &mut out.q_motor,
            &mut out.v_link,
            &mut out.v_motor,
            &mut out.tip_deflection,
            &mut out.tip_slope,
        ] {
            v.resize(n, 0.0);
        }
        out.t = self.arm.time();
        out.q_link.copy_from_slice(self.arm.link_angles());
        out.v_link.copy_from_slice(self.arm.link_velocities());
        out.q_motor.copy_from_slice(self.arm.rotor_angles());
        out.v_motor.copy_from_slice(self.arm.rotor_velocities());
        for i in 0..n {
            out.tip_deflection[i] = self.arm.tip_deflection(i);
            out.tip_slope[i] = self.arm.tip_slope(i);
        }
        out.modal.clear();
        let p = self.arm.tip_position();
        out.tip = Some([p[0], p[1], 0.0]);
    }
    fn apply(&mut self, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
    }
    fn applied(&self) -> Vec<f64> {
        self.tau.clone()
    }
    fn applied_into(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.tau);
    }
    fn friction_torques(&self) -> Vec<f64> {
        vec![0.0; self.tau.len()]
    }
    fn friction_torques_into(&self, out: &mut [f64]) {
        out.fill(0.0);
    }
    fn advance(&mut self, duration: f64) -> Result<(), Unstable> {
        let steps = (duration / self.dt).round().max(1.0) as usize;
        for _ in 0..steps * self.sub {
            if let StepReport::Unstable { t, joint, what } = self.arm.step(self.h, &self.tau) {
                return Err(Unstable { t, joint, what });
            }
        }
        Ok(())
    }
}
