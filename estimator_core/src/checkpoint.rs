//! Checkpoints of the estimator state, so a restarted estimator process resumes where it
//! stopped: postcard bytes, serialized into a buffer sized once (no allocation per checkpoint),
//! written atomically (write to a temporary file, `fdatasync`, rename, then `fsync` of the
//! directory so the rename itself survives a power loss).
//!
//! Layout (version 5 on): the postcard payload, then the CRC-32 (IEEE, little-endian) of the
//! payload. The payload starts with the version, the robot kind (version 7 on: a planar
//! [`Estimator`]'s or a spatial one's, `crate::spatial::checkpoint`) and the model
//! fingerprint. Loading checks, in order: the length, the CRC (a flipped bit anywhere is
//! refused), the version, the robot kind, the model fingerprint, that nothing follows the
//! payload, the sizes against the model, every float finite, D > 0 (the U-D factors of P) and
//! the residual weight >= 0. The
//! CRC comes from `crc32fast` (a small, widely used crate, already in the tree through the
//! image encoder; allocation-free) rather than a hand-written table: one less thing to test.
//!
//! A checkpoint is bound to its model by a fingerprint of the model's canonical TOML: a
//! checkpoint is never restored into an estimator of a different robot or configuration.

use crate::phases::{Estimator, Phase};
use crate::state::EstimatorState;
use serde::ser::{SerializeSeq, Serializer};
use serde::{Deserialize, Serialize};
use shared_types::{ModelFile, MAX_PARAMS};
use std::path::Path;

/// Bump when the checkpoint layout changes (7: the robot kind after the version; spatial
/// checkpoints).
pub const CHECKPOINT_VERSION: u32 = 7;
/// A buffer this large holds the checkpoint of the largest robot (U: 18 x 18, prefilter
/// states: 2 x 11 x 19 values, or the noise weighting's 4 x 18 x 18 + 3 x 18 + 2 at most;
/// 8 bytes each in postcard: 13 KB with U), plus the 4-byte CRC.
pub const CHECKPOINT_CAPACITY: usize = 16 * 1024;
/// Bytes of the CRC-32 after the payload.
pub const CRC_LEN: usize = 4;

/// FNV-1a over the canonical TOML form of the model: stable across builds and platforms.
pub fn model_fingerprint(model: &ModelFile) -> u64 {
    toml_fingerprint(&model.to_toml())
}

/// FNV-1a of a model's canonical TOML text (planar or spatial).
pub fn toml_fingerprint(toml: &str) -> u64 {
    toml.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100000001b3)
    })
}

/// The robot kind whose estimator a checkpoint holds (the byte after the version).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotKind {
    Planar = 0,
    Spatial = 1,
}

impl RobotKind {
    fn from_byte(b: u8) -> Option<RobotKind> {
        match b {
            0 => Some(RobotKind::Planar),
            1 => Some(RobotKind::Spatial),
            _ => None,
        }
    }
}

impl std::fmt::Display for RobotKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RobotKind::Planar => "planar",
            RobotKind::Spatial => "spatial",
        })
    }
}

/// An estimator whose state can be checkpointed: the flight loop's checkpoint writer takes any.
pub trait EncodeCheckpoint {
    /// Serializes the state after the sample of `tick` (time `t`) into `buf`, sealed with its
    /// CRC; returns the bytes used. Never allocates.
    fn encode_checkpoint<'b>(
        &self,
        fingerprint: u64,
        tick: u64,
        t: f64,
        buf: &'b mut [u8],
    ) -> Result<&'b mut [u8], CheckpointError>;
}

impl EncodeCheckpoint for Estimator {
    fn encode_checkpoint<'b>(
        &self,
        fingerprint: u64,
        tick: u64,
        t: f64,
        buf: &'b mut [u8],
    ) -> Result<&'b mut [u8], CheckpointError> {
        Estimator::encode_checkpoint(self, fingerprint, tick, t, buf)
    }
}

/// Serializes `c` into `buf` and appends its CRC-32; returns the sealed bytes.
pub(crate) fn seal<'b, T: Serialize>(
    c: &T,
    buf: &'b mut [u8],
) -> Result<&'b mut [u8], CheckpointError> {
    let room = buf.len().saturating_sub(CRC_LEN);
    let n = postcard::to_slice(c, &mut buf[..room])
        .map_err(CheckpointError::Encode)?
        .len();
    let crc = crc32fast::hash(&buf[..n]);
    buf[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    Ok(&mut buf[..n + CRC_LEN])
}

/// The first fields of every checkpoint payload.
#[derive(Deserialize)]
struct Header {
    /// checked before the header is decoded (an older version's fields differ)
    _version: u32,
    kind: u8,
    model_fingerprint: u64,
}

