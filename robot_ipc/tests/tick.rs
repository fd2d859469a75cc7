//! The tick-complete event: a tick's messages sent quietly wake no one; the one tick-complete
//! notification wakes the consumer, which then finds every message of the tick.

use robot_ipc::{
    create_node, FixedWaitSet, IpcSettings, Qos, Receiver, Sender, TickListener, TickNotifier,
    WaitEvent,
};
use shared_types::messages::{ProcessKind, Status};
use std::time::Duration;

#[test]
fn quiet_sends_wake_no_one_and_the_tick_event_wakes_once() {
    let cfg = IpcSettings {
        prefix: format!("rtick_{}_", std::process::id()),
        config_file: None,
    }
    .config()
    .unwrap();
    let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
    let rx_a = Receiver::<Status>::new(&node, "t/a", Qos::STATUS).unwrap();
    let rx_b = Receiver::<Status>::new(&node, "t/b", Qos::STATUS).unwrap();
    let tick_rx = TickListener::new(&node).unwrap();
    let src = ProcessKind::SensorSim;
    let tx_a = Sender::<Status>::new(&node, "t/a", Qos::STATUS, src).unwrap();
    let tx_b = Sender::<Status>::new(&node, "t/b", Qos::STATUS, src).unwrap();
    let tick_tx = TickNotifier::new(&node).unwrap();
    let mut ws = FixedWaitSet::<4>::new();
    let a = ws.attach(&rx_a, None).unwrap();
    let b = ws.attach(&rx_b, None).unwrap();
    let t = ws.attach(&tick_rx, None).unwrap();
    assert!(a != t && b != t);

    let st = Status::new(src);
    for tick in 0..3 {
        tx_a.send_quiet(tick, 0.0, &st).unwrap();
        tx_b.send_quiet(tick, 0.0, &st).unwrap();
    }
    // nothing is pending on any listener: a zero-timeout wait reports nothing
    let mut events = Vec::new();
    ws.wait(Some(Duration::ZERO), |e| events.push(e)).unwrap();
    assert_eq!(events, []);

    tick_tx.complete().unwrap();
    ws.wait(Some(Duration::from_secs(10)), |e| events.push(e))
        .unwrap();
    assert_eq!(events, [WaitEvent::Notified(t)]);
    tick_rx.drain().unwrap();
    for rx in [&rx_a, &rx_b] {
        let ticks: Vec<u64> = std::iter::from_fn(|| rx.receive().unwrap())
            .map(|(h, _)| h.tick)
            .collect();
        assert_eq!(ticks, [0, 1, 2]);
    }
    // drained: nothing pending again
    events.clear();
    ws.wait(Some(Duration::ZERO), |e| events.push(e)).unwrap();
    assert_eq!(events, []);
}
