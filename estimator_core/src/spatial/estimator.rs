//! RLS estimation of a spatial robot's unknown parameters with the capture phases (paper
//! Fig. 2 in 3-D): the known/unknown split of eq. 31 on the barycentric regressor, through a
//! linear map from the unknowns to the regressor's parameters.
//!
//! The unknowns are named in the reported form (mass, CoM, inertia about the CoM). Per body,
//! with the others known, the barycentric `theta = A z + b` is linear in them:
//! - mass m (CoM known): `m`, `m c` and `m S(c)` (S(c) = |c|^2 1 - c c') all scale with m;
//! - inertia about the CoM (CoM known): enters I_O with coefficient 1;
//! - a CoM component: estimated as the first moment h_i = m c_i; the body's six inertia entries
//!   (which the model file then requires estimated too) as I_O, from which I_C = I_O - m S(c)
//!   is reported.
//!
//! A phase whose unknowns no motion can identify (a regrouping across a joint) is refused at
//! construction, naming the combination. [`SpatialEstimator::step`] does not allocate.
//!
//! With `[estimator.noise]` the equations are weighed by their noise and the errors-in-variables
//! bias is compensated exactly as for planar robots ([`crate::noise`]: the same code, through
//! [`super::noise`]), and the sigmas follow from the noise. Without it the sigmas are the RLS's
//! (P times the residual variance per equation). Either way the unknowns' covariance is mapped
//! to the reported form by the gradient of the reported values (CoM = h / m, inertia about the
//! CoM = I_O - m S(c)).

use super::identifiability::{null_directions, stacked_regressor};
use super::kinematics::SpatialGeometry;
use super::noise::SpatialEquationNoise;
use super::regressor::SpatialRegressor;
use super::trajectory::SpatialTrajectory;
use crate::noise::{BiasCompensationN, UnknownColumns};
use crate::rls::RlsN;
use nalgebra::SMatrix;
use shared_types::spatial::{
    parallel_axis, SpatialModelFile, SpatialParam, SpatialParamId, SpatialRobot, SpatialSample,
    SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS,
};
use shared_types::EstimationMethod;

/// The RLS of spatial robots: up to 80 unknowns, 13 equations per sample.
pub type SpatialRls = RlsN<SPATIAL_MAX_PARAMS, SPATIAL_MAX_DOF>;
/// The bias compensation of spatial robots (`[estimator.noise]`).
pub type SpatialBiasCompensation = BiasCompensationN<SPATIAL_MAX_PARAMS, SPATIAL_MAX_DOF>;
type UnknownMatrix = SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS>;

/// Failure to set up a spatial estimator.
#[derive(Debug, thiserror::Error)]
pub enum SpatialEstimatorError {
    #[error(
        "{phase} unknowns cannot be identified from any motion: the combination {combination} \
         leaves every generalized force unchanged (estimate fewer parameters, or hold one of \
         these known)"
    )]
    Unidentifiable { phase: String, combination: String },
    #[error(
        "with [estimator.noise], the CoM of \"{0}\" is estimated before the capture, so after \
         it either all of {0}'s CoM and inertia or none of its parameters must be estimated \
         (the held-parameter uncertainty is carried for the first moments, not for a CoM held \
         at its estimate under a re-estimated mass)"
    )]
    NoiseHeldCom(String),
    #[error("spatial model has {joints} joints but the sample has {sample}")]
    Shape { joints: usize, sample: usize },
    #[error("sample at t = {t}: {what} = {value} is not usable (non-finite, or not a unit quaternion); sample refused")]
    BadSample {
        t: f64,
        what: &'static str,
        value: f64,
    },
}

/// What one step saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialStepReport {
    pub innovation_norm: f64,
    /// true on the sample where the post-capture phase began
    pub captured: bool,
    /// The gripper bit is set but has not held for `gripper_debounce_samples` yet: the sample
    /// was not taken in (estimates unchanged), as for planar robots.
    pub gripper_pending: bool,
}

