//! Deadline accounting of the estimator's flight loop (plain logic, no IPC; the loop feeds it
//! the message stamps and it reads the time through a [`Clock`], so tests drive it with a
//! [`robot_ipc::ManualClock`] and assert exact counts).
//!
//! Per tick:
//! - **budget miss** (both modes): the tick's processing, from the receive of the message that
//!   completed it to its estimate being published (assembly, core step, publication), took
//!   longer than the budget (`estimator run --budget-us`, default 1 ms);
//! - **late** (realtime only; a lockstep stream runs ahead by design): a message of the tick was
//!   older than one period + tolerance when received (*late arrival*), or the tick completed
//!   after its schedule (*late completion*). The schedule: tick `k` must be done before tick
//!   `k + 1` is due, `origin + (k + 1) * period + tolerance`, where `origin` is the earliest
//!   schedule consistent with the send stamps seen so far (`min(sent_k - k * period)`), so a
//!   sensor that publishes late makes the estimator's ticks late too. A tick late for either
//!   reason counts once in `late_ticks`.
//!
//! Allocation-free: the late-arrival marks live in a fixed ring indexed by tick.

use robot_ipc::Clock;
use std::time::Duration;

/// Ticks whose late-arrival mark is kept (the assembler's window).
const MARKS: usize = 256;

/// Budget, period and tolerance of the accounting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimingConfig {
    /// A tick processed in longer than this is a budget miss.
    pub budget: Duration,
    /// The sensor period (100 Hz: 10 ms).
    pub period: Duration,
    /// Slack on the arrival and completion deadlines.
    pub late_tolerance: Duration,
}

impl Default for TimingConfig {
    fn default() -> Self {
        TimingConfig {
            budget: Duration::from_millis(1),
            period: Duration::from_millis(10),
            late_tolerance: Duration::from_millis(1),
        }
    }
}

/// Counts so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimingCounters {
    /// Ticks completed (processed and published).
    pub ticks: u64,
    pub budget_misses: u64,
    /// Ticks with a message older than period + tolerance when received (realtime).
    pub late_arrivals: u64,
    /// Ticks completed after their schedule (realtime).
    pub late_completions: u64,
    /// Ticks late for either reason (realtime), each counted once.
    pub late_ticks: u64,
    /// Longest processing of a tick, ns.
    pub max_processing_ns: u64,
}

/// How one tick went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickVerdict {
    /// Receive of the completing message to completion, ns.
    pub processing_ns: u64,
    pub budget_miss: bool,
    pub late_arrival: bool,
    pub late_completion: bool,
}

/// The accounting state of one run.
#[derive(Debug)]
pub struct TickTiming<C: Clock> {
    clock: C,
    budget_ns: u64,
    period_ns: u64,
    tolerance_ns: u64,
    realtime: bool,
    /// `tick + 1` at `tick % MARKS` once a late message of `tick` was received.
    late_mark: [u64; MARKS],
    /// Earliest schedule origin consistent with the stamps so far, ns.
    origin: Option<i128>,
    counters: TimingCounters,
}

impl<C: Clock> TickTiming<C> {
    /// Realtime accounting until [`TickTiming::set_realtime`] says otherwise.
    pub fn new(clock: C, cfg: TimingConfig) -> Self {
        TickTiming {
            clock,
            budget_ns: cfg.budget.as_nanos() as u64,
            period_ns: (cfg.period.as_nanos() as u64).max(1),
            tolerance_ns: cfg.late_tolerance.as_nanos() as u64,
            realtime: true,
            late_mark: [0; MARKS],
            origin: None,
            counters: TimingCounters::default(),
        }
    }

    /// Lockstep streams run ahead on purpose: only budget misses are counted then.
    pub fn set_realtime(&mut self, realtime: bool) {
        self.realtime = realtime;
    }

    pub fn realtime(&self) -> bool {
        self.realtime
    }

