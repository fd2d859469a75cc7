//! The modular regressor (paper eq. 26) and the known/unknown split (paper eqs. 30-31).
//!
//! `tau = sum_k  Y_m,k m_k + Y_I,k Izz_k`: every body contributes its own columns, built from
//! its own Jacobian only:
//! - mass column    `Y_m,k = Jv_k' a_k`     (a_k: CoM acceleration)
//! - inertia column `Y_I,k = Jw_k' alpha_k` (planar: w x (I w) = 0)
//!
//! Column `ParamId::index()` of the full regressor belongs to that parameter, so a body added
//! to the chain (or a captured payload) only adds columns.

use crate::kinematics::KinematicsData;
use nalgebra::SMatrix;
use shared_types::{BodyParam, Geometry, ParamId, Sample, MAX_DOF, MAX_PARAMS, PARAMS_PER_BODY};

/// Full regressor Y (rows: generalized forces, columns: parameters), fixed maximum size.
pub type RegressorMatrix = SMatrix<f64, MAX_DOF, MAX_PARAMS>;

/// Regressor workspace: kinematics plus the full matrix Y, sized once.
#[derive(Debug, Clone)]
pub struct Regressor {
    pub kinematics: KinematicsData,
    pub y: RegressorMatrix,
    n_dof: usize,
    n_params: usize,
}

impl Regressor {
    pub fn new() -> Self {
        Regressor {
            kinematics: KinematicsData::new(),
            y: RegressorMatrix::zeros(),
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

    /// Builds Y(q, qdot, qddot) for the sample (paper eq. 26), body by body.
    pub fn build(&mut self, g: &Geometry, s: &Sample) {
        self.kinematics.update(g, s);
        self.n_dof = g.n_dof();
        self.n_params = g.n_bodies() * PARAMS_PER_BODY;
        for k in 0..g.n_bodies() {
            for p in BodyParam::ALL {
                let col = ParamId::new(k, p).index();
                for dof in 0..self.n_dof {
                    self.y[(dof, col)] = match p {
                        BodyParam::Mass => self.mass_column_entry(k, dof),
                        BodyParam::Izz => self.inertia_column_entry(k, dof),
                    };
                }
            }
        }
    }

    /// Entry `dof` of the mass column `Y_m,k = Jv_k' a_k`.
    #[inline]
    fn mass_column_entry(&self, k: usize, dof: usize) -> f64 {
        let jv = self.kinematics.com_jacobian_column(k, dof);
        let a = self.kinematics.com_acc[k];
        jv[0] * a[0] + jv[1] * a[1]
    }

    /// Entry `dof` of the inertia column `Y_I,k = Jw_k' alpha_k`.
    #[inline]
    fn inertia_column_entry(&self, k: usize, dof: usize) -> f64 {
        self.kinematics.angular_jacobian(k, dof) * self.kinematics.alpha[k]
    }

    /// `Y theta` for the generalized forces the parameters theta imply (paper eq. 26).
    pub fn generalized_forces(&self, theta: &[f64], out: &mut [f64]) {
        for (dof, o) in out.iter_mut().enumerate().take(self.n_dof) {
            *o = (0..self.n_params)
                .map(|c| self.y[(dof, c)] * theta[c])
                .sum();
        }
    }
}

impl Default for Regressor {
    fn default() -> Self {
        Self::new()
    }
}

/// Which parameters are unknown (paper eq. 30: theta = [theta_known; theta_unknown]).
#[derive(Debug, Clone)]
pub struct KnownUnknownSplit {
    unknown: heapless::Vec<usize, MAX_PARAMS>,
    is_unknown: [bool; MAX_PARAMS],
}

impl KnownUnknownSplit {
    pub fn new(unknown: &[ParamId]) -> Self {
        let mut split = KnownUnknownSplit {
            unknown: heapless::Vec::new(),
            is_unknown: [false; MAX_PARAMS],
        };
        for id in unknown {
            // ids are validated and de-duplicated by the model file, so capacity holds
            let _ = split.unknown.push(id.index());
            split.is_unknown[id.index()] = true;
        }
        split
    }

    /// Column indices (into theta) of the unknowns, in estimation order.
    pub fn unknown(&self) -> &[usize] {
        &self.unknown
    }

    pub fn is_unknown(&self, column: usize) -> bool {
        self.is_unknown[column]
    }

    /// Paper eq. 31: `Y_u theta_u = tau - Y_k theta_k`. Writes `Y_u` (n_dof x n_unknown, in the
    /// leading block of `y_u`) and the right-hand side.
    pub fn apply(
        &self,
        reg: &Regressor,
        theta: &[f64],
        tau: &[f64],
        y_u: &mut RegressorMatrix,
        rhs: &mut [f64; MAX_DOF],
    ) {
        for dof in 0..reg.n_dof() {
            let mut r = tau[dof];
            for c in 0..reg.n_params() {
                if !self.is_unknown[c] {
                    r -= reg.y[(dof, c)] * theta[c];
                }
            }
            rhs[dof] = r;
            for (j, &c) in self.unknown.iter().enumerate() {
                y_u[(dof, j)] = reg.y[(dof, c)];
            }
        }
    }
}
