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
//! `Gamma_k = dx_(k+1)/d z_theta` of the `N` RK4 sub-steps by their tangent (variational) RK4: at every
//! stage the acceleration's Jacobians, its state columns `-M^-1 d(Y theta)/dx` by central
//! differences of the inverse dynamics and its parameter columns `-M^-1 Y dtheta/dz` exactly
//! (eq. 26 is linear in theta), chained through the stages; the output Jacobian is the first
//! stage's (checked in the tests against central differences of the RK4 step and against
//! differences of whole simulated trajectories). [`Pass`] takes one sample after the
//! other into a square-root information accumulator (`sqrt_info`): the Gauss-Newton step of a
//! fit, the Fisher information of the bound (`crb`).

use crate::barycentric;
use crate::dynamics::{
    DynamicsError, ForceSegment, ForwardDynamics, StageRecord, StateVec, BASE_POSITION, MAX_STATE,
    RECORDED_SUBSTEPS,
};
use crate::parameterisation::Chart;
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
/// The sub-steps per sample a tick's work is budgeted at (`trajectory`: samples per tick times
/// this): a sample of 1 or 2 sub-steps is nominal (its tangent takes the error estimate's
/// recorded stages), one of more costs its count in tangent steps (a snap, a fit far off).
pub const NOMINAL_SUBSTEPS: usize = 2;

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
    /// the workspace of the linearisations ([`OutputModel::linearise`])
    lin: Linearisation,
    /// the stages of the error estimate's one step and two half steps ([`OutputModel::substepped`]),
    /// which the tangent of the same sub-steps takes instead of the forward dynamics again
    one: StageRecord,
    two: StageRecord,
    /// samples stepped and RK4 sub-steps taken for them (nominal trajectories only)
    steps: u64,
    substeps: u64,
}

/// The acceleration's Jacobians at one point (a stage of the RK4 or a sample), and the tangent
/// of the RK4 step: `[Phi | Gamma]` seeded `[I | 0]`.
#[derive(Debug, Clone)]
struct Linearisation {
    /// difference step of each state coordinate
    steps: StateVec,
    /// the chart has a CoM offset (the regressor's first-moment columns are needed)
    offsets: bool,
    a: SMatrix<f64, MAX_DOF, MAX_STATE>,
    b: SMatrix<f64, MAX_DOF, MAX_PARAMS>,
    /// the tangent of the state at the step's start (seeded `[I | 0]` for `[Phi | Gamma]`, or a
    /// sensitivity `S_k` for `S_(k+1)`), at the stage, the stages' weighted sum
    tangent: SMatrix<f64, MAX_STATE, MAX_Z>,
    stage: SMatrix<f64, MAX_STATE, MAX_Z>,
    sum: SMatrix<f64, MAX_STATE, MAX_Z>,
    /// the first stage's acceleration tangent `[A | B] T` (the output rows of a sample when its
    /// forces are the first stage's: `d qddot_k / dz = A S_k + [0 | B]`)
    output: SMatrix<f64, MAX_DOF, MAX_Z>,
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
            lin: Linearisation {
                steps: [0.0; MAX_STATE],
                offsets: false,
                a: SMatrix::zeros(),
                b: SMatrix::zeros(),
                tangent: SMatrix::zeros(),
                stage: SMatrix::zeros(),
                sum: SMatrix::zeros(),
                output: SMatrix::zeros(),
            },
            one: StageRecord::default(),
            two: StageRecord::default(),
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
        self.lin.steps = [0.0; MAX_STATE];
        for i in 0..2 * n {
            self.lin.steps[i] = self.state_step(i);
        }
        self.lin.offsets = (0..self.chart.p()).any(|j| self.chart.is_offset(j));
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

    /// `a`, `b` at `x` and the acceleration there (forces `tau`).
    pub fn output_jacobian(
        &mut self,
        x: &StateVec,
        tau: &[f64],
        theta: &[f64],
        qdd: &mut [f64; MAX_DOF],
    ) -> Result<(), DynamicsError> {
        self.linearise(x, tau, theta, qdd, None)?;
        self.a.copy_from(&self.lin.a);
        self.b.copy_from(&self.lin.b);
        Ok(())
    }

