//! The spatial simulator against conservation laws: free-floating (no base force or moment),
//! the total linear and angular momentum stay constant whatever the joint torques; the kinetic
//! energy changes by the work of the joint torques; the capture of a tumbling payload conserves
//! the momentum of robot + payload.

#[path = "../../estimator_core/tests/spatial_common/mod.rs"]
mod spatial_common;

use glam::{DMat3, DVec3};
use sensor_sim::spatial::dynamics::{Rates, SpatialChain, SpatialState};
use sensor_sim::spatial::{MassProperties, Payload};
use shared_types::spatial::SPATIAL_MAX_DOF;
use spatial_common::*;

fn tumbling_state(rng: &mut Rng, n: usize) -> SpatialState {
    let s = random_sample(rng, n);
    let mut st = SpatialState::at_rest();
    st.position = DVec3::new(s.q[0], s.q[1], s.q[2]);
    st.attitude = glam::DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]);
    st.q[..n].copy_from_slice(&s.q[7..7 + n]);
    st.u[..6 + n].copy_from_slice(&s.dq[..6 + n]);
    st
}

fn torques(n: usize) -> impl Fn(f64) -> Rates {
    move |t| {
        let mut tau = [0.0; SPATIAL_MAX_DOF];
        for j in 0..n {
            tau[6 + j] = 20.0 * (1.3 * t * (j + 1) as f64 + j as f64).sin();
        }
        tau
    }
}

#[test]
fn free_floating_momentum_is_conserved_and_energy_follows_the_work() {
    let mut rng = Rng(0x5eed_0101);
    for n in [1usize, 3, 7] {
        let robot = random_robot(&mut rng, n);
        let chain = SpatialChain::new(&robot);
        let mut st = tumbling_state(&mut rng, n);
        let tau = torques(n);
        let (p0, l0) = chain.momentum(&st);
        let e0 = chain.kinetic_energy(&st);
        let h = 1e-3;
        let mut work = 0.0;
        let power = |s: &SpatialState, t: f64| -> f64 {
            let f = tau(t);
            (0..n).map(|j| f[6 + j] * s.u[6 + j]).sum()
        };
        // Simpson over each step with the midpoint from a half step
        let mut t = 0.0;
        for _ in 0..1000 {
            let half = SpatialChain::rk4_step(&st, t, 0.5 * h, &|_| chain.clone(), &tau);
            let next = SpatialChain::rk4_step(&st, t, h, &|_| chain.clone(), &tau);
            work +=
                h / 6.0 * (power(&st, t) + 4.0 * power(&half, t + 0.5 * h) + power(&next, t + h));
            st = next;
            t += h;
        }
        let (p1, l1) = chain.momentum(&st);
        let e1 = chain.kinetic_energy(&st);
        let scale_p = p0.length().max(1.0);
        let scale_l = l0.length().max(1.0);
        assert!(
            (p1 - p0).length() < 1e-10 * scale_p,
            "n = {n}: linear {p0} -> {p1}"
        );
        assert!(
            (l1 - l0).length() < 1e-9 * scale_l,
            "n = {n}: angular {l0} -> {l1}"
        );
        assert!(
            (e1 - e0 - work).abs() < 1e-8 * e0.max(work.abs()),
            "n = {n}: energy {e0} -> {e1}, work {work}"
        );
        assert!((st.attitude.length() - 1.0).abs() < 1e-15);
        // the joints did move: a constant momentum is not a trivially frozen robot
        assert!(
            (e1 - e0).abs() > 1e-3 * e0,
            "n = {n}: energy barely changed"
        );
    }
}

#[test]
fn a_base_force_changes_linear_momentum_by_its_impulse() {
    let mut rng = Rng(0x5eed_0102);
    let n = 3;
    let chain = SpatialChain::new(&random_robot(&mut rng, n));
    let mut st = tumbling_state(&mut rng, n);
    let (p0, _) = chain.momentum(&st);
    let force = DVec3::new(3.0, -2.0, 1.0);
    let tau = |_t: f64| {
        let mut f = [0.0; SPATIAL_MAX_DOF];
        f[..3].copy_from_slice(&force.to_array());
        f[6] = 5.0;
        f
    };
    for i in 0..500 {
        st = SpatialChain::rk4_step(&st, i as f64 * 1e-3, 1e-3, &|_| chain.clone(), &tau);
    }
    let (p1, _) = chain.momentum(&st);
    assert!(
        (p1 - p0 - force * 0.5).length() < 1e-9 * p0.length().max(1.0),
        "{p0} {p1}"
    );
}

