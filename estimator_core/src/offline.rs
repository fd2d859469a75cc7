//! `estimator offline`: a sample log in, an estimates CSV out (INTERFACE.md), through the same
//! core the running process uses.

use crate::phases::{Estimator, EstimatorError, Phase, StepError};
use shared_types::{EstimatesCsvWriter, ModelError, ModelFile, SampleLogError, SampleLogReader};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Failure of an offline run; names the file, line and field.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("model file {path}: {source}")]
    Estimator {
        path: PathBuf,
        source: EstimatorError,
    },
    #[error(transparent)]
    SampleLog(#[from] SampleLogError),
    #[error("sample log {path}: line {line}: {source}")]
    Sample {
        path: PathBuf,
        line: usize,
        source: StepError,
    },
    #[error("sample log {path}: no samples after the header")]
    Empty { path: PathBuf },
    #[error("estimates file {path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// What an offline run did.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineSummary {
    pub samples: usize,
    pub capture_time: Option<f64>,
    pub names: Vec<String>,
    pub final_estimates: Vec<f64>,
}

/// Estimates every sample of `input` with the model at `model`, writing `output`.
pub fn run(model: &Path, input: &Path, output: &Path) -> Result<OfflineSummary, OfflineError> {
    let model_file = ModelFile::load(model)?;
    let mut estimator = Estimator::new(&model_file).map_err(|source| OfflineError::Estimator {
        path: model.to_path_buf(),
        source,
    })?;
    let reader = SampleLogReader::open(input, model_file.robot.n_links())?;
    let names: Vec<String> = estimator
        .reported_params()
        .iter()
        .map(|id| model_file.robot.param_name(*id).to_string())
        .collect();
    let write_err = |source| OfflineError::Write {
        path: output.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(output).map_err(write_err)?;
    let mut writer = EstimatesCsvWriter::new(BufWriter::new(file), &names).map_err(write_err)?;
    let summary = estimate_log(&mut estimator, reader, input, |t, values| {
        writer.write(t, values)
    })?;
    writer
        .finish()
        .and_then(|mut w| w.flush())
        .map_err(write_err)?;
    Ok(OfflineSummary { names, ..summary })
}

/// Runs the estimator over a log, handing `(t, estimates)` after every sample to `emit`.
pub fn estimate_log<R: std::io::BufRead>(
    estimator: &mut Estimator,
    mut reader: SampleLogReader<R>,
    input: &Path,
    mut emit: impl FnMut(f64, &[f64]) -> std::io::Result<()>,
) -> Result<OfflineSummary, OfflineError> {
    let mut samples = 0;
    let mut capture_time = None;
    while let Some(sample) = reader.next() {
        let sample = sample?;
        let report = estimator
            .step(&sample)
            .map_err(|source| OfflineError::Sample {
                path: input.to_path_buf(),
                line: reader.line(),
                source,
            })?;
        if report.captured_now {
            capture_time = Some(sample.t);
        }
        emit(sample.t, estimator.estimates()).map_err(|source| OfflineError::Write {
            path: PathBuf::from("<estimates>"),
            source,
        })?;
        samples += 1;
    }
    if samples == 0 {
        return Err(OfflineError::Empty {
            path: input.to_path_buf(),
        });
    }
    debug_assert!(capture_time.is_none() || estimator.phase() == Phase::PostCapture);
    Ok(OfflineSummary {
        samples,
        capture_time,
        names: Vec::new(),
        final_estimates: estimator.estimates().to_vec(),
    })
}
