//! `launcher` (behind `deploy/run`): one run of the three processes.
//!
//! Checks the scenario or the replayed log against the model before anything exists, creates
//! a run directory no other run uses, picks a per-run iceoryx2 prefix, writes the model the
//! estimator uses, starts `ground_monitor`, `estimator` and `sensor_sim` (run or replay) at
//! the scenario's or the log's rate, copies their output into their logs, waits for the end,
//! stops everything on Ctrl-C, SIGTERM or SIGHUP or when one process fails (naming it and its
//! error), removes the iceoryx2 resources of the run, and records all of it in `launch.toml`.

mod child;
mod record;
mod rundir;
mod source;

use child::Proc;
use clap::Parser;
use record::LaunchRecord;
use robot_ipc::cleanup;
use robot_ipc::IpcSettings;
use source::{Checked, Source};
use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, ExitStatus};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Writes a line on stderr; never panics (the terminal may have been closed: EIO).
macro_rules! say {
    ($($arg:tt)*) => {{
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum, Debug)]
enum Mode {
    Realtime,
    Lockstep,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "deploy/run",
    version,
    about = "Run sensor_sim, estimator and ground_monitor for one scenario or sample log"
)]
struct Cli {
    /// scenario file to simulate live (TOML, docs/SCENARIOS.md; planar, or spatial with
    /// kind = "spatial")
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with = "replay",
        required_unless_present = "replay"
    )]
    scenario: Option<PathBuf>,
    /// recorded sample log to replay (CSV, INTERFACE.md; needs --model, whose kind says
    /// planar or spatial), checked against the model before anything starts
    #[arg(long, value_name = "FILE", requires = "model")]
    replay: Option<PathBuf>,
    /// model file for the estimator (default with --scenario: the scenario's prior model)
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// realtime: the sensors publish at the scenario's output_rate (a replay: the rate of its
    /// t column) on the wall clock; lockstep: as fast as possible, lossless
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    mode: Mode,
    /// run directory, created by this run: it must not exist or be empty (default:
    /// runs/<name>-<unix time>, or the first free -2, -3, ...)
    #[arg(long, value_name = "DIR", alias = "out")]
    output_dir: Option<PathBuf>,
    /// directory holding the estimator, sensor_sim and ground_monitor binaries
    /// (default: the launcher's own directory)
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
    /// iceoryx2 config file handed to every process (default: $SPACE_ROBOT_IOX_CONFIG, else
    /// iceoryx2's built-in defaults)
    #[arg(long, value_name = "FILE")]
    iox_config: Option<PathBuf>,
    /// iceoryx2 resource prefix (default: a fresh one per run)
    #[arg(long)]
    iox_prefix: Option<String>,
    /// monitor: plain appended lines even on a terminal
    #[arg(long)]
    plain: bool,
    /// seconds to wait for processes to stop after a stop request before killing them
    #[arg(
        long,
        value_name = "SECONDS",
        alias = "stop-timeout",
        default_value_t = 5.0
    )]
    stop_timeout_s: f64,
    /// the estimator checkpoints every this many ticks (estimator.ckpt in the run directory;
    /// default: the estimator's, 50)
    #[arg(long, value_name = "TICKS", value_parser = clap::value_parser!(u64).range(1..))]
    checkpoint_every: Option<u64>,
    /// restart a failed or killed estimator (planar or spatial, resuming from its checkpoint)
    /// at most this often (at most 3: each instance writes its outputs in one of the rings'
    /// generations)
    #[arg(long, default_value_t = MAX_ESTIMATOR_RESTARTS,
          value_parser = clap::value_parser!(u32).range(0..=i64::from(MAX_ESTIMATOR_RESTARTS)))]
    max_restarts: u32,
    /// do not draw the run's figures (figure_*.png, figure_*.svg) into the run directory
    #[arg(long)]
    no_figures: bool,
    /// run the three processes under SCHED_FIFO at this priority (1-99); a process the
    /// system does not permit it refuses to start, naming RLIMIT_RTPRIO, and the run fails
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(u8).range(1..=99))]
    rt_priority: Option<u8>,
    /// lock the memory of the three processes (mlockall); refused by a process when
    /// RLIMIT_MEMLOCK is too small
    #[arg(long)]
    lock_memory: bool,
    /// pin sensor_sim to this CPU
    #[arg(long, value_name = "CPU")]
    sensor_sim_cpu: Option<usize>,
    /// pin the estimator to this CPU
    #[arg(long, value_name = "CPU")]
    estimator_cpu: Option<usize>,
    /// pin ground_monitor to this CPU
    #[arg(long, value_name = "CPU")]
    ground_monitor_cpu: Option<usize>,
    /// realtime: the estimator polls without sleeping from this long (us) before each tick
    /// is due (estimator run --spin-us; default 0: it sleeps until the tick arrives)
    #[arg(long, value_name = "US")]
    estimator_spin_us: Option<u64>,
}

