//! The momentum (integral) form of the Lagrange equations, the trajectory fit's start
//! (`trajectory`): no accelerations, only angles and rates (resolvers, tachometers, navigation).
//!
//! Integrating `d/dt (dT/dqdot) - dT/dq = tau` (the Lagrange equations the regressor of paper
//! eq. 26 writes per body) from the window's first sample `t0` to each later sample `t`:
//!
//! `p(t) - p(t0) - int_t0^t dT/dq dt = int_t0^t tau dt`,   `p = dT/dqdot = M(q) qdot`,
//!
//! linear in the parameters theta as eq. 26 is (`T = sum_c theta_c T_c(q, qdot)`, no gravity in
//! orbit), so the known/unknown split of eq. 31 applies as it does to eq. 26. Per body `k`
//! (reference point `r_k`, velocity `v_k = Jv_k qdot`, rate `w_k = Jw_k qdot`; barycentric
//! parameters, `dynamics`):
//! `T_k = m_k |v_k|^2 / 2 + w_k v_k . (z x R_k h_k) + izz_k w_k^2 / 2`,
//! - mass column: `p = Jv_k' v_k`, `dT/dq_i = v_k . dv_k/dq_i`;
//! - inertia column: `p = Jw_k' w_k`, `dT/dq = 0` (the planar rates do not depend on q);
//! - first-moment column along the body axis `e`: `p = w_k Jv_k' (z x e) + Jw_k' v_k . (z x e)`,
//!   `dT/dq_i = w_k (dv_k/dq_i . (z x e) - Jw_k,i v_k . e)`;
//!
//! with `dv_k/dq_i = -sum_(b = i - 2 .. k) w_b rho_b` for a rotation coordinate `i` (the base
//! angle, `i = 2`, or joint `i - 2`; `rho_b` the vector from body b's frame origin to its next
//! joint, or to `r_k` for `b = k`) and 0 for the base position (x, y are cyclic: without base
//! forces their momenta, the total linear momentum, are conserved).
//!
//! The integrals: `dT/dq` by the cubic through the four samples around each interval (the
//! nodes the forces use, [`ForceSegment`]), the forces as the model applies them: the
//! logged forces through the same cubic, delayed by half the log's hold (`force_hold_s`),
//! both integrated exactly by two-point Gauss-Legendre.
//!
//! Why it is sound, and where it is not enough: eq. 31 puts the accelerometer noise into the
//! regressor itself (errors-in-variables: its least squares is biased towards 0 by ~ noise
//! power / signal power of a column, NOISE.md section 2). Here the regressor holds angles and
//! rates only, so with the rates' noise small against the momentum a column gains over the
//! window, this is a linear least squares unbiased at small noise (the rates' noise enters
//! the columns once, through `p(t)` and `p(t0)`, not through a differentiation). It is not
//! small everywhere: right after the heavy capture of `capture_heavy_noise` (the chain turning
//! nearly rigidly at 2 deg/s) the debris mass column gains ~1e-3 over the first 50 samples
//! against ~9e-3 of noise (mostly `p(t0)`'s, common to every row), and the solution leaves
//! the debris mass near 0 like eq. 31 does (docs/RESULTS.md, post-capture section).

use crate::dynamics::{ForceSegment, FORCE_NODES};
use crate::kinematics::{perp, KinematicsData};
use crate::output_error::OutputModel;
use crate::sqrt_info::{SqrtInfo, MAX_Z};
use nalgebra::SMatrix;
use shared_types::{BodyParam, Geometry, ParamId, Sample, MAX_DOF, MAX_PARAMS, PARAMS_PER_BODY};

/// Columns of the momentum regressors (rows: generalized coordinates, columns: parameters).
pub type MomentumMatrix = SMatrix<f64, MAX_DOF, MAX_PARAMS>;

/// `p = dT/dqdot` and `dT/dq` per parameter at one state (the columns of T's derivatives).
#[derive(Debug, Clone)]
pub struct MomentumRegressor {
    pub kinematics: KinematicsData,
    /// column c: `d p / d theta_c` (`p = M(q) qdot`)
    pub momentum: MomentumMatrix,
    /// column c: `d (dT/dq) / d theta_c`
    pub dtdq: MomentumMatrix,
    n_dof: usize,
    n_params: usize,
}

impl Default for MomentumRegressor {
    fn default() -> Self {
        Self::new()
    }
}

