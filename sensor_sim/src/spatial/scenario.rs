//! Spatial scenario files (`kind = "spatial"`, docs/SCENARIOS.md "Spatial scenarios"): the true
//! robot in the spatial model-file form, the initial state, the commanded forces, an optional
//! capture of a tumbling payload and fuel burn, seeded sensor noise, and the a-priori model the
//! estimator starts from.

use super::dynamics::{MassProperties, Payload, SpatialChain, SpatialState};
use crate::forcing::Profile;
use crate::scenario::{bounded, profile, RawForce, ScenarioError, MAX_ABS_FORCE};
use glam::{DQuat, DVec3};
use serde::Deserialize;
use shared_types::spatial::{
    check_inertia, RawSpatialBody, RawSpatialPostCapture, SpatialModelFile, SpatialParamId,
    SpatialRobot, SPATIAL_MAX_DOF,
};
use shared_types::NoiseConfig;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialScenario {
    pub kind: String,
    pub name: String,
    pub duration: f64,
    #[serde(default = "default_step")]
    pub rk4_step: f64,
    #[serde(default = "default_rate")]
    pub output_rate: f64,
    pub robot: RawSpatialRobot,
    #[serde(default)]
    pub initial: RawSpatialInitial,
    #[serde(default)]
    pub forces: Vec<RawForce>,
    pub capture: Option<RawSpatialCapture>,
    pub fuel_burn: Option<RawSpatialFuelBurn>,
    pub noise: Option<RawSpatialNoise>,
    pub estimator: RawSpatialScenarioEstimator,
}

