//! The start search of the trajectory fit (`trajectory`) after a capture: the unknowns the
//! capture restarted (those not carried across it, `bootstrap::Carried`) are scanned one
//! coordinate at a time by the trajectory cost of the window's first samples, and the best
//! point starts the Gauss-Newton fit.
//!
//! Why: the restart values of a captured body may be far off (NOISE.md's heavy capture: arm 4 +
//! debris restarts at 22.45 kg for 3822 kg, 170x), the equation-error start over the first
//! samples cannot determine it (errors-in-variables: the noise of the measured accelerations
//! and rates in its regressor attenuates the mass to ~0 or below), and from there the
//! bootstrap walks in at its trust radius (`MAX_LOG_STEP`, a factor e^0.5 per pass): ~10
//! passes over a growing window, 2-3 s, while the bound is below 1 % at 1.3-1.8 s.
//!
//! Why it is sound: the trajectory cost (the whitened squared residuals of the angles, rates and
//! accelerations against the trajectory simulated from the window's first state, NOISE.md
//! section 3) is the output-error fit's own cost, the negative log-likelihood of the window
//! (ML): its minimum along a coordinate is what the fit would reach along it, without the
//! linearisation that limits a Gauss-Newton step to its trust radius. The scan is 1-D in the
//! chart's coordinates (`parameterisation`: ln m, ln izz about the CoM, a CoM offset in m),
//! the ones in which the data determine the parameter non-linearly over a wide range (a mass
//! 170x off changes the whole trajectory), every point a consistent body; the carried bodies
//! sit at their guide's centre (what the fit before the capture put them at), the other
//! unknowns at the start's values. Coordinate-wise descent (each coordinate in turn, the others
//! at their best so far; [`SCAN_SWEEPS`] sweeps) follows their coupling (arm 4's mass against
//! its izz about the CoM) as far as one sweep does; it can only lower the cost of the start
//! (the start point is one of the grid's points). It only starts the fit: the Gauss-Newton
//! passes move every unknown together from there, and the fit's information is the samples'
//! own (the scan adds none), so the estimates and sigmas are the fit's. (`capture_heavy_noise`,
//! 20 draws: link4.mass from 170x low to -16..+70 % after the scan, -6..+3 % after the first
//! pass; docs/RESULTS.md, "After a capture".)
//!
//! Per coordinate: a grid of factors `e^k`, `k` in [`GRID_LOW`]..=[`GRID_HIGH`] about its
//! start value, then a golden-section search in the bracket one grid step either side of the
//! best grid point, to [`SCAN_TOL`] in the coordinate. Bounded work: the simulations are spread
//! over ticks, at most a given number of simulated samples per tick ([`StartScan::work`]);
//! every buffer is fixed-size, a tick never allocates.

use crate::dynamics::{StateVec, MAX_STATE};
use crate::output_error::OutputModel;
use shared_types::{Sample, MAX_PARAMS};

/// Lowest grid point of a coordinate, in grid steps from its start value (`e^-7` on m or izz).
pub const GRID_LOW: i32 = -7;
/// Highest grid point (`e^7`: a capture may make a body 1000x heavier).
pub const GRID_HIGH: i32 = 7;
/// Grid step in the coordinate (a factor e on m or izz; 1 m on a CoM offset).
pub const GRID_STEP: f64 = 1.0;
/// Width of the golden-section bracket at which a coordinate's search ends (0.1: 10 % on m or
/// izz, inside the Gauss-Newton basin the fit then converges in; 0.02 with two sweeps took
/// 2.5x the simulations, and the first pass came 0.6 s later for no faster convergence).
pub const SCAN_TOL: f64 = 0.1;
/// Sweeps over the scanned coordinates (coordinate-wise descent; one: the scan's length delays
/// the first pass, and the fit moves every unknown together from there).
pub const SCAN_SWEEPS: usize = 1;

const GRID_N: usize = (GRID_HIGH - GRID_LOW + 1) as usize;
/// `(sqrt(5) - 1) / 2`
const GOLDEN: f64 = 0.618_033_988_749_895;

