//! Assembles one complete measurement per tick from the five sensor streams.
//!
//! Each stream is in order (one publisher, FIFO), so once tick T is complete every earlier
//! tick still open can never complete: those with some data count as incomplete, those with
//! none as gaps. Every message is validated before it touches a tick (each rejection is
//! counted, see [`AssemblerCounters`]):
//! - a second message of one sensor for the same tick: **duplicate**;
//! - a tick older than the last one of the same sensor: **out of order**;
//! - a tick already processed or abandoned, a sample time `t` not after the last processed
//!   tick's, or a send time older than the maximum message age: **stale**;
//! - another layout version in the header: **layout mismatch**;
//! - NaN / Inf or |value| > [`MAX_ABS_SAMPLE_VALUE`], a wrong link count, or a `t` that differs
//!   from the other sensors' for the same tick: **invalid**;
//! - a tick more than [`HORIZON_TICKS`] ahead of the first open one (or `u64::MAX`, the empty
//!   slot's mark): **beyond horizon**. One such message (a corrupted or hostile header) would
//!   otherwise abandon every tick up to it and leave every genuine tick after it stale. A stream
//!   that really jumped that far is taken from where it is once every sensor's refused ticks
//!   agree (all five beyond the horizon, within [`RING`] of each other). A tick [`RING`] or
//!   more ahead (it would abandon the open ticks) is taken only when another sensor's last
//!   tick, taken or refused, is within [`RING`] of it; else it is refused and counted the
//!   same way (a silent sensor's peers, a resumed or a stalled stream corroborate each other).
//!
//! Abandoned ticks are counted arithmetically: the work per message is at most [`RING`] slot
//! visits whatever the tick numbers, and every tick increment is checked.
//!
//! A rejected message never reaches the estimator, so a tick with one bad message stays
//! incomplete and the estimator state is untouched by it. Storage is a fixed ring: no
//! allocation after construction.

use shared_types::messages::{
    Accelerometer, Actuator, BaseNav, MergeError, MsgHeader, Resolver, Sensor, Tachometer,
    LAYOUT_VERSION,
};
use shared_types::spatial::SpatialSample;
use shared_types::{Sample, MAX_ABS_SAMPLE_VALUE};

/// Open ticks the assembler holds at once (must exceed the lockstep window).
pub const RING: usize = 256;

/// A resumed assembler waits this many ticks of a sensor's stream for the resend from the
/// checkpoint (5 s at 100 Hz; the simulator starts it within one status period). A source that
/// never resends (a real sensor bus) is then taken from where it is: the ticks in between are
/// counted as gaps, the ones refused while waiting as stale.
pub const RESUME_WAIT_TICKS: u64 = 500;

/// Ticks ahead of the first open tick a message may be (60 s at 100 Hz: more than a restart
/// plus [`RESUME_WAIT_TICKS`]); a message further ahead is refused (counted
/// `beyond_horizon`) unless every sensor has moved there.
pub const HORIZON_TICKS: u64 = 6_000;

/// One sensor message, as received.
#[derive(Debug, Clone, Copy)]
pub enum SensorMsg {
    Resolver(Resolver),
    Tachometer(Tachometer),
    Accelerometer(Accelerometer),
    BaseNav(BaseNav),
    Actuator(Actuator),
}

impl SensorMsg {
    pub fn sensor(&self) -> Sensor {
        match self {
            SensorMsg::Resolver(_) => Sensor::Resolver,
            SensorMsg::Tachometer(_) => Sensor::Tachometer,
            SensorMsg::Accelerometer(_) => Sensor::Accelerometer,
            SensorMsg::BaseNav(_) => Sensor::BaseNav,
            SensorMsg::Actuator(_) => Sensor::Actuator,
        }
    }
}

/// A measurement the assembler builds from the five sensor messages of a tick: the planar
/// [`Sample`] or the [`SpatialSample`]. A message of the other robot kind is refused.
pub trait AssembledSample: Copy {
    /// At rest, `n_links` links, t = 0.
    fn zeroed(n_links: usize) -> Self;
    fn t(&self) -> f64;
    fn set_t(&mut self, t: f64);
    /// Writes what `msg` measured into the sample (its robot kind and link count checked).
    fn merge(&mut self, msg: &SensorMsg) -> Result<(), MergeError>;
}

impl AssembledSample for Sample {
    fn zeroed(n_links: usize) -> Self {
        Sample::zeroed(n_links)
    }
    fn t(&self) -> f64 {
        self.t
    }
    fn set_t(&mut self, t: f64) {
        self.t = t;
    }
    fn merge(&mut self, msg: &SensorMsg) -> Result<(), MergeError> {
        match msg {
            SensorMsg::Resolver(m) => m.merge_into(self),
            SensorMsg::Tachometer(m) => m.merge_into(self),
            SensorMsg::Accelerometer(m) => m.merge_into(self),
            SensorMsg::BaseNav(m) => m.merge_into(self),
            SensorMsg::Actuator(m) => m.merge_into(self),
        }
    }
}

