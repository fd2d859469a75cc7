//! What the planar ([`crate::trajectory`]) and spatial ([`crate::spatial::trajectory`])
//! moving-horizon fits share in their bootstrap, over either chart: the divergence test on the
//! same samples with its trust region ([`DivergenceCheck`]; `crate::trajectory`'s module
//! documentation, "Divergence") and the guide carried across a capture ([`Carried`]).

use crate::sqrt_info::SqrtInfoN;
use crate::trajectory::{HEALTH_DIVERGED, MAX_LOG_STEP, MIN_TRUST_RADIUS, STALL_RATIO};
use nalgebra::SMatrix;

/// A pass's Gauss-Newton step awaiting its check by the next pass (`T`: every parameter, `X`:
/// the start state).
#[derive(Debug, Clone, Copy)]
struct LastStep<T, X> {
    /// the pass's samples still in the window (the first `len` of the next pass)
    len: usize,
    /// the pass's data cost over them, at its linearisation
    cost: f64,
    /// the pass's linearisation (the point the step left) and the state there at the next
    /// pass's first sample
    theta: T,
    x: X,
}

/// The bootstrap's trust region and the check of each step on the samples it was computed
/// from: each pass records its cost after the last pass's samples as it walks them
/// ([`DivergenceCheck::taken`]) and judges the last pass's step by it
/// ([`DivergenceCheck::judge`]).
#[derive(Debug, Clone)]
pub(crate) struct DivergenceCheck<T, X> {
    /// the trust radius of the parameter coordinates (at most [`MAX_LOG_STEP`])
    radius: f64,
    /// the last pass's step, checked by this pass on the last pass's samples
    last: Option<LastStep<T, X>>,
    /// this pass's data cost over its first `last.len` samples (the last pass's), recorded
    /// as it takes them
    same_cost: f64,
    /// this pass's data cost over the samples it drops
    drop_cost: f64,
}

/// The judgement of the last pass's step ([`DivergenceCheck::judge`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Verdict<T, X> {
    /// the step stands
    Go,
    /// the step raised the cost over the samples it was computed from: the trust region is
    /// quartered, and the step left the linearisation and the start state here (undone when
    /// the window did not slide)
    Undo(T, X),
    /// the bootstrap diverged: it restarts from the start values
    Diverged,
}

impl<T: Copy, X: Copy> DivergenceCheck<T, X> {
    pub(crate) fn new() -> Self {
        DivergenceCheck {
            radius: MAX_LOG_STEP,
            last: None,
            same_cost: 0.0,
            drop_cost: 0.0,
        }
    }

    /// A new start: no step to check, the full trust radius.
    pub(crate) fn reset(&mut self) {
        self.last = None;
        self.radius = MAX_LOG_STEP;
    }

    /// The trust radius of the parameter coordinates.
    pub(crate) fn radius(&self) -> f64 {
        self.radius
    }

    /// The pass has taken `taken` samples, data cost `cost` so far.
    pub(crate) fn taken(&mut self, taken: usize, cost: f64) {
        if self.last.is_some_and(|l| l.len == taken) {
            self.same_cost = cost;
        }
    }

    /// The pass has taken the samples it drops, data cost `cost` over them.
    pub(crate) fn dropped(&mut self, cost: f64) {
        self.drop_cost = cost;
    }

    /// The last pass's step judged by this pass (chi^2 / N `health`) on the same samples;
    /// not before convergence (`converged`), nor on the first pass after a start.
    pub(crate) fn judge(&mut self, health: f64, converged: bool) -> Verdict<T, X> {
        let Some(last) = self.last.take().filter(|_| !converged) else {
            return Verdict::Go;
        };
        if health > HEALTH_DIVERGED && self.same_cost > last.cost {
            // the step raised the cost over the samples it was computed from: the
            // linearisation does not hold that far; undo it and shrink the trust region
            self.radius *= 0.25;
            if self.radius < MIN_TRUST_RADIUS {
                return Verdict::Diverged;
            }
            return Verdict::Undo(last.theta, last.x);
        } else if health > HEALTH_DIVERGED && self.same_cost > STALL_RATIO * last.cost {
            // the step hardly lowered a cost 1000x the noise's over its own samples: the
            // iterate is in no basin of the data
            return Verdict::Diverged;
        } else if self.same_cost <= last.cost {
            self.radius = (2.0 * self.radius).min(MAX_LOG_STEP);
        }
        Verdict::Go
    }

    /// This pass's step, to be judged by the next pass: the pass over `len` samples drops the
    /// first `drop` (its data cost over the rest, less theirs, stays to be compared), left
    /// its linearisation `theta` and the start state `x` of its window (`x_dropped` after the
    /// dropped samples: the next window's).
    pub(crate) fn remember(
        &mut self,
        len: usize,
        drop: usize,
        cost: f64,
        theta: T,
        x: X,
        x_dropped: X,
    ) {
        self.last = Some(LastStep {
            len: len - drop,
            cost: cost - if drop > 0 { self.drop_cost } else { 0.0 },
            theta,
            x: if drop > 0 { x_dropped } else { x },
        });
    }
}

