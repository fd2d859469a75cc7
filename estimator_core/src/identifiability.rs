//! Which parameter combinations the data can determine.
//!
//! **Structural** (no motion identifies them): the Recursive Parameter Nullspace Algorithm of
//! Wensing, Niemeyer & Slotine ("Observability in Inertial Parameter Identification", 2017),
//! specialised to the planar free-floating chain. Every body moves in the full plane (the base
//! is free), so the only motion-invariant change across revolute joint k is a point mass at the
//! joint itself: it moves identically as part of body k - 1 (at `joint_{k-1}` in its frame) or
//! of body k (at its frame origin). In the barycentric parameters about the reference points r
//! (`barycentric`), a point mass e at body-frame point p is `(m, izz_r, h) = e (1, |p - r|^2,
//! p - r)`, so the null direction of joint k is
//! `N_k = point(body k, origin) - point(body k-1, joint_{k-1})`, one per joint: the regressor
//! has rank `4 (n + 1) - n` over all motions (checked in the tests, not assumed). A set of
//! unknowns is structurally unidentifiable when some combination `N a` vanishes on every known
//! parameter: `N_U a` is then a direction of the unknowns that no data can fix. With the CoMs
//! known this needs special geometry; with the CoMs of two adjacent bodies unknown it always
//! happens.
//!
//! **Excitation** (not yet, or no longer, informed by the data): online, from the information
//! the estimator holds and its noise, two tests per reported parameter (`Estimator::
//! not_excited_mask`, `estimate_flags::NOT_EXCITED`):
//!
//! 1. *Information*: with forgetting the prior is forgotten like the data, so the information
//!    held is `P^-1 = P_prior^-1 + J`, `P_prior = diag(min(P0_jj lambda^-N, windup cap))` the
//!    covariance with no data since the reset (`Rls::prior_variance`; `P0 = p0 I`, or scaled
//!    to the body's size for an unknown CoM, `Estimator` `prior_scales_for`) and `J` the
//!    data's. Scaled by the prior, `P_prior^1/2 P^-1 P_prior^1/2 = I + P_prior^1/2 J
//!    P_prior^1/2`: a combination (unit direction v in these coordinates) whose scaled
//!    information is at most `1 / NOT_EXCITED_SHARE` = 2 is informed no more by the data than
//!    by the prior ([`unexcited_combinations`]: the smallest singular values of the scaled
//!    information). Per reported value `g' theta` (g its gradient) the prior's share of its
//!    variance, `(P g)' P_prior^-1 (P g) / (g' P g)` ([`prior_share`], from
//!    `P = P P_prior^-1 P + P J P`), is 1 when nothing informs it and also when it only
//!    enters an unexcited combination (a structurally unidentifiable direction, or a motion
//!    that leaves it out), whatever its units; it tends to 0 once the data dominate. At or
//!    above [`NOT_EXCITED_SHARE`] it is not excited. (This replaced `P_jj / p0`, which
//!    ignored that the prior is forgotten too: in the paper's Fig. 2 runs the data held on the
//!    base carry 1e3 times the forgotten prior's information and the noise-free estimates
//!    are exact, yet `P_jj` stayed above p0 / 2 for base.mass and base.izz to the end.)
//! 2. *Noise*: its 1-sigma (the published sigma: from `[estimator.noise]`, else from the
//!    residuals) relative to its scale, |value| for a mass or izz and the body's size
//!    `max(|joint|, |CoM reference|)` for a CoM coordinate, is above [`NOT_DETERMINED_SIGMA`]:
//!    the data inform it, but not above the noise.
//!
//! Its residual-based sigma can be ~0 (exact data at rest: 0 = 0), so an unexcited estimate is
//! reported with the flag and never as converged. Directions no motion identifies are refused
//! up front (above); directions the motion leaves unexcited keep their prior variance (with
//! forgetting it grows, up to the windup cap), so every parameter they involve stays flagged.

use nalgebra::{DMatrix, SMatrix};
use shared_types::{BodyParam, Geometry, ParamId, RobotModel};