fn default_step() -> f64 {
    0.001
}
fn default_rate() -> f64 {
    100.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialRobot {
    pub name: Option<String>,
    pub bodies: Vec<RawSpatialBody>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialInitial {
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub position: Option<[f64; 3]>,
    /// `[qw, qx, qy, qz]`
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub attitude: Option<[f64; 4]>,
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub velocity: Option<[f64; 3]>,
    /// base angular velocity, base axes (rad/s)
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub omega: Option<[f64; 3]>,
    pub q: Option<Vec<f64>>,
    pub dq: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialCapture {
    pub time: f64,
    pub mass: f64,
    /// payload CoM in the last body's frame at the grasp
    #[serde(deserialize_with = "shared_types::serde_arrays::array")]
    pub com: [f64; 3],
    /// payload inertia about its CoM, last body's axes at the grasp
    #[serde(deserialize_with = "shared_types::serde_arrays::array")]
    pub inertia: [f64; 6],
    /// payload CoM velocity just before capture (inertial)
    #[serde(default, deserialize_with = "shared_types::serde_arrays::array")]
    pub velocity: [f64; 3],
    /// payload angular velocity just before capture (inertial): the tumble
    #[serde(default, deserialize_with = "shared_types::serde_arrays::array")]
    pub omega: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialFuelBurn {
    pub start: f64,
    pub end: f64,
    pub base_mass: f64,
    #[serde(deserialize_with = "shared_types::serde_arrays::array")]
    pub base_inertia: [f64; 6],
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialNoise {
    #[serde(default)]
    pub seed: u64,
    /// m on x, y, z
    #[serde(default)]
    pub position_sd: f64,
    /// rad, small rotation vector in base axes
    #[serde(default)]
    pub attitude_sd: f64,
    /// rad on q1..qn
    #[serde(default)]
    pub joint_sd: f64,
    /// m/s on vx, vy, vz
    #[serde(default)]
    pub velocity_sd: f64,
    /// rad/s on wx, wy, wz, dq1..dqn
    #[serde(default)]
    pub rate_sd: f64,
    /// m/s^2 on ax, ay, az
    #[serde(default)]
    pub accel_sd: f64,
    /// rad/s^2 on dwx, dwy, dwz, ddq1..ddqn
    #[serde(default)]
    pub angular_accel_sd: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpatialScenarioEstimator {
    pub estimate: Vec<String>,
    pub p0: f64,
    pub forgetting: f64,
    #[serde(default)]
    pub prior: BTreeMap<String, f64>,
    /// the prior model's `[estimator] method` (absent: rls)
    #[serde(default)]
    pub method: Option<shared_types::EstimationMethod>,
    pub noise: Option<NoiseConfig>,
    pub post_capture: Option<RawSpatialPostCapture>,
}

/// Seeded Gaussian sensor noise (1-sigma per group).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SpatialNoise {
    pub seed: u64,
    pub position: f64,
    pub attitude: f64,
    pub joint: f64,
    pub velocity: f64,
    pub rate: f64,
    pub accel: f64,
    pub angular_accel: f64,
}

/// A validated spatial scenario.
#[derive(Debug, Clone)]
pub struct SpatialScenario {
    pub name: String,
    pub duration: f64,
    pub rk4_step: f64,
    pub output_rate: f64,
    /// the true robot at t = 0
    pub robot: SpatialRobot,
    pub initial: SpatialState,
    pub forces: Vec<(usize, Profile)>,
    pub capture: Option<(f64, Payload)>,
    /// (start, end, base mass and inertia at the end)
    pub fuel_burn: Option<(f64, f64, MassProperties)>,
    pub noise: Option<SpatialNoise>,
    /// what the estimator loads: the true robot with the priors applied
    pub prior_model: SpatialModelFile,
}

/// The generalized-force index of a spatial channel (`fx`..`mz`, `tau1`..`taun`).
pub fn spatial_channel(channel: &str, n_links: usize) -> Option<usize> {
    const BASE: [&str; 6] = ["fx", "fy", "fz", "mx", "my", "mz"];
    if let Some(i) = BASE.iter().position(|b| *b == channel) {
        return Some(i);
    }
    let k: usize = channel.strip_prefix("tau")?.parse().ok()?;
    (1..=n_links).contains(&k).then_some(5 + k)
}

fn vec3(at: &str, v: [f64; 3], max: f64) -> Result<DVec3, String> {
    for (i, x) in v.iter().enumerate() {
        bounded(&format!("{at}[{i}]"), *x, max)?;
    }
    Ok(DVec3::from_array(v))
}

fn joint_list(at: &str, v: &Option<Vec<f64>>, n: usize) -> Result<Vec<f64>, String> {
    match v {
        None => Ok(vec![0.0; n]),
        Some(v) if v.len() != n => Err(format!(
            "{at}: {} values given, the robot has {n} joints",
            v.len()
        )),
        Some(v) => v
            .iter()
            .enumerate()
            .map(|(i, x)| bounded(&format!("{at}[{i}]"), *x, 1.0e3))
            .collect(),
    }
}

impl SpatialScenario {
    pub fn load(path: &Path) -> Result<SpatialScenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        SpatialScenario::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<SpatialScenario, ScenarioError> {
        let raw: RawSpatialScenario = toml::from_str(text).map_err(|e| ScenarioError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        SpatialScenario::from_raw(raw).map_err(|message| ScenarioError::Invalid {
            path: path.to_path_buf(),
            message,
        })
    }

    pub fn from_raw(raw: RawSpatialScenario) -> Result<SpatialScenario, String> {
        if raw.kind != "spatial" {
            return Err(format!(
                "kind = \"{}\": a spatial scenario has kind = \"spatial\"",
                raw.kind
            ));
        }
        let duration = bounded("duration", raw.duration, 1.0e7)?;
        let rk4_step = bounded("rk4_step", raw.rk4_step, 1.0)?;
        let output_rate = bounded("output_rate", raw.output_rate, 1.0e6)?;
        if duration <= 0.0 || rk4_step <= 0.0 || output_rate <= 0.0 {
            return Err(format!(
                "duration = {duration}, rk4_step = {rk4_step}, output_rate = {output_rate}: must all be positive"
            ));
        }
        let per_output = 1.0 / (output_rate * rk4_step);
        if !(1.0..=1.0e9).contains(&per_output.round()) {
            return Err(format!(
                "output_rate = {output_rate} Hz: the output period is {per_output:e} rk4_step = {rk4_step} s \
                 steps; it must be 1 to 1e9 steps"
            ));
        }
        if (per_output - per_output.round()).abs() > 1e-9 * per_output {
            return Err(format!(
                "output_rate = {output_rate}: 1 / output_rate must be a whole number of rk4_step = {rk4_step} s"
            ));
        }
        let name = raw.robot.name.clone().unwrap_or_else(|| raw.name.clone());
        let robot =
            SpatialRobot::from_raw(name, &raw.robot.bodies).map_err(|m| format!("robot.{m}"))?;
        let n = robot.n_links();
        let mut initial = SpatialState::at_rest();
        let i = &raw.initial;
        initial.position = vec3("initial.position", i.position.unwrap_or_default(), 1.0e6)?;
        if let Some(a) = i.attitude {
            let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !norm.is_finite() || (norm - 1.0).abs() > 1e-6 {
                return Err(format!(
                    "initial.attitude = {a:?}: must be a unit quaternion [qw, qx, qy, qz] (norm {norm})"
                ));
            }
            initial.attitude = DQuat::from_xyzw(a[1], a[2], a[3], a[0]).normalize();
        }
        let v = vec3("initial.velocity", i.velocity.unwrap_or_default(), 1.0e4)?;
        let w = vec3("initial.omega", i.omega.unwrap_or_default(), 1.0e2)?;
        initial.u[..3].copy_from_slice(&v.to_array());
        initial.u[3..6].copy_from_slice(&w.to_array());
        let q = joint_list("initial.q", &i.q, n)?;
        let dq = joint_list("initial.dq", &i.dq, n)?;
        initial.q[..n].copy_from_slice(&q);
        initial.u[6..6 + n].copy_from_slice(&dq);

        let mut forces = Vec::new();
        for (k, f) in raw.forces.iter().enumerate() {
            let at = format!("forces[{k}]");
            let channel = match f {
                RawForce::Constant { channel, .. }
                | RawForce::Step { channel, .. }
                | RawForce::Sines { channel, .. } => channel,
            };
            let dof = spatial_channel(channel, n).ok_or_else(|| {
                format!(
                    "{at}.channel = \"{channel}\": unknown channel (use fx, fy, fz, mx, my, mz or tau1..tau{n})"
                )
            })?;
            forces.push((dof, profile(f, &at)?));
        }

        let last_row_t = (duration * output_rate).floor() / output_rate;
        let capture = match &raw.capture {
            None => None,
            Some(c) => {
                let t = bounded("capture.time", c.time, 1.0e7)?;
                if t <= 0.0 || t > last_row_t {
                    return Err(format!(
                        "capture.time = {t}: must be in (0, {last_row_t}] (the last row's t)"
                    ));
                }
                if !(c.mass.is_finite() && c.mass > 0.0 && c.mass <= 1.0e8) {
                    return Err(format!("capture.mass = {}: must be positive", c.mass));
                }
                check_inertia("capture", "inertia", c.inertia)?;
                Some((
                    t,
                    Payload {
                        properties: MassProperties::new(
                            c.mass,
                            vec3("capture.com", c.com, 1.0e3)?.to_array(),
                            c.inertia,
                        ),
                        velocity: vec3("capture.velocity", c.velocity, 1.0e4)?,
                        omega: vec3("capture.omega", c.omega, 1.0e2)?,
                    },
                ))
            }
        };
        let fuel_burn = match &raw.fuel_burn {
            None => None,
            Some(b) => {
                let (s, e) = (
                    bounded("fuel_burn.start", b.start, 1.0e7)?,
                    bounded("fuel_burn.end", b.end, 1.0e7)?,
                );
                if !(s >= 0.0 && e > s) {
                    return Err(format!(
                        "fuel_burn.start = {s}, end = {e}: need 0 <= start < end"
                    ));
                }
                if !(b.base_mass.is_finite() && b.base_mass > 0.0) {
                    return Err(format!(
                        "fuel_burn.base_mass = {}: must be positive",
                        b.base_mass
                    ));
                }
                check_inertia("fuel_burn", "base_inertia", b.base_inertia)?;
                let com = robot.bodies[0].com;
                Some((s, e, MassProperties::new(b.base_mass, com, b.base_inertia)))
            }
        };
        let noise = match &raw.noise {
            None => None,
            Some(n) => {
                let sds = [
                    ("position_sd", n.position_sd),
                    ("attitude_sd", n.attitude_sd),
                    ("joint_sd", n.joint_sd),
                    ("velocity_sd", n.velocity_sd),
                    ("rate_sd", n.rate_sd),
                    ("accel_sd", n.accel_sd),
                    ("angular_accel_sd", n.angular_accel_sd),
                ];
                for (key, v) in sds {
                    if !(v.is_finite() && (0.0..=1.0e3).contains(&v)) {
                        return Err(format!("noise.{key} = {v}: must be in [0, 1e3]"));
                    }
                }
                Some(SpatialNoise {
                    seed: n.seed,
                    position: n.position_sd,
                    attitude: n.attitude_sd,
                    joint: n.joint_sd,
                    velocity: n.velocity_sd,
                    rate: n.rate_sd,
                    accel: n.accel_sd,
                    angular_accel: n.angular_accel_sd,
                })
            }
        };
        let prior_model = prior_model(&robot, &raw.estimator)?;
        if prior_model.estimator.post_capture.is_some() && capture.is_none() {
            return Err("estimator.post_capture: only allowed with a [capture]".into());
        }
        Ok(SpatialScenario {
            name: raw.name,
            duration,
            rk4_step,
            output_rate,
            robot,
            initial,
            forces,
            capture,
            fuel_burn,
            noise,
            prior_model,
        })
    }

    /// The generalized forces commanded at t.
    pub fn forces_at(&self, t: f64) -> [f64; SPATIAL_MAX_DOF] {
        let mut out = [0.0; SPATIAL_MAX_DOF];
        for (dof, p) in &self.forces {
            out[*dof] += p.value(t);
        }
        out
    }

    /// The chain's mass properties at t: `chain` with the base ramped by the fuel burn.
    pub fn chain_at(&self, chain: &SpatialChain, t: f64) -> SpatialChain {
        let mut c = chain.clone();
        if let Some((s, e, end)) = &self.fuel_burn {
            let f = ((t - s) / (e - s)).clamp(0.0, 1.0);
            let b0 = MassProperties::new(
                self.robot.bodies[0].mass,
                self.robot.bodies[0].com,
                self.robot.bodies[0].inertia,
            );
            c.bodies[0] = MassProperties {
                mass: b0.mass + f * (end.mass - b0.mass),
                com: b0.com,
                inertia: b0.inertia + (end.inertia - b0.inertia) * f,
            };
        }
        c
    }
}

fn prior_model(
    robot: &SpatialRobot,
    e: &RawSpatialScenarioEstimator,
) -> Result<SpatialModelFile, String> {
    let mut prior = robot.clone();
    for (name, &v) in &e.prior {
        let id: SpatialParamId = robot
            .parse_param(name)
            .map_err(|m| format!("estimator.prior.\"{name}\": {m}"))?;
        bounded(
            &format!("estimator.prior.\"{name}\""),
            v,
            MAX_ABS_FORCE * 1e6,
        )?;
        prior.bodies[id.body].set_param(id.param, v);
    }
    // the model file's own validation (names, physical inertia, estimate lists)
    let raw = shared_types::spatial::RawSpatialModelFile {
        kind: "spatial".into(),
        name: prior.name.clone(),
        bodies: prior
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
                tool: (k == robot.n_links()).then_some(b.tool),
            })
            .collect(),
        estimator: shared_types::spatial::RawSpatialEstimator {
            estimate: e.estimate.clone(),
            p0: e.p0,
            forgetting: e.forgetting,
            gripper_debounce_samples: None,
            method: e.method,
            noise: e.noise,
            post_capture: e.post_capture.clone(),
        },
    };
    SpatialModelFile::from_raw(raw).map_err(|m| format!("estimator (prior model): {m}"))
}