    /// The clock, for the loop's other stamps (compute time).
    /// The sensor period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    pub fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// A message of `tick` sent at `sent_ns` is received now; returns the receive stamp.
    pub fn received(&mut self, tick: u64, sent_ns: u64) -> u64 {
        let now = self.clock.now_ns();
        if self.realtime && now.saturating_sub(sent_ns) > self.period_ns + self.tolerance_ns {
            // u64::MAX is never a tick the assembler takes (nothing to mark then)
            if let Some(mark) = tick.checked_add(1) {
                self.late_mark[(tick % MARKS as u64) as usize] = mark;
            }
        }
        now
    }

    /// `tick` is processed and published now; `sent_ns` / `recv_ns` are the stamps of the
    /// message that completed it.
    pub fn completed(&mut self, tick: u64, sent_ns: u64, recv_ns: u64) -> TickVerdict {
        let now = self.clock.now_ns();
        let processing_ns = now.saturating_sub(recv_ns);
        let c = &mut self.counters;
        c.ticks += 1;
        c.max_processing_ns = c.max_processing_ns.max(processing_ns);
        let budget_miss = processing_ns > self.budget_ns;
        c.budget_misses += u64::from(budget_miss);
        let (mut late_arrival, mut late_completion) = (false, false);
        if self.realtime {
            let slot = (tick % MARKS as u64) as usize;
            late_arrival = tick.checked_add(1) == Some(self.late_mark[slot]);
            self.late_mark[slot] = 0;
            let p = self.period_ns as i128;
            // saturating i128: a made-up tick near u64::MAX with a huge period cannot overflow
            let here = (sent_ns as i128).saturating_sub((tick as i128).saturating_mul(p));
            let origin = *self
                .origin
                .insert(self.origin.map_or(here, |o| o.min(here)));
            let deadline = origin
                .saturating_add((tick as i128 + 1).saturating_mul(p))
                .saturating_add(self.tolerance_ns as i128);
            late_completion = now as i128 > deadline;
            c.late_arrivals += u64::from(late_arrival);
            c.late_completions += u64::from(late_completion);
            c.late_ticks += u64::from(late_arrival || late_completion);
        }
        TickVerdict {
            processing_ns,
            budget_miss,
            late_arrival,
            late_completion,
        }
    }