/// The prior's share of a parameter's variance at or above which it is not excited: the data
/// held carry less information on it than the (forgotten) prior.
pub const NOT_EXCITED_SHARE: f64 = 0.5;

/// Relative 1-sigma above which a parameter the data inform is still not determined by them
/// (the noise dominates): 10 %.
pub const NOT_DETERMINED_SIGMA: f64 = 0.1;

/// The prior's share of the variance of the combination `g' theta` of the unknowns, `g` as
/// (unknown index, coefficient) pairs: `(P g)' P_prior^-1 (P g) / (g' P g)` with `P` the
/// covariance of the unknowns (leading `n` x `n` block) and `prior_variance` the diagonal of
/// `P_prior`, what they would have with no data (`Rls::prior_variance`). In [0, 1] up to
/// rounding (the windup cap makes the prior only approximately diagonal); NaN for a
/// non-finite P.
pub fn prior_share<const N: usize>(
    p: &SMatrix<f64, N, N>,
    n: usize,
    prior_variance: &[f64],
    g: &[(usize, f64)],
) -> f64 {
    let mut pg2 = 0.0;
    let mut gpg = 0.0;
    for k in 0..n {
        let pg: f64 = g.iter().map(|&(j, a)| p[(k, j)] * a).sum();
        pg2 += pg * pg / prior_variance[k];
        if let Some(&(_, a)) = g.iter().find(|&&(j, _)| j == k) {
            gpg += a * pg;
        }
    }
    if gpg > 0.0 {
        pg2 / gpg
    } else if gpg == 0.0 && pg2 == 0.0 {
        // a zero combination (or zero variance) carries no prior
        0.0
    } else {
        f64::NAN
    }
}

/// A combination of the unknowns that the data inform no more than the prior: unit direction
/// (over the unknowns, each scaled by its prior sigma) and the prior's share of its variance,
/// the reciprocal of the scaled information (an eigenvalue of `P_prior^-1/2 P P_prior^-1/2`).
#[derive(Debug, Clone, PartialEq)]
pub struct UnexcitedCombination {
    pub prior_share: f64,
    pub direction: Vec<f64>,
}

/// The combinations of the `n` unknowns whose prior share is at least [`NOT_EXCITED_SHARE`],
/// least informed first: the eigenvectors of `P_prior^-1/2 P P_prior^-1/2` with eigenvalue at
/// least 0.5, i.e. the
/// smallest singular values (<= 2) of the information scaled by the prior's. Allocates: for
/// reports and tests, not the tick path.
pub fn unexcited_combinations<const N: usize>(
    p: &SMatrix<f64, N, N>,
    n: usize,
    prior_variance: &[f64],
) -> Vec<UnexcitedCombination> {
    let scaled = DMatrix::from_fn(n, n, |i, j| {
        p[(i, j)] / (prior_variance[i] * prior_variance[j]).sqrt()
    });
    let eig = scaled.symmetric_eigen();
    let mut out: Vec<UnexcitedCombination> = eig
        .eigenvalues
        .iter()
        .enumerate()
        .filter(|(_, &e)| e.is_nan() || e >= NOT_EXCITED_SHARE)
        .map(|(i, &e)| UnexcitedCombination {
            prior_share: e,
            direction: eig.eigenvectors.column(i).iter().copied().collect(),
        })
        .collect();
    out.sort_by(|a, b| b.prior_share.total_cmp(&a.prior_share));
    out
}

/// The structural null directions of the full parameter vector (theta, regressor column order,
/// barycentric about the reference points `g.com`), one per joint.
pub fn null_directions(g: &Geometry) -> Vec<Vec<f64>> {
    let n_params = g.n_bodies() * shared_types::PARAMS_PER_BODY;
    (1..=g.n_links)
        .map(|k| {
            let mut v = vec![0.0; n_params];
            add_point_mass(&mut v, k, [0.0, 0.0], g.com[k], 1.0);
            add_point_mass(&mut v, k - 1, g.joint[k - 1], g.com[k - 1], -1.0);
            v
        })
        .collect()
}

