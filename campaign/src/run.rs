//! `campaign run`: one scenario over N noise seeds for each method, the statistics per method,
//! parameter and evaluation time, and the files of [`crate::report`].

use crate::bound::{compute_bound, grid_for, Bound, BoundError};
use crate::draws::{run_draws, true_value, truth_run, DrawFailed, Evaluation, Prepared};
use crate::method::{build_estimator, Method, MethodError, MethodSettings};
use crate::report::{self, ReportError};
use crate::settle::{self, SettleRow, SettleSpec};
use crate::stats::{Accumulator, Row};
use sensor_sim::sensors::NoiseModel;
use sensor_sim::{Scenario, ScenarioError, SimError, Truth};
use shared_types::{
    ModelFile, NoiseConfig, PrefilterConfig, SampleLogWriter, BASE_DOF, MAX_NOISE_SD,
};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Cut-off of `rls+prefilter` when the scenario has no `[estimator.prefilter]` (Hz): the
/// prefilter tables of docs/RESULTS.md.
pub const DEFAULT_PREFILTER_HZ: f64 = 0.5;
/// The `[estimator.noise]` level given for a quantity the scenario's sensors do not perturb
/// (the file format needs a positive level): far below any sensor.
pub const NOISELESS_LEVEL: f64 = 1.0e-9;

/// Where the bound comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum BoundSource {
    /// no bound: the bound and ratio columns stay empty
    None,
    /// a crb.csv (INTERFACE.md, Extensions)
    File(PathBuf),
    /// computed in-process ([`compute_bound`])
    Compute,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct CampaignConfig {
    pub scenario: PathBuf,
    /// one draw per seed, in this order
    pub seeds: Vec<u64>,
    pub methods: Vec<Method>,
    /// evaluation times (s)
    pub times: Vec<f64>,
    pub out: PathBuf,
    pub jobs: usize,
    pub bound: BoundSource,
    /// replaces the scenario's forgetting factor for every method
    pub forgetting: Option<f64>,
    /// `rls+prefilter`'s cut-off (default: the scenario's prefilter, else
    /// [`DEFAULT_PREFILTER_HZ`])
    pub prefilter_hz: Option<f64>,
    /// the time to this accuracy (% of the true value) after the capture, for the parameters
    /// of the last phase (`settle`)
    pub settle_pct: Option<f64>,
    /// progress lines on stderr
    pub progress: bool,
}

