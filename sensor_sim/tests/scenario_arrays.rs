//! Regression (found by `prop_scenario.rs`): fixed-length arrays with extra elements were
//! silently truncated by serde's `[f64; N]` over toml 0.8 (`base = [0, 0, 0, 0]` read as
//! `[0, 0, 0]`). Every such key now rejects a wrong length, naming the line.

use sensor_sim::Scenario;
use std::path::Path;

const SHIPPED: &str = include_str!("../../deploy/scenarios/full_capture_medium.toml");

fn error_of(from: &str, to: &str) -> String {
    assert!(SHIPPED.contains(from), "{from}");
    Scenario::parse(&SHIPPED.replace(from, to), Path::new("bad.toml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn arrays_of_the_wrong_length_are_rejected() {
    assert!(Scenario::parse(SHIPPED, Path::new("ok.toml")).is_ok());
    for (from, to, len) in [
        ("base = [0.0, 0.0, 0.0]", "base = [0.0, 0.0, 0.0, 0.0]", 4),
        ("base = [0.0, 0.0, 0.0]", "base_deg = [0.0, 0.0]", 2),
        (
            "base = [0.0, 0.0, 0.0]",
            "base = [0.0, 0.0, 0.0]\nbase_rate = [1.0, 2.0, 3.0, 4.0]",
            4,
        ),
        ("velocity = [0.0, 0.0, 0.0]", "velocity = [0.0, 0.0]", 2),
        (
            "com = [2.536924342105263, 0.8196929824561404]",
            "com = [2.5, 0.8, 0.1]",
            3,
        ),
        (
            "com = [1.0, 0.0]\njoint = [2.0, 0.0]\n\n[[robot.bodies]]\nname = \"link2\"",
            "com = [1.0, 0.0, 0.0]\njoint = [2.0, 0.0]\n\n[[robot.bodies]]\nname = \"link2\"",
            3,
        ),
        (
            "com = { \"link4\" = [2.5, 0.8] }",
            "com = { \"link4\" = [2.5, 0.8, 9.0] }",
            3,
        ),
    ] {
        let e = error_of(from, to);
        assert!(
            e.contains("bad.toml")
                && e.contains("TOML parse error at line")
                && e.contains(&format!(
                    "invalid length {len}, expected an array of exactly"
                )),
            "{to}: {e}"
        );
    }
    let e = error_of(
        "[estimator]\n",
        "[estimator]\nprior_com = { \"link1\" = [1.0, 0.0, 0.0] }\n",
    );
    assert!(e.contains("invalid length 3"), "{e}");
}
