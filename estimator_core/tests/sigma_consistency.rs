//! The estimator's own sigma is honest in the Monte-Carlo sense: over noise draws of one
//! scenario, the average normalised squared error `(estimate - truth)^2 / sigma^2` of every
//! parameter lies in [0.5, 2] with `[estimator.noise]`, while the paper's unit-weight RLS on the
//! same draws is far outside it. The full figures (50 draws, more scenarios):
//! `examples/sigma_consistency.rs`, docs/RESULTS.md.

mod common;

use common::monte_carlo::{consistency, truth_run};
use common::PAPER_NOISE;
use sensor_sim::Scenario;
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

/// Post-capture, medium debris (4 unknowns, lambda 0.99, 10 s), 24 draws: ANEES per parameter
/// at 5 s and at the end. The spread of an ANEES over 24 draws is about sqrt(2 / 24) = 0.3,
/// so the band [0.5, 2] is what an honest sigma passes and a 2x wrong one fails.
#[test]
fn noise_weighted_sigma_is_consistent_over_noise_draws() {
    let sc = scenario("case2_postcapture_medium");
    let truth = truth_run(&sc);
    let mut model = sc.prior_model();
    model.estimator.noise = Some(PAPER_NOISE);
    let weighted = consistency(&model, &truth, &PAPER_NOISE, 1..=24, &[5.0, 10.0]);
    model.estimator.noise = None;
    let plain = consistency(&model, &truth, &PAPER_NOISE, 1..=24, &[10.0]);
    for (k, t) in weighted.times.iter().enumerate() {
        assert_eq!(
            weighted.compensated[k], 1.0,
            "t = {t}: every direction compensated"
        );
        for p in &weighted.stats[k] {
            assert_eq!(p.draws, 24);
            let anees = p.anees();
            eprintln!(
                "t = {t}: {}: ANEES {anees:.2}, RMS error {:.3}%, mean sigma {:.3}%",
                p.name,
                p.rms() * 100.0,
                p.mean_sigma() * 100.0
            );
            assert!(
                (0.5..=2.0).contains(&anees),
                "t = {t}: {}: ANEES {anees}",
                p.name
            );
            // and the estimate itself is good: the bias is compensated
            assert!(
                p.rms() < 0.015,
                "t = {t}: {}: RMS error {}",
                p.name,
                p.rms()
            );
        }
    }
    // the pooled-residual sigma of the unweighted RLS: errors of tens of % at a sigma of ~2 %
    for p in &plain.stats[0] {
        assert!(p.anees() > 100.0, "{}: ANEES {}", p.name, p.anees());
        assert!(p.rms() > 0.3, "{}: RMS error {}", p.name, p.rms());
    }
}

/// The same with the arm + debris CoM also unknown (guessed at the arm's pre-capture CoM
/// (1, 0) m): the mapped sigmas of mass, izz about the CoM and CoM are honest by the end
/// (measured ANEES 0.91-1.40 at 10 s) and conservative, never optimistic, while the
/// uncertainty is still large (0.12-0.80 at 5 s, link4.mass sigma ~190 %: the first-order map
/// of a wide distribution).
#[test]
fn mapped_sigmas_with_the_com_unknown_are_consistent_over_noise_draws() {
    let sc = scenario("case2_postcapture_medium");
    let truth = truth_run(&sc);
    let mut model = sc.prior_model();
    let link4 = model.robot.body_index("link4").unwrap();
    model.robot.bodies[link4].com = [1.0, 0.0];
    model.estimator.estimate.extend([
        shared_types::ParamId::new(link4, shared_types::BodyParam::ComX),
        shared_types::ParamId::new(link4, shared_types::BodyParam::ComY),
    ]);
    model.estimator.noise = Some(PAPER_NOISE);
    let weighted = consistency(&model, &truth, &PAPER_NOISE, 1..=24, &[5.0, 10.0]);
    for (k, t) in weighted.times.iter().enumerate() {
        for p in &weighted.stats[k] {
            let anees = p.anees();
            eprintln!(
                "CoM unknown, t = {t}: {}: ANEES {anees:.2}, RMS error {:.3}%, mean sigma {:.3}%",
                p.name,
                p.rms() * 100.0,
                p.mean_sigma() * 100.0
            );
            assert_eq!(p.draws, 24);
            let band = if *t < 10.0 { 0.0..=2.0 } else { 0.5..=2.0 };
            assert!(band.contains(&anees), "t = {t}: {}: ANEES {anees}", p.name);
        }
    }
}
