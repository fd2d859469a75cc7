//! Random spatial robots and motions for the spatial tests (a small xorshift: no rand here).

#![allow(dead_code)]

use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use shared_types::spatial::{SpatialBody, SpatialRobot, SpatialSample};
use shared_types::NoiseConfig;
use std::path::Path;

/// The paper's resolver / tachometer / accelerometer levels (rad, rad/s, rad/s^2 and the SI
/// units of the base's position, velocity, acceleration), the attitude as the resolvers.
pub const PAPER_NOISE: NoiseConfig = NoiseConfig {
    q: 1.745e-4,
    dq: 5.236e-5,
    ddq: 1.0e-4,
    attitude: Some(1.745e-4),
};

/// A seeded standard normal (splitmix64 and Box-Muller).
pub struct Normal(pub u64);

impl Normal {
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    pub fn next(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// `deploy/scenarios/spatial/small.toml`.
pub fn small_scenario() -> SpatialScenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/spatial/small.toml"
    );
    SpatialScenario::load(Path::new(path)).unwrap()
}

/// The noise-free samples and the true reported parameters at each.
pub fn simulated(sc: &SpatialScenario) -> (Vec<SpatialSample>, Vec<Vec<f64>>) {
    SpatialSimulator::new(sc)
        .map(|o| (o.sample, o.params))
        .unzip()
}

pub struct Rng(pub u64);

impl Rng {
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// uniform in [lo, hi)
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
    pub fn vec3(&mut self, scale: f64) -> [f64; 3] {
        [0; 3].map(|_| self.uniform(-scale, scale))
    }
    pub fn unit3(&mut self) -> [f64; 3] {
        loop {
            let v = self.vec3(1.0);
            let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if n > 0.2 && n <= 1.0 {
                return v.map(|x| x / n);
            }
        }
    }
}

/// A physical inertia about the CoM: principal moments from random extents, random axes.
pub fn random_inertia(rng: &mut Rng, scale: f64) -> [f64; 6] {
    let (a, b, c) = (
        rng.uniform(0.2, 1.0),
        rng.uniform(0.2, 1.0),
        rng.uniform(0.2, 1.0),
    );
    let p = [scale * (b + c), scale * (a + c), scale * (a + b)];
    let axis = glam::DVec3::from_array(rng.unit3());
    let r = glam::DMat3::from_axis_angle(axis, rng.uniform(0.0, 3.0));
    let i = r * glam::DMat3::from_diagonal(glam::DVec3::from_array(p)) * r.transpose();
    [
        i.x_axis.x, i.y_axis.y, i.z_axis.z, i.y_axis.x, i.z_axis.x, i.z_axis.y,
    ]
}

/// A random chain of `n` links with arbitrary axes, offsets, CoMs and full inertia tensors.
pub fn random_robot(rng: &mut Rng, n: usize) -> SpatialRobot {
    let mut bodies = vec![SpatialBody {
        name: "base".into(),
        mass: rng.uniform(100.0, 500.0),
        com: rng.vec3(0.3),
        inertia: random_inertia(rng, 100.0),
        joint_pos: [0.0; 3],
        joint_axis: [0.0; 3],
        tool: [0.0; 3],
    }];
    for k in 1..=n {
        bodies.push(SpatialBody {
            name: format!("link{k}"),
            mass: rng.uniform(5.0, 30.0),
            com: rng.vec3(0.8),
            inertia: random_inertia(rng, 2.0),
            joint_pos: rng.vec3(1.0),
            joint_axis: rng.unit3(),
            tool: [0.0; 3],
        });
    }
    SpatialRobot {
        name: "random".into(),
        bodies,
    }
}

/// A random state (attitude, rates, accelerations) for `n` links.
pub fn random_sample(rng: &mut Rng, n: usize) -> SpatialSample {
    let mut s = SpatialSample::zeroed(n);
    s.q[..3].copy_from_slice(&rng.vec3(2.0));
    let quat =
        glam::DQuat::from_axis_angle(glam::DVec3::from_array(rng.unit3()), rng.uniform(0.0, 6.0));
    s.q[3..7].copy_from_slice(&[quat.w, quat.x, quat.y, quat.z]);
    for k in 0..n {
        s.q[7 + k] = rng.uniform(-3.0, 3.0);
    }
    for i in 0..6 + n {
        s.dq[i] = rng.uniform(-1.0, 1.0);
        s.ddq[i] = rng.uniform(-1.0, 1.0);
    }
    s
}