impl AssembledSample for SpatialSample {
    fn zeroed(n_links: usize) -> Self {
        SpatialSample::zeroed(n_links)
    }
    fn t(&self) -> f64 {
        self.t
    }
    fn set_t(&mut self, t: f64) {
        self.t = t;
    }
    fn merge(&mut self, msg: &SensorMsg) -> Result<(), MergeError> {
        match msg {
            SensorMsg::Resolver(m) => m.merge_into_spatial(self),
            SensorMsg::Tachometer(m) => m.merge_into_spatial(self),
            SensorMsg::Accelerometer(m) => m.merge_into_spatial(self),
            SensorMsg::BaseNav(m) => m.merge_into_spatial(self),
            SensorMsg::Actuator(m) => m.merge_into_spatial(self),
        }
    }
}

/// Why a message was not taken in.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AssembleError {
    #[error("tick {tick}: {source}")]
    Merge { tick: u64, source: MergeError },
    #[error("tick {tick}: {sensor} message time t = {t} differs from the tick's t = {expected}")]
    TimeMismatch {
        tick: u64,
        sensor: &'static str,
        t: f64,
        expected: f64,
    },
    #[error("tick {tick}: {sensor} value {value} is not finite or implausibly large")]
    BadValue {
        tick: u64,
        sensor: &'static str,
        value: f64,
    },
    #[error("tick {tick}: {sensor} message has layout version {got}, expected {LAYOUT_VERSION}")]
    Layout {
        tick: u64,
        sensor: &'static str,
        got: u32,
    },
    #[error("tick {tick}: {sensor} message is stale ({why})")]
    Stale {
        tick: u64,
        sensor: &'static str,
        why: &'static str,
    },
    #[error("tick {tick}: {sensor} message is out of order (last was tick {last})")]
    OutOfOrder {
        tick: u64,
        sensor: &'static str,
        last: u64,
    },
    #[error("tick {tick}: second {sensor} message for this tick")]
    Duplicate { tick: u64, sensor: &'static str },
    #[error(
        "tick {tick}: {sensor} message is more than {HORIZON_TICKS} ticks ahead of the first \
         open tick {next}"
    )]
    BeyondHorizon {
        tick: u64,
        sensor: &'static str,
        next: u64,
    },
    #[error(
        "tick {tick}: {sensor} message is {RING} or more ticks ahead of the first open tick \
         {next} and no other sensor is near it"
    )]
    Uncorroborated {
        tick: u64,
        sensor: &'static str,
        next: u64,
    },
}

/// What happened to the stream so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblerCounters {
    /// Complete measurements handed out.
    pub complete: u64,
    /// Ticks abandoned with some but not all sensors.
    pub incomplete: u64,
    /// Messages dropped: already have that sensor for that tick.
    pub duplicates: u64,
    /// Messages dropped: a tick older than the last one of that sensor.
    pub out_of_order: u64,
    /// Messages dropped: tick already processed or abandoned, sample time not after the last
    /// processed one, or sent longer ago than the maximum message age.
    pub stale: u64,
    /// Messages dropped: another layout version in the header.
    pub layout_mismatch: u64,
    /// Ticks never seen by any sensor.
    pub gaps: u64,
    /// Messages refused (wrong link count, non-finite values, time mismatch).
    pub invalid: u64,
    /// Messages refused for a tick more than [`HORIZON_TICKS`] ahead (and end-of-stream claims
    /// beyond it, see [`Assembler::finish`]).
    pub beyond_horizon: u64,
}

#[derive(Debug, Clone, Copy)]
struct Slot<S> {
    tick: u64,
    mask: u8,
    sample: S,
}

/// The per-tick assembler, of planar samples unless told otherwise.
#[derive(Debug, Clone)]
pub struct Assembler<S = Sample> {
    n_links: usize,
    slots: Box<[Slot<S>; RING]>,
    /// first tick not yet emitted or abandoned
    next: u64,
    /// last tick seen per sensor (stream order check)
    last_seen: [Option<u64>; Sensor::ALL.len()],
    /// sample time of the last tick handed out
    last_t: Option<f64>,
    /// per sensor, after [`Assembler::resume_after`]: waiting for the simulator's resend
    resuming: [bool; Sensor::ALL.len()],
    /// per sensor, the first tick refused while waiting for the resend
    resume_first: [Option<u64>; Sensor::ALL.len()],
    /// per sensor, its latest tick refused beyond the horizon (None once it sends one within)
    far: [Option<u64>; Sensor::ALL.len()],
    /// slot visits by [`Assembler::abandon_until`] so far (bounded work, checked by tests)
    visits: u64,
    counters: AssemblerCounters,
}

impl<S: AssembledSample> Assembler<S> {
    /// Samples of type `S` (planar [`Sample`] or [`SpatialSample`]) for `n_links` links; the
    /// only allocation happens here.
    pub fn new(n_links: usize) -> Assembler<S> {
        let empty = Slot {
            tick: u64::MAX,
            mask: 0,
            sample: S::zeroed(n_links),
        };
        Assembler {
            n_links,
            slots: Box::new([empty; RING]),
            next: 0,
            last_seen: [None; Sensor::ALL.len()],
            last_t: None,
            resuming: [false; Sensor::ALL.len()],
            resume_first: [None; Sensor::ALL.len()],
            far: [None; Sensor::ALL.len()],
            visits: 0,
            counters: AssemblerCounters::default(),
        }
    }

