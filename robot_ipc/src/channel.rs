//! Typed publish-subscribe channels: a pub-sub service with the [`MsgHeader`] user header plus
//! a companion event service of the same name, so a receiver's listener wakes a wait set.
//!
//! Every service carries the layout-version attribute; opening a service created by a process
//! built against another layout fails with [`SetupError::LayoutMismatch`].

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use shared_types::messages::{MsgHeader, ProcessKind, LAYOUT_VERSION};
use shared_types::services::{self as names, EVENT_SENT, LAYOUT_ATTRIBUTE};
use std::fmt::Debug;
use std::time::Duration;

/// Quality of service of one channel; every process derives it from the service name, so all
/// sides agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub buffer: usize,
    pub history: usize,
    /// true: a full subscriber buffer drops its oldest sample (the publisher never blocks).
    pub safe_overflow: bool,
}

impl Qos {
    pub const SENSOR: Qos = Qos {
        buffer: names::SENSOR_BUFFER,
        history: 0,
        safe_overflow: true,
    };
    pub const ESTIMATES: Qos = Qos {
        buffer: names::ESTIMATES_BUFFER,
        history: 0,
        safe_overflow: true,
    };
    pub const STATUS: Qos = Qos {
        buffer: names::STATUS_BUFFER,
        history: 1,
        safe_overflow: true,
    };
}

/// A channel could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("service \"{service}\": invalid name: {reason}")]
    Name { service: String, reason: String },
    #[error(
        "service \"{service}\" has message layout version {theirs}, this build uses \
         {LAYOUT_VERSION}: all processes must be built from the same source"
    )]
    LayoutMismatch { service: String, theirs: String },
    #[error(
        "service \"{service}\" carries a different payload type (another layout version \
         {LAYOUT_VERSION} build?): {reason}"
    )]
    IncompatibleType { service: String, reason: String },
    #[error("service \"{service}\": {reason}")]
    Service { service: String, reason: String },
    #[error("service \"{service}\": cannot create {port}: {reason}")]
    Port {
        service: String,
        port: &'static str,
        reason: String,
    },
}

/// Sending failed.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    #[error("service \"{service}\": cannot send: {reason}")]
    Send {
        service: &'static str,
        reason: String,
    },
}

/// Receiving failed.
#[derive(Debug, thiserror::Error)]
pub enum ReceiveError {
    #[error("service \"{service}\": cannot receive: {reason}")]
    Receive {
        service: &'static str,
        reason: String,
    },
    #[error("service \"{service}\": message with layout version {got}, expected {LAYOUT_VERSION}")]
    Layout { service: &'static str, got: u32 },
}

fn layout_key() -> AttributeKey {
    AttributeKey::try_from(LAYOUT_ATTRIBUTE).expect("constant attribute key fits")
}

fn layout_value() -> AttributeValue {
    AttributeValue::try_from(LAYOUT_VERSION.to_string().as_str())
        .expect("a decimal u32 fits an attribute value")
}

fn service_name(service: &str) -> Result<ServiceName, SetupError> {
    ServiceName::new(service).map_err(|e| SetupError::Name {
        service: service.to_string(),
        reason: format!("{e:?}"),
    })
}

/// Opens or creates the pub-sub service `service`, checking the layout version.
fn open_pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    service: &str,
    qos: Qos,
) -> Result<PubSubFactory<ipc::Service, T, MsgHeader>, SetupError> {
    let name = service_name(service)?;
    let verifier = AttributeVerifier::new()
        .require(&layout_key(), &layout_value())
        .map_err(|e| SetupError::Service {
            service: service.to_string(),
            reason: format!("{e:?}"),
        })?;
    let builder = || {
        node.service_builder(&name)
            .publish_subscribe::<T>()
            .user_header::<MsgHeader>()
            .subscriber_max_buffer_size(qos.buffer)
            .history_size(qos.history)
            .enable_safe_overflow(qos.safe_overflow)
            .max_subscribers(names::MAX_SUBSCRIBERS)
            .max_publishers(2)
            .max_nodes(names::MAX_NODES)
    };
    // Processes start together: creation races resolve within a few retries.
    let mut last = String::new();
    for attempt in 0..50 {
        match builder().open_or_create_with_attributes(&verifier) {
            Ok(f) => return Ok(f),
            Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleAttributes,
            )) => {
                let theirs = builder()
                    .open()
                    .ok()
                    .and_then(|f| {
                        f.attributes()
                            .key_value(&layout_key(), 0)
                            .map(|v| v.to_string())
                    })
                    .unwrap_or_else(|| "<none>".into());
                return Err(SetupError::LayoutMismatch {
                    service: service.to_string(),
                    theirs,
                });
            }
            Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            )) => {
                return Err(SetupError::IncompatibleType {
                    service: service.to_string(),
                    reason: "IncompatibleTypes".into(),
                })
            }
            Err(e) => {
                last = format!("{e:?}");
                if attempt < 49 {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
    }
    Err(SetupError::Service {
        service: service.to_string(),
        reason: last,
    })
}

