//! `method = "trajectory"` through the estimator's ordinary API (`Estimator::step`): exact on
//! noise-free data from wrong guesses through a capture (restart values 15-30x off); on noisy
//! data its error matches the Cramer-Rao bound and its own sigma is honest over seeded draws;
//! a model that stops matching the data (the robot changes unseen) restarts the fit.

mod common;

use common::two_link::truth_model;
use estimator_core::{crb, Estimator, Phase};
use sensor_sim::sensors::Sensors;
use shared_types::{BodyParam, ParamId, MAX_PARAMS};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn noise_free_estimates_are_exact_before_and_after_the_capture() {
    let model = common::model_with_trajectory();
    let samples = common::samples(6000, Some(3000));
    let mut est = Estimator::new(&model).unwrap();
    let mut before = Vec::new();
    for (k, s) in samples.iter().enumerate() {
        est.step(s).unwrap();
        if k == 2999 {
            before = est.theta().to_vec();
            let t = est.trajectory().unwrap();
            assert!(t.converged() && t.passes() > 20, "passes {}", t.passes());
            assert!(
                est.health().unwrap() < 1e-3,
                "noise-free health {:?}",
                est.health()
            );
        }
    }
    let (pre, post) = (common::truth(false), common::truth(true));
    for c in mass_and_izz_columns() {
        assert!(
            rel(before[c], pre[c]) < 1e-6,
            "pre-capture column {c}: {} vs {}",
            before[c],
            pre[c]
        );
    }
    assert_eq!(est.phase(), Phase::PostCapture);
    for &c in est.unknown() {
        let got = est.theta()[c];
        assert!(
            rel(got, post[c]) < 1e-6,
            "post-capture column {c}: {got} vs {}",
            post[c]
        );
    }
    assert_eq!(est.trajectory().unwrap().restarts(), 0);
    // sigmas are reported for the current unknowns, 0 for the held ones
    for (i, id) in est.reported_params().iter().enumerate() {
        let held = !est.unknown().contains(&id.index());
        assert_eq!(est.sigmas()[i] == 0.0, held, "{id:?}");
    }
}

#[test]
fn a_robot_changed_unseen_restarts_the_fit() {
    let model = common::model_with_trajectory();
    let mut samples = common::samples(6000, Some(3000));
    for s in &mut samples {
        s.gripper = false; // the payload is there, but no capture is seen
    }
    let mut est = Estimator::new(&model).unwrap();
    for (k, s) in samples.iter().enumerate() {
        est.step(s).unwrap();
        if k == 2999 {
            assert_eq!(est.trajectory().unwrap().restarts(), 0);
        }
    }
    assert!(est.trajectory().unwrap().restarts() >= 1);
}

#[test]
fn noisy_estimates_are_near_the_bound_and_their_sigmas_honest() {
    let mut sc = common::two_link::scenario();
    sc.n_outputs = 801; // 8 s: the window slides after its bootstrap
    let truth = truth_model();
    let noise = truth.estimator.noise.unwrap();
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let bound = crb::bound(&truth, &clean, 8.0).unwrap();
    let bound = bound.rows.last().unwrap();
    let mut prior = sc.prior_model();
    // guesses 20-35 % off, mixed signs
    for (b, f) in prior
        .robot
        .bodies
        .iter_mut()
        .zip([[1.0, 1.3], [0.75, 1.35], [1.25, 0.7]])
    {
        b.mass *= f[0];
        b.izz *= f[1];
    }
    let mut theta = [0.0; MAX_PARAMS];
    truth.robot.theta(&mut theta);
    let draws = 30;
    let n = prior.estimator.estimate.len();
    let (mut nees, mut sq) = (vec![0.0; n], vec![0.0; n]);
    for seed in 0..draws {
        let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(500 + seed, &noise));
        let mut est = Estimator::new(&prior).unwrap();
        for s in &clean {
            est.step(&sensors.measure(s)).unwrap();
        }
        assert!(est.trajectory().unwrap().converged());
        for (i, id) in est.reported_params().iter().enumerate() {
            let e = est.estimates()[i] - theta[id.index()];
            nees[i] += (e / est.sigmas()[i]).powi(2);
            sq[i] += e * e;
        }
    }
    for i in 0..n {
        let anees = nees[i] / draws as f64;
        let rms = (sq[i] / draws as f64).sqrt();
        let ratio = rms / bound.output_error[i];
        println!("param {i}: ANEES {anees:.2}, RMS / bound {ratio:.2}");
        assert!((0.5..=2.0).contains(&anees), "param {i}: ANEES {anees}");
        assert!(ratio <= 2.0, "param {i}: RMS {rms} is {ratio}x the bound");
    }
}

#[test]
fn a_restored_estimator_goes_on_from_the_checkpointed_estimates() {
    let model = common::model_with_trajectory();
    let samples = common::samples(2500, None);
    let mut est = Estimator::new(&model).unwrap();
    for s in &samples[..1500] {
        est.step(s).unwrap();
    }
    let fingerprint = estimator_core::checkpoint::model_fingerprint(&model);
    let mut buf = vec![0u8; estimator_core::checkpoint::CHECKPOINT_CAPACITY];
    let bytes = est
        .encode_checkpoint(fingerprint, 1499, samples[1499].t, &mut buf)
        .unwrap()
        .to_vec();
    let (mut restored, _) = Estimator::from_checkpoint(&model, &bytes).unwrap();
    assert_eq!(restored.theta(), est.theta());
    assert!(restored.trajectory().is_some());
    for s in &samples[1500..] {
        restored.step(s).unwrap();
    }
    let pre = common::truth(false);
    for c in mass_and_izz_columns() {
        assert!(rel(restored.theta()[c], pre[c]) < 1e-6, "column {c}");
    }
}

/// The paper's parameters of the 4 bodies (mass, izz; the first-moment columns are 0 with every
/// CoM known).
fn mass_and_izz_columns() -> impl Iterator<Item = usize> {
    (0..4).flat_map(|b| [BodyParam::Mass, BodyParam::Izz].map(|p| ParamId::new(b, p).index()))
}
