//! Euler–Bernoulli beam finite elements (thesis ch.6, app.II: the independent reference for the
//! assumed-modes links; thesis ch.5 eq.1 without the piezo term, ch.6).
//!
//! A planar beam along x ∈ [0, L] bending in its plane: transverse displacement w(x), slope
//! w′(x). It is cut into two-node Hermite cubic elements of length h with two dofs per node
//! (w, w′); on an element, with ξ = s/h ∈ [0, 1] and s the distance from its first node,
//!
//! ```text
//! w(s) = N1 w_a + N2 w′_a + N3 w_b + N4 w′_b
//! N1 = 1 − 3ξ² + 2ξ³   N2 = h (ξ − 2ξ² + ξ³)   N3 = 3ξ² − 2ξ³   N4 = h (ξ³ − ξ²)
//! ```
//!
//! Strain energy ½ ∫ EI w″² ds and kinetic energy ½ ∫ ρA ẇ² ds give the element stiffness
//! and consistent mass matrices ([`element_stiffness`], [`element_mass`]):
//!
//! ```text
//! K_e = EI/h³ [12 6h −12 6h; 6h 4h² −6h 2h²; −12 −6h 12 −6h; 6h 2h² −6h 4h²]
//! M_e = ρA h/420 [156 22h 54 −13h; 22h 4h² 13h −3h²; 54 13h 156 −22h; −13h −3h² −22h 4h²]
//! ```
//!
//! Point masses m with rotary inertia J at any abscissa add m N(x)ᵀN(x) + J N′(x)ᵀN′(x) to
//! the mass matrix (exact for a rigid body attached at x; at a node it is the usual lumped
//! term). Rotary inertia of the beam's cross-section and shear are neglected (Euler–Bernoulli).
//!
//! Left-end conditions ([`LeftEnd`]): clamped (w = w′ = 0), pinned (w = 0), free, or clamped
//! to a hub of inertia J_h that turns freely about x = 0 ([`LeftEnd::Hub`]). The hub case uses
//! the floating-frame form of the linearized beam-on-hub: the hub angle θ is one more
//! coordinate, the elastic deflection w is measured in the rotating frame (w(0) = w′(0) = 0)
//! and the absolute transverse displacement is u(x) = x θ + w(x). Its kinetic energy
//!
//! ```text
//! T = ½ J_h θ̇² + ½ ∫ ρA (x θ̇ + ẇ)² dx + Σ ½ m (x_m θ̇ + ẇ(x_m))² + ½ J (θ̇ + ẇ′(x_m))²
//! ```
//!
//! gives the rigid-rotation inertia M_θθ = J_h + ∫ρA x² + Σ (m x_m² + J) and the coupling
//! M_θw = ∫ρA x N + Σ (m x_m N(x_m) + J N′(x_m)). The right end is free (carrying whatever
//! point masses are placed there).
//!
//! Modal analysis solves K φ = ω² M φ by Cholesky reduction, M = L Lᵀ,
//! (L⁻¹ K L⁻ᵀ) y = ω² y, φ = L⁻ᵀ y, with nalgebra's `Cholesky` and `SymmetricEigen`; the modes
//! come out mass-normalized (φᵀ M φ = 1). Nothing of the eigen-solution is hand-written.

use nalgebra::{DMatrix, DVector, Matrix4, SymmetricEigen, Vector4};

/// One uniform stretch of a beam.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct BeamSegment {
    /// Length of the stretch, m.
    pub length_m: f64,
    /// Bending stiffness E·I about the axis normal to the plane of motion, N·m².
    pub ei_n_m2: f64,
    /// Mass per unit length ρ·A, kg/m.
    pub rho_a_kg_per_m: f64,
}

/// Boundary condition at x = 0 (the right end, x = L, is free).
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum LeftEnd {
    /// w(0) = 0 and w′(0) = 0.
    Clamped,
    /// w(0) = 0, slope free.
    Pinned,
    /// No constraint (two rigid-body modes of zero frequency).
    Free,
    /// Clamped to a rigid hub of inertia `inertia_kg_m2` [kg·m²] about the axis at x = 0,
    /// turning freely (one rigid-body mode of zero frequency). The hub angle is coordinate 0.
    Hub {
        /// Hub inertia about its axis, kg·m² (0 allowed: then it is a pinned end in the
        /// floating-frame form).
        inertia_kg_m2: f64,
    },
}

