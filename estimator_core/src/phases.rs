//! The estimation process of the paper's Fig. 2: pre-capture refinement of all IPs, then at
//! capture (gripper closes) the unknown set switches, restart values and the new CoM apply and
//! the covariance of the unknowns is reset; post-capture estimation of the changed IPs.
//!
//! theta is barycentric (`barycentric`): per body m, izz about the reference point r (the CoM
//! in use, `geometry().com`) and the first moment h = m (c - r), so a CoM can be an unknown
//! like any other IP (`<body>.com_x`, `.com_y`). What is published is mass, CoM and izz about
//! the CoM, with sigmas mapped through the Jacobian of that map. At capture every body's
//! reference point moves to its CoM estimate (h = 0): the post-capture guess of an unknown CoM
//! is that estimate, or `[estimator.post_capture] com` where given.

use crate::barycentric;
use crate::identifiability;
use crate::noise::{BiasCompensation, EquationNoise};
use crate::prefilter::Prefilter;
use crate::regressor::{KnownUnknownSplit, Regressor, RegressorMatrix};
use crate::rls::Rls;
use crate::state::EstimatorState;
use crate::trajectory::TrajectoryEstimator;
use shared_types::{
    BodyParam, ColumnName, EstimationMethod, Geometry, ModelFile, ParamId, PostCaptureConfig,
    Quantity, RangeViolation, RobotModel, Sample, SensorRange, MAX_DOF, MAX_PARAMS,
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
        "with [estimator.noise], the CoM of \"{0}\" is estimated before the capture, so after \
         it {0}.izz, {0}.com_x and {0}.com_y must be estimated too (the held-parameter \
         uncertainty is carried for the paper's parameters, not for a CoM re-centred at capture)"
    )]
    NoiseHeldCom(String),
    #[error(
        "{section}: no motion can identify this combination of the unknowns (a point mass at a \
         joint belongs to either body alike; Wensing et al. 2017): {combination}; hold one of \
         these parameters known (e.g. one of the two bodies' CoM)"
    )]
    Unidentifiable {
        section: &'static str,
        combination: String,
    },
    #[error(
        "estimator.method = \"trajectory\" needs [estimator.noise]: the fit weighs every \
         measured coordinate by its noise"
    )]
    TrajectoryWithoutNoise,
    #[error("estimator.method = \"trajectory\" and estimator.prefilter: the trajectory fit needs the raw samples")]
    TrajectoryWithPrefilter,
    #[error(
        "estimator.method = \"trajectory\" with {0} unknown: the trajectory fit does not estimate a \
         CoM yet; use method = \"rls\" for an unknown CoM"
    )]
    TrajectoryWithCom(String),
}

/// A sample was rejected; the estimator state is untouched.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("sample has {got} links but the model has {expected}")]
    LinkCount { got: usize, expected: usize },
    #[error("sample time t = {0} is not finite")]
    NonFiniteTime(f64),
    #[error("{} = {value} is not finite", ColumnName(*quantity, *dof))]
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
    /// Number of current unknowns not (yet) excited by the data (`identifiability`): their
    /// estimate is still largely the prior's, whatever the sigma says.
    pub not_excited: usize,
    /// Number of current unknowns of bodies that are not physical (mass <= 0 or izz about the
    /// CoM <= 0, `barycentric::is_consistent`): such estimates must not be used as valid.
    pub non_physical: usize,
    /// The gripper bit is set but has not held for `gripper_debounce_samples` yet: the sample
    /// was not taken in (estimates unchanged).
    pub gripper_pending: bool,
}

