//! Square-root information accumulation for least squares (the numerically sound form of
//! `F = sum S' R^-1 S`, NOISE.md section 1): an upper-triangular `R` and right-hand side `d` with
//! `||A z - b||^2 = ||R z - d||^2 + chi2`, updated one whitened row at a time by Givens
//! rotations (orthogonal: the information is never formed, its condition number is never
//! squared). The covariance `(A'A)^-1 = R^-1 R^-T`; for the trailing block of unknowns it is
//! that of the block's own triangle (a nuisance block in front is marginalised exactly).

use crate::dynamics::MAX_STATE;
use nalgebra::SMatrix;
use shared_types::MAX_PARAMS;

/// Largest number of unknowns: an initial state plus every parameter.
pub const MAX_Z: usize = MAX_STATE + MAX_PARAMS;

/// `R` (n x n upper triangle) and `d`, at most `Z` unknowns (fixed maximum size).
#[derive(Debug, Clone)]
pub struct SqrtInfoN<const Z: usize> {
    n: usize,
    r: SMatrix<f64, Z, Z>,
    d: [f64; Z],
    chi2: f64,
    rows: usize,
}

/// The planar accumulator (a planar start state and every planar parameter).
pub type SqrtInfo = SqrtInfoN<MAX_Z>;

impl<const Z: usize> SqrtInfoN<Z> {
    pub fn new(n: usize) -> Self {
        SqrtInfoN {
            n,
            r: SMatrix::zeros(),
            d: [0.0; Z],
            chi2: 0.0,
            rows: 0,
        }
    }

    /// Empties it for `n` unknowns (no information).
    pub fn reset(&mut self, n: usize) {
        self.n = n;
        self.r.fill(0.0);
        self.d = [0.0; Z];
        self.chi2 = 0.0;
        self.rows = 0;
    }

    pub fn n(&self) -> usize {
        self.n
    }

    /// Whitened rows taken in so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The part of `||A z - b||^2` no `z` can remove (the residual at the least-squares solution).
    pub fn chi2(&self) -> f64 {
        self.chi2
    }

    pub fn r(&self, i: usize, j: usize) -> f64 {
        self.r[(i, j)]
    }

    pub fn d(&self, i: usize) -> f64 {
        self.d[i]
    }

    /// Adds the row `a z = b` (already whitened: unit noise), `a` of length `n`.
    pub fn add_row(&mut self, a: &[f64], b: f64) {
        let n = self.n;
        let mut row = [0.0; Z];
        row[..n].copy_from_slice(&a[..n]);
        let mut rhs = b;
        for i in 0..n {
            let x = row[i];
            if x == 0.0 {
                continue;
            }
            let rii = self.r[(i, i)];
            let rho = rii.hypot(x);
            let (c, s) = (rii / rho, x / rho);
            self.r[(i, i)] = rho;
            row[i] = 0.0;
            for j in i + 1..n {
                let (rij, xj) = (self.r[(i, j)], row[j]);
                self.r[(i, j)] = c * rij + s * xj;
                row[j] = c * xj - s * rij;
            }
            let di = self.d[i];
            self.d[i] = c * di + s * rhs;
            rhs = c * rhs - s * di;
        }
        self.chi2 += rhs * rhs;
        self.rows += 1;
    }

