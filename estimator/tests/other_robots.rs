//! `estimator offline` on sample logs of robots that are not the paper's: 3 and 7 links,
//! CoM offsets off the link axis, base forces and torque, rich joint torques, a capture on the
//! 7-link arm. Logs come from the independent Newton-Euler simulator through the INTERFACE.md
//! files, exactly as a log from any other simulator would.

use shared_types::EstimatesTable;
use std::process::Command;

fn body(name: &str, mass: f64, izz: f64, com: [f64; 2], joint: [f64; 2]) -> String {
    format!(
        "[[robot.bodies]]\nname = \"{name}\"\nmass = {mass:?}\nizz = {izz:?}\ncom = [{:?}, {:?}]\njoint = [{:?}, {:?}]\n",
        com[0], com[1], joint[0], joint[1]
    )
}

fn sines(channel: &str, amplitude: f64, f: f64, phase: f64) -> String {
    format!(
        "[[forces]]\nkind = \"sines\"\nchannel = \"{channel}\"\nterms = [{{ amplitude = {amplitude:?}, frequency_hz = {f:?}, phase_deg = {phase:?} }}, {{ amplitude = {:?}, frequency_hz = {:?} }}]\n",
        amplitude * 0.5,
        f * 2.7
    )
}

/// Runs simulate -> estimator offline and returns the worst final relative error and its name.
fn simulate_and_estimate(scenario: &str) -> (String, f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scenario.toml");
    std::fs::write(&path, scenario).unwrap();
    let sc = sensor_sim::Scenario::load(&path).unwrap();
    sensor_sim::simulate_to_dir(&sc, dir.path()).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_estimator"))
        .args(["offline", "--model"])
        .arg(dir.path().join("model.toml"))
        .arg("--input")
        .arg(dir.path().join("samples.csv"))
        .arg("--output")
        .arg(dir.path().join("estimates.csv"))
        .status()
        .unwrap();
    assert!(status.success());
    let est = EstimatesTable::load(&dir.path().join("estimates.csv")).unwrap();
    let truth = EstimatesTable::load(&dir.path().join("truth.csv")).unwrap();
    assert_eq!(est.t, truth.t);
    let (last_e, last_t) = (est.rows.last().unwrap(), truth.rows.last().unwrap());
    est.names
        .iter()
        .enumerate()
        .map(|(j, n)| {
            let t = last_t[truth.column(n).unwrap()];
            (n.clone(), ((last_e[j] - t) / t).abs())
        })
        .fold((String::new(), 0.0), |a, b| if b.1 > a.1 { b } else { a })
}

fn three_link_scenario() -> String {
    let mut s = String::from("name = \"three_link\"\nduration = 20.0\n[robot]\n");
    s += &body("hub", 640.0, 410.0, [0.12, -0.05], [0.7, 0.25]);
    s += &body("upper", 31.0, 6.2, [0.9, 0.08], [1.7, 0.0]);
    s += &body("fore", 18.5, 2.9, [0.6, -0.12], [1.3, 0.05]);
    s += &body("hand", 7.25, 0.41, [0.35, 0.06], [0.6, 0.0]);
    s += "[initial]\nq_deg = [10.0, -35.0, 60.0]\ndq_deg = [1.0, 0.0, -2.0]\nbase_rate_deg = [0.0, 0.0, 0.3]\n";
    s += &sines("tau1", 2.0, 0.11, 0.0);
    s += &sines("tau2", 1.2, 0.17, 40.0);
    s += &sines("tau3", 0.6, 0.23, 80.0);
    s += &sines("fx", 5.0, 0.07, 10.0);
    s += &sines("fy", 4.0, 0.09, 70.0);
    s += &sines("torque_base", 3.0, 0.05, 20.0);
    s += "[estimator]\nestimate = [\"hub.mass\", \"hub.izz\", \"upper.mass\", \"upper.izz\", \"fore.mass\", \"fore.izz\", \"hand.mass\", \"hand.izz\"]\np0 = 1.0e6\nforgetting = 0.995\n";
    s += "prior = { \"hub.mass\" = 500.0, \"hub.izz\" = 500.0, \"upper.mass\" = 25.0, \"upper.izz\" = 5.0, \"fore.mass\" = 25.0, \"fore.izz\" = 5.0, \"hand.mass\" = 5.0, \"hand.izz\" = 1.0 }\n";
    s
}

/// Noise-free: measured 6.5e-9 (upper.izz).
#[test]
fn three_links_with_base_forces_all_params_unknown() {
    let (name, worst) = simulate_and_estimate(&three_link_scenario());
    assert!(worst < 5e-8, "{name}: final error {:.2e}%", worst * 100.0);
}

