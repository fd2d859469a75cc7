//! `launcher` (behind `deploy/run`): one run of the three processes.
//!
//! Creates the run directory, picks a per-run iceoryx2 prefix, writes the model the estimator
//! uses, starts `ground_monitor`, `estimator` and `sensor_sim` (run or replay), waits for the
//! end, stops everything on Ctrl-C or when one process fails (naming it), removes the stale
//! iceoryx2 resources of dead processes, and checks no service of the run is left behind.

use clap::Parser;
use robot_ipc::cleanup;
use robot_ipc::IpcSettings;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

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
    about = "Run sensor_sim, estimator and ground_monitor for one scenario or sample log"
)]
struct Cli {
    /// scenario to simulate live
    #[arg(long, conflicts_with = "replay", required_unless_present = "replay")]
    scenario: Option<PathBuf>,
    /// recorded sample log to replay (needs --model)
    #[arg(long, requires = "model")]
    replay: Option<PathBuf>,
    /// model file for the estimator (default with --scenario: the scenario's prior model)
    #[arg(long)]
    model: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    mode: Mode,
    /// run directory (default: runs/<name>-<time>)
    #[arg(long)]
    out: Option<PathBuf>,
    /// directory holding the estimator, sensor_sim and ground_monitor binaries
    /// (default: the launcher's own directory)
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// iceoryx2 config file handed to every process
    #[arg(long)]
    iox_config: Option<PathBuf>,
    /// iceoryx2 prefix (default: a fresh one per run)
    #[arg(long)]
    iox_prefix: Option<String>,
    /// monitor: plain appended lines even on a terminal
    #[arg(long)]
    plain: bool,
    /// seconds to wait for processes to stop after a stop request before killing them
    #[arg(long, default_value_t = 5.0)]
    stop_timeout: f64,
    /// the estimator checkpoints every this many ticks (estimator.ckpt in the run directory)
    #[arg(long, default_value_t = 50)]
    checkpoint_every: u64,
    /// restart a failed or killed estimator (resuming from its checkpoint) at most this often
    /// (at most 3: each instance writes its outputs in one of the rings' generations)
    #[arg(long, default_value_t = MAX_ESTIMATOR_RESTARTS,
          value_parser = clap::value_parser!(u32).range(0..=i64::from(MAX_ESTIMATOR_RESTARTS)))]
    max_restarts: u32,
    /// do not draw the run's figures (figure_*.png, figure_*.svg) into the run directory
    #[arg(long)]
    no_figures: bool,
}

/// A killed writer's ring entries stay claimed (iceoryx2 0.10), so each estimator instance
/// of a run takes a generation of its own (`robot_ipc::ring::GENERATIONS`): the first one and
/// this many restarts.
const MAX_ESTIMATOR_RESTARTS: u32 = robot_ipc::ring::GENERATIONS as u32 - 1;

