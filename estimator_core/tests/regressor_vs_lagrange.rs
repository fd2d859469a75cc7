//! The regressor (paper eq. 26, written Newton/Kane-style as Jv' a and Jw' alpha) against an
//! independent formulation: the Lagrange equations evaluated by finite differences of the
//! kinetic energy built from CoM positions only,
//! tau = M qdd + Mdot qd - 1/2 d/dq (qd' M qd),  M = sum m J'J + I Jw'Jw,  J = d com / d q.
//! The first-moment columns are checked the same way: built about reference points that are not
//! the CoMs, with the barycentric parameters of the true CoMs, the regressor must give the
//! Lagrange forces of the true robot.

use estimator_core::regressor::Regressor;
use shared_types::{
    BodyParam, Geometry, ParamId, Sample, BASE_DOF, MAX_BODIES, MAX_PARAMS, PARAMS_PER_BODY,
};

/// Deterministic pseudo-random numbers in [-1, 1).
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

fn random_robot(rng: &mut Lcg, n_links: usize) -> (Geometry, Vec<f64>) {
    let mut g = Geometry {
        n_links,
        com: [[0.0; 2]; MAX_BODIES],
        joint: [[0.0; 2]; MAX_BODIES],
    };
    let mut theta = vec![0.0; (n_links + 1) * PARAMS_PER_BODY];
    for k in 0..=n_links {
        g.com[k] = [rng.next() * 1.5, rng.next() * 0.5];
        g.joint[k] = [1.0 + rng.next() * 0.8, rng.next() * 0.3];
        let scale = if k == 0 { 1000.0 } else { 20.0 };
        theta[k * PARAMS_PER_BODY] = scale * (1.5 + rng.next()); // mass
        theta[k * PARAMS_PER_BODY + 1] = scale * 0.3 * (1.5 + rng.next()); // izz
    }
    (g, theta)
}

/// Independent forward kinematics: CoM positions and body angles straight from INTERFACE.md.
fn com_positions(g: &Geometry, q: &[f64]) -> Vec<[f64; 3]> {
    let rot = |a: f64, r: [f64; 2]| {
        [
            a.cos() * r[0] - a.sin() * r[1],
            a.sin() * r[0] + a.cos() * r[1],
        ]
    };
    let mut out = Vec::new();
    let mut origin = [q[0], q[1]];
    let mut angle = q[2];
    for k in 0..=g.n_links {
        if k > 0 {
            angle += q[BASE_DOF + k - 1];
        }
        let c = rot(angle, g.com[k]);
        out.push([origin[0] + c[0], origin[1] + c[1], angle]);
        let j = rot(angle, g.joint[k]);
        origin = [origin[0] + j[0], origin[1] + j[1]];
    }
    out
}

/// Fourth-order central difference of a vector function along direction `dir`.
fn derivative(f: impl Fn(&[f64]) -> Vec<f64>, x: &[f64], dir: &[f64], h: f64) -> Vec<f64> {
    let at = |s: f64| {
        let p: Vec<f64> = x.iter().zip(dir).map(|(a, d)| a + s * d).collect();
        f(&p)
    };
    let (p2, p1, m1, m2) = (at(2.0 * h), at(h), at(-h), at(-2.0 * h));
    (0..p1.len())
        .map(|i| (-p2[i] + 8.0 * p1[i] - 8.0 * m1[i] + m2[i]) / (12.0 * h))
        .collect()
}

fn unit(n: usize, i: usize) -> Vec<f64> {
    let mut e = vec![0.0; n];
    e[i] = 1.0;
    e
}

/// M(q) flattened row-major, from finite-difference Jacobians of the CoM positions.
fn mass_matrix(g: &Geometry, theta: &[f64], q: &[f64]) -> Vec<f64> {
    let n = q.len();
    let cols: Vec<Vec<f64>> = (0..n)
        .map(|j| {
            derivative(
                |p| com_positions(g, p).into_iter().flatten().collect(),
                q,
                &unit(n, j),
                1e-3,
            )
        })
        .collect();
    let mut m = vec![0.0; n * n];
    for k in 0..=g.n_links {
        let (mass, izz) = (theta[k * PARAMS_PER_BODY], theta[k * PARAMS_PER_BODY + 1]);
        for i in 0..n {
            for j in 0..n {
                let (ji, jj) = (&cols[i][3 * k..3 * k + 3], &cols[j][3 * k..3 * k + 3]);
                m[i * n + j] += mass * (ji[0] * jj[0] + ji[1] * jj[1]) + izz * ji[2] * jj[2];
            }
        }
    }
    m
}

