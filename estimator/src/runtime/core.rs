//! The numerical core behind the flight loop, planar or spatial: what the loop needs of it per
//! tick (one step into the estimates message, the phase, the checkpoint), so one loop serves
//! both robot kinds. Neither step allocates.

use super::persist::Checkpointer;
use crate::assembler::AssembledSample;
use estimator_core::phases::{Estimator, Phase, StepError};
use estimator_core::spatial::{SpatialEstimator, SpatialEstimatorError};
use shared_types::messages::{estimate_flags, Estimates, WirePhase};
use shared_types::spatial::SpatialSample;
use shared_types::Sample;

/// What one accepted step reported, beyond the values written into the estimates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CoreStep {
    pub non_physical: bool,
    pub covariance_reset: bool,
    pub not_excited: bool,
}

/// An estimator the flight loop runs.
pub trait FlightCore {
    /// The measurement it takes in, assembled from the sensor messages.
    type Sample: AssembledSample;
    /// Why a sample was refused.
    type Error: std::fmt::Display;
    /// Takes in one sample and writes the tick's values, sigmas, residual, health, flags and
    /// not-excited bits into `e` (its `n_params` is already the reported count). Never
    /// allocates.
    fn step_into(&mut self, s: &Self::Sample, e: &mut Estimates) -> Result<CoreStep, Self::Error>;
    fn phase(&self) -> WirePhase;
    /// Gripper-bit changes shorter than the debounce count so far.
    fn gripper_glitches(&self) -> u64;
    /// Hands the state after `tick` to the checkpoint writer when due.
    fn checkpoint(&self, c: &mut Checkpointer, tick: u64, t: f64);
}

impl FlightCore for Estimator {
    type Sample = Sample;
    type Error = StepError;

    fn step_into(&mut self, s: &Sample, e: &mut Estimates) -> Result<CoreStep, StepError> {
        let report = self.step(s)?;
        let n = self.estimates().len();
        e.value[..n].copy_from_slice(self.estimates());
        e.sigma[..n].copy_from_slice(self.sigmas());
        e.residual_norm = report.residual_norm;
        e.health = self.health().unwrap_or(f64::NAN);
        e.flags = super::health_flags(&report);
        e.set_not_excited_mask(u128::from(self.not_excited_mask()));
        Ok(CoreStep {
            non_physical: report.non_physical > 0,
            covariance_reset: report.covariance_reset,
            not_excited: report.not_excited > 0,
        })
    }

    fn phase(&self) -> WirePhase {
        match Estimator::phase(self) {
            Phase::PreCapture => WirePhase::PreCapture,
            Phase::PostCapture => WirePhase::PostCapture,
        }
    }

    fn gripper_glitches(&self) -> u64 {
        Estimator::gripper_glitches(self)
    }

    fn checkpoint(&self, c: &mut Checkpointer, tick: u64, t: f64) {
        // hands the encoded state to the writer thread; never waits (skipped if busy)
        c.tick(self, tick, t);
    }
}

/// The spatial RLS with the capture phases (`estimator_core::spatial`): the same step as
/// `estimator offline` on a spatial model, so lockstep output is byte-identical to it. Sigmas:
/// the unknowns' covariance mapped to the reported form (`estimator offline --sigmas`); the
/// gripper bit debounced and the state checkpointed as for planar robots.
impl FlightCore for SpatialEstimator {
    type Sample = SpatialSample;
    type Error = SpatialEstimatorError;

    fn step_into(
        &mut self,
        s: &SpatialSample,
        e: &mut Estimates,
    ) -> Result<CoreStep, SpatialEstimatorError> {
        let report = self.step(s)?;
        let n = self.estimates().len();
        e.value[..n].copy_from_slice(self.estimates());
        e.sigma[..n].copy_from_slice(self.sigmas());
        e.residual_norm = report.innovation_norm;
        // `method = "trajectory"`: chi^2 / N of its last pass
        e.health = self.health().unwrap_or(f64::NAN);
        e.flags = 0;
        if report.captured {
            e.flags |= estimate_flags::CAPTURED_NOW;
        }
        if report.gripper_pending {
            e.flags |= estimate_flags::GRIPPER_PENDING;
        }
        e.set_not_excited_mask(0);
        Ok(CoreStep::default())
    }

    fn phase(&self) -> WirePhase {
        if self.is_post_capture() {
            WirePhase::PostCapture
        } else {
            WirePhase::PreCapture
        }
    }

    fn gripper_glitches(&self) -> u64 {
        SpatialEstimator::gripper_glitches(self)
    }

    fn checkpoint(&self, c: &mut Checkpointer, tick: u64, t: f64) {
        c.tick(self, tick, t);
    }
}
