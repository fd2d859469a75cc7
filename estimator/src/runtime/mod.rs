//! `estimator run`: the flight loop. Subscribes to the five sensor services through an
//! allocation-free wait set (event-driven, a deadline per sensor), assembles one measurement
//! per tick, runs the same core as `estimator offline`, and publishes estimates and status.
//! It wakes once per complete tick, on the sensors' tick-complete event ([`robot_ipc::tick`]),
//! and reads every sensor then; a publisher that wakes it per message (each sensor's own
//! listener) is served too. Optionally it spins for the last `spin` before the next tick is
//! due ([`Runtime::with_spin`]) instead of sleeping through it.
//!
//! After [`Runtime::new`] the loop allocates nothing (`tests/` counts it over 10 000 ticks).
//! Estimates, status and info go out through [`RingWriter`]s (shared-memory rings written in
//! place; iceoryx2 0.10's publisher allocates per loan): a slow or dead monitor never blocks it.

pub mod core;
mod persist;
pub mod timing;
pub use self::core::{CoreStep, FlightCore};
pub use persist::{
    move_aside, CheckpointCounters, CheckpointModel, CheckpointOptions, Checkpointer, Loaded,
    Resume, SetAside,
};

use crate::assembler::{AssembledSample, Assembler, AssemblerCounters, SensorMsg};
use estimator_core::checkpoint::CheckpointError;
use estimator_core::phases::{Estimator, EstimatorError};
use estimator_core::spatial::{SpatialEstimator, SpatialEstimatorError};
use robot_ipc::{
    create_node, AttachmentId, ConfigError, FixedWaitSet, IpcSettings, MonotonicClock, Node,
    NotifyError, NotifyThread, Qos, ReceiveError, Receiver, RingWriter, SendError, SetupError,
    TickError, TickListener, WaitEvent, WaitOutcome, WaitSetError,
};
use shared_types::messages::{
    estimate_flags, Accelerometer, Actuator, BaseNav, Estimates, EstimatorInfo, MsgHeader, Name,
    ProcessKind, ProcessState, Resolver, Sensor, Status, Tachometer,
};
use shared_types::services as names;
use shared_types::{ModelError, ModelFile};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use timing::{TickTiming, TimingConfig, TimingCounters};

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub model: PathBuf,
    pub ipc: IpcSettings,
    /// A sensor silent for longer than this is reported in the status.
    pub sensor_deadline: Duration,
    /// Publish a status heartbeat every this many ticks.
    pub status_every: u64,
    /// Input validation and checkpoints.
    pub reliability: ReliabilityOptions,
}

/// Input validation limits and checkpointing of the flight loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReliabilityOptions {
    /// A sensor message sent longer ago than this (CLOCK_MONOTONIC) is stale and refused.
    pub max_message_age: Duration,
    /// Checkpoint the estimator periodically; resume from the file when it exists at start.
    pub checkpoint: Option<CheckpointOptions>,
}

impl Default for ReliabilityOptions {
    fn default() -> Self {
        ReliabilityOptions {
            max_message_age: Duration::from_secs(5),
            checkpoint: None,
        }
    }
}

