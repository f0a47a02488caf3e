//! The decimated trajectory of a GPU rollout (`shaders/65_trajectory.wgsl`): the kernel's
//! constants, and the read-back rows turned into the CPU runner's
//! [`crate::scenario::runner::TimeSeries`] (as `Recorder::record` fills it under
//! `Recording::Every(k)`).

use crate::scenario::Scenario;
use crate::scenario::runner::TimeSeries;

/// Floats per trajectory row for `n` joints: the control instant, then 8 signals per joint.
pub(super) fn row_len(n: usize) -> usize {
    1 + 8 * n
}

/// Rows a rollout of `periods` control periods records every `every` instants at most (the
/// runner's bound: every k-th instant, the last and a stop instant).
pub(super) fn max_rows(periods: usize, every: usize) -> usize {
    periods / every + 2
}

/// The header lines: TRAJ_EVERY (0: off), TRAJ_ROWS, TRAJ_ROW, FR_JOINT (the joint of each
/// friction coordinate), appended to `h`.
pub(super) fn header(
    every: Option<usize>,
    periods: usize,
    n: usize,
    fr_joint: &[u32],
    h: &mut super::header::Header,
) {
    let (e, rows) = match every {
        Some(e) => (e.max(1), max_rows(periods, e.max(1))),
        None => (0, 1),
    };
    h.u32("TRAJ_EVERY", e);
    h.u32("TRAJ_K", e.max(1));
    h.u32("TRAJ_ROWS", rows);
    h.u32("TRAJ_ROW", row_len(n));
    let fj: Vec<u32> = if fr_joint.is_empty() {
        vec![0]
    } else {
        fr_joint.to_vec()
    };
    h.arr_u32("FR_JOINT", fj.len(), &fj);
}

/// Trajectory rows per rollout of `periods` control periods recorded `every` control
/// instants (0: no trajectory).
pub(super) fn rows(every: Option<usize>, periods: usize) -> usize {
    every.map_or(0, |e| max_rows(periods, e.max(1)))
}

/// The time series of `rows` read-back rows (each [`row_len`] floats) of a rollout of `sc`
/// with `steps` integration steps per control period: time on the runner's clock (Δt added
/// once per step, as the CPU plant's clock), the desired q NaN for joints without a desired
/// motion, tip and desired tip from the nominal model's kinematics (f64) at the recorded q.
pub(super) fn series(sc: &Scenario, data: &[f64], rows: usize, steps: usize) -> TimeSeries {
    let n = sc.model.n_links();
    let w = row_len(n);
    let joints = sc.model.joints.iter().map(|j| j.name.clone()).collect();
    let mut s = TimeSeries::with_capacity(joints, rows);
    let dt = sc.spec.simulation.dt;
    let all_des = sc.desired.iter().all(|d| d.is_some());
    let (mut t, mut taken) = (0.0f64, 0usize);
    let mut q = vec![0.0; n];
    let mut qd = vec![0.0; n];
    for r in data.chunks_exact(w).take(rows) {
        let k = r[0] as usize;
        while taken < k * steps {
            t += dt;
            taken += 1;
        }
        s.t.push(t);
        for j in 0..n {
            let v = |i: usize| r[1 + 8 * j + i];
            q[j] = v(0);
            qd[j] = v(5);
            s.q_link[j].push(v(0));
            s.q_motor[j].push(v(1));
            s.v_link[j].push(v(2));
            s.v_motor[j].push(v(3));
            s.v_motor_measured[j].push(v(4));
            s.q_des[j].push(if sc.desired[j].is_some() {
                v(5)
            } else {
                f64::NAN
            });
            s.tau_motor[j].push(v(6));
            s.tau_friction[j].push(v(7));
        }
        let tip = sc.model.frame_position(&q, sc.tip_frame);
        let tip_d = if all_des {
            sc.model.frame_position(&qd, sc.tip_frame)
        } else {
            nalgebra::Vector3::repeat(f64::NAN)
        };
        for a in 0..3 {
            s.tip[a].push(tip[a]);
            s.tip_des[a].push(tip_d[a]);
        }
    }
    s
}
