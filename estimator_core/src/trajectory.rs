//! `method = "trajectory"` (INTERFACE.md, Extensions): a moving-horizon output-error estimator
//! (NOISE.md section 3). It fits the measured trajectory of a window of samples, the state at
//! the window's start and the unknown parameters together, by Gauss-Newton (`output_error`),
//! with the information of the samples before the window kept as a square-root arrival cost.
//!
//! - Start: over the first [`MIN_PASS_SAMPLES`] samples the start values (the guesses, or
//!   the current estimates after a restart) compete with the equation-error least-squares
//!   solution of those samples (paper eq. 31, batch): the one whose simulated trajectory fits
//!   the samples better starts the fit (guesses 170x off after a capture are far outside any
//!   Gauss-Newton basin; the equation error has none). An unknown mass or izz the solution
//!   gets non-physical (<= 0: those few noisy samples leave it undetermined) keeps its start
//!   value.
//! - Parameters: the fit moves the unknowns in the coordinates of `parameterisation` (ln m,
//!   ln izz about the CoM, the CoM's offset from the reference point in metres): every iterate
//!   is a physically consistent body (m > 0, izz > 0, `m izz_r - |h|^2 > 0`), by construction,
//!   so the CoM as an unknown needs no projection; with the CoM known, logs of m and izz.
//! - Bootstrap: the window grows from the first samples (a growing-horizon fit from the
//!   guesses, with a trust region) up to [`BOOT_SAMPLES`]; once the fit
//!   matches the noise (health below [`HEALTH_OK`]) over at least [`WINDOW_SAMPLES`] and, with
//!   lambda 1, every unknown is known within [`SLIDE_LOG_SIGMA`], it slides at
//!   [`WINDOW_SAMPLES`] (a match on fewer samples is no convergence: the window still grows and
//!   the health of the longer passes would restart it; the first marginalisation is linearised
//!   near the solution, not at an estimate that merely matches the noise).
//! - Sliding: the samples leaving the window are marginalised into the arrival cost at the
//!   pass's linearisation, carried to the new start state by the sensitivity (a change of
//!   variables: the model has no process noise), kept affine in the barycentric parameters
//!   (re-linearised through the chart at each pass's estimate, `Arrival`), and the whole
//!   arrival cost is forgotten by the model's forgetting factor lambda per sample that leaves
//!   (its square root R scaled by `lambda^(dropped / 2)`, the information weighed as RLS
//!   weighs it, eq. 33): with
//!   `lambda < 1` parameters that change (a fuel burn) are tracked and the weak start prior
//!   fades; `lambda = 1` keeps every sample (parameters constant, the bound's assumption).
//! - Bounded work: a pass takes a budget of samples per tick chosen in `new` from the model's
//!   size ([`SAMPLES_PER_TICK`] up to the paper robot's, fewer for larger models, at least
//!   [`MIN_SAMPLES_PER_TICK`]), fewer (at least [`FLOOR_SAMPLES_PER_TICK`]) when its samples'
//!   RK4 sub-steps spend the tick's budget of sub-steps early; every buffer is sized in `new`;
//!   a tick never allocates.
//! - Sigmas: from the pass's whole information (arrival + window), marginal over the state:
//!   the covariance of the coordinates mapped to theta first-order (`Chart::covariance`),
//!   [`TrajectoryEstimator::covariance`]; `phases` maps it on to mass, CoM and izz about the
//!   CoM as it does RLS's. Reported only from a pass that matches the data (health below
//!   [`HEALTH_OK`]) with a full Gauss-Newton step (not cut by the trust region): the
//!   covariance of an estimate near the maximum-likelihood solution. Otherwise withheld
//!   (infinite, [`TrajectoryEstimator::sigma_known`]): during the bootstrap's walk from guesses
//!   170x off the curvature at the iterate said nothing of its error (`capture_heavy_noise`
//!   1-2.5 s after the capture: ANEES 35 to 5e8; scaled by sqrt(chi^2 / N), the textbook
//!   inflation, still 2e4-5e4 on the debris mass and 1e-3 on the base's izz: the error is the
//!   walk's, not the noise's; docs/RESULTS.md).
//! - Noise: `[estimator.noise]`, each level at least the model's integration error
//!   (`noise_floor`).
//! - Health: chi^2 / N of the pass's whitened residuals against `[estimator.noise]` (1 when the
//!   model matches); above [`HEALTH_BAD`] for two passes after convergence, the fit restarts
//!   from the current estimates with no arrival information.
//! - Divergence: judged before convergence on the SAME samples. Each pass walks its window
//!   from the first sample, so it records its cost after the samples the last pass fitted (no
//!   extra simulation): the cost of the new iterate on the data that gave the step, against
//!   the last pass's cost there at the point the step left. With chi^2 / N above
//!   [`HEALTH_DIVERGED`] (the fit is far from the data: nearly all the cost is model mismatch,
//!   not noise), a step that raised that cost is undone and the trust region quartered (the
//!   linearisation did not hold that far; below [`MIN_TRUST_RADIUS`] the bootstrap restarts),
//!   and a step that left more than [`STALL_RATIO`] of it has stalled: the bootstrap restarts
//!   from the start values on the last samples. Sound because a Gauss-Newton step inside the
//!   basin of the data's solution removes most of a mismatch that large from the samples it
//!   was computed from (a small-residual problem converges fast), so a step that cannot is
//!   outside it; what the new samples add says nothing of the step. The test it replaces
//!   (chi^2 / N above [`HEALTH_DIVERGED`] and above the last pass's, a pass over a window a
//!   sixth longer) restarted fits that were on their way (the new samples fitted worse than
//!   the old, as any not yet converged fit's do), and the first pass after every restart,
//!   compared with the pass before the restart (`trajectory_paper_60s`: 37 restarts in 20
//!   draws; now 20, each at link1.izz 26-130x above or 120-200x below its truth;
//!   docs/RESULTS.md). Undoing the steps that raised the cost over the same samples, with no
//!   stall test, let the runaways from a poor equation-error start through: they walk into a
//!   wrong basin, each step removing 2-5 % of the cost of its samples while chi^2 / N doubles
//!   per pass (12 of 20 draws never converged, 55-4486x the bound at 10 s). A failed
//!   simulation at the iterate also restarts the bootstrap.
//! - Capture: the unknown set switches (restart values and CoM applied by `phases`) and the
//!   fit restarts from the captured sample, its bootstrap guided by what the fit before the
//!   capture knew of the bodies the capture left as they were (`Carried`: the base), until the
//!   first pass that matches the data. Its start: after the equation error (above), the
//!   unknowns the capture restarted (those not carried) are scanned one coordinate at a time
//!   by the trajectory cost of the first samples, the carried bodies at their guide's centre
//!   (`start_scan`: a restarted mass 170x off is found in one scan instead of walked in at the
//!   trust radius over ~10 passes); again at every start of the phase on a fresh window (a
//!   divergence restart).

