//! The Cramer-Rao bound of the output-error model (NOISE.md section 1; INTERFACE.md
//! `estimator crb`): Fisher information `F = sum_k S_k' R^-1 S_k` of the samples up to `t` for the
//! unknowns `(x_s, theta_u)` (start state of the phase unknown, estimated jointly), accumulated
//! in square-root form (`sqrt_info`); the 1-sigma bound of each parameter is its marginal
//! `sqrt((F^-1)_jj)`. The sensitivities are those of the model's parameter values, linearised
//! at each sample's measured state (on noise-free data: the true trajectory).
//!
//! The noise is `[estimator.noise]` with each level at least the output-error model's
//! integration error (`noise_floor`): a channel declared exact does not make the bound zero.
//!
//! Also the per-sample (equation-error) information: each sample on its own, its state a
//! nuisance of that sample only (what any acceleration-regressor method can extract at best).
//!
//! Phases as the estimator's (`phases`): from the capture on, the post-capture unknowns at the
//! model's post-capture values, from the first captured sample with a new unknown start state.

use crate::barycentric;
use crate::dynamics::DynamicsError;
use crate::noise_floor;
use crate::output_error::{measured_state, OutputModel, Pass};
use crate::parameterisation::SlotMatrix;
use crate::sqrt_info::{SqrtInfo, SqrtInfoN};
use shared_types::{ModelFile, ParamId, Sample, MAX_PARAMS};

/// Failure of [`bound`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrbError {
    #[error("the model has no [estimator.noise]: the bound needs the sensor noise")]
    NoNoise,
    #[error("no samples")]
    Empty,
    #[error("--every = {0}: must be a positive number of seconds")]
    Every(f64),
    #[error("sample {index} (t = {t} s): {source}")]
    Dynamics {
        index: usize,
        t: f64,
        source: DynamicsError,
    },
    #[error(
        "sample {index} (t = {t} s): the gripper closed but the model has no \
         [estimator.post_capture] section"
    )]
    CaptureWithoutPostCapture { index: usize, t: f64 },
}

/// One row of the bound: at `t`, per reported parameter (estimates.csv order), the 1-sigma
/// bound in parameter units (0 for a parameter held known in the phase; infinite while the
/// samples so far cannot determine it).
#[derive(Debug, Clone, PartialEq)]
pub struct CrbRow {
    pub t: f64,
    /// output error, start state unknown
    pub output_error: Vec<f64>,
    /// per-sample (equation-error) information only
    pub equation_error: Vec<f64>,
}

/// The bound as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub struct CrbTable {
    /// reported parameters (`body.param`), the estimates.csv header after `t`
    pub names: Vec<String>,
    pub rows: Vec<CrbRow>,
    /// declared noise levels raised to the model's integration error (`noise_floor`)
    pub floored: Vec<noise_floor::Floored>,
}

/// One phase's accumulation.
struct PhaseInfo {
    model: OutputModel,
    theta: [f64; MAX_PARAMS],
    pass: Pass,
    /// per-sample information of the parameters (p unknowns)
    equation: SqrtInfo,
    local: SqrtInfo,
}

impl PhaseInfo {
    fn new(model: OutputModel, theta: [f64; MAX_PARAMS], first: &Sample) -> PhaseInfo {
        let mut pass = Pass::new();
        pass.begin(&model, &measured_state(first));
        let p = model.p();
        PhaseInfo {
            model,
            theta,
            pass,
            equation: SqrtInfo::new(p),
            local: SqrtInfo::new(0),
        }
    }

    /// Sample `k` of the phase's `samples`.
    fn take(&mut self, samples: &[Sample], k: usize) -> Result<(), DynamicsError> {
        self.pass.x = measured_state(&samples[k]);
        self.pass
            .take(&mut self.model, &self.theta, samples, k, true)?;
        // the per-sample information: rows of this sample alone over (x_k, theta_u), the
        // state marginalised; the A, B of the pass's output Jacobian are those at x_k
        let m = &self.model;
        add_sample_information(
            &mut self.local,
            &mut self.equation,
            SampleRows {
                n_eq: m.n_dof(),
                nx: m.nx(),
                p: m.p(),
                sd: m.noise().ddq,
            },
            |i, j| m.a[(i, j)] * m.x_scale(j),
            |i, j| m.b[(i, j)],
        );
        Ok(())
    }

    /// Bounds of the reported parameters (parameter units: mass, izz about the CoM, CoM): the
    /// covariance of the parameter coordinates (`parameterisation`) mapped to theta by the
    /// chart and on by the gradient of the reported value (`barycentric`), first-order.
    fn write(&self, reported: &[usize], oe: &mut [f64], ee: &mut [f64]) {
        let m = &self.model;
        let nx = m.nx();
        let (mut cov_z, mut jacobian) = (SlotMatrix::zeros(), SlotMatrix::zeros());
        let (mut cov_oe, mut cov_ee) = (SlotMatrix::zeros(), SlotMatrix::zeros());
        let oe_ok = self.pass.info.trailing_covariance(nx, &mut cov_z);
        m.chart()
            .covariance(&self.theta, &cov_z, &mut jacobian, &mut cov_oe);
        let ee_ok = self.equation.trailing_covariance(0, &mut cov_z);
        m.chart()
            .covariance(&self.theta, &cov_z, &mut jacobian, &mut cov_ee);
        let slot = |c: usize| m.unknown().iter().position(|&u| u == c);
        for (i, &c) in reported.iter().enumerate() {
            if slot(c).is_none() {
                oe[i] = 0.0;
                ee[i] = 0.0;
                continue;
            }
            let id = ParamId::from_index(c);
            let g = barycentric::reported_gradient(&self.theta, id);
            let slots = barycentric::columns(id.body).map(slot);
            let mapped = |cov: &SlotMatrix| {
                let mut v = 0.0;
                for a in 0..4 {
                    for b in 0..4 {
                        if let (Some(sa), Some(sb)) = (slots[a], slots[b]) {
                            v += g[a] * g[b] * cov[(sa, sb)];
                        }
                    }
                }
                v.max(0.0).sqrt()
            };
            oe[i] = if oe_ok {
                mapped(&cov_oe)
            } else {
                f64::INFINITY
            };
            ee[i] = if ee_ok {
                mapped(&cov_ee)
            } else {
                f64::INFINITY
            };
        }
    }
}

