//! `flexarm reproduce --quick`: the verdict table itself (which thesis conclusions hold, which
//! do not, which cannot follow from the documented design), and run folders that repeat.
// Runs the `flexarm` binary or its command-line modules: needs the `cli` feature.
#![cfg(feature = "cli")]

use std::path::Path;
use std::process::Command;

/// The quick run's verdicts, in order: (start of the conclusion, verdict label). A change of
/// any verdict must show here. The labels are the three kinds of `reproduce::Status`.
const EXPECTED: &[(&str, &str)] = &[
    (
        "the gains chosen from the rigid error equation (8)",
        "holds",
    ),
    ("composite beats rigid at [1, 1]", "holds"),
    (
        "(follows from the thesis' design) at [1, 1] the rigid shoulder error is at least",
        "holds",
    ),
    (
        "with direct-drive rotors, the full-coupling composite",
        "holds",
    ),
    (
        "a composite controller built on the full rotor-coupling model",
        "holds",
    ),
    ("swarm tracks every amplitude stably", "holds"),
    (
        "swarm max tip error ≥ 3× smaller than rigid",
        "does not hold",
    ),
    ("order 9: WE SSE below LuGre SSE", "not reproducible"),
    ("order 9: the energy-balance b beats", "does not hold"),
    ("composite + WE beats rigid + WE", "does not hold"),
];

fn run(args: &[&str], dir: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(args)
        .arg(dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn reproduce_quick_gives_the_expected_verdicts_and_rerunnable_folders() {
    let dir = std::env::temp_dir().join(format!("flexarm-reproduce-{}", std::process::id()));
    let stdout = run(&["reproduce", "--quick", "--out"], &dir);
    println!("{stdout}");
    let md = std::fs::read_to_string(dir.join("reproduce.md")).unwrap();
    assert!(md.contains("| table | thesis conclusion | verdict here |"));
    let mut rd = csv::Reader::from_path(dir.join("verdicts.csv")).unwrap();
    let verdicts: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    let got: Vec<(String, String)> = verdicts
        .iter()
        .map(|v| (v[1].to_string(), v[2].to_string()))
        .collect();
    assert_eq!(got.len(), EXPECTED.len(), "verdicts: {got:#?}");
    for ((conclusion, verdict), (want_c, want_v)) in got.iter().zip(EXPECTED) {
        assert!(
            conclusion.starts_with(want_c),
            "expected '{want_c}…', got '{conclusion}'"
        );
        let ok = match *want_v {
            "not reproducible" => {
                verdict.starts_with("not reproducible from the documented design (")
            }
            v => verdict == v,
        };
        assert!(ok, "'{conclusion}': expected {want_v}, got {verdict}");
    }
    for v in &verdicts {
        assert!(!v[3].contains("NaN"), "NaN in the evidence: {v:?}");
    }
    let rows = std::fs::read_to_string(dir.join("reproduce.csv")).unwrap();
    assert!(!rows.contains("NaN"));
    // The motor-loop evidence behind the velocity estimate: the chosen 25 Hz filtered
    // difference keeps the shoulder torque below the 20 N·m amplifier limit (peak 16.1 N·m)
    // with less chatter than the old 50 Hz filter, which saturates it (peak = limit).
    let mut rd = csv::Reader::from_path(dir.join("reproduce.csv")).unwrap();
    let motor: Vec<(String, Vec<f64>)> = rd
        .records()
        .map(|r| r.unwrap())
        .filter(|r| r[0].starts_with("plant: shoulder motor loop"))
        .map(|r| {
            let nums = r[4]
                .split(['/', ';'])
                .filter_map(|x| x.trim().parse::<f64>().ok())
                .collect();
            (r[1].to_string(), nums)
        })
        .collect();
    let get = |case: &str| {
        motor
            .iter()
            .find(|(c, _)| c == case)
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| panic!("no motor-loop row '{case}' in {motor:?}"))
    };
    let (new, old) = (
        get("filtered difference 25 Hz"),
        get("filtered difference 50 Hz"),
    );
    assert!(
        new[0] < 20.0 - 1.0 && (old[0] - 20.0).abs() < 1e-9,
        "{new:?} vs {old:?}"
    );
    assert!(new[2] < 0.6 * old[2], "chatter {} vs {}", new[2], old[2]);
    // … without losing tracking (max normalized errors within 10 % of the old ones).
    assert!(
        new[3] < 1.1 * old[3] && new[4] < 1.1 * old[4],
        "{new:?} vs {old:?}"
    );
    assert!(md.contains("![") && dir.join("figures").join("bars_1.png").exists());
    // Every run folder holds its scenario, the URDF it names (no absolute path) and plots.
    let case = dir.join("trlfj_composite_1_1");
    let toml = std::fs::read_to_string(case.join("scenario.toml")).unwrap();
    assert!(toml.contains("robot = \"trlfj.urdf\""), "{toml}");
    assert!(!toml.contains(env!("CARGO_MANIFEST_DIR")));
    assert!(case.join("trlfj.urdf").exists() && case.join("angles.png").exists());
    // … and repeats: `flexarm run` of the folder's scenario gives the same metrics, also for
    // the direct-drive variant (a `[robot_edits]` table, not an edited URDF).
    for name in [
        "trlfj_composite_1_1",
        "trlfj_direct_drive_composite_model_full",
    ] {
        let case = dir.join(name);
        let again = dir.join(format!("{name}_again"));
        let scenario = case.join("scenario.toml");
        let s = scenario.to_str().unwrap();
        run(&["run", s, "--quiet", "--out"], &again);
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(case.join("summary.json")).unwrap())
                .unwrap();
        let b: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(again.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(a["joints"], b["joints"], "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
