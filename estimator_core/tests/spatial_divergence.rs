//! The spatial trajectory fit's divergence test and capture guide (`spatial::trajectory`,
//! module documentation "Divergence" and "Capture", the planar fit's logic shared through
//! `estimator_core::bootstrap`) on the small spatial scenario
//! (`deploy/scenarios/spatial/small.toml`: link2's ten parameters unknown, a 40 kg payload
//! captured at 4 s) with the paper's noise on every channel of the model's own trajectory
//! (seeded draws):
//! - a bootstrap pass at estimates within a factor 2 of the truth is not restarted, whatever its
//!   chi^2 / N did. The test this replaces (chi^2 / N above `HEALTH_DIVERGED` and above the last
//!   pass's, over a window a sixth longer) restarted draw 4 twice at the priors (0.51 in ln off),
//!   its chi^2 / N growing 1.9e4 -> 5.3e4 as the window grew (docs/RESULTS.md);
//! - a fit stalled away from the data is restarted (the equation-error start over the first 50
//!   samples leaves link2 4-5x off, where the Gauss-Newton passes remove less than 10 % of a cost
//!   1000x the noise's: one of these four draws), every restart is one, and every bootstrap
//!   converges by 4 s;
//! - the guide: with link1's mass and izz unknown in both phases (the capture leaves link1 as it
//!   was; link2, the end body the payload lumps into, is never carried), the fit after the
//!   capture matches the data within two passes in 3 of the 4 draws (without the guide, measured
//!   with a temporary switch: in none, 3-9 passes; docs/RESULTS.md), and ends within 1 % (link2)
//!   and 4 sigma (all).

use estimator_core::spatial::trajectory::HEALTH_DIVERGED;
use estimator_core::spatial::SpatialEstimator;
use shared_types::spatial::{SpatialModelFile, SpatialParam, SpatialParamId, SpatialSample};
use shared_types::EstimationMethod;
use std::sync::OnceLock;

#[path = "spatial_common/model_log.rs"]
mod model_log;
#[path = "spatial_common/mod.rs"]
mod spatial_common;
use model_log::model_log;
use spatial_common::{simulated, small_scenario, Normal, PAPER_NOISE};

const SEEDS: [u64; 4] = [1, 2, 3, 4];

/// Largest |ln(estimate / truth)| over the unknown masses and moments of inertia (of `body`,
/// or of every body).
fn worst(est: &SpatialEstimator, truth: &[f64], body: Option<usize>) -> f64 {
    let t = est.trajectory().unwrap();
    t.unknown()
        .iter()
        .filter(|id| matches!(id.param.offset(), 0 | 4 | 5 | 6))
        .filter(|id| body.is_none_or(|b| id.body == b))
        .map(|id| (t.reported()[id.index()] / truth[id.index()]).ln().abs())
        .fold(0.0, f64::max)
}

/// One bootstrap pass: its chi^2 / N, the worst error when it began (the point it judged),
/// whether it restarted the fit.
struct PassRecord {
    health: f64,
    worst: f64,
    restarted: bool,
}

fn trajectory_model() -> SpatialModelFile {
    let mut model = small_scenario().prior_model;
    model.estimator.method = EstimationMethod::Trajectory;
    model.estimator.noise = Some(PAPER_NOISE);
    model
}

/// The first 4 s (before the capture) of draw `seed`: the passes before convergence, the
/// worst error at the end.
fn bootstrap(seed: u64) -> (Vec<PassRecord>, f64) {
    let sc = small_scenario();
    let (all, params) = simulated(&sc);
    let template: Vec<SpatialSample> = all[..400]
        .iter()
        .map(|s| SpatialSample {
            gripper: false,
            ..*s
        })
        .collect();
    let log = model_log(&sc, &template, &params, Some(&mut Normal(seed)));
    let mut model = trajectory_model();
    model.estimator.post_capture = None;
    let truth = &params[0];
    let mut est = SpatialEstimator::new(&model).unwrap();
    let mut passes = Vec::new();
    let (mut done, mut restarts, mut at) = (0, 0, f64::NAN);
    for s in &log {
        est.step(s).unwrap();
        let t = est.trajectory().unwrap();
        if t.passes() != done && !t.converged() {
            passes.push(PassRecord {
                health: t.health().unwrap(),
                worst: at,
                restarted: t.restarts() != restarts,
            });
        }
        if t.passes() != done || t.restarts() != restarts {
            at = worst(&est, truth, None);
        }
        (done, restarts) = (t.passes(), t.restarts());
    }
    assert!(est.trajectory().unwrap().converged(), "seed {seed}");
    (passes, worst(&est, truth, None))
}

