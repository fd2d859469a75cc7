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
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        output: PathBuf,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Offline {
            model,
            input,
            output,
        } => match estimator::offline::run(&model, &input, &output) {
            Ok(summary) => {
                eprintln!(
                    "estimator: {} samples, {} parameters -> {}",
                    summary.samples,
                    summary.names.len(),
                    output.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("estimator: error: {e}");
                ExitCode::FAILURE
            }
        },
    }
}
