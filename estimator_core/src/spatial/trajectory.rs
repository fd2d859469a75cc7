//! `method = "trajectory"` on a spatial model (INTERFACE.md, Extensions): the moving-horizon
//! output-error estimator of [`crate::trajectory`] (NOISE.md section 3) on the spatial
//! output-error model ([`super::output_error`]): the state at the window's start (error
//! coordinates, a 3-vector attitude perturbation) and the unknowns fitted together by
//! Gauss-Newton, the samples before the window kept as a square-root arrival cost.
//!
//! The design is the planar one, step for step:
//! - Start: over the first [`MIN_PASS_SAMPLES`] samples the start values compete with the
//!   equation-error solution (paper eq. 31: the spatial RLS of the phase, which
//!   [`super::SpatialEstimator`] runs alongside and hands in every tick); the one whose
//!   simulated trajectory fits the window better starts the fit. A mass or an inertia block the
//!   few samples leave non-physical keeps its start value.
//! - Parameters ([`Chart`]): the unknowns are in reported names (mass, CoM, inertia about the
//!   CoM), moved in coordinates where every iterate is a physical body: `ln m`; the CoM in
//!   metres (any CoM is physical); a body's six inertia entries by the log-Cholesky factor of
//!   its second moment about the CoM, `Sigma = tr(I) / 2 - I = L L'` (`ln L_ii` and the
//!   off-diagonal `L_ij`): `Sigma > 0` is exactly the triangle inequalities of the principal
//!   moments, so every iterate is realisable by a mass distribution. An inertia only partly
//!   unknown (some entries held known) moves in `ln` of its moments and its products as they
//!   are, the Gauss-Newton step halved until `Sigma > 0` holds.
//! - Bootstrap up to [`BOOT_SAMPLES`] with a trust region (at most [`MAX_LOG_STEP`] per
//!   coordinate), then sliding at [`WINDOW_SAMPLES`] once chi^2 / N is below [`HEALTH_OK`].
//! - Sliding: the dropped samples are marginalised into the arrival cost at the pass's
//!   linearisation, carried to the new start state by the sensitivity, and forgotten by the
//!   model's lambda per dropped sample (with an information floor of [`FLOOR_LOG_SIGMA`] per
//!   coordinate when `lambda < 1`).
//! - Health chi^2 / N against `[estimator.noise]`; above [`HEALTH_BAD`] twice after convergence
//!   the fit restarts from the current estimates.
//! - Divergence, judged before convergence on the SAME samples (the planar test, shared:
//!   `crate::bootstrap::DivergenceCheck`): each pass records its cost after the last pass's
//!   samples as it walks them; with chi^2 / N above [`HEALTH_DIVERGED`] a step that raised
//!   that cost is undone and the trust region quartered (below [`MIN_TRUST_RADIUS`] the
//!   bootstrap restarts), one that left more than [`STALL_RATIO`] of it restarts the bootstrap
//!   from the start values; the first pass after a start is not judged. The point an undone
//!   step left competes again with the equation error on the grown window (as at a start: a
//!   50-sample start 10x off on an inertia, its chi^2 / N 10-1000, otherwise walked in over
//!   more than 4 s with the quartered radius; docs/RESULTS.md). The test it replaces
//!   (chi^2 / N above [`HEALTH_DIVERGED`] and above the last pass's, over a longer window)
//!   compared passes over different samples (`tests/spatial_divergence.rs`).
//! - Capture: the post-capture model (built in `new`) takes over, the fit restarts from the
//!   captured sample with the capture's restart values, its bootstrap guided by what the fit
//!   before the capture knew of the bodies the capture left as they were (the planar guide,
//!   shared: `crate::bootstrap::Carried`), until the first pass that matches the data.
//! - Bounded work: [`SAMPLES_PER_TICK`] samples of a pass per tick (each: the one-step and output
//!   Jacobians, `3 n_dof` QR rows); every buffer is sized in `new`; a tick never allocates.
//! - Sigmas: the pass's information (arrival + window) marginal over the start state, the
//!   coordinates' covariance mapped first-order to the reported names (`J C J'`).

use super::dynamics::SpatialStateVec;
use super::kinematics::SpatialGeometry;
use super::output_error::{
    difference, measured_state, retract, SpatialOutputModel, SpatialSqrtInfo, SPATIAL_MAX_ERR,
    SPATIAL_MAX_Z,
};
use crate::bootstrap::{Carried, DivergenceCheck, Verdict};
use crate::dynamics::DynamicsError;
use crate::sample_window::SampleWindowN;
pub use crate::trajectory::{
    TrajectoryTick, FLOOR_LOG_SIGMA, HEALTH_BAD, HEALTH_DIVERGED, HEALTH_OK, MAX_LOG_STEP,
    MIN_PASS_SAMPLES, MIN_TRUST_RADIUS, PRIOR_LOG_SIGMA, STALL_RATIO, WINDOW_SAMPLES,
};
use nalgebra::SMatrix;
use shared_types::spatial::{
    SpatialParam, SpatialParamId, SpatialSample, SPATIAL_MAX_BODIES, SPATIAL_MAX_DOF,
    SPATIAL_MAX_PARAMS,
};
use shared_types::NoiseConfig;

