//! An allocation-free sequenced ring in shared memory, for the estimator's outputs.
//!
//! Why not publish-subscribe there: in iceoryx2 0.10 every `Publisher::loan_uninit` (and so
//! every `send_copy`) creates an `Rc` (`ChunkMutSharedState`), one heap allocation per message,
//! which the estimator's no-allocation loop cannot afford. A blackboard's entry handles are
//! created once and `update_with_copy` writes in place. So the writer keeps `N` entries keyed
//! `0..N`; message number `seq` goes to entry `seq % N` with its header, and a companion event
//! service wakes the readers. A reader takes entries in `seq` order; an entry already rewritten
//! with a later `seq` means it fell more than `N` behind (counted as lost). The writer never
//! waits for a reader. With `N = 1` it is a "latest value" cell (status, info).
//!
//! Restarted writers: a killed writer's entry handles stay claimed in shared memory (iceoryx2
//! 0.10 dead-node cleanup removes its node and port but does not release an entry's producer
//! flag), so the blackboard holds [`GENERATIONS`] generations of `N` entries (keys
//! `g*N .. g*N+N`). A writer takes the first free generation and, if the ring already exists,
//! continues the publication numbers after the highest one written. A reader looks message
//! `seq` up in slot `seq % N` of every generation.

use crate::channel::{monotonic_ns, SetupError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::reader::EntryHandle;
use iceoryx2::port::writer::EntryHandleMut;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use shared_types::messages::{MsgHeader, ProcessKind, LAYOUT_VERSION};
use shared_types::services::{self as names, EVENT_SENT, LAYOUT_ATTRIBUTE};
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// Generations of entries per ring: a writer takes the first generation whose entry handles
/// are free, so a restarted writer (the estimator after a crash) can write the ring that its
/// readers still hold; up to `GENERATIONS - 1` restarts per ring.
pub const GENERATIONS: usize = 4;

/// One ring entry: the publication number, the message header and the payload.
#[derive(Debug, Clone, Copy)]
#[repr(C)]
pub struct Stamped<T: Copy> {
    /// 1-based publication number; 0 = never written.
    pub seq: u64,
    pub header: MsgHeader,
    pub payload: T,
}

// SAFETY: repr(C), Copy, made only of ZeroCopySend fields (u64, MsgHeader, T).
unsafe impl<T: ZeroCopySend + Copy> ZeroCopySend for Stamped<T> {}

/// How a writer wakes the readers.
enum Wake {
    /// its own notifier, from the writing thread (allocates when the readers changed)
    Inline(Box<Notifier<ipc::Service>>),
    /// through a [`crate::notify::NotifyThread`] (allocation-free on the writing thread)
    Deferred(crate::notify::NotifyHandle),
}

/// Writing side of a ring (one per service; created by the writer).
pub struct RingWriter<T: ZeroCopySend + Copy + Debug + 'static> {
    service: &'static str,
    source: ProcessKind,
    entries: Vec<EntryHandleMut<ipc::Service, u64, Stamped<T>>>,
    wake: Wake,
    seq: u64,
    _writer: iceoryx2::port::writer::Writer<ipc::Service, u64>,
    _service: iceoryx2::service::port_factory::blackboard::PortFactory<ipc::Service, u64>,
}

fn err(service: &str, reason: String) -> SetupError {
    SetupError::Service {
        service: service.to_string(),
        reason,
    }
}

fn layout() -> (AttributeKey, AttributeValue) {
    (
        AttributeKey::try_from(LAYOUT_ATTRIBUTE).expect("constant attribute key fits"),
        AttributeValue::try_from(LAYOUT_VERSION.to_string().as_str())
            .expect("a decimal u32 fits an attribute value"),
    )
}

