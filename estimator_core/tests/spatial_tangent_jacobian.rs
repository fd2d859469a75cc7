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
use spatial_common::{simulated, PAPER_NOISE};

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

/// How a column is differenced: the replaced central differences, or the reference,
/// Richardson's extrapolation of central differences at steps `h` and `h / 2` (an error
/// coordinate: 1e-3 and 5e-4 rad, m, rad/s, m/s; a parameter: 1e-3 and 5e-4 of its unit).
#[derive(Clone, Copy, PartialEq)]
enum Differences {
    Replaced,
    Reference,
}

fn differenced(
    how: Differences,
    replaced_step: f64,
    reference_step: f64,
    rows: usize,
    mut f: impl FnMut(f64) -> Vec<f64>,
) -> Vec<f64> {
    let mut central = |h: f64| {
        let (p, m) = (f(h), f(-h));
        (0..rows)
            .map(|r| (p[r] - m[r]) / (2.0 * h))
            .collect::<Vec<_>>()
    };
    match how {
        Differences::Replaced => central(replaced_step),
        Differences::Reference => {
            let (d1, d2) = (central(reference_step), central(0.5 * reference_step));
            (0..rows).map(|r| (4.0 * d2[r] - d1[r]) / 3.0).collect()
        }
    }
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
        cols.push(differenced(how, step, 1e-3, nx, |h| {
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
        cols.push(differenced(how, REPLACED_THETA_STEP, 1e-3, nx, |h| {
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
        cols.push(differenced(how, step, 1e-3, nd, |h| {
            let mut dx = [0.0; SPATIAL_MAX_ERR];
            dx[i] = h;
            let mut out = [0.0; SPATIAL_MAX_DOF];
            m.accelerations(&retract(x, &dx, n), tau, reported, &mut out)
                .unwrap();
            out.to_vec()
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, REPLACED_THETA_STEP, 1e-3, nd, |h| {
            let rep = moved(m, reported, j, h);
            let mut out = [0.0; SPATIAL_MAX_DOF];
            m.accelerations(x, tau, &rep, &mut out).unwrap();
            out.to_vec()
        }));
    }
    cols
}

/// The worst difference of `got` from `want` in the fit's units (rows per `row_scale`, state
/// columns per unit of z), relative to the largest such entry of `want`; and the worst over
/// the parameter columns relative to each column's largest entry.
fn worst(
    got: impl Fn(usize, usize) -> f64,
    want: &[Vec<f64>],
    row_scale: impl Fn(usize) -> f64,
    m: &SpatialOutputModel,
) -> (f64, f64) {
    let unit = |r: usize, c: usize, v: f64| {
        let col = if c < m.nx() { m.x_scale(c) } else { 1.0 };
        v * col / row_scale(r)
    };
    let mut biggest: f64 = 0.0;
    for (c, col) in want.iter().enumerate() {
        for (r, &w) in col.iter().enumerate() {
            biggest = biggest.max(unit(r, c, w).abs());
        }
    }
    let (mut whole, mut per_column): (f64, f64) = (0.0, 0.0);
    for (c, col) in want.iter().enumerate() {
        let column = col.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (r, &w) in col.iter().enumerate() {
            let e = (got(r, c) - w).abs();
            whole = whole.max(unit(r, c, e) / biggest);
            if c >= m.nx() {
                per_column = per_column.max(e / column);
            }
        }
    }
    (whole, per_column)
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
        // worst (whole, per parameter column) of [phi | gamma] and [a | b]: new, replaced
        let mut errors = [[(0.0f64, 0.0f64); 2]; 2];
        for k in (0..samples.len() - 1).step_by(57) {
            let x = measured_state(&samples[k]);
            let tau = samples[k].tau;
            let want = step_jacobian(
                Differences::Reference,
                &mut model,
                &x,
                &samples,
                k,
                &reported,
            );
            let want_out = output_jacobian(Differences::Reference, &mut model, &x, &tau, &reported);
            let old = step_jacobian(
                Differences::Replaced,
                &mut model,
                &x,
                &samples,
                k,
                &reported,
            );
            let old_out = output_jacobian(Differences::Replaced, &mut model, &x, &tau, &reported);
            let mut udot = [0.0; SPATIAL_MAX_DOF];
            model
                .step_with_output(&x, &samples, k, &reported, &mut udot)
                .unwrap();
            let state_row = |r: usize| model.x_scale(r);
            let got_step = |r: usize, c: usize| {
                if c < nx {
                    model.phi[(r, c)]
                } else {
                    model.gamma[(r, c - nx)]
                }
            };
            let got_out = |r: usize, c: usize| {
                if c < nx {
                    model.a[(r, c)]
                } else {
                    model.b[(r, c - nx)]
                }
            };
            let ddq = |_: usize| PAPER_NOISE.ddq;
            let found = [
                [
                    worst(got_step, &want, state_row, &model),
                    worst(|r, c| old[c][r], &want, state_row, &model),
                ],
                [
                    worst(got_out, &want_out, ddq, &model),
                    worst(|r, c| old_out[c][r], &want_out, ddq, &model),
                ],
            ];
            for (e, f) in errors.iter_mut().flatten().zip(found.iter().flatten()) {
                *e = (e.0.max(f.0), e.1.max(f.1));
            }
        }
        eprintln!(
            "{file} ({nd} dof): [phi | gamma], [a | b] (whole, per parameter column) new, \
             replaced: {errors:?}"
        );
        for (what, [new, replaced]) in ["[phi | gamma]", "[a | b]"].iter().zip(errors) {
            assert!(new.0 < 1e-8 && new.1 < 1e-5, "{file}: {what} {new:?}");
            assert!(
                new.0 <= replaced.0 && new.1 <= replaced.1,
                "{file}: {what} new {new:?}, replaced {replaced:?}"
            );
        }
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
