//! The robot model (constant description of the robot) and its TOML form, as fixed by
//! `INTERFACE.md`: a planar free-floating base plus a serial chain of revolute links.
//!
//! Parsing is two-staged: serde reads the raw file (unknown keys are rejected), then
//! [`RobotModel::from_raw`] / [`ModelFile::parse`] validate every value and name the
//! offending field in the error.

use crate::limits::{BASE_DOF, MAX_BODIES, MAX_LINKS};
use crate::params::{BodyParam, ParamId, ParamName, PARAMS_PER_BODY};
use crate::sensor_range::SensorRange;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Largest accepted magnitudes: anything beyond is a unit or typing error, not a robot.
pub const MAX_ABS_MASS: f64 = 1.0e8;
pub const MAX_ABS_IZZ: f64 = 1.0e12;
pub const MAX_ABS_LENGTH: f64 = 1.0e3;
/// Largest initial covariance: the paper sweeps up to 1e9; far beyond, P y and y'P y overflow.
pub const MAX_P0: f64 = 1.0e12;

/// One rigid body of the chain (base or link).
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub name: String,
    /// kg
    pub mass: f64,
    /// kg m^2, about the body's own centre of mass
    pub izz: f64,
    /// centre of mass in the body frame (m)
    pub com: [f64; 2],
    /// where the next joint (or, on the last body, the tool point) sits in this body's frame (m)
    pub joint: [f64; 2],
}

impl Body {
    /// The reported value of an IP: mass, izz about the CoM, CoM coordinates.
    pub fn param(&self, p: BodyParam) -> f64 {
        match p {
            BodyParam::Mass => self.mass,
            BodyParam::Izz => self.izz,
            BodyParam::ComX => self.com[0],
            BodyParam::ComY => self.com[1],
        }
    }

    pub fn set_param(&mut self, p: BodyParam, value: f64) {
        match p {
            BodyParam::Mass => self.mass = value,
            BodyParam::Izz => self.izz = value,
            BodyParam::ComX => self.com[0] = value,
            BodyParam::ComY => self.com[1] = value,
        }
    }
}

/// Geometry of the chain in a fixed-size, `Copy` form for the per-sample path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub n_links: usize,
    pub com: [[f64; 2]; MAX_BODIES],
    pub joint: [[f64; 2]; MAX_BODIES],
}

impl Geometry {
    pub const fn n_bodies(&self) -> usize {
        self.n_links + 1
    }
    pub const fn n_dof(&self) -> usize {
        BASE_DOF + self.n_links
    }
}

/// The validated robot: base first, then link1..linkn in chain order.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    pub name: String,
    pub bodies: Vec<Body>,
}

impl RobotModel {
    pub fn n_links(&self) -> usize {
        self.bodies.len() - 1
    }
    pub fn n_bodies(&self) -> usize {
        self.bodies.len()
    }
    pub fn n_dof(&self) -> usize {
        BASE_DOF + self.n_links()
    }
    pub fn n_params(&self) -> usize {
        self.n_bodies() * PARAMS_PER_BODY
    }

    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    pub fn geometry(&self) -> Geometry {
        let mut g = Geometry {
            n_links: self.n_links(),
            com: [[0.0; 2]; MAX_BODIES],
            joint: [[0.0; 2]; MAX_BODIES],
        };
        for (k, b) in self.bodies.iter().enumerate() {
            g.com[k] = b.com;
            g.joint[k] = b.joint;
        }
        g
    }

    /// The full parameter vector theta in regressor column order (paper eq. 26), barycentric
    /// about each body's own CoM (the reference point of [`RobotModel::geometry`]): mass, izz
    /// about the CoM, and first moments `m (c - r)` = 0.
    pub fn theta(&self, out: &mut [f64]) {
        for (k, b) in self.bodies.iter().enumerate() {
            for p in BodyParam::ALL {
                out[ParamId::new(k, p).index()] = if p.is_com() { 0.0 } else { b.param(p) };
            }
        }
    }

