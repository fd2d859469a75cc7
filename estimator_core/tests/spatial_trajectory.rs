//! `method = "trajectory"` on spatial models (`spatial::trajectory`), on the small spatial
//! scenario (`deploy/scenarios/spatial/small.toml`: 2 joints, the end link's ten parameters
//! unknown before and after the capture of a 40 kg payload at t = 4 s):
//! - the chart: reported values -> coordinates -> reported values is the identity, its
//!   Jacobian matches central differences, and every coordinate vector is a physical body
//!   (m > 0, the triangle inequalities of the principal moments); a body violating them has no
//!   coordinates;
//! - noise-free data simulated by the estimator's own model (so integration error is not part
//!   of the check) through the capture: the estimates end exact (1e-6) and are within 1 % less
//!   than 3 s after the capture;
//! - the simulator's noise-free log (its 1 ms RK4 with smooth forces: the estimator's 10 ms
//!   step with forces linear between samples is a model error): the error at the end against
//!   the estimator's own sigma (printed);
//! - noise at the paper's levels on the model's own trajectory: over 10 draws the RMS error of
//!   every parameter against the Cramer-Rao bound (`spatial::crb`) and the ANEES of the
//!   estimator's own covariance in [0.5, 2] (the tick allocates nothing: `spatial_no_alloc`);
//! - `method = "trajectory"` without `[estimator.noise]` is refused with the planar message.

use estimator_core::spatial::crb;
use estimator_core::spatial::trajectory::{Chart, ParamMatrix};
use estimator_core::spatial::SpatialEstimator;
use sensor_sim::spatial::SpatialScenario;
use shared_types::spatial::{
    SpatialModelFile, SpatialParam, SpatialParamId, SpatialSample, SPATIAL_MAX_PARAMS,
};
use shared_types::EstimationMethod;
use std::path::Path;

#[path = "spatial_common/model_log.rs"]
mod model_log;
#[path = "spatial_common/mod.rs"]
mod spatial_common;
use model_log::model_log;
use spatial_common::{simulated, small_scenario, Normal, PAPER_NOISE};

fn trajectory_model(sc: &SpatialScenario) -> SpatialModelFile {
    let mut m = sc.prior_model.clone();
    m.estimator.method = EstimationMethod::Trajectory;
    m.estimator.noise = Some(PAPER_NOISE);
    m
}

/// Largest relative error of the estimates: a CoM component relative to 1 cm at least, a
/// product of inertia relative to 1 % of the body's largest moment at least.
fn worst_error(est: &SpatialEstimator, truth: &[f64]) -> f64 {
    est.reported_params()
        .iter()
        .zip(est.estimates())
        .map(|(id, v)| (v - truth[id.index()]).abs() / unit(truth, *id))
        .fold(0.0, f64::max)
}

fn unit(truth: &[f64], id: SpatialParamId) -> f64 {
    let t = truth[id.index()].abs();
    let k = 10 * id.body;
    let big = truth[k + 4].max(truth[k + 5]).max(truth[k + 6]);
    match id.param.offset() {
        1..=3 => t.max(0.01),
        7..=9 => t.max(0.01 * big),
        _ => t,
    }
}

fn end_link() -> Vec<SpatialParamId> {
    SpatialParam::ALL
        .iter()
        .map(|p| SpatialParamId::new(2, *p))
        .collect()
}