use crate::bootstrap::{Carried, DivergenceCheck, Verdict};
use crate::dynamics::{DynamicsError, MAX_STATE};
use crate::noise_floor;
use crate::output_error::{measured_state, OutputModel, Pass, NOMINAL_SUBSTEPS};
use crate::parameterisation::SlotMatrix;
use crate::regressor::Regressor;
use crate::sample_window::SampleWindow;
use crate::sqrt_info::{SqrtInfo, MAX_Z};
use crate::start_scan::{scan_samples_per_tick, CostRun, StartScan};
use nalgebra::SMatrix;
use shared_types::{Geometry, NoiseConfig, Sample, MAX_PARAMS};

/// Samples of work per tick (each: the sensitivity step and 3 n QR rows) up to the paper
/// robot's size (7 dof, 10 unknowns); a larger model takes fewer ([`samples_per_tick`]).
pub const SAMPLES_PER_TICK: usize = 6;
/// Fewest samples of work per tick a model's size chooses ([`samples_per_tick`]).
pub const MIN_SAMPLES_PER_TICK: usize = 3;
/// Fewest samples a tick takes when its sub-step budget is spent early (samples of more than
/// [`NOMINAL_SUBSTEPS`] sub-steps): the window's capacity holds a pass's length at this rate.
pub const FLOOR_SAMPLES_PER_TICK: usize = 2;
/// Length of the sliding window once the fit matches the data (3 s at 100 Hz).
pub const WINDOW_SAMPLES: usize = 300;
/// Longest bootstrap window (10 s at 100 Hz); beyond it the window slides even unconverged.
pub const BOOT_SAMPLES: usize = 1000;
/// Fewest samples a pass runs over.
pub const MIN_PASS_SAMPLES: usize = 50;
/// Capacity of the sample window. Sliding unconverged at [`BOOT_SAMPLES`], a pass at `S`
/// samples per tick begins over `L` samples and lets `L / S` arrive before it drops
/// `L - BOOT_SAMPLES`, so `L` settles at `BOOT_SAMPLES / (1 - 1 / S)` (1200 at 6, 1500 at 3) and
/// the window holds up to `L (1 + 1 / S)` (1400, 2000; 3000 at 2) at a pass's end: sized for
/// the fewest a tick takes, [`FLOOR_SAMPLES_PER_TICK`] (every sample of a pass at
/// [`MAX_SUBSTEPS`](crate::output_error::MAX_SUBSTEPS) sub-steps: the worst case; a rate between the floor and `S` ends the pass
/// sooner). (A capacity of `BOOT_SAMPLES + BOOT_SAMPLES / S` overflowed there and restarted an
/// unconverged fit every ~10 s, so its arrival cost never held anything.)
pub const WINDOW_CAPACITY: usize =
    BOOT_SAMPLES + 2 * BOOT_SAMPLES / (FLOOR_SAMPLES_PER_TICK - 1) + 8;