/// The flight loop could not start or stopped on an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("model file {path}: {source}")]
    Estimator {
        path: PathBuf,
        source: EstimatorError,
    },
    #[error("model file {path}: {source}")]
    SpatialEstimator {
        path: PathBuf,
        source: SpatialEstimatorError,
    },
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error(transparent)]
    Wait(#[from] WaitSetError),
    #[error(transparent)]
    Send(#[from] SendError),
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    #[error(transparent)]
    Tick(#[from] TickError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Notify(#[from] NotifyError),
    #[error("cannot start the checkpoint writer thread: {0}")]
    CheckpointWriter(std::io::Error),
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunSummary {
    pub counters: AssemblerCounters,
    /// Core step rejections (sample refused by the estimator).
    pub rejected: u64,
    pub deadline_misses: u64,
    /// Budget misses and late ticks (`timing`).
    pub timing: TimingCounters,
    /// SIGINT / SIGTERM ended the run before the simulator finished.
    pub terminated: bool,
    /// Estimates published flagged non-physical, and covariance resets.
    pub non_physical: u64,
    pub covariance_resets: u64,
    /// Estimates published with some parameter not yet excited.
    pub not_excited: u64,
    /// The checkpoint this instance resumed from, and what became of the checkpoints.
    pub resumed_tick: Option<u64>,
    pub checkpoints: CheckpointCounters,
    /// The first failed checkpoint write, as logged.
    pub checkpoint_failure: Option<String>,
    /// Gripper-bit runs shorter than the debounce count (ignored).
    pub gripper_glitches: u64,
    /// A defective checkpoint found at start-up and moved aside (0 or 1 per instance).
    pub checkpoints_set_aside: u64,
}

struct Sensors {
    resolver: Receiver<Resolver>,
    tachometer: Receiver<Tachometer>,
    accelerometer: Receiver<Accelerometer>,
    base_nav: Receiver<BaseNav>,
    actuator: Receiver<Actuator>,
}

/// Refusals kept with their reason; later ones are only counted.
pub const REFUSALS_KEPT: usize = 20;
/// Bytes kept of each reason.
const REFUSAL_TEXT: usize = 240;

/// Takes what fits of a formatted text (`heapless::String`'s own `write_str` takes a piece
/// whole or not at all).
struct CutAt<const N: usize>(heapless::String<N>);

impl<const N: usize> std::fmt::Write for CutAt<N> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        for c in s.chars() {
            if self.0.push(c).is_err() {
                break;
            }
        }
        Ok(())
    }
}

/// The first [`REFUSALS_KEPT`] refused messages and samples of a run, with the reason, for the
/// log at the end of the run: formatted into fixed buffers (a longer text is cut), so taking one
/// in neither allocates nor does I/O on the tick path. Every refusal is also counted in the
/// status.
#[derive(Debug, Default)]
pub struct FirstRefusals {
    kept: heapless::Vec<heapless::String<REFUSAL_TEXT>, REFUSALS_KEPT>,
    /// refusals after the first [`REFUSALS_KEPT`]
    pub more: u64,
}

impl FirstRefusals {
    fn note(&mut self, why: &dyn std::fmt::Display) {
        use std::fmt::Write as _;
        if self.kept.is_full() {
            self.more += 1;
            return;
        }
        let mut text = CutAt(heapless::String::new());
        let _ = write!(text, "{why}");
        let _ = self.kept.push(text.0);
    }

    /// The reasons, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &str> {
        self.kept.iter().map(|s| s.as_str())
    }
}

/// The estimator process: model, core (planar [`Estimator`] unless told otherwise, or
/// [`SpatialEstimator`]), assembler and its iceoryx2 ports.
pub struct Runtime<C: FlightCore = Estimator> {
    opts: RunOptions,
    estimator: C,
    assembler: Assembler<C::Sample>,
    sensors: Sensors,
    /// the sensors' tick-complete event
    tick_rx: TickListener,
    /// realtime: spin (poll without sleeping) this long before the next tick is due
    spin: Duration,
    /// CLOCK_MONOTONIC send time of the last processed tick's last message
    last_sent_ns: Option<u64>,
    sim_status: Receiver<Status>,
    estimates_tx: RingWriter<Estimates>,
    status_tx: RingWriter<Status>,
    info_tx: RingWriter<EstimatorInfo>,
    info: EstimatorInfo,
    status: Status,
    estimates: Estimates,
    rejected: u64,
    /// the first refused messages and samples, with the reason
    refusals: FirstRefusals,
    deadline_misses: u64,
    non_physical: u64,
    covariance_resets: u64,
    not_excited: u64,
    max_age_ns: u64,
    checkpointer: Option<Checkpointer>,
    resumed: Option<Resume>,
    pending_flags: u32,
    timing: TickTiming<MonotonicClock>,
    last_t: f64,
    /// wakes the readers of the three rings (iceoryx2's notify allocates when they change)
    notify: NotifyThread,
    _node: Node<robot_ipc::ipc::Service>,
}

impl Runtime {
    /// Loads the (planar) model, creates the core and every port. All allocation happens here.
    pub fn new(opts: RunOptions) -> Result<Runtime, RunError> {
        let model = ModelFile::load(&opts.model)?;
        let estimator = Estimator::new(&model).map_err(|source| RunError::Estimator {
            path: opts.model.clone(),
            source,
        })?;
        let (estimator, start) = Start::checkpointed(&opts, &model, estimator)?;
        let robot = &model.robot;
        let info = EstimatorInfo::new(
            &robot.name,
            robot.n_links(),
            estimator.reported_params(),
            |p| robot.param_name(p).to_string(),
        );
        Runtime::with_core(opts, estimator, info, start)
    }
}

