//! The spatial output-error model's sensitivities (`spatial::output_error`: the tangent RK4 of
//! the step in the step's own coordinates, the quaternion's four, mapped to the error
//! coordinates; the parameter columns `-M^-1 Y dtheta/dz` exact; the output Jacobian from the
//! step's first stage) against central differences of the whole RK4 step and of the forward
//! dynamics (the replaced production code, kept here as the test's reference), on the small
//! scenario (2 joints) and the 7-joint arm (`deploy/scenarios/spatial/`), at states along
//! their simulated motion with the unknowns moved off the truth (mass, CoM, inertia about the
//! CoM), the attitude turned far from the identity; and the propagated sensitivities of the
//! arm against central differences of whole simulated trajectories (the small scenario's are
//! in `spatial_output_error.rs`).

use estimator_core::spatial::dynamics::SpatialStateVec;
use estimator_core::spatial::output_error::{
    difference, measured_state, retract, SpatialOutputModel, SPATIAL_MAX_ERR,
};
use estimator_core::spatial::SpatialGeometry;
use sensor_sim::spatial::SpatialScenario;
use shared_types::spatial::{SpatialSample, SPATIAL_MAX_DOF};
use std::path::Path;

#[path = "spatial_common/mod.rs"]
mod spatial_common;
mod spatial_sensitivity;
mod tangent_differences;
use spatial_common::{simulated, PAPER_NOISE};
use tangent_differences::{
    assert_within_and_no_worse, differenced, errors_at, joined, keep_worst, Differences, Errors,
};

/// The replaced central differences' steps: an error coordinate 1e-3 of its noise (at least
/// 1e-9), a parameter 1e-6 of its unit.
const REPLACED_STATE_STEP: f64 = 1e-3;
const REPLACED_THETA_STEP: f64 = 1e-6;

fn scenario(file: &str) -> SpatialScenario {
    let path = format!(
        "{}/../deploy/scenarios/spatial/{file}",
        env!("CARGO_MANIFEST_DIR")
    );
    SpatialScenario::load(Path::new(&path)).unwrap()
}

/// `reported` with unknown `j` moved by `dz` of its unit.
fn moved(m: &SpatialOutputModel, reported: &[f64], j: usize, dz: f64) -> Vec<f64> {
    let mut out = reported.to_vec();
    out[m.unknown()[j].index()] += dz * m.p_scale(j);
    out
}

/// `[Phi | Gamma]` of the RK4 step by differences of whole steps, a vector per column.
fn step_jacobian(
    how: Differences,
    m: &mut SpatialOutputModel,
    x: &SpatialStateVec,
    samples: &[SpatialSample],
    k: usize,
    reported: &[f64],
) -> Vec<Vec<f64>> {
    let (n, nx) = (m.n_links(), m.nx());
    let next = m.step(x, samples, k, reported, false).unwrap();
    let mut cols = Vec::new();
    for i in 0..nx {
        let step = (REPLACED_STATE_STEP * m.x_scale(i)).max(1e-9);
        cols.push(differenced(how, step, nx, |h| {
            let mut dx = [0.0; SPATIAL_MAX_ERR];
            dx[i] = h;
            let out = m
                .step(&retract(x, &dx, n), samples, k, reported, false)
                .unwrap();
            let mut d = [0.0; SPATIAL_MAX_ERR];
            difference(&out, &next, n, &mut d);
            d.to_vec()
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, REPLACED_THETA_STEP, nx, |h| {
            let rep = moved(m, reported, j, h);
            let out = m.step(x, samples, k, &rep, false).unwrap();
            let mut d = [0.0; SPATIAL_MAX_ERR];
            difference(&out, &next, n, &mut d);
            d.to_vec()
        }));
    }
    cols
}

/// `[A | B]` by differences of the forward dynamics.
fn output_jacobian(
    how: Differences,
    m: &mut SpatialOutputModel,
    x: &SpatialStateVec,
    tau: &[f64],
    reported: &[f64],
) -> Vec<Vec<f64>> {
    let (n, nd, nx) = (m.n_links(), m.n_dof(), m.nx());
    let mut cols = Vec::new();
    for i in 0..nx {
        let step = (REPLACED_STATE_STEP * m.x_scale(i)).max(1e-9);
        cols.push(differenced(how, step, nd, |h| {
            let mut dx = [0.0; SPATIAL_MAX_ERR];
            dx[i] = h;
            let mut out = [0.0; SPATIAL_MAX_DOF];
            m.accelerations(&retract(x, &dx, n), tau, reported, &mut out)
                .unwrap();
            out.to_vec()
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, REPLACED_THETA_STEP, nd, |h| {
            let rep = moved(m, reported, j, h);
            let mut out = [0.0; SPATIAL_MAX_DOF];
            m.accelerations(x, tau, &rep, &mut out).unwrap();
            out.to_vec()
        }));
    }
    cols
}

/// One case: the model, the samples (the attitude turned, the rates raised), the reported
/// parameters with the unknowns moved off the truth.
struct Case {
    model: SpatialOutputModel,
    samples: Vec<SpatialSample>,
    reported: Vec<f64>,
}

fn case(file: &str, count: usize) -> Case {
    let sc = scenario(file);
    let (all, params) = simulated(&sc);
    let mut reported = params[0].clone();
    let unknown = sc.prior_model.estimator.estimate.clone();
    // mass +20 %, CoM moved 2 cm, inertia about the CoM -20 % (still physical)
    for id in &unknown {
        let v = &mut reported[id.index()];
        *v = match id.param.offset() {
            0 => 1.2 * *v,
            1..=3 => *v + 0.02,
            _ => 0.8 * *v,
        };
    }
    let turn = glam::DQuat::from_scaled_axis(glam::DVec3::new(0.4, -1.1, 0.8));
    let samples: Vec<SpatialSample> = all[..count]
        .iter()
        .map(|s| {
            let mut s = *s;
            let q = turn * glam::DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]);
            s.q[3..7].copy_from_slice(&[q.w, q.x, q.y, q.z]);
            for d in 0..s.n_dof() {
                s.dq[d] = 3.0 * s.dq[d] + 0.05 * (d as f64 + 1.0).sin();
            }
            s
        })
        .collect();
    let geometry = SpatialGeometry::new(&sc.robot);
    Case {
        model: SpatialOutputModel::new(&geometry, &unknown, &reported, &PAPER_NOISE),
        samples,
        reported,
    }
}

