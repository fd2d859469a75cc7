//! `ipc_probe`: the floor under the system's latencies, one raw iceoryx2 publish -> receive hop
//! between two processes, as an HdrHistogram.
//!
//! The same path as a sensor message to the estimator: the actuator payload, a
//! [`robot_ipc::Sender`] (pub-sub with the `MsgHeader` user header + notifier) with
//! [`robot_ipc::Qos::SENSOR`], received by a [`robot_ipc::Receiver`] woken through the
//! [`robot_ipc::FixedWaitSet`] (`poll(2)` on the listener), latency = receive time - the
//! header's `sent_ns` (CLOCK_MONOTONIC). The publisher is a second process (this binary
//! re-executed with `--publish`) paced by `clock_nanosleep` at `--period-us`.
//!
//!     ipc_probe [--count N] [--period-us P] [--warmup W] [--label TEXT] [--iox-config FILE]
//!               [--rt-priority N] [--lock-memory] [--cpu N] [--publisher-cpu N]
//!
//! The real-time options ([`robot_ipc::realtime`]) apply to both processes (the publisher
//! inherits the receiver's CPU unless `--publisher-cpu` gives it its own), so the floor is
//! measured under the settings of the run it is compared with.
//! Prints `latency.tsv` rows (`hop, count, p50_ns, p99_ns, p999_ns, max_ns`) to stdout and a
//! readable line plus the lost count to stderr. The first `--warmup` messages (default 10:
//! the first receive maps the publisher's data segment) are not recorded.

use hdrhistogram::Histogram;
use robot_ipc::{
    create_node, Clock, FixedWaitSet, IpcSettings, MonotonicClock, Qos, Receiver, Sender,
    WaitOutcome, Wake,
};
use shared_types::messages::{robot_kind, Actuator, ProcessKind, SensorFrame, WIRE_MAX_LINKS};
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

const SERVICE: &str = "space_robot/probe/actuator";

/// `ipc_probe` options.
#[derive(clap::Parser)]
#[command(
    name = "ipc_probe",
    version,
    about = "Latency of one raw iceoryx2 publish -> receive hop between two processes"
)]
struct Args {
    /// internal: be the publishing child
    #[arg(long, hide = true)]
    publish: bool,
    /// messages to send
    #[arg(long, value_name = "MESSAGES", default_value_t = 2000)]
    count: u64,
    /// send period, us
    #[arg(long, default_value_t = 10_000)]
    period_us: u64,
    /// first messages not recorded (the first receive maps the publisher's data segment)
    #[arg(long, value_name = "MESSAGES", default_value_t = 10)]
    warmup: u64,
    /// hop name in the output row (default: "raw hop, P us period")
    #[arg(long, value_name = "TEXT")]
    label: Option<String>,
    #[command(flatten)]
    ipc: robot_ipc::IpcArgs,
    #[command(flatten)]
    rt: robot_ipc::RealtimeArgs,
    /// pin the publishing process to this CPU (default: the receiver's CPUs)
    #[arg(long, value_name = "CPU")]
    publisher_cpu: Option<usize>,
}

fn payload() -> Actuator {
    let mut m = SensorFrame::zeroed(4, robot_kind::PLANAR).actuator;
    m.joint_torque = [0.5; WIRE_MAX_LINKS];
    m
}

