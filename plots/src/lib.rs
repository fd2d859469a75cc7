//! Figures of estimator runs and of campaign tables, as PNG and SVG.
//!
//! - [`load`]: a run directory of `deploy/run`, a run record, or offline files
//!   (estimates.csv, sigmas.csv, truth.csv, crb.csv, the sample log) as [`run::RunData`].
//! - [`run`]: per parameter the estimate over time against the truth with the estimator's
//!   +-1 sigma band, and the error on a log axis against its sigma and the Cramer-Rao bound,
//!   with the capture instant marked.
//! - [`table`]: campaign / sweep tables (CSV, columns by name): error and bound against time
//!   or a swept value per method, and 2-D sweeps as colour maps.
//! - [`figure`]: the drawing model and its rendering (plotters, bitmap and SVG backends, the
//!   embedded DejaVu Sans font of [`font`]: no system library is needed).
//!
//! [`plot_run`] is what `deploy/run` calls at the end of every run, and `plot run` on the
//! command line.

pub mod figure;
pub mod font;
pub mod load;
pub mod run;
pub mod table;

pub use figure::{render, DrawError, Figure, Format};
pub use load::{load_files, load_run, LoadError, OfflineFiles};
pub use run::{run_figures, RunData};

use std::path::{Path, PathBuf};

/// Figures could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error(transparent)]
    Load(#[from] LoadError),
    #[error(transparent)]
    Draw(#[from] DrawError),
}

/// Draws every figure of `run` into `out_dir` as `<prefix><stem>.<ext>`; returns the files.
pub fn write_run_figures(
    run: &RunData,
    out_dir: &Path,
    prefix: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, DrawError> {
    let mut written = Vec::new();
    for (stem, fig) in run_figures(run) {
        written.extend(render(
            &fig,
            &out_dir.join(format!("{prefix}{stem}")),
            formats,
        )?);
    }
    Ok(written)
}

/// Reads a run directory or run record and draws its figures into `out_dir` (default: the run
/// directory itself, or the record's directory) as `figure_estimates.png`, ... .
pub fn plot_run(
    path: &Path,
    out_dir: Option<&Path>,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    let run = load_run(path)?;
    let default_dir = if path.is_dir() {
        path.to_path_buf()
    } else {
        path.parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
    };
    let dir = out_dir.map_or(default_dir, Path::to_path_buf);
    Ok(write_run_figures(&run, &dir, "figure_", formats)?)
}
