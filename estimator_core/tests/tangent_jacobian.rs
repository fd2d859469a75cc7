//! The output-error model's sensitivities (`output_error`: the tangent RK4 of the step with the
//! parameter columns `-M^-1 Y dtheta/dz` exact, the output Jacobian from the step's first stage)
//! against the central differences of the whole RK4 step and of the forward dynamics that they
//! replaced, on the benchmark robots with 1 to 8 links at many states and perturbed parameters,
//! with the CoM known and with non-zero first moments and CoM unknowns.

#[path = "../benches/support/baselines.rs"]
mod baselines;

use estimator_core::barycentric;
use estimator_core::dynamics::{ForceSegment, StateVec, MAX_STATE};
use estimator_core::output_error::{measured_state, OutputModel};
use shared_types::{BodyParam, NoiseConfig, ParamId, Sample, MAX_DOF, MAX_PARAMS};

/// The replaced central differences' step on a chart coordinate (log: relative 1e-6; offset:
/// 1 um).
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

/// How a column is differenced: the replaced central differences (state step 1e-3 of the
/// coordinate's noise, `Z_STEP` on a chart coordinate), or the reference, Richardson's
/// extrapolation of central differences at steps 1e-3 and 5e-4 (rad, rad/s, ln or m: error
/// O(h^4) ~ 1e-12 and rounding ~ 1e-13, far below either Jacobian's).
#[derive(Clone, Copy, PartialEq)]
enum Differences {
    Replaced,
    Reference,
}

fn differenced<const R: usize>(
    how: Differences,
    replaced_step: f64,
    mut f: impl FnMut(f64) -> [f64; R],
) -> [f64; R] {
    let mut central = |h: f64| {
        let (p, m) = (f(h), f(-h));
        std::array::from_fn(|r| (p[r] - m[r]) / (2.0 * h))
    };
    match how {
        Differences::Replaced => central(replaced_step),
        Differences::Reference => {
            let (d1, d2): ([f64; R], [f64; R]) = (central(1e-3), central(5e-4));
            std::array::from_fn(|r| (4.0 * d2[r] - d1[r]) / 3.0)
        }
    }
}

/// `[Phi | Gamma]` of `substeps` RK4 sub-steps by differences, a vector per column.
fn step_jacobian(
    how: Differences,
    m: &mut OutputModel,
    x: &StateVec,
    seg: &ForceSegment,
    theta: &[f64; MAX_PARAMS],
    substeps: usize,
) -> Vec<[f64; MAX_STATE]> {
    let mut cols = Vec::new();
    for i in 0..m.nx() {
        let step = (1e-3 * m.x_scale(i)).max(1e-9);
        cols.push(differenced(how, step, |h| {
            let (mut xh, mut out) = (*x, [0.0; MAX_STATE]);
            xh[i] += h;
            m.dynamics
                .rk4_substeps(&xh, seg, theta, substeps, &mut out)
                .unwrap();
            out
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, Z_STEP, |h| {
            let mut out = [0.0; MAX_STATE];
            let th = moved(m, theta, j, h);
            m.dynamics
                .rk4_substeps(x, seg, &th, substeps, &mut out)
                .unwrap();
            out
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
) -> Vec<[f64; MAX_DOF]> {
    let mut cols = Vec::new();
    for i in 0..m.nx() {
        let step = (1e-3 * m.x_scale(i)).max(1e-9);
        cols.push(differenced(how, step, |h| {
            let (mut xh, mut out) = (*x, [0.0; MAX_DOF]);
            xh[i] += h;
            m.accelerations(&xh, tau, theta, &mut out).unwrap();
            out
        }));
    }
    for j in 0..m.p() {
        cols.push(differenced(how, Z_STEP, |h| {
            let mut out = [0.0; MAX_DOF];
            let th = moved(m, theta, j, h);
            m.accelerations(x, tau, &th, &mut out).unwrap();
            out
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

/// The worst difference of `got` from `want` in the fit's units (state rows per their noise,
/// state columns per unit of z, `row_scale` and `x_scale`), relative to the largest such entry
/// of `want`; and the worst over the parameter columns relative to each column's largest entry.
fn worst<const R: usize>(
    got: impl Fn(usize, usize) -> f64,
    want: &[[f64; R]],
    rows: usize,
    row_scale: impl Fn(usize) -> f64,
    m: &OutputModel,
) -> (f64, f64) {
    let unit = |r: usize, c: usize, v: f64| {
        let col = if c < m.nx() { m.x_scale(c) } else { 1.0 };
        v * col / row_scale(r)
    };
    let mut biggest: f64 = 0.0;
    for (c, col) in want.iter().enumerate() {
        for (r, &w) in col[..rows].iter().enumerate() {
            biggest = biggest.max(unit(r, c, w).abs());
        }
    }
    let (mut whole, mut per_column): (f64, f64) = (0.0, 0.0);
    for (c, col) in want.iter().enumerate() {
        let column = col[..rows].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (r, &w) in col[..rows].iter().enumerate() {
            let e = (got(r, c) - w).abs();
            whole = whole.max(unit(r, c, e) / biggest);
            if c >= m.nx() {
                per_column = per_column.max(e / column);
            }
        }
    }
    (whole, per_column)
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
            let (n, nx) = (model.n_dof(), model.nx());
            // worst (whole, per parameter column) of [phi | gamma] and [a | b]: new, replaced
            let mut errors = [[(0.0f64, 0.0f64); 2]; 2];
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
                let want = step_jacobian(
                    Differences::Reference,
                    &mut model,
                    &x,
                    &seg,
                    &theta,
                    substeps,
                );
                let want_out =
                    output_jacobian(Differences::Reference, &mut model, &x, &tau, &theta);
                let old = step_jacobian(
                    Differences::Replaced,
                    &mut model,
                    &x,
                    &seg,
                    &theta,
                    substeps,
                );
                let old_out = output_jacobian(Differences::Replaced, &mut model, &x, &tau, &theta);
                let (mut next, mut qdd) = ([0.0; MAX_STATE], [0.0; MAX_DOF]);
                model
                    .step_with_output(&x, &seg, &tau, &theta, &mut next, &mut qdd)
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
                let found = [
                    [
                        worst(got_step, &want, nx, state_row, &model),
                        worst(|r, c| old[c][r], &want, nx, state_row, &model),
                    ],
                    [
                        worst(got_out, &want_out, n, |_| 1.0, &model),
                        worst(|r, c| old_out[c][r], &want_out, n, |_| 1.0, &model),
                    ],
                ];
                for (e, f) in errors.iter_mut().flatten().zip(found.iter().flatten()) {
                    *e = (e.0.max(f.0), e.1.max(f.1));
                }
            }
            let label = format!("{links} links, CoM unknown {com}");
            eprintln!("{label}: [phi | gamma], [a | b] (whole, per parameter column) new, replaced: {errors:?}");
            for (what, [new, replaced]) in ["[phi | gamma]", "[a | b]"].iter().zip(errors) {
                assert!(new.0 < 2e-8 && new.1 < 1e-6, "{label}: {what} {new:?}");
                assert!(
                    new.0 <= replaced.0 && new.1 <= replaced.1,
                    "{label}: {what} new {new:?}, replaced {replaced:?}"
                );
            }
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
