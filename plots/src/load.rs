//! Reading a run for the figures: a run directory of `deploy/run` (its `run_record.postcard`,
//! else its `estimates.csv`), a run record file, or offline files (`estimates.csv` with
//! optional `sigmas.csv`, `truth.csv`, `crb.csv` and the sample log for the capture instant).
//! Files are read by their INTERFACE.md formats, columns by name; every error names the file,
//! and where it applies the line and the column.

use crate::run::{ParamSeries, RunData};
use ground_monitor::record::{read_record, RecordError, RunRecord};
use shared_types::estimates_csv::{EstimatesCsvError, EstimatesTable};
use shared_types::messages::estimate_flags;
use std::path::{Path, PathBuf};

/// The record file in a run directory.
pub const RECORD_FILE: &str = "run_record.postcard";

/// A run could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("run record {path}: {source}")]
    Record { path: PathBuf, source: RecordError },
    #[error(transparent)]
    Estimates(#[from] EstimatesCsvError),
    #[error("{path}: line {line}: {message}")]
    Csv {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{path}: no column \"{column}\"")]
    MissingColumn { path: PathBuf, column: String },
    #[error("{path}: line {line}: column {column}: \"{value}\" is not a number")]
    Value {
        path: PathBuf,
        line: u64,
        column: String,
        value: String,
    },
    #[error("{path}: {message}")]
    Mismatch { path: PathBuf, message: String },
    #[error("{path}: no rows to draw")]
    NoRows { path: PathBuf },
    #[error("{path}: neither {RECORD_FILE} nor estimates.csv in this directory")]
    NotARun { path: PathBuf },
}

/// A CSV file in memory, columns found by name.
#[derive(Debug, Clone)]
pub struct CsvTable {
    pub path: PathBuf,
    pub headers: Vec<String>,
    /// Each record with its line number in the file.
    pub rows: Vec<(u64, csv::StringRecord)>,
}

impl CsvTable {
    pub fn load(path: &Path) -> Result<CsvTable, LoadError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_path(path)
            .map_err(|e| csv_error(path, e))?;
        let headers = reader
            .headers()
            .map_err(|e| csv_error(path, e))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for rec in reader.records() {
            let rec = rec.map_err(|e| csv_error(path, e))?;
            let line = rec.position().map_or(0, |p| p.line());
            if rec.iter().all(str::is_empty) {
                continue;
            }
            rows.push((line, rec));
        }
        Ok(CsvTable {
            path: path.to_path_buf(),
            headers,
            rows,
        })
    }

    /// The index of a column, or None.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.headers.iter().position(|h| h == name)
    }

    /// The index of a column that must be there.
    pub fn column(&self, name: &str) -> Result<usize, LoadError> {
        self.find(name).ok_or_else(|| LoadError::MissingColumn {
            path: self.path.clone(),
            column: name.to_string(),
        })
    }

    /// The number in column `col` of row `row` (None for an empty cell).
    pub fn number(&self, row: usize, col: usize) -> Result<Option<f64>, LoadError> {
        let (line, rec) = &self.rows[row];
        let text = rec.get(col).unwrap_or("");
        if text.is_empty() {
            return Ok(None);
        }
        text.parse::<f64>().map(Some).map_err(|_| LoadError::Value {
            path: self.path.clone(),
            line: *line,
            column: self.headers[col].clone(),
            value: text.to_string(),
        })
    }

    /// The text in column `col` of row `row`.
    pub fn text(&self, row: usize, col: usize) -> &str {
        self.rows[row].1.get(col).unwrap_or("")
    }
}

fn csv_error(path: &Path, e: csv::Error) -> LoadError {
    let line = e.position().map_or(0, |p| p.line());
    match e.into_kind() {
        csv::ErrorKind::Io(source) => LoadError::Io {
            path: path.to_path_buf(),
            source,
        },
        kind => LoadError::Csv {
            path: path.to_path_buf(),
            line,
            message: match kind {
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                } => format!("{len} fields, the header has {expected_len}"),
                csv::ErrorKind::Utf8 { err, .. } => format!("not UTF-8: {err}"),
                other => format!("{other:?}"),
            },
        },
    }
}

/// Offline inputs of a run.
#[derive(Debug, Clone, Default)]
pub struct OfflineFiles {
    pub estimates: PathBuf,
    /// INTERFACE.md "Offline outputs": same header and rows as estimates.csv.
    pub sigmas: Option<PathBuf>,
    /// `t,<param>,...` (sensor_sim's truth.csv): the truth at each row's t.
    pub truth: Option<PathBuf>,
    /// INTERFACE.md "Cramer-Rao bound": header of estimates.csv, rows every few seconds,
    /// empty cells for parameters not estimated in the phase at that t.
    pub crb: Option<PathBuf>,
    /// The sample log: the capture is the first row whose `gripper` column is 1.
    pub samples: Option<PathBuf>,
    /// The run's name in titles (default: the estimates file's directory name).
    pub name: Option<String>,
}