/// The samples of work per tick for a model of `n_dof` dofs and `nz` unknowns of a fit (state
/// and parameters): [`SAMPLES_PER_TICK`] scaled by the paper robot's cost of a sample over the
/// model's, at least [`MIN_SAMPLES_PER_TICK`] (8 links: 3, a tick twice the paper robot's). A
/// sample's cost grows as `n_dof^2 nz`: the tangent's products `[[0, I], [A]] T` (`n x 2n x
/// nz` per stage) and its inverse-dynamics differences (`2 (2n - 2)` evaluations of `O(n)`),
/// 83 % of it on 8 links, where a sample costs 3.9x the paper robot's (`n_dof^2 nz`: 3.3x;
/// BENCHMARKS.md section 5).
pub fn samples_per_tick(n_dof: usize, nz: usize) -> usize {
    // the paper robot: 7 dof, 14 states and 10 unknowns
    const PAPER: usize = 7 * 7 * (14 + 10);
    let cost = (n_dof * n_dof * nz).max(1);
    (SAMPLES_PER_TICK * PAPER / cost).clamp(MIN_SAMPLES_PER_TICK, SAMPLES_PER_TICK)
}
/// Prior 1-sigma of each parameter coordinate at the start (a weak prior: the guesses may be
/// off by 170x; ln m and ln izz: a factor e^10; a CoM offset: 10 m).
pub const PRIOR_LOG_SIGMA: f64 = 10.0;
/// With forgetting (lambda < 1): the 1-sigma of each parameter coordinate of the information
/// floor renewed at each slide, at the pass's estimate, so that a direction no sample informs
/// stays regular while its older information fades (the covariance windup of RLS); 1e3 is 1e4
/// times weaker than the start prior: its pull, on the previous estimate only, is negligible
/// next to any data.
pub const FLOOR_LOG_SIGMA: f64 = 1.0e3;
/// Largest step of a parameter coordinate per Gauss-Newton iteration (the trust region's
/// radius, at most: a factor e^0.5 on m or izz, 0.5 m on a CoM).
pub const MAX_LOG_STEP: f64 = 0.5;
/// Smallest trust radius of the bootstrap: a step undone (its cost over the samples that gave
/// it grew) quarters the radius, a step that lowered it doubles it up to [`MAX_LOG_STEP`];
/// below this (the third undone step running) the bootstrap restarts from the start values.
pub const MIN_TRUST_RADIUS: f64 = MAX_LOG_STEP / 16.0;
/// A bootstrap step that leaves more than this fraction of the cost over the samples it was
/// computed from, with chi^2 / N above [`HEALTH_DIVERGED`], has stalled away from the data
/// (traced on `trajectory_paper_60s`: the 26 such steps at estimates within 4x of the truth
/// left at most 0.82 of it; the runaways from a poor start stall at 0.9-1.0).
pub const STALL_RATIO: f64 = 0.9;
/// chi^2 / N below this: the model matches the data (the fit has converged).
pub const HEALTH_OK: f64 = 2.0;
/// The window starts to slide (its first samples marginalised into the arrival cost) only once
/// every unknown's 1-sigma in its coordinate (ln m, ln izz: relative; a CoM offset: m) is below
/// this, or at [`BOOT_SAMPLES`] (with lambda 1; with forgetting as soon as the fit converges, the
/// arrival cost fading): with lambda 1 the arrival cost keeps its linearisation for good, and one
/// taken at an estimate still 10-25 % off on a weakly determined parameter (link1.izz
/// 2-7 s into `noise_md_10_unknowns`) held that parameter 10-30 of its sigmas off for the rest
/// of the run (RMS 11x the bound at 60 s); within 2 % the linearisation is good.
pub const SLIDE_LOG_SIGMA: f64 = 0.02;
/// chi^2 / N above this after convergence (two passes running): the model stopped matching.
pub const HEALTH_BAD: f64 = 4.0;
/// chi^2 / N above this before convergence: the fit is far from the data, and a step that
/// raised (or hardly lowered) the cost over its own samples is undone (or the bootstrap
/// restarts from the start values: the guesses or the capture's restart values).
pub const HEALTH_DIVERGED: f64 = 1000.0;

/// The square-root arrival cost `||R [(x_s - x_a) / sigma; g(z_theta)] - d||^2`. Before the
/// first slide (the start prior only) `g = z_theta - z_a`, in the chart's coordinates (a prior
/// on ln m, ln izz: guesses 170x off after a capture are half its sigma away; affine in theta,
/// 17 sigmas). Once samples are marginalised, `g = J_a^-1 (theta_u - theta_a)`: affine in the
/// barycentric parameters (the regressor is linear in them, eq. 31), in the units of z at the
/// marginalisation's linearisation `theta_a` (`J_a = dtheta_u / dz` there), and each pass
/// linearises it through the chart at its own estimate. Kept affine in z instead, the
/// information of samples marginalised at an early estimate lies along the chart's directions
/// there (ln m, ln izz scale with the estimate): at the later estimates a direction the data
/// hardly inform (link1's mass against its izz, correlated -0.998) then takes up information
/// of the well-informed one and its sigma is too small (docs/RESULTS.md, issue 10).
#[derive(Debug, Clone)]
struct Arrival {
    info: SqrtInfo,
    /// its linearisation point `z_a` (the state part `x_a / sigma`)
    z: [f64; MAX_Z],
    /// samples are marginalised: the parameter part is affine in theta (`theta_a`, `jinv`)
    in_theta: bool,
    /// every parameter at the marginalisation's linearisation
    theta: [f64; MAX_PARAMS],
    /// `J_a^-1` (slot order, identity beyond `p`)
    jinv: SlotMatrix,
}

