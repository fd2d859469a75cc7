//! Spatial estimation: RLS through the capture phases on the simulator's noise-free runs
//! reaches the goals (every identifiable parameter < 1e-4 % at the end of each phase,
//! post-capture < 1 % within 3 s), and the identifiability analysis finds the regrouping across
//! each revolute joint (three directions per joint), which the estimator refuses to estimate.

mod spatial_common;

use estimator_core::spatial::identifiability::*;
use estimator_core::spatial::{SpatialEstimator, SpatialEstimatorError};
use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use shared_types::spatial::{SpatialModelFile, SpatialParam};
use spatial_common::*;
use std::path::Path;

fn scenario(name: &str) -> SpatialScenario {
    let path = format!(
        "{}/../deploy/scenarios/spatial/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    SpatialScenario::load(Path::new(&path)).unwrap()
}

/// Relative error of a reported parameter: against |truth|, or for a CoM component against
/// the body's CoM scale and for a product of inertia against its largest moment (those may be
/// zero).
fn rel_error(truth: &[f64], k: usize, p: SpatialParam, value: f64) -> f64 {
    let t = truth[10 * k + p.offset()];
    let scale = if p.is_com() {
        (1..4)
            .map(|i| truth[10 * k + i].abs())
            .fold(t.abs(), f64::max)
    } else if p.is_inertia() {
        (4..7)
            .map(|i| truth[10 * k + i].abs())
            .fold(t.abs(), f64::max)
    } else {
        t.abs()
    };
    (value - t).abs() / scale
}

/// Runs a scenario; returns (largest error just before capture, largest error 3 s after
/// capture, largest error at the end).
fn run(name: &str) -> (f64, f64, f64) {
    let sc = scenario(name);
    let mut est = SpatialEstimator::new(&sc.prior_model).unwrap();
    let tc = sc.capture.map(|c| c.0).unwrap_or(f64::INFINITY);
    let (mut pre, mut post3, mut end) = (0.0, 0.0, 0.0);
    let mut last_pre = None;
    for out in SpatialSimulator::new(&sc) {
        let t = out.sample.t;
        est.step(&out.sample).unwrap();
        let worst = est
            .reported_params()
            .iter()
            .zip(est.estimates())
            .map(|(id, v)| rel_error(&out.params, id.body, id.param, *v))
            .fold(0.0, f64::max);
        if !out.sample.gripper {
            last_pre = Some(worst);
        }
        if out.sample.gripper && (t - tc - 3.0).abs() < 1e-9 {
            post3 = worst;
        }
        end = worst;
    }
    if let Some(p) = last_pre {
        pre = p;
    }
    (pre, post3, end)
}

#[test]
fn small_scenario_converges_to_the_goals() {
    let (pre, post3, end) = run("small");
    println!("small: pre-capture {pre:e}, 3 s after capture {post3:e}, end {end:e}");
    assert!(pre < 1e-6, "pre-capture worst relative error {pre:e}");
    assert!(post3 < 1e-2, "3 s after capture {post3:e}");
    assert!(end < 1e-6, "end {end:e}");
}

#[test]
fn seven_joint_arm_capturing_a_tumbling_target_converges_to_the_goals() {
    let (pre, post3, end) = run("arm7_capture");
    println!("arm7: pre-capture {pre:e}, 3 s after capture {post3:e}, end {end:e}");
    assert!(pre < 1e-6, "pre-capture worst relative error {pre:e}");
    assert!(post3 < 1e-2, "3 s after capture {post3:e}");
    assert!(end < 1e-6, "end {end:e}");
}

#[test]
fn three_directions_regroup_across_each_joint_and_nothing_else() {
    let mut rng = Rng(0x5eed_0301);
    for n in [1usize, 3, 7] {
        let robot = random_robot(&mut rng, n);
        let report = analyse_chain(&robot);
        assert_eq!(report.chain.len(), 3 * n, "n = {n}: chain null space");
        assert_eq!(report.rank, 10 * (n + 1) - 3 * n);
        for (k, dirs) in report.per_joint.iter().enumerate() {
            assert_eq!(dirs.len(), 3, "n = {n}: joint {}", k + 1);
        }
        // the union of the per-joint directions spans the chain's null space
        let mut basis = nalgebra::DMatrix::zeros(robot.n_params(), 3 * n);
        for (j, d) in report.per_joint.iter().flatten().enumerate() {
            for (c, v) in &d.terms {
                basis[(*c, j)] = *v;
            }
        }
        assert_eq!(
            basis.rank(1e-8),
            3 * n,
            "n = {n}: per-joint directions independent"
        );
        // and the analytic regroupings are in it: Y d = 0 for each
        let y = stacked_regressor(&robot);
        for k in 1..=n {
            for (i, (_, d)) in regroupings(&robot, k).iter().enumerate() {
                let d = nalgebra::DVector::from_column_slice(d);
                let yd = (&y * &d).norm();
                let scale = y.norm() * d.norm();
                assert!(
                    yd < 1e-12 * scale,
                    "n = {n} joint {k} direction {i}: |Y d| = {yd:e}"
                );
            }
        }
        // a direction that is not a regrouping is seen by the regressor
        let mut mass = nalgebra::DVector::zeros(robot.n_params());
        mass[10 * n] = 1.0;
        assert!((&y * &mass).norm() > 1e-3 * y.norm());
    }
}

fn small_model() -> SpatialModelFile {
    scenario("small").prior_model
}

#[test]
fn an_unidentifiable_set_is_refused_naming_the_combination() {
    let mut text = small_model().to_toml();
    let all = |body: &str| {
        SpatialParam::ALL
            .iter()
            .map(|p| format!("\"{body}.{}\"", p.name()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let list = format!("estimate = [{}, {}]", all("link1"), all("link2"));
    let start = text.find("estimate = [").unwrap();
    let end = start + text[start..].find(']').unwrap() + 1;
    text.replace_range(start..end, &list);
    let model = SpatialModelFile::parse(&text, Path::new("m.toml")).unwrap();
    let e = SpatialEstimator::new(&model).unwrap_err();
    assert!(matches!(e, SpatialEstimatorError::Unidentifiable { .. }));
    let msg = e.to_string();
    assert!(
        msg.contains("pre-capture") && msg.contains("link1.") && msg.contains("link2."),
        "{msg}"
    );
    // the end link alone, with the rest known, is identifiable
    assert!(SpatialEstimator::new(&small_model()).is_ok());
    // masses of every body (CoMs and inertias known) are identifiable too
    let masses = "estimate = [\"base.mass\", \"link1.mass\", \"link2.mass\"]";
    let mut t2 = small_model().to_toml();
    let start = t2.find("estimate = [").unwrap();
    let end = start + t2[start..].find(']').unwrap() + 1;
    t2.replace_range(start..end, masses);
    assert!(
        SpatialEstimator::new(&SpatialModelFile::parse(&t2, Path::new("m.toml")).unwrap()).is_ok()
    );
}

/// With `[estimator.noise]`, a body whose CoM is estimated before the capture and only partly
/// after it (its mass re-estimated under a CoM held at its estimate) is refused naming the
/// body: the held-parameter uncertainty is carried for the first moments only. All ten are
/// accepted; without the noise weighting the partial set is accepted too.
#[test]
fn noise_weighting_refuses_a_partly_re_estimated_com_body() {
    let noise = shared_types::NoiseConfig {
        q: 1e-4,
        dq: 1e-4,
        ddq: 1e-4,
        attitude: None,
    };
    let base = small_model();
    let link2 = |p: SpatialParam| shared_types::spatial::SpatialParamId::new(2, p);
    let with = |post: Vec<SpatialParam>, noisy: bool| {
        let mut m = base.clone();
        m.estimator.noise = noisy.then_some(noise);
        m.estimator.post_capture.as_mut().unwrap().estimate = post.into_iter().map(link2).collect();
        SpatialEstimator::new(&m)
    };
    let e = with(vec![SpatialParam::Mass], true).unwrap_err();
    assert!(
        matches!(e, SpatialEstimatorError::NoiseHeldCom(ref b) if b == "link2"),
        "{e}"
    );
    assert!(e.to_string().contains("link2"), "{e}");
    assert!(with(vec![SpatialParam::Mass], false).is_ok());
    assert!(with(SpatialParam::ALL.to_vec(), true).is_ok());
}