/// A rigid body attached to the beam at one abscissa (hub, payload, patch mass, sensor).
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct PointMass {
    /// Abscissa along the beam, m (0 ≤ x ≤ L).
    pub x_m: f64,
    /// Mass, kg (moves with w(x)).
    pub mass_kg: f64,
    /// Rotary inertia about the axis normal to the plane, kg·m² (turns with w′(x)).
    pub inertia_kg_m2: f64,
}

/// Why a beam or its modal analysis could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BeamError {
    /// A property is not a finite positive (or, for masses, non-negative) number.
    #[error("beam {what} = {value} is invalid: {why}")]
    Invalid {
        /// Which property (e.g. "segment 1 ei_n_m2").
        what: String,
        /// The offending value.
        value: f64,
        /// What was expected.
        why: &'static str,
    },
    /// The mass matrix is not positive definite (e.g. a massless stretch or free hub).
    #[error("beam mass matrix is not positive definite (is some part massless?)")]
    MassNotPositiveDefinite,
    /// More modes asked than the model has degrees of freedom.
    #[error("{asked} modes asked but the beam model has {dofs} degrees of freedom")]
    TooManyModes {
        /// Modes requested.
        asked: usize,
        /// Degrees of freedom available.
        dofs: usize,
    },
}

/// Hermite cubic shape functions and their first and second derivatives with respect to s
/// at s = ξ h on an element of length h: returns (N, dN/ds, d²N/ds²) for the dofs
/// (w_a, w′_a, w_b, w′_b).
#[inline]
pub fn hermite(xi: f64, h: f64) -> (Vector4<f64>, Vector4<f64>, Vector4<f64>) {
    let (x2, x3) = (xi * xi, xi * xi * xi);
    let n = Vector4::new(
        1.0 - 3.0 * x2 + 2.0 * x3,
        h * (xi - 2.0 * x2 + x3),
        3.0 * x2 - 2.0 * x3,
        h * (x3 - x2),
    );
    let d = Vector4::new(
        (-6.0 * xi + 6.0 * x2) / h,
        1.0 - 4.0 * xi + 3.0 * x2,
        (6.0 * xi - 6.0 * x2) / h,
        3.0 * x2 - 2.0 * xi,
    );
    let dd = Vector4::new(
        (-6.0 + 12.0 * xi) / (h * h),
        (-4.0 + 6.0 * xi) / h,
        (6.0 - 12.0 * xi) / (h * h),
        (-2.0 + 6.0 * xi) / h,
    );
    (n, d, dd)
}

/// Element stiffness matrix of a Hermite beam element, N/m (dofs w_a, w′_a, w_b, w′_b).
pub fn element_stiffness(ei_n_m2: f64, h: f64) -> Matrix4<f64> {
    let (h2, c) = (h * h, ei_n_m2 / (h * h * h));
    Matrix4::new(
        12.0,
        6.0 * h,
        -12.0,
        6.0 * h, //
        6.0 * h,
        4.0 * h2,
        -6.0 * h,
        2.0 * h2, //
        -12.0,
        -6.0 * h,
        12.0,
        -6.0 * h, //
        6.0 * h,
        2.0 * h2,
        -6.0 * h,
        4.0 * h2,
    ) * c
}

/// Consistent element mass matrix of a Hermite beam element, kg (dofs w_a, w′_a, w_b, w′_b).
pub fn element_mass(rho_a_kg_per_m: f64, h: f64) -> Matrix4<f64> {
    let (h2, c) = (h * h, rho_a_kg_per_m * h / 420.0);
    Matrix4::new(
        156.0,
        22.0 * h,
        54.0,
        -13.0 * h, //
        22.0 * h,
        4.0 * h2,
        13.0 * h,
        -3.0 * h2, //
        54.0,
        13.0 * h,
        156.0,
        -22.0 * h, //
        -13.0 * h,
        -3.0 * h2,
        -22.0 * h,
        4.0 * h2,
    ) * c
}

/// 4-point Gauss–Legendre abscissae on [0, 1] and weights (sum 1): exact for polynomials of
/// degree ≤ 7, so for every product of two Hermite cubics times a linear factor.
pub const GAUSS4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
    (0.330_009_478_207_571_87, 0.326_072_577_431_273_07),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
];

