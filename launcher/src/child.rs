//! The launched processes and their logs.
//!
//! A child's stderr (and, but for the monitor whose console is the terminal, its stdout) is a
//! pipe to the launcher, which copies it line by line into `<name>.log` and keeps the last
//! lines. So a log that cannot be written (full disk) costs the file, never the child: it
//! used to write its stderr to the full file itself and panic in `eprintln!` (exit 101)
//! before it could say why. The launcher keeps the lines it could not write, counts them, and
//! puts the child's last error line into `launch.toml`.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Lines of a child's output kept for the record.
const TAIL_LINES: usize = 32;

/// What a pump saw of one child's output.
#[derive(Debug, Default)]
pub struct Tail {
    pub lines: VecDeque<String>,
    /// the first failure to write the log file
    pub write_error: Option<String>,
    pub lines_lost: u64,
}

impl Tail {
    /// The last line that reports an error (`error:`, a panic), else the last line.
    pub fn last_error(&self) -> Option<String> {
        self.lines
            .iter()
            .rev()
            .find(|l| l.contains("error:") || l.contains("panicked"))
            .or_else(|| self.lines.back())
            .cloned()
    }
}

/// Copies a pipe into a log file on a thread of its own until every writer closed it.
pub struct Pump {
    tail: Arc<Mutex<Tail>>,
    thread: Option<JoinHandle<()>>,
}

impl Pump {
    fn start(
        reader: File,
        log: Option<File>,
        log_path: PathBuf,
        log_error: Option<String>,
    ) -> Pump {
        let tail = Arc::new(Mutex::new(Tail {
            write_error: log_error,
            ..Tail::default()
        }));
        let t = Arc::clone(&tail);
        let thread = std::thread::spawn(move || {
            let mut log = log;
            let mut reader = BufReader::new(reader);
            let mut line = Vec::new();
            loop {
                line.clear();
                match reader.read_until(b'\n', &mut line) {
                    Ok(0) => break,
                    Ok(_) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(_) => break,
                }
                let written = match &mut log {
                    Some(f) => match f.write_all(&line) {
                        Ok(()) => true,
                        Err(e) => {
                            let mut tail = t.lock().unwrap_or_else(|p| p.into_inner());
                            tail.write_error.get_or_insert_with(|| {
                                format!("{}: cannot write: {e}", log_path.display())
                            });
                            false
                        }
                    },
                    None => false,
                };
                if !written {
                    log = None;
                }
                let mut tail = t.lock().unwrap_or_else(|p| p.into_inner());
                if !written {
                    tail.lines_lost += 1;
                }
                if tail.lines.len() == TAIL_LINES {
                    tail.lines.pop_front();
                }
                tail.lines
                    .push_back(String::from_utf8_lossy(&line).trim_end().to_string());
            }
        });
        Pump {
            tail,
            thread: Some(thread),
        }
    }

    /// Waits for the end of the output (the child and every copy of the pipe closed).
    pub fn finish(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// What was seen so far.
    pub fn tail(&self) -> std::sync::MutexGuard<'_, Tail> {
        self.tail.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// One launched process.
pub struct Proc {
    pub name: &'static str,
    pub child: Child,
    pub status: Option<ExitStatus>,
    pub pump: Pump,
}

impl Proc {
    /// Sends `sig` if the process has not been reaped.
    pub fn signal(&self, sig: libc::c_int) {
        if self.status.is_none() {
            // SAFETY: kill(2) on the pid of a child we own and have not reaped.
            unsafe { libc::kill(self.child.id() as libc::pid_t, sig) };
        }
    }
}

/// A pipe with both ends close-on-exec (the child gets its end through dup2, which clears it).
fn pipe() -> std::io::Result<(File, File)> {
    let mut fds = [0; 2];
    // SAFETY: pipe2(2) fills two descriptors we then own
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: both descriptors are fresh and owned by nobody else
    let (r, w) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    Ok((File::from(r), File::from(w)))
}

/// Spawns `cmd` as `name` with its stderr (and its stdout unless `stdout_inherit`) pumped into
/// `log_path` (appended: a restarted process continues its log).
pub fn spawn(
    name: &'static str,
    mut cmd: Command,
    log_path: &Path,
    stdout_inherit: bool,
) -> std::io::Result<Proc> {
    let (reader, writer) = pipe()?;
    let stdout = if stdout_inherit {
        Stdio::inherit()
    } else {
        Stdio::from(writer.try_clone()?)
    };
    cmd.stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::from(writer));
    let (log, log_error) = match std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_path)
    {
        Ok(f) => (Some(f), None),
        Err(e) => (
            None,
            Some(format!("{}: cannot create: {e}", log_path.display())),
        ),
    };
    let child = cmd.spawn()?;
    // the write ends now live only in the child (cmd is dropped here): EOF when it ends
    drop(cmd);
    Ok(Proc {
        name,
        child,
        status: None,
        pump: Pump::start(reader, log, log_path.to_path_buf(), log_error),
    })
}
