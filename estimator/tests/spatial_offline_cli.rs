//! `estimator offline` on a spatial model and log, as a user runs it: the estimates CSV in the
//! INTERFACE.md form converges to the simulator's truth, and bad input is refused naming the
//! file, line and field.

use sensor_sim::spatial::{simulate_spatial_to_dir, SpatialScenario};
use shared_types::EstimatesTable;
use std::path::Path;
use std::process::Command;

fn offline(dir: &Path, model: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_estimator"))
        .args(["offline", "--model"])
        .arg(dir.join(model))
        .arg("--input")
        .arg(dir.join("samples.csv"))
        .arg("--output")
        .arg(dir.join("estimates.csv"))
        .output()
        .unwrap()
}

#[test]
fn offline_estimates_a_spatial_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/spatial/small.toml"
    );
    let sc = SpatialScenario::load(Path::new(path)).unwrap();
    simulate_spatial_to_dir(&sc, dir.path()).unwrap();
    let out = offline(dir.path(), "model.toml");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = EstimatesTable::load(&dir.path().join("estimates.csv")).unwrap();
    assert_eq!(table.rows.len(), 801);
    assert_eq!(table.names[0], "link2.mass");
    assert_eq!(table.names.len(), 10);
    let last = table.rows.last().unwrap();
    let mass = last[table.column("link2.mass").unwrap()];
    assert!(
        (mass - 50.0).abs() < 1e-6 * 50.0,
        "link2 + payload mass {mass}"
    );
    let before = &table.rows[399];
    let mass = before[table.column("link2.mass").unwrap()];
    assert!(
        (mass - 10.0).abs() < 1e-6 * 10.0,
        "pre-capture link2 mass {mass}"
    );

    // --sigmas: the same layout, the RLS's sigmas (P times the residual variance); with
    // [estimator.noise] the noise-weighted estimator's, which on this noise-free log must
    // cover the truth
    let sigmas = |model: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_estimator"))
            .args(["offline", "--model"])
            .arg(dir.path().join(model))
            .arg("--input")
            .arg(dir.path().join("samples.csv"))
            .arg("--output")
            .arg(dir.path().join("estimates.csv"))
            .arg("--sigmas")
            .arg(dir.path().join("sigmas.csv"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success() && !err.contains("warning"), "{err}");
        (
            EstimatesTable::load(&dir.path().join("estimates.csv")).unwrap(),
            EstimatesTable::load(&dir.path().join("sigmas.csv")).unwrap(),
        )
    };
    let (_, plain) = sigmas("model.toml");
    assert_eq!(plain.names, table.names);
    assert_eq!(plain.rows.len(), 801);
    assert!(plain.rows[399].iter().all(|s| s.is_finite() && *s >= 0.0));
    let model = std::fs::read_to_string(dir.path().join("model.toml")).unwrap();
    let noisy = model.replace(
        "forgetting = 1.0\n",
        "forgetting = 1.0\n\n[estimator.noise]\nq = 1e-5\ndq = 1e-5\nddq = 1e-5\nattitude = 1e-5\n",
    );
    assert_ne!(noisy, model);
    std::fs::write(dir.path().join("noisy.toml"), noisy).unwrap();
    let (estimates, sigma) = sigmas("noisy.toml");
    assert_eq!(sigma.names, table.names);
    let (e, s) = (estimates.rows.last().unwrap(), sigma.rows.last().unwrap());
    let col = table.column("link2.mass").unwrap();
    assert!(
        s[col] > 0.0 && s[col] < 1e-2,
        "link2 + payload mass sigma {}",
        s[col]
    );
    assert!(
        (e[col] - 50.0).abs() < 4.0 * s[col],
        "{} +- {}",
        e[col],
        s[col]
    );

    // the bound of the spatial output-error model: every reported parameter, positive
    // and finite before the capture and at the end, the end link's mass bound below the noise-weighted
    // RLS's sigma (the output error uses the whole trajectory); without noise: refused
    let crb = |model: &str| {
        Command::new(env!("CARGO_BIN_EXE_estimator"))
            .args(["crb", "--model"])
            .arg(dir.path().join(model))
            .arg("--input")
            .arg(dir.path().join("samples.csv"))
            .arg("--output")
            .arg(dir.path().join("crb.csv"))
            .args(["--every", "2"])
            .output()
            .unwrap()
    };
    let out = crb("noisy.toml");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bound = EstimatesTable::load(&dir.path().join("crb.csv")).unwrap();
    assert_eq!(bound.names, table.names);
    assert_eq!(bound.t.first(), Some(&2.0));
    assert_eq!(bound.t.last(), Some(&8.0));
    for (t, row) in bound.t.iter().zip(&bound.rows) {
        if *t < 4.0 || *t == 8.0 {
            assert!(
                row.iter().all(|v| v.is_finite() && *v > 0.0),
                "t = {t}: {row:?}"
            );
        }
    }
    let b = bound.rows.last().unwrap();
    assert!(b[col] < s[col], "bound {} vs RLS sigma {}", b[col], s[col]);
    let out = crb("model.toml");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("model.toml") && err.contains("noise"),
        "{err}"
    );

    // an unidentifiable set, a planar log, a broken row
    let model = std::fs::read_to_string(dir.path().join("model.toml")).unwrap();
    let both = model.replacen(
        "estimate = [\"link2.mass\"",
        "estimate = [\"link1.mass\", \"link1.com_x\", \"link1.com_y\", \"link1.com_z\", \"link1.ixx\", \"link1.iyy\", \"link1.izz\", \"link1.ixy\", \"link1.ixz\", \"link1.iyz\", \"link2.mass\"",
        1,
    );
    std::fs::write(dir.path().join("both.toml"), both).unwrap();
    let ident = |model: &str| {
        Command::new(env!("CARGO_BIN_EXE_estimator"))
            .args(["identifiability", "--model"])
            .arg(dir.path().join(model))
            .output()
            .unwrap()
    };
    let out = ident("model.toml");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("rank 24"), "{text}");
    assert_eq!(
        text.matches("a point mass at the joint").count(),
        2,
        "{text}"
    );
    assert!(
        text.contains("every phase's unknowns are identifiable"),
        "{text}"
    );
    let out = ident("both.toml");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be identified"));
    let out = offline(dir.path(), "both.toml");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("both.toml") && err.contains("cannot be identified"),
        "{err}"
    );
    let log = std::fs::read_to_string(dir.path().join("samples.csv")).unwrap();
    let mut lines: Vec<&str> = log.lines().collect();
    let broken = lines[5].replacen(',', ",x", 1);
    lines[5] = &broken;
    std::fs::write(dir.path().join("samples.csv"), lines.join("\n")).unwrap();
    let out = offline(dir.path(), "model.toml");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("samples.csv")
            && err.contains("line 6")
            && err.contains("column x"),
        "{err}"
    );
}
