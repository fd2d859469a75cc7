//! Planar floating-base chain dynamics by recursive Newton–Euler (RNEA): an independent
//! formulation of the physics the estimator models with Lagrange/Jacobian regressors
//! (paper eq. 26), cross-checked in the tests by conservation laws and by the paper's
//! `M = sum_k m_k Jv_k' Jv_k + I_k Jw_k' Jw_k`.
//!
//! Conventions (INTERFACE.md): `q = [x, y, theta, q1..qn]`, body angle
//! `phi_k = theta + q1 + .. + qk`, joint 1 at `(x, y) + R(theta) base.joint`, joint k+1 at
//! joint k + `R(phi_k) linkk.joint`, CoM of body k at its frame origin + `R(phi_k) com_k`.

use nalgebra::SMatrix;
use shared_types::{RobotModel, BASE_DOF, MAX_BODIES, MAX_DOF};

/// A vector of generalized quantities (coordinates, rates, accelerations or forces).
pub type Dof = [f64; MAX_DOF];
/// Padded mass matrix: the rows/columns beyond `n_dof` hold the identity.
pub type MassMatrix = SMatrix<f64, MAX_DOF, MAX_DOF>;

/// Index of the generalized coordinate of joint `k` (1-based link index).
pub const fn joint_dof(k: usize) -> usize {
    BASE_DOF + k - 1
}

/// The dynamic description of the chain in fixed-size form (changes with fuel burn and capture).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    pub n_links: usize,
    pub mass: [f64; MAX_BODIES],
    pub izz: [f64; MAX_BODIES],
    pub com: [[f64; 2]; MAX_BODIES],
    pub joint: [[f64; 2]; MAX_BODIES],
}

impl Robot {
    pub fn from_model(model: &RobotModel) -> Robot {
        let g = model.geometry();
        let mut r = Robot {
            n_links: g.n_links,
            mass: [0.0; MAX_BODIES],
            izz: [0.0; MAX_BODIES],
            com: g.com,
            joint: g.joint,
        };
        for (k, b) in model.bodies.iter().enumerate() {
            r.mass[k] = b.mass;
            r.izz[k] = b.izz;
        }
        r
    }
    pub const fn n_bodies(&self) -> usize {
        self.n_links + 1
    }
    pub const fn n_dof(&self) -> usize {
        BASE_DOF + self.n_links
    }
}

/// Failure of the forward dynamics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    #[error("mass matrix is not positive definite at t = {t} s (inertia parameters degenerate)")]
    NotPositiveDefinite { t: f64 },
    #[error("non-finite state at t = {t} s (the motion diverged; reduce rk4_step or the forces)")]
    NonFinite { t: f64 },
}

pub(crate) fn rot(phi: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = phi.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}
/// `z x v` for the unit z axis.
pub(crate) fn perp(v: [f64; 2]) -> [f64; 2] {
    [-v[1], v[0]]
}
/// z component of `a x b`.
pub(crate) fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
pub(crate) fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Positions that depend only on `q`: body angles, frame origins (joints) and CoMs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub n_links: usize,
    /// body angle phi_k (phi_0 = theta)
    pub phi: [f64; MAX_BODIES],
    /// body frame origin in I (body 0: (x, y); body k: joint k)
    pub origin: [[f64; 2]; MAX_BODIES],
    /// body CoM in I
    pub com: [[f64; 2]; MAX_BODIES],
}

impl Kinematics {
    pub fn new(robot: &Robot, q: &Dof) -> Kinematics {
        let mut kin = Kinematics {
            n_links: robot.n_links,
            phi: [0.0; MAX_BODIES],
            origin: [[0.0; 2]; MAX_BODIES],
            com: [[0.0; 2]; MAX_BODIES],
        };
        kin.phi[0] = q[2];
        kin.origin[0] = [q[0], q[1]];
        for k in 0..robot.n_bodies() {
            if k > 0 {
                kin.phi[k] = kin.phi[k - 1] + q[joint_dof(k)];
                let r = rot(kin.phi[k - 1], robot.joint[k - 1]);
                kin.origin[k] = [kin.origin[k - 1][0] + r[0], kin.origin[k - 1][1] + r[1]];
            }
            let s = rot(kin.phi[k], robot.com[k]);
            kin.com[k] = [kin.origin[k][0] + s[0], kin.origin[k][1] + s[1]];
        }
        kin
    }