    /// The acceleration at `x` (forces `tau`) and its Jacobians into `lin.a = d qddot / dx`
    /// (`ForwardDynamics::acceleration_state_jacobian`) and `lin.b = d qddot / d z_theta =
    /// -M^-1 Y(q, qdot, qddot) dtheta/dz` (eq. 26 is linear in theta: exact; the chart's
    /// directions, `parameterisation`). With `recorded = (count, stage)`, `x` is that stage of
    /// the error estimate's `count` sub-steps (1 or 2, [`OutputModel::substepped`]): its
    /// acceleration and mass factor as recorded there (the same bits).
    fn linearise(
        &mut self,
        x: &StateVec,
        tau: &[f64],
        theta: &[f64],
        qdd: &mut [f64; MAX_DOF],
        recorded: Option<(usize, usize)>,
    ) -> Result<(), DynamicsError> {
        let n = self.n_dof();
        match recorded {
            Some((count, stage)) => {
                let record = if count == 1 { &self.one } else { &self.two };
                self.dynamics.recorded_state_jacobian(
                    x,
                    theta,
                    &self.lin.steps,
                    (record, stage),
                    qdd,
                    &mut self.lin.a,
                );
            }
            None => self.dynamics.acceleration_state_jacobian(
                x,
                tau,
                theta,
                &self.lin.steps,
                qdd,
                &mut self.lin.a,
            )?,
        }
        self.dynamics
            .build_regressor(&x[..n], &x[n..2 * n], &qdd[..], self.lin.offsets);
        let dynamics = &self.dynamics;
        let reg = dynamics.regressor();
        for j in 0..self.chart.p() {
            let (body, v) = self.chart.direction(theta, j);
            let mut col = [0.0; MAX_DOF];
            for (&c, dv) in barycentric::columns(body).iter().zip(v) {
                if dv != 0.0 {
                    for (r, o) in col.iter_mut().enumerate().take(n) {
                        *o -= reg.y[(r, c)] * dv;
                    }
                }
            }
            dynamics.solve_mass(&mut col);
            for (r, &v) in col.iter().enumerate().take(n) {
                self.lin.b[(r, j)] = v;
            }
        }
        Ok(())
    }

    /// Samples stepped and the RK4 sub-steps taken for them (the nominal trajectories; a
    /// sample's tangent costs its sub-steps' count times one RK4 step's).
    pub fn substep_counts(&self) -> (u64, u64) {
        (self.steps, self.substeps)
    }