    /// Resumes after a checkpoint of tick `tick` (time `t`): every tick up to it counts as
    /// processed, so the next one handed out is `tick + 1`.
    ///
    /// A restarted estimator can receive a few ticks the simulator published after its
    /// restart but before it noticed it; then the simulator sends everything from `tick + 1`
    /// again, in order. So, per sensor, messages are refused (counted stale) until the one of
    /// `tick + 1` arrives or the stream goes backwards (the resend began at a later tick,
    /// the earlier ones being no longer retained).
    pub fn resume_after(&mut self, tick: u64, t: f64) {
        // a checkpoint's tick is below u64::MAX (checked at load); saturate all the same
        self.next = tick.saturating_add(1);
        self.last_t = Some(t);
        self.resuming = [true; Sensor::ALL.len()];
        self.resume_first = [None; Sensor::ALL.len()];
    }

    /// Takes in one message as received, with its header: checks the layout version and the
    /// send time (`now_ns - sent_ns` above `max_age_ns` is stale; both CLOCK_MONOTONIC), then
    /// [`Assembler::accept`].
    pub fn accept_received(
        &mut self,
        h: &MsgHeader,
        now_ns: u64,
        max_age_ns: u64,
        msg: &SensorMsg,
    ) -> Result<Option<(u64, S)>, AssembleError> {
        let sensor = msg.sensor().name();
        if h.layout_version != LAYOUT_VERSION {
            self.counters.layout_mismatch += 1;
            return Err(AssembleError::Layout {
                tick: h.tick,
                sensor,
                got: h.layout_version,
            });
        }
        if now_ns.saturating_sub(h.sent_ns) > max_age_ns {
            self.counters.stale += 1;
            return Err(AssembleError::Stale {
                tick: h.tick,
                sensor,
                why: "sent longer ago than the maximum message age",
            });
        }
        self.accept(h.tick, h.t, msg)
    }

    pub fn counters(&self) -> AssemblerCounters {
        self.counters
    }

    /// Counts a message refused for its layout version before it reached the assembler.
    pub fn count_layout_mismatch(&mut self) {
        self.counters.layout_mismatch += 1;
    }

    /// First tick not yet emitted or abandoned.
    pub fn next_tick(&self) -> u64 {
        self.next
    }

    /// Ring slots visited to abandon ticks so far: at most [`RING`] per message or
    /// [`Assembler::finish`], whatever the ticks (tests bound the work with it).
    pub fn slot_visits(&self) -> u64 {
        self.visits
    }

    /// Takes in one message; returns the tick's complete measurement when this completed it.
    pub fn accept(
        &mut self,
        tick: u64,
        t: f64,
        msg: &SensorMsg,
    ) -> Result<Option<(u64, S)>, AssembleError> {
        let sensor = msg.sensor();
        let si = sensor as usize;
        let name = sensor.name();
        if tick == u64::MAX || tick.saturating_sub(self.next) > HORIZON_TICKS {
            return self.refuse_far(si, tick);
        }
        if self.resuming[si] {
            let first = *self.resume_first[si].get_or_insert(tick);
            let resent = tick == self.next || self.last_seen[si].is_some_and(|l| tick < l);
            // no resend after waiting RESUME_WAIT_TICKS: take the stream from here
            let given_up = tick >= first.saturating_add(RESUME_WAIT_TICKS);
            if resent || given_up {
                self.resuming[si] = false;
                self.last_seen[si] = None;
            } else {
                self.last_seen[si] = Some(self.last_seen[si].map_or(tick, |l| l.max(tick)));
                self.counters.stale += 1;
                return Err(AssembleError::Stale {
                    tick,
                    sensor: name,
                    why: "sent before the resend to a resumed estimator",
                });
            }
        }
        // a tick RING or more ahead would abandon every open tick up to RING before it: taken
        // only when another sensor is there too (one bad header must not skip the stream)
        if tick - self.next.min(tick) >= RING as u64 && !self.corroborated(si, tick) {
            self.counters.beyond_horizon += 1;
            self.far[si] = Some(tick);
            return Err(AssembleError::Uncorroborated {
                tick,
                sensor: name,
                next: self.next,
            });
        }
        self.far[si] = None;
        match self.last_seen[si] {
            Some(last) if tick == last => {
                self.counters.duplicates += 1;
                return Err(AssembleError::Duplicate { tick, sensor: name });
            }
            Some(last) if tick < last => {
                self.counters.out_of_order += 1;
                return Err(AssembleError::OutOfOrder {
                    tick,
                    sensor: name,
                    last,
                });
            }
            _ => {}
        }
        if tick < self.next {
            self.counters.stale += 1;
            return Err(AssembleError::Stale {
                tick,
                sensor: name,
                why: "tick already processed or abandoned",
            });
        }
        if let Err(e) = check_values(tick, sensor, t, msg) {
            self.counters.invalid += 1;
            return Err(e);
        }
        // `!(t > last)` is also true for NaN, but t is finite here
        if self.last_t.is_some_and(|last| t <= last) {
            self.counters.stale += 1;
            return Err(AssembleError::Stale {
                tick,
                sensor: name,
                why: "sample time not after the last processed tick's",
            });
        }
        self.last_seen[si] = Some(tick);
        // make room: ticks RING or more behind this one can no longer be held
        if tick - self.next >= RING as u64 {
            self.abandon_until(tick - (RING as u64 - 1));
        }
        let slot = &mut self.slots[(tick % RING as u64) as usize];
        if slot.tick != tick {
            *slot = Slot {
                tick,
                mask: 0,
                sample: S::zeroed(self.n_links),
            };
            slot.sample.set_t(t);
        } else if slot.sample.t().to_bits() != t.to_bits() {
            self.counters.invalid += 1;
            return Err(AssembleError::TimeMismatch {
                tick,
                sensor: sensor.name(),
                t,
                expected: slot.sample.t(),
            });
        }
        if let Err(source) = slot.sample.merge(msg) {
            self.counters.invalid += 1;
            return Err(AssembleError::Merge { tick, source });
        }
        slot.mask |= sensor.bit();
        if slot.mask != Sensor::ALL_MASK {
            return Ok(None);
        }
        let sample = slot.sample;
        slot.tick = u64::MAX;
        self.abandon_until(tick);
        // tick < u64::MAX (refused above)
        self.next = tick + 1;
        self.last_t = Some(sample.t());
        self.counters.complete += 1;
        Ok(Some((tick, sample)))
    }