/// The moving-horizon estimator; see the module documentation.
#[derive(Debug, Clone)]
pub struct TrajectoryEstimator {
    model: OutputModel,
    /// every parameter: known values and the current estimates
    theta: [f64; MAX_PARAMS],
    window: SampleWindow,
    /// estimate of the state at `window[0]`
    x_start: [f64; MAX_STATE],
    arrival: Arrival,
    pass: Pass,
    active: bool,
    pass_len: usize,
    pass_drop: usize,
    /// the pass's linearisation point
    pass_theta: [f64; MAX_PARAMS],
    pass_x: [f64; MAX_STATE],
    /// the pass's information after its dropped samples, the predicted state and its
    /// sensitivity there
    snapshot: SqrtInfo,
    snap_x: [f64; MAX_STATE],
    snap_s: SMatrix<f64, MAX_STATE, MAX_Z>,
    /// from the last pass's information (`update_covariance`), whether or not reported
    sigmas: [f64; MAX_PARAMS],
    /// the last pass's sigmas are reported ([`TrajectoryEstimator::sigma`]; withheld:
    /// infinite)
    sigma_known: bool,
    /// covariance of the unknowns (theta units, slot order) at the last pass; valid with
    /// finite `sigmas`
    cov: SlotMatrix,
    /// the same in the chart's coordinates (z, slot order)
    cov_z: SlotMatrix,
    /// the pre-capture information on the bodies the capture left as they were
    carried: Carried<MAX_PARAMS>,
    health: Option<f64>,
    converged: bool,
    /// every unknown's coordinate sigma has been below [`SLIDE_LOG_SIGMA`] since the last
    /// start: the window may slide at [`WINDOW_SAMPLES`]
    precise: bool,
    bad_passes: usize,
    /// the trust region and the last pass's step, checked by this pass on the same samples
    divergence: DivergenceCheck<[f64; MAX_PARAMS], [f64; MAX_STATE]>,
    passes: u64,
    restarts: u64,
    dz: [f64; MAX_Z],
    /// the next pass is the first since a start, capture or restart (start values compete)
    fresh: bool,
    /// the start values of the phase (the guesses, or the capture's restart values)
    theta_start: [f64; MAX_PARAMS],
    regressor: Regressor,
    ls: SqrtInfo,
    /// forgetting factor per sample of the arrival cost (`[estimator] forgetting`)
    forgetting: f64,
    /// samples of a pass per tick ([`samples_per_tick`] of the model at `new`)
    samples_per_tick: usize,
    /// the start search of the unknowns a capture restarted (`start_scan`)
    scan: StartScan,
    /// simulated samples of the scan per tick ([`scan_samples_per_tick`] of the model at `new`)
    scan_per_tick: usize,
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrajectoryTick {
    /// a Gauss-Newton pass completed (the estimates moved)
    pub pass_done: bool,
    /// the fit restarted (health, a failed simulation, or a full window)
    pub restarted: bool,
    /// samples of a pass taken and their RK4 sub-steps (the work of the tick's pass; planar
    /// `trajectory` only: the spatial fit has no sub-steps and leaves both 0)
    pub samples: usize,
    pub substeps: usize,
}

impl TrajectoryEstimator {
    /// `theta`: every parameter's starting value (the guesses for the unknowns).
    pub fn new(
        geometry: &Geometry,
        unknown: &[usize],
        noise: &NoiseConfig,
        force_hold_s: Option<f64>,
        theta: &[f64; MAX_PARAMS],
    ) -> TrajectoryEstimator {
        // a channel declared (nearly) exact is weighed at the model's integration error
        let noise = noise_floor::floored(noise);
        let model = OutputModel::new(geometry, unknown, &noise, force_hold_s);
        TrajectoryEstimator {
            theta: *theta,
            window: SampleWindow::with_capacity(WINDOW_CAPACITY),
            x_start: [0.0; MAX_STATE],
            arrival: Arrival {
                info: SqrtInfo::new(model.nz()),
                z: [0.0; MAX_Z],
                in_theta: false,
                theta: *theta,
                jinv: SlotMatrix::identity(),
            },
            pass: Pass::new(),
            active: false,
            pass_len: 0,
            pass_drop: 0,
            pass_theta: *theta,
            pass_x: [0.0; MAX_STATE],
            snapshot: SqrtInfo::new(model.nz()),
            snap_x: [0.0; MAX_STATE],
            snap_s: SMatrix::zeros(),
            sigmas: [f64::INFINITY; MAX_PARAMS],
            sigma_known: false,
            cov: SlotMatrix::zeros(),
            cov_z: SlotMatrix::zeros(),
            carried: Carried::none(),
            health: None,
            converged: false,
            precise: false,
            bad_passes: 0,
            divergence: DivergenceCheck::new(),
            passes: 0,
            restarts: 0,
            dz: [0.0; MAX_Z],
            fresh: true,
            theta_start: *theta,
            regressor: Regressor::new(),
            ls: SqrtInfo::new(0),
            forgetting: 1.0,
            samples_per_tick: samples_per_tick(model.n_dof(), model.nz()),
            scan: StartScan::new(),
            scan_per_tick: scan_samples_per_tick(model.n_dof(), model.nz()),
            model,
        }
    }

    /// The arrival cost forgets by `lambda` per sample leaving the window (the model's
    /// `[estimator] forgetting`, in (0, 1]; 1 = every sample kept).
    pub fn with_forgetting(mut self, lambda: f64) -> TrajectoryEstimator {
        self.forgetting = lambda;
        self
    }

    pub fn forgetting(&self) -> f64 {
        self.forgetting
    }

    /// Samples of a pass per tick, chosen in `new` from the model's size ([`samples_per_tick`]).
    pub fn samples_per_tick(&self) -> usize {
        self.samples_per_tick
    }

    /// Every parameter's value in use (column order).
    pub fn theta(&self) -> &[f64; MAX_PARAMS] {
        &self.theta
    }

    /// 1-sigma of the unknown `j` (in the order of `unknown`), parameter units: infinite while
    /// withheld ([`TrajectoryEstimator::sigma_known`]).
    pub fn sigma(&self, j: usize) -> f64 {
        if self.sigma_known {
            self.sigmas[j]
        } else {
            f64::INFINITY
        }
    }

    /// The last pass's sigmas are reported: it matched the data (health below [`HEALTH_OK`])
    /// and its step was a full Gauss-Newton step (not cut by the trust region), so the
    /// linearisation's covariance is that of an estimate near the maximum-likelihood solution.
    /// Otherwise (before the first such pass, during the bootstrap's walk, at the pass that
    /// drops a capture's guide, after a restart) they are withheld: [`TrajectoryEstimator::sigma`]
    /// is infinite.
    pub fn sigma_known(&self) -> bool {
        self.sigma_known
    }

    /// 1-sigma of the unknown `j` from the last pass's information whether or not reported
    /// (the information the data hold, for the excitation test; infinite before the first pass).
    pub fn information_sigma(&self, j: usize) -> f64 {
        self.sigmas[j]
    }

    /// Covariance of the unknowns `a` and `b` (order of `unknown`), theta units (barycentric:
    /// kg, kg m^2 about the reference point, kg m); infinite variances while the sigmas are
    /// withheld.
    pub fn covariance(&self, a: usize, b: usize) -> f64 {
        if !self.sigma_known {
            return if a == b { f64::INFINITY } else { 0.0 };
        }
        self.information_covariance(a, b)
    }

    /// The same from the last pass's information whether or not reported.
    pub fn information_covariance(&self, a: usize, b: usize) -> f64 {
        if self.sigmas[a].is_finite() && self.sigmas[b].is_finite() {
            self.cov[(a, b)]
        } else if a == b {
            f64::INFINITY
        } else {
            0.0
        }
    }

    /// chi^2 / N of the last pass (None before the first).
    pub fn health(&self) -> Option<f64> {
        self.health
    }

    pub fn converged(&self) -> bool {
        self.converged
    }

