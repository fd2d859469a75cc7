//! Honest sigmas on spatial robots: with `[estimator.noise]`, the noise-weighted RLS's own
//! 1-sigma matches its actual error over noise draws of the small spatial scenario (the
//! simulator's seeded sensor noise at the paper's levels, attitude included): the average
//! normalised squared error (ANEES) of every parameter lies in [0.5, 2] just before the
//! capture and at the end; also when a parameter estimated before the capture is held at its
//! estimate after it (its uncertainty carried into the post-capture sigmas). Figures in
//! docs/RESULTS.md (`--nocapture` prints them).

mod spatial_common;

use estimator_core::spatial::SpatialEstimator;
use sensor_sim::spatial::scenario::SpatialNoise;
use sensor_sim::spatial::SpatialSimulator;
use spatial_common::PAPER_NOISE;

const DRAWS: u64 = 24;

#[test]
fn spatial_noise_weighted_sigmas_are_honest_over_noise_draws() {
    anees_over_draws(&[]);
}

/// The base's mass and izz estimated before the capture, held at their estimates after it.
#[test]
fn held_parameters_uncertainty_enters_the_post_capture_sigmas() {
    anees_over_draws(&["base.mass", "base.izz"]);
}

/// Runs the small scenario over the draws with `also` estimated before the capture (and held
/// after it); asserts every ANEES in [0.5, 2].
fn anees_over_draws(also: &[&str]) {
    let base = spatial_common::small_scenario();
    let tc = base.capture.unwrap().0;
    let mut model = base.prior_model.clone();
    model.estimator.noise = Some(PAPER_NOISE);
    for name in also {
        let id = model.robot.parse_param(name).unwrap();
        model.estimator.estimate.push(id);
    }
    let names: Vec<String> = model
        .estimator
        .reported_params()
        .iter()
        .map(|id| model.robot.param_name(*id).to_string())
        .collect();
    let n = names.len();
    // per instant (pre-capture end, end) and parameter: sum of NEES, of error^2, of sigma^2
    let mut nees = [vec![0.0; n], vec![0.0; n]];
    let mut err2 = [vec![0.0; n], vec![0.0; n]];
    let mut sig2 = [vec![0.0; n], vec![0.0; n]];
    for seed in 1..=DRAWS {
        let mut sc = base.clone();
        sc.noise = Some(SpatialNoise {
            seed,
            position: PAPER_NOISE.q,
            attitude: PAPER_NOISE.attitude.unwrap(),
            joint: PAPER_NOISE.q,
            velocity: PAPER_NOISE.dq,
            rate: PAPER_NOISE.dq,
            accel: PAPER_NOISE.ddq,
            angular_accel: PAPER_NOISE.ddq,
        });
        let mut est = SpatialEstimator::new(&model).unwrap();
        let mut last_pre: Option<(Vec<f64>, Vec<f64>, Vec<f64>)> = None;
        let mut last = None;
        for out in SpatialSimulator::new(&sc) {
            est.step(&out.sample).unwrap();
            let truth: Vec<f64> = est
                .reported_params()
                .iter()
                .map(|id| out.params[id.index()])
                .collect();
            let row = (est.estimates().to_vec(), est.sigmas().to_vec(), truth);
            if out.sample.t < tc - 1e-9 {
                last_pre = Some(row);
            } else {
                last = Some(row);
            }
        }
        for (i, row) in [last_pre.unwrap(), last.unwrap()].iter().enumerate() {
            let (e, s, t) = row;
            for j in 0..n {
                let d2 = (e[j] - t[j]).powi(2);
                if i == 1 && s[j] == 0.0 {
                    // held known after the capture
                    continue;
                }
                assert!(
                    s[j] > 0.0 && s[j].is_finite(),
                    "seed {seed}: {} sigma {}",
                    names[j],
                    s[j]
                );
                nees[i][j] += d2 / (s[j] * s[j]) / DRAWS as f64;
                err2[i][j] += d2 / DRAWS as f64;
                sig2[i][j] += s[j] * s[j] / DRAWS as f64;
            }
        }
    }
    let mut bad = Vec::new();
    for (i, when) in ["pre-capture end (t = 3.99 s)", "end (t = 8 s)"]
        .iter()
        .enumerate()
    {
        println!("{when}, {DRAWS} draws, also {also:?}: parameter | RMS error | RMS sigma | ANEES");
        for j in 0..n {
            let anees = nees[i][j];
            if i == 1 && sig2[i][j] == 0.0 {
                continue;
            }
            println!(
                "  {:<12} {:>10.3e} {:>10.3e} {:>6.2}",
                names[j],
                err2[i][j].sqrt(),
                sig2[i][j].sqrt(),
                anees
            );
            if !(0.5..=2.0).contains(&anees) {
                bad.push(format!("{when}: {} ANEES {anees:.2}", names[j]));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
}
