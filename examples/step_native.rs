//! Steps the native model of the app.II TRLFJ arm by hand for 2 s under constant motor
//! torques (0.3 N·m shoulder, 0.1 N·m elbow), then runs a closed-loop scenario, and plots the
//! link angles q to `target/step_native_q.png`.
//!
//! `cargo run --release --example step_native`

use flexarm::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use flexarm::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = Model::from_urdf_file("urdf/trlfj_appII.urdf")?;
    let mut sim = Simulator::new(&model, RotorCoupling::Full, Integrator::Rk4, 1e-4)?;
    let mut s = sim.rest_state();
    let names: Vec<String> = model.joints.iter().map(|j| j.name.clone()).collect();
    let (mut t, mut q_hist) = (vec![s.t], vec![s.q().to_vec()]);
    for k in 0..20000 {
        if let StepReport::Unstable {
            t: t_s,
            joint,
            what,
        } = sim.step(&mut s, &[0.3, 0.1])
        {
            return Err(format!("unstable at t = {t_s} s, joint {joint}: {what}").into());
        }
        if (k + 1) % 10 == 0 {
            t.push(s.t);
            q_hist.push(s.q().to_vec());
        }
    }
    let (q, theta) = (s.q(), s.theta());
    println!("t = {:.3} s", s.t);
    for (j, name) in names.iter().enumerate() {
        println!(
            "{name}: q = {:.6} rad, θ = {:.6} rad, spring deflection θ − q = {:.3e} rad",
            q[j],
            theta[j],
            theta[j] - q[j]
        );
    }

    let sc = Scenario::load("scenarios/trlfj_swarm.toml")?;
    let r = sc.run()?;
    println!("\n{} ({}): stable = {}", sc.spec.name, sc.source, r.stable);
    for (k, v) in &r.metrics {
        println!("  {k} = {v:.6e}");
    }

    let cols: Vec<Vec<f64>> = (0..names.len())
        .map(|j| q_hist.iter().map(|row| row[j]).collect())
        .collect();
    let fig = Figure {
        title: "TRLFJ app.II, constant motor torques 0.3 / 0.1 N·m".into(),
        panels: vec![Panel {
            title: "link angles".into(),
            x_label: "t [s]".into(),
            y_label: "q [rad]".into(),
            series: names
                .iter()
                .zip(&cols)
                .map(|(n, y)| Series {
                    label: n.clone(),
                    x: &t,
                    y,
                    style: LineStyle::Solid,
                })
                .collect(),
            equal_aspect: false,
        }],
        columns: 1,
        panel_size: (900, 500),
    };
    std::fs::create_dir_all("target")?;
    write_png(std::path::Path::new("target/step_native_q.png"), &fig)?;
    println!("\nwrote target/step_native_q.png");
    Ok(())
}
