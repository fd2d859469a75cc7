//! The Cramer-Rao bound of a spatial robot's output-error model (`estimator crb` on a
//! `kind = "spatial"` model; NOISE.md section 1, INTERFACE.md): as the planar [`crate::crb`],
//! the Fisher information `F = sum_k S_k' R^-1 S_k` of the samples up to `t` for the unknowns
//! `(x_s, theta_u)` (the phase's start state unknown, estimated jointly) in square-root form,
//! the 1-sigma bound of each reported parameter its marginal `sqrt((F^-1)_jj)`; the
//! sensitivities those of the model's parameter values ([`super::output_error`]), linearised at
//! each sample's measured state. Also the per-sample (equation-error) information: each sample
//! on its own, its state a nuisance of that sample only. Output in the planar
//! [`crate::crb::CrbTable`] form.
//!
//! Phases as the spatial estimator's: from the first sample with the gripper closed, the
//! post-capture unknowns at the model's post-capture values, with a new unknown start state.

use super::kinematics::SpatialGeometry;
use super::output_error::{measured_state, SpatialOutputModel, SpatialPass, SpatialSqrtInfo};
use crate::crb::{add_sample_information, CrbError, CrbRow, CrbTable, SampleRows};
use crate::crb_run::CrbRunError;
use shared_types::spatial::{
    SpatialModelFile, SpatialParamId, SpatialSample, SpatialSampleLogReader, SPATIAL_MAX_PARAMS,
};

/// One phase's accumulation.
struct PhaseInfo {
    model: SpatialOutputModel,
    reported: Vec<f64>,
    pass: SpatialPass,
    /// per-sample information of the parameters
    equation: SpatialSqrtInfo,
    local: SpatialSqrtInfo,
}

impl PhaseInfo {
    fn new(model: SpatialOutputModel, reported: Vec<f64>, first: &SpatialSample) -> PhaseInfo {
        let mut pass = SpatialPass::new(&model);
        pass.begin(&model, &measured_state(first));
        let p = model.p();
        PhaseInfo {
            model,
            reported,
            pass,
            equation: SpatialSqrtInfo::new(p),
            local: SpatialSqrtInfo::new(0),
        }
    }

    /// Sample `k` of the phase's `samples`.
    fn take(
        &mut self,
        samples: &[SpatialSample],
        k: usize,
    ) -> Result<(), crate::dynamics::DynamicsError> {
        self.pass.x = measured_state(&samples[k]);
        self.pass
            .take(&mut self.model, &self.reported, samples, k)?;
        // this sample alone over (dx_k, theta_u), the state marginalised; the output
        // Jacobian A, B of the pass are those at x_k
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

    /// Bounds of the reported parameters (parameter units).
    fn write(&self, reported: &[SpatialParamId], oe: &mut [f64], ee: &mut [f64]) {
        let m = &self.model;
        let (nx, p) = (m.nx(), m.p());
        let (mut so, mut se) = ([0.0; SPATIAL_MAX_PARAMS], [0.0; SPATIAL_MAX_PARAMS]);
        self.pass.info.trailing_sigmas(nx, &mut so[..p]);
        self.equation.trailing_sigmas(0, &mut se[..p]);
        for (i, id) in reported.iter().enumerate() {
            match m.unknown().iter().position(|u| u == id) {
                Some(j) => {
                    oe[i] = m.p_scale(j) * so[j];
                    ee[i] = m.p_scale(j) * se[j];
                }
                None => {
                    oe[i] = 0.0;
                    ee[i] = 0.0;
                }
            }
        }
    }
}

/// The bound along `samples` for the parameter values and noise of `model`: rows every
/// `every` s after the first sample and at the last sample.
pub fn bound(
    model: &SpatialModelFile,
    samples: &[SpatialSample],
    every: f64,
) -> Result<CrbTable, CrbError> {
    let noise = model.estimator.noise.ok_or(CrbError::NoNoise)?;
    if !(every.is_finite() && every > 0.0) {
        return Err(CrbError::Every(every));
    }
    let first = samples.first().ok_or(CrbError::Empty)?;
    let cfg = &model.estimator;
    let reported_ids = cfg.reported_params();
    let names = reported_ids
        .iter()
        .map(|id| model.robot.param_name(*id).to_string())
        .collect();
    let mut values = vec![0.0; model.robot.n_params()];
    model.robot.reported_theta(&mut values);
    let geometry = SpatialGeometry::new(&model.robot);
    let om = SpatialOutputModel::new(&geometry, &cfg.estimate, &values, &noise);
    let mut phase = PhaseInfo::new(om, values.clone(), first);
    let capture = samples.iter().position(|s| s.gripper);
    let mut phase_start = 0;
    let mut rows = Vec::new();
    let mut next_row = first.t + every;
    let n_rep = reported_ids.len();
    for (k, s) in samples.iter().enumerate() {
        if Some(k) == capture {
            let pc = cfg
                .post_capture
                .as_ref()
                .ok_or(CrbError::CaptureWithoutPostCapture { index: k, t: s.t })?;
            for &(id, v) in &pc.initial {
                values[id.index()] = v;
            }
            let om = SpatialOutputModel::new(&geometry, &pc.estimate, &values, &noise);
            phase = PhaseInfo::new(om, values.clone(), s);
            phase_start = k;
        }
        // the phase's samples: the pre-capture motion ends at the capture
        let end = match capture {
            Some(c) if k < c => c,
            _ => samples.len(),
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
            phase.write(
                &reported_ids,
                &mut row.output_error,
                &mut row.equation_error,
            );
            rows.push(row);
            while next_row <= s.t + 1e-9 {
                next_row += every;
            }
        }
    }
    // the spatial output-error model takes the declared levels as they are (`noise_floor`'s
    // integration-error floors are measured for the planar model only)
    Ok(CrbTable {
        names,
        rows,
        floored: Vec::new(),
    })
}

/// `estimator crb` on a spatial model: the files of one run as the planar
/// [`crate::crb_run::CrbRun`] (the bound to `output`, the per-sample bound to `equation_error`).
pub fn run(run: &crate::crb_run::CrbRun<'_>) -> Result<CrbTable, CrbRunError> {
    let model = SpatialModelFile::load(run.model)?;
    if model.estimator.noise.is_none() {
        return Err(CrbRunError::NoNoise {
            path: run.model.to_path_buf(),
            source: CrbError::NoNoise,
        });
    }
    let reader = SpatialSampleLogReader::open(run.input, model.robot.n_links())?;
    let mut samples = Vec::new();
    for s in reader {
        samples.push(s?);
    }
    let table = bound(&model, &samples, run.every).map_err(|source| CrbRunError::Bound {
        path: run.input.to_path_buf(),
        source,
    })?;
    crate::crb_run::write(run.output, &table, |r| &r.output_error)?;
    if let Some(path) = run.equation_error {
        crate::crb_run::write(path, &table, |r| &r.equation_error)?;
    }
    Ok(table)
}