fn dir_name(path: &Path) -> String {
    let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    abs.file_name()
        .map_or("run".into(), |n| n.to_string_lossy().into_owned())
}

/// The run name of a file: its directory's name.
fn name_of_file(path: &Path) -> String {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => dir_name(p),
        _ => dir_name(Path::new(".")),
    }
}

/// Reads estimates.csv and the optional files beside it.
pub fn load_files(files: &OfflineFiles) -> Result<RunData, LoadError> {
    let est = EstimatesTable::load(&files.estimates)?;
    if est.t.is_empty() {
        return Err(LoadError::NoRows {
            path: files.estimates.clone(),
        });
    }
    let mut params: Vec<ParamSeries> = est
        .names
        .iter()
        .enumerate()
        .map(|(j, name)| ParamSeries {
            name: name.clone(),
            t: est.t.clone(),
            value: est.rows.iter().map(|r| r[j]).collect(),
            ..ParamSeries::default()
        })
        .collect();
    if let Some(path) = &files.sigmas {
        let sig = EstimatesTable::load(path)?;
        if sig.names != est.names {
            return Err(LoadError::Mismatch {
                path: path.clone(),
                message: format!(
                    "header {:?} differs from {}'s {:?}",
                    sig.names,
                    files.estimates.display(),
                    est.names
                ),
            });
        }
        if sig.t.len() != est.t.len() {
            return Err(LoadError::Mismatch {
                path: path.clone(),
                message: format!(
                    "{} rows, {} has {}",
                    sig.t.len(),
                    files.estimates.display(),
                    est.t.len()
                ),
            });
        }
        if let Some(i) = (0..est.t.len()).find(|&i| (sig.t[i] - est.t[i]).abs() > 1e-9) {
            return Err(LoadError::Mismatch {
                path: path.clone(),
                message: format!(
                    "line {}: t = {}, {} has t = {}",
                    i + 2,
                    sig.t[i],
                    files.estimates.display(),
                    est.t[i]
                ),
            });
        }
        for (j, p) in params.iter_mut().enumerate() {
            p.sigma = Some(sig.rows.iter().map(|r| r[j]).collect());
        }
    }
    if let Some(path) = &files.truth {
        let truth = EstimatesTable::load(path)?;
        for p in params.iter_mut() {
            if let Some(j) = truth.column(&p.name) {
                p.truth = Some(truth_at(&truth, j, &p.t));
            }
        }
    }
    if let Some(path) = &files.crb {
        add_bounds(&mut params, path)?;
    }
    let capture_t = match &files.samples {
        Some(path) => capture_from_samples(path)?,
        None => None,
    };
    Ok(RunData {
        name: files
            .name
            .clone()
            .unwrap_or_else(|| name_of_file(&files.estimates)),
        params,
        capture_t,
        skipped_rows: 0,
    })
}

/// Column `j` of a truth table at each of the times `t` (its last row at or before; NaN
/// before its first row).
fn truth_at(truth: &EstimatesTable, j: usize, t: &[f64]) -> Vec<f64> {
    t.iter()
        .map(|&x| match truth.t.partition_point(|&y| y <= x + 1e-9) {
            0 => f64::NAN,
            i => truth.rows[i - 1][j],
        })
        .collect()
}

/// Adds the bound of every parameter found in crb.csv's header.
fn add_bounds(params: &mut [ParamSeries], path: &Path) -> Result<(), LoadError> {
    let crb = CsvTable::load(path)?;
    let tc = crb.column("t")?;
    for p in params.iter_mut() {
        let Some(j) = crb.find(&p.name) else { continue };
        let mut bound = Vec::new();
        for r in 0..crb.rows.len() {
            let t = crb.number(r, tc)?.ok_or_else(|| LoadError::Value {
                path: path.to_path_buf(),
                line: crb.rows[r].0,
                column: "t".into(),
                value: String::new(),
            })?;
            if let Some(b) = crb.number(r, j)? {
                bound.push((t, b));
            }
        }
        p.bound = bound;
    }
    Ok(())
}

/// The first t at which the sample log's `gripper` column is 1 (None without the column).
pub fn capture_from_samples(path: &Path) -> Result<Option<f64>, LoadError> {
    let s = CsvTable::load(path)?;
    let tc = s.column("t")?;
    let Some(g) = s.find("gripper") else {
        return Ok(None);
    };
    for r in 0..s.rows.len() {
        if s.number(r, g)?.is_some_and(|v| v >= 0.5) {
            return s.number(r, tc);
        }
    }
    Ok(None)
}

