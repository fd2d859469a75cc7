//! The spatial per-sample path (3-D regressor + unknown map + RLS + capture switch + refusal
//! of a bad sample, and with `[estimator.noise]` the noise weighting, bias compensation and
//! sigmas) allocates nothing: counted with a global allocator over thousands of samples of the
//! 7-joint capture run, on the test's own thread only.

use estimator_core::spatial::SpatialEstimator;
use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use std::path::Path;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::{ALLOCATIONS, COUNTING};
use std::cell::Cell;

#[test]
fn spatial_step_allocates_nothing_through_the_capture() {
    counted_run(None);
}

#[test]
fn noise_weighted_spatial_step_allocates_nothing_through_the_capture() {
    counted_run(Some(shared_types::NoiseConfig {
        q: 1e-4,
        dq: 1e-4,
        ddq: 1e-4,
        attitude: Some(2e-4),
    }));
}

fn counted_run(noise: Option<shared_types::NoiseConfig>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/spatial/arm7_capture.toml"
    );
    let sc = SpatialScenario::load(Path::new(path)).unwrap();
    let samples: Vec<_> = SpatialSimulator::new(&sc)
        .take(2600)
        .map(|o| o.sample)
        .collect();
    let mut model = sc.prior_model.clone();
    model.estimator.noise = noise;
    let mut est = SpatialEstimator::new(&model).unwrap();
    let mut poisoned = samples[10];
    poisoned.ddq[8] = f64::NAN;
    let before = ALLOCATIONS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    let (mut captures, mut rejected) = (0, 0);
    for s in &samples {
        captures += usize::from(est.step(s).unwrap().captured);
        rejected += usize::from(est.step(&poisoned).is_err());
    }
    COUNTING.with(|c| c.set(false));
    let allocations = ALLOCATIONS.with(Cell::get) - before;
    assert_eq!(allocations, 0, "allocations in the spatial per-sample path");
    assert_eq!(captures, 1);
    assert_eq!(rejected, samples.len());
    assert!(est.is_post_capture());
    assert!(est.sigmas().iter().all(|s| s.is_finite()));
}
