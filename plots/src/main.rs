//! `plot`: figures of a run, of offline files, or of a campaign / sweep table, as PNG and SVG.
//!
//!     plot run RUN_DIR_OR_RECORD [--out-dir DIR] [--format png|svg|both]
//!     plot offline --estimates E.csv [--sigmas S.csv] [--truth T.csv] [--crb C.csv]
//!                  [--samples samples.csv] [--name NAME] --out-dir DIR [--format ...]
//!     plot table TABLE.csv --output FIG [--x t] [--y rms_error ...] [--bound bound]
//!                  [--group method] [--facet parameter] [--filter COL=VALUE ...] [--last t]
//!                  [--log-x] [--linear-y] [--title T] [--y-unit U]
//!     plot map TABLE.csv --output FIG --x com_x --y com_y --value base_mass_error_pct
//!                  [--facet parameter] [--marker X,Y] [--filter COL=VALUE ...] [--last t]

use clap::{Args, Parser, Subcommand, ValueEnum};
use plots::load::CsvTable;
use plots::table::{map_figure, stem, table_figure, MapSpec, TableSpec};
use plots::{load_files, plot_run, render, write_run_figures, Format, OfflineFiles};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "plot",
    about = "Figures (PNG, SVG) of estimator runs and campaign tables"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum FormatArg {
    Png,
    Svg,
    Both,
}

impl FormatArg {
    fn formats(self) -> Vec<Format> {
        match self {
            FormatArg::Png => vec![Format::Png],
            FormatArg::Svg => vec![Format::Svg],
            FormatArg::Both => Format::BOTH.to_vec(),
        }
    }
}

#[derive(Args, Debug)]
struct Common {
    /// image formats to write
    #[arg(long, value_enum, default_value_t = FormatArg::Both)]
    format: FormatArg,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// a deploy/run run directory (its run_record.postcard, else estimates.csv and the files
    /// beside it; a crb.csv there adds the bound) or a run record file
    Run {
        path: PathBuf,
        /// where the figures go (default: the run directory)
        #[arg(long)]
        out_dir: Option<PathBuf>,
        #[command(flatten)]
        common: Common,
    },
    /// estimates.csv of `estimator offline` with the optional files of the same run
    Offline {
        #[arg(long)]
        estimates: PathBuf,
        /// the estimator's 1-sigma (`estimator offline --sigmas`)
        #[arg(long)]
        sigmas: Option<PathBuf>,
        /// the truth (sensor_sim's truth.csv)
        #[arg(long)]
        truth: Option<PathBuf>,
        /// the Cramer-Rao bound (`estimator crb`)
        #[arg(long)]
        crb: Option<PathBuf>,
        /// the sample log: the capture is the first row with gripper = 1
        #[arg(long)]
        samples: Option<PathBuf>,
        /// the run's name in the titles (default: the estimates file's directory name)
        #[arg(long)]
        name: Option<String>,
        #[arg(long)]
        out_dir: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// lines of a campaign / sweep table: y columns (and the bound) against x, one colour per
    /// group, one panel per facet
    Table {
        table: PathBuf,
        /// output file; its .png / .svg extension is replaced per format
        #[arg(long)]
        output: PathBuf,
        /// x column
        #[arg(long, default_value = "t")]
        x: String,
        /// y column(s)
        #[arg(long, num_args = 1.., default_value = "rms_error")]
        y: Vec<String>,
        /// bound column, dashed (default: `bound` if the table has one)
        #[arg(long)]
        bound: Option<String>,
        /// no bound line even if the table has a `bound` column
        #[arg(long, conflicts_with = "bound")]
        no_bound: bool,
        /// one line per value of this column (default: `method` if present)
        #[arg(long)]
        group: Option<String>,
        /// one panel per value of this column (default: `parameter` if present)
        #[arg(long)]
        facet: Option<String>,
        #[command(flatten)]
        select: Select,
        #[arg(long)]
        log_x: bool,
        /// linear y axis (default: log)
        #[arg(long)]
        linear_y: bool,
        /// unit of the y columns (default: from the column or the panel's parameter)
        #[arg(long)]
        y_unit: Option<String>,
        #[arg(long)]
        title: Option<String>,
        #[command(flatten)]
        common: Common,
    },
    /// a value over two swept columns as a colour map, one map per facet
    Map {
        table: PathBuf,
        #[arg(long)]
        output: PathBuf,
        #[arg(long)]
        x: String,
        #[arg(long)]
        y: String,
        #[arg(long)]
        value: String,
        /// one map per value of this column (default: `parameter` if present)
        #[arg(long)]
        facet: Option<String>,
        /// a point to mark, X,Y (e.g. the true CoM)
        #[arg(long, value_parser = parse_point)]
        marker: Option<(f64, f64)>,
        #[arg(long, default_value = "true value")]
        marker_label: String,
        #[command(flatten)]
        select: Select,
        #[arg(long)]
        title: Option<String>,
        #[command(flatten)]
        common: Common,
    },
}

#[derive(Args, Debug)]
struct Select {
    /// keep only rows with COLUMN=VALUE (repeatable)
    #[arg(long, value_parser = parse_filter)]
    filter: Vec<(String, String)>,
    /// keep per line and x only the rows with the largest value of this column (e.g. t)
    #[arg(long)]
    last: Option<String>,
}

fn parse_filter(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(c, v)| (c.trim().to_string(), v.trim().to_string()))
        .filter(|(c, _)| !c.is_empty())
        .ok_or_else(|| format!("\"{s}\": expected COLUMN=VALUE"))
}

