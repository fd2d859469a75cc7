//! The trajectory estimator's arrival cost forgets at the model's lambda (issue 10). On the
//! noise-free heavy capture (`deploy/scenarios/full_capture_heavy.toml`: the base burns 25 % of
//! its mass over the 2 s after the capture, while the fit bootstraps on the new unknowns), the
//! estimates end exact with the scenario's lambda 0.99 (the ramp's samples fade from the
//! arrival cost) and stay off with lambda 1 (every sample kept, the ramp's too).

mod common;

use estimator_core::Estimator;
use sensor_sim::Scenario;
use shared_types::{BodyParam, EstimationMethod, ParamId};

/// Largest relative error of the unknowns at the last sample.
fn final_error(forgetting: Option<f64>) -> f64 {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios/full_capture_heavy.toml");
    let sc = Scenario::load(&path).unwrap();
    let truth = common::monte_carlo::truth_run(&sc);
    let mut model = sc.prior_model();
    model.estimator.method = EstimationMethod::Trajectory;
    model.estimator.noise = Some(common::PAPER_NOISE);
    if let Some(l) = forgetting {
        model.estimator.forgetting = l;
    }
    let mut est = Estimator::new(&model).unwrap();
    for t in &truth {
        est.step(&t.sample).unwrap();
    }
    let end = truth.last().unwrap();
    let mut worst = 0.0f64;
    for &c in est.unknown() {
        let body = (0..=end.n_links)
            .find(|&b| {
                ParamId::new(b, BodyParam::Mass).index() == c
                    || ParamId::new(b, BodyParam::Izz).index() == c
            })
            .unwrap();
        let v = if ParamId::new(body, BodyParam::Mass).index() == c {
            end.mass[body]
        } else {
            end.izz[body]
        };
        worst = worst.max((est.theta()[c] - v).abs() / v);
    }
    worst
}

#[test]
fn a_fuel_burn_fades_from_the_arrival_cost_with_forgetting() {
    let forgetting = final_error(None);
    let keeping = final_error(Some(1.0));
    println!("worst final error: lambda 0.99 {forgetting:.1e}, lambda 1 {keeping:.1e}");
    assert!(forgetting < 1e-6, "lambda 0.99: {forgetting}");
    assert!(keeping > 1e-4, "lambda 1: {keeping}");
}
