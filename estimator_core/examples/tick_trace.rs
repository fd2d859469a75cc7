//! The trajectory fit's ticks on the stream of `benches/trajectory_tick.rs` with their counts:
//! `tick_trace [links] [ticks]` prints the wall-time p50 / p90 / p99 / max, the ticks by their
//! samples' mean RK4 sub-steps, every 250th tick's health, passes, restarts and worst
//! `|ln(theta / truth)|` (stderr), and the 60 slowest ticks with the passes, restarts, samples
//! stepped and sub-steps taken in them (a start's simulations in `choose_start` are samples
//! stepped too: a tick of hundreds of them ran it); `CSV=file` writes every tick
//! (`tick,us,passes,restarts,steps,substeps`). A diagnostic, not a benchmark (BENCHMARKS.md
//! section 5).

#[path = "../benches/support/baselines.rs"]
mod baselines;

use baselines::{robot, samples, Unknowns};
use estimator_core::Estimator;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let links: usize = args.next().map_or(8, |a| a.parse().expect("links"));
    let ticks: usize = args.next().map_or(6000, |a| a.parse().expect("ticks"));
    let mut model = robot(links, Unknowns::Ten);
    model.estimator.method = shared_types::EstimationMethod::Trajectory;
    model.estimator.noise = Some(shared_types::NoiseConfig {
        q: 1.745e-4,
        dq: 5.236e-5,
        ddq: 1.0e-4,
        attitude: None,
    });
    let stream = samples(&model, ticks);
    let truth = baselines::truth(links);
    let mut est = Estimator::new(&model).expect("bench model estimates");
    // (us, tick, passes, restarts, steps, substeps)
    let mut rows = Vec::with_capacity(ticks);
    let mut by_substeps = [0u64; 9];
    for (i, s) in stream.iter().enumerate() {
        let t = est.trajectory().expect("trajectory method");
        let (p0, r0, (st0, ss0)) = (t.passes(), t.restarts(), t.substep_counts());
        let t0 = Instant::now();
        est.step(s).expect("bench sample accepted");
        let us = t0.elapsed().as_secs_f64() * 1e6;
        let t = est.trajectory().expect("trajectory method");
        let (st, ss) = t.substep_counts();
        let (steps, substeps) = (st - st0, ss - ss0);
        if steps > 0 && steps <= 8 {
            let mean = (substeps as f64 / steps as f64).round() as usize;
            by_substeps[mean.min(8)] += 1;
        }
        if i % 250 == 0 {
            let th = t.theta();
            let worst = t
                .unknown()
                .iter()
                .map(|&c| (th[c] / truth[c]).ln().abs())
                .fold(0.0f64, f64::max);
            eprintln!(
                "tick {i} health {:?} converged {} passes {} restarts {} worst |ln(theta/truth)| {worst:.3}",
                t.health(),
                t.converged(),
                t.passes(),
                t.restarts()
            );
        }
        rows.push((us, i, t.passes() - p0, t.restarts() - r0, steps, substeps));
    }
    if let Ok(path) = std::env::var("CSV") {
        let text: String = rows
            .iter()
            .map(|r| format!("{},{:.1},{},{},{},{}\n", r.1, r.0, r.2, r.3, r.4, r.5))
            .collect();
        std::fs::write(&path, text).expect("CSV written");
    }
    let mut sorted: Vec<f64> = rows.iter().map(|r| r.0).collect();
    sorted.sort_by(f64::total_cmp);
    let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f).round() as usize];
    println!(
        "p50 {:.0} p90 {:.0} p99 {:.0} max {:.0} us",
        q(0.5),
        q(0.9),
        q(0.99),
        q(1.0)
    );
    println!(
        "ticks by their samples' mean sub-steps 0..=8 (ticks of 1-8 samples): {by_substeps:?}"
    );
    let (steps, substeps) = est
        .trajectory()
        .expect("trajectory method")
        .substep_counts();
    println!(
        "samples stepped {steps}, sub-steps {substeps}, mean {:.3}",
        substeps as f64 / steps as f64
    );
    rows.sort_by(|a, b| b.0.total_cmp(&a.0));
    for r in rows.iter().take(60) {
        println!(
            "tick {:5} {:8.0} us passes +{} restarts +{} samples stepped {} sub-steps {}",
            r.1, r.0, r.2, r.3, r.4, r.5
        );
    }
}
