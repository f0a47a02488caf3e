//! Packing of the general (non-planar) chain path of the kernels (`shaders/25_chain3d.wgsl`):
//! the extended kinematic tree of the plant ([`crate::dynamics::tree::Tree`], with the `full`
//! coupling's rotor bodies), the constant part of M of the compiled model's tree path, and the
//! nominal model's forward kinematics of the tip (3-D, base frame).

use crate::dynamics::RotorCoupling;
use crate::dynamics::tree::{Tree, TreeBody};
use crate::model::JointKind;
use crate::scenario::Scenario;

/// The plant's tree and the constant part of its mass matrix (row-major n_x × n_x, kg·m²), as
/// [`crate::dynamics::compiled::CompiledModel`] evaluates a non-planar model.
pub(super) struct TreePack {
    pub(super) bodies: Vec<TreeBody>,
    pub(super) mass_const: Vec<f64>,
}

/// The tree path of `sc`'s plant: its own tree when the plant is not planar; with `force`, the
/// tree a non-planar model of the same joints would get (the planar-vs-general cross-check on
/// the device); `None` for the planar path (and for the `thesis` coupling, which has no tree
/// form: `CompiledModel::new` refuses it for non-planar models).
pub(super) fn tree_of(sc: &Scenario, force: bool) -> Option<TreePack> {
    let plant = &sc.plant;
    let planar = plant.planar_fast().is_some()
        && crate::dynamics::compiled::planar_params(&sc.model).is_ok();
    if planar && !force {
        return None;
    }
    if let Some(t) = plant.tree() {
        return Some(TreePack {
            bodies: t.bodies.clone(),
            mass_const: plant.mass_const().to_vec(),
        });
    }
    // A planar plant through the general path: CompiledModel::new's tree branch.
    let variant = plant.variant();
    if variant == RotorCoupling::Thesis {
        return None;
    }
    let model = plant.model();
    let tree = Tree::new(model, variant == RotorCoupling::Full);
    let lay = plant.layout();
    let nx = lay.n_x;
    let mut mass_const = vec![0.0; nx * nx];
    if variant == RotorCoupling::Reduced {
        for (i, j) in model.joints.iter().enumerate() {
            if let Some(r) = j.rotor
                && r.inertia > 0.0
            {
                let dof = lay.joints[i].actuated;
                mass_const[dof * nx + dof] += r.inertia;
            }
        }
    }
    Some(TreePack {
        bodies: tree.bodies,
        mass_const,
    })
}

/// Number of tree bodies the kernel is sized for (1 on the planar path, unused there).
pub(super) fn n_bodies(t: Option<&TreePack>) -> usize {
    t.map_or(1, |t| t.bodies.len().max(1))
}

/// The parameter-block entries of the general path (allocated on both paths: the kernel
/// names them either way).
pub(super) fn offsets(nb: usize, n: usize) -> [(&'static str, usize); 12] {
    [
        ("O_TB_OROT", 9 * nb),
        ("O_TB_OPOS", 3 * nb),
        ("O_TB_AXIS", 3 * nb),
        ("O_TB_MASS", nb),
        ("O_TB_H", 3 * nb),
        ("O_TB_IO", 9 * nb),
        ("O_TB_SCALE", nb),
        ("O_TB_G", 3),
        ("O_FK3_OROT", 9 * n),
        ("O_FK3_OPOS", 3 * n),
        ("O_FK3_AXIS", 3 * n),
        ("O_FK3_TIP", 3),
    ]
}

fn kind_code(k: JointKind) -> u32 {
    match k {
        JointKind::Revolute => 0,
        JointKind::Prismatic => 1,
    }
}

/// The inputs of the general path's header lines (TREE, NB and the structure arrays).
pub(super) fn header_key(sc: &Scenario, t: Option<&TreePack>) -> TreeKey {
    let (parent, coord, kind): (Vec<u32>, Vec<u32>, Vec<u32>) = match t {
        Some(t) => (
            t.bodies
                .iter()
                .map(|b| b.parent.map_or(u32::MAX, |p| p as u32))
                .collect(),
            t.bodies.iter().map(|b| b.coord as u32).collect(),
            t.bodies.iter().map(|b| kind_code(b.kind)).collect(),
        ),
        None => (vec![u32::MAX], vec![0], vec![0]),
    };
    TreeKey {
        tree: t.is_some(),
        nb: n_bodies(t),
        parent,
        coord,
        kind,
        fk_parent: sc
            .model
            .joints
            .iter()
            .map(|j| j.parent.map_or(u32::MAX, |p| p as u32))
            .collect(),
        fk_kind: sc.model.joints.iter().map(|j| kind_code(j.kind)).collect(),
    }
}

/// What the general path's part of the kernel header is made of ([`header`] is a function of
/// it alone): the body tree and the kinematic chain's parents and joint kinds.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub(super) struct TreeKey {
    tree: bool,
    nb: usize,
    parent: Vec<u32>,
    coord: Vec<u32>,
    kind: Vec<u32>,
    fk_parent: Vec<u32>,
    fk_kind: Vec<u32>,
}

