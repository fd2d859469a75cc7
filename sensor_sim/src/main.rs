//! `sensor_sim simulate --scenario S.toml --output-dir DIR`: runs a scenario and writes
//! `samples.csv`, `truth.csv` and `model.toml`; `sensor_sim run` / `replay` publish a scenario
//! or a sample log on the sensor services.

use clap::{Args, Parser, Subcommand};
use sensor_sim::publisher::{Mode, PublishOptions};
use sensor_sim::schedule::OverrunPolicy;
use sensor_sim::spatial::{simulate_spatial_to_dir, SpatialScenario};
use sensor_sim::{simulate_to_dir, Scenario};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sensor_sim",
    version,
    about = "Free-floating space-robot simulator"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scenario and write samples.csv, truth.csv and model.toml.
    Simulate {
        /// scenario file (TOML, docs/SCENARIOS.md)
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// directory to write samples.csv, truth.csv and model.toml into (created if missing)
        #[arg(long, value_name = "DIR")]
        output_dir: PathBuf,
    },
    /// Write a scenario's prior model (what the estimator loads) and exit.
    Model {
        /// scenario file (TOML, docs/SCENARIOS.md)
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// model file to write (TOML, INTERFACE.md)
        #[arg(long, value_name = "FILE")]
        output: PathBuf,
    },
    /// Simulate a scenario (planar or spatial) live and publish it on the sensor services.
    Run {
        /// scenario file (TOML, docs/SCENARIOS.md)
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// write the scenario's prior model (what the estimator loads) here first
        #[arg(long, value_name = "FILE", alias = "model-out")]
        model_output: Option<PathBuf>,
        #[command(flatten)]
        live: LiveArgs,
    },
    /// Publish a recorded sample log (planar, or spatial: a `qw` column) on the sensor services.
    Replay {
        /// sample log to publish (CSV, INTERFACE.md; spatial logs as in its Extensions), one
        /// tick per row
        #[arg(long, value_name = "FILE")]
        input: PathBuf,
        /// start at this row (its tick number is its row index: a replay of the remainder of
        /// a run continues that run's tick sequence)
        #[arg(long, value_name = "TICK", default_value_t = 0)]
        from_tick: u64,
        #[command(flatten)]
        live: LiveArgs,
    },
}

#[derive(Args)]
struct LiveArgs {
    /// realtime: ticks on the wall clock; lockstep: as fast as possible, lossless
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    mode: Mode,
    /// realtime: ticks per second (default: the scenario's output_rate; for a replay, the
    /// rate of the log's t column)
    #[arg(long, value_name = "HZ", alias = "rate", value_parser = positive_hz)]
    rate_hz: Option<f64>,
    /// realtime: a tick published later than its due time + this (us) counts as an overrun
    #[arg(long, default_value_t = 1000)]
    overrun_tolerance_us: u64,
    /// realtime: catch-up publishes late ticks back to back (lossless); skip drops a tick whose
    /// slot has passed
    #[arg(long, value_enum, default_value_t = OverrunPolicy::CatchUp)]
    overrun_policy: OverrunPolicy,
    /// lockstep: also wait for the ground monitor's acknowledgements
    #[arg(long)]
    ack_monitor: bool,
    /// write every published sample to this sample log (CSV, INTERFACE.md)
    #[arg(long, value_name = "FILE", alias = "samples-out")]
    samples_output: Option<PathBuf>,
    /// seconds to wait for the estimator (and monitor) to come up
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
    /// TEST ONLY, fault injection: poison one value of one sensor message in every N-th tick
    /// (NaN, inf, -inf, out of range; see sensor_sim::faults)
    #[arg(long, value_name = "TICKS", alias = "inject-nan-every")]
    poison_every: Option<u64>,
    /// TEST ONLY, fault injection: every M-th tick, send a duplicate resolver message and the
    /// previous tick's tachometer message again (out of order)
    #[arg(long, value_name = "TICKS")]
    repeat_every: Option<u64>,
}

