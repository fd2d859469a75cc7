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

#[test]
fn a_recorded_run_is_read_back_with_its_summary_and_rows() {
    use ground_monitor::record::{Frame, RecordWriter, Row, Totals};
    let dir = std::env::temp_dir().join(format!("gm_cli_rec_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run_record.postcard");
    let mut w = RecordWriter::new(std::fs::File::create(&path).unwrap(), 3).unwrap();
    w.write(&Frame::Info {
        model_name: "m".into(),
        names: vec!["base.mass".into()],
    })
    .unwrap();
    for k in 0..3u64 {
        w.write(&Frame::Row(Row {
            tick: k,
            t: k as f64 * 0.01,
            phase: 0,
            flags: 0,
            not_excited: 0,
            values: vec![99.0 + k as f64 * 0.5],
            sigmas: vec![1.0],
            truth: Some(vec![100.0]),
            residual_norm: 0.0,
            health: f64::NAN,
            compute_ns: 800,
            latency_ns: 0,
            sensor_to_estimator_ns: 0,
            end_to_end_ns: 0,
        }))
        .unwrap();
    }
    w.finish(&Totals {
        rows: 3,
        ..Default::default()
    })
    .unwrap();
    let csv = dir.join("rows.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_ground_monitor"))
        .arg("--read-record")
        .arg(&path)
        .arg("--rows-csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("run summary: 3 estimates received"), "{text}");
    // 99.0 (1 %), 99.5 (0.5 %), 100.0: inside 1 % from t = 0.01 s, inside 0.2 % from 0.02 s
    let line = text.lines().find(|l| l.starts_with("base.mass")).unwrap();
    assert!(line.contains("0.01 s") && line.contains("0.02 s"), "{line}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(rows.lines().count(), 4);
    assert!(rows
        .lines()
        .nth(2)
        .unwrap()
        .starts_with("1,0.01,0,0,0,NaN,800,"));

    // not a record: the error names the file
    let out = Command::new(env!("CARGO_BIN_EXE_ground_monitor"))
        .arg("--read-record")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rows.csv") && err.contains("frame 0"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
