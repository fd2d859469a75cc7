//! `estimator offline` as a user runs it: INTERFACE.md files in, estimates CSV out, clear
//! errors with non-zero exit on bad input.

#[path = "../../estimator_core/tests/common/mod.rs"]
mod common;

use shared_types::{EstimatesTable, SampleLogWriter};
use std::path::Path;
use std::process::Command;

fn write_inputs(dir: &Path, samples: &[shared_types::Sample]) {
    std::fs::write(dir.join("model.toml"), common::MODEL).unwrap();
    write_log(&dir.join("samples.csv"), samples, true);
}

fn write_log(path: &Path, samples: &[shared_types::Sample], with_gripper: bool) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = SampleLogWriter::new(file, 3, with_gripper).unwrap();
    for s in samples {
        w.write(s).unwrap();
    }
    w.finish().unwrap();
}

fn offline(dir: &Path, input: &str, output: &str) -> std::process::Output {
    offline_with(dir, input, output, &[])
}

fn offline_with(dir: &Path, input: &str, output: &str, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_estimator"))
        .args(["offline", "--model"])
        .arg(dir.join("model.toml"))
        .arg("--input")
        .arg(dir.join(input))
        .arg("--output")
        .arg(dir.join(output))
        .args(extra)
        .output()
        .unwrap()
}

/// `estimator offline --sigmas s.csv` of `samples.csv` with `model.toml` in `dir` into
/// `e.csv`, asserted to succeed (`what` names the run): the estimates, the sigmas and stderr.
fn offline_with_sigmas(dir: &Path, what: &str) -> (EstimatesTable, EstimatesTable, String) {
    let out = offline_with(
        dir,
        "samples.csv",
        "e.csv",
        &["--sigmas", dir.join("s.csv").to_str().unwrap()],
    );
    let err = stderr(&out);
    assert!(out.status.success(), "{what}: {err}");
    let estimates = EstimatesTable::load(&dir.join("e.csv")).unwrap();
    let sigmas = EstimatesTable::load(&dir.join("s.csv")).unwrap();
    (estimates, sigmas, err)
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn writes_one_row_per_sample_in_reported_order_bit_identically() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path(), &common::samples(4000, Some(2000)));
    let first = offline(dir.path(), "samples.csv", "a.csv");
    assert!(first.status.success());
    // a sound run has nothing to warn about
    assert!(!stderr(&first).contains("warning"), "{}", stderr(&first));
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
        // measured 1.7e-12 (exact data)
        assert!(err.abs() < 1e-11, "{name}: {err:e}");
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

/// `--sigmas`: the header and t column of estimates.csv, each value the estimator's own sigma;
/// 0 for the parameters held known after the capture; estimates.csv itself unchanged by it.
#[test]
fn sigmas_csv_has_the_estimates_rows_with_each_sigma() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path(), &common::samples(3000, Some(1500)));
    assert!(offline(dir.path(), "samples.csv", "plain.csv")
        .status
        .success());
    for (model, name) in [
        (common::MODEL.to_string(), "unit-weight"),
        (
            format!("{}{}", common::MODEL, common::NOISE),
            "noise-weighted",
        ),
    ] {
        std::fs::write(dir.path().join("model.toml"), &model).unwrap();
        let (est, sig, err) = offline_with_sigmas(dir.path(), name);
        assert!(err.contains("sigmas -> "), "{err}");
        assert_eq!((&sig.names, &sig.t), (&est.names, &est.t), "{name}");
        let held: Vec<usize> = ["link1.mass", "link1.izz", "link2.mass", "link2.izz"]
            .iter()
            .map(|n| sig.column(n).unwrap())
            .collect();
        for (i, row) in sig.rows.iter().enumerate() {
            for (j, &s) in row.iter().enumerate() {
                // the gripper closes at row 1500; the capture is where it has held for the
                // default 3 samples
                let captured = 1500 + shared_types::DEFAULT_GRIPPER_DEBOUNCE as usize - 1;
                if i >= captured && held.contains(&j) {
                    assert_eq!(s, 0.0, "{name}: row {i} {} held known", sig.names[j]);
                } else {
                    assert!(s > 0.0 && s.is_finite(), "{name}: row {i} col {j}: {s}");
                }
            }
        }
        // converged on exact data: the sigmas at the end are small against the values
        let (last_e, last_s) = (est.rows.last().unwrap(), sig.rows.last().unwrap());
        for j in 0..est.names.len() {
            assert!(last_s[j] < 1e-3 * last_e[j], "{name}: {}", est.names[j]);
        }
    }
    // without --sigmas the estimates are the same bytes as with it (unit-weight model)
    std::fs::write(dir.path().join("model.toml"), common::MODEL).unwrap();
    let out = offline_with(
        dir.path(),
        "samples.csv",
        "with.csv",
        &["--sigmas", dir.path().join("s.csv").to_str().unwrap()],
    );
    assert!(out.status.success());
    assert_eq!(
        std::fs::read(dir.path().join("plain.csv")).unwrap(),
        std::fs::read(dir.path().join("with.csv")).unwrap()
    );
}

