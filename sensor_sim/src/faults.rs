//! Test-only fault injection at the publisher (`sensor_sim run|replay --poison-every N
//! --repeat-every M`): bad messages that no sample log can carry (a log reader refuses NaN,
//! infinities and values beyond 1e9), sent through the real services so the estimator's IPC
//! validation is exercised end to end.
//!
//! - `poison_every N`: ticks N-1, 2N-1, ... (one in N) get one poisoned value in one sensor
//!   message; the k-th poisoned tick uses sensor `k % 5` and value NaN, +inf, -inf or
//!   2 * MAX_ABS_SAMPLE_VALUE (`k / 5 % 4`). The estimator must refuse that message, so the
//!   tick stays incomplete and never reaches the core.
//! - `repeat_every M`: after ticks M-1, 2M-1, ... the resolver message of that tick is sent a
//!   second time (a duplicate) and the tachometer message of the tick before (out of order).
//!   Both must be refused without losing any tick.
//!
//! The samples log (`--samples-out`) records the clean samples.

use shared_types::messages::{Sensor, SensorFrame};
use shared_types::MAX_ABS_SAMPLE_VALUE;

/// What to inject (all off by default).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultPlan {
    pub poison_every: Option<u64>,
    pub repeat_every: Option<u64>,
}

/// A poisoned value.
pub const POISON_VALUES: [f64; 4] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    2.0 * MAX_ABS_SAMPLE_VALUE,
];

impl FaultPlan {
    pub fn is_empty(&self) -> bool {
        self.poison_every.is_none() && self.repeat_every.is_none()
    }

    /// Whether `tick` is poisoned, and how: (sensor, value).
    pub fn poison(&self, tick: u64) -> Option<(Sensor, f64)> {
        let n = self.poison_every?.max(1);
        if (tick + 1) % n != 0 {
            return None;
        }
        let k = (tick + 1) / n - 1;
        let sensor = Sensor::ALL[(k % 5) as usize];
        Some((sensor, POISON_VALUES[((k / 5) % 4) as usize]))
    }

    /// Whether messages are repeated after `tick`.
    pub fn repeat_after(&self, tick: u64) -> bool {
        self.repeat_every
            .is_some_and(|m| tick >= 1 && (tick + 1) % m.max(1) == 0)
    }

    /// Applies the poison of `tick` (if any) to its frame.
    pub fn apply(&self, tick: u64, f: &mut SensorFrame) {
        if let Some((sensor, v)) = self.poison(tick) {
            match sensor {
                Sensor::Resolver => f.resolver.angle[0] = v,
                Sensor::Tachometer => f.tachometer.rate[0] = v,
                Sensor::Accelerometer => f.accelerometer.base[2] = v,
                Sensor::BaseNav => f.base_nav.pose[0] = v,
                Sensor::Actuator => f.actuator.joint_torque[0] = v,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_tick_in_n_is_poisoned_rotating_sensor_and_value() {
        let p = FaultPlan {
            poison_every: Some(100),
            repeat_every: None,
        };
        let hit: Vec<u64> = (0..1000).filter(|&t| p.poison(t).is_some()).collect();
        assert_eq!(hit, (1..=10).map(|k| k * 100 - 1).collect::<Vec<_>>());
        assert_eq!(p.poison(99).unwrap().0, Sensor::Resolver);
        assert_eq!(p.poison(199).unwrap().0, Sensor::Tachometer);
        assert!(p.poison(99).unwrap().1.is_nan());
        assert_eq!(p.poison(599).unwrap().1, f64::INFINITY);
    }
}
