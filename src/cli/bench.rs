//! `flexarm bench`: a quick built-in throughput measurement (no criterion needed), printed as a
//! table. All numbers of one call are measured side by side in the same process; use
//! `cargo bench` for statistically careful figures.

use crate::dynamics::{Dynamics, Integrator, RotorCoupling, Simulator};
use crate::model::{Model, urdf};
use crate::scenario::BUILTIN_URDF;
use std::sync::Arc;
use std::time::Instant;

/// One measured case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchRow {
    /// What was run.
    pub case: String,
    /// Simulated steps per wall-clock second (best of the repetitions).
    pub steps_per_s: f64,
    /// Wall-clock time per step, µs.
    pub us_per_step: f64,
}

fn time_steps(model: Model, variant: RotorCoupling, tau: &[f64], steps: usize, reps: usize) -> f64 {
    let d = Dynamics::new(Arc::new(model), variant).expect("variant applies to the built-in arms");
    let mut sim = Simulator::new(d, Integrator::Rk4, 1e-4);
    let init = sim.rest_state();
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let mut s = init.clone();
        let t0 = Instant::now();
        for _ in 0..steps {
            sim.step(&mut s, tau);
        }
        best = best.min(t0.elapsed().as_secs_f64());
        std::hint::black_box(&s);
    }
    best / steps as f64
}

/// Runs the benchmark: the app.II open-loop rollout per rotor-coupling variant and the TRLFJ
/// with and without its LuGre friction (RK4, Δt = 1e-4 s).
pub fn run(steps: usize, reps: usize) -> Vec<BenchRow> {
    let row = |case: String, per_step: f64| BenchRow {
        case,
        steps_per_s: 1.0 / per_step,
        us_per_step: per_step * 1e6,
    };
    let appii =
        urdf::load_str(BUILTIN_URDF, "builtin:urdf/trlfj_appII.urdf").expect("built-in URDF");
    let mut out = vec![];
    for v in [
        RotorCoupling::Reduced,
        RotorCoupling::Full,
        RotorCoupling::Thesis,
    ] {
        let t = time_steps(appii.clone(), v, &[0.3, 0.1], steps, reps);
        out.push(row(format!("app.II open loop, {v}, RK4 1e-4 s"), t));
    }
    let trlfj = urdf::load_str(TRLFJ, "builtin:urdf/trlfj.urdf").expect("built-in URDF");
    let bare = trlfj.with_joints_edited(|_, j| j.friction = None);
    let t0 = time_steps(bare, RotorCoupling::Full, &[1.5, 0.5], steps, reps);
    let t1 = time_steps(trlfj, RotorCoupling::Full, &[1.5, 0.5], steps, reps);
    out.push(row("TRLFJ open loop, full, no friction".into(), t0));
    out.push(row("TRLFJ open loop, full, 2 LuGre joints".into(), t1));
    out.push(BenchRow {
        case: "cost of one LuGre joint per step".into(),
        steps_per_s: f64::NAN,
        us_per_step: (t1 - t0) / 2.0 * 1e6,
    });
    let sw = crate::scenario::parse_spec(SWARM, "builtin:scenarios/trlfj_swarm.toml")
        .and_then(|spec| {
            crate::scenario::Scenario::assemble(
                spec,
                "builtin:scenarios/trlfj_swarm.toml".into(),
                urdf::load_str(TRLFJ, "builtin:urdf/trlfj.urdf").expect("built-in URDF"),
            )
        })
        .expect("built-in scenario");
    let sps = closed_loop_steps_per_s(&sw, reps);
    out.push(BenchRow {
        case: "TRLFJ closed loop, swarm + LuGre-PD, realistic".into(),
        steps_per_s: sps,
        us_per_step: 1e6 / sps,
    });
    out
}

const TRLFJ: &str = include_str!("../../urdf/trlfj.urdf");
const SWARM: &str = include_str!("../../scenarios/trlfj_swarm.toml");

/// Closed-loop rollout of a scenario (metrics only, no recording): steps/s of the best of
/// `reps` runs, one thread.
pub fn closed_loop_steps_per_s(sc: &crate::scenario::Scenario, reps: usize) -> f64 {
    use crate::scenario::runner;
    let opts = runner::RunOptions {
        progress: false,
        record: runner::Recording::Off,
        no_histories: true,
    };
    let mut best: f64 = 0.0;
    for _ in 0..reps {
        let r = runner::run(sc, opts).expect("the built-in scenario runs");
        best = best.max(r.summary.steps as f64 / r.summary.wall_time_s);
    }
    best
}
