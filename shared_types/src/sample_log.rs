//! The sample log (INTERFACE.md): one CSV row per sample with the generalized coordinates,
//! rates, accelerations and forces at that instant, columns found by name.

use crate::limits::{BASE_DOF, MAX_DOF, MAX_LINKS};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// Largest accepted magnitude of any logged value: beyond it a unit or encoding error is
/// certain and the estimator would be fed nonsense.
pub const MAX_ABS_SAMPLE_VALUE: f64 = 1.0e9;

/// One measurement instant: `q = [x, y, theta, q1..qn]` and its derivatives, the generalized
/// forces `[fx, fy, torque_base, tau1..taun]`, and the gripper state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub n_links: usize,
    pub q: [f64; MAX_DOF],
    pub dq: [f64; MAX_DOF],
    pub ddq: [f64; MAX_DOF],
    pub tau: [f64; MAX_DOF],
    /// true once the gripper is closed (captured)
    pub gripper: bool,
}

impl Sample {
    pub const fn zeroed(n_links: usize) -> Sample {
        Sample {
            t: 0.0,
            n_links,
            q: [0.0; MAX_DOF],
            dq: [0.0; MAX_DOF],
            ddq: [0.0; MAX_DOF],
            tau: [0.0; MAX_DOF],
            gripper: false,
        }
    }
    pub const fn n_dof(&self) -> usize {
        BASE_DOF + self.n_links
    }
}

/// Which quantity a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    Position,
    Rate,
    Acceleration,
    Force,
}

impl Quantity {
    pub const ALL: [Quantity; 4] = [
        Quantity::Position,
        Quantity::Rate,
        Quantity::Acceleration,
        Quantity::Force,
    ];
}

/// The header name of generalized coordinate `dof` for a quantity (`x`, `dq2`, `ddtheta`, `tau1`).
pub fn column_name(quantity: Quantity, dof: usize) -> String {
    ColumnName(quantity, dof).to_string()
}

/// The column name of `quantity` of generalized coordinate `dof`, displayed without allocating
/// (error messages on the flight loop's tick path format it into fixed buffers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColumnName(pub Quantity, pub usize);

impl std::fmt::Display for ColumnName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        const BASE: [[&str; 3]; 4] = [
            ["x", "y", "theta"],
            ["dx", "dy", "dtheta"],
            ["ddx", "ddy", "ddtheta"],
            ["fx", "fy", "torque_base"],
        ];
        let (qi, dof) = (self.0 as usize, self.1);
        if dof < BASE_DOF {
            f.write_str(BASE[qi][dof])
        } else {
            let prefix = ["q", "dq", "ddq", "tau"][qi];
            write!(f, "{prefix}{}", dof - BASE_DOF + 1)
        }
    }
}

/// Header of a log for `n_links` links, in the INTERFACE.md order (without `gripper`).
pub fn header(n_links: usize) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    for qty in Quantity::ALL {
        for dof in 0..BASE_DOF + n_links {
            h.push(column_name(qty, dof));
        }
    }
    h
}

/// Failure reading a sample log; names the file, line, column and value.
#[derive(Debug, thiserror::Error)]
pub enum SampleLogError {
    #[error("sample log {path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("sample log {path}: header: {message}")]
    Header { path: PathBuf, message: String },
    #[error("sample log {path}: line {line}: {message}")]
    Row {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("sample log {path}: line {line}, column {column}: value \"{value}\": {message}")]
    Value {
        path: PathBuf,
        line: usize,
        column: String,
        value: String,
        message: String,
    },
}

/// Streaming reader: one [`Sample`] per row, no allocation per row beyond the line buffer.
pub struct SampleLogReader<R: BufRead> {
    n_links: usize,
    rows: RowReader<R>,
}

impl SampleLogReader<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path, n_links: usize) -> Result<Self, SampleLogError> {
        SampleLogReader::new(open_log(path)?, path, n_links)
    }
}

impl<R: BufRead> SampleLogReader<R> {
    /// Reads the header and maps the columns for a robot of `n_links` links.
    pub fn new(mut input: R, path: &Path, n_links: usize) -> Result<Self, SampleLogError> {
        let header_err = |message: String| SampleLogError::Header {
            path: path.to_path_buf(),
            message,
        };
        if n_links == 0 || n_links > MAX_LINKS {
            return Err(header_err(format!(
                "model has {n_links} links; 1 to {MAX_LINKS} are supported"
            )));
        }
        let names = header(n_links);
        let found = read_header(&mut input, path, &names)?;
        if !found.missing.is_empty() {
            return Err(header_err(format!(
                "missing column{} {} (model has {n_links} links)",
                if found.missing.len() > 1 { "s" } else { "" },
                found.missing.join(", ")
            )));
        }
        let extra_link = column_name(Quantity::Position, BASE_DOF + n_links);
        if found.got.contains(&extra_link) {
            let most = (1..=64)
                .rev()
                .find(|k| found.got.contains(&format!("q{k}")))
                .unwrap_or(n_links);
            return Err(header_err(format!(
                "log has joint columns up to q{most} but the model has {n_links} links"
            )));
        }
        Ok(SampleLogReader {
            n_links,
            rows: RowReader::new(input, path, names, found),
        })
    }

