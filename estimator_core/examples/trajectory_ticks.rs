//! Per-tick cost of `Estimator::step` with `method = "trajectory"` next to the paper's RLS, on
//! the benchmark robots (`benches/support/baselines.rs`: 10 unknowns) with 4 and 8 links: a
//! continuous 60 s stream at 100 Hz, every tick timed; p50 / p99 / max and the CPU share at
//! 100 Hz. Figures for BENCHMARKS.md, not a test (timing depends on the machine's load).
//!
//! `cargo run --release -p estimator_core --example trajectory_ticks -- [ticks]`

#[path = "../benches/support/baselines.rs"]
mod baselines;

use baselines::{robot, samples, Unknowns};
use estimator_core::Estimator;
use shared_types::{EstimationMethod, NoiseConfig};
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let ticks: usize = std::env::args()
        .nth(1)
        .map_or(6000, |a| a.parse().expect("ticks"));
    println!("| robot | method | p50 (us) | p99 (us) | max (us) | mean (us) | CPU at 100 Hz |");
    println!("|---|---|---|---|---|---|---|");
    for links in [4, 8] {
        for method in [EstimationMethod::Rls, EstimationMethod::Trajectory] {
            let mut model = robot(links, Unknowns::Ten);
            model.estimator.method = method;
            model.estimator.noise = Some(NoiseConfig {
                q: 1.745e-4,
                dq: 5.236e-5,
                ddq: 1.0e-4,
                attitude: None,
            });
            if method == EstimationMethod::Rls {
                model.estimator.noise = None;
            }
            let stream = samples(&model, ticks);
            let mut est = Estimator::new(&model).unwrap();
            let mut ns: Vec<u64> = Vec::with_capacity(ticks);
            for s in &stream {
                let t0 = Instant::now();
                black_box(est.step(black_box(s)).unwrap());
                ns.push(t0.elapsed().as_nanos() as u64);
            }
            let mean = ns.iter().sum::<u64>() as f64 / ns.len() as f64;
            ns.sort_unstable();
            let q = |f: f64| ns[((ns.len() - 1) as f64 * f) as usize] as f64 / 1e3;
            println!(
                "| {links} links, {} unknowns | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} % |",
                model.estimator.estimate.len(),
                method.name(),
                q(0.5),
                q(0.99),
                *ns.last().unwrap() as f64 / 1e3,
                mean / 1e3,
                mean / 1e3 / 10_000.0 * 100.0
            );
        }
    }
}
