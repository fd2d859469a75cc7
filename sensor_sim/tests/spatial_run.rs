//! `sensor_sim simulate` on a spatial scenario: the run files, the capture row, seeded noise,
//! and scenario errors naming the field.

use sensor_sim::spatial::{simulate_spatial_to_dir, SpatialScenario, SpatialSimulator};
use shared_types::spatial::{SpatialModelFile, SpatialSampleLogReader};
use std::path::{Path, PathBuf};

fn small() -> (PathBuf, String) {
    let path = PathBuf::from(format!(
        "{}/../deploy/scenarios/spatial/small.toml",
        env!("CARGO_MANIFEST_DIR")
    ));
    let text = std::fs::read_to_string(&path).unwrap();
    (path, text)
}

#[test]
fn run_files_are_written_and_read_back() {
    let (path, _) = small();
    let sc = SpatialScenario::load(&path).unwrap();
    let dir = std::env::temp_dir().join(format!("spatial_run_{}", std::process::id()));
    let sum = simulate_spatial_to_dir(&sc, &dir).unwrap();
    assert_eq!(sum.rows, 801);
    assert_eq!(sum.capture_time, Some(4.0));
    let model = SpatialModelFile::load(&dir.join("model.toml")).unwrap();
    assert_eq!(model.robot.bodies[2].mass, 6.0, "the prior, not the truth");
    assert_eq!(model.estimator.reported_params().len(), 10);
    let rows: Vec<_> = SpatialSampleLogReader::open(&dir.join("samples.csv"), 2)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(rows.len(), 801);
    assert!(!rows[399].gripper && rows[400].gripper);
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let header = truth.lines().next().unwrap();
    assert!(header.starts_with("t,base.mass,base.com_x,base.com_y,base.com_z,base.ixx,"));
    let after: Vec<f64> = truth
        .lines()
        .nth(402)
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(after[21], 50.0, "link2 + payload");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn noise_is_seeded_and_has_its_sd() {
    let (path, text) = small();
    let noisy = text.replace(
        "[estimator]\n",
        "[noise]\nseed = 7\njoint_sd = 0.001\nattitude_sd = 0.002\naccel_sd = 0.01\n\n[estimator]\n",
    );
    let sc = SpatialScenario::parse(&noisy, &path).unwrap();
    let a: Vec<_> = SpatialSimulator::new(&sc).take(300).collect();
    let b: Vec<_> = SpatialSimulator::new(&sc).take(300).collect();
    let (mut sq, mut sa, mut satt) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.sample, y.sample, "same seed, same samples");
        assert_ne!(x.sample, x.truth, "noise was added");
        sq += (x.sample.q[7] - x.truth.q[7]).powi(2);
        sa += (x.sample.ddq[0] - x.truth.ddq[0]).powi(2);
        let qt = glam::DQuat::from_xyzw(x.truth.q[4], x.truth.q[5], x.truth.q[6], x.truth.q[3]);
        let qm = glam::DQuat::from_xyzw(x.sample.q[4], x.sample.q[5], x.sample.q[6], x.sample.q[3]);
        satt += (qt.inverse() * qm).to_scaled_axis().x.powi(2);
        assert!((qm.length() - 1.0).abs() < 1e-12);
    }
    let rms = |s: f64| (s / 300.0f64).sqrt();
    assert!(
        (rms(sq) / 0.001 - 1.0).abs() < 0.2,
        "joint noise {}",
        rms(sq)
    );
    assert!(
        (rms(sa) / 0.01 - 1.0).abs() < 0.2,
        "accel noise {}",
        rms(sa)
    );
    assert!(
        (rms(satt) / 0.002 - 1.0).abs() < 0.2,
        "attitude noise {}",
        rms(satt)
    );
}

#[test]
fn bad_scenarios_name_the_field() {
    let (_, text) = small();
    let cases = [
        (
            "channel = \"tau2\"",
            "channel = \"tau3\"",
            "forces[1].channel = \"tau3\"",
        ),
        ("time = 4.0", "time = 9.0", "capture.time = 9"),
        ("q = [0.3, -0.5]", "q = [0.3]", "initial.q: 1 values given"),
        (
            "inertia = [2.0, 1.6, 1.2, 0.1, 0.0, -0.05]",
            "inertia = [2.0, 1.6, 9.2, 0.1, 0.0, -0.05]",
            "capture.inertia",
        ),
        (
            "\"link2.mass\" = 6.0",
            "\"link9.mass\" = 6.0",
            "estimator.prior.\"link9.mass\"",
        ),
        ("output_rate = 100.0", "output_rate = 300.0", "whole number"),
        (
            "output_rate = 100.0",
            "output_rate = 1e-20",
            "1 to 1e9 steps",
        ),
        ("output_rate = 100.0", "output_rate = 1e5", "1 to 1e9 steps"),
    ];
    for (from, to, expect) in cases {
        assert!(text.contains(from), "{from}");
        let e = SpatialScenario::parse(&text.replacen(from, to, 1), Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.toml") && e.contains(expect), "{to}: {e}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, ..Default::default() })]

    /// Untrusted scenario text (a cut valid file plus junk) never panics the parser; errors
    /// name the file.
    #[test]
    fn scenario_parser_never_panics(cut in 0usize..4000, junk in "[a-z0-9_=\\[\\]., \"\n-]{0,60}") {
        let (_, text) = small();
        let cut = cut.min(text.len());
        let mut t = text[..cut].to_string(); // ASCII file: any cut is a char boundary
        t.push_str(&junk);
        if let Err(e) = SpatialScenario::parse(&t, Path::new("s.toml")) {
            proptest::prop_assert!(e.to_string().contains("s.toml"));
        }
    }
}
