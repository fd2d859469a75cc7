//! iceoryx2 plumbing shared by the space-robot processes (`sensor_sim`, `estimator`,
//! `ground_monitor`, the launcher): per-run configuration, typed channels with layout-version
//! checks, an allocation-free wait set, signal handling, stale-resource cleanup and buffers
//! that are resident from start-up.
//! The numerical crates' library cores stay free of IPC; only their binaries use this.

pub mod channel;
pub mod cleanup;
pub mod cli;
pub mod clock;
pub mod config;
pub mod notify;
pub mod realtime;
pub mod resident;
pub mod ring;
pub mod signals;
pub mod tick;
pub mod waitset;
pub mod wakeups;

pub use channel::{monotonic_ns, Qos, ReceiveError, Receiver, SendError, Sender, SetupError};
pub use clock::{Clock, ManualClock, MonotonicClock, Wake};
pub use config::{create_node, init_logging, ConfigError, IpcArgs, IpcSettings};
pub use notify::{NotifyError, NotifyHandle, NotifyThread};
pub use realtime::{RealtimeArgs, RealtimeError, RealtimeSettings};
pub use resident::{string_resident, touch_spare, vec_resident, ResidentWriter};
pub use ring::{RingReader, RingWriter, Stamped};
pub use tick::{TickError, TickListener, TickNotifier};
pub use waitset::{AttachmentId, FixedWaitSet, WaitEvent, WaitOutcome, WaitSetError};

pub use iceoryx2::config::Config as IoxConfig;
pub use iceoryx2::prelude::{ipc, Node};
