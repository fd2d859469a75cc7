//! Sensor noise in the equations of eq. 31 (`[estimator.noise]`, INTERFACE.md Extensions): the
//! error of each equation, the whitening that weighs the equations by it, the
//! errors-in-variables bias that noise in the regressor causes, its compensation, and the
//! covariance of the result (the reported sigma).
//!
//! **Equation error.** The generalized forces are exact, but the regressor `Y(z)` is built from
//! measured `z = (q, qdot, qddot) + n`. To first order the error of eq. 31 at the true theta is
//! `e = tau - Y(z) theta = -J n`, `J = d(Y theta)/dz`, so the rows of one sample have the
//! covariance `R = J Sigma J'` (`Sigma` the noise variances of `[estimator.noise]`): mostly the
//! mass matrix times the acceleration noise (`Y` is linear in qddot), plus the q and qdot
//! terms. Two more terms enter R: the second-order term `1/2 h_j n_j^2` of each angle and rate
//! (`h_j = d^2 (Y theta) / dz_j^2`, variance `sigma_j^4 h_j h_j' / 2`; it is what is left in
//! row combinations the first order does not reach, e.g. when the angle noise dominates), and
//! the uncertainty of the unknowns themselves: R is evaluated at the estimate, so its
//! expectation over the estimate's covariance H adds `sum_j sigma_j^2 D_ju H D_ju'`
//! (`D_j = dY/dz_j`, unknown columns). Without that term the first samples, weighed at the
//! a-priori values (a captured payload 40 times heavier than its guess), got weights their
//! errors did not have and the sigma was up to 40x too small for seconds (docs/RESULTS.md).
//! The rows are whitened with `R = L L'`: `L^-1 Y_u theta_u = L^-1 rhs` has independent
//! unit-variance errors, so the RLS's unit-weight scalar updates are the weighted ones and its
//! `P` is in parameter units (no pooled residual variance).
//!
//! **Errors in variables.** The same noise is in the columns: `E[Y_u' W Y_u] = Y_u' W Y_u + B`,
//! `B = sum_j sigma_j^2 D_ju' W D_ju` (`W = R^-1`), and least squares shrinks towards zero by
//! about `B / (Y' W Y)`: noise power over signal power (`../shared/NOISE.md` section 2). Per
//! sample the estimating equation `Y_u' W (rhs - Y_u theta_u) + B_i theta_u + c_i`,
//! `c_i = sum_j sigma_j^2 D_ju' W D_jk theta_k` (the known columns' noise in the right-hand
//! side), has zero mean at the true theta: bias-compensated least squares,
//!
//! ```text
//! theta_bc = (A - B)^-1 (A theta_ls + c),   A = P^-1 (the RLS information, prior included)
//! ```
//!
//! with `B`, `c` forgotten at the RLS's lambda. Its covariance is the sandwich
//! `(A - B)^-1 M (A - B)^-1` with `M = lambda^2N P0^-1 + sum_i lambda^2(N-i) Y_i' W Y_i` (the
//! measured information with squared forgetting weights: with lambda < 1, `P` alone overstates
//! the variance of an exponentially weighted mean by up to 2x). The score's variance is
//! `A_true + B + T2` to second order; the measured information is `A_true + B` on average, and
//! the cross term `T2` lies between `-B` and `B` (it is `B` for a single column); taking it as
//! `B` made the sigma 1.2-1.4x too large on the paper's robot, taking it as 0 matched the
//! Monte-Carlo spread (docs/RESULTS.md).
//!
//! **After a capture** the parameters held at their pre-capture estimates (paper Fig. 2) are
//! not exact: the post-capture estimate moves by `-(A - B)^-1 K dtheta_h`,
//! `K = sum lambda^(N-i) Y_u' W Y_h`, for an error `dtheta_h` of the held values, the same at
//! every sample (averaging does not shrink it). Their covariance at capture is kept and
//! `E H_h E'` is added to the sigma; without it the post-capture sigma of the paper's capture
//! run was up to 5x too small.
//!
//! **Where the data cannot carry the compensation.** All of it is computed in the square-root
//! coordinates of `P` (`P = S S'`, `S = U D^1/2`, `A = I` there), per eigen-direction `v_i` of
//! `C = S' B S`: `lambda_i` is the noise's share of the information along `v_i`. Where
//! `lambda_i <=` [`COMPENSATION_LIMIT`] and the compensated variance `m_i / (1 - lambda_i)^2`
//! is below the alternative's, the direction is compensated; elsewhere (the noise outweighs
//! the signal, typically before the data outweigh the prior) it takes one compensation step
//! from the phase's prior values instead, which shrinks towards the prior rather than towards
//! zero, with the prior's covariance `p0 I` in its sigma.

use crate::regressor::{KnownUnknownSplit, Regressor, RegressorMatrix};
use crate::rls::{Covariance, RlsN};
use nalgebra::SMatrix;
use shared_types::{Geometry, NoiseConfig, Sample, MAX_DOF, MAX_PARAMS, PARAMS_PER_BODY};

/// The largest noise share of the information along a direction (an eigenvalue of `S' B S`)
/// at which that direction is compensated: beyond it the compensated information `1 - lambda`
/// is too small a difference of two noisy sums to divide by.
pub const COMPENSATION_LIMIT: f64 = 0.9;

/// Central-difference step on the angles (rad) for `dY/dq`; `Y` is quadratic in qdot and
/// linear in qddot, so their derivatives are exact (no step error).
pub const ANGLE_STEP: f64 = 1.0e-5;

/// Jacobi sweeps at most (quadratic convergence: 5-8 reach the tolerance for n <= 18).
const JACOBI_SWEEPS: usize = 30;
/// Off-diagonal entries below this share of the matrix's Frobenius norm are not rotated.
const JACOBI_TOLERANCE: f64 = 1e-14;

/// Largest number of noisy coordinates: angles (x and y drop out), rates, accelerations.
const MAX_COORDS: usize = 3 * MAX_DOF - 2;

/// How the unknowns enter the regressor's columns (the split of eq. 31): the planar split
/// takes a subset of the columns, the spatial one a linear map of them (`theta = A z + b`).
/// `R` x `P` is the regressor's shape.
pub trait UnknownColumns<const R: usize, const P: usize> {
    /// Number of unknowns.
    fn n_unknown(&self) -> usize;
    /// Entry (row, j) of `Y_u = Y A` for a regressor-shaped `y`.
    fn unknown_entry(&self, y: &SMatrix<f64, R, P>, row: usize, j: usize) -> f64;
    /// Row `row` of `Y theta_k`, the known part of the parameters `theta` (regressor columns,
    /// `n_params` in use) through `y`.
    fn known_part(&self, y: &SMatrix<f64, R, P>, row: usize, theta: &[f64], n_params: usize)
        -> f64;
}