/// The unknowns of one phase: per unknown the barycentric columns it enters and how.
#[derive(Debug, Clone)]
struct UnknownMap {
    n: usize,
    ids: [SpatialParamId; SPATIAL_MAX_PARAMS],
    /// per unknown: (theta index, coefficient), at most 10 terms
    terms: [[(usize, f64); 10]; SPATIAL_MAX_PARAMS],
    counts: [usize; SPATIAL_MAX_PARAMS],
    /// the known part of theta
    b: [f64; SPATIAL_MAX_PARAMS],
    /// bodies whose CoM is estimated (their unknowns are h and I_O)
    com_free: [bool; 8],
}

impl UnknownMap {
    /// From the current reported values of every parameter and the unknown list; also
    /// returns the initial z (leading entries). No allocation.
    fn new(
        reported: &[f64],
        unknown: &[SpatialParamId],
        n_bodies: usize,
    ) -> (Self, [f64; SPATIAL_MAX_PARAMS]) {
        let mut map = UnknownMap {
            n: unknown.len(),
            ids: [SpatialParamId::new(0, SpatialParam::Mass); SPATIAL_MAX_PARAMS],
            terms: [[(0, 0.0); 10]; SPATIAL_MAX_PARAMS],
            counts: [0; SPATIAL_MAX_PARAMS],
            b: [0.0; SPATIAL_MAX_PARAMS],
            com_free: [false; 8],
        };
        let var = |id: SpatialParamId| unknown.iter().position(|u| *u == id);
        let mut z0 = [0.0; SPATIAL_MAX_PARAMS];
        for (j, id) in unknown.iter().enumerate() {
            map.ids[j] = *id;
        }
        for k in 0..n_bodies {
            let r = &reported[10 * k..10 * k + 10];
            let (m, c) = (r[0], [r[1], r[2], r[3]]);
            let s = parallel_axis(c);
            let p = |param: SpatialParam| var(SpatialParamId::new(k, param));
            let com_free = SpatialParam::ALL
                .iter()
                .any(|q| q.is_com() && p(*q).is_some());
            map.com_free[k] = com_free;
            let push = |v: usize, idx: usize, coef: f64, map: &mut UnknownMap| {
                map.terms[v][map.counts[v]] = (idx, coef);
                map.counts[v] += 1;
            };
            let mv = p(SpatialParam::Mass);
            match mv {
                Some(v) => {
                    push(v, 10 * k, 1.0, &mut map);
                    z0[v] = m;
                }
                None => map.b[10 * k] = m,
            }
            for i in 0..3 {
                let idx = 10 * k + 1 + i;
                match (p(SpatialParam::ALL[1 + i]), mv) {
                    (Some(v), _) => {
                        push(v, idx, 1.0, &mut map);
                        z0[v] = m * c[i];
                    }
                    (None, Some(v)) => push(v, idx, c[i], &mut map),
                    (None, None) => map.b[idx] = m * c[i],
                }
            }
            for j in 0..6 {
                let idx = 10 * k + 4 + j;
                let iv = p(SpatialParam::ALL[4 + j]);
                if com_free {
                    // validated: every inertia entry is unknown, estimated as I_O
                    let v = iv.expect("the model file requires the inertia with the CoM");
                    push(v, idx, 1.0, &mut map);
                    z0[v] = r[4 + j] + m * s[j];
                    continue;
                }
                match iv {
                    Some(v) => {
                        push(v, idx, 1.0, &mut map);
                        z0[v] = r[4 + j];
                    }
                    None => map.b[idx] += r[4 + j],
                }
                match mv {
                    Some(v) => push(v, idx, s[j], &mut map),
                    None => map.b[idx] += m * s[j],
                }
            }
        }
        (map, z0)
    }

    /// The reported values the unknowns z imply (known entries of `reported` untouched).
    fn report(&self, z: &[f64], reported: &mut [f64]) {
        for j in 0..self.n {
            let id = self.ids[j];
            if !(self.com_free[id.body] && (id.param.is_com() || id.param.is_inertia())) {
                reported[id.index()] = z[j];
            }
        }
        for k in 0..8 {
            if !self.com_free[k] {
                continue;
            }
            let m = reported[10 * k];
            let mut i_o = [0.0; 6];
            for j in 0..self.n {
                let id = self.ids[j];
                if id.body != k {
                    continue;
                }
                if id.param.is_com() {
                    reported[id.index()] = z[j] / m;
                } else if id.param.is_inertia() {
                    i_o[id.param.offset() - 4] = z[j];
                }
            }
            let s = parallel_axis([
                reported[10 * k + 1],
                reported[10 * k + 2],
                reported[10 * k + 3],
            ]);
            for j in 0..6 {
                reported[10 * k + 4 + j] = i_o[j] - m * s[j];
            }
        }
    }

