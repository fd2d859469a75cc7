//! Spatial (3-D) robots: a floating base with a quaternion attitude and a revolute chain.
//!
//! - [`dynamics`]: recursive Newton-Euler about the CoMs, mass matrix, RK4, capture.
//! - [`scenario`]: spatial scenario files (`kind = "spatial"`, docs/SCENARIOS.md).
//! - [`simulate`]: the output rows of a scenario and the run files.

pub mod dynamics;
pub mod scenario;
pub mod simulate;

pub use dynamics::{MassProperties, Payload, SpatialChain, SpatialState};
pub use scenario::SpatialScenario;
pub use simulate::{simulate_spatial_to_dir, SpatialOutput, SpatialSimulator, SpatialSummary};
