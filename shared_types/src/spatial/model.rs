//! The spatial robot model and its model file (`kind = "spatial"`, INTERFACE.md Extensions):
//! bodies with mass, CoM and inertia about the CoM, joints with position and unit axis in the
//! parent's frame, and the `[estimator]` section in the planar form with spatial parameter
//! names. Parsing is two-staged like the planar file: serde reads the raw file (unknown keys
//! rejected), then [`SpatialModelFile::from_raw`] validates every value and names the field.

use super::params::{
    to_barycentric, SpatialParam, SpatialParamId, SpatialParamName, SPATIAL_PARAMS_PER_BODY,
};
use super::{SPATIAL_BASE_COORDS, SPATIAL_BASE_DOF, SPATIAL_MAX_BODIES, SPATIAL_MAX_LINKS};
use crate::model::{
    EstimationMethod, ModelError, NoiseConfig, DEFAULT_GRIPPER_DEBOUNCE, MAX_ABS_IZZ,
    MAX_ABS_LENGTH, MAX_ABS_MASS, MAX_GRIPPER_DEBOUNCE, MAX_NOISE_SD, MAX_P0,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// How far a joint axis may be from unit length before it is refused as a typing error.
pub const AXIS_NORM_TOLERANCE: f64 = 1.0e-6;

/// One rigid body of a spatial chain.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialBody {
    pub name: String,
    /// kg
    pub mass: f64,
    /// centre of mass in the body frame (m)
    pub com: [f64; 3],
    /// inertia about the CoM in body axes, `[ixx, iyy, izz, ixy, ixz, iyz]` (kg m^2)
    pub inertia: [f64; 6],
    /// this body's joint position in the parent's frame (m); zero on the base
    pub joint_pos: [f64; 3],
    /// this body's unit joint axis in the parent's frame (= in its own frame); zero on the base
    pub joint_axis: [f64; 3],
    /// where a payload attaches (last body only; zero when not given)
    pub tool: [f64; 3],
}

impl SpatialBody {
    /// The reported parameters `[m, c, I_C]` in [`SpatialParam`] order.
    pub fn reported(&self) -> [f64; 10] {
        let mut r = [0.0; 10];
        r[0] = self.mass;
        r[1..4].copy_from_slice(&self.com);
        r[4..].copy_from_slice(&self.inertia);
        r
    }

    pub fn param(&self, p: SpatialParam) -> f64 {
        self.reported()[p.offset()]
    }

    pub fn set_param(&mut self, p: SpatialParam, value: f64) {
        match p {
            SpatialParam::Mass => self.mass = value,
            p if p.is_com() => self.com[p.offset() - 1] = value,
            p => self.inertia[p.offset() - 4] = value,
        }
    }
}

/// A validated spatial robot: base first, then link1..linkn in chain order.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialRobot {
    pub name: String,
    pub bodies: Vec<SpatialBody>,
}

impl SpatialRobot {
    pub fn n_links(&self) -> usize {
        self.bodies.len() - 1
    }
    pub fn n_bodies(&self) -> usize {
        self.bodies.len()
    }
    /// Rates / generalized forces: 6 + n.
    pub fn n_dof(&self) -> usize {
        SPATIAL_BASE_DOF + self.n_links()
    }
    /// Coordinates: 7 + n.
    pub fn n_coords(&self) -> usize {
        SPATIAL_BASE_COORDS + self.n_links()
    }
    pub fn n_params(&self) -> usize {
        self.n_bodies() * SPATIAL_PARAMS_PER_BODY
    }
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Reported parameters of every body, `[m, c, I_C]` per body, in column order.
    pub fn reported_theta(&self, out: &mut [f64]) {
        for (k, b) in self.bodies.iter().enumerate() {
            out[k * 10..k * 10 + 10].copy_from_slice(&b.reported());
        }
    }

    /// Barycentric parameters `[m, m c, I_O]` per body: the regressor's theta.
    pub fn barycentric_theta(&self, out: &mut [f64]) {
        for (k, b) in self.bodies.iter().enumerate() {
            out[k * 10..k * 10 + 10].copy_from_slice(&to_barycentric(&b.reported()));
        }
    }