/// Adds `e` times the barycentric parameters of a unit point mass at body-frame point `p` of
/// `body` (reference point `r`).
fn add_point_mass(v: &mut [f64], body: usize, p: [f64; 2], r: [f64; 2], e: f64) {
    let d = [p[0] - r[0], p[1] - r[1]];
    v[ParamId::new(body, BodyParam::Mass).index()] += e;
    v[ParamId::new(body, BodyParam::Izz).index()] += e * (d[0] * d[0] + d[1] * d[1]);
    v[ParamId::new(body, BodyParam::ComX).index()] += e * d[0];
    v[ParamId::new(body, BodyParam::ComY).index()] += e * d[1];
}

/// A direction of the unknowns that no motion identifies: (column, coefficient) pairs,
/// normalised to a largest coefficient of 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Unidentifiable {
    pub direction: Vec<(usize, f64)>,
}

impl Unidentifiable {
    /// The combination in words: `+1 link1.mass -1 base.mass -0.85 base.mass*(com_x - guess)
    /// ...`, the
    /// barycentric quantities named as in `shared_types::params` (first moment `m (c - r)` and
    /// izz about the reference point r, the CoM guess).
    pub fn describe(&self, robot: &RobotModel) -> String {
        let terms: Vec<String> = self
            .direction
            .iter()
            .map(|&(c, a)| {
                let id = ParamId::from_index(c);
                let body = &robot.bodies[id.body].name;
                let q = match id.param {
                    BodyParam::Mass => format!("{body}.mass"),
                    BodyParam::Izz => format!("{body}.izz (about its CoM guess)"),
                    BodyParam::ComX => format!("{body}.mass*(com_x - guess)"),
                    BodyParam::ComY => format!("{body}.mass*(com_y - guess)"),
                };
                format!("{a:+.4} {q}")
            })
            .collect();
        terms.join(" ")
    }
}

