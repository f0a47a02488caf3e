//! `flexarm identify friction` stopped by the user (Ctrl-C) keeps what finished: the points of
//! the finished experiments (the same as a run of just those experiments), the fits where a
//! branch has enough points, and a summary marked `"interrupted": true`.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use flexarm::identify::{
    IdentifyError, friction_points, identify_friction, identify_friction_cancellable, report,
};
use flexarm::scenario::{Scenario, parse_spec};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// The shipped identification scenario with `speeds` instead of its 20 log-spaced ones (and
/// only `joints`).
fn scenario(speeds: &[f64], joints: &[&str]) -> Scenario {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = root.join("scenarios/trlfj_identify.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut spec = parse_spec(&text, "trlfj_identify.toml").unwrap();
    let id = spec.identification.as_mut().unwrap();
    id.speeds = Some(speeds.to_vec());
    id.joints = Some(joints.iter().map(|s| s.to_string()).collect());
    let model = flexarm::model::urdf::load_file(&root.join("urdf/trlfj.urdf")).unwrap();
    Scenario::assemble(spec, p.display().to_string(), model).unwrap()
}

/// Cancels after `after` experiments; returns the error's parts.
fn cancelled_after(
    sc: &Scenario,
    after: usize,
) -> (
    Vec<flexarm::identify::JointIdentification>,
    String,
    usize,
    usize,
) {
    let spec = sc.spec.identification.clone().unwrap();
    let cancel = AtomicBool::new(false);
    let err = identify_friction_cancellable(
        sc,
        &spec,
        &mut |_, done| {
            if done >= after {
                cancel.store(true, Ordering::SeqCst);
            }
        },
        Some(&cancel),
    )
    .expect_err("cancelled");
    let msg = err.to_string();
    let IdentifyError::Interrupted {
        partial,
        joint,
        done,
        total,
    } = err
    else {
        panic!("expected Interrupted, got {msg}");
    };
    assert!(
        msg.contains(&joint) && msg.contains(&format!("{done} of {total}")),
        "{msg}"
    );
    (partial, joint, done, total)
}

#[test]
fn interrupted_during_the_speeds_keeps_the_finished_experiments() {
    let speeds = [0.05, 0.1, 0.2, 0.8, 1.5];
    let sc = scenario(&speeds, &["shoulder", "elbow"]);
    let (partial, joint, done, total) = cancelled_after(&sc, 2);
    assert_eq!(joint, "shoulder");
    assert_eq!(done, 2, "two speed experiments finished");
    assert_eq!(total, 2 * (speeds.len() + 2));
    assert_eq!(partial.len(), 1, "the elbow never started");
    let id = &partial[0];
    // Independent check: the identification of just the two finished speeds gives the same
    // points (each experiment starts from a fresh plant, so the cut loses nothing).
    // (`friction_points` takes the spec as given; a scenario needs ≥ 5 speeds.)
    let mut two = sc.spec.identification.clone().unwrap();
    two.speeds = Some(speeds[..2].to_vec());
    let full = friction_points(&sc, &two, 0).unwrap();
    assert!(!id.points.is_empty());
    assert_eq!(id.points.len(), full.len());
    for (a, b) in id.points.iter().zip(&full) {
        assert_eq!(
            (a.v, a.tau, a.v_ref, a.samples),
            (b.v, b.tau, b.v_ref, b.samples)
        );
    }
    // Two speeds give 2 points per direction: fewer than the fit needs, and no breakaway ran.
    assert!(id.positive.is_none() && id.negative.is_none());
    assert!(id.breakaway_pos.is_none() && id.breakaway_neg.is_none());

    let dir = std::env::temp_dir().join(format!("flexarm-identify-cancel-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (files, summary) =
        report::write_run(&dir, &sc.spec.name, &partial, total, Some((&joint, done))).unwrap();
    assert!(files.iter().all(|f| f.exists()), "{files:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["interrupted"], true);
    assert_eq!(json["stopped_in_joint"], "shoulder");
    assert_eq!(json["experiments_done"], 2);
    assert_eq!(json["experiments_total"], total);
    let n_pos = id.points.iter().filter(|p| p.v > 0.0).count();
    assert_eq!(
        summary.joints[0].fit_positive,
        format!("too few points: {n_pos} of 5")
    );
    let mut rd = csv::Reader::from_path(dir.join("points.csv")).unwrap();
    assert_eq!(rd.records().count(), id.points.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn interrupted_in_the_second_joint_keeps_the_first_joints_fit() {
    // Six speeds → 6 inner segments per direction ≥ 5: the first joint is fitted.
    let speeds = [0.05, 0.1, 0.2, 0.4, 0.8, 1.5];
    let sc = scenario(&speeds, &["shoulder", "elbow"]);
    let per = speeds.len() + 2;
    let (partial, joint, done, total) = cancelled_after(&sc, per + 1);
    assert_eq!(joint, "elbow");
    assert_eq!(done, per + 1);
    assert_eq!(total, 2 * per);
    assert_eq!(partial.len(), 2);
    let first = &partial[0];
    assert!(
        first.positive.is_some() && first.negative.is_some(),
        "shoulder fitted"
    );
    assert!(first.breakaway_pos.is_some() && first.breakaway_neg.is_some());
    // The uninterrupted single-joint run gives the same shoulder result.
    let one = scenario(&speeds, &["shoulder"]);
    let full = identify_friction(&one, one.spec.identification.as_ref().unwrap()).unwrap();
    assert_eq!(
        first.positive.as_ref().unwrap().coulomb,
        full[0].positive.as_ref().unwrap().coulomb
    );
    assert_eq!(first.breakaway_pos, full[0].breakaway_pos);
    assert!(partial[1].positive.is_none(), "elbow: one speed only");
    let s = report::IdentifySummary::new(&sc.spec.name, &partial, total, Some((&joint, done)));
    assert!(s.interrupted);
    assert_eq!(s.joints[0].fit_positive, "fitted");
    assert_eq!(s.joints[0].breakaway_ramps, 2);
}

/// The binary on a real SIGINT: exit status 130 and the partial files with the summary marked.
#[cfg(unix)]
#[test]
fn sigint_to_the_binary_writes_partial_output_and_exits_130() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("flexarm-identify-sigint-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["identify", "friction"])
        .arg(root.join("scenarios/trlfj_identify.toml"))
        .arg("--out")
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The whole identification takes ≥ 3 s in release; the handler is installed within
    // milliseconds of the start (after loading the scenario and preparing the directory).
    std::thread::sleep(std::time::Duration::from_millis(800));
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted during joint"), "{err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["interrupted"], true);
    let done = json["experiments_done"].as_u64().unwrap();
    assert!(done < json["experiments_total"].as_u64().unwrap());
    assert!(dir.join("points.csv").exists() && dir.join(".flexarm-output").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
