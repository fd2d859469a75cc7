//! The spatial output-error model and its Cramer-Rao bound (`spatial::output_error`,
//! `spatial::crb`) on the small spatial scenario (`deploy/scenarios/spatial/small.toml`):
//! - the error-state retraction and difference are inverse to each other, either quaternion
//!   sign;
//! - the propagated sensitivities `S_k` (the tangent RK4 steps chained) equal central
//!   differences of whole simulated trajectories, for every start-state and parameter column;
//! - the bound is the covariance a maximum-likelihood fit reaches: over 30 noise draws at the
//!   paper's levels (the data simulated by the model itself, so model error is not part of the
//!   check) the RMS error of every parameter of the end link lies within 30 % of its bound, and
//!   the output-error bound lies below the per-sample (equation-error) one;
//! - the bound of the whole small scenario at the paper's levels (printed with `--nocapture`,
//!   docs/RESULTS.md);
//! - no samples, a non-positive --every, a capture without a post-capture section and a model
//!   without noise are refused.

use estimator_core::spatial::crb;
use estimator_core::spatial::dynamics::SpatialStateVec;
use estimator_core::spatial::output_error::{
    difference, fit, measured_state, retract, SpatialOutputModel, SPATIAL_MAX_ERR,
};
use estimator_core::spatial::SpatialGeometry;
use sensor_sim::spatial::SpatialScenario;
use shared_types::spatial::{SpatialModelFile, SpatialParamId, SpatialSample};

#[path = "spatial_common/mod.rs"]
mod spatial_common;
mod spatial_sensitivity;
use spatial_common::{simulated, small_scenario, Normal, PAPER_NOISE};

/// The model file of the bound: the true robot, the scenario's unknowns, the noise, and the
/// post-capture truth (end link + payload) as the post-capture values.
fn truth_model(sc: &SpatialScenario, end_params: &[f64]) -> SpatialModelFile {
    let mut m = sc.prior_model.clone();
    m.robot = sc.robot.clone();
    m.estimator.noise = Some(PAPER_NOISE);
    if let Some(pc) = &mut m.estimator.post_capture {
        pc.initial = pc
            .estimate
            .iter()
            .map(|id| (*id, end_params[id.index()]))
            .collect();
    }
    m
}

#[test]
fn retraction_and_difference_are_inverse() {
    let n = 2;
    let mut x: SpatialStateVec = [0.0; 27];
    let q = glam::DQuat::from_scaled_axis(glam::DVec3::new(0.3, -1.2, 0.7));
    x[..7].copy_from_slice(&[1.0, -2.0, 0.5, q.w, q.x, q.y, q.z]);
    x[7] = 0.4;
    x[8] = -0.9;
    for (i, v) in x[9..17].iter_mut().enumerate() {
        *v = 0.1 * i as f64 - 0.3;
    }
    let dx: Vec<f64> = (0..16).map(|i| 1e-3 * (i as f64 - 7.5)).collect();
    let moved = retract(&x, &dx, n);
    let mut back = [0.0; SPATIAL_MAX_ERR];
    difference(&moved, &x, n, &mut back);
    for i in 0..16 {
        assert!(
            (back[i] - dx[i]).abs() < 1e-14,
            "{i}: {} vs {}",
            back[i],
            dx[i]
        );
    }
    // the other quaternion sign is the same attitude
    let mut flipped = moved;
    for v in &mut flipped[3..7] {
        *v = -*v;
    }
    difference(&flipped, &x, n, &mut back);
    for i in 0..16 {
        assert!((back[i] - dx[i]).abs() < 1e-14, "{i}: flipped sign");
    }
}

#[test]
fn sensitivities_match_differences_of_whole_trajectories() {
    let sc = small_scenario();
    let (all, params) = simulated(&sc);
    let samples = &all[..101];
    let reported = &params[0];
    let unknown = sc.prior_model.estimator.estimate.clone();
    let geometry = SpatialGeometry::new(&sc.robot);
    let mut m = SpatialOutputModel::new(&geometry, &unknown, reported, &PAPER_NOISE);
    let worst = spatial_sensitivity::worst_sensitivity_error(&mut m, samples, reported);
    println!(
        "worst relative sensitivity error over {} columns at t = 1 s: {worst:.2e}",
        m.nz()
    );
    assert!(worst < 1e-4, "worst relative sensitivity error {worst:.2e}");
}

/// Noisy measurements of the model's own trajectory from `x0` (noise: `PAPER_NOISE`).
fn noisy_log(
    m: &mut SpatialOutputModel,
    truth: &[SpatialStateVec],
    template: &[SpatialSample],
    reported: &[f64],
    rng: &mut Normal,
) -> Vec<SpatialSample> {
    let (n, nd, nc) = (m.n_links(), m.n_dof(), 7 + m.n_links());
    let mut out = Vec::with_capacity(template.len());
    for (s, x) in template.iter().zip(truth) {
        let mut udot = [0.0; 13];
        m.accelerations(x, &s.tau, reported, &mut udot).unwrap();
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for (i, v) in dx.iter_mut().enumerate().take(2 * nd) {
            *v = rng.next() * m.x_scale(i);
        }
        let y = retract(x, &dx, n);
        let mut noisy = *s;
        noisy.q[..nc].copy_from_slice(&y[..nc]);
        noisy.dq[..nd].copy_from_slice(&y[nc..nc + nd]);
        for i in 0..nd {
            noisy.ddq[i] = udot[i] + rng.next() * PAPER_NOISE.ddq;
        }
        noisy.gripper = false;
        out.push(noisy);
    }
    out
}

