//! The flight loop's checkpoints go through a writer thread: a failed write is counted and the
//! loop goes on; a busy writer makes the loop skip a checkpoint (counted), never wait; what is
//! written is the state of the tick it was taken at, and loads back. At start-up a defective
//! checkpoint is moved aside (never deleted, never over an earlier one), a checkpoint of another
//! model or robot kind refused; a spatial estimator is checkpointed through the same writer.

#[path = "../../estimator_core/tests/common/mod.rs"]
mod common;

use estimator::runtime::{CheckpointCounters, CheckpointModel, CheckpointOptions, Checkpointer};
use estimator_core::checkpoint::EncodeCheckpoint;
use estimator_core::Estimator;

fn estimator_after(n: usize) -> (shared_types::ModelFile, Estimator) {
    let model = common::model();
    let mut est = Estimator::new(&model).unwrap();
    for s in &common::samples(n, None) {
        est.step(s).unwrap();
    }
    (model, est)
}

/// One checkpoint of `est` (for `model`) after `tick` (time `t`), written by the writer to
/// `estimator.ckpt` in a fresh directory.
fn written_once<M: CheckpointModel>(
    model: &M,
    est: &impl EncodeCheckpoint,
    tick: u64,
    t: f64,
) -> (tempfile::TempDir, CheckpointOptions) {
    let dir = tempfile::tempdir().unwrap();
    let opts = CheckpointOptions {
        path: dir.path().join("estimator.ckpt"),
        every: 1,
    };
    let mut c = Checkpointer::new(&opts, model).unwrap();
    assert!(c.tick(est, tick, t));
    c.flush();
    assert_eq!(c.counters().written, 1);
    (dir, opts)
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
    let loaded = Checkpointer::load(&opts, &model).unwrap();
    assert_eq!(loaded.set_aside, None);
    let (restored, at) = loaded.resumed.unwrap();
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
        Checkpointer::load(&opts, &model)
            .unwrap()
            .resumed
            .unwrap()
            .1
            .tick,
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

/// Every kind of defect: garbage, a flipped bit, a truncation, an older layout version (re-sealed
/// with a valid CRC). Each is moved to the next free `.corrupt-<n>` with its bytes, the error
/// names the file and the defect, and the estimator starts fresh; nothing is left at the path.
#[test]
fn defective_checkpoints_are_moved_aside_to_the_next_free_name() {
    let (model, est) = estimator_after(30);
    let (dir, opts) = written_once(&model, &est, 29, 0.29);
    let good = std::fs::read(&opts.path).unwrap();
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x10;
    let mut older = good[..good.len() - 4].to_vec();
    older[0] = 6; // the version varint
    let crc = crc32fast::hash(&older);
    older.extend_from_slice(&crc.to_le_bytes());
    let cases: [(&[u8], &str); 4] = [
        (b"not a checkpoint", "corrupted: CRC-32"),
        (&flipped, "corrupted: CRC-32"),
        (&good[..good.len() - 9], "corrupted: CRC-32"),
        (&older, "layout version 6, this build reads version 7"),
    ];
    for (n, (bytes, defect)) in cases.iter().enumerate() {
        std::fs::write(&opts.path, bytes).unwrap();
        let loaded = Checkpointer::load(&opts, &model).unwrap();
        assert!(loaded.resumed.is_none());
        let aside = loaded.set_aside.unwrap();
        let to = dir.path().join(format!("estimator.ckpt.corrupt-{}", n + 1));
        assert_eq!(aside.to, to);
        assert_eq!(aside.from, opts.path);
        assert!(
            aside
                .defect
                .starts_with(&format!("checkpoint {}: {defect}", opts.path.display())),
            "{}",
            aside.defect
        );
        assert_eq!(&std::fs::read(&to).unwrap()[..], *bytes);
        assert!(!opts.path.exists());
    }
    // the earlier ones are untouched
    assert_eq!(
        std::fs::read(dir.path().join("estimator.ckpt.corrupt-1")).unwrap(),
        b"not a checkpoint"
    );
}

/// A valid checkpoint of another model, or of the other robot kind, is an operator's mistake:
/// refused naming the file, and left where it is.
#[test]
fn a_checkpoint_of_another_model_or_robot_kind_is_refused_and_left_in_place() {
    let (model, est) = estimator_after(30);
    let (dir, opts) = written_once(&model, &est, 29, 0.29);
    let bytes = std::fs::read(&opts.path).unwrap();
    let mut other = model.clone();
    other.estimator.forgetting = 0.98;
    let err = Checkpointer::load(&opts, &other).unwrap_err().to_string();
    assert!(
        err.starts_with(&format!(
            "checkpoint {}: written for another model",
            opts.path.display()
        )),
        "{err}"
    );
    let spatial = spatial_model();
    let err = Checkpointer::load(&opts, &spatial).unwrap_err().to_string();
    assert!(
        err.contains("written by the planar robot estimator, but this model is a spatial robot"),
        "{err}"
    );
    assert_eq!(std::fs::read(&opts.path).unwrap(), bytes);
    assert!(!dir.path().join("estimator.ckpt.corrupt-1").exists());
}

/// The spatial estimator through the same writer (its larger buffer), as the flight process
/// resumes it: written by the loop's writer at tick 299 and loaded back at start-up by
/// `Checkpointer::load` for each method (RLS, noise-weighted RLS, `method = "trajectory"`);
/// the resumed estimator then takes in the samples after the checkpoint, as a resend gives
/// them. The RLS ones continue bit for bit (every estimate and sigma to the end, after the
/// capture at sample 402); the trajectory fit restarts from the saved estimates in the saved
/// phase (its window is not saved) and ends within 3 of its own sigmas of the uninterrupted
/// fit. A planar model refuses the checkpoint.
#[test]
fn a_spatial_estimator_is_checkpointed_and_resumes_for_every_method() {
    use shared_types::EstimationMethod;
    let sc = sensor_sim::spatial::SpatialScenario::load(&small_scenario()).unwrap();
    let samples: Vec<_> = sensor_sim::spatial::SpatialSimulator::new(&sc)
        .map(|o| o.sample)
        .collect();
    let noise = shared_types::NoiseConfig {
        q: 1e-4,
        dq: 1e-4,
        ddq: 1e-4,
        attitude: Some(2e-4),
    };
    let cut = 300;
    for (method, with_noise) in [
        (EstimationMethod::Rls, false),
        (EstimationMethod::Rls, true),
        (EstimationMethod::Trajectory, true),
    ] {
        let mut model = spatial_model();
        model.estimator.method = method;
        model.estimator.noise = with_noise.then_some(noise);
        let what = format!("{method:?}, noise {with_noise}");
        let mut est = estimator_core::spatial::SpatialEstimator::new(&model).unwrap();
        for s in &samples[..cut] {
            est.step(s).unwrap();
        }
        let tick = cut as u64 - 1;
        let (_dir, opts) = written_once(&model, &est, tick, samples[cut - 1].t);
        let loaded = Checkpointer::load(&opts, &model).unwrap();
        assert_eq!(loaded.set_aside, None, "{what}");
        let (mut restored, at) = loaded.resumed.unwrap();
        assert_eq!((at.tick, at.t), (tick, samples[cut - 1].t), "{what}");
        assert_eq!(restored.estimates(), est.estimates(), "{what}");
        assert_eq!(restored.is_post_capture(), est.is_post_capture(), "{what}");
        for s in &samples[cut..] {
            est.step(s).unwrap();
            restored.step(s).unwrap();
            if method == EstimationMethod::Rls {
                assert_eq!(restored.estimates(), est.estimates(), "{what}");
                assert_eq!(restored.sigmas(), est.sigmas(), "{what}");
            }
        }
        assert!(
            restored.is_post_capture() && est.is_post_capture(),
            "{what}"
        );
        for ((a, b), sd) in est
            .estimates()
            .iter()
            .zip(restored.estimates())
            .zip(restored.sigmas())
        {
            assert!(
                sd.is_finite() && (a - b).abs() <= 3.0 * sd,
                "{what}: uninterrupted {a}, resumed {b}, resumed sigma {sd}"
            );
        }
        // and a planar model refuses it
        let err = Checkpointer::load(&opts, &common::model())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("written by the spatial robot estimator"),
            "{err}"
        );
    }
}

fn small_scenario() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/spatial/small.toml")
}

fn spatial_model() -> shared_types::spatial::SpatialModelFile {
    sensor_sim::spatial::SpatialScenario::load(&small_scenario())
        .unwrap()
        .prior_model
}
