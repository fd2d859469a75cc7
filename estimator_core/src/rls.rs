//! Recursive Least Squares with a forgetting factor (paper section 4):
//!
//! ```text
//! K = P Y' (lambda I + Y P Y')^-1
//! theta += K (rhs - Y theta)
//! P = (P - K Y P) / lambda
//! ```
//!
//! Implemented without any matrix inverse: with `P~ = P / lambda` the update is the
//! unit-weight RLS update from `P~`, which is exactly the sequence of scalar updates over
//! the rows of Y.
//!
//! P is kept in Bierman's U-D factorization, `P = U D U'` (U unit upper triangular, D
//! diagonal), and each scalar update is Bierman's (1977) factor update. The plain covariance
//! update `P -= (P y)(P y)' / s` cancels digits when P is ill-conditioned: on the paper's Case I
//! (condition number of Y_u ~1e4, p0 = 1e6) it leaves relative errors of ~2e-5 where the batch
//! least-squares solution of the same data is exact to 1e-13. In U-D form P is symmetric
//! positive definite by construction (all D_j > 0), and the estimates reach ~1e-10.
//!
//! Covariance windup guard: with forgetting and poor excitation, `P / lambda` grows without
//! bound in the directions no data informs, and the next noisy sample then throws the
//! estimates about. After the inflation, every variance P_ii is therefore capped at
//! [`WINDUP_CAP_FACTOR`] times that of the first inflated prior, `1e3 p0 / lambda`, by the
//! congruence `P <- S P S`, `S_ii = min(1, sqrt(cap / P_ii))` (in factors:
//! `U_ij <- U_ij S_i / S_j`, `D_j <- D_j S_j^2`): P stays positive definite, informed
//! directions keep forgetting at lambda, uninformed ones stop growing. The factor is not 1:
//! a well-excited direction can legitimately keep a variance above p0 (the base IPs of the
//! paper's Case I, whose data carry less information than the prior); capping those at
//! `p0 / lambda` acted as a pseudo-prior renewed every step, which left a 2e-5 error floor in
//! Case I and held the heavy-debris post-capture run 0.2-0.4% off (docs/RESULTS.md).

use nalgebra::SMatrix;
use shared_types::{MAX_DOF, MAX_PARAMS};

pub type Covariance = SMatrix<f64, MAX_PARAMS, MAX_PARAMS>;

/// The planar estimator's RLS: up to `MAX_PARAMS` unknowns, `MAX_DOF` equations per sample.
pub type Rls = RlsN<MAX_PARAMS, MAX_DOF>;

/// Windup guard: no variance exceeds this multiple of the first inflated prior `p0 / lambda`.
pub const WINDUP_CAP_FACTOR: f64 = 1.0e3;

/// RLS state over the unknown IPs (leading `n` entries / block are in use), for at most `P`
/// unknowns and `R` equations per update (the spatial estimator uses its own sizes).
#[derive(Debug, Clone)]
pub struct RlsN<const P: usize, const R: usize> {
    n: usize,
    theta: [f64; P],
    /// unit upper triangular factor of P (strict upper part in use; the diagonal is 1)
    u: SMatrix<f64, P, P>,
    /// diagonal factor of P
    d: [f64; P],
    forgetting: f64,
    /// windup guard: bound on every variance P_ii, 1e3 p0 / lambda
    variance_cap: f64,
    p0: f64,
    /// the variance a parameter of unit prior scale would have with no data since the last
    /// reset: `p0 lambda^-N` after N updates (the prior, forgotten like the data), bounded
    /// by `cap / min(prior_scale)`
    prior_variance: f64,
    /// P0 = p0 diag(prior_scale) (1 unless set by [`RlsN::scale_prior`])
    prior_scale: [f64; P],
    /// theta before the update in progress, restored if the update breaks down
    theta_before: [f64; P],
    covariance_resets: u64,
    scale: [f64; P],
    // Bierman scratch: f = U' y, v = D f, b = unscaled gain
    f: [f64; P],
    v: [f64; P],
    b: [f64; P],
    /// forgetting-weighted mean square of the a-posteriori residual per equation
    residual_variance: f64,
    weight: f64,
}

