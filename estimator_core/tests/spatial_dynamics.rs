//! The spatial forward dynamics of the estimator (mass matrix as the kinetic energy's Hessian,
//! bias forces from the regressor) against physics: the simulator's recursive Newton-Euler
//! about the CoMs (an independent formulation) at random states of random chains, the same
//! trajectory under the same forces, the inverse dynamics (`Y theta` from the body wrenches)
//! at the simulator's accelerations giving back the forces, and the work of the forces against
//! the change of kinetic energy.

mod spatial_common;

use estimator_core::spatial::dynamics::{SpatialForwardDynamics, SpatialRates, SpatialStateVec};
use estimator_core::spatial::SpatialGeometry;
use glam::{DQuat, DVec3};
use sensor_sim::spatial::{SpatialChain, SpatialState};
use shared_types::spatial::SpatialSample;
use spatial_common::*;

fn state_of(s: &SpatialSample, n: usize) -> (SpatialStateVec, SpatialState) {
    let mut x = [0.0; 27];
    x[..7 + n].copy_from_slice(&s.q[..7 + n]);
    x[7 + n..13 + 2 * n].copy_from_slice(&s.dq[..6 + n]);
    let mut st = SpatialState::at_rest();
    st.position = DVec3::new(s.q[0], s.q[1], s.q[2]);
    st.attitude = DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]);
    st.q[..n].copy_from_slice(&s.q[7..7 + n]);
    st.u[..6 + n].copy_from_slice(&s.dq[..6 + n]);
    (x, st)
}

fn theta_of(robot: &shared_types::spatial::SpatialRobot) -> Vec<f64> {
    let mut theta = vec![0.0; robot.n_params()];
    robot.barycentric_theta(&mut theta);
    theta
}

/// Smooth forces on every coordinate (base force and moment, joint torques).
fn forces(t: f64, n: usize, out: &mut SpatialRates) {
    for (i, f) in out.iter_mut().enumerate().take(6 + n) {
        let a = if i < 6 { 20.0 } else { 5.0 };
        *f = a * (0.7 * t * (1.0 + i as f64) + 0.3 * i as f64).sin();
    }
}

#[test]
fn accelerations_match_the_simulators_newton_euler() {
    let mut rng = Rng(0x5eed_d1a0);
    for n in [1usize, 2, 4, 7] {
        for _ in 0..5 {
            let robot = random_robot(&mut rng, n);
            let s = random_sample(&mut rng, n);
            let (x, st) = state_of(&s, n);
            let mut tau = [0.0; 13];
            for t in tau.iter_mut().take(6 + n) {
                *t = rng.uniform(-50.0, 50.0);
            }
            let expected = SpatialChain::new(&robot).accelerations(&st, &tau);
            let mut fd = SpatialForwardDynamics::new(&SpatialGeometry::new(&robot));
            let mut got = [0.0; 13];
            fd.accelerations(&x, &theta_of(&robot), &tau, &mut got)
                .unwrap();
            let scale = expected.iter().map(|v| v.abs()).fold(1.0, f64::max);
            for i in 0..6 + n {
                assert!(
                    (got[i] - expected[i]).abs() < 1e-9 * scale,
                    "n = {n} dof {i}: {} vs Newton-Euler {}",
                    got[i],
                    expected[i]
                );
            }
            // the inverse dynamics at the Newton-Euler accelerations gives back the forces
            let mut back = [0.0; 13];
            let mut du = [0.0; 13];
            du[..6 + n].copy_from_slice(&expected[..6 + n]);
            fd.inverse_dynamics(&x, &du, &theta_of(&robot), &mut back);
            let big = tau.iter().map(|v| v.abs()).fold(1.0, f64::max);
            for i in 0..6 + n {
                assert!(
                    (back[i] - tau[i]).abs() < 1e-9 * big,
                    "n = {n} dof {i}: inverse dynamics {} vs force {}",
                    back[i],
                    tau[i]
                );
            }
            // the mass matrix is the simulator's too (its kinetic energy)
            let energy = fd.kinetic_energy(&x, &theta_of(&robot));
            let sim = SpatialChain::new(&robot).kinetic_energy(&st);
            assert!(
                (energy - sim).abs() < 1e-10 * sim.abs().max(1.0),
                "{energy} vs {sim}"
            );
        }
    }
}

