//! Bad input, limits and the user's view, end to end through the `flexarm` binary: every
//! finding of the "bad input" review has a regression test here (the URDF corpus is in
//! `urdf_errors.rs`, the generated-input property test in `fuzz_inputs.rs`).
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flexarm"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh temporary directory for one test.
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm-input-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// An open-loop TRLFJ scenario (robot given by absolute path) with `extra` TOML appended to
/// the top level before the sections, and `sim` / `ctrl` replacing the default sections.
fn scenario(dir: &Path, file: &str, top: &str, sim: &str, ctrl: &str) -> PathBuf {
    let robot = root().join("urdf/trlfj.urdf");
    let p = dir.join(file);
    std::fs::write(
        &p,
        format!(
            "name = \"t\"\nrobot = \"{}\"\n{top}\n[simulation]\n{sim}\n[controller]\n{ctrl}\n",
            robot.display()
        ),
    )
    .unwrap();
    p
}

const SIM: &str = "dt = 1e-4\nduration = 0.05";
const OPEN: &str = "kind = \"open_loop\"\ntorque = { shoulder = 0.5 }";

fn check(p: &Path) -> Output {
    bin().arg("check").arg(p).output().unwrap()
}

#[test]
fn scenario_names_are_single_path_components() {
    let d = tmp("names");
    // A name of this run's own, so that a leftover `../x` of something else cannot fail it.
    let tag = format!("flexarm-name-test-{}", std::process::id());
    for (name, why) in [
        (format!("../../{tag}"), "must not start with '.'"),
        (format!("a/../../{tag}"), "contains '/'"),
        ("/abs".to_string(), "contains '/'"),
        (String::new(), "the name is empty"),
        ("..".to_string(), "must not start with '.'"),
    ] {
        let p = scenario(&d, "s.toml", "", SIM, OPEN);
        let t = std::fs::read_to_string(&p)
            .unwrap()
            .replace("name = \"t\"", &format!("name = \"{name}\""));
        std::fs::write(&p, t).unwrap();
        let o = bin().arg("run").arg(&p).arg("--quiet").output().unwrap();
        let msg = text(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {msg}");
        assert!(
            msg.contains("key 'name'") && msg.contains(why),
            "{name}: {msg}"
        );
    }
    // Nothing was written outside.
    assert!(!root().join(format!("../{tag}")).exists());
    assert!(!root().join(&tag).exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn output_directory_policy() {
    let d = tmp("policy");
    let sc = scenario(&d, "s.toml", "", SIM, OPEN);
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let run = |extra: &[&str]| {
        bin()
            .arg("run")
            .arg(&sc)
            .args(["--quiet", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    // A foreign non-empty directory is refused before any work…
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("not written by flexarm"), "{}", text(&o));
    assert!(!out.join("summary.json").exists());
    // …and accepted with --force, keeping the foreign file.
    let o = run(&["--force"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("notes.txt").is_file() && out.join("summary.json").is_file());
    // A stale output of ours is removed by the next run; the foreign file stays.
    std::fs::write(out.join("controller.png"), "stale").unwrap();
    let marker = out.join(".flexarm-output");
    let listed = std::fs::read_to_string(&marker).unwrap() + "controller.png\n";
    std::fs::write(&marker, listed).unwrap();
    let o = run(&[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(!out.join("controller.png").exists());
    assert!(out.join("notes.txt").is_file());
    let _ = std::fs::remove_dir_all(&d);
}

/// `identify friction --out /proc/x` fails at once (it used to compute for 10 s first).
#[test]
fn unwritable_output_fails_before_any_work() {
    let sc = root().join("scenarios/trlfj_identify.toml");
    let t0 = std::time::Instant::now();
    let o = bin()
        .args(["identify", "friction"])
        .arg(&sc)
        .args(["--out", "/proc/flexarm-x"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("/proc/flexarm-x"), "{}", text(&o));
    // Loading the scenario takes milliseconds; identification takes seconds.
    assert!(t0.elapsed().as_secs_f64() < 3.0, "{:?}", t0.elapsed());
}

#[test]
fn check_refuses_what_run_cannot_do() {
    let d = tmp("check");
    let cases: &[(&str, &str, &str, &str, &[&str])] = &[
        (
            "",
            "dt = 0.1\nduration = 0.05",
            OPEN,
            "dt_gt_duration",
            &["key 'simulation.dt'", "longer than the duration"],
        ),
        (
            "",
            "dt = 1e-4\nduration = 0.05\nbackend = \"rapier\"\nrotor_coupling = \"reduced\"",
            OPEN,
            "rapier_reduced",
            &["key 'simulation.rotor_coupling'", "rapier", "`reduced`"],
        ),
        (
            "gravity = [0.0, 0.0, 1e308]",
            SIM,
            OPEN,
            "gravity",
            &["key 'gravity'", "1.0000e308", "at most 1000 m/s²"],
        ),
        (
            "[plant.robot.joints.shoulder]\ngear_ratio = 1e308",
            SIM,
            OPEN,
            "gear",
            &[
                "plant.robot.joints.shoulder.gear_ratio",
                "1.0000e308",
                "≤ 1e4",
            ],
        ),
        (
            "[plant.true_friction.shoulder]\ncoulomb = 1e300",
            SIM,
            OPEN,
            "coulomb",
            &[
                "plant.true_friction.shoulder",
                "coulomb: 1.0000e300 is beyond 1e12",
            ],
        ),
        (
            "[identification]\nn_speeds = 100000",
            SIM,
            OPEN,
            "n_speeds",
            &["identification.n_speeds", "more than 200"],
        ),
        (
            "[identification]\nbreakaway_threshold_rad = 1e308",
            SIM,
            OPEN,
            "threshold",
            &[
                "identification.breakaway_threshold_rad",
                "1.0000e308",
                "below max_amplitude_rad",
            ],
        ),
    ];
    for (top, sim, ctrl, file, needles) in cases {
        let p = scenario(&d, &format!("{file}.toml"), top, sim, ctrl);
        let o = check(&p);
        let msg = text(&o);
        assert_eq!(o.status.code(), Some(2), "{file}: {msg}");
        assert!(msg.contains(&format!("{file}.toml")), "{file}: {msg}");
        for n in *needles {
            assert!(msg.contains(n), "{file}: lacks {n:?}: {msg}");
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// k = 1e6 N·m/rad with Δt = 1e-3 s: far beyond the explicit limit. `check` says so (rc 1)
/// with the estimate, and `run` names the cause when it diverges.
#[test]
fn step_beyond_the_stability_limit_is_an_error_with_the_estimate() {
    let d = tmp("stiff");
    let p = scenario(
        &d,
        "stiff.toml",
        "[plant.robot.joints.shoulder]\nstiffness = 1e6",
        "dt = 1e-3\nduration = 0.05",
        OPEN,
    );
    let o = check(&p);
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(1), "{msg}");
    // ω = √(1e6 (1/0.011 + 1/D)) ≥ √(1e6/0.011) = 9535 rad/s, so Δt_max ≤ 2.83/9535 = 3.0e-4 s.
    assert!(msg.contains("exceeds the largest stable step"), "{msg}");
    assert!(msg.contains("joint 'shoulder'"), "{msg}");
    let o = bin()
        .arg("run")
        .arg(&p)
        .args(["--quiet", "--out"])
        .arg(d.join("out"))
        .output()
        .unwrap();
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(1), "{msg}");
    assert!(
        msg.contains("UNSTABLE") && msg.contains("likely cause"),
        "{msg}"
    );
    // The shipped scenarios are inside their limit.
    for f in [
        "trlfj_swarm.toml",
        "trlfj_composite.toml",
        "srlfj_work_energy.toml",
    ] {
        let o = check(&root().join("scenarios").join(f));
        assert!(o.status.success(), "{f}: {}", text(&o));
        assert!(text(&o).contains("largest stable Δt"), "{f}: {}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bench_with_zero_steps_is_refused() {
    let o = bin().args(["bench", "--steps", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--steps must be ≥ 1"), "{}", text(&o));
}

#[test]
fn a_urdf_given_to_run_gets_a_hint() {
    let o = bin()
        .arg("run")
        .arg(root().join("urdf/trlfj.urdf"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // The kind is named, what `run` wants, and where a robot goes instead.
    assert!(text(&o).contains("this is a robot"), "{}", text(&o));
    assert!(text(&o).contains("wants a scenario"), "{}", text(&o));
    assert!(text(&o).contains("flexarm check"), "{}", text(&o));
    // The same robot under a .toml name.
    let d = tmp("xml");
    let p = d.join("robot.toml");
    std::fs::copy(root().join("urdf/trlfj.urdf"), &p).unwrap();
    let o = bin().arg("run").arg(&p).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    // The kind is told by the content, not the extension.
    assert!(text(&o).contains("this is a robot (URDF"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&d);
}

/// `robot = "/dev/urandom"` and a 2 MB one-line scenario: short errors, bounded memory.
#[test]
fn endless_and_huge_inputs_give_short_errors() {
    let d = tmp("huge");
    let p = d.join("u.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"u\"\nrobot = \"/dev/urandom\"\n[simulation]\n{SIM}\n[controller]\n{OPEN}\n"
        ),
    )
    .unwrap();
    let o = check(&p);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("larger than the 16 MiB limit"),
        "{}",
        text(&o)
    );
    let p = d.join("big.toml");
    std::fs::write(&p, format!("name = \"{}", "x".repeat(2_000_000))).unwrap();
    let o = check(&p);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("larger than the 1 MiB limit"),
        "{}",
        text(&o)
    );
    assert!(text(&o).len() < 1000);
    // Below the cap, the parser's quote of the bad line is shortened.
    std::fs::write(&p, format!("name = \"{}", "x".repeat(500_000))).unwrap();
    let o = check(&p);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).len() < 2000, "{} bytes", text(&o).len());
    let _ = std::fs::remove_dir_all(&d);
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Peak |column| of timeseries.csv.
fn peak(dir: &Path, col: &str) -> f64 {
    let mut r = csv::Reader::from_path(dir.join("timeseries.csv")).unwrap();
    let i = r.headers().unwrap().iter().position(|h| h == col).unwrap();
    r.records()
        .map(|x| x.unwrap()[i].parse::<f64>().unwrap_or(0.0).abs())
        .fold(0.0, f64::max)
}

/// 30 N·m open loop on the shoulder (URDF effort 20 N·m, velocity 10 rad/s, position ±3.1416
/// rad): the applied torque is saturated at 20 N·m by default (30 with the option off), every
/// violation is in summary.json, and the run stops once the link is beyond its limits by more
/// than their span instead of running on.
/// The URDF's limit as written in trlfj.urdf (not π).
#[allow(clippy::approx_constant)]
const URDF_LIMIT: f64 = 3.1416;

#[test]
fn urdf_limits_are_enforced_and_reported() {
    let d = tmp("limits");
    let sc = scenario(
        &d,
        "l.toml",
        "",
        "dt = 1e-4\nduration = 0.3",
        "kind = \"open_loop\"\ntorque = { shoulder = 30.0 }",
    );
    let out = d.join("sat");
    let o = bin()
        .arg("run")
        .arg(&sc)
        .args(["--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("limit: joint 'shoulder' effort 30 N·m"),
        "{}",
        text(&o)
    );
    let applied = peak(&out, "tau_motor.shoulder");
    assert!((applied - 20.0).abs() < 1e-9, "{applied}");
    let s = summary(&out);
    let v = s["limit_violations"].as_array().unwrap();
    let effort = v.iter().find(|x| x["kind"] == "effort").unwrap();
    assert_eq!(effort["joint"], "shoulder");
    assert_eq!(effort["t_s"], 0.0);
    assert_eq!(
        (effort["value"].as_f64(), effort["limit"].as_f64()),
        (Some(30.0), Some(20.0))
    );
    assert_eq!(effort["saturated"], true);
    // 0.3 s of 20 N·m stays inside ±3.1416 rad and 10 rad/s: no other violation.
    assert_eq!(v.len(), 1, "{v:?}");
    // Off: the full 30 N·m is applied.
    let out2 = d.join("nosat");
    let o = bin()
        .arg("run")
        .arg(&sc)
        .args(["--quiet", "--ignore-effort-limits", "--out"])
        .arg(&out2)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!((peak(&out2, "tau_motor.shoulder") - 30.0).abs() < 1e-9);
    assert_eq!(summary(&out2)["limit_violations"][0]["saturated"], false);
    // Long enough to leave the position limits far behind: stopped there, reported.
    let out3 = d.join("far");
    let o = bin()
        .arg("run")
        .arg(&sc)
        .args(["--quiet", "--duration", "3", "--out"])
        .arg(&out3)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&out3);
    assert_eq!(s["stable"], false);
    let u = &s["unstable"];
    assert_eq!(u["joint"], "shoulder");
    assert!(
        u["what"]
            .as_str()
            .unwrap()
            .contains("beyond its URDF position limits"),
        "{u}"
    );
    assert!(u["t"].as_f64().unwrap() < 3.0);
    assert!(peak(&out3, "q_link.shoulder") < 3.0 * URDF_LIMIT + 1.0);
    let v = s["limit_violations"].as_array().unwrap();
    let pos = v
        .iter()
        .find(|x| x["kind"] == "position")
        .expect("position violation");
    assert_eq!(pos["limit"].as_f64(), Some(URDF_LIMIT));
    assert!(pos["value"].as_f64().unwrap() > URDF_LIMIT);
    assert!(pos["t_s"].as_f64().unwrap() < u["t"].as_f64().unwrap());
    assert!(
        text(&o).contains("limit: joint 'shoulder' position 3.1418 rad"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn check_warns_when_the_controller_will_exceed_the_limits() {
    let d = tmp("warn");
    let p = scenario(
        &d,
        "w.toml",
        "",
        SIM,
        "kind = \"open_loop\"\ntorque = { shoulder = 30.0 }",
    );
    let o = check(&p);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("warning: joint 'shoulder': the open-loop torque reaches 30.0 N·m"),
        "{t}"
    );
    assert!(t.contains("ok (1 warning)"), "{t}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn run_overrides_duration_dt_and_set() {
    let d = tmp("overrides");
    let sc = scenario(&d, "o.toml", "", SIM, OPEN);
    let out = d.join("out");
    let o = bin()
        .arg("run")
        .arg(&sc)
        .args([
            "--quiet",
            "--duration",
            "0.02",
            "--dt",
            "2e-4",
            "--set",
            "robot.joints.shoulder.stiffness=20",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&out);
    assert_eq!(s["simulated_s"].as_f64(), Some(0.02));
    assert_eq!(s["dt_s"].as_f64(), Some(2e-4));
    assert_eq!(s["steps"].as_u64(), Some(100));
    // A path that does not exist is refused with the nearest valid ones.
    let o = bin()
        .arg("run")
        .arg(&sc)
        .args(["--set", "robot.joints.shoulder.stifness=20", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("robot.joints.shoulder.stiffness"),
        "{}",
        text(&o)
    );
    let o = bin()
        .arg("run")
        .arg(&sc)
        .args(["--set", "simulation.dt", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(text(&o).contains("expected PATH=VALUE"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&d);
}

/// No Rust debug text or doubled words in what `check` prints.
#[test]
fn check_output_reads_as_text() {
    for f in [
        "urdf/srlfj.urdf",
        "urdf/trlfj.urdf",
        "scenarios/trlfj_swarm.toml",
    ] {
        let o = check(&root().join(f));
        let t = text(&o);
        assert!(o.status.success(), "{t}");
        for bad in ["Lugre", "(Revolute", "Some(", "{ ", "joint joint"] {
            assert!(!t.contains(bad), "{f}: {bad:?} in {t}");
        }
    }
}
