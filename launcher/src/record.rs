//! `launch.toml`: what the run was and what happened to it, written when the run starts
//! (`state = "running"`) and rewritten in place at its end.
//!
//! A full disk used to leave it empty (the end-of-run write failed after the file was
//! truncated). The file is created when the run claims its directory, and space for the final
//! record is reserved then (`fallocate(2)` with `FALLOC_FL_KEEP_SIZE`, beyond the end of the
//! first record); the final record is written over the first from offset 0 and the file cut
//! to its length, so it needs no new blocks. Where the file system cannot reserve, the write
//! is tried anyway, and a record that cannot be written is printed on stderr.

use serde::Serialize;
use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// Bytes reserved for the final record (a record is about 1.5 KiB; error texts add to it).
pub const RESERVED_BYTES: i64 = 16 * 1024;

/// The record file, created exclusively, with its space reserved.
#[derive(Debug)]
pub struct RecordFile {
    path: PathBuf,
    file: File,
    /// whether the space reservation succeeded
    pub reserved: bool,
}

impl RecordFile {
    /// Creates `path` (`O_EXCL`: fails if it exists) and reserves [`RESERVED_BYTES`].
    pub fn create_new(path: &Path) -> std::io::Result<RecordFile> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)?;
        // SAFETY: fallocate(2) on an open descriptor we own; KEEP_SIZE leaves the length 0
        let reserved = unsafe {
            libc::fallocate(
                file.as_raw_fd(),
                libc::FALLOC_FL_KEEP_SIZE,
                0,
                RESERVED_BYTES,
            )
        } == 0;
        Ok(RecordFile {
            path: path.to_path_buf(),
            file,
            reserved,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Replaces the file's contents with `text`, in place, and syncs it.
    pub fn write(&mut self, text: &str) -> std::io::Result<()> {
        self.file.seek(SeekFrom::Start(0))?;
        self.file.write_all(text.as_bytes())?;
        self.file.set_len(text.len() as u64)?;
        self.file.sync_data()
    }
}

/// The contents of `launch.toml`.
#[derive(Debug, Clone, Serialize)]
pub struct LaunchRecord {
    /// `running` (written at start; still so if the launcher itself was killed), `finished`,
    /// `failed`, `interrupted`
    pub state: &'static str,
    /// the first failure: which process, how it ended and its last error line
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    pub mode: &'static str,
    /// `scenario` or `replay`
    pub source: &'static str,
    pub input: String,
    /// rows of a replayed log (all read and checked before the start)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input_rows: Option<u64>,
    pub model: String,
    /// sensor rate in realtime: the scenario's output_rate or the replayed log's
    pub rate_hz: f64,
    /// the estimator's `--period-us`, 1e6 / rate_hz
    pub estimator_period_us: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_every: Option<u64>,
    pub iox_prefix: String,
    pub launcher_pid: u32,
    pub started_unix_s: u64,
    pub wall_seconds: f64,
    pub interrupted: bool,
    /// the stop signal the launcher received (`SIGINT`, `SIGTERM`, `SIGHUP`)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
    pub stale_nodes_removed_before: usize,
    pub stale_nodes_removed: usize,
    pub services_left: Vec<String>,
    pub nodes_left: usize,
    /// files of the run's prefix left in the iceoryx2 folder and /dev/shm (must be `[]`)
    pub iceoryx2_files_left: Vec<String>,
    pub estimator_restarts: usize,
    pub estimator_restart_ms: Vec<f64>,
    /// how each restarted instance ended, with its last error line
    pub estimator_restart_causes: Vec<String>,
    pub ground_monitor_status: String,
    pub estimator_status: String,
    pub sensor_sim_status: String,
    /// each process's last error line (what it reported before it failed)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_monitor_error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimator_error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensor_sim_error: Option<String>,
    /// a log file that could not be written (its lines are lost; the last ones are above)
    pub log_errors: Vec<String>,
    /// whether space for this record was reserved when the run started
    pub record_space_reserved: bool,
    /// the run's figures drawn into the run directory (file names)
    pub figures: Vec<String>,
    /// `--no-figures` was given
    pub figures_skipped: bool,
    /// why no figures could be drawn (the run's status stands)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub figures_error: Option<String>,
}

impl LaunchRecord {
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialize the record: {e}\n"))
    }

    /// Sets the status and last error line of the process called `name`.
    pub fn set_process(&mut self, name: &str, status: String, error: Option<String>) {
        let (s, e) = match name {
            "ground_monitor" => (
                &mut self.ground_monitor_status,
                &mut self.ground_monitor_error,
            ),
            "estimator" => (&mut self.estimator_status, &mut self.estimator_error),
            _ => (&mut self.sensor_sim_status, &mut self.sensor_sim_error),
        };
        *s = status;
        *e = error;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_final_record_replaces_the_first_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("launch.toml");
        let mut f = RecordFile::create_new(&p).unwrap();
        f.write(&"x".repeat(3000)).unwrap();
        f.write("state = \"finished\"\n").unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "state = \"finished\"\n"
        );
        assert_eq!(
            RecordFile::create_new(&p).unwrap_err().kind(),
            std::io::ErrorKind::AlreadyExists
        );
    }
}
