//! `campaign`: Monte-Carlo campaigns of the estimator over sensor-noise seeds.

use campaign::{BoundSource, CampaignConfig, Method};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    version,
    about = "Monte-Carlo campaigns: a scenario over N sensor-noise seeds for each estimation \
             method; error statistics against the Cramer-Rao bound and the sigma consistency"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario over N noise seeds for each method; write campaign.csv and campaign.md.
    Run(RunArgs),
}

#[derive(clap::Args)]
struct RunArgs {
    /// scenario file (TOML, docs/SCENARIOS.md); its [noise] is drawn again for every seed
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
    /// number of draws: seeds FIRST..FIRST+N-1 (the scenario's own seed is not used)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    seeds: u64,
    /// first seed
    #[arg(long, value_name = "FIRST", default_value_t = 1)]
    first_seed: u64,
    /// comma-separated methods: rls (the paper's), rls+prefilter, rls+noise (noise-weighted,
    /// [estimator.noise]), trajectory
    #[arg(long, value_name = "LIST", default_value = "rls,rls+prefilter,rls+noise", value_parser = parse_methods)]
    methods: Methods,
    /// comma-separated evaluation times (s); each is the sample nearest to it
    #[arg(long, value_name = "T1,T2,..", value_parser = parse_times)]
    times: Times,
    /// output directory (created if absent; these files in it are replaced): campaign.csv,
    /// campaign.md, and truth_model.toml, truth_samples.csv (the inputs of `estimator crb`)
    #[arg(long, value_name = "DIR", alias = "out")]
    output_dir: PathBuf,
    /// threads (default: every core)
    #[arg(long, value_name = "J")]
    jobs: Option<usize>,
    /// the Cramer-Rao bound: a crb.csv (INTERFACE.md) for the scenario's true robot and noise,
    /// e.g. `estimator crb --model DIR/truth_model.toml --input DIR/truth_samples.csv` of an
    /// earlier campaign run, with rows at every --times
    #[arg(long, value_name = "CRB_CSV", conflicts_with = "compute_bound")]
    bound: Option<PathBuf>,
    /// compute the bound in-process (needs estimator_core's crb)
    #[arg(long)]
    compute_bound: bool,
    /// forgetting factor lambda for every method (default: the scenario's)
    #[arg(long, value_name = "LAMBDA")]
    forgetting: Option<f64>,
    /// rls+prefilter's cut-off, Hz (default: the scenario's [estimator.prefilter], else 0.5)
    #[arg(long, value_name = "HZ")]
    prefilter_hz: Option<f64>,
    /// also the time to PCT % of the true value after the capture (t = 0 without one), per
    /// parameter of the last phase: the bound's (its 2 sigma below PCT %; with --compute-bound
    /// at every sample) and each method's (the first time after which the error stays below
    /// PCT %, median and worst over the draws); every draw then runs to the end of the
    /// scenario; written to settle.csv and campaign.md
    #[arg(long, value_name = "PCT")]
    settle_pct: Option<f64>,
    /// no progress lines on stderr
    #[arg(long)]
    quiet: bool,
}

#[derive(Clone)]
struct Methods(Vec<Method>);

fn parse_methods(s: &str) -> Result<Methods, String> {
    Method::parse_list(s)
        .map(Methods)
        .map_err(|e| e.to_string())
}

#[derive(Clone)]
struct Times(Vec<f64>);

fn parse_times(s: &str) -> Result<Times, String> {
    s.split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("\"{p}\" is not a number of seconds"))
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Times)
}

fn main() -> ExitCode {
    let Command::Run(a) = Cli::parse().command;
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let Some(last) = a.first_seed.checked_add(a.seeds - 1) else {
        eprintln!(
            "campaign: --first-seed {} --seeds {}: beyond the largest seed",
            a.first_seed, a.seeds
        );
        return ExitCode::from(2);
    };
    let cfg = CampaignConfig {
        scenario: a.scenario,
        seeds: (a.first_seed..=last).collect(),
        methods: a.methods.0,
        times: a.times.0,
        out: a.output_dir,
        jobs,
        bound: match (a.bound, a.compute_bound) {
            (Some(p), _) => BoundSource::File(p),
            (None, true) => BoundSource::Compute,
            (None, false) => BoundSource::None,
        },
        forgetting: a.forgetting,
        prefilter_hz: a.prefilter_hz,
        settle_pct: a.settle_pct,
        progress: !a.quiet,
    };
    match campaign::run(&cfg) {
        Ok(res) => {
            eprintln!(
                "campaign {}: {} draws x {} methods, {} rows; wrote {}",
                res.scenario,
                res.seeds.len(),
                res.methods.len(),
                res.rows.len(),
                cfg.out.join("campaign.csv").display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("campaign: {e}");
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
    fn out_is_accepted_for_output_dir() {
        let cli = super::Cli::try_parse_from([
            "campaign",
            "run",
            "--scenario",
            "s.toml",
            "--seeds",
            "3",
            "--times",
            "1,2",
            "--out",
            "d",
        ])
        .unwrap();
        let super::Command::Run(a) = cli.command;
        assert_eq!(a.output_dir, std::path::PathBuf::from("d"));
    }
}
