//! Fixed-size `#[repr(C)]` message payloads for the shared-memory services (iceoryx2).
//!
//! One service per sensor, as on the real robot: resolver (joint angles), tachometer (joint
//! rates), accelerometer (joint and base accelerations), base navigation (base pose and rates),
//! actuator telemetry (applied joint torques, base forces, gripper state). Then the estimator's
//! estimates and info, the simulator's truth (evaluation runs only) and a status per process.
//!
//! Every message travels with a [`MsgHeader`] user header carrying its tick (sequence number)
//! and times. [`LAYOUT_VERSION`] is written into every header, into every payload's type name
//! and into a service attribute, so a process built against another layout is refused at
//! service open with a clear error. All sizes are fixed by [`crate::limits`]; the conversion
//! functions here are the only place where a [`Sample`] is split into or rebuilt from sensors.

use crate::limits::{BASE_DOF, MAX_BODIES, MAX_DOF, MAX_LINKS};
use crate::params::{BodyParam, ParamId, MAX_PARAMS, PARAMS_PER_BODY};
use crate::sample_log::Sample;
use crate::spatial::{
    SpatialParam, SpatialParamId, SpatialSample, SPATIAL_BASE_COORDS, SPATIAL_BASE_DOF,
    SPATIAL_MAX_BODIES, SPATIAL_MAX_LINKS, SPATIAL_MAX_PARAMS, SPATIAL_PARAMS_PER_BODY,
};
use iceoryx2::prelude::ZeroCopySend;

/// Version of every layout in this module. Bump on any change to a payload or the header.
/// 6: sized for spatial robots too (a robot-kind field in every sensor message and in the
/// info and truth, base arrays of 7 coordinates / 6 rates, 80 parameters).
pub const LAYOUT_VERSION: u32 = 7;

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// Joint entries of a sensor message: the longest chain, planar or spatial.
pub const WIRE_MAX_LINKS: usize = max(MAX_LINKS, SPATIAL_MAX_LINKS);
/// Base coordinates of [`BaseNav::pose`]: planar x, y, theta; spatial x, y, z, qw, qx, qy, qz.
pub const WIRE_BASE_COORDS: usize = max(BASE_DOF, SPATIAL_BASE_COORDS);
/// Base rates / accelerations / forces: planar 3, spatial 6.
pub const WIRE_BASE_DOF: usize = max(BASE_DOF, SPATIAL_BASE_DOF);
/// Reported parameters of an estimates / info message: planar 36, spatial 80.
pub const WIRE_MAX_PARAMS: usize = max(MAX_PARAMS, SPATIAL_MAX_PARAMS);
/// Bodies of a truth message.
pub const WIRE_MAX_BODIES: usize = max(MAX_BODIES, SPATIAL_MAX_BODIES);
/// Parameters per body of a truth message.
pub const WIRE_PARAMS_PER_BODY: usize = max(PARAMS_PER_BODY, SPATIAL_PARAMS_PER_BODY);
/// Words of [`Estimates::not_excited`].
pub const NOT_EXCITED_WORDS: usize = WIRE_MAX_PARAMS.div_ceil(64);

/// Longest UTF-8 name (parameter, model, process message) carried in a payload.
pub const NAME_LEN: usize = 48;

/// The user header of every message: sequence number and times.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.MsgHeader.v6")]
#[repr(C)]
pub struct MsgHeader {
    /// [`LAYOUT_VERSION`] of the sender.
    pub layout_version: u32,
    /// Which process sent it ([`ProcessKind`] as u32).
    pub source: u32,
    /// Sample index, from 0: the unit of determinism.
    pub tick: u64,
    /// Simulated (or logged) time of the tick, s.
    pub t: f64,
    /// Sender's CLOCK_MONOTONIC at publication, ns (system-wide on Linux: latencies between
    /// processes on one machine are differences of these).
    pub sent_ns: u64,
}

impl Default for MsgHeader {
    fn default() -> Self {
        MsgHeader {
            layout_version: LAYOUT_VERSION,
            source: 0,
            tick: 0,
            t: 0.0,
            sent_ns: 0,
        }
    }
}

/// The processes of the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ProcessKind {
    SensorSim = 1,
    Estimator = 2,
    GroundMonitor = 3,
}

impl ProcessKind {
    pub const fn name(self) -> &'static str {
        match self {
            ProcessKind::SensorSim => "sensor_sim",
            ProcessKind::Estimator => "estimator",
            ProcessKind::GroundMonitor => "ground_monitor",
        }
    }
    pub fn from_u32(v: u32) -> Option<ProcessKind> {
        match v {
            1 => Some(ProcessKind::SensorSim),
            2 => Some(ProcessKind::Estimator),
            3 => Some(ProcessKind::GroundMonitor),
            _ => None,
        }
    }
}

/// The five sensor streams; the discriminant is the stream's bit in completion masks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Sensor {
    Resolver = 0,
    Tachometer = 1,
    Accelerometer = 2,
    BaseNav = 3,
    Actuator = 4,
}

impl Sensor {
    pub const ALL: [Sensor; 5] = [
        Sensor::Resolver,
        Sensor::Tachometer,
        Sensor::Accelerometer,
        Sensor::BaseNav,
        Sensor::Actuator,
    ];
    /// Mask with every sensor's bit set.
    pub const ALL_MASK: u8 = 0b1_1111;
    pub const fn bit(self) -> u8 {
        1 << self as u8
    }
    pub const fn name(self) -> &'static str {
        match self {
            Sensor::Resolver => "resolver",
            Sensor::Tachometer => "tachometer",
            Sensor::Accelerometer => "accelerometer",
            Sensor::BaseNav => "base_nav",
            Sensor::Actuator => "actuator",
        }
    }
}