#[test]
fn ml_fit_over_noise_draws_reaches_the_bound() {
    const DRAWS: u64 = 30;
    let sc = small_scenario();
    let (all, params) = simulated(&sc);
    let template = &all[..151];
    let reported = params[0].clone();
    let unknown: Vec<SpatialParamId> = sc.prior_model.estimator.estimate.clone();
    let geometry = SpatialGeometry::new(&sc.robot);
    let mut m = SpatialOutputModel::new(&geometry, &unknown, &reported, &PAPER_NOISE);
    let x0 = measured_state(&template[0]);
    let truth = m.simulate(&x0, template, &reported).unwrap();
    // the bound on the noise-free log of the same trajectory
    let clean = {
        let mut rng = Normal(0);
        let mut quiet = m.clone();
        let mut s = noisy_log(&mut quiet, &truth, template, &reported, &mut rng);
        for (k, x) in truth.iter().enumerate() {
            let mut udot = [0.0; 13];
            quiet
                .accelerations(x, &s[k].tau, &reported, &mut udot)
                .unwrap();
            let nc = 7 + quiet.n_links();
            s[k].q[..nc].copy_from_slice(&x[..nc]);
            s[k].dq[..quiet.n_dof()].copy_from_slice(&x[nc..nc + quiet.n_dof()]);
            s[k].ddq[..quiet.n_dof()].copy_from_slice(&udot[..quiet.n_dof()]);
        }
        s
    };
    let mut model = truth_model(&sc, &reported);
    model.estimator.post_capture = None;
    let table = crb::bound(&model, &clean, 10.0).unwrap();
    let last = table.rows.last().unwrap();
    let p = unknown.len();
    let mut err2 = vec![0.0; p];
    for seed in 1..=DRAWS {
        let mut rng = Normal(seed);
        let log = noisy_log(&mut m, &truth, template, &reported, &mut rng);
        // started 5 % off on every unknown (1 cm on a zero CoM component)
        let mut guess = reported.clone();
        for (j, id) in unknown.iter().enumerate() {
            guess[id.index()] += 0.05 * m.p_scale(j);
        }
        let f = fit(&mut m, &log, &guess, 3).unwrap();
        for (j, id) in unknown.iter().enumerate() {
            err2[j] += (f.reported[id.index()] - reported[id.index()]).powi(2) / DRAWS as f64;
        }
    }
    println!(
        "t = {} s, {DRAWS} draws: parameter | RMS error | bound | ratio | equation-error bound",
        last.t
    );
    let mut bad = Vec::new();
    for j in 0..p {
        let (rms, b, e) = (err2[j].sqrt(), last.output_error[j], last.equation_error[j]);
        println!(
            "  {:<12} {rms:>10.3e} {b:>10.3e} {:>5.2} {e:>10.3e}",
            table.names[j],
            rms / b
        );
        if !(0.7..=1.3).contains(&(rms / b)) {
            bad.push(format!(
                "{}: RMS {rms:.3e} vs bound {b:.3e}",
                table.names[j]
            ));
        }
        if b > e * (1.0 + 1e-9) {
            bad.push(format!(
                "{}: bound {b:.3e} above the equation-error {e:.3e}",
                table.names[j]
            ));
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
}

#[test]
fn bound_of_the_small_scenario_at_the_papers_noise() {
    let sc = small_scenario();
    let (samples, params) = simulated(&sc);
    let model = truth_model(&sc, params.last().unwrap());
    let table = crb::bound(&model, &samples, 1.0).unwrap();
    // just before the capture (the last pre-capture sample, as the RLS's figures)
    let tc = sc.capture.as_ref().unwrap().0;
    let before = samples.iter().position(|s| s.t >= tc - 1e-9).unwrap();
    let pre_table = crb::bound(&model, &samples[..before], 100.0).unwrap();
    let pre = pre_table.rows.last().unwrap();
    let end = table.rows.last().unwrap();
    println!(
        "parameter | bound t = {} | equation-error | bound t = {} | equation-error",
        pre.t, end.t
    );
    for (j, name) in table.names.iter().enumerate() {
        println!(
            "  {name:<12} {:>10.3e} {:>10.3e} {:>10.3e} {:>10.3e}",
            pre.output_error[j], pre.equation_error[j], end.output_error[j], end.equation_error[j]
        );
        for r in [pre, end] {
            let (b, e) = (r.output_error[j], r.equation_error[j]);
            assert!(b > 0.0 && b.is_finite(), "{name} at {}: {b}", r.t);
            assert!(b <= e * (1.0 + 1e-9), "{name} at {}: {b} above {e}", r.t);
        }
    }
}

#[test]
fn bound_refuses_what_it_cannot_compute() {
    use estimator_core::crb::CrbError;
    let sc = small_scenario();
    let (samples, params) = simulated(&sc);
    let mut model = truth_model(&sc, params.last().unwrap());
    assert_eq!(crb::bound(&model, &[], 1.0).unwrap_err(), CrbError::Empty);
    assert_eq!(
        crb::bound(&model, &samples[..10], 0.0).unwrap_err(),
        CrbError::Every(0.0)
    );
    let capture = samples.iter().position(|s| s.gripper).unwrap();
    model.estimator.post_capture = None;
    assert_eq!(
        crb::bound(&model, &samples[..capture + 2], 1.0).unwrap_err(),
        CrbError::CaptureWithoutPostCapture {
            index: capture,
            t: samples[capture].t
        }
    );
    model.estimator.noise = None;
    assert_eq!(
        crb::bound(&model, &samples[..10], 1.0).unwrap_err(),
        CrbError::NoNoise
    );
}
