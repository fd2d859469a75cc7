//! Monte-Carlo consistency of the estimator's own sigma: one scenario simulated once without
//! noise, then seeded white noise (the same levels on every coordinate, as `[estimator.noise]`
//! describes it) drawn again for every seed, and the normalised estimation error
//! `(estimate - truth)^2 / sigma^2` averaged over the draws (ANEES per parameter: 1 for an
//! honest sigma). Shared by `tests/sigma_consistency.rs` and `examples/sigma_consistency.rs`.

#![allow(dead_code)]

use estimator_core::Estimator;
use sensor_sim::sensors::{NoiseModel, Sensors};
use sensor_sim::{Scenario, Simulator, Truth};
use shared_types::{ModelFile, NoiseConfig, MAX_DOF};

/// White noise of these 1-sigma levels on every position, rate and acceleration.
pub fn uniform_noise(seed: u64, n: &NoiseConfig) -> NoiseModel {
    NoiseModel {
        seed,
        position: [n.q; MAX_DOF],
        rate: [n.dq; MAX_DOF],
        acceleration: [n.ddq; MAX_DOF],
    }
}

/// The noise-free run of a scenario: every sample with the true parameters at its instant.
pub fn truth_run(sc: &Scenario) -> Vec<Truth> {
    let mut quiet = sc.clone();
    quiet.noise = NoiseModel::none(0);
    Simulator::new(&quiet)
        .unwrap()
        .map(|o| o.unwrap().truth)
        .collect()
}

/// Per parameter, over the draws at one evaluation time.
#[derive(Debug, Clone, Default)]
pub struct ParamStats {
    pub name: String,
    pub draws: usize,
    /// sum of (e / sigma)^2
    pub nees: f64,
    /// sums of the relative error and its square
    pub rel_err: f64,
    pub rel_err2: f64,
    /// sum of the relative sigma
    pub rel_sigma: f64,
    /// largest |e| / sigma
    pub worst_z: f64,
}

impl ParamStats {
    pub fn anees(&self) -> f64 {
        self.nees / self.draws as f64
    }
    pub fn bias(&self) -> f64 {
        self.rel_err / self.draws as f64
    }
    pub fn rms(&self) -> f64 {
        (self.rel_err2 / self.draws as f64).sqrt()
    }
    pub fn mean_sigma(&self) -> f64 {
        self.rel_sigma / self.draws as f64
    }
}

/// Statistics at each of the evaluation times (the sample nearest to each).
#[derive(Debug, Clone)]
pub struct Consistency {
    pub times: Vec<f64>,
    pub stats: Vec<Vec<ParamStats>>,
    /// per evaluation time, the fraction of the draws whose estimate was bias-compensated
    pub compensated: Vec<f64>,
}

/// Runs `model` over `truth` with fresh noise for each seed and collects the statistics.
pub fn consistency(
    model: &ModelFile,
    truth: &[Truth],
    noise: &NoiseConfig,
    seeds: impl Iterator<Item = u64>,
    times: &[f64],
) -> Consistency {
    let rows: Vec<usize> = times
        .iter()
        .map(|&at| {
            truth
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1.t - at).abs().total_cmp(&(b.1.t - at).abs()))
                .unwrap()
                .0
        })
        .collect();
    let probe = Estimator::new(model).unwrap();
    let ids = probe.reported_params().to_vec();
    let blank: Vec<ParamStats> = ids
        .iter()
        .map(|id| ParamStats {
            name: model.robot.param_name(*id).to_string(),
            ..ParamStats::default()
        })
        .collect();
    let mut stats = vec![blank; rows.len()];
    let (mut compensated, mut evaluated) = (vec![0usize; rows.len()], 0usize);
    for seed in seeds {
        let mut sensors = Sensors::new(uniform_noise(seed, noise));
        let mut est = Estimator::new(model).unwrap();
        for (i, tr) in truth.iter().enumerate() {
            est.step(&sensors.measure(&tr.sample)).unwrap();
            let Some(at) = rows.iter().position(|&r| r == i) else {
                continue;
            };
            if at == 0 {
                evaluated += 1;
            }
            if est.bias_compensation().is_some_and(|bc| bc.compensated()) {
                compensated[at] += 1;
            }
            for (j, id) in ids.iter().enumerate() {
                let sigma = est.sigmas()[j];
                if sigma == 0.0 {
                    continue; // held known in this phase
                }
                let true_value = tr.value(*id);
                let e = est.estimates()[j] - true_value;
                let s = &mut stats[at][j];
                s.draws += 1;
                s.nees += (e / sigma).powi(2);
                s.rel_err += e / true_value;
                s.rel_err2 += (e / true_value).powi(2);
                s.rel_sigma += sigma / true_value;
                s.worst_z = s.worst_z.max((e / sigma).abs());
            }
        }
    }
    Consistency {
        times: rows.iter().map(|&r| truth[r].t).collect(),
        stats,
        compensated: compensated
            .iter()
            .map(|&c| c as f64 / evaluated.max(1) as f64)
            .collect(),
    }
}
