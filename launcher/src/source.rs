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
//!
//! Spatial robots (`kind = "spatial"` in the scenario or the model, INTERFACE.md Extensions)
//! take the same checks with the spatial scenario, model and log readers.

use shared_types::spatial::{model_kind, ModelKind, SpatialModelFile, SpatialSampleLogReader};
use shared_types::{ModelFile, SampleLogReader};
use std::path::{Path, PathBuf};

/// The model the estimator loads, of either robot kind.
#[derive(Debug, Clone)]
pub enum RunModel {
    Planar(ModelFile),
    Spatial(SpatialModelFile),
}

impl RunModel {
    pub fn to_toml(&self) -> String {
        match self {
            RunModel::Planar(m) => m.to_toml(),
            RunModel::Spatial(m) => m.to_toml(),
        }
    }
    pub fn n_links(&self) -> usize {
        match self {
            RunModel::Planar(m) => m.robot.n_links(),
            RunModel::Spatial(m) => m.robot.n_links(),
        }
    }
    pub fn is_spatial(&self) -> bool {
        matches!(self, RunModel::Spatial(_))
    }
}

/// Whether a scenario or model file says `kind = "spatial"` (an unreadable or malformed file
/// goes the planar way, whose loader reports the error).
fn is_spatial(path: &Path) -> bool {
    std::fs::read_to_string(path).is_ok_and(|t| model_kind(&t) == Ok(ModelKind::Spatial))
}

/// The model of `path`, of the kind the file says.
fn load_model(path: &Path) -> Result<RunModel, shared_types::ModelError> {
    Ok(if is_spatial(path) {
        RunModel::Spatial(SpatialModelFile::load(path)?)
    } else {
        RunModel::Planar(ModelFile::load(path)?)
    })
}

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
    pub model: RunModel,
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
    #[error("model file {model} is {model_kind}, but scenario {scenario} is {scenario_kind}")]
    KindMismatch {
        model: PathBuf,
        model_kind: &'static str,
        scenario: PathBuf,
        scenario_kind: &'static str,
    },
}

/// Checks a scenario (with an optional model of the same robot).
pub fn scenario(path: &Path, model: Option<&Path>) -> Result<Checked, SourceError> {
    let (prior, n_links, rate_hz) = if is_spatial(path) {
        let s = sensor_sim::spatial::SpatialScenario::load(path)?;
        (
            RunModel::Spatial(s.prior_model),
            s.robot.n_links(),
            s.output_rate,
        )
    } else {
        let s = sensor_sim::Scenario::load(path)?;
        (
            RunModel::Planar(s.prior_model()),
            s.robot.n_links(),
            s.output_rate,
        )
    };
    let kind = |m: &RunModel| if m.is_spatial() { "spatial" } else { "planar" };
    let (model, origin) = match model {
        Some(m) => {
            let file = load_model(m)?;
            if file.is_spatial() != prior.is_spatial() {
                return Err(SourceError::KindMismatch {
                    model: m.to_path_buf(),
                    model_kind: kind(&file),
                    scenario: path.to_path_buf(),
                    scenario_kind: kind(&prior),
                });
            }
            if file.n_links() != n_links {
                return Err(SourceError::LinkMismatch {
                    model: m.to_path_buf(),
                    model_links: file.n_links(),
                    scenario: path.to_path_buf(),
                    scenario_links: n_links,
                });
            }
            (file, m.to_path_buf())
        }
        None => (prior, path.to_path_buf()),
    };
    Ok(Checked {
        source: Source::Scenario {
            path: path.to_path_buf(),
        },
        model,
        model_origin: origin,
        rate_hz,
    })
}

/// Checks a recorded log against `model`: every row read as `estimator offline` reads it.
pub fn replay(path: &Path, model: Option<&Path>) -> Result<Checked, SourceError> {
    let model_path = model.ok_or(SourceError::ReplayWithoutModel)?;
    let file = load_model(model_path)?;
    let mut t = Vec::with_capacity(RATE_ROWS);
    let mut rows = 0u64;
    let mut take = |sample_t: f64| {
        if t.len() < RATE_ROWS {
            t.push(sample_t);
        }
        rows += 1;
    };
    match &file {
        RunModel::Planar(m) => {
            for sample in SampleLogReader::open(path, m.robot.n_links())? {
                take(sample?.t);
            }
        }
        RunModel::Spatial(m) => {
            for sample in SpatialSampleLogReader::open(path, m.robot.n_links())? {
                take(sample?.t);
            }
        }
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
