//! Sensor models: zero-mean Gaussian noise on what the robot measures (paper section 5,
//! Figs. 13-15). Resolvers (q1..qn), tachometers (dq1..dqn), accelerometers (every
//! acceleration) and base navigation (x, y, theta and their rates). Commanded forces are
//! recorded noise-free.
//!
//! One ChaCha8 stream seeded from the scenario seed; per sample the draws are, in order,
//! every position, then every rate, then every acceleration (all dofs, always drawn, even
//! with a zero SD), so the same seed gives the same bytes.

use crate::dynamics::Dof;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use shared_types::{Sample, BASE_DOF, MAX_DOF};

/// Standard gravity, used to convert micro-g accelerometer SDs.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// Standard deviation of the noise on every measured channel, SI units (m, rad, s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    pub seed: u64,
    pub position: Dof,
    pub rate: Dof,
    pub acceleration: Dof,
}

impl NoiseModel {
    /// No noise at all.
    pub const fn none(seed: u64) -> NoiseModel {
        NoiseModel {
            seed,
            position: [0.0; MAX_DOF],
            rate: [0.0; MAX_DOF],
            acceleration: [0.0; MAX_DOF],
        }
    }

    /// Builds the per-dof SDs for `n_links` links from the sensor SDs.
    pub fn from_sensors(n_links: usize, s: &SensorSds) -> NoiseModel {
        let mut m = NoiseModel::none(s.seed);
        let n = BASE_DOF + n_links;
        m.position[0] = s.nav_position;
        m.position[1] = s.nav_position;
        m.position[2] = s.nav_angle;
        m.rate[0] = s.nav_velocity;
        m.rate[1] = s.nav_velocity;
        m.rate[2] = s.nav_rate;
        m.acceleration[0] = s.accel_linear;
        m.acceleration[1] = s.accel_linear;
        for d in 2..n {
            m.acceleration[d] = s.accel_angular;
        }
        for d in BASE_DOF..n {
            m.position[d] = s.resolver;
            m.rate[d] = s.tachometer;
        }
        m
    }
}

/// Sensor standard deviations in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorSds {
    pub seed: u64,
    /// resolver angle SD, q1..qn (rad)
    pub resolver: f64,
    /// tachometer SD, dq1..dqn (rad/s)
    pub tachometer: f64,
    /// accelerometer SD on ddx, ddy (m/s^2)
    pub accel_linear: f64,
    /// accelerometer-derived SD on ddtheta, ddq1..ddqn (rad/s^2)
    pub accel_angular: f64,
    /// navigation SD on x, y (m)
    pub nav_position: f64,
    /// navigation SD on theta (rad)
    pub nav_angle: f64,
    /// navigation SD on dx, dy (m/s)
    pub nav_velocity: f64,
    /// navigation SD on dtheta (rad/s)
    pub nav_rate: f64,
}

/// The seeded noise source applied to every true sample in turn.
#[derive(Debug, Clone)]
pub struct Sensors {
    model: NoiseModel,
    rng: ChaCha8Rng,
}

impl Sensors {
    pub fn new(model: NoiseModel) -> Sensors {
        Sensors {
            model,
            rng: ChaCha8Rng::seed_from_u64(model.seed),
        }
    }

    pub fn model(&self) -> &NoiseModel {
        &self.model
    }

    /// The measured sample: `truth` plus one Gaussian draw per position, rate and acceleration.
    pub fn measure(&mut self, truth: &Sample) -> Sample {
        let mut s = *truth;
        let n = truth.n_dof();
        for (v, sd) in [
            (&mut s.q, &self.model.position),
            (&mut s.dq, &self.model.rate),
            (&mut s.ddq, &self.model.acceleration),
        ] {
            for d in 0..n {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                if sd[d] > 0.0 {
                    v[d] += sd[d] * z;
                }
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_sd_leaves_values_and_noise_has_the_set_sd() {
        let mut truth = Sample::zeroed(2);
        truth.q[3] = 0.25;
        let mut quiet = Sensors::new(NoiseModel::none(7));
        assert_eq!(quiet.measure(&truth), truth);

        let sds = SensorSds {
            seed: 7,
            resolver: 0.01,
            ..SensorSds::default()
        };
        let mut noisy = Sensors::new(NoiseModel::from_sensors(2, &sds));
        let n = 20_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let m = noisy.measure(&truth);
            assert_eq!(m.q[0], 0.0);
            assert_eq!(m.dq[3], 0.0);
            let e = m.q[4];
            sum += e;
            sum2 += e * e;
        }
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 3e-4, "{mean}");
        assert!((sd / 0.01 - 1.0).abs() < 0.03, "{sd}");
    }
}
