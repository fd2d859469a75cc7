//! One estimator step (regressor + known/unknown split + RLS update: `Estimator::step`) for
//! 1..=8 links, with 10 unknowns and with every parameter unknown, with and without
//! `[estimator.noise]` (noise weighting and bias compensation, `estimator_core::noise`), side
//! by side with the two baselines of `support/baselines.rs` (same maths on heap-allocated `DMatrix`; the paper's
//! whole-system formulation with explicit Jacobians and an explicit inverse).
//! `tests/baselines.rs` checks that all three produce the same estimates.
//!
//! After the criterion run it prints a summary table (medians and baseline / ours ratios)
//! read back from criterion's `estimates.json` files written by this run.
//!
//! `cargo bench -p estimator_core --bench step -- --warm-up-time 0.5 --measurement-time 1`

#[path = "support/baselines.rs"]
mod baselines;

use baselines::{robot, samples, NaiveDynamic, Unknowns, WholeSystem};
use criterion::{BenchmarkId, Criterion};
use estimator_core::Estimator;
use shared_types::{Sample, MAX_LINKS};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::SystemTime;

/// Length of the sample cycle each benchmark steps through.
const STREAM: usize = 1000;

/// The distinct configurations: up to 4 links "10 unknowns" is "all" (at most 10 parameters).
fn configs() -> Vec<(usize, Unknowns)> {
    let mut v = Vec::new();
    for n in 1..=MAX_LINKS {
        for u in Unknowns::ALL {
            if u == Unknowns::All || robot(n, Unknowns::All).estimator.estimate.len() > 10 {
                v.push((n, u));
            }
        }
    }
    v
}

fn config_id(n: usize, u: Unknowns) -> String {
    let nu = robot(n, u).estimator.estimate.len();
    format!("{n}L-{nu}u")
}

const IMPLS: [&str; 4] = [
    "ours",
    "naive_dmatrix",
    "whole_system_inverse",
    "ours_noise",
];

fn cycle<'a>(samples: &'a [Sample]) -> impl FnMut() -> &'a Sample {
    let mut i = 0;
    move || {
        let s = &samples[i];
        i = if i + 1 == samples.len() { 0 } else { i + 1 };
        s
    }
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    for (n, u) in configs() {
        let model = robot(n, u);
        let stream = samples(&model, STREAM);
        let id = config_id(n, u);

        let mut est = Estimator::new(&model).unwrap();
        let mut next = cycle(&stream);
        group.bench_function(BenchmarkId::new(IMPLS[0], &id), |b| {
            b.iter(|| est.step(black_box(next())).unwrap())
        });

        let mut naive = NaiveDynamic::new(&model);
        let mut next = cycle(&stream);
        group.bench_function(BenchmarkId::new(IMPLS[1], &id), |b| {
            b.iter(|| naive.step(black_box(next())))
        });

        let mut whole = WholeSystem::new(&model);
        let mut next = cycle(&stream);
        group.bench_function(BenchmarkId::new(IMPLS[2], &id), |b| {
            b.iter(|| whole.step(black_box(next())))
        });

        let mut noisy_model = model.clone();
        noisy_model.estimator.noise = Some(shared_types::NoiseConfig {
            q: 1.745e-4,
            dq: 5.236e-5,
            ddq: 1.0e-4,
            attitude: None,
        });
        let mut weighted = Estimator::new(&noisy_model).unwrap();
        let mut next = cycle(&stream);
        group.bench_function(BenchmarkId::new(IMPLS[3], &id), |b| {
            b.iter(|| weighted.step(black_box(next())).unwrap())
        });
    }
    group.finish();
}

/// criterion's output directory (as criterion 0.5 chooses it).
fn criterion_home() -> PathBuf {
    if let Some(h) = std::env::var_os("CRITERION_HOME") {
        return h.into();
    }
    if let Some(t) = std::env::var_os("CARGO_TARGET_DIR") {
        return PathBuf::from(t).join("criterion");
    }
    // otherwise criterion asks cargo for the target directory: this executable sits in
    // <target>/<profile>/deps/
    std::env::current_exe()
        .ok()
        .and_then(|exe| Some(exe.parent()?.parent()?.parent()?.join("criterion")))
        .unwrap_or_else(|| PathBuf::from("target/criterion"))
}

/// Median (ns) of a benchmark, if this run (started at `since`) measured it.
fn median_ns(imp: &str, id: &str, since: SystemTime) -> Option<f64> {
    let path = criterion_home()
        .join("step")
        .join(imp)
        .join(id)
        .join("new/estimates.json");
    let fresh = std::fs::metadata(&path).ok()?.modified().ok()? >= since;
    if !fresh {
        return None;
    }
    let text = std::fs::read_to_string(&path).ok()?;
    let median = &text[text.find("\"median\"")?..];
    let value = &median[median.find("\"point_estimate\":")? + "\"point_estimate\":".len()..];
    let end = value.find([',', '}'])?;
    value[..end].trim().parse().ok()
}

fn print_summary(since: SystemTime) {
    println!();
    println!("## estimator step: median time per step (criterion), baseline / ours");
    println!();
    println!("| links | unknowns | ours (ns) | naive DMatrix (ns) | whole-system + inverse (ns) | naive / ours | whole / ours | ours + [estimator.noise] (ns) |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (n, u) in configs() {
        let id = config_id(n, u);
        let t: Vec<Option<f64>> = IMPLS.iter().map(|i| median_ns(i, &id, since)).collect();
        if t.iter().all(Option::is_none) {
            continue;
        }
        let cell = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.0}"));
        let ratio = |x: Option<f64>| match (x, t[0]) {
            (Some(b), Some(o)) => format!("{:.1}x", b / o),
            _ => "-".to_string(),
        };
        println!(
            "| {n} | {} | {} | {} | {} | {} | {} | {} |",
            robot(n, u).estimator.estimate.len(),
            cell(t[0]),
            cell(t[1]),
            cell(t[2]),
            ratio(t[1]),
            ratio(t[2]),
            cell(t[3]),
        );
    }
}

fn main() {
    // a little slack for file-system timestamp granularity
    let since = SystemTime::now() - std::time::Duration::from_secs(1);
    let mut c = Criterion::default().configure_from_args();
    bench_step(&mut c);
    c.final_summary();
    print_summary(since);
}