    pub fn param_name(&self, id: SpatialParamId) -> SpatialParamName<'_> {
        SpatialParamName {
            body_name: &self.bodies[id.body].name,
            param: id.param,
        }
    }

    /// Parses `body.param` (e.g. `link7.ixy`).
    pub fn parse_param(&self, name: &str) -> Result<SpatialParamId, String> {
        let (body, param) = name
            .split_once('.')
            .ok_or_else(|| format!("parameter \"{name}\" is not of the form <body>.<param>"))?;
        let names: Vec<_> = self.bodies.iter().map(|b| b.name.as_str()).collect();
        let body = self.body_index(body).ok_or_else(|| {
            format!(
                "parameter \"{name}\": unknown body \"{body}\" (bodies: {})",
                names.join(", ")
            )
        })?;
        let param = SpatialParam::from_name(param).ok_or_else(|| {
            let known: Vec<_> = SpatialParam::ALL.iter().map(|p| p.name()).collect();
            format!(
                "parameter \"{name}\": unknown parameter \"{param}\" (known: {})",
                known.join(", ")
            )
        })?;
        Ok(SpatialParamId::new(body, param))
    }

    /// Validates raw bodies; errors name `bodies[k] (name).field`.
    pub fn from_raw(name: String, raw: &[RawSpatialBody]) -> Result<SpatialRobot, String> {
        if raw.len() < 2 {
            return Err(format!(
                "bodies: {} given; need the base and at least 1 link",
                raw.len()
            ));
        }
        if raw.len() > SPATIAL_MAX_BODIES {
            return Err(format!(
                "bodies: {} links given; at most {SPATIAL_MAX_LINKS} are supported",
                raw.len() - 1
            ));
        }
        let mut bodies: Vec<SpatialBody> = Vec::with_capacity(raw.len());
        for (k, rb) in raw.iter().enumerate() {
            let at = format!("bodies[{k}] ({})", rb.name);
            if rb.name.is_empty() || rb.name.contains('.') || rb.name.contains(',') {
                return Err(format!(
                    "{at}: name \"{}\" must be non-empty without '.' or ','",
                    rb.name
                ));
            }
            if bodies.iter().any(|b| b.name == rb.name) {
                return Err(format!("{at}: duplicate body name \"{}\"", rb.name));
            }
            check_mass(&at, rb.mass)?;
            check_length3(&at, "com", rb.com)?;
            check_inertia(&at, "inertia", rb.inertia)?;
            let last = k + 1 == raw.len();
            let (joint_pos, joint_axis) = if k == 0 {
                if rb.joint_pos.is_some() || rb.joint_axis.is_some() {
                    return Err(format!(
                        "{at}: the base has no joint (joint_pos / joint_axis belong to links)"
                    ));
                }
                ([0.0; 3], [0.0; 3])
            } else {
                let pos = rb
                    .joint_pos
                    .ok_or_else(|| format!("{at}: missing \"joint_pos\""))?;
                check_length3(&at, "joint_pos", pos)?;
                let axis = rb
                    .joint_axis
                    .ok_or_else(|| format!("{at}: missing \"joint_axis\""))?;
                (pos, unit_axis(&at, axis)?)
            };
            let tool = match rb.tool {
                Some(_) if !last => {
                    return Err(format!(
                        "{at}: \"tool\" is allowed on the last body only (where a payload attaches)"
                    ))
                }
                Some(t) => {
                    check_length3(&at, "tool", t)?;
                    t
                }
                None => [0.0; 3],
            };
            bodies.push(SpatialBody {
                name: rb.name.clone(),
                mass: rb.mass,
                com: rb.com,
                inertia: rb.inertia,
                joint_pos,
                joint_axis,
                tool,
            });
        }
        Ok(SpatialRobot { name, bodies })
    }
}