/// The whitened trajectory cost of a window from a start state, sample by sample (resumable):
/// the squared residuals of the angles, rates and accelerations against the trajectory the
/// model simulates at `theta` (plain simulation, no sensitivities).
#[derive(Debug, Clone, Copy)]
pub struct CostRun {
    /// next sample to take
    k: usize,
    /// predicted state at it
    x: StateVec,
    cost: f64,
}

impl CostRun {
    pub fn new(x0: &StateVec) -> CostRun {
        CostRun {
            k: 0,
            x: *x0,
            cost: 0.0,
        }
    }

    /// Takes up to `*budget` samples of `window` (decremented by those taken); the cost when
    /// the window is complete (infinite when the simulation fails or is not finite), or as
    /// soon as it exceeds `limit` (a sum of squares only grows: the whole window's is larger).
    pub fn advance(
        &mut self,
        model: &mut OutputModel,
        window: &[Sample],
        theta: &[f64; MAX_PARAMS],
        limit: f64,
        budget: &mut usize,
    ) -> Option<f64> {
        let (n, nx) = (model.n_dof(), model.nx());
        let noise = *model.noise();
        while self.k < window.len() {
            if *budget == 0 {
                return None;
            }
            *budget -= 1;
            let s = &window[self.k];
            let mut qdd = [0.0; shared_types::MAX_DOF];
            if model
                .accelerations(&self.x, &s.tau, theta, &mut qdd)
                .is_err()
            {
                self.k = window.len();
                return Some(f64::INFINITY);
            }
            for i in 0..nx {
                let (meas, sd) = if i < n {
                    (s.q[i], noise.q)
                } else {
                    (s.dq[i - n], noise.dq)
                };
                self.cost += ((meas - self.x[i]) / sd).powi(2);
            }
            for i in 0..n {
                self.cost += ((s.ddq[i] - qdd[i]) / noise.ddq).powi(2);
            }
            if self.cost > limit {
                self.k = window.len();
                break;
            }
            if self.k + 1 < window.len() {
                let seg = model.force_segment(window, self.k);
                let mut next = [0.0; MAX_STATE];
                if model.step(&self.x, &seg, theta, &mut next, false).is_err() {
                    self.k = window.len();
                    return Some(f64::INFINITY);
                }
                self.x = next;
            }
            self.k += 1;
        }
        Some(if self.cost.is_finite() {
            self.cost
        } else {
            f64::INFINITY
        })
    }
}

/// The grid step of the `i`-th grid evaluation: the start value first (0, then 1..=GRID_HIGH,
/// then GRID_LOW..=-1), so that the others' simulations can stop once above its cost.
fn grid_step(i: usize) -> i32 {
    let i = i as i32;
    if i <= GRID_HIGH {
        i
    } else {
        GRID_LOW + (i - GRID_HIGH - 1)
    }
}

/// The search along one coordinate: the grid, then the golden section.
#[derive(Debug, Clone, Copy)]
enum Search {
    /// the next grid point to evaluate (index into the grid) and the costs so far
    Grid { next: usize, costs: [f64; GRID_N] },
    /// the bracket `[a, b]`, its interior points `x1 < x2` and their costs (None: pending)
    Golden {
        a: f64,
        b: f64,
        x1: f64,
        x2: f64,
        f1: Option<f64>,
        f2: Option<f64>,
    },
}

/// The scan's state across ticks; see the module documentation.
#[derive(Debug, Clone)]
pub struct StartScan {
    /// the chart slots to scan when a start is chosen (the capture's restarted unknowns)
    slots: [usize; MAX_PARAMS],
    n: usize,
    running: bool,
    /// samples of the window the scan fits (its first ones)
    len: usize,
    /// the window's first state (the simulations' start)
    x0: StateVec,
    sweep: usize,
    /// index into `slots` of the coordinate being scanned
    at: usize,
    /// its value at the start of its search
    origin: f64,
    search: Search,
    /// the best point so far (chart coordinates), its parameters and cost
    z: [f64; MAX_PARAMS],
    theta: [f64; MAX_PARAMS],
    best: f64,
    /// the point under evaluation: its coordinate value, parameters and simulation
    value: f64,
    trial: [f64; MAX_PARAMS],
    run: Option<CostRun>,
    /// simulations completed since the last start and their samples (for traces and tests)
    evaluations: usize,
    simulated: usize,
    /// scans begun
    scans: u64,
}

