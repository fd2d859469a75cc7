//! Synthetic sample streams for estimator-level tests: an arbitrary smooth trajectory with the
//! generalized forces of the true robot (inverse dynamics through the regressor, which
//! `regressor_vs_lagrange` checks against the Lagrange equations).

#![allow(dead_code)]

pub mod monte_carlo;
pub mod two_link;

use estimator_core::regressor::Regressor;
use shared_types::{BodyParam, ModelFile, NoiseConfig, ParamId, Sample, BASE_DOF, MAX_PARAMS};
use std::path::Path;

pub const MODEL: &str = r#"
name = "three-link test robot"
[[bodies]]
name = "base"
mass = 900.0
izz = 800.0
com = [0.05, -0.02]
joint = [0.6, 0.2]
[[bodies]]
name = "link1"
mass = 15.0
izz = 2.0
com = [0.8, 0.05]
joint = [1.6, 0.0]
[[bodies]]
name = "link2"
mass = 12.0
izz = 1.5
com = [0.7, -0.1]
joint = [1.4, 0.1]
[[bodies]]
name = "link3"
mass = 8.0
izz = 1.0
com = [0.5, 0.0]
joint = [1.0, 0.0]
[estimator]
estimate = ["base.mass", "base.izz", "link1.mass", "link1.izz", "link2.mass", "link2.izz", "link3.mass", "link3.izz"]
p0 = 1.0e6
forgetting = 0.99
[estimator.post_capture]
estimate = ["base.mass", "base.izz", "link3.mass", "link3.izz"]
initial = { "link3.mass" = 8.0, "link3.izz" = 1.0 }
com = { "link3" = [0.9, 0.3] }
"#;

pub fn model() -> ModelFile {
    ModelFile::parse(MODEL, Path::new("test.toml")).unwrap()
}

/// The same model with the regressor prefilter (1 Hz at the 100 Hz sample rate).
pub fn model_with_prefilter() -> ModelFile {
    let text = MODEL.replace(
        "forgetting = 0.99\n",
        "forgetting = 0.99\nprefilter = { cutoff_hz = 1.0, sample_rate_hz = 100.0 }\n",
    );
    ModelFile::parse(&text, Path::new("test-prefilter.toml")).unwrap()
}

/// The same model with `[estimator.noise]` (the noise-weighted, bias-compensated RLS).
pub fn model_with_noise() -> ModelFile {
    let text = format!("{MODEL}{NOISE}");
    ModelFile::parse(&text, Path::new("test-noise.toml")).unwrap()
}

/// The same model with `method = "trajectory"` (the moving-horizon output-error fit).
pub fn model_with_trajectory() -> ModelFile {
    let text = format!("{MODEL}{NOISE}").replace(
        "forgetting = 0.99\n",
        "forgetting = 0.99\nmethod = \"trajectory\"\n",
    );
    ModelFile::parse(&text, Path::new("test-trajectory.toml")).unwrap()
}

/// `[estimator.noise]` at the levels of `../shared/NOISE.md` (0.01 deg, 0.003 deg/s, 1e-4).
pub const NOISE: &str = "[estimator.noise]\nq = 1.745e-4\ndq = 5.236e-5\nddq = 1.0e-4\n";

/// The levels of `../shared/NOISE.md` (0.01 deg, 0.003 deg/s, 1e-4 on every coordinate) as a
/// planar robot's `[estimator.noise]` (no attitude).
pub const PAPER_NOISE: NoiseConfig = NoiseConfig {
    q: 1.745e-4,
    dq: 5.236e-5,
    ddq: 1.0e-4,
    attitude: None,
};

/// [`MODEL`]'s text with link3's CoM also unknown after the capture, guessed at `guess` (m).
pub fn model_text_with_link3_com_unknown(guess: [f64; 2]) -> String {
    let text = MODEL
        .replace(
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\"]",
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\", \
             \"link3.com_x\", \"link3.com_y\"]",
        )
        .replace(
            "com = { \"link3\" = [0.9, 0.3] }",
            &format!("com = {{ \"link3\" = [{:?}, {:?}] }}", guess[0], guess[1]),
        );
    assert!(
        text.contains("link3.com_x") && !text.contains("[0.9, 0.3]"),
        "link3's CoM became an unknown with its guess"
    );
    text
}

/// The indices of the parameters `model` estimates before the capture.
pub fn unknowns(model: &ModelFile) -> Vec<usize> {
    model
        .estimator
        .estimate
        .iter()
        .map(|id| id.index())
        .collect()
}

/// True parameters before and after capture (link3 becomes arm + payload).
pub fn truth(captured: bool) -> [f64; MAX_PARAMS] {
    let mut t = [0.0; MAX_PARAMS];
    let pre = [[1000.0, 950.0], [16.5, 2.3], [11.0, 1.2], [9.0, 1.1]];
    let post = [[980.0, 930.0], [16.5, 2.3], [11.0, 1.2], [120.0, 30.0]];
    for (k, [m, izz]) in (if captured { post } else { pre }).into_iter().enumerate() {
        t[ParamId::new(k, BodyParam::Mass).index()] = m;
        t[ParamId::new(k, BodyParam::Izz).index()] = izz;
    }
    t
}

