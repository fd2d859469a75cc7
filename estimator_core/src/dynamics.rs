//! Forward dynamics of the planar free-floating chain from the estimated parameters, for the
//! output-error model (`output_error`): `M(q, theta) qddot + h(q, qdot, theta) = Q`, built from the
//! regressor's own structure (paper eq. 26, linear in theta):
//! - mass matrix `M = sum_k m_k Jv_k' Jv_k + Izz_k Jw_k' Jw_k` (the kinetic energy's Hessian),
//!   plus, with a first moment h_k about the reference point (the CoM unknown, `barycentric`),
//!   `Jv_k' p_k Jw_k + Jw_k' p_k' Jv_k`, `p_k = z x R_k h_k`,
//! - Coriolis/centrifugal forces `h = Y(q, qdot, 0) theta`,
//!
//! and RK4 steps between two samples with the logged forces interpolated ([`ForceSegment`]).
//! Tested against `sensor_sim`'s recursive Newton-Euler (an independent formulation) and
//! by energy: the work of the forces equals the change of kinetic energy.

use crate::kinematics::{perp, rotate, KinematicsData};
use crate::regressor::Regressor;
use nalgebra::SMatrix;
use shared_types::{BodyParam, Geometry, ParamId, Sample, MAX_DOF};

/// Largest state `x = [q; qdot]`.
pub const MAX_STATE: usize = 2 * MAX_DOF;
/// A state `x = [q(0..n); qdot(0..n)]` of an `n`-dof chain, packed at the front.
pub type StateVec = [f64; MAX_STATE];

/// The forward dynamics failed at a state.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    #[error("mass matrix not positive definite (parameters non-physical: a mass or izz <= 0)")]
    NotPositiveDefinite,
    #[error("non-finite acceleration (the simulated motion diverged)")]
    NonFinite,
}

/// The base position's coordinates `x`, `y` (the first of the state): the accelerations do
/// not depend on them (their columns of the state Jacobian are exact zeros).
pub const BASE_POSITION: usize = 2;

/// Samples whose forces the interpolation between two samples runs through.
pub const FORCE_NODES: usize = 4;

/// The generalized forces between two samples `k` and `k + 1`: Lagrange interpolation through
/// the forces of the [`FORCE_NODES`] samples around the segment (`k - 1 .. k + 2`, shifted at the
/// ends of the log: a cubic, the forces vary smoothly; a quadratic left a drift of 5e-7 rad/s
/// over 3 s), evaluated `delay` s earlier (a zero-order hold of length `h` in the log lags the
/// smooth signal by `h / 2`: INTERFACE.md `force_hold_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSegment {
    nodes: [(f64, [f64; MAX_DOF]); FORCE_NODES],
    count: usize,
    pub t0: f64,
    pub t1: f64,
    pub delay: f64,
}

impl ForceSegment {
    /// The segment from `samples[k]` to `samples[k + 1]` (`k + 1 < samples.len()`).
    pub fn new(samples: &[Sample], k: usize, delay: f64) -> ForceSegment {
        let count = samples.len().min(FORCE_NODES);
        let first = k.saturating_sub(1).min(samples.len() - count);
        let mut nodes = [(0.0, [0.0; MAX_DOF]); FORCE_NODES];
        for (j, node) in nodes.iter_mut().enumerate().take(count) {
            let s = &samples[first + j];
            *node = (s.t, s.tau);
        }
        ForceSegment {
            nodes,
            count,
            t0: samples[k].t,
            t1: samples[k + 1].t,
            delay,
        }
    }

    /// The forces at `t` (entries `0..n`).
    pub fn at(&self, t: f64, n: usize, out: &mut [f64; MAX_DOF]) {
        let t = t - self.delay;
        out[..n].fill(0.0);
        for j in 0..self.count {
            let tj = self.nodes[j].0;
            let mut l = 1.0;
            for i in 0..self.count {
                if i != j {
                    let ti = self.nodes[i].0;
                    l *= (t - ti) / (tj - ti);
                }
            }
            for (o, v) in out[..n].iter_mut().zip(&self.nodes[j].1) {
                *o += l * v;
            }
        }
    }
}

