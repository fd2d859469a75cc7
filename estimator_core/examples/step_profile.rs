//! Runs `Estimator::step` in a loop for profiling (callgrind / perf):
//! `step_profile [links] [steps] [noise|trajectory]`, paper robot with 10 unknowns (all for
//! fewer than 5 bodies); a third argument `noise` adds `[estimator.noise]` (the noise-weighted
//! step), `trajectory` also sets `method = "trajectory"` on one continuous stream of `steps`
//! samples (the stream of `benches/trajectory_tick.rs`; the others repeat 1000 samples).
//! `valgrind --tool=callgrind target/release/examples/step_profile 4 20000`

#[path = "../benches/support/baselines.rs"]
mod baselines;

use baselines::{robot, samples, Unknowns};
use estimator_core::Estimator;
use std::hint::black_box;

fn main() {
    let mut args = std::env::args().skip(1);
    let links: usize = args.next().map_or(4, |a| a.parse().expect("links"));
    let steps: usize = args.next().map_or(20_000, |a| a.parse().expect("steps"));
    let mut model = robot(links, Unknowns::Ten);
    let mode = args.next();
    let trajectory = mode.as_deref() == Some("trajectory");
    if trajectory {
        model.estimator.method = shared_types::EstimationMethod::Trajectory;
    }
    if trajectory || mode.as_deref() == Some("noise") {
        model.estimator.noise = Some(shared_types::NoiseConfig {
            q: 1.745e-4,
            dq: 5.236e-5,
            ddq: 1.0e-4,
            attitude: None,
        });
    }
    let stream = samples(&model, if trajectory { steps.max(1) } else { 1000 });
    let mut est = Estimator::new(&model).unwrap();
    for i in 0..steps {
        black_box(est.step(black_box(&stream[i % stream.len()])).unwrap());
    }
    println!("{:?}", est.estimates());
}
