//! `estimator offline` on a spatial model (`kind = "spatial"`): the spatial sample log in, the
//! estimates CSV out (INTERFACE.md: header `t,<param>,...` in reported order, one row per
//! sample, shortest round-trip numbers) and with `--sigmas` the estimator's own 1-sigma of
//! every estimate in the same layout (0 for a parameter held known at that row).

use super::estimator::{SpatialEstimator, SpatialEstimatorError};
use shared_types::spatial::{SpatialModelFile, SpatialSampleLogReader};
use shared_types::{EstimatesCsvWriter, ModelError, SampleLogError};
use std::path::{Path, PathBuf};

/// Failure of a spatial offline run; names the file (and line) at fault.
#[derive(Debug, thiserror::Error)]
pub enum SpatialOfflineError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("model file {path}: {source}")]
    Estimator {
        path: PathBuf,
        source: SpatialEstimatorError,
    },
    #[error(transparent)]
    Log(#[from] SampleLogError),
    #[error("sample log {path}: line {line}: {source}")]
    Sample {
        path: PathBuf,
        line: usize,
        source: SpatialEstimatorError,
    },
    #[error("sample log {path}: no samples after the header")]
    Empty { path: PathBuf },
    #[error("output file {path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// What a spatial offline run did.
#[derive(Debug, Clone)]
pub struct SpatialOfflineSummary {
    pub samples: usize,
    pub names: Vec<String>,
    pub capture_time: Option<f64>,
    /// things the user should know about the result
    pub warnings: Vec<String>,
}

/// Estimates from `input` with the model of `model`, writes `output` (and the sigmas to
/// `sigmas` if given).
pub fn run_spatial(
    model: &Path,
    input: &Path,
    output: &Path,
    sigmas: Option<&Path>,
) -> Result<SpatialOfflineSummary, SpatialOfflineError> {
    let m = SpatialModelFile::load(model)?;
    let mut est = SpatialEstimator::new(&m).map_err(|source| SpatialOfflineError::Estimator {
        path: model.to_path_buf(),
        source,
    })?;
    let mut reader = SpatialSampleLogReader::open(input, m.robot.n_links())?;
    let names: Vec<String> = est
        .reported_params()
        .iter()
        .map(|id| m.robot.param_name(*id).to_string())
        .collect();
    let write_err = |source| SpatialOfflineError::Write {
        path: output.to_path_buf(),
        source,
    };
    let mut out = create(output, &names)?;
    let mut sigma_out = sigmas.map(|p| create(p, &names)).transpose()?;
    let mut summary = SpatialOfflineSummary {
        samples: 0,
        names,
        capture_time: None,
        warnings: Vec::new(),
    };
    while let Some(row) = reader.next() {
        let s = row?;
        let report = est.step(&s).map_err(|source| SpatialOfflineError::Sample {
            path: input.to_path_buf(),
            line: reader.line(),
            source,
        })?;
        if report.captured {
            summary.capture_time = Some(s.t);
        }
        out.write(s.t, est.estimates()).map_err(write_err)?;
        if let (Some(w), Some(path)) = (&mut sigma_out, sigmas) {
            w.write(s.t, est.sigmas())
                .map_err(|source| SpatialOfflineError::Write {
                    path: path.to_path_buf(),
                    source,
                })?;
        }
        summary.samples += 1;
    }
    if m.estimator.post_capture.is_some() && summary.capture_time.is_none() {
        summary.warnings.push(format!(
            "sample log {}: the gripper never closed: [estimator.post_capture] was not used",
            input.display()
        ));
    }
    if est.gripper_glitches() > 0 {
        summary.warnings.push(format!(
            "sample log {}: the gripper bit was set for fewer than gripper_debounce_samples = {} \
             samples in a row {} time(s) before the capture: ignored as glitches",
            input.display(),
            m.estimator.gripper_debounce_samples,
            est.gripper_glitches()
        ));
    }
    if summary.samples == 0 {
        return Err(SpatialOfflineError::Empty {
            path: input.to_path_buf(),
        });
    }
    out.finish().map_err(write_err)?;
    if let (Some(w), Some(path)) = (sigma_out, sigmas) {
        w.finish().map_err(|source| SpatialOfflineError::Write {
            path: path.to_path_buf(),
            source,
        })?;
    }
    Ok(summary)
}

type CsvFile = EstimatesCsvWriter<std::io::BufWriter<std::fs::File>>;

/// An estimates-layout CSV at `path` with its header.
fn create(path: &Path, names: &[String]) -> Result<CsvFile, SpatialOfflineError> {
    let write_err = |source| SpatialOfflineError::Write {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(write_err)?;
    EstimatesCsvWriter::new(std::io::BufWriter::new(file), names).map_err(write_err)
}
