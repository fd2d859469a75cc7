//! Forward dynamics of the spatial free-floating chain from the barycentric parameters, for an
//! output-error model: `M(q, theta) du + b(q, u, theta) = Q`, built from the spatial
//! regressor's own structure (linear in theta), as the planar [`crate::dynamics`]:
//! - mass matrix `M = sum_k Hessian of T_k`, with body k's kinetic energy in body axes
//!   `T_k = 1/2 m v.v + v.(w x h) + 1/2 w.(I_O w)` (`v`, `w` its origin's velocity and its
//!   angular velocity, `h = m c`), so with the Jacobian columns `jv_i`, `jw_i` (body axes)
//!   `M_ij = sum_k m jv_i.jv_j + jv_i.(jw_j x h) + jv_j.(jw_i x h) + jw_i.(I_O jw_j)`;
//! - bias forces `b = Y(q, u, 0) theta` (Coriolis, centrifugal and gyroscopic terms);
//!
//! and one RK4 step of the state `x = [q; u]` (q with the unit quaternion
//! `[x, y, z, qw, qx, qy, qz, q1..qn]`, `u = [v, w, dq]`, INTERFACE.md), the quaternion
//! advanced by `dquat = 1/2 quat (0, w)` (w in base axes) and normalised after the step.
//! Tested against `sensor_sim`'s recursive Newton-Euler (an independent formulation) and by
//! energy: the work of the forces equals the change of kinetic energy.

use super::kinematics::{SpatialGeometry, SpatialKinematics};
use super::regressor::{SpatialRegressor, SpatialRegressorMatrix};
use crate::dynamics::DynamicsError;
use glam::DVec3;
use nalgebra::{Cholesky, Const, SMatrix, SVector};
use shared_types::spatial::{SpatialSample, SPATIAL_MAX_COORDS, SPATIAL_MAX_DOF};

/// Largest state `x = [q; u]` of a spatial chain.
pub const SPATIAL_MAX_STATE: usize = SPATIAL_MAX_COORDS + SPATIAL_MAX_DOF;
/// A state `x = [q (n_coords); u (n_dof)]`, packed at the front.
pub type SpatialStateVec = [f64; SPATIAL_MAX_STATE];
/// Generalized forces or accelerations of a spatial chain (leading n_dof entries).
pub type SpatialRates = [f64; SPATIAL_MAX_DOF];

type MassMatrix = SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_DOF>;
/// A column of generalized forces or accelerations for the mass matrix's solves.
pub type RatesColumn = SVector<f64, SPATIAL_MAX_DOF>;

/// Forward-dynamics workspace (model: the geometry; data: the regressor and mass matrix).
#[derive(Debug, Clone)]
pub struct SpatialForwardDynamics {
    geometry: SpatialGeometry,
    regressor: Box<SpatialRegressor>,
    sample: SpatialSample,
    mass: MassMatrix,
    /// the Cholesky factor of the last [`SpatialForwardDynamics::accelerations`]'s mass matrix
    /// (identity beyond n_dof)
    factor: Option<Cholesky<f64, Const<SPATIAL_MAX_DOF>>>,
    /// the inverse dynamics' own kinematics (the regressor's are left as they are)
    inverse: SpatialKinematics,
}

impl SpatialForwardDynamics {
    pub fn new(geometry: &SpatialGeometry) -> Self {
        SpatialForwardDynamics {
            geometry: *geometry,
            regressor: Box::new(SpatialRegressor::new()),
            sample: SpatialSample::zeroed(geometry.n_links),
            mass: MassMatrix::zeros(),
            factor: None,
            inverse: SpatialKinematics::new(),
        }
    }

    pub fn geometry(&self) -> &SpatialGeometry {
        &self.geometry
    }

    pub fn n_dof(&self) -> usize {
        self.geometry.n_dof()
    }

    /// Number of coordinates (`7 + n`).
    pub fn n_coords(&self) -> usize {
        7 + self.geometry.n_links
    }

