//! The trajectory fit's window of samples (`trajectory`): a `Vec` sized once in `new` whose
//! clone keeps that capacity. A derived clone of a `Vec` has the capacity of its length, so a
//! cloned estimator (a campaign's fresh copy per draw, a benchmark's restart) would grow its
//! window by allocating on the tick path, and the fit, which bounds the window by its
//! capacity, restarted each time the window reached the next power of two (from 64 samples on:
//! every 15 samples), never fitting more than 64 samples.
//!
//! Generic over the sample type: [`SampleWindow`] holds planar samples, the spatial trajectory
//! fit (`spatial::trajectory`) a `SampleWindowN<SpatialSample>`.

use shared_types::Sample;
use std::ops::{Deref, DerefMut};

/// A sample buffer whose clone has the same capacity.
#[derive(Debug, PartialEq)]
pub struct SampleWindowN<T: Copy>(Vec<T>);

/// The planar trajectory fit's window.
pub type SampleWindow = SampleWindowN<Sample>;

impl<T: Copy> SampleWindowN<T> {
    pub fn with_capacity(capacity: usize) -> SampleWindowN<T> {
        SampleWindowN(Vec::with_capacity(capacity))
    }
}

impl<T: Copy> Clone for SampleWindowN<T> {
    fn clone(&self) -> SampleWindowN<T> {
        let mut v = Vec::with_capacity(self.0.capacity());
        v.extend_from_slice(&self.0);
        SampleWindowN(v)
    }

    fn clone_from(&mut self, source: &SampleWindowN<T>) {
        self.0.clear();
        self.0
            .reserve_exact(source.0.capacity().saturating_sub(self.0.capacity()));
        self.0.extend_from_slice(&source.0);
    }
}

impl<T: Copy> Deref for SampleWindowN<T> {
    type Target = Vec<T>;

    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T: Copy> DerefMut for SampleWindowN<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

impl<'a, T: Copy> IntoIterator for &'a SampleWindowN<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;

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
