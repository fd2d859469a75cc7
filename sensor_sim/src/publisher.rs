//! Live publication of samples on the sensor services (`sensor_sim run` / `sensor_sim replay`).
//!
//! Two pacing modes:
//! - realtime: one tick per period of the wall clock (100 Hz for the paper's scenarios), like a
//!   hardware-in-the-loop rig; consumers that fall behind lose the oldest messages.
//! - lockstep: as fast as possible and lossless. The publisher runs at most
//!   [`LOCKSTEP_WINDOW`] ticks ahead of the slowest acknowledging consumer (the estimator's
//!   estimates, and the monitor's status when `ack_monitor`); every subscriber buffer is larger
//!   than that window, so no message is ever overwritten and no publisher ever blocks. A
//!   monitor that stops acknowledging for [`MONITOR_ACK_TIMEOUT`] is dropped from the ack set
//!   (the run goes on); an estimator that stops for [`ESTIMATOR_ACK_TIMEOUT`] is an error.

use crate::schedule::{OverrunPolicy, Schedule, ScheduleCounters, Slot};
use crate::truth::Truth;
use robot_ipc::{
    create_node, ConfigError, FixedWaitSet, IpcSettings, MonotonicClock, Node, Qos, ReceiveError,
    Receiver, ResidentWriter, RingReader, SendError, Sender, SetupError, TickError, TickNotifier,
    WaitOutcome, WaitSetError,
};
use shared_types::messages::{
    self, Accelerometer, Actuator, BaseNav, Estimates, Name, ProcessKind, ProcessState, Resolver,
    Sensor, Status, Tachometer,
};
use shared_types::services::{self as names, LOCKSTEP_WINDOW};
use shared_types::spatial::{SpatialSample, SpatialSampleLogWriter, SPATIAL_PARAMS_PER_BODY};
use shared_types::{BodyParam, Sample, SampleLogWriter, MAX_BODIES};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A monitor silent this long while the publisher waits for it is dropped from the ack set.
pub const MONITOR_ACK_TIMEOUT: Duration = Duration::from_secs(2);
/// An estimator silent this long while the publisher waits for it ends the run with an error.
pub const ESTIMATOR_ACK_TIMEOUT: Duration = Duration::from_secs(20);

/// How ticks are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Realtime,
    Lockstep,
}

/// Publication settings.
#[derive(Debug, Clone)]
pub struct PublishOptions {
    pub ipc: IpcSettings,
    pub mode: Mode,
    /// Ticks per second of wall time in realtime mode.
    pub rate_hz: f64,
    /// Realtime: a tick published later than its due time + this is an overrun.
    pub overrun_tolerance: Duration,
    /// Realtime: what happens to a tick whose slot has passed.
    pub overrun_policy: OverrunPolicy,
    /// Lockstep: also wait for the ground monitor's acknowledgements.
    pub ack_monitor: bool,
    /// Write every published sample here (INTERFACE.md sample log).
    pub samples_out: Option<PathBuf>,
    /// How long to wait for the consumers to come up.
    pub startup_timeout: Duration,
    /// Test-only fault injection (`crate::faults`); empty in flight.
    pub faults: crate::faults::FaultPlan,
}

