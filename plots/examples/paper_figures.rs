//! The paper's Figs. 10-15 (and Fig. 6, Case I, and the Fig. 2 process) regenerated from the scenarios of
//! deploy/scenarios: each scenario simulated by sensor_sim and estimated by estimator_core in
//! memory (the same code as `sensor_sim simulate` + `estimator offline`), drawn into
//! docs/figures/ as PNG and SVG. Figs. 16-17 (the CoM sweep) are drawn from a sweep table when
//! one is given.
//!
//!     cargo run --release -p plots --example paper_figures [-- --out DIR] [--com-sweep TABLE.csv]
//!
//! The CoM sweep table (`cargo run --release -p estimator_core --example sensitivity` writes it)
//! has one row per scenario, method, assumed CoM and parameter: columns `scenario`, `method`
//! (the CoM held known at the assumed value, or estimated with the assumed CoM as the guess), `com_x`, `com_y` (m, the assumed CoM of the outmost arm), `parameter` and
//! `error_pct` (final relative error of that parameter's estimate, %). Figs. 16-17 draw case II
//! (medium debris), one panel per method.

use estimator_core::Estimator;
use plots::figure::{Figure, Panel, RGBColor, PALETTE};
use plots::load::CsvTable;
use plots::run::{
    compare_panel, estimate_panel, overlay_panel, run_figures, ParamSeries, RunData, Show,
};
use plots::table::{map_figure, MapSpec};
use plots::{render, Format};
use sensor_sim::{Scenario, Simulator};
use std::path::{Path, PathBuf};

type Error = Box<dyn std::error::Error>;

/// Simulates and estimates one scenario; the series of every reported parameter with the
/// estimator's sigma and the simulator's truth.
fn simulate(path: &Path) -> Result<RunData, Error> {
    let sc = Scenario::load(path)?;
    let model = sc.prior_model();
    let mut est = Estimator::new(&model)?;
    let names: Vec<String> = est
        .reported_params()
        .iter()
        .map(|id| model.robot.param_name(*id).to_string())
        .collect();
    let mut params: Vec<ParamSeries> = names
        .iter()
        .map(|n| ParamSeries {
            name: n.clone(),
            sigma: Some(Vec::new()),
            truth: Some(Vec::new()),
            ..ParamSeries::default()
        })
        .collect();
    let body_of = |name: &str| -> Option<(usize, String)> {
        let (body, param) = name.split_once('.')?;
        let k = model.robot.bodies.iter().position(|b| b.name == body)?;
        Some((k, param.to_string()))
    };
    let (mut capture_t, mut skipped) = (None, 0);
    for o in Simulator::new(&sc)? {
        let o = o?;
        let report = est.step(&o.sample)?;
        if report.captured_now {
            capture_t = Some(o.sample.t);
        }
        // not valid (as the flight estimator flags it): a gap in the lines
        let valid = report.non_physical == 0 && !report.covariance_reset;
        skipped += usize::from(!valid);
        let nan_unless_valid = |v: f64| if valid { v } else { f64::NAN };
        for (j, p) in params.iter_mut().enumerate() {
            let truth = match body_of(&p.name) {
                Some((k, ref q)) if q == "mass" => o.truth.mass[k],
                Some((k, ref q)) if q == "izz" => o.truth.izz[k],
                Some((k, ref q)) if q == "com_x" => o.truth.com[k][0],
                Some((k, ref q)) if q == "com_y" => o.truth.com[k][1],
                _ => f64::NAN,
            };
            p.t.push(o.sample.t);
            p.value.push(nan_unless_valid(est.estimates()[j]));
            p.sigma
                .as_mut()
                .expect("set")
                .push(nan_unless_valid(est.sigmas()[j]));
            p.truth.as_mut().expect("set").push(truth);
        }
    }
    Ok(RunData {
        name: sc.name.clone(),
        params,
        capture_t,
        skipped_rows: skipped,
    })
}

struct Figures {
    out: PathBuf,
    scenarios: PathBuf,
    written: Vec<PathBuf>,
}

impl Figures {
    fn run(&self, name: &str) -> Result<RunData, Error> {
        let path = self.scenarios.join(format!("{name}.toml"));
        simulate(&path).map_err(|e| format!("{}: {e}", path.display()).into())
    }

    fn write(&mut self, stem: &str, fig: Figure) -> Result<(), Error> {
        let files = render(&fig, &self.out.join(stem), &Format::BOTH)?;
        for f in &files {
            println!("{}", f.display());
        }
        self.written.extend(files);
        Ok(())
    }
}

