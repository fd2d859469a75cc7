//! The three real binaries as separate processes over iceoryx2, each test under its own
//! prefix: the paper's capture scenario end to end in lockstep (twice, in parallel, byte-equal
//! and equal to `estimator offline`), replay, a monitor killed mid-run, Ctrl-C shutdown, and a
//! failing process named by the launcher.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use system_tests::{
    bin, config, estimator_run, offline, prefix, read, read_run_record, scenario, scratch,
    sensor_sim_run, signal, simulate, spawn_logged, spawn_plain_monitor, wait_for,
};

fn launcher(out: &Path, prefix: &str) -> Command {
    let mut c = Command::new(bin("launcher"));
    c.arg("--out")
        .arg(out)
        .arg("--iox-prefix")
        .arg(prefix)
        .arg("--plain")
        .stdin(Stdio::null());
    c
}

fn assert_no_resources_left(prefix: &str) {
    let cfg = config(prefix);
    robot_ipc::cleanup::remove_dead_nodes(&cfg).unwrap();
    assert_eq!(
        robot_ipc::cleanup::list_services(&cfg).unwrap(),
        Vec::<String>::new()
    );
    assert_eq!(robot_ipc::cleanup::count_nodes(&cfg).unwrap(), 0);
}

#[test]
fn lockstep_capture_runs_are_byte_identical_and_equal_offline() {
    let dir = scratch("det");
    let sc = scenario("full_capture_medium");
    let outs: Vec<PathBuf> = (0..2).map(|i| dir.join(format!("run{i}"))).collect();
    // two runs at once: per-run prefixes keep them apart
    let mut children: Vec<_> = outs
        .iter()
        .enumerate()
        .map(|(i, out)| {
            launcher(out, &prefix(&format!("det{i}")))
                .arg("--scenario")
                .arg(&sc)
                .arg("--mode")
                .arg("lockstep")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in &mut children {
        let s = wait_for(c, "lockstep run", system_tests::WAIT_CAP);
        assert!(s.success(), "launcher failed: {s}");
    }
    for out in &outs {
        for f in [
            "estimates.csv",
            "samples.csv",
            "model.toml",
            "run_record.postcard",
            "summary.txt",
            "iceoryx2.toml",
            "launch.toml",
            "estimator.log",
            "sensor_sim.log",
            "ground_monitor.log",
            "figure_estimates.png",
            "figure_estimates.svg",
            "figure_errors.png",
            "figure_errors.svg",
        ] {
            assert!(out.join(f).is_file(), "{} missing", out.join(f).display());
        }
        let launch = read(&out.join("launch.toml"));
        assert!(launch.contains("services_left = []"), "{launch}");
        assert!(
            launch.contains("figures = [\"figure_estimates.png\""),
            "{launch}"
        );
    }
    let e0 = read(&outs[0].join("estimates.csv"));
    assert_eq!(
        e0,
        read(&outs[1].join("estimates.csv")),
        "two lockstep runs differ"
    );
    // the published samples are the simulator's; the estimates are the offline core's
    let sim = dir.join("sim");
    simulate(&sc, &sim);
    assert_eq!(
        read(&outs[0].join("samples.csv")),
        read(&sim.join("samples.csv"))
    );
    let off = offline(
        &outs[0].join("model.toml"),
        &outs[0].join("samples.csv"),
        &dir.join("offline.csv"),
    );
    assert_eq!(e0, off, "lockstep estimates differ from estimator offline");
    // 6001 rows + header; the paper's process converges: final errors < 0.2 %
    assert_eq!(e0.lines().count(), 6002);
    let (names, est) = system_tests::last_row(&outs[0].join("estimates.csv"));
    let (tnames, truth) = system_tests::last_row(&sim.join("truth.csv"));
    for (j, name) in names.iter().enumerate().skip(1) {
        let k = tnames.iter().position(|n| n == name).unwrap();
        let err = (est[j] - truth[k]) / truth[k];
        assert!(
            err.abs() < 2e-3,
            "{name}: {est:?} vs {truth:?}",
            est = est[j],
            truth = truth[k]
        );
    }
    let summary = read(&outs[0].join("summary.txt"));
    assert!(summary.contains("capture at t = 30"), "{summary}");

    // the run record streamed by the monitor holds every estimate of estimates.csv, with truth
    let rec = read_run_record(&outs[0].join("run_record.postcard"));
    let csv = shared_types::EstimatesTable::load(&outs[0].join("estimates.csv")).unwrap();
    assert_eq!(rec.names, csv.names);
    assert_eq!(rec.rows.len(), 6001);
    assert_eq!((rec.gaps.len(), rec.torn_tail_bytes), (0, 0));
    let totals = rec
        .totals
        .as_ref()
        .expect("a finished monitor writes the end frame");
    assert_eq!((totals.rows, totals.monitor_gaps), (6001, 0));
    // the gripper closes at t = 30 s; the capture is where it has held for the default 3
    // samples (t = 30.02 s)
    let tc = totals.capture_t.expect("a capture");
    assert!((tc - 30.02).abs() < 1e-9, "capture at {tc}");
    let no_truth: Vec<u64> = rec
        .rows
        .iter()
        .filter(|r| r.truth.is_none())
        .map(|r| r.tick)
        .collect();
    assert!(
        no_truth.is_empty(),
        "{} rows without truth: {no_truth:?}",
        no_truth.len()
    );
    for (i, (r, (t, v))) in rec.rows.iter().zip(csv.t.iter().zip(&csv.rows)).enumerate() {
        assert_eq!((r.tick, r.t, &r.values), (i as u64, *t, v), "row {i}");
    }
}

#[test]
fn replaying_a_recorded_log_gives_the_offline_result() {
    let dir = scratch("replay");
    let sim = dir.join("sim");
    simulate(&scenario("case2_postcapture_medium"), &sim);
    let out = dir.join("run");
    let p = prefix("replay");
    let o = launcher(&out, &p)
        .arg("--replay")
        .arg(sim.join("samples.csv"))
        .arg("--model")
        .arg(sim.join("model.toml"))
        .arg("--mode")
        .arg("lockstep")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        read(&out.join("samples.csv")),
        read(&sim.join("samples.csv"))
    );
    assert_eq!(read(&out.join("model.toml")), read(&sim.join("model.toml")));
    let off = offline(
        &sim.join("model.toml"),
        &sim.join("samples.csv"),
        &dir.join("offline.csv"),
    );
    assert_eq!(read(&out.join("estimates.csv")), off);
    assert_no_resources_left(&p);
}

/// Spawns the three processes by hand (the launcher would stop all when one dies).
fn spawn_three(
    dir: &Path,
    p: &str,
    model: &Path,
    scenario: &Path,
    sim_args: &[&str],
) -> [std::process::Child; 3] {
    let monitor = spawn_plain_monitor(dir, p);
    let estimator = spawn_logged(&mut estimator_run(p, model), dir, "estimator");
    let sim = spawn_logged(
        sensor_sim_run(p, scenario).args(sim_args),
        dir,
        "sensor_sim",
    );
    [monitor, estimator, sim]
}

/// Waits (up to `WAIT_CAP`) until the run record a running monitor streams to `path` holds at
/// least `rows` rows (it is flushed every 250 ms).
fn wait_for_record_rows(path: &Path, rows: usize) {
    let until = std::time::Instant::now() + system_tests::WAIT_CAP;
    loop {
        let n = std::fs::File::open(path)
            .ok()
            .and_then(|f| ground_monitor::record::read_record(std::io::BufReader::new(f)).ok())
            .map_or(0, |r| r.rows.len());
        if n >= rows {
            return;
        }
        assert!(
            std::time::Instant::now() < until,
            "{}: {n} rows, waited for {rows}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn monitor_killed(
    tag: &str,
    sc: Option<(&str, f64)>,
    sim_args: &[&str],
    kill_after: Duration,
) -> PathBuf {
    let dir = scratch(tag);
    let sim = dir.join("sim");
    let (sc, ticks) = match sc {
        None => (scenario("case2_postcapture_medium"), 1001),
        Some((name, duration)) => (
            system_tests::scenario_with_duration(name, duration, &dir),
            (duration * 100.0) as u64 + 1,
        ),
    };
    simulate(&sc, &sim);
    let p = prefix(tag);
    let [mut monitor, mut estimator, mut simp] =
        spawn_three(&dir, &p, &sim.join("model.toml"), &sc, sim_args);
    // from when the run has begun (the monitor has an estimate, so the simulator saw it up):
    // a monitor stopped before the simulator subscribed to its status would never be waited
    // for, and the simulator would time out at start-up; and from when its record on disk
    // holds a row, so the record of the killed monitor has rows however the machine schedules
    wait_for_record_rows(&dir.join("monitor").join("run_record.postcard"), 1);
    std::thread::sleep(kill_after);
    // first stopped (a hung console), then killed
    signal(&monitor, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    signal(&monitor, libc::SIGKILL);
    let _ = monitor.wait();
    let s = wait_for(&mut simp, "sensor_sim", system_tests::WAIT_CAP);
    assert!(s.success(), "sensor_sim: {s}");
    let s = wait_for(&mut estimator, "estimator", system_tests::WAIT_CAP);
    assert!(s.success(), "estimator: {s}");
    let log = read(&dir.join("estimator.log"));
    assert!(
        log.contains(&format!(
            "{ticks} ticks processed, 0 incomplete, 0 duplicates, 0 gaps, 0 invalid"
        )),
        "{log}"
    );
    // the killed monitor's node is cleaned up (by the survivors or here): nothing remains
    assert_no_resources_left(&p);
    // its run record holds every estimate up to its last flush, in order, and no end frame
    let rec = read_run_record(&dir.join("monitor").join("run_record.postcard"));
    assert!(rec.totals.is_none(), "a killed monitor wrote an end frame");
    assert!(
        !rec.rows.is_empty(),
        "the killed monitor's record has no rows"
    );
    for (i, r) in rec.rows.iter().enumerate() {
        assert_eq!(r.tick, i as u64, "record row {i}");
    }
    dir
}

#[test]
fn a_monitor_killed_mid_run_does_not_stop_the_estimator_realtime() {
    // 1001 ticks at 200 Hz: 5 s; the monitor dies after 1.5 s
    monitor_killed(
        "killrt",
        None,
        &["--mode", "realtime", "--rate", "200"],
        Duration::from_millis(1500),
    );
}

#[test]
fn a_monitor_killed_mid_run_is_dropped_from_the_lockstep_acks() {
    // the simulator waits for the monitor's acks, stops waiting once it is silent (2 s)
    // 600 s simulated (60 001 ticks): the run is still going when the monitor stops
    let dir = monitor_killed(
        "killls",
        Some(("case2_postcapture_medium", 600.0)),
        &["--mode", "lockstep", "--ack-monitor"],
        Duration::from_millis(300),
    );
    let log = read(&dir.join("sensor_sim.log"));
    assert!(log.contains("ground monitor silent"), "{log}");
}

#[test]
fn ctrl_c_stops_every_process_and_leaves_no_services() {
    let dir = scratch("sigint");
    let out = dir.join("run");
    let p = prefix("sigint");
    let mut child = launcher(&out, &p)
        .arg("--scenario")
        .arg(scenario("full_capture_medium"))
        .arg("--mode")
        .arg("realtime")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // interrupted once the monitor has recorded more than 50 estimates (0.5 s of the 60 s run)
    wait_for_record_rows(&out.join("run_record.postcard"), 51);
    signal(&child, libc::SIGINT);
    let status = wait_for(&mut child, "launcher after SIGINT", system_tests::WAIT_CAP);
    assert_eq!(status.code(), Some(130), "{status}");
    let launch = read(&out.join("launch.toml"));
    assert!(launch.contains("interrupted = true"), "{launch}");
    assert!(launch.contains("services_left = []"), "{launch}");
    // the monitor wrote what it had received
    let rows = std::fs::read_to_string(out.join("estimates.csv"))
        .unwrap()
        .lines()
        .count();
    assert!(rows > 50 && rows < 6002, "{rows} rows");
    assert_no_resources_left(&p);
}

#[test]
fn a_failing_process_is_named_and_stops_the_run() {
    let dir = scratch("fail");
    let sim = dir.join("sim");
    simulate(
        &system_tests::scenario_with_duration("case2_postcapture_medium", 1.0, &dir),
        &sim,
    );
    // (a missing replay log no longer gets this far: the launcher refuses it before starting)
    let bins = system_tests::bin_dir_with_sensor_sim(
        &dir,
        "echo \"sensor_sim: error: injected failure\" >&2; exit 3",
    );
    let p = prefix("fail");
    let o = launcher(&dir.join("run"), &p)
        .arg("--bin-dir")
        .arg(&bins)
        .arg("--replay")
        .arg(sim.join("samples.csv"))
        .arg("--model")
        .arg(sim.join("model.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("sensor_sim failed (exit status 3: sensor_sim: error: injected failure)"),
        "{err}"
    );
    let log = read(&dir.join("run/sensor_sim.log"));
    assert!(log.contains("injected failure"), "{log}");
    let launch = read(&dir.join("run/launch.toml"));
    assert!(launch.contains("state = \"failed\""), "{launch}");
    assert!(
        launch.contains("sensor_sim_error = \"sensor_sim: error: injected failure\""),
        "{launch}"
    );
    // nothing to draw: recorded, and the run's status (1) stands
    assert!(launch.contains("figures_error = "), "{launch}");
    assert_no_resources_left(&p);
}
