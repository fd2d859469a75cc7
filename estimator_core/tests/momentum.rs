//! The momentum form of the Lagrange equations (`estimator_core::momentum`) against physics:
//! - its `p = dT/dqdot` and `dT/dq` are the derivatives of the kinetic energy of `dynamics`
//!   (an independent formula, by central differences), first moments included;
//! - on a noise-free simulated run (`sensor_sim`'s recursive Newton-Euler, RK4 at 1 ms) the
//!   momentum equations hold with the true parameters to integration accuracy, before and
//!   after a capture, and their least squares recovers the parameters from the restart values;
//! - the total linear and angular momentum of the free-floating robot, from the bodies'
//!   velocities (central differences in time of their CoM positions), is conserved without
//!   base forces, and equals the base rows of `p`.

use estimator_core::dynamics::ForwardDynamics;
use estimator_core::kinematics::KinematicsData;
use estimator_core::momentum::{MomentumEquations, MomentumRegressor};
use estimator_core::output_error::OutputModel;
use estimator_core::sqrt_info::SqrtInfo;
use sensor_sim::{Scenario, Simulator, Truth};
use shared_types::{BodyParam, Geometry, NoiseConfig, ParamId, Sample, MAX_BODIES, MAX_PARAMS};
use std::path::Path;

const NOISE: NoiseConfig = NoiseConfig {
    q: 1.745e-4,
    dq: 5.236e-5,
    ddq: 1.0e-4,
    attitude: None,
};

fn scenario(output_rate: f64) -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/capture_heavy_noise.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.replace("duration = 21.0", "duration = 2.0").replace(
        "output_rate = 100.0",
        &format!("output_rate = {output_rate}"),
    );
    Scenario::parse(&text, Path::new(path)).unwrap()
}

/// The noise-free samples and the truth of a run.
fn run(sc: &Scenario) -> Vec<Truth> {
    Simulator::new(sc)
        .unwrap()
        .map(|o| o.unwrap().truth)
        .collect()
}

/// The true geometry (reference points at the true CoMs) and parameters of `truth`.
fn true_model(sc: &Scenario, truth: &Truth) -> (Geometry, [f64; MAX_PARAMS]) {
    let mut g = sc.robot.geometry();
    let mut theta = [0.0; MAX_PARAMS];
    for k in 0..truth.n_bodies() {
        g.com[k] = truth.com[k];
        theta[ParamId::new(k, BodyParam::Mass).index()] = truth.mass[k];
        theta[ParamId::new(k, BodyParam::Izz).index()] = truth.izz[k];
    }
    (g, theta)
}

fn post_capture_unknowns() -> [usize; 4] {
    [
        ParamId::new(0, BodyParam::Mass).index(),
        ParamId::new(0, BodyParam::Izz).index(),
        ParamId::new(4, BodyParam::Mass).index(),
        ParamId::new(4, BodyParam::Izz).index(),
    ]
}

/// The largest residual of the momentum equations with `theta`, relative to the largest
/// term of its row (momentum change, dT/dq integral, force integral).
fn worst_relative_residual(
    g: &Geometry,
    unknown: &[usize],
    theta: &[f64; MAX_PARAMS],
    window: &[Sample],
) -> (f64, usize) {
    let model = OutputModel::new(g, unknown, &NOISE, Some(0.001));
    let mut eq = MomentumEquations::new();
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    let mut residuals = Vec::new();
    let rows = eq.for_each_row(&model, window, theta, |a, b| {
        let lhs: f64 = a.iter().zip(unknown).map(|(a, &c)| a * theta[c]).sum();
        let size = a
            .iter()
            .zip(unknown)
            .map(|(a, &c)| (a * theta[c]).abs())
            .fold(b.abs(), f64::max);
        residuals.push(lhs - b);
        scale = scale.max(size);
    });
    for r in residuals {
        worst = worst.max(r.abs() / scale);
    }
    (worst, rows)
}

