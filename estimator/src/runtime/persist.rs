//! Periodic checkpoints of the flight loop's estimator (`estimator run --checkpoint PATH
//! --checkpoint-every N`) and the resume of a restarted process from the last one.
//!
//! The loop only encodes: every N processed ticks it serializes the state into its own buffer
//! (sized once) and hands it to a writer thread by swapping buffers under a `try_lock`, so it
//! never waits and never allocates. If the writer still holds the previous checkpoint (a slow
//! disk), this one is skipped and counted. The writer does the durable part off the tick path:
//! temporary file in the same directory, `fdatasync`, rename, `fsync` of the directory; a
//! process killed at any instant leaves the previous or the new checkpoint, never a torn one.
//! A failed write (full disk, I/O error) is counted, logged once by the writer, and the loop
//! goes on: a checkpoint is not worth stopping the estimation for.
//!
//! At start-up, a checkpoint that is defective (corrupted, truncated, another layout version,
//! values no estimator can hold) is moved aside to `<name>.corrupt-<n>` (the first free n,
//! never overwriting an earlier one), logged with the file and the defect, counted
//! (`checkpoints_set_aside` in the status) and the estimator starts from the model's priors;
//! a checkpoint of another model or robot kind is an operator's mistake and still refused.
//! Planar and spatial estimators are checkpointed alike ([`CheckpointModel`]).

use estimator_core::checkpoint::{
    self, model_fingerprint, CheckpointError, EncodeCheckpoint, CHECKPOINT_CAPACITY,
};
use estimator_core::phases::Estimator;
use estimator_core::spatial::checkpoint::{spatial_model_fingerprint, SPATIAL_CHECKPOINT_CAPACITY};
use estimator_core::spatial::SpatialEstimator;
use shared_types::spatial::SpatialModelFile;
use shared_types::ModelFile;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};

/// Where and how often to checkpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckpointOptions {
    pub path: PathBuf,
    /// Write after every this many processed ticks (at least 1).
    pub every: u64,
}

/// What became of the checkpoints so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CheckpointCounters {
    /// Written durably (renamed into place, directory synced).
    pub written: u64,
    /// Handed to the writer but not written: an I/O error (logged once, then only counted).
    pub failures: u64,
    /// Not taken: the writer was still busy with the previous one (the loop does not wait).
    pub skipped: u64,
}

/// The buffer between the loop and the writer thread.
struct Slot {
    buf: Box<[u8]>,
    len: usize,
    /// `buf` holds a checkpoint the writer has not taken yet
    full: bool,
    /// the writer is writing the last one it took
    busy: bool,
    stop: bool,
}

struct Shared {
    slot: Mutex<Slot>,
    /// wakes the writer (new checkpoint, stop) and the flushing side (writer idle)
    changed: Condvar,
    written: AtomicU64,
    failures: AtomicU64,
    /// the first failure's text (for the summary)
    first_failure: Mutex<Option<String>>,
}

/// A model whose estimator the flight loop checkpoints: the planar [`ModelFile`]
/// ([`Estimator`]) or the [`SpatialModelFile`] ([`SpatialEstimator`]).
pub trait CheckpointModel {
    type Core: EncodeCheckpoint;
    /// Bytes of the largest checkpoint of such an estimator.
    const CAPACITY: usize;
    /// The fingerprint binding a checkpoint to this model.
    fn fingerprint(&self) -> u64;
    /// The estimator restored from checkpoint bytes, and where it resumes.
    fn restore(&self, bytes: &[u8]) -> Result<(Self::Core, Resume), CheckpointError>;
}

impl CheckpointModel for ModelFile {
    type Core = Estimator;
    const CAPACITY: usize = CHECKPOINT_CAPACITY;
    fn fingerprint(&self) -> u64 {
        model_fingerprint(self)
    }
    fn restore(&self, bytes: &[u8]) -> Result<(Estimator, Resume), CheckpointError> {
        let (est, c) = Estimator::from_checkpoint(self, bytes)?;
        Ok((
            est,
            Resume {
                tick: c.tick,
                t: c.t,
            },
        ))
    }
}

