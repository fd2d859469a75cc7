//! The spatial regressor against physics: `Y(q, u, du) theta` must equal the Lagrange
//! equations `d/dt dT/dsdot - dT/ds` of the kinetic energy, computed here independently of the
//! regressor: poses from quaternion products, velocities from finite differences of those poses,
//! T from the reported parameters (mass, CoM, inertia about the CoM; not the barycentric form),
//! and the derivatives of T by finite differences. The base attitude is coordinatised locally,
//! `R_0 = R_ref exp(phi)` at `phi = 0`, where `dphi/dt` is the base-frame angular velocity w,
//! its derivative is dw/dt and the force conjugate to phi is the base-frame moment.

mod spatial_common;

use estimator_core::spatial::{SpatialGeometry, SpatialRegressor};
use glam::{DMat3, DQuat, DVec3};
use shared_types::spatial::{SpatialRobot, SpatialSample};
use spatial_common::*;

/// Body poses (rotation, CoM) for coordinates s = [x(3), phi(3), q1..qn].
fn poses(robot: &SpatialRobot, q_ref: DQuat, s: &[f64]) -> Vec<(DQuat, DVec3)> {
    let mut out = Vec::new();
    let mut rot = q_ref * DQuat::from_scaled_axis(DVec3::new(s[3], s[4], s[5]));
    let mut origin = DVec3::new(s[0], s[1], s[2]);
    for (k, b) in robot.bodies.iter().enumerate() {
        if k > 0 {
            origin += rot * DVec3::from_array(b.joint_pos);
            rot *= DQuat::from_axis_angle(DVec3::from_array(b.joint_axis), s[5 + k]);
        }
        out.push((rot, origin + rot * DVec3::from_array(b.com)));
    }
    out
}

/// Five-point central difference of f at x along direction i, step h.
fn d5(f: &dyn Fn(&[f64]) -> f64, x: &[f64], i: usize, h: f64) -> f64 {
    let at = |t: f64| {
        let mut y = x.to_vec();
        y[i] += t;
        f(&y)
    };
    (at(-2.0 * h) - 8.0 * at(-h) + 8.0 * at(h) - at(2.0 * h)) / (12.0 * h)
}

/// Kinetic energy at coordinates s and coordinate rates sd.
fn kinetic_energy(robot: &SpatialRobot, q_ref: DQuat, s: &[f64], sd: &[f64]) -> f64 {
    const H: f64 = 1e-3;
    let n = s.len();
    let base = poses(robot, q_ref, s);
    // d(pose)/ds_i by five-point differences, then v = J sd (linear in sd)
    let mut vel = vec![DVec3::ZERO; base.len()];
    let mut omega_body = vec![DVec3::ZERO; base.len()];
    for i in 0..n {
        let shifted = |t: f64| {
            let mut y = s.to_vec();
            y[i] += t;
            poses(robot, q_ref, &y)
        };
        let (m2, m1, p1, p2) = (shifted(-2.0 * H), shifted(-H), shifted(H), shifted(2.0 * H));
        for k in 0..base.len() {
            let dc = (m2[k].1 - 8.0 * m1[k].1 + 8.0 * p1[k].1 - p2[k].1) / (12.0 * H);
            vel[k] += dc * sd[i];
            // R' dR/ds_i is skew: its axial vector is the body-frame angular rate
            let r = DMat3::from_quat(base[k].0);
            let dr = (DMat3::from_quat(m2[k].0) - DMat3::from_quat(m1[k].0) * 8.0
                + DMat3::from_quat(p1[k].0) * 8.0
                - DMat3::from_quat(p2[k].0))
                * (1.0 / (12.0 * H));
            let w = r.transpose() * dr;
            let axial = DVec3::new(
                0.5 * (w.y_axis.z - w.z_axis.y),
                0.5 * (w.z_axis.x - w.x_axis.z),
                0.5 * (w.x_axis.y - w.y_axis.x),
            );
            omega_body[k] += axial * sd[i];
        }
    }
    let mut t = 0.0;
    for (k, b) in robot.bodies.iter().enumerate() {
        let [xx, yy, zz, xy, xz, yz] = b.inertia;
        let ic = DMat3::from_cols(
            DVec3::new(xx, xy, xz),
            DVec3::new(xy, yy, yz),
            DVec3::new(xz, yz, zz),
        );
        t += 0.5 * b.mass * vel[k].length_squared() + 0.5 * omega_body[k].dot(ic * omega_body[k]);
    }
    t
}