/// `z x (R_k h_k)`: the first moment about the reference point r_k in the inertial frame,
/// turned by 90 degrees. With it the kinetic energy of body k about r_k is
/// `m |v_r|^2 / 2 + w v_r . (z x R h) + izz_r w^2 / 2` (barycentric parameters, `barycentric`),
/// so the mass matrix gains `Jv' p Jw + Jw' p' Jv`; zero with the CoM known (h = 0).
#[inline]
fn first_moment_term(kin: &KinematicsData, theta: &[f64], k: usize) -> [f64; 2] {
    let h = [
        theta[ParamId::new(k, BodyParam::ComX).index()],
        theta[ParamId::new(k, BodyParam::ComY).index()],
    ];
    let [cs, sn] = kin.cos_sin[k];
    perp(rotate(cs, sn, h))
}

/// Solves `M x = b` in place for the symmetric `n x n` matrix whose lower triangle is in `m`,
/// by its Cholesky factor `L L'` (overwriting that triangle); false when `M` is not positive
/// definite (a pivot <= 0 or not finite).
fn cholesky_solve(m: &mut [[f64; MAX_DOF]; MAX_DOF], n: usize, b: &mut [f64; MAX_DOF]) -> bool {
    if !cholesky_factor(m, n) {
        return false;
    }
    cholesky_substitute(m, n, b);
    true
}

/// `L L'` of the symmetric matrix whose lower triangle is in `m`, into that triangle; false
/// when it is not positive definite.
fn cholesky_factor(m: &mut [[f64; MAX_DOF]; MAX_DOF], n: usize) -> bool {
    for j in 0..n {
        let mut d = m[j][j];
        for k in 0..j {
            d -= m[j][k] * m[j][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let ljj = d.sqrt();
        m[j][j] = ljj;
        for i in j + 1..n {
            let mut v = m[i][j];
            for k in 0..j {
                v -= m[i][k] * m[j][k];
            }
            m[i][j] = v / ljj;
        }
    }
    true
}

/// `b <- (L L')^-1 b` with the factor `L` of [`cholesky_factor`].
fn cholesky_substitute(l: &[[f64; MAX_DOF]; MAX_DOF], n: usize, b: &mut [f64; MAX_DOF]) {
    // L y = b, then L' x = y
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i][k] * b[k];
        }
        b[i] = v / l[i][i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= l[k][i] * b[k];
        }
        b[i] = v / l[i][i];
    }
}

/// Forward-dynamics workspace: the geometry in use and every buffer, sized once.
/// Most sub-steps a [`StageRecord`] holds (the error estimate's two half steps).
pub const RECORDED_SUBSTEPS: usize = 2;

/// The stages of recorded RK4 sub-steps ([`ForwardDynamics::rk4_substeps_recorded`]): each
/// stage's acceleration and the Cholesky factor of its mass matrix, in stage order.
#[derive(Debug, Clone)]
pub struct StageRecord {
    /// sub-steps recorded (0: none)
    pub substeps: usize,
    stages: usize,
    qdd: [[f64; MAX_DOF]; 4 * RECORDED_SUBSTEPS],
    factor: [[[f64; MAX_DOF]; MAX_DOF]; 4 * RECORDED_SUBSTEPS],
}

impl Default for StageRecord {
    fn default() -> Self {
        StageRecord {
            substeps: 0,
            stages: 0,
            qdd: [[0.0; MAX_DOF]; 4 * RECORDED_SUBSTEPS],
            factor: [[[0.0; MAX_DOF]; MAX_DOF]; 4 * RECORDED_SUBSTEPS],
        }
    }
}

