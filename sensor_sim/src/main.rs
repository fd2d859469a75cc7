//! `sensor_sim simulate --scenario S.toml --output-dir DIR`: runs a scenario and writes
//! `samples.csv`, `truth.csv` and `model.toml`.

use clap::{Parser, Subcommand};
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
        #[arg(long)]
        scenario: PathBuf,
        #[arg(long)]
        output_dir: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Simulate {
            scenario,
            output_dir,
        } => {
            let run = Scenario::load(&scenario)
                .map_err(|e| e.to_string())
                .and_then(|s| simulate_to_dir(&s, &output_dir).map_err(|e| e.to_string()));
            match run {
                Ok(sum) => {
                    println!(
                        "{}: {} rows to t = {} s{} -> {}",
                        scenario.display(),
                        sum.rows,
                        sum.t_end,
                        sum.capture_time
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
    }
}
