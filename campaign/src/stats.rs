//! Statistics over the Monte-Carlo draws of one method, parameter and time: with the estimation
//! error e = estimate - truth of each draw and the estimator's own 1-sigma s of that draw,
//! - mean error (bias) = mean(e), RMS error = sqrt(mean(e^2)) (parameter units, and in % of
//!   the true value);
//! - the sigma-consistency figure ANEES = mean((e / s)^2), the average normalised squared error
//!   per parameter: 1 for an honest sigma, above for an over-confident one (issue 10 asks for
//!   [0.5, 2] over the draws), over the draws that report a sigma; a draw whose estimator
//!   withholds its sigma (infinite, or NaN: "none", the `--sigmas` convention) is counted
//!   (`withheld`) and its error still enters the mean and RMS;
//! - with the Cramer-Rao bound b at that time, RMS / b (>= 1 for an unbiased estimator, up to
//!   the spread of the sample RMS over the draws).
//!
//! The sums are taken in draw order, so the figures are the same bytes whatever the number of
//! threads that computed the draws.

/// One draw's error and own sigma (parameter units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawError {
    pub error: f64,
    pub sigma: f64,
}

/// Running sums over the draws.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Accumulator {
    /// draws with a finite estimate (the mean and RMS error are over them)
    pub draws: usize,
    /// draws whose estimate was not finite (left out of every figure)
    pub non_finite: usize,
    /// of `draws`, those whose estimator withheld the sigma (infinite or NaN: no ANEES term,
    /// not in the mean sigma)
    pub withheld: usize,
    sum_e: f64,
    sum_e2: f64,
    sum_nees: f64,
    sum_sigma: f64,
    /// draws whose sigma was 0 although the parameter was estimated (no ANEES term)
    zero_sigma: usize,
}

impl Accumulator {
    pub fn add(&mut self, d: DrawError) {
        if !d.error.is_finite() {
            self.non_finite += 1;
            return;
        }
        self.draws += 1;
        self.sum_e += d.error;
        self.sum_e2 += d.error * d.error;
        if !d.sigma.is_finite() {
            self.withheld += 1;
            return;
        }
        self.sum_sigma += d.sigma;
        if d.sigma > 0.0 {
            self.sum_nees += (d.error / d.sigma).powi(2);
        } else {
            self.zero_sigma += 1;
        }
    }

    fn mean_of(&self, sum: f64) -> Option<f64> {
        (self.draws > 0).then(|| sum / self.draws as f64)
    }

    /// mean(e)
    pub fn mean_error(&self) -> Option<f64> {
        self.mean_of(self.sum_e)
    }

    /// sqrt(mean(e^2))
    pub fn rms_error(&self) -> Option<f64> {
        self.mean_of(self.sum_e2).map(f64::sqrt)
    }

    /// draws with a finite estimate that report a sigma
    pub fn with_sigma(&self) -> usize {
        self.draws - self.withheld
    }

    fn mean_over_sigmas(&self, sum: f64) -> Option<f64> {
        let n = self.with_sigma();
        (n > 0).then(|| sum / n as f64)
    }

    /// mean of the estimator's own sigma over the draws that report one
    pub fn mean_sigma(&self) -> Option<f64> {
        self.mean_over_sigmas(self.sum_sigma)
    }

    /// mean((e / sigma)^2) over the draws that report a sigma; None if none does, or if any
    /// draw claimed a zero sigma (infinitely over-confident)
    pub fn anees(&self) -> Option<f64> {
        if self.zero_sigma > 0 {
            return None;
        }
        self.mean_over_sigmas(self.sum_nees)
    }
}

/// The figures of one method, parameter and time.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub method: String,
    pub parameter: String,
    /// the evaluation instant (the sample nearest to the asked time), s
    pub t: f64,
    /// the true value at t
    pub truth: f64,
    pub stats: Accumulator,
    /// Cramer-Rao 1-sigma bound at t, parameter units
    pub bound: Option<f64>,
}

impl Row {
    pub fn rms_over_bound(&self) -> Option<f64> {
        Some(self.stats.rms_error()? / self.bound?)
    }

    /// a parameter-unit figure in % of the true value
    pub fn pct(&self, v: Option<f64>) -> Option<f64> {
        v.map(|v| 100.0 * v / self.truth.abs())
    }
}