#[derive(Debug, Clone)]
pub struct ForwardDynamics {
    geometry: Geometry,
    regressor: Regressor,
    sample: Sample,
    jv: [[[f64; 2]; MAX_DOF]; shared_types::MAX_BODIES],
    tau: [f64; MAX_DOF],
    /// Cholesky factor of the mass matrix of the last [`ForwardDynamics::accelerations`]
    mass_factor: [[f64; MAX_DOF]; MAX_DOF],
}

impl ForwardDynamics {
    pub fn new(geometry: &Geometry) -> ForwardDynamics {
        ForwardDynamics {
            geometry: *geometry,
            regressor: Regressor::new(),
            sample: Sample::zeroed(geometry.n_links),
            jv: [[[0.0; 2]; MAX_DOF]; shared_types::MAX_BODIES],
            tau: [0.0; MAX_DOF],
            mass_factor: [[0.0; MAX_DOF]; MAX_DOF],
        }
    }

    /// The geometry changes at a capture (the outmost body's CoM).
    pub fn set_geometry(&mut self, geometry: &Geometry) {
        self.geometry = *geometry;
        self.sample.n_links = geometry.n_links;
    }

    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    pub fn n_dof(&self) -> usize {
        self.geometry.n_dof()
    }

    /// `qddot = M^-1 (Q - h)` at `(q, qdot)` for the full parameter vector `theta` (column order
    /// of the regressor).
    pub fn accelerations(
        &mut self,
        q: &[f64],
        dq: &[f64],
        tau: &[f64],
        theta: &[f64],
        qdd: &mut [f64],
    ) -> Result<(), DynamicsError> {
        let n = self.n_dof();
        let g = self.geometry;
        self.sample.q[..n].copy_from_slice(&q[..n]);
        self.sample.dq[..n].copy_from_slice(&dq[..n]);
        self.sample.ddq = [0.0; MAX_DOF];
        // h = Y(q, qdot, 0) theta (eq. 26 at zero acceleration)
        self.regressor
            .forces(&g, &self.sample, theta, &mut self.tau);
        let kin: &KinematicsData = &self.regressor.kinematics;
        // M's lower triangle; body k moves with the dofs up to its own joint (k + 2) only
        let mut m = [[0.0; MAX_DOF]; MAX_DOF];
        for k in 0..g.n_bodies() {
            let reach = n.min(k + 3);
            for (dof, col) in self.jv[k].iter_mut().enumerate().take(reach) {
                *col = kin.com_jacobian_column(k, dof);
            }
            let mass = theta[ParamId::new(k, BodyParam::Mass).index()];
            let izz = theta[ParamId::new(k, BodyParam::Izz).index()];
            let p = first_moment_term(kin, theta, k);
            let has_first_moment = p[0] != 0.0 || p[1] != 0.0;
            // Jw_k = 1 on theta and q1..qk (dofs 2..=k+2, all below `reach`), 0 on x, y: the
            // inertia term izz Jw_i Jw_j is izz or an exact 0
            for i in 0..reach {
                let ji = self.jv[k][i];
                for j in 0..=i {
                    let jj = self.jv[k][j];
                    let mut v = mass * (ji[0] * jj[0] + ji[1] * jj[1]);
                    if j >= 2 {
                        v += izz;
                    }
                    if has_first_moment {
                        let wi = kin.angular_jacobian(k, i);
                        let wj = kin.angular_jacobian(k, j);
                        v +=
                            (ji[0] * p[0] + ji[1] * p[1]) * wj + (jj[0] * p[0] + jj[1] * p[1]) * wi;
                    }
                    m[i][j] += v;
                }
            }
        }
        let mut rhs = [0.0; MAX_DOF];
        for i in 0..n {
            rhs[i] = tau[i] - self.tau[i];
        }
        if !cholesky_solve(&mut m, n, &mut rhs) {
            return Err(DynamicsError::NotPositiveDefinite);
        }
        self.mass_factor = m;
        for i in 0..n {
            if !rhs[i].is_finite() {
                return Err(DynamicsError::NonFinite);
            }
            qdd[i] = rhs[i];
        }
        Ok(())
    }