/// Online estimator: the constant model plus its per-step workspace; `step` never allocates.
#[derive(Debug, Clone)]
pub struct Estimator {
    robot: RobotModel,
    geometry: Geometry,
    p0: f64,
    post_capture: Option<PostCaptureConfig>,
    phase: Phase,
    /// `gripper_debounce_samples`: closed samples in a row that make the capture
    debounce: u32,
    /// closed samples in a row so far (pre-capture)
    gripper_run: u32,
    /// runs of closed samples shorter than `debounce` (ignored)
    gripper_glitches: u64,
    /// every parameter's value in use: known values and current estimates (paper eq. 30)
    theta: [f64; MAX_PARAMS],
    split: KnownUnknownSplit,
    rls: Rls,
    regressor: Regressor,
    prefilter: Option<Prefilter>,
    /// `[estimator.noise]`: the equations' noise (whitening) and the errors-in-variables
    /// compensation (`noise`); None: the paper's unit-weight RLS. Boxed (136 KiB): the
    /// `Estimator` stays small enough to move on a thread's stack
    noise: Option<Box<(EquationNoise, BiasCompensation)>>,
    /// the a-priori parameters (the noise weighting falls back on them when the current
    /// estimates make the row covariance singular)
    theta_prior: [f64; MAX_PARAMS],
    /// `method = "trajectory"`: the moving-horizon output-error fit replaces RLS (`trajectory`;
    /// boxed: its window is large)
    trajectory: Option<Box<TrajectoryEstimator>>,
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
    /// index among the current unknowns of each of the reported parameter's body's
    /// (m, izz_r, h_x, h_y) (the sigma maps through all of them)
    body_slots: Vec<[Option<usize>; 4]>,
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
        if let (Some(_), Some(pc)) = (&cfg.noise, &cfg.post_capture) {
            for id in cfg.estimate.iter().filter(|id| id.param.is_com()) {
                let all = [BodyParam::Izz, BodyParam::ComX, BodyParam::ComY];
                if !all
                    .iter()
                    .all(|&p| pc.estimate.contains(&ParamId::new(id.body, p)))
                {
                    let name = model.robot.bodies[id.body].name.clone();
                    return Err(EstimatorError::NoiseHeldCom(name));
                }
            }
        }
        Self::check_identifiable(model)?;
        let trajectory = cfg.method == EstimationMethod::Trajectory;
        if trajectory && cfg.prefilter.is_some() {
            return Err(EstimatorError::TrajectoryWithPrefilter);
        }
        if trajectory {
            let all = cfg
                .estimate
                .iter()
                .chain(cfg.post_capture.iter().flat_map(|pc| pc.estimate.iter()));
            if let Some(id) = all.into_iter().find(|id| id.param.is_com()) {
                let body = &model.robot.bodies[id.body].name;
                return Err(EstimatorError::TrajectoryWithCom(format!(
                    "{body}.{}",
                    id.param.name()
                )));
            }
        }
        let mut theta = [0.0; MAX_PARAMS];
        model.robot.theta(&mut theta);
        let split = KnownUnknownSplit::new(&cfg.estimate);
        let trajectory = match (trajectory, &cfg.noise) {
            (false, _) => None,
            (true, None) => return Err(EstimatorError::TrajectoryWithoutNoise),
            (true, Some(noise)) => Some(Box::new(
                TrajectoryEstimator::new(
                    &model.robot.geometry(),
                    split.unknown(),
                    noise,
                    cfg.force_hold_s,
                    &theta,
                )
                .with_forgetting(cfg.forgetting),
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
            debounce: cfg.gripper_debounce_samples.max(1),
            gripper_run: 0,
            gripper_glitches: 0,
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
                    Box::new((
                        EquationNoise::new(n),
                        BiasCompensation::new(theta_u, cfg.p0),
                    ))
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
            body_slots: vec![[None; 4]; reported.len()],
            reported,
        };
        est.locate_reported();
        est.publish();
        Ok(est)
    }

    /// Refuses an unknown set that no motion identifies (`identifiability`), in each phase
    /// with the a-priori CoMs of that phase.
    fn check_identifiable(model: &ModelFile) -> Result<(), EstimatorError> {
        let cfg = &model.estimator;
        let mut g = model.robot.geometry();
        let mut phases = vec![("estimator.estimate", g, &cfg.estimate)];
        if let Some(pc) = &cfg.post_capture {
            for &(body, com) in &pc.com {
                g.com[body] = com;
            }
            phases.push(("estimator.post_capture.estimate", g, &pc.estimate));
        }
        for (section, g, estimate) in phases {
            let unknown: Vec<usize> = estimate.iter().map(|id| id.index()).collect();
            if let Some(u) = identifiability::unidentifiable(&g, &unknown).first() {
                return Err(EstimatorError::Unidentifiable {
                    section,
                    combination: u.describe(&model.robot),
                });
            }
        }
        Ok(())
    }

    /// The a-priori robot model.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The geometry in use; `com` holds the reference points of theta's barycentric parameters
    /// (the a-priori CoMs, re-centred on the estimates at capture; see [`Estimator::theta`]).
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Pre-capture runs of the gripper bit shorter than `gripper_debounce_samples`: ignored.
    pub fn gripper_glitches(&self) -> u64 {
        self.gripper_glitches
    }

    /// Closed gripper samples in a row so far, before the capture (checkpointed).
    pub fn gripper_run(&self) -> u32 {
        self.gripper_run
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
        self.reported_slot[reported].map(|j| match (&self.trajectory, self.noise.as_deref()) {
            (Some(t), _) => t.sigma(j).powi(2) / self.p0,
            (None, None) => self.rls.variance(j) / self.p0,
            (None, Some((_, bc))) => bc.covariance()[(j, j)] / self.p0,
        })
    }

    /// Bit i set: reported parameter i is estimated in this phase but not yet excited (its
    /// prior share is at least `identifiability::NOT_EXCITED_SHARE`).
    pub fn not_excited_mask(&self) -> u64 {
        (0..self.reported.len().min(64))
            .filter(|&i| {
                self.prior_share(i)
                    .is_some_and(|s| s.is_nan() || s >= identifiability::NOT_EXCITED_SHARE)
            })
            .fold(0, |m, i| m | 1 << i)
    }

    /// Every parameter's value in use, in regressor column order, barycentric about the
    /// reference points of [`Estimator::geometry`] (`barycentric`): the reported values are
    /// [`Estimator::estimates`].
    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.robot.n_params()]
    }

    /// Number of current unknowns whose body is not physical: mass <= 0 or izz about the CoM
    /// <= 0 (`m izz_r - |h|^2 <= 0`), or not a number. Flagged, not projected: the filter's
    /// state stays as the data drive it, and the estimates are marked not valid.
    pub fn non_physical(&self) -> usize {
        self.split
            .unknown()
            .iter()
            .filter(|&&c| !barycentric::is_consistent(&self.theta, ParamId::from_index(c).body))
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
        if let Some((_, bc)) = self.noise.as_deref_mut() {
            bc.restore(c.rls_theta.len(), &c.noise);
        }
        self.phase = if c.post_capture {
            Phase::PostCapture
        } else {
            Phase::PreCapture
        };
        self.gripper_run = c.gripper_run;
        self.gripper_glitches = c.gripper_glitches;
        if let Some(t) = &mut self.trajectory {
            // the fit starts over from the saved estimates (its window is not saved)
            t.capture(&self.geometry, self.split.unknown(), &self.theta);
        }
        self.publish();
    }

    /// With `method = "trajectory"`: the moving-horizon fit.
    pub fn trajectory(&self) -> Option<&TrajectoryEstimator> {
        self.trajectory.as_deref()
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
        self.noise.as_deref().map(|(_, bc)| bc)
    }

    /// Takes in one sample (paper eq. 31 + RLS). A rejected sample leaves the state untouched.
    pub fn step(&mut self, s: &Sample) -> Result<StepReport, StepError> {
        self.validate(s)?;
        let mut captured_now = false;
        if self.phase == Phase::PreCapture {
            // the capture is the sample at which the bit has been set for `debounce` samples in
            // a row; the samples before it are not taken in (pre- or post-capture physics is
            // not known yet). A shorter run is a glitch (a contact bounce, a flipped bit).
            if s.gripper {
                let run = self.gripper_run.saturating_add(1);
                if run < self.debounce {
                    self.gripper_run = run;
                    return Ok(StepReport {
                        residual_norm: 0.0,
                        captured_now: false,
                        covariance_reset: false,
                        non_physical: self.non_physical(),
                        not_excited: self.not_excited_mask().count_ones() as usize,
                        gripper_pending: true,
                    });
                }
                if self.post_capture.is_none() {
                    return Err(StepError::CaptureWithoutPostCapture);
                }
                self.gripper_run = 0;
                self.capture();
                captured_now = true;
            } else if self.gripper_run > 0 {
                self.gripper_run = 0;
                self.gripper_glitches += 1;
            }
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
                not_excited: self.not_excited_mask().count_ones() as usize,
                gripper_pending: false,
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
        if let Some((equations, bc)) = self.noise.as_deref_mut() {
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
        match self.noise.as_deref_mut() {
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
            not_excited: self.not_excited_mask().count_ones() as usize,
            non_physical: self.non_physical(),
            gripper_pending: false,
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
        // every body to the paper's parameters about its current CoM estimate (a no-op for
        // bodies whose CoM was known), then the new a-priori CoMs and restart values
        for k in 0..self.robot.n_bodies() {
            barycentric::recentre(&mut self.theta, &mut self.geometry.com[k], k);
        }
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
        if let Some((_, bc)) = self.noise.as_deref_mut() {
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
        let unknown = self.split.unknown();
        let slot_of = |col: usize| unknown.iter().position(|&u| u == col);
        for (i, id) in self.reported.iter().enumerate() {
            self.reported_slot[i] = slot_of(id.index());
            self.body_slots[i] = barycentric::columns(id.body).map(slot_of);
        }
    }

    /// Covariance of the current unknowns `a` and `b` (slots).
    fn covariance(&self, a: usize, b: usize) -> f64 {
        match (&self.trajectory, self.noise.as_deref()) {
            // the trajectory fit keeps its sigmas only (it is refused with a CoM unknown, the
            // one case that maps a covariance)
            (Some(t), _) => {
                if a == b {
                    t.sigma(a).powi(2)
                } else {
                    0.0
                }
            }
            (None, None) => self.rls.scaled_covariance(a, b),
            (None, Some((_, bc))) => bc.covariance()[(a, b)],
        }
    }

    /// 1-sigma of the unknown `j` from whichever estimator runs.
    fn sigma_of(&self, j: usize) -> f64 {
        match (&self.trajectory, self.noise.as_deref()) {
            (Some(t), _) => t.sigma(j),
            (None, None) => self.rls.sigma(j),
            (None, Some((_, bc))) => bc.sigma(j),
        }
    }

    /// The reported values (mass, CoM, izz about the CoM) and their sigmas: the covariance of
    /// the body's barycentric unknowns mapped by the gradient of the reported value.
    fn publish(&mut self) {
        for i in 0..self.reported.len() {
            let id = self.reported[i];
            let r = self.geometry.com[id.body];
            self.estimates[i] = barycentric::reported_value(&self.theta, r, id);
            let g = barycentric::reported_gradient(&self.theta, id);
            let slots = self.body_slots[i];
            let own = id.param.offset();
            let alone = (0..4).all(|a| a == own || g[a] == 0.0 || slots[a].is_none());
            self.sigmas[i] = match self.reported_slot[i] {
                None => 0.0,
                // only the parameter's own column counts (its body's CoM known): P_jj
                Some(j) if alone => g[own].abs() * self.sigma_of(j),
                Some(_) => {
                    let mut v = 0.0;
                    for a in 0..4 {
                        for b in 0..4 {
                            if let (Some(sa), Some(sb)) = (slots[a], slots[b]) {
                                if g[a] != 0.0 && g[b] != 0.0 {
                                    v += g[a] * g[b] * self.covariance(sa, sb);
                                }
                            }
                        }
                    }
                    v.max(0.0).sqrt()
                }
            };
        }
    }
}
