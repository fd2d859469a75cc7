//! Per-tick cost of `Estimator::step` with `method = "trajectory"` next to the paper's RLS, on
//! the benchmark robots (`support/baselines.rs`: 10 unknowns) with 4 links (the paper robot)
//! and 8 links (issue 10 item 5).
//!
//! Two measurements of a continuous 100 Hz stream (the trajectory fit's work depends on where
//! the stream is: bootstrap, sliding passes, their ends):
//! - criterion: the mean time per tick over runs of consecutive ticks (`iter_custom`; a run
//!   that reaches the end of the stream goes on with a fresh estimator from its start, outside
//!   the timing);
//! - then every tick of one whole stream timed on its own: p50 / p99 / max and the mean, and
//!   the CPU share at 100 Hz, printed as the table of BENCHMARKS.md section 5; next to the wall
//!   times the same percentiles of the thread's CPU time per tick (`CLOCK_THREAD_CPUTIME_ID`:
//!   without the time other processes hold the core, so a loaded machine's tails are the
//!   tick's own work, not preemption; 1 us resolution of the kernel's accounting aside).
//!
//! Figures for BENCHMARKS.md, not a test (timing depends on the machine's load).
//!
//! `cargo bench -p estimator_core --bench trajectory_tick -- --warm-up-time 1 --measurement-time 5`
//! (`TICKS=N` in the environment: the stream's length, default 6000 = 60 s)

#[path = "support/baselines.rs"]
mod baselines;

use baselines::{robot, samples, Unknowns};
use criterion::{BenchmarkId, Criterion};
use estimator_core::Estimator;
use shared_types::{EstimationMethod, ModelFile, NoiseConfig, Sample};
use std::hint::black_box;
use std::time::{Duration, Instant};

/// The sample period of the stream (100 Hz).
const PERIOD_US: f64 = 10_000.0;

fn ticks() -> usize {
    std::env::var("TICKS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6000)
}

/// The benchmark robot with `links` links and 10 unknowns, estimated by `method` (the
/// trajectory fit with NOISE.md's noise levels; RLS without `[estimator.noise]`, the paper's).
fn model(links: usize, method: EstimationMethod) -> ModelFile {
    let mut model = robot(links, Unknowns::Ten);
    model.estimator.method = method;
    model.estimator.noise = (method == EstimationMethod::Trajectory).then_some(NoiseConfig {
        q: 1.745e-4,
        dq: 5.236e-5,
        ddq: 1.0e-4,
        attitude: None,
    });
    model
}

const CASES: [(usize, EstimationMethod); 4] = [
    (4, EstimationMethod::Rls),
    (4, EstimationMethod::Trajectory),
    (8, EstimationMethod::Rls),
    (8, EstimationMethod::Trajectory),
];

/// A continuous stream: consecutive ticks, a fresh estimator at its end.
struct Stream {
    fresh: Estimator,
    est: Estimator,
    samples: Vec<Sample>,
    next: usize,
}

impl Stream {
    fn new(model: &ModelFile, ticks: usize) -> Stream {
        let fresh = Estimator::new(model).expect("bench model estimates");
        Stream {
            est: fresh.clone(),
            fresh,
            samples: samples(model, ticks),
            next: 0,
        }
    }

    /// `iters` ticks; the time spent in `step` only.
    fn run(&mut self, iters: u64) -> Duration {
        let mut spent = Duration::ZERO;
        for _ in 0..iters {
            if self.next == self.samples.len() {
                self.est.clone_from(&self.fresh);
                self.next = 0;
            }
            let s = &self.samples[self.next];
            let t0 = Instant::now();
            black_box(self.est.step(black_box(s)).expect("bench sample accepted"));
            spent += t0.elapsed();
            self.next += 1;
        }
        spent
    }
}

fn label(links: usize, method: EstimationMethod) -> String {
    format!("{links}L-10u-{}", method.name())
}

fn bench_ticks(c: &mut Criterion) {
    let mut g = c.benchmark_group("trajectory_tick");
    for (links, method) in CASES {
        let mut stream = Stream::new(&model(links, method), ticks());
        g.bench_function(BenchmarkId::from_parameter(label(links, method)), |b| {
            b.iter_custom(|iters| stream.run(iters))
        });
    }
    g.finish();
}

#[repr(C)]
struct Timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

extern "C" {
    fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
}

/// Linux's `CLOCK_THREAD_CPUTIME_ID`.
const CLOCK_THREAD_CPUTIME_ID: i32 = 3;

/// CPU time of this thread, ns.
fn thread_cpu_ns() -> u64 {
    let mut ts = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid pointer to a timespec the call fills (libc is linked by std)
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// (p50, p99, max, mean) in us of per-tick ns.
fn percentiles(mut ns: Vec<u64>) -> [f64; 4] {
    let mean = ns.iter().sum::<u64>() as f64 / ns.len() as f64 / 1e3;
    ns.sort_unstable();
    let q = |f: f64| ns[((ns.len() - 1) as f64 * f).round() as usize] as f64 / 1e3;
    [q(0.5), q(0.99), q(1.0), mean]
}

/// Every tick of one whole stream timed: (p50, p99, max, mean) in us of the wall time and of
/// the thread's CPU time.
fn distribution(model: &ModelFile, ticks: usize) -> ([f64; 4], [f64; 4]) {
    let stream = samples(model, ticks);
    let mut est = Estimator::new(model).expect("bench model estimates");
    let mut wall: Vec<u64> = Vec::with_capacity(ticks);
    let mut cpu: Vec<u64> = Vec::with_capacity(ticks);
    for s in &stream {
        let (t0, c0) = (Instant::now(), thread_cpu_ns());
        black_box(est.step(black_box(s)).expect("bench sample accepted"));
        cpu.push(thread_cpu_ns() - c0);
        wall.push(t0.elapsed().as_nanos() as u64);
    }
    (percentiles(wall), percentiles(cpu))
}

fn print_distribution() {
    let ticks = ticks();
    println!();
    println!(
        "## per tick over one {ticks}-tick stream ({:.0} s at 100 Hz), every tick timed",
        ticks as f64 / 100.0
    );
    println!();
    println!("| robot | method | p50 (us) | p99 (us) | max (us) | mean (us) | CPU at 100 Hz | thread CPU p50 / p99 / max (us) |");
    println!("|---|---|---|---|---|---|---|---|");
    for (links, method) in CASES {
        let m = model(links, method);
        let ([p50, p99, max, mean], [c50, c99, cmax, _]) = distribution(&m, ticks);
        println!(
            "| {links} links, {} unknowns | {} | {p50:.1} | {p99:.1} | {max:.1} | {mean:.1} | {:.2} % | {c50:.0} / {c99:.0} / {cmax:.0} |",
            m.estimator.estimate.len(),
            method.name(),
            100.0 * mean / PERIOD_US
        );
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench_ticks(&mut c);
    c.final_summary();
    print_distribution();
}