impl Default for StartScan {
    fn default() -> Self {
        Self::new()
    }
}

impl StartScan {
    /// No coordinates to scan.
    pub fn new() -> StartScan {
        StartScan {
            slots: [0; MAX_PARAMS],
            n: 0,
            running: false,
            len: 0,
            x0: [0.0; MAX_STATE],
            sweep: 0,
            at: 0,
            origin: 0.0,
            search: Search::Grid {
                next: 0,
                costs: [f64::INFINITY; GRID_N],
            },
            z: [0.0; MAX_PARAMS],
            theta: [0.0; MAX_PARAMS],
            best: f64::INFINITY,
            value: 0.0,
            trial: [0.0; MAX_PARAMS],
            run: None,
            evaluations: 0,
            simulated: 0,
            scans: 0,
        }
    }

    /// The chart slots to scan at every start from now on (none: no scan).
    pub fn set_slots(&mut self, slots: &[usize]) {
        self.n = slots.len().min(MAX_PARAMS);
        self.slots[..self.n].copy_from_slice(&slots[..self.n]);
        self.running = false;
    }

    /// The chart slots scanned at a start.
    pub fn slots(&self) -> &[usize] {
        &self.slots[..self.n]
    }

    /// A scan is under way ([`StartScan::work`] until it is done).
    pub fn running(&self) -> bool {
        self.running
    }

    /// Abandons a scan under way (a capture or restart).
    pub fn stop(&mut self) {
        self.running = false;
        self.run = None;
    }

    /// Simulations of the last scan so far and their simulated samples.
    pub fn evaluations(&self) -> (usize, usize) {
        (self.evaluations, self.simulated)
    }

    /// Scans begun since `new`.
    pub fn scans(&self) -> u64 {
        self.scans
    }

    /// Starts a scan from `theta` (consistent: it has chart coordinates) over the first `len`
    /// samples of the window from the state `x0`; false (no scan) with no slots to scan or an
    /// inconsistent `theta`.
    pub fn begin(
        &mut self,
        model: &OutputModel,
        theta: &[f64; MAX_PARAMS],
        x0: &StateVec,
        len: usize,
    ) -> bool {
        self.running = false;
        self.run = None;
        self.evaluations = 0;
        self.simulated = 0;
        if self.n == 0 || !model.chart().to_z(theta, &mut self.z) {
            return false;
        }
        self.theta = *theta;
        self.x0 = *x0;
        self.len = len;
        self.best = f64::INFINITY;
        self.sweep = 0;
        self.at = 0;
        self.begin_coordinate();
        self.running = true;
        self.scans += 1;
        true
    }

    /// The best point found (every parameter): the start of the fit once the scan is done.
    pub fn theta(&self) -> &[f64; MAX_PARAMS] {
        &self.theta
    }

    fn begin_coordinate(&mut self) {
        self.origin = self.z[self.slots[self.at]];
        self.search = Search::Grid {
            next: 0,
            costs: [f64::INFINITY; GRID_N],
        };
    }

    /// Up to `budget` simulated samples of the scan; true when it is done (the best point in
    /// [`StartScan::theta`]).
    pub fn work(&mut self, model: &mut OutputModel, window: &[Sample], mut budget: usize) -> bool {
        if !self.running {
            return true;
        }
        let len = self.len.min(window.len());
        while budget > 0 {
            if self.run.is_none() {
                let Some(value) = self.next_point() else {
                    // the coordinate is done: the next, or the next sweep
                    self.at += 1;
                    if self.at == self.n {
                        self.at = 0;
                        self.sweep += 1;
                        if self.sweep == SCAN_SWEEPS {
                            self.running = false;
                            return true;
                        }
                    }
                    self.begin_coordinate();
                    continue;
                };
                if value == self.z[self.slots[self.at]] && self.best.is_finite() {
                    // the current best point: its cost is known
                    self.record(value, self.best);
                    continue;
                }
                self.value = value;
                let mut z = self.z;
                z[self.slots[self.at]] = value;
                self.trial = self.theta;
                model.chart().to_theta(&z, &mut self.trial);
                self.run = Some(CostRun::new(&self.x0));
            }
            let Some(run) = self.run.as_mut() else {
                continue;
            };
            // a grid point's cost matters only below the best (its argmin); a golden-section
            // point's only below the other interior point's (the comparison)
            let limit = match self.search {
                Search::Grid { .. } => self.best,
                Search::Golden { f1, f2, .. } => match (f1, f2) {
                    (Some(c), None) | (None, Some(c)) => c,
                    _ => f64::INFINITY,
                },
            };
            let before = budget;
            let done = run.advance(model, &window[..len], &self.trial, limit, &mut budget);
            self.simulated += before - budget;
            if let Some(cost) = done {
                self.run = None;
                self.evaluations += 1;
                if cost < self.best {
                    self.best = cost;
                    self.z[self.slots[self.at]] = self.value;
                    self.theta = self.trial;
                }
                self.record(self.value, cost);
            }
        }
        false
    }

