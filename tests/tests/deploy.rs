//! `deploy/`: the systemd units (their command lines accepted by the binaries, the estimator
//! restarted from its checkpoint at most as often as the rings allow, a fresh run directory
//! per run), the install script, and `deploy/run` with `--iox-config=FILE`.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;
use system_tests::{bin, prefix, read, root, scenario_with_duration, scratch, simulate};

fn systemd_dir() -> PathBuf {
    root().join("deploy/systemd")
}

/// A unit file as (section, key, value) in order (keys repeat: `ExecStart=` lines).
fn unit(name: &str) -> Vec<(String, String, String)> {
    let mut section = String::new();
    let mut out = Vec::new();
    for line in read(&systemd_dir().join(name)).lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if line.starts_with('[') {
            section = line.trim_matches(['[', ']']).to_string();
            continue;
        }
        let (k, v) = line
            .split_once('=')
            .unwrap_or_else(|| panic!("{name}: {line}"));
        out.push((section.clone(), k.to_string(), v.to_string()));
    }
    out
}

fn values(u: &[(String, String, String)], section: &str, key: &str) -> Vec<String> {
    u.iter()
        .filter(|(s, k, _)| s == section && k == key)
        .map(|(_, _, v)| v.clone())
        .collect()
}

fn env_file() -> HashMap<String, String> {
    read(&systemd_dir().join("space-robot.env"))
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && l.contains('='))
        .map(|l| {
            let (k, v) = l.split_once('=').unwrap();
            (k.trim().to_string(), v.trim().to_string())
        })
        .collect()
}

/// systemd's substitutions in a command line: `${VAR}` from the environment file, `$$` a
/// literal `$`, `%%` a literal `%`.
fn expand(line: &str, env: &HashMap<String, String>) -> String {
    let mut s = line.to_string();
    for (k, v) in env {
        s = s.replace(&format!("${{{k}}}"), v);
    }
    assert!(!s.contains("${"), "unknown variable in {line}");
    s.replace("$$", "$").replace("%%", "%")
}

const PROCESS_UNITS: [&str; 3] = [
    "space-robot-estimator.service",
    "space-robot-ground-monitor.service",
    "space-robot-sensor-sim.service",
];

/// Every process unit's `ExecStart` is accepted by its binary: the command line, with the
/// environment file's values, and `--help` at its end (clap refuses an unknown option or a
/// bad value before it gets to `--help`).
#[test]
fn the_units_command_lines_are_accepted_by_the_binaries() {
    let env = env_file();
    for name in PROCESS_UNITS {
        let u = unit(name);
        let exec = values(&u, "Service", "ExecStart");
        assert_eq!(exec.len(), 1, "{name}");
        let line = expand(&exec[0], &env);
        let mut words = line.split_whitespace();
        let program = words.next().unwrap();
        let binary = program.strip_prefix("/usr/local/bin/").unwrap_or_else(|| {
            panic!("{name}: {program} is not installed by deploy/systemd/install")
        });
        let o = Command::new(bin(binary))
            .args(words)
            .arg("--help")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{name}: {line}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(
            values(&u, "Service", "EnvironmentFile"),
            ["/etc/space-robot/space-robot.env"]
        );
        assert_eq!(values(&u, "Service", "KillSignal"), ["SIGINT"], "{name}");
    }
}

/// The flight units run under SCHED_FIFO with locked memory (the sensors above the
/// estimator), and their limits permit what their command lines ask.
#[test]
fn the_flight_units_ask_for_real_time_within_their_limits() {
    let mut priorities = Vec::new();
    for name in [
        "space-robot-sensor-sim.service",
        "space-robot-estimator.service",
    ] {
        let u = unit(name);
        let exec = &values(&u, "Service", "ExecStart")[0];
        let words: Vec<&str> = exec.split_whitespace().collect();
        let at = words
            .iter()
            .position(|w| *w == "--rt-priority")
            .unwrap_or_else(|| panic!("{name}: no --rt-priority in {exec}"));
        let priority: u64 = words[at + 1].parse().unwrap();
        assert!(words.contains(&"--lock-memory"), "{name}: {exec}");
        let rtprio: u64 = values(&u, "Service", "LimitRTPRIO")[0].parse().unwrap();
        assert!(
            priority <= rtprio,
            "{name}: priority {priority} over LimitRTPRIO {rtprio}"
        );
        assert_eq!(
            values(&u, "Service", "LimitMEMLOCK"),
            ["infinity"],
            "{name}"
        );
        priorities.push(priority);
    }
    assert!(
        priorities[0] > priorities[1],
        "sensors above the estimator: {priorities:?}"
    );
}