/// Samples of work per tick (each: the tangent RK4 step of `super::output_error`, 4 forward
/// dynamics and `4 (4 n_dof - 12)` inverse dynamics, whose first stage is the output
/// Jacobian, and `3 n_dof` QR rows: 1.2 ms per tick on the 7-joint arm, BENCHMARKS.md). The
/// same for every model size: the accuracy depends on it. As the planar fit's: with 2 per
/// tick a pass over the 3-s window took 1.5 s, the estimates lagged the data and over 10 noise
/// draws of `small` (4 s) their RMS error was 1.6-2.7x the bound (ANEES 13); with 6,
/// 0.88-1.45x (ANEES 1.03, `tests/spatial_trajectory.rs`).
pub const SAMPLES_PER_TICK: usize = 6;
/// Longest bootstrap window (6 s at 100 Hz); beyond it the window slides even unconverged.
pub const BOOT_SAMPLES: usize = 600;
/// Capacity of the sample window: sliding unconverged at [`BOOT_SAMPLES`], a pass over `L`
/// samples lets `L / SAMPLES_PER_TICK` arrive before it drops `L - BOOT_SAMPLES` (the planar
/// bound, `crate::trajectory::WINDOW_CAPACITY`).
pub const WINDOW_CAPACITY: usize = BOOT_SAMPLES + 2 * BOOT_SAMPLES / (SAMPLES_PER_TICK - 1) + 8;
/// Halvings of a step that leaves a partly unknown inertia non-physical before it is dropped.
const MAX_HALVINGS: usize = 30;

/// A matrix over the unknowns (the chart's Jacobian, covariances).
pub type ParamMatrix = SMatrix<f64, SPATIAL_MAX_PARAMS, SPATIAL_MAX_PARAMS>;
type SensMatrix = SMatrix<f64, SPATIAL_MAX_ERR, SPATIAL_MAX_Z>;

/// How one unknown moves (its coordinate in the chart).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Coord {
    /// `ln m`
    LogMass,
    /// a CoM component, metres
    Com,
    /// `ln L_ii` of the log-Cholesky factor of the second moment (ixx, iyy, izz: i = 0, 1, 2)
    LogCholesky(usize),
    /// an off-diagonal `L_ij` (ixy: (1, 0), ixz: (2, 0), iyz: (2, 1))
    Cholesky(usize, usize),
    /// `ln` of a moment of a partly unknown inertia
    LogMoment,
    /// a product of inertia of a partly unknown inertia, as it is
    Product,
}

/// The map between the unknowns' coordinates `c` and their reported values; see the module
/// documentation. Fixed size, no allocation.
#[derive(Debug, Clone)]
pub struct Chart {
    p: usize,
    ids: [SpatialParamId; SPATIAL_MAX_PARAMS],
    coord: [Coord; SPATIAL_MAX_PARAMS],
    /// per body and inertia entry (ixx, iyy, izz, ixy, ixz, iyz): its slot among the unknowns
    inertia_slot: [[Option<usize>; 6]; SPATIAL_MAX_BODIES],
    /// bodies with any unknown (their consistency is checked)
    touched: [bool; SPATIAL_MAX_BODIES],
}

/// The 3 x 3 tensor of `[ixx, iyy, izz, ixy, ixz, iyz]`.
fn tensor(i: &[f64]) -> [[f64; 3]; 3] {
    [[i[0], i[3], i[4]], [i[3], i[1], i[5]], [i[4], i[5], i[2]]]
}

/// `Sigma = tr(I) / 2 - I` (the second moment about the CoM) of an inertia tensor, and back
/// (`I = tr(Sigma) - Sigma`).
fn second_moment(i: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let half = 0.5 * (i[0][0] + i[1][1] + i[2][2]);
    let mut s = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            s[r][c] = if r == c { half } else { 0.0 } - i[r][c];
        }
    }
    s
}

fn inertia_of(s: &[[f64; 3]; 3]) -> [f64; 6] {
    let tr = s[0][0] + s[1][1] + s[2][2];
    [
        tr - s[0][0],
        tr - s[1][1],
        tr - s[2][2],
        -s[0][1],
        -s[0][2],
        -s[1][2],
    ]
}

/// The lower Cholesky factor of a 3 x 3 symmetric matrix; None unless positive definite.
fn cholesky(s: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..=r {
            let mut v = s[r][c];
            for k in 0..c {
                v -= l[r][k] * l[c][k];
            }
            if r == c {
                if !(v > 0.0 && v.is_finite()) {
                    return None;
                }
                l[r][r] = v.sqrt();
            } else {
                l[r][c] = v / l[c][c];
            }
        }
    }
    Some(l)
}

/// `L L'`.
fn outer(l: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut s = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            s[r][c] = (0..3).map(|k| l[r][k] * l[c][k]).sum();
        }
    }
    s
}

/// The six inertia entries of body `k`.
fn body_inertia(reported: &[f64], k: usize) -> [f64; 6] {
    let mut i = [0.0; 6];
    i.copy_from_slice(&reported[10 * k + 4..10 * k + 10]);
    i
}

impl Chart {
    pub fn new(unknown: &[SpatialParamId]) -> Chart {
        let mut chart = Chart {
            p: unknown.len(),
            ids: [SpatialParamId::new(0, SpatialParam::Mass); SPATIAL_MAX_PARAMS],
            coord: [Coord::Com; SPATIAL_MAX_PARAMS],
            inertia_slot: [[None; 6]; SPATIAL_MAX_BODIES],
            touched: [false; SPATIAL_MAX_BODIES],
        };
        for (j, id) in unknown.iter().enumerate() {
            chart.ids[j] = *id;
            chart.touched[id.body] = true;
            if id.param.is_inertia() {
                chart.inertia_slot[id.body][id.param.offset() - 4] = Some(j);
            }
        }
        for (j, id) in unknown.iter().enumerate() {
            let full = chart.inertia_slot[id.body].iter().all(Option::is_some);
            chart.coord[j] = match id.param.offset() {
                0 => Coord::LogMass,
                1..=3 => Coord::Com,
                o @ 4..=6 if full => Coord::LogCholesky(o - 4),
                7 if full => Coord::Cholesky(1, 0),
                8 if full => Coord::Cholesky(2, 0),
                9 if full => Coord::Cholesky(2, 1),
                4..=6 => Coord::LogMoment,
                _ => Coord::Product,
            };
        }
        chart
    }

