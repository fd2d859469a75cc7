//! The real-time options (`robot_ipc::realtime`) on a real binary, `ipc_probe`: refused with
//! the option, errno and limit named when the system does not permit them (a child process
//! whose RLIMIT_RTPRIO / RLIMIT_MEMLOCK are lowered and whose CAP_SYS_NICE / CAP_IPC_LOCK are
//! dropped), and in effect when granted (read back from the kernel by the process itself);
//! without the permission that test is skipped with the reason printed.

use std::os::unix::process::CommandExt;
use std::process::{Command, Output};

const CAP_IPC_LOCK: u32 = 14;
const CAP_SETPCAP: u32 = 8;
const CAP_SYS_NICE: u32 = 23;
/// RLIMIT_MEMLOCK of the restricted child, bytes.
const MEMLOCK_BYTES: u64 = 64 << 10;

fn has_cap(cap: u32) -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let hex = status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .unwrap()
        .trim();
    u64::from_str_radix(hex, 16).unwrap() >> cap & 1 == 1
}

fn soft_limit(resource: libc::__rlimit_resource_t) -> u64 {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    assert_eq!(unsafe { libc::getrlimit(resource, &mut r) }, 0);
    r.rlim_cur
}

fn probe(args: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ipc_probe"));
    cmd.args(["--count", "40", "--period-us", "500", "--warmup", "2"])
        .args(args);
    cmd
}

fn run(mut cmd: Command) -> (Output, String) {
    let out = cmd.output().expect("spawn ipc_probe");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, stderr)
}

/// The child runs without the capabilities that override the limits (dropped from its
/// bounding set, so its exec cannot regain them) and with RLIMIT_RTPRIO 0 and
/// RLIMIT_MEMLOCK [`MEMLOCK_BYTES`]. None: this process cannot take the capabilities away.
fn restricted(args: &[&str]) -> Option<Command> {
    restricted_with(args, MEMLOCK_BYTES)
}

/// [`restricted`] with RLIMIT_MEMLOCK `memlock` bytes.
fn restricted_with(args: &[&str], memlock: u64) -> Option<Command> {
    let privileged = has_cap(CAP_SYS_NICE) || has_cap(CAP_IPC_LOCK);
    if privileged && !has_cap(CAP_SETPCAP) {
        return None;
    }
    let mut cmd = probe(args);
    // SAFETY: prctl and setrlimit are async-signal-safe system calls on this child's own state.
    unsafe {
        cmd.pre_exec(move || {
            if privileged {
                for cap in [CAP_SYS_NICE, CAP_IPC_LOCK] {
                    if libc::prctl(libc::PR_CAPBSET_DROP, cap as libc::c_ulong, 0, 0, 0) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
            }
            let set = |res, v: u64| {
                let r = libc::rlimit {
                    rlim_cur: v,
                    rlim_max: v,
                };
                if libc::setrlimit(res, &r) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            };
            set(libc::RLIMIT_RTPRIO, 0)?;
            set(libc::RLIMIT_MEMLOCK, memlock)
        });
    }
    Some(cmd)
}

fn skip(why: &str) {
    eprintln!("SKIPPED: {why}");
}

#[test]
fn a_priority_over_rlimit_rtprio_is_refused_by_name() {
    let Some(cmd) = restricted(&["--rt-priority", "10"]) else {
        return skip("root without CAP_SETPCAP: cannot drop CAP_SYS_NICE in a child");
    };
    let (out, stderr) = run(cmd);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "ipc_probe: error: --rt-priority 10: sched_setscheduler(SCHED_FIFO, 10) refused: "
        ),
        "{stderr}"
    );
    assert!(
        stderr.contains("(EPERM); RLIMIT_RTPRIO is 0 (hard 0)"),
        "{stderr}"
    );
    // refused before anything else happened
    assert!(!stderr.contains("sent"), "{stderr}");
}

