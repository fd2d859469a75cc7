//! A small two-link case for the output-error model and the bound: 3 s at 100 Hz, two sines
//! per joint, five unknowns, method = "trajectory" with `[estimator.noise]`.

use sensor_sim::Scenario;
use std::path::Path;

pub const SCENARIO: &str = r#"
name = "two-link output-error test"
duration = 3.0
rk4_step = 0.001
output_rate = 100.0
[robot]
[[robot.bodies]]
name = "base"
mass = 300.0
izz = 250.0
com = [0.05, -0.02]
joint = [0.6, 0.1]
[[robot.bodies]]
name = "link1"
mass = 15.0
izz = 2.0
com = [0.8, 0.05]
joint = [1.6, 0.0]
[[robot.bodies]]
name = "link2"
mass = 10.0
izz = 1.5
com = [0.7, -0.1]
[initial]
q_deg = [20.0, -30.0]
dq_deg = [2.0, -1.0]
[[forces]]
kind = "sines"
channel = "tau1"
terms = [{ amplitude = 2.0, frequency_hz = 0.3 }, { amplitude = 1.0, frequency_hz = 0.55, phase_deg = 40.0 }]
[[forces]]
kind = "sines"
channel = "tau2"
terms = [{ amplitude = 1.5, frequency_hz = 0.4, phase_deg = 90.0 }, { amplitude = 0.8, frequency_hz = 0.65 }]
[estimator]
estimate = ["base.izz", "link1.mass", "link1.izz", "link2.mass", "link2.izz"]
p0 = 1.0e6
forgetting = 1.0
method = "trajectory"
noise = { q = 1.0e-4, dq = 5.0e-5, ddq = 1.0e-3 }
"#;

pub fn scenario() -> Scenario {
    Scenario::parse(SCENARIO, Path::new("two_link.toml")).unwrap()
}

/// The scenario's prior model with the true robot (the model the bound is computed for).
pub fn truth_model() -> shared_types::ModelFile {
    let sc = scenario();
    let mut m = sc.prior_model();
    m.robot = sc.robot.clone();
    m
}