    pub fn param_name(&self, id: ParamId) -> ParamName<'_> {
        ParamName {
            body_name: &self.bodies[id.body].name,
            param: id.param,
        }
    }

    /// Parses `body.param` (e.g. `link4.izz`).
    pub fn parse_param(&self, name: &str) -> Result<ParamId, String> {
        let (body, param) = name
            .split_once('.')
            .ok_or_else(|| format!("parameter \"{name}\" is not of the form <body>.<param>"))?;
        let body = self.body_index(body).ok_or_else(|| {
            format!(
                "parameter \"{name}\": unknown body \"{body}\" (bodies: {})",
                self.body_names()
            )
        })?;
        let param = BodyParam::from_name(param).ok_or_else(|| {
            let known: Vec<_> = BodyParam::ALL.iter().map(|p| p.name()).collect();
            format!(
                "parameter \"{name}\": unknown parameter \"{param}\" (known: {})",
                known.join(", ")
            )
        })?;
        Ok(ParamId::new(body, param))
    }

    fn body_names(&self) -> String {
        self.bodies
            .iter()
            .map(|b| b.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Validates raw bodies; `context` is prefixed to every error (e.g. `bodies` or `robot.bodies`).
    pub fn from_raw(name: String, raw: &[RawBody], context: &str) -> Result<RobotModel, String> {
        if raw.len() < 2 {
            return Err(format!(
                "{context}: {} bod{} given; need the base and at least 1 link",
                raw.len(),
                if raw.len() == 1 { "y" } else { "ies" }
            ));
        }
        if raw.len() > MAX_BODIES {
            return Err(format!(
                "{context}: {} links given; at most {MAX_LINKS} are supported",
                raw.len() - 1
            ));
        }
        let mut bodies = Vec::with_capacity(raw.len());
        for (k, rb) in raw.iter().enumerate() {
            let at = format!("{context}[{k}] ({})", rb.name);
            if rb.name.is_empty() || rb.name.contains('.') || rb.name.contains(',') {
                return Err(format!(
                    "{at}: name \"{}\" must be non-empty without '.' or ','",
                    rb.name
                ));
            }
            if bodies.iter().any(|b: &Body| b.name == rb.name) {
                return Err(format!("{at}: duplicate body name \"{}\"", rb.name));
            }
            check_positive(&at, "mass", rb.mass, MAX_ABS_MASS)?;
            check_positive(&at, "izz", rb.izz, MAX_ABS_IZZ)?;
            check_vector(&at, "com", rb.com)?;
            let last = k + 1 == raw.len();
            let joint = match rb.joint {
                Some(j) => {
                    check_vector(&at, "joint", j)?;
                    j
                }
                None if last => [0.0, 0.0],
                None => {
                    return Err(format!(
                        "{at}: missing \"joint\" (where the next body's joint sits)"
                    ))
                }
            };
            bodies.push(Body {
                name: rb.name.clone(),
                mass: rb.mass,
                izz: rb.izz,
                com: rb.com,
                joint,
            });
        }
        Ok(RobotModel { name, bodies })
    }
}

fn check_positive(at: &str, field: &str, v: f64, max: f64) -> Result<(), String> {
    if !v.is_finite() {
        return Err(format!("{at}.{field} = {v}: must be a finite number"));
    }
    if v <= 0.0 {
        return Err(format!("{at}.{field} = {v}: must be positive"));
    }
    if v > max {
        return Err(format!(
            "{at}.{field} = {v}: implausibly large (limit {max:e})"
        ));
    }
    Ok(())
}

fn check_vector(at: &str, field: &str, v: [f64; 2]) -> Result<(), String> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(format!("{at}.{field}[{i}] = {x}: must be a finite number"));
        }
        if x.abs() > MAX_ABS_LENGTH {
            return Err(format!(
                "{at}.{field}[{i}] = {x} m: implausibly large (limit {MAX_ABS_LENGTH} m)"
            ));
        }
    }
    Ok(())
}

/// A body as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBody {
    pub name: String,
    pub mass: f64,
    pub izz: f64,
    #[serde(deserialize_with = "crate::serde_arrays::array")]
    pub com: [f64; 2],
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::serde_arrays::option_array"
    )]
    pub joint: Option<[f64; 2]>,
}

impl From<&Body> for RawBody {
    fn from(b: &Body) -> Self {
        RawBody {
            name: b.name.clone(),
            mass: b.mass,
            izz: b.izz,
            com: b.com,
            joint: Some(b.joint),
        }
    }
}

