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
use crate::rls::{Covariance, Rls};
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
    /// bit i: the prior's share of reported parameter i's variance is at least
    /// `identifiability::NOT_EXCITED_SHARE` (the information test alone)
    prior_dominated: u64,
    /// bit i: reported parameter i is not excited (`identifiability`)
    not_excited: u64,
    /// workspace: the RLS's P for the excitation test
    covariance: Covariance,
    /// workspace: each unknown's prior variance, forgotten (`Rls::prior_variance`)
    prior_variances: [f64; MAX_PARAMS],
    /// the regressor's first-moment columns are needed: a CoM is unknown, a known first
    /// moment is not 0, or the prefilter filters every column (its state is checkpointed);
    /// else they only multiply a known 0 and are skipped (`Regressor::build_known_coms`)
    first_moments: bool,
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
            prior_dominated: 0,
            not_excited: 0,
            covariance: Covariance::zeros(),
            prior_variances: [0.0; MAX_PARAMS],
            first_moments: true,
            reported,
        };
        est.locate_reported();
        est.rls.scale_prior(&est.prior_scales());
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

    /// For each reported parameter estimated in the current phase, the prior's share of its
    /// variance (`identifiability::prior_share`: 1 before any data or while the data leave it
    /// in an unexcited combination, ~0 once they dominate); None while it is held known. With
    /// `method = "trajectory"` its variance over p0.
    /// Computed on demand (the full P, O(n^3)); the tick path tests a bound first (see
    /// [`Estimator::prior_dominated_mask`]).
    pub fn prior_share(&self, reported: usize) -> Option<f64> {
        let j = self.reported_slot[reported]?;
        if let Some(t) = &self.trajectory {
            return Some(t.information_sigma(j).powi(2) / self.p0);
        }
        let (g, len) = self.gradient_slots(reported);
        let p = self.rls.covariance();
        let n = self.split.unknown().len();
        let prior: Vec<f64> = (0..n).map(|k| self.rls.prior_variance(k)).collect();
        Some(identifiability::prior_share(&p, n, &prior, &g[..len]))
    }

    /// Reported parameter i is estimated in the current phase (not held known).
    pub fn is_estimated(&self, reported: usize) -> bool {
        self.reported_slot[reported].is_some()
    }

    /// Bit i set: reported parameter i is estimated now and the prior's share of its variance
    /// is at least `identifiability::NOT_EXCITED_SHARE` (or not a number): the information
    /// half of [`Estimator::not_excited_mask`].
    pub fn prior_dominated_mask(&self) -> u64 {
        self.prior_dominated
    }

    /// Bit i set: reported parameter i is estimated in this phase but not excited
    /// (`identifiability`): its prior share is at least `identifiability::NOT_EXCITED_SHARE`,
    /// or its relative 1-sigma above `identifiability::NOT_DETERMINED_SIGMA`.
    pub fn not_excited_mask(&self) -> u64 {
        self.not_excited
    }

    /// The combinations of the current unknowns that the data inform no more than the prior
    /// (`identifiability::unexcited_combinations`), as (unknown's theta column, coefficient)
    /// lists; empty with `method = "trajectory"`. Allocates: for reports and tests.
    pub fn unexcited_combinations(&self) -> Vec<(f64, Vec<(usize, f64)>)> {
        if self.trajectory.is_some() {
            return Vec::new();
        }
        let unknown = self.split.unknown();
        let p = self.rls.covariance();
        let prior: Vec<f64> = (0..unknown.len())
            .map(|k| self.rls.prior_variance(k))
            .collect();
        identifiability::unexcited_combinations(&p, unknown.len(), &prior)
            .into_iter()
            .map(|c| {
                let dir = unknown.iter().copied().zip(c.direction).collect();
                (c.prior_share, dir)
            })
            .collect()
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
        let scale = self.prior_scales();
        self.rls.restore_prior(self.robot.n_dof(), &scale);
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
                        not_excited: self.not_excited.count_ones() as usize,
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
            self.build_regressor(s);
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
                not_excited: self.not_excited.count_ones() as usize,
                gripper_pending: false,
            });
        }
        self.build_regressor(s);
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
            not_excited: self.not_excited.count_ones() as usize,
            non_physical: self.non_physical(),
            gripper_pending: false,
        })
    }

    /// The RLS prior's scale per unknown (P0 = p0 diag(scale)): 1, except for a body whose CoM
    /// is unknown, where the prior is that of a point mass of unknown size anywhere within the
    /// body's size `L = max(|joint|, |CoM reference|)` of the reference point: `h = m d`,
    /// `izz_r ~ m |d|^2`, so variances p0 for m, `p0 L^2` for h and `p0 L^4` for izz_r. With
    /// `p0 I` instead the data's first informed directions move m and h in raw units while
    /// izz_r stays at its guess, which leaves the restarted body non-physical for seconds
    /// (`m izz_r < |h|^2`; docs/RESULTS.md). With `[estimator.noise]` the prior stays p0 I.
    fn prior_scales_for(&self, split: &KnownUnknownSplit, g: &Geometry) -> [f64; MAX_PARAMS] {
        let mut scale = [1.0; MAX_PARAMS];
        if self.noise.is_some() {
            // the bias compensation models the prior as p0 I (`noise`): kept
            return scale;
        }
        let unknown = split.unknown();
        for (j, &c) in unknown.iter().enumerate() {
            let id = ParamId::from_index(c);
            let k = id.body;
            let com_unknown = unknown.iter().any(|&u| {
                ParamId::from_index(u).body == k && ParamId::from_index(u).param.is_com()
            });
            if !com_unknown {
                continue;
            }
            let norm = |v: [f64; 2]| v[0].hypot(v[1]);
            let l2 = norm(g.joint[k]).max(norm(g.com[k])).powi(2);
            if l2 > 0.0 && l2.is_finite() {
                scale[j] = match id.param {
                    BodyParam::Mass => 1.0,
                    BodyParam::Izz => l2 * l2,
                    BodyParam::ComX | BodyParam::ComY => l2,
                };
            }
        }
        scale
    }

    fn prior_scales(&self) -> [f64; MAX_PARAMS] {
        self.prior_scales_for(&self.split, &self.geometry)
    }

    /// Y for the sample, without the first-moment columns when they only multiply a known 0
    /// (the same estimates, bit for bit: `KnownUnknownSplit::apply` skips them then).
    fn build_regressor(&mut self, s: &Sample) {
        if self.first_moments {
            self.regressor.build(&self.geometry, s);
        } else {
            self.regressor.build_known_coms(&self.geometry, s);
        }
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
        self.rls
            .scale_prior(&self.prior_scales_for(&self.split, &self.geometry));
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

    /// Where each reported parameter sits among the current unknowns (after the split changed),
    /// and whether the first-moment columns are needed.
    fn locate_reported(&mut self) {
        let theta = &self.theta;
        let known_zero = (0..self.robot.n_bodies()).all(|k| {
            let [_, _, hx, hy] = barycentric::columns(k);
            theta[hx] == 0.0 && theta[hy] == 0.0
        });
        self.first_moments =
            self.split.has_unknown_com() || self.prefilter.is_some() || !known_zero;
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
            (Some(t), _) => t.information_covariance(a, b),
            (None, None) => self.rls.scaled_covariance(a, b),
            (None, Some((_, bc))) => bc.covariance()[(a, b)],
        }
    }

    /// 1-sigma of the unknown `j` from whichever estimator runs.
    fn sigma_of(&self, j: usize) -> f64 {
        match (&self.trajectory, self.noise.as_deref()) {
            (Some(t), _) => t.information_sigma(j),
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
        // the excitation test reads the information the data hold, withheld or not
        self.update_excitation();
        if self.trajectory.as_ref().is_some_and(|t| !t.sigma_known()) {
            for i in 0..self.reported.len() {
                if self.reported_slot[i].is_some() {
                    self.sigmas[i] = f64::INFINITY;
                }
            }
        }
    }

    /// The excitation test of every reported parameter (`identifiability`), after `publish`
    /// computed the sigmas. The prior's share of any combination is at most
    /// `lambda_max(P) / p_prior <= trace(P) / p_prior`; while that bound is below
    /// `NOT_EXCITED_SHARE` (once the data dominate) no share can reach it and the full P
    /// (O(n^3)) is not formed.
    fn update_excitation(&mut self) {
        let n = self.split.unknown().len();
        for j in 0..n {
            self.prior_variances[j] = self.rls.prior_variance(j);
        }
        let exact = self.trajectory.is_none() && {
            let trace: f64 = (0..n)
                .map(|j| self.rls.variance(j) / self.prior_variances[j])
                .sum();
            trace.is_nan() || trace >= identifiability::NOT_EXCITED_SHARE
        };
        if exact {
            self.rls.covariance_into(&mut self.covariance);
        }
        let (mut dominated, mut mask) = (0u64, 0u64);
        for i in 0..self.reported.len().min(64) {
            let Some(j) = self.reported_slot[i] else {
                continue;
            };
            let share = match &self.trajectory {
                Some(t) => t.information_sigma(j).powi(2) / self.p0,
                None if exact => {
                    let (g, len) = self.gradient_slots(i);
                    let prior = &self.prior_variances[..n];
                    identifiability::prior_share(&self.covariance, n, prior, &g[..len])
                }
                None => 0.0,
            };
            let scale = self.scale_of(i);
            let sigma = self.sigmas[i];
            let undetermined = scale > 0.0
                && (sigma.is_nan() || sigma > identifiability::NOT_DETERMINED_SIGMA * scale);
            let prior = share.is_nan() || share >= identifiability::NOT_EXCITED_SHARE;
            if prior {
                dominated |= 1 << i;
            }
            if prior || undetermined {
                mask |= 1 << i;
            }
        }
        self.prior_dominated = dominated;
        self.not_excited = mask;
    }

    /// The gradient of reported parameter i over the current unknowns of its body, as
    /// (slot, coefficient) pairs (the leading `len` of the array).
    fn gradient_slots(&self, i: usize) -> ([(usize, f64); 4], usize) {
        let grad = barycentric::reported_gradient(&self.theta, self.reported[i]);
        let mut g = [(0, 0.0); 4];
        let mut len = 0;
        for (slot, &a) in self.body_slots[i].iter().zip(&grad) {
            if let (Some(slot), true) = (slot, a != 0.0) {
                g[len] = (*slot, a);
                len += 1;
            }
        }
        (g, len)
    }

    /// The scale of reported parameter i for its relative sigma: |value| for a mass or izz,
    /// the body's size `max(|joint|, |CoM reference|)` for a CoM coordinate.
    fn scale_of(&self, i: usize) -> f64 {
        let id = self.reported[i];
        if id.param.is_com() {
            let k = id.body;
            let norm = |v: [f64; 2]| v[0].hypot(v[1]);
            norm(self.geometry.joint[k]).max(norm(self.geometry.com[k]))
        } else {
            self.estimates[i].abs()
        }
    }
}