    pub fn p(&self) -> usize {
        self.p
    }

    pub fn ids(&self) -> &[SpatialParamId] {
        &self.ids[..self.p]
    }

    /// Every body with an unknown has `m > 0` and a positive definite second moment.
    pub fn consistent(&self, reported: &[f64]) -> bool {
        (0..SPATIAL_MAX_BODIES).all(|k| {
            !self.touched[k]
                || (reported[10 * k] > 0.0
                    && cholesky(&second_moment(&tensor(&body_inertia(reported, k)))).is_some())
        })
    }

    /// The coordinates of the unknowns of `reported`; false (c undefined) unless consistent.
    pub fn to_c(&self, reported: &[f64], c: &mut [f64]) -> bool {
        if !self.consistent(reported) {
            return false;
        }
        let mut factor: [Option<[[f64; 3]; 3]>; SPATIAL_MAX_BODIES] = [None; SPATIAL_MAX_BODIES];
        for j in 0..self.p {
            let id = self.ids[j];
            let v = reported[id.index()];
            c[j] = match self.coord[j] {
                Coord::LogMass | Coord::LogMoment => v.ln(),
                Coord::Com | Coord::Product => v,
                Coord::LogCholesky(_) | Coord::Cholesky(..) => {
                    let l = *factor[id.body].get_or_insert_with(|| {
                        let s = second_moment(&tensor(&body_inertia(reported, id.body)));
                        cholesky(&s).unwrap_or([[0.0; 3]; 3])
                    });
                    match self.coord[j] {
                        Coord::LogCholesky(i) => l[i][i].ln(),
                        Coord::Cholesky(r, col) => l[r][col],
                        _ => unreachable!(),
                    }
                }
            };
        }
        c[..self.p].iter().all(|v| v.is_finite())
    }

    /// The lower factor of body `k` from the coordinates.
    fn factor(&self, k: usize, c: &[f64]) -> [[f64; 3]; 3] {
        let mut l = [[0.0; 3]; 3];
        for slot in self.inertia_slot[k].iter().flatten() {
            match self.coord[*slot] {
                Coord::LogCholesky(i) => l[i][i] = c[*slot].exp(),
                Coord::Cholesky(r, col) => l[r][col] = c[*slot],
                _ => {}
            }
        }
        l
    }

    /// Writes the unknowns' reported values from the coordinates (the rest untouched).
    pub fn to_reported(&self, c: &[f64], reported: &mut [f64]) {
        let mut done = [false; SPATIAL_MAX_BODIES];
        for j in 0..self.p {
            let id = self.ids[j];
            match self.coord[j] {
                Coord::LogMass | Coord::LogMoment => reported[id.index()] = c[j].exp(),
                Coord::Com | Coord::Product => reported[id.index()] = c[j],
                Coord::LogCholesky(_) | Coord::Cholesky(..) => {
                    if !done[id.body] {
                        done[id.body] = true;
                        let i = inertia_of(&outer(&self.factor(id.body, c)));
                        reported[10 * id.body + 4..10 * id.body + 10].copy_from_slice(&i);
                    }
                }
            }
        }
    }

    /// `J[(j, i)] = d reported_j / d c_i` at `c` (slots of the unknowns).
    pub fn jacobian(&self, c: &[f64], jac: &mut ParamMatrix) {
        jac.fill(0.0);
        for i in 0..self.p {
            let id = self.ids[i];
            match self.coord[i] {
                Coord::LogMass | Coord::LogMoment => jac[(i, i)] = c[i].exp(),
                Coord::Com | Coord::Product => jac[(i, i)] = 1.0,
                Coord::LogCholesky(_) | Coord::Cholesky(..) => {
                    let l = self.factor(id.body, c);
                    let mut dl = [[0.0; 3]; 3];
                    match self.coord[i] {
                        Coord::LogCholesky(a) => dl[a][a] = l[a][a],
                        Coord::Cholesky(r, col) => dl[r][col] = 1.0,
                        _ => unreachable!(),
                    }
                    // dSigma = dL L' + L dL'
                    let mut ds = [[0.0; 3]; 3];
                    for r in 0..3 {
                        for col in 0..3 {
                            ds[r][col] = (0..3)
                                .map(|k| dl[r][k] * l[col][k] + l[r][k] * dl[col][k])
                                .sum();
                        }
                    }
                    let di = inertia_of(&ds);
                    for (e, slot) in self.inertia_slot[id.body].iter().enumerate() {
                        if let Some(j) = slot {
                            jac[(*j, i)] = di[e];
                        }
                    }
                }
            }
        }
    }
}

/// The model of one phase: the output-error model (its parameter Jacobians in reported units)
/// and the chart of its unknowns.
#[derive(Debug, Clone)]
struct PhaseModel {
    model: SpatialOutputModel,
    chart: Chart,
}

/// The square-root arrival cost `||R (z - z_a) - d||^2`, `z_a` = (`x`, `c`).
#[derive(Debug, Clone)]
struct Arrival {
    info: SpatialSqrtInfo,
    x: SpatialStateVec,
    c: [f64; SPATIAL_MAX_PARAMS],
}

