//! The realtime publication schedule of the simulator and its overrun accounting (no IPC).
//!
//! Tick `k` (counted from the first call) is due at `start + k * period`, `start` being the
//! clock at the first call: an anchored schedule, so a late tick does not shift the later ones.
//! [`Schedule::next`] sleeps until the next due time through the [`Clock`] and classifies the
//! tick:
//! - published within `due + tolerance`: on time;
//! - later than that: an **overrun** (published anyway);
//! - with [`OverrunPolicy::Skip`], a tick whose whole slot has passed (the clock is already at
//!   or past the next tick's due time) is **skipped**: not published, so a stale sample is never
//!   sent and the schedule recovers at once. With [`OverrunPolicy::CatchUp`] (the default) every
//!   tick is published, late ones back to back, each counted as an overrun: lossless.

use robot_ipc::{Clock, Wake};

/// What to do with a tick whose slot has passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OverrunPolicy {
    /// Publish every tick; late ones go out back to back (lossless).
    #[default]
    CatchUp,
    /// Drop a tick whose slot has passed (the next tick is already due).
    Skip,
}

/// What to do with the tick just scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// Publish it now; it was due at `due_ns` and goes out `late_ns` after that.
    Publish { due_ns: u64, late_ns: u64 },
    /// Do not publish it (skip policy, its slot has passed).
    Skip { due_ns: u64 },
    /// A termination signal arrived during the wait.
    Interrupted,
}

/// Counts of a schedule so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ScheduleCounters {
    /// Ticks published within due time + tolerance.
    pub on_time: u64,
    /// Ticks published later than due time + tolerance.
    pub overruns: u64,
    /// Ticks not published because their slot had passed (skip policy).
    pub skipped: u64,
    /// Largest lateness of a published tick, ns.
    pub max_late_ns: u64,
    /// Which tick (from 0, in schedule order) that was.
    pub max_late_index: u64,
}

/// An anchored periodic schedule.
#[derive(Debug, Clone)]
pub struct Schedule {
    period_ns: u64,
    tolerance_ns: u64,
    policy: OverrunPolicy,
    next_due: Option<u64>,
    /// Ticks scheduled so far.
    index: u64,
    counters: ScheduleCounters,
}

impl Schedule {
    pub fn new(period_ns: u64, tolerance_ns: u64, policy: OverrunPolicy) -> Schedule {
        Schedule {
            period_ns: period_ns.max(1),
            tolerance_ns,
            policy,
            next_due: None,
            index: 0,
            counters: ScheduleCounters::default(),
        }
    }

    /// Waits for the next tick's due time and says what to do with it.
    pub fn next(&mut self, clock: &impl Clock) -> Slot {
        let due = *self.next_due.get_or_insert_with(|| clock.now_ns());
        if clock.sleep_until(due) == Wake::Interrupted {
            return Slot::Interrupted;
        }
        let now = clock.now_ns();
        self.next_due = Some(due + self.period_ns);
        let index = self.index;
        self.index += 1;
        if self.policy == OverrunPolicy::Skip && now >= due + self.period_ns {
            self.counters.skipped += 1;
            return Slot::Skip { due_ns: due };
        }
        let late_ns = now.saturating_sub(due);
        if late_ns > self.tolerance_ns {
            self.counters.overruns += 1;
        } else {
            self.counters.on_time += 1;
        }
        if late_ns > self.counters.max_late_ns {
            self.counters.max_late_ns = late_ns;
            self.counters.max_late_index = index;
        }
        Slot::Publish {
            due_ns: due,
            late_ns,
        }
    }

    pub fn counters(&self) -> ScheduleCounters {
        self.counters
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_ipc::ManualClock;

    const P: u64 = 10_000_000; // 10 ms
    const TOL: u64 = 1_000_000; // 1 ms

    /// Runs 10 ticks; after publishing tick `stall_after` the work takes `stall_ns`.
    fn run(policy: OverrunPolicy, stall_after: u64, stall_ns: u64) -> (Vec<Slot>, Schedule) {
        let clock = ManualClock::new(5 * P);
        let mut s = Schedule::new(P, TOL, policy);
        let mut slots = Vec::new();
        for tick in 0..10 {
            let slot = s.next(&clock);
            slots.push(slot);
            // publishing and simulating the next sample take 100 us (a skipped tick: nothing)
            if matches!(slot, Slot::Publish { .. }) {
                clock.advance(100_000);
            }
            if tick == stall_after {
                clock.advance(stall_ns);
            }
        }
        (slots, s)
    }

    #[test]
    fn an_undisturbed_schedule_is_on_time_and_anchored() {
        let (slots, s) = run(OverrunPolicy::Skip, 99, 0);
        for (k, slot) in slots.iter().enumerate() {
            assert_eq!(
                *slot,
                Slot::Publish {
                    due_ns: 5 * P + k as u64 * P,
                    late_ns: 0
                }
            );
        }
        let c = s.counters();
        assert_eq!((c.on_time, c.overruns, c.skipped), (10, 0, 0));
    }

    #[test]
    fn a_clock_jump_past_3_due_times_skips_2_ticks_and_overruns_1() {
        // published tick 4 at 4 P; the work then takes 3.5 P in all: the clock is at 7.5 P,
        // past the due times of ticks 5 (5 P), 6 (6 P) and 7 (7 P).
        let (slots, s) = run(OverrunPolicy::Skip, 4, 349 * P / 100);
        let c = s.counters();
        assert_eq!(c.skipped, 2, "{slots:?}"); // ticks 5 and 6: their slots have passed
        assert_eq!(c.overruns, 1, "{slots:?}"); // tick 7 goes out 0.5 P late
        assert_eq!(c.on_time, 7); // 0..4 and 8, 9
        assert!(matches!(slots[5], Slot::Skip { .. }));
        assert!(matches!(slots[6], Slot::Skip { .. }));
        assert_eq!(
            slots[7],
            Slot::Publish {
                due_ns: 5 * P + 7 * P,
                late_ns: P / 2
            }
        );
        assert_eq!((c.max_late_ns, c.max_late_index), (P / 2, 7));
    }

    #[test]
    fn catch_up_publishes_every_tick_and_counts_3_overruns_for_the_same_jump() {
        let (slots, s) = run(OverrunPolicy::CatchUp, 4, 349 * P / 100);
        let c = s.counters();
        assert_eq!((c.overruns, c.skipped, c.on_time), (3, 0, 7), "{slots:?}");
        // ticks 5, 6, 7 go out back to back 2.5 P, 1.51 P, 0.52 P late (0.01 P of work each)
        let late: Vec<u64> = slots[5..8]
            .iter()
            .map(|s| match s {
                Slot::Publish { late_ns, .. } => *late_ns,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(late, [25 * P / 10, 151 * P / 100, 52 * P / 100]);
        // tick 8 is on time again: the schedule is anchored
        assert_eq!(
            slots[8],
            Slot::Publish {
                due_ns: 13 * P,
                late_ns: 0
            }
        );
    }

    #[test]
    fn lateness_within_the_tolerance_is_on_time() {
        // tick 2's work takes 10.6 ms in all: tick 3 goes out 0.6 ms late (< 1 ms tolerance)
        let (_, s) = run(OverrunPolicy::Skip, 2, P + P / 20);
        let c = s.counters();
        assert_eq!((c.on_time, c.overruns, c.skipped), (10, 0, 0));
        assert_eq!(c.max_late_ns, 600_000);
    }
}
