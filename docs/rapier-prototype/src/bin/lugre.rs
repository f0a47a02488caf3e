use rapier_proto::*;
fn main() {
    // trlfj-like numbers: fs 0.2, fc 0.15 N·m, vs 0.05 rad/s, σ0 1e6, σ1 ~ 2 sqrt(σ0 J), σ2 0.01
    for (lbl, f64run) in [("f64", true), ("f32", false)] {
        for sigma0 in [1e4, 1e6] {
            for realz in ["damping", "motor", "stick", "frloss"] {
                let jrot = 1e-3;
                let s1 = 2.0 * (sigma0 * jrot as f64).sqrt();
                let dt = 1.0 / 60.0;
                for frac in [0.9, 1.1] {
                    let res = if f64run {
                        use p64::*;
                        let lg = LuGre { sigma0, sigma1: s1, sigma2: 0.01, fc: 0.15, fs: 0.2, vs: 0.05 };
                        let rz = match realz { "damping" => FrictionRealization::MultibodyDamping, "motor" => FrictionRealization::JointMotor, "stick" => FrictionRealization::JointMotorStick, _ => FrictionRealization::FrictionLoss };
                        lugre_stick(rz, lg, jrot, frac * lg.fs, dt, 1.0, 10.0, false)
                    } else {
                        use p32::*;
                        let lg = LuGre { sigma0, sigma1: s1, sigma2: 0.01, fc: 0.15, fs: 0.2, vs: 0.05 };
                        let rz = match realz { "damping" => FrictionRealization::MultibodyDamping, "motor" => FrictionRealization::JointMotor, "stick" => FrictionRealization::JointMotorStick, _ => FrictionRealization::FrictionLoss };
                        lugre_stick(rz, lg, jrot, frac * lg.fs, dt, 1.0, 10.0, false)
                    };
                    println!("{lbl} σ0={sigma0:.0e} {realz:8} τ={:.2}·Fs dt=1/60: θ(1s)={:.6e} θ(10s)={:.6e} creep(1→10s)={:.3e} v_end={:.3e} F_end={:.5}",
                        frac, res.0, res.1, res.1 - res.0, res.2, res.3);
                }
            }
        }
    }
}
