//! Process faults under supervision, with the real binaries: the estimator SIGKILLed mid-run
//! (restarted by the launcher, resumes from its checkpoint, the simulator resends what it
//! lost), the simulator SIGKILLed (the estimator reports silent sensors and goes on with a
//! replay of the remainder), the monitor SIGSTOPped for 10 s, and stale iceoryx2 resources
//! of three SIGKILLed processes cleaned before the next run under the same prefix, a resumed
//! estimator whose source cannot resend, and messages older than the maximum age.

use robot_ipc::{Qos, Receiver};
use shared_types::messages::{Resolver, Sensor};
use shared_types::services as names;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{
    bin, config, csv_line, estimator_run, kill_and_resume, log_with_rows, offline, prefix, read,
    read_run_record, replay_from, scenario_with_duration, scratch, sensor_sim_replay,
    sensor_sim_run, signal, simulate, simulated, spawn_logged, spawn_plain_monitor, status_reader,
    wait_for, wait_run_ok, wait_status, WAIT_CAP,
};

/// `case2_postcapture_medium` cut to `seconds`, simulated into `dir/sim`: (model, samples).
fn case2(dir: &Path, seconds: f64) -> (PathBuf, PathBuf) {
    simulated(
        &scenario_with_duration("case2_postcapture_medium", seconds, dir),
        dir,
    )
}