fn check_mass(at: &str, v: f64) -> Result<(), String> {
    if !v.is_finite() || v <= 0.0 || v > MAX_ABS_MASS {
        return Err(format!(
            "{at}.mass = {v}: must be a positive finite number at most {MAX_ABS_MASS:e} kg"
        ));
    }
    Ok(())
}

fn check_length3(at: &str, field: &str, v: [f64; 3]) -> Result<(), String> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() || x.abs() > MAX_ABS_LENGTH {
            return Err(format!(
                "{at}.{field}[{i}] = {x}: must be a finite length within {MAX_ABS_LENGTH} m"
            ));
        }
    }
    Ok(())
}

/// Physical inertia about the CoM: finite, principal moments positive and obeying the triangle
/// inequality (no body has one principal moment above the sum of the other two).
pub fn check_inertia(at: &str, field: &str, v: [f64; 6]) -> Result<(), String> {
    const NAMES: [&str; 6] = ["ixx", "iyy", "izz", "ixy", "ixz", "iyz"];
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() || x.abs() > MAX_ABS_IZZ {
            return Err(format!(
                "{at}.{field}[{i}] ({}) = {x}: must be finite, at most {MAX_ABS_IZZ:e} kg m^2",
                NAMES[i]
            ));
        }
    }
    let p = principal_moments(v);
    let scale = v[..3].iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let tol = 1e-9 * scale;
    if p[0] <= tol {
        return Err(format!(
            "{at}.{field} = {v:?}: not positive definite (principal moments {p:?} kg m^2)"
        ));
    }
    if p[2] > p[0] + p[1] + tol {
        return Err(format!(
            "{at}.{field} = {v:?}: principal moments {p:?} kg m^2 break the triangle \
             inequality (the largest exceeds the sum of the other two: no rigid body has them)"
        ));
    }
    Ok(())
}

/// Eigenvalues (ascending) of the symmetric tensor `[xx, yy, zz, xy, xz, yz]` (closed form).
pub fn principal_moments(v: [f64; 6]) -> [f64; 3] {
    let [a, b, c, d, e, f] = v;
    let p1 = d * d + e * e + f * f;
    let q = (a + b + c) / 3.0;
    if p1 == 0.0 {
        let mut w = [a, b, c];
        w.sort_by(f64::total_cmp);
        return w;
    }
    let p2 = (a - q).powi(2) + (b - q).powi(2) + (c - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    // B = (A - q I) / p, r = det(B) / 2
    let (ba, bb, bc, bd, be, bf) = ((a - q) / p, (b - q) / p, (c - q) / p, d / p, e / p, f / p);
    let det = ba * (bb * bc - bf * bf) - bd * (bd * bc - bf * be) + be * (bd * bf - bb * be);
    let r = (det / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let l1 = q + 2.0 * p * phi.cos();
    let l3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let l2 = 3.0 * q - l1 - l3;
    [l3, l2, l1]
}

fn unit_axis(at: &str, axis: [f64; 3]) -> Result<[f64; 3], String> {
    for (i, x) in axis.iter().enumerate() {
        if !x.is_finite() {
            return Err(format!("{at}.joint_axis[{i}] = {x}: must be finite"));
        }
    }
    let norm = axis.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > AXIS_NORM_TOLERANCE {
        return Err(format!(
            "{at}.joint_axis = {axis:?}: must be a unit vector (its norm is {norm})"
        ));
    }
    Ok(axis.map(|x| x / norm))
}

/// A spatial body as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialBody {
    pub name: String,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::serde_arrays::option_array"
    )]
    pub joint_pos: Option<[f64; 3]>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::serde_arrays::option_array"
    )]
    pub joint_axis: Option<[f64; 3]>,
    pub mass: f64,
    #[serde(deserialize_with = "crate::serde_arrays::array")]
    pub com: [f64; 3],
    #[serde(deserialize_with = "crate::serde_arrays::array")]
    pub inertia: [f64; 6],
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::serde_arrays::option_array"
    )]
    pub tool: Option<[f64; 3]>,
}

/// `[estimator.post_capture]` of a spatial model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialPostCapture {
    pub estimate: Vec<String>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub initial: BTreeMap<String, f64>,
}

