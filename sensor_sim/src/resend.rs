//! Retransmission to a restarted estimator. The publisher keeps the last [`RESEND_DEPTH`]
//! published ticks, as the sensor messages they were sent as (the wire form planar and spatial
//! robots share, so one ring serves both); when the estimator status shows a new instance that
//! resumed from a checkpoint of tick C, the ticks C+1 .. last published are sent again (before
//! any new tick), so the resumed estimator re-processes them and nothing is lost as long as
//! C + 1 is still retained. In lockstep the publisher is held by the acknowledgement window
//! while the estimator is down, so the retained depth (larger than the window plus the
//! checkpoint interval) always covers it; in realtime the ticks published during the outage
//! are covered too unless outage + checkpoint interval exceed the depth (then the older ones
//! are a gap, counted).
//!
//! The estimator's status is another process's message: any `resume_tick` is taken (a tick
//! beyond the last published asks for nothing, one older than the ring asks for what is
//! retained, the rest counted as gone) without overflow and without a loop longer than the
//! ring.

use shared_types::messages::{SensorFrame, Status};

/// Ticks retained for retransmission (40 s at 100 Hz).
pub const RESEND_DEPTH: usize = 4096;

/// One retained tick: its number, time and clean sensor messages (before any fault injection).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Retained {
    pub tick: u64,
    pub t: f64,
    pub frame: SensorFrame,
}

/// What a resumed estimator is sent again: `from ..= last`, of which the ticks before
/// `retained_from` are no longer retained (`gone`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResendRange {
    /// the first tick the estimator needs (`resume_tick + 1`)
    pub from: u64,
    /// the last tick published
    pub last: u64,
    /// the first tick of the range still in the ring's span
    pub retained_from: u64,
}

impl ResendRange {
    /// Ticks asked for older than the ring: never sent again.
    pub fn gone(&self) -> u64 {
        self.retained_from - self.from
    }

    /// The ticks to look up in the ring (at most [`RESEND_DEPTH`]); empty when nothing is
    /// needed.
    pub fn ticks(&self) -> std::ops::RangeInclusive<u64> {
        self.retained_from..=self.last
    }
}

/// The retained ticks (a fixed ring, allocated once; keeping and looking up never allocate).
pub struct ResendBuffer {
    ring: Vec<Retained>,
    /// the estimator instance we last saw
    instance: Option<u32>,
}

impl Default for ResendBuffer {
    fn default() -> Self {
        ResendBuffer::new()
    }
}

impl ResendBuffer {
    pub fn new() -> ResendBuffer {
        let empty = Retained {
            tick: u64::MAX,
            t: 0.0,
            frame: SensorFrame::zeroed(0, 0),
        };
        ResendBuffer {
            ring: vec![empty; RESEND_DEPTH],
            instance: None,
        }
    }

    fn slot(tick: u64) -> usize {
        (tick % RESEND_DEPTH as u64) as usize
    }

    /// Keeps the messages of a published tick (planar or spatial).
    pub fn keep(&mut self, tick: u64, t: f64, frame: &SensorFrame) {
        self.ring[Self::slot(tick)] = Retained {
            tick,
            t,
            frame: *frame,
        };
    }

    /// Looks at the estimator's latest status: a new instance that resumed from a checkpoint
    /// returns the first tick it needs (`resume_tick + 1`; None for a `resume_tick` of
    /// `u64::MAX`, which no checkpoint can carry).
    pub fn restarted(&mut self, st: &Status) -> Option<u64> {
        let seen = self.instance.replace(st.instance);
        match seen {
            Some(old) if old != st.instance && st.resumed != 0 => st.resume_tick.checked_add(1),
            _ => None,
        }
    }

    /// What to send again from `from` when `last` is the last tick published: the ring holds
    /// at most the last [`RESEND_DEPTH`] ticks, so older ones are gone (a tick skipped in
    /// realtime was never kept: [`Self::get`] misses it).
    pub fn range(from: u64, last: u64) -> ResendRange {
        let oldest = last.saturating_sub(RESEND_DEPTH as u64 - 1);
        ResendRange {
            from,
            last,
            retained_from: from.max(oldest),
        }
    }