/// One element of a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Element {
    /// Abscissa of its first node, m.
    pub x0_m: f64,
    /// Length, m.
    pub h_m: f64,
    /// Bending stiffness, N·m².
    pub ei_n_m2: f64,
    /// Mass per unit length, kg/m.
    pub rho_a_kg_per_m: f64,
}

/// A mesh of Hermite elements along [0, L]: node i sits at `nodes_x[i]`, element e joins
/// nodes e and e + 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Elements in order from x = 0.
    pub elements: Vec<Element>,
    /// Node abscissae, m (elements + 1 of them).
    pub nodes_x: Vec<f64>,
}

impl Mesh {
    /// Cuts every segment into `elements_per_segment` equal elements. Errors name the
    /// segment and property that is not finite and positive.
    pub fn new(segments: &[BeamSegment], elements_per_segment: usize) -> Result<Mesh, BeamError> {
        if segments.is_empty() {
            return Err(BeamError::Invalid {
                what: "segment count".into(),
                value: 0.0,
                why: "at least one segment is needed",
            });
        }
        if elements_per_segment == 0 {
            return Err(BeamError::Invalid {
                what: "elements per segment".into(),
                value: 0.0,
                why: "at least one element per segment is needed",
            });
        }
        let mut elements = Vec::new();
        let mut nodes_x = vec![0.0];
        let mut x = 0.0;
        for (i, s) in segments.iter().enumerate() {
            for (name, v) in [
                ("length_m", s.length_m),
                ("ei_n_m2", s.ei_n_m2),
                ("rho_a_kg_per_m", s.rho_a_kg_per_m),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(BeamError::Invalid {
                        what: format!("segment {i} {name}"),
                        value: v,
                        why: "must be finite and > 0",
                    });
                }
            }
            let h = s.length_m / elements_per_segment as f64;
            for k in 0..elements_per_segment {
                elements.push(Element {
                    x0_m: x + k as f64 * h,
                    h_m: h,
                    ei_n_m2: s.ei_n_m2,
                    rho_a_kg_per_m: s.rho_a_kg_per_m,
                });
                nodes_x.push(if k + 1 == elements_per_segment {
                    x + s.length_m
                } else {
                    x + (k + 1) as f64 * h
                });
            }
            x += s.length_m;
        }
        Ok(Mesh { elements, nodes_x })
    }

    /// Total length, m.
    pub fn length_m(&self) -> f64 {
        *self.nodes_x.last().expect("a mesh has nodes")
    }

    /// The element containing abscissa x (clamped to [0, L]) and the local ξ ∈ [0, 1].
    pub fn locate(&self, x: f64) -> (usize, f64) {
        let x = x.clamp(0.0, self.length_m());
        // partition_point: first node strictly beyond x; the element before it holds x.
        let i = self.nodes_x.partition_point(|&n| n <= x);
        let e = i.saturating_sub(1).min(self.elements.len() - 1);
        let el = &self.elements[e];
        (e, ((x - el.x0_m) / el.h_m).clamp(0.0, 1.0))
    }

    /// Total mass of the beam, kg.
    pub fn mass_kg(&self) -> f64 {
        self.elements.iter().map(|e| e.rho_a_kg_per_m * e.h_m).sum()
    }

    /// (w, w′, w″) at x from nodal values `nodal` = [w_0, w′_0, w_1, w′_1, …].
    pub fn interpolate(&self, nodal: &[f64], x: f64) -> (f64, f64, f64) {
        let (e, xi) = self.locate(x);
        let h = self.elements[e].h_m;
        let (n, d, dd) = hermite(xi, h);
        let q = Vector4::new(
            nodal[2 * e],
            nodal[2 * e + 1],
            nodal[2 * e + 2],
            nodal[2 * e + 3],
        );
        (n.dot(&q), d.dot(&q), dd.dot(&q))
    }
}

fn check_mass(i: usize, p: &PointMass, length: f64) -> Result<(), BeamError> {
    let tol = 1e-12 * length.max(1.0);
    if !(p.x_m.is_finite() && p.x_m >= -tol && p.x_m <= length + tol) {
        return Err(BeamError::Invalid {
            what: format!("point mass {i} x_m"),
            value: p.x_m,
            why: "must lie on the beam (0 ≤ x ≤ L)",
        });
    }
    for (name, v) in [("mass_kg", p.mass_kg), ("inertia_kg_m2", p.inertia_kg_m2)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(BeamError::Invalid {
                what: format!("point mass {i} {name}"),
                value: v,
                why: "must be finite and ≥ 0",
            });
        }
    }
    Ok(())
}