/// How an instance starts: resumed from a checkpoint or not, a defective checkpoint set
/// aside, and the checkpoint writer.
struct Start {
    resumed: Option<Resume>,
    set_aside: u64,
    checkpointer: Option<Checkpointer>,
}

impl Start {
    /// With `--checkpoint`: the estimator of the checkpoint found (else `fresh`, the priors'),
    /// and the writer.
    fn checkpointed<M: CheckpointModel>(
        opts: &RunOptions,
        model: &M,
        fresh: M::Core,
    ) -> Result<(M::Core, Start), RunError> {
        let Some(c) = &opts.reliability.checkpoint else {
            let start = Start {
                resumed: None,
                set_aside: 0,
                checkpointer: None,
            };
            return Ok((fresh, start));
        };
        let loaded = Checkpointer::load(c, model)?;
        let start = Start {
            resumed: loaded.resumed.as_ref().map(|(_, at)| *at),
            set_aside: u64::from(loaded.set_aside.is_some()),
            checkpointer: Some(Checkpointer::new(c, model).map_err(RunError::CheckpointWriter)?),
        };
        Ok((loaded.resumed.map_or(fresh, |(est, _)| est), start))
    }
}

impl Runtime<SpatialEstimator> {
    /// Loads a spatial model (`kind = "spatial"`), creates the spatial core and every port.
    /// All allocation happens here; `--checkpoint` as for planar robots.
    pub fn new_spatial(opts: RunOptions) -> Result<Runtime<SpatialEstimator>, RunError> {
        let model = shared_types::spatial::SpatialModelFile::load(&opts.model)?;
        let estimator =
            SpatialEstimator::new(&model).map_err(|source| RunError::SpatialEstimator {
                path: opts.model.clone(),
                source,
            })?;
        let (estimator, start) = Start::checkpointed(&opts, &model, estimator)?;
        let robot = &model.robot;
        let info = EstimatorInfo::new_spatial(
            &robot.name,
            robot.n_links(),
            estimator.reported_params(),
            |p| robot.param_name(p).to_string(),
        );
        Runtime::with_core(opts, estimator, info, start)
    }
}

