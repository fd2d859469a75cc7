//! Any bytes into `Scenario::parse`: no panic; an error names the file; an accepted scenario's
//! a-priori model round-trips through `ModelFile::to_toml`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sensor_sim::Scenario;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/scenario.toml");
    match Scenario::parse(text, path) {
        Ok(s) => {
            let prior = s.prior_model();
            let again = shared_types::ModelFile::parse(&prior.to_toml(), path)
                .expect("prior model to_toml parses");
            assert_eq!(format!("{again:?}"), format!("{prior:?}"));
            assert!(s.steps_per_output >= 1 && s.n_outputs >= 1);
        }
        Err(e) => assert!(e.to_string().contains("fuzz/scenario.toml")),
    }
});