/// A run could not be carried out.
#[derive(Debug, thiserror::Error)]
enum LaunchError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Scenario(#[from] sensor_sim::ScenarioError),
    #[error(transparent)]
    Config(#[from] robot_ipc::ConfigError),
    #[error(transparent)]
    Cleanup(#[from] cleanup::CleanupError),
    #[error("cannot start {name} ({path}): {source}")]
    Spawn {
        name: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Failed(String),
    #[error("interrupted")]
    Interrupted,
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> LaunchError + '_ {
    move |source| LaunchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

struct Proc {
    name: &'static str,
    child: Child,
    status: Option<ExitStatus>,
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

fn signal(p: &Proc, sig: libc::c_int) {
    if p.status.is_none() {
        // SAFETY: kill(2) on the pid of a child we own and have not reaped.
        unsafe { libc::kill(p.child.id() as libc::pid_t, sig) };
    }
}

/// Asks every running process to stop (SIGINT), then kills those still there after `timeout`.
fn stop_all(procs: &mut [Proc], timeout: Duration) {
    for p in procs.iter() {
        signal(p, libc::SIGINT);
    }
    let until = Instant::now() + timeout;
    loop {
        let mut running = false;
        for p in procs.iter_mut() {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(s)) => p.status = Some(s),
                    Ok(None) => running = true,
                    Err(_) => running = true,
                }
            }
        }
        if !running {
            return;
        }
        if Instant::now() >= until {
            for p in procs.iter_mut() {
                if p.status.is_none() {
                    eprintln!("launcher: {} did not stop; killing it", p.name);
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

fn default_out(name: &str) -> PathBuf {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{name}-{secs}"))
}

fn launch(cli: Cli) -> Result<(), LaunchError> {
    let started = Instant::now();
    let bin_dir = match &cli.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let name = cli
        .scenario
        .as_ref()
        .or(cli.replay.as_ref())
        .and_then(|p| p.file_stem())
        .map_or("run".to_string(), |s| s.to_string_lossy().into_owned());
    let out = cli.out.clone().unwrap_or_else(|| default_out(&name));
    std::fs::create_dir_all(&out).map_err(io_err(&out))?;

    // the model the estimator uses
    let model_path = out.join("model.toml");
    match (&cli.scenario, &cli.model) {
        (_, Some(m)) => {
            shared_types::ModelFile::load(m).map_err(|e| LaunchError::Failed(e.to_string()))?;
            std::fs::copy(m, &model_path).map_err(io_err(m))?;
        }
        (Some(s), None) => {
            let scenario = sensor_sim::Scenario::load(s)?;
            std::fs::write(&model_path, scenario.prior_model().to_toml())
                .map_err(io_err(&model_path))?;
        }
        (None, None) => return Err(LaunchError::Failed("--replay needs --model".into())),
    }
    // validate it now, so a bad model is reported before anything starts
    shared_types::ModelFile::load(&model_path).map_err(|e| LaunchError::Failed(e.to_string()))?;

    let prefix = cli.iox_prefix.clone().unwrap_or_else(run_prefix);
    let settings = IpcSettings {
        prefix: prefix.clone(),
        config_file: cli.iox_config.clone(),
    };
    let config = settings.config()?;
    let iox_copy = out.join("iceoryx2.toml");
    match &cli.iox_config {
        Some(f) => {
            std::fs::copy(f, &iox_copy).map_err(io_err(f))?;
        }
        None => {
            let text = toml::to_string(&config).map_err(|e| LaunchError::Failed(e.to_string()))?;
            std::fs::write(&iox_copy, text).map_err(io_err(&iox_copy))?;
        }
    }
    let before = cleanup::remove_dead_nodes(&config)?;
    if before.dead_nodes_removed > 0 {
        eprintln!(
            "launcher: removed {} stale node(s) under prefix {prefix}",
            before.dead_nodes_removed
        );
    }

    let log = |n: &str| -> Result<File, LaunchError> {
        let p = out.join(format!("{n}.log"));
        File::create(&p).map_err(io_err(&p))
    };
    let both = |f: File| -> Result<(Stdio, File), LaunchError> {
        let o = f.try_clone().map_err(io_err(&out))?;
        Ok((Stdio::from(o), f))
    };
    let spawn = |name: &'static str,
                 args: Vec<std::ffi::OsString>,
                 stdout: Stdio,
                 stderr: File|
     -> Result<Proc, LaunchError> {
        let path = bin_dir.join(name);
        let mut cmd = Command::new(&path);
        cmd.args(&args)
            .arg("--iox-prefix")
            .arg(&prefix)
            .env(robot_ipc::config::PREFIX_ENV, &prefix)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr);
        if let Some(c) = &cli.iox_config {
            cmd.arg("--iox-config").arg(c);
        }
        let child = cmd.spawn().map_err(|source| LaunchError::Spawn {
            name,
            path: path.clone(),
            source,
        })?;
        Ok(Proc {
            name,
            child,
            status: None,
        })
    };
    robot_ipc::signals::install().map_err(io_err(Path::new("signal handlers")))?;
    eprintln!(
        "launcher: {} run of {name} ({}), iceoryx2 prefix {prefix}, outputs in {}",
        cli.mode.name(),
        cli.scenario
            .as_ref()
            .or(cli.replay.as_ref())
            .map_or(String::new(), |p| p.display().to_string()),
        out.display()
    );

    let checkpoint = out.join("estimator.ckpt");
    // a checkpoint of an earlier run in this directory is not this run's
    let _ = std::fs::remove_file(&checkpoint);
    let est_args: Vec<std::ffi::OsString> = vec![
        "run".into(),
        "--model".into(),
        model_path.clone().into(),
        "--checkpoint".into(),
        checkpoint.clone().into(),
        "--checkpoint-every".into(),
        cli.checkpoint_every.max(1).to_string().into(),
    ];
    let est_log_path = out.join("estimator.log");
    let mut restarts: Vec<f64> = Vec::new();
    let mut procs = Vec::new();
    let mut mon_args: Vec<std::ffi::OsString> = vec!["--out-dir".into(), out.clone().into()];
    if cli.plain {
        mon_args.push("--plain".into());
    }
    let result = (|| {
        procs.push(spawn(
            "ground_monitor",
            mon_args,
            Stdio::inherit(),
            log("ground_monitor")?,
        )?);
        let (o, e) = both(log("estimator")?)?;
        procs.push(spawn("estimator", est_args.clone(), o, e)?);
        let mut sim_args: Vec<std::ffi::OsString> = match (&cli.scenario, &cli.replay) {
            (Some(s), _) => vec!["run".into(), "--scenario".into(), s.clone().into()],
            (None, Some(r)) => vec!["replay".into(), "--input".into(), r.clone().into()],
            (None, None) => unreachable!("clap requires one of --scenario / --replay"),
        };
        sim_args.extend([
            "--mode".into(),
            cli.mode.name().into(),
            "--ack-monitor".into(),
            "--samples-out".into(),
            out.join("samples.csv").into(),
        ]);
        let (o, e) = both(log("sensor_sim")?)?;
        procs.push(spawn("sensor_sim", sim_args, o, e)?);
        Ok::<(), LaunchError>(())
    })();
    let stop_timeout = Duration::from_secs_f64(cli.stop_timeout.max(0.1));
    if let Err(e) = result {
        stop_all(&mut procs, stop_timeout);
        return Err(e);
    }

    // supervise: all must exit 0; the first failure stops the others
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    loop {
        if robot_ipc::signals::termination_requested() {
            interrupted = true;
            eprintln!("launcher: interrupted; stopping every process");
            stop_all(&mut procs, stop_timeout);
            break;
        }
        let mut running = 0;
        for p in procs.iter_mut() {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(s))
                        if !s.success()
                            && p.name == "estimator"
                            && (restarts.len() as u32) < cli.max_restarts
                            && failure.is_none()
                            && !robot_ipc::signals::termination_requested() =>
                    {
                        // restart it: it resumes from its last checkpoint
                        let t0 = Instant::now();
                        eprintln!(
                            "launcher: estimator died ({}); restarting it from its checkpoint",
                            describe(s)
                        );
                        let _ = cleanup::remove_dead_nodes(&config);
                        let f = std::fs::OpenOptions::new()
                            .append(true)
                            .open(&est_log_path)
                            .map_err(io_err(&est_log_path))?;
                        let o = f.try_clone().map_err(io_err(&est_log_path))?;
                        *p = spawn("estimator", est_args.clone(), Stdio::from(o), f)?;
                        restarts.push(t0.elapsed().as_secs_f64() * 1e3);
                        running += 1;
                    }
                    Ok(Some(s)) => {
                        p.status = Some(s);
                        if !s.success() && failure.is_none() {
                            failure = Some(format!(
                                "{} failed ({}); see {}",
                                p.name,
                                describe(s),
                                out.join(format!("{}.log", p.name)).display()
                            ));
                        }
                    }
                    Ok(None) => running += 1,
                    Err(_) => running += 1,
                }
            }
        }
        if let Some(f) = &failure {
            eprintln!("launcher: {f}; stopping the others");
            stop_all(&mut procs, stop_timeout);
            break;
        }
        if running == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    let figures = if cli.no_figures {
        "figures = []\nfigures_skipped = true\n".to_string()
    } else {
        draw_figures(&out)
    };
    // stale resources of processes that died (killed ones leave nodes behind)
    let after = cleanup::remove_dead_nodes(&config)?;
    let services = cleanup::list_services(&config)?;
    let record = format!(
        "mode = \"{}\"\niox_prefix = \"{prefix}\"\nwall_seconds = {}\ninterrupted = {interrupted}\n\
         stale_nodes_removed_before = {}\nstale_nodes_removed = {}\nservices_left = {:?}\n\
         estimator_restarts = {}\nestimator_restart_ms = {:?}\n{figures}{}",
        cli.mode.name(),
        started.elapsed().as_secs_f64(),
        before.dead_nodes_removed,
        after.dead_nodes_removed,
        services,
        restarts.len(),
        restarts,
        procs
            .iter()
            .map(|p| format!(
                "{}_status = \"{}\"\n",
                p.name,
                p.status.map_or("unknown".into(), describe)
            ))
            .collect::<String>()
    );
    let rp = out.join("launch.toml");
    std::fs::write(&rp, record).map_err(io_err(&rp))?;
    if !services.is_empty() {
        eprintln!("launcher: warning: services left under {prefix}: {services:?}");
    }
    if let Some(f) = failure {
        return Err(LaunchError::Failed(f));
    }
    if interrupted {
        return Err(LaunchError::Interrupted);
    }
    eprintln!(
        "launcher: done in {:.1} s; outputs in {}",
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

/// Draws the run's figures into its directory (plots::plot_run); returns the launch.toml
/// lines that record them. A plotting failure (even a panic) is reported and recorded here and
/// never changes the run's status.
fn draw_figures(out: &Path) -> String {
    let quoted = |s: String| toml::Value::String(s).to_string();
    match std::panic::catch_unwind(|| plots::plot_run(out, None, &plots::Format::BOTH)) {
        Ok(Ok(files)) => {
            let names: Vec<String> = files
                .iter()
                .filter_map(|f| f.file_name())
                .map(|n| quoted(n.to_string_lossy().into_owned()))
                .collect();
            format!("figures = [{}]\n", names.join(", "))
        }
        Ok(Err(e)) => {
            eprintln!("launcher: warning: no figures: {e}");
            format!("figures = []\nfigures_error = {}\n", quoted(e.to_string()))
        }
        Err(_) => {
            eprintln!("launcher: warning: no figures: the plotting code panicked");
            "figures = []\nfigures_error = \"the plotting code panicked\"\n".to_string()
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    robot_ipc::init_logging();
    match launch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(LaunchError::Interrupted) => ExitCode::from(130),
        Err(e) => {
            eprintln!("launcher: error: {e}");
            ExitCode::FAILURE
        }
    }
}
