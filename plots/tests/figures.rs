//! The plot functions on small inputs: valid PNG and SVG files with the axis labels and legend
//! text, inputs read from every supported source, and errors that name the file and column.

use ground_monitor::record::{Frame, RecordWriter, Row, Totals};
use plots::figure::Format;
use plots::load::{capture_from_samples, CsvTable, LoadError};
use plots::table::{map_figure, table_figure, MapSpec, TableSpec};
use plots::{load_files, load_run, plot_run, render, write_run_figures, OfflineFiles};
use shared_types::messages::estimate_flags;
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Width and height of a PNG, after checking its signature and IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

fn svg_text(path: &Path) -> String {
    let s = std::fs::read_to_string(path).unwrap();
    assert!(s.starts_with("<svg"), "{} is not an SVG", path.display());
    assert!(
        s.trim_end().ends_with("</svg>"),
        "{} is cut short",
        path.display()
    );
    s
}

/// A two-parameter offline run: estimates converging, sigmas shrinking, truth, a bound with an
/// empty cell, and a sample log with the capture at t = 0.3.
fn offline_dir() -> (tempfile::TempDir, OfflineFiles) {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (mut e, mut s) = (
        String::from("t,base.mass,link4.izz\n"),
        String::from("t,base.mass,link4.izz\n"),
    );
    let mut truth = String::from("t,base.mass,base.izz,link4.mass,link4.izz\n");
    let mut samples = String::from("t,x,gripper\n");
    for i in 0..50 {
        let t = i as f64 * 0.01;
        let k = (-(i as f64) / 10.0).exp();
        e.push_str(&format!("{t},{},{}\n", 2552.0 - 100.0 * k, 3.75 + 2.0 * k));
        s.push_str(&format!(
            "{t},{},{}\n",
            50.0 * k,
            if i > 30 { 0.0 } else { k }
        ));
        truth.push_str(&format!("{t},2552,7087,22.45,3.75\n"));
        samples.push_str(&format!("{t},0,{}\n", u8::from(i >= 30)));
    }
    let files = OfflineFiles {
        estimates: write(dir, "estimates.csv", &e),
        sigmas: Some(write(dir, "sigmas.csv", &s)),
        truth: Some(write(dir, "truth.csv", &truth)),
        crb: Some(write(
            dir,
            "crb.csv",
            "t,base.mass,link4.izz\n0.1,5,0.2\n0.3,2,\n0.49,1,0.05\n",
        )),
        samples: Some(write(dir, "samples.csv", &samples)),
        name: Some("unit_run".into()),
    };
    (d, files)
}

#[test]
fn offline_files_give_values_sigmas_truth_bound_and_capture() {
    let (_d, files) = offline_dir();
    let run = load_files(&files).unwrap();
    assert_eq!(run.name, "unit_run");
    assert_eq!(run.capture_t, Some(0.3));
    let names: Vec<&str> = run.params.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["base.mass", "link4.izz"]);
    let izz = &run.params[1];
    assert_eq!(izz.t.len(), 50);
    assert_eq!(izz.truth.as_ref().unwrap()[10], 3.75);
    assert_eq!(izz.sigma.as_ref().unwrap()[40], 0.0);
    // the empty cell at t = 0.3 is no bound
    assert_eq!(izz.bound, vec![(0.1, 0.2), (0.49, 0.05)]);
    assert_eq!(run.params[0].bound.len(), 3);
}

#[test]
fn run_figures_are_valid_png_and_svg_with_labels_and_legend() {
    let (d, files) = offline_dir();
    let run = load_files(&files).unwrap();
    let out = d.path().join("figs");
    let written = write_run_figures(&run, &out, "figure_", &Format::BOTH).unwrap();
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "figure_estimates.png",
            "figure_estimates.svg",
            "figure_errors.png",
            "figure_errors.svg"
        ]
    );
    let (w, h) = png_size(&written[0]);
    assert!(w >= 800 && h >= 300 && w <= 2000 && h <= 2000, "{w}x{h}");
    assert!(std::fs::metadata(&written[0]).unwrap().len() < 500_000);
    let est = svg_text(&written[1]);
    for needle in [
        "unit_run: base.mass",
        "unit_run: link4.izz",
        "t (s)",
        "base.mass (kg)",
        "link4.izz (kg m²)",
        "estimate ± 1σ (estimator)",
        "truth",
        "capture",
    ] {
        assert!(est.contains(needle), "estimates SVG lacks \"{needle}\"");
    }
    let err = svg_text(&written[3]);
    for needle in [
        "|relative error| (%)",
        "|estimate - truth| / truth",
        "1σ (estimator)",
        "Cramér-Rao bound (1σ)",
        "capture",
    ] {
        assert!(err.contains(needle), "errors SVG lacks \"{needle}\"");
    }
    png_size(&written[2]);
}