impl UnknownColumns<MAX_DOF, MAX_PARAMS> for KnownUnknownSplit {
    fn n_unknown(&self) -> usize {
        self.unknown().len()
    }
    fn unknown_entry(&self, y: &RegressorMatrix, row: usize, j: usize) -> f64 {
        y[(row, self.unknown()[j])]
    }
    fn known_part(&self, y: &RegressorMatrix, row: usize, theta: &[f64], n_params: usize) -> f64 {
        (0..n_params)
            .filter(|&col| !self.is_unknown(col))
            .map(|col| y[(row, col)] * theta[col])
            .sum()
    }
}

/// Linearization of the equation error in the measurement noise and the whitening it implies,
/// for any regressor of `R` equations and `P` columns with at most `C` noisy coordinates. The
/// robot kind fills one `D_j = dY/dz_j` per noisy coordinate
/// ([`EquationNoiseN::push_central`], [`EquationNoiseN::push_linear`]), then
/// [`EquationNoiseN::factor`] builds and factors R; the workspace is sized in `new`.
#[derive(Debug, Clone)]
pub struct EquationNoiseN<const R: usize, const P: usize, const C: usize> {
    n_dof: usize,
    n_params: usize,
    n_coords: usize,
    /// noise variance of each coordinate
    variance: [f64; C],
    /// `D_j = dY/dz_j`, one full regressor-shaped matrix per noisy coordinate
    dy: Box<[SMatrix<f64, R, P>]>,
    /// `D_j theta`: how coordinate j's noise moves each equation
    g: [[f64; R]; C],
    /// lower Cholesky factor of the row covariance R (leading n_dof block)
    l: SMatrix<f64, R, R>,
    /// `d^2 (Y theta) / dz_j^2` (zero for the accelerations: Y is linear in them)
    curvature: [[f64; R]; C],
    /// scratch: `D_ju`, `L^-1 D_ju` (or `D_ju H`) and `L^-1 D_jk theta_k`
    du: Box<SMatrix<f64, R, P>>,
    dju: Box<SMatrix<f64, R, P>>,
    ejk: [f64; R],
    /// this sample's `B_i` (unknown block) and `c_i`
    b: Box<SMatrix<f64, P, P>>,
    c: [f64; P],
}

impl<const R: usize, const P: usize, const C: usize> Default for EquationNoiseN<R, P, C> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const R: usize, const P: usize, const C: usize> EquationNoiseN<R, P, C> {
    pub fn new() -> Self {
        EquationNoiseN {
            n_dof: 0,
            n_params: 0,
            n_coords: 0,
            variance: [0.0; C],
            dy: vec![SMatrix::zeros(); C].into_boxed_slice(),
            g: [[0.0; R]; C],
            l: SMatrix::identity(),
            curvature: [[0.0; R]; C],
            du: Box::new(SMatrix::zeros()),
            dju: Box::new(SMatrix::zeros()),
            ejk: [0.0; R],
            b: Box::new(SMatrix::zeros()),
            c: [0.0; P],
        }
    }

    /// Starts a sample's linearization: `n_dof` equations, `n_params` regressor columns.
    pub fn begin(&mut self, n_dof: usize, n_params: usize) {
        self.n_dof = n_dof;
        self.n_params = n_params;
        self.n_coords = 0;
    }

    /// One noisy coordinate by central differences: `D_j = (Y(plus) - Y(minus)) / span`, and
    /// the curvature of `Y theta` along it, `(Y(plus) - 2 Y(center) + Y(minus)) theta /
    /// (span / 2)^2`.
    pub fn push_central(
        &mut self,
        plus: &SMatrix<f64, R, P>,
        minus: &SMatrix<f64, R, P>,
        center: &SMatrix<f64, R, P>,
        span: f64,
        variance: f64,
        theta: &[f64],
    ) {
        let j = self.n_coords;
        self.variance[j] = variance;
        self.dy[j] = (plus - minus) / span;
        let h2 = 0.25 * span * span;
        for row in 0..self.n_dof {
            self.curvature[j][row] = (0..self.n_params)
                .map(|c| (plus[(row, c)] - 2.0 * center[(row, c)] + minus[(row, c)]) * theta[c])
                .sum::<f64>()
                / h2;
        }
        self.n_coords += 1;
    }

    /// One noisy coordinate in which `Y` is linear (no curvature): `D_j = dy`.
    pub fn push_linear(&mut self, dy: &SMatrix<f64, R, P>, variance: f64) {
        let j = self.n_coords;
        self.dy[j] = *dy;
        self.curvature[j] = [0.0; R];
        self.variance[j] = variance;
        self.n_coords += 1;
    }

    /// Builds and factors the row covariance
    /// `R = sum_j sigma_j^2 [(D_j theta)(D_j theta)' + sigma_j^2 h_j h_j' / 2 + D_ju H D_ju']`
    /// at the parameters `theta` (all of them, in regressor column order) with the unknowns'
    /// covariance `uncertainty` (H, leading block). Returns false if R is not positive
    /// definite (e.g. non-finite theta).
    pub fn factor(
        &mut self,
        theta: &[f64],
        unknown: &impl UnknownColumns<R, P>,
        uncertainty: &SMatrix<f64, P, P>,
    ) -> bool {
        let n_dof = self.n_dof;
        let mut r = SMatrix::<f64, R, R>::identity();
        for row in 0..n_dof {
            r[(row, row)] = 0.0;
        }
        for j in 0..self.n_coords {
            for row in 0..n_dof {
                self.g[j][row] = (0..self.n_params)
                    .map(|c| self.dy[j][(row, c)] * theta[c])
                    .sum();
            }
            // first order, and the second-order term 1/2 h_jj n_j^2 (variance h h' sigma^4 / 2)
            let v = self.variance[j];
            let h = &self.curvature[j];
            for a in 0..n_dof {
                for b in 0..=a {
                    r[(a, b)] += v * (self.g[j][a] * self.g[j][b] + 0.5 * v * h[a] * h[b]);
                }
            }
        }
        // the unknowns are uncertain (covariance H): E[R] over theta adds
        // sum_j sigma_j^2 D_ju H D_ju'
        let n_u = unknown.n_unknown();
        for j in 0..self.n_coords {
            let v = self.variance[j];
            // D_ju once (the unknowns' columns of D_j), then (D_ju H) D_ju'
            for row in 0..n_dof {
                for k in 0..n_u {
                    self.du[(row, k)] = unknown.unknown_entry(&self.dy[j], row, k);
                }
            }
            for row in 0..n_dof {
                for k in 0..n_u {
                    self.dju[(row, k)] = (0..n_u)
                        .map(|i| self.du[(row, i)] * uncertainty[(i, k)])
                        .sum();
                }
            }
            for a in 0..n_dof {
                for b in 0..=a {
                    let t: f64 = (0..n_u).map(|k| self.dju[(a, k)] * self.du[(b, k)]).sum();
                    r[(a, b)] += v * t;
                }
            }
        }
        for a in 0..n_dof {
            for b in 0..a {
                r[(b, a)] = r[(a, b)];
            }
        }
        if !r.iter().all(|v| v.is_finite()) {
            return false;
        }
        match r.cholesky() {
            Some(ch) => {
                self.l = ch.unpack();
                true
            }
            None => false,
        }
    }

