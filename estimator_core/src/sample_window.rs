//! The trajectory fit's window of samples (`trajectory`): a `Vec` sized once in `new` whose
//! clone keeps that capacity. A derived clone of a `Vec` has the capacity of its length, so a
//! cloned estimator (a campaign's fresh copy per draw, a benchmark's restart) would grow its
//! window by allocating on the tick path, and the fit, which bounds the window by its
//! capacity, restarted each time the window reached the next power of two (from 64 samples on:
//! every 15 samples), never fitting more than 64 samples.

use shared_types::Sample;
use std::ops::{Deref, DerefMut};

/// A sample buffer whose clone has the same capacity.
#[derive(Debug, PartialEq)]
pub struct SampleWindow(Vec<Sample>);

impl SampleWindow {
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

    fn clone_from(&mut self, source: &SampleWindow) {
        self.0.clear();
        self.0
            .reserve_exact(source.0.capacity().saturating_sub(self.0.capacity()));
        self.0.extend_from_slice(&source.0);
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

impl<'a> IntoIterator for &'a SampleWindow {
    type Item = &'a Sample;
    type IntoIter = std::slice::Iter<'a, Sample>;

    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clone_keeps_the_capacity_and_the_samples() {
        let mut w = SampleWindow::with_capacity(100);
        for i in 0..7 {
            let mut s = Sample::zeroed(2);
            s.t = i as f64;
            w.push(s);
        }
        let c = w.clone();
        assert_eq!(c.capacity(), w.capacity());
        assert_eq!(c, w);
        let mut d = SampleWindow::with_capacity(0);
        d.clone_from(&w);
        assert!(d.capacity() >= 100);
        assert_eq!(d, w);
    }
}