/// The spatial moving-horizon estimator; see the module documentation.
#[derive(Debug, Clone)]
pub struct SpatialTrajectory {
    phase: PhaseModel,
    /// the post-capture phase's model, built in `new` (swapped in at the capture)
    post: Option<PhaseModel>,
    /// every parameter in reported form: known values and the current estimates
    reported: [f64; SPATIAL_MAX_PARAMS],
    window: SampleWindowN<SpatialSample>,
    x_start: SpatialStateVec,
    arrival: Arrival,
    // the pass
    info: SpatialSqrtInfo,
    sens: SensMatrix,
    work: SensMatrix,
    /// `T = d z_model / d c` (the model's parameter units per chart coordinate)
    t: ParamMatrix,
    jac: ParamMatrix,
    pass_x_pred: SpatialStateVec,
    cost: f64,
    taken: usize,
    active: bool,
    pass_len: usize,
    pass_drop: usize,
    pass_reported: [f64; SPATIAL_MAX_PARAMS],
    pass_c: [f64; SPATIAL_MAX_PARAMS],
    pass_x: SpatialStateVec,
    snapshot: SpatialSqrtInfo,
    snap_x: SpatialStateVec,
    snap_s: SensMatrix,
    dz: [f64; SPATIAL_MAX_Z],
    /// covariance of the unknowns in reported units (slot order); valid with `cov_valid`
    cov: ParamMatrix,
    cov_c: ParamMatrix,
    cov_valid: bool,
    /// the pre-capture information on the bodies the capture left as they were
    carried: Carried<SPATIAL_MAX_PARAMS>,
    health: Option<f64>,
    converged: bool,
    bad_passes: usize,
    /// the trust region and the last pass's step, checked by this pass on the same samples
    divergence: DivergenceCheck<[f64; SPATIAL_MAX_PARAMS], SpatialStateVec>,
    passes: u64,
    restarts: u64,
    fresh: bool,
    start: [f64; SPATIAL_MAX_PARAMS],
    forgetting: f64,
}

impl SpatialTrajectory {
    /// `reported`: every parameter's start value (the guesses for the unknowns); `post`: the
    /// post-capture unknowns and the values their units are taken from; `forgetting`: the
    /// model's lambda.
    pub fn new(
        geometry: &SpatialGeometry,
        unknown: &[SpatialParamId],
        reported: &[f64],
        post: Option<(&[SpatialParamId], &[f64])>,
        noise: &NoiseConfig,
        forgetting: f64,
    ) -> SpatialTrajectory {
        let phase = |u: &[SpatialParamId], r: &[f64]| PhaseModel {
            model: SpatialOutputModel::new(geometry, u, r, noise),
            chart: Chart::new(u),
        };
        let mut all = [0.0; SPATIAL_MAX_PARAMS];
        let len = reported.len().min(SPATIAL_MAX_PARAMS);
        all[..len].copy_from_slice(&reported[..len]);
        let nz = 2 * geometry.n_dof() + unknown.len();
        SpatialTrajectory {
            phase: phase(unknown, reported),
            post: post.map(|(u, r)| phase(u, r)),
            reported: all,
            window: SampleWindowN::with_capacity(WINDOW_CAPACITY),
            x_start: [0.0; super::dynamics::SPATIAL_MAX_STATE],
            arrival: Arrival {
                info: SpatialSqrtInfo::new(nz),
                x: [0.0; super::dynamics::SPATIAL_MAX_STATE],
                c: [0.0; SPATIAL_MAX_PARAMS],
            },
            info: SpatialSqrtInfo::new(nz),
            sens: SensMatrix::zeros(),
            work: SensMatrix::zeros(),
            t: ParamMatrix::zeros(),
            jac: ParamMatrix::zeros(),
            pass_x_pred: [0.0; super::dynamics::SPATIAL_MAX_STATE],
            cost: 0.0,
            taken: 0,
            active: false,
            pass_len: 0,
            pass_drop: 0,
            pass_reported: all,
            pass_c: [0.0; SPATIAL_MAX_PARAMS],
            pass_x: [0.0; super::dynamics::SPATIAL_MAX_STATE],
            snapshot: SpatialSqrtInfo::new(nz),
            snap_x: [0.0; super::dynamics::SPATIAL_MAX_STATE],
            snap_s: SensMatrix::zeros(),
            dz: [0.0; SPATIAL_MAX_Z],
            cov: ParamMatrix::zeros(),
            cov_c: ParamMatrix::zeros(),
            cov_valid: false,
            carried: Carried::none(),
            health: None,
            converged: false,
            bad_passes: 0,
            divergence: DivergenceCheck::new(),
            passes: 0,
            restarts: 0,
            fresh: true,
            start: all,
            forgetting,
        }
    }

    /// Every parameter's value in use, reported form (`10 k + offset`).
    pub fn reported(&self) -> &[f64; SPATIAL_MAX_PARAMS] {
        &self.reported
    }

    /// The unknowns of the phase in force.
    pub fn unknown(&self) -> &[SpatialParamId] {
        self.phase.chart.ids()
    }

    /// Covariance of the unknowns `a`, `b` (slots of [`Self::unknown`]), reported units;
    /// infinite variances before the first pass.
    pub fn covariance(&self, a: usize, b: usize) -> f64 {
        if self.cov_valid {
            self.cov[(a, b)]
        } else if a == b {
            f64::INFINITY
        } else {
            0.0
        }
    }

    /// 1-sigma of `id` (0 if it is not estimated in the phase in force).
    pub fn sigma(&self, id: SpatialParamId) -> f64 {
        match self.unknown().iter().position(|u| *u == id) {
            None => 0.0,
            Some(j) => self.covariance(j, j).max(0.0).sqrt(),
        }
    }

    /// chi^2 / N of the last pass (None before the first).
    pub fn health(&self) -> Option<f64> {
        self.health
    }

    pub fn converged(&self) -> bool {
        self.converged
    }

