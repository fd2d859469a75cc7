//! Benchmark support shared by `benches/step.rs`, `benches/offline.rs` and
//! `tests/baselines.rs` (included there with `#[path]`):
//!
//! - [`robot`]: the paper's robot generalised to 1..=8 links (base 2552 kg / 7087 kg m^2,
//!   2 m arms of 22.45 kg / 3.75 kg m^2, Table V initial guesses for the unknown arms);
//! - [`samples`]: a consistent synthetic sample stream (sum-of-sines trajectory, forces from
//!   the true parameters through the estimator's regressor, as `tests/common` does);
//! - the two implementations a user would otherwise write, for a side-by-side comparison with
//!   `Estimator::step`:
//!   - [`NaiveDynamic`]: the same maths (modular regressor, split, sequential scalar RLS)
//!     with heap-allocated `DMatrix` / `DVector` built afresh every step;
//!   - [`WholeSystem`]: the paper's whole-system formulation: explicit Jacobian matrices
//!     `Jv_k` (2 x ndof), `dJv_k/dt`, `Jw_k` (1 x ndof) from its own forward kinematics,
//!     `Y_m,k = Jv_k' (Jv_k qdd + dJv_k qd)`, `Y_I,k = Jw_k' (Jw_k qdd)` as dense products,
//!     and the matrix RLS with an explicit inverse `K = P Y' (lambda I + Y P Y')^-1`.

#![allow(dead_code)]

use estimator_core::kinematics::KinematicsData;
use estimator_core::regressor::Regressor;
use nalgebra::{DMatrix, DVector};
use shared_types::{BodyParam, ModelFile, ParamId, Sample, BASE_DOF, MAX_PARAMS};
use std::fmt::Write as _;
use std::path::Path;

/// Which parameters the benchmark estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unknowns {
    /// 10 unknowns: base and the outermost four links (all of them for fewer than 5 bodies).
    Ten,
    /// Every parameter of every body.
    All,
}

impl Unknowns {
    pub const ALL: [Unknowns; 2] = [Unknowns::Ten, Unknowns::All];

    pub fn label(self) -> &'static str {
        match self {
            Unknowns::Ten => "10u",
            Unknowns::All => "all",
        }
    }

    /// Bodies whose mass and izz are unknown.
    pub fn bodies(self, n_links: usize) -> Vec<usize> {
        match self {
            Unknowns::All => (0..=n_links).collect(),
            Unknowns::Ten => {
                let mut b = vec![0];
                b.extend(n_links.saturating_sub(3).max(1)..=n_links);
                b
            }
        }
    }
}

pub const BASE_MASS: f64 = 2552.0;
pub const BASE_IZZ: f64 = 7087.0;
pub const ARM_MASS: f64 = 22.45;
pub const ARM_IZZ: f64 = 3.75;
/// Table V initial guesses for the arms.
pub const ARM_MASS_GUESS: f64 = 15.2;
pub const ARM_IZZ_GUESS: f64 = 2.7;

/// Model TOML for the paper's robot with `n_links` arms; unknown arms start at the Table V
/// guesses, known ones hold their true values (so the data is consistent).
pub fn model_toml(n_links: usize, unknowns: Unknowns) -> String {
    let unknown_bodies = unknowns.bodies(n_links);
    let mut t = format!("name = \"paper robot, {n_links} links\"\n");
    let _ = writeln!(
        t,
        "[[bodies]]\nname = \"base\"\nmass = {BASE_MASS:?}\nizz = {BASE_IZZ:?}\n\
         com = [0.0, 0.0]\njoint = [0.85, 0.0]"
    );
    for k in 1..=n_links {
        let (m, i) = if unknown_bodies.contains(&k) {
            (ARM_MASS_GUESS, ARM_IZZ_GUESS)
        } else {
            (ARM_MASS, ARM_IZZ)
        };
        let _ = writeln!(
            t,
            "[[bodies]]\nname = \"link{k}\"\nmass = {m:?}\nizz = {i:?}\n\
             com = [1.0, 0.0]\njoint = [2.0, 0.0]"
        );
    }
    let names: Vec<String> = unknown_bodies
        .iter()
        .flat_map(|&k| {
            let b = if k == 0 {
                "base".to_string()
            } else {
                format!("link{k}")
            };
            [format!("\"{b}.mass\""), format!("\"{b}.izz\"")]
        })
        .collect();
    let _ = writeln!(
        t,
        "[estimator]\nestimate = [{}]\np0 = 1.0e6\nforgetting = 0.99",
        names.join(", ")
    );
    t
}