/// Checks the length, the CRC, the version, the robot kind and the model fingerprint; returns
/// the payload (without the CRC).
fn open(bytes: &[u8], kind: RobotKind, expected: u64) -> Result<&[u8], CheckpointError> {
    let Some(len) = bytes.len().checked_sub(CRC_LEN) else {
        return Err(CheckpointError::Truncated { len: bytes.len() });
    };
    let (payload, tail) = bytes.split_at(len);
    let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let computed = crc32fast::hash(payload);
    if stored != computed {
        // an older layout (no CRC) is told as such, not as corruption
        if let Ok((found, _)) = postcard::take_from_bytes::<u32>(bytes) {
            if found < 5 {
                return Err(CheckpointError::Version { found });
            }
        }
        return Err(CheckpointError::Corrupt {
            len,
            stored,
            computed,
        });
    }
    // an older version's fields differ from the version on: tell it before decoding them
    let (version, _) =
        postcard::take_from_bytes::<u32>(payload).map_err(CheckpointError::Decode)?;
    if version != CHECKPOINT_VERSION {
        return Err(CheckpointError::Version { found: version });
    }
    let (h, _): (Header, _) =
        postcard::take_from_bytes(payload).map_err(CheckpointError::Decode)?;
    match RobotKind::from_byte(h.kind) {
        None => {
            return Err(CheckpointError::Inconsistent(format!(
                "robot kind {} (0 = planar, 1 = spatial)",
                h.kind
            )))
        }
        Some(found) if found != kind => {
            return Err(CheckpointError::WrongKind {
                found,
                expected: kind,
            })
        }
        Some(_) => {}
    }
    if h.model_fingerprint != expected {
        return Err(CheckpointError::WrongModel {
            found: h.model_fingerprint,
            expected,
        });
    }
    Ok(payload)
}

/// The checkpoint of a `kind` estimator in `bytes` ([`open`]ed: length, CRC, version, robot
/// kind, model fingerprint), decoded, with nothing after it.
pub(crate) fn decode<'de, C: Deserialize<'de>>(
    bytes: &'de [u8],
    kind: RobotKind,
    expected: u64,
) -> Result<C, CheckpointError> {
    let payload = open(bytes, kind, expected)?;
    let (c, rest): (C, _) = postcard::take_from_bytes(payload).map_err(CheckpointError::Decode)?;
    if !rest.is_empty() {
        return Err(CheckpointError::Trailing(rest.len()));
    }
    Ok(c)
}

/// The checks of every checkpoint's values: each value of the `finite` fields finite (in
/// their order), the header's time `t` finite and its `tick` one a checkpoint can hold, the
/// RLS's D (of P = U D U^T) > 0 and its residual statistics finite and >= 0.
pub(crate) fn check_values(
    finite: &[(&'static str, &[f64])],
    (t, tick): (f64, u64),
    rls_d: &[f64],
    (residual_variance, weight): (f64, f64),
) -> Result<(), CheckpointError> {
    let bad = |field, index, value, rule| CheckpointError::BadValue {
        field,
        index,
        value,
        rule,
    };
    for &(field, values) in finite {
        if let Some((i, &v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(bad(field, i, v, "must be finite"));
        }
    }
    if !t.is_finite() {
        return Err(bad("t", 0, t, "must be finite"));
    }
    if let Some((i, &v)) = rls_d
        .iter()
        .enumerate()
        .find(|(_, v)| v.is_nan() || **v <= 0.0)
    {
        return Err(bad("rls_d", i, v, "D of P = U D U^T must be > 0"));
    }
    for (field, v) in [("residual_variance", residual_variance), ("weight", weight)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(field, 0, v, "must be finite and >= 0"));
        }
    }
    if tick == u64::MAX {
        return Err(CheckpointError::BadTick(tick));
    }
    Ok(())
}

/// The leading n x n block of a fixed-size matrix, serialized column by column without copying.
pub(crate) struct Block<'a> {
    pub(crate) p: &'a [f64],
    pub(crate) stride: usize,
    pub(crate) n: usize,
}

impl Serialize for Block<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.n * self.n))?;
        for j in 0..self.n {
            for i in 0..self.n {
                seq.serialize_element(&self.p[j * self.stride + i])?;
            }
        }
        seq.end()
    }
}

/// Any sequence of f64 serialized without collecting it first.
pub(crate) struct Values<I>(std::cell::RefCell<Option<I>>, usize);

impl<I> Values<I> {
    /// The `len` values `it` yields.
    pub(crate) fn new(it: I, len: usize) -> Self {
        Values(std::cell::RefCell::new(Some(it)), len)
    }
}

impl<I: Iterator<Item = f64>> Serialize for Values<I> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.1))?;
        if let Some(it) = self.0.borrow_mut().take() {
            for v in it {
                seq.serialize_element(&v)?;
            }
        }
        seq.end()
    }
}