/// Publication failed.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error(transparent)]
    Send(#[from] SendError),
    #[error(transparent)]
    Tick(#[from] TickError),
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    #[error(transparent)]
    Wait(#[from] WaitSetError),
    #[error("no {0} came up within {1:?}")]
    StartupTimeout(&'static str, Duration),
    #[error("the estimator stopped acknowledging at tick {0:?} (waited {1:?})")]
    EstimatorStalled(Option<u64>, Duration),
    #[error("samples file {path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("interrupted by signal")]
    Terminated,
}

/// What a publication did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PublishSummary {
    pub ticks: u64,
    pub wall: Duration,
    /// Lockstep: the monitor stopped acknowledging and was dropped from the ack set.
    pub monitor_dropped: bool,
    /// Realtime: the schedule's on-time / overrun / skipped counts.
    pub schedule: ScheduleCounters,
}

struct Acker {
    rx_est: RingReader<Estimates>,
    rx_mon: Receiver<Status>,
    est: Option<u64>,
    mon: Option<u64>,
    mon_active: bool,
}

/// Output buffer of `--samples-out`, bytes (a sample row is ~500 B).
const SAMPLES_OUT_BUFFER: usize = 64 << 10;

/// `--samples-out` in the log format of the robot's kind.
enum SamplesLog {
    Planar(SampleLogWriter<ResidentWriter<std::fs::File>>),
    Spatial(SpatialSampleLogWriter<ResidentWriter<std::fs::File>>),
}

impl SamplesLog {
    fn finish(self) -> std::io::Result<()> {
        match self {
            SamplesLog::Planar(w) => w.finish().map(drop),
            SamplesLog::Spatial(w) => w.finish().map(drop),
        }
    }
}

/// The true parameters of a spatial robot as its truth message: `params` is `[m, c(3),
/// I_C(6)]` per body (the simulator's reported form); bodies beyond the message are dropped.
pub fn spatial_truth(params: &[f64], captured: bool) -> messages::Truth {
    let mut m = messages::Truth::zeroed(messages::robot_kind::SPATIAL);
    m.captured = u8::from(captured);
    for (k, block) in params
        .chunks_exact(SPATIAL_PARAMS_PER_BODY)
        .take(messages::WIRE_MAX_BODIES)
        .enumerate()
    {
        m.value[k][..SPATIAL_PARAMS_PER_BODY].copy_from_slice(block);
        m.n_bodies = k as u32 + 1;
    }
    m
}

/// The simulator's publishing side: one sender per sensor, truth and status. A tick's sensor
/// messages are published without waking anyone, then the tick-complete event wakes the
/// estimator once ([`robot_ipc::tick`]).
pub struct SamplePublisher {
    opts: PublishOptions,
    resolver: Sender<Resolver>,
    tachometer: Sender<Tachometer>,
    accelerometer: Sender<Accelerometer>,
    base_nav: Sender<BaseNav>,
    actuator: Sender<Actuator>,
    tick_done: TickNotifier,
    truth: Sender<messages::Truth>,
    status_tx: Sender<Status>,
    est_status: RingReader<Status>,
    acker: Acker,
    status: Status,
    /// `--samples-out`, written through a buffer resident from start-up
    log: Option<SamplesLog>,
    started: Option<Instant>,
    clock: MonotonicClock,
    schedule: Schedule,
    monitor_dropped: bool,
    prev_tachometer: Option<(u64, f64, Tachometer)>,
    resend: crate::resend::ResendBuffer,
    _node: Node<robot_ipc::ipc::Service>,
}

impl SamplePublisher {
    /// Opens every service for a planar robot; `n_links` and `with_gripper` shape the samples
    /// log.
    pub fn new(
        opts: PublishOptions,
        n_links: usize,
        with_gripper: bool,
    ) -> Result<SamplePublisher, PublishError> {
        SamplePublisher::open(opts, n_links, with_gripper, false)
    }

    /// The same for a spatial robot (samples log in the spatial format; [`Self::publish_spatial`]).
    pub fn new_spatial(
        opts: PublishOptions,
        n_links: usize,
        with_gripper: bool,
    ) -> Result<SamplePublisher, PublishError> {
        SamplePublisher::open(opts, n_links, with_gripper, true)
    }

    fn open(
        opts: PublishOptions,
        n_links: usize,
        with_gripper: bool,
        spatial: bool,
    ) -> Result<SamplePublisher, PublishError> {
        let config = opts.ipc.config()?;
        let node = create_node(&config, ProcessKind::SensorSim)?;
        let src = ProcessKind::SensorSim;
        let svc = names::sensor_service;
        let log = match &opts.samples_out {
            None => None,
            Some(path) => {
                let err = |source| PublishError::Write {
                    path: path.clone(),
                    source,
                };
                let f = std::fs::File::create(path).map_err(err)?;
                let out = ResidentWriter::with_capacity(SAMPLES_OUT_BUFFER, f);
                Some(if spatial {
                    SamplesLog::Spatial(
                        SpatialSampleLogWriter::new(out, n_links, with_gripper).map_err(err)?,
                    )
                } else {
                    SamplesLog::Planar(
                        SampleLogWriter::new(out, n_links, with_gripper).map_err(err)?,
                    )
                })
            }
        };
        let mut status = Status::new(ProcessKind::SensorSim);
        status.lockstep = u8::from(opts.mode == Mode::Lockstep);
        Ok(SamplePublisher {
            resolver: Sender::new(&node, svc(Sensor::Resolver), Qos::SENSOR, src)?,
            tachometer: Sender::new(&node, svc(Sensor::Tachometer), Qos::SENSOR, src)?,
            accelerometer: Sender::new(&node, svc(Sensor::Accelerometer), Qos::SENSOR, src)?,
            base_nav: Sender::new(&node, svc(Sensor::BaseNav), Qos::SENSOR, src)?,
            actuator: Sender::new(&node, svc(Sensor::Actuator), Qos::SENSOR, src)?,
            tick_done: TickNotifier::new(&node)?,
            truth: Sender::new(&node, names::TRUTH_SERVICE, Qos::ESTIMATES, src)?,
            status_tx: Sender::new(&node, names::SIM_STATUS_SERVICE, Qos::STATUS, src)?,
            est_status: RingReader::open(
                &node,
                names::ESTIMATOR_STATUS_SERVICE,
                1,
                opts.startup_timeout,
            )?,
            acker: Acker {
                rx_est: RingReader::open(
                    &node,
                    names::ESTIMATES_SERVICE,
                    names::ESTIMATES_BUFFER,
                    opts.startup_timeout,
                )?,
                rx_mon: Receiver::new(&node, names::MONITOR_STATUS_SERVICE, Qos::STATUS)?,
                est: None,
                mon: None,
                mon_active: opts.ack_monitor,
            },
            status,
            log,
            started: None,
            clock: MonotonicClock,
            schedule: Schedule::new(
                (1e9 / opts.rate_hz.max(1e-3)).round() as u64,
                opts.overrun_tolerance.as_nanos() as u64,
                opts.overrun_policy,
            ),
            monitor_dropped: false,
            prev_tachometer: None,
            resend: crate::resend::ResendBuffer::new(),
            opts,
            _node: node,
        })
    }

    /// Blocks (event-driven) until the estimator, and the monitor if acknowledging, run.
    pub fn wait_for_consumers(&mut self) -> Result<(), PublishError> {
        let deadline = Instant::now() + self.opts.startup_timeout;
        let mut ws = FixedWaitSet::<2>::new();
        ws.attach(&self.est_status, None)?;
        ws.attach(&self.acker.rx_mon, None)?;
        let heartbeat = Duration::from_millis(names::HEARTBEAT_MS);
        let mut est_up = false;
        let mut mon_up = !self.opts.ack_monitor;
        loop {
            if let Some((_, s)) = self.est_status.latest() {
                est_up |= s.state() == Some(ProcessState::Running);
            }
            while let Some((_, s)) = self.acker.rx_mon.receive()? {
                mon_up |= s.state() == Some(ProcessState::Running);
            }
            // the estimator's subscribers exist once it says it runs; check they are connected
            if est_up && mon_up && self.resolver.subscribers() > 0 {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                let who = if est_up {
                    "ground_monitor"
                } else {
                    "estimator"
                };
                return Err(PublishError::StartupTimeout(who, self.opts.startup_timeout));
            }
            self.status_tx.send(0, 0.0, &self.status)?;
            let wait = (deadline - now).min(heartbeat);
            if ws.wait(Some(wait), |_| {})? == WaitOutcome::TerminationRequested {
                return Err(PublishError::Terminated);
            }
            self.est_status.drain_events()?;
            self.acker.rx_mon.drain_events()?;
        }
        self.status.state = ProcessState::Running as u8;
        self.status_tx.send(0, 0.0, &self.status)?;
        Ok(())
    }

    fn drain_acks(&mut self) -> Result<bool, PublishError> {
        let a = &mut self.acker;
        let mut progress = false;
        a.rx_est.drain_events()?;
        while let Some((h, _)) = a.rx_est.take_next() {
            a.est = Some(h.tick);
            progress = true;
        }
        a.rx_mon.drain_events()?;
        while let Some((_, s)) = a.rx_mon.receive()? {
            if let Some(t) = s.last() {
                if a.mon.is_none_or(|m| t > m) {
                    progress = true;
                }
                a.mon = Some(t);
            }
            if matches!(
                s.state(),
                Some(ProcessState::Finished) | Some(ProcessState::Failed)
            ) && a.mon_active
            {
                a.mon_active = false;
                eprintln!("sensor_sim: the ground monitor stopped; no longer waiting for it");
            }
        }
        progress |= self.catch_up_estimator()?;
        Ok(progress)
    }

    /// Lowest tick acknowledged by every active acker (None: nothing yet).
    fn acked(&self) -> Option<u64> {
        let a = &self.acker;
        if a.mon_active {
            match (a.est, a.mon) {
                (Some(e), Some(m)) => Some(e.min(m)),
                _ => None,
            }
        } else {
            a.est
        }
    }

    /// Waits for `tick`'s turn; false: skip it (realtime skip policy, its slot has passed).
    fn pace(&mut self, tick: u64) -> Result<bool, PublishError> {
        match self.opts.mode {
            Mode::Realtime => {
                let slot = self.schedule.next(&self.clock);
                let c = self.schedule.counters();
                self.status.overruns = c.overruns;
                self.status.skipped = c.skipped;
                match slot {
                    Slot::Interrupted => return Err(PublishError::Terminated),
                    Slot::Skip { .. } => return Ok(false),
                    Slot::Publish { .. } => {}
                }
                // housekeeping only (acks pace lockstep, not realtime)
                self.drain_acks()?;
            }
            Mode::Lockstep => {
                let mut ws = FixedWaitSet::<2>::new();
                ws.attach(&self.acker.rx_est, None)?;
                ws.attach(&self.acker.rx_mon, None)?;
                let mut waited_since = Instant::now();
                loop {
                    self.drain_acks()?;
                    let next_unacked = self.acked().map_or(0, |a| a + 1);
                    if tick < next_unacked + LOCKSTEP_WINDOW {
                        break;
                    }
                    let stalled = waited_since.elapsed();
                    let a = &self.acker;
                    if a.mon_active && stalled >= MONITOR_ACK_TIMEOUT && a.est >= a.mon {
                        self.acker.mon_active = false;
                        self.monitor_dropped = true;
                        eprintln!(
                            "sensor_sim: ground monitor silent for {MONITOR_ACK_TIMEOUT:?}; \
                             continuing on the estimator's acknowledgements"
                        );
                        waited_since = Instant::now();
                        continue;
                    }
                    if stalled >= ESTIMATOR_ACK_TIMEOUT {
                        return Err(PublishError::EstimatorStalled(
                            self.acker.est,
                            ESTIMATOR_ACK_TIMEOUT,
                        ));
                    }
                    let outcome = ws.wait(Some(Duration::from_millis(250)), |_| {})?;
                    if outcome == WaitOutcome::TerminationRequested {
                        return Err(PublishError::Terminated);
                    }
                    if self.drain_acks()? {
                        waited_since = Instant::now();
                    }
                }
            }
        }
        Ok(true)
    }

    /// Publishes one tick of a planar robot on every sensor service (and its truth), after
    /// pacing.
    pub fn publish(
        &mut self,
        tick: u64,
        sample: &Sample,
        truth: Option<&Truth>,
    ) -> Result<(), PublishError> {
        self.started.get_or_insert_with(Instant::now);
        if !self.pace(tick)? {
            return Ok(());
        }
        let f = messages::split_sample(sample);
        let truth = truth.map(|tr| {
            let n = tr.n_bodies().min(MAX_BODIES);
            let mut m = messages::Truth::zeroed(messages::robot_kind::PLANAR);
            m.n_bodies = n as u32;
            m.captured = u8::from(sample.gripper);
            for k in 0..n {
                let block = &mut m.value[k];
                block[BodyParam::Mass.offset()] = tr.mass[k];
                block[BodyParam::Izz.offset()] = tr.izz[k];
                block[BodyParam::ComX.offset()] = tr.com[k][0];
                block[BodyParam::ComY.offset()] = tr.com[k][1];
            }
            m
        });
        self.send_tick(tick, sample.t, f, truth.as_ref())?;
        if let (Some(SamplesLog::Planar(log)), Some(path)) = (&mut self.log, &self.opts.samples_out)
        {
            log.write(sample).map_err(|source| PublishError::Write {
                path: path.clone(),
                source,
            })?;
        }
        self.end_tick(tick, sample.t)
    }

    /// Publishes one tick of a spatial robot (INTERFACE.md Extensions order on the same
    /// services), with its truth ([`spatial_truth`]) if given, after pacing.
    pub fn publish_spatial(
        &mut self,
        tick: u64,
        sample: &SpatialSample,
        truth: Option<&messages::Truth>,
    ) -> Result<(), PublishError> {
        self.started.get_or_insert_with(Instant::now);
        if !self.pace(tick)? {
            return Ok(());
        }
        let f = messages::split_spatial_sample(sample);
        self.send_tick(tick, sample.t, f, truth)?;
        if let (Some(SamplesLog::Spatial(log)), Some(path)) =
            (&mut self.log, &self.opts.samples_out)
        {
            log.write(sample).map_err(|source| PublishError::Write {
                path: path.clone(),
                source,
            })?;
        }
        self.end_tick(tick, sample.t)
    }

    /// The messages of one tick: truth first (it is in the monitor's queue before the
    /// estimate of this tick can be), the sensors (faults applied), the tick-complete event.
    /// The clean messages are kept for a resend ([`crate::resend`]).
    fn send_tick(
        &mut self,
        tick: u64,
        t: f64,
        mut f: messages::SensorFrame,
        truth: Option<&messages::Truth>,
    ) -> Result<(), PublishError> {
        self.resend.keep(tick, t, &f);
        self.opts.faults.apply(tick, &mut f);
        if let Some(m) = truth {
            self.truth.send(tick, t, m)?;
        }
        self.send_sensors(tick, t, &f)?;
        self.inject_repeats(tick, t, &f)?;
        self.tick_done.complete()?;
        Ok(())
    }

    /// A tick is out: the status counts it.
    fn end_tick(&mut self, tick: u64, t: f64) -> Result<(), PublishError> {
        self.status.has_tick = 1;
        self.status.last_tick = tick;
        self.status.ticks += 1;
        if self.status.ticks % 100 == 0 {
            self.status_tx.send(tick, t, &self.status)?;
        }
        Ok(())
    }

    /// A restarted estimator resumed from a checkpoint: send it again what it lost
    /// ([`crate::resend`]). Returns whether anything was sent.
    fn catch_up_estimator(&mut self) -> Result<bool, PublishError> {
        let Some((_, st)) = self.est_status.latest() else {
            return Ok(false);
        };
        let Some(from) = self.resend.restarted(&st) else {
            return Ok(false);
        };
        let Some(last) = self.status.last() else {
            return Ok(false);
        };
        // the new instance's subscribers first
        self.resolver.update_connections()?;
        self.tachometer.update_connections()?;
        self.accelerometer.update_connections()?;
        self.base_nav.update_connections()?;
        self.actuator.update_connections()?;
        // acknowledgements now come from the new instance
        self.acker.est = from.checked_sub(1);
        let range = crate::resend::ResendBuffer::range(from, last);
        let (mut sent, mut gone) = (0u64, range.gone());
        for tick in range.ticks() {
            let Some(r) = self.resend.get(tick).copied() else {
                // never published (a realtime tick skipped) or overwritten
                gone += 1;
                continue;
            };
            self.send_sensors(tick, r.t, &r.frame)?;
            self.tick_done.complete()?;
            sent += 1;
            // never more than the window ahead of the resumed estimator (its buffers hold
            // SENSOR_BUFFER ticks)
            if sent % LOCKSTEP_WINDOW == 0 {
                self.wait_estimator_ack(tick.saturating_sub(LOCKSTEP_WINDOW / 2))?;
            }
        }
        eprintln!(
            "sensor_sim: estimator restarted, resumed after tick {}: sent ticks {from}..={last} \
             again ({sent} sent, {gone} no longer retained)",
            st.resume_tick
        );
        Ok(sent > 0)
    }

    /// Waits (bounded by [`ESTIMATOR_ACK_TIMEOUT`]) until the estimator acknowledged `tick`.
    fn wait_estimator_ack(&mut self, tick: u64) -> Result<(), PublishError> {
        let until = Instant::now() + ESTIMATOR_ACK_TIMEOUT;
        loop {
            self.acker.rx_est.drain_events()?;
            while let Some((h, _)) = self.acker.rx_est.take_next() {
                self.acker.est = Some(h.tick);
            }
            if self.acker.est.is_some_and(|e| e >= tick) {
                return Ok(());
            }
            if robot_ipc::signals::termination_requested() {
                return Err(PublishError::Terminated);
            }
            if Instant::now() >= until {
                return Err(PublishError::EstimatorStalled(
                    self.acker.est,
                    ESTIMATOR_ACK_TIMEOUT,
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The five sensor messages of one tick, waking no one (the tick-complete event follows).
    fn send_sensors(
        &self,
        tick: u64,
        t: f64,
        f: &messages::SensorFrame,
    ) -> Result<(), PublishError> {
        self.resolver.send_quiet(tick, t, &f.resolver)?;
        self.tachometer.send_quiet(tick, t, &f.tachometer)?;
        self.accelerometer.send_quiet(tick, t, &f.accelerometer)?;
        self.base_nav.send_quiet(tick, t, &f.base_nav)?;
        self.actuator.send_quiet(tick, t, &f.actuator)?;
        Ok(())
    }

    /// Fault injection: a duplicate of this tick's resolver message and the previous tick's
    /// tachometer message again (out of order), see [`crate::faults`].
    fn inject_repeats(
        &mut self,
        tick: u64,
        t: f64,
        f: &messages::SensorFrame,
    ) -> Result<(), PublishError> {
        if self.opts.faults.repeat_after(tick) {
            self.resolver.send_quiet(tick, t, &f.resolver)?;
            if let Some((pt, ptime, prev)) = &self.prev_tachometer {
                self.tachometer.send_quiet(*pt, *ptime, prev)?;
            }
        }
        if self.opts.faults.repeat_every.is_some() {
            self.prev_tachometer = Some((tick, t, f.tachometer));
        }
        Ok(())
    }

    /// Ends the stream: flushes the samples log and announces the last tick.
    pub fn finish(mut self, failure: Option<&str>) -> Result<PublishSummary, PublishError> {
        if let (Some(log), Some(path)) = (self.log.take(), &self.opts.samples_out) {
            log.finish().map_err(|source| PublishError::Write {
                path: path.clone(),
                source,
            })?;
        }
        self.status.state = match failure {
            None => ProcessState::Finished as u8,
            Some(_) => ProcessState::Failed as u8,
        };
        if let Some(m) = failure {
            self.status.message = Name::new(m);
        }
        self.status_tx
            .send(self.status.last_tick, 0.0, &self.status)?;
        Ok(PublishSummary {
            ticks: self.status.ticks,
            wall: self.started.map_or(Duration::ZERO, |s| s.elapsed()),
            monitor_dropped: self.monitor_dropped,
            schedule: self.schedule.counters(),
        })
    }
}

/// Number of links of a sample log, from its header (`q1..qn` columns).
pub fn links_in_log(path: &std::path::Path) -> Result<usize, String> {
    use std::io::BufRead;
    let f = std::fs::File::open(path).map_err(|e| format!("sample log {}: {e}", path.display()))?;
    let mut first = String::new();
    std::io::BufReader::new(f)
        .read_line(&mut first)
        .map_err(|e| format!("sample log {}: {e}", path.display()))?;
    let cols: Vec<&str> = first.trim().split(',').map(str::trim).collect();
    let n = (1..=shared_types::MAX_LINKS)
        .take_while(|k| cols.contains(&format!("q{k}").as_str()))
        .count();
    if n == 0 {
        return Err(format!(
            "sample log {}: header has no joint column q1",
            path.display()
        ));
    }
    Ok(n)
}
