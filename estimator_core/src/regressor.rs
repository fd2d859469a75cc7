//! The modular regressor (paper eq. 26) and the known/unknown split (paper eqs. 30-31).
//!
//! `tau = sum_k  Y_m,k m_k + Y_I,k Izz_k + Y_h,k h_k`: every body contributes its own columns,
//! built from its own Jacobian only, about its reference point r_k (the CoM in use, see
//! `shared_types::params`: barycentric parameters m, h = m (c - r), izz about r):
//! - mass column    `Y_m,k = Jv_k' a_k`     (Jv_k, a_k: Jacobian and acceleration of r_k)
//! - inertia column `Y_I,k = Jw_k' alpha_k` (planar: w x (I w) = 0)
//! - first-moment columns, one per body axis e (R e_x, R e_y in the inertial frame): the force
//!   `alpha z x e - w^2 e` at r_k and the moment `e x a_k` about it,
//!   `Y_h,k = Jv_k' (alpha z x e - w^2 e) + Jw_k' (e x a_k)` (Newton-Euler about a point that
//!   is not the CoM). With the CoM known, h = 0 and these columns drop out: the paper's eq. 26.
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
    /// the first-moment columns hold values (false: zero, see [`Regressor::build_known_coms`])
    first_moments: bool,
}

impl Regressor {
    pub fn new() -> Self {
        Regressor {
            kinematics: KinematicsData::new(),
            y: RegressorMatrix::zeros(),
            n_dof: 0,
            n_params: 0,
            first_moments: false,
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
        self.build_columns(g, s, true);
    }

    /// Builds Y with the first-moment columns left at zero: for a caller whose every first
    /// moment is known to be 0 (every CoM known, h = 0 about the reference points, the paper's
    /// eq. 26), where those columns only multiply a known 0. The mass and inertia columns are
    /// the same bits as [`Regressor::build`]'s.
    pub fn build_known_coms(&mut self, g: &Geometry, s: &Sample) {
        self.build_columns(g, s, false);
    }

    fn build_columns(&mut self, g: &Geometry, s: &Sample, first_moments: bool) {
        self.kinematics.update(g, s);
        self.n_dof = g.n_dof();
        self.n_params = g.n_bodies() * PARAMS_PER_BODY;
        for k in 0..g.n_bodies() {
            for p in [BodyParam::Mass, BodyParam::Izz] {
                let col = ParamId::new(k, p).index();
                for dof in 0..self.n_dof {
                    self.y[(dof, col)] = match p {
                        BodyParam::Mass => self.mass_column_entry(k, dof),
                        _ => self.inertia_column_entry(k, dof),
                    };
                }
            }
            let [cs, sn] = self.kinematics.cos_sin[k];
            let cx = ParamId::new(k, BodyParam::ComX).index();
            let cy = ParamId::new(k, BodyParam::ComY).index();
            for dof in 0..self.n_dof {
                if first_moments {
                    self.y[(dof, cx)] = self.first_moment_column_entry(k, dof, [cs, sn]);
                    self.y[(dof, cy)] = self.first_moment_column_entry(k, dof, [-sn, cs]);
                } else if self.first_moments {
                    self.y[(dof, cx)] = 0.0;
                    self.y[(dof, cy)] = 0.0;
                }
            }
        }
        self.first_moments = first_moments;
    }

    /// Whether the last build computed the first-moment columns (else they are zero).
    pub fn has_first_moments(&self) -> bool {
        self.first_moments
    }

    /// Entry `dof` of the first-moment column along the body axis `e` (inertial frame):
    /// `Jv_k' (alpha z x e - w^2 e) + Jw_k' (e x a_k)`.
    #[inline]
    fn first_moment_column_entry(&self, k: usize, dof: usize, e: [f64; 2]) -> f64 {
        let kin = &self.kinematics;
        let (w, al, a) = (kin.omega[k], kin.alpha[k], kin.com_acc[k]);
        let force = [-al * e[1] - w * w * e[0], al * e[0] - w * w * e[1]];
        let moment = e[0] * a[1] - e[1] * a[0];
        let jv = kin.com_jacobian_column(k, dof);
        jv[0] * force[0] + jv[1] * force[1] + kin.angular_jacobian(k, dof) * moment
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

    /// `Y(q, qdot, qddot) theta` of sample `s` straight from its kinematics, without forming Y
    /// (the forward dynamics' bias forces, `dynamics`): [`Regressor::build`] then
    /// [`Regressor::generalized_forces`] up to rounding, by the bodies' forces summed outboard
    /// (`sum_forces`), without the terms of a parameter that is 0 (a first moment with the CoM
    /// known).
    pub fn forces(&mut self, g: &Geometry, s: &Sample, theta: &[f64], out: &mut [f64]) {
        self.kinematics.update(g, s);
        self.sum_forces(g, theta, out);
    }

    /// [`Regressor::forces`] of a sample at the positions of the last `forces` or `build` (its
    /// rates or accelerations differ): the positions' kinematics kept
    /// (`KinematicsData::update_motion`), the same bits.
    pub fn forces_same_positions(
        &mut self,
        g: &Geometry,
        s: &Sample,
        theta: &[f64],
        out: &mut [f64],
    ) {
        self.kinematics.update_motion(g, s);
        self.sum_forces(g, theta, out);
    }

    /// `Y theta` from the kinematics in place ([`Regressor::forces`]), as Newton-Euler's
    /// backward pass: each body's resultant force and moment about its reference point (the
    /// regressor's entries per unit of Jacobian: `F_k = m_k a_k + sum_e h_e (alpha z x e - w^2
    /// e)`, `N_k = izz_k alpha_k + sum_e h_e (e x a_k)`), summed outboard. The base's x, y
    /// forces are `S_0 = sum_k F_k`; dof `p + 2` (the base angle, then joint p) is the moment
    /// about the pivot `o_p` of the bodies from p on, `M_p = M_(p+1) + (o_(p+1) - o_p) x
    /// S_(p+1) + (r_p - o_p) x F_p + N_p`: O(bodies) instead of O(bodies x dofs), the value of
    /// [`Regressor::build`] then [`Regressor::generalized_forces`] up to rounding.
    fn sum_forces(&mut self, g: &Geometry, theta: &[f64], out: &mut [f64]) {
        self.n_dof = g.n_dof();
        self.n_params = g.n_bodies() * PARAMS_PER_BODY;
        let kin = &self.kinematics;
        let bodies = g.n_bodies();
        let (mut sum, mut moment) = ([0.0f64; 2], 0.0f64);
        for k in (0..bodies).rev() {
            let c = ParamId::new(k, BodyParam::Mass).index();
            let th = &theta[c..c + PARAMS_PER_BODY];
            let (w, al, a) = (kin.omega[k], kin.alpha[k], kin.com_acc[k]);
            let mut f = [th[0] * a[0], th[0] * a[1]];
            let mut n = th[1] * al;
            if th[2] != 0.0 || th[3] != 0.0 {
                let [cs, sn] = kin.cos_sin[k];
                for (e, h) in [([cs, sn], th[2]), ([-sn, cs], th[3])] {
                    f[0] += h * (-al * e[1] - w * w * e[0]);
                    f[1] += h * (al * e[0] - w * w * e[1]);
                    n += h * (e[0] * a[1] - e[1] * a[0]);
                }
            }
            let o = kin.origin[k];
            if k + 1 < bodies {
                let o1 = kin.origin[k + 1];
                moment += (o1[0] - o[0]) * sum[1] - (o1[1] - o[1]) * sum[0];
            }
            let r = [kin.com[k][0] - o[0], kin.com[k][1] - o[1]];
            moment += r[0] * f[1] - r[1] * f[0] + n;
            sum[0] += f[0];
            sum[1] += f[1];
            out[k + 2] = moment;
        }
        out[0] = sum[0];
        out[1] = sum[1];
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
    /// the known columns that are not first moments, ascending
    known_paper: heapless::Vec<usize, MAX_PARAMS>,
    /// every known column, ascending
    known: heapless::Vec<usize, MAX_PARAMS>,
}

impl KnownUnknownSplit {
    pub fn new(unknown: &[ParamId]) -> Self {
        let mut split = KnownUnknownSplit {
            unknown: heapless::Vec::new(),
            is_unknown: [false; MAX_PARAMS],
            known_paper: heapless::Vec::new(),
            known: heapless::Vec::new(),
        };
        for id in unknown {
            // ids are validated and de-duplicated by the model file, so capacity holds
            let _ = split.unknown.push(id.index());
            split.is_unknown[id.index()] = true;
        }
        for c in (0..MAX_PARAMS).filter(|&c| !split.is_unknown[c]) {
            let _ = split.known.push(c);
            if !ParamId::from_index(c).param.is_com() {
                let _ = split.known_paper.push(c);
            }
        }
        split
    }

    /// Some unknown is a first moment (a CoM is estimated).
    pub fn has_unknown_com(&self) -> bool {
        self.unknown
            .iter()
            .any(|&c| ParamId::from_index(c).param.is_com())
    }

    /// Column indices (into theta) of the unknowns, in estimation order.
    pub fn unknown(&self) -> &[usize] {
        &self.unknown
    }

    pub fn is_unknown(&self, column: usize) -> bool {
        self.is_unknown[column]
    }

    /// Paper eq. 31: `Y_u theta_u = tau - Y_k theta_k`. Writes `Y_u` (n_dof x n_unknown, in the
    /// leading block of `y_u`) and the right-hand side. When `reg` was built without the
    /// first-moment columns ([`Regressor::build_known_coms`], no CoM unknown and every first
    /// moment 0) the known part skips them: they subtract `Y_h 0`.
    pub fn apply(
        &self,
        reg: &Regressor,
        theta: &[f64],
        tau: &[f64],
        y_u: &mut RegressorMatrix,
        rhs: &mut [f64; MAX_DOF],
    ) {
        let known = if reg.has_first_moments() {
            &self.known
        } else {
            &self.known_paper
        };
        let n_params = reg.n_params();
        for dof in 0..reg.n_dof() {
            let mut r = tau[dof];
            for &c in known.iter().take_while(|&&c| c < n_params) {
                r -= reg.y[(dof, c)] * theta[c];
            }
            rhs[dof] = r;
            for (j, &c) in self.unknown.iter().enumerate() {
                y_u[(dof, j)] = reg.y[(dof, c)];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::BASE_DOF;

    /// Skipping the first-moment columns changes nothing else: the mass and inertia columns
    /// and, with every first moment known to be 0, the split's `Y_u` and right-hand side are
    /// the same bits as with the full build; the skipped columns read as 0.
    #[test]
    fn the_build_without_first_moments_gives_the_same_equations() {
        let n_links = 4;
        let mut g = Geometry {
            n_links,
            com: [[0.0; 2]; shared_types::MAX_BODIES],
            joint: [[0.0; 2]; shared_types::MAX_BODIES],
        };
        for k in 0..=n_links {
            g.com[k] = [0.4 + 0.1 * k as f64, 0.05 * k as f64 - 0.1];
            g.joint[k] = [1.5 + 0.2 * k as f64, 0.1];
        }
        let mut s = Sample::zeroed(n_links);
        for i in 0..BASE_DOF + n_links {
            s.q[i] = 0.3 * i as f64 - 0.5;
            s.dq[i] = 0.1 * i as f64 - 0.2;
            s.ddq[i] = 0.05 * i as f64 - 0.15;
            s.tau[i] = 0.7 * i as f64 - 1.0;
        }
        let mut theta = [0.0; MAX_PARAMS];
        for k in 0..=n_links {
            theta[ParamId::new(k, BodyParam::Mass).index()] = 10.0 + k as f64;
            theta[ParamId::new(k, BodyParam::Izz).index()] = 2.0 + 0.5 * k as f64;
        }
        let unknown = [
            ParamId::new(0, BodyParam::Mass),
            ParamId::new(0, BodyParam::Izz),
            ParamId::new(n_links, BodyParam::Mass),
            ParamId::new(n_links, BodyParam::Izz),
        ];
        let split = KnownUnknownSplit::new(&unknown);
        assert!(!split.has_unknown_com());
        let (mut full, mut skip) = (Regressor::new(), Regressor::new());
        // a full build first, so the skipping build must clear what it left behind
        skip.build(&g, &s);
        full.build(&g, &s);
        skip.build_known_coms(&g, &s);
        assert!(full.has_first_moments() && !skip.has_first_moments());
        for k in 0..=n_links {
            for p in BodyParam::ALL {
                let c = ParamId::new(k, p).index();
                for d in 0..full.n_dof() {
                    let want = if p.is_com() { 0.0 } else { full.y[(d, c)] };
                    assert_eq!(skip.y[(d, c)].to_bits(), want.to_bits(), "{k} {p:?} {d}");
                }
            }
        }
        let (mut yf, mut ys) = (RegressorMatrix::zeros(), RegressorMatrix::zeros());
        let (mut rf, mut rs) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
        split.apply(&full, &theta, &s.tau, &mut yf, &mut rf);
        split.apply(&skip, &theta, &s.tau, &mut ys, &mut rs);
        assert_eq!(yf, ys);
        assert_eq!(rf.map(f64::to_bits), rs.map(f64::to_bits));
    }
}