#[derive(Serialize)]
#[serde(bound(serialize = ""))]
struct CheckpointRef<'a, I: Iterator<Item = f64>, J: Iterator<Item = f64>> {
    version: u32,
    kind: u8,
    model_fingerprint: u64,
    tick: u64,
    t: f64,
    post_capture: bool,
    gripper_run: u32,
    gripper_glitches: u64,
    theta: &'a [f64],
    com: &'a [[f64; 2]],
    unknown: &'a [usize],
    rls_theta: &'a [f64],
    rls_u: Block<'a>,
    rls_d: &'a [f64],
    residual_variance: f64,
    weight: f64,
    prefilter_primed: bool,
    prefilter: Values<I>,
    noise: Values<J>,
}

/// A decoded checkpoint: its header and the estimator state (postcard writes a nested struct
/// as its fields in order, so this reads exactly what [`CheckpointRef`] wrote).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Checkpoint {
    pub version: u32,
    /// [`RobotKind`] as a byte
    pub kind: u8,
    pub model_fingerprint: u64,
    /// the tick of the last sample taken in
    pub tick: u64,
    pub t: f64,
    pub state: EstimatorState,
}

/// A checkpoint could not be written or read back.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint buffer too small: {0}")]
    Encode(postcard::Error),
    #[error("checkpoint {path}: cannot read: {source}")]
    Read {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("checkpoint {path}: cannot write: {source}")]
    Write {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    /// Any of the errors below, found in the file `path`.
    #[error("checkpoint {path}: {source}")]
    InFile {
        path: std::path::PathBuf,
        source: Box<CheckpointError>,
    },
    #[error("truncated: {len} bytes, shorter than the {CRC_LEN}-byte CRC")]
    Truncated { len: usize },
    #[error(
        "corrupted: CRC-32 of the {len}-byte payload is {computed:08x}, the file says \
         {stored:08x}"
    )]
    Corrupt {
        len: usize,
        stored: u32,
        computed: u32,
    },
    #[error("not a valid checkpoint: {0}")]
    Decode(postcard::Error),
    #[error("{0} bytes after the checkpoint payload")]
    Trailing(usize),
    #[error("layout version {found}, this build reads version {CHECKPOINT_VERSION}")]
    Version { found: u32 },
    #[error("written for another model (fingerprint {found:016x}, this model {expected:016x})")]
    WrongModel { found: u64, expected: u64 },
    #[error(
        "written by the {found} robot estimator, but this model is a {expected} robot \
         (kind = \"{expected}\"): a checkpoint of another robot kind is never restored"
    )]
    WrongKind {
        found: RobotKind,
        expected: RobotKind,
    },
    #[error("{field}[{index}] = {value}: {rule}")]
    BadValue {
        field: &'static str,
        index: usize,
        value: f64,
        rule: &'static str,
    },
    #[error("tick {0}: not a tick a checkpoint can hold")]
    BadTick(u64),
    #[error("inconsistent: {0}")]
    Inconsistent(String),
}

impl CheckpointError {
    /// A defect of the checkpoint file itself (corrupted, truncated, another layout version,
    /// values that cannot be a state), as opposed to a checkpoint of another model or robot
    /// kind (an operator's mistake) or a file that cannot be read at all.
    pub fn is_defect(&self) -> bool {
        match self {
            CheckpointError::InFile { source, .. } => source.is_defect(),
            CheckpointError::Truncated { .. }
            | CheckpointError::Corrupt { .. }
            | CheckpointError::Decode(_)
            | CheckpointError::Trailing(_)
            | CheckpointError::Version { .. }
            | CheckpointError::BadValue { .. }
            | CheckpointError::BadTick(_)
            | CheckpointError::Inconsistent(_) => true,
            CheckpointError::Encode(_)
            | CheckpointError::Read { .. }
            | CheckpointError::Write { .. }
            | CheckpointError::WrongModel { .. }
            | CheckpointError::WrongKind { .. } => false,
        }
    }

    /// This error, found in the file `path`.
    pub fn in_file(self, path: &Path) -> CheckpointError {
        match self {
            e @ (CheckpointError::Read { .. }
            | CheckpointError::Write { .. }
            | CheckpointError::InFile { .. }) => e,
            e => CheckpointError::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            },
        }
    }
}

/// Every float of the state finite, D > 0, the residual statistics >= 0, a usable tick.
fn check_planar_values(c: &Checkpoint) -> Result<(), CheckpointError> {
    let s = &c.state;
    check_values(
        &[
            ("theta", &s.theta),
            ("rls_theta", &s.rls_theta),
            ("rls_u", &s.rls_u),
            ("rls_d", &s.rls_d),
            ("prefilter", &s.prefilter),
            ("noise", &s.noise),
            ("com", s.com.as_flattened()),
        ],
        (c.t, c.tick),
        &s.rls_d,
        (s.residual_variance, s.weight),
    )
}

