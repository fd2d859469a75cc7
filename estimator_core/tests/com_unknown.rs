//! The arm + debris CoM as an unknown (issue 11 goal), on data from the independent
//! Newton-Euler simulator: the paper's capture scenarios with the outmost arm's mass, izz and
//! CoM all unknown after the capture, the guess being the arm's pre-capture CoM (1, 0) m, far
//! from the lumped CoM (2.5, 0.8) m. Noise-free: every reported parameter within 0.1 % of the
//! truth by the end; within 1 % from 5 s after the capture (in the paper's Fig. 2 runs, 0.5 N m
//! on joint 1 only, since the restart prior is scaled to the body's size for an unknown CoM:
//! `Estimator` `prior_scales_for`; with `p0 I` it took 6 s medium and 10 s heavy).

mod common;

use estimator_core::Estimator;
use sensor_sim::{Scenario, SimOutput, Simulator};
use shared_types::{BodyParam, ModelFile, ParamId};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

/// The scenario's prior model with link4's CoM unknown (`common::link4_com_unknown`).
fn com_unknown(sc: &Scenario) -> ModelFile {
    common::link4_com_unknown(sc)
}

/// Worst relative error of every reported parameter over `t >= from`, and at the last sample;
/// the not-excited mask at the end (`identifiability`); the last t with a non-physical body.
fn errors(sc: &Scenario, model: &ModelFile, from: f64) -> (Vec<(String, f64, f64)>, u64, f64) {
    let mut est = Estimator::new(model).unwrap();
    let ids = est.reported_params().to_vec();
    let mut worst = vec![0.0f64; ids.len()];
    let mut last = vec![0.0f64; ids.len()];
    let mut non_physical = f64::NEG_INFINITY;
    for o in Simulator::new(sc).unwrap() {
        let SimOutput { sample, truth } = o.unwrap();
        if est.step(&sample).unwrap().non_physical > 0 {
            non_physical = sample.t;
        }
        for (j, id) in ids.iter().enumerate() {
            let want = truth.value(*id);
            last[j] = ((est.estimates()[j] - want) / want).abs();
            if sample.t >= from - 1e-9 {
                worst[j] = worst[j].max(last[j]);
            }
        }
    }
    let errors = ids
        .iter()
        .enumerate()
        .map(|(j, id)| (model.robot.param_name(*id).to_string(), worst[j], last[j]))
        .collect();
    (errors, est.not_excited_mask(), non_physical)
}

/// Asserts every reported parameter within `settle_tol` from `settle_from` on and within
/// `end_tol` at the last sample (relative errors); returns the last t with a non-physical body.
fn check(name: &str, settle_from: f64, settle_tol: f64, end_tol: f64) -> f64 {
    let sc = scenario(name);
    let model = com_unknown(&sc);
    let (errors, not_excited, non_physical) = errors(&sc, &model, settle_from);
    // every parameter excited at the end, except in the heavy Fig. 2 run: 0.5 N m on joint 1
    // barely moves the arm + 3800 kg debris, and from ~44 s on the data held (lambda = 0.99)
    // on link4's mass, izz and CoM carry no more information than the forgotten prior at the
    // windup cap (measured), although exact data keep them within 7.7e-7
    let allowed = if name == "full_capture_heavy" {
        !0b11 // base.mass, base.izz are the first two reported parameters
    } else {
        0
    };
    assert_eq!(
        not_excited & !allowed,
        0,
        "{name}: not excited {not_excited:#x}"
    );
    for (param, worst, last) in errors {
        println!(
            "{name} {param}: worst from {settle_from} s {:.2e} %, at the end {:.2e} %",
            worst * 100.0,
            last * 100.0
        );
        assert!(
            worst < settle_tol,
            "{name} {param}: {:.3} % after {settle_from} s",
            worst * 100.0
        );
        assert!(
            last < end_tol,
            "{name} {param}: {:.2e} % at the end",
            last * 100.0
        );
    }
    non_physical
}

/// Cases II/III (captured from t = 0, all joints at 2 deg/s): measured worst from 5 s on
/// 0.0011 % (medium link4.izz) and 0.000026 % (heavy); at 10 s <= 3.5e-9 (relative). (With
/// the `p0 I` prior: 0.020 % and 0.00027 %.)
#[test]
fn post_capture_cases_with_the_debris_com_unknown() {
    check("case2_postcapture_medium", 5.0, 1e-3, 1e-6);
    check("case3_postcapture_heavy", 5.0, 1e-3, 1e-6);
}

