//! `method = "trajectory"` with the arm + debris CoM unknown (issue 11 item 1), on noise-free
//! data from the independent Newton-Euler simulator: the paper's capture scenarios with the
//! outmost arm's mass, izz and CoM unknown after the capture, the CoM guessed at the arm's
//! pre-capture CoM (1, 0) m, far from the lumped CoM (2.5, 0.8) m; the mass and izz guesses
//! those of the scenarios (170x off on the heavy debris mass).

mod common;

use estimator_core::Estimator;
use sensor_sim::{Scenario, SimOutput, Simulator};
use shared_types::{BodyParam, EstimationMethod, ModelFile, ParamId};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

/// The scenario's prior model, `method = "trajectory"` weighing by the noise levels of
/// NOISE.md, with link4's CoM unknown from the capture on (or from the start when the scenario
/// begins captured), guessed at the pre-capture arm's CoM.
pub fn com_unknown(sc: &Scenario) -> ModelFile {
    let mut model = common::link4_com_unknown(sc);
    model.estimator.method = EstimationMethod::Trajectory;
    model.estimator.noise = Some(common::PAPER_NOISE);
    model
}

/// One post-capture parameter's errors (relative).
struct Errors {
    name: String,
    /// worst from `capture + settle` on
    worst: f64,
    /// at the last sample
    end: f64,
    /// seconds after the capture from which it stays below 1 %
    below_1pct: f64,
}

/// The run of scenario `name` (its fuel burn removed with `no_burn`), `com_known` the CoM held
/// at its true value (for comparison); the capture time and every post-capture unknown's
/// errors. Also asserts that every estimate is physically consistent at every step after the
/// first pass.
fn errors(name: &str, settle: f64, no_burn: bool, com_known: bool) -> (f64, Vec<Errors>) {
    let mut sc = scenario(name);
    if no_burn {
        sc.fuel_burn = None;
    }
    let mut model = com_unknown(&sc);
    if com_known {
        let mut m = sc.prior_model();
        m.estimator.method = EstimationMethod::Trajectory;
        m.estimator.noise = model.estimator.noise;
        model = m;
    }
    let mut est = Estimator::new(&model).unwrap();
    let ids = est.reported_params().to_vec();
    let mut worst = vec![0.0f64; ids.len()];
    let mut last = vec![0.0f64; ids.len()];
    let mut above = vec![0.0f64; ids.len()];
    // captured from the start, or at the gripper's capture
    let mut capture = if sc.capture.is_some() {
        f64::INFINITY
    } else {
        0.0
    };
    for o in Simulator::new(&sc).unwrap() {
        let SimOutput { sample, truth } = o.unwrap();
        let report = est.step(&sample).unwrap();
        if report.captured_now {
            capture = sample.t;
        }
        if est.trajectory().unwrap().passes() > 0 {
            assert_eq!(report.non_physical, 0, "{name} t = {}", sample.t);
        }
        for (j, id) in ids.iter().enumerate() {
            let want = truth.value(*id);
            last[j] = ((est.estimates()[j] - want) / want).abs();
            if sample.t >= capture + settle - 1e-9 {
                worst[j] = worst[j].max(last[j]);
            }
            if sample.t >= capture && (last[j] >= 1e-2 || !last[j].is_finite()) {
                above[j] = sample.t - capture;
            }
        }
    }
    let out = ids
        .iter()
        .enumerate()
        .filter(|(_, id)| est.unknown().contains(&id.index()))
        .map(|(j, id)| Errors {
            name: model.robot.param_name(*id).to_string(),
            worst: worst[j],
            end: last[j],
            below_1pct: above[j],
        })
        .collect();
    (capture, out)
}

/// Asserts every post-capture unknown within `settle_tol` from `settle` s after the capture on
/// and within `end_tol` at the end (relative).
fn check(name: &str, no_burn: bool, settle: f64, settle_tol: f64, end_tol: f64) {
    let (capture, errs) = errors(name, settle, no_burn, false);
    assert!(errs.iter().any(|e| e.name == "link4.com_x"));
    let run = if no_burn {
        format!("{name} (no fuel burn)")
    } else {
        name.to_string()
    };
    for e in errs {
        println!(
            "{run} {}: below 1 % from {:.2} s after the capture, worst from {settle} s after it \
             {:.2e} %, at the end {:.2e} %",
            e.name,
            e.below_1pct,
            e.worst * 100.0,
            e.end * 100.0
        );
        assert!(
            e.worst < settle_tol,
            "{run} {}: {:.3} % from {settle} s after the capture at {capture} s",
            e.name,
            e.worst * 100.0
        );
        assert!(
            e.end < end_tol,
            "{run} {}: {:.2e} % at the end",
            e.name,
            e.end * 100.0
        );
    }
}