/// The robot a message describes: [`ModelKind`] on the wire (`u32`, 0 = planar so a zeroed
/// message is planar).
pub mod robot_kind {
    use crate::spatial::ModelKind;
    pub const PLANAR: u32 = 0;
    pub const SPATIAL: u32 = 1;
    pub const fn code(kind: ModelKind) -> u32 {
        match kind {
            ModelKind::Planar => PLANAR,
            ModelKind::Spatial => SPATIAL,
        }
    }
    pub const fn from_code(code: u32) -> Option<ModelKind> {
        match code {
            PLANAR => Some(ModelKind::Planar),
            SPATIAL => Some(ModelKind::Spatial),
            _ => None,
        }
    }
    pub const fn name(code: u32) -> &'static str {
        match code {
            PLANAR => "planar",
            SPATIAL => "spatial",
            _ => "unknown",
        }
    }
}

/// Resolvers: joint angles q1..qn (rad, unwrapped).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Resolver.v6")]
#[repr(C)]
pub struct Resolver {
    pub n_links: u32,
    /// [`robot_kind`] of the robot.
    pub robot: u32,
    pub angle: [f64; WIRE_MAX_LINKS],
}

/// Tachometers: joint rates dq1..dqn (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Tachometer.v6")]
#[repr(C)]
pub struct Tachometer {
    pub n_links: u32,
    /// [`robot_kind`] of the robot.
    pub robot: u32,
    pub rate: [f64; WIRE_MAX_LINKS],
}

/// Accelerometers: joint accelerations ddq1..ddqn (rad/s^2) and the base's: planar ddx, ddy,
/// ddtheta (the rest 0); spatial ax, ay, az, dwx, dwy, dwz.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Accelerometer.v6")]
#[repr(C)]
pub struct Accelerometer {
    pub n_links: u32,
    /// [`robot_kind`] of the robot.
    pub robot: u32,
    pub joint: [f64; WIRE_MAX_LINKS],
    pub base: [f64; WIRE_BASE_DOF],
}

/// Base navigation: planar pose x, y, theta (m, m, rad) and rates dx, dy, dtheta (the rest 0);
/// spatial pose x, y, z, qw, qx, qy, qz and rates vx, vy, vz, wx, wy, wz (INTERFACE.md).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.BaseNav.v6")]
#[repr(C)]
pub struct BaseNav {
    /// [`robot_kind`] of the robot.
    pub robot: u32,
    pub _pad: u32,
    pub pose: [f64; WIRE_BASE_COORDS],
    pub rate: [f64; WIRE_BASE_DOF],
}

/// Actuator telemetry: applied joint torques, base generalized forces (planar fx, fy,
/// torque_base, the rest 0; spatial fx, fy, fz, mx, my, mz), gripper state (1 = closed /
/// captured).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Actuator.v6")]
#[repr(C)]
pub struct Actuator {
    pub n_links: u32,
    /// [`robot_kind`] of the robot.
    pub robot: u32,
    pub gripper_closed: u8,
    pub _pad: [u8; 7],
    pub joint_torque: [f64; WIRE_MAX_LINKS],
    pub base_force: [f64; WIRE_BASE_DOF],
}

/// The five sensor messages of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    pub resolver: Resolver,
    pub tachometer: Tachometer,
    pub accelerometer: Accelerometer,
    pub base_nav: BaseNav,
    pub actuator: Actuator,
}

impl SensorFrame {
    /// Every value zero, for `n_links` links of a robot of kind `robot` ([`robot_kind`]).
    pub const fn zeroed(n_links: usize, robot: u32) -> SensorFrame {
        let n = n_links as u32;
        SensorFrame {
            resolver: Resolver {
                n_links: n,
                robot,
                angle: [0.0; WIRE_MAX_LINKS],
            },
            tachometer: Tachometer {
                n_links: n,
                robot,
                rate: [0.0; WIRE_MAX_LINKS],
            },
            accelerometer: Accelerometer {
                n_links: n,
                robot,
                joint: [0.0; WIRE_MAX_LINKS],
                base: [0.0; WIRE_BASE_DOF],
            },
            base_nav: BaseNav {
                robot,
                _pad: 0,
                pose: [0.0; WIRE_BASE_COORDS],
                rate: [0.0; WIRE_BASE_DOF],
            },
            actuator: Actuator {
                n_links: n,
                robot,
                gripper_closed: 0,
                _pad: [0; 7],
                joint_torque: [0.0; WIRE_MAX_LINKS],
                base_force: [0.0; WIRE_BASE_DOF],
            },
        }
    }
}

/// Splits a planar sample into what each sensor measures.
pub fn split_sample(s: &Sample) -> SensorFrame {
    let n = s.n_links.min(MAX_LINKS);
    let mut f = SensorFrame::zeroed(n, robot_kind::PLANAR);
    f.actuator.gripper_closed = u8::from(s.gripper);
    f.resolver.angle[..n].copy_from_slice(&s.q[BASE_DOF..BASE_DOF + n]);
    f.tachometer.rate[..n].copy_from_slice(&s.dq[BASE_DOF..BASE_DOF + n]);
    f.accelerometer.joint[..n].copy_from_slice(&s.ddq[BASE_DOF..BASE_DOF + n]);
    f.accelerometer.base[..BASE_DOF].copy_from_slice(&s.ddq[..BASE_DOF]);
    f.base_nav.pose[..BASE_DOF].copy_from_slice(&s.q[..BASE_DOF]);
    f.base_nav.rate[..BASE_DOF].copy_from_slice(&s.dq[..BASE_DOF]);
    f.actuator.joint_torque[..n].copy_from_slice(&s.tau[BASE_DOF..BASE_DOF + n]);
    f.actuator.base_force[..BASE_DOF].copy_from_slice(&s.tau[..BASE_DOF]);
    f
}

