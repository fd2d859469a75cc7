//! Command-line behaviour of `sensor_sim run` / `sensor_sim replay`.

use std::process::Command;

#[test]
fn replay_of_a_missing_log_names_the_file() {
    let out = Command::new(env!("CARGO_BIN_EXE_sensor_sim"))
        .args([
            "replay",
            "--input",
            "/nonexistent/samples.csv",
            "--mode",
            "lockstep",
        ])
        .args(["--iox-prefix", &format!("ss_cli_{}", std::process::id())])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/samples.csv"), "{err}");
}

#[test]
fn run_without_an_estimator_times_out_and_says_so() {
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios/case2_postcapture_medium.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_sensor_sim"))
        .args([
            "run",
            "--mode",
            "lockstep",
            "--startup-timeout",
            "0.3",
            "--scenario",
        ])
        .arg(scenario)
        .args(["--iox-prefix", &format!("ss_cli2_{}", std::process::id())])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("estimator"), "{err}");
}
