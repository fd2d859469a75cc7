//! The `paper_runs` example's command line: `--help` is help, not a scenario file name, and a
//! scenario that cannot be run is an error in the exit status.

use std::path::PathBuf;
use std::process::Command;

/// `target/<profile>/examples/paper_runs`, built by `cargo test` with the tests.
fn paper_runs() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(|d| d.parent()).unwrap();
    let p = dir.join("examples").join("paper_runs");
    assert!(p.is_file(), "{} not built", p.display());
    p
}

#[test]
fn help_and_version_are_answered_not_read_as_scenarios() {
    let out = Command::new(paper_runs()).arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Usage: paper_runs"), "{text}");
    assert!(text.contains("--forgetting <LAMBDA>"), "{text}");
    assert!(text.contains("--prefilter <HZ>"), "{text}");
    let out = Command::new(paper_runs()).arg("-V").output().unwrap();
    assert!(out.status.success());
    // an unknown option is refused, not taken for a file
    let out = Command::new(paper_runs()).arg("--bogus").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = Command::new(paper_runs())
        .args(["--forgetting", "1.5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--forgetting"));
}

#[test]
fn a_scenario_that_cannot_be_run_fails_the_command_naming_it() {
    let out = Command::new(paper_runs())
        .arg("/nonexistent/scenario.toml")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/scenario.toml"), "{err}");
}