/// The child: waits for the subscriber, then sends `count` messages on a `period` schedule.
fn publish(a: &Args, settings: &IpcSettings) -> Result<(), String> {
    let node = create_node(
        &settings.config().map_err(|e| e.to_string())?,
        ProcessKind::SensorSim,
    )
    .map_err(|e| e.to_string())?;
    let tx = Sender::new(&node, SERVICE, Qos::SENSOR, ProcessKind::SensorSim)
        .map_err(|e| e.to_string())?;
    let until = Instant::now() + Duration::from_secs(10);
    while tx.subscribers() == 0 {
        if Instant::now() >= until {
            return Err("no subscriber within 10 s".into());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    tx.update_connections().map_err(|e| e.to_string())?;
    let clock = MonotonicClock;
    let period = a.period_us * 1_000;
    let start = clock.now_ns() + 1_000_000;
    let p = payload();
    for k in 0..a.count {
        if clock.sleep_until(start + k * period) == Wake::Interrupted {
            return Err("interrupted".into());
        }
        tx.send(k, k as f64 * period as f64 * 1e-9, &p)
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The parent: subscribes, starts the publisher, records every hop.
fn measure(a: &Args, settings: &IpcSettings) -> Result<(), String> {
    let node = create_node(
        &settings.config().map_err(|e| e.to_string())?,
        ProcessKind::Estimator,
    )
    .map_err(|e| e.to_string())?;
    let rx = Receiver::<Actuator>::new(&node, SERVICE, Qos::SENSOR).map_err(|e| e.to_string())?;
    let mut ws = FixedWaitSet::<1>::new();
    ws.attach(&rx, None).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut cmd = Command::new(exe);
    cmd.args(["--publish", "--iox-prefix", &settings.prefix])
        .args(["--count", &a.count.to_string()])
        .args(["--period-us", &a.period_us.to_string()])
        .args(
            robot_ipc::RealtimeArgs {
                cpu: a.publisher_cpu.or(a.rt.cpu),
                ..a.rt.clone()
            }
            .to_args(),
        );
    if let Some(c) = &settings.config_file {
        cmd.arg("--iox-config").arg(c);
    }
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("cannot start the publisher: {e}"))?;
    let mut h = Histogram::<u64>::new(3).expect("3 significant figures is valid");
    let (mut received, mut last) = (0u64, None::<u64>);
    let mut exited_at: Option<Instant> = None;
    let clock = MonotonicClock;
    loop {
        let outcome = ws
            .wait(Some(Duration::from_millis(100)), |_| {})
            .map_err(|e| e.to_string())?;
        if outcome == WaitOutcome::TerminationRequested {
            let _ = child.kill();
            return Err("interrupted".into());
        }
        rx.drain_events().map_err(|e| e.to_string())?;
        while let Some((hd, _)) = rx.receive().map_err(|e| e.to_string())? {
            let now = clock.now_ns();
            received += 1;
            last = Some(hd.tick);
            if hd.tick >= a.warmup {
                let _ = h.record(now.saturating_sub(hd.sent_ns).max(1));
            }
        }
        if last == Some(a.count.saturating_sub(1)) {
            break;
        }
        if exited_at.is_none() {
            if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
                if !status.success() {
                    return Err(format!("publisher failed: {status}"));
                }
                exited_at = Some(Instant::now());
            }
        } else if exited_at.is_some_and(|t| t.elapsed() > Duration::from_secs(1)) {
            break; // the last messages were lost: count them
        }
    }
    let status = child.wait().map_err(|e| e.to_string())?;
    if !status.success() {
        return Err(format!("publisher failed: {status}"));
    }
    let label = a
        .label
        .clone()
        .unwrap_or_else(|| format!("raw hop, {} us period", a.period_us));
    println!("hop\tcount\tp50_ns\tp99_ns\tp999_ns\tmax_ns");
    println!(
        "{label}\t{}\t{}\t{}\t{}\t{}",
        h.len(),
        h.value_at_quantile(0.5),
        h.value_at_quantile(0.99),
        h.value_at_quantile(0.999),
        h.max()
    );
    eprintln!(
        "ipc_probe: {label}: sent {}, received {received}, lost {}, recorded {} (warm-up {}): \
         p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us",
        a.count,
        a.count - received,
        h.len(),
        a.warmup.min(received),
        h.value_at_quantile(0.5) as f64 / 1e3,
        h.value_at_quantile(0.99) as f64 / 1e3,
        h.value_at_quantile(0.999) as f64 / 1e3,
        h.max() as f64 / 1e3,
    );
    Ok(())
}

fn main() -> ExitCode {
    let a = <Args as clap::Parser>::parse();
    robot_ipc::init_logging();
    if let Err(e) = robot_ipc::signals::install() {
        eprintln!("ipc_probe: cannot install signal handlers: {e}");
        return ExitCode::FAILURE;
    }
    let role = if a.publish {
        "ipc_probe (publisher)"
    } else {
        "ipc_probe"
    };
    if let Err(e) = a.rt.settings().apply_and_report(role) {
        eprintln!("{role}: error: {e}");
        return ExitCode::FAILURE;
    }
    let prefix = a
        .ipc
        .iox_prefix
        .clone()
        .unwrap_or_else(|| format!("probe{}_", std::process::id()));
    let settings = IpcSettings::resolve(Some(prefix), a.ipc.iox_config.clone());
    let r = if a.publish {
        publish(&a, &settings)
    } else {
        measure(&a, &settings)
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ipc_probe: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_follows_the_vocabulary() {
        robot_ipc::cli::assert_follows_vocabulary(super::Args::command());
    }
}