    /// `x <- M^-1 x` with the mass matrix of the last successful
    /// [`ForwardDynamics::accelerations`] (its Cholesky factor).
    pub fn solve_mass(&self, x: &mut [f64; MAX_DOF]) {
        cholesky_substitute(&self.mass_factor, self.n_dof(), x);
    }

    /// The forces `Y(q, qdot, qddot) theta = M qddot + h` of the motion (paper eq. 26, the
    /// inverse dynamics).
    pub fn inverse_dynamics(
        &mut self,
        q: &[f64],
        dq: &[f64],
        qdd: &[f64],
        theta: &[f64],
        out: &mut [f64; MAX_DOF],
    ) {
        let n = self.n_dof();
        self.sample.q[..n].copy_from_slice(&q[..n]);
        self.sample.dq[..n].copy_from_slice(&dq[..n]);
        self.sample.ddq[..n].copy_from_slice(&qdd[..n]);
        self.regressor
            .forces(&self.geometry, &self.sample, theta, &mut out[..]);
    }

    /// Builds the regressor `Y(q, qdot, qddot)` (paper eq. 26; [`ForwardDynamics::regressor`]),
    /// its first-moment columns only with `first_moments` (else zero).
    pub fn build_regressor(&mut self, q: &[f64], dq: &[f64], qdd: &[f64], first_moments: bool) {
        let n = self.n_dof();
        self.sample.q[..n].copy_from_slice(&q[..n]);
        self.sample.dq[..n].copy_from_slice(&dq[..n]);
        self.sample.ddq[..n].copy_from_slice(&qdd[..n]);
        if first_moments {
            self.regressor.build(&self.geometry, &self.sample);
        } else {
            self.regressor
                .build_known_coms(&self.geometry, &self.sample);
        }
    }

    /// The workspace's regressor: Y of the last [`ForwardDynamics::build_regressor`].
    pub fn regressor(&self) -> &Regressor {
        &self.regressor
    }

    /// The acceleration `qddot` at `x` and its state Jacobian `a = d qddot / dx`: along the
    /// motion `Y(q, qdot, qddot) theta = Q` (eq. 26), so `a = -M^-1 d(Y theta)/dx` at fixed
    /// `qddot` (implicit function), here by central differences of the inverse dynamics with the
    /// step `steps[i]` on coordinate `i`: no mass matrix nor solve per difference. The chain
    /// floats free (no gravity, the forces given), so the motion does not depend on where the
    /// base is: the base position's columns are exact zeros. M's factor stays for
    /// [`ForwardDynamics::solve_mass`].
    pub fn acceleration_state_jacobian(
        &mut self,
        x: &StateVec,
        tau: &[f64],
        theta: &[f64],
        steps: &[f64],
        qdd: &mut [f64; MAX_DOF],
        a: &mut SMatrix<f64, MAX_DOF, MAX_STATE>,
    ) -> Result<(), DynamicsError> {
        let n = self.n_dof();
        self.accelerations(&x[..n], &x[n..2 * n], tau, theta, qdd)?;
        self.state_jacobian_at(x, theta, steps, qdd, a);
        Ok(())
    }

    /// [`ForwardDynamics::acceleration_state_jacobian`] at stage `stage` of the sub-steps in
    /// `record` (its state `x`; `(record, stage)`): the recorded acceleration and mass factor instead of the forward
    /// dynamics again (the same bits: the same state, the same evaluation).
    pub fn recorded_state_jacobian(
        &mut self,
        x: &StateVec,
        theta: &[f64],
        steps: &[f64],
        (record, stage): (&StageRecord, usize),
        qdd: &mut [f64; MAX_DOF],
        a: &mut SMatrix<f64, MAX_DOF, MAX_STATE>,
    ) {
        *qdd = record.qdd[stage];
        self.mass_factor = record.factor[stage];
        self.state_jacobian_at(x, theta, steps, qdd, a);
    }

