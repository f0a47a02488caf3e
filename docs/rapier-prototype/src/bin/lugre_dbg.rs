use rapier_proto::p64::*;
fn main() {
    let sigma0 = 1e6; let jrot = 1e-3;
    let lg = LuGre { sigma0, sigma1: 2.0 * (sigma0 * jrot as f64).sqrt(), sigma2: 0.01, fc: 0.15, fs: 0.2, vs: 0.05 };
    for rz in [FrictionRealization::JointMotorStick] {
        println!("{rz:?}");
        lugre_stick(rz, lg, jrot, 0.18, 1.0/60.0, 0.1, 0.1, true);
    }
}