/// Runs that succeed but should not be trusted exit 0 and say why on stderr: no gripper
/// column with a post-capture section, no excitation at all, non-physical estimates.
#[test]
fn doubtful_runs_exit_zero_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path(), &common::samples(1200, None));

    // a post-capture section, but no gripper column in the log
    write_log(
        &dir.path().join("no_gripper.csv"),
        &common::samples(1200, None),
        false,
    );
    let out = offline(dir.path(), "no_gripper.csv", "e.csv");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning: the model has an [estimator.post_capture] section but the sample log has no `gripper` column"),
        "{err}"
    );
    assert_eq!(err.matches("warning").count(), 1, "{err}");
    // with the column (never closed) there is nothing to say
    let out = offline(dir.path(), "samples.csv", "e.csv");
    assert!(!stderr(&out).contains("warning"), "{}", stderr(&out));

    // at rest, no torques: the regressor is zero, nothing can be learnt
    let mut rest = common::samples(600, None);
    for s in &mut rest {
        s.q = rest_pose();
        s.dq = [0.0; shared_types::MAX_DOF];
        s.ddq = [0.0; shared_types::MAX_DOF];
        s.tau = [0.0; shared_types::MAX_DOF];
    }
    write_log(&dir.path().join("rest.csv"), &rest, true);
    let out = offline(dir.path(), "rest.csv", "e.csv");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning: no excitation at all in the pre-capture phase: the prior's share of the variance of base.mass, base.izz, link1.mass"),
        "{err}"
    );

    // the torques reversed: the data imply negative masses and inertias
    let mut reversed = common::samples(1200, None);
    for s in &mut reversed {
        for f in &mut s.tau {
            *f = -*f;
        }
    }
    write_log(&dir.path().join("reversed.csv"), &reversed, true);
    let out = offline(dir.path(), "reversed.csv", "e.csv");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning: non-physical estimates (a mass or izz <= 0) in ")
            && err.contains(" of 1200 rows, the first at t = ")
            && err.contains("at the last row: base.mass = -"),
        "{err}"
    );
}

fn rest_pose() -> [f64; shared_types::MAX_DOF] {
    let mut q = [0.0; shared_types::MAX_DOF];
    q[..6].copy_from_slice(&[0.1, -0.2, 0.3, 0.5, -0.4, 0.6]);
    q
}

/// The CoM as an unknown through the CLI: `link3.com_x`, `link3.com_y` in the post-capture
/// estimate (guess far off) become estimates.csv and sigmas.csv columns holding the CoM in m,
/// converged to the truth (0.9, 0.3) m; a model asking for a CoM without its izz is refused.
#[test]
fn com_columns_hold_the_estimated_com() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path(), &common::samples(4000, Some(2000)));
    let model = common::model_text_with_link3_com_unknown([0.4, -0.2]);
    std::fs::write(dir.path().join("model.toml"), &model).unwrap();
    let (table, sigmas, _) = offline_with_sigmas(dir.path(), "CoM unknown");
    let col = |n: &str| table.names.iter().position(|c| c == n).unwrap();
    let (cx, cy) = (col("link3.com_x"), col("link3.com_y"));
    assert_eq!(&table.names[8..], ["link3.com_x", "link3.com_y"]);
    // pre-capture the CoM is held known (sigma 0) at the model's [0.5, 0.0]
    assert_eq!((table.rows[1000][cx], table.rows[1000][cy]), (0.5, 0.0));
    assert_eq!(sigmas.rows[1000][cx], 0.0);
    let last = table.rows.last().unwrap();
    // measured below 1e-10 m (exact data)
    assert!(
        (last[cx] - 0.9).abs() < 1e-8 && (last[cy] - 0.3).abs() < 1e-8,
        "{last:?}"
    );
    assert!(sigmas.rows.last().unwrap()[cx] > 0.0);

    std::fs::write(
        dir.path().join("model.toml"),
        model.replace(", \"link3.izz\", \"link3.com_x\"", ", \"link3.com_x\""),
    )
    .unwrap();
    let out = offline(dir.path(), "samples.csv", "f.csv");
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(
        e.contains("model.toml") && e.contains("\"link3.com_x\" is estimated but \"link3.izz\""),
        "{e}"
    );
}