/// 2 s of RK4 at 1 ms under the same smooth forces from the same state: the estimator's
/// dynamics and the simulator's follow the same trajectory, and the kinetic energy changes
/// by the work of the forces (Simpson's rule on the power at the steps).
#[test]
fn rk4_trajectory_matches_the_simulator_and_energy_equals_work() {
    let mut rng = Rng(0x5eed_d1a1);
    for n in [2usize, 7] {
        let robot = random_robot(&mut rng, n);
        let mut s = random_sample(&mut rng, n);
        for v in &mut s.dq[..6 + n] {
            *v *= 0.3;
        }
        let (mut x, mut st) = state_of(&s, n);
        let theta = theta_of(&robot);
        let chain = SpatialChain::new(&robot);
        let mut fd = SpatialForwardDynamics::new(&SpatialGeometry::new(&robot));
        let (h, steps) = (1e-3, 2000);
        let force = |t: f64, out: &mut SpatialRates| forces(t, n, out);
        let power = |x: &SpatialStateVec, t: f64| {
            let mut f = [0.0; 13];
            forces(t, n, &mut f);
            (0..6 + n).map(|i| f[i] * x[7 + n + i]).sum::<f64>()
        };
        let e0 = fd.kinetic_energy(&x, &theta);
        let mut p = vec![power(&x, 0.0)];
        for k in 0..steps {
            let t = k as f64 * h;
            x = fd.rk4_step(&x, t, h, &theta, &force).unwrap();
            st = SpatialChain::rk4_step(&st, t, h, &|_| chain.clone(), &|t| {
                let mut f = [0.0; 13];
                forces(t, n, &mut f);
                f
            });
            p.push(power(&x, t + h));
            let norm = x[3..7].iter().map(|v| v * v).sum::<f64>();
            assert!((norm - 1.0).abs() < 1e-14, "quaternion norm^2 {norm}");
        }
        let (x_sim, _) = {
            let mut q = SpatialSample::zeroed(n);
            q.q[..3].copy_from_slice(&st.position.to_array());
            q.q[3..7].copy_from_slice(&[
                st.attitude.w,
                st.attitude.x,
                st.attitude.y,
                st.attitude.z,
            ]);
            q.q[7..7 + n].copy_from_slice(&st.q[..n]);
            q.dq[..6 + n].copy_from_slice(&st.u[..6 + n]);
            state_of(&q, n)
        };
        // the quaternion's sign is free: compare the attitude as a rotation
        let sign = if (3..7).map(|i| x[i] * x_sim[i]).sum::<f64>() < 0.0 {
            -1.0
        } else {
            1.0
        };
        for i in 0..13 + 2 * n {
            let want = if (3..7).contains(&i) {
                sign * x_sim[i]
            } else {
                x_sim[i]
            };
            assert!(
                (x[i] - want).abs() < 1e-8 * want.abs().max(1.0),
                "n = {n}: state {i} {} vs simulator {}",
                x[i],
                want
            );
        }
        let work: f64 = (0..steps / 2)
            .map(|j| h / 3.0 * (p[2 * j] + 4.0 * p[2 * j + 1] + p[2 * j + 2]))
            .sum();
        let e1 = fd.kinetic_energy(&x, &theta);
        assert!(
            (e1 - e0 - work).abs() < 1e-8 * e0.max(e1).max(work.abs()),
            "n = {n}: kinetic energy {e0} -> {e1} (change {}) but work {work}",
            e1 - e0
        );
        assert!(work.abs() > 1e-3 * e0, "the forces do work: {work}");
    }
}
