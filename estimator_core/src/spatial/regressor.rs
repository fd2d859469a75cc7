//! The modular regressor in 3-D (paper eq. 26 with barycentric parameters).
//!
//! Each body k contributes ten columns, `[m, m c, I_O]` (mass, first moment, inertia about the
//! body origin, body axes), built from its own Jacobian only. In body axes, with `a` the
//! origin's acceleration, `w`, `alpha` the angular velocity and acceleration:
//! ```text
//! f = m a + alpha x h + w x (w x h)                 (resultant, = m a_C)
//! n = I_O alpha + w x (I_O w) + h x a               (moment about the origin)
//! tau += Jv_k' R_k f + Jw_k' R_k n
//! ```
//! Linear in `(m, h, I_O)`, with the gyroscopic term `w x (I_O w)` that vanishes in the
//! plane. A body added to the chain or a captured payload only adds (or changes) its columns.

use super::kinematics::{SpatialGeometry, SpatialKinematics};
use glam::DVec3;
use nalgebra::SMatrix;
use shared_types::spatial::{SpatialSample, SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS};

/// Full spatial regressor Y (rows: generalized forces, columns: barycentric parameters).
pub type SpatialRegressorMatrix = SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS>;

/// `L(v)` with `I v = L(v) [xx, yy, zz, xy, xz, yz]`, as its three rows.
fn inertia_map(v: DVec3) -> [[f64; 6]; 3] {
    [
        [v.x, 0.0, 0.0, v.y, v.z, 0.0],
        [0.0, v.y, 0.0, v.x, 0.0, v.z],
        [0.0, 0.0, v.z, 0.0, v.x, v.y],
    ]
}

/// Body k's 6 x 10 map from `[m, h, I_O]` to `[f; n]`, body axes (Atkeson et al. 1986).
pub fn body_wrench_map(a: DVec3, w: DVec3, alpha: DVec3) -> [[DVec3; 10]; 2] {
    let mut f = [DVec3::ZERO; 10];
    let mut n = [DVec3::ZERO; 10];
    f[0] = a;
    for i in 0..3 {
        let e = DVec3::AXES[i];
        f[1 + i] = alpha.cross(e) + w.cross(w.cross(e));
        n[1 + i] = e.cross(a);
    }
    let la = inertia_map(alpha);
    let lw = inertia_map(w);
    for j in 0..6 {
        let ia = DVec3::new(la[0][j], la[1][j], la[2][j]);
        let iw = DVec3::new(lw[0][j], lw[1][j], lw[2][j]);
        n[4 + j] = ia + w.cross(iw);
    }
    [f, n]
}

/// Regressor workspace: kinematics plus the full matrix Y, sized once.
#[derive(Debug, Clone)]
pub struct SpatialRegressor {
    pub kinematics: SpatialKinematics,
    pub y: SpatialRegressorMatrix,
    n_dof: usize,
    n_params: usize,
}

impl Default for SpatialRegressor {
    fn default() -> Self {
        Self::new()
    }
}

impl SpatialRegressor {
    pub fn new() -> Self {
        SpatialRegressor {
            kinematics: SpatialKinematics::new(),
            y: SpatialRegressorMatrix::zeros(),
            n_dof: 0,
            n_params: 0,
        }
    }

    pub fn n_dof(&self) -> usize {
        self.n_dof
    }
    pub fn n_params(&self) -> usize {
        self.n_params
    }

    /// Builds Y(q, u, du) for the sample, body by body.
    pub fn build(&mut self, g: &SpatialGeometry, s: &SpatialSample) {
        self.kinematics.update(g, s);
        self.n_dof = g.n_dof();
        self.n_params = 10 * g.n_bodies();
        for k in 0..g.n_bodies() {
            self.body_columns(k);
        }
    }

    /// Body k's ten columns, `Jb_k' A_k` (only the base's and joints 1..k rows are non-zero).
    fn body_columns(&mut self, k: usize) {
        let kin = &self.kinematics;
        let rt = kin.rot[k].transpose();
        let [f, n] = body_wrench_map(rt * kin.accel[k], rt * kin.omega[k], rt * kin.alpha[k]);
        let moved = SpatialKinematics::n_dof_of(k);
        for dof in 0..self.n_dof {
            if dof >= moved {
                for p in 0..10 {
                    self.y[(dof, 10 * k + p)] = 0.0;
                }
                continue;
            }
            let (jv, jw) = kin.jacobian_column(k, dof);
            let (jv, jw) = (rt * jv, rt * jw);
            for p in 0..10 {
                self.y[(dof, 10 * k + p)] = jv.dot(f[p]) + jw.dot(n[p]);
            }
        }
    }

    /// `Y theta` for barycentric parameters theta (generalized forces they imply).
    pub fn generalized_forces(&self, theta: &[f64], out: &mut [f64]) {
        for dof in 0..self.n_dof {
            out[dof] = (0..self.n_params)
                .map(|c| self.y[(dof, c)] * theta[c])
                .sum();
        }
    }
}