    /// Adds the `m` rows `A z = b` at once (already whitened), `A` column-major in `a` (entry
    /// `(k, j)` at `a[j * stride + k]`, columns `j < n`), `b` in `b[..m]`; both are overwritten
    /// (workspace). One Householder reflection per column of `R` eliminates the block's column
    /// (`[R; A]` and `[d; b]` reflected, `R`'s diagonal kept non-negative): the triangle of `m`
    /// calls of [`SqrtInfoN::add_row`] up to rounding, with one square root per column instead
    /// of one per row and column; what is left of `b` is the rows' part of `chi2`.
    pub fn add_rows(&mut self, a: &mut [f64], stride: usize, m: usize, b: &mut [f64]) {
        let n = self.n;
        let b = &mut b[..m];
        for i in 0..n {
            let (head, tail) = a.split_at_mut((i + 1) * stride);
            let v = &mut head[i * stride..i * stride + m];
            let sigma = dot(v, v);
            if sigma == 0.0 {
                continue;
            }
            // x = [r_ii; v] -> [|x|; 0]: the reflection I - beta u u' with u = [1; v / u0]
            let rii = self.r[(i, i)];
            let norm = (rii * rii + sigma).sqrt();
            let u0 = if rii <= 0.0 {
                rii - norm
            } else {
                -sigma / (rii + norm)
            };
            let beta = 2.0 * u0 * u0 / (sigma + u0 * u0);
            let inv = 1.0 / u0;
            for x in v.iter_mut() {
                *x *= inv;
            }
            self.r[(i, i)] = norm;
            for j in i + 1..n {
                let col = &mut tail[(j - i - 1) * stride..(j - i - 1) * stride + m];
                let rij = self.r[(i, j)];
                let w = beta * (rij + dot(v, col));
                self.r[(i, j)] = rij - w;
                for (c, &u) in col.iter_mut().zip(v.iter()) {
                    *c -= w * u;
                }
            }
            let di = self.d[i];
            let w = beta * (di + dot(v, b));
            self.d[i] = di - w;
            for (c, &u) in b.iter_mut().zip(v.iter()) {
                *c -= w * u;
            }
        }
        self.chi2 += dot(b, b);
        self.rows += m;
    }

    /// Adds every row of another accumulator over the same unknowns (its `R z = d`) and its chi2.
    pub fn absorb(&mut self, other: &Self) {
        let mut row = [0.0; Z];
        for i in 0..other.n {
            row[..other.n].fill(0.0);
            for j in i..other.n {
                row[j] = other.r[(i, j)];
            }
            self.add_row(&row, other.d[i]);
            self.rows -= 1;
        }
        self.chi2 += other.chi2;
        self.rows += other.rows;
    }

    /// The least-squares solution `R z = d`; false when `R` is singular (some unknown carries
    /// no information yet).
    pub fn solve(&self, z: &mut [f64]) -> bool {
        let n = self.n;
        for i in (0..n).rev() {
            let rii = self.r[(i, i)];
            if rii == 0.0 || !rii.is_finite() {
                return false;
            }
            let mut s = self.d[i];
            for j in i + 1..n {
                s -= self.r[(i, j)] * z[j];
            }
            z[i] = s / rii;
        }
        z[..n].iter().all(|v| v.is_finite())
    }

    /// 1-sigma (square roots of the covariance diagonal) of the unknowns `from..n`, marginal
    /// over the unknowns in front of them; infinite where the information is singular.
    pub fn trailing_sigmas(&self, from: usize, out: &mut [f64]) {
        let n = self.n;
        let p = n - from;
        // inverse of the trailing triangle T (p x p) by columns: T X = I, X upper triangular
        let mut x = SMatrix::<f64, Z, Z>::zeros();
        let mut singular = false;
        'cols: for c in 0..p {
            for i in (0..=c).rev() {
                let rii = self.r[(from + i, from + i)];
                if rii == 0.0 || !rii.is_finite() {
                    singular = true;
                    break 'cols;
                }
                let mut s = if i == c { 1.0 } else { 0.0 };
                for j in i + 1..=c {
                    s -= self.r[(from + i, from + j)] * x[(j, c)];
                }
                x[(i, c)] = s / rii;
            }
        }
        for i in 0..p {
            out[i] = if singular {
                f64::INFINITY
            } else {
                (i..p).map(|c| x[(i, c)] * x[(i, c)]).sum::<f64>().sqrt()
            };
        }
    }

    /// The covariance of the unknowns `from..n` (marginal over those in front), into the
    /// leading `(n - from)` block of `out`; false (out undefined) when the information is
    /// singular.
    pub fn trailing_covariance(
        &self,
        from: usize,
        out: &mut SMatrix<f64, MAX_PARAMS, MAX_PARAMS>,
    ) -> bool {
        let p = self.n - from;
        if p > MAX_PARAMS {
            return false;
        }
        // T^-1 (upper triangular) in `out`, then out = T^-1 T^-T
        out.fill(0.0);
        for c in 0..p {
            for i in (0..=c).rev() {
                let rii = self.r[(from + i, from + i)];
                if rii == 0.0 || !rii.is_finite() {
                    return false;
                }
                let mut s = if i == c { 1.0 } else { 0.0 };
                for j in i + 1..=c {
                    s -= self.r[(from + i, from + j)] * out[(j, c)];
                }
                out[(i, c)] = s / rii;
            }
        }
        for i in 0..p {
            for j in 0..=i {
                // rows i, j of X = T^-1: sum over columns c >= max(i, j)
                let v: f64 = (i..p).map(|c| out[(i, c)] * out[(j, c)]).sum();
                out[(j, i)] = v;
            }
        }
        // the lower triangle still holds zeros of X (below the diagonal): mirror
        for i in 0..p {
            for j in 0..i {
                out[(i, j)] = out[(j, i)];
            }
        }
        out.iter().all(|v| v.is_finite())
    }

    /// Row `i` of the trailing block of `R` (columns `from..n`) and its `d`, for moving the
    /// marginal information of those unknowns into another accumulator.
    pub fn trailing_row(&self, from: usize, i: usize, out: &mut [f64]) -> f64 {
        for j in from..self.n {
            out[j - from] = self.r[(i, j)];
        }
        self.d[i]
    }
}

