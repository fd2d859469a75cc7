//! `campaign run`'s command line: bad input is refused with a message naming the option, file
//! or value, and the trajectory method and the computed bound fill the table.

mod common;

use std::path::Path;
use std::process::Command;

fn campaign<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_campaign"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn fails_with<S: AsRef<std::ffi::OsStr> + std::fmt::Debug>(args: &[S], needles: &[&str]) {
    let (ok, _, err) = campaign(args);
    assert!(!ok, "{args:?} succeeded");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks \"{n}\":\n{err}");
    }
}

fn base<'a>(scenario: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "run",
        "--scenario",
        scenario,
        "--seeds",
        "2",
        "--times",
        "1,2",
        "--output-dir",
        out,
        "--quiet",
    ]
}

fn with<'a>(mut v: Vec<&'a str>, extra: &[&'a str]) -> Vec<&'a str> {
    v.extend_from_slice(extra);
    v
}

#[test]
fn a_good_run_writes_its_files_and_shows_progress() {
    let d = tempfile::tempdir().unwrap();
    let sc = common::write_scenario(d.path());
    let out = d.path().join("out");
    let (sc, out_s) = (sc.to_str().unwrap(), out.to_str().unwrap());
    let (ok, _, err) = campaign(&[
        "run",
        "--scenario",
        sc,
        "--seeds",
        "3",
        "--times",
        "1,2",
        "--output-dir",
        out_s,
        "--jobs",
        "2",
        "--methods",
        "rls,rls+noise",
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("draw 3/3 done"), "{err}");
    for f in [
        "campaign.csv",
        "campaign.md",
        "truth_model.toml",
        "truth_samples.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let md = std::fs::read_to_string(out.join("campaign.md")).unwrap();
    assert!(
        md.contains("| rls: RMS % |") && md.contains("| rls+noise: RMS % |"),
        "{md}"
    );
    assert!(md.contains("3 draws (seeds 1..=3)"), "{md}");
}

#[test]
fn bad_options_are_refused_by_name() {
    let d = tempfile::tempdir().unwrap();
    let sc = common::write_scenario(d.path());
    let out = d.path().join("out");
    let (sc, out) = (sc.to_str().unwrap(), out.to_str().unwrap());
    // options added to the good `base` run
    let extra: [(&[&str], &[&str]); 7] = [
        (&["--methods", "rls,ekf"], &["unknown method \"ekf\""]),
        (&["--methods", "rls,,rls+noise"], &["an empty entry"]),
        (&["--methods", "rls,rls"], &["rls given twice"]),
        (&["--jobs", "0"], &["--jobs 0"]),
        (
            &["--forgetting", "1.5"],
            &["--forgetting 1.5: must be in (0, 1]"],
        ),
        (
            &["--prefilter-hz", "80"],
            &["--prefilter-hz 80: must be in (0, 50)"],
        ),
        (
            &["--bound", "x.csv", "--compute-bound"],
            &["cannot be used with"],
        ),
    ];
    for (args, needles) in extra {
        fails_with(&with(base(sc, out), args), needles);
    }
    // bad --seeds / --times (without --quiet)
    let seeds_times: [(&str, &str, &[&str]); 5] = [
        ("0", "1", &["--seeds"]),
        ("2", "1,x", &["--times", "\"x\" is not a number"]),
        (
            "2",
            "1,5",
            &["--times: 5 s: after the scenario's last sample (t = 2 s)"],
        ),
        ("2", "-1", &["--times"]),
        (
            "2",
            "1,1.001",
            &["1.001 s: the same sample as another time"],
        ),
    ];
    for (seeds, times, needles) in seeds_times {
        fails_with(
            &[
                "run",
                "--scenario",
                sc,
                "--seeds",
                seeds,
                "--times",
                times,
                "--output-dir",
                out,
            ],
            needles,
        );
    }
}

#[test]
fn bad_files_are_refused_by_name() {
    let d = tempfile::tempdir().unwrap();
    let sc = common::write_scenario(d.path());
    let out = d.path().join("out");
    let (sc_s, out_s) = (sc.to_str().unwrap(), out.to_str().unwrap());
    fails_with(
        &base("/nonexistent/s.toml", out_s),
        &["/nonexistent/s.toml", "cannot read"],
    );
    let bad = d.path().join("bad.toml");
    std::fs::write(
        &bad,
        common::scenario_text().replace("p0 = 1.0e6", "p0 = -1.0"),
    )
    .unwrap();
    fails_with(&base(bad.to_str().unwrap(), out_s), &["bad.toml", "p0"]);

    let crb = |name: &str, text: &str| {
        let p = d.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let with_bound = |p: &Path| {
        let mut v: Vec<String> = base(sc_s, out_s).iter().map(|a| a.to_string()).collect();
        v.push("--bound".into());
        v.push(p.to_str().unwrap().into());
        v
    };
    let missing = crb(
        "missing.csv",
        "t,base.mass,base.izz,link4.mass\n1,1,1,1\n2,1,1,1\n",
    );
    fails_with(
        &with_bound(&missing),
        &["missing.csv", "no column link4.izz"],
    );
    let norow = crb(
        "norow.csv",
        "t,base.mass,base.izz,link4.mass,link4.izz\n0,1,1,1,1\n1.5,1,1,1,1\n",
    );
    fails_with(&with_bound(&norow), &["norow.csv", "no row at t = 1 s"]);
    let negative = crb(
        "negative.csv",
        "t,base.mass,base.izz,link4.mass,link4.izz\n1,1,-2,1,1\n2,1,1,1,1\n",
    );
    fails_with(
        &with_bound(&negative),
        &[
            "negative.csv",
            "line 2",
            "column base.izz",
            "-2 is not a 1-sigma bound",
        ],
    );
    let text = crb("text.csv", "t,base.mass\n1,abc\n");
    fails_with(
        &with_bound(&text),
        &["text.csv", "line 2", "\"abc\" is not a number"],
    );
    fails_with(
        &with_bound(Path::new("/nonexistent/crb.csv")),
        &["/nonexistent/crb.csv"],
    );
}

/// The trajectory estimator runs as a method and the bound is computed in-process: every
/// parameter of both methods gets a positive bound and a finite RMS / bound ratio at each time.
#[test]
fn the_trajectory_method_and_the_computed_bound_fill_the_table() {
    let d = tempfile::tempdir().unwrap();
    let sc = common::write_scenario(d.path());
    let out = d.path().join("out");
    let (sc, out_s) = (sc.to_str().unwrap(), out.to_str().unwrap());
    let (ok, _, err) = campaign(&with(
        base(sc, out_s),
        &["--methods", "rls+noise,trajectory", "--compute-bound"],
    ));
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(out.join("campaign.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (method, bound, ratio) = (col("method"), col("bound"), col("ratio"));
    let mut per_method = std::collections::BTreeMap::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let b: f64 = f[bound]
            .parse()
            .unwrap_or_else(|_| panic!("bound in {line}"));
        let r: f64 = f[ratio]
            .parse()
            .unwrap_or_else(|_| panic!("ratio in {line}"));
        assert!(b > 0.0 && r.is_finite() && r > 0.0, "{line}");
        *per_method.entry(f[method].to_string()).or_insert(0) += 1;
    }
    // 2 s, post-capture medium debris: 4 unknowns at t = 1 and 2 s, for each method
    assert_eq!(
        per_method.get("trajectory"),
        per_method.get("rls+noise"),
        "{csv}"
    );
    assert!(
        per_method.get("trajectory").is_some_and(|&n| n >= 4),
        "{csv}"
    );
}
