//! The output-error model (NOISE.md section 1): every sample measures
//! `y_k = (q_k, qdot_k, qddot_k) + noise`, where the state `x_k = [q_k; qdot_k]` is the response
//! of the chain (`dynamics`) to the logged forces from a start state, and `qddot_k` the forward
//! dynamics at `x_k`. Unknowns `z = [x_s / sigma_x; z_theta]`: the start state in units of its
//! measurement noise and the unknown parameters in the coordinates of `parameterisation` (ln m,
//! ln izz about the CoM, the CoM's offset in metres: every z a physically consistent body).
//!
//! The state from one sample to the next: `N` classical RK4 sub-steps, `N` chosen per sample
//! from an embedded error estimate (one step against two half steps) so that the local error
//! is below [`STEP_TOL`], at most [`MAX_SUBSTEPS`] (a tick's work stays bounded); one step
//! where the motion is smooth, up to 8 where the light links snap after a heavy capture.
//!
//! Sensitivities `S_k = dx_k / dz` by the forward sensitivity recursion through the integrator,
//! `S_(k+1) = Phi_k S_k + [0 | Gamma_k]`, with the one-step Jacobians `Phi_k = dx_(k+1)/dx_k`,
//! `Gamma_k = dx_(k+1)/d z_theta` by central differences of the same `N` sub-steps (checked in
//! the tests against differences of whole simulated trajectories). [`Pass`] takes one sample after the
//! other into a square-root information accumulator (`sqrt_info`): the Gauss-Newton step of a
//! fit, the Fisher information of the bound (`crb`).

use crate::barycentric;
use crate::dynamics::{DynamicsError, ForceSegment, ForwardDynamics, StateVec, MAX_STATE};
use crate::parameterisation::{Chart, Z_STEP};
use crate::sqrt_info::{SqrtInfo, MAX_Z};
use nalgebra::SMatrix;
use shared_types::{Geometry, NoiseConfig, Sample, MAX_DOF, MAX_PARAMS};

/// Difference step on a state coordinate, in units of its measurement noise (at least 1e-9).
const STATE_STEP: f64 = 1e-3;

/// Local integration error from one sample to the next that the sub-steps aim for, on every
/// state coordinate (rad, m, rad/s, m/s): over a 3 s window of coherent errors that is ~1e-10,
/// two orders below the floors of `noise_floor`.
pub const STEP_TOL: f64 = 1e-12;
/// Most RK4 sub-steps per sample (the work of a sample's Jacobian is at most this many times
/// that of one step).
pub const MAX_SUBSTEPS: usize = 8;

/// The model of the measurements: dynamics, which parameters are unknown, noise, input timing;
/// and the one-step and output Jacobians at the last linearisation.
#[derive(Debug, Clone)]
pub struct OutputModel {
    pub dynamics: ForwardDynamics,
    unknown: heapless::Vec<usize, MAX_PARAMS>,
    /// the coordinates of the unknowns in z
    chart: Chart,
    noise: NoiseConfig,
    /// force delay (half the zero-order hold of the log)
    delay: f64,
    /// scale of the state unknowns: the noise of each coordinate
    x_scale: StateVec,
    /// `dx_(k+1) / dx_k` (raw state units)
    pub phi: SMatrix<f64, MAX_STATE, MAX_STATE>,
    /// `dx_(k+1) / d z_theta`
    pub gamma: SMatrix<f64, MAX_STATE, MAX_PARAMS>,
    /// `d qddot_k / dx_k`
    pub a: SMatrix<f64, MAX_DOF, MAX_STATE>,
    /// `d qddot_k / d z_theta`
    pub b: SMatrix<f64, MAX_DOF, MAX_PARAMS>,
    theta_work: [f64; MAX_PARAMS],
    /// samples stepped and RK4 sub-steps taken for them (nominal trajectories only)
    steps: u64,
    substeps: u64,
}

