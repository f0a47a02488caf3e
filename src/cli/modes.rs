//! `flexarm modes <urdf>`: natural frequencies of a flexible-link arm (each link clamped,
//! clamped with its end load, on a free hub, and the whole linearized arm beside its FE
//! model) and a PNG of the assumed mode shapes.

use crate::dynamics::RotorCoupling;
use crate::dynamics::flexible::{mode_shapes, modes_report};
use crate::model::urdf;
use crate::output::plot::{Figure, LineStyle, Panel, Series, write_png};
use std::path::Path;

/// Prints the report and writes `mode_shapes.png` and `modes.json` into `out`.
pub fn run(file: &Path, out: &Path, count: usize) -> Result<(), Box<dyn std::error::Error>> {
    let model = urdf::load_file(file)?;
    if !model.has_flexible_links() {
        return Err(format!(
            "{}: robot '{}' has no <flexarm:flexible_link>",
            file.display(),
            model.name
        )
        .into());
    }
    let rep = modes_report(&model, RotorCoupling::Thesis, count)
        .map_err(|e| format!("{}: {e}", file.display()))?;
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|f| format!("{f:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "{} ({}): natural frequencies, Hz",
        model.name,
        file.display()
    );
    for l in &rep.links {
        println!("link {} (assumed modes: {})", l.link, l.shapes);
        println!("  clamped-free:               {}", fmt(&l.clamped_free_hz));
        println!(
            "  clamped, end load {:.4} kg, {:.4e} kg·m²: {}",
            l.end_load.0,
            l.end_load.1,
            fmt(&l.clamped_end_load_hz)
        );
        println!("  free hub, same end load (FE): {}", fmt(&l.free_hub_hz));
    }
    println!(
        "whole arm linearized at rest (assumed modes, thesis rotors): {}",
        fmt(&rep.arm_hz)
    );
    if let Some(fe) = &rep.arm_fe_hz {
        println!(
            "whole arm linearized at rest (FE, 10 elements/link):        {}",
            fmt(fe)
        );
    }
    std::fs::create_dir_all(out)?;
    let json = out.join("modes.json");
    std::fs::write(&json, serde_json::to_string_pretty(&rep)? + "\n")?;
    // Mode shapes φ_j(x) of every flexible link.
    let mut data: Vec<(String, Vec<f64>, Vec<Vec<f64>>)> = Vec::new();
    for i in 0..model.n_links() {
        let Some(f) = model.flexible_link(i) else {
            continue;
        };
        let shapes = mode_shapes(&model, i)?;
        let xs: Vec<f64> = (0..=200).map(|k| f.length * k as f64 / 200.0).collect();
        let ys = shapes
            .iter()
            .map(|s| xs.iter().map(|&x| s.eval(x).0).collect())
            .collect();
        data.push((model.bodies[i].link.clone(), xs, ys));
    }
    let panels = data
        .iter()
        .map(|(name, xs, ys)| Panel {
            title: format!("link {name}: assumed mode shapes"),
            x_label: "x [m]".into(),
            y_label: "φ(x)".into(),
            series: ys
                .iter()
                .enumerate()
                .map(|(j, y)| Series {
                    label: format!("mode {}", j + 1),
                    x: xs,
                    y,
                    style: LineStyle::Solid,
                })
                .collect(),
            equal_aspect: false,
        })
        .collect::<Vec<_>>();
    let n = panels.len();
    let png = out.join("mode_shapes.png");
    write_png(
        &png,
        &Figure {
            title: format!("{} — mode shapes", model.name),
            panels,
            columns: n.min(2),
            panel_size: (640, 420),
        },
    )?;
    println!("wrote {}", json.display());
    println!("wrote {}", png.display());
    Ok(())
}