    /// `a = -M^-1 d(Y theta)/dx` at `x` with its acceleration `qdd` (M's factor in place).
    fn state_jacobian_at(
        &mut self,
        x: &StateVec,
        theta: &[f64],
        steps: &[f64],
        qdd: &[f64; MAX_DOF],
        a: &mut SMatrix<f64, MAX_DOF, MAX_STATE>,
    ) {
        let n = self.n_dof();
        self.sample.q[..n].copy_from_slice(&x[..n]);
        self.sample.dq[..n].copy_from_slice(&x[n..2 * n]);
        self.sample.ddq[..n].copy_from_slice(&qdd[..n]);
        let (mut fp, mut fm) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
        for r in 0..n {
            a[(r, 0)] = 0.0;
            a[(r, 1)] = 0.0;
        }
        for (i, &h) in steps.iter().enumerate().take(2 * n).skip(BASE_POSITION) {
            let at = x[i];
            for (call, (v, f)) in [(at + h, &mut fp), (at - h, &mut fm)]
                .into_iter()
                .enumerate()
            {
                self.set_coordinate(i, v);
                // a rate moves no position: after the first rate's kinematics at `x`'s
                // positions, those are kept
                if i > n || (i == n && call == 1) {
                    self.regressor.forces_same_positions(
                        &self.geometry,
                        &self.sample,
                        theta,
                        &mut f[..],
                    );
                } else {
                    self.regressor
                        .forces(&self.geometry, &self.sample, theta, &mut f[..]);
                }
            }
            self.set_coordinate(i, at);
            let mut col = [0.0; MAX_DOF];
            for r in 0..n {
                col[r] = (fm[r] - fp[r]) / (2.0 * h);
            }
            self.solve_mass(&mut col);
            for r in 0..n {
                a[(r, i)] = col[r];
            }
        }
    }

    /// State coordinate `i` (`[q; qdot]`) of the workspace's sample.
    fn set_coordinate(&mut self, i: usize, v: f64) {
        let n = self.n_dof();
        if i < n {
            self.sample.q[i] = v;
        } else {
            self.sample.dq[i - n] = v;
        }
    }

    /// `dx/dt = [qdot; qddot]` at `t` with the forces of `seg`; with `record`, its acceleration
    /// and mass factor into the next stage of the record.
    fn derivative(
        &mut self,
        x: &StateVec,
        t: f64,
        seg: &ForceSegment,
        theta: &[f64],
        out: &mut StateVec,
        record: &mut Option<&mut StageRecord>,
    ) -> Result<(), DynamicsError> {
        let n = self.n_dof();
        let mut tau = [0.0; MAX_DOF];
        seg.at(t, n, &mut tau);
        let mut qdd = [0.0; MAX_DOF];
        self.accelerations(&x[..n], &x[n..2 * n], &tau, theta, &mut qdd)?;
        out[..n].copy_from_slice(&x[n..2 * n]);
        out[n..2 * n].copy_from_slice(&qdd[..n]);
        if let Some(rec) = record {
            rec.qdd[rec.stages] = qdd;
            rec.factor[rec.stages] = self.mass_factor;
            rec.stages += 1;
        }
        Ok(())
    }

    /// One classical RK4 step from sample `seg.t0` to `seg.t1`.
    pub fn rk4_step(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        out: &mut StateVec,
    ) -> Result<(), DynamicsError> {
        self.rk4(x, seg.t0, seg.t1 - seg.t0, seg, theta, out, &mut None)
    }

    /// `substeps` (>= 1) equal classical RK4 steps from sample `seg.t0` to `seg.t1`, the forces
    /// of `seg` at every stage's time.
    pub fn rk4_substeps(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        substeps: usize,
        out: &mut StateVec,
    ) -> Result<(), DynamicsError> {
        self.substeps(x, seg, theta, substeps, out, &mut None)
    }

