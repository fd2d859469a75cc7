//! The bench stream's windows simulated open loop at the truth (`window_drift [links]
//! [window samples]`, default 8 links, 300 = the fit's 3 s window): from the measured state of
//! every 150th sample, the largest departure of the simulated state from the stream (in units
//! of the state's measurement noise) with the fit's own step (`OutputModel::step`, its chosen
//! RK4 sub-steps), with 32 RK4 sub-steps per sample, and with the forces of a 1 ms stream of the
//! same motion; and the window's state sensitivity `max |dx_end / dx_start|` (noise units) at
//! 1, 2, 3 s. A diagnostic of what limits the fit on a noise-free stream (BENCHMARKS.md
//! section 5), not a benchmark.

#[path = "../benches/support/baselines.rs"]
mod baselines;

use baselines::{robot, sample_at, Unknowns};
use estimator_core::dynamics::{ForceSegment, StateVec, MAX_STATE};
use estimator_core::output_error::{measured_state, OutputModel};
use estimator_core::regressor::Regressor;
use nalgebra::SMatrix;
use shared_types::{NoiseConfig, Sample};

/// Largest `|x_i - measured_i| / sd_i`.
fn departure(x: &StateVec, s: &Sample, nx: usize, sd: &dyn Fn(usize) -> f64) -> f64 {
    let meas = measured_state(s);
    (0..nx)
        .map(|i| ((x[i] - meas[i]) / sd(i)).abs())
        .fold(0.0, f64::max)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let links: usize = args.next().map_or(8, |a| a.parse().expect("links"));
    let win: usize = args
        .next()
        .map_or(300, |a| a.parse().expect("window samples"));
    let model = robot(links, Unknowns::Ten);
    let noise = NoiseConfig {
        q: 1.745e-4,
        dq: 5.236e-5,
        ddq: 1.0e-4,
        attitude: None,
    };
    let unknown: Vec<usize> = model
        .estimator
        .estimate
        .iter()
        .map(|id| id.index())
        .collect();
    let theta = baselines::truth(links);
    let mut m = OutputModel::new(&model.robot.geometry(), &unknown, &noise, None);
    let (n, nx) = (m.n_dof(), 2 * m.n_dof());
    let sd = |i: usize| if i < n { noise.q } else { noise.dq };
    let mut reg = Regressor::new();
    let total = 6000 + win + 2;
    let stream: Vec<Sample> = (0..total)
        .map(|i| sample_at(&model, &mut reg, i as f64 * 0.01))
        .collect();
    let scaled_max = |s: &SMatrix<f64, MAX_STATE, MAX_STATE>| {
        let mut mx = 0.0f64;
        for r in 0..nx {
            for c in 0..nx {
                mx = mx.max((s[(r, c)] * sd(c) / sd(r)).abs());
            }
        }
        mx
    };
    println!("start s | departure: fit's step, RK4 x32, 1 ms forces | max |S| at 1, 2, 3 s");
    for k0 in (0..total - win - 2).step_by(150) {
        let (mut dep_fit, mut dep_rk4, mut dep_fine) = (0.0f64, 0.0f64, 0.0f64);
        let mut s = SMatrix::<f64, MAX_STATE, MAX_STATE>::identity();
        let mut growth = [0.0; 3];
        let mut x = measured_state(&stream[k0]);
        for k in k0..k0 + win {
            let seg = m.force_segment(&stream, k);
            let mut next = x;
            m.step(&x, &seg, &theta, &mut next, true).expect("step");
            s = m.phi * s;
            x = next;
            dep_fit = dep_fit.max(departure(&x, &stream[k + 1], nx, &sd));
            let j = k + 1 - k0;
            if j % 100 == 0 && j <= 300 {
                growth[j / 100 - 1] = scaled_max(&s);
            }
        }
        let mut x = measured_state(&stream[k0]);
        for k in k0..k0 + win {
            let seg = ForceSegment::new(&stream, k, 0.0);
            let mut next = x;
            m.dynamics
                .rk4_substeps(&x, &seg, &theta, 32, &mut next)
                .expect("step");
            x = next;
            dep_rk4 = dep_rk4.max(departure(&x, &stream[k + 1], nx, &sd));
        }
        let t0 = k0 as f64 * 0.01;
        let fine: Vec<Sample> = (0..win * 10 + 3)
            .map(|i| sample_at(&model, &mut reg, t0 + i as f64 * 0.001))
            .collect();
        let mut x = measured_state(&fine[0]);
        for k in 0..win * 10 {
            let seg = ForceSegment::new(&fine, k, 0.0);
            let mut next = x;
            m.dynamics
                .rk4_substeps(&x, &seg, &theta, 2, &mut next)
                .expect("step");
            x = next;
            if (k + 1) % 10 == 0 {
                dep_fine = dep_fine.max(departure(&x, &fine[k + 1], nx, &sd));
            }
        }
        println!(
            "{t0:5.1} | {dep_fit:9.3e} {dep_rk4:9.3e} {dep_fine:9.3e} | {:9.2e} {:9.2e} {:9.2e}",
            growth[0], growth[1], growth[2]
        );
    }
}