/// The guide of the bootstrap after a capture: what the fit before it knew of the bodies the
/// capture leaves as they were (every parameter and the CoM unchanged, the same unknowns: the
/// base), their coordinates' joint marginal covariance of the last pass before the capture, as a
/// prior of the post-capture arrival cost in place of the weak
/// [`PRIOR_LOG_SIGMA`](crate::trajectory::PRIOR_LOG_SIGMA). While the
/// debris mass walks in from 170x off, the Gauss-Newton direction is dominated by the base's
/// barely informed izz, which ran away 20x (NOISE.md's capture, draw 7: 11.5 s to 1 % instead
/// of 3-5 s); the guide holds the base where the samples before the capture put it. It is a
/// guide, not information: before convergence the pre-capture covariance need not be honest
/// (a 4 s fit of NOISE.md's case is up to 12 sigma off), so it is dropped at the first pass
/// after the capture that matches the data (before any sample is marginalised), and the
/// estimates and sigmas from then on are the samples' own. (A fit that matches no pass before
/// its window first slides, after [`BOOT_SAMPLES`](crate::trajectory::BOOT_SAMPLES),
/// marginalises the guide with its samples: it is then forgotten only as the arrival cost is,
/// by lambda.) `N`: the chart's largest size (planar or spatial parameters).
#[derive(Debug, Clone)]
pub(crate) struct Carried<const N: usize> {
    /// number of carried coordinates
    n: usize,
    /// their slots in the post-capture coordinates, in order
    slot: [usize; N],
    /// their values (the estimates at the capture), by post-capture slot
    center: [f64; N],
    /// `L^-1` over the carried coordinates in order, `C = L L^T` their marginal covariance
    rows: SMatrix<f64, N, N>,
}

impl<const N: usize> Carried<N> {
    pub(crate) fn none() -> Self {
        Carried {
            n: 0,
            slot: [0; N],
            center: [0.0; N],
            rows: SMatrix::zeros(),
        }
    }

    /// Anything carried.
    pub(crate) fn any(&self) -> bool {
        self.n > 0
    }

    /// The post-capture slot `j` is carried.
    pub(crate) fn carries(&self, j: usize) -> bool {
        self.slot[..self.n].contains(&j)
    }

    /// The carried coordinates of `z` (post-capture slots) set to their values at the capture.
    pub(crate) fn center_into(&self, z: &mut [f64]) {
        for &j in &self.slot[..self.n] {
            z[j] = self.center[j];
        }
    }

    /// The guide of the coordinate pairs `(post-capture slot, pre-capture slot)` (post-capture
    /// order) of the bodies the capture leaves as they were: their pre-capture coordinates
    /// `old` and covariance `cov`; none when that covariance is not positive definite.
    pub(crate) fn across(
        pairs: impl IntoIterator<Item = (usize, usize)>,
        old: &[f64],
        cov: &SMatrix<f64, N, N>,
    ) -> Self {
        let mut carried = Self::none();
        let mut from = [0; N];
        for (j, at) in pairs {
            carried.slot[carried.n] = j;
            carried.center[j] = old[at];
            from[carried.n] = at;
            carried.n += 1;
        }
        let n = carried.n;
        let mut block = SMatrix::<f64, N, N>::identity();
        for a in 0..n {
            for b in 0..n {
                block[(a, b)] = cov[(from[a], from[b])];
            }
        }
        match block.cholesky().and_then(|l| l.l().try_inverse()) {
            Some(rows) if rows.iter().all(|v| v.is_finite()) => carried.rows = rows,
            _ => carried.n = 0,
        }
        carried
    }

    /// The parameter part of an arrival cost's start prior over `p` coordinates after `nx`
    /// state columns of `info`: each coordinate about its start value `start[j]` with 1-sigma
    /// `sigma`, except the carried ones, about their values at the capture with their joint
    /// covariance; the linearisation point into `center[..p]`.
    pub(crate) fn prior<const Z: usize>(
        &self,
        info: &mut SqrtInfoN<Z>,
        nx: usize,
        p: usize,
        sigma: f64,
        start: &[f64],
        center: &mut [f64],
    ) {
        let nz = nx + p;
        let mut row = [0.0; Z];
        for j in 0..p {
            if self.carries(j) {
                // the pre-capture information, about the estimates at the capture
                center[j] = self.center[j];
                continue;
            }
            center[j] = start[j];
            row[..nz].fill(0.0);
            row[nx + j] = 1.0 / sigma;
            info.add_row(&row, 0.0);
        }
        for a in 0..self.n {
            row[..nz].fill(0.0);
            for b in 0..=a {
                row[nx + self.slot[b]] = self.rows[(a, b)];
            }
            info.add_row(&row, 0.0);
        }
    }
}
