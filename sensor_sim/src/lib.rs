//! Free-floating space-robot simulator (planar base + serial chain of revolute links) for the
//! inertia-parameter estimator after Nabavi Chashmi & Malaek 2016: recursive Newton–Euler
//! dynamics integrated by RK4, capture and fuel burn, seeded sensor noise, and the run files
//! (`samples.csv`, `truth.csv`, `model.toml`) of `INTERFACE.md`.

pub mod capture;
pub mod dynamics;
pub mod faults;
pub mod forcing;
pub mod live;
pub mod publisher;
pub mod resend;
pub mod scenario;
pub mod schedule;
pub mod sensors;
pub mod simulate;
pub mod spatial;
pub mod truth;

pub use scenario::{Scenario, ScenarioError};
pub use simulate::{simulate_to_dir, SimError, SimOutput, SimSummary, SimulateError, Simulator};
pub use truth::Truth;