/// The bound along `samples` for the parameter values and noise of `model`: rows every
/// `every` s after the first sample and at the last sample.
pub fn bound(model: &ModelFile, samples: &[Sample], every: f64) -> Result<CrbTable, CrbError> {
    // a channel declared (nearly) exact counts at the model's integration error
    let declared = model.estimator.noise.ok_or(CrbError::NoNoise)?;
    let noise = noise_floor::floored(&declared);
    if !(every.is_finite() && every > 0.0) {
        return Err(CrbError::Every(every));
    }
    let first = samples.first().ok_or(CrbError::Empty)?;
    let cfg = &model.estimator;
    let reported: Vec<usize> = cfg.reported_params().iter().map(|id| id.index()).collect();
    let names = cfg
        .reported_params()
        .iter()
        .map(|id| model.robot.param_name(*id).to_string())
        .collect();
    let mut theta = [0.0; MAX_PARAMS];
    model.robot.theta(&mut theta);
    let mut geometry = model.robot.geometry();
    let unknown: Vec<usize> = cfg.estimate.iter().map(|id| id.index()).collect();
    let om = OutputModel::new(&geometry, &unknown, &noise, cfg.force_hold_s);
    let mut phase = PhaseInfo::new(om, theta, first);
    let mut captured = false;
    let mut phase_start = 0;
    let mut rows = Vec::new();
    let mut next_row = first.t + every;
    let n_rep = reported.len();
    for (k, s) in samples.iter().enumerate() {
        if s.gripper && !captured {
            let pc = cfg
                .post_capture
                .as_ref()
                .ok_or(CrbError::CaptureWithoutPostCapture { index: k, t: s.t })?;
            for &(body, com) in &pc.com {
                geometry.com[body] = com;
            }
            for &(id, v) in &pc.initial {
                theta[id.index()] = v;
            }
            let unknown: Vec<usize> = pc.estimate.iter().map(|id| id.index()).collect();
            let om = OutputModel::new(&geometry, &unknown, &noise, cfg.force_hold_s);
            phase = PhaseInfo::new(om, theta, s);
            captured = true;
            phase_start = k;
        }
        // the phase's samples: the pre-capture motion ends at the capture
        let end = if captured {
            samples.len()
        } else {
            samples
                .iter()
                .position(|s| s.gripper)
                .unwrap_or(samples.len())
        };
        phase
            .take(&samples[phase_start..end], k - phase_start)
            .map_err(|source| CrbError::Dynamics {
                index: k,
                t: s.t,
                source,
            })?;
        let last = k + 1 == samples.len();
        if s.t >= next_row - 1e-9 || last {
            let mut row = CrbRow {
                t: s.t,
                output_error: vec![0.0; n_rep],
                equation_error: vec![0.0; n_rep],
            };
            phase.write(&reported, &mut row.output_error, &mut row.equation_error);
            rows.push(row);
            while next_row <= s.t + 1e-9 {
                next_row += every;
            }
        }
    }
    Ok(CrbTable {
        names,
        rows,
        floored: noise_floor::raised(&declared),
    })
}

/// The shape of one sample's equation-error rows: `n_eq` accelerations of 1-sigma `sd` over
/// `nx` state and `p` parameter columns.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SampleRows {
    pub n_eq: usize,
    pub nx: usize,
    pub p: usize,
    pub sd: f64,
}

/// The per-sample (equation-error) information of one sample, added to `equation`: the
/// sample's own state measurement (unit weight in its noise units) and its accelerations'
/// rows `[a(i, .) / sd, b(i, .) / sd]` over (x_k, theta_u) in `local`, the state then
/// marginalised (the trailing rows of `local`). `a` is the output Jacobian's state block in the
/// state's noise units, `b` its parameter block.
pub(crate) fn add_sample_information<const Z: usize>(
    local: &mut SqrtInfoN<Z>,
    equation: &mut SqrtInfoN<Z>,
    shape: SampleRows,
    a: impl Fn(usize, usize) -> f64,
    b: impl Fn(usize, usize) -> f64,
) {
    let SampleRows { n_eq, nx, p, sd } = shape;
    let nz = nx + p;
    local.reset(nz);
    let mut row = [0.0; Z];
    for i in 0..nx {
        row[..nz].fill(0.0);
        row[i] = 1.0; // x in units of its noise: its own measurement has unit weight
        local.add_row(&row, 0.0);
    }
    for i in 0..n_eq {
        for j in 0..nx {
            row[j] = a(i, j) / sd;
        }
        for j in 0..p {
            row[nx + j] = b(i, j) / sd;
        }
        local.add_row(&row, 0.0);
    }
    let mut trailing = [0.0; Z];
    for i in nx..nz {
        let d = local.trailing_row(nx, i, &mut trailing);
        equation.add_row(&trailing, d);
    }
}