    pub fn n_links(&self) -> usize {
        self.n_links
    }

    /// Line number (1-based) of the row read last.
    pub fn line(&self) -> usize {
        self.rows.line
    }

    /// Whether the log has a `gripper` column.
    pub fn has_gripper(&self) -> bool {
        self.rows.gripper.is_some()
    }

    fn sample(&mut self) -> Result<Sample, SampleLogError> {
        let mut s = Sample::zeroed(self.n_links);
        let n_dof = s.n_dof();
        let v = &self.rows.values;
        s.t = v[0];
        s.q[..n_dof].copy_from_slice(&v[1..1 + n_dof]);
        s.dq[..n_dof].copy_from_slice(&v[1 + n_dof..1 + 2 * n_dof]);
        s.ddq[..n_dof].copy_from_slice(&v[1 + 2 * n_dof..1 + 3 * n_dof]);
        s.tau[..n_dof].copy_from_slice(&v[1 + 3 * n_dof..1 + 4 * n_dof]);
        s.gripper = self.rows.finish_row()?;
        Ok(s)
    }
}

impl<R: BufRead> Iterator for SampleLogReader<R> {
    type Item = Result<Sample, SampleLogError>;

    fn next(&mut self) -> Option<Self::Item> {
        Some(self.rows.read_row()?.and_then(|()| self.sample()))
    }
}

/// Writes a sample log; numbers in shortest round-trip form.
pub struct SampleLogWriter<W: Write> {
    out: W,
    n_links: usize,
    with_gripper: bool,
}

impl<W: Write> SampleLogWriter<W> {
    pub fn new(mut out: W, n_links: usize, with_gripper: bool) -> std::io::Result<Self> {
        let mut h = header(n_links).join(",");
        if with_gripper {
            h.push_str(",gripper");
        }
        writeln!(out, "{h}")?;
        Ok(SampleLogWriter {
            out,
            n_links,
            with_gripper,
        })
    }

    pub fn write(&mut self, s: &Sample) -> std::io::Result<()> {
        debug_assert_eq!(s.n_links, self.n_links);
        write!(self.out, "{}", s.t)?;
        let n = BASE_DOF + self.n_links;
        for v in [&s.q, &s.dq, &s.ddq, &s.tau] {
            for x in &v[..n] {
                write!(self.out, ",{x}")?;
            }
        }
        if self.with_gripper {
            write!(self.out, ",{}", u8::from(s.gripper))?;
        }
        writeln!(self.out)
    }

    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Opens a log file for reading; an error names the file.
pub(crate) fn open_log(path: &Path) -> Result<std::io::BufReader<std::fs::File>, SampleLogError> {
    let file = std::fs::File::open(path).map_err(|source| SampleLogError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(std::io::BufReader::new(file))
}

/// The rows of a log whose header matched (planar and spatial alike): each row is split, its
/// needed columns parsed in the needed order (finite, at most [`MAX_ABS_SAMPLE_VALUE`]) into
/// `values`, reusing every buffer (no allocation per row once they have the capacity), and
/// [`RowReader::finish_row`] checks what every row must satisfy: the gripper's value and a
/// time that increases.
pub(crate) struct RowReader<R: BufRead> {
    path: PathBuf,
    input: R,
    n_columns: usize,
    /// file column of each needed name
    columns: Vec<usize>,
    names: Vec<String>,
    gripper: Option<usize>,
    /// 1-based number of the line read last
    pub line: usize,
    buf: String,
    fields: Vec<usize>,
    /// the last row's values, in the needed names' order (`t` first)
    pub values: Vec<f64>,
    last_t: Option<f64>,
}

impl<R: BufRead> RowReader<R> {
    /// The rows after a header that has every name of `names` (`t` first).
    pub fn new(input: R, path: &Path, names: Vec<String>, found: HeaderMatch) -> RowReader<R> {
        debug_assert!(found.missing.is_empty());
        RowReader {
            path: path.to_path_buf(),
            input,
            n_columns: found.got.len(),
            gripper: found.got.iter().position(|g| *g == "gripper"),
            fields: Vec::with_capacity(found.got.len() + 1),
            values: vec![0.0; names.len()],
            columns: found.columns,
            names,
            line: 1,
            buf: String::new(),
            last_t: None,
        }
    }

    /// Whether the log has a `gripper` column.
    pub fn has_gripper(&self) -> bool {
        self.gripper.is_some()
    }

    /// The error of a value in the row read last.
    pub fn value_err(&self, column: &str, value: &str, message: &str) -> SampleLogError {
        SampleLogError::Value {
            path: self.path.clone(),
            line: self.line,
            column: column.to_string(),
            value: value.to_string(),
            message: message.to_string(),
        }
    }

    /// Reads the next non-blank row into `values`: None at the end of the file.
    pub fn read_row(&mut self) -> Option<Result<(), SampleLogError>> {
        loop {
            self.buf.clear();
            self.line += 1;
            match self.input.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) if self.buf.trim().is_empty() => continue,
                Ok(_) => return Some(self.parse_row()),
                Err(source) => {
                    return Some(Err(SampleLogError::Read {
                        path: self.path.clone(),
                        source,
                    }))
                }
            }
        }
    }

