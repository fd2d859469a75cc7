//! The estimation methods a campaign compares. Each is the scenario's model file with its
//! `[estimator]` section set as INTERFACE.md (Extensions) defines it: `method`,
//! `[estimator.noise]`, `[estimator.prefilter]`; everything else (unknowns, p0, lambda, priors,
//! capture) stays the scenario's.

use estimator_core::{Estimator, EstimatorError, StepError};
use shared_types::{EstimationMethod, ModelFile, NoiseConfig, PrefilterConfig, Sample};
use std::fmt;

/// One estimation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Method {
    /// The paper's RLS (eq. 31), unit weights, no prefilter, no `[estimator.noise]`.
    Rls,
    /// RLS with the identical low-pass on both sides of eq. 31 (`[estimator.prefilter]`).
    RlsPrefilter,
    /// Noise-weighted, bias-compensated RLS (`[estimator.noise]`, `estimator_core::noise`).
    RlsNoise,
    /// `method = "trajectory"`: the whole measured trajectory fitted (needs `[estimator.noise]`).
    Trajectory,
}

impl Method {
    pub const ALL: [Method; 4] = [
        Method::Rls,
        Method::RlsPrefilter,
        Method::RlsNoise,
        Method::Trajectory,
    ];

    /// The name on the command line and in the tables.
    pub const fn name(self) -> &'static str {
        match self {
            Method::Rls => "rls",
            Method::RlsPrefilter => "rls+prefilter",
            Method::RlsNoise => "rls+noise",
            Method::Trajectory => "trajectory",
        }
    }

    pub fn parse(s: &str) -> Result<Method, MethodError> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s.trim())
            .ok_or_else(|| MethodError::Unknown(s.to_string()))
    }

    /// A comma-separated list (`rls,rls+prefilter`): non-empty, no repeats, in the given order.
    pub fn parse_list(s: &str) -> Result<Vec<Method>, MethodError> {
        let mut out = Vec::new();
        for part in s.split(',') {
            if part.trim().is_empty() {
                return Err(MethodError::Empty(s.to_string()));
            }
            let m = Method::parse(part)?;
            if out.contains(&m) {
                return Err(MethodError::Repeated(m.name()));
            }
            out.push(m);
        }
        Ok(out)
    }

    /// Whether the method reads `[estimator.noise]`.
    pub const fn needs_noise(self) -> bool {
        matches!(self, Method::RlsNoise | Method::Trajectory)
    }

    /// The scenario's model `base` with this method's `[estimator]` settings.
    pub fn model(self, base: &ModelFile, settings: &MethodSettings) -> ModelFile {
        let mut m = base.clone();
        let e = &mut m.estimator;
        if let Some(l) = settings.forgetting {
            e.forgetting = l;
        }
        e.method = EstimationMethod::Rls;
        e.noise = None;
        e.prefilter = None;
        match self {
            Method::Rls => {}
            Method::RlsPrefilter => e.prefilter = Some(settings.prefilter),
            Method::RlsNoise => e.noise = Some(settings.noise),
            Method::Trajectory => {
                e.method = EstimationMethod::Trajectory;
                e.noise = Some(settings.noise);
            }
        }
        m
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the methods take beyond the scenario's own model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodSettings {
    /// `[estimator.noise]` of `rls+noise` and `trajectory`
    pub noise: NoiseConfig,
    /// `[estimator.prefilter]` of `rls+prefilter`
    pub prefilter: PrefilterConfig,
    /// replaces the scenario's forgetting factor lambda for every method
    pub forgetting: Option<f64>,
}

/// A bad method list, or a method that cannot run on this model.
#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    #[error(
        "--methods: unknown method \"{0}\" (known: rls, rls+prefilter, rls+noise, trajectory)"
    )]
    Unknown(String),
    #[error(
        "--methods \"{0}\": an empty entry; give a comma-separated list such as rls,rls+noise"
    )]
    Empty(String),
    #[error("--methods: {0} given twice")]
    Repeated(&'static str),
    #[error("method {method}: the model cannot be estimated: {source}")]
    Model {
        method: Method,
        source: EstimatorError,
    },
    #[error("method {method}: the model is invalid: {message}")]
    Invalid { method: Method, message: String },
}

/// A method's estimator, built once from its model (so every model error shows before any
/// draw) and cloned fresh for each draw. [`MethodEstimator::step`] takes one sample; after it
/// the estimates and the estimator's own 1-sigmas are in the order of the model's reported
/// parameters (`EstimatorConfig::reported_params`), sigma 0 for a parameter held known.
#[derive(Debug, Clone)]
pub enum MethodEstimator {
    /// `estimator_core`'s `Estimator`: the RLS family (`rls`, `rls+prefilter`, `rls+noise`) or
    /// the trajectory fit, as the method's model file says
    Core(Box<Estimator>),
}

impl MethodEstimator {
    pub fn step(&mut self, s: &Sample) -> Result<(), StepError> {
        match self {
            MethodEstimator::Core(e) => e.step(s).map(|_| ()),
        }
    }

    pub fn estimates(&self) -> &[f64] {
        match self {
            MethodEstimator::Core(e) => e.estimates(),
        }
    }

    pub fn sigmas(&self) -> &[f64] {
        match self {
            MethodEstimator::Core(e) => e.sigmas(),
        }
    }
}

/// Builds `method`'s estimator from its model (see [`Method::model`]).
pub fn build_estimator(method: Method, model: &ModelFile) -> Result<MethodEstimator, MethodError> {
    // the method's model must be a valid model file (e.g. the noise levels, the prefilter
    // cut-off): round-trip it through the file format's checks
    ModelFile::from_raw(model.to_raw())
        .map_err(|message| MethodError::Invalid { method, message })?;
    match method {
        Method::Trajectory => trajectory_estimator(model),
        _ => Estimator::new(model)
            .map(|e| MethodEstimator::Core(Box::new(e)))
            .map_err(|source| MethodError::Model { method, source }),
    }
}

/// `method = "trajectory"` (estimator_core::trajectory, dispatched by `Estimator::new` from the
/// model's `[estimator] method`).
pub fn trajectory_estimator(model: &ModelFile) -> Result<MethodEstimator, MethodError> {
    Estimator::new(model)
        .map(|e| MethodEstimator::Core(Box::new(e)))
        .map_err(|source| MethodError::Model {
            method: Method::Trajectory,
            source,
        })
}