    /// Row covariance R of the equations of the last [`EquationNoiseN::factor`] (leading
    /// n_dof x n_dof block), rebuilt from its factor.
    pub fn row_covariance(&self) -> SMatrix<f64, R, R> {
        self.l * self.l.transpose()
    }

    /// Whitens eq. 31 in place (`y_u <- L^-1 y_u`, `rhs <- L^-1 rhs`, rows in the leading n_dof
    /// block) and computes this sample's bias terms `B_i`, `c_i` for the unknowns.
    pub fn whiten(
        &mut self,
        unknown: &impl UnknownColumns<R, P>,
        y_u: &mut SMatrix<f64, R, P>,
        rhs: &mut [f64; R],
        theta: &[f64],
    ) {
        let (n_dof, n_u) = (self.n_dof, unknown.n_unknown());
        for col in 0..n_u {
            forward_matrix_column(&self.l, n_dof, y_u, col);
        }
        forward(&self.l, n_dof, rhs);
        self.b.fill(0.0);
        self.c = [0.0; P];
        for j in 0..self.n_coords {
            let v = self.variance[j];
            for row in 0..n_dof {
                for k in 0..n_u {
                    self.dju[(row, k)] = unknown.unknown_entry(&self.dy[j], row, k);
                }
                self.ejk[row] = unknown.known_part(&self.dy[j], row, theta, self.n_params);
            }
            for col in 0..n_u {
                forward_matrix_column(&self.l, n_dof, &mut self.dju, col);
            }
            forward(&self.l, n_dof, &mut self.ejk);
            let dju = &self.dju;
            for a in 0..n_u {
                for b in 0..=a {
                    let s: f64 = (0..n_dof).map(|row| dju[(row, a)] * dju[(row, b)]).sum();
                    self.b[(a, b)] += v * s;
                }
                let s: f64 = (0..n_dof).map(|row| dju[(row, a)] * self.ejk[row]).sum();
                self.c[a] += v * s;
            }
        }
        for a in 0..n_u {
            for b in 0..a {
                self.b[(b, a)] = self.b[(a, b)];
            }
        }
    }

    /// `out[.., k] = L^-1 column k`, the columns given as regressor entries (the held
    /// parameters' after a capture): `n` columns, `entry(row, k)`.
    pub fn whiten_with(
        &self,
        n: usize,
        entry: impl Fn(usize, usize) -> f64,
        out: &mut SMatrix<f64, R, P>,
    ) {
        for k in 0..n {
            for row in 0..self.n_dof {
                out[(row, k)] = entry(row, k);
            }
            forward_matrix_column(&self.l, self.n_dof, out, k);
        }
    }

    /// This sample's `B_i = sum_j sigma_j^2 (L^-1 D_ju)' (L^-1 D_ju)`.
    pub fn bias_information(&self) -> &SMatrix<f64, P, P> {
        &self.b
    }

    /// This sample's `c_i = sum_j sigma_j^2 (L^-1 D_ju)' L^-1 D_jk theta_k`.
    pub fn bias_offset(&self) -> &[f64; P] {
        &self.c
    }
}

/// The planar robot's equation noise: per sample the noisy coordinates of [`Sample`] (angles,
/// rates, accelerations) through the planar [`Regressor`].
#[derive(Debug, Clone)]
pub struct EquationNoise {
    config: NoiseConfig,
    core: EquationNoiseN<MAX_DOF, MAX_PARAMS, MAX_COORDS>,
    center: Regressor,
    perturbed: Regressor,
    minus: Regressor,
}

impl EquationNoise {
    pub fn new(config: &NoiseConfig) -> Self {
        EquationNoise {
            config: *config,
            core: EquationNoiseN::new(),
            center: Regressor::new(),
            perturbed: Regressor::new(),
            minus: Regressor::new(),
        }
    }

    pub fn config(&self) -> &NoiseConfig {
        &self.config
    }

    /// Fills `D_j` for every noisy coordinate of `s` and factors the row covariance R at the
    /// parameters `theta` (all of them, in regressor column order) with the unknowns'
    /// covariance `uncertainty` ([`EquationNoiseN::factor`]). Returns false if R is not
    /// positive definite (e.g. non-finite theta).
    pub fn linearize(
        &mut self,
        geometry: &Geometry,
        s: &Sample,
        theta: &[f64],
        split: &KnownUnknownSplit,
        uncertainty: &Covariance,
    ) -> bool {
        let n_dof = geometry.n_dof();
        self.core
            .begin(n_dof, geometry.n_bodies() * PARAMS_PER_BODY);
        let q2 = self.config.q * self.config.q;
        // angles: x and y drop out of Y entirely (translation invariance)
        self.center.build(geometry, s);
        for dof in 2..n_dof {
            let (mut plus, mut minus) = (*s, *s);
            plus.q[dof] += ANGLE_STEP;
            minus.q[dof] -= ANGLE_STEP;
            self.central(geometry, &plus, &minus, 2.0 * ANGLE_STEP, q2, theta);
        }
        // rates: Y is a quadratic form in qdot (no linear term), so the central difference
        // with a unit step is exact; qddot set to zero leaves only that form
        let mut rates = *s;
        rates.ddq = [0.0; MAX_DOF];
        self.center.build(geometry, &rates);
        let dq2 = self.config.dq * self.config.dq;
        for dof in 0..n_dof {
            let (mut plus, mut minus) = (rates, rates);
            plus.dq[dof] += 1.0;
            minus.dq[dof] -= 1.0;
            self.central(geometry, &plus, &minus, 2.0, dq2, theta);
        }
        // accelerations: Y is linear in qddot; with qdot = 0 and qddot = e_dof it is D_j itself
        for dof in 0..n_dof {
            let mut unit = *s;
            unit.dq = [0.0; MAX_DOF];
            unit.ddq = [0.0; MAX_DOF];
            unit.ddq[dof] = 1.0;
            self.perturbed.build(geometry, &unit);
            self.core
                .push_linear(&self.perturbed.y, self.config.ddq * self.config.ddq);
        }
        self.core.factor(theta, split, uncertainty)
    }