/// A panel of one run's estimate of `param` over `0..until` s, drawn in `color`, its
/// estimate and band labelled with `label`.
fn zoomed(run: &RunData, param: &str, until: f64, label: &str, color: RGBColor) -> Panel {
    let p = run
        .params
        .iter()
        .find(|p| p.name == param)
        .expect("parameter of the scenario");
    let mut panel = estimate_panel(run, p);
    panel.title = format!("{label}: {param}");
    panel.x_range = Some((0.0, until));
    for b in &mut panel.bands {
        b.label = format!("{label}: ± 1σ (estimator)");
        b.color = color;
    }
    for t in panel.traces.iter_mut().filter(|t| t.label == "estimate") {
        t.label = label.to_string();
        t.color = color;
    }
    Panel::Xy(panel)
}

/// Figs. 10 / 11: the two parameters (mass or izz) of the base and the outmost arm + debris,
/// medium (Case II) and heavy (Case III) debris: estimates over the first seconds, and the
/// error of both cases over the whole run.
fn cases_figure(
    title: &str,
    params: [&str; 2],
    medium: &RunData,
    heavy: &RunData,
) -> Result<Figure, Error> {
    let cases = [
        ("Case II (medium debris)".to_string(), medium),
        ("Case III (heavy debris)".to_string(), heavy),
    ];
    let mut panels = Vec::new();
    for p in params {
        for (i, (label, run)) in cases.iter().enumerate() {
            panels.push(zoomed(run, p, 4.0, label, PALETTE[i]));
        }
    }
    for p in params {
        panels.push(Panel::Xy(
            compare_panel(&format!("error: {p}"), p, &cases, Show::Error)
                .ok_or("no error panel")?,
        ));
    }
    Ok(Figure::new(title, panels))
}

/// Figs. 12-15: runs that differ in one setting, overlaid: estimates of two parameters, then
/// their errors (log axis); `extra` adds error panels of further parameters.
fn sweep_figure(
    title: &str,
    runs: &[(String, &RunData)],
    params: [&str; 2],
    extra: &[&str],
) -> Result<Figure, Error> {
    let mut panels = Vec::new();
    for p in params {
        panels.push(Panel::Xy(
            compare_panel(&format!("estimate: {p}"), p, runs, Show::Estimate).ok_or("no panel")?,
        ));
    }
    for p in params.iter().chain(extra) {
        panels.push(Panel::Xy(
            compare_panel(&format!("error: {p}"), p, runs, Show::Error).ok_or("no panel")?,
        ));
    }
    let gaps = if runs.iter().any(|(_, r)| r.skipped_rows > 0) {
        "; gaps: estimates flagged non-physical"
    } else {
        ""
    };
    Ok(Figure::new(format!("{title}{gaps}"), panels))
}

