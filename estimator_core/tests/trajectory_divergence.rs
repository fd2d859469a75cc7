//! The trajectory estimator's divergence test (`trajectory::TrajectoryEstimator`, module
//! documentation "Divergence") on the NOISE.md setting (`trajectory_paper_60s`: the paper robot
//! from rest, all 10 IPs unknown from guesses 20-35 % off, seeded white noise): a bootstrap
//! whose window grows while its fit moves towards the data is not restarted, and a fit that
//! runs away from the data is. Before the test judged the same samples, a pass whose chi^2 / N
//! exceeded `HEALTH_DIVERGED` and the last pass's (over a window a sixth shorter) restarted the
//! fit, 0-6 times per draw (docs/RESULTS.md).

mod common;

use estimator_core::trajectory::HEALTH_DIVERGED;
use estimator_core::Estimator;
use sensor_sim::sensors::Sensors;
use sensor_sim::Scenario;
use shared_types::MAX_PARAMS;
use std::path::Path;
use std::sync::OnceLock;

/// One bootstrap pass of a draw: the fit's health, its worst |ln(estimate / truth)| when the
/// pass began (the point the pass judged), and whether it restarted the fit.
struct PassRecord {
    health: f64,
    worst: f64,
    restarted: bool,
}

/// The first 8 s of `trajectory_paper_60s` with the noise of seed `seed`: the passes before
/// convergence, and the worst |ln(estimate / truth)| at the end.
fn bootstrap(seed: u64) -> (Vec<PassRecord>, f64) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/trajectory_paper_60s.toml");
    let mut sc = Scenario::load(&path).unwrap();
    sc.n_outputs = 801;
    let clean: Vec<_> = common::monte_carlo::truth_run(&sc)
        .iter()
        .map(|t| t.sample)
        .collect();
    let prior = sc.prior_model();
    let mut truth = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut truth);
    let worst = |est: &Estimator| {
        est.unknown()
            .iter()
            .map(|&c| (est.theta()[c] / truth[c]).ln().abs())
            .fold(0.0, f64::max)
    };
    let noise = prior.estimator.noise.unwrap();
    let mut sensors = Sensors::new(common::monte_carlo::uniform_noise(seed, &noise));
    let mut est = Estimator::new(&prior).unwrap();
    let mut passes = Vec::new();
    let (mut done, mut restarts, mut at) = (0, 0, f64::NAN);
    for s in &clean {
        est.step(&sensors.measure(s)).unwrap();
        let t = est.trajectory().unwrap();
        if t.passes() != done && !t.converged() {
            passes.push(PassRecord {
                health: t.health().unwrap(),
                worst: at,
                restarted: t.restarts() != restarts,
            });
        }
        if t.passes() != done || t.restarts() != restarts {
            at = worst(&est);
        }
        (done, restarts) = (t.passes(), t.restarts());
    }
    assert!(est.trajectory().unwrap().converged(), "seed {seed}");
    (passes, worst(&est))
}

const SEEDS: [u64; 2] = [1, 2];

/// The draws of [`SEEDS`], run once for both tests.
fn draws() -> &'static [(Vec<PassRecord>, f64)] {
    static DRAWS: OnceLock<Vec<(Vec<PassRecord>, f64)>> = OnceLock::new();
    DRAWS.get_or_init(|| SEEDS.iter().map(|&seed| bootstrap(seed)).collect())
}

#[test]
fn a_growing_window_whose_fit_moves_towards_the_data_is_not_restarted() {
    // passes the old test restarted: chi^2 / N above HEALTH_DIVERGED and above the last
    // pass's, at estimates within a factor 2 of the truth
    let mut judged = 0;
    for (&seed, (passes, end)) in SEEDS.iter().zip(draws()) {
        let end = *end;
        for w in passes.windows(2) {
            let (last, pass) = (&w[0], &w[1]);
            if pass.health > HEALTH_DIVERGED && pass.health > last.health && pass.worst < 2f64.ln()
            {
                judged += 1;
                assert!(
                    !pass.restarted,
                    "seed {seed}: chi^2/N {} at {:.2} in ln",
                    pass.health, pass.worst
                );
            }
        }
        assert!(end < 0.25, "seed {seed}: worst error {end} in ln at 8 s");
    }
    assert!(judged >= 1, "no pass of the kind the old test restarted");
}

#[test]
fn a_fit_running_away_from_the_data_is_restarted() {
    // the equation-error start over the first 50 samples has link1.izz 30-130x off: the
    // Gauss-Newton passes from there stall far from the data (or walk link1.izz to 1e-3x)
    let mut caught = 0;
    for (&seed, (passes, end)) in SEEDS.iter().zip(draws()) {
        let end = *end;
        for pass in passes.iter().filter(|p| p.restarted) {
            assert!(
                pass.worst > 5f64.ln(),
                "seed {seed}: a restart at estimates {:.2} in ln from the truth",
                pass.worst
            );
            caught += 1;
        }
        assert!(end < 0.25, "seed {seed}: worst error {end} in ln at 8 s");
    }
    assert!(caught >= SEEDS.len(), "{caught} runaways caught");
}