pub(crate) fn open_event(
    node: &Node<ipc::Service>,
    service: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, SetupError> {
    let name = service_name(service)?;
    let mut last = String::new();
    for attempt in 0..50 {
        match node
            .service_builder(&name)
            .event()
            .max_nodes(names::MAX_NODES)
            .open_or_create()
        {
            Ok(f) => return Ok(f),
            Err(e) => {
                last = format!("{e:?}");
                if attempt < 49 {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
    }
    Err(SetupError::Service {
        service: format!("{service} (event)"),
        reason: last,
    })
}

/// CLOCK_MONOTONIC in ns (system-wide, comparable between processes on one machine).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Publishing end of a channel: publisher + notifier.
#[derive(Debug)]
pub struct Sender<T: Debug + ZeroCopySend + Copy + 'static> {
    service: &'static str,
    source: ProcessKind,
    publisher: Publisher<ipc::Service, T, MsgHeader>,
    notifier: Notifier<ipc::Service>,
    factory: PubSubFactory<ipc::Service, T, MsgHeader>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    pub fn new(
        node: &Node<ipc::Service>,
        service: &'static str,
        qos: Qos,
        source: ProcessKind,
    ) -> Result<Self, SetupError> {
        let factory = open_pubsub::<T>(node, service, qos)?;
        let port_err = |port, e: String| SetupError::Port {
            service: service.to_string(),
            port,
            reason: e,
        };
        let publisher = factory
            .publisher_builder()
            .max_loaned_samples(2)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| port_err("publisher", format!("{e:?}")))?;
        let notifier = open_event(node, service)?
            .notifier_builder()
            .create()
            .map_err(|e| port_err("notifier", format!("{e:?}")))?;
        Ok(Sender {
            service,
            source,
            publisher,
            notifier,
            factory,
        })
    }

    /// Publishes `payload` for `tick` at time `t` and wakes the listeners. Allocation-free.
    pub fn send(&self, tick: u64, t: f64, payload: &T) -> Result<(), SendError> {
        self.send_quiet(tick, t, payload)?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(EVENT_SENT))
            .map_err(|e| SendError::Send {
                service: self.service,
                reason: format!("{e:?}"),
            })?;
        Ok(())
    }

    /// Publishes like [`send`](Self::send) but wakes no listener: for messages whose
    /// consumer is woken once per tick ([`crate::tick::TickNotifier`]). Allocation-free.
    pub fn send_quiet(&self, tick: u64, t: f64, payload: &T) -> Result<(), SendError> {
        let err = |reason: String| SendError::Send {
            service: self.service,
            reason,
        };
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err(format!("{e:?}")))?;
        *sample.user_header_mut() = MsgHeader {
            layout_version: LAYOUT_VERSION,
            source: self.source as u32,
            tick,
            t,
            sent_ns: monotonic_ns(),
        };
        let sample = sample.write_payload(*payload);
        sample.send().map_err(|e| err(format!("{e:?}")))?;
        Ok(())
    }

    /// Connects subscribers that came up since the last send and hands them the history.
    pub fn update_connections(&self) -> Result<(), SendError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| SendError::Send {
                service: self.service,
                reason: format!("{e:?}"),
            })
    }

    /// Subscribers currently connected to this channel's service.
    pub fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    pub fn service(&self) -> &'static str {
        self.service
    }
}

/// Receiving end of a channel: subscriber + listener; attach it to a wait set.
#[derive(Debug)]
pub struct Receiver<T: Debug + ZeroCopySend + Copy + 'static> {
    service: &'static str,
    subscriber: Subscriber<ipc::Service, T, MsgHeader>,
    listener: Listener<ipc::Service>,
    factory: PubSubFactory<ipc::Service, T, MsgHeader>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    pub fn new(
        node: &Node<ipc::Service>,
        service: &'static str,
        qos: Qos,
    ) -> Result<Self, SetupError> {
        let factory = open_pubsub::<T>(node, service, qos)?;
        let port_err = |port, e: String| SetupError::Port {
            service: service.to_string(),
            port,
            reason: e,
        };
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(qos.buffer)
            .create()
            .map_err(|e| port_err("subscriber", format!("{e:?}")))?;
        let listener = open_event(node, service)?
            .listener_builder()
            .create()
            .map_err(|e| port_err("listener", format!("{e:?}")))?;
        Ok(Receiver {
            service,
            subscriber,
            listener,
            factory,
        })
    }

    /// Consumes pending wake-ups (call after the wait set reported this receiver).
    pub fn drain_events(&self) -> Result<(), ReceiveError> {
        crate::wakeups::drain_wakeups(&self.listener)
            .map(|_| ())
            .map_err(|e| ReceiveError::Receive {
                service: self.service,
                reason: format!("{e:?}"),
            })
    }

    /// The next message, copied out of shared memory. Allocation-free.
    pub fn receive(&self) -> Result<Option<(MsgHeader, T)>, ReceiveError> {
        match self.subscriber.receive() {
            Ok(None) => Ok(None),
            Ok(Some(sample)) => {
                let header = *sample.user_header();
                if header.layout_version != LAYOUT_VERSION {
                    return Err(ReceiveError::Layout {
                        service: self.service,
                        got: header.layout_version,
                    });
                }
                Ok(Some((header, *sample.payload())))
            }
            Err(e) => Err(ReceiveError::Receive {
                service: self.service,
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Connects to publishers that came up since the last receive (this allocates: call it at
    /// start-up, not in a steady-state loop).
    pub fn update_connections(&self) -> Result<(), ReceiveError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.subscriber
            .update_connections()
            .map_err(|e| ReceiveError::Receive {
                service: self.service,
                reason: format!("{e:?}"),
            })
    }

    /// Publishers currently connected to this channel's service.
    pub fn publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    pub fn service(&self) -> &'static str {
        self.service
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> FileDescriptorBased for Receiver<T> {
    fn file_descriptor(&self) -> &FileDescriptor {
        self.listener.file_descriptor()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> SynchronousMultiplexing for Receiver<T> {}