/// Pid of the launcher's child process named `name` (from /proc), waiting up to `WAIT_CAP`.
fn child_pid(parent: u32, name: &str) -> i32 {
    let until = Instant::now() + WAIT_CAP;
    loop {
        let children = std::fs::read_dir(format!("/proc/{parent}/task"))
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|t| std::fs::read_to_string(t.path().join("children")).ok())
            .flat_map(|s| {
                s.split_whitespace()
                    .filter_map(|p| p.parse::<i32>().ok())
                    .collect::<Vec<_>>()
            });
        for pid in children {
            let comm = std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default();
            if comm.trim() == name {
                return pid;
            }
        }
        assert!(Instant::now() < until, "no child {name} of {parent}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `launcher --plain` of `sc` in `out` under `p`, in `mode`, with `extra` options.
fn launcher(out: &Path, p: &str, sc: &Path, mode: &str, extra: &[&str]) -> Child {
    Command::new(bin("launcher"))
        .arg("--out")
        .arg(out)
        .args(["--iox-prefix", p, "--plain", "--mode", mode])
        .args(extra)
        .arg("--scenario")
        .arg(sc)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Kills the estimator once it has written `ckpt` and `extra` more has passed.
fn kill_estimator_after_checkpoint(launcher: &Child, ckpt: &Path, extra: Duration) {
    let pid = child_pid(launcher.id(), "estimator");
    let until = Instant::now() + WAIT_CAP;
    while !ckpt.is_file() {
        assert!(Instant::now() < until, "no checkpoint written");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(extra);
    // SAFETY: kill(2) on the pid of the launcher's estimator child, found above.
    unsafe { libc::kill(pid, libc::SIGKILL) };
}

/// What a run under the launcher with its estimator restarted once left in `out`.
struct Restarted {
    /// The estimator's log (both instances: it is appended).
    elog: String,
    /// The simulator's log.
    slog: String,
}

/// The launcher's run of `sc` in `out` under `p` (`mode`, `extra` options), its estimator
/// SIGKILLed `after` its first checkpoint: the launcher ends with 0 within `timeout`, restarted
/// the estimator once and left no service; the estimator resumed from its checkpoint, and the
/// simulator logged the restart.
fn restarted_run(
    out: &Path,
    p: &str,
    sc: &Path,
    (mode, extra): (&str, &[&str]),
    after: Duration,
    timeout: Duration,
) -> Restarted {
    let mut l = launcher(out, p, sc, mode, extra);
    kill_estimator_after_checkpoint(&l, &out.join("estimator.ckpt"), after);
    let s = wait_for(&mut l, "launcher", timeout);
    let mut err = String::new();
    use std::io::Read;
    l.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(s.success(), "launcher: {s}\n{err}");
    let launch = read(&out.join("launch.toml"));
    assert!(launch.contains("estimator_restarts = 1"), "{launch}");
    assert!(launch.contains("services_left = []"), "{launch}");
    let elog = read(&out.join("estimator.log"));
    assert!(elog.contains("resumed from checkpoint at tick"), "{elog}");
    let slog = read(&out.join("sensor_sim.log"));
    assert!(slog.contains("estimator restarted"), "{slog}");
    eprintln!("{launch}");
    Restarted { elog, slog }
}

/// `case2_postcapture_medium` cut to `duration` under the launcher in `mode` (scratch and
/// prefix `tag`), its estimator restarted as [`restarted_run`] says: (out, summary.txt).
fn restarted_case2(tag: &str, mode: &str, duration: f64, after: Duration) -> (PathBuf, String) {
    let dir = scratch(tag);
    let sc = scenario_with_duration("case2_postcapture_medium", duration, &dir);
    let out = dir.join("run");
    restarted_run(&out, &prefix(tag), &sc, (mode, &[]), after, WAIT_CAP);
    let summary = read(&out.join("summary.txt"));
    (out, summary)
}

/// Nothing lost in a restarted lockstep run in `out`: the resumed estimator re-processed from
/// its checkpoint what the simulator sent again, so the monitor's `rows` lines (header
/// included) are byte-identical to offline, and the summary says so.
fn assert_lossless(out: &Path, rows: usize) {
    let off = offline(
        &out.join("model.toml"),
        &out.join("samples.csv"),
        &out.join("offline.csv"),
    );
    let live = read(&out.join("estimates.csv"));
    assert_eq!(live.lines().count(), rows);
    assert!(live == off, "estimates differ from offline after a restart");
    let summary = read(&out.join("summary.txt"));
    assert!(
        summary.contains("estimator resumed from a checkpoint at ticks"),
        "{summary}"
    );
    assert!(summary.contains(" 0 missing (monitor)"), "{summary}");
}

#[test]
fn a_killed_estimator_is_restarted_and_resumes_losslessly_in_lockstep() {
    // 600 s simulated (60 001 ticks): still running when the estimator is killed
    let (out, _) = restarted_case2("rs_ls", "lockstep", 600.0, Duration::from_millis(200));
    assert_lossless(&out, 60_002);
}

#[test]
fn a_killed_estimator_is_restarted_in_realtime_and_the_gap_is_listed() {
    // 8 s at 100 Hz; killed about 1 s in
    let (out, summary) = restarted_case2("rs_rt", "realtime", 8.0, Duration::from_millis(500));
    let off = offline(
        &out.join("model.toml"),
        &out.join("samples.csv"),
        &out.join("offline.csv"),
    );
    // every row the monitor has is the offline row of that tick (same state, same samples)
    let off_rows: std::collections::HashSet<&str> = off.lines().collect();
    let live = read(&out.join("estimates.csv"));
    for row in live.lines() {
        assert!(off_rows.contains(row), "row not in offline: {row}");
    }
    let missing = 801 - (live.lines().count() - 1);
    eprintln!("realtime restart: {missing} ticks missing at the monitor\n{summary}");
    if missing > 0 {
        assert!(summary.contains("missing ticks"), "{summary}");
    }
}

/// The number after `before` in `text` (up to the next character that is not a digit).
fn number_after(text: &str, before: &str) -> u64 {
    text.split(before)
        .nth(1)
        .map(|r| {
            r.chars()
                .take_while(char::is_ascii_digit)
                .collect::<String>()
        })
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no number after {before:?} in:\n{text}"))
}

/// A spatial run (the small spatial scenario stretched to 60 s: 6 001 ticks, capture at 4 s,
/// RLS) in lockstep under the launcher, checkpointing every 50 ticks; the estimator SIGKILLed
/// after its first checkpoint. The launcher restarts it, it resumes from its checkpoint of
/// tick C, the simulator sends ticks C+1 ..= its last published again (all still retained),
/// and the run ends with estimates byte-identical to `estimator offline` on the whole log (the
/// uninterrupted run): the resumed instance processed exactly the ticks after C, none lost,
/// none twice.
#[test]
fn a_killed_spatial_estimator_is_restarted_and_resumes_losslessly_in_lockstep() {
    let dir = scratch("rs_sp");
    let text = read(&system_tests::scenario("spatial/small"));
    assert!(text.contains("duration = 8.0"), "{text}");
    let sc = dir.join("small_60s.toml");
    std::fs::write(&sc, text.replace("duration = 8.0", "duration = 60.0")).unwrap();
    let out = dir.join("run");
    let Restarted { elog, slog } = restarted_run(
        &out,
        &prefix("rs_sp"),
        &sc,
        ("lockstep", &["--no-figures", "--checkpoint-every", "50"]),
        Duration::from_millis(200),
        Duration::from_secs(1800),
    );
    let c = number_after(&elog, "resumed from checkpoint at tick ");
    assert!((c + 1) % 50 == 0 && c < 6000, "checkpoint tick {c}\n{elog}");
    // the second instance's end line (the log is appended): the ticks after C, each once
    let end = elog
        .rsplit("estimator: ")
        .find(|l| l.contains(" ticks processed, "))
        .unwrap_or_else(|| panic!("no end line:\n{elog}"));
    assert!(
        end.starts_with(&format!("{} ticks processed, 0 incomplete, ", 6000 - c)),
        "{end}"
    );
    assert!(end.contains(" 0 gaps, 0 invalid"), "{end}");
    // the simulator's resend: from C + 1, everything still retained
    let resend = format!(
        "estimator restarted, resumed after tick {c}: sent ticks {}..=",
        c + 1
    );
    let last = number_after(&slog, &resend);
    assert!(
        slog.contains(&format!(
            "{resend}{last} again ({} sent, 0 no longer retained)",
            last - c
        )),
        "{slog}"
    );
    assert_lossless(&out, 6_002);
}

#[test]
fn a_killed_sensor_sim_is_reported_silent_and_a_replay_of_the_remainder_resumes() {
    let dir = scratch("simkill");
    // 1201 ticks, 6 s at 200 Hz: the first simulator is killed after tick 200, whenever this
    // thread gets to it, long before the end
    let (model, samples) = case2(&dir, 12.0);
    let p = prefix("simkill");
    let mon_dir = dir.join("monitor");
    let mut monitor = spawn_plain_monitor(&dir, &p);
    let mut estimator = spawn_logged(
        estimator_run(&p, &model).args(["--sensor-deadline-ms", "200"]),
        &dir,
        "estimator",
    );
    let replay = |from: u64, logname: &str| {
        spawn_logged(
            &mut replay_from(&p, &samples, from, &["--mode", "realtime", "--rate", "200"]),
            &dir,
            logname,
        )
    };
    let mut first = replay(0, "sensor_sim");
    let (_node, mut st) = status_reader(&p);
    wait_status(&mut st, "200 ticks", |s| s.last() >= Some(200));
    signal(&first, libc::SIGKILL);
    let _ = first.wait();
    let silent = wait_status(&mut st, "every sensor silent", |s| {
        s.silent_sensors == Sensor::ALL_MASK
    });
    let k = silent.last().unwrap();
    assert!((200..1200).contains(&k), "{silent:?}");
    // a new simulator replays the rest of the log, continuing the tick numbers
    let mut second = replay(k + 1, "sensor_sim2");
    let back = wait_status(&mut st, "sensors back", |s| {
        s.silent_sensors == 0 && s.last() > Some(k + 50)
    });
    assert!(back.deadline_misses >= 5, "{back:?}");
    wait_run_ok(&mut second, &mut estimator, &mut monitor);
    // nothing lost: ticks 0..=k from the first simulator, k+1.. from the second
    let elog = read(&dir.join("estimator.log"));
    assert!(
        elog.contains("1201 ticks processed, 0 incomplete") && elog.contains("0 gaps, 0 invalid"),
        "{elog}"
    );
    let off = offline(&model, &samples, &dir.join("offline.csv"));
    assert!(read(&mon_dir.join("estimates.csv")) == off);
}

#[test]
fn a_monitor_stopped_for_10_s_does_not_affect_the_estimator() {
    let dir = scratch("monstop");
    let sc = scenario_with_duration("case2_postcapture_medium", 13.0, &dir);
    let sim = dir.join("sim");
    simulate(&sc, &sim);
    let p = prefix("monstop");
    let mon_dir = dir.join("monitor");
    let mut monitor = spawn_plain_monitor(&dir, &p);
    let mut estimator = spawn_logged(
        &mut estimator_run(&p, &sim.join("model.toml")),
        &dir,
        "estimator",
    );
    // 1301 ticks at 100 Hz: 13 s; the monitor hangs from 1 s to 11 s
    let mut simp = spawn_logged(
        sensor_sim_run(&p, &sc).args(["--mode", "realtime"]),
        &dir,
        "sensor_sim",
    );
    let (_node, mut st) = status_reader(&p);
    wait_status(&mut st, "100 ticks", |s| s.last() >= Some(100));
    signal(&monitor, libc::SIGSTOP);
    let stopped_at = wait_status(&mut st, "progress", |_| true).last().unwrap();
    std::thread::sleep(Duration::from_secs(10));
    let resumed_at = wait_status(&mut st, "progress", |_| true).last().unwrap();
    signal(&monitor, libc::SIGCONT);
    // the estimator went on while the monitor was stopped: beyond what its estimates ring
    // holds, so it did not wait for the monitor (a lag of its own cannot bring this below:
    // 10 s at 100 Hz is 1000 ticks, and a lag of 1.28 s would lose sensor messages, which the
    // 0 gaps below rule out)
    let ring = names::ESTIMATES_BUFFER as u64;
    assert!(
        resumed_at - stopped_at > 2 * ring,
        "{stopped_at} -> {resumed_at}"
    );
    wait_run_ok(&mut simp, &mut estimator, &mut monitor);
    let elog = read(&dir.join("estimator.log"));
    assert!(
        elog.contains("1301 ticks processed, 0 incomplete, 0 duplicates, 0 gaps, 0 invalid"),
        "{elog}"
    );
    // what the monitor did get is exactly the offline result; the rest is a listed gap
    let off = offline(
        &sim.join("model.toml"),
        &sim.join("samples.csv"),
        &dir.join("offline.csv"),
    );
    let off_rows: std::collections::HashSet<&str> = off.lines().collect();
    let live = read(&mon_dir.join("estimates.csv"));
    for row in live.lines() {
        assert!(off_rows.contains(row), "row not in offline: {row}");
    }
    let summary = read(&mon_dir.join("summary.txt"));
    assert!(summary.contains("missing ticks (1 ranges)"), "{summary}");
}

#[test]
fn stale_resources_of_three_killed_processes_are_cleaned_before_the_next_run() {
    let dir = scratch("stale");
    let sc = scenario_with_duration("case2_postcapture_medium", 600.0, &dir);
    let sim = dir.join("sim");
    let short = scenario_with_duration("case2_postcapture_medium", 2.0, &dir);
    simulate(&short, &sim);
    let p = prefix("stale");
    let mut procs: Vec<Child> = vec![
        Command::new(bin("ground_monitor"))
            .args(["--plain", "--iox-prefix", &p, "--out-dir"])
            .arg(dir.join("m"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
        Command::new(bin("estimator"))
            .args(["run", "--iox-prefix", &p, "--model"])
            .arg(sim.join("model.toml"))
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
        Command::new(bin("sensor_sim"))
            .args([
                "run",
                "--iox-prefix",
                &p,
                "--mode",
                "realtime",
                "--scenario",
            ])
            .arg(&sc)
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ];
    let (node, mut st) = status_reader(&p);
    wait_status(&mut st, "50 ticks", |s| s.last() >= Some(50));
    drop(st);
    drop(node);
    for c in &mut procs {
        signal(c, libc::SIGKILL);
        let _ = c.wait();
    }
    let cfg = config(&p);
    // the estimator has two nodes: its loop's and its notify thread's (robot_ipc::notify)
    assert_eq!(robot_ipc::cleanup::count_nodes(&cfg).unwrap(), 4);
    assert!(!robot_ipc::cleanup::list_services(&cfg).unwrap().is_empty());
    let out = dir.join("run");
    let mut l = launcher(&out, &p, &short, "lockstep", &[]);
    let s = wait_for(&mut l, "launcher", WAIT_CAP);
    assert!(s.success(), "{s}");
    let launch = read(&out.join("launch.toml"));
    assert!(
        launch.contains("stale_nodes_removed_before = 4"),
        "{launch}"
    );
    assert!(launch.contains("services_left = []"), "{launch}");
    assert_eq!(read(&out.join("estimates.csv")).lines().count(), 202);
    assert_eq!(robot_ipc::cleanup::count_nodes(&cfg).unwrap(), 0);
}

/// The estimator and the simulator both SIGKILLed; the estimator restarted from its checkpoint
/// and a new source that cannot resend (a fresh `sensor_sim replay --from-tick`, like a real
/// sensor bus) publishing from a later tick. The resumed estimator waits
/// `RESUME_WAIT_TICKS` of each sensor's stream for a resend (refused, counted stale), then
/// takes the stream from where it is: the ticks in between are gaps, and every estimate after
/// that equals `estimator offline` on the log with the unprocessed rows deleted.
#[test]
fn a_resumed_estimator_without_a_resend_takes_the_stream_after_waiting() {
    use estimator::assembler::RESUME_WAIT_TICKS;
    let dir = scratch("noresend");
    let (model, samples) = case2(&dir, 20.0);
    let restart_at = 800u64;
    // 100 Hz: from tick 300 to the new source's first tick (800) is 5 s, however late this
    // thread gets to the kill
    kill_and_resume(
        &dir,
        &prefix("noresend"),
        (&model, &samples),
        "100",
        300,
        |_| restart_at,
        &["--mode", "realtime", "--rate", "400"],
    );
    let mon_dir = dir.join("monitor");
    let elog = read(&dir.join("estimator2.log"));
    let resumed: u64 = elog
        .split("resumed from checkpoint at tick ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no resume in the log:\n{elog}"));
    // the last checkpoint before the kill (every 50 ticks, from tick 49 on), before the new
    // source's first tick
    assert!((49..restart_at).contains(&resumed), "{elog}");
    // each of the five sensors: RESUME_WAIT_TICKS refused while waiting
    let taken_from = restart_at + RESUME_WAIT_TICKS;
    assert!(
        elog.contains(&format!(
            "{} stale, 0 layout mismatch",
            5 * RESUME_WAIT_TICKS
        )),
        "{elog}"
    );
    assert!(elog.contains("0 incomplete, 0 duplicates"), "{elog}");

    // expected: the first instance's rows as offline on the whole log; from `taken_from` on,
    // offline on the log without rows resumed+1 ..= taken_from-1
    let full = offline(&model, &samples, &dir.join("offline_full.csv"));
    let pruned = log_with_rows(&read(&samples), |tick| {
        tick <= resumed || tick >= taken_from
    });
    std::fs::write(dir.join("pruned.csv"), pruned).unwrap();
    let pruned_off = offline(
        &model,
        &dir.join("pruned.csv"),
        &dir.join("offline_pruned.csv"),
    );
    let full: Vec<&str> = full.lines().skip(1).collect();
    let pruned_off: Vec<&str> = pruned_off.lines().skip(1).collect();
    let rec = read_run_record(&mon_dir.join("run_record.postcard"));
    let after: Vec<_> = rec.rows.iter().filter(|r| r.tick >= taken_from).collect();
    assert_eq!(after.len() as u64, 2001 - taken_from, "rows after the wait");
    for r in &rec.rows {
        let expected = if r.tick < taken_from {
            full[r.tick as usize]
        } else {
            pruned_off[(r.tick - (taken_from - resumed - 1)) as usize]
        };
        assert_eq!(csv_line(r), expected, "tick {}", r.tick);
    }
    // the monitor lists the ticks never processed as one missing range ending before it
    let summary = read(&mon_dir.join("summary.txt"));
    assert!(
        summary.contains(&format!("-{}", taken_from - 1)),
        "{summary}"
    );
}

/// Waits until process `pid` is stopped (state `T` in /proc): a SIGSTOP has taken effect.
fn wait_stopped(pid: u32) {
    let until = Instant::now() + WAIT_CAP;
    loop {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        let state = stat
            .rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next());
        if state == Some("T") {
            return;
        }
        assert!(
            Instant::now() < until,
            "process {pid} never stopped: {stat}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The highest tick on `rx` so far (every queued message is read).
fn latest_tick(rx: &Receiver<Resolver>, latest: &mut Option<u64>) {
    while let Some((h, _)) = rx.receive().expect("receive resolver") {
        *latest = Some(latest.map_or(h.tick, |l| l.max(h.tick)));
    }
}

/// Messages older than `--max-message-age-ms` when read are refused as stale, end to end, in a
/// 100 Hz realtime run with a 300 ms maximum age. The test watches the resolver stream itself;
/// it SIGSTOPs the estimator, lets the simulator publish at least 50 more ticks into the
/// estimator's queues, SIGSTOPs the simulator, waits 400 ms (every queued message is then
/// older than the maximum age, however the machine schedules), and continues the estimator.
/// Every queued tick is refused (5 stale messages each, counted), none of them is processed,
/// the run goes on once the simulator continues, and every estimate published equals
/// `estimator offline` on the log of exactly the ticks processed (a refused tick leaves the
/// state untouched).
#[test]
fn messages_older_than_the_maximum_age_are_refused_as_stale() {
    let dir = scratch("maxage");
    let (model, samples) = case2(&dir, 6.0);
    let p = prefix("maxage");
    let mon_dir = dir.join("monitor");
    let mut monitor = spawn_plain_monitor(&dir, &p);
    let mut estimator = spawn_logged(
        estimator_run(&p, &model).args(["--max-message-age-ms", "300"]),
        &dir,
        "estimator",
    );
    let mut simp = spawn_logged(
        sensor_sim_replay(&p, &samples).args(["--mode", "realtime"]),
        &dir,
        "sensor_sim",
    );
    let (node, mut st) = status_reader(&p);
    wait_status(&mut st, "100 ticks", |s| s.last() >= Some(100));
    let resolver =
        Receiver::<Resolver>::new(&node, names::sensor_service(Sensor::Resolver), Qos::SENSOR)
            .unwrap();
    let mut seen = None;
    signal(&estimator, libc::SIGSTOP);
    wait_stopped(estimator.id());
    // the estimator may have read messages of ticks up to a + 1 before it stopped
    let until = Instant::now() + WAIT_CAP;
    while seen.is_none() {
        latest_tick(&resolver, &mut seen);
        assert!(Instant::now() < until, "no resolver message seen");
        std::thread::sleep(Duration::from_millis(2));
    }
    let a = seen.unwrap();
    while seen.unwrap() < a + 52 {
        latest_tick(&resolver, &mut seen);
        assert!(
            Instant::now() < until,
            "the simulator stopped publishing at {seen:?}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    signal(&simp, libc::SIGSTOP);
    wait_stopped(simp.id());
    latest_tick(&resolver, &mut seen);
    let b = seen.unwrap();
    // ticks a+2 ..= b-1 are whole in the estimator's queues (b may be partly published); a
    // queue holds the newest 128 messages of its sensor
    let queued = (a + 2..b).count().min(126) as u64;
    let refused_ticks = b.saturating_sub(queued)..b;
    assert!(queued >= 50, "ticks {a}..{b}");
    std::thread::sleep(Duration::from_millis(400));
    signal(&estimator, libc::SIGCONT);
    wait_status(&mut st, "the queued ticks refused as stale", |s| {
        s.stale >= 5 * queued
    });
    signal(&simp, libc::SIGCONT);
    wait_run_ok(&mut simp, &mut estimator, &mut monitor);
    let elog = read(&dir.join("estimator.log"));
    let stale: u64 = elog
        .rsplit(" stale, ")
        .nth(1)
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no stale count:\n{elog}"));
    assert!(
        stale >= 5 * queued,
        "{stale} stale, {queued} ticks queued\n{elog}"
    );
    assert!(
        elog.contains("sent longer ago than the maximum message age"),
        "{elog}"
    );

    let rec = read_run_record(&mon_dir.join("run_record.postcard"));
    let processed: Vec<u64> = rec.rows.iter().map(|r| r.tick).collect();
    let refused: Vec<u64> = processed
        .iter()
        .copied()
        .filter(|t| refused_ticks.contains(t))
        .collect();
    assert!(refused.is_empty(), "queued ticks processed: {refused:?}");
    assert_eq!(processed.last(), Some(&600), "the run went on to the end");
    let pruned = log_with_rows(&read(&samples), |tick| {
        processed.binary_search(&tick).is_ok()
    });
    std::fs::write(dir.join("pruned.csv"), pruned).unwrap();
    let off = offline(&model, &dir.join("pruned.csv"), &dir.join("offline.csv"));
    assert!(
        read(&mon_dir.join("estimates.csv")) == off,
        "estimates differ from offline on the processed ticks"
    );
}
