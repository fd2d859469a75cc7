//! Issue 10: the trajectory fit's own sigma is honest or withheld, also during its bootstrap.
//! On `capture_heavy_noise` (the heavy debris caught at 1 s, arm 4 + debris restarting 170x
//! off in mass, NOISE.md's noise) the post-capture bootstrap walks the debris mass in at the
//! trust radius for ~1-2 s; the covariance of such a pass is the curvature at an iterate far
//! from the data's solution and said nothing of its error (up to thousands of its sigmas; a
//! campaign's ANEES 35-5e8 at 1-2 s after the capture). A sigma is now reported only from a
//! pass that matches the data with a full Gauss-Newton step (`TrajectoryEstimator::
//! sigma_known`), and withheld (infinite) otherwise.

mod capture_common;
mod common;

use capture_common::capture_heavy_noise;
use estimator_core::{Estimator, Phase};
use sensor_sim::Simulator;

/// After every pass of seeds 1-5 up to 4 s after the capture, each estimated parameter's
/// reported sigma is either withheld (infinite) or covers its error within 5 sigma (a normal
/// error beyond 5 sigma: 6e-7 per value; ~100 values checked); and by 4 s after the capture
/// every sigma is reported (withholding is not the whole story).
#[test]
fn a_reported_sigma_covers_the_error_at_every_pass_of_the_bootstrap() {
    let mut checked = 0;
    for seed in 1..=5 {
        let (sc, model) = capture_heavy_noise(seed);
        let mut est = Estimator::new(&model).unwrap();
        let mut passes = 0;
        let mut withheld_after_capture = 0;
        for out in Simulator::new(&sc).unwrap() {
            let out = out.unwrap();
            if out.sample.t > 5.0 + 1e-9 {
                break;
            }
            est.step(&out.sample).unwrap();
            let t = est.trajectory().unwrap();
            if t.passes() == passes {
                continue;
            }
            passes = t.passes();
            for (j, id) in est.reported_params().to_vec().into_iter().enumerate() {
                let sd = est.sigmas()[j];
                if sd == 0.0 {
                    // held known in this phase
                    continue;
                }
                let (e, truth) = (est.estimates()[j], out.truth.value(id));
                let name = model.robot.param_name(id);
                if sd.is_infinite() {
                    withheld_after_capture += usize::from(est.phase() == Phase::PostCapture);
                    continue;
                }
                checked += 1;
                assert!(
                    (e - truth).abs() < 5.0 * sd,
                    "seed {seed}, t = {}: {name} = {e} against the truth {truth}: {:.1} of \
                     its sigma {sd} (health {:?})",
                    out.sample.t,
                    (e - truth).abs() / sd,
                    t.health()
                );
            }
        }
        assert_eq!(est.phase(), Phase::PostCapture);
        assert!(
            est.trajectory().unwrap().sigma_known() && est.sigmas().iter().all(|s| s.is_finite()),
            "seed {seed}: sigmas still withheld 4 s after the capture: {:?}",
            est.sigmas()
        );
        // the bootstrap after the capture withholds them for a while
        assert!(withheld_after_capture > 0, "seed {seed}");
    }
    // (measured: 104)
    assert!(checked > 50, "{checked} sigmas checked");
}
