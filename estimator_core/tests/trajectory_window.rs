//! The trajectory estimator's window stays within its capacity while it slides unconverged
//! at its bootstrap length (a fit that never matches the noise model, e.g. sensors noisier
//! than declared): it slides, it does not restart.

mod common;

#[path = "../benches/support/baselines.rs"]
mod baselines;

use estimator_core::trajectory::TrajectoryEstimator;
use estimator_core::Estimator;
use sensor_sim::sensors::Sensors;
use shared_types::NoiseConfig;

/// Sensors 3x noisier than `declared`: chi^2 / N ~ 9, never below `HEALTH_OK`.
fn three_times(declared: &NoiseConfig) -> NoiseConfig {
    NoiseConfig {
        q: 3.0 * declared.q,
        dq: 3.0 * declared.dq,
        ddq: 3.0 * declared.ddq,
        attitude: None,
    }
}

/// The fit never converged, made more than `passes` passes and never restarted.
fn assert_slid_unconverged(t: &TrajectoryEstimator, passes: u64) {
    println!(
        "passes {}, restarts {}, health {:?}",
        t.passes(),
        t.restarts(),
        t.health()
    );
    assert!(!t.converged(), "health {:?}", t.health());
    assert!(t.passes() > passes, "passes {}", t.passes());
    assert_eq!(t.restarts(), 0);
}

#[test]
fn an_unconverged_fit_slides_at_its_bootstrap_length_without_restarting() {
    let mut sc = common::two_link::scenario();
    sc.n_outputs = 3001; // 30 s: three bootstrap lengths
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let model = sc.prior_model();
    let declared = model.estimator.noise.unwrap();
    // the sensors are 3x noisier than declared: chi^2 / N ~ 9, never below HEALTH_OK
    let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(
        7,
        &three_times(&declared),
    ));
    let mut est = Estimator::new(&model).unwrap();
    for s in &clean {
        est.step(&sensors.measure(s)).unwrap();
    }
    assert_slid_unconverged(est.trajectory().unwrap(), 15);
}

/// The work per tick is a budget of samples chosen from the model's size: the paper robot
/// keeps [`SAMPLES_PER_TICK`], the 8-link benchmark robot (11 dof, 10 unknowns) takes the
/// fewest, and at that rate the window still slides unconverged at its bootstrap length
/// without outgrowing its capacity (no restart).
#[test]
fn a_large_model_takes_fewer_samples_per_tick_and_still_slides_without_restarting() {
    use estimator_core::trajectory::{samples_per_tick, MIN_SAMPLES_PER_TICK, SAMPLES_PER_TICK};
    assert_eq!(samples_per_tick(7, 24), SAMPLES_PER_TICK);
    assert_eq!(samples_per_tick(3, 10), SAMPLES_PER_TICK);
    assert_eq!(samples_per_tick(11, 32), MIN_SAMPLES_PER_TICK);
    let mut model = baselines::robot(8, baselines::Unknowns::Ten);
    model.estimator.method = shared_types::EstimationMethod::Trajectory;
    model.estimator.noise = Some(common::PAPER_NOISE);
    // the sensors 3x noisier than declared: never converged, the window slides at its
    // bootstrap length; 25 s at 3 samples per tick: passes of 1000-1500 samples
    let actual = three_times(&common::PAPER_NOISE);
    let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(11, &actual));
    let mut est = Estimator::new(&model).unwrap();
    assert_eq!(
        est.trajectory().unwrap().samples_per_tick(),
        MIN_SAMPLES_PER_TICK
    );
    for s in baselines::samples(&model, 2500) {
        est.step(&sensors.measure(&s)).unwrap();
    }
    assert_slid_unconverged(est.trajectory().unwrap(), 5);
}
