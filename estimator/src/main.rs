//! `estimator`: the inertia-parameter estimator process.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    version,
    about = "Onboard inertia-parameter estimator for a free-floating space robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Estimate from a recorded sample log (INTERFACE.md) and write the estimates CSV.
    Offline {
        /// model file (TOML, INTERFACE.md): the robot and what to estimate
        #[arg(long, value_name = "FILE")]
        model: PathBuf,
        /// sample log to estimate from (CSV, INTERFACE.md)
        #[arg(long, value_name = "FILE")]
        input: PathBuf,
        /// estimates CSV to write, one row per sample
        #[arg(long, value_name = "FILE")]
        output: PathBuf,
        /// also write the estimator's own 1-sigma uncertainty of every estimate: same header
        /// and rows as --output, 0 for a parameter held known at that row
        #[arg(long, value_name = "SIGMAS_CSV")]
        sigmas: Option<PathBuf>,
    },
    /// Write the Cramer-Rao bound of a sample log (INTERFACE.md): per parameter estimated in
    /// the phase in force, the 1-sigma lower bound on any unbiased estimate from the samples
    /// so far, the initial state unknown, at the model's parameter values and noise
    Crb {
        /// model file (TOML, INTERFACE.md) with [estimator.noise]: the parameter values at
        /// which the bound is taken (the truth, for a simulated log) and the sensor noise
        #[arg(long, value_name = "FILE")]
        model: PathBuf,
        /// sample log (CSV, INTERFACE.md; a spatial model reads the spatial log)
        #[arg(long, value_name = "FILE")]
        input: PathBuf,
        /// bound CSV to write: the header of estimates.csv, 0 for a parameter held known
        #[arg(long, value_name = "FILE")]
        output: PathBuf,
        /// seconds between rows (and a row at the last sample)
        #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
        every: f64,
        /// also write the bound from the per-sample (equation-error) information only, in
        /// the same form: the best any acceleration-regressor method such as RLS can do
        #[arg(long, value_name = "FILE")]
        equation_error: Option<PathBuf>,
    },
    /// Run as the flight process: subscribe to the sensor services, publish estimates (a
    /// planar or a spatial model, INTERFACE.md; spatial: RLS with the capture phases, sigmas
    /// from the RLS or the noise, checkpoints as planar).
    Run(RunArgs),
    /// Spatial models: print the parameter combinations no motion identifies (three per
    /// revolute joint) and whether each phase's unknowns are identifiable.
    Identifiability {
        /// spatial model file (TOML, INTERFACE.md Extensions, kind = "spatial")
        #[arg(long, value_name = "FILE")]
        model: PathBuf,
    },
}

/// Deadline accounting (realtime): see `estimator::runtime::timing`.
#[derive(clap::Args)]
struct TimingArgs {
    /// a tick processed (receive of its last message to estimate published) in longer than
    /// this (us) is a budget miss
    #[arg(long, default_value_t = 1000)]
    budget_us: u64,
    /// the sensor period (us), 1e6 / the sensors' rate in Hz (the launcher passes the
    /// scenario's or the replayed log's): a message older than period + tolerance when
    /// received, or a tick completed after the next tick's due time + tolerance, is late
    #[arg(long, default_value_t = 10_000)]
    period_us: u64,
    /// tolerance on the lateness limits (us)
    #[arg(long, default_value_t = 1000)]
    late_tolerance_us: u64,
    /// realtime: poll without sleeping from this long (us) before the next tick is due (the
    /// last tick's send time + --period-us) until it arrives, or as long after (a busy CPU
    /// in exchange for no wake-up from idle); 0: always sleep
    #[arg(long, default_value_t = 0)]
    spin_us: u64,
}

/// `estimator run` options.
#[derive(clap::Args)]
struct RunArgs {
    /// model file (TOML, INTERFACE.md): the robot and what to estimate
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    #[command(flatten)]
    ipc: robot_ipc::IpcArgs,
    /// a sensor silent this long (ms) is reported in the status
    #[arg(long, default_value_t = 500)]
    sensor_deadline_ms: u64,
    /// a sensor message sent longer ago than this (ms) is stale and refused
    #[arg(long, default_value_t = 5000)]
    max_message_age_ms: u64,
    /// checkpoint file: written atomically every --checkpoint-every ticks; when it exists
    /// at start, the estimator resumes from it (after a restart)
    #[arg(long, value_name = "FILE")]
    checkpoint: Option<PathBuf>,
    /// processed ticks between checkpoints (the launcher's default too)
    #[arg(
        long,
        value_name = "TICKS",
        default_value_t = 50,
        requires = "checkpoint"
    )]
    checkpoint_every: u64,
    #[command(flatten)]
    timing: TimingArgs,
    #[command(flatten)]
    rt: robot_ipc::RealtimeArgs,
}

