//! The trajectory estimator marginalises its first samples into the arrival cost only once the
//! fit is precise (`trajectory::SLIDE_LOG_SIGMA`): on NOISE.md's case
//! (`deploy/scenarios/noise_md_10_unknowns.toml`, all 10 IPs unknown, guesses 20-35 % off) a
//! window that slid as soon as it matched the noise (2-3 s in) marginalised samples linearised
//! at link1.izz 14-25 % off, and that draw (seed 2) was still 15 % off at 10 s with a sigma of
//! 1.4 % (11 sigmas), 4 % off at 60 s (36 sigmas).

mod common;

use estimator_core::Estimator;
use sensor_sim::sensors::Sensors;
use sensor_sim::Scenario;
use shared_types::EstimationMethod;
use std::path::PathBuf;

#[test]
fn the_first_10_s_of_noise_md_10_unknowns_end_within_their_own_sigmas() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios/noise_md_10_unknowns.toml");
    let mut sc = Scenario::load(&path).unwrap();
    sc.n_outputs = 1001; // 10 s
    let truth = common::monte_carlo::truth_run(&sc);
    let mut model = sc.prior_model();
    model.estimator.method = EstimationMethod::Trajectory;
    let noise = model.estimator.noise.unwrap();
    let last = truth.last().unwrap();
    for seed in 1..=6 {
        let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(seed, &noise));
        let mut est = Estimator::new(&model).unwrap();
        for tr in &truth {
            est.step(&sensors.measure(&tr.sample)).unwrap();
        }
        let t = est.trajectory().unwrap();
        assert!(t.converged(), "seed {seed}: not converged");
        assert_eq!(t.restarts(), 0, "seed {seed}");
        for (i, id) in est.reported_params().iter().enumerate() {
            let z = (est.estimates()[i] - last.value(*id)) / est.sigmas()[i];
            println!("seed {seed} {}: {z:+.2} sigma", model.robot.param_name(*id));
            assert!(
                z.abs() < 4.0,
                "seed {seed}, {}: {z} sigmas off",
                model.robot.param_name(*id)
            );
        }
    }
}
