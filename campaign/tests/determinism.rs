//! The campaign's draws and figures: the same bytes whatever `--jobs`, the same samples as
//! `sensor_sim` simulating each seed, and figures equal to those computed by hand from the
//! estimator's own output on each draw.

mod common;

use campaign::draws::truth_run;
use campaign::{run, BoundSource, CampaignConfig, Method};
use estimator_core::Estimator;
use sensor_sim::{Scenario, Simulator};
use shared_types::EstimatesTable;
use std::path::Path;

fn config(scenario: &Path, out: &Path, jobs: usize) -> CampaignConfig {
    CampaignConfig {
        scenario: scenario.to_path_buf(),
        seeds: (1..=5).collect(),
        methods: vec![Method::Rls, Method::RlsPrefilter, Method::RlsNoise],
        times: vec![0.5, 2.0],
        out: out.to_path_buf(),
        jobs,
        bound: BoundSource::None,
        forgetting: None,
        prefilter_hz: None,
        settle_pct: None,
        progress: false,
    }
}

#[test]
fn figures_are_the_same_bytes_whatever_the_number_of_threads() {
    let d = tempfile::tempdir().unwrap();
    let sc = common::write_scenario(d.path());
    let mut files = Vec::new();
    for jobs in [1, 2, 5] {
        let out = d.path().join(format!("j{jobs}"));
        run(&config(&sc, &out, jobs)).unwrap();
        files.push((
            std::fs::read(out.join("campaign.csv")).unwrap(),
            std::fs::read(out.join("campaign.md")).unwrap(),
        ));
    }
    assert!(files.windows(2).all(|w| w[0] == w[1]));
    // 3 methods x 2 times x 4 parameters
    let csv = String::from_utf8(files[0].0.clone()).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 2 * 4, "{csv}");
}

#[test]
fn draws_are_the_samples_sensor_sim_simulates_for_each_seed() {
    let d = tempfile::tempdir().unwrap();
    let sc = Scenario::load(&common::write_scenario(d.path())).unwrap();
    let truth = truth_run(&sc).unwrap();
    for seed in [1, 7] {
        let mut seeded = sc.clone();
        seeded.noise.seed = seed;
        let simulated: Vec<_> = Simulator::new(&seeded)
            .unwrap()
            .map(|o| o.unwrap().sample)
            .collect();
        let mut sensors = sensor_sim::sensors::Sensors::new(seeded.noise);
        let redrawn: Vec<_> = truth.iter().map(|t| sensors.measure(&t.sample)).collect();
        assert_eq!(simulated, redrawn, "seed {seed}");
    }
}

