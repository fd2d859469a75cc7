//! Command-line behaviour of the `ground_monitor` binary.

use std::process::Command;

#[test]
fn without_an_estimator_it_gives_up_after_the_startup_timeout_and_says_why() {
    let prefix = format!("gm_cli_{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_ground_monitor"))
        .args([
            "--plain",
            "--startup-timeout",
            "0.2",
            "--iox-prefix",
            &prefix,
        ])
        .arg("--out-dir")
        .arg(std::env::temp_dir().join(&prefix))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("space_robot/estimator/estimates"), "{err}");
}

#[test]
fn a_bad_prefix_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_ground_monitor"))
        .args(["--iox-prefix", "a/b"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"a/b\""));
}