impl<C: FlightCore> Runtime<C> {
    /// Every port around a core that estimates what `info` says.
    fn with_core(
        opts: RunOptions,
        estimator: C,
        info: EstimatorInfo,
        start: Start,
    ) -> Result<Runtime<C>, RunError> {
        let Start {
            resumed,
            set_aside,
            checkpointer,
        } = start;
        let config = opts.ipc.config()?;
        let node = create_node(&config, ProcessKind::Estimator)?;
        let sensors = Sensors {
            resolver: Receiver::new(&node, names::sensor_service(Sensor::Resolver), Qos::SENSOR)?,
            tachometer: Receiver::new(
                &node,
                names::sensor_service(Sensor::Tachometer),
                Qos::SENSOR,
            )?,
            accelerometer: Receiver::new(
                &node,
                names::sensor_service(Sensor::Accelerometer),
                Qos::SENSOR,
            )?,
            base_nav: Receiver::new(&node, names::sensor_service(Sensor::BaseNav), Qos::SENSOR)?,
            actuator: Receiver::new(&node, names::sensor_service(Sensor::Actuator), Qos::SENSOR)?,
        };
        let tick_rx = TickListener::new(&node)?;
        let sim_status = Receiver::new(&node, names::SIM_STATUS_SERVICE, Qos::STATUS)?;
        let src = ProcessKind::Estimator;
        let rings = [
            names::ESTIMATES_SERVICE,
            names::ESTIMATOR_STATUS_SERVICE,
            names::ESTIMATOR_INFO_SERVICE,
        ];
        let notify = NotifyThread::spawn(&config, src, &rings)?;
        let handle = |service| {
            notify
                .handle(service)
                .expect("the notify thread serves every ring of the list")
        };
        let estimates_tx = RingWriter::create(
            &node,
            names::ESTIMATES_SERVICE,
            names::ESTIMATES_BUFFER,
            Estimates::zeroed(),
            src,
        )?
        .notify_from(handle(names::ESTIMATES_SERVICE));
        let status_tx = RingWriter::create(
            &node,
            names::ESTIMATOR_STATUS_SERVICE,
            1,
            Status::new(src),
            src,
        )?
        .notify_from(handle(names::ESTIMATOR_STATUS_SERVICE));
        let empty_info = EstimatorInfo::empty();
        let info_tx = RingWriter::create(&node, names::ESTIMATOR_INFO_SERVICE, 1, empty_info, src)?
            .notify_from(handle(names::ESTIMATOR_INFO_SERVICE));
        let mut estimates = Estimates::zeroed();
        estimates.n_params = info.n_params;
        let mut assembler = Assembler::new(info.n_links as usize);
        let mut status = Status::new(ProcessKind::Estimator);
        status.checkpoints_set_aside = set_aside;
        if let Some(r) = resumed {
            assembler.resume_after(r.tick, r.t);
            status.resumed = 1;
            status.resume_tick = r.tick;
            status.has_tick = 1;
            status.last_tick = r.tick;
        }
        Ok(Runtime {
            assembler,
            estimator,
            sensors,
            tick_rx,
            spin: Duration::ZERO,
            last_sent_ns: None,
            sim_status,
            estimates_tx,
            status_tx,
            info_tx,
            info,
            status,
            estimates,
            rejected: 0,
            refusals: FirstRefusals::default(),
            deadline_misses: 0,
            timing: TickTiming::new(MonotonicClock, TimingConfig::default()),
            non_physical: 0,
            covariance_resets: 0,
            not_excited: 0,
            max_age_ns: opts.reliability.max_message_age.as_nanos() as u64,
            checkpointer,
            pending_flags: if resumed.is_some() {
                estimate_flags::RESUMED
            } else {
                0
            },
            resumed,
            last_t: resumed.map_or(0.0, |r| r.t),
            notify,
            opts,
            _node: node,
        })
    }

    /// Sets the budget and the lateness limits (default: [`TimingConfig::default`]).
    pub fn with_timing(mut self, cfg: TimingConfig) -> Runtime<C> {
        self.timing = TickTiming::new(MonotonicClock, cfg);
        self
    }

    /// Realtime: from `spin` before the next tick is due (the last tick's send time + the
    /// sensor period) until it arrived or `spin` after its due time, poll without sleeping,
    /// so the tick is read without a wake-up from idle. Zero (the default): always sleep.
    pub fn with_spin(mut self, spin: Duration) -> Runtime<C> {
        self.spin = spin;
        self
    }

    /// How long the next wait may sleep: `heartbeat`, or less (down to zero: poll) around
    /// the next tick's due time when spinning.
    fn wait_timeout(&self, heartbeat: Duration) -> Duration {
        match (self.last_sent_ns, self.timing.realtime()) {
            (Some(last), true) if !self.spin.is_zero() => spin_timeout(
                last + self.timing.period_ns(),
                self.spin.as_nanos() as u64,
                self.timing.now_ns(),
                heartbeat,
            ),
            _ => heartbeat,
        }
    }

    /// The first refusals of the run, with their reasons.
    pub fn first_refusals(&self) -> &FirstRefusals {
        &self.refusals
    }

    /// The checkpoint this instance resumed from.
    pub fn resumed(&self) -> Option<Resume> {
        self.resumed
    }

    /// What is estimated (names in estimates.csv order).
    pub fn info(&self) -> &EstimatorInfo {
        &self.info
    }

