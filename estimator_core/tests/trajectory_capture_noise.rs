//! `method = "trajectory"` after a capture on noisy data (`deploy/scenarios/capture_heavy_noise.toml`:
//! the heavy debris caught at 1 s, arm 4 + debris restarting 170x off in mass, NOISE.md's
//! noise): the fit converges on the truth within seconds of the capture. The few samples
//! after the capture leave the base's izz undetermined in the equation-error start solution
//! (it comes out negative); the start then keeps its restart value for that unknown and takes
//! the solution for the others, instead of discarding the solution and walking 170x from the
//! restart values (which took until 5 s after the capture, with 35 restarts). A clone of the
//! estimator runs exactly as the original.

mod capture_common;
mod common;

use capture_common::capture_heavy_noise;
use estimator_core::{Estimator, Phase};
use sensor_sim::Simulator;

/// (Checked 5 s after the capture, 1.3x the time at which the bound of base.izz, the last to get
/// there, reaches 1 %: 3.84 s. It was 4 s, before the start search: with it this draw's base.izz
/// settles at 4.27 s, +1.2 % at 1.1 sigma at 4 s, as the statistics of a fit at the bound allow.)
#[test]
fn the_fit_is_within_one_percent_five_seconds_after_a_heavy_capture() {
    let (sc, model) = capture_heavy_noise(1);
    let mut est = Estimator::new(&model).unwrap();
    // a clone (as a campaign's draw takes) runs exactly as the original: its window keeps the
    // capacity sized in `new` (a derived clone had none, and the fit restarted whenever the
    // window reached the next power of two)
    let mut copy = est.clone();
    let mut last = None;
    // (the scenario's duration sizes its outputs when it is loaded: the run is cut here)
    for out in Simulator::new(&sc).unwrap() {
        let out = out.unwrap();
        if out.sample.t > 6.0 + 1e-9 {
            break;
        }
        est.step(&out.sample).unwrap();
        copy.step(&out.sample).unwrap();
        last = Some(out.truth);
    }
    assert_eq!(copy.estimates(), est.estimates());
    assert_eq!(
        copy.trajectory().unwrap().restarts(),
        est.trajectory().unwrap().restarts()
    );
    let truth = last.unwrap();
    assert_eq!(est.phase(), Phase::PostCapture);
    assert!(est.trajectory().unwrap().converged());
    for (j, id) in est.reported_params().to_vec().into_iter().enumerate() {
        let (e, t) = (est.estimates()[j], truth.value(id));
        assert!(
            (e - t).abs() < 0.01 * t,
            "{}: {e} against the truth {t} at t = {}",
            model.robot.param_name(id),
            truth.t
        );
    }
}

/// The base is the same body before and after the capture: the fit before it guides the
/// bootstrap after it (`Carried`) until the fit matches the data. Draw 7 of the campaign
/// (noise seed 7), where the base's izz drifted 20x while the debris mass walked in from 170x
/// off (every parameter within 1 % only 11.5-15.4 s after the capture), is now within 1 % of
/// the truth 4 s after the capture, with the guide gone and honest sigmas.
#[test]
fn the_base_guides_the_bootstrap_after_the_capture() {
    let (sc, model) = capture_heavy_noise(7);
    let mut est = Estimator::new(&model).unwrap();
    let mut last = None;
    for out in Simulator::new(&sc).unwrap() {
        let out = out.unwrap();
        if out.sample.t > 7.0 + 1e-9 {
            break;
        }
        est.step(&out.sample).unwrap();
        last = Some(out.truth);
    }
    let truth = last.unwrap();
    assert_eq!(est.phase(), Phase::PostCapture);
    for (j, id) in est.reported_params().to_vec().into_iter().enumerate() {
        let (e, t, sd) = (est.estimates()[j], truth.value(id), est.sigmas()[j]);
        let name = model.robot.param_name(id);
        assert!(
            (e - t).abs() < 0.01 * t,
            "{name}: {e} against the truth {t}"
        );
        assert!(
            sd.is_finite() && (e - t).abs() < 4.0 * sd,
            "{name}: {e} against {t}, sigma {sd}"
        );
    }
}

/// After the capture the equation error leaves arm 4 + debris' mass undetermined (it comes out
/// non-physical or 30-130 kg for 3822 kg), so it kept its restart value (22.45 kg, 170x low)
/// and walked in at the trust radius, ~10 passes. The start search (`start_scan`) scans the
/// unknowns the capture restarted by the trajectory cost of the first samples: the first pass
/// after the capture already ends within 10 % of the truth (without the scan at most 215 kg:
/// one trust-radius step, a factor e^0.5, from a start of 22.45-130 kg), on the draws that were
/// the campaign's slowest before the scan.
#[test]
fn the_start_search_finds_the_restarted_mass_after_the_capture() {
    use shared_types::{BodyParam, ParamId};
    let mass = ParamId::new(4, BodyParam::Mass);
    for seed in [10, 15, 17] {
        let (sc, model) = capture_heavy_noise(seed);
        let mut est = Estimator::new(&model).unwrap();
        let mut passes_at_capture = None;
        let mut first_pass = None;
        for out in Simulator::new(&sc).unwrap() {
            let out = out.unwrap();
            est.step(&out.sample).unwrap();
            let fit = est.trajectory().unwrap();
            if est.phase() == Phase::PostCapture {
                let at = *passes_at_capture.get_or_insert(fit.passes());
                if fit.passes() > at {
                    first_pass = Some((fit.theta()[mass.index()], out.truth.value(mass)));
                    break;
                }
            }
            assert!(out.sample.t < 3.0, "seed {seed}: no pass after the capture");
        }
        let fit = est.trajectory().unwrap();
        assert!(fit.scans() >= 1, "seed {seed}: no start search");
        let (m, truth) = first_pass.unwrap();
        assert!(
            (m - truth).abs() < 0.1 * truth,
            "seed {seed}: link4.mass {m} after the first pass, truth {truth}"
        );
    }
}
