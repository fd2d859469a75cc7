//! A spatial robot through the three real processes (INTERFACE.md Extensions, issue 12 item 5):
//! the small spatial scenario (2 joints on a 6-DOF base, capture at 4 s) simulated live by
//! `sensor_sim run` in lockstep through the launcher (what `deploy/run` executes), and its
//! sample log replayed: the estimates the monitor records are byte-identical to `estimator
//! offline` on the same log, every row carries the 3-D truth, and the post-capture estimates
//! reach the lumped end body's parameters.

use std::path::Path;
use std::process::{Command, Stdio};
use system_tests::{bin, offline, prefix, read, read_run_record, scenario, scratch, simulate};

fn launcher(out: &Path, prefix: &str) -> Command {
    let mut c = Command::new(bin("launcher"));
    c.arg("--out")
        .arg(out)
        .arg("--iox-prefix")
        .arg(prefix)
        .arg("--plain")
        .arg("--no-figures")
        .arg("--mode")
        .arg("lockstep")
        .stdin(Stdio::null());
    c
}

/// Runs the launcher to success; returns its standard output (the monitor's plain console).
fn run_ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "launcher failed: {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_spatial_scenario_in_lockstep_equals_offline_and_carries_the_3d_truth() {
    let dir = scratch("spatial");
    let sc = scenario("spatial/small");
    let out = dir.join("run");
    run_ok(
        launcher(&out, &prefix("spatial"))
            .arg("--scenario")
            .arg(&sc),
    );
    let sim = dir.join("sim");
    simulate(&sc, &sim);
    // the published samples are the simulator's, the estimates the offline core's
    assert_eq!(
        read(&out.join("samples.csv")),
        read(&sim.join("samples.csv"))
    );
    assert_eq!(read(&out.join("model.toml")), read(&sim.join("model.toml")));
    let est = read(&out.join("estimates.csv"));
    let off = offline(
        &out.join("model.toml"),
        &out.join("samples.csv"),
        &dir.join("offline.csv"),
    );
    assert_eq!(est, off, "lockstep estimates differ from estimator offline");
    assert_eq!(est.lines().count(), 802);
    assert!(
        est.starts_with("t,link2.mass,link2.com_x,link2.com_y,link2.com_z,link2.ixx,"),
        "{}",
        est.lines().next().unwrap()
    );

    let sigmas_csv = dir.join("offline_sigmas.csv");
    let status = Command::new(bin("estimator"))
        .args(["offline", "--model"])
        .arg(out.join("model.toml"))
        .arg("--input")
        .arg(out.join("samples.csv"))
        .arg("--output")
        .arg(dir.join("offline_with_sigmas.csv"))
        .arg("--sigmas")
        .arg(&sigmas_csv)
        .status()
        .unwrap();
    assert!(status.success());
    let offline_sigmas: Vec<Vec<f64>> = read(&sigmas_csv)
        .lines()
        .skip(1)
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(offline_sigmas.iter().flatten().all(|s| s.is_finite()));

    // the record: every row with the truth of its parameters, the capture at the third
    // closed sample (the gripper closes at 4 s; gripper_debounce_samples = 3)
    let rec = read_run_record(&out.join("run_record.postcard"));
    assert_eq!(rec.rows.len(), 801);
    let totals = rec.totals.as_ref().expect("an end frame");
    let tc = totals.capture_t.expect("a capture");
    assert!((tc - 4.02).abs() < 1e-9, "capture at {tc}");
    let (tnames, _) = system_tests::last_row(&sim.join("truth.csv"));
    let truth_rows: Vec<Vec<f64>> = read(&sim.join("truth.csv"))
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    for (i, r) in rec.rows.iter().enumerate() {
        let tr = r
            .truth
            .as_ref()
            .unwrap_or_else(|| panic!("row {i} has no truth"));
        for (j, name) in rec.names.iter().enumerate() {
            let k = tnames.iter().position(|n| n == name).unwrap();
            assert_eq!(tr[j], truth_rows[i][k], "row {i}, {name}");
        }
        // the sigmas are the core's, as `estimator offline --sigmas` writes them
        assert_eq!(r.sigmas, offline_sigmas[i], "row {i}");
    }
    // noise-free: the lumped end body's mass and CoM within 1 % at the end (4 s after the
    // capture)
    let last = rec.rows.last().unwrap();
    let tr = last.truth.as_ref().unwrap();
    for (j, name) in rec.names.iter().enumerate().take(4) {
        let err = (last.values[j] - tr[j]).abs() / tr[j].abs().max(0.05);
        assert!(err < 0.01, "{name}: {} vs {}", last.values[j], tr[j]);
    }
    let summary = read(&out.join("summary.txt"));
    assert!(summary.contains("link2.iyz"), "{summary}");
}

#[test]
fn a_spatial_scenario_runs_in_realtime_too() {
    // 8 s on the wall clock at 100 Hz; a loaded machine may lose ticks in realtime, so only
    // the run and the capture are checked here (lockstep is exact above)
    let dir = scratch("spatialrt");
    let out = dir.join("run");
    let c = launcher(&out, &prefix("spatialrt"));
    let args: Vec<_> = c.get_args().map(|a| a.to_os_string()).collect();
    let mut rt = Command::new(c.get_program());
    for a in args {
        rt.arg(if a == "lockstep" {
            "realtime".into()
        } else {
            a
        });
    }
    let console = run_ok(rt.arg("--scenario").arg(scenario("spatial/small")));
    // the monitor's console shows the 3-D parameters, with their errors against the truth
    assert!(
        console.contains(" link2.ixy=") && console.contains(" link2.com_z="),
        "{console}"
    );
    let rec = read_run_record(&out.join("run_record.postcard"));
    assert!(rec.rows.len() > 400, "{} rows", rec.rows.len());
    assert_eq!(rec.names.len(), 10);
    assert!(rec.rows.iter().any(|r| r.phase == 1), "no post-capture row");
}

#[test]
fn a_replayed_spatial_log_gives_the_offline_result() {
    let dir = scratch("spatialreplay");
    let sim = dir.join("sim");
    simulate(&scenario("spatial/small"), &sim);
    let out = dir.join("run");
    run_ok(
        launcher(&out, &prefix("spatialreplay"))
            .arg("--replay")
            .arg(sim.join("samples.csv"))
            .arg("--model")
            .arg(sim.join("model.toml")),
    );
    assert_eq!(
        read(&out.join("samples.csv")),
        read(&sim.join("samples.csv"))
    );
    let off = offline(
        &sim.join("model.toml"),
        &sim.join("samples.csv"),
        &dir.join("offline.csv"),
    );
    assert_eq!(read(&out.join("estimates.csv")), off);
}

#[test]
fn a_planar_model_against_a_spatial_scenario_is_refused_before_anything_runs() {
    let dir = scratch("spatialkind");
    let planar = dir.join("planar_model.toml");
    system_tests::run_ok(
        Command::new(bin("sensor_sim"))
            .arg("model")
            .arg("--scenario")
            .arg(scenario("case1_precapture"))
            .arg("--output")
            .arg(&planar),
    );
    let o = launcher(&dir.join("run"), &prefix("spatialkind"))
        .arg("--scenario")
        .arg(scenario("spatial/small"))
        .arg("--model")
        .arg(&planar)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("planar") && err.contains("spatial"), "{err}");
}
