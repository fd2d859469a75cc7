//! The output-error model's own error on noise-free data: per channel, the largest difference
//! between the measured samples and the model's prediction (`OutputModel::step`: RK4 sub-steps
//! chosen per sample, the forces interpolated) from the true state at a window's start, at the
//! true parameters, over windows of the given length; and the mean sub-steps per sample. What
//! `noise_floor` floors a declared noise level at.
//!
//! `cargo run --release -p estimator_core --example model_error -- [--window N] [--substeps N]
//! scenario.toml..` (`--substeps N`: N fixed sub-steps per sample instead of the model's
//! choice, 1 = the model before the sub-steps; with `MODEL_ERROR_TRACE` set: the worst error
//! every 0.5 s on stderr)

#[path = "../tests/common/monte_carlo.rs"]
mod monte_carlo;

use estimator_core::output_error::{measured_state, OutputModel};
use sensor_sim::Scenario;
use shared_types::{NoiseConfig, MAX_DOF, MAX_PARAMS};
use std::path::Path;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let window: usize = match args.iter().position(|a| a == "--window") {
        Some(i) => {
            let v = args.remove(i + 1).parse().expect("--window N");
            args.remove(i);
            v
        }
        None => 300,
    };
    let fixed: usize = match args.iter().position(|a| a == "--substeps") {
        Some(i) => {
            let v = args.remove(i + 1).parse().expect("--substeps N");
            args.remove(i);
            v
        }
        None => 0,
    };
    println!("largest (RMS) difference, model prediction - noise-free sample");
    println!(
        "| scenario | window (samples) | q (rad, m) | dq (rad/s, m/s) | ddq (rad/s^2, m/s^2) | sub-steps |"
    );
    println!("|---|---|---|---|---|---|");
    for path in &args {
        let sc = Scenario::load(Path::new(path)).unwrap_or_else(|e| panic!("{e}"));
        let truth = monte_carlo::truth_run(&sc);
        let prior = sc.prior_model();
        let noise = NoiseConfig {
            q: 1.0,
            dq: 1.0,
            ddq: 1.0,
            attitude: None,
        };
        let mut worst = [0.0f64; 3];
        let (mut sum2, mut count) = ([0.0f64; 3], 0usize);
        let (mut steps, mut substeps) = (0u64, 0u64);
        let mut start = 0;
        while start + 2 < truth.len() {
            let end = (start + window).min(truth.len());
            // one parameter set over the window: skip windows the robot changes in
            let (a, b) = (&truth[start], &truth[end - 1]);
            if a.mass != b.mass || a.izz != b.izz || a.com != b.com {
                start += window;
                continue;
            }
            let mut g = sc.robot.geometry();
            let mut theta = [0.0; MAX_PARAMS];
            for body in 0..=a.n_links {
                g.com[body] = a.com[body];
                theta[shared_types::ParamId::new(body, shared_types::BodyParam::Mass).index()] =
                    a.mass[body];
                theta[shared_types::ParamId::new(body, shared_types::BodyParam::Izz).index()] =
                    a.izz[body];
            }
            let samples: Vec<_> = truth[start..end].iter().map(|t| t.sample).collect();
            let mut m = OutputModel::new(&g, &[], &noise, prior.estimator.force_hold_s);
            let n = m.n_dof();
            let mut x = measured_state(&samples[0]);
            for k in 0..samples.len() {
                let s = &samples[k];
                let mut qdd = [0.0; MAX_DOF];
                m.accelerations(&x, &s.tau, &theta, &mut qdd).unwrap();
                if std::env::var("MODEL_ERROR_TRACE").is_ok() && k % 50 == 0 {
                    let e = (0..n)
                        .map(|i| (s.ddq[i] - qdd[i]).abs())
                        .fold(0.0, f64::max);
                    let eq = (0..n).map(|i| (s.q[i] - x[i]).abs()).fold(0.0, f64::max);
                    let amax = (0..n).map(|i| s.ddq[i].abs()).fold(0.0, f64::max);
                    eprintln!("t {:.2} q {eq:.1e} ddq {e:.1e} |ddq| {amax:.1e}", s.t);
                }
                count += n;
                for i in 0..n {
                    sum2[0] += (s.q[i] - x[i]).powi(2);
                    sum2[1] += (s.dq[i] - x[n + i]).powi(2);
                    sum2[2] += (s.ddq[i] - qdd[i]).powi(2);
                    worst[0] = worst[0].max((s.q[i] - x[i]).abs());
                    worst[1] = worst[1].max((s.dq[i] - x[n + i]).abs());
                    worst[2] = worst[2].max((s.ddq[i] - qdd[i]).abs());
                }
                if k + 1 < samples.len() {
                    let seg = m.force_segment(&samples, k);
                    let mut next = [0.0; estimator_core::dynamics::MAX_STATE];
                    if fixed > 0 {
                        m.dynamics
                            .rk4_substeps(&x, &seg, &theta, fixed, &mut next)
                            .unwrap();
                    } else {
                        m.step(&x, &seg, &theta, &mut next, false).unwrap();
                    }
                    x = next;
                }
            }
            let (a, b) = m.substep_counts();
            steps += a;
            substeps += b;
            start += window;
        }
        let mean = if fixed > 0 {
            fixed as f64
        } else {
            substeps as f64 / steps.max(1) as f64
        };
        println!(
            "| {} | {window} | {:.1e} ({:.1e}) | {:.1e} ({:.1e}) | {:.1e} ({:.1e}) | {:.2} |",
            Path::new(path).file_stem().unwrap().to_string_lossy(),
            worst[0],
            (sum2[0] / count.max(1) as f64).sqrt(),
            worst[1],
            (sum2[1] / count.max(1) as f64).sqrt(),
            worst[2],
            (sum2[2] / count.max(1) as f64).sqrt(),
            mean,
        );
    }
}
