//! `flexarm tune`: the bounded ask/tell CMA-ES wrapper, tune runs on a tiny scenario, and
//! the validation of tune files.

use flexarm::batch::tune::{AskTell, BoundedCmaes, BoundedVar};

/// Minimizes `f` with the bounded wrapper for `gens` generations; the best point and value.
fn minimize(
    vars: &[BoundedVar],
    pop: Option<usize>,
    seed: u64,
    gens: usize,
    f: impl Fn(&[f64]) -> f64,
) -> (Vec<f64>, f64, usize) {
    let mut es = BoundedCmaes::new(vars, pop, seed).unwrap();
    let mut best = (vec![], f64::INFINITY);
    let mut evals = 0;
    for _ in 0..gens {
        let Some(pts) = es.ask().unwrap() else { break };
        let vals: Vec<f64> = pts.iter().map(|x| f(x)).collect();
        evals += vals.len();
        for (x, v) in pts.iter().zip(&vals) {
            for (xi, b) in x.iter().zip(vars) {
                assert!(
                    (b.lo..=b.hi).contains(xi),
                    "{xi} outside [{}, {}]",
                    b.lo,
                    b.hi
                );
            }
            if *v < best.1 {
                best = (x.clone(), *v);
            }
        }
        es.tell(&vals).unwrap();
    }
    (best.0, best.1, evals)
}

#[test]
fn bounded_cmaes_finds_interior_and_boundary_minima() {
    // Shifted, badly scaled quadratic: minimum at (30, 0.7) inside the box, and the third
    // variable's unconstrained minimum (−5) lies below its bound 0, so the answer is x = 0.
    let vars = [
        BoundedVar {
            lo: 0.0,
            hi: 200.0,
            x0: 20.0,
            sigma0: 0.3,
        },
        BoundedVar {
            lo: 0.5,
            hi: 2.0,
            x0: 1.0,
            sigma0: 0.3,
        },
        BoundedVar {
            lo: 0.0,
            hi: 10.0,
            x0: 5.0,
            sigma0: 0.1,
        },
    ];
    let f = |x: &[f64]| {
        ((x[0] - 30.0) / 200.0).powi(2) + 10.0 * (x[1] - 0.7).powi(2) + (x[2] + 5.0).powi(2) - 25.0
    };
    let (x, v, evals) = minimize(&vars, Some(10), 7, 150, f);
    assert!((x[0] - 30.0).abs() < 0.5, "{x:?}");
    assert!((x[1] - 0.7).abs() < 0.01, "{x:?}");
    assert!(x[2] < 1e-3, "{x:?}");
    assert!(v < 1e-4, "{v} after {evals} evaluations");
}

#[test]
fn ask_tell_is_deterministic_and_matches_the_crate() {
    // The replaying adapter samples exactly what the crate's own `next()` loop samples.
    let sphere = |x: &cmaes::DVector<f64>| x.iter().map(|v| (v - 1.0) * (v - 1.0)).sum::<f64>();
    let mut crate_points = vec![];
    {
        let mut cm = cmaes::CMAESOptions::new(vec![0.0; 3], 0.5)
            .population_size(6)
            .seed(42)
            .build(|x: &cmaes::DVector<f64>| {
                crate_points.push(x.as_slice().to_vec());
                sphere(x)
            })
            .unwrap();
        for _ in 0..8 {
            assert!(cm.next().is_none());
        }
    }
    let mut at = AskTell::new(vec![0.0; 3], 0.5, Some(6), 42).unwrap();
    let mut ours = vec![];
    for _ in 0..8 {
        let pts = at.ask().unwrap().unwrap();
        assert_eq!(
            at.ask().unwrap().unwrap(),
            pts,
            "asking twice gives the same points"
        );
        let vals: Vec<f64> = pts
            .iter()
            .map(|p| sphere(&cmaes::DVector::from(p.clone())))
            .collect();
        at.tell(&vals).unwrap();
        ours.extend(pts);
    }
    assert_eq!(ours, crate_points);
    assert!(at.tell(&[1.0]).is_err(), "tell without ask");
}

#[test]
fn bounded_var_validation_and_reflection() {
    let ok = BoundedVar {
        lo: 0.0,
        hi: 2.0,
        x0: 0.5,
        sigma0: 0.3,
    };
    assert!(ok.validate().is_ok());
    for (v, what) in [
        (
            BoundedVar {
                lo: 2.0,
                hi: 0.0,
                ..ok
            },
            "reversed",
        ),
        (
            BoundedVar {
                lo: 1.0,
                hi: 1.0,
                x0: 1.0,
                ..ok
            },
            "empty",
        ),
        (BoundedVar { lo: f64::NAN, ..ok }, "finite"),
        (BoundedVar { x0: 3.0, ..ok }, "outside"),
        (BoundedVar { sigma0: 0.0, ..ok }, "sigma0"),
    ] {
        let e = v.validate().unwrap_err();
        assert!(e.contains(what), "{e}");
    }
    // y = 0.25 → 0.5, y = 1.25 → mirrored at hi → 1.5, y = −0.25 → mirrored at lo → 0.5.
    assert!((ok.from_unit(0.25) - 0.5).abs() < 1e-12);
    assert!((ok.from_unit(1.25) - 1.5).abs() < 1e-12);
    assert!((ok.from_unit(-0.25) - 0.5).abs() < 1e-12);
    assert!((ok.from_unit(ok.to_unit(1.3)) - 1.3).abs() < 1e-12);
}
