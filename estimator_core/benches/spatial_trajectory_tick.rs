//! The spatial trajectory estimator per tick (`method = "trajectory"`, `spatial::trajectory`):
//! `SpatialEstimator::step` on one continuous 100 Hz stream of each spatial scenario
//! (`deploy/scenarios/spatial/`: `small`, 2 joints, 8 s through the capture at 4 s; `arm7`,
//! 7 joints, the first `SPATIAL_TICKS` samples, default 3000 = 30 s through the capture at
//! 20 s), the scenario's unknowns (the end body's ten), the paper's noise levels in
//! `[estimator.noise]`. Every tick is timed on its own (the window needs a continuous
//! trajectory: no cycling, no batching): p50 / p99 / max / mean and the CPU share at 100 Hz.
//!
//! `cargo bench -p estimator_core --bench spatial_trajectory_tick` (`SPATIAL_TICKS=600` for a
//! shorter arm7 stream; `SPATIAL_SCENARIOS=arm7` for one scenario).

use estimator_core::spatial::SpatialEstimator;
use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use shared_types::spatial::SpatialSample;
use shared_types::{EstimationMethod, NoiseConfig};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

fn main() {
    let ticks: usize = std::env::var("SPATIAL_TICKS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let only = std::env::var("SPATIAL_SCENARIOS").unwrap_or_default();
    for (name, file) in [("small", "small.toml"), ("arm7", "arm7_capture.toml")] {
        if !only.is_empty() && !only.split(',').any(|s| s == name) {
            continue;
        }
        let path = format!(
            "{}/../deploy/scenarios/spatial/{file}",
            env!("CARGO_MANIFEST_DIR")
        );
        let sc = SpatialScenario::load(Path::new(&path)).unwrap();
        let mut model = sc.prior_model.clone();
        model.estimator.noise = Some(NoiseConfig {
            q: 1.745e-4,
            dq: 5.236e-5,
            ddq: 1.0e-4,
            attitude: Some(1.745e-4),
        });
        model.estimator.method = EstimationMethod::Trajectory;
        let stream: Vec<SpatialSample> = SpatialSimulator::new(&sc)
            .take(ticks)
            .map(|o| o.sample)
            .collect();
        let mut est = SpatialEstimator::new(&model).unwrap();
        let mut times: Vec<f64> = stream
            .iter()
            .map(|s| {
                let t = Instant::now();
                black_box(est.step(s).unwrap());
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        times.sort_by(f64::total_cmp);
        let q = |f: f64| times[((times.len() - 1) as f64 * f) as usize];
        println!(
            "{name:<6} {} ticks: p50 {:9.1} us  p99 {:9.1} us  max {:9.1} us  mean {mean:9.1} us  \
             CPU at 100 Hz {:6.2} %",
            times.len(),
            q(0.5),
            q(0.99),
            times[times.len() - 1],
            mean / 1e4 * 100.0
        );
    }
}