    /// Completed passes and restarts so far.
    pub fn passes(&self) -> u64 {
        self.passes
    }

    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Samples stepped and the RK4 sub-steps taken for them so far, by the passes and the
    /// start's simulations (`OutputModel::substep_counts`).
    pub fn substep_counts(&self) -> (u64, u64) {
        self.model.substep_counts()
    }

    pub fn unknown(&self) -> &[usize] {
        self.model.unknown()
    }

    /// The capture: new unknowns, geometry and values; the fit restarts at the next sample.
    pub fn capture(&mut self, geometry: &Geometry, unknown: &[usize], theta: &[f64; MAX_PARAMS]) {
        self.carried = self.carry(geometry, unknown, theta);
        self.model.reconfigure(geometry, unknown);
        // the unknowns the capture restarted (not carried): scanned at the starts of the phase
        let (mut slots, mut n) = ([0; MAX_PARAMS], 0);
        for j in 0..self.model.p() {
            if !self.carried.carries(j) {
                slots[n] = j;
                n += 1;
            }
        }
        self.scan.set_slots(&slots[..n]);
        self.theta = *theta;
        self.theta_start = *theta;
        self.window.clear();
        self.active = false;
        self.fresh = true;
        self.converged = false;
        self.precise = false;
        self.bad_passes = 0;
        self.health = None;
        self.sigmas = [f64::INFINITY; MAX_PARAMS];
        self.sigma_known = false;
    }

    /// The guide to carry across a capture to `unknown` at `theta` ([`Carried`]): the
    /// coordinates of every body whose parameters, CoM and unknowns the capture leaves as they
    /// were, with their joint marginal covariance of the last pass, when that pass matched the
    /// data (health below [`HEALTH_OK`]). A body's coordinates are functions of its own
    /// parameters only (`parameterisation`), so they are the same before and after.
    fn carry(
        &self,
        geometry: &Geometry,
        unknown: &[usize],
        theta: &[f64; MAX_PARAMS],
    ) -> Carried<MAX_PARAMS> {
        let old = self.model.unknown();
        let matched = self.health.is_some_and(|h| h < HEALTH_OK);
        if !matched || self.sigmas[..old.len()].iter().any(|s| !s.is_finite()) {
            return Carried::none();
        }
        let old_geometry = self.model.dynamics.geometry();
        let columns = |unknown: &[usize], body: usize| {
            unknown.iter().fold(0u8, |set, &c| {
                let id = shared_types::ParamId::from_index(c);
                if id.body == body {
                    set | 1 << id.param.offset()
                } else {
                    set
                }
            })
        };
        let unchanged = |body: usize| {
            (0..shared_types::PARAMS_PER_BODY).all(|k| {
                let c = body * shared_types::PARAMS_PER_BODY + k;
                theta[c].to_bits() == self.theta[c].to_bits()
            }) && geometry.com[body] == old_geometry.com[body]
                && columns(unknown, body) == columns(old, body)
        };
        let mut zt = [0.0; MAX_PARAMS];
        if !self.model.chart().to_z(&self.theta, &mut zt) {
            return Carried::none();
        }
        let pairs = unknown
            .iter()
            .enumerate()
            .take(MAX_PARAMS)
            .filter_map(|(j, &c)| {
                let at = old.iter().position(|&o| o == c)?;
                unchanged(shared_types::ParamId::from_index(c).body).then_some((j, at))
            });
        Carried::across(pairs, &zt, &self.cov_z)
    }

    /// Restarts from `theta` (a checkpoint's estimates) with an empty window.
    pub fn restart_from(&mut self, theta: &[f64; MAX_PARAMS]) {
        let (g, unknown) = (*self.model.dynamics.geometry(), self.unknown_copy());
        self.capture(&g, &unknown[..self.model.p()], theta);
        // the estimates of a checkpoint: nothing restarted to scan
        self.scan.set_slots(&[]);
    }

    fn unknown_copy(&self) -> [usize; MAX_PARAMS] {
        let mut u = [0; MAX_PARAMS];
        u[..self.model.p()].copy_from_slice(self.model.unknown());
        u
    }

    /// Weak prior at the current estimates, the state of `window[0]` measured.
    fn reset_arrival(&mut self) {
        let (nx, nz) = (self.model.nx(), self.model.nz());
        // a new start: no step to check
        self.divergence.reset();
        self.arrival.info.reset(nz);
        self.arrival.z = [0.0; MAX_Z];
        self.arrival.in_theta = false;
        for i in 0..nx {
            self.arrival.z[i] = self.x_start[i] / self.model.x_scale(i);
        }
        let mut zt = [0.0; MAX_PARAMS];
        // start values that are not consistent have no coordinates: the pass does not begin
        // until the equation error gives consistent ones (`step`)
        self.model.chart().to_z(&self.theta, &mut zt);
        self.carried.prior(
            &mut self.arrival.info,
            nx,
            self.model.p(),
            PRIOR_LOG_SIGMA,
            &zt,
            &mut self.arrival.z[nx..nz],
        );
    }

    /// Takes one (validated) sample and does at most [`TrajectoryEstimator::samples_per_tick`]
    /// samples of work.
    pub fn step(&mut self, s: &Sample) -> TrajectoryTick {
        let mut tick = TrajectoryTick::default();
        if self.window.len() == self.window.capacity() {
            // passes that complete slide the window long before; kept bounded anyway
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
                self.choose_start();
                self.fresh = false;
                if self.begin_scan() {
                    // the scan's simulations from the next tick on
                    return tick;
                }
            }
            if self.scan.running() {
                let window = &self.window[..];
                if self.scan.work(&mut self.model, window, self.scan_per_tick) {
                    self.theta = *self.scan.theta();
                    self.reset_arrival();
                }
                // the pass begins at the next tick
                return tick;
            }
            if self.start_consistent() {
                self.begin_pass();
            } else {
                // the values in use are not a consistent body: the equation error again on
                // the grown window at the next sample
                self.fresh = true;
            }
        }
        if self.active {
            match self.work(&mut tick) {
                Ok(true) => {
                    tick.pass_done = true;
                    tick.restarted |= self.finish_pass();
                }
                Ok(false) => {}
                Err(_) => {
                    // the simulation failed at the iterate
                    self.restart_recent();
                    tick.restarted = true;
                }
            }
        }
        tick
    }

