//! The tick-complete event ([`shared_types::services::TICK_SERVICE`]): the sensors publish a
//! tick's messages without waking anyone ([`crate::Sender::send_quiet`]) and then notify this
//! event once, so the estimator wakes once per complete tick instead of once per message
//! (each wake-up of an idle process costs about one raw hop, `ipc_probe`).

use crate::channel::{open_event, SetupError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use shared_types::services::{EVENT_TICK_COMPLETE, TICK_SERVICE};

/// Notifying or draining the tick event failed.
#[derive(Debug, thiserror::Error)]
#[error("service \"{TICK_SERVICE}\": {reason}")]
pub struct TickError {
    reason: String,
}

/// The sensors' side: one notification per tick.
#[derive(Debug)]
pub struct TickNotifier {
    notifier: Notifier<ipc::Service>,
}

impl TickNotifier {
    pub fn new(node: &Node<ipc::Service>) -> Result<Self, SetupError> {
        let notifier = open_event(node, TICK_SERVICE)?
            .notifier_builder()
            .create()
            .map_err(|e| SetupError::Port {
                service: TICK_SERVICE.to_string(),
                port: "notifier",
                reason: format!("{e:?}"),
            })?;
        Ok(TickNotifier { notifier })
    }

    /// Every sensor message of `tick` is published: wake the listeners. Allocation-free.
    pub fn complete(&self) -> Result<(), TickError> {
        self.notifier
            .notify_with_custom_event_id(EventId::new(EVENT_TICK_COMPLETE))
            .map(|_| ())
            .map_err(|e| TickError {
                reason: format!("cannot notify: {e:?}"),
            })
    }
}

/// The consumer's side: attach it to a [`crate::FixedWaitSet`].
#[derive(Debug)]
pub struct TickListener {
    listener: Listener<ipc::Service>,
}

impl TickListener {
    pub fn new(node: &Node<ipc::Service>) -> Result<Self, SetupError> {
        let listener = open_event(node, TICK_SERVICE)?
            .listener_builder()
            .create()
            .map_err(|e| SetupError::Port {
                service: TICK_SERVICE.to_string(),
                port: "listener",
                reason: format!("{e:?}"),
            })?;
        Ok(TickListener { listener })
    }

    /// Consumes the pending notifications (call after the wait set reported this listener).
    pub fn drain(&self) -> Result<(), TickError> {
        crate::wakeups::drain_wakeups(&self.listener)
            .map(|_| ())
            .map_err(|e| TickError {
                reason: format!("cannot receive: {e:?}"),
            })
    }
}

impl FileDescriptorBased for TickListener {
    fn file_descriptor(&self) -> &FileDescriptor {
        self.listener.file_descriptor()
    }
}

impl SynchronousMultiplexing for TickListener {}
