//! `estimator crb` (INTERFACE.md, Extensions): a model and a sample log in, the Cramer-Rao bound
//! (`crb`) as a CSV with the header of estimates.csv out, and optionally the per-sample
//! (equation-error) bound in the same form.

use crate::crb::{self, CrbError, CrbTable};
use shared_types::{EstimatesCsvWriter, ModelError, ModelFile, SampleLogError, SampleLogReader};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Failure of an `estimator crb` run; names the file.
#[derive(Debug, thiserror::Error)]
pub enum CrbRunError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    SampleLog(#[from] SampleLogError),
    #[error("sample log {path}: {source}")]
    Bound { path: PathBuf, source: CrbError },
    #[error("model file {path}: {source}")]
    NoNoise { path: PathBuf, source: CrbError },
    #[error("bound file {path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The files of one run.
#[derive(Debug, Clone, Copy)]
pub struct CrbRun<'a> {
    pub model: &'a Path,
    pub input: &'a Path,
    pub output: &'a Path,
    /// the per-sample (equation-error) bound, same form
    pub equation_error: Option<&'a Path>,
    /// seconds between rows
    pub every: f64,
}

impl CrbRun<'_> {
    pub fn run(&self) -> Result<CrbTable, CrbRunError> {
        let model = ModelFile::load(self.model)?;
        if model.estimator.noise.is_none() {
            return Err(CrbRunError::NoNoise {
                path: self.model.to_path_buf(),
                source: CrbError::NoNoise,
            });
        }
        let reader = SampleLogReader::open(self.input, model.robot.n_links())?;
        let mut samples = Vec::new();
        for s in reader {
            samples.push(s?);
        }
        let table =
            crb::bound(&model, &samples, self.every).map_err(|source| CrbRunError::Bound {
                path: self.input.to_path_buf(),
                source,
            })?;
        write(self.output, &table, |r| &r.output_error)?;
        if let Some(path) = self.equation_error {
            write(path, &table, |r| &r.equation_error)?;
        }
        Ok(table)
    }
}

/// Writes one bound of `table` to `path` in the estimates.csv form (also the spatial runs').
pub(crate) fn write(
    path: &Path,
    table: &CrbTable,
    values: impl Fn(&crb::CrbRow) -> &Vec<f64>,
) -> Result<(), CrbRunError> {
    let err = |source| CrbRunError::Write {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(err)?;
    let mut w = EstimatesCsvWriter::new(BufWriter::new(file), &table.names).map_err(err)?;
    for row in &table.rows {
        w.write(row.t, values(row)).map_err(err)?;
    }
    w.finish().and_then(|mut f| f.flush()).map_err(err)
}
