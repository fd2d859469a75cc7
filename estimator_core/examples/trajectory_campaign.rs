//! The trajectory estimator against the Cramer-Rao bound over noise draws (issue 10's goal):
//! per parameter, its RMS error over the draws, the bound (`estimator_core::crb`, on the
//! noise-free run at the true values), their ratio and the ANEES of its own sigma (over the
//! draws that report one; "(k/N)": only k of the N did, the others withheld it), at the given
//! times. Prints a markdown table (docs/RESULTS.md).
//!
//! `cargo run --release -p estimator_core --example trajectory_campaign -- [--draws N]
//!   [--ddq SD] [--at T1,T2,..] scenario.toml`
//!
//! Noise: white, the levels of the scenario's `[estimator] noise` on every coordinate (as
//! `[estimator.noise]` describes it; `--ddq` replaces the acceleration level in both), seeds
//! 1..=N, two threads. `--batch`: the batch maximum-likelihood fit (`output_error::fit`) of the
//! samples up to each time instead, started at the true values (the global optimum; from the
//! guesses a batch fit of 10 s can end in a local one), its sigma from the information at its
//! solution.

#[path = "../tests/common/monte_carlo.rs"]
mod monte_carlo;

use estimator_core::output_error::{self, OutputModel, Pass};
use estimator_core::{crb, Estimator};
use sensor_sim::sensors::Sensors;
use sensor_sim::Scenario;
use shared_types::MAX_PARAMS;
use std::path::Path;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let batch = args
        .iter()
        .position(|a| a == "--batch")
        .map(|i| args.remove(i))
        .is_some();
    let mut take = |name: &str| {
        let i = args.iter().position(|a| a == name)?;
        let v = args.remove(i + 1);
        args.remove(i);
        Some(v)
    };
    let draws: u64 = take("--draws").map_or(20, |v| v.parse().expect("--draws"));
    let ddq: Option<f64> = take("--ddq").map(|v| v.parse().expect("--ddq"));
    let at: Vec<f64> = take("--at").map_or(vec![10.0, 30.0, 60.0], |v| {
        v.split(',').map(|x| x.parse().expect("--at")).collect()
    });
    let path = args.first().expect("scenario.toml");
    let sc = Scenario::load(Path::new(path)).unwrap_or_else(|e| panic!("{e}"));
    let mut prior = sc.prior_model();
    if let (Some(sd), Some(n)) = (ddq, prior.estimator.noise.as_mut()) {
        n.ddq = sd;
    }
    let noise = prior
        .estimator
        .noise
        .expect("the scenario's [estimator] needs noise");
    let mut truth_model = prior.clone();
    truth_model.robot = sc.robot.clone();
    let clean: Vec<_> = monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let bound = crb::bound(&truth_model, &clean, 1.0).unwrap();
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    // the reported truth (mass, izz about the CoM, the CoM itself) of the true robot
    let geometry = sc.robot.geometry();
    let truth_of = |id: shared_types::ParamId| {
        estimator_core::barycentric::reported_value(&theta, geometry.com[id.body], id)
    };
    let rows: Vec<usize> = at
        .iter()
        .map(|t| {
            clean
                .iter()
                .position(|s| s.t >= t - 1e-9)
                .unwrap_or(clean.len() - 1)
        })
        .collect();
    let n = prior.estimator.reported_params().len();
    let fit_run = |seed: u64| -> Vec<Vec<(f64, f64)>> {
        let mut sensors = Sensors::new(monte_carlo::uniform_noise(seed, &noise));
        let noisy: Vec<_> = clean.iter().map(|s| sensors.measure(s)).collect();
        let cfg = &prior.estimator;
        let unknown: Vec<usize> = cfg.estimate.iter().map(|id| id.index()).collect();
        let ids = cfg.reported_params();
        rows.iter()
            .map(|&k| {
                let mut m =
                    OutputModel::new(&prior.robot.geometry(), &unknown, &noise, cfg.force_hold_s);
                let f = output_error::fit(&mut m, &noisy[..=k], &theta, 50, 3).unwrap();
                let mut pass = Pass::new();
                pass.begin(&m, &f.x0);
                for j in 0..=k {
                    pass.take(&mut m, &f.theta, &noisy[..=k], j, true).unwrap();
                }
                let mut ls = [0.0; MAX_PARAMS];
                pass.info.trailing_sigmas(m.nx(), &mut ls[..unknown.len()]);
                eprintln!(
                    "draw {seed} at {:.0} s: chi2/row {:.3}",
                    clean[k].t, f.chi2_per_row
                );
                (0..n)
                    .map(|i| {
                        let c = ids[i].index();
                        let j = unknown.iter().position(|&u| u == c).unwrap();
                        (f.theta[c] - theta[c], f.theta[c] * ls[j])
                    })
                    .collect()
            })
            .collect()
    };
    let run = |seed: u64| -> Vec<Vec<(f64, f64)>> {
        if batch {
            return fit_run(seed);
        }
        let mut sensors = Sensors::new(monte_carlo::uniform_noise(seed, &noise));
        let mut est = Estimator::new(&prior).unwrap();
        let mut out = Vec::new();
        for (k, s) in clean.iter().enumerate() {
            est.step(&sensors.measure(s)).unwrap();
            if rows.contains(&k) {
                let ids = est.reported_params().to_vec();
                out.push(
                    (0..n)
                        .map(|i| (est.estimates()[i] - truth_of(ids[i]), est.sigmas()[i]))
                        .collect(),
                );
            }
        }
        let worst = out.last().map_or(0.0, |r: &Vec<(f64, f64)>| {
            let ids = est.reported_params();
            (0..n).fold(0.0f64, |w, i| w.max((r[i].0 / truth_of(ids[i])).abs()))
        });
        eprintln!(
            "draw {seed}: worst error at the end {:.3} %, {} restarts, health {:.2}",
            100.0 * worst,
            est.trajectory().map_or(0, |t| t.restarts()),
            est.health().unwrap_or(f64::NAN)
        );
        out
    };
    let results: Vec<Vec<Vec<(f64, f64)>>> = std::thread::scope(|scope| {
        let a = scope.spawn(|| (1..=draws).step_by(2).map(run).collect::<Vec<_>>());
        let b = scope.spawn(|| (2..=draws).step_by(2).map(run).collect::<Vec<_>>());
        let mut all = a.join().unwrap();
        all.extend(b.join().unwrap());
        all
    });
    println!(
        "{}: {draws} draws, noise q {:e} / dq {:e} / ddq {:e}",
        sc.name, noise.q, noise.dq, noise.ddq
    );
    println!();
    print!("| parameter |");
    for t in &at {
        print!(" RMS {t} s (%) | bound (%) | ratio | ANEES |");
    }
    println!();
    println!("|---|{}", "---|---|---|---|".repeat(at.len()));
    let ids = prior.estimator.reported_params();
    for i in 0..n {
        let truth = truth_of(ids[i]);
        print!("| {} |", prior.robot.param_name(ids[i]));
        for (r, &k) in rows.iter().enumerate() {
            let b = bound
                .rows
                .iter()
                .find(|b| b.t >= clean[k].t - 1e-9)
                .unwrap_or(bound.rows.last().unwrap())
                .output_error[i];
            let rms = (results.iter().map(|d| d[r][i].0.powi(2)).sum::<f64>()
                / results.len() as f64)
                .sqrt();
            // over the draws that report a sigma (a withheld one is infinite: counted, "(k/N)")
            let known: Vec<f64> = results
                .iter()
                .filter(|d| d[r][i].1.is_finite())
                .map(|d| (d[r][i].0 / d[r][i].1).powi(2))
                .collect();
            let anees = if known.is_empty() {
                "-".to_string()
            } else {
                format!("{:.2}", known.iter().sum::<f64>() / known.len() as f64)
            };
            let count = if known.len() < results.len() {
                format!(" ({}/{})", known.len(), results.len())
            } else {
                String::new()
            };
            print!(
                " {:.4} | {:.4} | {:.2} | {anees}{count} |",
                100.0 * rms / truth,
                100.0 * b / truth,
                rms / b,
            );
        }
        println!();
    }
}