    fn central(
        &mut self,
        g: &Geometry,
        plus: &Sample,
        minus: &Sample,
        span: f64,
        variance: f64,
        theta: &[f64],
    ) {
        self.perturbed.build(g, plus);
        self.minus.build(g, minus);
        self.core.push_central(
            &self.perturbed.y,
            &self.minus.y,
            &self.center.y,
            span,
            variance,
            theta,
        );
    }

    /// Row covariance R of the equations of the last [`EquationNoise::linearize`].
    pub fn row_covariance(&self) -> SMatrix<f64, MAX_DOF, MAX_DOF> {
        self.core.row_covariance()
    }

    /// Whitens eq. 31 in place and computes this sample's bias terms
    /// ([`EquationNoiseN::whiten`]).
    pub fn whiten(
        &mut self,
        split: &KnownUnknownSplit,
        y_u: &mut RegressorMatrix,
        rhs: &mut [f64; MAX_DOF],
        theta: &[f64],
    ) {
        self.core.whiten(split, y_u, rhs, theta);
    }

    /// `out[.., k] = L^-1 y[.., columns[k]]`: whitened columns of the full regressor (the held
    /// parameters' after a capture).
    pub fn whiten_columns(
        &self,
        y: &RegressorMatrix,
        columns: &[usize],
        out: &mut RegressorMatrix,
    ) {
        self.core
            .whiten_with(columns.len(), |row, k| y[(row, columns[k])], out);
    }

    pub fn bias_information(&self) -> &Covariance {
        self.core.bias_information()
    }

    pub fn bias_offset(&self) -> &[f64; MAX_PARAMS] {
        self.core.bias_offset()
    }
}

/// `x <- L^-1 x` for the leading n rows (L lower triangular).
fn forward<const R: usize>(l: &SMatrix<f64, R, R>, n: usize, x: &mut [f64; R]) {
    for i in 0..n {
        let mut v = x[i];
        for k in 0..i {
            v -= l[(i, k)] * x[k];
        }
        x[i] = v / l[(i, i)];
    }
}

/// Column `col` of `m` <- L^-1 that column (leading n rows).
fn forward_matrix_column<const R: usize, const P: usize>(
    l: &SMatrix<f64, R, R>,
    n: usize,
    m: &mut SMatrix<f64, R, P>,
    col: usize,
) {
    for i in 0..n {
        let mut v = m[(i, col)];
        for k in 0..i {
            v -= l[(i, k)] * m[(k, col)];
        }
        m[(i, col)] = v / l[(i, i)];
    }
}

/// The accumulated bias terms and the reported estimate with its covariance.
#[derive(Debug, Clone)]
pub struct BiasCompensationN<const P: usize, const R: usize> {
    n: usize,
    p0: f64,
    /// the unknowns' values when the phase started (the prior the fallback is anchored to)
    theta_ref: [f64; P],
    /// `B = sum lambda^(N-i) B_i`
    b: Box<SMatrix<f64, P, P>>,
    /// `c = sum lambda^(N-i) c_i`
    c: [f64; P],
    /// `M = lambda^2N P0^-1 + sum lambda^2(N-i) (Y_i' W Y_i + B_i)`
    m: Box<SMatrix<f64, P, P>>,
    theta: [f64; P],
    /// covariance of `theta` (leading n x n block)
    cov: Box<SMatrix<f64, P, P>>,
    /// how many eigen-directions the last solve compensated
    compensated_directions: usize,
    /// after a capture: the parameters held at their pre-capture estimates (columns), the
    /// covariance of those estimates, and `K = sum lambda^(N-i) Y_u' W Y_h` (n x n_held)
    held: [usize; P],
    n_held: usize,
    held_cov: Box<SMatrix<f64, P, P>>,
    k: Box<SMatrix<f64, P, P>>,
    /// eigenvectors of `S' B S` from the last solve (the next one starts from them)
    v: Box<SMatrix<f64, P, P>>,
    // scratch
    s: Box<SMatrix<f64, P, P>>,
    s_inv: Box<SMatrix<f64, P, P>>,
    rotation: Box<SMatrix<f64, P, P>>,
    m_tilde: Box<SMatrix<f64, P, P>>,
    prior: Box<SMatrix<f64, P, P>>,
    work: Box<SMatrix<f64, P, P>>,
    q: Box<SMatrix<f64, P, P>>,
}

/// The planar estimator's bias compensation (`MAX_PARAMS` unknowns, `MAX_DOF` rows).
pub type BiasCompensation = BiasCompensationN<MAX_PARAMS, MAX_DOF>;

impl<const P: usize, const R: usize> BiasCompensationN<P, R> {
    pub fn new(theta0: &[f64], p0: f64) -> Self {
        let mut bc = BiasCompensationN {
            n: 0,
            p0,
            theta_ref: [0.0; P],
            b: Box::new(SMatrix::zeros()),
            c: [0.0; P],
            m: Box::new(SMatrix::zeros()),
            theta: [0.0; P],
            cov: Box::new(SMatrix::zeros()),
            compensated_directions: 0,
            held: [0; P],
            n_held: 0,
            held_cov: Box::new(SMatrix::zeros()),
            k: Box::new(SMatrix::zeros()),
            v: Box::new(SMatrix::identity()),
            s: Box::new(SMatrix::zeros()),
            s_inv: Box::new(SMatrix::zeros()),
            rotation: Box::new(SMatrix::zeros()),
            m_tilde: Box::new(SMatrix::zeros()),
            prior: Box::new(SMatrix::zeros()),
            work: Box::new(SMatrix::zeros()),
            q: Box::new(SMatrix::zeros()),
        };
        bc.reset(theta0, p0);
        bc
    }

    /// No data yet: `B = 0`, `c = 0`, `M = P0^-1`, `K = 0`, the estimate `theta0` with
    /// covariance `P0` (start, restart at capture, or after a covariance reset of the RLS); the
    /// held parameters stay as they are.
    pub fn reset(&mut self, theta0: &[f64], p0: f64) {
        let n = theta0.len();
        self.n = n;
        self.p0 = p0;
        self.theta_ref = [0.0; P];
        self.theta_ref[..n].copy_from_slice(theta0);
        self.theta = self.theta_ref;
        self.b.fill(0.0);
        self.c = [0.0; P];
        self.m.fill(0.0);
        self.cov.fill(0.0);
        self.k.fill(0.0);
        self.v.fill_with_identity();
        for i in 0..n {
            self.m[(i, i)] = 1.0 / p0;
            self.cov[(i, i)] = p0;
        }
        self.compensated_directions = 0;
    }

