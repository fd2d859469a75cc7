//! Physics checks of the RNEA dynamics, independent of any regressor: conservation of
//! momentum, energy balance, finite-difference Jacobians, the mass matrix as
//! `sum_k m_k Jv_k' Jv_k + I_k Jw_k' Jw_k`, and the capture impulse.

use sensor_sim::capture::{capture, Payload};
use sensor_sim::dynamics::{
    kinetic_energy, mass_matrix, momentum, rnea, Dof, Kinematics, Momentum, Robot,
};
use sensor_sim::{Scenario, Simulator};
use shared_types::{BASE_DOF, MAX_DOF};
use std::path::Path;

/// A chain of `n` links with uneven masses, non-zero CoM y offsets and bent joints.
fn chain_toml(n: usize) -> String {
    let mut s = String::from(
        "[[robot.bodies]]\nname = \"base\"\nmass = 500.0\nizz = 300.0\ncom = [0.05, -0.03]\njoint = [0.6, 0.2]\n",
    );
    for k in 1..=n {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        s += &format!(
            "[[robot.bodies]]\nname = \"link{k}\"\nmass = {}\nizz = {}\ncom = [{}, {}]\njoint = [{}, {}]\n",
            10.0 + 3.0 * k as f64,
            1.0 + 0.5 * k as f64,
            0.5 + 0.1 * k as f64,
            0.05 * sign,
            1.0 + 0.1 * k as f64,
            0.02 * k as f64
        );
    }
    s
}