/// Case II (captured from t = 0, all joints driven): measured worst from 5 s on 8.3e-7 %
/// (link4.mass), at the end <= 7.9e-7 %.
#[test]
fn case2_medium_debris_com_unknown() {
    check("case2_postcapture_medium", false, 5.0, 1e-5, 1e-7);
}

/// Case III: measured worst from 5 s on 1.8e-4 % (link4.mass), at the end <= 9.3e-5 %.
#[test]
fn case3_heavy_debris_com_unknown() {
    check("case3_postcapture_heavy", false, 5.0, 1e-5, 1e-5);
}

/// The paper's Fig. 2 process (capture at 30 s, 0.5 N m on joint 1 only) without the fuel
/// burn: the CoM's own part. Measured: every unknown below 1 % from 0.48 s after the capture
/// on, worst from 5 s on 1.0e-10 (heavy link4.izz, relative), at the end <= 1.4e-11.
#[test]
fn full_captures_without_the_fuel_burn_com_unknown() {
    check("full_capture_medium", true, 5.0, 1e-6, 1e-8);
    check("full_capture_heavy", true, 5.0, 1e-6, 1e-8);
}

/// With the base's fuel burn over 30-32 s (5-7 s after the capture at 25 s): the arrival cost
/// forgets at the model's lambda (0.99), so the fit tracks the burn and ends exact. Measured:
/// medium every unknown below 1 % from 4.45 s after the capture, at the end <= 3.9e-9 %; heavy
/// below 1 % from 8.65 s (link4.izz; base.mass 7.45 s: the burn itself, 5-7 s after the
/// capture, is what the fit lags), at the end <= 6.5e-8 %. (Before the forgetting: heavy
/// base.mass 6.9 % at 5 s, link4.izz 0.35 % at the end.)
#[test]
fn full_captures_with_the_fuel_burn_com_unknown() {
    check("full_capture_medium", false, 5.0, 1e-2, 1e-6);
    check("full_capture_heavy", false, 9.0, 1e-2, 1e-6);
}

/// Start values that are not a consistent body (izz about the reference point below the
/// parallel-axis term of the first moment) have no coordinates in the fit's chart: no pass
/// starts from them; the equation-error start of the window replaces them and the fit goes on.
#[test]
fn inconsistent_start_values_are_replaced_by_the_equation_error_start() {
    use estimator_core::barycentric;
    use estimator_core::trajectory::TrajectoryEstimator;
    let sc = scenario("case2_postcapture_medium");
    let model = com_unknown(&sc);
    let g = model.robot.geometry();
    let unknown = common::unknowns(&model);
    let mut theta = [0.0; shared_types::MAX_PARAMS];
    model.robot.theta(&mut theta);
    let link4 = model.robot.body_index("link4").unwrap();
    let [_, izz, hx, _] = barycentric::columns(link4);
    // m = 22.45, h_x = 100 kg m: |h|^2 / m = 445 > izz_r = 3.75
    theta[hx] = 100.0;
    assert!(!barycentric::is_consistent(&theta, link4));
    assert!(theta[izz] < 10.0);
    let noise = model.estimator.noise.unwrap();
    let mut fit = TrajectoryEstimator::new(&g, &unknown, &noise, None, &theta);
    let outputs: Vec<SimOutput> = Simulator::new(&sc).unwrap().map(|o| o.unwrap()).collect();
    for o in outputs.iter().take(400) {
        fit.step(&o.sample);
    }
    assert!(fit.passes() > 0);
    assert!(barycentric::is_consistent(fit.theta(), link4));
    let truth = outputs[399].truth;
    let id = ParamId::new(link4, BodyParam::Mass);
    let mass = barycentric::reported_value(fit.theta(), g.com[link4], id);
    assert!(
        ((mass - truth.value(id)) / truth.value(id)).abs() < 1e-3,
        "link4.mass {mass}"
    );
}