/// The structurally unidentifiable directions of the unknown columns `unknown` (theta
/// columns) for the geometry `g`: an orthonormal basis of `{N_U a : N_K a = 0}`, empty when
/// every unknown is identifiable from a rich enough motion.
pub fn unidentifiable(g: &Geometry, unknown: &[usize]) -> Vec<Unidentifiable> {
    let nulls = null_directions(g);
    let n = nulls.len();
    if n == 0 {
        return Vec::new();
    }
    let n_params = nulls[0].len();
    let known: Vec<usize> = (0..n_params).filter(|c| !unknown.contains(c)).collect();
    // combinations a with N_K a = 0: the null space of N_K (columns scaled to unit length)
    let scale: Vec<f64> = nulls
        .iter()
        .map(|v| v.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect();
    let nk = DMatrix::from_fn(known.len().max(1), n, |i, j| {
        known.get(i).map_or(0.0, |&c| nulls[j][c] / scale[j])
    });
    let gram = nk.transpose() * &nk;
    let eig = gram.symmetric_eigen();
    let mut out = Vec::new();
    for (i, &lambda) in eig.eigenvalues.iter().enumerate() {
        if lambda.abs() > 1e-20 {
            continue;
        }
        let a = eig.eigenvectors.column(i);
        let mut dir: Vec<(usize, f64)> = unknown
            .iter()
            .map(|&c| {
                (
                    c,
                    (0..n).map(|j| nulls[j][c] / scale[j] * a[j]).sum::<f64>(),
                )
            })
            .collect();
        let biggest = dir.iter().fold(0.0f64, |m, (_, x)| m.max(x.abs()));
        if biggest <= 0.0 {
            continue;
        }
        dir.retain(|(_, x)| x.abs() > 1e-9 * biggest);
        for (_, x) in &mut dir {
            *x /= biggest;
        }
        out.push(Unidentifiable { direction: dir });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::regressor::Regressor;
    use shared_types::{Sample, BASE_DOF, MAX_BODIES};

    fn robot(n_links: usize, seed: u64) -> Geometry {
        let mut rng = seed;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut g = Geometry {
            n_links,
            com: [[0.0; 2]; MAX_BODIES],
            joint: [[0.0; 2]; MAX_BODIES],
        };
        for k in 0..=n_links {
            g.com[k] = [next(), 0.5 * next()];
            g.joint[k] = [1.5 + 0.5 * next(), 0.3 * next()];
        }
        g
    }

    /// Regressor rows over many random states, stacked.
    fn stacked(g: &Geometry) -> DMatrix<f64> {
        stacked_n(g, 40)
    }

    /// Regressor rows over `rows` random states, stacked.
    fn stacked_n(g: &Geometry, rows: usize) -> DMatrix<f64> {
        let n_dof = BASE_DOF + g.n_links;
        let n_params = g.n_bodies() * shared_types::PARAMS_PER_BODY;
        let mut y = DMatrix::zeros(rows * n_dof, n_params);
        let mut reg = Regressor::new();
        let mut x = 0.37f64;
        for r in 0..rows {
            let mut s = Sample::zeroed(g.n_links);
            for i in 0..n_dof {
                x = (x * 997.0 + 0.123).fract();
                s.q[i] = 6.0 * x - 3.0;
                x = (x * 991.0 + 0.457).fract();
                s.dq[i] = 2.0 * x - 1.0;
                x = (x * 983.0 + 0.789).fract();
                s.ddq[i] = 2.0 * x - 1.0;
            }
            reg.build(g, &s);
            for d in 0..n_dof {
                for c in 0..n_params {
                    y[(r * n_dof + d, c)] = reg.y[(d, c)];
                }
            }
        }
        y
    }

    #[test]
    fn null_directions_are_the_whole_null_space_of_the_regressor() {
        for n_links in [1, 2, 4, 8] {
            let g = robot(n_links, n_links as u64);
            let y = stacked(&g);
            let scale = y.amax();
            for (k, v) in null_directions(&g).iter().enumerate() {
                let yv = &y * DMatrix::from_column_slice(v.len(), 1, v);
                assert!(
                    yv.amax() < 1e-10 * scale,
                    "joint {}: |Y N| = {:e}",
                    k + 1,
                    yv.amax()
                );
            }
            // the regressor over rich motion has rank 4 (n + 1) - n: nothing else is lost
            let sv = y.singular_values();
            let rank = sv.iter().filter(|&&s| s > 1e-9 * sv[0]).count();
            assert_eq!(rank, 3 * n_links + 4, "{n_links} links");
        }
    }

    /// RLS over `states` random states on the unknowns `unknown` of `g`, exact data of a
    /// random true robot: (P of the unknowns, prior variance).
    fn informed(
        g: &Geometry,
        unknown: &[usize],
        lambda: f64,
        states: usize,
    ) -> (crate::rls::Covariance, f64) {
        let y = stacked_n(g, states);
        let n_dof = BASE_DOF + g.n_links;
        let truth: Vec<f64> = (0..y.ncols()).map(|c| 1.0 + 0.1 * c as f64).collect();
        let mut rls = crate::rls::Rls::new(&vec![0.5; unknown.len()], 1e6, lambda);
        for s in 0..states {
            let mut y_u = crate::regressor::RegressorMatrix::zeros();
            let mut rhs = [0.0; shared_types::MAX_DOF];
            for d in 0..n_dof {
                let row = s * n_dof + d;
                for (j, &c) in unknown.iter().enumerate() {
                    y_u[(d, j)] = y[(row, c)];
                }
                rhs[d] = (0..y.ncols()).map(|c| y[(row, c)] * truth[c]).sum();
                for c in (0..y.ncols()).filter(|c| !unknown.contains(c)) {
                    rhs[d] -= y[(row, c)] * truth[c];
                }
            }
            rls.update(&y_u, &rhs, n_dof);
        }
        (rls.covariance(), rls.prior_variance(0))
    }

    /// The online excitation test against the closed form: with two adjacent bodies entirely
    /// unknown (a point mass at their joint belongs to either), the one combination the data
    /// leave to the prior is the closed-form null direction, and every parameter it involves
    /// is flagged; the paper's set (masses and izz, CoMs known) on the same motion has no such
    /// combination and no parameter flagged.
    #[test]
    fn the_unidentifiable_combination_is_flagged_online_and_an_identifiable_set_is_not() {
        let g = robot(4, 9);
        let pair: Vec<usize> = (3..5)
            .flat_map(|k| BodyParam::ALL.map(|p| ParamId::new(k, p).index()))
            .collect();
        let closed = &unidentifiable(&g, &pair)[0];
        let norm = closed
            .direction
            .iter()
            .map(|(_, a)| a * a)
            .sum::<f64>()
            .sqrt();
        for lambda in [1.0, 0.99] {
            let (p, pv) = informed(&g, &pair, lambda, 600);
            let combos = unexcited_combinations(&p, pair.len(), &vec![pv; pair.len()]);
            assert_eq!(combos.len(), 1, "lambda {lambda}: {combos:?}");
            assert!(combos[0].prior_share > 0.99, "{combos:?}");
            if lambda == 1.0 {
                // no forgetting, no windup cap: exactly the closed-form direction
                let dot: f64 = closed
                    .direction
                    .iter()
                    .map(|&(c, a)| {
                        a / norm * combos[0].direction[pair.iter().position(|&u| u == c).unwrap()]
                    })
                    .sum();
                assert!((dot.abs() - 1.0).abs() < 1e-6, "{dot}");
            }
            for (j, &c) in pair.iter().enumerate() {
                let share = prior_share(&p, pair.len(), &vec![pv; pair.len()], &[(j, 1.0)]);
                let involved = closed.direction.iter().any(|&(d, _)| d == c);
                assert_eq!(share >= NOT_EXCITED_SHARE, involved, "column {c}: {share}");
            }
        }
        let paper: Vec<usize> = (0..g.n_bodies())
            .flat_map(|k| [BodyParam::Mass, BodyParam::Izz].map(|p| ParamId::new(k, p).index()))
            .collect();
        for lambda in [1.0, 0.99] {
            let (p, pv) = informed(&g, &paper, lambda, 600);
            assert!(unexcited_combinations(&p, paper.len(), &vec![pv; paper.len()]).is_empty());
            for j in 0..paper.len() {
                let share = prior_share(&p, paper.len(), &vec![pv; paper.len()], &[(j, 1.0)]);
                assert!(share < 1e-3, "column {}: {share}", paper[j]);
            }
        }
    }

    #[test]
    fn all_com_unknown_is_unidentifiable_and_the_paper_sets_are_not() {
        let g = robot(4, 9);
        let all: Vec<usize> = (0..g.n_bodies() * 4).collect();
        assert_eq!(unidentifiable(&g, &all).len(), 4);
        // masses and izz of every body, CoMs known: identifiable
        let paper: Vec<usize> = (0..g.n_bodies())
            .flat_map(|k| [BodyParam::Mass, BodyParam::Izz].map(|p| ParamId::new(k, p).index()))
            .collect();
        assert!(unidentifiable(&g, &paper).is_empty());
        // the outmost body's CoM with its mass and izz, and the base: identifiable
        let post: Vec<usize> = [
            ParamId::new(0, BodyParam::Mass),
            ParamId::new(0, BodyParam::Izz),
            ParamId::new(4, BodyParam::Mass),
            ParamId::new(4, BodyParam::Izz),
            ParamId::new(4, BodyParam::ComX),
            ParamId::new(4, BodyParam::ComY),
        ]
        .map(|id| id.index())
        .to_vec();
        assert!(unidentifiable(&g, &post).is_empty());
        // two adjacent bodies with everything unknown: the point mass at their joint
        let pair: Vec<usize> = (3..5)
            .flat_map(|k| BodyParam::ALL.map(|p| ParamId::new(k, p).index()))
            .collect();
        let u = unidentifiable(&g, &pair);
        assert_eq!(u.len(), 1);
        let mass = |k| {
            u[0].direction
                .iter()
                .find(|(c, _)| *c == ParamId::new(k, BodyParam::Mass).index())
                .map(|&(_, a)| a)
                .unwrap()
        };
        assert!((mass(3) + mass(4)).abs() < 1e-12, "{:?}", u[0]);
    }
}