    /// The stream has ended at `last_tick` (inclusive): every tick still open is abandoned.
    /// A claimed end more than [`HORIZON_TICKS`] ahead (a corrupted status) is not believed:
    /// ticks are abandoned up to the horizon only and the claim is counted `beyond_horizon`;
    /// returns false then.
    pub fn finish(&mut self, last_tick: u64) -> bool {
        let horizon = self.next.saturating_add(HORIZON_TICKS);
        let believed = last_tick <= horizon;
        if !believed {
            self.counters.beyond_horizon += 1;
        }
        self.abandon_until(last_tick.min(horizon).saturating_add(1));
        believed
    }

    /// Another sensor's last tick (taken or refused far ahead) is within [`RING`] of `tick`.
    fn corroborated(&self, si: usize, tick: u64) -> bool {
        (0..Sensor::ALL.len())
            .filter(|&s| s != si)
            .flat_map(|s| [self.last_seen[s], self.far[s]])
            .flatten()
            .any(|other| other.abs_diff(tick) < RING as u64)
    }

    /// A message beyond the horizon: refused, unless with it every sensor's latest refused
    /// tick lies beyond the horizon within [`RING`] of the others (the stream did move there):
    /// then every tick up to the furthest of them is abandoned and the streams go on from there.
    fn refuse_far(&mut self, si: usize, tick: u64) -> Result<Option<(u64, S)>, AssembleError> {
        self.counters.beyond_horizon += 1;
        let next = self.next;
        let sensor = Sensor::ALL[si].name();
        if tick == u64::MAX {
            return Err(AssembleError::BeyondHorizon { tick, sensor, next });
        }
        self.far[si] = Some(tick);
        let (mut lo, mut hi) = (u64::MAX, 0);
        for f in self.far {
            let Some(f) = f else {
                return Err(AssembleError::BeyondHorizon { tick, sensor, next });
            };
            (lo, hi) = (lo.min(f), hi.max(f));
        }
        if hi - lo < RING as u64 {
            // hi < u64::MAX (refused above)
            self.abandon_until(hi + 1);
            for (s, f) in self.far.iter_mut().enumerate() {
                self.last_seen[s] = f.take();
                // no resend comes from that far
                self.resuming[s] = false;
            }
        }
        Err(AssembleError::BeyondHorizon { tick, sensor, next })
    }

    /// Abandons every open tick before `end`: those with some data count as incomplete, the
    /// others as gaps, counted arithmetically (at most [`RING`] slot visits, however far `end`).
    fn abandon_until(&mut self, end: u64) {
        if end <= self.next {
            return;
        }
        let span = end - self.next;
        let mut incomplete = 0;
        if span < RING as u64 {
            for tick in self.next..end {
                self.visits += 1;
                let slot = &mut self.slots[(tick % RING as u64) as usize];
                if slot.tick == tick {
                    incomplete += 1;
                    slot.tick = u64::MAX;
                }
            }
        } else {
            for slot in self.slots.iter_mut() {
                self.visits += 1;
                if slot.tick != u64::MAX && slot.tick >= self.next && slot.tick < end {
                    incomplete += 1;
                    slot.tick = u64::MAX;
                }
            }
        }
        self.counters.incomplete += incomplete;
        self.counters.gaps += span - incomplete;
        self.next = end;
    }
}