impl MomentumRegressor {
    pub fn new() -> MomentumRegressor {
        MomentumRegressor {
            kinematics: KinematicsData::new(),
            momentum: MomentumMatrix::zeros(),
            dtdq: MomentumMatrix::zeros(),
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

    /// Both regressors at the angles and rates of `s` (its accelerations are not used).
    pub fn build(&mut self, g: &Geometry, s: &Sample) {
        self.kinematics.update(g, s);
        let n = g.n_dof();
        self.n_dof = n;
        self.n_params = g.n_bodies() * PARAMS_PER_BODY;
        let kin = &self.kinematics;
        for k in 0..g.n_bodies() {
            // v_k, and the suffix sums sum_(b >= pivot) w_b rho_b of the segments to r_k
            let mut v = [0.0; 2];
            for dof in 0..n {
                let j = kin.com_jacobian_column(k, dof);
                v[0] += j[0] * s.dq[dof];
                v[1] += j[1] * s.dq[dof];
            }
            let mut suffix = [[0.0; 2]; shared_types::MAX_BODIES];
            let mut acc = [0.0; 2];
            for b in (0..=k).rev() {
                let to = if b < k { kin.origin[b + 1] } else { kin.com[k] };
                let w = kin.omega[b];
                acc[0] += w * (to[0] - kin.origin[b][0]);
                acc[1] += w * (to[1] - kin.origin[b][1]);
                suffix[b] = acc;
            }
            let w = kin.omega[k];
            let [cs, sn] = kin.cos_sin[k];
            let axes = [[cs, sn], [-sn, cs]];
            let c0 = ParamId::new(k, BodyParam::Mass).index();
            for dof in 0..n {
                let jv = kin.com_jacobian_column(k, dof);
                let jw = kin.angular_jacobian(k, dof);
                let dv = if dof >= 2 && dof - 2 <= k {
                    let s = suffix[dof - 2];
                    [-s[0], -s[1]]
                } else {
                    [0.0, 0.0]
                };
                self.momentum[(dof, c0)] = jv[0] * v[0] + jv[1] * v[1];
                self.dtdq[(dof, c0)] = v[0] * dv[0] + v[1] * dv[1];
                self.momentum[(dof, c0 + 1)] = jw * w;
                self.dtdq[(dof, c0 + 1)] = 0.0;
                for (a, e) in axes.iter().enumerate() {
                    let pe = perp(*e);
                    let v_pe = v[0] * pe[0] + v[1] * pe[1];
                    self.momentum[(dof, c0 + 2 + a)] =
                        w * (jv[0] * pe[0] + jv[1] * pe[1]) + jw * v_pe;
                    self.dtdq[(dof, c0 + 2 + a)] =
                        w * (dv[0] * pe[0] + dv[1] * pe[1] - jw * (v[0] * e[0] + v[1] * e[1]));
                }
            }
        }
    }
}

/// Columns of a regressor reduced to the unknowns: `[unknown columns | known part]`.
const REDUCED_COLS: usize = MAX_PARAMS + 1;
type Reduced = SMatrix<f64, MAX_DOF, REDUCED_COLS>;

/// The momentum equations of a window of samples as least-squares rows in the unknowns; every
/// buffer sized here (no allocation), the regressors of at most [`FORCE_NODES`] samples held
/// at a time.
#[derive(Debug, Clone)]
pub struct MomentumEquations {
    regressor: MomentumRegressor,
    /// per ring slot (sample index mod [`FORCE_NODES`]): p and dT/dq, reduced
    ring_p: [Reduced; FORCE_NODES],
    ring_d: [Reduced; FORCE_NODES],
    p0: Reduced,
    /// `int_t0^t dT/dq dt`, reduced
    integral: Reduced,
}

impl Default for MomentumEquations {
    fn default() -> Self {
        Self::new()
    }
}

impl MomentumEquations {
    pub fn new() -> MomentumEquations {
        MomentumEquations {
            regressor: MomentumRegressor::new(),
            ring_p: [Reduced::zeros(); FORCE_NODES],
            ring_d: [Reduced::zeros(); FORCE_NODES],
            p0: Reduced::zeros(),
            integral: Reduced::zeros(),
        }
    }

    /// Adds to `ls` (reset to the unknowns of `model`) the momentum equations of `window`
    /// ([`MomentumEquations::for_each_row`]); returns the rows added.
    pub fn add_rows(
        &mut self,
        model: &OutputModel,
        window: &[Sample],
        theta: &[f64],
        ls: &mut SqrtInfo,
    ) -> usize {
        self.for_each_row(model, window, theta, |row, rhs| ls.add_row(row, rhs))
    }

    /// The momentum equations of `window`, one row `a theta_u = b` per coordinate and later
    /// sample (in the unknowns of `model`, `theta` giving the known parameters), to `f(a, b)`;
    /// returns their number (none with fewer than [`FORCE_NODES`] samples).
    pub fn for_each_row(
        &mut self,
        model: &OutputModel,
        window: &[Sample],
        theta: &[f64],
        mut f: impl FnMut(&[f64], f64),
    ) -> usize {
        let len = window.len();
        if len < FORCE_NODES {
            return 0;
        }
        let g = *model.dynamics.geometry();
        let (n, p) = (g.n_dof(), model.p());
        let mut computed = 0;
        self.integral.fill(0.0);
        let mut force = [0.0; MAX_DOF];
        let mut rows = 0;
        for k in 0..len - 1 {
            let first = k.saturating_sub(1).min(len - FORCE_NODES);
            while computed < first + FORCE_NODES {
                self.reduce(&g, model.unknown(), theta, &window[computed], computed);
                if computed == 0 {
                    self.p0 = self.ring_p[0];
                }
                computed += 1;
            }
            let (t0, t1) = (window[k].t, window[k + 1].t);
            let mut times = [0.0; FORCE_NODES];
            for (j, t) in times.iter_mut().enumerate() {
                *t = window[first + j].t;
            }
            let weights = interval_weights(&times, t0, t1);
            for (j, w) in weights.iter().enumerate() {
                let slot = (first + j) % FORCE_NODES;
                self.integral += self.ring_d[slot] * *w;
            }
            let segment: ForceSegment = model.force_segment(window, k);
            let (mid, half) = (0.5 * (t0 + t1), 0.5 * (t1 - t0));
            for node in GAUSS_NODES {
                let mut tau = [0.0; MAX_DOF];
                segment.at(mid + half * node, n, &mut tau);
                for i in 0..n {
                    force[i] += half * tau[i];
                }
            }
            // the equations at sample k + 1
            let pk = &self.ring_p[(k + 1) % FORCE_NODES];
            let mut row = [0.0; MAX_Z];
            for dof in 0..n {
                let lhs = |c: usize| pk[(dof, c)] - self.p0[(dof, c)] - self.integral[(dof, c)];
                for (j, r) in row.iter_mut().enumerate().take(p) {
                    *r = lhs(j);
                }
                f(&row[..p], force[dof] - lhs(MAX_PARAMS));
                rows += 1;
            }
        }
        rows
    }

    /// The regressors of `window[index]` into its ring slot, reduced to the unknowns.
    fn reduce(&mut self, g: &Geometry, unknown: &[usize], theta: &[f64], s: &Sample, index: usize) {
        self.regressor.build(g, s);
        let slot = index % FORCE_NODES;
        let n_params = self.regressor.n_params();
        for (full, out) in [
            (&self.regressor.momentum, &mut self.ring_p[slot]),
            (&self.regressor.dtdq, &mut self.ring_d[slot]),
        ] {
            for dof in 0..self.regressor.n_dof() {
                let mut known = 0.0;
                for c in (0..n_params).filter(|c| !unknown.contains(c)) {
                    known += full[(dof, c)] * theta[c];
                }
                for (j, &c) in unknown.iter().enumerate() {
                    out[(dof, j)] = full[(dof, c)];
                }
                out[(dof, MAX_PARAMS)] = known;
            }
        }
    }
}

/// Two-point Gauss-Legendre on [-1, 1] (exact for cubics).
const GAUSS_NODES: [f64; 2] = [-0.577_350_269_189_625_8, 0.577_350_269_189_625_8];

/// `int_t0^t1 L_j(t) dt` of the Lagrange basis through `times` (the cubic's weights).
fn interval_weights(times: &[f64; FORCE_NODES], t0: f64, t1: f64) -> [f64; FORCE_NODES] {
    let (mid, half) = (0.5 * (t0 + t1), 0.5 * (t1 - t0));
    let mut w = [0.0; FORCE_NODES];
    for node in GAUSS_NODES {
        let t = mid + half * node;
        for (j, wj) in w.iter_mut().enumerate() {
            let mut l = 1.0;
            for (i, &ti) in times.iter().enumerate() {
                if i != j {
                    l *= (t - ti) / (times[j] - ti);
                }
            }
            *wj += half * l;
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cubic's weights integrate cubics exactly, on unequal spacing too.
    #[test]
    fn interval_weights_integrate_cubics_exactly() {
        let times = [0.0, 0.011, 0.019, 0.032];
        let f = |t: f64| 2.0 - 3.0 * t + 40.0 * t * t - 900.0 * t * t * t;
        let big_f = |t: f64| 2.0 * t - 1.5 * t * t + 40.0 / 3.0 * t.powi(3) - 225.0 * t.powi(4);
        for (a, b) in [(0.0, 0.011), (0.011, 0.019), (0.019, 0.032)] {
            let w = interval_weights(&times, a, b);
            let sum: f64 = (0..4).map(|j| w[j] * f(times[j])).sum();
            let exact = big_f(b) - big_f(a);
            assert!((sum - exact).abs() < 1e-15, "{sum} vs {exact}");
        }
    }
}