    /// Writes `Y_u = Y A` and `rhs = tau - Y b` (eq. 31).
    fn apply(
        &self,
        y: &UnknownMatrix,
        rows: usize,
        cols: usize,
        tau: &[f64],
        y_u: &mut UnknownMatrix,
        rhs: &mut [f64],
    ) {
        for r in 0..rows {
            let mut v = tau[r];
            for c in 0..cols {
                v -= y[(r, c)] * self.b[c];
            }
            rhs[r] = v;
            for j in 0..self.n {
                y_u[(r, j)] = self.terms[j][..self.counts[j]]
                    .iter()
                    .map(|(idx, coef)| coef * y[(r, *idx)])
                    .sum();
            }
        }
    }

    /// The barycentric parameters `theta = A z + b` the unknowns z imply.
    fn theta(&self, z: &[f64], out: &mut [f64; SPATIAL_MAX_PARAMS]) {
        *out = self.b;
        for j in 0..self.n {
            for (idx, coef) in &self.terms[j][..self.counts[j]] {
                out[*idx] += coef * z[j];
            }
        }
    }

    /// The slot of a parameter among the unknowns.
    fn slot(&self, id: SpatialParamId) -> Option<usize> {
        self.ids[..self.n].iter().position(|u| *u == id)
    }

    /// The gradient of the reported value of `id` in the unknowns (`reported`: the values the
    /// current unknowns imply), as at most 5 (slot, derivative) pairs; None if `id` is not
    /// estimated in this phase. CoM-free bodies: `c = h / m`, `I_C = I_O - m S(h / m)`.
    fn gradient(&self, id: SpatialParamId, reported: &[f64]) -> Option<([(usize, f64); 5], usize)> {
        let own = self.slot(id)?;
        let mut g = [(own, 1.0), (0, 0.0), (0, 0.0), (0, 0.0), (0, 0.0)];
        let k = id.body;
        if !self.com_free[k] || !(id.param.is_com() || id.param.is_inertia()) {
            return Some((g, 1));
        }
        let m = reported[10 * k];
        let c = [
            reported[10 * k + 1],
            reported[10 * k + 2],
            reported[10 * k + 3],
        ];
        let mass = self.slot(SpatialParamId::new(k, SpatialParam::Mass));
        let h = |i: usize| self.slot(SpatialParamId::new(k, SpatialParam::ALL[1 + i]));
        let mut count = 1;
        if id.param.is_com() {
            let i = id.param.offset() - 1;
            g[0].1 = 1.0 / m;
            if let Some(v) = mass {
                g[1] = (v, -c[i] / m);
                count = 2;
            }
            return Some((g, count));
        }
        // d S_j / d c_i of S(c) = [cy^2 + cz^2, cx^2 + cz^2, cx^2 + cy^2, -cx cy, -cx cz, -cy cz]
        let [x, y, z] = c;
        let ds: [[f64; 6]; 3] = [
            [0.0, 2.0 * x, 2.0 * x, -y, -z, 0.0],
            [2.0 * y, 0.0, 2.0 * y, -x, 0.0, -z],
            [2.0 * z, 2.0 * z, 0.0, 0.0, -x, -y],
        ];
        let j = id.param.offset() - 4;
        for (i, d) in ds.iter().enumerate() {
            if d[j] != 0.0 {
                if let Some(v) = h(i) {
                    g[count] = (v, -d[j]);
                    count += 1;
                }
            }
        }
        if let Some(v) = mass {
            g[count] = (v, parallel_axis(c)[j]);
            count += 1;
        }
        Some((g, count))
    }