#[test]
fn figures_match_a_hand_computation_over_the_draws() {
    let d = tempfile::tempdir().unwrap();
    let path = common::write_scenario(d.path());
    let out = d.path().join("out");
    let mut cfg = config(&path, &out, 2);
    cfg.methods = vec![Method::RlsNoise];
    cfg.times = vec![1.234];
    let res = run(&cfg).unwrap();

    // by hand: every seed simulated by sensor_sim, estimated by estimator_core, the error at
    // the sample nearest 1.234 s (t = 1.23) against the scenario's true values
    let sc = Scenario::load(&path).unwrap();
    let truth = [2452.0, 6900.0, 934.45, 435.0];
    let mut model = sc.prior_model();
    model.estimator.noise = Some(res.settings.noise);
    let n = cfg.seeds.len() as f64;
    let (mut sum, mut sum2, mut nees) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    for &seed in &cfg.seeds {
        let mut seeded = sc.clone();
        seeded.noise.seed = seed;
        let mut est = Estimator::new(&model).unwrap();
        for o in Simulator::new(&seeded).unwrap() {
            let s = o.unwrap().sample;
            est.step(&s).unwrap();
            if (s.t - 1.23).abs() < 1e-9 {
                for j in 0..4 {
                    let e = est.estimates()[j] - truth[j];
                    sum[j] += e;
                    sum2[j] += e * e;
                    nees[j] += (e / est.sigmas()[j]).powi(2);
                }
            }
        }
    }
    let table = std::fs::read_to_string(out.join("campaign.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-300);
    for (j, r) in rows.iter().enumerate() {
        let f = |k: usize| r[k].parse::<f64>().unwrap();
        assert_eq!(r[0], "rls+noise");
        assert_eq!(f(2), 1.23);
        assert_eq!(f(3), n);
        assert_eq!(f(5), truth[j]);
        assert!(close(f(6), sum[j] / n), "{r:?}");
        assert!(close(f(7), (sum2[j] / n).sqrt()), "{r:?}");
        assert!(
            close(f(9), 100.0 * (sum2[j] / n).sqrt() / truth[j]),
            "{r:?}"
        );
        assert!(close(f(13), nees[j] / n), "{r:?}");
        assert!(
            r[10].is_empty() && r[12].is_empty(),
            "no bound given: {r:?}"
        );
    }

    // the files for `estimator crb`: the true robot with the campaign's noise, and the
    // noise-free run
    let truth_model = shared_types::ModelFile::load(&out.join("truth_model.toml")).unwrap();
    assert_eq!(truth_model.robot, sc.robot);
    assert_eq!(truth_model.estimator.noise, Some(res.settings.noise));
    let log = EstimatesTable::load(&out.join("truth_samples.csv"));
    // (a sample log is not an estimates table, but its first column is t as well)
    assert_eq!(log.unwrap().t.len(), 201);
}

#[test]
fn a_bound_file_gives_the_bound_and_the_ratio() {
    let d = tempfile::tempdir().unwrap();
    let path = common::write_scenario(d.path());
    // a crb.csv as `estimator crb` writes it: rows every 1 s and at the last sample
    let crb = d.path().join("crb.csv");
    std::fs::write(
        &crb,
        "t,base.mass,base.izz,link4.mass,link4.izz\n\
         0,0,0,0,0\n1,2.452,69,0.9,0.435\n2,1.226,34.5,0.45,0.2175\n",
    )
    .unwrap();
    let out = d.path().join("out");
    let mut cfg = config(&path, &out, 2);
    cfg.methods = vec![Method::Rls];
    cfg.times = vec![1.0, 2.0];
    cfg.bound = BoundSource::File(crb.clone());
    let res = run(&cfg).unwrap();
    assert_eq!(res.rows.len(), 8);
    let r = res
        .rows
        .iter()
        .find(|r| r.t == 2.0 && r.parameter == "base.izz")
        .unwrap();
    assert_eq!(r.bound, Some(34.5));
    let ratio = r.rms_over_bound().unwrap();
    assert!((ratio - r.stats.rms_error().unwrap() / 34.5).abs() < 1e-12);
    let csv = std::fs::read_to_string(out.join("campaign.csv")).unwrap();
    let line = csv
        .lines()
        .find(|l| l.starts_with("rls,base.izz,2,"))
        .unwrap();
    let f: Vec<&str> = line.split(',').collect();
    assert_eq!(f[10], "34.5");
    assert_eq!(f[11], "0.5"); // % of 6900
    assert_eq!(f[12].parse::<f64>().unwrap(), ratio);
}

#[test]
fn after_a_capture_only_the_new_unknowns_count_against_the_new_truth() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/full_capture_medium.toml"
    ))
    .unwrap()
    .replace("duration = 60.0", "duration = 31.0");
    let path = d.path().join("capture.toml");
    std::fs::write(&path, text).unwrap();
    let mut cfg = config(&path, &d.path().join("out"), 2);
    cfg.seeds = vec![1, 2];
    cfg.methods = vec![Method::Rls];
    cfg.times = vec![29.0, 30.5];
    let res = run(&cfg).unwrap();
    let at = |t: f64| -> Vec<(&str, f64)> {
        res.rows
            .iter()
            .filter(|r| r.t == t)
            .map(|r| (r.parameter.as_str(), r.truth))
            .collect()
    };
    assert_eq!(at(29.0).len(), 10, "before: all ten unknown");
    assert!(at(29.0).contains(&("link4.mass", 22.45)));
    // after: the base (fuel burnt from 30 s on) and the lumped arm + debris, the rest held known
    let after = at(30.5);
    let names: Vec<&str> = after.iter().map(|a| a.0).collect();
    assert_eq!(names, ["base.mass", "base.izz", "link4.mass", "link4.izz"]);
    assert!((after[2].1 - 934.45).abs() < 1e-9, "{after:?}");
    assert!(after[0].1 < 2552.0 && after[0].1 > 2452.0, "{after:?}");
}