    /// At capture, before the reset: of the unknowns so far (`old_unknown`, in the order of this
    /// state), those the new split holds known keep their current estimates, and the
    /// post-capture estimate inherits their errors (`theta_u` moves by `-(A - B)^-1 K` times
    /// the held error): their covariance is kept to enter the post-capture sigma. Those given
    /// a restart value (`restarted`) are held at that value, taken as exact.
    pub fn hold(&mut self, old_unknown: &[usize], split: &KnownUnknownSplit, restarted: &[usize]) {
        self.hold_where(old_unknown, |col| split.is_unknown(col), restarted);
    }

    /// [`BiasCompensationN::hold`] with the new unknowns given by `is_unknown` (of the entries
    /// of `old_unknown`, whatever they index: regressor columns, or parameter ids).
    pub fn hold_where(
        &mut self,
        old_unknown: &[usize],
        is_unknown: impl Fn(usize) -> bool,
        restarted: &[usize],
    ) {
        let mut slots = [0usize; P];
        self.n_held = 0;
        for (i, &col) in old_unknown.iter().enumerate() {
            if !is_unknown(col) && !restarted.contains(&col) {
                self.held[self.n_held] = col;
                slots[self.n_held] = i;
                self.n_held += 1;
            }
        }
        let mut h = SMatrix::<f64, P, P>::zeros();
        for a in 0..self.n_held {
            for b in 0..self.n_held {
                h[(a, b)] = self.cov[(slots[a], slots[b])];
            }
        }
        *self.held_cov = h;
    }

    /// Columns of the parameters held at their pre-capture estimates (empty before a capture).
    pub fn held(&self) -> &[usize] {
        &self.held[..self.n_held]
    }

    /// [`BiasCompensation::reset`] from the current estimate (after a covariance reset of the
    /// RLS, which keeps its estimate).
    pub fn restart(&mut self) {
        let theta = self.theta;
        self.reset(&theta[..self.n], self.p0);
    }

    /// Takes in one sample: its whitened rows `y_w` (leading `rows` x n block), the whitened
    /// columns of the held parameters `y_held` (rows x n_held) and its bias terms, forgotten at
    /// `lambda` like the RLS information.
    pub fn accumulate(
        &mut self,
        lambda: f64,
        y_w: &SMatrix<f64, R, P>,
        y_held: &SMatrix<f64, R, P>,
        rows: usize,
        b_i: &SMatrix<f64, P, P>,
        c_i: &[f64; P],
    ) {
        let n = self.n;
        let l2 = lambda * lambda;
        for a in 0..n {
            for b in 0..n {
                let yy: f64 = (0..rows).map(|r| y_w[(r, a)] * y_w[(r, b)]).sum();
                self.b[(a, b)] = lambda * self.b[(a, b)] + b_i[(a, b)];
                self.m[(a, b)] = l2 * self.m[(a, b)] + yy;
            }
            for h in 0..self.n_held {
                let yh: f64 = (0..rows).map(|r| y_w[(r, a)] * y_held[(r, h)]).sum();
                self.k[(a, h)] = lambda * self.k[(a, h)] + yh;
            }
            self.c[a] = lambda * self.c[a] + c_i[a];
        }
    }

    /// The estimate and its covariance from the RLS state (`theta_ls`, `P = U D U'`).
    ///
    /// In the square-root coordinates of P (`theta = S z`, `A = I` there) the compensation is
    /// done per eigen-direction `v_i` of `C = S' B S` (`lambda_i`: the noise's share of the
    /// information along `v_i`): where it is compensable (`lambda_i <=`
    /// [`COMPENSATION_LIMIT`] and its variance `m_i / (1 - lambda_i)^2` is below the
    /// alternative's), `w_i = v_i' (z_ls + S' c) / (1 - lambda_i)`; elsewhere one compensation
    /// step from the phase's prior, `w_i = v_i' (z_ls + S' c) + lambda_i v_i' z_ref`, whose
    /// error is `lambda_i` times the prior's along `v_i` (variance `m_i + lambda_i^2 p0 |..|^2`).
    pub fn solve(&mut self, rls: &RlsN<P, R>) {
        let n = self.n;
        // S = U D^1/2 (upper triangular) and its inverse
        let (u, d) = rls.factors();
        self.s.fill(0.0);
        for j in 0..n {
            let sd = d[j].max(0.0).sqrt();
            for i in 0..j {
                self.s[(i, j)] = u[(i, j)] * sd;
            }
            self.s[(j, j)] = sd;
        }
        if !(0..n).all(|j| self.s[(j, j)] > 0.0 && self.s[(j, j)].is_finite()) {
            return; // P broke down: the RLS resets it and the caller restarts this state
        }
        upper_inverse(&self.s, &mut self.s_inv, n);
        // C = S' B S (eigen-decomposed in place: C <- Lambda, V), M~ = S' M S
        mul_tn(&self.s, &self.b, &mut self.work, n);
        mul_nn(&self.work, &self.s, &mut self.q, n);
        symmetrize(&mut self.q, n);
        // warm start: in the last solve's eigenvectors C is nearly diagonal already (it changes
        // little per sample), so a sweep or two finishes it: C <- V' C V, then V <- V V^
        mul_tn(&self.v, &self.q, &mut self.work, n);
        mul_nn(&self.work, &self.v, &mut self.q, n);
        symmetrize(&mut self.q, n);
        jacobi_eigen(&mut self.q, &mut self.rotation, n);
        mul_nn(&self.v, &self.rotation, &mut self.work, n);
        *self.v = *self.work;
        mul_tn(&self.s, &self.m, &mut self.work, n);
        mul_nn(&self.work, &self.s, &mut self.m_tilde, n);
        // z_ls + S' c, and z_ref
        let theta_ls = rls.theta();
        let mut zc = [0.0; P];
        let mut zref = [0.0; P];
        for i in 0..n {
            zc[i] = (i..n)
                .map(|k| self.s_inv[(i, k)] * theta_ls[k])
                .sum::<f64>()
                + (0..=i).map(|k| self.s[(k, i)] * self.c[k]).sum::<f64>();
            zref[i] = (i..n).map(|k| self.s_inv[(i, k)] * self.theta_ref[k]).sum();
        }
        // V' M~ V and V' S^-1 S^-T V (the prior's covariance / p0 in these coordinates)
        mul_tn(&self.v, &self.m_tilde, &mut self.work, n);
        mul_nn(&self.work, &self.v, &mut self.m_tilde, n);
        mul_tn(&self.v, &self.s_inv, &mut self.work, n); // V' S^-1
        mul_nt(&self.work, &self.work, &mut self.prior, n);
        let mut w = [0.0; P];
        let mut gain = [1.0; P];
        let mut anchor = [0.0; P];
        self.compensated_directions = 0;
        for i in 0..n {
            let lambda = self.q[(i, i)];
            let p: f64 = (0..n).map(|k| self.v[(k, i)] * zc[k]).sum();
            let m = self.m_tilde[(i, i)];
            let one_step = m + lambda * lambda * self.p0 * self.prior[(i, i)];
            let compensate =
                lambda <= COMPENSATION_LIMIT && m / ((1.0 - lambda) * (1.0 - lambda)) <= one_step;
            if compensate {
                gain[i] = 1.0 / (1.0 - lambda);
                w[i] = p * gain[i];
                self.compensated_directions += 1;
            } else {
                anchor[i] = lambda;
                w[i] = p + lambda * (0..n).map(|k| self.v[(k, i)] * zref[k]).sum::<f64>();
            }
        }
        // covariance in eigen-coordinates: G (V'M~V) G + p0 K (V'S^-1 S^-T V) K
        for a in 0..n {
            for b in 0..n {
                self.work[(a, b)] = gain[a] * self.m_tilde[(a, b)] * gain[b]
                    + self.p0 * anchor[a] * self.prior[(a, b)] * anchor[b];
            }
        }
        // back to theta: T = S V, theta = T w, cov = T W T'
        mul_nn(&self.s, &self.v, &mut self.q, n);
        for i in 0..n {
            self.theta[i] = (0..n).map(|k| self.q[(i, k)] * w[k]).sum();
        }
        mul_nn(&self.q, &self.work, &mut self.m_tilde, n);
        mul_nt(&self.m_tilde, &self.q, &mut self.cov, n);
        // the held parameters' errors: z_ls moves by -S' K dtheta_h, theta by
        // -T G T' K dtheta_h =: -E dtheta_h; covariance E H_h E'
        let nh = self.n_held;
        if nh > 0 {
            for i in 0..n {
                for h in 0..nh {
                    self.work[(i, h)] =
                        gain[i] * (0..n).map(|k| self.q[(k, i)] * self.k[(k, h)]).sum::<f64>();
                }
            }
            for i in 0..n {
                for h in 0..nh {
                    self.m_tilde[(i, h)] = (0..n).map(|k| self.q[(i, k)] * self.work[(k, h)]).sum();
                }
            }
            for i in 0..n {
                for h in 0..nh {
                    self.work[(i, h)] = (0..nh)
                        .map(|k| self.m_tilde[(i, k)] * self.held_cov[(k, h)])
                        .sum();
                }
            }
            for a in 0..n {
                for b in 0..n {
                    self.cov[(a, b)] += (0..nh)
                        .map(|h| self.work[(a, h)] * self.m_tilde[(b, h)])
                        .sum::<f64>();
                }
            }
        }
        symmetrize(&mut self.cov, n);
    }