fn list(n: usize, f: impl Fn(usize) -> f64) -> String {
    (0..n)
        .map(|k| format!("{}", f(k)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A free-floating scenario of `n` links with multi-sine torques on every joint.
fn scenario_text(n: usize, duration: f64, extra: &str) -> String {
    let mut s = format!(
        "name = \"chain{n}\"\nduration = {duration}\n{}",
        chain_toml(n)
    );
    s += &format!(
        "[initial]\nbase = [0.3, -0.2, 0.1]\nbase_rate = [0.01, -0.02, 0.005]\nq_deg = [{}]\ndq = [{}]\n",
        list(n, |k| 15.0 + 7.0 * k as f64),
        list(n, |k| 0.02 * (k as f64 - 1.5))
    );
    for k in 1..=n {
        s += &format!(
            "[[forces]]\nkind = \"sines\"\nchannel = \"tau{k}\"\noffset = {}\nterms = [{{ amplitude = {}, frequency_hz = {}, phase_deg = {} }}, {{ amplitude = 0.3, frequency_hz = 0.37 }}]\n",
            0.1 / k as f64,
            1.0 + 0.2 * k as f64,
            0.05 * k as f64,
            30.0 * k as f64
        );
    }
    s += extra;
    s += "[estimator]\nestimate = [\"base.mass\"]\np0 = 1.0e6\nforgetting = 0.99\n";
    s
}

fn parse(text: &str) -> Scenario {
    Scenario::parse(text, Path::new("test.toml")).unwrap()
}

fn rel(a: Momentum, b: Momentum) -> (f64, f64) {
    let dl = ((a.linear[0] - b.linear[0]).powi(2) + (a.linear[1] - b.linear[1]).powi(2)).sqrt();
    let nl = (b.linear[0].powi(2) + b.linear[1].powi(2)).sqrt();
    (dl / nl, (a.angular - b.angular).abs() / b.angular.abs())
}

#[test]
fn momentum_is_conserved_without_base_forces() {
    for n in [3, 4, 7] {
        let sc = parse(&scenario_text(n, 60.0, ""));
        let mut sim = Simulator::new(&sc).unwrap();
        let p0 = sim.momentum();
        let (mut worst_l, mut worst_a) = (0.0_f64, 0.0_f64);
        while let Some(out) = sim.next_output().unwrap() {
            let r = Robot::from_model(&sc.robot);
            let p = momentum(&r, &out.truth.sample.q, &out.truth.sample.dq);
            let (l, a) = rel(p, p0);
            worst_l = worst_l.max(l);
            worst_a = worst_a.max(a);
        }
        eprintln!(
            "{n} links, 60 s at 1 ms: momentum drift linear {worst_l:.2e}, angular {worst_a:.2e}"
        );
        assert!(worst_l < 1e-9 && worst_a < 1e-9, "{worst_l} {worst_a}");
        // The joints really moved: not a trivially conserved state.
        assert!((sim.state().q[BASE_DOF] - sc.initial_q[BASE_DOF]).abs() > 0.1);
    }
}

#[test]
fn kinetic_energy_change_equals_work_of_the_forces() {
    let base_forces = "[[forces]]\nkind = \"sines\"\nchannel = \"fx\"\nterms = [{ amplitude = 5.0, frequency_hz = 0.1 }]\n\
        [[forces]]\nkind = \"step\"\nchannel = \"fy\"\nat = 3.0\nbefore = -2.0\nafter = 4.0\n\
        [[forces]]\nkind = \"constant\"\nchannel = \"torque_base\"\nvalue = 1.5\n";
    for (n, extra) in [(3, ""), (7, ""), (4, base_forces)] {
        let sc = parse(&scenario_text(n, 20.0, extra));
        let mut sim = Simulator::new(&sc).unwrap();
        let t0 = sim.kinetic_energy();
        let mut worst = 0.0_f64;
        let mut max_work = 0.0_f64;
        while sim.next_output().unwrap().is_some() {
            let w = sim.state().work;
            let dt = sim.kinetic_energy() - t0;
            max_work = max_work.max(w.abs());
            worst = worst.max((dt - w).abs());
        }
        let rel = worst / max_work;
        eprintln!(
            "{n} links{}: |dT - W| max {worst:.2e} J, relative to max |W| = {max_work:.3e} J: {rel:.2e}",
            if extra.is_empty() { "" } else { " with base forces" }
        );
        assert!(rel < 1e-8, "{rel}");
    }
}

fn robot(n: usize) -> Robot {
    let text = scenario_text(n, 1.0, "");
    Robot::from_model(&parse(&text).robot)
}

fn some_q(n: usize) -> Dof {
    let mut q = [0.0; MAX_DOF];
    q[0] = 0.7;
    q[1] = -1.3;
    q[2] = 0.4;
    for k in 0..n {
        q[BASE_DOF + k] = 0.3 + 0.45 * k as f64 * if k % 2 == 0 { 1.0 } else { -1.0 };
    }
    q
}

#[test]
fn com_jacobians_equal_finite_differences() {
    for n in [1, 3, 7] {
        let r = robot(n);
        let q = some_q(n);
        let kin = Kinematics::new(&r, &q);
        let h = 1e-6;
        let mut worst = 0.0_f64;
        for k in 0..r.n_bodies() {
            let jv = kin.com_jacobian(k);
            let jw = kin.angular_jacobian(k);
            for i in 0..r.n_dof() {
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let (kp, km) = (Kinematics::new(&r, &qp), Kinematics::new(&r, &qm));
                for (a, row) in jv.iter().enumerate() {
                    let fd = (kp.com[k][a] - km.com[k][a]) / (2.0 * h);
                    worst = worst.max((fd - row[i]).abs());
                }
                let fd_w = (kp.phi[k] - km.phi[k]) / (2.0 * h);
                worst = worst.max((fd_w - jw[i]).abs());
            }
        }
        eprintln!("{n} links: max |Jacobian - central FD| = {worst:.2e}");
        assert!(worst < 1e-8, "{worst}");
    }
}

#[test]
fn mass_matrix_is_spd_and_equals_the_matrix_set_sum() {
    for n in [1, 3, 4, 7] {
        let r = robot(n);
        let q = some_q(n);
        let kin = Kinematics::new(&r, &q);
        let m = mass_matrix(&r, &kin);
        let nd = r.n_dof();
        // The paper's M = sum_k m_k Jv_k' Jv_k + I_k Jw_k' Jw_k from the FD-checked Jacobians.
        let mut worst = 0.0_f64;
        let mut asym = 0.0_f64;
        let mut scale = 0.0_f64;
        for i in 0..nd {
            for j in 0..nd {
                let mut s = 0.0;
                for k in 0..r.n_bodies() {
                    let jv = kin.com_jacobian(k);
                    let jw = kin.angular_jacobian(k);
                    s += r.mass[k] * (jv[0][i] * jv[0][j] + jv[1][i] * jv[1][j])
                        + r.izz[k] * jw[i] * jw[j];
                }
                worst = worst.max((m[(i, j)] - s).abs());
                asym = asym.max((m[(i, j)] - m[(j, i)]).abs());
                scale = scale.max(s.abs());
            }
        }
        let sub = m.view((0, 0), (nd, nd)).clone_owned();
        let eig = sub.symmetric_eigenvalues();
        let min_eig = eig.iter().cloned().fold(f64::INFINITY, f64::min);
        eprintln!(
            "{n} links: |M_rnea - sum m Jv'Jv + I Jw'Jw| max {:.2e} (relative), asymmetry {asym:.1e}, min eigenvalue {min_eig:.3e}",
            worst / scale
        );
        assert!(worst / scale < 1e-13, "{worst}");
        assert!(asym / scale < 1e-13);
        assert!(min_eig > 0.0);
        // T = 1/2 dq' M dq agrees with the per-body kinetic energy.
        let dq = some_q(n).map(|x| 0.3 * x - 0.1);
        let mut t = 0.0;
        for i in 0..nd {
            for j in 0..nd {
                t += 0.5 * dq[i] * m[(i, j)] * dq[j];
            }
        }
        assert!((t - kinetic_energy(&r, &q, &dq)).abs() < 1e-12 * t);
    }
}

#[test]
fn rnea_matches_lagrange_by_finite_differences_of_the_energy() {
    // tau = d/dt(dT/dqdot) - dT/dq with T from the Jacobians, evaluated by finite differences
    // along the motion: d/dt(M dq) = M ddq + (dM/dq . dq) dq.
    let n = 4;
    let r = robot(n);
    let q = some_q(n);
    let nd = r.n_dof();
    let dq: Dof = std::array::from_fn(|i| if i < nd { 0.2 - 0.07 * i as f64 } else { 0.0 });
    let ddq: Dof = std::array::from_fn(|i| if i < nd { 0.05 * i as f64 - 0.1 } else { 0.0 });
    let h = 1e-6;
    let tau = rnea(&r, &Kinematics::new(&r, &q), &dq, &ddq);
    let m_at = |q: &Dof| mass_matrix(&r, &Kinematics::new(&r, q));
    let m = m_at(&q);
    let (mut qp, mut qm) = (q, q);
    for i in 0..nd {
        qp[i] += h * dq[i];
        qm[i] -= h * dq[i];
    }
    let mdot = (m_at(&qp) - m_at(&qm)) / (2.0 * h);
    let mut worst = 0.0_f64;
    for i in 0..nd {
        let (mut qi_p, mut qi_m) = (q, q);
        qi_p[i] += h;
        qi_m[i] -= h;
        let dt_dqi = (kinetic_energy(&r, &qi_p, &dq) - kinetic_energy(&r, &qi_m, &dq)) / (2.0 * h);
        let lagrange: f64 = (0..nd)
            .map(|j| m[(i, j)] * ddq[j] + mdot[(i, j)] * dq[j])
            .sum::<f64>()
            - dt_dqi;
        worst = worst.max((lagrange - tau[i]).abs());
    }
    eprintln!("RNEA vs Lagrange (FD): max |diff| = {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn capture_conserves_total_momentum() {
    for n in [3, 4, 7] {
        let r = robot(n);
        let q = some_q(n);
        let dq: Dof = std::array::from_fn(|i| {
            if i < r.n_dof() {
                0.1 - 0.03 * i as f64
            } else {
                0.0
            }
        });
        let p = Payload {
            mass: 300.0,
            izz: 45.0,
            com: [1.7, 0.6],
            velocity: [0.2, -0.15, 0.05],
        };
        let kin = Kinematics::new(&r, &q);
        let before = momentum(&r, &q, &dq);
        let pc = kin.point(n, p.com);
        let mv = [p.mass * p.velocity[0], p.mass * p.velocity[1]];
        let total = Momentum {
            linear: [before.linear[0] + mv[0], before.linear[1] + mv[1]],
            angular: before.angular + pc[0] * mv[1] - pc[1] * mv[0] + p.izz * p.velocity[2],
        };
        let (new, dq_plus) = capture(&r, &p, &q, &dq, 1.0).unwrap();
        let after = momentum(&new, &q, &dq_plus);
        let (l, a) = rel(after, total);
        eprintln!("{n} links: capture momentum error linear {l:.2e}, angular {a:.2e} (relative)");
        assert!(l < 1e-12 && a < 1e-12, "{l} {a}");
        assert_eq!(new.mass[n], r.mass[n] + p.mass);
        // Payload at rest: the robot slows down.
        let rest = Payload {
            velocity: [0.0; 3],
            ..p
        };
        let (new, dq_rest) = capture(&r, &rest, &q, &dq, 1.0).unwrap();
        let (l, a) = rel(momentum(&new, &q, &dq_rest), before);
        assert!(l < 1e-12 && a < 1e-12, "{l} {a}");
    }
}

#[test]
fn logged_accelerations_match_the_rates_and_forces_of_the_row() {
    let text = scenario_text(3, 2.0, "").replace("duration", "output_rate = 1000.0\nduration");
    let sc = parse(&text);
    let rows: Vec<_> = Simulator::new(&sc)
        .unwrap()
        .map(|r| r.unwrap().truth.sample)
        .collect();
    let r = Robot::from_model(&sc.robot);
    let dt = 1.0 / sc.output_rate;
    let mut worst_fd = 0.0_f64;
    let mut worst_tau = 0.0_f64;
    let mut scale = 0.0_f64;
    for w in rows.windows(3) {
        let s = &w[1];
        for i in 0..s.n_dof() {
            let fd = (w[2].dq[i] - w[0].dq[i]) / (2.0 * dt);
            worst_fd = worst_fd.max((fd - s.ddq[i]).abs());
            scale = scale.max(s.ddq[i].abs());
        }
        let tau = rnea(&r, &Kinematics::new(&r, &s.q), &s.dq, &s.ddq);
        for (t, logged) in tau.iter().zip(&s.tau).take(s.n_dof()) {
            worst_tau = worst_tau.max((t - logged).abs());
        }
    }
    eprintln!(
        "logged ddq vs central FD of logged dq at 1 kHz: {:.2e} relative",
        worst_fd / scale
    );
    assert!(worst_fd < 1e-4 * scale, "{worst_fd} {scale}");
    assert!(worst_tau < 1e-10, "{worst_tau}");
}
