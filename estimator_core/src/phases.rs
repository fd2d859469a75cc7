//! The estimation process of the paper's Fig. 2: pre-capture refinement of all IPs, then at
//! capture (gripper closes) the unknown set switches, restart values and the new CoM apply and
//! the covariance of the unknowns is reset; post-capture estimation of the changed IPs.

use crate::noise::{BiasCompensation, EquationNoise};
use crate::prefilter::Prefilter;
use crate::regressor::{KnownUnknownSplit, Regressor, RegressorMatrix};
use crate::rls::Rls;
use crate::state::EstimatorState;
use crate::trajectory::TrajectoryEstimator;
use shared_types::{
    column_name, EstimationMethod, Geometry, ModelFile, ParamId, PostCaptureConfig, Quantity,
    RangeViolation, RobotModel, Sample, SensorRange, MAX_DOF, MAX_PARAMS,
};
use std::fmt;

/// Where the estimation process stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    PreCapture,
    PostCapture,
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Phase::PreCapture => "pre-capture",
            Phase::PostCapture => "post-capture",
        })
    }
}

/// The model cannot be estimated as configured.
#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    #[error("{0} unknowns requested; at most {MAX_PARAMS} supported")]
    TooManyUnknowns(usize),
    #[error(
        "estimator.prefilter and [estimator.noise] together: the noise weighting needs white \
         noise per sample, which the prefilter correlates over samples; give one of them \
         (the noise weighting also compensates the bias the prefilter only reduces)"
    )]
    NoiseWithPrefilter,
    #[error(
        "estimator.method = \"trajectory\" needs [estimator.noise]: the fit weighs every \
         measured coordinate by its noise"
    )]
    TrajectoryWithoutNoise,
    #[error("estimator.method = \"trajectory\" and estimator.prefilter: the trajectory fit needs the raw samples")]
    TrajectoryWithPrefilter,
}

/// A sample was rejected; the estimator state is untouched.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("sample has {got} links but the model has {expected}")]
    LinkCount { got: usize, expected: usize },
    #[error("sample time t = {0} is not finite")]
    NonFiniteTime(f64),
    #[error("{} = {value} is not finite", column_name(*quantity, *dof))]
    NonFinite {
        quantity: Quantity,
        dof: usize,
        value: f64,
    },
    #[error("the gripper closed (capture) but the model has no [estimator.post_capture] section")]
    CaptureWithoutPostCapture,
    #[error(transparent)]
    OutOfRange(#[from] RangeViolation),
}

/// What one accepted sample did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Norm of the a-priori prediction error of eq. 31 before the update.
    pub residual_norm: f64,
    /// This sample was the capture.
    pub captured_now: bool,
    /// Numerical breakdown of P: the update was dropped and P reset to p0 I (see `rls`).
    pub covariance_reset: bool,
    /// Number of current unknowns outside their physical bounds (mass or izz <= 0): such
    /// estimates must not be used as valid.
    pub non_physical: usize,
}

/// Online estimator: the constant model plus its per-step workspace; `step` never allocates.
#[derive(Debug, Clone)]
pub struct Estimator {
    robot: RobotModel,
    geometry: Geometry,
    p0: f64,
    post_capture: Option<PostCaptureConfig>,
    phase: Phase,
    /// every parameter's value in use: known values and current estimates (paper eq. 30)
    theta: [f64; MAX_PARAMS],
    split: KnownUnknownSplit,
    rls: Rls,
    regressor: Regressor,
    prefilter: Option<Prefilter>,
    /// `[estimator.noise]`: the equations' noise (whitening) and the errors-in-variables
    /// compensation (`noise`); None: the paper's unit-weight RLS
    noise: Option<(EquationNoise, BiasCompensation)>,
    /// the a-priori parameters (the noise weighting falls back on them when the current
    /// estimates make the row covariance singular)
    theta_prior: [f64; MAX_PARAMS],
    /// `method = "trajectory"`: the moving-horizon output-error fit replaces RLS (`trajectory`)
    trajectory: Option<TrajectoryEstimator>,
    /// `[estimator.sensor_range]`: samples beyond it are refused
    sensor_range: SensorRange,
    tau: [f64; MAX_DOF],
    y_u: RegressorMatrix,
    /// with `[estimator.noise]` after a capture: the held parameters' whitened columns
    y_held: RegressorMatrix,
    rhs: [f64; MAX_DOF],
    reported: Vec<ParamId>,
    /// index among the current unknowns of each reported parameter (None while held known)
    reported_slot: Vec<Option<usize>>,
    estimates: Vec<f64>,
    sigmas: Vec<f64>,
}