    /// Starts over on the last [`MIN_PASS_SAMPLES`] samples only (the growing-horizon
    /// bootstrap again, its start values competing with the equation error): after a failed
    /// simulation or a singular pass, whose long window is what went wrong.
    fn restart_recent(&mut self) {
        let keep = self.window.len().min(MIN_PASS_SAMPLES - 1);
        let from = self.window.len() - keep;
        self.window.copy_within(from.., 0);
        self.window.truncate(keep);
        self.active = false;
        self.converged = false;
        self.precise = false;
        self.bad_passes = 0;
        self.fresh = true;
        self.restarts += 1;
        // the last pass's sigmas are not those of the fit that starts over
        self.sigma_known = false;
        self.scan.stop();
        if let Some(first) = self.window.first() {
            self.x_start = measured_state(first);
        }
        self.reset_arrival();
    }

    /// The values in use have coordinates in the chart (a consistent body).
    fn start_consistent(&self) -> bool {
        let mut zt = [0.0; MAX_PARAMS];
        self.model.chart().to_z(&self.theta, &mut zt)
    }

    /// The start values or the equation-error solution of the window, whichever simulated
    /// trajectory fits the window better; the arrival prior is put around it.
    fn choose_start(&mut self) {
        let p = self.model.p();
        let geometry = *self.model.dynamics.geometry();
        self.ls.reset(p);
        let mut row = [0.0; MAX_Z];
        for s in self.window.iter() {
            self.regressor.build(&geometry, s);
            for dof in 0..geometry.n_dof() {
                let mut rhs = s.tau[dof];
                for c in 0..self.regressor.n_params() {
                    if !self.model.unknown().contains(&c) {
                        rhs -= self.regressor.y[(dof, c)] * self.theta[c];
                    }
                }
                for (j, &c) in self.model.unknown().iter().enumerate() {
                    row[j] = self.regressor.y[(dof, c)];
                }
                self.ls.add_row(&row, rhs);
            }
        }
        let mut solution = [0.0; MAX_Z];
        if !self.ls.solve(&mut solution) {
            return;
        }
        // an unknown mass or izz the few samples leave undetermined may come out non-physical
        // (the noise in the regressor): it keeps its start value, the others take the solution
        // (a first moment is signed)
        let mut candidate = self.theta;
        let chart = self.model.chart();
        for (j, &c) in self.model.unknown().iter().enumerate() {
            if solution[j].is_finite() && (solution[j] > 0.0 || chart.is_offset(j)) {
                candidate[c] = solution[j];
            }
        }
        let mut zt = [0.0; MAX_PARAMS];
        if !self.model.chart().to_z(&candidate, &mut zt) {
            // not a consistent body (noise, weak excitation): no start for the fit
            return;
        }
        let current = self.theta;
        if !self.start_consistent()
            || self.trajectory_cost(&candidate) < self.trajectory_cost(&current)
        {
            self.theta = candidate;
            self.reset_arrival();
        }
    }

    /// The start search ([`StartScan`]) from the chosen start, the carried bodies at their
    /// guide's centre, over the window's first [`MIN_PASS_SAMPLES`] samples: at a start on a
    /// fresh window (the capture's, a divergence restart's or a failed simulation's, on the
    /// last samples), not at a restart on the long window (health), whose estimates that window
    /// has fitted. True when the scan began.
    fn begin_scan(&mut self) -> bool {
        if self.scan.slots().is_empty() || self.window.len() != MIN_PASS_SAMPLES {
            return false;
        }
        let chart = self.model.chart();
        let mut zt = [0.0; MAX_PARAMS];
        if !chart.to_z(&self.theta, &mut zt) {
            return false;
        }
        self.carried.center_into(&mut zt);
        let mut theta = self.theta;
        chart.to_theta(&zt, &mut theta);
        self.scan
            .begin(&self.model, &theta, &self.x_start, MIN_PASS_SAMPLES)
    }

    /// Simulations of the last start search and their simulated samples (0: none at the last
    /// start).
    pub fn scan_evaluations(&self) -> (usize, usize) {
        self.scan.evaluations()
    }

    /// A start search is under way (the fit's first pass waits for it).
    pub fn scanning(&self) -> bool {
        self.scan.running()
    }

    /// Start searches begun (`start_scan`).
    pub fn scans(&self) -> u64 {
        self.scan.scans()
    }

    /// Whitened squared residuals of the window's samples against the trajectory simulated
    /// with `theta` from the window's first state (infinite when the simulation fails).
    fn trajectory_cost(&mut self, theta: &[f64; MAX_PARAMS]) -> f64 {
        let (mut run, mut budget) = (CostRun::new(&self.x_start), usize::MAX);
        let window = &self.window[..];
        run.advance(&mut self.model, window, theta, f64::INFINITY, &mut budget)
            .unwrap_or(f64::INFINITY)
    }

