//! One spatial estimator step on the 7-joint arm of `deploy/scenarios/spatial/arm7_capture.toml`
//! (pre-capture samples from the simulator, cycled):
//! - `ours 10u`: `SpatialEstimator::step` with the end body's ten parameters unknown (3-D
//!   regressor, unknown map, U-D RLS);
//! - `ours 10u + noise`: the same with `[estimator.noise]` (the equations' noise linearized and
//!   whitened, the bias compensated, the sigmas from the noise);
//! - `ours 80u`: the same regressor and U-D RLS with all 80 barycentric parameters unknown
//!   (the estimator itself refuses that set: 21 directions are unidentifiable; this measures
//!   the cost of the size only);
//! - `dmatrix 10u` / `dmatrix 80u`: the baseline, the same equations on heap-allocated
//!   `DMatrix`/`DVector` built afresh each step (regressor copied to a `DMatrix`, split by
//!   column selection, plain covariance-form RLS).
//!
//! Prints the median and the 10/90 % quantiles of per-step times over batches.
//!
//! Then `method = "trajectory"` (`spatial::trajectory`, the paper's noise levels, end body's
//! ten parameters unknown) next to the RLS on one continuous 30 s stream through the capture
//! at 20 s (the window needs a continuous trajectory: no cycling): every tick timed on its
//! own, p50 / p99 / max and the CPU share at 100 Hz (mean / 10 ms).
//!
//! `cargo bench -p estimator_core --bench spatial_step`

use estimator_core::spatial::{SpatialEstimator, SpatialGeometry, SpatialRegressor, SpatialRls};
use nalgebra::{DMatrix, DVector};
use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use shared_types::spatial::{SpatialModelFile, SpatialSample};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

const BATCH: usize = 200;
const BATCHES: usize = 300;

fn measure(name: &str, mut step: impl FnMut(usize)) -> f64 {
    for i in 0..2000 {
        step(i);
    }
    let mut per_step: Vec<f64> = (0..BATCHES)
        .map(|b| {
            let t = Instant::now();
            for i in 0..BATCH {
                step(b * BATCH + i);
            }
            t.elapsed().as_secs_f64() * 1e6 / BATCH as f64
        })
        .collect();
    per_step.sort_by(f64::total_cmp);
    let q = |f: f64| per_step[((BATCHES - 1) as f64 * f) as usize];
    println!(
        "{name:<14} median {:8.2} us   (10 % {:7.2}, 90 % {:7.2})",
        q(0.5),
        q(0.1),
        q(0.9)
    );
    q(0.5)
}

/// The DMatrix baseline: regressor copied to a DMatrix, eq. 31 by column selection, RLS in
/// covariance form, everything allocated per step.
struct DmatrixRls {
    unknown: Vec<usize>,
    theta: Vec<f64>,
    theta_u: DVector<f64>,
    p: DMatrix<f64>,
    lambda: f64,
}

impl DmatrixRls {
    fn new(model: &SpatialModelFile, unknown: Vec<usize>, p0: f64) -> Self {
        let mut theta = vec![0.0; model.robot.n_params()];
        model.robot.barycentric_theta(&mut theta);
        let n = unknown.len();
        DmatrixRls {
            theta_u: DVector::from_iterator(n, unknown.iter().map(|&c| theta[c])),
            p: DMatrix::identity(n, n) * p0,
            lambda: model.estimator.forgetting,
            unknown,
            theta,
        }
    }

    fn step(&mut self, reg: &mut SpatialRegressor, g: &SpatialGeometry, s: &SpatialSample) {
        reg.build(g, s);
        let (rows, cols) = (reg.n_dof(), reg.n_params());
        let y = DMatrix::from_fn(rows, cols, |r, c| reg.y[(r, c)]);
        let known: Vec<usize> = (0..cols).filter(|c| !self.unknown.contains(c)).collect();
        let y_u = y.select_columns(&self.unknown);
        let y_k = y.select_columns(&known);
        let theta_k = DVector::from_iterator(known.len(), known.iter().map(|&c| self.theta[c]));
        let rhs = DVector::from_column_slice(&s.tau[..rows]) - &y_k * &theta_k;
        self.p /= self.lambda;
        for r in 0..rows {
            let yr: DVector<f64> = y_u.row(r).transpose();
            let py = &self.p * &yr;
            let sc = 1.0 + yr.dot(&py);
            let e = rhs[r] - yr.dot(&self.theta_u);
            self.theta_u += &py * (e / sc);
            self.p -= &py * py.transpose() / sc;
        }
    }
}

