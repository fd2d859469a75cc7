//! Real-time settings of a flight process, the way flight software runs: a `SCHED_FIFO`
//! priority (`--rt-priority N`), all memory locked (`--lock-memory`, `mlockall`) and a CPU to
//! pin to (`--cpu N`). Every process takes them through [`RealtimeArgs`] and calls
//! [`RealtimeSettings::apply`] before it opens anything; a setting the system does not permit
//! is refused with a [`RealtimeError`] naming the option, the errno and the limit in the way
//! (RLIMIT_RTPRIO, RLIMIT_MEMLOCK, the CPUs this process may run on), never ignored.
//! [`InEffect::read`] reads back from the kernel what the process runs under.

use std::fmt;
use std::io;

/// The real-time options of every flight process's command line (`#[command(flatten)]`).
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct RealtimeArgs {
    /// run under SCHED_FIFO at this priority (1-99); refused when the system does not permit
    /// it (RLIMIT_RTPRIO below it and no CAP_SYS_NICE)
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// lock all current and future memory in RAM (mlockall MCL_CURRENT|MCL_FUTURE): no page
    /// fault on the tick path; refused when RLIMIT_MEMLOCK (without CAP_IPC_LOCK) is too small
    #[arg(long)]
    pub lock_memory: bool,
    /// pin this process to this CPU (sched_setaffinity); refused when the CPU is not online
    /// or not allowed for this process
    #[arg(long, value_name = "CPU")]
    pub cpu: Option<usize>,
}

impl RealtimeArgs {
    pub fn settings(&self) -> RealtimeSettings {
        RealtimeSettings {
            priority: self.rt_priority,
            lock_memory: self.lock_memory,
            cpu: self.cpu,
        }
    }

    /// The options as command-line arguments (what a launcher hands its children).
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(p) = self.rt_priority {
            v.extend(["--rt-priority".to_string(), p.to_string()]);
        }
        if self.lock_memory {
            v.push("--lock-memory".to_string());
        }
        if let Some(c) = self.cpu {
            v.extend(["--cpu".to_string(), c.to_string()]);
        }
        v
    }
}

/// What a process asks of the scheduler and the memory manager; the default asks nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RealtimeSettings {
    /// `SCHED_FIFO` priority, 1..=99.
    pub priority: Option<u8>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
    /// The one CPU to run on.
    pub cpu: Option<usize>,
}

/// A soft and hard resource limit (`None`: unlimited).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit {
    pub soft: Option<u64>,
    pub hard: Option<u64>,
}

impl Limit {
    fn read(resource: libc::__rlimit_resource_t) -> Option<Limit> {
        let mut r = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes into the rlimit we own.
        if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
            return None;
        }
        let f = |v: libc::rlim_t| (v != libc::RLIM_INFINITY).then_some(v);
        Some(Limit {
            soft: f(r.rlim_cur),
            hard: f(r.rlim_max),
        })
    }

    fn show(self, unit: &str) -> String {
        let f = |v: Option<u64>| v.map_or("unlimited".to_string(), |v| format!("{v}{unit}"));
        format!("{} (hard {})", f(self.soft), f(self.hard))
    }
}

/// A real-time setting the system does not permit; nothing else was changed after it.
#[derive(Debug)]
pub enum RealtimeError {
    /// `sched_setscheduler(SCHED_FIFO)` refused.
    Priority {
        priority: u8,
        source: io::Error,
        rtprio: Option<Limit>,
    },
    /// `mlockall` refused.
    LockMemory {
        source: io::Error,
        memlock: Option<Limit>,
        /// this process's mapped memory, KiB (VmSize)
        vm_kib: Option<u64>,
    },
    /// `mlockall` succeeded under a finite RLIMIT_MEMLOCK without CAP_IPC_LOCK: with
    /// MCL_FUTURE, any later allocation past the limit would fail (an abort), so the lock is
    /// undone and refused.
    LockMemoryLimited {
        memlock_kib: u64,
        locked_kib: Option<u64>,
    },
    /// The CPU is not one this process may run on.
    CpuNotAllowed { cpu: usize, allowed: String },
    /// `sched_setaffinity` refused.
    Cpu { cpu: usize, source: io::Error },
}

