//! Closed-form planar serial chain in absolute angles: the thesis form of the flexible-joint
//! model (thesis ch.2 eq.11–12, app.II), independent of the recursive algorithms.
//!
//! With φ_i the absolute angle of link i (about the common axis n), the centre of mass of link
//! i is p_i = p_0 + Σ_{k<i} R(φ_k) r_k + R(φ_i) c_i, where r_k is the vector from joint k to
//! joint k+1 and c_i the centre of mass, both in the plane at the home pose. Then
//!
//! ```text
//! D_jk(φ) = a_jk cos(φ_k − φ_j) − b_jk sin(φ_k − φ_j) + δ_jk I_j
//! a_jk = Σ_i m_i u_ij · u_ik,   b_jk = Σ_i m_i u_ij × u_ik
//! u_ij = r_j (j < i), c_i (j = i), 0 (j > i)
//! h_j  = Σ_k (−a_jk sin Δ_jk − b_jk cos Δ_jk) φ̇_k²   (Δ_jk = φ_k − φ_j; Coriolis/centripetal)
//! G_j  = −Σ_i m_i g · R(φ_j + π/2) u_ij            (gravity)
//! ```
//!
//! The rotors: rotor j turns at the absolute angle ψ_j = φ_{j−1} + θ_j with kinetic energy
//! ½ J_j ψ̇_j² (the full model with N = 1; its mass is in the links). The motor torque acts
//! between rotor j and link j−1 — the H matrix of the thesis in absolute coordinates, and
//! simply τ_j on θ_j in relative ones.

use crate::model::Model;
use nalgebra::{DMatrix, DVector, Vector2, Vector3};

/// Planar chain parameters extracted from a model.
#[derive(Debug, Clone)]
pub struct PlanarChain {
    n: usize,
    /// Sign of each joint axis along the common normal n.
    sign: Vec<f64>,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    inertia: Vec<f64>,
    /// m_i u_ij summed for gravity: grav[j] = Σ_i m_i u_ij (planar vector).
    grav: Vec<Vector2<f64>>,
    /// In-plane basis (e1, e2) with e1 × e2 = n.
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    /// Rotor inertias J_j (0 if none), coordinate index of each rotor in x, and the index of
    /// the link whose absolute angle carries it (None = base).
    rotors: Vec<(f64, usize, Option<usize>)>,
    n_x: usize,
}

fn rot2(phi: f64, u: &Vector2<f64>) -> Vector2<f64> {
    let (s, c) = phi.sin_cos();
    Vector2::new(c * u.x - s * u.y, s * u.x + c * u.y)
}

