//! Misuse the launcher must catch, tried as a new user would (RELIABILITY.md, section 4,
//! "Misuse of the launcher"): two runs started together, a scenario at another rate, a log of
//! another robot or no log at all, the terminal closed or a SIGHUP, a full disk.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{
    bin, bin_dir_with_sensor_sim, iceoryx2_files, prefix, read, scenario, scenario_with_duration,
    scratch, signal, simulate, wait_for,
};

fn launcher(prefix: &str) -> Command {
    let mut c = Command::new(bin("launcher"));
    c.args(["--iox-prefix", prefix, "--plain"])
        .stdin(Stdio::null());
    c
}

/// [`launcher`] replaying the simulation in `sim` (samples.csv, model.toml) in lockstep into
/// `out`.
fn launcher_replay(prefix: &str, sim: &Path, out: &Path) -> Command {
    let mut c = launcher(prefix);
    c.arg("--replay")
        .arg(sim.join("samples.csv"))
        .arg("--model")
        .arg(sim.join("model.toml"))
        .arg("--output-dir")
        .arg(out)
        .args(["--mode", "lockstep"]);
    c
}

/// `launch.toml` of a run, parsed.
fn record(out: &Path) -> toml::Table {
    let text = read(&out.join("launch.toml"));
    text.parse()
        .unwrap_or_else(|e| panic!("launch.toml of {}: {e}\n{text}", out.display()))
}

fn text<'a>(r: &'a toml::Table, key: &str) -> &'a str {
    r.get(key)
        .and_then(|v| v.as_str())
        .unwrap_or_else(|| panic!("{key} missing in {r:#?}"))
}

/// The run in `out` interrupted by SIGHUP (`launch.toml`), each of its processes exited 0.
fn assert_stopped_cleanly_by_sighup(out: &Path) {
    let r = record(out);
    assert_eq!(text(&r, "state"), "interrupted", "{r:#?}");
    assert_eq!(text(&r, "signal"), "SIGHUP", "{r:#?}");
    for name in ["ground_monitor", "estimator", "sensor_sim"] {
        assert_eq!(
            text(&r, &format!("{name}_status")),
            "exit status 0",
            "{r:#?}"
        );
    }
}

fn assert_nothing_left(p: &str, out: &Path) {
    assert_eq!(
        iceoryx2_files(p),
        Vec::<PathBuf>::new(),
        "files of {p} left"
    );
    let r = record(out);
    assert_eq!(
        r["services_left"].as_array().map(Vec::len),
        Some(0),
        "{r:#?}"
    );
    assert_eq!(
        r["iceoryx2_files_left"].as_array().map(Vec::len),
        Some(0),
        "{r:#?}"
    );
}

