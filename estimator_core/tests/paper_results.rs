//! The paper's results (PAPER.md "Runs"), reproduced on data from the independent
//! Newton-Euler simulator (`sensor_sim`) with the scenario files in `deploy/scenarios/`.
//! Each bound is close to what is achieved (docs/RESULTS.md): on noise-free data, which are
//! deterministic, 3-10x the measured error (in the comment above each assert); on noisy data,
//! over several seeds, with the margin their spread over seeds needs. The paper's claims are
//! the looser statements these imply.

use estimator_core::{Estimator, Phase};
use sensor_sim::{Scenario, SimOutput, Simulator};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

/// One row per sample: time, relative error of every reported parameter against the truth.
struct Run {
    names: Vec<String>,
    t: Vec<f64>,
    rel_err: Vec<Vec<f64>>,
    estimates: Vec<Vec<f64>>,
    capture_time: Option<f64>,
}

fn run(name: &str) -> Run {
    run_with(name, |_| {})
}

fn run_with(name: &str, configure: impl Fn(&mut shared_types::ModelFile)) -> Run {
    run_scenario(&scenario(name), &configure, f64::INFINITY)
}

/// Simulates and estimates `sc` up to time `until`.
fn run_scenario(
    sc: &Scenario,
    configure: &impl Fn(&mut shared_types::ModelFile),
    until: f64,
) -> Run {
    let mut model = sc.prior_model();
    configure(&mut model);
    let mut est = Estimator::new(&model).unwrap();
    let ids = est.reported_params().to_vec();
    let mut out = Run {
        names: ids
            .iter()
            .map(|id| model.robot.param_name(*id).to_string())
            .collect(),
        t: Vec::new(),
        rel_err: Vec::new(),
        estimates: Vec::new(),
        capture_time: None,
    };
    for o in Simulator::new(sc).unwrap() {
        let SimOutput { sample, truth } = o.unwrap();
        if sample.t > until + 1e-9 {
            break;
        }
        if est.step(&sample).unwrap().captured_now {
            out.capture_time = Some(sample.t);
        }
        let err = ids
            .iter()
            .zip(est.estimates())
            .map(|(id, e)| {
                let true_value = truth.value(*id);
                ((e - true_value) / true_value).abs()
            })
            .collect();
        out.t.push(sample.t);
        out.rel_err.push(err);
        out.estimates.push(est.estimates().to_vec());
    }
    assert_eq!(
        est.phase() == Phase::PostCapture,
        out.capture_time.is_some()
    );
    out
}

impl Run {
    /// Largest error of each parameter over the samples with t in [from, to].
    fn worst(&self, from: f64, to: f64) -> Vec<(String, f64)> {
        self.names
            .iter()
            .enumerate()
            .map(|(j, n)| {
                let window: Vec<f64> = self
                    .t
                    .iter()
                    .zip(&self.rel_err)
                    .filter(|(t, _)| **t >= from - 1e-9 && **t <= to + 1e-9)
                    .map(|(_, e)| e[j])
                    .collect();
                // an empty window would pass any bound
                assert!(!window.is_empty(), "no sample in t = [{from}, {to}] s");
                (n.clone(), window.into_iter().fold(0.0, f64::max))
            })
            .collect()
    }

    fn assert_within(&self, params: &[&str], tol: f64, from: f64, to: f64) {
        self.assert_within_except(params, &[], tol, from, to);
    }

    /// Like `assert_within` for `params` (all if empty) but those in `except`.
    fn assert_within_except(&self, params: &[&str], except: &[&str], tol: f64, from: f64, to: f64) {
        for (n, worst) in self.worst(from, to) {
            let selected = params.is_empty() || params.contains(&n.as_str());
            if selected && !except.contains(&n.as_str()) {
                assert!(
                    worst < tol,
                    "{n}: error {:.4}% in t = [{from}, {to}] s exceeds {}%",
                    worst * 100.0,
                    tol * 100.0
                );
            }
        }
    }
}

/// Case I: rest, 0.5 N m on joint 1, all 10 IPs unknown. The paper: every error below 0.2% in
/// < 30 s. Measured: below 0.036% from 3 s on (link1.izz), 1.2e-13 at 30 s.
#[test]
fn case1_precapture_all_ten_within_0_2_percent_by_30_s() {
    let r = run("case1_precapture");
    assert_eq!(r.names.len(), 10);
    assert_eq!(*r.t.last().unwrap(), 30.0);
    r.assert_within(&[], 1.5e-3, 3.0, 30.0);
    r.assert_within(&[], 1e-12, 30.0, 30.0);
}

/// Cases II/III: base and outmost arm + debris; the paper: within 1% in < 1 s. Measured from
/// 3 s on: medium base.izz 0.14% (its prior washes out slowly, docs/RESULTS.md), the others
/// <= 0.005%; heavy all <= 0.0092%; at 10 s medium 1.5e-9, heavy 4.5e-9.
#[test]
fn post_capture_medium_and_heavy_within_1_percent_by_3_s() {
    let r = run("case2_postcapture_medium");
    r.assert_within(&["base.izz"], 5e-3, 3.0, 10.0);
    r.assert_within_except(&[], &["base.izz"], 2e-4, 3.0, 10.0);
    r.assert_within(&[], 1e-8, 10.0, 10.0);
    let r = run("case3_postcapture_heavy");
    r.assert_within(&[], 3e-4, 3.0, 10.0);
    r.assert_within(&[], 2e-8, 10.0, 10.0);
}

