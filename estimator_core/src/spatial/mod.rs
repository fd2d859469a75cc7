//! Spatial (3-D) robots (INTERFACE.md Extensions): a floating base with a unit-quaternion
//! attitude and a serial chain of revolute joints with arbitrary axes.
//!
//! - [`kinematics`]: body poses, the Jacobians of each body's origin velocity and angular
//!   velocity, and the origin / angular accelerations (forward recursion).
//! - [`regressor`]: the modular regressor in 3-D (paper eq. 26 with ten barycentric parameters
//!   per body, the gyroscopic terms w x (I w) included).
//! - [`dynamics`]: forward dynamics from the parameters (mass matrix = the kinetic energy's
//!   Hessian, bias forces from the regressor), RK4 with quaternion normalisation.
//! - [`output_error`]: the output-error model (measured channels, noise, one-step and output
//!   sensitivities by the tangent of the RK4 step, a 3-vector attitude perturbation) and its
//!   batch fit.
//! - [`crb`]: the Cramer-Rao bound of that model (`estimator crb` on a spatial model).
//! - [`estimator`]: RLS on the unknowns (reported names, linear map to the barycentric
//!   columns), capture phases, refusal of unidentifiable sets.
//! - [`offline`]: `estimator offline` on a spatial model and log.
//! - [`checkpoint`]: the estimator's checkpoint (as the planar one's, with the robot kind).
//! - [`noise`]: `[estimator.noise]` on the 3-D regressor (the planar noise weighting and bias
//!   compensation, generic over the regressor's shape).
//! - [`trajectory`]: `method = "trajectory"`: the moving-horizon output-error estimator on
//!   the output-error model, the unknowns in a chart where every iterate is a physical body.
//! - [`identifiability`]: the parameter combinations no motion identifies (stacked-regressor
//!   SVD, joint by joint as in the Recursive Parameter Nullspace Algorithm).

pub mod checkpoint;
pub mod crb;
pub mod dynamics;
pub mod estimator;
pub mod identifiability;
pub mod kinematics;
pub mod noise;
pub mod offline;
pub mod output_error;
pub mod regressor;
pub mod trajectory;

pub use estimator::{SpatialEstimator, SpatialEstimatorError, SpatialRls};
pub use kinematics::{SpatialGeometry, SpatialKinematics};
pub use regressor::{SpatialRegressor, SpatialRegressorMatrix};
