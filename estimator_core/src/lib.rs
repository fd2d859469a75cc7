//! The numerical core of the onboard inertia-parameter estimator for free-floating space robots
//! (Nabavi Chashmi & Malaek 2016): planar kinematics, the modular regressor (paper eq. 26), the
//! known/unknown split (eq. 31), RLS with forgetting, and the pre-/post-capture estimation
//! process (Fig. 2). It has no IPC: the same core runs in tests, offline (`estimator offline`),
//! in benchmarks and inside the `estimator` flight process, and can be embedded in any other
//! flight framework or ground tool.
//!
//! # Embedding it
//!
//! Load a model (the TOML of `INTERFACE.md`: bodies, which IPs are unknown, RLS settings),
//! build an [`Estimator`] once (every buffer is sized here), then feed it one [`Sample`] per
//! sensor instant; [`Estimator::step`] never allocates. Each step leaves the estimates and their
//! 1-sigma uncertainties in [`Estimator::estimates`] and [`Estimator::sigmas`], in the order of
//! [`Estimator::reported_params`].
//!
//! ```
//! use estimator_core::Estimator;
//! use shared_types::{ModelFile, Sample};
//! use std::path::Path;
//!
//! // The paper's robot after capturing the medium debris: base and arm + debris unknown,
//! // guessed at their pre-capture values (Table V).
//! let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/case2_postcapture_medium.toml");
//! let scenario = sensor_sim::Scenario::load(Path::new(scenario)).unwrap();
//! let model: ModelFile = scenario.prior_model();
//! // (a flight system would read its own file: `ModelFile::load(Path::new("model.toml"))?`)
//! let mut estimator = Estimator::new(&model).unwrap();
//!
//! // Samples: joint angles, rates, accelerations and commanded torques of one instant. Here
//! // they come from the simulator (10 s at 100 Hz); onboard, from the resolvers, tachometers,
//! // accelerometers and actuators, filled into `Sample::zeroed(n_links)`.
//! for output in sensor_sim::Simulator::new(&scenario).unwrap().take(1000) {
//!     let sample: Sample = output.unwrap().sample;
//!     estimator.step(&sample).unwrap();
//! }
//!
//! let truth = [2452.0, 6900.0, 934.45, 435.0];
//! for (i, id) in estimator.reported_params().iter().enumerate() {
//!     let (value, sigma) = (estimator.estimates()[i], estimator.sigmas()[i]);
//!     println!("{} = {value:.3} +- {sigma:.1e}", model.robot.param_name(*id));
//!     assert!((value - truth[i]).abs() < 1e-3 * truth[i]);
//! }
//! ```
//!
//! # Modules
//! - [`kinematics`]: CoM positions, Jacobians `Jv_k`, `Jw_k`, CoM accelerations `a_k`.
//! - [`regressor`]: per body a mass column, an inertia column (eq. 26) and two first-moment
//!   columns (the CoM as an unknown); the known/unknown split (eq. 31).
//! - [`barycentric`]: the barycentric parameters (m, m c, izz about a point) and the reported
//!   mass, CoM and izz about the CoM, their sigmas and physical consistency.
//! - [`rls`]: RLS with forgetting in Bierman's U-D form, with a covariance windup guard.
//! - [`phases`]: pre-capture -> capture -> post-capture ([`Estimator`]).
//! - [`prefilter`]: identical low-pass on both sides of eq. 31 against accelerometer noise.
//! - [`noise`]: with `[estimator.noise]`, eq. 31 weighed by its noise, the errors-in-variables
//!   bias compensated, and the sigma that follows from the noise.
//! - [`noise_floor`]: the output-error model's integration error, the least noise level the
//!   trajectory fit and the bound use for a channel.
//! - [`state`]: the estimator's dynamic state, restored from a checkpoint.
//! - [`checkpoint`]: postcard snapshots of the whole estimator state, bound to the model.
//! - [`offline`]: a sample log in, an estimates CSV out.
//! - [`spatial`]: 3-D robots (floating base with quaternion attitude, revolute joints with any
//!   axis): kinematics, the modular regressor with ten parameters per body.
//! - [`dynamics`]: forward dynamics `M qddot + h = Q` from the parameters, one RK4 step.
//! - [`output_error`]: the measured trajectory as the response to the logged forces, its
//!   sensitivities, a Gauss-Newton pass and the batch maximum-likelihood fit.
//! - [`parameterisation`]: the fit's coordinates of the unknown parameters (ln m, CoM offset,
//!   ln izz about the CoM), a chart of the physically consistent barycentric parameters.
//! - [`sqrt_info`]: square-root information (Givens QR) least squares.
//! - [`trajectory`]: `method = "trajectory"`, the moving-horizon output-error estimator;
//!   [`sample_window`]: its window of samples.
//! - [`crb`]: the Cramer-Rao bound as a function of time; [`crb_run`]: `estimator crb`.

pub mod barycentric;
mod bootstrap;
pub mod checkpoint;
pub mod crb;
pub mod crb_run;
pub mod dynamics;
pub mod identifiability;
pub mod kinematics;
pub mod noise;
pub mod noise_floor;
pub mod offline;
pub mod output_error;
pub mod parameterisation;
pub mod phases;
pub mod prefilter;
pub mod regressor;
pub mod rls;
pub mod sample_window;
pub mod spatial;
pub mod sqrt_info;
pub mod start_scan;
pub mod state;
pub mod trajectory;

pub use phases::{Estimator, EstimatorError, Phase, StepError, StepReport};
pub use shared_types::Sample;