fn errno_name(e: &io::Error) -> &'static str {
    match e.raw_os_error() {
        Some(libc::EPERM) => "EPERM",
        Some(libc::EINVAL) => "EINVAL",
        Some(libc::ENOMEM) => "ENOMEM",
        Some(libc::EAGAIN) => "EAGAIN",
        Some(libc::ESRCH) => "ESRCH",
        _ => "errno",
    }
}

impl fmt::Display for RealtimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RealtimeError::Priority {
                priority,
                source,
                rtprio,
            } => write!(
                f,
                "--rt-priority {priority}: sched_setscheduler(SCHED_FIFO, {priority}) refused: \
                 {source} ({}); RLIMIT_RTPRIO is {}: raise it to at least {priority} \
                 (ulimit -r, systemd LimitRTPRIO=) or grant CAP_SYS_NICE, or run without \
                 --rt-priority",
                errno_name(source),
                rtprio.map_or("unknown".to_string(), |l| l.show("")),
            ),
            RealtimeError::LockMemory {
                source,
                memlock,
                vm_kib,
            } => write!(
                f,
                "--lock-memory: mlockall(MCL_CURRENT|MCL_FUTURE) refused: {source} ({}); \
                 RLIMIT_MEMLOCK is {}, this process maps {}: raise it (ulimit -l unlimited, \
                 systemd LimitMEMLOCK=infinity) or grant CAP_IPC_LOCK, or run without \
                 --lock-memory",
                errno_name(source),
                memlock.map_or("unknown".to_string(), |l| Limit {
                    soft: l.soft.map(|b| b / 1024),
                    hard: l.hard.map(|b| b / 1024),
                }
                .show(" KiB")),
                vm_kib.map_or("an unknown amount".to_string(), |k| format!("{k} KiB")),
            ),
            RealtimeError::LockMemoryLimited {
                memlock_kib,
                locked_kib,
            } => write!(
                f,
                "--lock-memory: RLIMIT_MEMLOCK is {memlock_kib} KiB and this process has no \
                 CAP_IPC_LOCK: with all future memory locked ({} locked now), an allocation \
                 past the limit would fail mid-run; raise it to unlimited (ulimit -l \
                 unlimited, systemd LimitMEMLOCK=infinity) or grant CAP_IPC_LOCK, or run \
                 without --lock-memory",
                locked_kib.map_or("an unknown amount".to_string(), |k| format!("{k} KiB")),
            ),
            RealtimeError::CpuNotAllowed { cpu, allowed } => write!(
                f,
                "--cpu {cpu}: CPU {cpu} is not online or not allowed for this process \
                 (allowed: {allowed})"
            ),
            RealtimeError::Cpu { cpu, source } => write!(
                f,
                "--cpu {cpu}: sched_setaffinity refused: {source} ({})",
                errno_name(source)
            ),
        }
    }
}

impl std::error::Error for RealtimeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RealtimeError::Priority { source, .. }
            | RealtimeError::LockMemory { source, .. }
            | RealtimeError::Cpu { source, .. } => Some(source),
            RealtimeError::CpuNotAllowed { .. } | RealtimeError::LockMemoryLimited { .. } => None,
        }
    }
}

/// The CPUs this process may run on (`sched_getaffinity`): online and in its cpuset.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity fills the one we own.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0
    {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: the index is below CPU_SETSIZE.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

/// `0-3,5` for the CPUs 0, 1, 2, 3 and 5 (the kernel's list format).
pub fn cpu_list(cpus: &[usize]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        out.push(if j == i {
            cpus[i].to_string()
        } else {
            format!("{}-{}", cpus[i], cpus[j])
        });
        i = j + 1;
    }
    if out.is_empty() {
        "none".to_string()
    } else {
        out.join(",")
    }
}

/// CAP_IPC_LOCK: locked memory beyond RLIMIT_MEMLOCK.
const CAP_IPC_LOCK: u32 = 14;

/// Whether this process has capability `cap` in its effective set (`CapEff`).
fn has_capability(cap: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| {
            let hex = t.lines().find_map(|l| l.strip_prefix("CapEff:"))?.trim();
            u64::from_str_radix(hex, 16).ok()
        })
        .is_some_and(|caps| caps >> cap & 1 == 1)
}

