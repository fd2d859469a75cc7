//! Wake-ups of ring readers sent from a thread of their own, so the writer's loop never runs
//! iceoryx2's connection management.
//!
//! Why: every iceoryx2 0.10 `Notifier::notify*` first calls `update_connections`, and when the
//! set of listeners changed (a monitor connected, left or came back) that runs
//! `populate_listener_channels`, which allocates (a `Vec` per call, and the event channel it
//! opens per new listener). No public notify path skips it (`Monofier` needs
//! `for_each_listener`, which updates first), and updating at a "controlled point" leaves a
//! window in which a listener connects just before a notify. So the flight loop only marks the
//! ring as written (an atomic OR, then `Thread::unpark`: a futex wake, allocation-free) and
//! this thread, with its own node and notifiers, sends the wake-ups. The cost is one thread
//! hand-over on the way to the reader (`BENCHMARKS.md`).

use crate::channel::SetupError;
use crate::config::ConfigError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use shared_types::messages::ProcessKind;
use shared_types::services::EVENT_SENT;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

/// Most services one notify thread serves (bits of the pending mask).
pub const MAX_SERVICES: usize = 64;

struct Pending {
    /// bit i: service i was written since its last wake-up
    bits: AtomicU64,
    /// wake-ups requested / sent (for [`NotifyThread::flush`])
    requested: AtomicU64,
    sent: AtomicU64,
    failures: AtomicU64,
    stop: AtomicBool,
}

/// The notify thread of one process.
pub struct NotifyThread {
    services: Vec<&'static str>,
    pending: Arc<Pending>,
    thread: Thread,
    join: Option<JoinHandle<()>>,
}

/// A ring writer's side of the notify thread: marks its service as written.
#[derive(Clone)]
pub struct NotifyHandle {
    bit: u64,
    pending: Arc<Pending>,
    thread: Thread,
}

/// The notify thread could not start.
#[derive(Debug, thiserror::Error)]
pub enum NotifyError {
    #[error("notify thread: {0}")]
    Config(#[from] ConfigError),
    #[error("notify thread: {0}")]
    Setup(#[from] SetupError),
    #[error("notify thread: cannot start: {0}")]
    Spawn(std::io::Error),
    #[error("notify thread: {given} services given, at most {MAX_SERVICES}")]
    TooMany { given: usize },
    #[error("notify thread: ended during its start-up")]
    Gone,
}

impl NotifyHandle {
    /// The ring was written: its readers get a wake-up from the notify thread. Never blocks,
    /// never allocates.
    pub fn notify(&self) {
        // the bit before the count: a request counted by the thread has its bit set
        self.pending.bits.fetch_or(self.bit, Ordering::AcqRel);
        self.pending.requested.fetch_add(1, Ordering::AcqRel);
        self.thread.unpark();
    }
}

impl NotifyThread {
    /// Starts the thread with a node of its own (`process`'s name, `config`) and a notifier
    /// on the event service of each ring in `services`.
    pub fn spawn(
        config: &crate::IoxConfig,
        process: ProcessKind,
        services: &[&'static str],
    ) -> Result<NotifyThread, NotifyError> {
        if services.len() > MAX_SERVICES {
            return Err(NotifyError::TooMany {
                given: services.len(),
            });
        }
        let pending = Arc::new(Pending {
            bits: AtomicU64::new(0),
            requested: AtomicU64::new(0),
            sent: AtomicU64::new(0),
            failures: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let join = {
            let (config, pending) = (config.clone(), Arc::clone(&pending));
            let services = services.to_vec();
            std::thread::Builder::new()
                .name("ring-notify".into())
                .spawn(move || {
                    let notifiers = match open(&config, process, &services) {
                        Ok(n) => {
                            let _ = ready_tx.send(Ok(()));
                            n
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    run(&pending, &services, &notifiers.1);
                })
                .map_err(NotifyError::Spawn)?
        };
        ready_rx.recv().map_err(|_| NotifyError::Gone)??;
        Ok(NotifyThread {
            services: services.to_vec(),
            pending,
            thread: join.thread().clone(),
            join: Some(join),
        })
    }

    /// The handle a ring writer of `service` (one of those given at spawn) marks with.
    pub fn handle(&self, service: &str) -> Option<NotifyHandle> {
        let i = self.services.iter().position(|s| *s == service)?;
        Some(NotifyHandle {
            bit: 1 << i,
            pending: Arc::clone(&self.pending),
            thread: self.thread.clone(),
        })
    }

    /// Waits until every wake-up requested so far has been sent (or `timeout`); true if so.
    /// Not for a tick path: at the end of a run, so the final status reaches the readers.
    pub fn flush(&self, timeout: Duration) -> bool {
        let until = std::time::Instant::now() + timeout;
        let target = self.pending.requested.load(Ordering::Acquire);
        self.thread.unpark();
        while self.pending.sent.load(Ordering::Acquire) < target {
            if std::time::Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        true
    }

    /// Wake-ups that failed (logged once, then only counted).
    pub fn failures(&self) -> u64 {
        self.pending.failures.load(Ordering::Relaxed)
    }
}

impl Drop for NotifyThread {
    /// Sends what is pending, then stops the thread.
    fn drop(&mut self) {
        self.pending.stop.store(true, Ordering::Release);
        self.thread.unpark();
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

type Notifiers = (Node<ipc::Service>, Vec<Notifier<ipc::Service>>);

fn open(
    config: &crate::IoxConfig,
    process: ProcessKind,
    services: &[&'static str],
) -> Result<Notifiers, NotifyError> {
    let node = crate::create_node(config, process)?;
    let mut notifiers = Vec::with_capacity(services.len());
    for service in services {
        let n = crate::ring::event(&node, service)?
            .notifier_builder()
            .create()
            .map_err(|e| SetupError::Service {
                service: service.to_string(),
                reason: format!("notifier: {e:?}"),
            })?;
        notifiers.push(n);
    }
    Ok((node, notifiers))
}

fn run(pending: &Pending, services: &[&'static str], notifiers: &[Notifier<ipc::Service>]) {
    loop {
        // requests counted before the bits are taken are all served by this round
        let requested = pending.requested.load(Ordering::Acquire);
        let bits = pending.bits.swap(0, Ordering::AcqRel);
        for (i, n) in notifiers.iter().enumerate() {
            if bits & (1 << i) == 0 {
                continue;
            }
            if let Err(e) = n.notify_with_custom_event_id(EventId::new(EVENT_SENT)) {
                if pending.failures.fetch_add(1, Ordering::Relaxed) == 0 {
                    eprintln!(
                        "ring \"{}\": cannot wake its readers: {e:?} (later failures only counted)",
                        services[i]
                    );
                }
            }
        }
        pending.sent.fetch_max(requested, Ordering::AcqRel);
        if bits == 0 {
            if pending.stop.load(Ordering::Acquire) && pending.bits.load(Ordering::Acquire) == 0 {
                return;
            }
            std::thread::park();
        }
    }
}
