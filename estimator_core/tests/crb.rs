//! The Cramer-Rao bound (`estimator_core::crb`) against Monte-Carlo: over 60 seeded noise draws
//! of a small case, the maximum-likelihood fit's spread per parameter matches its bound within
//! 25 %; the per-sample (equation-error) bound is never below the trajectory's (it uses less of
//! the same information); the bound falls with time.

mod common;

use common::two_link::truth_model;
use estimator_core::crb;
use estimator_core::output_error::{self, OutputModel};
use sensor_sim::sensors::Sensors;
use shared_types::MAX_PARAMS;

#[test]
fn bound_matches_the_spread_of_maximum_likelihood_fits() {
    let sc = common::two_link::scenario();
    let model = truth_model();
    let noise = model.estimator.noise.unwrap();
    let truth_run = common::monte_carlo::truth_run(&sc);
    let clean: Vec<_> = truth_run.iter().map(|t| t.sample).collect();
    let table = crb::bound(&model, &clean, 1.0).unwrap();
    let last = table.rows.last().unwrap();
    assert_eq!(last.t, clean.last().unwrap().t);
    assert_eq!(table.rows.len(), 3, "rows at 1, 2 and 3 s");

    let unknown = common::unknowns(&model);
    let mut theta = [0.0; MAX_PARAMS];
    model.robot.theta(&mut theta);
    let mut m = OutputModel::new(&model.robot.geometry(), &unknown, &noise, None);
    let draws = 60;
    let mut sum2 = vec![0.0; unknown.len()];
    for seed in 0..draws {
        let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(1000 + seed, &noise));
        let noisy: Vec<_> = clean.iter().map(|s| sensors.measure(s)).collect();
        let fit = output_error::fit(&mut m, &noisy, &theta, noisy.len(), 2).unwrap();
        for (j, &c) in unknown.iter().enumerate() {
            sum2[j] += (fit.theta[c] - theta[c]).powi(2);
        }
    }
    for (j, name) in table.names.iter().enumerate() {
        let spread = (sum2[j] / draws as f64).sqrt();
        let bound = last.output_error[j];
        let ratio = spread / bound;
        println!("{name}: ML spread {spread:.3e}, bound {bound:.3e}, ratio {ratio:.3}");
        assert!(
            (0.75..=1.25).contains(&ratio),
            "{name}: ML spread / bound = {ratio}"
        );
    }
}

#[test]
fn per_sample_bound_is_above_the_trajectory_bound_and_bounds_fall_with_time() {
    let sc = common::two_link::scenario();
    let model = truth_model();
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let table = crb::bound(&model, &clean, 0.5).unwrap();
    assert_eq!(table.rows.len(), 6);
    for row in &table.rows {
        for j in 0..table.names.len() {
            assert!(
                row.equation_error[j] >= row.output_error[j],
                "{} at {}: per-sample {} below the trajectory bound {}",
                table.names[j],
                row.t,
                row.equation_error[j],
                row.output_error[j]
            );
        }
    }
    for w in table.rows.windows(2) {
        for j in 0..table.names.len() {
            assert!(w[1].output_error[j] <= w[0].output_error[j] * (1.0 + 1e-9));
            assert!(w[1].equation_error[j] <= w[0].equation_error[j] * (1.0 + 1e-9));
        }
    }
}

#[test]
fn bound_needs_the_noise_and_samples() {
    let mut model = truth_model();
    assert_eq!(crb::bound(&model, &[], 1.0), Err(crb::CrbError::Empty));
    model.estimator.noise = None;
    let s = shared_types::Sample::zeroed(2);
    assert_eq!(crb::bound(&model, &[s], 1.0), Err(crb::CrbError::NoNoise));
}

#[test]
fn crb_files_have_the_estimates_header_and_a_row_per_second_and_at_the_end() {
    let sc = common::two_link::scenario();
    let model = truth_model();
    let dir = tempfile::tempdir().unwrap();
    let (model_path, input) = (
        dir.path().join("model.toml"),
        dir.path().join("samples.csv"),
    );
    std::fs::write(&model_path, model.to_toml()).unwrap();
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .take(251)
        .collect();
    let file = std::fs::File::create(&input).unwrap();
    let mut w = shared_types::SampleLogWriter::new(file, 2, false).unwrap();
    for s in &clean {
        w.write(s).unwrap();
    }
    w.finish().unwrap();
    let (output, ee) = (dir.path().join("crb.csv"), dir.path().join("ee.csv"));
    let table = estimator_core::crb_run::CrbRun {
        model: &model_path,
        input: &input,
        output: &output,
        equation_error: Some(&ee),
        every: 1.0,
    }
    .run()
    .unwrap();
    for path in [&output, &ee] {
        let t = shared_types::EstimatesTable::load(path).unwrap();
        assert_eq!(t.names, table.names);
        assert_eq!(t.t, [1.0, 2.0, 2.5]);
        assert!(t.rows.iter().flatten().all(|v| v.is_finite() && *v > 0.0));
    }
    // a model without [estimator.noise] is refused, naming the file
    let mut quiet = model.clone();
    quiet.estimator.noise = None;
    quiet.estimator.method = shared_types::EstimationMethod::Rls;
    std::fs::write(&model_path, quiet.to_toml()).unwrap();
    let err = estimator_core::crb_run::CrbRun {
        model: &model_path,
        input: &input,
        output: &output,
        equation_error: None,
        every: 1.0,
    }
    .run()
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("model.toml") && err.contains("[estimator.noise]"),
        "{err}"
    );
}