impl OutputModel {
    /// `force_hold_s`: the log's zero-order hold (None: smooth forces).
    pub fn new(
        geometry: &Geometry,
        unknown: &[usize],
        noise: &NoiseConfig,
        force_hold_s: Option<f64>,
    ) -> OutputModel {
        let mut m = OutputModel {
            dynamics: ForwardDynamics::new(geometry),
            unknown: heapless::Vec::new(),
            chart: Chart::new(&[]),
            noise: *noise,
            delay: force_hold_s.map_or(0.0, |h| 0.5 * h),
            x_scale: [0.0; MAX_STATE],
            phi: SMatrix::zeros(),
            gamma: SMatrix::zeros(),
            a: SMatrix::zeros(),
            b: SMatrix::zeros(),
            theta_work: [0.0; MAX_PARAMS],
            steps: 0,
            substeps: 0,
        };
        m.set_unknown(unknown);
        m
    }

    /// A new unknown set (capture) and the geometry in use.
    pub fn reconfigure(&mut self, geometry: &Geometry, unknown: &[usize]) {
        self.dynamics.set_geometry(geometry);
        self.set_unknown(unknown);
    }

    fn set_unknown(&mut self, unknown: &[usize]) {
        self.unknown.clear();
        for &c in unknown {
            // at most MAX_PARAMS distinct columns (validated model)
            let _ = self.unknown.push(c);
        }
        self.chart = Chart::new(unknown);
        let n = self.n_dof();
        self.x_scale = [0.0; MAX_STATE];
        for i in 0..n {
            self.x_scale[i] = self.noise.q;
            self.x_scale[n + i] = self.noise.dq;
        }
    }

    pub fn n_dof(&self) -> usize {
        self.dynamics.n_dof()
    }

    /// State dimension `2 n_dof`.
    pub fn nx(&self) -> usize {
        2 * self.n_dof()
    }

    /// Number of unknown parameters.
    pub fn p(&self) -> usize {
        self.unknown.len()
    }

    /// Number of unknowns of a fit `nx + p`.
    pub fn nz(&self) -> usize {
        self.nx() + self.p()
    }

    /// Columns (into theta) of the unknown parameters, in the order of z.
    pub fn unknown(&self) -> &[usize] {
        &self.unknown
    }

    /// The coordinates of the unknown parameters in z (`parameterisation`).
    pub fn chart(&self) -> &Chart {
        &self.chart
    }

    /// `theta` moved by `sign * Z_STEP` along coordinate `j` (the chart's direction there).
    fn perturbed(&self, theta: &[f64], j: usize, sign: f64, out: &mut [f64; MAX_PARAMS]) {
        let (body, v) = self.chart.direction(theta, j);
        for (&c, dv) in barycentric::columns(body).iter().zip(v) {
            out[c] = theta[c] + sign * Z_STEP * dv;
        }
    }

    pub fn noise(&self) -> &NoiseConfig {
        &self.noise
    }

    /// Scale of state coordinate `i` in z (its measurement noise).
    pub fn x_scale(&self, i: usize) -> f64 {
        self.x_scale[i]
    }

    /// The forces from `samples[k]` to `samples[k + 1]`.
    pub fn force_segment(&self, samples: &[Sample], k: usize) -> ForceSegment {
        ForceSegment::new(samples, k, self.delay)
    }

    /// The predicted acceleration at `x` with the sample's forces.
    pub fn accelerations(
        &mut self,
        x: &StateVec,
        tau: &[f64],
        theta: &[f64],
        qdd: &mut [f64; MAX_DOF],
    ) -> Result<(), DynamicsError> {
        let n = self.n_dof();
        self.dynamics
            .accelerations(&x[..n], &x[n..2 * n], tau, theta, qdd)
    }

    fn state_step(&self, i: usize) -> f64 {
        (STATE_STEP * self.x_scale[i]).max(1e-9)
    }