/// Failure of a campaign; the message names the file, option or draw.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Simulation(#[from] SimError),
    #[error(transparent)]
    Method(#[from] MethodError),
    #[error(transparent)]
    Bound(#[from] BoundError),
    #[error("--times: {0}")]
    Times(String),
    #[error("--seeds: at least one draw is needed")]
    NoSeeds,
    #[error("--jobs 0: at least one thread is needed")]
    NoJobs,
    #[error("--forgetting {0}: must be in (0, 1]")]
    Forgetting(f64),
    #[error("--prefilter-hz {hz}: must be in (0, {nyquist}) (half the scenario's output rate)")]
    Prefilter { hz: f64, nyquist: f64 },
    #[error("--settle-pct {0}: must be a finite accuracy > 0 (% of the true value)")]
    SettlePct(f64),
    #[error("{0}")]
    Draw(#[from] DrawFailed),
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// What a campaign found.
#[derive(Debug, Clone)]
pub struct CampaignResult {
    pub scenario: String,
    pub methods: Vec<Method>,
    pub seeds: Vec<u64>,
    pub settings: MethodSettings,
    /// the forgetting factor every method ran with
    pub forgetting: f64,
    /// facts on how the settings were chosen (shown in the markdown report)
    pub notes: Vec<String>,
    pub bound_source: Option<String>,
    /// per method, time and parameter, in that order
    pub rows: Vec<Row>,
    /// with `settle_pct`: the accuracy, the reference instant (s) and per method and
    /// tracked parameter the times to it
    pub settle: Option<(f64, f64, Vec<SettleRow>)>,
}

/// The `[estimator.noise]` of the scenario's sensors: the scenario's `[estimator.noise]` when
/// it has one, else per quantity the largest SD over the coordinates, with notes where that is
/// not exact.
pub fn noise_settings(sc: &Scenario) -> (NoiseConfig, Vec<String>) {
    let mut notes = Vec::new();
    if let Some(n) = sc.prior_model().estimator.noise {
        notes.push(format!(
            "[estimator.noise] from the scenario: q {:.3e}, dq {:.3e}, ddq {:.3e}",
            n.q, n.dq, n.ddq
        ));
        return (n, notes);
    }
    let n_dof = BASE_DOF + sc.robot.n_links();
    let mut level = |name: &str, sds: &[f64]| {
        let sds = &sds[..n_dof];
        let max = sds.iter().copied().fold(0.0, f64::max);
        if max == 0.0 {
            notes.push(format!(
                "{name}: the sensors add no noise; [estimator.noise] {name} = {NOISELESS_LEVEL:e}"
            ));
            return NOISELESS_LEVEL;
        }
        if sds.iter().any(|&s| s != max) {
            let list: Vec<String> = sds.iter().map(|s| format!("{s:.3e}")).collect();
            notes.push(format!(
                "{name}: the sensors' SDs differ over the coordinates ({}); [estimator.noise] \
                 {name} = their largest, {max:.3e}, overstates the others",
                list.join(", ")
            ));
        }
        max.min(MAX_NOISE_SD)
    };
    let q = level("q", &sc.noise.position);
    let dq = level("dq", &sc.noise.rate);
    let ddq = level("ddq", &sc.noise.acceleration);
    (
        NoiseConfig {
            q,
            dq,
            ddq,
            attitude: None,
        },
        notes,
    )
}

/// The row nearest to each evaluation time, checked against the run.
pub fn evaluation_rows(times: &[f64], truth: &[Truth], rate: f64) -> Result<Vec<usize>, String> {
    if times.is_empty() {
        return Err("no evaluation time given".into());
    }
    let t_end = truth.last().map_or(0.0, |t| t.t);
    let mut rows = Vec::with_capacity(times.len());
    for &t in times {
        if !t.is_finite() || t < 0.0 {
            return Err(format!(
                "{t}: a time must be a finite number of seconds >= 0"
            ));
        }
        let i = (t * rate).round();
        if i as usize >= truth.len() || (truth[i as usize].t - t).abs() > 0.5 / rate + 1e-9 {
            return Err(format!(
                "{t} s: after the scenario's last sample (t = {t_end} s)"
            ));
        }
        let i = i as usize;
        if rows.contains(&i) {
            return Err(format!("{t} s: the same sample as another time given"));
        }
        rows.push(i);
    }
    Ok(rows)
}

fn write_truth_files(
    sc: &Scenario,
    truth_model: &ModelFile,
    truth: &[Truth],
    out: &Path,
) -> Result<(), ReportError> {
    let path = out.join("truth_model.toml");
    std::fs::write(&path, truth_model.to_toml()).map_err(ReportError::write(&path))?;
    let path = out.join("truth_samples.csv");
    let file = std::fs::File::create(&path).map_err(ReportError::write(&path))?;
    let mut log = SampleLogWriter::new(
        std::io::BufWriter::new(file),
        sc.robot.n_links(),
        sc.capture.is_some(),
    )
    .map_err(ReportError::write(&path))?;
    for t in truth {
        log.write(&t.sample).map_err(ReportError::write(&path))?;
    }
    log.finish()
        .and_then(|mut w| w.flush())
        .map_err(ReportError::write(&path))?;
    Ok(())
}

/// Runs the campaign and writes its files into `cfg.out` (see [`crate::report`]).
pub fn run(cfg: &CampaignConfig) -> Result<CampaignResult, CampaignError> {
    if cfg.seeds.is_empty() {
        return Err(CampaignError::NoSeeds);
    }
    if cfg.jobs == 0 {
        return Err(CampaignError::NoJobs);
    }
    if let Some(l) = cfg.forgetting {
        if !(l > 0.0 && l <= 1.0) {
            return Err(CampaignError::Forgetting(l));
        }
    }
    if let Some(p) = cfg.settle_pct {
        if !(p.is_finite() && p > 0.0) {
            return Err(CampaignError::SettlePct(p));
        }
    }
    let sc = Scenario::load(&cfg.scenario)?;
    let base = sc.prior_model();
    let (noise, mut notes) = noise_settings(&sc);
    let nyquist = 0.5 * sc.output_rate;
    let prefilter = match (cfg.prefilter_hz, base.estimator.prefilter) {
        (Some(hz), _) => {
            if !(hz > 0.0 && hz < nyquist) {
                return Err(CampaignError::Prefilter { hz, nyquist });
            }
            PrefilterConfig {
                cutoff_hz: hz,
                sample_rate_hz: sc.output_rate,
            }
        }
        (None, Some(p)) => p,
        (None, None) => PrefilterConfig {
            cutoff_hz: DEFAULT_PREFILTER_HZ.min(0.25 * sc.output_rate),
            sample_rate_hz: sc.output_rate,
        },
    };
    let settings = MethodSettings {
        noise,
        prefilter,
        forgetting: cfg.forgetting,
    };
    let mut methods = Vec::with_capacity(cfg.methods.len());
    for &m in &cfg.methods {
        let model = m.model(&base, &settings);
        let estimator = build_estimator(m, &model)?;
        let params = model.estimator.reported_params();
        let names = params
            .iter()
            .map(|id| model.robot.param_name(*id).to_string())
            .collect();
        methods.push(Prepared {
            method: m,
            estimator,
            params,
            names,
        });
    }
    if sc.capture.is_some() || sc.fuel_burn.is_some() {
        notes.push(
            "truth_model.toml holds the true robot at t = 0: after the capture / during the \
             fuel burn the truth differs from it (truth per row is used for the errors)"
                .into(),
        );
    }
    if sc.noise == NoiseModel::none(sc.noise.seed) {
        notes.push("the scenario has no [noise]: every draw is the same".into());
    }

    let truth = truth_run(&sc)?;
    let rows = evaluation_rows(&cfg.times, &truth, sc.output_rate).map_err(CampaignError::Times)?;

    std::fs::create_dir_all(&cfg.out).map_err(ReportError::create(&cfg.out))?;
    let mut truth_model = base.clone();
    truth_model.robot = sc.robot.clone();
    truth_model.estimator.noise = Some(noise);
    truth_model.estimator.prefilter = None;
    let capture_row = settle::reference_row(&truth);
    if let Some(pc) = truth_model.estimator.post_capture.as_mut() {
        // the bound after the capture is at the true values then, not at the restart guesses
        let at = &truth[capture_row];
        pc.initial = pc.estimate.iter().map(|&id| (id, at.value(id))).collect();
        pc.com = (0..sc.robot.bodies.len())
            .filter(|&b| at.com[b] != sc.robot.bodies[b].com)
            .map(|b| (b, at.com[b]))
            .collect();
    }
    write_truth_files(&sc, &truth_model, &truth, &cfg.out)?;

    let eval_times: Vec<f64> = rows.iter().map(|&r| truth[r].t).collect();
    let bound = match &cfg.bound {
        BoundSource::None => None,
        BoundSource::File(p) => Some(Bound::load(p)?),
        BoundSource::Compute => {
            let samples: Vec<_> = truth.iter().map(|t| t.sample).collect();
            // the time to an accuracy needs the bound at every sample
            let every = match cfg.settle_pct {
                Some(_) => 1.0 / sc.output_rate,
                None => grid_for(&eval_times),
            };
            Some(compute_bound(&truth_model, &samples, every)?)
        }
    };
    // the parameters of the last phase
    let last_phase = match &base.estimator.post_capture {
        Some(pc) if sc.capture.is_some() => pc.estimate.clone(),
        _ => base.estimator.estimate.clone(),
    };
    let settle_spec = cfg.settle_pct.map(|pct| SettleSpec {
        pct,
        from_row: if sc.capture.is_some() { capture_row } else { 0 },
        tracked: methods
            .iter()
            .map(|m| {
                (0..m.params.len())
                    .filter(|&j| last_phase.contains(&m.params[j]))
                    .collect()
            })
            .collect(),
    });
    // every bound a row needs, looked up before the draws run (a bad file fails at once)
    let mut bounds = Vec::with_capacity(methods.len());
    for m in &methods {
        let mut per_time = Vec::with_capacity(rows.len());
        for &t in &eval_times {
            let mut per_param = Vec::with_capacity(m.names.len());
            for name in &m.names {
                per_param.push(match &bound {
                    None => None,
                    Some(b) => b.at(name, t)?,
                });
            }
            per_time.push(per_param);
        }
        bounds.push(per_time);
    }

    let name = sc.name.clone();
    let progress = |done: usize, all: usize, seed: u64, secs: f64| {
        if cfg.progress {
            let left = secs / done as f64 * (all - done) as f64;
            eprintln!(
                "campaign {name}: draw {done}/{all} done (seed {seed}), {secs:.1} s, ~{left:.0} s left"
            );
        }
    };
    let eval = Evaluation {
        rows: &rows,
        settle: settle_spec.as_ref(),
    };
    let draws = run_draws(
        &cfg.seeds, cfg.jobs, &sc.noise, &methods, &truth, eval, &progress,
    )?;
    let settle = settle_spec.as_ref().map(|spec| {
        let mut out = Vec::new();
        for (k, m) in methods.iter().enumerate() {
            let settled: Vec<&[Option<usize>]> =
                draws.iter().map(|d| d.settled[k].as_slice()).collect();
            out.extend(settle::rows(
                m,
                &spec.tracked[k],
                &settled,
                &truth,
                spec,
                bound.as_ref(),
            ));
        }
        (spec.pct, truth[spec.from_row].t, out)
    });

    let mut out_rows = Vec::new();
    for (k, m) in methods.iter().enumerate() {
        for (ti, &r) in rows.iter().enumerate() {
            for (j, id) in m.params.iter().enumerate() {
                let mut acc = Accumulator::default();
                let mut estimated = false;
                for d in &draws {
                    if let Some(e) = d.at_times[k][ti][j] {
                        estimated = true;
                        acc.add(e);
                    }
                }
                if !estimated {
                    continue; // held known at this time in every draw
                }
                out_rows.push(Row {
                    method: m.method.name().to_string(),
                    parameter: m.names[j].clone(),
                    t: truth[r].t,
                    truth: true_value(&truth[r], *id),
                    stats: acc,
                    bound: bounds[k][ti][j],
                });
            }
        }
    }
    let result = CampaignResult {
        scenario: sc.name.clone(),
        methods: cfg.methods.clone(),
        seeds: cfg.seeds.clone(),
        settings,
        forgetting: cfg.forgetting.unwrap_or(base.estimator.forgetting),
        notes,
        bound_source: bound.map(|b| b.source),
        rows: out_rows,
        settle,
    };
    report::write(&result, &cfg.out)?;
    Ok(result)
}