fn record_row(tick: u64, phase: u8, flags: u32, v: f64) -> Row {
    Row {
        tick,
        t: tick as f64 * 0.01,
        phase,
        flags,
        not_excited: 0,
        values: vec![v, 2.0 * v],
        sigmas: vec![1.0, 0.5],
        truth: Some(vec![10.0, 20.0]),
        residual_norm: 0.0,
        health: f64::NAN,
        compute_ns: 1000,
        latency_ns: 1000,
        sensor_to_estimator_ns: 1000,
        end_to_end_ns: 2000,
    }
}

/// A run directory with a record: 20 rows, the capture at tick 10, one row flagged not valid.
fn record_dir(finished: bool) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    let f = std::fs::File::create(d.path().join("run_record.postcard")).unwrap();
    let mut w = RecordWriter::new(f, 3).unwrap();
    w.write(&Frame::Info {
        model_name: "paper_asr".into(),
        names: vec!["base.mass".into(), "link4.mass".into()],
    })
    .unwrap();
    for tick in 0..20u64 {
        let phase = u8::from(tick >= 10);
        let mut flags = if tick == 10 {
            estimate_flags::CAPTURED_NOW
        } else {
            0
        };
        if tick == 15 {
            flags |= estimate_flags::NON_PHYSICAL;
        }
        w.write(&Frame::Row(record_row(
            tick,
            phase,
            flags,
            9.0 + tick as f64 * 0.05,
        )))
        .unwrap();
    }
    if finished {
        w.finish(&Totals::default()).unwrap();
    } else {
        w.flush().unwrap();
    }
    d
}

#[test]
fn a_run_directory_is_read_from_its_record_and_plotted_into_it() {
    for finished in [true, false] {
        let d = record_dir(finished);
        let run = load_run(d.path()).unwrap();
        assert_eq!(run.capture_t, Some(0.1));
        assert_eq!(run.skipped_rows, 1);
        assert_eq!(run.params[1].name, "link4.mass");
        // the row flagged non-physical is a gap
        assert_eq!(run.params[1].t.len(), 20);
        assert!(run.params[1].value[15].is_nan() && run.params[1].value[14].is_finite());
        assert_eq!(run.params[1].truth.as_ref().unwrap()[0], 20.0);
        let files = plot_run(d.path(), None, &[Format::Svg]).unwrap();
        assert_eq!(files.len(), 2);
        assert!(files.iter().all(|f| f.parent() == Some(d.path())));
        let s = svg_text(&files[0]);
        assert!(s.contains("1 rows flagged not valid: gaps"));
        assert!(s.contains("link4.mass (kg)"));
    }
}

#[test]
fn a_directory_without_a_record_falls_back_to_its_csv_files() {
    let (d, _files) = offline_dir();
    let run = load_run(d.path()).unwrap();
    assert_eq!(run.capture_t, Some(0.3));
    assert!(run.params[0].sigma.is_some() && run.params[0].truth.is_some());
    // crb.csv in the directory adds the bound
    assert_eq!(run.params[0].bound.len(), 3);
    let empty = tempfile::tempdir().unwrap();
    let e = load_run(empty.path()).unwrap_err();
    assert!(matches!(e, LoadError::NotARun { .. }), "{e}");
}