/// `[estimator]` of a spatial model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialEstimator {
    pub estimate: Vec<String>,
    pub p0: f64,
    pub forgetting: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gripper_debounce_samples: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<EstimationMethod>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub post_capture: Option<RawSpatialPostCapture>,
}

/// A spatial model file as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialModelFile {
    pub kind: String,
    pub name: String,
    pub bodies: Vec<RawSpatialBody>,
    pub estimator: RawSpatialEstimator,
}

/// What changes when the gripper closes.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialPostCapture {
    pub estimate: Vec<SpatialParamId>,
    pub initial: Vec<(SpatialParamId, f64)>,
}

/// Validated `[estimator]` of a spatial model.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialEstimatorConfig {
    pub estimate: Vec<SpatialParamId>,
    pub p0: f64,
    pub forgetting: f64,
    /// `rls` (the default) or `trajectory` (the moving-horizon output-error fit)
    pub method: EstimationMethod,
    /// `gripper_debounce_samples` (as for planar robots): closed samples in a row that make
    /// the capture (default [`crate::model::DEFAULT_GRIPPER_DEBOUNCE`])
    pub gripper_debounce_samples: u32,
    pub noise: Option<NoiseConfig>,
    pub post_capture: Option<SpatialPostCapture>,
}

impl SpatialEstimatorConfig {
    /// Every parameter estimated in any phase, in estimates.csv order.
    pub fn reported_params(&self) -> Vec<SpatialParamId> {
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

/// A validated spatial model file.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialModelFile {
    pub robot: SpatialRobot,
    pub estimator: SpatialEstimatorConfig,
}

impl SpatialModelFile {
    pub fn load(path: &Path) -> Result<SpatialModelFile, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        SpatialModelFile::parse(&text, path)
    }

    /// Parses and validates TOML text; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<SpatialModelFile, ModelError> {
        let raw: RawSpatialModelFile = toml::from_str(text).map_err(|e| ModelError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        SpatialModelFile::from_raw(raw).map_err(|message| ModelError::Invalid {
            path: path.to_path_buf(),
            message,
        })
    }