/// A `kB` field of `/proc/self/status` (`VmLck`, `VmSize`).
fn proc_status_kib(field: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

impl RealtimeSettings {
    /// Whether anything is asked.
    pub fn is_empty(&self) -> bool {
        *self == RealtimeSettings::default()
    }

    /// Applies the settings to this process: the CPU, then the memory lock, then the
    /// priority; the first one refused is the error (those before it stay applied, the
    /// process is expected to exit). Call it before opening anything, so a refusal ends the
    /// process before it took part in a run.
    pub fn apply(&self) -> Result<InEffect, RealtimeError> {
        if let Some(cpu) = self.cpu {
            let allowed = allowed_cpus();
            if !allowed.contains(&cpu) {
                return Err(RealtimeError::CpuNotAllowed {
                    cpu,
                    allowed: cpu_list(&allowed),
                });
            }
            // SAFETY: cpu_set_t is plain data; cpu < CPU_SETSIZE (it is in the allowed set).
            let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
            unsafe { libc::CPU_SET(cpu, &mut set) };
            let r =
                unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
            if r != 0 {
                return Err(RealtimeError::Cpu {
                    cpu,
                    source: io::Error::last_os_error(),
                });
            }
        }
        if self.lock_memory {
            // SAFETY: mlockall only changes how this process's pages are kept.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                return Err(RealtimeError::LockMemory {
                    source: io::Error::last_os_error(),
                    memlock: Limit::read(libc::RLIMIT_MEMLOCK),
                    vm_kib: proc_status_kib("VmSize"),
                });
            }
            let soft = Limit::read(libc::RLIMIT_MEMLOCK).and_then(|l| l.soft);
            if let (Some(limit), false) = (soft, has_capability(CAP_IPC_LOCK)) {
                let locked_kib = proc_status_kib("VmLck");
                // SAFETY: undoes the mlockall above.
                unsafe { libc::munlockall() };
                return Err(RealtimeError::LockMemoryLimited {
                    memlock_kib: limit / 1024,
                    locked_kib,
                });
            }
        }
        if let Some(priority) = self.priority {
            let param = libc::sched_param {
                sched_priority: i32::from(priority),
            };
            // SAFETY: the sched_param is ours; pid 0 is this process.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
                return Err(RealtimeError::Priority {
                    priority,
                    source: io::Error::last_os_error(),
                    rtprio: Limit::read(libc::RLIMIT_RTPRIO),
                });
            }
        }
        Ok(InEffect::read())
    }

    /// [`apply`](Self::apply) for a process's `main`: on success, one line naming what is
    /// in effect (read back from the kernel) when anything was asked; the error otherwise.
    pub fn apply_and_report(&self, process: &str) -> Result<(), RealtimeError> {
        let now = self.apply()?;
        if !self.is_empty() {
            eprintln!("{process}: realtime: {now}");
        }
        Ok(())
    }
}

/// The scheduling, memory locking and CPUs this process runs under, read from the kernel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InEffect {
    /// `SCHED_FIFO` priority, None under another policy.
    pub fifo_priority: Option<i32>,
    /// The scheduling policy (`sched_getscheduler`).
    pub policy: i32,
    /// Locked memory, KiB (`VmLck` of /proc/self/status).
    pub locked_kib: Option<u64>,
    /// The CPUs this process may run on.
    pub cpus: Vec<usize>,
}

impl InEffect {
    pub fn read() -> InEffect {
        // SAFETY: plain queries of this process.
        let policy = unsafe { libc::sched_getscheduler(0) };
        let mut param = libc::sched_param { sched_priority: 0 };
        let got = unsafe { libc::sched_getparam(0, &mut param) } == 0;
        InEffect {
            fifo_priority: (policy == libc::SCHED_FIFO && got).then_some(param.sched_priority),
            policy,
            locked_kib: proc_status_kib("VmLck"),
            cpus: allowed_cpus(),
        }
    }
}

