//! The spatial model file and sample log (INTERFACE.md Extensions, "Spatial (3-D) robots"):
//! a valid file reads back what it says, every bad value is refused naming its field, the log
//! round-trips bit-exactly, a flipped quaternion is the same sample, and arbitrary input never
//! panics.

use proptest::prelude::*;
use shared_types::spatial::*;
use shared_types::SampleLogError;
use std::path::Path;

const MODEL: &str = r#"
kind = "spatial"
name = "two-link"
[[bodies]]
name = "base"
mass = 1200.0
com = [0.0, 0.0, 0.0]
inertia = [900.0, 800.0, 700.0, 0.0, 0.0, 0.0]
[[bodies]]
name = "link1"
joint_pos = [0.5, 0.0, 0.3]
joint_axis = [0.0, 0.0, 1.0]
mass = 20.0
com = [0.5, 0.0, 0.0]
inertia = [0.1, 2.0, 2.0, 0.0, 0.0, 0.0]
[[bodies]]
name = "link2"
joint_pos = [1.0, 0.0, 0.0]
joint_axis = [0.0, 0.6, 0.8]
mass = 10.0
com = [0.4, 0.1, 0.0]
inertia = [0.05, 1.0, 1.0, 0.01, 0.0, 0.0]
tool = [1.0, 0.0, 0.0]
[estimator]
estimate = ["link2.mass", "link2.ixx"]
p0 = 1.0e6
forgetting = 1.0
[estimator.post_capture]
estimate = ["link2.mass", "link2.com_x", "link2.com_y", "link2.com_z", "link2.ixx", "link2.iyy", "link2.izz", "link2.ixy", "link2.ixz", "link2.iyz"]
initial = { "link2.mass" = 50.0 }
"#;

fn parse(text: &str) -> Result<SpatialModelFile, String> {
    SpatialModelFile::parse(text, Path::new("m.toml")).map_err(|e| e.to_string())
}

#[test]
fn a_valid_model_reads_back_what_it_says() {
    assert_eq!(model_kind(MODEL), Ok(ModelKind::Spatial));
    assert_eq!(model_kind("name = \"p\""), Ok(ModelKind::Planar));
    assert!(model_kind("kind = \"cubic\"").unwrap_err().contains("kind"));
    let m = parse(MODEL).unwrap();
    assert_eq!(m.robot.n_links(), 2);
    assert_eq!(m.robot.n_dof(), 8);
    assert_eq!(m.robot.n_coords(), 9);
    assert_eq!(m.robot.bodies[2].joint_axis, [0.0, 0.6, 0.8]);
    assert_eq!(m.robot.bodies[2].tool, [1.0, 0.0, 0.0]);
    let ids = m.estimator.reported_params();
    assert_eq!(ids.len(), 10);
    assert_eq!(m.robot.param_name(ids[1]).to_string(), "link2.ixx");
    assert_eq!(m.robot.param_name(ids[2]).to_string(), "link2.com_x");
    // the TOML form reads back to the same model
    assert_eq!(parse(&m.to_toml()).unwrap(), m);
}

#[test]
fn bad_values_are_refused_naming_the_field() {
    let cases: [(&str, &str, &str); 9] = [
        (
            "joint_axis = [0.0, 0.6, 0.8]",
            "joint_axis = [0.0, 0.6, 0.7]",
            "must be a unit vector",
        ),
        (
            "inertia = [0.1, 2.0, 2.0, 0.0, 0.0, 0.0]",
            "inertia = [0.1, 2.0, 5.0, 0.0, 0.0, 0.0]",
            "triangle",
        ),
        (
            "inertia = [0.1, 2.0, 2.0, 0.0, 0.0, 0.0]",
            "inertia = [2.0, 2.0, 2.0, 3.0, 0.0, 0.0]",
            "not positive definite",
        ),
        ("mass = 20.0", "mass = -20.0", "bodies[1] (link1).mass"),
        ("com = [0.5, 0.0, 0.0]", "com = [0.5, 0.0]", "exactly 3"),
        (
            "joint_pos = [0.5, 0.0, 0.3]\n",
            "",
            "bodies[1] (link1): missing \"joint_pos\"",
        ),
        (
            "tool = [1.0, 0.0, 0.0]",
            "tool = [1.0, 0.0, 0.0]\nspin = 1",
            "unknown field `spin`",
        ),
        (
            "\"link2.mass\", \"link2.ixx\"]",
            "\"link2.mass\", \"link2.cxx\"]",
            "unknown parameter \"cxx\"",
        ),
        (
            "forgetting = 1.0",
            "forgetting = 1.5",
            "estimator.forgetting",
        ),
    ];
    for (from, to, expect) in cases {
        assert!(MODEL.contains(from), "{from}");
        let e = parse(&MODEL.replacen(from, to, 1)).unwrap_err();
        assert!(e.contains("m.toml") && e.contains(expect), "{to}: {e}");
    }
    let e = parse(&MODEL.replace(
        "[\"link2.mass\", \"link2.ixx\"]",
        "[\"link2.mass\", \"link2.com_x\", \"link2.ixx\"]",
    ))
    .unwrap_err();
    assert!(e.contains("link2.com_x") && e.contains("link2.iyz"), "{e}");
    let base_joint = MODEL.replacen(
        "mass = 1200.0",
        "mass = 1200.0\njoint_axis = [0.0, 0.0, 1.0]",
        1,
    );
    assert!(parse(&base_joint)
        .unwrap_err()
        .contains("the base has no joint"));
    let planar = MODEL.replace("kind = \"spatial\"\n", "");
    assert!(parse(&planar).unwrap_err().contains("kind"));
}