    pub fn from_raw(raw: RawSpatialModelFile) -> Result<SpatialModelFile, String> {
        if raw.kind != "spatial" {
            return Err(format!(
                "kind = \"{}\": a spatial model file has kind = \"spatial\"",
                raw.kind
            ));
        }
        let robot = SpatialRobot::from_raw(raw.name, &raw.bodies)?;
        let e = &raw.estimator;
        let estimate = parse_list(&robot, &e.estimate, "estimator.estimate")?;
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
        let method = e.method.unwrap_or(EstimationMethod::Rls);
        if method == EstimationMethod::Trajectory && e.noise.is_none() {
            return Err(
                "estimator.method = \"trajectory\" needs [estimator.noise]: the fit \
                        weighs every measured coordinate by its noise"
                    .to_string(),
            );
        }
        if let Some(n) = &e.noise {
            let att = n.attitude.map(|a| ("attitude", a));
            for (key, v) in [("q", n.q), ("dq", n.dq), ("ddq", n.ddq)]
                .into_iter()
                .chain(att)
            {
                if !v.is_finite() || v <= 0.0 || v > MAX_NOISE_SD {
                    return Err(format!(
                        "estimator.noise.{key} = {v}: must be a 1-sigma level in (0, {MAX_NOISE_SD:e}]"
                    ));
                }
            }
        }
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
                let estimate = parse_list(&robot, &pc.estimate, "estimator.post_capture.estimate")?;
                let mut initial = Vec::new();
                for (name, &v) in &pc.initial {
                    let at = format!("estimator.post_capture.initial.\"{name}\"");
                    let id = robot.parse_param(name).map_err(|m| format!("{at}: {m}"))?;
                    let ok = v.is_finite()
                        && match id.param {
                            SpatialParam::Mass => v > 0.0 && v <= MAX_ABS_MASS,
                            p if p.is_com() => v.abs() <= MAX_ABS_LENGTH,
                            _ => v.abs() <= MAX_ABS_IZZ,
                        };
                    if !ok {
                        return Err(format!(
                            "{at} = {v}: out of range for a {}",
                            id.param.name()
                        ));
                    }
                    initial.push((id, v));
                }
                Some(SpatialPostCapture { estimate, initial })
            }
        };
        Ok(SpatialModelFile {
            robot,
            estimator: SpatialEstimatorConfig {
                estimate,
                p0: e.p0,
                forgetting: e.forgetting,
                method,
                gripper_debounce_samples,
                noise: e.noise,
                post_capture,
            },
        })
    }

    /// The TOML form, e.g. for the prior model a simulator hands the estimator.
    pub fn to_toml(&self) -> String {
        let name = |id: &SpatialParamId| self.robot.param_name(*id).to_string();
        let n = self.robot.n_bodies();
        let raw = RawSpatialModelFile {
            kind: "spatial".into(),
            name: self.robot.name.clone(),
            bodies: self
                .robot
                .bodies
                .iter()
                .enumerate()
                .map(|(k, b)| RawSpatialBody {
                    name: b.name.clone(),
                    joint_pos: (k > 0).then_some(b.joint_pos),
                    joint_axis: (k > 0).then_some(b.joint_axis),
                    mass: b.mass,
                    com: b.com,
                    inertia: b.inertia,
                    tool: (k + 1 == n).then_some(b.tool),
                })
                .collect(),
            estimator: RawSpatialEstimator {
                estimate: self.estimator.estimate.iter().map(name).collect(),
                p0: self.estimator.p0,
                forgetting: self.estimator.forgetting,
                method: (self.estimator.method != EstimationMethod::Rls)
                    .then_some(self.estimator.method),
                gripper_debounce_samples: (self.estimator.gripper_debounce_samples
                    != DEFAULT_GRIPPER_DEBOUNCE)
                    .then_some(self.estimator.gripper_debounce_samples),
                noise: self.estimator.noise,
                post_capture: self.estimator.post_capture.as_ref().map(|pc| {
                    RawSpatialPostCapture {
                        estimate: pc.estimate.iter().map(name).collect(),
                        initial: pc.initial.iter().map(|(id, v)| (name(id), *v)).collect(),
                    }
                }),
            },
        };
        toml::to_string(&raw).expect("a validated spatial model always serializes")
    }
}

/// Parses an `estimate` list. A body whose CoM is estimated has its six inertia entries
/// estimated too: the inertia about the CoM moves with the CoM (I_O = I_C + m S(c) is not
/// linear in c), so only the barycentric I_O, free with it, keeps the equations linear.
fn parse_list(
    robot: &SpatialRobot,
    names: &[String],
    at: &str,
) -> Result<Vec<SpatialParamId>, String> {
    if names.is_empty() {
        return Err(format!("{at}: empty; name at least one parameter"));
    }
    let mut out: Vec<SpatialParamId> = Vec::with_capacity(names.len());
    for (i, n) in names.iter().enumerate() {
        let id = robot
            .parse_param(n)
            .map_err(|m| format!("{at}[{i}]: {m}"))?;
        if out.contains(&id) {
            return Err(format!("{at}[{i}]: \"{n}\" listed twice"));
        }
        out.push(id);
    }
    for (k, b) in robot.bodies.iter().enumerate() {
        let has = |p: SpatialParam| out.contains(&SpatialParamId::new(k, p));
        let com = SpatialParam::ALL
            .into_iter()
            .find(|p| p.is_com() && has(*p));
        if let Some(c) = com {
            let missing: Vec<_> = SpatialParam::ALL
                .into_iter()
                .filter(|p| p.is_inertia() && !has(*p))
                .map(|p| format!("{}.{}", b.name, p.name()))
                .collect();
            if !missing.is_empty() {
                return Err(format!(
                    "{at}: \"{}.{}\" is estimated, so the inertia about the CoM moves with it: \
                     estimate {} too",
                    b.name,
                    c.name(),
                    missing.join(", ")
                ));
            }
        }
    }
    Ok(out)
}