fn run(a: RunArgs, spatial: bool) -> ExitCode {
    use estimator::runtime::{CheckpointOptions, ReliabilityOptions, RunOptions, Runtime};
    let RunArgs {
        model,
        ipc,
        sensor_deadline_ms,
        max_message_age_ms,
        checkpoint,
        checkpoint_every,
        timing,
        rt,
    } = a;
    robot_ipc::init_logging();
    if let Err(e) = robot_ipc::signals::install() {
        eprintln!("estimator: error: cannot install signal handlers: {e}");
        return ExitCode::FAILURE;
    }
    // before the model and the ports: a refusal ends the process before it joins the run
    if let Err(e) = rt.settings().apply_and_report("estimator") {
        eprintln!("estimator: error: {e}");
        return ExitCode::FAILURE;
    }
    let opts = RunOptions {
        model,
        ipc: ipc.settings(),
        sensor_deadline: std::time::Duration::from_millis(sensor_deadline_ms.max(1)),
        status_every: 100,
        reliability: ReliabilityOptions {
            max_message_age: std::time::Duration::from_millis(max_message_age_ms.max(1)),
            checkpoint: checkpoint.map(|path| CheckpointOptions {
                path,
                every: checkpoint_every.max(1),
            }),
        },
    };
    let spin_us = timing.spin_us;
    let timing = estimator::runtime::timing::TimingConfig {
        budget: std::time::Duration::from_micros(timing.budget_us),
        period: std::time::Duration::from_micros(timing.period_us.max(1)),
        late_tolerance: std::time::Duration::from_micros(timing.late_tolerance_us),
    };
    let spin = std::time::Duration::from_micros(spin_us);
    if spatial {
        match Runtime::new_spatial(opts) {
            Ok(r) => drive(r.with_timing(timing).with_spin(spin), timing.period),
            Err(e) => {
                eprintln!("estimator: error: {e}");
                ExitCode::FAILURE
            }
        }
    } else {
        match Runtime::new(opts) {
            Ok(r) => drive(r.with_timing(timing).with_spin(spin), timing.period),
            Err(e) => {
                eprintln!("estimator: error: {e}");
                ExitCode::FAILURE
            }
        }
    }
}

