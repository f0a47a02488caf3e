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
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // The machine is written beside the rows.
    let machine = &report["machine"];
    for k in [
        "cpu",
        "logical_cpus",
        "os",
        "simd",
        "flexarm",
        "started_utc",
    ] {
        assert!(machine.get(k).is_some(), "machine lacks {k}: {machine}");
    }
    assert!(machine["logical_cpus"].as_u64().unwrap() >= 1);
    let rows: Vec<serde_json::Value> = report["rows"].as_array().unwrap().clone();
    let cases: Vec<&str> = rows.iter().map(|r| r["case"].as_str().unwrap()).collect();
    for want in [
        "app.II open loop, reduced",
        "app.II open loop, full",
        "app.II open loop, thesis",
        "4 rollouts, scalar step",
        "4 rollouts, f64x4 SIMD lanes",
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
    // A GPU row's precision is its kernels' (the label says it too).
    for r in &rows {
        let case = r["case"].as_str().unwrap();
        for p in ["f32", "f64"] {
            if case.ends_with(&format!("(GPU {p})")) {
                assert_eq!(r["precision"], p, "{r}");
            }
        }
    }
    // The SIMD row states its ratio to the scalar row of the same run (a ratio, not a speed
    // asserted: no timing in tests).
    let lanes = rows
        .iter()
        .find(|r| r["case"].as_str().unwrap().contains("SIMD lanes"))
        .unwrap();
    assert!(
        lanes["vs_scalar"].as_f64().is_some_and(|x| x > 0.0),
        "{lanes}"
    );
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

fn root() -> &'static str {
    env!("CARGO_MANIFEST_DIR")
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm_cli_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// (exit status, stdout, stderr) of `flexarm args…`.
fn flexarm(args: &[&str]) -> (Option<i32>, String, String) {
    let o = bin().args(args).output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// A user's file in a folder written with --force is neither listed as flexarm's nor deleted
/// by any number of plain reruns (it was listed by the first rerun and deleted by the second).
#[test]
fn a_users_file_survives_forced_and_plain_reruns() {
    let d = tmp("userfile");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("notes.txt"), "mine").unwrap();
    let sc = format!("{}/scenarios/trlfj_appII_open_loop.toml", root());
    let out = d.to_str().unwrap();
    for (k, force) in [true, false, false].into_iter().enumerate() {
        let mut args = vec!["run", &sc, "--quiet", "--duration", "0.05", "--out", out];
        if force {
            args.push("--force");
        }
        let (rc, _, e) = flexarm(&args);
        assert_eq!(rc, Some(0), "run {k}: {e}");
        let listed = std::fs::read_to_string(d.join(".flexarm-output")).unwrap();
        assert!(!listed.contains("notes.txt"), "run {k}: {listed}");
        assert!(listed.contains("summary.json"), "run {k}: {listed}");
        assert_eq!(
            std::fs::read_to_string(d.join("notes.txt")).unwrap(),
            "mine"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// One output policy: every writing command refuses a non-empty folder flexarm did not write
/// (unless --force), a sweep refuses a run's folder, a merge refuses an earlier merge; nothing
/// of the user's is touched.
#[test]
fn every_writing_command_refuses_a_folder_it_did_not_write() {
    let d = tmp("policy");
    let foreign = d.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
    let f = foreign.to_str().unwrap();
    let sweep_file = write_small_piezo_sweep(&d, "pz.toml", 20, 0.1, 2, 1, 0.1);
    let sw = sweep_file.to_str().unwrap();
    let urdf = format!("{}/urdf/tflfj.urdf", root());
    let cases: Vec<Vec<&str>> = vec![
        vec!["sweep", sw, "--backend", "cpu", "--quiet", "--out", f],
        vec!["modes", &urdf, "--count", "2", "--out", f],
        vec!["piezo", "delay", "--points", "2", "--out", f],
        vec!["piezo", "place", "--no-transient", "--quiet", "--out", f],
    ];
    for args in &cases {
        let (rc, o, e) = flexarm(args);
        assert!(
            rc == Some(2) && e.contains("not written by flexarm") && e.contains("--force"),
            "{args:?}: {rc:?}\n{o}{e}"
        );
        let names: Vec<_> = std::fs::read_dir(&foreign).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "{args:?} wrote into the user's folder");
    }
    // A sweep into a run's folder is refused; the run's summary.json is untouched.
    let run_dir = d.join("run");
    let sc = format!("{}/scenarios/trlfj_appII_open_loop.toml", root());
    let r = run_dir.to_str().unwrap();
    let (rc, _, e) = flexarm(&["run", &sc, "--quiet", "--duration", "0.05", "--out", r]);
    assert_eq!(rc, Some(0), "{e}");
    let summary = std::fs::read_to_string(run_dir.join("summary.json")).unwrap();
    let (rc, _, e) = flexarm(&["sweep", sw, "--backend", "cpu", "--quiet", "--out", r]);
    assert!(
        rc == Some(2) && e.contains("flexarm run") && e.contains("--force"),
        "{e}"
    );
    assert_eq!(
        std::fs::read_to_string(run_dir.join("summary.json")).unwrap(),
        summary
    );
    // A merge onto an earlier merge is refused without --force.
    for i in 0..2 {
        let o = d.join(format!("s{i}"));
        let (rc, _, e) = flexarm(&[
            "sweep",
            sw,
            "--backend",
            "cpu",
            "--quiet",
            "--shard",
            &format!("{i}/2"),
            "--out",
            o.to_str().unwrap(),
        ]);
        assert_eq!(rc, Some(0), "{e}");
    }
    let (s0, s1, m) = (d.join("s0"), d.join("s1"), d.join("m"));
    let merge = |force: bool| {
        let mut a = vec![
            "sweep",
            "merge",
            s0.to_str().unwrap(),
            s1.to_str().unwrap(),
            "--out",
            m.to_str().unwrap(),
        ];
        if force {
            a.push("--force");
        }
        flexarm(&a)
    };
    let (rc, _, e) = merge(false);
    assert_eq!(rc, Some(0), "{e}");
    let (rc, _, e) = merge(false);
    assert!(
        rc == Some(2) && e.contains("earlier") && e.contains("--force"),
        "{e}"
    );
    let (rc, _, e) = merge(true);
    assert_eq!(rc, Some(0), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `flexarm run | head -1`: a closed pipe ends the run quietly, no panic (exit status 101).
#[test]
fn a_closed_pipe_is_not_a_panic() {
    let sc = format!("{}/scenarios/trlfj_appII_open_loop.toml", root());
    let d = tmp("pipe");
    let mut child = bin()
        .args(["run", &sc, "--quiet", "--duration", "0.05", "--out"])
        .arg(&d)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before anything is printed.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() != Some(101) && !e.contains("panicked"),
        "{:?}: {e}",
        o.status
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Bad numbers on the command line get a message about the value, not clap's `-- -1` hint;
/// `--set` errors name the file and the key once.
#[test]
fn command_line_values_get_clear_messages() {
    let sc = format!("{}/scenarios/trlfj_swarm.toml", root());
    let (rc, _, e) = flexarm(&["run", &sc, "--dt", "-1e-4"]);
    assert!(
        rc == Some(2) && e.contains("--dt") && e.contains("positive") && !e.contains("'-- -1'"),
        "{e}"
    );
    let (rc, _, e) = flexarm(&["run", &sc, "--set", "controller.alpha=-5"]);
    assert_eq!(rc, Some(2), "{e}");
    assert_eq!(e.matches("trlfj_swarm.toml").count(), 1, "{e}");
    assert_eq!(e.matches("controller.alpha").count(), 2, "{e}"); // the key and the setting
}

/// `check` takes every kind of flexarm file and says which it is; a command fed the wrong kind
/// says which kind it got and which it wants.
#[test]
fn check_names_the_kind_and_commands_refuse_the_wrong_kind() {
    for (file, kind) in [
        ("urdf/trlfj.urdf", "a robot"),
        ("scenarios/trlfj_swarm.toml", "a scenario"),
        ("scenarios/sweep_swarm_gains.toml", "a sweep file"),
        ("scenarios/sweep_piezo.toml", "a piezo sweep file"),
        ("scenarios/tune_swarm_robust.toml", "a tune file"),
        ("scenarios/flp_beam.toml", "a piezo configuration"),
    ] {
        let p = format!("{}/{file}", root());
        let (rc, o, e) = flexarm(&["check", &p]);
        assert!(
            rc == Some(0) && o.contains(&format!("{p}: {kind}")) && o.contains("ok"),
            "{file}: {rc:?}\n{o}{e}"
        );
    }
    let sc = format!("{}/scenarios/trlfj_swarm.toml", root());
    let sweep = format!("{}/scenarios/sweep_swarm_gains.toml", root());
    for (args, got, wants) in [
        (vec!["sweep", sc.as_str()], "a scenario", "a sweep file"),
        (vec!["run", sweep.as_str()], "a sweep file", "a scenario"),
        (vec!["tune", sc.as_str()], "a scenario", "a tune file"),
        (
            vec!["piezo", "delay", sc.as_str()],
            "a scenario",
            "a piezo configuration",
        ),
    ] {
        let (rc, _, e) = flexarm(&args);
        assert!(
            rc == Some(2) && e.contains(&format!("this is {got}")) && e.contains(wants),
            "{args:?}: {e}"
        );
    }
}

/// `run --backend rapier` and `--set simulation.backend=rapier` switch the backend; booleans
/// are accepted too.
#[test]
fn the_backend_and_strings_can_be_set_on_the_command_line() {
    // (a scenario without an explicit integrator: rapier has its own)
    let sc = format!("{}/scenarios/trlfj_swarm.toml", root());
    let d = tmp("backend");
    for extra in [
        vec!["--backend", "rapier"],
        vec!["--set", "simulation.backend=rapier"],
    ] {
        let mut args = vec![
            "run",
            &sc,
            "--quiet",
            "--duration",
            "0.02",
            "--force",
            "--out",
        ];
        args.push(d.to_str().unwrap());
        args.extend(extra.iter());
        let (rc, _, e) = flexarm(&args);
        assert!(
            rc == Some(0) && e.contains("rapier backend"),
            "{extra:?}: {e}"
        );
    }
    let sw = format!("{}/scenarios/trlfj_swarm.toml", root());
    let (rc, _, e) = flexarm(&[
        "run",
        &sw,
        "--quiet",
        "--duration",
        "0.02",
        "--force",
        "--set",
        "plant.urdf_effort_limits=false",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_eq!(rc, Some(0), "{e}");
    let (rc, _, e) = flexarm(&["run", &sc, "--backend", "bullet"]);
    assert!(rc == Some(2) && e.contains("rapier"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A copied scenario whose relative robot path does not resolve: the error names the key, the
/// path and the directory it was resolved against.
#[test]
fn relative_paths_name_the_key_and_the_directory() {
    let d = tmp("relpath");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::copy(
        format!("{}/scenarios/trlfj_swarm.toml", root()),
        d.join("mine.toml"),
    )
    .unwrap();
    let p = d.join("mine.toml");
    let (rc, _, e) = flexarm(&["run", p.to_str().unwrap()]);
    let canon = std::fs::canonicalize(&d).unwrap();
    assert!(
        rc == Some(2)
            && e.contains("key 'robot'")
            && e.contains("../urdf/trlfj.urdf")
            && e.contains(&canon.display().to_string()),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// `error.png` divides by q_f of the whole desired motion, as the console's "max norm." does:
/// on a run cut before the motion ends, the plotted extreme equals the printed one (to the
/// recording interval), in %.
#[test]
fn the_error_plot_uses_the_consoles_normalization() {
    let p = std::path::PathBuf::from(format!("{}/scenarios/trlfj_swarm.toml", root()));
    let sc =
        flexarm::scenario::overrides::load_with_overrides(Some(&p), Some(1.0), None, &[]).unwrap();
    let res = flexarm::scenario::runner::run(&sc, Default::default()).unwrap();
    for (j, m) in res.summary.joints.iter().enumerate() {
        let (e, label) = flexarm::scenario::report::error_series(&res, j);
        assert!(label.contains("[%]"), "{label}");
        let plotted = e.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let printed = m.max_norm_err_pct.unwrap();
        assert!(
            plotted <= printed * (1.0 + 1e-9) && plotted >= 0.9 * printed,
            "joint {j}: plot {plotted} % vs console {printed} %"
        );
    }
}

/// `flexarm modes` on a robot without flexible links says what its joints are.
#[test]
fn modes_of_a_rigid_link_robot_lists_its_joints() {
    let (rc, o, e) = flexarm(&["modes", &format!("{}/urdf/trlfj.urdf", root())]);
    assert!(rc == Some(0), "{o}{e}");
    assert!(
        o.contains("joint 'shoulder'") && o.contains("locked-rotor natural frequency"),
        "{o}"
    );
}

/// Piezo commands: positional configuration, --force, --quiet, results in files and a short
/// summary (no raw CSV) on stdout.
#[test]
fn piezo_commands_follow_the_conventions() {
    let d = tmp("piezo");
    let flp = format!("{}/scenarios/flp_beam.toml", root());
    let out = d.join("delay");
    let (rc, o, e) = flexarm(&[
        "piezo",
        "delay",
        &flp,
        "--points",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(rc, Some(0), "{e}");
    assert!(!o.contains("delay_s,"), "raw CSV on stdout:\n{o}");
    assert!(out.join("delay_map.csv").is_file());
    let listed = std::fs::read_to_string(out.join(".flexarm-output")).unwrap();
    assert!(listed.contains("delay_map.csv"), "{listed}");
    let (rc, _, e) = flexarm(&[
        "piezo",
        "delay",
        "--file",
        &flp,
        "--points",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(rc, Some(0), "the old --file spelling: {e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Every shipped scenario runs inside its URDF effort limits, or its header (the leading
/// comment lines) says why not (naming "effort").
#[test]
fn shipped_scenarios_respect_their_effort_limits_or_say_why() {
    use flexarm::scenario::kind::{FileKind, detect_kind};
    let mut ran = 0;
    let mut paths: Vec<_> = std::fs::read_dir(format!("{}/scenarios", root()))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    paths.sort();
    let mut bad = Vec::new();
    for p in paths {
        if detect_kind(&p) != Ok(FileKind::Scenario) {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        let header: String = text
            .lines()
            .take_while(|l| l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n");
        let sc = flexarm::scenario::Scenario::load(&p).unwrap();
        let res = flexarm::scenario::runner::run(&sc, Default::default()).unwrap();
        ran += 1;
        let over: Vec<_> = res
            .summary
            .limit_violations
            .iter()
            .filter(|v| v.kind == "effort")
            .map(|v| format!("{} {} N·m (limit {})", v.joint, v.peak, v.limit))
            .collect();
        if !over.is_empty() && !header.to_lowercase().contains("effort") {
            bad.push(format!("{}: {}", p.display(), over.join(", ")));
        }
    }
    assert!(ran >= 15, "{ran} scenarios");
    assert!(
        bad.is_empty(),
        "beyond the effort limits, header silent:\n{}",
        bad.join("\n")
    );
}