impl Estimator {
    pub fn new(model: &ModelFile) -> Result<Estimator, EstimatorError> {
        let cfg = &model.estimator;
        let most = cfg
            .estimate
            .len()
            .max(cfg.post_capture.as_ref().map_or(0, |pc| pc.estimate.len()));
        if most > MAX_PARAMS {
            return Err(EstimatorError::TooManyUnknowns(most));
        }
        if cfg.noise.is_some() && cfg.prefilter.is_some() {
            return Err(EstimatorError::NoiseWithPrefilter);
        }
        let trajectory = cfg.method == EstimationMethod::Trajectory;
        if trajectory && cfg.prefilter.is_some() {
            return Err(EstimatorError::TrajectoryWithPrefilter);
        }
        let mut theta = [0.0; MAX_PARAMS];
        model.robot.theta(&mut theta);
        let split = KnownUnknownSplit::new(&cfg.estimate);
        let trajectory = match (trajectory, &cfg.noise) {
            (false, _) => None,
            (true, None) => return Err(EstimatorError::TrajectoryWithoutNoise),
            (true, Some(noise)) => Some(TrajectoryEstimator::new(
                &model.robot.geometry(),
                split.unknown(),
                noise,
                cfg.force_hold_s,
                &theta,
            )),
        };
        let mut theta_u = [0.0; MAX_PARAMS];
        for (j, &c) in split.unknown().iter().enumerate() {
            theta_u[j] = theta[c];
        }
        let reported = cfg.reported_params();
        let n_unknown = split.unknown().len();
        let mut est = Estimator {
            robot: model.robot.clone(),
            geometry: model.robot.geometry(),
            p0: cfg.p0,
            post_capture: cfg.post_capture.clone(),
            phase: Phase::PreCapture,
            theta,
            rls: Rls::new(&theta_u[..split.unknown().len()], cfg.p0, cfg.forgetting),
            split,
            regressor: Regressor::new(),
            prefilter: cfg.prefilter.as_ref().map(Prefilter::new),
            // the trajectory fit weighs by the noise itself: no RLS noise weighting with it
            noise: cfg
                .noise
                .as_ref()
                .filter(|_| trajectory.is_none())
                .map(|n| {
                    let theta_u = &theta_u[..n_unknown];
                    (
                        EquationNoise::new(n),
                        BiasCompensation::new(theta_u, cfg.p0),
                    )
                }),
            theta_prior: theta,
            trajectory,
            sensor_range: cfg.sensor_range,
            tau: [0.0; MAX_DOF],
            y_u: RegressorMatrix::zeros(),
            y_held: RegressorMatrix::zeros(),
            rhs: [0.0; MAX_DOF],
            estimates: vec![0.0; reported.len()],
            sigmas: vec![0.0; reported.len()],
            reported_slot: vec![None; reported.len()],
            reported,
        };
        est.locate_reported();
        est.publish();
        Ok(est)
    }

    /// The a-priori robot model.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The geometry in use (the CoM of a body changes at capture).
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Every parameter estimated in any phase (estimates.csv column order).
    pub fn reported_params(&self) -> &[ParamId] {
        &self.reported
    }

    /// Value in use for each reported parameter.
    pub fn estimates(&self) -> &[f64] {
        &self.estimates
    }

    /// Standard deviation from P for each reported parameter (0 while it is held known).
    pub fn sigmas(&self) -> &[f64] {
        &self.sigmas
    }

    /// For each reported parameter estimated in the current phase, its variance as a share of
    /// the prior's `p0` (1 before any data; much less once the data inform it); None while it
    /// is held known. With `[estimator.noise]` the variance of the reported (compensated)
    /// estimate, else that of the RLS's P.
    pub fn prior_share(&self, reported: usize) -> Option<f64> {
        self.reported_slot[reported].map(|j| match (&self.trajectory, &self.noise) {
            (Some(t), _) => t.sigma(j).powi(2) / self.p0,
            (None, None) => self.rls.variance(j) / self.p0,
            (None, Some((_, bc))) => bc.covariance()[(j, j)] / self.p0,
        })
    }

