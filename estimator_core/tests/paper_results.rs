//! The paper's results (PAPER.md "Runs"), reproduced on data from the independent
//! Newton-Euler simulator (`sensor_sim`), noise-free, with the scenario files in
//! `deploy/scenarios/`. Tolerances are the paper's claims; measured figures go to
//! docs/RESULTS.md, not into looser asserts.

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
    let sc = scenario(name);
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
    for o in Simulator::new(&sc).unwrap() {
        let SimOutput { sample, truth } = o.unwrap();
        if est.step(&sample).unwrap().captured_now {
            out.capture_time = Some(sample.t);
        }
        let err = ids
            .iter()
            .zip(est.estimates())
            .map(|(id, e)| {
                let true_value = match id.param {
                    shared_types::BodyParam::Mass => truth.mass[id.body],
                    shared_types::BodyParam::Izz => truth.izz[id.body],
                };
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
                let worst = self
                    .t
                    .iter()
                    .zip(&self.rel_err)
                    .filter(|(t, _)| **t >= from - 1e-9 && **t <= to + 1e-9)
                    .map(|(_, e)| e[j])
                    .fold(0.0, f64::max);
                (n.clone(), worst)
            })
            .collect()
    }

    fn assert_within(&self, params: &[&str], tol: f64, from: f64, to: f64) {
        for (n, worst) in self.worst(from, to) {
            if params.is_empty() || params.contains(&n.as_str()) {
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

/// Case I: rest, 0.5 N m on joint 1, all 10 IPs unknown: every error below 0.2% by 30 s.
#[test]
fn case1_precapture_all_ten_within_0_2_percent_by_30_s() {
    let r = run("case1_precapture");
    assert_eq!(r.names.len(), 10);
    assert_eq!(*r.t.last().unwrap(), 30.0);
    r.assert_within(&[], 0.002, 30.0, 30.0);
}

/// Cases II/III: base and outmost arm + debris within 1% by t = 3 s (and staying there).
#[test]
fn post_capture_medium_and_heavy_within_1_percent_by_3_s() {
    for name in ["case2_postcapture_medium", "case3_postcapture_heavy"] {
        let r = run(name);
        let last = *r.t.last().unwrap();
        r.assert_within(
            &["base.mass", "base.izz", "link4.mass", "link4.izz"],
            0.01,
            3.0,
            last,
        );
    }
}

/// Paper Fig. 2: pre-capture refinement, capture, post-capture re-convergence with arms 1-3
/// held at their refined values.
#[test]
fn full_capture_run_reconverges_after_capture() {
    let r = run("full_capture_medium");
    let tc = r.capture_time.expect("the scenario captures");
    let last = *r.t.last().unwrap();
    r.assert_within(&[], 0.002, tc - 0.011, tc - 0.011);
    r.assert_within(
        &["base.mass", "base.izz", "link4.mass", "link4.izz"],
        0.01,
        tc + 15.0,
        last,
    );
    r.assert_within(&[], 0.002, last, last);
}

/// The same process with the heavy debris (3800 kg): 0.5 N m on joint 1 barely moves the
/// arm + debris, so it re-converges more slowly than the medium case.
#[test]
fn full_capture_heavy_reconverges_after_capture() {
    let r = run("full_capture_heavy");
    let tc = r.capture_time.expect("the scenario captures");
    let last = *r.t.last().unwrap();
    r.assert_within(
        &["base.mass", "base.izz", "link4.mass", "link4.izz"],
        0.01,
        tc + 10.0,
        last,
    );
    r.assert_within(&[], 0.002, last, last);
}

#[test]
fn estimates_are_bit_identical_run_to_run() {
    let a = run("full_capture_medium");
    let b = run("full_capture_medium");
    let bits =
        |r: &Run| -> Vec<u64> { r.estimates.iter().flatten().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
}

/// Accelerometer noise (40 micro-g, the paper's Fig. 15 level with the *assumed* unit) biases
/// least squares towards zero through the noisy regressor columns; the identical low-pass on
/// both sides of eq. 31 removes most of that bias. Measured (seed of the scenario file):
/// worst error 74% without, 2.7% with a 0.5 Hz prefilter (lambda = 1, docs/RESULTS.md).
#[test]
fn prefilter_removes_most_of_the_accelerometer_noise_bias() {
    let worst = |r: &Run| {
        r.worst(20.0, 20.0)
            .into_iter()
            .map(|(_, e)| e)
            .fold(0.0, f64::max)
    };
    let plain = run_with("noise_accel_40ug", |m| m.estimator.forgetting = 1.0);
    let filtered = run_with("noise_accel_40ug", |m| {
        m.estimator.forgetting = 1.0;
        m.estimator.prefilter = Some(shared_types::PrefilterConfig {
            cutoff_hz: 0.5,
            sample_rate_hz: 100.0,
        });
    });
    let (plain, filtered) = (worst(&plain), worst(&filtered));
    assert!(plain > 0.3, "without prefilter: {:.2}%", plain * 100.0);
    assert!(filtered < 0.05, "with prefilter: {:.2}%", filtered * 100.0);
}
