//! Command-line behaviour of the launcher (multi-process runs are in `tests/`).

use std::process::Command;

#[test]
fn replay_requires_a_model_and_scenario_excludes_replay() {
    let out = Command::new(env!("CARGO_BIN_EXE_launcher"))
        .args(["--replay", "s.csv"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--model"));
    let out = Command::new(env!("CARGO_BIN_EXE_launcher"))
        .args([
            "--scenario",
            "a.toml",
            "--replay",
            "s.csv",
            "--model",
            "m.toml",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
}

#[test]
fn a_bad_model_is_reported_before_anything_starts() {
    let dir = std::env::temp_dir().join(format!("launcher_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("bad.toml");
    std::fs::write(&model, "name = \"x\"\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_launcher"))
        .args(["--replay", "s.csv", "--model"])
        .arg(&model)
        .arg("--out")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml"), "{err}");
    assert!(!dir.join("run/estimator.log").exists());
}

/// Each estimator instance of a run writes its outputs in a ring generation of its own, so
/// more restarts than generations - 1 cannot be honoured: refused at the command line, not
/// found out at the 4th crash.
#[test]
fn more_restarts_than_ring_generations_allow_are_refused() {
    let max = robot_ipc::ring::GENERATIONS - 1;
    let out = Command::new(env!("CARGO_BIN_EXE_launcher"))
        .args(["--scenario", "a.toml", "--max-restarts"])
        .arg((max + 1).to_string())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--max-restarts") && err.contains(&format!("not in 0..={max}")),
        "{err}"
    );
}