/// The tangent Jacobians are at least as accurate as the replaced central differences
/// against the reference differences, and agree with the reference to 1e-8 (whole Jacobian,
/// fit units) and 1e-5 per parameter column.
#[test]
fn step_and_output_jacobians_equal_reference_differences() {
    for file in ["small.toml", "arm7_capture.toml"] {
        let Case {
            mut model,
            samples,
            reported,
        } = case(file, 400);
        let (nd, nx) = (model.n_dof(), model.nx());
        let mut errors: Errors = Default::default();
        for k in (0..samples.len() - 1).step_by(57) {
            let x = measured_state(&samples[k]);
            let tau = samples[k].tau;
            let [reference, replaced] =
                [Differences::Reference, Differences::Replaced].map(|how| {
                    (
                        step_jacobian(how, &mut model, &x, &samples, k, &reported),
                        output_jacobian(how, &mut model, &x, &tau, &reported),
                    )
                });
            let mut udot = [0.0; SPATIAL_MAX_DOF];
            model
                .step_with_output(&x, &samples, k, &reported, &mut udot)
                .unwrap();
            let got = (
                joined(&model.phi, &model.gamma, nx),
                joined(&model.a, &model.b, nx),
            );
            let ddq = |_: usize| PAPER_NOISE.ddq;
            keep_worst(
                &mut errors,
                errors_at(&model, got, ddq, &reference, &replaced),
            );
        }
        assert_within_and_no_worse(&format!("{file} ({nd} dof)"), errors, 1e-8, 1e-5);
    }
}

/// The tangent step moves the state as the plain RK4 step does, to the bit, and its first
/// stage is the output Jacobian.
#[test]
fn the_tangent_step_is_the_rk4_step_and_its_first_stage_the_output_jacobian() {
    for file in ["small.toml", "arm7_capture.toml"] {
        let Case {
            mut model,
            samples,
            reported,
        } = case(file, 200);
        for k in (0..samples.len() - 1).step_by(37) {
            let x = measured_state(&samples[k]);
            let plain = model.step(&x, &samples, k, &reported, false).unwrap();
            let mut udot = [0.0; SPATIAL_MAX_DOF];
            let next = model
                .step_with_output(&x, &samples, k, &reported, &mut udot)
                .unwrap();
            assert_eq!(
                next.map(f64::to_bits),
                plain.map(f64::to_bits),
                "{file} k {k}"
            );
            let (a, b) = (model.a.clone(), model.b.clone());
            let (phi, gamma) = (model.phi.clone(), model.gamma.clone());
            let mut udot_out = [0.0; SPATIAL_MAX_DOF];
            model
                .output_jacobian(&x, &samples[k].tau, &reported, &mut udot_out)
                .unwrap();
            assert_eq!(udot, udot_out, "{file} k {k}");
            assert_eq!(a, model.a);
            assert_eq!(b, model.b);
            let again = model.step(&x, &samples, k, &reported, true).unwrap();
            assert_eq!(again.map(f64::to_bits), plain.map(f64::to_bits));
            assert_eq!(phi, model.phi);
            assert_eq!(gamma, model.gamma);
        }
    }
}

/// The sensitivities propagated over 1 s of the 7-joint arm (`S_(k+1) = Phi_k S_k +
/// [0 | Gamma_k]`) equal central differences of whole simulated trajectories.
#[test]
fn arm_sensitivities_match_differences_of_whole_trajectories() {
    let Case {
        mut model,
        samples,
        reported,
    } = case("arm7_capture.toml", 101);
    let worst = spatial_sensitivity::worst_sensitivity_error(&mut model, &samples, &reported);
    eprintln!(
        "arm: worst relative sensitivity error over {} columns at t = 1 s: {worst:.2e}",
        model.nz()
    );
    assert!(worst < 1e-4, "worst relative sensitivity error {worst:.2e}");
}
