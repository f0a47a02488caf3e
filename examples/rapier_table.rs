//! A rapier world with the TRLFJ on a table pushing a free box, driven by flexarm's composite
//! controller through the embedding API (`ArmDriver`). Headless: prints the tracking metrics
//! and the box's displacement, writes `out/rapier_table/*.png`.
//!
//! ```sh
//! cargo run --release --example rapier_table
//! ```

use flexarm::control::Controller;
use flexarm::control::compensate::{Compensator, LugrePd, MapVelocity};
use flexarm::control::model_based::{CompositeController, LinkPid, SlowModel};
use flexarm::control::pid::GainUnits;
use flexarm::control::trajectory::{PolyOrder, Polynomial, Reference, Sample};
use flexarm::dynamics::RotorCoupling;
use flexarm::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use flexarm::rapier::{ArmDriver, Real, engine::prelude::*, to_f64};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = flexarm::model::urdf::load_file(&root.join("urdf/trlfj.urdf"))?;

    // --- an ordinary rapier world: a table and a free box on it, gravity along −z ----------
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    // 5 kHz: the thesis motor PD (K_d = 40 N·m·s/rad on 0.011 kg·m²) needs K_d Δt / J < 2 with
    // exact velocities.
    let dt = 2e-4;
    world.integration_parameters.dt = dt as Real;
    let table = world.bodies.insert(RigidBodyBuilder::fixed().build());
    world.colliders.insert_with_parent(
        ColliderBuilder::cuboid(1.0, 1.0, 0.05)
            .translation(Vector::new(0.0, 0.0, -0.05))
            .build(),
        table,
        &mut world.bodies,
    );
    let box_start = Vector::new(0.31, 0.17, 0.03);
    let cube = world
        .bodies
        .insert(RigidBodyBuilder::dynamic().translation(box_start).build());
    world.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.03, 0.03, 0.03)
            .density(200.0)
            .friction(0.3)
            .build(),
        cube,
        &mut world.bodies,
    );

    // --- the dozen lines a rapier user adds: the arm 4 cm above the table ------------------
    let base = flexarm::nalgebra::Isometry3::translation(0.0, 0.0, 0.04);
    let mut arm = ArmDriver::insert(
        &model,
        &base,
        &mut world.bodies,
        &mut world.multibody_joints,
    )?;
    // The URDF's <collision> capsules (2 cm along each link), massless, not colliding with
    // each other (they overlap at the elbow), so the links can touch the box.
    arm.arm
        .insert_colliders(&model, &mut world.colliders, &mut world.bodies);

    // --- flexarm's composite controller with LuGre-PD compensation -------------------------
    let slow = SlowModel::new(&model, RotorCoupling::Full)?;
    let pid = vec![
        LinkPid {
            kp: 300.0,
            kd: 40.0,
            ki: 1.0,
        },
        LinkPid {
            kp: 60.0,
            kd: 5.0,
            ki: 1.0,
        },
    ];
    let fast = CompositeController::default_fast_gains(&slow, &[0.0, 0.0], 1.0, 0.7);
    let refs = [
        Polynomial::new(PolyOrder::Ninth, 0.0, 1.0, 0.0, 3.0)?,
        Polynomial::new(PolyOrder::Ninth, 0.0, 0.6, 0.0, 3.0)?,
    ];
    let at = |t: f64| -> Vec<Sample> { refs.iter().map(|r| r.sample(t)).collect() };
    let checks: Vec<(f64, Vec<Sample>)> = (0..=10)
        .map(|i| (0.3 * i as f64, at(0.3 * i as f64)))
        .collect();
    let ctl = Controller::Composite(
        CompositeController::new(slow, pid, GainUnits::UnitInertia, fast, &checks)?
            .with_compensator(Compensator::LugrePd(LugrePd {
                map: model.joints.iter().map(|j| j.friction).collect(),
                gains: vec![[500.0, 40.0], [15.0, 8.0]],
                velocity: MapVelocity::Desired,
            })),
    );
    let mut cst = ctl.initial_state(false, 4.0); // the controller's per-run state
    let mut tau = vec![0.0; model.n_links()];

    // --- the loop: controller → ArmDriver → rapier step -------------------------------------
    let tip = model.frame_index("tip").expect("tip link");
    let (mut t, t_end) = (0.0, 4.0);
    let (mut ts, mut err_mm, mut q1, mut q1d, mut box_x) = (vec![], vec![], vec![], vec![], vec![]);
    let mut max_tip: f64 = 0.0;
    while t < t_end {
        let m = arm.measurement(&world.multibody_joints, t);
        let des = at(t);
        ctl.update(&mut cst, &m, &des, &mut tau);
        arm.set_torques(&tau);
        arm.pre_step(
            &mut world.bodies,
            &mut world.multibody_joints,
            &world.integration_parameters,
        );
        world.step();
        arm.post_step(
            &mut world.bodies,
            &mut world.multibody_joints,
            &world.integration_parameters,
        );
        t += dt;
        let qd: Vec<f64> = des.iter().map(|s| s.pos).collect();
        let e = (model.frame_position(&m.q_link, tip) - model.frame_position(&qd, tip)).norm();
        max_tip = max_tip.max(e);
        ts.push(t);
        err_mm.push(e * 1e3);
        q1.push(m.q_link[0]);
        q1d.push(qd[0]);
        box_x.push(to_f64((world.bodies[cube].translation() - box_start).length()) * 1e3);
    }
    let moved = *box_x.last().unwrap_or(&0.0);
    println!(
        "TRLFJ on a table (rapier, {} bytes per real), composite + LuGre-PD, 4 s at Δt = {dt} s",
        std::mem::size_of::<Real>()
    );
    println!(
        "  max tip error {:.3} mm, final tip error {:.3} mm",
        max_tip * 1e3,
        err_mm.last().unwrap_or(&0.0)
    );
    println!("  the box was pushed {moved:.1} mm");
    let dir = root.join("out/rapier_table");
    std::fs::create_dir_all(&dir)?;
    let fig = Figure {
        title: "TRLFJ pushing a box in rapier (composite controller)".into(),
        panels: vec![
            Panel {
                title: "shoulder".into(),
                x_label: "t [s]".into(),
                y_label: "angle [rad]".into(),
                series: vec![
                    Series {
                        label: "link".into(),
                        x: &ts,
                        y: &q1,
                        style: LineStyle::Solid,
                    },
                    Series {
                        label: "desired".into(),
                        x: &ts,
                        y: &q1d,
                        style: LineStyle::Dashed,
                    },
                ],
                equal_aspect: false,
            },
            Panel {
                title: "tip error and box displacement".into(),
                x_label: "t [s]".into(),
                y_label: "[mm]".into(),
                series: vec![
                    Series {
                        label: "tip error".into(),
                        x: &ts,
                        y: &err_mm,
                        style: LineStyle::Solid,
                    },
                    Series {
                        label: "box displacement".into(),
                        x: &ts,
                        y: &box_x,
                        style: LineStyle::Solid,
                    },
                ],
                equal_aspect: false,
            },
        ],
        columns: 2,
        panel_size: (640, 420),
    };
    let p = dir.join("rapier_table.png");
    write_png(&p, &fig)?;
    println!("wrote {}", p.display());
    Ok(())
}