impl fmt::Display for InEffect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.fifo_priority {
            Some(p) => write!(f, "SCHED_FIFO priority {p}")?,
            None if self.policy == libc::SCHED_OTHER => write!(f, "SCHED_OTHER")?,
            None => write!(f, "scheduling policy {}", self.policy)?,
        }
        match self.locked_kib {
            Some(k) => write!(f, ", {k} KiB locked")?,
            None => write!(f, ", locked memory unknown")?,
        }
        write!(f, ", CPUs {}", cpu_list(&self.cpus))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    #[command(version)]
    struct Cli {
        #[command(flatten)]
        rt: RealtimeArgs,
    }

    fn parse(args: &[&str]) -> Result<RealtimeArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("x").chain(args.iter().copied())).map(|c| c.rt)
    }

    #[test]
    fn the_options_parse_and_round_trip() {
        assert_eq!(parse(&[]).unwrap(), RealtimeArgs::default());
        assert!(parse(&[]).unwrap().settings().is_empty());
        let a = parse(&["--rt-priority", "80", "--lock-memory", "--cpu", "1"]).unwrap();
        assert_eq!(
            a.settings(),
            RealtimeSettings {
                priority: Some(80),
                lock_memory: true,
                cpu: Some(1)
            }
        );
        let again: Vec<String> = a.to_args();
        let again: Vec<&str> = again.iter().map(String::as_str).collect();
        assert_eq!(parse(&again).unwrap(), a);
        for bad in [
            &["--rt-priority", "0"][..],
            &["--rt-priority", "100"],
            &["--rt-priority=-1"],
            &["--cpu", "x"],
            &["--cpu=-1"],
        ] {
            let e = parse(bad).expect_err(&format!("{bad:?} accepted"));
            let option = bad[0].split('=').next().unwrap_or_default();
            assert!(e.to_string().contains(option), "{bad:?}: {e}");
        }
        let problems = crate::cli::vocabulary_problems(&<Cli as clap::CommandFactory>::command());
        assert!(problems.is_empty(), "{problems:#?}");
    }

    #[test]
    fn cpu_lists_are_written_as_the_kernel_does() {
        assert_eq!(cpu_list(&[0, 1, 2, 3, 5]), "0-3,5");
        assert_eq!(cpu_list(&[1]), "1");
        assert_eq!(cpu_list(&[0, 2, 4, 5]), "0,2,4-5");
        assert_eq!(cpu_list(&[]), "none");
    }

    /// Refused before anything changes: the process's affinity is what it was.
    #[test]
    fn a_cpu_that_is_not_online_is_refused_by_name() {
        let before = allowed_cpus();
        assert!(!before.is_empty());
        for cpu in [libc::CPU_SETSIZE as usize + 3, 4095] {
            let e = RealtimeSettings {
                cpu: Some(cpu),
                ..Default::default()
            }
            .apply()
            .expect_err("a CPU beyond every online one");
            let text = e.to_string();
            assert!(
                text.starts_with(&format!("--cpu {cpu}: CPU {cpu} is not online")),
                "{text}"
            );
            assert!(text.contains(&cpu_list(&before)), "{text}");
        }
        assert_eq!(allowed_cpus(), before);
    }

    #[test]
    fn asking_nothing_changes_nothing() {
        let before = InEffect::read();
        let after = RealtimeSettings::default().apply().unwrap();
        assert_eq!(
            (after.policy, after.fifo_priority, &after.cpus),
            (before.policy, before.fifo_priority, &before.cpus)
        );
    }

    #[test]
    fn refusals_name_the_option_errno_and_limit() {
        let e = RealtimeError::Priority {
            priority: 10,
            source: io::Error::from_raw_os_error(libc::EPERM),
            rtprio: Some(Limit {
                soft: Some(0),
                hard: Some(0),
            }),
        };
        let t = e.to_string();
        assert!(t.starts_with("--rt-priority 10: "), "{t}");
        assert!(
            t.contains("EPERM") && t.contains("RLIMIT_RTPRIO is 0 (hard 0)"),
            "{t}"
        );
        let e = RealtimeError::LockMemory {
            source: io::Error::from_raw_os_error(libc::ENOMEM),
            memlock: Some(Limit {
                soft: Some(65536),
                hard: None,
            }),
            vm_kib: Some(12345),
        };
        let t = e.to_string();
        assert!(t.starts_with("--lock-memory: "), "{t}");
        assert!(
            t.contains("ENOMEM")
                && t.contains("RLIMIT_MEMLOCK is 64 KiB (hard unlimited)")
                && t.contains("12345 KiB"),
            "{t}"
        );
    }
}