fn sample(n: usize, t: f64) -> SpatialSample {
    let mut s = SpatialSample::zeroed(n);
    s.t = t;
    let (qw, qx, qy, qz) = (0.5f64, -0.5f64, 0.5f64, 0.5f64);
    s.q[..7].copy_from_slice(&[1.0 + t, -2.0, 1.0 / 3.0, qw, qx, qy, qz]);
    for k in 0..n {
        s.q[7 + k] = 0.1 * k as f64 - t;
    }
    for i in 0..s.n_dof() {
        s.dq[i] = -1.0 / 7.0 * i as f64;
        s.ddq[i] = 1e-7 * i as f64 + t;
        s.tau[i] = if i == 6 { 0.5 } else { 0.0 };
    }
    s.gripper = t > 0.015;
    s
}

fn read(text: &str, n: usize) -> Result<Vec<SpatialSample>, SampleLogError> {
    SpatialSampleLogReader::new(text.as_bytes(), Path::new("s.csv"), n)?.collect()
}

#[test]
fn log_round_trips_bit_exactly_and_a_flipped_quaternion_reads() {
    let mut w = SpatialSampleLogWriter::new(Vec::new(), 3, true).unwrap();
    let samples: Vec<_> = (0..3).map(|i| sample(3, i as f64 * 0.01)).collect();
    for s in &samples {
        w.write(s).unwrap();
    }
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    assert!(text.starts_with(
        "t,x,y,z,qw,qx,qy,qz,q1,q2,q3,vx,vy,vz,wx,wy,wz,dq1,dq2,dq3,ax,ay,az,dwx,dwy,dwz,ddq1,"
    ));
    assert!(text
        .lines()
        .next()
        .unwrap()
        .ends_with("mx,my,mz,tau1,tau2,tau3,gripper"));
    assert_eq!(read(&text, 3).unwrap(), samples);
    let mut flipped = samples[0];
    for x in &mut flipped.q[3..7] {
        *x = -*x;
    }
    let mut w = SpatialSampleLogWriter::new(Vec::new(), 3, false).unwrap();
    w.write(&flipped).unwrap();
    let back = read(&String::from_utf8(w.finish().unwrap()).unwrap(), 3).unwrap();
    assert_eq!(back[0].q[3..7], flipped.q[3..7]);
}

#[test]
fn bad_logs_name_file_line_column_and_value() {
    let h = spatial_header(2);
    let row = |edit: &dyn Fn(&mut Vec<String>)| {
        let mut r: Vec<String> = h
            .iter()
            .map(|n| if n == "qw" { "1".into() } else { "0".into() })
            .collect();
        edit(&mut r);
        format!("{}\n{}\n", h.join(","), r.join(","))
    };
    let e = read(&row(&|r| r[4] = "0.9".into()), 2)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("s.csv") && e.contains("line 2") && e.contains("not a unit quaternion"),
        "{e}"
    );
    let e = read(&row(&|r| r[9] = "NaN".into()), 2)
        .unwrap_err()
        .to_string();
    assert!(e.contains("column q2") && e.contains("\"NaN\""), "{e}");
    let e = read(&row(&|_| {}), 1).unwrap_err().to_string();
    assert!(e.contains("column q2 but the model has 1 joints"), "{e}");
    let planar = "t,x,y,theta,q1,dx,dy,dtheta,dq1,ddx,ddy,ddtheta,ddq1,fx,fy,torque_base,tau1\n";
    let e = read(planar, 1).unwrap_err().to_string();
    assert!(
        e.contains("missing columns z, qw") && e.contains("planar log"),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Untrusted text: any rows under a valid header never panic; errors name the file.
    #[test]
    fn arbitrary_rows_never_panic(
        n in 1..=SPATIAL_MAX_LINKS,
        rows in prop::collection::vec("[-0-9.,eEnaifNI \t\r]{0,120}", 0..6),
    ) {
        let text = spatial_header(n).join(",") + "\n" + &rows.join("\n");
        if let Err(e) = read(&text, n) {
            prop_assert!(e.to_string().contains("s.csv"));
        }
    }

    /// Any finite numbers with a unit quaternion read back exactly as written.
    #[test]
    fn valid_rows_round_trip(
        n in 1..=SPATIAL_MAX_LINKS,
        values in prop::collection::vec(-1.0e9f64..1.0e9, 4 * 14),
        sign in prop::bool::ANY,
    ) {
        let mut s = SpatialSample::zeroed(n);
        s.q[..3].copy_from_slice(&values[..3]);
        s.q[3] = if sign { -1.0 } else { 1.0 };
        s.q[7..7 + n].copy_from_slice(&values[3..3 + n]);
        s.dq[..6 + n].copy_from_slice(&values[14..20 + n]);
        s.ddq[..6 + n].copy_from_slice(&values[28..34 + n]);
        s.tau[..6 + n].copy_from_slice(&values[42..48 + n]);
        let mut w = SpatialSampleLogWriter::new(Vec::new(), n, false).unwrap();
        w.write(&s).unwrap();
        let back = read(&String::from_utf8(w.finish().unwrap()).unwrap(), n).unwrap();
        prop_assert_eq!(back, vec![s]);
    }

    /// Arbitrary TOML-ish text never panics the model parser; errors name the file.
    #[test]
    fn model_parser_never_panics(cut in 0usize..MODEL.len(), junk in "[a-z0-9=\\[\\]., \"\n]{0,40}") {
        let mut text = MODEL[..cut].to_string(); // ASCII: every cut is a char boundary
        text.push_str(&junk);
        if let Err(e) = parse(&text) {
            prop_assert!(e.contains("m.toml"));
        }
    }
}