    /// In-plane position of a point given in body `k`'s frame.
    pub fn point(&self, k: usize, local: [f64; 2]) -> [f64; 2] {
        let s = rot(self.phi[k], local);
        [self.origin[k][0] + s[0], self.origin[k][1] + s[1]]
    }

    /// Linear-velocity Jacobian (rows x, y) of a point `p` (in I) fixed to body `k`.
    pub fn point_jacobian(&self, k: usize, p: [f64; 2]) -> [Dof; 2] {
        let mut j = [[0.0; MAX_DOF]; 2];
        j[0][0] = 1.0;
        j[1][1] = 1.0;
        for b in 0..=k {
            let col = if b == 0 { 2 } else { joint_dof(b) };
            let c = perp(sub(p, self.origin[b]));
            j[0][col] = c[0];
            j[1][col] = c[1];
        }
        j
    }

    /// CoM Jacobian `Jv_k` (paper: v_k = Jv_k qdot).
    pub fn com_jacobian(&self, k: usize) -> [Dof; 2] {
        self.point_jacobian(k, self.com[k])
    }

    /// Angular Jacobian `Jw_k` (w_k = Jw_k qdot).
    pub fn angular_jacobian(&self, k: usize) -> Dof {
        let mut j = [0.0; MAX_DOF];
        j[2] = 1.0;
        for b in 1..=k {
            j[joint_dof(b)] = 1.0;
        }
        j
    }
}

/// Recursive Newton–Euler inverse dynamics: the generalized forces
/// `[fx, fy, torque_base, tau1..taun]` that produce `ddq` at `(q, dq)`.
///
/// Forward pass: angular velocity/acceleration and CoM acceleration of every body from the
/// base acceleration. Backward pass: force `f_k` and moment `n_k` (about joint k) that body
/// k-1 exerts on body k, from the tip to the base; `tau_k = n_k`, and for the base the total
/// external force and its moment about the base frame origin.
pub fn rnea(robot: &Robot, kin: &Kinematics, dq: &Dof, ddq: &Dof) -> Dof {
    let nb = robot.n_bodies();
    let mut omega = [0.0; MAX_BODIES];
    let mut alpha = [0.0; MAX_BODIES];
    let mut a_org = [[0.0; 2]; MAX_BODIES];
    let mut a_com = [[0.0; 2]; MAX_BODIES];
    for k in 0..nb {
        if k == 0 {
            omega[0] = dq[2];
            alpha[0] = ddq[2];
            a_org[0] = [ddq[0], ddq[1]];
        } else {
            omega[k] = omega[k - 1] + dq[joint_dof(k)];
            alpha[k] = alpha[k - 1] + ddq[joint_dof(k)];
            let r = sub(kin.origin[k], kin.origin[k - 1]);
            let pr = perp(r);
            let w2 = omega[k - 1] * omega[k - 1];
            a_org[k] = [
                a_org[k - 1][0] + alpha[k - 1] * pr[0] - w2 * r[0],
                a_org[k - 1][1] + alpha[k - 1] * pr[1] - w2 * r[1],
            ];
        }
        let s = sub(kin.com[k], kin.origin[k]);
        let ps = perp(s);
        let w2 = omega[k] * omega[k];
        a_com[k] = [
            a_org[k][0] + alpha[k] * ps[0] - w2 * s[0],
            a_org[k][1] + alpha[k] * ps[1] - w2 * s[1],
        ];
    }
    let mut tau = [0.0; MAX_DOF];
    let mut f_next = [0.0; 2];
    let mut n_next = 0.0;
    for k in (0..nb).rev() {
        let ma = [robot.mass[k] * a_com[k][0], robot.mass[k] * a_com[k][1]];
        let f = [ma[0] + f_next[0], ma[1] + f_next[1]];
        let s = sub(kin.com[k], kin.origin[k]);
        let r_next = if k + 1 < nb {
            sub(kin.origin[k + 1], kin.origin[k])
        } else {
            [0.0; 2]
        };
        let n = robot.izz[k] * alpha[k] + cross(s, ma) + cross(r_next, f_next) + n_next;
        if k == 0 {
            tau[0] = f[0];
            tau[1] = f[1];
            tau[2] = n;
        } else {
            tau[joint_dof(k)] = n;
        }
        f_next = f;
        n_next = n;
    }
    tau
}

