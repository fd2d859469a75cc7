//! Helpers for the multi-process tests: where the real binaries are, a unique iceoryx2 prefix
//! and scratch directory per test, short scenario variants, and child-process handling.
//!
//! The binaries are the workspace's own (`estimator`, `sensor_sim`, `ground_monitor`,
//! `launcher`) from the same target directory as the test executable: `cargo test
//! --workspace` builds them (each of those packages has an integration test).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

/// The cap of every wait on a condition or a process in these tests: generous (a loaded 2-core
/// machine running debug binaries must never reach it), so only a hang fails a test, with a
/// message naming what never happened.
pub const WAIT_CAP: Duration = Duration::from_secs(300);

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// Path of a workspace binary next to the test executable (`target/<profile>/<name>`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>");
    let p = dir.join(name);
    assert!(
        p.is_file(),
        "{} not built: run `cargo test --workspace` (or `cargo build --bins`) first",
        p.display()
    );
    p
}

/// A prefix no other test or run uses.
pub fn prefix(tag: &str) -> String {
    format!("st{}_{tag}_", std::process::id())
}

/// A fresh scratch directory for one test.
pub fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("space_robot_st_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// A scenario of `deploy/scenarios/`.
pub fn scenario(name: &str) -> PathBuf {
    root().join("deploy/scenarios").join(format!("{name}.toml"))
}

/// Copies a scenario with another `duration` (s) into `dir`.
pub fn scenario_with_duration(name: &str, duration: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name)).expect("read scenario");
    let mut found = false;
    let out: String = text
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("duration") && !found {
                found = true;
                format!("duration = {duration:?}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(found, "scenario {name} has no duration line");
    let p = dir.join(format!("{name}_{duration}s.toml"));
    std::fs::write(&p, out + "\n").expect("write scenario");
    p
}

/// Runs a binary to completion and returns its output; panics with its stderr on failure.
pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("spawn");
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Waits for a child for at most `timeout`; kills it and panics past that.
pub fn wait_for(child: &mut Child, what: &str, timeout: Duration) -> std::process::ExitStatus {
    let until = Instant::now() + timeout;
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if Instant::now() >= until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends a signal to a child we own.
pub fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: kill(2) on the pid of a child we own and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, sig) };
}

/// The iceoryx2 config of a prefix (for resource checks after a run).
pub fn config(prefix: &str) -> robot_ipc::IoxConfig {
    robot_ipc::IpcSettings {
        prefix: prefix.to_string(),
        config_file: None,
    }
    .config()
    .expect("valid prefix")
}

/// Last data row of a CSV as numbers (header skipped).
pub fn last_row(csv: &Path) -> (Vec<String>, Vec<f64>) {
    let text = std::fs::read_to_string(csv).expect("read csv");
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let last = lines.last().expect("at least one row");
    (
        header,
        last.split(',')
            .map(|v| v.parse().expect("number"))
            .collect(),
    )
}

/// Starts `ground_monitor --plain` under `prefix`, writing into `dir/monitor` with its output in
/// `dir/monitor.out.log` and `dir/monitor.log`.
pub fn spawn_plain_monitor(dir: &Path, prefix: &str) -> Child {
    let log = |n: &str| std::fs::File::create(dir.join(format!("{n}.log"))).unwrap();
    Command::new(bin("ground_monitor"))
        .args(["--plain", "--iox-prefix", prefix, "--out-dir"])
        .arg(dir.join("monitor"))
        .stdout(log("monitor.out"))
        .stderr(log("monitor"))
        .spawn()
        .unwrap()
}

