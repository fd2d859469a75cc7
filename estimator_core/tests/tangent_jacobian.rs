//! The output-error model's sensitivities (`output_error`: the tangent RK4 of the step with the
//! parameter columns `-M^-1 Y dtheta/dz` exact, the output Jacobian from the step's first stage)
//! against the central differences of the whole RK4 step and of the forward dynamics that they
//! replaced, on the benchmark robots with 1 to 8 links at many states and perturbed parameters,
//! with the CoM known and with non-zero first moments and CoM unknowns.

#[path = "../benches/support/baselines.rs"]
mod baselines;
mod tangent_differences;

use estimator_core::barycentric;
use estimator_core::dynamics::{ForceSegment, StateVec, MAX_STATE};
use estimator_core::output_error::{measured_state, OutputModel};
use shared_types::{BodyParam, NoiseConfig, ParamId, Sample, MAX_DOF, MAX_PARAMS};
use tangent_differences::{
    assert_within_and_no_worse, differenced, errors_at, joined, keep_worst, Differences, Errors,
};

/// The replaced central differences' steps: a state coordinate 1e-3 of its noise (at least
/// 1e-9), a chart coordinate `Z_STEP` (log: relative 1e-6; offset: 1 um).
const Z_STEP: f64 = 1e-6;

fn noise() -> NoiseConfig {
    NoiseConfig {
        q: 1.745e-4,
        dq: 5.236e-5,
        ddq: 1.0e-4,
        attitude: None,
    }
}

/// `theta` moved by `h` along the chart's direction of coordinate `j`.
fn moved(m: &OutputModel, theta: &[f64; MAX_PARAMS], j: usize, h: f64) -> [f64; MAX_PARAMS] {
    let (body, v) = m.chart().direction(theta, j);
    let mut out = *theta;
    for (&c, dv) in barycentric::columns(body).iter().zip(v) {
        out[c] = theta[c] + h * dv;
    }
    out
}

