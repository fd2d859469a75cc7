//! The estimator's flight loop allocates nothing after start-up: counted by a global allocator
//! on the loop's thread over thousands of ticks that arrive through real iceoryx2 services
//! (shared memory + event listeners), published by the simulator's publisher on another thread,
//! in lockstep (11 001 ticks) and in realtime (5 001 ticks paced at 500 Hz: the deadline and
//! wait-timeout paths), both with poisoned, duplicate and out-of-order messages, samples the
//! core refuses (beyond `[estimator.sensor_range]`, from tick 601 on, the first 20 formatted
//! with their reason), checkpoints, and a monitor that connects to the estimator's rings,
//! disconnects and reconnects three times while the allocations are counted; and the spatial
//! loop (`Runtime::new_spatial`) over 3 001 ticks with faults and a capture.

use estimator::runtime::{CheckpointOptions, ReliabilityOptions, RunOptions, Runtime};
use robot_ipc::{create_node, IpcSettings, RingReader};
use sensor_sim::faults::FaultPlan;
use sensor_sim::publisher::{Mode, PublishOptions, SamplePublisher};
use sensor_sim::schedule::OverrunPolicy;
use sensor_sim::{Scenario, Simulator};
use shared_types::messages::{Estimates, ProcessKind, Status};
use shared_types::services as names;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Ticks after which counting starts: start-up includes connecting to every publisher, and
/// iceoryx2 maps a publisher's data segment (allocating) on the first message received from
/// it; the simulator's status publisher first speaks at tick 99.
const WARM_UP: u64 = 200;

struct Counted {
    summary: estimator::runtime::RunSummary,
    published: u64,
    counted_ticks: u64,
    allocations: u64,
    /// estimates the monitor received in each of its connections
    monitor_received: Vec<u64>,
}

/// The monitor's k-th connection (k = 0, 1, 2) spans ticks `connect_tick(k)` to
/// `connect_tick(k) + MONITOR_TICKS`: the loop waits at those two ticks (in `on_tick`, on its
/// own thread, allocation-free) until the monitor is connected / gone, so every connection
/// and disconnection happens while the loop runs and counts, however the machine schedules.
const MONITOR_TICKS: u64 = 300;

fn connect_tick(k: u64) -> u64 {
    // not a multiple of the fault plan's 100 or 250: these ticks complete and reach `on_tick`
    1_000 * (k + 1) + 37
}

