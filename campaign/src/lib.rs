//! Monte-Carlo campaigns (issue 10 item 3): a scenario simulated once, its sensor noise drawn
//! for N seeds, every estimation method run on each draw (in parallel on all cores), and per
//! method, parameter and chosen time the RMS and mean error, the Cramer-Rao bound and the ratio
//! of the two, and the sigma-consistency figure (ANEES) of the estimator's own sigma.
//!
//! # Modules
//! - [`method`]: the methods (`rls`, `rls+prefilter`, `rls+noise`, `trajectory`) as model-file
//!   settings; where the trajectory estimator is wired in.
//! - [`draws`]: the noise-free run, one draw per seed, the threads.
//! - [`stats`]: the figures over the draws.
//! - [`bound`]: the bound from a crb.csv; where `estimator_core::crb` is wired in.
//! - [`settle`]: the time to an accuracy after the capture, the bound's and the methods'.
//! - [`run`]: the campaign itself ([`run::run`]).
//! - [`report`]: `campaign.csv`, `campaign.md` and the bound's inputs.

pub mod bound;
pub mod draws;
pub mod method;
pub mod report;
pub mod run;
pub mod settle;
pub mod stats;

pub use method::Method;
pub use run::{run, BoundSource, CampaignConfig, CampaignError, CampaignResult};
