//! What the run plots show, checked through `plots.json` (the description written beside the
//! PNGs from the same figures): units on every axis, finite plotted ranges, crossed URDF
//! limits drawn, the divergence marked in every time plot of a diverged run, consistent
//! length units.
// Checks the PNG figures runs write: needs the `plots` feature.
#![cfg(feature = "plots")]

use flexarm::scenario::{Scenario, report, runner};
use serde_json::Value;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run_and_index(file: &str, duration: f64, tag: &str) -> (Vec<Value>, runner::RunResult) {
    let sc = Scenario::load(root().join("scenarios").join(file)).unwrap();
    let mut spec = sc.spec.clone();
    spec.simulation.duration = duration;
    let sc = sc.with_spec(spec).unwrap();
    let res = runner::run(&sc, runner::RunOptions::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("flexarm-plots-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let files = report::write_all(&dir, &res).unwrap();
    let index = dir.join(report::PLOTS_INDEX);
    assert!(files.contains(&index));
    let v: Vec<Value> = serde_json::from_str(&std::fs::read_to_string(&index).unwrap()).unwrap();
    // One entry per PNG written, each PNG present.
    let pngs: Vec<&PathBuf> = files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
        .collect();
    assert_eq!(v.len(), pngs.len(), "{pngs:?}");
    for f in &v {
        assert!(dir.join(f["file"].as_str().unwrap()).is_file());
    }
    let _ = std::fs::remove_dir_all(&dir);
    (v, res)
}

/// Every axis has a label with a unit in brackets (or a normalized quantity), every plotted
/// range is finite and non-empty, lengths are in mm, and no label uses a glyph the embedded
/// font drops (U+2032).
fn common_checks(index: &[Value]) {
    for f in index {
        let file = f["file"].as_str().unwrap();
        for p in f["panels"].as_array().unwrap() {
            for axis in ["x_label", "y_label"] {
                let l = p[axis].as_str().unwrap();
                assert!(
                    l.contains('[') && l.contains(']'),
                    "{file}: {axis} '{l}' has no unit"
                );
                assert!(!l.contains('′'), "{file}: '{l}'");
                assert!(
                    !l.contains("[m]"),
                    "{file}: '{l}': lengths are plotted in mm"
                );
            }
            for r in ["x_range", "y_range"] {
                let a = p[r][0].as_f64().expect("finite range");
                let b = p[r][1].as_f64().expect("finite range");
                assert!(a < b, "{file}: {r} {a} {b}");
            }
            let labels: Vec<&str> = p["series"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| s["label"].as_str().unwrap())
                .filter(|l| !l.is_empty())
                .collect();
            let mut d = labels.clone();
            d.sort();
            d.dedup();
            assert_eq!(
                d.len(),
                labels.len(),
                "{file}: duplicate legend entries {labels:?}"
            );
        }
    }
}

fn series<'a>(index: &'a [Value], file: &str, panel: &str) -> &'a Vec<Value> {
    index
        .iter()
        .find(|f| f["file"] == file)
        .unwrap_or_else(|| panic!("{file}"))["panels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["title"].as_str().unwrap().contains(panel))
        .unwrap_or_else(|| panic!("{file}: {panel}"))["series"]
        .as_array()
        .unwrap()
}

/// trlfj_swarm saturates the shoulder at its 20 N·m rating (README, URDF limits): torque.png
/// draws ±20 N·m and the applied torque stays inside it.
#[test]
fn a_saturated_effort_limit_is_drawn_in_the_torque_plot() {
    let (index, res) = run_and_index("trlfj_swarm.toml", 1.5, "sat");
    common_checks(&index);
    let v = res
        .summary
        .limit_violations
        .iter()
        .find(|v| v.kind == "effort" && v.joint == "shoulder")
        .expect("the shoulder demand exceeds 20 N·m within 1.5 s");
    assert!(v.saturated);
    let s = series(&index, "torque.png", "shoulder");
    let lim = s
        .iter()
        .find(|x| x["label"] == "effort limit ±20 N·m (saturated)")
        .unwrap_or_else(|| panic!("{s:?}"));
    assert_eq!(lim["y_range"][0].as_f64(), Some(-20.0));
    assert_eq!(lim["y_range"][1].as_f64(), Some(20.0));
    let applied = s.iter().find(|x| x["label"] == "motor (applied)").unwrap();
    assert!(applied["y_range"][1].as_f64().unwrap() <= 20.0 + 1e-9);
    assert!(applied["y_range"][0].as_f64().unwrap() >= -20.0 - 1e-9);
    // The elbow (5 N·m) is not crossed: no limit line, so its range is its data's.
    let e = series(&index, "torque.png", "elbow");
    assert!(
        e.iter()
            .all(|x| !x["label"].as_str().unwrap().contains("limit"))
    );
}

/// tflfj_swarm diverges (README, Flexible links): every time plot, the flexible ones
/// included, marks the divergence time.
#[test]
fn a_diverged_flexible_run_is_marked_in_every_time_plot() {
    let (index, res) = run_and_index("tflfj_swarm.toml", 3.0, "div");
    common_checks(&index);
    let t = res.summary.unstable.as_ref().expect("diverges").t;
    let label = format!("diverged (t = {t:.4} s)");
    let mut panels = 0;
    for f in &index {
        let file = f["file"].as_str().unwrap();
        for p in f["panels"].as_array().unwrap() {
            if p["x_label"] != "t [s]" {
                continue; // the tip path (x–y)
            }
            panels += 1;
            assert!(
                p["series"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|s| s["label"] == label),
                "{file}: panel '{}' has no divergence marker",
                p["title"]
            );
        }
    }
    // angles 2, error 2, torque 2, tip error 1, deflection 4, modes 2, controller 4.
    assert!(panels >= 17, "{panels}");
    let m = series(&index, "modes.png", "modal amplitudes");
    assert!(m.iter().any(|s| s["label"] == "shoulder, mode 2"), "{m:?}");
}
