//! `estimator offline`: a sample log in, an estimates CSV out (INTERFACE.md), and with
//! `--sigmas` the estimator's own 1-sigma of every estimate, through the same core the running
//! process uses. A run that succeeds but whose estimates should not be trusted says so:
//! [`OfflineSummary::warnings`].

use crate::phases::{Estimator, EstimatorError, Phase, StepError};
use shared_types::{EstimatesCsvWriter, ModelError, ModelFile, SampleLogError, SampleLogReader};
use std::fmt;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A parameter whose variance the prior accounted for at least this share of throughout a phase
/// (`identifiability::prior_share`) was not excited: the data carried less information on it
/// than the prior.
pub const EXCITATION_SHARE: f64 = crate::identifiability::NOT_EXCITED_SHARE;

/// Non-physical estimates are worth a warning when they are in the last row, or in more than
/// this share of the rows (a transient of the first step or two, from the wide prior, is not).
pub const NON_PHYSICAL_SHARE: f64 = 0.01;

/// Failure of an offline run; names the file, line and field.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("model file {path}: {source}")]
    Estimator {
        path: PathBuf,
        source: EstimatorError,
    },
    #[error(transparent)]
    SampleLog(#[from] SampleLogError),
    #[error("sample log {path}: line {line}: {source}")]
    Sample {
        path: PathBuf,
        line: usize,
        source: StepError,
    },
    #[error("sample log {path}: no samples after the header")]
    Empty { path: PathBuf },
    #[error("estimates file {path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Something about a successful run that makes its estimates doubtful.
#[derive(Debug, Clone, PartialEq)]
pub enum OfflineWarning {
    /// Rows whose current unknowns include a mass or izz <= 0 (or NaN): at the last row, or
    /// in more than [`NON_PHYSICAL_SHARE`] of the rows.
    NonPhysical {
        rows: usize,
        samples: usize,
        first_t: f64,
        /// the parameters still non-physical at the last row, with their values
        at_end: Vec<(String, f64)>,
    },
    /// `[estimator.post_capture]` is configured but the log has no `gripper` column: the
    /// capture cannot be seen, every row was estimated pre-capture.
    NoGripperColumn,
    /// Runs of the gripper bit shorter than `gripper_debounce_samples` before the capture:
    /// ignored (no capture), but the log's gripper signal is suspect.
    GripperGlitches { count: u64, debounce: u32 },
    /// `method = "trajectory"`: a declared noise level below the output-error model's
    /// integration error, raised to it (`noise_floor`).
    NoiseFloored(crate::noise_floor::Floored),
    /// In `phase`, the prior's share of these parameters' variance
    /// (`Estimator::prior_share`) never fell below [`EXCITATION_SHARE`].
    NotExcited {
        phase: Phase,
        params: Vec<String>,
        /// every unknown of the phase
        all: bool,
    },
}

impl fmt::Display for OfflineWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OfflineWarning::NonPhysical {
                rows,
                samples,
                first_t,
                at_end,
            } => {
                write!(
                    f,
                    "non-physical estimates (a mass or izz <= 0) in {rows} of {samples} rows, \
                     the first at t = {first_t} s"
                )?;
                if at_end.is_empty() {
                    write!(f, "; none at the last row")
                } else {
                    let list: Vec<String> =
                        at_end.iter().map(|(n, v)| format!("{n} = {v}")).collect();
                    write!(f, "; at the last row: {}", list.join(", "))
                }
            }
            OfflineWarning::NoGripperColumn => write!(
                f,
                "the model has an [estimator.post_capture] section but the sample log has no \
                 `gripper` column: a capture cannot be seen, every row was estimated pre-capture"
            ),
            OfflineWarning::GripperGlitches { count, debounce } => write!(
                f,
                "the gripper bit was set for fewer than gripper_debounce_samples = {debounce} \
                 samples in a row {count} time(s) before the capture: ignored as glitches"
            ),
            OfflineWarning::NoiseFloored(floored) => write!(f, "{floored}"),
            OfflineWarning::NotExcited { phase, params, all } => {
                if *all {
                    write!(f, "no excitation at all in the {phase} phase: ")?;
                } else {
                    write!(f, "poor excitation in the {phase} phase: ")?;
                }
                write!(
                    f,
                    "the prior's share of the variance of {} never fell below \
                     {EXCITATION_SHARE} (the data carried less information than the prior, \
                     forgotten like them): {} the prior guess",
                    params.join(", "),
                    if params.len() == 1 {
                        "its estimate is close to"
                    } else {
                        "their estimates are close to"
                    }
                )
            }
        }
    }
}

