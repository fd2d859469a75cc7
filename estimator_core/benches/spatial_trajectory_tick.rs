//! The spatial trajectory estimator per tick (`method = "trajectory"`, `spatial::trajectory`):
//! `SpatialEstimator::step` on one continuous 100 Hz stream of each spatial scenario
//! (`deploy/scenarios/spatial/`: `small`, 2 joints, 8 s through the capture at 4 s; `arm7`,
//! 7 joints, the first `SPATIAL_TICKS` samples, default 3000 = 30 s through the capture at
//! 20 s), the scenario's unknowns (the end body's ten), the paper's noise levels in
//! `[estimator.noise]`. Every tick is timed on its own (the window needs a continuous
//! trajectory: no cycling, no batching): p50 / p99 / max / mean and the CPU share at 100 Hz,
//! in wall time and in the thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`: the time the tick
//! ran, without the waits for the core; the figure to read on a loaded machine).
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
        let (mut wall, mut cpu): (Vec<f64>, Vec<f64>) = stream
            .iter()
            .map(|s| {
                let (t, c) = (Instant::now(), thread_cpu_us());
                black_box(est.step(s).unwrap());
                (t.elapsed().as_secs_f64() * 1e6, thread_cpu_us() - c)
            })
            .unzip();
        for (clock, times) in [("wall", &mut wall), ("cpu", &mut cpu)] {
            let mean = times.iter().sum::<f64>() / times.len() as f64;
            times.sort_by(f64::total_cmp);
            let q = |f: f64| times[((times.len() - 1) as f64 * f) as usize];
            println!(
                "{name:<6} {} ticks, {clock:<4}: p50 {:9.1} us  p99 {:9.1} us  max {:9.1} us  \
                 mean {mean:9.1} us  share at 100 Hz {:6.2} %",
                times.len(),
                q(0.5),
                q(0.99),
                times[times.len() - 1],
                mean / 1e4 * 100.0
            );
        }
    }
}

/// The calling thread's CPU time, microseconds.
fn thread_cpu_us() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a valid pointer to a timespec
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e6 + ts.tv_nsec as f64 * 1e-3
}