/// The estimator restarts from its checkpoint in the run directory, and at most as often as
/// the output rings have generations (the first start and GENERATIONS - 1 restarts).
#[test]
fn the_estimator_unit_restarts_from_its_checkpoint_within_the_ring_generations() {
    let u = unit("space-robot-estimator.service");
    let exec = &values(&u, "Service", "ExecStart")[0];
    assert!(
        exec.contains("--checkpoint ${SPACE_ROBOT_RUN_DIR}/estimator.ckpt"),
        "{exec}"
    );
    assert!(
        exec.contains("--period-us ${SPACE_ROBOT_SENSOR_PERIOD_US}"),
        "{exec}"
    );
    assert_eq!(values(&u, "Service", "Restart"), ["on-failure"]);
    assert_eq!(
        values(&u, "Unit", "StartLimitBurst"),
        [robot_ipc::ring::GENERATIONS.to_string()]
    );
    assert_eq!(values(&u, "Unit", "StartLimitIntervalSec").len(), 1);
    assert_eq!(
        values(&u, "Unit", "Requires"),
        ["space-robot-prepare.service"]
    );
    assert_eq!(values(&u, "Unit", "After"), ["space-robot-prepare.service"]);
    // the preparation clears the start counter of each new run
    let prep = unit("space-robot-prepare.service");
    assert!(values(&prep, "Service", "ExecStart")
        .iter()
        .any(|l| l == "-/usr/bin/systemctl reset-failed space-robot-estimator.service"));
    let target = values(&unit("space-robot.target"), "Unit", "Wants").join(" ");
    for name in PROCESS_UNITS.iter().chain(&["space-robot-prepare.service"]) {
        assert!(target.contains(name), "{target}");
    }
    // the period in the environment file is that of the shipped scenario
    let env = env_file();
    assert_eq!(env["SPACE_ROBOT_SENSOR_PERIOD_US"], "10000");
}

/// The preparation's shell command (as systemd runs it) gives each run a fresh directory and
/// keeps the previous one, checkpoint included, next to it.
#[test]
fn the_prepare_unit_gives_each_run_a_fresh_directory() {
    let dir = scratch("prepare");
    let mut env = env_file();
    let run = dir.join("run");
    env.insert("SPACE_ROBOT_RUN_DIR".into(), run.display().to_string());
    let prep = unit("space-robot-prepare.service");
    let shell: Vec<String> = values(&prep, "Service", "ExecStart")
        .iter()
        .filter(|l| l.starts_with("/bin/sh -c "))
        .map(|l| expand(l, &env))
        .collect();
    assert_eq!(shell.len(), 1, "{prep:?}");
    let script = shell[0]
        .strip_prefix("/bin/sh -c '")
        .and_then(|s| s.strip_suffix('\''))
        .expect("/bin/sh -c '...'");
    let prepare = || {
        let o = Command::new("/bin/sh")
            .args(["-c", script])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    prepare();
    assert!(run.is_dir());
    std::fs::write(run.join("estimator.ckpt"), "old run").unwrap();
    prepare();
    assert_eq!(std::fs::read_dir(&run).unwrap().count(), 0, "not fresh");
    prepare();
    let kept: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p != &run)
        .collect();
    assert_eq!(kept.len(), 2, "{kept:?}");
    assert!(kept
        .iter()
        .any(|k| std::fs::read_to_string(k.join("estimator.ckpt")).is_ok_and(|t| t == "old run")));
}