pub(crate) fn event(
    node: &Node<ipc::Service>,
    service: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, SetupError> {
    let name = ServiceName::new(&format!("{service}/event"))
        .map_err(|e| err(service, format!("{e:?}")))?;
    node.service_builder(&name)
        .event()
        .max_nodes(names::MAX_NODES)
        .open_or_create()
        .map_err(|e| err(service, format!("event: {e:?}")))
}

impl<T: ZeroCopySend + Copy + Debug + 'static> RingWriter<T> {
    /// Creates the ring with `n` entries, each holding `empty` until written.
    pub fn create(
        node: &Node<ipc::Service>,
        service: &'static str,
        n: usize,
        empty: T,
        source: ProcessKind,
    ) -> Result<Self, SetupError> {
        let name = ServiceName::new(service).map_err(|e| err(service, format!("{e:?}")))?;
        let blank = Stamped {
            seq: 0,
            header: MsgHeader::default(),
            payload: empty,
        };
        let mut creator = node
            .service_builder(&name)
            .blackboard_creator::<u64>()
            .max_readers(names::MAX_SUBSCRIBERS)
            .max_nodes(names::MAX_NODES);
        for key in 0..(GENERATIONS * n) as u64 {
            creator = creator.add::<Stamped<T>>(key, blank);
        }
        let (k, v) = layout();
        let spec = AttributeSpecifier::new()
            .define(&k, &v)
            .map_err(|e| err(service, format!("{e:?}")))?;
        let (factory, seq) = match creator.create_with_attributes(&spec) {
            Ok(f) => (f, 0),
            // A restarted writer (the estimator after a crash): the ring survives while readers
            // hold it. Take it over once the dead writer's port is gone (stale cleanup at
            // node creation) and continue the publication numbers, so readers go on seamlessly.
            Err(iceoryx2::service::builder::blackboard::BlackboardCreateError::AlreadyExists) => {
                take_over::<T>(node, service, &name, n)?
            }
            Err(e) => return Err(err(service, format!("cannot create blackboard: {e:?}"))),
        };
        let writer = {
            let mut attempt = 0;
            loop {
                match factory.writer_builder().create() {
                    Ok(w) => break w,
                    Err(e) if attempt >= 100 => return Err(err(service, format!("writer: {e:?}"))),
                    Err(_) => {
                        attempt += 1;
                        std::thread::sleep(Duration::from_millis(20));
                    }
                }
            }
        };
        // The first generation whose entries are free: a crashed writer's entry handles stay
        // claimed in shared memory (iceoryx2 0.10 dead-node cleanup does not release them).
        let mut entries = None;
        let mut last_err = None;
        for g in 0..GENERATIONS as u64 {
            let got = (g * n as u64..(g + 1) * n as u64)
                .map(|key| writer.entry::<Stamped<T>>(&key))
                .collect::<Result<Vec<_>, _>>();
            match got {
                Ok(e) => {
                    entries = Some(e);
                    break;
                }
                Err(e) => last_err = Some(e),
            }
        }
        let entries = entries.ok_or_else(|| {
            err(
                service,
                format!("entry: all {GENERATIONS} generations taken ({last_err:?})"),
            )
        })?;
        let notifier = event(node, service)?
            .notifier_builder()
            .create()
            .map_err(|e| err(service, format!("notifier: {e:?}")))?;
        Ok(RingWriter {
            service,
            source,
            entries,
            wake: Wake::Inline(Box::new(notifier)),
            seq,
            _writer: writer,
            _service: factory,
        })
    }

    /// From now on the readers are woken by `notify` (a [`crate::notify::NotifyThread`]'s
    /// handle for this service) instead of this writer's own notifier: then [`RingWriter::write`]
    /// never allocates, even when readers come and go.
    pub fn notify_from(mut self, notify: crate::notify::NotifyHandle) -> Self {
        self.wake = Wake::Deferred(notify);
        self
    }

    /// Writes the next message and wakes the readers. Allocation-free while the set of readers
    /// stays the same; always with [`RingWriter::notify_from`].
    pub fn write(&mut self, tick: u64, t: f64, payload: &T) -> Result<(), crate::SendError> {
        self.seq += 1;
        let slot = (self.seq % self.entries.len() as u64) as usize;
        self.entries[slot].update_with_copy(Stamped {
            seq: self.seq,
            header: MsgHeader {
                layout_version: LAYOUT_VERSION,
                source: self.source as u32,
                tick,
                t,
                sent_ns: monotonic_ns(),
            },
            payload: *payload,
        });
        match &self.wake {
            Wake::Inline(n) => n
                .notify_with_custom_event_id(EventId::new(EVENT_SENT))
                .map(|_| ())
                .map_err(|e| crate::SendError::Send {
                    service: self.service,
                    reason: format!("{e:?}"),
                }),
            Wake::Deferred(h) => {
                h.notify();
                Ok(())
            }
        }
    }

    pub fn service(&self) -> &'static str {
        self.service
    }
}

/// Opens an existing ring of `n` entries for a new writer: the factory and the highest
/// publication number written so far.
fn take_over<T: ZeroCopySend + Copy + Debug + 'static>(
    node: &Node<ipc::Service>,
    service: &'static str,
    name: &ServiceName,
    n: usize,
) -> Result<
    (
        iceoryx2::service::port_factory::blackboard::PortFactory<ipc::Service, u64>,
        u64,
    ),
    SetupError,
> {
    let (k, v) = layout();
    let verifier = AttributeVerifier::new()
        .require(&k, &v)
        .map_err(|e| err(service, format!("{e:?}")))?;
    let factory = node
        .service_builder(name)
        .blackboard_opener::<u64>()
        .max_readers(names::MAX_SUBSCRIBERS)
        .max_nodes(names::MAX_NODES)
        .open_with_attributes(&verifier)
        .map_err(|e| err(service, format!("cannot reopen blackboard: {e:?}")))?;
    let reader = factory
        .reader_builder()
        .create()
        .map_err(|e| err(service, format!("reader: {e:?}")))?;
    let mut seq = 0;
    for key in 0..(GENERATIONS * n) as u64 {
        let e = reader
            .entry::<Stamped<T>>(&key)
            .map_err(|e| err(service, format!("entry: {e:?}")))?;
        seq = seq.max(e.get().seq);
    }
    Ok((factory, seq))
}