    fn parse_row(&mut self) -> Result<(), SampleLogError> {
        let line = self.buf.trim_end_matches(['\n', '\r']);
        split_fields(
            line,
            &mut self.fields,
            self.n_columns,
            &self.path,
            self.line,
        )?;
        for k in 0..self.names.len() {
            let text = field_of(line, &self.fields, self.columns[k]);
            let v: f64 = text
                .parse()
                .map_err(|_| self.value_err(&self.names[k], text, "not a number"))?;
            if !v.is_finite() {
                return Err(self.value_err(&self.names[k], text, "must be finite"));
            }
            if v.abs() > MAX_ABS_SAMPLE_VALUE {
                return Err(self.value_err(
                    &self.names[k],
                    text,
                    "implausibly large (|value| > 1e9)",
                ));
            }
            self.values[k] = v;
        }
        Ok(())
    }

    /// The row's gripper state (open without the column; "0" / "0.0" open, "1" / "1.0"
    /// closed) once its time is checked to increase; call after the kind's own checks.
    pub fn finish_row(&mut self) -> Result<bool, SampleLogError> {
        let line = self.buf.trim_end_matches(['\n', '\r']);
        let closed = match self.gripper {
            None => false,
            Some(g) => match field_of(line, &self.fields, g) {
                "0" | "0.0" => false,
                "1" | "1.0" => true,
                text => return Err(self.value_err("gripper", text, "must be 0 or 1")),
            },
        };
        let t = self.values[0];
        if let Some(last) = self.last_t {
            if t <= last {
                let text = field_of(line, &self.fields, self.columns[0]);
                return Err(self.value_err(
                    "t",
                    text,
                    &format!("time must increase (previous row t = {last})"),
                ));
            }
        }
        self.last_t = Some(t);
        Ok(closed)
    }
}

/// A log's header row matched against the columns a model needs.
#[derive(Debug)]
pub(crate) struct HeaderMatch {
    /// the header's column names, in file order
    pub got: Vec<String>,
    /// for each needed name, its column in the file (those found, in the needed order)
    pub columns: Vec<usize>,
    /// the needed names the header lacks
    pub missing: Vec<String>,
}

/// Reads the header row of the log at `path` (line 1) and finds the columns `names`: an empty
/// file or a duplicate column is an error naming the file; missing columns are returned, for
/// the caller's message (planar and spatial logs word it for their robot).
pub(crate) fn read_header<R: BufRead>(
    input: &mut R,
    path: &Path,
    names: &[String],
) -> Result<HeaderMatch, SampleLogError> {
    let header_err = |message: String| SampleLogError::Header {
        path: path.to_path_buf(),
        message,
    };
    let mut first = String::new();
    input
        .read_line(&mut first)
        .map_err(|source| SampleLogError::Read {
            path: path.to_path_buf(),
            source,
        })?;
    if first.trim().is_empty() {
        return Err(header_err("file is empty: no header row".into()));
    }
    let got: Vec<String> = first
        .trim_end_matches(['\n', '\r'])
        .split(',')
        .map(|name| name.trim().to_string())
        .collect();
    for (i, name) in got.iter().enumerate() {
        if got[..i].contains(name) {
            return Err(header_err(format!("duplicate column \"{name}\"")));
        }
    }
    let mut columns = Vec::with_capacity(names.len());
    let mut missing = Vec::new();
    for name in names {
        match got.iter().position(|g| g == name) {
            Some(i) => columns.push(i),
            None => missing.push(name.clone()),
        }
    }
    Ok(HeaderMatch {
        got,
        columns,
        missing,
    })
}

