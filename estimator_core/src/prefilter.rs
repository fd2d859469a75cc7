//! Identical low-pass filtering of both sides of the estimation equation (paper eq. 31).
//!
//! With constant parameters, `F[tau] = F[Y] theta` holds exactly for any linear filter F, so
//! filtering every regressor entry and every generalized force with the same filter keeps the
//! equations while removing the broadband sensor noise from the regressor. That noise (mostly
//! accelerometer noise in the mass and inertia columns) otherwise biases least squares towards
//! zero (errors-in-variables). The filter is a second-order Butterworth low-pass (bilinear
//! transform), direct form II transposed, started in steady state on the first sample so the
//! start-up transient is nil; it restarts at capture, where the regressor's geometry changes.

use crate::regressor::RegressorMatrix;
use shared_types::{PrefilterConfig, MAX_DOF, MAX_PARAMS};

#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
}

impl Biquad {
    fn butterworth_low_pass(cutoff_hz: f64, sample_rate_hz: f64) -> Biquad {
        let k = (std::f64::consts::PI * cutoff_hz / sample_rate_hz).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
        let b0 = k * k * norm;
        Biquad {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - sqrt2 * k + k * k) * norm,
        }
    }

    /// Steady state for a constant input x (unit DC gain).
    #[inline]
    fn prime(&self, x: f64) -> [f64; 2] {
        [x * (1.0 - self.b0), x * (self.b2 - self.a2)]
    }

    #[inline]
    fn step(&self, state: &mut [f64; 2], x: f64) -> f64 {
        let y = self.b0 * x + state[0];
        state[0] = self.b1 * x - self.a1 * y + state[1];
        state[1] = self.b2 * x - self.a2 * y;
        y
    }
}

/// Filter states for every regressor entry and generalized force, sized once.
#[derive(Debug, Clone)]
pub struct Prefilter {
    biquad: Biquad,
    y_state: [[[f64; 2]; MAX_PARAMS]; MAX_DOF],
    tau_state: [[f64; 2]; MAX_DOF],
    primed: bool,
}

impl Prefilter {
    /// `config` is validated by the model file (0 < cutoff < sample_rate / 2).
    pub fn new(config: &PrefilterConfig) -> Prefilter {
        Prefilter {
            biquad: Biquad::butterworth_low_pass(config.cutoff_hz, config.sample_rate_hz),
            y_state: [[[0.0; 2]; MAX_PARAMS]; MAX_DOF],
            tau_state: [[0.0; 2]; MAX_DOF],
            primed: false,
        }
    }

    /// Forget the history: the next sample starts the filter in steady state.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// Whether the filter has started (its state holds history).
    pub fn primed(&self) -> bool {
        self.primed
    }

    /// The filter state of the leading `n_dof x n_params` block, regressor entries row by
    /// row then the generalized forces, two values each (for checkpoints).
    pub fn state(&self, n_dof: usize, n_params: usize) -> impl Iterator<Item = f64> + '_ {
        let y = (0..n_dof).flat_map(move |r| (0..n_params).flat_map(move |c| self.y_state[r][c]));
        y.chain((0..n_dof).flat_map(move |r| self.tau_state[r]))
    }

    /// Restores a state written by [`Prefilter::state`]; `values.len()` must be
    /// `2 * n_dof * (n_params + 1)`.
    pub fn restore(&mut self, primed: bool, values: &[f64], n_dof: usize, n_params: usize) {
        let mut it = values.chunks_exact(2).map(|v| [v[0], v[1]]);
        for r in 0..n_dof {
            for c in 0..n_params {
                self.y_state[r][c] = it.next().unwrap_or([0.0; 2]);
            }
        }
        for r in 0..n_dof {
            self.tau_state[r] = it.next().unwrap_or([0.0; 2]);
        }
        self.primed = primed;
    }

    /// Filters the leading `n_dof x n_params` block of `y` and `tau[..n_dof]` in place.
    pub fn apply(
        &mut self,
        y: &mut RegressorMatrix,
        tau: &mut [f64; MAX_DOF],
        n_dof: usize,
        n_params: usize,
    ) {
        let f = self.biquad;
        if !self.primed {
            for r in 0..n_dof {
                for c in 0..n_params {
                    self.y_state[r][c] = f.prime(y[(r, c)]);
                }
                self.tau_state[r] = f.prime(tau[r]);
            }
            self.primed = true;
        }
        for r in 0..n_dof {
            for c in 0..n_params {
                y[(r, c)] = f.step(&mut self.y_state[r][c], y[(r, c)]);
            }
            tau[r] = f.step(&mut self.tau_state[r], tau[r]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_dc_gain_steady_start_and_attenuation_at_nyquist() {
        let f = Biquad::butterworth_low_pass(2.0, 100.0);
        let mut s = f.prime(3.0);
        for _ in 0..10 {
            assert!((f.step(&mut s, 3.0) - 3.0).abs() < 1e-12);
        }
        // -3 dB at the cut-off, strong attenuation of an alternating (Nyquist) input
        let mut s = [0.0; 2];
        let mut peak: f64 = 0.0;
        for i in 0..2000 {
            let y = f.step(&mut s, if i % 2 == 0 { 1.0 } else { -1.0 });
            if i > 1000 {
                peak = peak.max(y.abs());
            }
        }
        assert!(peak < 1e-12, "Nyquist gain {peak}");
        let mut s = [0.0; 2];
        let w = 2.0 * std::f64::consts::PI * 2.0 / 100.0;
        let mut peak: f64 = 0.0;
        for i in 0..5000 {
            let y = f.step(&mut s, (w * i as f64).sin());
            if i > 4000 {
                peak = peak.max(y.abs());
            }
        }
        assert!(
            (peak - std::f64::consts::FRAC_1_SQRT_2).abs() < 2e-3,
            "cut-off gain {peak}"
        );
    }
}