    pub fn passes(&self) -> u64 {
        self.passes
    }

    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    pub fn forgetting(&self) -> f64 {
        self.forgetting
    }

    /// The capture: the post-capture model takes over with `reported` (every parameter: the
    /// held estimates and the restart values); the fit restarts at the next sample.
    pub fn capture(&mut self, reported: &[f64]) {
        if let Some(post) = &mut self.post {
            self.carried = carry(
                &self.phase.chart,
                &post.chart,
                self.phase.model.n_links(),
                &self.reported,
                reported,
                self.health.is_some_and(|h| h < HEALTH_OK) && self.cov_valid,
                &self.cov_c,
            );
            std::mem::swap(&mut self.phase, post);
            self.post = None;
        }
        self.restart_from(reported);
    }

    /// The fit starts over from `reported` (every parameter) at the next sample, in the phase
    /// it is in (a restored checkpoint: the window is not saved).
    pub fn restart_from(&mut self, reported: &[f64]) {
        let len = reported.len().min(SPATIAL_MAX_PARAMS);
        self.reported[..len].copy_from_slice(&reported[..len]);
        self.start = self.reported;
        self.window.clear();
        self.active = false;
        self.fresh = true;
        self.converged = false;
        self.bad_passes = 0;
        self.health = None;
        self.cov_valid = false;
    }

    fn nx(&self) -> usize {
        self.phase.model.nx()
    }

    fn nz(&self) -> usize {
        self.phase.model.nz()
    }

    fn p(&self) -> usize {
        self.phase.model.p()
    }

    /// Weak prior at the current estimates, the state of `window[0]` as measured.
    fn reset_arrival(&mut self) {
        let (nx, nz, p) = (self.nx(), self.nz(), self.p());
        // a new start: no step to check
        self.divergence.reset();
        self.arrival.info.reset(nz);
        self.arrival.x = self.x_start;
        // a start that is not consistent has no coordinates: the pass does not begin until
        // the equation error gives consistent ones (`step`)
        let mut c = [0.0; SPATIAL_MAX_PARAMS];
        self.phase.chart.to_c(&self.reported, &mut c);
        self.carried.prior(
            &mut self.arrival.info,
            nx,
            p,
            PRIOR_LOG_SIGMA,
            &c,
            &mut self.arrival.c[..p],
        );
    }

    /// Takes one (validated) sample and does at most [`SAMPLES_PER_TICK`] samples of work.
    /// `equation_error`: every parameter's value by the equation-error estimator of the phase
    /// (the RLS of eq. 31), the competitor of the start values.
    pub fn step(&mut self, s: &SpatialSample, equation_error: &[f64]) -> TrajectoryTick {
        let mut tick = TrajectoryTick::default();
        if self.window.len() == self.window.capacity() {
            self.restart_recent();
            tick.restarted = true;
        }
        self.window.push(*s);
        if self.window.len() == 1 {
            self.x_start = measured_state(s);
            self.reset_arrival();
        }
        if !self.active && self.window.len() >= MIN_PASS_SAMPLES {
            if self.fresh {
                self.choose_start(equation_error);
                self.fresh = false;
            }
            if self.phase.chart.consistent(&self.reported) {
                self.begin_pass();
            } else {
                self.fresh = true;
            }
        }
        if self.active {
            match self.work() {
                Ok(true) => {
                    tick.pass_done = true;
                    tick.restarted |= self.finish_pass();
                }
                Ok(false) => {}
                Err(_) => {
                    self.restart_recent();
                    tick.restarted = true;
                }
            }
        }
        tick
    }

    /// Starts over on the last [`MIN_PASS_SAMPLES`] samples (the bootstrap again).
    fn restart_recent(&mut self) {
        let keep = self.window.len().min(MIN_PASS_SAMPLES - 1);
        let from = self.window.len() - keep;
        self.window.copy_within(from.., 0);
        self.window.truncate(keep);
        self.active = false;
        self.converged = false;
        self.bad_passes = 0;
        self.fresh = true;
        self.restarts += 1;
        if let Some(first) = self.window.first() {
            self.x_start = measured_state(first);
        }
        self.reset_arrival();
    }

    /// The start values or the equation-error values, whichever simulated trajectory fits the
    /// window better.
    fn choose_start(&mut self, equation_error: &[f64]) {
        let mut candidate = self.reported;
        let chart = &self.phase.chart;
        for id in chart.ids() {
            let v = equation_error[id.index()];
            if v.is_finite() {
                candidate[id.index()] = v;
            }
        }
        // a mass or an inertia block the few samples leave non-physical keeps its value
        for id in chart.ids() {
            let k = id.body;
            if candidate[10 * k] <= 0.0 {
                candidate[10 * k] = self.reported[10 * k];
            }
            if cholesky(&second_moment(&tensor(&body_inertia(&candidate, k)))).is_none() {
                candidate[10 * k + 4..10 * k + 10]
                    .copy_from_slice(&self.reported[10 * k + 4..10 * k + 10]);
            }
        }
        let (start_ok, current_ok) = (
            chart.consistent(&candidate),
            chart.consistent(&self.reported),
        );
        if !start_ok {
            return;
        }
        let current = self.reported;
        if !current_ok || self.trajectory_cost(&candidate) < self.trajectory_cost(&current) {
            self.reported = candidate;
            self.reset_arrival();
        }
    }

