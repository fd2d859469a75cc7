//! Channels through real iceoryx2 shared memory: delivery with header, wake-up through the
//! fixed wait set, deadlines, and the layout-version refusal.

use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use robot_ipc::{create_node, FixedWaitSet, IpcSettings, Qos, Receiver, Sender, WaitEvent};
use shared_types::messages::{MsgHeader, ProcessKind, Status, LAYOUT_VERSION};
use shared_types::services::LAYOUT_ATTRIBUTE;
use std::time::Duration;

fn config(test: &str) -> iceoryx2::config::Config {
    IpcSettings {
        prefix: format!("rt_{}_{test}", std::process::id()),
        config_file: None,
    }
    .config()
    .unwrap()
}

#[test]
fn messages_arrive_with_tick_and_wake_the_wait_set() {
    let cfg = config("deliver");
    let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
    let rx = Receiver::<Status>::new(&node, "t/status", Qos::STATUS).unwrap();
    let tx = Sender::<Status>::new(&node, "t/status", Qos::STATUS, ProcessKind::SensorSim).unwrap();
    assert_eq!(tx.subscribers(), 1);
    let mut ws = FixedWaitSet::<4>::new();
    let id = ws.attach(&rx, Some(Duration::from_millis(50))).unwrap();
    let mut st = Status::new(ProcessKind::SensorSim);
    st.ticks = 7;
    tx.send(41, 0.41, &st).unwrap();
    let mut events = Vec::new();
    ws.wait(Some(Duration::from_secs(5)), |e| events.push(e))
        .unwrap();
    assert_eq!(events, [WaitEvent::Notified(id)]);
    rx.drain_events().unwrap();
    let (h, got) = rx.receive().unwrap().unwrap();
    assert_eq!((h.tick, h.t, h.layout_version), (41, 0.41, LAYOUT_VERSION));
    assert_eq!(h.source, ProcessKind::SensorSim as u32);
    assert_eq!(got.ticks, 7);
    assert!(rx.receive().unwrap().is_none());
    // silence: the deadline is reported
    events.clear();
    ws.wait(Some(Duration::from_secs(5)), |e| events.push(e))
        .unwrap();
    assert_eq!(events, [WaitEvent::MissedDeadline(id)]);
}

#[test]
fn a_service_of_another_layout_version_is_refused_clearly() {
    let cfg = config("layout");
    let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
    let key = AttributeKey::try_from(LAYOUT_ATTRIBUTE).unwrap();
    let other = AttributeValue::try_from("999").unwrap();
    let _foreign = node
        .service_builder(&ServiceName::new("t/old").unwrap())
        .publish_subscribe::<Status>()
        .user_header::<MsgHeader>()
        .subscriber_max_buffer_size(Qos::STATUS.buffer)
        .history_size(Qos::STATUS.history)
        .create_with_attributes(&AttributeSpecifier::new().define(&key, &other).unwrap())
        .unwrap();
    let e = Receiver::<Status>::new(&node, "t/old", Qos::STATUS)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("t/old")
            && e.contains("layout version 999")
            && e.contains(&format!("this build uses {LAYOUT_VERSION}")),
        "{e}"
    );
}
