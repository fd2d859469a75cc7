//! The floor of a declared sensor noise for the output-error model (`trajectory`, `crb`).
//!
//! The output-error model predicts every sample by the model's own integrator (RK4 sub-steps
//! per sample, the logged forces interpolated between the rows, `output_error`), so it cannot
//! match a measurement closer than its own error, however exact the sensor. A channel declared
//! (nearly) noise-free (the paper's one-sensor noise studies declare the others 1e-9) would
//! weigh that model error as information: the fit is ill-conditioned and chases it, and the
//! bound is degenerate (it treats the channel as exact). The level used for each channel is
//! therefore at least the model's error on it: [`Q_FLOOR`], [`DQ_FLOOR`], [`DDQ_FLOOR`].
//! Measured by `examples/model_error.rs` (docs/RESULTS.md): the difference between the
//! noise-free samples of every shipped scenario and the model's prediction from the true state
//! at the true parameters, over 3 s windows. With the sub-steps (`output_error::STEP_TOL`) the
//! integration error is below 4e-11 rad, 2e-10 rad/s, 3e-9 rad/s^2 everywhere, also where the
//! light links snap after a heavy capture (|qddot| up to 1.5 rad/s^2; one step per sample was
//! off by up to 2.4e-7, 1.2e-6, 1.8e-5 there). The largest RMS left is the zero-order hold of
//! `noise_md_10_unknowns`'s forces against their interpolation (8.2e-9 rad, 6.6e-9 rad/s,
//! 5.3e-9 rad/s^2; sub-steps do not change it); the floors are those rounded up: far below any
//! sensor of the paper (0.01 deg = 1.7e-4 rad, 0.001 deg/s = 1.7e-5 rad/s, 10 ug ~ 1e-4) and
//! 100x below the 1e-6 rad/s^2 of the best accelerometer the project's goals name.
//! The RLS family reads the declared levels as they are.

use shared_types::NoiseConfig;

/// Floor of the position / angle noise (m, rad).
pub const Q_FLOOR: f64 = 1.0e-8;
/// Floor of the rate noise (m/s, rad/s).
pub const DQ_FLOOR: f64 = 1.0e-8;
/// Floor of the acceleration noise (m/s^2, rad/s^2).
pub const DDQ_FLOOR: f64 = 1.0e-8;

/// A declared level raised to the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floored {
    /// `q`, `dq` or `ddq` (the `[estimator.noise]` key)
    pub channel: &'static str,
    pub declared: f64,
    pub floor: f64,
}

impl std::fmt::Display for Floored {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "[estimator.noise] {} = {:e} is below the output-error model's integration error: \
             the trajectory fit and the bound use {:e} (estimator_core::noise_floor)",
            self.channel, self.declared, self.floor
        )
    }
}

/// The levels the output-error model uses: each declared level, at least its floor.
pub fn floored(noise: &NoiseConfig) -> NoiseConfig {
    NoiseConfig {
        q: noise.q.max(Q_FLOOR),
        dq: noise.dq.max(DQ_FLOOR),
        ddq: noise.ddq.max(DDQ_FLOOR),
        attitude: noise.attitude.map(|a| a.max(Q_FLOOR)),
    }
}

/// The channels [`floored`] raises, in the order q, dq, ddq, attitude.
pub fn raised(noise: &NoiseConfig) -> Vec<Floored> {
    let mut out = Vec::new();
    let mut check = |channel, declared: f64, floor: f64| {
        if declared < floor {
            out.push(Floored {
                channel,
                declared,
                floor,
            });
        }
    };
    check("q", noise.q, Q_FLOOR);
    check("dq", noise.dq, DQ_FLOOR);
    check("ddq", noise.ddq, DDQ_FLOOR);
    if let Some(a) = noise.attitude {
        check("attitude", a, Q_FLOOR);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_below_the_floor_are_raised_and_named_others_kept() {
        let n = NoiseConfig {
            q: 1e-9,
            dq: 5.2e-5,
            ddq: 1e-12,
            attitude: None,
        };
        let f = floored(&n);
        assert_eq!((f.q, f.dq, f.ddq), (Q_FLOOR, 5.2e-5, DDQ_FLOOR));
        let r = raised(&n);
        assert_eq!(r.len(), 2);
        assert_eq!((r[0].channel, r[0].declared), ("q", 1e-9));
        assert_eq!((r[1].channel, r[1].floor), ("ddq", DDQ_FLOOR));
        assert!(r[0].to_string().contains("q = 1e-9"), "{}", r[0]);
        let sensors = NoiseConfig {
            q: 1.745e-4,
            dq: 5.236e-5,
            ddq: 1e-5,
            attitude: Some(1e-4),
        };
        assert_eq!(floored(&sensors), sensors);
        assert!(raised(&sensors).is_empty());
    }
}
