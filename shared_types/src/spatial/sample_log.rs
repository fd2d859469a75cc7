//! The spatial sample log (INTERFACE.md Extensions): `t, x, y, z, qw, qx, qy, qz, q1..qn,
//! vx, vy, vz, wx, wy, wz, dq1..dqn, ax, ay, az, dwx, dwy, dwz, ddq1..ddqn, fx, fy, fz, mx, my,
//! mz, tau1..taun` and optional `gripper`; columns found by name. The quaternion's sign is not
//! fixed (a log may flip it); it must be of unit norm to [`QUATERNION_NORM_TOLERANCE`] and is
//! passed on as written (the kinematics normalise it), so a sample read back from a log is
//! bit-identical to the one written, and the flight process, which takes the published samples,
//! sees what `estimator offline` reads from the log.

use super::{
    SPATIAL_BASE_COORDS, SPATIAL_BASE_DOF, SPATIAL_MAX_COORDS, SPATIAL_MAX_DOF, SPATIAL_MAX_LINKS,
};
use crate::sample_log::{
    field_of, gripper_value, next_row, read_header, split_fields, HeaderMatch, SampleLogError,
    MAX_ABS_SAMPLE_VALUE,
};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// A logged quaternion further than this from unit norm is refused (not a rotation).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1.0e-6;

/// One measurement instant of a spatial robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialSample {
    pub t: f64,
    pub n_links: usize,
    /// `[x, y, z, qw, qx, qy, qz, q1..qn]`
    pub q: [f64; SPATIAL_MAX_COORDS],
    /// rates `[vx, vy, vz, wx, wy, wz, dq1..dqn]` (v inertial, w in base axes)
    pub dq: [f64; SPATIAL_MAX_DOF],
    /// their time derivatives `[ax, ay, az, dwx, dwy, dwz, ddq1..ddqn]`
    pub ddq: [f64; SPATIAL_MAX_DOF],
    /// `[fx, fy, fz, mx, my, mz, tau1..taun]` (f inertial at the base origin, m in base axes
    /// about the base origin)
    pub tau: [f64; SPATIAL_MAX_DOF],
    pub gripper: bool,
}

impl SpatialSample {
    /// At rest at the origin, identity attitude.
    pub const fn zeroed(n_links: usize) -> SpatialSample {
        let mut q = [0.0; SPATIAL_MAX_COORDS];
        q[3] = 1.0;
        SpatialSample {
            t: 0.0,
            n_links,
            q,
            dq: [0.0; SPATIAL_MAX_DOF],
            ddq: [0.0; SPATIAL_MAX_DOF],
            tau: [0.0; SPATIAL_MAX_DOF],
            gripper: false,
        }
    }
    pub const fn n_dof(&self) -> usize {
        SPATIAL_BASE_DOF + self.n_links
    }
    pub const fn n_coords(&self) -> usize {
        SPATIAL_BASE_COORDS + self.n_links
    }
}

const COORDS: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];
const RATES: [&str; 6] = ["vx", "vy", "vz", "wx", "wy", "wz"];
const ACCELS: [&str; 6] = ["ax", "ay", "az", "dwx", "dwy", "dwz"];
const FORCES: [&str; 6] = ["fx", "fy", "fz", "mx", "my", "mz"];

/// The header of a spatial log for `n_links` joints (without `gripper`).
pub fn spatial_header(n_links: usize) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    h.extend(COORDS.iter().map(|s| s.to_string()));
    h.extend((1..=n_links).map(|k| format!("q{k}")));
    for (base, prefix) in [(&RATES, "dq"), (&ACCELS, "ddq"), (&FORCES, "tau")] {
        h.extend(base.iter().map(|s| s.to_string()));
        h.extend((1..=n_links).map(|k| format!("{prefix}{k}")));
    }
    h
}

/// Streaming reader of a spatial log: one [`SpatialSample`] per row.
pub struct SpatialSampleLogReader<R: BufRead> {
    path: PathBuf,
    input: R,
    n_links: usize,
    n_columns: usize,
    columns: Vec<usize>,
    names: Vec<String>,
    gripper: Option<usize>,
    line: usize,
    buf: String,
    fields: Vec<usize>,
    values: Vec<f64>,
    last_t: Option<f64>,
}

impl SpatialSampleLogReader<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path, n_links: usize) -> Result<Self, SampleLogError> {
        let file = std::fs::File::open(path).map_err(|source| SampleLogError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        SpatialSampleLogReader::new(std::io::BufReader::new(file), path, n_links)
    }
}