fn lagrange_forces(g: &Geometry, theta: &[f64], q: &[f64], dq: &[f64], ddq: &[f64]) -> Vec<f64> {
    let n = q.len();
    let m = mass_matrix(g, theta, q);
    let m_dot = derivative(|p| mass_matrix(g, theta, p), q, dq, 3e-3);
    let quad = |mm: &[f64]| -> f64 {
        (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| dq[i] * mm[i * n + j] * dq[j])
            .sum()
    };
    (0..n)
        .map(|i| {
            let grad = derivative(
                |p| vec![quad(&mass_matrix(g, theta, p))],
                q,
                &unit(n, i),
                3e-3,
            )[0];
            (0..n)
                .map(|j| m[i * n + j] * ddq[j] + m_dot[i * n + j] * dq[j])
                .sum::<f64>()
                - 0.5 * grad
        })
        .collect()
}

/// The regressor about the reference points of `reference` (first moments h = m (c - r),
/// izz about r) against the Lagrange forces of the robot `g` with masses and izz (about the
/// CoM) of `theta`.
fn check_against_lagrange(
    rng: &mut Lcg,
    g: &Geometry,
    reference: &Geometry,
    theta: &[f64],
    what: &str,
) {
    let n_links = g.n_links;
    let n = BASE_DOF + n_links;
    let mut s = Sample::zeroed(n_links);
    for i in 0..n {
        s.q[i] = 2.0 * rng.next();
        s.dq[i] = 0.5 * rng.next();
        s.ddq[i] = 0.3 * rng.next();
    }
    let mut reg = Regressor::new();
    reg.build(reference, &s);
    let mut barycentric = [0.0; MAX_PARAMS];
    for k in 0..=n_links {
        let m = theta[ParamId::new(k, BodyParam::Mass).index()];
        let izz = theta[ParamId::new(k, BodyParam::Izz).index()];
        let d = [
            g.com[k][0] - reference.com[k][0],
            g.com[k][1] - reference.com[k][1],
        ];
        barycentric[ParamId::new(k, BodyParam::Mass).index()] = m;
        barycentric[ParamId::new(k, BodyParam::ComX).index()] = m * d[0];
        barycentric[ParamId::new(k, BodyParam::ComY).index()] = m * d[1];
        barycentric[ParamId::new(k, BodyParam::Izz).index()] =
            izz + m * (d[0] * d[0] + d[1] * d[1]);
    }
    let mut tau = [0.0; shared_types::MAX_DOF];
    reg.generalized_forces(&barycentric, &mut tau);
    let expected = lagrange_forces(g, theta, &s.q[..n], &s.dq[..n], &s.ddq[..n]);
    let scale = expected.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..n {
        let err = (tau[i] - expected[i]).abs() / scale;
        assert!(
            err < 1e-7,
            "{what}, {n_links} links, dof {i}: regressor {} vs Lagrange {} (rel {err:e})",
            tau[i],
            expected[i]
        );
    }
}

#[test]
fn first_moment_columns_equal_lagrange_equations_of_the_true_com() {
    let mut rng = Lcg(11);
    for n_links in [1, 2, 4, 8] {
        for _ in 0..3 {
            let (g, theta) = random_robot(&mut rng, n_links);
            // reference points up to 2 m away from the true CoMs, the frame origins among them
            let mut reference = g;
            for k in 0..=n_links {
                reference.com[k] = [g.com[k][0] + 2.0 * rng.next(), g.com[k][1] + rng.next()];
            }
            reference.com[n_links] = [0.0, 0.0];
            check_against_lagrange(&mut rng, &g, &reference, &theta, "about other points");
        }
    }
}

#[test]
fn regressor_times_theta_equals_lagrange_equations() {
    let mut rng = Lcg(7);
    for n_links in [1, 3, 4, 7, 8] {
        for _ in 0..3 {
            let (g, theta) = random_robot(&mut rng, n_links);
            check_against_lagrange(&mut rng, &g, &g, &theta, "about the CoMs");
        }
    }
}