/// What an offline run did.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineSummary {
    pub samples: usize,
    pub capture_time: Option<f64>,
    pub names: Vec<String>,
    pub final_estimates: Vec<f64>,
    pub final_sigmas: Vec<f64>,
    pub warnings: Vec<OfflineWarning>,
}

/// The files of one offline run.
#[derive(Debug, Clone, Copy)]
pub struct OfflineRun<'a> {
    pub model: &'a Path,
    pub input: &'a Path,
    pub output: &'a Path,
    /// `--sigmas`: the estimator's own 1-sigma of every estimate, same header and rows as
    /// `output` (0 for a parameter held known at that row)
    pub sigmas: Option<&'a Path>,
}

/// Estimates every sample of `input` with the model at `model`, writing `output`.
pub fn run(model: &Path, input: &Path, output: &Path) -> Result<OfflineSummary, OfflineError> {
    OfflineRun {
        model,
        input,
        output,
        sigmas: None,
    }
    .run()
}

struct CsvOut {
    path: PathBuf,
    writer: EstimatesCsvWriter<BufWriter<std::fs::File>>,
}

impl CsvOut {
    fn create(path: &Path, names: &[String]) -> Result<CsvOut, OfflineError> {
        let err = |source| OfflineError::Write {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(err)?;
        let writer = EstimatesCsvWriter::new(BufWriter::new(file), names).map_err(err)?;
        Ok(CsvOut {
            path: path.to_path_buf(),
            writer,
        })
    }

    fn write(&mut self, t: f64, values: &[f64]) -> Result<(), OfflineError> {
        self.writer
            .write(t, values)
            .map_err(|source| OfflineError::Write {
                path: self.path.clone(),
                source,
            })
    }

    fn finish(self) -> Result<(), OfflineError> {
        let path = self.path;
        self.writer
            .finish()
            .and_then(|mut w| w.flush())
            .map_err(|source| OfflineError::Write { path, source })
    }
}

impl OfflineRun<'_> {
    pub fn run(&self) -> Result<OfflineSummary, OfflineError> {
        let model_file = ModelFile::load(self.model)?;
        let mut estimator =
            Estimator::new(&model_file).map_err(|source| OfflineError::Estimator {
                path: self.model.to_path_buf(),
                source,
            })?;
        let reader = SampleLogReader::open(self.input, model_file.robot.n_links())?;
        let names: Vec<String> = estimator
            .reported_params()
            .iter()
            .map(|id| model_file.robot.param_name(*id).to_string())
            .collect();
        let mut estimates = CsvOut::create(self.output, &names)?;
        let mut sigmas = self
            .sigmas
            .map(|path| CsvOut::create(path, &names))
            .transpose()?;
        let summary = estimate_log(
            &mut estimator,
            &model_file,
            reader,
            self.input,
            |t, values, sigma| {
                estimates.write(t, values)?;
                match &mut sigmas {
                    Some(s) => s.write(t, sigma),
                    None => Ok(()),
                }
            },
        )?;
        estimates.finish()?;
        if let Some(s) = sigmas {
            s.finish()?;
        }
        Ok(summary)
    }
}