/// A planar Euler–Bernoulli beam discretized with Hermite elements, with point masses and a
/// left-end condition: its constrained mass and stiffness matrices and modal analysis.
///
/// Coordinates ("dofs") of the matrices: for [`LeftEnd::Hub`] the hub angle θ first, then the
/// nodal (w, w′) of nodes 1..=N (node 0 clamped in the hub frame); for `Clamped` nodes 1..=N;
/// for `Pinned` w′_0 then nodes 1..=N; for `Free` every node.
#[derive(Debug, Clone)]
pub struct BeamFe {
    mesh: Mesh,
    left: LeftEnd,
    masses: Vec<PointMass>,
    /// Index into the full nodal vector [w_0, w′_0, …] of each non-hub dof.
    nodal_dofs: Vec<usize>,
    m: DMatrix<f64>,
    k: DMatrix<f64>,
}

impl BeamFe {
    /// Builds the beam from its segments (each cut into `elements_per_segment` elements), the
    /// left-end condition and point masses anywhere on the beam.
    pub fn new(
        segments: &[BeamSegment],
        elements_per_segment: usize,
        left: LeftEnd,
        masses: &[PointMass],
    ) -> Result<BeamFe, BeamError> {
        let mesh = Mesh::new(segments, elements_per_segment)?;
        let length = mesh.length_m();
        for (i, p) in masses.iter().enumerate() {
            check_mass(i, p, length)?;
        }
        if let LeftEnd::Hub { inertia_kg_m2 } = left
            && !(inertia_kg_m2.is_finite() && inertia_kg_m2 >= 0.0)
        {
            return Err(BeamError::Invalid {
                what: "hub inertia_kg_m2".into(),
                value: inertia_kg_m2,
                why: "must be finite and ≥ 0",
            });
        }
        let nn = 2 * mesh.nodes_x.len();
        // Full matrices over [θ_hub?, nodal...]; `off` = 1 with a hub.
        let hub = matches!(left, LeftEnd::Hub { .. });
        let off = usize::from(hub);
        let nf = nn + off;
        let mut m = DMatrix::<f64>::zeros(nf, nf);
        let mut k = DMatrix::<f64>::zeros(nf, nf);
        for (e, el) in mesh.elements.iter().enumerate() {
            let me = element_mass(el.rho_a_kg_per_m, el.h_m);
            let ke = element_stiffness(el.ei_n_m2, el.h_m);
            let b = off + 2 * e;
            for a in 0..4 {
                for c in 0..4 {
                    m[(b + a, b + c)] += me[(a, c)];
                    k[(b + a, b + c)] += ke[(a, c)];
                }
            }
            if hub {
                // ∫ ρA x² ds and ∫ ρA x N ds by Gauss quadrature (exact: degree ≤ 5).
                for &(xi, wq) in &GAUSS4 {
                    let x = el.x0_m + xi * el.h_m;
                    let w = wq * el.h_m * el.rho_a_kg_per_m;
                    let (n, _, _) = hermite(xi, el.h_m);
                    m[(0, 0)] += w * x * x;
                    for a in 0..4 {
                        m[(0, b + a)] += w * x * n[a];
                        m[(b + a, 0)] += w * x * n[a];
                    }
                }
            }
        }
        for p in masses {
            let (e, xi) = mesh.locate(p.x_m);
            let (n, d, _) = hermite(xi, mesh.elements[e].h_m);
            let b = off + 2 * e;
            for a in 0..4 {
                for c in 0..4 {
                    m[(b + a, b + c)] += p.mass_kg * n[a] * n[c] + p.inertia_kg_m2 * d[a] * d[c];
                }
            }
            if hub {
                m[(0, 0)] += p.mass_kg * p.x_m * p.x_m + p.inertia_kg_m2;
                for a in 0..4 {
                    let c = p.mass_kg * p.x_m * n[a] + p.inertia_kg_m2 * d[a];
                    m[(0, b + a)] += c;
                    m[(b + a, 0)] += c;
                }
            }
        }
        if let LeftEnd::Hub { inertia_kg_m2 } = left {
            m[(0, 0)] += inertia_kg_m2;
        }
        let first_free = match left {
            LeftEnd::Clamped | LeftEnd::Hub { .. } => 2,
            LeftEnd::Pinned => 1,
            LeftEnd::Free => 0,
        };
        let nodal_dofs: Vec<usize> = (first_free..nn).collect();
        let keep: Vec<usize> = (0..off)
            .chain(nodal_dofs.iter().map(|&i| i + off))
            .collect();
        let m = m.select_rows(&keep).select_columns(&keep);
        let k = k.select_rows(&keep).select_columns(&keep);
        Ok(BeamFe {
            mesh,
            left,
            masses: masses.to_vec(),
            nodal_dofs,
            m,
            k,
        })
    }