    /// Checks the unknowns against the structural null space of the chain; names a
    /// combination of unknowns that no motion identifies.
    fn check(&self, robot: &SpatialRobot, phase: &str) -> Result<(), SpatialEstimatorError> {
        let y = stacked_regressor(robot);
        let mut yu = nalgebra::DMatrix::zeros(y.nrows(), self.n);
        for j in 0..self.n {
            for (idx, coef) in &self.terms[j][..self.counts[j]] {
                let col = y.column(*idx) * *coef;
                let mut dst = yu.column_mut(j);
                dst += col;
            }
        }
        let cols: Vec<usize> = (0..self.n).collect();
        let name = |j: usize| {
            let id = self.ids[j];
            let body = &robot.bodies[id.body].name;
            if self.com_free[id.body] && (id.param.is_com() || id.param.is_inertia()) {
                format!("{body}.{}", id.param.barycentric_name())
            } else {
                format!("{body}.{}", id.param.name())
            }
        };
        match null_directions(&yu, &cols).first() {
            None => Ok(()),
            Some(d) => Err(SpatialEstimatorError::Unidentifiable {
                phase: phase.to_string(),
                combination: d.describe(&name),
            }),
        }
    }
}

impl UnknownColumns<SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS> for UnknownMap {
    fn n_unknown(&self) -> usize {
        self.n
    }
    fn unknown_entry(&self, y: &UnknownMatrix, row: usize, j: usize) -> f64 {
        self.terms[j][..self.counts[j]]
            .iter()
            .map(|(idx, coef)| coef * y[(row, *idx)])
            .sum()
    }
    /// `Y b`: the known part is the map's own (theta is `A z + b` with z the unknowns).
    fn known_part(&self, y: &UnknownMatrix, row: usize, _theta: &[f64], n_params: usize) -> f64 {
        (0..n_params).map(|c| y[(row, c)] * self.b[c]).sum()
    }
}

/// `[estimator.noise]`'s state: the equations' noise and the bias compensation.
#[derive(Debug, Clone)]
struct NoiseWeighting {
    equations: SpatialEquationNoise,
    compensation: SpatialBiasCompensation,
    /// the barycentric parameters at the phase's start (the weighting falls back on them when
    /// the current estimates make the row covariance singular)
    theta_prior: [f64; SPATIAL_MAX_PARAMS],
    /// after a capture: the pre-capture map, whose columns are the held unknowns'
    held_map: Option<Box<UnknownMap>>,
    /// the held unknowns' whitened columns
    y_held: Box<UnknownMatrix>,
}

/// A borrowed view of the spatial estimator's state for checkpoints.
pub(crate) struct SpatialStateRef<'a> {
    pub post_capture: bool,
    pub gripper_run: u32,
    pub gripper_glitches: u64,
    pub reported: &'a [f64],
    pub rls: crate::rls::RlsState<'a>,
    /// with `[estimator.noise]`: the phase's prior theta and the bias compensation
    pub noise: Option<(&'a [f64], &'a SpatialBiasCompensation)>,
}

/// The spatial estimator: pre-capture, then (on the first sample with the gripper closed)
/// post-capture with the unknowns of `[estimator.post_capture]`.
#[derive(Debug, Clone)]
pub struct SpatialEstimator {
    model: SpatialModelFile,
    geometry: SpatialGeometry,
    regressor: Box<SpatialRegressor>,
    rls: Box<SpatialRls>,
    map: Box<UnknownMap>,
    y_u: Box<UnknownMatrix>,
    rhs: [f64; SPATIAL_MAX_DOF],
    /// reported values of every parameter in use
    reported: [f64; SPATIAL_MAX_PARAMS],
    post_map: Option<Box<UnknownMap>>,
    post_capture: bool,
    /// `gripper_debounce_samples`: closed samples in a row that make the capture
    debounce: u32,
    /// closed samples in a row so far (pre-capture)
    gripper_run: u32,
    /// runs of closed samples shorter than `debounce` (ignored)
    gripper_glitches: u64,
    /// the barycentric parameters in use (`A z + b`)
    theta: [f64; SPATIAL_MAX_PARAMS],
    noise: Option<Box<NoiseWeighting>>,
    /// `method = "trajectory"`: the moving-horizon fit ([`super::trajectory`]) publishes the
    /// estimates; the RLS above runs alongside unweighted, as its equation-error start
    trajectory: Option<Box<SpatialTrajectory>>,
    reported_ids: Vec<SpatialParamId>,
    estimates: Vec<f64>,
    sigmas: Vec<f64>,
}

