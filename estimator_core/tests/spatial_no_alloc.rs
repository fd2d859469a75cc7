//! The spatial per-sample path (3-D regressor + unknown map + RLS + capture switch + refusal
//! of a bad sample, and with `[estimator.noise]` the noise weighting, bias compensation and
//! sigmas) allocates nothing over thousands of samples of the 7-joint capture run, and neither
//! does the trajectory fit's tick (`method = "trajectory"`) through the small scenario's
//! capture: counted with a global allocator on the test's own thread only.

mod spatial_common;

use estimator_core::spatial::SpatialEstimator;
use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use shared_types::spatial::{SpatialModelFile, SpatialSample};
use shared_types::EstimationMethod;
use std::path::Path;

#[test]
fn spatial_step_allocates_nothing_through_the_capture() {
    arm7_counted_run(None);
}

#[test]
fn noise_weighted_spatial_step_allocates_nothing_through_the_capture() {
    arm7_counted_run(Some(shared_types::NoiseConfig {
        q: 1e-4,
        dq: 1e-4,
        ddq: 1e-4,
        attitude: Some(2e-4),
    }));
}

#[test]
fn the_trajectory_tick_allocates_nothing_through_the_capture() {
    let sc = spatial_common::small_scenario();
    let (samples, _) = spatial_common::simulated(&sc);
    let mut model = sc.prior_model.clone();
    model.estimator.method = EstimationMethod::Trajectory;
    model.estimator.noise = Some(spatial_common::PAPER_NOISE);
    let est = counted_run(&model, &samples, 3, "the spatial trajectory tick");
    let t = est.trajectory().unwrap();
    assert!(t.passes() > 5, "{} passes", t.passes());
    assert!(est.sigmas().iter().all(|s| s.is_finite()));
}

/// The RLS through the first 2600 samples of `deploy/scenarios/spatial/arm7_capture.toml`
/// (the capture included) with `noise` as `[estimator.noise]`.
fn arm7_counted_run(noise: Option<shared_types::NoiseConfig>) {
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
    let est = counted_run(&model, &samples, 8, "the spatial per-sample path");
    assert!(est.is_post_capture());
    assert!(est.sigmas().iter().all(|s| s.is_finite()));
}

/// A new estimator of `model` steps through `samples`, each followed by a copy of the 11th with
/// `ddq[poisoned]` NaN: counted on this thread, `what` allocates nothing, the capture happens
/// once and every poisoned copy is refused.
fn counted_run(
    model: &SpatialModelFile,
    samples: &[SpatialSample],
    poisoned: usize,
    what: &str,
) -> SpatialEstimator {
    let mut est = SpatialEstimator::new(model).unwrap();
    let mut bad = samples[10];
    bad.ddq[poisoned] = f64::NAN;
    let before = counting_alloc::allocations();
    counting_alloc::start_counting();
    let (mut captures, mut rejected) = (0, 0);
    for s in samples {
        captures += usize::from(est.step(s).unwrap().captured);
        rejected += usize::from(est.step(&bad).is_err());
    }
    counting_alloc::stop_counting();
    let allocations = counting_alloc::allocations() - before;
    assert_eq!(allocations, 0, "allocations in {what}");
    assert_eq!(captures, 1);
    assert_eq!(rejected, samples.len());
    est
}