/// Splits a CSV row into field start offsets (`fields`, reused: no allocation once it has the
/// capacity) and checks the count against the header's; shared by the planar and spatial readers.
fn split_fields(
    line: &str,
    fields: &mut Vec<usize>,
    n_columns: usize,
    path: &Path,
    line_no: usize,
) -> Result<(), SampleLogError> {
    fields.clear();
    fields.push(0);
    for (i, c) in line.char_indices() {
        if c == ',' {
            fields.push(i + 1);
        }
    }
    if fields.len() != n_columns {
        return Err(SampleLogError::Row {
            path: path.to_path_buf(),
            line: line_no,
            message: format!("{} fields, but the header has {n_columns}", fields.len()),
        });
    }
    Ok(())
}

/// Field `i` of a row split by [`split_fields`], trimmed.
fn field_of<'a>(line: &'a str, fields: &[usize], i: usize) -> &'a str {
    let start = fields[i];
    let end = fields.get(i + 1).map_or(line.len(), |e| e - 1);
    line[start..end].trim()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n_links: usize, t: f64) -> Sample {
        let mut s = Sample::zeroed(n_links);
        s.t = t;
        for i in 0..s.n_dof() {
            s.q[i] = 0.1 * i as f64 + t;
            s.dq[i] = -1.0 / 3.0 * i as f64;
            s.ddq[i] = 1e-7 * i as f64;
            s.tau[i] = if i == 3 { 0.5 } else { 0.0 };
        }
        s.gripper = t > 0.015;
        s
    }

    fn read(text: &str, n_links: usize) -> Result<Vec<Sample>, SampleLogError> {
        SampleLogReader::new(text.as_bytes(), Path::new("s.csv"), n_links)?.collect()
    }

    #[test]
    fn write_then_read_is_bit_exact() {
        let mut w = SampleLogWriter::new(Vec::new(), 3, true).unwrap();
        let samples: Vec<_> = (0..3).map(|i| sample(3, i as f64 * 0.01)).collect();
        for s in &samples {
            w.write(s).unwrap();
        }
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        assert!(text.starts_with("t,x,y,theta,q1,q2,q3,dx,"));
        assert_eq!(read(&text, 3).unwrap(), samples);
    }

    #[test]
    fn columns_are_found_by_name_in_any_order() {
        let names = header(1);
        let mut shuffled: Vec<_> = names.iter().rev().cloned().collect();
        shuffled.insert(2, "extra".into());
        let row: Vec<String> = shuffled
            .iter()
            .map(|n| match n.as_str() {
                "t" => "0.5".into(),
                "tau1" => "0.25".into(),
                "extra" => "zzz".into(),
                _ => "0".into(),
            })
            .collect();
        let text = format!(" {} \n{}\n\n", shuffled.join(" , "), row.join(","));
        let s = read(&text, 1).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].t, 0.5);
        assert_eq!(s[0].tau[3], 0.25);
        assert!(!s[0].gripper);
    }

    fn log_with(n_links: usize, edit: impl Fn(&mut Vec<String>, &mut Vec<String>)) -> String {
        let mut h = header(n_links);
        let mut r: Vec<String> = h.iter().map(|_| "0".to_string()).collect();
        edit(&mut h, &mut r);
        format!("{}\n{}\n", h.join(","), r.join(","))
    }

    #[test]
    fn bad_input_names_file_line_column_and_value() {
        let e = read(&log_with(2, |_, r| r[5] = "NaN".into()), 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.csv")
                && e.contains("line 2")
                && e.contains("column q2")
                && e.contains("\"NaN\""),
            "{e}"
        );
        let e = read(&log_with(2, |_, r| r[1] = "1.0.0".into()), 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("column x") && e.contains("not a number"), "{e}");
        let e = read(&log_with(2, |_, r| r[1] = "1e300".into()), 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("implausibly large"), "{e}");
        let e = read(&log_with(2, |h, _| h[3] = "x".into()), 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("duplicate column \"x\""), "{e}");
        let e = read(
            &log_with(2, |h, r| {
                h.remove(4);
                r.remove(4);
            }),
            2,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("missing column q1"), "{e}");
        let e = read(&log_with(3, |_, _| {}), 2).unwrap_err().to_string();
        assert!(e.contains("up to q3 but the model has 2 links"), "{e}");
        let e = read(
            &log_with(2, |_, r| {
                r.pop();
            }),
            2,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("line 2") && e.contains("fields"), "{e}");
        let e = read(
            &log_with(2, |h, r| {
                h.push("gripper".into());
                r.push("2".into());
            }),
            2,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("column gripper") && e.contains("0 or 1"), "{e}");
        let two = log_with(1, |_, _| {}) + &"0,".repeat(header(1).len() - 1) + "0\n";
        let e = read(&two, 1).unwrap_err().to_string();
        assert!(
            e.contains("line 3") && e.contains("time must increase"),
            "{e}"
        );
        let e = read("", 1).unwrap_err().to_string();
        assert!(e.contains("no header"), "{e}");
    }
}