#[test]
fn the_momentum_equations_hold_with_the_true_parameters_before_and_after_a_capture() {
    let sc = scenario(100.0);
    let truths = run(&sc);
    let before: Vec<&Truth> = truths.iter().filter(|t| t.mass[4] < 100.0).collect();
    let after: Vec<&Truth> = truths.iter().filter(|t| t.mass[4] > 100.0).collect();
    assert!(before.len() >= 90 && after.len() >= 90);
    // before: the paper robot, every mass and izz unknown
    let (g, theta) = true_model(&sc, before[0]);
    let all: Vec<usize> = (0..g.n_bodies())
        .flat_map(|k| {
            [
                ParamId::new(k, BodyParam::Mass).index(),
                ParamId::new(k, BodyParam::Izz).index(),
            ]
        })
        .collect();
    let window: Vec<Sample> = before.iter().map(|t| t.sample).collect();
    let (worst, rows) = worst_relative_residual(&g, &all, &theta, &window);
    assert_eq!(rows, (window.len() - 1) * g.n_dof());
    assert!(
        worst < 1e-8,
        "before the capture: relative residual {worst:e}"
    );
    // after: arm 4 + debris, the first second (the links snap at 3-5 s)
    let (g, theta) = true_model(&sc, after[0]);
    let window: Vec<Sample> = after.iter().take(100).map(|t| t.sample).collect();
    let (worst, _) = worst_relative_residual(&g, &post_capture_unknowns(), &theta, &window);
    assert!(
        worst < 1e-8,
        "after the capture: relative residual {worst:e}"
    );
}

#[test]
fn the_least_squares_of_the_momentum_equations_recovers_the_parameters_after_a_capture() {
    let sc = scenario(100.0);
    let truths = run(&sc);
    let after: Vec<&Truth> = truths.iter().filter(|t| t.mass[4] > 100.0).collect();
    let (g, truth) = true_model(&sc, after[0]);
    let unknown = post_capture_unknowns();
    // the restart values (arm 4 at its pre-capture values, 170x off) for the unknowns: only
    // the known parameters enter the rows
    let mut start = truth;
    start[unknown[2]] = 22.45;
    start[unknown[3]] = 3.75;
    let model = OutputModel::new(&g, &unknown, &NOISE, Some(0.001));
    let window: Vec<Sample> = after.iter().take(50).map(|t| t.sample).collect();
    let mut ls = SqrtInfo::new(unknown.len());
    let rows = MomentumEquations::new().add_rows(&model, &window, &start, &mut ls);
    assert_eq!(rows, 49 * g.n_dof());
    let mut z = [0.0; 4];
    assert!(ls.solve(&mut z));
    for (j, &c) in unknown.iter().enumerate() {
        let rel = (z[j] - truth[c]) / truth[c];
        assert!(rel.abs() < 1e-5, "{c}: {} against {}", z[j], truth[c]);
    }
}

/// `p` and `dT/dq` are the derivatives of `ForwardDynamics::kinetic_energy`, on a chain with
/// offset reference points (first moments) and every rate non-zero.
#[test]
fn momentum_and_dtdq_are_the_derivatives_of_the_kinetic_energy() {
    let n_links = 4;
    let mut g = Geometry {
        n_links,
        com: [[0.0; 2]; MAX_BODIES],
        joint: [[0.0; 2]; MAX_BODIES],
    };
    let mut theta = [0.0; MAX_PARAMS];
    for k in 0..=n_links {
        g.com[k] = [0.4 + 0.1 * k as f64, 0.05 * k as f64 - 0.1];
        g.joint[k] = [1.5 + 0.2 * k as f64, 0.1 - 0.05 * k as f64];
        let c = ParamId::new(k, BodyParam::Mass).index();
        theta[c] = 10.0 + 3.0 * k as f64;
        theta[c + 1] = 2.0 + 0.5 * k as f64;
        theta[c + 2] = 0.3 - 0.2 * k as f64;
        theta[c + 3] = 0.1 * k as f64 - 0.15;
    }
    let n = g.n_dof();
    let mut s = Sample::zeroed(n_links);
    for i in 0..n {
        s.q[i] = 0.3 * i as f64 - 0.5;
        s.dq[i] = 0.07 * i as f64 - 0.2;
    }
    let mut reg = MomentumRegressor::new();
    reg.build(&g, &s);
    let mut dynamics = ForwardDynamics::new(&g);
    let mut energy = |q: &[f64], dq: &[f64]| dynamics.kinetic_energy(q, dq, &theta);
    let h = 1e-5;
    for i in 0..n {
        let p: f64 = (0..reg.n_params())
            .map(|c| reg.momentum[(i, c)] * theta[c])
            .sum();
        let d: f64 = (0..reg.n_params())
            .map(|c| reg.dtdq[(i, c)] * theta[c])
            .sum();
        let (mut qp, mut qm, mut vp, mut vm) = (s.q, s.q, s.dq, s.dq);
        qp[i] += h;
        qm[i] -= h;
        vp[i] += h;
        vm[i] -= h;
        let fd_d = (energy(&qp, &s.dq) - energy(&qm, &s.dq)) / (2.0 * h);
        let fd_p = (energy(&s.q, &vp) - energy(&s.q, &vm)) / (2.0 * h);
        assert!(
            (p - fd_p).abs() < 1e-7 * (1.0 + p.abs()),
            "p[{i}] {p} vs {fd_p}"
        );
        assert!(
            (d - fd_d).abs() < 1e-7 * (1.0 + d.abs()),
            "dT/dq[{i}] {d} vs {fd_d}"
        );
    }
}