/// Whether a scenario file says `kind = "spatial"` (unreadable files go the planar way, whose
/// loader reports the error).
fn is_spatial(path: &std::path::Path) -> bool {
    std::fs::read_to_string(path).is_ok_and(|t| {
        shared_types::spatial::model_kind(&t) == Ok(shared_types::spatial::ModelKind::Spatial)
    })
}

/// `--rate-hz`: a positive finite number.
fn positive_hz(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e6 => Ok(v),
        _ => Err(format!("{text:?} is not a rate in (0, 1e6] Hz")),
    }
}

impl LiveArgs {
    /// The options, publishing at `rate_hz` in realtime.
    fn options(self, rate_hz: f64) -> PublishOptions {
        PublishOptions {
            ipc: self.ipc.settings(),
            mode: self.mode,
            rate_hz,
            overrun_tolerance: std::time::Duration::from_micros(self.overrun_tolerance_us),
            overrun_policy: self.overrun_policy,
            ack_monitor: self.ack_monitor,
            samples_out: self.samples_output,
            startup_timeout: std::time::Duration::from_secs_f64(
                self.startup_timeout_s.clamp(0.0, 1e9),
            ),
            faults: sensor_sim::faults::FaultPlan {
                poison_every: self.poison_every,
                repeat_every: self.repeat_every,
            },
        }
    }
}

