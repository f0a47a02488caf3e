//! The scenario parser and validator on arbitrary text, against the built-in robot (the
//! app.II TRLFJ), then what `flexarm check` computes on an accepted scenario.
#![no_main]

use flexarm::model::{Model, urdf};
use flexarm::scenario::{BUILTIN_URDF, Scenario, checks, parse_spec};
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| urdf::load_str(BUILTIN_URDF, "builtin.urdf").expect("built-in URDF"))
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(spec) = parse_spec(text, "fuzz.toml") else { return };
    if let Ok(sc) = Scenario::assemble(spec, "fuzz.toml".into(), model().clone()) {
        let _ = checks::step_problem(&sc);
        let _ = checks::limit_warnings(&sc);
    }
});
