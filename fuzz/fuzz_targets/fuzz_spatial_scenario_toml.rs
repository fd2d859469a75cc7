//! Any bytes into `SpatialScenario::parse` (docs/SCENARIOS.md, `kind = "spatial"`): no panic;
//! an error names the file; an accepted scenario's a-priori model round-trips through
//! `SpatialModelFile::to_toml`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sensor_sim::spatial::SpatialScenario;
use shared_types::spatial::SpatialModelFile;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/spatial_scenario.toml");
    match SpatialScenario::parse(text, path) {
        Ok(s) => {
            let prior = &s.prior_model;
            let again = SpatialModelFile::parse(&prior.to_toml(), path)
                .expect("prior model to_toml parses");
            assert_eq!(format!("{again:?}"), format!("{prior:?}"));
            assert!(s.output_rate > 0.0 && s.rk4_step > 0.0 && s.duration >= 0.0);
        }
        Err(e) => assert!(e.to_string().contains("fuzz/spatial_scenario.toml")),
    }
});