impl SpatialEstimator {
    /// Builds every buffer and checks the identifiability of each phase's unknowns.
    pub fn new(model: &SpatialModelFile) -> Result<Self, SpatialEstimatorError> {
        let robot = &model.robot;
        let mut reported = [0.0; SPATIAL_MAX_PARAMS];
        robot.reported_theta(&mut reported);
        let e = &model.estimator;
        let (map, z0) = UnknownMap::new(&reported, &e.estimate, robot.n_bodies());
        map.check(robot, "pre-capture [estimator] estimate")?;
        let post_map = match &e.post_capture {
            None => None,
            Some(pc) => {
                // checked with the prior values (the coefficients change with the estimates,
                // the null space does not: it is structural)
                let mut r = reported;
                for (id, v) in &pc.initial {
                    r[id.index()] = *v;
                }
                let (m, _) = UnknownMap::new(&r, &pc.estimate, robot.n_bodies());
                m.check(robot, "post-capture [estimator.post_capture] estimate")?;
                if e.noise.is_some() {
                    check_held_com(&map, &m, robot)?;
                }
                Some(Box::new(m))
            }
        };
        let n = e.estimate.len();
        let trajectory = match (e.method, &e.noise) {
            (EstimationMethod::Trajectory, Some(cfg)) => {
                let post = e.post_capture.as_ref().map(|pc| {
                    let mut r = reported;
                    for (id, v) in &pc.initial {
                        r[id.index()] = *v;
                    }
                    (pc.estimate.as_slice(), r)
                });
                Some(Box::new(SpatialTrajectory::new(
                    &SpatialGeometry::new(robot),
                    &e.estimate,
                    &reported,
                    post.as_ref().map(|(u, r)| (*u, &r[..])),
                    cfg,
                    e.forgetting,
                )))
            }
            _ => None,
        };
        // the trajectory fit weighs by the noise itself: its RLS runs unweighted (cheap)
        let noise = e
            .noise
            .as_ref()
            .filter(|_| trajectory.is_none())
            .map(|cfg| {
                let mut theta_prior = [0.0; SPATIAL_MAX_PARAMS];
                map.theta(&z0, &mut theta_prior);
                Box::new(NoiseWeighting {
                    equations: SpatialEquationNoise::new(cfg),
                    compensation: SpatialBiasCompensation::new(&z0[..n], e.p0),
                    theta_prior,
                    // sized here: the capture only overwrites it
                    held_map: post_map.as_ref().map(|_| Box::new(map.clone())),
                    y_held: Box::new(UnknownMatrix::zeros()),
                })
            });
        let reported_ids = e.reported_params();
        let mut est = SpatialEstimator {
            model: model.clone(),
            geometry: SpatialGeometry::new(robot),
            regressor: Box::new(SpatialRegressor::new()),
            rls: Box::new(SpatialRls::new(&z0[..n], e.p0, e.forgetting)),
            map: Box::new(map),
            y_u: Box::new(UnknownMatrix::zeros()),
            rhs: [0.0; SPATIAL_MAX_DOF],
            reported,
            post_map,
            post_capture: false,
            debounce: e.gripper_debounce_samples.max(1),
            gripper_run: 0,
            gripper_glitches: 0,
            theta: [0.0; SPATIAL_MAX_PARAMS],
            noise,
            trajectory,
            estimates: vec![0.0; reported_ids.len()],
            sigmas: vec![0.0; reported_ids.len()],
            reported_ids,
        };
        est.publish();
        Ok(est)
    }

    /// The unknowns' current values: the RLS's, or with `[estimator.noise]` the compensated.
    fn unknowns(&self) -> &[f64] {
        match &self.noise {
            None => self.rls.theta(),
            Some(w) => w.compensation.theta(),
        }
    }

    /// Covariance of the unknowns in slots a and b.
    fn covariance(&self, a: usize, b: usize) -> f64 {
        match &self.noise {
            None => self.rls.scaled_covariance(a, b),
            Some(w) => w.compensation.covariance()[(a, b)],
        }
    }

