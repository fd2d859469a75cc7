//! Checkpoints at start-up, with the real binaries: a spatial estimator killed in lockstep and
//! restarted from its checkpoint ends with exactly the estimates of an uninterrupted run; a
//! corrupted checkpoint is moved aside (never deleted, never overwriting an earlier one),
//! logged, counted, and the estimator starts from the model's priors; a checkpoint of another
//! model is still refused.

use shared_types::messages::{estimate_flags, ProcessState};
use system_tests::{
    checkpointing_estimator, csv_line, estimator_run, kill_and_resume, offline, prefix, read,
    read_run_record, scenario, scenario_with_duration, scratch, sensor_sim_replay, simulated,
    spawn_logged, spawn_plain_monitor, status_reader, wait_run_ok, wait_status,
};

/// The spatial small scenario (801 ticks) replayed at 100 Hz; the estimator and the simulator
/// SIGKILLed after tick 300 (the estimator checkpoints every 50 ticks; 5 s of margin before the
/// end however late this thread gets to the kill); the estimator restarted from its checkpoint
/// of tick C and the log replayed in lockstep (acknowledged by the estimator and the monitor)
/// from tick C + 1 (what a resend gives): every tick
/// is estimated once in the monitor's record, and every row equals `estimator offline` on the
/// whole log (the uninterrupted run), byte for byte.
#[test]
fn a_killed_spatial_estimator_resumes_from_its_checkpoint_to_the_uninterrupted_estimates() {
    let dir = scratch("sp_ckpt");
    let (model, samples) = simulated(&scenario("spatial/small"), &dir);
    // the resumed replay in lockstep paced by the monitor's acknowledgements too: it publishes
    // as fast as the estimator takes it, and a monitor that a loaded machine schedules late
    // would otherwise lose (and count) the oldest estimates of that burst
    let resumed = kill_and_resume(
        &dir,
        &prefix("sp_ckpt"),
        (&model, &samples),
        "100",
        300,
        |c| c + 1,
        &["--mode", "lockstep", "--ack-monitor"],
    );
    // the last checkpoint: every 50 ticks from tick 49 on, at or after tick 299
    assert!(resumed >= 299 && (resumed + 1) % 50 == 0, "{resumed}");
    let elog = read(&dir.join("estimator2.log"));
    assert!(
        elog.contains(&format!("resumed from checkpoint at tick {resumed} ")),
        "{elog}"
    );
    assert!(
        elog.contains(&format!("{} ticks processed, 0 incomplete", 800 - resumed)),
        "{elog}"
    );
    assert!(elog.contains(" 0 gaps, 0 invalid"), "{elog}");

    let off = offline(&model, &samples, &dir.join("offline.csv"));
    let off: Vec<&str> = off.lines().skip(1).collect();
    assert_eq!(off.len(), 801);
    let rec = read_run_record(&dir.join("monitor/run_record.postcard"));
    let ticks: Vec<u64> = rec.rows.iter().map(|r| r.tick).collect();
    assert_eq!(
        ticks,
        (0..801).collect::<Vec<_>>(),
        "every tick once, in order"
    );
    for r in &rec.rows {
        assert_eq!(csv_line(r), off[r.tick as usize], "tick {}", r.tick);
    }
    // the capture (t = 4 s, debounced: tick 402) is in the record once, whichever instance
    // made it
    let captures: Vec<u64> = rec
        .rows
        .iter()
        .filter(|r| r.flags & estimate_flags::CAPTURED_NOW != 0)
        .map(|r| r.tick)
        .collect();
    assert_eq!(captures, [402]);
}

/// A corrupted checkpoint at the `--checkpoint` path (a torn or bit-rotten file): the estimator
/// logs the file and the defect, moves it to `<name>.corrupt-<n>` (n = 2: an earlier
/// `.corrupt-1` is kept as it was), counts it in its status (`checkpoints_set_aside = 1`) and
/// end line, starts from the model's priors (estimates equal to offline on the whole log) and
/// checkpoints again. The new checkpoint given to another model is refused and left in place.
#[test]
fn a_corrupted_checkpoint_is_moved_aside_counted_and_the_estimator_starts_from_the_priors() {
    let dir = scratch("ckpt_corrupt");
    let (model, samples) = simulated(
        &scenario_with_duration("case2_postcapture_medium", 3.0, &dir),
        &dir,
    );
    let p = prefix("ckpt_corrupt");
    let ckpt = dir.join("estimator.ckpt");
    let garbage = b"\x07\x00half a checkpoint, then the power went";
    std::fs::write(&ckpt, garbage).unwrap();
    let earlier = dir.join("estimator.ckpt.corrupt-1");
    std::fs::write(&earlier, b"set aside by an earlier instance").unwrap();

    let mut monitor = spawn_plain_monitor(&dir, &p);
    let mut est = spawn_logged(
        &mut checkpointing_estimator(&p, &model, &ckpt),
        &dir,
        "estimator",
    );
    let (_node, mut st) = status_reader(&p);
    let status = wait_status(&mut st, "the estimator running", |s| {
        s.state() == Some(ProcessState::Running)
    });
    assert_eq!(status.checkpoints_set_aside, 1);
    assert_eq!(status.resumed, 0);
    let mut sim_proc = spawn_logged(
        // paced by the monitor too: its record is compared with offline's
        sensor_sim_replay(&p, &samples).args(["--mode", "lockstep", "--ack-monitor"]),
        &dir,
        "sensor_sim",
    );
    wait_run_ok(&mut sim_proc, &mut est, &mut monitor);
    let elog = read(&dir.join("estimator.log"));
    let moved = dir.join("estimator.ckpt.corrupt-2");
    assert!(
        elog.contains(&format!(
            "estimator: error: checkpoint {}: corrupted: CRC-32 of the",
            ckpt.display()
        )),
        "{elog}"
    );
    assert!(
        elog.contains(&format!("moved aside to {}", moved.display())),
        "{elog}"
    );
    assert!(elog.contains("starting from the model's priors"), "{elog}");
    assert!(!elog.contains("resumed from checkpoint"), "{elog}");
    assert!(
        elog.contains("skipped: writer busy, 1 set aside: defective)"),
        "{elog}"
    );
    assert_eq!(std::fs::read(&moved).unwrap(), garbage);
    assert_eq!(
        std::fs::read(&earlier).unwrap(),
        b"set aside by an earlier instance"
    );
    let console = read(&dir.join("monitor.out.log"));
    assert!(console.contains(" ckpt_set_aside=1 "), "{console}");
    // from the priors: the estimates are offline's on the whole log
    let off = offline(&model, &samples, &dir.join("offline.csv"));
    assert_eq!(read(&dir.join("monitor/estimates.csv")), off);

    // the new checkpoint is valid, for this model only: another model's estimator refuses it
    // (an operator's mistake, not a defect) and leaves it where it is
    let other = dir.join("other.toml");
    let text = read(&model);
    assert!(text.contains("forgetting = 0.99"), "{text}");
    std::fs::write(
        &other,
        text.replace("forgetting = 0.99", "forgetting = 0.98"),
    )
    .unwrap();
    let before = std::fs::read(&ckpt).unwrap();
    let out = estimator_run(&prefix("ckpt_other"), &other)
        .args(["--checkpoint"])
        .arg(&ckpt)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "checkpoint {}: written for another model",
            ckpt.display()
        )),
        "{err}"
    );
    assert_eq!(std::fs::read(&ckpt).unwrap(), before);
    assert!(!dir.join("estimator.ckpt.corrupt-3").exists());
}
