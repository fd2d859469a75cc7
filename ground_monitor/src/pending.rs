//! Truth messages waiting for the estimate of their tick. Truth and estimates arrive on
//! separate services, truth first; an estimate takes its tick's truth and every older one is
//! dropped. Bounded: with no estimates coming (no estimator), the oldest is dropped and counted.

use std::collections::BTreeMap;

/// Per-tick values waiting to be matched, at most `cap` of them.
#[derive(Debug)]
pub struct PendingByTick<T> {
    waiting: BTreeMap<u64, T>,
    cap: usize,
    /// Values dropped unmatched because `cap` were already waiting.
    pub dropped: u64,
}

impl<T> PendingByTick<T> {
    pub fn new(cap: usize) -> Self {
        PendingByTick {
            waiting: BTreeMap::new(),
            cap: cap.max(1),
            dropped: 0,
        }
    }

    pub fn insert(&mut self, tick: u64, value: T) {
        if self.waiting.len() >= self.cap && !self.waiting.contains_key(&tick) {
            self.waiting.pop_first();
            self.dropped += 1;
        }
        self.waiting.insert(tick, value);
    }

    /// The value of `tick`, if it came; everything up to `tick` is no longer needed.
    pub fn take(&mut self, tick: u64) -> Option<T> {
        let found = self.waiting.remove(&tick);
        while let Some(entry) = self.waiting.first_entry() {
            if *entry.key() > tick {
                break;
            }
            entry.remove();
        }
        found
    }

    pub fn len(&self) -> usize {
        self.waiting.len()
    }

    pub fn is_empty(&self) -> bool {
        self.waiting.is_empty()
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
}
