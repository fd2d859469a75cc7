//! The output-error model of a spatial robot (NOISE.md section 1 in 3-D): every sample of the
//! spatial log (INTERFACE.md) measures the base position, the base attitude (a unit quaternion;
//! its noise a small rotation vector in base axes), the joint angles, every rate and every
//! acceleration, each with its `[estimator.noise]` level (`attitude`, else `q`; `q`; `dq`;
//! `ddq`). The state `x_k = [q_k; u_k]` is the response of the chain
//! ([`super::dynamics`]) to the logged forces (linear between samples) from a start state, the
//! accelerations the forward dynamics at `x_k`.
//!
//! The state's perturbations are in error coordinates `dx = [dr (3), dphi (3), dq_joint (n),
//! du (n_dof)]` (`2 n_dof` of them): `dphi` a rotation vector in base axes, `quat' = quat
//! exp(dphi / 2)` (no perturbation leaves the unit sphere). Unknowns
//! `z = [dx_s / sigma_x; dtheta_u / unit_u]`: the start state in units of its noise, the unknown
//! parameters (reported form: mass, CoM, inertia about the CoM) in units of their own size.
//!
//! One-step sensitivities `Phi_k = d dx_(k+1) / d dx_k`, `Gamma_k = d dx_(k+1) / dz_theta` and
//! the output Jacobians `A = d udot / d dx`, `B = d udot / dz_theta` are central differences of
//! the RK4 step and of the forward dynamics (the tests check the propagated
//! `S_(k+1) = Phi_k S_k + [0 | Gamma_k]` against central differences of whole simulated
//! trajectories). [`SpatialPass`] takes the whitened residual rows of one sample after the
//! other into a square-root information accumulator ([`crate::sqrt_info::SqrtInfoN`], the
//! planar code at the spatial size): the Gauss-Newton step of a fit ([`fit`]), the Fisher
//! information of the bound ([`super::crb`]).

use super::dynamics::{SpatialForwardDynamics, SpatialRates, SpatialStateVec};
use super::kinematics::SpatialGeometry;
use crate::dynamics::DynamicsError;
use crate::sqrt_info::SqrtInfoN;
use glam::{DQuat, DVec3};
use nalgebra::DMatrix;
use shared_types::spatial::{
    to_barycentric, SpatialParamId, SpatialSample, SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS,
};
use shared_types::NoiseConfig;

/// Largest error state `2 n_dof`.
pub const SPATIAL_MAX_ERR: usize = 2 * SPATIAL_MAX_DOF;
/// Largest number of unknowns of a spatial fit: an error state plus every parameter.
pub const SPATIAL_MAX_Z: usize = SPATIAL_MAX_ERR + SPATIAL_MAX_PARAMS;
/// The square-root information accumulator of spatial fits.
pub type SpatialSqrtInfo = SqrtInfoN<SPATIAL_MAX_Z>;

/// Difference step on an error coordinate, in units of its measurement noise (at least 1e-9).
const STATE_STEP: f64 = 1e-3;
/// Difference step on a parameter, in units of its size.
const THETA_STEP: f64 = 1e-6;

/// `x` moved by the error coordinates `dx` (`n` joints).
pub fn retract(x: &SpatialStateVec, dx: &[f64], n: usize) -> SpatialStateVec {
    let (nc, nd) = (7 + n, 6 + n);
    let mut out = *x;
    for i in 0..3 {
        out[i] += dx[i];
    }
    let q = DQuat::from_xyzw(x[4], x[5], x[6], x[3]);
    let turned = (q * DQuat::from_scaled_axis(DVec3::new(dx[3], dx[4], dx[5]))).normalize();
    out[3] = turned.w;
    out[4] = turned.x;
    out[5] = turned.y;
    out[6] = turned.z;
    for i in 0..n {
        out[7 + i] += dx[6 + i];
    }
    for i in 0..nd {
        out[nc + i] += dx[nd + i];
    }
    out
}

/// The rotation vector (base axes) that turns attitude `b` into `a` (`a = b exp(phi / 2)`),
/// either quaternion sign; accurate for small angles.
pub fn attitude_difference(a: &[f64], b: &[f64]) -> DVec3 {
    let qa = DQuat::from_xyzw(a[1], a[2], a[3], a[0]);
    let qb = DQuat::from_xyzw(b[1], b[2], b[3], b[0]);
    let mut d = qb.inverse() * qa;
    if d.w < 0.0 {
        d = -d;
    }
    let v = DVec3::new(d.x, d.y, d.z);
    let s = v.length();
    if s < 1e-300 {
        2.0 * v
    } else {
        v * (2.0 * s.atan2(d.w) / s)
    }
}