impl Cli {
    /// The real-time options of one process (`robot_ipc::realtime`).
    fn realtime(&self, cpu: Option<usize>) -> Vec<OsString> {
        robot_ipc::RealtimeArgs {
            rt_priority: self.rt_priority,
            lock_memory: self.lock_memory,
            cpu,
        }
        .to_args()
        .into_iter()
        .map(OsString::from)
        .collect()
    }
}

/// A killed writer's ring entries stay claimed (iceoryx2 0.10), so each estimator instance
/// of a run takes a generation of its own (`robot_ipc::ring::GENERATIONS`): the first one and
/// this many restarts.
const MAX_ESTIMATOR_RESTARTS: u32 = robot_ipc::ring::GENERATIONS as u32 - 1;

/// The processes, in start order.
const PROCESSES: [&str; 3] = ["ground_monitor", "estimator", "sensor_sim"];

/// A run could not be carried out.
#[derive(Debug, thiserror::Error)]
enum LaunchError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Source(#[from] source::SourceError),
    #[error(transparent)]
    RunDir(#[from] rundir::RunDirError),
    #[error(transparent)]
    Config(#[from] robot_ipc::ConfigError),
    #[error(transparent)]
    Cleanup(#[from] cleanup::CleanupError),
    #[error("cannot find {name} in {dir} (--bin-dir)")]
    MissingBinary { name: &'static str, dir: PathBuf },
    #[error("cannot start {name} ({path}): {source}")]
    Spawn {
        name: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Failed(String),
    #[error("{record}: cannot write the run record: {source}")]
    Record {
        record: PathBuf,
        source: std::io::Error,
    },
    #[error("stopped by {}", robot_ipc::signals::signal_name(*.0))]
    Interrupted(libc::c_int),
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> LaunchError + '_ {
    move |source| LaunchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => format!("killed by {}", robot_ipc::signals::signal_name(s)),
        _ => "unknown status".into(),
    }
}

/// Asks every running process to stop (SIGINT), then kills those still there after `timeout`.
fn stop_all(procs: &mut [Proc], timeout: Duration) {
    for p in procs.iter() {
        p.signal(libc::SIGINT);
    }
    let until = Instant::now() + timeout;
    loop {
        let mut running = false;
        for p in procs.iter_mut() {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(s)) => p.status = Some(s),
                    Ok(None) | Err(_) => running = true,
                }
            }
        }
        if !running {
            return;
        }
        if Instant::now() >= until {
            for p in procs.iter_mut() {
                if p.status.is_none() {
                    say!("launcher: {} did not stop; killing it", p.name);
                    let _ = p.child.kill();
                    p.status = p.child.wait().ok();
                }
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn run_prefix() -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("sr{}_{:x}_", std::process::id(), nanos)
}

fn unix_secs() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// The arguments of each process (after the binary name, before the iceoryx2 options).
struct Plan {
    monitor: Vec<OsString>,
    estimator: Vec<OsString>,
    sensor_sim: Vec<OsString>,
}

fn plan(cli: &Cli, checked: &Checked, out: &Path) -> Plan {
    let os = |s: &str| OsString::from(s);
    let mut monitor = vec![os("--output-dir"), out.into()];
    if cli.plain {
        monitor.push(os("--plain"));
    }
    monitor.extend(cli.realtime(cli.ground_monitor_cpu));
    let mut estimator = vec![
        os("run"),
        os("--model"),
        out.join("model.toml").into(),
        os("--period-us"),
        checked.period_us().to_string().into(),
        os("--checkpoint"),
        out.join("estimator.ckpt").into(),
    ];
    if let Some(n) = cli.checkpoint_every {
        estimator.extend([os("--checkpoint-every"), n.to_string().into()]);
    }
    estimator.extend(cli.realtime(cli.estimator_cpu));
    if let Some(us) = cli.estimator_spin_us {
        estimator.extend([os("--spin-us"), us.to_string().into()]);
    }
    let mut sensor_sim = match &checked.source {
        Source::Scenario { path } => vec![os("run"), os("--scenario"), path.into()],
        Source::Replay { path, .. } => vec![os("replay"), os("--input"), path.into()],
    };
    sensor_sim.extend([
        os("--mode"),
        os(cli.mode.name()),
        os("--rate-hz"),
        format!("{:?}", checked.rate_hz).into(),
        os("--ack-monitor"),
        os("--samples-output"),
        out.join("samples.csv").into(),
    ]);
    sensor_sim.extend(cli.realtime(cli.sensor_sim_cpu));
    Plan {
        monitor,
        estimator,
        sensor_sim,
    }
}

fn launch(cli: Cli) -> Result<(), LaunchError> {
    let started = Instant::now();
    robot_ipc::signals::install().map_err(io_err(Path::new("signal handlers")))?;
    let bin_dir = match &cli.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    // everything is checked before anything is created
    let checked = match (&cli.scenario, &cli.replay) {
        (Some(s), _) => source::scenario(s, cli.model.as_deref())?,
        (None, Some(r)) => source::replay(r, cli.model.as_deref())?,
        (None, None) => unreachable!("clap requires one of --scenario / --replay"),
    };
    for name in PROCESSES {
        if !bin_dir.join(name).is_file() {
            return Err(LaunchError::MissingBinary { name, dir: bin_dir });
        }
    }
    let prefix = cli.iox_prefix.clone().unwrap_or_else(run_prefix);
    let settings = IpcSettings::resolve(Some(prefix.clone()), cli.iox_config.clone());
    let config = settings.config()?;
    let name = checked
        .path()
        .file_stem()
        .map_or("run".to_string(), |s| s.to_string_lossy().into_owned());
    let dir = rundir::create(
        cli.output_dir.as_deref(),
        Path::new("runs"),
        &name,
        unix_secs(),
    )?;
    // from here on, whatever happens ends in launch.toml
    let record = LaunchRecord {
        state: "running",
        failure: None,
        mode: cli.mode.name(),
        source: checked.kind(),
        input: checked.path().display().to_string(),
        input_rows: checked.rows(),
        model: checked.model_origin.display().to_string(),
        rate_hz: checked.rate_hz,
        estimator_period_us: checked.period_us(),
        checkpoint_every: cli.checkpoint_every,
        iox_prefix: prefix.clone(),
        launcher_pid: std::process::id(),
        started_unix_s: unix_secs(),
        wall_seconds: 0.0,
        interrupted: false,
        signal: None,
        stale_nodes_removed_before: 0,
        stale_nodes_removed: 0,
        services_left: Vec::new(),
        nodes_left: 0,
        iceoryx2_files_left: Vec::new(),
        estimator_restarts: 0,
        estimator_restart_ms: Vec::new(),
        estimator_restart_causes: Vec::new(),
        ground_monitor_status: "not started".into(),
        estimator_status: "not started".into(),
        sensor_sim_status: "not started".into(),
        ground_monitor_error: None,
        estimator_error: None,
        sensor_sim_error: None,
        log_errors: Vec::new(),
        record_space_reserved: dir.record.reserved,
        figures: Vec::new(),
        figures_skipped: false,
        figures_error: None,
    };
    let mut run = Run {
        plan: plan(&cli, &checked, &dir.path),
        cli: &cli,
        checked: &checked,
        out: dir.path,
        record_file: dir.record,
        record,
        settings,
        config,
        prefix,
        bin_dir,
        procs: Vec::new(),
        interrupted: false,
        started,
    };
    let text = run.record.to_toml();
    run.record_file
        .write(&text)
        .map_err(|source| LaunchError::Record {
            record: run.record_file.path().to_path_buf(),
            source,
        })?;
    let outcome = run.execute();
    run.finish(outcome)
}

/// One run, from its claimed directory to its record.
struct Run<'a> {
    cli: &'a Cli,
    checked: &'a Checked,
    out: PathBuf,
    record_file: record::RecordFile,
    record: LaunchRecord,
    settings: IpcSettings,
    config: robot_ipc::IoxConfig,
    prefix: String,
    bin_dir: PathBuf,
    plan: Plan,
    procs: Vec<Proc>,
    interrupted: bool,
    started: Instant,
}

impl Run<'_> {
    fn stop_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.cli.stop_timeout_s.clamp(0.1, 3600.0))
    }

    fn spawn(&self, name: &'static str) -> Result<Proc, LaunchError> {
        let args = match name {
            "ground_monitor" => &self.plan.monitor,
            "estimator" => &self.plan.estimator,
            _ => &self.plan.sensor_sim,
        };
        let path = self.bin_dir.join(name);
        let mut cmd = Command::new(&path);
        cmd.args(args)
            .arg("--iox-prefix")
            .arg(&self.prefix)
            .env(robot_ipc::config::PREFIX_ENV, &self.prefix);
        if let Some(c) = &self.settings.config_file {
            cmd.arg("--iox-config").arg(c);
        }
        let log = self.out.join(format!("{name}.log"));
        child::spawn(name, cmd, &log, name == "ground_monitor").map_err(|source| {
            LaunchError::Spawn {
                name,
                path: path.clone(),
                source,
            }
        })
    }

    /// Writes the run's files, starts the processes and supervises them until they ended, a
    /// stop was requested, or one failed (the error).
    fn execute(&mut self) -> Result<(), LaunchError> {
        // the model as given (byte for byte), or the scenario's prior model
        let model_path = self.out.join("model.toml");
        match &self.cli.model {
            Some(m) => {
                std::fs::copy(m, &model_path).map_err(io_err(&model_path))?;
            }
            None => std::fs::write(&model_path, self.checked.model.to_toml())
                .map_err(io_err(&model_path))?,
        }
        let iox_copy = self.out.join("iceoryx2.toml");
        match &self.settings.config_file {
            Some(f) => {
                std::fs::copy(f, &iox_copy).map_err(io_err(f))?;
            }
            None => {
                let text = toml::to_string(&self.config)
                    .map_err(|e| LaunchError::Failed(e.to_string()))?;
                std::fs::write(&iox_copy, text).map_err(io_err(&iox_copy))?;
            }
        }
        let before = cleanup::remove_dead_nodes(&self.config)?;
        self.record.stale_nodes_removed_before = before.dead_nodes_removed;
        if before.dead_nodes_removed > 0 {
            say!(
                "launcher: removed {} stale node(s) under prefix {}",
                before.dead_nodes_removed,
                self.prefix
            );
        }
        say!(
            "launcher: {} run of {} ({} Hz), iceoryx2 prefix {}, outputs in {}",
            self.cli.mode.name(),
            self.checked.path().display(),
            self.checked.rate_hz,
            self.prefix,
            self.out.display()
        );
        for name in PROCESSES {
            let p = self.spawn(name)?;
            self.procs.push(p);
        }
        self.supervise()
    }

    /// All must exit 0; the first failure is the error. A dead estimator is restarted.
    fn supervise(&mut self) -> Result<(), LaunchError> {
        loop {
            if robot_ipc::signals::termination_requested() {
                self.interrupted = true;
                say!("launcher: interrupted; stopping every process");
                return Ok(());
            }
            let mut running = 0;
            for i in 0..self.procs.len() {
                let p = &mut self.procs[i];
                if p.status.is_some() {
                    continue;
                }
                match p.child.try_wait() {
                    Ok(Some(s))
                        if !s.success()
                            && p.name == "estimator"
                            && (self.record.estimator_restart_ms.len() as u32)
                                < self.cli.max_restarts
                            && !robot_ipc::signals::termination_requested() =>
                    {
                        // restart it: it resumes from its last checkpoint
                        let t0 = Instant::now();
                        p.pump.finish();
                        let cause = ended(s, &p.pump.tail());
                        say!(
                            "launcher: estimator died ({cause}); restarting it from its checkpoint"
                        );
                        let _ = cleanup::remove_dead_nodes(&self.config);
                        self.procs[i] = self.spawn("estimator")?;
                        self.record.estimator_restart_causes.push(cause);
                        self.record
                            .estimator_restart_ms
                            .push(t0.elapsed().as_secs_f64() * 1e3);
                        running += 1;
                    }
                    Ok(Some(s)) => {
                        p.status = Some(s);
                        if !s.success() {
                            p.pump.finish();
                            return Err(LaunchError::Failed(format!(
                                "{} failed ({}); see {}",
                                p.name,
                                ended(s, &p.pump.tail()),
                                self.out.join(format!("{}.log", p.name)).display()
                            )));
                        }
                    }
                    Ok(None) | Err(_) => running += 1,
                }
            }
            if running == 0 {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Stops what still runs, releases the run's iceoryx2 resources and writes the record.
    fn finish(mut self, outcome: Result<(), LaunchError>) -> Result<(), LaunchError> {
        let failure = outcome.err().map(|e| e.to_string());
        if let Some(f) = &failure {
            say!("launcher: {f}; stopping the others");
        }
        let timeout = self.stop_timeout();
        stop_all(&mut self.procs, timeout);
        // every process has ended: their output is complete
        for p in self.procs.iter_mut() {
            p.pump.finish();
            let tail = p.pump.tail();
            let failed = p.status.is_none_or(|s| !s.success());
            self.record.set_process(
                p.name,
                p.status.map_or("unknown".into(), describe),
                if failed { tail.last_error() } else { None },
            );
            if let Some(e) = &tail.write_error {
                self.record
                    .log_errors
                    .push(format!("{e} ({} lines lost)", tail.lines_lost));
            }
        }
        if self.cli.no_figures {
            self.record.figures_skipped = true;
        } else {
            match draw_figures(&self.out) {
                Ok(files) => self.record.figures = files,
                Err(e) => self.record.figures_error = Some(e),
            }
        }
        let record = &mut self.record;
        record.estimator_restarts = record.estimator_restart_ms.len();
        // the resources of the run: dead nodes, then the prefix itself once nothing uses it
        let released = cleanup::release_domain(&self.config);
        match &released {
            Ok(r) => {
                record.stale_nodes_removed = r.dead_nodes_removed;
                record.nodes_left = r.nodes_left;
                record.services_left = r.services_left.clone();
            }
            Err(e) => say!("launcher: warning: {e}"),
        }
        record.iceoryx2_files_left = cleanup::files_of_prefix(&self.config)
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        let signal = robot_ipc::signals::termination_signal();
        let interrupted = failure.is_none() && (self.interrupted || signal.is_some());
        record.interrupted = interrupted;
        record.signal = signal.map(robot_ipc::signals::signal_name);
        record.failure = failure.clone();
        record.state = match (&failure, interrupted) {
            (Some(_), _) => "failed",
            (None, true) => "interrupted",
            (None, false) => "finished",
        };
        record.wall_seconds = self.started.elapsed().as_secs_f64();
        let text = record.to_toml();
        let record_path = self.record_file.path().to_path_buf();
        if let Err(source) = self.record_file.write(&text) {
            say!(
                "launcher: cannot write {}; the record:\n{text}",
                record_path.display()
            );
            return Err(LaunchError::Record {
                record: record_path,
                source,
            });
        }
        let record = &self.record;
        if !record.services_left.is_empty() || !record.iceoryx2_files_left.is_empty() {
            say!(
                "launcher: warning: left under prefix {}: services {:?}, files {:?}",
                self.prefix,
                record.services_left,
                record.iceoryx2_files_left
            );
        }
        for e in &record.log_errors {
            say!("launcher: warning: {e}");
        }
        released?;
        if let Some(f) = failure {
            return Err(LaunchError::Failed(f));
        }
        if interrupted {
            return Err(LaunchError::Interrupted(signal.unwrap_or(libc::SIGINT)));
        }
        say!(
            "launcher: done in {:.1} s; outputs in {}",
            self.started.elapsed().as_secs_f64(),
            self.out.display()
        );
        Ok(())
    }
}

/// How a process ended, with its last error line.
fn ended(status: ExitStatus, tail: &child::Tail) -> String {
    match tail.last_error() {
        Some(e) => format!("{}: {e}", describe(status)),
        None => describe(status),
    }
}

/// Draws the run's figures into its directory (plots::plot_run); returns their file names, or
/// why none could be drawn. A plotting failure (even a panic) is reported here and recorded,
/// and never changes the run's status.
fn draw_figures(out: &Path) -> Result<Vec<String>, String> {
    match std::panic::catch_unwind(|| plots::plot_run(out, None, &plots::Format::BOTH)) {
        Ok(Ok(files)) => Ok(files
            .iter()
            .filter_map(|f| f.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .collect()),
        Ok(Err(e)) => {
            say!("launcher: warning: no figures: {e}");
            Err(e.to_string())
        }
        Err(_) => {
            say!("launcher: warning: no figures: the plotting code panicked");
            Err("the plotting code panicked".to_string())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    robot_ipc::init_logging();
    match launch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // 128 + the signal, as a shell reports a process ended by it
        Err(LaunchError::Interrupted(sig)) => ExitCode::from((128 + sig).clamp(0, 255) as u8),
        Err(e) => {
            say!("launcher: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// A planned command line as one string.
    fn s(v: &[OsString]) -> String {
        v.iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join(" ")
    }

    #[test]
    fn the_command_line_follows_the_vocabulary() {
        Cli::command().debug_assert();
        let problems = robot_ipc::cli::vocabulary_problems(&Cli::command());
        assert!(problems.is_empty(), "{problems:#?}");
    }

    /// The rate and the estimator's period come from the scenario (here 50 Hz), and each
    /// process gets the options of the vocabulary.
    #[test]
    fn the_plan_carries_the_scenario_rate_to_both_processes() {
        let dir = tempfile::tempdir().unwrap();
        let sc = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../deploy/scenarios/case2_postcapture_medium.toml");
        let text = std::fs::read_to_string(&sc).unwrap();
        let p = dir.path().join("rate50.toml");
        std::fs::write(
            &p,
            text.replace("output_rate = 100.0", "output_rate = 50.0"),
        )
        .unwrap();
        let checked = source::scenario(&p, None).unwrap();
        assert_eq!((checked.rate_hz, checked.period_us()), (50.0, 20_000));
        let cli = Cli::try_parse_from(["deploy/run", "--scenario", "x", "--plain"]).unwrap();
        let plan = plan(&cli, &checked, Path::new("/r"));
        assert!(
            s(&plan.estimator).contains("--period-us 20000"),
            "{}",
            s(&plan.estimator)
        );
        assert!(
            !s(&plan.estimator).contains("--checkpoint-every"),
            "{}",
            s(&plan.estimator)
        );
        assert!(
            s(&plan.sensor_sim).contains("--rate-hz 50.0"),
            "{}",
            s(&plan.sensor_sim)
        );
        assert!(
            s(&plan.sensor_sim).contains("--samples-output /r/samples.csv"),
            "{}",
            s(&plan.sensor_sim)
        );
        assert_eq!(s(&plan.monitor), "--output-dir /r --plain");
        assert!(!s(&plan.sensor_sim).contains("--rt-priority"));
    }

    /// A spatial estimator checkpoints like a planar one (and so can be restarted): the plan
    /// gives it the run's checkpoint file and `--checkpoint-every`.
    #[test]
    fn a_spatial_estimator_gets_the_checkpoint_options() {
        let sc =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/spatial/small.toml");
        let checked = source::scenario(&sc, None).unwrap();
        assert!(checked.model.is_spatial());
        let cli =
            Cli::try_parse_from(["deploy/run", "--scenario", "x", "--checkpoint-every", "20"])
                .unwrap();
        let plan = plan(&cli, &checked, Path::new("/r"));
        assert!(
            s(&plan.estimator).contains("--checkpoint /r/estimator.ckpt --checkpoint-every 20"),
            "{}",
            s(&plan.estimator)
        );
    }

    /// The real-time options reach every process, each its own CPU.
    #[test]
    fn the_realtime_options_reach_every_process() {
        let sc = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../deploy/scenarios/case2_postcapture_medium.toml");
        let checked = source::scenario(&sc, None).unwrap();
        let cli = Cli::try_parse_from([
            "deploy/run",
            "--scenario",
            "x",
            "--rt-priority",
            "70",
            "--lock-memory",
            "--estimator-cpu",
            "1",
            "--sensor-sim-cpu",
            "0",
            "--estimator-spin-us",
            "300",
        ])
        .unwrap();
        let plan = plan(&cli, &checked, Path::new("/r"));
        assert!(
            s(&plan.estimator).ends_with("--rt-priority 70 --lock-memory --cpu 1 --spin-us 300"),
            "{}",
            s(&plan.estimator)
        );
        assert!(
            s(&plan.sensor_sim).ends_with("--rt-priority 70 --lock-memory --cpu 0"),
            "{}",
            s(&plan.sensor_sim)
        );
        assert_eq!(
            s(&plan.monitor),
            "--output-dir /r --rt-priority 70 --lock-memory"
        );
        assert!(
            Cli::try_parse_from(["deploy/run", "--scenario", "x", "--rt-priority", "0"]).is_err()
        );
    }

    #[test]
    fn old_spellings_are_still_accepted() {
        let old = Cli::try_parse_from([
            "deploy/run",
            "--scenario",
            "x",
            "--out",
            "d",
            "--stop-timeout",
            "2",
        ])
        .unwrap();
        assert_eq!(
            (old.output_dir.as_deref(), old.stop_timeout_s),
            (Some(Path::new("d")), 2.0)
        );
        assert!(Cli::try_parse_from(["deploy/run", "-V"])
            .is_err_and(|e| e.kind() == clap::error::ErrorKind::DisplayVersion));
    }
}