    /// Whitened squared residuals of the window against the trajectory simulated with
    /// `reported` from the window's first state (infinite when the simulation fails).
    fn trajectory_cost(&mut self, reported: &[f64]) -> f64 {
        let m = &mut self.phase.model;
        let (n, nd, nx) = (m.n_links(), m.n_dof(), m.nx());
        let sd_ddq = m.noise().ddq;
        let mut x = self.x_start;
        let mut cost = 0.0;
        let mut res = [0.0; SPATIAL_MAX_ERR];
        for k in 0..self.window.len() {
            let s = &self.window[k];
            let mut udot = [0.0; SPATIAL_MAX_DOF];
            if m.accelerations(&x, &s.tau, reported, &mut udot).is_err() {
                return f64::INFINITY;
            }
            difference(&measured_state(s), &x, n, &mut res);
            for (i, r) in res.iter().enumerate().take(nx) {
                cost += (r / m.x_scale(i)).powi(2);
            }
            for i in 0..nd {
                cost += ((s.ddq[i] - udot[i]) / sd_ddq).powi(2);
            }
            if k + 1 < self.window.len() {
                match m.step(&x, &self.window, k, reported, false) {
                    Ok(next) => x = next,
                    Err(_) => return f64::INFINITY,
                }
            }
        }
        if cost.is_finite() {
            cost
        } else {
            f64::INFINITY
        }
    }

    fn begin_pass(&mut self) {
        let len = self.window.len().min(BOOT_SAMPLES);
        let target = if self.converged {
            WINDOW_SAMPLES
        } else {
            BOOT_SAMPLES
        };
        self.pass_len = self.window.len();
        self.pass_drop = self.pass_len.saturating_sub(target.min(len));
        self.pass_reported = self.reported;
        self.pass_x = self.x_start;
        let (nx, nz, p) = (self.nx(), self.nz(), self.p());
        let chart = &self.phase.chart;
        chart.to_c(&self.pass_reported, &mut self.pass_c);
        // T = diag(1 / unit) J: the model's parameter columns per chart coordinate
        chart.jacobian(&self.pass_c, &mut self.jac);
        for r in 0..p {
            let unit = self.phase.model.p_scale(r);
            for c in 0..p {
                self.t[(r, c)] = self.jac[(r, c)] / unit;
            }
        }
        self.info.reset(nz);
        self.sens.fill(0.0);
        for i in 0..nx {
            self.sens[(i, i)] = self.phase.model.x_scale(i);
        }
        self.pass_x_pred = self.pass_x;
        self.cost = 0.0;
        self.taken = 0;
        // the arrival cost's rows in the pass's deviations: R (z_lin + dz - z_a) - d
        let mut offset = [0.0; SPATIAL_MAX_Z];
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        difference(
            &self.pass_x,
            &self.arrival.x,
            self.phase.model.n_links(),
            &mut dx,
        );
        for i in 0..nx {
            offset[i] = dx[i] / self.phase.model.x_scale(i);
        }
        for j in 0..p {
            offset[nx + j] = self.pass_c[j] - self.arrival.c[j];
        }
        let mut row = [0.0; SPATIAL_MAX_Z];
        for i in 0..nz {
            let mut rhs = self.arrival.info.d(i);
            for j in 0..nz {
                row[j] = if j >= i {
                    self.arrival.info.r(i, j)
                } else {
                    0.0
                };
                rhs -= row[j] * offset[j];
            }
            self.info.add_row(&row, rhs);
        }
        self.active = true;
    }

    /// Takes `window[k]` into the pass: its `3 n_dof` whitened rows (columns in z: the start
    /// state in units of its noise, the chart coordinates), then the prediction and its
    /// sensitivity `S <- Phi S + [0 | Gamma T]` to the next sample.
    fn take(&mut self, k: usize) -> Result<(), DynamicsError> {
        let m = &mut self.phase.model;
        let (n, nd, nx, p) = (m.n_links(), m.n_dof(), m.nx(), m.p());
        let nz = nx + p;
        let window = &self.window[..self.pass_len];
        let s = &window[k];
        let mut udot = [0.0; SPATIAL_MAX_DOF];
        let stepping = k + 1 < window.len();
        let next = if stepping {
            m.step_with_output(&self.pass_x_pred, window, k, &self.pass_reported, &mut udot)?
        } else {
            m.output_jacobian(&self.pass_x_pred, &s.tau, &self.pass_reported, &mut udot)?;
            self.pass_x_pred
        };
        let mut res = [0.0; SPATIAL_MAX_ERR];
        difference(&measured_state(s), &self.pass_x_pred, n, &mut res);
        let mut row = [0.0; SPATIAL_MAX_Z];
        for i in 0..nx {
            let sd = m.x_scale(i);
            for (c, v) in row.iter_mut().enumerate().take(nz) {
                *v = self.sens[(i, c)] / sd;
            }
            let r = res[i] / sd;
            self.cost += r * r;
            self.info.add_row(&row, r);
        }
        // the accelerations' rows A S + [0 | B T] and the next S = Phi S + [0 | Gamma T], column
        // by column (axpys on the Jacobians' columns; no allocation)
        let sd = m.noise().ddq;
        let mut acc = [0.0; SPATIAL_MAX_DOF * SPATIAL_MAX_Z];
        let (a, b) = (m.a.as_slice(), m.b.as_slice());
        product(&mut acc, nd, a, b, &self.sens, &self.t, nd, nx, p);
        for i in 0..nd {
            for c in 0..nz {
                row[c] = acc[c * nd + i] / sd;
            }
            let r = (s.ddq[i] - udot[i]) / sd;
            self.cost += r * r;
            self.info.add_row(&row, r);
        }
        if stepping {
            self.pass_x_pred = next;
            let (phi, gamma) = (m.phi.as_slice(), m.gamma.as_slice());
            let work = self.work.as_mut_slice();
            product(
                work,
                SPATIAL_MAX_ERR,
                phi,
                gamma,
                &self.sens,
                &self.t,
                nx,
                nx,
                p,
            );
            std::mem::swap(&mut self.sens, &mut self.work);
        }
        self.taken = k + 1;
        Ok(())
    }