/// The error coordinates from `b` to `a` (`retract(b, dx) = a`).
pub fn difference(a: &SpatialStateVec, b: &SpatialStateVec, n: usize, dx: &mut [f64]) {
    let (nc, nd) = (7 + n, 6 + n);
    for i in 0..3 {
        dx[i] = a[i] - b[i];
    }
    let phi = attitude_difference(&a[3..7], &b[3..7]);
    dx[3..6].copy_from_slice(&phi.to_array());
    for i in 0..n {
        dx[6 + i] = a[7 + i] - b[7 + i];
    }
    for i in 0..nd {
        dx[nd + i] = a[nc + i] - b[nc + i];
    }
}

/// The state of a spatial sample (`[q; u]`).
pub fn measured_state(s: &SpatialSample) -> SpatialStateVec {
    let (nc, nd) = (s.n_coords(), s.n_dof());
    let mut x = [0.0; super::dynamics::SPATIAL_MAX_STATE];
    x[..nc].copy_from_slice(&s.q[..nc]);
    x[nc..nc + nd].copy_from_slice(&s.dq[..nd]);
    x
}

/// The forces between `samples[k]` and `samples[k + 1]`: linear in time.
fn force_at(samples: &[SpatialSample], k: usize, t: f64, out: &mut SpatialRates) {
    let (a, b) = (&samples[k], &samples[(k + 1).min(samples.len() - 1)]);
    let w = if b.t > a.t {
        ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    for i in 0..SPATIAL_MAX_DOF {
        out[i] = a.tau[i] + w * (b.tau[i] - a.tau[i]);
    }
}

/// The model of the measurements: dynamics, unknown parameters (reported form), noise; and
/// the one-step and output Jacobians at the last linearisation. Buffers sized in `new`.
#[derive(Debug, Clone)]
pub struct SpatialOutputModel {
    pub dynamics: SpatialForwardDynamics,
    n_links: usize,
    unknown: Vec<SpatialParamId>,
    noise: NoiseConfig,
    /// the noise of each error coordinate (the unit of the state unknowns)
    x_scale: [f64; SPATIAL_MAX_ERR],
    /// the unit of each unknown parameter
    p_scale: [f64; SPATIAL_MAX_PARAMS],
    /// `d dx_(k+1) / d dx_k`
    pub phi: DMatrix<f64>,
    /// `d dx_(k+1) / dz_theta`
    pub gamma: DMatrix<f64>,
    /// `d udot_k / d dx_k`
    pub a: DMatrix<f64>,
    /// `d udot_k / dz_theta`
    pub b: DMatrix<f64>,
}

impl SpatialOutputModel {
    /// `reported`: every parameter's value in reported form (the units of the unknowns are
    /// taken from them).
    pub fn new(
        geometry: &SpatialGeometry,
        unknown: &[SpatialParamId],
        reported: &[f64],
        noise: &NoiseConfig,
    ) -> SpatialOutputModel {
        let n = geometry.n_links;
        let (nd, p) = (6 + n, unknown.len());
        let mut x_scale = [0.0; SPATIAL_MAX_ERR];
        for (i, v) in x_scale.iter_mut().enumerate().take(2 * nd) {
            *v = if (3..6).contains(&i) {
                noise.attitude.unwrap_or(noise.q)
            } else if i < nd {
                noise.q
            } else {
                noise.dq
            };
        }
        let mut p_scale = [0.0; SPATIAL_MAX_PARAMS];
        for (j, id) in unknown.iter().enumerate() {
            p_scale[j] = param_unit(reported, *id);
        }
        SpatialOutputModel {
            dynamics: SpatialForwardDynamics::new(geometry),
            n_links: n,
            unknown: unknown.to_vec(),
            noise: *noise,
            x_scale,
            p_scale,
            phi: DMatrix::zeros(2 * nd, 2 * nd),
            gamma: DMatrix::zeros(2 * nd, p),
            a: DMatrix::zeros(nd, 2 * nd),
            b: DMatrix::zeros(nd, p),
        }
    }

    pub fn n_links(&self) -> usize {
        self.n_links
    }

    pub fn n_dof(&self) -> usize {
        6 + self.n_links
    }

    /// Error-state dimension `2 n_dof`.
    pub fn nx(&self) -> usize {
        2 * self.n_dof()
    }

    /// Number of unknown parameters.
    pub fn p(&self) -> usize {
        self.unknown.len()
    }

    /// Unknowns of a fit `nx + p`.
    pub fn nz(&self) -> usize {
        self.nx() + self.p()
    }

    pub fn unknown(&self) -> &[SpatialParamId] {
        &self.unknown
    }

    pub fn noise(&self) -> &NoiseConfig {
        &self.noise
    }

    /// Unit of error coordinate `i` in z (its measurement noise).
    pub fn x_scale(&self, i: usize) -> f64 {
        self.x_scale[i]
    }

    /// Unit of unknown parameter `j` in z.
    pub fn p_scale(&self, j: usize) -> f64 {
        self.p_scale[j]
    }

    fn state_step(&self, i: usize) -> f64 {
        (STATE_STEP * self.x_scale[i]).max(1e-9)
    }

    /// Every parameter in reported form with unknown `j` moved by `dz` of its units, to the
    /// barycentric form of the dynamics.
    fn barycentric(&self, reported: &[f64], j: Option<usize>, dz: f64, out: &mut [f64]) {
        let mut rep = [0.0; SPATIAL_MAX_PARAMS];
        let len = reported.len().min(SPATIAL_MAX_PARAMS);
        rep[..len].copy_from_slice(&reported[..len]);
        if let Some(j) = j {
            rep[self.unknown[j].index()] += dz * self.p_scale[j];
        }
        for k in 0..self.n_links + 1 {
            let mut body = [0.0; 10];
            body.copy_from_slice(&rep[10 * k..10 * k + 10]);
            out[10 * k..10 * k + 10].copy_from_slice(&to_barycentric(&body));
        }
    }

    /// The predicted accelerations at `x` with the forces `tau` (parameters in reported form).
    pub fn accelerations(
        &mut self,
        x: &SpatialStateVec,
        tau: &[f64],
        reported: &[f64],
        out: &mut SpatialRates,
    ) -> Result<(), DynamicsError> {
        let mut theta = [0.0; SPATIAL_MAX_PARAMS];
        self.barycentric(reported, None, 0.0, &mut theta);
        self.dynamics.accelerations(x, &theta, tau, out)
    }

    /// `a`, `b` at `x` (central differences of the forward dynamics) and the accelerations.
    pub fn output_jacobian(
        &mut self,
        x: &SpatialStateVec,
        tau: &[f64],
        reported: &[f64],
        udot: &mut SpatialRates,
    ) -> Result<(), DynamicsError> {
        let (n, nd, nx) = (self.n_links, self.n_dof(), self.nx());
        let mut theta = [0.0; SPATIAL_MAX_PARAMS];
        self.barycentric(reported, None, 0.0, &mut theta);
        self.dynamics.accelerations(x, &theta, tau, udot)?;
        let (mut up, mut um) = ([0.0; SPATIAL_MAX_DOF], [0.0; SPATIAL_MAX_DOF]);
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for i in 0..nx {
            let h = self.state_step(i);
            dx[i] = h;
            let xp = retract(x, &dx, n);
            dx[i] = -h;
            let xm = retract(x, &dx, n);
            dx[i] = 0.0;
            self.dynamics.accelerations(&xp, &theta, tau, &mut up)?;
            self.dynamics.accelerations(&xm, &theta, tau, &mut um)?;
            for r in 0..nd {
                self.a[(r, i)] = (up[r] - um[r]) / (2.0 * h);
            }
        }
        let mut tw = [0.0; SPATIAL_MAX_PARAMS];
        for j in 0..self.p() {
            self.barycentric(reported, Some(j), THETA_STEP, &mut tw);
            self.dynamics.accelerations(x, &tw, tau, &mut up)?;
            self.barycentric(reported, Some(j), -THETA_STEP, &mut tw);
            self.dynamics.accelerations(x, &tw, tau, &mut um)?;
            for r in 0..nd {
                self.b[(r, j)] = (up[r] - um[r]) / (2.0 * THETA_STEP);
            }
        }
        Ok(())
    }

    /// One RK4 step from `samples[k]`'s time to `samples[k + 1]`'s (the forces linear between
    /// them) of the state `x`; with `jacobian`, `phi` and `gamma` there.
    pub fn step(
        &mut self,
        x: &SpatialStateVec,
        samples: &[SpatialSample],
        k: usize,
        reported: &[f64],
        jacobian: bool,
    ) -> Result<SpatialStateVec, DynamicsError> {
        let (t, h) = (samples[k].t, samples[k + 1].t - samples[k].t);
        let force = |t: f64, out: &mut SpatialRates| force_at(samples, k, t, out);
        let mut theta = [0.0; SPATIAL_MAX_PARAMS];
        self.barycentric(reported, None, 0.0, &mut theta);
        let next = self.dynamics.rk4_step(x, t, h, &theta, &force)?;
        if !jacobian {
            return Ok(next);
        }
        let (n, nx) = (self.n_links, self.nx());
        let (mut ep, mut em) = ([0.0; SPATIAL_MAX_ERR], [0.0; SPATIAL_MAX_ERR]);
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for i in 0..nx {
            let s = self.state_step(i);
            dx[i] = s;
            let fp = self
                .dynamics
                .rk4_step(&retract(x, &dx, n), t, h, &theta, &force)?;
            dx[i] = -s;
            let fm = self
                .dynamics
                .rk4_step(&retract(x, &dx, n), t, h, &theta, &force)?;
            dx[i] = 0.0;
            difference(&fp, &next, n, &mut ep);
            difference(&fm, &next, n, &mut em);
            for r in 0..nx {
                self.phi[(r, i)] = (ep[r] - em[r]) / (2.0 * s);
            }
        }
        let mut tw = [0.0; SPATIAL_MAX_PARAMS];
        for j in 0..self.p() {
            self.barycentric(reported, Some(j), THETA_STEP, &mut tw);
            let fp = self.dynamics.rk4_step(x, t, h, &tw, &force)?;
            self.barycentric(reported, Some(j), -THETA_STEP, &mut tw);
            let fm = self.dynamics.rk4_step(x, t, h, &tw, &force)?;
            difference(&fp, &next, n, &mut ep);
            difference(&fm, &next, n, &mut em);
            for r in 0..nx {
                self.gamma[(r, j)] = (ep[r] - em[r]) / (2.0 * THETA_STEP);
            }
        }
        Ok(next)
    }

    /// The simulated trajectory from `x0` along the samples' forces (parameters in reported
    /// form): one state per sample.
    pub fn simulate(
        &mut self,
        x0: &SpatialStateVec,
        samples: &[SpatialSample],
        reported: &[f64],
    ) -> Result<Vec<SpatialStateVec>, DynamicsError> {
        let mut out = Vec::with_capacity(samples.len());
        out.push(*x0);
        for k in 0..samples.len().saturating_sub(1) {
            let next = self.step(&out[k], samples, k, reported, false)?;
            out.push(next);
        }
        Ok(out)
    }
}

/// The unit of a parameter in z: its own size, or where it is 0 a size of its kind (a CoM
/// component: 1 cm; a product of inertia: 1 % of the body's largest moment).
fn param_unit(reported: &[f64], id: SpatialParamId) -> f64 {
    let v = reported[id.index()].abs();
    if v > 0.0 {
        return v;
    }
    let body = &reported[10 * id.body..10 * id.body + 10];
    if id.param.is_com() {
        0.01
    } else {
        let big = body[4].abs().max(body[5].abs()).max(body[6].abs());
        if big > 0.0 {
            0.01 * big
        } else {
            1.0
        }
    }
}

/// `S_k = d dx_k / dz` along a trajectory (error-state units per unit of z).
#[derive(Debug, Clone)]
pub struct SpatialSensitivity {
    s: DMatrix<f64>,
    work: DMatrix<f64>,
}

impl SpatialSensitivity {
    pub fn new(m: &SpatialOutputModel) -> SpatialSensitivity {
        SpatialSensitivity {
            s: DMatrix::zeros(m.nx(), m.nz()),
            work: DMatrix::zeros(m.nx(), m.nz()),
        }
    }

    /// At the start state: `S = [diag(sigma_x) | 0]`.
    pub fn start(&mut self, m: &SpatialOutputModel) {
        self.s.fill(0.0);
        for i in 0..m.nx() {
            self.s[(i, i)] = m.x_scale(i);
        }
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.s[(i, j)]
    }

    /// `S <- Phi S + [0 | Gamma]` with the model's last step Jacobians.
    pub fn advance(&mut self, m: &SpatialOutputModel) {
        let (nx, nz) = (m.nx(), m.nz());
        self.work.gemm(1.0, &m.phi, &self.s, 0.0);
        for r in 0..nx {
            for c in nx..nz {
                self.work[(r, c)] += m.gamma[(r, c - nx)];
            }
        }
        std::mem::swap(&mut self.s, &mut self.work);
    }
}

/// One Gauss-Newton linearisation of the spatial output-error fit, sample by sample.
#[derive(Debug, Clone)]
pub struct SpatialPass {
    pub info: SpatialSqrtInfo,
    pub sens: SpatialSensitivity,
    /// predicted state at the next sample to take
    pub x: SpatialStateVec,
    /// sum of the whitened squared residuals at the linearisation point
    pub cost: f64,
}

impl SpatialPass {
    pub fn new(m: &SpatialOutputModel) -> SpatialPass {
        SpatialPass {
            info: SpatialSqrtInfo::new(m.nz()),
            sens: SpatialSensitivity::new(m),
            x: [0.0; super::dynamics::SPATIAL_MAX_STATE],
            cost: 0.0,
        }
    }

    /// Starts at state `x0` with no information.
    pub fn begin(&mut self, m: &SpatialOutputModel, x0: &SpatialStateVec) {
        self.info.reset(m.nz());
        self.sens.start(m);
        self.x = *x0;
        self.cost = 0.0;
    }

    /// Takes `samples[k]` (predicted state `self.x`): its `3 n_dof` whitened residual rows;
    /// then steps the prediction and its sensitivity to `samples[k + 1]`.
    pub fn take(
        &mut self,
        m: &mut SpatialOutputModel,
        reported: &[f64],
        samples: &[SpatialSample],
        k: usize,
    ) -> Result<(), DynamicsError> {
        let s = &samples[k];
        let (n, nd, nx, nz) = (m.n_links(), m.n_dof(), m.nx(), m.nz());
        let mut udot = [0.0; SPATIAL_MAX_DOF];
        m.output_jacobian(&self.x, &s.tau, reported, &mut udot)?;
        let mut res = [0.0; SPATIAL_MAX_ERR];
        difference(&measured_state(s), &self.x, n, &mut res);
        let mut row = [0.0; SPATIAL_MAX_Z];
        for i in 0..nx {
            let sd = m.x_scale(i);
            for (c, v) in row.iter_mut().enumerate().take(nz) {
                *v = self.sens.get(i, c) / sd;
            }
            let r = res[i] / sd;
            self.cost += r * r;
            self.info.add_row(&row, r);
        }
        let sd = m.noise().ddq;
        for i in 0..nd {
            for (c, v) in row.iter_mut().enumerate().take(nz) {
                let mut a = if c >= nx { m.b[(i, c - nx)] } else { 0.0 };
                for j in 0..nx {
                    a += m.a[(i, j)] * self.sens.get(j, c);
                }
                *v = a / sd;
            }
            let r = (s.ddq[i] - udot[i]) / sd;
            self.cost += r * r;
            self.info.add_row(&row, r);
        }
        if k + 1 < samples.len() {
            let x = self.x;
            self.x = m.step(&x, samples, k, reported, true)?;
            self.sens.advance(m);
        }
        Ok(())
    }
}

/// Failure of a spatial batch fit.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SpatialFitError {
    #[error("the fit's simulation failed at sample {sample}: {source}")]
    Dynamics {
        sample: usize,
        source: DynamicsError,
    },
    #[error("the fit's information is singular (an unknown is not excited)")]
    Singular,
    #[error("no samples")]
    Empty,
}

