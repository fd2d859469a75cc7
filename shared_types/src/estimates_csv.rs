//! The estimates CSV (INTERFACE.md "Offline estimation"): header `t,<param>,...` in reported
//! order, one row per sample, numbers in shortest round-trip form.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// Writes estimate rows.
pub struct EstimatesCsvWriter<W: Write> {
    out: W,
    n: usize,
}

impl<W: Write> EstimatesCsvWriter<W> {
    /// `names` are the reported parameter names (`base.mass`, ...).
    pub fn new<S: AsRef<str>>(mut out: W, names: &[S]) -> std::io::Result<Self> {
        write!(out, "t")?;
        for n in names {
            write!(out, ",{}", n.as_ref())?;
        }
        writeln!(out)?;
        Ok(EstimatesCsvWriter {
            out,
            n: names.len(),
        })
    }

    pub fn write(&mut self, t: f64, values: &[f64]) -> std::io::Result<()> {
        debug_assert_eq!(values.len(), self.n);
        write!(self.out, "{t}")?;
        for v in values {
            write!(self.out, ",{v}")?;
        }
        writeln!(self.out)
    }

    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A whole estimates CSV in memory (for evaluation and tests).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatesTable {
    pub names: Vec<String>,
    pub t: Vec<f64>,
    /// rows[i][j]: parameter j after sample i
    pub rows: Vec<Vec<f64>>,
}

#[derive(Debug, thiserror::Error)]
pub enum EstimatesCsvError {
    #[error("estimates file {path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("estimates file {path}: line {line}: {message}")]
    Format {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

impl EstimatesTable {
    pub fn load(path: &Path) -> Result<EstimatesTable, EstimatesCsvError> {
        let file = std::fs::File::open(path).map_err(|source| EstimatesCsvError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let format = |line: usize, message: String| EstimatesCsvError::Format {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = std::io::BufReader::new(file).lines();
        let header = match lines.next() {
            Some(Ok(h)) => h,
            Some(Err(source)) => {
                return Err(EstimatesCsvError::Read {
                    path: path.to_path_buf(),
                    source,
                })
            }
            None => return Err(format(1, "empty file".into())),
        };
        let mut cols = header.split(',').map(|s| s.trim().to_string());
        if cols.next().as_deref() != Some("t") {
            return Err(format(1, "first column must be t".into()));
        }
        let names: Vec<String> = cols.collect();
        let mut table = EstimatesTable {
            names,
            t: Vec::new(),
            rows: Vec::new(),
        };
        for (i, line) in lines.enumerate() {
            let line_no = i + 2;
            let line = line.map_err(|source| EstimatesCsvError::Read {
                path: path.to_path_buf(),
                source,
            })?;
            if line.trim().is_empty() {
                continue;
            }
            let mut values = Vec::with_capacity(table.names.len() + 1);
            for (j, field) in line.split(',').enumerate() {
                let column = match j {
                    0 => "t",
                    _ => table.names.get(j - 1).map_or("(beyond the header)", |n| n),
                };
                let v: f64 = field.trim().parse().map_err(|_| {
                    format(
                        line_no,
                        format!("column {column}: \"{field}\" is not a number"),
                    )
                })?;
                values.push(v);
            }
            if values.len() != table.names.len() + 1 {
                return Err(format(
                    line_no,
                    format!(
                        "{} fields, header has {}",
                        values.len(),
                        table.names.len() + 1
                    ),
                ));
            }
            table.t.push(values[0]);
            table.rows.push(values[1..].to_vec());
        }
        Ok(table)
    }

    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}