/// Paper Fig. 2: pre-capture refinement, capture, post-capture re-convergence with arms 1-3
/// held at their refined values. Measured: 1.2e-13 at the last sample before the gripper
/// closes, <= 1.2e-7 from 15 s after the capture, 1.2e-13 at the end. The capture takes effect
/// once the gripper bit has held for `gripper_debounce_samples` (default 3) samples.
#[test]
fn full_capture_run_reconverges_after_capture() {
    let r = run("full_capture_medium");
    let tc = r.capture_time.expect("the scenario captures");
    let last = *r.t.last().unwrap();
    let closed = tc - 0.01 * f64::from(shared_types::DEFAULT_GRIPPER_DEBOUNCE - 1);
    r.assert_within(&[], 1e-12, closed - 0.01, closed - 0.01);
    r.assert_within(
        &["base.mass", "base.izz", "link4.mass", "link4.izz"],
        1e-6,
        tc + 15.0,
        last,
    );
    r.assert_within(&[], 1e-12, last, last);
}

/// The same process with the heavy debris (3800 kg): 0.5 N m on joint 1 barely moves the
/// arm + debris, so it re-converges more slowly than the medium case. Measured: <= 5.4e-5
/// from 10 s after the capture, 1.6e-13 at the end.
#[test]
fn full_capture_heavy_reconverges_after_capture() {
    let r = run("full_capture_heavy");
    let tc = r.capture_time.expect("the scenario captures");
    let last = *r.t.last().unwrap();
    r.assert_within(
        &["base.mass", "base.izz", "link4.mass", "link4.izz"],
        2e-4,
        tc + 10.0,
        last,
    );
    r.assert_within(&[], 1e-12, last, last);
}

#[test]
fn estimates_are_bit_identical_run_to_run() {
    let a = run("full_capture_medium");
    let b = run("full_capture_medium");
    let bits =
        |r: &Run| -> Vec<u64> { r.estimates.iter().flatten().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
}

/// The worst error over the parameters at `at`, averaged over the noise seeds `seeds` of the
/// scenario (its `[noise]` levels, another seed each).
fn mean_worst_over_seeds(
    name: &str,
    seeds: std::ops::RangeInclusive<u64>,
    at: f64,
    configure: impl Fn(&mut shared_types::ModelFile),
) -> f64 {
    let base = scenario(name);
    let n = seeds.clone().count() as f64;
    seeds
        .map(|seed| {
            let mut sc = base.clone();
            sc.noise.seed = seed;
            let r = run_scenario(&sc, &configure, at);
            r.worst(at, at)
                .into_iter()
                .map(|(_, e)| e)
                .fold(0.0, f64::max)
        })
        .sum::<f64>()
        / n
}

/// Accelerometer noise (40 micro-g, the paper's Fig. 15 level with the *assumed* unit) biases
/// least squares towards zero through the noisy regressor columns; the identical low-pass on
/// both sides of eq. 31 removes most of that bias, but not all and unevenly. Worst error at
/// 20 s (lambda = 1) over 20 seeds: 71-76% without, 2.3-23% (mean 9.9%) with a 0.5 Hz
/// prefilter; over seeds 1-6 (asserted) 74% and 11%. The scenario file's own seed gives 2.7%
/// with the prefilter: a lucky draw, not the figure.
#[test]
fn prefilter_removes_most_of_the_accelerometer_noise_bias() {
    let plain = mean_worst_over_seeds("noise_accel_40ug", 1..=6, 20.0, |m| {
        m.estimator.forgetting = 1.0;
    });
    let filtered = mean_worst_over_seeds("noise_accel_40ug", 1..=6, 20.0, |m| {
        m.estimator.forgetting = 1.0;
        m.estimator.prefilter = Some(shared_types::PrefilterConfig {
            cutoff_hz: 0.5,
            sample_rate_hz: 100.0,
        });
    });
    eprintln!(
        "noise_accel_40ug: mean worst error {:.2}% plain, {:.2}% prefiltered",
        plain * 100.0,
        filtered * 100.0
    );
    // the bias is systematic (spread over seeds +-2%); the prefiltered error varies 10x
    // between seeds: a mean of 6 has a spread of about +-3%
    assert!(
        (0.68..0.80).contains(&plain),
        "without prefilter: {:.2}%",
        plain * 100.0
    );
    assert!(filtered < 0.17, "with prefilter: {:.2}%", filtered * 100.0);
}

/// The paper's run 4 claim, "accelerometer noise: converged < 7 s" (10 micro-g, *assumed*
/// unit, lambda = 0.99), holds with `[estimator.noise]`: the noise-weighted, bias-compensated
/// RLS. RMS error at 7 s over 50 draws (docs/RESULTS.md): base.izz 0.24%, the others <= 0.1%;
/// the paper's unit-weight RLS is 60-88% off. Asserted on seeds 1-6: the worst error of each
/// draw at 7 s, averaged, measured 0.34% (56% unit-weight); the spread of such a mean over
/// seeds is about +-30%.
#[test]
fn accelerometer_noise_with_noise_weighting_converges_by_7_s() {
    let noise = |m: &mut shared_types::ModelFile| {
        // the scenario's noise: accelerations only (9.8e-5 on every one, 1 m lever arm)
        m.estimator.noise = Some(shared_types::NoiseConfig {
            q: 1e-9,
            dq: 1e-9,
            ddq: 10.0 * 9.80665e-6,
            attitude: None,
        });
    };
    let weighted = mean_worst_over_seeds("noise_accel_10ug", 1..=6, 7.0, noise);
    let plain = mean_worst_over_seeds("noise_accel_10ug", 1..=6, 7.0, |_| {});
    eprintln!(
        "noise_accel_10ug at 7 s: mean worst error {:.3}% noise-weighted, {:.1}% unit-weight",
        weighted * 100.0,
        plain * 100.0
    );
    assert!(weighted < 6e-3, "noise-weighted: {:.3}%", weighted * 100.0);
    assert!(plain > 0.4, "unit-weight: {:.1}%", plain * 100.0);
}
