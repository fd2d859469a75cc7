//! Types every process of the space-robot inertia-parameter estimator shares:
//! fixed size limits, the robot model and its TOML form (`../shared/INTERFACE.md`),
//! the parameter layout of the paper's modular regressor, and the sample log format.

pub mod estimates_csv;
pub mod limits;
#[cfg(feature = "ipc")]
pub mod messages;
pub mod model;
pub mod params;
pub mod sample_log;
pub mod sensor_range;
pub mod serde_arrays;
#[cfg(feature = "ipc")]
pub mod services;
pub mod spatial;

pub use estimates_csv::*;
pub use limits::*;
pub use model::*;
pub use params::*;
pub use sample_log::*;
pub use sensor_range::{RangeViolation, SensorRange};
