//! Measures a proposed memory layout for `Rls::update` (estimator/src/rls.rs is owned
//! elsewhere; this only prototypes the change): each row of Y_u copied to a contiguous
//! array, P y as column axpys over the symmetric P (unit stride, vectorisable), and the
//! rank-1 downdate over the full square with `(py_i py_j) / s`, which keeps P bit-for-bit
//! symmetric. Same maths, same inputs (the paper robot's stream through the real
//! regressor / split); prints time per update of both and their largest estimate difference.
//! `cargo run --release -p estimator --example rls_layout -- [links] [updates]`

#[path = "../benches/support/baselines.rs"]
mod baselines;

use baselines::{robot, samples, Unknowns};
use estimator::regressor::{KnownUnknownSplit, Regressor, RegressorMatrix};
use estimator::rls::Rls;
use shared_types::{MAX_DOF, MAX_PARAMS};
use std::hint::black_box;
use std::time::Instant;

const M: usize = MAX_PARAMS;

struct ColumnRls {
    n: usize,
    theta: [f64; M],
    /// p[j] is column j of P (column = row, P is symmetric)
    p: [[f64; M]; M],
    lambda: f64,
    residual_variance: f64,
    weight: f64,
}

impl ColumnRls {
    fn new(theta0: &[f64], p0: f64, lambda: f64) -> Self {
        let mut r = ColumnRls {
            n: theta0.len(),
            theta: [0.0; M],
            p: [[0.0; M]; M],
            lambda,
            residual_variance: 0.0,
            weight: 0.0,
        };
        r.theta[..r.n].copy_from_slice(theta0);
        for i in 0..r.n {
            r.p[i][i] = p0;
        }
        r
    }

    fn residual2(&self, rows: &[[f64; M]], rhs: &[f64]) -> f64 {
        let n = self.n;
        rows.iter()
            .zip(rhs)
            .map(|(y, &t)| {
                let e = t - dot(&y[..n], &self.theta[..n]);
                e * e
            })
            .sum()
    }

    fn update(&mut self, y_u: &RegressorMatrix, rhs: &[f64], rows: usize) -> (f64, f64) {
        let n = self.n;
        let mut ys = [[0.0; M]; MAX_DOF];
        for (r, y) in ys.iter_mut().enumerate().take(rows) {
            for j in 0..n {
                y[j] = y_u[(r, j)];
            }
        }
        let ys = &ys[..rows];
        let inv_lambda = 1.0 / self.lambda;
        for col in self.p[..n].iter_mut() {
            for v in col[..n].iter_mut() {
                *v *= inv_lambda;
            }
        }
        let innovation2 = self.residual2(ys, &rhs[..rows]);
        for (y, &target) in ys.iter().zip(rhs) {
            let mut py = [0.0; M];
            for j in 0..n {
                let yj = y[j];
                for (o, &c) in py[..n].iter_mut().zip(&self.p[j][..n]) {
                    *o += c * yj;
                }
            }
            let s = 1.0 + dot(&y[..n], &py[..n]);
            let e = target - dot(&y[..n], &self.theta[..n]);
            let gain = e / s;
            let inv_s = 1.0 / s;
            for (t, &v) in self.theta[..n].iter_mut().zip(&py[..n]) {
                *t += v * gain;
            }
            for j in 0..n {
                let pyj = py[j];
                for (c, &pyi) in self.p[j][..n].iter_mut().zip(&py[..n]) {
                    *c -= (pyi * pyj) * inv_s;
                }
            }
        }
        let residual2 = self.residual2(ys, &rhs[..rows]);
        let kept = self.lambda * self.weight;
        self.weight = kept + rows as f64;
        self.residual_variance = (self.residual_variance * kept + residual2) / self.weight;
        (innovation2.sqrt(), residual2.sqrt())
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let links: usize = args.next().map_or(4, |a| a.parse().expect("links"));
    let updates: usize = args
        .next()
        .map_or(1_000_000, |a| a.parse().expect("updates"));
    let model = robot(links, Unknowns::Ten);
    let stream = samples(&model, 1000);
    // the real Y_u / rhs of the stream, with theta_known from the model (fixed here)
    let g = model.robot.geometry();
    let mut theta = [0.0; M];
    model.robot.theta(&mut theta);
    let split = KnownUnknownSplit::new(&model.estimator.estimate);
    let mut reg = Regressor::new();
    let inputs: Vec<(RegressorMatrix, [f64; MAX_DOF])> = stream
        .iter()
        .map(|s| {
            reg.build(&g, s);
            let (mut y_u, mut rhs) = (RegressorMatrix::zeros(), [0.0; MAX_DOF]);
            split.apply(&reg, &theta, &s.tau, &mut y_u, &mut rhs);
            (y_u, rhs)
        })
        .collect();
    let rows = g.n_dof();
    let theta_u: Vec<f64> = split.unknown().iter().map(|&c| theta[c]).collect();
    let (p0, lambda) = (model.estimator.p0, model.estimator.forgetting);

    let mut ours = Rls::new(&theta_u, p0, lambda);
    let mut prop = ColumnRls::new(&theta_u, p0, lambda);
    let mut worst = 0.0f64;
    for (y, rhs) in inputs.iter().cycle().take(5000) {
        ours.update(y, rhs, rows);
        prop.update(y, rhs, rows);
        for (a, b) in ours.theta().iter().zip(&prop.theta) {
            worst = worst.max((a - b).abs() / a.abs());
        }
    }
    for j in 0..prop.n {
        for i in 0..prop.n {
            assert_eq!(prop.p[j][i], prop.p[i][j], "P symmetric");
        }
    }

    let t0 = Instant::now();
    for (y, rhs) in inputs.iter().cycle().take(updates) {
        black_box(ours.update(black_box(y), rhs, rows));
    }
    let t_ours = t0.elapsed().as_secs_f64() * 1e9 / updates as f64;
    let t0 = Instant::now();
    for (y, rhs) in inputs.iter().cycle().take(updates) {
        black_box(prop.update(black_box(y), rhs, rows));
    }
    let t_prop = t0.elapsed().as_secs_f64() * 1e9 / updates as f64;
    println!(
        "{links} links, {} unknowns, {rows} rows: Rls::update {t_ours:.0} ns, column layout \
         {t_prop:.0} ns ({:.1}x); max relative estimate difference over 5000 updates {worst:.1e}",
        theta_u.len(),
        t_ours / t_prop
    );
}
