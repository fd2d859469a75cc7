//! Consuming an iceoryx2 listener's wake-ups without losing later ones.
//!
//! iceoryx2 0.10's event (`UnixDatagramShmCountingBitSet`, iceoryx2-cal `event/common.rs`) keeps a
//! notification state next to the bit set: a notifier sends a datagram (the listener's file
//! descriptor becomes readable) only when the state is not already NOTIFIED, and sets it to
//! NOTIFIED after the send. `Listener::try_wait` first swaps NOTIFIED -> IDLE, then empties the
//! socket and drains the bit set. A notification that lands between that swap and the emptying
//! loses its datagram but leaves the state NOTIFIED: from then on every notifier skips the
//! datagram, the descriptor never becomes readable again and a process that waits on it sleeps
//! until its timeout, however many notifications follow. This stalled a lockstep soak once
//! (the simulator waited 20 s for acknowledgements of ticks whose wake-up the estimator never
//! got; RELIABILITY.md, "Lost wake-ups").
//!
//! The race always hands the lost notification's event to the same `try_wait` call (its bit is
//! set before the datagram is sent), so a call that drains no event cannot have left the state
//! stuck, and one that starts stuck resets it. [`drain_wakeups`] therefore repeats `try_wait`
//! until a call drains nothing.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::ipc;

/// Upper bound of `try_wait` calls per drain: a notifier firing without pause could otherwise
/// keep the caller here; each call that drains something is one it would have woken for anyway.
pub const MAX_DRAIN_CALLS: usize = 1024;

/// Consumes every pending wake-up of `listener` and leaves it able to wake its waiter on the
/// next notification (see the module documentation). Returns the events drained.
/// Allocation-free.
pub fn drain_wakeups(listener: &Listener<ipc::Service>) -> Result<u64, ListenerWaitError> {
    let mut total = 0;
    for _ in 0..MAX_DRAIN_CALLS {
        let n = listener.try_wait(|_| {})?;
        if n == 0 {
            break;
        }
        total += n;
    }
    Ok(total)
}
