//! The scenario file (TOML, documented key by key in `docs/SCENARIOS.md`): the true robot,
//! its initial state, the commanded forces, an optional capture and fuel burn, sensor noise
//! and the a-priori model handed to the estimator.
//!
//! Parsing is two-staged like the model file: serde reads the raw file (unknown keys are
//! rejected), then [`Scenario::from_raw`] checks every value and names the offending field.

use crate::capture::Payload;
use crate::dynamics::Dof;
use crate::forcing::{channel_dof, ForceSchedule, Profile, Sine};
use crate::sensors::{NoiseModel, SensorSds, STANDARD_GRAVITY};
use serde::Deserialize;
use shared_types::{
    ModelFile, RawBody, RawEstimator, RawModelFile, RawPostCapture, RobotModel, BASE_DOF,
    MAX_ABS_IZZ, MAX_ABS_MASS, MAX_DOF,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Default RK4 step (s).
pub const DEFAULT_RK4_STEP: f64 = 1.0e-3;
/// Default output rate (Hz): the paper's 100 Hz sampling.
pub const DEFAULT_OUTPUT_RATE: f64 = 100.0;
/// Largest number of RK4 steps one scenario may ask for.
pub const MAX_RK4_STEPS: f64 = 1.0e9;
/// Largest accepted |force| or |torque| (N, N m).
pub const MAX_ABS_FORCE: f64 = 1.0e6;
/// Largest accepted |initial position| (m) and |initial rate| (m/s, rad/s).
pub const MAX_ABS_STATE: f64 = 1.0e6;
/// Default lever arm (m) converting the linear accelerometer SD to an angular one (*assumed*).
pub const DEFAULT_ACCEL_LEVER_ARM: f64 = 1.0;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: String,
    pub duration: f64,
    pub rk4_step: Option<f64>,
    pub output_rate: Option<f64>,
    /// Zero-order hold of the commanded forces (s): each value applied from its instant for
    /// this long. Absent: the forces vary smoothly within every RK4 step.
    pub force_hold_s: Option<f64>,
    pub robot: RawRobot,
    #[serde(default)]
    pub initial: RawInitial,
    #[serde(default)]
    pub forces: Vec<RawForce>,
    pub capture: Option<RawCapture>,
    pub fuel_burn: Option<RawFuelBurn>,
    pub noise: Option<RawNoise>,
    pub estimator: RawScenarioEstimator,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    pub name: Option<String>,
    pub bodies: Vec<RawBody>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawInitial {
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub base: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub base_rate: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub base_deg: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub base_rate_deg: Option<[f64; 3]>,
    pub q: Option<Vec<f64>>,
    pub q_deg: Option<Vec<f64>>,
    pub dq: Option<Vec<f64>>,
    pub dq_deg: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RawForce {
    Constant {
        channel: String,
        value: f64,
    },
    Step {
        channel: String,
        at: f64,
        #[serde(default)]
        before: f64,
        after: f64,
    },
    Sines {
        channel: String,
        #[serde(default)]
        offset: f64,
        terms: Vec<RawSine>,
    },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSine {
    pub amplitude: f64,
    pub frequency_hz: f64,
    #[serde(default)]
    pub phase_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCapture {
    pub time: f64,
    pub mass: f64,
    pub izz: f64,
    #[serde(deserialize_with = "shared_types::serde_arrays::array")]
    pub com: [f64; 2],
    #[serde(default, deserialize_with = "shared_types::serde_arrays::option_array")]
    pub velocity: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFuelBurn {
    pub start: f64,
    pub end: f64,
    pub base_mass: f64,
    pub base_izz: f64,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    pub seed: u64,
    pub resolver_sd_deg: Option<f64>,
    pub tachometer_sd_deg_s: Option<f64>,
    pub accel_sd_ug: Option<f64>,
    pub accel_lever_arm: Option<f64>,
    pub accel_linear_sd: Option<f64>,
    pub accel_angular_sd: Option<f64>,
    pub nav_position_sd: Option<f64>,
    pub nav_angle_sd_deg: Option<f64>,
    pub nav_velocity_sd: Option<f64>,
    pub nav_rate_sd_deg_s: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenarioEstimator {
    pub estimate: Vec<String>,
    pub p0: f64,
    pub forgetting: f64,
    /// Handed to the estimator's model as `[estimator] method` and `[estimator.noise]`
    /// (INTERFACE.md, Extensions).
    pub method: Option<shared_types::EstimationMethod>,
    /// What the model's `[estimator] force_hold_s` says; default: the scenario's own
    /// `force_hold_s` (give it only to tell the estimator something else than what was
    /// simulated).
    pub force_hold_s: Option<f64>,
    pub noise: Option<shared_types::NoiseConfig>,
    pub prefilter: Option<shared_types::PrefilterConfig>,
    /// Handed to the estimator's model as `[estimator.sensor_range]`.
    pub sensor_range: Option<shared_types::SensorRange>,
    #[serde(default)]
    pub prior: BTreeMap<String, f64>,
    #[serde(default, deserialize_with = "shared_types::serde_arrays::map_array")]
    pub prior_com: BTreeMap<String, [f64; 2]>,
    pub post_capture: Option<RawPostCapture>,
}

/// The capture event, snapped to the RK4 grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureEvent {
    /// requested capture time t_c (s)
    pub time: f64,
    /// index of the first RK4 step time >= t_c: the capture happens at `step * rk4_step`
    pub step: u64,
    pub payload: Payload,
}

/// Linear ramp of the base mass and izz between `start` and `end` (fuel burnt).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuelBurn {
    pub start: f64,
    pub end: f64,
    pub base_mass: f64,
    pub base_izz: f64,
}

impl FuelBurn {
    /// Base mass and izz at `t`, ramping linearly from `(m0, i0)` to the final values.
    pub fn base_at(&self, t: f64, m0: f64, i0: f64) -> (f64, f64) {
        let f = ((t - self.start) / (self.end - self.start)).clamp(0.0, 1.0);
        (
            m0 + f * (self.base_mass - m0),
            i0 + f * (self.base_izz - i0),
        )
    }
}

/// The zero-order hold of the forces, on the RK4 grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceHold {
    /// hold length (s)
    pub seconds: f64,
    /// RK4 steps per hold: over steps `k * steps .. (k + 1) * steps` the forces are those of
    /// the instant `k * steps * rk4_step`
    pub steps: u64,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub path: PathBuf,
    pub name: String,
    pub duration: f64,
    pub rk4_step: f64,
    pub output_rate: f64,
    /// RK4 steps between two output rows
    pub steps_per_output: u64,
    /// output rows, the first at t = 0
    pub n_outputs: u64,
    /// the true robot at t = 0
    pub robot: RobotModel,
    pub initial_q: Dof,
    pub initial_dq: Dof,
    pub forces: ForceSchedule,
    /// `force_hold_s`: the forces applied as a zero-order hold; None: smooth
    pub force_hold: Option<ForceHold>,
    pub capture: Option<CaptureEvent>,
    pub fuel_burn: Option<FuelBurn>,
    pub noise: NoiseModel,
    prior: ModelFile,
}

/// Failure to load a scenario; the message names the file and the offending field and value.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("scenario file {path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("scenario file {path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("scenario file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

fn finite(field: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{field} = {v}: must be a finite number"))
    }
}

fn positive(field: &str, v: f64, max: f64) -> Result<f64, String> {
    finite(field, v)?;
    if v <= 0.0 {
        return Err(format!("{field} = {v}: must be positive"));
    }
    if v > max {
        return Err(format!("{field} = {v}: implausibly large (limit {max:e})"));
    }
    Ok(v)
}

pub(crate) fn bounded(field: &str, v: f64, max: f64) -> Result<f64, String> {
    finite(field, v)?;
    if v.abs() > max {
        return Err(format!("{field} = {v}: implausibly large (limit {max:e})"));
    }
    Ok(v)
}

fn sd(field: &str, v: Option<f64>, scale: f64) -> Result<f64, String> {
    match v {
        None => Ok(0.0),
        Some(v) => {
            finite(field, v)?;
            if v < 0.0 {
                return Err(format!("{field} = {v}: a standard deviation must be >= 0"));
            }
            if v > 1.0e6 {
                return Err(format!("{field} = {v}: implausibly large (limit 1e6)"));
            }
            Ok(v * scale)
        }
    }
}

/// One of two alternative keys (SI or degrees), at most one given.
fn one_of<T: Clone>(
    si: &Option<T>,
    deg: &Option<T>,
    si_name: &str,
    deg_name: &str,
) -> Result<Option<(T, bool)>, String> {
    match (si, deg) {
        (Some(_), Some(_)) => Err(format!(
            "{si_name} and {deg_name} both given; give one of them"
        )),
        (Some(v), None) => Ok(Some((v.clone(), false))),
        (None, Some(v)) => Ok(Some((v.clone(), true))),
        (None, None) => Ok(None),
    }
}

fn scale(v: f64, deg: bool) -> f64 {
    if deg {
        v.to_radians()
    } else {
        v
    }
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Scenario::parse(&text, path)
    }

    /// Parses and validates TOML text; `path` names the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        Scenario::from_raw(raw, path).map_err(|message| ScenarioError::Invalid {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Validates every value of a raw scenario.
    pub fn from_raw(raw: RawScenario, path: &Path) -> Result<Scenario, String> {
        if raw.name.trim().is_empty() {
            return Err("name: must not be empty".into());
        }
        let duration = positive("duration", raw.duration, 1.0e7)?;
        let rk4_step = positive("rk4_step", raw.rk4_step.unwrap_or(DEFAULT_RK4_STEP), 1.0)?;
        let output_rate = positive(
            "output_rate",
            raw.output_rate.unwrap_or(DEFAULT_OUTPUT_RATE),
            1.0e6,
        )?;
        if duration / rk4_step > MAX_RK4_STEPS {
            return Err(format!(
                "duration = {duration} s at rk4_step = {rk4_step} s: more than {MAX_RK4_STEPS:e} steps"
            ));
        }
        let ratio = 1.0 / (output_rate * rk4_step);
        if !ratio.is_finite() || ratio > MAX_RK4_STEPS {
            // else the saturating cast below silently gives u64::MAX steps per output row
            return Err(format!(
                "output_rate = {output_rate} Hz: the output period is {ratio} rk4_step = \
                 {rk4_step} s steps, more than {MAX_RK4_STEPS:e}"
            ));
        }
        let steps_per_output = ratio.round();
        if steps_per_output < 1.0 || (ratio - steps_per_output).abs() > 1e-6 * ratio {
            return Err(format!(
                "output_rate = {output_rate} Hz: the output period 1/output_rate must be a whole \
                 number of rk4_step = {rk4_step} s steps (it is {ratio} steps)"
            ));
        }
        let steps_per_output = steps_per_output as u64;
        let force_hold = match raw.force_hold_s {
            None => None,
            Some(h) => Some(force_hold(h, rk4_step, steps_per_output)?),
        };
        let n_outputs = (duration * output_rate + 1e-9).floor() as u64 + 1;
        let t_last = (n_outputs - 1) as f64 / output_rate;

        let robot_name = raw.robot.name.clone().unwrap_or_else(|| raw.name.clone());
        let robot = RobotModel::from_raw(robot_name, &raw.robot.bodies, "robot.bodies")?;
        let n_links = robot.n_links();

        let (initial_q, initial_dq) = initial_state(&raw.initial, n_links)?;

        let mut forces = ForceSchedule::default();
        for (i, f) in raw.forces.iter().enumerate() {
            forces.entries.push(force(f, i, n_links)?);
        }

        let capture = match &raw.capture {
            None => None,
            Some(c) => {
                let time = positive("capture.time", c.time, 1.0e7)?;
                if time > t_last {
                    return Err(format!(
                        "capture.time = {time} s: after the last output row (t = {t_last} s)"
                    ));
                }
                let step = (time / rk4_step - 1e-9).ceil().max(0.0) as u64;
                let mass = positive("capture.mass", c.mass, MAX_ABS_MASS)?;
                let izz = positive("capture.izz", c.izz, MAX_ABS_IZZ)?;
                let com = [
                    bounded("capture.com[0]", c.com[0], 1.0e3)?,
                    bounded("capture.com[1]", c.com[1], 1.0e3)?,
                ];
                let v = c.velocity.unwrap_or([0.0; 3]);
                for (i, x) in v.iter().enumerate() {
                    bounded(&format!("capture.velocity[{i}]"), *x, MAX_ABS_STATE)?;
                }
                Some(CaptureEvent {
                    time,
                    step,
                    payload: Payload {
                        mass,
                        izz,
                        com,
                        velocity: v,
                    },
                })
            }
        };

        let fuel_burn = match &raw.fuel_burn {
            None => None,
            Some(b) => {
                let start = finite("fuel_burn.start", b.start)?;
                if start < 0.0 {
                    return Err(format!("fuel_burn.start = {start} s: must be >= 0"));
                }
                let end = finite("fuel_burn.end", b.end)?;
                if end <= start {
                    return Err(format!(
                        "fuel_burn.end = {end} s: must be after fuel_burn.start = {start} s"
                    ));
                }
                Some(FuelBurn {
                    start,
                    end,
                    base_mass: positive("fuel_burn.base_mass", b.base_mass, MAX_ABS_MASS)?,
                    base_izz: positive("fuel_burn.base_izz", b.base_izz, MAX_ABS_IZZ)?,
                })
            }
        };

        let noise = match &raw.noise {
            None => NoiseModel::none(0),
            Some(n) => NoiseModel::from_sensors(n_links, &sensor_sds(n)?),
        };

        let prior = prior_model(&raw, &robot, force_hold.map(|h| h.seconds))?;
        if prior.estimator.post_capture.is_some() && capture.is_none() {
            return Err(
                "estimator.post_capture given but the scenario has no [capture] event".into(),
            );
        }

        Ok(Scenario {
            path: path.to_path_buf(),
            name: raw.name,
            duration,
            rk4_step,
            output_rate,
            steps_per_output,
            n_outputs,
            robot,
            initial_q,
            initial_dq,
            forces,
            force_hold,
            capture,
            fuel_burn,
            noise,
            prior,
        })
    }

    /// The a-priori model the estimator starts from (what `model.toml` holds): the true robot
    /// with the `[estimator] prior` / `prior_com` overrides and the `[estimator]` section.
    pub fn prior_model(&self) -> ModelFile {
        self.prior.clone()
    }

    /// Time of the output row `i` (s).
    pub fn output_time(&self, i: u64) -> f64 {
        i as f64 / self.output_rate
    }
}

/// `force_hold_s`: a whole number of RK4 steps (each step sees one held value), and a whole
/// number of holds per output period (every sample instant starts a hold, so the logged forces
/// are the applied ones).
fn force_hold(h: f64, rk4_step: f64, steps_per_output: u64) -> Result<ForceHold, String> {
    let h = positive("force_hold_s", h, shared_types::MAX_FORCE_HOLD_S)?;
    let steps = (h / rk4_step).round();
    if steps < 1.0 || (h / rk4_step - steps).abs() > 1e-6 * steps {
        return Err(format!(
            "force_hold_s = {h} s: must be a whole number of rk4_step = {rk4_step} s steps \
             (it is {} steps)",
            h / rk4_step
        ));
    }
    let steps = steps as u64;
    if steps_per_output % steps != 0 {
        return Err(format!(
            "force_hold_s = {h} s: the output period ({steps_per_output} rk4 steps) must be a \
             whole number of holds ({steps} rk4 steps each), so that every sample instant \
             starts a hold"
        ));
    }
    Ok(ForceHold { seconds: h, steps })
}

fn initial_state(ini: &RawInitial, n_links: usize) -> Result<(Dof, Dof), String> {
    let mut q = [0.0; MAX_DOF];
    let mut dq = [0.0; MAX_DOF];
    let base = one_of(&ini.base, &ini.base_deg, "initial.base", "initial.base_deg")?;
    if let Some((b, deg)) = base {
        let name = if deg {
            "initial.base_deg"
        } else {
            "initial.base"
        };
        for i in 0..3 {
            let v = bounded(&format!("{name}[{i}]"), b[i], MAX_ABS_STATE)?;
            q[i] = if i == 2 { scale(v, deg) } else { v };
        }
    }
    let rate = one_of(
        &ini.base_rate,
        &ini.base_rate_deg,
        "initial.base_rate",
        "initial.base_rate_deg",
    )?;
    if let Some((b, deg)) = rate {
        let name = if deg {
            "initial.base_rate_deg"
        } else {
            "initial.base_rate"
        };
        for i in 0..3 {
            let v = bounded(&format!("{name}[{i}]"), b[i], MAX_ABS_STATE)?;
            dq[i] = if i == 2 { scale(v, deg) } else { v };
        }
    }
    let joints = [
        (
            one_of(&ini.q, &ini.q_deg, "initial.q", "initial.q_deg")?,
            "q",
            &mut q,
        ),
        (
            one_of(&ini.dq, &ini.dq_deg, "initial.dq", "initial.dq_deg")?,
            "dq",
            &mut dq,
        ),
    ];
    for (given, key, out) in joints {
        let Some((v, deg)) = given else { continue };
        let name = format!("initial.{key}{}", if deg { "_deg" } else { "" });
        if v.len() != n_links {
            return Err(format!(
                "{name}: {} values given; the robot has {n_links} joints",
                v.len()
            ));
        }
        for (k, x) in v.iter().enumerate() {
            let x = bounded(&format!("{name}[{k}]"), *x, MAX_ABS_STATE)?;
            out[BASE_DOF + k] = scale(x, deg);
        }
    }
    Ok((q, dq))
}

fn force(f: &RawForce, i: usize, n_links: usize) -> Result<(usize, Profile), String> {
    let at = format!("forces[{i}]");
    let channel = match f {
        RawForce::Constant { channel, .. }
        | RawForce::Step { channel, .. }
        | RawForce::Sines { channel, .. } => channel,
    };
    let dof = channel_dof(channel, n_links).ok_or_else(|| {
        format!(
            "{at}.channel = \"{channel}\": unknown channel (use fx, fy, torque_base or tau1..tau{n_links})"
        )
    })?;
    Ok((dof, profile(f, &at)?))
}

/// The validated time profile of a `[[forces]]` entry (its channel is the caller's).
pub(crate) fn profile(f: &RawForce, at: &str) -> Result<Profile, String> {
    let profile = match f {
        RawForce::Constant { value, .. } => Profile::Constant {
            value: bounded(&format!("{at}.value"), *value, MAX_ABS_FORCE)?,
        },
        RawForce::Step {
            at: t,
            before,
            after,
            ..
        } => Profile::Step {
            at: bounded(&format!("{at}.at"), *t, 1.0e7)?,
            before: bounded(&format!("{at}.before"), *before, MAX_ABS_FORCE)?,
            after: bounded(&format!("{at}.after"), *after, MAX_ABS_FORCE)?,
        },
        RawForce::Sines { offset, terms, .. } => {
            if terms.is_empty() {
                return Err(format!("{at}.terms: empty; give at least one sine term"));
            }
            let mut out = Vec::with_capacity(terms.len());
            for (j, s) in terms.iter().enumerate() {
                let tat = format!("{at}.terms[{j}]");
                let frequency_hz = bounded(&format!("{tat}.frequency_hz"), s.frequency_hz, 1.0e4)?;
                if frequency_hz < 0.0 {
                    return Err(format!("{tat}.frequency_hz = {frequency_hz}: must be >= 0"));
                }
                out.push(Sine {
                    amplitude: bounded(&format!("{tat}.amplitude"), s.amplitude, MAX_ABS_FORCE)?,
                    frequency_hz,
                    phase: bounded(&format!("{tat}.phase_deg"), s.phase_deg, 1.0e6)?.to_radians(),
                });
            }
            Profile::Sines {
                offset: bounded(&format!("{at}.offset"), *offset, MAX_ABS_FORCE)?,
                terms: out,
            }
        }
    };
    Ok(profile)
}

fn sensor_sds(n: &RawNoise) -> Result<SensorSds, String> {
    let deg = 1.0_f64.to_radians();
    let lever = match n.accel_lever_arm {
        None => DEFAULT_ACCEL_LEVER_ARM,
        Some(l) => positive("noise.accel_lever_arm", l, 1.0e3)?,
    };
    let (accel_linear, accel_angular) = match n.accel_sd_ug {
        Some(ug) => {
            if n.accel_linear_sd.is_some() || n.accel_angular_sd.is_some() {
                return Err(
                    "noise.accel_sd_ug and noise.accel_linear_sd/accel_angular_sd both given; \
                     give one form"
                        .into(),
                );
            }
            let lin = sd("noise.accel_sd_ug", Some(ug), 1.0e-6 * STANDARD_GRAVITY)?;
            (lin, lin / lever)
        }
        None => {
            if n.accel_lever_arm.is_some() {
                return Err(format!(
                    "noise.accel_lever_arm = {lever}: only used with noise.accel_sd_ug"
                ));
            }
            (
                sd("noise.accel_linear_sd", n.accel_linear_sd, 1.0)?,
                sd("noise.accel_angular_sd", n.accel_angular_sd, 1.0)?,
            )
        }
    };
    Ok(SensorSds {
        seed: n.seed,
        resolver: sd("noise.resolver_sd_deg", n.resolver_sd_deg, deg)?,
        tachometer: sd("noise.tachometer_sd_deg_s", n.tachometer_sd_deg_s, deg)?,
        accel_linear,
        accel_angular,
        nav_position: sd("noise.nav_position_sd", n.nav_position_sd, 1.0)?,
        nav_angle: sd("noise.nav_angle_sd_deg", n.nav_angle_sd_deg, deg)?,
        nav_velocity: sd("noise.nav_velocity_sd", n.nav_velocity_sd, 1.0)?,
        nav_rate: sd("noise.nav_rate_sd_deg_s", n.nav_rate_sd_deg_s, deg)?,
    })
}

/// Builds and validates the a-priori model file from `[estimator]`.
fn prior_model(
    raw: &RawScenario,
    robot: &RobotModel,
    force_hold_s: Option<f64>,
) -> Result<ModelFile, String> {
    let e = &raw.estimator;
    let mut prior = robot.clone();
    for (name, &v) in &e.prior {
        let at = format!("estimator.prior.\"{name}\"");
        let id = robot.parse_param(name).map_err(|m| format!("{at}: {m}"))?;
        let max = match id.param {
            shared_types::BodyParam::Mass => MAX_ABS_MASS,
            shared_types::BodyParam::Izz => MAX_ABS_IZZ,
            shared_types::BodyParam::ComX | shared_types::BodyParam::ComY => {
                return Err(format!(
                    "{at}: a CoM guess goes into estimator.prior_com, not into prior"
                ))
            }
        };
        positive(&at, v, max)?;
        prior.bodies[id.body].set_param(id.param, v);
    }
    for (name, c) in &e.prior_com {
        let at = format!("estimator.prior_com.\"{name}\"");
        let k = robot
            .body_index(name)
            .ok_or_else(|| format!("{at}: unknown body \"{name}\""))?;
        for (i, x) in c.iter().enumerate() {
            bounded(&format!("{at}[{i}]"), *x, 1.0e3)?;
        }
        prior.bodies[k].com = *c;
    }
    let file = RawModelFile {
        name: prior.name.clone(),
        bodies: prior.bodies.iter().map(RawBody::from).collect(),
        estimator: RawEstimator {
            estimate: e.estimate.clone(),
            p0: e.p0,
            forgetting: e.forgetting,
            gripper_debounce_samples: None,
            method: e.method,
            force_hold_s: e.force_hold_s.or(force_hold_s),
            noise: e.noise,
            prefilter: e.prefilter,
            sensor_range: e.sensor_range,
            post_capture: e.post_capture.clone(),
        },
    };
    ModelFile::from_raw(file)
}