fn main() -> Result<(), Error> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .ok_or("the plots crate sits in the workspace")?
        .to_path_buf();
    let mut args = std::env::args().skip(1);
    let (mut out, mut com_sweep) = (root.join("docs/figures"), None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a directory")?),
            "--com-sweep" => {
                com_sweep = Some(PathBuf::from(
                    args.next().ok_or("--com-sweep needs a file")?,
                ))
            }
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let mut figs = Figures {
        out,
        scenarios: root.join("deploy/scenarios"),
        written: Vec::new(),
    };

    // Fig. 6: Case I, pre-capture refinement of all ten IPs: one colour per body
    let case1 = figs.run("case1_precapture")?;
    let mut panels = Vec::new();
    for (show, until) in [(Show::Ratio, 5.0), (Show::Error, 30.0)] {
        for what in ["mass", "izz"] {
            let items: Vec<(String, &RunData, &str)> = case1
                .params
                .iter()
                .filter_map(|p| {
                    let (body, param) = p.name.split_once('.')?;
                    (param == what).then(|| (body.to_string(), &case1, p.name.as_str()))
                })
                .collect();
            let title = match show {
                Show::Ratio => format!("Case I: estimate / truth of every {what}"),
                _ => format!("Case I: error of every {what}"),
            };
            let mut panel = overlay_panel(&title, &items, show).ok_or("no panel")?;
            panel.x_range = Some((0.0, until));
            panels.push(Panel::Xy(panel));
        }
    }
    figs.write(
        "fig06_case1",
        Figure::new(
            "Fig. 6: Case I, pre-capture refinement of all 10 IPs (0.5 N m on joint 1, λ = 0.99)",
            panels,
        ),
    )?;

    // Fig. 2's process (refine, capture, re-estimate) end to end: every parameter's error
    let full = figs.run("full_capture_medium")?;
    if let Some((_, fig)) = run_figures(&full)
        .into_iter()
        .find(|(stem, _)| stem == "errors")
    {
        figs.write("process_full_capture_medium_errors", fig)?;
    }

    // Figs. 10, 11: post-capture, medium and heavy debris
    let medium = figs.run("case2_postcapture_medium")?;
    let heavy = figs.run("case3_postcapture_heavy")?;
    figs.write(
        "fig10_mass_case2_case3",
        cases_figure(
            "Fig. 10: base and outmost arm + debris mass after capture, Cases II and III",
            ["base.mass", "link4.mass"],
            &medium,
            &heavy,
        )?,
    )?;
    figs.write(
        "fig11_izz_case2_case3",
        cases_figure(
            "Fig. 11: base and outmost arm + debris izz after capture, Cases II and III",
            ["base.izz", "link4.izz"],
            &medium,
            &heavy,
        )?,
    )?;

    // Fig. 12: initial covariance P0
    let p0: Vec<(String, RunData)> = [
        ("1e2", "10²"),
        ("1e4", "10⁴"),
        ("1e6", "10⁶"),
        ("1e9", "10⁹"),
    ]
    .iter()
    .map(|(f, label)| Ok((format!("P0 = {label} I"), figs.run(&format!("p0_{f}"))?)))
    .collect::<Result<_, Error>>()?;
    let refs: Vec<(String, &RunData)> = p0.iter().map(|(l, r)| (l.clone(), r)).collect();
    figs.write(
        "fig12_p0",
        sweep_figure(
            "Fig. 12: effect of the initial covariance P0 (Case II, medium debris)",
            &refs,
            ["base.mass", "link4.mass"],
            &["base.izz", "link4.izz"],
        )?,
    )?;

    // Figs. 13-15: sensor noise (Case II, medium debris, scenario lambda = 0.99)
    for (stem, title, runs) in [
        (
            "fig13_resolver_noise",
            "Fig. 13: resolver noise (Case II, λ = 0.99)",
            vec![
                ("SD 0.01 deg", "noise_resolver_0.01"),
                ("SD 0.05 deg", "noise_resolver_0.05"),
                ("SD 0.1 deg", "noise_resolver_0.1"),
            ],
        ),
        (
            "fig14_tacho_noise",
            "Fig. 14: tachometer noise (Case II, λ = 0.99)",
            vec![
                ("SD 0.001 deg/s", "noise_tacho_0.001"),
                ("SD 0.003 deg/s", "noise_tacho_0.003"),
                ("SD 0.005 deg/s", "noise_tacho_0.005"),
            ],
        ),
        (
            "fig15_accel_noise",
            "Fig. 15: accelerometer noise (Case II, λ = 0.99; unit assumed µg)",
            vec![
                ("SD 10 µg", "noise_accel_10ug"),
                ("SD 40 µg", "noise_accel_40ug"),
                ("SD 70 µg", "noise_accel_70ug"),
                ("SD 100 µg", "noise_accel_100ug"),
            ],
        ),
    ] {
        let data: Vec<(String, RunData)> = runs
            .iter()
            .map(|(l, s)| Ok((l.to_string(), figs.run(s)?)))
            .collect::<Result<_, Error>>()?;
        let refs: Vec<(String, &RunData)> = data.iter().map(|(l, r)| (l.clone(), r)).collect();
        figs.write(
            stem,
            sweep_figure(
                title,
                &refs,
                ["link4.mass", "base.mass"],
                &["link4.izz", "base.izz"],
            )?,
        )?;
    }

    // Figs. 16, 17: the CoM sweep, from its table
    match com_sweep {
        Some(path) => {
            let table = CsvTable::load(&path)?;
            let spec = MapSpec {
                x: "com_x".into(),
                y: "com_y".into(),
                value: "error_pct".into(),
                facet: Some("method".into()),
                filters: Vec::new(),
                last_of: None,
                marker: Some((2.5, 0.8)),
                marker_label: "true CoM of arm + debris".into(),
                title: None,
            };
            for (stem, param, title) in [
                (
                    "fig16_com_base_mass",
                    "base.mass",
                    "Fig. 16: base-mass error against the assumed CoM of the outmost arm",
                ),
                (
                    "fig17_com_link4_mass",
                    "link4.mass",
                    "Fig. 17: outmost-arm mass error against its assumed CoM",
                ),
            ] {
                let mut s = spec.clone();
                s.filters = vec![
                    ("parameter".into(), param.into()),
                    ("scenario".into(), "case2_postcapture_medium".into()),
                ];
                s.title = Some(title.into());
                let mut fig = map_figure(&table, &s)?;
                fig.panel_size = (900, 560);
                figs.write(stem, fig)?;
            }
        }
        None => {
            eprintln!("Figs. 16-17: no CoM sweep table given (--com-sweep TABLE.csv); left out")
        }
    }
    eprintln!("{} files in {}", figs.written.len(), figs.out.display());
    Ok(())
}
