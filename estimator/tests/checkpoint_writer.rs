//! The flight loop's checkpoints go through a writer thread: a failed write is counted and the
//! loop goes on; a busy writer makes the loop skip a checkpoint (counted), never wait; what is
//! written is the state of the tick it was taken at, and loads back.

#[path = "../../estimator_core/tests/common/mod.rs"]
mod common;

use estimator::runtime::{CheckpointCounters, CheckpointOptions, Checkpointer};
use estimator_core::Estimator;

fn estimator_after(n: usize) -> (shared_types::ModelFile, Estimator) {
    let model = common::model();
    let mut est = Estimator::new(&model).unwrap();
    for s in &common::samples(n, None) {
        est.step(s).unwrap();
    }
    (model, est)
}

#[test]
fn checkpoints_are_written_by_the_writer_and_load_back() {
    let (model, est) = estimator_after(50);
    let dir = tempfile::tempdir().unwrap();
    let opts = CheckpointOptions {
        path: dir.path().join("estimator.ckpt"),
        every: 10,
    };
    let mut c = Checkpointer::new(&opts, &model).unwrap();
    let mut handed = 0;
    for tick in 0..100u64 {
        if c.tick(&est, tick, tick as f64 * 0.01) {
            handed += 1;
            // one at a time here, so none is skipped
            c.flush();
        }
    }
    assert_eq!(handed, 10);
    assert_eq!(
        c.counters(),
        CheckpointCounters {
            written: 10,
            failures: 0,
            skipped: 0
        }
    );
    let (restored, at) = Checkpointer::load(&opts, &model).unwrap().unwrap();
    assert_eq!(at.tick, 99);
    assert_eq!(restored.estimates(), est.estimates());
    assert!(!dir.path().join("estimator.ckpt.tmp").exists());
}

#[test]
fn a_failing_write_is_counted_logged_once_and_the_loop_goes_on() {
    let (model, est) = estimator_after(20);
    let dir = tempfile::tempdir().unwrap();
    // a directory that does not exist: every write fails (as on a full or read-only disk)
    let missing = dir.path().join("gone");
    let opts = CheckpointOptions {
        path: missing.join("estimator.ckpt"),
        every: 5,
    };
    let mut c = Checkpointer::new(&opts, &model).unwrap();
    for tick in 0..50u64 {
        if c.tick(&est, tick, tick as f64 * 0.01) {
            c.flush();
        }
    }
    let k = c.counters();
    assert_eq!((k.written, k.failures, k.skipped), (0, 10, 0), "{k:?}");
    let why = c.first_failure().expect("the failure is kept");
    assert!(
        why.contains("gone/estimator.ckpt") && why.contains("cannot write"),
        "{why}"
    );
    // the disk comes back: the next checkpoints are written
    std::fs::create_dir(&missing).unwrap();
    for tick in 50..60u64 {
        if c.tick(&est, tick, tick as f64 * 0.01) {
            c.flush();
        }
    }
    assert_eq!(c.counters().written, 2);
    assert_eq!(
        Checkpointer::load(&opts, &model).unwrap().unwrap().1.tick,
        59
    );
}

/// A writer stuck in the file system (here: its temporary file is a FIFO nobody reads, so its
/// open blocks) makes the loop skip the checkpoints due meanwhile; `tick` returns at once.
#[test]
fn a_busy_writer_makes_the_loop_skip_not_wait() {
    let (model, est) = estimator_after(20);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("estimator.ckpt");
    let fifo = dir.path().join("estimator.ckpt.tmp");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    let opts = CheckpointOptions { path, every: 1 };
    let mut c = Checkpointer::new(&opts, &model).unwrap();
    assert!(c.tick(&est, 0, 0.0));
    // until the writer has taken the first one, a second may still be handed over; after
    // that every one is skipped (at most 2 handed over in all)
    let mut handed = 1;
    for tick in 1..200u64 {
        handed += u64::from(c.tick(&est, tick, tick as f64 * 0.01));
    }
    assert!(handed <= 2, "{handed}");
    assert_eq!(c.counters().skipped, 200 - handed);
    // release the writer: read the FIFO; fdatasync of a FIFO fails, so that one is a failure
    // (each one handed over opens the FIFO once)
    let reader = std::thread::spawn(move || {
        use std::io::Read;
        for _ in 0..handed {
            let mut f = std::fs::File::open(&fifo).unwrap();
            let mut sink = Vec::new();
            let _ = f.read_to_end(&mut sink);
        }
    });
    c.flush();
    let k = c.counters();
    assert_eq!(k.failures + k.written, handed, "{k:?}");
    drop(c);
    reader.join().unwrap();
}
