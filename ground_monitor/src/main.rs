//! `ground_monitor`: subscribes to estimates, truth and status, shows a console view while the
//! run goes, and at the end prints a summary and writes `estimates.csv` (INTERFACE.md format)
//! and `run_record.postcard`. It only subscribes (safe-overflow services): a slow or stopped
//! monitor never blocks the estimator. Its status doubles as the lockstep acknowledgement.

use clap::Parser;
use ground_monitor::latency::{self, Latencies};
use ground_monitor::pending::{HeldRows, PendingByTick};
use ground_monitor::record::{self, error_pct, Frame, RecordWriter, Row, RunSummary};
use hdrhistogram::Histogram;
use robot_ipc::{
    create_node, monotonic_ns, FixedWaitSet, Qos, Receiver, ResidentWriter, RingReader, Sender,
    WaitOutcome,
};
use shared_types::messages::{
    estimate_flags, Estimates, EstimatorInfo, ProcessKind, ProcessState, Status, Truth, WirePhase,
    LAYOUT_VERSION,
};
// the largest robot of either kind (80 parameters of a spatial robot)
use shared_types::messages::WIRE_MAX_PARAMS as MAX_PARAMS;
use shared_types::services as names;
use shared_types::EstimatesCsvWriter;
use std::fmt::Write as _;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "ground_monitor",
    version,
    about = "Ground console of the inertia estimator"
)]
struct Cli {
    /// directory for estimates.csv, run_record.postcard, summary.txt and latency.tsv
    /// (created if missing)
    #[arg(long, value_name = "DIR", alias = "out-dir", default_value = ".")]
    output_dir: PathBuf,
    /// console refresh period, ms
    #[arg(long, default_value_t = 250)]
    refresh_ms: u64,
    /// plain appended lines even on a terminal
    #[arg(long)]
    plain: bool,
    /// after the estimator finished, stop waiting for missing estimates after this long, ms
    #[arg(long, default_value_t = 1000)]
    grace_ms: u64,
    /// seconds to wait for the estimator to come up
    #[arg(
        long,
        value_name = "SECONDS",
        alias = "startup-timeout",
        default_value_t = 30.0
    )]
    startup_timeout_s: f64,
    #[command(flatten)]
    ipc: robot_ipc::IpcArgs,
    #[command(flatten)]
    rt: robot_ipc::RealtimeArgs,
    /// no IPC: read a recorded run_record.postcard and print its summary
    #[arg(long, value_name = "RECORD")]
    read_record: Option<PathBuf>,
    /// with --read-record: also write every recorded row (values, sigmas, truth, flags,
    /// latencies) to this CSV
    #[arg(
        long,
        value_name = "FILE",
        alias = "rows-csv",
        requires = "read_record"
    )]
    rows_output: Option<PathBuf>,
}

