//! The trajectory estimator's arrival cost does not overstate the information (issue 10). On
//! `deploy/scenarios/trajectory_paper_60s.toml` (10 unknowns, link1's mass and izz correlated
//! -0.998) one noise draw over the whole 60 s: the moving horizon's own sigma of link1's pair
//! is not below the Cramer-Rao bound of all the samples (a fit of the same samples cannot know
//! more than the bound; 3 % for the linearisation at the estimate, not the truth). With the
//! arrival cost affine in the chart's ln m, ln izz (before the fix) it was 0.94x the bound on
//! this draw (0.77x on average over 20 draws); with it affine in theta, 1.01x (1.02x)
//! (docs/RESULTS.md, "Why link1's sigma was too small").

mod common;

use estimator_core::{crb, Estimator};
use sensor_sim::sensors::Sensors;
use sensor_sim::Scenario;

#[test]
fn link1s_sigma_is_not_below_the_bound_at_the_end_of_the_paper_run() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios/trajectory_paper_60s.toml");
    let sc = Scenario::load(&path).unwrap();
    let prior = sc.prior_model();
    let noise = prior.estimator.noise.unwrap();
    let mut truth_model = prior.clone();
    truth_model.robot = sc.robot.clone();
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let bound = crb::bound(&truth_model, &clean, 10.0).unwrap();
    let last = bound.rows.last().unwrap();
    let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(1, &noise));
    let mut est = Estimator::new(&prior).unwrap();
    for s in &clean {
        est.step(&sensors.measure(s)).unwrap();
    }
    let ids = est.reported_params().to_vec();
    for (i, id) in ids.iter().enumerate() {
        let name = prior.robot.param_name(*id).to_string();
        if !name.starts_with("link1.") {
            continue;
        }
        let ratio = est.sigmas()[i] / last.output_error[i];
        println!("{name}: sigma / bound {ratio:.3}");
        assert!(ratio > 0.97, "{name}: sigma / bound = {ratio}");
    }
}