/// `[Phi | Gamma]` of `substeps` RK4 sub-steps by differences, a vector per column.
fn step_jacobian(
    how: Differences,
    m: &mut OutputModel,
    x: &StateVec,
    seg: &ForceSegment,
    theta: &[f64; MAX_PARAMS],
    substeps: usize,
) -> Vec<Vec<f64>> {
    let nx = m.nx();
    let mut cols = Vec::new();
    for i in 0..nx {
        let step = (1e-3 * m.x_scale(i)).max(1e-9);
        cols.push(differenced(how, step, nx, |h| {
            let (mut xh, mut out) = (*x, [0.0; MAX_STATE]);
            xh[i] += h;
            m.dynamics
                .rk4_substeps(&xh, seg, theta, substeps, &mut out)
                .unwrap();
            out.to_vec()
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, Z_STEP, nx, |h| {
            let mut out = [0.0; MAX_STATE];
            let th = moved(m, theta, j, h);
            m.dynamics
                .rk4_substeps(x, seg, &th, substeps, &mut out)
                .unwrap();
            out.to_vec()
        }));
    }
    cols
}

/// The output Jacobian `[a | b]` by differences of the forward dynamics.
fn output_jacobian(
    how: Differences,
    m: &mut OutputModel,
    x: &StateVec,
    tau: &[f64],
    theta: &[f64; MAX_PARAMS],
) -> Vec<Vec<f64>> {
    let n = m.n_dof();
    let mut cols = Vec::new();
    for i in 0..m.nx() {
        let step = (1e-3 * m.x_scale(i)).max(1e-9);
        cols.push(differenced(how, step, n, |h| {
            let (mut xh, mut out) = (*x, [0.0; MAX_DOF]);
            xh[i] += h;
            m.accelerations(&xh, tau, theta, &mut out).unwrap();
            out.to_vec()
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, Z_STEP, n, |h| {
            let mut out = [0.0; MAX_DOF];
            let th = moved(m, theta, j, h);
            m.accelerations(x, tau, &th, &mut out).unwrap();
            out.to_vec()
        }));
    }
    cols
}

/// One robot: the model, parameters moved off the truth (and with `com`: non-zero first moments
/// and the outermost body's CoM unknown), the samples.
struct Case {
    model: OutputModel,
    theta: [f64; MAX_PARAMS],
    samples: Vec<Sample>,
}

fn case(links: usize, com: bool, hold: Option<f64>) -> Case {
    let file = baselines::robot(links, baselines::Unknowns::Ten);
    let g = file.robot.geometry();
    let mut unknown: Vec<usize> = file
        .estimator
        .estimate
        .iter()
        .map(|id| id.index())
        .collect();
    let mut theta = baselines::truth(links);
    for (c, v) in theta.iter_mut().enumerate() {
        // a deterministic spread of -30 .. +40 % off the truth
        *v *= 1.0 + 0.35 * ((c as f64) * 1.7).sin() + 0.05;
    }
    if com {
        for k in 0..g.n_bodies() {
            let m = theta[ParamId::new(k, BodyParam::Mass).index()];
            theta[ParamId::new(k, BodyParam::ComX).index()] = 0.03 * m * (1.0 + k as f64);
            theta[ParamId::new(k, BodyParam::ComY).index()] = -0.02 * m;
            theta[ParamId::new(k, BodyParam::Izz).index()] *= 1.5;
        }
        unknown.push(ParamId::new(links, BodyParam::ComX).index());
        unknown.push(ParamId::new(links, BodyParam::ComY).index());
    }
    let mut samples = baselines::samples(&file, 600);
    for s in &mut samples {
        for d in 0..g.n_dof() {
            s.dq[d] *= 3.0;
            s.q[d] += 0.2 * (d as f64 + s.t).sin();
        }
    }
    Case {
        model: OutputModel::new(&g, &unknown, &noise(), hold),
        theta,
        samples,
    }
}

/// The new Jacobians are at least as accurate as the replaced central differences against
/// the reference differences, and agree with the reference to 2e-8 (whole Jacobian, fit units)
/// and 1e-6 per parameter column, on 1 to 8 links with and without CoM unknowns.
#[test]
fn step_and_output_jacobians_equal_reference_differences() {
    for links in 1..=8 {
        for com in [false, true] {
            let Case {
                mut model,
                theta,
                samples,
            } = case(links, com, None);
            let nx = model.nx();
            let mut errors: Errors = Default::default();
            for k in (0..samples.len() - 1).step_by(41) {
                let x = measured_state(&samples[k]);
                let tau = samples[k].tau;
                let seg = model.force_segment(&samples, k);
                // the sub-steps the model takes there (`output_error::STEP_TOL`)
                let before = model.substep_counts().1;
                model
                    .step(&x, &seg, &theta, &mut [0.0; MAX_STATE], false)
                    .unwrap();
                let substeps = (model.substep_counts().1 - before) as usize;
                let [reference, replaced] =
                    [Differences::Reference, Differences::Replaced].map(|how| {
                        (
                            step_jacobian(how, &mut model, &x, &seg, &theta, substeps),
                            output_jacobian(how, &mut model, &x, &tau, &theta),
                        )
                    });
                let (mut next, mut qdd) = ([0.0; MAX_STATE], [0.0; MAX_DOF]);
                model
                    .step_with_output(&x, &seg, &tau, &theta, &mut next, &mut qdd)
                    .unwrap();
                let got = (
                    joined(&model.phi, &model.gamma, nx),
                    joined(&model.a, &model.b, nx),
                );
                keep_worst(
                    &mut errors,
                    errors_at(&model, got, |_| 1.0, &reference, &replaced),
                );
            }
            let label = format!("{links} links, CoM unknown {com}");
            assert_within_and_no_worse(&label, errors, 2e-8, 1e-6);
        }
    }
}

/// The tangent step moves the state as the plain (sub-stepped) RK4 step does, to the bit; its first stage is
/// the output Jacobian (without a force delay), and with a delay the output Jacobian is the one
/// at the sample's own forces.
#[test]
fn the_tangent_step_is_the_rk4_step_and_its_first_stage_the_output_jacobian() {
    for links in [1, 4, 8] {
        for hold in [None, Some(0.01)] {
            let Case {
                mut model,
                theta,
                samples,
            } = case(links, true, hold);
            for k in (0..samples.len() - 1).step_by(37) {
                let x = measured_state(&samples[k]);
                let seg = model.force_segment(&samples, k);
                let tau = &samples[k].tau;
                let (mut plain, mut next) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
                model.step(&x, &seg, &theta, &mut plain, false).unwrap();
                let (mut qdd, mut qdd_out) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
                model
                    .step_with_output(&x, &seg, tau, &theta, &mut next, &mut qdd)
                    .unwrap();
                assert_eq!(next.map(f64::to_bits), plain.map(f64::to_bits));
                let (a, b) = (model.a, model.b);
                let (phi, gamma) = (model.phi, model.gamma);
                model
                    .output_jacobian(&x, tau, &theta, &mut qdd_out)
                    .unwrap();
                assert_eq!(qdd, qdd_out, "{links} links, hold {hold:?}, k {k}");
                assert_eq!(a, model.a);
                assert_eq!(b, model.b);
                model.step(&x, &seg, &theta, &mut next, true).unwrap();
                assert_eq!((phi, gamma), (model.phi, model.gamma));
                assert_eq!(next.map(f64::to_bits), plain.map(f64::to_bits));
            }
        }
    }
}

/// Physics behind the zero base-position columns of the state Jacobians: the chain floats
/// free, so shifting the base by metres leaves the accelerations unchanged (to rounding).
#[test]
fn the_accelerations_do_not_depend_on_where_the_base_is() {
    for links in [1, 4, 8] {
        for com in [false, true] {
            let Case {
                mut model,
                theta,
                samples,
            } = case(links, com, None);
            for s in samples.iter().step_by(53) {
                let x = measured_state(s);
                let (mut at, mut shifted) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
                model.accelerations(&x, &s.tau, &theta, &mut at).unwrap();
                let mut xs = x;
                xs[0] += 7.5;
                xs[1] -= 12.25;
                model
                    .accelerations(&xs, &s.tau, &theta, &mut shifted)
                    .unwrap();
                let scale = at.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                for (p, q) in at.iter().zip(&shifted) {
                    assert!((p - q).abs() < 1e-12 * scale, "{links} links: {p} vs {q}");
                }
            }
        }
    }
}