    /// The retained tick `tick`, if still there.
    pub fn get(&self, tick: u64) -> Option<&Retained> {
        let r = &self.ring[Self::slot(tick)];
        (r.tick == tick).then_some(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use shared_types::messages::{robot_kind, ProcessKind};

    fn frame(tick: u64, robot: u32) -> SensorFrame {
        let mut f = SensorFrame::zeroed(2, robot);
        f.resolver.angle[0] = tick as f64;
        f
    }

    fn status(instance: u32, resumed: u32, resume_tick: u64) -> Status {
        let mut s = Status::new(ProcessKind::Estimator);
        (s.instance, s.resumed, s.resume_tick) = (instance, resumed, resume_tick);
        s
    }

    /// Planar and spatial frames share the ring; each tick comes back as kept, until RESEND_DEPTH
    /// later ticks overwrote it.
    #[test]
    fn kept_frames_come_back_until_overwritten() {
        let mut b = ResendBuffer::new();
        for tick in 0..5000u64 {
            let robot = if tick % 2 == 0 {
                robot_kind::SPATIAL
            } else {
                robot_kind::PLANAR
            };
            b.keep(tick, tick as f64 * 0.01, &frame(tick, robot));
        }
        assert!(b.get(5000 - RESEND_DEPTH as u64 - 1).is_none());
        for tick in 5000 - RESEND_DEPTH as u64..5000 {
            let r = b.get(tick).unwrap();
            assert_eq!((r.tick, r.frame.resolver.angle[0]), (tick, tick as f64));
        }
        assert!(b.get(5000).is_none());
    }

    /// Only a new instance that resumed asks for a resend.
    #[test]
    fn only_a_new_resumed_instance_asks_for_a_resend() {
        let mut b = ResendBuffer::new();
        assert_eq!(b.restarted(&status(7, 0, 0)), None);
        assert_eq!(b.restarted(&status(7, 0, 0)), None);
        // the same instance resuming (its first status seen late) is not a restart
        assert_eq!(b.restarted(&status(7, 1, 99)), None);
        assert_eq!(b.restarted(&status(8, 1, 99)), Some(100));
        assert_eq!(b.restarted(&status(8, 1, 99)), None);
        // a new instance from the priors: nothing to resend
        assert_eq!(b.restarted(&status(9, 0, 0)), None);
    }

    proptest! {
        /// Any status (another process's message) and any last tick: no panic, no overflow, a
        /// range of at most RESEND_DEPTH ticks, sent + gone = every tick asked for.
        #[test]
        fn any_status_gives_a_bounded_consistent_range(
            first in any::<u32>(),
            second in any::<u32>(),
            resumed in any::<u32>(),
            resume_tick in prop_oneof![any::<u64>(), 0u64..10_000, Just(u64::MAX), Just(u64::MAX - 1)],
            last in prop_oneof![any::<u64>(), 0u64..10_000, Just(u64::MAX)],
        ) {
            let mut b = ResendBuffer::new();
            prop_assert_eq!(b.restarted(&status(first, resumed, resume_tick)), None);
            let from = b.restarted(&status(second, resumed, resume_tick));
            if second == first || resumed == 0 || resume_tick == u64::MAX {
                prop_assert_eq!(from, None);
            } else {
                prop_assert_eq!(from, Some(resume_tick + 1));
            }
            let from = from.unwrap_or(resume_tick);
            let r = ResendBuffer::range(from, last);
            let asked = if from > last { 0 } else { u128::from(last - from) + 1 };
            let looked_up = if r.retained_from > last { 0 } else { u128::from(last - r.retained_from) + 1 };
            prop_assert!(looked_up <= RESEND_DEPTH as u128);
            prop_assert_eq!(u128::from(r.gone()) + looked_up, asked);
            prop_assert_eq!(r.ticks().count() as u128, looked_up);
        }

        /// What a resend sends is exactly what was kept for those ticks; a tick never kept
        /// (skipped) or overwritten is missed, never another tick's messages.
        #[test]
        fn a_resend_sends_the_kept_ticks_and_misses_the_others(
            n in 1u64..9000,
            skip_every in 2u64..50,
            from in 0u64..9000,
        ) {
            let mut b = ResendBuffer::new();
            let kept = |tick: u64| tick % skip_every != 1;
            for tick in (0..n).filter(|t| kept(*t)) {
                b.keep(tick, tick as f64, &frame(tick, robot_kind::SPATIAL));
            }
            let r = ResendBuffer::range(from, n - 1);
            let (mut sent, mut gone) = (0u64, r.gone());
            for tick in r.ticks() {
                match b.get(tick) {
                    Some(x) => {
                        prop_assert!(kept(tick));
                        prop_assert_eq!((x.tick, x.frame.resolver.angle[0]), (tick, tick as f64));
                        sent += 1;
                    }
                    None => gone += 1,
                }
            }
            prop_assert_eq!(sent + gone, (n - 1).saturating_sub(from) + u64::from(from < n));
        }
    }
}
