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
//! One-step sensitivities `Phi_k = d dx_(k+1) / d dx_k`, `Gamma_k = d dx_(k+1) / dz_theta` by
//! the tangent (variational) RK4 of the same step ([`SpatialOutputModel::step`]): at each of
//! its 4 stages the acceleration's Jacobians in error coordinates, the state columns
//! `A = -M^-1 d(Y theta)/d dx` at fixed `udot` (eq. 26 along the motion: implicit function) by
//! central differences of the inverse dynamics (no mass matrix, no Cholesky per difference;
//! the base position and linear velocity columns exact zeros: the chain floats free, its
//! inverse dynamics does not see them; the rates' columns exact, as `Y theta` is quadratic in
//! `u`), the parameter columns exactly, `B = -M^-1 Y(q, u, udot) dtheta/dz` (eq. 26 is linear
//! in theta; `dtheta/dz` of the reported form analytic); chained through the stages in the
//! step's own coordinates (the quaternion's four, `dquat = 1/2 quat (0, dphi)`) and mapped to
//! the error coordinates of the normalised result. The output Jacobians `A`, `B` at a sample
//! are the step's first stage's. The tests check them against central differences of the RK4
//! step and of the forward dynamics, and the propagated `S_(k+1) = Phi_k S_k + [0 | Gamma_k]`
//! against central differences of whole simulated trajectories
//! (`tests/spatial_tangent_jacobian.rs`, `tests/spatial_output_error.rs`). [`SpatialPass`] takes
//! the whitened residual rows of one sample after the other into a square-root information
//! accumulator ([`crate::sqrt_info::SqrtInfoN`], the planar code at the spatial size): the
//! Gauss-Newton step of a fit ([`fit`]), the Fisher information of the bound ([`super::crb`]).

use super::dynamics::{
    RatesColumn, SpatialForwardDynamics, SpatialRates, SpatialStateVec, SPATIAL_MAX_STATE,
};
use super::kinematics::SpatialGeometry;
use crate::dynamics::DynamicsError;
use crate::sqrt_info::SqrtInfoN;
use glam::{DQuat, DVec3};
use nalgebra::{DMatrix, SMatrix};
use shared_types::spatial::{
    parallel_axis, to_barycentric, SpatialParamId, SpatialSample, SPATIAL_MAX_DOF,
    SPATIAL_MAX_PARAMS,
};
use shared_types::NoiseConfig;

/// Largest error state `2 n_dof`.
pub const SPATIAL_MAX_ERR: usize = 2 * SPATIAL_MAX_DOF;
/// Largest number of unknowns of a spatial fit: an error state plus every parameter.
pub const SPATIAL_MAX_Z: usize = SPATIAL_MAX_ERR + SPATIAL_MAX_PARAMS;
/// The square-root information accumulator of spatial fits.
pub type SpatialSqrtInfo = SqrtInfoN<SPATIAL_MAX_Z>;

/// Difference step of the inverse dynamics on an angle (attitude, joint; rad): truncation
/// `h^2 / 6` and rounding `1e-16 / h` of the derivative both ~1e-11 of it.
const ANGLE_STEP: f64 = 1e-5;
/// Difference step on a rate (rad/s): `Y theta` is quadratic in the rates, so the central
/// difference is exact at any step; a large one keeps the rounding small.
const RATE_STEP: f64 = 1e-2;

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
    /// the workspace of the linearisations and of the step's tangent
    lin: Linearisation,
}

/// The acceleration's Jacobians at one point (a stage of the RK4 or a sample) in error
/// coordinates, and the tangent of the RK4 step in its own coordinates (`n_coords + n_dof`
/// rows: the quaternion's four) over the error state and the parameters (`nz` columns).
#[derive(Debug, Clone)]
struct Linearisation {
    a: SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_ERR>,
    b: SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS>,
    /// `d theta (barycentric, the unknown's body's ten) / dz_j` at the reported values
    dtheta: [[f64; 10]; SPATIAL_MAX_PARAMS],
    /// the tangent at the step's start, at the stage, the stages' weighted sum
    start: DMatrix<f64>,
    stage: DMatrix<f64>,
    sum: DMatrix<f64>,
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
        let (ns, nz) = (2 * nd + 1, 2 * nd + p);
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
            lin: Linearisation {
                a: SMatrix::zeros(),
                b: SMatrix::zeros(),
                dtheta: [[0.0; 10]; SPATIAL_MAX_PARAMS],
                start: DMatrix::zeros(ns, nz),
                stage: DMatrix::zeros(ns, nz),
                sum: DMatrix::zeros(ns, nz),
            },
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

