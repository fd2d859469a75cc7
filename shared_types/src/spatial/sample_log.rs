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
use crate::sample_log::{open_log, read_header, RowReader, SampleLogError};
use std::io::{BufRead, Write};
use std::path::Path;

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
    n_links: usize,
    rows: RowReader<R>,
}

impl SpatialSampleLogReader<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path, n_links: usize) -> Result<Self, SampleLogError> {
        SpatialSampleLogReader::new(open_log(path)?, path, n_links)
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
        let found = read_header(&mut input, path, &names)?;
        if !found.missing.is_empty() {
            let planar = found.got.iter().any(|g| g == "theta");
            return Err(header_err(format!(
                "missing column{} {} (spatial model with {n_links} joints{})",
                if found.missing.len() > 1 { "s" } else { "" },
                found.missing.join(", "),
                if planar {
                    "; this looks like a planar log"
                } else {
                    ""
                }
            )));
        }
        if found.got.contains(&format!("q{}", n_links + 1)) {
            return Err(header_err(format!(
                "log has a column q{} but the model has {n_links} joints",
                n_links + 1
            )));
        }
        Ok(SpatialSampleLogReader {
            n_links,
            rows: RowReader::new(input, path, names, found),
        })
    }

    pub fn n_links(&self) -> usize {
        self.n_links
    }
    pub fn line(&self) -> usize {
        self.rows.line
    }
    pub fn has_gripper(&self) -> bool {
        self.rows.has_gripper()
    }

    fn sample(&mut self) -> Result<SpatialSample, SampleLogError> {
        let mut s = SpatialSample::zeroed(self.n_links);
        let v = &self.rows.values;
        s.t = v[0];
        let (nc, nd) = (s.n_coords(), s.n_dof());
        s.q[..nc].copy_from_slice(&v[1..1 + nc]);
        s.dq[..nd].copy_from_slice(&v[1 + nc..1 + nc + nd]);
        s.ddq[..nd].copy_from_slice(&v[1 + nc + nd..1 + nc + 2 * nd]);
        s.tau[..nd].copy_from_slice(&v[1 + nc + 2 * nd..1 + nc + 3 * nd]);
        let norm = s.q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            let text = format!("{}, {}, {}, {}", s.q[3], s.q[4], s.q[5], s.q[6]);
            return Err(self.rows.value_err(
                "qw, qx, qy, qz",
                &text,
                &format!("not a unit quaternion (norm {norm})"),
            ));
        }
        s.gripper = self.rows.finish_row()?;
        Ok(s)
    }
}

impl<R: BufRead> Iterator for SpatialSampleLogReader<R> {
    type Item = Result<SpatialSample, SampleLogError>;

    fn next(&mut self) -> Option<Self::Item> {
        Some(self.rows.read_row()?.and_then(|()| self.sample()))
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