    pub fn counters(&self) -> TimingCounters {
        self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_ipc::ManualClock;

    const MS: u64 = 1_000_000;
    const US: u64 = 1_000;

    fn timing(clock: &ManualClock) -> TickTiming<&ManualClock> {
        TickTiming::new(clock, TimingConfig::default())
    }

    #[test]
    fn processing_of_0_2_1_5_0_9_2_0_ms_with_a_1_ms_budget_is_2_budget_misses() {
        let clock = ManualClock::new(1_000 * MS);
        let mut t = timing(&clock);
        for (tick, d) in [200 * US, 1_500 * US, 900 * US, 2_000 * US]
            .into_iter()
            .enumerate()
        {
            let tick = tick as u64;
            // on schedule: tick k sent at 1000 ms + 10 k ms, received 50 us later
            clock.set(1_000 * MS + tick * 10 * MS);
            let sent = clock.now_ns();
            clock.advance(50 * US);
            let recv = t.received(tick, sent);
            clock.advance(d);
            let v = t.completed(tick, sent, recv);
            assert_eq!(v.processing_ns, d);
            assert_eq!(v.budget_miss, d > MS);
        }
        let c = t.counters();
        assert_eq!(c.budget_misses, 2);
        assert_eq!(c.ticks, 4);
        assert_eq!(c.late_ticks, 0, "{c:?}");
        assert_eq!(c.max_processing_ns, 2 * MS);
    }

    #[test]
    fn exactly_the_budget_is_not_a_miss() {
        let clock = ManualClock::new(0);
        let mut t = timing(&clock);
        let recv = t.received(0, 0);
        clock.advance(MS);
        assert!(!t.completed(0, 0, recv).budget_miss);
    }

    #[test]
    fn messages_older_than_period_plus_tolerance_make_3_late_ticks() {
        let clock = ManualClock::new(0);
        let mut t = timing(&clock);
        // tick k is due at 100 ms + 10 k ms; its 2 messages are sent then and 10 us later and
        // received after these delays (us); late when a delay exceeds 10 ms + 1 ms
        let delays_us: [[u64; 2]; 6] = [
            [50, 60],
            [50, 11_500],     // second message late
            [1_600, 1_600],   // queued behind tick 1: not late
            [50, 11_000],     // exactly period + tolerance: not late
            [12_000, 12_000], // both late
            [20_000, 25_000], // both late
        ];
        for (tick, d) in delays_us.iter().enumerate() {
            let tick = tick as u64;
            let due = 100 * MS + tick * 10 * MS;
            let mut last = (0, 0);
            for (i, delay) in d.iter().enumerate() {
                let sent = due + i as u64 * 10 * US;
                clock.set(sent + delay * US);
                last = (sent, t.received(tick, sent));
            }
            // completed at the receive instant of its last message
            let v = t.completed(tick, last.0, last.1);
            assert_eq!(v.late_arrival, [1, 4, 5].contains(&tick), "tick {tick}");
            // a message that arrives late also completes its tick after the next due time
            assert_eq!(v.late_completion, v.late_arrival, "tick {tick}");
        }
        let c = t.counters();
        assert_eq!(
            (c.late_arrivals, c.late_completions, c.late_ticks),
            (3, 3, 3)
        );
        assert_eq!(c.budget_misses, 0);
    }

    #[test]
    fn a_sensor_that_publishes_late_makes_late_completions() {
        let clock = ManualClock::new(0);
        let mut t = timing(&clock);
        // ticks 0..10 sent on a 10 ms schedule, received 20 us later, processed in 0.1 ms;
        // tick 4 is sent 3 ms late: done 3.12 ms after its due time, inside its 10 + 1 ms slot;
        // tick 5 is sent 12 ms late: its messages are fresh, but it completes after tick 6's
        // due time + tolerance.
        for tick in 0..10u64 {
            let late = match tick {
                4 => 3 * MS,
                5 => 12 * MS,
                _ => 0,
            };
            let sent = tick * 10 * MS + late;
            clock.set(sent + 20 * US);
            let recv = t.received(tick, sent);
            clock.advance(100 * US);
            let v = t.completed(tick, sent, recv);
            assert_eq!(v.late_completion, tick == 5, "tick {tick}");
            assert!(!v.late_arrival);
        }
        let c = t.counters();
        assert_eq!(
            (c.late_arrivals, c.late_completions, c.late_ticks),
            (0, 1, 1)
        );
    }

    #[test]
    fn the_largest_ticks_do_not_overflow() {
        let clock = ManualClock::new(0);
        let mut t = timing(&clock);
        for tick in [u64::MAX, u64::MAX - 1] {
            clock.set(100 * MS);
            let recv = t.received(tick, 0);
            let v = t.completed(tick, 0, recv);
            // sent at 0 and received 100 ms later: late
            assert_eq!(v.late_arrival, tick != u64::MAX, "{tick}");
        }
    }

    #[test]
    fn lockstep_counts_budget_misses_only() {
        let clock = ManualClock::new(0);
        let mut t = timing(&clock);
        t.set_realtime(false);
        for tick in 0..100u64 {
            // a lockstep stream: messages sent long before they are processed
            let sent = tick * 10 * US;
            clock.set(sent + 500 * MS);
            let recv = t.received(tick, sent);
            clock.advance(if tick % 10 == 0 { 2 * MS } else { 5 * US });
            t.completed(tick, sent, recv);
        }
        let c = t.counters();
        assert_eq!((c.budget_misses, c.late_ticks, c.ticks), (10, 0, 100));
    }
}
