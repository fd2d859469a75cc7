//! The estimator's state beyond its constant model: everything a restarted estimator needs to
//! go on exactly where another stopped. [`crate::phases::Estimator`] restores from it,
//! [`crate::checkpoint`] encodes and decodes it; neither module needs the other's internals.

use serde::Deserialize;

/// The dynamic state of an [`crate::phases::Estimator`] (owned; decoded from a checkpoint).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct EstimatorState {
    /// the capture happened: the post-capture unknowns are in force
    pub post_capture: bool,
    /// closed gripper samples in a row so far (pre-capture debounce)
    pub gripper_run: u32,
    /// gripper glitches counted so far
    pub gripper_glitches: u64,
    /// every parameter's value in use, in regressor column order
    pub theta: Vec<f64>,
    /// each body's CoM in use (the capture changes the outmost body's)
    pub com: Vec<[f64; 2]>,
    /// column indices of the current unknowns
    pub unknown: Vec<usize>,
    /// the RLS estimates of the unknowns
    pub rls_theta: Vec<f64>,
    /// U-D factors of P: U's n x n block column-major, D's diagonal
    pub rls_u: Vec<f64>,
    pub rls_d: Vec<f64>,
    pub residual_variance: f64,
    pub weight: f64,
    pub prefilter_primed: bool,
    /// the regressor prefilter's state (empty without a prefilter)
    pub prefilter: Vec<f64>,
    /// with `[estimator.noise]`: the bias-compensation accumulators B, M (n x n column-major),
    /// c (`noise::BiasCompensation::state`); empty without
    pub noise: Vec<f64>,
}
