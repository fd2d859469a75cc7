//! The output-error model against physics: the forward dynamics from the regressor's structure
//! against `sensor_sim`'s recursive Newton-Euler (an independent formulation) and against
//! energy conservation; the sensitivity recursion against differences of whole simulated
//! trajectories; the batch fit on noise-free data from wrong guesses.

mod common;

use common::two_link::scenario;
use estimator_core::dynamics::{ForwardDynamics, MAX_STATE};
use estimator_core::output_error::{self, measured_state, OutputModel, Pass};
use sensor_sim::dynamics::Robot;
use sensor_sim::{Scenario, Simulator};
use shared_types::{ModelFile, NoiseConfig, Sample, MAX_DOF, MAX_PARAMS};

fn noise() -> NoiseConfig {
    NoiseConfig {
        q: 1.0e-4,
        dq: 5.0e-5,
        ddq: 1.0e-3,
        attitude: None,
    }
}

fn truth_model(sc: &Scenario) -> ModelFile {
    let mut m = sc.prior_model();
    m.robot = sc.robot.clone();
    m
}

fn quiet_samples(sc: &Scenario) -> Vec<Sample> {
    let mut quiet = sc.clone();
    quiet.noise = sensor_sim::sensors::NoiseModel::none(0);
    Simulator::new(&quiet)
        .unwrap()
        .map(|o| o.unwrap().truth.sample)
        .collect()
}

#[test]
fn forward_dynamics_equal_recursive_newton_euler() {
    let sc = scenario();
    let robot = Robot::from_model(&sc.robot);
    let mut fd = ForwardDynamics::new(&sc.robot.geometry());
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    common::assert_accelerations_equal_rnea(&mut fd, &robot, &theta, 1e-11);
}

#[test]
fn work_of_constant_forces_equals_kinetic_energy_gained() {
    let sc = scenario();
    let mut fd = ForwardDynamics::new(&sc.robot.geometry());
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    let n = sc.robot.n_dof();
    let mut s0 = Sample::zeroed(sc.robot.n_links());
    s0.tau[..n].copy_from_slice(&[0.0, 0.0, 0.5, 1.5, -0.8]);
    let mut x = [0.0; MAX_STATE];
    x[3] = 0.3;
    x[4] = -0.6;
    x[n + 3] = 0.05;
    common::assert_work_equals_kinetic_energy_gained(&mut fd, s0, x, &theta);
}

/// The predicted trajectory of a whole horizon from a start state and parameters.
fn simulate(
    m: &mut OutputModel,
    samples: &[Sample],
    x0: &[f64; MAX_STATE],
    theta: &[f64],
) -> Vec<[f64; MAX_STATE]> {
    let mut xs = vec![*x0];
    for k in 0..samples.len() - 1 {
        let seg = m.force_segment(samples, k);
        let mut next = [0.0; MAX_STATE];
        m.step(&xs[k], &seg, theta, &mut next, false).unwrap();
        xs.push(next);
    }
    xs
}

#[test]
fn noise_free_log_is_reproduced_by_the_model_from_its_first_state() {
    let sc = scenario();
    let samples = quiet_samples(&sc);
    let unknown = [2, 3];
    let mut m = OutputModel::new(&sc.robot.geometry(), &unknown, &noise(), None);
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    let xs = simulate(&mut m, &samples, &measured_state(&samples[0]), &theta);
    let n = sc.robot.n_dof();
    let (mut worst_q, mut worst_dq) = (0.0f64, 0.0f64);
    for (k, s) in samples.iter().enumerate() {
        for i in 0..n {
            worst_q = worst_q.max((xs[k][i] - s.q[i]).abs());
            worst_dq = worst_dq.max((xs[k][n + i] - s.dq[i]).abs());
        }
    }
    // far below the noise of any resolver (1e-4 rad) or tachometer (5e-5 rad/s)
    assert!(
        worst_q < 2e-8 && worst_dq < 2e-8,
        "q off by {worst_q:e}, dq by {worst_dq:e}"
    );
}