/// Reading side of a ring.
pub struct RingReader<T: ZeroCopySend + Copy + Debug + 'static> {
    service: &'static str,
    /// entries per generation
    n: usize,
    /// `GENERATIONS * n` entries, generation `g` at `g * n .. (g + 1) * n`
    entries: Vec<EntryHandle<ipc::Service, u64, Stamped<T>>>,
    listener: Listener<ipc::Service>,
    /// next publication number to take
    next: u64,
    lost: u64,
    _reader: iceoryx2::port::reader::Reader<ipc::Service, u64>,
    _service: iceoryx2::service::port_factory::blackboard::PortFactory<ipc::Service, u64>,
}

impl<T: ZeroCopySend + Copy + Debug + 'static> RingReader<T> {
    /// Opens the ring of `n` entries, waiting up to `timeout` for its writer to create it.
    pub fn open(
        node: &Node<ipc::Service>,
        service: &'static str,
        n: usize,
        timeout: Duration,
    ) -> Result<Self, SetupError> {
        let name = ServiceName::new(service).map_err(|e| err(service, format!("{e:?}")))?;
        let (k, v) = layout();
        let verifier = AttributeVerifier::new()
            .require(&k, &v)
            .map_err(|e| err(service, format!("{e:?}")))?;
        // subscribe to the wake-ups first, so nothing written after the open is missed
        let listener = event(node, service)?
            .listener_builder()
            .create()
            .map_err(|e| err(service, format!("listener: {e:?}")))?;
        let until = Instant::now() + timeout;
        let factory = loop {
            let opened = node
                .service_builder(&name)
                .blackboard_opener::<u64>()
                .max_readers(names::MAX_SUBSCRIBERS)
                .max_nodes(names::MAX_NODES)
                .open_with_attributes(&verifier);
            match opened {
                Ok(f) => break f,
                Err(iceoryx2::service::builder::blackboard::BlackboardOpenError::IncompatibleAttributes) => {
                    return Err(SetupError::LayoutMismatch {
                        service: service.to_string(),
                        theirs: "another".into(),
                    })
                }
                Err(e) => {
                    if Instant::now() >= until || crate::signals::termination_requested() {
                        return Err(err(service, format!("cannot open blackboard: {e:?}")));
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        };
        let reader = factory
            .reader_builder()
            .create()
            .map_err(|e| err(service, format!("reader: {e:?}")))?;
        let entries = (0..(GENERATIONS * n) as u64)
            .map(|key| reader.entry::<Stamped<T>>(&key))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| err(service, format!("entry: {e:?}")))?;
        Ok(RingReader {
            service,
            n,
            entries,
            listener,
            next: 1,
            lost: 0,
            _reader: reader,
            _service: factory,
        })
    }

    /// Consumes pending wake-ups.
    pub fn drain_events(&self) -> Result<(), crate::ReceiveError> {
        crate::wakeups::drain_wakeups(&self.listener)
            .map(|_| ())
            .map_err(|e| crate::ReceiveError::Receive {
                service: self.service,
                reason: format!("{e:?}"),
            })
    }

    /// The next message in publication order, if written. Allocation-free.
    pub fn take_next(&mut self) -> Option<(MsgHeader, T)> {
        let n = self.n as u64;
        loop {
            let slot = (self.next % n) as usize;
            // the slot in every generation: the one holding `next` wins; otherwise the newest
            let mut newest = 0;
            for g in 0..GENERATIONS {
                let e = *self.entries[g * self.n + slot].get();
                if e.seq == self.next {
                    self.next += 1;
                    return Some((e.header, e.payload));
                }
                newest = newest.max(e.seq);
            }
            if newest > self.next {
                // overwritten: the reader fell more than N behind
                let oldest = newest + 1 - n;
                let skip = oldest.max(self.next + 1) - self.next;
                self.lost += skip;
                self.next += skip;
                continue;
            }
            return None;
        }
    }

    /// The most recently written message (for `N = 1` cells), if any.
    pub fn latest(&mut self) -> Option<(MsgHeader, T)> {
        let mut newest = None;
        while let Some(m) = self.take_next() {
            newest = Some(m);
        }
        newest
    }

    /// Messages lost because this reader fell more than N behind.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    pub fn service(&self) -> &'static str {
        self.service
    }
}

impl<T: ZeroCopySend + Copy + Debug + 'static> Debug for RingReader<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RingReader({})", self.service)
    }
}

impl<T: ZeroCopySend + Copy + Debug + 'static> FileDescriptorBased for RingReader<T> {
    fn file_descriptor(&self) -> &FileDescriptor {
        self.listener.file_descriptor()
    }
}