/// `[estimator.post_capture]` as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPostCapture {
    pub estimate: Vec<String>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub initial: BTreeMap<String, f64>,
    #[serde(
        default,
        skip_serializing_if = "BTreeMap::is_empty",
        deserialize_with = "crate::serde_arrays::map_array"
    )]
    pub com: BTreeMap<String, [f64; 2]>,
}

/// `[estimator.prefilter]` as written in TOML (an extension of INTERFACE.md: optional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrefilterConfig {
    /// Cut-off of the low-pass applied to every regressor entry and generalized force (Hz).
    pub cutoff_hz: f64,
    /// Nominal sample rate of the log / sensor stream (Hz).
    pub sample_rate_hz: f64,
}

/// `[estimator] method` (INTERFACE.md, Extensions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimationMethod {
    /// The paper's RLS on the acceleration regressor, sample by sample (eq. 31).
    #[default]
    Rls,
    /// Fits the measured trajectory, states and parameters together (output error).
    Trajectory,
}

impl EstimationMethod {
    pub const fn name(self) -> &'static str {
        match self {
            EstimationMethod::Rls => "rls",
            EstimationMethod::Trajectory => "trajectory",
        }
    }
}

/// `[estimator.noise]` (INTERFACE.md, Extensions): 1-sigma white noise per sample on every
/// coordinate of the sample log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// rad on angles, m on x, y (resolvers, base navigation)
    pub q: f64,
    /// rad/s, m/s (tachometers, rate sensors)
    pub dq: f64,
    /// rad/s^2, m/s^2 (accelerometers)
    pub ddq: f64,
    /// rad: base attitude noise as a small rotation vector (spatial models only)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attitude: Option<f64>,
}

/// Largest accepted noise level: beyond it the sample carries nothing (a unit error).
pub const MAX_NOISE_SD: f64 = 1.0e3;
/// Longest accepted force hold (s).
pub const MAX_FORCE_HOLD_S: f64 = 10.0;

/// Samples the gripper bit must hold before the capture switches the phase, when the model
/// does not say (`[estimator] gripper_debounce_samples`): 30 ms at 100 Hz, longer than a
/// contact bounce or a flipped bit, short against the seconds a capture manoeuvre lasts.
pub const DEFAULT_GRIPPER_DEBOUNCE: u32 = 3;
/// Longest accepted gripper debounce (10 s at 100 Hz).
pub const MAX_GRIPPER_DEBOUNCE: u32 = 1000;

/// `[estimator]` as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEstimator {
    pub estimate: Vec<String>,
    pub p0: f64,
    pub forgetting: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gripper_debounce_samples: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<EstimationMethod>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_hold_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefilter: Option<PrefilterConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_range: Option<SensorRange>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub post_capture: Option<RawPostCapture>,
}

/// The whole model file as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawModelFile {
    pub name: String,
    pub bodies: Vec<RawBody>,
    pub estimator: RawEstimator,
}

/// What changes when the gripper closes (INTERFACE.md `[estimator.post_capture]`).
#[derive(Debug, Clone, PartialEq)]
pub struct PostCaptureConfig {
    /// Unknowns from capture on; every other parameter is held at its current estimate.
    pub estimate: Vec<ParamId>,
    /// Restart values applied at capture.
    pub initial: Vec<(ParamId, f64)>,
    /// A-priori CoM of bodies whose CoM changed (arm + debris), body frame.
    pub com: Vec<(usize, [f64; 2])>,
}

/// Validated `[estimator]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    /// The unknown IPs (paper eq. 31); all else is known.
    pub estimate: Vec<ParamId>,
    /// Initial covariance P0 = p0 * I.
    pub p0: f64,
    /// RLS forgetting factor lambda.
    pub forgetting: f64,
    /// Which estimator runs (default: the paper's RLS).
    pub method: EstimationMethod,
    /// The logged forces were applied as a zero-order hold of this length (s); None: smooth.
    pub force_hold_s: Option<f64>,
    /// Sensor noise of the samples (required by the trajectory estimator; for RLS it weights
    /// the equations by their noise).
    pub noise: Option<NoiseConfig>,
    /// Optional identical low-pass on both sides of eq. 31 (noise in the regressor).
    pub prefilter: Option<PrefilterConfig>,
    /// Full-scale ranges: a sample beyond one is refused (empty: no ranges).
    pub sensor_range: SensorRange,
    /// Consecutive samples with the gripper bit set before the capture takes effect (at the
    /// last of them); a shorter run is a glitch, counted and ignored. 1: the first closed
    /// sample is the capture.
    pub gripper_debounce_samples: u32,
    pub post_capture: Option<PostCaptureConfig>,
}