/// `x' y` over the shorter, in four independent sums (they vectorise; a fold would not).
#[inline]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let m = x.len().min(y.len());
    let (x, y) = (&x[..m], &y[..m]);
    let mut s = [0.0; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for l in 0..4 {
            s[l] += a[l] * b[l];
        }
    }
    let mut t = (s[0] + s[1]) + (s[2] + s[3]);
    for (a, b) in xr.iter().zip(yr) {
        t += a * b;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fixed, ill-conditioned design: columns scaled over 8 orders of magnitude.
    fn design() -> Vec<([f64; 4], f64)> {
        let scale = [1.0, 1e-4, 1e3, 1e-5];
        (0..40)
            .map(|k| {
                let t = k as f64 * 0.37;
                let a = [
                    t.sin(),
                    (2.0 * t).cos() + 0.3,
                    t.cos() * t.sin(),
                    1.0 / (1.0 + t),
                ];
                let mut row = [0.0; 4];
                for j in 0..4 {
                    row[j] = a[j] * scale[j];
                }
                (row, (0.7 * t).sin())
            })
            .collect()
    }

    #[test]
    fn solution_and_covariance_equal_normal_equations() {
        let rows = design();
        let mut s = SqrtInfo::new(4);
        for (a, b) in &rows {
            s.add_row(a, *b);
        }
        let mut ata = nalgebra::Matrix4::<f64>::zeros();
        let mut atb = nalgebra::Vector4::<f64>::zeros();
        for (a, b) in &rows {
            let v = nalgebra::Vector4::from_column_slice(a);
            ata += v * v.transpose();
            atb += v * *b;
        }
        let cov = ata.try_inverse().unwrap();
        let z_ne = cov * atb;
        let mut z = [0.0; 4];
        assert!(s.solve(&mut z));
        for j in 0..4 {
            assert!(
                (z[j] - z_ne[j]).abs() < 1e-6 * z_ne[j].abs(),
                "{j}: {} {}",
                z[j],
                z_ne[j]
            );
        }
        let rss: f64 = rows
            .iter()
            .map(|(a, b)| {
                let r = b - (0..4).map(|j| a[j] * z[j]).sum::<f64>();
                r * r
            })
            .sum();
        assert!((s.chi2() - rss).abs() < 1e-9 * rss);
        // marginal sigmas of the last two (the first two are nuisance)
        let mut sig = [0.0; 2];
        s.trailing_sigmas(2, &mut sig);
        for i in 0..2 {
            let want = cov[(2 + i, 2 + i)].sqrt();
            assert!(
                (sig[i] - want).abs() < 1e-6 * want,
                "{i}: {} {want}",
                sig[i]
            );
        }
        // the marginal covariance block of the last three, off-diagonal terms included
        let mut block = SMatrix::<f64, MAX_PARAMS, MAX_PARAMS>::zeros();
        assert!(s.trailing_covariance(1, &mut block));
        for i in 0..3 {
            for j in 0..3 {
                let want = cov[(1 + i, 1 + j)];
                let scale = (cov[(1 + i, 1 + i)] * cov[(1 + j, 1 + j)]).sqrt();
                assert!(
                    (block[(i, j)] - want).abs() < 1e-6 * scale,
                    "({i}, {j}): {} {want}",
                    block[(i, j)]
                );
            }
        }
    }

    #[test]
    fn absorbing_equals_adding_the_rows() {
        let rows = design();
        let (mut all, mut a, mut b) = (SqrtInfo::new(4), SqrtInfo::new(4), SqrtInfo::new(4));
        for (k, (row, rhs)) in rows.iter().enumerate() {
            all.add_row(row, *rhs);
            if k < 15 {
                a.add_row(row, *rhs)
            } else {
                b.add_row(row, *rhs)
            }
        }
        a.absorb(&b);
        let (mut za, mut zall) = ([0.0; 4], [0.0; 4]);
        assert!(a.solve(&mut za) && all.solve(&mut zall));
        for j in 0..4 {
            assert!((za[j] - zall[j]).abs() < 1e-8 * zall[j].abs());
        }
        assert!((a.chi2() - all.chi2()).abs() < 1e-9 * all.chi2());
        assert_eq!(a.rows(), all.rows());
    }

    /// A block of rows by Householder reflections is the triangle of the rows one by one (up to
    /// rounding), from no information (R = 0: the first block has fewer rows than unknowns) and
    /// on top of it, with zero columns skipped; the same chi2 and row count.
    #[test]
    fn a_block_of_rows_equals_the_rows_one_by_one() {
        const STRIDE: usize = 8;
        let rows = design();
        let (mut one, mut block) = (SqrtInfo::new(5), SqrtInfo::new(5));
        for chunk in [&rows[..3], &rows[3..10], &rows[10..11], &rows[11..]] {
            for part in chunk.chunks(STRIDE) {
                let mut a = [0.0; STRIDE * 5];
                let mut b = [0.0; STRIDE];
                for (k, (row, rhs)) in part.iter().enumerate() {
                    // the fifth unknown is never informed: its column stays zero
                    let mut full = [0.0; 5];
                    full[..4].copy_from_slice(row);
                    one.add_row(&full, *rhs);
                    for (j, &v) in full.iter().enumerate() {
                        a[j * STRIDE + k] = v;
                    }
                    b[k] = *rhs;
                }
                block.add_rows(&mut a, STRIDE, part.len(), &mut b);
            }
        }
        assert_eq!(block.rows(), one.rows());
        for i in 0..5 {
            for j in 0..5 {
                let scale = one.r(j, j).abs().max(one.r(i, i).abs()).max(1e-300);
                assert!(
                    (block.r(i, j) - one.r(i, j)).abs() <= 1e-12 * scale,
                    "R({i}, {j}): {} {}",
                    block.r(i, j),
                    one.r(i, j)
                );
            }
            assert!((block.d(i) - one.d(i)).abs() <= 1e-12 * one.d(i).abs().max(1.0));
        }
        assert!((block.chi2() - one.chi2()).abs() < 1e-10 * one.chi2());
        assert_eq!(block.r(4, 4), 0.0);
    }

    #[test]
    fn no_information_is_singular() {
        let mut s = SqrtInfo::new(3);
        s.add_row(&[1.0, 0.0, 0.0], 1.0);
        let mut z = [0.0; 3];
        assert!(!s.solve(&mut z));
        let mut sig = [0.0; 2];
        s.trailing_sigmas(1, &mut sig);
        assert!(sig.iter().all(|v| v.is_infinite()));
    }
}
