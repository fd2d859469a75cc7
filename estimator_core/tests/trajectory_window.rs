//! The trajectory estimator's window stays within its capacity while it slides unconverged
//! at its bootstrap length (a fit that never matches the noise model, e.g. sensors noisier
//! than declared): it slides, it does not restart.

mod common;

use estimator_core::Estimator;
use sensor_sim::sensors::Sensors;
use shared_types::NoiseConfig;

#[test]
fn an_unconverged_fit_slides_at_its_bootstrap_length_without_restarting() {
    let mut sc = common::two_link::scenario();
    sc.n_outputs = 3001; // 30 s: three bootstrap lengths
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let mut model = sc.prior_model();
    let declared = model.estimator.noise.unwrap();
    // the sensors are 3x noisier than declared: chi^2 / N ~ 9, never below HEALTH_OK
    let actual = NoiseConfig {
        q: 3.0 * declared.q,
        dq: 3.0 * declared.dq,
        ddq: 3.0 * declared.ddq,
        attitude: None,
    };
    model.estimator.noise = Some(declared);
    let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(7, &actual));
    let mut est = Estimator::new(&model).unwrap();
    for s in &clean {
        est.step(&sensors.measure(s)).unwrap();
    }
    let t = est.trajectory().unwrap();
    println!(
        "passes {}, restarts {}, health {:?}",
        t.passes(),
        t.restarts(),
        t.health()
    );
    assert!(!t.converged(), "health {:?}", t.health());
    assert!(t.passes() > 15, "passes {}", t.passes());
    assert_eq!(t.restarts(), 0);
}