/// `DESTDIR=... deploy/systemd/install BIN_DIR` stages binaries, units and configuration; a
/// second install keeps what an operator edited.
#[test]
fn the_install_script_stages_a_complete_tree() {
    let dir = scratch("install");
    let stage = dir.join("stage");
    let bins = bin("estimator").parent().unwrap().to_path_buf();
    let install = || {
        let o = Command::new(systemd_dir().join("install"))
            .arg(&bins)
            .env("DESTDIR", &stage)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    install();
    for f in [
        "usr/local/bin/estimator",
        "usr/local/bin/sensor_sim",
        "usr/local/bin/ground_monitor",
        "etc/systemd/system/space-robot.target",
        "etc/systemd/system/space-robot-prepare.service",
        "etc/systemd/system/space-robot-estimator.service",
        "etc/systemd/system/space-robot-ground-monitor.service",
        "etc/systemd/system/space-robot-sensor-sim.service",
        "etc/space-robot/space-robot.env",
        "etc/space-robot/iceoryx2.toml",
        "etc/space-robot/scenario.toml",
        "etc/space-robot/model.toml",
    ] {
        assert!(stage.join(f).is_file(), "{f} not installed");
    }
    assert!(stage.join("var/lib/space-robot").is_dir());
    // every file the environment names is installed
    for (k, v) in env_file() {
        if k.ends_with("_MODEL") || k.ends_with("_SCENARIO") || k.ends_with("_CONFIG") {
            assert!(stage.join(v.trim_start_matches('/')).is_file(), "{k} = {v}");
        }
    }
    shared_types::ModelFile::load(&stage.join("etc/space-robot/model.toml")).unwrap();
    // an operator's edit survives a second install
    let env = stage.join("etc/space-robot/space-robot.env");
    std::fs::write(&env, read(&env) + "# edited\n").unwrap();
    let said = install();
    assert!(read(&env).ends_with("# edited\n"));
    assert!(stage.join("etc/space-robot/space-robot.env.new").is_file());
    assert!(said.contains("kept"), "{said}");
}

/// `deploy/run --iox-config=FILE` used to fail with "cannot be used multiple times" (the
/// script added its default config as a second option); any spelling works now.
#[test]
fn deploy_run_takes_iox_config_in_either_spelling() {
    let dir = scratch("deployrun");
    let sim = dir.join("sim");
    simulate(
        &scenario_with_duration("case2_postcapture_medium", 1.0, &dir),
        &sim,
    );
    let config = root().join("deploy/iceoryx2.toml");
    let bins = bin("launcher").parent().unwrap().to_path_buf();
    for (i, spelling) in [
        vec![format!("--iox-config={}", config.display())],
        vec!["--iox-config".into(), config.display().to_string()],
        vec![],
    ]
    .into_iter()
    .enumerate()
    {
        let out = dir.join(format!("run{i}"));
        let o = Command::new(root().join("deploy/run"))
            .env("SPACE_ROBOT_BIN_DIR", &bins)
            .env_remove("SPACE_ROBOT_IOX_CONFIG")
            .args(&spelling)
            .args(["--iox-prefix", &prefix(&format!("deployrun{i}")), "--plain"])
            .arg("--replay")
            .arg(sim.join("samples.csv"))
            .arg("--model")
            .arg(sim.join("model.toml"))
            .arg("--output-dir")
            .arg(&out)
            .args(["--mode", "lockstep"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{spelling:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        // the run used deploy/iceoryx2.toml (given, or deploy/run's default)
        assert_eq!(
            read(&out.join("iceoryx2.toml")),
            read(&config),
            "{spelling:?}"
        );
        assert!(read(&out.join("launch.toml")).contains("state = \"finished\""));
    }
    let o = Command::new(root().join("deploy/run"))
        .env("SPACE_ROBOT_BIN_DIR", &bins)
        .arg("-V")
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("deploy/run "));
}