/// Waits until `path` (a console or log) holds `needle`.
fn wait_for_text(path: &Path, needle: &str, timeout: Duration) {
    let until = Instant::now() + timeout;
    while !std::fs::read_to_string(path).is_ok_and(|t| t.contains(needle)) {
        assert!(
            Instant::now() < until,
            "{} never showed {needle:?}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `published N ticks in W s` of a sensor_sim log.
fn published(log: &str) -> (u64, f64) {
    let i = log.find("published ").expect("a publication summary") + "published ".len();
    let mut w = log[i..].split_whitespace();
    let n = w.next().unwrap().parse().unwrap();
    assert_eq!((w.next(), w.next()), (Some("ticks"), Some("in")));
    (n, w.next().unwrap().parse().unwrap())
}

/// Item 7: two runs of one scenario started together used to share `runs/<name>-<secs>`;
/// each now gets a directory of its own, and a directory in use is refused.
#[test]
fn two_runs_of_one_scenario_started_together_get_a_directory_each() {
    let dir = scratch("together");
    let sc = scenario_with_duration("case2_postcapture_medium", 3.0, &dir);
    let mut children: Vec<Child> = (0..2)
        .map(|i| {
            let err = std::fs::File::create(dir.join(format!("launcher{i}.err"))).unwrap();
            launcher(&prefix(&format!("together{i}")))
                .current_dir(&dir)
                .arg("--scenario")
                .arg(&sc)
                .args(["--mode", "lockstep"])
                .stdout(Stdio::null())
                .stderr(err)
                .spawn()
                .unwrap()
        })
        .collect();
    for (i, c) in children.iter_mut().enumerate() {
        let s = wait_for(c, "launcher", system_tests::WAIT_CAP);
        let err = read(&dir.join(format!("launcher{i}.err")));
        assert!(s.success(), "launcher {i}: {s}\n{err}");
    }
    let mut runs: Vec<PathBuf> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    runs.sort();
    assert_eq!(runs.len(), 2, "{runs:?}");
    let mut prefixes = Vec::new();
    for run in &runs {
        let name = run.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with("case2_postcapture_medium_3s-"), "{name}");
        let r = record(run);
        assert_eq!(text(&r, "state"), "finished", "{r:#?}");
        prefixes.push(text(&r, "iox_prefix").to_string());
        // one estimator, its checkpoints and its log alone
        let log = read(&run.join("estimator.log"));
        assert_eq!(log.matches("estimator: running").count(), 1, "{log}");
        assert!(log.contains("301 ticks processed, 0 incomplete"), "{log}");
        assert_eq!(read(&run.join("estimates.csv")).lines().count(), 302);
        assert_nothing_left(text(&r, "iox_prefix"), run);
    }
    assert_ne!(prefixes[0], prefixes[1]);
    assert_eq!(
        read(&runs[0].join("estimates.csv")),
        read(&runs[1].join("estimates.csv"))
    );
    // a third run given a directory in use: refused, nothing of it started
    let log_before = read(&runs[0].join("estimator.log"));
    let o = launcher(&prefix("together2"))
        .arg("--scenario")
        .arg(&sc)
        .arg("--output-dir")
        .arg(&runs[0])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("belongs to another run"), "{err}");
    assert_eq!(read(&runs[0].join("estimator.log")), log_before);
    assert_eq!(iceoryx2_files(&prefix("together2")), Vec::<PathBuf>::new());
}

/// Item 8: a scenario with `output_rate = 50` used to run "realtime" at 100 ticks/s with the
/// estimator expecting 10 ms ticks; the rate and the period now come from the scenario, and
/// for a replay from the log's t column. Ticks are never published before they are due, so
/// 101 ticks at 50 Hz take at least 2 s whatever the load (at 100 Hz: 1 s).
#[test]
fn a_50_hz_scenario_and_its_log_run_at_50_hz_in_realtime() {
    let dir = scratch("rate50");
    let sc = scenario_with_duration("case2_postcapture_medium", 2.0, &dir);
    let text50 = read(&sc).replace("output_rate = 100.0", "output_rate = 50.0");
    assert!(text50.contains("output_rate = 50.0"));
    let sc50 = dir.join("rate50.toml");
    std::fs::write(&sc50, text50).unwrap();
    let live = dir.join("live");
    let replay = dir.join("replay");
    for (tag, out, args) in [
        (
            "rate50live",
            &live,
            vec!["--scenario".into(), sc50.clone().into_os_string()],
        ),
        (
            "rate50replay",
            &replay,
            vec![
                "--replay".into(),
                live.join("samples.csv").into_os_string(),
                "--model".into(),
                live.join("model.toml").into_os_string(),
            ],
        ),
    ] {
        let p = prefix(tag);
        let o = launcher(&p)
            .args(&args)
            .arg("--output-dir")
            .arg(out)
            .args(["--mode", "realtime"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r = record(out);
        assert_eq!(r["rate_hz"].as_float(), Some(50.0), "{r:#?}");
        assert_eq!(
            r["estimator_period_us"].as_integer(),
            Some(20_000),
            "{r:#?}"
        );
        let est = read(&out.join("estimator.log"));
        assert!(est.contains("sensor period 20000 us"), "{est}");
        assert!(est.contains("101 ticks processed"), "{est}");
        let (ticks, wall) = published(&read(&out.join("sensor_sim.log")));
        assert_eq!(ticks, 101);
        assert!(wall >= 1.95, "101 ticks at 50 Hz published in {wall} s");
        assert_nothing_left(&p, out);
    }
}

/// The error text after `<program>: error: `.
fn error_text(stderr: &[u8], program: &str) -> String {
    let s = String::from_utf8_lossy(stderr);
    let tag = format!("{program}: error: ");
    let i = s.find(&tag).unwrap_or_else(|| panic!("no {tag:?} in {s}"));
    s[i + tag.len()..].trim_end().to_string()
}

/// Item 9: a log of another robot (2 links against a 4-link model) used to start all three
/// processes and give NaN tables; a missing log too. The launcher now reads the log against
/// the model first, with `estimator offline`'s reader and message, and starts nothing.
#[test]
fn a_log_that_does_not_fit_the_model_is_refused_with_the_offline_message_before_anything_starts() {
    let dir = scratch("misfit");
    let sim = dir.join("sim");
    simulate(
        &scenario_with_duration("case2_postcapture_medium", 6.0, &dir),
        &sim,
    );
    let model = sim.join("model.toml");
    // a 2-link robot's log
    let two = dir.join("two_links.csv");
    let mut w =
        shared_types::SampleLogWriter::new(std::fs::File::create(&two).unwrap(), 2, false).unwrap();
    for i in 0..50 {
        let mut s = shared_types::Sample::zeroed(2);
        s.t = f64::from(i) * 0.01;
        w.write(&s).unwrap();
    }
    w.finish().unwrap();
    // the 4-link log with a NaN deep inside (line 500)
    let bad = dir.join("nan_at_line_500.csv");
    let text: Vec<String> = read(&sim.join("samples.csv"))
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 499 {
                let mut f: Vec<&str> = l.split(',').collect();
                f[5] = "NaN";
                f.join(",")
            } else {
                l.to_string()
            }
        })
        .collect();
    std::fs::write(&bad, text.join("\n") + "\n").unwrap();
    let empty = dir.join("header_only.csv");
    std::fs::write(
        &empty,
        read(&sim.join("samples.csv"))
            .lines()
            .next()
            .unwrap()
            .to_string()
            + "\n",
    )
    .unwrap();
    let missing = dir.join("no_such_log.csv");

    for (i, log) in [&two, &bad, &empty, &missing].into_iter().enumerate() {
        let off = Command::new(bin("estimator"))
            .args(["offline", "--model"])
            .arg(&model)
            .arg("--input")
            .arg(log)
            .arg("--output")
            .arg(dir.join(format!("offline{i}.csv")))
            .output()
            .unwrap();
        assert_eq!(off.status.code(), Some(1));
        let p = prefix(&format!("misfit{i}"));
        let out = dir.join(format!("run{i}"));
        let l = launcher(&p)
            .arg("--replay")
            .arg(log)
            .arg("--model")
            .arg(&model)
            .arg("--output-dir")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(l.status.code(), Some(1), "{}", log.display());
        let (offline_says, launcher_says) = (
            error_text(&off.stderr, "estimator"),
            error_text(&l.stderr, "launcher"),
        );
        assert_eq!(launcher_says, offline_says, "{}", log.display());
        assert!(
            launcher_says.contains(&log.display().to_string()),
            "{launcher_says}"
        );
        // nothing was created or started
        assert!(!out.exists(), "{} created", out.display());
        assert_eq!(iceoryx2_files(&p), Vec::<PathBuf>::new());
    }
    // what the messages say
    let say = |log: &Path| {
        let o = launcher("misfit_x")
            .arg("--replay")
            .arg(log)
            .arg("--model")
            .arg(&model)
            .output()
            .unwrap();
        error_text(&o.stderr, "launcher")
    };
    assert!(
        say(&two).contains(
            "header: missing columns q3, q4, dq3, dq4, ddq3, ddq4, tau3, tau4 (model has 4 links)"
        ),
        "{}",
        say(&two)
    );
    assert!(say(&bad).contains("line 500, column"), "{}", say(&bad));
    assert!(
        say(&bad).contains("value \"NaN\": must be finite"),
        "{}",
        say(&bad)
    );
    assert!(
        say(&empty).contains("no samples after the header"),
        "{}",
        say(&empty)
    );
    assert!(say(&missing).contains("cannot read"), "{}", say(&missing));
}

/// Item 10: a normal run leaves nothing of its prefix in the iceoryx2 folder or /dev/shm
/// (it used to leave the node-counter segment `<prefix>..._node.0_10_0.global_mgmt`).
#[test]
fn a_run_leaves_nothing_in_the_iceoryx2_folder_or_dev_shm() {
    let dir = scratch("leftover");
    let sim = dir.join("sim");
    simulate(
        &scenario_with_duration("case2_postcapture_medium", 2.0, &dir),
        &sim,
    );
    let p = prefix("leftover");
    let out = dir.join("run");
    let o = launcher_replay(&p, &sim, &out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(text(&record(&out), "state"), "finished");
    assert_nothing_left(&p, &out);
}

/// A realtime run of the 60 s capture scenario in `dir/run`, its console in `dir/console`;
/// returns once the monitor shows estimates.
fn start_realtime(dir: &Path, cmd: &mut Command) -> Child {
    let console = dir.join("console");
    let child = cmd
        .arg("--scenario")
        .arg(scenario("full_capture_medium"))
        .arg("--output-dir")
        .arg(dir.join("run"))
        .args(["--mode", "realtime"])
        .spawn()
        .unwrap();
    wait_for_text(&console, "tick ", system_tests::WAIT_CAP);
    child
}

/// Item 10: SIGHUP used to kill the launcher without a record and leave 148 files in the
/// iceoryx2 folder and 60 in /dev/shm. It is handled like SIGTERM now.
#[test]
fn sighup_to_the_launcher_stops_the_run_cleanly_and_leaves_nothing() {
    let dir = scratch("sighup");
    let p = prefix("sighup");
    let console = std::fs::File::create(dir.join("console")).unwrap();
    let mut child = start_realtime(&dir, launcher(&p).stdout(console).stderr(Stdio::null()));
    signal(&child, libc::SIGHUP);
    let s = wait_for(&mut child, "launcher after SIGHUP", system_tests::WAIT_CAP);
    assert_eq!(s.code(), Some(129), "{s}");
    let out = dir.join("run");
    assert_stopped_cleanly_by_sighup(&out);
    assert!(out.join("summary.txt").is_file());
    assert_nothing_left(&p, &out);
}

/// A pseudo-terminal: (master, slave).
fn openpty() -> (std::fs::File, std::fs::File) {
    use std::os::fd::FromRawFd;
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty(3) fills two descriptors we then own
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: fresh descriptors, owned by nobody else
    unsafe {
        (
            std::fs::File::from_raw_fd(master),
            std::fs::File::from_raw_fd(slave),
        )
    }
}

/// Item 10: the terminal closed. The launcher runs on a pseudo-terminal as its controlling
/// terminal (the monitor's console on it, not plain), the terminal is hung up (its master
/// closed: writes to it fail with EIO from then on) and the job gets SIGHUP, as a shell sends
/// it to its jobs when its terminal goes. Every process stops cleanly and nothing is left.
#[test]
fn closing_the_terminal_stops_the_run_cleanly_and_leaves_nothing() {
    use std::os::unix::process::CommandExt;
    let dir = scratch("hangup");
    let p = prefix("hangup");
    let (master, slave) = openpty();
    let mut cmd = Command::new(bin("launcher"));
    cmd.args(["--iox-prefix", &p])
        .arg("--scenario")
        .arg(scenario("full_capture_medium"))
        .arg("--output-dir")
        .arg(dir.join("run"))
        .args(["--mode", "realtime"])
        .stdin(slave.try_clone().unwrap())
        .stdout(slave.try_clone().unwrap())
        .stderr(slave);
    // SAFETY: setsid(2) and ioctl(2) only, between fork and exec
    unsafe {
        cmd.pre_exec(|| {
            if libc::setsid() < 0 || libc::ioctl(0, libc::TIOCSCTTY, 0) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().unwrap();
    drop(cmd);
    // the terminal's screen, read without blocking (the master must be closed by this thread)
    // SAFETY: fcntl(2) on a descriptor we own
    unsafe {
        let fd = std::os::fd::AsRawFd::as_raw_fd(&master);
        libc::fcntl(
            fd,
            libc::F_SETFL,
            libc::fcntl(fd, libc::F_GETFL) | libc::O_NONBLOCK,
        );
    }
    let mut master = master;
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    let until = Instant::now() + system_tests::WAIT_CAP;
    while !String::from_utf8_lossy(&seen).contains("tick ") {
        assert!(Instant::now() < until, "no estimates on the terminal");
        match master.read(&mut buf) {
            Ok(n) => seen.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => panic!("terminal: {e}"),
        }
    }
    // hang up: the master's only descriptor closes
    drop(master);
    // SAFETY: kill(2) on the process group of the launcher we started (setsid made it its
    // leader); the launcher's children are in it
    unsafe { libc::kill(-(child.id() as libc::pid_t), libc::SIGHUP) };
    let s = wait_for(
        &mut child,
        "launcher after the hangup",
        system_tests::WAIT_CAP,
    );
    assert_eq!(s.code(), Some(129), "{s}");
    let out = dir.join("run");
    assert_stopped_cleanly_by_sighup(&out);
    // the monitor wrote its files although its console was gone
    assert!(out.join("summary.txt").is_file());
    let rec = system_tests::read_run_record(&out.join("run_record.postcard"));
    assert!(
        rec.totals.is_some(),
        "the monitor did not finish its record"
    );
    assert_nothing_left(&p, &out);
}

/// Item 11: a write that fails (here the sample log, pointed at /dev/full: ENOSPC on every
/// write) is reported by the process as an error, not a panic, and the run's record names the
/// process and the error.
#[test]
fn a_sample_log_that_cannot_be_written_fails_the_run_naming_the_process_and_the_error() {
    let dir = scratch("devfull");
    let sim = dir.join("sim");
    simulate(
        &scenario_with_duration("case2_postcapture_medium", 6.0, &dir),
        &sim,
    );
    // the real sensor_sim, its --samples-output replaced by /dev/full
    let bins = bin_dir_with_sensor_sim(
        &dir,
        r#"args=(); while (($#)); do
  if [[ $1 == --samples-output ]]; then args+=("$1" /dev/full); shift 2; else args+=("$1"); shift; fi
done
exec "$REAL" "${args[@]}""#,
    );
    let p = prefix("devfull");
    let out = dir.join("run");
    let o = launcher_replay(&p, &sim, &out)
        .arg("--bin-dir")
        .arg(&bins)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let r = record(&out);
    assert_eq!(text(&r, "state"), "failed", "{r:#?}");
    let why = "sensor_sim: error: samples file /dev/full: cannot write: No space left on device";
    assert!(
        text(&r, "failure").starts_with("sensor_sim failed (exit status 1: "),
        "{r:#?}"
    );
    assert!(text(&r, "failure").contains(why), "{r:#?}");
    assert!(text(&r, "sensor_sim_error").starts_with(why), "{r:#?}");
    assert_eq!(text(&r, "sensor_sim_status"), "exit status 1");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(why), "{err}");
    assert!(read(&out.join("sensor_sim.log")).contains(why));
    assert_nothing_left(&p, &out);
}

/// Unmounts a tmpfs when dropped.
struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Item 11: a full disk (a 64 KiB tmpfs; needs the right to mount, else skipped with a note).
/// It used to end with sensor_sim or the monitor panicking in `eprintln!` on its full log
/// file (exit 101) and an empty `launch.toml`. Now the first process that cannot write says
/// so, the launcher keeps what the logs could not take, and the record (space reserved when
/// the run started) is complete.
#[test]
fn a_full_disk_fails_the_run_with_the_error_and_a_complete_record() {
    let dir = scratch("fulldisk");
    let sim = dir.join("sim");
    simulate(&scenario("case2_postcapture_medium"), &sim);
    let fs = dir.join("tiny");
    std::fs::create_dir_all(&fs).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&fs)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (needs root); the /dev/full test covers the write error");
        return;
    }
    let _unmount = Mount(fs.clone());
    let p = prefix("fulldisk");
    let out = fs.join("run");
    let o = launcher_replay(&p, &sim, &out).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = record(&out);
    assert_eq!(text(&r, "state"), "failed", "{r:#?}");
    let failure = text(&r, "failure");
    assert!(failure.contains("No space left on device"), "{r:#?}");
    assert!(failure.contains("cannot write"), "{r:#?}");
    let who = failure.split_whitespace().next().unwrap();
    assert!(
        ["sensor_sim", "ground_monitor", "estimator"].contains(&who),
        "{failure}"
    );
    assert!(
        text(&r, &format!("{who}_error")).contains("error:"),
        "{r:#?}"
    );
    for name in ["ground_monitor", "estimator", "sensor_sim"] {
        let s = text(&r, &format!("{name}_status"));
        assert!(s == "exit status 0" || s == "exit status 1", "{name}: {s}");
    }
    assert_eq!(r["record_space_reserved"].as_bool(), Some(true));
    assert_nothing_left(&p, &out);
}