    /// `a`, `b` at `x` (central differences of the forward dynamics) and the acceleration.
    pub fn output_jacobian(
        &mut self,
        x: &StateVec,
        tau: &[f64],
        theta: &[f64],
        qdd: &mut [f64; MAX_DOF],
    ) -> Result<(), DynamicsError> {
        let (n, nx) = (self.n_dof(), self.nx());
        self.accelerations(x, tau, theta, qdd)?;
        let (mut qp, mut qm) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
        for i in 0..nx {
            let h = self.state_step(i);
            let (mut xp, mut xm) = (*x, *x);
            xp[i] += h;
            xm[i] -= h;
            self.accelerations(&xp, tau, theta, &mut qp)?;
            self.accelerations(&xm, tau, theta, &mut qm)?;
            for r in 0..n {
                self.a[(r, i)] = (qp[r] - qm[r]) / (2.0 * h);
            }
        }
        self.theta_work[..theta.len()].copy_from_slice(theta);
        for j in 0..self.p() {
            let mut tw = self.theta_work;
            self.perturbed(theta, j, 1.0, &mut tw);
            self.dynamics
                .accelerations(&x[..n], &x[n..2 * n], tau, &tw, &mut qp)?;
            self.perturbed(theta, j, -1.0, &mut tw);
            self.dynamics
                .accelerations(&x[..n], &x[n..2 * n], tau, &tw, &mut qm)?;
            for r in 0..n {
                self.b[(r, j)] = (qp[r] - qm[r]) / (2.0 * Z_STEP);
            }
        }
        Ok(())
    }

    /// Samples stepped and the RK4 sub-steps taken for them (the nominal trajectories; a
    /// Jacobian costs `2 (nx + p)` times its sample's sub-steps more).
    pub fn substep_counts(&self) -> (u64, u64) {
        (self.steps, self.substeps)
    }

    /// The sub-step count from `x` over `seg` for a local error below [`STEP_TOL`] (at most
    /// [`MAX_SUBSTEPS`]) and the state it gives in `next`. Richardson: one step's error is
    /// 16/15 of its difference to two half steps; `N` sub-steps have `1 / N^4` of it.
    fn substepped(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        next: &mut StateVec,
    ) -> Result<usize, DynamicsError> {
        let mut one = [0.0; MAX_STATE];
        self.dynamics.rk4_substeps(x, seg, theta, 1, &mut one)?;
        self.dynamics.rk4_substeps(x, seg, theta, 2, next)?;
        let err = (0..self.nx())
            .map(|i| (next[i] - one[i]).abs())
            .fold(0.0f64, f64::max)
            * (16.0 / 15.0);
        if !err.is_finite() {
            return Err(DynamicsError::NonFinite);
        }
        let count = if err <= STEP_TOL {
            1
        } else {
            ((err / STEP_TOL).powf(0.25).ceil() as usize).clamp(2, MAX_SUBSTEPS)
        };
        match count {
            1 => *next = one,
            2 => {}
            _ => self.dynamics.rk4_substeps(x, seg, theta, count, next)?,
        }
        Ok(count)
    }

    /// One sample's step `x -> next` over `seg` and, with `jacobian`, `phi` and `gamma` there
    /// (central differences of the same sub-steps).
    pub fn step(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        next: &mut StateVec,
        jacobian: bool,
    ) -> Result<(), DynamicsError> {
        let count = self.substepped(x, seg, theta, next)?;
        self.steps += 1;
        self.substeps += count as u64;
        if !jacobian {
            return Ok(());
        }
        let nx = self.nx();
        let (mut fp, mut fm) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
        for i in 0..nx {
            let h = self.state_step(i);
            let (mut xp, mut xm) = (*x, *x);
            xp[i] += h;
            xm[i] -= h;
            self.dynamics
                .rk4_substeps(&xp, seg, theta, count, &mut fp)?;
            self.dynamics
                .rk4_substeps(&xm, seg, theta, count, &mut fm)?;
            for r in 0..nx {
                self.phi[(r, i)] = (fp[r] - fm[r]) / (2.0 * h);
            }
        }
        self.theta_work[..theta.len()].copy_from_slice(theta);
        for j in 0..self.p() {
            let mut tw = self.theta_work;
            self.perturbed(theta, j, 1.0, &mut tw);
            self.dynamics.rk4_substeps(x, seg, &tw, count, &mut fp)?;
            self.perturbed(theta, j, -1.0, &mut tw);
            self.dynamics.rk4_substeps(x, seg, &tw, count, &mut fm)?;
            for r in 0..nx {
                self.gamma[(r, j)] = (fp[r] - fm[r]) / (2.0 * Z_STEP);
            }
        }
        Ok(())
    }
}

