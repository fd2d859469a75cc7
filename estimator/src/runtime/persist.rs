//! Periodic checkpoints of the flight loop's estimator (`estimator run --checkpoint PATH
//! --checkpoint-every N`) and the resume of a restarted process from the last one.
//!
//! Written every N processed ticks, atomically (temporary file in the same directory, then
//! rename): a process killed at any instant leaves the previous or the new checkpoint, never a
//! torn one. Encoding goes into a buffer sized once; the file calls use the paths prepared at
//! start-up (std passes short paths to the kernel through a stack buffer), so a checkpoint
//! allocates nothing.

use estimator_core::checkpoint::{self, model_fingerprint, CheckpointError, CHECKPOINT_CAPACITY};
use estimator_core::phases::Estimator;
use shared_types::ModelFile;
use std::path::{Path, PathBuf};

/// Where and how often to checkpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckpointOptions {
    pub path: PathBuf,
    /// Write after every this many processed ticks (at least 1).
    pub every: u64,
}

/// Checkpoint writer of one run.
pub struct Checkpointer {
    path: PathBuf,
    tmp: PathBuf,
    every: u64,
    fingerprint: u64,
    buf: Box<[u8]>,
    since: u64,
    written: u64,
}

/// Where a restarted estimator resumes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resume {
    /// The checkpoint's tick: the state has taken in every sample up to it.
    pub tick: u64,
    pub t: f64,
}

impl Checkpointer {
    pub fn new(opts: &CheckpointOptions, model: &ModelFile) -> Checkpointer {
        let mut tmp = opts.path.as_os_str().to_owned();
        tmp.push(".tmp");
        Checkpointer {
            path: opts.path.clone(),
            tmp: PathBuf::from(tmp),
            every: opts.every.max(1),
            fingerprint: model_fingerprint(model),
            buf: vec![0u8; CHECKPOINT_CAPACITY].into_boxed_slice(),
            since: 0,
            written: 0,
        }
    }

    /// If an earlier instance left a checkpoint for this model, the estimator rebuilt from it.
    pub fn load(
        opts: &CheckpointOptions,
        model: &ModelFile,
    ) -> Result<Option<(Estimator, Resume)>, CheckpointError> {
        if !opts.path.is_file() {
            return Ok(None);
        }
        let bytes = checkpoint::read(&opts.path)?;
        let (est, c) =
            Estimator::from_checkpoint(model, &bytes).map_err(|e| e.in_file(&opts.path))?;
        Ok(Some((
            est,
            Resume {
                tick: c.tick,
                t: c.t,
            },
        )))
    }

    /// Counts one processed tick; every `every` ticks writes the state after `tick`.
    /// Returns whether a checkpoint was written.
    pub fn tick(&mut self, est: &Estimator, tick: u64, t: f64) -> Result<bool, CheckpointError> {
        self.since += 1;
        if self.since < self.every {
            return Ok(false);
        }
        self.since = 0;
        let n = est
            .encode_checkpoint(self.fingerprint, tick, t, &mut self.buf)?
            .len();
        checkpoint::write_atomic_via(&self.tmp, &self.path, &self.buf[..n]).map_err(|source| {
            CheckpointError::Write {
                path: self.path.clone(),
                source,
            }
        })?;
        self.written += 1;
        Ok(true)
    }

    /// Checkpoints written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}
