//! The Cramer-Rao bound a campaign compares the errors with: a `crb.csv` (INTERFACE.md,
//! Extensions: the header of estimates.csv, a row at t holding each parameter's 1-sigma lower
//! bound from the samples up to t, for the parameters estimated in the phase in force at t), or
//! computed in-process once `estimator_core` has the bound ([`compute_bound`]).

use shared_types::{EstimatesCsvError, EstimatesTable, ModelFile, Sample};
use std::path::{Path, PathBuf};

/// Rows of the bound at most this far (s) from an evaluation instant count as that instant.
pub const TIME_TOLERANCE: f64 = 1.0e-6;

/// The bound per parameter over time.
#[derive(Debug, Clone, PartialEq)]
pub struct Bound {
    /// where it came from (a file, or "computed")
    pub source: String,
    pub names: Vec<String>,
    pub t: Vec<f64>,
    /// rows[i][j]: parameter j at t[i]; None where it is not estimated at t[i]
    pub rows: Vec<Vec<Option<f64>>>,
}

/// A bound that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BoundError {
    #[error(transparent)]
    Read(#[from] EstimatesCsvError),
    #[error("bound file {path}: line {line}: column {column}: {value} is not a 1-sigma bound (must be a finite number >= 0)")]
    Negative {
        path: PathBuf,
        line: usize,
        column: String,
        value: f64,
    },
    #[error("bound file {path}: no rows after the header")]
    Empty { path: PathBuf },
    #[error("bound file {path}: no column {name} (its columns: {columns}); the bound must be computed for the scenario's model")]
    MissingColumn {
        path: String,
        name: String,
        columns: String,
    },
    #[error("bound file {path}: no row at t = {t} s (rows from {first} s to {last} s; make it with `estimator crb --every` dividing the campaign's --times)")]
    MissingRow {
        path: String,
        t: f64,
        first: f64,
        last: f64,
    },
    #[error(
        "the Cramer-Rao bound cannot be computed in this build (estimator_core has no crb module \
         yet, issue 10 item 1): give it as a file with --bound crb.csv (`estimator crb --model \
         DIR/truth_model.toml --input DIR/truth_samples.csv --output crb.csv`, both written by \
         every campaign run), or run without --compute-bound"
    )]
    NotInThisBuild,
}

impl Bound {
    /// Reads a crb.csv; a value of 0 means "not estimated at this row" (as in sigmas.csv).
    pub fn load(path: &Path) -> Result<Bound, BoundError> {
        let table = EstimatesTable::load(path)?;
        if table.t.is_empty() {
            return Err(BoundError::Empty {
                path: path.to_path_buf(),
            });
        }
        let mut rows = Vec::with_capacity(table.rows.len());
        for (i, row) in table.rows.iter().enumerate() {
            let mut out = Vec::with_capacity(row.len());
            for (j, &v) in row.iter().enumerate() {
                if !v.is_finite() || v < 0.0 {
                    return Err(BoundError::Negative {
                        path: path.to_path_buf(),
                        line: i + 2,
                        column: table.names[j].clone(),
                        value: v,
                    });
                }
                out.push((v > 0.0).then_some(v));
            }
            rows.push(out);
        }
        Ok(Bound {
            source: path.display().to_string(),
            names: table.names,
            t: table.t,
            rows,
        })
    }

    /// The bound of `name` at `t` (the row within [`TIME_TOLERANCE`] of it): Ok(None) where the
    /// parameter is not estimated then; an error if the table has no such column or row.
    pub fn at(&self, name: &str, t: f64) -> Result<Option<f64>, BoundError> {
        let j =
            self.names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| BoundError::MissingColumn {
                    path: self.source.clone(),
                    name: name.to_string(),
                    columns: self.names.join(", "),
                })?;
        let i = self
            .t
            .iter()
            .position(|&r| (r - t).abs() <= TIME_TOLERANCE)
            .ok_or_else(|| BoundError::MissingRow {
                path: self.source.clone(),
                t,
                first: self.t[0],
                last: *self.t.last().expect("a loaded bound has rows"),
            })?;
        Ok(self.rows[i][j])
    }
}

/// THE place where `estimator_core::crb` (issue 10 item 1) is wired in: the Cramer-Rao bound of
/// the output-error model with the initial state unknown, for the parameter values and
/// `[estimator.noise]` of `truth_model` (the scenario's true robot), along `samples` (the
/// noise-free run), at each of `times`. Until the core has it this says so.
pub fn compute_bound(
    truth_model: &ModelFile,
    samples: &[Sample],
    times: &[f64],
) -> Result<Bound, BoundError> {
    let _ = (truth_model, samples, times);
    Err(BoundError::NotInThisBuild)
}