/// Splits a spatial sample into what each sensor measures (INTERFACE.md Extensions order).
pub fn split_spatial_sample(s: &SpatialSample) -> SensorFrame {
    const C: usize = SPATIAL_BASE_COORDS;
    const D: usize = SPATIAL_BASE_DOF;
    let n = s.n_links.min(SPATIAL_MAX_LINKS);
    let mut f = SensorFrame::zeroed(n, robot_kind::SPATIAL);
    f.actuator.gripper_closed = u8::from(s.gripper);
    f.resolver.angle[..n].copy_from_slice(&s.q[C..C + n]);
    f.tachometer.rate[..n].copy_from_slice(&s.dq[D..D + n]);
    f.accelerometer.joint[..n].copy_from_slice(&s.ddq[D..D + n]);
    f.accelerometer.base.copy_from_slice(&s.ddq[..D]);
    f.base_nav.pose.copy_from_slice(&s.q[..C]);
    f.base_nav.rate.copy_from_slice(&s.dq[..D]);
    f.actuator.joint_torque[..n].copy_from_slice(&s.tau[D..D + n]);
    f.actuator.base_force.copy_from_slice(&s.tau[..D]);
    f
}

/// A message that does not fit the robot it is meant for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MergeError {
    #[error("{sensor} message has n_links = {got}, the model has {expected}")]
    LinkCount {
        sensor: &'static str,
        got: u32,
        expected: usize,
    },
    #[error(
        "{sensor} message describes a robot of kind {got} ({}), the model is {}",
        robot_kind::name(*got),
        robot_kind::name(*expected)
    )]
    Robot {
        sensor: &'static str,
        got: u32,
        expected: u32,
    },
}

fn check_robot(sensor: Sensor, got: u32, expected: u32) -> Result<(), MergeError> {
    if got != expected {
        return Err(MergeError::Robot {
            sensor: sensor.name(),
            got,
            expected,
        });
    }
    Ok(())
}

fn check_links(
    sensor: Sensor,
    got: u32,
    expected: usize,
    max_links: usize,
) -> Result<usize, MergeError> {
    if got as usize != expected || expected > max_links {
        return Err(MergeError::LinkCount {
            sensor: sensor.name(),
            got,
            expected,
        });
    }
    Ok(expected)
}

/// The planar checks of a message: its robot kind, then its link count.
fn planar(sensor: Sensor, robot: u32, got: u32, s: &Sample) -> Result<usize, MergeError> {
    check_robot(sensor, robot, robot_kind::PLANAR)?;
    check_links(sensor, got, s.n_links, MAX_LINKS)
}

/// The spatial checks of a message: its robot kind, then its link count.
fn spatial(sensor: Sensor, robot: u32, got: u32, s: &SpatialSample) -> Result<usize, MergeError> {
    check_robot(sensor, robot, robot_kind::SPATIAL)?;
    check_links(sensor, got, s.n_links, SPATIAL_MAX_LINKS)
}

const SC: usize = SPATIAL_BASE_COORDS;
const SD: usize = SPATIAL_BASE_DOF;

impl Resolver {
    /// Writes the joint angles into `s` (which has the model's `n_links`).
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = planar(Sensor::Resolver, self.robot, self.n_links, s)?;
        s.q[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.angle[..n]);
        Ok(())
    }
    pub fn merge_into_spatial(&self, s: &mut SpatialSample) -> Result<(), MergeError> {
        let n = spatial(Sensor::Resolver, self.robot, self.n_links, s)?;
        s.q[SC..SC + n].copy_from_slice(&self.angle[..n]);
        Ok(())
    }
}

impl Tachometer {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = planar(Sensor::Tachometer, self.robot, self.n_links, s)?;
        s.dq[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.rate[..n]);
        Ok(())
    }
    pub fn merge_into_spatial(&self, s: &mut SpatialSample) -> Result<(), MergeError> {
        let n = spatial(Sensor::Tachometer, self.robot, self.n_links, s)?;
        s.dq[SD..SD + n].copy_from_slice(&self.rate[..n]);
        Ok(())
    }
}

impl Accelerometer {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = planar(Sensor::Accelerometer, self.robot, self.n_links, s)?;
        s.ddq[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.joint[..n]);
        s.ddq[..BASE_DOF].copy_from_slice(&self.base[..BASE_DOF]);
        Ok(())
    }
    pub fn merge_into_spatial(&self, s: &mut SpatialSample) -> Result<(), MergeError> {
        let n = spatial(Sensor::Accelerometer, self.robot, self.n_links, s)?;
        s.ddq[SD..SD + n].copy_from_slice(&self.joint[..n]);
        s.ddq[..SD].copy_from_slice(&self.base);
        Ok(())
    }
}

impl BaseNav {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        check_robot(Sensor::BaseNav, self.robot, robot_kind::PLANAR)?;
        s.q[..BASE_DOF].copy_from_slice(&self.pose[..BASE_DOF]);
        s.dq[..BASE_DOF].copy_from_slice(&self.rate[..BASE_DOF]);
        Ok(())
    }
    pub fn merge_into_spatial(&self, s: &mut SpatialSample) -> Result<(), MergeError> {
        check_robot(Sensor::BaseNav, self.robot, robot_kind::SPATIAL)?;
        s.q[..SC].copy_from_slice(&self.pose);
        s.dq[..SD].copy_from_slice(&self.rate);
        Ok(())
    }
}