/// The monitor stopped on an error.
#[derive(Debug, thiserror::Error)]
enum MonitorError {
    #[error(transparent)]
    Config(#[from] robot_ipc::ConfigError),
    #[error(transparent)]
    Setup(#[from] robot_ipc::SetupError),
    #[error(transparent)]
    Receive(#[from] robot_ipc::ReceiveError),
    #[error(transparent)]
    Send(#[from] robot_ipc::SendError),
    #[error(transparent)]
    Wait(#[from] robot_ipc::WaitSetError),
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("run record {path}: {source}")]
    Record {
        path: PathBuf,
        source: record::RecordError,
    },
}

fn write_err(path: &Path) -> impl Fn(std::io::Error) -> MonitorError + '_ {
    move |source| MonitorError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// Truth messages waiting for their estimate: beyond this many (41 s at 100 Hz with no
/// estimate, e.g. no estimator) the oldest is dropped and counted.
const TRUTH_PENDING_CAP: usize = 4096;
/// Rows held for `estimates.csv` until the estimator's names arrive (its info is published
/// before its first estimate, so this is a margin: the estimates ring's depth); beyond it rows
/// are counted as unwritten (they are in the run record).
const CSV_PENDING_CAP: usize = names::ESTIMATES_BUFFER;
/// Output buffers of `run_record.postcard` and `estimates.csv`, bytes (resident from start-up).
const FILE_BUFFER: usize = 64 << 10;
/// The console text of one refresh (a full table of 18 parameters is ~3 KiB).
const CONSOLE_BYTES: usize = 16 << 10;
/// The record file is flushed at least this often, so a killed monitor loses at most this much.
const RECORD_FLUSH: Duration = Duration::from_millis(record::RECORD_FLUSH_MS);

type RecordFile = RecordWriter<ResidentWriter<std::fs::File>>;
type CsvFile = EstimatesCsvWriter<ResidentWriter<std::fs::File>>;

struct Monitor {
    cli: Cli,
    tty: bool,
    info: Option<EstimatorInfo>,
    /// counters and convergence, accumulated row by row (the rows go to `record`)
    summary: RunSummary,
    record: RecordFile,
    /// truth by tick, until its estimate arrives
    truth: PendingByTick<Truth>,
    csv: Option<CsvFile>,
    /// the buffer `estimates.csv` is written through, allocated before the file can be created
    csv_buffer: Option<Vec<u8>>,
    /// rows (t, values) received before the estimator's names
    csv_pending: HeldRows,
    /// per-hop latency histograms; hop 1 is the estimator's compute time, hop 2 the delivery
    hops: Latencies,
    /// the row being recorded, its vectors reused from tick to tick
    row: Row,
    /// room for a row's truth while the row has none
    truth_spare: Vec<f64>,
    /// the console text of one refresh
    console: String,
    last_tick: Option<u64>,
    est_status: Option<Status>,
    sim_status: Option<Status>,
    rate_mark: (Instant, u64),
    rate: f64,
    started: Instant,
}

impl Monitor {
    fn csv_path(&self) -> PathBuf {
        self.cli.output_dir.join("estimates.csv")
    }

    fn record_path(&self) -> PathBuf {
        self.cli.output_dir.join("run_record.postcard")
    }

    fn write_frame(&mut self, frame: &Frame) -> Result<(), MonitorError> {
        let r = self.record.write(frame);
        r.map_err(write_err(&self.record_path()))
    }

    fn on_truth(&mut self, tick: u64, truth: Truth) {
        self.truth.insert(tick, truth);
        self.summary.totals.truth_dropped = self.truth.dropped;
    }

    fn on_info(&mut self, info: EstimatorInfo) -> Result<(), MonitorError> {
        if self.info.is_some() {
            return Ok(());
        }
        let names: Vec<String> = info.names().map(str::to_string).collect();
        self.write_frame(&Frame::Info {
            model_name: info.model_name.as_str().to_string(),
            names: names.clone(),
        })?;
        let path = self.csv_path();
        let f = std::fs::File::create(&path).map_err(write_err(&path))?;
        let out = match self.csv_buffer.take() {
            Some(b) => ResidentWriter::with_buffer(b, f),
            None => ResidentWriter::with_capacity(FILE_BUFFER, f),
        };
        let mut w = EstimatesCsvWriter::new(out, &names).map_err(write_err(&path))?;
        // rows that arrived before the names
        self.csv_pending
            .drain(|t, values| w.write(t, values))
            .map_err(write_err(&path))?;
        self.summary.set_names(names);
        self.csv = Some(w);
        self.info = Some(info);
        Ok(())
    }

    fn on_estimates(
        &mut self,
        tick: u64,
        t: f64,
        sent_ns: u64,
        e: &Estimates,
    ) -> Result<(), MonitorError> {
        // before the repeat check: a lockstep resume starts with ticks already recorded
        if e.flags & estimate_flags::RESUMED != 0 {
            self.summary.on_resumed(tick);
            self.write_frame(&Frame::Resumed { tick })?;
            eprintln!("ground_monitor: the estimator resumed from a checkpoint at tick {tick}");
        }
        if let Some(last) = self.last_tick {
            if tick <= last {
                // a resumed estimator re-processes from its checkpoint: already recorded
                self.summary.totals.repeated += 1;
                return Ok(());
            }
            if tick > last + 1 {
                self.on_gap(last + 1, tick - 1)?;
            }
        } else if tick > 0 {
            self.on_gap(0, tick - 1)?;
        }
        self.last_tick = Some(tick);
        if e.flags & estimate_flags::NON_PHYSICAL != 0 {
            self.summary.totals.non_physical_rows += 1;
        }
        if e.flags & estimate_flags::NOT_EXCITED != 0 {
            self.summary.totals.not_excited_rows += 1;
        }
        if e.flags & estimate_flags::COVARIANCE_RESET != 0 {
            self.summary.totals.covariance_reset_rows += 1;
        }
        let hops = latency::of_tick(e, sent_ns, monotonic_ns());
        self.hops.record(hops);
        let truth = self.truth.take(tick);
        if e.flags & estimate_flags::CAPTURED_NOW != 0 {
            self.summary.totals.capture_t = Some(t);
        }
        // the row's vectors are the previous row's: no allocation per estimate
        let mut row = std::mem::replace(&mut self.row, Row::empty());
        row.tick = tick;
        row.t = t;
        row.phase = e.phase;
        row.flags = e.flags;
        row.not_excited = e.not_excited_mask();
        row.values.clear();
        row.values.extend_from_slice(e.values());
        row.sigmas.clear();
        row.sigmas.extend_from_slice(e.sigmas());
        row.residual_norm = e.residual_norm;
        row.health = e.health;
        row.compute_ns = e.compute_ns;
        row.latency_ns = hops[2];
        row.sensor_to_estimator_ns = hops[0];
        row.end_to_end_ns = hops[3];
        let mut tv = row
            .truth
            .take()
            .unwrap_or_else(|| std::mem::take(&mut self.truth_spare));
        tv.clear();
        let complete = match (&self.info, truth) {
            // the truth of another robot kind is no truth of these parameters
            (Some(info), Some(tr)) if tr.robot == info.robot => {
                (0..info.n_params as usize).all(|i| {
                    let v = info
                        .slot(i)
                        .and_then(|(body, offset)| tr.value_at(body, offset));
                    tv.extend(v);
                    v.is_some()
                })
            }
            _ => false,
        };
        if complete {
            row.truth = Some(tv);
        } else {
            self.truth_spare = tv;
        }
        if row.flags & estimate_flags::STEP_REJECTED == 0 {
            if let Some(w) = &mut self.csv {
                let path = self.cli.output_dir.join("estimates.csv");
                w.write(row.t, &row.values).map_err(write_err(&path))?;
            } else if !self.csv_pending.push(row.t, &row.values) {
                self.summary.totals.csv_unwritten += 1;
            }
        }
        self.summary.on_row(&row);
        let frame = Frame::Row(row);
        let written = self.write_frame(&frame);
        if let Frame::Row(row) = frame {
            self.row = row;
        }
        written
    }

    fn on_gap(&mut self, first: u64, last: u64) -> Result<(), MonitorError> {
        self.summary.on_gap(first, last);
        self.write_frame(&Frame::Gap { first, last })
    }

    /// The console text, written into the monitor's resident console buffer.
    fn view(&mut self) -> &str {
        let now = Instant::now();
        let dt = now.duration_since(self.rate_mark.0).as_secs_f64();
        if dt > 0.0 {
            self.rate = (self.summary.totals.rows - self.rate_mark.1) as f64 / dt;
        }
        self.rate_mark = (now, self.summary.totals.rows);
        let q = |h: &Histogram<u64>, p: f64| h.value_at_quantile(p) as f64 / 1000.0;
        let s = &mut self.console;
        s.clear();
        let Some(last) = self.summary.last_row() else {
            let _ = writeln!(
                s,
                "ground_monitor: waiting for estimates ({:.1} s)",
                self.started.elapsed().as_secs_f64()
            );
            return s;
        };
        let phase = WirePhase::from_u8(last.phase).map_or("?", WirePhase::name);
        let est = self
            .est_status
            .unwrap_or(Status::new(ProcessKind::Estimator));
        let (compute, delivery) = (self.hops.hop(1), self.hops.hop(2));
        if !self.tty {
            let _ = write!(
                s,
                "tick {} t={:.2}s {} health={:.2} rate={:.0}/s gaps={} incomplete={} dup={} invalid={} stale={} ooo={} silent={:#04x} flags={} nonphys={} covreset={} compute p50={:.1}us p99={:.1}us max={:.1}us e2e p50={:.1}us p99={:.1}us budget_misses={} late={} sim_overruns={} sim_skipped={} ckpt_set_aside={}",
                last.tick, last.t, phase, last.health, self.rate, self.summary.totals.monitor_gaps + est.gaps,
                est.incomplete, est.duplicates, est.invalid, est.stale, est.out_of_order,
                est.silent_sensors, FlagText(last.flags), self.summary.totals.non_physical_rows,
                self.summary.totals.covariance_reset_rows,
                q(compute, 0.5), q(compute, 0.99), compute.max() as f64 / 1000.0,
                q(self.hops.hop(3), 0.5), q(self.hops.hop(3), 0.99),
                est.budget_misses, est.late_ticks,
                self.sim_status.map_or(0, |s| s.overruns), self.sim_status.map_or(0, |s| s.skipped),
                est.checkpoints_set_aside,
            );
            for (j, name) in self.summary.names.iter().enumerate() {
                let err = last
                    .truth
                    .as_ref()
                    .and_then(|tr| error_pct(last.values[j], tr[j]));
                let _ = match err {
                    Some(e) => write!(s, " {name}={:.6}({e:+.3}%)", last.values[j]),
                    None => write!(s, " {name}={:.6}", last.values[j]),
                };
                if last.not_excited >> j & 1 == 1 {
                    s.push_str("[not-excited]");
                }
            }
            s.push('\n');
            return s;
        }
        s.push_str("\x1b[H\x1b[2J");
        let _ = writeln!(
            s,
            "space-robot inertia estimator — {}   tick {}  t = {:.2} s  phase: {}",
            self.info.as_ref().map_or("", |i| i.model_name.as_str()),
            last.tick,
            last.t,
            phase
        );
        let sim = self
            .sim_status
            .map_or("?", |s| s.state().map_or("?", ProcessState::name));
        let _ = writeln!(
            s,
            "rate {:.0} ticks/s   sim: {}   estimator: {}   silent sensors: {:#04x}",
            self.rate,
            sim,
            est.state().map_or("?", ProcessState::name),
            est.silent_sensors
        );
        let _ = writeln!(
            s,
            "missing at monitor {}   estimator: incomplete {}  duplicates {}  gaps {}  invalid {}  deadline misses {}",
            self.summary.totals.monitor_gaps, est.incomplete, est.duplicates, est.gaps, est.invalid, est.deadline_misses
        );
        let _ = writeln!(
            s,
            "refused: out of order {}  stale {}  layout {}   flags now: {}   non-physical rows {}  covariance resets {}{}",
            est.out_of_order, est.stale, est.layout_mismatch, FlagText(last.flags),
            self.summary.totals.non_physical_rows, self.summary.totals.covariance_reset_rows,
            if last.flags & estimate_flags::NOT_VALID != 0 { "   ** ESTIMATE NOT VALID **" } else { "" }
        );
        let _ = writeln!(
            s,
            "beyond horizon {}  gripper glitches {}   checkpoints: {} written  {} failed  {} skipped (writer busy)  {} set aside (defective)",
            est.beyond_horizon, est.gripper_glitches, est.checkpoints_written, est.checkpoint_failures,
            est.checkpoints_skipped, est.checkpoints_set_aside
        );
        let _ = writeln!(
            s,
            "compute p50 {:.1} us  p99 {:.1} us  max {:.1} us    delivery latency p50 {:.1} us  p99 {:.1} us",
            q(compute, 0.5), q(compute, 0.99), compute.max() as f64 / 1000.0,
            q(delivery, 0.5), q(delivery, 0.99),
        );
        let sim_st = self
            .sim_status
            .unwrap_or(Status::new(ProcessKind::SensorSim));
        let _ = writeln!(
            s,
            "sensor->estimator p50 {:.1} us  p99 {:.1} us   end to end p50 {:.1} us  p99 {:.1} us  max {:.1} us",
            q(self.hops.hop(0), 0.5), q(self.hops.hop(0), 0.99),
            q(self.hops.hop(3), 0.5), q(self.hops.hop(3), 0.99), self.hops.hop(3).max() as f64 / 1000.0,
        );
        let _ = writeln!(
            s,
            "deadlines: estimator budget misses {}  late ticks {}   sensor overruns {}  skipped {}",
            est.budget_misses, est.late_ticks, sim_st.overruns, sim_st.skipped,
        );
        if last.health.is_finite() {
            let _ = writeln!(
                s,
                "trajectory fit health chi^2/N {:.2} (1: the model matches the noise; above 4 the fit restarts)",
                last.health
            );
        }
        s.push('\n');
        let _ = writeln!(
            s,
            "{:<14} {:>16} {:>16} {:>10} {:>14}",
            "parameter", "estimate", "truth", "error %", "sigma"
        );
        for (j, name) in self.summary.names.iter().enumerate() {
            let tr = last.truth.as_ref().map(|t| t[j]);
            let _ = write!(s, "{:<14} {:>16.6} ", name, last.values[j]);
            let _ = match tr {
                Some(t) => write!(s, "{t:>16.6} "),
                None => write!(s, "{:>16} ", "-"),
            };
            let _ = match tr.and_then(|t| error_pct(last.values[j], t)) {
                Some(e) => write!(s, "{e:>+10.4} "),
                None => write!(s, "{:>10} ", "-"),
            };
            let excited = last.not_excited >> j & 1 == 0;
            let sigma = last.sigmas[j];
            let _ = if sigma.is_finite() {
                write!(s, "{sigma:>14.4e}")
            } else {
                // infinite: the estimator withholds it (not yet known); NaN: it has none
                write!(
                    s,
                    "{:>14}",
                    if sigma.is_nan() { "none" } else { "withheld" }
                )
            };
            let _ = writeln!(
                s,
                "{}",
                if excited {
                    ""
                } else {
                    "  NOT EXCITED (prior, not converged)"
                }
            );
        }
        s.push_str(
            "sigma: the estimator's own 1-sigma; with [estimator.noise] from the sensor noise, \
             bias-compensated; without, from the force residuals only (blind to the noise \
             bias: optimistic on noisy data); withheld: not yet known (the trajectory fit \
             reports one only from a pass that matches the data)\n",
        );
        s
    }

    fn finish(mut self) -> Result<(), MonitorError> {
        let path = self.csv_path();
        if self.csv.is_none() && self.summary.totals.rows > 0 {
            self.summary.totals.csv_unwritten += self.csv_pending.len() as u64;
            eprintln!(
                "ground_monitor: no estimator info received; estimates.csv not written \
                 (the rows are in run_record.postcard)"
            );
        }
        if let Some(w) = self.csv.take() {
            w.finish()
                .and_then(|mut w| w.flush())
                .map_err(write_err(&path))?;
        }
        let totals = &mut self.summary.totals;
        if let Some(st) = self.est_status {
            totals.estimator_counters = [
                st.incomplete,
                st.duplicates,
                st.gaps,
                st.invalid,
                st.deadline_misses,
            ];
            totals.estimator_rejections = [st.out_of_order, st.stale, st.layout_mismatch];
            totals.timing_counters[0] = st.budget_misses;
            totals.timing_counters[1] = st.late_ticks;
        }
        if let Some(st) = self.sim_status {
            totals.timing_counters[2] = st.overruns;
            totals.timing_counters[3] = st.skipped;
            totals.lockstep = Some(st.lockstep != 0);
        }
        let summary = self.summary.summary_text();
        let (c, d) = (self.hops.hop(1), self.hops.hop(2));
        let compute = format!(
            "estimator compute time: p50 {:.1} us, p99 {:.1} us, max {:.1} us; delivery latency p50 {:.1} us, p99 {:.1} us\n",
            c.value_at_quantile(0.5) as f64 / 1000.0,
            c.value_at_quantile(0.99) as f64 / 1000.0,
            c.max() as f64 / 1000.0,
            d.value_at_quantile(0.5) as f64 / 1000.0,
            d.value_at_quantile(0.99) as f64 / 1000.0,
        );
        let hops = self.hops.table();
        // the console may be gone (terminal closed: EIO): the files below are what counts
        let _ = write!(
            std::io::stdout(),
            "{}{summary}{compute}{hops}",
            if self.tty { "\n" } else { "" }
        );
        let sp = self.cli.output_dir.join("summary.txt");
        std::fs::write(&sp, format!("{summary}{compute}{hops}")).map_err(write_err(&sp))?;
        let lp = self.cli.output_dir.join("latency.tsv");
        std::fs::write(&lp, self.hops.tsv()).map_err(write_err(&lp))?;
        let rp = self.record_path();
        self.record
            .finish(&self.summary.totals)
            .map_err(write_err(&rp))?;
        Ok(())
    }
}

/// The set flag names joined by `|`, or `-` (written without allocating).
struct FlagText(u32);

impl std::fmt::Display for FlagText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut any = false;
        for name in estimate_flags::names(self.0) {
            if any {
                f.write_str("|")?;
            }
            f.write_str(name)?;
            any = true;
        }
        if !any {
            f.write_str("-")?;
        }
        Ok(())
    }
}

/// `--read-record`: the summary of a recorded run, and optionally its rows as CSV.
fn read_recorded(path: &Path, rows_csv: Option<&Path>) -> Result<(), MonitorError> {
    let rec = std::fs::File::open(path)
        .map_err(record::RecordError::from)
        .and_then(|f| record::read_record(std::io::BufReader::new(f)))
        .map_err(|source| MonitorError::Record {
            path: path.to_path_buf(),
            source,
        })?;
    print!("{}", rec.summary().summary_text());
    if rec.totals.is_none() {
        println!(
            "(no end frame: the monitor did not finish; {} rows, {} bytes of a torn last frame)",
            rec.rows.len(),
            rec.torn_tail_bytes
        );
    }
    if let Some(out) = rows_csv {
        let f = std::fs::File::create(out).map_err(write_err(out))?;
        rec.write_rows_csv(BufWriter::new(f))
            .map_err(write_err(out))?;
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), MonitorError> {
    if let Some(path) = &cli.read_record {
        return read_recorded(path, cli.rows_output.as_deref());
    }
    std::fs::create_dir_all(&cli.output_dir).map_err(write_err(&cli.output_dir))?;
    let settings = cli.ipc.settings();
    let node = create_node(&settings.config()?, ProcessKind::GroundMonitor)?;
    let truth_rx = Receiver::<Truth>::new(&node, names::TRUTH_SERVICE, Qos::ESTIMATES)?;
    let sim_status_rx = Receiver::<Status>::new(&node, names::SIM_STATUS_SERVICE, Qos::STATUS)?;
    let status_tx = Sender::<Status>::new(
        &node,
        names::MONITOR_STATUS_SERVICE,
        Qos::STATUS,
        ProcessKind::GroundMonitor,
    )?;
    // tell a waiting simulator we are up before waiting for the estimator's rings
    let mut status = Status::new(ProcessKind::GroundMonitor);
    status.state = ProcessState::Running as u8;
    status_tx.send(0, 0.0, &status)?;
    let startup = Duration::from_secs_f64(cli.startup_timeout_s.clamp(0.0, 1e9));
    let mut estimates = RingReader::<Estimates>::open(
        &node,
        names::ESTIMATES_SERVICE,
        names::ESTIMATES_BUFFER,
        startup,
    )?;
    let mut info_rx =
        RingReader::<EstimatorInfo>::open(&node, names::ESTIMATOR_INFO_SERVICE, 1, startup)?;
    let mut est_status_rx =
        RingReader::<Status>::open(&node, names::ESTIMATOR_STATUS_SERVICE, 1, startup)?;
    let mut ws = FixedWaitSet::<8>::new();
    ws.attach(&estimates, None)?;
    ws.attach(&info_rx, None)?;
    ws.attach(&truth_rx, None)?;
    ws.attach(&est_status_rx, None)?;
    ws.attach(&sim_status_rx, None)?;

    let tty = !cli.plain && std::io::stdout().is_terminal();
    let refresh = Duration::from_millis(cli.refresh_ms.max(20));
    let grace = Duration::from_millis(cli.grace_ms);
    let heartbeat = Duration::from_millis(names::HEARTBEAT_MS);
    let record_path = cli.output_dir.join("run_record.postcard");
    // every bounded buffer of the loop is allocated, and resident, before it starts
    let record = std::fs::File::create(&record_path)
        .and_then(|f| {
            RecordWriter::new(
                ResidentWriter::with_capacity(FILE_BUFFER, f),
                LAYOUT_VERSION,
            )
        })
        .map_err(write_err(&record_path))?;
    let mut m = Monitor {
        tty,
        info: None,
        summary: RunSummary::preallocated(),
        record,
        truth: PendingByTick::new(TRUTH_PENDING_CAP),
        csv: None,
        csv_buffer: Some(robot_ipc::vec_resident(FILE_BUFFER)),
        csv_pending: HeldRows::new(CSV_PENDING_CAP, MAX_PARAMS),
        hops: Latencies::default(),
        row: Row::with_capacity(MAX_PARAMS),
        truth_spare: robot_ipc::vec_resident(MAX_PARAMS),
        console: robot_ipc::string_resident(CONSOLE_BYTES),
        last_tick: None,
        est_status: None,
        sim_status: None,
        rate_mark: (Instant::now(), 0),
        rate: 0.0,
        started: Instant::now(),
        cli,
    };
    let mut last_view = Instant::now();
    let mut last_status = Instant::now();
    let mut last_flush = Instant::now();
    let mut estimator_done: Option<(Option<u64>, Instant)> = None;
    let mut out = std::io::stdout();
    loop {
        let wait = refresh.min(heartbeat);
        if ws.wait(Some(wait), |_| {})? == WaitOutcome::TerminationRequested {
            eprintln!("ground_monitor: interrupted; writing what was received");
            break;
        }
        info_rx.drain_events()?;
        if let Some((_, info)) = info_rx.latest() {
            m.on_info(info)?;
        }
        truth_rx.drain_events()?;
        while let Some((h, tr)) = truth_rx.receive()? {
            m.on_truth(h.tick, tr);
        }
        estimates.drain_events()?;
        let mut got = false;
        while let Some((h, e)) = estimates.take_next() {
            // truth may still be in flight: take what has arrived
            while let Some((th, tr)) = truth_rx.receive()? {
                m.on_truth(th.tick, tr);
            }
            m.on_estimates(h.tick, h.t, h.sent_ns, &e)?;
            got = true;
        }
        est_status_rx.drain_events()?;
        while let Some((_, st)) = est_status_rx.take_next() {
            if st.state() == Some(ProcessState::Finished) && estimator_done.is_none() {
                estimator_done = Some((st.last(), Instant::now()));
            }
            m.est_status = Some(st);
        }
        sim_status_rx.drain_events()?;
        while let Some((_, st)) = sim_status_rx.receive()? {
            m.sim_status = Some(st);
        }
        if got || last_status.elapsed() >= heartbeat {
            if let Some(t) = m.last_tick {
                status.has_tick = 1;
                status.last_tick = t;
            }
            status.ticks = m.summary.totals.rows;
            status.gaps = m.summary.totals.monitor_gaps;
            status_tx.send(status.last_tick, 0.0, &status)?;
            last_status = Instant::now();
        }
        if last_flush.elapsed() >= RECORD_FLUSH {
            let r = m.record.flush();
            r.map_err(write_err(&record_path))?;
            last_flush = Instant::now();
        }
        if last_view.elapsed() >= refresh {
            let text = m.view();
            let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
            last_view = Instant::now();
        }
        if let Some((last, since)) = estimator_done {
            let all_in = match (last, m.last_tick) {
                (None, _) => true,
                (Some(l), Some(t)) => t >= l,
                (Some(_), None) => false,
            };
            if all_in || since.elapsed() >= grace {
                break;
            }
        }
    }
    let text = m.view();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
    status.state = ProcessState::Finished as u8;
    m.finish()?;
    status_tx.send(status.last_tick, 0.0, &status)?;
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    robot_ipc::init_logging();
    if let Err(e) = robot_ipc::signals::install() {
        eprintln!("ground_monitor: error: cannot install signal handlers: {e}");
        return ExitCode::FAILURE;
    }
    if let Err(e) = cli.rt.settings().apply_and_report("ground_monitor") {
        eprintln!("ground_monitor: error: {e}");
        return ExitCode::FAILURE;
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ground_monitor: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_follows_the_vocabulary() {
        robot_ipc::cli::assert_follows_vocabulary(super::Cli::command());
    }
}