    /// Kinematics and `Y(q, u, 0)` at the state, then the mass matrix from the barycentric
    /// `theta` (ten per body).
    fn build(&mut self, x: &[f64], theta: &[f64]) {
        let (nc, nd) = (self.n_coords(), self.n_dof());
        self.sample.n_links = self.geometry.n_links;
        self.sample.q[..nc].copy_from_slice(&x[..nc]);
        self.sample.dq[..nd].copy_from_slice(&x[nc..nc + nd]);
        self.sample.ddq = [0.0; SPATIAL_MAX_DOF];
        self.regressor.build(&self.geometry, &self.sample);
        self.mass.fill(0.0);
        let kin = &self.regressor.kinematics;
        for k in 0..self.geometry.n_bodies() {
            let p = &theta[10 * k..10 * k + 10];
            let (m, h) = (p[0], DVec3::new(p[1], p[2], p[3]));
            let io = glam::DMat3::from_cols(
                DVec3::new(p[4], p[7], p[8]),
                DVec3::new(p[7], p[5], p[9]),
                DVec3::new(p[8], p[9], p[6]),
            );
            let rt = kin.rot[k].transpose();
            let moved = SpatialKinematics::n_dof_of(k);
            let mut jv = [DVec3::ZERO; SPATIAL_MAX_DOF];
            let mut jw = [DVec3::ZERO; SPATIAL_MAX_DOF];
            for dof in 0..moved {
                let (v, w) = kin.jacobian_column(k, dof);
                jv[dof] = rt * v;
                jw[dof] = rt * w;
            }
            for i in 0..moved {
                let (iw, wxh) = (io * jw[i], jw[i].cross(h));
                for j in 0..=i {
                    let v = m * jv[i].dot(jv[j])
                        + jv[j].dot(wxh)
                        + jv[i].dot(jw[j].cross(h))
                        + jw[j].dot(iw);
                    self.mass[(i, j)] += v;
                }
            }
        }
        for i in 0..nd {
            for j in 0..i {
                self.mass[(j, i)] = self.mass[(i, j)];
            }
        }
    }

    /// The mass matrix at coordinates `q` (leading n_dof block).
    pub fn mass_matrix(&mut self, x: &[f64], theta: &[f64]) -> &MassMatrix {
        self.build(x, theta);
        &self.mass
    }

    /// `du = M^-1 (Q - Y(q, u, 0) theta)` at the state `x`.
    pub fn accelerations(
        &mut self,
        x: &[f64],
        theta: &[f64],
        force: &[f64],
        out: &mut SpatialRates,
    ) -> Result<(), DynamicsError> {
        self.build(x, theta);
        let nd = self.n_dof();
        let mut bias = [0.0; SPATIAL_MAX_DOF];
        self.regressor.generalized_forces(theta, &mut bias);
        let mut rhs = SVector::<f64, SPATIAL_MAX_DOF>::zeros();
        let mut m = MassMatrix::identity();
        for i in 0..nd {
            rhs[i] = force[i] - bias[i];
            for j in 0..nd {
                m[(i, j)] = self.mass[(i, j)];
            }
        }
        self.factor = None;
        let ch = m.cholesky().ok_or(DynamicsError::NotPositiveDefinite)?;
        let du = ch.solve(&rhs);
        for i in 0..nd {
            if !du[i].is_finite() {
                return Err(DynamicsError::NonFinite);
            }
            out[i] = du[i];
        }
        self.factor = Some(ch);
        Ok(())
    }

    /// `col <- M^-1 col` with the mass matrix of the last successful
    /// [`SpatialForwardDynamics::accelerations`] (unchanged before any).
    pub fn solve_mass(&self, col: &mut RatesColumn) {
        if let Some(ch) = &self.factor {
            ch.solve_mut(col);
        }
    }