    /// Every parameter's value in use, in regressor column order.
    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.robot.n_params()]
    }

    /// Number of current unknowns that are not physical (every IP here must be > 0).
    pub fn non_physical(&self) -> usize {
        self.split
            .unknown()
            .iter()
            .filter(|&&c| self.theta[c].is_nan() || self.theta[c] <= 0.0)
            .count()
    }

    /// The regressor prefilter, when the model asks for one.
    pub fn prefilter(&self) -> Option<&Prefilter> {
        self.prefilter.as_ref()
    }

    /// Column indices (into theta) of the current unknowns.
    pub fn unknown(&self) -> &[usize] {
        self.split.unknown()
    }

    /// Puts a saved state in place (validated by the caller against this model).
    pub(crate) fn restore_state(&mut self, c: &EstimatorState) {
        self.theta[..c.theta.len()].copy_from_slice(&c.theta);
        self.geometry.com[..c.com.len()].copy_from_slice(&c.com);
        let ids: Vec<ParamId> = c.unknown.iter().map(|&u| ParamId::from_index(u)).collect();
        self.split = KnownUnknownSplit::new(&ids);
        self.locate_reported();
        self.rls.restore(
            &c.rls_theta,
            &c.rls_u,
            &c.rls_d,
            c.residual_variance,
            c.weight,
        );
        let (n_dof, n_params) = (self.robot.n_dof(), self.robot.n_params());
        if let Some(f) = &mut self.prefilter {
            f.restore(c.prefilter_primed, &c.prefilter, n_dof, n_params);
        }
        if let Some((_, bc)) = &mut self.noise {
            bc.restore(c.rls_theta.len(), &c.noise);
        }
        self.phase = if c.post_capture {
            Phase::PostCapture
        } else {
            Phase::PreCapture
        };
        if let Some(t) = &mut self.trajectory {
            // the fit starts over from the saved estimates (its window is not saved)
            t.capture(&self.geometry, self.split.unknown(), &self.theta);
        }
        self.publish();
    }

    /// With `method = "trajectory"`: the moving-horizon fit.
    pub fn trajectory(&self) -> Option<&TrajectoryEstimator> {
        self.trajectory.as_ref()
    }

    /// With `method = "trajectory"`: chi^2 / N of its last pass against `[estimator.noise]`
    /// (1 when the model matches the data).
    pub fn health(&self) -> Option<f64> {
        self.trajectory.as_ref().and_then(|t| t.health())
    }

    /// The RLS state of the current unknowns.
    pub fn rls(&self) -> &Rls {
        &self.rls
    }

    /// With `[estimator.noise]`: the bias-compensation state (`noise` module).
    pub fn bias_compensation(&self) -> Option<&BiasCompensation> {
        self.noise.as_ref().map(|(_, bc)| bc)
    }

    /// Takes in one sample (paper eq. 31 + RLS). A rejected sample leaves the state untouched.
    pub fn step(&mut self, s: &Sample) -> Result<StepReport, StepError> {
        self.validate(s)?;
        let mut captured_now = false;
        if s.gripper && self.phase == Phase::PreCapture {
            if self.post_capture.is_none() {
                return Err(StepError::CaptureWithoutPostCapture);
            }
            self.capture();
            captured_now = true;
        }
        if let Some(t) = &mut self.trajectory {
            t.step(s);
            for &c in self.split.unknown() {
                self.theta[c] = t.theta()[c];
            }
            // the a-priori prediction error of eq. 31 at the estimates, for the report
            self.regressor.build(&self.geometry, s);
            self.split.apply(
                &self.regressor,
                &self.theta,
                &s.tau,
                &mut self.y_u,
                &mut self.rhs,
            );
            let mut norm2 = 0.0;
            for dof in 0..self.regressor.n_dof() {
                let e: f64 = self.rhs[dof]
                    - (0..self.split.unknown().len())
                        .map(|j| self.y_u[(dof, j)] * self.theta[self.split.unknown()[j]])
                        .sum::<f64>();
                norm2 += e * e;
            }
            self.publish();
            return Ok(StepReport {
                residual_norm: norm2.sqrt(),
                captured_now,
                covariance_reset: false,
                non_physical: self.non_physical(),
            });
        }
        self.regressor.build(&self.geometry, s);
        self.tau = s.tau;
        if let Some(f) = &mut self.prefilter {
            let (n_dof, n_params) = (self.regressor.n_dof(), self.regressor.n_params());
            f.apply(&mut self.regressor.y, &mut self.tau, n_dof, n_params);
        }
        self.split.apply(
            &self.regressor,
            &self.theta,
            &self.tau,
            &mut self.y_u,
            &mut self.rhs,
        );
        let rows = self.regressor.n_dof();
        if let Some((equations, bc)) = &mut self.noise {
            let (g, split, h) = (&self.geometry, &self.split, bc.covariance());
            let theta = if equations.linearize(g, s, &self.theta, split, h) {
                &self.theta
            } else {
                // the current estimates make R singular (e.g. non-physical): weigh by the prior
                equations.linearize(g, s, &self.theta_prior, split, h);
                &self.theta_prior
            };
            equations.whiten(&self.split, &mut self.y_u, &mut self.rhs, theta);
        }
        let update = self.rls.update(&self.y_u, &self.rhs, rows);
        match &mut self.noise {
            None => {
                for (j, &c) in self.split.unknown().iter().enumerate() {
                    self.theta[c] = self.rls.theta()[j];
                }
            }
            Some((equations, bc)) => {
                if update.covariance_reset {
                    bc.restart();
                } else {
                    equations.whiten_columns(&self.regressor.y, bc.held(), &mut self.y_held);
                    bc.accumulate(
                        self.rls.forgetting(),
                        &self.y_u,
                        &self.y_held,
                        rows,
                        equations.bias_information(),
                        equations.bias_offset(),
                    );
                }
                bc.solve(&self.rls);
                for (j, &c) in self.split.unknown().iter().enumerate() {
                    self.theta[c] = bc.theta()[j];
                }
            }
        }
        self.publish();
        Ok(StepReport {
            residual_norm: update.innovation_norm,
            captured_now,
            covariance_reset: update.covariance_reset,
            non_physical: self.non_physical(),
        })
    }

    fn validate(&self, s: &Sample) -> Result<(), StepError> {
        let expected = self.robot.n_links();
        if s.n_links != expected {
            return Err(StepError::LinkCount {
                got: s.n_links,
                expected,
            });
        }
        if !s.t.is_finite() {
            return Err(StepError::NonFiniteTime(s.t));
        }
        for (quantity, values) in [
            (Quantity::Position, &s.q),
            (Quantity::Rate, &s.dq),
            (Quantity::Acceleration, &s.ddq),
            (Quantity::Force, &s.tau),
        ] {
            for (dof, &value) in values.iter().enumerate().take(s.n_dof()) {
                if !value.is_finite() {
                    return Err(StepError::NonFinite {
                        quantity,
                        dof,
                        value,
                    });
                }
            }
        }
        Ok(self.sensor_range.check_sample(s)?)
    }

    /// The gripper closed: switch unknowns, apply restart values and CoMs, reset P = p0 I.
    fn capture(&mut self) {
        let Some(pc) = &self.post_capture else {
            return;
        };
        for &(body, com) in &pc.com {
            self.geometry.com[body] = com;
        }
        for &(id, v) in &pc.initial {
            self.theta[id.index()] = v;
        }
        let old_unknown: heapless::Vec<usize, MAX_PARAMS> =
            self.split.unknown().iter().copied().collect();
        self.split = KnownUnknownSplit::new(&pc.estimate);
        let mut theta_u = [0.0; MAX_PARAMS];
        let n = self.split.unknown().len();
        for (j, &c) in self.split.unknown().iter().enumerate() {
            theta_u[j] = self.theta[c];
        }
        self.rls.reset(&theta_u[..n], self.p0);
        if let Some((_, bc)) = &mut self.noise {
            // a held parameter given a restart value is held at that value, not at its estimate
            let restarted: heapless::Vec<usize, MAX_PARAMS> =
                pc.initial.iter().map(|(id, _)| id.index()).collect();
            bc.hold(&old_unknown, &self.split, &restarted);
            bc.reset(&theta_u[..n], self.p0);
        }
        if let Some(f) = &mut self.prefilter {
            f.reset();
        }
        if let Some(t) = &mut self.trajectory {
            t.capture(&self.geometry, self.split.unknown(), &self.theta);
        }
        self.phase = Phase::PostCapture;
        self.locate_reported();
    }

    /// Where each reported parameter sits among the current unknowns (after the split changed).
    fn locate_reported(&mut self) {
        for (slot, id) in self.reported_slot.iter_mut().zip(&self.reported) {
            *slot = self.split.unknown().iter().position(|&u| u == id.index());
        }
    }

    fn publish(&mut self) {
        for (i, id) in self.reported.iter().enumerate() {
            self.estimates[i] = self.theta[id.index()];
            self.sigmas[i] =
                self.reported_slot[i].map_or(0.0, |j| match (&self.trajectory, &self.noise) {
                    (Some(t), _) => t.sigma(j),
                    (None, None) => self.rls.sigma(j),
                    (None, Some((_, bc))) => bc.sigma(j),
                });
        }
    }
}
