//! A global allocator that counts the heap allocations of the threads that ask for it, for the
//! no-allocation tests of the tick paths (`new` allocates, `step` never does). A test binary
//! that uses this crate (a dev-dependency) gets it as its allocator: it forwards everything to
//! [`System`] and only counts.
//!
//! Counting is per thread: only the test's own allocations count, not those of the test
//! harness's threads (its main thread allocates when it first waits for the result, which a
//! loaded machine may schedule after the counting has begun), nor those of other tests running
//! at the same time on threads of their own.
//!
//! `ALLOC_TRACE=1` in the environment prints a backtrace of a thread's first counted
//! allocation (and the tick last given to [`note_tick`], if any): where to look when a
//! no-allocation test fails.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU8, Ordering};

/// The allocator: [`System`]'s, counting `alloc`, `alloc_zeroed` and `realloc` of the threads
/// between [`start_counting`] and [`stop_counting`].
pub struct CountingAlloc;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static TICK: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Whether `ALLOC_TRACE` is set: read by the first [`start_counting`] (outside the allocator).
static TRACE: AtomicU8 = AtomicU8::new(TRACE_UNREAD);
const TRACE_UNREAD: u8 = 0;
const TRACE_OFF: u8 = 1;
const TRACE_ON: u8 = 2;

/// Counts this thread's allocations from now on.
pub fn start_counting() {
    if TRACE.load(Ordering::Relaxed) == TRACE_UNREAD {
        let on = std::env::var_os("ALLOC_TRACE").is_some();
        TRACE.store(if on { TRACE_ON } else { TRACE_OFF }, Ordering::Relaxed);
    }
    COUNTING.with(|c| c.set(true));
}

/// Stops counting this thread's allocations (the count so far is kept).
pub fn stop_counting() {
    COUNTING.with(|c| c.set(false));
}

/// This thread's allocations counted so far.
pub fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// This thread's allocations counted so far; the count starts again from 0.
pub fn take_allocations() -> u64 {
    ALLOCATIONS.with(|a| a.replace(0))
}

/// The tick this thread is at, named by the `ALLOC_TRACE` backtrace.
pub fn note_tick(tick: u64) {
    TICK.with(|t| t.set(Some(tick)));
}

fn count() {
    if !COUNTING.with(Cell::get) {
        return;
    }
    let n = ALLOCATIONS.with(|a| a.replace(a.get() + 1));
    if n == 0 && TRACE.load(Ordering::Relaxed) == TRACE_ON {
        // what the trace allocates is not counted
        COUNTING.with(|c| c.set(false));
        let at = TICK
            .with(Cell::get)
            .map_or(String::new(), |t| format!(" at tick {t}"));
        eprintln!(
            "first counted allocation{at}:\n{}",
            std::backtrace::Backtrace::force_capture()
        );
        COUNTING.with(|c| c.set(true));
    }
}

// SAFETY: every call is forwarded unchanged to `System`; counting touches only thread-locals
// with const initializers and an atomic (no allocation, no lazy initialization, no lock).
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_this_threads_allocations_only_while_counting() {
        let before = allocations();
        let v: Vec<u8> = Vec::with_capacity(16);
        assert_eq!(allocations(), before, "not counting yet");
        start_counting();
        let w: Vec<u8> = Vec::with_capacity(16);
        let boxed = Box::new(7u64);
        stop_counting();
        assert_eq!(allocations() - before, 2);
        let other = std::thread::spawn(|| {
            start_counting();
            let _x: Vec<u8> = std::hint::black_box(Vec::with_capacity(32));
            stop_counting();
            allocations()
        })
        .join()
        .unwrap();
        assert_eq!(other, 1, "the other thread's own count");
        assert_eq!(
            allocations() - before,
            2,
            "the other thread's allocation is its own"
        );
        assert_eq!(take_allocations() - before, 2);
        assert_eq!(allocations(), 0);
        drop((v, w, boxed));
    }
}