    /// The sub-step count from `x` over `seg` for a local error below [`STEP_TOL`] (at most
    /// [`MAX_SUBSTEPS`]) and the state it gives in `next`. Richardson: one step's error is
    /// 16/15 of its difference to two half steps; `N` sub-steps have `1 / N^4` of it. With
    /// `tangent` (the caller steps the tangent of the same sub-steps next) the stages of the one
    /// and two steps are recorded for it, and the state of more sub-steps is left to it (it steps
    /// the same state: the same bits).
    fn substepped(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        next: &mut StateVec,
        tangent: bool,
    ) -> Result<usize, DynamicsError> {
        let mut one = [0.0; MAX_STATE];
        if tangent {
            let d = &mut self.dynamics;
            d.rk4_substeps_recorded(x, seg, theta, 1, &mut one, &mut self.one)?;
            d.rk4_substeps_recorded(x, seg, theta, 2, next, &mut self.two)?;
        } else {
            self.dynamics.rk4_substeps(x, seg, theta, 1, &mut one)?;
            self.dynamics.rk4_substeps(x, seg, theta, 2, next)?;
        }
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
            _ if !tangent => self.dynamics.rk4_substeps(x, seg, theta, count, next)?,
            _ => {}
        }
        self.steps += 1;
        self.substeps += count as u64;
        Ok(count)
    }

    /// One sample's step `x -> next` over `seg` (its sub-steps, [`STEP_TOL`]) and, with
    /// `jacobian`, `phi` and `gamma` there (the tangent of the same sub-steps).
    pub fn step(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        next: &mut StateVec,
        jacobian: bool,
    ) -> Result<(), DynamicsError> {
        let count = self.substepped(x, seg, theta, next, jacobian)?;
        if !jacobian {
            return Ok(());
        }
        self.seed_unit_tangent();
        self.tangent_rk4_substeps(x, seg, theta, count, next, None)?;
        self.store_step_jacobian();
        Ok(())
    }

    /// [`OutputModel::step`] with `phi`, `gamma`, and the output Jacobian `a`, `b` and the
    /// acceleration `qdd` at `x` with the sample's forces `tau`: those of the step's first stage
    /// when its forces are `tau` (no force delay), else by [`OutputModel::output_jacobian`].
    pub fn step_with_output(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        tau: &[f64],
        theta: &[f64],
        next: &mut StateVec,
        qdd: &mut [f64; MAX_DOF],
    ) -> Result<(), DynamicsError> {
        self.seed_unit_tangent();
        self.step_sensitivity(x, seg, tau, theta, next, qdd)?;
        self.store_step_jacobian();
        Ok(())
    }

    /// Seeds the next [`OutputModel::step_sensitivity`] with the sensitivity `S_k` at its start.
    pub fn seed_sensitivity(&mut self, sens: &Sensitivity) {
        self.lin.tangent.copy_from(&sens.s);
    }

    /// [`OutputModel::step_with_output`] stepping the seeded sensitivity
    /// ([`OutputModel::seed_sensitivity`]) instead of forming the one-step Jacobians: the
    /// tangent seeded with `S_k` ends at `S_(k+1) = Phi_k S_k + [0 | Gamma_k]` (the chain rule
    /// through the same stages; [`Sensitivity::advance`] takes it), and its first stage is
    /// `d qddot_k / dz = a S_k + [0 | b]`, the sample's output rows. True when those rows are in
    /// the workspace (no force delay; else `a`, `b` are set on their own).
    pub fn step_sensitivity(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        tau: &[f64],
        theta: &[f64],
        next: &mut StateVec,
        qdd: &mut [f64; MAX_DOF],
    ) -> Result<bool, DynamicsError> {
        let count = self.substepped(x, seg, theta, next, true)?;
        let n = self.n_dof();
        let mut first = [0.0; MAX_DOF];
        seg.at(seg.t0, n, &mut first);
        if first[..n] == tau[..n] {
            self.tangent_rk4_substeps(x, seg, theta, count, next, Some(qdd))?;
            Ok(true)
        } else {
            self.output_jacobian(x, tau, theta, qdd)?;
            self.tangent_rk4_substeps(x, seg, theta, count, next, None)?;
            Ok(false)
        }
    }

    /// The tangent at the sample `[I | 0]` (its sub-steps' end: `[Phi | Gamma]`).
    fn seed_unit_tangent(&mut self) {
        self.lin.tangent.fill(0.0);
        for i in 0..self.nx() {
            self.lin.tangent[(i, i)] = 1.0;
        }
    }

    /// `phi`, `gamma` from the tangent of a step seeded `[I | 0]`.
    fn store_step_jacobian(&mut self) {
        let (nx, nz) = (self.nx(), self.nz());
        let lin = &self.lin;
        for r in 0..nx {
            for c in 0..nz {
                let v = lin.tangent[(r, c)];
                if c < nx {
                    self.phi[(r, c)] = v;
                } else {
                    self.gamma[(r, c - nx)] = v;
                }
            }
        }
    }

    /// `count` classical RK4 sub-steps of `ForwardDynamics::rk4_substeps` (the same state, the
    /// same bits) with their tangent: in each sub-step every stage's derivative `k_s = f(x_s)`
    /// has the tangent `K_s = [[0, I], [A_s]] T_s + [0 | [0; B_s]]` at the stage's state tangent
    /// `T_s` (`T_1` the tangent at the sub-step's start, the seeded `lin.tangent` at the sample's:
    /// `[I | 0]` gives `[Phi | Gamma] = d next / d(x, z_theta)`, `S_k` gives `S_(k+1)`; `T_2 =
    /// T_1 + h/2 K_1`, ...), and `T_next = T_1 + h/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`: the chain rule
    /// through the sub-steps, exact up to the central differences of `A_s`; the end's tangent
    /// in `lin.tangent`. `A_s` has exact zero base-position columns (skipped). With `output`,
    /// the first stage's `A`, `B` and acceleration become the output Jacobian `a`, `b` and its
    /// acceleration tangent `lin.output` (the caller checked the stage's forces). The stages of
    /// 1 or 2 sub-steps are those [`OutputModel::substepped`] recorded just before.
    fn tangent_rk4_substeps(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        count: usize,
        next: &mut StateVec,
        mut output: Option<&mut [f64; MAX_DOF]>,
    ) -> Result<(), DynamicsError> {
        let (n, nx, nz) = (self.n_dof(), self.nx(), self.nz());
        let count = count.max(1);
        let h = (seg.t1 - seg.t0) / count as f64;
        let mut tau = [0.0; MAX_DOF];
        let mut qdd = [0.0; MAX_DOF];
        let mut x0 = *x;
        let recorded = count <= RECORDED_SUBSTEPS;
        // (time offset, weight in the sum, step to the next stage's state)
        let stages = [
            (0.0, 1.0, 0.5 * h),
            (0.5 * h, 2.0, 0.5 * h),
            (0.5 * h, 2.0, h),
            (h, 1.0, 0.0),
        ];
        for sub in 0..count {
            let t = seg.t0 + sub as f64 * h;
            let mut xs = x0;
            let mut k_sum = [0.0; MAX_STATE];
            self.lin.stage.copy_from(&self.lin.tangent);
            for (s, &(dt, weight, ahead)) in stages.iter().enumerate() {
                seg.at(t + dt, n, &mut tau);
                let record = recorded.then_some((count, 4 * sub + s));
                self.linearise(&xs, &tau, theta, &mut qdd, record)?;
                let mut first_output = false;
                if s == 0 {
                    if let Some(out) = output.take() {
                        *out = qdd;
                        self.a.copy_from(&self.lin.a);
                        self.b.copy_from(&self.lin.b);
                        first_output = true;
                    }
                }
                let lin = &mut self.lin;
                // column by column (each depends on its own): K = [[0, I], [A]] T + [0 | [0; B]],
                // the sum of the sub-step and the next stage's tangent
                for c in 0..nz {
                    let mut kc = [0.0; MAX_STATE];
                    let t = &lin.stage.as_slice()[c * MAX_STATE..c * MAX_STATE + nx];
                    kc[..n].copy_from_slice(&t[n..nx]);
                    let acc = &mut kc[n..nx];
                    if c >= nx {
                        for (r, o) in acc.iter_mut().enumerate() {
                            *o = lin.b[(r, c - nx)];
                        }
                    }
                    for i in BASE_POSITION..nx {
                        let ti = t[i];
                        if ti != 0.0 {
                            let a_i = &lin.a.as_slice()[i * MAX_DOF..i * MAX_DOF + n];
                            for (o, &air) in acc.iter_mut().zip(a_i) {
                                *o += air * ti;
                            }
                        }
                    }
                    if first_output {
                        for (r, &v) in acc.iter().enumerate() {
                            lin.output[(r, c)] = v;
                        }
                    }
                    for (r, &kv) in kc.iter().enumerate().take(nx) {
                        lin.sum[(r, c)] = if s == 0 {
                            kv
                        } else {
                            lin.sum[(r, c)] + weight * kv
                        };
                        lin.stage[(r, c)] = lin.tangent[(r, c)] + ahead * kv;
                    }
                }
                // the stage's derivative k = [qdot; qddot] and the sums of the sub-step
                let mut k = [0.0; MAX_STATE];
                k[..n].copy_from_slice(&xs[n..2 * n]);
                k[n..nx].copy_from_slice(&qdd[..n]);
                for i in 0..nx {
                    k_sum[i] = if s == 0 {
                        k[i]
                    } else {
                        k_sum[i] + weight * k[i]
                    };
                    xs[i] = x0[i] + ahead * k[i];
                }
            }
            for i in 0..nx {
                x0[i] += h / 6.0 * k_sum[i];
            }
            let lin = &mut self.lin;
            for c in 0..nz {
                for r in 0..nx {
                    lin.tangent[(r, c)] += h / 6.0 * lin.sum[(r, c)];
                }
            }
        }
        *next = x0;
        Ok(())
    }
}

