//! What a run publishes, checked before anything is created or started: a scenario (and the
//! model the estimator gets), or a recorded sample log and its model.
//!
//! A replayed log is read in full against the model with the reader `estimator offline` uses
//! (`shared_types::SampleLogReader`, `ModelFile::load`), so a log of another robot, a missing
//! file or a bad row is refused with the message `estimator offline` gives, before any
//! process runs (it used to start all three, and a 2-link log against a 4-link model gave
//! NaN tables for 22 s with the simulator blamed).
//!
//! The sensor rate in realtime comes from the scenario's `output_rate`, or from the log's
//! t column (`sensor_sim::live::rate_of` over its first rows, what `sensor_sim replay`
//! computes by itself); the estimator's `--period-us` is 1e6 / that rate.

use shared_types::{ModelFile, SampleLogReader};
use std::path::{Path, PathBuf};

/// Rows of a replayed log whose times give its rate (as `sensor_sim replay`).
const RATE_ROWS: usize = 1001;

/// What the run publishes.
#[derive(Debug, Clone)]
pub enum Source {
    Scenario { path: PathBuf },
    Replay { path: PathBuf, rows: u64 },
}

/// A source checked against its model.
#[derive(Debug, Clone)]
pub struct Checked {
    pub source: Source,
    /// the model the estimator loads
    pub model: ModelFile,
    /// where the model came from (the file, or the scenario's prior model)
    pub model_origin: PathBuf,
    /// sensor rate in realtime, Hz
    pub rate_hz: f64,
}

impl Checked {
    /// The estimator's sensor period, us.
    pub fn period_us(&self) -> u64 {
        ((1e6 / self.rate_hz).round() as u64).max(1)
    }

    pub fn kind(&self) -> &'static str {
        match self.source {
            Source::Scenario { .. } => "scenario",
            Source::Replay { .. } => "replay",
        }
    }

    /// Rows of a replayed log.
    pub fn rows(&self) -> Option<u64> {
        match self.source {
            Source::Scenario { .. } => None,
            Source::Replay { rows, .. } => Some(rows),
        }
    }

    pub fn path(&self) -> &Path {
        match &self.source {
            Source::Scenario { path } | Source::Replay { path, .. } => path,
        }
    }
}

/// The source cannot be run with its model.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error(transparent)]
    Scenario(#[from] sensor_sim::ScenarioError),
    #[error(transparent)]
    Model(#[from] shared_types::ModelError),
    #[error(transparent)]
    SampleLog(#[from] shared_types::SampleLogError),
    /// the text of `estimator offline`'s error for a log without rows
    #[error("sample log {path}: no samples after the header")]
    Empty { path: PathBuf },
    #[error(
        "model file {model}: {model_links} links, but scenario {scenario} simulates a robot \
         with {scenario_links}"
    )]
    LinkMismatch {
        model: PathBuf,
        model_links: usize,
        scenario: PathBuf,
        scenario_links: usize,
    },
    #[error("--replay needs --model")]
    ReplayWithoutModel,
}

/// Checks a scenario (with an optional model of the same robot).
pub fn scenario(path: &Path, model: Option<&Path>) -> Result<Checked, SourceError> {
    let s = sensor_sim::Scenario::load(path)?;
    let (model, origin) = match model {
        Some(m) => {
            let file = ModelFile::load(m)?;
            if file.robot.n_links() != s.robot.n_links() {
                return Err(SourceError::LinkMismatch {
                    model: m.to_path_buf(),
                    model_links: file.robot.n_links(),
                    scenario: path.to_path_buf(),
                    scenario_links: s.robot.n_links(),
                });
            }
            (file, m.to_path_buf())
        }
        None => (s.prior_model(), path.to_path_buf()),
    };
    Ok(Checked {
        source: Source::Scenario {
            path: path.to_path_buf(),
        },
        model,
        model_origin: origin,
        rate_hz: s.output_rate,
    })
}

/// Checks a recorded log against `model`: every row read as `estimator offline` reads it.
pub fn replay(path: &Path, model: Option<&Path>) -> Result<Checked, SourceError> {
    let model_path = model.ok_or(SourceError::ReplayWithoutModel)?;
    let file = ModelFile::load(model_path)?;
    let mut reader = SampleLogReader::open(path, file.robot.n_links())?;
    let mut t = Vec::with_capacity(RATE_ROWS);
    let mut rows = 0u64;
    for sample in reader.by_ref() {
        let sample = sample?;
        if t.len() < RATE_ROWS {
            t.push(sample.t);
        }
        rows += 1;
    }
    if rows == 0 {
        return Err(SourceError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(Checked {
        source: Source::Replay {
            path: path.to_path_buf(),
            rows,
        },
        model: file,
        model_origin: model_path.to_path_buf(),
        rate_hz: sensor_sim::live::rate_of(&t).unwrap_or(sensor_sim::scenario::DEFAULT_OUTPUT_RATE),
    })
}
