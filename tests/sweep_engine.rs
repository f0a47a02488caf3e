//! The batch engine seen through both families: a merge of a million rows in bounded memory,
//! and the best_*.toml of a Monte Carlo sweep reproducing its row.

use flexarm::batch::sweep::{SweepOptions, SweepSpec, merge, run_sweep};
use flexarm::scenario::{Scenario, runner};
use std::io::Write;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm_engine_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A short TRLFJ swarm scenario (0.3 s at Δt = 1e-4 s) referencing the repo's URDF.
fn write_base(dir: &Path) -> PathBuf {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/trlfj.urdf");
    let text = format!(
        r#"name = "short_swarm"
robot = "{urdf}"
tip_link = "tip"
[simulation]
dt = 1e-4
duration = 0.3
record_every = 10
[plant]
control_rate_hz = 1000
encoder_resolution_rad = 0.0015
velocity_filter_hz = 50
[plant.true_friction.shoulder]
stiction = 1.2046
[controller]
kind = "swarm"
initial_gains = {{ shoulder = [300.0, 40.0, 1.0], elbow = [60.0, 5.0, 1.0] }}
compensator = {{ kind = "lugre_pd", gains = {{ shoulder = [500.0, 40.0], elbow = [15.0, 8.0] }} }}
[trajectory]
shoulder = {{ kind = "polynomial", order = 9, target = 0.3, duration = 0.25 }}
elbow = {{ kind = "polynomial", order = 9, target = 0.3, duration = 0.25 }}
"#
    );
    let p = dir.join("base.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Peak resident memory of this process so far (VmHWM of /proc/self/status), bytes.
fn vm_hwm_bytes() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = s.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    let kb: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kb * 1024
}

const CHILD: &str = "FLEXARM_ENGINE_MERGE_CHILD";

/// 1000 grid points × 1000 Monte Carlo samples = 1e6 synthetic rows (22 columns, about
/// 100 MB of CSV) in two shards are merged and summarized; the merge runs in a child
/// process whose peak resident memory (VmHWM) may grow by at most 64 MiB over what it had
/// before the merge (measured: 14.7 MiB; holding the rows as maps would take gigabytes).
/// The merged file is the shards' rows in order, and the summary's aggregates are those of
/// the rows.
#[test]
fn merge_of_a_million_rows_runs_in_bounded_memory() {
    if let Ok(dir) = std::env::var(CHILD) {
        let d = PathBuf::from(dir);
        let before = vm_hwm_bytes();
        let o = merge(&[d.join("s1"), d.join("s0")], &d.join("merged")).unwrap();
        let after = vm_hwm_bytes();
        println!("\nVMHWM before={before} after={after} rows={}", o.rows);
        return;
    }
    let d = tmp("million");
    write_base(&d);
    let sweep = d.join("sweep.toml");
    std::fs::write(
        &sweep,
        r#"base = "base.toml"
[grid]
"controller.alpha" = { linspace = [0.0, 999.0, 1000] }
[monte_carlo]
samples = 1000
seed = 3
"plant.true_friction.elbow.scale" = { uniform = [0.7, 1.3] }
[objectives]
minimize = ["tip.max_err_m"]
robust = "cvar95"
"#,
    )
    .unwrap();
    let spec = SweepSpec::load(&sweep).unwrap();
    assert_eq!(spec.rollouts(), 1_000_000);
    let header = spec.header();
    let tip = header.iter().position(|h| h == "tip.max_err_m").unwrap();
    let stable = header.iter().position(|h| h == "stable").unwrap();
    // Row i: tip.max_err_m = (i mod 1000) · 1e-6 + g · 1e-3 (grid point g), other metrics
    // 0.5, stable; so grid point g's cvar95 (mean of its 50 largest) is
    // g·1e-3 + 974.5e-6 and grid point 0 is best.
    for (s, (lo, hi)) in [(0usize, 600_000usize), (600_000, 1_000_000)]
        .into_iter()
        .enumerate()
    {
        let sd = d.join(format!("s{s}"));
        std::fs::create_dir_all(&sd).unwrap();
        let mut w = std::io::BufWriter::new(std::fs::File::create(sd.join("results.csv")).unwrap());
        writeln!(w, "{}", header.join(",")).unwrap();
        let mut f = vec![String::new(); header.len()];
        for i in lo..hi {
            let (g, smp) = (i / 1000, i % 1000);
            for (c, v) in f.iter_mut().enumerate() {
                *v = match c {
                    0 => i.to_string(),
                    1 => g.to_string(),
                    2 => smp.to_string(),
                    _ if c == tip => format!("{}", smp as f64 * 1e-6 + g as f64 * 1e-3),
                    _ if c == stable => "true".into(),
                    _ if c + 2 >= header.len() => String::new(),
                    _ => "0.5".into(),
                };
            }
            writeln!(w, "{}", f.join(",")).unwrap();
        }
        drop(w);
        let summary = serde_json::json!({
            "sweep_file": std::fs::canonicalize(&sweep).unwrap().display().to_string(),
            "threads": 1, "wall_time_s": 1.0, "rollouts_run": hi - lo, "steps_run": 0,
        });
        std::fs::write(sd.join("summary.json"), summary.to_string()).unwrap();
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "merge_of_a_million_rows_runs_in_bounded_memory",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, &d)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // libtest may print "test … ... " on the same line first.
    let line = text
        .lines()
        .find_map(|l| l.find("VMHWM").map(|k| &l[k..]))
        .unwrap_or_else(|| panic!("no VMHWM line in the child's output: {text}"));
    let num = |k: &str| -> u64 {
        line.split_whitespace()
            .find_map(|t| t.strip_prefix(k))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (before, after) = (num("before="), num("after="));
    assert_eq!(num("rows="), 1_000_000);
    let growth = after.saturating_sub(before);
    eprintln!(
        "merge of 1e6 rows: VmHWM {:.1} MiB → {:.1} MiB (growth {:.1} MiB)",
        before as f64 / 1048576.0,
        after as f64 / 1048576.0,
        growth as f64 / 1048576.0
    );
    assert!(growth < 64 << 20, "peak memory grew by {growth} bytes");
    // The merged rows are the shards' in order.
    let merged = std::fs::read_to_string(d.join("merged/results.csv")).unwrap();
    let s0 = std::fs::read_to_string(d.join("s0/results.csv")).unwrap();
    let s1 = std::fs::read_to_string(d.join("s1/results.csv")).unwrap();
    let body1 = &s1[s1.find('\n').unwrap() + 1..];
    assert_eq!(merged.len(), s0.len() + body1.len());
    assert!(merged.starts_with(&s0) && merged.ends_with(body1));
    drop((merged, s0, s1));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("merged/summary.json")).unwrap())
            .unwrap();
    assert_eq!(v["complete"], true);
    assert_eq!(v["rollouts_run"], 1_000_000);
    for g in [0usize, 517, 999] {
        let a = v["points"][g]["objectives"]["tip.max_err_m"]["cvar95"]
            .as_f64()
            .unwrap();
        let want = g as f64 * 1e-3 + 974.5e-6;
        assert!((a - want).abs() < 1e-12, "grid point {g}: {a} vs {want}");
    }
    assert_eq!(v["best"]["tip.max_err_m"]["grid_point"], 0);
    let _ = std::fs::remove_dir_all(&d);
}