fn check_values(tick: u64, sensor: Sensor, t: f64, msg: &SensorMsg) -> Result<(), AssembleError> {
    let ok = |v: f64| v.is_finite() && v.abs() <= MAX_ABS_SAMPLE_VALUE;
    let bad = |value: f64| AssembleError::BadValue {
        tick,
        sensor: sensor.name(),
        value,
    };
    if !ok(t) {
        return Err(bad(t));
    }
    let values: &[&[f64]] = match msg {
        SensorMsg::Resolver(m) => &[&m.angle],
        SensorMsg::Tachometer(m) => &[&m.rate],
        SensorMsg::Accelerometer(m) => &[&m.joint, &m.base],
        SensorMsg::BaseNav(m) => &[&m.pose, &m.rate],
        SensorMsg::Actuator(m) => &[&m.joint_torque, &m.base_force],
    };
    for v in values.iter().flat_map(|a| a.iter()) {
        if !ok(*v) {
            return Err(bad(*v));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::messages::split_sample;

    fn sample(tick: u64) -> Sample {
        let mut s = Sample::zeroed(2);
        s.t = tick as f64 * 0.01;
        for i in 0..s.n_dof() {
            s.q[i] = tick as f64 + i as f64;
            s.dq[i] = -(i as f64);
            s.ddq[i] = 0.5 * i as f64;
            s.tau[i] = i as f64;
        }
        s.gripper = tick >= 3;
        s
    }

    fn msgs(tick: u64) -> [SensorMsg; 5] {
        let f = split_sample(&sample(tick));
        [
            SensorMsg::Resolver(f.resolver),
            SensorMsg::Tachometer(f.tachometer),
            SensorMsg::Accelerometer(f.accelerometer),
            SensorMsg::BaseNav(f.base_nav),
            SensorMsg::Actuator(f.actuator),
        ]
    }

    fn feed(a: &mut Assembler, tick: u64, which: &[usize]) -> Option<(u64, Sample)> {
        let m = msgs(tick);
        let mut out = None;
        for &i in which {
            if let Ok(Some(done)) = a.accept(tick, tick as f64 * 0.01, &m[i]) {
                out = Some(done);
            }
        }
        out
    }

    #[test]
    fn complete_ticks_come_out_bit_exact_in_any_sensor_order() {
        let mut a = Assembler::new(2);
        assert_eq!(feed(&mut a, 0, &[4, 2, 0, 1, 3]), Some((0, sample(0))));
        assert_eq!(feed(&mut a, 1, &[0, 1, 2, 3, 4]), Some((1, sample(1))));
        assert_eq!(
            a.counters(),
            AssemblerCounters {
                complete: 2,
                ..Default::default()
            }
        );
    }

    #[test]
    fn interleaved_streams_complete_in_tick_order() {
        let mut a = Assembler::new(2);
        // sensor-major delivery (one stream drained before the next), as after a wake-up
        let mut done = Vec::new();
        for s in 0..5 {
            for tick in 0..100 {
                if let Some((t, _)) = feed(&mut a, tick, &[s]) {
                    done.push(t);
                }
            }
        }
        assert_eq!(done, (0..100).collect::<Vec<_>>());
        assert_eq!(a.counters().complete, 100);
    }

    #[test]
    fn missing_sensor_counts_incomplete_and_missing_tick_counts_gap() {
        let mut a = Assembler::new(2);
        feed(&mut a, 0, &[0, 1, 2, 3, 4]);
        feed(&mut a, 1, &[0, 1, 2, 3]); // actuator lost
                                        // tick 2 lost entirely
        assert_eq!(feed(&mut a, 3, &[0, 1, 2, 3, 4]).map(|d| d.0), Some(3));
        let c = a.counters();
        assert_eq!((c.complete, c.incomplete, c.gaps), (2, 1, 1));
    }

    #[test]
    fn duplicates_and_late_messages_are_dropped_and_counted() {
        let mut a = Assembler::new(2);
        feed(&mut a, 0, &[0, 1, 2, 3, 4]);
        feed(&mut a, 0, &[2]); // same sensor, same tick again
        feed(&mut a, 1, &[0]);
        feed(&mut a, 1, &[0]); // same sensor twice
        assert_eq!(feed(&mut a, 1, &[1, 2, 3, 4]).map(|d| d.0), Some(1));
        assert_eq!(a.counters().duplicates, 2);
        assert_eq!(a.counters().complete, 2);
        assert_eq!(a.counters().out_of_order, 0);
    }

    #[test]
    fn a_silent_sensor_does_not_hold_more_than_the_ring() {
        let mut a = Assembler::new(2);
        for tick in 0..(RING as u64 + 10) {
            assert!(feed(&mut a, tick, &[0, 1, 2, 3]).is_none());
        }
        assert_eq!(a.counters().incomplete, 10);
        a.finish(RING as u64 + 9);
        assert_eq!(a.counters().incomplete, RING as u64 + 10);
        assert_eq!(a.next_tick(), RING as u64 + 10);
    }

    #[test]
    fn bad_messages_are_refused_with_tick_and_sensor() {
        let mut a = Assembler::<Sample>::new(2);
        let mut m = msgs(0);
        if let SensorMsg::Tachometer(t) = &mut m[1] {
            t.rate[1] = f64::NAN;
        }
        let e = a.accept(0, 0.0, &m[1]).unwrap_err().to_string();
        assert!(e.contains("tick 0") && e.contains("tachometer"), "{e}");
        let m3 = split_sample(&Sample::zeroed(3));
        let e = a
            .accept(0, 0.0, &SensorMsg::Resolver(m3.resolver))
            .unwrap_err()
            .to_string();
        assert!(e.contains("n_links = 3"), "{e}");
        a.accept(1, 0.01, &msgs(1)[0]).unwrap();
        let e = a.accept(1, 0.02, &msgs(1)[1]).unwrap_err().to_string();
        assert!(e.contains("differs"), "{e}");
        assert_eq!(a.counters().invalid, 3);
    }

    #[test]
    fn out_of_order_and_stale_messages_are_refused_and_counted_apart() {
        let mut a = Assembler::new(2);
        feed(&mut a, 0, &[0, 1, 2, 3, 4]);
        feed(&mut a, 1, &[0, 1, 2, 3, 4]);
        feed(&mut a, 2, &[0, 1]);
        // resolver sends tick 1 again after tick 2: out of order
        let e = a.accept(1, 0.01, &msgs(1)[0]).unwrap_err();
        assert!(
            matches!(e, AssembleError::OutOfOrder { last: 2, .. }),
            "{e}"
        );
        // tick 3 claiming a sample time before the processed tick 1's: stale
        let e = a.accept(3, 0.005, &msgs(3)[2]).unwrap_err().to_string();
        assert!(e.contains("sample time"), "{e}");
        assert_eq!(feed(&mut a, 2, &[2, 3, 4]).map(|d| d.0), Some(2));
        let c = a.counters();
        assert_eq!(
            (c.out_of_order, c.stale, c.duplicates, c.invalid),
            (1, 1, 0, 0)
        );
        assert_eq!(c.complete, 3);
    }

    #[test]
    fn header_layout_version_and_send_age_are_checked() {
        let mut a = Assembler::<Sample>::new(2);
        let m = msgs(0);
        let h = MsgHeader {
            layout_version: LAYOUT_VERSION + 1,
            source: 1,
            tick: 0,
            t: 0.0,
            sent_ns: 1_000,
        };
        let e = a.accept_received(&h, 2_000, 10_000, &m[0]).unwrap_err();
        assert!(matches!(e, AssembleError::Layout { .. }), "{e}");
        let h = MsgHeader {
            layout_version: LAYOUT_VERSION,
            ..h
        };
        let e = a.accept_received(&h, 20_000, 10_000, &m[0]).unwrap_err();
        assert!(e.to_string().contains("maximum message age"), "{e}");
        assert!(a
            .accept_received(&h, 2_000, 10_000, &m[0])
            .unwrap()
            .is_none());
        let c = a.counters();
        assert_eq!((c.layout_mismatch, c.stale), (1, 1));
    }

    #[test]
    fn a_resumed_assembler_starts_after_the_checkpoint_tick() {
        let mut a = Assembler::new(2);
        a.resume_after(4, 0.04);
        assert!(a.accept(3, 0.03, &msgs(3)[0]).is_err());
        assert_eq!(feed(&mut a, 5, &[0, 1, 2, 3, 4]).map(|d| d.0), Some(5));
        assert_eq!(a.counters().stale, 1);
        assert_eq!(a.counters().gaps, 0);
    }

    #[test]
    fn a_resumed_assembler_refuses_ticks_sent_before_the_resend() {
        let mut a = Assembler::new(2);
        a.resume_after(4, 0.04);
        // ticks 8 and 9 published before the simulator noticed the restart
        assert!(feed(&mut a, 8, &[0, 1, 2, 3, 4]).is_none());
        assert!(feed(&mut a, 9, &[0, 1, 2, 3, 4]).is_none());
        assert_eq!(a.counters().stale, 10);
        // then the resend from tick 5, in order: nothing lost, nothing out of order
        for tick in 5..=9 {
            assert_eq!(
                feed(&mut a, tick, &[0, 1, 2, 3, 4]).map(|d| d.0),
                Some(tick)
            );
        }
        assert_eq!(a.counters().out_of_order, 0);
        assert_eq!(a.counters().gaps, 0);
    }

    #[test]
    fn a_resumed_assembler_without_a_resend_takes_the_stream_after_waiting() {
        let mut a = Assembler::new(2);
        a.resume_after(4, 0.04);
        // a source that never resends: its stream just goes on from tick 40
        let first = 40;
        let last_refused = first + RESUME_WAIT_TICKS - 1;
        for tick in first..=last_refused {
            assert!(feed(&mut a, tick, &[0, 1, 2, 3, 4]).is_none(), "{tick}");
        }
        assert_eq!(a.counters().stale, 5 * RESUME_WAIT_TICKS);
        // then it is taken from where it is; the ticks never processed are gaps
        for tick in last_refused + 1..last_refused + 10 {
            assert_eq!(
                feed(&mut a, tick, &[0, 1, 2, 3, 4]).map(|d| d.0),
                Some(tick)
            );
        }
        assert_eq!(a.counters().gaps, last_refused + 1 - 5);
        assert_eq!(a.counters().incomplete, 0);
        assert_eq!(a.counters().complete, 9);
        // a resend arriving after that is out of order, not processed again
        assert!(a.accept(5, 0.05, &msgs(5)[0]).is_err());
        assert_eq!(a.counters().out_of_order, 1);
    }

    /// Feeds one message of every sensor for `tick` with a made-up (far) tick number but a
    /// plausible time: what a corrupted header looks like.
    fn feed_as(a: &mut Assembler, tick: u64, which: &[usize], like: u64) -> Option<(u64, Sample)> {
        let m = msgs(like);
        let mut out = None;
        for &i in which {
            if let Ok(Some(done)) = a.accept(tick, like as f64 * 0.01, &m[i]) {
                out = Some(done);
            }
        }
        out
    }

    #[test]
    fn one_far_future_tick_is_refused_and_the_genuine_ticks_go_on() {
        for far in [
            u64::MAX,
            u64::MAX - 1,
            1 << 34,
            1 << 40,
            10 + HORIZON_TICKS + 1,
        ] {
            for sensor in 0..5 {
                let mut a = Assembler::new(2);
                for tick in 0..10 {
                    feed(&mut a, tick, &[0, 1, 2, 3, 4]);
                }
                let e = a.accept(far, 0.105, &msgs(10)[sensor]).unwrap_err();
                assert!(matches!(e, AssembleError::BeyondHorizon { .. }), "{e}");
                assert!(e.to_string().contains("ahead"), "{e}");
                for tick in 10..20 {
                    assert_eq!(
                        feed(&mut a, tick, &[0, 1, 2, 3, 4]).map(|d| d.0),
                        Some(tick),
                        "far {far}, sensor {sensor}"
                    );
                }
                let c = a.counters();
                assert_eq!((c.complete, c.beyond_horizon, c.gaps), (20, 1, 0), "{far}");
                assert_eq!(a.slot_visits(), 0);
            }
        }
    }

    #[test]
    fn a_tick_far_ahead_from_every_sensor_is_taken_and_the_gap_counted_without_a_walk() {
        let mut a = Assembler::new(2);
        feed(&mut a, 0, &[0, 1, 2, 3, 4]);
        let far = 1 + HORIZON_TICKS;
        // the first sensor there is refused (no other sensor near it yet), the others are
        // taken: that tick stays incomplete, the next one completes
        assert_eq!(feed(&mut a, far, &[0, 1, 2, 3, 4]), None);
        assert_eq!(
            feed(&mut a, far + 1, &[0, 1, 2, 3, 4]).map(|d| d.0),
            Some(far + 1)
        );
        let c = a.counters();
        assert_eq!(
            (c.complete, c.gaps, c.incomplete, c.beyond_horizon),
            (2, HORIZON_TICKS, 1, 1)
        );
        // abandons of at most RING slot visits each
        assert!(a.slot_visits() <= 3 * RING as u64, "{}", a.slot_visits());
    }

    #[test]
    fn one_sensor_far_ahead_within_the_horizon_cannot_abandon_the_stream() {
        for ahead in [RING as u64, 300, 1_000, HORIZON_TICKS] {
            let mut a = Assembler::new(2);
            for tick in 0..10 {
                feed(&mut a, tick, &[0, 1, 2, 3, 4]);
            }
            let e = a.accept(10 + ahead, 0.105, &msgs(10)[2]).unwrap_err();
            assert!(matches!(e, AssembleError::Uncorroborated { .. }), "{e}");
            for tick in 10..20 {
                assert_eq!(
                    feed(&mut a, tick, &[0, 1, 2, 3, 4]).map(|d| d.0),
                    Some(tick),
                    "{ahead}"
                );
            }
            let c = a.counters();
            assert_eq!(
                (c.complete, c.gaps, c.beyond_horizon),
                (20, 0, 1),
                "{ahead}"
            );
        }
    }

    #[test]
    fn a_stream_that_really_jumped_beyond_the_horizon_is_taken_once_every_sensor_is_there() {
        let mut a = Assembler::new(2);
        for tick in 0..10 {
            feed(&mut a, tick, &[0, 1, 2, 3, 4]);
        }
        // e.g. a sensor bus back after 10 minutes: every sensor's first message is refused
        let jump = 10 + 60_000;
        assert!(feed_as(&mut a, jump, &[0, 1, 2, 3, 4], 10).is_none());
        assert_eq!(a.counters().beyond_horizon, 5);
        for tick in jump + 1..jump + 5 {
            assert_eq!(
                feed_as(&mut a, tick, &[0, 1, 2, 3, 4], tick - jump + 10).map(|d| d.0),
                Some(tick)
            );
        }
        let c = a.counters();
        assert_eq!((c.complete, c.gaps, c.incomplete), (14, 60_001, 0));
        assert!(a.slot_visits() <= RING as u64);
    }

    #[test]
    fn a_bogus_end_of_stream_is_not_walked_to() {
        for last in [u64::MAX, 1 << 40] {
            let mut a = Assembler::new(2);
            for tick in 0..10 {
                feed(&mut a, tick, &[0, 1, 2, 3, 4]);
            }
            feed(&mut a, 10, &[0, 1]);
            assert!(!a.finish(last));
            let c = a.counters();
            assert_eq!(c.beyond_horizon, 1);
            assert_eq!((c.incomplete, c.gaps), (1, HORIZON_TICKS));
            assert!(a.slot_visits() <= RING as u64);
        }
        let mut a = Assembler::new(2);
        feed(&mut a, 0, &[0, 1, 2, 3, 4]);
        assert!(a.finish(5));
        assert_eq!(a.counters().gaps, 5);
    }

    fn spatial_msgs(tick: u64, n: usize) -> (SpatialSample, [SensorMsg; 5]) {
        let mut s = SpatialSample::zeroed(n);
        s.t = tick as f64 * 0.01;
        for i in 0..s.n_dof() {
            s.dq[i] = tick as f64 - i as f64;
            s.tau[i] = 0.5 * i as f64;
        }
        s.q[7..7 + n].fill(0.25);
        s.gripper = tick >= 2;
        let f = shared_types::messages::split_spatial_sample(&s);
        let m = [
            SensorMsg::Resolver(f.resolver),
            SensorMsg::Tachometer(f.tachometer),
            SensorMsg::Accelerometer(f.accelerometer),
            SensorMsg::BaseNav(f.base_nav),
            SensorMsg::Actuator(f.actuator),
        ];
        (s, m)
    }

    #[test]
    fn spatial_ticks_come_out_bit_exact_and_planar_messages_are_refused() {
        let mut a = Assembler::<SpatialSample>::new(7);
        for tick in 0..4 {
            let (s, m) = spatial_msgs(tick, 7);
            let mut out = None;
            for i in [3, 1, 4, 0, 2] {
                out = a.accept(tick, s.t, &m[i]).unwrap().or(out);
            }
            assert_eq!(out, Some((tick, s)));
        }
        // a planar robot's message (or a spatial one of another chain length) is invalid
        let e = a.accept(4, 0.04, &msgs(4)[3]).unwrap_err().to_string();
        assert!(e.contains("base_nav") && e.contains("planar"), "{e}");
        let (_, m6) = spatial_msgs(4, 6);
        let e = a.accept(4, 0.04, &m6[0]).unwrap_err().to_string();
        assert!(e.contains("n_links = 6"), "{e}");
        let mut planar = Assembler::<Sample>::new(7);
        let (_, m) = spatial_msgs(0, 7);
        assert!(planar.accept(0, 0.0, &m[4]).is_err());
        assert_eq!((a.counters().invalid, planar.counters().invalid), (2, 1));
    }

    mod arbitrary {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            /// Spatial messages with arbitrary ticks, chain lengths and robot kinds: bounded
            /// work, and whatever completes is exactly the spatial sample of its tick.
            #[test]
            fn arbitrary_spatial_streams_complete_only_exact_samples(
                msgs in prop::collection::vec(
                    (prop_oneof![0u64..40, any::<u64>()], 0usize..5, 5usize..=7, any::<u32>()),
                    1..120,
                ),
            ) {
                let mut a = Assembler::<SpatialSample>::new(7);
                for (k, (tick, sensor, n, kind)) in msgs.iter().enumerate() {
                    let (s, mut m) = spatial_msgs(*tick % 40, *n);
                    if kind % 4 == 0 {
                        if let SensorMsg::BaseNav(b) = &mut m[*sensor] {
                            b.robot = *kind;
                        }
                    }
                    if let Ok(Some((t, got))) = a.accept(*tick, s.t, &m[*sensor]) {
                        prop_assert_eq!(t, *tick);
                        prop_assert_eq!(got, spatial_msgs(*tick % 40, 7).0);
                    }
                    prop_assert!(a.slot_visits() <= (k as u64 + 1) * 2 * RING as u64);
                }
            }
        }

        fn any_tick() -> impl Strategy<Value = u64> {
            prop_oneof![
                Just(u64::MAX),
                Just(u64::MAX - 1),
                Just(1u64 << 34),
                any::<u64>(),
                (0u64..3 * HORIZON_TICKS),
            ]
        }

        proptest! {
            /// Messages with arbitrary tick numbers: no panic, no overflow, at most RING slot
            /// visits per message and per finish, and the counters add up.
            #[test]
            fn arbitrary_ticks_cost_bounded_work(
                ticks in prop::collection::vec((any_tick(), 0usize..5), 1..60),
                last in any::<u64>(),
            ) {
                let mut a = Assembler::<Sample>::new(2);
                let mut calls = 0u64;
                for (k, (tick, sensor)) in ticks.iter().enumerate() {
                    let _ = a.accept(*tick, 0.01 * (k + 1) as f64, &msgs(k as u64)[*sensor]);
                    calls += 1;
                    prop_assert!(a.slot_visits() <= calls * 2 * RING as u64);
                }
                a.finish(last);
                prop_assert!(a.slot_visits() <= (calls + 1) * 2 * RING as u64);
            }

            /// After 10 genuine ticks, any number of messages RING or more ahead from one
            /// sensor: the next 10 genuine ticks all complete, nothing is counted as a gap.
            #[test]
            fn far_ticks_never_stop_the_genuine_stream(
                sensor in 0usize..5,
                far in prop::collection::vec(
                    prop_oneof![Just(u64::MAX), (RING as u64 + 20)..=u64::MAX],
                    1..20,
                ),
            ) {
                let mut a = Assembler::new(2);
                for tick in 0..10 {
                    feed(&mut a, tick, &[0, 1, 2, 3, 4]);
                }
                for tick in &far {
                    prop_assert!(a.accept(*tick, 0.105, &msgs(10)[sensor]).is_err());
                }
                for tick in 10..20 {
                    prop_assert_eq!(feed(&mut a, tick, &[0, 1, 2, 3, 4]).map(|d| d.0), Some(tick));
                }
                let c = a.counters();
                prop_assert_eq!((c.complete, c.gaps, c.incomplete), (20, 0, 0));
            }
        }
    }
}