/// Where the light links snap after the heavy capture (`noise_resolver_0.01`, 9-13 s,
/// |qddot| up to 1.5 rad/s^2) the sub-steps keep the prediction from the true state at the
/// true parameters within the simulator's (1 ms RK4) samples far below the noise floors, where
/// one RK4 step per sample is off by 1e-6 rad/s.
#[test]
fn substeps_keep_the_model_below_the_noise_floors_where_the_links_snap() {
    use estimator_core::noise_floor::{DDQ_FLOOR, DQ_FLOOR, Q_FLOOR};
    use estimator_core::output_error::MAX_SUBSTEPS;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios/noise_resolver_0.01.toml");
    let sc = Scenario::load(&path).unwrap();
    let samples: Vec<Sample> = quiet_samples(&sc)[900..1300].to_vec();
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    let mut m = OutputModel::new(&sc.robot.geometry(), &[], &noise(), None);
    let n = m.n_dof();
    let x0 = measured_state(&samples[0]);
    let xs = simulate(&mut m, &samples, &x0, &theta);
    let (mut one, mut worst) = (x0, [0.0f64; 4]);
    for (k, s) in samples.iter().enumerate() {
        let mut qdd = [0.0; MAX_DOF];
        m.accelerations(&xs[k], &s.tau, &theta, &mut qdd).unwrap();
        for i in 0..n {
            worst[0] = worst[0].max((xs[k][i] - s.q[i]).abs());
            worst[1] = worst[1].max((xs[k][n + i] - s.dq[i]).abs());
            worst[2] = worst[2].max((qdd[i] - s.ddq[i]).abs());
            worst[3] = worst[3].max((one[n + i] - s.dq[i]).abs());
        }
        if k + 1 < samples.len() {
            let seg = m.force_segment(&samples, k);
            let mut next = [0.0; MAX_STATE];
            m.dynamics.rk4_step(&one, &seg, &theta, &mut next).unwrap();
            one = next;
        }
    }
    assert!(
        worst[0] < 0.1 * Q_FLOOR && worst[1] < 0.1 * DQ_FLOOR && worst[2] < DDQ_FLOOR,
        "q off by {:e}, dq by {:e}, ddq by {:e}",
        worst[0],
        worst[1],
        worst[2]
    );
    assert!(
        worst[3] > 1e3 * worst[1],
        "one step per sample: dq off by {:e}",
        worst[3]
    );
    let (steps, substeps) = m.substep_counts();
    assert_eq!(steps, samples.len() as u64 - 1);
    assert!(substeps > steps && substeps <= MAX_SUBSTEPS as u64 * steps);
}

#[test]
fn sensitivities_equal_differences_of_whole_trajectories() {
    let sc = scenario();
    let samples: Vec<Sample> = quiet_samples(&sc).into_iter().take(101).collect();
    let unknown = [1, 2, 5];
    let mut m = OutputModel::new(&sc.robot.geometry(), &unknown, &noise(), None);
    let mut theta = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut theta);
    let x0 = measured_state(&samples[0]);
    let mut pass = Pass::new();
    pass.begin(&m, &x0);
    let last = samples.len() - 1;
    for k in 0..=last {
        pass.take(&mut m, &theta, &samples, k, k < last).unwrap();
    }
    let (nx, nz) = (m.nx(), m.nz());
    for c in 0..nz {
        // central difference of the end state in the unknown z_c (x in units of its noise,
        // theta in the chart's coordinates: column 2 is the base's CoM x, an offset in metres)
        let (mut xp, mut xm, mut tp, mut tm) = (x0, x0, theta, theta);
        let h = 1e-4;
        if c < nx {
            xp[c] += h * m.x_scale(c);
            xm[c] -= h * m.x_scale(c);
        } else {
            let mut z = [0.0; MAX_PARAMS];
            assert!(m.chart().to_z(&theta, &mut z));
            let (mut zp, mut zm) = (z, z);
            zp[c - nx] += h;
            zm[c - nx] -= h;
            m.chart().to_theta(&zp, &mut tp);
            m.chart().to_theta(&zm, &mut tm);
        }
        let ep = *simulate(&mut m, &samples, &xp, &tp).last().unwrap();
        let em = *simulate(&mut m, &samples, &xm, &tm).last().unwrap();
        let scale = (0..nx)
            .map(|r| pass.sens.get(r, c).abs())
            .fold(0.0, f64::max);
        for r in 0..nx {
            let fd = (ep[r] - em[r]) / (2.0 * h);
            assert!(
                (pass.sens.get(r, c) - fd).abs() < 1e-5 * scale + 1e-12,
                "dx_end[{r}]/dz[{c}]: {} vs {fd}",
                pass.sens.get(r, c)
            );
        }
    }
}

#[test]
fn batch_fit_recovers_the_parameters_from_wrong_guesses_on_noise_free_data() {
    let sc = scenario();
    let samples = quiet_samples(&sc);
    let model = truth_model(&sc);
    let unknown = common::unknowns(&model);
    let mut m = OutputModel::new(&sc.robot.geometry(), &unknown, &noise(), None);
    let mut truth = [0.0; MAX_PARAMS];
    sc.robot.theta(&mut truth);
    let mut guess = truth;
    for (j, &c) in unknown.iter().enumerate() {
        guess[c] *= [1.3, 0.7, 1.35, 0.75, 1.25][j];
    }
    let fit = output_error::fit(&mut m, &samples, &guess, 10, 3).unwrap();
    for &c in &unknown {
        let rel = (fit.theta[c] - truth[c]).abs() / truth[c];
        assert!(
            rel < 1e-6,
            "column {c}: {} vs {} ({rel:e})",
            fit.theta[c],
            truth[c]
        );
    }
}
