//! The batched piezo kernel allocates nothing per rollout once its scratch exists
//! (`flexarm::piezo::batch::rollout`), for every law, with and without delay and saturation.

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocs;
use flexarm::piezo::batch::{ConfigSpec, ConfigTable, Law, Rollout, Scratch, filter_step, rollout};
use flexarm::piezo::{FlpFile, Mount, Sensor};

#[test]
fn piezo_rollouts_allocate_nothing() {
    let spec = ConfigSpec {
        file: FlpFile::builtin(),
        mount: Mount::Clamped,
        elements: 40,
        patch_elements: 4,
        sensor: Sensor::MidPatch,
        modes: 6,
        zeta: 0.01,
        dt_s: 2e-4,
        tip_deflection_m: 0.01,
    };
    let table = ConfigTable::build(&spec, &[0, 10]).unwrap();
    let mut s = Scratch::default();
    for (law, gain) in [(Law::P, -1e6), (Law::Rate, 500.0), (Law::Ppf, 5e5)] {
        for d in [0, 5] {
            for v_max in [100.0, f64::INFINITY] {
                let r = Rollout {
                    node: 1,
                    law,
                    gain,
                    delay_samples: d,
                    v_max,
                    ppf_omega: table.nodes[1].omega[0],
                    ppf_zeta: 0.3,
                };
                let f = filter_step(&r, spec.dt_s);
                let before = allocs();
                let m = rollout(&table.nodes[1], &r, &f, 5000, spec.dt_s, &mut s);
                let n = allocs() - before;
                assert_eq!(n, 0, "{law:?} d {d} v_max {v_max}: {n} allocations ({m:?})");
                assert!(m.steps == 5000 || m.diverged_at_s.is_some(), "{m:?}");
            }
        }
    }
}