impl TreeKey {
    /// Whether the kernel takes the general (3-D tree) path.
    pub(super) fn tree(&self) -> bool {
        self.tree
    }
}

/// The general path's WGSL constants of `k` ([`header_key`]), appended to `h`.
pub(super) fn header(k: &TreeKey, h: &mut super::header::Header) {
    let nb = k.nb;
    h.bool("TREE", k.tree);
    h.u32("NB", nb);
    h.arr_u32("TB_PARENT", nb, &k.parent);
    h.arr_u32("TB_COORD", nb, &k.coord);
    h.arr_u32("TB_KIND", nb, &k.kind);
    let n = k.fk_parent.len();
    h.arr_u32("FK_PARENT", n, &k.fk_parent);
    h.arr_u32("FK_KIND", n, &k.fk_kind);
}

/// Row-major entries of a 3 × 3 matrix.
fn rows(m: &nalgebra::Matrix3<f64>) -> [f64; 9] {
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ]
}

/// Writes the general path's parameters (`put(name, values)` at the named offsets): the
/// tree bodies, gravity, and the nominal tip kinematics.
pub(super) fn put_params(sc: &Scenario, t: &TreePack, mut put: impl FnMut(&str, &[f64])) {
    let mut v = |name: &str, f: &dyn Fn(&TreeBody) -> Vec<f64>| {
        let vals: Vec<f64> = t.bodies.iter().flat_map(f).collect();
        put(name, &vals);
    };
    v("O_TB_OROT", &|b| rows(&b.origin.rot).to_vec());
    v("O_TB_OPOS", &|b| b.origin.pos.as_slice().to_vec());
    v("O_TB_AXIS", &|b| b.axis.as_slice().to_vec());
    v("O_TB_MASS", &|b| vec![b.inertia.mass]);
    v("O_TB_H", &|b| b.inertia.h.as_slice().to_vec());
    v("O_TB_IO", &|b| rows(&b.inertia.i_o).to_vec());
    v("O_TB_SCALE", &|b| vec![b.scale]);
    put("O_TB_G", sc.plant.gravity().as_slice());
    let joints = &sc.model.joints;
    let rot: Vec<f64> = joints
        .iter()
        .flat_map(|j| rows(j.origin.rotation.to_rotation_matrix().matrix()))
        .collect();
    put("O_FK3_OROT", &rot);
    let pos: Vec<f64> = joints
        .iter()
        .flat_map(|j| j.origin.translation.vector.as_slice().to_vec())
        .collect();
    put("O_FK3_OPOS", &pos);
    let axis: Vec<f64> = joints
        .iter()
        .flat_map(|j| j.axis.into_inner().as_slice().to_vec())
        .collect();
    put("O_FK3_AXIS", &axis);
    let f = &sc.model.frames[sc.tip_frame];
    put("O_FK3_TIP", f.offset.translation.vector.as_slice());
}