pub fn robot(n_links: usize, unknowns: Unknowns) -> ModelFile {
    ModelFile::parse(
        &model_toml(n_links, unknowns),
        Path::new("bench-robot.toml"),
    )
    .expect("bench model parses")
}

/// The true parameters (regressor column order).
pub fn truth(n_links: usize) -> [f64; MAX_PARAMS] {
    let mut t = [0.0; MAX_PARAMS];
    for k in 0..=n_links {
        let (m, izz) = if k == 0 {
            (BASE_MASS, BASE_IZZ)
        } else {
            (ARM_MASS, ARM_IZZ)
        };
        t[ParamId::new(k, BodyParam::Mass).index()] = m;
        t[ParamId::new(k, BodyParam::Izz).index()] = izz;
    }
    t
}

/// Sample `i` (every 10 ms) of a sum-of-sines trajectory in every generalized coordinate,
/// with the generalized forces of the true robot (`reg` is a reusable workspace).
pub fn sample(model: &ModelFile, reg: &mut Regressor, i: usize) -> Sample {
    sample_at(model, reg, i as f64 * 0.01)
}

/// The same trajectory and forces at any time `t` (a finer stream of the same motion).
pub fn sample_at(model: &ModelFile, reg: &mut Regressor, t: f64) -> Sample {
    let n = model.robot.n_links();
    let g = model.robot.geometry();
    let mut s = Sample::zeroed(n);
    s.t = t;
    for d in 0..BASE_DOF + n {
        let (a, w, ph) = (
            0.3 / (1.0 + d as f64),
            0.7 + 0.31 * d as f64,
            0.4 * d as f64,
        );
        s.q[d] = a * (w * t + ph).sin() + 0.1 * d as f64;
        s.dq[d] = a * w * (w * t + ph).cos();
        s.ddq[d] = -a * w * w * (w * t + ph).sin();
    }
    reg.build(&g, &s);
    reg.generalized_forces(&truth(n), &mut s.tau);
    s
}

pub fn samples(model: &ModelFile, count: usize) -> Vec<Sample> {
    let mut reg = Regressor::new();
    (0..count).map(|i| sample(model, &mut reg, i)).collect()
}

/// The columns of body k's mass and izz in theta.
pub fn paper_columns(k: usize) -> (usize, usize) {
    (
        ParamId::new(k, BodyParam::Mass).index(),
        ParamId::new(k, BodyParam::Izz).index(),
    )
}

/// Column indices (into theta) of the unknowns, in estimation order, and the full theta.
fn unknown_columns(model: &ModelFile) -> (Vec<usize>, Vec<f64>) {
    let unknown = model
        .estimator
        .estimate
        .iter()
        .map(|id| id.index())
        .collect();
    let mut theta = vec![0.0; model.robot.n_params()];
    model.robot.theta(&mut theta);
    (unknown, theta)
}

/// Baseline (a): the same maths as `Estimator::step` with heap-allocated nalgebra matrices,
/// allocated afresh every step as a straightforward implementation would.
pub struct NaiveDynamic {
    model: ModelFile,
    unknown: Vec<usize>,
    theta: Vec<f64>,
    theta_u: DVector<f64>,
    p: DMatrix<f64>,
    lambda: f64,
}

impl NaiveDynamic {
    pub fn new(model: &ModelFile) -> Self {
        let (unknown, theta) = unknown_columns(model);
        let n = unknown.len();
        NaiveDynamic {
            theta_u: DVector::from_iterator(n, unknown.iter().map(|&c| theta[c])),
            p: DMatrix::identity(n, n) * model.estimator.p0,
            lambda: model.estimator.forgetting,
            model: model.clone(),
            unknown,
            theta,
        }
    }