/// What a fit ended with.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialFit {
    /// every parameter in reported form (the fitted unknowns in place)
    pub reported: Vec<f64>,
    /// the fitted start state
    pub x0: SpatialStateVec,
    /// whitened squared residuals per row at the last linearisation
    pub chi2_per_row: f64,
}

/// Maximum-likelihood fit of `(x_0, theta_u)` to every sample by `iterations` Gauss-Newton
/// steps from `reported` (the unknowns' guesses) and the first sample's state.
pub fn fit(
    m: &mut SpatialOutputModel,
    samples: &[SpatialSample],
    reported: &[f64],
    iterations: usize,
) -> Result<SpatialFit, SpatialFitError> {
    let first = samples.first().ok_or(SpatialFitError::Empty)?;
    let (n, nx) = (m.n_links(), m.nx());
    let mut rep = reported.to_vec();
    let mut x0 = measured_state(first);
    let mut pass = SpatialPass::new(m);
    let mut dz = [0.0; SPATIAL_MAX_Z];
    let mut chi2_per_row = 0.0;
    for _ in 0..iterations {
        pass.begin(m, &x0);
        for k in 0..samples.len() {
            pass.take(m, &rep, samples, k)
                .map_err(|source| SpatialFitError::Dynamics { sample: k, source })?;
        }
        chi2_per_row = pass.cost / pass.info.rows().max(1) as f64;
        if !pass.info.solve(&mut dz) {
            return Err(SpatialFitError::Singular);
        }
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for i in 0..nx {
            dx[i] = dz[i] * m.x_scale(i);
        }
        x0 = retract(&x0, &dx, n);
        for j in 0..m.p() {
            rep[m.unknown()[j].index()] += dz[nx + j] * m.p_scale(j);
        }
    }
    Ok(SpatialFit {
        reported: rep,
        x0,
        chi2_per_row,
    })
}