    /// The estimate to report.
    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.n]
    }

    /// Its covariance (leading n x n block).
    pub fn covariance(&self) -> &SMatrix<f64, P, P> {
        &self.cov
    }

    /// Its 1-sigma uncertainties.
    pub fn sigma(&self, i: usize) -> f64 {
        self.cov[(i, i)].max(0.0).sqrt()
    }

    /// Whether the last [`BiasCompensation::solve`] compensated every direction (else some
    /// took the one-step correction from the phase's prior).
    pub fn compensated(&self) -> bool {
        self.compensated_directions == self.n
    }

    /// How many of the n eigen-directions the last solve compensated.
    pub fn compensated_directions(&self) -> usize {
        self.compensated_directions
    }

    /// What a checkpoint must carry: B, M, V (the eigenvectors of the last solve) and the
    /// covariance (n x n each, column-major), c, the phase's prior values, the estimate, the
    /// number of compensated directions, then the number of held parameters n_h, their
    /// columns, their covariance (n_h x n_h) and K (n x n_h).
    pub fn state(&self) -> impl Iterator<Item = f64> + '_ {
        let (n, nh) = (self.n, self.n_held);
        block(&self.b, n)
            .chain(block(&self.m, n))
            .chain(block(&self.v, n))
            .chain(block(&self.cov, n))
            .chain(self.c[..n].iter().copied())
            .chain(self.theta_ref[..n].iter().copied())
            .chain(self.theta[..n].iter().copied())
            .chain(std::iter::once(self.compensated_directions as f64))
            .chain(std::iter::once(nh as f64))
            .chain(self.held[..nh].iter().map(|&c| c as f64))
            .chain(block(&self.held_cov, nh))
            .chain((0..nh).flat_map(move |h| (0..n).map(move |i| self.k[(i, h)])))
    }

    /// Number of values [`BiasCompensation::state`] yields.
    pub fn state_len(&self) -> usize {
        let (n, nh) = (self.n, self.n_held);
        4 * n * n + 3 * n + 2 + nh + nh * nh + n * nh
    }

    /// Whether `values` is a state of [`BiasCompensation::state`] for n unknowns of a model
    /// with `n_params` parameters (lengths, held columns, finite values).
    pub fn is_state(n: usize, n_params: usize, values: &[f64]) -> bool {
        let base = 4 * n * n + 3 * n + 1;
        let Some(&nh) = values.get(base) else {
            return false;
        };
        let valid_nh = nh >= 0.0 && nh <= (P - n) as f64 && nh.fract() == 0.0;
        if !valid_nh {
            return false;
        }
        let nh = nh as usize;
        values.len() == base + 1 + nh + nh * nh + n * nh
            && values[base + 1..base + 1 + nh]
                .iter()
                .all(|&c| c >= 0.0 && c < n_params as f64 && c.fract() == 0.0)
            && values.iter().all(|v| v.is_finite())
    }

    /// Restores a state written by [`BiasCompensation::state`] (checked by
    /// [`BiasCompensation::is_state`]): the estimator goes on exactly where it was.
    pub fn restore(&mut self, n: usize, values: &[f64]) {
        self.n = n;
        for m in [
            &mut self.b,
            &mut self.m,
            &mut self.v,
            &mut self.cov,
            &mut self.k,
        ] {
            m.fill(0.0);
        }
        self.held_cov.fill(0.0);
        self.c = [0.0; P];
        self.theta_ref = [0.0; P];
        self.theta = [0.0; P];
        for j in 0..n {
            for i in 0..n {
                self.b[(i, j)] = values[j * n + i];
                self.m[(i, j)] = values[n * n + j * n + i];
                self.v[(i, j)] = values[2 * n * n + j * n + i];
                self.cov[(i, j)] = values[3 * n * n + j * n + i];
            }
        }
        let rest = &values[4 * n * n..];
        self.c[..n].copy_from_slice(&rest[..n]);
        self.theta_ref[..n].copy_from_slice(&rest[n..2 * n]);
        self.theta[..n].copy_from_slice(&rest[2 * n..3 * n]);
        self.compensated_directions = rest[3 * n] as usize;
        let rest = &rest[3 * n + 1..];
        let nh = rest[0] as usize;
        self.n_held = nh;
        for h in 0..nh {
            self.held[h] = rest[1 + h] as usize;
        }
        let rest = &rest[1 + nh..];
        for j in 0..nh {
            for i in 0..nh {
                self.held_cov[(i, j)] = rest[j * nh + i];
            }
        }
        let rest = &rest[nh * nh..];
        for h in 0..nh {
            for i in 0..n {
                self.k[(i, h)] = rest[h * n + i];
            }
        }
    }
}

