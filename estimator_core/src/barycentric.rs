//! Barycentric parameters and the reported IPs (`shared_types::params`).
//!
//! The equations of motion are linear in, per body, the mass m, the first moment
//! h = m (c - r) about a body-fixed reference point r and the izz about r (Atkeson, An &
//! Hollerbach 1986); the paper's eq. 26 is the special case r = c (CoM known, h = 0). The
//! estimator's theta holds this form with r the CoM in use ([`shared_types::Geometry::com`]);
//! what is reported is the mass, the CoM `c = r + h / m` and the izz about the CoM
//! `izz_c = izz_r - |h|^2 / m` (parallel axes), with sigmas mapped through the Jacobian of
//! that map. A body is physically consistent when m > 0 and izz_c > 0, i.e. in barycentric form
//! `m > 0` and `m izz_r - |h|^2 > 0` (the planar pseudo-inertia is positive definite).

use shared_types::{BodyParam, ParamId};

/// The four theta columns of body k: mass, izz about r, h_x, h_y.
#[inline]
pub fn columns(body: usize) -> [usize; 4] {
    [
        ParamId::new(body, BodyParam::Mass).index(),
        ParamId::new(body, BodyParam::Izz).index(),
        ParamId::new(body, BodyParam::ComX).index(),
        ParamId::new(body, BodyParam::ComY).index(),
    ]
}

/// Body k's barycentric parameters (m, izz_r, h_x, h_y) from theta.
#[inline]
pub fn body_params(theta: &[f64], body: usize) -> [f64; 4] {
    columns(body).map(|c| theta[c])
}

/// The reported value of `id` (mass, izz about the CoM, CoM coordinate) from theta and the
/// reference point `r` of its body.
pub fn reported_value(theta: &[f64], r: [f64; 2], id: ParamId) -> f64 {
    let [m, izz_r, hx, hy] = body_params(theta, id.body);
    match id.param {
        BodyParam::Mass => m,
        BodyParam::Izz => izz_r - (hx * hx + hy * hy) / m,
        BodyParam::ComX => r[0] + hx / m,
        BodyParam::ComY => r[1] + hy / m,
    }
}

/// Gradient of [`reported_value`] with respect to the body's (m, izz_r, h_x, h_y).
pub fn reported_gradient(theta: &[f64], id: ParamId) -> [f64; 4] {
    let [m, _, hx, hy] = body_params(theta, id.body);
    match id.param {
        BodyParam::Mass => [1.0, 0.0, 0.0, 0.0],
        BodyParam::Izz => [
            (hx * hx + hy * hy) / (m * m),
            1.0,
            -2.0 * hx / m,
            -2.0 * hy / m,
        ],
        BodyParam::ComX => [-hx / (m * m), 0.0, 1.0 / m, 0.0],
        BodyParam::ComY => [-hy / (m * m), 0.0, 0.0, 1.0 / m],
    }
}

/// Body k is physically consistent: m > 0 and `m izz_r - |h|^2 > 0` (izz about the CoM > 0).
pub fn is_consistent(theta: &[f64], body: usize) -> bool {
    let [m, izz_r, hx, hy] = body_params(theta, body);
    m > 0.0 && izz_r > 0.0 && m * izz_r - (hx * hx + hy * hy) > 0.0
}

/// Moves body k's reference point to its CoM: `r <- r + h / m`, `h <- 0`, `izz_r <- izz_c`.
/// The parameters describe the same body; afterwards they are the paper's (m, izz_c).
pub fn recentre(theta: &mut [f64], r: &mut [f64; 2], body: usize) {
    let c = [
        reported_value(theta, *r, ParamId::new(body, BodyParam::ComX)),
        reported_value(theta, *r, ParamId::new(body, BodyParam::ComY)),
    ];
    let izz_c = reported_value(theta, *r, ParamId::new(body, BodyParam::Izz));
    let [_, izz, hx, hy] = columns(body);
    if c.iter().all(|v| v.is_finite()) && izz_c.is_finite() {
        *r = c;
        theta[izz] = izz_c;
        theta[hx] = 0.0;
        theta[hy] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::MAX_PARAMS;

    fn body(m: f64, c: [f64; 2], izz_c: f64, r: [f64; 2]) -> [f64; MAX_PARAMS] {
        let mut theta = [0.0; MAX_PARAMS];
        let [cm, ci, cx, cy] = columns(1);
        let d = [c[0] - r[0], c[1] - r[1]];
        theta[cm] = m;
        theta[cx] = m * d[0];
        theta[cy] = m * d[1];
        theta[ci] = izz_c + m * (d[0] * d[0] + d[1] * d[1]);
        theta
    }

    #[test]
    fn reported_values_invert_the_parallel_axis_map() {
        let (r, c) = ([1.0, 0.0], [2.5, 0.8]);
        let theta = body(3822.45, c, 8700.0, r);
        let value = |p| reported_value(&theta, r, ParamId::new(1, p));
        assert!((value(BodyParam::Mass) - 3822.45).abs() < 1e-9);
        assert!((value(BodyParam::ComX) - 2.5).abs() < 1e-12);
        assert!((value(BodyParam::ComY) - 0.8).abs() < 1e-12);
        assert!((value(BodyParam::Izz) - 8700.0).abs() < 1e-8);
    }

    #[test]
    fn gradients_equal_finite_differences() {
        let r = [1.0, 0.0];
        let theta = body(934.45, [2.5, 0.8], 435.0, r);
        let cols = columns(1);
        for p in BodyParam::ALL {
            let id = ParamId::new(1, p);
            let g = reported_gradient(&theta, id);
            for (a, &col) in cols.iter().enumerate() {
                let h = 1e-6 * theta[col].abs().max(1.0);
                let (mut tp, mut tm) = (theta, theta);
                tp[col] += h;
                tm[col] -= h;
                let fd = (reported_value(&tp, r, id) - reported_value(&tm, r, id)) / (2.0 * h);
                assert!(
                    (g[a] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{p:?} / column {a}: {} vs {fd}",
                    g[a]
                );
            }
        }
    }

    #[test]
    fn consistency_is_a_positive_izz_about_the_com() {
        let r = [0.0, 0.0];
        assert!(is_consistent(&body(10.0, [1.0, 0.5], 0.1, r), 1));
        assert!(!is_consistent(&body(10.0, [1.0, 0.5], -0.1, r), 1));
        assert!(!is_consistent(&body(-10.0, [1.0, 0.5], 0.1, r), 1));
        // izz about r positive, but less than the parallel-axis term m |c - r|^2
        let mut theta = body(10.0, [1.0, 0.5], 1.0, r);
        theta[columns(1)[1]] = 10.0;
        assert!(theta[columns(1)[1]] > 0.0 && !is_consistent(&theta, 1));
    }

    #[test]
    fn recentring_keeps_the_body() {
        let mut r = [1.0, 0.0];
        let mut theta = body(22.45, [2.5, 0.8], 3.75, r);
        recentre(&mut theta, &mut r, 1);
        assert!((r[0] - 2.5).abs() < 1e-12 && (r[1] - 0.8).abs() < 1e-12);
        let [m, izz, hx, hy] = body_params(&theta, 1);
        assert_eq!((hx, hy), (0.0, 0.0));
        assert!((m - 22.45).abs() < 1e-12 && (izz - 3.75).abs() < 1e-9);
    }
}
