//! `force_hold_s`: the commanded forces applied as a zero-order hold, checked against what the
//! simulation integrates (an independent finer integration from each sample with the held or
//! the smooth forces), the half-step delay a hold amounts to, the energy balance, the model
//! file's `[estimator] force_hold_s` and the refused values.

use sensor_sim::dynamics::{forward_dynamics, rk4_step, Robot, State};
use sensor_sim::{Scenario, Simulator};
use shared_types::MAX_DOF;
use std::path::Path;

/// Two links, sines on both joints (phase shift `shift_s` seconds later), `extra` top-level keys.
fn text(extra: &str, shift_s: f64) -> String {
    let phase = |f: f64, deg: f64| deg - 360.0 * f * shift_s;
    format!(
        "name = \"hold\"\nduration = 4.0\n{extra}\n\
         [robot]\n\
         [[robot.bodies]]\nname = \"base\"\nmass = 400.0\nizz = 250.0\ncom = [0.0, 0.0]\njoint = [0.5, 0.1]\n\
         [[robot.bodies]]\nname = \"link1\"\nmass = 12.0\nizz = 1.5\ncom = [0.6, 0.05]\njoint = [1.2, 0.0]\n\
         [[robot.bodies]]\nname = \"link2\"\nmass = 8.0\nizz = 0.8\ncom = [0.5, -0.04]\njoint = [1.0, 0.0]\n\
         [initial]\nq_deg = [20.0, -35.0]\ndq = [0.05, -0.02]\n\
         [[forces]]\nkind = \"sines\"\nchannel = \"tau1\"\nterms = [{{ amplitude = 2.0, frequency_hz = 1.3, phase_deg = {} }}, {{ amplitude = 0.7, frequency_hz = 0.31, phase_deg = {} }}]\n\
         [[forces]]\nkind = \"sines\"\nchannel = \"tau2\"\nterms = [{{ amplitude = 1.1, frequency_hz = 2.1, phase_deg = {} }}]\n\
         [estimator]\nestimate = [\"link1.mass\"]\np0 = 1.0e6\nforgetting = 1.0\n",
        phase(1.3, 10.0),
        phase(0.31, 0.0),
        phase(2.1, 75.0),
    )
}

fn parse(t: &str) -> Result<Scenario, String> {
    Scenario::parse(t, Path::new("hold.toml")).map_err(|e| e.to_string())
}

#[test]
fn held_forces_are_piecewise_constant_over_each_hold() {
    let sc = parse(&text("force_hold_s = 0.005", 0.0)).unwrap();
    let hold = sc.force_hold.unwrap();
    assert_eq!((hold.seconds, hold.steps), (0.005, 5));
    let sim = Simulator::new(&sc).unwrap();
    let mut changes = 0;
    for step in 0..2000u64 {
        let f = sim.held_force(step).unwrap();
        let start = step / 5 * 5;
        assert_eq!(f, sc.forces.at(start as f64 * sc.rk4_step), "step {step}");
        if step % 5 != 0 {
            assert_eq!(
                f,
                sim.held_force(step - 1).unwrap(),
                "step {step}: inside a hold"
            );
        } else if step > 0 && f != sim.held_force(step - 1).unwrap() {
            changes += 1;
        }
    }
    assert_eq!(changes, 399, "the held value changes at every new hold");
    let smooth = Simulator::new(&parse(&text("", 0.0)).unwrap()).unwrap();
    assert_eq!(smooth.held_force(3), None);
}

/// From every sample's true state, integrate to the next sample with 0.1 ms RK4 steps and the
/// forces `tau(t_k, t)`; the largest difference to the simulated next state (rad, rad/s).
fn mismatch(sc: &Scenario, tau: impl Fn(f64, f64) -> [f64; MAX_DOF]) -> f64 {
    let robot = Robot::from_model(&sc.robot);
    let n = robot.n_dof();
    let rows: Vec<_> = Simulator::new(sc)
        .unwrap()
        .map(|o| o.unwrap().truth.sample)
        .collect();
    let (h, sub) = (1.0e-4, 100);
    let mut worst = 0.0_f64;
    for w in rows.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let mut s = State {
            q: a.q,
            dq: a.dq,
            work: 0.0,
        };
        for i in 0..sub {
            let t = a.t + i as f64 * h;
            s = rk4_step(n, &s, t, h, |t, q, dq| {
                let f = tau(a.t, t);
                forward_dynamics(&robot, q, dq, &f, t).map(|acc| (acc, f))
            })
            .unwrap();
        }
        for d in 0..n {
            worst = worst
                .max((s.q[d] - b.q[d]).abs())
                .max((s.dq[d] - b.dq[d]).abs());
        }
    }
    worst
}