impl Actuator {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = planar(Sensor::Actuator, self.robot, self.n_links, s)?;
        s.tau[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.joint_torque[..n]);
        s.tau[..BASE_DOF].copy_from_slice(&self.base_force[..BASE_DOF]);
        s.gripper = self.gripper_closed != 0;
        Ok(())
    }
    pub fn merge_into_spatial(&self, s: &mut SpatialSample) -> Result<(), MergeError> {
        let n = spatial(Sensor::Actuator, self.robot, self.n_links, s)?;
        s.tau[SD..SD + n].copy_from_slice(&self.joint_torque[..n]);
        s.tau[..SD].copy_from_slice(&self.base_force);
        s.gripper = self.gripper_closed != 0;
        Ok(())
    }
}

/// A fixed-capacity UTF-8 name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("space_robot.Name.v6")]
#[repr(C)]
pub struct Name {
    pub len: u32,
    pub bytes: [u8; NAME_LEN],
}

impl Name {
    pub const EMPTY: Name = Name {
        len: 0,
        bytes: [0; NAME_LEN],
    };
    /// Copies `text`, cut at a character boundary to fit [`NAME_LEN`] bytes.
    pub fn new(text: &str) -> Name {
        let mut end = text.len().min(NAME_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut n = Name::EMPTY;
        n.bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        n.len = end as u32;
        n
    }
    /// The text; a corrupt name reads as `"?"`.
    pub fn as_str(&self) -> &str {
        let len = (self.len as usize).min(NAME_LEN);
        std::str::from_utf8(&self.bytes[..len]).unwrap_or("?")
    }
}

/// Estimation phase as carried on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum WirePhase {
    PreCapture = 0,
    PostCapture = 1,
}

impl WirePhase {
    pub fn from_u8(v: u8) -> Option<WirePhase> {
        match v {
            0 => Some(WirePhase::PreCapture),
            1 => Some(WirePhase::PostCapture),
            _ => None,
        }
    }
    pub const fn name(self) -> &'static str {
        match self {
            WirePhase::PreCapture => "pre-capture",
            WirePhase::PostCapture => "post-capture",
        }
    }
}

/// Bits of [`Estimates::flags`].
pub mod estimate_flags {
    /// The gripper closed at this tick (capture).
    pub const CAPTURED_NOW: u32 = 1 << 0;
    /// The core rejected this tick's measurement (estimates unchanged).
    pub const STEP_REJECTED: u32 = 1 << 1;
    /// At least one sensor is currently silent (see the estimator status).
    pub const SENSOR_SILENT: u32 = 1 << 2;
    /// At least one body with current unknowns is not physical (mass <= 0, or izz about the
    /// CoM <= 0, i.e. `m izz_r - |m (c - r)|^2 <= 0`): the values are the filter's state, not a
    /// valid estimate.
    pub const NON_PHYSICAL: u32 = 1 << 3;
    /// The covariance lost positive definiteness at this tick and was reset to p0 I (the
    /// update was dropped): sigmas are the prior's, not a valid confidence.
    pub const COVARIANCE_RESET: u32 = 1 << 4;
    /// The estimator resumed from a checkpoint at this tick (first estimate after a restart).
    pub const RESUMED: u32 = 1 << 5;
    /// The gripper bit is set but has not held for `gripper_debounce_samples` yet: this tick's
    /// sample was not taken in (estimates unchanged).
    pub const GRIPPER_PENDING: u32 = 1 << 6;
    /// At least one parameter estimated now is not excited: the data the estimator holds carry
    /// less information on it than the prior (which ones:
    /// [`super::Estimates::not_excited`]); that estimate is not converged, whatever its sigma.
    pub const NOT_EXCITED: u32 = 1 << 7;
    /// Any of these bits means the row must not be used as a valid estimate.
    pub const NOT_VALID: u32 = STEP_REJECTED | NON_PHYSICAL | COVARIANCE_RESET;

    /// Short names of the set bits, for consoles and summaries.
    pub fn names(flags: u32) -> impl Iterator<Item = &'static str> {
        [
            (CAPTURED_NOW, "captured"),
            (STEP_REJECTED, "rejected"),
            (SENSOR_SILENT, "sensor-silent"),
            (NON_PHYSICAL, "non-physical"),
            (COVARIANCE_RESET, "covariance-reset"),
            (RESUMED, "resumed"),
            (GRIPPER_PENDING, "gripper-pending"),
            (NOT_EXCITED, "not-excited"),
        ]
        .into_iter()
        .filter(move |(b, _)| flags & b != 0)
        .map(|(_, n)| n)
    }
}

/// One estimator output per tick: every reported parameter, its standard deviation from P.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Estimates.v6")]
#[repr(C)]
pub struct Estimates {
    /// Number of valid entries in `value` / `sigma` (the reported parameters, in order).
    pub n_params: u32,
    /// [`WirePhase`] as u8.
    pub phase: u8,
    pub _pad: [u8; 3],
    /// [`estimate_flags`] bits.
    pub flags: u32,
    pub _pad2: u32,
    /// Bit i % 64 of word i / 64 set: reported parameter i is estimated now but not yet
    /// excited ([`Estimates::is_not_excited`]).
    pub not_excited: [u64; NOT_EXCITED_WORDS],
    pub value: [f64; WIRE_MAX_PARAMS],
    /// 1-sigma of each value from P; NaN where the estimator has none (spatial RLS); infinite
    /// while the estimator withholds it (not yet known: `method = "trajectory"` before a pass
    /// matches the data); 0 for a parameter held known.
    pub sigma: [f64; WIRE_MAX_PARAMS],
    /// Norm of the prediction residual of this tick (tau - Y theta).
    pub residual_norm: f64,
    /// `method = "trajectory"`: chi^2 / N of the fit's last pass against `[estimator.noise]`
    /// (1 when the model matches the data; NaN before the first pass and for RLS).
    pub health: f64,
    /// Wall time the core spent on this tick, ns.
    pub compute_ns: u64,
    /// `sent_ns` of the sensor message that completed this tick (the tick's last), ns.
    pub sensor_sent_ns: u64,
    /// Estimator's CLOCK_MONOTONIC when it received that message, ns.
    pub received_ns: u64,
}

