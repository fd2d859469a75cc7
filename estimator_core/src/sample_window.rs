//! The trajectory estimator's sample window: a `Vec` sized once at its capacity, whose clone
//! keeps that capacity (a derived `Vec` clone has capacity = length: a cloned estimator, e.g.
//! one per Monte-Carlo draw, then allocated as its window grew and, comparing the length with
//! the capacity, restarted its fit at every doubling).

use shared_types::Sample;
use std::ops::{Deref, DerefMut};

#[derive(Debug)]
pub struct SampleWindow(Vec<Sample>);

impl SampleWindow {
    /// An empty window for `capacity` samples (allocated here, never again).
    pub fn with_capacity(capacity: usize) -> SampleWindow {
        SampleWindow(Vec::with_capacity(capacity))
    }
}

impl Clone for SampleWindow {
    fn clone(&self) -> SampleWindow {
        let mut v = Vec::with_capacity(self.0.capacity());
        v.extend_from_slice(&self.0);
        SampleWindow(v)
    }
}

impl Deref for SampleWindow {
    type Target = Vec<Sample>;
    fn deref(&self) -> &Vec<Sample> {
        &self.0
    }
}

impl DerefMut for SampleWindow {
    fn deref_mut(&mut self) -> &mut Vec<Sample> {
        &mut self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clone_keeps_the_capacity_and_the_samples() {
        let mut w = SampleWindow::with_capacity(100);
        for k in 0..3 {
            let mut s = Sample::zeroed(2);
            s.t = f64::from(k);
            w.push(s);
        }
        let c = w.clone();
        assert_eq!(c.capacity(), w.capacity());
        assert!(c.capacity() >= 100);
        assert_eq!(c.len(), 3);
        assert_eq!(c[2].t, 2.0);
    }
}