    /// The forces of the motion `Y(q, u, du) theta = M du + b` (paper eq. 26, the inverse
    /// dynamics) at the state `x` with the accelerations `du`
    /// ([`SpatialForwardDynamics::inverse_dynamics_at_pose`] at `x`'s poses).
    pub fn inverse_dynamics(
        &mut self,
        x: &[f64],
        du: &[f64],
        theta: &[f64],
        out: &mut SpatialRates,
    ) {
        self.set_pose(x);
        self.inverse_dynamics_at_pose(x, du, theta, out);
    }

    /// The poses of the coordinates of `x` for [`SpatialForwardDynamics::inverse_dynamics_at_pose`].
    pub fn set_pose(&mut self, x: &[f64]) {
        self.inverse.update_pose(&self.geometry, x);
    }

    /// The inverse dynamics at the poses of the last [`SpatialForwardDynamics::set_pose`] with
    /// the rates of `x` and the accelerations `du`: the regressor's body wrenches contracted
    /// with each body's ten parameters (`f = m a + alpha x h + w x (w x h)`, `n = I_O alpha +
    /// w x (I_O w) + h x a`, body axes, `n` about the body's origin), summed from the tip
    /// inwards (`F_k = f_k + F_(k+1)`, `N_k = n_k + N_(k+1) + lever_(k+1) x F_(k+1)`): joint k's
    /// force `z_k . N_k`, the base's `F_0` and `R_0' N_0` (`tau = sum_k Jv_k' f_k + Jw_k' n_k`
    /// without the Jacobians); no regressor matrix.
    pub fn inverse_dynamics_at_pose(
        &mut self,
        x: &[f64],
        du: &[f64],
        theta: &[f64],
        out: &mut SpatialRates,
    ) {
        let (nc, nd) = (self.n_coords(), self.n_dof());
        self.inverse
            .update_rates(&self.geometry, &x[nc..nc + nd], &du[..nd]);
        let kin = &self.inverse;
        *out = [0.0; SPATIAL_MAX_DOF];
        let (mut fsum, mut nsum) = (DVec3::ZERO, DVec3::ZERO);
        for k in (0..self.geometry.n_bodies()).rev() {
            let p = &theta[10 * k..10 * k + 10];
            let (m, h) = (p[0], DVec3::new(p[1], p[2], p[3]));
            let io = glam::DMat3::from_cols(
                DVec3::new(p[4], p[7], p[8]),
                DVec3::new(p[7], p[5], p[9]),
                DVec3::new(p[8], p[9], p[6]),
            );
            let (r, rt) = (kin.rot[k], kin.rot[k].transpose());
            let (a, w, alpha) = (rt * kin.accel[k], rt * kin.omega[k], rt * kin.alpha[k]);
            let f = r * (m * a + alpha.cross(h) + w.cross(w.cross(h)));
            let n = r * (io * alpha + w.cross(io * w) + h.cross(a));
            if k + 1 < self.geometry.n_bodies() {
                nsum += kin.lever[k + 1].cross(fsum);
            }
            fsum += f;
            nsum += n;
            if k >= 1 {
                out[5 + k] = kin.axis[k].dot(nsum);
            }
        }
        let base = kin.rot[0].transpose() * nsum;
        out[..3].copy_from_slice(&fsum.to_array());
        out[3..6].copy_from_slice(&base.to_array());
    }

    /// The regressor `Y(q, u, du)` at the state `x` with the accelerations `du` (paper eq. 26).
    pub fn regressor_at(&mut self, x: &[f64], du: &[f64]) -> &SpatialRegressorMatrix {
        let (nc, nd) = (self.n_coords(), self.n_dof());
        self.sample.n_links = self.geometry.n_links;
        self.sample.q[..nc].copy_from_slice(&x[..nc]);
        self.sample.dq[..nd].copy_from_slice(&x[nc..nc + nd]);
        self.sample.ddq[..nd].copy_from_slice(&du[..nd]);
        self.regressor.build(&self.geometry, &self.sample);
        &self.regressor.y
    }