impl Estimates {
    pub const fn zeroed() -> Estimates {
        Estimates {
            n_params: 0,
            phase: 0,
            _pad: [0; 3],
            flags: 0,
            _pad2: 0,
            not_excited: [0; NOT_EXCITED_WORDS],
            value: [0.0; WIRE_MAX_PARAMS],
            sigma: [0.0; WIRE_MAX_PARAMS],
            residual_norm: 0.0,
            health: f64::NAN,
            compute_ns: 0,
            sensor_sent_ns: 0,
            received_ns: 0,
        }
    }
    /// The valid values (`n_params`, capped at the array: an untrusted count never reads
    /// past it).
    pub fn values(&self) -> &[f64] {
        &self.value[..(self.n_params as usize).min(WIRE_MAX_PARAMS)]
    }
    pub fn sigmas(&self) -> &[f64] {
        &self.sigma[..(self.n_params as usize).min(WIRE_MAX_PARAMS)]
    }
    /// Whether reported parameter `i` is flagged not excited (false beyond the array).
    pub fn is_not_excited(&self, i: usize) -> bool {
        self.not_excited
            .get(i / 64)
            .is_some_and(|w| w >> (i % 64) & 1 == 1)
    }
    /// The not-excited bits of the first 128 parameters as one mask.
    pub fn not_excited_mask(&self) -> u128 {
        let mut m = 0u128;
        for (k, w) in self.not_excited.iter().take(2).enumerate() {
            m |= u128::from(*w) << (64 * k);
        }
        m
    }
    /// Sets the not-excited bits from a mask of the first 128 parameters.
    pub fn set_not_excited_mask(&mut self, mask: u128) {
        for (k, w) in self.not_excited.iter_mut().take(2).enumerate() {
            *w = (mask >> (64 * k)) as u64;
        }
    }
}

/// What the estimator estimates: published once with history, so a late monitor still knows
/// the column names of the estimates CSV.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.EstimatorInfo.v6")]
#[repr(C)]
pub struct EstimatorInfo {
    pub n_links: u32,
    pub n_params: u32,
    /// [`robot_kind`] of the model: which parameter set `param_kind` indexes.
    pub robot: u32,
    pub _pad: u32,
    pub model_name: Name,
    /// `body.param` names in estimates.csv column order.
    pub param_name: [Name; WIRE_MAX_PARAMS],
    /// body index and parameter of each reported parameter: planar [`BodyParam`], spatial
    /// [`SpatialParam`], as u8 (the offset inside the body's block).
    pub param_body: [u8; WIRE_MAX_PARAMS],
    pub param_kind: [u8; WIRE_MAX_PARAMS],
}

impl EstimatorInfo {
    /// Nothing estimated yet.
    pub fn empty() -> EstimatorInfo {
        EstimatorInfo {
            n_links: 0,
            n_params: 0,
            robot: robot_kind::PLANAR,
            _pad: 0,
            model_name: Name::EMPTY,
            param_name: [Name::EMPTY; WIRE_MAX_PARAMS],
            param_body: [0; WIRE_MAX_PARAMS],
            param_kind: [0; WIRE_MAX_PARAMS],
        }
    }

    /// From the model's body names and the reported parameter list (planar robot).
    pub fn new(
        model_name: &str,
        n_links: usize,
        params: &[ParamId],
        name_of: impl Fn(ParamId) -> String,
    ) -> EstimatorInfo {
        let slots = params
            .iter()
            .map(|p| (p.body, p.param.offset(), name_of(*p)));
        EstimatorInfo::from_slots(model_name, n_links, robot_kind::PLANAR, slots)
    }

    /// The same for a spatial robot.
    pub fn new_spatial(
        model_name: &str,
        n_links: usize,
        params: &[SpatialParamId],
        name_of: impl Fn(SpatialParamId) -> String,
    ) -> EstimatorInfo {
        let slots = params
            .iter()
            .map(|p| (p.body, p.param.offset(), name_of(*p)));
        EstimatorInfo::from_slots(model_name, n_links, robot_kind::SPATIAL, slots)
    }

    fn from_slots(
        model_name: &str,
        n_links: usize,
        robot: u32,
        slots: impl Iterator<Item = (usize, usize, String)>,
    ) -> EstimatorInfo {
        let mut info = EstimatorInfo {
            n_links: n_links as u32,
            robot,
            model_name: Name::new(model_name),
            ..EstimatorInfo::empty()
        };
        for (i, (body, offset, name)) in slots.take(WIRE_MAX_PARAMS).enumerate() {
            info.param_name[i] = Name::new(&name);
            info.param_body[i] = body as u8;
            info.param_kind[i] = offset as u8;
            info.n_params = i as u32 + 1;
        }
        info
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.param_name[..(self.n_params as usize).min(WIRE_MAX_PARAMS)]
            .iter()
            .map(Name::as_str)
    }