    /// Runs until the simulator reports its end and every tick is processed, or a termination
    /// signal. `on_tick(tick)` is called after each processed tick (tests use it).
    pub fn run(&mut self, mut on_tick: impl FnMut(u64)) -> Result<RunSummary, RunError> {
        let mut ws = FixedWaitSet::<8>::new();
        let deadline = Some(self.opts.sensor_deadline);
        let ids: [AttachmentId; 5] = [
            ws.attach(&self.sensors.resolver, deadline)?,
            ws.attach(&self.sensors.tachometer, deadline)?,
            ws.attach(&self.sensors.accelerometer, deadline)?,
            ws.attach(&self.sensors.base_nav, deadline)?,
            ws.attach(&self.sensors.actuator, deadline)?,
        ];
        let sim_id = ws.attach(&self.sim_status, None)?;
        let tick_id = ws.attach(&self.tick_rx, None)?;
        self.info_tx.write(0, 0.0, &self.info)?;
        self.status.state = ProcessState::Running as u8;
        self.publish_status()?;

        let heartbeat = Duration::from_millis(names::HEARTBEAT_MS);
        let mut last_status = Instant::now();
        let mut started = false;
        let mut sim_last: Option<Option<u64>> = None;
        let mut terminated = false;
        // events of one wake-up, fixed storage
        let mut events = [None::<WaitEvent>; 8];
        loop {
            let mut n = 0;
            let outcome = ws.wait(Some(self.wait_timeout(heartbeat)), |e| {
                if n < events.len() {
                    events[n] = Some(e);
                    n += 1;
                }
            })?;
            if outcome == WaitOutcome::TerminationRequested {
                terminated = true;
                break;
            }
            let mut status_dirty = false;
            // sensors read in this wake-up: a deadline reported with their data (the loop
            // itself was not scheduled for that long) is not a silent sensor
            let mut heard = 0;
            // notifications first, then the deadlines
            let notified = events[..n]
                .iter()
                .flatten()
                .filter(|e| matches!(e, WaitEvent::Notified(_)));
            let missed = events[..n]
                .iter()
                .flatten()
                .filter(|e| matches!(e, WaitEvent::MissedDeadline(_)));
            for e in notified.chain(missed) {
                match *e {
                    WaitEvent::Notified(id) if id == sim_id => {
                        self.sim_status.drain_events()?;
                        while let Some((_, st)) = self.sim_status.receive()? {
                            self.timing.set_realtime(st.lockstep == 0);
                            match st.state() {
                                Some(ProcessState::Finished) => sim_last = Some(st.last()),
                                Some(ProcessState::Failed) => sim_last = Some(st.last()),
                                _ => {}
                            }
                        }
                    }
                    WaitEvent::Notified(id) if id == tick_id => {
                        // a complete tick: read every sensor
                        self.tick_rx.drain()?;
                        if !started {
                            started = true;
                            self.start_stream(&mut ws, &mut sim_last)?;
                        }
                        for (k, sensor) in Sensor::ALL.into_iter().enumerate() {
                            // its own listener was not notified: no wake-up to consume
                            if self.drain_sensor(sensor, false, &mut on_tick)? > 0 {
                                ws.mark_active(ids[k]);
                                heard |= sensor.bit();
                                status_dirty |= self.sensor_heard(sensor);
                            }
                        }
                    }
                    WaitEvent::Notified(id) => {
                        if let Some(k) = ids.iter().position(|x| *x == id) {
                            if !started {
                                started = true;
                                self.start_stream(&mut ws, &mut sim_last)?;
                            }
                            let sensor = Sensor::ALL[k];
                            heard |= sensor.bit();
                            status_dirty |= self.sensor_heard(sensor);
                            self.drain_sensor(sensor, true, &mut on_tick)?;
                        }
                    }
                    WaitEvent::MissedDeadline(id) => {
                        if let Some(k) = ids.iter().position(|x| *x == id) {
                            let sensor = Sensor::ALL[k];
                            if started && sim_last.is_none() && heard & sensor.bit() == 0 {
                                self.deadline_misses += 1;
                                if self.status.silent_sensors & sensor.bit() == 0 {
                                    self.status.silent_sensors |= sensor.bit();
                                    eprintln!(
                                        "estimator: sensor {} silent for more than {:?}",
                                        sensor.name(),
                                        self.opts.sensor_deadline
                                    );
                                }
                                status_dirty = true;
                            }
                        }
                    }
                }
            }
            if status_dirty || last_status.elapsed() >= heartbeat {
                self.publish_status()?;
                last_status = Instant::now();
            }
            if let Some(last) = sim_last {
                // the simulator sent everything before its final status: drain and finish
                for sensor in Sensor::ALL {
                    self.drain_sensor(sensor, true, &mut on_tick)?;
                }
                if let Some(last) = last {
                    let next = self.assembler.next_tick();
                    if !self.assembler.finish(last) {
                        eprintln!(
                            "estimator: the simulator's last tick {last} is more than {} ticks \
                             ahead of the first open tick {next}: not believed, counted beyond \
                             the horizon",
                            crate::assembler::HORIZON_TICKS
                        );
                    }
                }
                break;
            }
        }
        // what was handed to the checkpoint writer is on disk (or failed) before the end
        if let Some(c) = &self.checkpointer {
            c.flush();
        }
        self.status.state = ProcessState::Finished as u8;
        if terminated {
            self.status.message = Name::new("terminated by signal");
        }
        self.publish_status()?;
        // the final status reaches the readers before the process goes
        if !self.notify.flush(Duration::from_secs(2)) {
            eprintln!("estimator: the final wake-ups of the readers were not sent within 2 s");
        }
        Ok(RunSummary {
            counters: self.assembler.counters(),
            rejected: self.rejected,
            deadline_misses: self.deadline_misses,
            timing: self.timing.counters(),
            terminated,
            non_physical: self.non_physical,
            covariance_resets: self.covariance_resets,
            not_excited: self.not_excited,
            resumed_tick: self.resumed.map(|r| r.tick),
            checkpoints: self
                .checkpointer
                .as_ref()
                .map_or_else(CheckpointCounters::default, Checkpointer::counters),
            checkpoint_failure: self
                .checkpointer
                .as_ref()
                .and_then(Checkpointer::first_failure),
            gripper_glitches: self.estimator.gripper_glitches(),
            checkpoints_set_aside: self.status.checkpoints_set_aside,
        })
    }

