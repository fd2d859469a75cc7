//! Runs every scenario of deploy/scenarios (simulator -> estimator, in memory) and prints the
//! results table of docs/RESULTS.md: per scenario, the worst final error over the estimated
//! IPs and, per parameter, the time after which its error stays below 1% and 0.2%.
//!
//! `cargo run --release -p estimator_core --example paper_runs -- [--forgetting L] [--prefilter HZ] [scenario.toml ...]`
//! (`--forgetting` overrides the scenario's lambda, `--prefilter` adds the regressor low-pass).

use estimator_core::Estimator;
use sensor_sim::{Scenario, Simulator};
use shared_types::PrefilterConfig;

/// `paper_runs` options: the scenarios, and estimator settings that override the scenarios'.
#[derive(clap::Parser)]
#[command(
    name = "paper_runs",
    version,
    about = "Simulate and estimate scenarios in memory; print the results table of docs/RESULTS.md"
)]
struct Cli {
    /// RLS forgetting factor lambda in (0, 1], instead of the scenario's
    #[arg(long, value_name = "LAMBDA", value_parser = forgetting)]
    forgetting: Option<f64>,
    /// add the regressor low-pass with this cutoff (Hz) on both sides of eq. 31
    #[arg(long, value_name = "HZ", value_parser = positive)]
    prefilter: Option<f64>,
    /// scenario files (default: every deploy/scenarios/*.toml)
    #[arg(value_name = "SCENARIO")]
    scenarios: Vec<PathBuf>,
}

fn forgetting(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(l) if l > 0.0 && l <= 1.0 => Ok(l),
        _ => Err(format!("{text:?} is not in (0, 1]")),
    }
}

fn positive(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 => Ok(f),
        _ => Err(format!("{text:?} is not a positive number")),
    }
}

/// Estimator settings that override the scenario's.
#[derive(Default)]
struct Overrides {
    forgetting: Option<f64>,
    prefilter_hz: Option<f64>,
}
use std::path::{Path, PathBuf};

struct Row {
    name: String,
    params: Vec<String>,
    final_err: Vec<f64>,
    settle_1: Vec<Option<f64>>,
    settle_02: Vec<Option<f64>>,
}

/// Time from which the error stays below `tol`, measured from `origin`.
fn settle(t: &[f64], err: &[f64], tol: f64, origin: f64) -> Option<f64> {
    let last_bad = err.iter().rposition(|e| *e >= tol);
    match last_bad {
        None => Some(t[0] - origin),
        Some(i) if i + 1 < t.len() => Some(t[i + 1] - origin),
        Some(_) => None,
    }
}

fn run(path: &Path, o: &Overrides) -> Result<Row, Box<dyn std::error::Error>> {
    let sc = Scenario::load(path)?;
    let mut model = sc.prior_model();
    if let Some(l) = o.forgetting {
        model.estimator.forgetting = l;
    }
    if let Some(cutoff_hz) = o.prefilter_hz {
        model.estimator.prefilter = Some(PrefilterConfig {
            cutoff_hz,
            sample_rate_hz: sc.output_rate,
        });
    }
    let mut est = Estimator::new(&model)?;
    let ids = est.reported_params().to_vec();
    let (mut t, mut errs) = (Vec::new(), vec![Vec::new(); ids.len()]);
    let mut capture = None;
    for o in Simulator::new(&sc)? {
        let o = o?;
        if est.step(&o.sample)?.captured_now {
            capture = Some(o.sample.t);
            // settling is measured after capture: forget the pre-capture history
            t.clear();
            errs.iter_mut().for_each(Vec::clear);
        }
        t.push(o.sample.t);
        for (j, id) in ids.iter().enumerate() {
            let truth = o.truth.value(*id);
            errs[j].push(((est.estimates()[j] - truth) / truth).abs());
        }
    }
    let origin = capture.unwrap_or(0.0);
    Ok(Row {
        name: path.file_stem().unwrap().to_string_lossy().into_owned(),
        params: ids
            .iter()
            .map(|id| model.robot.param_name(*id).to_string())
            .collect(),
        final_err: errs.iter().map(|e| *e.last().unwrap()).collect(),
        settle_1: errs.iter().map(|e| settle(&t, e, 0.01, origin)).collect(),
        settle_02: errs.iter().map(|e| settle(&t, e, 0.002, origin)).collect(),
    })
}

fn fmt_time(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.2}"))
}

fn main() -> std::process::ExitCode {
    let cli = <Cli as clap::Parser>::parse();
    let overrides = Overrides {
        forgetting: cli.forgetting,
        prefilter_hz: cli.prefilter,
    };
    let mut paths = cli.scenarios;
    if paths.is_empty() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios");
        paths = std::fs::read_dir(&dir)
            .expect("deploy/scenarios")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        paths.sort();
    }
    println!(
        "| scenario | parameter | final error % | stays < 1% from (s) | stays < 0.2% from (s) |"
    );
    println!("|---|---|---|---|---|");
    let mut failed = 0;
    for p in &paths {
        match run(p, &overrides) {
            Ok(r) => {
                for j in 0..r.params.len() {
                    println!(
                        "| {} | {} | {:.4} | {} | {} |",
                        if j == 0 { r.name.as_str() } else { "" },
                        r.params[j],
                        r.final_err[j] * 100.0,
                        fmt_time(r.settle_1[j]),
                        fmt_time(r.settle_02[j])
                    );
                }
            }
            Err(e) => {
                eprintln!("paper_runs: error: {}: {e}", p.display());
                failed += 1;
            }
        }
    }
    if failed > 0 {
        std::process::ExitCode::FAILURE
    } else {
        std::process::ExitCode::SUCCESS
    }
}
