//! The numerical core of the onboard inertia-parameter estimator (Nabavi Chashmi & Malaek
//! 2016): planar kinematics, the modular regressor (eq. 26), the known/unknown split (eq. 31),
//! RLS with forgetting, and the pre-/post-capture estimation process (Fig. 2).
//! The core modules have no IPC: the same core runs in tests, offline and in the flight
//! process, whose side is `assembler` (pure logic) and `runtime` (the iceoryx2 loop).

pub mod assembler;
pub mod checkpoint;
pub mod kinematics;
pub mod offline;
pub mod phases;
pub mod prefilter;
pub mod regressor;
pub mod rls;
pub mod runtime;

pub use phases::{Estimator, EstimatorError, Phase, StepError, StepReport};