/// Total linear momentum `sum m_k v_k` and angular momentum about the inertial origin
/// `sum m_k r_k x v_k + izz_k w_k` from the bodies' CoM velocities (central differences in
/// time at 1 kHz of the CoM positions); `P`, `L` and the same from `p`.
fn totals(g: &Geometry, theta: &[f64; MAX_PARAMS], s: &[Sample; 3]) -> ([f64; 3], [f64; 3]) {
    let dt = s[2].t - s[0].t;
    let (mut kp, mut km) = (KinematicsData::new(), KinematicsData::new());
    kp.update(g, &s[2]);
    km.update(g, &s[0]);
    let mut mid = KinematicsData::new();
    mid.update(g, &s[1]);
    let mut total = [0.0; 3];
    for k in 0..g.n_bodies() {
        let m = theta[ParamId::new(k, BodyParam::Mass).index()];
        let izz = theta[ParamId::new(k, BodyParam::Izz).index()];
        let v = [
            (kp.com[k][0] - km.com[k][0]) / dt,
            (kp.com[k][1] - km.com[k][1]) / dt,
        ];
        let r = mid.com[k];
        total[0] += m * v[0];
        total[1] += m * v[1];
        total[2] += m * (r[0] * v[1] - r[1] * v[0]) + izz * mid.omega[k];
    }
    // the same from the generalized momenta: p_x, p_y are P; p_theta is L about the base
    // origin, L about the inertial origin adds r_base x P
    let mut reg = MomentumRegressor::new();
    reg.build(g, &s[1]);
    let p = |i: usize| -> f64 {
        (0..reg.n_params())
            .map(|c| reg.momentum[(i, c)] * theta[c])
            .sum()
    };
    let (px, py) = (p(0), p(1));
    let from_p = [px, py, p(2) + s[1].q[0] * py - s[1].q[1] * px];
    (total, from_p)
}

#[test]
fn the_total_momentum_is_conserved_without_base_forces_and_equals_the_base_momenta() {
    let sc = scenario(1000.0);
    let truths = run(&sc);
    for phase in [
        truths
            .iter()
            .filter(|t| t.mass[4] < 100.0)
            .collect::<Vec<_>>(),
        truths
            .iter()
            .filter(|t| t.mass[4] > 100.0)
            .collect::<Vec<_>>(),
    ] {
        let (g, theta) = true_model(&sc, phase[0]);
        let mut first: Option<[f64; 3]> = None;
        for w in phase.windows(3).step_by(37) {
            let s = [w[0].sample, w[1].sample, w[2].sample];
            let (total, from_p) = totals(&g, &theta, &s);
            let start = *first.get_or_insert(total);
            for i in 0..3 {
                let size = start[i].abs().max(1.0);
                assert!(
                    (total[i] - start[i]).abs() < 1e-6 * size,
                    "momentum {i} at t = {}: {} against {} at the start",
                    s[1].t,
                    total[i],
                    start[i]
                );
                assert!(
                    (from_p[i] - total[i]).abs() < 1e-6 * size,
                    "momentum {i} at t = {}: from p {} against {}",
                    s[1].t,
                    from_p[i],
                    total[i]
                );
            }
        }
    }
}