    /// Up to [`SAMPLES_PER_TICK`] samples of the pass; true when it is complete.
    fn work(&mut self) -> Result<bool, DynamicsError> {
        for _ in 0..SAMPLES_PER_TICK {
            self.take(self.taken)?;
            self.divergence.taken(self.taken, self.cost);
            if self.pass_drop > 0 && self.taken == self.pass_drop {
                self.divergence.dropped(self.cost);
                self.snapshot.clone_from(&self.info);
                self.snap_x = self.pass_x_pred;
                self.snap_s.copy_from(&self.sens);
            }
            if self.taken == self.pass_len {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The Gauss-Newton step, the health, the slide; true when the fit restarted.
    fn finish_pass(&mut self) -> bool {
        self.active = false;
        self.passes += 1;
        let (n, nx, p) = (self.phase.model.n_links(), self.nx(), self.p());
        let rows = (3 * self.phase.model.n_dof() * self.pass_len) as f64;
        let health = self.cost / rows;
        self.health = Some(health);
        match self.divergence.judge(health, self.converged) {
            Verdict::Diverged => {
                self.reported = self.start;
                self.restart_recent();
                return true;
            }
            Verdict::Undo(reported, x) if self.pass_drop == 0 => {
                // back to the point the step left, which competes again with the equation
                // error on the grown window before the next pass
                self.reported = reported;
                self.x_start = x;
                self.fresh = true;
                return false;
            }
            _ => {}
        }
        if !self.info.solve(&mut self.dz) {
            self.restart_recent();
            return true;
        }
        let biggest = self.dz[nx..nx + p]
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let radius = self.divergence.radius();
        let mut shrink = if biggest > radius {
            radius / biggest
        } else {
            1.0
        };
        // a partly unknown inertia may leave the physical set: halve the step until it is in
        let mut candidate = self.pass_reported;
        let mut c = [0.0; SPATIAL_MAX_PARAMS];
        for halving in 0..=MAX_HALVINGS {
            for j in 0..p {
                c[j] = self.pass_c[j] + shrink * self.dz[nx + j];
            }
            self.phase.chart.to_reported(&c, &mut candidate);
            if self.phase.chart.consistent(&candidate) {
                break;
            }
            if halving == MAX_HALVINGS {
                shrink = 0.0;
                candidate = self.pass_reported;
            } else {
                shrink *= 0.5;
            }
        }
        for v in &mut self.dz[..nx + p] {
            *v *= shrink;
        }
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for i in 0..nx {
            dx[i] = self.dz[i] * self.phase.model.x_scale(i);
        }
        self.x_start = retract(&self.pass_x, &dx, n);
        self.reported = candidate;
        self.update_covariance();
        if self.carried.any() && health < HEALTH_OK && self.pass_drop == 0 {
            // the fit matches the data: the guide has done its work; from the next pass on the
            // estimates and sigmas are the samples' own (none until then)
            self.carried = Carried::none();
            self.reset_arrival();
            self.cov_valid = false;
        }
        if health < HEALTH_OK && shrink == 1.0 {
            self.converged = true;
            self.bad_passes = 0;
        } else if self.converged && health > HEALTH_BAD {
            self.bad_passes += 1;
            if self.bad_passes >= 2 {
                // not what was carried across a capture: the mismatch may be that body's change
                self.carried = Carried::none();
                self.converged = false;
                self.bad_passes = 0;
                self.x_start = measured_state(&self.window[0]);
                self.reset_arrival();
                self.fresh = true;
                self.restarts += 1;
                return true;
            }
        }
        self.divergence.remember(
            self.pass_len,
            self.pass_drop,
            self.cost,
            self.pass_reported,
            self.pass_x,
            self.snap_x,
        );
        if self.pass_drop > 0 {
            self.slide();
        }
        false
    }

    /// The covariance of the unknowns in reported units: the chart coordinates' (the pass's
    /// information marginal over the start state) mapped by the chart's Jacobian at the new
    /// estimates.
    fn update_covariance(&mut self) {
        let (nx, p) = (self.nx(), self.p());
        // C = T^-1 T^-T of the trailing triangle T of R (the marginal over the state)
        self.cov_valid = false;
        let x = &mut self.cov;
        x.fill(0.0);
        for c in 0..p {
            for i in (0..=c).rev() {
                let rii = self.info.r(nx + i, nx + i);
                if rii == 0.0 || !rii.is_finite() {
                    return;
                }
                let mut s = if i == c { 1.0 } else { 0.0 };
                for j in i + 1..=c {
                    s -= self.info.r(nx + i, nx + j) * x[(j, c)];
                }
                x[(i, c)] = s / rii;
            }
        }
        for i in 0..p {
            for j in 0..=i {
                let v: f64 = (i..p).map(|c| x[(i, c)] * x[(j, c)]).sum();
                self.cov_c[(i, j)] = v;
                self.cov_c[(j, i)] = v;
            }
        }
        let mut c = [0.0; SPATIAL_MAX_PARAMS];
        if !self.phase.chart.to_c(&self.reported, &mut c) {
            return;
        }
        self.phase.chart.jacobian(&c, &mut self.jac);
        // cov = J C J' (the chart's Jacobian has at most six entries per row)
        for a in 0..p {
            for b in 0..p {
                let mut v = 0.0;
                for i in 0..p {
                    if self.jac[(a, i)] == 0.0 {
                        continue;
                    }
                    for j in 0..p {
                        v += self.jac[(a, i)] * self.cov_c[(i, j)] * self.jac[(b, j)];
                    }
                }
                self.cov[(a, b)] = v;
            }
        }
        self.cov_valid = (0..p).all(|j| self.cov[(j, j)].is_finite());
    }

    /// Marginalises the dropped samples into the arrival cost at the new window start.
    fn slide(&mut self) {
        let (n, nx, nz, p) = (self.phase.model.n_links(), self.nx(), self.nz(), self.p());
        type StateMatrix = SMatrix<f64, SPATIAL_MAX_ERR, SPATIAL_MAX_ERR>;
        // T: dz -> dz' = [S_drop,x dz / sigma; dz_c]; R' = R_c T^-1
        let mut phi = StateMatrix::identity();
        for r in 0..nx {
            for c in 0..nx {
                phi[(r, c)] = self.snap_s[(r, c)] / self.phase.model.x_scale(r);
            }
        }
        let Some(phi_inv) = phi.try_inverse() else {
            self.drop_front();
            self.x_start = measured_state(&self.window[0]);
            self.reset_arrival();
            return;
        };
        let keep = self.forgetting.powf(0.5 * self.pass_drop as f64);
        self.arrival.info.reset(nz);
        let mut row = [0.0; SPATIAL_MAX_Z];
        for i in 0..nz {
            for c in 0..nx {
                row[c] = (i.min(nx)..nx)
                    .map(|k| self.snapshot.r(i, k) * phi_inv[(k, c)])
                    .sum();
            }
            for c in nx..nz {
                let ric = if c >= i { self.snapshot.r(i, c) } else { 0.0 };
                let wg: f64 = (0..nx)
                    .map(|k| row[k] * self.snap_s[(k, c)] / self.phase.model.x_scale(k))
                    .sum();
                row[c] = ric - wg;
            }
            for v in &mut row[..nz] {
                *v *= keep;
            }
            self.arrival.info.add_row(&row, keep * self.snapshot.d(i));
        }
        if keep < 1.0 {
            for j in 0..p {
                row[..nz].fill(0.0);
                row[nx + j] = 1.0 / FLOOR_LOG_SIGMA;
                self.arrival.info.add_row(&row, 0.0);
            }
        }
        self.arrival.x = self.snap_x;
        self.arrival.c = self.pass_c;
        // the new start state at the updated estimates (linearised)
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for (r, v) in dx.iter_mut().enumerate().take(nx) {
            *v = (0..nz).map(|c| self.snap_s[(r, c)] * self.dz[c]).sum();
        }
        self.x_start = retract(&self.snap_x, &dx, n);
        self.drop_front();
    }

    fn drop_front(&mut self) {
        let d = self.pass_drop.min(self.window.len());
        self.window.copy_within(d.., 0);
        let len = self.window.len() - d;
        self.window.truncate(len);
    }
}

/// The guide to carry across a capture from the unknowns of `old` at `before` to those of
/// `new` at `after` (every parameter, reported form; [`Carried`]): the coordinates of every
/// body whose ten parameters and unknowns the capture leaves as they were, but the end body
/// `end` (the payload lumps into it, whatever values it restarts from), with their joint
/// marginal covariance `cov` of the last pass, when that pass matched the data (`matched`:
/// health below [`HEALTH_OK`], a valid covariance). A body's coordinates are functions of its
/// own parameters and of which of them are unknown only ([`Chart`]), so they are the same
/// before and after.
fn carry(
    old: &Chart,
    new: &Chart,
    end: usize,
    before: &[f64],
    after: &[f64],
    matched: bool,
    cov: &ParamMatrix,
) -> Carried<SPATIAL_MAX_PARAMS> {
    let mut c = [0.0; SPATIAL_MAX_PARAMS];
    if !matched || !old.to_c(before, &mut c) {
        return Carried::none();
    }
    let unknowns = |chart: &Chart, body: usize| {
        chart.ids().iter().fold(0u16, |set, id| {
            if id.body == body {
                set | 1 << id.param.offset()
            } else {
                set
            }
        })
    };
    let unchanged = |body: usize| {
        body != end
            && (10 * body..10 * body + 10).all(|i| before[i].to_bits() == after[i].to_bits())
            && unknowns(old, body) == unknowns(new, body)
    };
    let pairs = new.ids().iter().enumerate().filter_map(|(j, id)| {
        let at = old.ids().iter().position(|o| o == id)?;
        unchanged(id.body).then_some((j, at))
    });
    Carried::across(pairs, &c, cov)
}

/// Column `c` of `J S + [0 | G T]` into `out[c * stride..]` for the `nx + p` columns of `S`:
/// `J` (`rows x nx`) and `G` (`rows x p`) column-major slices, `T` the chart's `p x p`.
#[allow(clippy::too_many_arguments)]
fn product(
    out: &mut [f64],
    stride: usize,
    j: &[f64],
    g: &[f64],
    sens: &SensMatrix,
    t: &ParamMatrix,
    rows: usize,
    nx: usize,
    p: usize,
) {
    for c in 0..nx + p {
        let o = &mut out[c * stride..c * stride + rows];
        o.fill(0.0);
        let sc = &sens.as_slice()[c * SPATIAL_MAX_ERR..c * SPATIAL_MAX_ERR + nx];
        for (i, &sv) in sc.iter().enumerate() {
            if sv != 0.0 {
                for (v, &jv) in o.iter_mut().zip(&j[i * rows..i * rows + rows]) {
                    *v += jv * sv;
                }
            }
        }
        if c >= nx {
            for q in 0..p {
                let tq = t[(q, c - nx)];
                if tq != 0.0 {
                    for (v, &gv) in o.iter_mut().zip(&g[q * rows..q * rows + rows]) {
                        *v += gv * tq;
                    }
                }
            }
        }
    }
}
