//! Checkpoints of the spatial estimator ([`SpatialEstimator`]), in the layout of the planar
//! ones ([`crate::checkpoint`]: postcard payload + CRC-32, the same version, a robot-kind byte
//! so a planar checkpoint is never restored into a spatial estimator nor the reverse, the
//! model fingerprint) and written the same way (atomically, by the flight loop's writer
//! thread, from a buffer sized once).
//!
//! The state: the phase, the gripper debounce, every parameter's value in use (reported form),
//! the RLS (theta, U-D factors, residual statistics) and with `[estimator.noise]` the phase's
//! prior theta and the bias compensation. The unknowns' map is not saved: it follows from the
//! phase and the known values (its coefficients never depend on the unknowns' values).

use super::estimator::{SpatialBiasCompensation, SpatialEstimator};
use crate::checkpoint::{
    check_values, decode, seal, toml_fingerprint, Block, CheckpointError, EncodeCheckpoint,
    RobotKind, Values, CHECKPOINT_VERSION, CRC_LEN,
};
use serde::{Deserialize, Serialize};
use shared_types::spatial::{SpatialModelFile, SPATIAL_MAX_PARAMS};

/// A buffer this large holds the checkpoint of the largest spatial estimator: U (80 x 80), the
/// bias compensation (at most 4 x 80 x 80 + 3 x 80 + 2 values), the values in use, the prior
/// theta, the RLS theta and D (80 each), 8 bytes per value in postcard, plus the header, the
/// sequence lengths and the CRC.
pub const SPATIAL_CHECKPOINT_CAPACITY: usize =
    8 * (5 * SPATIAL_MAX_PARAMS * SPATIAL_MAX_PARAMS + 8 * SPATIAL_MAX_PARAMS + 2) + 1024 + CRC_LEN;

/// FNV-1a over the canonical TOML form of the spatial model.
pub fn spatial_model_fingerprint(model: &SpatialModelFile) -> u64 {
    toml_fingerprint(&model.to_toml())
}

#[derive(Serialize)]
#[serde(bound(serialize = ""))]
struct SpatialCheckpointRef<'a, J: Iterator<Item = f64>> {
    version: u32,
    kind: u8,
    model_fingerprint: u64,
    tick: u64,
    t: f64,
    post_capture: bool,
    gripper_run: u32,
    gripper_glitches: u64,
    reported: &'a [f64],
    rls_theta: &'a [f64],
    rls_u: Block<'a>,
    rls_d: &'a [f64],
    residual_variance: f64,
    weight: f64,
    theta_prior: &'a [f64],
    noise: Values<J>,
}

/// The dynamic state of a [`SpatialEstimator`] (owned; decoded from a checkpoint).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SpatialEstimatorState {
    /// the capture happened: the post-capture unknowns are in force
    pub post_capture: bool,
    /// closed gripper samples in a row so far (pre-capture debounce)
    pub gripper_run: u32,
    /// gripper glitches counted so far
    pub gripper_glitches: u64,
    /// every parameter's value in use, reported form, `10 k + offset`
    pub reported: Vec<f64>,
    /// the RLS estimates of the unknowns
    pub rls_theta: Vec<f64>,
    /// U-D factors of P: U's n x n block column-major, D's diagonal
    pub rls_u: Vec<f64>,
    pub rls_d: Vec<f64>,
    pub residual_variance: f64,
    pub weight: f64,
    /// with `[estimator.noise]`: the barycentric parameters at the phase's start; empty without
    pub theta_prior: Vec<f64>,
    /// with `[estimator.noise]`: the bias compensation (`noise::BiasCompensationN::state`)
    pub noise: Vec<f64>,
}

/// A decoded spatial checkpoint: its header and the estimator state.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SpatialCheckpoint {
    pub version: u32,
    /// [`RobotKind::Spatial`] as a byte
    pub kind: u8,
    pub model_fingerprint: u64,
    /// the tick of the last sample taken in
    pub tick: u64,
    pub t: f64,
    pub state: SpatialEstimatorState,
}