/// A borrowed view of the RLS state for checkpoints.
pub struct RlsState<'a> {
    pub theta: &'a [f64],
    /// the whole fixed-size U factor, column-major with `stride` rows
    pub u: &'a [f64],
    pub stride: usize,
    pub d: &'a [f64],
    pub residual_variance: f64,
    pub weight: f64,
}

/// What one update saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RlsUpdate {
    /// Norm of the a-priori prediction error `rhs - Y theta` before the update.
    pub innovation_norm: f64,
    /// Norm of the a-posteriori residual after the update.
    pub residual_norm: f64,
    /// The factorization broke down (a D_j not positive, or a non-finite value): the update
    /// was abandoned, theta kept, and P reset to p0 I.
    pub covariance_reset: bool,
}

impl<const P: usize, const R: usize> RlsN<P, R> {
    /// P0 = p0 * I (paper: "initial covariance"), theta0 the initial guesses.
    pub fn new(theta0: &[f64], p0: f64, forgetting: f64) -> Self {
        let mut rls = RlsN {
            n: 0,
            theta: [0.0; P],
            u: SMatrix::<f64, P, P>::identity(),
            d: [0.0; P],
            forgetting,
            variance_cap: 0.0,
            p0,
            prior_variance: p0,
            prior_scale: [1.0; P],
            theta_before: [0.0; P],
            covariance_resets: 0,
            scale: [1.0; P],
            f: [0.0; P],
            v: [0.0; P],
            b: [0.0; P],
            residual_variance: 0.0,
            weight: 0.0,
        };
        rls.reset(theta0, p0);
        rls
    }

    /// Restarts from new guesses with P = p0 * I (e.g. at capture).
    pub fn reset(&mut self, theta0: &[f64], p0: f64) {
        self.n = theta0.len();
        self.theta = [0.0; P];
        self.theta[..self.n].copy_from_slice(theta0);
        self.prior_scale = [1.0; P];
        self.reset_covariance(p0);
        self.variance_cap = WINDUP_CAP_FACTOR * p0 / self.forgetting;
        self.p0 = p0;
        self.residual_variance = 0.0;
        self.weight = 0.0;
    }

    fn reset_covariance(&mut self, p0: f64) {
        self.u = SMatrix::<f64, P, P>::identity();
        self.d = [0.0; P];
        for j in 0..self.n {
            self.d[j] = p0 * self.prior_scale[j];
        }
        self.prior_variance = p0;
    }

    /// Right after [`RlsN::reset`]: P0 = p0 diag(scale) instead of p0 I (a prior scaled to
    /// the parameters' units, e.g. `identifiability` for an unknown CoM). Also the covariance
    /// a numerical breakdown resets to.
    pub fn scale_prior(&mut self, scale: &[f64]) {
        self.prior_scale[..self.n].copy_from_slice(&scale[..self.n]);
        self.reset_covariance(self.p0);
    }

    /// The prior scale of unknown j (P0_jj / p0).
    pub fn prior_scale(&self, j: usize) -> f64 {
        self.prior_scale[j]
    }

