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
use crate::params::{BodyParam, ParamId, MAX_PARAMS};
use crate::sample_log::Sample;
use iceoryx2::prelude::ZeroCopySend;

/// Version of every layout in this module. Bump on any change to a payload or the header.
pub const LAYOUT_VERSION: u32 = 5;

/// Longest UTF-8 name (parameter, model, process message) carried in a payload.
pub const NAME_LEN: usize = 48;

/// The user header of every message: sequence number and times.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.MsgHeader.v5")]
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

/// Resolvers: joint angles q1..qn (rad, unwrapped).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Resolver.v5")]
#[repr(C)]
pub struct Resolver {
    pub n_links: u32,
    pub angle: [f64; MAX_LINKS],
}

/// Tachometers: joint rates dq1..dqn (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Tachometer.v5")]
#[repr(C)]
pub struct Tachometer {
    pub n_links: u32,
    pub rate: [f64; MAX_LINKS],
}

/// Accelerometers: joint accelerations ddq1..ddqn (rad/s^2) and base ddx, ddy, ddtheta.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Accelerometer.v5")]
#[repr(C)]
pub struct Accelerometer {
    pub n_links: u32,
    pub joint: [f64; MAX_LINKS],
    pub base: [f64; BASE_DOF],
}

/// Base navigation: pose x, y, theta (m, m, rad) and rates dx, dy, dtheta.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.BaseNav.v5")]
#[repr(C)]
pub struct BaseNav {
    pub pose: [f64; BASE_DOF],
    pub rate: [f64; BASE_DOF],
}

/// Actuator telemetry: applied joint torques, base generalized forces fx, fy, torque_base,
/// gripper state (1 = closed / captured).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Actuator.v5")]
#[repr(C)]
pub struct Actuator {
    pub n_links: u32,
    pub gripper_closed: u8,
    pub _pad: [u8; 3],
    pub joint_torque: [f64; MAX_LINKS],
    pub base_force: [f64; BASE_DOF],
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

/// Splits a sample into what each sensor measures.
pub fn split_sample(s: &Sample) -> SensorFrame {
    let n = s.n_links.min(MAX_LINKS);
    let mut f = SensorFrame {
        resolver: Resolver {
            n_links: n as u32,
            angle: [0.0; MAX_LINKS],
        },
        tachometer: Tachometer {
            n_links: n as u32,
            rate: [0.0; MAX_LINKS],
        },
        accelerometer: Accelerometer {
            n_links: n as u32,
            joint: [0.0; MAX_LINKS],
            base: [0.0; BASE_DOF],
        },
        base_nav: BaseNav {
            pose: [0.0; BASE_DOF],
            rate: [0.0; BASE_DOF],
        },
        actuator: Actuator {
            n_links: n as u32,
            gripper_closed: u8::from(s.gripper),
            _pad: [0; 3],
            joint_torque: [0.0; MAX_LINKS],
            base_force: [0.0; BASE_DOF],
        },
    };
    f.resolver.angle[..n].copy_from_slice(&s.q[BASE_DOF..BASE_DOF + n]);
    f.tachometer.rate[..n].copy_from_slice(&s.dq[BASE_DOF..BASE_DOF + n]);
    f.accelerometer.joint[..n].copy_from_slice(&s.ddq[BASE_DOF..BASE_DOF + n]);
    f.accelerometer.base.copy_from_slice(&s.ddq[..BASE_DOF]);
    f.base_nav.pose.copy_from_slice(&s.q[..BASE_DOF]);
    f.base_nav.rate.copy_from_slice(&s.dq[..BASE_DOF]);
    f.actuator.joint_torque[..n].copy_from_slice(&s.tau[BASE_DOF..BASE_DOF + n]);
    f.actuator.base_force.copy_from_slice(&s.tau[..BASE_DOF]);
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
}

fn check_links(sensor: Sensor, got: u32, expected: usize) -> Result<usize, MergeError> {
    if got as usize != expected || expected > MAX_LINKS {
        return Err(MergeError::LinkCount {
            sensor: sensor.name(),
            got,
            expected,
        });
    }
    Ok(expected)
}

impl Resolver {
    /// Writes the joint angles into `s` (which has the model's `n_links`).
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = check_links(Sensor::Resolver, self.n_links, s.n_links)?;
        s.q[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.angle[..n]);
        Ok(())
    }
}

impl Tachometer {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = check_links(Sensor::Tachometer, self.n_links, s.n_links)?;
        s.dq[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.rate[..n]);
        Ok(())
    }
}

impl Accelerometer {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = check_links(Sensor::Accelerometer, self.n_links, s.n_links)?;
        s.ddq[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.joint[..n]);
        s.ddq[..BASE_DOF].copy_from_slice(&self.base);
        Ok(())
    }
}