/// The series of a run record: values, sigmas and truth per row; rows the estimator flagged
/// not valid are gaps (NaN values, counted); the capture is the row flagged `captured`, else the first
/// post-capture row.
pub fn from_record(rec: &RunRecord, name: String, path: &Path) -> Result<RunData, LoadError> {
    let n = rec
        .rows
        .first()
        .map(|r| r.values.len())
        .ok_or_else(|| LoadError::NoRows {
            path: path.to_path_buf(),
        })?;
    let names: Vec<String> = (0..n)
        .map(|j| rec.names.get(j).cloned().unwrap_or_else(|| format!("p{j}")))
        .collect();
    let mut params: Vec<ParamSeries> = names
        .into_iter()
        .map(|name| ParamSeries {
            name,
            sigma: Some(Vec::new()),
            truth: Some(Vec::new()),
            ..ParamSeries::default()
        })
        .collect();
    let mut skipped = 0;
    let mut capture_t = None;
    let mut last_phase = None;
    for row in &rec.rows {
        if capture_t.is_none()
            && (row.flags & estimate_flags::CAPTURED_NOW != 0
                || (last_phase == Some(0) && row.phase == 1))
        {
            capture_t = Some(row.t);
        }
        last_phase = Some(row.phase);
        // a row flagged not valid is a gap: its time is kept, its values are not drawn
        let valid = row.flags & estimate_flags::NOT_VALID == 0 && row.values.len() == n;
        if !valid {
            skipped += 1;
        }
        for (j, p) in params.iter_mut().enumerate() {
            p.t.push(row.t);
            p.value.push(if valid { row.values[j] } else { f64::NAN });
            let s = match row.sigmas.get(j) {
                Some(&s) if valid => s,
                _ => f64::NAN,
            };
            p.sigma.as_mut().expect("set above").push(s);
            let tr = row
                .truth
                .as_ref()
                .and_then(|t| t.get(j).copied())
                .unwrap_or(f64::NAN);
            p.truth.as_mut().expect("set above").push(tr);
        }
    }
    if params.first().is_none_or(|p| p.t.is_empty()) {
        return Err(LoadError::NoRows {
            path: path.to_path_buf(),
        });
    }
    for p in params.iter_mut() {
        if p.truth
            .as_ref()
            .is_some_and(|t| t.iter().all(|v| v.is_nan()))
        {
            p.truth = None;
        }
    }
    let capture_t = capture_t.or(rec.totals.as_ref().and_then(|t| t.capture_t));
    Ok(RunData {
        name,
        params,
        capture_t,
        skipped_rows: skipped,
    })
}

/// Reads a run record file.
pub fn load_record(path: &Path) -> Result<RunData, LoadError> {
    let file = std::fs::File::open(path).map_err(|source| LoadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let rec = read_record(std::io::BufReader::new(file)).map_err(|source| LoadError::Record {
        path: path.to_path_buf(),
        source,
    })?;
    let name = if path.file_name().is_some_and(|n| n == RECORD_FILE) {
        name_of_file(path)
    } else {
        path.file_stem()
            .map_or("run".into(), |s| s.to_string_lossy().into_owned())
    };
    from_record(&rec, name, path)
}

/// Reads a run directory (its record, else its estimates.csv and the files beside it: sigmas.csv,
/// truth.csv, samples.csv), or a run record file. A crb.csv in the directory adds the bound.
pub fn load_run(path: &Path) -> Result<RunData, LoadError> {
    if !path.is_dir() {
        return load_record(path);
    }
    let in_dir = |f: &str| Some(path.join(f)).filter(|p| p.is_file());
    let mut run = if let Some(record) = in_dir(RECORD_FILE) {
        let mut run = load_record(&record)?;
        run.name = dir_name(path);
        // a record has truth only when the simulator sent it: truth.csv may have it
        if let Some(truth) = in_dir("truth.csv") {
            if run.params.iter().any(|p| p.truth.is_none()) {
                let t = EstimatesTable::load(&truth)?;
                for p in run.params.iter_mut().filter(|p| p.truth.is_none()) {
                    if let Some(j) = t.column(&p.name) {
                        p.truth = Some(truth_at(&t, j, &p.t));
                    }
                }
            }
        }
        run
    } else if let Some(estimates) = in_dir("estimates.csv") {
        load_files(&OfflineFiles {
            estimates,
            sigmas: in_dir("sigmas.csv"),
            truth: in_dir("truth.csv"),
            crb: None,
            samples: in_dir("samples.csv"),
            name: Some(dir_name(path)),
        })?
    } else {
        return Err(LoadError::NotARun {
            path: path.to_path_buf(),
        });
    };
    if let Some(crb) = in_dir("crb.csv") {
        add_bounds(&mut run.params, &crb)?;
    }
    Ok(run)
}
