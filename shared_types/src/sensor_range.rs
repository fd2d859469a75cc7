//! Full-scale ranges of the sensors and actuators: the optional `[estimator.sensor_range]` of
//! the model file (an extension of INTERFACE.md). A sample with a value beyond its quantity's
//! range is refused before it reaches the regressor: a tachometer saturating or a corrupted
//! torque command would otherwise be a finite, plausible-looking row of eq. 31 that pulls every
//! estimate. Each range is optional (no limit); the generic `|v| <= MAX_ABS_SAMPLE_VALUE` of the
//! sample log applies regardless. Positions (angles, base pose) have no range: resolvers are
//! unwrapped and the base drifts freely.

use crate::limits::BASE_DOF;
use crate::sample_log::{ColumnName, Quantity, Sample};
use serde::{Deserialize, Serialize};

/// `[estimator.sensor_range]`: the largest magnitude each measured quantity can take.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorRange {
    /// Joint tachometers, |dq_i|, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_rate: Option<f64>,
    /// Joint accelerometers, |ddq_i|, rad/s^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_accel: Option<f64>,
    /// Commanded joint torques, |tau_i|, N m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_torque: Option<f64>,
    /// Base navigation rates, |dx|, |dy| (m/s) and |dtheta| (rad/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_rate: Option<f64>,
    /// Base accelerometer, |ddx|, |ddy| (m/s^2) and |ddtheta| (rad/s^2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_accel: Option<f64>,
    /// Base thrusters, |fx|, |fy| (N) and |torque_base| (N m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_force: Option<f64>,
}

/// A value beyond its sensor range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "{} = {value}: beyond the sensor range {limit} (estimator.sensor_range.{field})",
    ColumnName(*quantity, *dof)
)]
pub struct RangeViolation {
    pub quantity: Quantity,
    /// Generalized coordinate: 0..3 the base, 3.. the joints.
    pub dof: usize,
    pub value: f64,
    pub limit: f64,
    /// The `[estimator.sensor_range]` key that set the limit.
    pub field: &'static str,
}

impl SensorRange {
    /// The ranges by key, in file order.
    fn fields(&self) -> [(&'static str, Option<f64>); 6] {
        [
            ("joint_rate", self.joint_rate),
            ("joint_accel", self.joint_accel),
            ("joint_torque", self.joint_torque),
            ("base_rate", self.base_rate),
            ("base_accel", self.base_accel),
            ("base_force", self.base_force),
        ]
    }

    /// Every range given is a positive finite number; the error names the key and value.
    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in self.fields() {
            if let Some(v) = v {
                if !v.is_finite() || v <= 0.0 {
                    return Err(format!(
                        "estimator.sensor_range.{key} = {v}: must be a positive finite number"
                    ));
                }
            }
        }
        Ok(())
    }

    /// Whether no range is set.
    pub fn is_empty(&self) -> bool {
        self.fields().iter().all(|(_, v)| v.is_none())
    }

    /// The range of `quantity` at generalized coordinate `dof`, with its key.
    pub fn limit(&self, quantity: Quantity, dof: usize) -> Option<(f64, &'static str)> {
        // `fields` order: the joint rate, acceleration, torque, then the same of the base
        let q = match quantity {
            Quantity::Position => return None,
            Quantity::Rate => 0,
            Quantity::Acceleration => 1,
            Quantity::Force => 2,
        };
        let base = if dof >= BASE_DOF { 0 } else { 3 };
        let (key, v) = self.fields()[q + base];
        v.map(|v| (v, key))
    }

    /// `values[i]` is `quantity` at coordinate `first_dof + i`: the first one beyond its range.
    pub fn check(
        &self,
        quantity: Quantity,
        first_dof: usize,
        values: &[f64],
    ) -> Result<(), RangeViolation> {
        for (i, &value) in values.iter().enumerate() {
            let dof = first_dof + i;
            if let Some((limit, field)) = self.limit(quantity, dof) {
                // NaN is not within any range
                let within = value.abs() <= limit;
                if !within {
                    return Err(RangeViolation {
                        quantity,
                        dof,
                        value,
                        limit,
                        field,
                    });
                }
            }
        }
        Ok(())
    }

    /// Every rate, acceleration and force of `s` within its range.
    pub fn check_sample(&self, s: &Sample) -> Result<(), RangeViolation> {
        let n = s.n_dof();
        self.check(Quantity::Rate, 0, &s.dq[..n])?;
        self.check(Quantity::Acceleration, 0, &s.ddq[..n])?;
        self.check(Quantity::Force, 0, &s.tau[..n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range() -> SensorRange {
        SensorRange {
            joint_rate: Some(2.0),
            joint_torque: Some(50.0),
            base_accel: Some(1.0),
            ..Default::default()
        }
    }

    #[test]
    fn values_within_range_or_without_one_pass() {
        let mut s = Sample::zeroed(2);
        s.dq[3] = 2.0; // at the limit
        s.dq[0] = 1e6; // base rate: no range set
        s.q[4] = 1e6; // positions have no range
        s.tau[4] = -50.0;
        assert_eq!(range().check_sample(&s), Ok(()));
        assert!(SensorRange::default().is_empty());
        assert!(!range().is_empty());
    }

    #[test]
    fn a_value_beyond_its_range_is_named() {
        let mut s = Sample::zeroed(2);
        s.tau[4] = -50.5;
        let v = range().check_sample(&s).unwrap_err();
        assert_eq!(
            (v.quantity, v.dof, v.value, v.limit),
            (Quantity::Force, 4, -50.5, 50.0)
        );
        assert_eq!(
            v.to_string(),
            "tau2 = -50.5: beyond the sensor range 50 (estimator.sensor_range.joint_torque)"
        );
        s.tau[4] = 0.0;
        s.ddq[2] = f64::NAN;
        let v = range().check_sample(&s).unwrap_err();
        assert_eq!((v.dof, v.field), (2, "base_accel"));
        assert!(v.to_string().starts_with("ddtheta = NaN"), "{v}");
    }

    #[test]
    fn validation_names_the_bad_key() {
        let bad = SensorRange {
            joint_accel: Some(0.0),
            ..Default::default()
        };
        assert_eq!(
            bad.validate().unwrap_err(),
            "estimator.sensor_range.joint_accel = 0: must be a positive finite number"
        );
        let inf = SensorRange {
            base_force: Some(f64::INFINITY),
            ..Default::default()
        };
        assert!(inf.validate().unwrap_err().contains("base_force = inf"));
        assert_eq!(range().validate(), Ok(()));
    }
}