    /// The stream begins: connect to every publisher now (iceoryx2 allocates per new
    /// connection), not in the middle of the run; read the simulator's mode; restart the
    /// sensors' deadlines.
    fn start_stream<const N: usize>(
        &mut self,
        ws: &mut FixedWaitSet<N>,
        sim_last: &mut Option<Option<u64>>,
    ) -> Result<(), RunError> {
        self.connect_all()?;
        if let Some(last) = self.timing_mode_from_sim()? {
            *sim_last = Some(last);
        }
        ws.reset_deadlines();
        Ok(())
    }

    /// A message of `sensor` arrived: a sensor reported silent is back (true: status changed).
    fn sensor_heard(&mut self, sensor: Sensor) -> bool {
        if self.status.silent_sensors & sensor.bit() == 0 {
            return false;
        }
        self.status.silent_sensors &= !sensor.bit();
        eprintln!("estimator: {} is back", sensor.name());
        true
    }

    /// Lockstep or realtime, from the simulator's latest status (a real sensor bus publishes
    /// none: realtime). Read before the first tick so it is accounted in the right mode.
    /// Returns the simulator's last tick if its final status was among them.
    fn timing_mode_from_sim(&mut self) -> Result<Option<Option<u64>>, RunError> {
        let mut last = None;
        while let Some((_, st)) = self.sim_status.receive()? {
            self.timing.set_realtime(st.lockstep == 0);
            if matches!(
                st.state(),
                Some(ProcessState::Finished) | Some(ProcessState::Failed)
            ) {
                last = Some(st.last());
            }
        }
        Ok(last)
    }

    fn connect_all(&self) -> Result<(), RunError> {
        self.sensors.resolver.update_connections()?;
        self.sensors.tachometer.update_connections()?;
        self.sensors.accelerometer.update_connections()?;
        self.sensors.base_nav.update_connections()?;
        self.sensors.actuator.update_connections()?;
        self.sim_status.update_connections()?;
        Ok(())
    }

    /// Reads every pending message of `sensor` (first its listener's wake-ups with
    /// `events`: the wait set reported it); returns how many arrived.
    fn drain_sensor(
        &mut self,
        sensor: Sensor,
        events: bool,
        on_tick: &mut impl FnMut(u64),
    ) -> Result<u64, RunError> {
        let mut n = 0u64;
        macro_rules! drain {
            ($rx:expr, $variant:ident) => {{
                if events {
                    $rx.drain_events()?;
                }
                loop {
                    n += 1;
                    match $rx.receive() {
                        Ok(Some((h, m))) => self.take(h, SensorMsg::$variant(m), on_tick)?,
                        Ok(None) => {
                            n -= 1;
                            break;
                        }
                        // another build's message: refused and counted, the loop goes on
                        Err(ReceiveError::Layout { .. }) => self.assembler.count_layout_mismatch(),
                        Err(e) => return Err(e.into()),
                    }
                }
            }};
        }
        match sensor {
            Sensor::Resolver => drain!(self.sensors.resolver, Resolver),
            Sensor::Tachometer => drain!(self.sensors.tachometer, Tachometer),
            Sensor::Accelerometer => drain!(self.sensors.accelerometer, Accelerometer),
            Sensor::BaseNav => drain!(self.sensors.base_nav, BaseNav),
            Sensor::Actuator => drain!(self.sensors.actuator, Actuator),
        }
        Ok(n)
    }

