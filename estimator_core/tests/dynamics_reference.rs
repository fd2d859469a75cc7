//! The forward dynamics' fast inner loops (`Regressor::forces` without forming Y, the mass
//! matrix over each body's own dofs, an n x n Cholesky) against the formulation they replaced
//! (the full regressor times theta, the mass matrix over every dof pair with the first-moment
//! terms `Jv' p Jw + Jw' p' Jv` (`barycentric_dynamics` tests those against Newton-Euler), nalgebra's Cholesky
//! of the MAX_DOF-padded matrix): the same accelerations up to rounding, and the bias forces to
//! the bit, on the benchmark robots with 1 to 8 links at many states (with non-zero first
//! moments too).

#[path = "../benches/support/baselines.rs"]
mod baselines;

use estimator_core::dynamics::ForwardDynamics;
use estimator_core::kinematics::{perp, rotate};
use estimator_core::regressor::Regressor;
use nalgebra::{SMatrix, SVector};
use shared_types::{BodyParam, Geometry, ParamId, Sample, MAX_DOF, MAX_PARAMS};

/// The replaced formulation: `qddot = M^-1 (Q - Y(q, qdot, 0) theta)`.
fn reference(g: &Geometry, q: &[f64], dq: &[f64], tau: &[f64], theta: &[f64]) -> Vec<f64> {
    let n = g.n_dof();
    let mut s = Sample::zeroed(g.n_links);
    s.q[..n].copy_from_slice(&q[..n]);
    s.dq[..n].copy_from_slice(&dq[..n]);
    let mut reg = Regressor::new();
    reg.build(g, &s);
    let mut h = [0.0; MAX_DOF];
    reg.generalized_forces(theta, &mut h);
    let kin = &reg.kinematics;
    let mut m = SMatrix::<f64, MAX_DOF, MAX_DOF>::identity();
    for i in 0..n {
        m[(i, i)] = 0.0;
    }
    for k in 0..g.n_bodies() {
        let mass = theta[ParamId::new(k, BodyParam::Mass).index()];
        let izz = theta[ParamId::new(k, BodyParam::Izz).index()];
        // the first moment about the reference point, inertial, turned by 90 degrees
        let h = [
            theta[ParamId::new(k, BodyParam::ComX).index()],
            theta[ParamId::new(k, BodyParam::ComY).index()],
        ];
        let [cs, sn] = kin.cos_sin[k];
        let p = perp(rotate(cs, sn, h));
        for i in 0..n {
            for j in 0..n {
                let (ji, jj) = (kin.com_jacobian_column(k, i), kin.com_jacobian_column(k, j));
                let (wi, wj) = (kin.angular_jacobian(k, i), kin.angular_jacobian(k, j));
                m[(i, j)] += mass * (ji[0] * jj[0] + ji[1] * jj[1])
                    + izz * wi * wj
                    + (ji[0] * p[0] + ji[1] * p[1]) * wj
                    + (jj[0] * p[0] + jj[1] * p[1]) * wi;
            }
        }
    }
    let mut rhs = SVector::<f64, MAX_DOF>::zeros();
    for i in 0..n {
        rhs[i] = tau[i] - h[i];
    }
    m.cholesky().unwrap().solve_mut(&mut rhs);
    rhs.as_slice()[..n].to_vec()
}

/// A deterministic spread of states, forces and (with `first_moments`) non-zero first moments.
fn cases(links: usize, first_moments: bool) -> Vec<(Geometry, [f64; MAX_PARAMS], Sample)> {
    let model = baselines::robot(links, baselines::Unknowns::Ten);
    let g = model.robot.geometry();
    let stream = baselines::samples(&model, 400);
    let mut theta = baselines::truth(links);
    if first_moments {
        for k in 0..g.n_bodies() {
            let m = theta[ParamId::new(k, BodyParam::Mass).index()];
            theta[ParamId::new(k, BodyParam::ComX).index()] = 0.03 * m * (1.0 + k as f64);
            theta[ParamId::new(k, BodyParam::ComY).index()] = -0.02 * m;
            theta[ParamId::new(k, BodyParam::Izz).index()] *= 1.5;
        }
    }
    stream
        .into_iter()
        .step_by(7)
        .map(|mut s| {
            for d in 0..g.n_dof() {
                s.dq[d] *= 3.0;
                s.q[d] += 0.2 * (d as f64 + s.t).sin();
            }
            (g, theta, s)
        })
        .collect()
}

#[test]
fn accelerations_equal_the_replaced_formulation_up_to_rounding() {
    for links in 1..=8 {
        for first_moments in [false, true] {
            let mut worst: f64 = 0.0;
            for (g, theta, s) in cases(links, first_moments) {
                let n = g.n_dof();
                let want = reference(&g, &s.q, &s.dq, &s.tau, &theta);
                let mut fd = ForwardDynamics::new(&g);
                let mut got = [0.0; MAX_DOF];
                fd.accelerations(&s.q, &s.dq, &s.tau, &theta, &mut got)
                    .unwrap();
                let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                for i in 0..n {
                    worst = worst.max((got[i] - want[i]).abs() / scale);
                }
            }
            assert!(
                worst < 1e-12,
                "{links} links (first moments {first_moments}): {worst:e}"
            );
        }
    }
}

/// `Regressor::forces` (the bodies' forces summed outboard, Newton-Euler's backward pass) is
/// the full regressor times theta to rounding: within 1e-12 of the sum of the dof's terms'
/// magnitudes (the lever arms are differences of positions metres from the origin), at zero
/// acceleration (the bias forces) and with accelerations (the inverse dynamics).
#[test]
fn forces_equal_the_full_regressor_times_theta() {
    for links in 1..=8 {
        for first_moments in [false, true] {
            for (g, theta, mut s) in cases(links, first_moments) {
                for bias in [true, false] {
                    if bias {
                        s.ddq = [0.0; MAX_DOF];
                    } else {
                        for i in 0..g.n_dof() {
                            s.ddq[i] = 0.3 * (i as f64 + s.t).sin();
                        }
                    }
                    let mut reg = Regressor::new();
                    reg.build(&g, &s);
                    let mut want = [0.0; MAX_DOF];
                    reg.generalized_forces(&theta, &mut want);
                    let mut got = [0.0; MAX_DOF];
                    Regressor::new().forces(&g, &s, &theta, &mut got);
                    for dof in 0..g.n_dof() {
                        let scale: f64 = (0..reg.n_params())
                            .map(|c| (reg.y[(dof, c)] * theta[c]).abs())
                            .sum();
                        assert!(
                            (got[dof] - want[dof]).abs() <= 1e-12 * scale,
                            "{links} links, bias {bias}, t = {}, dof {dof}: {} {}",
                            s.t,
                            got[dof],
                            want[dof]
                        );
                    }
                }
            }
        }
    }
}
