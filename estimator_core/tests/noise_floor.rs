//! A noise level declared below the output-error model's integration error
//! (`estimator_core::noise_floor`) is used at the floor, by the bound and by the trajectory
//! fit alike; and the floor is above that error: on noise-free data with every channel
//! declared at its floor the fit still matches the data (chi^2 / N below `HEALTH_OK`) and
//! finds the true parameters.

mod common;

use common::two_link::truth_model;
use estimator_core::noise_floor::{DDQ_FLOOR, DQ_FLOOR, Q_FLOOR};
use estimator_core::trajectory::HEALTH_OK;
use estimator_core::{crb, Estimator};
use shared_types::{ModelFile, NoiseConfig, Sample, MAX_PARAMS};

fn clean() -> Vec<Sample> {
    common::monte_carlo::truth_run(&common::two_link::scenario())
        .iter()
        .map(|t| t.sample)
        .collect()
}

fn with_noise(mut m: ModelFile, q: f64, dq: f64, ddq: f64) -> ModelFile {
    m.estimator.noise = Some(NoiseConfig {
        q,
        dq,
        ddq,
        attitude: None,
    });
    m
}

#[test]
fn the_bound_of_a_channel_declared_exact_is_the_bound_at_the_floor() {
    let samples = clean();
    let exact = crb::bound(&with_noise(truth_model(), 1e-12, 5e-5, 1e-3), &samples, 1.0).unwrap();
    let floor = crb::bound(
        &with_noise(truth_model(), Q_FLOOR, 5e-5, 1e-3),
        &samples,
        1.0,
    )
    .unwrap();
    assert_eq!(exact.rows, floor.rows);
    assert_eq!(exact.floored.len(), 1);
    assert_eq!(exact.floored[0].channel, "q");
    assert!(floor.floored.is_empty());
    // not degenerate: finite, positive, and below the bound of the sensors' own noise
    let sensors = crb::bound(&with_noise(truth_model(), 1e-4, 5e-5, 1e-3), &samples, 1.0).unwrap();
    let (a, b) = (exact.rows.last().unwrap(), sensors.rows.last().unwrap());
    for (x, y) in a.output_error.iter().zip(&b.output_error) {
        assert!(x.is_finite() && *x > 0.0 && x < y, "{x} vs {y}");
    }
}

#[test]
fn the_fit_of_a_channel_declared_exact_is_the_fit_at_the_floor() {
    let samples = clean();
    let sc = common::two_link::scenario();
    let run = |m: &ModelFile| {
        let mut est = Estimator::new(m).unwrap();
        for s in &samples {
            est.step(s).unwrap();
        }
        (est.estimates().to_vec(), est.health())
    };
    let exact = run(&with_noise(sc.prior_model(), 1e-12, 1e-12, 1e-12));
    let floor = run(&with_noise(sc.prior_model(), Q_FLOOR, DQ_FLOOR, DDQ_FLOOR));
    assert_eq!(exact, floor);
    // the model matches noise-free data to within the floors
    let health = floor.1.unwrap();
    assert!(health < HEALTH_OK, "chi^2 / N at the floors: {health}");
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    let est = Estimator::new(&sc.prior_model()).unwrap();
    for (i, id) in est.reported_params().iter().enumerate() {
        let truth = theta[id.index()];
        let rel = (floor.0[i] - truth).abs() / truth;
        assert!(rel < 1e-6, "{id:?}: {} vs {truth}", floor.0[i]);
    }
}