fn live(
    result: Result<sensor_sim::publisher::PublishSummary, sensor_sim::live::LiveError>,
) -> ExitCode {
    match result {
        Ok(s) => {
            eprintln!(
                "sensor_sim: published {} ticks in {:.3} s ({:.0} ticks/s), schedule: {} overruns, \
                 {} skipped, latest {:.1} us (tick {}){}",
                s.ticks,
                s.wall.as_secs_f64(),
                s.ticks as f64 / s.wall.as_secs_f64().max(1e-9),
                s.schedule.overruns,
                s.schedule.skipped,
                s.schedule.max_late_ns as f64 / 1e3,
                s.schedule.max_late_index,
                if s.monitor_dropped {
                    " (monitor dropped from the ack set)"
                } else {
                    ""
                }
            );
            ExitCode::SUCCESS
        }
        Err(sensor_sim::live::LiveError::Publish(
            sensor_sim::publisher::PublishError::Terminated,
        )) => {
            // a requested stop (Ctrl-C, SIGTERM from the launcher or systemd) is a clean exit
            eprintln!("sensor_sim: interrupted by signal; stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("sensor_sim: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Signal handlers and the real-time settings, before anything is opened.
/// An error line and the failure exit code.
fn failure(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("sensor_sim: error: {e}");
    ExitCode::FAILURE
}

fn start_live(rt: &robot_ipc::RealtimeArgs) -> bool {
    robot_ipc::init_logging();
    if let Err(e) = robot_ipc::signals::install() {
        eprintln!("sensor_sim: error: cannot install signal handlers: {e}");
        return false;
    }
    if let Err(e) = rt.settings().apply_and_report("sensor_sim") {
        eprintln!("sensor_sim: error: {e}");
        return false;
    }
    true
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scenario,
            model_output,
            live: args,
        } => {
            if !start_live(&args.rt) {
                return ExitCode::FAILURE;
            }
            let model_output = model_output.as_deref();
            let published = if is_spatial(&scenario) {
                SpatialScenario::load(&scenario).map(|s| {
                    let rate = args.rate_hz.unwrap_or(s.output_rate);
                    sensor_sim::live::run_spatial_scenario(&s, args.options(rate), model_output)
                })
            } else {
                Scenario::load(&scenario).map(|s| {
                    let rate = args.rate_hz.unwrap_or(s.output_rate);
                    sensor_sim::live::run_scenario(&s, args.options(rate), model_output)
                })
            };
            match published {
                Ok(published) => live(published),
                Err(e) => failure(e),
            }
        }
        Command::Replay {
            input,
            from_tick,
            live: args,
        } => {
            if !start_live(&args.rt) {
                return ExitCode::FAILURE;
            }
            let rate = match args.rate_hz {
                Some(r) => r,
                None => match sensor_sim::live::log_rate_hz(&input) {
                    Ok(r) => r,
                    Err(e) => {
                        eprintln!("sensor_sim: error: {e}");
                        return ExitCode::FAILURE;
                    }
                },
            };
            live(sensor_sim::live::replay_log(
                &input,
                from_tick,
                args.options(rate),
            ))
        }
        Command::Model { scenario, output } => {
            let prior_model = if is_spatial(&scenario) {
                SpatialScenario::load(&scenario).map(|s| s.prior_model.to_toml())
            } else {
                Scenario::load(&scenario).map(|s| s.prior_model().to_toml())
            };
            let written = prior_model.map_err(|e| e.to_string()).and_then(|toml| {
                std::fs::write(&output, toml)
                    .map_err(|e| format!("model file {}: cannot write: {e}", output.display()))
            });
            match written {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => failure(e),
            }
        }
        Command::Simulate {
            scenario,
            output_dir,
        } if is_spatial(&scenario) => {
            let run = SpatialScenario::load(&scenario)
                .map_err(|e| e.to_string())
                .and_then(|s| simulate_spatial_to_dir(&s, &output_dir))
                .map(|sum| (sum.rows, sum.t_end, sum.capture_time));
            report_simulation(&scenario, &output_dir, run)
        }
        Command::Simulate {
            scenario,
            output_dir,
        } => {
            let run = Scenario::load(&scenario)
                .map_err(|e| e.to_string())
                .and_then(|s| simulate_to_dir(&s, &output_dir).map_err(|e| e.to_string()))
                .map(|sum| (sum.rows, sum.t_end, sum.capture_time));
            report_simulation(&scenario, &output_dir, run)
        }
    }
}

/// `simulate`'s one line on success (rows, end time, capture instant), or its error.
fn report_simulation(
    scenario: &std::path::Path,
    output_dir: &std::path::Path,
    run: Result<(u64, f64, Option<f64>), String>,
) -> ExitCode {
    match run {
        Ok((rows, t_end, capture_time)) => {
            println!(
                "{}: {rows} rows to t = {t_end} s{} -> {}",
                scenario.display(),
                capture_time
                    .map(|t| format!(", capture at t = {t} s"))
                    .unwrap_or_default(),
                output_dir.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("sensor_sim: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::{CommandFactory, Parser};

    #[test]
    fn the_command_line_follows_the_vocabulary() {
        robot_ipc::cli::assert_follows_vocabulary(super::Cli::command());
    }

    #[test]
    fn old_spellings_are_still_accepted() {
        let old = super::Cli::try_parse_from([
            "sensor_sim",
            "run",
            "--scenario",
            "s.toml",
            "--model-out",
            "m.toml",
            "--rate",
            "50",
            "--samples-out",
            "x.csv",
            "--startup-timeout",
            "2",
        ]);
        let new = super::Cli::try_parse_from([
            "sensor_sim",
            "run",
            "--scenario",
            "s.toml",
            "--model-output",
            "m.toml",
            "--rate-hz",
            "50",
            "--samples-output",
            "x.csv",
            "--startup-timeout-s",
            "2",
        ]);
        let show = |c: super::Cli| match c.command {
            super::Command::Run {
                model_output, live, ..
            } => {
                format!(
                    "{model_output:?} {:?} {:?} {}",
                    live.rate_hz, live.samples_output, live.startup_timeout_s
                )
            }
            _ => unreachable!(),
        };
        assert_eq!(show(old.unwrap()), show(new.unwrap()));
        let bad =
            super::Cli::try_parse_from(["sensor_sim", "run", "--scenario", "s", "--rate-hz", "0"]);
        assert!(bad.is_err());
    }
}
