//! The run directory: one per run, created by that run and by no other.
//!
//! Two launchers started together used to share `runs/<name>-<secs>`, and one run's estimator
//! then failed on the other's checkpoint while the logs mixed. Now the directory is created
//! with `mkdir(2)` (which fails when it exists), and the run claims it by creating its
//! `launch.toml` with `O_EXCL`: of any number of launchers given the same directory, exactly
//! one gets it. The default name takes the next free `-2`, `-3`, ... suffix; a directory given
//! with `--output-dir` must not exist or be empty.

use crate::record::RecordFile;
use std::path::{Path, PathBuf};

/// File that claims a run directory (and records the run).
pub const RECORD_FILE: &str = "launch.toml";
/// Suffixes tried after `runs/<name>-<secs>` before giving up.
const MAX_SUFFIX: u32 = 1000;

/// The run directory could not be had.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error(
        "run directory {0} already holds files (an earlier run's outputs would mix with this \
         run's): give a new --output-dir, or remove it"
    )]
    NotEmpty(PathBuf),
    #[error(
        "run directory {0} belongs to another run (it holds its {RECORD_FILE}): give a new \
         --output-dir"
    )]
    Claimed(PathBuf),
    #[error("run directory {0} exists and is not a directory")]
    NotADirectory(PathBuf),
    #[error("run directory {path}: cannot create: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("no free run directory {0}-N for N up to {MAX_SUFFIX}")]
    NoFreeName(PathBuf),
}

/// A run directory created (or claimed, when given empty) by this run, with its record file.
#[derive(Debug)]
pub struct RunDir {
    pub path: PathBuf,
    pub record: RecordFile,
}

/// `explicit` (from `--output-dir`), or `<base>/<name>-<secs>` with the first free suffix.
pub fn create(
    explicit: Option<&Path>,
    base: &Path,
    name: &str,
    secs: u64,
) -> Result<RunDir, RunDirError> {
    match explicit {
        Some(dir) => create_given(dir),
        None => create_default(base, name, secs),
    }
}

fn create_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Create {
        path: path.to_path_buf(),
        source,
    }
}

fn create_given(dir: &Path) -> Result<RunDir, RunDirError> {
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(create_err(dir))?;
    }
    match std::fs::create_dir(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            if !dir.is_dir() {
                return Err(RunDirError::NotADirectory(dir.to_path_buf()));
            }
            if dir.join(RECORD_FILE).exists() {
                return Err(RunDirError::Claimed(dir.to_path_buf()));
            }
            let mut entries = std::fs::read_dir(dir).map_err(create_err(dir))?;
            if entries.next().is_some() {
                return Err(RunDirError::NotEmpty(dir.to_path_buf()));
            }
        }
        Err(e) => return Err(create_err(dir)(e)),
    }
    claim(dir)
}

fn create_default(base: &Path, name: &str, secs: u64) -> Result<RunDir, RunDirError> {
    std::fs::create_dir_all(base).map_err(create_err(base))?;
    let stem = base.join(format!("{name}-{secs}"));
    for n in 1..=MAX_SUFFIX {
        let dir = if n == 1 {
            stem.clone()
        } else {
            PathBuf::from(format!("{}-{n}", stem.display()))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return claim(&dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(create_err(&dir)(e)),
        }
    }
    Err(RunDirError::NoFreeName(stem))
}

/// Creates the record file with `O_EXCL`: the run that creates it owns the directory.
fn claim(dir: &Path) -> Result<RunDir, RunDirError> {
    let path = dir.join(RECORD_FILE);
    match RecordFile::create_new(&path) {
        Ok(record) => Ok(RunDir {
            path: dir.to_path_buf(),
            record,
        }),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            Err(RunDirError::Claimed(dir.to_path_buf()))
        }
        Err(e) => Err(create_err(dir)(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_name_takes_the_next_free_suffix() {
        let base = tempfile::tempdir().unwrap();
        let a = create(None, base.path(), "sc", 7).unwrap();
        let b = create(None, base.path(), "sc", 7).unwrap();
        let c = create(None, base.path(), "sc", 7).unwrap();
        assert_eq!(a.path, base.path().join("sc-7"));
        assert_eq!(b.path, base.path().join("sc-7-2"));
        assert_eq!(c.path, base.path().join("sc-7-3"));
        assert!(a.path.join(RECORD_FILE).is_file());
    }

    #[test]
    fn launchers_started_together_never_share_a_directory() {
        let base = tempfile::tempdir().unwrap();
        let dirs: Vec<PathBuf> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..16)
                .map(|_| s.spawn(|| create(None, base.path(), "sc", 42).unwrap().path))
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let mut unique = dirs.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 16, "{dirs:?}");
        // and the same explicit directory: exactly one gets it
        let given = base.path().join("given");
        let results: Vec<Result<RunDir, RunDirError>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8).map(|_| s.spawn(|| create_given(&given))).collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(results.iter().filter(|r| r.is_ok()).count(), 1);
        for e in results.iter().filter_map(|r| r.as_ref().err()) {
            assert!(
                matches!(e, RunDirError::Claimed(_) | RunDirError::NotEmpty(_)),
                "{e}"
            );
        }
    }

    #[test]
    fn a_given_directory_must_be_new_or_empty() {
        let base = tempfile::tempdir().unwrap();
        let fresh = base.path().join("a/b/run");
        assert_eq!(
            create(Some(&fresh), base.path(), "x", 1).unwrap().path,
            fresh
        );
        let e = create(Some(&fresh), base.path(), "x", 1).unwrap_err();
        assert!(matches!(e, RunDirError::Claimed(_)), "{e}");
        let empty = base.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        assert!(create(Some(&empty), base.path(), "x", 1).is_ok());
        let used = base.path().join("used");
        std::fs::create_dir(&used).unwrap();
        std::fs::write(used.join("estimator.log"), "old").unwrap();
        let e = create(Some(&used), base.path(), "x", 1).unwrap_err();
        assert!(matches!(e, RunDirError::NotEmpty(_)), "{e}");
        assert!(e.to_string().contains("used"), "{e}");
        let file = base.path().join("file");
        std::fs::write(&file, "").unwrap();
        let e = create(Some(&file), base.path(), "x", 1).unwrap_err();
        assert!(matches!(e, RunDirError::NotADirectory(_)), "{e}");
    }
}