    /// Every parameter in reported form to the barycentric form of the dynamics.
    fn barycentric(&self, reported: &[f64], out: &mut [f64]) {
        for k in 0..self.n_links + 1 {
            let mut body = [0.0; 10];
            body.copy_from_slice(&reported[10 * k..10 * k + 10]);
            out[10 * k..10 * k + 10].copy_from_slice(&to_barycentric(&body));
        }
    }

    /// The barycentric parameters and, into `lin.dtheta`, their derivatives along each unknown
    /// (per unit of z) at `reported`: `[m, m c, I_C + m S(c)]` with `S(c)` the parallel-axis
    /// term of `to_barycentric`.
    fn parameters(&mut self, reported: &[f64], theta: &mut [f64]) {
        self.barycentric(reported, theta);
        for (j, id) in self.unknown.iter().enumerate() {
            let body = &reported[10 * id.body..10 * id.body + 10];
            let (m, c) = (body[0], [body[1], body[2], body[3]]);
            let mut d = [0.0; 10];
            match id.param.offset() {
                0 => {
                    d[1..4].copy_from_slice(&c);
                    d[4..].copy_from_slice(&parallel_axis(c));
                    d[0] = 1.0;
                }
                o @ 1..=3 => {
                    let [x, y, z] = c;
                    // d S(c) / d c_i
                    let ds = match o {
                        1 => [0.0, 2.0 * x, 2.0 * x, -y, -z, 0.0],
                        2 => [2.0 * y, 0.0, 2.0 * y, -x, 0.0, -z],
                        _ => [2.0 * z, 2.0 * z, 0.0, 0.0, -x, -y],
                    };
                    d[o] = m;
                    for (e, v) in ds.iter().enumerate() {
                        d[4 + e] = m * v;
                    }
                }
                o => d[o] = 1.0,
            }
            for v in &mut d {
                *v *= self.p_scale[j];
            }
            self.lin.dtheta[j] = d;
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
        self.barycentric(reported, &mut theta);
        self.dynamics.accelerations(x, &theta, tau, out)
    }

    /// `a`, `b` at `x` and the accelerations (forces `tau`, parameters in reported form).
    pub fn output_jacobian(
        &mut self,
        x: &SpatialStateVec,
        tau: &[f64],
        reported: &[f64],
        udot: &mut SpatialRates,
    ) -> Result<(), DynamicsError> {
        let mut theta = [0.0; SPATIAL_MAX_PARAMS];
        self.parameters(reported, &mut theta);
        self.linearise(x, tau, &theta, udot)?;
        self.output_from_linearisation();
        Ok(())
    }

    fn output_from_linearisation(&mut self) {
        let (nd, nx, p) = (self.n_dof(), self.nx(), self.p());
        for r in 0..nd {
            for c in 0..nx {
                self.a[(r, c)] = self.lin.a[(r, c)];
            }
            for c in 0..p {
                self.b[(r, c)] = self.lin.b[(r, c)];
            }
        }
    }

    /// The accelerations at `x` (forces `tau`, barycentric `theta`, `lin.dtheta` set) and their
    /// Jacobians in error coordinates into `lin.a = d udot / d dx = -M^-1 d(Y theta)/d dx` at
    /// fixed `udot` (central differences of the inverse dynamics; the base position's and
    /// linear velocity's columns zero: the inverse dynamics does not depend on them) and
    /// `lin.b = d udot / dz_theta = -M^-1 Y(q, u, udot) dtheta/dz` (eq. 26: exact).
    fn linearise(
        &mut self,
        x: &SpatialStateVec,
        tau: &[f64],
        theta: &[f64],
        udot: &mut SpatialRates,
    ) -> Result<(), DynamicsError> {
        let (n, nd, nx, p) = (self.n_links, self.n_dof(), self.nx(), self.p());
        self.dynamics.accelerations(x, theta, tau, udot)?;
        let (mut fp, mut fm) = ([0.0; SPATIAL_MAX_DOF], [0.0; SPATIAL_MAX_DOF]);
        let mut dx = [0.0; SPATIAL_MAX_ERR];
        for r in 0..nd {
            for c in (0..3).chain(nd..nd + 3) {
                self.lin.a[(r, c)] = 0.0;
            }
        }
        for i in (3..nd).chain(nd + 3..nx) {
            let h = if i < nd { ANGLE_STEP } else { RATE_STEP };
            dx[i] = h;
            let xp = retract(x, &dx, n);
            dx[i] = -h;
            let xm = retract(x, &dx, n);
            dx[i] = 0.0;
            if i < nd {
                self.dynamics.inverse_dynamics(&xp, udot, theta, &mut fp);
                self.dynamics.inverse_dynamics(&xm, udot, theta, &mut fm);
            } else {
                // the rates' columns at x's poses
                if i == nd + 3 {
                    self.dynamics.set_pose(x);
                }
                self.dynamics
                    .inverse_dynamics_at_pose(&xp, udot, theta, &mut fp);
                self.dynamics
                    .inverse_dynamics_at_pose(&xm, udot, theta, &mut fm);
            }
            let mut col = RatesColumn::zeros();
            for r in 0..nd {
                col[r] = (fm[r] - fp[r]) / (2.0 * h);
            }
            self.dynamics.solve_mass(&mut col);
            for r in 0..nd {
                self.lin.a[(r, i)] = col[r];
            }
        }
        let y = self.dynamics.regressor_at(x, udot);
        for j in 0..p {
            let body = self.unknown[j].body;
            for r in 0..nd {
                self.lin.b[(r, j)] = -(0..10)
                    .map(|e| y[(r, 10 * body + e)] * self.lin.dtheta[j][e])
                    .sum::<f64>();
            }
        }
        for j in 0..p {
            let mut col = RatesColumn::zeros();
            for r in 0..nd {
                col[r] = self.lin.b[(r, j)];
            }
            self.dynamics.solve_mass(&mut col);
            for r in 0..nd {
                self.lin.b[(r, j)] = col[r];
            }
        }
        Ok(())
    }

    /// One RK4 step from `samples[k]`'s time to `samples[k + 1]`'s (the forces linear between
    /// them) of the state `x`; with `jacobian`, `phi` and `gamma` there (the step's tangent,
    /// [`SpatialOutputModel::step_with_output`]).
    pub fn step(
        &mut self,
        x: &SpatialStateVec,
        samples: &[SpatialSample],
        k: usize,
        reported: &[f64],
        jacobian: bool,
    ) -> Result<SpatialStateVec, DynamicsError> {
        if !jacobian {
            let (t, h) = (samples[k].t, samples[k + 1].t - samples[k].t);
            let force = |t: f64, out: &mut SpatialRates| force_at(samples, k, t, out);
            let mut theta = [0.0; SPATIAL_MAX_PARAMS];
            self.barycentric(reported, &mut theta);
            return self.dynamics.rk4_step(x, t, h, &theta, &force);
        }
        self.tangent_step(x, samples, k, reported, None)
    }

    /// [`SpatialOutputModel::step`] with `phi`, `gamma`, and the output Jacobian `a`, `b` and
    /// the accelerations `udot` at `x` with `samples[k]`'s forces: those of the step's first
    /// stage (its forces are the sample's), else by [`SpatialOutputModel::output_jacobian`].
    pub fn step_with_output(
        &mut self,
        x: &SpatialStateVec,
        samples: &[SpatialSample],
        k: usize,
        reported: &[f64],
        udot: &mut SpatialRates,
    ) -> Result<SpatialStateVec, DynamicsError> {
        let nd = self.n_dof();
        let mut first = [0.0; SPATIAL_MAX_DOF];
        force_at(samples, k, samples[k].t, &mut first);
        if first[..nd] == samples[k].tau[..nd] {
            self.tangent_step(x, samples, k, reported, Some(udot))
        } else {
            self.output_jacobian(x, &samples[k].tau, reported, udot)?;
            self.tangent_step(x, samples, k, reported, None)
        }
    }

    /// The RK4 step of `SpatialForwardDynamics::rk4_step` (the same state, the same bits) with
    /// its tangent `[Phi | Gamma] = d dx_next / d(dx, z_theta)`: in the step's coordinates
    /// (position, quaternion, joints, rates) every stage's derivative `k_s = f(x_s)` has the
    /// tangent `K_s = F_s T_s + [0 | [0; B_s]]` at the stage's tangent `T_s` (`T_1` the
    /// retraction's, `dquat = 1/2 quat (0, dphi)`; `T_2 = T_1 + h/2 K_1`, ...), where `F_s` is
    /// the kinematic rows' exact derivative (`dquat/dt = 1/2 quat (0, w)`) and the rates'
    /// `A_s` on the error coordinates of `T_s` (`dphi = 2 vec(conj(quat) dquat) / |quat|^2`);
    /// `T_next = T_1 + h/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`, mapped to the error coordinates at
    /// the normalised result. Exact up to the central differences of `A_s`. With `output`, the
    /// first stage's `A`, `B` and accelerations become the output Jacobian `a`, `b`.
    fn tangent_step(
        &mut self,
        x: &SpatialStateVec,
        samples: &[SpatialSample],
        k: usize,
        reported: &[f64],
        mut output: Option<&mut SpatialRates>,
    ) -> Result<SpatialStateVec, DynamicsError> {
        let (n, nd, nx, nz) = (self.n_links, self.n_dof(), self.nx(), self.nz());
        let (nc, ns) = (7 + n, 2 * nd + 1);
        let (t, h) = (samples[k].t, samples[k + 1].t - samples[k].t);
        let mut theta = [0.0; SPATIAL_MAX_PARAMS];
        self.parameters(reported, &mut theta);
        // the retraction's tangent at x
        {
            let start = &mut self.lin.start;
            start.fill(0.0);
            let (qw, qv) = (x[3], DVec3::new(x[4], x[5], x[6]));
            for i in 0..3 {
                start[(i, i)] = 1.0;
                let e = DVec3::AXES[i];
                let dv = 0.5 * (qw * e + qv.cross(e));
                start[(3, 3 + i)] = -0.5 * qv[i];
                start[(4, 3 + i)] = dv.x;
                start[(5, 3 + i)] = dv.y;
                start[(6, 3 + i)] = dv.z;
            }
            for i in 6..nx {
                start[(i + 1, i)] = 1.0;
            }
        }
        self.lin.stage.copy_from(&self.lin.start);
        let mut f = [0.0; SPATIAL_MAX_DOF];
        let mut udot = [0.0; SPATIAL_MAX_DOF];
        let mut ks = [[0.0; SPATIAL_MAX_STATE]; 4];
        let mut xs = *x;
        // (time offset, weight to the next stage, weight in the sum) as in `rk4_step`
        let stages = [
            (0.0, 0.5, 1.0),
            (0.5, 0.5, 2.0),
            (0.5, 1.0, 2.0),
            (1.0, 0.0, 1.0),
        ];
        for (s, &(dt, ahead, weight)) in stages.iter().enumerate() {
            force_at(samples, k, t + dt * h, &mut f);
            self.linearise(&xs, &f, &theta, &mut udot)?;
            if s == 0 {
                if let Some(out) = output.take() {
                    *out = udot;
                    self.output_from_linearisation();
                }
            }
            let mut d = [0.0; SPATIAL_MAX_STATE];
            self.dynamics.kinematic_rates(&xs, &mut d);
            d[nc..nc + nd].copy_from_slice(&udot[..nd]);
            ks[s] = d;
            let (qw, qv) = (xs[3], DVec3::new(xs[4], xs[5], xs[6]));
            let w = DVec3::new(xs[nc + 3], xs[nc + 4], xs[nc + 5]);
            let norm2 = qw * qw + qv.length_squared();
            let lin = &mut self.lin;
            for c in 0..nz {
                let tc = &lin.stage.as_slice()[c * ns..c * ns + ns];
                // the column in error coordinates
                let mut e = [0.0; SPATIAL_MAX_ERR];
                e[..3].copy_from_slice(&tc[..3]);
                let (dqw, dqv) = (tc[3], DVec3::new(tc[4], tc[5], tc[6]));
                let dphi = 2.0 / norm2 * (qw * dqv - dqw * qv - qv.cross(dqv));
                e[3..6].copy_from_slice(&dphi.to_array());
                e[6..nx].copy_from_slice(&tc[7..ns]);
                let mut kc = [0.0; SPATIAL_MAX_STATE];
                kc[..3].copy_from_slice(&tc[nc..nc + 3]);
                let dw = DVec3::new(tc[nc + 3], tc[nc + 4], tc[nc + 5]);
                kc[3] = -0.5 * (dqv.dot(w) + qv.dot(dw));
                let dv = 0.5 * (dqw * w + qw * dw + dqv.cross(w) + qv.cross(dw));
                kc[4..7].copy_from_slice(&dv.to_array());
                kc[7..nc].copy_from_slice(&tc[nc + 6..ns]);
                let acc = &mut kc[nc..ns];
                if c >= nx {
                    for (r, o) in acc.iter_mut().enumerate() {
                        *o = lin.b[(r, c - nx)];
                    }
                }
                for (i, &ei) in e.iter().enumerate().take(nx) {
                    if ei != 0.0 {
                        let a_i = &lin.a.as_slice()[i * SPATIAL_MAX_DOF..i * SPATIAL_MAX_DOF + nd];
                        for (o, &air) in acc.iter_mut().zip(a_i) {
                            *o += air * ei;
                        }
                    }
                }
                let start = &lin.start.as_slice()[c * ns..c * ns + ns];
                let sum = &mut lin.sum.as_mut_slice()[c * ns..c * ns + ns];
                for r in 0..ns {
                    sum[r] = if s == 0 {
                        kc[r]
                    } else {
                        sum[r] + weight * kc[r]
                    };
                }
                let stage = &mut lin.stage.as_mut_slice()[c * ns..c * ns + ns];
                for r in 0..ns {
                    stage[r] = start[r] + ahead * h * kc[r];
                }
            }
            for i in 0..ns {
                xs[i] = x[i] + ahead * h * ks[s][i];
            }
        }
        let mut out = *x;
        for i in 0..ns {
            out[i] += h / 6.0 * (ks[0][i] + 2.0 * ks[1][i] + 2.0 * ks[2][i] + ks[3][i]);
        }
        // the tangent at the unnormalised result, to the error coordinates of the normalised
        let (uw, uv) = (out[3], DVec3::new(out[4], out[5], out[6]));
        let norm2 = uw * uw + uv.length_squared();
        let lin = &self.lin;
        for c in 0..nz {
            let start = &lin.start.as_slice()[c * ns..c * ns + ns];
            let sum = &lin.sum.as_slice()[c * ns..c * ns + ns];
            let mut tn = [0.0; SPATIAL_MAX_STATE];
            for r in 0..ns {
                tn[r] = start[r] + h / 6.0 * sum[r];
            }
            let (dqw, dqv) = (tn[3], DVec3::new(tn[4], tn[5], tn[6]));
            let dphi = 2.0 / norm2 * (uw * dqv - dqw * uv - uv.cross(dqv));
            let mut e = [0.0; SPATIAL_MAX_ERR];
            e[..3].copy_from_slice(&tn[..3]);
            e[3..6].copy_from_slice(&dphi.to_array());
            e[6..nx].copy_from_slice(&tn[7..ns]);
            for (r, &v) in e.iter().enumerate().take(nx) {
                if c < nx {
                    self.phi[(r, c)] = v;
                } else {
                    self.gamma[(r, c - nx)] = v;
                }
            }
        }
        self.dynamics.normalised(out)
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
        let stepping = k + 1 < samples.len();
        let next = if stepping {
            m.step_with_output(&self.x, samples, k, reported, &mut udot)?
        } else {
            m.output_jacobian(&self.x, &s.tau, reported, &mut udot)?;
            self.x
        };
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
        if stepping {
            self.x = next;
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
