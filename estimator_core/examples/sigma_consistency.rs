//! Is the estimator's own sigma honest? Monte-Carlo over noise draws: per scenario, the average
//! normalised squared error (ANEES, `(estimate - truth)^2 / sigma^2` averaged over the draws; 1
//! for an honest sigma) per parameter at the given times, with the noise weighting of
//! `[estimator.noise]` and, for comparison, the paper's unit-weight RLS on the same draws.
//!
//! `cargo run --release -p estimator_core --example sigma_consistency -- [--draws N]
//!   [--forgetting L] [--q SD --dq SD --ddq SD] [--at T1,T2,..] scenario.toml ...`
//!
//! Noise: the same 1-sigma white noise on every position, rate and acceleration (defaults:
//! `../shared/NOISE.md`, 0.01 deg, 0.003 deg/s, 1e-4), seeds 1..=N; the scenario's own `[noise]`
//! is replaced by it.

#[path = "../tests/common/monte_carlo.rs"]
mod monte_carlo;

use sensor_sim::Scenario;
use shared_types::NoiseConfig;
use std::path::PathBuf;

fn take(args: &mut Vec<String>, name: &str) -> Option<String> {
    let i = args.iter().position(|a| a == name)?;
    if i + 1 >= args.len() {
        eprintln!("{name}: missing value");
        std::process::exit(2);
    }
    let v = args.remove(i + 1);
    args.remove(i);
    Some(v)
}

fn number(args: &mut Vec<String>, name: &str, default: f64) -> f64 {
    take(args, name).map_or(default, |v| {
        v.parse().unwrap_or_else(|_| {
            eprintln!("{name} {v}: not a number");
            std::process::exit(2)
        })
    })
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let draws = number(&mut args, "--draws", 50.0) as u64;
    let forgetting = take(&mut args, "--forgetting").map(|v| v.parse::<f64>().unwrap());
    let noise = NoiseConfig {
        q: number(&mut args, "--q", 0.01_f64.to_radians()),
        dq: number(&mut args, "--dq", 0.003_f64.to_radians()),
        ddq: number(&mut args, "--ddq", 1.0e-4),
        attitude: None,
    };
    let at: Option<Vec<f64>> =
        take(&mut args, "--at").map(|v| v.split(',').map(|t| t.parse().unwrap()).collect());
    let scenarios: Vec<PathBuf> = if args.is_empty() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios");
        ["case2_postcapture_medium", "case1_precapture"]
            .iter()
            .map(|n| dir.join(format!("{n}.toml")))
            .collect()
    } else {
        args.iter().map(PathBuf::from).collect()
    };
    println!(
        "noise: q {:.3e}, dq {:.3e}, ddq {:.3e} on every coordinate; {draws} draws (seeds 1..={draws})",
        noise.q, noise.dq, noise.ddq
    );
    for path in scenarios {
        let sc = Scenario::load(&path).unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(1)
        });
        let truth = monte_carlo::truth_run(&sc);
        let end = truth.last().unwrap().t;
        let times = at.clone().unwrap_or_else(|| vec![end / 3.0, end]);
        let mut weighted = sc.prior_model();
        if let Some(l) = forgetting {
            weighted.estimator.forgetting = l;
        }
        let mut plain = weighted.clone();
        weighted.estimator.noise = Some(noise);
        plain.estimator.noise = None;
        let w = monte_carlo::consistency(&weighted, &truth, &noise, 1..=draws, &times);
        let p = monte_carlo::consistency(&plain, &truth, &noise, 1..=draws, &times);
        let per_step = |model: &shared_types::ModelFile| {
            let mut sensors =
                sensor_sim::sensors::Sensors::new(monte_carlo::uniform_noise(1, &noise));
            let measured: Vec<_> = truth.iter().map(|t| sensors.measure(&t.sample)).collect();
            let mut est = estimator_core::Estimator::new(model).unwrap();
            let start = std::time::Instant::now();
            for s in &measured {
                est.step(s).unwrap();
            }
            start.elapsed().as_secs_f64() * 1e6 / measured.len() as f64
        };
        println!(
            "\n{} (lambda {}): {:.1} us per step noise-weighted, {:.1} us unweighted",
            sc.name,
            weighted.estimator.forgetting,
            per_step(&weighted),
            per_step(&plain)
        );
        println!(
            "| t (s) | compensated | parameter | ANEES | mean error % | RMS error % | mean sigma % | max abs(e)/sigma | unweighted RLS: ANEES | RMS error % | mean sigma % |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|");
        for (k, t) in w.times.iter().enumerate() {
            for (a, b) in w.stats[k].iter().zip(&p.stats[k]) {
                if a.draws == 0 {
                    continue;
                }
                println!(
                    "| {t:.2} | {:.0}% | {} | {:.2} | {:+.3} | {:.3} | {:.3} | {:.1} | {:.3e} | {:.3} | {:.3} |",
                    w.compensated[k] * 100.0,
                    a.name,
                    a.anees(),
                    a.bias() * 100.0,
                    a.rms() * 100.0,
                    a.mean_sigma() * 100.0,
                    a.worst_z,
                    b.anees(),
                    b.rms() * 100.0,
                    b.mean_sigma() * 100.0,
                );
            }
        }
    }
}