impl PlanarChain {
    /// Extracts the planar chain; errors when the model is not a planar serial chain of
    /// revolute joints with parallel axes.
    pub fn new(model: &Model) -> Result<PlanarChain, crate::dynamics::compiled::NotPlanar> {
        let p = crate::dynamics::compiled::planar_params(model)?;
        let n = p.n;
        let a = DMatrix::from_row_slice(n, n, &p.a);
        let b = DMatrix::from_row_slice(n, n, &p.b);
        let (sign, inertia, grav, e1, e2) = (p.sign, p.inertia, p.grav, p.e1, p.e2);
        let rotors = model
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.rotor_inertia() > 0.0)
            .map(|(i, j)| (j.rotor_inertia(), model.actuated_dof(i), j.parent))
            .collect();
        Ok(PlanarChain {
            n,
            sign,
            a,
            b,
            inertia,
            grav,
            e1,
            e2,
            rotors,
            n_x: model.n_dof(),
        })
    }

    /// Absolute link angles φ from relative joint angles q (φ_i = Σ_{k≤i} s_k q_k).
    pub fn absolute(&self, q: &[f64]) -> Vec<f64> {
        let mut acc = 0.0;
        (0..self.n)
            .map(|i| {
                acc += self.sign[i] * q[i];
                acc
            })
            .collect()
    }

    /// Link inertia matrix D(φ) in absolute angles, kg·m².
    pub fn d_abs(&self, phi: &[f64]) -> DMatrix<f64> {
        let n = self.n;
        DMatrix::from_fn(n, n, |j, k| {
            let dl = phi[k] - phi[j];
            let base = self.a[(j, k)] * dl.cos() - self.b[(j, k)] * dl.sin();
            if j == k { base + self.inertia[j] } else { base }
        })
    }

    /// Velocity terms h(φ, φ̇) = C φ̇ in absolute angles, N·m.
    pub fn h_abs(&self, phi: &[f64], phid: &[f64]) -> DVector<f64> {
        let n = self.n;
        DVector::from_fn(n, |j, _| {
            (0..n)
                .map(|k| {
                    let dl = phi[k] - phi[j];
                    (-self.a[(j, k)] * dl.sin() - self.b[(j, k)] * dl.cos()) * phid[k] * phid[k]
                })
                .sum()
        })
    }

    /// Gravity torques ∂V/∂φ in absolute angles, N·m (g in the base frame, m/s²).
    pub fn g_abs(&self, phi: &[f64], g: &Vector3<f64>) -> DVector<f64> {
        let gp = Vector2::new(g.dot(&self.e1), g.dot(&self.e2));
        DVector::from_fn(self.n, |j, _| {
            let d = rot2(phi[j] + std::f64::consts::FRAC_PI_2, &self.grav[j]);
            -gp.dot(&d)
        })
    }

    /// Mass matrix and bias in the relative coordinates x = [q; θ] of the model:
    /// M = Aᵀ D A + Σ_j J_j b_j b_jᵀ, b = Aᵀ (h + G), with φ̇ = A q̇ and ψ̇_j = b_j · ẋ.
    pub fn mass_and_bias(
        &self,
        x: &DVector<f64>,
        xd: &DVector<f64>,
        g: &Vector3<f64>,
        m_out: &mut DMatrix<f64>,
        b_out: &mut DVector<f64>,
    ) {
        let n = self.n;
        let q: Vec<f64> = (0..n).map(|i| x[i]).collect();
        let qd: Vec<f64> = (0..n).map(|i| xd[i]).collect();
        let phi = self.absolute(&q);
        let phid = self.absolute(&qd);
        let d = self.d_abs(&phi);
        let hg = self.h_abs(&phi, &phid) + self.g_abs(&phi, g);
        // A_ik = s_k for k ≤ i.
        let a = DMatrix::from_fn(n, n, |i, k| if k <= i { self.sign[k] } else { 0.0 });
        m_out.fill(0.0);
        let mq = a.transpose() * d * &a;
        m_out.view_mut((0, 0), (n, n)).copy_from(&mq);
        b_out.fill(0.0);
        let bq = a.transpose() * hg;
        b_out.rows_mut(0, n).copy_from(&bq);
        // Rotors: ψ̇_j = φ̇_carrier + s_j ẋ_dof  (for a rigid joint dof = q_j and ψ_j = φ_j).
        for (ji, &(jr, dof, carrier)) in self.rotors.iter().enumerate() {
            let _ = ji;
            let mut bv = DVector::<f64>::zeros(self.n_x);
            if let Some(c) = carrier {
                for k in 0..=c {
                    bv[k] += self.sign[k];
                }
            }
            let joint = self.joint_of_dof(dof);
            bv[dof] += self.sign[joint];
            *m_out += &bv * bv.transpose() * jr;
        }
    }

    fn joint_of_dof(&self, dof: usize) -> usize {
        if dof < self.n {
            return dof;
        }
        // Motor coordinates: find the rotor entry whose dof this is; its carrier + 1 is the
        // joint (serial chain).
        self.rotors
            .iter()
            .find(|r| r.1 == dof)
            .map(|r| r.2.map_or(0, |c| c + 1))
            .unwrap_or(0)
    }
}
