//! Monte Carlo robustness of the swarm controller from Rust: 1,000 uncertain plants of the
//! TRLFJ (joint stiffness ×[0.8, 1.2], true friction level ×[0.7, 1.3] per joint, tip payload
//! 0–0.1 kg), drawn from a seeded generator, run by the batch engine, and summarized as a
//! table (per metric: mean, 95th percentile, worst) with the worst plants.
//!
//! `cargo run --release --example batch_monte_carlo [SAMPLES]`

use flexarm::prelude::*;
use rand::{Rng, SeedableRng};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = match std::env::args().nth(1) {
        Some(a) => a
            .parse()
            .map_err(|e| format!("SAMPLES = '{a}': not a count ({e})"))?,
        None => 1000,
    };
    let base = BaseScenario::load(std::path::Path::new(
        "scenarios/trlfj_swarm_robust_base.toml",
    ))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
    let mut draw =
        |lo: f64, hi: f64| -> Vec<f64> { (0..n).map(|_| rng.random_range(lo..hi)).collect() };
    // Stiffness overrides are absolute (N·m/rad): the nominal URDF value times the factor.
    let nominal = |path: &str| -> Result<f64, Box<dyn std::error::Error>> {
        let p = flexarm::batch::params::ParamPath::parse(path)?;
        Ok(base
            .base_value(&p)
            .ok_or(format!("{path}: no nominal value"))?)
    };
    let (k_sh, k_el) = (
        nominal("robot.joints.shoulder.stiffness")?,
        nominal("robot.joints.elbow.stiffness")?,
    );
    let f_sh = draw(0.8, 1.2);
    let f_el = draw(0.8, 1.2);
    let overrides = vec![
        (
            "robot.joints.shoulder.stiffness",
            f_sh.iter().map(|f| f * k_sh).collect::<Vec<_>>(),
        ),
        (
            "robot.joints.elbow.stiffness",
            f_el.iter().map(|f| f * k_el).collect(),
        ),
        ("plant.true_friction.shoulder.scale", draw(0.7, 1.3)),
        ("plant.true_friction.elbow.scale", draw(0.7, 1.3)),
        ("robot.links.tip.added_mass", draw(0.0, 0.1)),
    ];
    let t0 = std::time::Instant::now();
    let out = run_overrides(&base, &overrides, Backend::Auto)?;
    let wall = t0.elapsed().as_secs_f64();
    let stable = out.stable.iter().filter(|s| **s).count();
    println!(
        "{} plants of {} on {} in {wall:.1} s: {stable} stable, {} unstable or failed",
        out.len(),
        base.file.display(),
        out.backend,
        out.len() - stable
    );
    println!(
        "\n{:<36} {:>12} {:>12} {:>12}",
        "metric", "mean", "p95", "worst"
    );
    for name in [
        "tip.max_err_m",
        "tip.rmse_m",
        "joints.shoulder.max_abs_err_rad",
        "joints.elbow.max_abs_err_rad",
        "joints.shoulder.rmse_rad",
        "joints.elbow.rmse_rad",
    ] {
        let mut v: Vec<f64> = out.metrics[name]
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            println!("{name:<36} {:>12} {:>12} {:>12}", "-", "-", "-");
            continue;
        }
        v.sort_by(f64::total_cmp);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let p95 = v[((v.len() as f64 * 0.95).ceil() as usize).clamp(1, v.len()) - 1];
        println!(
            "{name:<36} {mean:>12.4e} {p95:>12.4e} {:>12.4e}",
            v[v.len() - 1]
        );
    }
    let tip = &out.metrics["tip.max_err_m"];
    let mut order: Vec<usize> = (0..out.len()).collect();
    order.sort_by(|&a, &b| tip[b].total_cmp(&tip[a]));
    println!("\nworst plants by tip.max_err_m [m]:");
    println!(
        "{:>6} {:>10} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "index", "k_sh ×", "k_el ×", "f_sh ×", "f_el ×", "m_tip kg", "tip err m"
    );
    for &i in order.iter().take(5) {
        let v = |k: &str| out.overrides[k][i];
        println!(
            "{i:>6} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>10.4} {:>12.4e}",
            v("robot.joints.shoulder.stiffness") / k_sh,
            v("robot.joints.elbow.stiffness") / k_el,
            v("plant.true_friction.shoulder.scale"),
            v("plant.true_friction.elbow.scale"),
            v("robot.links.tip.added_mass"),
            tip[i]
        );
    }
    if let Some((i, e)) = out
        .error
        .iter()
        .enumerate()
        .find_map(|(i, e)| e.as_ref().map(|e| (i, e)))
    {
        println!("\nfirst failed rollout {i}: {e}");
    }
    Ok(())
}