impl Estimator {
    /// Serializes the state after the sample of `tick` (time `t`) into `buf`; returns the bytes
    /// used. `fingerprint` is [`model_fingerprint`] of the model this estimator was built from.
    pub fn encode_checkpoint<'b>(
        &self,
        fingerprint: u64,
        tick: u64,
        t: f64,
        buf: &'b mut [u8],
    ) -> Result<&'b mut [u8], CheckpointError> {
        let rls = self.rls().state();
        let n_bodies = self.robot().n_bodies();
        let (n_dof, n_params) = (self.robot().n_dof(), self.robot().n_params());
        let (primed, filter_len) = match self.prefilter() {
            Some(f) => (f.primed(), 2 * n_dof * (n_params + 1)),
            None => (false, 0),
        };
        let filter_values = self
            .prefilter()
            .into_iter()
            .flat_map(move |f| f.state(n_dof, n_params));
        let noise_len = self
            .bias_compensation()
            .map_or(0, crate::noise::BiasCompensation::state_len);
        let noise_values = self
            .bias_compensation()
            .into_iter()
            .flat_map(|bc| bc.state());
        let c = CheckpointRef {
            version: CHECKPOINT_VERSION,
            kind: RobotKind::Planar as u8,
            model_fingerprint: fingerprint,
            tick,
            t,
            post_capture: self.phase() == Phase::PostCapture,
            gripper_run: self.gripper_run(),
            gripper_glitches: self.gripper_glitches(),
            theta: self.theta(),
            com: &self.geometry().com[..n_bodies],
            unknown: self.unknown(),
            rls_theta: rls.theta,
            rls_u: Block {
                p: rls.u,
                stride: rls.stride,
                n: rls.theta.len(),
            },
            rls_d: rls.d,
            residual_variance: rls.residual_variance,
            weight: rls.weight,
            prefilter_primed: primed,
            prefilter: Values::new(filter_values, filter_len),
            noise: Values::new(noise_values, noise_len),
        };
        seal(&c, buf)
    }

    /// Rebuilds an estimator for `model` from checkpoint bytes.
    pub fn from_checkpoint(
        model: &ModelFile,
        bytes: &[u8],
    ) -> Result<(Estimator, Checkpoint), CheckpointError> {
        let c: Checkpoint = decode(bytes, RobotKind::Planar, model_fingerprint(model))?;
        let n_params = model.robot.n_params();
        let s = &c.state;
        let n = s.unknown.len();
        let consistent = (s.post_capture
            || s.gripper_run < model.estimator.gripper_debounce_samples)
            && s.theta.len() == n_params
            && s.com.len() == model.robot.n_bodies()
            && n <= MAX_PARAMS
            && s.unknown.iter().all(|&u| u < n_params)
            && s.rls_theta.len() == n
            && s.rls_u.len() == n * n
            && s.rls_d.len() == n
            && s.prefilter.len()
                == model
                    .estimator
                    .prefilter
                    .map_or(0, |_| 2 * model.robot.n_dof() * (n_params + 1))
            && match model.estimator.noise {
                // the trajectory fit has no RLS noise state (its window is not saved)
                Some(_) if model.estimator.method == shared_types::EstimationMethod::Rls => {
                    crate::noise::BiasCompensation::is_state(n, n_params, &s.noise)
                }
                _ => s.noise.is_empty(),
            };
        if !consistent {
            return Err(CheckpointError::Inconsistent(format!(
                "{} parameters, {} bodies, {} unknowns for a model of {n_params} parameters",
                s.theta.len(),
                s.com.len(),
                n
            )));
        }
        check_planar_values(&c)?;
        let mut est =
            Estimator::new(model).map_err(|e| CheckpointError::Inconsistent(e.to_string()))?;
        est.restore_state(&c.state);
        Ok((est, c))
    }
}

/// Writes `bytes` to `path` atomically: a reader sees the old file or the new one, never half.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    write_atomic_via(&std::path::PathBuf::from(tmp), path, bytes)
}

/// [`write_atomic`] through the temporary file `tmp` (same directory as `path`): create,
/// write, `fdatasync`, rename over `path`, `fsync` of the directory (else the rename may be
/// lost in a power cut and the old checkpoint come back).
pub fn write_atomic_via(tmp: &Path, path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::fs::File::create(tmp)?;
    f.write_all(bytes)?;
    f.sync_data()?;
    drop(f);
    std::fs::rename(tmp, path)?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::File::open(dir)?.sync_all()
}

/// Reads a checkpoint file.
pub fn read(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })
}