    fn take(
        &mut self,
        h: MsgHeader,
        msg: SensorMsg,
        on_tick: &mut impl FnMut(u64),
    ) -> Result<(), RunError> {
        let recv_ns = self.timing.received(h.tick, h.sent_ns);
        // a lockstep stream runs ahead by design: a starved estimator's queued messages are
        // old, not stale (the simulator waits for their estimates); realtime only
        let max_age_ns = if self.timing.realtime() {
            self.max_age_ns
        } else {
            u64::MAX
        };
        let accepted = self
            .assembler
            .accept_received(&h, recv_ns, max_age_ns, &msg);
        let (tick, sample) = match accepted {
            Ok(Some(done)) => done,
            Ok(None) => return Ok(()),
            Err(why) => {
                // counted in the assembler's counters
                self.refusals.note(&why);
                return Ok(());
            }
        };
        let start = self.timing.now_ns();
        let e = &mut self.estimates;
        let step = self.estimator.step_into(&sample, e);
        let compute_ns = self.timing.now_ns().saturating_sub(start);
        match step {
            Ok(report) => {
                self.not_excited += u64::from(report.not_excited);
                self.non_physical += u64::from(report.non_physical);
                self.covariance_resets += u64::from(report.covariance_reset);
            }
            Err(why) => {
                self.rejected += 1;
                e.flags = estimate_flags::STEP_REJECTED;
                e.residual_norm = f64::NAN;
                e.health = f64::NAN;
                self.refusals
                    .note(&format_args!("tick {tick}: sample refused: {why}"));
            }
        }
        if self.status.silent_sensors != 0 {
            e.flags |= estimate_flags::SENSOR_SILENT;
        }
        e.flags |= std::mem::take(&mut self.pending_flags);
        e.phase = self.estimator.phase() as u8;
        e.compute_ns = compute_ns;
        e.sensor_sent_ns = h.sent_ns;
        e.received_ns = recv_ns;
        let t = sample.t();
        self.estimates_tx.write(tick, t, &self.estimates)?;
        self.status.has_tick = 1;
        self.status.last_tick = tick;
        self.status.ticks += 1;
        self.last_t = t;
        if let Some(c) = &mut self.checkpointer {
            self.estimator.checkpoint(c, tick, t);
        }
        if self.status.ticks % self.opts.status_every.max(1) == 0 {
            self.publish_status()?;
        }
        // the tick's processing ends here: assembly, step, publication, checkpoint, status
        self.timing.completed(tick, h.sent_ns, recv_ns);
        self.last_sent_ns = Some(h.sent_ns);
        on_tick(tick);
        Ok(())
    }

    fn publish_status(&mut self) -> Result<(), RunError> {
        let c = self.assembler.counters();
        let s = &mut self.status;
        s.incomplete = c.incomplete;
        s.duplicates = c.duplicates;
        s.gaps = c.gaps;
        s.invalid = c.invalid + self.rejected;
        s.deadline_misses = self.deadline_misses;
        let t = self.timing.counters();
        s.budget_misses = t.budget_misses;
        s.late_ticks = t.late_ticks;
        s.out_of_order = c.out_of_order;
        s.stale = c.stale;
        s.layout_mismatch = c.layout_mismatch;
        s.beyond_horizon = c.beyond_horizon;
        s.gripper_glitches = self.estimator.gripper_glitches();
        if let Some(cp) = &self.checkpointer {
            let k = cp.counters();
            s.checkpoints_written = k.written;
            s.checkpoint_failures = k.failures;
            s.checkpoints_skipped = k.skipped;
        }
        s.non_physical = self.non_physical;
        s.covariance_resets = self.covariance_resets;
        s.not_excited = self.not_excited;
        self.status_tx.write(s.last_tick, self.last_t, s)?;
        Ok(())
    }
}

