//! The Cramer-Rao bound a campaign compares the errors with: a `crb.csv` (INTERFACE.md,
//! Extensions: the header of estimates.csv, a row at t holding each parameter's 1-sigma lower
//! bound from the samples up to t, for the parameters estimated in the phase in force at t), or
//! computed in-process once `estimator_core` has the bound ([`compute_bound`]).

use shared_types::{ModelFile, Sample};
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
    #[error("bound file {path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("bound file {path}: line {line}: {message}")]
    Format {
        path: PathBuf,
        line: usize,
        message: String,
    },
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
    #[error("the Cramer-Rao bound of the scenario's true model: {0}")]
    Compute(String),
}

impl Bound {
    /// Reads a crb.csv. A parameter not estimated at a row (another phase) may be written as
    /// 0 (as in sigmas.csv) or left empty.
    pub fn load(path: &Path) -> Result<Bound, BoundError> {
        let text = std::fs::read_to_string(path).map_err(|source| BoundError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let format = |line: usize, message: String| BoundError::Format {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = text.lines().enumerate();
        let header = lines.next().map_or("", |(_, h)| h);
        let mut cols = header.split(',').map(|c| c.trim().to_string());
        if cols.next().as_deref() != Some("t") {
            return Err(format(
                1,
                "the first column must be t (the estimates.csv header)".into(),
            ));
        }
        let names: Vec<String> = cols.collect();
        let (mut t, mut rows) = (Vec::new(), Vec::new());
        for (i, line) in lines {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != names.len() + 1 {
                return Err(format(
                    line_no,
                    format!(
                        "{} fields, the header has {}",
                        fields.len(),
                        names.len() + 1
                    ),
                ));
            }
            let time: f64 = fields[0]
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| format(line_no, format!("t = \"{}\" is not a time", fields[0])))?;
            let mut row = Vec::with_capacity(names.len());
            for (name, field) in names.iter().zip(&fields[1..]) {
                if field.is_empty() {
                    row.push(None);
                    continue;
                }
                let v: f64 = field.parse().map_err(|_| {
                    format(
                        line_no,
                        format!("column {name}: \"{field}\" is not a number"),
                    )
                })?;
                if !v.is_finite() || v < 0.0 {
                    return Err(BoundError::Negative {
                        path: path.to_path_buf(),
                        line: line_no,
                        column: name.clone(),
                        value: v,
                    });
                }
                row.push((v > 0.0).then_some(v));
            }
            t.push(time);
            rows.push(row);
        }
        if t.is_empty() {
            return Err(BoundError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(Bound {
            source: path.display().to_string(),
            names,
            t,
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

/// The coarsest of 1, 0.5, 0.1, 0.05, 0.01 and 0.001 s that every one of `times` lies on (the
/// bound's cost is in its accumulation, not in the rows).
pub fn grid_for(times: &[f64]) -> f64 {
    [1.0, 0.5, 0.1, 0.05, 0.01, 0.001]
        .into_iter()
        .find(|e| {
            times
                .iter()
                .all(|t| ((t / e).round() * e - t).abs() <= TIME_TOLERANCE)
        })
        .unwrap_or(0.001)
}

/// THE place where `estimator_core::crb` (issue 10 item 1) is wired in: the Cramer-Rao bound of
/// the output-error model with the initial state unknown, for the parameter values and
/// `[estimator.noise]` of `truth_model` (the scenario's true robot), along `samples` (the
/// noise-free run), a row every `every` seconds ([`grid_for`] the evaluation times).
pub fn compute_bound(
    truth_model: &ModelFile,
    samples: &[Sample],
    every: f64,
) -> Result<Bound, BoundError> {
    let table = estimator_core::crb::bound(truth_model, samples, every)
        .map_err(|e| BoundError::Compute(e.to_string()))?;
    Ok(Bound {
        source: "computed (estimator_core::crb, the scenario's true model)".to_string(),
        names: table.names,
        t: table.rows.iter().map(|r| r.t).collect(),
        // 0: not estimated in the phase at that row (as in crb.csv)
        rows: table
            .rows
            .iter()
            .map(|r| {
                r.output_error
                    .iter()
                    .map(|&v| (v > 0.0).then_some(v))
                    .collect()
            })
            .collect(),
    })
}