/// Paper Fig. 2 process, capture at 30 s, 0.5 N m on joint 1 only and the base's fuel burn over
/// 30-32 s. With the CoM known the worst error 5 s after the capture is 0.15 % (medium) and
/// 14.6 % (heavy link4.izz). With it unknown and the restart prior scaled to the body's size,
/// measured: medium 0.133 % (base.mass) at 35 s, all < 1 % from 3.0 s after the capture,
/// <= 8.6e-4 % from 40 s, at the end 1.6e-14 (relative); non-physical until 31.19 s (with
/// `p0 I`: 1.22 % link4.izz at 35 s, non-physical until 31.87 s).
#[test]
fn full_capture_medium_with_the_debris_com_unknown() {
    let non_physical = check("full_capture_medium", 35.0, 1e-2, 1e-11);
    assert!(non_physical < 31.5, "non-physical until {non_physical} s");
    check("full_capture_medium", 40.0, 2e-5, 1e-11);
}

/// Heavy debris: measured 0.979 % (link4.com_y) at 35 s, <= 0.034 % from 40 s; at the end
/// <= 7.7e-7 (relative); non-physical until 32.40 s (with `p0 I`: 48 % link4.izz at 35 s,
/// 0.35 % from 40 s, 6.0e-6 at the end, non-physical until 33.82 s).
#[test]
fn full_capture_heavy_with_the_debris_com_unknown() {
    let non_physical = check("full_capture_heavy", 35.0, 1e-2, 2e-6);
    assert!(non_physical < 32.6, "non-physical until {non_physical} s");
    check("full_capture_heavy", 40.0, 5e-4, 2e-6);
}

/// The shipped scenario of that run (`deploy/scenarios/full_capture_heavy_com_unknown.toml`)
/// is the same model as the one built here.
#[test]
fn the_shipped_com_unknown_scenario_is_that_run() {
    let shipped = scenario("full_capture_heavy_com_unknown").prior_model();
    let mut built = com_unknown(&scenario("full_capture_heavy"));
    built.robot.name.clone_from(&shipped.robot.name);
    assert_eq!(shipped, built);
}

/// Claim 6 (Figs. 16-17) on a 5 x 5 grid of assumed CoMs of the outmost arm (x 1.5-3.5 m,
/// y 0.4-1.2 m), cases II and III, final errors at 10 s. The paper's way (the assumed CoM held
/// known) the base mass is far off: measured -92 % (medium) and -84 % (heavy) at (1.5, 0.4).
/// With the CoM estimated from the assumed one every parameter at every point is within
/// 1.5e-8 (relative, measured; docs/RESULTS.md has the 9 x 9 sweep).
#[test]
fn com_sweep_with_the_com_estimated_every_point_converges() {
    for name in ["case2_postcapture_medium", "case3_postcapture_heavy"] {
        let sc = scenario(name);
        let outputs: Vec<SimOutput> = Simulator::new(&sc).unwrap().map(|o| o.unwrap()).collect();
        let truth = outputs.last().unwrap().truth;
        for i in 0..5 {
            for j in 0..5 {
                let com = [1.5 + 0.5 * f64::from(i), 0.4 + 0.2 * f64::from(j)];
                for estimated in [false, true] {
                    let mut model = sc.prior_model();
                    let link4 = model.robot.body_index("link4").unwrap();
                    model.robot.bodies[link4].com = com;
                    if estimated {
                        model.estimator.estimate.extend([
                            ParamId::new(link4, BodyParam::ComX),
                            ParamId::new(link4, BodyParam::ComY),
                        ]);
                    }
                    let mut est = Estimator::new(&model).unwrap();
                    for o in &outputs {
                        est.step(&o.sample).unwrap();
                    }
                    for (id, v) in est.reported_params().iter().zip(est.estimates()) {
                        let e = (v - truth.value(*id)) / truth.value(*id);
                        let at = format!("{name} {id:?} at {com:?}");
                        if estimated {
                            assert!(e.abs() < 1e-7, "{at}, CoM estimated: {e:e}");
                        } else if (i, j) == (0, 0) && *id == ParamId::new(0, BodyParam::Mass) {
                            assert!(e < -0.5, "{at}, CoM held at the assumed value: {e}");
                        }
                    }
                }
            }
        }
    }
}