    /// The reported values, their sigmas (the unknowns' covariance through the gradient of the
    /// reported form) and the barycentric theta in use.
    fn publish(&mut self) {
        let mut z = [0.0; SPATIAL_MAX_PARAMS];
        let unknowns = self.unknowns();
        z[..unknowns.len()].copy_from_slice(unknowns);
        self.map.report(&z, &mut self.reported);
        self.map.theta(&z, &mut self.theta);
        for (i, id) in self.reported_ids.iter().enumerate() {
            self.estimates[i] = self.reported[id.index()];
            self.sigmas[i] = match self.map.gradient(*id, &self.reported) {
                None => 0.0,
                Some((g, count)) => {
                    let mut v = 0.0;
                    for (a, ga) in &g[..count] {
                        for (b, gb) in &g[..count] {
                            v += ga * gb * self.covariance(*a, *b);
                        }
                    }
                    v.max(0.0).sqrt()
                }
            };
        }
    }

    /// With `method = "trajectory"`: the fit's estimates and sigmas are the published ones.
    fn publish_trajectory(&mut self) {
        if let Some(t) = self.trajectory.as_deref() {
            for (i, id) in self.reported_ids.iter().enumerate() {
                self.estimates[i] = t.reported()[id.index()];
                self.sigmas[i] = t.sigma(*id);
            }
        }
    }

