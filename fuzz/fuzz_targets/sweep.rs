//! The sweep-file loader on arbitrary text. The loader reads a file and its base scenario
//! beside it, so each input is written into a private copy of `scenarios/` and `urdf/`
//! (made once per process); `base = "trlfj_swarm.toml"` in an input names a real scenario.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

fn workdir() -> &'static PathBuf {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| {
        let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let d = std::env::temp_dir().join(format!("flexarm-fuzz-sweep-{}", std::process::id()));
        for sub in ["scenarios", "urdf"] {
            std::fs::create_dir_all(d.join(sub)).expect("temp dir");
            for e in std::fs::read_dir(repo.join(sub)).expect("repo files") {
                let p = e.expect("entry").path();
                std::fs::copy(&p, d.join(sub).join(p.file_name().expect("name"))).expect("copy");
            }
        }
        d.join("scenarios")
    })
}

fuzz_target!(|data: &[u8]| {
    let p = workdir().join("fuzz_input.toml");
    std::fs::write(&p, data).expect("write input");
    let _ = flexarm::batch::sweep::SweepSpec::load(&p);
});
