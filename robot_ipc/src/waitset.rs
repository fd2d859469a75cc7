//! A fixed-capacity, allocation-free wait set over iceoryx2 listeners, with a deadline per
//! attachment.
//!
//! Why not `iceoryx2::WaitSet`: in 0.10 `WaitSet::wait_and_process_once_with_timeout` collects
//! the triggered file descriptors into a fresh `Vec` on every wake-up (and
//! `handle_all_attachments` another), i.e. two heap allocations per tick, which the
//! estimator's no-allocation loop cannot afford. This one has the same semantics (event-driven
//! via the listeners' file descriptors, `ppoll(2)`, no busy polling, a missed-deadline report
//! per attachment) with its storage fixed at construction.

use iceoryx2::prelude::FileDescriptorBased;
use std::time::{Duration, Instant};

/// Index of an attachment, in attach order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AttachmentId(pub usize);

/// What woke the wait set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitEvent {
    /// The attachment has pending notifications: drain its listener, then its samples.
    Notified(AttachmentId),
    /// Nothing arrived on the attachment for its deadline (reported once per deadline period).
    MissedDeadline(AttachmentId),
}

/// How a wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// Events were handled (or a timeout / deadline passed).
    Handled,
    /// SIGINT or SIGTERM arrived (see [`crate::signals`]).
    TerminationRequested,
}

/// Attaching or waiting failed.
#[derive(Debug, thiserror::Error)]
pub enum WaitSetError {
    #[error("wait set is full ({0} attachments)")]
    Full(usize),
    #[error("poll(2) failed: {0}")]
    Poll(std::io::Error),
}

/// Fixed-capacity wait set for up to `N` attachments.
pub struct FixedWaitSet<const N: usize> {
    fds: [libc::pollfd; N],
    deadline: [Option<Duration>; N],
    last_activity: [Instant; N],
    len: usize,
}

impl<const N: usize> Default for FixedWaitSet<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> FixedWaitSet<N> {
    pub fn new() -> Self {
        FixedWaitSet {
            fds: [libc::pollfd {
                fd: -1,
                events: 0,
                revents: 0,
            }; N],
            deadline: [None; N],
            last_activity: [Instant::now(); N],
            len: 0,
        }
    }

    /// Attaches a listener-backed object; with a deadline, silence longer than it is reported.
    pub fn attach(
        &mut self,
        attachment: &impl FileDescriptorBased,
        deadline: Option<Duration>,
    ) -> Result<AttachmentId, WaitSetError> {
        if self.len == N {
            return Err(WaitSetError::Full(N));
        }
        // SAFETY: the fd is only polled while the attachment lives (the caller keeps both).
        let fd = unsafe { attachment.file_descriptor().native_handle() };
        self.fds[self.len] = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        self.deadline[self.len] = deadline;
        self.last_activity[self.len] = Instant::now();
        self.len += 1;
        Ok(AttachmentId(self.len - 1))
    }

    /// Restarts the deadline of `id` from now: data arrived for it by another path than its
    /// own listener (a sensor read on the tick-complete event, `crate::tick`).
    pub fn mark_active(&mut self, id: AttachmentId) {
        if id.0 < self.len {
            self.last_activity[id.0] = Instant::now();
        }
    }

    /// Restarts every deadline from now (e.g. once the data flow has begun).
    pub fn reset_deadlines(&mut self) {
        let now = Instant::now();
        for t in &mut self.last_activity[..self.len] {
            *t = now;
        }
    }

    /// Blocks until an attachment is notified, a deadline passes, `timeout` passes, or a
    /// termination signal arrives; then calls `on_event` for each event. Allocation-free.
    pub fn wait(
        &mut self,
        timeout: Option<Duration>,
        mut on_event: impl FnMut(WaitEvent),
    ) -> Result<WaitOutcome, WaitSetError> {
        if crate::signals::termination_requested() {
            return Ok(WaitOutcome::TerminationRequested);
        }
        let now = Instant::now();
        let mut wait = timeout;
        for i in 0..self.len {
            if let Some(d) = self.deadline[i] {
                let left = (self.last_activity[i] + d).saturating_duration_since(now);
                wait = Some(wait.map_or(left, |w| w.min(left)));
            }
        }
        // ppoll: to the nanosecond (poll(2) rounds up to whole ms), so a deadline is never
        // reported early and a short timeout (a spin before the next tick) is kept
        let ts = wait.map(|w| libc::timespec {
            tv_sec: w.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: w.subsec_nanos() as libc::c_long,
        });
        let ts_ptr = ts
            .as_ref()
            .map_or(std::ptr::null(), |t| t as *const libc::timespec);
        // SAFETY: fds[..len] are initialised pollfd entries we own; ts lives across the call.
        let n = unsafe {
            libc::ppoll(
                self.fds.as_mut_ptr(),
                self.len as libc::nfds_t,
                ts_ptr,
                std::ptr::null(),
            )
        };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(if crate::signals::termination_requested() {
                    WaitOutcome::TerminationRequested
                } else {
                    WaitOutcome::Handled
                });
            }
            return Err(WaitSetError::Poll(e));
        }
        let now = Instant::now();
        for i in 0..self.len {
            if self.fds[i].revents != 0 {
                self.fds[i].revents = 0;
                self.last_activity[i] = now;
                on_event(WaitEvent::Notified(AttachmentId(i)));
            } else if let Some(d) = self.deadline[i] {
                if now.duration_since(self.last_activity[i]) >= d {
                    self.last_activity[i] = now;
                    on_event(WaitEvent::MissedDeadline(AttachmentId(i)));
                }
            }
        }
        Ok(WaitOutcome::Handled)
    }
}