impl CheckpointModel for SpatialModelFile {
    type Core = SpatialEstimator;
    const CAPACITY: usize = SPATIAL_CHECKPOINT_CAPACITY;
    fn fingerprint(&self) -> u64 {
        spatial_model_fingerprint(self)
    }
    fn restore(&self, bytes: &[u8]) -> Result<(SpatialEstimator, Resume), CheckpointError> {
        let (est, c) = SpatialEstimator::from_checkpoint(self, bytes)?;
        Ok((
            est,
            Resume {
                tick: c.tick,
                t: c.t,
            },
        ))
    }
}

/// A defective checkpoint found at start-up and moved aside.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetAside {
    /// where it was (the `--checkpoint` path)
    pub from: PathBuf,
    /// where it is now
    pub to: PathBuf,
    /// the defect, naming the file
    pub defect: String,
}

/// What start-up found at the checkpoint path.
#[derive(Debug)]
pub struct Loaded<E> {
    /// the estimator restored from a valid checkpoint
    pub resumed: Option<(E, Resume)>,
    /// a defective checkpoint moved aside (the estimator starts from the priors)
    pub set_aside: Option<SetAside>,
}

/// Moves `path` to `<path>.corrupt-<n>` for the first n not taken (a hard link, which never
/// replaces an existing file, then the unlink of the old name; the directory synced).
pub fn move_aside(path: &Path) -> std::io::Result<PathBuf> {
    for n in 1..=10_000u32 {
        let mut to = path.as_os_str().to_owned();
        to.push(format!(".corrupt-{n}"));
        let to = PathBuf::from(to);
        match std::fs::hard_link(path, &to) {
            Ok(()) => {
                std::fs::remove_file(path)?;
                let dir = match path.parent() {
                    Some(d) if !d.as_os_str().is_empty() => d,
                    _ => Path::new("."),
                };
                std::fs::File::open(dir)?.sync_all()?;
                return Ok(to);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::AlreadyExists,
        "10000 checkpoints already set aside beside it",
    ))
}

/// Checkpoint writer of one run: the loop side, and the writer thread it feeds.
pub struct Checkpointer {
    path: PathBuf,
    every: u64,
    fingerprint: u64,
    /// the loop's encode buffer (swapped with the slot's on hand-over)
    buf: Box<[u8]>,
    since: u64,
    skipped: u64,
    shared: Arc<Shared>,
    writer: Option<std::thread::JoinHandle<()>>,
}

/// Where a restarted estimator resumes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resume {
    /// The checkpoint's tick: the state has taken in every sample up to it.
    pub tick: u64,
    pub t: f64,
}

