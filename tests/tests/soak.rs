//! Soak: the three real processes under the launcher for a long run, in lockstep (10 simulated
//! minutes by default, 1 hour with `SOAK=1`) and in realtime at 100 Hz (20 s by default, 5 minutes
//! with `SOAK=1`), on the `soak_10min` / `soak_1h` scenarios (paper robot, sum-of-sines joint
//! torques, case-1 estimator). Asserted: every process exits 0, no services left, the estimator
//! processed every tick with 0 incomplete / duplicates / gaps / invalid, the monitor received
//! every tick (0 missing) and streamed every one to its run record, and memory is bounded: the
//! anonymous resident memory (`RssAnon` of `/proc/PID/status`: heap, anonymous mappings, stack)
//! of each of the three processes, sampled during the run, grows by less than
//! [`GROWTH_BOUND`] after the warm-up and shows no trend (RELIABILITY.md, "Soak").
//!
//! Every bounded buffer of the three processes is allocated and made resident at start-up, so
//! how far they fill (which depends on how far a process lags, i.e. on machine load) does not
//! change their memory. The rest of VmRSS is printed, not bounded: `RssFile` (pages of the
//! binaries, paged in as code first runs) and `RssShmem` (pages of the iceoryx2 segments this
//! process touched) are bounded by the sizes of those files and segments, fixed at start-up,
//! and say nothing about growth with the run's length.
//!
//!     SOAK=1 cargo test --release -p system_tests --test soak -- --nocapture --test-threads 1

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use system_tests::{bin, prefix, scenario, scenario_with_duration, scratch};

/// Growth of the anonymous resident memory after the warm-up, bytes, of every process. A
/// leak of one small allocation per tick is 60 001 x 32 B = 1.9 MiB in the CI lockstep run.
const GROWTH_BOUND: i64 = 256 << 10;
/// Trend bound: the late-quartile median of the anonymous resident memory over the early one.
const TREND_BOUND: i64 = 128 << 10;

/// The two soaks share 2 cores: one at a time, so the realtime one keeps its 10 ms ticks.
static SERIAL: Mutex<()> = Mutex::new(());

fn long() -> bool {
    std::env::var("SOAK").is_ok_and(|v| v == "1")
}

/// Children of `pid` named in [`NAMES`] (scans /proc/*/stat for the parent pid). A child
/// between fork and exec still has the launcher's name: it is not one of them yet.
fn children(pid: u32) -> BTreeMap<String, u32> {
    let mut out = BTreeMap::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Some(child) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{child}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = &stat[open + 1..close];
        let ppid = stat[close + 1..].split_whitespace().nth(1);
        if ppid.and_then(|p| p.parse::<u32>().ok()) == Some(pid) && NAMES.contains(&comm) {
            out.insert(comm.to_string(), child);
        }
    }
    out
}

/// Resident memory of a process in bytes, None once it is gone.
#[derive(Debug, Clone, Copy)]
struct Rss {
    /// VmRSS: all of it
    total: i64,
    /// RssAnon: the process's own memory (heap, anonymous mappings, stack)
    anon: i64,
    /// RssFile, RssShmem: pages of the binaries and of the shared-memory segments
    file: i64,
    shmem: i64,
}

fn rss(pid: u32) -> Option<Rss> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<i64> {
        let line = s.lines().find(|l| l.starts_with(name))?;
        let kb: i64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb * 1024)
    };
    Some(Rss {
        total: field("VmRSS:")?,
        anon: field("RssAnon:")?,
        file: field("RssFile:")?,
        shmem: field("RssShmem:")?,
    })
}

const NAMES: [&str; 3] = ["sensor_sim", "estimator", "ground_monitor"];

struct Soak {
    /// per process: (seconds since start, resident memory)
    rss: BTreeMap<&'static str, Vec<(f64, Rss)>>,
    wall: f64,
    ticks: u64,
    summary: String,
    estimator_log: String,
    record: ground_monitor::record::RunRecord,
}

fn median(v: &mut [i64]) -> i64 {
    v.sort_unstable();
    v[v.len() / 2]
}

/// Runs the launcher on `sc` in `mode`, sampling the children's RSS every `every`.
fn soak(tag: &str, sc: &Path, mode: &str, ticks: u64, every: Duration, timeout: Duration) -> Soak {
    let dir = scratch(tag);
    let out = dir.join("run");
    let mut child = Command::new(bin("launcher"))
        .arg("--out")
        .arg(&out)
        .arg("--iox-prefix")
        .arg(prefix(tag))
        .arg("--plain")
        .arg("--scenario")
        .arg(sc)
        .arg("--mode")
        .arg(mode)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn launcher");
    let start = Instant::now();
    let mut pids: BTreeMap<String, u32> = BTreeMap::new();
    let mut series: BTreeMap<&'static str, Vec<(f64, Rss)>> = BTreeMap::new();
    let status = loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            break s;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{mode} soak did not finish within {timeout:?}");
        }
        if pids.len() < NAMES.len() {
            pids = children(child.id());
        }
        let t = start.elapsed().as_secs_f64();
        for name in NAMES {
            if let Some(r) = pids.get(name).and_then(|&p| rss(p)) {
                series.entry(name).or_default().push((t, r));
            }
        }
        std::thread::sleep(every);
    };
    let wall = start.elapsed().as_secs_f64();
    let read = |f: &str| {
        std::fs::read_to_string(out.join(f))
            .unwrap_or_else(|e| panic!("{}: {e}", out.join(f).display()))
    };
    assert!(
        status.success(),
        "launcher: {status}\n{}",
        read("launch.toml")
    );
    let launch = read("launch.toml");
    assert!(launch.contains("services_left = []"), "{launch}");
    for name in NAMES {
        assert!(
            launch.contains(&format!("{name}_status = \"exit status 0\"")),
            "{name} did not exit 0:\n{launch}"
        );
    }
    let record = system_tests::read_run_record(&out.join("run_record.postcard"));
    Soak {
        rss: series,
        wall,
        ticks,
        summary: read("summary.txt"),
        estimator_log: read("estimator.log"),
        record,
    }
}

