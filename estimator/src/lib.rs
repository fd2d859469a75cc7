//! The numerical core of the onboard inertia-parameter estimator (Nabavi Chashmi & Malaek
//! 2016): planar kinematics, the modular regressor (eq. 26), the known/unknown split (eq. 31),
//! RLS with forgetting, and the pre-/post-capture estimation process (Fig. 2).
//! No IPC in here: the same core runs in tests, offline and in the flight process.

pub mod checkpoint;
pub mod kinematics;
pub mod offline;
pub mod phases;
pub mod prefilter;
pub mod regressor;
pub mod rls;

pub use phases::{Estimator, EstimatorError, Phase, StepError, StepReport};
