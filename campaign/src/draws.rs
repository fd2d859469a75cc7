//! The Monte-Carlo draws: the scenario simulated once without noise, then for each seed the
//! scenario's sensor noise drawn afresh and every method run on the same measured samples.
//!
//! Sensor noise is measurement noise: it does not change the motion, and `sensor_sim`'s sensors
//! draw it from one ChaCha8 stream per run in a fixed order. So the noise-free run plus
//! `Sensors::new(noise with seed s)` gives exactly the samples `sensor_sim simulate` writes for
//! seed s (tested), without integrating the dynamics again per draw.
//!
//! Parallelism: `std::thread::scope` with a shared draw counter. A draw (every method over the
//! whole run) takes 0.1-10 s, so a counter balances the load as well as rayon's work stealing
//! would, without another dependency; each draw's result goes to its own slot and the sums are
//! taken in seed order afterwards, so the figures do not depend on `--jobs`.

use crate::method::{Method, MethodEstimator};
use crate::settle::{SettleSpec, Tracker};
use crate::stats::DrawError;
use estimator_core::StepError;
use sensor_sim::sensors::{NoiseModel, Sensors};
use sensor_sim::{Scenario, SimError, Simulator, Truth};
use shared_types::ParamId;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// The noise-free run of a scenario: every sample with the true parameters at its instant.
pub fn truth_run(sc: &Scenario) -> Result<Vec<Truth>, SimError> {
    let mut quiet = sc.clone();
    quiet.noise = NoiseModel::none(0);
    Simulator::new(&quiet)?
        .map(|o| o.map(|o| o.truth))
        .collect()
}

/// The true value of a parameter at a sample.
pub fn true_value(truth: &Truth, id: ParamId) -> f64 {
    truth.value(id)
}

/// One method ready to run: its estimator (cloned fresh per draw) and reported parameters.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub method: Method,
    pub estimator: MethodEstimator,
    pub params: Vec<ParamId>,
    pub names: Vec<String>,
}

/// One draw's errors at the evaluation times: `[method][time][parameter]`, None where the
/// parameter is held known at that time.
pub type AtTimes = Vec<Vec<Vec<Option<DrawError>>>>;

/// What one draw found.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawResult {
    pub at_times: AtTimes,
    /// with a [`SettleSpec`]: `[method][tracked parameter]` the row from which the error
    /// stayed within the accuracy (`settle`), None if it never did; empty without one
    pub settled: Vec<Vec<Option<usize>>>,
}

/// A draw that failed.
#[derive(Debug, Clone, thiserror::Error)]
#[error("seed {seed}, method {method}: sample at t = {t} s refused: {source}")]
pub struct DrawFailed {
    pub seed: u64,
    pub method: Method,
    pub t: f64,
    pub source: StepError,
}

/// What a draw evaluates.
#[derive(Debug, Clone, Copy)]
pub struct Evaluation<'a> {
    /// the evaluation rows (indices into the truth, ascending)
    pub rows: &'a [usize],
    /// the time to an accuracy: every method then runs to the end of the run and its tracked
    /// parameters' errors are followed at every sample
    pub settle: Option<&'a SettleSpec>,
}

/// Runs every method on the samples of one seed.
pub fn draw(
    seed: u64,
    noise: &NoiseModel,
    methods: &[Prepared],
    truth: &[Truth],
    eval: Evaluation<'_>,
) -> Result<DrawResult, DrawFailed> {
    let Evaluation { rows, settle } = eval;
    let last = match settle {
        Some(_) => truth.len().saturating_sub(1),
        None => rows.iter().copied().max().unwrap_or(0),
    };
    let mut out = Vec::with_capacity(methods.len());
    let mut settled = Vec::new();
    for (k, m) in methods.iter().enumerate() {
        let tracked: &[usize] = settle.map_or(&[], |s| &s.tracked[k]);
        let mut tracker = Tracker::new(tracked.len());
        let mut sensors = Sensors::new(NoiseModel { seed, ..*noise });
        let mut est = m.estimator.clone();
        let mut per_time = Vec::with_capacity(rows.len());
        for (i, tr) in truth.iter().enumerate().take(last + 1) {
            let sample = sensors.measure(&tr.sample);
            est.step(&sample).map_err(|source| DrawFailed {
                seed,
                method: m.method,
                t: sample.t,
                source,
            })?;
            if let Some(spec) = settle {
                for (n, &j) in tracked.iter().enumerate() {
                    let truth_j = true_value(tr, m.params[j]);
                    tracker.add(spec, n, i, est.estimates()[j], truth_j);
                }
            }
            for _ in rows.iter().filter(|&&r| r == i) {
                per_time.push(
                    m.params
                        .iter()
                        .enumerate()
                        .map(|(j, id)| {
                            let sigma = est.sigmas()[j];
                            // sigma exactly 0: held known at this row (sigmas.csv convention)
                            (sigma != 0.0).then(|| DrawError {
                                error: est.estimates()[j] - true_value(tr, *id),
                                sigma,
                            })
                        })
                        .collect(),
                );
            }
        }
        out.push(per_time);
        if let Some(spec) = settle {
            settled.push(tracker.settled(spec, last + 1));
        }
    }
    Ok(DrawResult {
        at_times: out,
        settled,
    })
}

/// Runs [`draw`] for every seed on `jobs` threads; results in seed order. `progress` gets
/// (draws done, draws in all, seed just done, seconds since start) after every draw. The first
/// failure (in seed order) stops the campaign.
pub fn run_draws(
    seeds: &[u64],
    jobs: usize,
    noise: &NoiseModel,
    methods: &[Prepared],
    truth: &[Truth],
    eval: Evaluation<'_>,
    progress: &(dyn Fn(usize, usize, u64, f64) + Sync),
) -> Result<Vec<DrawResult>, DrawFailed> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let slots: Mutex<Vec<Option<Result<DrawResult, DrawFailed>>>> =
        Mutex::new(vec![None; seeds.len()]);
    let start = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(seeds.len().max(1)) {
            s.spawn(|| loop {
                if failed.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&seed) = seeds.get(i) else { break };
                let r = draw(seed, noise, methods, truth, eval);
                if r.is_err() {
                    failed.store(true, Ordering::Relaxed);
                }
                slots.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(r);
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(n, seeds.len(), seed, start.elapsed().as_secs_f64());
            });
        }
    });
    let slots = slots.into_inner().unwrap_or_else(|p| p.into_inner());
    let mut out = Vec::with_capacity(seeds.len());
    for r in slots.into_iter().flatten() {
        out.push(r?);
    }
    Ok(out)
}