#[test]
fn the_simulation_integrates_the_forces_it_applies() {
    // a hold as long as the output period: constant forces from each sample to the next
    let held = parse(&text("force_hold_s = 0.01", 0.0)).unwrap();
    let smooth = parse(&text("", 0.0)).unwrap();
    let constant = |t_k: f64, _t: f64| held.forces.at(t_k);
    let varying = |_t_k: f64, t: f64| held.forces.at(t);
    let (hh, hs) = (mismatch(&held, constant), mismatch(&held, varying));
    let (sh, ss) = (mismatch(&smooth, constant), mismatch(&smooth, varying));
    eprintln!("held run: {hh:.1e} vs held, {hs:.1e} vs smooth; smooth run: {sh:.1e} vs held, {ss:.1e} vs smooth");
    // each run matches the forces it claims to, to the integrators' error, and not the other
    assert!(hh < 1e-10 && ss < 1e-10, "{hh} {ss}");
    assert!(hs > 1e-6 && sh > 1e-6, "{hs} {sh}");
    // and the logged forces are the applied ones: each row's tau is the held value (the
    // smooth forces at the row's instant, up to rounding of the instant)
    for o in Simulator::new(&held).unwrap() {
        let s = o.unwrap().sample;
        let f = held.forces.at(s.t);
        for d in 0..MAX_DOF {
            assert!((s.tau[d] - f[d]).abs() <= 1e-12 * f[d].abs(), "t = {}", s.t);
        }
    }
}

#[test]
fn a_one_step_hold_is_the_smooth_forces_half_a_step_late() {
    let end_state = |sc: &Scenario| {
        let mut sim = Simulator::new(sc).unwrap();
        while sim.next_output().unwrap().is_some() {}
        *sim.state()
    };
    let held = end_state(&parse(&text("force_hold_s = 0.001", 0.0)).unwrap());
    let smooth = end_state(&parse(&text("", 0.0)).unwrap());
    let late = end_state(&parse(&text("", 0.0005)).unwrap());
    let diff = |a: &State, b: &State| {
        (0..5)
            .map(|d| (a.dq[d] - b.dq[d]).abs() + (a.q[d] - b.q[d]).abs())
            .fold(0.0, f64::max)
    };
    let (to_smooth, to_late) = (diff(&held, &smooth), diff(&held, &late));
    eprintln!("1 ms hold after 4 s: {to_smooth:.2e} from smooth forces, {to_late:.2e} from them 0.5 ms late");
    assert!(to_smooth > 1e-7, "{to_smooth}");
    assert!(to_late < 0.02 * to_smooth, "{to_late} vs {to_smooth}");
}

#[test]
fn kinetic_energy_change_equals_the_work_of_the_held_forces() {
    let sc = parse(&text("force_hold_s = 0.005", 0.0)).unwrap();
    let mut sim = Simulator::new(&sc).unwrap();
    let t0 = sim.kinetic_energy();
    let (mut worst, mut most) = (0.0_f64, 0.0_f64);
    while sim.next_output().unwrap().is_some() {
        let w = sim.state().work;
        most = most.max(w.abs());
        worst = worst.max((sim.kinetic_energy() - t0 - w).abs());
    }
    assert!(most > 1e-3, "{most}");
    assert!(worst / most < 1e-8, "{worst} / {most}");
}

#[test]
fn the_model_says_how_the_forces_were_applied() {
    let held = parse(&text("force_hold_s = 0.002", 0.0)).unwrap();
    assert_eq!(held.prior_model().estimator.force_hold_s, Some(0.002));
    assert!(held
        .prior_model()
        .to_toml()
        .contains("force_hold_s = 0.002"));
    let smooth = parse(&text("", 0.0)).unwrap();
    assert_eq!(smooth.prior_model().estimator.force_hold_s, None);
    // told something else on purpose (a model error under test): [estimator] force_hold_s wins
    let told = text("force_hold_s = 0.002", 0.0).replace(
        "forgetting = 1.0\n",
        "forgetting = 1.0\nforce_hold_s = 0.001\n",
    );
    let told = parse(&told).unwrap();
    assert_eq!(told.force_hold.unwrap().seconds, 0.002);
    assert_eq!(told.prior_model().estimator.force_hold_s, Some(0.001));
}

#[test]
fn a_hold_off_the_grids_is_refused_by_name() {
    for (v, needle) in [
        ("0.0015", "force_hold_s = 0.0015 s: must be a whole number of rk4_step = 0.001 s steps"),
        ("0.003", "force_hold_s = 0.003 s: the output period (10 rk4 steps) must be a whole number of holds"),
        ("0.02", "the output period (10 rk4 steps) must be a whole number of holds (20 rk4 steps each)"),
        ("0.0", "force_hold_s = 0: must be positive"),
        ("-1.0", "force_hold_s = -1: must be positive"),
        ("nan", "force_hold_s = NaN: must be a finite number"),
    ] {
        let e = parse(&text(&format!("force_hold_s = {v}"), 0.0)).unwrap_err();
        assert!(e.contains("hold.toml") && e.contains(needle), "{v}: {e}");
    }
}