    /// The largest growth of the unit-scale prior variance: past it every scaled prior
    /// variance is at the windup cap.
    fn growth_cap(&self) -> f64 {
        let least = self.prior_scale[..self.n]
            .iter()
            .fold(1.0f64, |m, &s| m.min(s));
        self.variance_cap / least
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.n]
    }

    /// The forgetting factor lambda.
    pub fn forgetting(&self) -> f64 {
        self.forgetting
    }

    /// The initial variance p0 (P0 = p0 I, and the value P is reset to).
    pub fn p0(&self) -> f64 {
        self.p0
    }

    /// The variance unknown j would have if no data had come in since P was last set to P0:
    /// `min(P0_jj lambda^-N, cap)` after N updates (the windup cap bounds it like P).
    pub fn prior_variance(&self, j: usize) -> f64 {
        (self.prior_variance * self.prior_scale[j]).min(self.variance_cap)
    }

    /// The factors of `P = U D U'`: U unit upper triangular (strict upper part of the leading
    /// n x n block in use), D's diagonal.
    pub fn factors(&self) -> (&SMatrix<f64, P, P>, &[f64]) {
        (&self.u, &self.d[..self.n])
    }

    /// P = U D U' (leading n x n block; zero elsewhere).
    pub fn covariance(&self) -> SMatrix<f64, P, P> {
        let mut p = SMatrix::<f64, P, P>::zeros();
        self.covariance_into(&mut p);
        p
    }

    /// Writes P = U D U' into the leading n x n block of `p` (the rest untouched):
    /// `P_ij = sum_{k >= max(i, j)} (U_ik D_k) U_jk`, accumulated column by column of U (k
    /// ascending, the same sums in the same order as [`RlsN::covariance_entry`], so the same
    /// bits), on the column-major storage without bounds checks in the inner loop.
    pub fn covariance_into(&self, p: &mut SMatrix<f64, P, P>) {
        let n = self.n;
        let u = self.u.as_slice();
        let out = p.as_mut_slice();
        for j in 0..n {
            out[j * P..j * P + n].fill(0.0);
        }
        let mut a = [0.0; P];
        for k in 0..n {
            let d = self.d[k];
            // column k of U: U_ik for i < k, 1 on the diagonal
            let col = &u[k * P..k * P + k];
            for (ai, &uik) in a.iter_mut().zip(col) {
                *ai = uik * d;
            }
            a[k] = d;
            for j in 0..=k {
                let ujk = if j == k { 1.0 } else { col[j] };
                let out_j = &mut out[j * P..j * P + j + 1];
                for (o, &ai) in out_j.iter_mut().zip(&a[..=j]) {
                    *o += ai * ujk;
                }
            }
        }
        for j in 0..n {
            for i in 0..j {
                out[i * P + j] = out[j * P + i];
            }
        }
    }

    /// Entry P_ij = sum_{k >= max(i, j)} U_ik D_k U_jk of the covariance factor.
    pub fn covariance_entry(&self, i: usize, j: usize) -> f64 {
        let (i, j) = (i.min(j), i.max(j));
        (j..self.n)
            .map(|k| self.u_at(i, k) * self.d[k] * self.u_at(j, k))
            .sum()
    }

    /// Covariance of estimates i and j: `P_ij sigma_e^2` (see [`Rls::sigma`]).
    pub fn scaled_covariance(&self, i: usize, j: usize) -> f64 {
        self.covariance_entry(i, j) * self.residual_variance
    }

    /// Variance P_ii = sum_{k >= i} U_ik^2 D_k.
    #[inline]
    pub fn variance(&self, i: usize) -> f64 {
        self.d[i]
            + (i + 1..self.n)
                .map(|k| self.u[(i, k)] * self.u[(i, k)] * self.d[k])
                .sum::<f64>()
    }

    #[inline]
    fn u_at(&self, i: usize, k: usize) -> f64 {
        if i == k {
            1.0
        } else {
            self.u[(i, k)]
        }
    }

    /// How often a numerical breakdown forced P back to p0 I.
    pub fn covariance_resets(&self) -> u64 {
        self.covariance_resets
    }

    /// Whether P is positive definite: with U unit triangular, exactly when every D_j > 0.
    pub fn is_positive_definite(&self) -> bool {
        let n = self.n;
        (0..n).all(|j| self.d[j] > 0.0 && self.d[j].is_finite())
            && (0..n).all(|j| (0..j).all(|i| self.u[(i, j)].is_finite()))
    }

    /// Standard deviation of estimate i: sqrt(P_ii * sigma_e^2), with sigma_e^2 the
    /// forgetting-weighted residual variance per equation.
    pub fn sigma(&self, i: usize) -> f64 {
        (self.variance(i).max(0.0) * self.residual_variance).sqrt()
    }

    /// One RLS step with the `rows` equations `y_u[r, ..n] theta = rhs[r]`.
    pub fn update(&mut self, y_u: &SMatrix<f64, R, P>, rhs: &[f64], rows: usize) -> RlsUpdate {
        let n = self.n;
        self.forget();
        let innovation2 = self.residual2(y_u, rhs, rows);
        self.theta_before[..n].copy_from_slice(&self.theta[..n]);
        let mut healthy = true;
        for (r, &target) in rhs.iter().enumerate().take(rows) {
            if !self.bierman_row(y_u, r, target) {
                healthy = false;
                break;
            }
        }
        healthy =
            healthy && self.is_positive_definite() && self.theta().iter().all(|t| t.is_finite());
        if !healthy {
            self.theta[..n].copy_from_slice(&self.theta_before[..n]);
            self.reset_covariance(self.p0);
            self.covariance_resets += 1;
        }
        let residual2 = self.residual2(y_u, rhs, rows);
        let kept = self.forgetting * self.weight;
        self.weight = kept + rows as f64;
        self.residual_variance = (self.residual_variance * kept + residual2) / self.weight;
        RlsUpdate {
            innovation_norm: innovation2.sqrt(),
            residual_norm: residual2.sqrt(),
            covariance_reset: !healthy,
        }
    }

    /// P <- P / lambda, then the windup cap (congruence on the factors).
    fn forget(&mut self) {
        let n = self.n;
        let inv_lambda = 1.0 / self.forgetting;
        for j in 0..n {
            self.d[j] *= inv_lambda;
        }
        self.prior_variance = (self.prior_variance * inv_lambda).min(self.growth_cap());
        let mut capped = false;
        for i in 0..n {
            let v = self.variance(i);
            self.scale[i] = if v > self.variance_cap {
                capped = true;
                (self.variance_cap / v).sqrt()
            } else {
                1.0
            };
        }
        if capped {
            for j in 0..n {
                let sj = self.scale[j];
                self.d[j] *= sj * sj;
                for i in 0..j {
                    self.u[(i, j)] *= self.scale[i] / sj;
                }
            }
        }
    }

    /// Bierman's scalar update for row r of `y_u` with unit measurement variance. Returns
    /// false on numerical breakdown.
    fn bierman_row(&mut self, y_u: &SMatrix<f64, R, P>, r: usize, target: f64) -> bool {
        let n = self.n;
        // f = U' y, v = D f
        for j in 0..n {
            let mut fj = y_u[(r, j)];
            for i in 0..j {
                fj += self.u[(i, j)] * y_u[(r, i)];
            }
            self.f[j] = fj;
            self.v[j] = self.d[j] * fj;
        }
        // the a-priori error of this row given the rows already taken in
        let e: f64 = target - (0..n).map(|j| y_u[(r, j)] * self.theta[j]).sum::<f64>();
        let mut alpha = 1.0 + self.v[0] * self.f[0];
        self.d[0] /= alpha;
        self.b[0] = self.v[0];
        for j in 1..n {
            let beta = alpha;
            alpha += self.v[j] * self.f[j];
            let lambda_j = -self.f[j] / beta;
            self.d[j] *= beta / alpha;
            self.b[j] = self.v[j];
            for i in 0..j {
                let u_old = self.u[(i, j)];
                self.u[(i, j)] = u_old + self.b[i] * lambda_j;
                self.b[i] += u_old * self.v[j];
            }
        }
        // alpha = 1 + y' P y >= 1 for a positive semi-definite P
        if !(alpha >= 1.0 && alpha.is_finite()) {
            return false;
        }
        let gain = e / alpha;
        for i in 0..n {
            self.theta[i] += self.b[i] * gain;
        }
        true
    }

    /// The state a checkpoint must carry: theta, the U-D factors, the residual statistics.
    pub fn state(&self) -> RlsState<'_> {
        RlsState {
            theta: &self.theta[..self.n],
            u: self.u.as_slice(),
            stride: P,
            d: &self.d[..self.n],
            residual_variance: self.residual_variance,
            weight: self.weight,
        }
    }

    /// Restores a state written by [`Rls::state`]: `u` is the n x n block column-major; then
    /// [`RlsN::restore_prior`].
    pub fn restore(
        &mut self,
        theta: &[f64],
        u: &[f64],
        d: &[f64],
        residual_variance: f64,
        weight: f64,
    ) {
        let n = theta.len();
        self.n = n;
        self.theta[..n].copy_from_slice(theta);
        self.u = SMatrix::<f64, P, P>::identity();
        for j in 0..n {
            for i in 0..j {
                self.u[(i, j)] = u[j * n + i];
            }
        }
        self.d = [0.0; P];
        self.d[..n].copy_from_slice(d);
        self.residual_variance = residual_variance;
        self.weight = weight;
    }

    /// After [`RlsN::restore`]: the prior's scale (as given to [`RlsN::scale_prior`]) and its
    /// forgotten variance, which a checkpoint does not carry: it follows from the
    /// forgetting-weighted count, `weight = rows (1 - lambda^N) / (1 - lambda)` after N updates
    /// of `rows` equations (exact unless a numerical breakdown reset P in between, which is
    /// rare and only shifts the excitation flags, never the estimates).
    pub fn restore_prior(&mut self, rows: usize, prior_scale: &[f64]) {
        let (n, weight) = (self.n, self.weight);
        self.prior_scale = [1.0; P];
        self.prior_scale[..n].copy_from_slice(&prior_scale[..n]);
        let lambda = self.forgetting;
        self.prior_variance = if lambda >= 1.0 || rows == 0 {
            self.p0
        } else {
            // lambda^N from the weight; at or below 0 the prior is long forgotten (at the cap)
            let decay = 1.0 - weight * (1.0 - lambda) / rows as f64;
            if decay > 0.0 {
                (self.p0 / decay).min(self.growth_cap())
            } else {
                self.growth_cap()
            }
        };
    }

    /// Sum of squared errors `rhs - Y theta` at the current theta.
    fn residual2(&self, y_u: &SMatrix<f64, R, P>, rhs: &[f64], rows: usize) -> f64 {
        let mut sum = 0.0;
        for (r, &target) in rhs.iter().enumerate().take(rows) {
            let e = target
                - (0..self.n)
                    .map(|j| y_u[(r, j)] * self.theta[j])
                    .sum::<f64>();
            sum += e * e;
        }
        sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::regressor::RegressorMatrix;
    use nalgebra::{DMatrix, DVector};

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// RLS with forgetting against its batch definition: theta_N minimises
    /// sum_i lambda^(N-i) |r_i - Y_i theta|^2 + lambda^N (theta - theta0)' P0^-1 (theta - theta0),
    /// and P_N is the inverse of that quadratic form's Hessian / 2.
    #[test]
    fn recursive_update_equals_weighted_batch_least_squares() {
        let (n, rows, steps, lambda, p0) = (5, 3, 40, 0.95, 10.0);
        let mut rng = Lcg(3);
        let theta0: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let mut rls = Rls::new(&theta0, p0, lambda);
        let mut a = DMatrix::<f64>::identity(n, n) / p0;
        let mut b = DVector::from_column_slice(&theta0) / p0;
        for _ in 0..steps {
            let mut y = RegressorMatrix::zeros();
            let mut rhs = [0.0; shared_types::MAX_DOF];
            for r in 0..rows {
                for j in 0..n {
                    y[(r, j)] = rng.next();
                }
                rhs[r] = 3.0 * rng.next();
            }
            rls.update(&y, &rhs, rows);
            a *= lambda;
            b *= lambda;
            for r in 0..rows {
                let yr = DVector::from_iterator(n, (0..n).map(|j| y[(r, j)]));
                a += &yr * yr.transpose();
                b += &yr * rhs[r];
            }
        }
        let batch = a.clone().lu().solve(&b).unwrap();
        let p_batch = a.try_inverse().unwrap();
        for i in 0..n {
            assert!((rls.theta()[i] - batch[i]).abs() < 1e-10, "theta[{i}]");
            for j in 0..n {
                assert!((rls.covariance()[(i, j)] - p_batch[(i, j)]).abs() < 1e-10);
                assert_eq!(rls.covariance()[(i, j)], rls.covariance()[(j, i)]);
            }
        }
    }

    #[test]
    fn the_covariance_matrix_equals_its_entries_bit_for_bit() {
        let mut rng = Lcg(7);
        let n = 9;
        let theta0: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let mut rls = Rls::new(&theta0, 1e3, 0.98);
        for _ in 0..30 {
            let mut y = RegressorMatrix::zeros();
            let mut rhs = [0.0; shared_types::MAX_DOF];
            for r in 0..4 {
                for j in 0..n {
                    y[(r, j)] = rng.next();
                }
                rhs[r] = rng.next();
            }
            rls.update(&y, &rhs, 4);
        }
        let p = rls.covariance();
        for i in 0..n {
            for j in 0..n {
                assert_eq!(p[(i, j)].to_bits(), rls.covariance_entry(i, j).to_bits());
            }
        }
    }

    #[test]
    fn covariance_stays_bounded_without_excitation_and_estimates_hold() {
        let mut rls = Rls::new(&[1.0, 2.0, 3.0], 1e4, 0.99);
        let mut y = RegressorMatrix::zeros();
        let mut rhs = [0.0; shared_types::MAX_DOF];
        // some information first, then a long hold with nothing to learn from
        y[(0, 0)] = 1.0;
        y[(1, 1)] = 0.5;
        rhs[0] = 1.5;
        rhs[1] = 1.0;
        for _ in 0..100 {
            rls.update(&y, &rhs, 2);
        }
        let informed = rls.theta().to_vec();
        let zero = RegressorMatrix::zeros();
        for _ in 0..60_000 {
            rls.update(&zero, &[0.0; shared_types::MAX_DOF], 2);
        }
        for i in 0..3 {
            let v = rls.covariance()[(i, i)];
            let cap = WINDUP_CAP_FACTOR * 1e4 / 0.99;
            assert!(v > 0.0 && v <= cap * (1.0 + 1e-12), "P[{i},{i}] = {v}");
        }
        assert!(rls.is_positive_definite());
        assert!(rls
            .covariance()
            .fixed_view::<3, 3>(0, 0)
            .cholesky()
            .is_some());
        assert_eq!(rls.theta(), &informed[..]);
        // and it learns again afterwards
        for _ in 0..1000 {
            rls.update(&y, &rhs, 2);
        }
        assert!(
            (rls.theta()[0] - 1.5).abs() < 1e-9 && (rls.theta()[1] - 2.0).abs() < 1e-9,
            "{:?} {informed:?}",
            rls.theta()
        );
    }

    #[test]
    fn indefinite_covariance_is_detected_and_reset_keeping_theta() {
        let mut rls = Rls::new(&[1.0, 2.0], 10.0, 1.0);
        assert!(rls.is_positive_definite());
        rls.d[1] = -40.0; // a corrupted factor: P indefinite
        assert!(!rls.is_positive_definite());
        let mut y = RegressorMatrix::zeros();
        y[(0, 0)] = 1.0;
        y[(0, 1)] = -1.0;
        let u = rls.update(&y, &[5.0; shared_types::MAX_DOF], 1);
        assert!(u.covariance_reset);
        assert_eq!(rls.theta(), &[1.0, 2.0]);
        assert_eq!(rls.covariance_resets(), 1);
        assert!(rls.is_positive_definite());
        assert_eq!(rls.covariance()[(0, 0)], 10.0);
    }

    #[test]
    fn exact_data_is_recovered_and_residual_vanishes() {
        let truth = [2552.0, 7087.0, 22.45, 3.75];
        let mut rls = Rls::new(&[2000.0, 6000.0, 15.0, 2.0], 1e6, 0.99);
        let mut rng = Lcg(11);
        let mut last = RlsUpdate {
            innovation_norm: 0.0,
            residual_norm: 0.0,
            covariance_reset: false,
        };
        for _ in 0..3000 {
            let mut y = RegressorMatrix::zeros();
            let mut rhs = [0.0; shared_types::MAX_DOF];
            for r in 0..7 {
                for j in 0..4 {
                    y[(r, j)] = rng.next() * [1e-3, 1e-3, 1e-1, 1e-1][j];
                }
                rhs[r] = (0..4).map(|j| y[(r, j)] * truth[j]).sum();
            }
            last = rls.update(&y, &rhs, 7);
        }
        for (e, t) in rls.theta().iter().zip(truth) {
            assert!(((e - t) / t).abs() < 1e-9, "{e} vs {t}");
        }
        assert!(last.residual_norm < 1e-9, "{last:?}");
    }
}
