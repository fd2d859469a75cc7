//! The post-capture noise scenario of issue 10 (`deploy/scenarios/capture_heavy_noise.toml`) for
//! the trajectory tests: a campaign's draw of it, loaded with its prior model.

use crate::common::PAPER_NOISE;
use sensor_sim::Scenario;
use shared_types::{EstimationMethod, ModelFile};
use std::path::Path;

/// `capture_heavy_noise` with the noise of `seed` (a campaign's draw), and its prior model
/// with `method = "trajectory"` and NOISE.md's noise levels.
pub fn capture_heavy_noise(seed: u64) -> (Scenario, ModelFile) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/capture_heavy_noise.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains("[noise]\nseed = 1\n"));
    let text = text.replace("[noise]\nseed = 1\n", &format!("[noise]\nseed = {seed}\n"));
    let sc = Scenario::parse(&text, Path::new(path)).unwrap();
    let mut model = sc.prior_model();
    model.estimator.method = EstimationMethod::Trajectory;
    model.estimator.noise = Some(PAPER_NOISE);
    (sc, model)
}