    /// A uniform beam of `elements` equal elements.
    pub fn uniform(
        length_m: f64,
        ei_n_m2: f64,
        rho_a_kg_per_m: f64,
        elements: usize,
        left: LeftEnd,
        masses: &[PointMass],
    ) -> Result<BeamFe, BeamError> {
        BeamFe::new(
            &[BeamSegment {
                length_m,
                ei_n_m2,
                rho_a_kg_per_m,
            }],
            elements,
            left,
            masses,
        )
    }

    /// The mesh (elements and node abscissae).
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The left-end condition.
    pub fn left_end(&self) -> LeftEnd {
        self.left
    }

    /// The point masses.
    pub fn point_masses(&self) -> &[PointMass] {
        &self.masses
    }

    /// Number of degrees of freedom after the boundary conditions.
    pub fn dofs(&self) -> usize {
        self.m.nrows()
    }

    /// Constrained mass matrix, in the dof order of [`BeamFe`] (kg, kg·m, kg·m²).
    pub fn mass_matrix(&self) -> &DMatrix<f64> {
        &self.m
    }

    /// Constrained stiffness matrix, in the dof order of [`BeamFe`] (N/m, N, N·m).
    pub fn stiffness_matrix(&self) -> &DMatrix<f64> {
        &self.k
    }

    /// The lowest `count` modes (frequencies ascending, mass-normalized shapes). Rigid-body
    /// modes (free end, hub) come first with ω ≈ 0 (negative round-off eigenvalues read as 0).
    pub fn modes(&self, count: usize) -> Result<Modes, BeamError> {
        if count > self.dofs() {
            return Err(BeamError::TooManyModes {
                asked: count,
                dofs: self.dofs(),
            });
        }
        let (lambda, phi) = generalized_symmetric_eigen(&self.m, &self.k)?;
        let hub = matches!(self.left, LeftEnd::Hub { .. });
        let off = usize::from(hub);
        let nn = 2 * self.mesh.nodes_x.len();
        let mut modes = Modes {
            omega_rad_s: Vec::with_capacity(count),
            freq_hz: Vec::with_capacity(count),
            shapes: Vec::with_capacity(count),
        };
        for j in 0..count {
            let om = lambda[j].max(0.0).sqrt();
            modes.omega_rad_s.push(om);
            modes.freq_hz.push(om / (2.0 * std::f64::consts::PI));
            let mut nodal = vec![0.0; nn];
            for (r, &i) in self.nodal_dofs.iter().enumerate() {
                nodal[i] = phi[(off + r, j)];
            }
            modes.shapes.push(ModeShape {
                mesh: self.mesh.clone(),
                hub_rotation_rad: if hub { phi[(0, j)] } else { 0.0 },
                nodal,
                dofs: phi.column(j).iter().copied().collect(),
            });
        }
        Ok(modes)
    }
}

/// Solves K φ = λ M φ for symmetric K and symmetric positive definite M by Cholesky
/// reduction (nalgebra `Cholesky` + `SymmetricEigen`). Returns the eigenvalues ascending and
/// the M-orthonormal eigenvectors as columns (φᵀ M φ = I).
pub fn generalized_symmetric_eigen(
    m: &DMatrix<f64>,
    k: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>), BeamError> {
    let n = m.nrows();
    let chol = m
        .clone()
        .cholesky()
        .ok_or(BeamError::MassNotPositiveDefinite)?;
    let l = chol.l();
    // A = L⁻¹ K L⁻ᵀ: X = L⁻¹ K, then A = (L⁻¹ Xᵀ)ᵀ (K symmetric).
    let x = l
        .solve_lower_triangular(k)
        .ok_or(BeamError::MassNotPositiveDefinite)?;
    let a = l
        .solve_lower_triangular(&x.transpose())
        .ok_or(BeamError::MassNotPositiveDefinite)?;
    let a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let lt = l.transpose();
    let mut phi = DMatrix::<f64>::zeros(n, n);
    let mut lambda = Vec::with_capacity(n);
    for (c, &i) in order.iter().enumerate() {
        lambda.push(eig.eigenvalues[i]);
        let y: DVector<f64> = eig.eigenvectors.column(i).into_owned();
        let v = lt
            .solve_upper_triangular(&y)
            .ok_or(BeamError::MassNotPositiveDefinite)?;
        phi.set_column(c, &v);
    }
    Ok((lambda, phi))
}

