//! A short noisy scenario for the campaign tests: the paper's run 4 (accelerometer noise,
//! post-capture medium debris, 4 unknowns) cut to 2 s.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub fn scenario_text() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/noise_accel_10ug.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains("duration = 20.0"));
    text.replace("duration = 20.0", "duration = 2.0")
}

pub fn write_scenario(dir: &Path) -> PathBuf {
    let p = dir.join("short.toml");
    std::fs::write(&p, scenario_text()).unwrap();
    p
}