impl EstimatorConfig {
    /// Every parameter estimated in any phase, in the order of the estimates CSV header:
    /// `[estimator] estimate`, then the new ones of `[estimator.post_capture] estimate`.
    pub fn reported_params(&self) -> Vec<ParamId> {
        let mut out = self.estimate.clone();
        if let Some(pc) = &self.post_capture {
            for id in &pc.estimate {
                if !out.contains(id) {
                    out.push(*id);
                }
            }
        }
        out
    }
}

/// A validated model file: the a-priori robot and how to estimate it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile {
    pub robot: RobotModel,
    pub estimator: EstimatorConfig,
}

/// Failure to load a model file; the message names the file and the offending field and value.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model file {path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("model file {path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("model file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl ModelFile {
    pub fn load(path: &Path) -> Result<ModelFile, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        ModelFile::parse(&text, path)
    }

    /// Parses and validates TOML text; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<ModelFile, ModelError> {
        let raw: RawModelFile = toml::from_str(text).map_err(|e| ModelError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        ModelFile::from_raw(raw).map_err(|message| ModelError::Invalid {
            path: path.to_path_buf(),
            message,
        })
    }

    pub fn from_raw(raw: RawModelFile) -> Result<ModelFile, String> {
        let robot = RobotModel::from_raw(raw.name, &raw.bodies, "bodies")?;
        let e = &raw.estimator;
        let estimate = parse_param_list(&robot, &e.estimate, "estimator.estimate")?;
        if !e.p0.is_finite() || e.p0 <= 0.0 || e.p0 > MAX_P0 {
            return Err(format!(
                "estimator.p0 = {}: must be positive and at most {MAX_P0:e}",
                e.p0
            ));
        }
        if !e.forgetting.is_finite() || e.forgetting <= 0.0 || e.forgetting > 1.0 {
            return Err(format!(
                "estimator.forgetting = {}: must be in (0, 1]",
                e.forgetting
            ));
        }
        if let Some(f) = &e.prefilter {
            if !f.sample_rate_hz.is_finite() || f.sample_rate_hz <= 0.0 {
                return Err(format!(
                    "estimator.prefilter.sample_rate_hz = {}: must be a positive finite number",
                    f.sample_rate_hz
                ));
            }
            if !f.cutoff_hz.is_finite()
                || f.cutoff_hz <= 0.0
                || f.cutoff_hz >= 0.5 * f.sample_rate_hz
            {
                return Err(format!(
                    "estimator.prefilter.cutoff_hz = {}: must be in (0, sample_rate_hz / 2 = {})",
                    f.cutoff_hz,
                    0.5 * f.sample_rate_hz
                ));
            }
        }
        let method = e.method.unwrap_or_default();
        if let Some(h) = e.force_hold_s {
            if !h.is_finite() || h <= 0.0 || h > MAX_FORCE_HOLD_S {
                return Err(format!(
                    "estimator.force_hold_s = {h}: must be in (0, {MAX_FORCE_HOLD_S}] s"
                ));
            }
        }
        if let Some(n) = &e.noise {
            for (key, v) in [("q", n.q), ("dq", n.dq), ("ddq", n.ddq)] {
                if !v.is_finite() || v <= 0.0 || v > MAX_NOISE_SD {
                    return Err(format!(
                        "estimator.noise.{key} = {v}: must be a 1-sigma level in (0, {MAX_NOISE_SD:e}]"
                    ));
                }
            }
            if let Some(a) = n.attitude {
                return Err(format!(
                    "estimator.noise.attitude = {a}: base attitude noise applies to spatial \
                     models only; a planar model's theta takes noise.q"
                ));
            }
        }
        if method == EstimationMethod::Trajectory && e.noise.is_none() {
            return Err(
                "estimator.method = \"trajectory\" needs [estimator.noise]: the fit \
                        weighs every measured coordinate by its noise"
                    .to_string(),
            );
        }
        let sensor_range = e.sensor_range.unwrap_or_default();
        sensor_range.validate()?;
        let gripper_debounce_samples = e
            .gripper_debounce_samples
            .unwrap_or(DEFAULT_GRIPPER_DEBOUNCE);
        if !(1..=MAX_GRIPPER_DEBOUNCE).contains(&gripper_debounce_samples) {
            return Err(format!(
                "estimator.gripper_debounce_samples = {gripper_debounce_samples}: must be in \
                 1..={MAX_GRIPPER_DEBOUNCE} (samples the gripper bit must hold)"
            ));
        }
        let post_capture = match &e.post_capture {
            None => None,
            Some(pc) => {
                let estimate =
                    parse_param_list(&robot, &pc.estimate, "estimator.post_capture.estimate")?;
                let mut initial = Vec::new();
                for (name, &v) in &pc.initial {
                    let at = format!("estimator.post_capture.initial.\"{name}\"");
                    let id = robot.parse_param(name).map_err(|m| format!("{at}: {m}"))?;
                    let max = match id.param {
                        BodyParam::Mass => MAX_ABS_MASS,
                        BodyParam::Izz => MAX_ABS_IZZ,
                        BodyParam::ComX | BodyParam::ComY => {
                            return Err(format!(
                                "{at}: a CoM guess goes into [estimator.post_capture] com \
                                 (com = {{ \"{}\" = [x, y] }}), not into initial",
                                robot.bodies[id.body].name
                            ))
                        }
                    };
                    check_positive(&at, "value", v, max)?;
                    initial.push((id, v));
                }
                let mut com = Vec::new();
                for (name, &c) in &pc.com {
                    let at = format!("estimator.post_capture.com.\"{name}\"");
                    let body = robot
                        .body_index(name)
                        .ok_or_else(|| format!("{at}: unknown body \"{name}\""))?;
                    check_vector(&at, "value", c)?;
                    com.push((body, c));
                }
                Some(PostCaptureConfig {
                    estimate,
                    initial,
                    com,
                })
            }
        };
        Ok(ModelFile {
            robot,
            estimator: EstimatorConfig {
                estimate,
                p0: e.p0,
                forgetting: e.forgetting,
                method,
                force_hold_s: e.force_hold_s,
                noise: e.noise,
                prefilter: e.prefilter,
                sensor_range,
                gripper_debounce_samples,
                post_capture,
            },
        })
    }

    /// The TOML form (INTERFACE.md), e.g. for the model the simulator hands the estimator.
    pub fn to_raw(&self) -> RawModelFile {
        let name = |id: &ParamId| self.robot.param_name(*id).to_string();
        RawModelFile {
            name: self.robot.name.clone(),
            bodies: self.robot.bodies.iter().map(RawBody::from).collect(),
            estimator: RawEstimator {
                estimate: self.estimator.estimate.iter().map(name).collect(),
                p0: self.estimator.p0,
                forgetting: self.estimator.forgetting,
                gripper_debounce_samples: (self.estimator.gripper_debounce_samples
                    != DEFAULT_GRIPPER_DEBOUNCE)
                    .then_some(self.estimator.gripper_debounce_samples),
                method: (self.estimator.method != EstimationMethod::Rls)
                    .then_some(self.estimator.method),
                force_hold_s: self.estimator.force_hold_s,
                noise: self.estimator.noise,
                prefilter: self.estimator.prefilter,
                sensor_range: (!self.estimator.sensor_range.is_empty())
                    .then_some(self.estimator.sensor_range),
                post_capture: self
                    .estimator
                    .post_capture
                    .as_ref()
                    .map(|pc| RawPostCapture {
                        estimate: pc.estimate.iter().map(name).collect(),
                        initial: pc.initial.iter().map(|(id, v)| (name(id), *v)).collect(),
                        com: pc
                            .com
                            .iter()
                            .map(|(b, c)| (self.robot.bodies[*b].name.clone(), *c))
                            .collect(),
                    }),
            },
        }
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(&self.to_raw()).expect("a validated model always serializes")
    }
}

