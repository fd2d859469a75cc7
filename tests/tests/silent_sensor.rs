//! A sensor that goes silent is reported in the estimator's status (deadline on its wait set
//! attachment) instead of the loop stalling silently; when it comes back the flag clears, and
//! the ticks it missed are counted as incomplete. The test's publisher drops the actuator from
//! tick 100 until the status names it (however long the machine takes to get there) and counts
//! the ticks it dropped: the counts asserted are the ones it sent. Twice: woken per message
//! (each sensor's own event), and woken once per tick by the tick-complete event (as
//! `sensor_sim` publishes), where the deadline restarts on every message read.

use estimator::runtime::{RunOptions, Runtime};
use robot_ipc::{create_node, IpcSettings, Qos, RingReader, Sender, TickNotifier};
use shared_types::messages::{split_sample, ProcessKind, ProcessState, Sensor, Status};
use shared_types::services as names;
use std::time::{Duration, Instant};

#[test]
fn a_silent_sensor_is_flagged_in_the_status_and_cleared_when_it_returns() {
    silent_actuator("silent", false);
}

#[test]
fn a_silent_sensor_is_flagged_too_when_the_estimator_wakes_per_tick() {
    silent_actuator("silenttick", true);
}

/// `tick_wake`: messages sent quietly, one tick-complete notification per tick.
fn silent_actuator(tag: &str, tick_wake: bool) {
    let dir = system_tests::scratch(tag);
    let sim = dir.join("sim");
    system_tests::simulate(
        &system_tests::scenario_with_duration("case2_postcapture_medium", 20.0, &dir),
        &sim,
    );
    let model = sim.join("model.toml");
    let samples: Vec<_> = shared_types::SampleLogReader::open(&sim.join("samples.csv"), 4)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    let ipc = IpcSettings {
        prefix: system_tests::prefix(tag),
        config_file: None,
    };
    let mut runtime = Runtime::new(RunOptions {
        model,
        ipc: ipc.clone(),
        sensor_deadline: Duration::from_millis(150),
        status_every: 10,
        reliability: Default::default(),
    })
    .unwrap();

    let publisher = std::thread::spawn(move || {
        let node = create_node(&ipc.config().unwrap(), ProcessKind::SensorSim).unwrap();
        let src = ProcessKind::SensorSim;
        let svc = names::sensor_service;
        let r = Sender::new(&node, svc(Sensor::Resolver), Qos::SENSOR, src).unwrap();
        let t = Sender::new(&node, svc(Sensor::Tachometer), Qos::SENSOR, src).unwrap();
        let a = Sender::new(&node, svc(Sensor::Accelerometer), Qos::SENSOR, src).unwrap();
        let b = Sender::new(&node, svc(Sensor::BaseNav), Qos::SENSOR, src).unwrap();
        let act = Sender::new(&node, svc(Sensor::Actuator), Qos::SENSOR, src).unwrap();
        let tick_tx = TickNotifier::new(&node).unwrap();
        let status_tx = Sender::new(&node, names::SIM_STATUS_SERVICE, Qos::STATUS, src).unwrap();
        let mut est_status = RingReader::<Status>::open(
            &node,
            names::ESTIMATOR_STATUS_SERVICE,
            1,
            system_tests::WAIT_CAP,
        )
        .unwrap();
        let wait_for =
            |est_status: &mut RingReader<Status>, what: &str, f: &dyn Fn(&Status) -> bool| {
                let until = Instant::now() + system_tests::WAIT_CAP;
                loop {
                    if let Some((_, s)) = est_status.latest() {
                        if f(&s) {
                            return s;
                        }
                    }
                    assert!(
                        Instant::now() < until,
                        "estimator status never showed {what}"
                    );
                    std::thread::sleep(Duration::from_millis(10));
                }
            };
        wait_for(&mut est_status, "running", &|s| {
            s.state() == Some(ProcessState::Running)
        });
        let latest = |est_status: &mut RingReader<Status>| est_status.latest().map(|(_, s)| s);
        let mut seen = Vec::new();
        // ticks 0..100 whole; then without the actuator until the status shows exactly it
        // silent; then whole again until the flag is clear, and 20 more ticks
        let (mut dropped, mut back_at, mut end_at, mut last) = (0u64, None, None, 0u64);
        for (tick, s) in samples.iter().enumerate() {
            let f = split_sample(s);
            let tick = tick as u64;
            let silent_phase = tick >= 100 && seen.is_empty();
            macro_rules! send {
                ($tx:expr, $m:expr) => {
                    if tick_wake {
                        $tx.send_quiet(tick, s.t, $m).unwrap()
                    } else {
                        $tx.send(tick, s.t, $m).unwrap()
                    }
                };
            }
            send!(r, &f.resolver);
            send!(t, &f.tachometer);
            send!(a, &f.accelerometer);
            send!(b, &f.base_nav);
            if silent_phase {
                dropped += 1;
            } else {
                send!(act, &f.actuator);
            }
            if tick_wake {
                tick_tx.complete().unwrap();
            }
            last = tick;
            std::thread::sleep(Duration::from_millis(5));
            let st = latest(&mut est_status);
            if silent_phase {
                if let Some(st) = st.filter(|s| s.silent_sensors == Sensor::Actuator.bit()) {
                    seen.push(st.silent_sensors);
                    back_at = Some(tick + 1);
                }
            } else if let Some(from) = back_at {
                if st.is_some_and(|s| s.silent_sensors == 0 && s.last() >= Some(from + 10)) {
                    seen.push(0);
                    back_at = None;
                    end_at = Some(tick + 20);
                }
            } else if end_at.is_some_and(|e| tick >= e) {
                break;
            }
        }
        assert_eq!(
            seen.len(),
            2,
            "the log ended first: {seen:?} after {dropped} dropped"
        );
        let mut fin = Status::new(src);
        fin.state = ProcessState::Finished as u8;
        fin.has_tick = 1;
        fin.last_tick = last;
        status_tx.send(fin.last_tick, 0.0, &fin).unwrap();
        (seen, dropped, last + 1)
    });

    let summary = runtime.run(|_| {}).unwrap();
    let (seen, dropped, sent) = publisher.join().unwrap();
    assert_eq!(seen, [Sensor::Actuator.bit(), 0]);
    // how many ticks the 150 ms took depends on the machine; at least one
    assert!(dropped >= 1, "{dropped} ticks without the actuator");
    assert!(summary.deadline_misses >= 1, "{summary:?}");
    assert_eq!(summary.counters.incomplete, dropped, "{summary:?}");
    assert_eq!(summary.counters.complete, sent - dropped, "{summary:?}");
    assert_eq!(summary.counters.gaps, 0);
}
