//! The run files (samples.csv, truth.csv, model.toml), determinism of the noise, capture
//! timing, the fuel-burn truth, the shipped scenario files and the scenario error messages.

use sensor_sim::{simulate_to_dir, Scenario, Simulator};
use shared_types::{ModelFile, SampleLogReader};
use std::path::{Path, PathBuf};

const BASE: &str = r#"
name = "two_link"
duration = 1.0
rk4_step = 0.0005
output_rate = 100.0

[[robot.bodies]]
name = "base"
mass = 400.0
izz = 200.0
com = [0.1, -0.05]
joint = [0.8, 0.1]

[[robot.bodies]]
name = "arm1"
mass = 12.0
izz = 2.0
com = [0.9, 0.05]
joint = [1.8, 0.0]

[[robot.bodies]]
name = "arm2"
mass = 9.0
izz = 1.5
com = [0.8, -0.1]
joint = [1.6, 0.0]

[initial]
q_deg = [20.0, -35.0]
dq_deg = [2.0, 1.0]

[[forces]]
kind = "constant"
channel = "tau1"
value = 0.5

[[forces]]
kind = "sines"
channel = "tau2"
terms = [{ amplitude = 0.4, frequency_hz = 0.5 }]

[[forces]]
kind = "step"
channel = "fx"
at = 0.5
after = 3.0

[capture]
time = 0.3051
mass = 50.0
izz = 4.0
com = [2.0, 0.3]
velocity = [0.01, 0.0, 0.02]

[fuel_burn]
start = 0.2
end = 0.6
base_mass = 380.0
base_izz = 190.0

[noise]
seed = 42
resolver_sd_deg = 0.05
tachometer_sd_deg_s = 0.003
accel_sd_ug = 40.0
nav_position_sd = 0.001
nav_angle_sd_deg = 0.01
nav_velocity_sd = 0.0001
nav_rate_sd_deg_s = 0.001

[estimator]
estimate = ["base.mass", "arm1.izz"]
p0 = 1.0e6
forgetting = 0.99
prior = { "arm1.izz" = 1.0, "base.mass" = 450.0 }
prior_com = { "arm2" = [0.7, 0.0] }

[estimator.post_capture]
estimate = ["base.mass", "arm2.mass", "arm2.izz"]
initial = { "arm2.mass" = 9.0 }
com = { "arm2" = [1.5, 0.2] }
"#;

