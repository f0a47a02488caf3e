use rapier_proto::*;
fn maxerr(a: &[[f64; 5]], b: &[[f64; 5]]) -> (f64, f64) {
    let (mut el, mut em) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        el = el.max((x[1] - y[1]).abs()).max((x[3] - y[3]).abs());
        em = em.max((x[2] - y[2]).abs()).max((x[4] - y[4]).abs());
    }
    (el, em)
}
macro_rules! runall { ($m:ident, $label:expr, $refr:expr, $dts:expr, $n:expr, $tau:expr) => {{
    use $m::*;
    let p = ArmParams { k: 30.0, j: 1e-3, n: $n };
    for cons in [Construction::RotorChainSpring, Construction::RotorChainExplicit, Construction::RotorChainSplit(0.25), Construction::RotorChainSplit(0.5), Construction::LoopImpulseSpring] {
        for &dt in $dts {
            let t = std::time::Instant::now();
            let (el, em, _) = run_app2(cons, dt, $refr, &p, 2.0, $tau);
            println!("{:4} N={:<3} {:24} dt={:7.1e}  max|Δq_link|={:.3e}  max|Δq_motor|={:.3e}  ({:.2}s)", $label, $n, format!("{cons:?}"), dt, el, em, t.elapsed().as_secs_f64());
        }
    }
}}}
fn main() {
    let refr = read_ref("ref_appII_full.csv");
    // 1. my independent Lagrangian vs flexarm's reference (validates the model reading)
    let nat = p64::native::run(&p64::native::P { k: 30.0, j: 1e-3, n: 1.0 }, [0.3, 0.1], 1e-5, 2.0);
    let (el, em) = maxerr(&nat, &refr);
    println!("native Lagrangian RK4 dt=1e-5 N=1 vs flexarm ref: link {el:.3e} motor {em:.3e}");
    let dts: &[f64] = &[1e-3, 1e-4];
    runall!(p64, "f64", &refr, dts, 1.0, [0.3, 0.1]);
    runall!(p32, "f32", &refr, dts, 1.0, [0.3, 0.1]);
    // 2. geared rotors N = 50 (J link side = 1e-3 kept, so J/N = 2e-5): vs native Lagrangian
    let refn = p64::native::run(&p64::native::P { k: 30.0, j: 1e-3, n: 50.0 }, [0.3, 0.1], 1e-5, 2.0);
    let ref1 = p64::native::run(&p64::native::P { k: 30.0, j: 1e-3, n: 1.0 }, [0.3, 0.1], 1e-5, 2.0);
    let (el, em) = maxerr(&refn, &ref1);
    println!("native N=50 vs N=1 (size of the coupling effect): link {el:.3e} motor {em:.3e}");
    runall!(p64, "f64", &refn, &[1e-4], 50.0, [0.3, 0.1]);
    // 3. stability at dt = 1/60 (no reference: report boundedness vs native RK4 fine)
    for cons in [p64::Construction::RotorChainSpring, p64::Construction::RotorChainSplit(0.25), p64::Construction::RotorChainSplit(0.5), p64::Construction::RotorChainExplicit] {
        let p = p64::ArmParams { k: 30.0, j: 1e-3, n: 1.0 };
        let mut arm = p64::Arm::new_app2(cons, 1.0 / 60.0, &p);
        for _ in 0..120 { arm.step([0.3, 0.1]); }
        let (q1, t1, _, _) = arm.state(0);
        let (q2, t2, _, _) = arm.state(1);
        let rf = refr[2000];
        println!("dt=1/60 {:24} t=2s: q1={q1:.4} θ1={t1:.4} q2={q2:.4} θ2={t2:.4}   (ref {:.4} {:.4} {:.4} {:.4})", format!("{cons:?}"), rf[1], rf[2], rf[3], rf[4]);
    }
}