fn main() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/spatial/arm7_capture.toml"
    );
    let sc = SpatialScenario::load(Path::new(path)).unwrap();
    let samples: Vec<SpatialSample> = SpatialSimulator::new(&sc)
        .take(1000)
        .map(|o| o.sample)
        .collect();
    let model = &sc.prior_model;
    let g = SpatialGeometry::new(&model.robot);
    let at = |i: usize| &samples[i % samples.len()];
    println!(
        "spatial step, 7 joints on a 6-DOF base ({} samples cycled)",
        samples.len()
    );

    let mut est = SpatialEstimator::new(model).unwrap();
    let ours10 = measure("ours 10u", |i| {
        black_box(est.step(at(i)).unwrap());
    });

    let mut noisy_model = model.clone();
    noisy_model.estimator.noise = Some(shared_types::NoiseConfig {
        q: 1.745e-4,
        dq: 5.236e-5,
        ddq: 1.0e-4,
        attitude: Some(1.745e-4),
    });
    let mut noisy = SpatialEstimator::new(&noisy_model).unwrap();
    let noise10 = measure("ours 10u + noise", |i| {
        black_box(noisy.step(at(i)).unwrap());
    });
    println!(
        "[estimator.noise] / plain RLS, 10u: {:.1}x",
        noise10 / ours10
    );

    let mut reg = SpatialRegressor::new();
    let mut theta = vec![0.0; 80];
    model.robot.barycentric_theta(&mut theta);
    let mut rls = Box::new(SpatialRls::new(
        &theta,
        model.estimator.p0,
        model.estimator.forgetting,
    ));
    let ours80 = measure("ours 80u", |i| {
        let s = at(i);
        reg.build(&g, s);
        black_box(rls.update(&reg.y, &s.tau, reg.n_dof()));
    });

    let end_body: Vec<usize> = (70..80).collect();
    let mut base10 = DmatrixRls::new(model, end_body, model.estimator.p0);
    let mut reg2 = SpatialRegressor::new();
    let dm10 = measure("dmatrix 10u", |i| {
        base10.step(&mut reg2, &g, at(i));
        black_box(&base10.theta_u);
    });
    let mut base80 = DmatrixRls::new(model, (0..80).collect(), model.estimator.p0);
    let dm80 = measure("dmatrix 80u", |i| {
        base80.step(&mut reg2, &g, at(i));
        black_box(&base80.theta_u);
    });
    println!(
        "dmatrix / ours: 10u {:.1}x, 80u {:.1}x  (goals: 10u < 10 us, 80u < 100 us)",
        dm10 / ours10,
        dm80 / ours80
    );

    let stream: Vec<SpatialSample> = SpatialSimulator::new(&sc)
        .take(3000)
        .map(|o| o.sample)
        .collect();
    let mut trajectory_model = noisy_model.clone();
    trajectory_model.estimator.method = shared_types::EstimationMethod::Trajectory;
    println!(
        "per tick over one {} s stream through the capture (10 unknowns):",
        stream.len() / 100
    );
    for (name, m) in [
        ("rls", model),
        ("rls + noise", &noisy_model),
        ("trajectory", &trajectory_model),
    ] {
        let mut est = SpatialEstimator::new(m).unwrap();
        let mut ticks: Vec<f64> = stream
            .iter()
            .map(|s| {
                let t = Instant::now();
                black_box(est.step(s).unwrap());
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        let mean = ticks.iter().sum::<f64>() / ticks.len() as f64;
        ticks.sort_by(f64::total_cmp);
        let q = |f: f64| ticks[((ticks.len() - 1) as f64 * f) as usize];
        println!(
            "  {name:<12} p50 {:9.1} us  p99 {:9.1} us  max {:9.1} us  mean {mean:9.1} us  \
             CPU at 100 Hz {:6.2} %",
            q(0.5),
            q(0.99),
            ticks[ticks.len() - 1],
            mean / 1e4 * 100.0
        );
    }
}