impl EncodeCheckpoint for SpatialEstimator {
    fn encode_checkpoint<'b>(
        &self,
        fingerprint: u64,
        tick: u64,
        t: f64,
        buf: &'b mut [u8],
    ) -> Result<&'b mut [u8], CheckpointError> {
        let s = self.checkpoint_parts();
        let noise_len = s.noise.map_or(0, |(_, bc)| bc.state_len());
        let noise_values = s.noise.into_iter().flat_map(|(_, bc)| bc.state());
        let c = SpatialCheckpointRef {
            version: CHECKPOINT_VERSION,
            kind: RobotKind::Spatial as u8,
            model_fingerprint: fingerprint,
            tick,
            t,
            post_capture: s.post_capture,
            gripper_run: s.gripper_run,
            gripper_glitches: s.gripper_glitches,
            reported: s.reported,
            rls_theta: s.rls.theta,
            rls_u: Block {
                p: s.rls.u,
                stride: s.rls.stride,
                n: s.rls.theta.len(),
            },
            rls_d: s.rls.d,
            residual_variance: s.rls.residual_variance,
            weight: s.rls.weight,
            theta_prior: s.noise.map_or(&[][..], |(p, _)| p),
            noise: Values::new(noise_values, noise_len),
        };
        seal(&c, buf)
    }
}

/// Every float of the state finite, D > 0, the residual statistics >= 0, a usable tick.
fn check_spatial_values(c: &SpatialCheckpoint) -> Result<(), CheckpointError> {
    let s = &c.state;
    check_values(
        &[
            ("reported", &s.reported),
            ("rls_theta", &s.rls_theta),
            ("rls_u", &s.rls_u),
            ("rls_d", &s.rls_d),
            ("theta_prior", &s.theta_prior),
            ("noise", &s.noise),
        ],
        (c.t, c.tick),
        &s.rls_d,
        (s.residual_variance, s.weight),
    )
}

impl SpatialEstimator {
    /// Rebuilds a spatial estimator for `model` from checkpoint bytes (checked as the planar
    /// ones, and refused if written by a planar estimator).
    pub fn from_checkpoint(
        model: &SpatialModelFile,
        bytes: &[u8],
    ) -> Result<(SpatialEstimator, SpatialCheckpoint), CheckpointError> {
        let c: SpatialCheckpoint =
            decode(bytes, RobotKind::Spatial, spatial_model_fingerprint(model))?;
        let e = &model.estimator;
        let n_values = 10 * model.robot.n_bodies();
        let s = &c.state;
        let n = match (&e.post_capture, s.post_capture) {
            (Some(pc), true) => Some(pc.estimate.len()),
            (None, true) => None,
            (_, false) => (s.gripper_run < e.gripper_debounce_samples).then_some(e.estimate.len()),
        };
        let consistent = n.is_some_and(|n| {
            s.reported.len() == n_values
                && n <= SPATIAL_MAX_PARAMS
                && s.rls_theta.len() == n
                && s.rls_u.len() == n * n
                && s.rls_d.len() == n
                && match e.noise {
                    // the trajectory fit has no RLS noise state (its window is not saved)
                    Some(_) if e.method == shared_types::EstimationMethod::Rls => {
                        s.theta_prior.len() == n_values
                            && SpatialBiasCompensation::is_state(n, n_values, &s.noise)
                    }
                    _ => s.theta_prior.is_empty() && s.noise.is_empty(),
                }
        });
        if !consistent {
            return Err(CheckpointError::Inconsistent(format!(
                "{} values, {} unknowns, post-capture {}, gripper run {}, for a spatial model of \
                 {n_values} values and {} / {} unknowns before / after the capture",
                s.reported.len(),
                s.rls_theta.len(),
                s.post_capture,
                s.gripper_run,
                e.estimate.len(),
                e.post_capture.as_ref().map_or(0, |pc| pc.estimate.len()),
            )));
        }
        check_spatial_values(&c)?;
        let mut est = SpatialEstimator::new(model)
            .map_err(|e| CheckpointError::Inconsistent(e.to_string()))?;
        est.restore_state(&c.state);
        debug_assert_eq!(est.n_unknown(), c.state.rls_theta.len());
        Ok((est, c))
    }
}