impl BaseNav {
    pub fn merge_into(&self, s: &mut Sample) {
        s.q[..BASE_DOF].copy_from_slice(&self.pose);
        s.dq[..BASE_DOF].copy_from_slice(&self.rate);
    }
}

impl Actuator {
    pub fn merge_into(&self, s: &mut Sample) -> Result<(), MergeError> {
        let n = check_links(Sensor::Actuator, self.n_links, s.n_links)?;
        s.tau[BASE_DOF..BASE_DOF + n].copy_from_slice(&self.joint_torque[..n]);
        s.tau[..BASE_DOF].copy_from_slice(&self.base_force);
        s.gripper = self.gripper_closed != 0;
        Ok(())
    }
}

/// A fixed-capacity UTF-8 name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("space_robot.Name.v5")]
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
#[type_name("space_robot.Estimates.v5")]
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
    /// Bit i set: reported parameter i is estimated now but not yet excited.
    pub not_excited: u64,
    pub value: [f64; MAX_PARAMS],
    pub sigma: [f64; MAX_PARAMS],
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
            not_excited: 0,
            value: [0.0; MAX_PARAMS],
            sigma: [0.0; MAX_PARAMS],
            residual_norm: 0.0,
            health: f64::NAN,
            compute_ns: 0,
            sensor_sent_ns: 0,
            received_ns: 0,
        }
    }
    pub fn values(&self) -> &[f64] {
        &self.value[..(self.n_params as usize).min(MAX_PARAMS)]
    }
    pub fn sigmas(&self) -> &[f64] {
        &self.sigma[..(self.n_params as usize).min(MAX_PARAMS)]
    }
}

/// What the estimator estimates: published once with history, so a late monitor still knows
/// the column names of the estimates CSV.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.EstimatorInfo.v5")]
#[repr(C)]
pub struct EstimatorInfo {
    pub n_links: u32,
    pub n_params: u32,
    pub model_name: Name,
    /// `body.param` names in estimates.csv column order.
    pub param_name: [Name; MAX_PARAMS],
    /// body index and [`BodyParam`] of each reported parameter.
    pub param_body: [u8; MAX_PARAMS],
    pub param_kind: [u8; MAX_PARAMS],
}

impl EstimatorInfo {
    /// From the model's body names and the reported parameter list.
    pub fn new(
        model_name: &str,
        n_links: usize,
        params: &[ParamId],
        name_of: impl Fn(ParamId) -> String,
    ) -> EstimatorInfo {
        let mut info = EstimatorInfo {
            n_links: n_links as u32,
            n_params: params.len().min(MAX_PARAMS) as u32,
            model_name: Name::new(model_name),
            param_name: [Name::EMPTY; MAX_PARAMS],
            param_body: [0; MAX_PARAMS],
            param_kind: [0; MAX_PARAMS],
        };
        for (i, p) in params.iter().take(MAX_PARAMS).enumerate() {
            info.param_name[i] = Name::new(&name_of(*p));
            info.param_body[i] = p.body as u8;
            info.param_kind[i] = p.param as u8;
        }
        info
    }
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.param_name[..(self.n_params as usize).min(MAX_PARAMS)]
            .iter()
            .map(Name::as_str)
    }
    /// The [`ParamId`] of reported parameter `i`.
    pub fn param(&self, i: usize) -> Option<ParamId> {
        if i >= (self.n_params as usize).min(MAX_PARAMS) {
            return None;
        }
        let kind = BodyParam::ALL.get(self.param_kind[i] as usize)?;
        Some(ParamId::new(self.param_body[i] as usize, *kind))
    }
}

/// The simulator's true inertia parameters at a tick (evaluation runs only).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("space_robot.Truth.v5")]
#[repr(C)]
pub struct Truth {
    pub n_bodies: u32,
    pub captured: u8,
    pub _pad: [u8; 3],
    pub mass: [f64; MAX_BODIES],
    /// about the body's CoM
    pub izz: [f64; MAX_BODIES],
    /// CoM in the body frame (m)
    pub com_x: [f64; MAX_BODIES],
    pub com_y: [f64; MAX_BODIES],
}

impl Truth {
    pub fn value(&self, p: ParamId) -> Option<f64> {
        if p.body >= (self.n_bodies as usize).min(MAX_BODIES) {
            return None;
        }
        Some(match p.param {
            BodyParam::Mass => self.mass[p.body],
            BodyParam::Izz => self.izz[p.body],
            BodyParam::ComX => self.com_x[p.body],
            BodyParam::ComY => self.com_y[p.body],
        })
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
#[type_name("space_robot.Status.v5")]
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
    f.base_nav.merge_into(&mut s);
    f.actuator.merge_into(&mut s)?;
    Ok(s)
}

const _: () = assert!(MAX_DOF == BASE_DOF + MAX_LINKS);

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