/// Lagrange equations at t = 0 along s(t) = s0 + sd0 t + sdd0 t^2 / 2.
fn lagrange(robot: &SpatialRobot, q_ref: DQuat, s0: &[f64], sd0: &[f64], sdd0: &[f64]) -> Vec<f64> {
    const DT: f64 = 1e-3;
    const H: f64 = 1e-3;
    let n = s0.len();
    let state = |t: f64| -> (Vec<f64>, Vec<f64>) {
        let s = (0..n)
            .map(|i| s0[i] + sd0[i] * t + 0.5 * sdd0[i] * t * t)
            .collect();
        let sd = (0..n).map(|i| sd0[i] + sdd0[i] * t).collect();
        (s, sd)
    };
    (0..n)
        .map(|i| {
            // dT/dsdot_i: T is quadratic in sdot, so a central difference is exact
            let momentum = |t: f64| {
                let (s, sd) = state(t);
                let f = |v: &[f64]| kinetic_energy(robot, q_ref, &s, v);
                let (mut a, mut b) = (sd.clone(), sd.clone());
                a[i] += 1.0;
                b[i] -= 1.0;
                0.5 * (f(&a) - f(&b))
            };
            let ddt = (momentum(-2.0 * DT) - 8.0 * momentum(-DT) + 8.0 * momentum(DT)
                - momentum(2.0 * DT))
                / (12.0 * DT);
            let f = |v: &[f64]| kinetic_energy(robot, q_ref, v, sd0);
            ddt - d5(&f, s0, i, H)
        })
        .collect()
}

#[test]
fn regressor_matches_the_lagrange_equations_of_the_kinetic_energy() {
    let mut rng = Rng(0x5eed_0001);
    for (case, n) in [1usize, 2, 4, 7].into_iter().enumerate() {
        let robot = random_robot(&mut rng, n);
        let s: SpatialSample = random_sample(&mut rng, n);
        let q_ref = DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]);
        let mut coords = s.q[..3].to_vec();
        coords.extend([0.0; 3]);
        coords.extend_from_slice(&s.q[7..7 + n]);
        let expected = lagrange(&robot, q_ref, &coords, &s.dq[..6 + n], &s.ddq[..6 + n]);

        let mut reg = SpatialRegressor::new();
        reg.build(&SpatialGeometry::new(&robot), &s);
        let mut theta = vec![0.0; robot.n_params()];
        robot.barycentric_theta(&mut theta);
        let mut got = vec![0.0; 6 + n];
        reg.generalized_forces(&theta, &mut got);
        let scale = expected.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        for i in 0..6 + n {
            assert!(
                (got[i] - expected[i]).abs() < 1e-6 * scale,
                "case {case} (n = {n}) dof {i}: regressor {} vs Lagrange {} (scale {scale})",
                got[i],
                expected[i]
            );
        }
    }
}

/// The modular property: body k's columns depend on its own Jacobian only, so a body's mass
/// properties change only its own ten columns, and a body's columns vanish in the rows of the
/// joints beyond it.
#[test]
fn each_body_owns_its_columns() {
    let mut rng = Rng(0x5eed_0002);
    let n = 5;
    let robot = random_robot(&mut rng, n);
    let s = random_sample(&mut rng, n);
    let mut reg = SpatialRegressor::new();
    reg.build(&SpatialGeometry::new(&robot), &s);
    for k in 0..=n {
        for dof in 6 + k..6 + n {
            for p in 0..10 {
                assert_eq!(reg.y[(dof, 10 * k + p)], 0.0, "body {k} row {dof}");
            }
        }
    }
    // the regressor does not depend on the mass properties at all
    let mut other = robot.clone();
    other.bodies[3].mass *= 3.0;
    other.bodies[3].com = [0.1, 0.2, 0.3];
    let mut reg2 = SpatialRegressor::new();
    reg2.build(&SpatialGeometry::new(&other), &s);
    assert_eq!(reg.y, reg2.y);
}

/// An independent formulation: the simulator's recursive Newton-Euler about the CoMs (with the
/// inertia about the CoM, wrenches passed back across the joints) gives the accelerations of
/// random torques and base wrenches; the regressor with the barycentric parameters must give
/// those forces back from them.
#[test]
fn regressor_reproduces_the_simulators_newton_euler_dynamics() {
    use sensor_sim::spatial::{SpatialChain, SpatialState};
    let mut rng = Rng(0x5eed_0003);
    for n in [1usize, 3, 7] {
        let robot = random_robot(&mut rng, n);
        let mut s = random_sample(&mut rng, n);
        let chain = SpatialChain::new(&robot);
        let mut st = SpatialState::at_rest();
        st.position = DVec3::new(s.q[0], s.q[1], s.q[2]);
        st.attitude = DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]);
        st.q[..n].copy_from_slice(&s.q[7..7 + n]);
        st.u[..6 + n].copy_from_slice(&s.dq[..6 + n]);
        let mut tau = [0.0; 13];
        for t in tau.iter_mut().take(6 + n) {
            *t = rng.uniform(-50.0, 50.0);
        }
        let du = chain.accelerations(&st, &tau);
        s.ddq[..6 + n].copy_from_slice(&du[..6 + n]);
        let mut reg = SpatialRegressor::new();
        reg.build(&SpatialGeometry::new(&robot), &s);
        let mut theta = vec![0.0; robot.n_params()];
        robot.barycentric_theta(&mut theta);
        let mut got = [0.0; 13];
        reg.generalized_forces(&theta, &mut got);
        for i in 0..6 + n {
            assert!(
                (got[i] - tau[i]).abs() < 1e-9 * 50.0,
                "n = {n} dof {i}: regressor {} vs applied {}",
                got[i],
                tau[i]
            );
        }
    }
}