/// Runs the flight loop of a built runtime (planar or spatial core) and reports its end.
fn drive<C: estimator::runtime::FlightCore>(
    mut runtime: estimator::runtime::Runtime<C>,
    period: std::time::Duration,
) -> ExitCode {
    let period_us = period.as_micros();
    eprintln!(
        "estimator: running, estimating {} parameters of \"{}\", sensor period {} us",
        runtime.info().n_params,
        runtime.info().model_name.as_str(),
        period_us
    );
    if let Some(r) = runtime.resumed() {
        eprintln!(
            "estimator: resumed from checkpoint at tick {} (t = {} s); next tick {}",
            r.tick,
            r.t,
            r.tick + 1
        );
    }
    let result = runtime.run(|_| {});
    let refusals = runtime.first_refusals();
    for why in refusals.iter() {
        eprintln!("estimator: {why}");
    }
    if refusals.more > 0 {
        eprintln!(
            "estimator: {} further refusals, only counted (status)",
            refusals.more
        );
    }
    match result {
        Ok(s) => {
            if let Some(why) = &s.checkpoint_failure {
                eprintln!("estimator: first checkpoint failure: {why}");
            }
            let c = s.counters;
            eprintln!(
                "estimator: {} ticks processed, {} incomplete, {} duplicates, {} gaps, {} invalid, \
                 {} rejected, {} deadline misses, {} out of order, {} stale, {} layout mismatch, \
                 {} non-physical, {} not excited, {} covariance resets, {} beyond the horizon, \
                 {} gripper glitches, {} checkpoints ({} failed, {} skipped: writer busy, {} set aside: \
                 defective); {} budget \
                 misses, {} late ticks ({} late arrivals, {} late completions), longest tick {:.1} us{}",
                c.complete,
                c.incomplete,
                c.duplicates,
                c.gaps,
                c.invalid,
                s.rejected,
                s.deadline_misses,
                c.out_of_order,
                c.stale,
                c.layout_mismatch,
                s.non_physical,
                s.not_excited,
                s.covariance_resets,
                c.beyond_horizon,
                s.gripper_glitches,
                s.checkpoints.written,
                s.checkpoints.failures,
                s.checkpoints.skipped,
                s.checkpoints_set_aside,
                s.timing.budget_misses,
                s.timing.late_ticks,
                s.timing.late_arrivals,
                s.timing.late_completions,
                s.timing.max_processing_ns as f64 / 1e3,
                if s.terminated { " (terminated by signal)" } else { "" }
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("estimator: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Identifiability { model } => identifiability(&model),
        Command::Run(args) => {
            let spatial = is_spatial(&args.model);
            run(args, spatial)
        }
        Command::Crb {
            model,
            input,
            output,
            every,
            equation_error,
        } => {
            let files = estimator_core::crb_run::CrbRun {
                model: &model,
                input: &input,
                output: &output,
                equation_error: equation_error.as_deref(),
                every,
            };
            let result = if is_spatial(&model) {
                estimator_core::spatial::crb::run(&files)
            } else {
                files.run()
            };
            match result {
                Ok(table) => {
                    for f in &table.floored {
                        eprintln!("estimator: warning: {f}");
                    }
                    eprintln!(
                        "estimator: bound of {} parameters at {} instants -> {}",
                        table.names.len(),
                        table.rows.len(),
                        output.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("estimator: error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Offline {
            model,
            input,
            output,
            sigmas,
        } if is_spatial(&model) => {
            match estimator_core::spatial::offline::run_spatial(
                &model,
                &input,
                &output,
                sigmas.as_deref(),
            ) {
                Ok(summary) => {
                    eprintln!(
                        "estimator: {} spatial samples, {} parameters -> {}{}{}",
                        summary.samples,
                        summary.names.len(),
                        output.display(),
                        sigmas
                            .as_ref()
                            .map_or(String::new(), |s| format!(", sigmas -> {}", s.display())),
                        summary
                            .capture_time
                            .map_or(String::new(), |t| format!(", capture at t = {t} s"))
                    );
                    for w in &summary.warnings {
                        eprintln!("estimator: warning: {w}");
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("estimator: error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Offline {
            model,
            input,
            output,
            sigmas,
        } => match (estimator_core::offline::OfflineRun {
            model: &model,
            input: &input,
            output: &output,
            sigmas: sigmas.as_deref(),
        })
        .run()
        {
            Ok(summary) => {
                eprintln!(
                    "estimator: {} samples, {} parameters -> {}{}",
                    summary.samples,
                    summary.names.len(),
                    output.display(),
                    sigmas.map_or(String::new(), |s| format!(", sigmas -> {}", s.display()))
                );
                for w in &summary.warnings {
                    eprintln!("estimator: warning: {w}");
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("estimator: error: {e}");
                ExitCode::FAILURE
            }
        },
    }
}

/// `estimator identifiability`: the chain's null directions joint by joint, then the check of
/// each phase's unknowns (what `estimator offline` would refuse).
fn identifiability(path: &std::path::Path) -> ExitCode {
    use estimator_core::spatial::identifiability::{
        analyse_chain, describe_chain_direction, regroupings,
    };
    let model = match shared_types::spatial::SpatialModelFile::load(path) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("estimator: error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let robot = &model.robot;
    let report = analyse_chain(robot);
    println!(
        "{}: {} parameters, rank {} over random motion; unidentifiable directions:",
        path.display(),
        robot.n_params(),
        report.rank
    );
    for (k, dirs) in report.per_joint.iter().enumerate() {
        println!(
            "  joint {} ({} - {}): {} direction(s)",
            k + 1,
            robot.bodies[k].name,
            robot.bodies[k + 1].name,
            dirs.len()
        );
        // the numerical null space (dirs) is spanned by the analytic regroupings
        // (estimator_core/tests/spatial_estimation.rs), which read better
        for (what, d) in regroupings(robot, k + 1) {
            println!("    {what}: {}", describe_chain_direction(robot, &d));
        }
    }
    match estimator_core::spatial::SpatialEstimator::new(&model) {
        Ok(_) => {
            println!("every phase's unknowns are identifiable");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("estimator: error: model file {}: {e}", path.display());
            ExitCode::FAILURE
        }
    }
}

/// Whether a model file says `kind = "spatial"` (an unreadable file goes the planar way,
/// whose loader reports the error).
fn is_spatial(path: &std::path::Path) -> bool {
    std::fs::read_to_string(path).is_ok_and(|t| {
        shared_types::spatial::model_kind(&t) == Ok(shared_types::spatial::ModelKind::Spatial)
    })
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_follows_the_vocabulary() {
        robot_ipc::cli::assert_follows_vocabulary(super::Cli::command());
    }
}