/// A text file's contents; panics naming the file.
pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `sensor_sim simulate --scenario SCENARIO --output-dir DIR` (samples.csv, truth.csv,
/// model.toml).
pub fn simulate(scenario: &Path, dir: &Path) {
    run_ok(
        Command::new(bin("sensor_sim"))
            .arg("simulate")
            .arg("--scenario")
            .arg(scenario)
            .arg("--output-dir")
            .arg(dir),
    );
}

/// `estimator offline --model M --input I --output O`; returns the estimates CSV written.
pub fn offline(model: &Path, input: &Path, output: &Path) -> String {
    run_ok(
        Command::new(bin("estimator"))
            .args(["offline", "--model"])
            .arg(model)
            .arg("--input")
            .arg(input)
            .arg("--output")
            .arg(output),
    );
    read(output)
}

/// The ground monitor's `run_record.postcard`; panics naming the file.
pub fn read_run_record(p: &Path) -> ground_monitor::record::RunRecord {
    let f = std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    ground_monitor::record::read_record(std::io::BufReader::new(f))
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `estimator run --iox-prefix PREFIX --model MODEL` (add options, then [`spawn_logged`]).
pub fn estimator_run(prefix: &str, model: &Path) -> Command {
    let mut c = Command::new(bin("estimator"));
    c.args(["run", "--iox-prefix", prefix, "--model"])
        .arg(model);
    c
}

/// `sensor_sim replay --iox-prefix PREFIX --input SAMPLES`.
pub fn sensor_sim_replay(prefix: &str, samples: &Path) -> Command {
    let mut c = Command::new(bin("sensor_sim"));
    c.args(["replay", "--iox-prefix", prefix, "--input"])
        .arg(samples);
    c
}

/// `sensor_sim run --iox-prefix PREFIX --scenario SCENARIO`.
pub fn sensor_sim_run(prefix: &str, scenario: &Path) -> Command {
    let mut c = Command::new(bin("sensor_sim"));
    c.args(["run", "--iox-prefix", prefix, "--scenario"])
        .arg(scenario);
    c
}

/// `sensor_sim replay --iox-prefix PREFIX --input SAMPLES` with `options`, from tick `from`.
pub fn replay_from(prefix: &str, samples: &Path, from: u64, options: &[&str]) -> Command {
    let mut c = sensor_sim_replay(prefix, samples);
    c.args(options).args(["--from-tick", &from.to_string()]);
    c
}

/// `estimator run` checkpointing every 50 ticks to `ckpt` (and resuming from it at start-up).
pub fn checkpointing_estimator(prefix: &str, model: &Path, ckpt: &Path) -> Command {
    let mut c = estimator_run(prefix, model);
    c.args(["--checkpoint-every", "50", "--checkpoint"])
        .arg(ckpt);
    c
}

/// `sensor_sim simulate` of `scenario` into `dir/sim`: (model.toml, samples.csv) there.
pub fn simulated(scenario: &Path, dir: &Path) -> (PathBuf, PathBuf) {
    let sim = dir.join("sim");
    simulate(scenario, &sim);
    (sim.join("model.toml"), sim.join("samples.csv"))
}

/// A run-record row in the `estimates.csv` form (`t,values...`).
pub fn csv_line(r: &ground_monitor::record::Row) -> String {
    let mut s = r.t.to_string();
    for v in &r.values {
        s.push_str(&format!(",{v}"));
    }
    s
}

/// The kill-and-resume flow of the checkpoint tests, in `dir` under `prefix`: the plain
/// monitor (`dir/monitor`), a [`checkpointing_estimator`] to `dir/estimator.ckpt` (log
/// `estimator`) and a replay of `samples` (of `model`) in realtime at `rate` Hz (log `sensor_sim`); both
/// SIGKILLed once the status shows tick `kill_after` and a checkpoint written; a second
/// estimator (log `estimator2`) waited for until its status says it resumed from the
/// checkpoint of tick C; then a second replay (log `sensor_sim2`) from tick `from(C)` with
/// `options`; the three processes end with 0. Returns C (the status's `resume_tick`).
pub fn kill_and_resume(
    dir: &Path,
    prefix: &str,
    (model, samples): (&Path, &Path),
    rate: &str,
    kill_after: u64,
    from: impl FnOnce(u64) -> u64,
    options: &[&str],
) -> u64 {
    let ckpt = dir.join("estimator.ckpt");
    let estimator =
        |log: &str| spawn_logged(&mut checkpointing_estimator(prefix, model, &ckpt), dir, log);
    let mut monitor = spawn_plain_monitor(dir, prefix);
    let mut first_est = estimator("estimator");
    let mut first_sim = spawn_logged(
        &mut replay_from(prefix, samples, 0, &["--mode", "realtime", "--rate", rate]),
        dir,
        "sensor_sim",
    );
    let (_node, mut st) = status_reader(prefix);
    wait_status(
        &mut st,
        &format!("{kill_after} ticks and a checkpoint"),
        |s| s.last() >= Some(kill_after) && s.checkpoints_written > 0,
    );
    signal(&first_est, libc::SIGKILL);
    signal(&first_sim, libc::SIGKILL);
    let _ = (first_est.wait(), first_sim.wait());

    let mut second_est = estimator("estimator2");
    // the new instance is up and subscribed before the new source publishes its first tick
    let resumed = wait_status(&mut st, "the resumed instance", |s| s.resumed == 1).resume_tick;
    let mut second_sim = spawn_logged(
        &mut replay_from(prefix, samples, from(resumed), options),
        dir,
        "sensor_sim2",
    );
    wait_run_ok(&mut second_sim, &mut second_est, &mut monitor);
    resumed
}

/// Spawns `cmd` with its stderr in `dir/<log>.log`.
pub fn spawn_logged(cmd: &mut Command, dir: &Path, log: &str) -> Child {
    let f = std::fs::File::create(dir.join(format!("{log}.log"))).expect("create log file");
    cmd.stderr(f).spawn().expect("spawn")
}

/// Waits for a run's simulator, estimator and monitor (each at most [`WAIT_CAP`]) and
/// asserts each exited 0.
pub fn wait_run_ok(sensor_sim: &mut Child, estimator: &mut Child, monitor: &mut Child) {
    for (c, what) in [
        (sensor_sim, "sensor_sim"),
        (estimator, "estimator"),
        (monitor, "monitor"),
    ] {
        let s = wait_for(c, what, WAIT_CAP);
        assert!(s.success(), "{what}: {s}");
    }
}

/// A sample log (its text) with only the rows whose tick (0-based row number) passes `keep`.
pub fn log_with_rows(text: &str, keep: impl Fn(u64) -> bool) -> String {
    let mut lines = text.lines();
    let mut out = format!("{}\n", lines.next().expect("header"));
    for (tick, line) in lines.enumerate() {
        if keep(tick as u64) {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// A `--bin-dir` for the launcher in which `sensor_sim` misbehaves: `estimator` and
/// `ground_monitor` are the workspace's (symlinks), `sensor_sim` is a bash script with `body`
/// (`$REAL` is the real sensor_sim). Created in `dir/bin`.
pub fn bin_dir_with_sensor_sim(dir: &Path, body: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let d = dir.join("bin");
    std::fs::create_dir_all(&d).expect("create bin dir");
    for name in ["estimator", "ground_monitor"] {
        std::os::unix::fs::symlink(bin(name), d.join(name)).expect("symlink binary");
    }
    let script = d.join("sensor_sim");
    std::fs::write(
        &script,
        format!(
            "#!/usr/bin/env bash\nREAL={}\n{body}\n",
            bin("sensor_sim").display()
        ),
    )
    .expect("write sensor_sim script");
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    d
}

/// Files of `prefix` in the iceoryx2 folder and /dev/shm (there must be none after a run).
pub fn iceoryx2_files(prefix: &str) -> Vec<PathBuf> {
    robot_ipc::cleanup::files_of_prefix(&config(prefix))
}

/// The estimator's status ring under prefix `p` (a node of its own, kept with the reader).
pub fn status_reader(
    p: &str,
) -> (
    robot_ipc::Node<robot_ipc::ipc::Service>,
    robot_ipc::RingReader<shared_types::messages::Status>,
) {
    let ipc = robot_ipc::IpcSettings {
        prefix: p.to_string(),
        config_file: None,
    };
    let node = robot_ipc::create_node(
        &ipc.config().unwrap(),
        shared_types::messages::ProcessKind::GroundMonitor,
    )
    .unwrap();
    let r = robot_ipc::RingReader::<shared_types::messages::Status>::open(
        &node,
        shared_types::services::ESTIMATOR_STATUS_SERVICE,
        1,
        WAIT_CAP,
    )
    .unwrap();
    (node, r)
}

/// The latest estimator status once it satisfies `f` (polled, at most [`WAIT_CAP`]).
pub fn wait_status(
    r: &mut robot_ipc::RingReader<shared_types::messages::Status>,
    what: &str,
    f: impl Fn(&shared_types::messages::Status) -> bool,
) -> shared_types::messages::Status {
    let until = Instant::now() + WAIT_CAP;
    let mut last = None;
    loop {
        if let Some((_, s)) = r.latest() {
            last = Some(s);
        }
        if let Some(s) = last.filter(|s| f(s)) {
            return s;
        }
        assert!(
            Instant::now() < until,
            "status never showed {what} within {WAIT_CAP:?}: {last:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}