    /// Body and offset inside the body's block of reported parameter `i`, if `i` is one and
    /// the offset exists for the info's robot kind.
    pub fn slot(&self, i: usize) -> Option<(usize, usize)> {
        if i >= (self.n_params as usize).min(WIRE_MAX_PARAMS) {
            return None;
        }
        let per_body = match robot_kind::from_code(self.robot)? {
            crate::spatial::ModelKind::Planar => PARAMS_PER_BODY,
            crate::spatial::ModelKind::Spatial => SPATIAL_PARAMS_PER_BODY,
        };
        let offset = self.param_kind[i] as usize;
        (offset < per_body).then_some((self.param_body[i] as usize, offset))
    }

    /// The [`ParamId`] of reported parameter `i` (planar robots).
    pub fn param(&self, i: usize) -> Option<ParamId> {
        if self.robot != robot_kind::PLANAR {
            return None;
        }
        let (body, offset) = self.slot(i)?;
        Some(ParamId::new(body, BodyParam::ALL[offset]))
    }

    /// The [`SpatialParamId`] of reported parameter `i` (spatial robots).
    pub fn spatial_param(&self, i: usize) -> Option<SpatialParamId> {
        if self.robot != robot_kind::SPATIAL {
            return None;
        }
        let (body, offset) = self.slot(i)?;
        Some(SpatialParamId::new(body, SpatialParam::ALL[offset]))
    }
}

/// The simulator's true inertia parameters at a tick (evaluation runs only), reported form:
/// per body the block of its robot kind in order (planar mass, izz about the CoM, com_x, com_y;
/// spatial mass, com_x, com_y, com_z, ixx, iyy, izz, ixy, ixz, iyz about the CoM), the rest 0.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Truth.v6")]
#[repr(C)]
pub struct Truth {
    pub n_bodies: u32,
    /// [`robot_kind`] of the robot.
    pub robot: u32,
    pub captured: u8,
    pub _pad: [u8; 7],
    pub value: [[f64; WIRE_PARAMS_PER_BODY]; WIRE_MAX_BODIES],
}

impl Truth {
    /// No bodies, of kind `robot`.
    pub const fn zeroed(robot: u32) -> Truth {
        Truth {
            n_bodies: 0,
            robot,
            captured: 0,
            _pad: [0; 7],
            value: [[0.0; WIRE_PARAMS_PER_BODY]; WIRE_MAX_BODIES],
        }
    }

    /// The value at body `body`, offset `offset` of its block (an [`EstimatorInfo::slot`]),
    /// if the message has that body.
    pub fn value_at(&self, body: usize, offset: usize) -> Option<f64> {
        if body >= (self.n_bodies as usize).min(WIRE_MAX_BODIES) {
            return None;
        }
        self.value[body].get(offset).copied()
    }

    /// A planar parameter's true value.
    pub fn value(&self, p: ParamId) -> Option<f64> {
        if self.robot != robot_kind::PLANAR {
            return None;
        }
        self.value_at(p.body, p.param.offset())
    }

    /// A spatial parameter's true value.
    pub fn spatial_value(&self, p: SpatialParamId) -> Option<f64> {
        if self.robot != robot_kind::SPATIAL {
            return None;
        }
        self.value_at(p.body, p.param.offset())
    }
}

/// Life-cycle state of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ProcessState {
    Starting = 0,
    Running = 1,
    /// Done: `last_tick` is the final tick (sim: last published; estimator: last processed).
    Finished = 2,
    Failed = 3,
}

impl ProcessState {
    pub fn from_u8(v: u8) -> Option<ProcessState> {
        match v {
            0 => Some(ProcessState::Starting),
            1 => Some(ProcessState::Running),
            2 => Some(ProcessState::Finished),
            3 => Some(ProcessState::Failed),
            _ => None,
        }
    }
    pub const fn name(self) -> &'static str {
        match self {
            ProcessState::Starting => "starting",
            ProcessState::Running => "running",
            ProcessState::Finished => "finished",
            ProcessState::Failed => "failed",
        }
    }
}

/// Heartbeat and counters of one process (each process has its own status service).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Status.v6")]
#[repr(C)]
pub struct Status {
    /// [`ProcessKind`] as u32.
    pub process: u32,
    /// [`ProcessState`] as u8.
    pub state: u8,
    /// Bit per [`Sensor`] currently silent past its deadline (estimator).
    pub silent_sensors: u8,
    /// 1 if ticks are produced in lockstep mode, 0 realtime (sensor_sim).
    pub lockstep: u8,
    pub _pad: u8,
    /// Whether `last_tick` is meaningful (something was sent / processed).
    pub has_tick: u32,
    /// Last tick published (sim), processed (estimator) or received (monitor).
    pub last_tick: u64,
    /// Ticks published / processed / received so far.
    pub ticks: u64,
    /// Estimator: ticks that stayed incomplete (some sensor missing).
    pub incomplete: u64,
    /// Estimator: duplicate or out-of-order messages dropped.
    pub duplicates: u64,
    /// Estimator / monitor: ticks never seen at all (sequence gaps).
    pub gaps: u64,
    /// Estimator: messages rejected (wrong link count, non-finite values) or core step errors.
    pub invalid: u64,
    /// Deadline misses (sensor silences) so far.
    pub deadline_misses: u64,
    /// Estimator: messages for a tick older than the last one of the same sensor.
    pub out_of_order: u64,
    /// Estimator: stale messages: for a tick already processed or abandoned, a sample time not
    /// after the last processed one, or a send time older than the maximum message age.
    pub stale: u64,
    /// Estimator: messages whose header carries another layout version.
    pub layout_mismatch: u64,
    /// Estimator: estimates published flagged non-physical (some unknown has mass/izz <= 0).
    pub non_physical: u64,
    /// Estimator: covariance resets (P lost positive definiteness) so far.
    pub covariance_resets: u64,
    /// Estimator: estimates published with some parameter not yet excited (`NOT_EXCITED`).
    pub not_excited: u64,
    /// Estimator: 1 if this instance resumed from a checkpoint; then `resume_tick` is the
    /// checkpoint's tick (the first tick it needs is `resume_tick + 1`).
    pub resumed: u32,
    /// Estimator: process id of this instance (a restarted estimator has another).
    pub instance: u32,
    pub resume_tick: u64,
    /// Estimator (realtime and lockstep): ticks whose processing exceeded the budget.
    pub budget_misses: u64,
    /// Estimator (realtime): ticks with a sensor message older than one period + tolerance
    /// when received, or completed after their schedule.
    pub late_ticks: u64,
    /// Sensor sim (realtime): ticks published later than their due time + tolerance.
    pub overruns: u64,
    /// Sensor sim (realtime, skip policy): ticks not published because their slot had passed.
    pub skipped: u64,
    /// Estimator: messages refused for a tick too far ahead of the current one (and a claimed
    /// end of stream beyond it).
    pub beyond_horizon: u64,
    /// Estimator: checkpoints written, failed (I/O error; the loop goes on) and skipped (the
    /// writer was still busy with the previous one).
    pub checkpoints_written: u64,
    pub checkpoint_failures: u64,
    pub checkpoints_skipped: u64,
    /// Estimator: gripper-bit changes that did not hold for the debounce count (ignored).
    pub gripper_glitches: u64,
    /// Estimator: a defective checkpoint (corrupted, another layout version) found at start-up,
    /// moved aside to `<name>.corrupt-<n>`; this instance started from the model's priors.
    pub checkpoints_set_aside: u64,
    /// Free text: the reason of a failure, or a note.
    pub message: Name,
}