fn draws() -> &'static [(Vec<PassRecord>, f64)] {
    static DRAWS: OnceLock<Vec<(Vec<PassRecord>, f64)>> = OnceLock::new();
    DRAWS.get_or_init(|| SEEDS.iter().map(|&seed| bootstrap(seed)).collect())
}

#[test]
fn a_bootstrap_near_the_data_is_not_restarted() {
    // passes of the kind the old test restarted: chi^2 / N above HEALTH_DIVERGED and above the
    // last pass's, at estimates within a factor 2 of the truth
    let mut judged = 0;
    for (&seed, (passes, end)) in SEEDS.iter().zip(draws()) {
        let mut before = f64::INFINITY;
        for pass in passes {
            if pass.worst < 2f64.ln() {
                assert!(
                    !pass.restarted,
                    "seed {seed}: chi^2/N {} at {:.2} in ln",
                    pass.health, pass.worst
                );
                judged += usize::from(pass.health > HEALTH_DIVERGED && pass.health > before);
            }
            before = pass.health;
        }
        assert!(*end < 0.1, "seed {seed}: worst error {end} in ln at 4 s");
    }
    println!("{judged} passes of the kind the old test restarted, kept");
}

#[test]
fn a_fit_stalled_away_from_the_data_is_restarted() {
    let mut caught = 0;
    for (&seed, (passes, end)) in SEEDS.iter().zip(draws()) {
        for pass in passes.iter().filter(|p| p.restarted) {
            assert!(
                pass.worst > 3f64.ln() && pass.health > HEALTH_DIVERGED,
                "seed {seed}: a restart at estimates {:.2} in ln from the truth, chi^2/N {}",
                pass.worst,
                pass.health
            );
            caught += 1;
        }
        assert!(*end < 0.1, "seed {seed}: worst error {end} in ln at 4 s");
    }
    println!("{caught} stalled fits caught");
    assert!(caught >= 1, "no stalled fit caught");
}

#[test]
fn the_bodies_the_capture_leaves_guide_the_bootstrap_after_it() {
    let sc = small_scenario();
    let (all, params) = simulated(&sc);
    let mut model = trajectory_model();
    let mut unknown: Vec<SpatialParamId> = [SpatialParam::Mass, SpatialParam::Izz]
        .iter()
        .map(|p| SpatialParamId::new(1, *p))
        .collect();
    unknown.extend(model.estimator.estimate.iter().copied());
    model.estimator.estimate.clone_from(&unknown);
    model.estimator.post_capture.as_mut().unwrap().estimate = unknown;
    let truth = params.last().unwrap();
    let mut fast = 0;
    for seed in SEEDS {
        let log = model_log(&sc, &all, &params, Some(&mut Normal(seed)));
        let mut est = SpatialEstimator::new(&model).unwrap();
        // passes after the capture until the fit matches the data (converged)
        let (mut after, mut to_match) = (None, None);
        for s in &log {
            let captured = est.step(s).unwrap().captured;
            let t = est.trajectory().unwrap();
            if captured {
                after = Some(t.passes());
            }
            if let (Some(at), None) = (after, to_match) {
                if t.converged() {
                    to_match = Some(t.passes() - at);
                }
            }
        }
        let to_match = to_match.expect("the fit after the capture matched the data");
        println!("seed {seed}: matched {to_match} passes after the capture");
        fast += usize::from(to_match <= 2);
        let link2 = worst(&est, truth, Some(2));
        assert!(link2 < 0.01, "seed {seed}: link2 {link2} in ln off at 8 s");
        let t = est.trajectory().unwrap();
        for (j, id) in t.unknown().iter().enumerate() {
            let (e, sd) = (t.reported()[id.index()] - truth[id.index()], t.sigma(*id));
            assert!(
                sd.is_finite() && e.abs() < 4.0 * sd,
                "seed {seed}: unknown {j} off {e}, sigma {sd}"
            );
        }
    }
    assert!(
        fast >= 3,
        "the fit matched within two passes in {fast} draws"
    );
}