    /// [`ForwardDynamics::rk4_substeps`] (the same bits) with every stage's acceleration and
    /// mass factor in `record` (when `substeps` is at most [`RECORDED_SUBSTEPS`]; else nothing
    /// recorded), so a tangent of the same sub-steps (`output_error`) need not evaluate the
    /// forward dynamics again.
    pub fn rk4_substeps_recorded(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        substeps: usize,
        out: &mut StateVec,
        record: &mut StageRecord,
    ) -> Result<(), DynamicsError> {
        record.substeps = 0;
        record.stages = 0;
        let substeps = substeps.max(1);
        if substeps > RECORDED_SUBSTEPS {
            return self.substeps(x, seg, theta, substeps, out, &mut None);
        }
        self.substeps(x, seg, theta, substeps, out, &mut Some(&mut *record))?;
        record.substeps = substeps;
        Ok(())
    }

    fn substeps(
        &mut self,
        x: &StateVec,
        seg: &ForceSegment,
        theta: &[f64],
        substeps: usize,
        out: &mut StateVec,
        record: &mut Option<&mut StageRecord>,
    ) -> Result<(), DynamicsError> {
        let substeps = substeps.max(1);
        let h = (seg.t1 - seg.t0) / substeps as f64;
        let mut xs = *x;
        for i in 0..substeps {
            let t = seg.t0 + i as f64 * h;
            self.rk4(&xs, t, h, seg, theta, out, record)?;
            xs = *out;
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn rk4(
        &mut self,
        x: &StateVec,
        t: f64,
        h: f64,
        seg: &ForceSegment,
        theta: &[f64],
        out: &mut StateVec,
        record: &mut Option<&mut StageRecord>,
    ) -> Result<(), DynamicsError> {
        let m = 2 * self.n_dof();
        let (mut k1, mut k2, mut k3, mut k4) = (
            [0.0; MAX_STATE],
            [0.0; MAX_STATE],
            [0.0; MAX_STATE],
            [0.0; MAX_STATE],
        );
        let mut xs = *x;
        self.derivative(x, t, seg, theta, &mut k1, record)?;
        for i in 0..m {
            xs[i] = x[i] + 0.5 * h * k1[i];
        }
        self.derivative(&xs, t + 0.5 * h, seg, theta, &mut k2, record)?;
        for i in 0..m {
            xs[i] = x[i] + 0.5 * h * k2[i];
        }
        self.derivative(&xs, t + 0.5 * h, seg, theta, &mut k3, record)?;
        for i in 0..m {
            xs[i] = x[i] + h * k3[i];
        }
        self.derivative(&xs, t + h, seg, theta, &mut k4, record)?;
        *out = *x;
        for i in 0..m {
            out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        Ok(())
    }

    /// Kinetic energy `qdot' M qdot / 2` (for the energy test).
    pub fn kinetic_energy(&mut self, q: &[f64], dq: &[f64], theta: &[f64]) -> f64 {
        let n = self.n_dof();
        self.sample.q[..n].copy_from_slice(&q[..n]);
        self.sample.dq[..n].copy_from_slice(&dq[..n]);
        let mut kin = KinematicsData::new();
        kin.update(&self.geometry, &self.sample);
        let mut e = 0.0;
        for k in 0..self.geometry.n_bodies() {
            let (mut v, mut w) = ([0.0; 2], 0.0);
            for dof in 0..n {
                let j = kin.com_jacobian_column(k, dof);
                v[0] += j[0] * dq[dof];
                v[1] += j[1] * dq[dof];
                w += kin.angular_jacobian(k, dof) * dq[dof];
            }
            let mass = theta[ParamId::new(k, BodyParam::Mass).index()];
            let izz = theta[ParamId::new(k, BodyParam::Izz).index()];
            let p = first_moment_term(&kin, theta, k);
            e += 0.5 * (mass * (v[0] * v[0] + v[1] * v[1]) + izz * w * w)
                + w * (v[0] * p[0] + v[1] * p[1]);
        }
        e
    }
}
