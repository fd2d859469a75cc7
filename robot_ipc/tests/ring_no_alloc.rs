//! The ring's write and read paths, and a subscriber's receive, allocate nothing.

use robot_ipc::{create_node, IpcSettings, Qos, Receiver, RingReader, RingWriter, Sender};
use shared_types::messages::{Estimates, ProcessKind, Status};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static ON: AtomicBool = AtomicBool::new(false);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ON.load(Ordering::SeqCst) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ring_is_lossless_within_n_counts_losses_beyond_and_never_allocates() {
    let cfg = IpcSettings {
        prefix: format!("rn_{}", std::process::id()),
        config_file: None,
    }
    .config()
    .unwrap();
    let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
    let mut w = RingWriter::create(
        &node,
        "t/ring",
        8,
        Estimates::zeroed(),
        ProcessKind::Estimator,
    )
    .unwrap();
    let mut r = RingReader::<Estimates>::open(&node, "t/ring", 8, Duration::from_secs(1)).unwrap();
    let tx = Sender::<Status>::new(&node, "t/st", Qos::STATUS, ProcessKind::SensorSim).unwrap();
    let rx = Receiver::<Status>::new(&node, "t/st", Qos::STATUS).unwrap();
    let st = Status::new(ProcessKind::SensorSim);
    let mut e = Estimates::zeroed();
    // warm up
    w.write(0, 0.0, &e).unwrap();
    assert_eq!(r.take_next().unwrap().0.tick, 0);
    tx.send(0, 0.0, &st).unwrap();
    rx.receive().unwrap().unwrap();

    ON.store(true, Ordering::SeqCst);
    let mut got = Vec::with_capacity(0);
    let mut ticks = [0u64; 16];
    let mut n = 0;
    for tick in 1..=6 {
        e.residual_norm = tick as f64;
        w.write(tick, tick as f64 * 0.01, &e).unwrap();
    }
    r.drain_events().unwrap();
    while let Some((h, m)) = r.take_next() {
        assert_eq!(m.residual_norm, h.tick as f64);
        ticks[n] = h.tick;
        n += 1;
    }
    for _ in 0..100 {
        while rx.receive().unwrap().is_some() {}
    }
    // 20 more without reading: only the last 8 survive
    for tick in 7..=26 {
        w.write(tick, 0.0, &e).unwrap();
    }
    let mut later = [0u64; 16];
    let mut m = 0;
    while let Some((h, _)) = r.take_next() {
        later[m] = h.tick;
        m += 1;
    }
    ON.store(false, Ordering::SeqCst);
    got.extend_from_slice(&ticks[..n]);
    assert_eq!(got, [1, 2, 3, 4, 5, 6]);
    assert_eq!(&later[..m], &(19..=26).collect::<Vec<u64>>()[..]);
    assert_eq!(r.lost(), 12);
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0);
}
