//! Linearized closed loop of a controller on an arm at rest: the evidence behind the choice of
//! [`GainUnits`](super::pid::GainUnits) (thesis ch.4 eq.5–8).
//!
//! Around an equilibrium — links and motors at rest at q_eq, the desired motion held there,
//! no Coulomb friction or stiction (the compensators' cancellation assumed exact, as the
//! thesis' eq.7 assumes), optionally the friction's viscous part c_v (a damper on each
//! actuated coordinate: what a map evaluated at the desired velocity cannot cancel of a
//! deviation from the desired motion while sliding) —
//! the closed loop ż = f(z) with z = [x, ẋ, ∫e] (x: link then motor coordinates of the
//! plant, ∫e: the controller's integral of the link error e = q_d − q) is linearized by
//! central differences of the *actual* controller update and the plant's forward dynamics,
//! with ideal continuous-time sensors. Its eigenvalues are the closed-loop poles.
//!
//! On a rigid-joint arm the rigid controller's error obeys the thesis' eq.7,
//! M ë + K_D ė + K_P e + K_I ∫e = 0 with M = D + J the rigid mass matrix, when the gains are
//! torques; [`error_equation_poles`] gives that equation's roots independently, for checking.

use super::{Controller, Measurement, Sample};
use crate::dynamics::Dynamics;
use nalgebra::{Complex, DMatrix, DVector};

/// The linearized closed loop: its state matrix and poles.
#[derive(Debug, Clone)]
pub struct LinearLoop {
    /// State matrix A of ż = A z, z = [x, ẋ, ∫e] (1/s).
    pub a: DMatrix<f64>,
    /// Eigenvalues of A, 1/s.
    pub poles: Vec<Complex<f64>>,
}

impl LinearLoop {
    /// The largest real part of the poles, 1/s (< 0: asymptotically stable).
    pub fn max_real(&self) -> f64 {
        self.poles
            .iter()
            .map(|p| p.re)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// ż = f(z) of the closed loop (module docs); None if the mass matrix is singular.
fn closed_loop_rate(
    c: &Controller,
    plant: &Dynamics,
    q_eq: &[f64],
    viscous: &[f64],
    z: &DVector<f64>,
) -> Option<DVector<f64>> {
    let m = plant.model();
    let n = m.n_links();
    let nx = m.n_dof();
    let x = z.rows(0, nx).into_owned();
    let v = z.rows(nx, nx).into_owned();
    let mut meas = Measurement::zeros(n);
    for j in 0..n {
        let mi = m.motor_of_joint(j).map_or(j, |mi| n + mi);
        meas.q_link[j] = x[j];
        meas.v_link[j] = v[j];
        meas.q_motor[j] = x[mi];
        meas.v_motor[j] = v[mi];
    }
    let des: Vec<Sample> = q_eq
        .iter()
        .map(|&p| Sample {
            pos: p,
            ..Default::default()
        })
        .collect();
    let mut st = c.initial_state(false, 0.0);
    for j in 0..n {
        st.integral[j] = z[2 * nx + j];
    }
    // First update of a fresh state: dt = 0, so the integral stays as set.
    let tau = c.update_vec(&mut st, &meas, &des);
    let mut data = plant.data();
    let mut damp = DVector::zeros(nx);
    for (j, cv) in viscous.iter().enumerate() {
        let dof = m.actuated_dof(j);
        damp[dof] -= cv * v[dof];
    }
    let acc = plant.forward_dynamics(&mut data, &x, &v, &tau, Some(&damp))?;
    let mut out = DVector::zeros(2 * nx + n);
    out.rows_mut(0, nx).copy_from(&v);
    out.rows_mut(nx, nx).copy_from(&acc);
    for j in 0..n {
        out[2 * nx + j] = q_eq[j] - x[j];
    }
    Some(out)
}

/// Linearizes controller `c` on `plant` at rest at `q_eq` (rad, one per joint; motors at q_eq
/// too, the spring relaxed) with viscous dampers `viscous` (N·m·s/rad per joint on its
/// actuated coordinate; empty: none): module docs. None if the plant's mass matrix is
/// singular there.
pub fn linearize(
    c: &Controller,
    plant: &Dynamics,
    q_eq: &[f64],
    viscous: &[f64],
) -> Option<LinearLoop> {
    let m = plant.model();
    let n = m.n_links();
    let nx = m.n_dof();
    let dim = 2 * nx + n;
    let mut z0 = DVector::zeros(dim);
    for j in 0..n {
        z0[j] = q_eq[j];
        if let Some(mi) = m.motor_of_joint(j) {
            z0[n + mi] = q_eq[j];
        }
    }
    // The loop is linear in z apart from the configuration dependence of M(q) and the
    // velocity terms, which vanish at rest: a small central step is exact to rounding.
    let h = 1e-6;
    let mut a = DMatrix::zeros(dim, dim);
    for k in 0..dim {
        let mut zp = z0.clone();
        let mut zm = z0.clone();
        zp[k] += h;
        zm[k] -= h;
        let fp = closed_loop_rate(c, plant, q_eq, viscous, &zp)?;
        let fm = closed_loop_rate(c, plant, q_eq, viscous, &zm)?;
        a.set_column(k, &((fp - fm) / (2.0 * h)));
    }
    let poles = a.complex_eigenvalues().iter().copied().collect();
    Some(LinearLoop { a, poles })
}

/// Roots of the thesis' rigid error equation (ch.4 eq.7, differentiated: eq.8)
/// M e⃛ + K_D ë + K_P ė + K_I e = 0 for a mass matrix M (n × n, kg·m²) and diagonal gains
/// `[K_P, K_D, K_I]` per joint: the eigenvalues of its companion matrix.
pub fn error_equation_poles(mass: &DMatrix<f64>, gains: &[[f64; 3]]) -> Option<Vec<Complex<f64>>> {
    let n = mass.nrows();
    let minv = mass.clone().try_inverse()?;
    let diag = |k: usize| DMatrix::from_fn(n, n, |i, j| if i == j { gains[i][k] } else { 0.0 });
    let mut a = DMatrix::zeros(3 * n, 3 * n);
    for i in 0..n {
        a[(i, n + i)] = 1.0;
        a[(n + i, 2 * n + i)] = 1.0;
    }
    let (kp, kd, ki) = (diag(0), diag(1), diag(2));
    a.view_mut((2 * n, 0), (n, n)).copy_from(&(-&minv * ki));
    a.view_mut((2 * n, n), (n, n)).copy_from(&(-&minv * kp));
    a.view_mut((2 * n, 2 * n), (n, n)).copy_from(&(-&minv * kd));
    Some(a.complex_eigenvalues().iter().copied().collect())
}