/// Runs the estimator over a log, handing `(t, estimates, sigmas)` after every sample to
/// `emit`, and collects the summary and its warnings.
pub fn estimate_log<R: std::io::BufRead>(
    estimator: &mut Estimator,
    model: &ModelFile,
    mut reader: SampleLogReader<R>,
    input: &Path,
    mut emit: impl FnMut(f64, &[f64], &[f64]) -> Result<(), OfflineError>,
) -> Result<OfflineSummary, OfflineError> {
    let names: Vec<String> = estimator
        .reported_params()
        .iter()
        .map(|id| model.robot.param_name(*id).to_string())
        .collect();
    let mut excitation = Excitation::new(names.len());
    let (mut samples, mut non_physical_rows, mut first_non_physical) = (0, 0, None);
    let mut capture_time = None;
    while let Some(sample) = reader.next() {
        let sample = sample?;
        let report = estimator
            .step(&sample)
            .map_err(|source| OfflineError::Sample {
                path: input.to_path_buf(),
                line: reader.line(),
                source,
            })?;
        if report.captured_now {
            capture_time = Some(sample.t);
            excitation.end_phase(Phase::PreCapture, &names);
        }
        excitation.take(estimator);
        if report.non_physical > 0 {
            non_physical_rows += 1;
            first_non_physical.get_or_insert(sample.t);
        }
        emit(sample.t, estimator.estimates(), estimator.sigmas())?;
        samples += 1;
    }
    if samples == 0 {
        return Err(OfflineError::Empty {
            path: input.to_path_buf(),
        });
    }
    debug_assert!(capture_time.is_none() || estimator.phase() == Phase::PostCapture);
    let mut warnings = Vec::new();
    let many = non_physical_rows as f64 > NON_PHYSICAL_SHARE * samples as f64;
    if let Some(first_t) = first_non_physical.filter(|_| many || estimator.non_physical() > 0) {
        let unknown = estimator.unknown();
        let at_end = estimator
            .reported_params()
            .iter()
            .zip(estimator.estimates())
            .zip(&names)
            .filter(|((id, v), _)| {
                // a CoM coordinate may be any sign; mass and izz must be positive
                unknown.contains(&id.index()) && !id.param.is_com() && (v.is_nan() || **v <= 0.0)
            })
            .map(|((_, v), n)| (n.clone(), *v))
            .collect();
        warnings.push(OfflineWarning::NonPhysical {
            rows: non_physical_rows,
            samples,
            first_t,
            at_end,
        });
    }
    if let (Some(noise), true) = (&model.estimator.noise, estimator.trajectory().is_some()) {
        warnings.extend(
            crate::noise_floor::raised(noise)
                .into_iter()
                .map(OfflineWarning::NoiseFloored),
        );
    }
    if model.estimator.post_capture.is_some() && !reader.has_gripper() {
        warnings.push(OfflineWarning::NoGripperColumn);
    }
    if estimator.gripper_glitches() > 0 {
        warnings.push(OfflineWarning::GripperGlitches {
            count: estimator.gripper_glitches(),
            debounce: model.estimator.gripper_debounce_samples,
        });
    }
    excitation.end_phase(estimator.phase(), &names);
    warnings.extend(excitation.warnings);
    Ok(OfflineSummary {
        samples,
        capture_time,
        names,
        final_estimates: estimator.estimates().to_vec(),
        final_sigmas: estimator.sigmas().to_vec(),
        warnings,
    })
}

/// Per phase, which parameters were estimated and which of them the data ever informed more
/// than the prior (`Estimator::prior_dominated_mask` clear at some sample).
struct Excitation {
    estimated: Vec<bool>,
    informed: Vec<bool>,
    warnings: Vec<OfflineWarning>,
}

impl Excitation {
    fn new(n: usize) -> Self {
        Excitation {
            estimated: vec![false; n],
            informed: vec![false; n],
            warnings: Vec::new(),
        }
    }

    fn take(&mut self, estimator: &Estimator) {
        let dominated = estimator.prior_dominated_mask();
        for i in 0..self.estimated.len() {
            if estimator.is_estimated(i) {
                self.estimated[i] = true;
                self.informed[i] |= i >= 64 || dominated >> i & 1 == 0;
            }
        }
    }

    fn end_phase(&mut self, phase: Phase, names: &[String]) {
        let estimated = self.estimated.iter().filter(|&&e| e).count();
        let params: Vec<String> = (0..names.len())
            .filter(|&i| self.estimated[i] && !self.informed[i])
            .map(|i| names[i].clone())
            .collect();
        if !params.is_empty() {
            self.warnings.push(OfflineWarning::NotExcited {
                phase,
                all: params.len() == estimated,
                params,
            });
        }
        self.estimated.fill(false);
        self.informed.fill(false);
    }
}