/// A ground monitor that connects to the estimator's rings (a node of its own), reads, drops
/// node and ports, and comes back: three times. `phase` is 2k + 1 while connected the k-th
/// time, 2k + 2 after it left. Returns the estimates received per connection.
fn monitor(
    ipc: IpcSettings,
    progress: Arc<AtomicU64>,
    phase: Arc<AtomicU64>,
    done: Arc<AtomicBool>,
) -> Vec<u64> {
    let cfg = ipc.config().unwrap();
    let wait_until = |tick: u64| {
        while progress.load(Ordering::SeqCst) < tick && !done.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    let mut received = Vec::new();
    for k in 0..3 {
        // connect a little before the loop waits for it, so it usually need not
        wait_until(connect_tick(k) - 100);
        let node = create_node(&cfg, ProcessKind::GroundMonitor).unwrap();
        let open = system_tests::WAIT_CAP;
        let mut est = RingReader::<Estimates>::open(
            &node,
            names::ESTIMATES_SERVICE,
            names::ESTIMATES_BUFFER,
            open,
        )
        .unwrap();
        let mut status =
            RingReader::<Status>::open(&node, names::ESTIMATOR_STATUS_SERVICE, 1, open).unwrap();
        phase.store(2 * k + 1, Ordering::SeqCst);
        let leave = connect_tick(k) + MONITOR_TICKS - 50;
        let mut n = 0;
        loop {
            let last_round =
                progress.load(Ordering::SeqCst) >= leave || done.load(Ordering::SeqCst);
            est.drain_events().unwrap();
            while est.take_next().is_some() {
                n += 1;
            }
            status.latest();
            if last_round {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        received.push(n);
        drop((est, status, node));
        phase.store(2 * k + 2, Ordering::SeqCst);
    }
    received
}

/// In the loop's `on_tick`: holds the loop at the monitor's connect and leave ticks until the
/// monitor has done so.
fn hold_for_monitor(tick: u64, phase: &AtomicU64) {
    for k in 0..3 {
        let need = if tick == connect_tick(k) {
            2 * k + 1
        } else if tick == connect_tick(k) + MONITOR_TICKS {
            2 * k + 2
        } else {
            continue;
        };
        while phase.load(Ordering::SeqCst) < need {
            std::thread::yield_now();
        }
    }
}

/// The paper's capture scenario stretched to `seconds` (capture at 30 s) through the real
/// services in `mode`, publication paced at `rate_hz`; allocations counted after [`WARM_UP`].
fn run_counted(tag: &str, seconds: f64, mode: Mode, rate_hz: f64) -> Counted {
    let dir = system_tests::scratch(tag);
    let scenario = system_tests::scenario_with_duration("full_capture_medium", seconds, &dir);
    let s = Scenario::load(&scenario).unwrap();
    let model = dir.join("model.toml");
    // |dq1| exceeds 0.06 rad/s from t = 6.01 s (tick 601) on, in most later ticks: the
    // core refuses them (StepError::OutOfRange), the first 20 kept with their reason
    let mut prior = s.prior_model();
    prior.estimator.sensor_range.joint_rate = Some(0.06);
    std::fs::write(&model, prior.to_toml()).unwrap();
    let ipc = IpcSettings {
        prefix: system_tests::prefix(tag),
        config_file: None,
    };
    let ipc_monitor = ipc.clone();

    let mut runtime = Runtime::new(RunOptions {
        model,
        ipc: ipc.clone(),
        sensor_deadline: Duration::from_millis(500),
        status_every: 100,
        // checkpoints every 500 ticks are written from the loop, allocation-free too
        reliability: ReliabilityOptions {
            checkpoint: Some(CheckpointOptions {
                path: dir.join("estimator.ckpt"),
                every: 500,
            }),
            ..Default::default()
        },
    })
    .unwrap();

    let publisher = std::thread::spawn(move || {
        let mut sim = Simulator::new(&s).unwrap();
        let opts = PublishOptions {
            ipc,
            mode,
            rate_hz,
            overrun_tolerance: Duration::from_millis(1),
            overrun_policy: OverrunPolicy::CatchUp,
            ack_monitor: false,
            samples_out: None,
            startup_timeout: system_tests::WAIT_CAP,
            // one tick in 100 carries a poisoned value: refusing it must not allocate either
            faults: FaultPlan {
                poison_every: Some(100),
                repeat_every: Some(250),
            },
        };
        let mut p = SamplePublisher::new(opts, s.robot.n_links(), sim.with_gripper()).unwrap();
        p.wait_for_consumers().unwrap();
        let mut tick = 0;
        while let Some(out) = sim.next_output().unwrap() {
            p.publish(tick, &out.sample, Some(&out.truth)).unwrap();
            tick += 1;
        }
        p.finish(None).unwrap();
        tick
    });

    let progress = Arc::new(AtomicU64::new(0));
    let phase = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let monitor = {
        let (ipc, progress, phase, done) = (
            ipc_monitor,
            Arc::clone(&progress),
            Arc::clone(&phase),
            Arc::clone(&done),
        );
        std::thread::spawn(move || monitor(ipc, progress, phase, done))
    };

    let mut counted_ticks = 0u64;
    let summary = runtime
        .run(|tick| {
            counting_alloc::note_tick(tick);
            progress.store(tick, Ordering::SeqCst);
            hold_for_monitor(tick, &phase);
            if tick == WARM_UP {
                counting_alloc::start_counting();
            }
            if tick > WARM_UP {
                counted_ticks += 1;
            }
        })
        .unwrap();
    counting_alloc::stop_counting();
    done.store(true, Ordering::SeqCst);
    let published = publisher.join().unwrap();
    let monitor_received = monitor.join().unwrap();

    let allocations = counting_alloc::allocations();
    eprintln!(
        "{tag}: {counted_ticks} ticks counted, {allocations} heap allocations in the estimator \
         loop; {:?}",
        summary.counters
    );
    eprintln!(
        "{tag}: {} samples refused by the core, monitor received {monitor_received:?}",
        summary.rejected
    );
    Counted {
        summary,
        published,
        counted_ticks,
        allocations,
        monitor_received,
    }
}

#[test]
fn estimator_loop_allocates_nothing_over_10k_ticks_through_iceoryx2() {
    // 11 001 ticks
    let c = run_counted("alloc", 110.0, Mode::Lockstep, 100.0);
    let summary = &c.summary;
    assert_eq!(c.published, 11_001);
    // 110 poisoned ticks refused (incomplete), 44 duplicates and 44 out-of-order messages
    assert_eq!(summary.counters.complete, 11_001 - 110);
    assert_eq!(summary.counters.incomplete, 110);
    assert_eq!(summary.counters.invalid, 110);
    assert_eq!(summary.counters.gaps, 0);
    assert_eq!(summary.counters.duplicates, 44);
    assert_eq!(summary.counters.out_of_order, 44);
    // every 500th processed tick is handed to the writer thread; one still being written
    // when the next is due (a loaded disk) is skipped, never waited for
    let k = summary.checkpoints;
    assert_eq!(k.written + k.skipped, (11_001 - 110) / 500, "{k:?}");
    assert!(k.written >= 1 && k.failures == 0, "{k:?}");
    assert!(c.counted_ticks >= 10_000, "{}", c.counted_ticks);
    // the core refused samples beyond the sensor range (measured 7 094 of 10 891)
    assert!(summary.rejected > 1_000, "{}", summary.rejected);
    // the monitor connected three times and was served each time
    assert_eq!(c.monitor_received.len(), 3, "{:?}", c.monitor_received);
    assert!(
        c.monitor_received.iter().all(|n| *n > 0),
        "{:?}",
        c.monitor_received
    );
    assert_eq!(c.allocations, 0, "the estimator loop allocated");
}

#[test]
fn realtime_estimator_loop_allocates_nothing_either() {
    // 5 001 ticks paced at 500 Hz (10 s): the loop waits on its wait set with deadlines
    let c = run_counted("allocrt", 50.0, Mode::Realtime, 500.0);
    assert_eq!(c.published, 5_001);
    // realtime: a loop the machine does not schedule for longer than its queues hold (128
    // messages, 256 ms at 500 Hz) loses the oldest (counted as gaps or incomplete), and a lost
    // message may be a poisoned one, so the counts are bounds here (exact in lockstep): they
    // fail only if the loop lost a tenth of the run, i.e. was not scheduled for more than a
    // second in all
    let k = &c.summary.counters;
    assert!((1..=50).contains(&k.invalid), "{k:?}");
    assert!(k.complete >= 4_500 - 50, "{k:?}");
    assert!(c.counted_ticks >= 4_000, "{}", c.counted_ticks);
    assert!(c.summary.rejected > 0, "{}", c.summary.rejected);
    assert_eq!(c.monitor_received.len(), 3, "{:?}", c.monitor_received);
    assert_eq!(c.allocations, 0, "the realtime estimator loop allocated");
}

/// The spatial flight loop (the small spatial scenario stretched to 30 s: 3 001 ticks, capture
/// at 4 s) through the real services in lockstep, with poisoned, duplicate and out-of-order
/// messages and checkpoints every 100 ticks: nothing allocated after [`WARM_UP`], the capture
/// and the checkpoints included.
#[test]
fn spatial_estimator_loop_allocates_nothing_through_iceoryx2() {
    use sensor_sim::publisher::spatial_truth;
    use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
    let tag = "allocsp";
    let dir = system_tests::scratch(tag);
    let text = std::fs::read_to_string(system_tests::scenario("spatial/small")).unwrap();
    let scenario = dir.join("small_30s.toml");
    std::fs::write(&scenario, text.replace("duration = 8.0", "duration = 30.0")).unwrap();
    let s = SpatialScenario::load(&scenario).unwrap();
    let model = dir.join("model.toml");
    std::fs::write(&model, s.prior_model.to_toml()).unwrap();
    let ipc = IpcSettings {
        prefix: system_tests::prefix(tag),
        config_file: None,
    };
    let mut runtime = Runtime::new_spatial(RunOptions {
        model,
        ipc: ipc.clone(),
        sensor_deadline: Duration::from_millis(500),
        status_every: 100,
        reliability: ReliabilityOptions {
            checkpoint: Some(CheckpointOptions {
                path: dir.join("estimator.ckpt"),
                every: 100,
            }),
            ..Default::default()
        },
    })
    .unwrap();
    assert_eq!(runtime.info().n_params, 10);
    let publisher = std::thread::spawn(move || {
        let opts = PublishOptions {
            ipc,
            mode: Mode::Lockstep,
            rate_hz: 100.0,
            overrun_tolerance: Duration::from_millis(1),
            overrun_policy: OverrunPolicy::CatchUp,
            ack_monitor: false,
            samples_out: None,
            startup_timeout: system_tests::WAIT_CAP,
            faults: FaultPlan {
                poison_every: Some(100),
                repeat_every: Some(250),
            },
        };
        let mut p = SamplePublisher::new_spatial(opts, s.robot.n_links(), true).unwrap();
        p.wait_for_consumers().unwrap();
        let mut tick = 0;
        for out in SpatialSimulator::new(&s) {
            let truth = spatial_truth(&out.params, out.truth.gripper);
            p.publish_spatial(tick, &out.sample, Some(&truth)).unwrap();
            tick += 1;
        }
        p.finish(None).unwrap();
        tick
    });
    let mut counted_ticks = 0u64;
    let summary = runtime
        .run(|tick| {
            counting_alloc::note_tick(tick);
            if tick == WARM_UP {
                counting_alloc::start_counting();
            }
            if tick > WARM_UP {
                counted_ticks += 1;
            }
        })
        .unwrap();
    counting_alloc::stop_counting();
    let published = publisher.join().unwrap();
    let allocations = counting_alloc::allocations();
    eprintln!(
        "{tag}: {counted_ticks} ticks counted, {allocations} heap allocations; {:?}",
        summary.counters
    );
    assert_eq!(published, 3_001);
    let k = &summary.counters;
    assert_eq!((k.complete, k.incomplete, k.invalid), (3_001 - 30, 30, 30));
    assert_eq!((k.duplicates, k.out_of_order, k.gaps), (12, 12, 0));
    assert_eq!(summary.rejected, 0);
    assert!(counted_ticks >= 2_700, "{counted_ticks}");
    // one checkpoint per 100 processed ticks: written, or skipped while the writer was busy
    let c = summary.checkpoints;
    assert_eq!((c.written + c.skipped, c.failures), (29, 0), "{c:?}");
    assert_eq!(summary.gripper_glitches, 0);
    assert_eq!(allocations, 0, "the spatial estimator loop allocated");
}
