//! Input validation at the IPC boundary, end to end with the real binaries: a lockstep replay
//! in which `sensor_sim --poison-every 100` poisons one value (NaN, inf, -inf, out of range,
//! rotating over the five sensors) in 1 % of the ticks and `--repeat-every 97` sends duplicate
//! and out-of-order messages. Every bad message is refused and counted; the poisoned ticks
//! never reach the core, so the estimates equal `estimator offline` on the log with exactly
//! those rows deleted, byte for byte, and the monitor lists the missing ticks. And samples
//! beyond the model's `[estimator.sensor_range]`: refused by the core, flagged and counted.

use std::path::{Path, PathBuf};
use system_tests::{
    estimator_run, log_with_rows, offline, prefix, read, read_run_record, scenario, scratch,
    sensor_sim_replay, simulate, spawn_logged, spawn_plain_monitor, wait_run_ok,
};

/// `case2_postcapture_medium` simulated into `dir/sim`: (model, samples).
fn simulated(dir: &Path) -> (PathBuf, PathBuf) {
    let sim = dir.join("sim");
    simulate(&scenario("case2_postcapture_medium"), &sim);
    (sim.join("model.toml"), sim.join("samples.csv"))
}

/// The three processes on `samples`, replayed in lockstep with `sim_args`, the estimator on
/// `model`; logs and the monitor's outputs in `dir`.
fn lockstep_replay(dir: &Path, tag: &str, model: &Path, samples: &Path, sim_args: &[&str]) {
    let p = prefix(tag);
    let mut monitor = spawn_plain_monitor(dir, &p);
    // lockstep: no sensor is ever late by design, so no deadline can be missed except by a
    // process the machine did not schedule for the default 500 ms; the counts below are exact
    let mut estimator = spawn_logged(
        estimator_run(&p, model).args(["--sensor-deadline-ms", "600000"]),
        dir,
        "estimator",
    );
    let mut simp = spawn_logged(
        sensor_sim_replay(&p, samples)
            .args(["--mode", "lockstep", "--ack-monitor"])
            .args(sim_args),
        dir,
        "sensor_sim",
    );
    wait_run_ok(&mut simp, &mut estimator, &mut monitor);
}

#[test]
fn one_percent_poisoned_ticks_are_refused_and_the_estimates_equal_offline_without_them() {
    let dir = scratch("poison");
    let (model, samples) = simulated(&dir);
    let mon_dir = dir.join("monitor");
    lockstep_replay(
        &dir,
        "poison",
        &model,
        &samples,
        &["--poison-every", "100", "--repeat-every", "97"],
    );

    // 1001 rows: ticks 99, 199, ..., 999 are poisoned (10); after ticks 96, 193, ..., 969
    // (10 of them) one duplicate resolver and one out-of-order tachometer message are sent
    let poisoned: Vec<u64> = (0..1001).filter(|t| (t + 1) % 100 == 0).collect();
    assert_eq!(poisoned.len(), 10);
    let elog = read(&dir.join("estimator.log"));
    assert!(
        elog.contains(
            "991 ticks processed, 10 incomplete, 10 duplicates, 0 gaps, 10 invalid, 0 rejected, \
             0 deadline misses, 10 out of order, 0 stale, 0 layout mismatch"
        ),
        "{elog}"
    );

    // the log with the poisoned rows deleted, estimated offline
    let pruned_path = dir.join("pruned.csv");
    let pruned = log_with_rows(&read(&samples), |tick| !poisoned.contains(&tick));
    std::fs::write(&pruned_path, pruned).unwrap();
    let off = offline(&model, &pruned_path, &dir.join("offline.csv"));
    let live = read(&mon_dir.join("estimates.csv"));
    assert_eq!(live.lines().count(), 1 + 991);
    assert_eq!(live, off, "estimates differ from offline on the pruned log");

    // the monitor shows the gap: every poisoned tick is a missing tick
    let summary = read(&mon_dir.join("summary.txt"));
    assert!(
        summary
            .contains("missing ticks (10 ranges): 99, 199, 299, 399, 499, 599, 699, 799, 899, 999"),
        "{summary}"
    );
    assert!(summary.contains("10 out of order, 0 stale"), "{summary}");
}

/// `[estimator.sensor_range]` through the running process: samples whose joint rate is beyond
/// the tachometers' range (finite, plausible-looking values) are refused by the core,
/// flagged `STEP_REJECTED` and counted; they are not in `estimates.csv`, every other row equals
/// `estimator offline` (without the range) on the log with those rows deleted.
#[test]
fn samples_beyond_the_sensor_range_are_refused_flagged_and_counted() {
    let dir = scratch("range");
    let (sim_model, samples) = simulated(&dir);
    let text = read(&samples);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rate_cols: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].starts_with("dq"))
        .collect();
    assert!(!rate_cols.is_empty(), "{header:?}");
    let rows: Vec<&str> = lines.collect();
    let peak: Vec<f64> = rows
        .iter()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            rate_cols
                .iter()
                .map(|&i| f[i].parse::<f64>().unwrap().abs())
                .fold(0.0, f64::max)
        })
        .collect();
    // the range: just under the 98th-percentile peak joint rate of the log
    let mut sorted = peak.clone();
    sorted.sort_by(f64::total_cmp);
    let limit = sorted[sorted.len() * 98 / 100] * (1.0 - 1e-9);
    let beyond: Vec<usize> = (0..rows.len()).filter(|&i| peak[i] > limit).collect();
    assert!(
        (10..=40).contains(&beyond.len()),
        "{} rows beyond {limit}",
        beyond.len()
    );
    let model = dir.join("model.toml");
    std::fs::write(
        &model,
        format!(
            "{}\n[estimator.sensor_range]\njoint_rate = {limit}\n",
            read(&sim_model)
        ),
    )
    .unwrap();
    lockstep_replay(&dir, "range", &model, &samples, &[]);
    let n = beyond.len();
    let elog = read(&dir.join("estimator.log"));
    assert!(
        elog.contains(&format!(
            "{} ticks processed, 0 incomplete, 0 duplicates, 0 gaps, 0 invalid, {n} rejected",
            rows.len()
        )),
        "{elog}"
    );
    assert!(
        elog.contains(&format!("tick {}: sample refused: dq", beyond[0]))
            && elog.contains("(estimator.sensor_range.joint_rate)"),
        "{elog}"
    );

    let pruned_path = dir.join("pruned.csv");
    let pruned = log_with_rows(&text, |tick| !beyond.contains(&(tick as usize)));
    std::fs::write(&pruned_path, pruned).unwrap();
    let off = offline(&sim_model, &pruned_path, &dir.join("offline.csv"));
    let mon_dir = dir.join("monitor");
    assert_eq!(
        read(&mon_dir.join("estimates.csv")),
        off,
        "estimates differ from offline on the pruned log"
    );
    // the monitor received every tick, the refused ones flagged
    let rec = read_run_record(&mon_dir.join("run_record.postcard"));
    assert_eq!(rec.rows.len(), rows.len());
    let flagged: Vec<usize> = rec
        .rows
        .iter()
        .filter(|r| r.flags & shared_types::messages::estimate_flags::STEP_REJECTED != 0)
        .map(|r| r.tick as usize)
        .collect();
    assert_eq!(flagged, beyond);
}