    fn begin_pass(&mut self) {
        let len = self.window.len().min(BOOT_SAMPLES);
        let target = if self.converged && self.precise {
            WINDOW_SAMPLES
        } else {
            BOOT_SAMPLES
        };
        self.pass_len = self.window.len();
        self.pass_drop = self.pass_len.saturating_sub(target.min(len));
        self.pass_theta = self.theta;
        self.pass_x = self.x_start;
        let (nx, nz) = (self.model.nx(), self.model.nz());
        self.pass.begin(&self.model, &self.pass_x);
        // the arrival cost's rows, in the pass's deviations: R (z_lin + dz - z_a) - d
        let mut zlin = [0.0; MAX_Z];
        for i in 0..nx {
            zlin[i] = self.pass_x[i] / self.model.x_scale(i);
        }
        // the parameter part g at the pass's estimate and G = dg / dz there
        let p = nz - nx;
        let (mut g, mut big_g) = ([0.0; MAX_PARAMS], SlotMatrix::identity());
        if self.arrival.in_theta {
            let mut jlin = SlotMatrix::zeros();
            self.model.chart().jacobian(&self.pass_theta, &mut jlin);
            big_g = self.arrival.jinv * jlin;
            for (k, gk) in g.iter_mut().enumerate().take(p) {
                *gk = (0..p)
                    .map(|j| {
                        let c = self.model.unknown()[j];
                        self.arrival.jinv[(k, j)] * (self.pass_theta[c] - self.arrival.theta[c])
                    })
                    .sum();
            }
        } else {
            let mut zt = [0.0; MAX_PARAMS];
            self.model.chart().to_z(&self.pass_theta, &mut zt);
            for k in 0..p {
                g[k] = zt[k] - self.arrival.z[nx + k];
            }
        }
        let mut row = [0.0; MAX_Z];
        for i in 0..nz {
            let r = |j: usize| {
                if j >= i {
                    self.arrival.info.r(i, j)
                } else {
                    0.0
                }
            };
            let mut rhs = self.arrival.info.d(i);
            for j in 0..nx {
                row[j] = r(j);
                rhs -= row[j] * (zlin[j] - self.arrival.z[j]);
            }
            for k in 0..p {
                rhs -= r(nx + k) * g[k];
            }
            for c in 0..p {
                row[nx + c] = (0..p).map(|k| r(nx + k) * big_g[(k, c)]).sum();
            }
            self.pass.info.add_row(&row, rhs);
        }
        self.active = true;
    }

