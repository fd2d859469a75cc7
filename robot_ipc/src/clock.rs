//! Time for the flight loops, behind a trait so the timing accounting can be driven by a
//! simulated clock in tests.
//!
//! - [`MonotonicClock`]: CLOCK_MONOTONIC (system-wide, so send and receive stamps of two
//!   processes on one machine are comparable); `sleep_until` is `clock_nanosleep(2)` with
//!   `TIMER_ABSTIME` (no drift, no millisecond rounding) and returns early on SIGINT / SIGTERM.
//! - [`ManualClock`]: time only moves when the test says so (`advance`, `set`); `sleep_until`
//!   jumps to the wake-up time at once.

use std::cell::Cell;

/// How a [`Clock::sleep_until`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The clock reached (or had passed) the wake-up time.
    Reached,
    /// A termination signal arrived first (see [`crate::signals`]).
    Interrupted,
}

/// A monotonic time source in nanoseconds.
pub trait Clock {
    /// Now, ns.
    fn now_ns(&self) -> u64;
    /// Blocks until `t_ns` (returns at once if it has passed).
    fn sleep_until(&self, t_ns: u64) -> Wake;
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
    fn sleep_until(&self, t_ns: u64) -> Wake {
        (**self).sleep_until(t_ns)
    }
}

/// CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        crate::channel::monotonic_ns()
    }

    fn sleep_until(&self, t_ns: u64) -> Wake {
        let ts = libc::timespec {
            tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
        };
        loop {
            if crate::signals::termination_requested() {
                return Wake::Interrupted;
            }
            // SAFETY: ts is a valid timespec we own; the remainder pointer may be null with
            // TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            // 0: reached; EINTR: a signal (re-check termination, else sleep on)
            if rc != libc::EINTR {
                return Wake::Reached;
            }
        }
    }
}

/// A simulated clock for deterministic tests: starts at `start_ns`, moves only by `advance` /
/// `set`, and `sleep_until` jumps straight to the wake-up time (never backwards).
#[derive(Debug, Default)]
pub struct ManualClock {
    now: Cell<u64>,
}

impl ManualClock {
    pub fn new(start_ns: u64) -> ManualClock {
        ManualClock {
            now: Cell::new(start_ns),
        }
    }
    /// Moves the time forward by `ns`.
    pub fn advance(&self, ns: u64) {
        self.now.set(self.now.get() + ns);
    }
    /// Sets the time (tests may also move it backwards to model a bad stamp).
    pub fn set(&self, ns: u64) {
        self.now.set(ns);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }
    fn sleep_until(&self, t_ns: u64) -> Wake {
        if t_ns > self.now.get() {
            self.now.set(t_ns);
        }
        Wake::Reached
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_moves_only_when_told() {
        let c = ManualClock::new(1_000);
        assert_eq!(c.now_ns(), 1_000);
        c.advance(500);
        assert_eq!(c.now_ns(), 1_500);
        assert_eq!(c.sleep_until(1_200), Wake::Reached); // passed: no change
        assert_eq!(c.now_ns(), 1_500);
        // through the blanket impl for references
        fn sleep(clock: impl Clock, t: u64) -> Wake {
            clock.sleep_until(t)
        }
        assert_eq!(sleep(&c, 4_000), Wake::Reached);
        assert_eq!(c.now_ns(), 4_000);
    }

    #[test]
    fn monotonic_sleep_until_reaches_its_time() {
        let c = MonotonicClock;
        let t = c.now_ns() + 2_000_000;
        assert_eq!(c.sleep_until(t), Wake::Reached);
        assert!(c.now_ns() >= t);
        // a time in the past returns at once
        assert_eq!(c.sleep_until(t - 1_000_000), Wake::Reached);
    }
}