/// Natural frequencies and mass-normalized mode shapes of a [`BeamFe`].
#[derive(Debug, Clone)]
pub struct Modes {
    /// Natural angular frequencies ω, rad/s, ascending.
    pub omega_rad_s: Vec<f64>,
    /// Natural frequencies f = ω/2π, Hz.
    pub freq_hz: Vec<f64>,
    /// Mode shapes, mass-normalized: φᵀ M φ = 1.
    pub shapes: Vec<ModeShape>,
}

/// One mode shape, evaluable anywhere along the beam by Hermite interpolation.
#[derive(Debug, Clone)]
pub struct ModeShape {
    mesh: Mesh,
    /// Hub rotation of the mode, rad (0 unless the left end is a hub).
    pub hub_rotation_rad: f64,
    /// Elastic nodal values [w_0, w′_0, w_1, w′_1, …] in the beam (hub) frame, m and rad
    /// (constrained values are 0).
    pub nodal: Vec<f64>,
    /// The eigenvector in the dof order of [`BeamFe`].
    pub dofs: Vec<f64>,
}

impl ModeShape {
    /// Transverse displacement u(x) = x θ + w(x), m (θ the hub rotation, 0 without a hub).
    pub fn w(&self, x_m: f64) -> f64 {
        x_m * self.hub_rotation_rad + self.elastic_w(x_m)
    }

    /// Slope u′(x) = θ + w′(x), rad.
    pub fn slope(&self, x_m: f64) -> f64 {
        self.hub_rotation_rad + self.mesh.interpolate(&self.nodal, x_m).1
    }

    /// Curvature u″(x) = w″(x), 1/m (piecewise linear along each element).
    pub fn curvature(&self, x_m: f64) -> f64 {
        self.mesh.interpolate(&self.nodal, x_m).2
    }

    /// Elastic deflection w(x) in the hub frame, m (equal to [`ModeShape::w`] without a hub).
    pub fn elastic_w(&self, x_m: f64) -> f64 {
        self.mesh.interpolate(&self.nodal, x_m).0
    }

    /// Elastic slope w′(x) in the hub frame, rad.
    pub fn elastic_slope(&self, x_m: f64) -> f64 {
        self.mesh.interpolate(&self.nodal, x_m).1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The typed-in element matrices equal ∫ ρA NᵀN ds and ∫ EI N″ᵀN″ ds by Gauss quadrature
    /// of the shape functions (an independent path through [`hermite`]).
    #[test]
    fn element_matrices_match_quadrature_of_the_shape_functions() {
        let (h, ei, ra) = (0.13, 2.7, 0.9);
        let (mut mq, mut kq) = (Matrix4::<f64>::zeros(), Matrix4::<f64>::zeros());
        for &(xi, w) in &GAUSS4 {
            let (n, _, dd) = hermite(xi, h);
            mq += n * n.transpose() * (w * h * ra);
            kq += dd * dd.transpose() * (w * h * ei);
        }
        assert!((mq - element_mass(ra, h)).abs().max() < 1e-15);
        assert!((kq - element_stiffness(ei, h)).abs().max() < 1e-10 * kq.abs().max());
        // Derivatives of the shape functions by central differences.
        let (xi, e) = (0.37, 1e-6);
        let (_, d, dd) = hermite(xi, h);
        let (np, dp, _) = hermite(xi + e, h);
        let (nm, dm, _) = hermite(xi - e, h);
        assert!(((np - nm) / (2.0 * e * h) - d).abs().max() < 1e-8);
        assert!(((dp - dm) / (2.0 * e * h) - dd).abs().max() < 1e-6);
    }
}