/// Mass matrix `M(q)`, column i = RNEA with zero rates and unit acceleration i; padded with
/// the identity beyond `n_dof` so the fixed-size Cholesky applies to any chain length.
pub fn mass_matrix(robot: &Robot, kin: &Kinematics) -> MassMatrix {
    let n = robot.n_dof();
    let mut m = MassMatrix::identity();
    let zero = [0.0; MAX_DOF];
    for i in 0..n {
        let mut e = [0.0; MAX_DOF];
        e[i] = 1.0;
        let col = rnea(robot, kin, &zero, &e);
        for (r, v) in col.iter().enumerate().take(n) {
            m[(r, i)] = *v;
        }
    }
    // Symmetric by construction up to rounding; enforce it exactly for Cholesky.
    for i in 0..n {
        for j in 0..i {
            let a = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = a;
            m[(j, i)] = a;
        }
    }
    m
}

/// Forward dynamics: solves `M(q) ddq = tau - h(q, dq)` (h = RNEA with zero acceleration)
/// by Cholesky; `t` only labels errors.
pub fn forward_dynamics(
    robot: &Robot,
    q: &Dof,
    dq: &Dof,
    tau: &Dof,
    t: f64,
) -> Result<Dof, DynamicsError> {
    let kin = Kinematics::new(robot, q);
    let h = rnea(robot, &kin, dq, &[0.0; MAX_DOF]);
    let m = mass_matrix(robot, &kin);
    let n = robot.n_dof();
    let mut rhs = nalgebra::SVector::<f64, MAX_DOF>::zeros();
    for i in 0..n {
        rhs[i] = tau[i] - h[i];
    }
    let chol = m
        .cholesky()
        .ok_or(DynamicsError::NotPositiveDefinite { t })?;
    let x = chol.solve(&rhs);
    let mut ddq = [0.0; MAX_DOF];
    for i in 0..n {
        if !x[i].is_finite() {
            return Err(DynamicsError::NonFinite { t });
        }
        ddq[i] = x[i];
    }
    Ok(ddq)
}

/// Solves `M x = b` for the padded mass matrix (used by the capture impulse).
pub fn solve_mass(m: &MassMatrix, b: &Dof, n: usize, t: f64) -> Result<Dof, DynamicsError> {
    let mut rhs = nalgebra::SVector::<f64, MAX_DOF>::zeros();
    for i in 0..n {
        rhs[i] = b[i];
    }
    let chol = m
        .clone_owned()
        .cholesky()
        .ok_or(DynamicsError::NotPositiveDefinite { t })?;
    let x = chol.solve(&rhs);
    let mut out = [0.0; MAX_DOF];
    for i in 0..n {
        if !x[i].is_finite() {
            return Err(DynamicsError::NonFinite { t });
        }
        out[i] = x[i];
    }
    Ok(out)
}

/// `M(q) dq`: the generalized momentum.
pub fn generalized_momentum(robot: &Robot, kin: &Kinematics, dq: &Dof) -> Dof {
    let m = mass_matrix(robot, kin);
    let n = robot.n_dof();
    let mut p = [0.0; MAX_DOF];
    for (i, pi) in p.iter_mut().enumerate().take(n) {
        *pi = (0..n).map(|j| m[(i, j)] * dq[j]).sum();
    }
    p
}

/// Total momentum of the chain in I.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Momentum {
    /// sum_k m_k v_k (N s)
    pub linear: [f64; 2],
    /// about the inertial origin: sum_k c_k x m_k v_k + izz_k w_k (N m s)
    pub angular: f64,
}

/// Velocity of a point fixed to body `k` from its Jacobian.
pub fn point_velocity(jac: &[Dof; 2], dq: &Dof, n: usize) -> [f64; 2] {
    let mut v = [0.0; 2];
    for (vi, row) in v.iter_mut().zip(jac) {
        *vi = (0..n).map(|j| row[j] * dq[j]).sum();
    }
    v
}