/// `S_k = dx_k / dz` along a trajectory (raw state units per unit of z).
#[derive(Debug, Clone)]
pub struct Sensitivity {
    s: SMatrix<f64, MAX_STATE, MAX_Z>,
    work: SMatrix<f64, MAX_STATE, MAX_Z>,
}

impl Default for Sensitivity {
    fn default() -> Self {
        Self::new()
    }
}

impl Sensitivity {
    pub fn new() -> Sensitivity {
        Sensitivity {
            s: SMatrix::zeros(),
            work: SMatrix::zeros(),
        }
    }

    /// At the start state: `S = [diag(sigma_x) | 0]`.
    pub fn start(&mut self, m: &OutputModel) {
        self.s.fill(0.0);
        for i in 0..m.nx() {
            self.s[(i, i)] = m.x_scale(i);
        }
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.s[(i, j)]
    }

    /// `S <- Phi S + [0 | Gamma]` with the model's last step Jacobian.
    pub fn advance(&mut self, m: &OutputModel) {
        let (nx, nz) = (m.nx(), m.nz());
        for r in 0..nx {
            for c in 0..nz {
                let mut v = if c >= nx { m.gamma[(r, c - nx)] } else { 0.0 };
                for i in 0..nx {
                    v += m.phi[(r, i)] * self.s[(i, c)];
                }
                self.work[(r, c)] = v;
            }
        }
        for r in 0..nx {
            for c in 0..nz {
                self.s[(r, c)] = self.work[(r, c)];
            }
        }
    }
}

/// One Gauss-Newton linearisation of the output-error fit, sample by sample: from a start
/// state and parameters, the predicted trajectory, its whitened residuals and their
/// sensitivities into a [`SqrtInfo`] (which may start with prior information).
#[derive(Debug, Clone)]
pub struct Pass {
    pub info: SqrtInfo,
    pub sens: Sensitivity,
    /// predicted state at the next sample to take
    pub x: StateVec,
    /// samples taken
    pub taken: usize,
    /// sum of the whitened squared residuals at the linearisation point (data only)
    pub cost: f64,
    row: [f64; MAX_Z],
}

impl Default for Pass {
    fn default() -> Self {
        Self::new()
    }
}

impl Pass {
    pub fn new() -> Pass {
        Pass {
            info: SqrtInfo::new(0),
            sens: Sensitivity::new(),
            x: [0.0; MAX_STATE],
            taken: 0,
            cost: 0.0,
            row: [0.0; MAX_Z],
        }
    }

    /// Starts at state `x0` with no information.
    pub fn begin(&mut self, m: &OutputModel, x0: &StateVec) {
        self.info.reset(m.nz());
        self.sens.start(m);
        self.x = *x0;
        self.taken = 0;
        self.cost = 0.0;
    }

    /// Takes the measured sample `s = samples[k]` (predicted state `self.x`): its 3 n whitened
    /// residual rows; then, with `step`, steps the prediction and its sensitivity to
    /// `samples[k + 1]`.
    pub fn take(
        &mut self,
        m: &mut OutputModel,
        theta: &[f64],
        samples: &[Sample],
        k: usize,
        step: bool,
    ) -> Result<(), DynamicsError> {
        let s = &samples[k];
        let (n, nx, nz) = (m.n_dof(), m.nx(), m.nz());
        let mut qdd = [0.0; MAX_DOF];
        m.output_jacobian(&self.x, &s.tau, theta, &mut qdd)?;
        let noise = *m.noise();
        for i in 0..nx {
            let (meas, sd) = if i < n {
                (s.q[i], noise.q)
            } else {
                (s.dq[i - n], noise.dq)
            };
            for c in 0..nz {
                self.row[c] = self.sens.get(i, c) / sd;
            }
            let r = (meas - self.x[i]) / sd;
            self.cost += r * r;
            self.info.add_row(&self.row, r);
        }
        for i in 0..n {
            for c in 0..nz {
                let mut v = if c >= nx { m.b[(i, c - nx)] } else { 0.0 };
                for j in 0..nx {
                    v += m.a[(i, j)] * self.sens.get(j, c);
                }
                self.row[c] = v / noise.ddq;
            }
            let r = (s.ddq[i] - qdd[i]) / noise.ddq;
            self.cost += r * r;
            self.info.add_row(&self.row, r);
        }
        self.taken += 1;
        if step && k + 1 < samples.len() {
            let seg = m.force_segment(samples, k);
            let x = self.x;
            m.step(&x, &seg, theta, &mut self.x, true)?;
            self.sens.advance(m);
        }
        Ok(())
    }
}

