//! A sensor that goes silent is reported in the estimator's status (deadline on its wait set
//! attachment) instead of the loop stalling silently; when it comes back the flag clears, and
//! the ticks it missed are counted as incomplete.

use estimator::runtime::{RunOptions, Runtime};
use robot_ipc::{create_node, IpcSettings, Qos, RingReader, Sender};
use shared_types::messages::{split_sample, ProcessKind, ProcessState, Sensor, Status};
use shared_types::services as names;
use std::time::{Duration, Instant};

#[test]
fn a_silent_sensor_is_flagged_in_the_status_and_cleared_when_it_returns() {
    let dir = system_tests::scratch("silent");
    let sim = dir.join("sim");
    system_tests::simulate(
        &system_tests::scenario_with_duration("case2_postcapture_medium", 3.0, &dir),
        &sim,
    );
    let model = sim.join("model.toml");
    let samples: Vec<_> = shared_types::SampleLogReader::open(&sim.join("samples.csv"), 4)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    let ipc = IpcSettings {
        prefix: system_tests::prefix("silent"),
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
        let status_tx = Sender::new(&node, names::SIM_STATUS_SERVICE, Qos::STATUS, src).unwrap();
        let mut est_status = RingReader::<Status>::open(
            &node,
            names::ESTIMATOR_STATUS_SERVICE,
            1,
            Duration::from_secs(10),
        )
        .unwrap();
        let wait_for =
            |est_status: &mut RingReader<Status>, what: &str, f: &dyn Fn(&Status) -> bool| {
                let until = Instant::now() + Duration::from_secs(10);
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
        let mut seen = Vec::new();
        for (tick, s) in samples.iter().enumerate() {
            let f = split_sample(s);
            let tick = tick as u64;
            r.send(tick, s.t, &f.resolver).unwrap();
            t.send(tick, s.t, &f.tachometer).unwrap();
            a.send(tick, s.t, &f.accelerometer).unwrap();
            b.send(tick, s.t, &f.base_nav).unwrap();
            // the actuator telemetry drops out for ticks 100..150 (0.5 s)
            if !(100..150).contains(&tick) {
                act.send(tick, s.t, &f.actuator).unwrap();
            }
            std::thread::sleep(Duration::from_millis(5));
            if tick == 149 {
                let st = wait_for(&mut est_status, "the silent actuator", &|s| {
                    s.silent_sensors & Sensor::Actuator.bit() != 0
                });
                seen.push(st.silent_sensors);
            }
            if tick == 170 {
                let st = wait_for(&mut est_status, "the actuator back", &|s| {
                    s.silent_sensors == 0 && s.last() >= Some(160)
                });
                seen.push(st.silent_sensors);
            }
        }
        let mut fin = Status::new(src);
        fin.state = ProcessState::Finished as u8;
        fin.has_tick = 1;
        fin.last_tick = samples.len() as u64 - 1;
        status_tx.send(fin.last_tick, 0.0, &fin).unwrap();
        seen
    });

    let summary = runtime.run(|_| {}).unwrap();
    let seen = publisher.join().unwrap();
    assert_eq!(seen, [Sensor::Actuator.bit(), 0]);
    assert!(summary.deadline_misses >= 1, "{summary:?}");
    assert_eq!(summary.counters.incomplete, 50, "{summary:?}");
    assert_eq!(summary.counters.complete, 301 - 50, "{summary:?}");
    assert_eq!(summary.counters.gaps, 0);
}
