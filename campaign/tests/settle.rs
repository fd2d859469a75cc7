//! `--settle-pct`: the time to an accuracy after the capture, per draw the same as a hand
//! computation from the estimator's own output, and the bound after the capture at the true
//! values (not at the restart guesses).

use campaign::{run, BoundSource, CampaignConfig, Method};
use estimator_core::Estimator;
use sensor_sim::{Scenario, Simulator};
use shared_types::ModelFile;

fn scenario(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/scenarios/capture_heavy_noise.toml"
    ))
    .unwrap()
    .replace("duration = 21.0", "duration = 5.0");
    let path = dir.join("capture.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn settle_times_match_a_hand_computation_and_the_bound_is_at_the_truth() {
    let d = tempfile::tempdir().unwrap();
    let path = scenario(d.path());
    let out = d.path().join("out");
    let cfg = CampaignConfig {
        scenario: path.clone(),
        seeds: vec![1, 2, 3],
        methods: vec![Method::RlsNoise],
        times: vec![2.0, 5.0],
        out: out.clone(),
        jobs: 2,
        bound: BoundSource::Compute,
        forgetting: None,
        prefilter_hz: None,
        settle_pct: Some(5.0),
        progress: false,
    };
    let res = run(&cfg).unwrap();
    let (pct, t_ref, rows) = res.settle.clone().unwrap();
    assert_eq!((pct, t_ref), (5.0, 1.0));
    let names: Vec<&str> = rows.iter().map(|r| r.parameter.as_str()).collect();
    assert_eq!(
        names,
        ["base.mass", "base.izz", "link4.mass", "link4.izz"],
        "the post-capture unknowns"
    );

    // by hand: every seed simulated, estimated, the last sample from the capture on with an
    // error of 5 % or more
    let sc = Scenario::load(&path).unwrap();
    let mut model = sc.prior_model();
    model.estimator.noise = Some(res.settings.noise);
    let reported = model.estimator.reported_params();
    for (draw, &seed) in cfg.seeds.iter().enumerate() {
        let mut seeded = sc.clone();
        seeded.noise.seed = seed;
        let mut est = Estimator::new(&model).unwrap();
        let mut last_out = [None::<f64>; 4];
        let mut t_end = 0.0;
        for o in Simulator::new(&seeded).unwrap() {
            let o = o.unwrap();
            est.step(&o.sample).unwrap();
            t_end = o.sample.t;
            if o.sample.t < 1.0 - 1e-9 {
                continue;
            }
            for (k, r) in rows.iter().enumerate() {
                let j = reported
                    .iter()
                    .position(|id| model.robot.param_name(*id).to_string() == r.parameter)
                    .unwrap();
                let truth = o.truth.value(reported[j]);
                if (est.estimates()[j] - truth).abs() >= 0.05 * truth.abs() {
                    last_out[k] = Some(o.sample.t);
                }
            }
        }
        for (k, r) in rows.iter().enumerate() {
            let want = match last_out[k] {
                None => Some(0.0),
                Some(t) if t < t_end - 1e-9 => Some(t + 0.01 - 1.0),
                Some(_) => None,
            };
            let got = r.draws_s[draw];
            assert!(
                match (got, want) {
                    (Some(a), Some(b)) => (a - b).abs() < 1e-9,
                    (a, b) => a == b,
                },
                "seed {seed} {}: {got:?} against {want:?}",
                r.parameter
            );
        }
    }
    assert!(
        rows.iter().any(|r| r.settled() > 0),
        "nothing settled: {rows:?}"
    );
    for r in &rows {
        let b = r.bound_s.unwrap_or_else(|| panic!("{rows:?}"));
        assert!(b > 0.0 && b <= 4.0, "{}: bound time {b}", r.parameter);
    }
    let csv = std::fs::read_to_string(out.join("settle.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .ends_with("seed_1_s,seed_2_s,seed_3_s"));
    let md = std::fs::read_to_string(out.join("campaign.md")).unwrap();
    assert!(
        md.contains("Time to 5 % of the truth after t = 1 s"),
        "{md}"
    );

    // the bound's model: after the capture the true lumped arm 4 + debris, not the restart
    // guesses 22.45 kg / 3.75 kg m^2
    let tm = ModelFile::load(&out.join("truth_model.toml")).unwrap();
    let pc = tm.estimator.post_capture.unwrap();
    let value = |name: &str| {
        pc.initial
            .iter()
            .find(|(id, _)| tm.robot.param_name(*id).to_string() == name)
            .map(|(_, v)| *v)
            .unwrap()
    };
    assert!((value("link4.mass") - 3822.45).abs() < 1e-9);
    assert!((value("link4.izz") - 8700.0).abs() < 1e-6);
    assert_eq!(value("base.mass"), 2552.0);
    let (body, com) = pc.com[0];
    assert_eq!(body, 4);
    assert!((com[0] - 2.5).abs() < 1e-9 && (com[1] - 0.8).abs() < 1e-9);
}

#[test]
fn a_settle_accuracy_that_is_not_positive_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let path = scenario(d.path());
    for pct in [0.0, -1.0, f64::NAN] {
        let cfg = CampaignConfig {
            scenario: path.clone(),
            seeds: vec![1],
            methods: vec![Method::Rls],
            times: vec![2.0],
            out: d.path().join("out"),
            jobs: 1,
            bound: BoundSource::None,
            forgetting: None,
            prefilter_hz: None,
            settle_pct: Some(pct),
            progress: false,
        };
        let e = run(&cfg).unwrap_err().to_string();
        assert!(
            e.contains("--settle-pct") && e.contains("> 0"),
            "{pct}: {e}"
        );
    }
}