/// The state of a sample as a state vector.
pub fn measured_state(s: &Sample) -> StateVec {
    let n = s.n_dof();
    let mut x = [0.0; MAX_STATE];
    x[..n].copy_from_slice(&s.q[..n]);
    x[n..2 * n].copy_from_slice(&s.dq[..n]);
    x
}

/// Failure of a batch fit.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("the fit's simulation failed at sample {sample}: {source}")]
    Dynamics {
        sample: usize,
        source: DynamicsError,
    },
    #[error(
        "the fit's information is singular after {samples} samples (an unknown is not excited)"
    )]
    Singular { samples: usize },
    #[error("no samples")]
    Empty,
    #[error("the start values are not physically consistent (a mass or izz about the CoM <= 0)")]
    NotPhysical,
}

/// What a batch fit ended with.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// every parameter (known values and the fitted unknowns), column order
    pub theta: [f64; MAX_PARAMS],
    /// the fitted state at the first sample
    pub x0: StateVec,
    /// whitened squared residuals per residual row at the solution
    pub chi2_per_row: f64,
    /// Gauss-Newton iterations done
    pub iterations: usize,
}

/// Maximum-likelihood fit of `(x_0, theta_u)` to all `samples` (batch Gauss-Newton over a
/// horizon growing by `growth` from `first` samples, then `final_iterations` over all). Started
/// at `theta` (every parameter; the unknowns are the guesses) and the first sample's state.
pub fn fit(
    m: &mut OutputModel,
    samples: &[Sample],
    theta: &[f64; MAX_PARAMS],
    first: usize,
    final_iterations: usize,
) -> Result<Fit, FitError> {
    if samples.is_empty() {
        return Err(FitError::Empty);
    }
    let (nx, p) = (m.nx(), m.p());
    let mut th = *theta;
    let mut zt = [0.0; MAX_PARAMS];
    if !m.chart().to_z(&th, &mut zt) {
        return Err(FitError::NotPhysical);
    }
    let mut x0 = measured_state(&samples[0]);
    let mut pass = Pass::new();
    let mut dz = [0.0; MAX_Z];
    let mut horizon = first.clamp(2, samples.len());
    let mut at_full = 0;
    let mut iterations = 0;
    loop {
        pass.begin(m, &x0);
        for k in 0..horizon {
            pass.take(m, &th, &samples[..horizon], k, true)
                .map_err(|source| FitError::Dynamics { sample: k, source })?;
        }
        if !pass.info.solve(&mut dz) {
            return Err(FitError::Singular { samples: horizon });
        }
        iterations += 1;
        // a trust region in scaled units: a wrong guess far away moves at most e^0.5 (a CoM
        // 0.5 m) per step
        let biggest = dz[nx..nx + p].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let shrink = if biggest > 0.5 { 0.5 / biggest } else { 1.0 };
        for i in 0..nx {
            x0[i] += shrink * dz[i] * m.x_scale(i);
        }
        for j in 0..p {
            zt[j] += shrink * dz[nx + j];
        }
        m.chart().to_theta(&zt, &mut th);
        if horizon == samples.len() {
            at_full += 1;
            if at_full > final_iterations {
                let rows = (pass.info.rows()).max(1) as f64;
                return Ok(Fit {
                    theta: th,
                    x0,
                    chi2_per_row: pass.cost / rows,
                    iterations,
                });
            }
        } else {
            horizon = (horizon + horizon / 2).min(samples.len());
        }
    }
}
