//! Offline throughput: samples per second through the release `estimator offline` binary on a
//! long synthetic log (paper robot, 4 links, 10 unknowns), and where the time goes (file read,
//! CSV parse, estimation, estimates CSV formatting), each timed on its own in-process.
//!
//! Environment: `BENCH_DIR` (default /tmp/estimator-bench; the log is generated there once and
//! reused while its sample count matches), `BENCH_OFFLINE_SAMPLES` (default 1_000_000),
//! `BENCH_OFFLINE_RUNS` (runs of the binary, best taken; default 2).
//!
//! `cargo bench -p estimator --bench offline`

#[path = "../../estimator_core/benches/support/baselines.rs"]
mod baselines;

use baselines::{robot, sample, Unknowns};
use estimator_core::regressor::Regressor;
use estimator_core::Estimator;
use shared_types::{EstimatesCsvWriter, Sample, SampleLogReader, SampleLogWriter};
use std::hint::black_box;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const LINKS: usize = 4;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.replace('_', "").parse().ok())
        .unwrap_or(default)
}

/// Writes model.toml and samples.csv (count rows) into dir unless a matching log is there.
fn generate(dir: &Path, count: usize) -> (PathBuf, PathBuf) {
    std::fs::create_dir_all(dir).expect("create bench dir");
    let model_path = dir.join("model.toml");
    let log_path = dir.join("samples.csv");
    let stamp_path = dir.join("samples.stamp");
    let stamp = format!("links={LINKS} unknowns=10 samples={count} generator=1\n");
    let model = robot(LINKS, Unknowns::Ten);
    std::fs::write(&model_path, baselines::model_toml(LINKS, Unknowns::Ten)).unwrap();
    if std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str())
        && log_path.exists()
    {
        return (model_path, log_path);
    }
    let t0 = Instant::now();
    let file = std::fs::File::create(&log_path).expect("create log");
    let mut w = SampleLogWriter::new(BufWriter::with_capacity(1 << 20, file), LINKS, false)
        .expect("write header");
    let mut reg = Regressor::new();
    for i in 0..count {
        w.write(&sample(&model, &mut reg, i)).expect("write row");
    }
    w.finish().unwrap().flush().unwrap();
    std::fs::write(&stamp_path, stamp).unwrap();
    eprintln!(
        "generated {count} samples in {:.1} s -> {}",
        t0.elapsed().as_secs_f64(),
        log_path.display()
    );
    (model_path, log_path)
}

struct Row {
    what: &'static str,
    time: Duration,
    samples: usize,
    bytes: u64,
}

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (Duration, T) {
    let mut best: Option<(Duration, T)> = None;
    for _ in 0..runs.max(1) {
        let t0 = Instant::now();
        let out = f();
        let dt = t0.elapsed();
        if best.as_ref().is_none_or(|(b, _)| dt < *b) {
            best = Some((dt, out));
        }
    }
    best.unwrap()
}