fn parse_param_list(
    robot: &RobotModel,
    names: &[String],
    at: &str,
) -> Result<Vec<ParamId>, String> {
    if names.is_empty() {
        return Err(format!("{at}: empty; name at least one parameter"));
    }
    let mut out: Vec<ParamId> = Vec::with_capacity(names.len());
    for (i, n) in names.iter().enumerate() {
        let id = robot
            .parse_param(n)
            .map_err(|m| format!("{at}[{i}]: {m}"))?;
        if out.contains(&id) {
            return Err(format!("{at}[{i}]: \"{n}\" listed twice"));
        }
        out.push(id);
    }
    for id in &out {
        let izz = ParamId::new(id.body, BodyParam::Izz);
        if id.param.is_com() && !out.contains(&izz) {
            return Err(format!(
                "{at}: \"{}\" is estimated but \"{}\" is not: the izz about the CoM is not \
                 linear in the CoM (the equations are linear in m, m c and the izz about a fixed \
                 point); estimate {} too",
                robot.param_name(*id),
                robot.param_name(izz),
                robot.param_name(izz),
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: &str = r#"
name = "paper"
[[bodies]]
name = "base"
mass = 2552.0
izz = 7087.0
com = [0.0, 0.0]
joint = [0.85, 0.0]
[[bodies]]
name = "link1"
mass = 15.2
izz = 2.7
com = [1.0, 0.0]
joint = [2.0, 0.0]
[[bodies]]
name = "link2"
mass = 15.2
izz = 2.7
com = [1.0, 0.0]
[estimator]
estimate = ["base.mass", "link2.izz"]
p0 = 1.0e6
forgetting = 0.99
[estimator.post_capture]
estimate = ["base.mass", "link2.mass"]
initial = { "link2.mass" = 22.45 }
com = { "link2" = [2.5, 0.8] }
"#;

    fn parse(text: &str) -> Result<ModelFile, ModelError> {
        ModelFile::parse(text, Path::new("m.toml"))
    }

    #[test]
    fn parses_interface_example_and_round_trips() {
        let m = parse(PAPER).unwrap();
        assert_eq!(m.robot.n_links(), 2);
        assert_eq!(m.robot.bodies[2].joint, [0.0, 0.0]);
        assert_eq!(
            m.estimator.reported_params(),
            vec![
                ParamId::new(0, BodyParam::Mass),
                ParamId::new(2, BodyParam::Izz),
                ParamId::new(2, BodyParam::Mass)
            ]
        );
        let again = parse(&m.to_toml()).unwrap();
        assert_eq!(again, m);
        assert!(m.estimator.sensor_range.is_empty());
    }

    #[test]
    fn sensor_range_parses_validates_and_round_trips() {
        let text =
            format!("{PAPER}\n[estimator.sensor_range]\njoint_rate = 0.5\njoint_torque = 20.0\n");
        let m = parse(&text).unwrap();
        let r = m.estimator.sensor_range;
        assert_eq!(
            (r.joint_rate, r.joint_torque, r.base_rate),
            (Some(0.5), Some(20.0), None)
        );
        assert_eq!(parse(&m.to_toml()).unwrap(), m);
        let e = error_of(&text.replace("joint_rate = 0.5", "joint_rate = -0.5"));
        assert!(
            e.contains("m.toml") && e.contains("estimator.sensor_range.joint_rate = -0.5"),
            "{e}"
        );
        let e = error_of(&text.replace("joint_rate = 0.5", "joint_speed = 0.5"));
        assert!(e.contains("joint_speed"), "{e}");
    }

    #[test]
    fn method_noise_and_force_hold_parse_validate_and_round_trip() {
        let m = parse(PAPER).unwrap();
        assert_eq!(
            (
                m.estimator.method,
                m.estimator.noise,
                m.estimator.force_hold_s
            ),
            (EstimationMethod::Rls, None, None)
        );
        let text = PAPER.replace(
            "forgetting = 0.99\n",
            "forgetting = 0.99\nmethod = \"trajectory\"\nforce_hold_s = 0.001\n\
             [estimator.noise]\nq = 1.745e-4\ndq = 5.236e-5\nddq = 1.0e-4\n",
        );
        let m = parse(&text).unwrap();
        assert_eq!(m.estimator.method, EstimationMethod::Trajectory);
        assert_eq!(m.estimator.force_hold_s, Some(0.001));
        let n = m.estimator.noise.unwrap();
        assert_eq!(
            (n.q, n.dq, n.ddq, n.attitude),
            (1.745e-4, 5.236e-5, 1.0e-4, None)
        );
        assert_eq!(parse(&m.to_toml()).unwrap(), m);
        // the default method is not written: the canonical form (and fingerprint) of an RLS
        // model is what it was before the key existed
        assert!(!parse(PAPER).unwrap().to_toml().contains("method"));

        let e = error_of(&text.replace("ddq = 1.0e-4", "ddq = 0.0"));
        assert!(
            e.contains("m.toml") && e.contains("estimator.noise.ddq = 0"),
            "{e}"
        );
        let e = error_of(&text.replace("dq = 5.236e-5", "dq = nan"));
        assert!(e.contains("estimator.noise.dq = NaN"), "{e}");
        let e = error_of(&text.replace("force_hold_s = 0.001", "force_hold_s = -1.0"));
        assert!(e.contains("estimator.force_hold_s = -1"), "{e}");
        let e = error_of(&text.replace("ddq = 1.0e-4\n", "ddq = 1.0e-4\nattitude = 1e-3\n"));
        assert!(
            e.contains("estimator.noise.attitude") && e.contains("spatial"),
            "{e}"
        );
        let e = error_of(&text.replace("method = \"trajectory\"", "method = \"ekf\""));
        assert!(e.contains("ekf"), "{e}");
        let no_noise = PAPER.replace(
            "forgetting = 0.99\n",
            "forgetting = 0.99\nmethod = \"trajectory\"\n",
        );
        let e = error_of(&no_noise);
        assert!(e.contains("needs [estimator.noise]"), "{e}");
    }

    fn error_of(text: &str) -> String {
        parse(text).unwrap_err().to_string()
    }

    #[test]
    fn gripper_debounce_defaults_validates_and_round_trips() {
        let m = parse(PAPER).unwrap();
        assert_eq!(
            m.estimator.gripper_debounce_samples,
            DEFAULT_GRIPPER_DEBOUNCE
        );
        // the default is not written: the canonical form of older models is unchanged
        assert!(!m.to_toml().contains("gripper_debounce_samples"));
        let five = PAPER.replace(
            "forgetting = 0.99\n",
            "forgetting = 0.99\ngripper_debounce_samples = 5\n",
        );
        let m = parse(&five).unwrap();
        assert_eq!(m.estimator.gripper_debounce_samples, 5);
        assert_eq!(parse(&m.to_toml()).unwrap(), m);
        for bad in ["0", "1001"] {
            let e = error_of(&five.replace("= 5", &format!("= {bad}")));
            assert!(
                e.contains(&format!(
                    "estimator.gripper_debounce_samples = {bad}: must be in 1..=1000"
                )),
                "{e}"
            );
        }
        for bad in ["-1", "2.5", "\"3\""] {
            let e = error_of(&five.replace("= 5", &format!("= {bad}")));
            assert!(
                e.contains("line") && e.contains("gripper_debounce_samples"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn rejects_bad_values_naming_field_and_value() {
        let e = error_of(&PAPER.replace(
            "mass = 15.2\nizz = 2.7\ncom = [1.0, 0.0]\njoint",
            "mass = -1.0\nizz = 2.7\ncom = [1.0, 0.0]\njoint",
        ));
        assert!(
            e.contains("m.toml") && e.contains("bodies[1] (link1).mass = -1"),
            "{e}"
        );
        let e = error_of(&PAPER.replace("izz = 7087.0", "izz = nan"));
        assert!(e.contains("bodies[0] (base).izz = NaN"), "{e}");
        let e = error_of(&PAPER.replace("\"link2.izz\"]", "\"link2.ixx\"]"));
        assert!(e.contains("unknown parameter \"ixx\""), "{e}");
        let e = error_of(&PAPER.replace("\"base.mass\", \"link2.izz\"", "\"arm.mass\""));
        assert!(e.contains("unknown body \"arm\""), "{e}");
        let e = error_of(&PAPER.replace("forgetting = 0.99", "forgetting = 1.5"));
        assert!(e.contains("estimator.forgetting = 1.5"), "{e}");
        let e = error_of(&PAPER.replace(
            "forgetting = 0.99\n",
            "forgetting = 0.99\nprefilter = { cutoff_hz = 60.0, sample_rate_hz = 100.0 }\n",
        ));
        assert!(e.contains("estimator.prefilter.cutoff_hz = 60"), "{e}");
        let e = error_of(&PAPER.replace("p0 = 1.0e6", "p0 = 0.0"));
        assert!(e.contains("estimator.p0 = 0"), "{e}");
        let e = error_of(&PAPER.replace("p0 = 1.0e6", "p0 = 1.0e300"));
        assert!(e.contains("at most 1e12"), "{e}");
        let e = error_of(&PAPER.replace("izz = 7087.0", "izz = 7087.0\ncolour = 1"));
        assert!(e.contains("colour"), "{e}");
        let e = error_of(&PAPER.replace("\"link2.mass\" = 22.45", "\"link9.mass\" = 22.45"));
        assert!(e.contains("unknown body \"link9\""), "{e}");
        let e = error_of(&PAPER.replace("joint = [0.85, 0.0]", ""));
        assert!(e.contains("bodies[0] (base): missing \"joint\""), "{e}");
        let e = error_of(&PAPER.replace("mass = 2552.0", "mass = 2552.0e9"));
        assert!(e.contains("implausibly large"), "{e}");
        // regression (prop_model): toml 0.8 used to drop extra array elements silently
        let e = error_of(&PAPER.replace("com = [0.0, 0.0]", "com = [0.0, 0.0, 5.0]"));
        assert!(
            e.contains("line 7") && e.contains("invalid length 3, expected an array of exactly 2"),
            "{e}"
        );
        let e = error_of(&PAPER.replace("joint = [0.85, 0.0]", "joint = [0.85]"));
        assert!(e.contains("invalid length 1"), "{e}");
        let e = error_of(&PAPER.replace("[2.5, 0.8]", "[2.5, 0.8, 0.0]"));
        assert!(e.contains("invalid length 3"), "{e}");
        let e = error_of("name = \"x\"\nbodies = [");
        assert!(e.contains("m.toml"), "{e}");
    }

    #[test]
    fn rejects_wrong_body_counts() {
        let one = PAPER
            .split("[[bodies]]\nname = \"link1\"")
            .next()
            .unwrap()
            .to_string()
            + "[estimator]\nestimate = [\"base.mass\"]\np0 = 1.0\nforgetting = 1.0\n";
        assert!(error_of(&one).contains("need the base and at least 1 link"));
        let mut many = String::from("name = \"x\"\n");
        for k in 0..10 {
            many += &format!(
                "[[bodies]]\nname = \"b{k}\"\nmass = 1.0\nizz = 1.0\ncom = [0.0, 0.0]\njoint = [1.0, 0.0]\n"
            );
        }
        many += "[estimator]\nestimate = [\"b0.mass\"]\np0 = 1.0\nforgetting = 1.0\n";
        assert!(error_of(&many).contains("9 links given; at most 8"));
    }

    #[test]
    fn com_parameters_parse_and_need_the_izz_of_their_body() {
        let m = parse(&PAPER.replace(
            "estimate = [\"base.mass\", \"link2.izz\"]",
            "estimate = [\"base.mass\", \"link2.com_y\", \"link2.izz\", \"link2.com_x\"]",
        ))
        .unwrap();
        assert_eq!(
            m.estimator.estimate[1..],
            [
                ParamId::new(2, BodyParam::ComY),
                ParamId::new(2, BodyParam::Izz),
                ParamId::new(2, BodyParam::ComX)
            ]
        );
        assert_eq!(parse(&m.to_toml()).unwrap(), m);
        let e = error_of(&PAPER.replace(
            "estimate = [\"base.mass\", \"link2.mass\"]",
            "estimate = [\"base.mass\", \"link2.mass\", \"link2.com_x\"]",
        ));
        assert!(
            e.contains("estimator.post_capture.estimate")
                && e.contains("\"link2.com_x\" is estimated but \"link2.izz\" is not"),
            "{e}"
        );
        let e = error_of(&PAPER.replace(
            "initial = { \"link2.mass\" = 22.45 }",
            "initial = { \"link2.com_x\" = 2.5 }",
        ));
        assert!(e.contains("[estimator.post_capture] com"), "{e}");
    }
}