    /// The next value of the coordinate to evaluate, None when its search is done.
    fn next_point(&mut self) -> Option<f64> {
        match &mut self.search {
            Search::Grid { next, costs } => {
                if *next < GRID_N {
                    return Some(self.origin + grid_step(*next) as f64 * GRID_STEP);
                }
                // the bracket about the best grid point (the first of equal ones; the start
                // value when every simulation failed)
                let mut at = (-GRID_LOW) as usize;
                for (i, &c) in costs.iter().enumerate() {
                    if c < costs[at] {
                        at = i;
                    }
                }
                let centre = self.origin + (GRID_LOW + at as i32) as f64 * GRID_STEP;
                let (a, b) = (centre - GRID_STEP, centre + GRID_STEP);
                let x1 = b - GOLDEN * (b - a);
                self.search = Search::Golden {
                    a,
                    b,
                    x1,
                    x2: a + GOLDEN * (b - a),
                    f1: None,
                    f2: None,
                };
                Some(x1)
            }
            Search::Golden {
                a,
                b,
                x1,
                x2,
                f1,
                f2,
            } => match (*f1, *f2) {
                (None, _) => Some(*x1),
                (Some(_), None) => Some(*x2),
                (Some(c1), Some(c2)) => {
                    if *b - *a < SCAN_TOL {
                        return None;
                    }
                    if c1 < c2 {
                        *b = *x2;
                        *x2 = *x1;
                        *f2 = Some(c1);
                        *x1 = *b - GOLDEN * (*b - *a);
                        *f1 = None;
                        Some(*x1)
                    } else {
                        *a = *x1;
                        *x1 = *x2;
                        *f1 = Some(c2);
                        *x2 = *a + GOLDEN * (*b - *a);
                        *f2 = None;
                        Some(*x2)
                    }
                }
            },
        }
    }

    /// The cost of the point `value` just evaluated, to the search.
    fn record(&mut self, value: f64, cost: f64) {
        match &mut self.search {
            Search::Grid { next, costs } => {
                costs[(grid_step(*next) - GRID_LOW) as usize] = cost;
                *next += 1;
            }
            Search::Golden { x1, f1, f2, .. } => {
                if f1.is_none() && value == *x1 {
                    *f1 = Some(cost);
                } else {
                    *f2 = Some(cost);
                }
            }
        }
    }
}

/// Simulated samples of a plain trajectory (`CostRun`) in the work of one sample of a
/// Gauss-Newton pass (its sensitivity and QR rows): 6.2 on the paper robot after the capture
/// (18 unknowns of the fit: 83 us against 13 us per sample), 4.9 before it (24: 85 / 18 us),
/// measured 2026-12-25 at load 12 (`Pass::take` against `CostRun::advance` on 50 samples of
/// `capture_heavy_noise`); the smaller taken.
pub const SIM_PER_PASS_SAMPLE: usize = 5;

/// Simulated samples of the scan per tick for a model of `n_dof` dofs and `nz` unknowns of a
/// fit: the work of a pass's tick (`trajectory::samples_per_tick` samples of
/// [`SIM_PER_PASS_SAMPLE`] simulated samples each).
pub fn scan_samples_per_tick(n_dof: usize, nz: usize) -> usize {
    crate::trajectory::samples_per_tick(n_dof, nz) * SIM_PER_PASS_SAMPLE
}