#[test]
fn bad_inputs_are_errors_naming_the_file_line_and_column() {
    let (d, files) = offline_dir();
    let dir = d.path();
    let bad_crb = write(dir, "bad_crb.csv", "t,base.mass\n0.1,5\n0.2,five\n");
    let e = load_files(&OfflineFiles {
        crb: Some(bad_crb.clone()),
        ..files.clone()
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("bad_crb.csv")
            && e.contains("line 3")
            && e.contains("base.mass")
            && e.contains("five"),
        "{e}"
    );
    let no_t = write(dir, "no_t.csv", "time,base.mass\n0.1,5\n");
    let e = load_files(&OfflineFiles {
        crb: Some(no_t),
        ..files.clone()
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no_t.csv") && e.contains("no column \"t\""),
        "{e}"
    );
    let other = write(dir, "other_sigmas.csv", "t,base.mass\n0,1\n");
    let e = load_files(&OfflineFiles {
        sigmas: Some(other),
        ..files.clone()
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("other_sigmas.csv") && e.contains("header"),
        "{e}"
    );
    let bad_est = write(dir, "bad_est.csv", "t,base.mass\n0,1\n0.01,x\n");
    let e = load_files(&OfflineFiles {
        estimates: bad_est,
        sigmas: None,
        ..files.clone()
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("bad_est.csv") && e.contains("line 3") && e.contains("base.mass"),
        "{e}"
    );
    let ragged = write(dir, "ragged.csv", "t,gripper\n0,0\n0.01\n");
    let e = capture_from_samples(&ragged).unwrap_err().to_string();
    assert!(e.contains("ragged.csv") && e.contains("line 3"), "{e}");
    let garbage = write(dir, "run_record.bin", "not a record at all");
    let e = load_run(&garbage).unwrap_err().to_string();
    assert!(e.contains("run_record.bin"), "{e}");
}

const CAMPAIGN: &str = "\
method,parameter,t,rms_error,mean_error,bound,ratio,consistency
rls,base.mass,1,40,5,10,4,1.1
rls,base.mass,2,20,2,5,4,1.0
rls,base.mass,3,10,1,3,3.3,0.9
trajectory,base.mass,1,12,0.5,10,1.2,1.0
trajectory,base.mass,2,6,0.1,5,1.2,1.0
trajectory,base.mass,3,3.2,0.1,3,1.07,1.0
rls,link4.izz,1,0.4,0.1,0.1,4,1.2
rls,link4.izz,2,0.2,0.1,0.05,4,1.2
trajectory,link4.izz,1,0.11,0.0,0.1,1.1,1.0
trajectory,link4.izz,2,0.06,0.0,0.05,1.2,1.0
";

#[test]
fn a_campaign_table_draws_error_and_bound_per_method_and_parameter() {
    let d = tempfile::tempdir().unwrap();
    let path = write(d.path(), "mc.csv", CAMPAIGN);
    let table = CsvTable::load(&path).unwrap();
    let spec = TableSpec::campaign_defaults(&table);
    assert_eq!(spec.group.as_deref(), Some("method"));
    assert_eq!(spec.bound.as_deref(), Some("bound"));
    let fig = table_figure(&table, &spec).unwrap();
    assert_eq!(fig.panels.len(), 2);
    let files = render(&fig, &d.path().join("mc"), &Format::BOTH).unwrap();
    png_size(&files[0]);
    let s = svg_text(&files[1]);
    for needle in [
        "mc: base.mass",
        "mc: link4.izz",
        "rms_error (kg)",
        "rms_error (kg m²)",
        "t (s)",
        "rls",
        "trajectory",
        "bound",
    ] {
        assert!(s.contains(needle), "campaign SVG lacks \"{needle}\"");
    }
    // a sweep: final error against a swept value, one parameter
    let sweep = "method,parameter,accel_sd_ug,t,rms_error_pct\n\
                 rls,base.mass,10,1,9\nrls,base.mass,10,2,8\nrls,base.mass,40,1,60\nrls,base.mass,40,2,55\n";
    let path = write(d.path(), "sweep.csv", sweep);
    let table = CsvTable::load(&path).unwrap();
    let spec = TableSpec {
        x: "accel_sd_ug".into(),
        y: vec!["rms_error_pct".into()],
        last_of: Some("t".into()),
        log_x: true,
        ..TableSpec::campaign_defaults(&table)
    };
    let fig = table_figure(&table, &spec).unwrap();
    let files = render(&fig, &d.path().join("sweep"), &[Format::Svg]).unwrap();
    let s = svg_text(&files[0]);
    assert!(
        s.contains("accel_sd_ug (µg)") && s.contains("rms_error_pct (%)"),
        "{s}"
    );
    let plots::figure::Panel::Xy(p) = &fig.panels[0] else {
        panic!("x-y panel")
    };
    assert_eq!(p.traces[0].points, vec![(10.0, 8.0), (40.0, 55.0)]);
}

#[test]
fn table_errors_name_the_file_and_column() {
    let d = tempfile::tempdir().unwrap();
    let path = write(d.path(), "mc.csv", CAMPAIGN);
    let table = CsvTable::load(&path).unwrap();
    let spec = TableSpec {
        y: vec!["rmse".into()],
        ..TableSpec::campaign_defaults(&table)
    };
    let e = table_figure(&table, &spec).unwrap_err().to_string();
    assert!(
        e.contains("mc.csv") && e.contains("no column \"rmse\""),
        "{e}"
    );
    let bad = write(
        d.path(),
        "bad.csv",
        "method,parameter,t,rms_error\nrls,base.mass,1,4\nrls,base.mass,2,n/a\n",
    );
    let table = CsvTable::load(&bad).unwrap();
    let e = table_figure(&table, &TableSpec::campaign_defaults(&table))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.csv")
            && e.contains("line 3")
            && e.contains("rms_error")
            && e.contains("n/a"),
        "{e}"
    );
    let spec = TableSpec {
        filters: vec![("method".into(), "kalman".into())],
        ..TableSpec::campaign_defaults(&table)
    };
    let e = table_figure(&table, &spec).unwrap_err().to_string();
    assert!(e.contains("bad.csv") && e.contains("no rows"), "{e}");
}

#[test]
fn a_two_dimensional_sweep_is_a_colour_map_with_the_true_point_marked() {
    let d = tempfile::tempdir().unwrap();
    let mut csv = String::from("com_x,com_y,parameter,error_pct\n");
    for ix in 0..5 {
        for iy in 0..3 {
            let (x, y) = (1.5 + 0.5 * ix as f64, 0.4 + 0.4 * iy as f64);
            for p in ["base.mass", "link4.mass"] {
                csv.push_str(&format!(
                    "{x},{y},{p},{}\n",
                    40.0 * (x - 2.5) - 30.0 * (y - 0.8)
                ));
            }
        }
    }
    let path = write(d.path(), "com.csv", &csv);
    let table = CsvTable::load(&path).unwrap();
    let spec = MapSpec {
        x: "com_x".into(),
        y: "com_y".into(),
        value: "error_pct".into(),
        facet: Some("parameter".into()),
        filters: vec![],
        last_of: None,
        marker: Some((2.5, 0.8)),
        marker_label: "true CoM".into(),
        title: None,
    };
    let fig = map_figure(&table, &spec).unwrap();
    assert_eq!(fig.panels.len(), 2);
    let files = render(&fig, &d.path().join("com"), &Format::BOTH).unwrap();
    png_size(&files[0]);
    let s = svg_text(&files[1]);
    for needle in [
        "com_x (m)",
        "com_y (m)",
        "error_pct (%)",
        "true CoM",
        "com: base.mass",
    ] {
        assert!(s.contains(needle), "map SVG lacks \"{needle}\"");
    }
    let dup = write(
        d.path(),
        "dup.csv",
        "com_x,com_y,error_pct\n1.5,0.4,3\n2.0,0.4,4\n1.5,0.4,5\n",
    );
    let table = CsvTable::load(&dup).unwrap();
    let e = map_figure(
        &table,
        &MapSpec {
            facet: None,
            ..spec
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("dup.csv") && e.contains("lines 2 and 4"), "{e}");
}

#[test]
fn the_plot_command_writes_the_files_and_reports_bad_input() {
    let (d, files) = offline_dir();
    let exe = env!("CARGO_BIN_EXE_plot");
    let out = d.path().join("cli");
    let o = std::process::Command::new(exe)
        .args(["offline", "--estimates"])
        .arg(&files.estimates)
        .arg("--truth")
        .arg(files.truth.as_ref().unwrap())
        .arg("--out-dir")
        .arg(&out)
        .args(["--format", "png"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let listed = String::from_utf8(o.stdout).unwrap();
    assert_eq!(listed.lines().count(), 2, "{listed}");
    png_size(&out.join("figure_estimates.png"));
    png_size(&out.join("figure_errors.png"));
    let table = write(d.path(), "mc.csv", CAMPAIGN);
    let o = std::process::Command::new(exe)
        .arg("table")
        .arg(&table)
        .arg("--output")
        .arg(d.path().join("mc.png"))
        .args(["--y", "ratio"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    svg_text(&d.path().join("mc.svg"));
    let o = std::process::Command::new(exe)
        .arg("table")
        .arg(&table)
        .arg("--output")
        .arg(d.path().join("x"))
        .args(["--x", "sweep"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("mc.csv") && err.contains("no column \"sweep\""),
        "{err}"
    );
}