fn parse(text: &str) -> Scenario {
    Scenario::parse(text, Path::new("test.toml")).unwrap()
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sensor_sim_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let sc = parse(BASE);
    let (a, b, c) = (out_dir("seed_a"), out_dir("seed_b"), out_dir("seed_c"));
    simulate_to_dir(&sc, &a).unwrap();
    simulate_to_dir(&sc, &b).unwrap();
    simulate_to_dir(&parse(&BASE.replace("seed = 42", "seed = 43")), &c).unwrap();
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(&a, "samples.csv"), read(&b, "samples.csv"));
    assert_eq!(read(&a, "truth.csv"), read(&b, "truth.csv"));
    assert_ne!(read(&a, "samples.csv"), read(&c, "samples.csv"));
    assert_eq!(read(&a, "truth.csv"), read(&c, "truth.csv"));
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn run_files_follow_the_interface() {
    let sc = parse(BASE);
    let d = out_dir("files");
    let sum = simulate_to_dir(&sc, &d).unwrap();
    assert_eq!(sum.rows, 101);
    assert_eq!(sum.t_end, 1.0);
    // Capture snaps to the first RK4 step time >= t_c: 0.3051 -> 0.3055 (step 611).
    assert_eq!(sc.capture.unwrap().step, 611);
    let samples: Vec<_> = SampleLogReader::open(&sum.samples, 2)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert!(SampleLogReader::open(&sum.samples, 2)
        .unwrap()
        .has_gripper());
    assert_eq!(samples.len(), 101);
    assert_eq!(samples[0].t, 0.0);
    assert_eq!(samples[30].t, 0.3);
    assert!(!samples[30].gripper);
    assert!(samples[31].gripper && samples[100].gripper);
    // Commanded forces are written noise-free.
    assert_eq!(samples[0].tau[3], 0.5);
    assert_eq!(samples[49].tau[0], 0.0);
    assert_eq!(samples[50].tau[0], 3.0);

    let truth = std::fs::read_to_string(&sum.truth).unwrap();
    let mut lines = truth.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,base.mass,base.izz,arm1.mass,arm1.izz,arm2.mass,arm2.izz,\
         base.com_x,base.com_y,arm1.com_x,arm1.com_y,arm2.com_x,arm2.com_y"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 101);
    // Fuel burn: linear ramp 400 -> 380 kg, 200 -> 190 kg m^2 over 0.2..0.6 s.
    for (i, m, izz) in [
        (0, 400.0, 200.0),
        (20, 400.0, 200.0),
        (40, 390.0, 195.0),
        (60, 380.0, 190.0),
        (100, 380.0, 190.0),
    ] {
        assert!((rows[i][1] - m).abs() < 1e-9, "row {i}: {}", rows[i][1]);
        assert!((rows[i][2] - izz).abs() < 1e-9, "row {i}: {}", rows[i][2]);
    }
    assert!(rows[30][1] < 400.0 && rows[30][1] > 380.0);
    // Capture: the outmost link becomes the lumped arm2 + payload.
    assert_eq!(rows[30][5], 9.0);
    let m = 59.0;
    let c = [(9.0 * 0.8 + 50.0 * 2.0) / m, (9.0 * -0.1 + 50.0 * 0.3) / m];
    let d2 = |p: [f64; 2]| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2);
    let izz = 1.5 + 9.0 * d2([0.8, -0.1]) + 4.0 + 50.0 * d2([2.0, 0.3]);
    assert_eq!(rows[31][5], m);
    assert!((rows[31][6] - izz).abs() < 1e-12 * izz);
    assert!((rows[31][11] - c[0]).abs() < 1e-14 && (rows[31][12] - c[1]).abs() < 1e-14);

    // model.toml: the prior with overrides, readable by the estimator's loader.
    let model = ModelFile::load(&sum.model).unwrap();
    assert_eq!(model, sc.prior_model());
    assert_eq!(model.robot.bodies[0].mass, 450.0);
    assert_eq!(model.robot.bodies[1].izz, 1.0);
    assert_eq!(model.robot.bodies[1].mass, 12.0);
    assert_eq!(model.robot.bodies[2].com, [0.7, 0.0]);
    let pc = model.estimator.post_capture.unwrap();
    assert_eq!(pc.com, vec![(2, [1.5, 0.2])]);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn measured_noise_has_the_configured_spread() {
    let quiet = BASE.replace("seed = 42", "seed = 42\naccel_lever_arm = 2.0");
    let sc = parse(&quiet);
    let sd_ddx = 40.0 * 9.80665e-6;
    assert!((sc.noise.acceleration[0] - sd_ddx).abs() < 1e-18);
    assert!((sc.noise.acceleration[3] - sd_ddx / 2.0).abs() < 1e-18);
    assert!((sc.noise.position[3] - 0.05_f64.to_radians()).abs() < 1e-18);
    let mut sum2 = 0.0;
    let mut n = 0.0;
    for out in Simulator::new(&parse(BASE)).unwrap() {
        let out = out.unwrap();
        let e = out.sample.q[4] - out.truth.sample.q[4];
        sum2 += e * e;
        n += 1.0;
        assert_eq!(out.sample.tau, out.truth.sample.tau);
    }
    let sd = (sum2 / n).sqrt();
    let want = 0.05_f64.to_radians();
    assert!(sd > 0.7 * want && sd < 1.3 * want, "{sd} vs {want}");
}

#[test]
fn shipped_scenarios_load_and_describe_the_paper_runs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 19, "{names:?}");
    for p in &names {
        let sc = Scenario::load(p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sc.robot.n_links(), 4, "{}", p.display());
        // The model round-trips through the INTERFACE.md text form.
        let m = sc.prior_model();
        assert_eq!(
            ModelFile::parse(&m.to_toml(), Path::new("model.toml")).unwrap(),
            m
        );
    }
    let full = Scenario::load(&dir.join("full_capture_medium.toml")).unwrap();
    let c = full.capture.unwrap();
    let lumped = sensor_sim::capture::lumped_robot(
        &sensor_sim::dynamics::Robot::from_model(&full.robot),
        &c.payload,
    );
    assert!((lumped.mass[4] - 934.45).abs() < 1e-12);
    assert!((lumped.izz[4] - 435.0).abs() < 1e-9);
    assert!((lumped.com[4][0] - 2.5).abs() < 1e-12 && (lumped.com[4][1] - 0.8).abs() < 1e-12);
    assert_eq!(c.step, 30_000);
}