    pub fn theta_u(&self) -> &[f64] {
        self.theta_u.as_slice()
    }

    pub fn step(&mut self, s: &Sample) {
        let g = self.model.robot.geometry();
        let mut kin = KinematicsData::new();
        kin.update(&g, s);
        let n_dof = g.n_dof();
        let n_params = self.model.robot.n_params();
        // full regressor Y (eq. 26), the paper's columns only (the CoM is known, the first
        // moments about it are 0): mass Jv_k' a_k, inertia Jw_k' alpha_k
        let mut y = DMatrix::<f64>::zeros(n_dof, n_params);
        for k in 0..g.n_bodies() {
            let (cm, ci) = paper_columns(k);
            for dof in 0..n_dof {
                let jv = kin.com_jacobian_column(k, dof);
                y[(dof, cm)] = jv[0] * kin.com_acc[k][0] + jv[1] * kin.com_acc[k][1];
                y[(dof, ci)] = kin.angular_jacobian(k, dof) * kin.alpha[k];
            }
        }
        // split (eq. 31): Y_u theta_u = tau - Y_k theta_k
        let known: Vec<usize> = (0..n_params)
            .filter(|c| !self.unknown.contains(c))
            .collect();
        let y_u = y.select_columns(&self.unknown);
        let y_k = y.select_columns(&known);
        let theta_k = DVector::from_iterator(known.len(), known.iter().map(|&c| self.theta[c]));
        let rhs = DVector::from_column_slice(&s.tau[..n_dof]) - &y_k * &theta_k;
        // RLS: P /= lambda, then one scalar update per row
        self.p /= self.lambda;
        for r in 0..n_dof {
            let yr: DVector<f64> = y_u.row(r).transpose();
            let py = &self.p * &yr;
            let sc = 1.0 + yr.dot(&py);
            let e = rhs[r] - yr.dot(&self.theta_u);
            self.theta_u += &py * (e / sc);
            self.p -= &py * py.transpose() / sc;
        }
        for (j, &c) in self.unknown.iter().enumerate() {
            self.theta[c] = self.theta_u[j];
        }
    }
}

/// Baseline (b): the paper's whole-system formulation with explicit Jacobian matrices and
/// the matrix RLS with an explicit inverse.
pub struct WholeSystem {
    model: ModelFile,
    unknown: Vec<usize>,
    theta: Vec<f64>,
    theta_u: DVector<f64>,
    p: DMatrix<f64>,
    lambda: f64,
}

fn perp(r: [f64; 2]) -> [f64; 2] {
    [-r[1], r[0]]
}

impl WholeSystem {
    pub fn new(model: &ModelFile) -> Self {
        let (unknown, theta) = unknown_columns(model);
        let n = unknown.len();
        WholeSystem {
            theta_u: DVector::from_iterator(n, unknown.iter().map(|&c| theta[c])),
            p: DMatrix::identity(n, n) * model.estimator.p0,
            lambda: model.estimator.forgetting,
            model: model.clone(),
            unknown,
            theta,
        }
    }

    pub fn theta_u(&self) -> &[f64] {
        self.theta_u.as_slice()
    }