/// A Monte Carlo sweep's best_<objective>.toml holds the grid values and the sampled values
/// of the grid point's worst sample: `flexarm run` of it gives that row's metrics (to 1e-12,
/// relative).
#[test]
fn monte_carlo_best_toml_reproduces_its_row() {
    let d = tmp("best_mc");
    write_base(&d);
    let sweep = d.join("sweep.toml");
    std::fs::write(
        &sweep,
        r#"base = "base.toml"
[grid]
"controller.alpha" = { values = [0.0, 30.0] }
[monte_carlo]
samples = 3
seed = 7
"robot.joints.shoulder.stiffness" = { normal = { mean_scale = 1.0, std_scale = 0.1 } }
"plant.true_friction.elbow.scale" = { uniform = [0.7, 1.3] }
[objectives]
minimize = ["tip.max_err_m"]
robust = "worst"
"#,
    )
    .unwrap();
    let spec = SweepSpec::load(&sweep).unwrap();
    let o = run_sweep(
        &spec,
        &SweepOptions {
            out: d.join("o"),
            threads: Some(2),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(o.complete);
    let best = d.join("o/best_tip.max_err_m.toml");
    let text = std::fs::read_to_string(&best).unwrap();
    assert!(!text.contains("nominal plant"), "{text}");
    let index: usize = text
        .split("rollout ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    // The row named is the grid point's largest tip.max_err_m.
    let g = o.summary["best"]["tip.max_err_m"]["grid_point"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(index / 3, g);
    let worst = o.summary["best"]["tip.max_err_m"]["value"]
        .as_f64()
        .unwrap();
    let csv = std::fs::read_to_string(d.join("o/results.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().nth(index + 1).unwrap().split(',').collect();
    let sc = Scenario::load(&best).unwrap();
    let s = runner::run(&sc, runner::RunOptions::default())
        .unwrap()
        .summary;
    let direct = flexarm::batch::rollout::record_of(&s);
    let mut compared = 0;
    for (h, f) in header.iter().zip(&row) {
        if let Some(v) = direct.metrics.get(*h) {
            let r: f64 = f.parse().unwrap();
            assert!(
                (v - r).abs() <= 1e-12 * r.abs().max(1e-300),
                "{h}: run {v} vs row {r}"
            );
            compared += 1;
        }
    }
    assert_eq!(compared, direct.metrics.len());
    let tip: f64 = row[header.iter().position(|h| *h == "tip.max_err_m").unwrap()]
        .parse()
        .unwrap();
    assert_eq!(tip, worst);
    let _ = std::fs::remove_dir_all(&d);
}

/// `flexarm sweep` fed a scenario, tune or robot file says which kind it got and that it
/// wants a sweep file.
#[test]
fn other_kinds_of_file_are_named() {
    let root = env!("CARGO_MANIFEST_DIR");
    for (file, kind) in [
        ("scenarios/trlfj_swarm.toml", "a scenario file"),
        ("scenarios/tune_swarm_robust.toml", "a tune file"),
        ("urdf/trlfj.urdf", "URDF"),
        ("scenarios/flp_beam.toml", "FLP"),
    ] {
        let e = SweepSpec::load(&Path::new(root).join(file))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(file) && e.contains(kind) && e.contains("wants a sweep file"),
            "{file}: {e}"
        );
    }
}
