//! The reference differences and error measures of the planar and spatial tangent-Jacobian
//! tests (`tangent_jacobian`, `spatial_tangent_jacobian`): a model's `[Phi | Gamma]` and
//! `[A | B]` against Richardson-extrapolated central differences, next to the replaced
//! central differences.

use estimator_core::output_error::OutputModel;
use estimator_core::spatial::output_error::SpatialOutputModel;
use std::ops::Index;

/// How a column is differenced: the replaced central differences (at the test's replaced
/// step), or the reference, Richardson's extrapolation of central differences at steps `h`
/// and `h / 2` (`h` = 1e-3 rad, rad/s, m, m/s, ln or unit: error O(h^4) ~ 1e-12 and rounding
/// ~ 1e-13, far below either Jacobian's).
#[derive(Clone, Copy, PartialEq)]
pub enum Differences {
    Replaced,
    Reference,
}

/// The first `rows` entries of `df/dh` at 0, differenced as `how` says.
pub fn differenced(
    how: Differences,
    replaced_step: f64,
    rows: usize,
    mut f: impl FnMut(f64) -> Vec<f64>,
) -> Vec<f64> {
    let mut central = |h: f64| {
        let (p, m) = (f(h), f(-h));
        (0..rows)
            .map(|r| (p[r] - m[r]) / (2.0 * h))
            .collect::<Vec<_>>()
    };
    match how {
        Differences::Replaced => central(replaced_step),
        Differences::Reference => {
            let h = 1e-3;
            let (d1, d2) = (central(h), central(0.5 * h));
            (0..rows).map(|r| (4.0 * d2[r] - d1[r]) / 3.0).collect()
        }
    }
}

/// The state columns' units of a model (`nx` columns, each per `x_scale`).
pub trait StateScale {
    fn state_columns(&self) -> usize;
    fn column_scale(&self, c: usize) -> f64;
}

impl StateScale for OutputModel {
    fn state_columns(&self) -> usize {
        self.nx()
    }
    fn column_scale(&self, c: usize) -> f64 {
        self.x_scale(c)
    }
}

impl StateScale for SpatialOutputModel {
    fn state_columns(&self) -> usize {
        self.nx()
    }
    fn column_scale(&self, c: usize) -> f64 {
        self.x_scale(c)
    }
}

/// Entry `(r, c)` of `[left | right]`, `right` starting at column `nx`.
pub fn joined<'a, L, R>(left: &'a L, right: &'a R, nx: usize) -> impl Fn(usize, usize) -> f64 + 'a
where
    L: Index<(usize, usize), Output = f64>,
    R: Index<(usize, usize), Output = f64>,
{
    move |r, c| {
        if c < nx {
            left[(r, c)]
        } else {
            right[(r, c - nx)]
        }
    }
}

/// The worst difference of `got` from `want` (a vector per column) in the fit's units (rows
/// per `row_scale`, state columns per unit of z), relative to the largest such entry of
/// `want`; and the worst over the parameter columns relative to each column's largest entry.
pub fn worst(
    got: impl Fn(usize, usize) -> f64,
    want: &[Vec<f64>],
    row_scale: impl Fn(usize) -> f64,
    m: &impl StateScale,
) -> (f64, f64) {
    let nx = m.state_columns();
    let unit = |r: usize, c: usize, v: f64| {
        let col = if c < nx { m.column_scale(c) } else { 1.0 };
        v * col / row_scale(r)
    };
    let mut biggest: f64 = 0.0;
    for (c, col) in want.iter().enumerate() {
        for (r, &w) in col.iter().enumerate() {
            biggest = biggest.max(unit(r, c, w).abs());
        }
    }
    let (mut whole, mut per_column): (f64, f64) = (0.0, 0.0);
    for (c, col) in want.iter().enumerate() {
        let column = col.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (r, &w) in col.iter().enumerate() {
            let e = (got(r, c) - w).abs();
            whole = whole.max(unit(r, c, e) / biggest);
            if c >= nx {
                per_column = per_column.max(e / column);
            }
        }
    }
    (whole, per_column)
}

/// Worst (whole, per parameter column) errors of `[Phi | Gamma]` and `[A | B]`, each for the
/// model's Jacobian and for the replaced differences: `[[new, replaced]; 2]`.
pub type Errors = [[(f64, f64); 2]; 2];

/// Keeps in `errors` the worse of each entry of `errors` and `found`.
pub fn keep_worst(errors: &mut Errors, found: Errors) {
    for (e, f) in errors.iter_mut().flatten().zip(found.iter().flatten()) {
        *e = (e.0.max(f.0), e.1.max(f.1));
    }
}

/// Asserts the model's Jacobians within `whole` (whole Jacobian, fit units) and `column` (per
/// parameter column) of the reference, and at least as accurate as the replaced differences.
pub fn assert_within_and_no_worse(label: &str, errors: Errors, whole: f64, column: f64) {
    eprintln!(
        "{label}: [phi | gamma], [a | b] (whole, per parameter column) new, replaced: {errors:?}"
    );
    for (what, [new, replaced]) in ["[phi | gamma]", "[a | b]"].iter().zip(errors) {
        assert!(new.0 < whole && new.1 < column, "{label}: {what} {new:?}");
        assert!(
            new.0 <= replaced.0 && new.1 <= replaced.1,
            "{label}: {what} new {new:?}, replaced {replaced:?}"
        );
    }
}

/// The [`Errors`] at one state: the model's `[Phi | Gamma]` (`got_step`, rows per the state's
/// scale) and `[A | B]` (`got_out`, rows per `out_row`), and the `replaced` differences,
/// against the `reference` differences; each of those two is (step, output) Jacobian.
pub fn errors_at(
    m: &impl StateScale,
    (got_step, got_out): (impl Fn(usize, usize) -> f64, impl Fn(usize, usize) -> f64),
    out_row: impl Fn(usize) -> f64 + Copy,
    (want, want_out): &(Vec<Vec<f64>>, Vec<Vec<f64>>),
    (old, old_out): &(Vec<Vec<f64>>, Vec<Vec<f64>>),
) -> Errors {
    let state_row = |r: usize| m.column_scale(r);
    [
        [
            worst(got_step, want, state_row, m),
            worst(|r, c| old[c][r], want, state_row, m),
        ],
        [
            worst(got_out, want_out, out_row, m),
            worst(|r, c| old_out[c][r], want_out, out_row, m),
        ],
    ]
}