    /// Takes in one sample (paper eq. 31, one RLS update); never allocates.
    pub fn step(&mut self, s: &SpatialSample) -> Result<SpatialStepReport, SpatialEstimatorError> {
        let n = self.geometry.n_links;
        if s.n_links != n {
            return Err(SpatialEstimatorError::Shape {
                joints: n,
                sample: s.n_links,
            });
        }
        let bad = |what: &'static str, value: f64| SpatialEstimatorError::BadSample {
            t: s.t,
            what,
            value,
        };
        let (nc, nd) = (s.n_coords(), s.n_dof());
        for (what, values) in [
            ("q", &s.q[..nc]),
            ("rate", &s.dq[..nd]),
            ("acceleration", &s.ddq[..nd]),
            ("force", &s.tau[..nd]),
        ] {
            if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                return Err(bad(what, *v));
            }
        }
        if !s.t.is_finite() {
            return Err(bad("t", s.t));
        }
        let norm = s.q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > shared_types::spatial::QUATERNION_NORM_TOLERANCE {
            return Err(bad("quaternion norm", norm));
        }
        let mut captured = false;
        // as for planar robots (`crate::phases`): the capture is the sample at which the bit
        // has been set for `debounce` samples in a row; the samples before it are not taken in,
        // a shorter run is a glitch (counted). Without a post-capture phase the bit is ignored.
        if !self.post_capture && self.post_map.is_some() {
            if s.gripper {
                let run = self.gripper_run.saturating_add(1);
                if run < self.debounce {
                    self.gripper_run = run;
                    return Ok(SpatialStepReport {
                        innovation_norm: 0.0,
                        captured: false,
                        gripper_pending: true,
                    });
                }
                self.gripper_run = 0;
                if let Some(t) = &self.trajectory {
                    // the values held through the capture are the fit's
                    self.reported = *t.reported();
                }
                self.begin_post_capture();
                if let Some(t) = &mut self.trajectory {
                    t.capture(&self.reported);
                }
                captured = true;
            } else if self.gripper_run > 0 {
                self.gripper_run = 0;
                self.gripper_glitches += 1;
            }
        }
        self.regressor.build(&self.geometry, s);
        let (rows, cols) = (self.regressor.n_dof(), self.regressor.n_params());
        self.map.apply(
            &self.regressor.y,
            rows,
            cols,
            &s.tau,
            &mut self.y_u,
            &mut self.rhs,
        );
        if let Some(w) = self.noise.as_deref_mut() {
            let (eq, h) = (&mut w.equations, w.compensation.covariance());
            let theta = if eq.linearize(&self.geometry, s, &self.theta, &*self.map, h) {
                &self.theta
            } else {
                // the current estimates make R singular (e.g. non-physical): weigh by the prior
                eq.linearize(&self.geometry, s, &w.theta_prior, &*self.map, h);
                &w.theta_prior
            };
            eq.equations()
                .whiten(&*self.map, &mut self.y_u, &mut self.rhs, theta);
        }
        let update = self.rls.update(&self.y_u, &self.rhs, rows);
        if let Some(w) = self.noise.as_deref_mut() {
            let bc = &mut w.compensation;
            if update.covariance_reset {
                bc.restart();
            } else {
                let eq = w.equations.equations();
                if let Some(old) = &w.held_map {
                    let y = &self.regressor.y;
                    let held = bc.held();
                    eq.whiten_with(
                        held.len(),
                        |row, k| {
                            let slot = old.slot(SpatialParamId::from_index(held[k]));
                            slot.map_or(0.0, |j| old.unknown_entry(y, row, j))
                        },
                        &mut w.y_held,
                    );
                }
                bc.accumulate(
                    self.rls.forgetting(),
                    &self.y_u,
                    &w.y_held,
                    rows,
                    eq.bias_information(),
                    eq.bias_offset(),
                );
            }
            bc.solve(&self.rls);
        }
        self.publish();
        if let Some(t) = self.trajectory.as_deref_mut() {
            t.step(s, &self.reported);
        }
        self.publish_trajectory();
        Ok(SpatialStepReport {
            innovation_norm: update.innovation_norm,
            captured,
            gripper_pending: false,
        })
    }

    /// Capture: every parameter is held at its current estimate, the post-capture unknowns
    /// restart from their current (or `initial`) values with P = p0 I.
    fn begin_post_capture(&mut self) {
        self.post_capture = true;
        let Some(pc) = &self.model.estimator.post_capture else {
            return;
        };
        for (id, v) in &pc.initial {
            self.reported[id.index()] = *v;
        }
        // the coefficients of the map follow the values now in use (allocation-free rebuild
        // into the pre-sized map)
        let (map, z0) = UnknownMap::new(&self.reported, &pc.estimate, self.model.robot.n_bodies());
        let old = std::mem::replace(&mut *self.map, map);
        let p0 = self.model.estimator.p0;
        let n = pc.estimate.len();
        self.rls.reset(&z0[..n], p0);
        if let Some(w) = self.noise.as_deref_mut() {
            // the old unknowns the new phase holds known keep their estimates' covariance
            let mut old_ids = [0usize; SPATIAL_MAX_PARAMS];
            for (j, id) in old.ids[..old.n].iter().enumerate() {
                old_ids[j] = id.index();
            }
            let mut restarted = [usize::MAX; SPATIAL_MAX_PARAMS];
            for (j, (id, _)) in pc.initial.iter().enumerate() {
                restarted[j] = id.index();
            }
            let new = &self.map;
            w.compensation.hold_where(
                &old_ids[..old.n],
                |idx| new.slot(SpatialParamId::from_index(idx)).is_some(),
                &restarted[..pc.initial.len()],
            );
            w.compensation.reset(&z0[..n], p0);
            self.map.theta(&z0, &mut w.theta_prior);
            if let Some(h) = &mut w.held_map {
                **h = old;
            }
        }
    }

    pub fn reported_params(&self) -> &[SpatialParamId] {
        &self.reported_ids
    }
    /// The estimates of [`Self::reported_params`], in that order (reported form).
    pub fn estimates(&self) -> &[f64] {
        &self.estimates
    }
    /// Their 1-sigma uncertainties (0 for a parameter held known in the current phase): with
    /// `[estimator.noise]` from the noise, else the RLS's covariance times its residual
    /// variance per equation.
    pub fn sigmas(&self) -> &[f64] {
        &self.sigmas
    }
    pub fn is_post_capture(&self) -> bool {
        self.post_capture
    }
    /// Pre-capture runs of the gripper bit shorter than `gripper_debounce_samples`: ignored.
    pub fn gripper_glitches(&self) -> u64 {
        self.gripper_glitches
    }
    /// Closed gripper samples in a row so far, before the capture (checkpointed).
    pub fn gripper_run(&self) -> u32 {
        self.gripper_run
    }
    /// The state a checkpoint carries (`super::checkpoint`).
    pub(crate) fn checkpoint_parts(&self) -> SpatialStateRef<'_> {
        let n_values = 10 * self.model.robot.n_bodies();
        SpatialStateRef {
            post_capture: self.post_capture,
            gripper_run: self.gripper_run,
            gripper_glitches: self.gripper_glitches,
            // with `method = "trajectory"` the fit's values (`all_values`)
            reported: self.all_values(),
            rls: self.rls.state(),
            noise: self
                .noise
                .as_deref()
                .map(|w| (&w.theta_prior[..n_values], &w.compensation)),
        }
    }
    /// Puts a saved state in place (validated by the caller against this model, fresh from
    /// [`Self::new`]): the phase's map is rebuilt from the values in use (its coefficients are
    /// the known parameters', which the saved values hold as they were).
    pub(crate) fn restore_state(&mut self, s: &super::checkpoint::SpatialEstimatorState) {
        self.reported[..s.reported.len()].copy_from_slice(&s.reported);
        self.post_capture = s.post_capture;
        self.gripper_run = s.gripper_run;
        self.gripper_glitches = s.gripper_glitches;
        if s.post_capture {
            if let Some(pc) = &self.model.estimator.post_capture {
                let n_bodies = self.model.robot.n_bodies();
                // the pre-capture map (`held_map` keeps its copy from `new`) gives way
                *self.map = UnknownMap::new(&self.reported, &pc.estimate, n_bodies).0;
            }
        }
        self.rls.restore(
            &s.rls_theta,
            &s.rls_u,
            &s.rls_d,
            s.residual_variance,
            s.weight,
        );
        let n = s.rls_theta.len();
        self.rls
            .restore_prior(self.geometry.n_dof(), &[1.0; SPATIAL_MAX_PARAMS][..n]);
        if let Some(w) = self.noise.as_deref_mut() {
            w.theta_prior[..s.theta_prior.len()].copy_from_slice(&s.theta_prior);
            w.compensation.restore(n, &s.noise);
        }
        if let Some(t) = self.trajectory.as_deref_mut() {
            // the fit starts over from the saved estimates (its window is not saved), in the
            // saved phase
            if s.post_capture {
                t.capture(&s.reported);
            } else {
                t.restart_from(&s.reported);
            }
        }
        self.publish();
        self.publish_trajectory();
    }
    /// Unknowns in the current phase.
    pub(crate) fn n_unknown(&self) -> usize {
        self.map.n
    }
    pub fn model(&self) -> &SpatialModelFile {
        &self.model
    }
    /// Every parameter's value in use, reported form, `10 k + offset`.
    pub fn all_values(&self) -> &[f64] {
        let values = match &self.trajectory {
            Some(t) => t.reported(),
            None => &self.reported,
        };
        &values[..10 * self.model.robot.n_bodies()]
    }
    /// With `method = "trajectory"`: the moving-horizon fit.
    pub fn trajectory(&self) -> Option<&SpatialTrajectory> {
        self.trajectory.as_deref()
    }
    /// With `method = "trajectory"`: chi^2 / N of its last pass against `[estimator.noise]`.
    pub fn health(&self) -> Option<f64> {
        self.trajectory.as_ref().and_then(|t| t.health())
    }
}

/// With `[estimator.noise]`: a body whose CoM is estimated before the capture must, after it,
/// have all its CoM and inertia estimated or none of its parameters (the held part of its
/// first moments is then exactly its pre-capture unknowns).
fn check_held_com(
    pre: &UnknownMap,
    post: &UnknownMap,
    robot: &SpatialRobot,
) -> Result<(), SpatialEstimatorError> {
    for k in 0..robot.n_bodies() {
        if !pre.com_free[k] {
            continue;
        }
        let estimated = |p: &SpatialParam| post.slot(SpatialParamId::new(k, *p)).is_some();
        let any = SpatialParam::ALL.iter().any(estimated);
        if any && !post.com_free[k] {
            return Err(SpatialEstimatorError::NoiseHeldCom(
                robot.bodies[k].name.clone(),
            ));
        }
    }
    Ok(())
}
