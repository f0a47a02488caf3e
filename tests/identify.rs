//! Friction identification on the simulated plant recovers the plant's true parameters.

use flexarm::identify::{identify_friction, report};
use flexarm::scenario::{Scenario, parse_spec};
use std::path::Path;

fn scenario(realistic: bool) -> Scenario {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let p = root.join("scenarios/trlfj_identify.toml");
    let mut text = std::fs::read_to_string(&p).unwrap();
    if !realistic {
        text = text
            .lines()
            .filter(|l| {
                !l.starts_with("encoder_resolution_rad") && !l.starts_with("velocity_filter_hz")
            })
            .collect::<Vec<_>>()
            .join("\n");
    }
    let spec = parse_spec(&text, "trlfj_identify.toml").unwrap();
    let model = flexarm::model::urdf::load_file(&root.join("urdf/trlfj.urdf")).unwrap();
    Scenario::assemble(spec, p.display().to_string(), model).unwrap()
}

fn check(realistic: bool, tol_pct: f64) {
    let sc = scenario(realistic);
    let spec = sc.spec.identification.clone().unwrap();
    let ids = identify_friction(&sc, &spec).unwrap();
    let reps = report::reports(&ids);
    println!("realistic sensors: {realistic}\n{}", report::table(&reps));
    assert_eq!(reps.len(), 2);
    for r in &reps {
        for b in &r.branches {
            let e = b.rel_err_pct.expect("fit against a known truth");
            for (k, v) in e.iter().enumerate() {
                assert!(
                    v.abs() < tol_pct,
                    "{} {} parameter {k}: {v:+.2} % (tolerance {tol_pct} %)",
                    r.joint,
                    b.sign
                );
            }
            let rms = b.rms_vs_truth_nm.unwrap();
            assert!(
                rms.is_finite() && rms < 0.05,
                "{} {}: RMS {rms}",
                r.joint,
                b.sign
            );
            let a = b.breakaway_nm.expect("the ramp breaks the joint loose");
            let s = b.breakaway_truth_nm.unwrap();
            // The ramp overshoots the stiction level by the creep needed to pass the motion
            // threshold: δ ≈ sqrt(2 c_m rate threshold), under 6 % for these settings.
            assert!(
                a >= s * 0.99 && a < s * 1.06,
                "{} {}: breakaway {a} vs stiction {s}",
                r.joint,
                b.sign
            );
        }
    }
}

#[test]
fn identification_recovers_the_presets_with_ideal_sensors() {
    check(false, 5.0);
}

#[test]
fn identification_recovers_the_presets_with_realistic_sensors() {
    check(true, 10.0);
}
