//! The ring's write and read paths, and a subscriber's receive, allocate nothing.

use robot_ipc::{create_node, IpcSettings, Qos, Receiver, RingReader, RingWriter, Sender};
use shared_types::messages::{Estimates, ProcessKind, Status};
use std::time::Duration;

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

    counting_alloc::start_counting();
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
    counting_alloc::stop_counting();
    got.extend_from_slice(&ticks[..n]);
    assert_eq!(got, [1, 2, 3, 4, 5, 6]);
    assert_eq!(&later[..m], &(19..=26).collect::<Vec<u64>>()[..]);
    assert_eq!(r.lost(), 12);
    assert_eq!(counting_alloc::allocations(), 0);
}

/// With its wake-ups sent by a `NotifyThread`, a ring writer allocates nothing even while
/// readers connect, leave and come back between its writes (the inline notifier allocates
/// then: iceoryx2 0.10 rebuilds its listener connections inside `notify`); every message
/// still reaches a reader, and the wake-ups are sent (`flush`).
#[test]
fn a_deferred_ring_writer_allocates_nothing_while_readers_come_and_go() {
    use robot_ipc::NotifyThread;
    let cfg = IpcSettings {
        prefix: format!("rd_{}", std::process::id()),
        config_file: None,
    }
    .config()
    .unwrap();
    let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
    let notify = NotifyThread::spawn(&cfg, ProcessKind::Estimator, &["t/dring"]).unwrap();
    let mut w = RingWriter::create(
        &node,
        "t/dring",
        8,
        Estimates::zeroed(),
        ProcessKind::Estimator,
    )
    .unwrap()
    .notify_from(notify.handle("t/dring").unwrap());
    assert!(notify.handle("t/other").is_none());
    let e = Estimates::zeroed();
    let mut tick = 0;
    let mut allocations = 0;
    for _ in 0..3 {
        // a reader connects (its own node, as a monitor process would)
        let rnode = create_node(&cfg, ProcessKind::GroundMonitor).unwrap();
        let mut r =
            RingReader::<Estimates>::open(&rnode, "t/dring", 8, Duration::from_secs(1)).unwrap();
        counting_alloc::start_counting();
        for _ in 0..5 {
            tick += 1;
            w.write(tick, 0.0, &e).unwrap();
        }
        counting_alloc::stop_counting();
        assert!(notify.flush(Duration::from_secs(10)));
        let mut got = 0;
        while r.take_next().is_some() {
            got += 1;
        }
        assert!(got >= 5, "{got}");
        r.drain_events().unwrap();
        // ... and leaves
        drop((r, rnode));
        counting_alloc::start_counting();
        tick += 1;
        w.write(tick, 0.0, &e).unwrap();
        counting_alloc::stop_counting();
        allocations += counting_alloc::take_allocations();
    }
    assert_eq!(allocations, 0);
    assert_eq!(notify.failures(), 0);
}