/// The paper's middle noise levels on every sensor at once (resolver 0.05 deg, tachometer
/// 0.003 deg/s, accelerometers 40 micro-g, navigation alike), estimated without forgetting
/// (constant IPs: lambda = 1 averages the noise instead of tracking it), by the paper's
/// unit-weight RLS: biased by the noise in the regressor. The worst final error varies 5x
/// between seeds (1.1-6.0% over seeds 1-48, median 2.1%), so one seed pins little: the median
/// over seeds 41-48 is asserted (measured 2.1%; medians of 8 seeds range 1.8-3.0%).
#[test]
fn three_links_with_sensor_noise() {
    let mut worst: Vec<(String, f64)> = (41..=48)
        .map(|seed| {
            let s = three_link_scenario().replace("forgetting = 0.995", "forgetting = 1.0")
                + &format!("[noise]\nseed = {seed}\nresolver_sd_deg = 0.05\ntachometer_sd_deg_s = 0.003\naccel_sd_ug = 40.0\nnav_position_sd = 0.001\nnav_angle_sd_deg = 0.05\nnav_velocity_sd = 0.0001\nnav_rate_sd_deg_s = 0.003\n");
            simulate_and_estimate(&s)
        })
        .collect();
    worst.sort_by(|a, b| a.1.total_cmp(&b.1));
    let median = 0.5 * (worst[3].1 + worst[4].1);
    eprintln!(
        "noisy 3-link: median worst final error {:.3}% (seeds 41-48: {})",
        median * 100.0,
        worst
            .iter()
            .map(|(n, w)| format!("{n} {:.2}%", w * 100.0))
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert!(
        (0.01..0.035).contains(&median),
        "median worst final error {:.2}%",
        median * 100.0
    );
}

#[test]
fn seven_links_with_capture_reconverges() {
    let mut s = String::from("name = \"seven_link\"\nduration = 40.0\n[robot]\n");
    s += &body("base", 1500.0, 2100.0, [0.0, 0.1], [0.9, -0.2]);
    let mut unknown = vec!["\"base.mass\"".to_string(), "\"base.izz\"".to_string()];
    for k in 1..=7 {
        let m = 12.0 + 2.0 * k as f64;
        s += &body(
            &format!("l{k}"),
            m,
            m * 0.1,
            [0.5, 0.02 * k as f64],
            [1.0, 0.0],
        );
        unknown.push(format!("\"l{k}.mass\""));
        unknown.push(format!("\"l{k}.izz\""));
    }
    s += "[initial]\nq_deg = [15.0, 15.0, -20.0, 30.0, 10.0, -15.0, 25.0]\n";
    for k in 1..=7 {
        s += &sines(
            &format!("tau{k}"),
            1.5 / k as f64,
            0.05 + 0.04 * k as f64,
            25.0 * k as f64,
        );
    }
    s += "[capture]\ntime = 20.0\nmass = 150.0\nizz = 20.0\ncom = [0.4, 0.3]\n";
    s += &format!(
        "[estimator]\nestimate = [{}]\np0 = 1.0e6\nforgetting = 0.995\n",
        unknown.join(", ")
    );
    s += "[estimator.post_capture]\nestimate = [\"base.mass\", \"base.izz\", \"l7.mass\", \"l7.izz\"]\n";
    // the a-priori CoM of arm 7 + payload, in l7's frame: (26*[0.5, 0.14] + 150*[0.4, 0.3]) / 176
    let com = [
        (26.0 * 0.5 + 150.0 * 0.4) / 176.0,
        (26.0 * 0.14 + 150.0 * 0.3) / 176.0,
    ];
    s += &format!("com = {{ \"l7\" = [{:?}, {:?}] }}\n", com[0], com[1]);
    let (name, worst) = simulate_and_estimate(&s);
    // measured 5.6e-9 (l7.izz)
    assert!(worst < 5e-8, "{name}: final error {:.2e}%", worst * 100.0);
}

/// The largest robot the limits allow: 8 links, all 18 IPs unknown, base forces.
#[test]
fn eight_links_all_eighteen_params_unknown() {
    let mut s = String::from("name = \"eight_link\"\nduration = 40.0\n[robot]\n");
    s += &body("base", 2000.0, 3100.0, [0.05, -0.1], [1.1, 0.3]);
    let mut unknown = vec!["\"base.mass\"".to_string(), "\"base.izz\"".to_string()];
    let mut prior = vec![
        "\"base.mass\" = 1500.0".to_string(),
        "\"base.izz\" = 2500.0".to_string(),
    ];
    for k in 1..=8 {
        let m = 30.0 - 2.5 * k as f64;
        s += &body(
            &format!("a{k}"),
            m,
            m * 0.08,
            [0.45, -0.03 * k as f64],
            [0.9, 0.05],
        );
        unknown.push(format!("\"a{k}.mass\""));
        unknown.push(format!("\"a{k}.izz\""));
        prior.push(format!("\"a{k}.mass\" = {:?}", m * 0.7));
        prior.push(format!("\"a{k}.izz\" = {:?}", m * 0.08 * 1.3));
    }
    s += "[initial]\nq_deg = [10.0, -10.0, 20.0, -20.0, 15.0, -15.0, 10.0, -5.0]\n";
    for k in 1..=8 {
        s += &sines(
            &format!("tau{k}"),
            1.2 / k as f64,
            0.04 + 0.035 * k as f64,
            30.0 * k as f64,
        );
    }
    s += &sines("fx", 3.0, 0.06, 0.0);
    s += &sines("torque_base", 2.0, 0.08, 45.0);
    s += &format!(
        "[estimator]\nestimate = [{}]\np0 = 1.0e6\nforgetting = 0.995\nprior = {{ {} }}\n",
        unknown.join(", "),
        prior.join(", ")
    );
    let (name, worst) = simulate_and_estimate(&s);
    // measured 5.5e-11 (a1.izz)
    assert!(worst < 5e-10, "{name}: final error {:.2e}%", worst * 100.0);
}
