//! Retransmission to a restarted estimator. The publisher keeps the last [`RESEND_DEPTH`]
//! published samples; when the estimator status shows a new instance that resumed from a
//! checkpoint of tick C, the samples C+1 .. last published are sent again (before any new
//! tick), so the resumed estimator re-processes them and nothing is lost as long as
//! C + 1 is still retained. In lockstep the publisher is held by the acknowledgement window
//! while the estimator is down, so the retained depth (larger than the window plus the
//! checkpoint interval) always covers it; in realtime the ticks published during the outage
//! are covered too unless outage + checkpoint interval exceed the depth (then the older ones
//! are a gap).

use shared_types::messages::Status;
use shared_types::Sample;

/// Samples retained for retransmission (40 s at 100 Hz).
pub const RESEND_DEPTH: usize = 4096;

/// The retained samples (a fixed ring, allocated once).
pub struct ResendBuffer {
    ring: Vec<(u64, Sample)>,
    len: usize,
    /// the estimator instance we last saw, and whether it has been caught up
    instance: Option<u32>,
}

impl ResendBuffer {
    pub fn new(n_links: usize) -> ResendBuffer {
        ResendBuffer {
            ring: vec![(u64::MAX, Sample::zeroed(n_links)); RESEND_DEPTH],
            len: 0,
            instance: None,
        }
    }

    /// Keeps a published sample.
    pub fn keep(&mut self, tick: u64, sample: &Sample) {
        self.ring[(tick % RESEND_DEPTH as u64) as usize] = (tick, *sample);
        self.len = (self.len + 1).min(RESEND_DEPTH);
    }

    /// Looks at the estimator's latest status: a new instance that resumed from a checkpoint
    /// returns the first tick it needs (`resume_tick + 1`).
    pub fn restarted(&mut self, st: &Status) -> Option<u64> {
        let seen = self.instance.replace(st.instance);
        match seen {
            Some(old) if old != st.instance && st.resumed != 0 => Some(st.resume_tick + 1),
            _ => None,
        }
    }

    /// The retained sample of `tick`, if still there.
    pub fn get(&self, tick: u64) -> Option<&Sample> {
        let (t, s) = &self.ring[(tick % RESEND_DEPTH as u64) as usize];
        (*t == tick).then_some(s)
    }
}