    /// Up to [`TrajectoryEstimator::samples_per_tick`] samples of the pass, fewer once their
    /// sub-steps reach the budget `samples_per_tick` x [`NOMINAL_SUBSTEPS`] (a sample's cost is
    /// its count of tangent steps, up to [`crate::output_error::MAX_SUBSTEPS`]), at least [`FLOOR_SAMPLES_PER_TICK`]
    /// (the window's capacity); counted in `tick`. The same arithmetic whatever the split:
    /// only the tick a pass ends in moves. True when the pass is complete.
    fn work(&mut self, tick: &mut TrajectoryTick) -> Result<bool, DynamicsError> {
        let budget = self.samples_per_tick * NOMINAL_SUBSTEPS;
        while tick.samples < self.samples_per_tick
            && (tick.samples < FLOOR_SAMPLES_PER_TICK || tick.substeps < budget)
        {
            let k = self.pass.taken;
            let before = self.model.substep_counts().1;
            let window = &self.window[..self.pass_len];
            self.pass.take(
                &mut self.model,
                &self.pass_theta,
                window,
                k,
                k + 1 < self.pass_len,
            )?;
            tick.samples += 1;
            tick.substeps += (self.model.substep_counts().1 - before) as usize;
            self.divergence.taken(self.pass.taken, self.pass.cost);
            if self.pass_drop > 0 && self.pass.taken == self.pass_drop {
                self.divergence.dropped(self.pass.cost);
                self.snapshot.clone_from(&self.pass.info);
                self.snap_x = self.pass.x;
                for r in 0..self.model.nx() {
                    for c in 0..self.model.nz() {
                        self.snap_s[(r, c)] = self.pass.sens.get(r, c);
                    }
                }
            }
            if self.pass.taken == self.pass_len {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The Gauss-Newton step, the health, the slide; true when the fit restarted.
    fn finish_pass(&mut self) -> bool {
        self.active = false;
        self.passes += 1;
        let (nx, p) = (self.model.nx(), self.model.p());
        let rows = (3 * self.model.n_dof() * self.pass_len) as f64;
        let health = self.pass.cost / rows;
        self.health = Some(health);
        match self.divergence.judge(health, self.converged) {
            Verdict::Diverged => return self.diverged(),
            Verdict::Undo(theta, x) if self.pass_drop == 0 => {
                self.theta = theta;
                self.x_start = x;
                // (no pass's sigma is that of the undone step's start)
                self.sigma_known = false;
                return false;
            }
            _ => {}
        }
        if !self.pass.info.solve(&mut self.dz) {
            self.restart_recent();
            return true;
        }
        let biggest = self.dz[nx..nx + p]
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let radius = self.divergence.radius();
        let shrink = if biggest > radius {
            radius / biggest
        } else {
            1.0
        };
        for v in &mut self.dz[..nx + p] {
            *v *= shrink;
        }
        for i in 0..nx {
            self.x_start[i] = self.pass_x[i] + self.dz[i] * self.model.x_scale(i);
        }
        let mut zt = [0.0; MAX_PARAMS];
        self.model.chart().to_z(&self.pass_theta, &mut zt);
        for j in 0..p {
            zt[j] += self.dz[nx + j];
        }
        self.model.chart().to_theta(&zt, &mut self.theta);
        self.update_covariance();
        // a sigma only from a pass that matches the data with a full Gauss-Newton step: during
        // the bootstrap's walk the linearisation's covariance is the curvature at an iterate far
        // from the data's solution, and says nothing of its error (`sigma_known`)
        self.sigma_known = health < HEALTH_OK && shrink == 1.0;
        if self.carried.any() && health < HEALTH_OK && self.pass_drop == 0 {
            // the fit matches the data: the guide has done its work; from the next pass on the
            // estimates and sigmas are the samples' own (none until then)
            self.carried = Carried::none();
            self.reset_arrival();
            self.sigmas[..p].fill(f64::INFINITY);
            self.sigma_known = false;
        }
        if health < HEALTH_OK && shrink == 1.0 && self.pass_len >= WINDOW_SAMPLES {
            self.converged = true;
            self.bad_passes = 0;
        } else if self.converged && (self.precise || self.pass_drop > 0) && health > HEALTH_BAD {
            // (not while the window still grows towards precision: it has marginalised nothing
            // a restart could discard)
            self.bad_passes += 1;
            if self.bad_passes >= 2 {
                // the model stopped matching the data: start the fit over from the current
                // estimates, the window's information only (not what was carried across a
                // capture: the mismatch may be that body's change)
                self.carried = Carried::none();
                self.converged = false;
                self.precise = false;
                self.bad_passes = 0;
                self.x_start = measured_state(&self.window[0]);
                self.reset_arrival();
                self.fresh = true;
                self.restarts += 1;
                self.sigma_known = false;
                return true;
            }
        }
        self.divergence.remember(
            self.pass_len,
            self.pass_drop,
            self.pass.cost,
            self.pass_theta,
            self.pass_x,
            self.snap_x,
        );
        if self.pass_drop > 0 {
            self.slide();
        }
        false
    }

    /// The bootstrap diverged: it starts over from the start values on the last samples.
    fn diverged(&mut self) -> bool {
        self.theta = self.theta_start;
        self.restart_recent();
        true
    }

    /// The covariance of the unknowns in theta units from the pass's information (marginal over
    /// the start state), mapped first-order through the chart at the new estimates.
    fn update_covariance(&mut self) {
        let (nx, p) = (self.model.nx(), self.model.p());
        let (mut cov_z, mut jacobian) = (SlotMatrix::zeros(), SlotMatrix::zeros());
        if self.pass.info.trailing_covariance(nx, &mut cov_z) {
            let widest = (0..p).fold(0.0f64, |w, j| w.max(cov_z[(j, j)]));
            // with forgetting the arrival cost fades, an early linearisation with it: slide
            // as soon as converged (a fuel burn is tracked by the 3 s window)
            self.precise |= self.forgetting < 1.0 || widest.sqrt() < SLIDE_LOG_SIGMA;
            self.cov_z = cov_z;
            let chart = self.model.chart();
            chart.covariance(&self.theta, &cov_z, &mut jacobian, &mut self.cov);
            for j in 0..p {
                self.sigmas[j] = self.cov[(j, j)].max(0.0).sqrt();
            }
        } else {
            self.sigmas[..p].fill(f64::INFINITY);
        }
    }

    /// Marginalises the dropped samples into the arrival cost at the new window start.
    fn slide(&mut self) {
        let (nx, nz) = (self.model.nx(), self.model.nz());
        // T: dz -> dz' = [S_drop,x dz / sigma; dz_theta]; R' = R_c T^-1
        let mut phi = SMatrix::<f64, MAX_STATE, MAX_STATE>::identity();
        for r in 0..nx {
            for c in 0..nx {
                phi[(r, c)] = self.snap_s[(r, c)] / self.model.x_scale(r);
            }
        }
        let Some(lu) = phi.transpose().lu().try_inverse() else {
            // the sensitivity is singular: keep the window's information only
            self.drop_front();
            self.x_start = measured_state(&self.window[0]);
            self.reset_arrival();
            return;
        };
        // phi^-T; W = R_c,x phi^-1  (rows of R_c times phi^-1)
        let phi_inv = lu.transpose();
        // forgetting: lambda per dropped sample on the information, its root on R and d
        let keep = self.forgetting.powf(0.5 * self.pass_drop as f64);
        let mut fresh = SqrtInfo::new(nz);
        let mut row = [0.0; MAX_Z];
        for i in 0..nz {
            for c in 0..nx {
                row[c] = (0..nx)
                    .map(|k| {
                        let rik = if k >= i { self.snapshot.r(i, k) } else { 0.0 };
                        rik * phi_inv[(k, c)]
                    })
                    .sum();
            }
            for c in nx..nz {
                let ric = if c >= i { self.snapshot.r(i, c) } else { 0.0 };
                // - W Gamma, Gamma = S_drop,theta / sigma
                let wg: f64 = (0..nx)
                    .map(|k| row[k] * self.snap_s[(k, c)] / self.model.x_scale(k))
                    .sum();
                row[c] = ric - wg;
            }
            for v in &mut row[..nz] {
                *v *= keep;
            }
            fresh.add_row(&row, keep * self.snapshot.d(i));
        }
        if keep < 1.0 {
            // the information floor at the pass's estimate (z_a below): zero residual there
            for j in 0..self.model.p() {
                row[..nz].fill(0.0);
                row[nx + j] = 1.0 / FLOOR_LOG_SIGMA;
                fresh.add_row(&row, 0.0);
            }
        }
        self.arrival.info = fresh;
        for i in 0..nx {
            self.arrival.z[i] = self.snap_x[i] / self.model.x_scale(i);
        }
        let mut zt = [0.0; MAX_PARAMS];
        self.model.chart().to_z(&self.pass_theta, &mut zt);
        self.arrival.z[nx..nz].copy_from_slice(&zt[..nz - nx]);
        // from now on affine in theta about the pass's linearisation (`Arrival`)
        let mut jacobian = SlotMatrix::zeros();
        self.model.chart().jacobian(&self.pass_theta, &mut jacobian);
        for j in self.model.p()..MAX_PARAMS {
            jacobian[(j, j)] = 1.0;
        }
        if let Some(jinv) = jacobian.try_inverse() {
            self.arrival.jinv = jinv;
            self.arrival.theta = self.pass_theta;
            self.arrival.in_theta = true;
        } else {
            // (a diffeomorphism: never singular) keep the arrival affine in z
            self.arrival.in_theta = false;
        }
        // the new start state at the updated estimates (linearised)
        for r in 0..nx {
            let dx: f64 = (0..nz).map(|c| self.snap_s[(r, c)] * self.dz[c]).sum();
            self.x_start[r] = self.snap_x[r] + dx;
        }
        self.drop_front();
    }

    fn drop_front(&mut self) {
        let d = self.pass_drop.min(self.window.len());
        self.window.copy_within(d.., 0);
        let len = self.window.len() - d;
        self.window.truncate(len);
    }
}
