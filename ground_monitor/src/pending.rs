//! Truth messages waiting for the estimate of their tick. Truth and estimates arrive on
//! separate services, truth first; an estimate takes its tick's truth and every older one is
//! dropped. Bounded: with no estimates coming (no estimator), the oldest is dropped and counted.
//!
//! The entries sit in tick order in a ring allocated, and made resident, at its full capacity
//! when the monitor starts: how many wait depends on how far the monitor lags (machine load),
//! and its memory must not.

use std::collections::VecDeque;

/// Per-tick values waiting to be matched, at most `cap` of them, in tick order.
#[derive(Debug)]
pub struct PendingByTick<T> {
    waiting: VecDeque<(u64, T)>,
    cap: usize,
    /// Values dropped unmatched because `cap` were already waiting.
    pub dropped: u64,
}

impl<T> PendingByTick<T> {
    /// Room for `cap` values, allocated and resident now; it never grows.
    pub fn new(cap: usize) -> Self {
        let cap = cap.max(1);
        // VecDeque::from(Vec) keeps the vector's buffer (no reallocation)
        let waiting = VecDeque::from(robot_ipc::vec_resident::<(u64, T)>(cap));
        PendingByTick {
            waiting,
            cap,
            dropped: 0,
        }
    }

    pub fn insert(&mut self, tick: u64, value: T) {
        // the common case: ticks arrive in order
        if self.waiting.back().is_none_or(|(last, _)| tick > *last) {
            if self.waiting.len() >= self.cap {
                self.waiting.pop_front();
                self.dropped += 1;
            }
            self.waiting.push_back((tick, value));
            return;
        }
        // an older tick (untrusted input: any tick can come)
        match self.waiting.binary_search_by_key(&tick, |(t, _)| *t) {
            Ok(i) => self.waiting[i].1 = value,
            Err(mut i) => {
                if self.waiting.len() >= self.cap {
                    self.waiting.pop_front();
                    self.dropped += 1;
                    i = i.saturating_sub(1);
                }
                self.waiting.insert(i, (tick, value));
            }
        }
    }

    /// The value of `tick`, if it came; everything up to `tick` is no longer needed.
    pub fn take(&mut self, tick: u64) -> Option<T> {
        while let Some((t, _)) = self.waiting.front() {
            if *t > tick {
                return None;
            }
            let (t, v) = self.waiting.pop_front()?;
            if t == tick {
                return Some(v);
            }
        }
        None
    }

    pub fn len(&self) -> usize {
        self.waiting.len()
    }

    pub fn is_empty(&self) -> bool {
        self.waiting.is_empty()
    }

    /// The room allocated at start-up (at least `cap`); constant.
    pub fn capacity(&self) -> usize {
        self.waiting.capacity()
    }
}

/// Estimate rows `(t, values)` held until the estimator's parameter names arrive: at most
/// `cap` rows of at most `width` values, in one buffer allocated (resident) at start-up.
#[derive(Debug)]
pub struct HeldRows {
    /// per row: t, the number of values, then `width` slots
    buf: Vec<f64>,
    width: usize,
    cap: usize,
}

impl HeldRows {
    pub fn new(cap: usize, width: usize) -> Self {
        HeldRows {
            buf: robot_ipc::vec_resident(cap * (width + 2)),
            width,
            cap,
        }
    }

    fn stride(&self) -> usize {
        self.width + 2
    }

    /// Holds one row; false (nothing held) when `cap` rows are held already. Values beyond
    /// `width` are not kept.
    pub fn push(&mut self, t: f64, values: &[f64]) -> bool {
        if self.len() >= self.cap {
            return false;
        }
        let n = values.len().min(self.width);
        self.buf.push(t);
        self.buf.push(n as f64);
        self.buf.extend_from_slice(&values[..n]);
        let pad = self.width - n;
        self.buf.extend(std::iter::repeat_n(0.0, pad));
        true
    }