impl Status {
    pub fn new(process: ProcessKind) -> Status {
        Status {
            process: process as u32,
            state: ProcessState::Starting as u8,
            silent_sensors: 0,
            lockstep: 0,
            _pad: 0,
            has_tick: 0,
            last_tick: 0,
            ticks: 0,
            incomplete: 0,
            duplicates: 0,
            gaps: 0,
            invalid: 0,
            deadline_misses: 0,
            out_of_order: 0,
            stale: 0,
            layout_mismatch: 0,
            non_physical: 0,
            covariance_resets: 0,
            not_excited: 0,
            resumed: 0,
            instance: std::process::id(),
            resume_tick: 0,
            budget_misses: 0,
            late_ticks: 0,
            overruns: 0,
            skipped: 0,
            beyond_horizon: 0,
            checkpoints_written: 0,
            checkpoint_failures: 0,
            checkpoints_skipped: 0,
            gripper_glitches: 0,
            checkpoints_set_aside: 0,
            message: Name::EMPTY,
        }
    }
    pub fn state(&self) -> Option<ProcessState> {
        ProcessState::from_u8(self.state)
    }
    pub fn last(&self) -> Option<u64> {
        (self.has_tick != 0).then_some(self.last_tick)
    }
}

/// Joins a full sample back from its sensor frame, for a robot of `n_links` links.
pub fn join_frame(f: &SensorFrame, t: f64, n_links: usize) -> Result<Sample, MergeError> {
    let mut s = Sample::zeroed(n_links);
    s.t = t;
    f.resolver.merge_into(&mut s)?;
    f.tachometer.merge_into(&mut s)?;
    f.accelerometer.merge_into(&mut s)?;
    f.base_nav.merge_into(&mut s)?;
    f.actuator.merge_into(&mut s)?;
    Ok(s)
}

/// Joins a spatial sample back from its sensor frame, for a chain of `n_links` joints.
pub fn join_spatial_frame(
    f: &SensorFrame,
    t: f64,
    n_links: usize,
) -> Result<SpatialSample, MergeError> {
    let mut s = SpatialSample::zeroed(n_links);
    s.t = t;
    f.resolver.merge_into_spatial(&mut s)?;
    f.tachometer.merge_into_spatial(&mut s)?;
    f.accelerometer.merge_into_spatial(&mut s)?;
    f.base_nav.merge_into_spatial(&mut s)?;
    f.actuator.merge_into_spatial(&mut s)?;
    Ok(s)
}