/// The wait before a tick due at `due_ns` when spinning `spin_ns` around it, at `now_ns`:
/// sleep until `spin_ns` before it (at most `heartbeat`), then zero (poll) until `spin_ns`
/// after it; past that window the tick is late and the loop sleeps again.
pub fn spin_timeout(due_ns: u64, spin_ns: u64, now_ns: u64, heartbeat: Duration) -> Duration {
    if now_ns.saturating_add(spin_ns) < due_ns {
        heartbeat.min(Duration::from_nanos(due_ns - spin_ns - now_ns))
    } else if now_ns < due_ns.saturating_add(spin_ns) {
        Duration::ZERO
    } else {
        heartbeat
    }
}

/// The numerical-health bits of one accepted step: such estimates are flagged, never valid.
pub fn health_flags(report: &estimator_core::phases::StepReport) -> u32 {
    let mut f = 0;
    if report.captured_now {
        f |= estimate_flags::CAPTURED_NOW;
    }
    if report.non_physical > 0 {
        f |= estimate_flags::NON_PHYSICAL;
    }
    if report.covariance_reset {
        f |= estimate_flags::COVARIANCE_RESET;
    }
    if report.gripper_pending {
        f |= estimate_flags::GRIPPER_PENDING;
    }
    if report.not_excited > 0 {
        f |= estimate_flags::NOT_EXCITED;
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use estimator_core::phases::StepReport;

    #[test]
    fn the_first_refusals_are_kept_with_their_reason_and_the_rest_counted() {
        let mut r = FirstRefusals::default();
        for tick in 0..25 {
            r.note(&format_args!("tick {tick}: refused"));
        }
        r.note(&"x".repeat(1000));
        let kept: Vec<&str> = r.iter().collect();
        assert_eq!(kept.len(), REFUSALS_KEPT);
        assert_eq!((kept[0], kept[19]), ("tick 0: refused", "tick 19: refused"));
        assert_eq!(r.more, 6);
        // a reason longer than the buffer is cut, not dropped
        let mut long = FirstRefusals::default();
        long.note(&"x".repeat(1000));
        assert_eq!(long.iter().next().map(str::len), Some(REFUSAL_TEXT));
    }

    #[test]
    fn the_spin_window_is_around_the_due_time() {
        let hb = Duration::from_millis(200);
        let (due, spin) = (10_000_000, 300_000);
        // long before: sleep until the window opens
        assert_eq!(
            spin_timeout(due, spin, 0, hb),
            Duration::from_nanos(9_700_000)
        );
        // a heartbeat shorter than that wins
        assert_eq!(
            spin_timeout(due, spin, 0, Duration::from_millis(1)),
            Duration::from_millis(1)
        );
        // inside the window, before and after the due time: poll
        for now in [9_700_000, 9_999_999, 10_000_000, 10_299_999] {
            assert_eq!(spin_timeout(due, spin, now, hb), Duration::ZERO, "{now}");
        }
        // past it: the tick is late, sleep again
        assert_eq!(spin_timeout(due, spin, 10_300_000, hb), hb);
        // a due time within the first spin of the clock does not underflow
        assert_eq!(spin_timeout(100, spin, 0, hb), Duration::ZERO);
    }

    #[test]
    fn unhealthy_steps_are_flagged_not_valid() {
        let ok = StepReport {
            residual_norm: 0.0,
            captured_now: false,
            covariance_reset: false,
            not_excited: 0,
            non_physical: 0,
            gripper_pending: false,
        };
        assert_eq!(health_flags(&ok) & estimate_flags::NOT_VALID, 0);
        let f = health_flags(&StepReport {
            not_excited: 3,
            ..ok
        });
        assert_eq!(f, estimate_flags::NOT_EXCITED);
        let f = health_flags(&StepReport {
            non_physical: 2,
            ..ok
        });
        assert_eq!(f, estimate_flags::NON_PHYSICAL);
        let f = health_flags(&StepReport {
            covariance_reset: true,
            captured_now: true,
            ..ok
        });
        assert_eq!(
            f,
            estimate_flags::COVARIANCE_RESET | estimate_flags::CAPTURED_NOW
        );
        assert_ne!(f & estimate_flags::NOT_VALID, 0);
    }
}