#[test]
fn locking_more_than_rlimit_memlock_is_refused_by_name() {
    let Some(cmd) = restricted(&["--lock-memory"]) else {
        return skip("root without CAP_SETPCAP: cannot drop CAP_IPC_LOCK in a child");
    };
    let (out, stderr) = run(cmd);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr
            .contains("ipc_probe: error: --lock-memory: mlockall(MCL_CURRENT|MCL_FUTURE) refused"),
        "{stderr}"
    );
    assert!(
        stderr.contains("(ENOMEM); RLIMIT_MEMLOCK is 64 KiB (hard 64 KiB), this process maps "),
        "{stderr}"
    );
}

/// A limit above what the process maps now still cannot hold what it may map later: refused.
/// (The limit is at most this process's hard limit: a child cannot raise it.)
#[test]
fn locking_under_a_finite_limit_is_refused_by_name() {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    assert_eq!(unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut r) }, 0);
    let limit = r.rlim_max.min(4 << 30);
    let Some(cmd) = restricted_with(&["--lock-memory"], limit) else {
        return skip("root without CAP_SETPCAP: cannot drop CAP_IPC_LOCK in a child");
    };
    let (out, stderr) = run(cmd);
    assert!(!out.status.success(), "{stderr}");
    let later = format!(
        "ipc_probe: error: --lock-memory: RLIMIT_MEMLOCK is {} KiB and this process has no \
         CAP_IPC_LOCK: with all future memory locked",
        limit / 1024
    );
    let now = "ipc_probe: error: --lock-memory: mlockall(MCL_CURRENT|MCL_FUTURE) refused";
    if limit == 4 << 30 {
        assert!(stderr.contains(&later), "{stderr}");
    } else {
        // a hard limit below what the process maps now: refused by mlockall itself
        assert!(stderr.contains(&later) || stderr.contains(now), "{stderr}");
    }
}

#[test]
fn a_cpu_that_is_not_online_is_refused_by_name() {
    let (out, stderr) = run(probe(&["--cpu", "4095"]));
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("ipc_probe: error: --cpu 4095: CPU 4095 is not online or not allowed"),
        "{stderr}"
    );
}

#[test]
fn granted_settings_are_in_effect() {
    let fifo = has_cap(CAP_SYS_NICE) || soft_limit(libc::RLIMIT_RTPRIO) >= 10;
    let lock = has_cap(CAP_IPC_LOCK) || soft_limit(libc::RLIMIT_MEMLOCK) == libc::RLIM_INFINITY;
    if !(fifo && lock) {
        return skip(&format!(
            "this process may not use SCHED_FIFO 10 ({fifo}) or lock all memory ({lock}): \
             RLIMIT_RTPRIO {}, RLIMIT_MEMLOCK {}, no CAP_SYS_NICE / CAP_IPC_LOCK",
            soft_limit(libc::RLIMIT_RTPRIO),
            soft_limit(libc::RLIMIT_MEMLOCK)
        ));
    }
    let cpus = robot_ipc::realtime::allowed_cpus();
    let cpu = *cpus.last().unwrap();
    let (out, stderr) = run(probe(&[
        "--rt-priority",
        "10",
        "--lock-memory",
        "--cpu",
        &cpu.to_string(),
    ]));
    assert!(out.status.success(), "{stderr}");
    // both processes say what the kernel reports for them
    for role in ["ipc_probe", "ipc_probe (publisher)"] {
        let line = stderr
            .lines()
            .find(|l| l.starts_with(&format!("{role}: realtime: ")))
            .unwrap_or_else(|| panic!("no realtime line of {role} in {stderr}"));
        let rest = line.split(": realtime: ").nth(1).unwrap();
        let fields: Vec<&str> = rest.split(", ").collect();
        assert_eq!(fields[0], "SCHED_FIFO priority 10", "{line}");
        let locked: u64 = fields[1].trim_end_matches(" KiB locked").parse().unwrap();
        assert!(locked > 0, "{line}");
        assert_eq!(fields[2], format!("CPUs {cpu}"), "{line}");
    }
}
