//! The `flexarm` binary end to end.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use std::process::Command;

#[path = "common/piezo_sweep.rs"]
mod piezo_sweep;
use piezo_sweep::write_small_piezo_sweep;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flexarm"))
}

#[test]
fn run_default_scenario_writes_outputs() {
    let dir = std::env::temp_dir().join(format!("flexarm-cli-{}", std::process::id()));
    let out = bin()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "timeseries.csv",
        "summary.json",
        "angles.png",
        // open loop, no desired motion: the spring deflection, named for what it is
        "spring_deflection.png",
        "torque.png",
        "tip.png",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_prints_dof_and_natural_frequencies() {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/trlfj.urdf");
    let out = bin().args(["check", p]).output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{s}");
    assert!(s.contains("4 degrees of freedom"), "{s}");
    // √(10.3 (1/0.011 + 1/0.23)) / 2π = 4.985 Hz
    assert!(s.contains("4.985"), "{s}");
    let sc = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/trlfj_appII_open_loop.toml"
    );
    let out = bin().args(["check", sc]).output().unwrap();
    assert!(out.status.success());
}

#[test]
fn errors_are_reported_not_panics() {
    let out = bin()
        .args(["check", "/nonexistent/robot.urdf"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("/nonexistent/robot.urdf") && !e.contains("panicked"),
        "{e}"
    );
}

#[test]
fn identify_work_energy_prints_the_works_and_the_refined_slope() {
    let sc = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/srlfj_work_energy.toml"
    );
    let dir = std::env::temp_dir().join(format!("flexarm-cli-we-{}", std::process::id()));
    let out = bin()
        .args(["identify", "work-energy", sc, "--refine", "8", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "breakaway torque a",
        "W_viscous",
        "W_coulomb",
        "b = ",
        "refined b[joint]",
    ] {
        assert!(s.contains(needle), "'{needle}' missing in:\n{s}");
    }
}

#[test]
fn bench_json_has_every_case_and_the_targets() {
    let dir = std::env::temp_dir().join(format!("flexarm-bench-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("bench.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args([
            "bench",
            "--steps",
            "200",
            "--reps",
            "1",
            "--max-batch",
            "100",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let cases: Vec<&str> = rows.iter().map(|r| r["case"].as_str().unwrap()).collect();
    for want in [
        "app.II open loop, reduced",
        "app.II open loop, full",
        "app.II open loop, thesis",
        "TRLFJ closed loop, swarm",
        "TRLFJ closed loop, composite",
        "batch: TRLFJ swarm + LuGre, 100 rollouts",
        "batch: PUMA 560 composite + LuGre (3-D), 100 rollouts",
        "planar chain, 12 compliant links",
        "growth exponent",
    ] {
        assert!(
            cases.iter().any(|c| c.contains(want)),
            "no row '{want}' in {cases:?}"
        );
    }
    for r in &rows {
        for k in ["case", "backend", "threads", "batch", "steps_per_s"] {
            assert!(r.get(k).is_some(), "row {r} lacks {k}");
        }
    }
    // The targeted rows say how far they are from the target.
    let targeted = rows.iter().filter(|r| !r["target_ratio"].is_null()).count();
    assert!(targeted >= 3, "{targeted} targeted rows");
    // With an adapter (CI: the software Vulkan device) the batch rows have a GPU twin.
    if std::env::var("FLEXARM_REQUIRE_GPU").as_deref() == Ok("1") {
        assert!(
            rows.iter()
                .any(|r| r["backend"].as_str().unwrap().starts_with("gpu: ") && r["batch"] == 100),
            "no GPU row in {cases:?}"
        );
    }
    // An empty batch range is refused before anything is measured.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["bench", "--min-batch", "1000", "--max-batch", "100"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("--min-batch 1000"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `flexarm sweep` on a piezo sweep file with `--shard` and `sweep merge`, and with
/// `--stop-after` then `--resume`: the merged and the resumed results.csv equal the one-go
/// run's byte for byte (3 positions × 4 gains × 2 delays of 0.2 s, CPU).
#[test]
fn piezo_sweep_shards_merge_and_resume_through_the_cli() {
    let d = std::env::temp_dir().join(format!("flexarm_cli_pzsweep_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let file = write_small_piezo_sweep(&d, "pz.toml", 20, 0.1, 4, 2, 0.2);
    let sweep = |args: &[&str], out: &str| {
        let mut c = bin();
        c.arg("sweep").args(args);
        if args[0] != "merge" {
            c.args(["--backend", "cpu", "--quiet"]);
        }
        let o = c.arg("--out").arg(d.join(out)).output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr),
        )
    };
    let f = file.to_str().unwrap();
    let read = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    let (rc, log) = sweep(&[f], "full");
    assert_eq!(rc, Some(0), "{log}");
    assert_eq!(read("full/results.csv").lines().count(), 25);
    for i in 0..2 {
        let (rc, log) = sweep(&[f, "--shard", &format!("{i}/2")], &format!("s{i}"));
        assert_eq!(rc, Some(0), "{log}");
    }
    let s0 = d.join("s0");
    let s1 = d.join("s1");
    let (rc, log) = sweep(&["merge", s1.to_str().unwrap(), s0.to_str().unwrap()], "m");
    assert_eq!(rc, Some(0), "{log}");
    assert!(log.contains("complete"), "{log}");
    assert_eq!(read("m/results.csv"), read("full/results.csv"));
    assert!(d.join("m/stability_map.png").is_file());
    let (rc, log) = sweep(&[f, "--stop-after", "5"], "r");
    assert_eq!(rc, Some(0), "{log}");
    assert!(log.contains("INCOMPLETE"), "{log}");
    // Neither --resume nor --force: refused, exit status 2, naming both.
    let (rc, log) = sweep(&[f], "r");
    assert!(
        rc == Some(2) && log.contains("--resume") && log.contains("--force"),
        "{log}"
    );
    let (rc, log) = sweep(&[f, "--resume"], "r");
    assert_eq!(rc, Some(0), "{log}");
    assert_eq!(read("r/results.csv"), read("full/results.csv"));
    let (rc, log) = sweep(&[f, "--shard", "2/2"], "bad");
    assert!(rc == Some(2) && log.contains("--shard"), "{log}");
}
