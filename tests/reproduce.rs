//! `flexarm reproduce --quick` runs and gives every thesis conclusion a verdict.

use std::process::Command;

#[test]
fn reproduce_quick_writes_tables_with_a_verdict_per_conclusion() {
    let dir = std::env::temp_dir().join(format!("flexarm-reproduce-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_flexarm"))
        .args(["reproduce", "--quick", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{stdout}");
    let md = std::fs::read_to_string(dir.join("reproduce.md")).unwrap();
    assert!(md.contains("| table | thesis conclusion | holds here |"));
    let mut rd = csv::Reader::from_path(dir.join("verdicts.csv")).unwrap();
    let verdicts: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    // One case per thesis table in quick mode: ch.2 Table 3, ch.4 Tables 2 and 3, ch.3 Table 1.
    for table in [
        "ch.2 Table 3",
        "ch.4 Table 2",
        "ch.4 Table 3",
        "ch.3 Table 1",
    ] {
        assert!(
            verdicts.iter().any(|v| v[0].starts_with(table)),
            "no verdict for {table}"
        );
    }
    for v in &verdicts {
        assert!(
            v[2] == *"true" || v[2] == *"false",
            "verdict without pass/fail: {v:?}"
        );
        assert!(!v[3].contains("NaN"), "NaN in the evidence: {v:?}");
    }
    let rows = std::fs::read_to_string(dir.join("reproduce.csv")).unwrap();
    assert!(!rows.contains("NaN"));
    // Every case wrote its scenario and plots next to its results.
    let case = dir.join("trlfj_composite_1_1");
    assert!(case.join("scenario.toml").exists() && case.join("angles.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
