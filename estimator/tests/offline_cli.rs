//! `estimator offline` as a user runs it: INTERFACE.md files in, estimates CSV out, clear
//! errors with non-zero exit on bad input.

#[path = "../../estimator_core/tests/common/mod.rs"]
mod common;

use shared_types::{EstimatesTable, SampleLogWriter};
use std::path::Path;
use std::process::Command;

fn write_inputs(dir: &Path, samples: &[shared_types::Sample]) {
    std::fs::write(dir.join("model.toml"), common::MODEL).unwrap();
    let file = std::fs::File::create(dir.join("samples.csv")).unwrap();
    let mut w = SampleLogWriter::new(file, 3, true).unwrap();
    for s in samples {
        w.write(s).unwrap();
    }
    w.finish().unwrap();
}

fn offline(dir: &Path, input: &str, output: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_estimator"))
        .args(["offline", "--model"])
        .arg(dir.join("model.toml"))
        .arg("--input")
        .arg(dir.join(input))
        .arg("--output")
        .arg(dir.join(output))
        .output()
        .unwrap()
}

#[test]
fn writes_one_row_per_sample_in_reported_order_bit_identically() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path(), &common::samples(4000, Some(2000)));
    assert!(offline(dir.path(), "samples.csv", "a.csv").status.success());
    assert!(offline(dir.path(), "samples.csv", "b.csv").status.success());
    let a = std::fs::read(dir.path().join("a.csv")).unwrap();
    assert_eq!(a, std::fs::read(dir.path().join("b.csv")).unwrap());

    let table = EstimatesTable::load(&dir.path().join("a.csv")).unwrap();
    assert_eq!(
        table.names,
        [
            "base.mass",
            "base.izz",
            "link1.mass",
            "link1.izz",
            "link2.mass",
            "link2.izz",
            "link3.mass",
            "link3.izz"
        ]
    );
    assert_eq!(table.rows.len(), 4000);
    assert_eq!(table.t[1999], 1999.0 * 0.01);
    let truth = common::truth(true);
    let last = table.rows.last().unwrap();
    for (j, name) in table.names.iter().enumerate() {
        let id = common::model().robot.parse_param(name).unwrap();
        let err = (last[j] - truth[id.index()]) / truth[id.index()];
        assert!(err.abs() < 1e-6, "{name}: {err:e}");
    }
    // shortest round-trip numbers: re-formatting a parsed value gives the same text
    let text = String::from_utf8(a).unwrap();
    let field = text.lines().nth(500).unwrap().split(',').nth(3).unwrap();
    assert_eq!(field.parse::<f64>().unwrap().to_string(), field);
}

#[test]
fn bad_input_exits_non_zero_naming_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path(), &common::samples(50, None));
    let text = std::fs::read_to_string(dir.path().join("samples.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<&str> = lines[7].split(',').collect();
    fields[10] = "nan"; // dq1
    lines[7] = fields.join(",");
    std::fs::write(dir.path().join("bad.csv"), lines.join("\n")).unwrap();
    let out = offline(dir.path(), "bad.csv", "e.csv");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.csv") && err.contains("line 8") && err.contains("column dq1"),
        "{err}"
    );

    let out = offline(dir.path(), "missing.csv", "e.csv");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.csv"));

    // a commanded torque beyond the actuator's range (a finite, plausible-looking number)
    let mut fields: Vec<String> = text
        .lines()
        .nth(12)
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    let tau1: f64 = fields[22].parse().unwrap();
    let saturated = 510.0 + tau1.abs();
    fields[22] = format!("{saturated}");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[12] = fields.join(",");
    std::fs::write(dir.path().join("saturated.csv"), lines.join("\n")).unwrap();
    let limits = "\n[estimator.sensor_range]\njoint_torque = 500.0\njoint_rate = 10.0\n";
    std::fs::write(
        dir.path().join("model.toml"),
        format!("{}{limits}", common::MODEL),
    )
    .unwrap();
    let ok = offline(dir.path(), "samples.csv", "e.csv");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let out = offline(dir.path(), "saturated.csv", "e.csv");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("saturated.csv")
            && err.contains("line 13")
            && err.contains(&format!("tau1 = {saturated}"))
            && err.contains("beyond the sensor range 500 (estimator.sensor_range.joint_torque)"),
        "{err}"
    );
    std::fs::write(
        dir.path().join("model.toml"),
        format!("{}{}", common::MODEL, limits.replace("500.0", "-1.0")),
    )
    .unwrap();
    let out = offline(dir.path(), "samples.csv", "e.csv");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("estimator.sensor_range.joint_torque = -1"),
        "{err}"
    );

    std::fs::write(
        dir.path().join("model.toml"),
        common::MODEL.replace("mass = 12.0", "mass = 0.0"),
    )
    .unwrap();
    let out = offline(dir.path(), "samples.csv", "e.csv");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("model.toml") && err.contains("(link2).mass = 0"),
        "{err}"
    );
}