fn error_of(text: &str) -> String {
    Scenario::parse(text, Path::new("bad.toml"))
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_scenarios_name_the_file_field_and_value() {
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "duration = 1.0",
            "duration = -1.0",
            &["duration = -1", "positive"],
        ),
        (
            "output_rate = 100.0",
            "output_rate = 300.0",
            &["output_rate = 300", "whole number"],
        ),
        (
            "mass = 12.0",
            "mass = 0.0",
            &["robot.bodies[1] (arm1).mass = 0"],
        ),
        ("izz = 2.0", "izz = 2.0\ncolour = 3", &["colour"]),
        (
            "q_deg = [20.0, -35.0]",
            "q_deg = [20.0]",
            &["initial.q_deg", "1 values", "2 joints"],
        ),
        (
            "q_deg = [20.0, -35.0]",
            "q_deg = [20.0, -35.0]\nq = [0.1, 0.2]",
            &["initial.q and initial.q_deg"],
        ),
        (
            "channel = \"tau1\"",
            "channel = \"tau3\"",
            &["forces[0].channel = \"tau3\""],
        ),
        ("kind = \"constant\"", "kind = \"ramp\"", &["ramp"]),
        ("value = 0.5", "value = 0.5\nat = 1.0", &["at"]),
        (
            "frequency_hz = 0.5",
            "frequency_hz = -0.5",
            &["forces[1].terms[0].frequency_hz = -0.5"],
        ),
        (
            "time = 0.3051",
            "time = 5.0",
            &["capture.time = 5", "after the last output row"],
        ),
        ("mass = 50.0", "mass = nan", &["capture.mass = NaN"]),
        ("end = 0.6", "end = 0.1", &["fuel_burn.end = 0.1"]),
        (
            "resolver_sd_deg = 0.05",
            "resolver_sd_deg = -0.05",
            &["noise.resolver_sd_deg = -0.05"],
        ),
        (
            "accel_sd_ug = 40.0",
            "accel_sd_ug = 40.0\naccel_linear_sd = 1e-3",
            &["accel_sd_ug", "accel_linear_sd"],
        ),
        (
            "\"arm1.izz\" = 1.0",
            "\"arm1.ixx\" = 1.0",
            &["estimator.prior.\"arm1.ixx\"", "unknown parameter"],
        ),
        (
            "\"arm2\" = [0.7, 0.0]",
            "\"arm9\" = [0.7, 0.0]",
            &["estimator.prior_com.\"arm9\"", "unknown body"],
        ),
        (
            "forgetting = 0.99",
            "forgetting = 1.5",
            &["estimator.forgetting = 1.5"],
        ),
        (
            "estimate = [\"base.mass\", \"arm1.izz\"]",
            "estimate = [\"base.mass\", \"hand.izz\"]",
            &["estimator.estimate[1]", "unknown body \"hand\""],
        ),
        ("seed = 42", "seed = -1", &["seed"]),
    ];
    for (from, to, want) in cases {
        assert!(BASE.contains(from), "{from}");
        let e = error_of(&BASE.replacen(from, to, 1));
        assert!(e.starts_with("scenario file bad.toml"), "{e}");
        for w in *want {
            assert!(e.contains(w), "{to}: {e} (want {w})");
        }
    }
    let no_capture: String = BASE
        .split("[capture]")
        .next()
        .unwrap()
        .to_string()
        + "[estimator]\nestimate = [\"base.mass\"]\np0 = 1.0\nforgetting = 1.0\n[estimator.post_capture]\nestimate = [\"base.mass\"]\n";
    assert!(error_of(&no_capture).contains("no [capture] event"));
    let e = Scenario::load(Path::new("/nonexistent/s.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent/s.toml") && e.contains("cannot read"),
        "{e}"
    );
}