fn check(s: &Soak, mode: &str) {
    let n = s.ticks;
    // lost ticks: none at the estimator, none at the monitor
    assert!(
        s.estimator_log.contains(&format!(
            "{n} ticks processed, 0 incomplete, 0 duplicates, 0 gaps, 0 invalid"
        )),
        "{}",
        s.estimator_log
    );
    assert!(
        s.summary.contains(&format!(
            "run summary: {n} estimates received, 0 missing (monitor), estimator: 0 incomplete, \
             0 duplicates, 0 gaps, 0 invalid"
        )),
        "{}",
        s.summary
    );
    // the monitor streamed every estimate to its record, in order, and finished it
    assert_eq!(s.record.rows.len() as u64, n, "rows in run_record.postcard");
    assert!(s
        .record
        .rows
        .iter()
        .enumerate()
        .all(|(i, r)| r.tick == i as u64));
    assert_eq!(s.record.totals.as_ref().map(|t| t.rows), Some(n));
    println!(
        "soak {mode}: {n} ticks in {:.1} s wall ({:.0} ticks/s)",
        s.wall,
        n as f64 / s.wall
    );
    for name in NAMES {
        let v = s
            .rss
            .get(name)
            .unwrap_or_else(|| panic!("no RSS samples of {name}"));
        assert!(v.len() >= 8, "{name}: only {} RSS samples", v.len());
        // warm-up: the first 10 % of the samples (start-up, connecting, first pages touched)
        let post = &v[v.len() / 10..];
        let stats = |f: fn(&Rss) -> i64| {
            let first = f(&post[0].1);
            let max = post.iter().map(|x| f(&x.1)).max().unwrap();
            let q = (post.len() / 4).max(1);
            let early = median(&mut post[..q].iter().map(|x| f(&x.1)).collect::<Vec<_>>());
            let late = median(
                &mut post[post.len() - q..]
                    .iter()
                    .map(|x| f(&x.1))
                    .collect::<Vec<_>>(),
            );
            (first, max, early, late)
        };
        let (first, max, early, late) = stats(|r| r.anon);
        let (t_first, t_max, t_early, t_late) = stats(|r| r.total);
        let end = post[post.len() - 1].1;
        println!(
            "  {name:<14} RssAnon: start {:>6} KiB, after warm-up {:>6} KiB, max {:>6} KiB, \
             growth after warm-up {:>+5} KiB, early/late quartile median {} / {} KiB; \
             VmRSS: after warm-up {} KiB, max {} KiB ({:+} KiB), quartile medians {} / {} KiB, \
             end {} KiB = anon {} + file {} + shmem {} ({} samples)",
            v[0].1.anon / 1024,
            first / 1024,
            max / 1024,
            (max - first) / 1024,
            early / 1024,
            late / 1024,
            t_first / 1024,
            t_max / 1024,
            (t_max - t_first) / 1024,
            t_early / 1024,
            t_late / 1024,
            end.total / 1024,
            end.anon / 1024,
            end.file / 1024,
            end.shmem / 1024,
            v.len()
        );
        assert!(
            max - first < GROWTH_BOUND,
            "{name}: anonymous resident memory grew by {} KiB after the warm-up (bound {} KiB)",
            (max - first) / 1024,
            GROWTH_BOUND / 1024
        );
        assert!(
            late - early < TREND_BOUND,
            "{name}: anonymous resident memory trend {} KiB -> {} KiB (bound +{} KiB)",
            early / 1024,
            late / 1024,
            TREND_BOUND / 1024
        );
    }
}

#[test]
fn lockstep_soak_loses_no_tick_and_memory_stays_bounded() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (name, seconds) = if long() {
        ("soak_1h", 3600.0)
    } else {
        ("soak_10min", 600.0)
    };
    let ticks = (seconds * 100.0) as u64 + 1;
    let s = soak(
        "soakls",
        &scenario(name),
        "lockstep",
        ticks,
        Duration::from_millis(50),
        Duration::from_secs_f64(600.0 + seconds),
    );
    check(&s, "lockstep");
}

#[test]
fn realtime_soak_at_100_hz_loses_no_tick_and_memory_stays_bounded() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("soakrt_sc");
    let seconds = if long() { 300.0 } else { 20.0 };
    let sc = scenario_with_duration("soak_10min", seconds, &dir);
    let ticks = (seconds * 100.0) as u64 + 1;
    let s = soak(
        "soakrt",
        &sc,
        "realtime",
        ticks,
        Duration::from_millis(250),
        Duration::from_secs_f64(120.0 + 2.0 * seconds),
    );
    // realtime: the wall time is the simulated time (100 Hz)
    assert!(s.wall >= seconds, "{} s wall for {seconds} s", s.wall);
    check(&s, "realtime");
}