impl Checkpointer {
    /// Prepares both buffers (sized for the model's estimator) and starts the writer thread.
    pub fn new<M: CheckpointModel>(
        opts: &CheckpointOptions,
        model: &M,
    ) -> std::io::Result<Checkpointer> {
        let mut tmp = opts.path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                buf: vec![0u8; M::CAPACITY].into_boxed_slice(),
                len: 0,
                full: false,
                busy: false,
                stop: false,
            }),
            changed: Condvar::new(),
            written: AtomicU64::new(0),
            failures: AtomicU64::new(0),
            first_failure: Mutex::new(None),
        });
        let writer = {
            let (shared, path) = (Arc::clone(&shared), opts.path.clone());
            std::thread::Builder::new()
                .name("checkpoint-writer".into())
                .spawn(move || write_loop(&shared, &tmp, &path, M::CAPACITY))?
        };
        Ok(Checkpointer {
            path: opts.path.clone(),
            every: opts.every.max(1),
            fingerprint: model.fingerprint(),
            buf: vec![0u8; M::CAPACITY].into_boxed_slice(),
            since: 0,
            skipped: 0,
            shared,
            writer: Some(writer),
        })
    }

    /// If an earlier instance left a checkpoint for this model, the estimator rebuilt from it.
    /// A defective one is moved aside and logged (the estimator then starts from the priors);
    /// one of another model or robot kind, or one that cannot be read, is an error.
    pub fn load<M: CheckpointModel>(
        opts: &CheckpointOptions,
        model: &M,
    ) -> Result<Loaded<M::Core>, CheckpointError> {
        let mut loaded = Loaded {
            resumed: None,
            set_aside: None,
        };
        if !opts.path.is_file() {
            return Ok(loaded);
        }
        let bytes = checkpoint::read(&opts.path)?;
        match model.restore(&bytes) {
            Ok(r) => loaded.resumed = Some(r),
            Err(e) if e.is_defect() => {
                let defect = e.in_file(&opts.path).to_string();
                let to = move_aside(&opts.path).map_err(|source| CheckpointError::Write {
                    path: opts.path.clone(),
                    source,
                })?;
                eprintln!(
                    "estimator: error: {defect}; moved aside to {} (kept as evidence), starting \
                     from the model's priors (status checkpoints_set_aside)",
                    to.display()
                );
                loaded.set_aside = Some(SetAside {
                    from: opts.path.clone(),
                    to,
                    defect,
                });
            }
            Err(e) => return Err(e.in_file(&opts.path)),
        }
        Ok(loaded)
    }

    /// Counts one processed tick; every `every` ticks encodes the state after `tick` and hands
    /// it to the writer. Never waits, never allocates. Returns whether it was handed over
    /// (false: not due, or skipped because the writer is busy).
    pub fn tick(&mut self, est: &impl EncodeCheckpoint, tick: u64, t: f64) -> bool {
        self.since += 1;
        if self.since < self.every {
            return false;
        }
        self.since = 0;
        let n = match est.encode_checkpoint(self.fingerprint, tick, t, &mut self.buf) {
            Ok(b) => b.len(),
            // the buffer holds the largest state (estimator_core tests); counted all the same
            Err(_) => {
                self.shared.failures.fetch_add(1, Ordering::Relaxed);
                return false;
            }
        };
        let Ok(mut slot) = self.shared.slot.try_lock() else {
            self.skipped += 1;
            return false;
        };
        if slot.full || slot.busy {
            self.skipped += 1;
            return false;
        }
        std::mem::swap(&mut slot.buf, &mut self.buf);
        slot.len = n;
        slot.full = true;
        drop(slot);
        self.shared.changed.notify_all();
        true
    }

    /// Waits until the writer has written (or failed) everything handed to it. Not for the
    /// tick path: at the end of a run, and in tests.
    pub fn flush(&self) {
        let mut slot = lock(&self.shared.slot);
        while slot.full || slot.busy {
            slot = self
                .shared
                .changed
                .wait(slot)
                .unwrap_or_else(|e| e.into_inner());
        }
    }

    pub fn counters(&self) -> CheckpointCounters {
        CheckpointCounters {
            written: self.shared.written.load(Ordering::Relaxed),
            failures: self.shared.failures.load(Ordering::Relaxed),
            skipped: self.skipped,
        }
    }

    /// Checkpoints written so far.
    pub fn written(&self) -> u64 {
        self.counters().written
    }

    /// The first failed write, as logged.
    pub fn first_failure(&self) -> Option<String> {
        lock(&self.shared.first_failure).clone()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Checkpointer {
    /// Lets the writer finish what it holds, then stops it.
    fn drop(&mut self) {
        lock(&self.shared.slot).stop = true;
        self.shared.changed.notify_all();
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The writer thread: takes the slot's buffer, writes it durably, counts the outcome.
fn write_loop(shared: &Shared, tmp: &Path, path: &Path, capacity: usize) {
    let mut own = vec![0u8; capacity].into_boxed_slice();
    loop {
        let len = {
            let mut slot = lock(&shared.slot);
            while !slot.full && !slot.stop {
                slot = shared.changed.wait(slot).unwrap_or_else(|e| e.into_inner());
            }
            if !slot.full {
                return;
            }
            std::mem::swap(&mut slot.buf, &mut own);
            slot.full = false;
            slot.busy = true;
            slot.len
        };
        match checkpoint::write_atomic_via(tmp, path, &own[..len]) {
            Ok(()) => {
                shared.written.fetch_add(1, Ordering::Relaxed);
            }
            Err(source) => {
                let failures = shared.failures.fetch_add(1, Ordering::Relaxed) + 1;
                if failures == 1 {
                    let e = CheckpointError::Write {
                        path: path.to_path_buf(),
                        source,
                    };
                    eprintln!(
                        "estimator: {e}; estimation goes on, later failures are only counted \
                         (status checkpoint_failures)"
                    );
                    *lock(&shared.first_failure) = Some(e.to_string());
                }
            }
        }
        lock(&shared.slot).busy = false;
        shared.changed.notify_all();
    }
}