#[test]
fn capture_of_a_tumbling_payload_conserves_momentum() {
    let mut rng = Rng(0x5eed_0103);
    for n in [2usize, 7] {
        let robot = random_robot(&mut rng, n);
        let chain = SpatialChain::new(&robot);
        let st = tumbling_state(&mut rng, n);
        let payload = Payload {
            properties: MassProperties::new(
                300.0,
                [1.5, 0.3, -0.2],
                random_inertia(&mut rng, 50.0),
            ),
            velocity: DVec3::new(0.2, -0.1, 0.05),
            omega: DVec3::new(0.05, 0.1, -0.08),
        };
        let (p_r, l_r) = chain.momentum(&st);
        // the payload's momentum, its CoM where the last body holds it
        let f = chain.frames(&st);
        let rot = DMat3::from_quat(f.attitude[n]);
        let com = f.origin[n] + rot * payload.properties.com;
        let p_p = payload.velocity * payload.properties.mass;
        let l_p =
            com.cross(p_p) + rot * payload.properties.inertia * rot.transpose() * payload.omega;
        let (after, st_after) = chain.capture(&st, &payload);
        let (p_a, l_a) = after.momentum(&st_after);
        let scale = (p_r + p_p).length().max(1.0);
        assert!((p_a - p_r - p_p).length() < 1e-9 * scale, "n = {n}: linear");
        let scale = (l_r + l_p).length().max(1.0);
        assert!(
            (l_a - l_r - l_p).length() < 1e-9 * scale,
            "n = {n}: angular"
        );
        assert!(st_after.u != st.u);
        // the lump: mass adds, the CoM is the mass-weighted mean
        let b = after.bodies[n];
        assert_eq!(b.mass, robot.bodies[n].mass + 300.0);
        let expect = (DVec3::from_array(robot.bodies[n].com) * robot.bodies[n].mass
            + DVec3::new(1.5, 0.3, -0.2) * 300.0)
            / b.mass;
        assert!((b.com - expect).length() < 1e-12);
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_gives_the_energy() {
    let mut rng = Rng(0x5eed_0104);
    let n = 7;
    let chain = SpatialChain::new(&random_robot(&mut rng, n));
    let st = tumbling_state(&mut rng, n);
    let f = chain.frames(&st);
    let h = chain.mass_matrix(&f);
    assert!(h.cholesky().is_some());
    let quad: f64 = (0..6 + n)
        .flat_map(|i| (0..6 + n).map(move |j| (i, j)))
        .map(|(i, j)| st.u[i] * h[(i, j)] * st.u[j])
        .sum();
    let t = chain.kinetic_energy(&st);
    assert!((0.5 * quad - t).abs() < 1e-11 * t, "{} vs {t}", 0.5 * quad);
}

/// The spatial simulator against the planar one (two independent implementations): a spatial
/// robot whose joints all turn about z, with CoMs and joints in the plane, moving in the plane
/// must have the planar robot's accelerations, and nothing out of the plane.
#[test]
fn planar_motion_matches_the_planar_simulator() {
    use shared_types::spatial::{SpatialBody, SpatialRobot};
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/case2_postcapture_medium.toml"
    );
    let planar = sensor_sim::Scenario::load(std::path::Path::new(path))
        .unwrap()
        .robot;
    let mut bodies = Vec::new();
    for (k, b) in planar.bodies.iter().enumerate() {
        let joint_pos = if k == 0 {
            [0.0; 3]
        } else {
            let j = planar.bodies[k - 1].joint;
            [j[0], j[1], 0.0]
        };
        bodies.push(SpatialBody {
            name: b.name.clone(),
            mass: b.mass,
            com: [b.com[0], b.com[1], 0.0],
            inertia: [0.6 * b.izz, 0.5 * b.izz, b.izz, 0.0, 0.0, 0.0],
            joint_pos,
            joint_axis: if k == 0 { [0.0; 3] } else { [0.0, 0.0, 1.0] },
            tool: [0.0; 3],
        });
    }
    let spatial = SpatialChain::new(&SpatialRobot {
        name: "planar".into(),
        bodies,
    });
    let robot = sensor_sim::dynamics::Robot::from_model(&planar);
    let n = planar.n_links();
    let mut rng = Rng(0x5eed_0105);
    for _ in 0..20 {
        let (mut q, mut dq, mut tau) = ([0.0; 11], [0.0; 11], [0.0; 11]);
        for i in 0..3 + n {
            q[i] = rng.uniform(-2.0, 2.0);
            dq[i] = rng.uniform(-0.5, 0.5);
            tau[i] = rng.uniform(-5.0, 5.0);
        }
        let ddq = sensor_sim::dynamics::forward_dynamics(&robot, &q, &dq, &tau, 0.0).unwrap();
        let mut st = SpatialState::at_rest();
        st.position = DVec3::new(q[0], q[1], 0.0);
        st.attitude = glam::DQuat::from_rotation_z(q[2]);
        st.q[..n].copy_from_slice(&q[3..3 + n]);
        st.u[..6 + n]
            .copy_from_slice(&[&[dq[0], dq[1], 0.0, 0.0, 0.0, dq[2]][..], &dq[3..3 + n]].concat());
        let mut f = [0.0; SPATIAL_MAX_DOF];
        f[0] = tau[0];
        f[1] = tau[1];
        f[5] = tau[2];
        f[6..6 + n].copy_from_slice(&tau[3..3 + n]);
        let du = spatial.accelerations(&st, &f);
        let expect = [&[ddq[0], ddq[1], 0.0, 0.0, 0.0, ddq[2]][..], &ddq[3..3 + n]].concat();
        let scale = expect.iter().fold(1e-3f64, |a, x| a.max(x.abs()));
        for i in 0..6 + n {
            assert!(
                (du[i] - expect[i]).abs() < 1e-9 * scale,
                "dof {i}: spatial {} vs planar {}",
                du[i],
                expect[i]
            );
        }
    }
}