    pub fn len(&self) -> usize {
        self.buf.len() / self.stride()
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Each held row in arrival order, then none are held (the buffer stays allocated).
    pub fn drain<E>(
        &mut self,
        mut each: impl FnMut(f64, &[f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        let stride = self.stride();
        let r = self.buf.chunks_exact(stride).try_for_each(|row| {
            let n = row[1] as usize;
            each(row[0], &row[2..2 + n])
        });
        self.buf.clear();
        r
    }

    /// The room allocated at start-up, values; constant.
    pub fn capacity(&self) -> usize {
        self.buf.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_takes_its_truth_and_drops_the_older_ones() {
        let mut p = PendingByTick::new(16);
        for tick in 0..6 {
            p.insert(tick, tick * 10);
        }
        assert_eq!(p.take(3), Some(30));
        assert_eq!(p.len(), 2, "ticks 0..=3 are gone");
        // an estimate whose truth never came takes nothing but still clears the older ones
        assert_eq!(p.take(4), Some(40));
        assert_eq!(p.take(9), None);
        assert!(p.is_empty());
        assert_eq!(p.dropped, 0);
    }

    #[test]
    fn beyond_the_cap_the_oldest_is_dropped_and_counted() {
        let mut p = PendingByTick::new(3);
        for tick in 0..5 {
            p.insert(tick, ());
        }
        assert_eq!((p.len(), p.dropped), (3, 2));
        assert_eq!(p.take(1), None, "tick 1 was dropped");
        assert_eq!(p.take(2), Some(()));
        // the same tick again replaces, not drops
        p.insert(4, ());
        assert_eq!((p.len(), p.dropped), (2, 2), "ticks 3 and 4 wait");
    }

    #[test]
    fn the_ring_never_grows() {
        let mut p = PendingByTick::new(64);
        let cap = p.capacity();
        assert!(cap >= 64);
        for tick in (0..10_000u64).map(|t| t * 7 % 1000) {
            p.insert(tick, [tick; 4]);
            assert!(p.len() <= 64);
        }
        assert_eq!(p.capacity(), cap);
    }

    #[test]
    fn held_rows_come_back_in_order_up_to_the_cap() {
        let mut h = HeldRows::new(3, 4);
        let room = h.capacity();
        assert!(h.push(0.0, &[1.0, 2.0]));
        assert!(h.push(0.01, &[]));
        assert!(h.push(0.02, &[1.0, 2.0, 3.0, 4.0, 5.0]), "cut to the width");
        assert!(!h.push(0.03, &[9.0]), "full");
        assert_eq!(h.len(), 3);
        let mut got = Vec::new();
        h.drain(|t, v| {
            got.push((t, v.to_vec()));
            Ok::<(), ()>(())
        })
        .unwrap();
        assert_eq!(
            got,
            [
                (0.0, vec![1.0, 2.0]),
                (0.01, vec![]),
                (0.02, vec![1.0, 2.0, 3.0, 4.0])
            ]
        );
        assert!(h.is_empty());
        assert!(h.push(0.04, &[7.0]));
        assert_eq!(h.capacity(), room, "never reallocated");
    }

    use proptest::prelude::*;
    use std::collections::BTreeMap;

    /// The reference: a map by tick, the oldest dropped beyond `cap`.
    fn model_insert(m: &mut BTreeMap<u64, u64>, cap: usize, dropped: &mut u64, tick: u64, v: u64) {
        if m.len() >= cap && !m.contains_key(&tick) {
            m.pop_first();
            *dropped += 1;
        }
        m.insert(tick, v);
    }

    fn model_take(m: &mut BTreeMap<u64, u64>, tick: u64) -> Option<u64> {
        let found = m.remove(&tick);
        m.retain(|&t, _| t > tick);
        found
    }

    proptest! {
        /// Any sequence of inserts (in order, repeated, older, arbitrary ticks) and takes gives
        /// what a map by tick gives.
        #[test]
        fn behaves_like_a_map_by_tick(
            cap in 1usize..12,
            ops in prop::collection::vec((any::<bool>(), 0u64..40, any::<u64>()), 0..200),
        ) {
            let mut p = PendingByTick::new(cap);
            let mut m = BTreeMap::new();
            let mut dropped = 0;
            for (insert, tick, v) in ops {
                if insert {
                    p.insert(tick, v);
                    model_insert(&mut m, cap, &mut dropped, tick, v);
                } else {
                    prop_assert_eq!(p.take(tick), model_take(&mut m, tick));
                }
                prop_assert_eq!(p.len(), m.len());
                prop_assert_eq!(p.dropped, dropped);
                let got: Vec<(u64, u64)> = p.waiting.iter().copied().collect();
                let want: Vec<(u64, u64)> = m.iter().map(|(&t, &v)| (t, v)).collect();
                prop_assert_eq!(got, want);
            }
        }
    }
}