#[test]
fn the_chart_round_trips_its_jacobian_matches_differences_and_every_point_is_physical() {
    let chart = Chart::new(&end_link());
    let mut r = [0.0; 30];
    r[20..30].copy_from_slice(&[10.0, 0.35, 0.0, 0.03, 0.06, 0.5, 0.5, 0.01, -0.02, 0.005]);
    let mut c = [0.0; SPATIAL_MAX_PARAMS];
    assert!(chart.to_c(&r, &mut c));
    let mut back = r;
    back[20..30].fill(0.0);
    chart.to_reported(&c, &mut back);
    for i in 20..30 {
        assert!(
            (back[i] - r[i]).abs() < 1e-14,
            "{i}: {} vs {}",
            back[i],
            r[i]
        );
    }
    let mut jac = ParamMatrix::zeros();
    chart.jacobian(&c, &mut jac);
    for i in 0..10 {
        let h = 1e-6;
        let (mut cp, mut cm) = (c, c);
        cp[i] += h;
        cm[i] -= h;
        let (mut rp, mut rm) = (r, r);
        chart.to_reported(&cp, &mut rp);
        chart.to_reported(&cm, &mut rm);
        for j in 0..10 {
            let fd = (rp[20 + j] - rm[20 + j]) / (2.0 * h);
            assert!(
                (fd - jac[(j, i)]).abs() < 1e-7,
                "({j}, {i}): {fd} vs {}",
                jac[(j, i)]
            );
        }
    }
    let mut rng = Normal(3);
    for _ in 0..1000 {
        for v in c.iter_mut().take(10) {
            *v = rng.next();
        }
        chart.to_reported(&c, &mut r);
        let i = &r[24..27];
        assert!(r[20] > 0.0);
        assert!(i[0] + i[1] >= i[2] && i[1] + i[2] >= i[0] && i[0] + i[2] >= i[1]);
        assert!(chart.consistent(&r));
    }
    let mut bad = [0.0; 30];
    bad[20..30].copy_from_slice(&[10.0, 0.35, 0.0, 0.03, 0.06, 0.5, 2.0, 0.0, 0.0, 0.0]);
    assert!(
        !chart.to_c(&bad, &mut c),
        "izz > ixx + iyy has no coordinates"
    );
}

#[test]
fn noise_free_model_log_through_the_capture_ends_exact() {
    let sc = small_scenario();
    let (template, params) = simulated(&sc);
    let log = model_log(&sc, &template, &params, None);
    let capture = log.iter().position(|s| s.gripper).unwrap();
    let mut est = SpatialEstimator::new(&trajectory_model(&sc)).unwrap();
    let mut within = None;
    let mut pre_end = f64::NAN;
    for (k, s) in log.iter().enumerate() {
        est.step(s).unwrap();
        let truth = &params[if k >= capture { capture } else { 0 }];
        let err = worst_error(&est, truth);
        if k + 1 == capture {
            pre_end = err;
        }
        if k >= capture {
            if err < 0.01 {
                within.get_or_insert(s.t - log[capture].t);
            } else {
                within = None;
            }
        }
    }
    let end = worst_error(&est, &params[capture]);
    let t = est.trajectory().unwrap();
    println!(
        "noise-free model log: worst error {pre_end:.2e} before the capture, {end:.2e} at the \
         end; within 1 % {within:?} s after the capture; {} passes, {} restarts, health {:?}",
        t.passes(),
        t.restarts(),
        t.health()
    );
    assert!(pre_end < 1e-6, "pre-capture end {pre_end:.2e}");
    assert!(end < 1e-6, "end {end:.2e}");
    assert!(
        within.is_some_and(|w| w < 3.0),
        "within 1 % after {within:?} s"
    );
    assert!(est.sigmas().iter().all(|s| s.is_finite()));
}

#[test]
fn simulator_log_error_against_the_own_sigma() {
    let sc = small_scenario();
    let (samples, params) = simulated(&sc);
    let mut est = SpatialEstimator::new(&trajectory_model(&sc)).unwrap();
    for s in &samples {
        est.step(s).unwrap();
    }
    let truth = params.last().unwrap();
    println!("simulator's noise-free log, end: parameter | error | own sigma");
    for ((id, v), sd) in est
        .reported_params()
        .iter()
        .zip(est.estimates())
        .zip(est.sigmas())
    {
        println!(
            "  {:<12} {:>10.3e} {:>10.3e}",
            sc.robot.param_name(*id).to_string(),
            v - truth[id.index()],
            sd
        );
    }
    // the model error of the 10 ms step is well inside the noise's sigma
    let worst = worst_error(&est, truth);
    assert!(worst < 0.05, "worst relative error {worst:.2e}");
}