/// Makes the leading n x n block exactly symmetric (the mean of it and its transpose).
fn symmetrize<const P: usize>(m: &mut SMatrix<f64, P, P>, n: usize) {
    for a in 0..n {
        for b in 0..a {
            let v = 0.5 * (m[(a, b)] + m[(b, a)]);
            m[(a, b)] = v;
            m[(b, a)] = v;
        }
    }
}

/// Inverse of the upper triangular leading n x n block of `s` (non-zero diagonal).
fn upper_inverse<const P: usize>(s: &SMatrix<f64, P, P>, out: &mut SMatrix<f64, P, P>, n: usize) {
    out.fill(0.0);
    for j in 0..n {
        out[(j, j)] = 1.0 / s[(j, j)];
        for i in (0..j).rev() {
            let v: f64 = (i + 1..=j).map(|k| s[(i, k)] * out[(k, j)]).sum();
            out[(i, j)] = -v / s[(i, i)];
        }
    }
}

/// Cyclic Jacobi eigen-decomposition of the symmetric leading n x n block of `a`: on return
/// its diagonal holds the eigenvalues and the columns of `v` the eigenvectors (a = V L V').
/// Each rotation updates only rows and columns p and q (the symmetric form).
fn jacobi_eigen<const P: usize>(a: &mut SMatrix<f64, P, P>, v: &mut SMatrix<f64, P, P>, n: usize) {
    v.fill(0.0);
    for i in 0..n {
        v[(i, i)] = 1.0;
    }
    let (a, v) = (a.as_mut_slice(), v.as_mut_slice());
    for _sweep in 0..JACOBI_SWEEPS {
        // off-diagonal entries below JACOBI_TOLERANCE of the matrix's size are round-off: a
        // sweep that finds none above it is the last
        let size = (0..n)
            .flat_map(|j| (0..n).map(move |i| i + j * P))
            .map(|k| a[k] * a[k])
            .sum::<f64>()
            .sqrt();
        let threshold = JACOBI_TOLERANCE * size;
        let mut rotated = false;
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p + q * P];
                if apq.is_nan() || apq.abs() <= threshold {
                    continue;
                }
                rotated = true;
                let (app, aqq) = (a[p + p * P], a[q + q * P]);
                let h = (aqq - app) / (2.0 * apq);
                let t = if h.abs() > 1e150 {
                    0.5 / h
                } else {
                    h.signum() / (h.abs() + (h * h + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    if k == p || k == q {
                        continue;
                    }
                    let (akp, akq) = (a[k + p * P], a[k + q * P]);
                    let (new_p, new_q) = (c * akp - s * akq, s * akp + c * akq);
                    a[k + p * P] = new_p;
                    a[p + k * P] = new_p;
                    a[k + q * P] = new_q;
                    a[q + k * P] = new_q;
                }
                a[p + p * P] = app - t * apq;
                a[q + q * P] = aqq + t * apq;
                a[p + q * P] = 0.0;
                a[q + p * P] = 0.0;
                for k in 0..n {
                    let (vkp, vkq) = (v[k + p * P], v[k + q * P]);
                    v[k + p * P] = c * vkp - s * vkq;
                    v[k + q * P] = s * vkp + c * vkq;
                }
            }
        }
        if !rotated {
            break;
        }
    }
}

/// The leading n x n block of m, column by column.
fn block<const P: usize>(m: &SMatrix<f64, P, P>, n: usize) -> impl Iterator<Item = f64> + '_ {
    (0..n).flat_map(move |j| (0..n).map(move |i| m[(i, j)]))
}

/// Column j of a column-major fixed matrix (leading n entries).
#[inline]
fn col<const P: usize>(m: &[f64], j: usize, n: usize) -> &[f64] {
    &m[j * P..j * P + n]
}

/// out = a b (leading n x n blocks): each column of out a combination of a's columns.
fn mul_nn<const P: usize>(
    a: &SMatrix<f64, P, P>,
    b: &SMatrix<f64, P, P>,
    out: &mut SMatrix<f64, P, P>,
    n: usize,
) {
    let (a, b, o) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    for j in 0..n {
        let oc = &mut o[j * P..j * P + n];
        oc.fill(0.0);
        for (k, &bkj) in col::<P>(b, j, n).iter().enumerate() {
            for (o, &x) in oc.iter_mut().zip(col::<P>(a, k, n)) {
                *o += bkj * x;
            }
        }
    }
}

/// out = a' b: dot products of columns.
fn mul_tn<const P: usize>(
    a: &SMatrix<f64, P, P>,
    b: &SMatrix<f64, P, P>,
    out: &mut SMatrix<f64, P, P>,
    n: usize,
) {
    let (a, b) = (a.as_slice(), b.as_slice());
    for j in 0..n {
        let bc = col::<P>(b, j, n);
        for i in 0..n {
            out[(i, j)] = col::<P>(a, i, n).iter().zip(bc).map(|(x, y)| x * y).sum();
        }
    }
}