/// Samples every 10 ms on a sum-of-sines trajectory; the gripper closes at `capture_at`.
pub fn samples(count: usize, capture_at: Option<usize>) -> Vec<Sample> {
    let m = model();
    let mut g = m.robot.geometry();
    let mut reg = Regressor::new();
    (0..count)
        .map(|i| {
            let captured = capture_at.is_some_and(|c| i >= c);
            if captured {
                g.com[3] = [0.9, 0.3];
            }
            let t = i as f64 * 0.01;
            let mut s = Sample::zeroed(3);
            s.t = t;
            for d in 0..BASE_DOF + 3 {
                let (a, w, ph) = (
                    0.3 / (1.0 + d as f64),
                    0.7 + 0.31 * d as f64,
                    0.4 * d as f64,
                );
                s.q[d] = a * (w * t + ph).sin() + 0.1 * d as f64;
                s.dq[d] = a * w * (w * t + ph).cos();
                s.ddq[d] = -a * w * w * (w * t + ph).sin();
            }
            s.gripper = captured;
            reg.build(&g, &s);
            reg.generalized_forces(&truth(captured), &mut s.tau);
            s
        })
        .collect()
}

/// Asserts that `fd`'s accelerations under `theta` equal the recursive Newton-Euler forward
/// dynamics of `robot` (`sensor_sim::dynamics`, an independent formulation) to `tol` relative
/// (of `1 + |qdd|`), in 20 states and forces spread over the joint space.
pub fn assert_accelerations_equal_rnea(
    fd: &mut estimator_core::dynamics::ForwardDynamics,
    robot: &sensor_sim::dynamics::Robot,
    theta: &[f64],
    tol: f64,
) {
    use shared_types::MAX_DOF;
    let n = fd.n_dof();
    for case in 0..20 {
        let c = case as f64;
        let (mut q, mut dq, mut tau) = ([0.0; MAX_DOF], [0.0; MAX_DOF], [0.0; MAX_DOF]);
        for i in 0..n {
            let f = (i + 1) as f64;
            q[i] = (0.7 * c + 1.3 * f).sin() * 1.5;
            dq[i] = (0.3 * c - 0.9 * f).cos() * 0.4;
            tau[i] = (1.1 * c + 0.5 * f).sin() * 3.0;
        }
        let want = sensor_sim::dynamics::forward_dynamics(robot, &q, &dq, &tau, 0.0).unwrap();
        let mut got = [0.0; MAX_DOF];
        fd.accelerations(&q, &dq, &tau, theta, &mut got).unwrap();
        for i in 0..n {
            assert!(
                (got[i] - want[i]).abs() < tol * (1.0 + want[i].abs()),
                "case {case} qdd[{i}]: {} vs RNEA {}",
                got[i],
                want[i]
            );
        }
    }
}

/// Integrates 2 s (1000 RK4 steps of 2 ms) under the constant forces of `s0` from state `x`
/// and asserts that the work of the forces, `Q' (q_end - q_start)` summed per step, equals the
/// kinetic energy gained (to 1e-9 of the work, which must be > 0.01 J).
pub fn assert_work_equals_kinetic_energy_gained(
    fd: &mut estimator_core::dynamics::ForwardDynamics,
    mut s0: Sample,
    mut x: [f64; estimator_core::dynamics::MAX_STATE],
    theta: &[f64],
) {
    use estimator_core::dynamics::{ForceSegment, MAX_STATE};
    let n = fd.n_dof();
    let e0 = fd.kinetic_energy(&x[..n], &x[n..2 * n], theta);
    let (mut work, h) = (0.0, 0.002);
    for k in 0..1000 {
        let mut s1 = s0;
        s0.t = k as f64 * h;
        s1.t = s0.t + h;
        let seg = ForceSegment::new(&[s0, s1], 0, 0.0);
        let mut next = [0.0; MAX_STATE];
        fd.rk4_step(&x, &seg, theta, &mut next).unwrap();
        // constant forces: work = Q' (q_end - q_start)
        work += (0..n).map(|i| s0.tau[i] * (next[i] - x[i])).sum::<f64>();
        x = next;
    }
    let e1 = fd.kinetic_energy(&x[..n], &x[n..2 * n], theta);
    assert!(work > 0.01, "the forces did work: {work}");
    assert!(
        (e1 - e0 - work).abs() < 1e-9 * work,
        "energy gained {} vs work {work}",
        e1 - e0
    );
}

/// The scenario's prior model with link4's CoM unknown from the capture on (or from the start
/// when the scenario begins captured), guessed at the pre-capture arm's CoM (1, 0) m.
pub fn link4_com_unknown(sc: &sensor_sim::Scenario) -> ModelFile {
    let mut model = sc.prior_model();
    let link4 = model.robot.body_index("link4").unwrap();
    let com = [
        ParamId::new(link4, BodyParam::ComX),
        ParamId::new(link4, BodyParam::ComY),
    ];
    let guess = [1.0, 0.0];
    match &mut model.estimator.post_capture {
        Some(pc) => {
            pc.estimate.extend(com);
            pc.com = vec![(link4, guess)];
        }
        None => {
            model.estimator.estimate.extend(com);
            model.robot.bodies[link4].com = guess;
        }
    }
    model
}