/// `S_k = dx_k / dz` along a trajectory (raw state units per unit of z).
#[derive(Debug, Clone)]
pub struct Sensitivity {
    s: SMatrix<f64, MAX_STATE, MAX_Z>,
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

    /// `S <- S_(k+1) = Phi S + [0 | Gamma]`: the model's last [`OutputModel::step_sensitivity`]
    /// from this `S`.
    pub fn advance(&mut self, m: &OutputModel) {
        let (nx, nz) = (m.nx(), m.nz());
        for c in 0..nz {
            for r in 0..nx {
                self.s[(r, c)] = m.lin.tangent[(r, c)];
            }
        }
    }
}

/// Most residual rows of one sample (`3 n`).
const SAMPLE_ROWS: usize = 3 * MAX_DOF;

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
    /// a sample's whitened rows (column-major) and residuals, taken in one block
    rows: SMatrix<f64, SAMPLE_ROWS, MAX_Z>,
    rhs: [f64; SAMPLE_ROWS],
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
            rows: SMatrix::zeros(),
            rhs: [0.0; SAMPLE_ROWS],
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
    /// residual rows (one block, `SqrtInfo::add_rows`); then, with `step`, steps the prediction
    /// and its sensitivity to `samples[k + 1]` (a step that fails leaves the sample untaken).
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
        let noise = *m.noise();
        for i in 0..nx {
            let (meas, sd) = if i < n {
                (s.q[i], noise.q)
            } else {
                (s.dq[i - n], noise.dq)
            };
            for c in 0..nz {
                self.rows[(i, c)] = self.sens.get(i, c) / sd;
            }
            self.rhs[i] = (meas - self.x[i]) / sd;
        }
        let mut qdd = [0.0; MAX_DOF];
        let stepping = step && k + 1 < samples.len();
        let mut next = self.x;
        let first_stage = if stepping {
            let seg = m.force_segment(samples, k);
            m.seed_sensitivity(&self.sens);
            m.step_sensitivity(&self.x, &seg, &s.tau, theta, &mut next, &mut qdd)?
        } else {
            m.output_jacobian(&self.x, &s.tau, theta, &mut qdd)?;
            false
        };
        for i in 0..n {
            for c in 0..nz {
                let v = if first_stage {
                    m.lin.output[(i, c)]
                } else {
                    let mut v = if c >= nx { m.b[(i, c - nx)] } else { 0.0 };
                    for j in 0..nx {
                        v += m.a[(i, j)] * self.sens.get(j, c);
                    }
                    v
                };
                self.rows[(nx + i, c)] = v / noise.ddq;
            }
            self.rhs[nx + i] = (s.ddq[i] - qdd[i]) / noise.ddq;
        }
        for r in &self.rhs[..3 * n] {
            self.cost += r * r;
        }
        self.info
            .add_rows(self.rows.as_mut_slice(), SAMPLE_ROWS, 3 * n, &mut self.rhs);
        self.taken += 1;
        if stepping {
            self.x = next;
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