/// out = a b': a sum of outer products of columns.
fn mul_nt<const P: usize>(
    a: &SMatrix<f64, P, P>,
    b: &SMatrix<f64, P, P>,
    out: &mut SMatrix<f64, P, P>,
    n: usize,
) {
    let (a, b, o) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    for j in 0..n {
        let oc = &mut o[j * P..j * P + n];
        oc.fill(0.0);
        for k in 0..n {
            let bjk = b[j + k * P];
            for (o, &x) in oc.iter_mut().zip(col::<P>(a, k, n)) {
                *o += bjk * x;
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use shared_types::{ModelFile, ParamId};
    use std::path::Path;

    type RowMatrix = SMatrix<f64, MAX_DOF, MAX_DOF>;

    const ROBOT: &str = r#"
name = "two-link"
[[bodies]]
name = "base"
mass = 400.0
izz = 300.0
com = [0.05, -0.02]
joint = [0.6, 0.2]
[[bodies]]
name = "link1"
mass = 15.0
izz = 2.0
com = [0.8, 0.05]
joint = [1.6, 0.0]
[[bodies]]
name = "link2"
mass = 40.0
izz = 6.0
com = [0.7, -0.1]
[estimator]
estimate = ["base.izz", "link1.mass", "link2.mass", "link2.izz"]
p0 = 1.0e6
forgetting = 1.0
[estimator.noise]
q = 2.0e-3
dq = 3.0e-3
ddq = 2.0e-3
"#;

    /// Deterministic standard normal draws (LCG + Box-Muller).
    pub(crate) struct Normal(pub(crate) u64);
    impl Normal {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        pub(crate) fn next(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    fn setup() -> (ModelFile, Geometry, Sample, [f64; MAX_PARAMS]) {
        let model = ModelFile::parse(ROBOT, Path::new("two-link.toml")).unwrap();
        let g = model.robot.geometry();
        let mut s = Sample::zeroed(2);
        s.q[..5].copy_from_slice(&[0.3, -0.2, 0.4, 0.7, -1.1]);
        s.dq[..5].copy_from_slice(&[0.02, -0.01, 0.05, 0.4, -0.3]);
        s.ddq[..5].copy_from_slice(&[0.01, 0.02, -0.03, 0.2, 0.15]);
        let mut theta = [0.0; MAX_PARAMS];
        model.robot.theta(&mut theta);
        (model, g, s, theta)
    }

    /// The row covariance R against the Monte-Carlo covariance of the equation error
    /// `Y(z) theta - Y(z + n) theta` of the regressor itself (20 000 noise draws on every
    /// coordinate; x and y drop out).
    #[test]
    fn row_covariance_matches_the_monte_carlo_equation_error() {
        let (model, g, s, theta) = setup();
        let noise = model.estimator.noise.unwrap();
        let split = KnownUnknownSplit::new(&model.estimator.estimate);
        let mut eq = EquationNoise::new(&noise);
        assert!(eq.linearize(&g, &s, &theta, &split, &Covariance::zeros()));
        let r = eq.row_covariance();

        let (n_dof, draws) = (g.n_dof(), 20_000);
        let mut reg = Regressor::new();
        reg.build(&g, &s);
        let mut f0 = [0.0; MAX_DOF];
        reg.generalized_forces(&theta, &mut f0);
        let mut rng = Normal(7);
        let mut cov = RowMatrix::zeros();
        let mut f = [0.0; MAX_DOF];
        for _ in 0..draws {
            let mut m = s;
            for d in 0..n_dof {
                m.q[d] += noise.q * rng.next();
                m.dq[d] += noise.dq * rng.next();
                m.ddq[d] += noise.ddq * rng.next();
            }
            reg.build(&g, &m);
            reg.generalized_forces(&theta, &mut f);
            for a in 0..n_dof {
                for b in 0..n_dof {
                    cov[(a, b)] += (f[a] - f0[a]) * (f[b] - f0[b]) / draws as f64;
                }
            }
        }
        for a in 0..n_dof {
            // the variance of a variance estimate from 20 000 draws is 2 / 20 000: 1 %
            let ratio = r[(a, a)] / cov[(a, a)];
            assert!((ratio - 1.0).abs() < 0.04, "R[{a},{a}] / MC = {ratio}");
            for b in 0..a {
                let (rc, mc) = (
                    r[(a, b)] / (r[(a, a)] * r[(b, b)]).sqrt(),
                    cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt(),
                );
                assert!(
                    (rc - mc).abs() < 0.03,
                    "correlation [{a},{b}]: {rc} vs {mc}"
                );
            }
        }
        // the acceleration noise through the mass matrix dominates, but is not all of it
        let mut accel_only = EquationNoise::new(&NoiseConfig {
            q: 1e-12,
            dq: 1e-12,
            ..noise
        });
        assert!(accel_only.linearize(&g, &s, &theta, &split, &Covariance::zeros()));
        let share = accel_only.row_covariance()[(2, 2)] / r[(2, 2)];
        assert!(share > 0.5 && share < 0.999, "{share}");
    }

    /// The unknowns' uncertainty H enters R as sum_j sigma_j^2 D_ju H D_ju': with H = h e_k e_k'
    /// (one unknown uncertain) that is h sum_j sigma_j^2 (column k of D_j)(...)', checked
    /// against R at theta_k +- sqrt(h) (R is quadratic in theta: the mean of the two is R(theta)
    /// plus exactly that term, up to the second-order curvature part, ~1e-8 here, which the
    /// expectation leaves out).
    #[test]
    fn uncertain_unknowns_widen_the_row_covariance_by_their_expectation() {
        let (model, g, s, theta) = setup();
        let noise = model.estimator.noise.unwrap();
        let split = KnownUnknownSplit::new(&model.estimator.estimate);
        let k = 2; // link2.mass
        let col = ParamId::from_index(split.unknown()[k]).index();
        let h = 25.0;
        let mut uncertainty = Covariance::zeros();
        uncertainty[(k, k)] = h;
        let mut eq = EquationNoise::new(&noise);
        let zero = Covariance::zeros();
        assert!(eq.linearize(&g, &s, &theta, &split, &uncertainty));
        let widened = eq.row_covariance();
        let mut mean = RowMatrix::zeros();
        for sign in [-1.0, 1.0] {
            let mut t = theta;
            t[col] += sign * h.sqrt();
            assert!(eq.linearize(&g, &s, &t, &split, &zero));
            mean += eq.row_covariance() * 0.5;
        }
        for a in 0..g.n_dof() {
            for b in 0..g.n_dof() {
                let tol = 1e-6 * mean[(a, a)].max(mean[(b, b)]);
                assert!(
                    (widened[(a, b)] - mean[(a, b)]).abs() < tol,
                    "[{a},{b}] {} vs {}",
                    widened[(a, b)],
                    mean[(a, b)]
                );
            }
        }
    }

    #[test]
    fn jacobi_eigen_decomposes_a_symmetric_matrix() {
        let n = 7;
        let mut rng = Normal(3);
        let mut x = Covariance::zeros();
        for i in 0..n {
            for j in 0..n {
                x[(i, j)] = rng.next();
            }
        }
        let mut a = Covariance::zeros();
        mul_nt(&x, &x, &mut a, n);
        a[(2, 3)] += 0.5;
        a[(3, 2)] += 0.5;
        let original = a;
        let mut v = Covariance::zeros();
        jacobi_eigen(&mut a, &mut v, n);
        for i in 0..n {
            for j in 0..n {
                let vlv: f64 = (0..n).map(|k| v[(i, k)] * a[(k, k)] * v[(j, k)]).sum();
                assert!((vlv - original[(i, j)]).abs() < 1e-12, "[{i},{j}]");
                let vv: f64 = (0..n).map(|k| v[(k, i)] * v[(k, j)]).sum();
                assert!((vv - f64::from(u8::from(i == j))).abs() < 1e-13);
                if i != j {
                    assert!(a[(i, j)].abs() < 1e-12);
                }
            }
        }
    }
}