/// Linear and angular momentum of every body, summed, from the CoM Jacobians.
pub fn momentum(robot: &Robot, q: &Dof, dq: &Dof) -> Momentum {
    let kin = Kinematics::new(robot, q);
    let n = robot.n_dof();
    let mut p = Momentum {
        linear: [0.0; 2],
        angular: 0.0,
    };
    for k in 0..robot.n_bodies() {
        let v = point_velocity(&kin.com_jacobian(k), dq, n);
        let w: f64 = (0..n).map(|j| kin.angular_jacobian(k)[j] * dq[j]).sum();
        let mv = [robot.mass[k] * v[0], robot.mass[k] * v[1]];
        p.linear[0] += mv[0];
        p.linear[1] += mv[1];
        p.angular += cross(kin.com[k], mv) + robot.izz[k] * w;
    }
    p
}

/// Kinetic energy `1/2 sum_k m_k |v_k|^2 + izz_k w_k^2`.
pub fn kinetic_energy(robot: &Robot, q: &Dof, dq: &Dof) -> f64 {
    let kin = Kinematics::new(robot, q);
    let n = robot.n_dof();
    let mut t = 0.0;
    for k in 0..robot.n_bodies() {
        let v = point_velocity(&kin.com_jacobian(k), dq, n);
        let w: f64 = (0..n).map(|j| kin.angular_jacobian(k)[j] * dq[j]).sum();
        t += 0.5 * (robot.mass[k] * (v[0] * v[0] + v[1] * v[1]) + robot.izz[k] * w * w);
    }
    t
}

/// State integrated by RK4: coordinates, rates and the work done by the generalized forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    pub q: Dof,
    pub dq: Dof,
    /// integral of `tau' qdot` (J)
    pub work: f64,
}

/// One classical RK4 step of `(q, dq, work)`; `accel(t, q, dq)` returns `(ddq, tau)`.
pub fn rk4_step<E>(
    n: usize,
    s: &State,
    t: f64,
    h: f64,
    mut accel: impl FnMut(f64, &Dof, &Dof) -> Result<(Dof, Dof), E>,
) -> Result<State, E> {
    let power = |tau: &Dof, dq: &Dof| -> f64 { (0..n).map(|i| tau[i] * dq[i]).sum() };
    let stage = |base: &State, dq: &Dof, ddq: &Dof, p: f64, c: f64| -> State {
        let mut out = *base;
        for i in 0..n {
            out.q[i] = s.q[i] + c * dq[i];
            out.dq[i] = s.dq[i] + c * ddq[i];
        }
        out.work = s.work + c * p;
        out
    };
    let (a1, t1) = accel(t, &s.q, &s.dq)?;
    let k1 = (s.dq, a1, power(&t1, &s.dq));
    let s2 = stage(s, &k1.0, &k1.1, k1.2, 0.5 * h);
    let (a2, t2) = accel(t + 0.5 * h, &s2.q, &s2.dq)?;
    let k2 = (s2.dq, a2, power(&t2, &s2.dq));
    let s3 = stage(s, &k2.0, &k2.1, k2.2, 0.5 * h);
    let (a3, t3) = accel(t + 0.5 * h, &s3.q, &s3.dq)?;
    let k3 = (s3.dq, a3, power(&t3, &s3.dq));
    let s4 = stage(s, &k3.0, &k3.1, k3.2, h);
    let (a4, t4) = accel(t + h, &s4.q, &s4.dq)?;
    let k4 = (s4.dq, a4, power(&t4, &s4.dq));
    let mut out = *s;
    for i in 0..n {
        out.q[i] = s.q[i] + h / 6.0 * (k1.0[i] + 2.0 * k2.0[i] + 2.0 * k3.0[i] + k4.0[i]);
        out.dq[i] = s.dq[i] + h / 6.0 * (k1.1[i] + 2.0 * k2.1[i] + 2.0 * k3.1[i] + k4.1[i]);
    }
    out.work = s.work + h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
    Ok(out)
}