#[test]
fn noisy_model_log_reaches_the_bound_with_honest_sigmas() {
    const DRAWS: u64 = 10;
    const SAMPLES: usize = 400;
    let sc = small_scenario();
    let (all, params) = simulated(&sc);
    // the pre-capture robot all along (the simulator's forces, no capture)
    let template: Vec<SpatialSample> = all[..SAMPLES]
        .iter()
        .map(|s| SpatialSample {
            gripper: false,
            ..*s
        })
        .collect();
    let template = &template[..];
    let truth = &params[0];
    let clean = model_log(&sc, template, &params, None);
    let mut truth_model = sc.prior_model.clone();
    truth_model.robot = sc.robot.clone();
    truth_model.estimator.noise = Some(PAPER_NOISE);
    truth_model.estimator.post_capture = None;
    let table = crb::bound(&truth_model, &clean, 100.0).unwrap();
    let bound = &table.rows.last().unwrap().output_error;
    let model = trajectory_model(&sc);
    let ids = end_link();
    let p = ids.len();
    let (mut err2, mut nees) = (vec![0.0; p], 0.0);
    for seed in 1..=DRAWS {
        let log = model_log(&sc, template, &params, Some(&mut Normal(seed)));
        let mut est = SpatialEstimator::new(&model).unwrap();
        for s in &log {
            est.step(s).unwrap();
        }
        let t = est.trajectory().unwrap();
        assert_eq!(t.unknown(), &ids[..]);
        let e: Vec<f64> = ids
            .iter()
            .map(|id| t.reported()[id.index()] - truth[id.index()])
            .collect();
        for j in 0..p {
            err2[j] += e[j] * e[j] / DRAWS as f64;
        }
        let cov = nalgebra::DMatrix::from_fn(p, p, |a, b| t.covariance(a, b));
        let e = nalgebra::DVector::from_vec(e);
        let inv = cov.try_inverse().expect("a regular covariance");
        nees += (e.transpose() * inv * &e)[(0, 0)] / (p as f64 * DRAWS as f64);
    }
    println!("{DRAWS} draws, {SAMPLES} samples: parameter | RMS error | bound | ratio");
    let mut bad = Vec::new();
    for j in 0..p {
        let (rms, b) = (err2[j].sqrt(), bound[j]);
        println!(
            "  {:<12} {rms:>10.3e} {b:>10.3e} {:>5.2}",
            table.names[j],
            rms / b
        );
        if !(0.5..=2.0).contains(&(rms / b)) {
            bad.push(format!(
                "{}: RMS {rms:.3e} vs bound {b:.3e}",
                table.names[j]
            ));
        }
    }
    println!("ANEES {nees:.2}");
    assert!((0.5..=2.0).contains(&nees), "ANEES {nees:.2}");
    assert!(bad.is_empty(), "{bad:?}");
}

#[test]
fn trajectory_without_noise_is_refused_as_for_planar_models() {
    let sc = small_scenario();
    let mut m = sc.prior_model.clone();
    m.estimator.method = EstimationMethod::Trajectory;
    let text = m.to_toml();
    assert!(text.contains("method = \"trajectory\""), "{text}");
    let err = SpatialModelFile::parse(&text, Path::new("m.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("estimator.method = \"trajectory\" needs [estimator.noise]"),
        "{err}"
    );
    m.estimator.noise = Some(PAPER_NOISE);
    let back = SpatialModelFile::parse(&m.to_toml(), Path::new("m.toml")).unwrap();
    assert_eq!(back.estimator.method, EstimationMethod::Trajectory);
}
