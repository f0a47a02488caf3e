//! A small copy of the shipped piezo sweep (`scenarios/sweep_piezo.toml`) for the tests.

use std::path::{Path, PathBuf};

/// Writes `dir/name`: the shipped piezo sweep on an `elements`-element mesh, positions
/// x_p/l_b ≤ `x_max`, `gains` gains over the shipped range, `delays` delays from 0 to 1.6 ms
/// and transients of `duration_s`, with the FLP file's path made absolute.
pub fn write_small_piezo_sweep(
    dir: &Path,
    name: &str,
    elements: usize,
    x_max: f64,
    gains: usize,
    delays: usize,
    duration_s: f64,
) -> PathBuf {
    let root = env!("CARGO_MANIFEST_DIR");
    // The mesh nodes k/elements ≤ x_max whose 0.1 l_b patch fits.
    let patch = (0.1 * elements as f64).round() as usize;
    let k_max = ((x_max * elements as f64 + 1e-9).floor() as usize).min(elements - patch);
    let text = std::fs::read_to_string(format!("{root}/scenarios/sweep_piezo.toml"))
        .unwrap()
        .replace(
            "flp_file = \"flp_beam.toml\"",
            &format!("flp_file = \"{root}/scenarios/flp_beam.toml\""),
        )
        .replace("elements = 110 ", &format!("elements = {elements} "))
        .replace("duration_s = 2.0", &format!("duration_s = {duration_s:?}"))
        .replace(
            "linspace = [0.0, 0.9, 100]",
            &format!(
                "linspace = [0.0, {:?}, {}]",
                k_max as f64 / elements as f64,
                k_max + 1
            ),
        )
        .replace("3.0e6, 100]", &format!("3.0e6, {gains}]"))
        .replace("1.8e-3, 10]", &format!("1.6e-3, {delays}]"));
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
