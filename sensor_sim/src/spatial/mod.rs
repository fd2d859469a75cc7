//! Spatial (3-D) robots: a floating base with a quaternion attitude and a revolute chain.
//!
//! - [`dynamics`]: recursive Newton-Euler about the CoMs, mass matrix, RK4, capture.

pub mod dynamics;

pub use dynamics::{MassProperties, Payload, SpatialChain, SpatialState};