    /// Kinetic energy `1/2 u' M u` at the state.
    pub fn kinetic_energy(&mut self, x: &[f64], theta: &[f64]) -> f64 {
        self.build(x, theta);
        let (nc, nd) = (self.n_coords(), self.n_dof());
        let u = &x[nc..nc + nd];
        0.5 * (0..nd)
            .map(|i| {
                (0..nd)
                    .map(|j| u[i] * self.mass[(i, j)] * u[j])
                    .sum::<f64>()
            })
            .sum::<f64>()
    }

    /// The coordinates' rates of `dx/dt` at the state (leading `n_coords` entries): `v`,
    /// `dquat = 1/2 quat (0, w)`, the joint rates.
    pub fn kinematic_rates(&self, x: &SpatialStateVec, dx: &mut SpatialStateVec) {
        let (nc, nd) = (self.n_coords(), self.n_dof());
        let u = &x[nc..nc + nd];
        dx[..3].copy_from_slice(&u[..3]);
        // dquat = 1/2 quat * (0, w), quat = [qw, qx, qy, qz]
        let (qw, qv) = (x[3], DVec3::new(x[4], x[5], x[6]));
        let w = DVec3::new(u[3], u[4], u[5]);
        let dv = 0.5 * (qw * w + qv.cross(w));
        dx[3] = -0.5 * qv.dot(w);
        dx[4..7].copy_from_slice(&dv.to_array());
        dx[7..nc].copy_from_slice(&u[6..nd]);
    }

    /// `dx/dt` at the state under the forces `force`.
    fn derivative(
        &mut self,
        x: &SpatialStateVec,
        theta: &[f64],
        force: &SpatialRates,
        dx: &mut SpatialStateVec,
    ) -> Result<(), DynamicsError> {
        let (nc, nd) = (self.n_coords(), self.n_dof());
        self.kinematic_rates(x, dx);
        let mut du = [0.0; SPATIAL_MAX_DOF];
        self.accelerations(x, theta, force, &mut du)?;
        dx[nc..nc + nd].copy_from_slice(&du[..nd]);
        Ok(())
    }

    /// The end of an RK4 step: the quaternion normalised, every entry checked finite.
    pub fn normalised(&self, mut out: SpatialStateVec) -> Result<SpatialStateVec, DynamicsError> {
        let n = self.n_coords() + self.n_dof();
        let norm = out[3..7].iter().map(|v| v * v).sum::<f64>().sqrt();
        for v in &mut out[3..7] {
            *v /= norm;
        }
        if out[..n].iter().all(|v| v.is_finite()) {
            Ok(out)
        } else {
            Err(DynamicsError::NonFinite)
        }
    }

    /// One classical RK4 step of length `h` from `t`, the forces `force(t, out)` (leading
    /// n_dof entries); the quaternion is normalised at the end.
    pub fn rk4_step(
        &mut self,
        x: &SpatialStateVec,
        t: f64,
        h: f64,
        theta: &[f64],
        force: &impl Fn(f64, &mut SpatialRates),
    ) -> Result<SpatialStateVec, DynamicsError> {
        let n = self.n_coords() + self.n_dof();
        let mut f = [0.0; SPATIAL_MAX_DOF];
        let mut k = [[0.0; SPATIAL_MAX_STATE]; 4];
        let mut stage = *x;
        for (s, (dt, weight)) in [(0.0, 0.5), (0.5, 0.5), (0.5, 1.0), (1.0, 0.0)]
            .into_iter()
            .enumerate()
        {
            force(t + dt * h, &mut f);
            let mut d = [0.0; SPATIAL_MAX_STATE];
            self.derivative(&stage, theta, &f, &mut d)?;
            k[s] = d;
            for i in 0..n {
                stage[i] = x[i] + weight * h * k[s][i];
            }
        }
        let mut out = *x;
        for i in 0..n {
            out[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
        }
        self.normalised(out)
    }
}