const _: () = assert!(MAX_DOF == BASE_DOF + MAX_LINKS);
const _: () = assert!(WIRE_MAX_PARAMS == 80 && NOT_EXCITED_WORDS == 2);
const _: () = assert!(WIRE_MAX_BODIES * WIRE_PARAMS_PER_BODY >= MAX_BODIES * PARAMS_PER_BODY);
const _: () =
    assert!(WIRE_MAX_BODIES * WIRE_PARAMS_PER_BODY >= SPATIAL_MAX_BODIES * SPATIAL_PARAMS_PER_BODY);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_then_join_is_bit_exact() {
        let mut s = Sample::zeroed(4);
        s.t = 0.37;
        for i in 0..s.n_dof() {
            s.q[i] = 0.1 + i as f64 / 7.0;
            s.dq[i] = -(i as f64) / 3.0;
            s.ddq[i] = 1e-9 * i as f64;
            s.tau[i] = if i == 3 { 0.5 } else { 0.0 };
        }
        s.gripper = true;
        let f = split_sample(&s);
        assert_eq!(join_frame(&f, 0.37, 4).unwrap(), s);
    }

    #[test]
    fn wrong_link_count_is_refused_with_the_sensor_name() {
        let f = split_sample(&Sample::zeroed(3));
        let e = join_frame(&f, 0.0, 4).unwrap_err().to_string();
        assert!(e.contains("resolver") && e.contains("n_links = 3"), "{e}");
    }

    fn spatial_sample(n: usize) -> SpatialSample {
        let mut s = SpatialSample::zeroed(n);
        s.t = 1.25;
        for i in 0..s.n_coords() {
            s.q[i] = 0.3 - i as f64 / 11.0;
        }
        let norm = s.q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in &mut s.q[3..7] {
            *x /= norm;
        }
        for i in 0..s.n_dof() {
            s.dq[i] = i as f64 / 3.0;
            s.ddq[i] = -1e-7 * i as f64;
            s.tau[i] = 0.25 * i as f64 - 1.0;
        }
        s.gripper = true;
        s
    }

    #[test]
    fn spatial_split_then_join_is_bit_exact_for_every_chain_length() {
        for n in 1..=SPATIAL_MAX_LINKS {
            let s = spatial_sample(n);
            let f = split_spatial_sample(&s);
            assert_eq!(join_spatial_frame(&f, 1.25, n).unwrap(), s, "{n} joints");
        }
    }

    #[test]
    fn a_message_of_the_other_robot_kind_is_refused_with_the_sensor_name() {
        let planar = split_sample(&Sample::zeroed(7));
        let e = join_spatial_frame(&planar, 0.0, 7).unwrap_err().to_string();
        assert!(e.contains("resolver") && e.contains("planar"), "{e}");
        let spatial = split_spatial_sample(&spatial_sample(7));
        let e = join_frame(&spatial, 0.0, 7).unwrap_err().to_string();
        assert!(e.contains("resolver") && e.contains("spatial"), "{e}");
        let mut f = spatial;
        f.base_nav.robot = 7;
        let e = join_spatial_frame(&f, 0.0, 7).unwrap_err().to_string();
        assert!(e.contains("base_nav") && e.contains("unknown"), "{e}");
        // a spatial chain longer than supported is refused, not read past the sample
        let mut f = spatial;
        f.resolver.n_links = 8;
        assert!(join_spatial_frame(&f, 0.0, 8).is_err());
    }

    #[test]
    fn the_planar_content_is_where_it_was() {
        let mut s = Sample::zeroed(2);
        for i in 0..s.n_dof() {
            s.q[i] = 1.0 + i as f64;
            s.tau[i] = -(i as f64);
        }
        let f = split_sample(&s);
        assert_eq!(f.base_nav.pose, [1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(f.resolver.angle[..3], [4.0, 5.0, 0.0]);
        assert_eq!(f.actuator.base_force, [0.0, -1.0, -2.0, 0.0, 0.0, 0.0]);
        assert_eq!(f.resolver.robot, robot_kind::PLANAR);
    }

    #[test]
    fn spatial_info_and_truth_name_the_same_slots() {
        let ids = [
            SpatialParamId::new(7, SpatialParam::Iyz),
            SpatialParamId::new(0, SpatialParam::Mass),
        ];
        let info = EstimatorInfo::new_spatial("arm", 7, &ids, |p| {
            format!("b{}.{}", p.body, p.param.name())
        });
        assert_eq!(info.names().collect::<Vec<_>>(), ["b7.iyz", "b0.mass"]);
        assert_eq!(info.spatial_param(0), Some(ids[0]));
        assert_eq!(info.param(0), None);
        assert_eq!(info.slot(0), Some((7, 9)));
        let mut tr = Truth::zeroed(robot_kind::SPATIAL);
        tr.n_bodies = 8;
        tr.value[7][9] = 0.125;
        assert_eq!(tr.spatial_value(ids[0]), Some(0.125));
        assert_eq!(tr.value(ParamId::new(0, BodyParam::Mass)), None);
        // 80 parameters fit; more are cut at the array
        let all: Vec<SpatialParamId> = (0..90)
            .map(|i| SpatialParamId::from_index(i % 80))
            .collect();
        let info = EstimatorInfo::new_spatial("arm", 7, &all, |_| "x".into());
        assert_eq!(info.n_params as usize, WIRE_MAX_PARAMS);
        // a planar offset beyond its block is no slot
        let mut planar = EstimatorInfo::new("m", 1, &[ParamId::new(0, BodyParam::Mass)], |_| {
            "base.mass".into()
        });
        planar.param_kind[0] = 9;
        assert_eq!((planar.slot(0), planar.param(0)), (None, None));
    }

    #[test]
    fn not_excited_bits_reach_parameter_79() {
        let mut e = Estimates::zeroed();
        e.set_not_excited_mask(1 | 1 << 63 | 1 << 64 | 1 << 79);
        assert_eq!(e.not_excited, [1 | 1 << 63, 1 | 1 << 15]);
        assert!(e.is_not_excited(79) && e.is_not_excited(64) && !e.is_not_excited(65));
        assert!(!e.is_not_excited(1000));
        assert_eq!(e.not_excited_mask(), 1 | 1 << 63 | 1 << 64 | 1 << 79);
    }

    #[test]
    fn names_are_cut_at_char_boundaries() {
        let long = "é".repeat(40);
        let n = Name::new(&long);
        assert!(n.as_str().len() <= NAME_LEN);
        assert!(n.as_str().chars().all(|c| c == 'é'));
        assert_eq!(Name::new("link4.izz").as_str(), "link4.izz");
    }

    #[test]
    fn info_round_trips_param_ids() {
        let ids = [
            ParamId::new(0, BodyParam::Mass),
            ParamId::new(4, BodyParam::Izz),
        ];
        let info = EstimatorInfo::new("m", 4, &ids, |p| format!("b{}.{}", p.body, p.param.name()));
        assert_eq!(info.names().collect::<Vec<_>>(), ["b0.mass", "b4.izz"]);
        assert_eq!(info.param(1), Some(ids[1]));
        assert_eq!(info.param(2), None);
    }
}
