//! Commanded generalized-force profiles (joint torques tau1..taun, base fx, fy, torque_base).
//! The commanded values are what the sample log records: no actuator noise.

use crate::dynamics::Dof;
use shared_types::{column_name, Quantity, BASE_DOF, MAX_DOF};

/// One term `amplitude * sin(2 pi frequency_hz t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sine {
    pub amplitude: f64,
    pub frequency_hz: f64,
    /// rad
    pub phase: f64,
}

/// A time profile of one generalized force.
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    Constant {
        value: f64,
    },
    /// `before` for t < at, `after` from t = at on.
    Step {
        at: f64,
        before: f64,
        after: f64,
    },
    /// `offset + sum of sines`.
    Sines {
        offset: f64,
        terms: Vec<Sine>,
    },
}

impl Profile {
    pub fn value(&self, t: f64) -> f64 {
        match self {
            Profile::Constant { value } => *value,
            Profile::Step { at, before, after } => {
                if t < *at {
                    *before
                } else {
                    *after
                }
            }
            Profile::Sines { offset, terms } => {
                offset
                    + terms
                        .iter()
                        .map(|s| {
                            s.amplitude
                                * (2.0 * std::f64::consts::PI * s.frequency_hz * t + s.phase).sin()
                        })
                        .sum::<f64>()
            }
        }
    }
}

/// Index of the generalized force named `channel` (`fx`, `fy`, `torque_base`, `tau1`..).
pub fn channel_dof(channel: &str, n_links: usize) -> Option<usize> {
    (0..BASE_DOF + n_links).find(|&d| column_name(Quantity::Force, d) == channel)
}

/// Every force profile of a run; profiles on the same channel add.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ForceSchedule {
    pub entries: Vec<(usize, Profile)>,
}

impl ForceSchedule {
    /// The generalized-force vector `[fx, fy, torque_base, tau1..taun]` acting at `t`.
    pub fn at(&self, t: f64) -> Dof {
        let mut tau = [0.0; MAX_DOF];
        for (dof, p) in &self.entries {
            tau[*dof] += p.value(t);
        }
        tau
    }

    /// Whether any base force or torque is commanded (the robot is then not free-floating).
    pub fn has_base_forces(&self) -> bool {
        self.entries.iter().any(|(d, _)| *d < BASE_DOF)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_and_channels() {
        assert_eq!(channel_dof("fx", 2), Some(0));
        assert_eq!(channel_dof("torque_base", 2), Some(2));
        assert_eq!(channel_dof("tau2", 2), Some(4));
        assert_eq!(channel_dof("tau3", 2), None);
        let s = ForceSchedule {
            entries: vec![
                (3, Profile::Constant { value: 0.5 }),
                (
                    3,
                    Profile::Step {
                        at: 1.0,
                        before: 0.0,
                        after: 2.0,
                    },
                ),
                (
                    4,
                    Profile::Sines {
                        offset: 1.0,
                        terms: vec![Sine {
                            amplitude: 2.0,
                            frequency_hz: 0.25,
                            phase: 0.0,
                        }],
                    },
                ),
            ],
        };
        assert_eq!(s.at(0.5)[3], 0.5);
        assert_eq!(s.at(1.0)[3], 2.5);
        assert!((s.at(1.0)[4] - 3.0).abs() < 1e-15);
        assert!(!s.has_base_forces());
    }
}
