//! Any bytes into `SpatialModelFile::parse` (INTERFACE.md Extensions, `kind = "spatial"`): no
//! panic; an error names the file; an accepted model round-trips through `to_toml` unchanged.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shared_types::spatial::SpatialModelFile;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/spatial_model.toml");
    match SpatialModelFile::parse(text, path) {
        Ok(m) => {
            let again =
                SpatialModelFile::parse(&m.to_toml(), path).expect("to_toml output parses");
            assert_eq!(format!("{again:?}"), format!("{m:?}"));
        }
        Err(e) => assert!(e.to_string().contains("fuzz/spatial_model.toml")),
    }
});
