//! The output-error model's forward dynamics with barycentric parameters (the CoM as an
//! unknown: each body's mass, first moment h = m (c - r) and izz about a reference point r that
//! is not its CoM) against physics: `sensor_sim`'s recursive Newton-Euler of the true robot (an
//! independent formulation, CoM-centred), and energy: the work of constant forces equals the
//! kinetic energy gained. The same for the parameters the fit moves (`parameterisation`).

mod common;

use common::two_link::scenario;
use estimator_core::dynamics::{ForwardDynamics, MAX_STATE};
use estimator_core::parameterisation::Chart;
use sensor_sim::dynamics::{forward_dynamics, Robot};
use shared_types::{BodyParam, Geometry, ParamId, Sample, MAX_DOF, MAX_PARAMS};

/// The scenario's robot described about reference points moved off every CoM (base included):
/// the geometry with `com = r`, theta barycentric about r.
fn shifted() -> (Robot, Geometry, [f64; MAX_PARAMS]) {
    let sc = scenario();
    let robot = Robot::from_model(&sc.robot);
    let mut g = sc.robot.geometry();
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    for k in 0..g.n_bodies() {
        let c = g.com[k];
        let kf = k as f64;
        let r = [c[0] - 0.4 + 0.3 * kf, c[1] + 0.25 - 0.2 * kf];
        let d = [c[0] - r[0], c[1] - r[1]];
        let col = |p| ParamId::new(k, p).index();
        let m = theta[col(BodyParam::Mass)];
        theta[col(BodyParam::ComX)] = m * d[0];
        theta[col(BodyParam::ComY)] = m * d[1];
        theta[col(BodyParam::Izz)] += m * (d[0] * d[0] + d[1] * d[1]);
        g.com[k] = r;
    }
    (robot, g, theta)
}

#[test]
fn forward_dynamics_about_points_off_the_com_equal_recursive_newton_euler() {
    let (robot, g, theta) = shifted();
    let mut fd = ForwardDynamics::new(&g);
    let n = g.n_dof();
    common::assert_accelerations_equal_rnea(&mut fd, &robot, &theta, 1e-10);
    // the first-moment terms matter: without them the accelerations are off
    let mut no_h = theta;
    for k in 0..g.n_bodies() {
        no_h[ParamId::new(k, BodyParam::ComX).index()] = 0.0;
        no_h[ParamId::new(k, BodyParam::ComY).index()] = 0.0;
    }
    let (q, dq, tau) = ([0.3; MAX_DOF], [0.2; MAX_DOF], [1.0; MAX_DOF]);
    let want = forward_dynamics(&robot, &q, &dq, &tau, 0.0).unwrap();
    let mut got = [0.0; MAX_DOF];
    fd.accelerations(&q, &dq, &tau, &no_h, &mut got).unwrap();
    let off = (0..n).map(|i| (got[i] - want[i]).abs()).fold(0.0, f64::max);
    assert!(off > 1e-3, "h = 0 changes nothing? {off}");
}

#[test]
fn with_first_moments_the_work_of_constant_forces_equals_the_kinetic_energy_gained() {
    let (_, g, theta) = shifted();
    let mut fd = ForwardDynamics::new(&g);
    let n = g.n_dof();
    let mut s0 = Sample::zeroed(g.n_links);
    s0.tau[..n].copy_from_slice(&[0.2, -0.1, 0.5, 1.5, -0.8]);
    let mut x = [0.0; MAX_STATE];
    x[3] = 0.3;
    x[4] = -0.6;
    x[n + 2] = 0.01;
    x[n + 3] = 0.05;
    common::assert_work_equals_kinetic_energy_gained(&mut fd, s0, x, &theta);
}

/// The mass matrix is the Hessian of the kinetic energy: `qddot = M^-1 (Q - h)` at zero rate
/// with unit forces along each dof recovers the columns of M^-1, whose inverse must be the
/// second differences of `kinetic_energy` in the rates.
#[test]
fn the_mass_matrix_is_the_hessian_of_the_kinetic_energy() {
    let (_, g, theta) = shifted();
    let mut fd = ForwardDynamics::new(&g);
    let n = g.n_dof();
    let q = [0.1, -0.2, 0.4, 0.9, -0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut minv = nalgebra::DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        let mut tau = [0.0; MAX_DOF];
        tau[j] = 1.0;
        let mut qdd = [0.0; MAX_DOF];
        fd.accelerations(&q, &[0.0; MAX_DOF], &tau, &theta, &mut qdd)
            .unwrap();
        for i in 0..n {
            minv[(i, j)] = qdd[i];
        }
    }
    let m = minv.try_inverse().unwrap();
    let h = 1e-3;
    for i in 0..n {
        for j in 0..n {
            let mut e = |si: f64, sj: f64| {
                let mut dq = [0.0; MAX_DOF];
                dq[i] += si * h;
                dq[j] += sj * h;
                fd.kinetic_energy(&q[..n], &dq[..n], &theta)
            };
            let fd2 = (e(1.0, 1.0) - e(1.0, -1.0) - e(-1.0, 1.0) + e(-1.0, -1.0)) / (4.0 * h * h);
            assert!(
                (m[(i, j)] - fd2).abs() < 1e-6 * (1.0 + fd2.abs()),
                "M[{i},{j}] {} vs d2T {fd2}",
                m[(i, j)]
            );
        }
    }
}

/// The fit's coordinates (ln m, CoM offset, ln izz about the CoM) of the shifted robot map back
/// to the same accelerations.
#[test]
fn the_chart_of_the_shifted_robot_gives_the_same_dynamics() {
    let (robot, g, theta) = shifted();
    let unknown: Vec<usize> = (0..g.n_bodies() * 4).collect();
    let chart = Chart::new(&unknown);
    let mut z = [0.0; MAX_PARAMS];
    assert!(chart.to_z(&theta, &mut z));
    let mut back = [0.0; MAX_PARAMS];
    chart.to_theta(&z, &mut back);
    let mut fd = ForwardDynamics::new(&g);
    let (q, dq, tau) = ([0.3; MAX_DOF], [0.2; MAX_DOF], [1.0; MAX_DOF]);
    let want = forward_dynamics(&robot, &q, &dq, &tau, 0.0).unwrap();
    let mut got = [0.0; MAX_DOF];
    fd.accelerations(&q, &dq, &tau, &back, &mut got).unwrap();
    for i in 0..g.n_dof() {
        assert!((got[i] - want[i]).abs() < 1e-10 * (1.0 + want[i].abs()));
    }
}