fn main() {
    // `cargo bench` passes --bench; under `cargo test --all-targets` do not write a 565 MB log
    if !std::env::args().any(|a| a == "--bench") {
        println!("offline throughput: skipped (run it with `cargo bench --bench offline`)");
        return;
    }
    let dir = PathBuf::from(
        std::env::var("BENCH_DIR").unwrap_or_else(|_| "/tmp/estimator-bench".to_string()),
    );
    let count = env_usize("BENCH_OFFLINE_SAMPLES", 1_000_000);
    let runs = env_usize("BENCH_OFFLINE_RUNS", 2);
    let (model_path, log_path) = generate(&dir, count);
    let bytes = std::fs::metadata(&log_path).unwrap().len();
    let out_path = dir.join("estimates.csv");
    let model = robot(LINKS, Unknowns::Ten);
    let mut rows = Vec::new();

    // 1. the release binary, end to end (model load, parse, estimate, write estimates.csv)
    let (time, ()) = best_of(runs, || {
        let status = Command::new(env!("CARGO_BIN_EXE_estimator"))
            .args(["offline", "--model"])
            .arg(&model_path)
            .arg("--input")
            .arg(&log_path)
            .arg("--output")
            .arg(&out_path)
            .stderr(std::process::Stdio::null())
            .status()
            .expect("run estimator");
        assert!(status.success(), "estimator offline failed");
    });
    rows.push(Row {
        what: "`estimator offline` (end to end)",
        time,
        samples: count,
        bytes,
    });

    // 2. file read only (page cache -> user buffer), the floor under any parse
    let (time, total) = best_of(runs, || {
        let mut f = std::fs::File::open(&log_path).unwrap();
        let mut buf = vec![0u8; 1 << 20];
        let mut total = 0u64;
        loop {
            let n = f.read(&mut buf).unwrap();
            if n == 0 {
                break total;
            }
            total += black_box(&buf[..n]).len() as u64;
        }
    });
    assert_eq!(total, bytes);
    rows.push(Row {
        what: "read file only (1 MiB reads)",
        time,
        samples: count,
        bytes,
    });

    // 3. line splitting only (BufReader::read_line, as the reader does), no number parsing
    let (time, lines) = best_of(runs, || {
        let mut r = BufReader::new(std::fs::File::open(&log_path).unwrap());
        let mut line = String::new();
        let mut lines = 0usize;
        while r.read_line(&mut line).unwrap() > 0 {
            black_box(&line);
            line.clear();
            lines += 1;
        }
        lines
    });
    assert_eq!(lines, count + 1);
    rows.push(Row {
        what: "read_line only (no field parsing)",
        time,
        samples: count,
        bytes,
    });

    // 4. parse only: SampleLogReader to Sample, nothing estimated
    let (time, parsed) = best_of(runs, || {
        let reader = SampleLogReader::open(&log_path, LINKS).unwrap();
        let mut n = 0usize;
        for s in reader {
            black_box(s.unwrap());
            n += 1;
        }
        n
    });
    assert_eq!(parsed, count);
    rows.push(Row {
        what: "parse only (SampleLogReader)",
        time,
        samples: count,
        bytes,
    });

    // 5. estimate only: Estimator::step over in-memory samples (a 100k cycle, `count` steps)
    let cycle: Vec<Sample> = {
        let mut reg = Regressor::new();
        (0..count.min(100_000))
            .map(|i| sample(&model, &mut reg, i))
            .collect()
    };
    let (time, last) = best_of(runs, || {
        let mut est = Estimator::new(&model).unwrap();
        for i in 0..count {
            black_box(est.step(black_box(&cycle[i % cycle.len()])).unwrap());
        }
        est.estimates().to_vec()
    });
    rows.push(Row {
        what: "estimate only (Estimator::step, in memory)",
        time,
        samples: count,
        bytes,
    });

    // 6. write only: the estimates CSV rows (shortest round-trip floats) into a sink
    let names: Vec<String> = Estimator::new(&model)
        .unwrap()
        .reported_params()
        .iter()
        .map(|id| model.robot.param_name(*id).to_string())
        .collect();
    let (time, ()) = best_of(runs, || {
        let mut w =
            EstimatesCsvWriter::new(BufWriter::new(std::io::sink()), &names).expect("header");
        for i in 0..count {
            w.write(i as f64 * 0.01, black_box(&last)).unwrap();
        }
        w.finish().unwrap().flush().unwrap();
    });
    let out_bytes = std::fs::metadata(&out_path).map_or(0, |m| m.len());
    rows.push(Row {
        what: "write estimates only (to a sink)",
        time,
        samples: count,
        bytes,
    });

    println!();
    println!(
        "## offline throughput: {count} samples, {LINKS} links, 10 unknowns, log {:.1} MB \
         ({:.0} B/row), estimates.csv {:.1} MB; best of {runs}",
        bytes as f64 / 1e6,
        bytes as f64 / count as f64,
        out_bytes as f64 / 1e6
    );
    println!();
    println!("| stage | time (s) | samples/s | input MB/s | ns/sample |");
    println!("|---|---:|---:|---:|---:|");
    for r in &rows {
        let s = r.time.as_secs_f64();
        println!(
            "| {} | {s:.3} | {:.3e} | {:.0} | {:.0} |",
            r.what,
            r.samples as f64 / s,
            r.bytes as f64 / 1e6 / s,
            s * 1e9 / r.samples as f64
        );
    }
}