fn parse_point(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("\"{s}\": expected X,Y"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("\"{v}\" is not a number"))
    };
    Ok((num(a)?, num(b)?))
}

fn run(cli: Cli) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    Ok(match cli.command {
        Command::Run {
            path,
            out_dir,
            common,
        } => plot_run(&path, out_dir.as_deref(), &common.format.formats())?,
        Command::Offline {
            estimates,
            sigmas,
            truth,
            crb,
            samples,
            name,
            out_dir,
            common,
        } => {
            let run = load_files(&OfflineFiles {
                estimates,
                sigmas,
                truth,
                crb,
                samples,
                name,
            })?;
            write_run_figures(&run, &out_dir, "figure_", &common.format.formats())?
        }
        Command::Table {
            table,
            output,
            x,
            y,
            bound,
            no_bound,
            group,
            facet,
            select,
            log_x,
            linear_y,
            y_unit,
            title,
            common,
        } => {
            let t = CsvTable::load(&table)?;
            let defaults = TableSpec::campaign_defaults(&t);
            let spec = TableSpec {
                x,
                y,
                bound: if no_bound {
                    None
                } else {
                    bound.or(defaults.bound)
                },
                group: group.or(defaults.group),
                facet: facet.or(defaults.facet),
                filters: select.filter,
                last_of: select.last,
                log_x,
                log_y: !linear_y,
                title,
                y_unit,
            };
            let fig = table_figure(&t, &spec)?;
            render(&fig, &stem(&output), &common.format.formats())?
        }
        Command::Map {
            table,
            output,
            x,
            y,
            value,
            facet,
            marker,
            marker_label,
            select,
            title,
            common,
        } => {
            let t = CsvTable::load(&table)?;
            let facet = facet.or_else(|| t.find("parameter").map(|_| "parameter".to_string()));
            let spec = MapSpec {
                x,
                y,
                value,
                facet,
                filters: select.filter,
                last_of: select.last,
                marker,
                marker_label,
                title,
            };
            let fig = map_figure(&t, &spec)?;
            render(&fig, &stem(&output), &common.format.formats())?
        }
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(files) => {
            for f in files {
                println!("{}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("plot: error: {e}");
            ExitCode::FAILURE
        }
    }
}
