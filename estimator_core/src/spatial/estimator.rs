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

use super::identifiability::{null_directions, stacked_regressor};
use super::kinematics::SpatialGeometry;
use super::regressor::SpatialRegressor;
use crate::rls::RlsN;
use nalgebra::SMatrix;
use shared_types::spatial::{
    parallel_axis, SpatialModelFile, SpatialParam, SpatialParamId, SpatialRobot, SpatialSample,
    SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS,
};

/// The RLS of spatial robots: up to 80 unknowns, 13 equations per sample.
pub type SpatialRls = RlsN<SPATIAL_MAX_PARAMS, SPATIAL_MAX_DOF>;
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
    reported_ids: Vec<SpatialParamId>,
    estimates: Vec<f64>,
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
                Some(Box::new(m))
            }
        };
        let reported_ids = e.reported_params();
        let mut est = SpatialEstimator {
            model: model.clone(),
            geometry: SpatialGeometry::new(robot),
            regressor: Box::new(SpatialRegressor::new()),
            rls: Box::new(SpatialRls::new(&z0[..e.estimate.len()], e.p0, e.forgetting)),
            map: Box::new(map),
            y_u: Box::new(UnknownMatrix::zeros()),
            rhs: [0.0; SPATIAL_MAX_DOF],
            reported,
            post_map,
            post_capture: false,
            estimates: vec![0.0; reported_ids.len()],
            reported_ids,
        };
        est.publish();
        Ok(est)
    }

    fn publish(&mut self) {
        self.map.report(self.rls.theta(), &mut self.reported);
        for (i, id) in self.reported_ids.iter().enumerate() {
            self.estimates[i] = self.reported[id.index()];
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
        if s.gripper && !self.post_capture && self.post_map.is_some() {
            self.begin_post_capture();
            captured = true;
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
        let update = self.rls.update(&self.y_u, &self.rhs, rows);
        self.publish();
        Ok(SpatialStepReport {
            innovation_norm: update.innovation_norm,
            captured,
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
        *self.map = map;
        let p0 = self.model.estimator.p0;
        self.rls.reset(&z0[..pc.estimate.len()], p0);
    }

    pub fn reported_params(&self) -> &[SpatialParamId] {
        &self.reported_ids
    }
    /// The estimates of [`Self::reported_params`], in that order (reported form).
    pub fn estimates(&self) -> &[f64] {
        &self.estimates
    }
    pub fn is_post_capture(&self) -> bool {
        self.post_capture
    }
    pub fn model(&self) -> &SpatialModelFile {
        &self.model
    }
    /// Every parameter's value in use, reported form, `10 k + offset`.
    pub fn all_values(&self) -> &[f64] {
        &self.reported[..10 * self.model.robot.n_bodies()]
    }
}
