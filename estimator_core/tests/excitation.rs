//! The not-excited flag (`identifiability`) on the README's main job
//! (`deploy/scenarios/full_capture_medium.toml`, paper Fig. 2, medium debris, noise-free, data
//! from the independent Newton-Euler simulator): flagged before the data inform the
//! parameters, cleared once they do, in both phases. (With the old test `P_jj / p0 >= 0.5`
//! base.mass and base.izz stayed flagged to the end although their estimates were exact.)

use estimator_core::Estimator;
use sensor_sim::{Scenario, SimOutput, Simulator};
use std::path::PathBuf;

/// Measured: every parameter clear from 4.2 s (pre-capture) and from 32.2 s (post-capture),
/// to the end; flagged at the first sample and right after the capture.
#[test]
fn the_main_job_clears_the_flag_once_excited_in_both_phases() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios/full_capture_medium.toml");
    let sc = Scenario::load(&path).unwrap();
    let mut est = Estimator::new(&sc.prior_model()).unwrap();
    let mut flagged_at = Vec::new();
    let mut first = None;
    for o in Simulator::new(&sc).unwrap() {
        let SimOutput { sample, .. } = o.unwrap();
        let report = est.step(&sample).unwrap();
        let mask = est.not_excited_mask();
        assert_eq!(report.not_excited, mask.count_ones() as usize);
        first.get_or_insert(mask);
        if mask != 0 {
            flagged_at.push(sample.t);
        }
    }
    assert_ne!(first, Some(0), "flagged before the data inform anything");
    let last_pre = flagged_at
        .iter()
        .copied()
        .filter(|&t| t < 30.0)
        .fold(0.0, f64::max);
    let last_post = flagged_at.iter().copied().fold(0.0, f64::max);
    println!("last flagged: {last_pre} s pre-capture, {last_post} s post-capture");
    assert!(
        flagged_at.iter().any(|&t| t >= 30.0),
        "flagged after the capture"
    );
    assert!(last_pre < 10.0, "pre-capture flagged until {last_pre} s");
    assert!(last_post < 36.0, "post-capture flagged until {last_post} s");
}
