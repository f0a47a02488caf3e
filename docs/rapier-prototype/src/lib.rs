//! Prototype of flexarm's rapier backend. `sim.rs` is compiled twice, once per precision.
#[cfg(feature = "f64")]
pub mod p64 { use rapier3d_f64 as rapier; include!("sim.rs"); }
#[cfg(feature = "f32")]
pub mod p32 { use rapier3d as rapier; include!("sim.rs"); }

pub fn read_ref(path: &str) -> Vec<[f64; 5]> {
    std::fs::read_to_string(path).unwrap().lines().skip(1).map(|l| {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        [v[0], v[1], v[2], v[3], v[4]]
    }).collect()
}