impl<R: BufRead> SpatialSampleLogReader<R> {
    pub fn new(mut input: R, path: &Path, n_links: usize) -> Result<Self, SampleLogError> {
        let header_err = |message: String| SampleLogError::Header {
            path: path.to_path_buf(),
            message,
        };
        if n_links == 0 || n_links > SPATIAL_MAX_LINKS {
            return Err(header_err(format!(
                "model has {n_links} joints; 1 to {SPATIAL_MAX_LINKS} are supported"
            )));
        }
        let names = spatial_header(n_links);
        let HeaderMatch {
            got,
            columns,
            missing,
        } = read_header(&mut input, path, &names)?;
        if !missing.is_empty() {
            let planar = got.iter().any(|g| g == "theta");
            return Err(header_err(format!(
                "missing column{} {} (spatial model with {n_links} joints{})",
                if missing.len() > 1 { "s" } else { "" },
                missing.join(", "),
                if planar {
                    "; this looks like a planar log"
                } else {
                    ""
                }
            )));
        }
        if got.contains(&format!("q{}", n_links + 1)) {
            return Err(header_err(format!(
                "log has a column q{} but the model has {n_links} joints",
                n_links + 1
            )));
        }
        let gripper = got.iter().position(|g| *g == "gripper");
        Ok(SpatialSampleLogReader {
            path: path.to_path_buf(),
            input,
            n_links,
            n_columns: got.len(),
            values: vec![0.0; names.len()],
            columns,
            names,
            gripper,
            line: 1,
            buf: String::new(),
            fields: Vec::with_capacity(got.len() + 1),
            last_t: None,
        })
    }

    pub fn n_links(&self) -> usize {
        self.n_links
    }
    pub fn line(&self) -> usize {
        self.line
    }
    pub fn has_gripper(&self) -> bool {
        self.gripper.is_some()
    }

    fn value_err(&self, column: &str, value: &str, message: &str) -> SampleLogError {
        SampleLogError::Value {
            path: self.path.clone(),
            line: self.line,
            column: column.to_string(),
            value: value.to_string(),
            message: message.to_string(),
        }
    }

    fn parse_row(&mut self) -> Result<SpatialSample, SampleLogError> {
        let line = self.buf.trim_end_matches(['\n', '\r']);
        split_fields(
            line,
            &mut self.fields,
            self.n_columns,
            &self.path,
            self.line,
        )?;
        let field = |i: usize| field_of(line, &self.fields, i);
        for k in 0..self.names.len() {
            let text = field(self.columns[k]);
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
        let mut s = SpatialSample::zeroed(self.n_links);
        s.t = self.values[0];
        let (nc, nd) = (s.n_coords(), s.n_dof());
        s.q[..nc].copy_from_slice(&self.values[1..1 + nc]);
        s.dq[..nd].copy_from_slice(&self.values[1 + nc..1 + nc + nd]);
        s.ddq[..nd].copy_from_slice(&self.values[1 + nc + nd..1 + nc + 2 * nd]);
        s.tau[..nd].copy_from_slice(&self.values[1 + nc + 2 * nd..1 + nc + 3 * nd]);
        let norm = s.q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            let text = format!("{}, {}, {}, {}", s.q[3], s.q[4], s.q[5], s.q[6]);
            return Err(self.value_err(
                "qw, qx, qy, qz",
                &text,
                &format!("not a unit quaternion (norm {norm})"),
            ));
        }
        if let Some(g) = self.gripper {
            let text = field(g);
            s.gripper = match gripper_value(text) {
                Some(closed) => closed,
                None => return Err(self.value_err("gripper", text, "must be 0 or 1")),
            };
        }
        if let Some(last) = self.last_t {
            if s.t <= last {
                let text = field(self.columns[0]).to_string();
                return Err(self.value_err(
                    "t",
                    &text,
                    &format!("time must increase (previous row t = {last})"),
                ));
            }
        }
        self.last_t = Some(s.t);
        Ok(s)
    }
}

impl<R: BufRead> Iterator for SpatialSampleLogReader<R> {
    type Item = Result<SpatialSample, SampleLogError>;

    fn next(&mut self) -> Option<Self::Item> {
        Some(
            match next_row(&mut self.input, &mut self.buf, &mut self.line, &self.path)? {
                Ok(()) => self.parse_row(),
                Err(e) => Err(e),
            },
        )
    }
}

/// Writes a spatial sample log; numbers in shortest round-trip form.
pub struct SpatialSampleLogWriter<W: Write> {
    out: W,
    n_links: usize,
    with_gripper: bool,
}

impl<W: Write> SpatialSampleLogWriter<W> {
    pub fn new(mut out: W, n_links: usize, with_gripper: bool) -> std::io::Result<Self> {
        let mut h = spatial_header(n_links).join(",");
        if with_gripper {
            h.push_str(",gripper");
        }
        writeln!(out, "{h}")?;
        Ok(SpatialSampleLogWriter {
            out,
            n_links,
            with_gripper,
        })
    }

    pub fn write(&mut self, s: &SpatialSample) -> std::io::Result<()> {
        debug_assert_eq!(s.n_links, self.n_links);
        write!(self.out, "{}", s.t)?;
        for x in &s.q[..s.n_coords()] {
            write!(self.out, ",{x}")?;
        }
        for v in [&s.dq, &s.ddq, &s.tau] {
            for x in &v[..s.n_dof()] {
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