    /// Full regressor Y (n_dof x n_params) through the explicit Jacobian matrices.
    pub fn regressor(&self, s: &Sample) -> DMatrix<f64> {
        let g = self.model.robot.geometry();
        let (nb, n_dof) = (g.n_bodies(), g.n_dof());
        let qd = DVector::from_column_slice(&s.dq[..n_dof]);
        let qdd = DVector::from_column_slice(&s.ddq[..n_dof]);
        // forward kinematics: frame origins o_k (o_0 = base position, o_k = joint k) and CoMs
        let mut origin = vec![[s.q[0], s.q[1]]; nb];
        let mut com = vec![[0.0; 2]; nb];
        let mut phi = s.q[2];
        for k in 0..nb {
            if k > 0 {
                phi += s.q[BASE_DOF + k - 1];
            }
            let (sn, cs) = phi.sin_cos();
            let rot = |r: [f64; 2]| [cs * r[0] - sn * r[1], sn * r[0] + cs * r[1]];
            let c = rot(g.com[k]);
            com[k] = [origin[k][0] + c[0], origin[k][1] + c[1]];
            if k + 1 < nb {
                let j = rot(g.joint[k]);
                origin[k + 1] = [origin[k][0] + j[0], origin[k][1] + j[1]];
            }
        }
        // Jacobian of a point p rigidly attached to body k: translation, then z x (p - o_i)
        // for theta (i = 0) and every joint i <= k
        let point_jacobian = |p: [f64; 2], k: usize| {
            let mut j = DMatrix::<f64>::zeros(2, n_dof);
            j[(0, 0)] = 1.0;
            j[(1, 1)] = 1.0;
            for i in 0..=k {
                let c = perp([p[0] - origin[i][0], p[1] - origin[i][1]]);
                j[(0, 2 + i)] = c[0];
                j[(1, 2 + i)] = c[1];
            }
            j
        };
        // origin velocities: o_i is a point of body i - 1 (the base position for i = 0)
        let origin_vel: Vec<DVector<f64>> = (0..nb)
            .map(|i| {
                if i == 0 {
                    DVector::from_column_slice(&s.dq[..2])
                } else {
                    // joint i itself does not move o_i
                    &point_jacobian(origin[i], i - 1) * &qd
                }
            })
            .collect();
        let mut y = DMatrix::<f64>::zeros(n_dof, self.model.robot.n_params());
        for k in 0..nb {
            let jv = point_jacobian(com[k], k);
            let vc = &jv * &qd;
            // dJv_k/dt: column of dof 2 + i is z x (v_com_k - v_o_i)
            let mut djv = DMatrix::<f64>::zeros(2, n_dof);
            for i in 0..=k {
                let c = perp([vc[0] - origin_vel[i][0], vc[1] - origin_vel[i][1]]);
                djv[(0, 2 + i)] = c[0];
                djv[(1, 2 + i)] = c[1];
            }
            let mut jw = DMatrix::<f64>::zeros(1, n_dof);
            for i in 0..=k {
                jw[(0, 2 + i)] = 1.0;
            }
            let y_m = jv.transpose() * (&jv * &qdd + &djv * &qd);
            let y_i = jw.transpose() * (&jw * &qdd);
            let (cm, ci) = paper_columns(k);
            y.set_column(cm, &y_m);
            y.set_column(ci, &y_i);
        }
        y
    }

    pub fn step(&mut self, s: &Sample) {
        let n_dof = self.model.robot.n_dof();
        let y = self.regressor(s);
        let n_params = y.ncols();
        let known: Vec<usize> = (0..n_params)
            .filter(|c| !self.unknown.contains(c))
            .collect();
        let y_u = y.select_columns(&self.unknown);
        let y_k = y.select_columns(&known);
        let theta_k = DVector::from_iterator(known.len(), known.iter().map(|&c| self.theta[c]));
        let rhs = DVector::from_column_slice(&s.tau[..n_dof]) - &y_k * &theta_k;
        // K = P Y' (lambda I + Y P Y')^-1 ; theta += K (rhs - Y theta) ; P = (P - K Y P) / lambda
        let pyt = &self.p * y_u.transpose();
        let s_mat = DMatrix::<f64>::identity(n_dof, n_dof) * self.lambda + &y_u * &pyt;
        let s_inv = s_mat
            .try_inverse()
            .expect("lambda I + Y P Y' is positive definite");
        let k = &pyt * s_inv;
        let e = rhs - &y_u * &self.theta_u;
        self.theta_u += &k * e;
        self.p = (&self.p - &k * (&y_u * &self.p)) / self.lambda;
        for (j, &c) in self.unknown.iter().enumerate() {
            self.theta[c] = self.theta_u[j];
        }
    }
}
